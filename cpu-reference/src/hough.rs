//! Hough voting for straight lines — standard and probabilistic (Kiryati, Eldar and Bruckstein,
//! 1991) — the CPU reference of `shaders/hough.wgsl`.
//!
//! Every non-zero pixel (x, y) votes, for each angle bin `n`, into the rho bin
//! `((x C[n] + y S[n] + 2^11) >> 12) + offset`, with `C`, `S` = `cos`, `sin` of the bin's angle
//! over the rho step, in Q12, built once on the host ([`HoughTable`]) and read by both sides. The
//! accumulator is a sum of integers, the same in any order (integer atomics on the GPU). Peaks
//! are local maxima within the NMS window at or above the threshold (plateaus resolved by index:
//! a cell must beat earlier neighbours and match later ones), sorted by votes descending, then
//! theta, then rho. The probabilistic variant lets a pixel vote only when a counter-based hash of
//! `(x, y, seed)` falls under the chosen fraction, so the subset is the same everywhere.
//!
//! Differences from `cv2.HoughLines`: OpenCV rounds `x cos + y sin` in `f32` and always uses a
//! 4-neighbour NMS; here the rounding is Q12 fixed point (a vote can land one rho bin away on
//! ~0.1% of pixel-angle pairs) and the NMS window is `(2 r + 1)²`.

use crate::error::{Error, Result};
use crate::image::{ensure_not_empty, Image, MAX_SIDE};

/// Fraction bits of the trigonometric table.
pub const TRIG_BITS: u32 = 12;
/// Largest image side the Hough kernels take (keeps every product in `i32`).
pub const MAX_HOUGH_SIDE: u32 = 8192;
/// Largest accumulator, in cells.
pub const MAX_ACCUMULATOR: u64 = 1 << 26;

/// Parameters of [`hough_lines`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoughParams {
    /// Rho resolution, pixels (0.5 to [`MAX_RHO_STEP`]).
    pub rho_step: f64,
    /// Theta resolution, radians (> 0).
    pub theta_step: f64,
    /// First angle, radians (within ±[`MAX_THETA`]).
    pub theta_min: f64,
    /// End of the angle range (exclusive), radians; `> theta_min`, within ±[`MAX_THETA`].
    pub theta_max: f64,
    /// Fewest votes for a line.
    pub threshold: u32,
    /// Most lines returned.
    pub max_lines: usize,
    /// Half-size of the NMS window, in bins (0: no suppression), at most
    /// [`MAX_NMS_RADIUS`].
    pub nms_radius: u32,
}

impl Default for HoughParams {
    fn default() -> Self {
        HoughParams {
            rho_step: 1.0,
            theta_step: std::f64::consts::PI / 180.0,
            theta_min: 0.0,
            theta_max: std::f64::consts::PI,
            threshold: 100,
            max_lines: 100,
            nms_radius: 1,
        }
    }
}

/// A random subset of the edge pixels for the probabilistic Hough transform.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Subset {
    /// Seed of the counter-based hash.
    pub seed: u32,
    /// Fraction of the pixels that vote, in (0, 1].
    pub fraction: f64,
}

impl Subset {
    /// The hash threshold: a pixel votes when `point_hash(x, y, seed) <= threshold`.
    pub fn threshold(&self) -> Result<u32> {
        if !(self.fraction > 0.0 && self.fraction <= 1.0) {
            return Err(Error::invalid(
                "fraction",
                format!("{} is not in (0, 1]", self.fraction),
            ));
        }
        Ok(((self.fraction * 4_294_967_296.0).ceil() - 1.0).clamp(0.0, u32::MAX as f64) as u32)
    }
}

