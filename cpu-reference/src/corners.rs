//! Corner responses (Shi-Tomasi's minimum eigenvalue, Harris) over a block of Sobel gradients,
//! in integers, and the corner selection of OpenCV's `goodFeaturesToTrack`.
//!
//! The gradients are the 3x3 Sobel derivatives `dx`, `dy` of [`crate::filter::sobel`]
//! (reflect-101 border, exact `i16`, at most 1020 in magnitude). Over a `block x block` window
//! (anchor `block / 2`, reflect-101 border, as OpenCV's unnormalised `boxFilter`) the sums
//! `A = sum dx^2`, `B = sum dx dy`, `C = sum dy^2` are exact `i32`s. The responses are
//!
//! - **minimum eigenvalue** `R = A + C - ceil(sqrt((A - C)^2 + 4 B^2))`, computed with an
//!   exact 64-bit integer square root: `R = floor(2 lambda_min)` where `lambda_min` is the
//!   smaller eigenvalue of `[[A, B], [B, C]]`. OpenCV's `cornerMinEigenVal` returns
//!   `lambda_min * s^2` with `s = 1 / (4 * block * 255)`, so OpenCV's value is `R s^2 / 2`
//!   up to float rounding;
//! - **Harris** `R = max(0, A C - B^2 - k (A + C)^2) >> 20` with `k` in 1/65536 units
//!   (`k (A + C)^2` floored): OpenCV's `cornerHarris` is this times `2^20 s^4`, negative
//!   values clipped (goodFeaturesToTrack drops them anyway).
//!
//! Both fit a `u32` for blocks up to 7, the largest accepted.
//!
//! Selection ([`select`]) is goodFeaturesToTrack's: keep the pixels (not on the image's outer
//! row or column) whose response is above `quality` times the image's maximum and not below
//! any of its 8 neighbours, order them strongest first, ties by the later raster position
//! first (OpenCV's pointer order, so the list is a total order), then accept greedily those at
//! least `min_distance` from every accepted one, up to `max_corners`. The threshold test is
//! `R * 65536 > max * q` with `q = round(quality * 65536)`, in exact integers.
//!
//! ```
//! use vehicle_vision_cpu::corners::{good_features, CornerParams, SelectParams};
//! use vehicle_vision_cpu::Image;
//! // A bright square on a dark field: its four corners are the strongest responses.
//! let img = Image::<u8>::from_fn(40, 40, |x, y| {
//!     if (10..30).contains(&x) && (10..30).contains(&y) { 200 } else { 20 }
//! }).unwrap();
//! let found = good_features(&img, &CornerParams::default(), &SelectParams::default()).unwrap();
//! assert_eq!(found.len(), 4);
//! for c in &found {
//!     assert!(c.x.abs_diff(10).min(c.x.abs_diff(29)) <= 1);
//!     assert!(c.y.abs_diff(10).min(c.y.abs_diff(29)) <= 1);
//! }
//! ```

use crate::filter::sobel;
use crate::image::ensure_not_empty;
use crate::{par, Border, Error, Image, Result};

/// The largest block side accepted (the responses fit a `u32` up to it).
pub const MAX_BLOCK: u32 = 7;

/// Which corner measure [`response`] computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Measure {
    /// Shi-Tomasi: the minimum eigenvalue (twice it, floored); OpenCV's default.
    MinEigen,
    /// Harris with `k = k_q16 / 65536` (OpenCV's usual 0.04 is 2621).
    Harris {
        /// `k` in 1/65536 units, below 65536.
        k_q16: u32,
    },
}

impl Measure {
    /// Harris with `k` (a fraction in `[0, 1)`), rounded to 1/65536.
    pub fn harris(k: f64) -> Result<Measure> {
        if !(0.0..1.0).contains(&k) {
            return Err(Error::invalid("k", format!("{k} is not in [0, 1)")));
        }
        Ok(Measure::Harris {
            k_q16: (k * 65536.0).round() as u32,
        })
    }

    /// The shader's code: 0 minimum eigenvalue, 1 Harris.
    pub const fn code(self) -> u32 {
        match self {
            Measure::MinEigen => 0,
            Measure::Harris { .. } => 1,
        }
    }

