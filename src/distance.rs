//! Exact Euclidean distance transform and the IVVI distance emphasis on the GPU:
//! `shaders/distance.wgsl`. Equals [`vehicle_vision_cpu::distance`] exactly (integers only).
//!
//! Two dispatches: one invocation a column (1-D distances), then one a row (Meijster's lower
//! envelope with per-row scratch in device memory). The emphasis table is built on the host
//! and looked up on the GPU, so no square root runs in a shader.
//!
//! # Example
//! ```
//! use vehicle_vision::{Backend, Context, Image};
//! # fn main() -> vehicle_vision::Result<()> {
//! let ctx = Context::new(Backend::Auto)?;
//! // One edge pixel at (10, 5): squared Euclidean distances to it.
//! let edges = Image::from_fn(20, 12, |x, y| if (x, y) == (10, 5) { 255u8 } else { 0 })?;
//! let d2 = vehicle_vision::distance::distance_transform(&ctx, &edges)?;
//! assert_eq!(d2, vehicle_vision::cpu::distance::distance_transform(&edges)?);
//! assert_eq!((d2.get(10, 5), d2.get(13, 9)), (Some(0), Some(25)));
//! # Ok(()) }
//! ```

use crate::buffers::{DeviceImage, Recorder};
use crate::dispatch::{linear_groups, Kernel};
use crate::{Context, Error, Image, PixelFormat, Result};
use vehicle_vision_cpu::distance as cpu;
pub use vehicle_vision_cpu::distance::{DistanceLut, FAR, MAX_DISTANCE_SIDE};

const fn k(entry: &'static str) -> Kernel {
    Kernel {
        family: "distance",
        entry,
    }
}
crate::dispatch::uniform!(
    "distance",
    /// The uniform of `shaders/distance.wgsl`.
    Params {
        width: u32,
        height: u32,
        stride: u32,
        inf: i32,
        n: u32,
        out_stride: u32,
        _p0: u32,
        _p1: u32,
    }
);

const COLUMNS: Kernel = k("columns");
const ROWS: Kernel = k("rows");
const EMPHASIS: Kernel = k("emphasis");
const THRESHOLD_ABS: Kernel = k("threshold_abs");
const CHAMFER_INIT: Kernel = k("chamfer_init");
const CHAMFER_PASS: Kernel = k("chamfer_pass");
const CHAMFER_FINAL: Kernel = k("chamfer_final");

impl Recorder<'_> {
    /// Squared Euclidean distances (`u32`, px²) to the nearest non-zero pixel of `edges`
    /// ([`FAR`] everywhere without one).
    pub fn distance_transform(&mut self, edges: &DeviceImage) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::U8, &[("edges", edges)])?;
        if let Some(e) = edges.cpu::<u8>() {
            return Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::distance_transform(e))?,
            ));
        }
        let (w, h) = edges.dimensions();
        cpu::check_side(w, h)?;
        let n = w as u64 * h as u64;
        let g = self.alloc_words("column distances (bytes)", n)?;
        let s = self.alloc_words("envelope scratch (bytes)", n)?;
        let t = self.alloc_words("envelope scratch (bytes)", n)?;
        let out = self.alloc_image(w, h, PixelFormat::U32)?;
        let p = Params {
            width: w,
            height: h,
            stride: edges.stride_words(),
            inf: (w + h) as i32,
            ..Default::default()
        };
        self.dispatch(
            COLUMNS,
            &p,
            &[(1, edges.buffer().unwrap()), (2, &g)],
            linear_groups(w as u64),
        )?;
        self.dispatch(
            ROWS,
            &p,
            &[(3, &g), (4, out.buffer().unwrap()), (5, &s), (6, &t)],
            linear_groups(h as u64),
        )?;
        Ok(out)
    }

    /// The IVVI emphasis of squared distances through `lut` (see [`DistanceLut`]).
    pub fn distance_emphasis(
        &mut self,
        dist_sq: &DeviceImage,
        lut: &DistanceLut,
    ) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::U32, &[("dist_sq", dist_sq)])?;
        if let Some(d) = dist_sq.cpu::<u32>() {
            return Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::apply_lut(d, lut))?,
            ));
        }
        let (w, h) = dist_sq.dimensions();
        let words = lut.to_words();
        let table = self.upload_slice(&words)?;
        let out = self.alloc_image(w, h, PixelFormat::U8)?;
        self.dispatch(
            EMPHASIS,
            &Params {
                width: w,
                height: h,
                n: words.len() as u32,
                out_stride: out.stride_words(),
                ..Default::default()
            },
            &[
                (7, table.buffer().unwrap()),
                (8, out.buffer().unwrap()),
                (9, dist_sq.buffer().unwrap()),
            ],
            linear_groups(out.stride_words() as u64 * h as u64),
        )?;
        Ok(out)
    }
}

