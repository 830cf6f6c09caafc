//! PISALA's evaluation procedure (Section 4) on the synthetic [`rig`]: scoring,
//! the robustness/accuracy tables (Tables 1-2), and the calibration-sensitivity maps
//! (Figures 9-10).
//!
//! # Scoring (as the paper)
//! The detected centre line, mapped to the floor through the detector's (nominal) camera, is
//! compared with the ground truth: `eps_rho` = difference of the distances (mm, the two
//! normals turned the same way), `eps_phi` = angle between the lines (degrees, 0-90). TP when
//! `eps_rho <= 50 mm` and `eps_phi <= 6°`, FP otherwise, N when no line is found. Accuracy
//! classes of the TPs, literally as the paper: high (<= 50 mm and <= 6°), medium (<= 100 mm
//! and <= 12°), low otherwise — degenerate, since a TP is already "high"; so also the strict
//! classes: high <= 10 mm and <= 2°, medium <= 25 mm and <= 5°, low otherwise; and the median
//! and 95th percentile of `eps_rho`, `eps_phi` over the TPs. TP, FP and N are percentages of
//! the images, the accuracy classes percentages of the TPs.
//!
//! Subsets: small (`|psi| <= 10°`, `|Rx| <= 30 mm`: 9 images), medium (`|psi| <= 40°`,
//! `|Rx| <= 90 mm`: 63), large (all 165).
//!
//! # Beside every row
//! The [`baseline`](super::baseline) (black hat, Otsu, largest component, `fitLine`) runs on
//! the same frames in the same run and is scored the same way; on the nominal suite the
//! paper's own figures ([`PAPER_TABLE_1`], [`PAPER_TABLE_2`]) are printed under them.

use super::baseline::{Baseline, BaselineDetection};
use super::rig::{self, Board, Experiment, FloorLine, Geometry, Rig, RigFrame, Suite};
use super::{LineDetection, LineDetector, LineParams, Polarity};
use crate::camera::Camera;
use crate::{Context, Result};

/// One row of the paper's Tables 1-2: subset, images, TP, FP, N (% of images), high,
/// medium, low accuracy (% of TPs).
pub type PaperRow = (&'static str, usize, [f64; 6]);

/// The paper's Table 1 (white background).
pub const PAPER_TABLE_1: [PaperRow; 3] = [
    ("small", 9, [100.0, 0.0, 0.0, 100.0, 0.0, 0.0]),
    ("medium", 63, [100.0, 0.0, 0.0, 74.6, 25.4, 0.0]),
    ("large", 165, [100.0, 0.0, 0.0, 73.33, 24.85, 1.82]),
];

/// The paper's Table 2 (grey stained background).
pub const PAPER_TABLE_2: [PaperRow; 3] = [
    ("small", 9, [100.0, 0.0, 0.0, 88.88, 0.0, 11.11]),
    ("medium", 63, [98.41, 1.59, 0.0, 58.06, 38.71, 3.23]),
    ("large", 165, [91.52, 8.48, 0.0, 45.63, 48.12, 6.25]),
];

/// The paper's row for a suite, board and subset (only the nominal suite on the white and
/// grey boards is the paper's set-up).
pub fn paper_row(suite: Suite, board: Board, subset: &str) -> Option<PaperRow> {
    let table = match (suite, board) {
        (Suite::Nominal, Board::White) => &PAPER_TABLE_1,
        (Suite::Nominal, Board::Grey) => &PAPER_TABLE_2,
        _ => return None,
    };
    table.iter().find(|r| r.0 == subset).copied()
}

/// The outcome of one experiment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// No line found.
    None,
    /// A line found: its errors, and whether it is a TP.
    Found {
        /// Distance error, mm.
        eps_rho: f64,
        /// Angle error, degrees.
        eps_phi: f64,
        /// Within 50 mm and 6°.
        tp: bool,
    },
}

/// Errors of a floor line against the truth: `(eps_rho mm, eps_phi degrees)`.
pub fn errors(found: &FloorLine, truth: &FloorLine) -> (f64, f64) {
    let d = (found.phi_deg - truth.phi_deg).to_radians();
    let same = d.cos() >= 0.0;
    let mut a = (found.phi_deg - truth.phi_deg).rem_euclid(180.0);
    if a > 90.0 {
        a = 180.0 - a;
    }
    let eps_rho = if same {
        (found.rho_mm - truth.rho_mm).abs()
    } else {
        (found.rho_mm + truth.rho_mm).abs()
    };
    (eps_rho, a)
}

