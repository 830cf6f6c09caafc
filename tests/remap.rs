//! Remap family: OpenCV conformance (fixed-point maps, undistortion), the camera model's round
//! trips and bird's-eye geometry, GPU vs CPU parity on random cameras and maps, bad input.

mod common;

use common::*;
use glam::{DMat3, DVec2, DVec3};
use rand::Rng;
use vehicle_vision::camera::{Camera, Distortion, Intrinsics, Pose};
use vehicle_vision::cpu::remap as cpu;
use vehicle_vision::remap::{self as gpu, BirdseyeRegion, Interp, RemapBorder, RemapMap};
use vehicle_vision::{Context, Error, Image};

fn read_map(file: &str, width: u32, height: u32) -> RemapMap {
    let bytes = std::fs::read(fixture_dir("remap").join(file)).unwrap();
    assert_eq!(bytes.len(), width as usize * height as usize * 6, "{file}");
    let (mut m16, mut frac) = (Vec::new(), Vec::new());
    for c in bytes.chunks_exact(6) {
        m16.push([
            i16::from_le_bytes([c[0], c[1]]),
            i16::from_le_bytes([c[2], c[3]]),
        ]);
        frac.push(u16::from_le_bytes([c[4], c[5]]));
    }
    RemapMap::from_opencv(width, height, &m16, &frac).unwrap()
}

#[test]
fn opencv_fixed_point_remap_fixtures() {
    let mut n = 0;
    for row in fixture_cases("remap") {
        let [case, input, mapf, border, output] = &row[..] else {
            panic!("{row:?}")
        };
        let src = fixture_u8("remap", input);
        let want = fixture_u8("remap", output);
        let map = read_map(mapf, want.width(), want.height());
        let border = if border == "replicate" {
            RemapBorder::Replicate
        } else {
            RemapBorder::Constant(37)
        };
        assert_same(
            &format!("{case} CPU"),
            &cpu::remap(&src, &map, Interp::Bilinear, border).unwrap(),
            &want,
        );
        for ctx in gpu_contexts() {
            let got = gpu::remap(ctx, &src, &map, Interp::Bilinear, border).unwrap();
            assert_same(&format!("{case} on {}", ctx.adapter_info()), &got, &want);
        }
        n += 1;
    }
    assert_eq!(n, 8);
}

/// The left camera of `stereo_calib_chessboard/left_intrinsics.yml` (OpenCV's calibration).
fn left_intrinsics() -> Intrinsics {
    Intrinsics {
        fx: 535.915733961632,
        fy: 535.915733961632,
        cx: 342.28315473308373,
        cy: 235.57082909788173,
        distortion: Distortion {
            k1: -0.2663726090966068,
            k2: -0.03858889892230465,
            p1: 0.0017831947042852964,
            p2: -0.0002812210044111547,
            k3: 0.23839153080878486,
        },
    }
}

#[test]
fn undistortion_matches_opencv() {
    let ours = cpu::undistort_map(&left_intrinsics(), 640, 480).unwrap();
    let grid = read_map("undistort_grid.bin", 80, 60);
    let mut equal = 0;
    let mut worst = 0;
    for gy in 0..60u32 {
        for gx in 0..80u32 {
            let a = ours.coords()[(gy * 8 * 640 + gx * 8) as usize];
            let b = grid.coords()[(gy * 80 + gx) as usize];
            let d = (a[0] - b[0]).abs().max((a[1] - b[1]).abs());
            worst = worst.max(d);
            equal += (d == 0) as usize;
        }
    }
    eprintln!("undistortion map: {equal}/4800 grid samples equal, worst {worst}/32 px");
    assert!(worst <= 1, "map differs by {worst}/32 px");
    assert!(equal >= 4790, "{equal}/4800 equal");
    let checker = Image::from_fn(
        640,
        480,
        |x, y| if (x / 32 + y / 32) % 2 == 0 { 20 } else { 220 },
    )
    .unwrap();
    let want = fixture_u8("remap", "undistort_checker.png");
    for ctx in all_contexts() {
        let got = gpu::remap(
            ctx,
            &checker,
            &ours,
            Interp::Bilinear,
            RemapBorder::Constant(0),
        )
        .unwrap();
        let diff = got
            .as_slice()
            .iter()
            .zip(want.as_slice())
            .filter(|(a, b)| a != b)
            .count();
        let max = got
            .as_slice()
            .iter()
            .zip(want.as_slice())
            .map(|(a, b)| a.abs_diff(*b))
            .max()
            .unwrap();
        eprintln!(
            "undistorted checker on {}: {diff} of 307200 pixels differ from cv2, by at most {max}",
            ctx.adapter_info()
        );
        assert_same(
            &format!("undistorted checker on {}", ctx.adapter_info()),
            &got,
            &want,
        );
    }
}

