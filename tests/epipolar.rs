//! Two-view geometry (host code shared by both sides): the fundamental matrix by RANSAC on
//! synthetic scenes with known geometry, noise and outliers; degenerate configurations and
//! bad input; Hartley rectification of OpenCV's calibrated stereo rig (real frames: corners,
//! Lucas-Kanade, RANSAC, rectification).

mod common;

use common::*;
use glam::{DMat3, DQuat, DVec3};
use rand::Rng;
use rand_pcg::Pcg64;
use vehicle_vision::corners::{CornerParams, SelectParams};
use vehicle_vision::epipolar::{
    eight_point, epipolar_error, ransac, rectify_uncalibrated, seven_point, vertical_disparities,
    RansacParams,
};
use vehicle_vision::flow::FlowParams;
use vehicle_vision::{Context, Error, Image};

/// A random pair of cameras (f = 500 to 900 px, 640x480) and `n` points in front of both:
/// the projections in each view.
fn scene(rng: &mut Pcg64, n: usize) -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
    let f = rng.random_range(500.0..900.0);
    let k = |p: DVec3| [320.0 + f * p.x / p.z, 240.0 + f * p.y / p.z];
    let axis = DVec3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    )
    .normalize();
    let rot = DQuat::from_axis_angle(axis, rng.random_range(0.02..0.2));
    // A baseline of 0.5 to 1.5 m against depths of 3 to 15 m: enough parallax to fix F.
    let t = DVec3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-0.3..0.3),
        rng.random_range(-0.3..0.3),
    )
    .normalize()
        * rng.random_range(0.5..1.5);
    let (mut a, mut b) = (Vec::new(), Vec::new());
    while a.len() < n {
        let p = DVec3::new(
            rng.random_range(-4.0..4.0),
            rng.random_range(-3.0..3.0),
            rng.random_range(3.0..15.0),
        );
        let q = rot * p + t;
        if q.z < 1.0 {
            continue;
        }
        let (pa, pb) = (k(p), k(q));
        if pa.iter().chain(&pb).all(|v| (-100.0..800.0).contains(v)) {
            a.push(pa);
            b.push(pb);
        }
    }
    (a, b)
}

