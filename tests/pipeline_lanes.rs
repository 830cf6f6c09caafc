//! Lanes pipeline: TuSimple accuracy on the report halves of the shared sets beside the
//! baseline (floors just under what is reached), the same lines on every backend, bad input.

mod common;

use common::*;
use vehicle_vision::camera::{Camera, Intrinsics, Pose};
use vehicle_vision::pipelines::lanes::eval::{
    design_camera, evaluate, evaluate_drives, evaluate_rig, grey_frames, load_set, RigReport,
};
use vehicle_vision::pipelines::lanes::rig;
use vehicle_vision::pipelines::lanes::{
    auto_calibrate, default_focal, LaneDetector, LaneParams, TrackParams,
};
use vehicle_vision::{Context, Error, Image};

/// Report-half near-row accuracy of the detector and the baseline on one set.
fn report_accuracy(set_dir: &str) -> Option<((f64, f64), (f64, f64))> {
    let dir = require_data("pipeline_lanes::tusimple")?.join(set_dir);
    let set = load_set(&dir).unwrap();
    let r = evaluate(&Context::cpu(), &set, &LaneParams::default(), None, |_| {
        Ok(())
    })
    .unwrap();
    let det = r.tallies[1][0][0].means();
    let base = r.tallies[1][1][0].means();
    eprintln!("{set_dir}: report near detector {det:?}, baseline {base:?}");
    Some(((det.0, det.1), (base.0, base.1)))
}

#[test]
fn tusimple_report_halves_beat_the_baseline() {
    // Measured: sample 65.7 % (baseline 30.6 %), LaneNet 68.9 % (baseline 47.2 %).
    for (set, floor) in [
        ("lane_tusimple_sample", 0.60),
        ("lane_tusimple_lanenet", 0.62),
    ] {
        let Some(((acc, false_rate), (base_acc, _))) = report_accuracy(set) else {
            return;
        };
        assert!(acc >= floor, "{set}: accuracy {acc:.3} < {floor}");
        assert!(
            acc > base_acc,
            "{set}: {acc:.3} not above the baseline's {base_acc:.3}"
        );
        assert!(false_rate <= 0.45, "{set}: false lanes {false_rate:.3}");
    }
}

/// The rig: 30 random scenes (camera pitched ±2° off the detector's nominal pitch). Measured
/// over 200 scenes of two seeds: 97.2-98.7 % of the lines found, 98.8-99.1 % typed right,
/// 6 false lines, pitch error median 0.007-0.008°, offset error median 6-7 mm; 30-scene runs
/// found 92.8-100 %.
#[test]
fn rig_lines_types_offset_and_pitch() {
    use rand::Rng;
    let seed = rng("pipeline_lanes::rig").random();
    let r = evaluate_rig(&Context::cpu(), 30, seed, &LaneParams::default(), |_, _| ()).unwrap();
    eprint!("{}", r.text());
    let found = r.matched as f64 / r.lines as f64;
    assert!(found >= 0.88, "found {found:.3}");
    assert!(r.type_accuracy() >= 0.92, "types {:.3}", r.type_accuracy());
    assert!(r.false_lines <= 6, "{} false lines", r.false_lines);
    let pitch = RigReport::median(&r.pitch_errors).unwrap();
    let offset = RigReport::median(&r.offset_errors).unwrap();
    assert!(pitch <= 0.2, "pitch error {pitch:.3}°");
    assert!(offset <= 0.1, "offset error {offset:.3} m");
    assert!(
        r.pitch_errors.len() >= 24,
        "{} scenes with a pitch",
        r.pitch_errors.len()
    );
}

