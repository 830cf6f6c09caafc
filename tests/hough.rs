//! Hough family: GPU vs CPU parity (accumulators and lines, standard and probabilistic) on
//! random and real edge maps, planted lines, agreement with cv2.HoughLines, bad input.

mod common;

use common::*;
use rand::Rng;
use std::f64::consts::PI;
use vehicle_vision::cpu::hough as cpu;
use vehicle_vision::hough::{self as gpu, HoughParams, Line, Subset};
use vehicle_vision::{Context, Error, Image};

/// Draws the line x cos t + y sin t = rho (pixels where it crosses), with gaps; returns the
/// pixels drawn.
fn plant(img: &mut Image<u8>, rho: f64, theta: f64, gap_every: u32) -> Vec<(u32, u32)> {
    let (w, h) = img.dimensions();
    let (c, s) = (theta.cos(), theta.sin());
    let mut n = Vec::new();
    let mut k = 0;
    if c.abs() > s.abs() {
        for y in 0..h {
            let x = ((rho - y as f64 * s) / c).round();
            k += 1;
            if x >= 0.0 && (x as u32) < w && (gap_every == 0 || k % gap_every != 0) {
                img.set(x as u32, y, 255);
                n.push((x as u32, y));
            }
        }
    } else {
        for x in 0..w {
            let y = ((rho - x as f64 * c) / s).round();
            k += 1;
            if y >= 0.0 && (y as u32) < h && (gap_every == 0 || k % gap_every != 0) {
                img.set(x, y as u32, 255);
                n.push((x, y as u32));
            }
        }
    }
    n
}

fn random_edges(rng: &mut rand_pcg::Pcg64, max_w: u32, max_area: u32) -> Image<u8> {
    let w = random_side(rng, max_w).max(8);
    let h = random_side(rng, (max_area / w).clamp(8, max_w)).max(8);
    let density = [0.0, 0.001, 0.02, 0.2, 1.0][rng.random_range(0..5)];
    let mut img =
        Image::from_fn(w, h, |_, _| if rng.random_bool(density) { 255 } else { 0 }).unwrap();
    for _ in 0..rng.random_range(0..5) {
        let theta = rng.random_range(0.0..PI);
        let rho = rng.random_range(-(w as f64)..(w + h) as f64);
        plant(&mut img, rho, theta, rng.random_range(0..6));
    }
    img
}

fn random_params(rng: &mut rand_pcg::Pcg64) -> HoughParams {
    let theta_min = if rng.random() {
        0.0
    } else {
        rng.random_range(0.0..1.5)
    };
    HoughParams {
        rho_step: [0.5, 1.0, 1.5, 2.0][rng.random_range(0..4)],
        theta_step: rng.random_range(0.2..2.0f64).to_radians(),
        theta_min,
        theta_max: theta_min + rng.random_range(0.3..PI),
        threshold: rng.random_range(0..60),
        max_lines: rng.random_range(1..300),
        nms_radius: rng.random_range(0..4),
    }
}

fn check(
    label: &str,
    edges: &Image<u8>,
    p: &HoughParams,
    subset: Option<&Subset>,
    ctxs: &[Context],
) {
    let (want_lines, want_acc) = cpu::hough_lines(edges, p, subset).unwrap();
    for ctx in ctxs {
        let who = format!("{label} {p:?} {subset:?} on {}", ctx.adapter_info());
        let (lines, acc) = gpu::hough_lines(ctx, edges, p, subset).unwrap();
        assert_same(&format!("{who}: accumulator"), &acc, &want_acc);
        assert_eq!(lines, want_lines, "{who}: lines");
    }
}

#[test]
fn parity_random_edge_maps() {
    let mut rng = rng("hough::parity_random");
    for i in 0..200 {
        let edges = random_edges(&mut rng, 1200, 40_000);
        let p = random_params(&mut rng);
        let subset = rng.random_bool(0.4).then(|| Subset {
            seed: rng.random(),
            fraction: rng.random_range(0.05..1.0),
        });
        check(
            &format!("case {i} {}x{}", edges.width(), edges.height()),
            &edges,
            &p,
            subset.as_ref(),
            gpu_contexts(),
        );
    }
}

#[test]
fn parity_real_canny_edges() {
    let mut rng = rng("hough::parity_real");
    for (name, img) in real_images("hough::parity_real").iter().step_by(3) {
        let edges = vehicle_vision::cpu::canny::canny(img, 50.0, 150.0, false).unwrap();
        let p = HoughParams {
            threshold: 40,
            ..Default::default()
        };
        let subset = rng.random_bool(0.5).then(|| Subset {
            seed: rng.random(),
            fraction: 0.3,
        });
        check(name, &edges, &p, subset.as_ref(), gpu_contexts());
    }
}

