//! Pipelines: host code that chains the kernel families into the detectors the reference
//! papers describe. A pipeline holds no shader of its own.

pub mod lanes;
pub mod mav;
pub mod pedestrians;
pub mod pisala;
pub mod signs;
pub mod vehicles;
