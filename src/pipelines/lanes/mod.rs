//! IVVI lanes (seed 002, section 3.1): lane lines found in a bird's-eye view of the road.
//!
//! One submission a frame: the grey frame is remapped to a bird's-eye view of the near field
//! (the remap family), smoothed (5x5 Gaussian), differentiated along x (3x3 Sobel), and the
//! `lane_marks` family keeps the dark–bright–dark bands 8-35 cm wide; a Hough transform of
//! the mark image restricted to near-vertical lines (the paper's straight-line model of the
//! near field) gives the peaks. On the host, peaks closer than `merge_m` to a stronger one at
//! both ends of the view are dropped, and the ego lane is the pair of lines either side of
//! the camera, at a plausible lane width, whose centre is nearest the camera.
//!
//! Parameters the paper leaves open, chosen here (and measured in `vv lanes eval`): the view
//! spans 8 m either side, 6 to 36 m ahead at 5 cm a pixel; a border is a Sobel response of
//! at least 40 (a 10-grey-level step); a line needs `min_votes` mark pixels; lines lean at
//! most 12° from the driving direction.
//!
//! Without a calibrated camera, [`auto_calibrate`] estimates pitch and yaw from the vanishing
//! point of the ego lane's lines in a few frames of straight road, and the height from a lane
//! width prior (3.66 m, US highways), as the paper's auto-calibration refines the extrinsics.
//!
//! Each line is refined by least squares over the centres of its marks (the Hough bins are
//! coarse for the vanishing point) and typed from the power spectrum of its profile in the
//! mark image ([`line_type`]: continuous, dashed, merge, double), over the rows of the view
//! the camera sees ([`line_type_in_view`]; ground outside the frame is not a gap).
//! [`LaneDetector::detect_repitched`] re-runs a frame at its own vanishing point's pitch.
//!
//! [`LaneTracker`] follows the ego lane over a stream, warns of lane departures (with the
//! turn indicator as input) and reads the road type ([`track`] documents the rules).

pub mod baseline;
pub mod eval;
pub mod rig;
pub mod track;

pub use track::{
    road_type, Departure, Indicator, LaneTracker, RoadType, Side, TrackParams, TrackUpdate,
    TrackedLane,
};

use crate::camera::{Camera, Intrinsics, Pose};
use crate::hough::{HoughParams, Line};
use crate::lane_marks::MarkParams;
use crate::remap::{BirdseyeRegion, DeviceMap};
use crate::{Border, Context, Error, Image, Result};
use glam::{DVec2, DVec3};

/// The type of a lane line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LineType {
    /// A solid line.
    Continuous,
    /// Normal dashes (3 m dash, 9 m gap).
    Dashed,
    /// Short dense dashes (about 1 m dots, 3 m gap), as at lane drops and merges.
    Merge,
    /// Two parallel solid lines.
    Double,
}

impl LineType {
    /// All types, in table order.
    pub const ALL: [LineType; 4] = [
        LineType::Continuous,
        LineType::Dashed,
        LineType::Merge,
        LineType::Double,
    ];

    /// The type's name in tables and JSON.
    pub fn name(self) -> &'static str {
        match self {
            LineType::Continuous => "continuous",
            LineType::Dashed => "dashed",
            LineType::Merge => "merge",
            LineType::Double => "double",
        }
    }

    /// The rig's dash and gap lengths, metres (`None` for solid types; see [`rig`]).
    pub fn pattern(self) -> Option<(f64, f64)> {
        match self {
            LineType::Dashed => Some((3.05, 9.15)),
            LineType::Merge => Some((0.9, 2.7)),
            _ => None,
        }
    }
}

