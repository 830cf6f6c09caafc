//! Evaluation of the lanes pipeline on TuSimple-format frames, beside the baseline.
//!
//! # Data
//! - A TuSimple folder: `label_data.json`, one JSON object a line (`raw_file`, `lanes`: x
//!   per row of `h_samples`, -2 where the lane is absent), frames under the folder
//!   (`lane_tusimple_sample`, 512x288).
//! - A LaneNet folder: `image/NNNN.png` with `gt_instance_image/NNNN.png` (each lane a grey
//!   level); its lanes are read at TuSimple's rows for 720-row frames (160, 170, ..., 710):
//!   a lane's x on a row is the mean column of its pixels there (`lane_tusimple_lanenet`).
//!
//! Each set is split in order: the first half of its frames (rounded up) is the *design* half
//! (the camera is auto-calibrated on it, thresholds are fitted on it), the rest the *report*
//! half.
//!
//! # Metric (TuSimple's)
//! A predicted point is right when it lies within `20 px x width / 1280` of the labelled x,
//! the threshold divided by the cosine of the lane's angle (its least-squares slope). A
//! lane's accuracy is the fraction of its labelled points predicted right by the best
//! predicted lane; a lane is matched at accuracy >= 0.85. Per frame: the mean accuracy over
//! at most 4 lanes (with 5 labelled lanes the worst is dropped, and one miss forgiven), false
//! lanes = unmatched predictions over predictions, missed lanes = unmatched labelled lanes
//! over min(4, labelled). Unlike TuSimple's script, rows where neither side has a point do
//! not count as right: accuracy is over the labelled points only. Labelled lanes with fewer
//! than 2 points on the rows scored are left out.
//!
//! # Rig
//! [`evaluate_rig`] scores single rendered scenes (line types of the lines seen over at
//! least 20 m, offset, pitch, road type of the frame); [`evaluate_drives`] scores the
//! departure warnings of [`LaneTracker`] on rendered drives (lane changes with the
//! indicator on and off, drifts over the road's edges) against the true crossing times.
//! Design drives are seed 1, report drives seed 2 (`vv lanes eval --drives 10 --seed S`).
//!
//! *Near rows* are the rows in the bottom 55 % of the frame (row >= 0.45 x height): about
//! 20 m and nearer on TuSimple's camera as auto-calibrated (18-20 m; the distance of that
//! row is printed beside the table), where the paper's straight-line model applies. *All
//! rows* are every labelled row.

use super::baseline::{self, BaselineParams};
use super::rig::{Drive, Manoeuvre};
use super::{
    auto_calibrate, default_focal, road_type, LaneDetector, LaneParams, LaneTracker, Lanes,
    LineType, RoadType, Side, TrackParams,
};
use crate::camera::Camera;
use crate::{Context, Error, Image, Result};
use std::path::{Path, PathBuf};

/// Both evaluations re-run a frame at its vanishing point's pitch when that is this far from
/// the camera's, degrees.
pub const REPITCH_DEG: f64 = 0.3;

/// The first row of the near field, a fraction of the frame's height.
pub const NEAR_ROW: f64 = 0.45;

/// A labelled frame.
#[derive(Debug, Clone, PartialEq)]
pub struct LaneFrame {
    /// The frame's file.
    pub image: PathBuf,
    /// The labelled rows, px.
    pub rows: Vec<u32>,
    /// Each lane's x on every row, px (negative: absent).
    pub lanes: Vec<Vec<i32>>,
}

/// A set of labelled frames of one camera.
#[derive(Debug, Clone, PartialEq)]
pub struct LaneSet {
    /// The set's name (its folder).
    pub name: String,
    /// The frames, in the set's order.
    pub frames: Vec<LaneFrame>,
}

impl LaneSet {
    /// Whether frame `i` is in the report half.
    pub fn is_report(&self, i: usize) -> bool {
        i >= self.frames.len().div_ceil(2)
    }
}

fn io(p: &Path, e: impl std::fmt::Display) -> Error {
    Error::Io(format!("{}: {e}", p.display()))
}

/// Loads a TuSimple folder (`label_data.json`) or a LaneNet folder (`gt_instance_image/`).
pub fn load_set(dir: &Path) -> Result<LaneSet> {
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let frames = if dir.join("label_data.json").is_file() {
        load_tusimple(dir)?
    } else if dir.join("gt_instance_image").is_dir() {
        load_lanenet(dir)?
    } else {
        return Err(Error::invalid(
            "dir",
            format!(
                "{}: neither label_data.json nor gt_instance_image/ is there",
                dir.display()
            ),
        ));
    };
    if frames.is_empty() {
        return Err(Error::invalid(
            "dir",
            format!("{}: no labelled frame", dir.display()),
        ));
    }
    Ok(LaneSet { name, frames })
}

