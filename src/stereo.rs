//! Block stereo matching on the GPU: `shaders/stereo.wgsl`, equal to
//! [`vehicle_vision_cpu::stereo`] (and so to OpenCV's `StereoBM`) byte for byte.
//!
//! One submission: both prefilters; per band of rows the block-row sums of every disparity
//! (slid down the rows), prefix sums along the columns and the per-pixel winner (two reads a
//! disparity, so the cost does not grow with the block size); the left-right check and the
//! valid rectangle; the speckle filter (union-find); packing to `i16`. The cost volume is cut
//! into bands of rows so that one band fits the device's largest storage binding.
//!
//! # Example
//! ```
//! use vehicle_vision::stereo::{stereo_bm, StereoBmParams};
//! use vehicle_vision::{Backend, Context, Image};
//! # fn main() -> vehicle_vision::Result<()> {
//! let ctx = Context::new(Backend::Auto)?;
//! // A textured right image, and the left one shifted by 6 px: disparity 6 (96 in 1/16 px).
//! let tex = |x: u32, y: u32| ((x * 37 + y * 91 + (x * y) % 17) % 256) as u8;
//! let right = Image::from_fn(96, 48, |x, y| tex(x, y))?;
//! let left = Image::from_fn(96, 48, |x, y| tex(x.saturating_sub(6), y))?;
//! let p = StereoBmParams { num_disparities: 16, block_size: 9, ..Default::default() };
//! let d = stereo_bm(&ctx, &left, &right, &p)?;
//! assert_eq!(d.get(60, 24), Some(96));
//! # Ok(()) }
//! ```

use crate::buffers::{DeviceImage, Recorder};
use crate::dispatch::{linear_groups, Kernel};
use crate::{Context, Image, PixelFormat, Result};
use vehicle_vision_cpu::stereo as cpu;
pub use vehicle_vision_cpu::stereo::{
    band_window, check_pair, disparity_errors, disparity_to_depth, false_colour, DisparityErrors,
    DisparityPlane, Geometry, PreFilter, StereoBmParams, DISP_SCALE,
};

const fn k(entry: &'static str) -> Kernel {
    Kernel {
        family: "stereo",
        entry,
    }
}
const XSOBEL: Kernel = k("xsobel");
const NORM_VSUM: Kernel = k("norm_vsum");
const NORM: Kernel = k("norm");
const COST_COLUMNS: Kernel = k("cost_columns");
const PREFIX_ROWS: Kernel = k("prefix_rows");
const WINNER: Kernel = k("winner");
const LR_FILL: Kernel = k("lr_fill");
const FINISH: Kernel = k("finish");
const CC_INIT: Kernel = k("cc_init");
const CC_MERGE: Kernel = k("cc_merge");
const CC_COUNT: Kernel = k("cc_count");
const CC_APPLY: Kernel = k("cc_apply");
const PACK: Kernel = k("pack");
const BAND_MASK: Kernel = k("band_mask");
const ABOVE_PLANE: Kernel = k("above_plane");

/// The most bytes one band of the cost volume takes (less where the device allows less).
pub const MAX_BAND_BYTES: u64 = 32 << 20;

crate::dispatch::uniform!(
    "stereo",
    /// The uniform of `shaders/stereo.wgsl`.
    Params {
        width: u32,
        height: u32,
        stride: u32,
        cap: i32,
        r: i32,
        nd: i32,
        mindisp: i32,
        lofs: i32,
        rofs: i32,
        cols: i32,
        ncols: i32,
        b0: i32,
        b1: i32,
        texture: i32,
        uniq: i32,
        invalid: i32,
        x0: i32,
        x1: i32,
        y0: i32,
        y1: i32,
        lr: i32,
        min_x1: i32,
        max_x1: i32,
        speckle_size: i32,
        speckle_range: i32,
        pf_r: i32,
        scale_g: i32,
        scale_s: i32,
        out_stride: u32,
        band_lo: i32,
        band_hi: i32,
        mask_stride: u32,
        plane_a: i32,
        plane_b: i32,
        plane_c: i32,
    }
);

