//! The one registry of benchmark cases, shared by the criterion benches (`benches/*.rs`) and
//! `vv bench`, and the timing loop `vv bench` uses.
//!
//! Kernel time is measured from recording to the end of the GPU's work (record, submit,
//! wait), input already on the device and output left there; upload and download are timed
//! separately. Every case runs on a seeded synthetic floor-line frame of the stated size.

use crate::morphology::{BackgroundParams, Extremum, MorphOp, StructuringElement};
use crate::{Context, DeviceImage, Image, Recorder, Result};
use std::time::{Duration, Instant};

#[cfg(feature = "peers")]
#[path = "peers.rs"]
pub mod peers;

pub mod dispatch;
pub mod soak;

/// The frame sizes every family is measured at: QCIF (PISALA's 176x144), VGA, 720p, 1080p.
pub const SIZES: [(u32, u32); 4] = [(176, 144), (640, 480), (1280, 720), (1920, 1080)];

/// What a case runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Op {
    /// A morphology operation with a structuring element and iterations.
    Morph(MorphOp, StructuringElement, u32),
    /// PISALA's cross filter at distance n.
    Cross(Extremum, u32),
    /// PISALA background compensation with default parameters.
    Background,
    /// Gaussian blur, `ksize` taps, sigma from the size.
    Blur(u32),
    /// One pyramid level down.
    PyrDown,
    /// Sobel `dx`, `dy` (3x3, reflect-101).
    Sobel(u32, u32),
    /// Canny with L1 magnitude, thresholds `low`, `high`.
    Canny(f64, f64),
    /// Gaussian blur `ksize` then Canny `low`, `high` (L1).
    BlurCanny(u32, f64, f64),
    /// RGB to grey.
    Gray,
    /// RGB to HSV.
    Hsv,
    /// RGB to HSV then `inRange` (the MAV colour filter).
    HsvInRange([u8; 3], [u8; 3]),
    /// IVVI red enhancement, default parameters.
    Red,
    /// IVVI achromatic mask, threshold 30.
    Achromatic,
    /// A grey look-up table: an exposure gain of 1.1 (`lut_gray`).
    Lut,
    /// Bird's-eye view of the bench camera's ground region, `(width, height)` of the output.
    Birdseye(u32, u32),
    /// Hough voting (rho 1 px, theta 1°) over the Canny edges of the frame; with a fraction,
    /// the probabilistic subset.
    HoughVote(Option<f64>),
    /// Squared Euclidean distance transform of the frame's Canny edges.
    Distance,
    /// Symmetry accumulator of vertical edges, pair distances 10 < d < 110 (Dmax - Dmin = 100).
    Symmetry,
    /// PISALA's row scan of the background-compensated frame (widths 2 to 40 px accepted).
    LineEdges,
    /// Lane marks of the frame (read as a bird's-eye view): Sobel x, then bands of 2-8 px
    /// between borders of |gx| >= 120.
    LaneMarks,
    /// The corner response (Sobel 3x3, block 3) with this measure; the selection is not
    /// included (it ends on the host).
    Corners(crate::corners::Measure),
    /// The snakes' field of the frame (Sobel, vertical edges |gx| > 60, their distance
    /// transform), then 32 contours of 40 points on a grid across it, all 100 iterations
    /// (no early stop), in one dispatch.
    Snakes,
}

impl Op {
    /// True when the case takes an RGB frame.
    pub fn needs_rgb(&self) -> bool {
        matches!(
            self,
            Op::Gray | Op::Hsv | Op::HsvInRange(..) | Op::Red | Op::Achromatic
        )
    }
}

/// One benchmark case: a kernel call at one frame size.
#[derive(Debug, Clone, PartialEq)]
pub struct Case {
    /// Kernel family (`morphology`, ...).
    pub family: &'static str,
    /// Short name, e.g. `erode rect 3x3`.
    pub name: &'static str,
    /// Frame width in pixels.
    pub width: u32,
    /// Frame height in pixels.
    pub height: u32,
    /// The call.
    pub op: Op,
}

type CaseList = &'static [(&'static str, Op)];

