//! Exact Euclidean distance transform and the IVVI distance-emphasis table: the CPU reference
//! of `shaders/distance.wgsl`.
//!
//! [`distance_transform`] gives, for every pixel, the squared Euclidean distance (px²) to the
//! nearest non-zero pixel, exactly, by Meijster, Roerdink and Hesselink's separable algorithm
//! ("A general algorithm for computing distance transforms in linear time", 2000): a column
//! pass of 1-D distances, then a row pass over the lower envelope of parabolas, whose
//! intersections are computed with integer floor division. Integers only, so the GPU gives the
//! same values. With no non-zero pixel at all, every distance is [`FAR`].

use crate::error::{Error, Result};
use crate::image::{ensure_not_empty, Image};

/// The squared distance reported when the image has no non-zero pixel.
pub const FAR: u32 = u32::MAX;
/// Largest image side (keeps every intermediate in `i32`).
pub const MAX_DISTANCE_SIDE: u32 = 16_384;

/// Floor division for a positive divisor.
#[inline]
pub fn floor_div(a: i32, b: i32) -> i32 {
    if a >= 0 {
        a / b
    } else {
        -((-a + b - 1) / b)
    }
}

fn check(img: &Image<u8>) -> Result<()> {
    ensure_not_empty("edges", img)?;
    check_side(img.width(), img.height())
}

/// Fails when a side exceeds [`MAX_DISTANCE_SIDE`] (both backends check with this).
pub fn check_side(width: u32, height: u32) -> Result<()> {
    let side = width.max(height);
    if side > MAX_DISTANCE_SIDE {
        return Err(Error::TooLarge {
            what: "distance transform side (px)",
            size: side as u64,
            limit: MAX_DISTANCE_SIDE as u64,
        });
    }
    Ok(())
}

/// The column pass: distance along the column to the nearest non-zero pixel, or `inf`.
/// Row by row (all columns at once), so it vectorises and stays in cache.
pub fn column_distances(img: &Image<u8>) -> Vec<i32> {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let inf = (w + h) as i32;
    let mut g = vec![inf; w * h];
    for y in 0..h {
        let src = img.row(y as u32);
        let (prev, cur) = g.split_at_mut(y * w);
        let cur = &mut cur[..w];
        if y == 0 {
            cur.iter_mut()
                .zip(src)
                .for_each(|(d, &p)| *d = if p != 0 { 0 } else { inf });
        } else {
            let above = &prev[(y - 1) * w..];
            cur.iter_mut()
                .zip(src)
                .zip(above)
                .for_each(|((d, &p), &a)| *d = if p != 0 { 0 } else { (a + 1).min(inf) });
        }
    }
    for y in (0..h.saturating_sub(1)).rev() {
        let (cur, next) = g.split_at_mut((y + 1) * w);
        let cur = &mut cur[y * w..];
        cur.iter_mut()
            .zip(&next[..w])
            .for_each(|(d, &b)| *d = (*d).min(b + 1));
    }
    g
}

/// The row pass over one row of column distances `g`, writing squared distances to `out`.
/// `s`, `t` are scratch of the row's length.
pub fn row_envelope(g: &[i32], out: &mut [u32], s: &mut [i32], t: &mut [i32], inf: i32) {
    let w = g.len() as i32;
    let f = |x: i32, i: i32| (x - i) * (x - i) + g[i as usize] * g[i as usize];
    let sep = |i: i32, u: i32| {
        floor_div(
            u * u - i * i + g[u as usize] * g[u as usize] - g[i as usize] * g[i as usize],
            2 * (u - i),
        )
    };
    let mut q: i32 = 0;
    s[0] = 0;
    t[0] = 0;
    for u in 1..w {
        while q >= 0 && f(t[q as usize], s[q as usize]) > f(t[q as usize], u) {
            q -= 1;
        }
        if q < 0 {
            q = 0;
            s[0] = u;
        } else {
            let wv = 1 + sep(s[q as usize], u);
            if wv < w {
                q += 1;
                s[q as usize] = u;
                t[q as usize] = wv;
            }
        }
    }
    for u in (0..w).rev() {
        let d = f(u, s[q as usize]);
        out[u as usize] = if d >= inf * inf { FAR } else { d as u32 };
        if u == t[q as usize] {
            q -= 1;
        }
    }
}

