//! Pyramidal Lucas-Kanade tracking of a list of points, in integers: the arithmetic of
//! OpenCV's `calcOpticalFlowPyrLK` with fixed point where OpenCV uses floats.
//!
//! What is the same as OpenCV: the Gaussian pyramids (`pyrDown`, reflect-101), the number of
//! levels (a level is added while the next one stays larger than the window), the Scharr
//! derivatives of the first frame ([`scharr`]: 3-10-3 smoothing, exact `i16`, zero outside
//! the image), the bilinear sampling with 14-bit weights rounded from the fraction, the patch
//! values (intensities in 1/32, derivatives in Scharr units, rounded as `CV_DESCALE`), the
//! bounds tests that lose a point, the minimum-eigenvalue test, the iteration with its two
//! early stops (the step's squared length at most `eps^2`; a step that undoes the previous
//! one to within 0.01 px, halved), and the error (mean absolute difference of the final
//! patches, in grey levels).
//!
//! What is fixed point here (documented choices; the GPU does the same bit for bit):
//! - positions are `i32` in 1/16384 px ([`FRAC_BITS`]); a point's position at level `L` is
//!   its level-0 position shifted right by `L` (floored);
//! - the window sums `A11 = sum Ix^2`, `A12`, `A22`, `b1 = sum (J - I) Ix`, `b2` are exact
//!   64-bit integers; before the 2x2 solve all five are shifted right by a common `s` that
//!   brings the largest below 2^30, the determinant and the two numerators are exact 64-bit
//!   products, and the step `n / det` is rounded to 1/16384 px by an exact integer long
//!   division (both shifted right by a common amount below 2^31 first) ([`solve_step`]);
//!   a step beyond 2^15 px is clamped to it (the point then leaves the image and is lost);
//! - the minimum-eigenvalue test is `lambda_min(A) >= T` with `T = ceil(min_eig * win^2 *
//!   2^20)` (OpenCV's `minEig` is `lambda_min / win^2 / 2^20`), decided exactly as `A - T I`
//!   positive semidefinite on the matrix shifted as above;
//! - one deliberate difference: a point skipped at a coarse level (its window outside that
//!   level, or too flat there) carries its guess, scaled, to the next level; OpenCV carries
//!   the unscaled value.
//!
//! ```
//! use vehicle_vision_cpu::flow::{track, FlowParams};
//! use vehicle_vision_cpu::Image;
//! // A smooth blob pattern, and the same moved right by 3 px and down by 1 px.
//! let f = |x: f64, y: f64| (128.0 + 60.0 * (x / 5.0).sin() * (y / 7.0).cos()) as u8;
//! let a = Image::<u8>::from_fn(96, 80, |x, y| f(x as f64, y as f64)).unwrap();
//! let b = Image::<u8>::from_fn(96, 80, |x, y| f(x as f64 - 3.0, y as f64 - 1.0)).unwrap();
//! let out = track(&a, &b, &[[48.0, 40.0]], &FlowParams::default()).unwrap();
//! let t = out.tracks[0];
//! assert!(t.status);
//! assert!((t.x2 - 51.0).abs() < 0.1 && (t.y2 - 41.0).abs() < 0.1, "{t:?}");
//! ```

use crate::border::Border;
use crate::filter::{pyr_down_size, pyramid};
use crate::image::ensure_not_empty;
use crate::{par, Error, Image, Result};

/// Fraction bits of a position (1/16384 px) and of the bilinear weights (OpenCV's W_BITS).
pub const FRAC_BITS: u32 = 14;
/// One pixel in position units.
pub const ONE: i32 = 1 << FRAC_BITS;
/// The largest window side accepted, pixels.
pub const MAX_WIN: u32 = 63;
/// The largest `max_level` accepted.
pub const MAX_LEVEL: u32 = 8;
/// The largest step one iteration takes, position units (2^15 px).
pub const MAX_STEP: i32 = 1 << 29;
/// The oscillation stop: a step undoing the previous one to within this (0.01 px, rounded
/// up to whole units: `|d + d_prev| < 164`).
pub const OSCILLATION: i32 = 164;
/// Points farther than this from the origin, px, are rejected as input.
pub const MAX_COORD: f32 = 65536.0;

