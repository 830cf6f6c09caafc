//! PISALA pipeline: accuracy on the synthetic rig against its ground truth (stated floors per
//! suite), the same detections on every backend, the real Pi-car frames, bad input.

mod common;

use common::*;
use vehicle_vision::camera::Camera;
use vehicle_vision::pipelines::pisala::baseline::Baseline;
use vehicle_vision::pipelines::pisala::eval::{self, SuiteRun};
use vehicle_vision::pipelines::pisala::rig::{self, Board, Geometry, Suite};
use vehicle_vision::pipelines::pisala::{LineDetector, LineParams, Polarity, Scan, Status};
use vehicle_vision::{Context, Error, Image};

#[cfg(feature = "eval")]
fn run(suite: Suite, board: Board) -> SuiteRun {
    eval::run_suite(&Context::cpu(), suite, board, 0, &|_| ()).unwrap()
}

fn run_on(geometry: Geometry, suite: Suite, board: Board, seed: u64) -> SuiteRun {
    let r = rig::Rig::with_geometry(suite, board, seed, geometry);
    eval::run_rig(&Context::cpu(), &r, &|_| ()).unwrap()
}

#[test]
fn nominal_suite_meets_the_targets_on_both_boards_and_rigs() {
    for g in Geometry::ALL {
        for board in [Board::White, Board::Grey] {
            let r = run_on(g, Suite::Nominal, board, 0);
            let s = r.stats("large");
            eprintln!("nominal {} {}: {s:?}", g.name, board.name());
            assert_eq!(s.n_images, 165);
            assert_eq!(
                s.tp,
                100.0,
                "nominal {} {}: TP {}",
                g.name,
                board.name(),
                s.tp
            );
            assert!(s.strict_high >= 95.0, "strict high {}", s.strict_high);
            assert!(s.p95_rho_mm <= 5.0 && s.p95_phi_deg <= 1.0, "{s:?}");
            assert_eq!(r.stats("small").n_images, 9);
            assert_eq!(r.stats("medium").n_images, 63);
            // The baseline ran on the same frames.
            assert_eq!(r.baseline_stats("large").n_images, 165);
        }
    }
}

#[test]
fn every_suite_keeps_its_floor_and_the_baseline_never_leads() {
    // Seed 5, not used in the design (seeds 0, 1, 11 were). Measured: 100 % TP everywhere
    // but wear on the high rig's grey board (96.4 %, as the baseline's); the floors sit just
    // under that. Wear on the stained board is the one suite under the 98 % target on some
    // seeds (91.5-97.6 % on 4 of 10; the baseline 56-93 % there).
    for g in Geometry::ALL {
        for suite in Suite::ALL {
            for board in suite.boards() {
                let r = run_on(g, suite, board, 5);
                let (s, b) = (r.stats("large"), r.baseline_stats("large"));
                let name = format!("{} {} {}", g.name, suite.name(), board.name());
                eprintln!(
                    "{name}: detector {:.1} / {:.1}, baseline {:.1} / {:.1}",
                    s.tp, s.strict_high, b.tp, b.strict_high
                );
                let floor = if suite == Suite::Wear && board == Board::Grey {
                    96.0
                } else {
                    98.0
                };
                assert!(s.tp >= floor, "{name}: TP {} < {floor}", s.tp);
                assert!(
                    s.tp >= b.tp - 1.0,
                    "{name}: TP {} against the baseline's {}",
                    s.tp,
                    b.tp
                );
                if let Some(o) = r.oracle_stats("large") {
                    assert!(
                        s.strict_high >= o.strict_high - 2.0,
                        "{name}: strict high {} against the oracle's {}",
                        s.strict_high,
                        o.strict_high
                    );
                }
            }
        }
    }
}

