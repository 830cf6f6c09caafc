//! The pedestrians pipeline: the HOG baseline against OpenCV, a short slice of each
//! evaluation (the synthetic stereo street's report seeds, PennFudan's report half, KITTI's
//! report half) with floors just under what it reaches, GPU = CPU, and bad input.

mod common;

use common::*;
use vehicle_vision::pipelines::pedestrians::eval::{
    kitti_params, load_pennfudan, pennfudan_params, run_kitti, run_pennfudan, run_synthetic,
};
use vehicle_vision::pipelines::pedestrians::{
    appearance_regions, baseline, detect_pedestrians, detect_pedestrians_rgb, rig, warning,
    Appearance, PedestrianParams, PedestrianTracker, StartShape,
};
use vehicle_vision::pipelines::vehicles::eval::Half;
use vehicle_vision::{Context, Error, Image, RgbImage};

#[test]
fn the_hog_descriptor_equals_opencv() {
    let win = RgbImage::open_rgb(fixture_dir("pedestrians").join("window.png")).unwrap();
    let got = baseline::descriptor(&win).unwrap();
    let text = std::fs::read_to_string(fixture_dir("pedestrians").join("window_hog.txt")).unwrap();
    let want: Vec<f32> = text
        .lines()
        .filter(|l| !l.starts_with('#'))
        .flat_map(|l| l.split_whitespace().map(|t| t.parse::<f32>().unwrap()))
        .collect();
    assert_eq!(got.len(), want.len());
    let worst = got
        .iter()
        .zip(&want)
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    // OpenCV rounds its tables differently (float weights); 5e-4 of values up to 0.35.
    assert!(worst < 5e-4, "largest difference {worst}");
    assert_eq!(baseline::people_svm().len(), baseline::DESCRIPTOR_LEN + 1);
    assert!(baseline::descriptor(&RgbImage::new(64, 127).unwrap()).is_err());
}

#[test]
fn the_hog_baseline_finds_what_opencv_finds() {
    let Some(dir) = require_data("pedestrians::hog") else {
        return;
    };
    let img =
        RgbImage::open_rgb(dir.join("pedestrian_pennfudan/PNGImages/FudanPed00001.png")).unwrap();
    // OpenCV 4.10 detectMultiScale with the defaults: (383, 187, 162, 324) and
    // (241, 308, 73, 145) as x, y, w, h; shrunk as the peopledetect sample does.
    let got = baseline::detect(&img, &Default::default()).unwrap();
    assert_eq!(got, vec![(399, 210, 528, 468), (248, 318, 305, 433)]);
}

#[test]
fn the_synthetic_street_report_slice() {
    // Report seeds 2026-2029, 20 frames each (the note gives 12 sequences of 20 frames).
    let ctx = Context::cpu();
    let r = run_synthetic(&ctx, 2026, 4, 20, &PedestrianParams::default()).unwrap();
    println!("{}", r.table("synthetic report slice"));
    let t = &r.tally;
    // Measured: 77 of 135 (57.0%) at 0.16 false a frame, contour IoU 0.62, tracks 46.7%, the
    // warning due 48 times and given 38 (36 by a found pedestrian), no false alarm. Before the
    // tracker's motion prediction and coasting (and the detection score 0.55): 68 (50.4%) at
    // 0.11, tracks 42.2%, 38 warnings (35). Before the
    // whole image's edges, the wide-surface and block checks and the ground-contact stretch:
    // 59 at 0.20, IoU 0.56, tracks 38.5%; before the silhouette starts: 52 at 0.38, IoU 0.47.
    // These four seeds are the hardest of the report half (36 sequences: 86.1% at 0.14, IoU
    // 0.67, tracks 82.5%).
    assert!(t.pedestrians >= 100, "{t:?}");
    assert!(t.recall() >= 0.55, "recall {}", t.recall());
    assert!(t.false_per_image() <= 0.19, "false {}", t.false_per_image());
    assert!(t.contour_iou_median() >= 0.59, "{}", t.contour_iou_median());
    assert!(r.track_continuity() >= 0.45, "{}", r.track_continuity());
    assert!(r.warning_due > 0 && r.false_alarms == 0, "{r:?}");
    assert!(r.warning_hits_found <= r.warning_hits, "{r:?}");
    assert!(10 * r.warning_hits_found >= 5 * r.warning_due, "{r:?}");
    let mut e = r.distance_errors.clone();
    e.sort_by(f64::total_cmp);
    assert!(e[e.len() / 2] < 0.5, "distance error {:?}", e[e.len() / 2]);
}