/// Scores a detected floor line (or none).
pub fn score(found: Option<FloorLine>, truth: &FloorLine) -> Outcome {
    match found {
        Some(f) if f.rho_mm.is_finite() && f.phi_deg.is_finite() => {
            let (eps_rho, eps_phi) = errors(&f, truth);
            Outcome::Found {
                eps_rho,
                eps_phi,
                tp: eps_rho <= 50.0 && eps_phi <= 6.0,
            }
        }
        _ => Outcome::None,
    }
}

/// The subsets of the paper's tables.
pub const SUBSETS: [&str; 3] = ["small", "medium", "large"];

/// Whether an experiment is in a subset (`"small"`, `"medium"`, `"large"`).
pub fn in_subset(e: &Experiment, subset: &str) -> bool {
    match subset {
        "small" => e.psi_deg.abs() <= 10.0 && e.rx_mm.abs() <= 30.0,
        "medium" => e.psi_deg.abs() <= 40.0 && e.rx_mm.abs() <= 90.0,
        _ => true,
    }
}

/// One row of a table: rates in percent.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "eval", derive(serde::Serialize))]
pub struct Stats {
    /// Images in the subset.
    pub n_images: usize,
    /// True positives, % of images.
    pub tp: f64,
    /// False positives, % of images.
    pub fp: f64,
    /// No line found, % of images.
    pub n: f64,
    /// Paper's high accuracy, % of TPs.
    pub high: f64,
    /// Paper's medium accuracy, % of TPs.
    pub medium: f64,
    /// Paper's low accuracy, % of TPs.
    pub low: f64,
    /// Strict high (<= 10 mm, <= 2°), % of TPs.
    pub strict_high: f64,
    /// Strict medium (<= 25 mm, <= 5°), % of TPs.
    pub strict_medium: f64,
    /// Strict low, % of TPs.
    pub strict_low: f64,
    /// Median eps_rho over TPs, mm.
    pub median_rho_mm: f64,
    /// 95th percentile eps_rho over TPs, mm.
    pub p95_rho_mm: f64,
    /// Median eps_phi over TPs, degrees.
    pub median_phi_deg: f64,
    /// 95th percentile eps_phi over TPs, degrees.
    pub p95_phi_deg: f64,
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let k = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    v[k]
}

/// The statistics of outcomes.
pub fn stats(outcomes: &[Outcome]) -> Stats {
    let n_images = outcomes.len();
    let pct = |k: usize, of: usize| {
        if of == 0 {
            0.0
        } else {
            100.0 * k as f64 / of as f64
        }
    };
    let tps: Vec<(f64, f64)> = outcomes
        .iter()
        .filter_map(|o| match o {
            Outcome::Found {
                eps_rho,
                eps_phi,
                tp: true,
            } => Some((*eps_rho, *eps_phi)),
            _ => None,
        })
        .collect();
    let fp = outcomes
        .iter()
        .filter(|o| matches!(o, Outcome::Found { tp: false, .. }))
        .count();
    let none = outcomes.iter().filter(|o| **o == Outcome::None).count();
    let t = tps.len();
    let class = |r: f64, p: f64, a: (f64, f64), b: (f64, f64)| {
        if r <= a.0 && p <= a.1 {
            0
        } else if r <= b.0 && p <= b.1 {
            1
        } else {
            2
        }
    };
    let mut paper = [0; 3];
    let mut strict = [0; 3];
    for &(r, p) in &tps {
        paper[class(r, p, (50.0, 6.0), (100.0, 12.0))] += 1;
        strict[class(r, p, (10.0, 2.0), (25.0, 5.0))] += 1;
    }
    let mut rho: Vec<f64> = tps.iter().map(|x| x.0).collect();
    let mut phi: Vec<f64> = tps.iter().map(|x| x.1).collect();
    Stats {
        n_images,
        tp: pct(t, n_images),
        fp: pct(fp, n_images),
        n: pct(none, n_images),
        high: pct(paper[0], t),
        medium: pct(paper[1], t),
        low: pct(paper[2], t),
        strict_high: pct(strict[0], t),
        strict_medium: pct(strict[1], t),
        strict_low: pct(strict[2], t),
        median_rho_mm: percentile(&mut rho, 0.5),
        p95_rho_mm: percentile(&mut rho, 0.95),
        median_phi_deg: percentile(&mut phi, 0.5),
        p95_phi_deg: percentile(&mut phi, 0.95),
    }
}

