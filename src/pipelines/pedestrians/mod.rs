//! IVVI pedestrians (seed 002, section 4): the distance band of a stereo pair, vertical
//! symmetry, snakes initialised on the symmetric regions, frame-to-frame tracking and the
//! driver warning.
//!
//! # The stages
//! 1. **Distance band** (stereo): StereoBM disparities of the pair ([`PedestrianParams::stereo`]),
//!    the band mask of [`PedestrianParams::band_m`] (the `stereo` family), and the left image
//!    kept only inside it (`color::mask_logic` AND), as the paper's Fig. 6(c). Without a right
//!    image (monocular data) the band is replaced by the **ground-plane size prior**: a person
//!    is [`PedestrianParams::height_m`] tall and stands on the ground, so the camera gives the
//!    height in pixels a person whose feet are on a row can have; rows whose ground distance
//!    lies outside the band are not searched. On monocular frames
//!    [`PedestrianParams::monocular`] replaces stages 2 and 3 by [`Appearance`] proposals (a
//!    HOG people detector; ours, measured on PennFudan: symmetry alone finds 3 of 15 report
//!    pedestrians at 5.2 false boxes an image, the proposals 7 at 1.0).
//! 2. **Vertical symmetry**: Sobel 3x3 of the (filtered) image; pixels with `|dx| > tv` vote
//!    in pairs on a row for their midpoint (the `symmetry` family), in
//!    [`PedestrianParams::width_bands`] accumulators of geometric pair-distance ranges spanning
//!    the widths a person in the band can have.
//! 3. **Candidates** (host): for an axis column `k`, a feet row `y_b` and a height `H` from the
//!    prior (three heights across `height_m`), the *symmetric coverage* is the share of rows
//!    `y_b - H ..= y_b` with a vote within 1 px of the axis in the accumulator of the widths
//!    `0.3 H` falls in. The score is the coverage minus the mean coverage `0.4 H` to either
//!    side (symmetric texture everywhere scores nothing). Local maxima at or above
//!    [`PedestrianParams::min_score`], suppressed by box overlap (IoU > 0.4), at most
//!    [`PedestrianParams::max_candidates`]. The paper thresholds the votes of an axis; it
//!    gives no value nor says how the region's height is found, so this rule is ours.
//! 4. **Snakes** (the `snake` family): a contour of [`PedestrianParams::points`] points evolves
//!    on the field of the (filtered) image: pulled toward the axis until it meets a vertical
//!    edge, held by the gradient and the distance to vertical edges (Fig. 7), regularised by
//!    continuity, curvature and the fourth-order term. All candidates of a frame converge in
//!    one dispatch. **Where it starts** (ours; the paper does not say): on a stereo pair, on
//!    the candidate's silhouette in the band (`silhouette_contour`: the band pixels connected
//!    to the region's axis whose disparity is within 1/12, at least 1 px, of the axis' median,
//!    traced as a star from their centroid); else, and when the axis holds fewer than 8 band
//!    pixels, an ellipse 0.35 H wide either side of the axis and 5% taller than the box.
//!    Measured on the street rig's design seeds (24 sequences, every fourth frame, one frame
//!    at a time, candidate score 0.7, before the fill and height checks): the ellipse start finds 109 of 152 pedestrians with 58 false boxes at a
//!    median contour IoU of 0.495; the silhouette start 124 with 35 at 0.607. The snake then
//!    moves the silhouette little (IoU 0.611 after 1 iteration, 0.613 after 100, on the first
//!    12 seeds): StereoBM's 11 px blocks fill the gap between the legs and fatten the
//!    outline (contour precision 0.70, recall 0.82), and the vertical edges the snake seeks
//!    lie inside that outline. A disparity tolerance of 1/8 merged walkers 1-2 m apart (57
//!    found on the first 12 seeds, 64 at 1/12 and 1/16); shrinking the outline by 1-3 px, a
//!    row-extent outline instead of the star, StereoBM blocks of 7, 9 or 13 px and other
//!    snake weights were no better there. So on a stereo pair the snake's field is made from
//!    the edges of the **whole left image**, not of the band-masked one (whose strongest
//!    edges are the fattened outline itself): on the first 12 design seeds the median
//!    contour IoU goes from 0.60 to 0.64 (precision 0.69 -> 0.80, recall 0.81 -> 0.77).
//!    Two more checks on a stereo pair (ours): a candidate whose silhouette is a slice of a
//!    wider surface at its depth ([`WIDE_ROWS`]: a parked car or a wall) is dropped, and a
//!    contour that ends above the ground contact of its distance (trousers of the road's
//!    tone, legs too thin for the blocks) is stretched down to it ([`CONTACT_REACH`]).
//! 5. **Output**: the contour, its bounding box, the distance (stereo: the median disparity of
//!    the band pixels in the box), the axis, and whether the axis is in the central columns
//!    ([`PedestrianParams::path_fraction`] of the width). [`warning`]: speed above a threshold
//!    and a pedestrian in the path.
//!
//! The road plane comes from the camera's pose. To use the lanes pipeline's per-frame pitch
//! (the paper's link between the two modules), pass the camera that
//! [`crate::pipelines::lanes::LaneDetector::detect_repitched`] returns for the frame.
//!
//! [`PedestrianTracker`] seeds each frame's snakes with the previous contours (the paper's
//! tracking: small motion between frames), keeps identities, and adds new candidates. On a
//! stereo pair a track's start is its silhouette in the new frame, found from its box
//! (the walker has moved a few pixels and the snake alone lags behind): design seeds 85.4% ->
//! 86.8% found, tracks kept 76.7% -> 79.9% of frames. That box is now the track's prediction
//! (its motion and growth), and a track the detector misses for a frame is reported there
//! ([`TrackedPedestrian::unseen`]; [`tracked_warning`] leaves such predictions out of the
//! warning).
//!
//! A frame is two submissions: the filtering, gradients, accumulators and the snake field,
//! then (after the host picks the candidates from the read-back accumulators) the evolution
//! on the field left on the device.

pub mod baseline;
pub mod eval;
pub mod rig;

use crate::camera::Camera;
use crate::color::MaskOp;
use crate::snake::{Contour, SnakeParams};
use crate::stereo::StereoBmParams;
use crate::symmetry::{EdgeKind, Selection, SymmetryParams};
use crate::{Border, Context, DeviceImage, Error, Image, Result, RgbImage};
use glam::{DVec2, DVec3};

/// Parameters of the detector. The defaults are the stereo street settings (a 640x480 pair,
/// 0.3 m baseline); [`eval`] names the monocular ones it uses on PennFudan and KITTI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PedestrianParams {
    /// Vertical-edge threshold on `|Sobel dx|` (3x3 on 8-bit grey, so 0..=1020).
    pub tv: i32,
    /// The distance band searched, metres (`0 < near < far`).
    pub band_m: (f64, f64),
    /// Heights a person can have, metres.
    pub height_m: (f64, f64),
    /// How many pair-distance ranges the symmetry votes are split into (1..=8).
    pub width_bands: usize,
    /// Least candidate score (coverage contrast, 0..1). The stereo default 0.6 was fitted on
    /// the street rig's design seeds (12 tracked sequences of 20 frames) as the most
    /// pedestrians found at no more than 0.2 false detections a frame: 0.7 finds 87.5% at
    /// 0.10, 0.6 91.0% at 0.16, 0.5 92.7% at 0.27 (with the silhouette starts, the fill limit
    /// [`MAX_FILL`] and the metric height check of the detections; the depth-aware
    /// suppression of detections added after takes 0.6 to 92.0% at 0.16). Refitted on 36
    /// design sequences with the whole image's edges, [`WIDE_ROWS`] and [`CONTACT_REACH`]:
    /// 0.55 finds 89.0% at 0.24, 0.6 87.6% at 0.19, 0.65 86.4% at 0.16; then with
    /// [`MAX_SILHOUETTE_FILL`]: 0.6 87.5% at 0.14, 0.55 89.0% at 0.18, 0.5 89.7% at 0.19.
    /// 0.55 was taken, a margin under 0.2 for the held-out frames. With the tracker's motion
    /// prediction and one frame of coasting ([`PedestrianTracker::coast`]), on design seeds
    /// 1-36: 0.55 finds 91.3% at 0.21, 0.6 90.8% at 0.17, 0.65 89.4% at 0.13; 0.6 is taken.
    pub min_score: f64,
    /// Most candidates (snakes) a frame.
    pub max_candidates: usize,
    /// Which vertical-edge pairs vote: [`Selection::Vertical`] (any two, the paper's rule and
    /// the default) or [`Selection::Mirror`] (opposite gradient signs only; measured: no
    /// better on the street rig, worse on PennFudan, where a person's two sides often face
    /// backgrounds of different brightness).
    pub symmetry: Selection,
    /// Points of a contour. 64 on a stereo pair (the default): a 40-point star traced on the
    /// true masks of the street rig's found pedestrians reaches a median IoU of only 0.75
    /// (thin legs and arms), a 64-point one 0.86; measured on the design seeds (12
    /// sequences) 40 points give a median contour IoU of 0.65, 64 0.66-0.67 for the same
    /// pedestrians found. [`PedestrianParams::monocular`] keeps 40, the better on PennFudan's
    /// design half (0.68 against 0.66).
    pub points: usize,
    /// The snakes.
    pub snake: SnakeParams,
    /// Stereo baseline, metres (used with a right image).
    pub baseline_m: f64,
    /// StereoBM settings (used with a right image). Its disparities must reach the band's
    /// nearest distance, `fx * baseline_m / band_m.0` px: the default 32 covers the rig's
    /// 6-30 px (5-25 m at fx 500 px and 0.3 m). Chosen on design seeds 1-36 against 64: recall
    /// 89.0% -> 89.4%, tracks 84.7% -> 86.1%, false detections 0.175 -> 0.182 a frame (48 gave
    /// 89.0%, 84.8%, 0.194); a camera with a longer focal length or baseline needs more.
    pub stereo: StereoBmParams,
    /// Share of the image width, centred, that is the vehicle's path.
    pub path_fraction: f64,
    /// Monocular frames only: propose regions by appearance (a HOG people detector) instead of
    /// by symmetry alone; `None` is the paper's method. See [`Appearance`].
    pub appearance: Option<Appearance>,
}

/// Appearance proposals for monocular frames (ours, not the paper's). Without the stereo band
/// the symmetry of a cluttered street photograph covers almost every column: on PennFudan's
/// design half the best of all 200 symmetric regions reaches IoU 0.5 for few of the people.
/// So on a monocular frame a HOG people detector ([`baseline`]'s, with a border so that a
/// person filling the image height, whose window's margin does not fit inside the image, is
/// found) proposes the boxes, the ground-plane size prior ([`Appearance::size_tolerance`])
/// keeps those that can be a person standing in the band, and the snakes start on them from
/// the mean person of a HOG box ([`StartShape::Template`], [`person_template`]; ours, the paper
/// starts from the symmetric region). Measured on PennFudan, against the ellipse of
/// [`StartShape::Ellipse`]: the design half's median contour IoU 0.678 -> 0.695 (the same 11
/// of 17 found at 0.67 false an image), so the template is the default; the report half's
/// 0.570 -> 0.615 (the same 7 of 15 at 1.00). Both halves are small (11 and 7 people found).
///
/// Measured on PennFudan's design half and not used: the symmetry score of a proposal (the
/// coverage contrast of [`PedestrianParams::min_score`]) does not separate people from the
/// rest (true boxes score -0.6 to 0.4, false ones -1.0 to 0.4), and a lowered SVM threshold
/// (-0.3, with a 16 px border) finds two more people for seven more false boxes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Appearance {
    /// The HOG detector that proposes: OpenCV's defaults with a 24 px border (on the design
    /// half 16 px finds one person fewer, 32 px two more false boxes).
    pub hog: baseline::HogParams,
    /// Half width of the snake's starting ellipse ([`StartShape::Ellipse`]), a share of the
    /// proposal's box width. 0.35,
    /// chosen on PennFudan's design half as the most people found with a median mask IoU of
    /// at least 0.65 (the target's 0.6 with a margin): 0.3 finds 11 of 17 at IoU 0.70, 0.35
    /// 11 at 0.68, 0.4 12 at 0.63 (it starts outside the body, where edges hold the contour).
    pub start_half_width: f64,
    /// The shape the snakes start from in a proposal's box.
    pub start: StartShape,
    /// The ground-plane size prior on the proposals: `Some(t)` keeps a box whose bottom row
    /// is ground within [`PedestrianParams::band_m`] and whose height is that of a person of
    /// [`PedestrianParams::height_m`] standing there, to a factor `t` either way; `None`
    /// keeps every box. 2.0 (the ground-plane size prior for monocular frames): on
    /// the design halves it drops one false box of PennFudan's 5 and two of KITTI's 3 and no
    /// person; 1.5 gives the same, 1.25 loses a PennFudan person. The wider of the two
    /// allows for PennFudan's uncalibrated camera, whose horizon lies anywhere from 0.09 to
    /// 0.37 of the height.
    pub size_tolerance: Option<f64>,
}

