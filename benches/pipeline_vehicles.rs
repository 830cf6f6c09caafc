//! The vehicles pipeline per KITTI frame (frame 000007, 1242x375) on every backend in one
//! run (see `benches/common`): the whole detector (pyramid, maps, tables, coarse grid, niche
//! searches) beside the shadow baseline of `vv vehicles eval`; and the detector on a 640x480
//! rendered rear.
//!
//! Needs `VV_DATA_DIR` (default `../shared/data`); without the data it measures nothing.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use std::time::Duration;
use vehicle_vision::pipelines::vehicles::eval::{kitti_camera, load_kitti};
use vehicle_vision::pipelines::vehicles::{baseline, detect_vehicles, VehicleParams};
use vehicle_vision::Image;

mod common;

fn vehicles(c: &mut Criterion) {
    let data = std::path::PathBuf::from(
        std::env::var("VV_DATA_DIR").unwrap_or_else(|_| "../shared/data".into()),
    );
    let Ok(frames) = load_kitti(&data.join("vehicle_kitti_tiny")) else {
        eprintln!(
            "pipeline_vehicles: no KITTI frames under {}",
            data.display()
        );
        return;
    };
    let f = &frames[7.min(frames.len() - 1)];
    let gray = vehicle_vision::cpu::color::to_gray(&Image::<[u8; 3]>::open_rgb(&f.image).unwrap())
        .unwrap();
    let cam = kitti_camera(f.intrinsics, gray.width(), gray.height());
    let p = VehicleParams::default();
    let bp = baseline::BaselineParams::default();
    let mut g = c.benchmark_group(format!(
        "vehicles/KITTI frame {}x{}",
        gray.width(),
        gray.height()
    ));
    g.sample_size(10);
    g.warm_up_time(Duration::from_millis(500));
    g.measurement_time(Duration::from_secs(3));
    for (name, ctx) in &common::contexts() {
        g.bench_function(BenchmarkId::new(format!("{name} detect"), "1 frame"), |b| {
            b.iter(|| detect_vehicles(ctx, &gray, &cam, &p).unwrap())
        });
    }
    g.bench_function(BenchmarkId::new("baseline (shadow)", "1 frame"), |b| {
        b.iter(|| baseline::detect(&gray, &cam, &bp).unwrap())
    });
    g.finish();
}

/// The whole detector on a 640x480 rendered road frame with one vehicle rear.
fn rendered(c: &mut Criterion) {
    use rand::SeedableRng;
    use vehicle_vision::pipelines::vehicles::rig::{render_rear, road_camera};
    let cam = road_camera(640, 480);
    let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
    let (img, _) = render_rear(&mut rng, &cam).unwrap();
    let p = VehicleParams::default();
    let mut g = c.benchmark_group("vehicles/rendered rear 640x480");
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(3));
    for (name, ctx) in &common::contexts() {
        g.bench_function(BenchmarkId::new(name.as_str(), "1 frame"), |b| {
            b.iter(|| detect_vehicles(ctx, &img, &cam, &p).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, vehicles, rendered);
criterion_main!(benches);
