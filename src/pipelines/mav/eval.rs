//! The evaluation: the paper's two experiments on the rig ([`run_experiment`]), in the
//! paper's table layout beside its figures, and real UAV images of power lines (PLDU,
//! [`run_pldu`]), beside the baseline ([`super::baseline`]) in the same run.
//!
//! **Rig rule.** A frame counts when under its truth at least 80 px of the line are in view.
//! *Detected*: the branch reports a line. *Direction*: the reported line is within 5° of the
//! true one and within 10 px of it at the reference point ([`place_error`]: the point of
//! the true line nearest the centre column of the reference row). Both as a share of the frames
//! that count; the median angle and offset errors are over the detected frames. The first
//! frame of each sequence has no previous frame, so the motion branch and the fusion's
//! motion part see one pair fewer a sequence (as the paper's recorded sets).
//!
//! **PLDU rule.** The mask's lines are its 8-connected components of at least 40 px (each
//! wire's outline), components on one line (within 3° and 4 px) joined. The masks draw both
//! outlines of a wire, so a point between them is on the wire (distance 0) and a point
//! outside is at its distance from the nearest outline pixel. A found line lies *on* a true
//! line when its points (every 2 px of its length) are at a mean distance of at most 3 px
//! from that wire and its direction is within 5° of the wire's fit. Per image: is the followed line on a true line, and how many true lines some merged
//! line lies on. Images with an even file number are the design half (thresholds were set
//! on them), odd numbers the report half.

use super::baseline::baseline_line;
use super::rig::{sequence, Experiment, RigFrame, RigParams};
use super::{
    angle_between, choose_gap, edge_line, fuse, motion_line, BranchResult, ColourFilter,
    EdgeParams, LineScore, LineSeg, MavParams, MergedLine,
};
use crate::{Context, Error, Image, Result};
use glam::DVec2;
use std::path::Path;

/// The paper's figures: (detected %, direction %) for the edge and motion branches.
pub fn paper_figures(exp: Experiment) -> [(f64, f64); 2] {
    match exp {
        Experiment::Ground => [(97.8, 93.1), (9.8, 6.9)],
        Experiment::Hanging => [(29.0, 24.4), (40.3, 36.6)],
    }
}

/// The rows of a rig table. "motion" is the default method
/// ([`super::MotionMethod::FloorParallax`]); "motion, paper's stereo" is the paper's
/// rectified StereoBM ([`super::MotionMethod::Stereo`]) on the same pairs.
pub const RIG_ROWS: [&str; 7] = [
    "edge",
    "edge, no dilation",
    "edge, grey Canny only",
    "motion",
    "motion, paper's stereo",
    "fused",
    "baseline",
];

/// One row's tally.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Tally {
    /// Frames that count (the line in view).
    pub frames: usize,
    /// Frames with a line reported.
    pub detected: usize,
    /// ... with the right direction and place.
    pub direction: usize,
    /// Angle errors of the detected frames, degrees.
    pub angle_err: Vec<f64>,
    /// Place errors ([`place_error`]) of the detected frames, px.
    pub offset_err: Vec<f64>,
    /// Frames without the line in view where a line was reported anyway.
    pub false_lines: usize,
    /// Frames without the line in view.
    pub empty_frames: usize,
}

/// The median, NaN for none.
fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        crate::pipelines::median_in_place(&mut v.to_vec())
    }
}

impl Tally {
    /// Detected, % of the frames that count.
    pub fn detected_pct(&self) -> f64 {
        100.0 * self.detected as f64 / self.frames.max(1) as f64
    }
    /// Right direction, %.
    pub fn direction_pct(&self) -> f64 {
        100.0 * self.direction as f64 / self.frames.max(1) as f64
    }
    /// Median angle error, degrees.
    pub fn median_angle(&self) -> f64 {
        median(&self.angle_err)
    }
    /// Median place error, px.
    pub fn median_offset(&self) -> f64 {
        median(&self.offset_err)
    }

