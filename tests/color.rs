//! Colour: OpenCV conformance, GPU vs CPU parity on random and real images, bad input.

mod common;

use common::*;
use vehicle_vision::cpu::color as cpu;

fn triple(s: &str) -> [u8; 3] {
    let v: Vec<u8> = s.split(',').map(|x| x.parse().unwrap()).collect();
    [v[0], v[1], v[2]]
}

#[test]
fn cpu_reference_matches_opencv_fixtures() {
    let mut n = 0;
    for row in fixture_cases("color") {
        let [case, input, kind, lo, hi, output] = &row[..] else {
            panic!("bad row {row:?}")
        };
        let src = fixture_rgb("color", input);
        let (w, h) = src.dimensions();
        match kind.as_str() {
            "gray" => assert_same(
                case,
                &cpu::to_gray(&src).unwrap(),
                &fixture_u8("color", output),
            ),
            "hsv" => assert_same(
                case,
                &cpu::to_hsv(&src).unwrap(),
                &fixture_rgb("color", output),
            ),
            "inrange_rgb" | "inrange_hsv" => {
                let (file, index) = output.split_once(':').unwrap();
                let want = unstack(&fixture_u8("color", file), index.parse().unwrap(), w, h);
                let img = if kind == "inrange_hsv" {
                    cpu::to_hsv(&src).unwrap()
                } else {
                    src.clone()
                };
                assert_same(
                    case,
                    &cpu::in_range(&img, triple(lo), triple(hi)).unwrap(),
                    &want,
                );
            }
            k => panic!("unknown kind {k}"),
        }
        n += 1;
    }
    assert!(n >= 50, "{n} cases");
}

use rand::Rng;
use vehicle_vision::color::{self as gpu, MaskOp, RedParams};
use vehicle_vision::{Context, Error, Image};

#[test]
fn gpu_matches_opencv_fixtures() {
    for ctx in gpu_contexts() {
        for row in fixture_cases("color") {
            let [case, input, kind, lo, hi, output] = &row[..] else {
                panic!()
            };
            let src = fixture_rgb("color", input);
            let (w, h) = src.dimensions();
            let who = format!("{case} on {}", ctx.adapter_info());
            match kind.as_str() {
                "gray" => assert_same(
                    &who,
                    &gpu::to_gray(ctx, &src).unwrap(),
                    &fixture_u8("color", output),
                ),
                "hsv" => assert_same(
                    &who,
                    &gpu::to_hsv(ctx, &src).unwrap(),
                    &fixture_rgb("color", output),
                ),
                _ => {
                    let (file, index) = output.split_once(':').unwrap();
                    let want = unstack(&fixture_u8("color", file), index.parse().unwrap(), w, h);
                    let img = if kind == "inrange_hsv" {
                        gpu::to_hsv(ctx, &src).unwrap()
                    } else {
                        src.clone()
                    };
                    assert_same(
                        &who,
                        &gpu::in_range(ctx, &img, triple(lo), triple(hi)).unwrap(),
                        &want,
                    );
                }
            }
        }
    }
}

