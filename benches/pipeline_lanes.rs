//! The lanes pipeline per frame on every backend in one run (see `benches/common`): a LaneNet
//! TuSimple frame (1280x720; bird's-eye view 320x600, marks, Hough) with the camera
//! auto-calibrated on the set's design half, beside the Canny + Hough baseline; and on the
//! CPU reference with the per-frame pitch (`detect_repitched`).
//!
//! Needs `VV_DATA_DIR` (default `../shared/data`); without the data it measures nothing.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use std::time::Duration;
use vehicle_vision::pipelines::lanes::eval::{design_camera, grey_frames, load_set};
use vehicle_vision::pipelines::lanes::{baseline, LaneDetector, LaneParams};
use vehicle_vision::{Context, Image};

mod common;

fn lanes(c: &mut Criterion) {
    let data = std::path::PathBuf::from(
        std::env::var("VV_DATA_DIR").unwrap_or_else(|_| "../shared/data".into()),
    );
    let Ok(set) = load_set(&data.join("lane_tusimple_lanenet")) else {
        eprintln!("pipeline_lanes: no LaneNet frames under {}", data.display());
        return;
    };
    let grays = grey_frames(&set).unwrap();
    let refs: Vec<&Image<u8>> = grays.iter().collect();
    let p = LaneParams::default();
    let cam = design_camera(&Context::cpu(), &set, &refs, None, &p).unwrap();
    let frame = &grays[grays.len() - 1];
    let mut g = c.benchmark_group(format!(
        "lanes/TuSimple frame {}x{}",
        frame.width(),
        frame.height()
    ));
    g.sample_size(10);
    g.warm_up_time(Duration::from_millis(500));
    g.measurement_time(Duration::from_secs(3));
    for (name, ctx) in &common::contexts() {
        let det = LaneDetector::new(ctx, &cam, p).unwrap();
        g.bench_function(BenchmarkId::new(format!("{name} detect"), "1 frame"), |b| {
            b.iter(|| det.detect(frame).unwrap())
        });
    }
    // With the per-frame pitch of the evaluation: a second pass through a new bird's-eye map
    // when the frame's vanishing point is more than 0.3° off (CPU reference).
    let cpu = Context::cpu();
    let det = LaneDetector::new(&cpu, &cam, p).unwrap();
    g.bench_function(
        BenchmarkId::new("cpu-ref detect_repitched", "1 frame"),
        |b| b.iter(|| det.detect_repitched(frame, 0.3).unwrap()),
    );
    let bp = baseline::BaselineParams::default();
    g.bench_function(
        BenchmarkId::new("baseline (Canny + Hough)", "1 frame"),
        |b| b.iter(|| baseline::detect(frame, &bp).unwrap()),
    );
    g.finish();
}

criterion_group!(benches, lanes);
criterion_main!(benches);
