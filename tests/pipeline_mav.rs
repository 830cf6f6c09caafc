//! MAV line following: the paper's two experiments on a short slice of the rig (report seed,
//! floors just under what it reaches), a slice of the PLDU report half beside the baseline,
//! the same lines and commands on every backend, the tail's geometry, the navigator, and bad
//! input.

mod common;

use common::*;
use vehicle_vision::pipelines::mav::eval::{self, RIG_ROWS};
use vehicle_vision::pipelines::mav::rig::{self, Experiment, RigParams};
use vehicle_vision::pipelines::mav::{
    command, difference_noise, edge_line, exposure_table, merge_segments, motion_line, Branch,
    ColourFilter, Follower, LineSeg, MavParams, MotionMethod, NavParams, NavState, Navigator,
    TailParams,
};
use vehicle_vision::{Context, Error, Image};

const SEED: u64 = 2026;

fn row<'a>(r: &'a eval::ExperimentRun, name: &str) -> &'a eval::Tally {
    &r.rows[RIG_ROWS.iter().position(|n| *n == name).unwrap()]
}

#[test]
fn ground_line_edge_branch_meets_the_target_and_motion_sees_no_height() {
    let r = eval::run_experiment(
        &Context::cpu(),
        Experiment::Ground,
        SEED,
        4,
        &RigParams::default(),
        &|_| (),
    )
    .unwrap();
    eprintln!("{}", eval::experiment_text(&r));
    let (edge, motion, fused) = (row(&r, "edge"), row(&r, "motion"), row(&r, "fused"));
    assert_eq!(edge.frames, 80);
    // Targets: edge >= 98% detected, >= 95% direction; fused never below the better branch.
    assert!(edge.detected_pct() >= 98.0, "{edge:?}");
    assert!(edge.direction_pct() >= 95.0, "{edge:?}");
    assert!(
        fused.direction >= edge.direction.max(motion.direction),
        "{fused:?}"
    );
    // A painted line has no height: the motion branch finds (almost) nothing, as the paper's.
    assert!(motion.detected_pct() <= 15.0, "{motion:?}");
    assert!(
        edge.median_angle() <= 1.0 && edge.median_offset() <= 3.0,
        "{edge:?}"
    );
}

#[test]
fn hanging_line_motion_and_fusion_beat_the_edge_branch() {
    let r = eval::run_experiment(
        &Context::cpu(),
        Experiment::Hanging,
        SEED,
        4,
        &RigParams::default(),
        &|_| (),
    )
    .unwrap();
    eprintln!("{}", eval::experiment_text(&r));
    let (edge, motion, fused) = (row(&r, "edge"), row(&r, "motion"), row(&r, "fused"));
    assert_eq!(edge.frames, 80);
    // Floors just under this slice's figures (see the note for the whole run).
    assert!(
        fused.direction >= edge.direction.max(motion.direction),
        "{fused:?}"
    );
    assert!(motion.direction > edge.direction, "{motion:?} vs {edge:?}");
    // Measured on this slice: motion 78.8%, fused 92.5% with the right direction; the
    // paper's stereo 40.0%.
    let paper = row(&r, "motion, paper's stereo");
    assert!(motion.direction_pct() >= 70.0, "{motion:?}");
    assert!(fused.direction_pct() >= 85.0, "{fused:?}");
    assert!(paper.direction_pct() >= 35.0, "{paper:?}");
    assert!(
        motion.direction > paper.direction,
        "{motion:?} vs {paper:?}"
    );
}

