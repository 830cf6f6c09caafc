//! IVVI vehicles: the genetic search finds rendered vehicle rears on synthetic roads, the
//! same seed gives the same detections on every backend, the KITTI frames are scored against
//! their boxes, bad input is refused.

mod common;

use common::*;
use glam::DVec2;
use rand::Rng;
use vehicle_vision::camera::{Camera, Distortion, Intrinsics, Pose};
use vehicle_vision::pipelines::vehicles::*;
use vehicle_vision::{Context, Error, Image};

fn road_camera(w: u32, h: u32) -> Camera {
    let f = 700.0 * w as f64 / 640.0;
    Camera {
        width: w,
        height: h,
        intrinsics: Intrinsics {
            fx: f,
            fy: f,
            cx: (w as f64 - 1.0) / 2.0,
            cy: (h as f64 - 1.0) / 2.0,
            distortion: Distortion::default(),
        },
        pose: Pose {
            height: 1.3,
            pitch: 0.04,
            ..Default::default()
        },
    }
}

/// A road with a vehicle's rear at ground point (X, Y): body, rear window under a narrower
/// roof, bumper, dark underside; returns the frame and the box (x0, y0, x1, y1).
fn render(rng: &mut rand_pcg::Pcg64, cam: &Camera) -> (Image<u8>, (u32, u32, u32, u32)) {
    let (w, h) = (cam.width, cam.height);
    let (xg, yg) = (rng.random_range(-3.0..3.0), rng.random_range(9.0..28.0));
    let width_m = rng.random_range(1.6..2.0);
    let p0 = cam
        .ground_to_pixel(DVec2::new(xg - width_m / 2.0, yg))
        .unwrap();
    let p1 = cam
        .ground_to_pixel(DVec2::new(xg + width_m / 2.0, yg))
        .unwrap();
    let (x0, x1) = (p0.x.round() as i32, p1.x.round() as i32);
    let bw = x1 - x0;
    let bh = (bw as f64 * rng.random_range(0.75..0.95)).round() as i32;
    let y1 = p0.y.round() as i32;
    let y0 = y1 - bh;
    let horizon = cam.horizon_row(cam.intrinsics.cx).unwrap();
    let body: i32 = rng.random_range(90..150);
    let road: i32 = rng.random_range(150..190);
    let (t, m) = ((bh as f64 * 0.35) as i32, (bh as f64 * 0.75) as i32);
    let roof = (bw as f64 * 0.12) as i32;
    let img = Image::from_fn(w, h, |x, y| {
        let (x, y) = (x as i32, y as i32);
        let mut v = if (y as f64) < horizon { 200 } else { road };
        if (x0..=x1).contains(&x) && (y0..=y1).contains(&y) {
            let dy = y - y0;
            // Chamfered roof corners: the inset shrinks to 0 over the top eighth of the box.
            let cap = (bh / 8).max(1);
            let inset = roof * (cap - dy).max(0) / cap;
            if x < x0 + inset || x > x1 - inset {
                return (v + rng.random_range(-4..=4)).clamp(0, 255) as u8;
            }
            v = if dy < t {
                45 // rear window
            } else if dy < m {
                body
            } else if dy < m + 2 {
                body - 40 // bumper
            } else {
                15 // the shadow underneath
            };
        }
        (v + rng.random_range(-4..=4)).clamp(0, 255) as u8
    })
    .unwrap();
    (img, (x0 as u32, y0 as u32, x1 as u32 + 1, y1 as u32 + 1))
}

#[test]
fn rendered_vehicles_are_found() {
    let cam = road_camera(640, 480);
    let mut rng = rng("vehicles::rendered");
    let p = VehicleParams::default();
    let ctx = Context::cpu();
    let n = 60;
    let (mut found, mut ious) = (0, Vec::new());
    for k in 0..n {
        let (img, gt) = render(&mut rng, &cam);
        let d = detect_vehicles(
            &ctx,
            &img,
            &cam,
            &VehicleParams {
                seed: k,
                ..p.clone()
            },
        )
        .unwrap();
        let best = d
            .iter()
            .map(|d| vehicle_vision::pipelines::signs::iou(d.bbox, gt))
            .fold(0.0, f64::max);
        ious.push(best);
        found += (best >= 0.7) as u32;
    }
    eprintln!("vehicles: {found} of {n} rendered rears found with IoU >= 0.7; IoUs {ious:.2?}");
    assert!(found * 10 >= n as u32 * 9, "found {found} of {n}");
}

