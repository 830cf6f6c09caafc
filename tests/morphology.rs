//! Morphology: GPU vs CPU parity (random and real images), OpenCV conformance, the PISALA
//! background-compensation behaviour, and bad input.

mod common;

use common::*;
use rand::Rng;
use vehicle_vision::cpu::morphology as cpu;
use vehicle_vision::cpu::synthetic::floor_line_frame;
use vehicle_vision::morphology::{BackgroundParams, Extremum, MorphOp, Shape, StructuringElement};
use vehicle_vision::{Context, Error, Image};

const OPS: [MorphOp; 7] = MorphOp::ALL;

/// One randomly drawn morphology call.
#[derive(Debug, Clone, Copy)]
enum Call {
    Morph(MorphOp, StructuringElement, u32),
    Cross(Extremum, u32),
    Background(BackgroundParams),
    BrightLine(BackgroundParams),
}

impl Call {
    fn random(rng: &mut rand_pcg::Pcg64) -> Call {
        let side = |rng: &mut rand_pcg::Pcg64| match rng.random_range(0..10) {
            0 => rng.random_range(1..=400u32),
            1..=3 => rng.random_range(1..=41u32),
            _ => rng.random_range(1..=9u32),
        };
        match rng.random_range(0..10) {
            0 | 1 => Call::Cross(
                if rng.random() {
                    Extremum::Min
                } else {
                    Extremum::Max
                },
                rng.random_range(0..=20),
            ),
            2 => {
                let p = BackgroundParams {
                    n_small: rng.random_range(0..=3),
                    n_large: rng.random_range(1..=15),
                    repeat: rng.random_range(0..=3),
                };
                if rng.random() {
                    Call::Background(p)
                } else {
                    Call::BrightLine(p)
                }
            }
            _ => {
                let shape = if rng.random() {
                    Shape::Rect
                } else {
                    Shape::Cross
                };
                let se = StructuringElement {
                    shape,
                    width: side(rng),
                    height: side(rng),
                };
                Call::Morph(
                    OPS[rng.random_range(0..OPS.len())],
                    se,
                    rng.random_range(0..=3),
                )
            }
        }
    }

    fn cpu(&self, img: &Image<u8>) -> Image<u8> {
        match *self {
            Call::Morph(op, se, k) => cpu::morphology(img, op, se, k),
            Call::Cross(e, n) => cpu::cross_extremum(img, e, n),
            Call::Background(p) => cpu::background_compensation(img, &p),
            Call::BrightLine(p) => cpu::bright_line_compensation(img, &p),
        }
        .unwrap()
    }

    fn on(&self, ctx: &Context, img: &Image<u8>) -> Image<u8> {
        ctx.run(img, |r, i| match *self {
            Call::Morph(op, se, k) => r.morphology(i, op, se, k),
            Call::Cross(e, n) => r.cross_extremum(i, e, n),
            Call::Background(p) => r.background_compensation(i, &p),
            Call::BrightLine(p) => r.bright_line_compensation(i, &p),
        })
        .unwrap_or_else(|e| panic!("{self:?} on {}: {e}", ctx.adapter_info()))
    }
}

#[test]
fn parity_random_images() {
    let mut rng = rng("morphology::parity_random_images");
    let ctxs = gpu_contexts();
    for i in 0..240 {
        let img = random_image(&mut rng, 2000, 60_000);
        let call = Call::random(&mut rng);
        let want = call.cpu(&img);
        for ctx in ctxs {
            let got = call.on(ctx, &img);
            assert_same(
                &format!(
                    "case {i} {call:?} {}x{} on {}",
                    img.width(),
                    img.height(),
                    ctx.adapter_info()
                ),
                &got,
                &want,
            );
        }
    }
}

#[test]
fn fast_reference_equals_definition_on_random_images() {
    let mut rng = rng("morphology::fast_reference_equals_definition");
    for i in 0..60 {
        let img = random_image(&mut rng, 90, 3000);
        let se = StructuringElement {
            shape: if rng.random() {
                Shape::Rect
            } else {
                Shape::Cross
            },
            width: rng.random_range(1..=25),
            height: rng.random_range(1..=25),
        };
        let k = rng.random_range(0..=3);
        let op = if rng.random() {
            Extremum::Min
        } else {
            Extremum::Max
        };
        assert_same(
            &format!("case {i} {op:?} {se:?} x{k}"),
            &cpu::extremum(&img, op, se, k).unwrap(),
            &cpu::naive_extremum(&img, op, se, k),
        );
    }
}

#[test]
fn parity_real_images() {
    let mut rng = rng("morphology::parity_real_images");
    let images = real_images("morphology::parity_real_images");
    let ctxs = gpu_contexts();
    for (name, img) in images {
        let calls = [
            Call::Background(BackgroundParams::default()),
            Call::random(&mut rng),
        ];
        for call in calls {
            let want = call.cpu(img);
            for ctx in ctxs {
                assert_same(
                    &format!("{name} {call:?} on {}", ctx.adapter_info()),
                    &call.on(ctx, img),
                    &want,
                );
            }
        }
    }
    eprintln!("parity_real_images: {} images", images.len());
}