#[test]
fn pennfudan_and_kitti_report_halves() {
    let Some(dir) = require_data("pedestrians::real") else {
        return;
    };
    let ctx = Context::cpu();
    let imgs = load_pennfudan(&dir.join("pedestrian_pennfudan")).unwrap();
    let r = run_pennfudan(&ctx, &imgs, Some(Half::Report), &pennfudan_params()).unwrap();
    println!("{}", r.table("PennFudan report half"));
    assert_eq!((r.ours.images, r.ours.pedestrians), (6, 15));
    // The HOG baseline as OpenCV: 6 of 15 at 1.0 false an image.
    assert_eq!((r.baseline.found, r.baseline.false_detections), (6, 6));
    // Ours (appearance proposals, snakes from the person template): 7 of 15 at 1.0 false an
    // image, contour IoU 0.615 (0.570 from the ellipse).
    assert!(r.ours.found >= 6, "{:?}", r.ours);
    assert!(r.ours.found >= r.baseline.found, "{:?}", r.ours);
    assert!(r.ours.false_per_image() <= 1.5, "{:?}", r.ours);
    assert!(r.ours.contour_iou_median() >= 0.6, "{:?}", r.ours);
    let k = run_kitti(
        &ctx,
        &dir.join("vehicle_kitti_tiny"),
        Some(Half::Report),
        &kitti_params(),
        Some(10),
    )
    .unwrap();
    println!("{}", k.table("KITTI report half, 10 frames"));
    assert_eq!(k.ours.images, 10);
    // 0.0 false a frame on these 10 frames (9.6 with symmetry alone).
    assert!(k.ours.false_per_image() <= 0.5, "{:?}", k.ours);
    assert!(k.baseline.false_per_image() <= 1.0, "{:?}", k.baseline);
}

/// One PennFudan image by name (`None` without the shared data: the test is skipped).
fn pennfudan_image(
    test: &str,
    name: &str,
) -> Option<vehicle_vision::pipelines::pedestrians::eval::PennFudanImage> {
    let dir = require_data(test)?;
    let imgs = load_pennfudan(&dir.join("pedestrian_pennfudan")).unwrap();
    let found = imgs.into_iter().find(|i| i.name == name);
    Some(found.unwrap_or_else(|| panic!("{name} is not in the PennFudan folder")))
}

#[test]
fn a_border_finds_people_who_fill_the_image_height() {
    // PennPed00030: three people 296-305 px tall in a 354 px image; a window holding one of
    // them (its person is 96 of 128 rows) is 400 px tall, so without a border only the third
    // is found.
    let Some(img) = pennfudan_image("pedestrians::padding", "PennPed00030") else {
        return;
    };
    let found = |padding: usize| {
        let p = baseline::HogParams {
            padding,
            ..Default::default()
        };
        let boxes: Vec<_> = baseline::detect(&img.rgb, &p)
            .unwrap()
            .iter()
            .map(|b| (b.0 as f64, b.1 as f64, b.2 as f64, b.3 as f64))
            .collect();
        vehicle_vision::pipelines::pedestrians::eval::match_boxes(&img.boxes, &boxes)
            .iter()
            .filter(|m| m.is_some())
            .count()
    };
    assert_eq!(found(0), 1);
    assert!(found(24) >= 2, "{}", found(24));
    let too_wide = baseline::HogParams {
        padding: baseline::MAX_PADDING + 1,
        ..Default::default()
    };
    assert!(baseline::detect(&img.rgb, &too_wide).is_err());
}