#[test]
fn planted_lines_are_found_within_one_bin() {
    let mut rng = rng("hough::planted");
    let mut found = 0;
    let mut planted = 0;
    for case in 0..40 {
        let (w, h) = (rng.random_range(200..700), rng.random_range(150..500));
        let mut img =
            Image::from_fn(w, h, |_, _| if rng.random_bool(0.003) { 255 } else { 0 }).unwrap();
        let mut truth = Vec::new();
        let mut centres = Vec::new();
        for _ in 0..rng.random_range(1..4) {
            // Lines through the image, at least 10 degrees apart from each other.
            let theta = rng.random_range(0.0..PI);
            if truth
                .iter()
                .any(|&(_, t): &(f64, f64)| (t - theta).abs() < 0.2 || (t - theta).abs() > PI - 0.2)
            {
                continue;
            }
            let (cx, cy) = (
                rng.random_range(0.3..0.7) * w as f64,
                rng.random_range(0.3..0.7) * h as f64,
            );
            let rho = cx * theta.cos() + cy * theta.sin();
            let drawn = plant(&mut img, rho, theta, rng.random_range(0..8));
            if drawn.len() >= 150 {
                truth.push((rho, theta));
                centres.push(drawn);
            }
        }
        let p = HoughParams {
            threshold: 40,
            max_lines: 10,
            nms_radius: 3,
            ..Default::default()
        };
        for ctx in all_contexts() {
            let (lines, _) = gpu::hough_lines(ctx, &img, &p, None).unwrap();
            // Within one bin: the found angle is at most one bin from the planted one, and the
            // found rho lies, within one rho bin, among the rhos of the planted pixels seen at
            // the found angle (a line between angle bins spreads its votes over that span).
            for (&(rho, theta), drawn) in truth.iter().zip(&centres) {
                let hit = lines.iter().take(truth.len() + 2).any(|l: &Line| {
                    let dt = (l.theta - theta).abs();
                    if dt > p.theta_step * 1.01 && (PI - dt).abs() > p.theta_step * 1.01 {
                        return false;
                    }
                    let rhos = drawn
                        .iter()
                        .map(|&(x, y)| x as f64 * l.theta.cos() + y as f64 * l.theta.sin());
                    let (lo, hi) =
                        rhos.fold((f64::MAX, f64::MIN), |(a, b), r| (a.min(r), b.max(r)));
                    l.rho >= lo - 1.01 * p.rho_step && l.rho <= hi + 1.01 * p.rho_step
                });
                assert!(
                    hit,
                    "case {case} on {}: planted ({rho:.1}, {theta:.3}) not found in {lines:?}",
                    ctx.adapter_info()
                );
                found += hit as u32;
                planted += 1;
            }
        }
    }
    eprintln!("planted lines found within one bin: {found}/{planted}");
}

#[test]
fn agreement_with_opencv_houghlines() {
    let Some(dir) = require_data("hough::opencv") else {
        return;
    };
    let table = std::fs::read_to_string(fixture_dir("hough").join("lines.tsv")).unwrap();
    let mut by_image: std::collections::BTreeMap<String, Vec<(f64, f64, u32)>> = Default::default();
    for l in table
        .lines()
        .filter(|l| !l.starts_with('#') && !l.is_empty())
    {
        let f: Vec<&str> = l.split('\t').collect();
        by_image.entry(f[0].to_string()).or_default().push((
            f[2].parse().unwrap(),
            f[3].parse().unwrap(),
            f[4].parse().unwrap(),
        ));
    }
    let (mut matched, mut total) = (0, 0);
    for (rel, cv_lines) in &by_image {
        let rgb = Image::<[u8; 3]>::open_rgb(dir.join(rel)).unwrap();
        let gray = vehicle_vision::cpu::color::to_gray(&rgb).unwrap();
        let edges = vehicle_vision::cpu::canny::canny(&gray, 50.0, 150.0, false).unwrap();
        let p = HoughParams {
            threshold: 60,
            max_lines: 40,
            ..Default::default()
        };
        let (ours, _) = cpu::hough_lines(&edges, &p, None).unwrap();
        let step = PI / 180.0;
        let m = cv_lines
            .iter()
            .filter(|(rho, theta, _)| {
                ours.iter()
                    .any(|l| (l.rho - rho).abs() <= 1.01 && (l.theta - theta).abs() <= 1.01 * step)
            })
            .count();
        eprintln!(
            "{rel}: {m}/{} of OpenCV's strongest lines found within one bin",
            cv_lines.len()
        );
        matched += m;
        total += cv_lines.len();
    }
    eprintln!("agreement with cv2.HoughLines: {matched}/{total}");
    assert!(
        matched * 100 >= total * 85,
        "only {matched}/{total} of OpenCV's lines found"
    );
}