/// The frames of a TuSimple `label_data.json`, sorted by file name.
#[cfg(feature = "eval")]
pub fn load_tusimple(dir: &Path) -> Result<Vec<LaneFrame>> {
    let p = dir.join("label_data.json");
    let text = std::fs::read_to_string(&p).map_err(|e| io(&p, e))?;
    let mut out = Vec::new();
    for (n, line) in text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
    {
        let at = |what: &str| Error::invalid("label_data.json", format!("line {}: {what}", n + 1));
        let v: serde_json::Value =
            serde_json::from_str(line).map_err(|e| at(&format!("not JSON ({e})")))?;
        let raw = v["raw_file"].as_str().ok_or_else(|| at("no raw_file"))?;
        let rows: Vec<u32> = v["h_samples"]
            .as_array()
            .ok_or_else(|| at("no h_samples"))?
            .iter()
            .map(|r| {
                r.as_u64()
                    .map(|r| r as u32)
                    .ok_or_else(|| at("a row is not a number"))
            })
            .collect::<Result<_>>()?;
        let lanes: Vec<Vec<i32>> = v["lanes"]
            .as_array()
            .ok_or_else(|| at("no lanes"))?
            .iter()
            .map(|l| {
                let xs = l.as_array().ok_or_else(|| at("a lane is not a list"))?;
                if xs.len() != rows.len() {
                    return Err(at("a lane's length is not h_samples'"));
                }
                xs.iter()
                    .map(|x| {
                        x.as_i64()
                            .map(|x| x as i32)
                            .ok_or_else(|| at("an x is not a number"))
                    })
                    .collect()
            })
            .collect::<Result<_>>()?;
        out.push(LaneFrame {
            image: dir.join(raw),
            rows,
            lanes,
        });
    }
    out.sort_by(|a, b| a.image.cmp(&b.image));
    Ok(out)
}

/// Without the `eval` feature there is no JSON reader: TuSimple folders are refused.
#[cfg(not(feature = "eval"))]
pub fn load_tusimple(dir: &Path) -> Result<Vec<LaneFrame>> {
    Err(Error::invalid(
        "dir",
        format!("{}: TuSimple JSON needs the `eval` feature", dir.display()),
    ))
}

