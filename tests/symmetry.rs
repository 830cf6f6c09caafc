//! Symmetry family: axes of synthetic symmetric shapes, GPU vs CPU parity on random and real
//! gradients (all selection modes), extremes and bad input.

mod common;

use common::*;
use rand::Rng;
use vehicle_vision::cpu::filter::sobel;
use vehicle_vision::cpu::symmetry as cpu;
use vehicle_vision::symmetry::{self as gpu, EdgeKind, Selection, SymmetryParams};
use vehicle_vision::{Border, Error, Image};

fn gradients(img: &Image<u8>) -> (Image<i16>, Image<i16>) {
    (
        sobel(img, 1, 0, 3, Border::Reflect101).unwrap(),
        sobel(img, 0, 1, 3, Border::Reflect101).unwrap(),
    )
}

fn accumulate_on(
    ctx: &vehicle_vision::Context,
    gv: &Image<i16>,
    gh: &Image<i16>,
    p: &SymmetryParams,
) -> Image<u32> {
    let mut rec = ctx.recorder();
    let (a, b) = (rec.upload(gv).unwrap(), rec.upload(gh).unwrap());
    let acc = rec.symmetry_accumulate(&a, &b, p).unwrap();
    let rb = rec.readback::<u32>(&acc).unwrap();
    rec.submit().unwrap();
    rb.wait().unwrap()
}

#[test]
fn symmetric_shapes_give_their_axis_and_rows() {
    let mut rng = rng("symmetry::shapes");
    for case in 0..30 {
        let (w, h) = (rng.random_range(120..400), rng.random_range(80..300));
        let mut img = Image::<u8>::filled(w, h, 40).unwrap();
        // A rectangle, or a pedestrian-like silhouette (head, torso, two legs), symmetric about
        // an axis on a pixel or between two.
        let half_w = rng.random_range(8..30i32);
        let odd = rng.random_bool(0.5);
        let axis2 = 2 * rng.random_range(half_w + 5..w as i32 - half_w - 6) + odd as i32; // twice the axis
        let (top, bottom) = (
            rng.random_range(5..h as i32 / 3),
            rng.random_range(2 * h as i32 / 3..h as i32 - 5),
        );
        let pedestrian = case % 2 == 1;
        for y in top..bottom {
            for x in 0..w as i32 {
                let dx2 = (2 * x - axis2).abs(); // twice the distance from the axis
                let t = (y - top) as f64 / (bottom - top) as f64;
                let inside = if pedestrian {
                    (t < 0.15 && dx2 <= half_w)
                        || ((0.15..0.6).contains(&t) && dx2 <= 2 * half_w)
                        || (t >= 0.6 && dx2 <= 2 * half_w && dx2 >= half_w / 2)
                } else {
                    dx2 <= 2 * half_w
                };
                if inside {
                    img.set(x as u32, y as u32, 200);
                }
            }
        }
        let (gv, gh) = gradients(&img);
        let p = SymmetryParams {
            mode: Selection::Vertical,
            kind: EdgeKind::Vertical,
            tv: 100,
            th: 100,
            d_min: 2,
            d_max: (4 * half_w as u32 + 8).min(w),
        };
        for ctx in all_contexts() {
            let (axes, _) = gpu::symmetry_axes(ctx, &gv, &gh, &p, None, 1, 4, 3).unwrap();
            let a = axes
                .first()
                .unwrap_or_else(|| panic!("case {case}: no axis"));
            let truth = axis2 as f64 / 2.0;
            assert!(
                (a.x - truth).abs() <= 0.5,
                "case {case} on {}: axis {} want {truth}",
                ctx.adapter_info(),
                a.x
            );
            assert!(
                a.y_min as i32 <= top + 1 && a.y_max as i32 >= bottom - 2,
                "case {case}: rows {}..{} do not cover {top}..{bottom}",
                a.y_min,
                a.y_max
            );
        }
    }
}