/// Parameters of [`LaneDetector`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneParams {
    /// Half-width of the bird's-eye view, metres either side of the camera.
    pub half_width_m: f64,
    /// Near edge of the view, metres ahead.
    pub near_m: f64,
    /// Far edge of the view, metres ahead.
    pub far_m: f64,
    /// Ground size of a bird's-eye pixel, metres.
    pub m_per_px: f64,
    /// Least Sobel response of a mark's border.
    pub mark_threshold: i32,
    /// Fewest mark pixels on a line (Hough votes).
    pub min_votes: u32,
    /// Largest angle of a line from the driving direction, degrees.
    pub max_angle_deg: f64,
    /// Lines closer than this to a stronger one at both ends of the view are dropped, m.
    pub merge_m: f64,
    /// Plausible lane widths, metres.
    pub lane_width_m: (f64, f64),
    /// Most lines reported.
    pub max_lines: usize,
    /// With an ego lane, other lines are kept only within this of a whole number of lane
    /// widths from its lines, metres (0, the default: every line is kept). Measured on the
    /// design halves at 0.6 m: accuracy unchanged or 0.7 points lower, false lanes fewer
    /// (LaneNet 46.7 % to 37.8 %); off, as it did not raise accuracy.
    pub grid_m: f64,
    /// ... and only when they lean at most this from the ego lane's lines, degrees.
    pub grid_deg: f64,
    /// Line types: a row of a line's profile is marked when a mark pixel lies within this of
    /// the line, metres.
    pub type_radius_m: f64,
    /// A line marked on at least this fraction of its rows is solid.
    pub solid_duty: f64,
    /// A broken line's spectrum peak (of the first 21 frequencies) holds at least this share
    /// of their power; below it the gaps are wear and the line counts as solid.
    pub peak_share: f64,
    /// Dash periods shorter than this are merge lines, longer ones normal dashes, metres.
    pub merge_period_m: f64,
    /// A solid line is double when at least this fraction of its marked rows shows two
    /// marks within `type_radius_m` + 0.15 m of it.
    pub double_share: f64,
}

impl Default for LaneParams {
    fn default() -> Self {
        LaneParams {
            half_width_m: 8.0,
            near_m: 6.0,
            far_m: 36.0,
            m_per_px: 0.05,
            mark_threshold: 40,
            min_votes: 80,
            max_angle_deg: 4.0,
            merge_m: 0.6,
            lane_width_m: (2.5, 4.5),
            max_lines: 5,
            grid_m: 0.0,
            grid_deg: 2.0,
            type_radius_m: 0.25,
            solid_duty: 0.6,
            peak_share: 0.2,
            merge_period_m: 6.0,
            double_share: 0.4,
        }
    }
}

/// A lane line: a straight ground line over the near field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneLine {
    /// The ground point at the view's near edge `(X, Y)`, metres (X right, Y ahead).
    pub near: DVec2,
    /// The ground point at the view's far edge, metres.
    pub far: DVec2,
    /// Mark pixels on the line (Hough votes).
    pub votes: u32,
    /// The line in the frame, `a u + b v + c = 0` (normalised), px.
    pub image: DVec3,
    /// Its type, from the profile of the mark image along it (see [`line_type`]).
    pub kind: LineType,
    /// The fraction of the view's rows where the line is marked.
    pub duty: f64,
}

impl LaneLine {
    /// The frame column of the line at row `v`, px (`None` for a horizontal image line).
    pub fn x_at(&self, v: f64) -> Option<f64> {
        let l = self.image;
        (l.x.abs() > 1e-12).then(|| -(l.y * v + l.z) / l.x)
    }

    /// The line's ground X at ground Y = `y_m` ahead of the camera, metres (extrapolated
    /// outside the view).
    pub fn ground_x(&self, y_m: f64) -> f64 {
        let d = self.far - self.near;
        self.near.x + d.x * (y_m - self.near.y) / d.y
    }
}

/// What [`LaneDetector::detect`] finds in a frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Lanes {
    /// The lines, left to right by their near end.
    pub lines: Vec<LaneLine>,
    /// The ego lane: indices of its left and right line in `lines`.
    pub ego: Option<(usize, usize)>,
    /// The ego lane's width at the near edge, metres.
    pub width_m: Option<f64>,
    /// The camera's lateral offset from the ego lane's centre, metres (positive: right of it).
    pub offset_m: Option<f64>,
    /// Where the ego lane's lines meet in the frame, px.
    pub vanishing_point: Option<DVec2>,
    /// The camera pitch that puts the horizon through the vanishing point, degrees.
    pub pitch_deg: Option<f64>,
}

/// The lane detector of one camera: the bird's-eye map is built and uploaded once.
pub struct LaneDetector<'c> {
    ctx: &'c Context,
    camera: Camera,
    params: LaneParams,
    region: BirdseyeRegion,
    map: DeviceMap,
    view: Image<u8>,
    marks: MarkParams,
    hough: HoughParams,
    /// The detector of the last re-pitched pass, by pitch in 0.1° steps (a stream's pitch
    /// changes slowly: most frames reuse its bird's-eye map).
    repitched: std::sync::Mutex<Option<(i32, Box<LaneDetector<'c>>)>>,
}

