//! PLDU diagnosis of the edge branch: for each image of a half where the followed line is
//! on no true line, the rank of the first merged line that is, and what the best line is.
//!
//! `cargo run --release --example mav_pldu -- DIR [design|report]`
use vehicle_vision::pipelines::mav::edge_line;
use vehicle_vision::pipelines::mav::eval::{on_line, pldu_files, pldu_params, true_lines};
use vehicle_vision::{Context, Image};

fn main() -> vehicle_vision::Result<()> {
    let dir = std::path::PathBuf::from(std::env::args().nth(1).expect("PLDU DIR"));
    let half = match std::env::args().nth(2).as_deref() {
        Some("report") => 1,
        _ => 0,
    };
    let ctx = Context::new(vehicle_vision::Backend::Cpu)?;
    let p = pldu_params();
    let (mut n, mut ok, mut in_top) = (0, 0, [0usize; 4]);
    for (k, img, mask) in pldu_files(&dir, None)? {
        if (k % 2) as usize != half {
            continue;
        }
        n += 1;
        let frame = Image::<[u8; 3]>::open_rgb(&img)?;
        let truth = true_lines(&Image::<u8>::open(&mask)?);
        let e = edge_line(&ctx, &frame, &p.edge, &p.tail)?;
        let rank = e
            .merged
            .iter()
            .position(|m| truth.iter().any(|t| on_line(&m.seg, t)));
        if rank == Some(0) {
            ok += 1;
            continue;
        }
        for (i, r) in [1usize, 3, 5, 10].iter().enumerate() {
            if rank.is_some_and(|q| q < *r + 1) {
                in_top[i] += 1;
            }
        }
        let b = e.best.map(|b| {
            (
                b.seg.angle_deg().round(),
                b.seg.length().round(),
                b.count,
                b.score.round(),
            )
        });
        let first = rank.map(|q| {
            let m = e.merged[q];
            (
                q,
                m.seg.angle_deg().round(),
                m.seg.length().round(),
                m.count,
                m.score.round(),
            )
        });
        let ta: Vec<f64> = truth.iter().map(|t| t.seg.angle_deg().round()).collect();
        println!(
            "{k}: {} true lines at {ta:?}; best (angle, length, count, score) {b:?}; first on a line {first:?}",
            truth.len()
        );
    }
    println!("{ok} of {n} on a line; of the rest, a true line within rank 1/3/5/10: {in_top:?}");
    Ok(())
}