fn random_params(rng: &mut rand_pcg::Pcg64, w: u32) -> SymmetryParams {
    let mode = [
        Selection::Vertical,
        Selection::Horizontal,
        Selection::Vehicle,
        Selection::Mirror,
    ][rng.random_range(0..4)];
    let d_max = rng.random_range(2..=w.max(2)).min(w);
    SymmetryParams {
        mode,
        kind: if rng.random() {
            EdgeKind::Vertical
        } else {
            EdgeKind::Horizontal
        },
        tv: rng.random_range(0..400),
        th: rng.random_range(0..400),
        d_min: rng.random_range(0..d_max),
        d_max,
    }
}

#[test]
fn parity_random_and_real_gradients() {
    let mut rng = rng("symmetry::parity");
    let real = real_images("symmetry::parity");
    let mut done = 0;
    for i in 0..220 {
        let img = if !real.is_empty() && i % 4 == 0 {
            real[rng.random_range(0..real.len())].1.clone()
        } else {
            random_image(&mut rng, 1500, 40_000)
        };
        if img.width() < 2 {
            continue;
        }
        let (gv, gh) = gradients(&img);
        let p = random_params(&mut rng, img.width());
        let want = cpu::symmetry_accumulate(&gv, &gh, &p).unwrap();
        let (s, span) = cpu::histogram(&want, 0..img.height()).unwrap();
        let want_axes = cpu::axes(&s, &span, 1, 3, 20);
        for ctx in gpu_contexts() {
            let who = format!(
                "case {i} {}x{} {p:?} on {}",
                img.width(),
                img.height(),
                ctx.adapter_info()
            );
            assert_same(
                &format!("{who}: accumulator"),
                &accumulate_on(ctx, &gv, &gh, &p),
                &want,
            );
            let (axes, hist) = gpu::symmetry_axes(ctx, &gv, &gh, &p, None, 1, 3, 20).unwrap();
            assert_eq!(hist, s, "{who}: histogram");
            assert_eq!(axes, want_axes, "{who}: axes");
        }
        done += 1;
    }
    assert!(done >= 200);
}

#[test]
fn extremes_and_bad_input() {
    let (w, h) = (120, 30);
    let all = Image::<i16>::filled(w, h, 500).unwrap();
    let none = Image::<i16>::new(w, h).unwrap();
    let p = SymmetryParams {
        mode: Selection::Vertical,
        kind: EdgeKind::Vertical,
        tv: 10,
        th: 10,
        d_min: 0,
        d_max: w,
    };
    for ctx in all_contexts() {
        let who = ctx.adapter_info().to_string();
        // Every pixel selected: axis k gets one vote per pair at distance d < d_max, exactly.
        let acc = accumulate_on(ctx, &all, &none, &p);
        for k in 0..2 * w - 1 {
            let pairs = (1..w)
                .filter(|&d| (k + d) % 2 == 0 && (k + d) / 2 < w && (k as i64 - d as i64) >= 0)
                .count() as u32;
            assert_eq!(acc.get(k, 0), Some(pairs), "{who} k={k}");
        }
        let (axes, _) = gpu::symmetry_axes(ctx, &none, &none, &p, None, 1, 2, 5).unwrap();
        assert!(axes.is_empty(), "{who}");
        for bad in [
            SymmetryParams {
                d_min: 5,
                d_max: 5,
                ..p
            },
            SymmetryParams { d_max: w + 1, ..p },
            SymmetryParams { tv: -3, ..p },
        ] {
            assert!(
                matches!(
                    gpu::symmetry_axes(ctx, &all, &none, &bad, None, 1, 2, 5),
                    Err(Error::InvalidInput { .. })
                ),
                "{who} {bad:?}"
            );
        }
        assert!(
            matches!(
                gpu::symmetry_axes(ctx, &all, &none, &p, Some(5..5), 1, 2, 5),
                Err(Error::InvalidInput { arg: "rows", .. })
            ),
            "{who}"
        );
        let other = Image::<i16>::new(w + 1, h).unwrap();
        assert!(
            gpu::symmetry_axes(ctx, &all, &other, &p, None, 1, 2, 5).is_err(),
            "{who}"
        );
    }
}