/// The kernels of [`LaneDetector::detect_submit`] in flight: per frame, its Hough lines and
/// its mark image, pending.
pub struct PendingLanes<'c> {
    pending: Vec<(crate::hough::PendingLines<'c>, crate::Readback<u8>)>,
}

impl<'c> LaneDetector<'c> {
    /// A detector for frames of `camera` on `ctx`. Errors: parameters out of range (named),
    /// or a camera that does not see the view's ground.
    pub fn new(ctx: &'c Context, camera: &Camera, params: LaneParams) -> Result<Self> {
        let p = params;
        for (arg, v) in [
            ("half_width_m", p.half_width_m),
            ("near_m", p.near_m),
            ("far_m", p.far_m),
            ("m_per_px", p.m_per_px),
            ("max_angle_deg", p.max_angle_deg),
            ("merge_m", p.merge_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(arg, format!("{v} must be finite and > 0")));
            }
        }
        if p.far_m <= p.near_m {
            return Err(Error::invalid("far_m", "must be beyond near_m"));
        }
        let (lo, hi) = p.lane_width_m;
        if !(lo.is_finite() && hi.is_finite() && 0.0 < lo && lo < hi) {
            return Err(Error::invalid("lane_width_m", "needs 0 < min < max"));
        }
        if p.max_lines == 0 {
            return Err(Error::invalid("max_lines", "must be >= 1"));
        }
        camera.validate()?;
        let region = BirdseyeRegion {
            x_min: -p.half_width_m,
            x_max: p.half_width_m,
            y_min: p.near_m,
            y_max: p.far_m,
            m_per_px: p.m_per_px,
        };
        let map = crate::remap::birdseye_map(camera, &region)?;
        let view = view_of(&map, camera)?;
        let mut rec = ctx.recorder();
        let dmap = rec.upload_map(&map)?;
        rec.submit()?;
        let marks = MarkParams::for_scale(p.m_per_px, p.mark_threshold)?;
        let a = p.max_angle_deg.to_radians();
        let hough = HoughParams {
            rho_step: 1.0,
            theta_step: 0.5f64.to_radians(),
            theta_min: -a,
            theta_max: a,
            threshold: p.min_votes.max(1),
            max_lines: 4 * p.max_lines,
            nms_radius: 2,
        };
        Ok(LaneDetector {
            ctx,
            camera: *camera,
            params: p,
            region,
            map: dmap,
            view,
            marks,
            hough,
            repitched: std::sync::Mutex::new(None),
        })
    }

    /// The camera.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The parameters.
    pub fn params(&self) -> &LaneParams {
        &self.params
    }

    /// The ground the bird's-eye view covers (from the parameters' half-width, near and far
    /// edges and scale, metres).
    pub fn region(&self) -> &BirdseyeRegion {
        &self.region
    }

    /// The bird's-eye pixels the camera sees (255; 0 where the view's ground lies outside
    /// the frame), the size of the bird's-eye view.
    pub fn view(&self) -> &Image<u8> {
        &self.view
    }

    /// The bird's-eye view and its mark image of a grey frame (for drawing and tests), in one
    /// submission.
    pub fn views(&self, frame: &Image<u8>) -> Result<(Image<u8>, Image<u8>)> {
        self.check(frame)?;
        let mut rec = self.ctx.recorder();
        let i = rec.upload(frame)?;
        let bird = rec.birdseye(&i, &self.map)?;
        let marks = self.record_marks(&mut rec, &bird)?;
        let (rb, rm) = (rec.readback::<u8>(&bird)?, rec.readback::<u8>(&marks)?);
        rec.submit()?;
        Ok((rb.wait()?, rm.wait()?))
    }

    fn check(&self, frame: &Image<u8>) -> Result<()> {
        crate::image::ensure_same_size(
            "frame",
            frame.dimensions(),
            "the camera",
            (self.camera.width, self.camera.height),
        )
    }

    fn record_marks(
        &self,
        rec: &mut crate::Recorder<'_>,
        bird: &crate::DeviceImage,
    ) -> Result<crate::DeviceImage> {
        let smooth = rec.gaussian_blur(bird, 5, 0.0)?;
        let gx = rec.sobel(&smooth, 1, 0, 3, Border::Replicate)?;
        rec.lane_marks(&gx, &self.marks)
    }

    /// The lane lines of a grey frame of the camera's size.
    pub fn detect(&self, frame: &Image<u8>) -> Result<Lanes> {
        let mut found = self.detect_finish(self.detect_submit(&[frame])?)?;
        Ok(found.remove(0))
    }

    /// The kernels of every frame (grey, the camera's size) in one submission, without
    /// waiting; [`LaneDetector::detect_finish`] gives the lanes.
    pub fn detect_submit(&self, frames: &[&Image<u8>]) -> Result<PendingLanes<'c>> {
        for f in frames {
            self.check(f)?;
        }
        let mut rec = self.ctx.recorder();
        let mut pending = Vec::with_capacity(frames.len());
        for f in frames {
            let i = rec.upload(*f)?;
            let bird = rec.birdseye(&i, &self.map)?;
            let marks = self.record_marks(&mut rec, &bird)?;
            let lines = rec.hough_lines(&marks, &self.hough, None)?;
            pending.push((lines, rec.readback::<u8>(&marks)?));
        }
        rec.submit()?;
        Ok(PendingLanes { pending })
    }

    /// Waits for [`LaneDetector::detect_submit`]'s kernels and finds each frame's lanes.
    pub fn detect_finish(&self, p: PendingLanes<'c>) -> Result<Vec<Lanes>> {
        p.pending
            .into_iter()
            .map(|(lines, marks)| {
                let peaks = lines.wait()?;
                Ok(self.lanes_of(&peaks, &marks.wait()?))
            })
            .collect()
    }

    /// Streams `frames` (any iterator; see [`crate::stream`]): the lanes of each frame, in
    /// order, in bounded batches, the next batch's kernels running while the previous
    /// batch's lines are fitted.
    pub fn stream<'s>(
        &'s self,
        frames: impl IntoIterator<Item = Result<Image<u8>>> + 's,
        opts: crate::stream::StreamOptions,
    ) -> crate::stream::FrameStream<'s, u8, PendingLanes<'c>, Lanes> {
        let px = self.camera.width as usize * self.camera.height as usize;
        match crate::stream::batch_of(self.ctx, opts, px) {
            Ok(batch) => crate::stream::FrameStream::new(
                frames.into_iter(),
                batch,
                move |f: &[&Image<u8>]| self.detect_submit(f),
                move |p| Ok(self.detect_finish(p)?.into_iter().map(Ok).collect()),
            ),
            Err(e) => crate::stream::FrameStream::failed(e),
        }
    }

    /// The ground points of a bird's-eye Hough line at the view's near and far edges.
    /// [`LaneDetector::detect`], then, when the ego lane's vanishing point (without an ego
    /// lane: that of the nearest lines either side of the camera at any width, else the
    /// frame's [`image_vanishing_point`]) puts the pitch more than
    /// `repitch_deg` from the camera's, the frame again through a bird's-eye view
    /// built for that pitch (IVVI's pitch from the vanishing point, applied to the same
    /// frame). Returns the lanes and the camera they were found with. The second pass's pitch
    /// is rounded to 0.1°, and its bird's-eye map (13 ms to build at 1280x720) is kept for
    /// the next frame at the same pitch.
    pub fn detect_repitched(&self, frame: &Image<u8>, repitch_deg: f64) -> Result<(Lanes, Camera)> {
        let first = self.detect(frame)?;
        // Without an ego lane in the first pass (a pitch far off skews the view, and the
        // lines' widths with it), the nearest lines either side of the camera, at any
        // width, or else the perspective frame's own vanishing point give the pitch.
        let straddling = {
            let left = first.lines.iter().rev().find(|l| l.near.x < 0.0);
            let right = first.lines.iter().find(|l| l.near.x >= 0.0);
            left.zip(right).and_then(|(a, b)| {
                let v = a.image.cross(b.image);
                (v.z.abs() > 1e-12).then(|| v.y / v.z)
            })
        };
        let p = match first.pitch_deg.or_else(|| {
            straddling
                .map(|v| Camera::pitch_from_vanishing_row(&self.camera.intrinsics, v).to_degrees())
        }) {
            Some(p) => p,
            None => match image_vanishing_point(frame)? {
                Some(vp) => {
                    Camera::pitch_from_vanishing_row(&self.camera.intrinsics, vp.y).to_degrees()
                }
                None => return Ok((first, self.camera)),
            },
        };
        if (p - self.camera.pose.pitch.to_degrees()).abs() <= repitch_deg {
            return Ok((first, self.camera));
        }
        // The pitch in 0.1° steps, so that a cached view serves nearby frames and the result
        // does not depend on what was cached.
        let key = (p * 10.0).round() as i32;
        let mut cache = self.repitched.lock().unwrap_or_else(|e| e.into_inner());
        if cache.as_ref().is_none_or(|(k, _)| *k != key) {
            let mut cam = self.camera;
            cam.pose.pitch = (key as f64 / 10.0).to_radians();
            *cache = match LaneDetector::new(self.ctx, &cam, self.params) {
                Ok(det) => Some((key, Box::new(det))),
                // A pitch whose view leaves the image: keep the first pass.
                Err(_) => return Ok((first, self.camera)),
            };
        }
        let det = &cache.as_ref().expect("just filled").1;
        Ok((det.detect(frame)?, det.camera))
    }

    /// The ground points at the view's near and far edges of the bird's-eye line
    /// `x = a + b y` (px).
    fn ground_ends(&self, (a, b): (f64, f64)) -> (DVec2, DVec2) {
        let r = &self.region;
        let end = |y_m: f64| {
            // The bird's-eye row of ground Y, then x on the line (rows are pixel centres).
            let y = (r.y_max - y_m) / r.m_per_px - 0.5;
            DVec2::new(r.x_min + (a + b * y + 0.5) * r.m_per_px, y_m)
        };
        (end(r.y_min), end(r.y_max))
    }

    /// A Hough line refined by least squares `x = a + b y` over the centres of the mark runs
    /// nearest it on each row (within `type_radius_m`); the Hough line itself when fewer than
    /// 20 rows have one. The Hough bins (1 px, 0.5°) are coarse for the vanishing point.
    fn refine(&self, marks: &Image<u8>, l: &Line) -> (f64, f64) {
        let (c, s) = (l.theta.cos(), l.theta.sin());
        let hough = (l.rho / c, -s / c);
        let w = marks.width() as i64;
        let r = (self.params.type_radius_m / self.params.m_per_px).round() as i64;
        let (mut n, mut sy, mut sx, mut syy, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for y in 0..marks.height() {
            let xc = (hough.0 + hough.1 * y as f64).round() as i64;
            let row = marks.row(y);
            let at = |x: i64| x >= 0 && x < w && row[x as usize] != 0;
            // The nearest marked pixel, then the centre of its run.
            let Some(hit) = (0..=r).flat_map(|d| [xc - d, xc + d]).find(|&x| at(x)) else {
                continue;
            };
            let (mut lo, mut hi) = (hit, hit);
            while at(lo - 1) {
                lo -= 1;
            }
            while at(hi + 1) {
                hi += 1;
            }
            let (x, yf) = ((lo + hi) as f64 / 2.0, y as f64);
            n += 1.0;
            sy += yf;
            sx += x;
            syy += yf * yf;
            sxy += x * yf;
        }
        let den = n * syy - sy * sy;
        if n < 20.0 || den.abs() < 1e-9 {
            return hough;
        }
        let b = (n * sxy - sy * sx) / den;
        ((sx - b * sy) / n, b)
    }

    fn lanes_of(&self, peaks: &[Line], marks: &Image<u8>) -> Lanes {
        let p = &self.params;
        let mut kept: Vec<LaneLine> = Vec::new();
        for l in peaks {
            let (near, far) = self.ground_ends(self.refine(marks, l));
            // A weaker line that comes within merge_m of a kept one, or crosses it, inside
            // the view is the same paint seen at another angle.
            if kept.iter().any(|k| {
                let (dn, df) = (near.x - k.near.x, far.x - k.far.x);
                dn.signum() != df.signum() || dn.abs().min(df.abs()) < p.merge_m
            }) {
                continue;
            }
            let (Some(a), Some(b)) = (
                self.camera.ground_to_pixel(near),
                self.camera.ground_to_pixel(far),
            ) else {
                continue;
            };
            let line = DVec3::new(a.x, a.y, 1.0).cross(DVec3::new(b.x, b.y, 1.0));
            let n = (line.x * line.x + line.y * line.y).sqrt();
            if n < 1e-12 {
                continue;
            }
            let (kind, duty) = type_of(marks, Some(&self.view), l, p);
            kept.push(LaneLine {
                near,
                far,
                votes: l.votes,
                image: line / n,
                kind,
                duty,
            });
            if kept.len() == p.max_lines {
                break;
            }
        }
        kept.sort_by(|a, b| a.near.x.total_cmp(&b.near.x));
        // The ego lane: of the pairs with the camera between them and a plausible width,
        // the one whose centre is nearest the camera (a stray line inside the lane, a crack
        // or a car's edge, cannot break the pair).
        let mut ego: Option<(usize, usize)> = None;
        let mut best = f64::INFINITY;
        for a in (0..kept.len()).filter(|&a| kept[a].near.x < 0.0) {
            for b in (0..kept.len()).filter(|&b| kept[b].near.x >= 0.0) {
                let w = kept[b].near.x - kept[a].near.x;
                let off = (kept[a].near.x + kept[b].near.x).abs() / 2.0;
                if (p.lane_width_m.0..=p.lane_width_m.1).contains(&w) && off < best {
                    best = off;
                    ego = Some((a, b));
                }
            }
        }
        // With an ego lane, the other lines must sit on its grid: whole lane widths out
        // from its lines (within `grid_m`) and parallel to them (within `grid_deg`).
        let (kept, ego) = match ego {
            Some((a, b)) if p.grid_m > 0.0 => {
                let (l, r) = (kept[a], kept[b]);
                let w = r.near.x - l.near.x;
                let dir = |x: &LaneLine| (x.far.x - x.near.x).atan2(x.far.y - x.near.y);
                let ego_dir = (dir(&l) + dir(&r)) / 2.0;
                let on_grid = |x: &LaneLine| {
                    let from = if x.near.x < l.near.x {
                        l.near.x
                    } else {
                        r.near.x
                    };
                    let k = ((x.near.x - from) / w).round();
                    k != 0.0
                        && (x.near.x - from - k * w).abs() <= p.grid_m
                        && (dir(x) - ego_dir).abs() <= p.grid_deg.to_radians()
                };
                let mut out = Vec::new();
                let mut ego = (0, 0);
                for (i, x) in kept.iter().enumerate() {
                    if i == a {
                        ego.0 = out.len();
                    } else if i == b {
                        ego.1 = out.len();
                    } else if !on_grid(x) {
                        continue;
                    }
                    out.push(*x);
                }
                (out, Some(ego))
            }
            _ => (kept, ego),
        };
        let width_m = ego.map(|(a, b)| kept[b].near.x - kept[a].near.x);
        let offset_m = ego.map(|(a, b)| -(kept[a].near.x + kept[b].near.x) / 2.0);
        let vanishing_point = ego.and_then(|(a, b)| {
            let v = kept[a].image.cross(kept[b].image);
            (v.z.abs() > 1e-12).then(|| DVec2::new(v.x / v.z, v.y / v.z))
        });
        let pitch_deg = vanishing_point
            .map(|vp| Camera::pitch_from_vanishing_row(&self.camera.intrinsics, vp.y).to_degrees());
        Lanes {
            lines: kept,
            ego,
            width_m,
            offset_m,
            vanishing_point,
            pitch_deg,
        }
    }
}