/// Parameters of [`track`] (OpenCV's `calcOpticalFlowPyrLK` arguments and defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowParams {
    /// Window side, pixels, 3 to [`MAX_WIN`] (default 21).
    pub win: u32,
    /// The coarsest pyramid level, 0 to [`MAX_LEVEL`] (default 3: four levels); fewer are
    /// used when the frame is too small ([`levels_used`]).
    pub max_level: u32,
    /// Iterations a level at most, 1 to 100 (default 30).
    pub iters: u32,
    /// Stop a level when the step is at most this long, px, in `[0, 1]` (default 0.01).
    pub eps: f64,
    /// Lose a point whose window's minimum eigenvalue, in OpenCV's units, is below this, in
    /// `[0, 1]` (default 1e-4).
    pub min_eig: f64,
}

impl Default for FlowParams {
    fn default() -> Self {
        FlowParams {
            win: 21,
            max_level: 3,
            iters: 30,
            eps: 0.01,
            min_eig: 1e-4,
        }
    }
}

/// The integer constants of a [`FlowParams`], computed once on the host for both sides.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FlowConsts {
    /// Window side, pixels.
    pub win: u32,
    /// Half the window, `(win - 1) / 2` px, in position units.
    pub half: i32,
    /// Iterations a level.
    pub iters: u32,
    /// `round(eps * 16384)^2`.
    pub eps2: u32,
    /// The minimum-eigenvalue threshold `T` on the raw window sums.
    pub min_eig: u64,
}

impl FlowParams {
    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        if self.win < 3 || self.win > MAX_WIN {
            return Err(Error::invalid(
                "win",
                format!("{} is not in 3..={MAX_WIN}", self.win),
            ));
        }
        if self.max_level > MAX_LEVEL {
            return Err(Error::invalid(
                "max_level",
                format!("{} exceeds {MAX_LEVEL}", self.max_level),
            ));
        }
        if self.iters == 0 || self.iters > 100 {
            return Err(Error::invalid(
                "iters",
                format!("{} is not in 1..=100", self.iters),
            ));
        }
        if !(0.0..=1.0).contains(&self.eps) {
            return Err(Error::invalid(
                "eps",
                format!("{} is not in [0, 1] px", self.eps),
            ));
        }
        if !(0.0..=1.0).contains(&self.min_eig) {
            return Err(Error::invalid(
                "min_eig",
                format!("{} is not in [0, 1]", self.min_eig),
            ));
        }
        Ok(())
    }

    /// The integer constants (checked).
    pub fn consts(&self) -> Result<FlowConsts> {
        self.validate()?;
        let e = (self.eps * ONE as f64).round() as u32;
        let area = (self.win * self.win) as f64;
        Ok(FlowConsts {
            win: self.win,
            half: ((self.win as i32 - 1) << FRAC_BITS) / 2,
            iters: self.iters,
            eps2: e * e,
            min_eig: (self.min_eig * area * (1u64 << 20) as f64).ceil() as u64,
        })
    }
}

/// One tracked point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Track {
    /// Where the point was in the first frame, px (as given).
    pub x: f32,
    /// Row of the point in the first frame, px.
    pub y: f32,
    /// Where it is in the second frame, px (meaningful where `status`).
    pub x2: f32,
    /// Row in the second frame, px.
    pub y2: f32,
    /// True where the point was tracked (inside the frames, textured enough).
    pub status: bool,
    /// Mean absolute difference of the final windows, grey levels (0 where lost).
    pub error: f32,
}

/// The fixed-point result of one point, as both sides compute it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RawTrack {
    /// Position in the second frame, 1/16384 px.
    pub x2: i32,
    /// Row, 1/16384 px.
    pub y2: i32,
    /// 1 tracked, 0 lost.
    pub status: u32,
    /// Sum of absolute differences of the final windows, in 1/32 grey levels.
    pub err_sum: u32,
}

/// The result of [`track`].
#[derive(Debug, Clone, PartialEq)]
pub struct FlowResult {
    /// One entry per input point, in input order.
    pub tracks: Vec<Track>,
    /// The coarsest level used (below `max_level` on small frames).
    pub levels_used: u32,
}

/// The coarsest pyramid level OpenCV would use: levels are added while the next one is
/// larger than the window in both directions.
pub fn levels_used(width: u32, height: u32, win: u32, max_level: u32) -> u32 {
    let (mut w, mut h) = (width, height);
    let mut l = 0;
    while l < max_level {
        let (nw, nh) = pyr_down_size(w, h);
        if nw <= win || nh <= win {
            break;
        }
        (w, h) = (nw, nh);
        l += 1;
    }
    l
}

