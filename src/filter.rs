//! Gaussian blur, Gaussian pyramid, Sobel and gradient magnitudes on the GPU:
//! `shaders/filter.wgsl`. Every function equals its CPU reference in
//! [`vehicle_vision_cpu::filter`] (and OpenCV's 8-bit arithmetic) byte for byte.
//!
//! One mechanism serves all three filters: a row pass (`u8` to 16 bits, exact) and a column
//! pass (16 bits to `u8` with one rounding, or to `i16`), with the taps in the uniform.
//!
//! # Example
//! ```
//! use vehicle_vision::{Backend, Border, Context, Image};
//! # fn main() -> vehicle_vision::Result<()> {
//! let ctx = Context::new(Backend::Auto)?;
//! let img = Image::from_fn(48, 32, |x, y| ((x * 5 + y * 3) % 256) as u8)?;
//! let blur = vehicle_vision::filter::gaussian_blur(&ctx, &img, 5, 1.2)?;
//! assert_eq!(blur, vehicle_vision::cpu::filter::gaussian_blur(&img, 5, 1.2)?); // cv2.GaussianBlur
//! // A ramp of 5 grey levels a column: Sobel dx (3x3) is 4 * 2 * 5 = 40 inside.
//! let ramp = Image::from_fn(16, 8, |x, _| (x * 5) as u8)?;
//! let dx = vehicle_vision::filter::sobel(&ctx, &ramp, 1, 0, 3, Border::Reflect101)?;
//! assert_eq!(dx.get(8, 4), Some(40));
//! # Ok(()) }
//! ```

use crate::buffers::{DeviceImage, Recorder};
use crate::dispatch::{linear_groups, Kernel};
use crate::{Border, Context, Image, PixelFormat, Result};
use vehicle_vision_cpu::filter as cpu;
pub use vehicle_vision_cpu::filter::{
    deriv_taps, isqrt, pyr_down_size, GaussianKernel, MagnitudePixel, Norm, MAX_PYRAMID_LEVELS,
};

const fn k(entry: &'static str) -> Kernel {
    Kernel {
        family: "filter",
        entry,
    }
}
const SEP_ROWS: Kernel = k("sep_rows");
const SEP_COLS: Kernel = k("sep_cols");
const ROWS4: Kernel = k("rows4");
const COLS4: Kernel = k("cols4");
const MAGNITUDE: Kernel = k("magnitude");
const ROWS: u32 = 8;

/// What the column pass writes.
#[derive(Clone, Copy)]
enum ColumnOut {
    /// `u8`: `(sum + round) >> shift`, clamped.
    U8 { round: u32, shift: u32 },
    /// `i16`: the sum.
    I16,
}

#[allow(clippy::too_many_arguments)]
fn params(
    in_w: u32,
    in_h: u32,
    in_stride: u32,
    out_w: u32,
    out_h: u32,
    out_stride: u32,
    taps: &[i32],
    step: u32,
    border: Border,
    signed_in: bool,
    mode: u32,
    round: u32,
    shift: u32,
) -> Params {
    let mut t = [[0i32; 4]; 2];
    for (i, &v) in taps.iter().enumerate() {
        t[i / 4][i % 4] = v;
    }
    Params {
        in_w,
        in_h,
        in_stride,
        out_w,
        out_h,
        out_stride,
        ntaps: taps.len() as u32,
        step,
        border: border.code(),
        signed_in: signed_in as u32,
        mode,
        round,
        shift,
        taps: t,
        ..Default::default()
    }
}

crate::dispatch::uniform!(
    "filter",
    /// The uniform of `shaders/filter.wgsl`.
    Params {
        in_w: u32,
        in_h: u32,
        in_stride: u32,
        out_w: u32,
        out_h: u32,
        out_stride: u32,
        ntaps: u32,
        step: u32,
        border: u32,
        signed_in: u32,
        mode: u32,
        round: u32,
        shift: u32,
        _p0: u32,
        _p1: u32,
        _p2: u32,
        taps: [[i32; 4]; 2],
    }
);

