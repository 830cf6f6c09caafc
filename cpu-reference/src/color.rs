//! Colour conversions and masks on RGB images: the CPU reference of `shaders/color.wgsl`.
//!
//! - [`to_gray`]: BT.601 in Q15, `(9798 R + 19235 G + 3735 B + 2^14) >> 15` — OpenCV 5's
//!   `COLOR_RGB2GRAY` on `u8` (OpenCV 4 used Q14, which differs by one on ~0.3% of pixels).
//! - [`to_hsv`]: OpenCV's 8-bit `COLOR_RGB2HSV` (H in 0..180, 2° a unit; S, V in 0..=255),
//!   with its Q12 division tables built once on the host ([`HsvTables`]).
//! - [`to_hsi`]: H as HSV's (the hexcone hue: OpenCV's hue, not the arccos form), S =
//!   `round(255 (1 - 3 min / (R + G + B)))`, I = `round((R + G + B) / 3)` — integer divisions
//!   only.
//! - [`in_range`], [`red_enhance`] and [`achromatic_mask`] give 0/255 or strength images;
//!   [`mask_logic`] combines masks bitwise.
//! - [`lut_gray`]: a 256-entry look-up table on a grey image, OpenCV's `LUT` on `u8` (the
//!   table is built on the host, once for both sides; e.g. an exposure gain).

use crate::error::{Error, Result};
use crate::image::{ensure_not_empty, Image};

/// OpenCV's RGB→HSV division tables in Q12: `sdiv[v] = round(255 · 2^12 / v)`,
/// `hdiv[d] = round(180 · 2^12 / (6 d))`, both 0 at 0.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HsvTables {
    /// Saturation divisors, indexed by V.
    pub sdiv: [i32; 256],
    /// Hue divisors, indexed by max - min.
    pub hdiv: [i32; 256],
}

impl HsvTables {
    /// Builds the tables (the same on every platform: the divisions are exact in f64 up to
    /// the final rounding, which ties to even like OpenCV's `cvRound`).
    pub fn new() -> Self {
        let mut sdiv = [0i32; 256];
        let mut hdiv = [0i32; 256];
        for i in 1..256 {
            sdiv[i] = ((255 << 12) as f64 / i as f64).round_ties_even() as i32;
            hdiv[i] = ((180 << 12) as f64 / (6.0 * i as f64)).round_ties_even() as i32;
        }
        HsvTables { sdiv, hdiv }
    }

    /// Both tables as one array: `sdiv` then `hdiv` (the GPU's layout).
    pub fn to_words(&self) -> Vec<u32> {
        self.sdiv
            .iter()
            .chain(self.hdiv.iter())
            .map(|&v| v as u32)
            .collect()
    }
}

impl Default for HsvTables {
    fn default() -> Self {
        Self::new()
    }
}

/// Grey level of one RGB pixel (BT.601, Q15).
#[inline]
pub fn gray_of(p: [u8; 3]) -> u8 {
    ((9798 * p[0] as u32 + 19235 * p[1] as u32 + 3735 * p[2] as u32 + (1 << 14)) >> 15) as u8
}

/// OpenCV's hue (0..180) and saturation of one pixel, with V.
#[inline]
pub fn hsv_of(t: &HsvTables, p: [u8; 3]) -> [u8; 3] {
    let (r, g, b) = (p[0] as i32, p[1] as i32, p[2] as i32);
    let v = r.max(g).max(b);
    let vmin = r.min(g).min(b);
    let diff = v - vmin;
    let vr = if v == r { -1 } else { 0 };
    let vg = if v == g { -1 } else { 0 };
    let s = (diff * t.sdiv[v as usize] + (1 << 11)) >> 12;
    let mut h = (vr & (g - b)) + (!vr & ((vg & (b - r + 2 * diff)) + (!vg & (r - g + 4 * diff))));
    h = (h * t.hdiv[diff as usize] + (1 << 11)) >> 12;
    if h < 0 {
        h += 180;
    }
    [h as u8, s as u8, v as u8]
}

/// HSI of one pixel: H as [`hsv_of`], S and I as in the module docs.
#[inline]
pub fn hsi_of(t: &HsvTables, p: [u8; 3]) -> [u8; 3] {
    let h = hsv_of(t, p)[0];
    let sum = p[0] as u32 + p[1] as u32 + p[2] as u32;
    let min = p[0].min(p[1]).min(p[2]) as u32;
    let s = (255 * (sum - 3 * min) + sum / 2)
        .checked_div(sum)
        .unwrap_or(0);
    [h, s as u8, ((sum + 1) / 3) as u8]
}

