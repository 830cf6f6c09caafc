//! The `flow` family on every backend in one run (see `benches/common`): pyramidal
//! Lucas-Kanade (21x21 windows, 3 levels, 30 iterations or 0.01 px) from the first frame of
//! OpenCV's stereo rig into the second (640x480, tests/fixtures/motion/chess01_*.png), for
//! 500 and 2000 points on a grid. The whole call is timed: both frames uploaded, both
//! pyramids and the derivatives built, the tracks read back. OpenCV's figure is timed apart
//! (`scripts/opencv_bench.py`).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use std::time::Duration;
use vehicle_vision::epipolar::{ransac, RansacParams};
use vehicle_vision::flow::{track, FlowParams};
use vehicle_vision::{Backend, Context, Image};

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

/// `n` matches of a two-camera scene (f = 700 px, 0.8 m baseline, depths 3 to 15 m),
/// noise 0.5 px, 30% of them random: the recipe `scripts/opencv_bench.py` times OpenCV on.
pub fn two_view(n: usize) -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
    use glam::{DQuat, DVec3};
    let mut s = 0x2545_f491_4f6c_dd1du64;
    let mut u = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let rot = DQuat::from_scaled_axis(DVec3::new(0.03, -0.05, 0.02));
    let t = DVec3::new(0.8, 0.1, 0.1);
    let k = |p: DVec3| [320.0 + 700.0 * p.x / p.z, 240.0 + 700.0 * p.y / p.z];
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for i in 0..n {
        let p = DVec3::new(8.0 * u() - 4.0, 6.0 * u() - 3.0, 3.0 + 12.0 * u());
        let mut pa = k(p);
        let mut pb = k(rot * p + t);
        for v in pa.iter_mut().chain(pb.iter_mut()) {
            // A triangular approximation of Gaussian noise, sigma 0.5 px.
            *v += (u() + u() + u() - 1.5) * 0.5 * 2.0;
        }
        if i < n * 3 / 10 {
            pb = [640.0 * u(), 480.0 * u()];
        }
        a.push(pa);
        b.push(pb);
    }
    (a, b)
}

fn flow(c: &mut Criterion) {
    let mut ctxs = common::contexts();
    ctxs.push((
        "cpu-ref 1 thread".into(),
        Context::with_threads(Backend::Cpu, 1).expect("one thread"),
    ));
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
    let (ma, mb) = two_view(500);
    let mut g = c.benchmark_group("flow/RANSAC F, 500 matches (30% outliers)");
    g.sample_size(10);
    g.warm_up_time(Duration::from_millis(300));
    g.measurement_time(Duration::from_millis(1500));
    g.bench_function(BenchmarkId::new("host", "500"), |bch| {
        bch.iter(|| ransac(&ma, &mb, &RansacParams::default()).unwrap())
    });
    g.finish();
}

criterion_group!(benches, flow);
criterion_main!(benches);
