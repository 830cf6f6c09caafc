//! Flow family (pyramidal Lucas-Kanade): agreement with OpenCV's calcOpticalFlowPyrLK on real
//! pairs, accuracy against exact flow (a real frame warped by a known homography) and against
//! Middlebury ground-truth disparity, GPU vs CPU parity bit for bit, and bad input.

mod common;

use common::*;
use rand::Rng;
use vehicle_vision::corners::{good_features, CornerParams, SelectParams};
use vehicle_vision::cpu::flow as cpu;
use vehicle_vision::flow::{self as gpu, FlowParams, TrackKernel};
use vehicle_vision::remap::{perspective_map, remap, Interp, RemapBorder};
use vehicle_vision::{Context, Error, Image};

const PAIRS: [&str; 4] = ["tsukuba", "venus", "chess01", "aloe4"];

/// OpenCV's tracks of a fixture pair: (x, y, x2, y2, status, error).
fn opencv_tracks(pair: &str) -> Vec<(f32, f32, f32, f32, bool, f32)> {
    let text = std::fs::read_to_string(fixture_dir("motion").join("flow.tsv")).unwrap();
    text.lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| l.split('\t').collect::<Vec<_>>())
        .filter(|c| c[0] == pair)
        .map(|c| {
            (
                c[1].parse().unwrap(),
                c[2].parse().unwrap(),
                c[3].parse().unwrap(),
                c[4].parse().unwrap(),
                c[5] == "1",
                c[6].parse().unwrap(),
            )
        })
        .collect()
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * q).round() as usize]
}

#[test]
fn agrees_with_opencv_lk_on_real_pairs() {
    let ctx = Context::cpu();
    for pair in PAIRS {
        let a = fixture_u8("motion", &format!("{pair}_a.png"));
        let b = fixture_u8("motion", &format!("{pair}_b.png"));
        let want = opencv_tracks(pair);
        let pts: Vec<[f32; 2]> = want.iter().map(|w| [w.0, w.1]).collect();
        let got = gpu::track(&ctx, &a, &b, &pts, &FlowParams::default()).unwrap();
        assert_eq!(got.levels_used, 3);
        let mut d: Vec<f64> = Vec::new();
        let mut de: Vec<f64> = Vec::new();
        let mut same_status = 0;
        for (g, w) in got.tracks.iter().zip(&want) {
            same_status += (g.status == w.4) as usize;
            if g.status && w.4 {
                d.push(((g.x2 - w.2) as f64).hypot((g.y2 - w.3) as f64));
                de.push((g.error - w.5).abs() as f64);
            }
        }
        let n = d.len();
        let (med, p95) = (percentile(&mut d, 0.5), percentile(&mut d, 0.95));
        let (emed, e95) = (percentile(&mut de, 0.5), percentile(&mut de, 0.95));
        let status_share = same_status as f64 / want.len() as f64;
        eprintln!(
            "{pair}: {n} tracked by both of {}, status agrees on {:.1}%, endpoint difference \
             median {med:.4} px, 95th percentile {p95:.4} px; error difference median \
             {emed:.4}, 95th {e95:.4} grey levels",
            want.len(),
            100.0 * status_share
        );
        assert!(
            e95 <= 0.05,
            "{pair}: error differs by {e95} (95th percentile)"
        );
        assert!(med <= 0.05, "{pair}: median {med}");
        assert!(p95 <= 0.5, "{pair}: 95th percentile {p95}");
        assert!(
            status_share >= 0.95,
            "{pair}: status agrees on {status_share}"
        );
    }
}

#[test]
fn flow_of_a_homography_warp_is_exact() {
    // A real frame warped by a known homography: the flow of every point is known exactly.
    let a = fixture_u8("motion", "chess01_a.png");
    let (w, h) = a.dimensions();
    // The second frame samples the first at H^-1 q, so a point p moves to H p.
    let hm = glam::DMat3::from_cols_array(&[1.01, 0.006, 0.0, -0.008, 0.995, 0.0, 4.3, -2.7, 1.0]);
    let map = perspective_map(hm, w, h).unwrap();
    let ctx = Context::cpu();
    let b = remap(&ctx, &a, &map, Interp::Bilinear, RemapBorder::Replicate).unwrap();
    let corners =
        good_features(&ctx, &a, &CornerParams::default(), &SelectParams::default()).unwrap();
    let pts: Vec<[f32; 2]> = corners.iter().map(|c| [c.x as f32, c.y as f32]).collect();
    let out = gpu::track(&ctx, &a, &b, &pts, &FlowParams::default()).unwrap();
    let mut err = Vec::new();
    for t in out.tracks.iter().filter(|t| t.status) {
        let q = hm * glam::DVec3::new(t.x as f64, t.y as f64, 1.0);
        let (qx, qy) = (q.x / q.z, q.y / q.z);
        if qx < 15.0 || qy < 15.0 || qx > w as f64 - 15.0 || qy > h as f64 - 15.0 {
            continue;
        }
        err.push((t.x2 as f64 - qx).hypot(t.y2 as f64 - qy));
    }
    let n = err.len();
    let med = percentile(&mut err, 0.5);
    let p90 = percentile(&mut err, 0.9);
    eprintln!("homography: {n} points, endpoint error median {med:.4} px, 90th {p90:.4} px");
    assert!(n >= 200, "only {n} points tracked inside");
    assert!(med <= 0.1, "median endpoint error {med}");
}