/// A counter-based hash of a pixel and a seed (a `lowbias32` finaliser), as in the shader.
#[inline]
pub fn point_hash(x: u32, y: u32, seed: u32) -> u32 {
    let mut h =
        x.wrapping_mul(0x9E37_79B1) ^ y.wrapping_mul(0x85EB_CA77) ^ seed.wrapping_mul(0xC2B2_AE3D);
    h ^= h >> 16;
    h = h.wrapping_mul(0x7FEB_352D);
    h ^= h >> 15;
    h = h.wrapping_mul(0x846C_A68B);
    h ^= h >> 16;
    h
}

/// The coarsest rho step, pixels: the Q12 cos and sin over the step keep at least 3 units
/// on a line's major axis, which the segment walk divides by (a step of 1e300 made both 0
/// and divided by zero; found by tests/robustness.rs).
pub const MAX_RHO_STEP: f64 = 1024.0;

/// The largest NMS half-window, bins: a peak test scans `(2r + 1)^2` cells, and a radius of
/// 4e9 ran for hours (found by tests/robustness.rs at 1,000 cases).
pub const MAX_NMS_RADIUS: u32 = 32;

/// The largest angle magnitude, radians (two turns): beyond it `theta_min + n * theta_step`
/// loses the step's precision.
pub const MAX_THETA: f64 = 4.0 * std::f64::consts::PI;

/// The host-built voting table: bins and the Q12 cos/sin over the rho step.
#[derive(Debug, Clone, PartialEq)]
pub struct HoughTable {
    /// The parameters it was built for.
    pub params: HoughParams,
    /// Angle bins.
    pub num_theta: u32,
    /// Rho bins.
    pub num_rho: u32,
    /// Added to the signed rho bin.
    pub rho_offset: i32,
    /// `round(cos(theta_n) / rho_step * 2^12)`.
    pub cos_q: Vec<i32>,
    /// `round(sin(theta_n) / rho_step * 2^12)`.
    pub sin_q: Vec<i32>,
}

impl HoughTable {
    /// Validates `params` for a `width` x `height` edge image and builds the table.
    pub fn new(params: &HoughParams, width: u32, height: u32) -> Result<Self> {
        let p = params;
        for (arg, v) in [
            ("rho_step", p.rho_step),
            ("theta_step", p.theta_step),
            ("theta_min", p.theta_min),
            ("theta_max", p.theta_max),
        ] {
            if !v.is_finite() {
                return Err(Error::invalid(arg, format!("{v} is not finite")));
            }
        }
        if !(0.5..=MAX_RHO_STEP).contains(&p.rho_step) {
            return Err(Error::invalid(
                "rho_step",
                format!("{} is not in [0.5, {MAX_RHO_STEP}] px", p.rho_step),
            ));
        }
        if p.nms_radius > MAX_NMS_RADIUS {
            return Err(Error::invalid(
                "nms_radius",
                format!("{} bins is over {MAX_NMS_RADIUS}", p.nms_radius),
            ));
        }
        for (arg, v) in [("theta_min", p.theta_min), ("theta_max", p.theta_max)] {
            if v.abs() > MAX_THETA {
                return Err(Error::invalid(
                    arg,
                    format!("{v} rad is beyond ±{MAX_THETA:.3} (two turns)"),
                ));
            }
        }
        if p.theta_step <= 0.0 {
            return Err(Error::invalid("theta_step", "must be > 0 rad"));
        }
        if p.theta_max <= p.theta_min {
            return Err(Error::invalid(
                "theta_max",
                "the angle range is empty or reversed",
            ));
        }
        if width > MAX_HOUGH_SIDE || height > MAX_HOUGH_SIDE {
            return Err(Error::TooLarge {
                what: "Hough image side (px)",
                size: width.max(height) as u64,
                limit: MAX_HOUGH_SIDE as u64,
            });
        }
        let num_theta = ((p.theta_max - p.theta_min) / p.theta_step)
            .round()
            .max(1.0);
        let num_rho = (((width + height) * 2 + 1) as f64 / p.rho_step)
            .round()
            .max(1.0);
        let cells = num_theta * num_rho;
        if cells > MAX_ACCUMULATOR as f64 {
            return Err(Error::TooLarge {
                what: "Hough accumulator (cells)",
                size: cells as u64,
                limit: MAX_ACCUMULATOR,
            });
        }
        // The accumulator is an image on every backend: `num_rho` wide, `num_theta` tall.
        for (what, v) in [
            ("Hough accumulator height (angle bins)", num_theta),
            ("Hough accumulator width (rho bins)", num_rho),
        ] {
            if v > MAX_SIDE as f64 {
                return Err(Error::TooLarge {
                    what,
                    size: v as u64,
                    limit: MAX_SIDE as u64,
                });
            }
        }
        let (num_theta, num_rho) = (num_theta as u32, num_rho as u32);
        let scale = (1u32 << TRIG_BITS) as f64 / p.rho_step;
        let angle = |n: u32| p.theta_min + n as f64 * p.theta_step;
        Ok(HoughTable {
            params: *p,
            num_theta,
            num_rho,
            rho_offset: (num_rho as i32 - 1) / 2,
            cos_q: (0..num_theta)
                .map(|n| (angle(n).cos() * scale).round() as i32)
                .collect(),
            sin_q: (0..num_theta)
                .map(|n| (angle(n).sin() * scale).round() as i32)
                .collect(),
        })
    }