const MORPHOLOGY: CaseList = &[
    (
        "erode rect 3x3",
        Op::Morph(MorphOp::Erode, StructuringElement::rect(3, 3), 1),
    ),
    (
        "erode cross 3x3",
        Op::Morph(MorphOp::Erode, StructuringElement::cross(3, 3), 1),
    ),
    (
        "erode rect 21x21",
        Op::Morph(MorphOp::Erode, StructuringElement::rect(21, 21), 1),
    ),
    (
        "dilate cross 21x21",
        Op::Morph(MorphOp::Dilate, StructuringElement::cross(21, 21), 1),
    ),
    (
        "open rect 5x5",
        Op::Morph(MorphOp::Open, StructuringElement::rect(5, 5), 1),
    ),
    ("min cross n=10", Op::Cross(Extremum::Min, 10)),
    ("PISALA background compensation", Op::Background),
];

const FILTER: CaseList = &[
    ("gaussian blur 3x3", Op::Blur(3)),
    ("gaussian blur 5x5", Op::Blur(5)),
    ("gaussian blur 7x7", Op::Blur(7)),
    ("pyrDown", Op::PyrDown),
    ("sobel dx", Op::Sobel(1, 0)),
];

const CANNY: CaseList = &[
    ("canny 50/150", Op::Canny(50.0, 150.0)),
    ("blur 5x5 + canny 50/150", Op::BlurCanny(5, 50.0, 150.0)),
];

const REMAP: CaseList = &[
    ("bird's-eye 400x600", Op::Birdseye(400, 600)),
    ("bird's-eye 800x1000", Op::Birdseye(800, 1000)),
];

const HOUGH: CaseList = &[
    ("hough vote (standard)", Op::HoughVote(None)),
    ("hough vote (probabilistic, 25%)", Op::HoughVote(Some(0.25))),
];

const LINE_EDGES: CaseList = &[("row scan (PISALA edge pairs)", Op::LineEdges)];

const LANE_MARKS: CaseList = &[("Sobel x + lane marks (2-8 px)", Op::LaneMarks)];

const DISTANCE: CaseList = &[("distance transform (exact EDT)", Op::Distance)];

const SYMMETRY: CaseList = &[("symmetry accumulator (Dmax - Dmin = 100)", Op::Symmetry)];

const SNAKE: CaseList = &[(
    "field + 32 snakes x 40 points x 100 iterations (3x3)",
    Op::Snakes,
)];

/// The 32 contours of the [`Op::Snakes`] case on a `w` x `h` frame: ellipses of 40 points on
/// an 8 x 4 grid.
pub fn bench_contours(w: u32, h: u32) -> Vec<crate::snake::Contour> {
    let (cw, ch) = (w as i32 / 8, h as i32 / 4);
    (0..32)
        .map(|i| {
            let (cx, cy) = (cw / 2 + (i % 8) * cw, ch / 2 + (i / 8) * ch);
            crate::snake::Contour::ellipse(40, 2 * cx, (cw / 3).max(2), cy - ch / 3, cy + ch / 3)
        })
        .collect()
}

const CORNERS: CaseList = &[
    (
        "corner response (min eigenvalue, block 3)",
        Op::Corners(crate::corners::Measure::MinEigen),
    ),
    (
        "corner response (Harris k = 0.04, block 3)",
        Op::Corners(crate::corners::Measure::Harris { k_q16: 2621 }),
    ),
];

const COLOR: CaseList = &[
    ("rgb to gray", Op::Gray),
    ("rgb to hsv", Op::Hsv),
    (
        "hsv inRange (yellow)",
        Op::HsvInRange([15, 60, 60], [35, 255, 255]),
    ),
    ("red enhancement", Op::Red),
    ("achromatic mask", Op::Achromatic),
    ("grey LUT (gain 1.1)", Op::Lut),
];

/// The kernel families that have cases, with their cases.
pub const FAMILIES: &[(&str, CaseList)] = &[
    ("morphology", MORPHOLOGY),
    ("filter", FILTER),
    ("canny", CANNY),
    ("color", COLOR),
    ("remap", REMAP),
    ("hough", HOUGH),
    ("distance", DISTANCE),
    ("symmetry", SYMMETRY),
    ("line_edges", LINE_EDGES),
    ("lane_marks", LANE_MARKS),
    ("corners", CORNERS),
    ("snake", SNAKE),
];