/// Squared Euclidean distance (px²) of every pixel to the nearest non-zero pixel; [`FAR`]
/// everywhere when there is none.
pub fn distance_transform(img: &Image<u8>) -> Result<Image<u32>> {
    check(img)?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    let inf = (w + h) as i32;
    let g = column_distances(img);
    let mut out = Image::<u32>::new(img.width(), img.height())?;
    // Rows are independent: bands of rows on the current pool (the same integers for any
    // thread count).
    crate::par::row_bands(out.as_mut_slice(), w, |y0, rows| {
        let (mut s, mut t) = (vec![0i32; w], vec![0i32; w]);
        for (i, row) in rows.chunks_mut(w).enumerate() {
            let y = y0 + i;
            row_envelope(&g[y * w..(y + 1) * w], row, &mut s, &mut t, inf);
        }
    });
    Ok(out)
}

/// The IVVI emphasis table over squared distances: `Lut(D) = round(255 (1 - sqrt(D /
/// d_max)))` for a distance `D = sqrt(d²) < d_max`, else 0. Built once on the host (the only
/// square roots); the GPU looks values up.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DistanceLut {
    d_max: u32,
    table: Vec<u8>,
}

impl DistanceLut {
    /// The table for `d_max` pixels (1..=512).
    pub fn new(d_max: u32) -> Result<Self> {
        if !(1..=512).contains(&d_max) {
            return Err(Error::invalid(
                "d_max",
                format!("{d_max} px is not in 1..=512"),
            ));
        }
        let n = (d_max * d_max) as usize;
        let table = (0..n)
            .map(|d2| {
                let d = (d2 as f64).sqrt();
                (255.0 * (1.0 - (d / d_max as f64).sqrt()))
                    .round()
                    .clamp(0.0, 255.0) as u8
            })
            .collect();
        Ok(DistanceLut { d_max, table })
    }

    /// The distance limit, pixels.
    pub fn d_max(&self) -> u32 {
        self.d_max
    }

    /// The emphasis of a squared distance.
    #[inline]
    pub fn get(&self, d2: u32) -> u8 {
        self.table.get(d2 as usize).copied().unwrap_or(0)
    }

    /// The table as words (one entry a word) for the GPU.
    pub fn to_words(&self) -> Vec<u32> {
        self.table.iter().map(|&v| v as u32).collect()
    }
}

/// Applies the emphasis table to squared distances.
pub fn apply_lut(dist_sq: &Image<u32>, lut: &DistanceLut) -> Result<Image<u8>> {
    ensure_not_empty("dist_sq", dist_sq)?;
    Image::from_vec(
        dist_sq.width(),
        dist_sq.height(),
        dist_sq.as_slice().iter().map(|&d| lut.get(d)).collect(),
    )
}

/// The mask of pixels whose `|response| > threshold` (255, else 0): the edge map of one
/// gradient component.
pub fn threshold_abs(response: &Image<i16>, threshold: i32) -> Result<Image<u8>> {
    ensure_not_empty("response", response)?;
    if threshold < 0 {
        return Err(Error::invalid("threshold", "must be >= 0"));
    }
    Image::from_vec(
        response.width(),
        response.height(),
        response
            .as_slice()
            .iter()
            .map(|&g| if (g as i32).abs() > threshold { 255 } else { 0 })
            .collect(),
    )
}

/// The vertical- and horizontal-edge distance images of the IVVI vehicle energy: squared
/// distances to the nearest pixel with `|gv| > tv` (Dv) and with `|gh| > th` (Dh).
pub fn edge_distances(
    gv: &Image<i16>,
    gh: &Image<i16>,
    tv: i32,
    th: i32,
) -> Result<(Image<u32>, Image<u32>)> {
    crate::image::ensure_same_size("gh", gh.dimensions(), "gv", gv.dimensions())?;
    Ok((
        distance_transform(&threshold_abs(gv, tv)?)?,
        distance_transform(&threshold_abs(gh, th)?)?,
    ))
}

/// Chamfer weights of [`chamfer_transform`]: 3 per straight step, 4 per diagonal step.
pub const CHAMFER_STRAIGHT: u32 = 3;
/// See [`CHAMFER_STRAIGHT`].
pub const CHAMFER_DIAGONAL: u32 = 4;
const CHAMFER_INF: u32 = 1 << 30;

/// One 1-D pass along a line of cells (indices from `idx`): `d[i] = min(d[i], d[i-1] + w)`
/// forwards, then backwards.
fn chamfer_line(d: &mut [u32], idx: impl Iterator<Item = usize> + Clone, w: u32) {
    let mut prev = CHAMFER_INF;
    for i in idx.clone() {
        prev = d[i].min(prev.saturating_add(w).min(CHAMFER_INF));
        d[i] = prev;
    }
    let v: Vec<usize> = idx.collect();
    let mut prev = CHAMFER_INF;
    for &i in v.iter().rev() {
        prev = d[i].min(prev.saturating_add(w).min(CHAMFER_INF));
        d[i] = prev;
    }
}

