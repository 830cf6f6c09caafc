//! The MAV line follower on every backend in one run (see `benches/common`), on a 640x360
//! frame pair of the hanging-line rig: the edge branch (one submission), the motion branch
//! (corners, LK both ways, the floor's homography, the warped difference, the mask, Hough;
//! also without matching the pair's exposure, to time that step),
//! the paper's stereo motion branch (plane and parallax, rectification, StereoBM), the
//! fused branch (both and the joint candidate), and the baseline (grey Canny and the longest
//! Hough segment).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use std::time::Duration;
use vehicle_vision::pipelines::mav::baseline::baseline_line;
use vehicle_vision::pipelines::mav::rig::{sequence, Experiment, RigParams};
use vehicle_vision::pipelines::mav::{edge_line, eval, fuse, motion_line, MotionMethod};

mod common;

fn follower(c: &mut Criterion) {
    let ctxs = common::contexts();
    let exp = Experiment::Hanging;
    let frames = sequence(
        exp,
        2026,
        0,
        &RigParams {
            frames: 5,
            ..RigParams::default()
        },
    )
    .unwrap();
    let (prev, cur) = (&frames[0].image, &frames[4].image);
    let p = eval::experiment_params(exp);
    let mut paper = p;
    paper.motion.method = MotionMethod::Stereo;
    let mut unmatched = p;
    unmatched.motion.match_exposure = false;
    let mut g = c.benchmark_group("mav/640x360");
    g.sample_size(10);
    g.warm_up_time(Duration::from_millis(300));
    g.measurement_time(Duration::from_millis(1500));
    for (name, ctx) in &ctxs {
        g.bench_function(BenchmarkId::new(name.as_str(), "edge branch"), |b| {
            b.iter(|| edge_line(ctx, cur, &p.edge, &p.tail).unwrap())
        });
        g.bench_function(BenchmarkId::new(name.as_str(), "motion branch"), |b| {
            b.iter(|| motion_line(ctx, prev, cur, &p, false).unwrap())
        });
        g.bench_function(
            BenchmarkId::new(name.as_str(), "motion, exposure not matched"),
            |b| b.iter(|| motion_line(ctx, prev, cur, &unmatched, false).unwrap()),
        );
        g.bench_function(
            BenchmarkId::new(name.as_str(), "motion, paper's stereo"),
            |b| b.iter(|| motion_line(ctx, prev, cur, &paper, false).unwrap()),
        );
        g.bench_function(BenchmarkId::new(name.as_str(), "fused"), |b| {
            b.iter(|| {
                let e = edge_line(ctx, cur, &p.edge, &p.tail).unwrap();
                let m = motion_line(ctx, prev, cur, &p, true).unwrap();
                fuse(&e, &m, 640, 360, &p.tail)
            })
        });
        g.bench_function(BenchmarkId::new(name.as_str(), "baseline"), |b| {
            b.iter(|| baseline_line(ctx, cur, (p.edge.canny_low, p.edge.canny_high)).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, follower);
criterion_main!(benches);
