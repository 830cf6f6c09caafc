//! Grayscale morphology (PISALA background compensation) on the GPU: `shaders/morphology.wgsl`.
//!
//! Every function equals its CPU reference in [`vehicle_vision_cpu::morphology`] byte for
//! byte, and `erode`/`dilate` equal `cv2.erode`/`cv2.dilate` with the default border
//! (pixels outside the image are skipped). See the CPU module for the definitions.
//!
//! Rectangles are separable. Columns cost O(1) per pixel in the window height: van
//! Herk/Gil-Werman with one invocation per block of rows, its suffix extrema parked in the
//! output (a direct loop for windows of 8 rows or fewer). Rows up to 8 px wide take the
//! extremum of shifted words held in registers (SWAR, 4 pixels an operation); wider rows are
//! transposed (4x4 pixel blocks), run through the column pass and transposed back, so they
//! are O(1) per pixel too. No kernel uses workgroup memory or barriers: on lavapipe and
//! llvmpipe a barrier-tiled van Herk/Gil-Werman row kernel measured 5-40x slower.
//!
//! # Example
//! ```
//! use vehicle_vision::morphology::{erode, StructuringElement};
//! use vehicle_vision::{Backend, Context, Image};
//! # fn main() -> vehicle_vision::Result<()> {
//! let ctx = Context::new(Backend::Auto)?;
//! let img = Image::from_fn(40, 30, |x, y| ((x * 11 + y * 7) % 256) as u8)?;
//! let se = StructuringElement::rect(5, 3);
//! let out = erode(&ctx, &img, se, 2)?;
//! assert_eq!(out, vehicle_vision::cpu::morphology::erode(&img, se, 2)?); // cv2.erode
//! # Ok(()) }
//! ```

use crate::buffers::{DeviceImage, Recorder};
use crate::dispatch::{linear_groups, Kernel};
use crate::{Context, Image, PixelFormat, Result};
use vehicle_vision_cpu::morphology as cpu;
pub use vehicle_vision_cpu::morphology::{
    BackgroundParams, Extents, Extremum, MorphOp, Plan, Shape, StructuringElement,
};

const fn k(entry: &'static str) -> Kernel {
    Kernel {
        family: "morphology",
        entry,
    }
}
const CROSS_N: Kernel = k("cross_n");
const ROWS_DIRECT: Kernel = k("rows_direct");
const COLS_DIRECT: Kernel = k("cols_direct");
const COLS_VHGW: Kernel = k("cols_vhgw");
const TRANSPOSE: Kernel = k("transpose");
const SUB_SAT: Kernel = k("sub_sat");

/// Rows per invocation of the strip kernels (`ROWS` in the shader).
const ROWS: u32 = 8;
/// Row windows up to this many pixels use `rows_direct` (measured the faster below ~10 px on
/// lavapipe); wider ones transpose, run
/// `cols_vhgw` and transpose back.
const ROWS_DIRECT_MAX: u32 = 8;
/// Column windows up to this many rows use `cols_direct`; taller ones `cols_vhgw`.
const COLS_DIRECT_MAX: u32 = 8;

crate::dispatch::uniform!(
    "morphology",
    /// The uniform of `shaders/morphology.wgsl`.
    Params {
        width: u32,
        height: u32,
        stride: u32,
        op: u32,
        a: u32,
        b: u32,
        use_aux: u32,
        dst_stride: u32,
    }
);

fn params(img: &DeviceImage, op: Extremum, a: u32, b: u32, use_aux: bool) -> Params {
    Params {
        width: img.width(),
        height: img.height(),
        stride: img.stride_words(),
        op: op.code(),
        a,
        b,
        use_aux: use_aux as u32,
        dst_stride: 0,
    }
}

/// Workgroups for kernels where one invocation makes `rows` rows of one word column.
fn strip_groups(img: &DeviceImage, rows: u32) -> [u32; 3] {
    linear_groups(img.stride_words() as u64 * img.height().div_ceil(rows) as u64)
}

