//! Colour conversions and masks on the GPU: `shaders/color.wgsl`. Equals
//! [`vehicle_vision_cpu::color`] (and OpenCV's `cvtColor` RGB2GRAY/RGB2HSV, `inRange` and `LUT`)
//! byte for byte. Inputs are RGB images ([`PixelFormat::Rgb8`]); masks are `u8`.
//!
//! # Example
//! ```
//! use vehicle_vision::{Backend, Context, Image};
//! # fn main() -> vehicle_vision::Result<()> {
//! let ctx = Context::new(Backend::Auto)?;
//! let img = Image::from_fn(32, 16, |x, _| if x < 16 { [200u8, 30, 30] } else { [30, 30, 200] })?;
//! let grey = vehicle_vision::color::to_gray(&ctx, &img)?;
//! assert_eq!(grey, vehicle_vision::cpu::color::to_gray(&img)?); // cv2.COLOR_RGB2GRAY
//! // Red pixels in a range: the left half only.
//! let red = vehicle_vision::color::in_range(&ctx, &img, [150, 0, 0], [255, 80, 80])?;
//! assert_eq!((red.get(3, 3), red.get(20, 3)), (Some(255), Some(0)));
//! # Ok(()) }
//! ```

use crate::buffers::{DeviceImage, Recorder};
use crate::dispatch::{linear_groups, Kernel};
use crate::{Context, Error, Image, PixelFormat, Result};
use vehicle_vision_cpu::color as cpu;

crate::dispatch::uniform!(
    "color",
    /// The uniform of `shaders/color.wgsl`.
    Params {
        width: u32,
        height: u32,
        in_stride: u32,
        out_stride: u32,
        lo: u32,
        hi: u32,
        _p0: u32,
        _p1: u32,
    }
);
pub use vehicle_vision_cpu::color::{HsvTables, MaskOp, RedParams};

const fn k(entry: &'static str) -> Kernel {
    Kernel {
        family: "color",
        entry,
    }
}
const TO_GRAY: Kernel = k("to_gray");
const IN_RANGE: Kernel = k("in_range");
const RED: Kernel = k("red_enhance");
const ACHROMATIC: Kernel = k("achromatic");
const CHANNEL: Kernel = k("channel");
const TO_HSX: Kernel = k("to_hsx");
const MASK_LOGIC: Kernel = k("mask_logic");
const LUT_GRAY: Kernel = k("lut_gray");

fn pack(c: [u8; 3]) -> u32 {
    u32::from_le_bytes([c[0], c[1], c[2], 0])
}