/// The contour a monocular snake starts from in an appearance proposal's box.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StartShape {
    /// An ellipse as tall as the box, [`Appearance::start_half_width`] of its width either
    /// side of its centre line.
    Ellipse,
    /// The mean person of a HOG box ([`person_template`]), traced as a star. The default.
    Template,
}

/// Columns of [`person_template`]'s grid.
pub const TEMPLATE_COLS: usize = 32;
/// Rows of [`person_template`]'s grid.
pub const TEMPLATE_ROWS: usize = 64;
/// Margin of [`person_template`]'s grid around the box, a share of the box's size each side.
pub const TEMPLATE_MARGIN: f64 = 0.1;

/// The mean person inside a HOG proposal's box: a [`TEMPLATE_COLS`] x [`TEMPLATE_ROWS`]
/// grid (row-major, `true` inside) over the box widened by [`TEMPLATE_MARGIN`] on every side.
///
/// Built from PennFudan's design half by `examples/ped_template.rs`: each HOG proposal that
/// matches a person (IoU >= 0.5; 12 people) adds that person's instance mask, resampled to
/// the grid; the mean is averaged with its mirror image (people are left-right symmetric on
/// average) and kept where at least half the people cover it (threshold 0.5; 0.4 and 0.6
/// gave a lower median IoU with the design masks). The filled grid meets the people's masks
/// at a median IoU of 0.739 on the design half, against 0.599 for the start ellipse; on the
/// report half, 0.574 against 0.521.
pub fn person_template() -> &'static [bool] {
    static GRID: std::sync::OnceLock<Vec<bool>> = std::sync::OnceLock::new();
    GRID.get_or_init(|| {
        let g: Vec<bool> = include_str!("person_template.txt")
            .lines()
            .flat_map(|l| l.bytes().map(|b| b == b'#'))
            .collect();
        debug_assert_eq!(g.len(), TEMPLATE_COLS * TEMPLATE_ROWS);
        g
    })
}

/// [`person_template`] in the box `b` as a star of `n` points (from the top, clockwise) about
/// the template's centroid: along each ray, the last grid cell inside before the first
/// outside.
fn template_contour(b: Bounds, n: usize) -> Contour {
    let g = person_template();
    let (gw, gh) = (TEMPLATE_COLS as i64, TEMPLATE_ROWS as i64);
    let inside = |x: i64, y: i64| x >= 0 && y >= 0 && x < gw && y < gh && g[(y * gw + x) as usize];
    let (mut sx, mut sy, mut cnt) = (0.0f64, 0.0f64, 0.0f64);
    for (i, _) in g.iter().enumerate().filter(|(_, &v)| v) {
        sx += (i as i64 % gw) as f64 + 0.5;
        sy += (i as i64 / gw) as f64 + 0.5;
        cnt += 1.0;
    }
    let (cx, cy) = (sx / cnt.max(1.0), sy / cnt.max(1.0));
    let (w, h) = (b.2 - b.0 + 1.0, b.3 - b.1 + 1.0);
    let k = 1.0 + 2.0 * TEMPLATE_MARGIN;
    // Grid coordinates (cell units) to image pixels.
    let to_px = |u: f64, v: f64| {
        (
            (b.0 + (u / gw as f64 * k - TEMPLATE_MARGIN) * w).round() as i32,
            (b.1 + (v / gh as f64 * k - TEMPLATE_MARGIN) * h).round() as i32,
        )
    };
    // Rays in box-shaped coordinates: one cell of the grid is 1/32 of the width across and
    // 1/64 of the height down, so a ray's step is half a cell.
    let points = (0..n)
        .map(|i| {
            let t = i as f64 / n as f64 * std::f64::consts::TAU;
            let (dx, dy) = (t.sin(), -t.cos());
            let mut last = (cx, cy);
            let mut r = 0.0;
            loop {
                let (u, v) = (cx + dx * r, cy + dy * r);
                if !inside(u.floor() as i64, v.floor() as i64) {
                    break;
                }
                last = (u, v);
                r += 0.5;
            }
            to_px(last.0, last.1)
        })
        .collect::<Vec<_>>();
    let axis_x2 = (b.0 + b.2).round() as i32;
    let top = points.iter().map(|p| p.1).min().unwrap_or(b.1 as i32);
    let bottom = points.iter().map(|p| p.1).max().unwrap_or(b.3 as i32);
    let hw = points
        .iter()
        .map(|p| (2 * p.0 - axis_x2).abs() / 2)
        .max()
        .unwrap_or(1);
    Contour {
        points,
        axis_x2,
        axis_top: top,
        axis_bottom: bottom.max(top),
        reach: hw.max(1) + 2,
    }
}

impl Default for Appearance {
    fn default() -> Self {
        Appearance {
            hog: baseline::HogParams {
                padding: 24,
                ..Default::default()
            },
            start_half_width: 0.35,
            start: StartShape::Template,
            size_tolerance: Some(2.0),
        }
    }
}

impl Default for PedestrianParams {
    fn default() -> Self {
        PedestrianParams {
            tv: 100,
            band_m: (5.0, 25.0),
            height_m: (1.0, 2.0),
            width_bands: 4,
            min_score: 0.6,
            max_candidates: 24,
            symmetry: Selection::Vertical,
            points: 64,
            snake: SnakeParams::default(),
            baseline_m: 0.3,
            stereo: StereoBmParams {
                num_disparities: 32,
                block_size: 11,
                uniqueness_ratio: 10,
                ..StereoBmParams::default()
            },
            path_fraction: 1.0 / 3.0,
            appearance: None,
        }
    }
}

impl PedestrianParams {
    /// The monocular settings: the defaults with the [`Appearance`] proposals and, for the
    /// paper's symmetric regions when `appearance` is set to `None`, a candidate score of 0.4
    /// (without the distance band the scores are lower; fitted on PennFudan's design half,
    /// where 0.1-0.4 keep the same recall and 0.5 loses two thirds of it).
    pub fn monocular() -> Self {
        PedestrianParams {
            min_score: 0.4,
            points: 40,
            appearance: Some(Appearance::default()),
            ..Default::default()
        }
    }

    /// Checks every field, naming the one at fault.
    pub fn validate(&self) -> Result<()> {
        let (n, f) = self.band_m;
        if !(n.is_finite() && f.is_finite() && n > 0.0 && f > n) {
            return Err(Error::invalid(
                "band_m",
                format!("near {n} and far {f} must be finite with 0 < near < far"),
            ));
        }
        let (a, b) = self.height_m;
        if !(a.is_finite() && b.is_finite() && a > 0.0 && b >= a) {
            return Err(Error::invalid("height_m", "must be 0 < low <= high"));
        }
        if !(1..=8).contains(&self.width_bands) {
            return Err(Error::invalid("width_bands", "must be 1..=8"));
        }
        if !(self.min_score.is_finite() && (0.0..=1.0).contains(&self.min_score)) {
            return Err(Error::invalid("min_score", "must be in 0..=1"));
        }
        if !(crate::snake::MIN_POINTS..=crate::snake::MAX_POINTS).contains(&self.points) {
            return Err(Error::invalid("points", "must be 5..=64"));
        }
        if !(self.baseline_m.is_finite() && self.baseline_m > 0.0) {
            return Err(Error::invalid("baseline_m", "must be > 0"));
        }
        if !(self.path_fraction.is_finite() && (0.0..=1.0).contains(&self.path_fraction)) {
            return Err(Error::invalid("path_fraction", "must be in 0..=1"));
        }
        if self.tv < 0 {
            return Err(Error::invalid("tv", "must be >= 0"));
        }
        if !matches!(self.symmetry, Selection::Vertical | Selection::Mirror) {
            return Err(Error::invalid("symmetry", "must be Vertical or Mirror"));
        }
        self.snake.validate()?;
        if let Some(a) = &self.appearance {
            if a.size_tolerance
                .is_some_and(|t| !(t.is_finite() && t >= 1.0))
            {
                return Err(Error::invalid(
                    "appearance.size_tolerance",
                    "must be finite and >= 1",
                ));
            }
            if !(a.start_half_width.is_finite() && (0.05..=1.0).contains(&a.start_half_width)) {
                return Err(Error::invalid(
                    "appearance.start_half_width",
                    "must be in 0.05..=1",
                ));
            }
            if let Some(why) = a.hog.problem() {
                return Err(Error::invalid("appearance.hog", why));
            }
        }
        Ok(())
    }
}

/// A box `(x1, y1, x2, y2)`, inclusive pixels, as floats.
pub type Bounds = (f64, f64, f64, f64);

/// A pedestrian found in a frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Pedestrian {
    /// The converged contour, pixels, in order.
    pub contour: Vec<(i32, i32)>,
    /// Its bounding box `(x1, y1, x2, y2)`, inclusive pixels.
    pub bbox: (u32, u32, u32, u32),
    /// Distance, metres: from the disparities with a right image, else from the ground
    /// contact of the box's bottom row.
    pub distance_m: Option<f64>,
    /// The symmetry axis the snake started on, pixels.
    pub axis_x: f64,
    /// The axis lies in the central [`PedestrianParams::path_fraction`] of the columns.
    pub in_path: bool,
    /// The candidate's score, 0..1: the coverage contrast of a symmetric region, or for an
    /// [`Appearance`] proposal the logistic of twice its SVM score (0.5 on the boundary).
    pub score: f64,
}

/// The driver warning of a tracker's frame: [`warning`] over the pedestrians seen in it
/// (`unseen == 0`); a coasting track's prediction does not warn. Measured on the street rig's
/// design seeds 1-36 (329 frames where the warning was due): with the predictions too, 320
/// warnings given when due and 17 false alarms; without them 315 and 5.
pub fn tracked_warning(tracked: &[TrackedPedestrian], speed_kmh: f64, threshold_kmh: f64) -> bool {
    speed_kmh > threshold_kmh
        && tracked
            .iter()
            .any(|t| t.unseen == 0 && t.pedestrian.in_path)
}

/// `q` moved to the box `b`: its contour and axis mapped from its box to `b` (scaled about
/// the bottom centre), the path test made again.
fn moved(q: &Pedestrian, b: (u32, u32, u32, u32), width: u32, path_fraction: f64) -> Pedestrian {
    let axis_x = map_point((q.axis_x.round() as i32, 0), q.bbox, b).0 as f64;
    let half = path_fraction * width as f64 / 2.0;
    Pedestrian {
        contour: q.contour.iter().map(|&v| map_point(v, q.bbox, b)).collect(),
        bbox: b,
        axis_x,
        in_path: (axis_x - width as f64 / 2.0).abs() <= half,
        ..q.clone()
    }
}

/// The driver warning: faster than `threshold_kmh` with a pedestrian in the path.
pub fn warning(pedestrians: &[Pedestrian], speed_kmh: f64, threshold_kmh: f64) -> bool {
    speed_kmh > threshold_kmh && pedestrians.iter().any(|p| p.in_path)
}

