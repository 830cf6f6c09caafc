//! IVVI traffic signs: leave-one-out classification over the GTSRB crops in shared/data,
//! detection of signs pasted into road frames at known boxes, identical results on every
//! backend, the speed supervisor, bad input.

mod common;

use common::*;
use rand::Rng;
use vehicle_vision::pipelines::signs::*;
use vehicle_vision::{Context, Error, Image};

fn gtsrb() -> Option<std::path::PathBuf> {
    Some(require_data("signs")?.join("traffic_sign_gtsrb"))
}

/// (class, RGB crop, ROI x1, y1, x2, y2) of a GTSRB crop.
type Crop = (u32, Image<[u8; 3]>, [u32; 4]);

/// A scene, its sign's box `(x0, y0, x1, y1)` and the sign's class.
type Scene = (Image<[u8; 3]>, (u32, u32, u32, u32), u32);

/// Every GTSRB crop.
fn crops(dir: &std::path::Path) -> Vec<Crop> {
    let text = std::fs::read_to_string(dir.join("labels.csv")).unwrap();
    text.lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split(';').collect();
            let n = |i: usize| f[i].parse::<u32>().unwrap();
            let img = Image::<[u8; 3]>::open_rgb(dir.join(f[0])).unwrap();
            (n(7), img, [n(3), n(4), n(5), n(6)])
        })
        .collect()
}

#[test]
fn leave_one_out_classification_of_the_gtsrb_crops() {
    let Some(dir) = gtsrb() else {
        return;
    };
    let labelled = load_labelled(&dir).unwrap();
    let db = SignDatabase::from_images(&labelled).unwrap();
    let all = crops(&dir);
    let ctx = Context::cpu();
    let (mut right, mut rejected) = (0, 0);
    for (i, (class, rgb, [x1, y1, x2, y2])) in all.iter().enumerate() {
        let g = vehicle_vision::cpu::color::to_gray(rgb).unwrap();
        let patch = candidate_patch(&g, *x1, *y1, x2 - x1 + 1, y2 - y1 + 1).unwrap();
        let c = db
            .without(i)
            .unwrap()
            .classify(&ctx, &[patch], 0.0001)
            .unwrap()
            .remove(0);
        match c {
            Some(c) if c.class_id == *class => right += 1,
            Some(_) => {}
            None => rejected += 1,
        }
    }
    let acc = right as f64 / all.len() as f64;
    eprintln!(
        "signs: leave-one-out top-1 over {} GTSRB crops (43 classes, 2 others of the class in \
         the database): {:.1} % ({right} right, {rejected} rejected)",
        all.len(),
        100.0 * acc
    );
    assert!(acc >= 0.40, "top-1 {acc:.3}");
}

/// Red-bordered GTSRB classes: speed limits and prohibitions (circles), warnings (triangles),
/// yield (triangle down).
const RED_CLASSES: &[u32] = &[
    0, 1, 2, 3, 4, 5, 7, 8, 9, 10, 15, 16, 11, 13, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27, 28, 29,
    30, 31,
];

fn bilinear(
    src: &Image<[u8; 3]>,
    x0: f64,
    y0: f64,
    sw: f64,
    sh: f64,
    w: u32,
    h: u32,
) -> Image<[u8; 3]> {
    Image::from_fn(w, h, |x, y| {
        let fx = (x0 + (x as f64 + 0.5) * sw / w as f64 - 0.5).clamp(0.0, src.width() as f64 - 1.0);
        let fy =
            (y0 + (y as f64 + 0.5) * sh / h as f64 - 0.5).clamp(0.0, src.height() as f64 - 1.0);
        let (ix, iy) = (fx.floor() as u32, fy.floor() as u32);
        let (ax, ay) = (fx - ix as f64, fy - iy as f64);
        let p = |x: u32, y: u32| {
            src.get(x.min(src.width() - 1), y.min(src.height() - 1))
                .unwrap()
        };
        let mut out = [0u8; 3];
        for (c, o) in out.iter_mut().enumerate() {
            let v = (1.0 - ay) * ((1.0 - ax) * p(ix, iy)[c] as f64 + ax * p(ix + 1, iy)[c] as f64)
                + ay * ((1.0 - ax) * p(ix, iy + 1)[c] as f64 + ax * p(ix + 1, iy + 1)[c] as f64);
            *o = v.round().clamp(0.0, 255.0) as u8;
        }
        out
    })
    .unwrap()
}

