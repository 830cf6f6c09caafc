//! Corners family: agreement with OpenCV's goodFeaturesToTrack on real frames, GPU vs CPU
//! parity of the responses and the corner lists (random and real images, every block and
//! both measures), and bad input.

mod common;

use common::*;
use rand::Rng;
use vehicle_vision::corners::{self as gpu, Corner, CornerParams, Measure, SelectParams};
use vehicle_vision::cpu::corners as cpu;
use vehicle_vision::{Context, Error, Image};

const PAIRS: [&str; 4] = ["tsukuba", "venus", "chess01", "aloe4"];

/// OpenCV's corners of a fixture frame, in OpenCV's order.
fn opencv_corners(pair: &str, measure: &str) -> Vec<(f64, f64)> {
    let text = std::fs::read_to_string(fixture_dir("motion").join("corners.tsv")).unwrap();
    text.lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| l.split('\t').collect::<Vec<_>>())
        .filter(|c| c[0] == pair && c[1] == measure)
        .map(|c| (c[2].parse().unwrap(), c[3].parse().unwrap()))
        .collect()
}

fn harris() -> Measure {
    Measure::harris(0.04).unwrap()
}

#[test]
fn agrees_with_opencv_good_features_on_real_frames() {
    let ctx = Context::cpu();
    for pair in PAIRS {
        let img = fixture_u8("motion", &format!("{pair}_a.png"));
        for (name, measure) in [("mineig", Measure::MinEigen), ("harris", harris())] {
            let want = opencv_corners(pair, name);
            let p = CornerParams { block: 3, measure };
            let got = gpu::good_features(&ctx, &img, &p, &SelectParams::default()).unwrap();
            let near = want
                .iter()
                .filter(|w| {
                    got.iter()
                        .any(|g| (g.x as f64 - w.0).abs() <= 1.0 && (g.y as f64 - w.1).abs() <= 1.0)
                })
                .count();
            let share = near as f64 / want.len() as f64;
            let count = (got.len() as f64 - want.len() as f64).abs() / want.len() as f64;
            eprintln!(
                "{pair} {name}: {} corners (OpenCV {}), {:.1}% of OpenCV's within 1 px",
                got.len(),
                want.len(),
                100.0 * share
            );
            assert!(
                share >= 0.95,
                "{pair} {name}: only {:.1}% within 1 px",
                100.0 * share
            );
            assert!(
                count <= 0.05,
                "{pair} {name}: count {} vs {}",
                got.len(),
                want.len()
            );
        }
    }
}

fn check_parity(label: &str, img: &Image<u8>, p: &CornerParams, sel: &SelectParams) {
    let want_r = cpu::response(img, p).unwrap();
    let want_c = cpu::good_features(img, p, sel).unwrap();
    for ctx in gpu_contexts() {
        let r = gpu::response(ctx, img, p).unwrap();
        assert_same(
            &format!("{label} {:?} response", ctx.backend()),
            &r,
            &want_r,
        );
        let c = gpu::good_features(ctx, img, p, sel).unwrap();
        assert_eq!(
            c,
            want_c,
            "{label} {:?}: corner lists differ",
            ctx.backend()
        );
    }
}

#[test]
fn gpu_equals_cpu_on_random_images_every_block_and_measure() {
    let mut rng = rng("corners::random");
    for case in 0..40 {
        let img = if case % 3 == 0 {
            random_image(&mut rng, 300, 60_000)
        } else {
            // Blocky images: plateaus and exact ties, the hard case for the order.
            let (w, h) = (rng.random_range(1..200), rng.random_range(1..150));
            let s = rng.random_range(2..12u32);
            let levels: Vec<u8> = (0..64).map(|_| rng.random()).collect();
            Image::from_fn(w, h, |x, y| {
                levels[((x / s) * 7 + (y / s) * 3) as usize % 64]
            })
            .unwrap()
        };
        let measure = if rng.random_bool(0.5) {
            Measure::MinEigen
        } else {
            Measure::harris(rng.random_range(0.0..0.2)).unwrap()
        };
        let p = CornerParams {
            block: rng.random_range(1..=7),
            measure,
        };
        let sel = SelectParams {
            max_corners: rng.random_range(0..300),
            quality: rng.random_range(0.001..0.5),
            min_distance: rng.random_range(0.0..20.0),
        };
        check_parity(
            &format!("case {case} {:?}", img.dimensions()),
            &img,
            &p,
            &sel,
        );
    }
}

#[test]
fn gpu_equals_cpu_on_real_frames() {
    for (name, img) in real_images("corners::real").iter().step_by(40) {
        for measure in [Measure::MinEigen, harris()] {
            check_parity(
                name,
                img,
                &CornerParams { block: 3, measure },
                &SelectParams::default(),
            );
        }
    }
}

#[test]
fn corners_of_a_square_are_found_and_spaced() {
    for ctx in all_contexts() {
        let img = Image::<u8>::from_fn(80, 60, |x, y| {
            if (20..60).contains(&x) && (15..45).contains(&y) {
                220
            } else {
                30
            }
        })
        .unwrap();
        let c = gpu::good_features(
            ctx,
            &img,
            &CornerParams::default(),
            &SelectParams::default(),
        )
        .unwrap();
        assert_eq!(c.len(), 4, "{c:?}");
        for want in [(20, 15), (59, 15), (20, 44), (59, 44)] {
            assert!(
                c.iter()
                    .any(|k| k.x.abs_diff(want.0) <= 1 && k.y.abs_diff(want.1) <= 1),
                "{want:?} missing from {c:?}"
            );
        }
        // Strongest first, and the limit holds.
        assert!(c.windows(2).all(|w| w[0].score >= w[1].score));
        let two = SelectParams {
            max_corners: 2,
            ..SelectParams::default()
        };
        let c2 = gpu::good_features(ctx, &img, &CornerParams::default(), &two).unwrap();
        assert_eq!(c2, c[..2].to_vec());
    }
}

#[test]
fn flat_and_tiny_frames_have_no_corners() {
    for ctx in all_contexts() {
        for (w, h) in [(1, 1), (2, 9), (40, 30)] {
            let img = Image::filled(w, h, 99u8).unwrap();
            let c: Vec<Corner> = gpu::good_features(
                ctx,
                &img,
                &CornerParams::default(),
                &SelectParams::default(),
            )
            .unwrap();
            assert!(c.is_empty(), "{w}x{h}: {c:?}");
        }
    }
}

#[test]
fn bad_parameters_are_named() {
    let img = Image::filled(20, 20, 5u8).unwrap();
    for ctx in all_contexts() {
        let bad_block = CornerParams {
            block: 8,
            measure: Measure::MinEigen,
        };
        let e = gpu::good_features(ctx, &img, &bad_block, &SelectParams::default()).unwrap_err();
        assert!(matches!(e, Error::InvalidInput { arg: "block", .. }), "{e}");
        for (q, d) in [
            (0.0, 10.0),
            (1.0, 10.0),
            (f64::NAN, 1.0),
            (0.1, -1.0),
            (0.1, f64::NAN),
        ] {
            let sel = SelectParams {
                max_corners: 10,
                quality: q,
                min_distance: d,
            };
            let e = gpu::good_features(ctx, &img, &CornerParams::default(), &sel).unwrap_err();
            assert!(
                matches!(
                    e,
                    Error::InvalidInput {
                        arg: "quality" | "min_distance",
                        ..
                    }
                ),
                "{e}"
            );
        }
    }
    assert!(matches!(
        Measure::harris(1.5),
        Err(Error::InvalidInput { arg: "k", .. })
    ));
}
