//! MAV line following (seed 001): a micro aerial vehicle with a camera tilted about 45° down,
//! 1-2 m up, follows a linear structure. Two branches turn frames into a binary image of the
//! line, a common tail turns that image into a command, and a fusion of the two branches (the
//! paper's future work) runs both.
//!
//! # The edge branch ([`edge_line`])
//! The paper's colour filter AND Canny, in one submission:
//! 1. **Colour filter** ([`ColourFilter`]): an HSV range (OpenCV's HSV, H in 0..180; a range
//!    whose hue runs from high to low wraps through red), or, for thin grey wires of unknown
//!    colour, [`ColourFilter::Thin`]: a white top-hat OR black top-hat over a square wider than
//!    the wire, above a threshold, on pixels of low saturation.
//! 2. The colour mask is **dilated** by [`EdgeParams::dilate_px`] (a square of side
//!    `2 r + 1`). Canny puts its edge on the darker or the brighter side of the colour boundary;
//!    without the dilation half of the line's edges fall just outside the mask. Measured in
//!    `vv mav eval` (the "no dilation" row).
//! 3. **Canny** of the Gaussian-smoothed grey image (OR of its smoothed saturation,
//!    [`EdgeParams::saturation_edges`]), AND the dilated mask.
//!
//! # The motion branch ([`motion_line`])
//! Two frames of the moving camera: what stands above the floor moves differently from the
//! floor (its parallax). Two methods ([`MotionMethod`]) share the first steps:
//! 1. Shi-Tomasi corners, pyramidal LK forward and back ([`crate::flow::matches`]).
//! 2. Too little motion (median flow under [`MotionParams::min_flow_px`]) gives no line and a
//!    status that says so.
//!
//! **Floor parallax** ([`MotionMethod::FloorParallax`], the default; ours):
//! 3. The floor's homography by RANSAC over the matches (most corners lie on the floor).
//! 4. The earlier frame warped onto the current one by it (the remap family), both smoothed
//!    by a Gaussian ([`MotionParams::parallax_blur`]): the floor now lines up, and what
//!    stands off it does not.
//! 5. Both smoothed frames are read back. A camera's auto exposure may step between the
//!    two frames of a pair, and then the whole floor differs; so the earlier frame's grey
//!    levels are scaled by the pair's exposure gain ([`exposure_table`]: the ratio of
//!    their sums over the floor's coverage, as a table, [`MotionParams::match_exposure`]),
//!    on the device (the colour family's `lut_gray`).
//! 6. `|difference|` (the OR of the two saturated differences); the pair's noise
//!    ([`difference_noise`]) is measured on the host from the same two frames and table.
//!    A pixel is off the floor where `|difference|` reaches
//!    [`MotionParams::parallax_noise_k`] times that noise, inside the warped frame's
//!    coverage. The threshold so follows the camera's noise: 4 grey levels on the rig
//!    (sensor noise σ 3), 9 at σ 8.
//! 7. Hough on that mask, in the frame's own pixels.
//!
//! Why not the paper's stereo by default: measured on the hanging rig (design seed 1), when
//! the vehicle flies along the line the epipole lies just above the frame (the line's
//! vanishing point), Hartley's homographies squash the view into a sliver, and the line's
//! parallax runs mostly along the line itself; `F` from the few matches on the rope was
//! often wrong too. Of 361 such frames (24 sequences) the paper's method put the line in the
//! right place in 31% and the floor parallax in 94%. A painted line has no parallax, so neither method sees it (the paper's
//! experiment 1 finding).
//!
//! **The paper's stereo** ([`MotionMethod::Stereo`]):
//! 3. `F` by plane and parallax ([`crate::epipolar::plane_parallax`]): a floor fills most of
//!    the view, so RANSAC over 7-point samples rarely draws the two off-floor points `F`
//!    needs and returns a model fitted to the floor alone (measured: on the hanging rig,
//!    OpenCV-style RANSAC gave rectifications with disparity spreads of hundreds of pixels
//!    on most pairs). The floor's homography by RANSAC, then the epipole from the matches
//!    off it. Hartley's rectification ([`crate::epipolar`]). The current frame is the
//!    left image; where its rectified matches lie left of the previous frame's, both
//!    homographies are mirrored so that disparities are positive, and both are scaled and
//!    shifted by one similarity that fits the middle 96% of the rectified matches into the
//!    frame (rows stay aligned; Hartley's warp alone can leave most of the view outside).
//! 4. Both frames remapped, StereoBM (its disparity range from the matches' rectified
//!    disparities), and the threshold that keeps the nearest structure: the ground is the
//!    plane of disparities fitted robustly to the matches (most corners lie on the ground),
//!    and a pixel is kept when its disparity exceeds that plane by
//!    [`MotionParams::height_margin_px`] ([`crate::stereo::disparity_above_plane`]).
//!    Pixels whose block reaches outside either rectified frame's source are dropped.
//! 5. Hough on that mask, in the rectified frame; the segments' ends go back through the
//!    inverse of the left homography to the frame's own pixels.
//!
//! # The common tail ([`tail`])
//! Probabilistic Hough ([`crate::hough`]: a seeded random half of the edge pixels votes, as
//! Kiryati's PHT, and the strongest lines are walked into segments), then [`merge_segments`]
//! (similar direction and short distance: the merged line is the length-weighted orthogonal
//! fit to the members' ends, and keeps their count), then [`best_line`] (the largest
//! `votes + count_weight * count`: the paper's "longest with most confidence" as the edge
//! pixels along the merged segments, which a dense wire or tape has and a chance alignment
//! in texture lacks, plus the count; or, [`LineScore::Extent`], the merged line's own
//! length instead of the votes), and the command ([`command`]): the angle from the image's
//! vertical axis and the offset at a reference row. Lines are kept as end points and fitted
//! in normal form, never as `y = m x + b`, so vertical lines are as good as any.
//!
//! # Fusion ([`Branch::Fused`])
//! Both branches run, and a third candidate joins their evidence before Hough (what the paper
//! recommends and did not build): Canny edges of the current frame inside the motion mask
//! brought back to that frame and dilated. [`fuse`] picks among the three lines; see there.
//!
//! # Navigation ([`Navigator`])
//! The paper's strategy as a state machine: translate over the line, rotate parallel to it,
//! fly forward keeping it centred, and translate again when it drifts too far.

pub mod baseline;
pub mod eval;
pub mod rig;

use crate::color::MaskOp;
use crate::corners::{CornerParams, SelectParams};
use crate::epipolar::{plane_parallax, rectify_uncalibrated, ParallaxParams, RansacParams};
use crate::flow::FlowParams;
use crate::hough::{HoughParams, Segment, SegmentParams, Subset};
use crate::morphology::{MorphOp, StructuringElement};
use crate::remap::{Interp, RemapBorder};
use crate::stereo::{DisparityPlane, StereoBmParams, DISP_SCALE};
use crate::{Context, DeviceImage, Error, Image, Recorder, Result};
use glam::{DMat3, DVec2, DVec3};

/// An RGB frame.
pub type Frame = Image<[u8; 3]>;

/// The colour filter of the edge branch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ColourFilter {
    /// Pixels whose HSV (H 0..180, S and V 0..255) lies in `lo ..= hi` per channel; where
    /// `lo[0] > hi[0]` the hue range wraps (`h >= lo[0] || h <= hi[0]`).
    Hsv {
        /// Lowest H, S, V.
        lo: [u8; 3],
        /// Highest H, S, V.
        hi: [u8; 3],
    },
    /// Thin structures of any brightness: `tophat >= threshold OR blackhat >= threshold`
    /// over a `size` x `size` square on the grey image, on pixels with saturation at most
    /// `max_saturation`.
    Thin {
        /// Side of the square, px (wider than the structure).
        size: u32,
        /// Least top-hat response, grey levels.
        threshold: u8,
        /// Highest saturation kept (255: any colour).
        max_saturation: u8,
    },
}

impl ColourFilter {
    /// Parses `H1,S1,V1:H2,S2,V2` (the CLI's `--colour`); errors name `colour`.
    pub fn parse_hsv(s: &str) -> Result<Self> {
        let bad = |why: String| Error::invalid("colour", why);
        let (a, b) = s
            .split_once(':')
            .ok_or_else(|| bad(format!("`{s}` is not H1,S1,V1:H2,S2,V2")))?;
        let three = |t: &str| -> Result<[u8; 3]> {
            let v: Vec<&str> = t.split(',').collect();
            if v.len() != 3 {
                return Err(bad(format!("`{t}` needs three numbers H,S,V")));
            }
            let mut out = [0u8; 3];
            for (i, x) in v.iter().enumerate() {
                let n: u32 = x
                    .trim()
                    .parse()
                    .map_err(|_| bad(format!("`{x}` is not a whole number")))?;
                let max = if i == 0 { 179 } else { 255 };
                if n > max {
                    return Err(bad(format!(
                        "{} = {n} is out of range 0..={max}",
                        ["H", "S", "V"][i]
                    )));
                }
                out[i] = n as u8;
            }
            Ok(out)
        };
        let (lo, hi) = (three(a)?, three(b)?);
        let f = ColourFilter::Hsv { lo, hi };
        f.validate()?;
        Ok(f)
    }

    /// Checks the ranges: H at most 179, S and V ranges not empty.
    pub fn validate(&self) -> Result<()> {
        match *self {
            ColourFilter::Hsv { lo, hi } => {
                if lo[0] > 179 || hi[0] > 179 {
                    return Err(Error::invalid("colour", "H lies in 0..=179"));
                }
                if lo[1] > hi[1] || lo[2] > hi[2] {
                    return Err(Error::invalid(
                        "colour",
                        format!("the S or V range {lo:?}..{hi:?} is empty"),
                    ));
                }
            }
            ColourFilter::Thin { size, .. } => {
                if !(3..=63).contains(&size) {
                    return Err(Error::invalid("size", format!("{size} is not in 3..=63")));
                }
            }
        }
        Ok(())
    }
}

