//! # vehicle-vision
//!
//! Bit-exact GPU compute kernels (WGSL through `wgpu`) for the vision of vehicles that follow
//! lines and watch the road. Every kernel has a CPU reference in
//! [`vehicle_vision_cpu`] whose output is bit-identical to the GPU's on every backend: kernels
//! compute in integers or fixed point, host code prepares the tables, reductions are
//! order-independent.
//!
//! ```no_run
//! use vehicle_vision::{morphology, Backend, Context, Image};
//! # fn main() -> vehicle_vision::Result<()> {
//! let ctx = Context::new(Backend::Auto)?; // GPU if any, else the CPU reference
//! let frame = Image::<u8>::open("floor.png")?;
//! let line = morphology::background_compensation(&ctx, &frame, &Default::default())?;
//! line.save("line.png")?;
//! # Ok(()) }
//! ```
//!
//! Chain kernels with a [`Recorder`]: everything recorded runs in one submission and only
//! what you read back ([`Recorder::readback`] for images, [`Recorder::readback_slice`] for
//! [`DeviceBuffer`] lists, `wait` on pending results) comes back to the host. On the CPU
//! reference every call runs at once and the same code gives the same bytes.
//!
//! ```
//! use vehicle_vision::hough::{HoughParams, SegmentParams};
//! use vehicle_vision::{Backend, Context, Image};
//! # fn main() -> vehicle_vision::Result<()> {
//! let ctx = Context::new(Backend::Auto)?;
//! // A dark frame with a bright vertical bar over columns 30..34.
//! let frame = Image::from_fn(64, 48, |x, _| if (30..34).contains(&x) { 220u8 } else { 30 })?;
//! let mut rec = ctx.recorder();
//! let img = rec.upload(&frame)?;
//! let blurred = rec.gaussian_blur(&img, 5, 0.0)?;
//! let edges = rec.canny(&blurred, 50.0, 150.0, false)?;
//! let hough = HoughParams { threshold: 30, ..Default::default() };
//! let segments = rec.hough_segments(&edges, &SegmentParams::new(hough, 20, 2), None)?;
//! let edge_map = rec.readback::<u8>(&edges)?;
//! rec.submit()?; // upload, blur, Canny, Hough, segments and both readbacks: one submission
//! let segments = segments.wait()?;
//! // The bar's two sides, as vertical segments along the whole frame.
//! assert!(segments.len() >= 2);
//! assert!(segments.iter().all(|s| s.x1.abs_diff(s.x2) <= 1 && s.y1.abs_diff(s.y2) >= 40));
//! assert!(edge_map.wait()?.as_slice().contains(&255));
//! # Ok(()) }
//! ```
#![deny(missing_docs)]

// Lets code shared with the benches (src/bench/peers.rs) name this crate as its users do.
extern crate self as vehicle_vision;

pub mod bench;
pub mod buffers;
pub mod canny;
pub mod color;
pub mod context;
pub mod corners;
pub mod correlation;
mod dispatch;
pub mod distance;
pub mod energy;
pub mod filter;
pub mod flow;
pub mod hough;
pub mod lane_marks;
pub mod line_edges;
pub mod morphology;
pub mod pipelines;
pub mod remap;
pub mod shaders;
pub mod snake;
pub mod stereo;
pub mod stream;
pub mod symmetry;

pub use buffers::{DeviceBuffer, DeviceImage, Readback, Recorder, SliceReadback};
pub use context::{
    auto_accepts, auto_choice, software_gpu_allowed, AdapterInfo, Backend, Context, DeviceKind,
    DeviceObjects, ALLOW_SOFTWARE_GPU, MAX_THREADS,
};
pub use vehicle_vision_cpu as cpu;
pub use vehicle_vision_cpu::camera;
pub use vehicle_vision_cpu::epipolar;
pub use vehicle_vision_cpu::{
    image, write_atomic, Border, Error, Image, Pixel, PixelFormat, Result, RgbImage, MAX_SIDE,
};
