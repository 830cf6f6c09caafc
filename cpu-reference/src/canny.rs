//! Canny edge detection on `u8` images: the CPU reference of `shaders/canny.wgsl`.
//!
//! The arithmetic is OpenCV's (`cv2.Canny(img, low, high, apertureSize=3, L2gradient)`),
//! all in integers:
//! 1. Sobel 3x3 `dx`, `dy` into `i16` with a replicated border;
//! 2. magnitude `|dx| + |dy|`, or `dx² + dy²` with squared thresholds for L2;
//! 3. non-maximum suppression along the gradient direction quantised with
//!    `tan 22.5° = 13573 / 2^15` (magnitudes outside the image count as 0): a pixel is a
//!    candidate when its magnitude is `> low` and a local maximum, strong when also `> high`;
//! 4. hysteresis: the edges are the candidates 8-connected to a strong one — exact
//!    reachability, so the result cannot depend on the order of traversal.
//!
//! Output 255 on edges, 0 elsewhere.
//!
//! One OpenCV quirk is deliberately not reproduced: `cv2.Canny` silently swaps a low threshold
//! above the high one; here that is an [`Error::InvalidInput`], as are negative or non-finite
//! thresholds.

use crate::error::{Error, Result};
use crate::image::{ensure_not_empty, Image};

/// `tan(22.5°)` in Q15, as OpenCV's `TG22`.
pub const TG22_Q15: i32 = 13573;

/// Pixel classes after non-maximum suppression.
pub mod class {
    /// Not an edge.
    pub const NONE: u8 = 0;
    /// A candidate (magnitude above the low threshold and a local maximum).
    pub const WEAK: u8 = 1;
    /// A candidate above the high threshold: a seed of hysteresis.
    pub const STRONG: u8 = 3;
}

/// Integer thresholds on the magnitude (squared for L2), prepared on the host.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct CannyThresholds {
    /// Candidates need a magnitude `> low`.
    pub low: i32,
    /// Strong candidates need a magnitude `> high`.
    pub high: i32,
    /// L2 magnitude (`dx² + dy²`) instead of L1 (`|dx| + |dy|`).
    pub l2: bool,
}

impl CannyThresholds {
    /// Thresholds from OpenCV-style parameters, in grey-level gradient units: `0 <= low <=
    /// high`, finite. For L2 they are clamped to 32767 and squared, then floored, as OpenCV.
    pub fn new(low: f64, high: f64, l2: bool) -> Result<Self> {
        for (arg, v) in [("low", low), ("high", high)] {
            if !v.is_finite() || v < 0.0 {
                return Err(Error::invalid(arg, format!("{v} must be finite and >= 0")));
            }
        }
        if low > high {
            return Err(Error::invalid(
                "low",
                format!("low threshold {low} is above the high threshold {high}"),
            ));
        }
        let (mut lo, mut hi) = (low, high);
        if l2 {
            lo = lo.min(32767.0);
            hi = hi.min(32767.0);
            lo *= lo;
            hi *= hi;
        }
        Ok(CannyThresholds {
            low: lo.floor().min(i32::MAX as f64) as i32,
            high: hi.floor().min(i32::MAX as f64) as i32,
            l2,
        })
    }
}

#[inline]
fn magnitude(dx: i16, dy: i16, l2: bool) -> i32 {
    let (x, y) = (dx as i32, dy as i32);
    if l2 {
        x * x + y * y
    } else {
        x.abs() + y.abs()
    }
}

/// Non-maximum suppression and double threshold: [`class`] per pixel.
pub fn canny_classes(dx: &Image<i16>, dy: &Image<i16>, t: CannyThresholds) -> Result<Image<u8>> {
    ensure_not_empty("dx", dx)?;
    crate::image::ensure_same_size("dy", dy.dimensions(), "dx", dx.dimensions())?;
    let (w, h) = (dx.width() as usize, dx.height() as usize);
    let mw = w + 2;
    let mut mag = vec![0i32; mw * (h + 2)];
    magnitudes(dx.as_slice(), dy.as_slice(), w, t.l2, &mut mag);
    let mut out = Image::<u8>::new(dx.width(), dx.height())?;
    classify_slices(
        dx.as_slice(),
        dy.as_slice(),
        &mag,
        w,
        h,
        t,
        out.as_mut_slice(),
    );
    Ok(out)
}

