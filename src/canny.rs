//! Canny edges on the GPU: `shaders/canny.wgsl`. Equals [`vehicle_vision_cpu::canny`] (and
//! `cv2.Canny` with a 3x3 aperture) byte for byte.
//!
//! Five dispatches, all in one submission: Sobel `dx`, `dy` and the magnitude (replicated
//! border) in one pass; classification (non-maximum suppression, double threshold) with the
//! start of hysteresis; then hysteresis as connected components — union-find over the
//! candidates with `atomicMin`, flagging the roots of strong candidates, and output. Components are unique whatever the order of
//! the atomics, so the edges are too.
//!
//! # Example
//! ```
//! use vehicle_vision::{Backend, Context, Image};
//! # fn main() -> vehicle_vision::Result<()> {
//! let ctx = Context::new(Backend::Auto)?; // a hardware GPU, else the CPU reference
//! // A bright square on a dark ground: its outline is the only edge.
//! let img = Image::from_fn(64, 48, |x, y| if (16..48).contains(&x) && (12..36).contains(&y) { 200 } else { 20 })?;
//! let edges = vehicle_vision::canny::canny(&ctx, &img, 50.0, 150.0, false)?;
//! assert_eq!(edges, vehicle_vision::cpu::canny::canny(&img, 50.0, 150.0, false)?);
//! assert!((15..=16).any(|x| edges.get(x, 20) == Some(255))); // on the left side
//! assert_eq!(edges.get(32, 24), Some(0)); // inside
//! # Ok(()) }
//! ```

use crate::buffers::{DeviceImage, Recorder};
use crate::dispatch::{linear_groups, Kernel};
use crate::{Context, Image, PixelFormat, Result};
use vehicle_vision_cpu::canny as cpu;
pub use vehicle_vision_cpu::canny::{class, CannyThresholds};

const fn k(entry: &'static str) -> Kernel {
    Kernel {
        family: "canny",
        entry,
    }
}
const PACK_GRADIENTS: Kernel = k("pack_gradients");
const LABELS_INIT: Kernel = k("labels_init");
const LABELS_UNION: Kernel = k("labels_union");
const GRADIENTS: Kernel = k("gradients");
const CLASSIFY_LABEL: Kernel = k("classify_label");
const MARK_STRONG: Kernel = k("mark_strong");
const EDGES: Kernel = k("edges");

crate::dispatch::uniform!(
    "canny",
    /// The uniform of `shaders/canny.wgsl`.
    Params {
        width: u32,
        height: u32,
        grad_stride: u32,
        u8_stride: u32,
        low: i32,
        high: i32,
        l2: u32,
        _pad: u32,
    }
);

fn params(w: u32, h: u32, t: CannyThresholds) -> Params {
    Params {
        width: w,
        height: h,
        grad_stride: PixelFormat::I16.stride_words(w),
        u8_stride: PixelFormat::U8.stride_words(w),
        low: t.low,
        high: t.high,
        l2: t.l2 as u32,
        _pad: 0,
    }
}

