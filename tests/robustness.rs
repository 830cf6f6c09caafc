//! Generated input for every kernel family's public functions (proptest): sizes from 0 to 2000
//! a side (odd and prime widths frequent), every parameter over its whole type range (zero,
//! negative, huge, NaN, infinities) and pixels of several textures. The property, on every
//! backend: the call returns `Ok` or a typed [`Error`] (never a panic, never
//! [`Error::Shader`] or a lost device), leaves its inputs as they were, and where the CPU
//! reference succeeds every GPU backend gives the same result (or says the input exceeds its
//! device with [`Error::TooLarge`] / [`Error::OutOfMemory`]).
//!
//! `VV_ROBUST_SHOW=1` prints each pipeline case's CPU outcome (to see how many reach the
//! detector rather than a parameter check).
//!
//! Each property runs `PROPTEST_CASES` cases (default: a CI-sized handful, see `cases`); the
//! long runs of the note set `PROPTEST_CASES=100000` and pick a family by test name. An image
//! side is drawn from 0..=2000; the other side is cut so that one image holds at most
//! `MAX_PIXELS` pixels, which keeps a case on lavapipe to milliseconds (a 2000-px side then
//! comes as a strip, e.g. 2000x32).

mod common;

use proptest::prelude::*;
use proptest::test_runner::{Config, TestCaseError};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use std::sync::OnceLock;
use vehicle_vision::{Context, Error, Image, Pixel};

/// Pixels an image of a case holds at most (the longer side is kept, the other cut).
const MAX_PIXELS: u32 = 48 * 1024;

/// The configuration of a property: `PROPTEST_CASES` cases when set, else `default`; no
/// regression files (a failure prints its minimal input and the test name replays it).
fn config(default: u32) -> Config {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default);
    Config {
        cases,
        failure_persistence: None,
        max_shrink_iters: 256,
        ..Config::default()
    }
}

fn cpu() -> &'static Context {
    static CPU: OnceLock<Context> = OnceLock::new();
    CPU.get_or_init(Context::cpu)
}

/// An image side: small (0..=9), moderate, up to 2000, or a listed odd/prime/awkward one.
fn side() -> impl Strategy<Value = u32> {
    prop_oneof![
        3 => 0u32..=9,
        4 => 10u32..=130,
        1 => 131u32..=2000,
        2 => prop::sample::select(vec![1u32, 2, 3, 5, 7, 13, 31, 61, 127, 251, 509, 1021, 1999, 2000]),
    ]
}

/// `(width, height)` with at most [`MAX_PIXELS`] pixels.
fn dims() -> impl Strategy<Value = (u32, u32)> {
    (side(), side(), any::<bool>()).prop_map(|(a, b, keep_a)| {
        let (w, h) = if keep_a { (a, b) } else { (b, a) };
        if w as u64 * h as u64 > MAX_PIXELS as u64 {
            if keep_a {
                (w, (MAX_PIXELS / w).max(1))
            } else {
                ((MAX_PIXELS / h).max(1), h)
            }
        } else {
            (w, h)
        }
    })
}

/// How pixels are drawn: noise, a constant, sparse spikes (edge maps), bars and blocks.
#[derive(Debug, Clone, Copy)]
enum Texture {
    Noise,
    Constant(u8),
    Sparse(u8),
    Bars,
}

fn texture() -> impl Strategy<Value = Texture> {
    prop_oneof![
        Just(Texture::Noise),
        any::<u8>().prop_map(Texture::Constant),
        (1u8..40).prop_map(Texture::Sparse),
        Just(Texture::Bars),
    ]
}

fn gray(w: u32, h: u32, t: Texture, seed: u64) -> Image<u8> {
    let mut r = Pcg64::seed_from_u64(seed);
    let (p, q) = (r.random_range(2..40u32), r.random_range(2..40u32));
    Image::from_fn(w, h, |x, y| match t {
        Texture::Noise => r.random(),
        Texture::Constant(v) => v,
        Texture::Sparse(pct) => {
            if r.random_range(0..100u8) < pct {
                255
            } else {
                0
            }
        }
        Texture::Bars => {
            let v = if (x / p + y / q) % 2 == 0 { 200 } else { 40 };
            v + r.random_range(0..16u8)
        }
    })
    .expect("a generated size is within MAX_SIDE")
}

fn rgb(w: u32, h: u32, t: Texture, seed: u64) -> Image<[u8; 3]> {
    let (a, b, c) = (
        gray(w, h, t, seed),
        gray(w, h, t, seed ^ 0x9e37),
        gray(w, h, t, seed ^ 0x79b9),
    );
    Image::from_fn(w, h, |x, y| {
        let i = (y * w + x) as usize;
        [a.as_slice()[i], b.as_slice()[i], c.as_slice()[i]]
    })
    .expect("a generated size is within MAX_SIDE")
}

fn gradient(w: u32, h: u32, seed: u64) -> Image<i16> {
    let mut r = Pcg64::seed_from_u64(seed);
    Image::from_fn(w, h, |_, _| match r.random_range(0..4u8) {
        0 => 0,
        1 => r.random_range(-300..300),
        _ => r.random(),
    })
    .expect("a generated size is within MAX_SIDE")
}

