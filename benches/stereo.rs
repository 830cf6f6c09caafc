//! The `stereo` family on every backend in one run (see `benches/common`): StereoBM on the
//! Middlebury tsukuba pair (384x288; 16 and 64 disparities), on a 640x480 pair of OpenCV's
//! stereo rig (64 disparities; blocks 5, 15 and 41, to show that the cost does not grow with
//! the block) and at KITTI's 1242x375 (a KITTI frame, borders replicated, and a copy shifted
//! 24 px; 128 disparities). Kernel time: the pair already on the device, the disparity map left there.
//! No Rust peer has block matching; the note compares with OpenCV's StereoBM timed apart.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use std::path::PathBuf;
use std::time::Duration;
use vehicle_vision::stereo::StereoBmParams;
use vehicle_vision::Image;

mod common;

fn data() -> PathBuf {
    std::env::var_os("VV_DATA_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data"))
}

fn gray(path: PathBuf) -> Option<Image<u8>> {
    let rgb = Image::<[u8; 3]>::open_rgb(&path).ok()?;
    vehicle_vision::cpu::color::to_gray(&rgb).ok()
}

/// (name, left, right, disparities, block)
type Pair = (String, Image<u8>, Image<u8>, i32, i32);

fn pairs() -> Vec<Pair> {
    let d = data();
    let mut v = Vec::new();
    let t = d.join("stereo_middlebury/tsukuba");
    if let (Some(l), Some(r)) = (gray(t.join("im3.png")), gray(t.join("im4.png"))) {
        v.push(("tsukuba".into(), l.clone(), r.clone(), 16, 15));
        v.push(("tsukuba".into(), l, r, 64, 15));
    }
    let c = d.join("stereo_calib_chessboard");
    if let (Some(l), Some(r)) = (gray(c.join("left01.jpg")), gray(c.join("right01.jpg"))) {
        for block in [5, 15, 41] {
            v.push(("rig 640x480".into(), l.clone(), r.clone(), 64, block));
        }
    }
    if let Some(k) = gray(d.join("vehicle_kitti_object_mmdet3d/000000.png")) {
        // The stored frame is 1224x370; its borders are replicated to KITTI's 1242x375.
        let (kw, kh) = k.dimensions();
        let (w, h) = (1242, 375);
        let at = |x: u32, y: u32| k.get(x.min(kw - 1), y.min(kh - 1)).unwrap();
        let l = Image::from_fn(w, h, at).unwrap();
        let r = Image::from_fn(w, h, |x, y| at((x + 24).min(w - 1), y)).unwrap();
        v.push(("kitti 1242x375".into(), l, r, 128, 15));
    }
    if v.is_empty() {
        eprintln!("stereo bench: no data at {} (set VV_DATA_DIR)", d.display());
    }
    v
}

fn stereo(c: &mut Criterion) {
    let ctxs = common::contexts();
    for (name, l, r, nd, block) in pairs() {
        let p = StereoBmParams {
            num_disparities: nd,
            block_size: block,
            ..Default::default()
        };
        let size = format!("{}x{}", l.width(), l.height());
        let mut g = c.benchmark_group(format!("stereo/{name} {nd} disp block {block}"));
        g.throughput(Throughput::Elements(l.width() as u64 * l.height() as u64));
        g.sample_size(10);
        g.warm_up_time(Duration::from_millis(300));
        g.measurement_time(Duration::from_millis(1500));
        for (backend, ctx) in &ctxs {
            let mut rec = ctx.recorder();
            let a = rec.upload(&l).unwrap();
            let b = rec.upload(&r).unwrap();
            rec.submit().unwrap();
            g.bench_function(BenchmarkId::new(backend.as_str(), &size), |bch| {
                bch.iter(|| {
                    let mut rec = ctx.recorder();
                    rec.stereo_bm(&a, &b, &p).unwrap();
                    rec.submit().unwrap();
                    ctx.wait_idle().unwrap();
                })
            });
        }
        g.finish();
    }
}

criterion_group!(benches, stereo);
criterion_main!(benches);
