//! Snake family: contours closing on known shapes, GPU vs CPU parity on random and real images
//! with random contours and parameters, frame clamping, and bad input.

mod common;

use common::*;
use rand::Rng;
use vehicle_vision::cpu::snake as cpu;
use vehicle_vision::snake::{self as gpu, Contour, SnakeParams, SnakeWeights};
use vehicle_vision::{Error, Image};

/// Sobel dx, dy and the squared distances to the vertical edges `|dx| > tv`.
fn inputs(img: &Image<u8>, tv: i32) -> (Image<i16>, Image<i16>, Image<u32>) {
    use vehicle_vision::cpu::{distance, filter::sobel};
    let gv = sobel(img, 1, 0, 3, vehicle_vision::Border::Reflect101).unwrap();
    let gh = sobel(img, 0, 1, 3, vehicle_vision::Border::Reflect101).unwrap();
    let e = distance::threshold_abs(&gv, tv).unwrap();
    let d = distance::distance_transform(&e).unwrap();
    (gv, gh, d)
}

fn field_of(img: &Image<u8>, tv: i32) -> Image<u32> {
    let (gv, gh, d) = inputs(img, tv);
    cpu::field(&gv, &gh, &d, tv).unwrap()
}

fn random_contour(rng: &mut impl Rng, w: u32, h: u32) -> Contour {
    let n = rng.random_range(5..=64usize);
    let ax2 = rng.random_range(0..2 * w as i32);
    let hw = rng.random_range(2..(w as i32 / 2).max(3));
    let top = rng.random_range(-5..h as i32 / 2);
    let bottom = top + rng.random_range(4..h as i32 + 4);
    let mut c = Contour::ellipse(n, ax2, hw, top, bottom);
    if rng.random_bool(0.3) {
        // Scattered points, some off the frame (they are clamped into it).
        for p in c.points.iter_mut() {
            *p = (
                rng.random_range(-20..w as i32 + 20),
                rng.random_range(-20..h as i32 + 20),
            );
        }
    }
    c.reach = rng.random_range(0..w as i32);
    c
}

fn random_params(rng: &mut impl Rng) -> SnakeParams {
    let mut w = || rng.random_range(0..=64u32) as f32 / 16.0;
    let weights = SnakeWeights {
        alpha: w(),
        beta: w(),
        theta: w(),
        axis: w(),
        distance: w(),
        gradient: w(),
    };
    SnakeParams {
        weights,
        radius: rng.random_range(1..=2),
        max_iterations: rng.random_range(1..=60),
        min_moved: rng.random_range(0..4),
        floor: rng.random_range(1..20),
    }
}

#[test]
fn parity_on_random_and_real_images() {
    let mut rng = rng("snake::parity");
    let real = real_images("snake::parity");
    for case in 0..40 {
        let img = if !real.is_empty() && case % 3 == 0 {
            let src = &real[rng.random_range(0..real.len())].1;
            // A crop of at most 320x240 keeps llvmpipe quick.
            let (w, h) = (src.width().min(320), src.height().min(240));
            let (x0, y0) = (
                rng.random_range(0..=src.width() - w),
                rng.random_range(0..=src.height() - h),
            );
            Image::from_fn(w, h, |x, y| src.get(x0 + x, y0 + y).unwrap()).unwrap()
        } else {
            random_image(&mut rng, 200, 30_000)
        };
        let tv = rng.random_range(0..300);
        let f = field_of(&img, tv);
        let p = random_params(&mut rng);
        let contours: Vec<Contour> = (0..rng.random_range(0..12))
            .map(|_| random_contour(&mut rng, img.width(), img.height()))
            .collect();
        let mut want = contours.clone();
        let want_s = cpu::evolve(&f, &mut want, &p).unwrap();
        for (c, s) in want.iter().zip(&want_s) {
            assert!(s.iterations >= 1 && s.iterations <= p.max_iterations);
            for &(x, y) in &c.points {
                assert!(x >= 0 && y >= 0 && x < img.width() as i32 && y < img.height() as i32);
            }
        }
        let (gv, gh, d) = inputs(&img, tv);
        for ctx in gpu_contexts() {
            let label = format!("case {case} {}", ctx.backend());
            assert_same(&label, &gpu::field(ctx, &gv, &gh, &d, tv).unwrap(), &f);
            let mut got = contours.clone();
            let got_s = gpu::evolve(ctx, &f, &mut got, &p).unwrap();
            assert_eq!(got_s, want_s, "{label}: statuses");
            assert_eq!(got, want, "{label}: contours ({p:?})");
            let mut again = contours.clone();
            gpu::snakes_on_edges(ctx, &img, tv, &mut again, &p).unwrap();
            assert_eq!(again, want, "{label}: one submission");
        }
    }
}