    /// The rho bin of (x, y) for angle bin `n`, or `None` outside the accumulator.
    #[inline]
    pub fn bin(&self, x: u32, y: u32, n: usize) -> Option<u32> {
        let r = ((x as i32 * self.cos_q[n] + y as i32 * self.sin_q[n] + (1 << (TRIG_BITS - 1)))
            >> TRIG_BITS)
            + self.rho_offset;
        (r >= 0 && (r as u32) < self.num_rho).then_some(r as u32)
    }

    /// Rho in pixels of a rho bin.
    pub fn rho_of(&self, bin: u32) -> f64 {
        (bin as i32 - self.rho_offset) as f64 * self.params.rho_step
    }

    /// Theta in radians of an angle bin.
    pub fn theta_of(&self, bin: u32) -> f64 {
        self.params.theta_min + bin as f64 * self.params.theta_step
    }

    /// The table as words for the GPU: cos then sin.
    pub fn to_words(&self) -> Vec<u32> {
        self.cos_q
            .iter()
            .chain(&self.sin_q)
            .map(|&v| v as u32)
            .collect()
    }
}

/// A detected line: `x cos(theta) + y sin(theta) = rho`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line {
    /// Distance from the origin (top-left pixel centre), pixels.
    pub rho: f64,
    /// Angle of the normal, radians.
    pub theta: f64,
    /// Votes.
    pub votes: u32,
    /// Rho bin in the accumulator.
    pub rho_bin: u32,
    /// Angle bin in the accumulator.
    pub theta_bin: u32,
}

/// The voting pixels: non-zero, in the subset when one is given.
pub fn edge_points(edges: &Image<u8>, subset: Option<&Subset>) -> Result<Vec<(u32, u32)>> {
    let thr = subset
        .map(|s| s.threshold().map(|t| (s.seed, t)))
        .transpose()?;
    let mut v = Vec::new();
    for y in 0..edges.height() {
        for (x, &p) in edges.row(y).iter().enumerate() {
            if p != 0 && thr.is_none_or(|(seed, t)| point_hash(x as u32, y, seed) <= t) {
                v.push((x as u32, y));
            }
        }
    }
    Ok(v)
}

/// The accumulator: `num_rho` wide, `num_theta` tall, votes as `u32`.
pub fn hough_accumulate(
    edges: &Image<u8>,
    table: &HoughTable,
    subset: Option<&Subset>,
) -> Result<Image<u32>> {
    ensure_not_empty("edges", edges)?;
    let mut acc = Image::<u32>::new(table.num_rho, table.num_theta)?;
    let nr = table.num_rho as usize;
    let cells = acc.as_mut_slice();
    for (x, y) in edge_points(edges, subset)? {
        for n in 0..table.num_theta as usize {
            if let Some(r) = table.bin(x, y, n) {
                cells[n * nr + r as usize] += 1;
            }
        }
    }
    Ok(acc)
}