/// The detector parameters the evaluation uses for a suite: the defaults with the rig's line
/// width, and either polarity for the colours suite (bright paint on a darker floor).
pub fn detector_params(suite: Suite, geometry: &Geometry) -> LineParams {
    LineParams {
        line_width_mm: geometry.line_width_mm,
        polarity: if suite == Suite::Colours {
            Polarity::Either
        } else {
            Polarity::Dark
        },
        ..Default::default()
    }
}

/// The floor line of a detection's centre.
pub fn centre_on_floor(d: &LineDetection) -> Option<FloorLine> {
    d.centre.map(floor_line)
}

/// Renders `exps` with `render` on every core, in order.
pub fn render_all(
    exps: &[Experiment],
    render: &(dyn Fn(&Experiment) -> RigFrame + Sync),
) -> Vec<RigFrame> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let chunk = exps.len().div_ceil(threads).max(1);
    std::thread::scope(|s| {
        let handles: Vec<_> = exps
            .chunks(chunk)
            .map(|c| s.spawn(move || c.iter().map(render).collect::<Vec<_>>()))
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("render thread"))
            .collect()
    })
}

/// One suite on one board.
#[derive(Debug, Clone)]
pub struct SuiteRun {
    /// The suite.
    pub suite: Suite,
    /// The board.
    pub board: Board,
    /// The rig's geometry.
    pub geometry: Geometry,
    /// The 165 experiments.
    pub experiments: Vec<Experiment>,
    /// The detections, in the same order.
    pub detections: Vec<LineDetection>,
    /// The outcomes, in the same order.
    pub outcomes: Vec<Outcome>,
    /// The baseline's results on the same frames.
    pub baseline: Vec<BaselineDetection>,
    /// The baseline's outcomes.
    pub baseline_outcomes: Vec<Outcome>,
    /// The oracle's outcomes (the true image line through the detector's camera: what a
    /// perfect image measurement scores under the suite's pose errors), for the cell suite;
    /// empty for the others, whose calibration is exact.
    pub oracle_outcomes: Vec<Outcome>,
}

fn subset_stats(exps: &[Experiment], outcomes: &[Outcome], subset: &str) -> Stats {
    let o: Vec<Outcome> = exps
        .iter()
        .zip(outcomes)
        .filter(|(e, _)| in_subset(e, subset))
        .map(|(_, o)| *o)
        .collect();
    stats(&o)
}

impl SuiteRun {
    /// The detector's statistics of a subset (`"small"`, `"medium"`, `"large"`).
    pub fn stats(&self, subset: &str) -> Stats {
        subset_stats(&self.experiments, &self.outcomes, subset)
    }

    /// The baseline's statistics of a subset.
    pub fn baseline_stats(&self, subset: &str) -> Stats {
        subset_stats(&self.experiments, &self.baseline_outcomes, subset)
    }

    /// The oracle's statistics of a subset (`None` outside the cell suite).
    pub fn oracle_stats(&self, subset: &str) -> Option<Stats> {
        (!self.oracle_outcomes.is_empty())
            .then(|| subset_stats(&self.experiments, &self.oracle_outcomes, subset))
    }
}

/// Runs one suite on one board of the [`Geometry::LOW`] rig (see [`run_rig`]).
pub fn run_suite(
    ctx: &Context,
    suite: Suite,
    board: Board,
    seed: u64,
    progress: &dyn Fn(u64),
) -> Result<SuiteRun> {
    run_rig(ctx, &Rig::new(suite, board, seed), progress)
}

