//! Shi-Tomasi and Harris corners on the GPU (`shaders/corners.wgsl`): the block response of
//! Sobel gradients, its maximum and goodFeaturesToTrack's candidates in one submission, then
//! the total-order sort and spacing on the host. Equals [`vehicle_vision_cpu::corners`]
//! exactly (responses, and the corner list in order); see there for the units and the rule.
//!
//! OpenCV's defaults (`goodFeaturesToTrack`: quality 0.01, block 3, minimum eigenvalue) are
//! [`CornerParams::default`] and [`SelectParams::default`] (which also sets 500 corners at
//! least 10 px apart, the `vv corners` defaults).
//!
//! # Example
//! ```
//! use vehicle_vision::corners::{good_features, CornerParams, SelectParams};
//! use vehicle_vision::{Backend, Context, Image};
//! # fn main() -> vehicle_vision::Result<()> {
//! let ctx = Context::new(Backend::Auto)?;
//! // A checkerboard of 8 px squares: corners where four squares meet.
//! let img = Image::<u8>::from_fn(64, 48, |x, y| if (x / 8 + y / 8) % 2 == 0 { 40 } else { 210 })?;
//! let found = good_features(&ctx, &img, &CornerParams::default(), &SelectParams::default())?;
//! assert!(!found.is_empty());
//! for c in &found {
//!     let near = |v: u32| (v as i64 + 4).rem_euclid(8) as i64 - 4;
//!     assert!(near(c.x).abs() <= 1 && near(c.y).abs() <= 1, "{c:?}");
//! }
//! # Ok(()) }
//! ```

use crate::buffers::{DeviceBuffer, DeviceImage, Recorder, SliceReadback};
use crate::dispatch::{linear_groups, Kernel};
use crate::{Border, Context, Image, PixelFormat, Result};
use vehicle_vision_cpu::corners as cpu;
pub use vehicle_vision_cpu::corners::{
    space, Corner, CornerParams, Measure, SelectParams, MAX_BLOCK,
};

const RESPONSE: Kernel = Kernel {
    family: "corners",
    entry: "response",
};
const MAXIMUM: Kernel = Kernel {
    family: "corners",
    entry: "maximum",
};
const CANDIDATES: Kernel = Kernel {
    family: "corners",
    entry: "candidates",
};

crate::dispatch::uniform!(
    "corners",
    /// The uniform of `shaders/corners.wgsl`.
    Params {
        width: u32,
        height: u32,
        stride16: u32,
        block: u32,
        measure: u32,
        k_q16: u32,
        quality_q16: u32,
        capacity: u32,
    }
);

fn uniforms(w: u32, h: u32, p: &CornerParams, quality_q16: u32) -> Params {
    Params {
        width: w,
        height: h,
        stride16: PixelFormat::I16.stride_words(w),
        block: p.block,
        measure: p.measure.code(),
        k_q16: p.measure.k_q16(),
        quality_q16,
        capacity: capacity(w, h),
    }
}

/// Candidate slots: every pixel off the outer rows and columns (plateaus can all qualify).
fn capacity(w: u32, h: u32) -> u32 {
    w.saturating_sub(2) * h.saturating_sub(2)
}

/// The candidates of one frame on their way back: `wait` gives them with the maximum.
pub struct PendingCandidates {
    inner: PendingInner,
    width: u32,
}

enum PendingInner {
    Cpu(Vec<Corner>),
    Gpu(SliceReadback<u32>),
}

impl PendingCandidates {
    /// The candidates, in [`cpu::sort_candidates`] order (after the submission).
    pub fn wait(self) -> Result<Vec<Corner>> {
        let mut c = match self.inner {
            PendingInner::Cpu(c) => c,
            PendingInner::Gpu(rb) => {
                let v = rb.wait()?;
                let n = (v[0] as usize).min((v.len() - 1) / 2);
                (0..n)
                    .map(|i| Corner {
                        x: v[1 + 2 * i] % self.width,
                        y: v[1 + 2 * i] / self.width,
                        score: v[2 + 2 * i],
                    })
                    .collect()
            }
        };
        cpu::sort_candidates(&mut c, self.width);
        Ok(c)
    }
}

