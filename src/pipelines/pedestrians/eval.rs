//! Evaluation of the pedestrian detector on real labelled data, beside the HOG baseline.
//!
//! - **PennFudan** (`PNGImages/`, `PedMasks/`, `Annotation/`; monocular street photographs
//!   without calibration): recall at IoU >= 0.5 of the contour's box, false detections per
//!   image, and the median IoU of the filled contour with the pedestrian's instance mask for
//!   the found ones. The camera is unknown, so the size prior uses a nominal one
//!   ([`pennfudan_camera`]: 1.6 m high, level, the horizon at 20% of the height, the median
//!   over the design half's pedestrians, focal length = image height). Images are split by a
//!   hash of their name ([`pennfudan_half`]) so unseen images fall in either half alike.
//! - **KITTI** (`vehicle_kitti_tiny`): `Pedestrian` boxes at least 40 px tall; `Person_sitting`,
//!   `Cyclist`, shorter pedestrians and `DontCare` regions neither count as misses nor make a
//!   detection false. The KITTI camera (P2, 1.65 m high).
//!
//! A detection is matched greedily, strongest first, to the unmatched ground-truth box of
//! largest IoU (>= 0.5).

use super::baseline::{self, HogParams};
use super::{detect_pedestrians_rgb, inside, iou, PedestrianParams};
use crate::camera::{Camera, Intrinsics, Pose};
use crate::pipelines::vehicles::eval::{kitti_camera, load_kitti, Half};
use crate::{Context, Error, Image, Result, RgbImage};
use std::path::Path;

pub use super::Bounds;

/// One PennFudan image with its pedestrians.
#[derive(Debug, Clone)]
pub struct PennFudanImage {
    /// The file stem, e.g. `FudanPed00001`.
    pub name: String,
    /// The image.
    pub rgb: RgbImage,
    /// The pedestrians' boxes (0-based inclusive pixels).
    pub boxes: Vec<Bounds>,
    /// The instance mask: 0 background, `k` pedestrian `k` (1-based, the boxes' order).
    pub mask: Image<u8>,
}

/// The PennFudan half of an image: FNV-1a of its name, even = design.
pub fn pennfudan_half(name: &str) -> Half {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in name.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    if h.is_multiple_of(2) {
        Half::Design
    } else {
        Half::Report
    }
}

/// Parses a PennFudan annotation's boxes (1-based inclusive in the file; 0-based here).
pub fn parse_annotation(text: &str, file: &str) -> Result<Vec<Bounds>> {
    let mut out = Vec::new();
    for line in text.lines().filter(|l| l.starts_with("Bounding box")) {
        let nums: Vec<f64> = line
            .rsplit(':')
            .next()
            .unwrap_or("")
            .split(|c: char| !c.is_ascii_digit())
            .filter(|s| !s.is_empty())
            .map(|s| s.parse::<f64>().unwrap_or(f64::NAN))
            .collect();
        if nums.len() != 4 || nums.iter().any(|v| !v.is_finite()) {
            return Err(Error::Io(format!("{file}: malformed box line `{line}`")));
        }
        out.push((nums[0] - 1.0, nums[1] - 1.0, nums[2] - 1.0, nums[3] - 1.0));
    }
    Ok(out)
}

/// Every image of a PennFudan folder, by name; a missing annotation or mask is an error
/// naming it.
pub fn load_pennfudan(dir: &Path) -> Result<Vec<PennFudanImage>> {
    let images = dir.join("PNGImages");
    let rd = std::fs::read_dir(&images).map_err(|e| {
        Error::Io(format!(
            "{}: {e} (PennFudan has PNGImages/)",
            images.display()
        ))
    })?;
    let mut out = Vec::new();
    for e in rd {
        let path = e.map_err(|e| Error::Io(e.to_string()))?.path();
        if path.extension().and_then(|e| e.to_str()) != Some("png") {
            continue;
        }
        let name = path.file_stem().unwrap().to_string_lossy().to_string();
        let ann = dir.join("Annotation").join(format!("{name}.txt"));
        let text = std::fs::read_to_string(&ann)
            .map_err(|e| Error::Io(format!("{}: {e}", ann.display())))?;
        let mask = Image::<u8>::open(dir.join("PedMasks").join(format!("{name}_mask.png")))?;
        out.push(PennFudanImage {
            boxes: parse_annotation(&text, &ann.display().to_string())?,
            rgb: RgbImage::open_rgb(&path)?,
            mask,
            name,
        });
    }
    if out.is_empty() {
        return Err(Error::Io(format!("{}: no images", images.display())));
    }
    out.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(out)
}

