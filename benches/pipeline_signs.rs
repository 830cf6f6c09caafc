//! The signs pipeline per 1360x800 GTSDB frame on every backend in one run (see
//! `benches/common`): the candidates (colour stage and region correlations), the
//! proposals, the whole detector with the paper's correlation classifier (the GTSRB crops)
//! and, when `VV_SIGNS_DB` names a folder written by `vv signs db`, with the learned one
//! (also over the first ten report-half frames, 00450..00459); beside the colour-threshold
//! baseline of `vv signs eval`.
//!
//! Needs `VV_DATA_DIR` (default `../shared/data`); without the data it measures nothing.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use std::time::Duration;
use vehicle_vision::pipelines::signs::baseline::Baseline;
use vehicle_vision::pipelines::signs::{SignDatabase, SignDetector, SignParams};
use vehicle_vision::Image;

mod common;

fn signs(c: &mut Criterion) {
    let data = std::path::PathBuf::from(
        std::env::var("VV_DATA_DIR").unwrap_or_else(|_| "../shared/data".into()),
    );
    let Ok(frame) = Image::<[u8; 3]>::open_rgb(data.join("traffic_sign_gtsdb/00300.jpg")) else {
        eprintln!("pipeline_signs: no GTSDB frame under {}", data.display());
        return;
    };
    let seed_db = SignDatabase::load(data.join("traffic_sign_gtsrb")).ok();
    let learned = std::env::var("VV_SIGNS_DB")
        .ok()
        .and_then(|d| SignDatabase::load(d).ok());
    // Frame 00300 alone, and the first ten of the report half (00450..00459): a frame's cost
    // depends on how many red regions it has.
    let report: Vec<Image<[u8; 3]>> = (450..460)
        .filter_map(|i| Image::open_rgb(data.join(format!("traffic_sign_gtsdb/{i:05}.jpg"))).ok())
        .collect();
    let det = SignDetector::new(SignParams::default()).unwrap();
    let base = Baseline::default();
    let mut g = c.benchmark_group("signs/frame 1360x800");
    g.sample_size(10);
    g.warm_up_time(Duration::from_millis(500));
    g.measurement_time(Duration::from_secs(3));
    for (name, ctx) in &common::contexts() {
        g.bench_function(
            BenchmarkId::new(format!("{name} candidates"), "1 frame"),
            |b| b.iter(|| det.candidates(ctx, &frame).unwrap()),
        );
        g.bench_function(
            BenchmarkId::new(format!("{name} proposals"), "1 frame"),
            |b| b.iter(|| det.proposals(ctx, &frame).unwrap()),
        );
        if let Some(db) = &seed_db {
            g.bench_function(
                BenchmarkId::new(format!("{name} detect, correlation classifier"), "1 frame"),
                |b| b.iter(|| det.detect(ctx, &frame, Some(db)).unwrap()),
            );
        }
        if let Some(db) = &learned {
            g.bench_function(
                BenchmarkId::new(format!("{name} detect, learned classifier"), "1 frame"),
                |b| b.iter(|| det.detect(ctx, &frame, Some(db)).unwrap()),
            );
            if !report.is_empty() {
                g.bench_function(
                    BenchmarkId::new(
                        format!("{name} detect, learned classifier"),
                        format!("{} report frames", report.len()),
                    ),
                    |b| {
                        b.iter(|| {
                            for f in &report {
                                det.detect(ctx, f, Some(db)).unwrap();
                            }
                        })
                    },
                );
            }
            g.bench_function(
                BenchmarkId::new(format!("{name} baseline"), "1 frame"),
                |b| b.iter(|| base.detect(ctx, &frame, Some(db), det.params()).unwrap()),
            );
        }
    }
    g.finish();
}

criterion_group!(benches, signs);
criterion_main!(benches);
