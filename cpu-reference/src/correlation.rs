//! Template matching (OpenCV's `matchTemplate` methods) with exact integer window sums and a
//! fixed-point normalised score computed with integer arithmetic only, so every backend gives
//! the same bits.
//!
//! # Definition (identical on every backend)
//! For the template `T` (`w x h`, optionally restricted to the pixels where a mask is
//! non-zero; `n` pixels) and the image window `I` under it at each of the
//! `(W - w + 1) x (H - h + 1)` valid positions, the exact integer sums
//! `S1 = ΣI`, `S2 = ΣI²`, `X = ΣT·I` (over the template's pixels) and the template's
//! `T1 = ΣT`, `T2 = ΣT²` give (all fit 32 bits: the template area is at most
//! [`MAX_TEMPLATE_AREA`]):
//!
//! | method | score (an `i32`) |
//! |---|---|
//! | [`Method::SqDiff`] | `Σ(T - I)² = T2 - 2X + S2` |
//! | [`Method::CCorr`] | `X` |
//! | [`Method::CCoeff`] | `Σ(T - mean T)(I - mean I) = (nX - T1 S1) / n`, rounded half away from zero |
//! | [`Method::SqDiffNormed`] | `min(1, (T2 - 2X + S2) / sqrt(T2 S2))` in Q15 |
//! | [`Method::CCorrNormed`] | `X / sqrt(T2 S2)` in Q15 |
//! | [`Method::CCoeffNormed`] | `(nX - T1 S1) / sqrt((n T2 - T1²)(n S2 - S1²))` in Q15 |
//!
//! Q15 means `score / 32768` ([`SCORE_ONE`]); a zero denominator (a flat window or template,
//! or a black one for the `CCorr`/`SqDiff` forms) gives 0, never NaN.
//!
//! The normalised score `a / sqrt(b c)` is evaluated as follows, in 64-bit integers:
//! each of `b` and `c` is shifted right by the smallest even `s` that brings it under `2^31`
//! (`b' = b >> sb`, `c' = c >> sc`), `D = isqrt(b' c')` (floor), `e = (sb + sc) / 2`; then
//! `q2 = (|a| << (16 - e)) / D` (or `(|a| >> (e - 16)) / D` when `e > 16`), `q = (q2 + 1) >> 1`
//! (rounding half up), clamped to `SCORE_ONE`, with the sign of `a`. The relative error of the
//! shifts and the square root is below `2^-27` wherever the template has contrast, far under
//! Q15's half step (`1.5e-5`).
//!
//! # Differences from OpenCV
//! OpenCV computes in floating point (its cross-correlation by DFT in `f32`), so it agrees
//! with this definition to about `1e-5` on textured windows. Where the template is flat,
//! OpenCV's `TM_CCOEFF_NORMED` returns 1 everywhere; we return 0 (undefined correlation).

use crate::error::{Error, Result};
use crate::image::{ensure_not_empty, Image};
use std::cmp::Reverse;

/// The normalised scores' 1.0 (Q15).
pub const SCORE_ONE: i32 = 1 << 15;

/// The largest template area (pixels, the masked ones when a mask is given): every sum of
/// the definition fits an `i32` (`n * 255² < 2^31`).
pub const MAX_TEMPLATE_AREA: u32 = 33_025;

/// OpenCV's `TM_*` methods.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Method {
    /// `TM_SQDIFF`: sum of squared differences (lower is better).
    #[cfg_attr(feature = "clap", value(name = "sqdiff"))]
    SqDiff,
    /// `TM_SQDIFF_NORMED` (lower is better).
    #[cfg_attr(feature = "clap", value(name = "sqdiff-normed"))]
    SqDiffNormed,
    /// `TM_CCORR`: cross-correlation.
    #[cfg_attr(feature = "clap", value(name = "ccorr"))]
    CCorr,
    /// `TM_CCORR_NORMED`.
    #[cfg_attr(feature = "clap", value(name = "ccorr-normed"))]
    CCorrNormed,
    /// `TM_CCOEFF`: correlation of the mean-removed template and window.
    #[cfg_attr(feature = "clap", value(name = "ccoeff"))]
    CCoeff,
    /// `TM_CCOEFF_NORMED`: normalised cross-correlation, in [-1, 1].
    #[cfg_attr(feature = "clap", value(name = "ccoeff-normed"))]
    CCoeffNormed,
}

impl Method {
    /// Every method, in OpenCV's order (`TM_SQDIFF = 0` ... `TM_CCOEFF_NORMED = 5`).
    pub const ALL: [Method; 6] = [
        Method::SqDiff,
        Method::SqDiffNormed,
        Method::CCorr,
        Method::CCorrNormed,
        Method::CCoeff,
        Method::CCoeffNormed,
    ];

    /// True for the Q15 methods.
    pub fn is_normed(self) -> bool {
        matches!(
            self,
            Method::SqDiffNormed | Method::CCorrNormed | Method::CCoeffNormed
        )
    }

    /// True when lower scores are better matches.
    pub fn lower_is_better(self) -> bool {
        matches!(self, Method::SqDiff | Method::SqDiffNormed)
    }

    /// OpenCV's method number.
    pub fn opencv_code(self) -> u32 {
        Method::ALL.iter().position(|&m| m == self).unwrap() as u32
    }

    /// A score as a float: Q15 methods divided by [`SCORE_ONE`], the others as they are.
    pub fn to_f64(self, score: i32) -> f64 {
        if self.is_normed() {
            score as f64 / SCORE_ONE as f64
        } else {
            score as f64
        }
    }
}

/// A template prepared for matching: its pixels with the mask applied (zero outside), and
/// the host constants of the definition.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Template {
    /// The template's pixels, zero where the mask is zero.
    pub pixels: Image<u8>,
    /// The mask (1 where used), when one was given.
    pub mask: Option<Image<u8>>,
    /// Pixels used, `n`.
    pub n: u32,
    /// `ΣT`.
    pub t1: u32,
    /// `ΣT²`.
    pub t2: u32,
}