#[test]
fn steep_lines_on_the_stained_board_are_found() {
    // The failure this detector was fixed for: with the row scan alone, lines turned by 60-70°
    // on the grey board locked onto stain edges. Every such pose, on both rigs and three
    // seeds, must now be a TP.
    for g in Geometry::ALL {
        for seed in [2, 3, 4] {
            let r = run_on(g, Suite::Nominal, Board::Grey, seed);
            for ((e, o), d) in r.experiments.iter().zip(&r.outcomes).zip(&r.detections) {
                if e.psi_deg.abs() >= 60.0 {
                    assert!(
                        matches!(o, eval::Outcome::Found { tp: true, .. }),
                        "{} seed {seed} #{} psi {}: {o:?} ({:?} scan)",
                        g.name,
                        e.index,
                        e.psi_deg,
                        d.scan
                    );
                }
            }
            // The column scan is what finds them.
            let cols = r
                .experiments
                .iter()
                .zip(&r.detections)
                .filter(|(e, d)| e.psi_deg.abs() >= 60.0 && d.scan == Scan::Columns)
                .count();
            assert!(
                cols >= 30,
                "{} seed {seed}: {cols} of 44 steep poses by columns",
                g.name
            );
        }
    }
}

#[test]
fn the_row_scan_alone_fails_where_the_issue_said() {
    // The paper's detector (rows only, window up to 72°) on the steep poses of the frames of
    // `steep_lines_on_the_stained_board_are_found`: it loses some of them, so that test is
    // not vacuous.
    let ctx = Context::cpu();
    let (mut tp, mut n) = (0, 0);
    for g in Geometry::ALL {
        for seed in [2, 3, 4] {
            let r = rig::Rig::with_geometry(Suite::Nominal, Board::Grey, seed, g);
            let rows_only = LineParams {
                columns: false,
                max_angle_deg: 72.0,
                ..eval::detector_params(Suite::Nominal, &g)
            };
            let det = LineDetector::new(&ctx, &r.calibrated_camera(), rows_only).unwrap();
            let frames: Vec<_> = rig::experiments()
                .iter()
                .filter(|e| e.psi_deg.abs() >= 60.0)
                .map(|e| r.frame(e))
                .collect();
            let imgs: Vec<&Image<u8>> = frames.iter().map(|f| &f.image).collect();
            let got = det.detect_batch(&imgs).unwrap();
            n += frames.len();
            tp += frames
                .iter()
                .zip(&got)
                .filter(|(f, d)| {
                    matches!(
                        eval::score(eval::centre_on_floor(d), &f.truth),
                        eval::Outcome::Found { tp: true, .. }
                    )
                })
                .count();
        }
    }
    eprintln!("rows only, |psi| >= 60: {tp} of {n} TP");
    assert!(tp < n, "rows alone found every steep line");
}

#[test]
fn failures_are_listed_with_their_pose() {
    let r = run_on(Geometry::LOW, Suite::Colours, Board::Grey, 0);
    let text = eval::failures_text(std::slice::from_ref(&r));
    // The baseline misses many bright paints on the grey board; each line names the pose.
    let lines: Vec<&str> = text.lines().filter(|l| l.starts_with("baseline")).collect();
    let fails = r
        .baseline_outcomes
        .iter()
        .filter(|o| !matches!(o, eval::Outcome::Found { tp: true, .. }))
        .count();
    assert_eq!(lines.len(), fails);
    assert!(fails > 0);
    assert!(lines
        .iter()
        .all(|l| l.contains(" psi ") && l.contains(" Rx ")));
}

