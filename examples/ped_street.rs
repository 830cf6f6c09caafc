//! Where the pedestrian tracker loses the synthetic street's walkers: every miss of the
//! design seeds with its cause (no candidate region near it, a candidate below the score, a
//! contour that drifted off the person), and every false detection.
//!
//! `cargo run --release --example ped_street -- [FIRST_SEED] [SEQUENCES] [FRAMES]`
//! (default: the design seeds 1..=36, 20 frames each; never the report seeds from 2026).
//! It prints a line a miss (`MISS`), a found pedestrian (`HIT`, with its track) and a false
//! detection (`FP`), then the totals by distance and by cause, and the found contours'
//! precision and recall against the true masks. `MIN_SCORE=0.6`, `BLOCK=11` and `ITERS=100`
//! override the detection score, StereoBM's block size and the snakes' iteration cap;
//! `DRAW=SEED:FRAME,...` writes those frames to `/tmp/peddraw/` (truth green, candidate
//! regions blue, detections magenta with their contours yellow).
use vehicle_vision::pipelines::pedestrians::eval::{mask_iou, match_boxes};
use vehicle_vision::pipelines::pedestrians::rig::{render, rig_camera, street};
use vehicle_vision::pipelines::pedestrians::{
    candidate_regions, iou, PedestrianParams, PedestrianTracker,
};
use vehicle_vision::Context;