/// The frames of a LaneNet folder, read at TuSimple's 720p rows scaled to the frame.
pub fn load_lanenet(dir: &Path) -> Result<Vec<LaneFrame>> {
    let gt_dir = dir.join("gt_instance_image");
    let mut names: Vec<PathBuf> = std::fs::read_dir(&gt_dir)
        .map_err(|e| io(&gt_dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    names.sort();
    let mut out = Vec::new();
    for gt_path in names {
        let image = dir.join("image").join(gt_path.file_name().unwrap());
        if !image.is_file() {
            return Err(io(&image, "the frame of this label is missing"));
        }
        let gt = Image::<u8>::open(&gt_path)?;
        let (w, h) = gt.dimensions();
        let rows: Vec<u32> = (160..=710)
            .step_by(10)
            .map(|r| (r as f64 * h as f64 / 720.0).round() as u32)
            .filter(|&r| r < h)
            .collect();
        let mut levels: Vec<u8> = gt.as_slice().iter().copied().filter(|&v| v != 0).collect();
        levels.sort_unstable();
        levels.dedup();
        let lanes = levels
            .iter()
            .map(|&lv| {
                rows.iter()
                    .map(|&r| {
                        let xs: Vec<u32> = (0..w).filter(|&x| gt.get(x, r) == Some(lv)).collect();
                        if xs.is_empty() {
                            -2
                        } else {
                            (xs.iter().sum::<u32>() as f64 / xs.len() as f64).round() as i32
                        }
                    })
                    .collect()
            })
            .collect();
        out.push(LaneFrame { image, rows, lanes });
    }
    Ok(out)
}

/// The scores of one frame (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrameScore {
    /// Mean accuracy over the labelled lanes (at most 4).
    pub accuracy: f64,
    /// Unmatched predicted lanes over predicted lanes (0 without predictions).
    pub false_rate: f64,
    /// Unmatched labelled lanes over min(4, labelled).
    pub miss_rate: f64,
    /// Labelled lanes scored.
    pub lanes: usize,
}

/// Scores predicted lanes (x per row of `rows`, negative = absent) against the labelled ones
/// over the rows where `keep` holds, for a frame `width` px wide.
pub fn score(
    pred: &[Vec<i32>],
    gt: &[Vec<i32>],
    rows: &[u32],
    width: u32,
    keep: impl Fn(u32) -> bool,
) -> FrameScore {
    let kept: Vec<usize> = (0..rows.len()).filter(|&i| keep(rows[i])).collect();
    let valid = |l: &Vec<i32>| kept.iter().filter(|&&i| l[i] >= 0).count();
    let gt: Vec<&Vec<i32>> = gt.iter().filter(|l| valid(l) >= 2).collect();
    let pred: Vec<&Vec<i32>> = pred.iter().filter(|l| valid(l) >= 1).collect();
    if gt.is_empty() {
        let false_rate = if pred.is_empty() { 0.0 } else { 1.0 };
        return FrameScore {
            accuracy: 1.0,
            false_rate,
            miss_rate: 0.0,
            lanes: 0,
        };
    }
    let base = 20.0 * width as f64 / 1280.0;
    let mut accs = Vec::new();
    let mut matched = 0usize;
    let mut missed = 0usize;
    for g in &gt {
        // The lane's angle from the least-squares slope of x over y.
        let pts: Vec<(f64, f64)> = kept
            .iter()
            .filter(|&&i| g[i] >= 0)
            .map(|&i| (rows[i] as f64, g[i] as f64))
            .collect();
        let n = pts.len() as f64;
        let (my, mx) = (
            pts.iter().map(|p| p.0).sum::<f64>() / n,
            pts.iter().map(|p| p.1).sum::<f64>() / n,
        );
        let (sxy, syy) = pts.iter().fold((0.0, 0.0), |(a, b), p| {
            (a + (p.0 - my) * (p.1 - mx), b + (p.0 - my).powi(2))
        });
        let slope = if syy > 0.0 { sxy / syy } else { 0.0 };
        let thresh = base / slope.atan().cos();
        let best = pred
            .iter()
            .map(|p| {
                let right = kept
                    .iter()
                    .filter(|&&i| g[i] >= 0 && p[i] >= 0 && ((p[i] - g[i]) as f64).abs() < thresh)
                    .count();
                right as f64 / n
            })
            .fold(0.0, f64::max);
        if best < 0.85 {
            missed += 1;
        } else {
            matched += 1;
        }
        accs.push(best);
    }
    if gt.len() > 4 && missed > 0 {
        missed -= 1;
    }
    let mut sum: f64 = accs.iter().sum();
    if gt.len() > 4 {
        sum -= accs.iter().copied().fold(f64::INFINITY, f64::min);
    }
    let denom = gt.len().clamp(1, 4) as f64;
    FrameScore {
        accuracy: sum / denom,
        false_rate: if pred.is_empty() {
            0.0
        } else {
            pred.len().saturating_sub(matched) as f64 / pred.len() as f64
        },
        miss_rate: missed as f64 / denom,
        lanes: gt.len(),
    }
}

/// Sums of [`FrameScore`]s.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Tally {
    /// Frames scored.
    pub frames: usize,
    /// Labelled lanes scored.
    pub lanes: usize,
    /// Sum of the frames' accuracies.
    pub accuracy: f64,
    /// Sum of the frames' false-lane rates.
    pub false_rate: f64,
    /// Sum of the frames' missed-lane rates.
    pub miss_rate: f64,
}

impl Tally {
    /// Adds a frame.
    pub fn add(&mut self, s: &FrameScore) {
        self.frames += 1;
        self.lanes += s.lanes;
        self.accuracy += s.accuracy;
        self.false_rate += s.false_rate;
        self.miss_rate += s.miss_rate;
    }

    /// The means over the frames: (accuracy, false lanes, missed lanes).
    pub fn means(&self) -> (f64, f64, f64) {
        let n = self.frames.max(1) as f64;
        (self.accuracy / n, self.false_rate / n, self.miss_rate / n)
    }
}

/// The detector's lanes as x per labelled row: every line, from the bottom of the frame up
/// to 2 % of the height below the horizon, inside the frame.
pub fn detector_rows(lanes: &Lanes, camera: &Camera, rows: &[u32]) -> Vec<Vec<i32>> {
    let horizon = camera.horizon_row(camera.intrinsics.cx).unwrap_or(0.0);
    let top = horizon + 0.02 * camera.height as f64;
    lanes
        .lines
        .iter()
        .map(|l| {
            rows.iter()
                .map(|&r| match l.x_at(r as f64) {
                    Some(x) if (r as f64) > top && x >= 0.0 && x < camera.width as f64 => {
                        x.round() as i32
                    }
                    _ => -2,
                })
                .collect()
        })
        .collect()
}