/// Parameters of the edge branch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgeParams {
    /// The line's colour.
    pub colour: ColourFilter,
    /// Dilation of the colour mask before the AND, px (a square of side `2 r + 1`; 0: none).
    /// Our choice: 2.
    pub dilate_px: u32,
    /// Gaussian taps before Canny (3, 5 or 7). Our choice: 5.
    pub blur_ksize: u32,
    /// Gaussian sigma, px (0: from the size, as OpenCV).
    pub blur_sigma: f64,
    /// Canny's low threshold (Sobel units). Our choice: 40.
    pub canny_low: f64,
    /// Canny's high threshold. Our choice: 100.
    pub canny_high: f64,
    /// Also Canny on the smoothed HSV saturation, OR the grey edges (our addition, on by
    /// default): a coloured line can have the floor's brightness, and then grey Canny sees
    /// nothing (measured on the ground rig: the "grey Canny only" row).
    pub saturation_edges: bool,
}

impl Default for EdgeParams {
    /// An orange line (H 5..25, S >= 100, V >= 80), dilation 2, blur 5, Canny 40/100.
    fn default() -> Self {
        EdgeParams {
            colour: ColourFilter::Hsv {
                lo: [5, 100, 80],
                hi: [25, 255, 255],
            },
            dilate_px: 2,
            blur_ksize: 5,
            blur_sigma: 0.0,
            canny_low: 40.0,
            canny_high: 100.0,
            saturation_edges: true,
        }
    }
}

/// What a merged line's score measures, before the count term and the fill factor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LineScore {
    /// The edge pixels on its members (their Hough votes summed): `votes + count_weight *
    /// count`. The default.
    Votes,
    /// Its extent, px (the distance between the extreme projections of its members'
    /// ends): `length + count_weight * count`. Members that cover the same stretch (a
    /// wire's two edges, near-duplicate Hough segments) count once, so a long wire found
    /// as one segment is not outscored by a short pile of segments in clutter. The PLDU
    /// settings use it.
    Extent,
}

/// Parameters of the common tail.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TailParams {
    /// The Hough transform and its segments.
    pub segments: SegmentParams,
    /// The voting subset (Kiryati's probabilistic Hough); `None`: every pixel votes.
    pub subset: Option<Subset>,
    /// Segments merge when their directions differ by at most this, degrees.
    pub merge_angle_deg: f64,
    /// ... and both ends of one lie within this of the other's line, px.
    pub merge_distance_px: f64,
    /// ... and the gap between them along the line is at most this, px.
    pub merge_gap_px: f64,
    /// Weight of the count in the best line's score (see [`TailParams::score`]), pixels a
    /// segment.
    pub count_weight: f64,
    /// What a merged line's score adds the count to.
    pub score: LineScore,
    /// The row where the offset is measured, as a fraction of the height from the top.
    pub reference_row: f64,
    /// The score is multiplied by the members' fill (edge pixels a pixel of their length,
    /// at most 1) to this power (0, the default: not at all; the PLDU settings use 4 for thin
    /// wires; on the motion branch's mask bands it lowered the hanging rig's right
    /// directions from 48 to 41 of 240 on the design seed).
    pub fill_power: f64,
}

impl Default for TailParams {
    /// Hough at 1 px and 1°, 25 votes of the half that votes, the 20 strongest lines;
    /// segments of 30 px or more with gaps up to 10 px; merging at 5°, 20 px (the two edges of a tape or rope up to 20 px wide merge into its centre line) and gaps of 40 px;
    /// count weight 20 px; the reference row at 3/4 of the height (ahead of the vehicle, the
    /// lower part of a 45° view). Our choices (the paper gives none).
    fn default() -> Self {
        TailParams {
            segments: SegmentParams::new(
                HoughParams {
                    threshold: 25,
                    max_lines: 20,
                    nms_radius: 2,
                    ..HoughParams::default()
                },
                30,
                10,
            ),
            subset: Some(Subset {
                seed: 0x4d41_5601,
                fraction: 0.5,
            }),
            merge_angle_deg: 5.0,
            merge_distance_px: 20.0,
            merge_gap_px: 40.0,
            count_weight: 20.0,
            score: LineScore::Votes,
            reference_row: 0.75,
            fill_power: 0.0,
        }
    }
}

/// Parameters of the motion branch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionParams {
    /// Corner measure.
    pub corners: CornerParams,
    /// Corner selection (our choice: 600 corners, quality 0.005, 8 px apart).
    pub select: SelectParams,
    /// Lucas-Kanade (OpenCV's defaults).
    pub flow: FlowParams,
    /// Forward-backward check, px (1).
    pub fb_max_px: f32,
    /// Fewest matches for `F` (30).
    pub min_matches: usize,
    /// Least median flow, px: less is "no motion" (1).
    pub min_flow_px: f64,
    /// Fewest matches off the ground's homography for `F` (6): fewer, and the scene is
    /// planar (no height to see).
    pub min_parallax: usize,
    /// A match is off the ground at a transfer error of at least this, px (2.25).
    pub parallax_px: f64,
    /// RANSAC for the floor's homography and `F` (1.5 px, 0.99, seeded).
    pub ransac: RansacParams,
    /// Matches used by the rectification: within this of their epipolar lines, px (5).
    pub rectify_threshold: f64,
    /// Block matching (block 11, x-Sobel prefilter, texture 10, uniqueness 10, speckle
    /// filter 100 px / 2 px); the disparity range is set from the matches.
    pub stereo: StereoBmParams,
    /// Widest disparity range searched, px (a multiple of 16; 128).
    pub max_disparities: i32,
    /// The flow wanted between the two frames of a pair, px (12): the pair is the current
    /// frame and the one `k` frames back, `k = ceil(target / flow a frame)` from the last
    /// pair, at most [`MotionParams::max_gap`]. Our addition: the paper pairs consecutive
    /// frames and names "not enough distance between frames" as the branch's main failure.
    pub target_flow_px: f64,
    /// Most frames between the two of a pair (8; 1 is the paper's consecutive frames). The
    /// follower keeps this many frames.
    pub max_gap: usize,
    /// Read back the rectified pair, the disparity and the mask ([`MotionResult::images`],
    /// for `--draw`; false).
    pub keep_images: bool,
    /// A pixel is "above the ground" when its disparity exceeds the ground plane's by this,
    /// px (our choice: 2).
    pub height_margin_px: f64,
    /// Shortest line of the motion mask kept, as a share of the frame's diagonal (0.2; set on
    /// the hanging rig's design seed: of the lines under it, 37 of 40 were wrong, of those
    /// over it 46 of 50 right).
    pub min_line_share: f64,
    /// How the structure above the floor is found ([`MotionMethod::FloorParallax`] by
    /// default; [`MotionMethod::Stereo`] is the paper's).
    pub method: MotionMethod,
    /// [`MotionMethod::FloorParallax`]: the Gaussian's size (odd, px; 5) that smooths both
    /// frames before their difference.
    pub parallax_blur: u32,
    /// [`MotionMethod::FloorParallax`]: a pixel is off the floor where the difference
    /// reaches this many times the pair's noise (3; set on the hanging rig's design seed).
    pub parallax_noise_k: f64,
    /// [`MotionMethod::FloorParallax`]: the lowest difference threshold, grey levels (2).
    pub parallax_min_level: u8,
    /// [`MotionMethod::FloorParallax`]: pixels this close to the frame's edge or to the edge
    /// of the warped frame's coverage are dropped, px (3: the blur's reach plus one).
    pub parallax_border_px: u32,
    /// [`MotionMethod::FloorParallax`]: scale the earlier frame's grey levels by the pair's
    /// exposure gain before the difference ([`exposure_table`]; true). Off, a camera whose
    /// auto exposure steps between the two frames loses the line: on the hanging rig with
    /// a ±10% exposure swing a frame, see `tests/pipeline_mav.rs`.
    pub match_exposure: bool,
}

impl MotionParams {
    /// Checks the floor-parallax settings: an odd blur size the Gaussian accepts, a finite
    /// non-negative noise factor. Errors name the field.
    pub fn check_parallax(&self) -> Result<()> {
        if let Err(e) = crate::filter::GaussianKernel::new(self.parallax_blur, 0.0) {
            return Err(Error::invalid("parallax_blur", e.to_string()));
        }
        if !(self.parallax_noise_k.is_finite() && self.parallax_noise_k >= 0.0) {
            return Err(Error::invalid(
                "parallax_noise_k",
                format!("{}: must be finite and >= 0", self.parallax_noise_k),
            ));
        }
        Ok(())
    }
}

/// How the motion branch finds the structure above the floor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum MotionMethod {
    /// Our default: the earlier frame is warped onto the current one by the floor's
    /// homography (RANSAC over the matches), so the floor lines up and only what stands off
    /// it moves (its parallax); both are smoothed and a pixel is kept where they differ by
    /// [`MotionParams::parallax_noise_k`] times the pair's noise. This is plane + parallax
    /// (Irani and Anandan) with the ground-plane difference of inverse-perspective obstacle
    /// detection (Bertozzi and Broggi). It needs neither `F` nor a rectification, which
    /// degenerate when the vehicle flies along the line: the epipole then lies near the
    /// frame, and the line's parallax runs mostly along the line itself.
    #[default]
    FloorParallax,
    /// The paper's: `F`, Hartley's rectification and StereoBM, and the pixels whose
    /// disparity exceeds the floor's plane of disparities (the module's steps 3-5).
    Stereo,
}

impl MotionMethod {
    /// `floor-parallax` or `stereo`.
    pub fn name(self) -> &'static str {
        match self {
            MotionMethod::FloorParallax => "floor-parallax",
            MotionMethod::Stereo => "stereo",
        }
    }
}