/// A road frame (320x240 cut from a Udacity frame) with one red-bordered GTSRB sign pasted
/// at a known box, scaled, blurred (3x3 binomial) and with noise; returns the scene, the box
/// and the class.
fn scene(
    rng: &mut rand_pcg::Pcg64,
    roads: &[Image<[u8; 3]>],
    signs: &[Crop],
    w: u32,
    h: u32,
) -> Scene {
    let road = &roads[rng.random_range(0..roads.len())];
    let (ox, oy) = (
        rng.random_range(0..road.width() - w),
        rng.random_range(0..road.height() / 2 - h / 2),
    );
    let mut img = Image::from_fn(w, h, |x, y| road.get(ox + x, oy + y).unwrap()).unwrap();
    let red: Vec<_> = signs
        .iter()
        .filter(|s| RED_CLASSES.contains(&s.0))
        .collect();
    let (class, crop, [x1, y1, x2, y2]) = red[rng.random_range(0..red.len())];
    let (rw, rh) = ((x2 - x1 + 1) as f64, (y2 - y1 + 1) as f64);
    let s = rng.random_range(26..=(w.min(h) / 3).min(72));
    let sh = ((s as f64) * rh / rw).round() as u32;
    let patch = bilinear(crop, *x1 as f64, *y1 as f64, rw, rh, s, sh);
    let (px, py) = (rng.random_range(0..w - s), rng.random_range(0..h - sh));
    for y in 0..sh {
        for x in 0..s {
            img.set(px + x, py + y, patch.get(x, y).unwrap());
        }
    }
    blur_and_noise(rng, &mut img);
    (img, (px, py, px + s, py + sh), *class)
}

fn roads() -> Vec<Image<[u8; 3]>> {
    let dir = require_data("signs").unwrap().join("lane_udacity_p1");
    let mut v: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "jpg"))
        .collect();
    v.sort();
    v.iter()
        .map(|p| Image::<[u8; 3]>::open_rgb(p).unwrap())
        .collect()
}

/// A drawn sign of side `s`: a red border (circle, triangle up, or down) 12 % of the side
/// wide, a white inside with a dark symbol, antialiased, under a lighting gain; background
/// pixels are `None`.
fn drawn_sign(rng: &mut rand_pcg::Pcg64, shape: Shape, s: u32) -> Vec<Option<[u8; 3]>> {
    let gain = rng.random_range(0.6..1.1);
    // Traffic red (RAL 3020 and its faded shades): hue within ±10° of red.
    let g = rng.random_range(15..45u32);
    let red = [
        rng.random_range(170..230u32),
        g,
        (g + rng.random_range(0..12)).min(60),
    ];
    let (bx, by, bw, bh) = (
        rng.random_range(0.3..0.45),
        rng.random_range(0.35..0.5),
        rng.random_range(0.1..0.3),
        rng.random_range(0.1..0.2),
    );
    let sf = s as f64;
    let inside = |x: f64, y: f64, inset: f64| -> bool {
        let c = sf / 2.0;
        match shape {
            Shape::Circle => ((x - c).powi(2) + (y - c).powi(2)).sqrt() <= 0.48 * sf - inset,
            _ => {
                let y = if shape == Shape::TriangleDown {
                    sf - y
                } else {
                    y
                };
                let (top, bottom) = (0.08 * sf, 0.92 * sf);
                // Inside all three edges, each moved in by `inset`.
                let k = 3f64.sqrt();
                y <= bottom - inset
                    && (y - top) - k * (x - c) >= 2.0 * inset
                    && (y - top) + k * (x - c) >= 2.0 * inset
            }
        }
    };
    (0..s * s)
        .map(|i| {
            let (x, y) = ((i % s) as f64, (i / s) as f64);
            let (mut acc, mut cover) = ([0f64; 3], 0);
            for j in 0..3 {
                for k in 0..3 {
                    let (px, py) = (x + (k as f64 + 0.5) / 3.0, y + (j as f64 + 0.5) / 3.0);
                    if !inside(px, py, 0.0) {
                        continue;
                    }
                    cover += 1;
                    let col = if !inside(px, py, 0.12 * sf) {
                        red.map(|v| v as f64)
                    } else if (px / sf - bx).abs() < bw && (py / sf - by - 0.1).abs() < bh {
                        [30.0, 30.0, 30.0]
                    } else {
                        [235.0, 235.0, 235.0]
                    };
                    for c in 0..3 {
                        acc[c] += col[c] * gain;
                    }
                }
            }
            (cover >= 5).then(|| acc.map(|v| (v / cover as f64).round().min(255.0) as u8))
        })
        .collect()
}