/// Runs a rig's suite: renders the 165 frames, detects (one submission), runs the baseline
/// on the same frames, scores both. `progress` is called once with the frame count.
pub fn run_rig(ctx: &Context, r: &Rig, progress: &dyn Fn(u64)) -> Result<SuiteRun> {
    let exps = rig::experiments();
    let frames = render_all(&exps, &|e| r.frame(e));
    let params = detector_params(r.suite(), r.geometry());
    let cam = r.calibrated_camera();
    let det = LineDetector::new(ctx, &cam, params)?;
    let imgs: Vec<_> = frames.iter().map(|f| &f.image).collect();
    let detections = det.detect_batch(&imgs)?;
    let base = Baseline::new(ctx, &cam, &params)?;
    let baseline = imgs
        .iter()
        .map(|f| base.detect(f))
        .collect::<Result<Vec<_>>>()?;
    progress(frames.len() as u64);
    let outcomes = frames
        .iter()
        .zip(&detections)
        .map(|(f, d)| score(centre_on_floor(d), &f.truth))
        .collect();
    let baseline_outcomes = frames
        .iter()
        .zip(&baseline)
        .map(|(f, b)| score(b.centre.map(floor_line), &f.truth))
        .collect();
    let oracle_outcomes = if r.suite() == Suite::Cell {
        frames
            .iter()
            .map(|f| {
                let o = oracle_on(r.geometry(), &f.experiment, &f.true_camera, &cam);
                score(o, &f.truth)
            })
            .collect()
    } else {
        Vec::new()
    };
    Ok(SuiteRun {
        suite: r.suite(),
        board: r.board(),
        geometry: *r.geometry(),
        experiments: exps,
        detections,
        outcomes,
        baseline,
        baseline_outcomes,
        oracle_outcomes,
    })
}

fn floor_line(c: super::Line) -> FloorLine {
    FloorLine {
        rho_mm: c.rho_mm,
        phi_deg: c.phi_deg,
    }
}

/// Yaw errors of the calibration sweep, degrees.
pub const SWEEP_YAW_DEG: [f64; 5] = [-10.0, -5.0, 0.0, 5.0, 10.0];
/// Pitches of the calibration sweep, degrees.
pub const SWEEP_PITCH_DEG: [f64; 5] = [25.0, 30.0, 35.0, 40.0, 45.0];

/// The calibration sweep (the paper's Figures 9-10) on the grey stained board: `[pitch][yaw]`.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "eval", derive(serde::Serialize))]
pub struct Sweep {
    /// Yaw errors, degrees (columns).
    pub yaw_deg: Vec<f64>,
    /// Pitches, degrees (rows).
    pub pitch_deg: Vec<f64>,
    /// Detector: % TP.
    pub tp: Vec<Vec<f64>>,
    /// Detector: % high (the paper's class, of TPs).
    pub high: Vec<Vec<f64>>,
    /// Detector: % strict high (of TPs).
    pub strict_high: Vec<Vec<f64>>,
    /// Oracle (the true image line through the nominal calibration): % TP.
    pub oracle_tp: Vec<Vec<f64>>,
    /// Oracle: % strict high (of TPs).
    pub oracle_strict_high: Vec<Vec<f64>>,
    /// Baseline: % TP.
    pub baseline_tp: Vec<Vec<f64>>,
    /// Baseline: % strict high (of TPs).
    pub baseline_strict_high: Vec<Vec<f64>>,
}

/// The oracle's floor line for a frame: the true image line (at least 20 px of it in view)
/// mapped through the detector's camera.
pub fn oracle(e: &Experiment, true_camera: &Camera, nominal: &Camera) -> Option<FloorLine> {
    oracle_on(&Geometry::LOW, e, true_camera, nominal)
}

/// [`oracle`] on a rig of `geometry`.
pub fn oracle_on(
    geometry: &Geometry,
    e: &Experiment,
    true_camera: &Camera,
    nominal: &Camera,
) -> Option<FloorLine> {
    let l = geometry.true_image_line(e, true_camera, 20.0)?;
    let (rho, phi) = nominal.image_line_to_ground(l)?;
    Some(FloorLine {
        rho_mm: rho * 1000.0,
        phi_deg: phi.to_degrees(),
    })
}

/// Runs the calibration sweep on the [`Geometry::LOW`] rig (see [`sweep_on`]).
pub fn sweep(ctx: &Context, seed: u64, progress: &dyn Fn(u64)) -> Result<Sweep> {
    sweep_on(ctx, &Geometry::LOW, seed, progress)
}