/// Whether accumulator cell (r, n) is a peak (see the module docs).
#[inline]
pub fn is_peak(
    acc: &[u32],
    num_rho: u32,
    num_theta: u32,
    r: u32,
    n: u32,
    threshold: u32,
    radius: u32,
) -> bool {
    let nr = num_rho as i64;
    let idx = n as i64 * nr + r as i64;
    let v = acc[idx as usize];
    if v < threshold.max(1) {
        return false;
    }
    let rad = radius as i64;
    for dn in -rad..=rad {
        let nn = n as i64 + dn;
        if nn < 0 || nn >= num_theta as i64 {
            continue;
        }
        for dr in -rad..=rad {
            let rr = r as i64 + dr;
            if (dn == 0 && dr == 0) || rr < 0 || rr >= nr {
                continue;
            }
            let j = nn * nr + rr;
            let u = acc[j as usize];
            if (j < idx && u >= v) || (j > idx && u > v) {
                return false;
            }
        }
    }
    true
}

/// Sorts peaks deterministically (votes descending, then theta, then rho) and truncates.
pub fn sort_lines(lines: &mut Vec<Line>, max_lines: usize) {
    lines.sort_by(|a, b| {
        b.votes
            .cmp(&a.votes)
            .then(a.theta_bin.cmp(&b.theta_bin))
            .then(a.rho_bin.cmp(&b.rho_bin))
    });
    lines.truncate(max_lines);
}

/// The peaks of an accumulator as lines (see the module docs).
pub fn peaks(acc: &Image<u32>, table: &HoughTable) -> Vec<Line> {
    let p = &table.params;
    let mut lines = Vec::new();
    for n in 0..table.num_theta {
        for r in 0..table.num_rho {
            if is_peak(
                acc.as_slice(),
                table.num_rho,
                table.num_theta,
                r,
                n,
                p.threshold,
                p.nms_radius,
            ) {
                lines.push(Line {
                    rho: table.rho_of(r),
                    theta: table.theta_of(n),
                    votes: acc.as_slice()[(n * table.num_rho + r) as usize],
                    rho_bin: r,
                    theta_bin: n,
                });
            }
        }
    }
    sort_lines(&mut lines, p.max_lines);
    lines
}

/// Standard (all pixels) or probabilistic (`subset`) Hough lines of an edge image, with the
/// accumulator.
pub fn hough_lines(
    edges: &Image<u8>,
    params: &HoughParams,
    subset: Option<&Subset>,
) -> Result<(Vec<Line>, Image<u32>)> {
    ensure_not_empty("edges", edges)?;
    let table = HoughTable::new(params, edges.width(), edges.height())?;
    let acc = hough_accumulate(edges, &table, subset)?;
    Ok((peaks(&acc, &table), acc))
}

/// Parameters of [`hough_segments`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentParams {
    /// How the lines are found (their peaks are walked).
    pub hough: HoughParams,
    /// Shortest segment kept, pixels (between its end pixels).
    pub min_line_length: u32,
    /// Longest run of missing pixels inside a segment.
    pub max_line_gap: u32,
    /// Half-width, pixels, of the corridor searched across the line at each step (the line's
    /// angle is quantised, so a long straight edge drifts off it): offsets 0, -1, +1, -2, ...
    /// up to this, the first edge pixel found counts. Default 2, at most [`MAX_CORRIDOR`].
    pub corridor: u32,
}