impl Template {
    /// Prepares `templ`, with an optional mask of the same size (non-zero = used).
    pub fn new(templ: &Image<u8>, mask: Option<&Image<u8>>) -> Result<Template> {
        ensure_not_empty("templ", templ)?;
        let (w, h) = templ.dimensions();
        let mut pixels = templ.clone();
        let mut n = w as u64 * h as u64;
        let mask = match mask {
            None => None,
            Some(m) => {
                if m.dimensions() != (w, h) {
                    return Err(Error::invalid(
                        "mask",
                        format!(
                            "the mask is {}x{}, the template {w}x{h}",
                            m.width(),
                            m.height()
                        ),
                    ));
                }
                let bin =
                    Image::from_vec(w, h, m.as_slice().iter().map(|&v| (v != 0) as u8).collect())?;
                for (p, &b) in pixels.as_mut_slice().iter_mut().zip(bin.as_slice()) {
                    *p *= b;
                }
                n = bin.as_slice().iter().map(|&b| b as u64).sum();
                if n == 0 {
                    return Err(Error::invalid("mask", "the mask selects no pixel"));
                }
                Some(bin)
            }
        };
        if n > MAX_TEMPLATE_AREA as u64 {
            return Err(Error::TooLarge {
                what: "template area (pixels)",
                size: n,
                limit: MAX_TEMPLATE_AREA as u64,
            });
        }
        let t1 = pixels.as_slice().iter().map(|&v| v as u32).sum();
        let t2 = pixels.as_slice().iter().map(|&v| v as u32 * v as u32).sum();
        Ok(Template {
            pixels,
            mask,
            n: n as u32,
            t1,
            t2,
        })
    }

    /// Width, px.
    pub fn width(&self) -> u32 {
        self.pixels.width()
    }
    /// Height, px.
    pub fn height(&self) -> u32 {
        self.pixels.height()
    }

    /// The size of the score map over `img`, failing when the template does not fit.
    pub fn output_size(&self, img: &Image<u8>) -> Result<(u32, u32)> {
        self.output_size_for(img.width(), img.height())
    }

    /// [`Template::output_size`] for an image of `width x height`.
    pub fn output_size_for(&self, width: u32, height: u32) -> Result<(u32, u32)> {
        if self.width() > width || self.height() > height {
            return Err(Error::invalid(
                "templ",
                format!(
                    "the template ({}x{}) is larger than the image ({width}x{height})",
                    self.width(),
                    self.height()
                ),
            ));
        }
        Ok((width - self.width() + 1, height - self.height() + 1))
    }
}

fn bit_len(v: u64) -> u32 {
    64 - v.leading_zeros()
}

/// The shift of the definition: the smallest even `s` with `v >> s < 2^31`.
pub fn norm_shift(v: u64) -> u32 {
    let s = bit_len(v).saturating_sub(31);
    s + (s & 1)
}

/// Floor of the square root of `v < 2^62`, bit by bit (32 fixed steps).
pub fn isqrt(v: u64) -> u64 {
    let mut op = v;
    let mut res = 0u64;
    let mut one = 1u64 << 62;
    for _ in 0..32 {
        if op >= res + one {
            op -= res + one;
            res = (res >> 1) + one;
        } else {
            res >>= 1;
        }
        one >>= 2;
    }
    res
}

/// [`isqrt`] by a float estimate corrected with exact integer tests: the same floor, faster.
fn isqrt_fast(v: u64) -> u64 {
    let mut r = (v as f64).sqrt() as u64;
    while r * r > v {
        r -= 1;
    }
    while (r + 1) * (r + 1) <= v {
        r += 1;
    }
    r
}

/// `num / d` (floor) by a float estimate corrected with exact integer tests.
#[inline]
fn div_fast(num: u64, d: u64) -> u64 {
    let mut q = (num as f64 / d as f64) as u64;
    while q.checked_mul(d).is_none_or(|p| p > num) {
        q -= 1;
    }
    while (q + 1).checked_mul(d).is_some_and(|p| p <= num) {
        q += 1;
    }
    q
}

/// `a / sqrt(b c)` in Q15 as the module docs define it (`b`, `c` > 0).
#[inline]
pub fn normalised(a_neg: bool, a: u64, b: u64, c: u64) -> i32 {
    if b == 0 || c == 0 {
        return 0;
    }
    let (sb, sc) = (norm_shift(b), norm_shift(c));
    let d = isqrt_fast((b >> sb) * (c >> sc));
    let e = (sb + sc) / 2;
    let num = if e <= 16 {
        a << (16 - e)
    } else {
        a >> (e - 16)
    };
    let q2 = div_fast(num, d);
    let q = ((q2 + 1) >> 1).min(SCORE_ONE as u64) as i32;
    if a_neg {
        -q
    } else {
        q
    }
}

/// The score of one window from its sums (see the module docs).
#[inline]
pub fn score(method: Method, t: &Template, s1: u32, s2: u32, x: u32) -> i32 {
    let (n, t1, t2) = (t.n as u64, t.t1 as u64, t.t2 as u64);
    let (s1, s2, x) = (s1 as u64, s2 as u64, x as u64);
    let sq = t2 + s2 - 2 * x;
    let ccoeff = || {
        let (p, m) = (n * x, t1 * s1);
        if p >= m {
            (false, p - m)
        } else {
            (true, m - p)
        }
    };
    match method {
        Method::SqDiff => sq as i32,
        Method::CCorr => x as i32,
        Method::CCoeff => {
            let (neg, a) = ccoeff();
            let q = ((a + n / 2) / n) as i32;
            if neg {
                -q
            } else {
                q
            }
        }
        Method::SqDiffNormed => normalised(false, sq, t2, s2),
        Method::CCorrNormed => normalised(false, x, t2, s2),
        Method::CCoeffNormed => {
            let (neg, a) = ccoeff();
            normalised(neg, a, n * t2 - t1 * t1, n * s2 - s1 * s1)
        }
    }
}

/// The window sums `(S1, S2, X)` at every valid position, row-major (`S1`, `S2` over the
/// mask's pixels; `X` the cross term).
pub fn window_sums(img: &Image<u8>, t: &Template) -> Result<Vec<[u32; 3]>> {
    ensure_not_empty("img", img)?;
    let boxes = mask_sums(img, t)?;
    let cross = cross_sums(img, t)?;
    Ok(boxes
        .into_iter()
        .zip(cross)
        .map(|([s1, s2], x)| [s1, s2, x])
        .collect())
}

/// Output rows narrower than this (and than the template) are summed window by window
/// ([`narrow_mask_sums`], [`narrow_cross`]): the row-slice loops run `tw · th` slices of
/// only `ow` values a row, which for the signs classifier's 5-wide maps of 32x32 masked
/// entries was 83% of a frame.
const NARROW: usize = 16;