fn blur_and_noise(rng: &mut rand_pcg::Pcg64, img: &mut Image<[u8; 3]>) {
    let (w, h) = img.dimensions();
    let src = img.clone();
    let k = [1u32, 2, 1];
    for y in 0..h {
        for x in 0..w {
            let mut acc = [0u32; 3];
            for (j, kj) in k.iter().enumerate() {
                for (i, ki) in k.iter().enumerate() {
                    let sx = (x as i64 + i as i64 - 1).clamp(0, w as i64 - 1) as u32;
                    let sy = (y as i64 + j as i64 - 1).clamp(0, h as i64 - 1) as u32;
                    let p = src.get(sx, sy).unwrap();
                    for c in 0..3 {
                        acc[c] += kj * ki * p[c] as u32;
                    }
                }
            }
            let n = rng.random_range(-4..=4i32);
            img.set(
                x,
                y,
                acc.map(|a| ((a as i32 + 8) / 16 + n).clamp(0, 255) as u8),
            );
        }
    }
}

#[test]
fn drawn_signs_in_road_frames_are_found() {
    let Some(_) = gtsrb() else {
        return;
    };
    let roads = roads();
    let det = SignDetector::new(SignParams::default()).unwrap();
    let ctx = Context::cpu();
    let mut rng = rng("signs::drawn");
    let n = 90;
    let (mut found, mut right_shape, mut false_pos) = (0, 0, 0);
    for k in 0..n {
        let (w, h) = (320, 240);
        let road = &roads[rng.random_range(0..roads.len())];
        let (ox, oy) = (
            rng.random_range(0..road.width() - w),
            rng.random_range(0..road.height() / 2 - h / 2),
        );
        let mut img = Image::from_fn(w, h, |x, y| road.get(ox + x, oy + y).unwrap()).unwrap();
        let shape = [Shape::Circle, Shape::TriangleUp, Shape::TriangleDown][k % 3];
        let s = rng.random_range(24..=72u32);
        let (px, py) = (rng.random_range(0..w - s), rng.random_range(0..h - s));
        for (i, p) in drawn_sign(&mut rng, shape, s).into_iter().enumerate() {
            if let Some(p) = p {
                img.set(px + i as u32 % s, py + i as u32 / s, p);
            }
        }
        blur_and_noise(&mut rng, &mut img);
        let gt = (px, py, px + s, py + s);
        let d = det.detect(&ctx, &img, None).unwrap();
        if let Some(hit) = d.iter().find(|d| iou(d.bbox(), gt) >= 0.5) {
            found += 1;
            right_shape += (hit.shape == shape) as u32;
        }
        false_pos += d.iter().filter(|d| iou(d.bbox(), gt) < 0.5).count();
    }
    eprintln!(
        "signs: drawn signs: {found} of {n} found with IoU >= 0.5 ({:.0} %), {right_shape} with \
         the right shape; {false_pos} other detections in {n} road frames",
        100.0 * found as f64 / n as f64
    );
    assert!(found * 10 >= n * 9, "found {found} of {n}");
}

#[test]
fn pasted_signs_are_found_and_classified() {
    let Some(dir) = gtsrb() else {
        return;
    };
    let signs = crops(&dir);
    let roads = roads();
    let db = SignDatabase::load(&dir).unwrap();
    let det = SignDetector::new(SignParams::default()).unwrap();
    let ctx = Context::cpu();
    let mut rng = rng("signs::pasted");
    let n = 60;
    let (mut found, mut classified, mut false_pos) = (0, 0, 0);
    for _ in 0..n {
        let (img, gt, class) = scene(&mut rng, &roads, &signs, 320, 240);
        let d = det.detect(&ctx, &img, Some(&db)).unwrap();
        let hit = d.iter().find(|d| iou(d.bbox(), gt) >= 0.5);
        if let Some(hit) = hit {
            found += 1;
            // The pasted crop itself is in the database: the classifier should name it.
            if hit.class.as_ref().is_some_and(|c| c.class_id == class) {
                classified += 1;
            }
        }
        false_pos += d.iter().filter(|d| iou(d.bbox(), gt) < 0.5).count();
    }
    eprintln!(
        "signs: {found} of {n} pasted signs found with IoU >= 0.5 ({:.0} %), {classified} of \
         them classified right; {false_pos} other detections",
        100.0 * found as f64 / n as f64
    );
    // Real crops include dark and washed-out signs whose border is barely red.
    assert!(found * 5 >= n * 2, "found {found} of {n}");
    assert!(
        classified * 3 >= found,
        "classified {classified} of {found}"
    );
}