#[test]
fn auto_exposure_steps_between_frames_keep_the_hanging_line() {
    // Each frame's exposure within ±10%: without matching the exposure, the flow loses its
    // corners and the floor's difference its threshold.
    let rig = RigParams {
        exposure: 0.1,
        ..RigParams::default()
    };
    let p = eval::experiment_params(Experiment::Hanging);
    let mut off = p;
    off.motion.match_exposure = false;
    let ctx = Context::cpu();
    let (mut matched, mut unmatched) = (eval::Tally::default(), eval::Tally::default());
    for s in 0..2 {
        let frames = rig::sequence(Experiment::Hanging, SEED, s, &rig).unwrap();
        for i in (2..frames.len()).step_by(2) {
            let (a, b) = (&frames[i - 2].image, &frames[i].image);
            let truth = frames[i].truth.as_ref();
            for (t, q) in [(&mut matched, &p), (&mut unmatched, &off)] {
                let m = motion_line(&ctx, a, b, q, false).unwrap();
                t.add(
                    m.motion.best.map(|l| l.seg).as_ref(),
                    truth,
                    640,
                    360,
                    p.tail.reference_row,
                );
            }
        }
    }
    eprintln!(
        "right direction: {} of {} matched, {} unmatched",
        matched.direction, matched.frames, unmatched.direction
    );
    // Measured: 17 of 18 frames with the right direction matched, 3 unmatched.
    assert_eq!(matched.frames, 18);
    assert!(matched.direction >= 15, "{matched:?}");
    assert!(
        unmatched.direction + 8 <= matched.direction,
        "{unmatched:?} vs {matched:?}"
    );
}

#[test]
fn exposure_table_reads_the_gain_and_keeps_the_identity_without_one() {
    let b = Image::from_fn(200, 100, |x, y| (40 + (x * 7 + y * 3) % 150) as u8).unwrap();
    // Frame a is b 20% darker, with the structure of one column band moved.
    let a = Image::from_fn(200, 100, |x, y| {
        let v = b
            .get(if (50..60).contains(&x) { x + 30 } else { x }, y)
            .unwrap();
        ((v as u32 * 4 + 2) / 5) as u8
    })
    .unwrap();
    let t = exposure_table(&a, &b, None).unwrap();
    for v in [50u32, 100, 180] {
        assert!(
            (t[v as usize] as i32 - (v * 4 / 5) as i32).abs() <= 1,
            "{v} -> {}",
            t[v as usize]
        );
    }
    // The same exposure, or too few pixels in range, give the identity.
    let same = exposure_table(&b, &b, None).unwrap();
    assert!(same.iter().enumerate().all(|(v, &o)| o as usize == v));
    let dark = Image::from_vec(200, 100, vec![3u8; 20_000]).unwrap();
    let id = exposure_table(&dark, &b, None).unwrap();
    assert!(id.iter().enumerate().all(|(v, &o)| o as usize == v));
    // A valid mask that marks nothing, and images of other sizes.
    let none = Image::from_vec(200, 100, vec![0u8; 20_000]).unwrap();
    let id = exposure_table(&a, &b, Some(&none)).unwrap();
    assert!(id.iter().enumerate().all(|(v, &o)| o as usize == v));
    let small = Image::<u8>::new(10, 10).unwrap();
    assert!(matches!(
        exposure_table(&a, &small, None),
        Err(Error::InvalidInput { arg: "b", .. })
    ));
    assert!(matches!(
        exposure_table(&a, &b, Some(&small)),
        Err(Error::InvalidInput { arg: "valid", .. })
    ));
}

#[test]
fn pldu_report_slice_follows_true_lines_beside_the_baseline() {
    let Some(d) = require_data("pldu_report_slice") else {
        return;
    };
    let dir = d.join("powerline_pld_uav/PLDU");
    let r = eval::run_pldu(&Context::cpu(), &dir, Some(20), &|_| ()).unwrap();
    eprintln!("{}", eval::pldu_text(&r));
    let (e, b) = (&r.edge[1], &r.baseline[1]);
    assert_eq!(e.images, 20);
    // Measured on this slice: 100% followed (the baseline 70.0%), 95.9% recovered (93.9%
    // with 1° Hough bins; 95.0% and 89.8% with the 7 px top-hat; 85.0% followed before
    // lines were scored by their extent).
    assert!(e.followed_pct() >= 95.0, "{e:?}");
    assert!(e.followed_on_line > b.followed_on_line, "{e:?} vs {b:?}");
    assert!(e.recovered_pct() >= 93.0, "{e:?}");
}