/// The nominal camera of a PennFudan photograph of `w` x `h` px (see the module docs).
pub fn pennfudan_camera(w: u32, h: u32) -> Camera {
    let f = h as f64;
    Camera {
        width: w,
        height: h,
        intrinsics: Intrinsics {
            fx: f,
            fy: f,
            cx: w as f64 / 2.0,
            cy: 0.2 * h as f64,
            distortion: Default::default(),
        },
        pose: Pose {
            height: 1.6,
            ..Default::default()
        },
    }
}

/// The detector's PennFudan settings: [`PedestrianParams::monocular`] with the band 1.5-15 m
/// of the nominal camera (people fill the photographs).
pub fn pennfudan_params() -> PedestrianParams {
    PedestrianParams {
        band_m: (1.5, 15.0),
        ..PedestrianParams::monocular()
    }
}

/// The detector's KITTI settings: [`PedestrianParams::monocular`] with the band 4-40 m (not
/// fitted on KITTI: the set is reported only).
pub fn kitti_params() -> PedestrianParams {
    PedestrianParams {
        band_m: (4.0, 40.0),
        ..PedestrianParams::monocular()
    }
}

/// Counts of one method over a set.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Tally {
    /// Images or frames.
    pub images: usize,
    /// Pedestrians to find.
    pub pedestrians: usize,
    /// Found (IoU >= 0.5).
    pub found: usize,
    /// Detections matching nothing.
    pub false_detections: usize,
    /// Mask IoU of the found ones' filled contours (PennFudan).
    pub contour_ious: Vec<f64>,
}

impl Tally {
    /// Found over pedestrians (0 without pedestrians).
    pub fn recall(&self) -> f64 {
        self.found as f64 / self.pedestrians.max(1) as f64
    }

    /// False detections per image.
    pub fn false_per_image(&self) -> f64 {
        self.false_detections as f64 / self.images.max(1) as f64
    }

    /// Median of [`Tally::contour_ious`] (0 when empty).
    pub fn contour_iou_median(&self) -> f64 {
        median(&self.contour_ious)
    }

    /// Adds another tally.
    pub fn merge(&mut self, o: &Tally) {
        self.images += o.images;
        self.pedestrians += o.pedestrians;
        self.found += o.found;
        self.false_detections += o.false_detections;
        self.contour_ious.extend_from_slice(&o.contour_ious);
    }
}

/// The median of `v` (0 when empty).
pub fn median(v: &[f64]) -> f64 {
    crate::pipelines::median_in_place(&mut v.to_vec())
}

/// Greedy matching: for each detection (in order), the unmatched ground truth of largest IoU
/// >= 0.5. Returns the ground truth each detection matched.
pub fn match_boxes(gt: &[Bounds], dets: &[Bounds]) -> Vec<Option<usize>> {
    let mut used = vec![false; gt.len()];
    dets.iter()
        .map(|d| {
            let best = gt
                .iter()
                .enumerate()
                .filter(|(i, _)| !used[*i])
                .map(|(i, g)| (i, iou(*g, *d)))
                .filter(|(_, v)| *v >= 0.5)
                .max_by(|a, b| a.1.total_cmp(&b.1));
            best.map(|(i, _)| {
                used[i] = true;
                i
            })
        })
        .collect()
}

/// The pixels inside a closed polygon (even-odd rule at pixel centres) as a `w` x `h` mask
/// (an error names a size that is zero or too large).
pub fn fill_polygon(points: &[(i32, i32)], w: u32, h: u32) -> Result<Image<u8>> {
    let mut m = Image::<u8>::new(w, h)?;
    let n = points.len();
    if n < 3 {
        return Ok(m);
    }
    for y in 0..h {
        let yc = y as f64 + 0.5;
        let mut xs: Vec<f64> = Vec::new();
        for i in 0..n {
            let (a, b) = (points[i], points[(i + 1) % n]);
            let (ay, by) = (a.1 as f64 + 0.5, b.1 as f64 + 0.5);
            if (ay <= yc) != (by <= yc) {
                let t = (yc - ay) / (by - ay);
                xs.push(a.0 as f64 + 0.5 + t * (b.0 - a.0) as f64);
            }
        }
        xs.sort_by(f64::total_cmp);
        for pair in xs.chunks_exact(2) {
            let x0 = (pair[0] - 0.5).ceil().max(0.0) as u32;
            let x1 = ((pair[1] - 0.5).floor()).min(w as f64 - 1.0);
            if x1 < 0.0 {
                continue;
            }
            for x in x0..=x1 as u32 {
                m.set(x, y, 255);
            }
        }
        // The outline itself belongs to the contour.
    }
    for &(x, y) in points {
        if x >= 0 && y >= 0 && (x as u32) < w && (y as u32) < h {
            m.set(x as u32, y as u32, 255);
        }
    }
    Ok(m)
}