#[test]
fn the_same_seed_gives_the_same_detections_on_every_backend() {
    let cam = road_camera(320, 240);
    let mut rng = rng("vehicles::backends");
    let (img, _) = render(&mut rng, &cam);
    let p = VehicleParams {
        levels: 2,
        population: 64,
        generations: 12,
        seed: 3,
        ..Default::default()
    };
    let want = detect_vehicles(&Context::cpu(), &img, &cam, &p).unwrap();
    assert!(!want.is_empty());
    for ctx in gpu_contexts() {
        assert_eq!(
            detect_vehicles(ctx, &img, &cam, &p).unwrap(),
            want,
            "{}",
            ctx.adapter_info()
        );
    }
    // And twice on one backend.
    assert_eq!(
        detect_vehicles(&Context::cpu(), &img, &cam, &p).unwrap(),
        want
    );
}

#[test]
fn kitti_cars_are_scored_against_their_boxes() {
    let Some(dir) = require_data("vehicles") else {
        return;
    };
    let d = dir.join("vehicle_kitti_object_mmdet3d");
    let rgb = Image::<[u8; 3]>::open_rgb(d.join("000007.png")).unwrap();
    let gray = vehicle_vision::cpu::color::to_gray(&rgb).unwrap();
    // KITTI's left colour camera: P2 intrinsics, 1.65 m above the road, level.
    let cam = Camera {
        width: gray.width(),
        height: gray.height(),
        intrinsics: Intrinsics {
            fx: 721.5377,
            fy: 721.5377,
            cx: 609.5593,
            cy: 172.854,
            distortion: Distortion::default(),
        },
        pose: Pose {
            height: 1.65,
            ..Default::default()
        },
    };
    let p = VehicleParams {
        max_vehicles: 8,
        max_energy: 0.0,
        ..Default::default()
    };
    let found = detect_vehicles(&Context::cpu(), &gray, &cam, &p).unwrap();
    let text = std::fs::read_to_string(d.join("labels_2d.csv")).unwrap();
    let cars: Vec<(u32, u32, u32, u32)> = text
        .lines()
        .skip(1)
        .filter(|l| l.starts_with("000007.png,Car"))
        .map(|l| {
            let f: Vec<f64> = l
                .split(',')
                .skip(2)
                .take(4)
                .map(|v| v.parse().unwrap())
                .collect();
            (
                f[0].round() as u32,
                f[1].round() as u32,
                f[2].round() as u32,
                f[3].round() as u32,
            )
        })
        .collect();
    assert_eq!(cars.len(), 3);
    for (i, car) in cars.iter().enumerate() {
        let best = found
            .iter()
            .map(|d| vehicle_vision::pipelines::signs::iou(d.bbox, *car))
            .fold(0.0, f64::max);
        eprintln!("vehicles: KITTI 000007 car {i} {car:?}: best IoU {best:.2}");
    }
    for f in &found {
        assert!(f.bbox.2 <= cam.width && f.bbox.3 <= cam.height && f.bbox.0 < f.bbox.2);
        assert!((0.0..=1.0).contains(&f.confidence));
        eprintln!(
            "vehicles: detection {:?} energy {:.3} ego lane {}",
            f.bbox, f.energy, f.in_ego_lane
        );
    }
}

#[test]
fn bad_input_is_refused() {
    let cam = road_camera(320, 240);
    let img = Image::<u8>::filled(320, 240, 100).unwrap();
    let ctx = Context::cpu();
    let d = VehicleParams::default();
    for bad in [
        VehicleParams {
            population: 2,
            ..d.clone()
        },
        VehicleParams {
            crossover: 1.5,
            ..d.clone()
        },
        VehicleParams {
            width_m: (2.0, 1.0),
            ..d.clone()
        },
        VehicleParams {
            lateral_m: f64::NAN,
            ..d.clone()
        },
        VehicleParams {
            levels: 0,
            ..d.clone()
        },
        VehicleParams {
            weights: vehicle_vision::energy::Weights {
                k_sim: f64::INFINITY,
                ..Default::default()
            },
            ..d.clone()
        },
    ] {
        assert!(matches!(
            detect_vehicles(&ctx, &img, &cam, &bad),
            Err(Error::InvalidInput { .. })
        ));
    }
    let small = Image::<u8>::filled(100, 100, 0).unwrap();
    assert!(matches!(
        detect_vehicles(&ctx, &small, &cam, &d),
        Err(Error::InvalidInput { arg: "frame", .. })
    ));
    // A flat road: nothing passes the energy bound.
    assert!(detect_vehicles(&ctx, &img, &cam, &d).unwrap().is_empty());
}
