//! The `flow` family on every backend in one run (see `benches/common`): pyramidal
//! Lucas-Kanade (21x21 windows, 3 levels, 30 iterations or 0.01 px) from the first frame of
//! OpenCV's stereo rig into the second (640x480, tests/fixtures/motion/chess01_*.png), for
//! 500 and 2000 points on a grid. The whole call is timed: both frames uploaded, both
//! pyramids and the derivatives built, the tracks read back. OpenCV's figure is timed apart
//! (`scripts/opencv_bench.py`).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use std::time::Duration;
use vehicle_vision::flow::{track, FlowParams};
use vehicle_vision::Image;

mod common;

fn frame(name: &str) -> Image<u8> {
    let p = format!(
        "{}/tests/fixtures/motion/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    Image::<u8>::open(p).expect("fixture frame")
}

/// `n` points on a regular grid inside the frame (at least 20 px from the border).
pub fn grid(n: usize, w: u32, h: u32) -> Vec<[f32; 2]> {
    let aspect = (w - 40) as f64 / (h - 40) as f64;
    let cols = ((n as f64 * aspect).sqrt().ceil() as usize).max(1);
    let rows = n.div_ceil(cols);
    (0..n)
        .map(|i| {
            let (c, r) = (i % cols, i / cols);
            [
                20.0 + (c as f32 + 0.5) * (w - 40) as f32 / cols as f32,
                20.0 + (r as f32 + 0.5) * (h - 40) as f32 / rows as f32,
            ]
        })
        .collect()
}

fn flow(c: &mut Criterion) {
    let ctxs = common::contexts();
    let (a, b) = (frame("chess01_a.png"), frame("chess01_b.png"));
    let size = format!("{}x{}", a.width(), a.height());
    for n in [500usize, 2000] {
        let pts = grid(n, a.width(), a.height());
        let mut g = c.benchmark_group(format!("flow/LK {n} points, 21x21, 3 levels"));
        g.throughput(Throughput::Elements(n as u64));
        g.sample_size(10);
        g.warm_up_time(Duration::from_millis(300));
        g.measurement_time(Duration::from_millis(2000));
        for (backend, ctx) in &ctxs {
            g.bench_function(BenchmarkId::new(backend.as_str(), &size), |bch| {
                bch.iter(|| track(ctx, &a, &b, &pts, &FlowParams::default()).unwrap())
            });
        }
        g.finish();
    }
}

criterion_group!(benches, flow);
criterion_main!(benches);