/// The frame sizes of the remap cases: 640x480 for the 400x600 view, 1280x720 for 800x1000.
fn remap_size(op: &Op) -> Option<(u32, u32)> {
    match op {
        Op::Birdseye(400, _) => Some((640, 480)),
        Op::Birdseye(..) => Some((1280, 720)),
        _ => None,
    }
}

/// The bench camera for a frame of `width` x `height` px: 1.3 m high, pitched down 0.35 rad,
/// a field of view of about 65°, OpenCV's sample lens distortion scaled down.
pub fn bench_camera(width: u32, height: u32) -> crate::camera::Camera {
    use crate::camera::{Camera, Distortion, Intrinsics, Pose};
    let f = 0.78 * width as f64;
    Camera {
        width,
        height,
        intrinsics: Intrinsics {
            fx: f,
            fy: f,
            cx: width as f64 / 2.0,
            cy: height as f64 / 2.0,
            distortion: Distortion {
                k1: -0.1,
                k2: 0.01,
                ..Default::default()
            },
        },
        pose: Pose {
            height: 1.3,
            pitch: 0.35,
            ..Default::default()
        },
    }
}

/// The ground region of a bird's-eye case: `width` x `height` px at 1 cm a pixel, centred on
/// the camera's axis, from 2 m ahead.
pub fn bench_region(width: u32, height: u32) -> crate::remap::BirdseyeRegion {
    let (w, h) = (width as f64 * 0.01, height as f64 * 0.01);
    crate::remap::BirdseyeRegion {
        x_min: -w / 2.0,
        x_max: w / 2.0,
        y_min: 2.0,
        y_max: 2.0 + h,
        m_per_px: 0.01,
    }
}

/// Every case of `family` (all families when `None`) at every size in [`SIZES`].
pub fn cases(family: Option<&str>) -> Vec<Case> {
    let mut v = Vec::new();
    for &(fam, list) in FAMILIES {
        if family.is_some_and(|f| f != fam) {
            continue;
        }
        for &(w, h) in &SIZES {
            for &(name, op) in list {
                // Remap cases run at their own frame size only.
                if remap_size(&op).is_some_and(|s| s != (w, h)) {
                    continue;
                }
                v.push(Case {
                    family: fam,
                    name,
                    width: w,
                    height: h,
                    op,
                });
            }
        }
    }
    v
}

/// A case's input frame.
#[derive(Debug, Clone)]
pub enum Input {
    /// A grey frame.
    Gray(Image<u8>),
    /// An RGB frame.
    Rgb(Image<[u8; 3]>),
}

/// What a case needs besides its input, prepared once (remap tables).
#[derive(Clone, Default)]
pub struct Prepared {
    map: Option<crate::remap::DeviceMap>,
    table: Option<crate::line_edges::DeviceWidthTable>,
}

impl Case {
    /// The host-side table of the case, if it has one (timed separately from the kernel).
    pub fn build_map(&self) -> Result<Option<crate::remap::RemapMap>> {
        match self.op {
            Op::Birdseye(w, h) => {
                let cam = bench_camera(self.width, self.height);
                crate::remap::birdseye_map(&cam, &bench_region(w, h)).map(Some)
            }
            _ => Ok(None),
        }
    }

    /// Builds and uploads what the case needs on `ctx`, once.
    pub fn prepare(&self, ctx: &Context) -> Result<Prepared> {
        let mut rec = ctx.recorder();
        let prepared = Prepared {
            map: match self.build_map()? {
                Some(m) => Some(rec.upload_map(&m)?),
                None => None,
            },
            table: match self.op {
                Op::LineEdges => Some(rec.upload_width_table(
                    &crate::line_edges::WidthTable::uniform(self.height, 32, 640),
                )?),
                _ => None,
            },
        };
        rec.submit()?;
        Ok(prepared)
    }