fn gauss(rng: &mut Pcg64) -> f64 {
    // Box-Muller.
    let (u, v): (f64, f64) = (rng.random_range(1e-12..1.0), rng.random_range(0.0..1.0));
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

#[test]
fn ransac_recovers_inliers_under_noise_and_30_percent_outliers() {
    let mut rng = rng("epipolar::ransac");
    // 40 random scenes. About 1.5% of random scenes are poorly conditioned (measured over
    // 400: the estimate's error 2 to 5 times the noise), so the bar is per scene for 90%
    // of them and on the whole for the recall.
    let cases = 40;
    let (mut fails, mut found_all, mut true_all) = (0, 0, 0);
    for case in 0..cases {
        let n = rng.random_range(60..400);
        let (mut a, mut b) = scene(&mut rng, n);
        // Per-coordinate noise, px. A true inlier's error (the larger of its two distances to
        // an epipolar line, each about sigma sqrt 2) is about 1.5 sigma rms, so the threshold
        // is OpenCV's 3 px up to sigma = 0.5 and 4.5 sigma above (at sigma = 1 and 3 px some
        // 7% of true inliers would be beyond it by chance).
        let sigma: f64 = [0.0, 0.25, 0.5, 1.0][case % 4];
        let threshold = (4.5 * sigma).max(3.0);
        for p in a.iter_mut().chain(b.iter_mut()) {
            p[0] += sigma * gauss(&mut rng);
            p[1] += sigma * gauss(&mut rng);
        }
        let outliers = (0.3 * n as f64) as usize;
        for p in b.iter_mut().take(outliers) {
            *p = [rng.random_range(0.0..640.0), rng.random_range(0.0..480.0)];
        }
        let p = RansacParams {
            seed: case as u64,
            threshold,
            ..Default::default()
        };
        let r = ransac(&a, &b, &p).unwrap();
        let found = r.inliers[outliers..].iter().filter(|&&v| v).count();
        let recall = found as f64 / (n - outliers) as f64;
        // Epipolar distance of the true inliers under the estimate, against the noise.
        let rms = (a[outliers..]
            .iter()
            .zip(&b[outliers..])
            .map(|(p, q)| epipolar_error(&r.f, *p, *q))
            .sum::<f64>()
            / (n - outliers) as f64)
            .sqrt();
        eprintln!(
            "case {case}: {n} matches, sigma {sigma} px: recall {:.3}, rms epipolar {rms:.3} px, {} iterations",
            recall, r.iterations
        );
        found_all += found;
        true_all += n - outliers;
        if sigma == 0.0 {
            // Exact, unless the matches admit another geometry that the objective prefers: a
            // model bent by a fraction of a pixel can take in an outlier near its epipole (in
            // CI, seed 1797934964891415145: one 10 px off its true line, taken at 0.09 px rms
            // on the true matches; OpenCV's inlier count would prefer it too). Then the
            // estimate must cost no more than the truth under the truncated (MSAC) cost.
            let truth = eight_point(&a[outliers..], &b[outliers..]).unwrap();
            let t2 = threshold * threshold;
            let cost = |f: &DMat3| {
                a.iter()
                    .zip(&b)
                    .map(|(p, q)| epipolar_error(f, *p, *q).min(t2))
                    .sum::<f64>()
            };
            assert!(
                rms < 1e-3 || (rms < 0.1 && cost(&r.f) <= cost(&truth)),
                "case {case}: exact matches, rms {rms}, cost {} against the truth's {}",
                cost(&r.f),
                cost(&truth)
            );
        }
        if recall < 0.95 || rms > 2.0 * sigma + 0.1 || (sigma > 0.0 && rms < sigma) {
            fails += 1;
            eprintln!("case {case}: below the bar (recall {recall}, rms {rms} for noise {sigma})");
        }
    }
    let recall = found_all as f64 / true_all as f64;
    eprintln!("{fails} of {cases} scenes below the bar; recall over all {recall:.4}");
    assert!(
        fails <= cases / 10,
        "{fails} of {cases} scenes below the bar"
    );
    assert!(recall >= 0.99, "recall {recall}");
}

#[test]
fn exact_matches_give_exact_f_with_eight_and_seven_points() {
    let mut rng = rng("epipolar::exact");
    for _ in 0..20 {
        let (a, b) = scene(&mut rng, 30);
        let f = eight_point(&a, &b).unwrap();
        let worst = a
            .iter()
            .zip(&b)
            .map(|(p, q)| epipolar_error(&f, *p, *q))
            .fold(0.0, f64::max);
        assert!(worst < 1e-12, "8-point: {worst}");
        let fs = seven_point(&a[..7], &b[..7]).unwrap();
        assert!(!fs.is_empty());
        // One of the 7-point solutions explains all 30.
        let best = fs
            .iter()
            .map(|f| {
                a.iter()
                    .zip(&b)
                    .map(|(p, q)| epipolar_error(f, *p, *q))
                    .fold(0.0, f64::max)
            })
            .fold(f64::INFINITY, f64::min);
        assert!(best < 1e-6, "7-point: {best}");
    }
}

#[test]
fn degenerate_configurations_are_errors() {
    let mut rng = rng("epipolar::degenerate");
    // On one line in the first image.
    let a: Vec<[f64; 2]> = (0..20)
        .map(|i| [10.0 + 7.0 * i as f64, 20.0 + 3.0 * i as f64])
        .collect();
    let b: Vec<[f64; 2]> = (0..20)
        .map(|_| [rng.random_range(0.0..640.0), rng.random_range(0.0..480.0)])
        .collect();
    assert!(matches!(
        ransac(&a, &b, &RansacParams::default()),
        Err(Error::InvalidInput { .. })
    ));
    assert!(eight_point(&a, &b).is_err());
    // A plane seen from two cameras: one homography relates the views.
    let hm = DMat3::from_cols_array(&[0.95, 0.02, 1e-5, -0.03, 1.01, -2e-5, 12.0, -4.0, 1.0]);
    let a: Vec<[f64; 2]> = (0..80)
        .map(|_| [rng.random_range(0.0..640.0), rng.random_range(0.0..480.0)])
        .collect();
    let b: Vec<[f64; 2]> = a
        .iter()
        .map(|p| {
            let q = hm * DVec3::new(p[0], p[1], 1.0);
            [q.x / q.z, q.y / q.z]
        })
        .collect();
    let e = ransac(&a, &b, &RansacParams::default()).unwrap_err();
    assert!(e.to_string().contains("homography"), "{e}");
}

#[test]
fn bad_input_is_named() {
    let p = RansacParams::default();
    let a = vec![[1.0, 2.0]; 7];
    let arg = |e: Error| match e {
        Error::InvalidInput { arg, .. } => arg,
        e => panic!("{e}"),
    };
    assert_eq!(arg(ransac(&a, &a, &p).unwrap_err()), "a");
    let a8 = vec![[1.0, 2.0]; 8];
    assert_eq!(arg(ransac(&a8, &a, &p).unwrap_err()), "b");
    let mut nan = a8.clone();
    nan[3][1] = f64::NAN;
    assert_eq!(arg(ransac(&nan, &a8, &p).unwrap_err()), "a");
    for bad in [
        RansacParams {
            threshold: 0.0,
            ..p
        },
        RansacParams {
            confidence: 1.0,
            ..p
        },
        RansacParams { max_iters: 0, ..p },
    ] {
        assert!(ransac(&a8, &a8, &bad).is_err(), "{bad:?}");
    }
    assert!(rectify_uncalibrated(&a8, &a8, &DMat3::ZERO, (640, 480), 5.0).is_err());
}

/// Corners of the left frame tracked into the right and back (0.5 px check).
fn matches(ctx: &Context, l: &Image<u8>, r: &Image<u8>) -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
    let m = vehicle_vision::flow::matches(
        ctx,
        l,
        r,
        &CornerParams::default(),
        &SelectParams::default(),
        &FlowParams::default(),
        Some(0.5),
    )
    .unwrap();
    (m.a, m.b)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

#[test]
fn rectified_chessboard_rig_has_no_vertical_disparity() {
    // OpenCV's calibrated stereo rig: 13 pairs of one fixed rig. Each pair's matches lie
    // mostly on the board, a plane (a homography: F undetermined), so the epipolar geometry
    // comes from the matches of all pairs together (the board at 13 poses, the room behind).
    // The lens distorts strongly (k1 = -0.27), which no F models: matches are undistorted
    // with the left camera's calibration (left_intrinsics.yml; the right camera's is not in
    // the data, and the rig's two cameras are of one model) before F and the rectification.
    let Some(d) = require_data("epipolar::chessboard") else {
        return;
    };
    let dir = d.join("stereo_calib_chessboard");
    let cam = vehicle_vision::camera::Intrinsics {
        fx: 535.915_733_961_632,
        fy: 535.915_733_961_632,
        cx: 342.283_154_733_083_7,
        cy: 235.570_829_097_881_7,
        distortion: vehicle_vision::camera::Distortion {
            k1: -0.266_372_609_096_606_8,
            k2: -0.038_588_898_922_304_65,
            p1: 0.001_783_194_704_285_296,
            p2: -0.000_281_221_004_411_154_7,
            k3: 0.238_391_530_808_784_9,
        },
    };
    let undistort = |p: [f64; 2]| {
        let n = cam.to_normalised(glam::DVec2::new(p[0], p[1])).unwrap();
        [cam.fx * n.x + cam.cx, cam.fy * n.y + cam.cy]
    };
    let ctx = Context::cpu();
    let ids = [
        "01", "02", "03", "04", "05", "06", "07", "08", "09", "11", "12", "13", "14",
    ];
    let mut per_pair = Vec::new();
    let (mut all_a, mut all_b) = (Vec::new(), Vec::new());
    for id in ids {
        let l = Image::<u8>::open(dir.join(format!("left{id}.jpg"))).unwrap();
        let r = Image::<u8>::open(dir.join(format!("right{id}.jpg"))).unwrap();
        let (a, b) = matches(&ctx, &l, &r);
        let a: Vec<[f64; 2]> = a.into_iter().map(undistort).collect();
        let b: Vec<[f64; 2]> = b.into_iter().map(undistort).collect();
        all_a.extend_from_slice(&a);
        all_b.extend_from_slice(&b);
        per_pair.push((id, a, b));
    }
    // Undistorted matches of one rig: a 1 px threshold (OpenCV's 3 px is for raw matches).
    let p = RansacParams {
        threshold: 1.0,
        ..Default::default()
    };
    let fr = ransac(&all_a, &all_b, &p).unwrap();
    let inl = fr.inliers.iter().filter(|&&v| v).count();
    let (h1, h2) = rectify_uncalibrated(&all_a, &all_b, &fr.f, (640, 480), 5.0).unwrap();
    let mut medians = Vec::new();
    let mut k = 0;
    for (id, a, b) in &per_pair {
        let keep: Vec<usize> = (0..a.len()).filter(|&i| fr.inliers[k + i]).collect();
        k += a.len();
        if keep.is_empty() {
            eprintln!("pair {id}: no inlier match");
            continue;
        }
        let (ia, ib): (Vec<_>, Vec<_>) = keep.iter().map(|&i| (a[i], b[i])).unzip();
        let m = median(vertical_disparities(&ia, &ib, &h1, &h2));
        eprintln!(
            "pair {id}: {} inlier matches, vertical disparity median {m:.3} px",
            ia.len()
        );
        medians.push(m);
    }
    let overall = median(medians.clone());
    eprintln!(
        "{} matches, {inl} inliers, rms epipolar {:.3} px; median over pairs {overall:.3} px",
        all_a.len(),
        fr.rms_error
    );
    assert!(overall <= 0.5, "median vertical disparity {overall}");
}
