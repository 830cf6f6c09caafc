//! PISALA: a low-cost detector of painted floor lines for AGVs (Algorithm 1 of the paper), and
//! the paper's evaluation procedure on a synthetic rig ([`rig`], [`eval`]).
//!
//! # The detector
//! 1. **Background compensation** ([`crate::morphology`]): a dark line on any slowly varying
//!    floor comes out bright on black ([`Polarity::Dark`], the paper's case). A bright line
//!    (white or yellow paint on a darker floor) needs the inverse
//!    ([`crate::morphology`]'s bright-line compensation, [`Polarity::Bright`]); [`Polarity::Either`] runs both and keeps the better-supported
//!    result.
//! 2. **Row scan** ([`crate::line_edges`], a GPU kernel with a bit-exact CPU reference): per
//!    row, rising/falling edge pairs at half the run's peak, 1/16 px, whose separation lies in
//!    the row's window. The window comes from the camera model and the line width in
//!    millimetres: `(1 - width_tolerance) w` to `(1 + width_tolerance) w / cos(max_angle)`,
//!    `w` the line's width in pixels on that row seen square on (a line turned by `psi` on the
//!    floor cuts a row over `w / cos psi`). Rows where `w` is under `min_width_px`, or that
//!    see no floor, are skipped.
//!
//!    **Column scan** (ours, not the paper's; [`LineParams::columns`]): the same scan down
//!    every column, each pair checked against the window of the row at its centre,
//!    `(1 - width_tolerance) t` to `(1 + width_tolerance) t / sin(min_column_angle)`, `t` the
//!    vertical thickness on that row of a line across the view (a line turned by `psi` cuts a
//!    column over `t / sin psi`). A line turned by 60-70° on the floor lies within 12-20° of
//!    the image rows: rows cross it over 3-5 line widths, where stains and the board's
//!    texture join the run, and few rows see it at all; every column crosses it over about
//!    one width. Measured on the grey board of the rig (`vv pisala eval`), every false
//!    positive of the row scan alone was at `|psi| >= 60°`.
//! 3. **RANSAC** (on the row pairs and, separately, on the column pairs, where "left" is the
//!    top edge and "right" the bottom edge) on the left edges, then on the right edges of the
//!    pairs whose left edge is a left inlier (so both edges belong to the same line): two
//!    random rows, the line `rho = x cos phi + y sin phi` through them, orthogonal
//!    distances, inliers under `threshold_px`, adaptive iteration count
//!    `N = log(p) / log(1 - w^2)`, `w` the best inlier fraction so far; reaching
//!    `max_iterations` first, or fewer than `min_inliers` inliers, is a failure. Seeded
//!    (`rand_pcg`), so deterministic.
//! 4. **Orthogonal regression** on the inliers (eq. 1: `phi = atan2(-2 Sxy, Syy - Sxx) / 2`
//!    about the centroid), extremes by projecting the extreme inliers on the line (eq. 2),
//!    and the centre line as the bisector of the left and right lines.
//! 5. **The most significant line**: sequential RANSAC gives up to [`MAX_HYPOTHESES`] lines
//!    a scan and polarity, each checked against the line model (parallel within 8°,
//!    [`SEPARATION`] line widths apart on the floor). A row result counts only when its
//!    line is within `max_angle` of the vehicle's axis on the floor, a column result only
//!    when it is at least `min_column_angle` from it (each scan's window admits nothing else
//!    of a true line), and only when its mean response over its width reaches
//!    `min_contrast`. Of those, the one with the largest *score* wins: its inliers (left +
//!    right, the paper's count) times its *strength*, the summed response of the pairs that
//!    are inliers of both edges and about one line width across the line on the floor.
//!    Our choice, measured: the paper's count alone lets a thin marking line across the
//!    whole frame (more columns than the real line has rows) win 3-8 of 165 clutter frames
//!    of the high rig; the strength alone lets chains of dark stain edges beat a worn,
//!    low-contrast line with twice their inliers (wear, high rig, 2.4 % of frames on one
//!    seed). Their product holds both (`vv pisala eval`, seeds 0, 1 and 11).
//!
//! Edge points are undistorted with the camera's lens model before the fit, so straight floor
//! lines stay straight; lines are reported in the frame's own pixels (distortion put back on
//! the end points) and on the floor (`X cos phi + Y sin phi = rho`, in the camera's ground
//! frame of [`crate::camera`], `rho` in millimetres, `phi` in degrees).
//!
//! Steps 1 and 2 of every frame of a batch run in one submission; only the edge pairs (52
//! bytes a row and a column) come back to the host.

pub mod baseline;
pub mod eval;
pub mod rig;

use crate::camera::Camera;
use crate::line_edges::{decode, DeviceWidthTable, EdgePair, WidthTable, SUBPIXEL};

/// Which scan a result comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Scan {
    /// The row scan (the paper's).
    #[default]
    Rows,
    /// The column scan.
    Columns,
}
use crate::morphology::BackgroundParams;
use crate::stream::{FrameStream, StreamOptions};
use crate::{Context, DeviceImage, Error, Image, Recorder, Result};
use glam::{DVec2, DVec3};
use rand_pcg::rand_core::{RngCore, SeedableRng};
use rand_pcg::Pcg64;

/// Which lines the detector looks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Polarity {
    /// A line darker than the floor (black tape, the paper's case): closing minus image.
    #[default]
    Dark,
    /// A line brighter than the floor (white or yellow paint on grey): image minus opening
    /// (the morphology family's bright-line compensation).
    Bright,
    /// Both; the result with more inliers wins (dark on a tie).
    Either,
}