/// A candidate region: axis (twice the column), feet row, height (px), score, and the
/// starting ellipse's half width and the rows it reaches past the region at either end (px).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Candidate {
    k: i32,
    bottom: i32,
    height: i32,
    score: f64,
    half_w: i32,
    pad: i32,
    /// Half the width of the region's box, px.
    box_half_w: f64,
}

impl Candidate {
    fn bbox(&self) -> (f64, f64, f64, f64) {
        let (x, hw) = (self.k as f64 / 2.0, self.box_half_w);
        (
            x - hw,
            (self.bottom - self.height) as f64,
            x + hw,
            self.bottom as f64,
        )
    }
}

/// IoU of two boxes `(x1, y1, x2, y2)` (inclusive pixels).
pub fn iou(a: (f64, f64, f64, f64), b: (f64, f64, f64, f64)) -> f64 {
    let iw = (a.2.min(b.2) - a.0.max(b.0) + 1.0).max(0.0);
    let ih = (a.3.min(b.3) - a.1.max(b.1) + 1.0).max(0.0);
    let area = |r: (f64, f64, f64, f64)| (r.2 - r.0 + 1.0).max(0.0) * (r.3 - r.1 + 1.0).max(0.0);
    let inter = iw * ih;
    if inter <= 0.0 {
        0.0
    } else {
        inter / (area(a) + area(b) - inter)
    }
}

/// Share of box `a`'s area inside box `b` (inclusive pixels).
pub(crate) fn inside(a: Bounds, b: Bounds) -> f64 {
    let iw = (a.2.min(b.2) - a.0.max(b.0) + 1.0).max(0.0);
    let ih = (a.3.min(b.3) - a.1.max(b.1) + 1.0).max(0.0);
    iw * ih / ((a.2 - a.0 + 1.0) * (a.3 - a.1 + 1.0)).max(1.0)
}

/// Suppression test: IoU above `max_iou`, or either box 70% inside the other.
fn overlaps(a: (f64, f64, f64, f64), b: (f64, f64, f64, f64), max_iou: f64) -> bool {
    iou(a, b) > max_iou || inside(a, b) > 0.7 || inside(b, a) > 0.7
}

/// The projection of a ground-frame point (metres) into the image.
fn project(cam: &Camera, p: DVec3) -> Option<DVec2> {
    let c = cam.rotation() * (p - cam.centre());
    (c.z > 1e-9).then(|| cam.intrinsics.to_pixel(DVec2::new(c.x / c.z, c.y / c.z)))
}

/// For each feet row: the ground distance (m) at the image's centre column and the pixel
/// height of a person of `h` m standing there; `None` above the horizon.
fn row_prior(cam: &Camera, y: f64, h: f64) -> Option<(f64, f64)> {
    let u = cam.width as f64 / 2.0;
    let g = cam.pixel_to_ground(DVec2::new(u, y))?;
    let feet = project(cam, DVec3::new(g.x, g.y, 0.0))?;
    let head = project(cam, DVec3::new(g.x, g.y, h))?;
    let dist = (g - DVec2::new(cam.pose.lateral, cam.pose.longitudinal)).length();
    Some((dist, (feet.y - head.y).abs()))
}

/// The pair-distance ranges (px, exclusive ends as the symmetry family takes them) of the
/// accumulators: geometric between the narrowest and widest person of the band.
fn width_ranges(cam: &Camera, p: &PedestrianParams) -> Vec<(u32, u32)> {
    let f = cam.intrinsics.fx;
    let lo = (f * 0.12 * p.height_m.0 / p.band_m.1).max(3.0);
    let hi = (f * 0.6 * p.height_m.1 / p.band_m.0)
        .min(cam.width as f64 - 1.0)
        .max(lo + 2.0);
    let n = p.width_bands;
    let r = (hi / lo).powf(1.0 / n as f64);
    (0..n)
        .map(|i| {
            let a = (lo * r.powi(i as i32)).floor() as u32;
            let b = (lo * r.powi(i as i32 + 1)).ceil() as u32 + 1;
            (a.saturating_sub(1), b.min(cam.width))
        })
        .filter(|(a, b)| a + 1 < *b)
        .collect()
}

/// The symmetric-coverage tables of a frame: for each width range, the running count down
/// the rows of "a vote within 1 px of axis k" (one column per accumulator index).
struct Coverage {
    ranges: Vec<(u32, u32)>,
    aw: usize,
    h: usize,
    /// `prefix[b][(y + 1) * aw + k]`: rows `0..=y` with a vote near `k` in range `b`.
    prefix: Vec<Vec<u32>>,
}

impl Coverage {
    fn new(ranges: Vec<(u32, u32)>, accs: &[Image<u32>]) -> Coverage {
        let (aw, h) = (accs[0].width() as usize, accs[0].height() as usize);
        let prefix = vehicle_vision_cpu::par::map_items(accs, 1, |acc| {
            // Row 0 is zeros; every later row is pushed (no zeroing of the whole table).
            let mut p = Vec::with_capacity((h + 1) * aw);
            p.resize(aw, 0u32);
            let mut near = vec![0u32; aw];
            for y in 0..h {
                let row = acc.row(y as u32);
                // A running count of the votes in the window k - 2 ..= k + 2 (clamped).
                let mut n: u32 = row[..aw.min(2)].iter().map(|&v| (v > 0) as u32).sum();
                for (k, o) in near.iter_mut().enumerate() {
                    if k + 2 < aw {
                        n += (row[k + 2] > 0) as u32;
                    }
                    if k >= 3 {
                        n -= (row[k - 3] > 0) as u32;
                    }
                    *o = (n > 0) as u32;
                }
                p.extend_from_within(y * aw..(y + 1) * aw);
                for (o, &b) in p[(y + 1) * aw..].iter_mut().zip(&near) {
                    *o += b;
                }
            }
            p
        });
        Coverage {
            ranges,
            aw,
            h,
            prefix,
        }
    }

    /// The accumulator whose range holds `d` px (the nearest one otherwise).
    fn band_of(&self, d: f64) -> usize {
        self.ranges
            .iter()
            .position(|&(a, b)| d > a as f64 && d < b as f64)
            .unwrap_or(if d <= self.ranges[0].0 as f64 {
                0
            } else {
                self.ranges.len() - 1
            })
    }

    /// Share of rows `y0 ..= y1` (clamped) with a vote near index `k` in range `b`.
    fn share(&self, b: usize, k: i64, y0: i64, y1: i64) -> f64 {
        if k < 0 || k >= self.aw as i64 {
            return 0.0;
        }
        let Some((a, z, rows)) = self.span(y0, y1) else {
            return 0.0;
        };
        let p = &self.prefix[b];
        (p[(z + 1) * self.aw + k as usize] - p[a * self.aw + k as usize]) as f64 / rows
    }

    /// The rows `y0 ..= y1` clamped to the image, `(first, last, the unclamped count)`;
    /// `None` when none lies inside.
    fn span(&self, y0: i64, y1: i64) -> Option<(usize, usize, f64)> {
        let a = y0.max(0) as usize;
        if y1 < 0 || (y1.min(self.h as i64 - 1) as usize) < a {
            return None;
        }
        let z = y1.min(self.h as i64 - 1) as usize;
        Some((a, z, (y1 - y0 + 1).max(1) as f64))
    }

    /// The score of a region: coverage at the axis, minus the mean coverage 0.4 H to either
    /// side, minus the mean coverage of the strips 0.15 H above the head and below the feet
    /// (a box cut short of the symmetric region it sits in scores less than the whole).
    fn score(&self, k: i64, bottom: i64, height: i64) -> f64 {
        let g = ScoreGeometry::of(self, bottom, height);
        let c = self.share(g.b, k, g.top, bottom);
        let side = 0.5
            * (self.share(g.b, k - g.off, g.top, bottom)
                + self.share(g.b, k + g.off, g.top, bottom));
        let ends = 0.5
            * (self.share(g.b, k, g.top - g.strip, g.top - 1)
                + self.share(g.b, k, bottom + 1, bottom + g.strip));
        c - side - ends
    }

    /// [`Coverage::share`] at every index `k` of `0..aw` at once.
    fn shares(&self, b: usize, y0: i64, y1: i64) -> Vec<f64> {
        let aw = self.aw;
        let Some((a, z, rows)) = self.span(y0, y1) else {
            return vec![0.0; aw];
        };
        let p = &self.prefix[b];
        p[(z + 1) * aw..(z + 2) * aw]
            .iter()
            .zip(&p[a * aw..(a + 1) * aw])
            .map(|(&hi, &lo)| (hi - lo) as f64 / rows)
            .collect()
    }

    /// [`Coverage::score`] of every even index `k` (axis steps of 1 px) for one region
    /// bottom and height: the same values, from whole rows of the tables.
    fn score_row(&self, bottom: i64, height: i64) -> Vec<f64> {
        let g = ScoreGeometry::of(self, bottom, height);
        let c = self.shares(g.b, g.top, bottom);
        let above = self.shares(g.b, g.top - g.strip, g.top - 1);
        let below = self.shares(g.b, bottom + 1, bottom + g.strip);
        let at = |k: i64| {
            if k < 0 || k >= self.aw as i64 {
                0.0
            } else {
                c[k as usize]
            }
        };
        (0..self.aw)
            .step_by(2)
            .map(|k| {
                let side = 0.5 * (at(k as i64 - g.off) + at(k as i64 + g.off));
                let ends = 0.5 * (above[k] + below[k]);
                c[k] - side - ends
            })
            .collect()
    }
}

/// The accumulator, top row, side offset (half px) and end strip of [`Coverage::score`]'s
/// region.
struct ScoreGeometry {
    b: usize,
    top: i64,
    off: i64,
    strip: i64,
}

impl ScoreGeometry {
    fn of(cov: &Coverage, bottom: i64, height: i64) -> ScoreGeometry {
        ScoreGeometry {
            b: cov.band_of(0.3 * height as f64),
            top: bottom - height,
            off: (0.8 * height as f64).round() as i64, // 0.4 H in half pixels
            strip: ((0.15 * height as f64).round() as i64).max(1),
        }
    }
}

/// The feet rows searched and the person heights (px) at each.
fn hypotheses(cam: &Camera, p: &PedestrianParams) -> Vec<(i32, Vec<i32>)> {
    let h = cam.height as i32;
    let step = (h / 120).max(2);
    let (lo, hi) = p.height_m;
    // Three heights across the prior (measured: heights 10% apart find fewer PennFudan
    // pedestrians, the extra hypotheses crowd the candidates).
    let heights = [
        lo + 0.15 * (hi - lo),
        0.5 * (lo + hi),
        hi - 0.15 * (hi - lo),
    ];
    let mut out = Vec::new();
    let mut y = h - 1;
    while y > 0 {
        if let Some((dist, _)) = row_prior(cam, y as f64 + 0.5, 1.0) {
            if dist >= p.band_m.0 * 0.9 && dist <= p.band_m.1 {
                let hs: Vec<i32> = heights
                    .iter()
                    .filter_map(|&m| row_prior(cam, y as f64 + 0.5, m))
                    .map(|(_, px)| px.round() as i32)
                    .filter(|&px| px >= 16 && px <= y + px / 4)
                    .collect();
                if !hs.is_empty() {
                    out.push((y, hs));
                }
            }
        }
        y -= step;
    }
    out
}