impl Default for MotionParams {
    fn default() -> Self {
        MotionParams {
            corners: CornerParams::default(),
            select: SelectParams {
                max_corners: 600,
                quality: 0.005,
                min_distance: 8.0,
            },
            flow: FlowParams {
                win: 11,
                ..FlowParams::default()
            },
            fb_max_px: 1.0,
            min_matches: 30,
            min_flow_px: 1.0,
            min_parallax: 6,
            parallax_px: 2.25,
            ransac: RansacParams {
                threshold: 1.5,
                seed: 0x4d41_5602,
                ..RansacParams::default()
            },
            rectify_threshold: 5.0,
            stereo: StereoBmParams {
                block_size: 11,
                uniqueness_ratio: 10,
                speckle_window_size: 100,
                speckle_range: 32,
                ..StereoBmParams::default()
            },
            max_disparities: 128,
            target_flow_px: 12.0,
            max_gap: 8,
            keep_images: false,
            height_margin_px: 2.0,
            min_line_share: 0.2,
            method: MotionMethod::FloorParallax,
            parallax_blur: 5,
            parallax_noise_k: 3.0,
            parallax_min_level: 2,
            parallax_border_px: 3,
            match_exposure: true,
        }
    }
}

/// Which branch produces the line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Branch {
    /// Colour filter AND Canny.
    #[default]
    Edge,
    /// Motion stereo of consecutive frames.
    Motion,
    /// Both, and their joint evidence ([`fuse`]).
    Fused,
}

impl Branch {
    /// `edge`, `motion` or `fused`.
    pub fn name(self) -> &'static str {
        match self {
            Branch::Edge => "edge",
            Branch::Motion => "motion",
            Branch::Fused => "fused",
        }
    }
}

/// All parameters of the follower.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MavParams {
    /// The edge branch.
    pub edge: EdgeParams,
    /// The motion branch.
    pub motion: MotionParams,
    /// The common tail.
    pub tail: TailParams,
    /// The navigator.
    pub nav: NavParams,
    /// Dilation of the motion mask before it gates Canny in the fused candidate, px (3).
    pub joint_dilate_px: u32,
    /// Canny's thresholds for the fused candidate (15, 40): the motion mask has already
    /// removed the floor's texture, so fainter edges can be kept.
    pub joint_canny: (f64, f64),
}

impl Default for MavParams {
    fn default() -> Self {
        MavParams {
            edge: EdgeParams::default(),
            motion: MotionParams::default(),
            tail: TailParams::default(),
            nav: NavParams::default(),
            joint_dilate_px: 3,
            joint_canny: (15.0, 40.0),
        }
    }
}

/// A line segment in image pixels.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LineSeg {
    /// First end, x (px).
    pub x1: f64,
    /// First end, y (px).
    pub y1: f64,
    /// Second end, x (px).
    pub x2: f64,
    /// Second end, y (px).
    pub y2: f64,
}

impl LineSeg {
    /// Length, px.
    pub fn length(&self) -> f64 {
        (self.x2 - self.x1).hypot(self.y2 - self.y1)
    }

    /// Unit direction pointing up the image (`y` decreasing; for a horizontal line, `+x`).
    pub fn direction(&self) -> DVec2 {
        let d = DVec2::new(self.x2 - self.x1, self.y2 - self.y1);
        let d = if d.y > 0.0 || (d.y == 0.0 && d.x < 0.0) {
            -d
        } else {
            d
        };
        d.normalize_or_zero()
    }

    /// Angle from the image's vertical axis, degrees in (-90, 90]: positive when the top of
    /// the line lies right of its bottom.
    pub fn angle_deg(&self) -> f64 {
        let u = self.direction();
        let a = u.x.atan2(-u.y).to_degrees();
        if a <= -90.0 {
            a + 180.0
        } else {
            a
        }
    }

    /// Where the infinite line crosses row `y`, px; for a line within 6° of horizontal, the
    /// x of the point of the line nearest `(cx, y)`.
    pub fn x_at_row(&self, y: f64, cx: f64) -> f64 {
        let u = self.direction();
        let p = DVec2::new(self.x1, self.y1);
        if u.y.abs() > 0.1 {
            p.x + (y - p.y) * u.x / u.y
        } else {
            let q = DVec2::new(cx, y);
            (p + u * (q - p).dot(u)).x
        }
    }

    /// Distance of a point from the infinite line, px.
    pub fn distance(&self, q: DVec2) -> f64 {
        let u = self.direction();
        let p = DVec2::new(self.x1, self.y1);
        let d = q - p;
        (d.x * u.y - d.y * u.x).abs()
    }
}

impl From<&Segment> for LineSeg {
    /// A Hough segment's ends, px.
    fn from(s: &Segment) -> Self {
        LineSeg {
            x1: s.x1 as f64,
            y1: s.y1 as f64,
            x2: s.x2 as f64,
            y2: s.y2 as f64,
        }
    }
}

/// Difference of two line directions, degrees in 0..=90.
pub fn angle_between(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(180.0);
    d.min(180.0 - d)
}

/// A merged line: the fit to its members' ends, the members' count and the score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MergedLine {
    /// The line, from the extreme projections of its members' ends.
    pub seg: LineSeg,
    /// How many Hough segments it stands for.
    pub count: u32,
    /// Edge pixels on its members (their Hough votes along the segments).
    pub support: f64,
    /// `support + count_weight * count` (with [`LineScore::Extent`], the line's length for
    /// the support), times the fill to [`TailParams::fill_power`].
    pub score: f64,
}

struct Cluster {
    members: Vec<LineSeg>,
    line: LineSeg,
    votes: f64,
}

fn fit(members: &[LineSeg]) -> LineSeg {
    // Length-weighted orthogonal regression on the members' ends (the "average" of lines).
    let pts: Vec<(DVec2, f64)> = members
        .iter()
        .flat_map(|m| {
            let w = m.length().max(1.0);
            [(DVec2::new(m.x1, m.y1), w), (DVec2::new(m.x2, m.y2), w)]
        })
        .collect();
    fit_points(&pts)
}

/// The weighted orthogonal regression line of `(point, weight)` pairs, between the extreme
/// projections of the points.
fn fit_points(pts: &[(DVec2, f64)]) -> LineSeg {
    let sw: f64 = pts.iter().map(|p| p.1).sum();
    let c = pts.iter().fold(DVec2::ZERO, |a, p| a + p.0 * p.1) / sw;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for &(p, w) in pts {
        let d = p - c;
        sxx += w * d.x * d.x;
        sxy += w * d.x * d.y;
        syy += w * d.y * d.y;
    }
    let phi = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let u = DVec2::new(phi.cos(), phi.sin());
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for &(p, _) in pts {
        let t = (p - c).dot(u);
        lo = lo.min(t);
        hi = hi.max(t);
    }
    let (a, b) = (c + u * lo, c + u * hi);
    LineSeg {
        x1: a.x,
        y1: a.y,
        x2: b.x,
        y2: b.y,
    }
}

fn gap_along(line: &LineSeg, s: &LineSeg) -> f64 {
    let u = line.direction();
    let p = DVec2::new(line.x1, line.y1);
    let t = |q: DVec2| (q - p).dot(u);
    let (a0, a1) = {
        let (a, b) = (
            t(DVec2::new(line.x1, line.y1)),
            t(DVec2::new(line.x2, line.y2)),
        );
        (a.min(b), a.max(b))
    };
    let (b0, b1) = {
        let (a, b) = (t(DVec2::new(s.x1, s.y1)), t(DVec2::new(s.x2, s.y2)));
        (a.min(b), a.max(b))
    };
    (b0 - a1).max(a0 - b1).max(0.0)
}

/// Merges segments (with their edge-pixel votes) of similar direction and short distance
/// (longest first, each joining the first line it fits), scored by
/// `votes + count_weight * count` (or the extent for the votes, [`TailParams::score`]),
/// times the fill to [`TailParams::fill_power`]; strongest first.
pub fn merge_segments(segs: &[(LineSeg, u32)], p: &TailParams) -> Vec<MergedLine> {
    let mut order: Vec<(LineSeg, u32)> = segs
        .iter()
        .copied()
        .filter(|s| s.0.length() > 0.0)
        .collect();
    order.sort_by(|(a, va), (b, vb)| {
        b.length()
            .total_cmp(&a.length())
            .then(a.x1.total_cmp(&b.x1))
            .then(a.y1.total_cmp(&b.y1))
            .then(a.x2.total_cmp(&b.x2))
            .then(a.y2.total_cmp(&b.y2))
            .then(vb.cmp(va))
    });
    let mut clusters: Vec<Cluster> = Vec::new();
    for (s, votes) in order {
        let fits = |c: &Cluster| {
            angle_between(c.line.angle_deg(), s.angle_deg()) <= p.merge_angle_deg
                && c.line.distance(DVec2::new(s.x1, s.y1)) <= p.merge_distance_px
                && c.line.distance(DVec2::new(s.x2, s.y2)) <= p.merge_distance_px
                && gap_along(&c.line, &s) <= p.merge_gap_px
        };
        match clusters.iter_mut().find(|c| fits(c)) {
            Some(c) => {
                c.members.push(s);
                c.votes += votes as f64;
                c.line = fit(&c.members);
            }
            None => clusters.push(Cluster {
                members: vec![s],
                line: s,
                votes: votes as f64,
            }),
        }
    }
    let mut out: Vec<MergedLine> = clusters
        .into_iter()
        .map(|c| MergedLine {
            seg: c.line,
            count: c.members.len() as u32,
            support: c.votes,
            score: {
                // The members' fill: edge pixels a pixel of their length (a wire or tape is
                // continuous; a chance alignment in clutter is sparse).
                let len: f64 = c.members.iter().map(|m| m.length().max(1.0)).sum();
                let fill = (c.votes / len).min(1.0);
                let base = match p.score {
                    LineScore::Votes => c.votes,
                    LineScore::Extent => c.line.length(),
                };
                (base + p.count_weight * c.members.len() as f64) * fill.powf(p.fill_power)
            },
        })
        .collect();
    out.sort_by(|a, b| b.score.total_cmp(&a.score));
    out
}

