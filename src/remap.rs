//! Remapping, bird's-eye views, undistortion and perspective warps on the GPU:
//! `shaders/remap.wgsl`. Equals [`vehicle_vision_cpu::remap`] byte for byte, and
//! `cv2.remap(src, map16, frac, cv2.INTER_LINEAR, ...)` for OpenCV's fixed-point maps.
//!
//! Maps are built once on the host ([`birdseye_map`], [`undistort_map`], [`perspective_map`]
//! from the camera model in [`vehicle_vision_cpu::camera`]), uploaded once
//! ([`Recorder::upload_map`]) and reused for every frame. [`valid_mask`] says where maps see
//! their source, from the maps alone.
//!
//! # Example
//! ```
//! use vehicle_vision::remap::{remap, Interp, RemapBorder, RemapMap};
//! use vehicle_vision::{Backend, Context, Image};
//! use glam::DVec2;
//! # fn main() -> vehicle_vision::Result<()> {
//! let ctx = Context::new(Backend::Auto)?;
//! let img = Image::from_fn(32, 24, |x, y| (x * 8 + y) as u8)?;
//! // A map that shifts the image 3 px to the left (each output pixel reads x + 3).
//! let map = RemapMap::from_fn(32, 24, |x, y| Some(DVec2::new(x as f64 + 3.0, y as f64)))?;
//! let out = remap(&ctx, &img, &map, Interp::Bilinear, RemapBorder::Constant(0))?;
//! assert_eq!(out.get(5, 10), img.get(8, 10));
//! assert_eq!(out.get(30, 10), Some(0)); // read from outside the image
//! # Ok(()) }
//! ```

use crate::buffers::{DeviceBuffer, DeviceImage, Recorder};
use crate::dispatch::{linear_groups, Kernel};
use crate::{Context, Error, Image, PixelFormat, Result};
use std::sync::Arc;
use vehicle_vision_cpu::remap as cpu;
pub use vehicle_vision_cpu::remap::{
    birdseye_map, perspective_map, undistort_map, valid_mask, BirdseyeRegion, Interp, RemapBorder,
    RemapMap,
};

crate::dispatch::uniform!(
    "remap",
    /// The uniform of `shaders/remap.wgsl`.
    Params {
        src_w: u32,
        src_h: u32,
        src_stride: u32,
        out_w: u32,
        out_h: u32,
        out_stride: u32,
        interp: u32,
        border: u32,
        value: u32,
        _p0: u32,
        _p1: u32,
        _p2: u32,
    }
);

const REMAP: Kernel = Kernel {
    family: "remap",
    entry: "remap",
};

/// A remap table where the context's kernels run: uploaded once, used for every frame.
#[derive(Clone)]
pub struct DeviceMap {
    width: u32,
    height: u32,
    storage: MapStorage,
}

#[derive(Clone)]
enum MapStorage {
    Gpu(DeviceBuffer<u32>),
    Cpu(Arc<RemapMap>),
}

impl DeviceMap {
    /// Output width, pixels.
    pub fn width(&self) -> u32 {
        self.width
    }
    /// Output height, pixels.
    pub fn height(&self) -> u32 {
        self.height
    }
}

impl Recorder<'_> {
    /// Uploads a remap table (8 bytes a pixel on a GPU) for [`Recorder::remap`]; upload it
    /// once and reuse it for every frame (on a GPU the copy happens at the context's next submission).
    pub fn upload_map(&mut self, map: &RemapMap) -> Result<DeviceMap> {
        let storage = if self.is_gpu() {
            MapStorage::Gpu(self.upload_slice(&map.to_words())?)
        } else {
            MapStorage::Cpu(Arc::new(map.clone()))
        };
        Ok(DeviceMap {
            width: map.width(),
            height: map.height(),
            storage,
        })
    }

    /// `dst(x, y) = img(map(x, y))` (see [`cpu::remap`]); the output has the map's size.
    pub fn remap(
        &mut self,
        img: &DeviceImage,
        map: &DeviceMap,
        interp: Interp,
        border: RemapBorder,
    ) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::U8, &[("img", img)])?;
        match (&map.storage, img.cpu::<u8>()) {
            (MapStorage::Cpu(m), Some(c)) => Ok(DeviceImage::from_cpu(
                self.ctx.install(|| cpu::remap(c, m, interp, border))?,
            )),
            (MapStorage::Gpu(buf), None) => {
                let out = self.alloc_image(map.width, map.height, PixelFormat::U8)?;
                let (bcode, value) = match border {
                    RemapBorder::Constant(v) => (0, v as u32),
                    RemapBorder::Replicate => (1, 0),
                };
                let icode = match interp {
                    Interp::Nearest => 0,
                    Interp::Bilinear => 1,
                };
                self.dispatch(
                    REMAP,
                    &Params {
                        src_w: img.width(),
                        src_h: img.height(),
                        src_stride: img.stride_words(),
                        out_w: map.width,
                        out_h: map.height,
                        out_stride: out.stride_words(),
                        interp: icode,
                        border: bcode,
                        value,
                        ..Default::default()
                    },
                    &[
                        (1, img.buffer().unwrap()),
                        (2, out.buffer().unwrap()),
                        (3, buf.buffer().unwrap()),
                    ],
                    linear_groups(out.stride_words() as u64 * map.height as u64),
                )?;
                Ok(out)
            }
            _ => Err(Error::invalid("map", "the map belongs to another backend")),
        }
    }

    /// Bird's-eye view through a map from [`birdseye_map`]: bilinear, black outside the image.
    pub fn birdseye(&mut self, img: &DeviceImage, map: &DeviceMap) -> Result<DeviceImage> {
        self.remap(img, map, Interp::Bilinear, RemapBorder::Constant(0))
    }
}

/// Remaps a host image on `ctx` in one submission (the map is uploaded for this call; upload
/// it once with [`Recorder::upload_map`] and use [`Recorder::remap`] for a stream of frames).
pub fn remap(
    ctx: &Context,
    img: &Image<u8>,
    map: &RemapMap,
    interp: Interp,
    border: RemapBorder,
) -> Result<Image<u8>> {
    ctx.run(img, |r, i| {
        let m = r.upload_map(map)?;
        r.remap(i, &m, interp, border)
    })
}

/// Perspective warp of a host image: `h` maps source pixels to output pixels
/// (`cv2.warpPerspective`'s convention), bilinear, constant border.
pub fn warp_perspective(
    ctx: &Context,
    img: &Image<u8>,
    h: glam::DMat3,
    width: u32,
    height: u32,
    border: RemapBorder,
) -> Result<Image<u8>> {
    let map = perspective_map(h, width, height)?;
    remap(ctx, img, &map, Interp::Bilinear, border)
}