#[test]
fn bad_input() {
    let edges = Image::from_fn(50, 40, |x, y| if x == y { 255 } else { 0 }).unwrap();
    let base = HoughParams {
        threshold: 5,
        ..Default::default()
    };
    for ctx in all_contexts() {
        let who = ctx.adapter_info().to_string();
        for (p, arg) in [
            (
                HoughParams {
                    theta_step: 0.0,
                    ..base
                },
                "theta_step",
            ),
            (
                HoughParams {
                    theta_step: f64::NAN,
                    ..base
                },
                "theta_step",
            ),
            (
                HoughParams {
                    theta_max: base.theta_min,
                    ..base
                },
                "theta_max",
            ),
            (
                HoughParams {
                    theta_min: 2.0,
                    theta_max: 1.0,
                    ..base
                },
                "theta_max",
            ),
            (
                HoughParams {
                    rho_step: 0.0,
                    ..base
                },
                "rho_step",
            ),
            (
                HoughParams {
                    rho_step: -1.0,
                    ..base
                },
                "rho_step",
            ),
        ] {
            let r = gpu::hough_lines(ctx, &edges, &p, None);
            assert!(
                matches!(r, Err(Error::InvalidInput { arg: a, .. }) if a == arg),
                "{who} {p:?}: {r:?}"
            );
        }
        // A corridor of 10^8 px held a CPU for minutes (robustness, in CI): refused.
        let wide = SegmentParams {
            corridor: 100_000_000,
            ..SegmentParams::new(base, 10, 2)
        };
        let r = gpu::hough_segments(ctx, &edges, &wide, None);
        assert!(
            matches!(
                r,
                Err(Error::InvalidInput {
                    arg: "corridor",
                    ..
                })
            ),
            "{who}: {r:?}"
        );
        let huge = HoughParams {
            theta_step: 1e-6,
            ..base
        };
        assert!(
            matches!(gpu::hough_lines(ctx, &edges, &huge, None), Err(Error::TooLarge { limit, .. }) if limit == cpu::MAX_ACCUMULATOR),
            "{who}"
        );
        // More angle bins than an image has rows, in an accumulator of few cells (a 1x1
        // image): the CPU's accumulator image refused them and a GPU's buffer did not (found
        // by a 100,000-case generated run).
        let tall = HoughParams {
            theta_min: 0.0,
            theta_max: 1.5,
            theta_step: 1.4775417610599093e-5,
            ..base
        };
        let dot = Image::from_fn(1, 1, |_, _| 255u8).unwrap();
        let tall_err = |r: &vehicle_vision::Result<()>| matches!(r, Err(Error::TooLarge { what, size: 101_520, limit: 32_768 }) if what.contains("angle bins"));
        let r = gpu::hough_lines(ctx, &dot, &tall, None).map(|_| ());
        assert!(tall_err(&r), "{who}: {r:?}");
        let r = gpu::hough_segments(ctx, &dot, &SegmentParams::new(tall, 0, 0), None).map(|_| ());
        assert!(tall_err(&r), "{who}: {r:?}");
        assert!(
            matches!(
                gpu::hough_lines(
                    ctx,
                    &edges,
                    &base,
                    Some(&Subset {
                        seed: 1,
                        fraction: 1.5
                    })
                ),
                Err(Error::InvalidInput {
                    arg: "fraction",
                    ..
                })
            ),
            "{who}"
        );
        // No edges: nothing found; every pixel an edge: bounded and equal to the reference.
        let none = Image::<u8>::new(64, 64).unwrap();
        let (lines, acc) = gpu::hough_lines(ctx, &none, &base, None).unwrap();
        assert!(
            lines.is_empty() && acc.as_slice().iter().all(|&v| v == 0),
            "{who}"
        );
        let all = Image::<u8>::filled(300, 200, 255).unwrap();
        let (lines, _) = gpu::hough_lines(
            ctx,
            &all,
            &HoughParams {
                threshold: 1,
                ..base
            },
            None,
        )
        .unwrap();
        assert_eq!(
            lines,
            cpu::hough_lines(
                &all,
                &HoughParams {
                    threshold: 1,
                    ..base
                },
                None
            )
            .unwrap()
            .0,
            "{who}"
        );
    }
}

use vehicle_vision::hough::{Segment, SegmentParams};

