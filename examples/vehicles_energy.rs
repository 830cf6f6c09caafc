//! The energy and the search of the vehicle detector measured apart (issue 16), on the
//! design half of a KITTI folder:
//! (a) for each visible vehicle, the rank of the model fitted to its box among the distinct
//!     wrong boxes of an exhaustive grid over the same level;
//! (b) the lowest energy of the paper's global genetic search against the grid's minimum;
//! and a fit of the six weights that ranks the vehicles best (a search over the simplex).
//!
//! `cargo run --release --example vehicles_energy -- DIR [--level K] [--half design|report|all]
//! [--weights A,B,C,D,E,F] [--terms]`

use vehicle_vision::energy::Weights;
use vehicle_vision::pipelines::vehicles::eval::{kitti_camera, load_kitti, Half};
use vehicle_vision::pipelines::vehicles::{analyse_energy, VehicleParams};
use vehicle_vision::{Context, Image};

fn main() -> vehicle_vision::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let dir = std::path::PathBuf::from(args.get(1).expect("usage: vehicles_energy DIR"));
    let opt = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let level: usize = opt("--level").map_or(2, |v| v.parse().expect("--level K"));
    let half = opt("--half").unwrap_or_else(|| "design".into());
    let mut p = VehicleParams::default();
    if let Some(w) = opt("--weights") {
        let v: Vec<f64> = w
            .split(',')
            .map(|x| x.parse().expect("--weights A,B,C,D"))
            .collect();
        p.weights = Weights {
            k_sim: v[0],
            k_grad: v[1],
            k_dist: v[2],
            k_shadow: v[3],
            k_contrast: v.get(4).copied().unwrap_or(0.0),
            k_sides: v.get(5).copied().unwrap_or(0.0),
        };
    }
    let ctx = Context::cpu();
    let mut ranks = Vec::new();
    let mut searches = Vec::new();
    type Terms = Vec<[f64; 6]>;
    let mut frames_terms: Vec<(Terms, Terms)> = Vec::new();
    for f in load_kitti(&dir)? {
        let keep = match half.as_str() {
            "design" => f.half() == Half::Design,
            "report" => f.half() == Half::Report,
            _ => true,
        };
        if !keep {
            continue;
        }
        let gray = vehicle_vision::cpu::color::to_gray(&Image::<[u8; 3]>::open_rgb(&f.image)?)?;
        let cam = kitti_camera(f.intrinsics, gray.width(), gray.height());
        let truths: Vec<_> = f
            .objects
            .iter()
            .filter(|o| o.is_visible())
            .map(|o| o.pixel_box())
            .collect();
        let others: Vec<_> = f
            .objects
            .iter()
            .filter(|o| !o.is_visible())
            .map(|o| o.pixel_box())
            .collect();
        let a = analyse_energy(&ctx, &gray, &cam, &p, level, &truths, &others)?;
        for (b, e, r) in &a.truths {
            println!(
                "{:06} truth {:?} h {} energy {} rank {}",
                f.number,
                b,
                b.3 - b.1,
                e.map_or("outside".into(), |e| format!("{e:.3}")),
                r
            );
            ranks.push(*r);
        }
        println!(
            "{:06} grid {} individuals, min {:.3}; global GA min {:.3}; best wrong {:.3}",
            f.number,
            a.grid_size,
            a.grid_min,
            a.ga_min,
            a.wrong.first().copied().unwrap_or(f64::NAN)
        );
        searches.push((a.grid_min, a.ga_min));
        if args.iter().any(|a| a == "--terms") {
            for (t, (b, _, r)) in a.truth_terms.iter().zip(&a.truths) {
                println!("{:06}   truth {b:?} rank {r} terms {t:.3?}", f.number);
            }
            for k in 0..10.min(a.wrong_terms.len()) {
                println!(
                    "{:06}   wrong {:?} energy {:.3} terms {:.3?}",
                    f.number, a.wrong_boxes[k], a.wrong[k], a.wrong_terms[k]
                );
            }
        }
        frames_terms.push((a.truth_terms, a.wrong_terms));
    }
    ranks.sort();
    let n = ranks.len().max(1);
    let frac = |k: usize| 100.0 * ranks.iter().filter(|&&r| r < k).count() as f64 / n as f64;
    println!(
        "(a) energy: {} vehicles at level {level}; rank 0: {:.0}%, < 3: {:.0}%, < 10: {:.0}%, median rank {}",
        ranks.len(),
        frac(1),
        frac(3),
        frac(10),
        ranks.get(ranks.len() / 2).copied().unwrap_or(0)
    );
    let worse = searches.iter().filter(|s| s.1 > s.0 + 1e-9).count();
    let gap: f64 = searches.iter().map(|s| s.1 - s.0).sum::<f64>() / searches.len().max(1) as f64;
    println!(
        "(b) search: the global GA ends above the grid minimum on {worse} of {} frames, by {gap:.3} on average",
        searches.len()
    );
    // The weights that rank the vehicles best: the count of vehicles above every wrong box,
    // then the summed rank (capped at 50), over a simplex grid (sum 4, steps of 0.25).
    let score = |w: [f64; 6]| {
        let dot = |t: &[f64; 6]| t.iter().zip(w).map(|(a, b)| a * b).sum::<f64>();
        let (mut first, mut total) = (0usize, 0usize);
        for (tt, wt) in &frames_terms {
            let ws: Vec<f64> = wt.iter().map(dot).collect();
            for t in tt {
                let s = dot(t);
                let r = ws.iter().filter(|&&x| x > s).count();
                first += (r == 0) as usize;
                total += r.min(50);
            }
        }
        (first, total)
    };
    let cur = [
        p.weights.k_sim,
        p.weights.k_grad,
        p.weights.k_dist,
        p.weights.k_shadow,
        p.weights.k_contrast,
        p.weights.k_sides,
    ];
    let mut best = (cur, score(cur));
    println!(
        "weights {cur:?}: {} first, rank sum {}",
        best.1 .0, best.1 .1
    );
    // Every composition of 12 quarter steps over the 6 weights (sum 3).
    let n = 12usize;
    let mut w = [0usize; 6];
    fn compositions(k: usize, left: usize, w: &mut [usize; 6], f: &mut dyn FnMut(&[usize; 6])) {
        if k == 5 {
            w[5] = left;
            f(w);
            return;
        }
        for v in 0..=left {
            w[k] = v;
            compositions(k + 1, left - v, w, f);
        }
    }
    compositions(0, n, &mut w, &mut |c| {
        let w = c.map(|v| v as f64 / 4.0);
        let s = score(w);
        if s.0 > best.1 .0 || (s.0 == best.1 .0 && s.1 < best.1 .1) {
            best = (w, s);
        }
    });
    println!(
        "best weights {:?}: {} first, rank sum {} (of {} vehicles; ranks among the given weights' 200 distinct wrong boxes)",
        best.0, best.1 .0, best.1 .1, ranks.len()
    );
    Ok(())
}