/// RANSAC parameters (step 3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RansacParams {
    /// Inlier distance to the line, pixels. Default 1.5.
    pub threshold_px: f64,
    /// Probability of never drawing an all-inlier sample, for the adaptive count. Default 0.01.
    pub p: f64,
    /// Iterations after which RANSAC gives up (a failure). Default 1000.
    pub max_iterations: u32,
    /// Fewest inliers a line needs. Default 8.
    pub min_inliers: usize,
    /// Seed of the sampling. Default 0.
    pub seed: u64,
}

impl Default for RansacParams {
    fn default() -> Self {
        RansacParams {
            threshold_px: 1.5,
            p: 0.01,
            max_iterations: 1000,
            min_inliers: 8,
            seed: 0,
        }
    }
}

/// Parameters of [`LineDetector`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineParams {
    /// Width of the painted line, millimetres (> 0). Default 25.
    pub line_width_mm: f64,
    /// Relative tolerance on the expected width, in [0, 1). Default 0.45.
    pub width_tolerance: f64,
    /// Largest angle between the line and the vehicle's axis on the floor that the row
    /// scan's width window admits, degrees in [0, 85]. Default 60 (72 without the column
    /// scan, which then has to reach the steep lines alone).
    pub max_angle_deg: f64,
    /// Also scan the columns (see the module docs). Default true.
    pub columns: bool,
    /// Smallest angle between the line and the vehicle's axis on the floor that the column
    /// scan's window admits, degrees in [5, 90]. Default 30.
    pub min_column_angle_deg: f64,
    /// Rows where the line is narrower than this are not scanned, pixels. Default 1.5.
    pub min_width_px: f64,
    /// Response (grey levels after compensation) a line pixel must exceed. Default 10.
    pub floor: u8,
    /// Mean response a line needs over its width (the inlier pairs' summed run responses
    /// over their summed half-peak widths), grey levels >= 0. Default 14. On blank,
    /// defocused frames of the Pi car the column scan otherwise fitted soft shading (mean
    /// 11-12, 11 inliers); real tape gives 120-175, the worn lines of the wear suite keep
    /// every TP at 14 (seeds 0, 21, 33) and lose some from 16.
    pub min_contrast: f64,
    /// Dark, bright or either polarity. Default dark.
    pub polarity: Polarity,
    /// Background compensation; `None` derives `n_large` from the widest accepted run
    /// (`n_small` 1, `repeat` 2).
    pub background: Option<BackgroundParams>,
    /// RANSAC.
    pub ransac: RansacParams,
}

impl Default for LineParams {
    fn default() -> Self {
        LineParams {
            line_width_mm: 25.0,
            width_tolerance: 0.45,
            max_angle_deg: 60.0,
            columns: true,
            min_column_angle_deg: 30.0,
            min_width_px: 1.5,
            floor: 10,
            min_contrast: 14.0,
            polarity: Polarity::Dark,
            background: None,
            ransac: RansacParams::default(),
        }
    }
}

impl LineParams {
    /// Checks every parameter.
    pub fn validate(&self) -> Result<()> {
        let f = |arg: &'static str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(Error::invalid(arg, format!("{v} is not finite")))
            }
        };
        f("line_width_mm", self.line_width_mm)?;
        f("width_tolerance", self.width_tolerance)?;
        f("max_angle_deg", self.max_angle_deg)?;
        f("min_column_angle_deg", self.min_column_angle_deg)?;
        f("min_contrast", self.min_contrast)?;
        if self.min_contrast < 0.0 {
            return Err(Error::invalid("min_contrast", "must be >= 0 grey levels"));
        }
        f("min_width_px", self.min_width_px)?;
        f("threshold_px", self.ransac.threshold_px)?;
        f("p", self.ransac.p)?;
        if self.line_width_mm <= 0.0 {
            return Err(Error::invalid("line_width_mm", "must be > 0 mm"));
        }
        if !(0.0..1.0).contains(&self.width_tolerance) {
            return Err(Error::invalid("width_tolerance", "must be in [0, 1)"));
        }
        if !(0.0..=85.0).contains(&self.max_angle_deg) {
            return Err(Error::invalid(
                "max_angle_deg",
                "must be in [0, 85] degrees",
            ));
        }
        if !(5.0..=90.0).contains(&self.min_column_angle_deg) {
            return Err(Error::invalid(
                "min_column_angle_deg",
                "must be in [5, 90] degrees",
            ));
        }
        if self.min_width_px < 0.0 {
            return Err(Error::invalid("min_width_px", "must be >= 0 px"));
        }
        let r = &self.ransac;
        if r.threshold_px <= 0.0 {
            return Err(Error::invalid("threshold_px", "must be > 0 px"));
        }
        if !(r.p > 0.0 && r.p < 1.0) {
            return Err(Error::invalid("p", "must be in (0, 1)"));
        }
        if r.max_iterations == 0 {
            return Err(Error::invalid("max_iterations", "must be >= 1"));
        }
        if r.min_inliers < 2 {
            return Err(Error::invalid("min_inliers", "must be >= 2"));
        }
        if let Some(b) = &self.background {
            if b.n_large == 0 || b.repeat == 0 {
                return Err(Error::invalid(
                    "background",
                    "n_large and repeat must be >= 1 to compensate the background",
                ));
            }
        }
        Ok(())
    }
}

