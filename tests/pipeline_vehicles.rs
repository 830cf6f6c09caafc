//! IVVI vehicles: KITTI frames against their labels beside the shadow baseline (a slice of
//! the report half with floors just under what the detector reaches), the same detections on
//! every backend (a real frame and a rendered rear), rendered rears of the rig found, bad
//! input named.

mod common;

use common::*;
use vehicle_vision::camera::Camera;
use vehicle_vision::pipelines::vehicles::eval::{kitti_camera, load_kitti, Half, Tally};
use vehicle_vision::pipelines::vehicles::rig::{render_rear, road_camera};
use vehicle_vision::pipelines::vehicles::*;
use vehicle_vision::{Context, Error, Image};

fn gray_of(path: &std::path::Path) -> Image<u8> {
    vehicle_vision::cpu::color::to_gray(&Image::<[u8; 3]>::open_rgb(path).unwrap()).unwrap()
}

/// Every third frame of the report half (7 frames), the detector and the baseline scored
/// the same way. Measured on this slice (CPU reference, seed 0): see the floors.
#[test]
fn kitti_report_slice_is_scored_beside_the_baseline() {
    let Some(dir) = require_data("vehicles") else {
        return;
    };
    let frames: Vec<_> = load_kitti(&dir.join("vehicle_kitti_tiny"))
        .unwrap()
        .into_iter()
        .filter(|f| f.half() == Half::Report)
        .step_by(3)
        .collect();
    let ctx = Context::cpu();
    let p = VehicleParams::default();
    let (mut det, mut base) = (Tally::default(), Tally::default());
    for f in &frames {
        let gray = gray_of(&f.image);
        let cam = kitti_camera(f.intrinsics, gray.width(), gray.height());
        let d = detect_vehicles(&ctx, &gray, &cam, &p).unwrap();
        for v in &d {
            assert!(v.bbox.0 < v.bbox.2 && v.bbox.2 <= cam.width && v.bbox.3 <= cam.height);
            assert!(v.energy <= p.max_energy && (0.0..=1.0).contains(&v.confidence));
        }
        assert!(d.len() <= p.max_vehicles);
        det.add(
            &f.objects,
            &d.iter()
                .map(|v| (v.bbox, v.in_ego_lane))
                .collect::<Vec<_>>(),
            &cam,
        );
        let b = baseline::detect(&gray, &cam, &baseline::BaselineParams::default()).unwrap();
        base.add(
            &f.objects,
            &b.iter().map(|v| (v.0, false)).collect::<Vec<_>>(),
            &cam,
        );
    }
    eprintln!(
        "vehicles: KITTI report slice: detector {}/{} found, {:.2} false a frame; baseline {}/{} found, {:.2} false a frame",
        det.found, det.vehicles, det.false_per_frame(), base.found, base.vehicles, base.false_per_frame()
    );
    assert_eq!(det.frames, 7);
    assert!(det.vehicles >= 10, "the slice has labelled cars");
    // Measured: 4 of 18 found at 0.43 false a frame (the baseline 0 at 5.6).
    assert!(det.found >= 3, "detector found {}", det.found);
    assert!(
        det.found >= base.found,
        "detector {} vs baseline {}",
        det.found,
        base.found
    );
    assert!(det.false_per_frame() <= 0.8, "{:.2}", det.false_per_frame());
    assert!(
        base.false_per_frame() >= det.false_per_frame(),
        "the baseline is the noisier one"
    );
}

#[test]
fn kitti_frames_give_the_same_detections_on_every_backend() {
    let Some(dir) = require_data("vehicles") else {
        return;
    };
    let f = load_kitti(&dir.join("vehicle_kitti_tiny"))
        .unwrap()
        .remove(7);
    let gray = gray_of(&f.image);
    let cam = kitti_camera(f.intrinsics, gray.width(), gray.height());
    // A loose bound, so that several niches' results are compared.
    let p = VehicleParams {
        max_energy: 0.0,
        ..Default::default()
    };
    let want = detect_vehicles(&Context::cpu(), &gray, &cam, &p).unwrap();
    assert!(want.len() >= 2, "frame 7 has detections on the CPU");
    for ctx in gpu_contexts() {
        assert_eq!(
            detect_vehicles(ctx, &gray, &cam, &p).unwrap(),
            want,
            "{}",
            ctx.adapter_info()
        );
    }
}