/// The uniform of a matching run (every band's but for `b0`, `b1`).
struct Words {
    w: Params,
}

impl Words {
    fn new(p: &StereoBmParams, g: &Geometry) -> Words {
        let (w, h) = (g.width as u32, g.height as u32);
        let pf_r = p.prefilter_size / 2;
        let scale_g0 = p.prefilter_size * p.prefilter_size / 8;
        let scale_s = (1024 + scale_g0) / (scale_g0 * 2);
        let lr = if p.uses_lr_check() {
            p.disp12_max_diff * DISP_SCALE
        } else {
            -1
        };
        Words {
            w: Params {
                width: w,
                height: h,
                stride: PixelFormat::U8.stride_words(w),
                cap: p.prefilter_cap,
                r: g.r,
                nd: g.ndisp,
                mindisp: g.mindisp,
                lofs: g.lofs,
                rofs: g.rofs,
                cols: g.cols,
                ncols: g.ext_cols(),
                b0: 0,
                b1: 0,
                texture: p.texture_threshold,
                uniq: p.uniqueness_ratio,
                invalid: p.invalid_value() as i32,
                x0: g.x0,
                x1: g.x1,
                y0: g.y0,
                y1: g.y1,
                lr,
                min_x1: (g.mindisp + g.ndisp).max(0),
                max_x1: g.width + g.mindisp.min(0),
                speckle_size: p.speckle_window_size,
                speckle_range: p.speckle_range,
                pf_r,
                scale_g: scale_g0 * scale_s,
                scale_s,
                out_stride: PixelFormat::I16.stride_words(w),
                band_lo: 0,
                band_hi: 0,
                mask_stride: PixelFormat::U8.stride_words(w),
                plane_a: 0,
                plane_b: 0,
                plane_c: 0,
            },
        }
    }
    fn band(&self, b0: i32, b1: i32) -> Params {
        Params { b0, b1, ..self.w }
    }
}

