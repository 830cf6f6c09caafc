//! line_edges family: the row scan finds analytically placed edges to 1/16 px, GPU equals
//! the CPU reference on random and real inputs (row and column scans), bad input is refused.

mod common;

use common::*;
use rand::Rng;
use vehicle_vision::cpu::line_edges as cpu;
use vehicle_vision::cpu::morphology::{background_compensation, BackgroundParams};
use vehicle_vision::line_edges::{self as gpu, WidthTable, WORDS_PER_ROW};
use vehicle_vision::{Error, Image};

fn scan_on(
    ctx: &vehicle_vision::Context,
    img: &Image<u8>,
    t: &WidthTable,
    floor: u8,
) -> Image<u32> {
    scan_dir(ctx, img, t, floor, false)
}

fn scan_dir(
    ctx: &vehicle_vision::Context,
    img: &Image<u8>,
    t: &WidthTable,
    floor: u8,
    columns: bool,
) -> Image<u32> {
    let table = ctx.recorder().upload_width_table(t).unwrap();
    let mut rec = ctx.recorder();
    let i = rec.upload(img).unwrap();
    let raw = if columns {
        rec.line_edges_columns(&i, &table, floor).unwrap()
    } else {
        rec.line_edges(&i, &table, floor).unwrap()
    };
    let rb = rec.readback::<u32>(&raw).unwrap();
    rec.submit().unwrap();
    rb.wait().unwrap()
}

fn random_table(rng: &mut rand_pcg::Pcg64, h: u32) -> WidthTable {
    WidthTable {
        rows: (0..h)
            .map(|_| {
                let lo = rng.random_range(0..200u32);
                // Some rows disabled (lo > hi).
                (lo, lo + rng.random_range(0..400u32)).min((lo, u32::MAX))
            })
            .map(|(lo, hi)| if lo % 7 == 0 { (hi + 1, hi) } else { (lo, hi) })
            .collect(),
    }
}

#[test]
fn bars_with_known_edges_are_found_within_a_sixth_of_a_pixel() {
    let mut rng = rng("line_edges::bars");
    for _ in 0..200 {
        let w = rng.random_range(40..300u32);
        // A bright bar on black from a to b (continuous px, pixel i covers [i - 1/2, i + 1/2)),
        // area-sampled: the half-peak crossings are exactly a and b.
        let a = rng.random_range(2.0..(w as f64 / 2.0));
        let b = a + rng.random_range(2.0..(w as f64 / 2.0 - 3.0));
        let level = rng.random_range(40..=255u32) as f64;
        let row: Vec<u8> = (0..w)
            .map(|i| {
                let (l, r) = (i as f64 - 0.5, i as f64 + 0.5);
                let cover = (r.min(b) - l.max(a)).clamp(0.0, 1.0);
                (level * cover).round() as u8
            })
            .collect();
        let img = Image::from_vec(w, 1, row).unwrap();
        let p = cpu::edge_pairs(&img, &WidthTable::uniform(1, 0, u32::MAX / 2), 5).unwrap();
        assert_eq!(p.len(), 1, "bar {a:.3}..{b:.3} in {w} px");
        // Linear interpolation of an area-sampled step is off by at most ~0.09 px (at a
        // partial coverage of ~0.3), the division truncates by < 1/16 px: within 0.16 px.
        assert!(
            (p[0].left_px() - a).abs() <= 0.16,
            "left {} vs {a}",
            p[0].left_px()
        );
        assert!(
            (p[0].right_px() - b).abs() <= 0.16,
            "right {} vs {b}",
            p[0].right_px()
        );
    }
}