/// The best merged line (the largest score), if any.
pub fn best_line(merged: &[MergedLine]) -> Option<MergedLine> {
    merged.first().copied()
}

/// The command of a line in a `width` x `height` frame: the angle from the vertical axis,
/// degrees, and the offset of the line at the reference row from the image centre, as a
/// fraction of half the width (negative: left of centre).
pub fn command(line: &LineSeg, width: u32, height: u32, reference_row: f64) -> (f64, f64) {
    let cx = (width as f64 - 1.0) / 2.0;
    let y = reference_row * (height as f64 - 1.0);
    let x = line.x_at_row(y, cx);
    (line.angle_deg(), (x - cx) / (width as f64 / 2.0))
}

/// A branch's result for one frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct BranchResult {
    /// The best merged line, if any.
    pub best: Option<MergedLine>,
    /// Every merged line, strongest first (the PLDU eval scores how many true lines they
    /// recover).
    pub merged: Vec<MergedLine>,
    /// Hough segments found.
    pub segments: usize,
    /// Why there is no line, when there is none.
    pub status: Option<String>,
}

fn finish(
    segs: &[Segment],
    map: impl Fn(LineSeg) -> Option<LineSeg>,
    p: &TailParams,
) -> BranchResult {
    let lines: Vec<(LineSeg, u32)> = segs
        .iter()
        .filter_map(|s| Some((map(LineSeg::from(s))?, s.votes)))
        .collect();
    let merged = merge_segments(&lines, p);
    BranchResult {
        best: best_line(&merged),
        status: if merged.is_empty() {
            Some("no Hough segment".into())
        } else {
            None
        },
        segments: segs.len(),
        merged,
    }
}

/// The common tail on a binary image (Hough segments, merge, best line), one submission.
pub fn tail(ctx: &Context, mask: &Image<u8>, p: &TailParams) -> Result<BranchResult> {
    let mut rec = ctx.recorder();
    let m = rec.upload(mask)?;
    let pend = rec.hough_segments(&m, &p.segments, p.subset.as_ref())?;
    rec.submit()?;
    Ok(finish(&pend.wait()?, Some, p))
}

fn square(r: u32) -> StructuringElement {
    StructuringElement::rect(2 * r + 1, 2 * r + 1)
}

/// Records the colour mask of `rgb` (before dilation).
pub fn record_colour(
    rec: &mut Recorder<'_>,
    rgb: &DeviceImage,
    f: &ColourFilter,
) -> Result<DeviceImage> {
    record_colour_of(rec, rgb, None, f)
}

/// The frame's HSV image: `hsv` when it is already recorded, else recorded now.
fn hsv_or(
    rec: &mut Recorder<'_>,
    rgb: &DeviceImage,
    hsv: Option<&DeviceImage>,
) -> Result<DeviceImage> {
    match hsv {
        Some(h) => Ok(h.clone()),
        None => rec.to_hsv(rgb),
    }
}

/// [`record_colour`] with the frame's HSV image when it is already recorded.
fn record_colour_of(
    rec: &mut Recorder<'_>,
    rgb: &DeviceImage,
    hsv: Option<&DeviceImage>,
    f: &ColourFilter,
) -> Result<DeviceImage> {
    f.validate()?;
    match *f {
        ColourFilter::Hsv { lo, hi } => {
            let hsv = &hsv_or(rec, rgb, hsv)?;
            if lo[0] <= hi[0] {
                rec.in_range(hsv, lo, hi)
            } else {
                let a = rec.in_range(hsv, lo, [179, hi[1], hi[2]])?;
                let b = rec.in_range(hsv, [0, lo[1], lo[2]], hi)?;
                rec.mask_logic(MaskOp::Or, &a, &b)
            }
        }
        ColourFilter::Thin {
            size,
            threshold,
            max_saturation,
        } => {
            let grey = rec.to_gray(rgb)?;
            let se = StructuringElement::rect(size, size);
            let top = rec.morphology(&grey, MorphOp::TopHat, se, 1)?;
            let black = rec.morphology(&grey, MorphOp::BlackHat, se, 1)?;
            let a = rec.in_range_gray(&top, threshold, 255)?;
            let b = rec.in_range_gray(&black, threshold, 255)?;
            let thin = rec.mask_logic(MaskOp::Or, &a, &b)?;
            if max_saturation == 255 {
                return Ok(thin);
            }
            let hsv = rec.to_hsv(rgb)?;
            let grey_px = rec.in_range(&hsv, [0, 0, 0], [179, max_saturation, 255])?;
            rec.mask_logic(MaskOp::And, &thin, &grey_px)
        }
    }
}

/// Records Canny of the smoothed grey image of `rgb`, OR Canny of its smoothed saturation
/// with [`EdgeParams::saturation_edges`].
fn record_canny(
    rec: &mut Recorder<'_>,
    rgb: &DeviceImage,
    hsv: Option<&DeviceImage>,
    p: &EdgeParams,
) -> Result<DeviceImage> {
    let grey = rec.to_gray(rgb)?;
    let blur = rec.gaussian_blur(&grey, p.blur_ksize, p.blur_sigma)?;
    let edges = rec.canny(&blur, p.canny_low, p.canny_high, false)?;
    if !p.saturation_edges {
        return Ok(edges);
    }
    let hsv = hsv_or(rec, rgb, hsv)?;
    let sat = rec.channel(&hsv, 1)?;
    let sblur = rec.gaussian_blur(&sat, p.blur_ksize, p.blur_sigma)?;
    let sedges = rec.canny(&sblur, p.canny_low, p.canny_high, false)?;
    rec.mask_logic(MaskOp::Or, &edges, &sedges)
}

/// Records the edge branch's binary image: Canny AND the dilated colour mask.
pub fn record_edge_mask(
    rec: &mut Recorder<'_>,
    rgb: &DeviceImage,
    p: &EdgeParams,
) -> Result<DeviceImage> {
    // One HSV image for the colour filter and the saturation edges.
    let hsv = match p.colour {
        ColourFilter::Hsv { .. } if p.saturation_edges => Some(rec.to_hsv(rgb)?),
        _ => None,
    };
    let colour = record_colour_of(rec, rgb, hsv.as_ref(), &p.colour)?;
    let colour = if p.dilate_px > 0 {
        rec.dilate(&colour, square(p.dilate_px), 1)?
    } else {
        colour
    };
    let edges = record_canny(rec, rgb, hsv.as_ref(), p)?;
    rec.mask_logic(MaskOp::And, &edges, &colour)
}

/// The edge branch on one frame: one submission, only the segments come back.
pub fn edge_line(
    ctx: &Context,
    frame: &Frame,
    p: &EdgeParams,
    t: &TailParams,
) -> Result<BranchResult> {
    crate::image::ensure_not_empty("frame", frame)?;
    let mut rec = ctx.recorder();
    let rgb = rec.upload(frame)?;
    let mask = record_edge_mask(&mut rec, &rgb, p)?;
    let pend = rec.hough_segments(&mask, &t.segments, t.subset.as_ref())?;
    rec.submit()?;
    Ok(finish(&pend.wait()?, Some, t))
}

/// The edge branch's binary image of one frame (for `--draw` and tests).
pub fn edge_mask(ctx: &Context, frame: &Frame, p: &EdgeParams) -> Result<Image<u8>> {
    ctx.run(frame, |rec, rgb| record_edge_mask(rec, rgb, p))
}

/// The motion branch's result: its line, and the joint candidate when asked for.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MotionResult {
    /// The line of the disparity mask.
    pub motion: BranchResult,
    /// Canny of the current frame inside the dilated motion mask (fusion only).
    pub joint: Option<BranchResult>,
    /// Matches after the forward-backward check.
    pub matches: usize,
    /// RANSAC inliers.
    pub inliers: usize,
    /// Median flow of the matches, px.
    pub median_flow_px: f64,
    /// The ground plane's disparity at the image centre, px (rectified frame; 0 for
    /// [`MotionMethod::FloorParallax`]).
    pub ground_disparity_px: f64,
    /// Share of the frame above the ground (of the rectified frame for
    /// [`MotionMethod::Stereo`]).
    pub above_share: f64,
    /// [`MotionMethod::FloorParallax`]: the difference threshold used, grey levels (0 for the
    /// stereo method).
    pub difference_threshold: u8,
    /// With [`MotionParams::keep_images`]: the rectified pair, the disparity and the mask.
    pub images: Option<MotionImages>,
}

/// The motion branch's intermediate images (for `--draw` and inspection).
#[derive(Debug, Clone, PartialEq)]
pub struct MotionImages {
    /// The current frame, rectified (the left image); for [`MotionMethod::FloorParallax`]
    /// the current grey frame, smoothed.
    pub left: Image<u8>,
    /// The earlier frame, rectified (the right image); for [`MotionMethod::FloorParallax`]
    /// the earlier frame warped onto the current one by the floor's homography, smoothed,
    /// at the current one's exposure ([`MotionParams::match_exposure`]).
    pub right: Image<u8>,
    /// StereoBM's disparity of the pair, 1/16 px; for [`MotionMethod::FloorParallax`] the
    /// signed difference `left - right`, grey levels.
    pub disparity: Image<i16>,
    /// The pixels above the ground (255), in the rectified frame (the current frame for
    /// [`MotionMethod::FloorParallax`]).
    pub mask: Image<u8>,
}

use super::median_in_place as median;

fn apply(h: &DMat3, p: [f64; 2]) -> Option<DVec2> {
    let q = *h * DVec3::new(p[0], p[1], 1.0);
    (q.z.abs() > 1e-12).then(|| DVec2::new(q.x / q.z, q.y / q.z))
}

