//! The `correlation` family on every backend in one run (see `benches/common`): a 640x480
//! frame (a Udacity lane frame, grey, cropped) matched with 32x32 and 64x64 templates cut from
//! it (`TM_CCOEFF_NORMED` and `TM_CCORR_NORMED`), and a batch of 96 database-sized 32x32
//! entries against one 32x32 patch (IVVI's classification step), all in one submission.
//! Peer: imageproc's `match_template` with `CrossCorrelationNormalized` (= `TM_CCORR_NORMED`),
//! single thread. On a GPU both dispatch layouts are timed (`direct`, `tiled`; see
//! `MatchLayout`).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use std::path::PathBuf;
use std::time::Duration;
use vehicle_vision::correlation::{MatchLayout, Method, Template};
use vehicle_vision::Image;

mod common;

fn frame() -> Image<u8> {
    let p = std::env::var_os("VV_DATA_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data"))
        .join("lane_udacity_p1/solidYellowCurve.jpg");
    match Image::<[u8; 3]>::open_rgb(&p) {
        Ok(rgb) => {
            let g = vehicle_vision::cpu::color::to_gray(&rgb).unwrap();
            Image::from_fn(640, 480, |x, y| {
                g.get(x.min(g.width() - 1), y.min(g.height() - 1)).unwrap()
            })
            .unwrap()
        }
        Err(_) => {
            vehicle_vision::cpu::synthetic::floor_line_frame(640, 480, 1)
                .unwrap()
                .image
        }
    }
}

fn crop(img: &Image<u8>, x: u32, y: u32, w: u32, h: u32) -> Image<u8> {
    Image::from_fn(w, h, |i, j| img.get(x + i, y + j).unwrap()).unwrap()
}

/// The rows of a backend: the CPU reference once, a GPU in both dispatch layouts.
fn layouts(backend: &str, ctx: &vehicle_vision::Context) -> Vec<(String, MatchLayout)> {
    if !ctx.is_gpu() {
        return vec![(backend.to_string(), MatchLayout::Auto)];
    }
    [MatchLayout::Direct, MatchLayout::Tiled]
        .into_iter()
        .map(|l| (format!("{backend} {}", format!("{l:?}").to_lowercase()), l))
        .collect()
}

fn correlation(c: &mut Criterion) {
    let ctxs = common::contexts();
    let img = frame();
    for side in [32u32, 64] {
        let t = crop(&img, 300, 320, side, side);
        let prepared = [Template::new(&t, None).unwrap()];
        for method in [Method::CCoeffNormed, Method::CCorrNormed] {
            let mut g = c.benchmark_group(format!("correlation/640x480 {side}x{side} {method:?}"));
            g.throughput(Throughput::Elements(640 * 480));
            g.sample_size(10);
            g.warm_up_time(Duration::from_millis(300));
            g.measurement_time(Duration::from_millis(1500));
            for (backend, ctx) in &ctxs {
                let mut rec = ctx.recorder();
                let dev = rec.upload(&img).unwrap();
                rec.submit().unwrap();
                for (name, layout) in layouts(backend, ctx) {
                    g.bench_function(BenchmarkId::new(name, "640x480"), |b| {
                        b.iter(|| {
                            let mut rec = ctx.recorder();
                            rec.match_templates_in(&dev, &prepared, method, layout)
                                .unwrap();
                            rec.submit().unwrap();
                            ctx.wait_idle().unwrap();
                        })
                    });
                }
            }
            if method == Method::CCorrNormed {
                let (gi, gt) = (image::GrayImage::from(&img), image::GrayImage::from(&t));
                g.bench_function(BenchmarkId::new("imageproc 0.27", "640x480"), |b| {
                    b.iter(|| {
                        imageproc::template_matching::match_template(
                            &gi,
                            &gt,
                            imageproc::template_matching::MatchTemplateMethod::CrossCorrelationNormalized,
                        )
                    })
                });
            }
            g.finish();
        }
    }
    // 96 database entries against one 32x32 patch: 96 single-pixel scores.
    let patch = crop(&img, 100, 300, 32, 32);
    let db: Vec<Template> = (0..96u32)
        .map(|k| Template::new(&crop(&img, 6 * k, (k * 37) % 440, 32, 32), None).unwrap())
        .collect();
    let mut g = c.benchmark_group("correlation/batch of 96 32x32 entries vs a 32x32 patch");
    g.throughput(Throughput::Elements(96));
    g.sample_size(20);
    for (backend, ctx) in &ctxs {
        let mut rec = ctx.recorder();
        let dev = rec.upload(&patch).unwrap();
        rec.submit().unwrap();
        for (name, layout) in layouts(backend, ctx) {
            g.bench_function(BenchmarkId::new(name, "96 entries"), |b| {
                b.iter(|| {
                    let mut rec = ctx.recorder();
                    rec.match_templates_in(&dev, &db, Method::CCoeffNormed, layout)
                        .unwrap();
                    rec.submit().unwrap();
                    ctx.wait_idle().unwrap();
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, correlation);
criterion_main!(benches);