impl Recorder<'_> {
    fn tables(&mut self) -> Result<wgpu::Buffer> {
        Ok(self
            .gpu()
            .unwrap()
            .table("HSV tables", || HsvTables::new().to_words()))
    }

    /// RGB to u8 through one of the per-pixel kernels.
    fn rgb_to_u8(
        &mut self,
        img: &DeviceImage,
        kernel: Kernel,
        lo: u32,
        hi: u32,
    ) -> Result<DeviceImage> {
        let (w, h) = img.dimensions();
        let out = self.alloc_image(w, h, PixelFormat::U8)?;
        let tables = self.tables()?;
        let p = Params {
            width: w,
            height: h,
            in_stride: img.stride_words(),
            out_stride: out.stride_words(),
            lo,
            hi,
            ..Default::default()
        };
        self.dispatch(
            kernel,
            &p,
            &[
                (1, img.buffer().unwrap()),
                (2, out.buffer().unwrap()),
                (3, &tables),
            ],
            linear_groups(out.stride_words() as u64 * h as u64),
        )?;
        Ok(out)
    }

    /// Channel `c` (0, 1 or 2) of a 3-channel image, such as the saturation of an HSV image
    /// (see [`cpu::channel`]).
    pub fn channel(&mut self, img: &DeviceImage, c: usize) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::Rgb8, &[("img", img)])?;
        if let Some(x) = img.cpu::<[u8; 3]>() {
            return Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::channel(x, c))?,
            ));
        }
        if c > 2 {
            return Err(crate::Error::invalid(
                "c",
                format!("{c} is not a channel (0, 1 or 2)"),
            ));
        }
        self.rgb_to_u8(img, CHANNEL, c as u32, 0)
    }

    /// Grey image, BT.601 fixed point (see [`cpu::to_gray`]).
    pub fn to_gray(&mut self, img: &DeviceImage) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::Rgb8, &[("img", img)])?;
        if let Some(c) = img.cpu::<[u8; 3]>() {
            return Ok(DeviceImage::from_cpu(self.ctx.install(|| cpu::to_gray(c))?));
        }
        self.rgb_to_u8(img, TO_GRAY, 0, 0)
    }

    fn rgb_to_hsx(&mut self, img: &DeviceImage, hsi: bool) -> Result<DeviceImage> {
        let (w, h) = img.dimensions();
        let out = self.alloc_image(w, h, PixelFormat::Rgb8)?;
        let tables = self.tables()?;
        self.dispatch(
            TO_HSX,
            &Params {
                width: w,
                height: h,
                in_stride: img.stride_words(),
                out_stride: out.stride_words(),
                lo: hsi as u32,
                ..Default::default()
            },
            &[
                (1, img.buffer().unwrap()),
                (2, out.buffer().unwrap()),
                (3, &tables),
            ],
            linear_groups(w as u64 * h as u64),
        )?;
        Ok(out)
    }

    /// HSV `[H, S, V]`, H in 0..180 (see [`cpu::to_hsv`]).
    pub fn to_hsv(&mut self, img: &DeviceImage) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::Rgb8, &[("img", img)])?;
        if let Some(c) = img.cpu::<[u8; 3]>() {
            return Ok(DeviceImage::from_cpu(self.ctx.install(|| cpu::to_hsv(c))?));
        }
        self.rgb_to_hsx(img, false)
    }

    /// HSI `[H, S, I]` (see [`cpu::to_hsi`]).
    pub fn to_hsi(&mut self, img: &DeviceImage) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::Rgb8, &[("img", img)])?;
        if let Some(c) = img.cpu::<[u8; 3]>() {
            return Ok(DeviceImage::from_cpu(self.ctx.install(|| cpu::to_hsi(c))?));
        }
        self.rgb_to_hsx(img, true)
    }

    /// 255 where every channel of a 3-channel image lies in `lo ..= hi` (see [`cpu::in_range`]).
    pub fn in_range(&mut self, img: &DeviceImage, lo: [u8; 3], hi: [u8; 3]) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::Rgb8, &[("img", img)])?;
        if let Some(c) = img.cpu::<[u8; 3]>() {
            return Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::in_range(c, lo, hi))?,
            ));
        }
        self.rgb_to_u8(img, IN_RANGE, pack(lo), pack(hi))
    }

    /// 255 where `lo <= v <= hi` on a grey image (see [`cpu::in_range_gray`]; on the GPU,
    /// [`Recorder::lut_gray`] with that table).
    pub fn in_range_gray(&mut self, img: &DeviceImage, lo: u8, hi: u8) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::U8, &[("img", img)])?;
        if let Some(c) = img.cpu::<u8>() {
            return Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::in_range_gray(c, lo, hi))?,
            ));
        }
        let table: [u8; 256] = std::array::from_fn(|v| {
            if (lo as usize..=hi as usize).contains(&v) {
                255
            } else {
                0
            }
        });
        self.lut_gray(img, &table)
    }

    /// `table[v]` for every pixel `v` of a grey image (see [`cpu::lut_gray`]); the table
    /// travels with the dispatch (256 words).
    pub fn lut_gray(&mut self, img: &DeviceImage, table: &[u8; 256]) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::U8, &[("img", img)])?;
        if let Some(c) = img.cpu::<u8>() {
            return Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::lut_gray(c, table))?,
            ));
        }
        let (w, h) = img.dimensions();
        let out = self.alloc_image(w, h, PixelFormat::U8)?;
        let words: Vec<u32> = table.iter().map(|&v| v as u32).collect();
        let t = self.upload_slice(&words)?;
        self.dispatch(
            LUT_GRAY,
            &Params {
                width: w,
                height: h,
                in_stride: img.stride_words(),
                out_stride: out.stride_words(),
                ..Default::default()
            },
            &[
                (1, img.buffer().unwrap()),
                (2, out.buffer().unwrap()),
                (3, t.buffer().unwrap()),
            ],
            linear_groups(out.stride_words() as u64 * h as u64),
        )?;
        Ok(out)
    }

    /// IVVI red enhancement (see [`cpu::red_enhance`]).
    pub fn red_enhance(&mut self, img: &DeviceImage, params: RedParams) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::Rgb8, &[("img", img)])?;
        if let Some(c) = img.cpu::<[u8; 3]>() {
            return Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::red_enhance(c, params))?,
            ));
        }
        if params.hue_window >= 90 {
            return Err(Error::invalid("hue_window", "must be < 90 (180°)"));
        }
        self.rgb_to_u8(img, RED, params.hue_window as u32, params.sat_min as u32)
    }

    /// IVVI achromatic mask (see [`cpu::achromatic_mask`]).
    pub fn achromatic_mask(&mut self, img: &DeviceImage, threshold: u32) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::Rgb8, &[("img", img)])?;
        if let Some(c) = img.cpu::<[u8; 3]>() {
            return Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::achromatic_mask(c, threshold))?,
            ));
        }
        if threshold > 442 {
            return Err(Error::invalid(
                "threshold",
                "must be <= 442 (the largest distance in the RGB cube)",
            ));
        }
        self.rgb_to_u8(img, ACHROMATIC, 0, 3 * threshold * threshold)
    }

    /// Bitwise logic of `u8` masks (`b` is ignored for [`MaskOp::Not`] but must match in size).
    pub fn mask_logic(
        &mut self,
        op: MaskOp,
        a: &DeviceImage,
        b: &DeviceImage,
    ) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::U8, &[("a", a), ("b", b)])?;
        if let (Some(x), Some(y)) = (a.cpu::<u8>(), b.cpu::<u8>()) {
            return Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::mask_logic(op, x, y))?,
            ));
        }
        crate::image::ensure_same_size("b", b.dimensions(), "a", a.dimensions())?;
        let (w, h) = a.dimensions();
        let out = self.alloc_image(w, h, PixelFormat::U8)?;
        let code = match op {
            MaskOp::And => 0,
            MaskOp::Or => 1,
            MaskOp::Not => 2,
        };
        self.dispatch(
            MASK_LOGIC,
            &Params {
                width: w,
                height: h,
                in_stride: a.stride_words(),
                out_stride: out.stride_words(),
                lo: code,
                ..Default::default()
            },
            &[
                (1, a.buffer().unwrap()),
                (2, out.buffer().unwrap()),
                (3, b.buffer().unwrap()),
            ],
            linear_groups(out.stride_words() as u64 * h as u64),
        )?;
        Ok(out)
    }
}