impl Recorder<'_> {
    fn prefilter_stereo(
        &mut self,
        img: &DeviceImage,
        p: &StereoBmParams,
        words: &Words,
    ) -> Result<wgpu::Buffer> {
        let (w, h) = img.dimensions();
        let out = self.alloc_words(
            "prefiltered image (words)",
            img.stride_words() as u64 * h as u64,
        )?;
        let groups = linear_groups(img.stride_words() as u64 * h as u64);
        let src = img.buffer().unwrap();
        match p.prefilter {
            PreFilter::XSobel => {
                self.dispatch(XSOBEL, &words.w, &[(1, src), (2, &out)], groups)?;
            }
            PreFilter::NormalizedResponse => {
                let vsum =
                    self.alloc_words("prefilter column sums (words)", w as u64 * h as u64)?;
                self.dispatch(
                    NORM_VSUM,
                    &words.w,
                    &[(1, src), (3, &vsum)],
                    linear_groups(w as u64),
                )?;
                self.dispatch(NORM, &words.w, &[(1, src), (2, &out), (3, &vsum)], groups)?;
            }
        }
        Ok(out)
    }

    /// Block matching of a rectified `u8` pair (see [`vehicle_vision_cpu::stereo`]): an `i16`
    /// disparity image in 1/16 px, invalid pixels at [`StereoBmParams::invalid_value`].
    pub fn stereo_bm(
        &mut self,
        left: &DeviceImage,
        right: &DeviceImage,
        params: &StereoBmParams,
    ) -> Result<DeviceImage> {
        self.stereo_bm_banded(left, right, params, u32::MAX)
    }

    /// [`Recorder::stereo_bm`] with at most `max_band_rows` rows in each band of the cost
    /// volume (fewer where the device's storage limit asks): the result does not depend on
    /// it; smaller bands use less memory and more dispatches.
    pub fn stereo_bm_banded(
        &mut self,
        left: &DeviceImage,
        right: &DeviceImage,
        params: &StereoBmParams,
        max_band_rows: u32,
    ) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::U8, &[("left", left), ("right", right)])?;
        crate::image::ensure_same_size("right", right.dimensions(), "left", left.dimensions())?;
        let g = params.geometry(left.width(), left.height())?;
        if let (Some(l), Some(r)) = (left.cpu::<u8>(), right.cpu::<u8>()) {
            return Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::stereo_bm(l, r, params))?,
            ));
        }
        let words = Words::new(params, &g);
        let (w, h) = left.dimensions();
        let npix = w as u64 * h as u64;
        let lp = self.prefilter_stereo(left, params, &words)?;
        let rp = self.prefilter_stereo(right, params, &words)?;
        let planes = (g.ndisp + 1) as u64;
        let row_words = (g.ext_cols() + 1) as u64 * planes;
        let limit = self.context().max_buffer_bytes().min(MAX_BAND_BYTES);
        let rows = (g.y1 - g.y0) as u64;
        let band = (limit / 4 / row_words).clamp(1, rows.min(max_band_rows.max(1) as u64));
        if limit / 4 < row_words {
            return Err(crate::Error::TooLarge {
                what: "one row of the stereo cost volume (bytes)",
                size: row_words * 4,
                limit,
            });
        }
        let vol = self.alloc_words("stereo cost volume (words)", band * row_words)?;
        let disp = self.alloc_words("disparities (words)", npix)?;
        let cost = self.alloc_words("matching costs (words)", npix)?;
        let mut b0 = g.y0 as u64;
        while b0 < g.y1 as u64 {
            let b1 = (b0 + band).min(g.y1 as u64);
            let pw = words.band(b0 as i32, b1 as i32);
            let n = b1 - b0;
            self.dispatch(
                COST_COLUMNS,
                &pw,
                &[(4, &lp), (5, &rp), (6, &vol)],
                linear_groups(g.ext_cols() as u64 * planes),
            )?;
            self.dispatch(PREFIX_ROWS, &pw, &[(6, &vol)], linear_groups(n * planes))?;
            self.dispatch(
                WINNER,
                &pw,
                &[(6, &vol), (7, &disp), (8, &cost)],
                linear_groups(n * w as u64),
            )?;
            b0 = b1;
        }
        let d2 = self.alloc_words("left-right best matches (words)", npix)?;
        if params.uses_lr_check() {
            self.dispatch(
                LR_FILL,
                &words.w,
                &[(7, &disp), (8, &cost), (9, &d2)],
                linear_groups(rows * w as u64),
            )?;
        }
        self.dispatch(
            FINISH,
            &words.w,
            &[(7, &disp), (9, &d2)],
            linear_groups(npix),
        )?;
        if params.uses_speckle_filter() {
            let labels = self.alloc_words("speckle labels (words)", npix)?;
            let counts = self.alloc_words("speckle region sizes (words)", npix)?;
            let all: &[(u32, &wgpu::Buffer)] = &[(7, &disp), (10, &labels), (11, &counts)];
            for (kern, b) in [
                (CC_INIT, all),
                (CC_MERGE, &all[..2]),
                (CC_COUNT, all),
                (CC_APPLY, all),
            ] {
                self.dispatch(kern, &words.w, b, linear_groups(npix))?;
            }
        }
        let out = self.alloc_image(w, h, PixelFormat::I16)?;
        self.dispatch(
            PACK,
            &words.w,
            &[(7, &disp), (12, out.buffer().unwrap())],
            linear_groups(out.stride_words() as u64 * h as u64),
        )?;
        Ok(out)
    }

    /// IVVI's distance filter: a `u8` mask, 255 where the `i16` disparity (1/16 px) lies in
    /// `window` (from [`band_window`]), else 0.
    pub fn disparity_band_mask(
        &mut self,
        disp: &DeviceImage,
        window: (i32, i32),
    ) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::I16, &[("disp", disp)])?;
        if let Some(d) = disp.cpu::<i16>() {
            return Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::disparity_band_mask(d, window)),
            ));
        }
        let p = Params {
            band_lo: window.0,
            band_hi: window.1,
            ..Default::default()
        };
        self.mask_kernel(BAND_MASK, disp, p)
    }

    /// The mask kernels: `p`'s test fields, the sizes filled in here.
    fn mask_kernel(
        &mut self,
        kernel: Kernel,
        disp: &DeviceImage,
        p: Params,
    ) -> Result<DeviceImage> {
        let (w, h) = disp.dimensions();
        let out = self.alloc_image(w, h, PixelFormat::U8)?;
        let words = Params {
            width: w,
            height: h,
            out_stride: PixelFormat::I16.stride_words(w),
            mask_stride: PixelFormat::U8.stride_words(w),
            ..p
        };
        self.dispatch(
            kernel,
            &words,
            &[(13, disp.buffer().unwrap()), (14, out.buffer().unwrap())],
            linear_groups(out.stride_words() as u64 * h as u64),
        )?;
        Ok(out)
    }

    /// A `u8` mask, 255 where the `i16` disparity (1/16 px) is at least `min_valid` and lies
    /// above `plane` (see [`cpu::disparity_above_plane`]): what is nearer than the ground.
    pub fn disparity_above_plane(
        &mut self,
        disp: &DeviceImage,
        plane: &DisparityPlane,
        min_valid: i32,
    ) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::I16, &[("disp", disp)])?;
        plane.validate()?;
        if let Some(d) = disp.cpu::<i16>() {
            return Ok(DeviceImage::from_cpu(
                self.ctx
                    .install(|| cpu::disparity_above_plane(d, plane, min_valid))?,
            ));
        }
        let p = Params {
            band_lo: min_valid,
            plane_a: plane.a,
            plane_b: plane.b,
            plane_c: plane.c,
            ..Default::default()
        };
        self.mask_kernel(ABOVE_PLANE, disp, p)
    }
}