    /// Adds one frame's outcome.
    pub fn add(
        &mut self,
        found: Option<&LineSeg>,
        truth: Option<&LineSeg>,
        w: u32,
        h: u32,
        reference_row: f64,
    ) {
        let Some(t) = truth else {
            self.empty_frames += 1;
            self.false_lines += found.is_some() as usize;
            return;
        };
        self.frames += 1;
        let Some(f) = found else { return };
        self.detected += 1;
        let da = angle_between(f.angle_deg(), t.angle_deg());
        let dx = place_error(f, t, w, h, reference_row);
        self.angle_err.push(da);
        self.offset_err.push(dx);
        if da <= 5.0 && dx <= 10.0 {
            self.direction += 1;
        }
    }
}

/// How far `found` lies from `truth`, px: the distance from `found` of the point of `truth`
/// nearest the frame's reference point (the centre column on the reference row). For a
/// steep line this is the offset at the reference row times `cos θ`; unlike that offset it
/// stays meaningful for lines across the view.
pub fn place_error(found: &LineSeg, truth: &LineSeg, w: u32, h: u32, reference_row: f64) -> f64 {
    let r = DVec2::new((w as f64 - 1.0) / 2.0, reference_row * (h as f64 - 1.0));
    let u = truth.direction();
    let p = DVec2::new(truth.x1, truth.y1);
    let q = p + u * (r - p).dot(u);
    found.distance(q)
}

/// An experiment's run: one tally a row of [`RIG_ROWS`].
#[derive(Debug, Clone, PartialEq)]
pub struct ExperimentRun {
    /// Which experiment.
    pub experiment: Experiment,
    /// The rig's seed.
    pub seed: u64,
    /// Sequences rendered.
    pub sequences: usize,
    /// The tallies, in the order of [`RIG_ROWS`].
    pub rows: Vec<Tally>,
    /// How the fusion chose, counted.
    pub fused_from: [usize; 5],
}

/// The follower's parameters for an experiment (the colour of its line).
pub fn experiment_params(exp: Experiment) -> MavParams {
    let mut p = MavParams::default();
    p.edge.colour = exp.colour();
    p
}

/// Runs every branch on `sequences` sequences of the rig (seeded), one sequence in memory
/// at a time; `progress` gets the frames done.
pub fn run_experiment(
    ctx: &Context,
    exp: Experiment,
    seed: u64,
    sequences: usize,
    rig: &RigParams,
    progress: &dyn Fn(usize),
) -> Result<ExperimentRun> {
    let p = experiment_params(exp);
    let no_dilation = EdgeParams {
        dilate_px: 0,
        ..p.edge
    };
    let grey_only = EdgeParams {
        saturation_edges: false,
        ..p.edge
    };
    let mut paper = p;
    paper.motion.method = super::MotionMethod::Stereo;
    let mut rows = vec![Tally::default(); RIG_ROWS.len()];
    let mut fused_from = [0usize; 5];
    let (w, h) = (rig.width, rig.height);
    let rr = p.tail.reference_row;
    let mut done = 0;
    for s in 0..sequences {
        let frames: Vec<RigFrame> = sequence(exp, seed, s, rig)?;
        let mut flow_per_frame = None;
        for (i, fr) in frames.iter().enumerate() {
            let truth = fr.truth.as_ref();
            let edge = edge_line(ctx, &fr.image, &p.edge, &p.tail)?;
            let nd = edge_line(ctx, &fr.image, &no_dilation, &p.tail)?;
            let go = edge_line(ctx, &fr.image, &grey_only, &p.tail)?;
            let (motion, stereo) = if i > 0 {
                let k = choose_gap(&p.motion, flow_per_frame, i);
                let m = motion_line(ctx, &frames[i - k].image, &fr.image, &p, true)?;
                let st = motion_line(ctx, &frames[i - k].image, &fr.image, &paper, false)?;
                if m.matches > 0 {
                    flow_per_frame = Some(m.median_flow_px / k as f64);
                }
                (Some(m), Some(st))
            } else {
                (None, None)
            };
            let base = baseline_line(ctx, &fr.image, (p.edge.canny_low, p.edge.canny_high))?;
            let seg = |b: &BranchResult| b.best.map(|m| m.seg);
            rows[0].add(seg(&edge).as_ref(), truth, w, h, rr);
            rows[1].add(seg(&nd).as_ref(), truth, w, h, rr);
            rows[2].add(seg(&go).as_ref(), truth, w, h, rr);
            for (row, m) in [(3, &motion), (4, &stereo)] {
                rows[row].add(
                    m.as_ref().and_then(|m| seg(&m.motion)).as_ref(),
                    truth,
                    w,
                    h,
                    rr,
                );
            }
            let fused = match &motion {
                Some(m) => fuse(&edge, m, w, h, &p.tail),
                None => edge.best.map(|e| (e, super::FusedFrom::Edge)),
            };
            match fused {
                Some((_, from)) => fused_from[from as usize] += 1,
                None => fused_from[4] += 1,
            }
            rows[5].add(fused.map(|f| f.0.seg).as_ref(), truth, w, h, rr);
            rows[6].add(seg(&base).as_ref(), truth, w, h, rr);
            done += 1;
            progress(done);
        }
    }
    Ok(ExperimentRun {
        experiment: exp,
        seed,
        sequences,
        rows,
        fused_from,
    })
}