impl Recorder<'_> {
    /// The 3-4 chamfer distance (`u32`, 3 per straight step, 4 per diagonal) to the nearest
    /// non-zero pixel of `edges`; see [`vehicle_vision_cpu::distance::chamfer_transform`].
    pub fn chamfer_transform(&mut self, edges: &DeviceImage) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::U8, &[("edges", edges)])?;
        if let Some(e) = edges.cpu::<u8>() {
            return Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::chamfer_transform(e))?,
            ));
        }
        let (w, h) = edges.dimensions();
        cpu::check_side(w, h)?;
        let out = self.alloc_image(w, h, PixelFormat::U32)?;
        let buf = out.buffer().unwrap();
        let px = linear_groups(w as u64 * h as u64);
        let p = |pass: u32| Params {
            width: w,
            height: h,
            stride: edges.stride_words(),
            n: pass,
            ..Default::default()
        };
        self.dispatch(
            CHAMFER_INIT,
            &p(0),
            &[(1, edges.buffer().unwrap()), (11, buf)],
            px,
        )?;
        for (pass, lines) in [(0, h), (1, w), (2, w + h - 1), (3, w + h - 1)] {
            self.dispatch(
                CHAMFER_PASS,
                &p(pass),
                &[(11, buf)],
                linear_groups(lines as u64),
            )?;
        }
        self.dispatch(CHAMFER_FINAL, &p(0), &[(11, buf)], px)?;
        Ok(out)
    }

    /// The mask (255/0) of pixels of an `i16` response with `|response| > threshold`.
    pub fn threshold_abs(&mut self, response: &DeviceImage, threshold: i32) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::I16, &[("response", response)])?;
        if let Some(r) = response.cpu::<i16>() {
            return Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::threshold_abs(r, threshold))?,
            ));
        }
        if threshold < 0 {
            return Err(Error::invalid("threshold", "must be >= 0"));
        }
        let (w, h) = response.dimensions();
        let out = self.alloc_image(w, h, PixelFormat::U8)?;
        self.dispatch(
            THRESHOLD_ABS,
            &Params {
                width: w,
                height: h,
                stride: response.stride_words(),
                n: threshold as u32,
                out_stride: out.stride_words(),
                ..Default::default()
            },
            &[(8, out.buffer().unwrap()), (10, response.buffer().unwrap())],
            linear_groups(out.stride_words() as u64 * h as u64),
        )?;
        Ok(out)
    }

    /// The IVVI vehicle energy's edge distance images: squared distances to the nearest pixel
    /// with `|gv| > tv` (Dv) and `|gh| > th` (Dh), left on the device.
    pub fn edge_distances(
        &mut self,
        gv: &DeviceImage,
        gh: &DeviceImage,
        tv: i32,
        th: i32,
    ) -> Result<(DeviceImage, DeviceImage)> {
        crate::image::ensure_same_size("gh", gh.dimensions(), "gv", gv.dimensions())?;
        let mv = self.threshold_abs(gv, tv)?;
        let mh = self.threshold_abs(gh, th)?;
        Ok((self.distance_transform(&mv)?, self.distance_transform(&mh)?))
    }
}

/// Dv and Dh of host gradients, in one submission.
pub fn edge_distances(
    ctx: &Context,
    gv: &Image<i16>,
    gh: &Image<i16>,
    tv: i32,
    th: i32,
) -> Result<(Image<u32>, Image<u32>)> {
    let mut rec = ctx.recorder();
    let (a, b) = (rec.upload(gv)?, rec.upload(gh)?);
    let (dv, dh) = rec.edge_distances(&a, &b, tv, th)?;
    let (rv, rh) = (rec.readback::<u32>(&dv)?, rec.readback::<u32>(&dh)?);
    rec.submit()?;
    Ok((rv.wait()?, rh.wait()?))
}

/// Squared distance transform of a host edge image on `ctx`.
pub fn distance_transform(ctx: &Context, edges: &Image<u8>) -> Result<Image<u32>> {
    ctx.run(edges, |r, i| r.distance_transform(i))
}

/// 3-4 chamfer distance transform of a host edge image on `ctx`.
pub fn chamfer_transform(ctx: &Context, edges: &Image<u8>) -> Result<Image<u32>> {
    ctx.run(edges, |r, i| r.chamfer_transform(i))
}

/// Distance transform then emphasis, in one submission.
pub fn distance_emphasis(ctx: &Context, edges: &Image<u8>, lut: &DistanceLut) -> Result<Image<u8>> {
    ctx.run(edges, |r, i| {
        let d = r.distance_transform(i)?;
        r.distance_emphasis(&d, lut)
    })
}