#[test]
fn every_backend_gives_the_same_detections() {
    let ctxs = all_contexts();
    let exps = rig::experiments();
    for (suite, board) in [(Suite::Clutter, Board::Grey), (Suite::Colours, Board::Dark)] {
        let r = rig::Rig::new(suite, board, 3);
        let frames: Vec<Image<u8>> = exps.iter().step_by(7).map(|e| r.frame(e).image).collect();
        let refs: Vec<&Image<u8>> = frames.iter().collect();
        let params = eval::detector_params(suite, &rig::Geometry::LOW);
        let want = LineDetector::new(ctxs[ctxs.len() - 1], &r.calibrated_camera(), params)
            .unwrap()
            .detect_batch(&refs)
            .unwrap();
        assert!(want.iter().filter(|d| d.status == Status::Detected).count() > refs.len() / 2);
        for ctx in &ctxs[..ctxs.len() - 1] {
            let det = LineDetector::new(ctx, &r.calibrated_camera(), params).unwrap();
            let got = det.detect_batch(&refs).unwrap();
            assert_eq!(got, want, "{} on {}", suite.name(), ctx.backend());
            // Candidates too (the kernel part), frame by frame.
            let c = det.scan(&refs[..3]).unwrap();
            let w = LineDetector::new(ctxs[ctxs.len() - 1], &r.calibrated_camera(), params)
                .unwrap()
                .scan(&refs[..3])
                .unwrap();
            assert_eq!(c, w);
        }
    }
}

#[test]
fn same_seed_same_result_and_the_seed_matters() {
    let r = rig::Rig::new(Suite::Wear, Board::Grey, 0);
    let f = r.frame(&rig::experiments()[40]).image;
    let ctx = Context::cpu();
    let cam = r.calibrated_camera();
    let det = LineDetector::new(&ctx, &cam, LineParams::default()).unwrap();
    assert_eq!(det.detect(&f).unwrap(), det.detect(&f).unwrap());
    // Frames from two rig seeds differ (noise and board), the truth does not.
    let g = rig::Rig::new(Suite::Wear, Board::Grey, 1).frame(&rig::experiments()[40]);
    assert_ne!(g.image, f);
}

#[test]
fn calibration_oracle_agrees_with_the_detector_at_the_nominal_pose() {
    // At the nominal pose the oracle (true image line, nominal calibration) is exact, and the
    // detector reaches it: every experiment is a TP for both.
    let r = rig::Rig::new(Suite::Nominal, Board::Grey, 0);
    let cam = r.calibrated_camera();
    for e in rig::experiments().iter().step_by(5) {
        let o = eval::oracle(e, &cam, &cam).expect("in view");
        let (er, ep) = eval::errors(&o, &rig::ground_truth(e));
        assert!(er < 1e-6 && ep < 1e-6, "{e:?}: {er} {ep}");
    }
    // A 5° yaw error moves the floor line of the oracle by about the turntable distance times
    // the angle: no longer strict-high.
    let e = rig::experiments()[82];
    let turned = rig::camera(
        rig::PITCH_DEG,
        5.0,
        rig::CAMERA_HEIGHT_M,
        Default::default(),
    );
    let o = eval::oracle(&e, &turned, &cam).unwrap();
    let (er, ep) = eval::errors(&o, &rig::ground_truth(&e));
    assert!(ep > 4.0 || er > 10.0, "{er} {ep}");
}