/// Runs the calibration sweep on a rig of `geometry`; `progress` is called once a cell with
/// 165.
pub fn sweep_on(
    ctx: &Context,
    geometry: &Geometry,
    seed: u64,
    progress: &dyn Fn(u64),
) -> Result<Sweep> {
    let r = Rig::with_geometry(Suite::Nominal, Board::Grey, seed, *geometry);
    let nominal = r.calibrated_camera();
    let params = detector_params(Suite::Nominal, geometry);
    let det = LineDetector::new(ctx, &nominal, params)?;
    let base = Baseline::new(ctx, &nominal, &params)?;
    let exps = rig::experiments();
    let mut out = Sweep {
        yaw_deg: SWEEP_YAW_DEG.to_vec(),
        pitch_deg: SWEEP_PITCH_DEG.to_vec(),
        tp: vec![],
        high: vec![],
        strict_high: vec![],
        oracle_tp: vec![],
        oracle_strict_high: vec![],
        baseline_tp: vec![],
        baseline_strict_high: vec![],
    };
    for &pitch in &SWEEP_PITCH_DEG {
        let mut rows: [Vec<f64>; 7] = Default::default();
        for &yaw in &SWEEP_YAW_DEG {
            let cam = geometry.camera(pitch, yaw, geometry.camera_height_m, Default::default());
            let frames = render_all(&exps, &|e| r.frame_with(e, &cam));
            let imgs: Vec<_> = frames.iter().map(|f| &f.image).collect();
            let d = det.detect_batch(&imgs)?;
            let o: Vec<Outcome> = frames
                .iter()
                .zip(&d)
                .map(|(f, d)| score(centre_on_floor(d), &f.truth))
                .collect();
            let orc: Vec<Outcome> = frames
                .iter()
                .map(|f| score(oracle_on(geometry, &f.experiment, &cam, &nominal), &f.truth))
                .collect();
            let bo = frames
                .iter()
                .map(|f| {
                    Ok(score(
                        base.detect(&f.image)?.centre.map(floor_line),
                        &f.truth,
                    ))
                })
                .collect::<Result<Vec<_>>>()?;
            let (s, so, sb) = (stats(&o), stats(&orc), stats(&bo));
            rows[0].push(s.tp);
            rows[1].push(s.high);
            rows[2].push(s.strict_high);
            rows[3].push(so.tp);
            rows[4].push(so.strict_high);
            rows[5].push(sb.tp);
            rows[6].push(sb.strict_high);
            progress(frames.len() as u64);
        }
        let [a, b, c, d, e, f, g] = rows;
        out.tp.push(a);
        out.high.push(b);
        out.strict_high.push(c);
        out.oracle_tp.push(d);
        out.oracle_strict_high.push(e);
        out.baseline_tp.push(f);
        out.baseline_strict_high.push(g);
    }
    Ok(out)
}

fn block_title(r: &SuiteRun) -> String {
    let table = match (r.suite, r.board) {
        (Suite::Nominal, Board::White) => "white board (the paper's Table 1)",
        (Suite::Nominal, Board::Grey) => "grey stained board (the paper's Table 2)",
        (_, Board::White) => "white board",
        (_, Board::Grey) => "grey stained board",
        (_, Board::Dark) => "dark floor",
    };
    format!(
        "suite {} — {table}, {} rig",
        r.suite.name(),
        r.geometry.name
    )
}

/// The tables of suite runs as text, in the paper's layout: one block a suite and board, a
/// line each for the detector, the baseline and (nominal suite) the paper a subset.
pub fn tables_text(runs: &[SuiteRun]) -> String {
    let mut s = String::new();
    for r in runs {
        s += &format!(
            "\n== {} ==\n{:<6} {:>4} {:<8} | {:>6} {:>6} {:>6} | {:>6} {:>6} {:>6} | {:>6} {:>6} {:>6} | {:>7} {:>7} {:>6} {:>6}\n",
            block_title(r),
            "subset", "imgs", "method", "TP%", "FP%", "N%", "high", "med", "low", "s-high", "s-med", "s-low",
            "med ρ", "p95 ρ", "med φ", "p95 φ"
        );
        for sub in SUBSETS {
            let mut rows = vec![
                ("detector", r.stats(sub)),
                ("baseline", r.baseline_stats(sub)),
            ];
            rows.extend(r.oracle_stats(sub).map(|o| ("oracle", o)));
            for (k, (name, t)) in rows.into_iter().enumerate() {
                let lead = if k == 0 {
                    format!("{:<6} {:>4}", sub, t.n_images)
                } else {
                    " ".repeat(11)
                };
                s += &format!(
                    "{lead} {name:<8} | {:>6.1} {:>6.1} {:>6.1} | {:>6.1} {:>6.1} {:>6.1} | {:>6.1} {:>6.1} {:>6.1} | {:>5.1}mm {:>5.1}mm {:>5.2}° {:>5.2}°\n",
                    t.tp, t.fp, t.n, t.high, t.medium, t.low, t.strict_high,
                    t.strict_medium, t.strict_low, t.median_rho_mm, t.p95_rho_mm, t.median_phi_deg,
                    t.p95_phi_deg
                );
            }
            if let Some((_, _, p)) = paper_row(r.suite, r.board, sub) {
                s += &format!(
                    "{} {:<8} | {:>6.1} {:>6.1} {:>6.1} | {:>6.1} {:>6.1} {:>6.1} | {:>6} {:>6} {:>6} | {:>7} {:>7} {:>6} {:>6}\n",
                    " ".repeat(11), "paper", p[0], p[1], p[2], p[3], p[4], p[5], "—", "—", "—", "—", "—", "—", "—"
                );
            }
        }
    }
    if runs.iter().any(|r| r.suite == Suite::Cell) {
        s += "\noracle: the true image line mapped through the detector's (nominal) camera, so what a perfect image measurement scores under the cell suite's pose errors.\n";
    }
    if runs.iter().any(|r| r.suite == Suite::Nominal) {
        s += "\npaper: Tables 1-2 of the PISALA paper (a real CMUCAM3 on a robot arm). Its accuracy classes (high <= 50 mm and <= 6°, medium <= 100 mm and <= 12°) make every TP \"high\" by definition, so our high/med/low read 100/0/0 wherever TP > 0; s-high/s-med/s-low are the strict classes (<= 10 mm and 2°, <= 25 mm and 5°).\n";
    }
    s
}

