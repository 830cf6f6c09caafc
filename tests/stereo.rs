//! stereo family: the CPU reference and every GPU backend equal OpenCV's StereoBM byte for
//! byte on the Middlebury pairs (fixtures from `tests/fixtures/stereo/make_fixtures.py`), the
//! GPU equals the CPU reference on random shifted textures and on the real pairs, accuracy
//! against the Middlebury ground truth stays within stated bounds, bad input is refused.

mod common;

use common::*;
use rand::Rng;
use vehicle_vision::cpu::stereo::{self as cpu, PreFilter, StereoBmParams};
use vehicle_vision::stereo as gpu;
use vehicle_vision::{Context, Error, Image};

/// A Middlebury scene as grey images (cv2's BGR2GRAY, which the colour family reproduces).
fn scene(name: &str) -> Option<(Image<u8>, Image<u8>)> {
    if name == "aloe" {
        return Some((
            fixture_u8("stereo", "aloe_left.png"),
            fixture_u8("stereo", "aloe_right.png"),
        ));
    }
    let dir = require_data("stereo")?.join("stereo_middlebury").join(name);
    let (l, r) = match name {
        "tsukuba" => ("im3.png", "im4.png"),
        "venus" => ("im2.png", "im6.png"),
        _ => panic!("no scene {name}"),
    };
    let gray = |f: &str| {
        let rgb = Image::<[u8; 3]>::open_rgb(dir.join(f)).unwrap();
        vehicle_vision::cpu::color::to_gray(&rgb).unwrap()
    };
    Some((gray(l), gray(r)))
}