/// The rig tables as text, in the paper's layout (True/False counts with shares), ours
/// beside the paper's.
pub fn experiment_text(r: &ExperimentRun) -> String {
    let paper = paper_figures(r.experiment);
    let mut s =
        format!(
        "Experiment {} ({}): {} sequences, seed {}, {} frames with the line in view (paper: {})\n",
        if r.experiment == Experiment::Ground { 1 } else { 2 },
        r.experiment.name(),
        r.sequences,
        r.seed,
        r.rows[0].frames,
        r.experiment.paper_frames()
    );
    s += &format!(
        "{:<24} {:>16} {:>16} {:>12} {:>12} {:>10} {:>16}\n",
        "branch", "detected", "direction", "med |dθ| °", "med place px", "paper", "false (no line)"
    );
    for (name, t) in RIG_ROWS.iter().zip(&r.rows) {
        let pp = match *name {
            "edge" => format!("{:.1}/{:.1}", paper[0].0, paper[0].1),
            "motion" | "motion, paper's stereo" => {
                format!("{:.1}/{:.1}", paper[1].0, paper[1].1)
            }
            _ => "-".into(),
        };
        s += &format!(
            "{:<24} {:>7} ({:>5.1}%) {:>7} ({:>5.1}%) {:>12.2} {:>12.1} {:>10} {:>9}/{:<6}\n",
            name,
            t.detected,
            t.detected_pct(),
            t.direction,
            t.direction_pct(),
            t.median_angle(),
            t.median_offset(),
            pp,
            t.false_lines,
            t.empty_frames
        );
    }
    let f = r.fused_from;
    s += &format!(
        "fusion chose: agreement {}, joint {}, edge {}, motion {}, none {}\n",
        f[0], f[1], f[2], f[3], f[4]
    );
    s
}

/// A true line of a mask: its pixels, the fit, and its extent across the fit.
#[derive(Debug, Clone, PartialEq)]
pub struct TrueLine {
    /// Its mask pixels.
    pub pixels: Vec<(u32, u32)>,
    /// The orthogonal fit, between its extreme projections.
    pub seg: LineSeg,
    /// Per 1-px step along the fit (from its first end): the smallest and largest signed
    /// distance across the fit of the pixels there (the wire between its two outlines).
    pub across: Vec<Option<(f64, f64)>>,
}

