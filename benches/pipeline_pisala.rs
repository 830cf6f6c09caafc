//! The PISALA pipeline on every backend in one run (see `benches/common`): the whole
//! detector per frame at 176x144 (the rig) and 320x240 (the Pi-car frames), its kernel part
//! (upload, compensation, row scan, readback: one submission) and its host part (RANSAC and
//! fits) timed apart, beside the baseline the evaluation compares it with (black hat, Otsu,
//! largest component, fitLine); and the evaluation's throughput (render + detect + baseline,
//! one suite and board).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use std::time::Duration;
use vehicle_vision::pipelines::pisala::baseline::Baseline;
use vehicle_vision::pipelines::pisala::{eval, rig, LineDetector, LineParams};

mod common;

fn detector(c: &mut Criterion) {
    let ctxs = common::contexts();
    let r = rig::Rig::new(rig::Suite::Nominal, rig::Board::Grey, 0);
    let e = rig::experiments()[80];
    for (w, h) in [(176u32, 144u32), (320, 240)] {
        let mut g = c.benchmark_group(format!("pisala/detector {w}x{h}"));
        g.sample_size(20);
        g.warm_up_time(Duration::from_millis(300));
        g.measurement_time(Duration::from_millis(1000));
        let (frame, cam) = if w == rig::WIDTH {
            (r.frame(&e).image, r.calibrated_camera())
        } else {
            let mut cam = rig::nominal_camera();
            cam.width = w;
            cam.height = h;
            cam.intrinsics.fx *= w as f64 / rig::WIDTH as f64;
            cam.intrinsics.fy = cam.intrinsics.fx;
            cam.intrinsics.cx = (w as f64 - 1.0) / 2.0;
            cam.intrinsics.cy = (h as f64 - 1.0) / 2.0;
            let f = vehicle_vision::cpu::synthetic::floor_line_frame(w, h, 3).unwrap();
            (f.image, cam)
        };
        for (name, ctx) in &ctxs {
            let det = LineDetector::new(ctx, &cam, LineParams::default()).unwrap();
            g.bench_function(
                BenchmarkId::new(format!("{name} kernels"), "1 frame"),
                |b| b.iter(|| det.scan(&[&frame]).unwrap()),
            );
            let cand = det.scan(&[&frame]).unwrap().remove(0);
            g.bench_function(BenchmarkId::new(format!("{name} host"), "1 frame"), |b| {
                b.iter(|| det.fit(&cand))
            });
            let base = Baseline::new(ctx, &cam, &LineParams::default()).unwrap();
            g.bench_function(
                BenchmarkId::new(format!("{name} baseline"), "1 frame"),
                |b| b.iter(|| base.detect(&frame).unwrap()),
            );
            let batch: Vec<_> = (0..16).map(|_| &frame).collect();
            g.throughput(Throughput::Elements(16));
            g.bench_function(
                BenchmarkId::new(format!("{name} whole"), "16 frames"),
                |b| b.iter(|| det.detect_batch(&batch).unwrap()),
            );
            g.throughput(Throughput::Elements(1));
        }
        g.finish();
    }
    let mut g = c.benchmark_group("pisala/evaluation");
    g.sample_size(10);
    g.throughput(Throughput::Elements(165));
    for (name, ctx) in &ctxs {
        g.bench_function(
            BenchmarkId::new(name.as_str(), "nominal grey, 165 frames"),
            |b| {
                b.iter(|| {
                    eval::run_suite(ctx, rig::Suite::Nominal, rig::Board::Grey, 0, &|_| ()).unwrap()
                })
            },
        );
    }
    g.finish();
}

criterion_group!(benches, detector);
criterion_main!(benches);