/// `(S1, S2)` of every window under the template's mask (every pixel without one),
/// row-major: the same for every template with that mask.
fn mask_sums(img: &Image<u8>, t: &Template) -> Result<Vec<[u32; 2]>> {
    let (ow, oh) = t.output_size(img)?;
    let (tw, th) = (t.width() as usize, t.height() as usize);
    let (ow, oh) = (ow as usize, oh as usize);
    let mut out = vec![[0u32; 2]; ow * oh];
    if ow < tw.min(NARROW) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: AVX2 is present, checked just above.
            unsafe { narrow_mask_sums_avx2(img, t, ow, &mut out) };
            return Ok(out);
        }
        narrow_mask_sums(img, t, ow, &mut out);
        return Ok(out);
    }
    let mut a1 = vec![0u32; ow];
    let mut a2 = vec![0u32; ow];
    for (y, o) in out.chunks_exact_mut(ow).enumerate() {
        a1.iter_mut().for_each(|v| *v = 0);
        a2.iter_mut().for_each(|v| *v = 0);
        for j in 0..th {
            let row = img.row((y + j) as u32);
            let mrow = t.mask.as_ref().map(|m| m.row(j as u32));
            for i in 0..tw {
                if mrow.is_some_and(|m| m[i] == 0) {
                    continue;
                }
                let src = &row[i..i + ow];
                a1.iter_mut()
                    .zip(src)
                    .for_each(|(a, &p)| *a = a.wrapping_add(p as u32));
                a2.iter_mut().zip(src).for_each(|(a, &p)| {
                    *a = a.wrapping_add((p as u16).wrapping_mul(p as u16) as u32)
                });
            }
        }
        for (o, (&s1, &s2)) in o.iter_mut().zip(a1.iter().zip(&a2)) {
            *o = [s1, s2];
        }
    }
    Ok(out)
}

/// [`narrow_mask_sums`] compiled for AVX2 (integer arithmetic: the same sums).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn narrow_mask_sums_avx2(img: &Image<u8>, t: &Template, ow: usize, out: &mut [[u32; 2]]) {
    narrow_mask_sums(img, t, ow, out)
}

/// [`mask_sums`] one window at a time: dot products of the mask's 0/1 weights with the
/// image's rows and their squares, over the template's width (wrapping `u32`: the same sums
/// in any order).
#[inline(always)]
fn narrow_mask_sums(img: &Image<u8>, t: &Template, ow: usize, out: &mut [[u32; 2]]) {
    let (tw, th) = (t.width() as usize, t.height() as usize);
    let weights: Vec<u32> = match &t.mask {
        Some(m) => m.as_slice().iter().map(|&v| (v != 0) as u32).collect(),
        None => vec![1; tw * th],
    };
    for (y, row_out) in out.chunks_exact_mut(ow).enumerate() {
        for (x, o) in row_out.iter_mut().enumerate() {
            let (mut s1, mut s2) = ([0u32; LANES], [0u32; LANES]);
            for j in 0..th {
                let src = &img.row((y + j) as u32)[x..x + tw];
                let w = &weights[j * tw..(j + 1) * tw];
                lane_dots(&mut s1, src, w, |p, w| w.wrapping_mul(p));
                lane_dots(&mut s2, src, w, |p, w| w.wrapping_mul(p).wrapping_mul(p));
            }
            *o = [lane_total(&s1), lane_total(&s2)];
        }
    }
}

/// Lanes of the window-by-window sums: whole vectors accumulate over a window's rows and
/// are added up once at its end (a horizontal sum every row cost more than the products).
const LANES: usize = 16;

/// Adds `f(p, w)` of each pair of `src` and `w` to the lanes (`acc[i % LANES]`), wrapping.
#[inline(always)]
fn lane_dots(acc: &mut [u32; LANES], src: &[u8], w: &[u32], f: impl Fn(u32, u32) -> u32) {
    let (sc, wc) = (src.chunks_exact(LANES), w.chunks_exact(LANES));
    let (sr, wr) = (sc.remainder(), wc.remainder());
    for (s, w) in sc.zip(wc) {
        for k in 0..LANES {
            acc[k] = acc[k].wrapping_add(f(s[k] as u32, w[k]));
        }
    }
    for (k, (&p, &w)) in sr.iter().zip(wr).enumerate() {
        acc[k] = acc[k].wrapping_add(f(p as u32, w));
    }
}

/// The wrapping sum of the lanes.
#[inline(always)]
fn lane_total(acc: &[u32; LANES]) -> u32 {
    acc.iter().fold(0u32, |a, &v| a.wrapping_add(v))
}

/// [`cross_sums`] one window at a time: the dot product of the template's rows with the
/// image's (wrapping `u32`).
#[inline(always)]
fn narrow_cross(img: &Image<u8>, t: &Template, ow: usize, out: &mut [u32]) {
    let (tw, th) = (t.width() as usize, t.height() as usize);
    let tpix: Vec<u32> = t.pixels.as_slice().iter().map(|&v| v as u32).collect();
    for (y, row_out) in out.chunks_exact_mut(ow).enumerate() {
        for (x, o) in row_out.iter_mut().enumerate() {
            let mut xs = [0u32; LANES];
            for j in 0..th {
                let src = &img.row((y + j) as u32)[x..x + tw];
                lane_dots(&mut xs, src, &tpix[j * tw..(j + 1) * tw], |p, v| {
                    v.wrapping_mul(p)
                });
            }
            *o = lane_total(&xs);
        }
    }
}

/// The cross term `X = ΣT·I` at every valid position, row-major (a template's pixels are
/// zero where its mask is, so the mask needs no test here): [`window_sums`]' third sum.
fn cross_sums(img: &Image<u8>, t: &Template) -> Result<Vec<u32>> {
    let (ow, oh) = t.output_size(img)?;
    let mut out = vec![0u32; ow as usize * oh as usize];
    let narrow = (ow as usize) < (t.width() as usize).min(NARROW);
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: AVX2 is present, checked just above.
        unsafe { cross_rows_avx2(img, t, ow as usize, narrow, &mut out) };
        return Ok(out);
    }
    match narrow {
        true => narrow_cross(img, t, ow as usize, &mut out),
        false => cross_rows(img, t, ow as usize, &mut out),
    }
    Ok(out)
}

/// [`cross_rows`] or [`narrow_cross`] compiled for AVX2 (integer arithmetic: the same sums).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn cross_rows_avx2(img: &Image<u8>, t: &Template, ow: usize, narrow: bool, out: &mut [u32]) {
    match narrow {
        true => narrow_cross(img, t, ow, out),
        false => cross_rows(img, t, ow, out),
    }
}

/// The cross sums of every output row of `out` (`ow` wide): each template pixel adds its
/// weight times a row of the image, as whole slices.
#[inline(always)]
fn cross_rows(img: &Image<u8>, t: &Template, ow: usize, out: &mut [u32]) {
    let (tw, th) = (t.width() as usize, t.height() as usize);
    for (y, acc) in out.chunks_exact_mut(ow).enumerate() {
        for j in 0..th {
            let row = img.row((y + j) as u32);
            let trow = t.pixels.row(j as u32);
            for (i, &tv) in trow[..tw].iter().enumerate() {
                if tv == 0 {
                    continue;
                }
                // Products of two bytes fit 16 bits exactly.
                let tv = tv as u16;
                acc.iter_mut()
                    .zip(&row[i..i + ow])
                    .for_each(|(a, &p)| *a = a.wrapping_add(tv.wrapping_mul(p as u16) as u32));
            }
        }
    }
}