    /// The case's input: a seeded synthetic floor-line frame of its size (tinted for RGB).
    pub fn input(&self) -> Input {
        let g = vehicle_vision_cpu::synthetic::floor_line_frame(self.width, self.height, 7)
            .expect("bench sizes are valid")
            .image;
        if matches!(self.op, Op::HoughVote(_) | Op::Distance) {
            // Canny edges of the blurred frame (the typical input of a Hough transform).
            let b = vehicle_vision_cpu::filter::gaussian_blur(&g, 5, 0.0).expect("valid");
            return Input::Gray(
                vehicle_vision_cpu::canny::canny(&b, 20.0, 60.0, false).expect("valid"),
            );
        }
        if self.op == Op::LineEdges {
            return Input::Gray(
                vehicle_vision_cpu::morphology::background_compensation(
                    &g,
                    &BackgroundParams::default(),
                )
                .expect("valid"),
            );
        }
        if self.op.needs_rgb() {
            let rgb = g
                .as_slice()
                .iter()
                .map(|&v| [v, v / 2 + 60, 255 - v])
                .collect();
            Input::Rgb(Image::from_vec(self.width, self.height, rgb).expect("same size"))
        } else {
            Input::Gray(g)
        }
    }

    /// Pixels per frame.
    pub fn pixels(&self) -> u64 {
        self.width as u64 * self.height as u64
    }

    /// Uploads the case's input on `rec`.
    pub fn upload(&self, rec: &mut Recorder<'_>, input: &Input) -> Result<DeviceImage> {
        match input {
            Input::Gray(i) => rec.upload(i),
            Input::Rgb(i) => rec.upload(i),
        }
    }

    /// Records the case on `rec` (any backend), with what [`Case::prepare`] made on the same
    /// context.
    pub fn record(
        &self,
        rec: &mut Recorder<'_>,
        img: &DeviceImage,
        prep: &Prepared,
    ) -> Result<DeviceImage> {
        match self.op {
            Op::Morph(op, se, k) => rec.morphology(img, op, se, k),
            Op::Cross(e, n) => rec.cross_extremum(img, e, n),
            Op::Background => rec.background_compensation(img, &BackgroundParams::default()),
            Op::Blur(k) => rec.gaussian_blur(img, k, 0.0),
            Op::PyrDown => rec.pyr_down(img),
            Op::Sobel(dx, dy) => rec.sobel(img, dx, dy, 3, crate::Border::Reflect101),
            Op::Canny(lo, hi) => rec.canny(img, lo, hi, false),
            Op::BlurCanny(k, lo, hi) => {
                let b = rec.gaussian_blur(img, k, 0.0)?;
                rec.canny(&b, lo, hi, false)
            }
            Op::Gray => rec.to_gray(img),
            Op::Hsv => rec.to_hsv(img),
            Op::HsvInRange(lo, hi) => {
                let h = rec.to_hsv(img)?;
                rec.in_range(&h, lo, hi)
            }
            Op::Red => rec.red_enhance(img, Default::default()),
            Op::Achromatic => rec.achromatic_mask(img, 30),
            Op::Lut => rec.lut_gray(
                img,
                &std::array::from_fn(|v| ((v * 11 + 5) / 10).min(255) as u8),
            ),
            Op::HoughVote(fraction) => {
                let table = crate::hough::HoughTable::new(
                    &crate::hough::HoughParams::default(),
                    img.width(),
                    img.height(),
                )?;
                let subset = fraction.map(|f| crate::hough::Subset {
                    seed: 1,
                    fraction: f,
                });
                rec.hough_accumulate(img, &table, subset.as_ref())
            }
            Op::Distance => rec.distance_transform(img),
            Op::Symmetry => {
                let gv = rec.sobel(img, 1, 0, 3, crate::Border::Reflect101)?;
                let gh = rec.sobel(img, 0, 1, 3, crate::Border::Reflect101)?;
                let p = crate::symmetry::SymmetryParams {
                    mode: crate::symmetry::Selection::Vertical,
                    kind: crate::symmetry::EdgeKind::Vertical,
                    tv: 60,
                    th: 60,
                    d_min: 10,
                    d_max: 110.min(img.width()),
                };
                rec.symmetry_accumulate(&gv, &gh, &p)
            }
            Op::LineEdges => {
                let t = prep
                    .table
                    .as_ref()
                    .ok_or_else(|| crate::Error::invalid("prep", "prepare the case first"))?;
                rec.line_edges(img, t, 10)
            }
            Op::LaneMarks => {
                let gx = rec.sobel(img, 1, 0, 3, crate::Border::Replicate)?;
                let p = crate::lane_marks::MarkParams {
                    threshold: 120,
                    min_width: 2,
                    max_width: 8,
                };
                rec.lane_marks(&gx, &p)
            }
            Op::Corners(measure) => {
                rec.corner_response(img, &crate::corners::CornerParams { block: 3, measure })
            }
            Op::Snakes => {
                let f = rec.snake_field_of(img, 60)?;
                let p = crate::snake::SnakeParams {
                    min_moved: 0,
                    ..Default::default()
                };
                // The contours come back with the submission; the case times the dispatch.
                let _pending =
                    rec.snake_evolve(&f, &bench_contours(img.width(), img.height()), &p)?;
                Ok(f)
            }
            Op::Birdseye(..) => {
                let map = prep
                    .map
                    .as_ref()
                    .ok_or_else(|| crate::Error::invalid("prep", "prepare the case first"))?;
                rec.birdseye(img, map)
            }
        }
    }
}

