//! lane_marks family: planted stripes of known width are marked exactly and wider or
//! narrower ones are not, the GPU equals the CPU reference on random and real inputs, bad
//! input is refused.

mod common;

use common::*;
use rand::Rng;
use vehicle_vision::cpu::filter::sobel;
use vehicle_vision::cpu::lane_marks as cpu;
use vehicle_vision::lane_marks::{self as gpu, MarkParams};
use vehicle_vision::{Border, Error, Image};

fn marks_on(ctx: &vehicle_vision::Context, gx: &Image<i16>, p: &MarkParams) -> Image<u8> {
    let mut rec = ctx.recorder();
    let g = rec.upload(gx).unwrap();
    let m = rec.lane_marks(&g, p).unwrap();
    let rb = rec.readback::<u8>(&m).unwrap();
    rec.submit().unwrap();
    rb.wait().unwrap()
}

#[test]
fn planted_stripes_are_marked_by_width() {
    let mut rng = rng("lane_marks::planted");
    let p = MarkParams {
        threshold: 80,
        min_width: 3,
        max_width: 9,
    };
    for case in 0..40 {
        let (w, h) = (rng.random_range(60..300), rng.random_range(1..20));
        let road = rng.random_range(30..110u8);
        let mut img = Image::filled(w, h, road).unwrap();
        // Stripes 1..=14 px wide, at least 3 px apart, brighter by 40..=140 grey levels.
        let mut stripes = Vec::new();
        let mut x = rng.random_range(2..10);
        while x + 16 < w {
            let width = rng.random_range(1..=14u32);
            let lv = road.saturating_add(rng.random_range(40..=140u8));
            for y in 0..h {
                for k in x..x + width {
                    img.set(k, y, lv);
                }
            }
            stripes.push((x, width));
            x += width + rng.random_range(3..20);
        }
        let gx = sobel(&img, 1, 0, 3, Border::Replicate).unwrap();
        let marks = cpu::lane_marks(&gx, &p).unwrap();
        for &(x0, width) in &stripes {
            // Sobel's extrema sit one pixel left of the first bright pixel and on the last:
            // a stripe of n pixels is a band of width n.
            let want = if (p.min_width..=p.max_width).contains(&width) {
                255
            } else {
                0
            };
            for y in 0..h {
                for k in x0..x0 + width {
                    assert_eq!(
                        marks.get(k, y),
                        Some(want),
                        "case {case}: stripe at {x0} of {width} px, row {y}, x {k}"
                    );
                }
            }
        }
        // Nothing is marked away from the stripes (and their left border pixel).
        for y in 0..h {
            for k in 0..w {
                let near = stripes.iter().any(|&(x0, n)| k + 1 >= x0 && k < x0 + n);
                if !near {
                    assert_eq!(marks.get(k, y), Some(0), "case {case}: x {k} row {y}");
                }
            }
        }
        for ctx in all_contexts() {
            assert_same(
                &format!("case {case} on {}", ctx.backend()),
                &marks_on(ctx, &gx, &p),
                &marks,
            );
        }
    }
}

#[test]
fn gpu_equals_cpu_on_random_derivatives() {
    let mut rng = rng("lane_marks::random");
    for case in 0..60 {
        let (w, h) = (random_side(&mut rng, 700), random_side(&mut rng, 60));
        // Raw random derivatives (any i16, many ties) and smoothed random images.
        let gx = if rng.random_bool(0.5) {
            let spread = rng.random_range(1..=i16::MAX as i32);
            let v: Vec<i16> = (0..w * h)
                .map(|_| rng.random_range(-spread..=spread) as i16)
                .collect();
            Image::from_vec(w, h, v).unwrap()
        } else {
            let img = random_image_of(&mut rng, w, h);
            sobel(&img, 1, 0, 3, Border::Replicate).unwrap()
        };
        let min_width = rng.random_range(1..8);
        let p = MarkParams {
            threshold: rng.random_range(1..2000),
            min_width,
            max_width: min_width + rng.random_range(0..20),
        };
        let want = cpu::lane_marks(&gx, &p).unwrap();
        for ctx in gpu_contexts() {
            assert_same(
                &format!("case {case} {w}x{h} {p:?} on {}", ctx.backend()),
                &marks_on(ctx, &gx, &p),
                &want,
            );
        }
    }
}

#[test]
fn gpu_equals_cpu_on_real_images() {
    let p = MarkParams {
        threshold: 60,
        min_width: 2,
        max_width: 12,
    };
    for (name, img) in real_images("lane_marks::real").iter().step_by(4) {
        if img.width() > 1400 {
            continue;
        }
        let want = gpu::lane_marks(&vehicle_vision::Context::cpu(), img, &p).unwrap();
        let gx = sobel(img, 1, 0, 3, Border::Replicate).unwrap();
        assert_eq!(want, cpu::lane_marks(&gx, &p).unwrap(), "{name}");
        for ctx in gpu_contexts() {
            assert_same(name, &gpu::lane_marks(ctx, img, &p).unwrap(), &want);
        }
    }
}

#[test]
fn bad_input_is_refused() {
    let gx = Image::<i16>::filled(10, 4, 0).unwrap();
    let ok = MarkParams {
        threshold: 10,
        min_width: 2,
        max_width: 5,
    };
    for ctx in all_contexts() {
        let mut rec = ctx.recorder();
        let g = rec.upload(&gx).unwrap();
        let u8s = rec.upload(&Image::<u8>::filled(10, 4, 0).unwrap()).unwrap();
        for (bad, arg) in [
            (MarkParams { threshold: 0, ..ok }, "threshold"),
            (MarkParams { min_width: 0, ..ok }, "min_width"),
            (MarkParams { max_width: 1, ..ok }, "max_width"),
        ] {
            assert!(
                matches!(rec.lane_marks(&g, &bad), Err(Error::InvalidInput { arg: a, .. }) if a == arg),
                "{arg} on {}",
                ctx.backend()
            );
        }
        assert!(matches!(
            rec.lane_marks(&u8s, &ok),
            Err(Error::InvalidInput { arg: "gx", .. })
        ));
    }
    assert!(matches!(
        cpu::lane_marks(&Image::<i16>::new(0, 3).unwrap(), &ok),
        Err(Error::InvalidInput { arg: "gx", .. })
    ));
    // A derivative of another backend.
    if let Some(g) = gpu_contexts().first() {
        let cpu_ctx = vehicle_vision::Context::cpu();
        let mut rec = cpu_ctx.recorder();
        let on_cpu = rec.upload(&gx).unwrap();
        let mut grec = g.recorder();
        assert!(grec.lane_marks(&on_cpu, &ok).is_err());
    }
}