fn random_camera(rng: &mut rand_pcg::Pcg64) -> Camera {
    let (w, h) = (rng.random_range(160..1300), rng.random_range(120..800));
    let f = rng.random_range(0.6..1.6) * w as f64;
    Camera {
        width: w,
        height: h,
        intrinsics: Intrinsics {
            fx: f,
            fy: f * rng.random_range(0.95..1.05),
            cx: w as f64 / 2.0 + rng.random_range(-20.0..20.0),
            cy: h as f64 / 2.0 + rng.random_range(-20.0..20.0),
            distortion: Distortion {
                k1: rng.random_range(-0.2..0.05),
                k2: rng.random_range(-0.02..0.02),
                p1: rng.random_range(-0.002..0.002),
                p2: rng.random_range(-0.002..0.002),
                k3: 0.0,
            },
        },
        pose: Pose {
            height: rng.random_range(0.2..3.0),
            pitch: rng.random_range(0.25..1.3),
            yaw: rng.random_range(-0.2..0.2),
            roll: rng.random_range(-0.1..0.1),
            lateral: rng.random_range(-0.5..0.5),
            longitudinal: rng.random_range(-1.0..1.0),
        },
    }
}

/// A region of the ground a few metres ahead of the camera, inside its view.
fn random_region(rng: &mut rand_pcg::Pcg64, cam: &Camera) -> Option<BirdseyeRegion> {
    let h = cam.pose.height;
    let near = cam.pixel_to_ground(DVec2::new(cam.intrinsics.cx, cam.height as f64 - 1.0))?;
    let far = cam.pixel_to_ground(DVec2::new(cam.intrinsics.cx, cam.height as f64 * 0.6))?;
    let half = rng.random_range(0.3..1.5) * h;
    let r = BirdseyeRegion {
        x_min: near.x - half,
        x_max: near.x + half,
        y_min: near.y,
        y_max: far.y.max(near.y + 0.1 * h),
        m_per_px: rng.random_range(0.004..0.02) * h,
    };
    let (w, hh) = r.size().ok()?;
    (w as u64 * hh as u64 <= 300_000).then_some(r)
}

#[test]
fn pixel_ground_pixel_round_trips_within_1e9_px() {
    let mut rng = rng("remap::round_trips");
    let mut worst = 0f64;
    for _ in 0..200 {
        let cam = random_camera(&mut rng);
        for _ in 0..50 {
            let px = DVec2::new(
                rng.random_range(0.0..cam.width as f64),
                rng.random_range(0.0..cam.height as f64),
            );
            if let Some(g) = cam.pixel_to_ground(px) {
                let back = cam.ground_to_pixel(g).unwrap();
                worst = worst.max((back - px).length());
            }
        }
    }
    eprintln!("pixel -> ground -> pixel: worst error {worst:.3e} px");
    assert!(worst < 1e-9, "{worst}");
}