/// The widest corridor, pixels either side of the line: every step of every line may scan
/// `2 * corridor + 1` pixels, and a corridor of 10^8 px held one CPU for over nine minutes
/// (found by tests/robustness.rs in CI). A 1° bin drifts under 9 px over a 2000-px line.
pub const MAX_CORRIDOR: u32 = 64;

impl SegmentParams {
    /// Checks what [`HoughTable::new`] does not: the corridor is at most [`MAX_CORRIDOR`].
    pub fn validate(&self) -> Result<()> {
        if self.corridor > MAX_CORRIDOR {
            return Err(Error::invalid(
                "corridor",
                format!("{} px is over {MAX_CORRIDOR}", self.corridor),
            ));
        }
        Ok(())
    }

    /// Segments of at least `min_line_length` px with gaps up to `max_line_gap` px, along the
    /// lines of `hough`, in a corridor of +-2 px.
    pub fn new(hough: HoughParams, min_line_length: u32, max_line_gap: u32) -> Self {
        SegmentParams {
            hough,
            min_line_length,
            max_line_gap,
            corridor: 2,
        }
    }
}

/// A segment of edge pixels along a detected line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Segment {
    /// First end, x (pixels).
    pub x1: u32,
    /// First end, y.
    pub y1: u32,
    /// Second end, x.
    pub x2: u32,
    /// Second end, y.
    pub y2: u32,
    /// Edge pixels on the segment.
    pub votes: u32,
    /// Index of the line (in the sorted peak list) it lies on.
    pub line: u32,
}

/// `round(n / d)` for `d != 0`, halves away from minus infinity, in integers (as the shader).
#[inline]
pub fn div_round(n: i32, d: i32) -> i32 {
    let (n, d) = if d < 0 { (-n, -d) } else { (n, d) };
    let a = 2 * n + d;
    let b = 2 * d;
    if a >= 0 {
        a / b
    } else {
        -((-a + b - 1) / b)
    }
}

/// The pixel of line (`theta_bin`, `rho_bin`) at step `t` along its major axis — one a row for
/// steep lines (`|cos| >= |sin|`), one a column otherwise — and whether the line is steep. The
/// pixel may lie outside the image.
#[inline]
pub fn walk_pixel(table: &HoughTable, line: &Line, t: i32) -> (i32, i32, bool) {
    let n = line.theta_bin as usize;
    let (c, s) = (table.cos_q[n], table.sin_q[n]);
    let target = (line.rho_bin as i32 - table.rho_offset) << TRIG_BITS;
    if c.abs() >= s.abs() {
        (div_round(target - t * s, c), t, true)
    } else {
        (t, div_round(target - t * c, s), false)
    }
}

/// The first edge pixel in the corridor across the line at step `t` (offsets 0, -1, +1, ...).
#[inline]
fn corridor_hit(
    edges: &Image<u8>,
    table: &HoughTable,
    line: &Line,
    t: i32,
    corridor: u32,
) -> Option<(u32, u32)> {
    let (x, y, steep) = walk_pixel(table, line, t);
    for k in 0..=2 * corridor as i32 {
        let off = if k % 2 == 1 { -(k + 1) / 2 } else { k / 2 };
        let (cx, cy) = if steep { (x + off, y) } else { (x, y + off) };
        if cx >= 0 && cy >= 0 && edges.get(cx as u32, cy as u32).is_some_and(|v| v != 0) {
            return Some((cx as u32, cy as u32));
        }
    }
    None
}

/// Steps along the major axis of a line.
pub fn walk_len(table: &HoughTable, line: &Line, width: u32, height: u32) -> i32 {
    let n = line.theta_bin as usize;
    if table.cos_q[n].abs() >= table.sin_q[n].abs() {
        height as i32
    } else {
        width as i32
    }
}

