//! Symmetry accumulators (IVVI pedestrians and vehicles) on the GPU: `shaders/symmetry.wgsl`.
//! Equals [`vehicle_vision_cpu::symmetry`] exactly: integer atomics, then the histogram and a
//! deterministic peak order on the host.
//!
//! # Example
//! ```
//! use vehicle_vision::symmetry::{symmetry_axes, EdgeKind, Selection, SymmetryParams};
//! use vehicle_vision::{Backend, Context, Image};
//! # fn main() -> vehicle_vision::Result<()> {
//! let ctx = Context::new(Backend::Auto)?;
//! // Strong vertical edges at x = 10 and x = 30 on every row: the axis is x = 20.
//! let gv = Image::from_fn(41, 20, |x, _| if x == 10 || x == 30 { 400i16 } else { 0 })?;
//! let gh = Image::filled(41, 20, 0i16)?;
//! let p = SymmetryParams { mode: Selection::Vertical, kind: EdgeKind::Vertical, tv: 100, th: 100, d_min: 4, d_max: 40 };
//! let (axes, _hist) = symmetry_axes(&ctx, &gv, &gh, &p, None, 10, 2, 4)?;
//! assert!((axes[0].x - 20.0).abs() < 1e-9);
//! # Ok(()) }
//! ```

use crate::buffers::{DeviceImage, Recorder};
use crate::dispatch::{linear_groups, Kernel};
use crate::{Context, Error, Image, PixelFormat, Result};
use vehicle_vision_cpu::symmetry as cpu;
pub use vehicle_vision_cpu::symmetry::{Axis, EdgeKind, Selection, SymmetryParams};

const VOTE: Kernel = Kernel {
    family: "symmetry",
    entry: "vote",
};
const HISTOGRAM: Kernel = Kernel {
    family: "symmetry",
    entry: "histogram",
};

crate::dispatch::uniform!(
    "symmetry",
    /// The uniform of `shaders/symmetry.wgsl`.
    Params {
        width: u32,
        height: u32,
        stride: u32,
        code: u32,
        tv: i32,
        th: i32,
        d_min: u32,
        d_max: u32,
        y0: u32,
        y1: u32,
        _p0: u32,
        _p1: u32,
    }
);

fn uniforms(w: u32, h: u32, p: &SymmetryParams, rows: (u32, u32)) -> Params {
    Params {
        width: w,
        height: h,
        stride: PixelFormat::I16.stride_words(w),
        code: p.code(),
        tv: p.tv,
        th: p.th,
        d_min: p.d_min,
        d_max: p.d_max,
        y0: rows.0,
        y1: rows.1,
        _p0: 0,
        _p1: 0,
    }
}

impl Recorder<'_> {
    /// The per-row symmetry accumulator (`u32`, `2 W - 1` wide) of `i16` responses `gv` (to
    /// vertical edges) and `gh` (to horizontal edges); see [`vehicle_vision_cpu::symmetry`].
    pub fn symmetry_accumulate(
        &mut self,
        gv: &DeviceImage,
        gh: &DeviceImage,
        p: &SymmetryParams,
    ) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::I16, &[("gv", gv), ("gh", gh)])?;
        if let (Some(a), Some(b)) = (gv.cpu::<i16>(), gh.cpu::<i16>()) {
            return Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::symmetry_accumulate(a, b, p))?,
            ));
        }
        crate::image::ensure_same_size("gh", gh.dimensions(), "gv", gv.dimensions())?;
        let (w, h) = gv.dimensions();
        p.validate(w)?;
        let acc = self.alloc_image(2 * w - 1, h, PixelFormat::U32)?;
        self.dispatch(
            VOTE,
            &uniforms(w, h, p, (0, h)),
            &[
                (1, gv.buffer().unwrap()),
                (2, gh.buffer().unwrap()),
                (3, acc.buffer().unwrap()),
            ],
            linear_groups(w as u64 * h as u64),
        )?;
        Ok(acc)
    }
}

/// Symmetry axes of host gradients on `ctx`: the accumulator, its histogram over `rows`
/// (all rows when `None`), and up to `max_axes` local maxima at or above `threshold` votes
/// (NMS over `nms_radius` half-pixels). Returns the axes and the histogram `S(k)`.
#[allow(clippy::too_many_arguments)]
pub fn symmetry_axes(
    ctx: &Context,
    gv: &Image<i16>,
    gh: &Image<i16>,
    p: &SymmetryParams,
    rows: Option<std::ops::Range<u32>>,
    threshold: u32,
    nms_radius: u32,
    max_axes: usize,
) -> Result<(Vec<Axis>, Vec<u32>)> {
    let rows = rows.unwrap_or(0..gv.height());
    if rows.start >= rows.end || rows.end > gv.height() {
        return Err(Error::invalid(
            "rows",
            format!("{rows:?} is empty or beyond {} rows", gv.height()),
        ));
    }
    let (s, span) = if ctx.is_gpu() {
        let mut rec = ctx.recorder();
        let (a, b) = (rec.upload(gv)?, rec.upload(gh)?);
        let acc = rec.symmetry_accumulate(&a, &b, p)?;
        let aw = acc.width();
        let hist = rec.alloc_image(3 * aw, 1, PixelFormat::U32)?;
        rec.dispatch(
            HISTOGRAM,
            &uniforms(gv.width(), gv.height(), p, (rows.start, rows.end)),
            &[(4, acc.buffer().unwrap()), (5, hist.buffer().unwrap())],
            linear_groups(aw as u64),
        )?;
        let rb = rec.readback::<u32>(&hist)?;
        rec.submit()?;
        let hv = rb.wait()?;
        let t: Vec<&[u32]> = hv.as_slice().chunks_exact(3).collect();
        (
            t.iter().map(|c| c[0]).collect(),
            t.iter().map(|c| (c[1], c[2])).collect(),
        )
    } else {
        ctx.install(|| cpu::histogram(&cpu::symmetry_accumulate(gv, gh, p)?, rows))?
    };
    let span: Vec<(u32, u32)> = span;
    Ok((
        ctx.install(|| cpu::axes(&s, &span, threshold, nms_radius, max_axes)),
        s,
    ))
}