/// A robust plane `d = a x + b y + c` through `(x, y, d)` samples: least squares, then three
/// refits on the samples within 2.5 robust standard deviations (MAD) of the last fit.
pub fn fit_plane(pts: &[(f64, f64, f64)]) -> Option<[f64; 3]> {
    let solve = |keep: &dyn Fn(&(f64, f64, f64)) -> bool| -> Option<[f64; 3]> {
        let mut m = DMat3::ZERO;
        let mut r = DVec3::ZERO;
        let mut n = 0;
        for p in pts.iter().filter(|p| keep(p)) {
            let v = DVec3::new(p.0, p.1, 1.0);
            m += DMat3::from_cols(v * v.x, v * v.y, v * v.z);
            r += v * p.2;
            n += 1;
        }
        if n < 6 || m.determinant().abs() < 1e-9 {
            return None;
        }
        let s = m.inverse() * r;
        Some([s.x, s.y, s.z])
    };
    let mut cur = solve(&|_| true)?;
    for _ in 0..3 {
        let res = |p: &(f64, f64, f64), c: &[f64; 3]| p.2 - (c[0] * p.0 + c[1] * p.1 + c[2]);
        let mut r: Vec<f64> = pts.iter().map(|p| res(p, &cur).abs()).collect();
        let sigma = (1.4826 * median(&mut r)).max(0.25);
        let c0 = cur;
        match solve(&|p| res(p, &c0).abs() <= 2.5 * sigma) {
            Some(c) => cur = c,
            None => break,
        }
    }
    Some(cur)
}

fn none_result(status: impl Into<String>) -> MotionResult {
    MotionResult {
        motion: BranchResult {
            status: Some(status.into()),
            ..BranchResult::default()
        },
        ..MotionResult::default()
    }
}

/// The motion branch on the pair (`prev`, `cur`), the line in `cur`'s pixels; with `joint`,
/// also the fused candidate. A pair without enough motion, matches or a valid `F` gives no
/// line and a status that says why (not an error); frames of different sizes are an error.
pub fn motion_line(
    ctx: &Context,
    prev: &Frame,
    cur: &Frame,
    p: &MavParams,
    joint: bool,
) -> Result<MotionResult> {
    crate::image::ensure_not_empty("prev", prev)?;
    crate::image::ensure_not_empty("cur", cur)?;
    crate::image::ensure_same_size("cur", cur.dimensions(), "prev", prev.dimensions())?;
    // One submission: both frames up, their grey images, the current frame's corners.
    let mut rec = ctx.recorder();
    let prgb = rec.upload(prev)?;
    let pgrey = rec.to_gray(&prgb)?;
    let mut cur = record_frame(&mut rec, cur, None, &p.motion)?;
    rec.submit()?;
    let corners = cur.corners()?;
    motion_on(ctx, &pgrey, &cur.rgb, &cur.grey, &corners, p, joint)
}

// A frame on the device as the follower records it: its RGB and grey images, and its
// corners and edge segments on their way back.
struct DeviceFrame<'c> {
    rgb: DeviceImage,
    grey: DeviceImage,
    corners: Option<(crate::corners::PendingCandidates, SelectParams)>,
    edge: Option<(crate::hough::PendingSegments<'c>, TailParams)>,
}

impl DeviceFrame<'_> {
    fn edge(&mut self) -> Result<Option<BranchResult>> {
        match self.edge.take() {
            Some((ps, t)) => Ok(Some(finish(&ps.wait()?, Some, &t))),
            None => Ok(None),
        }
    }

    fn corners(&mut self) -> Result<Vec<crate::corners::Corner>> {
        match self.corners.take() {
            Some((pc, sel)) => Ok(crate::corners::space(
                &pc.wait()?,
                self.rgb.width(),
                self.rgb.height(),
                &sel,
            )),
            None => Ok(Vec::new()),
        }
    }
}

/// Records a frame's first stage into `rec`: upload, grey, the motion branch's corner
/// candidates and, with `edge`, the edge branch's segments.
fn record_frame<'c>(
    rec: &mut Recorder<'c>,
    frame: &Frame,
    edge: Option<(&EdgeParams, &TailParams)>,
    mp: &MotionParams,
) -> Result<DeviceFrame<'c>> {
    mp.corners.validate()?;
    mp.select.validate()?;
    mp.check_parallax()?;
    let rgb = rec.upload(frame)?;
    let grey = rec.to_gray(&rgb)?;
    let resp = rec.corner_response(&grey, &mp.corners)?;
    let cand = rec.corner_candidates(&resp, &mp.select)?;
    let edge = match edge {
        Some((e, t)) => {
            let mask = record_edge_mask(rec, &rgb, e)?;
            Some((
                rec.hough_segments(&mask, &t.segments, t.subset.as_ref())?,
                *t,
            ))
        }
        None => None,
    };
    Ok(DeviceFrame {
        rgb,
        grey,
        corners: Some((cand, mp.select)),
        edge,
    })
}