/// A float parameter: mostly plausible values, sometimes anything an `f64` can hold.
fn real(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => lo..=hi,
        1 => Just(0.0),
        1 => prop::sample::select(vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -1.0, 1e300, -1e300, f64::MIN_POSITIVE]),
        1 => any::<f64>(),
    ]
}

/// A real parameter of a pipeline: like [`real`] but nine in ten in `lo..=hi`, so that a
/// case with a dozen parameters often gets past the checks to the detector.
fn near(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    prop_oneof![
        27 => lo..=hi,
        1 => Just(0.0),
        1 => prop::sample::select(vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -1.0, 1e300]),
        1 => any::<f64>(),
    ]
}

/// A `u32` parameter: mostly in `lo..=hi`, sometimes anything.
fn count(lo: u32, hi: u32) -> impl Strategy<Value = u32> {
    prop_oneof![4 => lo..=hi, 1 => any::<u32>(), 1 => Just(0u32)]
}

/// An `i32` parameter: mostly in `lo..=hi`, sometimes anything.
fn signed(lo: i32, hi: i32) -> impl Strategy<Value = i32> {
    prop_oneof![4 => lo..=hi, 1 => any::<i32>(), 1 => Just(0i32)]
}

/// The property on every backend: `f` on the CPU reference, then on each GPU context.
/// Errors must be typed input errors (or device-size errors on a GPU); where the CPU
/// succeeds every GPU gives the same value.
fn same_everywhere<T: PartialEq>(
    what: &str,
    f: impl Fn(&Context) -> vehicle_vision::Result<T>,
) -> Result<(), TestCaseError> {
    let want = f(cpu());
    if let Err(e) = &want {
        prop_assert!(
            matches!(e, Error::InvalidInput { .. } | Error::TooLarge { .. }),
            "{what}: the CPU reference gave an error that is not an input error: {e}"
        );
    }
    for g in common::gpu_contexts() {
        let got = f(g);
        match (&want, &got) {
            (Ok(a), Ok(b)) => {
                prop_assert!(a == b, "{what}: {} differs from the CPU", g.adapter_info())
            }
            (_, Err(Error::TooLarge { .. } | Error::OutOfMemory(_))) => {}
            (Err(_), Err(Error::InvalidInput { .. })) => {}
            (Ok(_), Err(e)) => {
                prop_assert!(
                    false,
                    "{what}: the CPU succeeds, {} fails: {e}",
                    g.adapter_info()
                )
            }
            (Err(e), Ok(_)) => {
                prop_assert!(
                    false,
                    "{what}: the CPU refuses ({e}), {} succeeds",
                    g.adapter_info()
                )
            }
            (Err(_), Err(e)) => prop_assert!(false, "{what}: {} gave {e}", g.adapter_info()),
        }
    }
    Ok(())
}

/// The inputs were not written to: compares with a copy taken before the calls.
fn untouched<T: Pixel>(
    what: &str,
    before: &Image<T>,
    after: &Image<T>,
) -> Result<(), TestCaseError> {
    prop_assert!(before == after, "{what}: an input image was modified");
    Ok(())
}

use vehicle_vision::morphology::MorphOp;
const MORPH_OPS: [MorphOp; 7] = MorphOp::ALL;