fn map_rgb<T: crate::Pixel>(
    img: &Image<[u8; 3]>,
    f: impl Fn([u8; 3]) -> T + Sync + Send,
) -> Result<Image<T>> {
    ensure_not_empty("img", img)?;
    let mut out = Image::<T>::new(img.width(), img.height())?;
    let w = img.width() as usize;
    // A colour conversion costs a few units a pixel (table lookups, divisions).
    crate::par::map(img.as_slice(), out.as_mut_slice(), w, 4, |&p| f(p));
    Ok(out)
}

/// Channel `c` (0, 1 or 2) of a 3-channel image (R, G, B of RGB; H, S, V of HSV), as
/// `cv2.split(img)[c]`. Errors on `c > 2` or an empty image.
pub fn channel(img: &Image<[u8; 3]>, c: usize) -> Result<Image<u8>> {
    if c > 2 {
        return Err(crate::error::Error::invalid(
            "c",
            format!("{c} is not a channel (0, 1 or 2)"),
        ));
    }
    map_rgb(img, |p| p[c])
}

/// Grey image (BT.601 fixed point), as `cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)`.
pub fn to_gray(img: &Image<[u8; 3]>) -> Result<Image<u8>> {
    map_rgb(img, gray_of)
}

/// HSV image `[H, S, V]` (H in 0..180), as `cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)`.
pub fn to_hsv(img: &Image<[u8; 3]>) -> Result<Image<[u8; 3]>> {
    let t = HsvTables::new();
    map_rgb(img, |p| hsv_of(&t, p))
}

/// HSI image `[H, S, I]` (see the module docs).
pub fn to_hsi(img: &Image<[u8; 3]>) -> Result<Image<[u8; 3]>> {
    let t = HsvTables::new();
    map_rgb(img, |p| hsi_of(&t, p))
}

/// 255 where every channel lies in `lo[c] ..= hi[c]`, else 0 — `cv2.inRange`.
pub fn in_range(img: &Image<[u8; 3]>, lo: [u8; 3], hi: [u8; 3]) -> Result<Image<u8>> {
    map_rgb(img, |p| {
        if (0..3).all(|c| lo[c] <= p[c] && p[c] <= hi[c]) {
            255
        } else {
            0
        }
    })
}

/// 255 where `lo <= v <= hi` on a grey image, else 0.
pub fn in_range_gray(img: &Image<u8>, lo: u8, hi: u8) -> Result<Image<u8>> {
    ensure_not_empty("img", img)?;
    let mut out = Image::<u8>::new(img.width(), img.height())?;
    let w = img.width() as usize;
    crate::par::map(img.as_slice(), out.as_mut_slice(), w, 1, |&v| {
        if lo <= v && v <= hi {
            255
        } else {
            0
        }
    });
    Ok(out)
}

/// `table[v]` for every pixel `v` of a grey image: OpenCV's `LUT` on a `u8` image with a
/// 256-entry `u8` table. Errors: an empty image.
///
/// ```
/// use vehicle_vision_cpu::color::lut_gray;
/// use vehicle_vision_cpu::Image;
/// let img = Image::from_vec(3, 1, vec![0u8, 100, 255]).unwrap();
/// let invert: [u8; 256] = std::array::from_fn(|v| 255 - v as u8);
/// assert_eq!(lut_gray(&img, &invert).unwrap().as_slice(), &[255, 155, 0]);
/// ```
pub fn lut_gray(img: &Image<u8>, table: &[u8; 256]) -> Result<Image<u8>> {
    ensure_not_empty("img", img)?;
    let mut out = Image::<u8>::new(img.width(), img.height())?;
    let w = img.width() as usize;
    crate::par::map(img.as_slice(), out.as_mut_slice(), w, 1, |&v| {
        table[v as usize]
    });
    Ok(out)
}

/// Parameters of the IVVI red enhancement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct RedParams {
    /// Half-width of the hue window around red, in OpenCV hue units (2°). Default 10 (±20°).
    pub hue_window: u8,
    /// Minimum HSI saturation (0..=255). Default 80.
    pub sat_min: u8,
}

impl Default for RedParams {
    fn default() -> Self {
        RedParams {
            hue_window: 10,
            sat_min: 80,
        }
    }
}