fn stats_csv(t: &Stats) -> String {
    format!(
        "{},{:.2},{:.2},{:.2},{:.2},{:.2},{:.2},{:.2},{:.2},{:.2},{:.2},{:.2},{:.3},{:.3}",
        t.n_images,
        t.tp,
        t.fp,
        t.n,
        t.high,
        t.medium,
        t.low,
        t.strict_high,
        t.strict_medium,
        t.strict_low,
        t.median_rho_mm,
        t.p95_rho_mm,
        t.median_phi_deg,
        t.p95_phi_deg
    )
}

/// The tables as CSV: one row a suite, board, subset and method (`detector`, `baseline`,
/// `oracle` in the cell suite, `paper` in the nominal one; the paper's rows leave the strict
/// classes and the errors empty).
pub fn tables_csv(runs: &[SuiteRun]) -> String {
    let mut s = String::from(
        "geometry,suite,board,subset,method,n_images,tp,fp,n,high,medium,low,strict_high,strict_medium,strict_low,median_rho_mm,p95_rho_mm,median_phi_deg,p95_phi_deg\n",
    );
    for r in runs {
        let lead = format!("{},{},{}", r.geometry.name, r.suite.name(), r.board.name());
        for sub in SUBSETS {
            s += &format!("{lead},{sub},detector,{}\n", stats_csv(&r.stats(sub)));
            s += &format!(
                "{lead},{sub},baseline,{}\n",
                stats_csv(&r.baseline_stats(sub))
            );
            if let Some(o) = r.oracle_stats(sub) {
                s += &format!("{lead},{sub},oracle,{}\n", stats_csv(&o));
            }
            if let Some((_, n, p)) = paper_row(r.suite, r.board, sub) {
                s += &format!(
                    "{lead},{sub},paper,{n},{},{},{},{},{},{},,,,,,,\n",
                    p[0], p[1], p[2], p[3], p[4], p[5]
                );
            }
        }
    }
    s
}

/// (Feature `eval`.) The tables as JSON: `{suite: {board: {subset: {"detector": Stats, "baseline": Stats,
/// "oracle": null | Stats, "paper": null | {"tp", "fp", "n", "high", "medium", "low"}}}}}`.
#[cfg(feature = "eval")]
pub fn tables_json(runs: &[SuiteRun]) -> serde_json::Value {
    let mut root = serde_json::Map::new();
    for r in runs {
        let suite = root
            .entry(r.suite.name())
            .or_insert_with(|| serde_json::Value::Object(Default::default()));
        let mut subs = serde_json::Map::new();
        for sub in SUBSETS {
            let paper = paper_row(r.suite, r.board, sub).map(|(_, _, p)| {
                serde_json::json!({"tp": p[0], "fp": p[1], "n": p[2], "high": p[3], "medium": p[4], "low": p[5]})
            });
            subs.insert(
                sub.to_string(),
                serde_json::json!({
                    "detector": serde_json::to_value(r.stats(sub)).expect("plain numbers"),
                    "baseline": serde_json::to_value(r.baseline_stats(sub)).expect("plain numbers"),
                    "oracle": r.oracle_stats(sub).map(|o| serde_json::to_value(o).expect("plain numbers")),
                    "paper": paper,
                }),
            );
        }
        suite
            .as_object_mut()
            .expect("object")
            .insert(r.board.name().to_string(), serde_json::Value::Object(subs));
    }
    serde_json::Value::Object(root)
}