#[test]
fn parallel_stripes_stay_parallel_in_the_birdseye_view() {
    // Stripes 0.1 m wide every 0.5 m along Y (the direction of travel), rendered through a
    // camera with distortion; in the bird's-eye view each stripe keeps one column (0.5 px).
    let cam = Camera {
        width: 640,
        height: 480,
        intrinsics: left_intrinsics(),
        pose: Pose {
            height: 1.2,
            pitch: 0.5,
            yaw: 0.03,
            roll: 0.01,
            ..Default::default()
        },
    };
    // Anti-aliased: each pixel averages 3x3 sub-samples, so stripe edges are not jagged.
    let img = Image::from_fn(640, 480, |u, v| {
        let mut sum = 0.0f64;
        for i in 0..3 {
            for j in 0..3 {
                let p = DVec2::new(
                    u as f64 + (i as f64 - 1.0) / 3.0,
                    v as f64 + (j as f64 - 1.0) / 3.0,
                );
                sum += match cam.pixel_to_ground(p) {
                    Some(g) if (g.x + 10.0).rem_euclid(0.5) < 0.1 => 230.0,
                    Some(_) => 30.0,
                    None => 0.0,
                };
            }
        }
        (sum / 9.0).round() as u8
    })
    .unwrap();
    let region = BirdseyeRegion {
        x_min: -1.0,
        x_max: 1.0,
        y_min: 2.0,
        y_max: 5.0,
        m_per_px: 0.005,
    };
    let map = cpu::birdseye_map(&cam, &region).unwrap();
    for ctx in all_contexts() {
        let bev = gpu::remap(ctx, &img, &map, Interp::Bilinear, RemapBorder::Constant(0)).unwrap();
        // Stripe k covers X in [k*0.5, k*0.5 + 0.1): centre column (X + 1) / 0.005 - 0.5.
        for k in -1..=1i32 {
            let x0 = k as f64 * 0.5;
            let want = (x0 + 0.05 + 1.0) / 0.005 - 0.5;
            let (lo, hi) = ((want - 15.0) as u32, (want + 15.0) as u32);
            let mut cols = Vec::new();
            for y in (10..bev.height() - 10).step_by(20) {
                let (mut s, mut sw) = (0f64, 0f64);
                for x in lo..=hi.min(bev.width() - 1) {
                    let v = bev.get(x, y).unwrap() as f64 - 30.0;
                    if v > 0.0 {
                        s += v * x as f64;
                        sw += v;
                    }
                }
                cols.push(s / sw);
            }
            let spread = cols.iter().cloned().fold(f64::MIN, f64::max)
                - cols.iter().cloned().fold(f64::MAX, f64::min);
            let mean = cols.iter().sum::<f64>() / cols.len() as f64;
            assert!(
                spread <= 0.5,
                "stripe {k} on {}: columns spread {spread:.3} px",
                ctx.adapter_info()
            );
            assert!(
                (mean - want).abs() <= 0.5,
                "stripe {k}: at {mean:.2}, want {want:.2}"
            );
        }
    }
}

#[test]
fn parity_random_cameras_regions_and_images() {
    let mut rng = rng("remap::parity_random");
    let mut done = 0;
    while done < 200 {
        let cam = random_camera(&mut rng);
        let Some(region) = random_region(&mut rng, &cam) else {
            continue;
        };
        let map = match cpu::birdseye_map(&cam, &region) {
            Ok(m) => m,
            Err(_) => continue,
        };
        let img = random_image_of(&mut rng, cam.width, cam.height);
        let interp = if rng.random() {
            Interp::Bilinear
        } else {
            Interp::Nearest
        };
        let border = if rng.random() {
            RemapBorder::Replicate
        } else {
            RemapBorder::Constant(rng.random())
        };
        let want = cpu::remap(&img, &map, interp, border).unwrap();
        for ctx in gpu_contexts() {
            let got = gpu::remap(ctx, &img, &map, interp, border).unwrap();
            assert_same(
                &format!(
                    "camera {done} {interp:?} {border:?} on {}",
                    ctx.adapter_info()
                ),
                &got,
                &want,
            );
        }
        done += 1;
    }
}

#[test]
fn parity_random_maps_and_real_images() {
    let mut rng = rng("remap::parity_maps");
    let real = real_images("remap::parity_maps");
    for i in 0..60 {
        let img = if !real.is_empty() && i % 3 == 0 {
            real[rng.random_range(0..real.len())].1.clone()
        } else {
            random_image(&mut rng, 900, 60_000)
        };
        let (w, h) = (rng.random_range(1..400u32), rng.random_range(1..200u32));
        let sx = img.width() as i32 * 32;
        let sy = img.height() as i32 * 32;
        let xy = (0..w * h)
            .map(|_| {
                [
                    rng.random_range(-64..sx + 64),
                    rng.random_range(-64..sy + 64),
                ]
            })
            .collect();
        let map = RemapMap::from_fixed(w, h, xy).unwrap();
        for (interp, border) in [
            (Interp::Bilinear, RemapBorder::Constant(200)),
            (Interp::Nearest, RemapBorder::Replicate),
            (Interp::Bilinear, RemapBorder::Replicate),
        ] {
            let want = cpu::remap(&img, &map, interp, border).unwrap();
            for ctx in gpu_contexts() {
                assert_same(
                    &format!("map {i} {interp:?} {border:?} on {}", ctx.adapter_info()),
                    &gpu::remap(ctx, &img, &map, interp, border).unwrap(),
                    &want,
                );
            }
        }
    }
}