#[test]
fn the_same_lines_and_commands_on_every_backend() {
    let frames = rig::sequence(
        Experiment::Hanging,
        SEED,
        1,
        &RigParams {
            frames: 5,
            // A stepping exposure, so that a table other than the identity runs too.
            exposure: 0.1,
            ..RigParams::default()
        },
    )
    .unwrap();
    let p = eval::experiment_params(Experiment::Hanging);
    let want_edge = edge_line(&Context::cpu(), &frames[4].image, &p.edge, &p.tail).unwrap();
    let want_motion = motion_line(
        &Context::cpu(),
        &frames[0].image,
        &frames[4].image,
        &p,
        true,
    )
    .unwrap();
    assert!(want_motion.matches > 100, "{want_motion:?}");
    assert!(want_motion.motion.best.is_some(), "{want_motion:?}");
    let mut paper = p;
    paper.motion.method = MotionMethod::Stereo;
    let want_stereo = motion_line(
        &Context::cpu(),
        &frames[0].image,
        &frames[4].image,
        &paper,
        true,
    )
    .unwrap();
    for ctx in all_contexts() {
        let who = ctx.adapter_info().to_string();
        let e = edge_line(ctx, &frames[4].image, &p.edge, &p.tail).unwrap();
        assert_eq!(e, want_edge, "{who}: edge branch");
        let m = motion_line(ctx, &frames[0].image, &frames[4].image, &p, true).unwrap();
        assert_eq!(m, want_motion, "{who}: motion branch");
        let m = motion_line(ctx, &frames[0].image, &frames[4].image, &paper, true).unwrap();
        assert_eq!(m, want_stereo, "{who}: motion branch, the paper's stereo");
        let mut f = Follower::new(ctx, p, Branch::Fused).unwrap();
        let outs: Vec<_> = frames.iter().map(|fr| f.push(&fr.image).unwrap()).collect();
        let cpu = Context::cpu();
        let mut g = Follower::new(&cpu, p, Branch::Fused).unwrap();
        for (fr, o) in frames.iter().zip(&outs) {
            assert_eq!(&g.push(&fr.image).unwrap(), o, "{who}: fused follower");
        }
    }
}

#[test]
fn pldu_settings_give_the_same_lines_on_every_backend() {
    let Some(d) = require_data("pldu_backends") else {
        return;
    };
    let dir = d.join("powerline_pld_uav/PLDU");
    let p = eval::pldu_params();
    // Two images of each half: the thin filter and the 0.5-degree Hough on real wires.
    for (_, img, _) in eval::pldu_files(&dir, Some(2)).unwrap() {
        let frame = Image::<[u8; 3]>::open_rgb(&img).unwrap();
        let want = edge_line(&Context::cpu(), &frame, &p.edge, &p.tail).unwrap();
        assert!(want.best.is_some(), "{}: no line", img.display());
        for ctx in all_contexts() {
            let got = edge_line(ctx, &frame, &p.edge, &p.tail).unwrap();
            assert_eq!(got, want, "{} on {}", img.display(), ctx.adapter_info());
        }
    }
}

#[test]
fn the_tail_merges_edges_and_measures_any_direction() {
    let t = TailParams::default();
    // The two edges of a vertical tape 10 px wide merge into its centre line.
    let segs = [
        (
            LineSeg {
                x1: 100.0,
                y1: 10.0,
                x2: 100.0,
                y2: 300.0,
            },
            290,
        ),
        (
            LineSeg {
                x1: 110.0,
                y1: 20.0,
                x2: 110.0,
                y2: 290.0,
            },
            270,
        ),
        (
            LineSeg {
                x1: 0.0,
                y1: 50.0,
                x2: 200.0,
                y2: 60.0,
            },
            100,
        ),
    ];
    let m = merge_segments(&segs, &t);
    assert_eq!(m.len(), 2);
    assert_eq!(m[0].count, 2);
    let c = m[0].seg;
    assert!(
        (c.x1 - 105.0).abs() < 0.6 && (c.x2 - 105.0).abs() < 0.6,
        "{c:?}"
    );
    // Vertical: angle 0 and the offset from the centre; no slope is involved.
    let (a, off) = command(&c, 640, 360, 0.75);
    assert!(
        a.abs() < 0.1 && (off - (105.0 - 319.5) / 320.0).abs() < 0.01,
        "{a} {off}"
    );
    // Leaning right at the top is positive; horizontal lines are +-90 and keep an offset.
    let lean = LineSeg {
        x1: 300.0,
        y1: 300.0,
        x2: 400.0,
        y2: 200.0,
    };
    assert!((command(&lean, 640, 360, 0.75).0 - 45.0).abs() < 1e-9);
    let flat = LineSeg {
        x1: 0.0,
        y1: 100.0,
        x2: 639.0,
        y2: 100.0,
    };
    let (a, off) = command(&flat, 640, 360, 0.75);
    assert!(
        (a.abs() - 90.0).abs() < 1e-9 && off.is_finite(),
        "{a} {off}"
    );
}