/// IoU of a filled contour with the pixels equal to `label` in an instance mask.
pub fn mask_iou(points: &[(i32, i32)], mask: &Image<u8>, label: u8) -> f64 {
    let Ok(fill) = fill_polygon(points, mask.width(), mask.height()) else {
        return 0.0;
    };
    let (mut inter, mut uni) = (0u64, 0u64);
    for (a, b) in fill.as_slice().iter().zip(mask.as_slice()) {
        let (a, b) = (*a > 0, *b == label);
        inter += (a && b) as u64;
        uni += (a || b) as u64;
    }
    if uni == 0 {
        0.0
    } else {
        inter as f64 / uni as f64
    }
}

/// Both methods' tallies on one set.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Report {
    /// The detector's row name: its candidate stage and the snakes.
    pub method: String,
    /// The snake detector.
    pub ours: Tally,
    /// The HOG baseline.
    pub baseline: Tally,
}

impl Report {
    /// The JSON of `vv pedestrians eval --json`.
    #[cfg(feature = "eval")]
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "images": self.ours.images,
            "pedestrians": self.ours.pedestrians,
            "found": self.ours.found,
            "recall": self.ours.recall(),
            "false_per_image": self.ours.false_per_image(),
            "contour_iou_median": self.ours.contour_iou_median(),
            "baseline": {
                "found": self.baseline.found,
                "recall": self.baseline.recall(),
                "false_per_image": self.baseline.false_per_image(),
            }
        })
    }

    /// A table: one row a method.
    pub fn table(&self, title: &str) -> String {
        let mut s = format!(
            "{title}\n| method | images | pedestrians | found | recall | false / image | contour IoU (median) |\n|---|---|---|---|---|---|---|\n"
        );
        let rows: [(&str, &Tally, bool); 2] = [
            (self.method.as_str(), &self.ours, true),
            ("HOG + linear SVM (baseline)", &self.baseline, false),
        ];
        for (name, t, ciou) in rows {
            s += &format!(
                "| {name} | {} | {} | {} | {:.1}% | {:.2} | {} |\n",
                t.images,
                t.pedestrians,
                t.found,
                100.0 * t.recall(),
                t.false_per_image(),
                if ciou && !t.contour_ious.is_empty() {
                    format!("{:.3}", t.contour_iou_median())
                } else {
                    "-".into()
                }
            );
        }
        s
    }
}

fn fbox(b: (u32, u32, u32, u32)) -> Bounds {
    (b.0 as f64, b.1 as f64, b.2 as f64, b.3 as f64)
}

fn ibox(b: (i32, i32, i32, i32)) -> Bounds {
    (b.0 as f64, b.1 as f64, b.2 as f64, b.3 as f64)
}

/// The row name of the monocular detector with `p`.
fn method(p: &PedestrianParams) -> String {
    match p.appearance {
        Some(_) => "HOG proposals + snakes (ours)".into(),
        None => "symmetry + snakes (IVVI)".into(),
    }
}

/// PennFudan images of `half` (all with `None`): both methods.
pub fn run_pennfudan(
    ctx: &Context,
    images: &[PennFudanImage],
    half: Option<Half>,
    p: &PedestrianParams,
) -> Result<Report> {
    let mut r = Report {
        method: method(p),
        ..Default::default()
    };
    for img in images
        .iter()
        .filter(|i| half.is_none_or(|h| pennfudan_half(&i.name) == h))
    {
        let cam = pennfudan_camera(img.rgb.width(), img.rgb.height());
        let dets = detect_pedestrians_rgb(ctx, &img.rgb, None, &cam, p)?;
        let m = match_boxes(
            &img.boxes,
            &dets.iter().map(|d| fbox(d.bbox)).collect::<Vec<_>>(),
        );
        r.ours.images += 1;
        r.ours.pedestrians += img.boxes.len();
        for (d, hit) in dets.iter().zip(&m) {
            match hit {
                Some(i) => {
                    r.ours.found += 1;
                    r.ours
                        .contour_ious
                        .push(mask_iou(&d.contour, &img.mask, (*i + 1) as u8));
                }
                None => r.ours.false_detections += 1,
            }
        }
        let hog = baseline::detect(&img.rgb, &HogParams::default())?;
        let m = match_boxes(
            &img.boxes,
            &hog.iter().map(|&b| ibox(b)).collect::<Vec<_>>(),
        );
        r.baseline.images += 1;
        r.baseline.pedestrians += img.boxes.len();
        r.baseline.found += m.iter().filter(|x| x.is_some()).count();
        r.baseline.false_detections += m.iter().filter(|x| x.is_none()).count();
    }
    Ok(r)
}

