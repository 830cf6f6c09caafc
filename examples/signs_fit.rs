//! Fits the sign detector's colour stage on the design half of GTSDB: for each red
//! enhancement (hue window, least saturation), the share of red signs that some red
//! component frames (IoU >= 0.5) and the number of candidate components a frame.
//!
//! `cargo run --release --example signs_fit -- DATA/traffic_sign_gtsdb`

use vehicle_vision::cpu::color::{red_of, to_hsi, RedParams};
use vehicle_vision::pipelines::signs::baseline::blobs;
use vehicle_vision::pipelines::signs::eval::*;
use vehicle_vision::pipelines::signs::iou;
use vehicle_vision::Image;

fn main() -> vehicle_vision::Result<()> {
    let dir = std::path::PathBuf::from(std::env::args().nth(1).expect("DIR"));
    if std::env::args().nth(2).as_deref() == Some("--diagnose") {
        return diagnose(&dir);
    }
    let gt = load_gt(&dir.join("gt.txt"))?;
    let frames: Vec<_> = frames_of(&dir, &gt)?
        .into_iter()
        .filter(|(f, _)| Half::of(f) == Half::Design)
        .collect();
    let windows = [6u8, 10, 14, 18];
    let sats = [20u8, 30, 40, 55, 70];
    let mut hit = vec![0usize; windows.len() * sats.len()];
    let mut cands = vec![0usize; windows.len() * sats.len()];
    let mut n = 0;
    for (file, signs) in &frames {
        let frame = Image::<[u8; 3]>::open_rgb(dir.join(file))?;
        let hsi = to_hsi(&frame)?;
        let red: Vec<_> = signs.iter().filter(|g| is_red(g.class_id)).collect();
        n += red.len();
        for (i, &w) in windows.iter().enumerate() {
            for (j, &s) in sats.iter().enumerate() {
                let p = RedParams {
                    hue_window: w,
                    sat_min: s,
                };
                let mask = Image::from_vec(
                    hsi.width(),
                    hsi.height(),
                    hsi.as_slice().iter().map(|px| red_of(px, p)).collect(),
                )?;
                let (_, bl) = blobs(&mask);
                let ok: Vec<_> = bl
                    .iter()
                    .filter(|b| {
                        let (w, h) = (b.bbox.2 - b.bbox.0, b.bbox.3 - b.bbox.1);
                        (14..=160).contains(&w.max(h)) && 2 * w >= h && 2 * h >= w
                    })
                    .collect();
                let k = i * sats.len() + j;
                cands[k] += ok.len();
                hit[k] += red
                    .iter()
                    .filter(|g| ok.iter().any(|b| iou(b.bbox, g.bbox) >= 0.5))
                    .count();
            }
        }
    }
    println!("{} design frames, {n} red signs", frames.len());
    println!("| hue window | sat min | framed | candidates/frame |");
    for (i, &w) in windows.iter().enumerate() {
        for (j, &s) in sats.iter().enumerate() {
            let k = i * sats.len() + j;
            println!(
                "| {w} | {s} | {:.1}% | {:.1} |",
                100.0 * hit[k] as f64 / n as f64,
                cands[k] as f64 / frames.len() as f64
            );
        }
    }
    Ok(())
}

/// Where each red sign of the design half is lost: outside every region, no model
/// correlates at IoU >= 0.5 above the threshold, or suppressed by a better neighbour.
#[allow(dead_code)]
pub fn diagnose(dir: &std::path::Path) -> vehicle_vision::Result<()> {
    use vehicle_vision::pipelines::signs::{suppress, SignDetector, SignParams};
    let ctx = vehicle_vision::Context::new(vehicle_vision::Backend::Cpu)?;
    let p = SignParams {
        detect_threshold: 0.2,
        ..Default::default()
    };
    let det = SignDetector::new(p)?;
    let gt = load_gt(&dir.join("gt.txt"))?;
    let frames: Vec<_> = frames_of(dir, &gt)?
        .into_iter()
        .filter(|(f, _)| Half::of(f) == Half::Design)
        .collect();
    let (mut out_region, mut no_cand, mut suppressed, mut kept, mut n) = (0, 0, 0, 0, 0);
    let mut best_scores = Vec::new();
    for (file, signs) in &frames {
        let frame = Image::<[u8; 3]>::open_rgb(dir.join(file))?;
        let (cands, regions, _) = det.candidates(&ctx, &frame)?;
        let kept_d = suppress(cands.clone(), 16, 0.1);
        for g in signs.iter().filter(|g| is_red(g.class_id)) {
            n += 1;
            let (cx, cy) = ((g.bbox.0 + g.bbox.2) / 4, (g.bbox.1 + g.bbox.3) / 4);
            let inside = regions
                .iter()
                .any(|r| (r.bbox.0..r.bbox.2).contains(&cx) && (r.bbox.1..r.bbox.3).contains(&cy));
            let best = cands
                .iter()
                .filter(|d| iou(d.bbox(), g.bbox) >= 0.5)
                .map(|d| d.score)
                .fold(f64::NAN, f64::max);
            if !inside {
                out_region += 1;
                println!("{file} {} {:?} outside every region", g.class_id, g.bbox);
            } else if best.is_nan() {
                no_cand += 1;
                println!("{file} {} {:?} no candidate", g.class_id, g.bbox);
            } else if kept_d.iter().any(|d| iou(d.bbox(), g.bbox) >= 0.5) {
                kept += 1;
                best_scores.push(best);
            } else {
                suppressed += 1;
                let w: Vec<_> = kept_d
                    .iter()
                    .filter(|d| iou(d.bbox(), g.bbox) > 0.0)
                    .map(|d| (d.shape, d.bbox(), (d.score * 100.0).round() / 100.0))
                    .collect();
                let b = cands
                    .iter()
                    .filter(|d| iou(d.bbox(), g.bbox) >= 0.5)
                    .max_by(|a, b| a.score.total_cmp(&b.score))
                    .map(|d| (d.shape, d.bbox()));
                println!(
                    "{file} {} {:?} suppressed (best {best:.2} {b:?}) by {w:?}",
                    g.class_id, g.bbox
                );
            }
        }
    }
    best_scores.sort_by(f64::total_cmp);
    println!("{n} signs: {out_region} outside, {no_cand} no candidate >= 0.2, {suppressed} suppressed, {kept} kept");
    println!(
        "kept scores deciles: {:?}",
        (0..10)
            .map(|k| (best_scores[k * best_scores.len() / 10] * 100.0).round() / 100.0)
            .collect::<Vec<_>>()
    );
    Ok(())
}
