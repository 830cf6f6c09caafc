//! Canny: OpenCV conformance, GPU vs CPU parity on random and real images, bad input.

mod common;

use common::*;
use vehicle_vision::cpu::canny as cpu;
use vehicle_vision::cpu::filter::gaussian_blur;

#[test]
fn cpu_reference_matches_opencv_fixtures() {
    let mut n = 0;
    for row in fixture_cases("canny") {
        let [case, input, lo, hi, l2, blur, output, index] = &row[..] else {
            panic!("bad row {row:?}")
        };
        let mut src = fixture_u8("canny", input);
        let blur: u32 = blur.parse().unwrap();
        if blur > 0 {
            src = gaussian_blur(&src, blur, 0.0).unwrap();
        }
        let want = unstack(
            &fixture_u8("canny", output),
            index.parse().unwrap(),
            src.width(),
            src.height(),
        );
        let got = cpu::canny(&src, lo.parse().unwrap(), hi.parse().unwrap(), l2 == "1").unwrap();
        assert_same(case, &got, &want);
        n += 1;
    }
    assert!(n >= 50, "{n} cases");
}

use rand::Rng;
use vehicle_vision::canny as gpu;
use vehicle_vision::{Context, Error, Image};

#[test]
fn gpu_matches_opencv_fixtures() {
    for ctx in gpu_contexts() {
        for row in fixture_cases("canny") {
            let [case, input, lo, hi, l2, blur, output, index] = &row[..] else {
                panic!()
            };
            let src = fixture_u8("canny", input);
            let blur: u32 = blur.parse().unwrap();
            let (lo, hi, l2) = (lo.parse().unwrap(), hi.parse().unwrap(), l2 == "1");
            let got = if blur > 0 {
                gpu::blur_canny(ctx, &src, blur, lo, hi, l2).unwrap()
            } else {
                gpu::canny(ctx, &src, lo, hi, l2).unwrap()
            };
            let want = unstack(
                &fixture_u8("canny", output),
                index.parse().unwrap(),
                src.width(),
                src.height(),
            );
            assert_same(&format!("{case} on {}", ctx.adapter_info()), &got, &want);
        }
    }
}

fn check(rng: &mut rand_pcg::Pcg64, label: &str, img: &Image<u8>, ctxs: &[Context]) {
    let lo: f64 = rng.random_range(0.0..150.0);
    let hi = lo + rng.random_range(0.0..200.0);
    let l2 = rng.random();
    let want = cpu::canny(img, lo, hi, l2).unwrap();
    for ctx in ctxs {
        let got = gpu::canny(ctx, img, lo, hi, l2).unwrap();
        assert_same(
            &format!(
                "{label} canny({lo:.1}, {hi:.1}, l2={l2}) on {}",
                ctx.adapter_info()
            ),
            &got,
            &want,
        );
    }
}