/// Positions in 1/16384 px of points in pixels; a point that is not finite or is beyond
/// [`MAX_COORD`] is an error naming its index.
pub fn to_fixed(points: &[[f32; 2]]) -> Result<Vec<[i32; 2]>> {
    points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            if !p.iter().all(|v| v.is_finite() && v.abs() <= MAX_COORD) {
                return Err(Error::invalid(
                    "points",
                    format!(
                        "point {i} ({}, {}) is not finite or beyond {MAX_COORD} px",
                        p[0], p[1]
                    ),
                ));
            }
            Ok([
                (p[0] as f64 * ONE as f64).round() as i32,
                (p[1] as f64 * ONE as f64).round() as i32,
            ])
        })
        .collect()
}

/// OpenCV's LK derivatives: `(Ix, Iy)`, 3-10-3 Scharr without normalisation (at most 4080 in
/// magnitude), reflect-101 border.
pub fn scharr(img: &Image<u8>) -> Result<(Image<i16>, Image<i16>)> {
    ensure_not_empty("img", img)?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    let s = img.as_slice();
    let mut dx = Image::<i16>::new(w as u32, h as u32)?;
    let mut dy = Image::<i16>::new(w as u32, h as u32)?;
    par::row_bands2(
        dx.as_mut_slice(),
        w,
        dy.as_mut_slice(),
        w,
        4,
        |y0, bx, by| {
            let mut t0 = vec![0i32; w];
            let mut t1 = vec![0i32; w];
            let rows = bx.chunks_exact_mut(w).zip(by.chunks_exact_mut(w));
            for (r, (ox, oy)) in rows.enumerate() {
                let y = (y0 + r) as i64;
                let r0 = &s[Border::Reflect101.index(y - 1, h) * w..][..w];
                let r1 = &s[y as usize * w..][..w];
                let r2 = &s[Border::Reflect101.index(y + 1, h) * w..][..w];
                for (((a, b), c), (p, q)) in
                    r0.iter().zip(r1).zip(r2).zip(t0.iter_mut().zip(&mut t1))
                {
                    *p = (*a as i32 + *c as i32) * 3 + *b as i32 * 10;
                    *q = *c as i32 - *a as i32;
                }
                let at = |x: usize| {
                    let xl = Border::Reflect101.index(x as i64 - 1, w);
                    let xr = Border::Reflect101.index(x as i64 + 1, w);
                    (
                        (t0[xr] - t0[xl]) as i16,
                        ((t1[xr] + t1[xl]) * 3 + t1[x] * 10) as i16,
                    )
                };
                (ox[0], oy[0]) = at(0);
                if w > 1 {
                    (ox[w - 1], oy[w - 1]) = at(w - 1);
                }
                if w > 2 {
                    // The interior: both neighbours inside, plain slices (vectorised).
                    let inner = ox[1..w - 1].iter_mut().zip(&mut oy[1..w - 1]);
                    let taps = t0
                        .iter()
                        .zip(&t0[2..])
                        .zip(t1.iter().zip(&t1[1..]).zip(&t1[2..]));
                    for ((o, q), ((l0, r0), ((l1, m1), r1))) in inner.zip(taps) {
                        *o = (r0 - l0) as i16;
                        *q = ((r1 + l1) * 3 + m1 * 10) as i16;
                    }
                }
            }
        },
    );
    Ok((dx, dy))
}

/// The four bilinear weights (sum 16384) of a fraction `(fx, fy)` in 1/16384.
#[inline]
pub fn weights(fx: i32, fy: i32) -> [i32; 4] {
    let (s, h) = (ONE, ONE / 2);
    let w00 = ((s - fx) * (s - fy) + h) >> FRAC_BITS;
    let w01 = (fx * (s - fy) + h) >> FRAC_BITS;
    let w10 = ((s - fx) * fy + h) >> FRAC_BITS;
    [w00, w01, w10, s - w00 - w01 - w10]
}

/// Bit length of a non-negative `v` (0 for 0).
#[inline]
fn bitlen(v: u64) -> u32 {
    64 - v.leading_zeros()
}