impl Recorder<'_> {
    /// Separable filter: rows with `row_taps` (decimating by `step`), then columns.
    fn separable(
        &mut self,
        img: &DeviceImage,
        row_taps: &[i32],
        col_taps: &[i32],
        step: u32,
        border: Border,
        out: ColumnOut,
    ) -> Result<DeviceImage> {
        let (w, h) = img.dimensions();
        let (ow, oh) = if step == 2 {
            pyr_down_size(w, h)
        } else {
            (w, h)
        };
        let mid = self.alloc_image(ow, h, PixelFormat::I16)?;
        let signed = row_taps.iter().any(|&t| t < 0);
        let quads = |w: u32, h: u32| linear_groups(w.div_ceil(4) as u64 * h.div_ceil(ROWS) as u64);
        let (rows_k, rows_g) = if step == 1 {
            (ROWS4, quads(ow, h))
        } else {
            (
                SEP_ROWS,
                linear_groups(mid.stride_words() as u64 * h.div_ceil(ROWS) as u64),
            )
        };
        self.dispatch(
            rows_k,
            &params(
                w,
                h,
                img.stride_words(),
                ow,
                h,
                mid.stride_words(),
                row_taps,
                step,
                border,
                false,
                0,
                0,
                0,
            ),
            &[(1, img.buffer().unwrap()), (2, mid.buffer().unwrap())],
            rows_g,
        )?;
        let (fmt, mode, round, shift) = match out {
            ColumnOut::U8 { round, shift } => (PixelFormat::U8, 0, round, shift),
            ColumnOut::I16 => (PixelFormat::I16, 1, 0, 0),
        };
        let dst = self.alloc_image(ow, oh, fmt)?;
        let (cols_k, cols_g) = if step == 1 {
            (COLS4, quads(ow, oh))
        } else {
            (
                SEP_COLS,
                linear_groups(dst.stride_words() as u64 * oh.div_ceil(ROWS) as u64),
            )
        };
        self.dispatch(
            cols_k,
            &params(
                ow,
                h,
                mid.stride_words(),
                ow,
                oh,
                dst.stride_words(),
                col_taps,
                step,
                border,
                signed,
                mode,
                round,
                shift,
            ),
            &[(1, mid.buffer().unwrap()), (2, dst.buffer().unwrap())],
            cols_g,
        )?;
        Ok(dst)
    }

    /// Gaussian blur with `ksize` (3, 5, 7) taps and `sigma` px (`<= 0`: from the size); see
    /// [`cpu::gaussian_blur`].
    pub fn gaussian_blur(
        &mut self,
        img: &DeviceImage,
        ksize: u32,
        sigma: f64,
    ) -> Result<DeviceImage> {
        let kernel = GaussianKernel::new(ksize, sigma)?;
        self.gaussian_blur_with(img, &kernel)
    }

    /// Gaussian blur with a prepared kernel.
    pub fn gaussian_blur_with(
        &mut self,
        img: &DeviceImage,
        kernel: &GaussianKernel,
    ) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::U8, &[("img", img)])?;
        if let Some(c) = img.cpu::<u8>() {
            return Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::gaussian_blur_with(c, kernel))?,
            ));
        }
        let taps: Vec<i32> = kernel.taps().iter().map(|&t| t as i32).collect();
        self.separable(
            img,
            &taps,
            &taps,
            1,
            Border::Reflect101,
            ColumnOut::U8 {
                round: 1 << 15,
                shift: 16,
            },
        )
    }

    /// One pyramid level down (see [`cpu::pyr_down`]).
    pub fn pyr_down(&mut self, img: &DeviceImage) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::U8, &[("img", img)])?;
        if let Some(c) = img.cpu::<u8>() {
            return Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::pyr_down(c))?,
            ));
        }
        const TAPS: [i32; 5] = [1, 4, 6, 4, 1];
        self.separable(
            img,
            &TAPS,
            &TAPS,
            2,
            Border::Reflect101,
            ColumnOut::U8 {
                round: 128,
                shift: 8,
            },
        )
    }

    /// A Gaussian pyramid of `levels` images, `[img, pyr_down(img), ...]`, all recorded here.
    pub fn pyramid(&mut self, img: &DeviceImage, levels: u32) -> Result<Vec<DeviceImage>> {
        self.check_inputs(PixelFormat::U8, &[("img", img)])?;
        cpu::check_levels(levels)?;
        let mut v = vec![img.clone()];
        for _ in 1..levels {
            let next = self.pyr_down(v.last().unwrap())?;
            v.push(next);
        }
        Ok(v)
    }

    /// Sobel derivative (`dx`, `dy` each 0..=2, `ksize` 3) into `i16`; see [`cpu::sobel`].
    pub fn sobel(
        &mut self,
        img: &DeviceImage,
        dx: u32,
        dy: u32,
        ksize: u32,
        border: Border,
    ) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::U8, &[("img", img)])?;
        cpu::check_sobel(dx, dy, ksize)?;
        if let Some(c) = img.cpu::<u8>() {
            return Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::sobel(c, dx, dy, ksize, border))?,
            ));
        }
        self.separable(
            img,
            &deriv_taps(dx),
            &deriv_taps(dy),
            1,
            border,
            ColumnOut::I16,
        )
    }

    /// Gradient magnitude of `i16` gradients: `u16` for [`Norm::L1`] and [`Norm::L2`], `u32`
    /// for [`Norm::L2Squared`].
    pub fn magnitude(
        &mut self,
        gx: &DeviceImage,
        gy: &DeviceImage,
        norm: Norm,
    ) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::I16, &[("gx", gx), ("gy", gy)])?;
        if let (Some(a), Some(b)) = (gx.cpu::<i16>(), gy.cpu::<i16>()) {
            return Ok(match norm {
                Norm::L1 | Norm::L2 => {
                    DeviceImage::from_cpu(self.ctx.install(|| cpu::magnitude::<u16>(a, b, norm))?)
                }
                Norm::L2Squared => {
                    DeviceImage::from_cpu(self.ctx.install(|| cpu::magnitude::<u32>(a, b, norm))?)
                }
            });
        }
        crate::image::ensure_same_size("gy", gy.dimensions(), "gx", gx.dimensions())?;
        let (w, h) = gx.dimensions();
        let mode = match norm {
            Norm::L1 => 0,
            Norm::L2 => 1,
            Norm::L2Squared => 2,
        };
        let out = self.alloc_image(w, h, norm.format())?;
        self.dispatch(
            MAGNITUDE,
            &params(
                w,
                h,
                gx.stride_words(),
                w,
                h,
                out.stride_words(),
                &[],
                1,
                Border::Reflect101,
                true,
                mode,
                0,
                0,
            ),
            &[
                (1, gx.buffer().unwrap()),
                (2, out.buffer().unwrap()),
                (3, gy.buffer().unwrap()),
            ],
            linear_groups(out.stride_words() as u64 * h.div_ceil(ROWS) as u64),
        )?;
        Ok(out)
    }
}