    /// `k` in 1/65536 (0 for the minimum eigenvalue).
    pub const fn k_q16(self) -> u32 {
        match self {
            Measure::MinEigen => 0,
            Measure::Harris { k_q16 } => k_q16,
        }
    }
}

/// Parameters of [`response`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CornerParams {
    /// Side of the summing window, pixels, 1 to [`MAX_BLOCK`] (OpenCV's `blockSize`, 3).
    pub block: u32,
    /// The corner measure.
    pub measure: Measure,
}

impl Default for CornerParams {
    /// OpenCV's goodFeaturesToTrack defaults: block 3, minimum eigenvalue.
    fn default() -> Self {
        CornerParams {
            block: 3,
            measure: Measure::MinEigen,
        }
    }
}

impl CornerParams {
    /// Checks the block size and `k`.
    pub fn validate(&self) -> Result<()> {
        if self.block == 0 || self.block > MAX_BLOCK {
            return Err(Error::invalid(
                "block",
                format!("{} is not in 1..={MAX_BLOCK}", self.block),
            ));
        }
        if self.measure.k_q16() >= 65536 {
            return Err(Error::invalid("k", "must be below 1"));
        }
        Ok(())
    }
}

/// Parameters of [`select`] (OpenCV's goodFeaturesToTrack arguments).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SelectParams {
    /// At most this many corners (0: no limit).
    pub max_corners: usize,
    /// Keep responses above `quality` times the maximum; in `(0, 1)`, default 0.01.
    pub quality: f64,
    /// Accepted corners are at least this far apart, pixels (0: no spacing); default 10.
    pub min_distance: f64,
}

impl Default for SelectParams {
    /// 500 corners, quality 0.01, 10 px apart (the `vv corners` defaults).
    fn default() -> Self {
        SelectParams {
            max_corners: 500,
            quality: 0.01,
            min_distance: 10.0,
        }
    }
}

impl SelectParams {
    /// `quality` in 1/65536 units, checked to be in `(0, 1)`.
    pub fn quality_q16(&self) -> Result<u32> {
        if !(self.quality > 0.0 && self.quality < 1.0) {
            return Err(Error::invalid(
                "quality",
                format!("{} is not in (0, 1)", self.quality),
            ));
        }
        Ok(((self.quality * 65536.0).round() as u32).clamp(1, 65535))
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        self.quality_q16()?;
        if !(self.min_distance >= 0.0 && self.min_distance <= 1e6) {
            return Err(Error::invalid(
                "min_distance",
                format!("{} is not in [0, 1e6] px", self.min_distance),
            ));
        }
        Ok(())
    }
}

/// One selected corner: a pixel and its response.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Corner {
    /// Column, pixels.
    pub x: u32,
    /// Row, pixels.
    pub y: u32,
    /// The response ([`response`]'s units).
    pub score: u32,
}

/// `ceil(sqrt(d))`, exactly, for `d < 2^60` (a float estimate corrected in integers).
#[inline]
pub fn ceil_sqrt(d: u64) -> u64 {
    // The correctly rounded f64 root is within one of the true root for d < 2^60.
    let t = (d as f64).sqrt().ceil() as u64;
    if t * t < d {
        t + 1
    } else if t > 0 && (t - 1) * (t - 1) >= d {
        t - 1
    } else {
        t
    }
}

/// The response of one pixel from its window sums (see the module docs).
#[inline]
pub fn response_of(a: i32, b: i32, c: i32, measure: Measure) -> u32 {
    let (a, b, c) = (a as i64, b as i64, c as i64);
    match measure {
        Measure::MinEigen => {
            let d = ((a - c) * (a - c) + 4 * b * b) as u64;
            let s = ceil_sqrt(d);
            (a + c - s as i64).max(0) as u32
        }
        Measure::Harris { k_q16 } => {
            let det = (a * c - b * b) as u64;
            let tr2 = ((a + c) * (a + c)) as u64;
            let ktr = (tr2 >> 16) * k_q16 as u64 + (((tr2 & 0xffff) * k_q16 as u64) >> 16);
            (det.saturating_sub(ktr) >> 20) as u32
        }
    }
}

