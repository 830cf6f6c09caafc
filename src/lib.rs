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
//! what you [`Recorder::readback`] comes back to the host.
#![deny(missing_docs)]

// Lets code shared with the benches (src/bench/peers.rs) name this crate as its users do.
extern crate self as vehicle_vision;

pub mod bench;
pub mod buffers;
pub mod canny;
pub mod color;
pub mod context;
pub mod correlation;
mod dispatch;
pub mod distance;
pub mod energy;
pub mod filter;
pub mod hough;
pub mod line_edges;
pub mod morphology;
pub mod pipelines;
pub mod remap;
pub mod shaders;
pub mod stereo;
pub mod symmetry;

pub use buffers::{DeviceImage, Readback, Recorder};
pub use context::{
    auto_accepts, auto_choice, software_gpu_allowed, AdapterInfo, Backend, Context, DeviceKind,
    ALLOW_SOFTWARE_GPU,
};
pub use vehicle_vision_cpu as cpu;
pub use vehicle_vision_cpu::camera;
pub use vehicle_vision_cpu::{
    image, Border, Error, Image, Pixel, PixelFormat, Result, RgbImage, MAX_SIDE,
};