/// The 3-4 chamfer distance (straight steps 3, diagonal steps 4: `3 max(|dx|, |dy|) +
/// min(|dx|, |dy|)`, about 3x the Euclidean distance) to the nearest non-zero pixel, exactly;
/// [`FAR`] everywhere without one.
///
/// Computed as four 1-D passes — rows, columns, diagonals, anti-diagonals — each a min-plus
/// convolution with a linear cost along its direction. Their composition is the shortest path
/// on the 8-connected grid with those weights, whatever the order, and every line of a pass is
/// independent, so the GPU runs one invocation a line and gets the same integers.
pub fn chamfer_transform(img: &Image<u8>) -> Result<Image<u32>> {
    check(img)?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    let mut d: Vec<u32> = img
        .as_slice()
        .iter()
        .map(|&v| if v != 0 { 0 } else { CHAMFER_INF })
        .collect();
    for y in 0..h {
        chamfer_line(&mut d, (0..w).map(move |x| y * w + x), CHAMFER_STRAIGHT);
    }
    for x in 0..w {
        chamfer_line(&mut d, (0..h).map(move |y| y * w + x), CHAMFER_STRAIGHT);
    }
    // Diagonal k = x - y + (h - 1), from its top-left cell; anti-diagonal k = x + y.
    for k in 0..w + h - 1 {
        let (x0, y0) = if k >= h - 1 {
            (k - (h - 1), 0)
        } else {
            (0, h - 1 - k)
        };
        let n = (w - x0).min(h - y0);
        chamfer_line(
            &mut d,
            (0..n).map(move |t| (y0 + t) * w + x0 + t),
            CHAMFER_DIAGONAL,
        );
        let (ax, ay) = if k < w { (k, 0) } else { (w - 1, k - (w - 1)) };
        let m = (ax + 1).min(h - ay);
        chamfer_line(
            &mut d,
            (0..m).map(move |t| (ay + t) * w + ax - t),
            CHAMFER_DIAGONAL,
        );
    }
    let data = d
        .into_iter()
        .map(|v| if v >= CHAMFER_INF { FAR } else { v })
        .collect();
    Image::from_vec(img.width(), img.height(), data)
}

/// Brute force of [`chamfer_transform`], for tests.
#[doc(hidden)]
pub fn chamfer_brute_force(img: &Image<u8>) -> Image<u32> {
    brute_force(img, |a, b| (3 * a.max(b) + a.min(b)) as u32)
}

/// Brute force, for tests: the minimum of `metric(|dx|, |dy|)` over all non-zero pixels.
fn brute_force(img: &Image<u8>, metric: impl Fn(i64, i64) -> u32) -> Image<u32> {
    let pts: Vec<(i64, i64)> = (0..img.height())
        .flat_map(|y| (0..img.width()).map(move |x| (x, y)))
        .filter(|&(x, y)| img.get(x, y) != Some(0))
        .map(|(x, y)| (x as i64, y as i64))
        .collect();
    Image::from_fn(img.width(), img.height(), |x, y| {
        pts.iter()
            .map(|&(px, py)| metric((px - x as i64).abs(), (py - y as i64).abs()))
            .min()
            .unwrap_or(FAR)
    })
    .unwrap()
}

/// Brute force of [`distance_transform`], for tests.
#[doc(hidden)]
pub fn distance_brute_force(img: &Image<u8>) -> Image<u32> {
    brute_force(img, |a, b| (a * a + b * b) as u32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn equals_brute_force(w in 1u32..40, h in 1u32..40, seed in any::<u64>(), density in 0u32..40) {
            let mut state = seed | 1;
            let img = Image::from_fn(w, h, |_, _| {
                state ^= state << 13; state ^= state >> 7; state ^= state << 17;
                if (state % 100) < density as u64 { 255 } else { 0 }
            }).unwrap();
            prop_assert_eq!(distance_transform(&img).unwrap(), distance_brute_force(&img));
        }
    }

    proptest! {
        #[test]
        fn chamfer_equals_brute_force(w in 1u32..40, h in 1u32..40, seed in any::<u64>(), density in 0u32..30) {
            let mut state = seed | 1;
            let img = Image::from_fn(w, h, |_, _| {
                state ^= state << 13; state ^= state >> 7; state ^= state << 17;
                if (state % 100) < density as u64 { 255 } else { 0 }
            }).unwrap();
            prop_assert_eq!(chamfer_transform(&img).unwrap(), chamfer_brute_force(&img));
        }
    }

    #[test]
    fn lut_shape() {
        let l = DistanceLut::new(10).unwrap();
        assert_eq!(l.get(0), 255);
        assert_eq!(l.get(100), 0);
        assert!(l.get(25) < 255 && l.get(25) > 0);
        assert!(DistanceLut::new(0).is_err());
    }
}
