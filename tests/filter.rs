//! Filter family (Gaussian blur, pyramid, Sobel, magnitudes): OpenCV conformance, GPU vs CPU
//! parity on random and real images, bad input.

mod common;

use common::*;
use vehicle_vision::cpu::filter as cpu;
use vehicle_vision::{Border, Image};

#[test]
fn cpu_reference_matches_opencv_fixtures() {
    let mut n = 0;
    for row in fixture_cases("filter") {
        let [case, input, kind, a, b, c, output, index] = &row[..] else {
            panic!("bad row {row:?}")
        };
        let src = fixture_u8("filter", input);
        let index: u32 = index.parse().unwrap();
        let (w, h) = src.dimensions();
        match kind.as_str() {
            "blur" => {
                let want = unstack(&fixture_u8("filter", output), index, w, h);
                let got = cpu::gaussian_blur(&src, a.parse().unwrap(), b.parse().unwrap()).unwrap();
                assert_same(case, &got, &want);
            }
            "sobel" => {
                let want = unstack(&fixture_i16("filter", output), index, w, h);
                let border = if c == "replicate" {
                    Border::Replicate
                } else {
                    Border::Reflect101
                };
                let got =
                    cpu::sobel(&src, a.parse().unwrap(), b.parse().unwrap(), 3, border).unwrap();
                assert_same(case, &got, &want);
            }
            "pyrdown" => {
                let want = fixture_u8("filter", output);
                assert_same(case, &cpu::pyr_down(&src).unwrap(), &want);
            }
            k => panic!("unknown kind {k}"),
        }
        n += 1;
    }
    assert!(n >= 90, "{n} cases");
    let _ = Image::<u8>::new(1, 1);
}

use rand::Rng;
use vehicle_vision::filter::{self as gpu, Norm};
use vehicle_vision::{Context, Error};

#[test]
fn gpu_matches_opencv_fixtures() {
    for ctx in gpu_contexts() {
        for row in fixture_cases("filter") {
            let [case, input, kind, a, b, c, output, index] = &row[..] else {
                panic!()
            };
            let src = fixture_u8("filter", input);
            let (w, h) = src.dimensions();
            let index: u32 = index.parse().unwrap();
            let who = format!("{case} on {}", ctx.adapter_info());
            match kind.as_str() {
                "blur" => assert_same(
                    &who,
                    &gpu::gaussian_blur(ctx, &src, a.parse().unwrap(), b.parse().unwrap()).unwrap(),
                    &unstack(&fixture_u8("filter", output), index, w, h),
                ),
                "sobel" => {
                    let border = if c == "replicate" {
                        Border::Replicate
                    } else {
                        Border::Reflect101
                    };
                    assert_same(
                        &who,
                        &gpu::sobel(ctx, &src, a.parse().unwrap(), b.parse().unwrap(), 3, border)
                            .unwrap(),
                        &unstack(&fixture_i16("filter", output), index, w, h),
                    );
                }
                _ => assert_same(
                    &who,
                    &gpu::pyr_down(ctx, &src).unwrap(),
                    &fixture_u8("filter", output),
                ),
            }
        }
    }
}

/// One random filter call on every GPU context against the CPU reference.
fn check_random_call(rng: &mut rand_pcg::Pcg64, label: &str, img: &Image<u8>, ctxs: &[Context]) {
    match rng.random_range(0..4) {
        0 => {
            let k = [3, 5, 7][rng.random_range(0..3)];
            let sigma = if rng.random() {
                0.0
            } else {
                rng.random_range(0.1..6.0)
            };
            let want = cpu::gaussian_blur(img, k, sigma).unwrap();
            for ctx in ctxs {
                let got = gpu::gaussian_blur(ctx, img, k, sigma).unwrap();
                assert_same(
                    &format!("{label} blur {k} sigma {sigma} on {}", ctx.adapter_info()),
                    &got,
                    &want,
                );
            }
        }
        1 => {
            let want = cpu::pyramid(img, 4).unwrap();
            for ctx in ctxs {
                let got = gpu::pyramid(ctx, img, 4).unwrap();
                for (l, (g, w)) in got.iter().zip(&want).enumerate() {
                    assert_same(
                        &format!("{label} pyramid level {l} on {}", ctx.adapter_info()),
                        g,
                        w,
                    );
                }
            }
        }
        2 => {
            let (dx, dy) =
                [(1, 0), (0, 1), (1, 1), (2, 0), (0, 2), (2, 1), (2, 2)][rng.random_range(0..7)];
            let border = if rng.random() {
                Border::Replicate
            } else {
                Border::Reflect101
            };
            let want = cpu::sobel(img, dx, dy, 3, border).unwrap();
            for ctx in ctxs {
                let got = gpu::sobel(ctx, img, dx, dy, 3, border).unwrap();
                assert_same(
                    &format!(
                        "{label} sobel {dx}{dy} {border:?} on {}",
                        ctx.adapter_info()
                    ),
                    &got,
                    &want,
                );
            }
        }
        _ => {
            let gx = cpu::sobel(img, 1, 0, 3, Border::Reflect101).unwrap();
            let gy = cpu::sobel(img, 0, 1, 3, Border::Reflect101).unwrap();
            let (l1, l2, sq) = (
                cpu::magnitude::<u16>(&gx, &gy, Norm::L1).unwrap(),
                cpu::magnitude::<u16>(&gx, &gy, Norm::L2).unwrap(),
                cpu::magnitude::<u32>(&gx, &gy, Norm::L2Squared).unwrap(),
            );
            for ctx in ctxs {
                let who = ctx.adapter_info();
                assert_same(
                    &format!("{label} L1 on {who}"),
                    &gpu::magnitude::<u16>(ctx, &gx, &gy, Norm::L1).unwrap(),
                    &l1,
                );
                assert_same(
                    &format!("{label} L2 on {who}"),
                    &gpu::magnitude::<u16>(ctx, &gx, &gy, Norm::L2).unwrap(),
                    &l2,
                );
                assert_same(
                    &format!("{label} L2² on {who}"),
                    &gpu::magnitude::<u32>(ctx, &gx, &gy, Norm::L2Squared).unwrap(),
                    &sq,
                );
            }
        }
    }
}