#[test]
fn horizontal_flow_equals_middlebury_disparity() {
    let Some(d) = require_data("flow::middlebury") else {
        return;
    };
    let m = d.join("stereo_middlebury");
    // The bar is 90%. Venus (slanted planes) meets it; on tsukuba the corners lie on
    // the outlines of objects at other depths, where a window sees two disparities: OpenCV's
    // own calcOpticalFlowPyrLK, with the same defaults, gets 75.0% there (77.5% with 7 to 15
    // px windows), so the floor for tsukuba is OpenCV's figure less 3 points.
    for (pair, gt, scale, floor) in [
        ("tsukuba", "tsukuba/disp3.pgm", 16.0, 0.72),
        ("venus", "venus/disp2.pgm", 8.0, 0.9),
    ] {
        let a = fixture_u8("motion", &format!("{pair}_a.png"));
        let b = fixture_u8("motion", &format!("{pair}_b.png"));
        let gt = Image::<u8>::open(m.join(gt)).unwrap();
        let ctx = Context::cpu();
        let corners =
            good_features(&ctx, &a, &CornerParams::default(), &SelectParams::default()).unwrap();
        let pts: Vec<[f32; 2]> = corners.iter().map(|c| [c.x as f32, c.y as f32]).collect();
        let out = gpu::track(&ctx, &a, &b, &pts, &FlowParams::default()).unwrap();
        let (mut known, mut good) = (0, 0);
        for t in &out.tracks {
            let g = gt.get(t.x as u32, t.y as u32).unwrap();
            if g == 0 {
                continue;
            }
            known += 1;
            let disp = g as f64 / scale;
            if t.status && ((t.x - t.x2) as f64 - disp).abs() <= 0.5 {
                good += 1;
            }
        }
        let share = good as f64 / known as f64;
        eprintln!(
            "{pair}: {good} of {known} corners with known disparity within 0.5 px ({:.1}%)",
            100.0 * share
        );
        assert!(share >= floor, "{pair}: {:.1}%", 100.0 * share);
    }
}

fn check_parity(label: &str, a: &Image<u8>, b: &Image<u8>, pts: &[[f32; 2]], p: &FlowParams) {
    let want = cpu::track_fixed(a, b, &cpu::to_fixed(pts).unwrap(), p)
        .unwrap()
        .0;
    for ctx in gpu_contexts() {
        for kernel in [TrackKernel::Group, TrackKernel::Lanes] {
            let got = gpu::track_raw(ctx, a, b, pts, p, kernel).unwrap();
            if let Some(i) = (0..want.len()).find(|&i| got[i] != want[i]) {
                panic!(
                    "{label} {:?} {kernel:?}: point {i} {:?}: got {:?}, want {:?}",
                    ctx.backend(),
                    pts[i],
                    got[i],
                    want[i]
                );
            }
        }
    }
}

#[test]
fn gpu_equals_cpu_on_random_motion_and_points() {
    let mut rng = rng("flow::random");
    for case in 0..12 {
        let (w, h) = (rng.random_range(24..260), rng.random_range(24..200));
        let fx = rng.random_range(3.0..12.0);
        let fy = rng.random_range(3.0..12.0);
        let (sx, sy) = (rng.random_range(-6.0..6.0), rng.random_range(-6.0..6.0));
        let noise: Vec<u8> = (0..w * h).map(|_| rng.random_range(0..24)).collect();
        let f = |x: f64, y: f64| 100.0 + 70.0 * (x / fx).sin() * (y / fy).cos();
        let a = Image::from_fn(w, h, |x, y| {
            (f(x as f64, y as f64) + noise[(y * w + x) as usize] as f64) as u8
        })
        .unwrap();
        let b = Image::from_fn(w, h, |x, y| {
            (f(x as f64 - sx, y as f64 - sy)
                + noise[((y * 7 + x * 3) % (w * h)) as usize] as f64 / 2.0) as u8
        })
        .unwrap();
        let n = rng.random_range(0..120);
        let pts: Vec<[f32; 2]> = (0..n)
            .map(|_| {
                [
                    rng.random_range(-30.0..w as f32 + 30.0),
                    rng.random_range(-30.0..h as f32 + 30.0),
                ]
            })
            .collect();
        let p = FlowParams {
            win: rng.random_range(3..=63u32.min(w).min(h)),
            max_level: rng.random_range(0..=4),
            iters: rng.random_range(1..=40),
            eps: rng.random_range(0.0..0.1),
            min_eig: [0.0, 1e-4, 1e-3][rng.random_range(0..3)],
        };
        check_parity(&format!("case {case} {w}x{h} {p:?}"), &a, &b, &pts, &p);
    }
}