impl Recorder<'_> {
    /// Non-maximum suppression and double threshold of `i16` gradients: a `u8` image of
    /// [`class`] values (see [`cpu::canny_classes`]).
    pub fn canny_classes(
        &mut self,
        dx: &DeviceImage,
        dy: &DeviceImage,
        t: CannyThresholds,
    ) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::I16, &[("dx", dx), ("dy", dy)])?;
        if let (Some(a), Some(b)) = (dx.cpu::<i16>(), dy.cpu::<i16>()) {
            return Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::canny_classes(a, b, t))?,
            ));
        }
        crate::image::ensure_same_size("dy", dy.dimensions(), "dx", dx.dimensions())?;
        let (w, h) = dx.dimensions();
        let n = w as u64 * h as u64;
        let grads = self.alloc_words("gradient buffer (bytes)", n)?;
        let mags = self.alloc_words("magnitude buffer (bytes)", n)?;
        self.dispatch(
            PACK_GRADIENTS,
            &params(w, h, t),
            &[
                (1, dx.buffer().unwrap()),
                (2, &grads),
                (3, dy.buffer().unwrap()),
                (6, &mags),
            ],
            linear_groups(PixelFormat::U8.stride_words(w) as u64 * h as u64),
        )?;
        let (classes, _, _) = self.classify_label(w, h, t, &grads, &mags)?;
        Ok(classes)
    }

    /// Classes and initialised hysteresis labels from packed gradients and magnitudes.
    fn classify_label(
        &mut self,
        w: u32,
        h: u32,
        t: CannyThresholds,
        grads: &wgpu::Buffer,
        mags: &wgpu::Buffer,
    ) -> Result<(DeviceImage, wgpu::Buffer, wgpu::Buffer)> {
        let classes = self.alloc_image(w, h, PixelFormat::U8)?;
        let (lab, flag) = self.label_buffers(w, h)?;
        self.dispatch(
            CLASSIFY_LABEL,
            &params(w, h, t),
            &[
                (1, grads),
                (2, classes.buffer().unwrap()),
                (4, &lab),
                (5, &flag),
                (7, mags),
            ],
            linear_groups(classes.stride_words() as u64 * h as u64),
        )?;
        Ok((classes, lab, flag))
    }

    /// Hysteresis of a class image: 255 on candidates 8-connected to a strong one.
    pub fn hysteresis(&mut self, classes: &DeviceImage) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::U8, &[("classes", classes)])?;
        if let Some(c) = classes.cpu::<u8>() {
            return Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::hysteresis(c))?,
            ));
        }
        let (w, h) = classes.dimensions();
        let (lab, flag) = self.label_buffers(w, h)?;
        let p = params(
            w,
            h,
            CannyThresholds {
                low: 0,
                high: 0,
                l2: false,
            },
        );
        self.dispatch(
            LABELS_INIT,
            &p,
            &[(1, classes.buffer().unwrap()), (4, &lab), (5, &flag)],
            linear_groups(w as u64 * h as u64),
        )?;
        self.connect(classes, &lab, &flag)
    }

    fn label_buffers(&mut self, w: u32, h: u32) -> Result<(wgpu::Buffer, wgpu::Buffer)> {
        let n = w as u64 * h as u64;
        Ok((
            self.alloc_words("hysteresis labels (bytes)", n)?,
            self.alloc_words("hysteresis flags (bytes)", n)?,
        ))
    }

    /// Union-find over initialised labels, then the edges.
    fn connect(
        &mut self,
        classes: &DeviceImage,
        lab: &wgpu::Buffer,
        flag: &wgpu::Buffer,
    ) -> Result<DeviceImage> {
        let (w, h) = classes.dimensions();
        let out = self.alloc_image(w, h, PixelFormat::U8)?;
        let p = params(
            w,
            h,
            CannyThresholds {
                low: 0,
                high: 0,
                l2: false,
            },
        );
        let c = classes.buffer().unwrap();
        let words = linear_groups(out.stride_words() as u64 * h as u64);
        self.dispatch(LABELS_UNION, &p, &[(1, c), (4, lab)], words)?;
        self.dispatch(MARK_STRONG, &p, &[(1, c), (4, lab), (5, flag)], words)?;
        self.dispatch(
            EDGES,
            &p,
            &[(2, out.buffer().unwrap()), (4, lab), (5, flag)],
            words,
        )?;
        Ok(out)
    }

    /// Canny edges (see [`cpu::canny`]): thresholds `0 <= low <= high` in gradient units,
    /// `l2` for the Euclidean magnitude. 255 on edges, 0 elsewhere.
    pub fn canny(
        &mut self,
        img: &DeviceImage,
        low: f64,
        high: f64,
        l2: bool,
    ) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::U8, &[("img", img)])?;
        let t = CannyThresholds::new(low, high, l2)?;
        if let Some(c) = img.cpu::<u8>() {
            return Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::canny(c, low, high, l2))?,
            ));
        }
        // Fused: gradients and magnitudes in one pass, classes and labels in the next.
        let (w, h) = img.dimensions();
        let n = w as u64 * h as u64;
        let grads = self.alloc_words("gradient buffer (bytes)", n)?;
        let mags = self.alloc_words("magnitude buffer (bytes)", n)?;
        let p = params(w, h, t);
        let words = linear_groups(img.stride_words() as u64 * h as u64);
        self.dispatch(
            GRADIENTS,
            &p,
            &[(1, img.buffer().unwrap()), (2, &grads), (6, &mags)],
            words,
        )?;
        let (classes, lab, flag) = self.classify_label(w, h, t, &grads, &mags)?;
        self.connect(&classes, &lab, &flag)
    }
}

/// Canny edges of a host image on `ctx` (see [`Recorder::canny`]).
pub fn canny(ctx: &Context, img: &Image<u8>, low: f64, high: f64, l2: bool) -> Result<Image<u8>> {
    ctx.run(img, |r, i| r.canny(i, low, high, l2))
}

/// Gaussian blur (`ksize` 3, 5 or 7, sigma from the size) then Canny, in one submission.
pub fn blur_canny(
    ctx: &Context,
    img: &Image<u8>,
    ksize: u32,
    low: f64,
    high: f64,
    l2: bool,
) -> Result<Image<u8>> {
    ctx.run(img, |r, i| {
        let b = r.gaussian_blur(i, ksize, 0.0)?;
        r.canny(&b, low, high, l2)
    })
}