#[test]
fn the_size_prior_keeps_people_standing_in_the_band() {
    // FudanPed00001: two people 2-3 m from the nominal camera.
    let Some(img) = pennfudan_image("pedestrians::size_prior", "FudanPed00001") else {
        return;
    };
    let cam = vehicle_vision::pipelines::pedestrians::eval::pennfudan_camera(
        img.rgb.width(),
        img.rgb.height(),
    );
    let ctx = Context::cpu();
    let p = pennfudan_params();
    let near = detect_pedestrians_rgb(&ctx, &img.rgb, None, &cam, &p).unwrap();
    assert!(near.len() >= 2, "{near:?}");
    // A band of 30-60 m: nobody there stands that far away.
    let far = PedestrianParams {
        band_m: (30.0, 60.0),
        ..p
    };
    assert!(detect_pedestrians_rgb(&ctx, &img.rgb, None, &cam, &far)
        .unwrap()
        .is_empty());
    // Without the prior the band does not act on the proposals.
    let mut any = far;
    any.appearance.as_mut().unwrap().size_tolerance = None;
    assert_eq!(
        appearance_regions(&img.rgb, &cam, &any).unwrap().len(),
        appearance_regions(
            &img.rgb,
            &cam,
            &PedestrianParams {
                appearance: any.appearance,
                ..p
            }
        )
        .unwrap()
        .len()
    );
    assert!(!appearance_regions(&img.rgb, &cam, &any).unwrap().is_empty());
    let mut bad = p;
    bad.appearance.as_mut().unwrap().size_tolerance = Some(0.5);
    assert!(matches!(
        appearance_regions(&img.rgb, &cam, &bad),
        Err(Error::InvalidInput {
            arg: "appearance.size_tolerance",
            ..
        })
    ));
}

#[test]
fn the_monocular_tracker_keeps_people_across_a_panning_sequence() {
    // FudanPed00001 panned 3 px a frame to the left (the scene moving left in the image).
    let Some(img) = pennfudan_image("pedestrians::mono_tracker", "FudanPed00001") else {
        return;
    };
    let (w, h) = (img.rgb.width() - 12, img.rgb.height());
    let cam = vehicle_vision::pipelines::pedestrians::eval::pennfudan_camera(w, h);
    let p = pennfudan_params();
    let ctx = Context::cpu();
    let mut t = PedestrianTracker::new(p).unwrap();
    let mut first = Vec::new();
    for f in 0..4u32 {
        let frame = RgbImage::from_fn(w, h, |x, y| img.rgb.get(x + 3 * f, y).unwrap()).unwrap();
        let seen = t.update_rgb(&ctx, &frame, None, &cam).unwrap();
        let mut ids: Vec<u32> = seen.iter().map(|s| s.id).collect();
        ids.sort_unstable();
        if f == 0 {
            assert_eq!(
                seen.iter()
                    .map(|s| s.pedestrian.clone())
                    .collect::<Vec<_>>(),
                detect_pedestrians_rgb(&ctx, &frame, None, &cam, &p).unwrap(),
                "the first frame is a detection"
            );
            assert!(seen.len() >= 2, "{seen:?}");
            first = ids;
        } else {
            // Both people keep their identities (and ages grow), nobody new appears.
            assert_eq!(ids, first, "frame {f}");
            assert!(seen.iter().all(|s| s.age == f + 1), "frame {f}: {seen:?}");
        }
    }
}