/// `matchTemplate(img, templ, method, mask)` as the module docs define it: the
/// `(W - w + 1) x (H - h + 1)` score map.
pub fn match_template(
    img: &Image<u8>,
    templ: &Image<u8>,
    method: Method,
    mask: Option<&Image<u8>>,
) -> Result<Image<i32>> {
    let t = Template::new(templ, mask)?;
    match_prepared(img, &t, method)
}

/// [`match_template`] with a prepared template.
pub fn match_prepared(img: &Image<u8>, t: &Template, method: Method) -> Result<Image<i32>> {
    Ok(match_templates(img, std::slice::from_ref(t), method)?.remove(0))
}

/// Every template against `img` (see [`match_template`]); the image's box sums and spectrum
/// are computed once for the batch.
pub fn match_templates(
    img: &Image<u8>,
    templates: &[Template],
    method: Method,
) -> Result<Vec<Image<i32>>> {
    match_templates_with(img, templates, method, None)
}

/// [`match_templates`] for a caller that keeps only the scores of at least `threshold` (as
/// [`find_peaks`] with that threshold does): every score of at least `threshold` is the exact
/// one, and every other position holds a value below `threshold` (the exact score, or
/// `threshold - 1` where it was not computed). So the peaks above `threshold` are those of
/// the exact maps.
///
/// For [`Method::CCoeffNormed`] with a positive threshold, a window is scored exactly only
/// when an upper bound of its score reaches the threshold. The bound is computed in `f64`
/// from the exact sums, with the rounding of the definition's shifts, root and quotient
/// allowed for (see [`ccoeff_normed_bound`]), so no window at or above the threshold is
/// skipped. Other methods and masked templates give the exact maps.
pub fn match_templates_above(
    img: &Image<u8>,
    templates: &[Template],
    method: Method,
    threshold: i32,
) -> Result<Vec<Image<i32>>> {
    let floor = (method == Method::CCoeffNormed && threshold > 0).then_some(threshold);
    match_templates_with(img, templates, method, floor)
}

/// The cap `2^29` of the definition's shifted `b'` and `c'` (see [`ccoeff_normed_bound`]).
const LIM: f64 = (1u64 << 29) as f64;

/// An upper bound of the `CCoeffNormed` score (Q15) of a window with sums `s1`, `s2`, `x`,
/// for a template of `n` pixels with `b = n T2 - T1²` (> 0); `None` when no useful bound
/// holds (the sums are too small for the bound's slack), or `Some(q)` with the exact score
/// `<= q`.
///
/// The definition's `q = ((q2 + 1) >> 1)` with `q2 = floor(num / D)`: `num <= |a| 2^(16 - e)`,
/// `D >= sqrt(b' c') - 1`, and `b' = b >> sb >= (b / 2^sb)(1 - 2^-29)` (exact when `sb = 0`,
/// else `b' >= 2^29`), likewise `c'`. With `sb + sc = 2e` this gives
/// `q <= (R / (1 - 2^-29 - 1/Dmin) + 1) / 2`, where `R = 2^16 |a| / sqrt(b c)` and
/// `Dmin = sqrt(min(b, 2^29) min(c, 2^29))`. A negative or zero `a`, or `c = 0`, scores at
/// most 0. Every input is an integer below `2^53`, exact in `f64`; the float error of the
/// bound is far below the 1/2 of slack the caller leaves.
#[inline(always)]
pub fn ccoeff_normed_bound(n: f64, t1: f64, b: f64, s1: f64, s2: f64, x: f64) -> Option<f64> {
    let a = n * x - t1 * s1;
    let c = n * s2 - s1 * s1;
    if a <= 0.0 || c <= 0.0 {
        return Some(0.0);
    }
    let dmin = (b.min(LIM) * c.min(LIM)).sqrt();
    if dmin < 4.0 {
        return None;
    }
    let r = 65536.0 * a / (b * c).sqrt();
    Some((r / (1.0 - 1.0 / LIM - 1.0 / dmin) + 1.0) / 2.0)
}

/// The rows of [`match_templates_above`]'s `CCoeffNormed` maps: which windows of output row
/// `y` need their exact score (`need`), from the box sums and cross terms `xr`.
fn windows_needed(b: &BoxSums, t: &Template, y: usize, xr: &[u32], thr: i32, need: &mut [bool]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: AVX2 is present, checked just above.
        return unsafe { windows_needed_avx2(b, t, y, xr, thr, need) };
    }
    windows_needed_impl(b, t, y, xr, thr, need)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn windows_needed_avx2(
    b: &BoxSums,
    t: &Template,
    y: usize,
    xr: &[u32],
    thr: i32,
    need: &mut [bool],
) {
    windows_needed_impl(b, t, y, xr, thr, need)
}

#[inline(always)]
fn windows_needed_impl(
    bs: &BoxSums,
    t: &Template,
    y: usize,
    xr: &[u32],
    thr: i32,
    need: &mut [bool],
) {
    let (tw, th) = (t.width() as usize, t.height() as usize);
    let b = (t.n as u64 * t.t2 as u64 - t.t1 as u64 * t.t1 as u64) as f64;
    let (n, t1) = (t.n as f64, t.t1 as f64);
    // Rows y and y + th of the integral images (each `ow + tw` wide).
    let span = need.len() + tw;
    let (top, bot) = (y * bs.w, (y + th) * bs.w);
    let (top1, bot1) = (&bs.s1[top..top + span], &bs.s1[bot..bot + span]);
    let (top2, bot2) = (&bs.s2[top..top + span], &bs.s2[bot..bot + span]);
    // `ccoeff_normed_bound(..) >= thr - 1/2` without its root and quotient: with `F = 1 -
    // 2^-29 - 1/Dmin` it reads `R >= (2 thr - 2) F`, so squared `(2^16 a)^2 >= L^2 F^2 b c`
    // with `L = max(2 thr - 2, 0)`. `F` is taken no larger than it is (`1/Dmin` from above:
    // `Dmin^2 >= 2^40` gives `1/Dmin <= 2^-20`, `>= 2^24` gives `2^-12`, and so on down to
    // `>= 16` (below it the bound does not hold and the window is kept) giving 1/4) and
    // the right side is shrunk by 2^-40 for the products' rounding, so every window the bound
    // keeps is kept (some more may be scored exactly, which the contract allows).
    let l = (2.0 * thr as f64 - 2.0).max(0.0);
    let l2 = l * l * (1.0 - 1.0 / (1u64 << 40) as f64);
    for (i, (nd, &xv)) in need.iter_mut().zip(xr).enumerate() {
        // Every sum is below 2^31 (MAX_TEMPLATE_AREA), so the i32 conversions are exact.
        let s1 = rect(top1, bot1, i, tw) as i32 as f64;
        let s2 = rect(top2, bot2, i, tw) as i32 as f64;
        let a = n * (xv as i32 as f64) - t1 * s1;
        let c = n * s2 - s1 * s1;
        // Without branches, so that the loop vectorises.
        let d2 = b.min(LIM) * c.min(LIM);
        let u = if d2 >= (1u64 << 40) as f64 {
            1.0 / (1u64 << 20) as f64
        } else if d2 >= (1u64 << 24) as f64 {
            1.0 / (1u64 << 12) as f64
        } else if d2 >= 65536.0 {
            1.0 / 256.0
        } else if d2 >= 256.0 {
            1.0 / 16.0
        } else {
            0.25
        };
        let f = 1.0 - 1.0 / LIM - u;
        let lhs = 65536.0 * a;
        *nd = (a > 0.0) & (c > 0.0) & ((d2 < 16.0) | (lhs * lhs >= l2 * (f * f) * b * c));
    }
}