proptest! {
    #![proptest_config(config(24))]

    #[test]
    fn morphology_any_input(
        (w, h) in dims(), t in texture(), seed in any::<u64>(),
        shape in prop::sample::select(vec![vehicle_vision::morphology::Shape::Rect, vehicle_vision::morphology::Shape::Cross]),
        kw in count(1, 15), kh in count(1, 15), iterations in count(0, 4), n in count(0, 12),
        op in prop::sample::select(MORPH_OPS.to_vec()),
        bg in (count(0, 6), count(0, 12), count(0, 3)),
    ) {
        use vehicle_vision::morphology::{self as m, BackgroundParams, StructuringElement};
        let img = gray(w, h, t, seed);
        let copy = img.clone();
        let se = StructuringElement { shape, width: kw, height: kh };
        same_everywhere("morphology", |c| m::morphology(c, &img, op, se, iterations))?;
        same_everywhere("min_cross", |c| m::min_cross(c, &img, n))?;
        same_everywhere("max_cross", |c| m::max_cross(c, &img, n))?;
        let p = BackgroundParams { n_small: bg.0, n_large: bg.1, repeat: bg.2 };
        same_everywhere("background_compensation", |c| m::background_compensation(c, &img, &p))?;
        same_everywhere("bright_line_compensation", |c| m::bright_line_compensation(c, &img, &p))?;
        untouched("morphology", &copy, &img)?;
    }

    #[test]
    fn filter_any_input(
        (w, h) in dims(), t in texture(), seed in any::<u64>(),
        ksize in count(0, 9), sigma in real(-1.0, 8.0), levels in count(0, 12),
        dx in count(0, 3), dy in count(0, 3), sk in count(0, 9),
        border in prop::sample::select(vec![vehicle_vision::Border::Reflect101, vehicle_vision::Border::Replicate]),
        norm in prop::sample::select(vec![vehicle_vision::filter::Norm::L1, vehicle_vision::filter::Norm::L2, vehicle_vision::filter::Norm::L2Squared]),
    ) {
        use vehicle_vision::filter as f;
        let img = gray(w, h, t, seed);
        let copy = img.clone();
        same_everywhere("gaussian_blur", |c| f::gaussian_blur(c, &img, ksize, sigma))?;
        same_everywhere("pyr_down", |c| f::pyr_down(c, &img))?;
        same_everywhere("pyramid", |c| f::pyramid(c, &img, levels))?;
        same_everywhere("sobel", |c| f::sobel(c, &img, dx, dy, sk, border))?;
        let (gx, gy) = (gradient(w, h, seed), gradient(w, h, !seed));
        same_everywhere("magnitude u16", |c| f::magnitude::<u16>(c, &gx, &gy, norm))?;
        same_everywhere("magnitude u32", |c| f::magnitude::<u32>(c, &gx, &gy, norm))?;
        untouched("filter", &copy, &img)?;
    }

    #[test]
    fn canny_any_input(
        (w, h) in dims(), t in texture(), seed in any::<u64>(),
        low in real(0.0, 300.0), high in real(0.0, 600.0), l2 in any::<bool>(), ksize in count(0, 9),
    ) {
        use vehicle_vision::canny;
        let img = gray(w, h, t, seed);
        let copy = img.clone();
        same_everywhere("canny", |c| canny::canny(c, &img, low, high, l2))?;
        same_everywhere("blur_canny", |c| canny::blur_canny(c, &img, ksize, low, high, l2))?;
        untouched("canny", &copy, &img)?;
    }

    #[test]
    fn color_any_input(
        (w, h) in dims(), t in texture(), seed in any::<u64>(),
        ch in prop_oneof![0usize..4, any::<usize>()], lo in any::<[u8; 3]>(), hi in any::<[u8; 3]>(),
        hue_window in any::<u8>(), sat_min in any::<u8>(), threshold in count(0, 300),
        op in prop::sample::select(vec![vehicle_vision::color::MaskOp::And, vehicle_vision::color::MaskOp::Or, vehicle_vision::color::MaskOp::Not]),
        other in any::<bool>(),
    ) {
        use vehicle_vision::color::{self as col, RedParams};
        let img = rgb(w, h, t, seed);
        let copy = img.clone();
        same_everywhere("channel", |c| col::channel(c, &img, ch))?;
        same_everywhere("to_gray", |c| col::to_gray(c, &img))?;
        same_everywhere("to_hsv", |c| col::to_hsv(c, &img))?;
        same_everywhere("to_hsi", |c| col::to_hsi(c, &img))?;
        same_everywhere("in_range", |c| col::in_range(c, &img, lo, hi))?;
        let p = RedParams { hue_window, sat_min };
        same_everywhere("red_enhance", |c| col::red_enhance(c, &img, p))?;
        same_everywhere("achromatic_mask", |c| col::achromatic_mask(c, &img, threshold))?;
        let a = gray(w, h, Texture::Sparse(50), seed);
        // A second mask of the same size, or of another one (refused).
        let b = if other { gray(w, h, Texture::Sparse(50), !seed) } else { gray(w + 1, h, Texture::Noise, seed) };
        same_everywhere("mask_logic", |c| col::mask_logic(c, op, &a, &b))?;
        let table: [u8; 256] = std::array::from_fn(|v| (v as u64 ^ seed.rotate_left(v as u32)) as u8);
        let grey = gray(w, h, t, seed);
        let grey_copy = grey.clone();
        same_everywhere("lut_gray", |c| col::lut_gray(c, &grey, &table))?;
        untouched("color", &grey_copy, &grey)?;
        untouched("color", &copy, &img)?;
    }

    #[test]
    fn remap_any_input(
        (w, h) in dims(), t in texture(), seed in any::<u64>(), (mw, mh) in dims(),
        interp in prop::sample::select(vec![vehicle_vision::remap::Interp::Nearest, vehicle_vision::remap::Interp::Bilinear]),
        fill in prop_oneof![any::<u8>().prop_map(Some), Just(None)],
        hm in prop::array::uniform9(real(-4.0, 4.0)),
    ) {
        use vehicle_vision::remap::{self as r, RemapBorder, RemapMap};
        let img = gray(w, h, t, seed);
        let copy = img.clone();
        let border = fill.map(RemapBorder::Constant).unwrap_or(RemapBorder::Replicate);
        let mut g = Pcg64::seed_from_u64(seed);
        // Map coordinates in 1/32 px (the remap module's fixed point), in and far out of the image.
        let xy: Vec<[i32; 2]> = (0..mw as usize * mh as usize)
            .map(|_| match g.random_range(0..4u8) {
                0 => [g.random(), g.random()],
                _ => [g.random_range(-64..(w as i32 + 2) * 32), g.random_range(-64..(h as i32 + 2) * 32)],
            })
            .collect();
        if let Ok(map) = RemapMap::from_fixed(mw, mh, xy) {
            same_everywhere("remap", |c| r::remap(c, &img, &map, interp, border))?;
        }
        let m = glam::DMat3::from_cols_array(&hm);
        same_everywhere("warp_perspective", |c| r::warp_perspective(c, &img, m, mw, mh, border))?;
        untouched("remap", &copy, &img)?;
    }

    #[test]
    fn hough_any_input(
        (w, h) in dims(), density in 1u8..20, seed in any::<u64>(),
        rho_step in real(0.5, 4.0), theta_step in real(0.005, 0.2), theta_min in real(-0.5, 1.5),
        theta_max in real(1.5, 3.5), threshold in count(1, 80), max_lines in prop_oneof![0usize..50, any::<usize>()],
        nms in count(0, 5), min_len in count(0, 60), gap in count(0, 20), corridor in count(0, 4),
        subset in prop_oneof![Just(None), (any::<u32>(), real(0.0, 1.0)).prop_map(Some)],
    ) {
        use vehicle_vision::hough::{self as hg, HoughParams, SegmentParams, Subset};
        let img = gray(w, h, Texture::Sparse(density), seed);
        let copy = img.clone();
        let p = HoughParams { rho_step, theta_step, theta_min, theta_max, threshold, max_lines, nms_radius: nms };
        let sub = subset.map(|(seed, fraction)| Subset { seed, fraction });
        same_everywhere("hough_lines", |c| hg::hough_lines(c, &img, &p, sub.as_ref()))?;
        let sp = SegmentParams { hough: p, min_line_length: min_len, max_line_gap: gap, corridor };
        same_everywhere("hough_segments", |c| hg::hough_segments(c, &img, &sp, sub.as_ref()))?;
        untouched("hough", &copy, &img)?;
    }

    #[test]
    fn distance_any_input(
        (w, h) in dims(), density in 1u8..30, seed in any::<u64>(), d_max in count(1, 64),
        tv in signed(-50, 400), th in signed(-50, 400),
    ) {
        use vehicle_vision::distance::{self as d, DistanceLut};
        let img = gray(w, h, Texture::Sparse(density), seed);
        let copy = img.clone();
        same_everywhere("distance_transform", |c| d::distance_transform(c, &img))?;
        same_everywhere("chamfer_transform", |c| d::chamfer_transform(c, &img))?;
        if let Ok(lut) = DistanceLut::new(d_max) {
            same_everywhere("distance_emphasis", |c| d::distance_emphasis(c, &img, &lut))?;
        }
        let (gv, gh) = (gradient(w, h, seed), gradient(w, h, !seed));
        same_everywhere("edge_distances", |c| d::edge_distances(c, &gv, &gh, tv, th))?;
        untouched("distance", &copy, &img)?;
    }

    #[test]
    fn symmetry_any_input(
        (w, h) in dims(), seed in any::<u64>(),
        mode in prop::sample::select(vec![vehicle_vision::symmetry::Selection::Vertical, vehicle_vision::symmetry::Selection::Horizontal, vehicle_vision::symmetry::Selection::Vehicle]),
        kind in prop::sample::select(vec![vehicle_vision::symmetry::EdgeKind::Vertical, vehicle_vision::symmetry::EdgeKind::Horizontal]),
        tv in signed(-10, 300), th in signed(-10, 300), d_min in count(0, 20), d_max in count(0, 200),
        rows in prop_oneof![Just(None), (count(0, 200), count(0, 400)).prop_map(Some)],
        threshold in count(0, 50), nms in count(0, 8), max_axes in prop_oneof![0usize..20, any::<usize>()],
    ) {
        use vehicle_vision::symmetry::{self as s, SymmetryParams};
        let (gv, gh) = (gradient(w, h, seed), gradient(w, h, !seed));
        let p = SymmetryParams { mode, kind, tv, th, d_min, d_max };
        let r = rows.map(|(a, b)| a..b);
        same_everywhere("symmetry_axes", |c| s::symmetry_axes(c, &gv, &gh, &p, r.clone(), threshold, nms, max_axes))?;
    }

    #[test]
    fn stereo_any_input(
        (w, h) in dims(), t in texture(), seed in any::<u64>(), other_size in any::<bool>(),
        min_disparity in signed(-20, 20), num_disparities in signed(0, 96), block_size in signed(1, 31),
        prefilter in prop::sample::select(vec![vehicle_vision::stereo::PreFilter::XSobel, vehicle_vision::stereo::PreFilter::NormalizedResponse]),
        prefilter_size in signed(1, 21), prefilter_cap in signed(0, 70), texture_threshold in signed(-5, 50),
        uniqueness_ratio in signed(-5, 30), disp12 in signed(-2, 5), speckle_window in signed(-5, 200), speckle_range in signed(-2, 40),
        band in (signed(-20, 100), signed(-20, 100)), plane in (signed(-100, 100), signed(-100, 100), signed(-2000, 2000)), min_valid in signed(-20, 20),
    ) {
        use vehicle_vision::stereo::{self as st, DisparityPlane, StereoBmParams};
        let left = gray(w, h, t, seed);
        let right = if other_size { gray(w.saturating_sub(1), h, t, !seed) } else { gray(w, h, t, !seed) };
        let (lc, rc) = (left.clone(), right.clone());
        let p = StereoBmParams {
            min_disparity, num_disparities, block_size, prefilter, prefilter_size, prefilter_cap,
            texture_threshold, uniqueness_ratio, disp12_max_diff: disp12,
            speckle_window_size: speckle_window, speckle_range,
        };
        same_everywhere("stereo_bm", |c| st::stereo_bm(c, &left, &right, &p))?;
        let disp = gradient(w, h, seed);
        same_everywhere("disparity_band_mask", |c| st::disparity_band_mask(c, &disp, band))?;
        let pl = DisparityPlane { a: plane.0, b: plane.1, c: plane.2 };
        same_everywhere("disparity_above_plane", |c| st::disparity_above_plane(c, &disp, &pl, min_valid))?;
        untouched("stereo left", &lc, &left)?;
        untouched("stereo right", &rc, &right)?;
    }

    #[test]
    fn correlation_any_input(
        (w, h) in dims(), t in texture(), seed in any::<u64>(), (tw, th) in (0u32..40, 0u32..40),
        method in prop::sample::select(vehicle_vision::correlation::Method::ALL.to_vec()),
        masked in any::<bool>(),
    ) {
        use vehicle_vision::correlation as cr;
        let img = gray(w, h, t, seed);
        let templ = gray(tw, th, t, !seed);
        let mask = gray(tw, th, Texture::Sparse(60), seed ^ 5);
        let copy = (img.clone(), templ.clone());
        same_everywhere("match_template", |c| cr::match_template(c, &img, &templ, method, masked.then_some(&mask)))?;
        untouched("correlation image", &copy.0, &img)?;
        untouched("correlation template", &copy.1, &templ)?;
    }

    #[test]
    fn line_edges_any_input(
        (w, h) in dims(), t in texture(), seed in any::<u64>(), floor in any::<u8>(),
        rows_delta in -3i32..3, lo in count(0, 400), hi in count(0, 1200),
    ) {
        use vehicle_vision::line_edges::{self as le, WidthTable};
        let img = gray(w, h, t, seed);
        let copy = img.clone();
        let table = WidthTable::uniform((h as i32 + rows_delta).max(0) as u32, lo, hi);
        same_everywhere("edge_pairs", |c| le::edge_pairs(c, &img, &table, floor))?;
        let cols = WidthTable::uniform((w as i32 + rows_delta).max(0) as u32, lo, hi);
        same_everywhere("column_edge_pairs", |c| le::column_edge_pairs(c, &img, &cols, floor))?;
        untouched("line_edges", &copy, &img)?;
    }

    #[test]
    fn lane_marks_any_input(
        (w, h) in dims(), t in texture(), seed in any::<u64>(),
        threshold in signed(-10, 200), min_width in count(0, 20), max_width in count(0, 60),
    ) {
        use vehicle_vision::lane_marks::{self as lm, MarkParams};
        let img = gray(w, h, t, seed);
        let copy = img.clone();
        let p = MarkParams { threshold, min_width, max_width };
        same_everywhere("lane_marks", |c| lm::lane_marks(c, &img, &p))?;
        untouched("lane_marks", &copy, &img)?;
    }

    #[test]
    fn corners_any_input(
        (w, h) in dims(), t in texture(), seed in any::<u64>(), block in count(0, 9),
        harris in prop_oneof![Just(None), count(0, 20_000).prop_map(Some)],
        max_corners in prop_oneof![0usize..300, any::<usize>()], quality in real(0.0, 1.0), min_distance in real(0.0, 30.0),
    ) {
        use vehicle_vision::corners::{self as co, CornerParams, Measure, SelectParams};
        let img = gray(w, h, t, seed);
        let copy = img.clone();
        let measure = harris.map(|k_q16| Measure::Harris { k_q16 }).unwrap_or(Measure::MinEigen);
        let p = CornerParams { block, measure };
        same_everywhere("corner response", |c| co::response(c, &img, &p))?;
        let sel = SelectParams { max_corners, quality, min_distance };
        same_everywhere("good_features", |c| co::good_features(c, &img, &p, &sel))?;
        untouched("corners", &copy, &img)?;
    }

    #[test]
    fn flow_any_input(
        (w, h) in dims(), t in texture(), seed in any::<u64>(), n in 0usize..40,
        win in count(1, 31), max_level in count(0, 6), iters in count(0, 40), eps in real(0.0, 0.1), min_eig in real(0.0, 0.01),
        wild in any::<bool>(),
    ) {
        use vehicle_vision::flow::{self as fl, FlowParams};
        let a = gray(w, h, t, seed);
        let b = gray(w, h, t, seed.wrapping_add(1));
        let copy = (a.clone(), b.clone());
        let mut g = Pcg64::seed_from_u64(seed);
        let pts: Vec<[f32; 2]> = (0..n)
            .map(|_| if wild {
                [f32::from_bits(g.random()), f32::from_bits(g.random())]
            } else {
                [g.random_range(-5.0..w as f32 + 5.0), g.random_range(-5.0..h as f32 + 5.0)]
            })
            .collect();
        let p = FlowParams { win, max_level, iters, eps, min_eig };
        same_everywhere("track", |c| fl::track(c, &a, &b, &pts, &p))?;
        untouched("flow prev", &copy.0, &a)?;
        untouched("flow next", &copy.1, &b)?;
    }

    #[test]
    fn snake_any_input(
        (w, h) in dims(), seed in any::<u64>(), tv in signed(-10, 300), n in 0usize..4, pts in 0usize..20,
        radius in count(0, 6), max_iterations in count(0, 50), min_moved in count(0, 5), floor in count(0, 1000),
        weights in prop::array::uniform6(prop_oneof![4 => -2.0f32..4.0, 1 => any::<f32>()]),
    ) {
        use vehicle_vision::snake::{self as sn, Contour, SnakeParams, SnakeWeights};
        let (gv, gh) = (gradient(w, h, seed), gradient(w, h, !seed));
        let dist = Image::<u32>::from_fn(w, h, |x, y| (x * 7 + y * 3) % 500).expect("size");
        let mut g = Pcg64::seed_from_u64(seed);
        let contours: Vec<Contour> = (0..n)
            .map(|_| Contour {
                points: (0..pts).map(|_| (g.random_range(-10..w as i32 + 10), g.random_range(-10..h as i32 + 10))).collect(),
                axis_x2: g.random_range(-20..2 * w as i32 + 20),
                axis_top: g.random_range(-10..h as i32 + 10),
                axis_bottom: g.random_range(-10..h as i32 + 10),
                reach: g.random_range(-5..60),
            })
            .collect();
        let p = SnakeParams {
            weights: SnakeWeights { alpha: weights[0], beta: weights[1], theta: weights[2], axis: weights[3], distance: weights[4], gradient: weights[5] },
            radius, max_iterations, min_moved, floor,
        };
        same_everywhere("snake field", |c| sn::field(c, &gv, &gh, &dist, tv))?;
        if let Ok(field) = sn::field(cpu(), &gv, &gh, &dist, tv) {
            same_everywhere("snake evolve", |c| {
                let mut cs = contours.clone();
                sn::evolve(c, &field, &mut cs, &p).map(|s| (s, cs))
            })?;
        }
    }
}

