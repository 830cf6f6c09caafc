//! # vehicle-vision-cpu
//!
//! The CPU reference of [vehicle-vision](https://docs.rs/vehicle-vision): image and parameter
//! types, host-side tables, and one reference kernel per GPU kernel. Every function here gives
//! output bit-identical to the matching WGSL compute shader on every backend; it is also the
//! embedded default where no GPU adapter exists, so it is written to be fast.
//!
//! This crate has no `wgpu` dependency; the GPU crate re-exports all of its types.
#![deny(missing_docs)]

pub mod border;
pub mod camera;
pub mod canny;
pub mod color;
pub mod corners;
pub mod correlation;
pub mod distance;
pub mod energy;
pub mod epipolar;
pub mod error;
pub mod filter;
pub mod flow;
pub mod hough;
pub mod image;
pub mod lane_marks;
pub mod line_edges;
pub mod morphology;
pub mod par;
pub mod remap;
pub mod snake;
pub mod stereo;
pub mod symmetry;
pub mod synthetic;

pub use border::Border;
pub use error::{Error, Result};
pub use image::{write_atomic, Image, Pixel, PixelFormat, RgbImage, MAX_SIDE};