fn check(rng: &mut rand_pcg::Pcg64, label: &str, img: &Image<[u8; 3]>, ctxs: &[Context]) {
    let gray = cpu::to_gray(img).unwrap();
    let hsv = cpu::to_hsv(img).unwrap();
    let hsi = cpu::to_hsi(img).unwrap();
    let lo: [u8; 3] = [
        rng.random_range(0..128),
        rng.random_range(0..128),
        rng.random_range(0..128),
    ];
    let hi: [u8; 3] = [
        rng.random_range(lo[0]..=255),
        rng.random_range(lo[1]..=255),
        rng.random_range(lo[2]..=255),
    ];
    let red = RedParams {
        hue_window: rng.random_range(0..90),
        sat_min: rng.random(),
    };
    let t = rng.random_range(0..=442);
    let (glo, ghi) = (rng.random_range(0..128u8), rng.random_range(128..=255u8));
    let range = cpu::in_range(img, lo, hi).unwrap();
    let red_img = cpu::red_enhance(img, red).unwrap();
    let achro = cpu::achromatic_mask(img, t).unwrap();
    let gray_range = cpu::in_range_gray(&gray, glo, ghi).unwrap();
    let table: [u8; 256] = std::array::from_fn(|_| rng.random());
    // OpenCV's `LUT`, written out independently of either side.
    let looked_up = Image::from_vec(
        gray.width(),
        gray.height(),
        gray.as_slice().iter().map(|&v| table[v as usize]).collect(),
    )
    .unwrap();
    assert_same(
        &format!("{label} cpu lut_gray"),
        &cpu::lut_gray(&gray, &table).unwrap(),
        &looked_up,
    );
    for ctx in ctxs {
        let who = format!("{label} on {}", ctx.adapter_info());
        assert_same(
            &format!("{who} gray"),
            &gpu::to_gray(ctx, img).unwrap(),
            &gray,
        );
        assert_same(&format!("{who} hsv"), &gpu::to_hsv(ctx, img).unwrap(), &hsv);
        assert_same(&format!("{who} hsi"), &gpu::to_hsi(ctx, img).unwrap(), &hsi);
        assert_same(
            &format!("{who} in_range {lo:?} {hi:?}"),
            &gpu::in_range(ctx, img, lo, hi).unwrap(),
            &range,
        );
        assert_same(
            &format!("{who} red {red:?}"),
            &gpu::red_enhance(ctx, img, red).unwrap(),
            &red_img,
        );
        assert_same(
            &format!("{who} achromatic {t}"),
            &gpu::achromatic_mask(ctx, img, t).unwrap(),
            &achro,
        );
        for c in 0..3 {
            // The channel, written out independently of either side.
            let want = Image::from_vec(
                hsv.width(),
                hsv.height(),
                hsv.as_slice().iter().map(|p| p[c]).collect(),
            )
            .unwrap();
            assert_same(
                &format!("cpu channel {c}"),
                &cpu::channel(&hsv, c).unwrap(),
                &want,
            );
            assert_same(
                &format!("{who} channel {c}"),
                &gpu::channel(ctx, &hsv, c).unwrap(),
                &want,
            );
        }
        let gr = ctx.run(&gray, |r, i| r.in_range_gray(i, glo, ghi)).unwrap();
        assert_same(&format!("{who} in_range_gray"), &gr, &gray_range);
        assert_same(
            &format!("{who} lut_gray"),
            &gpu::lut_gray(ctx, &gray, &table).unwrap(),
            &looked_up,
        );
        for op in [MaskOp::And, MaskOp::Or, MaskOp::Not] {
            // Bitwise logic, written out independently of either side's mask_logic.
            let bits: Vec<u8> = range
                .as_slice()
                .iter()
                .zip(achro.as_slice())
                .map(|(&p, &q)| match op {
                    MaskOp::And => p & q,
                    MaskOp::Or => p | q,
                    MaskOp::Not => !p,
                })
                .collect();
            let want = Image::from_vec(range.width(), range.height(), bits).unwrap();
            assert_same(
                &format!("cpu {op:?}"),
                &cpu::mask_logic(op, &range, &achro).unwrap(),
                &want,
            );
            assert_same(
                &format!("{who} {op:?}"),
                &gpu::mask_logic(ctx, op, &range, &achro).unwrap(),
                &want,
            );
        }
    }
}

#[test]
fn parity_random_images() {
    let mut rng = rng("color::parity_random_images");
    for i in 0..200 {
        let img = random_rgb(&mut rng, 2000, 40_000);
        check(
            &mut rng,
            &format!("case {i} {}x{}", img.width(), img.height()),
            &img,
            gpu_contexts(),
        );
    }
}

#[test]
fn parity_real_images() {
    let mut rng = rng("color::parity_real_images");
    for (name, img) in real_rgb_images("color::parity_real_images") {
        check(&mut rng, name, img, gpu_contexts());
    }
}

#[test]
fn bad_input() {
    let img = random_rgb(&mut rng("color::bad_input"), 30, 300);
    for ctx in all_contexts() {
        let who = ctx.adapter_info().to_string();
        assert!(
            matches!(
                gpu::channel(ctx, &img, 3),
                Err(Error::InvalidInput { arg: "c", .. })
            ),
            "{who}"
        );
        assert!(
            matches!(
                gpu::red_enhance(
                    ctx,
                    &img,
                    RedParams {
                        hue_window: 90,
                        sat_min: 0
                    }
                ),
                Err(Error::InvalidInput {
                    arg: "hue_window",
                    ..
                })
            ),
            "{who}"
        );
        assert!(
            matches!(
                gpu::achromatic_mask(ctx, &img, 443),
                Err(Error::InvalidInput {
                    arg: "threshold",
                    ..
                })
            ),
            "{who}"
        );
        assert!(
            matches!(
                gpu::to_hsv(ctx, &Image::<[u8; 3]>::new(0, 2).unwrap()),
                Err(Error::InvalidInput { arg: "img", .. })
            ),
            "{who}"
        );
        assert!(
            matches!(
                gpu::lut_gray(ctx, &Image::<u8>::new(0, 2).unwrap(), &[0; 256]),
                Err(Error::InvalidInput { arg: "img", .. })
            ),
            "{who}"
        );
        // Grey input to an RGB kernel.
        let mut rec = ctx.recorder();
        let grey = rec.upload(&Image::<u8>::new(4, 4).unwrap()).unwrap();
        assert!(
            matches!(
                rec.to_hsv(&grey),
                Err(Error::InvalidInput { arg: "img", .. })
            ),
            "{who}"
        );
        assert!(
            matches!(
                rec.to_gray(&grey),
                Err(Error::InvalidInput { arg: "img", .. })
            ),
            "{who}"
        );
        let other = rec.upload(&Image::<u8>::new(5, 4).unwrap()).unwrap();
        assert!(
            matches!(
                rec.mask_logic(MaskOp::And, &grey, &other),
                Err(Error::InvalidInput { arg: "b", .. })
            ),
            "{who}"
        );
        let rgb = rec.upload(&img).unwrap();
        assert!(
            matches!(
                rec.lut_gray(&rgb, &[0; 256]),
                Err(Error::InvalidInput { arg: "img", .. })
            ),
            "{who}"
        );
        rec.submit().unwrap();
    }
}