/// The baseline's lanes as x per labelled row.
pub fn baseline_rows(lines: &[baseline::ImageLine], width: u32, rows: &[u32]) -> Vec<Vec<i32>> {
    lines
        .iter()
        .map(|l| {
            rows.iter()
                .map(|&r| {
                    let x = l.x_at(r as f64);
                    if (r as f64) >= l.y_top && x >= 0.0 && x < width as f64 {
                        x.round() as i32
                    } else {
                        -2
                    }
                })
                .collect()
        })
        .collect()
}

/// One set's evaluation: its calibrated camera and tallies `[design, report] x [detector,
/// baseline] x [near rows, all rows]`.
#[derive(Debug, Clone)]
pub struct SetReport {
    /// The set's name.
    pub name: String,
    /// The camera auto-calibrated on the design half.
    pub camera: Camera,
    /// The ground distance of the first near row under that camera, metres.
    pub near_row_m: Option<f64>,
    /// The tallies.
    pub tallies: [[[Tally; 2]; 2]; 2],
}

/// A frame's outcome, for drawing and listing.
pub struct FrameOutcome<'a> {
    /// The set.
    pub set: &'a LaneSet,
    /// The frame's index in the set.
    pub index: usize,
    /// The grey frame.
    pub gray: &'a Image<u8>,
    /// The colour frame.
    pub rgb: &'a Image<[u8; 3]>,
    /// The detector's lanes.
    pub lanes: &'a Lanes,
    /// The detector's rows and the baseline's.
    pub rows: [&'a [Vec<i32>]; 2],
    /// Scores over all rows: detector, baseline.
    pub scores: [FrameScore; 2],
}

/// The frames of `set` in grey (colour converted as cv2 BGR2GRAY).
pub fn grey_frames(set: &LaneSet) -> Result<Vec<Image<u8>>> {
    set.frames
        .iter()
        .map(|f| crate::cpu::color::to_gray(&Image::<[u8; 3]>::open_rgb(&f.image)?))
        .collect()
}

/// The camera of `set` auto-calibrated on the design half of its grey frames `grays` (in
/// the set's order) with focal length `fx` (default: a 60° field of view).
pub fn design_camera(
    ctx: &Context,
    set: &LaneSet,
    grays: &[&Image<u8>],
    fx: Option<f64>,
    params: &LaneParams,
) -> Result<Camera> {
    let design: Vec<&Image<u8>> = grays
        .iter()
        .enumerate()
        .filter(|(i, _)| !set.is_report(*i))
        .map(|(_, g)| *g)
        .collect();
    let w = grays
        .first()
        .ok_or_else(|| Error::invalid("grays", "no frame"))?
        .width();
    auto_calibrate(ctx, &design, fx.unwrap_or_else(|| default_focal(w)), params)
}