#[test]
fn a_tracked_walker_coasts_one_frame_where_it_is_hidden_then_its_track_ends() {
    // Design seed 5: the walkers are tracked over frames 0-5, then hidden (the same street
    // drawn without them) in frames 6-8, then shown again in frame 9.
    let st = rig::street(5);
    let hidden = rig::Street {
        walkers: Vec::new(),
        ..st.clone()
    };
    let cam = rig::rig_camera();
    let ctx = Context::cpu();
    let p = PedestrianParams::default();
    let mut t = PedestrianTracker::new(p).unwrap();
    assert_eq!((t.coast, t.coast_after, t.max_misses), (1, 3, 2));
    let box_f = |b: (u32, u32, u32, u32)| (b.0 as f64, b.1 as f64, b.2 as f64, b.3 as f64);
    let mut last = Vec::new();
    let mut fr = rig::render(&st, 0).unwrap();
    for f in 0..6 {
        fr = rig::render(&st, f).unwrap();
        last = t.update(&ctx, &fr.left, Some(&fr.right), &cam).unwrap();
    }
    // The walkers seen in the last three frames.
    let walkers: Vec<_> = last
        .iter()
        .filter(|q| q.age >= 3)
        .filter_map(|q| {
            fr.truth
                .iter()
                .find(|g| {
                    vehicle_vision::pipelines::pedestrians::iou(g.bbox, box_f(q.pedestrian.bbox))
                        >= 0.5
                })
                .map(|g| (q.clone(), g.id))
        })
        .collect();
    assert!(!walkers.is_empty(), "{last:?}");
    let blank = rig::render(&hidden, 6).unwrap();
    let shown = rig::render(&st, 6).unwrap();
    let coasted = t
        .update(&ctx, &blank.left, Some(&blank.right), &cam)
        .unwrap();
    for (q, id) in &walkers {
        let c = coasted
            .iter()
            .find(|c| c.id == q.id)
            .unwrap_or_else(|| panic!("track {} did not coast: {coasted:?}", q.id));
        assert_eq!((c.unseen, c.age), (1, 0), "{c:?}");
        // The prediction is nearer the hidden walker than the last box was.
        let g = shown.truth.iter().find(|g| g.id == *id).unwrap().bbox;
        let iou = vehicle_vision::pipelines::pedestrians::iou;
        assert!(
            iou(g, box_f(c.pedestrian.bbox)) >= iou(g, box_f(q.pedestrian.bbox)),
            "walker {id}: predicted {:?}, last {:?}, truth {g:?}",
            c.pedestrian.bbox,
            q.pedestrian.bbox
        );
        assert_ne!(
            c.pedestrian.bbox, q.pedestrian.bbox,
            "walker {id} did not move"
        );
    }
    // One frame of coasting only; after two more the tracks are gone, so the walkers come
    // back under new identities.
    for f in 7..9 {
        let b = rig::render(&hidden, f).unwrap();
        let seen = t.update(&ctx, &b.left, Some(&b.right), &cam).unwrap();
        assert!(seen.iter().all(|q| q.unseen == 0), "frame {f}: {seen:?}");
    }
    let back = rig::render(&st, 9).unwrap();
    let seen = t.update(&ctx, &back.left, Some(&back.right), &cam).unwrap();
    assert!(
        walkers
            .iter()
            .all(|(q, _)| seen.iter().all(|s| s.id != q.id)),
        "{seen:?}"
    );
    // Without coasting a hidden walker is not reported.
    let mut t = PedestrianTracker::new(p).unwrap();
    t.coast = 0;
    for f in 0..6 {
        let fr = rig::render(&st, f).unwrap();
        t.update(&ctx, &fr.left, Some(&fr.right), &cam).unwrap();
    }
    let seen = t
        .update(&ctx, &blank.left, Some(&blank.right), &cam)
        .unwrap();
    assert!(seen.iter().all(|q| q.unseen == 0), "{seen:?}");
}

#[test]
fn gpu_equals_cpu_on_a_street_pair_and_a_tracked_sequence() {
    let st = rig::street(2030);
    let cam = rig::rig_camera();
    let p = PedestrianParams::default();
    let frames: Vec<_> = (0..3).map(|f| rig::render(&st, f).unwrap()).collect();
    let cpu = Context::cpu();
    let want = detect_pedestrians(&cpu, &frames[0].left, Some(&frames[0].right), &cam, &p).unwrap();
    let mono = detect_pedestrians(&cpu, &frames[0].left, None, &cam, &p).unwrap();
    let seen = PedestrianParams {
        appearance: Some(Appearance::default()),
        ..p
    };
    let rgb = RgbImage::from_fn(640, 480, |x, y| [frames[0].left.get(x, y).unwrap(); 3]).unwrap();
    let by_look = detect_pedestrians_rgb(&cpu, &rgb, None, &cam, &seen).unwrap();
    assert_eq!(
        detect_pedestrians(&cpu, &frames[0].left, None, &cam, &seen).unwrap(),
        by_look,
        "grey and its RGB"
    );
    let mut track_want = Vec::new();
    let mut t = PedestrianTracker::new(p).unwrap();
    for f in &frames {
        track_want.push(t.update(&cpu, &f.left, Some(&f.right), &cam).unwrap());
    }
    assert!(!want.is_empty());
    for ctx in gpu_contexts() {
        let got =
            detect_pedestrians(ctx, &frames[0].left, Some(&frames[0].right), &cam, &p).unwrap();
        assert_eq!(got, want, "{}", ctx.backend());
        let got = detect_pedestrians(ctx, &frames[0].left, None, &cam, &p).unwrap();
        assert_eq!(got, mono, "{} mono", ctx.backend());
        let got = detect_pedestrians_rgb(ctx, &rgb, None, &cam, &seen).unwrap();
        assert_eq!(got, by_look, "{} appearance", ctx.backend());
        let mut t = PedestrianTracker::new(p).unwrap();
        for (f, w) in frames.iter().zip(&track_want) {
            assert_eq!(
                &t.update(ctx, &f.left, Some(&f.right), &cam).unwrap(),
                w,
                "{} tracker",
                ctx.backend()
            );
        }
    }
}

