//! Lane marks in a bird's-eye view (IVVI, section 3.1): per row, the dark–bright–dark bands
//! whose width lies in a window. CPU reference of `shaders/lane_marks.wgsl`.
//!
//! The input is the horizontal derivative `gx` of the (smoothed) bird's-eye image, an `i16`
//! Sobel response (the filter family's `sobel(.., 1, 0, 3, ..)`). Borders are found as Canny
//! finds edges, along the row only: a *rising* border at `x` when `gx(x) >= threshold` and
//! `gx(x)` is a local maximum of the row (`gx(x) > gx(x - 1)`, `gx(x) >= gx(x + 1)`, the
//! missing neighbour at the ends counting as smaller), a *falling* border when
//! `gx(x) <= -threshold` and `gx(x)` is a local minimum (the same with the signs turned).
//! Scanning left to right, each falling border `r` closes the latest rising border `l` before
//! it: a band `min_width <= r - l <= max_width` marks the pixels `l..=r` (255); a band
//! narrower than `min_width` leaves `l` open for a later falling border, a wider one drops it.
//! Integers only, one pass a row: the GPU's rows give the same bytes.
//!
//! Lane paint is 10-30 cm wide: with a bird's-eye view of `m` metres a pixel, a window of
//! about `0.08 / m ..= 0.35 / m` px holds it (the Sobel extrema sit on the paint's edges).
//!
//! ```
//! use vehicle_vision_cpu::lane_marks::{lane_marks, MarkParams};
//! use vehicle_vision_cpu::filter::sobel;
//! use vehicle_vision_cpu::{Border, Image};
//! // A grey road with a 5 px bright stripe at x = 20..25 and a 30 px bright patch.
//! let road = Image::from_fn(80, 4, |x, _| match x {
//!     20..=24 => 200u8,
//!     40..=69 => 200,
//!     _ => 60,
//! }).unwrap();
//! let gx = sobel(&road, 1, 0, 3, Border::Replicate).unwrap();
//! let p = MarkParams { threshold: 100, min_width: 2, max_width: 8 };
//! let marks = lane_marks(&gx, &p).unwrap();
//! assert_eq!(marks.get(22, 1), Some(255)); // the stripe is a mark
//! assert_eq!(marks.get(55, 1), Some(0)); // the patch is too wide
//! ```

use crate::error::{Error, Result};
use crate::image::{ensure_not_empty, Image};

/// Parameters of [`lane_marks`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct MarkParams {
    /// Least `|gx|` of a border (Sobel units: 4x the grey step of a sharp edge), >= 1.
    pub threshold: i32,
    /// Narrowest band, pixels between its two borders, >= 1.
    pub min_width: u32,
    /// Widest band, pixels, >= `min_width`.
    pub max_width: u32,
}

impl MarkParams {
    /// The window for lane paint (8-35 cm between the Sobel extrema) in a bird's-eye view of
    /// `m_per_px` metres a pixel, with `threshold`.
    pub fn for_scale(m_per_px: f64, threshold: i32) -> Result<MarkParams> {
        if !(m_per_px.is_finite() && m_per_px > 0.0) {
            return Err(Error::invalid("m_per_px", "must be finite and > 0"));
        }
        let min_width = ((0.08 / m_per_px).floor() as u32).max(1);
        let max_width = ((0.35 / m_per_px).ceil() as u32).max(min_width + 1);
        let p = MarkParams {
            threshold,
            min_width,
            max_width,
        };
        p.check()?;
        Ok(p)
    }

    /// Fails on a threshold below 1 or a window that is empty.
    pub fn check(&self) -> Result<()> {
        if self.threshold < 1 {
            return Err(Error::invalid("threshold", "must be >= 1"));
        }
        if self.min_width < 1 {
            return Err(Error::invalid("min_width", "must be >= 1"));
        }
        if self.max_width < self.min_width {
            return Err(Error::invalid("max_width", "must be >= min_width"));
        }
        Ok(())
    }
}

/// The kind of border at `x` of a row (see the module docs): 1 rising, -1 falling, 0 none.
#[inline]
pub fn border_at(row: &[i16], x: usize, threshold: i32) -> i32 {
    let v = row[x] as i32;
    let left = if x > 0 { Some(row[x - 1] as i32) } else { None };
    let right = row.get(x + 1).map(|&r| r as i32);
    if v >= threshold && left.is_none_or(|l| v > l) && right.is_none_or(|r| v >= r) {
        1
    } else if v <= -threshold && left.is_none_or(|l| v < l) && right.is_none_or(|r| v <= r) {
        -1
    } else {
        0
    }
}