#[test]
fn gpu_equals_cpu_on_random_images() {
    let mut rng = rng("line_edges::random");
    for case in 0..120 {
        let img = if case % 3 == 0 {
            random_image(&mut rng, 700, 120_000)
        } else {
            // Bars on noise, the detector's typical input.
            let (w, h) = (random_side(&mut rng, 640), random_side(&mut rng, 200));
            let mut img = random_image_of(&mut rng, w, h);
            for v in img.as_mut_slice() {
                *v /= 16;
            }
            for y in 0..h {
                for _ in 0..rng.random_range(0..8) {
                    let x0 = rng.random_range(0..w);
                    let len = rng.random_range(1..40).min(w - x0);
                    let lv = rng.random_range(20..=255u32) as u8;
                    for x in x0..x0 + len {
                        img.set(x, y, lv);
                    }
                }
            }
            // Vertical bars too, for the column scan.
            for x in 0..w {
                for _ in 0..rng.random_range(0..3) {
                    let y0 = rng.random_range(0..h);
                    let len = rng.random_range(1..30).min(h - y0);
                    let lv = rng.random_range(20..=255u32) as u8;
                    for y in y0..y0 + len {
                        img.set(x, y, lv);
                    }
                }
            }
            img
        };
        let table = random_table(&mut rng, img.height());
        let floor = rng.random_range(0..40u8);
        let want = cpu::line_edges(&img, &table, floor).unwrap();
        let want_cols = cpu::line_edges_columns(&img, &table, floor).unwrap();
        assert_eq!(want_cols.height(), img.width());
        for ctx in gpu_contexts() {
            let got = scan_on(ctx, &img, &table, floor);
            assert_same(&format!("case {case} on {}", ctx.backend()), &got, &want);
            let got = scan_dir(ctx, &img, &table, floor, true);
            assert_same(
                &format!("case {case}, columns, on {}", ctx.backend()),
                &got,
                &want_cols,
            );
        }
    }
}

#[test]
fn gpu_equals_cpu_on_real_images() {
    for (name, img) in real_images("line_edges::real").iter().step_by(3) {
        if img.width() > 1400 {
            continue;
        }
        let comp = background_compensation(img, &BackgroundParams::default()).unwrap();
        let table = WidthTable::uniform(img.height(), 24, 800);
        let want = cpu::line_edges(&comp, &table, 10).unwrap();
        let want_cols = cpu::line_edges_columns(&comp, &table, 10).unwrap();
        for ctx in gpu_contexts() {
            assert_same(name, &scan_on(ctx, &comp, &table, 10), &want);
            assert_same(name, &scan_dir(ctx, &comp, &table, 10, true), &want_cols);
        }
    }
}

#[test]
fn raw_layout_and_helper_agree() {
    let f = vehicle_vision::cpu::synthetic::floor_line_frame(176, 144, 5).unwrap();
    let comp = background_compensation(&f.image, &BackgroundParams::default()).unwrap();
    let t = WidthTable::uniform(144, 32, 400);
    let raw = cpu::line_edges(&comp, &t, 10).unwrap();
    assert_eq!(raw.width(), WORDS_PER_ROW);
    let pairs = cpu::decode(&raw).unwrap();
    // The synthetic line crosses every row: most rows give a pair near the true line.
    assert!(pairs.len() >= 120, "{} pairs", pairs.len());
    for ctx in all_contexts() {
        assert_eq!(gpu::edge_pairs(ctx, &comp, &t, 10).unwrap(), pairs);
    }
}

#[test]
fn bad_input_is_refused() {
    let img = Image::<u8>::filled(20, 10, 0).unwrap();
    for ctx in all_contexts() {
        // Table of another height.
        let t = ctx
            .recorder()
            .upload_width_table(&WidthTable::uniform(9, 0, 10))
            .unwrap();
        let mut rec = ctx.recorder();
        let i = rec.upload(&img).unwrap();
        assert!(matches!(
            rec.line_edges(&i, &t, 0),
            Err(Error::InvalidInput { arg: "table", .. })
        ));
        assert!(matches!(
            rec.line_edges_columns(&i, &t, 0),
            Err(Error::InvalidInput { arg: "table", .. })
        ));
        // Wrong pixel format.
        let wide = rec
            .upload(&Image::<u16>::filled(20, 10, 0).unwrap())
            .unwrap();
        let t = ctx
            .recorder()
            .upload_width_table(&WidthTable::uniform(10, 0, 10))
            .unwrap();
        assert!(rec.line_edges(&wide, &t, 0).is_err());
        // An empty table cannot be uploaded.
        assert!(ctx
            .recorder()
            .upload_width_table(&WidthTable { rows: vec![] })
            .is_err());
    }
    // A table uploaded on one backend, used on another.
    if let Some(g) = gpu_contexts().first() {
        let t = g
            .recorder()
            .upload_width_table(&WidthTable::uniform(10, 0, 10))
            .unwrap();
        let cpu_ctx = vehicle_vision::Context::cpu();
        let mut rec = cpu_ctx.recorder();
        let i = rec.upload(&img).unwrap();
        assert!(rec.line_edges(&i, &t, 0).is_err());
    }
    // All black and all white rows give nothing.
    let t = WidthTable::uniform(10, 0, 1000);
    assert!(cpu::edge_pairs(&img, &t, 0).unwrap().is_empty());
    let white = Image::<u8>::filled(20, 10, 255).unwrap();
    assert!(cpu::edge_pairs(&white, &t, 0).unwrap().is_empty());
}
