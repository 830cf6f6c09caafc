//! Lane marks in a bird's-eye view on the GPU: `shaders/lane_marks.wgsl`, one invocation a
//! row. Equals [`vehicle_vision_cpu::lane_marks`] exactly (integers only): the dark–bright–dark
//! bands of a row whose width lies in a window, between Canny-like borders of the horizontal
//! derivative.
//!
//! # Example
//! ```
//! use vehicle_vision::lane_marks::{lane_marks, MarkParams};
//! use vehicle_vision::{Backend, Context, Image};
//! # fn main() -> vehicle_vision::Result<()> {
//! let ctx = Context::new(Backend::Auto)?;
//! // A 4 px bright stripe (x = 30..34) on a grey road, 10 rows.
//! let road = Image::from_fn(64, 10, |x, _| if (30..34).contains(&x) { 210u8 } else { 70 })?;
//! let p = MarkParams { threshold: 120, min_width: 2, max_width: 7 };
//! let marks = lane_marks(&ctx, &road, &p)?;
//! assert_eq!(marks.get(31, 5), Some(255));
//! assert_eq!(marks.as_slice().iter().filter(|&&v| v != 0).count(), 10 * 5);
//! # Ok(()) }
//! ```

use crate::buffers::{DeviceImage, Recorder};
use crate::dispatch::{linear_groups, Kernel};
use crate::{Border, Context, Image, PixelFormat, Result};
use vehicle_vision_cpu::lane_marks as cpu;
pub use vehicle_vision_cpu::lane_marks::{mark_centres, MarkParams};

crate::dispatch::uniform!(
    "lane_marks",
    /// The uniform of `shaders/lane_marks.wgsl`.
    Params {
        width: u32,
        height: u32,
        gx_stride: u32,
        out_stride: u32,
        threshold: i32,
        min_width: u32,
        max_width: u32,
        _pad: u32,
    }
);

const MARKS: Kernel = Kernel {
    family: "lane_marks",
    entry: "marks",
};

impl Recorder<'_> {
    /// The lane-mark image (`u8`, 255 on marks) of `gx`, the `i16` horizontal derivative of
    /// a bird's-eye view (see [`vehicle_vision_cpu::lane_marks`]).
    pub fn lane_marks(&mut self, gx: &DeviceImage, p: &MarkParams) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::I16, &[("gx", gx)])?;
        p.check()?;
        if let Some(c) = gx.cpu::<i16>() {
            return Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::lane_marks(c, p))?,
            ));
        }
        let (w, h) = gx.dimensions();
        let out = self.alloc_image(w, h, PixelFormat::U8)?;
        self.dispatch(
            MARKS,
            &Params {
                width: w,
                height: h,
                gx_stride: gx.stride_words(),
                out_stride: out.stride_words(),
                threshold: p.threshold,
                min_width: p.min_width,
                max_width: p.max_width,
                _pad: 0,
            },
            &[(1, gx.buffer().unwrap()), (2, out.buffer().unwrap())],
            linear_groups(h as u64),
        )?;
        Ok(out)
    }
}

/// The lane marks of a grey bird's-eye view on `ctx`, in one submission: its 3x3 Sobel
/// derivative along x (replicated border), then [`Recorder::lane_marks`].
pub fn lane_marks(ctx: &Context, birdseye: &Image<u8>, p: &MarkParams) -> Result<Image<u8>> {
    ctx.run(birdseye, |r, i| {
        let gx = r.sobel(i, 1, 0, 3, Border::Replicate)?;
        r.lane_marks(&gx, p)
    })
}