/// `round(n / d)` in 1/16384 units for `d > 0`, exactly: both shifted right by a common
/// amount that brings them below 2^31, then long division with 15 fraction bits, rounded
/// half up in magnitude; clamped to [`MAX_STEP`].
#[inline]
pub fn div_q14(n: i64, d: i64) -> i32 {
    let m = n.unsigned_abs();
    let t = bitlen(m.max(d as u64)).saturating_sub(31);
    let (m, d) = ((m >> t) as u32, ((d as u64) >> t) as u32);
    let mag = if d == 0 || m / d >= (1 << 15) {
        MAX_STEP
    } else {
        let mut q = m / d;
        let mut r = m % d;
        for _ in 0..15 {
            r <<= 1;
            q <<= 1;
            if r >= d {
                r -= d;
                q |= 1;
            }
        }
        ((q + 1) >> 1) as i32
    };
    if n < 0 {
        -mag
    } else {
        mag
    }
}

/// The common right shift that brings every one of `v` below 2^30.
#[inline]
pub fn norm_shift(v: &[i64]) -> u32 {
    let m = v.iter().map(|x| x.unsigned_abs()).max().unwrap_or(0);
    bitlen(m).saturating_sub(30)
}

/// Whether `lambda_min([[a11, a12], [a12, a22]]) >= t`, decided on the shifted matrix.
pub fn textured(a11: i64, a12: i64, a22: i64, t: u64) -> bool {
    let s = norm_shift(&[a11, a22, a12]);
    let (a11, a12, a22) = (a11 >> s, a12 >> s, a22 >> s);
    let t = (t >> s) as i64;
    a11 >= t && a22 >= t && (a11 - t) * (a22 - t) >= a12 * a12
}

/// One Lucas-Kanade step `A^-1 b` in 1/16384 px, `None` when the shifted system is singular.
pub fn solve_step(a: [i64; 3], b1: i64, b2: i64) -> Option<[i32; 2]> {
    let s = norm_shift(&[a[0], a[1], a[2], b1, b2]);
    let (a11, a12, a22, c1, c2) = (a[0] >> s, a[1] >> s, a[2] >> s, b1 >> s, b2 >> s);
    let det = a11 * a22 - a12 * a12;
    if det <= 0 {
        return None;
    }
    Some([
        div_q14(a12 * c2 - a22 * c1, det),
        div_q14(a12 * c1 - a11 * c2, det),
    ])
}

/// One pyramid level of the two frames: the first frame, its Scharr derivatives, the second.
pub struct Level<'a> {
    /// The first frame at this level.
    pub prev: &'a Image<u8>,
    /// Its `Ix`.
    pub dx: &'a Image<i16>,
    /// Its `Iy`.
    pub dy: &'a Image<i16>,
    /// The second frame at this level.
    pub next: &'a Image<u8>,
}

#[inline]
fn bilinear_u8(s: &[u8], w: usize, h: usize, x: i32, y: i32, wt: &[i32; 4]) -> i32 {
    let x0 = Border::Reflect101.index(x as i64, w);
    let x1 = Border::Reflect101.index(x as i64 + 1, w);
    let y0 = Border::Reflect101.index(y as i64, h) * w;
    let y1 = Border::Reflect101.index(y as i64 + 1, h) * w;
    let v = wt[0] * s[y0 + x0] as i32
        + wt[1] * s[y0 + x1] as i32
        + wt[2] * s[y1 + x0] as i32
        + wt[3] * s[y1 + x1] as i32;
    (v + (1 << 8)) >> 9
}

#[inline]
fn deriv_at(s: &[i16], w: usize, h: usize, x: i32, y: i32) -> i32 {
    if x < 0 || y < 0 || x as usize >= w || y as usize >= h {
        0
    } else {
        s[y as usize * w + x as usize] as i32
    }
}

#[inline]
fn bilinear_i16(s: &[i16], w: usize, h: usize, x: i32, y: i32, wt: &[i32; 4]) -> i32 {
    let v = wt[0] * deriv_at(s, w, h, x, y)
        + wt[1] * deriv_at(s, w, h, x + 1, y)
        + wt[2] * deriv_at(s, w, h, x, y + 1)
        + wt[3] * deriv_at(s, w, h, x + 1, y + 1);
    (v + (1 << 13)) >> 14
}