fn fixture_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/morphology")
}

#[test]
fn opencv_fixtures_match() {
    let dir = fixture_dir();
    let table = std::fs::read_to_string(dir.join("cases.tsv")).unwrap();
    let mut n = 0;
    for line in table
        .lines()
        .filter(|l| !l.starts_with('#') && !l.is_empty())
    {
        let f: Vec<&str> = line.split('\t').collect();
        let [case, input, op, shape, w, h, k, output, index] = f[..] else {
            panic!("bad fixture line {line}");
        };
        let src = Image::<u8>::open(dir.join(input)).unwrap();
        let stack = Image::<u8>::open(dir.join(output)).unwrap();
        let index: u32 = index.parse().unwrap();
        let want = Image::from_fn(src.width(), src.height(), |x, y| {
            stack.get(x, y + index * src.height()).unwrap()
        })
        .unwrap();
        let op = match op {
            "erode" => MorphOp::Erode,
            "dilate" => MorphOp::Dilate,
            "open" => MorphOp::Open,
            "close" => MorphOp::Close,
            "tophat" => MorphOp::TopHat,
            "blackhat" => MorphOp::BlackHat,
            "gradient" => MorphOp::Gradient,
            o => panic!("unknown op {o}"),
        };
        let se = StructuringElement {
            shape: if shape == "rect" {
                Shape::Rect
            } else {
                Shape::Cross
            },
            width: w.parse().unwrap(),
            height: h.parse().unwrap(),
        };
        let call = Call::Morph(op, se, k.parse().unwrap());
        assert_same(
            &format!("{case} (CPU reference vs cv2)"),
            &call.cpu(&src),
            &want,
        );
        for ctx in gpu_contexts() {
            assert_same(
                &format!("{case} ({} vs cv2)", ctx.adapter_info()),
                &call.on(ctx, &src),
                &want,
            );
        }
        n += 1;
    }
    assert!(n >= 100, "only {n} fixture cases");
}

#[test]
fn background_compensation_makes_a_dark_line_bright_on_black() {
    for seed in 0..6 {
        let frame = floor_line_frame(176, 144, seed).unwrap();
        // The inverse polarity too: the negative frame (a bright line on a dark floor) through
        // the bright-line compensation.
        let negative = Image::from_vec(
            176,
            144,
            frame.image.as_slice().iter().map(|&v| 255 - v).collect(),
        )
        .unwrap();
        for ctx in all_contexts() {
            for bright in [false, true] {
                let p = BackgroundParams::default();
                let out = if bright {
                    vehicle_vision::morphology::bright_line_compensation(ctx, &negative, &p)
                } else {
                    vehicle_vision::morphology::background_compensation(ctx, &frame.image, &p)
                }
                .unwrap();
                let (mut on, mut off) = (Vec::new(), Vec::new());
                for y in 0..out.height() {
                    for x in 0..out.width() {
                        let near_line = (x.saturating_sub(2)..=x + 2)
                            .any(|xx| frame.line.get(xx, y) == Some(255));
                        let v = out.get(x, y).unwrap();
                        if frame.line.get(x, y) == Some(255) {
                            on.push(v);
                        } else if !near_line {
                            off.push(v);
                        }
                    }
                }
                on.sort_unstable();
                off.sort_unstable();
                // The line is ~110 grey levels darker than the floor; what is left of the floor is
                // noise and stain gradients. Bounds: line median >= 70, floor p95 <= 20, p99 <= 32.
                let median_on = on[on.len() / 2];
                let p95_off = off[off.len() * 95 / 100];
                let p99_off = off[off.len() * 99 / 100];
                assert!(
                    median_on >= 70,
                    "seed {seed} (bright line: {bright}) on {}: line median {median_on} is not bright",
                    ctx.adapter_info()
                );
                assert!(
                    p95_off <= 20 && p99_off <= 32,
                    "seed {seed} (bright line: {bright}) on {}: background p95 {p95_off} / p99 {p99_off} not near zero",
                    ctx.adapter_info()
                );
            }
        }
    }
}

#[test]
fn one_submission_equals_separate_calls() {
    let img = floor_line_frame(131, 77, 3).unwrap().image;
    let se = StructuringElement::cross(7, 5);
    for ctx in all_contexts() {
        let mut rec = ctx.recorder();
        let a = rec.upload(&img).unwrap();
        let b = rec.erode(&a, se, 2).unwrap();
        let c = rec
            .morphology(&b, MorphOp::Gradient, StructuringElement::rect(9, 3), 1)
            .unwrap();
        let rb_b = rec.readback::<u8>(&b).unwrap();
        let rb_c = rec.readback::<u8>(&c).unwrap();
        rec.submit().unwrap();
        let want_b = cpu::erode(&img, se, 2).unwrap();
        let want_c = cpu::morphology(
            &want_b,
            MorphOp::Gradient,
            StructuringElement::rect(9, 3),
            1,
        )
        .unwrap();
        assert_same("chained erode", &rb_b.wait().unwrap(), &want_b);
        assert_same(
            "chained gradient",
            &pollster::block_on(rb_c.into_future()).unwrap(),
            &want_c,
        );
    }
}