#[test]
fn warp_perspective_inverts_its_homography() {
    let img = random_image_of(&mut rng("remap::warp"), 120, 90);
    let h = DMat3::from_cols(
        DVec3::new(1.1, 0.05, 0.0002),
        DVec3::new(-0.08, 0.95, 0.0001),
        DVec3::new(6.0, -4.0, 1.0),
    );
    for ctx in all_contexts() {
        let fwd = gpu::warp_perspective(ctx, &img, h, 120, 90, RemapBorder::Constant(0)).unwrap();
        let want = cpu::remap(
            &img,
            &cpu::perspective_map(h, 120, 90).unwrap(),
            Interp::Bilinear,
            RemapBorder::Constant(0),
        )
        .unwrap();
        assert_same(&format!("warp on {}", ctx.adapter_info()), &fwd, &want);
    }
    // The map samples h^-1: a destination pixel maps back onto the source point.
    let map = cpu::perspective_map(h, 120, 90).unwrap();
    let p = h * DVec3::new(30.0, 40.0, 1.0);
    let (dx, dy) = ((p.x / p.z).round() as u32, (p.y / p.z).round() as u32);
    let c = map.coords()[(dy * 120 + dx) as usize];
    let back = h.inverse() * DVec3::new(dx as f64, dy as f64, 1.0);
    assert!((c[0] as f64 / 32.0 - back.x / back.z).abs() <= 1.0 / 64.0);
}

#[test]
fn bad_input() {
    let cam = Camera {
        width: 640,
        height: 480,
        intrinsics: left_intrinsics(),
        pose: Pose {
            height: 1.2,
            pitch: 0.3,
            ..Default::default()
        },
    };
    let ok = BirdseyeRegion {
        x_min: -1.0,
        x_max: 1.0,
        y_min: 2.0,
        y_max: 6.0,
        m_per_px: 0.01,
    };
    assert!(cpu::birdseye_map(&cam, &ok).is_ok());
    // The far edge above the horizon (camera pitched up).
    let up = Camera {
        pose: Pose {
            pitch: -0.4,
            ..cam.pose
        },
        ..cam
    };
    assert!(matches!(
        cpu::birdseye_map(&up, &ok),
        Err(Error::InvalidInput { arg: "region", .. })
    ));
    // A region behind the camera.
    let behind = BirdseyeRegion {
        y_min: -5.0,
        y_max: -1.0,
        ..ok
    };
    assert!(matches!(
        cpu::birdseye_map(&cam, &behind),
        Err(Error::InvalidInput { arg: "region", .. })
    ));
    for m in [0.0, -0.01, f64::NAN] {
        assert!(matches!(
            cpu::birdseye_map(&cam, &BirdseyeRegion { m_per_px: m, ..ok }),
            Err(Error::InvalidInput { .. })
        ));
    }
    let nan = Camera {
        pose: Pose {
            pitch: f64::NAN,
            ..cam.pose
        },
        ..cam
    };
    assert!(matches!(
        cpu::birdseye_map(&nan, &ok),
        Err(Error::InvalidInput { arg: "pitch", .. })
    ));
    let under = Camera {
        pose: Pose {
            height: -1.0,
            ..cam.pose
        },
        ..cam
    };
    assert!(matches!(
        cpu::birdseye_map(&under, &ok),
        Err(Error::InvalidInput { arg: "height", .. })
    ));
    assert!(matches!(
        cpu::birdseye_map(
            &cam,
            &BirdseyeRegion {
                m_per_px: 1e-6,
                ..ok
            }
        ),
        Err(Error::TooLarge { .. })
    ));
    assert!(matches!(
        cpu::undistort_map(&left_intrinsics(), 0, 10),
        Err(Error::InvalidInput { .. })
    ));
    assert!(cpu::perspective_map(DMat3::ZERO, 10, 10).is_err());
    // A map over the device's buffer limit.
    for ctx in gpu_contexts() {
        let limit = ctx.max_buffer_bytes();
        let side = (((limit / 8) as f64).sqrt() as u32 + 8).min(vehicle_vision::MAX_SIDE);
        if side as u64 * side as u64 * 8 <= limit {
            continue;
        }
        let map = RemapMap::from_fn(side, side, |_, _| Some(DVec2::ZERO)).unwrap();
        assert!(
            matches!(ctx.recorder().upload_map(&map), Err(Error::TooLarge { .. })),
            "{}",
            ctx.adapter_info()
        );
    }
    // A map from one backend with an image of another.
    let img = Image::<u8>::new(8, 8).unwrap();
    let small = RemapMap::from_fn(4, 4, |x, y| Some(DVec2::new(x as f64, y as f64))).unwrap();
    if let Some(g) = gpu_contexts().first() {
        let m = g.recorder().upload_map(&small).unwrap();
        let cpu_ctx = Context::cpu();
        let r = cpu_ctx.run::<u8, u8>(&img, |r, i| {
            r.remap(i, &m, Interp::Bilinear, RemapBorder::Replicate)
        });
        assert!(matches!(r, Err(Error::InvalidInput { arg: "map", .. })));
    }
}