fn outside(ix: i32, iy: i32, win: u32, w: usize, h: usize) -> bool {
    ix < -(win as i32) || ix >= w as i32 || iy < -(win as i32) || iy >= h as i32
}

/// Samples the second frame's window at top-left `tl` into `out` (1/32 grey levels).
#[inline(always)]
fn sample_next(next: &Image<u8>, tl: [i32; 2], win: usize, out: &mut [i32]) {
    let (w, h) = (next.width() as usize, next.height() as usize);
    let (ix, iy) = (tl[0] >> FRAC_BITS, tl[1] >> FRAC_BITS);
    let wt = weights(tl[0] & (ONE - 1), tl[1] & (ONE - 1));
    let s = next.as_slice();
    let inside = ix >= 0 && iy >= 0 && ix as usize + win < w && iy as usize + win < h;
    for yy in 0..win {
        let row = &mut out[yy * win..][..win];
        if inside {
            let r0 = &s[(iy as usize + yy) * w + ix as usize..][..win + 1];
            let r1 = &s[(iy as usize + yy + 1) * w + ix as usize..][..win + 1];
            let taps = r0.iter().zip(&r0[1..]).zip(r1.iter().zip(&r1[1..]));
            for (o, ((&a, &b), (&c, &d))) in row.iter_mut().zip(taps) {
                let v = wt[0] * a as i32 + wt[1] * b as i32 + wt[2] * c as i32 + wt[3] * d as i32;
                *o = (v + (1 << 8)) >> 9;
            }
        } else {
            for (x, o) in row.iter_mut().enumerate() {
                *o = bilinear_u8(s, w, h, ix + x as i32, iy + yy as i32, &wt);
            }
        }
    }
}