/// [`motion_line`] of frames already on the device: the previous frame's grey image, the
/// current frame's RGB and grey images and its corners (three more submissions: the
/// forward and backward tracks, then rectification, block matching, the mask and Hough;
/// with [`MotionParams::match_exposure`], two more first: both grey images read back, and
/// the previous one brought to the current exposure).
pub fn motion_on(
    ctx: &Context,
    prev_grey: &DeviceImage,
    cur_rgb: &DeviceImage,
    cur_grey: &DeviceImage,
    corners: &[crate::corners::Corner],
    p: &MavParams,
    joint: bool,
) -> Result<MotionResult> {
    crate::image::ensure_same_size("cur", cur_grey.dimensions(), "prev", prev_grey.dimensions())?;
    let mp = &p.motion;
    let (w, h) = cur_grey.dimensions();
    // Auto exposure: the previous frame at the current one's exposure first (both read
    // back, the table applied on the device), or the flow, which assumes constant
    // brightness, loses its corners.
    let matched;
    let prev_grey = if mp.match_exposure {
        let mut rec = ctx.recorder();
        let (rc, rp) = (
            rec.readback::<u8>(cur_grey)?,
            rec.readback::<u8>(prev_grey)?,
        );
        rec.submit()?;
        let table = exposure_table(&rc.wait()?, &rp.wait()?, None)?;
        let mut rec = ctx.recorder();
        matched = rec.lut_gray(prev_grey, &table)?;
        rec.submit()?;
        &matched
    } else {
        prev_grey
    };
    // Matches from the current frame into the previous one: `a` in cur, `b` in prev.
    let m = crate::flow::matches_from(
        ctx,
        cur_grey,
        prev_grey,
        corners,
        &mp.flow,
        Some(mp.fb_max_px),
    )?;
    let mut flows: Vec<f64> =
        m.a.iter()
            .zip(&m.b)
            .map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1]))
            .collect();
    let med = median(&mut flows);
    let base = |status: String| MotionResult {
        matches: m.a.len(),
        median_flow_px: med,
        ..none_result(status)
    };
    if m.a.len() < mp.min_matches {
        return Ok(base(format!(
            "{} matches, fewer than {}",
            m.a.len(),
            mp.min_matches
        )));
    }
    if med < mp.min_flow_px {
        return Ok(base(format!(
            "no motion: median flow {med:.2} px < {} px",
            mp.min_flow_px
        )));
    }
    if mp.method == MotionMethod::FloorParallax {
        return floor_parallax(ctx, prev_grey, cur_rgb, cur_grey, &m, med, p, joint);
    }
    let f = match plane_parallax(
        &m.a,
        &m.b,
        &mp.ransac,
        &ParallaxParams {
            min_parallax: mp.min_parallax,
            parallax_px: mp.parallax_px,
            outside: Some((w, h)),
        },
    ) {
        Ok((f, _)) => f,
        Err(e) => return Ok(base(format!("no fundamental matrix: {e}"))),
    };
    // Hartley's rectification needs the epipole outside the frame.
    let (_, _, v) = crate::epipolar::svd3(f.f);
    let e = v.z_axis;
    if e.z.abs() > 1e-12 {
        let (ex, ey) = (e.x / e.z, e.y / e.z);
        if (0.0..w as f64).contains(&ex) && (0.0..h as f64).contains(&ey) {
            return Ok(base(format!(
                "the epipole ({ex:.0}, {ey:.0}) lies inside the frame: no rectification"
            )));
        }
    }
    let (h1, h2) = match rectify_uncalibrated(&m.a, &m.b, &f.f, (w, h), mp.rectify_threshold) {
        Ok(x) => x,
        Err(e) => return Ok(base(format!("no rectification: {e}"))),
    };
    let inl: Vec<usize> = (0..m.a.len()).filter(|&i| f.inliers[i]).collect();
    let ra: Vec<Option<DVec2>> = inl.iter().map(|&i| apply(&h1, m.a[i])).collect();
    let rb: Vec<Option<DVec2>> = inl.iter().map(|&i| apply(&h2, m.b[i])).collect();
    let raw: Vec<(f64, f64, f64)> = ra
        .iter()
        .zip(&rb)
        .filter_map(|(a, b)| {
            let (a, b) = (a.as_ref()?, b.as_ref()?);
            Some((a.x, a.y, a.x - b.x))
        })
        .collect();
    if raw.len() < mp.min_matches {
        return Ok(base("too few rectified inliers".into()));
    }
    // Nothing lies below the floor: the matches off its plane of disparities are above it,
    // so their disparities must exceed the plane's (else mirror both frames).
    let Some(p0) = fit_plane(&raw) else {
        return Ok(base("no ground plane".into()));
    };
    let mut above: Vec<f64> = raw
        .iter()
        .map(|q| q.2 - (p0[0] * q.0 + p0[1] * q.1 + p0[2]))
        .filter(|r| r.abs() > mp.ransac.threshold)
        .collect();
    if above.len() < mp.min_parallax / 2 {
        return Ok(base(format!(
            "{} rectified matches off the ground: no height seen",
            above.len()
        )));
    }
    let flip = median(&mut above) < 0.0;
    // Mirror (so the current frame is the left image) and centre the matches.
    let mirror = if flip {
        DMat3::from_cols(
            DVec3::new(-1.0, 0.0, 0.0),
            DVec3::new(0.0, 1.0, 0.0),
            DVec3::new(w as f64 - 1.0, 0.0, 1.0),
        )
    } else {
        DMat3::IDENTITY
    };
    // One scale and shift for both frames (rows stay aligned) that fit the middle 96% of
    // the rectified matches into the frame: Hartley's warp can magnify or shrink the view.
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    for (a, b) in ra.iter().zip(&rb) {
        if let (Some(a), Some(b)) = (a, b) {
            for q in [a, b] {
                let q = apply(&mirror, [q.x, q.y]).unwrap();
                xs.push(q.x);
                ys.push(q.y);
            }
        }
    }
    xs.sort_by(f64::total_cmp);
    ys.sort_by(f64::total_cmp);
    let qv = |v: &[f64], f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
    let (x0, x1, y0, y1) = (qv(&xs, 0.02), qv(&xs, 0.98), qv(&ys, 0.02), qv(&ys, 0.98));
    let scale = (0.9 * (w as f64 / (x1 - x0).max(1.0)).min(h as f64 / (y1 - y0).max(1.0))).min(4.0);
    let shift = DMat3::from_cols(
        DVec3::new(scale, 0.0, 0.0),
        DVec3::new(0.0, scale, 0.0),
        DVec3::new(
            (w as f64 - 1.0) / 2.0 - scale * (x0 + x1) / 2.0,
            (h as f64 - 1.0) / 2.0 - scale * (y0 + y1) / 2.0,
            1.0,
        ),
    );
    let hl = shift * mirror * h1;
    let hr = shift * mirror * h2;
    // Rectified disparities of the inliers and the ground plane through them.
    let mut samples = Vec::new();
    for &i in &inl {
        if let (Some(a), Some(b)) = (apply(&hl, m.a[i]), apply(&hr, m.b[i])) {
            samples.push((a.x, a.y, a.x - b.x));
        }
    }
    let mut ds: Vec<f64> = samples.iter().map(|s| s.2).collect();
    ds.sort_by(f64::total_cmp);
    let q = |f: f64| ds[((ds.len() - 1) as f64 * f).round() as usize];
    // From the floor's low end to beyond the highest match (the line may have few).
    let (lo, hi) = (q(0.02), q(1.0));
    let min_d = (lo - 4.0).floor() as i32;
    let span = ((hi + 8.0).ceil() as i32 - min_d).max(16);
    let nd = (span + 15) / 16 * 16;
    if nd > mp.max_disparities {
        return Ok(base(format!(
            "disparity range {nd} px wider than {}",
            mp.max_disparities
        )));
    }
    let plane = match fit_plane(&samples) {
        Some(c) => c,
        None => return Ok(base("no ground plane".into())),
    };
    let gplane = match DisparityPlane::from_px(plane[0], plane[1], plane[2] + mp.height_margin_px) {
        Ok(g) => g,
        Err(_) => return Ok(base("ground plane out of range".into())),
    };
    let sp = StereoBmParams {
        min_disparity: min_d,
        num_disparities: nd,
        ..mp.stereo
    };
    if sp.geometry(w, h).is_err() {
        return Ok(base(format!("frame {w}x{h} too small for block matching")));
    }
    let map_l = crate::remap::perspective_map(hl, w, h)?;
    let map_r = crate::remap::perspective_map(hr, w, h)?;
    let hl_inv = hl.inverse();
    let mut rec = ctx.recorder();
    let (ml, mr) = (rec.upload_map(&map_l)?, rec.upload_map(&map_r)?);
    let left = rec.remap(cur_grey, &ml, Interp::Bilinear, RemapBorder::Constant(0))?;
    let right = rec.remap(prev_grey, &mr, Interp::Bilinear, RemapBorder::Constant(0))?;
    let d = rec.stereo_bm(&left, &right, &sp)?;
    let above = rec.disparity_above_plane(&d, &gplane, min_d * DISP_SCALE)?;
    // Only where both rectified frames see their source, away from the fill's edges (the
    // maps' own coverage, computed where they are built).
    let valid = rec.upload(&crate::remap::valid_mask(&[&map_l, &map_r], w, h)?)?;
    let r = (sp.block_size / 2) as u32 + 1;
    let valid = rec.erode(&valid, square(r), 1)?;
    let above = rec.mask_logic(MaskOp::And, &above, &valid)?;
    let count_rb = rec.readback::<u8>(&above)?;
    let keep = if mp.keep_images {
        Some((
            rec.readback::<u8>(&left)?,
            rec.readback::<u8>(&right)?,
            rec.readback::<i16>(&d)?,
        ))
    } else {
        None
    };
    let segs = rec.hough_segments(&above, &p.tail.segments, p.tail.subset.as_ref())?;
    let joint_segs = if joint {
        let back = crate::remap::perspective_map(hl_inv, w, h)?;
        let mb = rec.upload_map(&back)?;
        let in_cur = rec.remap(&above, &mb, Interp::Nearest, RemapBorder::Constant(0))?;
        Some(record_joint(&mut rec, in_cur, cur_rgb, p)?)
    } else {
        None
    };
    rec.submit()?;
    let mask = count_rb.wait()?;
    let images = match keep {
        Some((l, r, d)) => Some(MotionImages {
            left: l.wait()?,
            right: r.wait()?,
            disparity: d.wait()?,
            mask: mask.clone(),
        }),
        None => None,
    };
    let above_share =
        mask.as_slice().iter().filter(|&&v| v != 0).count() as f64 / (w as f64 * h as f64);
    let to_cur = |s: LineSeg| -> Option<LineSeg> {
        let a = apply(&hl_inv, [s.x1, s.y1])?;
        let b = apply(&hl_inv, [s.x2, s.y2])?;
        Some(LineSeg {
            x1: a.x,
            y1: a.y,
            x2: b.x,
            y2: b.y,
        })
    };
    let (motion, joint) = finish_motion(segs, to_cur, joint_segs, (w, h), p, || {
        format!(
            "no line above the ground ({:.1}% of the frame above it)",
            100.0 * above_share
        )
    })?;
    let cxy = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
    Ok(MotionResult {
        motion,
        joint,
        matches: m.a.len(),
        inliers: inl.len(),
        median_flow_px: med,
        ground_disparity_px: plane[0] * cxy.0 + plane[1] * cxy.1 + plane[2],
        above_share,
        difference_threshold: 0,
        images,
    })
}

/// Records the joint candidate: Canny (the fusion's thresholds) of the current frame inside
/// the motion mask `in_cur` (in the current frame's pixels), dilated, and its Hough segments.
fn record_joint<'c>(
    rec: &mut Recorder<'c>,
    in_cur: DeviceImage,
    cur_rgb: &DeviceImage,
    p: &MavParams,
) -> Result<crate::hough::PendingSegments<'c>> {
    let gate = if p.joint_dilate_px > 0 {
        rec.dilate(&in_cur, square(p.joint_dilate_px), 1)?
    } else {
        in_cur
    };
    let jp = EdgeParams {
        canny_low: p.joint_canny.0,
        canny_high: p.joint_canny.1,
        ..p.edge
    };
    let edges = record_canny(rec, cur_rgb, None, &jp)?;
    let both = rec.mask_logic(MaskOp::And, &edges, &gate)?;
    rec.hough_segments(&both, &p.tail.segments, p.tail.subset.as_ref())
}

/// The motion mask's line (its segments mapped by `to_cur` into the current frame; lines
/// shorter than [`MotionParams::min_line_share`] of the diagonal dropped, `no_line` the
/// status without one) and the joint candidate's.
fn finish_motion(
    segs: crate::hough::PendingSegments<'_>,
    to_cur: impl Fn(LineSeg) -> Option<LineSeg>,
    joint: Option<crate::hough::PendingSegments<'_>>,
    (w, h): (u32, u32),
    p: &MavParams,
    no_line: impl FnOnce() -> String,
) -> Result<(BranchResult, Option<BranchResult>)> {
    let mut motion = finish(&segs.wait()?, to_cur, &p.tail);
    // Short lines of the mask are its noise (a followed line crosses much of the view).
    let min_len = p.motion.min_line_share * (w as f64).hypot(h as f64);
    motion.merged.retain(|m| m.seg.length() >= min_len);
    motion.best = best_line(&motion.merged);
    if motion.best.is_none() {
        motion.status = Some(no_line());
    }
    let joint = match joint {
        Some(j) => Some(finish(&j.wait()?, Some, &p.tail)),
        None => None,
    };
    Ok((motion, joint))
}

/// The noise of a difference image, grey levels: `1.2533 x` the mean `|d|` over the valid
/// pixels at or below the 95th percentile of `|d|` (for a Gaussian difference, `1.2533 x`
/// its mean absolute value is its standard deviation; the trim keeps the structure off the
/// floor out). `abs_diff` is `|d|`; `valid` marks the pixels to count. Errors: `valid` of
/// another size. No valid pixel gives 0.
pub fn difference_noise(abs_diff: &Image<u8>, valid: &Image<u8>) -> Result<f64> {
    crate::image::ensure_same_size(
        "valid",
        valid.dimensions(),
        "abs_diff",
        abs_diff.dimensions(),
    )?;
    let mut hist = [0u64; 256];
    for (&d, &v) in abs_diff.as_slice().iter().zip(valid.as_slice()) {
        if v != 0 {
            hist[d as usize] += 1;
        }
    }
    let total: u64 = hist.iter().sum();
    if total == 0 {
        return Ok(0.0);
    }
    let keep = (total as f64 * 0.95).ceil() as u64;
    let (mut n, mut sum) = (0u64, 0u64);
    for (d, &c) in hist.iter().enumerate() {
        let take = c.min(keep - n);
        n += take;
        sum += take * d as u64;
        if n >= keep {
            break;
        }
    }
    Ok(1.2533 * sum as f64 / n.max(1) as f64)
}

/// Least grey level of a pixel counted by [`exposure_table`] (darker ones are near the
/// sensor's black level, where a gain does not hold).
pub const EXPOSURE_LOW: u8 = 16;
/// Largest grey level counted by [`exposure_table`] (brighter ones may be clipped).
pub const EXPOSURE_HIGH: u8 = 239;