fn candidates(
    cov: &Coverage,
    hyp: &[(i32, Vec<i32>)],
    p: &PedestrianParams,
    depth: Option<(&Image<i16>, &Image<u8>)>,
) -> Vec<Candidate> {
    let all: Vec<Vec<Candidate>> = vehicle_vision_cpu::par::map_items(hyp, 1, |(y, hs)| {
        let mut v = Vec::new();
        for &hgt in hs {
            // Axis steps of 1 px (2 half px); a local maximum along the row of axes.
            let scores = cov.score_row(*y as i64, hgt as i64);
            for (i, &s) in scores.iter().enumerate() {
                let left = if i > 0 { scores[i - 1] } else { f64::MIN };
                let right = scores.get(i + 1).copied().unwrap_or(f64::MIN);
                if s >= p.min_score && s > left && s >= right {
                    v.push(Candidate {
                        k: 2 * i as i32,
                        bottom: *y,
                        height: hgt,
                        score: s,
                        half_w: (0.35 * hgt as f64).round() as i32,
                        pad: (0.08 * hgt as f64).round() as i32,
                        box_half_w: 0.25 * hgt as f64,
                    });
                }
            }
        }
        v
    });
    let mut all: Vec<Candidate> = all.into_iter().flatten().collect();
    all.sort_by(|a, b| {
        b.score
            .total_cmp(&a.score)
            .then(a.k.cmp(&b.k))
            .then(a.bottom.cmp(&b.bottom))
            .then(a.height.cmp(&b.height))
    });
    // Overlapping regions suppress each other, except (on a stereo pair) where their axes lie
    // at different depths: a walker seen past another.
    let axis_d = |c: &Candidate| {
        depth
            .and_then(|(d, m)| axis_disparity(c, d, m))
            .map(|s| s.1)
    };
    let mut kept: Vec<(Candidate, Option<i32>)> = Vec::new();
    for c in all {
        if kept.len() >= p.max_candidates {
            break;
        }
        let mut d = None;
        let mut clear = true;
        for (k, kd) in &kept {
            if !overlaps(k.bbox(), c.bbox(), 0.4) {
                continue;
            }
            if depth.is_some() && d.is_none() {
                d = Some(axis_d(&c));
            }
            let apart = matches!((kd, d.flatten()), (Some(a), Some(b)) if !same_depth(*a, b));
            if !apart {
                clear = false;
                break;
            }
        }
        if clear {
            let d = d.unwrap_or_else(|| axis_d(&c));
            kept.push((c, d));
        }
    }
    kept.into_iter().map(|(c, _)| c).collect()
}

/// The appearance proposals of a monocular frame (see [`Appearance`]): box and SVM score,
/// strongest first, suppressed as symmetric regions are, at most `max`.
fn appearance_proposals(
    colour: &RgbImage,
    cam: &Camera,
    p: &PedestrianParams,
    a: &Appearance,
) -> Result<Vec<(Bounds, f32)>> {
    let mut all: Vec<(Bounds, f32)> = baseline::detect_scored(colour, &a.hog)?
        .into_iter()
        .filter(|(b, _)| b.2 > b.0 + 1 && b.3 > b.1 + 3)
        .map(|(b, svm)| ((b.0 as f64, b.1 as f64, b.2 as f64, b.3 as f64), svm))
        .filter(|(b, _)| a.size_tolerance.is_none_or(|t| fits_prior(cam, p, *b, t)))
        .collect();
    let max = p.max_candidates;
    all.sort_by(|x, y| {
        y.1.total_cmp(&x.1)
            .then(x.0 .0.total_cmp(&y.0 .0))
            .then(x.0 .1.total_cmp(&y.0 .1))
    });
    let mut kept: Vec<(Bounds, f32)> = Vec::new();
    for q in all {
        if kept.len() >= max {
            break;
        }
        if kept.iter().all(|k| !overlaps(k.0, q.0, 0.4)) {
            kept.push(q);
        }
    }
    Ok(kept)
}

/// The ground-plane size prior of a box: its bottom row lies on the ground within the band
/// and its height is that of a person of [`PedestrianParams::height_m`] standing there, to a
/// factor `tol` either way.
fn fits_prior(cam: &Camera, p: &PedestrianParams, b: Bounds, tol: f64) -> bool {
    let y = b.3 + 0.5;
    let (Some((dist, lo)), Some((_, hi))) = (
        row_prior(cam, y, p.height_m.0),
        row_prior(cam, y, p.height_m.1),
    ) else {
        return false;
    };
    let h = b.3 - b.1 + 1.0;
    dist >= p.band_m.0 * 0.9 && dist <= p.band_m.1 && h >= lo / tol && h <= hi * tol
}

/// An SVM score as a candidate score in 0..1 (the logistic of twice the margin: 0.5 on
/// the SVM's boundary).
fn svm_score(svm: f32) -> f64 {
    1.0 / (1.0 + (-2.0 * svm as f64).exp())
}

/// The frame's candidates: appearance proposals on a monocular frame when
/// [`PedestrianParams::appearance`] is set, else symmetric regions.
fn frame_candidates(
    prep: &Prepared,
    colour: Option<&RgbImage>,
    stereo: bool,
    cam: &Camera,
    p: &PedestrianParams,
) -> Result<Vec<Candidate>> {
    match (&p.appearance, colour, stereo) {
        (Some(a), Some(rgb), false) => Ok(appearance_proposals(rgb, cam, p, a)?
            .into_iter()
            .map(|(b, svm)| Candidate {
                k: (b.0 + b.2) as i32,
                bottom: b.3 as i32,
                height: (b.3 - b.1 + 1.0) as i32,
                score: svm_score(svm),
                half_w: (a.start_half_width * (b.2 - b.0 + 1.0)).round() as i32,
                pad: 0,
                box_half_w: (b.2 - b.0) / 2.0,
            })
            .collect()),
        _ => Ok(candidates(&prep.cov, &hypotheses(cam, p), p, prep.depth())),
    }
}

/// The RGB image the appearance stage reads from a grey monocular frame (each channel the
/// grey value); `None` when the stage does not run (a stereo pair, or no [`Appearance`]).
fn grey_colour(
    left: &Image<u8>,
    right: Option<&Image<u8>>,
    p: &PedestrianParams,
) -> Result<Option<RgbImage>> {
    if p.appearance.is_none() || right.is_some() {
        return Ok(None);
    }
    let rgb = left.as_slice().iter().map(|&v| [v, v, v]).collect();
    RgbImage::from_vec(left.width(), left.height(), rgb).map(Some)
}

fn initial_contour(c: &Candidate, n: usize) -> Contour {
    Contour::ellipse(
        n,
        c.k,
        c.half_w,
        c.bottom - c.height - c.pad,
        c.bottom + c.pad,
    )
}

/// The starting contour of a candidate: on a stereo frame its silhouette in the distance band
/// ([`silhouette_contour`]) when it has one, else the ellipse of the region; on a monocular
/// frame the `shape` of its appearance proposal ([`person_template`]'s star or the ellipse);
/// `None` (the candidate is dropped) when its silhouette is not a person's.
fn start_contour(
    c: &Candidate,
    prep: &Prepared,
    n: usize,
    shape: Option<StartShape>,
) -> Option<Contour> {
    match (&prep.disp, &prep.mask) {
        (Some(d), Some(m)) => match silhouette_contour(c, d, m, n) {
            Some((_, true)) => None,
            Some((s, false)) => Some(s),
            None => Some(initial_contour(c, n)),
        },
        _ if shape == Some(StartShape::Template) => Some(template_contour(c.bbox(), n)),
        _ => Some(initial_contour(c, n)),
    }
}

/// The start shape of the frame's appearance proposals, when they run (a monocular frame
/// with [`PedestrianParams::appearance`] and colours).
fn proposal_shape(
    p: &PedestrianParams,
    colour: Option<&RgbImage>,
    stereo: bool,
) -> Option<StartShape> {
    p.appearance
        .filter(|_| colour.is_some() && !stereo)
        .map(|a| a.start)
}

/// The band pixels on a region's axis (its column ± 5% of its height, rows 30-90% of its
/// height above its feet) and their median disparity (1/16 px); `None` below 8 pixels.
fn axis_disparity(
    c: &Candidate,
    disp: &Image<i16>,
    mask: &Image<u8>,
) -> Option<(Vec<(i32, i32)>, i32)> {
    let (w, h) = (disp.width() as i32, disp.height() as i32);
    let hh = c.height.max(8);
    let ax = c.k / 2;
    let half = ((0.05 * hh as f64).round() as i32).max(1);
    let mut seeds = Vec::new();
    let mut vals = Vec::new();
    for y in (c.bottom - (0.9 * hh as f64) as i32).max(0)
        ..=(c.bottom - (0.3 * hh as f64) as i32).min(h - 1)
    {
        for x in (ax - half).max(0)..=(ax + half).min(w - 1) {
            let d = disp.row(y as u32)[x as usize];
            if mask.row(y as u32)[x as usize] > 0 && d > 0 {
                seeds.push((x, y));
                vals.push(d);
            }
        }
    }
    if vals.len() < 8 {
        return None;
    }
    let m = vals.len() / 2;
    let d0 = *vals.select_nth_unstable(m).1 as i32;
    Some((seeds, d0))
}

/// Disparities (1/16 px) of one surface: within 1/12 of the larger, at least 1 px.
fn same_depth(a: i32, b: i32) -> bool {
    (a - b).abs() <= (a.max(b) / 12).max(16)
}

/// The silhouette of a symmetric region in the distance band, as a star-shaped contour of `n`
/// points: the band pixels (of `mask`) near the region whose disparity lies within 1/12 (at
/// least 1 px) of the median disparity on the region's axis, connected to that axis; then from
/// their centroid, along `n` rays (from the top, clockwise), the last silhouette pixel before
/// the first gap wider than 4% of the region's height. `None` when the axis holds too few
/// band pixels. The flag is true when the silhouette is not a person's: a slice of a wider
/// surface ([`WIDE_ROWS`]) or a block that fills its box ([`MAX_SILHOUETTE_FILL`]).
fn silhouette_contour(
    c: &Candidate,
    disp: &Image<i16>,
    mask: &Image<u8>,
    n: usize,
) -> Option<(Contour, bool)> {
    let (w, h) = (disp.width() as i32, disp.height() as i32);
    let hh = c.height.max(8);
    let ax = c.k / 2;
    let x0 = (ax - (0.6 * hh as f64) as i32).max(0);
    let x1 = (ax + (0.6 * hh as f64) as i32).min(w - 1);
    let y0 = (c.bottom - (1.25 * hh as f64) as i32).max(0);
    let y1 = (c.bottom + (0.15 * hh as f64) as i32).min(h - 1);
    if x1 <= x0 || y1 <= y0 {
        return None;
    }
    let at = |x: i32, y: i32| disp.row(y as u32)[x as usize];
    let inb = |x: i32, y: i32| mask.row(y as u32)[x as usize] > 0;
    let (seeds, d0) = axis_disparity(c, disp, mask)?;
    let tol = (d0 / 12).max(16);
    let rw = (x1 - x0 + 1) as usize;
    let rh = (y1 - y0 + 1) as usize;
    let ok = |x: i32, y: i32| inb(x, y) && (at(x, y) as i32 - d0).abs() <= tol;
    let mut comp = vec![false; rw * rh];
    let mut stack: Vec<(i32, i32)> = seeds.into_iter().filter(|&(x, y)| ok(x, y)).collect();
    for &(x, y) in &stack {
        comp[(y - y0) as usize * rw + (x - x0) as usize] = true;
    }
    let (mut sx, mut sy, mut cnt) = (0i64, 0i64, 0i64);
    let (mut bx0, mut bx1, mut by0, mut by1) = (x1, x0, y1, y0);
    while let Some((x, y)) = stack.pop() {
        sx += x as i64;
        sy += y as i64;
        cnt += 1;
        (bx0, bx1, by0, by1) = (bx0.min(x), bx1.max(x), by0.min(y), by1.max(y));
        for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
            let (u, v) = (x + dx, y + dy);
            if u < x0 || u > x1 || v < y0 || v > y1 {
                continue;
            }
            let i = (v - y0) as usize * rw + (u - x0) as usize;
            if !comp[i] && ok(u, v) {
                comp[i] = true;
                stack.push((u, v));
            }
        }
    }
    if cnt < 16 {
        return None;
    }
    // A slice of a wider surface at the same depth (a block, a wall) reaches the sides of
    // the search window on many of its rows; a person standing clear of others does not.
    let wide = {
        let (mut rows, mut touching) = (0usize, 0usize);
        for y in 0..rh {
            let row = &comp[y * rw..(y + 1) * rw];
            if row.iter().any(|&b| b) {
                rows += 1;
                if (x0 > 0 && row[0]) || (x1 < w - 1 && row[rw - 1]) {
                    touching += 1;
                }
            }
        }
        touching as f64 >= WIDE_ROWS * rows as f64
    };
    // And a block's silhouette fills its box; a person's head, arms and legs leave corners.
    let box_area = (bx1 - bx0 + 1) as f64 * (by1 - by0 + 1) as f64;
    let not_person = wide || cnt as f64 / box_area > MAX_SILHOUETTE_FILL;
    let (cx, cy) = (sx as f64 / cnt as f64, sy as f64 / cnt as f64);
    let inside = |x: i32, y: i32| {
        x >= x0 && x <= x1 && y >= y0 && y <= y1 && comp[(y - y0) as usize * rw + (x - x0) as usize]
    };
    let gap = ((0.04 * hh as f64).round() as i32).max(2);
    let reach = (1.3 * hh as f64) as i32;
    let points: Vec<(i32, i32)> = (0..n)
        .map(|i| {
            let t = i as f64 / n as f64 * std::f64::consts::TAU;
            let (dx, dy) = (t.sin(), -t.cos());
            let mut last = (cx.round() as i32, cy.round() as i32);
            let mut out = 0;
            for r in 0..reach {
                let (x, y) = (
                    (cx + dx * r as f64).round() as i32,
                    (cy + dy * r as f64).round() as i32,
                );
                if inside(x, y) {
                    last = (x, y);
                    out = 0;
                } else {
                    out += 1;
                    if out > gap {
                        break;
                    }
                }
            }
            last
        })
        .collect();
    let top = points.iter().map(|p| p.1).min()?;
    let bottom = points.iter().map(|p| p.1).max()?;
    let hw = points.iter().map(|p| (p.0 - ax).abs()).max()?;
    Some((
        Contour {
            points,
            axis_x2: c.k,
            axis_top: top,
            axis_bottom: bottom.max(top),
            reach: hw + 2,
        },
        not_person,
    ))
}