#[test]
fn parity_random_images() {
    let mut rng = rng("filter::parity_random_images");
    for i in 0..220 {
        let img = random_image(&mut rng, 2000, 60_000);
        check_random_call(
            &mut rng,
            &format!("case {i} {}x{}", img.width(), img.height()),
            &img,
            gpu_contexts(),
        );
    }
}

#[test]
fn parity_real_images() {
    let mut rng = rng("filter::parity_real_images");
    for (name, img) in real_images("filter::parity_real_images") {
        check_random_call(&mut rng, name, img, gpu_contexts());
    }
}

#[test]
fn bad_input() {
    let img = random_image(&mut rng("filter::bad_input"), 50, 500);
    for ctx in all_contexts() {
        let who = ctx.adapter_info().to_string();
        for k in [0, 1, 2, 4, 9] {
            assert!(
                matches!(
                    gpu::gaussian_blur(ctx, &img, k, 0.0),
                    Err(Error::InvalidInput { arg: "ksize", .. })
                ),
                "{who} k={k}"
            );
        }
        assert!(
            matches!(
                gpu::gaussian_blur(ctx, &img, 5, f64::NAN),
                Err(Error::InvalidInput { arg: "sigma", .. })
            ),
            "{who}"
        );
        assert!(
            matches!(
                gpu::sobel(ctx, &img, 0, 0, 3, Border::Reflect101),
                Err(Error::InvalidInput { .. })
            ),
            "{who}"
        );
        assert!(
            matches!(
                gpu::sobel(ctx, &img, 3, 0, 3, Border::Reflect101),
                Err(Error::InvalidInput { .. })
            ),
            "{who}"
        );
        assert!(
            matches!(
                gpu::sobel(ctx, &img, 1, 0, 5, Border::Reflect101),
                Err(Error::InvalidInput { arg: "ksize", .. })
            ),
            "{who}"
        );
        assert!(
            matches!(
                gpu::pyramid(ctx, &img, 0),
                Err(Error::InvalidInput { arg: "levels", .. })
            ),
            "{who}"
        );
        assert!(
            matches!(
                gpu::pyr_down(ctx, &Image::new(0, 3).unwrap()),
                Err(Error::InvalidInput { arg: "img", .. })
            ),
            "{who}"
        );
        let a = Image::<i16>::new(4, 4).unwrap();
        let b = Image::<i16>::new(5, 4).unwrap();
        assert!(
            matches!(
                gpu::magnitude::<u16>(ctx, &a, &b, Norm::L1),
                Err(Error::InvalidInput { arg: "gy", .. })
            ),
            "{who}"
        );
        // The pixel type must be the norm's: u16 for L1 and L2, u32 for L2Squared.
        for (norm, wide) in [
            (Norm::L1, false),
            (Norm::L2, false),
            (Norm::L2Squared, true),
        ] {
            let (u16_ok, u32_ok) = (
                gpu::magnitude::<u16>(ctx, &a, &a, norm).is_ok(),
                gpu::magnitude::<u32>(ctx, &a, &a, norm),
            );
            assert_eq!(u16_ok, !wide, "{who} {norm:?}");
            match u32_ok {
                Ok(_) => assert!(wide, "{who} {norm:?}"),
                Err(e) => assert!(
                    !wide && matches!(e, Error::InvalidInput { arg: "norm", .. }),
                    "{who} {norm:?}: {e}"
                ),
            }
        }
        // Images smaller than the kernel and one-pixel rows have defined results.
        for (w, h) in [(1, 1), (2, 2), (1, 9), (9, 1), (3, 2)] {
            let small = Image::from_fn(w, h, |x, y| (x * 90 + y * 40) as u8).unwrap();
            for k in [3, 5, 7] {
                assert_same(
                    &format!("{who} {w}x{h} blur {k}"),
                    &gpu::gaussian_blur(ctx, &small, k, 1.2).unwrap(),
                    &cpu::gaussian_blur(&small, k, 1.2).unwrap(),
                );
            }
            assert_same(
                &format!("{who} {w}x{h} pyrDown"),
                &gpu::pyr_down(ctx, &small).unwrap(),
                &cpu::pyr_down(&small).unwrap(),
            );
            assert_same(
                &format!("{who} {w}x{h} sobel"),
                &gpu::sobel(ctx, &small, 1, 1, 3, Border::Reflect101).unwrap(),
                &cpu::sobel(&small, 1, 1, 3, Border::Reflect101).unwrap(),
            );
        }
    }
}