/// Median wall time of `f` over repetitions: at least 3, at most 200, about `budget` in all.
pub fn time_median(budget: Duration, mut f: impl FnMut() -> Result<()>) -> Result<Duration> {
    f()?; // warm-up: pipeline compilation, caches
    let mut times = Vec::new();
    let start = Instant::now();
    while times.len() < 3 || (start.elapsed() < budget && times.len() < 200) {
        let t = Instant::now();
        f()?;
        times.push(t.elapsed());
    }
    times.sort();
    Ok(times[times.len() / 2])
}

/// Timings of one case on one GPU context.
#[derive(Debug, Clone, Copy)]
pub struct GpuTiming {
    /// Record + submit + wait, input on the device.
    pub kernel: Duration,
    /// Upload of the input (write + submit + wait).
    pub upload: Duration,
    /// Download of the output (copy + map + unpack).
    pub download: Duration,
}

/// Times `case` on a context (GPU or CPU reference through the same API).
pub fn time_on(ctx: &Context, case: &Case, budget: Duration) -> Result<GpuTiming> {
    let img = case.input();
    let upload = time_median(budget / 4, || {
        let mut rec = ctx.recorder();
        case.upload(&mut rec, &img)?;
        rec.submit()?;
        ctx.wait_idle()
    })?;
    let prep = case.prepare(ctx)?;
    let mut rec = ctx.recorder();
    let input = case.upload(&mut rec, &img)?;
    rec.submit()?;
    let kernel = time_median(budget, || {
        let mut rec = ctx.recorder();
        case.record(&mut rec, &input, &prep)?;
        rec.submit()?;
        ctx.wait_idle()
    })?;
    let mut rec = ctx.recorder();
    let out = case.record(&mut rec, &input, &prep)?;
    rec.submit()?;
    let download = time_median(budget / 4, || download_any(ctx, &out))?;
    Ok(GpuTiming {
        kernel,
        upload,
        download,
    })
}

/// Megapixels per second for `pixels` in `t`.
pub fn mpix_per_s(pixels: u64, t: Duration) -> f64 {
    pixels as f64 / t.as_secs_f64() / 1e6
}

fn download_any(ctx: &Context, img: &DeviceImage) -> Result<()> {
    match img.format() {
        crate::PixelFormat::U8 => ctx.download::<u8>(img).map(drop),
        crate::PixelFormat::I16 => ctx.download::<i16>(img).map(drop),
        crate::PixelFormat::U16 => ctx.download::<u16>(img).map(drop),
        crate::PixelFormat::I32 => ctx.download::<i32>(img).map(drop),
        crate::PixelFormat::U32 => ctx.download::<u32>(img).map(drop),
        crate::PixelFormat::Rgb8 => ctx.download::<[u8; 3]>(img).map(drop),
    }
}
