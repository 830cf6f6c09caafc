//! correlation family: scores within 1e-4 of cv2.matchTemplate on real crops (fixtures from
//! `tests/fixtures/correlation/make_fixtures.py`) with the same best position, the GPU equal to
//! the CPU reference on random images, templates and masks up to the area limit in both
//! dispatch layouts (direct and tiled), batches equal to single calls, peaks in a total
//! order, bad input refused.

mod common;

use common::*;
use rand::Rng;
use vehicle_vision::correlation::{
    self as gpu, find_peaks, MatchLayout, Method, Template, SCORE_ONE,
};
use vehicle_vision::cpu::correlation as cpu;
use vehicle_vision::{Error, Image};

fn results() -> Vec<f32> {
    let bytes = std::fs::read(fixture_dir("correlation").join("results.f32")).unwrap();
    bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

fn best(v: &[f64], lower: bool) -> usize {
    let mut b = 0;
    for (i, &x) in v.iter().enumerate() {
        if (lower && x < v[b]) || (!lower && x > v[b]) {
            b = i;
        }
    }
    b
}

#[test]
fn scores_agree_with_opencv_within_1e4_and_peaks_are_the_same() {
    let all = results();
    let cases = fixture_cases("correlation");
    assert!(cases.len() >= 48);
    let mut worst = [0f64; 6];
    for row in &cases {
        let img = fixture_u8("correlation", &row[1]);
        let templ = fixture_u8("correlation", &row[2]);
        let mask = (row[3] != "-").then(|| fixture_u8("correlation", &row[3]));
        let method = Method::ALL[row[4].parse::<usize>().unwrap()];
        let (w, h): (usize, usize) = (row[5].parse().unwrap(), row[6].parse().unwrap());
        let off: usize = row[7].parse().unwrap();
        let want: Vec<f64> = all[off..off + w * h].iter().map(|&v| v as f64).collect();
        let scale = want.iter().fold(1f64, |m, &v| m.max(v.abs()));
        let mut first: Option<Image<i32>> = None;
        for ctx in all_contexts() {
            let got = gpu::match_template(ctx, &img, &templ, method, mask.as_ref()).unwrap();
            assert_eq!(
                (got.width() as usize, got.height() as usize),
                (w, h),
                "{}",
                row[0]
            );
            match &first {
                None => first = Some(got.clone()),
                Some(f) => assert_same(&format!("{} on {}", row[0], ctx.adapter_info()), &got, f),
            }
            let g: Vec<f64> = got.as_slice().iter().map(|&v| method.to_f64(v)).collect();
            let tol = if method.is_normed() {
                1e-4
            } else if method == Method::CCoeff {
                // Ours is rounded to an integer; cv2's f32 sums carry ~1e-5 relative error.
                0.5 + 1e-5 * scale
            } else {
                1e-5 * scale
            };
            let (mut maxd, mut at) = (0f64, 0);
            for (i, (&a, &b)) in g.iter().zip(&want).enumerate() {
                if (a - b).abs() > maxd {
                    maxd = (a - b).abs();
                    at = i;
                }
            }
            assert!(
                maxd <= tol,
                "{}: |ours - cv2| = {maxd:.3e} > {tol:.1e} at ({}, {}): ours {}, cv2 {}",
                row[0],
                at % w,
                at / w,
                g[at],
                want[at]
            );
            let m = method.opencv_code() as usize;
            if method.is_normed() {
                worst[m] = worst[m].max(maxd);
            } else {
                worst[m] = worst[m].max(maxd / scale);
            }
            if row[2].contains("copy") {
                let lower = method.lower_is_better();
                assert_eq!(
                    best(&g, lower),
                    best(&want, lower),
                    "{}: best position",
                    row[0]
                );
            }
        }
    }
    eprintln!(
        "correlation: worst |ours - cv2| over the fixtures, by method (normed: absolute; others: \
         relative to the map's largest value): {:?}",
        worst.map(|v| format!("{v:.2e}"))
    );
}

/// Every template against `img` on `ctx` with the GPU dispatch in `layout`.
fn matched_in(
    ctx: &vehicle_vision::Context,
    img: &Image<u8>,
    templates: &[Template],
    method: Method,
    layout: MatchLayout,
) -> Vec<Image<i32>> {
    let mut rec = ctx.recorder();
    let i = rec.upload(img).unwrap();
    let maps = rec
        .match_templates_in(&i, templates, method, layout)
        .unwrap();
    let rbs: Vec<_> = maps
        .iter()
        .map(|m| rec.readback::<i32>(m).unwrap())
        .collect();
    rec.submit().unwrap();
    rbs.into_iter().map(|r| r.wait().unwrap()).collect()
}

const LAYOUTS: [MatchLayout; 2] = [MatchLayout::Direct, MatchLayout::Tiled];

fn random_mask(rng: &mut rand_pcg::Pcg64, w: u32, h: u32) -> Image<u8> {
    let p = rng.random_range(0.2..1.0);
    let mut m = Image::from_fn(w, h, |_, _| rng.random_bool(p) as u8 * 255).unwrap();
    m.set(0, 0, 255);
    m
}

#[test]
fn gpu_equals_cpu_on_random_inputs() {
    let mut rng = rng("correlation::random");
    for case in 0..30 {
        let (w, h) = (rng.random_range(1..90u32), rng.random_range(1..70u32));
        let img = if case % 3 == 0 {
            // Flat and nearly flat windows.
            Image::from_fn(w, h, |x, _| (x / 7) as u8 * 3).unwrap()
        } else {
            random_image_of(&mut rng, w, h)
        };
        let (tw, th) = (rng.random_range(1..=w), rng.random_range(1..=h));
        let templ = if case % 5 == 0 {
            Image::filled(tw, th, rng.random()).unwrap()
        } else {
            random_image_of(&mut rng, tw, th)
        };
        let mask = (case % 4 == 1).then(|| random_mask(&mut rng, tw, th));
        let t = [Template::new(&templ, mask.as_ref()).unwrap()];
        for method in Method::ALL {
            let want = cpu::match_template(&img, &templ, method, mask.as_ref()).unwrap();
            for ctx in gpu_contexts() {
                let got = gpu::match_template(ctx, &img, &templ, method, mask.as_ref()).unwrap();
                let label = format!(
                    "{w}x{h} templ {tw}x{th} {method:?} on {}",
                    ctx.adapter_info()
                );
                assert_same(&label, &got, &want);
                for layout in LAYOUTS {
                    let got = matched_in(ctx, &img, &t, method, layout).remove(0);
                    assert_same(&format!("{label}, {layout:?}"), &got, &want);
                }
            }
        }
    }
    // Templates across the tiled layout's 24-px chunks and 8-px blocks, masked and not, on
    // images whose output is a partial block.
    for (w, h, tw, th) in [
        (61, 50, 49, 25),
        (40, 33, 24, 24),
        (90, 31, 25, 23),
        (70, 9, 60, 1),
    ] {
        let img = random_image_of(&mut rng, w, h);
        let templ = random_image_of(&mut rng, tw, th);
        let mask = random_mask(&mut rng, tw, th);
        for m in [None, Some(&mask)] {
            let t = [Template::new(&templ, m).unwrap()];
            for method in Method::ALL {
                let want = cpu::match_template(&img, &templ, method, m).unwrap();
                for ctx in gpu_contexts() {
                    for layout in LAYOUTS {
                        let got = matched_in(ctx, &img, &t, method, layout).remove(0);
                        let label = format!(
                            "{w}x{h} templ {tw}x{th} masked {} {method:?} {layout:?} on {}",
                            m.is_some(),
                            ctx.adapter_info()
                        );
                        assert_same(&label, &got, &want);
                    }
                }
            }
        }
    }
    // At the area limit: 181 x 181 = 33,025 pixels, bright extremes (the largest sums).
    let img = Image::from_fn(186, 183, |x, y| if (x + y) % 3 == 0 { 255 } else { 250 }).unwrap();
    let templ = Image::from_fn(181, 181, |x, y| if (x * y) % 5 == 0 { 255 } else { 253 }).unwrap();
    let t = [Template::new(&templ, None).unwrap()];
    for method in Method::ALL {
        let want = cpu::match_template(&img, &templ, method, None).unwrap();
        for ctx in gpu_contexts() {
            for layout in LAYOUTS {
                let got = matched_in(ctx, &img, &t, method, layout).remove(0);
                assert_same(&format!("area limit {method:?} {layout:?}"), &got, &want);
            }
        }
    }
}

#[test]
fn batches_equal_single_calls_and_an_exact_copy_scores_one() {
    let mut rng = rng("correlation::batch");
    let img = Image::from_fn(120, 80, |_, _| rng.random()).unwrap();
    let mut templates = Vec::new();
    let mut spots = Vec::new();
    for k in 0..9u32 {
        let (tw, th) = if k % 3 == 0 {
            (16, 16)
        } else {
            (9 + k, 7 + k % 4)
        };
        let (x, y) = (rng.random_range(0..120 - tw), rng.random_range(0..80 - th));
        let t = Image::from_fn(tw, th, |i, j| img.get(x + i, y + j).unwrap()).unwrap();
        let mask = (k == 4).then(|| random_mask(&mut rng, tw, th));
        templates.push(Template::new(&t, mask.as_ref()).unwrap());
        spots.push((x, y));
    }
    for ctx in all_contexts() {
        let maps = gpu::match_templates(ctx, &img, &templates, Method::CCoeffNormed).unwrap();
        if ctx.is_gpu() {
            for layout in LAYOUTS {
                let other = matched_in(ctx, &img, &templates, Method::CCoeffNormed, layout);
                for (k, (a, b)) in other.iter().zip(&maps).enumerate() {
                    assert_same(&format!("template {k} of the batch, {layout:?}"), a, b);
                }
            }
        }
        for (k, (m, t)) in maps.iter().zip(&templates).enumerate() {
            let one = cpu::match_prepared(&img, t, Method::CCoeffNormed).unwrap();
            assert_same(&format!("template {k} of the batch"), m, &one);
            let p = find_peaks(m, Method::CCoeffNormed, SCORE_ONE / 2, 3, 1);
            assert_eq!((p[0].x, p[0].y), spots[k]);
            assert_eq!(p[0].score, SCORE_ONE, "an exact copy scores 1");
        }
    }
}

#[test]
fn peaks_are_ordered_and_suppressed() {
    let s = Image::from_vec(
        6,
        3,
        vec![5, 9, 1, 9, 0, 7, 2, 3, 8, 4, 9, 1, 0, 0, 0, 0, 0, 0],
    )
    .unwrap();
    let p = find_peaks(&s, Method::CCorr, 4, 1, 10);
    let got: Vec<(u32, u32, i32)> = p.iter().map(|p| (p.x, p.y, p.score)).collect();
    // 9 at (1,0) first (raster order among equal scores), (3,0) is 2 columns away: kept;
    // (4,1) touches (3,0): dropped; then 8 at (2,1) touches (1,0): dropped; 7 at (5,0): kept.
    assert_eq!(got, vec![(1, 0, 9), (3, 0, 9), (5, 0, 7)]);
    let p = find_peaks(&s, Method::SqDiff, 1, 0, 3);
    assert_eq!(p.len(), 3);
    assert!(p.iter().all(|p| p.score <= 1));
    assert_eq!((p[0].x, p[0].y, p[0].score), (4, 0, 0));
}

#[test]
fn bad_input_is_refused() {
    let img = Image::<u8>::filled(20, 10, 1).unwrap();
    for ctx in all_contexts() {
        let m = |t: &Image<u8>, mask: Option<&Image<u8>>| {
            gpu::match_template(ctx, &img, t, Method::CCoeffNormed, mask)
        };
        assert!(matches!(
            m(&Image::filled(21, 3, 0).unwrap(), None),
            Err(Error::InvalidInput { arg: "templ", .. })
        ));
        assert!(matches!(
            m(&Image::new(0, 0).unwrap(), None),
            Err(Error::InvalidInput { .. })
        ));
        assert!(matches!(
            m(
                &Image::filled(4, 4, 0).unwrap(),
                Some(&Image::filled(4, 3, 1).unwrap())
            ),
            Err(Error::InvalidInput { arg: "mask", .. })
        ));
        assert!(matches!(
            m(
                &Image::filled(4, 4, 0).unwrap(),
                Some(&Image::filled(4, 4, 0).unwrap())
            ),
            Err(Error::InvalidInput { arg: "mask", .. })
        ));
        assert!(matches!(
            gpu::match_templates(ctx, &img, &[], Method::CCorr),
            Err(Error::InvalidInput { .. })
        ));
    }
    let big = Image::<u8>::filled(182, 182, 1).unwrap();
    assert!(matches!(
        Template::new(&big, None),
        Err(Error::TooLarge { .. })
    ));
}