/// Gaussian blur of a host image on `ctx` (see [`Recorder::gaussian_blur`]).
pub fn gaussian_blur(ctx: &Context, img: &Image<u8>, ksize: u32, sigma: f64) -> Result<Image<u8>> {
    ctx.run(img, |r, i| r.gaussian_blur(i, ksize, sigma))
}

/// One pyramid level down of a host image.
pub fn pyr_down(ctx: &Context, img: &Image<u8>) -> Result<Image<u8>> {
    ctx.run(img, |r, i| r.pyr_down(i))
}

/// A Gaussian pyramid of a host image, `levels` images, in one submission.
pub fn pyramid(ctx: &Context, img: &Image<u8>, levels: u32) -> Result<Vec<Image<u8>>> {
    let mut rec = ctx.recorder();
    let input = rec.upload(img)?;
    let levels = rec.pyramid(&input, levels)?;
    let rbs = levels
        .iter()
        .map(|l| rec.readback::<u8>(l))
        .collect::<Result<Vec<_>>>()?;
    rec.submit()?;
    rbs.into_iter().map(|r| r.wait()).collect()
}

/// Sobel derivative of a host image.
pub fn sobel(
    ctx: &Context,
    img: &Image<u8>,
    dx: u32,
    dy: u32,
    ksize: u32,
    border: Border,
) -> Result<Image<i16>> {
    ctx.run(img, |r, i| r.sobel(i, dx, dy, ksize, border))
}

/// Gradient magnitude of host gradients (see [`Recorder::magnitude`]); `T` is the norm's
/// pixel type: `u16` for L1 and L2, `u32` for L2Squared (else an error naming `norm`).
pub fn magnitude<T: MagnitudePixel>(
    ctx: &Context,
    gx: &Image<i16>,
    gy: &Image<i16>,
    norm: Norm,
) -> Result<Image<T>> {
    norm.ensure_format(T::FORMAT)?;
    let mut rec = ctx.recorder();
    let (a, b) = (rec.upload(gx)?, rec.upload(gy)?);
    let m = rec.magnitude(&a, &b, norm)?;
    let rb = rec.readback::<T>(&m)?;
    rec.submit()?;
    rb.wait()
}