fn main() -> vehicle_vision::Result<()> {
    let args: Vec<u64> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("numbers"))
        .collect();
    let first = args.first().copied().unwrap_or(1);
    let seqs = args.get(1).copied().unwrap_or(36);
    let frames = args.get(2).copied().unwrap_or(20) as u32;
    assert!(
        first < 2026,
        "the report seeds (from 2026) are not for diagnosis"
    );
    let ctx = Context::cpu();
    let mut p = PedestrianParams::default();
    if let Some(v) = std::env::var("MIN_SCORE").ok().and_then(|v| v.parse().ok()) {
        p.min_score = v;
    }
    if let Some(v) = std::env::var("BLOCK").ok().and_then(|v| v.parse().ok()) {
        p.stereo.block_size = v;
    }
    if let Some(v) = std::env::var("ITERS").ok().and_then(|v| v.parse().ok()) {
        p.snake.max_iterations = v;
    }
    let cam = rig_camera();
    let (mut due, mut found, mut fp) = (0usize, 0usize, 0usize);
    let mut causes = std::collections::BTreeMap::<&str, usize>::new();
    let mut ious = Vec::new();
    let (mut precs, mut recs) = (Vec::new(), Vec::new());
    let (mut dist_due, mut dist_found) = ([0usize; 6], [0usize; 6]);
    let draws: Vec<(u64, u32)> = std::env::var("DRAW")
        .unwrap_or_default()
        .split(',')
        .filter_map(|x| x.split_once(':'))
        .map(|(a, b)| (a.parse().unwrap(), b.parse().unwrap()))
        .collect();
    if !draws.is_empty() {
        std::fs::create_dir_all("/tmp/peddraw").expect("dir");
    }
    for s in first..first + seqs {
        let st = street(s);
        let mut tr = PedestrianTracker::new(p)?;
        for f in 0..frames {
            let fr = render(&st, f)?;
            let tracked = tr.update(&ctx, &fr.left, Some(&fr.right), &cam)?;
            let cands = candidate_regions(&ctx, &fr.left, Some(&fr.right), &cam, &p)?;
            let band: Vec<_> = fr
                .truth
                .iter()
                .filter(|t| (p.band_m.0..=p.band_m.1).contains(&t.distance_m))
                .collect();
            let gt: Vec<_> = band.iter().map(|t| t.bbox).collect();
            let dets: Vec<_> = tracked
                .iter()
                .map(|t| {
                    let b = t.pedestrian.bbox;
                    (b.0 as f64, b.1 as f64, b.2 as f64, b.3 as f64)
                })
                .collect();
            let m = match_boxes(&gt, &dets);
            let mut hit = vec![false; gt.len()];
            for (j, mm) in m.iter().enumerate() {
                match mm {
                    Some(i) => {
                        hit[*i] = true;
                        let c = mask_iou(&tracked[j].pedestrian.contour, &band[*i].mask, 255);
                        ious.push(c);
                        let poly = vehicle_vision::pipelines::pedestrians::eval::fill_polygon(
                            &tracked[j].pedestrian.contour,
                            cam.width,
                            cam.height,
                        )?;
                        let (mut inter, mut pa, mut ma) = (0usize, 0usize, 0usize);
                        for y in 0..cam.height {
                            for (a, b) in poly.row(y).iter().zip(band[*i].mask.row(y)) {
                                pa += (*a > 0) as usize;
                                ma += (*b > 0) as usize;
                                inter += (*a > 0 && *b > 0) as usize;
                            }
                        }
                        precs.push(inter as f64 / pa.max(1) as f64);
                        recs.push(inter as f64 / ma.max(1) as f64);
                    }
                    None => {
                        if !fr.truth.iter().any(|t| iou(t.bbox, dets[j]) >= 0.5) {
                            fp += 1;
                            let d = dets[j];
                            let near = fr.truth.iter().map(|t| iou(t.bbox, d)).fold(0.0, f64::max);
                            println!(
                                "FP   seed {s} frame {f:2} box ({:.0},{:.0})-({:.0},{:.0}) {}x{} score {:.2} dist {:?} id {} age {} unseen {} best truth IoU {near:.2}",
                                d.0, d.1, d.2, d.3, d.2 - d.0 + 1.0, d.3 - d.1 + 1.0,
                                tracked[j].pedestrian.score,
                                tracked[j].pedestrian.distance_m.map(|z| (z * 10.0).round() / 10.0),
                                tracked[j].id,
                                tracked[j].age,
                                tracked[j].unseen
                            );
                        }
                    }
                }
            }
            if draws.contains(&(s, f)) {
                let mut img = image::RgbImage::from_fn(cam.width, cam.height, |x, y| {
                    let v = fr.left.row(y)[x as usize];
                    image::Rgb([v, v, v])
                });
                for (b, _) in cands.iter().filter(|c| c.1 >= p.min_score) {
                    rect(&mut img, *b, [60, 60, 255]);
                }
                for t in &fr.truth {
                    rect(&mut img, t.bbox, [0, 255, 0]);
                }
                for (d, t) in dets.iter().zip(&tracked) {
                    rect(&mut img, *d, [255, 0, 255]);
                    for q in &t.pedestrian.contour {
                        if q.0 >= 0
                            && q.1 >= 0
                            && (q.0 as u32) < cam.width
                            && (q.1 as u32) < cam.height
                        {
                            img.put_pixel(q.0 as u32, q.1 as u32, image::Rgb([255, 255, 0]));
                        }
                    }
                }
                img.save(format!("/tmp/peddraw/s{s}_f{f}.png"))
                    .expect("save");
            }
            for (i, t) in band.iter().enumerate() {
                due += 1;
                dist_due[(t.distance_m / 5.0) as usize] += 1;
                if hit[i] {
                    let j = m.iter().position(|mm| *mm == Some(i)).unwrap();
                    println!(
                        "HIT  seed {s} frame {f:2} id {} track {} age {}",
                        t.id, tracked[j].id, tracked[j].age
                    );
                    found += 1;
                    dist_found[(t.distance_m / 5.0) as usize] += 1;
                    continue;
                }
                let best_det = dets.iter().map(|d| iou(*d, t.bbox)).fold(0.0, f64::max);
                let best_c = cands
                    .iter()
                    .map(|(b, sc)| (iou(*b, t.bbox), *sc))
                    .max_by(|a, b| a.0.total_cmp(&b.0));
                let cause = match best_c {
                    None => "no candidate",
                    Some((v, _)) if v < 0.4 => "no candidate",
                    Some((_, sc)) if sc < p.min_score => "candidate below score",
                    _ if best_det >= 0.3 => "contour off (det 0.3-0.5)",
                    _ => "candidate dropped",
                };
                *causes.entry(cause).or_default() += 1;
                let (w, h) = (t.bbox.2 - t.bbox.0 + 1.0, t.bbox.3 - t.bbox.1 + 1.0);
                println!(
                    "MISS seed {s} frame {f:2} id {} dist {:.1} m lat {:.1} vis {:.2} {w:.0}x{h:.0} at ({:.0},{:.0}) det IoU {best_det:.2} cand {:?}: {cause}",
                    t.id, t.distance_m, t.lateral_m, t.visible, t.bbox.0, t.bbox.1,
                    best_c.map(|(v, sc)| ((v * 100.0).round() / 100.0, (sc * 100.0).round() / 100.0))
                );
            }
        }
    }
    ious.sort_by(f64::total_cmp);
    println!(
        "found {found} of {due} ({:.1}%), false {fp} ({:.3} a frame), contour IoU median {:.3}",
        100.0 * found as f64 / due.max(1) as f64,
        fp as f64 / (seqs as f64 * frames as f64),
        ious.get(ious.len() / 2).copied().unwrap_or(0.0)
    );
    precs.sort_by(f64::total_cmp);
    recs.sort_by(f64::total_cmp);
    println!(
        "contour polygon against the mask (median): precision {:.3}, recall {:.3}",
        precs.get(precs.len() / 2).copied().unwrap_or(0.0),
        recs.get(recs.len() / 2).copied().unwrap_or(0.0)
    );
    for b in 1..6 {
        println!(
            "  {}-{} m: {} of {}",
            5 * b,
            5 * b + 5,
            dist_found[b],
            dist_due[b]
        );
    }
    for (k, v) in causes {
        println!("  {k}: {v}");
    }
    Ok(())
}

fn rect(img: &mut image::RgbImage, b: (f64, f64, f64, f64), c: [u8; 3]) {
    let r = imageproc::rect::Rect::at(b.0 as i32, b.1 as i32)
        .of_size((b.2 - b.0 + 1.0) as u32, (b.3 - b.1 + 1.0) as u32);
    imageproc::drawing::draw_hollow_rect_mut(img, r, image::Rgb(c));
}