/// 64-bit FNV-1a of the little-endian bytes, as the fixture script computes it.
fn fnv1a64(img: &Image<i16>) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for v in img.as_slice() {
        for b in v.to_le_bytes() {
            h ^= b as u64;
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    h
}

fn fixture_params(row: &[String]) -> StereoBmParams {
    let i = |k: usize| row[k].parse::<i32>().unwrap();
    StereoBmParams {
        min_disparity: i(2),
        num_disparities: i(3),
        block_size: i(4),
        prefilter: match row[5].as_str() {
            "xsobel" => PreFilter::XSobel,
            "normalized" => PreFilter::NormalizedResponse,
            p => panic!("prefilter {p}"),
        },
        prefilter_size: i(6),
        prefilter_cap: i(7),
        texture_threshold: i(8),
        uniqueness_ratio: i(9),
        disp12_max_diff: i(10),
        speckle_window_size: i(11),
        speckle_range: i(12),
    }
}

fn on(ctx: &Context, l: &Image<u8>, r: &Image<u8>, p: &StereoBmParams) -> Image<i16> {
    gpu::stereo_bm(ctx, l, r, p).unwrap()
}

#[test]
fn opencv_fixtures_equal_on_every_backend() {
    let cases = fixture_cases("stereo");
    assert!(cases.len() >= 8);
    let mut checked = 0;
    let mut available = 0;
    for row in &cases {
        // A scene from the shared data may be missing (and then says so); the bundled aloe
        // fixtures are always checked.
        let Some((l, r)) = scene(&row[1]) else {
            continue;
        };
        available += 1;
        let p = fixture_params(row);
        let want_hash = u64::from_str_radix(&row[17], 16).unwrap();
        let masked: u32 = row[18].parse().unwrap();
        if masked > 0 {
            eprintln!(
                "stereo: {}: {masked} stray OpenCV pixels masked (see the script)",
                row[0]
            );
        }
        for ctx in all_contexts() {
            let d = on(ctx, &l, &r, &p);
            let valid = d
                .as_slice()
                .iter()
                .filter(|&&v| v != p.invalid_value())
                .count();
            let sum: i64 = d.as_slice().iter().map(|&v| v as i64).sum();
            assert_eq!(
                (d.width(), d.height()),
                (row[13].parse().unwrap(), row[14].parse().unwrap())
            );
            assert!(
                fnv1a64(&d) == want_hash,
                "{} on {}: differs from cv2.StereoBM (valid {valid} vs {}, sum {sum} vs {}); \
                 run make_fixtures.py --dump DIR to compare the maps",
                row[0],
                ctx.adapter_info(),
                row[15],
                row[16]
            );
            checked += 1;
        }
    }
    eprintln!("stereo: {checked} fixture maps equal cv2.StereoBM");
    let aloe = cases.iter().filter(|r| r[1] == "aloe").count();
    assert!(
        aloe >= 1 && available >= aloe,
        "{available} scenes available"
    );
    assert_eq!(checked, available * all_contexts().len());
}

/// A random texture and a left view of it shifted by a random piecewise-constant disparity
/// field (a background and a few rectangles nearer the camera), with a little noise.
fn shifted_pair(
    rng: &mut rand_pcg::Pcg64,
    w: u32,
    h: u32,
    dmin: i32,
    dmax: i32,
) -> (Image<u8>, Image<u8>) {
    let smooth = rng.random_bool(0.5);
    let mut tex: Vec<u8> = (0..w * h).map(|_| rng.random()).collect();
    if smooth {
        // A coarser texture: 2x2 blocks.
        tex = (0..w * h)
            .map(|i| tex[(((i / w) & !1) * w + ((i % w) & !1)) as usize])
            .collect();
    }
    let right = Image::from_vec(w, h, tex).unwrap();
    let mut field = vec![rng.random_range(dmin..=dmax); (w * h) as usize];
    for _ in 0..rng.random_range(0..4) {
        let (x0, y0) = (rng.random_range(0..w), rng.random_range(0..h));
        let (x1, y1) = (rng.random_range(x0..=w), rng.random_range(y0..=h));
        let d = rng.random_range(dmin..=dmax);
        for y in y0..y1 {
            for x in x0..x1 {
                field[(y * w + x) as usize] = d;
            }
        }
    }
    let noise = rng.random_range(0..6i32);
    let left = Image::from_fn(w, h, |x, y| {
        let d = field[(y * w + x) as usize];
        let sx = (x as i32 - d).clamp(0, w as i32 - 1) as u32;
        let v = right.get(sx, y).unwrap() as i32 + rng.random_range(-noise..=noise);
        v.clamp(0, 255) as u8
    })
    .unwrap();
    (left, right)
}

fn random_params(rng: &mut rand_pcg::Pcg64, w: u32, h: u32) -> Option<StereoBmParams> {
    let p = StereoBmParams {
        min_disparity: rng.random_range(-12..=12),
        num_disparities: 16 * rng.random_range(1..=3),
        block_size: 2 * rng.random_range(2..=12) + 1,
        prefilter: if rng.random_bool(0.5) {
            PreFilter::XSobel
        } else {
            PreFilter::NormalizedResponse
        },
        prefilter_size: 2 * rng.random_range(2..=10) + 1,
        prefilter_cap: rng.random_range(1..=63),
        texture_threshold: rng.random_range(0..=200),
        uniqueness_ratio: rng.random_range(0..=25),
        disp12_max_diff: rng.random_range(-1..=3),
        speckle_window_size: rng.random_range(0..=120) * rng.random_range(0..=1),
        speckle_range: rng.random_range(-1..=40),
    };
    p.geometry(w, h).ok().map(|_| p)
}

#[test]
fn gpu_equals_cpu_on_random_shifted_textures() {
    let mut rng = rng("stereo::random");
    let mut n = 0;
    while n < 36 {
        let (w, h) = (rng.random_range(24..200u32), rng.random_range(12..120u32));
        let Some(p) = random_params(&mut rng, w, h) else {
            continue;
        };
        let (l, r) = shifted_pair(
            &mut rng,
            w,
            h,
            p.min_disparity,
            p.min_disparity + p.num_disparities - 1,
        );
        let want = cpu::stereo_bm(&l, &r, &p).unwrap();
        for ctx in gpu_contexts() {
            let got = on(ctx, &l, &r, &p);
            assert_same(
                &format!("{w}x{h} {p:?} on {}", ctx.adapter_info()),
                &got,
                &want,
            );
        }
        n += 1;
    }
}

#[test]
fn the_true_shift_is_found_on_a_shifted_texture() {
    // Every matched pixel of a rigid 7 px shift lies within half a pixel of it, and most
    // pixels are matched.
    let mut rng = rng("stereo::rigid");
    let (l, r) = shifted_pair(&mut rng, 160, 90, 7, 7);
    let p = StereoBmParams {
        num_disparities: 16,
        block_size: 11,
        ..Default::default()
    };
    for ctx in all_contexts() {
        let d = on(ctx, &l, &r, &p);
        let g = p.geometry(160, 90).unwrap();
        let (mut good, mut total) = (0, 0);
        for y in g.y0..g.y1 {
            for x in g.x0..g.x1 {
                let v = d.get(x as u32, y as u32).unwrap();
                total += 1;
                if v != p.invalid_value() {
                    assert!((v as i32 - 7 * 16).abs() <= 8, "({x},{y}) = {v}/16 px");
                    good += 1;
                }
            }
        }
        assert!(good * 10 >= total * 9, "{good} of {total} matched");
    }
}

#[test]
fn gpu_equals_cpu_on_the_real_pairs_with_bands() {
    let Some((l, r)) = scene("venus") else {
        return;
    };
    let p = StereoBmParams {
        num_disparities: 32,
        block_size: 15,
        disp12_max_diff: 1,
        speckle_window_size: 100,
        speckle_range: 16,
        ..Default::default()
    };
    let want = cpu::stereo_bm(&l, &r, &p).unwrap();
    for ctx in gpu_contexts() {
        assert_same("venus", &on(ctx, &l, &r, &p), &want);
    }
    // A 640x480 pair of OpenCV's stereo rig (not rectified; the parity is what counts).
    let dir = require_data("stereo")
        .unwrap()
        .join("stereo_calib_chessboard");
    let (cl, cr) = (
        Image::<u8>::open(dir.join("left01.jpg")).unwrap(),
        Image::<u8>::open(dir.join("right01.jpg")).unwrap(),
    );
    let p = StereoBmParams {
        min_disparity: -16,
        num_disparities: 80,
        block_size: 11,
        prefilter: PreFilter::NormalizedResponse,
        speckle_window_size: 60,
        speckle_range: 32,
        ..Default::default()
    };
    let want = cpu::stereo_bm(&cl, &cr, &p).unwrap();
    for ctx in gpu_contexts() {
        assert_same("chessboard rig 640x480", &on(ctx, &cl, &cr, &p), &want);
    }
    // The cost volume in several bands gives the same map.
    let (tl, tr) = scene("tsukuba").unwrap();
    let p = StereoBmParams {
        num_disparities: 64,
        block_size: 9,
        ..Default::default()
    };
    let want = cpu::stereo_bm(&tl, &tr, &p).unwrap();
    for ctx in gpu_contexts() {
        let mut rec = ctx.recorder();
        let a = rec.upload(&tl).unwrap();
        let b = rec.upload(&tr).unwrap();
        let d = rec.stereo_bm_banded(&a, &b, &p, 37).unwrap();
        let rb = rec.readback::<i16>(&d).unwrap();
        rec.submit().unwrap();
        assert_same("tsukuba in bands of 37 rows", &rb.wait().unwrap(), &want);
    }
}

/// The reduced aloe ground truth: 4x4 blocks, unknown if any pixel is, else the rounded
/// mean (full-resolution px, so 4 levels a reduced pixel).
fn aloe_gt() -> Option<Image<u8>> {
    let dir = require_data("stereo")?;
    let gt = Image::<u8>::open(dir.join("stereo_middlebury/aloe/aloeGT.png")).unwrap();
    let (w, h) = (gt.width() / 4, gt.height() / 4);
    Some(
        Image::from_fn(w, h, |x, y| {
            let mut s = 0u32;
            for j in 0..4 {
                for i in 0..4 {
                    let v = gt.get(4 * x + i, 4 * y + j).unwrap() as u32;
                    if v == 0 {
                        return 0;
                    }
                    s += v;
                }
            }
            ((s + 8) / 16) as u8
        })
        .unwrap(),
    )
}

#[test]
fn accuracy_against_middlebury_ground_truth() {
    let Some(dir) = require_data("stereo") else {
        return;
    };
    let m = dir.join("stereo_middlebury");
    // (scene, ground truth, levels a px, disparities, block, bound on bad-2.0 over valid
    // known pixels, bound on the invalid fraction of known pixels)
    let cases = [
        (
            "tsukuba",
            Image::<u8>::open(m.join("tsukuba/disp3.pgm")).unwrap(),
            16.0,
            16,
            9,
            0.055,
            0.12,
        ),
        (
            "tsukuba",
            Image::<u8>::open(m.join("tsukuba/disp3.pgm")).unwrap(),
            16.0,
            16,
            21,
            0.055,
            0.12,
        ),
        (
            "venus",
            Image::<u8>::open(m.join("venus/disp2.pgm")).unwrap(),
            8.0,
            32,
            15,
            0.035,
            0.21,
        ),
        ("aloe", aloe_gt().unwrap(), 4.0, 64, 9, 0.10, 0.40),
    ];
    eprintln!(
        "| scene | size | disparities | block | invalid | bad-1.0 | bad-2.0 | mean abs err |"
    );
    for (name, gt, scale, nd, block, max_bad2, max_invalid) in cases {
        let (l, r) = scene(name).unwrap();
        let p = StereoBmParams {
            num_disparities: nd,
            block_size: block,
            ..Default::default()
        };
        let d = cpu::stereo_bm(&l, &r, &p).unwrap();
        let e = cpu::disparity_errors(&d, &gt, scale, p.invalid_value()).unwrap();
        eprintln!(
            "| {name} | {}x{} | {nd} | {block} | {:.1} % | {:.2} % | {:.2} % | {:.2} px |",
            l.width(),
            l.height(),
            100.0 * e.invalid,
            100.0 * e.bad1,
            100.0 * e.bad2,
            e.mean_abs
        );
        assert!(
            e.bad2 <= max_bad2,
            "{name} block {block}: bad-2.0 {:.4} > {max_bad2}",
            e.bad2
        );
        assert!(
            e.invalid <= max_invalid,
            "{name} block {block}: invalid {:.4} > {max_invalid}",
            e.invalid
        );
        assert!(e.known > 10_000);
    }
}

#[test]
fn depth_and_band_mask() {
    let mut rng = rng("stereo::band");
    let d = Image::from_fn(97, 31, |_, _| rng.random_range(-32..1200i16)).unwrap();
    // f = 500 px, B = 0.12 m: 16 f B = 960, so 2 m <-> 480 (30 px), 10 m <-> 96 (6 px).
    let win = cpu::band_window(500.0, 0.12, 2.0, 10.0).unwrap();
    assert_eq!(win, (96, 480));
    let want = cpu::disparity_band_mask(&d, win);
    for ctx in all_contexts() {
        let got = gpu::disparity_band_mask(ctx, &d, win).unwrap();
        assert_same("band mask", &got, &want);
    }
    let z = cpu::disparity_to_depth(&d, 500.0, 0.12).unwrap();
    for (i, &v) in d.as_slice().iter().enumerate() {
        let m = want.as_slice()[i] == 255;
        if v > 0 {
            let zz = z[i] as f64;
            assert!((zz - 960.0 / v as f64).abs() < 1e-4 * zz);
            assert_eq!(m, (2.0..=10.0).contains(&zz), "d {v} z {zz}");
        } else {
            assert_eq!(z[i], 0.0);
            assert!(!m);
        }
    }
    for bad in [
        cpu::band_window(0.0, 0.12, 2.0, 10.0),
        cpu::band_window(500.0, f64::NAN, 2.0, 10.0),
        cpu::band_window(500.0, 0.12, 10.0, 2.0),
        cpu::band_window(500.0, 0.12, -1.0, 2.0),
    ] {
        assert!(matches!(bad, Err(Error::InvalidInput { .. })));
    }
}

#[test]
fn above_plane_mask_matches_and_follows_the_plane() {
    let mut rng = rng("stereo::plane");
    for case in 0..12 {
        let (w, h) = (rng.random_range(1..140u32), rng.random_range(1..60u32));
        let d = Image::from_fn(w, h, |_, _| rng.random_range(-40..1600i16)).unwrap();
        let plane = cpu::DisparityPlane::from_px(
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.5..0.5),
            rng.random_range(0.0..60.0),
        )
        .unwrap();
        let min_valid = rng.random_range(-16..32);
        let want = cpu::disparity_above_plane(&d, &plane, min_valid).unwrap();
        for (i, &v) in d.as_slice().iter().enumerate() {
            let (x, y) = ((i as u32) % w, (i as u32) / w);
            // The plane in px, in floating point: the mask must agree away from ties.
            let t = plane.at(x, y) as f64 / 4096.0;
            let dv = v as f64 / 16.0;
            if (dv - t).abs() > 1e-6 {
                assert_eq!(want.as_slice()[i] == 255, v as i32 >= min_valid && dv > t);
            }
        }
        for ctx in all_contexts() {
            let got = gpu::disparity_above_plane(ctx, &d, &plane, min_valid).unwrap();
            assert_same(&format!("above plane {case}"), &got, &want);
        }
    }
    let d = Image::from_fn(8, 8, |x, _| x as i16).unwrap();
    for bad in [
        cpu::DisparityPlane::from_px(f64::NAN, 0.0, 0.0).map(|_| ()),
        cpu::DisparityPlane::from_px(0.0, 5.0, 0.0).map(|_| ()),
        cpu::disparity_above_plane(
            &d,
            &cpu::DisparityPlane {
                a: 1 << 20,
                b: 0,
                c: 0,
            },
            0,
        )
        .map(|_| ()),
    ] {
        assert!(matches!(bad, Err(Error::InvalidInput { .. })), "{bad:?}");
    }
}