#[test]
fn parity_random_images() {
    let mut rng = rng("canny::parity_random_images");
    for i in 0..200 {
        let mut img = random_image(&mut rng, 2000, 60_000);
        if rng.random() {
            img = gaussian_blur(&img, 5, 0.0).unwrap();
        }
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
    let mut rng = rng("canny::parity_real_images");
    for (name, img) in real_images("canny::parity_real_images") {
        check(&mut rng, name, img, gpu_contexts());
    }
}

#[test]
fn hysteresis_follows_a_long_winding_edge() {
    // A one-pixel serpentine of weak candidates with a single strong seed at its far end:
    // the whole path must come out, whatever the order the GPU visits it in.
    let (w, h) = (97u32, 83u32);
    let mut classes = Image::<u8>::new(w, h).unwrap();
    let mut last = (0, 0);
    for k in 0..(h - 1) / 2 {
        let y = 2 * k;
        for x in 1..w - 1 {
            classes.set(x, y, 1);
        }
        let cx = if k % 2 == 0 { w - 2 } else { 1 };
        classes.set(cx, y + 1, 1);
        last = (if k % 2 == 0 { 1 } else { w - 2 }, y);
    }
    classes.set(last.0, last.1, 3);
    let want = cpu::hysteresis(&classes).unwrap();
    let n_weak = classes.as_slice().iter().filter(|&&c| c != 0).count();
    assert_eq!(
        want.as_slice().iter().filter(|&&v| v == 255).count(),
        n_weak
    );
    for ctx in all_contexts() {
        let mut rec = ctx.recorder();
        let c = rec.upload(&classes).unwrap();
        let e = rec.hysteresis(&c).unwrap();
        let rb = rec.readback::<u8>(&e).unwrap();
        rec.submit().unwrap();
        assert_same(
            &format!("spiral on {}", ctx.adapter_info()),
            &rb.wait().unwrap(),
            &want,
        );
    }
}

#[test]
fn bad_input() {
    let img = random_image(&mut rng("canny::bad_input"), 40, 600);
    for ctx in all_contexts() {
        let who = ctx.adapter_info().to_string();
        for (lo, hi) in [
            (100.0, 50.0),
            (-1.0, 50.0),
            (10.0, f64::NAN),
            (f64::INFINITY, 1.0),
        ] {
            assert!(
                matches!(
                    gpu::canny(ctx, &img, lo, hi, false),
                    Err(Error::InvalidInput { .. })
                ),
                "{who} {lo} {hi}"
            );
        }
        assert!(matches!(
            gpu::canny(ctx, &Image::new(3, 0).unwrap(), 1.0, 2.0, true),
            Err(Error::InvalidInput { arg: "img", .. })
        ));
        for (w, h) in [(1, 1), (1, 7), (7, 1), (2, 2)] {
            let small = Image::from_fn(w, h, |x, y| ((x * 200 + y * 70) % 256) as u8).unwrap();
            assert_same(
                &format!("{who} {w}x{h}"),
                &gpu::canny(ctx, &small, 5.0, 10.0, false).unwrap(),
                &cpu::canny(&small, 5.0, 10.0, false).unwrap(),
            );
        }
        // All-edge and no-edge images.
        let flat = Image::<u8>::filled(64, 48, 77).unwrap();
        assert!(
            gpu::canny(ctx, &flat, 0.0, 0.0, false)
                .unwrap()
                .as_slice()
                .iter()
                .all(|&v| v == 0),
            "{who}"
        );
        let checker =
            Image::from_fn(64, 48, |x, y| if (x + y) % 2 == 0 { 0 } else { 255 }).unwrap();
        assert_same(
            &format!("{who} checker"),
            &gpu::canny(ctx, &checker, 0.0, 0.0, true).unwrap(),
            &cpu::canny(&checker, 0.0, 0.0, true).unwrap(),
        );
    }
}

#[test]
fn classes_from_given_gradients_match() {
    use vehicle_vision::canny::CannyThresholds;
    use vehicle_vision::cpu::filter::sobel;
    use vehicle_vision::Border;
    let mut rng = rng("canny::classes_from_given_gradients");
    for i in 0..30 {
        let img = random_image(&mut rng, 700, 30_000);
        let border = if rng.random() {
            Border::Replicate
        } else {
            Border::Reflect101
        };
        let dx = sobel(&img, 1, 0, 3, border).unwrap();
        let dy = sobel(&img, 0, 1, 3, border).unwrap();
        let t = CannyThresholds::new(
            rng.random_range(0.0..80.0),
            rng.random_range(80.0..200.0),
            rng.random(),
        )
        .unwrap();
        let want = cpu::canny_classes(&dx, &dy, t).unwrap();
        for ctx in gpu_contexts() {
            let mut rec = ctx.recorder();
            let (a, b) = (rec.upload(&dx).unwrap(), rec.upload(&dy).unwrap());
            let c = rec.canny_classes(&a, &b, t).unwrap();
            let e = rec.hysteresis(&c).unwrap();
            let (rc, re) = (
                rec.readback::<u8>(&c).unwrap(),
                rec.readback::<u8>(&e).unwrap(),
            );
            rec.submit().unwrap();
            let who = format!(
                "case {i} {}x{} {t:?} on {}",
                img.width(),
                img.height(),
                ctx.adapter_info()
            );
            assert_same(&format!("{who} classes"), &rc.wait().unwrap(), &want);
            assert_same(
                &format!("{who} edges"),
                &re.wait().unwrap(),
                &cpu::hysteresis(&want).unwrap(),
            );
        }
    }
}
