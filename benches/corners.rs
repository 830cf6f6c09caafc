//! The `corners` family on every backend in one run (see `benches/common`): Shi-Tomasi and
//! Harris responses plus goodFeaturesToTrack's selection (500 corners, quality 0.01, 10 px)
//! on the first 640x480 frame of OpenCV's stereo rig (tests/fixtures/motion/chess01_a.png).
//! The whole call is timed, frame upload and corner list readback included. OpenCV's figure
//! is timed apart (`scripts/opencv_bench.py`).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use std::time::Duration;
use vehicle_vision::corners::{good_features, CornerParams, Measure, SelectParams};
use vehicle_vision::{Backend, Context, Image};

mod common;

fn frame() -> Image<u8> {
    let p = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/motion/chess01_a.png"
    );
    Image::<u8>::open(p).expect("fixture frame")
}

fn corners(c: &mut Criterion) {
    let mut ctxs = common::contexts();
    ctxs.push((
        "cpu-ref 1 thread".into(),
        Context::with_threads(Backend::Cpu, 1).expect("one thread"),
    ));
    let img = frame();
    let size = format!("{}x{}", img.width(), img.height());
    for (name, measure) in [
        ("min eigenvalue", Measure::MinEigen),
        ("harris", Measure::Harris { k_q16: 2621 }),
    ] {
        let mut g = c.benchmark_group(format!("corners/{name} block 3 + selection"));
        g.throughput(Throughput::Elements(
            img.width() as u64 * img.height() as u64,
        ));
        g.sample_size(10);
        g.warm_up_time(Duration::from_millis(300));
        g.measurement_time(Duration::from_millis(1500));
        let p = CornerParams { block: 3, measure };
        for (backend, ctx) in &ctxs {
            g.bench_function(BenchmarkId::new(backend.as_str(), &size), |b| {
                b.iter(|| good_features(ctx, &img, &p, &SelectParams::default()).unwrap())
            });
        }
        g.finish();
    }
}

criterion_group!(benches, corners);
criterion_main!(benches);