#[test]
fn false_colour_marks_invalid_black_and_orders_hues() {
    let p = StereoBmParams::default();
    let d = Image::from_vec(3, 1, vec![p.invalid_value(), 0, 63 * 16]).unwrap();
    let c = cpu::false_colour(&d, &p);
    assert_eq!(c.get(0, 0).unwrap(), [0, 0, 0]);
    assert_eq!(c.get(1, 0).unwrap(), [0, 0, 255]);
    assert_eq!(c.get(2, 0).unwrap()[0], 255);
}

#[test]
fn bad_input_is_refused_like_opencv() {
    let a = Image::<u8>::filled(64, 48, 9).unwrap();
    let b = Image::<u8>::filled(63, 48, 9).unwrap();
    let p = StereoBmParams {
        num_disparities: 16,
        block_size: 9,
        ..Default::default()
    };
    for ctx in all_contexts() {
        let e = |l: &Image<u8>, r: &Image<u8>, p: StereoBmParams| gpu::stereo_bm(ctx, l, r, &p);
        assert!(matches!(
            e(&a, &b, p),
            Err(Error::InvalidInput { arg: "right", .. })
        ));
        assert!(matches!(
            gpu::stereo_bm(ctx, &Image::new(0, 0).unwrap(), &a, &p),
            Err(Error::InvalidInput { .. })
        ));
        for (bad, arg) in [
            (
                StereoBmParams {
                    num_disparities: 24,
                    ..p
                },
                "num_disparities",
            ),
            (
                StereoBmParams {
                    num_disparities: -16,
                    ..p
                },
                "num_disparities",
            ),
            (
                StereoBmParams {
                    num_disparities: 64,
                    ..p
                },
                "num_disparities",
            ),
            (
                StereoBmParams {
                    block_size: 10,
                    ..p
                },
                "block_size",
            ),
            (
                StereoBmParams {
                    block_size: 49,
                    ..p
                },
                "block_size",
            ),
            (StereoBmParams { block_size: 3, ..p }, "block_size"),
            (
                StereoBmParams {
                    prefilter_cap: 0,
                    ..p
                },
                "prefilter_cap",
            ),
            (
                StereoBmParams {
                    prefilter_cap: 64,
                    ..p
                },
                "prefilter_cap",
            ),
            (
                StereoBmParams {
                    prefilter_size: 8,
                    ..p
                },
                "prefilter_size",
            ),
            (
                StereoBmParams {
                    texture_threshold: -1,
                    ..p
                },
                "texture_threshold",
            ),
            (
                StereoBmParams {
                    uniqueness_ratio: -5,
                    ..p
                },
                "uniqueness_ratio",
            ),
            (
                StereoBmParams {
                    min_disparity: 3000,
                    ..p
                },
                "min_disparity",
            ),
        ] {
            match e(&a, &a, bad) {
                Err(Error::InvalidInput { arg: got, .. }) => assert_eq!(got, arg, "{bad:?}"),
                other => panic!("{bad:?}: {other:?}"),
            }
        }
        // Flat images match nothing (texture) but do not fail.
        let d = e(&a, &a, p).unwrap();
        assert!(d.as_slice().iter().all(|&v| v == p.invalid_value()));
    }
}