/// The table that brings frame `b`'s grey levels to frame `a`'s exposure: `table[v] =
/// min(255, round(v · Σa / Σb))`, the sums over the pixels `valid` marks where both `a` and
/// `b` lie within [`EXPOSURE_LOW`]`..=`[`EXPOSURE_HIGH`] (`None`: every pixel). The gain is clamped to 1/2..=2;
/// fewer than 1,000 such pixels give the identity. Integer arithmetic only (rounding half
/// up), so every backend gets the same table. Auto exposure scales the sensor's linear
/// signal, and a power-law (gamma) response keeps that a gain on the grey levels; the
/// structure off the floor moves between the frames but keeps its grey levels, so it
/// barely moves the ratio. Errors: images of different sizes.
///
/// ```
/// use vehicle_vision::pipelines::mav::exposure_table;
/// use vehicle_vision::Image;
/// let b = Image::from_fn(64, 32, |x, y| (60 + (x + y) % 100) as u8).unwrap();
/// let a = Image::from_fn(64, 32, |x, y| (b.get(x, y).unwrap() as u32 * 11 / 10) as u8).unwrap();
/// let t = exposure_table(&a, &b, None).unwrap();
/// assert_eq!(t[100], 110); // a gain of 1.1 (within a rounding of the truncated a)
/// ```
pub fn exposure_table(
    a: &Image<u8>,
    b: &Image<u8>,
    valid: Option<&Image<u8>>,
) -> Result<[u8; 256]> {
    crate::image::ensure_same_size("b", b.dimensions(), "a", a.dimensions())?;
    if let Some(v) = valid {
        crate::image::ensure_same_size("valid", v.dimensions(), "a", a.dimensions())?;
    }
    let ok = EXPOSURE_LOW..=EXPOSURE_HIGH;
    let (mut sa, mut sb, mut n) = (0u64, 0u64, 0u64);
    for (i, (&x, &y)) in a.as_slice().iter().zip(b.as_slice()).enumerate() {
        if valid.is_none_or(|v| v.as_slice()[i] != 0) && ok.contains(&x) && ok.contains(&y) {
            sa += x as u64;
            sb += y as u64;
            n += 1;
        }
    }
    let identity: [u8; 256] = std::array::from_fn(|v| v as u8);
    if n < 1000 {
        return Ok(identity);
    }
    let (num, den) = (sa.clamp(sb / 2, sb * 2), sb);
    Ok(std::array::from_fn(|v| {
        ((2 * v as u64 * num + den) / (2 * den)).min(255) as u8
    }))
}

/// [`MotionMethod::FloorParallax`] on the matches `m` (current frame `a`, earlier `b`).
#[allow(clippy::too_many_arguments)]
fn floor_parallax(
    ctx: &Context,
    prev_grey: &DeviceImage,
    cur_rgb: &DeviceImage,
    cur_grey: &DeviceImage,
    m: &crate::flow::Matches,
    med: f64,
    p: &MavParams,
    joint: bool,
) -> Result<MotionResult> {
    let mp = &p.motion;
    let (w, h) = cur_grey.dimensions();
    mp.check_parallax()?;
    let base = |status: String| MotionResult {
        matches: m.a.len(),
        median_flow_px: med,
        ..none_result(status)
    };
    let Some((hm, on)) =
        crate::epipolar::ransac_homography(&m.a, &m.b, mp.ransac.threshold, 200, mp.ransac.seed)
    else {
        return Ok(base("no floor homography fits the matches".into()));
    };
    let inliers = on.iter().filter(|&&v| v).count();
    if inliers < mp.min_matches {
        return Ok(base(format!(
            "{inliers} matches on the floor's homography, fewer than {}",
            mp.min_matches
        )));
    }
    let inv = hm.inverse();
    if !inv.is_finite() {
        return Ok(base("the floor's homography is singular".into()));
    }
    // Each pixel of the current frame samples the earlier frame where the floor under it
    // was (`H` maps the current frame's floor onto the earlier frame's).
    let map = crate::remap::perspective_map(inv, w, h)?;
    let mut valid = crate::remap::valid_mask(&[&map], w, h)?;
    let r = mp.parallax_border_px;
    for y in 0..h {
        for x in 0..w {
            if x < r || y < r || x + r >= w || y + r >= h {
                valid.as_mut_slice()[(y * w + x) as usize] = 0;
            }
        }
    }
    let mut rec = ctx.recorder();
    let mb = rec.upload_map(&map)?;
    let warped = rec.remap(prev_grey, &mb, Interp::Bilinear, RemapBorder::Constant(0))?;
    let kernel = crate::filter::GaussianKernel::new(mp.parallax_blur, 0.0)?;
    let a = rec.gaussian_blur_with(cur_grey, &kernel)?;
    let b = rec.gaussian_blur_with(&warped, &kernel)?;
    let (ra, rb) = (rec.readback::<u8>(&a)?, rec.readback::<u8>(&b)?);
    rec.submit()?;
    let (ah, bh) = (ra.wait()?, rb.wait()?);
    let table = mp
        .match_exposure
        .then(|| exposure_table(&ah, &bh, Some(&valid)))
        .transpose()?;
    // The earlier frame at the current one's exposure, on the host as on the device.
    let bh = match &table {
        Some(t) => crate::cpu::color::lut_gray(&bh, t)?,
        None => bh,
    };
    let host_diff = Image::from_vec(
        w,
        h,
        ah.as_slice()
            .iter()
            .zip(bh.as_slice())
            .map(|(&x, &y)| x.abs_diff(y))
            .collect(),
    )?;
    let noise = difference_noise(&host_diff, &valid)?;
    let t = (mp.parallax_noise_k * noise)
        .ceil()
        .clamp(mp.parallax_min_level.max(1) as f64, 255.0) as u8;
    let kept = mp.keep_images.then_some((ah, bh));
    let mut rec = ctx.recorder();
    let b = match &table {
        Some(t) => rec.lut_gray(&b, t)?,
        None => b,
    };
    // |a - b|: at most one of the two saturated differences is non-zero at a pixel, so
    // their bitwise OR is the larger.
    let pos = rec.subtract_saturating(&a, &b)?;
    let neg = rec.subtract_saturating(&b, &a)?;
    let abs_diff = rec.mask_logic(MaskOp::Or, &pos, &neg)?;
    // Off the floor: `|a - b| >= t`, inside the warped frame's coverage.
    let off = rec.in_range_gray(&abs_diff, t, 255)?;
    let v = rec.upload(&valid)?;
    let v = if r > 0 {
        rec.erode(&v, square(r), 1)?
    } else {
        v
    };
    let above = rec.mask_logic(MaskOp::And, &off, &v)?;
    let count_rb = rec.readback::<u8>(&above)?;
    let segs = rec.hough_segments(&above, &p.tail.segments, p.tail.subset.as_ref())?;
    let joint_segs = if joint {
        Some(record_joint(&mut rec, above, cur_rgb, p)?)
    } else {
        None
    };
    rec.submit()?;
    let mask = count_rb.wait()?;
    let above_share =
        mask.as_slice().iter().filter(|&&v| v != 0).count() as f64 / (w as f64 * h as f64);
    let images = match kept {
        Some((l, r)) => {
            let d: Vec<i16> = l
                .as_slice()
                .iter()
                .zip(r.as_slice())
                .map(|(&x, &y)| x as i16 - y as i16)
                .collect();
            Some(MotionImages {
                disparity: Image::from_vec(w, h, d)?,
                left: l,
                right: r,
                mask: mask.clone(),
            })
        }
        None => None,
    };
    let (motion, joint) = finish_motion(segs, Some, joint_segs, (w, h), p, || {
        format!(
            "no line above the ground ({:.1}% of the frame off the floor at |difference| >= {t})",
            100.0 * above_share
        )
    })?;
    Ok(MotionResult {
        motion,
        joint,
        matches: m.a.len(),
        inliers,
        median_flow_px: med,
        ground_disparity_px: 0.0,
        above_share,
        difference_threshold: t,
        images,
    })
}

/// How many frames back the motion branch pairs the current frame with: `ceil(target /
/// flow_per_frame)` clamped to `1 ..= min(max_gap, available)`; `max_gap` (or what is
/// available) before any flow was measured.
pub fn choose_gap(p: &MotionParams, flow_per_frame: Option<f64>, available: usize) -> usize {
    let cap = p.max_gap.max(1).min(available.max(1));
    match flow_per_frame {
        Some(f) if f > 1e-6 => ((p.target_flow_px / f).ceil() as usize).clamp(1, cap),
        _ => cap,
    }
}

/// How the fused line was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FusedFrom {
    /// The edge and joint lines agree: the edge line.
    Agreement,
    /// The joint candidate.
    Joint,
    /// The edge line alone.
    Edge,
    /// The motion line alone.
    Motion,
}

/// Two lines agree when their directions differ by at most 5° and they cross the reference
/// row within 10 px of each other.
pub fn agree(a: &LineSeg, b: &LineSeg, width: u32, height: u32, reference_row: f64) -> bool {
    let y = reference_row * (height as f64 - 1.0);
    let cx = (width as f64 - 1.0) / 2.0;
    angle_between(a.angle_deg(), b.angle_deg()) <= 5.0
        && (a.x_at_row(y, cx) - b.x_at_row(y, cx)).abs() <= 10.0
}