/// Walks every line over the edge map and cuts it into runs of edge pixels (found in the
/// corridor across the line): gaps of at most `max_line_gap` missing steps inside a run, runs
/// whose end pixels lie at least `min_line_length` apart kept. Order: votes descending, then
/// line, then first end (y, x).
///
/// Close to `cv2.HoughLinesP` in what it returns, not in how: OpenCV samples pixels at random
/// and removes the pixels of each segment it finds; here every peak of the (standard or
/// probabilistic) accumulator is walked, pixels may serve several lines, and the result is
/// deterministic. A corridor over [`MAX_CORRIDOR`] is taken as that (the callers that can
/// fail refuse it: [`SegmentParams::validate`]).
pub fn segments_of(
    edges: &Image<u8>,
    table: &HoughTable,
    lines: &[Line],
    sp: &SegmentParams,
) -> Vec<Segment> {
    let (w, h) = edges.dimensions();
    let min_sq = sp.min_line_length as u64 * sp.min_line_length as u64;
    let mut out = Vec::new();
    for (li, line) in lines.iter().enumerate() {
        let mut run: Option<Run> = None;
        let mut gap = 0u32;
        let mut close = |run: &mut Option<Run>| {
            if let Some((a, b, votes)) = run.take() {
                let (dx, dy) = (a.0.abs_diff(b.0) as u64, a.1.abs_diff(b.1) as u64);
                if dx * dx + dy * dy >= min_sq {
                    out.push(Segment {
                        x1: a.0,
                        y1: a.1,
                        x2: b.0,
                        y2: b.1,
                        votes,
                        line: li as u32,
                    });
                }
            }
        };
        for t in 0..walk_len(table, line, w, h) {
            match corridor_hit(edges, table, line, t, sp.corridor.min(MAX_CORRIDOR)) {
                Some(p) => {
                    run = Some(match run {
                        Some((a, _, v)) => (a, p, v + 1),
                        None => (p, p, 1),
                    });
                    gap = 0;
                }
                None if run.is_some() => {
                    gap += 1;
                    if gap > sp.max_line_gap {
                        close(&mut run);
                        gap = 0;
                    }
                }
                None => {}
            }
        }
        close(&mut run);
    }
    sort_segments(&mut out);
    out
}

/// A run being walked: first pixel, last pixel, edge pixels.
type Run = ((u32, u32), (u32, u32), u32);

/// The total order of segments: votes descending, then line, then first end (y, x), then
/// second end.
pub fn sort_segments(segs: &mut [Segment]) {
    segs.sort_by(|a, b| {
        b.votes
            .cmp(&a.votes)
            .then(a.line.cmp(&b.line))
            .then((a.y1, a.x1, a.y2, a.x2).cmp(&(b.y1, b.x1, b.y2, b.x2)))
    });
}

/// Line segments of an edge image: Hough lines (standard, or probabilistic with `subset`),
/// then [`segments_of`].
pub fn hough_segments(
    edges: &Image<u8>,
    sp: &SegmentParams,
    subset: Option<&Subset>,
) -> Result<Vec<Segment>> {
    ensure_not_empty("edges", edges)?;
    sp.validate()?;
    let table = HoughTable::new(&sp.hough, edges.width(), edges.height())?;
    let acc = hough_accumulate(edges, &table, subset)?;
    let lines = peaks(&acc, &table);
    Ok(segments_of(edges, &table, &lines, sp))
}

#[cfg(test)]
mod tests {
    #[test]
    fn div_round_rounds_half_up() {
        for (n, d, q) in [
            (7, 2, 4),
            (-7, 2, -3),
            (5, -2, -2),
            (-5, -2, 3),
            (6, 3, 2),
            (0, 5, 0),
        ] {
            assert_eq!(super::div_round(n, d), q, "{n}/{d}");
        }
    }