#[test]
fn bad_input_is_named_and_an_empty_street_has_no_pedestrian() {
    let cam = rig::rig_camera();
    let ctx = Context::cpu();
    let left = Image::<u8>::filled(640, 480, 90).unwrap();
    let p = PedestrianParams::default();
    assert!(detect_pedestrians(&ctx, &left, Some(&left), &cam, &p)
        .unwrap()
        .is_empty());
    assert!(detect_pedestrians(&ctx, &left, None, &cam, &p)
        .unwrap()
        .is_empty());
    let small = Image::<u8>::filled(320, 480, 90).unwrap();
    let arg = |r: vehicle_vision::Result<Vec<_>>| match r {
        Err(Error::InvalidInput { arg, .. }) => arg,
        other => panic!("{other:?}"),
    };
    assert_eq!(
        arg(detect_pedestrians(&ctx, &left, Some(&small), &cam, &p)),
        "right"
    );
    assert_eq!(
        arg(detect_pedestrians(&ctx, &small, None, &cam, &p)),
        "left"
    );
    for band in [(25.0, 5.0), (5.0, 5.0), (-1.0, 5.0), (f64::NAN, 5.0)] {
        let q = PedestrianParams { band_m: band, ..p };
        assert_eq!(
            arg(detect_pedestrians(&ctx, &left, None, &cam, &q)),
            "band_m"
        );
    }
    let mut q = p;
    q.snake.weights.beta = f32::NAN;
    assert_eq!(arg(detect_pedestrians(&ctx, &left, None, &cam, &q)), "beta");
    let q = PedestrianParams { points: 4, ..p };
    assert_eq!(
        arg(detect_pedestrians(&ctx, &left, None, &cam, &q)),
        "points"
    );
    assert!(PedestrianTracker::new(PedestrianParams { points: 4, ..p }).is_err());
    assert!(!warning(&[], 80.0, 15.0));
    // The appearance stage: colour frames of the wrong size, an empty frame, bad settings.
    let seen = PedestrianParams::monocular();
    let rgb = RgbImage::from_fn(640, 480, |_, _| [90, 90, 90]).unwrap();
    let narrow = RgbImage::from_fn(320, 480, |_, _| [90, 90, 90]).unwrap();
    assert!(detect_pedestrians_rgb(&ctx, &rgb, None, &cam, &seen)
        .unwrap()
        .is_empty());
    assert_eq!(
        arg(detect_pedestrians_rgb(&ctx, &narrow, None, &cam, &seen)),
        "left"
    );
    assert_eq!(
        arg(detect_pedestrians_rgb(
            &ctx,
            &rgb,
            Some(&narrow),
            &cam,
            &seen
        )),
        "right"
    );
    let empty = RgbImage::new(0, 0).unwrap();
    assert_eq!(
        arg(detect_pedestrians_rgb(&ctx, &empty, None, &cam, &seen)),
        "left"
    );
    let mut q = seen;
    q.appearance.as_mut().unwrap().start_half_width = f64::NAN;
    assert_eq!(
        arg(detect_pedestrians_rgb(&ctx, &rgb, None, &cam, &q)),
        "appearance.start_half_width"
    );
    let mut q = seen;
    q.appearance.as_mut().unwrap().hog.padding = 1000;
    assert!(matches!(
        appearance_regions(&rgb, &cam, &q),
        Err(Error::InvalidInput {
            arg: "appearance.hog",
            ..
        })
    ));
}