/// A detected line: in the frame's pixels and on the floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line {
    /// First end point (the one nearer the top of the frame), pixels.
    pub x1: f64,
    /// First end point, pixels.
    pub y1: f64,
    /// Second end point (nearer the bottom), pixels.
    pub x2: f64,
    /// Second end point, pixels.
    pub y2: f64,
    /// The floor line `X cos phi + Y sin phi = rho`: distance from the ground origin, mm (>= 0).
    pub rho_mm: f64,
    /// Angle of the floor line's normal from the X axis, degrees in (-180, 180].
    pub phi_deg: f64,
    /// The image line `a u + b v + c = 0` (`a² + b² = 1`) in undistorted pixels.
    pub image_line: [f64; 3],
}

/// How a detection ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Status {
    /// Left, right and centre lines found.
    Detected,
    /// Too few edge pairs for RANSAC (an empty, all-white or all-black frame).
    TooFewPoints,
    /// RANSAC found no consistent line within its iterations.
    RansacFailed,
}

impl Status {
    /// `"detected"`, `"too few points"`, `"ransac failed"`.
    pub fn as_str(&self) -> &'static str {
        match self {
            Status::Detected => "detected",
            Status::TooFewPoints => "too few points",
            Status::RansacFailed => "ransac failed",
        }
    }
}

/// The result of one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct LineDetection {
    /// The left edge line.
    pub left: Option<Line>,
    /// The right edge line.
    pub right: Option<Line>,
    /// The centre line (only with both edges).
    pub centre: Option<Line>,
    /// Inliers of the left and right fits.
    pub inliers: [usize; 2],
    /// Summed response (grey levels x pixels) of the pairs that are inliers of both fits.
    pub strength: u64,
    /// How it ended.
    pub status: Status,
    /// The polarity of the result ([`Polarity::Dark`] or [`Polarity::Bright`]).
    pub polarity: Polarity,
    /// The scan of the result. With [`Scan::Columns`], `left` is the edge nearer the top of
    /// the frame and `right` the one nearer the bottom.
    pub scan: Scan,
    /// Edge pairs the row and column scans found (all polarities tried).
    pub pairs: usize,
}

/// The scan output of one frame: edge pairs for each polarity and scan tried.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Candidates {
    /// Row pairs of the dark-line compensation.
    pub dark: Option<Vec<EdgePair>>,
    /// Row pairs of the bright-line compensation.
    pub bright: Option<Vec<EdgePair>>,
    /// Column pairs of the dark-line compensation (`y` is the column).
    pub dark_columns: Option<Vec<EdgePair>>,
    /// Column pairs of the bright-line compensation.
    pub bright_columns: Option<Vec<EdgePair>>,
}

/// The raw scans of one frame recorded on the device (see [`LineDetector::record`]).
#[derive(Debug, Clone, Default)]
pub struct DeviceScans {
    /// Row scan of the dark-line compensation.
    pub dark: Option<DeviceImage>,
    /// Row scan of the bright-line compensation.
    pub bright: Option<DeviceImage>,
    /// Column scan of the dark-line compensation.
    pub dark_columns: Option<DeviceImage>,
    /// Column scan of the bright-line compensation.
    pub bright_columns: Option<DeviceImage>,
}

/// The PISALA floor-line detector for one camera (see the module docs).
pub struct LineDetector<'c> {
    ctx: &'c Context,
    camera: Camera,
    params: LineParams,
    background: BackgroundParams,
    table: DeviceWidthTable,
    column_table: Option<DeviceWidthTable>,
}

/// The width window table of `camera` for `params` (see the module docs), 1/16 px.
pub fn width_table(camera: &Camera, params: &LineParams) -> Result<WidthTable> {
    // The column of the principal point, kept one pixel inside the image; the floor step
    // of one pixel along the row.
    let stretch = 1.0 / params.max_angle_deg.to_radians().cos();
    window_table(camera, params, stretch, (0.5, 1.5), |u, v| {
        (DVec2::new(u - 0.5, v), DVec2::new(u + 0.5, v))
    })
}

/// The column scan's window table of `camera` for `params` (see the module docs), 1/16 px a
/// row: the vertical thickness of a line across the view crossing that row, at the
/// principal point's column.
pub fn column_width_table(camera: &Camera, params: &LineParams) -> Result<WidthTable> {
    let stretch = 1.0 / params.min_column_angle_deg.to_radians().sin();
    window_table(camera, params, stretch, (0.0, 1.0), |u, v| {
        (DVec2::new(u, v - 0.5), DVec2::new(u, v + 0.5))
    })
}

/// One window a row: the line's width in pixels over the floor distance between the two
/// pixels `step(u, v)` gives (at the principal point's column `u`, kept `inset` inside the
/// image), `(1 - tol) w` to `(1 + tol) w stretch`; rows where `w` is under `min_width_px`
/// or that see no floor are disabled.
fn window_table(
    camera: &Camera,
    params: &LineParams,
    stretch: f64,
    inset: (f64, f64),
    step: impl Fn(f64, f64) -> (DVec2, DVec2),
) -> Result<WidthTable> {
    camera.validate()?;
    camera.check_ground_visible()?;
    params.validate()?;
    let w = camera.width as f64;
    let u = if w >= 2.0 {
        camera.intrinsics.cx.clamp(inset.0, w - inset.1)
    } else {
        0.0
    };
    let q = SUBPIXEL as f64;
    let rows = (0..camera.height)
        .map(|y| {
            let (pa, pb) = step(u, y as f64);
            match (camera.pixel_to_ground(pa), camera.pixel_to_ground(pb)) {
                (Some(a), Some(b)) => {
                    let m_per_px = (a - b).length();
                    let w = params.line_width_mm / 1000.0 / m_per_px;
                    if !w.is_finite() || w < params.min_width_px {
                        return (1, 0);
                    }
                    let lo = (1.0 - params.width_tolerance) * w * q;
                    let hi = (1.0 + params.width_tolerance) * w * stretch * q;
                    (
                        lo.floor() as u32,
                        hi.ceil().min(u32::MAX as f64 / 2.0) as u32,
                    )
                }
                _ => (1, 0),
            }
        })
        .collect();
    Ok(WidthTable { rows })
}