#[test]
fn edges_already_on_the_device_give_the_same_lines_and_segments() {
    // Canny on the device, then Hough on its output with no readback in between.
    let sp = SegmentParams::new(
        HoughParams {
            threshold: 40,
            ..Default::default()
        },
        20,
        4,
    );
    for (name, img) in real_images("hough::on_device").iter().step_by(9) {
        let edges = vehicle_vision::cpu::canny::canny(img, 50.0, 150.0, false).unwrap();
        let (want_lines, want_acc) = cpu::hough_lines(&edges, &sp.hough, None).unwrap();
        let want_segs = cpu::hough_segments(&edges, &sp, None).unwrap();
        for ctx in all_contexts() {
            let who = format!("{name} on {}", ctx.adapter_info());
            let mut rec = ctx.recorder();
            let i = rec.upload(img).unwrap();
            let e = rec.canny(&i, 50.0, 150.0, false).unwrap();
            rec.submit().unwrap();
            let (lines, acc) = gpu::hough_lines_on(ctx, &e, &sp.hough, None).unwrap();
            assert_eq!(lines, want_lines, "{who}: lines");
            assert_same(&who, &ctx.download::<u32>(&acc).unwrap(), &want_acc);
            let segs = gpu::hough_segments_on(ctx, &e, &sp, None).unwrap();
            assert_eq!(segs, want_segs, "{who}: segments");
            // Canny, Hough lines and segments recorded into one submission.
            let mut rec = ctx.recorder();
            let i = rec.upload(img).unwrap();
            let e = rec.canny(&i, 50.0, 150.0, false).unwrap();
            let lines = rec.hough_lines(&e, &sp.hough, None).unwrap();
            let acc = rec.readback::<u32>(lines.accumulator()).unwrap();
            let segs = rec.hough_segments(&e, &sp, None).unwrap();
            rec.submit().unwrap();
            assert_eq!(lines.wait().unwrap(), want_lines, "{who}: recorded lines");
            assert_same(&who, &acc.wait().unwrap(), &want_acc);
            assert_eq!(segs.wait().unwrap(), want_segs, "{who}: recorded segments");
        }
    }
    // An edge map of another backend or format is refused.
    if let Some(g) = gpu_contexts().first() {
        let img = Image::<u8>::filled(8, 8, 0).unwrap();
        let cpu_ctx = Context::cpu();
        let mut rec = cpu_ctx.recorder();
        let on_cpu = rec.upload(&img).unwrap();
        let wide = rec.upload(&Image::<u16>::filled(8, 8, 0).unwrap()).unwrap();
        rec.submit().unwrap();
        assert!(gpu::hough_lines_on(g, &on_cpu, &sp.hough, None).is_err());
        assert!(gpu::hough_segments_on(g, &on_cpu, &sp, None).is_err());
        assert!(gpu::hough_lines_on(&cpu_ctx, &wide, &sp.hough, None).is_err());
    }
}

/// A dense random edge map whose lists overflow their first guesses: more peaks than the
/// first peak list holds, or (on a small accumulator) more segments than the first walk of
/// every peak holds. The second submissions must give exactly the CPU's result.
#[test]
fn overflowing_peak_and_segment_lists_fall_back_exactly() {
    let mut rng = rng("hough::overflow");
    let edges = Image::from_fn(
        100,
        100,
        |_, _| if rng.random_bool(0.5) { 255u8 } else { 0 },
    )
    .unwrap();
    let many_peaks = HoughParams {
        threshold: 1,
        nms_radius: 0,
        theta_step: 0.5f64.to_radians(),
        max_lines: 25,
        ..Default::default()
    };
    let few_cells = HoughParams {
        rho_step: 2.0,
        theta_step: 2f64.to_radians(),
        ..many_peaks
    };
    for (what, hp) in [("peaks", many_peaks), ("segments", few_cells)] {
        // No corridor and no gap: a random map gives a segment every few steps.
        let sp = SegmentParams {
            corridor: 0,
            ..SegmentParams::new(hp, 0, 0)
        };
        let (want_lines, _) = cpu::hough_lines(&edges, &hp, None).unwrap();
        let want = cpu::hough_segments(&edges, &sp, None).unwrap();
        assert_eq!(want_lines.len(), 25, "{what}");
        for ctx in gpu_contexts() {
            let who = format!("{what} overflow on {}", ctx.adapter_info());
            let (lines, _) = gpu::hough_lines(ctx, &edges, &hp, None).unwrap();
            assert_eq!(lines, want_lines, "{who}");
            assert_eq!(
                gpu::hough_segments(ctx, &edges, &sp, None).unwrap(),
                want,
                "{who}"
            );
        }
    }
}