#[test]
fn gpu_equals_cpu_on_real_pairs() {
    for pair in PAIRS {
        let a = fixture_u8("motion", &format!("{pair}_a.png"));
        let b = fixture_u8("motion", &format!("{pair}_b.png"));
        let pts: Vec<[f32; 2]> = opencv_tracks(pair).iter().map(|t| [t.0, t.1]).collect();
        check_parity(pair, &a, &b, &pts, &FlowParams::default());
    }
}

#[test]
fn scharr_matches_on_every_backend() {
    let mut rng = rng("flow::scharr");
    for _ in 0..20 {
        let img = random_image(&mut rng, 200, 30_000);
        let (wx, wy) = cpu::scharr(&img).unwrap();
        for ctx in gpu_contexts() {
            let mut rec = ctx.recorder();
            let i = rec.upload(&img).unwrap();
            let (dx, dy) = rec.flow_scharr(&i).unwrap();
            let (rx, ry) = (
                rec.readback::<i16>(&dx).unwrap(),
                rec.readback::<i16>(&dy).unwrap(),
            );
            rec.submit().unwrap();
            assert_same("scharr dx", &rx.wait().unwrap(), &wx);
            assert_same("scharr dy", &ry.wait().unwrap(), &wy);
        }
    }
}

#[test]
fn lost_points_and_small_frames() {
    let img = Image::<u8>::from_fn(64, 48, |x, y| ((x * 7) ^ (y * 5)) as u8).unwrap();
    let flat = Image::filled(64, 48, 50u8).unwrap();
    assert_eq!(cpu::levels_used(64, 48, 21, 3), 1);
    assert_eq!(cpu::levels_used(40, 30, 21, 3), 0);
    for ctx in all_contexts() {
        // Far outside, and on a flat frame: lost, not an error.
        let out = gpu::track(
            ctx,
            &img,
            &img,
            &[[-500.0, 10.0], [30.0, 20.0]],
            &FlowParams::default(),
        )
        .unwrap();
        assert!(!out.tracks[0].status);
        assert!(out.tracks[1].status);
        assert!((out.tracks[1].x2 - 30.0).abs() < 0.01);
        let out = gpu::track(ctx, &flat, &flat, &[[30.0, 20.0]], &FlowParams::default()).unwrap();
        assert!(!out.tracks[0].status);
        // A frame too small for the pyramid uses fewer levels.
        assert_eq!(out.levels_used, 1);
        // No points: an empty list.
        let out = gpu::track(ctx, &img, &img, &[], &FlowParams::default()).unwrap();
        assert!(out.tracks.is_empty());
    }
}

#[test]
fn bad_input_is_named() {
    let a = Image::filled(64, 48, 5u8).unwrap();
    let small = Image::filled(15, 48, 5u8).unwrap();
    let other = Image::filled(64, 40, 5u8).unwrap();
    for ctx in all_contexts() {
        let p = FlowParams::default();
        let arg = |e: Error| match e {
            Error::InvalidInput { arg, .. } => arg,
            e => panic!("{e}"),
        };
        assert_eq!(
            arg(gpu::track(ctx, &a, &other, &[], &p).unwrap_err()),
            "next"
        );
        assert_eq!(
            arg(gpu::track(ctx, &small, &small, &[], &p).unwrap_err()),
            "prev"
        );
        assert_eq!(
            arg(gpu::track(ctx, &a, &a, &[[f32::NAN, 1.0]], &p).unwrap_err()),
            "points"
        );
        for bad in [
            FlowParams { win: 2, ..p },
            FlowParams { win: 64, ..p },
            FlowParams { iters: 0, ..p },
            FlowParams { eps: -1.0, ..p },
            FlowParams {
                min_eig: f64::NAN,
                ..p
            },
            FlowParams { max_level: 9, ..p },
        ] {
            assert!(
                gpu::track(ctx, &a, &a, &[[1.0, 1.0]], &bad).is_err(),
                "{bad:?}"
            );
        }
    }
}