// ---- Decoders: arbitrary bytes and mutated valid files ------------------------------------

/// Valid `sample` bytes with up to 8 random edits (replace, insert, delete, truncate), or
/// arbitrary bytes: what a corrupt file or a wrong format looks like to a reader.
fn mutated(sample: Vec<u8>) -> impl Strategy<Value = Vec<u8>> {
    let edited = (any::<u64>(), 0usize..=8).prop_map(move |(seed, n)| {
        let mut r = Pcg64::seed_from_u64(seed);
        let mut b = sample.clone();
        for _ in 0..n {
            let at = if b.is_empty() {
                0
            } else {
                r.random_range(0..b.len())
            };
            match r.random_range(0..4u8) {
                0 if !b.is_empty() => b[at] = r.random(),
                1 => b.insert(at, r.random()),
                2 if !b.is_empty() => {
                    b.remove(at);
                }
                _ => b.truncate(at),
            }
        }
        b
    });
    prop_oneof![3 => edited, 1 => prop::collection::vec(any::<u8>(), 0..512)]
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn scratch(test: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("vv-robust-{test}-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn encoded(format: image::ImageFormat) -> Vec<u8> {
    let img = image::RgbImage::from_fn(13, 7, |x, y| {
        image::Rgb([(x * 19) as u8, (y * 31) as u8, 90])
    });
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, format).expect("encode");
    out.into_inner()
}

const GTSDB: &str =
    "00300.jpg;680;430;710;458;25\n00300.jpg;779;420;801;443;2\n00301.jpg;1062;260;1131;324;22\n";
const KITTI_LABEL: &str = "Car 0.00 0 -1.57 599.41 156.40 629.75 189.25 2.85 2.63 12.34 0.47 1.49 69.44 -1.56\nPedestrian 0.00 0 -0.20 712.40 143.00 810.73 307.92 1.89 0.48 1.20 1.84 1.47 8.41 0.01\nDontCare -1 -1 -10 503.89 169.71 590.61 190.13 -1 -1 -1 -1000 -1000 -1000 -10\n";
const KITTI_CALIB: &str = "P0: 7.07e+02 0 6.04e+02 0 0 7.07e+02 1.80e+02 0 0 0 1 0\nP2: 7.070493000000e+02 0.000000000000e+00 6.040814000000e+02 4.575831000000e+01 0.000000000000e+00 7.070493000000e+02 1.805066000000e+02 -3.454157000000e-01 0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 4.981016000000e-03\n";
const PENNFUDAN: &str = "Image size (X x Y x C) : 559 x 536 x 3\nBounding box for object 1 \"PASpersonWalking\" (Xmin, Ymin) - (Xmax, Ymax) : (160, 182) - (302, 431)\nBounding box for object 2 \"PASpersonWalking\" (Xmin, Ymin) - (Xmax, Ymax) : (420, 171) - (535, 486)\n";
const TUSIMPLE: &str = "{\"lanes\": [[-2, 282, 279], [304, 310, -2]], \"h_samples\": [240, 250, 260], \"raw_file\": \"clips/0/20.jpg\"}\n";

proptest! {
    #![proptest_config(config(256))]

    #[test]
    fn image_files_of_any_bytes(
        bytes in prop_oneof![
            mutated(encoded(image::ImageFormat::Png)),
            mutated(encoded(image::ImageFormat::Jpeg)),
            mutated(encoded(image::ImageFormat::Pnm)),
        ],
        ext in prop::sample::select(vec!["png", "jpg", "ppm", "pgm", "bin"]),
    ) {
        let dir = scratch("images");
        let p = dir.join(format!("frame.{ext}"));
        std::fs::write(&p, &bytes).expect("write");
        for r in [Image::<u8>::open(&p).map(|_| ()), Image::<[u8; 3]>::open_rgb(&p).map(|_| ())] {
            if let Err(e) = r {
                prop_assert!(matches!(e, Error::Io(_) | Error::TooLarge { .. } | Error::InvalidInput { .. }), "{e}");
            }
        }
        prop_assert_eq!(std::fs::read(&p).expect("read"), bytes, "the file was modified");
    }

    #[test]
    fn label_files_of_any_bytes(
        gtsdb in mutated(GTSDB.into()), label in mutated(KITTI_LABEL.into()),
        calib in mutated(KITTI_CALIB.into()), ann in mutated(PENNFUDAN.into()),
    ) {
        use vehicle_vision::pipelines::{pedestrians, signs, vehicles};
        if let Ok(signs) = signs::eval::parse_gt(&text(&gtsdb)) {
            prop_assert!(signs.len() <= text(&gtsdb).lines().count());
        }
        let _ = vehicles::eval::parse_labels(&text(&label), "label.txt");
        if let Ok(k) = vehicles::eval::parse_calib(&text(&calib), "calib.txt") {
            prop_assert!(k.fx.is_finite() && k.fy.is_finite() && k.cx.is_finite() && k.cy.is_finite(), "{k:?}");
        }
        let _ = pedestrians::eval::parse_annotation(&text(&ann), "ann.txt");
    }

    #[test]
    fn tusimple_labels_of_any_bytes(json in mutated(TUSIMPLE.into())) {
        use vehicle_vision::pipelines::lanes;
        let dir = scratch("tusimple");
        std::fs::write(dir.join("label_data.json"), &json).expect("write");
        if let Err(e) = lanes::eval::load_tusimple(&dir) {
            prop_assert!(matches!(e, Error::Io(_) | Error::InvalidInput { .. }), "{e}");
        }
    }
}

// ---- Pipelines: generated frames, cameras and parameters ----------------------------------

/// A camera over the whole range of its fields: focal length, principal point, height and
/// angles mostly plausible, sometimes zero, negative, huge or NaN.
fn camera(w: u32, h: u32) -> impl Strategy<Value = vehicle_vision::camera::Camera> {
    (
        near(50.0, 2000.0),
        near(0.2, 0.8),
        near(0.2, 0.8),
        near(0.05, 3.0),
        near(0.0, 60.0),
        near(-20.0, 20.0),
        near(-10.0, 10.0),
    )
        .prop_map(move |(fx, cx, cy, height, pitch, yaw, roll)| {
            use vehicle_vision::camera::{Camera, Distortion, Intrinsics, Pose};
            Camera {
                width: w,
                height: h,
                intrinsics: Intrinsics {
                    fx,
                    fy: fx,
                    cx: cx * w as f64,
                    cy: cy * h as f64,
                    distortion: Distortion::default(),
                },
                pose: Pose {
                    height,
                    pitch: pitch.to_radians(),
                    yaw: yaw.to_radians(),
                    roll: roll.to_radians(),
                    ..Pose::default()
                },
            }
        })
}

/// A frame and a camera of its size.
fn scene() -> impl Strategy<Value = ((u32, u32), Texture, u64, vehicle_vision::camera::Camera)> {
    (dims(), texture(), any::<u64>())
        .prop_flat_map(|((w, h), t, seed)| (Just((w, h)), Just(t), Just(seed), camera(w, h)))
}

/// [`same_everywhere`] on results compared by their `Debug` text (the pipelines' result
/// types hold floats computed on the host from the kernels' integers: equal bit for bit).
fn same_everywhere_debug<T: std::fmt::Debug>(
    what: &str,
    f: impl Fn(&Context) -> vehicle_vision::Result<T>,
) -> Result<(), TestCaseError> {
    if std::env::var_os("VV_ROBUST_SHOW").is_some() {
        match f(cpu()) {
            Ok(v) => eprintln!(
                "{what}: ok {}",
                format!("{v:?}").chars().take(60).collect::<String>()
            ),
            Err(e) => eprintln!("{what}: {e}"),
        }
    }
    same_everywhere(what, |c| f(c).map(|v| format!("{v:?}")))
}

proptest! {
    #![proptest_config(config(12))]

    #[test]
    fn pisala_any_input(
        ((w, h), t, seed, cam) in scene(), line_width_mm in near(5.0, 60.0), tolerance in near(0.0, 1.0),
        max_angle in near(0.0, 90.0), columns in any::<bool>(), floor in any::<u8>(), contrast in near(0.0, 40.0),
    ) {
        use vehicle_vision::pipelines::pisala::{LineDetector, LineParams};
        let img = gray(w, h, t, seed);
        let copy = img.clone();
        let p = LineParams {
            line_width_mm, width_tolerance: tolerance, max_angle_deg: max_angle, columns, floor,
            min_contrast: contrast, ..LineParams::default()
        };
        same_everywhere_debug("pisala", |c| LineDetector::new(c, &cam, p)?.detect(&img))?;
        untouched("pisala", &copy, &img)?;
    }

    #[test]
    fn signs_any_input(
        (w, h) in dims(), t in texture(), seed in any::<u64>(),
        sizes in prop::collection::vec(prop_oneof![9 => 16u32..=96, 1 => any::<u32>()], 0..4), border in near(0.01, 0.4), sigma in near(0.0, 0.5),
        detect_threshold in near(0.01, 1.0), max_signs in prop_oneof![9 => 1usize..10, 1 => any::<usize>()],
        achromatic in any::<bool>(), max_regions in prop_oneof![9 => 1usize..50, 1 => any::<usize>()],
    ) {
        use vehicle_vision::pipelines::signs::{SignDetector, SignParams};
        let img = rgb(w, h, t, seed);
        let copy = img.clone();
        let p = SignParams { sizes, border, sigma, detect_threshold, max_signs, achromatic, max_regions, ..SignParams::default() };
        if let Ok(det) = SignDetector::new(p) {
            same_everywhere_debug("signs", |c| det.detect(c, &img, None))?;
        }
        untouched("signs", &copy, &img)?;
    }

    #[test]
    fn vehicles_any_input(
        ((w, h), t, seed, cam) in scene(), generations in prop_oneof![9 => 0u32..=6, 1 => any::<u32>()], niches in prop_oneof![9 => 1usize..4, 1 => any::<usize>()],
        levels in prop_oneof![9 => 1u32..=5, 1 => any::<u32>()], d_max in count(0, 64), edge_threshold in signed(-5, 200),
    ) {
        use vehicle_vision::pipelines::vehicles::{detect_vehicles, VehicleParams};
        let img = gray(w, h, t, seed);
        let copy = img.clone();
        let p = VehicleParams { generations, niches, levels, d_max, edge_threshold, niche_population: 12, ..VehicleParams::default() };
        same_everywhere_debug("vehicles", |c| detect_vehicles(c, &img, &cam, &p))?;
        untouched("vehicles", &copy, &img)?;
    }

    #[test]
    fn lanes_any_input(
        ((w, h), t, seed, cam) in scene(), half_width in near(1.0, 10.0), near in near(0.0, 10.0), far in near(5.0, 80.0),
        m_per_px in near(0.01, 0.2), mark_threshold in signed(-5, 100), min_votes in count(0, 100),
    ) {
        use vehicle_vision::pipelines::lanes::{LaneDetector, LaneParams};
        let img = gray(w, h, t, seed);
        let copy = img.clone();
        let p = LaneParams { half_width_m: half_width, near_m: near, far_m: far, m_per_px, mark_threshold, min_votes, ..LaneParams::default() };
        same_everywhere_debug("lanes", |c| LaneDetector::new(c, &cam, p)?.detect(&img))?;
        untouched("lanes", &copy, &img)?;
    }

    #[test]
    fn pedestrians_any_input(
        ((w, h), t, seed, cam) in scene(), stereo in any::<bool>(), tv in signed(-5, 200),
        width_bands in prop_oneof![9 => 1usize..=8, 1 => any::<usize>()], points in prop_oneof![9 => 4usize..=64, 1 => any::<usize>()],
        baseline in near(0.05, 1.0), min_score in near(0.0, 1.0),
    ) {
        use vehicle_vision::pipelines::pedestrians::{detect_pedestrians, PedestrianParams};
        let left = gray(w, h, t, seed);
        let right = gray(w, h, t, !seed);
        let copy = (left.clone(), right.clone());
        let base = if stereo { PedestrianParams::default() } else { PedestrianParams::monocular() };
        let p = PedestrianParams { tv, width_bands, points, baseline_m: baseline, min_score, ..base };
        same_everywhere_debug("pedestrians", |c| detect_pedestrians(c, &left, stereo.then_some(&right), &cam, &p))?;
        untouched("pedestrians left", &copy.0, &left)?;
        untouched("pedestrians right", &copy.1, &right)?;
    }

    #[test]
    fn mav_any_input((w, h) in dims(), t in texture(), seed in any::<u64>()) {
        use vehicle_vision::pipelines::mav::{edge_line, EdgeParams, TailParams};
        let img = rgb(w, h, t, seed);
        let copy = img.clone();
        same_everywhere_debug("mav edge_line", |c| edge_line(c, &img, &EdgeParams::default(), &TailParams::default()))?;
        untouched("mav", &copy, &img)?;
    }
}