impl Recorder<'_> {
    fn transpose(&mut self, src: &DeviceImage) -> Result<DeviceImage> {
        let out = self.alloc_image(src.height(), src.width(), PixelFormat::U8)?;
        let mut p = params(src, Extremum::Min, 0, 0, false);
        p.dst_stride = out.stride_words();
        self.dispatch(
            TRANSPOSE,
            &p,
            &[(1, src.buffer().unwrap()), (2, out.buffer().unwrap())],
            linear_groups(src.stride_words() as u64 * src.height().div_ceil(4) as u64),
        )?;
        Ok(out)
    }

    fn row_pass(
        &mut self,
        src: &DeviceImage,
        op: Extremum,
        left: u32,
        right: u32,
    ) -> Result<DeviceImage> {
        if left + right + 1 > ROWS_DIRECT_MAX {
            let t = self.transpose(src)?;
            let t = self.column_pass(&t, op, left, right, None)?;
            return self.transpose(&t);
        }
        let out = self.alloc_image(src.width(), src.height(), PixelFormat::U8)?;
        self.dispatch(
            ROWS_DIRECT,
            &params(src, op, left, right, false),
            &[(1, src.buffer().unwrap()), (2, out.buffer().unwrap())],
            strip_groups(src, ROWS),
        )?;
        Ok(out)
    }

    /// Column pass over `src`, also taking the extremum with `aux` when given (the cross).
    fn column_pass(
        &mut self,
        src: &DeviceImage,
        op: Extremum,
        up: u32,
        down: u32,
        aux: Option<&DeviceImage>,
    ) -> Result<DeviceImage> {
        let out = self.alloc_image(src.width(), src.height(), PixelFormat::U8)?;
        let n = up + down + 1;
        let (kernel, rows) = if n <= COLS_DIRECT_MAX {
            (COLS_DIRECT, ROWS)
        } else {
            (COLS_VHGW, n)
        };
        self.dispatch(
            kernel,
            &params(src, op, up, down, aux.is_some()),
            &[
                (1, src.buffer().unwrap()),
                (2, out.buffer().unwrap()),
                (3, aux.unwrap_or(src).buffer().unwrap()),
            ],
            strip_groups(src, rows),
        )?;
        Ok(out)
    }

    fn pass(&mut self, src: &DeviceImage, op: Extremum, plan: &Plan) -> Result<DeviceImage> {
        let e = plan.extents;
        let has_rows = e.left + e.right > 0;
        let has_cols = e.up + e.down > 0;
        match (plan.shape, has_rows, has_cols) {
            (_, true, false) => self.row_pass(src, op, e.left, e.right),
            (_, false, true) => self.column_pass(src, op, e.up, e.down, None),
            (Shape::Rect, _, _) => {
                let rows = self.row_pass(src, op, e.left, e.right)?;
                self.column_pass(&rows, op, e.up, e.down, None)
            }
            (Shape::Cross, _, _) => {
                let rows = self.row_pass(src, op, e.left, e.right)?;
                self.column_pass(src, op, e.up, e.down, Some(&rows))
            }
        }
    }

    /// Erosion ([`Extremum::Min`]) or dilation ([`Extremum::Max`]), `iterations` times.
    pub fn extremum(
        &mut self,
        img: &DeviceImage,
        op: Extremum,
        se: StructuringElement,
        iterations: u32,
    ) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::U8, &[("img", img)])?;
        if let Some(c) = img.cpu::<u8>() {
            return Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::extremum(c, op, se, iterations))?,
            ));
        }
        let plan = Plan::new(se, iterations, img.width(), img.height())?;
        if plan.passes == 0 {
            return self.copy(img);
        }
        let mut cur = self.pass(img, op, &plan)?;
        for _ in 1..plan.passes {
            cur = self.pass(&cur, op, &plan)?;
        }
        Ok(cur)
    }

    /// Erosion: the minimum under `se`, `iterations` times (0: a copy).
    pub fn erode(
        &mut self,
        img: &DeviceImage,
        se: StructuringElement,
        iterations: u32,
    ) -> Result<DeviceImage> {
        self.extremum(img, Extremum::Min, se, iterations)
    }

    /// Dilation: the maximum under `se`, `iterations` times (0: a copy).
    pub fn dilate(
        &mut self,
        img: &DeviceImage,
        se: StructuringElement,
        iterations: u32,
    ) -> Result<DeviceImage> {
        self.extremum(img, Extremum::Max, se, iterations)
    }

    /// `sat(a - b)` per pixel; both images of one size.
    pub fn subtract_saturating(&mut self, a: &DeviceImage, b: &DeviceImage) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::U8, &[("a", a), ("b", b)])?;
        if let (Some(x), Some(y)) = (a.cpu::<u8>(), b.cpu::<u8>()) {
            return Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::subtract_saturating(x, y))?,
            ));
        }
        crate::image::ensure_same_size("b", b.dimensions(), "a", a.dimensions())?;
        let out = self.alloc_image(a.width(), a.height(), PixelFormat::U8)?;
        self.dispatch(
            SUB_SAT,
            &params(a, Extremum::Min, 0, 0, false),
            &[
                (1, a.buffer().unwrap()),
                (2, out.buffer().unwrap()),
                (3, b.buffer().unwrap()),
            ],
            strip_groups(a, ROWS),
        )?;
        Ok(out)
    }

    /// A composite operation, as `cv2.morphologyEx` (see [`cpu::morphology`]).
    pub fn morphology(
        &mut self,
        img: &DeviceImage,
        op: MorphOp,
        se: StructuringElement,
        iterations: u32,
    ) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::U8, &[("img", img)])?;
        let k = iterations;
        match op {
            MorphOp::Erode => self.erode(img, se, k),
            MorphOp::Dilate => self.dilate(img, se, k),
            MorphOp::Open => {
                let e = self.erode(img, se, k)?;
                self.dilate(&e, se, k)
            }
            MorphOp::Close => {
                let d = self.dilate(img, se, k)?;
                self.erode(&d, se, k)
            }
            MorphOp::TopHat => {
                let e = self.erode(img, se, k)?;
                let o = self.dilate(&e, se, k)?;
                self.subtract_saturating(img, &o)
            }
            MorphOp::BlackHat => {
                let d = self.dilate(img, se, k)?;
                let c = self.erode(&d, se, k)?;
                self.subtract_saturating(&c, img)
            }
            MorphOp::Gradient => {
                let d = self.dilate(img, se, k)?;
                let e = self.erode(img, se, k)?;
                self.subtract_saturating(&d, &e)
            }
        }
    }

    /// PISALA cross filter (see [`cpu::cross_extremum`]).
    pub fn cross_extremum(
        &mut self,
        img: &DeviceImage,
        op: Extremum,
        n: u32,
    ) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::U8, &[("img", img)])?;
        if let Some(c) = img.cpu::<u8>() {
            return Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::cross_extremum(c, op, n))?,
            ));
        }
        if n == 0 {
            return self.copy(img);
        }
        let out = self.alloc_image(img.width(), img.height(), PixelFormat::U8)?;
        self.dispatch(
            CROSS_N,
            &params(img, op, n, 0, false),
            &[(1, img.buffer().unwrap()), (2, out.buffer().unwrap())],
            strip_groups(img, ROWS),
        )?;
        Ok(out)
    }

    /// `min{I(x,y), I(x±n,y), I(x,y±n)}` (see [`cpu::min_cross`]).
    pub fn min_cross(&mut self, img: &DeviceImage, n: u32) -> Result<DeviceImage> {
        self.cross_extremum(img, Extremum::Min, n)
    }

    /// `max{I(x,y), I(x±n,y), I(x,y±n)}` (see [`cpu::max_cross`]).
    pub fn max_cross(&mut self, img: &DeviceImage, n: u32) -> Result<DeviceImage> {
        self.cross_extremum(img, Extremum::Max, n)
    }

    /// PISALA background compensation (see [`cpu::background_compensation`]), all passes in
    /// this recorder's submission.
    pub fn background_compensation(
        &mut self,
        img: &DeviceImage,
        params: &BackgroundParams,
    ) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::U8, &[("img", img)])?;
        if let Some(c) = img.cpu::<u8>() {
            return Ok(DeviceImage::from_cpu(
                self.ctx
                    .install(|| cpu::background_compensation(c, params))?,
            ));
        }
        let f = self.noise_filter(img, params)?;
        let b = self.repeat_cross(&f, params, [Extremum::Max, Extremum::Min])?;
        self.subtract_saturating(&b, &f)
    }

    /// Its inverse polarity, for lines brighter than the floor (see
    /// [`cpu::bright_line_compensation`]), all passes in this recorder's submission.
    pub fn bright_line_compensation(
        &mut self,
        img: &DeviceImage,
        params: &BackgroundParams,
    ) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::U8, &[("img", img)])?;
        if let Some(c) = img.cpu::<u8>() {
            return Ok(DeviceImage::from_cpu(
                self.ctx
                    .install(|| cpu::bright_line_compensation(c, params))?,
            ));
        }
        let f = self.noise_filter(img, params)?;
        let b = self.repeat_cross(&f, params, [Extremum::Min, Extremum::Max])?;
        self.subtract_saturating(&f, &b)
    }

    fn noise_filter(
        &mut self,
        img: &DeviceImage,
        params: &BackgroundParams,
    ) -> Result<DeviceImage> {
        let m = self.min_cross(img, params.n_small)?;
        self.max_cross(&m, params.n_small)
    }

    /// `repeat` crosses at `n_large` of the first extremum, then `repeat` of the second.
    fn repeat_cross(
        &mut self,
        f: &DeviceImage,
        params: &BackgroundParams,
        order: [Extremum; 2],
    ) -> Result<DeviceImage> {
        let mut b = f.clone();
        let repeat = params.effective_repeat(f.width(), f.height());
        for op in order {
            for _ in 0..repeat {
                b = self.cross_extremum(&b, op, params.n_large)?;
            }
        }
        Ok(b)
    }
}