/// The fusion rule. The joint candidate (edges inside the motion mask) carries both kinds of
/// evidence, so it is trusted first when the motion mask is plausible, that is, covers at
/// most [`FUSE_MAX_ABOVE`] of the frame and holds a line of its own (a flat scene, where the
/// motion branch sees no height, gives either no mask, scattered noise, or noise over much
/// of the frame; with the floor-parallax mask, trusting a mask without a line of its own
/// took a wrong joint line in 20 of the ground rig's 540 report-seed frames):
/// 1. edge and joint lines agree: the edge line;
/// 2. a joint line from a plausible mask: the joint line;
/// 3. the edge line;
/// 4. the motion line from a plausible mask.
pub fn fuse(
    edge: &BranchResult,
    motion: &MotionResult,
    width: u32,
    height: u32,
    t: &TailParams,
) -> Option<(MergedLine, FusedFrom)> {
    let plausible = motion.above_share > 0.0
        && motion.above_share <= FUSE_MAX_ABOVE
        && motion.motion.best.is_some();
    let joint = motion
        .joint
        .as_ref()
        .and_then(|j| j.best)
        .filter(|_| plausible);
    if let (Some(e), Some(j)) = (edge.best, joint) {
        if agree(&e.seg, &j.seg, width, height, t.reference_row) {
            return Some((e, FusedFrom::Agreement));
        }
    }
    if let Some(j) = joint {
        return Some((j, FusedFrom::Joint));
    }
    if let Some(e) = edge.best {
        return Some((e, FusedFrom::Edge));
    }
    motion
        .motion
        .best
        .filter(|_| plausible)
        .map(|m| (m, FusedFrom::Motion))
}

/// Largest share of the frame the motion mask may cover and still be trusted by [`fuse`].
/// Our choice: 0.25 (a line 1 m below a camera tilted 45° covers under 10%).
pub const FUSE_MAX_ABOVE: f64 = 0.25;

/// The navigator's states (the paper's control strategy).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum NavState {
    /// No line seen for a while: hover and look.
    #[default]
    Search,
    /// Move sideways until the line is under the vehicle (centred).
    Translate,
    /// Turn until the line is parallel to the vehicle's axis.
    Rotate,
    /// Fly forward, correcting the heading and keeping the line centred.
    Forward,
}

impl NavState {
    /// `search`, `translate`, `rotate` or `forward`.
    pub fn name(self) -> &'static str {
        match self {
            NavState::Search => "search",
            NavState::Translate => "translate",
            NavState::Rotate => "rotate",
            NavState::Forward => "forward",
        }
    }
}

/// Thresholds of the navigator (our choices; the paper gives none).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavParams {
    /// Centred: |offset| at most this (0.15 of half the width).
    pub offset_in: f64,
    /// Drifted too far: |offset| above this sends the vehicle back to translating (0.35).
    pub offset_out: f64,
    /// Parallel: |angle| at most this, degrees (8).
    pub angle_in: f64,
    /// Frames without a line before searching again (5).
    pub patience: u32,
}

impl Default for NavParams {
    fn default() -> Self {
        NavParams {
            offset_in: 0.15,
            offset_out: 0.35,
            angle_in: 8.0,
            patience: 5,
        }
    }
}

/// The state machine over frames.
#[derive(Debug, Clone, Default)]
pub struct Navigator {
    /// The thresholds.
    pub params: NavParams,
    state: NavState,
    missed: u32,
}

impl Navigator {
    /// A navigator in [`NavState::Search`].
    pub fn new(params: NavParams) -> Self {
        Navigator {
            params,
            ..Navigator::default()
        }
    }

    /// The current state.
    pub fn state(&self) -> NavState {
        self.state
    }

    /// The next state after a frame's command `(angle_deg, offset)`, or `None` for no line
    /// (the state holds for [`NavParams::patience`] frames, then the vehicle searches).
    pub fn update(&mut self, cmd: Option<(f64, f64)>) -> NavState {
        let p = self.params;
        let Some((angle, offset)) = cmd else {
            self.missed += 1;
            if self.missed > p.patience {
                self.state = NavState::Search;
            }
            return self.state;
        };
        self.missed = 0;
        self.state = match self.state {
            NavState::Search | NavState::Translate => {
                if offset.abs() <= p.offset_in {
                    if angle.abs() <= p.angle_in {
                        NavState::Forward
                    } else {
                        NavState::Rotate
                    }
                } else {
                    NavState::Translate
                }
            }
            NavState::Rotate => {
                if offset.abs() > p.offset_out {
                    NavState::Translate
                } else if angle.abs() <= p.angle_in {
                    NavState::Forward
                } else {
                    NavState::Rotate
                }
            }
            NavState::Forward => {
                if offset.abs() > p.offset_out {
                    NavState::Translate
                } else {
                    NavState::Forward
                }
            }
        };
        self.state
    }
}

/// One frame's output.
#[derive(Debug, Clone, PartialEq)]
pub struct FollowOutput {
    /// The followed line, if any.
    pub line: Option<LineSeg>,
    /// Its angle from the vertical axis, degrees.
    pub angle_deg: Option<f64>,
    /// Its offset at the reference row, fraction of half the width.
    pub offset: Option<f64>,
    /// The navigator's state after this frame.
    pub state: NavState,
    /// Hough segments of the branch that gave the line (of the edge branch when none did).
    pub segments: usize,
    /// The branch asked for.
    pub branch: Branch,
    /// Why there is no line, or which candidate the fusion took.
    pub status: Option<String>,
    /// Every merged line of the branch that gave the line.
    pub merged: Vec<MergedLine>,
}

/// Follows a line over a sequence of frames of one size, one [`Follower::push`] a frame.
/// The motion and fused branches keep the grey images of the last
/// [`MotionParams::max_gap`] frames on the device (bounded memory) and pair the current
/// frame with one of them ([`choose_gap`]). A frame takes one submission on the edge
/// branch. The others take: the upload, grey image, corners and edge branch; the exposure
/// match (two, with [`MotionParams::match_exposure`]); the forward tracks; the backward
/// tracks; then the floor parallax's warp and smoothed pair (read back) and its difference,
/// mask and Hough, or the paper's rectification, block matching, masks and Hough. Each
/// frame is uploaded once.
pub struct Follower<'c> {
    ctx: &'c Context,
    params: MavParams,
    branch: Branch,
    nav: Navigator,
    history: std::collections::VecDeque<DeviceImage>,
    flow_per_frame: Option<f64>,
}

impl<'c> Follower<'c> {
    /// A follower on `ctx`; errors name a parameter out of range.
    pub fn new(ctx: &'c Context, params: MavParams, branch: Branch) -> Result<Self> {
        params.edge.colour.validate()?;
        params.motion.check_parallax()?;
        Ok(Follower {
            ctx,
            nav: Navigator::new(params.nav),
            params,
            branch,
            history: Default::default(),
            flow_per_frame: None,
        })
    }

    /// Processes the next frame. The motion branch's first frame has no pair: no line, and
    /// its status says so. A frame of another size than the last is an error (the follower
    /// is left as it was).
    pub fn push(&mut self, frame: &Frame) -> Result<FollowOutput> {
        crate::image::ensure_not_empty("frame", frame)?;
        if let Some(p) = self.history.back() {
            crate::image::ensure_same_size(
                "frame",
                frame.dimensions(),
                "previous frame",
                p.dimensions(),
            )?;
        }
        let (w, h) = frame.dimensions();
        let p = &self.params;
        let edge_p = (self.branch != Branch::Motion).then_some((&p.edge, &p.tail));
        let (edge, mut dev) = if self.branch == Branch::Edge {
            (Some(edge_line(self.ctx, frame, &p.edge, &p.tail)?), None)
        } else {
            // One submission: the frame up, its grey image and corners, the edge branch.
            let mut rec = self.ctx.recorder();
            let mut dev = record_frame(&mut rec, frame, edge_p, &p.motion)?;
            rec.submit()?;
            (dev.edge()?, Some(dev))
        };
        let motion = match dev.as_mut() {
            None => None,
            Some(_) if self.history.is_empty() => Some(none_result(
                "first frame: the motion branch needs a previous frame",
            )),
            Some(d) => {
                let k = choose_gap(&p.motion, self.flow_per_frame, self.history.len());
                let prev = &self.history[self.history.len() - k];
                let corners = d.corners()?;
                let m = motion_on(
                    self.ctx,
                    prev,
                    &d.rgb,
                    &d.grey,
                    &corners,
                    p,
                    self.branch == Branch::Fused,
                )?;
                if m.matches > 0 {
                    self.flow_per_frame = Some(m.median_flow_px / k as f64);
                }
                Some(m)
            }
        };
        let (chosen, status, src): (Option<MergedLine>, Option<String>, Option<&BranchResult>) =
            match self.branch {
                Branch::Edge => {
                    let e = edge.as_ref().unwrap();
                    (e.best, e.status.clone(), Some(e))
                }
                Branch::Motion => {
                    let m = &motion.as_ref().unwrap().motion;
                    (m.best, m.status.clone(), Some(m))
                }
                Branch::Fused => {
                    let e = edge.as_ref().unwrap();
                    let m = motion.as_ref().unwrap();
                    match fuse(e, m, w, h, &p.tail) {
                        Some((l, from)) => {
                            let src = match from {
                                FusedFrom::Agreement | FusedFrom::Edge => Some(e),
                                FusedFrom::Joint => m.joint.as_ref(),
                                FusedFrom::Motion => Some(&m.motion),
                            };
                            (Some(l), Some(format!("{from:?}").to_lowercase()), src)
                        }
                        None => (
                            None,
                            Some(format!(
                                "edge: {}; motion: {}",
                                e.status.as_deref().unwrap_or("no line"),
                                m.motion.status.as_deref().unwrap_or("mask not plausible")
                            )),
                            Some(e),
                        ),
                    }
                }
            };
        let cmd = chosen.map(|l| command(&l.seg, w, h, p.tail.reference_row));
        let state = self.nav.update(cmd);
        if let Some(d) = dev {
            if self.history.len() >= p.motion.max_gap.max(1) {
                self.history.pop_front();
            }
            self.history.push_back(d.grey);
        }
        Ok(FollowOutput {
            line: chosen.map(|l| l.seg),
            angle_deg: cmd.map(|c| c.0),
            offset: cmd.map(|c| c.1),
            state,
            segments: src.map_or(0, |s| s.segments),
            branch: self.branch,
            status,
            merged: src.map(|s| s.merged.clone()).unwrap_or_default(),
        })
    }
}