fn match_templates_with(
    img: &Image<u8>,
    templates: &[Template],
    method: Method,
    floor: Option<i32>,
) -> Result<Vec<Image<i32>>> {
    ensure_not_empty("img", img)?;
    if templates.is_empty() {
        return Err(Error::invalid("templates", "no template given"));
    }
    for t in templates {
        t.output_size(img)?;
    }
    // Direct sums or the FFT, whichever costs less for each template; the image's box sums
    // and spectrum are made once, before the templates run in parallel.
    let uses_fft = |t: &Template| -> Result<bool> {
        let (ow, oh) = t.output_size(img)?;
        let direct_cost = ow as f64 * oh as f64 * t.n as f64;
        let fft_cost = 40.0 * img.width() as f64 * img.height() as f64;
        Ok(t.mask.is_none() && direct_cost > fft_cost)
    };
    let mut fft_any = false;
    for t in templates {
        fft_any |= uses_fft(t)?;
    }
    let boxes = templates
        .iter()
        .any(|t| t.mask.is_none())
        .then(|| BoxSums::new(img));
    let spectrum = fft_any.then(|| fft::Spectrum::new(img));
    // `(S1, S2)` of each distinct mask once, for every template that has it (a database's
    // entries share a few shape masks).
    let mut masked: Vec<&Template> = Vec::new();
    for t in templates {
        if t.mask.is_some() && !masked.iter().any(|u| u.mask == t.mask) {
            masked.push(t);
        }
    }
    let mask_boxes = crate::par::map_items(&masked, 1, |t| mask_sums(img, t))
        .into_iter()
        .collect::<Result<Vec<_>>>()?;
    crate::par::map_items(templates, 1, |t| {
        let (ow, oh) = t.output_size(img)?;
        let Some(b) = boxes.as_ref().filter(|_| t.mask.is_none()) else {
            let at = masked
                .iter()
                .position(|u| u.mask == t.mask)
                .expect("every mask is listed");
            let x = cross_sums(img, t)?;
            return Image::from_vec(
                ow,
                oh,
                mask_boxes[at]
                    .iter()
                    .zip(&x)
                    .map(|(&[s1, s2], &x)| score(method, t, s1, s2, x))
                    .collect(),
            );
        };
        let (tw, th) = (t.width(), t.height());
        let x = match (uses_fft(t)?, spectrum.as_ref()) {
            (true, Some(sp)) => sp.correlate(&t.pixels, ow, oh),
            _ => None,
        };
        let x = match x {
            Some(x) => x,
            None => cross_sums(img, t)?,
        };
        let mut v = Vec::with_capacity(x.len());
        let mut need = vec![true; ow as usize];
        for y in 0..oh {
            let xr = &x[(y * ow) as usize..((y + 1) * ow) as usize];
            if let Some(thr) = floor {
                windows_needed(b, t, y as usize, xr, thr, &mut need);
            }
            v.extend(xr.iter().zip(&need).enumerate().map(|(xx, (&xv, &nd))| {
                match (nd, floor) {
                    // Not scored: below the threshold, so any value under it will do.
                    (false, Some(thr)) => thr - 1,
                    _ => {
                        let (s1, s2) = b.window(xx as u32, y, tw, th);
                        score(method, t, s1, s2, xv)
                    }
                }
            }));
        }
        Image::from_vec(ow, oh, v)
    })
    .into_iter()
    .collect()
}

/// Integral images of `I` and `I²` (wrapping `u32`: every window's difference is exact, since
/// a window's sums stay under `2^32`).
struct BoxSums {
    w: usize,
    s1: Vec<u32>,
    s2: Vec<u32>,
}

impl BoxSums {
    fn new(img: &Image<u8>) -> BoxSums {
        let (w, h) = (img.width() as usize + 1, img.height() as usize + 1);
        let (mut s1, mut s2) = (vec![0u32; w * h], vec![0u32; w * h]);
        for y in 1..h {
            let row = img.row(y as u32 - 1);
            let (mut r1, mut r2) = (0u32, 0u32);
            for x in 1..w {
                let p = row[x - 1] as u32;
                r1 = r1.wrapping_add(p);
                r2 = r2.wrapping_add(p * p);
                s1[y * w + x] = s1[(y - 1) * w + x].wrapping_add(r1);
                s2[y * w + x] = s2[(y - 1) * w + x].wrapping_add(r2);
            }
        }
        BoxSums { w, s1, s2 }
    }

    fn window(&self, x: u32, y: u32, tw: u32, th: u32) -> (u32, u32) {
        let (x, y, tw, th) = (x as usize, y as usize, tw as usize, th as usize);
        let (a, b) = (y * self.w, (y + th) * self.w);
        (
            rect(&self.s1[a..], &self.s1[b..], x, tw),
            rect(&self.s2[a..], &self.s2[b..], x, tw),
        )
    }
}

/// The sum over columns `x .. x + tw` between two rows of an integral image (`top`, `bot`
/// from the rows' starts; wrapping, exact for windows under `2^32`).
#[inline(always)]
fn rect(top: &[u32], bot: &[u32], x: usize, tw: usize) -> u32 {
    bot[x + tw]
        .wrapping_sub(bot[x])
        .wrapping_sub(top[x + tw])
        .wrapping_add(top[x])
}

/// The exact cross term `X = ΣT·I` by a 2-D real FFT in `f64`, rounded: the round-off is
/// far below 1/2 for 8-bit data at these sizes, and every value is checked (within 1/4 of an
/// integer) with the caller falling back to the direct sum otherwise, so the result is the
/// exact integer either way.
mod fft {
    use crate::image::Image;
    use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
    use rustfft::num_complex::Complex;
    use rustfft::{Fft, FftPlanner};
    use std::sync::Arc;