#[test]
fn every_backend_gives_the_same_detections_and_classes() {
    let Some(dir) = gtsrb() else {
        return;
    };
    let signs = crops(&dir);
    let roads = roads();
    let db = SignDatabase::load(&dir).unwrap();
    let params = SignParams {
        sizes: vec![20, 26, 34],
        achromatic: true,
        ..Default::default()
    };
    let det = SignDetector::new(params).unwrap();
    let mut rng = rng("signs::backends");
    for _ in 0..2 {
        let (img, _, _) = scene(&mut rng, &roads, &signs, 120, 96);
        let want = det.detect(&Context::cpu(), &img, Some(&db)).unwrap();
        for ctx in gpu_contexts() {
            assert_eq!(
                det.detect(ctx, &img, Some(&db)).unwrap(),
                want,
                "{}",
                ctx.adapter_info()
            );
        }
    }
    // The classifier alone, every entry as a patch.
    let labelled = load_labelled(&dir).unwrap();
    let patches: Vec<Image<u8>> = labelled
        .iter()
        .take(20)
        .map(|(_, g)| candidate_patch(g, 0, 0, g.width(), g.height()).unwrap())
        .collect();
    let want = db.classify(&Context::cpu(), &patches, 0.3).unwrap();
    assert!(want.iter().filter(|c| c.is_some()).count() >= 15);
    for ctx in gpu_contexts() {
        assert_eq!(db.classify(ctx, &patches, 0.3).unwrap(), want);
    }
}

#[test]
fn models_have_fuzzy_borders_and_the_right_shape() {
    // Each ring or triangle, with a point inside it off the border (its centroid).
    for (shape, cy) in [
        (Shape::Circle, 20),
        (Shape::TriangleUp, 25),
        (Shape::TriangleDown, 14),
    ] {
        let m = model(shape, 40, 0.14, 0.035);
        let sharp = model(shape, 40, 0.14, 0.0);
        // Fuzzy: more grey levels than the sharp model, same peak.
        let levels = |i: &Image<u8>| {
            let mut v: Vec<u8> = i.as_slice().to_vec();
            v.sort_unstable();
            v.dedup();
            v.len()
        };
        assert!(levels(&m) > levels(&sharp), "{shape:?}");
        assert_eq!(*m.as_slice().iter().max().unwrap(), 255);
        assert!(m.get(20, cy).unwrap() < 10, "{shape:?}");
    }
    // The disc is the ring filled: the same outside and on the border, 255 inside.
    let (ring, disc) = (
        model(Shape::Circle, 40, 0.14, 0.035),
        model(Shape::Disc, 40, 0.14, 0.035),
    );
    assert_eq!(disc.get(20, 20), Some(255));
    assert_eq!(disc.get(20, 10), Some(255));
    for y in 0..40 {
        for x in 0..40 {
            let r2 = (x as f64 + 0.5 - 20.0).powi(2) + (y as f64 + 0.5 - 20.0).powi(2);
            if r2 >= 17.0f64.powi(2) {
                assert_eq!(disc.get(x, y), ring.get(x, y), "({x}, {y})");
            }
        }
    }
    let up = model(Shape::TriangleUp, 40, 0.14, 0.035);
    let down = model(Shape::TriangleDown, 40, 0.14, 0.035);
    for y in 0..40 {
        for x in 0..40 {
            assert_eq!(up.get(x, y), down.get(x, 39 - y));
        }
    }
    let c = model(Shape::Circle, 40, 0.14, 0.035);
    for y in 0..40 {
        for x in 0..40 {
            assert_eq!(c.get(x, y), c.get(39 - x, y));
            assert_eq!(c.get(x, y), c.get(y, x));
        }
    }
}