#[test]
fn the_cpu_reference_is_the_same_for_any_thread_count() {
    let mut rng = rng("snake::threads");
    let img = random_image_of(&mut rng, 160, 120);
    let f = field_of(&img, 60);
    let contours: Vec<Contour> = (0..9).map(|_| random_contour(&mut rng, 160, 120)).collect();
    let p = SnakeParams::default();
    let mut one = contours.clone();
    vehicle_vision::cpu::par::sequential(|| cpu::evolve(&f, &mut one, &p)).unwrap();
    let mut many = contours;
    cpu::evolve(&f, &mut many, &p).unwrap();
    assert_eq!(one, many);
}

#[test]
fn ellipses_close_on_a_silhouette_without_shrinking_onto_the_axis() {
    // A pedestrian-like silhouette (head, torso, legs), 30 px wide, at random places: the
    // snake starts 1.6 times as wide and ends within 3 px of its sides, top and bottom.
    let mut rng = rng("snake::silhouette");
    for case in 0..20 {
        let (w, h) = (200u32, 160u32);
        let cx = rng.random_range(50..150i32);
        let (top, bottom) = (rng.random_range(10..30i32), rng.random_range(120..150i32));
        let img = Image::<u8>::from_fn(w, h, |x, y| {
            let (x, y) = (x as i32, y as i32);
            let t = (y - top) as f64 / (bottom - top) as f64;
            let dx = (x - cx).abs();
            let inside = (top..=bottom).contains(&y)
                && ((t < 0.15 && dx <= 6)
                    || ((0.15..0.55).contains(&t) && dx <= 15)
                    || (t >= 0.55 && (2..=13).contains(&dx)));
            if inside {
                190
            } else {
                50
            }
        })
        .unwrap();
        for ctx in all_contexts() {
            let mut c = vec![Contour::ellipse(40, 2 * cx, 24, top - 6, bottom + 6)];
            gpu::snakes_on_edges(ctx, &img, 100, &mut c, &SnakeParams::default()).unwrap();
            let b = c[0].bbox();
            let want = (cx - 15, top, cx + 15, bottom);
            let err = [b.0 - want.0, b.1 - want.1, b.2 - want.2, b.3 - want.3];
            assert!(
                err.iter().all(|e| e.abs() <= 3),
                "case {case} {}: box {b:?}, silhouette {want:?}",
                ctx.backend()
            );
        }
    }
}