#[test]
fn rig_drives_warn_departures_in_time() {
    use rand::Rng;
    // Three drives of 40 s (1800 frames at 15 a second): about ten manoeuvres.
    let seed = rng("pipeline_lanes::drives").random();
    let r = evaluate_drives(
        &Context::cpu(),
        3,
        40.0,
        seed,
        &LaneParams::default(),
        &TrackParams::default(),
        |_| (),
    )
    .unwrap();
    eprint!("{}", r.text());
    // At least two manoeuvres a drive, the indicator alternated: at least 3 due (seed
    // 1798146593302898469 drew 1 of 7 when the indicator was drawn afresh each time).
    assert!(r.due >= 3, "{} manoeuvres due a warning", r.due);
    // Replay seeds 1-8 warned all 43 due at least 0.5 s early; a floor of 80 % here.
    assert!(
        r.in_time as f64 >= 0.8 * r.due as f64,
        "{} of {} warned in time",
        r.in_time,
        r.due
    );
    assert_eq!(
        r.intended_warned, 0,
        "lane changes with the indicator warned"
    );
    // Replay seeds 1-8: 0-3 in 1,800 frames (5 in all); random seeds draw clusters (seed
    // 1797482285430119568 gave 5 in 1,800 frames when this was written, 1 now; seed
    // 1798200189515082455, a 3.30 m lane, 6 before `centre_band_m`, 3 with it). A ceiling of
    // 3 a 1,000 frames.
    assert!(
        r.false_alarms as f64 <= 3.0 * r.frames as f64 / 1000.0,
        "{} false alarms in {} frames",
        r.false_alarms,
        r.frames
    );
    let off = RigReport::median(&r.offset_errors).unwrap();
    // Taken 6 m ahead, against the truth at the car: 71 mm on the design drives.
    assert!(off <= 0.12, "tracked offset error {off:.3} m");
    let right: usize = (0..4).map(|k| r.roads[k][k]).sum();
    // Replay seeds 1-8: 90.2-100% (six at 100%); CI's seeds 1798137720279709581 and
    // 1798146593302898469: 91.8% and 100%. Lines are typed over the rows in view: typed over
    // all rows, a far edge line partly outside the view was dashed and the first seed gave
    // 82.5%. A floor of 85%.
    assert!(
        right as f64 >= 0.85 * r.frames as f64,
        "road types {:?}",
        r.roads
    );
}

#[test]
fn rig_scenes_give_the_same_lines_and_types_on_every_backend() {
    use rand::SeedableRng;
    let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
    for _ in 0..3 {
        let scene = rig::render(&mut rng, 640, 360).unwrap();
        let cpu_ctx = Context::cpu();
        let want = LaneDetector::new(&cpu_ctx, &scene.camera, LaneParams::default())
            .unwrap()
            .detect(&scene.image)
            .unwrap();
        assert!(!want.lines.is_empty());
        for ctx in gpu_contexts() {
            let det = LaneDetector::new(ctx, &scene.camera, LaneParams::default()).unwrap();
            assert_eq!(
                det.detect(&scene.image).unwrap(),
                want,
                "{}",
                ctx.adapter_info()
            );
        }
    }
}

fn calibrated(dir: &std::path::Path) -> (Camera, Vec<Image<u8>>) {
    let set = load_set(dir).unwrap();
    let grays = grey_frames(&set).unwrap();
    let refs: Vec<&Image<u8>> = grays.iter().collect();
    let cam = design_camera(&Context::cpu(), &set, &refs, None, &LaneParams::default()).unwrap();
    (cam, grays)
}

#[test]
fn the_same_lines_on_every_backend() {
    let Some(data) = require_data("pipeline_lanes::backends") else {
        return;
    };
    let (cam, grays) = calibrated(&data.join("lane_tusimple_sample"));
    // A plausible calibration: looking a few degrees down, a car's camera height.
    assert!(
        (2.0..12.0).contains(&cam.pose.pitch.to_degrees()),
        "{cam:?}"
    );
    assert!((1.0..2.5).contains(&cam.pose.height), "{cam:?}");
    let p = LaneParams::default();
    let cpu_ctx = Context::cpu();
    let want: Vec<_> = {
        let det = LaneDetector::new(&cpu_ctx, &cam, p).unwrap();
        grays
            .iter()
            .step_by(3)
            .map(|g| det.detect(g).unwrap())
            .collect()
    };
    assert!(want.iter().any(|l| l.ego.is_some()));
    for ctx in gpu_contexts() {
        let det = LaneDetector::new(ctx, &cam, p).unwrap();
        for (g, w) in grays.iter().step_by(3).zip(&want) {
            assert_eq!(&det.detect(g).unwrap(), w, "{}", ctx.adapter_info());
        }
    }
}