/// The corner response of every pixel of `img` (see the module docs for the units).
pub fn response(img: &Image<u8>, p: &CornerParams) -> Result<Image<u32>> {
    ensure_not_empty("img", img)?;
    p.validate()?;
    let dx = sobel(img, 1, 0, 3, Border::Reflect101)?;
    let dy = sobel(img, 0, 1, 3, Border::Reflect101)?;
    response_from_gradients(&dx, &dy, p)
}

/// [`response`] from the Sobel gradients `dx`, `dy` (each at most 1020 in magnitude, as a 3x3
/// Sobel of 8-bit pixels gives).
pub fn response_from_gradients(
    dx: &Image<i16>,
    dy: &Image<i16>,
    p: &CornerParams,
) -> Result<Image<u32>> {
    ensure_not_empty("dx", dx)?;
    crate::image::ensure_same_size("dy", dy.dimensions(), "dx", dx.dimensions())?;
    p.validate()?;
    let (w, h) = (dx.width() as usize, dx.height() as usize);
    let (gx, gy) = (dx.as_slice(), dy.as_slice());
    let big = gx
        .iter()
        .chain(gy)
        .map(|v| v.unsigned_abs())
        .max()
        .unwrap_or(0);
    if big > 1020 {
        return Err(Error::invalid(
            "dx",
            format!("gradient magnitude {big} exceeds 1020 (not a 3x3 Sobel of 8-bit pixels)"),
        ));
    }
    let anchor = (p.block / 2) as i64;
    let offs: Vec<i64> = (0..p.block as i64).map(|k| k - anchor).collect();
    // Horizontal window sums of the three products, every row, as three planes (reflect-101
    // columns; the interior as plain slices, which vectorise).
    let blk = p.block as usize;
    let lo = anchor as usize;
    let hi = blk - 1 - lo;
    let mut hs = vec![0i32; 3 * w * h];
    par::row_bands_costing(&mut hs, 3 * w, 3 * blk, |y0, band| {
        let mut prod = vec![0i32; 3 * w];
        for (r, out) in band.chunks_exact_mut(3 * w).enumerate() {
            let y = y0 + r;
            let (rx, ry) = (&gx[y * w..][..w], &gy[y * w..][..w]);
            let (pa, rest) = prod.split_at_mut(w);
            let (pb, pc) = rest.split_at_mut(w);
            for x in 0..w {
                let (u, v) = (rx[x] as i32, ry[x] as i32);
                pa[x] = u * u;
                pb[x] = u * v;
                pc[x] = v * v;
            }
            for k in 0..3 {
                let src = &prod[k * w..(k + 1) * w];
                let dst = &mut out[k * w..(k + 1) * w];
                // The interior: the block's shifted rows added as whole slices.
                if w >= blk {
                    let n = w - blk + 1;
                    let inner = &mut dst[lo..lo + n];
                    inner.copy_from_slice(&src[..n]);
                    for j in 1..blk {
                        for (d, s) in inner.iter_mut().zip(&src[j..j + n]) {
                            *d += s;
                        }
                    }
                }
                let right = w.saturating_sub(hi).max(lo.min(w));
                for x in (0..lo.min(w)).chain(right..w) {
                    dst[x] = offs
                        .iter()
                        .map(|&o| src[Border::Reflect101.index(x as i64 + o, w)])
                        .sum();
                }
            }
        }
    });
    // Blocks up to 5 keep (A - C)^2 + 4 B^2 below 2^53: the minimum eigenvalue is exact in
    // f64 (integers, a correctly rounded square root, an exact check), which vectorises.
    let fast = p.measure == Measure::MinEigen && p.block <= 5;
    let mut out = Image::<u32>::new(w as u32, h as u32)?;
    par::row_bands_costing(out.as_mut_slice(), w, 3 * blk + 8, |y0, band| {
        let mut acc = vec![0i32; 3 * w];
        for (r, row) in band.chunks_exact_mut(w).enumerate() {
            let y = (y0 + r) as i64;
            acc.fill(0);
            for &o in &offs {
                let yy = Border::Reflect101.index(y + o, h) * 3 * w;
                for (a, q) in acc.iter_mut().zip(&hs[yy..yy + 3 * w]) {
                    *a += q;
                }
            }
            let (sa, rest) = acc.split_at(w);
            let (sb, sc) = rest.split_at(w);
            if fast {
                for (x, o) in row.iter_mut().enumerate() {
                    let (a, b, c) = (sa[x] as f64, sb[x] as f64, sc[x] as f64);
                    let d = (a - c) * (a - c) + 4.0 * b * b;
                    // The root rounded to an integer (adding and taking away 2^52 rounds to
                    // nearest; the root is below 2^27), within one of ceil(sqrt(d)); then
                    // corrected exactly. No float-to-integer conversion until the end, so the
                    // loop vectorises.
                    const MAGIC: f64 = 4_503_599_627_370_496.0; // 2^52
                    let mut t = (d.sqrt() + MAGIC) - MAGIC;
                    t += ((t * t) < d) as u8 as f64;
                    t -= (t >= 1.0 && (t - 1.0) * (t - 1.0) >= d) as u8 as f64;
                    *o = (a + c - t).max(0.0) as u32;
                }
            } else {
                for x in 0..w {
                    row[x] = response_of(sa[x], sb[x], sc[x], p.measure);
                }
            }
        }
    });
    Ok(out)
}