/// KITTI frames of `half` (all with `None`): both methods on `Pedestrian` boxes >= 40 px.
pub fn run_kitti(
    ctx: &Context,
    dir: &Path,
    half: Option<Half>,
    p: &PedestrianParams,
    max_frames: Option<usize>,
) -> Result<Report> {
    let mut r = Report {
        method: method(p),
        ..Default::default()
    };
    let frames = load_kitti(dir)?;
    for f in frames
        .iter()
        .filter(|f| half.is_none_or(|h| f.half() == h))
        .take(max_frames.unwrap_or(usize::MAX))
    {
        let rgb = RgbImage::open_rgb(&f.image)?;
        let cam = kitti_camera(f.intrinsics, rgb.width(), rgb.height());
        let to_b = |o: &crate::pipelines::vehicles::eval::KittiObject| -> Bounds { o.bbox };
        let wanted: Vec<Bounds> = f
            .objects
            .iter()
            .filter(|o| o.kind == "Pedestrian" && o.height() >= 40.0)
            .map(to_b)
            .collect();
        let ignored: Vec<Bounds> = f
            .objects
            .iter()
            .filter(|o| {
                matches!(
                    o.kind.as_str(),
                    "Pedestrian" | "Person_sitting" | "Cyclist" | "DontCare"
                ) && !(o.kind == "Pedestrian" && o.height() >= 40.0)
            })
            .map(to_b)
            .collect();
        let ours: Vec<Bounds> = detect_pedestrians_rgb(ctx, &rgb, None, &cam, p)?
            .iter()
            .map(|d| fbox(d.bbox))
            .collect();
        let hog: Vec<Bounds> = baseline::detect(&rgb, &HogParams::default())?
            .into_iter()
            .map(ibox)
            .collect();
        for (t, dets) in [(&mut r.ours, ours), (&mut r.baseline, hog)] {
            t.images += 1;
            t.pedestrians += wanted.len();
            let m = match_boxes(&wanted, &dets);
            for (d, hit) in dets.iter().zip(&m) {
                if hit.is_some() {
                    t.found += 1;
                } else if !ignored
                    .iter()
                    .any(|g| iou(*g, *d) >= 0.5 || inside(*d, *g) > 0.5)
                {
                    t.false_detections += 1;
                }
            }
        }
    }
    Ok(r)
}

/// The synthetic stereo street's results (see [`super::rig`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SyntheticReport {
    /// Detection counts over the frames (pedestrians within the band at least 40% visible).
    pub tally: Tally,
    /// Frames of a pedestrian (in the band) matched by its sequence's main track, over its
    /// frames in the band.
    pub track_frames: (usize, usize),
    /// Frames where the warning was due and given.
    pub warning_hits: usize,
    /// Of [`SyntheticReport::warning_hits`], the frames where a found pedestrian (one matched
    /// to the truth) alone gives the warning: a hit not owed to a false detection in the path.
    pub warning_hits_found: usize,
    /// Frames where it was due.
    pub warning_due: usize,
    /// Frames where it was given but not due.
    pub false_alarms: usize,
    /// Median absolute distance error of the found ones, metres.
    pub distance_errors: Vec<f64>,
}

impl SyntheticReport {
    /// Share of a pedestrian's frames its main track covers.
    pub fn track_continuity(&self) -> f64 {
        self.track_frames.0 as f64 / self.track_frames.1.max(1) as f64
    }

    /// The JSON of `vv pedestrians eval --synthetic --json`.
    #[cfg(feature = "eval")]
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "images": self.tally.images,
            "pedestrians": self.tally.pedestrians,
            "found": self.tally.found,
            "recall": self.tally.recall(),
            "false_per_image": self.tally.false_per_image(),
            "contour_iou_median": self.tally.contour_iou_median(),
            "track_continuity": self.track_continuity(),
            "distance_error_median_m": median(&self.distance_errors),
            "warning": {"due": self.warning_due, "hits": self.warning_hits, "hits_by_found": self.warning_hits_found, "false_alarms": self.false_alarms},
        })
    }

    /// A table of the results.
    pub fn table(&self, title: &str) -> String {
        let t = &self.tally;
        format!(
            "{title}\n| frames | pedestrians (5-25 m) | found | recall | false / frame | contour IoU (median) | track continuity | distance error (median) | warnings due / hit (by a found pedestrian) / false |\n|---|---|---|---|---|---|---|---|---|\n| {} | {} | {} | {:.1}% | {:.3} | {:.3} | {:.1}% | {:.2} m | {} / {} ({}) / {} |\n",
            t.images,
            t.pedestrians,
            t.found,
            100.0 * t.recall(),
            t.false_per_image(),
            t.contour_iou_median(),
            100.0 * self.track_continuity(),
            median(&self.distance_errors),
            self.warning_due,
            self.warning_hits,
            self.warning_hits_found,
            self.false_alarms
        )
    }
}