/// Tracks one point through the levels (`levels[0]` is the finest); `prev` in 1/16384 px.
/// Integer arithmetic only, so the AVX2 build (chosen at run time where present) gives the
/// same result.
pub fn track_point(levels: &[Level<'_>], prev: [i32; 2], c: &FlowConsts) -> RawTrack {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: AVX2 is present, checked just above.
        return unsafe { track_point_avx2(levels, prev, c) };
    }
    track_point_impl(levels, prev, c)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn track_point_avx2(levels: &[Level<'_>], prev: [i32; 2], c: &FlowConsts) -> RawTrack {
    track_point_impl(levels, prev, c)
}

#[inline(always)]
fn track_point_impl(levels: &[Level<'_>], prev: [i32; 2], c: &FlowConsts) -> RawTrack {
    let win = c.win as usize;
    let area = win * win;
    let mut ipatch = vec![0i32; area];
    let mut dxp = vec![0i32; area];
    let mut dyp = vec![0i32; area];
    let mut jpatch = vec![0i32; area];
    let top = levels.len() - 1;
    let mut center = [prev[0] >> top, prev[1] >> top];
    let mut status = 1u32;
    for l in (0..levels.len()).rev() {
        if l < top {
            center = [center[0] << 1, center[1] << 1];
        }
        let lv = &levels[l];
        let (w, h) = (lv.prev.width() as usize, lv.prev.height() as usize);
        let tl = [(prev[0] >> l) - c.half, (prev[1] >> l) - c.half];
        let (ix, iy) = (tl[0] >> FRAC_BITS, tl[1] >> FRAC_BITS);
        if outside(ix, iy, c.win, w, h) {
            if l == 0 {
                status = 0;
            }
            continue;
        }
        let wt = weights(tl[0] & (ONE - 1), tl[1] & (ONE - 1));
        let (mut a11, mut a12, mut a22) = (0i64, 0i64, 0i64);
        let (ps, xs, ys) = (lv.prev.as_slice(), lv.dx.as_slice(), lv.dy.as_slice());
        // Windows (and their one extra column and row) inside the level read plain slices.
        let inside = ix >= 0 && iy >= 0 && ix as usize + win < w && iy as usize + win < h;
        for yy in 0..win {
            let (sy, row) = (iy + yy as i32, yy * win);
            let (mut r11, mut r12, mut r22) = (0i32, 0i32, 0i32);
            if inside {
                let o0 = sy as usize * w + ix as usize;
                let o1 = o0 + w;
                let (p0, p1) = (&ps[o0..o0 + win + 1], &ps[o1..o1 + win + 1]);
                let (x0, x1) = (&xs[o0..o0 + win + 1], &xs[o1..o1 + win + 1]);
                let (y0, y1) = (&ys[o0..o0 + win + 1], &ys[o1..o1 + win + 1]);
                let (ir, xr, yr) = (
                    &mut ipatch[row..row + win],
                    &mut dxp[row..row + win],
                    &mut dyp[row..row + win],
                );
                let pix = p0.iter().zip(&p0[1..]).zip(p1.iter().zip(&p1[1..]));
                for (o, ((&a, &b), (&c, &d))) in ir.iter_mut().zip(pix) {
                    let v =
                        wt[0] * a as i32 + wt[1] * b as i32 + wt[2] * c as i32 + wt[3] * d as i32;
                    *o = (v + (1 << 8)) >> 9;
                }
                for (out, (r0, r1)) in [(&mut *xr, (x0, x1)), (&mut *yr, (y0, y1))] {
                    let taps = r0.iter().zip(&r0[1..]).zip(r1.iter().zip(&r1[1..]));
                    for (o, ((&a, &b), (&c, &d))) in out.iter_mut().zip(taps) {
                        let v = wt[0] * a as i32
                            + wt[1] * b as i32
                            + wt[2] * c as i32
                            + wt[3] * d as i32;
                        *o = (v + (1 << 13)) >> 14;
                    }
                }
                for (&gx, &gy) in xr.iter().zip(yr.iter()) {
                    r11 += gx * gx;
                    r12 += gx * gy;
                    r22 += gy * gy;
                }
            } else {
                for xx in 0..win {
                    let sx = ix + xx as i32;
                    let iv = bilinear_u8(ps, w, h, sx, sy, &wt);
                    let gx = bilinear_i16(xs, w, h, sx, sy, &wt);
                    let gy = bilinear_i16(ys, w, h, sx, sy, &wt);
                    ipatch[row + xx] = iv;
                    dxp[row + xx] = gx;
                    dyp[row + xx] = gy;
                    r11 += gx * gx;
                    r12 += gx * gy;
                    r22 += gy * gy;
                }
            }
            a11 += r11 as i64;
            a12 += r12 as i64;
            a22 += r22 as i64;
        }
        if !textured(a11, a12, a22, c.min_eig) {
            if l == 0 {
                status = 0;
            }
            continue;
        }
        let mut n = [center[0] - c.half, center[1] - c.half];
        let mut prev_d = [0i32; 2];
        for j in 0..c.iters {
            let (nx, ny) = (n[0] >> FRAC_BITS, n[1] >> FRAC_BITS);
            if outside(
                nx,
                ny,
                c.win,
                lv.next.width() as usize,
                lv.next.height() as usize,
            ) {
                if l == 0 {
                    status = 0;
                }
                break;
            }
            sample_next(lv.next, n, win, &mut jpatch);
            let (mut b1, mut b2) = (0i64, 0i64);
            // Row sums stay within i32 (|d Ix| < 2^25, at most 63 a row).
            let rows = jpatch
                .chunks_exact(win)
                .zip(ipatch.chunks_exact(win))
                .zip(dxp.chunks_exact(win).zip(dyp.chunks_exact(win)));
            for ((jr, ir), (xr, yr)) in rows {
                let (mut r1, mut r2) = (0i32, 0i32);
                for ((&j, &i), (&gx, &gy)) in jr.iter().zip(ir).zip(xr.iter().zip(yr)) {
                    let d = j - i;
                    r1 += d * gx;
                    r2 += d * gy;
                }
                b1 += r1 as i64;
                b2 += r2 as i64;
            }
            let Some(d) = solve_step([a11, a12, a22], b1, b2) else {
                break;
            };
            n = [n[0] + d[0], n[1] + d[1]];
            if d[0].abs() <= ONE
                && d[1].abs() <= ONE
                && (d[0] * d[0]) as u32 + (d[1] * d[1]) as u32 <= c.eps2
            {
                break;
            }
            if j > 0
                && (d[0] + prev_d[0]).abs() < OSCILLATION
                && (d[1] + prev_d[1]).abs() < OSCILLATION
            {
                n = [n[0] - (d[0] >> 1), n[1] - (d[1] >> 1)];
                break;
            }
            prev_d = d;
        }
        center = [n[0] + c.half, n[1] + c.half];
    }
    let mut err_sum = 0u32;
    if status == 1 {
        let lv = &levels[0];
        let n = [center[0] - c.half, center[1] - c.half];
        let (w, h) = (lv.next.width() as usize, lv.next.height() as usize);
        if outside(n[0] >> FRAC_BITS, n[1] >> FRAC_BITS, c.win, w, h) {
            status = 0;
        } else {
            sample_next(lv.next, n, win, &mut jpatch);
            err_sum = jpatch
                .iter()
                .zip(&ipatch)
                .map(|(&a, &b)| (a - b).unsigned_abs())
                .sum();
        }
    }
    RawTrack {
        x2: center[0],
        y2: center[1],
        status,
        err_sum,
    }
}

/// Checks two frames for [`track`]: same size, at least the window.
pub fn check_frames(prev: (u32, u32), next: (u32, u32), win: u32) -> Result<()> {
    crate::image::ensure_same_size("next", next, "prev", prev)?;
    if prev.0 < win || prev.1 < win {
        return Err(Error::invalid(
            "prev",
            format!(
                "{}x{} is smaller than the {win}x{win} window",
                prev.0, prev.1
            ),
        ));
    }
    Ok(())
}

/// The user-facing tracks of raw results.
pub fn finish(points: &[[f32; 2]], raw: &[RawTrack], win: u32) -> Vec<Track> {
    let scale = 1.0 / ONE as f64;
    points
        .iter()
        .zip(raw)
        .map(|(p, r)| {
            let ok = r.status == 1;
            Track {
                x: p[0],
                y: p[1],
                x2: (r.x2 as f64 * scale) as f32,
                y2: (r.y2 as f64 * scale) as f32,
                status: ok,
                error: if ok {
                    r.err_sum as f32 / (32 * win * win) as f32
                } else {
                    0.0
                },
            }
        })
        .collect()
}

/// The raw tracks of fixed-point points over prepared levels (finest first).
pub fn track_raw(levels: &[Level<'_>], pts: &[[i32; 2]], c: &FlowConsts) -> Vec<RawTrack> {
    par::map_items(pts, 8, |&p| track_point(levels, p, c))
}

/// Tracks `points` (px) from `prev` into `next`: one entry per point, in order.
pub fn track(
    prev: &Image<u8>,
    next: &Image<u8>,
    points: &[[f32; 2]],
    p: &FlowParams,
) -> Result<FlowResult> {
    let (raw, top) = track_fixed(prev, next, &to_fixed(points)?, p)?;
    Ok(FlowResult {
        tracks: finish(points, &raw, p.win),
        levels_used: top,
    })
}

/// [`track`] of fixed-point points (1/16384 px): the raw results and the coarsest level used.
pub fn track_fixed(
    prev: &Image<u8>,
    next: &Image<u8>,
    pts: &[[i32; 2]],
    p: &FlowParams,
) -> Result<(Vec<RawTrack>, u32)> {
    ensure_not_empty("prev", prev)?;
    ensure_not_empty("next", next)?;
    let c = p.consts()?;
    check_frames(prev.dimensions(), next.dimensions(), p.win)?;
    let top = levels_used(prev.width(), prev.height(), p.win, p.max_level);
    let pp = pyramid(prev, top + 1)?;
    let np = pyramid(next, top + 1)?;
    let ds = pp.iter().map(scharr).collect::<Result<Vec<_>>>()?;
    let levels: Vec<Level<'_>> = (0..=top as usize)
        .map(|l| Level {
            prev: &pp[l],
            dx: &ds[l].0,
            dy: &ds[l].1,
            next: &np[l],
        })
        .collect();
    Ok((track_raw(&levels, pts, &c), top))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn division_rounds_to_the_nearest_unit() {
        for &(n, d) in &[
            (1i64, 3i64),
            (-7, 2),
            (123456789, 1000),
            (5, 1 << 40),
            (1 << 50, 3),
        ] {
            let want =
                (n as f64 / d as f64 * ONE as f64).clamp(-(MAX_STEP as f64), MAX_STEP as f64);
            assert!(
                (div_q14(n, d) as f64 - want).abs() <= 0.5 + 1e-9,
                "{n} / {d}"
            );
        }
    }

    #[test]
    fn weights_sum_to_one() {
        for &(a, b) in &[(0, 0), (8192, 8192), (16383, 1), (100, 16000)] {
            assert_eq!(weights(a, b).iter().sum::<i32>(), ONE);
        }
    }
}