impl TrueLine {
    fn new(pixels: Vec<(u32, u32)>) -> Self {
        let seg = fit_pixels(&pixels);
        let (p, u) = (DVec2::new(seg.x1, seg.y1), seg.direction());
        let nrm = DVec2::new(-u.y, u.x);
        let len = seg.length().ceil() as usize + 2;
        let mut across: Vec<Option<(f64, f64)>> = vec![None; len + 1];
        for &(x, y) in &pixels {
            let d = DVec2::new(x as f64, y as f64) - p;
            let t = d.dot(u).abs().round() as usize;
            let o = d.dot(nrm);
            if let Some(slot) = across.get_mut(t.min(len)) {
                *slot = Some(match *slot {
                    None => (o, o),
                    Some((a, b)) => (a.min(o), b.max(o)),
                });
            }
        }
        TrueLine {
            pixels,
            seg,
            across,
        }
    }

    /// Distance of a point from the wire, px: 0 between its outlines, else to the nearest
    /// outline pixel.
    pub fn distance(&self, q: DVec2) -> f64 {
        let (p, u) = (DVec2::new(self.seg.x1, self.seg.y1), self.seg.direction());
        let nrm = DVec2::new(-u.y, u.x);
        let d = q - p;
        let t = d.dot(u).abs().round() as usize;
        if let Some(Some((a, b))) = self.across.get(t) {
            let o = d.dot(nrm);
            if o >= *a && o <= *b {
                return 0.0;
            }
        }
        self.pixels
            .iter()
            .map(|&(x, y)| (x as f64 - q.x).powi(2) + (y as f64 - q.y).powi(2))
            .fold(f64::INFINITY, f64::min)
            .sqrt()
    }
}

fn fit_pixels(px: &[(u32, u32)]) -> LineSeg {
    let pts: Vec<(DVec2, f64)> = px
        .iter()
        .map(|&(x, y)| (DVec2::new(x as f64, y as f64), 1.0))
        .collect();
    super::fit_points(&pts)
}

/// The true lines of a PLDU mask (see the module docs).
pub fn true_lines(mask: &Image<u8>) -> Vec<TrueLine> {
    let (w, h) = (mask.width() as i64, mask.height() as i64);
    let m = mask.as_slice();
    let mut seen = vec![false; m.len()];
    let mut comps: Vec<Vec<(u32, u32)>> = Vec::new();
    for start in 0..m.len() {
        if m[start] == 0 || seen[start] {
            continue;
        }
        let mut stack = vec![start];
        seen[start] = true;
        let mut px = Vec::new();
        while let Some(i) = stack.pop() {
            let (x, y) = (i as i64 % w, i as i64 / w);
            px.push((x as u32, y as u32));
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx >= 0 && ny >= 0 && nx < w && ny < h {
                        let j = (ny * w + nx) as usize;
                        if m[j] != 0 && !seen[j] {
                            seen[j] = true;
                            stack.push(j);
                        }
                    }
                }
            }
        }
        if px.len() >= 40 {
            comps.push(px);
        }
    }
    let mut lines: Vec<TrueLine> = Vec::new();
    comps.sort_by_key(|c| std::cmp::Reverse(c.len()));
    for c in comps {
        let seg = fit_pixels(&c);
        let join = lines.iter_mut().find(|l| {
            angle_between(l.seg.angle_deg(), seg.angle_deg()) <= 3.0
                && l.seg.distance(DVec2::new(seg.x1, seg.y1)) <= 4.0
                && l.seg.distance(DVec2::new(seg.x2, seg.y2)) <= 4.0
        });
        match join {
            Some(l) => {
                let mut px = std::mem::take(&mut l.pixels);
                px.extend(c);
                *l = TrueLine::new(px);
            }
            None => lines.push(TrueLine::new(c)),
        }
    }
    lines
}

/// Mean distance of `seg`'s points (every 2 px) from the wire `t` ([`TrueLine::distance`]), px.
pub fn mean_distance(seg: &LineSeg, t: &TrueLine) -> f64 {
    let n = (seg.length() / 2.0).ceil().max(1.0) as usize;
    let mut sum = 0.0;
    for i in 0..=n {
        let f = i as f64 / n as f64;
        let p = DVec2::new(
            seg.x1 + f * (seg.x2 - seg.x1),
            seg.y1 + f * (seg.y2 - seg.y1),
        );
        sum += t.distance(p);
    }
    sum / (n + 1) as f64
}