impl Recorder<'_> {
    /// The corner response (`u32`) of an 8-bit image: its 3x3 Sobel gradients (reflect-101)
    /// summed over the block; see [`cpu::response`].
    pub fn corner_response(&mut self, img: &DeviceImage, p: &CornerParams) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::U8, &[("img", img)])?;
        p.validate()?;
        if let Some(c) = img.cpu::<u8>() {
            return Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::response(c, p))?,
            ));
        }
        let dx = self.sobel(img, 1, 0, 3, Border::Reflect101)?;
        let dy = self.sobel(img, 0, 1, 3, Border::Reflect101)?;
        let (w, h) = img.dimensions();
        let out = self.alloc_image(w, h, PixelFormat::U32)?;
        self.dispatch(
            RESPONSE,
            &uniforms(w, h, p, 1),
            &[
                (1, dx.buffer().unwrap()),
                (2, dy.buffer().unwrap()),
                (3, out.buffer().unwrap()),
            ],
            linear_groups(w as u64 * h as u64),
        )?;
        Ok(out)
    }

    /// goodFeaturesToTrack's candidates of a response image (above `quality` times its
    /// maximum, local maxima of 3x3, off the outer rows and columns); they come back after
    /// the submission, sorted.
    pub fn corner_candidates(
        &mut self,
        resp: &DeviceImage,
        sel: &SelectParams,
    ) -> Result<PendingCandidates> {
        self.check_inputs(PixelFormat::U32, &[("resp", resp)])?;
        let q = sel.quality_q16()?;
        let width = resp.width();
        if let Some(r) = resp.cpu::<u32>() {
            let (_, c) = self.ctx.install(|| cpu::candidates(r, q));
            return Ok(PendingCandidates {
                inner: PendingInner::Cpu(c),
                width,
            });
        }
        let (w, h) = resp.dimensions();
        let u = uniforms(w, h, &CornerParams::default(), q);
        let maxv: DeviceBuffer<u32> = self.alloc_slice("corner maximum (bytes)", 1)?;
        let list: DeviceBuffer<u32> =
            self.alloc_slice("corner candidates (bytes)", 1 + 2 * u.capacity as usize)?;
        let groups = linear_groups(w as u64 * h as u64);
        let r = resp.buffer().unwrap();
        let (m, l) = (maxv.buffer().unwrap(), list.buffer().unwrap());
        self.dispatch(MAXIMUM, &u, &[(4, r), (5, m)], groups)?;
        self.dispatch(CANDIDATES, &u, &[(4, r), (5, m), (6, l)], groups)?;
        Ok(PendingCandidates {
            inner: PendingInner::Gpu(self.readback_slice(&list)?),
            width,
        })
    }
}

/// The corner response of a host image on `ctx` (see [`cpu::response`] for the units).
pub fn response(ctx: &Context, img: &Image<u8>, p: &CornerParams) -> Result<Image<u32>> {
    ctx.run(img, |r, i| r.corner_response(i, p))
}

/// The corners of `img`, strongest first, as OpenCV's goodFeaturesToTrack selects them
/// (empty on a flat image); one submission, then the sort and spacing on the host.
pub fn good_features(
    ctx: &Context,
    img: &Image<u8>,
    p: &CornerParams,
    sel: &SelectParams,
) -> Result<Vec<Corner>> {
    sel.validate()?;
    p.validate()?;
    let mut rec = ctx.recorder();
    let input = rec.upload(img)?;
    let resp = rec.corner_response(&input, p)?;
    let pending = rec.corner_candidates(&resp, sel)?;
    rec.submit()?;
    let sorted = pending.wait()?;
    Ok(cpu::space(&sorted, img.width(), img.height(), sel))
}