/// Refuses a frame of another size than the camera's.
pub(crate) fn check_frame(camera: &Camera, frame: &Image<u8>) -> Result<()> {
    if frame.dimensions() != (camera.width, camera.height) {
        return Err(Error::invalid(
            "frame",
            format!(
                "{}x{} frame for a {}x{} camera",
                frame.width(),
                frame.height(),
                camera.width,
                camera.height
            ),
        ));
    }
    Ok(())
}

/// The widest accepted run of a table, 1/16 px (`None` when every row is disabled).
fn widest(t: &WidthTable) -> Option<u32> {
    t.rows.iter().filter(|r| r.0 <= r.1).map(|r| r.1).max()
}

impl<'c> LineDetector<'c> {
    /// A detector for frames of `camera` on `ctx`: validates everything, builds the width
    /// table and uploads it once.
    pub fn new(ctx: &'c Context, camera: &Camera, params: LineParams) -> Result<Self> {
        let table = width_table(camera, &params)?;
        let columns = if params.columns {
            Some(column_width_table(camera, &params)?)
        } else {
            None
        };
        let widest = widest(&table)
            .ok_or_else(|| Error::invalid("camera", "no image row sees the line wide enough"))?
            .max(columns.as_ref().and_then(widest).unwrap_or(0));
        let background = params.background.unwrap_or_else(|| {
            // Fills dark runs up to 2 n repeat - 1 px wide: cover the widest accepted run.
            let widest_px = widest.div_ceil(SUBPIXEL) + 2;
            BackgroundParams {
                n_small: 1,
                n_large: widest_px.div_ceil(4).max(2),
                repeat: 2,
            }
        });
        // The tables go to the device once, for every frame.
        let mut rec = ctx.recorder();
        let table = rec.upload_width_table(&table)?;
        let column_table = columns.map(|t| rec.upload_width_table(&t)).transpose()?;
        rec.submit()?;
        Ok(LineDetector {
            ctx,
            camera: *camera,
            params,
            background,
            table,
            column_table,
        })
    }

    /// The camera the detector was calibrated with.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The parameters.
    pub fn params(&self) -> &LineParams {
        &self.params
    }

    /// The background compensation in use.
    pub fn background(&self) -> &BackgroundParams {
        &self.background
    }

    /// The row scan's width windows, 1/16 px a row.
    pub fn width_table(&self) -> &WidthTable {
        self.table.table()
    }

    /// The column scan's windows, 1/16 px a row (`None` without the column scan).
    pub fn column_width_table(&self) -> Option<&WidthTable> {
        self.column_table.as_ref().map(|t| t.table())
    }

    fn check_frame(&self, frame: &Image<u8>) -> Result<()> {
        check_frame(&self.camera, frame)
    }

    /// Records steps 1 and 2 for a frame already on the device; returns the raw scans for
    /// the polarities and scans in use.
    pub fn record(&self, rec: &mut Recorder<'_>, frame: &DeviceImage) -> Result<DeviceScans> {
        let p = &self.params;
        let b = &self.background;
        let mut out = DeviceScans::default();
        if matches!(p.polarity, Polarity::Dark | Polarity::Either) {
            let c = rec.background_compensation(frame, b)?;
            out.dark = Some(rec.line_edges(&c, &self.table, p.floor)?);
            if let Some(t) = &self.column_table {
                out.dark_columns = Some(rec.line_edges_columns(&c, t, p.floor)?);
            }
        }
        if matches!(p.polarity, Polarity::Bright | Polarity::Either) {
            let c = rec.bright_line_compensation(frame, b)?;
            out.bright = Some(rec.line_edges(&c, &self.table, p.floor)?);
            if let Some(t) = &self.column_table {
                out.bright_columns = Some(rec.line_edges_columns(&c, t, p.floor)?);
            }
        }
        Ok(out)
    }

    /// Steps 1 and 2 of every frame in one submission (the kernel part).
    pub fn scan(&self, frames: &[&Image<u8>]) -> Result<Vec<Candidates>> {
        self.scan_submit(frames)?.wait()
    }

    /// [`LineDetector::scan`] without waiting: the kernels are submitted, the readbacks
    /// pending (on the CPU reference they have already run).
    pub fn scan_submit(&self, frames: &[&Image<u8>]) -> Result<PendingScan> {
        for f in frames {
            self.check_frame(f)?;
        }
        let mut rec = self.ctx.recorder();
        let mut pending = Vec::with_capacity(frames.len());
        for f in frames {
            let d = rec.upload(*f)?;
            let s = self.record(&mut rec, &d)?;
            let mut read = |x: Option<DeviceImage>| x.map(|x| rec.readback::<u32>(&x)).transpose();
            let p = [
                read(s.dark)?,
                read(s.bright)?,
                read(s.dark_columns)?,
                read(s.bright_columns)?,
            ];
            pending.push(p);
        }
        rec.submit()?;
        Ok(PendingScan { pending })
    }