    pub struct Spectrum {
        w: usize,
        h: usize,
        r2c: Arc<dyn RealToComplex<f64>>,
        c2r: Arc<dyn ComplexToReal<f64>>,
        col_fwd: Arc<dyn Fft<f64>>,
        col_inv: Arc<dyn Fft<f64>>,
        /// Column-major: (w / 2 + 1) columns of h values.
        img: Vec<Complex<f64>>,
    }

    /// The least `2^a 3^b 5^c >= n` (`n >= 1`).
    pub fn smooth(n: usize) -> usize {
        let mut m = n.max(1);
        loop {
            let mut r = m;
            for p in [2, 3, 5] {
                while r.is_multiple_of(p) {
                    r /= p;
                }
            }
            if r == 1 {
                return m;
            }
            m += 1;
        }
    }

    impl Spectrum {
        pub fn new(img: &Image<u8>) -> Spectrum {
            thread_local! {
                // Planning is costly next to one transform; plans are kept per thread.
                static PLANNERS: std::cell::RefCell<(RealFftPlanner<f64>, FftPlanner<f64>)> =
                    std::cell::RefCell::new((RealFftPlanner::new(), FftPlanner::new()));
            }
            // The transform sizes: the image's, raised to the next 2^a 3^b 5^c (fast in every
            // radix; a prime size takes Bluestein's algorithm). The zeros past the image never
            // reach a valid position (x + tw <= width), so the sums are the same.
            let (iw, ih) = (img.width() as usize, img.height() as usize);
            let (w, h) = (smooth(iw), smooth(ih));
            let (r2c, c2r, col_fwd, col_inv) = PLANNERS.with(|p| {
                let (rp, cp) = &mut *p.borrow_mut();
                (
                    rp.plan_fft_forward(w),
                    rp.plan_fft_inverse(w),
                    cp.plan_fft_forward(h),
                    cp.plan_fft_inverse(h),
                )
            });
            let mut s = Spectrum {
                w,
                h,
                r2c,
                c2r,
                col_fwd,
                col_inv,
                img: Vec::new(),
            };
            let mut data = vec![0f64; w * ih];
            for y in 0..ih {
                for (d, &v) in data[y * w..y * w + iw].iter_mut().zip(img.row(y as u32)) {
                    *d = v as f64;
                }
            }
            s.img = s.forward(&data, ih);
            s
        }

        /// The spectrum of the `rows x w` top-left block of a `w`-wide raster padded to h.
        fn forward(&self, data: &[f64], rows: usize) -> Vec<Complex<f64>> {
            let (w, h) = (self.w, self.h);
            let nc = w / 2 + 1;
            let mut cols = vec![Complex::new(0.0, 0.0); nc * h];
            let mut inp = self.r2c.make_input_vec();
            let mut out = self.r2c.make_output_vec();
            for y in 0..rows {
                inp.copy_from_slice(&data[y * w..(y + 1) * w]);
                self.r2c
                    .process(&mut inp, &mut out)
                    .expect("sizes match the plan");
                for (c, v) in out.iter().enumerate() {
                    cols[c * h + y] = *v;
                }
            }
            for col in cols.chunks_exact_mut(h) {
                self.col_fwd.process(col);
            }
            cols
        }

        /// X at the `ow x oh` valid positions of `templ`, or `None` when a value is not
        /// within 1/4 of an integer (then the caller sums directly).
        pub fn correlate(&self, templ: &Image<u8>, ow: u32, oh: u32) -> Option<Vec<u32>> {
            let (w, h) = (self.w, self.h);
            let (tw, th) = (templ.width() as usize, templ.height() as usize);
            let mut padded = vec![0f64; w * th];
            for y in 0..th {
                for (x, &p) in templ.row(y as u32).iter().enumerate() {
                    padded[y * w + x] = p as f64;
                }
            }
            debug_assert!(tw <= w && th <= h);
            let mut spec = self.forward(&padded, th);
            for (s, i) in spec.iter_mut().zip(&self.img) {
                *s = i * s.conj();
            }
            for col in spec.chunks_exact_mut(h) {
                self.col_inv.process(col);
            }
            let nc = w / 2 + 1;
            let mut row = self.c2r.make_input_vec();
            let mut out = self.c2r.make_output_vec();
            let scale = 1.0 / (w as f64 * h as f64);
            let ow = ow as usize;
            let mut x = vec![0u32; ow * oh as usize];
            let mut ok = true;
            for (y, xs) in x.chunks_exact_mut(ow).enumerate() {
                for (c, v) in row.iter_mut().enumerate().take(nc) {
                    *v = spec[c * h + y];
                }
                // The DC and Nyquist bins of a real signal are real; clear round-off.
                row[0].im = 0.0;
                if w % 2 == 0 {
                    row[nc - 1].im = 0.0;
                }
                self.c2r
                    .process(&mut row, &mut out)
                    .expect("sizes match the plan");
                // Rounded half up by truncation (`f64::round` is a libm call without SSE4.1;
                // a value near a half fails the 1/4 check either way), checked without
                // branches so that the loop vectorises.
                for (o, &v) in xs.iter_mut().zip(&out[..ow]) {
                    let v = v * scale;
                    let r = (v + 0.5) as u32;
                    ok &= (-0.25..4_294_967_295.25).contains(&v) & ((v - r as f64).abs() <= 0.25);
                    *o = r;
                }
            }
            ok.then_some(x)
        }
    }
}

/// A local best of a score map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Peak {
    /// Column of the template's top-left corner, px.
    pub x: u32,
    /// Row of the template's top-left corner, px.
    pub y: u32,
    /// The score there (the method's units).
    pub score: i32,
}