/// Erosion of a host image on `ctx` (see [`Recorder::erode`]).
pub fn erode(
    ctx: &Context,
    img: &Image<u8>,
    se: StructuringElement,
    iterations: u32,
) -> Result<Image<u8>> {
    ctx.run(img, |r, i| r.erode(i, se, iterations))
}

/// Dilation of a host image on `ctx` (see [`Recorder::dilate`]).
pub fn dilate(
    ctx: &Context,
    img: &Image<u8>,
    se: StructuringElement,
    iterations: u32,
) -> Result<Image<u8>> {
    ctx.run(img, |r, i| r.dilate(i, se, iterations))
}

/// A composite operation on a host image (see [`Recorder::morphology`]).
pub fn morphology(
    ctx: &Context,
    img: &Image<u8>,
    op: MorphOp,
    se: StructuringElement,
    iterations: u32,
) -> Result<Image<u8>> {
    ctx.run(img, |r, i| r.morphology(i, op, se, iterations))
}

/// Opening (erode then dilate) of a host image.
pub fn open(
    ctx: &Context,
    img: &Image<u8>,
    se: StructuringElement,
    iterations: u32,
) -> Result<Image<u8>> {
    morphology(ctx, img, MorphOp::Open, se, iterations)
}

/// Closing (dilate then erode) of a host image.
pub fn close(
    ctx: &Context,
    img: &Image<u8>,
    se: StructuringElement,
    iterations: u32,
) -> Result<Image<u8>> {
    morphology(ctx, img, MorphOp::Close, se, iterations)
}