/// IVVI red enhancement: the HSI saturation where the hue is within `hue_window` of red
/// (circularly, 0 = 180) and the saturation at least `sat_min`, else 0.
pub fn red_enhance(img: &Image<[u8; 3]>, params: RedParams) -> Result<Image<u8>> {
    if params.hue_window >= 90 {
        return Err(Error::invalid("hue_window", "must be < 90 (180°)"));
    }
    let t = HsvTables::new();
    map_rgb(img, |p| red_of(&hsi_of(&t, p), params))
}

/// Red strength of one HSI pixel (see [`red_enhance`]).
#[inline]
pub fn red_of(hsi: &[u8; 3], params: RedParams) -> u8 {
    let h = hsi[0] as u32;
    let d = h.min(180 - h.min(180));
    if d <= params.hue_window as u32 && hsi[1] >= params.sat_min {
        hsi[1]
    } else {
        0
    }
}

/// IVVI achromatic mask: 255 where the RGB point lies closer than `threshold` grey levels
/// (Euclidean) to the grey diagonal R = G = B, else 0. Exact: compares
/// `3 (R² + G² + B²) - (R + G + B)² < 3 threshold²`.
pub fn achromatic_mask(img: &Image<[u8; 3]>, threshold: u32) -> Result<Image<u8>> {
    if threshold > 442 {
        return Err(Error::invalid(
            "threshold",
            "must be <= 442 (the largest distance in the RGB cube)",
        ));
    }
    let t3 = 3 * threshold * threshold;
    map_rgb(img, |p| if achromatic_d3(p) < t3 { 255 } else { 0 })
}

/// Three times the squared distance of `p` from the grey diagonal.
#[inline]
pub fn achromatic_d3(p: [u8; 3]) -> u32 {
    let (r, g, b) = (p[0] as u32, p[1] as u32, p[2] as u32);
    3 * (r * r + g * g + b * b) - (r + g + b) * (r + g + b)
}

fn zip_masks(a: &Image<u8>, b: &Image<u8>, f: impl Fn(u8, u8) -> u8) -> Result<Image<u8>> {
    ensure_not_empty("a", a)?;
    crate::image::ensure_same_size("b", b.dimensions(), "a", a.dimensions())?;
    Image::from_vec(
        a.width(),
        a.height(),
        a.as_slice()
            .iter()
            .zip(b.as_slice())
            .map(|(&x, &y)| f(x, y))
            .collect(),
    )
}

/// Bitwise mask operations of [`mask_logic`] (and `Recorder::mask_logic`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MaskOp {
    /// `a & b`.
    And,
    /// `a | b`.
    Or,
    /// `!a` (`b` ignored, but it must have `a`'s size).
    Not,
}

/// Bitwise logic of two masks of one size (`b` is ignored for [`MaskOp::Not`] but must
/// match in size, as on the GPU).
///
/// ```
/// use vehicle_vision_cpu::color::{mask_logic, MaskOp};
/// use vehicle_vision_cpu::Image;
/// let a = Image::<u8>::from_vec(2, 1, vec![255, 0]).unwrap();
/// let b = Image::<u8>::from_vec(2, 1, vec![255, 255]).unwrap();
/// assert_eq!(mask_logic(MaskOp::And, &a, &b).unwrap().as_slice(), &[255, 0]);
/// assert_eq!(mask_logic(MaskOp::Or, &a, &b).unwrap().as_slice(), &[255, 255]);
/// assert_eq!(mask_logic(MaskOp::Not, &a, &b).unwrap().as_slice(), &[0, 255]);
/// ```
pub fn mask_logic(op: MaskOp, a: &Image<u8>, b: &Image<u8>) -> Result<Image<u8>> {
    match op {
        MaskOp::And => zip_masks(a, b, |x, y| x & y),
        MaskOp::Or => zip_masks(a, b, |x, y| x | y),
        MaskOp::Not => zip_masks(a, b, |x, _| !x),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn primaries() {
        let t = HsvTables::new();
        assert_eq!(hsv_of(&t, [255, 0, 0]), [0, 255, 255]);
        assert_eq!(hsv_of(&t, [0, 255, 0]), [60, 255, 255]);
        assert_eq!(hsv_of(&t, [0, 0, 255]), [120, 255, 255]);
        assert_eq!(hsv_of(&t, [128, 128, 128]), [0, 0, 128]);
        assert_eq!(gray_of([255, 255, 255]), 255);
        assert_eq!(hsi_of(&t, [90, 90, 90]), [0, 0, 90]);
        assert_eq!(achromatic_d3([7, 7, 7]), 0);
    }
}