#[test]
fn the_navigator_follows_the_papers_strategy() {
    let mut n = Navigator::new(NavParams::default());
    assert_eq!(n.state(), NavState::Search);
    assert_eq!(n.update(Some((30.0, 0.6))), NavState::Translate);
    assert_eq!(n.update(Some((30.0, 0.1))), NavState::Rotate);
    assert_eq!(n.update(Some((3.0, 0.2))), NavState::Forward);
    assert_eq!(n.update(Some((12.0, 0.3))), NavState::Forward);
    assert_eq!(n.update(Some((2.0, 0.5))), NavState::Translate);
    for _ in 0..5 {
        assert_eq!(n.update(None), NavState::Translate);
    }
    assert_eq!(n.update(None), NavState::Search);
}

#[test]
fn bad_input_is_named_and_leaves_the_follower_as_it_was() {
    let ctx = Context::cpu();
    let p = MavParams::default();
    for bad in [
        "1,2:3,4,5",
        "200,0,0:10,255,255",
        "0,0,0:10,x,255",
        "0,10,0:10,5,255",
    ] {
        assert!(
            matches!(
                ColourFilter::parse_hsv(bad),
                Err(Error::InvalidInput { arg: "colour", .. })
            ),
            "{bad}"
        );
    }
    let frames = rig::sequence(
        Experiment::Ground,
        SEED,
        0,
        &RigParams {
            frames: 2,
            ..RigParams::default()
        },
    )
    .unwrap();
    let f0 = &frames[0].image;
    // The rig's exposure swing must lie in 0..1.
    for e in [-0.1, 1.0, f64::NAN] {
        assert!(
            matches!(
                rig::sequence(
                    Experiment::Ground,
                    SEED,
                    0,
                    &RigParams {
                        exposure: e,
                        ..RigParams::default()
                    }
                ),
                Err(Error::InvalidInput {
                    arg: "exposure",
                    ..
                })
            ),
            "{e}"
        );
    }
    // The floor parallax's settings are named, by the follower and by the branch.
    for (motion, arg) in [
        (
            vehicle_vision::pipelines::mav::MotionParams {
                parallax_blur: 4,
                ..p.motion
            },
            "parallax_blur",
        ),
        (
            vehicle_vision::pipelines::mav::MotionParams {
                parallax_noise_k: f64::NAN,
                ..p.motion
            },
            "parallax_noise_k",
        ),
    ] {
        let q = MavParams { motion, ..p };
        let e = Follower::new(&ctx, q, Branch::Motion).err().unwrap();
        assert!(
            matches!(e, Error::InvalidInput { arg: a, .. } if a == arg),
            "{e}"
        );
        let e = motion_line(&ctx, f0, &frames[1].image, &q, false).unwrap_err();
        assert!(
            matches!(e, Error::InvalidInput { arg: a, .. } if a == arg),
            "{e}"
        );
    }
    // The motion branch's first frame: no line, and the status says why.
    let mut m = Follower::new(&ctx, p, Branch::Motion).unwrap();
    let o = m.push(f0).unwrap();
    assert!(
        o.line.is_none() && o.status.as_deref().unwrap().contains("first frame"),
        "{o:?}"
    );
    // Two identical frames: no motion.
    let o = m.push(f0).unwrap();
    assert!(
        o.line.is_none() && o.status.as_deref().unwrap().contains("no motion"),
        "{o:?}"
    );
    // A frame of another size is an error naming it, and the follower goes on as before.
    let small = Image::<[u8; 3]>::new(320, 180).unwrap();
    assert!(matches!(
        m.push(&small),
        Err(Error::InvalidInput { arg: "frame", .. })
    ));
    let o = m.push(&frames[1].image).unwrap();
    assert!(
        o.status
            .as_deref()
            .is_some_and(|s| !s.contains("first frame")),
        "{o:?}"
    );
    // A frame with no line: no line, for every branch.
    let blank = Image::<[u8; 3]>::from_fn(640, 360, |x, y| {
        let v = (100 + (x * 7 + y * 13) % 17) as u8;
        [v, v, v]
    })
    .unwrap();
    for b in [Branch::Edge, Branch::Motion, Branch::Fused] {
        let mut f = Follower::new(&ctx, p, b).unwrap();
        for _ in 0..2 {
            let o = f.push(&blank).unwrap();
            assert!(o.line.is_none() && o.status.is_some(), "{b:?} {o:?}");
        }
    }
    // Empty frames are errors.
    let empty = Image::<[u8; 3]>::new(0, 0);
    if let Ok(e) = empty {
        assert!(edge_line(&ctx, &e, &p.edge, &p.tail).is_err());
    }
}