#[test]
fn real_pi_car_frames() {
    let Some(dir) = require_data("pipeline_pisala::real") else {
        return;
    };
    let mut paths = Vec::new();
    for d in [
        dir.join("floor_line_pi_car"),
        dir.join("floor_line_pi_car/video_frames"),
    ] {
        let mut v: Vec<_> = std::fs::read_dir(&d)
            .unwrap()
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "jpg"))
            .collect();
        v.sort();
        paths.extend(v);
    }
    assert_eq!(paths.len(), 54);
    let frames: Vec<Image<u8>> = paths
        .iter()
        .map(|p| vehicle_vision::cpu::color::to_gray(&Image::open_rgb(p).unwrap()).unwrap())
        .collect();
    let refs: Vec<&Image<u8>> = frames.iter().collect();
    // The assumed camera: Pi camera v1 at 320x240 (fx = fy = 317 px), 10 cm up, pitched 60°
    // down; 19 mm black tape.
    let cam = Camera {
        width: 320,
        height: 240,
        intrinsics: vehicle_vision::camera::Intrinsics {
            fx: 317.0,
            fy: 317.0,
            cx: 159.5,
            cy: 119.5,
            distortion: Default::default(),
        },
        pose: vehicle_vision::camera::Pose {
            height: 0.10,
            pitch: 60f64.to_radians(),
            ..Default::default()
        },
    };
    let params = LineParams {
        line_width_mm: 19.0,
        ..Default::default()
    };
    let mut found = Vec::new();
    for ctx in all_contexts() {
        let d = LineDetector::new(ctx, &cam, params)
            .unwrap()
            .detect_batch(&refs)
            .unwrap();
        found.push(d);
    }
    for f in &found[1..] {
        assert_eq!(f, &found[0]);
    }
    let names: Vec<String> = paths
        .iter()
        .map(|p| p.file_stem().unwrap().to_string_lossy().to_string())
        .collect();
    let hit = |n: &str| found[0][names.iter().position(|x| x == n).unwrap()].centre;
    // Straight tape in clear view (checked by eye on the overlays): a line, and it runs
    // top to bottom within 25° of the image's vertical.
    for n in [
        "line2_f000",
        "line4_f000",
        "line1_f029",
        "data_f000",
        "small_f085",
    ] {
        let c = hit(n).unwrap_or_else(|| panic!("{n}: no line"));
        let (dx, dy) = (c.x2 - c.x1, c.y2 - c.y1);
        assert!(dy.abs() > 100.0 && dx.abs() < dy.abs() * 0.47, "{n}: {c:?}");
    }
    // Frames without tape in view give nothing.
    for n in ["line1_f049", "line2_f123"] {
        assert!(hit(n).is_none(), "{n}: a line where there is no tape");
    }
    let n = found[0].iter().filter(|d| d.centre.is_some()).count();
    eprintln!("pi car: {n} of {} frames give a line", refs.len());
    assert!(n >= 20, "{n} frames with a line");
}

#[test]
fn bad_input_is_refused_or_not_detected() {
    let ctx = Context::cpu();
    let cam = rig::nominal_camera();
    let det = LineDetector::new(&ctx, &cam, LineParams::default()).unwrap();
    // Wrong frame size.
    let small = Image::<u8>::filled(100, 80, 200).unwrap();
    assert!(matches!(
        det.detect(&small),
        Err(Error::InvalidInput { arg: "frame", .. })
    ));
    // All white, all black, and a frame with a line on only three rows.
    for v in [0u8, 255, 128] {
        let f = Image::<u8>::filled(rig::WIDTH, rig::HEIGHT, v).unwrap();
        let d = det.detect(&f).unwrap();
        assert_eq!(d.status, Status::TooFewPoints);
        assert!(d.centre.is_none() && d.left.is_none());
    }
    let mut f = Image::<u8>::filled(rig::WIDTH, rig::HEIGHT, 200).unwrap();
    for y in 130..133 {
        for x in 80..90 {
            f.set(x, y, 20);
        }
    }
    let d = det.detect(&f).unwrap();
    assert_ne!(d.status, Status::Detected);
    // A camera looking above the horizon, bad widths, NaN.
    let mut up = cam;
    up.pose.pitch = -0.8;
    assert!(LineDetector::new(&ctx, &up, LineParams::default()).is_err());
    for w in [0.0, -5.0, f64::NAN, f64::INFINITY] {
        let p = LineParams {
            line_width_mm: w,
            ..Default::default()
        };
        assert!(LineDetector::new(&ctx, &cam, p).is_err(), "width {w}");
    }
    let p = LineParams {
        polarity: Polarity::Either,
        width_tolerance: 1.5,
        ..Default::default()
    };
    assert!(LineDetector::new(&ctx, &cam, p).is_err());
    // A degenerate camera (one pixel wide) does not panic; its frames give nothing.
    let mut tiny = cam;
    tiny.width = 1;
    if let Ok(t) = LineDetector::new(&ctx, &tiny, LineParams::default()) {
        let f = Image::<u8>::filled(1, rig::HEIGHT, 90).unwrap();
        assert_eq!(t.detect(&f).unwrap().status, Status::TooFewPoints);
    }
    // An empty batch is fine and gives nothing.
    assert!(det.detect_batch(&[]).unwrap().is_empty());
    // The baseline: wrong size refused, flat frames give nothing, a bad camera is refused.
    let base = Baseline::new(&ctx, &cam, &LineParams::default()).unwrap();
    assert!(matches!(
        base.detect(&small),
        Err(Error::InvalidInput { arg: "frame", .. })
    ));
    for v in [0u8, 255, 128] {
        let f = Image::<u8>::filled(rig::WIDTH, rig::HEIGHT, v).unwrap();
        assert!(base.detect(&f).unwrap().centre.is_none());
    }
    assert!(Baseline::new(&ctx, &up, &LineParams::default()).is_err());
    let bad = LineParams {
        min_column_angle_deg: 2.0,
        ..Default::default()
    };
    assert!(matches!(
        LineDetector::new(&ctx, &cam, bad),
        Err(Error::InvalidInput {
            arg: "min_column_angle_deg",
            ..
        })
    ));
}