    #[test]
    fn a_dashed_line_splits_at_long_gaps() {
        // A horizontal line y = 10 from x = 5 to 94 with a 6-px hole at 40..46.
        let edges = Image::from_fn(100, 30, |x, y| {
            if y == 10 && (5..95).contains(&x) && !(40..46).contains(&x) {
                255
            } else {
                0
            }
        })
        .unwrap();
        let hp = HoughParams {
            threshold: 20,
            max_lines: 1,
            ..Default::default()
        };
        let sp = SegmentParams::new(hp, 10, 3);
        let segs = hough_segments(&edges, &sp, None).unwrap();
        assert_eq!(segs.len(), 2, "{segs:?}");
        assert_eq!(
            (
                segs[0].x1,
                segs[0].y1,
                segs[0].x2,
                segs[0].y2,
                segs[0].votes
            ),
            (46, 10, 94, 10, 49)
        );
        assert_eq!((segs[1].x1, segs[1].x2, segs[1].votes), (5, 39, 35));
        let sp = SegmentParams {
            max_line_gap: 6,
            ..sp
        };
        assert_eq!(hough_segments(&edges, &sp, None).unwrap().len(), 1);
        // The widest corridor is accepted, one pixel more is refused (a corridor of 10^8 px
        // ran for minutes).
        let widest = SegmentParams {
            corridor: MAX_CORRIDOR,
            ..sp
        };
        assert_eq!(hough_segments(&edges, &widest, None).unwrap().len(), 1);
        for corridor in [MAX_CORRIDOR + 1, 100_000_000, u32::MAX] {
            let wide = SegmentParams { corridor, ..sp };
            assert!(matches!(
                hough_segments(&edges, &wide, None),
                Err(Error::InvalidInput {
                    arg: "corridor",
                    ..
                })
            ));
        }
    }

    use super::*;

    #[test]
    fn a_vertical_line_peaks_at_theta_zero() {
        let edges = Image::from_fn(64, 48, |x, _| if x == 20 { 255 } else { 0 }).unwrap();
        let p = HoughParams {
            threshold: 10,
            ..Default::default()
        };
        let (lines, _) = hough_lines(&edges, &p, None).unwrap();
        assert_eq!(lines[0].votes, 48);
        assert_eq!(lines[0].theta_bin, 0);
        assert!((lines[0].rho - 20.0).abs() < 1e-9);
    }

    #[test]
    fn subsets_are_seeded_fractions() {
        let edges = Image::<u8>::filled(200, 200, 255).unwrap();
        let s = Subset {
            seed: 7,
            fraction: 0.25,
        };
        let n = edge_points(&edges, Some(&s)).unwrap().len();
        assert!((9000..11000).contains(&n), "{n}");
        assert_eq!(
            edge_points(
                &edges,
                Some(&Subset {
                    seed: 7,
                    fraction: 1.0
                })
            )
            .unwrap()
            .len(),
            40000
        );
        assert!(Subset {
            seed: 1,
            fraction: 0.0
        }
        .threshold()
        .is_err());
    }

    #[test]
    fn bad_parameters() {
        let base = HoughParams::default();
        for p in [
            HoughParams {
                rho_step: 0.0,
                ..base
            },
            HoughParams {
                theta_step: -1.0,
                ..base
            },
            HoughParams {
                theta_step: f64::NAN,
                ..base
            },
            HoughParams {
                theta_max: 0.0,
                ..base
            },
            // Found by tests/robustness.rs: a step so coarse that the trig table is all 0
            // (the segment walk divided by it), an angle past two turns.
            HoughParams {
                rho_step: 1e300,
                ..base
            },
            HoughParams {
                rho_step: MAX_RHO_STEP * 2.0,
                ..base
            },
            HoughParams {
                theta_min: -1e300,
                ..base
            },
            HoughParams {
                nms_radius: u32::MAX,
                ..base
            },
        ] {
            assert!(HoughTable::new(&p, 100, 100).is_err(), "{p:?}");
        }
        assert!(matches!(
            HoughTable::new(
                &HoughParams {
                    theta_step: 1e-6,
                    ..base
                },
                1000,
                1000
            ),
            Err(Error::TooLarge { .. })
        ));
    }
}