/// Evaluates `set` on `ctx`: the camera is auto-calibrated on the design half with focal
/// length `fx` (default: a 60° field of view), then every frame is scored, the detector's
/// lanes beside the baseline's. `each` sees every frame's outcome.
pub fn evaluate(
    ctx: &Context,
    set: &LaneSet,
    params: &LaneParams,
    fx: Option<f64>,
    mut each: impl FnMut(&FrameOutcome<'_>) -> Result<()>,
) -> Result<SetReport> {
    let mut frames = Vec::new();
    for f in &set.frames {
        let rgb = Image::<[u8; 3]>::open_rgb(&f.image)?;
        let gray = crate::cpu::color::to_gray(&rgb)?;
        frames.push((rgb, gray));
    }
    let grays: Vec<&Image<u8>> = frames.iter().map(|f| &f.1).collect();
    let camera = design_camera(ctx, set, &grays, fx, params)?;
    let det = LaneDetector::new(ctx, &camera, *params)?;
    let bp = BaselineParams::default();
    let mut tallies = [[[Tally::default(); 2]; 2]; 2];
    for (i, (f, (rgb, gray))) in set.frames.iter().zip(&frames).enumerate() {
        let h = gray.height();
        // The pitch of each frame from its own vanishing point (as IVVI does).
        let (lanes, cam) = det.detect_repitched(gray, REPITCH_DEG)?;
        let pred = detector_rows(&lanes, &cam, &f.rows);
        let base = baseline_rows(&baseline::detect(gray, &bp)?, gray.width(), &f.rows);
        let half = set.is_report(i) as usize;
        let near = |r: u32| r as f64 >= NEAR_ROW * h as f64;
        let mut scores = [FrameScore::default(); 2];
        for (m, p) in [&pred, &base].into_iter().enumerate() {
            tallies[half][m][0].add(&score(p, &f.lanes, &f.rows, gray.width(), near));
            scores[m] = score(p, &f.lanes, &f.rows, gray.width(), |_| true);
            tallies[half][m][1].add(&scores[m]);
        }
        each(&FrameOutcome {
            set,
            index: i,
            gray,
            rgb,
            lanes: &lanes,
            rows: [&pred, &base],
            scores,
        })?;
    }
    let near_v = NEAR_ROW * camera.height as f64;
    let near_row_m = camera
        .pixel_to_ground(glam::DVec2::new(camera.intrinsics.cx, near_v))
        .map(|g| g.y);
    Ok(SetReport {
        name: set.name.clone(),
        camera,
        near_row_m,
        tallies,
    })
}

/// The markdown table of reports: a row per set, half, method and row range.
pub fn table(reports: &[SetReport]) -> String {
    let mut s = String::from(
        "| set | half | method | rows | frames | lanes | accuracy | false lanes | missed lanes |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in reports {
        for (h, half) in ["design", "report"].iter().enumerate() {
            for (m, method) in ["detector", "baseline"].iter().enumerate() {
                for (k, rows) in ["near", "all"].iter().enumerate() {
                    let t = &r.tallies[h][m][k];
                    if t.frames == 0 {
                        continue;
                    }
                    let (a, f, x) = t.means();
                    s += &format!(
                        "| {} | {half} | {method} | {rows} | {} | {} | {:.1} % | {:.1} % | {:.1} % |\n",
                        r.name,
                        t.frames,
                        t.lanes,
                        100.0 * a,
                        100.0 * f,
                        100.0 * x
                    );
                }
            }
        }
    }
    s
}

/// The rig's evaluation (see [`super::rig`]): line-type confusion of the matched lines, the
/// ego lane's offset error and the pitch error of the vanishing point.
#[derive(Debug, Clone, Default)]
pub struct RigReport {
    /// Scenes rendered.
    pub scenes: usize,
    /// Visible rig lines (inside the view, 0.5 m from its sides).
    pub lines: usize,
    /// Visible lines matched by a detected line (near ends within 0.5 m).
    pub matched: usize,
    /// `confusion[true][found]` over the matched lines seen over at least 20 m of the view
    /// (the population: not hidden by other vehicles or outside the frame), in
    /// [`LineType::ALL`] order.
    pub confusion: [[usize; 4]; 4],
    /// The same over the matched lines seen over less than 20 m.
    pub confusion_short: [[usize; 4]; 4],
    /// |found - true| lateral offsets of the ego lane, metres, where both have one.
    pub offset_errors: Vec<f64>,
    /// |found - true| pitch from the ego lane's vanishing point, degrees.
    pub pitch_errors: Vec<f64>,
    /// Detected lines matching no visible rig line.
    pub false_lines: usize,
    /// `roads[true][found]` road types of the scenes ([`road_type`] of each frame), in
    /// [`RoadType::ALL`] order.
    pub roads: [[usize; 4]; 4],
}

impl RigReport {
    /// The fraction of matched lines seen over at least 20 m typed right.
    pub fn type_accuracy(&self) -> f64 {
        let right: usize = (0..4).map(|k| self.confusion[k][k]).sum();
        let all: usize = self.confusion.iter().flatten().sum();
        right as f64 / all.max(1) as f64
    }

    /// The same over the matched lines seen over less than 20 m, and their count.
    pub fn short_type_accuracy(&self) -> (f64, usize) {
        let right: usize = (0..4).map(|k| self.confusion_short[k][k]).sum();
        let all: usize = self.confusion_short.iter().flatten().sum();
        (right as f64 / all.max(1) as f64, all)
    }

    /// The median of a list of errors (`None` when empty).
    pub fn median(v: &[f64]) -> Option<f64> {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        (!v.is_empty()).then(|| v[v.len() / 2])
    }

    /// The report as markdown.
    pub fn text(&self) -> String {
        let mut s = format!(
            "{} scenes, {} visible lines, {} found ({:.1} %), {} false lines; line type right: {:.1} % of the {} found lines seen over >= 20 m (below), {:.1} % of the {} seen over less (behind other vehicles)\n\n| true \\ found | continuous | dashed | merge | double |\n|---|---|---|---|---|\n",
            self.scenes,
            self.lines,
            self.matched,
            100.0 * self.matched as f64 / self.lines.max(1) as f64,
            self.false_lines,
            100.0 * self.type_accuracy(),
            self.confusion.iter().flatten().sum::<usize>(),
            100.0 * self.short_type_accuracy().0,
            self.short_type_accuracy().1,
        );
        let names = LineType::ALL.map(|t| t.name());
        s += &matrix_rows(&names, &self.confusion);
        let m = |v: &[f64], unit: &str| {
            RigReport::median(v).map_or("n/a".to_string(), |x| {
                format!("{x:.3} {unit} ({} scenes)", v.len())
            })
        };
        s += &format!(
            "\nego-lane offset error, median: {}; pitch error, median: {}\n",
            m(&self.offset_errors, "m"),
            m(&self.pitch_errors, "deg")
        );
        s += &road_table(&self.roads, "scenes");
        s
    }
}

/// A road-type confusion table as markdown, with the share right.
fn road_table(roads: &[[usize; 4]; 4], unit: &str) -> String {
    let right: usize = (0..4).map(|k| roads[k][k]).sum();
    let all: usize = roads.iter().flatten().sum();
    let mut s = format!(
        "\nroad type right: {:.1} % of {all} {unit}\n\n| true \\ found | one-way | two-way | highway | unknown |\n|---|---|---|---|---|\n",
        100.0 * right as f64 / all.max(1) as f64
    );
    let names = RoadType::ALL.map(|t| t.name());
    s += &matrix_rows(&names[..3], &roads[..3]);
    s
}

/// Markdown rows of a confusion matrix, one a true class named by `names`.
fn matrix_rows(names: &[&str], rows: &[[usize; 4]]) -> String {
    names
        .iter()
        .zip(rows)
        .map(|(n, c)| format!("| {n} | {} | {} | {} | {} |\n", c[0], c[1], c[2], c[3]))
        .collect()
}

fn road_index(t: RoadType) -> usize {
    RoadType::ALL.iter().position(|&x| x == t).unwrap_or(3)
}

/// Renders `scenes` rig scenes (1280x720, seeded by `seed`) and runs the detector on `ctx`
/// with each scene's camera at the rig's nominal pitch, 6° (the true one varies 4-8°, as a
/// car pitches): the bird's-eye view is then skewed, and the pitch comes from the image
/// vanishing point of the ego lane, as IVVI computes it.
pub fn evaluate_rig(
    ctx: &Context,
    scenes: usize,
    seed: u64,
    params: &LaneParams,
    mut each: impl FnMut(&super::rig::RigScene, &Lanes),
) -> Result<RigReport> {
    use rand::SeedableRng;
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let mut r = RigReport::default();
    for _ in 0..scenes {
        let scene = super::rig::render(&mut rng, 1280, 720)?;
        let mut nominal = scene.camera;
        nominal.pose.pitch = super::rig::NOMINAL_PITCH_DEG.to_radians();
        let det = LaneDetector::new(ctx, &nominal, *params)?;
        let (lanes, _) = det.detect_repitched(&scene.image, REPITCH_DEG)?;
        r.scenes += 1;
        let visible: Vec<usize> = (0..scene.lines.len())
            .filter(|&i| scene.lines[i].x.abs() < params.half_width_m - 0.5)
            .collect();
        r.lines += visible.len();
        let mut used = vec![false; lanes.lines.len()];
        for &i in &visible {
            let t = &scene.lines[i];
            let best = lanes
                .lines
                .iter()
                .enumerate()
                .filter(|(j, l)| !used[*j] && (l.near.x - t.x).abs() < 0.5)
                .min_by(|a, b| {
                    (a.1.near.x - t.x)
                        .abs()
                        .total_cmp(&(b.1.near.x - t.x).abs())
                });
            if let Some((j, l)) = best {
                used[j] = true;
                r.matched += 1;
                let k = |x: LineType| LineType::ALL.iter().position(|&y| y == x).unwrap();
                let table = if scene.seen_m[i] >= 20.0 {
                    &mut r.confusion
                } else {
                    &mut r.confusion_short
                };
                table[k(t.kind)][k(l.kind)] += 1;
            }
        }
        r.false_lines += used.iter().filter(|u| !**u).count();
        let (l, rt) = (
            &scene.lines[scene.ego_left],
            &scene.lines[scene.ego_left + 1],
        );
        if let Some(o) = lanes.offset_m {
            r.offset_errors.push((o - -(l.x + rt.x) / 2.0).abs());
        }
        if let Some(p) = lanes.pitch_deg {
            r.pitch_errors
                .push((p - scene.camera.pose.pitch.to_degrees()).abs());
        }
        r.roads[road_index(scene.road_type)][road_index(road_type(&lanes, params))] += 1;
        each(&scene, &lanes);
    }
    Ok(r)
}

/// The departure warnings on the rig's drives ([`evaluate_drives`]).
#[derive(Debug, Clone, Default)]
pub struct DriveReport {
    /// Drives rendered.
    pub drives: usize,
    /// Frames.
    pub frames: usize,
    /// Manoeuvres due a warning (lane changes with the indicator off, drifts over an edge).
    pub due: usize,
    /// ... warned at least 0.5 s before the crossing.
    pub in_time: usize,
    /// ... warned later (up to 0.5 s after the crossing).
    pub late: usize,
    /// How long before the crossing the first warning came, seconds, of the warned ones.
    pub lead_s: Vec<f64>,
    /// Lane changes with the indicator on (no warning due).
    pub intended: usize,
    /// ... warned all the same.
    pub intended_warned: usize,
    /// Warnings (runs of warned frames on one side) that belong to no manoeuvre.
    pub false_alarms: usize,
    /// |tracked - true| offset of the camera from its lane's centre at the car, metres, on
    /// every frame with a track.
    pub offset_errors: Vec<f64>,
    /// `roads[true][found]`: the tracked road type of every frame.
    pub roads: [[usize; 4]; 4],
}

impl DriveReport {
    /// False alarms per 1000 frames.
    pub fn false_per_1000(&self) -> f64 {
        1000.0 * self.false_alarms as f64 / self.frames.max(1) as f64
    }

    /// The report as markdown.
    pub fn text(&self) -> String {
        let lead = RigReport::median(&self.lead_s).map_or("n/a".into(), |x| format!("{x:.2} s"));
        let off = RigReport::median(&self.offset_errors)
            .map_or("n/a".into(), |x| format!("{:.0} mm", 1000.0 * x));
        let mut s = format!(
            "{} drives, {} frames\n\n| warnings due | warned >= 0.5 s before | late | missed | median lead | lane changes, indicator on | warned | false alarms | per 1000 frames |\n|---|---|---|---|---|---|---|---|---|\n| {} | {} | {} | {} | {lead} | {} | {} | {} | {:.2} |\n\ntracked offset error, median: {off}\n",
            self.drives,
            self.frames,
            self.due,
            self.in_time,
            self.late,
            self.due - self.in_time - self.late,
            self.intended,
            self.intended_warned,
            self.false_alarms,
            self.false_per_1000()
        );
        s += &road_table(&self.roads, "frames");
        s
    }
}

/// A frame of a rig drive as [`evaluate_drives`] tracks it.
#[derive(Debug, Clone, Copy)]
pub struct DriveFrame<'a> {
    /// The drive.
    pub drive: &'a Drive,
    /// The drive's index in the run.
    pub index: usize,
    /// The frame's index in the drive.
    pub frame: usize,
    /// The rendered frame.
    pub image: &'a Image<u8>,
    /// The detector's lanes.
    pub lanes: &'a Lanes,
    /// The camera they were found with (the re-pitched one).
    pub camera: &'a Camera,
    /// The tracker's update.
    pub update: &'a super::TrackUpdate,
}