fn level_camera(w: u32, h: u32, pitch_deg: f64) -> Camera {
    Camera {
        width: w,
        height: h,
        intrinsics: Intrinsics {
            fx: default_focal(w),
            fy: default_focal(w),
            cx: w as f64 / 2.0,
            cy: h as f64 / 2.0,
            distortion: Default::default(),
        },
        pose: Pose {
            height: 1.5,
            pitch: pitch_deg.to_radians(),
            ..Default::default()
        },
    }
}

#[test]
fn bad_input_is_named() {
    let ctx = Context::cpu();
    let cam = level_camera(320, 180, 6.0);
    let ok = LaneParams::default();
    for (bad, arg) in [
        (
            LaneParams {
                m_per_px: 0.0,
                ..ok
            },
            "m_per_px",
        ),
        (LaneParams { far_m: 3.0, ..ok }, "far_m"),
        (
            LaneParams {
                near_m: f64::NAN,
                ..ok
            },
            "near_m",
        ),
        (
            LaneParams {
                lane_width_m: (4.0, 3.0),
                ..ok
            },
            "lane_width_m",
        ),
        (LaneParams { max_lines: 0, ..ok }, "max_lines"),
    ] {
        assert!(
            matches!(LaneDetector::new(&ctx, &cam, bad), Err(Error::InvalidInput { arg: a, .. }) if a == arg),
            "{arg}"
        );
    }
    // A frame of another size than the camera's.
    let det = LaneDetector::new(&ctx, &cam, ok).unwrap();
    assert!(matches!(
        det.detect(&Image::filled(100, 50, 0).unwrap()),
        Err(Error::InvalidInput { arg: "frame", .. })
    ));
    // A flat grey road: no line, no lane, no error.
    let flat = det.detect(&Image::filled(320, 180, 120).unwrap()).unwrap();
    assert!(flat.lines.is_empty() && flat.ego.is_none());
    // A camera looking above the horizon sees no ground: refused.
    assert!(LaneDetector::new(&ctx, &level_camera(320, 180, -30.0), ok).is_err());
    // Auto-calibration: no frames, frames of two sizes, frames without lines.
    let a = Image::filled(320, 180, 120).unwrap();
    let b = Image::filled(160, 90, 120).unwrap();
    assert!(matches!(
        auto_calibrate(&ctx, &[], 300.0, &ok),
        Err(Error::InvalidInput { arg: "frames", .. })
    ));
    assert!(auto_calibrate(&ctx, &[&a, &b], 300.0, &ok).is_err());
    assert!(matches!(
        auto_calibrate(&ctx, &[&a], 300.0, &ok),
        Err(Error::InvalidInput { arg: "frames", .. })
    ));
    assert!(matches!(
        auto_calibrate(&ctx, &[&a], f64::NAN, &ok),
        Err(Error::InvalidInput { arg: "fx", .. })
    ));
    // Label folders: neither format, and a malformed JSON line named by its number.
    let dir = std::env::temp_dir().join(format!("vv-lanes-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    assert!(load_set(&dir).is_err());
    std::fs::write(
        dir.join("label_data.json"),
        "{\"raw_file\": \"a.jpg\", \"h_samples\": [1, 2], \"lanes\": [[1, 2]]}\n{\"lanes\": 3}\n",
    )
    .unwrap();
    let e = load_set(&dir).unwrap_err().to_string();
    assert!(e.contains("line 2"), "{e}");
}

/// A bird's-eye mark image of the default view (16 x 30 m at 0.05 m) with a vertical line
/// at column 100 painted on the rows `paint` says.
fn painted(paint: impl Fn(u32) -> bool) -> Image<u8> {
    Image::from_fn(320, 600, |x, y| {
        if (99..=101).contains(&x) && paint(y) {
            255
        } else {
            0
        }
    })
    .unwrap()
}

fn vertical() -> vehicle_vision::hough::Line {
    vehicle_vision::hough::Line {
        rho: 100.0,
        theta: 0.0,
        votes: 100,
        rho_bin: 0,
        theta_bin: 0,
    }
}

#[test]
fn a_line_is_typed_over_the_rows_in_view() {
    use vehicle_vision::pipelines::lanes::{line_type_in_view, LineType};
    let p = LaneParams::default();
    // A solid edge line whose near 45% lies below the frame's corner: unseen, not a gap.
    let view = Image::from_fn(320, 600, |_, y| if y < 330 { 255 } else { 0 }).unwrap();
    let marks = painted(|y| y < 330);
    let (kind, duty) = line_type_in_view(&marks, &view, &vertical(), &p).unwrap();
    assert_eq!(kind, LineType::Continuous, "duty {duty}");
    assert_eq!(duty, 1.0);
    // Dashes (3.05 m, 9.15 m gaps) seen over the far 16.5 m only stay dashes.
    let dashes = painted(|y| y < 330 && (y as f64 * 0.05 + 1.0) % 12.2 < 3.05);
    assert_eq!(
        line_type_in_view(&dashes, &view, &vertical(), &p)
            .unwrap()
            .0,
        LineType::Dashed
    );
    // A view of another size is refused by name.
    let small = Image::from_fn(10, 10, |_, _| 255u8).unwrap();
    match line_type_in_view(&marks, &small, &vertical(), &p) {
        Err(Error::InvalidInput { arg, .. }) => assert_eq!(arg, "view"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn dashes_and_dots_are_typed_at_every_phase_and_view_length() {
    use vehicle_vision::pipelines::lanes::{line_type_in_view, LineType};
    // Normal dashes (12.2 m periods) fill 1.2-2.5 periods of a 15-30 m view; their second
    // harmonic (6.1 m) lies near the merge bound (6 m) and outweighs the fundamental split
    // over two bins (the strongest bin alone typed 132 of these 5,488 dashes merge).
    let p = LaneParams::default();
    let mut wrong = Vec::new();
    for rows in (300..=600).step_by(20) {
        let view = Image::from_fn(320, 600, |_, y| if y < rows { 255 } else { 0 }).unwrap();
        let typed = |marks: &Image<u8>| line_type_in_view(marks, &view, &vertical(), &p).unwrap().0;
        for q in 0..49 {
            let phase = q as f64 * 0.25;
            // Dashes 2-5 m long as wear and blur leave them, 3.05 m painted.
            for dash in [2.0f64, 2.5, 3.05, 3.5, 4.0, 4.5, 5.0] {
                let marks = painted(|y| y < rows && (y as f64 * 0.05 + phase) % 12.2 < dash);
                if typed(&marks) != LineType::Dashed {
                    wrong.push(format!(
                        "dashes {dash} m, view {rows} rows, phase {phase} m"
                    ));
                }
            }
            // Merge dots (0.9 m, 2.7 m gaps).
            let dots = painted(|y| y < rows && (y as f64 * 0.05 + phase) % 3.6 < 0.9);
            if typed(&dots) != LineType::Merge {
                wrong.push(format!("dots, view {rows} rows, phase {phase} m"));
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "{} mistyped: {:?}",
        wrong.len(),
        &wrong[..wrong.len().min(8)]
    );
}

#[test]
fn the_view_is_the_ground_the_camera_sees() {
    // A low wide-angle camera turned 8 degrees: the view's near corners on one side and
    // its far corners on the other lie outside the frame.
    let cam = rig::rig_camera(640, 360, 1.2, 4.0, 8.0);
    let p = LaneParams::default();
    let ctx = Context::cpu();
    let det = LaneDetector::new(&ctx, &cam, p).unwrap();
    let region = det.region();
    let view = det.view();
    let (mut seen, mut wrong) = (0usize, 0usize);
    for y in 0..view.height() {
        for x in 0..view.width() {
            let q = cam.ground_to_pixel(region.ground_of(x, y));
            // Within 1/16 px of the frame's edge the map's 1/32 px rounding decides.
            let m = 1.0 / 16.0;
            let inside =
                q.is_some_and(|q| q.x >= m && q.y >= m && q.x <= 639.0 - m && q.y <= 359.0 - m);
            let outside =
                q.is_none_or(|q| q.x < -m || q.y < -m || q.x > 639.0 + m || q.y > 359.0 + m);
            let v = view.get(x, y).unwrap() != 0;
            seen += v as usize;
            wrong += ((v && outside) || (!v && inside)) as usize;
        }
    }
    let all = (view.width() * view.height()) as usize;
    assert_eq!(wrong, 0);
    assert!(seen > all / 4 && seen < all, "{seen} of {all} pixels seen");
}