/// Channel `c` of a host 3-channel image (see [`Recorder::channel`]).
pub fn channel(ctx: &Context, img: &Image<[u8; 3]>, c: usize) -> Result<Image<u8>> {
    if !ctx.is_gpu() {
        return ctx.install(|| cpu::channel(img, c));
    }
    ctx.run(img, |rec, d| rec.channel(d, c))
}

/// Grey image of a host RGB image.
pub fn to_gray(ctx: &Context, img: &Image<[u8; 3]>) -> Result<Image<u8>> {
    ctx.run(img, |r, i| r.to_gray(i))
}

/// HSV image of a host RGB image.
pub fn to_hsv(ctx: &Context, img: &Image<[u8; 3]>) -> Result<Image<[u8; 3]>> {
    ctx.run(img, |r, i| r.to_hsv(i))
}

/// HSI image of a host RGB image.
pub fn to_hsi(ctx: &Context, img: &Image<[u8; 3]>) -> Result<Image<[u8; 3]>> {
    ctx.run(img, |r, i| r.to_hsi(i))
}

/// `inRange` of a host 3-channel image.
pub fn in_range(
    ctx: &Context,
    img: &Image<[u8; 3]>,
    lo: [u8; 3],
    hi: [u8; 3],
) -> Result<Image<u8>> {
    ctx.run(img, |r, i| r.in_range(i, lo, hi))
}

/// Red enhancement of a host RGB image.
pub fn red_enhance(ctx: &Context, img: &Image<[u8; 3]>, params: RedParams) -> Result<Image<u8>> {
    ctx.run(img, |r, i| r.red_enhance(i, params))
}

/// Achromatic mask of a host RGB image.
pub fn achromatic_mask(ctx: &Context, img: &Image<[u8; 3]>, threshold: u32) -> Result<Image<u8>> {
    ctx.run(img, |r, i| r.achromatic_mask(i, threshold))
}

/// A look-up table on a host grey image (see [`Recorder::lut_gray`]).
pub fn lut_gray(ctx: &Context, img: &Image<u8>, table: &[u8; 256]) -> Result<Image<u8>> {
    ctx.run(img, |r, i| r.lut_gray(i, table))
}

/// Mask logic of host masks.
pub fn mask_logic(ctx: &Context, op: MaskOp, a: &Image<u8>, b: &Image<u8>) -> Result<Image<u8>> {
    let mut rec = ctx.recorder();
    let (x, y) = (rec.upload(a)?, rec.upload(b)?);
    let out = rec.mask_logic(op, &x, &y)?;
    let rb = rec.readback::<u8>(&out)?;
    rec.submit()?;
    rb.wait()
}