/// Renders `drives` rig drives of `seconds` each (640x360 at 15 frames a second, seeded by
/// `seed`; see [`Drive`]), runs the detector (the drive's camera at the rig's nominal pitch,
/// each frame re-pitched) and a [`LaneTracker`] with the drive's indicator, and scores the
/// warnings. A warning is a run of warned frames on one side (runs less than 1 s apart are
/// one warning, as a warning sounds for about a second); a manoeuvre's warning is the first
/// on its side that starts between 3 s before and 0.5 s after its crossing; warnings that
/// start outside every manoeuvre's window (3 s before to 1.5 s after its crossing, on its
/// side) are false alarms. `each` sees every frame as it is tracked.
pub fn evaluate_drives(
    ctx: &Context,
    drives: usize,
    seconds: f64,
    seed: u64,
    params: &LaneParams,
    track: &TrackParams,
    mut each: impl FnMut(&DriveFrame<'_>),
) -> Result<DriveReport> {
    use rand::SeedableRng;
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let mut r = DriveReport::default();
    let fps = 15.0;
    for index in 0..drives {
        let drive = Drive::random(&mut rng, seconds, fps, 640, 360, track.vehicle_half_width_m)?;
        let mut nominal = drive.camera;
        nominal.pose.pitch = super::rig::NOMINAL_PITCH_DEG.to_radians();
        let det = LaneDetector::new(ctx, &nominal, *params)?;
        let mut tracker = LaneTracker::new(*track, *params)?;
        let mut warned = Vec::with_capacity(drive.frames);
        for i in 0..drive.frames {
            let image = drive.frame(i)?;
            let (lanes, camera) = det.detect_repitched(&image, REPITCH_DEG)?;
            let u = tracker.update(&lanes, 1.0 / fps, drive.indicator[i])?;
            each(&DriveFrame {
                drive: &drive,
                index,
                frame: i,
                image: &image,
                lanes: &lanes,
                camera: &camera,
                update: &u,
            });
            warned.push(u.departure.map(|d| d.side));
            if let Some(t) = u.lane {
                let x = drive.x[i];
                let lw = drive.road.lane_width;
                // The true offset from the centre of the lane the camera is in.
                let k = (x / lw - 0.5).round();
                r.offset_errors
                    .push((t.offset_m - (x - (k + 0.5) * lw)).abs());
            }
            r.roads[road_index(drive.road.road_type)][road_index(u.road_type)] += 1;
        }
        r.drives += 1;
        r.frames += drive.frames;
        // Warnings: runs of warned frames on one side, those less than a second apart
        // taken as one (a warning sounds for a second): (side, first frame's time).
        let mut runs: Vec<(Side, f64)> = Vec::new();
        let mut last: Option<(Side, f64)> = None;
        for (i, w) in warned.iter().enumerate() {
            let t = i as f64 / fps;
            if let Some(side) = *w {
                if last.is_none_or(|(s, tl)| s != side || t - tl > 1.0) {
                    runs.push((side, t));
                }
                last = Some((side, t));
            }
        }
        let mut explained = vec![false; runs.len()];
        for e in &drive.events {
            let c = e.crossing_s;
            let first = runs
                .iter()
                .enumerate()
                .find(|(_, (side, t))| *side == e.side && (c - 3.0..=c + 0.5).contains(t));
            for (j, (side, t)) in runs.iter().enumerate() {
                if *side == e.side && (c - 3.0..=c + 1.5).contains(t) {
                    explained[j] = true;
                }
            }
            if e.should_warn {
                r.due += 1;
                if let Some((_, (_, t))) = first {
                    let lead = c - t;
                    r.lead_s.push(lead);
                    if lead >= 0.5 {
                        r.in_time += 1;
                    } else {
                        r.late += 1;
                    }
                }
            } else if e.kind == Manoeuvre::LaneChange {
                r.intended += 1;
                if first.is_some() {
                    r.intended_warned += 1;
                }
            }
        }
        r.false_alarms += explained.iter().filter(|x| !**x).count();
    }
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tusimple_score_counts_points_within_the_threshold() {
        let rows: Vec<u32> = (0..10).map(|r| 100 + 10 * r).collect();
        let gt = vec![vec![100; 10], vec![300; 10]];
        // Exact on lane 0, 30 px off on lane 1 (threshold 20 px at 1280), one spurious.
        let pred = vec![vec![100; 10], vec![330; 10], vec![600; 10]];
        let s = score(&pred, &gt, &rows, 1280, |_| true);
        assert_eq!(s.lanes, 2);
        assert!((s.accuracy - 0.5).abs() < 1e-12, "{s:?}");
        assert!((s.false_rate - 2.0 / 3.0).abs() < 1e-12);
        assert!((s.miss_rate - 0.5).abs() < 1e-12);
        // Half the rows kept; 19 px off still counts; at 640 px the threshold halves.
        let near = score(&[vec![119; 10]], &gt[..1], &rows, 1280, |r| r >= 150);
        assert_eq!(near.accuracy, 1.0);
        let small = score(&[vec![115; 10]], &gt[..1], &rows, 640, |_| true);
        assert_eq!(small.accuracy, 0.0);
        // Missing points are wrong; an empty label scores nothing.
        let mut gaps = vec![100; 10];
        gaps[..5].fill(-2);
        let s = score(&[gaps], &gt[..1], &rows, 1280, |_| true);
        assert!((s.accuracy - 0.5).abs() < 1e-12);
        let s = score(&[], &[vec![-2; 10]], &rows, 1280, |_| true);
        assert_eq!(s.lanes, 0);
    }

    #[test]
    fn five_lanes_drop_the_worst() {
        let rows: Vec<u32> = (0..4).map(|r| 10 * r).collect();
        let gt: Vec<Vec<i32>> = (0..5).map(|k| vec![100 * k + 50; 4]).collect();
        let pred: Vec<Vec<i32>> = gt[..4].to_vec();
        let s = score(&pred, &gt, &rows, 1280, |_| true);
        assert_eq!(s.accuracy, 1.0);
        assert_eq!(s.miss_rate, 0.0);
    }
}