#[test]
fn generated_input_gives_ok_or_a_typed_error() {
    use rand::Rng;
    let mut rng = rng("pedestrians::generated");
    let ctx = Context::cpu();
    let any = |rng: &mut rand_pcg::Pcg64| -> f64 {
        match rng.random_range(0..6) {
            0 => f64::NAN,
            1 => f64::INFINITY,
            2 => -rng.random_range(0.0..100.0),
            3 => 0.0,
            _ => rng.random_range(0.01..60.0),
        }
    };
    let mut oks = 0;
    for case in 0..60 {
        let (w, h) = (rng.random_range(1..200u32), rng.random_range(1..160u32));
        let left = random_image_of(&mut rng, w, h);
        let right = random_image_of(&mut rng, w, h);
        let mut cam = rig::rig_camera();
        cam.width = w;
        cam.height = h;
        cam.intrinsics.fx = any(&mut rng);
        cam.intrinsics.fy = cam.intrinsics.fx;
        cam.intrinsics.cx = w as f64 / 2.0;
        cam.intrinsics.cy = rng.random_range(-1.0..h as f64);
        cam.pose.height = any(&mut rng);
        cam.pose.pitch = rng.random_range(-0.5..0.8);
        let mut p = PedestrianParams {
            band_m: (any(&mut rng), any(&mut rng)),
            height_m: (any(&mut rng), any(&mut rng)),
            min_score: any(&mut rng) / 60.0,
            points: rng.random_range(0..70),
            width_bands: rng.random_range(0..10),
            tv: rng.random_range(-5..1100),
            ..PedestrianParams::default()
        };
        p.snake.weights.alpha = any(&mut rng) as f32;
        p.snake.max_iterations = rng.random_range(0..1200);
        if case % 4 == 1 {
            p.appearance = Some(Appearance {
                hog: baseline::HogParams {
                    padding: rng.random_range(0..200),
                    hit_threshold: any(&mut rng) as f32 - 30.0,
                    ..Default::default()
                },
                start_half_width: any(&mut rng) / 30.0,
                start: if case % 8 == 5 {
                    StartShape::Ellipse
                } else {
                    StartShape::Template
                },
                size_tolerance: (case % 8 == 1).then(|| any(&mut rng)),
            });
        }
        if case % 3 == 0 {
            // A sane camera and the defaults: these must run.
            cam.intrinsics.fx = 0.8 * w as f64;
            cam.intrinsics.fy = cam.intrinsics.fx;
            cam.intrinsics.cy = h as f64 / 3.0;
            cam.pose.height = 1.2;
            cam.pose.pitch = 0.0;
            p = PedestrianParams::default();
        }
        let r = if case % 2 == 0 { Some(&right) } else { None };
        // Ok or an error naming an argument; never a panic.
        match detect_pedestrians(&ctx, &left, r, &cam, &p) {
            Ok(found) => {
                oks += 1;
                for f in found {
                    assert!(f.bbox.2 < w && f.bbox.3 < h, "{case}: {f:?}");
                }
            }
            Err(e) => assert!(!e.to_string().is_empty()),
        }
        let rgb = RgbImage::from_fn(w, h, |x, y| [left.get(x, y).unwrap(); 3]).unwrap();
        let hog = baseline::HogParams {
            scale: 1.0 + any(&mut rng) / 10.0,
            stride: 8 * rng.random_range(0..3),
            ..Default::default()
        };
        let _ = baseline::detect(&rgb, &hog);
        let padded = baseline::HogParams {
            padding: rng.random_range(0..200),
            ..Default::default()
        };
        if let Ok(boxes) = baseline::detect(&rgb, &padded) {
            for b in boxes {
                assert!(
                    b.0 >= 0 && b.1 >= 0 && b.2 < w as i32 && b.3 < h as i32,
                    "{b:?}"
                );
            }
        }
        if case % 4 == 1 {
            let _ = detect_pedestrians_rgb(&ctx, &rgb, None, &cam, &p);
        }
    }
    assert!(oks >= 10, "only {oks} cases ran");
}