/// Classification over raw slices: `mag` has a one-pixel ring of zeros (`(w + 2) x (h + 2)`).
fn classify_slices(
    dx: &[i16],
    dy: &[i16],
    mag: &[i32],
    w: usize,
    h: usize,
    t: CannyThresholds,
    out: &mut [u8],
) {
    debug_assert_eq!(out.len(), w * h);
    crate::par::row_bands_costing(out, w, 2, |y0, band| {
        for (i, row) in band.chunks_exact_mut(w).enumerate() {
            classify_row(dx, dy, mag, w, y0 + i, t, row);
        }
    });
}

/// One row `y` of [`classify_slices`].
fn classify_row(
    dx: &[i16],
    dy: &[i16],
    mag: &[i32],
    w: usize,
    y: usize,
    t: CannyThresholds,
    row: &mut [u8],
) {
    let mw = w + 2;
    let (rx, ry) = (&dx[y * w..(y + 1) * w], &dy[y * w..(y + 1) * w]);
    let (p, c, n) = (y * mw + 1, (y + 1) * mw + 1, (y + 2) * mw + 1);
    for x in 0..w {
        let m = mag[c + x];
        if m <= t.low {
            continue;
        }
        let (xs, ys) = (rx[x] as i32, ry[x] as i32);
        let ax = xs.abs();
        let ay = ys.abs() << 15;
        let tg22x = ax * TG22_Q15;
        let keep = if ay < tg22x {
            m > mag[c + x - 1] && m >= mag[c + x + 1]
        } else {
            let tg67x = tg22x + (ax << 16);
            if ay > tg67x {
                m > mag[p + x] && m >= mag[n + x]
            } else if (xs ^ ys) < 0 {
                m > mag[p + x + 1] && m > mag[n + x - 1]
            } else {
                m > mag[p + x - 1] && m > mag[n + x + 1]
            }
        };
        if keep {
            row[x] = if m > t.high {
                class::STRONG
            } else {
                class::WEAK
            };
        }
    }
}

/// Sobel `dx`, `dy` (3x3, replicated border) and their magnitude in one pass; the magnitude
/// gets a one-pixel ring of zeros.
fn gradients(img: &Image<u8>, l2: bool) -> (Vec<i16>, Vec<i16>, Vec<i32>) {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let mw = w + 2;
    let (mut dx, mut dy) = (vec![0i16; w * h], vec![0i16; w * h]);
    crate::par::row_bands2(&mut dx, w, &mut dy, w, 2, |y0, bx, by| {
        // Rows padded by replication: 0 and w + 1 copy the edges.
        let mut pad = [vec![0i32; w + 2], vec![0i32; w + 2], vec![0i32; w + 2]];
        let fill = |dst: &mut Vec<i32>, row: &[u8]| {
            for (d, &v) in dst[1..=w].iter_mut().zip(row) {
                *d = v as i32;
            }
            dst[0] = row[0] as i32;
            dst[w + 1] = row[w - 1] as i32;
        };
        for (i, (ox, oy)) in bx
            .chunks_exact_mut(w)
            .zip(by.chunks_exact_mut(w))
            .enumerate()
        {
            let y = y0 + i;
            fill(&mut pad[0], img.row(y.saturating_sub(1) as u32));
            fill(&mut pad[1], img.row(y as u32));
            fill(&mut pad[2], img.row((y + 1).min(h - 1) as u32));
            let (a, b, c) = (&pad[0], &pad[1], &pad[2]);
            for x in 0..w {
                let gx = (a[x + 2] - a[x]) + 2 * (b[x + 2] - b[x]) + (c[x + 2] - c[x]);
                let gy = (c[x] + 2 * c[x + 1] + c[x + 2]) - (a[x] + 2 * a[x + 1] + a[x + 2]);
                ox[x] = gx as i16;
                oy[x] = gy as i16;
            }
        }
    });
    let mut mag = vec![0i32; mw * (h + 2)];
    magnitudes(&dx, &dy, w, l2, &mut mag);
    (dx, dy, mag)
}

