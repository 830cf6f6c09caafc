//! The criterion side of the shared case registry (`vehicle_vision::bench`): every case of a
//! family on every backend — Vulkan, GL where present, the CPU reference — and imageproc where
//! it has the operation, in one run. Kernel time only (input on the device, output left there);
//! `vv bench --kernel FAMILY` prints the same cases as a table with upload and download times.
#![allow(dead_code)] // each bench binary uses part of it

use criterion::{BenchmarkId, Criterion, Throughput};
use std::time::Duration;
use vehicle_vision::bench::{self, Case};
use vehicle_vision::{Backend, Context};

#[path = "../../src/bench/peers.rs"]
#[allow(dead_code)]
mod peers;

pub fn contexts() -> Vec<(String, Context)> {
    let mut v = Vec::new();
    for b in [Backend::Vulkan, Backend::Gl] {
        match Context::new(b) {
            Ok(c) => {
                eprintln!("{b}: {}", c.adapter_info());
                v.push((b.to_string(), c));
            }
            Err(e) => eprintln!("{b}: not measured ({e})"),
        }
    }
    v.push(("cpu-ref".to_string(), Context::cpu()));
    v
}

fn bench_case(c: &mut Criterion, ctxs: &[(String, Context)], case: &Case) {
    let mut g = c.benchmark_group(format!("{}/{}", case.family, case.name));
    g.throughput(Throughput::Elements(case.pixels()));
    g.sample_size(20);
    g.warm_up_time(Duration::from_millis(300));
    g.measurement_time(Duration::from_millis(1000));
    let size = format!("{}x{}", case.width, case.height);
    let img = case.input();
    if let Some(Ok(_)) = case.build_map().transpose() {
        g.bench_function(BenchmarkId::new("map build (host)", &size), |b| {
            b.iter(|| case.build_map().unwrap())
        });
    }
    for (name, ctx) in ctxs {
        let prep = case.prepare(ctx).unwrap();
        let mut rec = ctx.recorder();
        let input = case.upload(&mut rec, &img).unwrap();
        rec.submit().unwrap();
        g.bench_function(BenchmarkId::new(name.as_str(), &size), |b| {
            b.iter(|| {
                let mut rec = ctx.recorder();
                case.record(&mut rec, &input, &prep).unwrap();
                rec.submit().unwrap();
                ctx.wait_idle().unwrap();
            })
        });
    }
    if let (Some(f), Some(gray)) = (peers::prepare(&case.op), peers::input(&img)) {
        g.bench_function(BenchmarkId::new(peers::NAME, &size), |b| {
            b.iter(|| f(std::hint::black_box(&gray)))
        });
    }
    g.finish();
}

/// Benchmarks every case of `family`.
pub fn family(c: &mut Criterion, family: &str) {
    let ctxs = contexts();
    for case in bench::cases(Some(family)) {
        bench_case(c, &ctxs, &case);
    }
}