/// Speed above which the rig's warning is due, km/h.
pub const WARN_KMH: f64 = 15.0;

/// Runs the tracker over `sequences` streets from `seed` (`frames` frames each).
pub fn run_synthetic(
    ctx: &Context,
    seed: u64,
    sequences: u32,
    frames: u32,
    p: &PedestrianParams,
) -> Result<SyntheticReport> {
    use super::rig::{render, rig_camera, street};
    let cam = rig_camera();
    let mut r = SyntheticReport::default();
    let (near, far) = p.band_m;
    for s in 0..sequences {
        let st = street(seed + s as u64);
        let mut tracker = super::PedestrianTracker::new(*p)?;
        // Per walker: the track ids that matched it, frame by frame.
        let mut ids: std::collections::BTreeMap<u32, Vec<Option<u32>>> = Default::default();
        for f in 0..frames {
            let fr = render(&st, f)?;
            let tracked = tracker.update(ctx, &fr.left, Some(&fr.right), &cam)?;
            let in_band: Vec<&super::rig::TruePedestrian> = fr
                .truth
                .iter()
                .filter(|t| (near..=far).contains(&t.distance_m))
                .collect();
            let gt: Vec<Bounds> = in_band.iter().map(|t| t.bbox).collect();
            let others: Vec<Bounds> = fr
                .truth
                .iter()
                .filter(|t| !(near..=far).contains(&t.distance_m))
                .map(|t| t.bbox)
                .collect();
            let dets: Vec<Bounds> = tracked.iter().map(|t| fbox(t.pedestrian.bbox)).collect();
            let m = match_boxes(&gt, &dets);
            r.tally.images += 1;
            r.tally.pedestrians += gt.len();
            let mut matched_id = vec![None; gt.len()];
            for ((d, hit), tp) in dets.iter().zip(&m).zip(&tracked) {
                match hit {
                    Some(i) => {
                        r.tally.found += 1;
                        matched_id[*i] = Some(tp.id);
                        r.tally.contour_ious.push(mask_iou(
                            &tp.pedestrian.contour,
                            &in_band[*i].mask,
                            255,
                        ));
                        if let Some(dm) = tp.pedestrian.distance_m {
                            r.distance_errors.push((dm - in_band[*i].distance_m).abs());
                        }
                    }
                    None => {
                        if !others.iter().any(|o| iou(*o, *d) >= 0.5) {
                            r.tally.false_detections += 1;
                        }
                    }
                }
            }
            for (t, id) in in_band.iter().zip(matched_id) {
                ids.entry(t.id).or_default().push(id);
            }
            let half = p.path_fraction * cam.width as f64 / 2.0;
            let due = st.speed_kmh > WARN_KMH
                && in_band
                    .iter()
                    .any(|t| ((t.bbox.0 + t.bbox.2) / 2.0 - cam.width as f64 / 2.0).abs() <= half);
            let given = super::tracked_warning(&tracked, st.speed_kmh, WARN_KMH);
            let found: Vec<super::TrackedPedestrian> = tracked
                .iter()
                .zip(&m)
                .filter(|(_, hit)| hit.is_some())
                .map(|(q, _)| q.clone())
                .collect();
            r.warning_hits_found +=
                (due && super::tracked_warning(&found, st.speed_kmh, WARN_KMH)) as usize;
            r.warning_due += due as usize;
            r.warning_hits += (due && given) as usize;
            r.false_alarms += (given && !due) as usize;
        }
        for v in ids.values() {
            let mut count: std::collections::BTreeMap<u32, usize> = Default::default();
            for id in v.iter().flatten() {
                *count.entry(*id).or_default() += 1;
            }
            let main = count.values().copied().max().unwrap_or(0);
            r.track_frames.0 += main;
            r.track_frames.1 += v.len();
        }
    }
    Ok(r)
}