    /// Streams `frames` (any iterator; see [`crate::stream`]): one detection a frame, in
    /// order, in bounded batches, the next batch's kernels running while the previous
    /// batch's host steps (3 to 5) run on the context's threads.
    pub fn stream<'s>(
        &'s self,
        frames: impl IntoIterator<Item = Result<Image<u8>>> + 's,
        opts: StreamOptions,
    ) -> FrameStream<'s, u8, PendingScan, LineDetection> {
        let (w, h) = (self.camera.width as usize, self.camera.height as usize);
        match crate::stream::batch_of(self.ctx, opts, w * h) {
            Ok(batch) => FrameStream::new(
                frames.into_iter(),
                batch,
                move |f: &[&Image<u8>]| self.scan_submit(f),
                move |p: PendingScan| Ok(self.finish(p)?.into_iter().map(Ok).collect()),
            ),
            Err(e) => FrameStream::failed(e),
        }
    }

    /// Waits for a [`PendingScan`] and runs steps 3 to 5 of its frames on the context's
    /// threads.
    pub fn finish(&self, pending: PendingScan) -> Result<Vec<LineDetection>> {
        let cands = pending.wait()?;
        Ok(self.fit_all(&cands))
    }

    /// Steps 3 to 5 (the host part) on one frame's candidates.
    pub fn fit(&self, c: &Candidates) -> LineDetection {
        let sets = [
            (Polarity::Dark, Scan::Rows, &c.dark),
            (Polarity::Bright, Scan::Rows, &c.bright),
            (Polarity::Dark, Scan::Columns, &c.dark_columns),
            (Polarity::Bright, Scan::Columns, &c.bright_columns),
        ];
        let pairs = sets
            .iter()
            .map(|(_, _, s)| s.as_ref().map_or(0, |v| v.len()))
            .sum();
        let jobs: Vec<(Polarity, Scan, &Vec<EdgePair>)> = sets
            .iter()
            .filter_map(|&(p, s, v)| v.as_ref().map(|v| (p, s, v)))
            .collect();
        let mut best: Option<LineDetection> = None;
        for &(pol, scan, set) in &jobs {
            // Later scans only look for lines that could beat the best so far.
            let beat = best.as_ref().map_or(0, |b| rank(b).1);
            let d = self.fit_set(pol, scan, set, beat);
            let better = match &best {
                None => true,
                Some(b) => rank(&d) > rank(b),
            };
            if better {
                best = Some(d);
            }
        }
        let mut d = best.expect("at least one polarity");
        d.pairs = pairs;
        d
    }

    /// Steps 3 and 4 on one polarity and scan, with the angle-range check of step 5.
    fn fit_set(&self, pol: Polarity, scan: Scan, set: &[EdgePair], beat: u128) -> LineDetection {
        let mut d = fit_pairs(
            &self.camera,
            &self.params.ransac,
            self.params.line_width_mm,
            self.params.min_contrast,
            set,
            scan,
            beat,
        );
        d.polarity = pol;
        d.scan = scan;
        if d.status == Status::Detected && !self.in_range(&d) {
            d = LineDetection {
                left: None,
                right: None,
                centre: None,
                inliers: [0, 0],
                strength: 0,
                status: Status::RansacFailed,
                ..d
            };
        }
        d
    }

    /// Whether a result's centre line lies in the angle range of the scan it came from.
    fn in_range(&self, d: &LineDetection) -> bool {
        let Some(c) = &d.centre else { return false };
        // The angle between the floor line and the vehicle's axis (Y), 0-90°.
        let mut a = c.phi_deg.rem_euclid(180.0);
        if a > 90.0 {
            a = 180.0 - a;
        }
        match d.scan {
            Scan::Rows => a <= self.params.max_angle_deg,
            Scan::Columns => a >= self.params.min_column_angle_deg,
        }
    }

    /// Detects the line in one frame.
    pub fn detect(&self, frame: &Image<u8>) -> Result<LineDetection> {
        Ok(self.detect_batch(&[frame])?.remove(0))
    }

    /// Detects the line in several frames, their kernels in one submission.
    /// Several frames' host parts run on the context's threads (in order; the result does
    /// not depend on the thread count).
    pub fn detect_batch(&self, frames: &[&Image<u8>]) -> Result<Vec<LineDetection>> {
        let cands = self.scan(frames)?;
        Ok(self.fit_all(&cands))
    }

    /// Steps 3 to 5 of several frames on the context's threads (in order).
    fn fit_all(&self, cands: &[Candidates]) -> Vec<LineDetection> {
        if cands.len() < 2 {
            return cands.iter().map(|c| self.fit(c)).collect();
        }
        self.ctx
            .install(|| crate::cpu::par::map_items(cands, 1, |c| self.fit(c)))
    }
}

/// The kernels of [`LineDetector::scan_submit`] in flight: per frame, the pending readbacks
/// of its scans.
pub struct PendingScan {
    pending: Vec<[Option<crate::Readback<u32>>; 4]>,
}

impl PendingScan {
    /// Frames in flight.
    pub fn len(&self) -> usize {
        self.pending.len()
    }

    /// Whether no frame is in flight.
    pub fn is_empty(&self) -> bool {
        self.pending.is_empty()
    }