/// A long line found as one segment against a short stretch found three times over
/// (overlapping near-duplicates): by votes the pile wins, by extent the long line.
#[test]
fn extent_scoring_counts_overlapping_members_once() {
    use vehicle_vision::pipelines::mav::{LineScore, TailParams};
    let seg = |x1: f64, y1: f64, x2: f64, y2: f64| LineSeg { x1, y1, x2, y2 };
    let segs = vec![
        (seg(10.0, 10.0, 10.0, 310.0), 280),
        (seg(200.0, 100.0, 200.0, 220.0), 115),
        (seg(200.5, 100.0, 200.5, 220.0), 115),
        (seg(200.0, 101.0, 200.0, 219.0), 110),
    ];
    let votes = TailParams {
        merge_distance_px: 2.0,
        count_weight: 10.0,
        ..TailParams::default()
    };
    let extent = TailParams {
        score: LineScore::Extent,
        ..votes
    };
    let (v, e) = (
        merge_segments(&segs, &votes),
        merge_segments(&segs, &extent),
    );
    assert_eq!((v.len(), e.len()), (2, 2));
    assert_eq!((v[0].count, e[0].count), (3, 1), "{v:?} {e:?}");
    assert!((e[0].score - 310.0).abs() < 1.0, "{:?}", e[0]);
}

#[test]
fn difference_noise_reads_the_noise_and_ignores_the_structure() {
    use rand::Rng;
    let mut rng = rng("mav::difference_noise");
    let (w, h) = (320u32, 180u32);
    for sigma in [1.0f64, 3.0, 8.0] {
        let mut abs = Vec::new();
        for i in 0..(w * h) as usize {
            // A Gaussian difference (Box-Muller), with a 3% band of strong structure.
            let (u, v): (f64, f64) = (rng.random_range(1e-12..1.0), rng.random_range(0.0..1.0));
            let mut d = sigma * (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos();
            if i % (w as usize) < 10 {
                d += 60.0;
            }
            let d = d.round().clamp(-255.0, 255.0) as i32;
            abs.push(d.unsigned_abs() as u8);
        }
        let abs = Image::from_vec(w, h, abs).unwrap();
        let valid = Image::from_vec(w, h, vec![255u8; (w * h) as usize]).unwrap();
        let got = difference_noise(&abs, &valid).unwrap();
        // The trim keeps the band out; the trimmed tail biases it low: measured 0.90, 2.83
        // and 7.63 for 1, 3 and 8.
        assert!(
            (got - sigma).abs() <= 0.15 * sigma + 0.1,
            "sigma {sigma}: estimated {got:.2}"
        );
        // Nothing valid: no noise to read.
        let none = Image::from_vec(w, h, vec![0u8; (w * h) as usize]).unwrap();
        assert_eq!(difference_noise(&abs, &none).unwrap(), 0.0);
    }
    // A mask of another size is named.
    let a = Image::from_vec(4, 4, vec![0u8; 16]).unwrap();
    let b = Image::from_vec(4, 3, vec![0u8; 12]).unwrap();
    let e = difference_noise(&a, &b).unwrap_err();
    assert!(matches!(e, Error::InvalidInput { arg: "valid", .. }), "{e}");
}