/// Whether `seg` lies on `t` (the module's rule).
pub fn on_line(seg: &LineSeg, t: &TrueLine) -> bool {
    angle_between(seg.angle_deg(), t.seg.angle_deg()) <= 5.0 && mean_distance(seg, t) <= 3.0
}

/// The edge branch's parameters on PLDU (grey thin structures), set on the design half:
/// [`ColourFilter::Thin`] over 11 px, top-hat 6 grey levels, saturation at most 80, not
/// dilated (the top-hat mask already covers a wire's two edges; dilating it admits the
/// edges of the clutter around: 57 against 56 of the 63 design images); Canny 30/80;
/// segments with gaps up to 5 px; merging only within 2 px (wires run in pairs 10-20 px
/// apart, and an average of two wires lies on neither); count weight 10; the score times
/// the fill to the 4th power (a wire's edge is continuous, a chance alignment across
/// branches is not: 51 -> 56 of the 63 design images, flat from 4 to 8); lines scored by
/// their extent ([`LineScore::Extent`]: 57 -> 59 of the 63 design images; with it the fill
/// power is flat from 2 to 6 and the count weight from 0 to 30); and the top-hat's square
/// 11 px (it was 7: the nearest wires are about 10 px wide, e.g. in design image 372, and
/// a 7 px opening keeps them, so the top-hat misses them; 59 -> 60 of the 63 design images,
/// equal at 11, 15 and 21 px, the smallest taken as it admits the least foliage); and Hough
/// angles in steps of 0.5°, not 1°. A wire crosses the whole 540x360 frame, and over
/// 540 px a line half a 1° bin off the bin's angle drifts 4.7 px across: its votes spread
/// over several rho bins, while the chance alignments of dense foliage fill every bin
/// alike, so the nearest (thickest) wires over foliage got no peak among the 20 (design
/// images 376 and 462: no merged line on a wire at all). Measured on the 63 design images:
/// 1° 60, 0.75° 63, **0.5° 63**, 0.33° 62, 0.25° 62; at 0.5°, an NMS radius of 1, 2, 3 bins
/// gives 60, 63, 62 and a corridor of 1, 2, 3 px 61, 63, 60 (both kept at 2).
pub fn pldu_params() -> MavParams {
    let mut p = MavParams::default();
    p.edge = EdgeParams {
        colour: ColourFilter::Thin {
            size: 11,
            threshold: 6,
            max_saturation: 80,
        },
        canny_low: 30.0,
        canny_high: 80.0,
        dilate_px: 0,
        ..p.edge
    };
    p.tail.segments.max_line_gap = 5;
    p.tail.segments.hough.theta_step = 0.5f64.to_radians();
    p.tail.merge_distance_px = 2.0;
    p.tail.count_weight = 10.0;
    p.tail.fill_power = 4.0;
    p.tail.score = LineScore::Extent;
    p
}

/// One method's PLDU tally over one half.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlduTally {
    /// Images.
    pub images: usize,
    /// Images whose followed line lies on a true line.
    pub followed_on_line: usize,
    /// Images with no line found.
    pub no_line: usize,
    /// True lines in all.
    pub true_lines: usize,
    /// True lines some merged line lies on.
    pub recovered: usize,
}

impl PlduTally {
    fn add(&mut self, found: &BranchResult, truth: &[TrueLine]) {
        self.images += 1;
        self.true_lines += truth.len();
        match found.best {
            None => self.no_line += 1,
            Some(b) => {
                if truth.iter().any(|t| on_line(&b.seg, t)) {
                    self.followed_on_line += 1;
                }
            }
        }
        let merged: Vec<&MergedLine> = found.merged.iter().take(20).collect();
        self.recovered += truth
            .iter()
            .filter(|t| merged.iter().any(|m| on_line(&m.seg, t)))
            .count();
    }

    /// Followed line on a true line, %.
    pub fn followed_pct(&self) -> f64 {
        100.0 * self.followed_on_line as f64 / self.images.max(1) as f64
    }