    /// Waits for the readbacks and decodes every frame's candidates.
    pub fn wait(self) -> Result<Vec<Candidates>> {
        self.pending
            .into_iter()
            .map(|[a, b, c, d]| {
                let get = |r: Option<crate::Readback<u32>>| {
                    r.map(|r| r.wait().and_then(|i| decode(&i))).transpose()
                };
                Ok(Candidates {
                    dark: get(a)?,
                    bright: get(b)?,
                    dark_columns: get(c)?,
                    bright_columns: get(d)?,
                })
            })
            .collect()
    }
}

fn rank(d: &LineDetection) -> (bool, u128) {
    (d.status == Status::Detected, score(d.inliers, d.strength))
}

/// The significance of a line: its inliers (left + right, the paper's count) times its
/// strength (see the module docs).
fn score(inliers: [usize; 2], strength: u64) -> u128 {
    (inliers[0] + inliers[1]) as u128 * strength as u128
}

/// A fitted image line in undistorted pixels: `x cos phi + y sin phi = rho`, and its extremes.
#[derive(Debug, Clone, Copy)]
struct Fit {
    normal: DVec2,
    rho: f64,
    top: DVec2,
    bottom: DVec2,
    inliers: usize,
}

pub(crate) fn undistorted(cam: &Camera, x: f64, y: f64) -> Option<DVec2> {
    let i = &cam.intrinsics;
    if i.distortion.is_none() {
        return Some(DVec2::new(x, y));
    }
    let n = i.to_normalised(DVec2::new(x, y))?;
    Some(DVec2::new(i.fx * n.x + i.cx, i.fy * n.y + i.cy))
}

pub(crate) fn distorted(cam: &Camera, p: DVec2) -> DVec2 {
    let i = &cam.intrinsics;
    if i.distortion.is_none() {
        return p;
    }
    i.to_pixel(DVec2::new((p.x - i.cx) / i.fx, (p.y - i.cy) / i.fy))
}

/// RANSAC + orthogonal regression on points (undistorted px) with their rows; returns the fit
/// and the inlier mask, or the failure.
///
/// `min_count` is the fewest inliers a line needs to matter (0: any): the adaptive count
/// never asks for more iterations than finding such a line needs, `N = log(p) / log(1 -
/// w^2)` with `w = min_count / n` (the paper's stopping rule at the smallest inlier fraction
/// that could change the result), and a line under it is a failure.
fn ransac_fit(
    pts: &[DVec2],
    rows: &[u32],
    p: &RansacParams,
    salt: u64,
    min_count: usize,
) -> std::result::Result<(Fit, Vec<bool>), Status> {
    let n = pts.len();
    let mut distinct = rows.to_vec();
    distinct.dedup();
    if n < p.min_inliers || distinct.len() < 2 {
        return Err(Status::TooFewPoints);
    }
    let mut rng = Pcg64::seed_from_u64(p.seed ^ salt);
    let thr = p.threshold_px;
    let mut best: Option<(usize, DVec2, f64)> = None;
    let needed_for = |count: usize| {
        let w = count.max(min_count) as f64 / n as f64;
        if w >= 1.0 {
            0.0
        } else {
            (p.p.ln() / (1.0 - w * w).ln()).ceil()
        }
    };
    let mut needed = if min_count > 0 {
        needed_for(0).min(p.max_iterations as f64)
    } else {
        p.max_iterations as f64
    };
    let mut it = 0u32;
    while (it as f64) < needed && it < p.max_iterations {
        it += 1;
        let i = (rng.next_u64() % n as u64) as usize;
        let j = (rng.next_u64() % n as u64) as usize;
        if rows[i] == rows[j] {
            continue;
        }
        let d = pts[j] - pts[i];
        let normal = DVec2::new(-d.y, d.x) / d.length();
        let rho = normal.dot(pts[i]);
        let count = pts
            .iter()
            .filter(|q| (normal.dot(**q) - rho).abs() <= thr)
            .count();
        if best.is_none_or(|b| count > b.0) {
            best = Some((count, normal, rho));
            needed = needed_for(count);
        }
    }
    let Some((count, normal, rho)) = best else {
        return Err(Status::RansacFailed);
    };
    if (it as f64) < needed || count < p.min_inliers.max(min_count) {
        return Err(Status::RansacFailed);
    }
    let mask: Vec<bool> = pts
        .iter()
        .map(|q| (normal.dot(*q) - rho).abs() <= thr)
        .collect();
    let fit = regression(pts, &mask).ok_or(Status::RansacFailed)?;
    Ok((fit, mask))
}

/// Orthogonal regression (the paper's eq. 1) and extremes (eq. 2) over the masked points.
fn regression(pts: &[DVec2], mask: &[bool]) -> Option<Fit> {
    let sel: Vec<DVec2> = pts
        .iter()
        .zip(mask)
        .filter(|(_, &m)| m)
        .map(|(p, _)| *p)
        .collect();
    if sel.len() < 2 {
        return None;
    }
    let m = sel.iter().copied().sum::<DVec2>() / sel.len() as f64;
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for p in &sel {
        let d = *p - m;
        sxx += d.x * d.x;
        syy += d.y * d.y;
        sxy += d.x * d.y;
    }
    let phi = 0.5 * (-2.0 * sxy).atan2(syy - sxx);
    let normal = DVec2::new(phi.cos(), phi.sin());
    let rho = normal.dot(m);
    // The extreme inliers along the line (eq. 2), the one nearer the top of the frame first.
    let dir = DVec2::new(-normal.y, normal.x);
    let along = |p: &&DVec2| dir.dot(**p);
    let first = sel.iter().min_by(|a, b| along(a).total_cmp(&along(b)))?;
    let last = sel.iter().max_by(|a, b| along(a).total_cmp(&along(b)))?;
    let project = |p: DVec2| p - (normal.dot(p) - rho) * normal;
    let (a, b) = (project(*first), project(*last));
    let (top, bottom) = if a.y <= b.y { (a, b) } else { (b, a) };
    Some(Fit {
        normal,
        rho,
        top,
        bottom,
        inliers: sel.len(),
    })
}

