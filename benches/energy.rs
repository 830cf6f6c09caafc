//! The `energy` family on every backend in one run (see `benches/common`): the energies of
//! random populations of 64, 1,024, 16,384 and 262,144 individuals over the maps of a
//! 640x480 frame (tables built once; each iteration uploads the population and reads back
//! the energies, as a generation of the genetic search does) and the table build itself. The
//! whole vehicle detector is timed in `benches/pipeline_vehicles.rs`.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use rand::{Rng, SeedableRng};
use std::time::Duration;
use vehicle_vision::energy::{EnergyMaps, Individual, Weights};
use vehicle_vision::Image;

mod common;

fn maps(w: u32, h: u32) -> EnergyMaps {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
    let mut img = |w: u32| Image::from_fn(w, h, |_, _| rng.random::<u8>()).unwrap();
    let (gray, gv, gh, dv, dh) = (img(w), img(w), img(w), img(w), img(w));
    let mut rng = rand_pcg::Pcg64::seed_from_u64(6);
    let mut votes = || Image::from_fn(2 * w - 1, h, |_, _| rng.random_range(0..20u32)).unwrap();
    let (sv, sh) = (votes(), votes());
    EnergyMaps {
        gray,
        gv,
        gh,
        dv,
        dh,
        sv,
        sh,
    }
}

fn energy(c: &mut Criterion) {
    let ctxs = common::contexts();
    let (w, h) = (640u32, 480u32);
    let m = maps(w, h);
    let weights = Weights::default();
    let mut g = c.benchmark_group("energy/tables 640x480");
    g.sample_size(10);
    for (name, ctx) in &ctxs {
        g.bench_function(BenchmarkId::new(name.as_str(), "build"), |b| {
            b.iter(|| vehicle_vision::energy::energy_tables(ctx, &m).unwrap())
        });
    }
    g.finish();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
    for n in [64usize, 1_024, 16_384, 262_144] {
        let pop: Vec<Individual> = (0..n)
            .map(|_| {
                let bw = rng.random_range(20..200);
                let bh = rng.random_range(20..150);
                let m = rng.random_range(2..bh);
                Individual {
                    x: rng.random_range(0..w as i32 - bw),
                    y: rng.random_range(0..h as i32 - bh),
                    w: bw,
                    h: bh,
                    t: rng.random_range(1..m),
                    m,
                    roof: rng.random_range(0..bw / 4),
                }
            })
            .collect();
        let mut g = c.benchmark_group(format!("energy/population {n}"));
        g.throughput(Throughput::Elements(n as u64));
        g.sample_size(10);
        g.warm_up_time(Duration::from_millis(300));
        g.measurement_time(Duration::from_millis(1500));
        for (name, ctx) in &ctxs {
            let t = vehicle_vision::energy::energy_tables(ctx, &m).unwrap();
            g.bench_function(BenchmarkId::new(name.as_str(), n), |b| {
                b.iter(|| t.energies(ctx, &pop, &weights).unwrap())
            });
        }
        g.finish();
    }
}

criterion_group!(benches, energy);
criterion_main!(benches);