/// Top hat (`img - open(img)`) of a host image.
pub fn top_hat(
    ctx: &Context,
    img: &Image<u8>,
    se: StructuringElement,
    iterations: u32,
) -> Result<Image<u8>> {
    morphology(ctx, img, MorphOp::TopHat, se, iterations)
}

/// Black hat (`close(img) - img`) of a host image.
pub fn black_hat(
    ctx: &Context,
    img: &Image<u8>,
    se: StructuringElement,
    iterations: u32,
) -> Result<Image<u8>> {
    morphology(ctx, img, MorphOp::BlackHat, se, iterations)
}

/// Morphological gradient (`dilate - erode`) of a host image.
pub fn gradient(
    ctx: &Context,
    img: &Image<u8>,
    se: StructuringElement,
    iterations: u32,
) -> Result<Image<u8>> {
    morphology(ctx, img, MorphOp::Gradient, se, iterations)
}

/// PISALA cross minimum of a host image.
pub fn min_cross(ctx: &Context, img: &Image<u8>, n: u32) -> Result<Image<u8>> {
    ctx.run(img, |r, i| r.min_cross(i, n))
}

/// PISALA cross maximum of a host image.
pub fn max_cross(ctx: &Context, img: &Image<u8>, n: u32) -> Result<Image<u8>> {
    ctx.run(img, |r, i| r.max_cross(i, n))
}

/// PISALA background compensation of a host image.
pub fn background_compensation(
    ctx: &Context,
    img: &Image<u8>,
    params: &BackgroundParams,
) -> Result<Image<u8>> {
    ctx.run(img, |r, i| r.background_compensation(i, params))
}

/// Bright-line compensation (the inverse polarity of [`background_compensation`]) of a host
/// image.
pub fn bright_line_compensation(
    ctx: &Context,
    img: &Image<u8>,
    params: &BackgroundParams,
) -> Result<Image<u8>> {
    ctx.run(img, |r, i| r.bright_line_compensation(i, params))
}