pub(crate) fn to_line(cam: &Camera, normal: DVec2, rho: f64, top: DVec2, bottom: DVec2) -> Line {
    let l = DVec3::new(normal.x, normal.y, -rho);
    let (rho_mm, phi_deg) = cam
        .image_line_to_ground(l)
        .map(|(r, p)| (r * 1000.0, p.to_degrees()))
        .unwrap_or((f64::NAN, f64::NAN));
    let a = distorted(cam, top);
    let b = distorted(cam, bottom);
    Line {
        x1: a.x,
        y1: a.y,
        x2: b.x,
        y2: b.y,
        rho_mm,
        phi_deg,
        image_line: [l.x, l.y, l.z],
    }
}

/// Line hypotheses tried a polarity (sequential RANSAC: each removes its left inliers).
pub const MAX_HYPOTHESES: usize = 3;

/// One validated hypothesis: the lines and their inliers.
struct Hypothesis {
    left: Line,
    right: Line,
    centre: Line,
    inliers: [usize; 2],
    strength: u64,
}

/// Checks the line model on the floor: the two edges parallel (within 8°) and about one line
/// width apart ([`SEPARATION`]).
fn check_model(width_mm: f64, l: &Line, r: &Line, c: &Line) -> bool {
    let (el, er) = (l.rho_mm, r.rho_mm);
    if !(el.is_finite() && er.is_finite() && c.rho_mm.is_finite()) {
        return false;
    }
    let d = (l.phi_deg - r.phi_deg).to_radians();
    let mut a = (l.phi_deg - r.phi_deg).rem_euclid(180.0);
    if a > 90.0 {
        a = 180.0 - a;
    }
    let sep = if d.cos() >= 0.0 {
        (el - er).abs()
    } else {
        (el + er).abs()
    };
    a <= 8.0 && (SEPARATION.0 * width_mm..=SEPARATION.1 * width_mm).contains(&sep)
}