/// Pixels nearer than a plane of disparities on `ctx` (see [`Recorder::disparity_above_plane`]).
pub fn disparity_above_plane(
    ctx: &Context,
    disp: &Image<i16>,
    plane: &DisparityPlane,
    min_valid: i32,
) -> Result<Image<u8>> {
    if !ctx.is_gpu() {
        return ctx.install(|| cpu::disparity_above_plane(disp, plane, min_valid));
    }
    crate::image::ensure_not_empty("disp", disp)?;
    ctx.run(disp, |rec, d| {
        rec.disparity_above_plane(d, plane, min_valid)
    })
}

/// Block matching of a host pair on `ctx` (see [`Recorder::stereo_bm`]).
pub fn stereo_bm(
    ctx: &Context,
    left: &Image<u8>,
    right: &Image<u8>,
    params: &StereoBmParams,
) -> Result<Image<i16>> {
    check_pair(left, right)?;
    params.geometry(left.width(), left.height())?;
    if !ctx.is_gpu() {
        return ctx.install(|| cpu::stereo_bm(left, right, params));
    }
    let mut rec = ctx.recorder();
    let l = rec.upload(left)?;
    let r = rec.upload(right)?;
    let d = rec.stereo_bm(&l, &r, params)?;
    let rb = rec.readback::<i16>(&d)?;
    rec.submit()?;
    rb.wait()
}

/// IVVI's distance filter of a host disparity image on `ctx` (see
/// [`Recorder::disparity_band_mask`]).
pub fn disparity_band_mask(
    ctx: &Context,
    disp: &Image<i16>,
    window: (i32, i32),
) -> Result<Image<u8>> {
    if !ctx.is_gpu() {
        crate::image::ensure_not_empty("disp", disp)?;
        return Ok(ctx.install(|| cpu::disparity_band_mask(disp, window)));
    }
    ctx.run(disp, |rec, d| rec.disparity_band_mask(d, window))
}