/// Most share of its box a stereo detection's contour may fill (shoelace area over the box
/// area). Fitted on the street rig's design seeds (24 sequences, every fourth frame, one
/// frame at a time): the found pedestrians' filled contours cover a median 0.62 of their
/// boxes (10th-90th percentile 0.45-0.72), the false detections' (blocks: bins, poles,
/// parked cars) 0.66 (0.33-0.88). Found / false boxes: no limit 125 / 35, 0.78 125 / 29,
/// 0.75 123 / 26, 0.72 119 / 24, 0.66 97 / 19; the loosest limit that loses no one is taken.
pub const MAX_FILL: f64 = 0.78;

/// The camera depth (m, along the optical axis) of the road seen at pixel `(u, v)`; `None`
/// above the horizon.
fn road_depth(cam: &Camera, u: f64, v: f64) -> Option<f64> {
    let g = cam.pixel_to_ground(DVec2::new(u, v))?;
    Some((cam.rotation() * (DVec3::new(g.x, g.y, 0.0) - cam.centre())).z)
}

/// The image row where the road lies at camera depth `depth` (m) under column `x`: the ground
/// contact of something standing at that depth. `None` when the column sees no road there.
fn contact_row(cam: &Camera, x: f64, depth: f64) -> Option<f64> {
    let z_at = |v: f64| road_depth(cam, x, v);
    let h = cam.height as f64;
    // Depth falls down the rows below the horizon: bisect for the row of `depth`.
    let (mut lo, mut hi) = (cam.horizon_row(x).unwrap_or(0.0).max(0.0) + 0.5, h - 0.5);
    if z_at(hi)? > depth {
        return None;
    }
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        match z_at(mid) {
            Some(z) if z > depth => lo = mid,
            Some(_) => hi = mid,
            None => lo = mid,
        }
    }
    Some(0.5 * (lo + hi))
}

/// Most a stereo detection's box is stretched down to its ground contact (the road's row at
/// its measured distance under its axis), as a share of the contour's height. Measured on the
/// street rig's design seeds (36 sequences of 20 frames, tracked), with the edges of the whole
/// left image and the wide-surface check: no stretch finds 820 of 947 pedestrians at 161
/// false boxes (a cut contour fails the height checks, and its box the IoU of 0.5), 0.3 822
/// at 148, 0.6 830 at 139, 1.0 833 at 141.
pub const CONTACT_REACH: f64 = 0.6;

/// A candidate's silhouette is a slice of a wider surface at its depth (a parked car, a
/// wall, a block) when it reaches the sides of its search window (the axis ± 0.6 of the
/// region's height) on at least this share of its rows; such a candidate is dropped (a person
/// standing clear of others reaches neither side). Measured as [`CONTACT_REACH`] is: 0.25,
/// 0.5 and 0.75 give the same (830 found at 139-140 false boxes, against 834 at 176 without
/// the check); falling back to the ellipse start for them instead keeps 217 false boxes.
pub const WIDE_ROWS: f64 = 0.5;

/// Most share of its bounding box a candidate's silhouette in the band may fill; a fuller one
/// is a block (a bin, a pole, the end of a parked car) and the candidate is dropped. Measured
/// as [`CONTACT_REACH`] is, at a candidate score of 0.6: no limit finds 830 at 139 false
/// boxes, 0.85 830 at 122, 0.75 829 at 98, 0.7 823 at 78, 0.65 806 at 67. With 0.75 the
/// candidate score is refitted ([`PedestrianParams::min_score`]).
pub const MAX_SILHOUETTE_FILL: f64 = 0.75;

/// The area of a closed polygon (shoelace), px².
fn polygon_area(points: &[(i32, i32)]) -> f64 {
    let n = points.len();
    let twice: i64 = (0..n)
        .map(|i| {
            let (a, b) = (points[i], points[(i + 1) % n]);
            a.0 as i64 * b.1 as i64 - b.0 as i64 * a.1 as i64
        })
        .sum();
    twice.unsigned_abs() as f64 / 2.0
}

/// How much nearer than the road (px of disparity) a pixel must be to be kept.
pub const GROUND_MARGIN_PX: f64 = 1.0;

/// The disparity plane of the road for a rectified pair (the left camera `cam`, the right one
/// `baseline_m` to its right), raised by `margin_px`: the paper's stereo base segmentation,
/// with the pitch of the camera (the lanes pipeline's, when it runs). Exact for an
/// undistorted camera: the inverse depth of a plane is linear in the pixel.
pub fn ground_plane(
    cam: &Camera,
    baseline_m: f64,
    margin_px: f64,
) -> Result<crate::stereo::DisparityPlane> {
    let (w, h) = (cam.width as f64, cam.height as f64);
    let disp = |u: f64, v: f64| -> Option<f64> {
        let z = road_depth(cam, u, v)?;
        (z > 1e-6).then(|| cam.intrinsics.fx * baseline_m / z)
    };
    let v = h - 1.0;
    let (Some(d0), Some(d1)) = (disp(0.0, v), disp(w - 1.0, v)) else {
        return Err(Error::invalid("camera", "sees no road on its bottom row"));
    };
    // A second row a third of the way up from the bottom toward the horizon.
    let top = cam.horizon_row(w / 2.0).unwrap_or(0.0).max(0.0);
    let v2 = v - (v - top) / 3.0;
    let Some(d2) = disp(0.0, v2) else {
        return Err(Error::invalid("camera", "sees no road below its horizon"));
    };
    let ax = (d1 - d0) / (w - 1.0);
    let by = (d0 - d2) / (v - v2);
    let c0 = d0 - by * v + margin_px;
    crate::stereo::DisparityPlane::from_px(ax, by, c0)
}

/// The first submission's results: accumulators (host), field and disparities (device).
struct Prepared {
    cov: Coverage,
    field: DeviceImage,
    disp: Option<Image<i16>>,
    /// The band mask (stereo frames): band AND above the road.
    mask: Option<Image<u8>>,
}

impl Prepared {
    /// The disparities and the band mask of a stereo frame.
    fn depth(&self) -> Option<(&Image<i16>, &Image<u8>)> {
        self.disp.as_ref().zip(self.mask.as_ref())
    }
}

fn check_inputs(
    left: &Image<u8>,
    right: Option<&Image<u8>>,
    cam: &Camera,
    p: &PedestrianParams,
) -> Result<()> {
    p.validate()?;
    cam.validate()?;
    crate::image::ensure_not_empty("left", left)?;
    if left.dimensions() != (cam.width, cam.height) {
        return Err(Error::invalid(
            "left",
            format!(
                "is {}x{}, the camera {}x{}",
                left.width(),
                left.height(),
                cam.width,
                cam.height
            ),
        ));
    }
    if let Some(r) = right {
        crate::image::ensure_same_size("right", r.dimensions(), "left", left.dimensions())?;
    }
    cam.check_ground_visible()
}

fn prepare(
    ctx: &Context,
    left: &Image<u8>,
    right: Option<&Image<u8>>,
    cam: &Camera,
    p: &PedestrianParams,
) -> Result<Prepared> {
    let ranges = width_ranges(cam, p);
    if ranges.is_empty() {
        return Err(Error::invalid(
            "band_m",
            "leaves no person width in the image",
        ));
    }
    let mut rec = ctx.recorder();
    let l = rec.upload(left)?;
    let raw = l.clone();
    let (img, disp) = match right {
        Some(r) => {
            let r = rec.upload(r)?;
            let d = rec.stereo_bm(&l, &r, &p.stereo)?;
            let window = crate::stereo::band_window(
                cam.intrinsics.fx,
                p.baseline_m,
                p.band_m.0,
                p.band_m.1,
            )?;
            let band = rec.disparity_band_mask(&d, window)?;
            let plane = ground_plane(cam, p.baseline_m, GROUND_MARGIN_PX)?;
            let above = rec.disparity_above_plane(&d, &plane, 16)?;
            let mask = rec.mask_logic(MaskOp::And, &band, &above)?;
            let kept = rec.mask_logic(MaskOp::And, &l, &mask)?;
            (
                kept,
                Some((rec.readback::<i16>(&d)?, rec.readback::<u8>(&mask)?)),
            )
        }
        None => (l, None),
    };
    let (disp, mask) = match disp {
        Some((d, m)) => (Some(d), Some(m)),
        None => (None, None),
    };
    let gv = rec.sobel(&img, 1, 0, 3, Border::Reflect101)?;
    let gh = rec.sobel(&img, 0, 1, 3, Border::Reflect101)?;
    let mut accs = Vec::new();
    for &(d_min, d_max) in &ranges {
        let sp = SymmetryParams {
            mode: p.symmetry,
            kind: EdgeKind::Vertical,
            tv: p.tv,
            th: p.tv,
            d_min,
            d_max,
        };
        let acc = rec.symmetry_accumulate(&gv, &gh, &sp)?;
        accs.push(rec.readback::<u32>(&acc)?);
    }
    // On a stereo pair the snakes read the edges of the whole left image: the band-masked
    // image's own edges are the band's outline, which StereoBM's blocks fatten.
    let field = if disp.is_some() {
        let gv = rec.sobel(&raw, 1, 0, 3, Border::Reflect101)?;
        let gh = rec.sobel(&raw, 0, 1, 3, Border::Reflect101)?;
        rec.snake_field_of_gradients(&gv, &gh, p.tv)?
    } else {
        rec.snake_field_of_gradients(&gv, &gh, p.tv)?
    };
    rec.submit()?;
    let accs: Vec<Image<u32>> = accs.into_iter().map(|a| a.wait()).collect::<Result<_>>()?;
    let disp = disp.map(|d| d.wait()).transpose()?;
    let mask = mask.map(|m| m.wait()).transpose()?;
    Ok(Prepared {
        cov: Coverage::new(ranges, &accs),
        field,
        disp,
        mask,
    })
}