/// Whether `score` passes the quality threshold of a maximum `max` (see the module docs).
#[inline]
pub fn above_quality(score: u32, max: u32, quality_q16: u32) -> bool {
    (score as u64) << 16 > max as u64 * quality_q16 as u64
}

/// The candidates of `resp`: pixels off the outer rows and columns, above the quality
/// threshold and not below any of their 8 neighbours, in raster order; and the maximum
/// response (over every pixel) the threshold is relative to.
pub fn candidates(resp: &Image<u32>, quality_q16: u32) -> (u32, Vec<Corner>) {
    let (w, h) = (resp.width() as usize, resp.height() as usize);
    let s = resp.as_slice();
    let max = s.iter().copied().max().unwrap_or(0);
    // c * 65536 > max * q  <=>  c > floor(max * q / 65536), in integers.
    let thr = ((max as u64 * quality_q16 as u64) >> 16) as u32;
    let mut out = Vec::new();
    if w < 3 || h < 3 {
        return (max, out);
    }
    let rows: Vec<usize> = (1..h - 1).collect();
    let per_row = par::map_items(&rows, 16, |&y| {
        let mut v = Vec::new();
        let (up, mid, down) = (
            &s[(y - 1) * w..y * w],
            &s[y * w..(y + 1) * w],
            &s[(y + 1) * w..(y + 2) * w],
        );
        // A candidate is above the threshold (so not 0) and the maximum of its 3x3
        // neighbourhood: the column maxima, then their maxima in threes (plain slices, which
        // vectorise), then one pass for the flags.
        let col: Vec<u32> = up
            .iter()
            .zip(mid)
            .zip(down)
            .map(|((a, b), c)| (*a).max(*b).max(*c))
            .collect();
        let win = col.iter().zip(&col[1..]).zip(&col[2..]);
        let keep: Vec<bool> = win
            .zip(&mid[1..w - 1])
            .map(|(((a, b), c), &m)| m > thr && m >= (*a).max(*b).max(*c))
            .collect();
        for (i, _) in keep.iter().enumerate().filter(|(_, &k)| k) {
            v.push(Corner {
                x: (i + 1) as u32,
                y: y as u32,
                score: mid[i + 1],
            });
        }
        v
    });
    for v in per_row {
        out.extend(v);
    }
    (max, out)
}

/// Orders candidates strongest first, ties by the later raster position first (`width` is
/// the image's, for the raster index).
pub fn sort_candidates(cands: &mut [Corner], width: u32) {
    let key = |c: &Corner| c.y as u64 * width as u64 + c.x as u64;
    let fits = cands.iter().all(|c| c.x < width && key(c) < 1 << 32);
    if width == 0 || !fits {
        cands.sort_unstable_by(|a, b| b.score.cmp(&a.score).then(key(b).cmp(&key(a))));
        return;
    }
    // Score and raster index packed in one word: the same order, sorted as plain integers.
    let mut keys: Vec<u64> = cands
        .iter()
        .map(|c| ((c.score as u64) << 32) | key(c))
        .collect();
    keys.sort_unstable_by(|a, b| b.cmp(a));
    for (c, k) in cands.iter_mut().zip(keys) {
        let i = k & 0xffff_ffff;
        *c = Corner {
            x: (i % width as u64) as u32,
            y: (i / width as u64) as u32,
            score: (k >> 32) as u32,
        };
    }
}