/// The type of bird's-eye line `l` from the mark image `marks`, and its duty (marked rows
/// over rows), after IVVI section 3.2: the line's profile (1 on rows where a mark pixel lies
/// within `type_radius_m` of it) is solid when its duty reaches `solid_duty`; else the power
/// spectrum of the mean-free profile over the first 21 frequencies decides. A peak holding
/// `peak_share` of their power means a broken line, whose period (the view's length over
/// the fundamental's frequency: the lowest frequency with half the peak's power, since a
/// dash pattern's harmonics can outweigh it) tells merge (< `merge_period_m`) from normal
/// dashes; without such a peak the gaps are wear and the line is solid. A solid line with
/// two marks beside it on `double_share` of its marked rows is double. The mark image is the
/// kernels' exact output, so the type is the same on every backend. The detector types its
/// lines over the rows in view ([`line_type_in_view`]).
pub fn line_type(marks: &Image<u8>, l: &Line, p: &LaneParams) -> (LineType, f64) {
    type_of(marks, None, l, p)
}

/// [`line_type`] over the rows where the line is in the camera's view only (`view`: the
/// bird's-eye pixels the camera sees, [`LaneDetector::view`]): the profile is the longest
/// run of rows whose pixel on the line is in view, so that ground outside the frame (a far
/// edge line beside the car, below the frame's corner) is not taken for gaps between dashes.
/// Errors: `view` of another size than `marks`.
pub fn line_type_in_view(
    marks: &Image<u8>,
    view: &Image<u8>,
    l: &Line,
    p: &LaneParams,
) -> Result<(LineType, f64)> {
    crate::image::ensure_same_size("view", view.dimensions(), "marks", marks.dimensions())?;
    Ok(type_of(marks, Some(view), l, p))
}