fn finish(
    contours: &[Contour],
    starts: &[(f64, f64, f64)],
    prep: &Prepared,
    cam: &Camera,
    p: &PedestrianParams,
) -> Vec<Pedestrian> {
    let (w, h) = (cam.width as i32, cam.height as i32);
    let window =
        crate::stereo::band_window(cam.intrinsics.fx, p.baseline_m, p.band_m.0, p.band_m.1)
            .unwrap_or((1, i16::MAX as i32));
    let mut out: Vec<Pedestrian> = Vec::new();
    let mut out_depth: Vec<Option<i32>> = Vec::new();
    for (c, &(axis_x, score, hyp_h)) in contours.iter().zip(starts) {
        let b = c.bbox();
        let bbox = (
            b.0.clamp(0, w - 1) as u32,
            b.1.clamp(0, h - 1) as u32,
            b.2.clamp(0, w - 1) as u32,
            b.3.clamp(0, h - 1) as u32,
        );
        if bbox.2 <= bbox.0 + 1 || bbox.3 <= bbox.1 + 3 {
            continue;
        }
        let distance_m = match &prep.disp {
            Some(d) => {
                let mut v: Vec<i16> = (bbox.1..=bbox.3)
                    .flat_map(|y| (bbox.0..=bbox.2).map(move |x| (x, y)))
                    .map(|(x, y)| d.row(y)[x as usize])
                    .filter(|&v| (window.0..=window.1).contains(&(v as i32)))
                    .collect();
                if v.is_empty() {
                    None
                } else {
                    let m = v.len() / 2;
                    let med = *v.select_nth_unstable(m).1 as f64 / 16.0;
                    Some(cam.intrinsics.fx * p.baseline_m / med)
                }
            }
            None => row_prior(cam, bbox.3 as f64 + 0.5, 1.0).map(|(d, _)| d),
        };
        let half = p.path_fraction * cam.width as f64 / 2.0;
        let in_path = (axis_x - cam.width as f64 / 2.0).abs() <= half;
        let mut points = c.points.clone();
        let mut bbox = bbox;
        // A stereo detection stands on the road: a contour that ends above the ground contact
        // of its distance (legs of the road's tone, too thin for the blocks) is stretched
        // down to it, its lower half scaled about the box's middle row.
        if prep.disp.is_some() {
            if let Some(v) = distance_m.and_then(|z| contact_row(cam, axis_x, z)) {
                let (top, bot) = (bbox.1 as f64, bbox.3 as f64);
                let v = v.round().min(h as f64 - 1.0);
                if v > bot + 1.0 && v - bot <= CONTACT_REACH * (bot - top + 1.0) {
                    let m = 0.5 * (top + bot);
                    let k = (v - m) / (bot - m).max(1.0);
                    for q in points.iter_mut() {
                        if (q.1 as f64) > m {
                            q.1 = (m + (q.1 as f64 - m) * k).round() as i32;
                        }
                    }
                    bbox.3 = v as u32;
                }
            }
        }
        let ped = Pedestrian {
            contour: points,
            bbox,
            distance_m,
            axis_x,
            in_path,
            score,
        };
        let fbox = |q: &Pedestrian| {
            (
                q.bbox.0 as f64,
                q.bbox.1 as f64,
                q.bbox.2 as f64,
                q.bbox.3 as f64,
            )
        };
        // The contour must still look like a person of the hypothesis: as tall (0.6-1.4 H) and
        // 0.15-0.8 times as wide as tall.
        let (bw, bh) = ((bbox.2 - bbox.0 + 1) as f64, (bbox.3 - bbox.1 + 1) as f64);
        let shaped =
            (0.15..=0.8).contains(&(bw / bh)) && (0.6..=1.4).contains(&(bh / hyp_h.max(1.0)));
        // On a stereo pair the silhouette must not fill its box as a block does (a person's
        // fills about 0.62 of it: head, arms and legs leave its corners empty).
        let filled = prep.disp.is_some() && polygon_area(&ped.contour) > MAX_FILL * bw * bh;
        // And, where the disparities give its distance, be as tall as a person (the prior's
        // heights, in metres). Measured on the design seeds, frame by frame at a candidate
        // score of 0.4: found pedestrians measure 1.31-1.72 m (5th-95th percentile), false
        // boxes 0.46-2.22 m; the check drops 40 of 108 false boxes and no found one.
        let tall = match (&prep.disp, distance_m) {
            (Some(_), Some(z)) => {
                let m = bh * z / cam.intrinsics.fy;
                m >= p.height_m.0 && m <= p.height_m.1
            }
            _ => true,
        };
        let shaped = shaped && !filled && tall;
        // Overlapping detections suppress each other, except (on a stereo pair) where their
        // axes lie at different depths.
        let depth = prep.depth().and_then(|(d, m)| {
            let at = Candidate {
                k: c.axis_x2,
                bottom: bbox.3 as i32,
                height: (bbox.3 - bbox.1 + 1) as i32,
                score,
                half_w: 0,
                pad: 0,
                box_half_w: 0.0,
            };
            axis_disparity(&at, d, m).map(|a| a.1)
        });
        let clear = out_depth.iter().zip(&out).all(|(qd, q)| {
            !overlaps(fbox(q), fbox(&ped), 0.5)
                || matches!((qd, depth), (Some(a), Some(b)) if !same_depth(*a, b))
        });
        if shaped && clear {
            out.push(ped);
            out_depth.push(depth);
        }
    }
    out
}

/// The pedestrians of a frame: `left` (8-bit grey, the camera's size) and, for the stereo
/// distance band, the rectified `right` image of the pair (else the monocular size prior).
/// Strongest first; empty when nothing qualifies. With [`PedestrianParams::appearance`] on a
/// monocular frame the appearance stage reads the grey image; [`detect_pedestrians_rgb`]
/// gives it the colours.
pub fn detect_pedestrians(
    ctx: &Context,
    left: &Image<u8>,
    right: Option<&Image<u8>>,
    cam: &Camera,
    p: &PedestrianParams,
) -> Result<Vec<Pedestrian>> {
    check_inputs(left, right, cam, p)?;
    let colour = grey_colour(left, right, p)?;
    detect_checked(ctx, left, right, colour.as_ref(), cam, p)
}

/// [`detect_pedestrians`] on colour frames: the kernels see the grey (BT.601) image, the
/// appearance stage the colours (HOG's gradient is that of the channel of largest gradient).
pub fn detect_pedestrians_rgb(
    ctx: &Context,
    left: &RgbImage,
    right: Option<&RgbImage>,
    cam: &Camera,
    p: &PedestrianParams,
) -> Result<Vec<Pedestrian>> {
    crate::image::ensure_not_empty("left", left)?;
    let l = vehicle_vision_cpu::color::to_gray(left)?;
    let r = right.map(vehicle_vision_cpu::color::to_gray).transpose()?;
    check_inputs(&l, r.as_ref(), cam, p)?;
    detect_checked(ctx, &l, r.as_ref(), Some(left), cam, p)
}

fn detect_checked(
    ctx: &Context,
    left: &Image<u8>,
    right: Option<&Image<u8>>,
    colour: Option<&RgbImage>,
    cam: &Camera,
    p: &PedestrianParams,
) -> Result<Vec<Pedestrian>> {
    let prep = prepare(ctx, left, right, cam, p)?;
    let shape = proposal_shape(p, colour, right.is_some());
    let cands: Vec<(Candidate, Contour)> =
        frame_candidates(&prep, colour, right.is_some(), cam, p)?
            .into_iter()
            .filter_map(|c| start_contour(&c, &prep, p.points, shape).map(|s| (c, s)))
            .collect();
    let (cands, contours): (Vec<Candidate>, Vec<Contour>) = cands.into_iter().unzip();
    let starts: Vec<(f64, f64, f64)> = cands
        .iter()
        .map(|c| (c.k as f64 / 2.0, c.score, c.height as f64))
        .collect();
    let mut rec = ctx.recorder();
    let pending = rec.snake_evolve(&prep.field, &contours, &p.snake)?;
    rec.submit()?;
    let (done, _) = pending.wait()?;
    Ok(finish(&done, &starts, &prep, cam, p))
}

/// The appearance proposals of a monocular colour frame before the snakes (see
/// [`Appearance`]), strongest first: box `(x1, y1, x2, y2)` and SVM score; for evaluation and
/// drawing. Empty without [`PedestrianParams::appearance`].
pub fn appearance_regions(
    left: &RgbImage,
    cam: &Camera,
    p: &PedestrianParams,
) -> Result<Vec<(Bounds, f32)>> {
    crate::image::ensure_not_empty("left", left)?;
    let l = vehicle_vision_cpu::color::to_gray(left)?;
    check_inputs(&l, None, cam, p)?;
    match &p.appearance {
        Some(a) => appearance_proposals(left, cam, p, a),
        None => Ok(Vec::new()),
    }
}

/// The candidate regions of a frame before the snakes, strongest first: boxes `(x1, y1, x2,
/// y2)` (the axis ± 0.25 H, the hypothesis' rows) and their scores; for evaluation and
/// drawing.
pub fn candidate_regions(
    ctx: &Context,
    left: &Image<u8>,
    right: Option<&Image<u8>>,
    cam: &Camera,
    p: &PedestrianParams,
) -> Result<Vec<(Bounds, f64)>> {
    check_inputs(left, right, cam, p)?;
    let prep = prepare(ctx, left, right, cam, p)?;
    Ok(candidates(&prep.cov, &hypotheses(cam, p), p, prep.depth())
        .iter()
        .map(|c| (c.bbox(), c.score))
        .collect())
}

/// A pedestrian with the identity its track keeps over the frames.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackedPedestrian {
    /// Track identity (from 1, never reused).
    pub id: u32,
    /// The detection of this frame.
    pub pedestrian: Pedestrian,
    /// Frames in a row the track has been seen (0 for a prediction).
    pub age: u32,
    /// Frames since the detector last saw the track: 0 when `pedestrian` is this frame's
    /// detection, `1..=`[`PedestrianTracker::coast`] when it is the track's prediction (the
    /// last contour moved by the track's image motion).
    pub unseen: u32,
}

#[derive(Debug, Clone)]
struct Track {
    id: u32,
    last: Pedestrian,
    misses: u32,
    age: u32,
    /// Frames seen in the track's life.
    seen: u32,
    /// Image motion of the box a frame, px: (centre column, bottom row); zero until the
    /// track has been seen twice.
    vel: (f64, f64),
    /// Growth of the box a frame (height over the last height; 1 until seen twice).
    scale: f64,
}

impl Track {
    /// The last box moved by the track's motion over the frames since it was seen, clamped
    /// to the image.
    fn predicted(&self, w: u32, h: u32) -> (u32, u32, u32, u32) {
        let b = self.last.bbox;
        let k = (self.misses + 1) as f64;
        let g = self.scale.powi(self.misses as i32 + 1);
        let cx = (b.0 + b.2) as f64 / 2.0 + self.vel.0 * k;
        let bottom = b.3 as f64 + self.vel.1 * k;
        let (bw, bh) = ((b.2 - b.0) as f64 * g, (b.3 - b.1) as f64 * g);
        let sx = |v: f64| v.round().clamp(0.0, w as f64 - 1.0) as u32;
        let sy = |v: f64| v.round().clamp(0.0, h as f64 - 1.0) as u32;
        (
            sx(cx - bw / 2.0),
            sy(bottom - bh),
            sx(cx + bw / 2.0),
            sy(bottom),
        )
    }
}

/// `v` mapped from the box `from` to the box `to`: scaled about the bottom centre.
fn map_point(v: (i32, i32), from: (u32, u32, u32, u32), to: (u32, u32, u32, u32)) -> (i32, i32) {
    let (fc, tc) = ((from.0 + from.2) as f64 / 2.0, (to.0 + to.2) as f64 / 2.0);
    let sx = (to.2 - to.0).max(1) as f64 / (from.2 - from.0).max(1) as f64;
    let sy = (to.3 - to.1).max(1) as f64 / (from.3 - from.1).max(1) as f64;
    (
        (tc + (v.0 as f64 - fc) * sx).round() as i32,
        (to.3 as f64 + (v.1 as f64 - from.3 as f64) * sy).round() as i32,
    )
}