#[test]
fn bad_input_is_refused_and_leaves_the_contours() {
    let img = Image::<u8>::filled(40, 30, 9).unwrap();
    let f = field_of(&img, 10);
    let good = Contour::ellipse(12, 40, 8, 5, 25);
    for ctx in all_contexts() {
        let cases: Vec<(Vec<Contour>, SnakeParams, &str)> = vec![
            (
                vec![good.clone(), Contour::ellipse(4, 40, 8, 5, 25)],
                SnakeParams::default(),
                "contours",
            ),
            (
                vec![Contour::ellipse(65, 40, 8, 5, 25)],
                SnakeParams::default(),
                "contours",
            ),
            (
                vec![good.clone()],
                SnakeParams {
                    weights: SnakeWeights {
                        theta: f32::NAN,
                        ..SnakeParams::default().weights
                    },
                    ..SnakeParams::default()
                },
                "theta",
            ),
            (
                vec![good.clone()],
                SnakeParams {
                    weights: SnakeWeights {
                        axis: -1.0,
                        ..SnakeParams::default().weights
                    },
                    ..SnakeParams::default()
                },
                "axis",
            ),
            (
                vec![good.clone()],
                SnakeParams {
                    radius: 3,
                    ..SnakeParams::default()
                },
                "radius",
            ),
            (
                vec![good.clone()],
                SnakeParams {
                    max_iterations: 0,
                    ..SnakeParams::default()
                },
                "max_iterations",
            ),
            (
                vec![good.clone()],
                SnakeParams {
                    floor: 0,
                    ..SnakeParams::default()
                },
                "floor",
            ),
        ];
        for (mut cs, p, arg) in cases {
            let before = cs.clone();
            match gpu::evolve(ctx, &f, &mut cs, &p) {
                Err(Error::InvalidInput { arg: a, .. }) => assert_eq!(a, arg),
                other => panic!("{arg}: {other:?}"),
            }
            assert_eq!(cs, before, "{arg}: contours changed");
            match gpu::snakes_on_edges(ctx, &img, 10, &mut cs, &p) {
                Err(Error::InvalidInput { arg: a, .. }) => assert_eq!(a, arg),
                other => panic!("{arg}: {other:?}"),
            }
        }
        // No contour: nothing to do.
        assert!(gpu::evolve(ctx, &f, &mut [], &SnakeParams::default())
            .unwrap()
            .is_empty());
        assert!(matches!(
            gpu::snakes_on_edges(ctx, &img, -1, &mut [good.clone()], &SnakeParams::default()),
            Err(Error::InvalidInput { arg: "tv", .. })
        ));
        let other = Image::<u32>::new(41, 30).unwrap();
        let gv = Image::<i16>::new(40, 30).unwrap();
        assert!(gpu::field(ctx, &gv, &gv, &other, 10).is_err());
        // Extreme coordinates: points anywhere are clamped; axes and reaches beyond the
        // bound are refused, never overflowing.
        for v in [i32::MIN, i32::MIN + 1, -(1 << 21), 1 << 21, i32::MAX] {
            let mut c = vec![Contour {
                points: vec![(v, v), (v, 0), (0, v), (-v.saturating_abs(), 3), (7, 7)],
                ..good.clone()
            }];
            gpu::evolve(ctx, &f, &mut c, &SnakeParams::default()).unwrap();
            for field in 0..4 {
                let mut c = good.clone();
                match field {
                    0 => c.axis_x2 = v,
                    1 => (c.axis_top, c.axis_bottom) = (v.min(0), v.max(0)),
                    2 => c.axis_bottom = v.max(c.axis_top),
                    _ => c.reach = v.max(0),
                }
                let bad = [c.axis_x2, c.axis_top, c.axis_bottom, c.reach]
                    .iter()
                    .any(|x| x.unsigned_abs() > gpu::MAX_COORD as u32);
                let before = c.clone();
                let mut cs = vec![c];
                let r = gpu::evolve(ctx, &f, &mut cs, &SnakeParams::default());
                assert_eq!(r.is_err(), bad, "{before:?}");
                if bad {
                    assert_eq!(cs[0], before);
                }
            }
        }
        // Points far off the frame are clamped into it.
        let mut off = vec![Contour {
            points: vec![(-100, -100), (500, -3), (500, 500), (-7, 500), (20, 15)],
            ..good.clone()
        }];
        gpu::evolve(ctx, &f, &mut off, &SnakeParams::default()).unwrap();
        for &(x, y) in &off[0].points {
            assert!((0..40).contains(&x) && (0..30).contains(&y), "{x} {y}");
        }
    }
}
