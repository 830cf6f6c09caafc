//! Builds `src/pipelines/pedestrians/person_template.txt`, the mean person of a HOG box that
//! monocular snakes start from (`pedestrians::person_template`), from PennFudan's design half,
//! and prints how well the filled template and the start ellipse meet the people's masks on
//! both halves.
//!
//! `cargo run --release --example ped_template -- PENNFUDAN_DIR [THRESHOLD] [OUT.txt]`
//!
//! Each HOG proposal (the detector's own, `appearance_regions`) that matches a person (IoU of
//! at least 0.5) adds that person's instance mask, resampled to the grid over the proposal's
//! box widened by `TEMPLATE_MARGIN`; the mean is averaged with its mirror image and kept where
//! it reaches THRESHOLD (0.5).
use vehicle_vision::pipelines::pedestrians::eval::{
    load_pennfudan, mask_iou, pennfudan_camera, pennfudan_half, pennfudan_params, PennFudanImage,
};
use vehicle_vision::pipelines::pedestrians::{
    appearance_regions, iou, Bounds, TEMPLATE_COLS as GW, TEMPLATE_MARGIN as M, TEMPLATE_ROWS as GH,
};
use vehicle_vision::pipelines::vehicles::eval::Half;
use vehicle_vision_cpu::snake::Contour;

/// The grid cell of pixel `(x, y)` for the box `b`, if inside the widened box.
fn cell(b: Bounds, x: f64, y: f64) -> Option<(usize, usize)> {
    let (w, h) = (b.2 - b.0 + 1.0, b.3 - b.1 + 1.0);
    let u = ((x - b.0) / w + M) / (1.0 + 2.0 * M);
    let v = ((y - b.1) / h + M) / (1.0 + 2.0 * M);
    ((0.0..1.0).contains(&u) && (0.0..1.0).contains(&v))
        .then_some(((u * GW as f64) as usize, (v * GH as f64) as usize))
}

/// One proposal matched to a person: its image, box and the person's mask label.
struct Pair {
    half: Half,
    image: usize,
    bbox: Bounds,
    label: u8,
}

fn pairs(imgs: &[PennFudanImage]) -> vehicle_vision::Result<Vec<Pair>> {
    let p = pennfudan_params();
    let mut out = Vec::new();
    for (ii, im) in imgs.iter().enumerate() {
        let cam = pennfudan_camera(im.rgb.width(), im.rgb.height());
        let mut used = vec![false; im.boxes.len()];
        for (b, _) in appearance_regions(&im.rgb, &cam, &p)? {
            let best = im
                .boxes
                .iter()
                .enumerate()
                .filter(|(i, _)| !used[*i])
                .map(|(i, t)| (i, iou(b, *t)))
                .filter(|x| x.1 >= 0.5)
                .max_by(|x, y| x.1.total_cmp(&y.1));
            if let Some((i, _)) = best {
                used[i] = true;
                out.push(Pair {
                    half: pennfudan_half(&im.name),
                    image: ii,
                    bbox: b,
                    label: (i + 1) as u8,
                });
            }
        }
    }
    Ok(out)
}

fn main() -> vehicle_vision::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let dir = std::path::PathBuf::from(args.get(1).expect("PENNFUDAN_DIR"));
    let threshold: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0.5);
    let imgs = load_pennfudan(&dir)?;
    let pairs = pairs(&imgs)?;
    // The mean coverage of each cell over the design half's pairs.
    let mut acc = vec![0f64; GW * GH];
    let design: Vec<&Pair> = pairs.iter().filter(|q| q.half == Half::Design).collect();
    for q in &design {
        let (im, b) = (&imgs[q.image], q.bbox);
        let (w, h) = (b.2 - b.0 + 1.0, b.3 - b.1 + 1.0);
        let cell_px = w * h * (1.0 + 2.0 * M).powi(2) / (GW * GH) as f64;
        for y in 0..im.mask.height() {
            for (x, &v) in im.mask.row(y).iter().enumerate() {
                if v == q.label {
                    if let Some((cx, cy)) = cell(b, x as f64, y as f64) {
                        acc[cy * GW + cx] += 1.0 / cell_px / design.len() as f64;
                    }
                }
            }
        }
    }
    let grid: Vec<bool> = (0..GW * GH)
        .map(|i| {
            let (x, y) = (i % GW, i / GW);
            0.5 * (acc[i] + acc[y * GW + GW - 1 - x]) >= threshold
        })
        .collect();
    let mut text = String::new();
    for row in grid.chunks(GW) {
        text.extend(row.iter().map(|&v| if v { '#' } else { '.' }));
        text.push('\n');
    }
    print!("{text}");
    println!(
        "template from {} design people, threshold {threshold}",
        design.len()
    );
    let p = pennfudan_params();
    let a = p.appearance.expect("the PennFudan settings have proposals");
    for half in [Half::Design, Half::Report] {
        let (mut filled, mut ellipse) = (Vec::new(), Vec::new());
        for q in pairs.iter().filter(|q| q.half == half) {
            let (im, b) = (&imgs[q.image], q.bbox);
            let (mut inter, mut union) = (0usize, 0usize);
            for y in 0..im.mask.height() {
                for (x, &v) in im.mask.row(y).iter().enumerate() {
                    let t = v == q.label;
                    let s = cell(b, x as f64, y as f64).is_some_and(|(cx, cy)| grid[cy * GW + cx]);
                    inter += (t && s) as usize;
                    union += (t || s) as usize;
                }
            }
            filled.push(inter as f64 / union.max(1) as f64);
            let hw = (a.start_half_width * (b.2 - b.0 + 1.0)).round() as i32;
            let c = Contour::ellipse(p.points, (b.0 + b.2) as i32, hw, b.1 as i32, b.3 as i32);
            ellipse.push(mask_iou(&c.points, &im.mask, q.label));
        }
        filled.sort_by(f64::total_cmp);
        ellipse.sort_by(f64::total_cmp);
        if let (Some(f), Some(e)) = (filled.get(filled.len() / 2), ellipse.get(ellipse.len() / 2)) {
            println!(
                "{half:?}: {} people, median mask IoU: template {f:.3}, start ellipse {e:.3}",
                filled.len()
            );
        }
    }
    if let Some(out) = args.get(3) {
        std::fs::write(out, text).map_err(|e| vehicle_vision::Error::Io(format!("{out}: {e}")))?;
    }
    Ok(())
}