/// Frame-to-frame tracking: each frame's snakes start from the previous contours, moved by
/// the track's image motion (the box centre's and bottom row's displacement a frame, averaged
/// over the last two, at most 0.4 of the box width and 0.1 of its height a frame) and scaled
/// by its growth (the box height's ratio a frame, averaged over the last two, within
/// 0.8-1.25: a walker the car approaches grows), then new
/// candidates away from the tracks are added. A track ends after `max_misses` frames without
/// a contour whose region keeps [`PedestrianTracker::keep_score`]; meanwhile an established
/// track is reported at its predicted place for [`PedestrianTracker::coast`] frames
/// ([`TrackedPedestrian::unseen`] says so).
///
/// The motion prediction, measured on the street rig's design seeds 1-36 (the detection
/// score 0.55, no coasting): identity switches 13 -> 8, tracks kept 86.1% -> 86.5%, 847 ->
/// 845 of 947 pedestrians found at 0.175 -> 0.178 false detections a frame. The growth, with
/// the coasting of [`PedestrianTracker::new`]: 860 -> 861 found at 0.168 -> 0.165, tracks
/// 88.0% -> 88.1%; of the predictions reported, 23 -> 25 meet a walker and 19 -> 15 do not
/// (of those 15, 12 are false tracks that coast, not walkers missed).
#[derive(Debug, Clone)]
pub struct PedestrianTracker {
    /// Detector settings.
    pub params: PedestrianParams,
    /// Least score a tracked region keeps (below [`PedestrianParams::min_score`]: hysteresis).
    pub keep_score: f64,
    /// Frames a track survives unseen.
    pub max_misses: u32,
    /// Frames an established track (seen in at least [`PedestrianTracker::coast_after`]
    /// frames) is reported at its predicted place while the detector misses it (at most
    /// `max_misses`; 0: never).
    pub coast: u32,
    /// Frames a track must have been seen before it coasts.
    pub coast_after: u32,
    tracks: Vec<Track>,
    next_id: u32,
}

impl PedestrianTracker {
    /// A tracker with no tracks; `keep_score` 0.6 of the detection score, 2 misses, one frame
    /// of coasting after 3 frames seen.
    ///
    /// The coasting was measured on the street rig's design seeds 1-36 (20 frames each, the
    /// detection score 0.55): without it 89.2% of the pedestrians found at 0.178 false
    /// detections a frame, tracks kept 86.5%; one frame after 3 seen 91.3% at 0.208, 88.4%;
    /// after 5 seen 90.8% at 0.196; after 8 seen 90.4% at 0.185; two frames after 3 seen
    /// 91.8% at 0.261. Most false detections are tracks of one frame (88 of 150), which never
    /// coast. With the detection score raised to 0.6 ([`PedestrianParams::min_score`]): one
    /// frame after 3 seen 90.8% at 0.168, tracks 88.0% (the defaults); after 5 seen 90.3% at
    /// 0.158; two frames after 5 seen 90.7% at 0.194. With the box growth predicted too: 90.9%
    /// at 0.165, tracks 88.1% (0.55: 91.6% at 0.204).
    pub fn new(params: PedestrianParams) -> Result<Self> {
        params.validate()?;
        Ok(PedestrianTracker {
            keep_score: 0.6 * params.min_score,
            max_misses: 2,
            coast: 1,
            coast_after: 3,
            params,
            tracks: Vec::new(),
            next_id: 1,
        })
    }

    /// Tracks of the last frame (seen or not).
    pub fn len(&self) -> usize {
        self.tracks.len()
    }

    /// True without tracks.
    pub fn is_empty(&self) -> bool {
        self.tracks.is_empty()
    }

    /// One frame: the tracked pedestrians seen in it, strongest first.
    ///
    /// The snakes of the frame start from each track's last contour and from the frame's new
    /// candidates, all in one dispatch. A converged track contour counts while its region
    /// keeps [`PedestrianTracker::keep_score`]; then the detections (suppressed as
    /// [`detect_pedestrians`] does) are given to the tracks greedily by box overlap (an IoU
    /// of at least 0.3 with the track's predicted box, the oldest track first); the rest start
    /// tracks. Tracks left without a detection coast (see [`PedestrianTracker::coast`]). With
    /// [`Appearance`] proposals (a monocular frame), a track's contour counts while a proposal
    /// of the frame covers it (IoU >= 0.5), scored as that proposal; the proposals
    /// read the grey frame ([`PedestrianTracker::update_rgb`] gives them the colours).
    pub fn update(
        &mut self,
        ctx: &Context,
        left: &Image<u8>,
        right: Option<&Image<u8>>,
        cam: &Camera,
    ) -> Result<Vec<TrackedPedestrian>> {
        check_inputs(left, right, cam, &self.params)?;
        let colour = grey_colour(left, right, &self.params)?;
        self.update_checked(ctx, left, right, colour.as_ref(), cam)
    }

    /// [`PedestrianTracker::update`] on colour frames (the kernels see them in grey, BT.601).
    pub fn update_rgb(
        &mut self,
        ctx: &Context,
        left: &RgbImage,
        right: Option<&RgbImage>,
        cam: &Camera,
    ) -> Result<Vec<TrackedPedestrian>> {
        crate::image::ensure_not_empty("left", left)?;
        let l = vehicle_vision_cpu::color::to_gray(left)?;
        let r = right.map(vehicle_vision_cpu::color::to_gray).transpose()?;
        check_inputs(&l, r.as_ref(), cam, &self.params)?;
        let colour = (self.params.appearance.is_some() && r.is_none()).then_some(left);
        self.update_checked(ctx, &l, r.as_ref(), colour, cam)
    }

