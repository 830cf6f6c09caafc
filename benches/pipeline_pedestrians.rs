//! The pedestrians pipeline on every backend in one run (see `benches/common`): a 640x480
//! stereo pair of the synthetic street (report seed 2026, frame 5) through the whole detector
//! (StereoBM, band and ground masks, Sobel, four symmetry accumulators, the snake field, the
//! candidates, the snakes) and the monocular detector (the paper's symmetry, and the HOG
//! proposals of `PedestrianParams::monocular`), beside the HOG baseline on the same left
//! frame; and the snakes alone: 32 contours of 40 points for 100 iterations in one
//! dispatch (the `snake` family's case, in `benches/snake.rs`).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use std::time::Duration;
use vehicle_vision::pipelines::pedestrians::{
    baseline, detect_pedestrians, detect_pedestrians_rgb, rig, PedestrianParams,
};
use vehicle_vision::RgbImage;

mod common;

fn pedestrians(c: &mut Criterion) {
    let st = rig::street(2026);
    let fr = rig::render(&st, 5).unwrap();
    let cam = rig::rig_camera();
    let p = PedestrianParams::default();
    let mono = PedestrianParams::monocular();
    let rgb = RgbImage::from_vec(
        640,
        480,
        fr.left.as_slice().iter().map(|&v| [v, v, v]).collect(),
    )
    .unwrap();
    let mut g = c.benchmark_group("pedestrians/street pair 640x480");
    g.sample_size(10);
    g.warm_up_time(Duration::from_millis(500));
    g.measurement_time(Duration::from_secs(3));
    for (name, ctx) in &common::contexts() {
        g.bench_function(BenchmarkId::new(format!("{name} stereo"), "1 frame"), |b| {
            b.iter(|| detect_pedestrians(ctx, &fr.left, Some(&fr.right), &cam, &p).unwrap())
        });
        g.bench_function(BenchmarkId::new(format!("{name} mono"), "1 frame"), |b| {
            b.iter(|| detect_pedestrians(ctx, &fr.left, None, &cam, &p).unwrap())
        });
        g.bench_function(
            BenchmarkId::new(format!("{name} mono, HOG proposals"), "1 frame"),
            |b| b.iter(|| detect_pedestrians_rgb(ctx, &rgb, None, &cam, &mono).unwrap()),
        );
    }
    g.bench_function(BenchmarkId::new("baseline (HOG + SVM)", "1 frame"), |b| {
        b.iter(|| baseline::detect(&rgb, &Default::default()).unwrap())
    });
    g.finish();
}

criterion_group!(benches, pedestrians);
criterion_main!(benches);
