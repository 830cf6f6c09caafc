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
    if dir.as_os_str() == "--classify" {
        return classify(&std::path::PathBuf::from(
            std::env::args().nth(2).expect("DB"),
        ));
    }
    if std::env::args().nth(2).as_deref() == Some("--diagnose") {
        return diagnose(&dir);
    }
    if std::env::args().nth(2).as_deref() == Some("--time") {
        return time(
            &dir,
            std::env::args()
                .nth(3)
                .and_then(|v| v.parse().ok())
                .unwrap_or(20),
        );
    }
    if std::env::args().nth(2).as_deref() == Some("--stages") {
        return stages(&dir, &std::env::args().nth(3).expect("FILE"));
    }
    if std::env::args().nth(2).as_deref() == Some("--crop") {
        // --crop FILE X0 Y0 X1 Y1 OUT.png: the box with a 50% margin, enlarged 4x.
        let a: Vec<String> = std::env::args().skip(3).collect();
        let n = |i: usize| a[i].parse::<u32>().expect("a number");
        let f = Image::<[u8; 3]>::open_rgb(dir.join(&a[0]))?;
        let m = (n(3) - n(1)) / 2;
        let (x0, y0) = (n(1).saturating_sub(m), n(2).saturating_sub(m));
        let (x1, y1) = ((n(3) + m).min(f.width()), (n(4) + m).min(f.height()));
        let c = Image::from_fn(4 * (x1 - x0), 4 * (y1 - y0), |x, y| {
            f.get(x0 + x / 4, y0 + y / 4).unwrap()
        })?;
        return c.save(&a[5]);
    }
    if std::env::args().nth(2).as_deref() == Some("--near") {
        let a: Vec<String> = std::env::args().skip(3).collect();
        let n = |i: usize| a[i].parse::<u32>().expect("a number");
        return near(&dir, &a[0], (n(1), n(2), n(3) + 1, n(4) + 1));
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
    use vehicle_vision::pipelines::signs::{SignDetector, SignParams};
    let ctx = vehicle_vision::Context::new(vehicle_vision::Backend::Cpu)?;
    let env = |k: &str, d: f64| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let d = SignParams::default();
    let p = SignParams {
        detect_threshold: env("VV_FIT_THRESHOLD", 0.3),
        border: env("VV_FIT_BORDER", d.border),
        sigma: env("VV_FIT_SIGMA", d.sigma),
        gate: env("VV_FIT_GATE", d.gate as f64) as u8,
        max_regions: env("VV_FIT_REGIONS", d.max_regions as f64) as usize,
        red: vehicle_vision::cpu::color::RedParams {
            hue_window: env("VV_FIT_HUE", d.red.hue_window as f64) as u8,
            sat_min: env("VV_FIT_SAT", d.red.sat_min as f64) as u8,
        },
        ..d
    };
    let det = SignDetector::new(p)?;
    let gt = load_gt(&dir.join("gt.txt"))?;
    let frames: Vec<_> = frames_of(dir, &gt)?
        .into_iter()
        .filter(|(f, _)| {
            Half::of(f)
                == if std::env::var("VV_FIT_HALF").as_deref() == Ok("report") {
                    Half::Report
                } else {
                    Half::Design
                }
        })
        // VV_FIT_PARITY=odd|even: one design fold (to read a fold database's verdicts on the
        // frames it never saw).
        .filter(|(f, _)| match std::env::var("VV_FIT_PARITY").as_deref() {
            Ok(p) => {
                let n: u32 = f
                    .split('.')
                    .next()
                    .and_then(|n| n.parse().ok())
                    .unwrap_or(0);
                (n % 2 == 1) == (p == "odd")
            }
            Err(_) => true,
        })
        .collect();
    let db = match std::env::var("VV_SIGNS_DB") {
        Ok(d) => Some(vehicle_vision::pipelines::signs::SignDatabase::load(d)?),
        Err(_) => None,
    };
    let (mut out_region, mut no_cand, mut suppressed, mut kept, mut n) = (0, 0, 0, 0, 0);
    let mut best_scores = Vec::new();
    for (file, signs) in &frames {
        let frame = Image::<[u8; 3]>::open_rgb(dir.join(file))?;
        let (cands, regions, _) = det.candidates(&ctx, &frame)?;
        let (kept_d, _) = det.proposals(&ctx, &frame)?;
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
                if let Some(lc) = db.as_ref().and_then(|d| d.linear()) {
                    // The classifier's verdict on each kept proposal over the sign.
                    for d in kept_d.iter().filter(|d| iou(d.bbox(), g.bbox) >= 0.5) {
                        let f =
                            vehicle_vision::pipelines::signs::linear::descriptor(&frame, d.bbox())?;
                        let v = lc.sign_class(&f);
                        println!(
                            "{file} {} {:?} kept {:?} {:?} score {:.2} iou {:.2} -> {:?}",
                            g.class_id,
                            g.bbox,
                            d.shape,
                            d.bbox(),
                            d.score,
                            iou(d.bbox(), g.bbox),
                            v.map(|(c, p)| (c, (p * 100.0).round() / 100.0))
                        );
                    }
                }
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

/// Prints the regions and candidates near one labelled box (`--near FILE X0 Y0 X1 Y1`).
#[allow(dead_code)]
pub fn near(
    dir: &std::path::Path,
    file: &str,
    b: (u32, u32, u32, u32),
) -> vehicle_vision::Result<()> {
    use vehicle_vision::pipelines::signs::{SignDetector, SignParams};
    let ctx = vehicle_vision::Context::new(vehicle_vision::Backend::Cpu)?;
    let det = SignDetector::new(SignParams {
        detect_threshold: 0.1,
        ..Default::default()
    })?;
    let frame = Image::<[u8; 3]>::open_rgb(dir.join(file))?;
    let (cands, regions, _) = det.candidates(&ctx, &frame)?;
    let (cx, cy) = ((b.0 + b.2) / 4, (b.1 + b.3) / 4);
    for r in &regions {
        if (r.bbox.0..r.bbox.2).contains(&cx) && (r.bbox.1..r.bbox.3).contains(&cy) {
            println!("region {:?} side {}", r.bbox, r.side);
        }
    }
    {
        use vehicle_vision::cpu::correlation::{match_template, Method};
        use vehicle_vision::pipelines::signs::{grey_world, model, Shape};
        let p = det.params();
        let red = vehicle_vision::cpu::color::red_enhance(&grey_world(&frame)?, p.red)?;
        let red1 = vehicle_vision::cpu::filter::pyr_down(&red)?;
        let (x0, y0) = (b.0 / 2 - 8, b.1 / 2 - 8);
        let (w, h) = ((b.2 - b.0) / 2 + 16, (b.3 - b.1) / 2 + 16);
        let crop = Image::from_fn(w, h, |x, y| red1.get(x0 + x, y0 + y).unwrap())?;
        for y in (0..h).step_by(2) {
            let row: String = (0..w)
                .step_by(1)
                .map(|x| {
                    let v = crop.get(x, y).unwrap();
                    [' ', '.', ':', '+', '#'][(v as usize * 5 / 256).min(4)]
                })
                .collect();
            println!("|{row}|");
        }
        for shape in [Shape::TriangleUp, Shape::Circle] {
            for s in [17u32, 20, 24] {
                let m = model(shape, s, p.border, p.sigma);
                let r = match_template(&crop, &m, Method::CCoeffNormed, None)?;
                let (i, v) = r
                    .as_slice()
                    .iter()
                    .enumerate()
                    .max_by_key(|e| *e.1)
                    .unwrap();
                println!(
                    "{shape:?} {s}: best {:.2} at {:?}",
                    *v as f64 / vehicle_vision::correlation::SCORE_ONE as f64,
                    (i as u32 % r.width(), i as u32 / r.width())
                );
            }
        }
    }
    let db = match std::env::var("VV_SIGNS_DB") {
        Ok(d) => Some(vehicle_vision::pipelines::signs::SignDatabase::load(d)?),
        Err(_) => None,
    };
    let verdict = |bb: (u32, u32, u32, u32)| -> vehicle_vision::Result<String> {
        let Some(lc) = db.as_ref().and_then(|d| d.linear()) else {
            return Ok(String::new());
        };
        let f = vehicle_vision::pipelines::signs::linear::descriptor(&frame, bb)?;
        let mut p: Vec<(f64, u32)> = lc
            .probabilities(&f)
            .into_iter()
            .zip(lc.classes.iter().copied())
            .collect();
        p.sort_by(|a, b| b.0.total_cmp(&a.0));
        Ok(format!(" -> {:?} top {:?}", lc.sign_class(&f), &p[..3]))
    };
    println!("ground truth {b:?}{}", verdict(b)?);
    let mut near: Vec<_> = cands.iter().filter(|d| iou(d.bbox(), b) > 0.2).collect();
    near.sort_by(|a, b| b.score.total_cmp(&a.score));
    for d in near.iter().take(15) {
        println!(
            "{:?} {:?} size {} score {:.2} iou {:.2}{}",
            d.shape,
            d.bbox(),
            d.size,
            d.score,
            iou(d.bbox(), b),
            verdict(d.bbox())?
        );
    }
    Ok(())
}

/// Times the stages on the first `n` design frames (`--time N`).
#[allow(dead_code)]
pub fn time(dir: &std::path::Path, n: usize) -> vehicle_vision::Result<()> {
    use std::time::Instant;
    use vehicle_vision::pipelines::signs::{SignDatabase, SignDetector, SignParams};
    let ctx = vehicle_vision::Context::new(vehicle_vision::Backend::Cpu)?;
    let det = SignDetector::new(SignParams::default())?;
    let db = SignDatabase::load(std::env::var("VV_SIGNS_DB").unwrap_or_else(|_| "/tmp/db".into()))?;
    let gt = load_gt(&dir.join("gt.txt"))?;
    let frames = frames_of(dir, &gt)?;
    let (mut tc, mut tp, mut td, mut nc, mut nr) = (0.0, 0.0, 0.0, 0, 0);
    let (mut tcls, mut np) = (0.0, 0);
    for (file, _) in frames.iter().take(n) {
        let frame = Image::<[u8; 3]>::open_rgb(dir.join(file))?;
        let t = Instant::now();
        let (c, r, _) = det.candidates(&ctx, &frame)?;
        tc += t.elapsed().as_secs_f64();
        nc += c.len();
        nr += r.len();
        let t = Instant::now();
        let (props, _) = det.proposals(&ctx, &frame)?;
        tp += t.elapsed().as_secs_f64();
        let t = Instant::now();
        for d in &props {
            let least = det.params().sign_probability;
            let c = db.linear().unwrap().classify_box(&frame, d.bbox(), least)?;
            std::hint::black_box(c);
        }
        tcls += t.elapsed().as_secs_f64();
        np += props.len();
        let t = Instant::now();
        det.detect(&ctx, &frame, Some(&db))?;
        td += t.elapsed().as_secs_f64();
    }
    let k = 1e3 / n as f64;
    println!(
        "{} proposals a frame: learned classifier {:.1} ms",
        np / n,
        tcls * k
    );
    println!("candidates {:.1} ms ({} regions, {} candidates a frame), proposals {:.1} ms, detect {:.1} ms", tc * k, nr / n, nc / n, tp * k, td * k);
    Ok(())
}

/// Times the colour stage's pieces on one frame (`--stages FILE`).
#[allow(dead_code)]
pub fn stages(dir: &std::path::Path, file: &str) -> vehicle_vision::Result<()> {
    use std::time::Instant;
    use vehicle_vision::cpu;
    let frame = Image::<[u8; 3]>::open_rgb(dir.join(file))?;
    let p = vehicle_vision::pipelines::signs::SignParams::default();
    let t = Instant::now();
    let b = vehicle_vision::pipelines::signs::grey_world(&frame)?;
    let t1 = t.elapsed();
    let red = cpu::color::red_enhance(&b, p.red)?;
    let t2 = t.elapsed();
    let r1 = cpu::filter::pyr_down(&red)?;
    let r2 = cpu::filter::pyr_down(&r1)?;
    let t3 = t.elapsed();
    let g = cpu::color::in_range_gray(&r1, p.gate, 255)?;
    let g = cpu::morphology::dilate(&g, cpu::morphology::StructuringElement::rect(3, 3), 1)?;
    let t4 = t.elapsed();
    let _ = cpu::color::to_gray(&frame)?;
    let t5 = t.elapsed();
    let det = vehicle_vision::pipelines::signs::SignDetector::new(p)?;
    let t6 = Instant::now();
    let regions = det.regions(&g);
    let t7 = t6.elapsed();
    println!(
        "grey world {:?}, red {:?}, pyramids {:?}, gate {:?}, grey {:?}, regions {:?} ({}) {}",
        t1,
        t2 - t1,
        t3 - t2,
        t4 - t3,
        t5 - t4,
        t7,
        regions.len(),
        r2.width()
    );
    Ok(())
}

/// Two-fold cross-validation of the learned classifier inside a database built from the
/// design half (`vv signs db`): the GTSDB rows (crops, detector proposals, mined
/// non-signs) of even frames train with every GTSRB crop and the odd frames' proposals
/// test, then the other way round. Prints top-1 of the proposals on signs, the share of
/// sign proposals and of non-signs whose sign probability reaches the default threshold
/// ([`SignParams::sign_probability`](vehicle_vision::pipelines::signs::SignParams)), and the commonest
/// confusions. `WARPS`, `ONE_STAGE`, `LAMBDA`, `EPOCHS` and `BALANCE` (environment) change
/// the [`Training`].
fn classify(db: &std::path::Path) -> vehicle_vision::Result<()> {
    use vehicle_vision::pipelines::signs::linear::descriptor;
    use vehicle_vision::pipelines::signs::linear::BACKGROUND;
    use vehicle_vision::pipelines::signs::{load_rows, load_rows_from, LabelledImage};
    let rows = load_rows(db)?;
    let mined = load_rows_from(db, MINED_FILE)?;
    let fold = |r: &LabelledImage| -> Option<u32> {
        let stem = r.file.rsplit('/').next()?;
        stem.get(..5)?.parse::<u32>().ok().map(|n| n % 2)
    };
    let mut training = Training::default();
    if let Some(w) = std::env::var("WARPS").ok().and_then(|v| v.parse().ok()) {
        training.warps = w;
    }
    training.two_stage = std::env::var("ONE_STAGE").is_err();
    if let Some(v) = std::env::var("LAMBDA").ok().and_then(|v| v.parse().ok()) {
        training.lambda = v;
    }
    if let Some(v) = std::env::var("EPOCHS").ok().and_then(|v| v.parse().ok()) {
        training.epochs = v;
    }
    if let Some(v) = std::env::var("BALANCE").ok().and_then(|v| v.parse().ok()) {
        training.balance = v;
    }
    let least = vehicle_vision::pipelines::signs::SignParams::default().sign_probability;
    let (mut top, mut n, mut pass, mut negpass, mut negs) = (0, 0, 0, 0, 0);
    let mut confusion = std::collections::BTreeMap::<(u32, u32), usize>::new();
    for test in 0..2 {
        let pick = |v: &[LabelledImage]| -> Vec<LabelledImage> {
            v.iter()
                .filter(|r| fold(r) != Some(test))
                .cloned()
                .collect()
        };
        let samples = training.samples(&pick(&rows), &pick(&mined), 1)?;
        let c = training.fit(&samples, 1)?;
        for r in mined.iter().filter(|r| fold(r) == Some(test)) {
            let (k, p) = c.sign_class(&descriptor(&r.image, r.roi)?).unwrap();
            if r.class_id == BACKGROUND {
                negs += 1;
                negpass += (p >= least) as usize;
            } else {
                n += 1;
                pass += (p >= least) as usize;
                top += (k == r.class_id) as usize;
                if k != r.class_id {
                    *confusion.entry((r.class_id, k)).or_default() += 1;
                }
            }
        }
    }
    println!(
        "sign proposals {n}: top-1 {:.1}%, pass {:.1}%; non-signs {negs}: pass {:.2}%",
        100.0 * top as f64 / n as f64,
        100.0 * pass as f64 / n as f64,
        100.0 * negpass as f64 / negs as f64
    );
    let mut worst: Vec<_> = confusion.into_iter().collect();
    worst.sort_by_key(|e| std::cmp::Reverse(e.1));
    for ((g, k), m) in worst.iter().take(12) {
        println!("  {g} taken for {k}: {m}");
    }
    Ok(())
}