    fn update_checked(
        &mut self,
        ctx: &Context,
        left: &Image<u8>,
        right: Option<&Image<u8>>,
        colour: Option<&RgbImage>,
        cam: &Camera,
    ) -> Result<Vec<TrackedPedestrian>> {
        let p = self.params;
        let prep = prepare(ctx, left, right, cam, &p)?;
        let n = p.points;
        let mut contours = Vec::new();
        let mut starts = Vec::new();
        let mut seeded = Vec::new();
        for t in &self.tracks {
            let b = t.predicted(cam.width, cam.height);
            let k = (b.0 + b.2) as i32;
            let mut c = Contour::ellipse(n, k, ((b.2 - b.0) / 2) as i32, b.1 as i32, b.3 as i32);
            if t.last.contour.len() == n {
                c.points = t
                    .last
                    .contour
                    .iter()
                    .map(|&q| map_point(q, t.last.bbox, b))
                    .collect();
            }
            // On a stereo frame the track's silhouette of this frame, found from its predicted
            // box, when it has one (the walker has moved; the snake alone lags behind).
            let at = Candidate {
                k,
                bottom: b.3 as i32,
                height: (b.3 - b.1 + 1) as i32,
                score: t.last.score,
                half_w: ((b.2 - b.0) / 2) as i32,
                pad: 0,
                box_half_w: (b.2 - b.0) as f64 / 2.0,
            };
            if let (Some(d), Some(m)) = (&prep.disp, &prep.mask) {
                if let Some((s, _)) = silhouette_contour(&at, d, m, n) {
                    c = s;
                }
            }
            contours.push(c);
            starts.push((k as f64 / 2.0, t.last.score, (b.3 - b.1 + 1) as f64));
            seeded.push(true);
        }
        let cands = frame_candidates(&prep, colour, right.is_some(), cam, &p)?;
        let shape = proposal_shape(&p, colour, right.is_some());
        for c in &cands {
            let Some(s) = start_contour(c, &prep, n, shape) else {
                continue;
            };
            contours.push(s);
            starts.push((c.k as f64 / 2.0, c.score, c.height as f64));
            seeded.push(false);
        }
        let mut rec = ctx.recorder();
        let pending = rec.snake_evolve(&prep.field, &contours, &p.snake)?;
        rec.submit()?;
        let (done, _) = pending.wait()?;
        // Rescore the converged track contours on this frame; drop those that lost it.
        let mut keep_c = Vec::new();
        let mut keep_s = Vec::new();
        for ((c, &(ax, s0, h0)), &seed) in done.iter().zip(&starts).zip(&seeded) {
            let score = if seed && colour.is_some() {
                // Appearance proposals: a track holds while a proposal of this frame covers
                // its contour (IoU >= 0.5), with that proposal's score.
                let b = c.bbox();
                let fb = (b.0 as f64, b.1 as f64, b.2 as f64, b.3 as f64);
                cands
                    .iter()
                    .filter(|q| iou(q.bbox(), fb) >= 0.5)
                    .map(|q| q.score)
                    .fold(0.0, f64::max)
            } else if seed {
                let b = c.bbox();
                prep.cov
                    .score((b.0 + b.2) as i64, b.3 as i64, (b.3 - b.1).max(1) as i64)
            } else {
                s0
            };
            if score >= if seed { self.keep_score } else { p.min_score } {
                keep_c.push(c.clone());
                keep_s.push((ax, score, h0));
            }
        }
        let mut order: Vec<usize> = (0..keep_c.len()).collect();
        order.sort_by(|&a, &b| keep_s[b].1.total_cmp(&keep_s[a].1).then(a.cmp(&b)));
        let keep_c: Vec<Contour> = order.iter().map(|&i| keep_c[i].clone()).collect();
        let keep_s: Vec<(f64, f64, f64)> = order.iter().map(|&i| keep_s[i]).collect();
        let dets = finish(&keep_c, &keep_s, &prep, cam, &p);
        // Association: the oldest tracks choose first.
        let fb = |b: (u32, u32, u32, u32)| (b.0 as f64, b.1 as f64, b.2 as f64, b.3 as f64);
        let mut taken = vec![false; dets.len()];
        let mut idx: Vec<usize> = (0..self.tracks.len()).collect();
        idx.sort_by_key(|&i| (std::cmp::Reverse(self.tracks[i].age), self.tracks[i].id));
        let mut out = Vec::new();
        let (w, h) = (cam.width, cam.height);
        for i in idx {
            let last = fb(self.tracks[i].predicted(w, h));
            let best = dets
                .iter()
                .enumerate()
                .filter(|(j, _)| !taken[*j])
                .map(|(j, d)| (j, iou(last, fb(d.bbox))))
                .filter(|(_, v)| *v >= 0.3)
                .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)));
            let t = &mut self.tracks[i];
            match best {
                Some((j, _)) => {
                    taken[j] = true;
                    let (a, b) = (t.last.bbox, dets[j].bbox);
                    let k = (t.misses + 1) as f64;
                    let v = (
                        ((b.0 + b.2) as f64 - (a.0 + a.2) as f64) / (2.0 * k),
                        (b.3 as f64 - a.3 as f64) / k,
                    );
                    // Averaged with the last estimate when the track was seen in the frame
                    // before and the one before that (its motion and growth are known).
                    let known = t.misses == 0 && t.age >= 2;
                    let v = if known {
                        (0.5 * (t.vel.0 + v.0), 0.5 * (t.vel.1 + v.1))
                    } else {
                        v
                    };
                    // A person moves less than half its width and a tenth of its height a
                    // frame; a larger jump is a detection that moved to something else.
                    let (bw, bh) = ((b.2 - b.0 + 1) as f64, (b.3 - b.1 + 1) as f64);
                    t.vel = (
                        v.0.clamp(-0.4 * bw, 0.4 * bw),
                        v.1.clamp(-0.1 * bh, 0.1 * bh),
                    );
                    let g = ((bh - 1.0).max(1.0) / (a.3 - a.1).max(1) as f64).powf(1.0 / k);
                    let g = if known { 0.5 * (t.scale + g) } else { g };
                    t.scale = g.clamp(0.8, 1.25);
                    t.last = dets[j].clone();
                    t.misses = 0;
                    t.age += 1;
                    t.seen += 1;
                    out.push(TrackedPedestrian {
                        id: t.id,
                        pedestrian: dets[j].clone(),
                        age: t.age,
                        unseen: 0,
                    });
                }
                None => {
                    let guess = t.predicted(w, h);
                    t.misses += 1;
                    t.age = 0;
                    if t.misses <= self.coast.min(self.max_misses) && t.seen >= self.coast_after {
                        out.push(TrackedPedestrian {
                            id: t.id,
                            pedestrian: moved(&t.last, guess, cam.width, p.path_fraction),
                            age: 0,
                            unseen: t.misses,
                        });
                    }
                }
            }
        }
        let max = self.max_misses;
        self.tracks.retain(|t| t.misses <= max);
        for (j, d) in dets.into_iter().enumerate() {
            if taken[j] {
                continue;
            }
            let id = self.next_id;
            self.next_id += 1;
            self.tracks.push(Track {
                id,
                last: d.clone(),
                misses: 0,
                age: 1,
                seen: 1,
                vel: (0.0, 0.0),
                scale: 1.0,
            });
            out.push(TrackedPedestrian {
                id,
                pedestrian: d,
                age: 1,
                unseen: 0,
            });
        }
        out.sort_by(|a, b| {
            b.pedestrian
                .score
                .total_cmp(&a.pedestrian.score)
                .then(a.id.cmp(&b.id))
        });
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_pcg::Pcg64;

    /// A track's prediction moves its box by the motion and grows it by the growth a frame,
    /// for each frame since it was seen, about the bottom centre; the contour follows.
    #[test]
    fn a_tracks_prediction_moves_and_grows_its_box() {
        let last = Pedestrian {
            contour: vec![(100, 100), (110, 160), (90, 160)],
            bbox: (90, 100, 110, 160),
            distance_m: Some(10.0),
            axis_x: 100.0,
            in_path: false,
            score: 0.8,
        };
        let mut t = Track {
            id: 1,
            last: last.clone(),
            misses: 0,
            age: 3,
            seen: 3,
            vel: (4.0, 2.0),
            scale: 1.1,
        };
        // Centre 100 + 4, bottom 160 + 2, 20 x 60 grown to 22 x 66.
        assert_eq!(t.predicted(640, 480), (93, 96, 115, 162));
        t.misses = 1;
        // Two frames: centre 108, bottom 164, 24.2 x 72.6.
        assert_eq!(t.predicted(640, 480), (96, 91, 120, 164));
        let b = t.predicted(640, 480);
        let m = moved(&last, b, 640, 1.0 / 3.0);
        assert_eq!(m.bbox, b);
        assert_eq!(m.contour, vec![(108, 91), (120, 164), (96, 164)]);
        assert_eq!(m.axis_x, 108.0);
        assert!(!m.in_path);
        // Clamped to the image.
        t.vel = (-80.0, 0.0);
        assert_eq!(t.predicted(640, 480).0, 0);
    }

    /// The coverage tables' running window and the whole-row scores give exactly what a
    /// direct count and [`Coverage::score`] give, on sparse random accumulators (narrow
    /// ones included) over regions that leave the image at the top and the bottom.
    #[test]
    fn coverage_rows_equal_the_direct_sums() {
        let mut rng = Pcg64::seed_from_u64(7);
        for (aw, h) in [(1u32, 9u32), (2, 5), (5, 7), (64, 40), (131, 61)] {
            let accs: Vec<Image<u32>> = (0..3)
                .map(|_| {
                    Image::from_fn(aw, h, |_, _| (rng.random_range(0..10) == 0) as u32).unwrap()
                })
                .collect();
            let cov = Coverage::new(vec![(2, 6), (5, 12), (11, 30)], &accs);
            let (aw, h) = (aw as usize, h as usize);
            for (b, acc) in accs.iter().enumerate() {
                for y in 0..h {
                    for k in 0..aw {
                        let near = (k.saturating_sub(2)..(k + 3).min(aw))
                            .any(|i| acc.get(i as u32, y as u32).unwrap() > 0);
                        let p = &cov.prefix[b];
                        assert_eq!(p[(y + 1) * aw + k] - p[y * aw + k], near as u32);
                    }
                }
            }
            for bottom in -3..h as i64 + 4 {
                for height in [1i64, 2, 7, 20, 45] {
                    let row = cov.score_row(bottom, height);
                    assert_eq!(row.len(), aw.div_ceil(2));
                    for (i, &s) in row.iter().enumerate() {
                        let want = cov.score(2 * i as i64, bottom, height);
                        assert_eq!(s.to_bits(), want.to_bits(), "k {} bottom {bottom}", 2 * i);
                    }
                }
            }
        }
    }

    /// A disparity map (1/16 px) and band mask with a person-like shape at 20 px of
    /// disparity (a torso over two legs with a gap between them) and a block at 12 px
    /// touching its right side.
    fn scene() -> (Image<i16>, Image<u8>, Image<u8>) {
        let (w, h) = (200u32, 200u32);
        let mut d = Image::<i16>::new(w, h).unwrap();
        let mut m = Image::<u8>::new(w, h).unwrap();
        let mut person = Image::<u8>::new(w, h).unwrap();
        for y in 0..h {
            for x in 0..w {
                let (xi, yi) = (x as i32, y as i32);
                let head = (xi - 100).pow(2) + (yi - 48).pow(2) <= 64;
                let torso = (88..=112).contains(&xi) && (56..=110).contains(&yi);
                let legs = (110..=160).contains(&yi)
                    && ((86..=93).contains(&xi) || (107..=114).contains(&xi));
                let block = (113..=150).contains(&xi) && (90..=160).contains(&yi);
                let i = x as usize;
                if head || torso || legs {
                    d.row_mut(y)[i] = 320;
                    m.row_mut(y)[i] = 255;
                    person.row_mut(y)[i] = 255;
                } else if block {
                    d.row_mut(y)[i] = 192;
                    m.row_mut(y)[i] = 255;
                }
            }
        }
        (d, m, person)
    }

    fn candidate(axis: i32, bottom: i32, height: i32) -> Candidate {
        Candidate {
            k: 2 * axis,
            bottom,
            height,
            score: 1.0,
            half_w: height / 3,
            pad: 0,
            box_half_w: height as f64 / 4.0,
        }
    }

    #[test]
    fn the_silhouette_follows_the_person_and_not_the_block_beside_it() {
        let (d, m, person) = scene();
        let (c, wide) = silhouette_contour(&candidate(100, 160, 120), &d, &m, 40).unwrap();
        assert!(!wide);
        assert_eq!(c.points.len(), 40);
        let (x0, y0, x1, y1) = c.bbox();
        assert!(x0 >= 86 && x1 <= 114, "{:?}", c.bbox());
        // From the head down into the legs; rays from the centroid leave the two vertical
        // legs part way down (the star's limit: the legs' lower halves are cut).
        assert!(
            (38..=42).contains(&y0) && y1 >= 120,
            "{:?} {:?}",
            c.bbox(),
            c.points
        );
        let iou = eval::mask_iou(&c.points, &person, 255);
        assert!(iou >= 0.65, "contour IoU {iou}"); // measured 0.69
                                                   // The ray straight down stops at the gap between the legs.
        let (_, bottom_mid) = c.points[20];
        assert!((105..=115).contains(&bottom_mid), "{:?}", c.points[20]);
    }

    #[test]
    fn a_slice_of_a_wide_surface_and_a_block_are_flagged_and_a_person_is_not() {
        let (w, h) = (200u32, 200u32);
        let mut d = Image::<i16>::new(w, h).unwrap();
        let mut m = Image::<u8>::new(w, h).unwrap();
        // A wall of one depth over rows 80..=160 and every column.
        for y in 80..=160 {
            d.row_mut(y).fill(320);
            m.row_mut(y).fill(255);
        }
        let (c, wide) = silhouette_contour(&candidate(100, 160, 60), &d, &m, 40).unwrap();
        assert!(wide, "{:?}", c.bbox());
        // A post of a person's size standing alone fills its box.
        let mut d = Image::<i16>::new(w, h).unwrap();
        let mut m = Image::<u8>::new(w, h).unwrap();
        for y in 60..=160 {
            d.row_mut(y)[90..=110].fill(320);
            m.row_mut(y)[90..=110].fill(255);
        }
        let (c, block) = silhouette_contour(&candidate(100, 160, 100), &d, &m, 40).unwrap();
        assert!(block, "{:?}", c.bbox());
        // The scene's person stands 8 px of disparity in front of its block: not wide.
        let (d, m, _) = scene();
        assert!(
            !silhouette_contour(&candidate(100, 160, 120), &d, &m, 40)
                .unwrap()
                .1
        );
    }

    #[test]
    fn the_ground_contact_row_of_a_depth() {
        let cam = rig::rig_camera();
        // Level camera 1.2 m high, f = 500 px, horizon on row 240: row 240 + 500 * 1.2 / z.
        for z in [6.0, 12.0, 24.0] {
            let v = contact_row(&cam, 320.0, z).unwrap();
            assert!((v - (240.0 + 600.0 / z)).abs() < 0.01, "{z} m: row {v}");
        }
        // Nearer than the bottom row sees (z < 600 / 239.5 m): no contact in the image.
        assert!(contact_row(&cam, 320.0, 2.0).is_none());
    }

    #[test]
    fn an_axis_without_band_pixels_has_no_silhouette() {
        let (d, m, _) = scene();
        assert!(silhouette_contour(&candidate(30, 160, 120), &d, &m, 40).is_none());
        assert!(axis_disparity(&candidate(30, 160, 120), &d, &m).is_none());
        let (_, d0) = axis_disparity(&candidate(100, 160, 120), &d, &m).unwrap();
        assert_eq!(d0, 320);
        assert!(same_depth(320, 300) && !same_depth(320, 192) && same_depth(20, 35));
    }

    #[test]
    fn the_template_start_is_a_person_in_its_box() {
        let g = person_template();
        assert_eq!(g.len(), TEMPLATE_COLS * TEMPLATE_ROWS);
        // Mirror-symmetric, as built.
        for y in 0..TEMPLATE_ROWS {
            for x in 0..TEMPLATE_COLS {
                let i = y * TEMPLATE_COLS + x;
                assert_eq!(
                    g[i],
                    g[y * TEMPLATE_COLS + TEMPLATE_COLS - 1 - x],
                    "({x}, {y})"
                );
            }
        }
        let b = (100.0, 50.0, 163.0, 177.0);
        for n in [5, 40, 64] {
            let c = template_contour(b, n);
            assert_eq!(c.points.len(), n);
            let (x0, y0, x1, y1) = c.bbox();
            // Inside the box widened by the grid's margin, as tall as most of the box, and a
            // person's width: under half its height.
            let (mw, mh) = (TEMPLATE_MARGIN * 64.0, TEMPLATE_MARGIN * 128.0);
            assert!(
                x0 as f64 >= b.0 - mw && x1 as f64 <= b.2 + mw,
                "{n}: {:?}",
                c.bbox()
            );
            assert!(
                y0 as f64 >= b.1 - mh && y1 as f64 <= b.3 + mh,
                "{n}: {:?}",
                c.bbox()
            );
            if n >= 40 {
                assert!((y1 - y0) as f64 >= 0.8 * 128.0, "{n}: {:?}", c.bbox());
                assert!(
                    ((x1 - x0) as f64) < 0.5 * (y1 - y0) as f64,
                    "{n}: {:?}",
                    c.bbox()
                );
            }
            assert_eq!(c.axis_x2, 263);
            c.validate(0).unwrap();
        }
    }

    #[test]
    fn the_shoelace_area_of_a_rectangle_and_a_triangle() {
        assert_eq!(polygon_area(&[(0, 0), (10, 0), (10, 20), (0, 20)]), 200.0);
        assert_eq!(polygon_area(&[(0, 0), (0, 20), (10, 20), (10, 0)]), 200.0);
        assert_eq!(polygon_area(&[(0, 0), (4, 0), (0, 3)]), 6.0);
    }
}