#[test]
fn the_speed_supervisor_warns() {
    let mut s = SpeedSupervisor::new(50.0).unwrap();
    assert!(s.update(&[], 90.0).unwrap().is_empty(), "no limit seen yet");
    // Speed limit 60 (GTSRB 3) at 72 km/h.
    assert_eq!(
        s.update(&[3], 72.0).unwrap(),
        vec![Alert::OverLimit {
            limit_kmh: 60,
            speed_kmh: 72.0
        }]
    );
    assert!(s.update(&[], 59.0).unwrap().is_empty());
    // A warning (GTSRB 25, road works) at 55 > 50: warned; and still over? no (55 < 60).
    assert_eq!(
        s.update(&[25], 55.0).unwrap(),
        vec![Alert::WarningAtSpeed {
            class_id: 25,
            speed_kmh: 55.0
        }]
    );
    assert!(s.update(&[25], 45.0).unwrap().is_empty());
    // End of all limits (GTSRB 32).
    assert!(s.update(&[32], 130.0).unwrap().is_empty());
    assert_eq!(s.limit_kmh, None);
    assert!(SpeedSupervisor::new(f64::NAN).is_err());
    assert!(s.update(&[], -1.0).is_err());
}

#[test]
fn bad_input_is_refused() {
    let tmp = std::env::temp_dir().join(format!("vv-signs-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    // No labels.csv.
    assert!(matches!(SignDatabase::load(&tmp), Err(Error::Io(_))));
    // Only a header.
    std::fs::write(
        tmp.join("labels.csv"),
        "Filename;Width;Height;Roi.X1;Roi.Y1;Roi.X2;Roi.Y2;ClassId\n",
    )
    .unwrap();
    assert!(matches!(SignDatabase::load(&tmp), Err(Error::Io(_))));
    // An image of another size than labels.csv says.
    Image::<[u8; 3]>::filled(20, 20, [200, 0, 0])
        .unwrap()
        .save(tmp.join("a.png"))
        .unwrap();
    std::fs::write(
        tmp.join("labels.csv"),
        "Filename;Width;Height;Roi.X1;Roi.Y1;Roi.X2;Roi.Y2;ClassId\na.png;30;30;1;1;18;18;3\n",
    )
    .unwrap();
    assert!(matches!(SignDatabase::load(&tmp), Err(Error::Io(_))));
    // An unreadable image.
    std::fs::write(tmp.join("b.png"), b"not a png").unwrap();
    std::fs::write(
        tmp.join("labels.csv"),
        "Filename;Width;Height;Roi.X1;Roi.Y1;Roi.X2;Roi.Y2;ClassId\nb.png;20;20;1;1;18;18;3\n",
    )
    .unwrap();
    assert!(matches!(SignDatabase::load(&tmp), Err(Error::Io(_))));
    // A ROI outside the image.
    std::fs::write(
        tmp.join("labels.csv"),
        "Filename;Width;Height;Roi.X1;Roi.Y1;Roi.X2;Roi.Y2;ClassId\na.png;20;20;1;1;25;18;3\n",
    )
    .unwrap();
    assert!(matches!(SignDatabase::load(&tmp), Err(Error::Io(_))));
    std::fs::remove_dir_all(&tmp).unwrap();
    assert!(SignDatabase::from_images(&[]).is_err());
    for bad in [
        SignParams {
            sizes: vec![],
            ..Default::default()
        },
        SignParams {
            sizes: vec![8],
            ..Default::default()
        },
        SignParams {
            detect_threshold: f64::NAN,
            ..Default::default()
        },
        SignParams {
            border: 0.0,
            ..Default::default()
        },
    ] {
        assert!(matches!(
            SignDetector::new(bad),
            Err(Error::InvalidInput { .. })
        ));
    }
    let det = SignDetector::new(SignParams::default()).unwrap();
    let tiny = Image::<[u8; 3]>::filled(16, 16, [0, 0, 0]).unwrap();
    assert!(matches!(
        det.detect(&Context::cpu(), &tiny, None),
        Err(Error::InvalidInput { .. })
    ));
    let db = SignDatabase::from_images(&[(1, Image::filled(40, 40, 9).unwrap())]).unwrap();
    assert!(matches!(
        db.classify(&Context::cpu(), &[Image::filled(32, 32, 0).unwrap()], 0.5),
        Err(Error::InvalidInput { .. })
    ));
    // A flat frame: no sign, no failure.
    let flat = Image::<[u8; 3]>::filled(200, 150, [90, 90, 90]).unwrap();
    assert!(det
        .detect(&Context::cpu(), &flat, Some(&db))
        .unwrap()
        .is_empty());
}

fn gtsdb() -> Option<std::path::PathBuf> {
    Some(require_data("signs")?.join("traffic_sign_gtsdb"))
}

/// A database of the design half of GTSDB (every `step`-th frame mined for non-signs, and
/// for hard non-signs in the second round of training) plus the GTSRB crops, with its
/// learned classifier, in a fresh temporary folder.
fn design_database(
    dir: &std::path::Path,
    step: usize,
    tag: &str,
) -> (std::path::PathBuf, SignDatabase) {
    use vehicle_vision::pipelines::signs::eval::*;
    let gt = load_gt(&dir.join("gt.txt")).unwrap();
    let frames: Vec<_> = frames_of(dir, &gt)
        .unwrap()
        .into_iter()
        .filter(|(f, _)| Half::of(f) == Half::Design)
        .step_by(step)
        .collect();
    let out = std::env::temp_dir().join(format!("vv-signs-db-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let ctx = Context::cpu();
    let det = SignDetector::new(SignParams::default()).unwrap();
    let miner = Miner {
        ctx: &ctx,
        detector: &det,
        per_frame: MINED_PER_FRAME,
    };
    let n = write_database(
        dir,
        &frames,
        |_| true,
        Some(&miner),
        gtsrb().as_deref(),
        &out,
    )
    .unwrap();
    assert!(n > 300, "{n} entries");
    let (c, hard) = train_in_two_rounds(
        &ctx,
        &det,
        dir,
        &frames,
        |_| true,
        HARD_PER_FRAME,
        &out,
        &Training::default(),
    )
    .unwrap();
    assert!(hard > 0, "no hard non-sign mined");
    std::fs::write(out.join(CLASSIFIER_FILE), c.to_text()).unwrap();
    let db = SignDatabase::load(&out).unwrap();
    assert_eq!(db.classifier(), Classifier::Linear);
    assert_eq!(
        db.linear(),
        Some(&c),
        "the classifier reads back bit for bit"
    );
    (out, db)
}

/// The CI slice of `vv signs eval`: a database from half of the design frames, every
/// third frame of the report half. Floors a little under what this slice reaches (see the
/// issue's note for the full run).
#[test]
fn gtsdb_report_slice_beats_the_baseline() {
    use vehicle_vision::pipelines::signs::baseline::Baseline;
    use vehicle_vision::pipelines::signs::eval::*;
    let Some(dir) = gtsdb() else {
        return;
    };
    let (out, db) = design_database(&dir, 2, "slice");
    let gt = load_gt(&dir.join("gt.txt")).unwrap();
    let frames: Vec<_> = frames_of(&dir, &gt)
        .unwrap()
        .into_iter()
        .filter(|(f, _)| Half::of(f) == Half::Report)
        .step_by(3)
        .collect();
    let ctx = Context::cpu();
    let det = SignDetector::new(SignParams::default()).unwrap();
    let base = Baseline::default();
    let mut sum = Summary::new(2);
    for (file, signs) in &frames {
        let frame = Image::<[u8; 3]>::open_rgb(dir.join(file)).unwrap();
        let found = det.detect(&ctx, &frame, Some(&db)).unwrap();
        let bfound = base.detect(&ctx, &frame, Some(&db), det.params()).unwrap();
        sum.add(0, file, signs, &found);
        sum.add(1, file, signs, &bfound);
    }
    let (d, b) = (&sum.report[0], &sum.report[1]);
    eprintln!("{}", sum.table(&["detector", "baseline"]));
    std::fs::remove_dir_all(&out).unwrap();
    assert_eq!(d.frames, 50);
    assert!(d.red().0 >= 30, "{} red signs in the slice", d.red().0);
    assert!(d.recall() >= RECALL_FLOOR, "recall {:.3}", d.recall());
    assert!(
        d.false_per_frame() <= FALSE_CEILING,
        "false {:.3}",
        d.false_per_frame()
    );
    assert!(d.top1() >= TOP1_FLOOR, "top-1 {:.3}", d.top1());
    assert!(
        d.recall() >= b.recall() + 0.15,
        "detector {:.3} vs baseline {:.3}",
        d.recall(),
        b.recall()
    );
}

/// The slice reaches recall 0.686 (24 of 35), 0.32 false detections a frame and top-1 0.875
/// (21 of 24; baseline recall 0.371) on this machine, with 128 candidates a shape and the
/// classifier trained in two rounds (hard non-signs). Before, with 64 and one round: 0.657,
/// 0.24 and 0.913. Its database comes from half the design frames, so it has fewer hard
/// non-signs than `vv signs db --half design` (there the report half's false detections fell
/// from 0.21 to 0.13 a frame). The recall and top-1 floors are one sign under, the false
/// ceiling three detections over.
const RECALL_FLOOR: f64 = 0.65;
const FALSE_CEILING: f64 = 0.38;
const TOP1_FLOOR: f64 = 0.83;

/// The real frames on every backend: the same proposals (the correlation kernels on the
/// regions of the red map) and the same classified detections (the paper's correlation
/// classifier, also a kernel), on the part of two GTSDB scenes that holds their signs.
#[test]
fn gtsdb_frames_give_the_same_detections_on_every_backend() {
    let (Some(dir), Some(g)) = (gtsdb(), gtsrb()) else {
        return;
    };
    let db = SignDatabase::load(&g).unwrap();
    let crops = [
        ("00300.jpg", (560, 340, 360, 200)),
        ("00301.jpg", (960, 200, 260, 220)),
    ];
    let det = SignDetector::new(SignParams::default()).unwrap();
    same_on_every_backend(&det, &dir, &db, &crops);
    // The filled-disc models are host-drawn templates through the same correlation kernel
    // (whose parity tests/correlation.rs covers for any template): here they give disc
    // proposals, on the CPU.
    let det = SignDetector::new(SignParams {
        discs: true,
        ..SignParams::default()
    })
    .unwrap();
    let (file, (x0, y0, w, h)) = crops[0];
    let full = Image::<[u8; 3]>::open_rgb(dir.join(file)).unwrap();
    let frame = Image::from_fn(w, h, |x, y| full.get(x0 + x, y0 + y).unwrap()).unwrap();
    let (p, _) = det.proposals(&Context::cpu(), &frame).unwrap();
    assert!(p.iter().any(|d| d.shape == Shape::Disc), "no disc proposal");
}

/// The proposals and detections of `det` on each crop `(file, (x0, y0, w, h))` of a GTSDB
/// frame: the same on every backend, and no disc proposal (`det` has none).
fn same_on_every_backend(
    det: &SignDetector,
    dir: &std::path::Path,
    db: &SignDatabase,
    crops: &[(&str, vehicle_vision::pipelines::signs::linear::Rect)],
) {
    let mut discs = 0;
    for &(file, (x0, y0, w, h)) in crops {
        let full = Image::<[u8; 3]>::open_rgb(dir.join(file)).unwrap();
        let frame = Image::from_fn(w, h, |x, y| full.get(x0 + x, y0 + y).unwrap()).unwrap();
        let (want_p, _) = det.proposals(&Context::cpu(), &frame).unwrap();
        let want = det.detect(&Context::cpu(), &frame, Some(db)).unwrap();
        assert!(want_p.len() >= 2, "{file}: {} proposals", want_p.len());
        discs += want_p.iter().filter(|d| d.shape == Shape::Disc).count();
        for ctx in gpu_contexts() {
            let (p, _) = det.proposals(ctx, &frame).unwrap();
            assert_eq!(p, want_p, "{file} proposals on {}", ctx.adapter_info());
            assert_eq!(
                det.detect(ctx, &frame, Some(db)).unwrap(),
                want,
                "{file} on {}",
                ctx.adapter_info()
            );
        }
    }
    assert_eq!(discs, 0, "{discs} disc proposals");
}

#[test]
fn gtsdb_bad_input_is_named() {
    use vehicle_vision::pipelines::signs::eval::*;
    // A grey frame has no red: a defined empty result, not an error.
    let det = SignDetector::new(SignParams::default()).unwrap();
    let grey = Image::<[u8; 3]>::from_fn(400, 300, |x, y| {
        let v = ((x * 7 + y * 3) % 256) as u8;
        [v, v, v]
    })
    .unwrap();
    assert!(det.detect(&Context::cpu(), &grey, None).unwrap().is_empty());
    // Ground truth: a malformed row names its line; a box outside the frame names the sign.
    let tmp = std::env::temp_dir().join(format!("vv-signs-gt-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    std::fs::write(tmp.join("gt.txt"), "a.png;1;1;9;9;2\na.png;1;1;x;9;2\n").unwrap();
    let e = load_gt(&tmp.join("gt.txt")).unwrap_err().to_string();
    assert!(e.contains("gt.txt:2"), "{e}");
    let gt = parse_gt("a.png;1;1;9;9;2\n").unwrap();
    assert!(check_boxes(&gt, 8, 8).is_err());
    assert!(check_boxes(&gt, 10, 10).is_ok());
    // A row naming a frame that is not in the folder.
    Image::<[u8; 3]>::filled(20, 20, [0, 0, 0])
        .unwrap()
        .save(tmp.join("b.png"))
        .unwrap();
    let e = frames_of(&tmp, &gt).unwrap_err().to_string();
    assert!(e.contains("a.png"), "{e}");
    // A database row whose image is missing names the line and the file.
    std::fs::write(
        tmp.join("labels.csv"),
        "Filename;Width;Height;Roi.X1;Roi.Y1;Roi.X2;Roi.Y2;ClassId\nb.png;20;20;1;1;18;18;3\ngone.png;20;20;1;1;18;18;3\n",
    )
    .unwrap();
    let e = SignDatabase::load(&tmp).unwrap_err().to_string();
    assert!(e.contains("labels.csv:3") && e.contains("gone.png"), "{e}");
    // A corrupt learned classifier is an error, not a silent fallback.
    std::fs::write(
        tmp.join("labels.csv"),
        "Filename;Width;Height;Roi.X1;Roi.Y1;Roi.X2;Roi.Y2;ClassId\nb.png;20;20;1;1;18;18;3\n",
    )
    .unwrap();
    let dims = vehicle_vision::pipelines::signs::linear::DIMS;
    for (text, why) in [
        (
            "vehicle-vision sign classifier v1 3\n".to_string(),
            "not a v2",
        ),
        (
            format!("vehicle-vision sign classifier v2 {dims} 9 3\n"),
            "feature range",
        ),
        (
            format!("vehicle-vision sign classifier v2 {dims} 0 2\n1 2\n0 0\n"),
            "truncated",
        ),
        (
            format!(
                "vehicle-vision sign classifier v2 {dims} 0 2\n1 2\n0 0\n1 1\n0 0 0\n0 0 0\nrest\n"
            ),
            "not a v2",
        ),
    ] {
        std::fs::write(tmp.join(CLASSIFIER_FILE), text).unwrap();
        let e = SignDatabase::load(&tmp).unwrap_err().to_string();
        assert!(e.contains(why), "{e}");
    }
    std::fs::remove_dir_all(&tmp).unwrap();
}

/// Hard-negative mining with a probability outside 0..=1 is an error naming it, and the
/// database folder is left as it was.
#[test]
fn hard_negative_mining_refuses_a_bad_probability_and_leaves_the_database() {
    use vehicle_vision::pipelines::signs::eval::*;
    use vehicle_vision::pipelines::signs::linear::{LinearClassifier, BACKGROUND, DIMS};
    let c = LinearClassifier::train(&[(BACKGROUND, vec![0.0; DIMS]), (1, vec![1.0; DIMS])], 1, 1)
        .unwrap();
    let det = SignDetector::new(SignParams::default()).unwrap();
    let tmp = std::env::temp_dir().join(format!("vv-signs-hard-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).unwrap();
    let mined = "Filename;Width;Height;Roi.X1;Roi.Y1;Roi.X2;Roi.Y2;ClassId\n";
    std::fs::write(tmp.join(MINED_FILE), mined).unwrap();
    for least in [f64::NAN, -0.1, 1.5, f64::INFINITY] {
        let e = mine_hard_negatives(
            &Context::cpu(),
            &det,
            &c,
            &tmp,
            &[],
            |_| true,
            least,
            5,
            &tmp,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("least"), "{e}");
    }
    assert_eq!(
        std::fs::read_to_string(tmp.join(MINED_FILE)).unwrap(),
        mined
    );
    assert!(!tmp.join("hard").exists());
    // No frame: nothing mined, the rows unchanged.
    let n =
        mine_hard_negatives(&Context::cpu(), &det, &c, &tmp, &[], |_| true, 0.3, 5, &tmp).unwrap();
    assert_eq!(n, 0);
    assert_eq!(
        std::fs::read_to_string(tmp.join(MINED_FILE)).unwrap(),
        mined
    );
    std::fs::remove_dir_all(&tmp).unwrap();
}