/// goodFeaturesToTrack's greedy selection over candidates already in [`sort_candidates`]
/// order: each is accepted unless an accepted one lies closer than `min_distance` (squared
/// distance `< min_distance^2`), until `max_corners` are accepted (0: no limit).
pub fn space(sorted: &[Corner], width: u32, height: u32, p: &SelectParams) -> Vec<Corner> {
    let limit = if p.max_corners == 0 {
        usize::MAX
    } else {
        p.max_corners
    };
    let mut out: Vec<Corner> = Vec::new();
    if p.min_distance < 1.0 {
        out.extend(sorted.iter().take(limit));
        return out;
    }
    let md2 = p.min_distance * p.min_distance;
    let cell = p.min_distance.round().max(1.0) as u32;
    let gw = width.div_ceil(cell) as usize;
    let gh = height.div_ceil(cell) as usize;
    let mut grid: Vec<Vec<(u32, u32)>> = vec![Vec::new(); gw * gh];
    for c in sorted {
        if out.len() >= limit {
            break;
        }
        let (cx, cy) = ((c.x / cell) as usize, (c.y / cell) as usize);
        let mut good = true;
        'cells: for gy in cy.saturating_sub(1)..=(cy + 1).min(gh - 1) {
            for gx in cx.saturating_sub(1)..=(cx + 1).min(gw - 1) {
                for &(x, y) in &grid[gy * gw + gx] {
                    let (dx, dy) = (x as f64 - c.x as f64, y as f64 - c.y as f64);
                    if dx * dx + dy * dy < md2 {
                        good = false;
                        break 'cells;
                    }
                }
            }
        }
        if good {
            grid[cy * gw + cx].push((c.x, c.y));
            out.push(*c);
        }
    }
    out
}

/// Candidates, order and spacing of a response image: goodFeaturesToTrack's selection.
pub fn select(resp: &Image<u32>, p: &SelectParams) -> Result<Vec<Corner>> {
    p.validate()?;
    let (_, mut cands) = candidates(resp, p.quality_q16()?);
    sort_candidates(&mut cands, resp.width());
    Ok(space(&cands, resp.width(), resp.height(), p))
}

/// Response and selection: the corners of `img`, strongest first (empty on a flat image).
pub fn good_features(img: &Image<u8>, p: &CornerParams, sel: &SelectParams) -> Result<Vec<Corner>> {
    sel.validate()?;
    select(&response(img, p)?, sel)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_eigen_matches_the_closed_form() {
        for &(a, b, c) in &[(100, 0, 50), (900, 300, 400), (5, -2, 1), (7, 0, 7)] {
            let (af, bf, cf) = (a as f64, b as f64, c as f64);
            let l = (af + cf) - ((af - cf).powi(2) + 4.0 * bf * bf).sqrt();
            assert_eq!(response_of(a, b, c, Measure::MinEigen), l.floor() as u32);
        }
    }

    #[test]
    fn ceil_sqrt_is_exact() {
        let mut v: Vec<u64> = (0..5000).collect();
        for k in [1u64 << 26, (1 << 27) - 3, 94_906_265, (1 << 30) + 7] {
            for d in [-1i64, 0, 1] {
                v.push((k * k).wrapping_add_signed(d));
            }
        }
        for d in v {
            let s = ceil_sqrt(d);
            assert!(s * s >= d && (s == 0 || (s - 1) * (s - 1) < d), "{d}: {s}");
        }
    }

    #[test]
    fn flat_image_has_no_corners() {
        let img = Image::filled(30, 20, 77u8).unwrap();
        let c = good_features(&img, &CornerParams::default(), &SelectParams::default()).unwrap();
        assert!(c.is_empty());
    }
}