#[test]
#[cfg(feature = "eval")]
fn tables_and_maps_are_written() {
    let runs = vec![run(Suite::Nominal, Board::White)];
    let csv = eval::tables_csv(&runs);
    // A header, then detector, baseline and paper rows for three subsets.
    assert_eq!(csv.lines().count(), 10);
    assert!(csv.contains("low,nominal,white,large,paper,165,100,0,0,73.33,24.85,1.82"));
    let j = eval::tables_json(&runs);
    let large = &j["nominal"]["white"]["large"];
    assert_eq!(large["detector"]["n_images"], 165);
    assert_eq!(j["nominal"]["white"]["small"]["detector"]["tp"], 100.0);
    assert_eq!(large["baseline"]["n_images"], 165);
    assert_eq!(large["paper"]["medium"], 24.85);
    let txt = eval::tables_text(&runs);
    assert!(txt.contains("Table 1") && txt.contains("baseline") && txt.contains("73.3"));
    assert!(eval::paper_row(Suite::Wear, Board::Grey, "large").is_none());
    assert_eq!(
        eval::paper_row(Suite::Nominal, Board::Grey, "large")
            .unwrap()
            .2[0],
        91.52
    );
    let dir = std::env::temp_dir().join(format!("vv-pisala-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let sweep = eval::Sweep {
        yaw_deg: vec![-5.0, 5.0],
        pitch_deg: vec![30.0, 40.0],
        tp: vec![vec![0.0, 50.0], vec![100.0, 25.0]],
        high: vec![],
        strict_high: vec![],
        oracle_tp: vec![],
        oracle_strict_high: vec![],
        baseline_tp: vec![],
        baseline_strict_high: vec![],
    };
    let path = dir.join("m.png");
    eval::heat_map(&path, "a title", &sweep, &sweep.tp).unwrap();
    let img = Image::<[u8; 3]>::open_rgb(&path).unwrap();
    assert!(img.width() > 500 && img.height() > 400);
    // Text was drawn: black pixels outside the cells (axis labels, title).
    let dark = img
        .as_slice()
        .iter()
        .take(img.width() as usize * 30)
        .filter(|p| p[0] < 80 && p[1] < 80 && p[2] < 80)
        .count();
    assert!(dark > 50, "no title drawn ({dark} dark pixels)");
    assert!(eval::heat_map(&dir.join("e.png"), "t", &sweep, &[]).is_err());
    assert!(eval::heat_map(&dir.join("e.png"), "t", &sweep, &[vec![1.0]]).is_err());
    std::fs::remove_dir_all(&dir).ok();
}