/// One line a failure (an FP or N) of the detector and of the baseline:
/// `method suite board #index Rx psi: outcome`.
pub fn failures_text(runs: &[SuiteRun]) -> String {
    let mut s = String::new();
    for r in runs {
        for (method, outcomes) in [
            ("detector", &r.outcomes),
            ("baseline", &r.baseline_outcomes),
        ] {
            for (e, o) in r.experiments.iter().zip(outcomes.iter()) {
                let what = match o {
                    Outcome::Found { tp: true, .. } => continue,
                    Outcome::Found {
                        eps_rho, eps_phi, ..
                    } => format!("FP eps_rho {eps_rho:.1} mm, eps_phi {eps_phi:.1}°"),
                    Outcome::None => "N (no line)".to_string(),
                };
                s += &format!(
                    "{method} {} {} {} #{} Rx {:+} mm psi {:+}°: {what}\n",
                    r.geometry.name,
                    r.suite.name(),
                    r.board.name(),
                    e.index,
                    e.rx_mm,
                    e.psi_deg
                );
            }
        }
    }
    s
}

/// The sweep's maps as CSV.
pub fn sweep_csv(s: &Sweep) -> String {
    let mut out = String::from(
        "pitch_deg,yaw_error_deg,tp,high,strict_high,oracle_tp,oracle_strict_high,baseline_tp,baseline_strict_high\n",
    );
    for (i, p) in s.pitch_deg.iter().enumerate() {
        for (j, y) in s.yaw_deg.iter().enumerate() {
            out += &format!(
                "{p},{y},{:.2},{:.2},{:.2},{:.2},{:.2},{:.2},{:.2}\n",
                s.tp[i][j],
                s.high[i][j],
                s.strict_high[i][j],
                s.oracle_tp[i][j],
                s.oracle_strict_high[i][j],
                s.baseline_tp[i][j],
                s.baseline_strict_high[i][j]
            );
        }
    }
    out
}

fn sweep_block(s: &Sweep, title: &str, maps: [&[Vec<f64>]; 3]) -> String {
    let mut out = format!("\n== {title} ==\n{:>8}", "pitch");
    for y in &s.yaw_deg {
        out += &format!(" {:>17}", format!("yaw {y:+}°"));
    }
    out += "\n";
    for (i, p) in s.pitch_deg.iter().enumerate() {
        out += &format!("{:>7}°", p);
        for ((a, b), c) in maps[0][i].iter().zip(&maps[1][i]).zip(&maps[2][i]) {
            out += &format!(" {:>17}", format!("{a:.1}/{b:.1}/{c:.1}"));
        }
        out += "\n";
    }
    out
}

/// The sweep as text: detector, baseline and oracle side by side.
pub fn sweep_text(s: &Sweep) -> String {
    let mut out = sweep_block(
        s,
        "calibration sweep, grey stained board: % TP (detector/baseline/oracle), rows pitch, columns yaw error",
        [&s.tp, &s.baseline_tp, &s.oracle_tp],
    );
    out += &sweep_block(
        s,
        "% strict high of TPs (detector/baseline/oracle); the paper's % high is 100 wherever TP > 0",
        [&s.strict_high, &s.baseline_strict_high, &s.oracle_strict_high],
    );
    out
}

/// The font the heat maps are drawn with (DejaVu Sans, bundled: CI machines have no fonts).
#[cfg(feature = "eval")]
const FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