/// The magnitudes of `dx`, `dy` (`w` a row) into `mag`, which has a one-pixel ring of zeros
/// (`(w + 2) x (h + 2)`), in row bands.
fn magnitudes(dx: &[i16], dy: &[i16], w: usize, l2: bool, mag: &mut [i32]) {
    let mw = w + 2;
    let h = dx.len() / w.max(1);
    let inner = &mut mag[mw..mw * (h + 1)];
    crate::par::row_bands(inner, mw, |y0, band| {
        for (i, m) in band.chunks_exact_mut(mw).enumerate() {
            let y = y0 + i;
            let (rx, ry) = (&dx[y * w..(y + 1) * w], &dy[y * w..(y + 1) * w]);
            m[1..=w]
                .iter_mut()
                .zip(rx.iter().zip(ry))
                .for_each(|(m, (&a, &b))| *m = magnitude(a, b, l2));
        }
    });
}

/// Hysteresis: 255 on candidates 8-connected to a strong candidate, 0 elsewhere.
pub fn hysteresis(classes: &Image<u8>) -> Result<Image<u8>> {
    ensure_not_empty("classes", classes)?;
    let (w, h) = (classes.width() as usize, classes.height() as usize);
    let c = classes.as_slice();
    let mut out = Image::<u8>::new(classes.width(), classes.height())?;
    let o = out.as_mut_slice();
    let mut stack: Vec<usize> = Vec::new();
    for i in 0..w * h {
        if c[i] == class::STRONG && o[i] == 0 {
            o[i] = 255;
            stack.push(i);
            while let Some(p) = stack.pop() {
                let (x, y) = (p % w, p / w);
                for yy in y.saturating_sub(1)..=(y + 1).min(h - 1) {
                    for xx in x.saturating_sub(1)..=(x + 1).min(w - 1) {
                        let q = yy * w + xx;
                        if c[q] != class::NONE && o[q] == 0 {
                            o[q] = 255;
                            stack.push(q);
                        }
                    }
                }
            }
        }
    }
    Ok(out)
}

/// Canny edges of a `u8` image (see the module docs): thresholds `low <= high` in gradient
/// units (OpenCV's), `l2` for the Euclidean magnitude. Equals `cv2.Canny(img, low, high,
/// apertureSize=3, L2gradient=l2)`.
pub fn canny(img: &Image<u8>, low: f64, high: f64, l2: bool) -> Result<Image<u8>> {
    ensure_not_empty("img", img)?;
    let t = CannyThresholds::new(low, high, l2)?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    let (dx, dy, mag) = gradients(img, l2);
    let mut classes = Image::<u8>::new(img.width(), img.height())?;
    classify_slices(&dx, &dy, &mag, w, h, t, classes.as_mut_slice());
    hysteresis(&classes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thresholds_follow_opencv() {
        let t = CannyThresholds::new(10.5, 40.0, true).unwrap();
        assert_eq!((t.low, t.high), (110, 1600));
        let t = CannyThresholds::new(10.5, 40.0, false).unwrap();
        assert_eq!((t.low, t.high), (10, 40));
        assert!(CannyThresholds::new(50.0, 40.0, false).is_err());
        assert!(CannyThresholds::new(-1.0, 40.0, false).is_err());
        assert!(CannyThresholds::new(f64::NAN, 40.0, false).is_err());
    }

    #[test]
    fn fused_gradients_equal_sobel() {
        use crate::{filter::sobel, Border};
        let img = Image::from_fn(23, 17, |x, y| ((x * 37 + y * y * 11) % 256) as u8).unwrap();
        let (dx, dy, _) = gradients(&img, false);
        assert_eq!(
            dx,
            sobel(&img, 1, 0, 3, Border::Replicate).unwrap().into_vec()
        );
        assert_eq!(
            dy,
            sobel(&img, 0, 1, 3, Border::Replicate).unwrap().into_vec()
        );
    }

    #[test]
    fn a_step_gives_one_thin_edge() {
        let img = Image::from_fn(20, 12, |x, _| if x < 10 { 20 } else { 200 }).unwrap();
        let e = canny(&img, 50.0, 100.0, false).unwrap();
        for y in 0..12 {
            let cols: Vec<u32> = (0..20).filter(|&x| e.get(x, y) == Some(255)).collect();
            assert_eq!(cols, vec![9], "row {y}");
        }
    }
}