/// The bird's-eye pixels of `map` that sample inside `camera`'s frame (255), else 0.
fn view_of(map: &crate::remap::RemapMap, camera: &Camera) -> Result<Image<u8>> {
    let s = 1i64 << vehicle_vision_cpu::remap::SUBPIXEL_BITS;
    let (xm, ym) = (
        (camera.width as i64 - 1) * s,
        (camera.height as i64 - 1) * s,
    );
    let xy = map.coords();
    let w = map.width();
    Image::from_fn(w, map.height(), |x, y| {
        let [u, v] = xy[(y * w + x) as usize];
        let inside = (0..=xm).contains(&(u as i64)) && (0..=ym).contains(&(v as i64));
        if inside {
            255
        } else {
            0
        }
    })
}

fn type_of(
    marks: &Image<u8>,
    view: Option<&Image<u8>>,
    l: &Line,
    p: &LaneParams,
) -> (LineType, f64) {
    let (w, h) = marks.dimensions();
    let (c, s) = (l.theta.cos(), l.theta.sin());
    let r = (p.type_radius_m / p.m_per_px).round() as i64;
    let rd = ((p.type_radius_m + 0.15) / p.m_per_px).round() as i64;
    let centre = |y: u32| ((l.rho - y as f64 * s) / c).round() as i64;
    // The rows of the profile: all, or the longest run in view.
    let (y0, y1) = match view {
        None => (0, h),
        Some(view) => {
            let seen = |y: u32| {
                let x = centre(y);
                x >= 0 && x < w as i64 && view.get(x as u32, y).is_some_and(|v| v != 0)
            };
            let (mut best, mut start) = ((0, 0), None);
            for y in 0..=h {
                match (y < h && seen(y), start) {
                    (true, None) => start = Some(y),
                    (false, Some(a)) => {
                        if y - a > best.1 - best.0 {
                            best = (a, y);
                        }
                        start = None;
                    }
                    _ => {}
                }
            }
            best
        }
    };
    let mut profile = Vec::with_capacity((y1 - y0) as usize);
    let (mut marked, mut doubled) = (0usize, 0usize);
    for y in y0..y1 {
        let xc = centre(y);
        let row = marks.row(y);
        let at = |x: i64| x >= 0 && x < w as i64 && row[x as usize] != 0;
        let hit = (xc - r..=xc + r).any(at);
        profile.push(hit as u8 as f64);
        if hit {
            marked += 1;
            // Runs of mark pixels in the wider window.
            let mut runs = 0;
            let mut prev = false;
            for x in xc - rd..=xc + rd {
                let m = at(x);
                runs += (m && !prev) as usize;
                prev = m;
            }
            doubled += (runs >= 2) as usize;
        }
    }
    let n = profile.len().max(1);
    let duty = marked as f64 / n as f64;
    let double = marked > 0 && doubled as f64 >= p.double_share * marked as f64;
    let solid = if double {
        LineType::Double
    } else {
        LineType::Continuous
    };
    if duty >= p.solid_duty || marked == 0 {
        return (solid, duty);
    }
    let mut buf: Vec<rustfft::num_complex::Complex<f64>> = profile
        .iter()
        .map(|&v| rustfft::num_complex::Complex::new(v - duty, 0.0))
        .collect();
    rustfft::FftPlanner::new()
        .plan_fft_forward(n)
        .process(&mut buf);
    let power: Vec<f64> = (1..=21.min(n - 1)).map(|k| buf[k].norm_sqr()).collect();
    let total: f64 = power.iter().sum();
    let (k, peak) =
        power.iter().enumerate().fold(
            (0, 0.0),
            |best, (i, &v)| if v > best.1 { (i + 1, v) } else { best },
        );
    if total <= 0.0 || peak < p.peak_share * total {
        return (solid, duty);
    }
    // The fundamental: the lowest frequency with half the peak's power. Normal dashes
    // (12.2 m) fill fewer than three periods of a 30 m view, and their second harmonic
    // (6.1 m) can outweigh the fundamental, whose power two bins share.
    let k = power
        .iter()
        .position(|&v| v >= 0.5 * peak)
        .map_or(k, |i| i + 1);
    let period_m = n as f64 * p.m_per_px / k as f64;
    let kind = if period_m < p.merge_period_m {
        LineType::Merge
    } else {
        LineType::Dashed
    };
    (kind, duty)
}