/// Steps 3 and 4 on one polarity's pairs: up to [`MAX_HYPOTHESES`] lines by sequential
/// RANSAC, each checked against the line model (parallel edges a line width apart on the
/// floor); the most significant — the most inliers — wins.
fn fit_pairs(
    cam: &Camera,
    p: &RansacParams,
    width_mm: f64,
    min_contrast: f64,
    pairs: &[EdgePair],
    scan: Scan,
    beat: u128,
) -> LineDetection {
    let mut out = LineDetection {
        left: None,
        right: None,
        centre: None,
        inliers: [0, 0],
        strength: 0,
        status: Status::TooFewPoints,
        polarity: Polarity::Dark,
        scan,
        pairs: pairs.len(),
    };
    let pts: Vec<(DVec2, DVec2, u32, u32)> = pairs
        .iter()
        .filter_map(|e| {
            let line = e.y as f64;
            let at = |pos: f64| match scan {
                Scan::Rows => undistorted(cam, pos, line),
                Scan::Columns => undistorted(cam, line, pos),
            };
            Some((at(e.left_px())?, at(e.right_px())?, e.y, e.strength))
        })
        .collect();
    let mut remaining: Vec<usize> = (0..pts.len()).collect();
    let mut best: Option<Hypothesis> = None;
    // Undistorted pixels to the ground (metres).
    let hinv = cam.ground_homography().inverse();
    for attempt in 0..MAX_HYPOTHESES {
        // The fewest left inliers a hypothesis needs to beat the best so far (of this scan or
        // of the scans fitted before it): with `c` left inliers it has at most `c` right
        // inliers and at most the `c` strongest remaining pairs, a score of at most `2 c P(c)`.
        let to_beat = best
            .as_ref()
            .map_or(beat, |b| beat.max(score(b.inliers, b.strength)));
        let mut strengths: Vec<u64> = remaining.iter().map(|&i| pts[i].3 as u64).collect();
        strengths.sort_unstable_by(|a, b| b.cmp(a));
        let mut prefix = 0u64;
        let min_count = strengths.iter().enumerate().find_map(|(k, &st)| {
            prefix += st;
            (score([k + 1, k + 1], prefix) > to_beat).then_some(k + 1)
        });
        let Some(min_count) = min_count else {
            // No hypothesis among the remaining pairs can win (or there are none).
            if attempt == 0 {
                out.status = if to_beat == 0 {
                    Status::TooFewPoints
                } else {
                    Status::RansacFailed
                };
            }
            break;
        };
        let salt = attempt as u64 * 0x1000_0001;
        let rows: Vec<u32> = remaining.iter().map(|&i| pts[i].2).collect();
        let left: Vec<DVec2> = remaining.iter().map(|&i| pts[i].0).collect();
        let (lf, lmask) = match ransac_fit(&left, &rows, p, 0x4c45_4654 ^ salt, min_count) {
            Ok(v) => v,
            Err(s) => {
                if attempt == 0 {
                    out.status = s;
                }
                break;
            }
        };
        let sel: Vec<usize> = (0..remaining.len()).filter(|&k| lmask[k]).collect();
        let right: Vec<DVec2> = sel.iter().map(|&k| pts[remaining[k]].1).collect();
        let rrows: Vec<u32> = sel.iter().map(|&k| rows[k]).collect();
        let fitted = ransac_fit(&right, &rrows, p, 0x5249_4748 ^ salt, 0)
            .ok()
            .and_then(|(rf, rmask)| centre_of(&lf, &rf).map(|c| (rf, rmask, c)));
        if let Some((rf, rmask, (normal, rho, top, bottom))) = fitted {
            let left = to_line(cam, lf.normal, lf.rho, lf.top, lf.bottom);
            let right = to_line(cam, rf.normal, rf.rho, rf.top, rf.bottom);
            let centre = to_line(cam, normal, rho, top, bottom);
            if check_model(width_mm, &left, &right, &centre) {
                // Only pairs about one line width across the line on the floor count (the
                // rim of a blotch wider than the line is as wide as the compensation fills,
                // not as the line).
                let normal_f = {
                    let a = centre.phi_deg.to_radians();
                    DVec2::new(a.cos(), a.sin())
                };
                let (lo, hi) = (
                    SEPARATION.0 * width_mm / 1000.0,
                    SEPARATION.1 * width_mm / 1000.0,
                );
                let to_ground = |q: DVec2| {
                    let g = hinv * DVec3::new(q.x, q.y, 1.0);
                    (g.z.abs() > 1e-12).then(|| DVec2::new(g.x / g.z, g.y / g.z))
                };
                let strength: u64 = sel
                    .iter()
                    .zip(&rmask)
                    .filter(|(_, &m)| m)
                    .map(|(&k, _)| &pts[remaining[k]])
                    .filter(|q| match (to_ground(q.0), to_ground(q.1)) {
                        (Some(a), Some(b)) => (lo..=hi).contains(&normal_f.dot(b - a).abs()),
                        _ => false,
                    })
                    .map(|q| q.3 as u64)
                    .sum();
                let this = score([lf.inliers, rf.inliers], strength);
                let (mut sum, mut width) = (0f64, 0f64);
                for (&k, _) in sel.iter().zip(&rmask).filter(|(_, &m)| m) {
                    let q = &pts[remaining[k]];
                    sum += q.3 as f64;
                    width += (q.1 - q.0).length();
                }
                let contrast = sum / width.max(1e-9);
                if contrast >= min_contrast
                    && best
                        .as_ref()
                        .is_none_or(|b| this > score(b.inliers, b.strength))
                {
                    best = Some(Hypothesis {
                        left,
                        right,
                        centre,
                        inliers: [lf.inliers, rf.inliers],
                        strength,
                    });
                }
            }
        }
        remaining = (0..remaining.len())
            .filter(|&k| !lmask[k])
            .map(|k| remaining[k])
            .collect();
        out.status = Status::RansacFailed;
    }
    if let Some(h) = best {
        out.left = Some(h.left);
        out.right = Some(h.right);
        out.centre = Some(h.centre);
        out.inliers = h.inliers;
        out.strength = h.strength;
        out.status = Status::Detected;
    }
    out
}

/// The bisector of two fitted edges (normals turned the same way) and its extremes.
fn centre_of(lf: &Fit, rf: &Fit) -> Option<(DVec2, f64, DVec2, DVec2)> {
    let (mut nr, mut rr) = (rf.normal, rf.rho);
    if nr.dot(lf.normal) < 0.0 {
        nr = -nr;
        rr = -rr;
    }
    let s = lf.normal + nr;
    let len = s.length();
    if len < 1e-9 {
        return None;
    }
    let normal = s / len;
    let rho = (lf.rho + rr) / len;
    let project = |q: DVec2| q - (normal.dot(q) - rho) * normal;
    Some((
        normal,
        rho,
        project((lf.top + rf.top) / 2.0),
        project((lf.bottom + rf.bottom) / 2.0),
    ))
}

/// Draws a detection over a grey frame (RGB): left edge red, right edge blue, centre green.
pub fn draw(frame: &Image<u8>, d: &LineDetection) -> Result<Image<[u8; 3]>> {
    let mut out = Image::from_vec(
        frame.width(),
        frame.height(),
        frame.as_slice().iter().map(|&v| [v, v, v]).collect(),
    )?;
    for (line, colour) in [
        (&d.left, [230u8, 40, 40]),
        (&d.right, [40, 90, 240]),
        (&d.centre, [40, 220, 40]),
    ] {
        if let Some(l) = line {
            let end = |x: f64, y: f64| (x.round() as i64, y.round() as i64);
            out.draw_line(end(l.x1, l.y1), end(l.x2, l.y2), colour);
        }
    }
    Ok(out)
}
/// The edges' separation on the floor a line needs, in line widths. Measured on the rig:
/// the 12 mm marking lines of the clutter suite, blurred, come out at 0.55-0.75 of a 25-30 mm
/// line, so the lower bound is 0.75 (it was 0.5); motion blur of 1-4 px (the cell suite)
/// widens a 5 px line's half-peak separation up to about 1.7 times, so the upper bound stays
/// at 2. The calibration sweep (pitch errors up to 10°) gives the same TP as with 0.5-2.0.
pub const SEPARATION: (f64, f64) = (0.75, 2.0);