/// (Feature `eval`.) Writes a map of the sweep (`values[pitch][yaw]`, percent) as a PNG heat map in the
/// paper's form: yaw error on the x axis, true pitch on the y axis (rising upwards), the value
/// printed in each cell, a title, and a colour bar from dark blue (0 %) to yellow (100 %).
#[cfg(feature = "eval")]
pub fn heat_map(path: &std::path::Path, title: &str, s: &Sweep, values: &[Vec<f64>]) -> Result<()> {
    use plotters::prelude::*;
    let rows = values.len();
    let cols = values.first().map_or(0, |r| r.len());
    if rows == 0 || cols == 0 || rows != s.pitch_deg.len() || cols != s.yaw_deg.len() {
        return Err(crate::Error::invalid(
            "values",
            "the map must have a value for every pitch and yaw of the sweep",
        ));
    }
    let err = |e: String| crate::Error::Io(format!("{}: {e}", path.display()));
    plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
        .map_err(|_| err("the bundled font does not load".into()))?;
    let colour = |v: f64| {
        // Dark blue, teal, green, yellow (a viridis-like ramp).
        let stops = [
            (68.0, 1.0, 84.0),
            (33.0, 145.0, 140.0),
            (94.0, 201.0, 98.0),
            (253.0, 231.0, 37.0),
        ];
        let t = (v / 100.0).clamp(0.0, 1.0) * 3.0;
        let k = (t.floor() as usize).min(2);
        let f = t - k as f64;
        let (a, b) = (stops[k], stops[k + 1]);
        let mix = |x: f64, y: f64| (x + (y - x) * f).round() as u8;
        RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
    };
    // Drawn into memory, then written atomically: an interrupted run never leaves half a PNG.
    let (w, h) = (620u32, 480u32);
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
        let (left, right) = root.split_horizontally(520);
        let yaw = s.yaw_deg.clone();
        let pitch = s.pitch_deg.clone();
        let mut chart = ChartBuilder::on(&left)
            .caption(title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(45)
            .y_label_area_size(55)
            .build_cartesian_2d(0f64..cols as f64, 0f64..rows as f64)
            .map_err(|e| err(e.to_string()))?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(cols * 2 + 1)
            .y_labels(rows * 2 + 1)
            .x_label_formatter(&|x| {
                let k = x.floor() as usize;
                if (x - k as f64 - 0.5).abs() < 1e-6 && k < yaw.len() {
                    format!("{:+}°", yaw[k])
                } else {
                    String::new()
                }
            })
            .y_label_formatter(&|y| {
                let k = y.floor() as usize;
                if (y - k as f64 - 0.5).abs() < 1e-6 && k < pitch.len() {
                    format!("{}°", pitch[k])
                } else {
                    String::new()
                }
            })
            .x_desc("yaw calibration error α")
            .y_desc("true pitch β")
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 15))
            .draw()
            .map_err(|e| err(e.to_string()))?;
        for (i, row) in values.iter().enumerate() {
            for (j, &v) in row.iter().enumerate() {
                let (x, y) = (j as f64, i as f64);
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x, y), (x + 1.0, y + 1.0)],
                        colour(v).filled(),
                    )))
                    .map_err(|e| err(e.to_string()))?;
                let ink = if v > 60.0 { BLACK } else { WHITE };
                let style = TextStyle::from(("sans-serif", 16).into_font())
                    .color(&ink)
                    .pos(plotters::style::text_anchor::Pos::new(
                        plotters::style::text_anchor::HPos::Center,
                        plotters::style::text_anchor::VPos::Center,
                    ));
                chart
                    .draw_series(std::iter::once(Text::new(
                        format!("{v:.1}"),
                        (x + 0.5, y + 0.5),
                        style,
                    )))
                    .map_err(|e| err(e.to_string()))?;
            }
        }
        // The colour bar, 0 % at the bottom.
        let (bar_top, bar_bottom) = (40i32, 435i32);
        for k in bar_top..bar_bottom {
            let v = 100.0 * (bar_bottom - 1 - k) as f64 / (bar_bottom - bar_top - 1) as f64;
            right
                .draw(&Rectangle::new([(10, k), (35, k + 1)], colour(v).filled()))
                .map_err(|e| err(e.to_string()))?;
        }
        for v in [0, 25, 50, 75, 100] {
            let y = bar_bottom - 1 - (v * (bar_bottom - bar_top - 1) / 100);
            right
                .draw(&Text::new(
                    format!("{v} %"),
                    (40, y - 7),
                    ("sans-serif", 13),
                ))
                .map_err(|e| err(e.to_string()))?;
        }
        root.present().map_err(|e| err(e.to_string()))?;
    }
    let px = rgb.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect();
    crate::Image::<[u8; 3]>::from_vec(w, h, px)?.save(path)
}