/// The focal length (px) of a `width`-px frame with a 60° horizontal field of view, the
/// default when a camera's is unknown.
pub fn default_focal(width: u32) -> f64 {
    width as f64 / 2.0 / 30f64.to_radians().tan()
}

/// The vanishing point of the ego lane in the perspective frame, independent of any camera:
/// where the baseline's two lines meet (`None` unless it finds both and they meet inside the
/// frame's rows).
pub fn image_vanishing_point(frame: &Image<u8>) -> Result<Option<DVec2>> {
    let lines = baseline::detect(frame, &baseline::BaselineParams::default())?;
    let [l, r] = lines[..] else {
        return Ok(None);
    };
    // x = m y + b on both: the row where they meet.
    if (l.m - r.m).abs() <= 1e-6 {
        return Ok(None);
    }
    let v = (r.b - l.b) / (l.m - r.m);
    let u = l.x_at(v);
    Ok(
        (v.is_finite() && u.is_finite() && (0.0..frame.height() as f64).contains(&v))
            .then_some(DVec2::new(u, v)),
    )
}

/// The lane width prior of [`auto_calibrate`], metres (12 ft, US highways).
pub const LANE_WIDTH_PRIOR_M: f64 = 3.66;

/// Estimates a camera for `frames` (grey, all one size, straight road) with focal length
/// `fx` px and the principal point at the centre: pitch and yaw from the median vanishing
/// point of the baseline's two lines, then the height that makes the median ego-lane width
/// [`LANE_WIDTH_PRIOR_M`] (starting from 1.5 m). Deterministic. Errors: no frame, frames of
/// several sizes, or no frame with two lane lines (an error, not a wrong camera).
pub fn auto_calibrate(
    ctx: &Context,
    frames: &[&Image<u8>],
    fx: f64,
    params: &LaneParams,
) -> Result<Camera> {
    let first = frames
        .first()
        .ok_or_else(|| Error::invalid("frames", "no frame to calibrate on"))?;
    if !(fx.is_finite() && fx > 0.0) {
        return Err(Error::invalid("fx", "must be finite and > 0"));
    }
    let (w, h) = first.dimensions();
    let mut us = Vec::new();
    let mut vs = Vec::new();
    for f in frames {
        crate::image::ensure_same_size("frames", f.dimensions(), "the first frame", (w, h))?;
        if let Some(vp) = image_vanishing_point(f)? {
            us.push(vp.x);
            vs.push(vp.y);
        }
    }
    if us.is_empty() {
        return Err(Error::invalid(
            "frames",
            "no frame shows the two lines of a straight lane: cannot calibrate",
        ));
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (u, v) = (median(&mut us), median(&mut vs));
    let intrinsics = Intrinsics {
        fx,
        fy: fx,
        cx: w as f64 / 2.0 - 0.5,
        cy: h as f64 / 2.0 - 0.5,
        distortion: Default::default(),
    };
    let mut camera = Camera {
        width: w,
        height: h,
        intrinsics,
        pose: Pose {
            height: 1.5,
            pitch: Camera::pitch_from_vanishing_row(&intrinsics, v),
            ..Default::default()
        },
    };
    // The yaw that puts the vanishing point of the driving direction at column u
    // (bisection; the column is monotonic in the yaw, its direction read off first).
    let col = |cam: &mut Camera, yaw: f64| {
        cam.pose.yaw = yaw;
        cam.vanishing_point(DVec2::new(0.0, 1.0))
            .map_or(f64::NAN, |p| p.x)
    };
    let rising = col(&mut camera, 0.1) > col(&mut camera, -0.1);
    let (mut lo, mut hi) = (-0.5f64, 0.5f64);
    for _ in 0..60 {
        let mid = (lo + hi) / 2.0;
        if (col(&mut camera, mid) < u) == rising {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    camera.pose.yaw = (lo + hi) / 2.0;
    // The height: ground distances scale with it, so the median width gives it directly.
    let det = LaneDetector::new(ctx, &camera, *params)?;
    let mut widths = Vec::new();
    for f in frames {
        // The nearest line on each side, whatever their spacing (the height is not known).
        let lines = det.detect(f)?.lines;
        let left = lines.iter().rev().find(|l| l.near.x < 0.0);
        let right = lines.iter().find(|l| l.near.x >= 0.0);
        if let (Some(a), Some(b)) = (left, right) {
            widths.push(b.near.x - a.near.x);
        }
    }
    if !widths.is_empty() {
        camera.pose.height *= LANE_WIDTH_PRIOR_M / median(&mut widths);
    }
    Ok(camera)
}