/// Marks the bands of one row of `gx` into `out` (255 on marks, 0 elsewhere).
pub fn mark_row(row: &[i16], p: &MarkParams, out: &mut [u8]) {
    out.fill(0);
    let mut open: Option<usize> = None;
    for x in 0..row.len() {
        match border_at(row, x, p.threshold) {
            1 => open = Some(x),
            -1 => {
                if let Some(l) = open {
                    let w = (x - l) as u32;
                    if w >= p.min_width {
                        if w <= p.max_width {
                            out[l..=x].fill(255);
                        }
                        open = None;
                    }
                }
            }
            _ => {}
        }
    }
}

/// The lane-mark image of a horizontal derivative `gx` (see the module docs): `u8`, 255 on
/// marks. Errors: `gx` empty, or a parameter out of range (named).
pub fn lane_marks(gx: &Image<i16>, p: &MarkParams) -> Result<Image<u8>> {
    ensure_not_empty("gx", gx)?;
    p.check()?;
    let (w, h) = gx.dimensions();
    let mut out = Image::<u8>::new(w, h)?;
    let wu = w as usize;
    crate::par::row_bands(out.as_mut_slice(), wu, |y0, band| {
        for (i, o) in band.chunks_exact_mut(wu).enumerate() {
            mark_row(gx.row((y0 + i) as u32), p, o);
        }
    });
    Ok(out)
}

/// The centre of every mark of a mark image, per row: `(row, centre x in half pixels)`, rows
/// top to bottom, marks left to right (a mark's centre is `(l + r) / 2` of its first and
/// last pixel, kept in half pixels so that it stays an integer).
pub fn mark_centres(marks: &Image<u8>) -> Vec<(u32, u32)> {
    let mut out = Vec::new();
    for y in 0..marks.height() {
        let row = marks.row(y);
        let mut x = 0;
        while x < row.len() {
            if row[x] == 0 {
                x += 1;
                continue;
            }
            let l = x;
            while x + 1 < row.len() && row[x + 1] != 0 {
                x += 1;
            }
            out.push((y, (l + x) as u32));
            x += 1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(v: &[i16]) -> Vec<u8> {
        let mut out = vec![0; v.len()];
        mark_row(
            v,
            &MarkParams {
                threshold: 10,
                min_width: 2,
                max_width: 4,
            },
            &mut out,
        );
        out
    }

    #[test]
    fn bands_in_the_window_are_marked() {
        // rise at 1, fall at 4: width 3.
        assert_eq!(row(&[0, 50, 0, 0, -50, 0]), [0, 255, 255, 255, 255, 0]);
        // width 1: too narrow, the rise stays open for the fall at 4.
        assert_eq!(row(&[0, 50, -50, 0, -50, 0]), [0, 255, 255, 255, 255, 0]);
        // width 5: too wide.
        assert_eq!(row(&[50, 0, 0, 0, 0, -50]), [0; 6]);
        // the latest rise wins.
        assert_eq!(
            row(&[50, 0, 60, 0, 0, -50, 0]),
            [0, 0, 255, 255, 255, 255, 0]
        );
        // below the threshold, or not a local extremum: no border.
        assert_eq!(row(&[0, 9, 0, 0, -50, 0]), [0; 6]);
        assert_eq!(row(&[0, 50, 50, 0, -50, 0]), [0, 255, 255, 255, 255, 0]);
    }

    #[test]
    fn parameters_are_checked() {
        let ok = MarkParams {
            threshold: 1,
            min_width: 1,
            max_width: 1,
        };
        assert!(ok.check().is_ok());
        assert!(MarkParams { threshold: 0, ..ok }.check().is_err());
        assert!(MarkParams { min_width: 0, ..ok }.check().is_err());
        assert!(MarkParams {
            min_width: 3,
            max_width: 2,
            ..ok
        }
        .check()
        .is_err());
        assert!(MarkParams::for_scale(0.0, 10).is_err());
        let p = MarkParams::for_scale(0.05, 40).unwrap();
        assert_eq!((p.min_width, p.max_width), (1, 7));
    }

    #[test]
    fn centres_are_in_half_pixels() {
        let m = Image::from_vec(8, 1, vec![0, 255, 255, 0, 0, 255, 0, 0]).unwrap();
        assert_eq!(mark_centres(&m), vec![(0, 3), (0, 10)]);
    }
}