    /// True lines recovered, %.
    pub fn recovered_pct(&self) -> f64 {
        100.0 * self.recovered as f64 / self.true_lines.max(1) as f64
    }
}

/// The PLDU run: per half (design, report) the edge branch and the baseline.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlduRun {
    /// `[design, report]` of the edge branch.
    pub edge: [PlduTally; 2],
    /// `[design, report]` of the baseline.
    pub baseline: [PlduTally; 2],
    /// Per image: (file, half, edge on a line, baseline on a line).
    pub per_image: Vec<(String, usize, bool, bool)>,
}

/// The PLDU images of `dir` (`images/N.jpg`, `masks/N.png`), in file-number order, at most
/// `limit` of each half.
pub fn pldu_files(
    dir: &Path,
    limit: Option<usize>,
) -> Result<Vec<(u32, std::path::PathBuf, std::path::PathBuf)>> {
    let imgs = dir.join("images");
    let rd = std::fs::read_dir(&imgs).map_err(|e| Error::Io(format!("{}: {e}", imgs.display())))?;
    let mut out = Vec::new();
    for e in rd.flatten() {
        let p = e.path();
        let Some(n) = p
            .file_stem()
            .and_then(|s| s.to_str())
            .and_then(|s| s.parse::<u32>().ok())
        else {
            continue;
        };
        let m = dir.join("masks").join(format!("{n}.png"));
        if m.exists() {
            out.push((n, p, m));
        }
    }
    if out.is_empty() {
        return Err(Error::invalid(
            "pld",
            format!("no images/N.jpg with masks/N.png under {}", dir.display()),
        ));
    }
    out.sort_by_key(|f| f.0);
    if let Some(k) = limit {
        let (mut a, mut b) = (0, 0);
        out.retain(|f| {
            let c = if f.0 % 2 == 0 { &mut a } else { &mut b };
            *c += 1;
            *c <= k
        });
    }
    Ok(out)
}

/// Runs the edge branch and the baseline over the PLDU images of `dir`.
pub fn run_pldu(
    ctx: &Context,
    dir: &Path,
    limit: Option<usize>,
    progress: &dyn Fn(usize),
) -> Result<PlduRun> {
    let p = pldu_params();
    let mut run = PlduRun::default();
    for (k, (n, img, mask)) in pldu_files(dir, limit)?.into_iter().enumerate() {
        let frame = Image::<[u8; 3]>::open_rgb(&img)?;
        let m = Image::<u8>::open(&mask)?;
        let truth = true_lines(&m);
        let half = (n % 2) as usize;
        let e = edge_line(ctx, &frame, &p.edge, &p.tail)?;
        let b = baseline_line(ctx, &frame, (p.edge.canny_low, p.edge.canny_high))?;
        run.edge[half].add(&e, &truth);
        run.baseline[half].add(&b, &truth);
        let on = |r: &BranchResult| {
            r.best
                .is_some_and(|l| truth.iter().any(|t| on_line(&l.seg, t)))
        };
        run.per_image.push((format!("{n}"), half, on(&e), on(&b)));
        progress(k + 1);
    }
    Ok(run)
}

/// The PLDU table as text.
pub fn pldu_text(r: &PlduRun) -> String {
    let mut s = String::from(
        "PLDU (real UAV images of power lines): followed line on a true line; true lines recovered by the merged set\n",
    );
    s += &format!(
        "{:<10} {:<9} {:>7} {:>22} {:>9} {:>22}\n",
        "half", "method", "images", "followed on a line", "no line", "true lines recovered"
    );
    for (h, half) in ["design", "report"].iter().enumerate() {
        for (name, t) in [("edge", &r.edge[h]), ("baseline", &r.baseline[h])] {
            s += &format!(
                "{:<10} {:<9} {:>7} {:>13} ({:>5.1}%) {:>9} {:>13} ({:>5.1}%)\n",
                half,
                name,
                t.images,
                t.followed_on_line,
                t.followed_pct(),
                t.no_line,
                format!("{}/{}", t.recovered, t.true_lines),
                t.recovered_pct()
            );
        }
    }
    s
}