/// The best `max` positions of a score map, best first: scores at least `threshold` (at most,
/// for the `SqDiff` methods), each farther than `nms_radius` px (Chebyshev) from every
/// better one kept. Ties are broken by row, then column, so the order is total.
pub fn find_peaks(
    score: &Image<i32>,
    method: Method,
    threshold: i32,
    nms_radius: u32,
    max: usize,
) -> Vec<Peak> {
    let w = score.width();
    let good = |s: i32| {
        if method.lower_is_better() {
            -(s as i64)
        } else {
            s as i64
        }
    };
    let thr = good(threshold);
    // Best first (score, then row, then column, the order that makes the choice
    // deterministic), popped from a heap: only as many as the suppression looks at are
    // ordered, not every pixel over the threshold.
    let mut cand: std::collections::BinaryHeap<(i64, Reverse<u32>, Reverse<u32>)> = score
        .as_slice()
        .iter()
        .enumerate()
        .filter(|&(_, &s)| good(s) >= thr)
        .map(|(i, &s)| (good(s), Reverse(i as u32 / w), Reverse(i as u32 % w)))
        .collect();
    let mut out: Vec<Peak> = Vec::new();
    while out.len() < max {
        let Some((_, Reverse(y), Reverse(x))) = cand.pop() else {
            break;
        };
        let near = out
            .iter()
            .any(|q| q.x.abs_diff(x) <= nms_radius && q.y.abs_diff(y) <= nms_radius);
        if !near {
            let score = score.as_slice()[(y * w + x) as usize];
            out.push(Peak { x, y, score });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The definition `find_peaks` keeps: every pixel over the threshold sorted best first
    /// (then by row, then column), taken greedily when no taken peak is within the radius.
    fn peaks_by_sorting(
        score: &Image<i32>,
        method: Method,
        threshold: i32,
        nms_radius: u32,
        max: usize,
    ) -> Vec<Peak> {
        let w = score.width();
        let good = |s: i32| {
            if method.lower_is_better() {
                -(s as i64)
            } else {
                s as i64
            }
        };
        let mut cand: Vec<Peak> = score
            .as_slice()
            .iter()
            .enumerate()
            .filter(|&(_, &s)| good(s) >= good(threshold))
            .map(|(i, &s)| Peak {
                x: i as u32 % w,
                y: i as u32 / w,
                score: s,
            })
            .collect();
        cand.sort_by(|a, b| {
            good(b.score)
                .cmp(&good(a.score))
                .then(a.y.cmp(&b.y))
                .then(a.x.cmp(&b.x))
        });
        let mut out: Vec<Peak> = Vec::new();
        for p in cand {
            if out.len() >= max {
                break;
            }
            if !out
                .iter()
                .any(|q| q.x.abs_diff(p.x) <= nms_radius && q.y.abs_diff(p.y) <= nms_radius)
            {
                out.push(p);
            }
        }
        out
    }

    #[test]
    fn peaks_are_the_sorted_definition_on_random_maps_with_ties() {
        let mut state = 0x1234_5678_9abc_def1_u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for case in 0..400 {
            let w = 1 + (next() % 40) as u32;
            let h = 1 + (next() % 30) as u32;
            // Few distinct values, so that ties are common.
            let levels = 1 + (next() % 12) as i32;
            let map = Image::from_fn(w, h, |_, _| (next() % levels as u64) as i32 - 3).unwrap();
            let method = [Method::CCoeffNormed, Method::SqDiff, Method::CCorr][case % 3];
            let thr = (next() % 8) as i32 - 4;
            let radius = (next() % 5) as u32;
            let max = (next() % 70) as usize;
            assert_eq!(
                find_peaks(&map, method, thr, radius, max),
                peaks_by_sorting(&map, method, thr, radius, max),
                "case {case}: {w}x{h}, {method:?}, threshold {thr}, radius {radius}, max {max}"
            );
        }
    }

    /// The window sums, narrow maps (window by window) and wide ones (row slices), masked
    /// and not, are the sums of their definition.
    #[test]
    fn window_sums_are_the_definition_for_narrow_and_wide_maps() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_pcg::Pcg64::seed_from_u64(23);
        for case in 0..300 {
            let (tw, th) = (rng.random_range(1..40u32), rng.random_range(1..40u32));
            let (w, h) = (
                tw + rng.random_range(0..30u32),
                th + rng.random_range(0..8u32),
            );
            let img = Image::from_fn(w, h, |_, _| rng.random()).unwrap();
            let templ = Image::from_fn(tw, th, |_, _| rng.random()).unwrap();
            let mask = (case % 2 == 0)
                .then(|| Image::from_fn(tw, th, |_, _| rng.random_range(0..3u8)).unwrap());
            let t = Template::new(&templ, mask.as_ref()).unwrap();
            let got = window_sums(&img, &t).unwrap();
            let (ow, oh) = (w - tw + 1, h - th + 1);
            for y in 0..oh {
                for x in 0..ow {
                    let mut want = [0u32; 3];
                    for j in 0..th {
                        for i in 0..tw {
                            if mask.as_ref().is_some_and(|m| m.get(i, j) == Some(0)) {
                                continue;
                            }
                            let p = img.get(x + i, y + j).unwrap() as u32;
                            want[0] += p;
                            want[1] += p * p;
                            want[2] += templ.get(i, j).unwrap() as u32 * p;
                        }
                    }
                    assert_eq!(
                        got[(y * ow + x) as usize],
                        want,
                        "case {case} at ({x}, {y})"
                    );
                }
            }
        }
    }

    #[test]
    fn isqrt_is_the_floor() {
        for v in [
            0u64,
            1,
            2,
            3,
            4,
            15,
            16,
            17,
            1 << 40,
            (1 << 62) - 1,
            123_456_789_012,
        ] {
            let r = isqrt(v);
            assert!(r * r <= v && (r + 1) * (r + 1) > v, "{v}: {r}");
        }
    }

    #[test]
    fn the_fast_root_and_division_are_exact() {
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        for i in 0..200_000u64 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let v = x >> (2 + i % 60);
            assert_eq!(isqrt_fast(v), isqrt(v), "isqrt {v}");
            let d = (x.rotate_left(17) >> (33 + i % 31)).max(1);
            let n = x >> (1 + i % 62);
            assert_eq!(div_fast(n, d), n / d, "{n} / {d}");
        }
        for v in [(1u64 << 62) - 1, 1 << 60, (1 << 31) * (1 << 31) - 1] {
            assert_eq!(isqrt_fast(v), isqrt(v));
        }
    }

    #[test]
    fn an_exact_copy_scores_one() {
        let img = Image::from_fn(40, 30, |x, y| {
            ((x.wrapping_mul(2654435761) ^ y.wrapping_mul(40503)).wrapping_mul(2246822519) >> 24)
                as u8
        })
        .unwrap();
        let templ = Image::from_fn(9, 7, |x, y| img.get(x + 11, y + 5).unwrap()).unwrap();
        for m in Method::ALL {
            let s = match_template(&img, &templ, m, None).unwrap();
            let any = if m.lower_is_better() {
                i32::MAX
            } else {
                i32::MIN
            };
            let p = find_peaks(&s, m, any, 0, 1);
            if m == Method::CCoeffNormed || m == Method::SqDiff || m == Method::SqDiffNormed {
                assert_eq!((p[0].x, p[0].y), (11, 5), "{m:?}");
            }
        }
        let s = match_template(&img, &templ, Method::CCoeffNormed, None).unwrap();
        assert_eq!(s.get(11, 5), Some(SCORE_ONE));
        let s = match_template(&img, &templ, Method::SqDiff, None).unwrap();
        assert_eq!(s.get(11, 5), Some(0));
    }

    #[test]
    fn the_rootless_test_keeps_every_window_the_bound_keeps() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        let (mut kept, mut extra) = (0usize, 0usize);
        for case in 0..120 {
            let (w, h) = (rng.random_range(8..90u32), rng.random_range(8..60u32));
            let flat = case % 3 == 0;
            let img = Image::from_fn(w, h, |_, _| {
                if flat {
                    100 + rng.random_range(0..3u8)
                } else {
                    rng.random::<u8>()
                }
            })
            .unwrap();
            let (tw, th) = (
                rng.random_range(2..=w.min(30)),
                rng.random_range(2..=h.min(30)),
            );
            let templ = Image::from_fn(tw, th, |_, _| rng.random::<u8>()).unwrap();
            let t = Template::new(&templ, None).unwrap();
            let (ow, oh) = t.output_size(&img).unwrap();
            let bs = BoxSums::new(&img);
            let x = cross_sums(&img, &t).unwrap();
            let b = (t.n as u64 * t.t2 as u64 - t.t1 as u64 * t.t1 as u64) as f64;
            for thr in [1, 500, 3000, 9830, 20000] {
                let mut need = vec![true; ow as usize];
                for y in 0..oh {
                    let xr = &x[(y * ow) as usize..((y + 1) * ow) as usize];
                    windows_needed(&bs, &t, y as usize, xr, thr, &mut need);
                    for (i, (&nd, &xv)) in need.iter().zip(xr).enumerate() {
                        let (s1, s2) = bs.window(i as u32, y, tw, th);
                        let by_bound = ccoeff_normed_bound(
                            t.n as f64,
                            t.t1 as f64,
                            b,
                            s1 as f64,
                            s2 as f64,
                            xv as f64,
                        )
                        .is_none_or(|q| q >= thr as f64 - 0.5);
                        assert!(
                            nd || !by_bound,
                            "case {case}, threshold {thr}, window {i},{y}"
                        );
                        kept += by_bound as usize;
                        extra += (nd && !by_bound) as usize;
                    }
                }
            }
        }
        // It scores hardly more windows than the bound (measured: 2 more of 102,351).
        assert!(kept > 10_000, "{kept}");
        assert!(extra * 100 <= kept, "{extra} more than the bound's {kept}");
    }

    #[test]
    fn thresholded_maps_keep_every_score_at_or_above_the_threshold() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let mut skipped = 0usize;
        let mut total = 0usize;
        for case in 0..200 {
            let (w, h) = (rng.random_range(6..80u32), rng.random_range(6..60u32));
            // Noise, ramps, near-flat patches (tiny variances: the bound's slack) and
            // two-level images.
            let kind = case % 4;
            let img = Image::from_fn(w, h, |x, y| match kind {
                0 => rng.random::<u8>(),
                1 => ((x * 7 + y * 3) % 256) as u8,
                2 => 100 + rng.random_range(0..2u8) * ((x + y) % 2) as u8,
                _ => [10u8, 240][(rng.random::<u8>() > 120) as usize],
            })
            .unwrap();
            let (tw, th) = (
                rng.random_range(1..=w.min(36)),
                rng.random_range(1..=h.min(36)),
            );
            let (ox, oy) = (rng.random_range(0..=w - tw), rng.random_range(0..=h - th));
            let templ = Image::from_fn(tw, th, |x, y| {
                let v = img.get(ox + x, oy + y).unwrap();
                if case % 3 == 0 {
                    v.saturating_add(rng.random_range(0..40))
                } else {
                    v
                }
            })
            .unwrap();
            let t = Template::new(&templ, None).unwrap();
            let exact = match_templates(&img, std::slice::from_ref(&t), Method::CCoeffNormed)
                .unwrap()
                .remove(0);
            for thr in [1, 3000, 9830, 20000, SCORE_ONE] {
                let got = match_templates_above(
                    &img,
                    std::slice::from_ref(&t),
                    Method::CCoeffNormed,
                    thr,
                )
                .unwrap()
                .remove(0);
                for (&g, &e) in got.as_slice().iter().zip(exact.as_slice()) {
                    if e >= thr {
                        assert_eq!(g, e, "case {case}, threshold {thr}");
                    } else {
                        assert!(g < thr, "case {case}, threshold {thr}: {g} for {e}");
                    }
                    skipped += (g == thr - 1 && e != thr - 1) as usize;
                    total += 1;
                }
                assert_eq!(
                    find_peaks(&got, Method::CCoeffNormed, thr, 2, 50),
                    find_peaks(&exact, Method::CCoeffNormed, thr, 2, 50)
                );
            }
        }
        // The bound does its work: most windows are not scored exactly.
        assert!(skipped * 2 > total, "{skipped} of {total} skipped");
        // Other methods, and non-positive thresholds, give the exact maps.
        let img = Image::from_fn(30, 20, |x, y| (x * 9 + y * 17) as u8).unwrap();
        let t = Template::new(
            &Image::from_fn(5, 4, |x, y| (x * y * 11) as u8).unwrap(),
            None,
        )
        .unwrap();
        for m in Method::ALL {
            for thr in [-5, 0, 9830] {
                if m == Method::CCoeffNormed && thr > 0 {
                    continue;
                }
                assert_eq!(
                    match_templates_above(&img, std::slice::from_ref(&t), m, thr).unwrap(),
                    match_templates(&img, std::slice::from_ref(&t), m).unwrap()
                );
            }
        }
    }

    #[test]
    fn the_padded_transform_gives_the_direct_sums() {
        assert_eq!(
            [1, 7, 13, 97, 121, 127, 128].map(fft::smooth),
            [1, 8, 15, 100, 125, 128, 128]
        );
        // Prime and smooth sizes, so that the transform is padded (or not) on either axis.
        for (w, h, tw, th) in [(97, 61, 13, 11), (64, 45, 20, 20), (131, 29, 27, 9)] {
            let img =
                Image::from_fn(w, h, |x, y| ((x * 37 + y * 101 + x * y) % 256) as u8).unwrap();
            let templ = Image::from_fn(tw, th, |x, y| ((x * 53 + y * 29) % 256) as u8).unwrap();
            let t = Template::new(&templ, None).unwrap();
            let (ow, oh) = t.output_size(&img).unwrap();
            let by_fft = fft::Spectrum::new(&img).correlate(&templ, ow, oh);
            assert_eq!(
                by_fft,
                Some(cross_sums(&img, &t).unwrap()),
                "{w}x{h}, {tw}x{th}"
            );
        }
    }

    #[test]
    fn flat_gives_zero() {
        let img = Image::filled(20, 20, 77).unwrap();
        let templ = Image::from_fn(5, 5, |x, _| x as u8 * 40).unwrap();
        let s = match_template(&img, &templ, Method::CCoeffNormed, None).unwrap();
        assert!(s.as_slice().iter().all(|&v| v == 0));
        let flat = Image::filled(5, 5, 3).unwrap();
        let s = match_template(&img, &flat, Method::CCoeffNormed, None).unwrap();
        assert!(s.as_slice().iter().all(|&v| v == 0));
    }
}