#[test]
fn parity_segments() {
    let mut rng = rng("hough::parity_segments");
    for i in 0..60 {
        let edges = random_edges(&mut rng, 900, 40_000);
        let hp = HoughParams {
            max_lines: rng.random_range(1..40),
            ..random_params(&mut rng)
        };
        let sp = SegmentParams {
            corridor: rng.random_range(0..4),
            ..SegmentParams::new(hp, rng.random_range(0..60), rng.random_range(0..10))
        };
        let subset = rng.random_bool(0.3).then(|| Subset {
            seed: rng.random(),
            fraction: 0.5,
        });
        let want = cpu::hough_segments(&edges, &sp, subset.as_ref()).unwrap();
        for ctx in gpu_contexts() {
            let got = gpu::hough_segments(ctx, &edges, &sp, subset.as_ref()).unwrap();
            assert_eq!(
                got,
                want,
                "case {i} {}x{} {sp:?} on {}",
                edges.width(),
                edges.height(),
                ctx.adapter_info()
            );
        }
    }
}

#[test]
fn planted_segments_are_found_with_their_ends() {
    let mut rng = rng("hough::planted_segments");
    let mut worst = 0f64;
    for case in 0..40 {
        let (w, h) = (rng.random_range(200..600), rng.random_range(200..500));
        let mut img =
            Image::from_fn(w, h, |_, _| if rng.random_bool(0.002) { 255 } else { 0 }).unwrap();
        // One segment between two random points far apart, drawn one pixel per step of its
        // major axis, with single-pixel gaps.
        let (x1, y1) = (
            rng.random_range(10..w as i32 - 10),
            rng.random_range(10..h as i32 - 10),
        );
        let (x2, y2) = (
            rng.random_range(10..w as i32 - 10),
            rng.random_range(10..h as i32 - 10),
        );
        let (dx, dy) = (x2 - x1, y2 - y1);
        // The walk follows the peak's quantised line (1° and 1 px bins) within a corridor of
        // ±2 px: over a segment of length L the bin's line can sit up to about
        // L/2 tan(0.5°) + 0.5 px off the true one at the ends, so the ends are guaranteed
        // only while that stays under 2 px, i.e. up to 300 px.
        if dx * dx + dy * dy < 150 * 150 || dx * dx + dy * dy > 300 * 300 {
            continue;
        }
        // Noise stays 6 px away from the segment's line, so no stray pixel extends its ends.
        let len = ((dx * dx + dy * dy) as f64).sqrt();
        for y in 0..h {
            for x in 0..w {
                let dist =
                    ((x as f64 - x1 as f64) * dy as f64 - (y as f64 - y1 as f64) * dx as f64).abs()
                        / len;
                if dist < 6.0 {
                    img.set(x, y, 0);
                }
            }
        }
        let steps = dx.abs().max(dy.abs());
        for k in 0..=steps {
            if k % 7 == 3 {
                continue;
            }
            let x = x1 as f64 + dx as f64 * k as f64 / steps as f64;
            let y = y1 as f64 + dy as f64 * k as f64 / steps as f64;
            img.set(x.round() as u32, y.round() as u32, 255);
        }
        // A line's votes spread over two or three 1 px rho bins (the pixels round to the grid
        // and the angle is quantised), so a 150 px diagonal of ~90 pixels can peak under 50
        // (seen: 49): the threshold sits at a third of the fewest pixels a segment has here.
        let hp = HoughParams {
            threshold: 30,
            max_lines: 3,
            nms_radius: 3,
            ..Default::default()
        };
        let sp = SegmentParams::new(hp, 100, 4);
        for ctx in all_contexts() {
            let segs = gpu::hough_segments(ctx, &img, &sp, None).unwrap();
            let d = |s: &Segment| {
                let e = |ax: u32, ay: u32, bx: i32, by: i32| {
                    ((ax as f64 - bx as f64).powi(2) + (ay as f64 - by as f64).powi(2)).sqrt()
                };
                e(s.x1, s.y1, x1, y1)
                    .max(e(s.x2, s.y2, x2, y2))
                    .min(e(s.x1, s.y1, x2, y2).max(e(s.x2, s.y2, x1, y1)))
            };
            let best = segs.iter().map(d).fold(f64::MAX, f64::min);
            assert!(best <= 2.0, "case {case} on {}: segment ({x1},{y1})-({x2},{y2}) best match {best:.1} px in {segs:?}", ctx.adapter_info());
            worst = worst.max(best);
        }
    }
    eprintln!("planted segments: worst endpoint error {worst:.2} px");
}