#[test]
fn the_same_seed_gives_the_same_detections_on_every_backend() {
    let cam = road_camera(320, 240);
    let mut rng = rng("vehicles::backends");
    let (img, _) = render_rear(&mut rng, &cam).unwrap();
    let p = VehicleParams {
        levels: 2,
        seed: 3,
        max_energy: 0.0,
        seed_energy: 0.0,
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
    assert_eq!(
        detect_vehicles(&Context::cpu(), &img, &cam, &p).unwrap(),
        want
    );
}

/// The rig's rears (varied body and window greys, lighting, positions): the fraction found at
/// IoU >= 0.7, with a floor just under what the detector reaches.
#[test]
fn rendered_rears_are_found() {
    let cam = road_camera(640, 480);
    let mut rng = rng("vehicles::rendered");
    let ctx = Context::cpu();
    let n = 60;
    let (mut found, mut ious) = (0, Vec::new());
    for k in 0..n {
        let (img, gt) = render_rear(&mut rng, &cam).unwrap();
        let p = VehicleParams {
            seed: k,
            ..Default::default()
        };
        let d = detect_vehicles(&ctx, &img, &cam, &p).unwrap();
        let best = d.iter().map(|d| eval::iou(d.bbox, gt)).fold(0.0, f64::max);
        ious.push(best);
        found += (best >= 0.7) as u32;
    }
    eprintln!("vehicles: {found} of {n} rendered rears found with IoU >= 0.7; IoUs {ious:.2?}");
    assert!(
        found * 100 >= n as u32 * FLOOR_RENDERED_PERCENT,
        "found {found} of {n}"
    );
}

/// Floor of [`rendered_rears_are_found`], percent. Since the camera's horizon was fixed (it
/// was mirrored about cy), the rig's sky meets the road at the true horizon, across the upper
/// part of every rear taller than the camera: 191 of 240 found over eight seeds (20-27 of 30
/// a run; 93 % before, against the wrong horizon). The misses are boxes cut at the horizon.
/// The scenes are random each run: over 31 seeds of 30 scenes the count ran 19 to 27 (mean
/// 24, sd 2.4), so a floor of 65 % of 30 failed about one run in fifteen (CI seed
/// 1797942671771480782: 19 of 30). Now 60 scenes a run (over 17 seeds: 41 to 54, mean 47.5,
/// sd 3.8) and the floor at 55 % (33 of 60), 3.8 sd under that mean.
const FLOOR_RENDERED_PERCENT: u32 = 55;

#[test]
fn bad_input_is_refused() {
    let cam = road_camera(320, 240);
    let img = Image::<u8>::filled(320, 240, 100).unwrap();
    let ctx = Context::cpu();
    let d = VehicleParams::default();
    let w = d.weights;
    for (arg, bad) in [
        (
            "niche_population",
            VehicleParams {
                niche_population: 2,
                ..d.clone()
            },
        ),
        (
            "crossover",
            VehicleParams {
                crossover: 1.5,
                ..d.clone()
            },
        ),
        // Amounts of work past the caps (an unbounded search or allocation before).
        (
            "niches",
            VehicleParams {
                niches: usize::MAX,
                ..d.clone()
            },
        ),
        (
            "niche_population",
            VehicleParams {
                niche_population: usize::MAX,
                ..d.clone()
            },
        ),
        (
            "generations",
            VehicleParams {
                generations: u32::MAX,
                ..d.clone()
            },
        ),
        (
            "niche_population",
            VehicleParams {
                tournament: usize::MAX,
                ..d.clone()
            },
        ),
        (
            "width_m",
            VehicleParams {
                width_m: (2.0, 1.0),
                ..d.clone()
            },
        ),
        (
            "height_m",
            VehicleParams {
                height_m: (1.0, f64::NAN),
                ..d.clone()
            },
        ),
        (
            "lateral_m",
            VehicleParams {
                lateral_m: f64::NAN,
                ..d.clone()
            },
        ),
        (
            "levels",
            VehicleParams {
                levels: 0,
                ..d.clone()
            },
        ),
        (
            "lane",
            VehicleParams {
                lane: Some((2.0, -2.0)),
                ..d.clone()
            },
        ),
        (
            "max_energy",
            VehicleParams {
                max_energy: f64::NAN,
                ..d.clone()
            },
        ),
        (
            "k_sim",
            VehicleParams {
                weights: vehicle_vision::energy::Weights {
                    k_sim: f64::INFINITY,
                    ..w
                },
                ..d.clone()
            },
        ),
        (
            "weights.k_grad",
            VehicleParams {
                weights: vehicle_vision::energy::Weights { k_grad: -1.0, ..w },
                ..d.clone()
            },
        ),
        (
            "finest_level",
            VehicleParams {
                finest_level: 3,
                ..d.clone()
            },
        ),
        (
            "band_px",
            VehicleParams {
                band_px: 0,
                ..d.clone()
            },
        ),
    ] {
        match detect_vehicles(&ctx, &img, &cam, &bad) {
            Err(Error::InvalidInput { arg: a, .. }) => assert_eq!(a, arg),
            other => panic!("{arg}: {other:?}"),
        }
    }
    let small = Image::<u8>::filled(100, 100, 0).unwrap();
    assert!(matches!(
        detect_vehicles(&ctx, &small, &cam, &d),
        Err(Error::InvalidInput { arg: "frame", .. })
    ));
    // A flat road: nothing passes the energy bound.
    assert!(detect_vehicles(&ctx, &img, &cam, &d).unwrap().is_empty());
    // A camera looking above the horizon sees no road: no detection, no error.
    let up = Camera {
        pose: vehicle_vision::camera::Pose {
            pitch: -0.6,
            ..cam.pose
        },
        ..cam
    };
    assert!(detect_vehicles(&ctx, &img, &up, &d).unwrap().is_empty());
    assert!(
        baseline::detect(&img, &up, &baseline::BaselineParams::default())
            .unwrap()
            .is_empty()
    );
    // KITTI folders: empty, a malformed label row (the error names the file and line).
    let tmp = std::env::temp_dir().join(format!("vv-kitti-bad-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    for sub in ["image_2", "label_2", "calib"] {
        std::fs::create_dir_all(tmp.join(sub)).unwrap();
    }
    let e = load_kitti(&tmp).unwrap_err().to_string();
    assert!(e.contains("no NNNNNN.png"), "{e}");
    img.save(tmp.join("image_2/000003.png")).unwrap();
    std::fs::write(
        tmp.join("calib/000003.txt"),
        "P2: 700 0 160 0 0 700 120 0 0 0 1 0\n",
    )
    .unwrap();
    std::fs::write(
        tmp.join("label_2/000003.txt"),
        "Car 0.00 0 1.85 100 100 150 140 1.67 1.87 3.69 -16.53 2.39 58.49 1.57\nCar 0.00 zero 1.85 100 100 150 140 1 1 1 1 1 1 1\n",
    )
    .unwrap();
    let e = load_kitti(&tmp).unwrap_err().to_string();
    assert!(e.contains("000003.txt:2"), "{e}");
    std::fs::remove_dir_all(&tmp).unwrap();
}