#[test]
fn readback_before_submit_is_an_error() {
    let img = Image::<u8>::filled(9, 9, 7).unwrap();
    for ctx in all_contexts() {
        let mut rec = ctx.recorder();
        let a = rec.upload(&img).unwrap();
        let rb = rec.readback::<u8>(&a).unwrap();
        assert!(matches!(
            rb.wait(),
            Err(Error::InvalidInput {
                arg: "readback",
                ..
            })
        ));
        rec.submit().unwrap();
    }
}

#[test]
fn bad_input_gives_errors_or_defined_results() {
    let se3 = StructuringElement::rect(3, 3);
    for ctx in all_contexts() {
        let who = ctx.adapter_info().to_string();
        // Empty image: a clear error naming the argument.
        let empty = Image::<u8>::new(0, 0).unwrap();
        assert!(
            matches!(
                vehicle_vision::morphology::erode(ctx, &empty, se3, 1),
                Err(Error::InvalidInput { arg: "img", .. })
            ),
            "{who}"
        );
        // An empty side of the structuring element.
        let img = floor_line_frame(33, 17, 1).unwrap().image;
        let before = img.clone();
        for se in [
            StructuringElement::rect(0, 3),
            StructuringElement::cross(3, 0),
        ] {
            assert!(
                matches!(
                    vehicle_vision::morphology::dilate(ctx, &img, se, 1),
                    Err(Error::InvalidInput { .. })
                ),
                "{who}"
            );
        }
        // Iterations 0 and n = 0 are copies.
        assert_eq!(
            vehicle_vision::morphology::erode(ctx, &img, se3, 0).unwrap(),
            img,
            "{who}"
        );
        assert_eq!(
            vehicle_vision::morphology::min_cross(ctx, &img, 0).unwrap(),
            img,
            "{who}"
        );
        // 1x1, width 1, height 1 and an element far larger than the image.
        for (w, h) in [(1, 1), (1, 23), (23, 1), (5, 3)] {
            let small = Image::from_fn(w, h, |x, y| (x * 37 + y * 11) as u8).unwrap();
            for se in [
                StructuringElement::rect(3, 3),
                StructuringElement::cross(3, 3),
                StructuringElement::rect(99, 1001),
                StructuringElement::cross(u32::MAX, 7),
            ] {
                for op in OPS {
                    let got =
                        vehicle_vision::morphology::morphology(ctx, &small, op, se, 2).unwrap();
                    let want = cpu::morphology(&small, op, se, 2).unwrap();
                    assert_same(&format!("{who} {w}x{h} {op:?} {se:?}"), &got, &want);
                }
            }
            let huge = vehicle_vision::morphology::erode(
                ctx,
                &small,
                StructuringElement::rect(999, 999),
                1,
            )
            .unwrap();
            let min = *small.as_slice().iter().min().unwrap();
            assert!(
                huge.as_slice().iter().all(|&v| v == min),
                "{who}: global minimum"
            );
            assert_eq!(
                vehicle_vision::morphology::max_cross(ctx, &small, 1000).unwrap(),
                small,
                "{who}: all neighbours outside"
            );
        }
        // Mismatched sizes.
        let other = Image::<u8>::new(4, 4).unwrap();
        let mut rec = ctx.recorder();
        let a = rec.upload(&img).unwrap();
        let b = rec.upload(&other).unwrap();
        assert!(matches!(
            rec.subtract_saturating(&a, &b),
            Err(Error::InvalidInput { arg: "b", .. })
        ));
        // Images of another format.
        let wide = rec.upload(&Image::<u16>::new(4, 4).unwrap()).unwrap();
        assert!(matches!(
            rec.erode(&wide, se3, 1),
            Err(Error::InvalidInput { arg: "img", .. })
        ));
        rec.submit().unwrap();
        assert_eq!(img, before, "{who}: the input is untouched");
    }
}

#[test]
fn image_over_the_device_limit_is_too_large() {
    for ctx in gpu_contexts() {
        let limit = ctx.max_buffer_bytes();
        // A square image one pixel wider than the buffer limit allows.
        let side = ((limit as f64).sqrt() as u32 + 64).min(vehicle_vision::MAX_SIDE);
        if (side as u64) * (side as u64) <= limit {
            eprintln!(
                "{}: limit {limit} bytes exceeds the largest image; nothing to test",
                ctx.adapter_info()
            );
            continue;
        }
        let img = Image::<u8>::new(side, side).unwrap();
        let err = vehicle_vision::morphology::erode(ctx, &img, StructuringElement::rect(3, 3), 1)
            .unwrap_err();
        assert!(
            matches!(err, Error::TooLarge { limit: l, .. } if l == limit),
            "{}: {err}",
            ctx.adapter_info()
        );
    }
    // Sides over MAX_SIDE are refused before any allocation.
    assert!(matches!(
        Image::<u8>::new(vehicle_vision::MAX_SIDE + 1, 2),
        Err(Error::TooLarge { .. })
    ));
}
