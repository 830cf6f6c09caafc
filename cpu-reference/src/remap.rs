//! Remapping (`dst(x, y) = src(map(x, y))`) with fixed-point maps: the CPU reference of
//! `shaders/remap.wgsl`, and the host-side builders of bird's-eye, undistortion and
//! perspective maps.
//!
//! A [`RemapMap`] holds, for every output pixel, the source position in 1/32 pixel (OpenCV's
//! `INTER_BITS = 5`), as `i32`. Maps are built once per calibration on the host — in `f64`,
//! rounded once — and both the CPU reference and the GPU read the same integers, so the
//! outputs are identical. Bilinear weights are products of the 1/32 fractions, exactly OpenCV's
//! `INTER_LINEAR` table (which holds `32 (32 - fx) (32 - fy)` and its three siblings in Q15):
//! `out = (sum w p + 512) >> 10` with `w = (32 - fx)(32 - fy), fx (32 - fy), ...`.

use crate::camera::{Camera, Intrinsics};
use crate::error::{Error, Result};
use crate::image::{ensure_not_empty, Image, MAX_SIDE};
use glam::{DMat3, DVec2, DVec3};
use std::sync::Arc;

/// Sub-pixel bits of a map coordinate (1/32 px).
pub const SUBPIXEL_BITS: u32 = 5;
/// Map coordinates are clamped to +-2^25 (1/32 px), i.e. +-2^20 px: far outside any image.
const COORD_LIMIT: i64 = 1 << 25;

/// Interpolation of [`remap`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Interp {
    /// The source pixel nearest to the mapped position (`(x32 + 16) >> 5`).
    Nearest,
    /// Bilinear over the 2x2 neighbourhood with 1/32-pixel weights (OpenCV's `INTER_LINEAR`).
    #[default]
    Bilinear,
}

/// What [`remap`] reads outside the source image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RemapBorder {
    /// A constant grey level (OpenCV's `BORDER_CONSTANT`).
    Constant(u8),
    /// The nearest edge pixel (OpenCV's `BORDER_REPLICATE`).
    Replicate,
}

impl Default for RemapBorder {
    fn default() -> Self {
        RemapBorder::Constant(0)
    }
}

/// A fixed-point map: for each output pixel the source position in 1/32 px.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RemapMap {
    width: u32,
    height: u32,
    // Shared, so that a clone (a CPU "upload") copies no pixels.
    xy: Arc<Vec<[i32; 2]>>,
}

fn check_size(width: u32, height: u32) -> Result<()> {
    if width == 0 || height == 0 {
        return Err(Error::invalid(
            "map size",
            format!("{width}x{height} is empty"),
        ));
    }
    if width > MAX_SIDE || height > MAX_SIDE {
        return Err(Error::TooLarge {
            what: "remap output side (px)",
            size: width.max(height) as u64,
            limit: MAX_SIDE as u64,
        });
    }
    Ok(())
}

/// Rounds a source coordinate in pixels to 1/32 px as OpenCV's `convertMaps` (round half to
/// even), clamped far outside any image; non-finite positions map far outside.
/// Written without branches (both sides computed, then selected), so that map loops
/// vectorise.
#[inline(always)]
pub fn to_fixed(v: f64) -> i32 {
    let lim = COORD_LIMIT as f64;
    let r = (v * 32.0).round_ties_even().clamp(-lim, lim);
    if v.is_finite() {
        r as i32
    } else {
        COORD_LIMIT as i32
    }
}

impl RemapMap {
    fn from_parts(width: u32, height: u32, xy: Vec<[i32; 2]>) -> RemapMap {
        RemapMap {
            width,
            height,
            xy: Arc::new(xy),
        }
    }

    /// A `width` x `height` map whose pixel (x, y) samples `f(x, y)` (source pixels; `None`
    /// means nothing is seen there, which reads the border far outside the source).
    pub fn from_fn(
        width: u32,
        height: u32,
        mut f: impl FnMut(u32, u32) -> Option<DVec2>,
    ) -> Result<Self> {
        check_size(width, height)?;
        let mut xy = Vec::with_capacity(width as usize * height as usize);
        for y in 0..height {
            for x in 0..width {
                xy.push(match f(x, y) {
                    Some(p) => [to_fixed(p.x), to_fixed(p.y)],
                    None => [COORD_LIMIT as i32, COORD_LIMIT as i32],
                });
            }
        }
        Ok(RemapMap::from_parts(width, height, xy))
    }

    /// From raw 1/32-px coordinates, row-major `[x32, y32]`.
    pub fn from_fixed(width: u32, height: u32, xy: Vec<[i32; 2]>) -> Result<Self> {
        check_size(width, height)?;
        if xy.len() != width as usize * height as usize {
            return Err(Error::invalid("xy", "length differs from width * height"));
        }
        let xy: Vec<[i32; 2]> = xy
            .into_iter()
            .map(|[x, y]| {
                [
                    (x as i64).clamp(-COORD_LIMIT, COORD_LIMIT) as i32,
                    (y as i64).clamp(-COORD_LIMIT, COORD_LIMIT) as i32,
                ]
            })
            .collect();
        Ok(RemapMap::from_parts(width, height, xy))
    }

    /// From OpenCV's fixed-point pair (`cv2.convertMaps(..., cv2.CV_16SC2)`): integer parts
    /// `map16` (x, y) and fractions `frac = (y & 31) * 32 + (x & 31)`.
    pub fn from_opencv(width: u32, height: u32, map16: &[[i16; 2]], frac: &[u16]) -> Result<Self> {
        check_size(width, height)?;
        let n = width as usize * height as usize;
        if map16.len() != n || frac.len() != n {
            return Err(Error::invalid(
                "map16, frac",
                "lengths differ from width * height",
            ));
        }
        let xy: Vec<[i32; 2]> = map16
            .iter()
            .zip(frac)
            .map(|(m, &f)| {
                let f = (f & 1023) as i32;
                [m[0] as i32 * 32 + (f & 31), m[1] as i32 * 32 + (f >> 5)]
            })
            .collect();
        Ok(RemapMap::from_parts(width, height, xy))
    }

    /// From float maps (OpenCV's `CV_32FC1` pair), rounded as `convertMaps` does.
    pub fn from_float(width: u32, height: u32, map_x: &[f32], map_y: &[f32]) -> Result<Self> {
        check_size(width, height)?;
        let n = width as usize * height as usize;
        if map_x.len() != n || map_y.len() != n {
            return Err(Error::invalid(
                "map_x, map_y",
                "lengths differ from width * height",
            ));
        }
        let xy: Vec<[i32; 2]> = map_x
            .iter()
            .zip(map_y)
            .map(|(&x, &y)| [to_fixed_f32(x), to_fixed_f32(y)])
            .collect();
        Ok(RemapMap::from_parts(width, height, xy))
    }

    /// Output width, pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Output height, pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The source positions, 1/32 px, row-major.
    pub fn coords(&self) -> &[[i32; 2]] {
        &self.xy
    }

    /// The GPU layout: two words (x32, y32) a pixel.
    pub fn to_words(&self) -> Vec<u32> {
        self.xy
            .iter()
            .flat_map(|[x, y]| [*x as u32, *y as u32])
            .collect()
    }
}

/// The source pixel nearest to a position in 1/32 px.
#[inline(always)]
fn nearest(x32: i32, y32: i32) -> (i32, i32) {
    ((x32 + 16) >> 5, (y32 + 16) >> 5)
}

/// `cvRound(x * 32)` in `f32`, as `convertMaps` on float maps.
fn to_fixed_f32(v: f32) -> i32 {
    if !v.is_finite() {
        return COORD_LIMIT as i32;
    }
    ((v * 32.0).round_ties_even() as i64).clamp(-COORD_LIMIT, COORD_LIMIT) as i32
}

#[inline]
fn sample(src: &Image<u8>, x: i64, y: i64, border: RemapBorder) -> u32 {
    let (w, h) = (src.width() as i64, src.height() as i64);
    if x >= 0 && y >= 0 && x < w && y < h {
        return src.as_slice()[(y * w + x) as usize] as u32;
    }
    match border {
        RemapBorder::Constant(v) => v as u32,
        RemapBorder::Replicate => {
            src.as_slice()[(y.clamp(0, h - 1) * w + x.clamp(0, w - 1)) as usize] as u32
        }
    }
}

/// The value of one output pixel for the source position `(x32, y32)` (1/32 px).
#[inline]
pub fn remap_pixel(src: &Image<u8>, x32: i32, y32: i32, interp: Interp, border: RemapBorder) -> u8 {
    match interp {
        Interp::Nearest => {
            let (xi, yi) = nearest(x32, y32);
            sample(src, xi as i64, yi as i64, border) as u8
        }
        Interp::Bilinear => {
            let (xi, yi) = ((x32 >> 5) as i64, (y32 >> 5) as i64);
            let (fx, fy) = ((x32 & 31) as u32, (y32 & 31) as u32);
            let s = (32 - fx) * (32 - fy) * sample(src, xi, yi, border)
                + fx * (32 - fy) * sample(src, xi + 1, yi, border)
                + (32 - fx) * fy * sample(src, xi, yi + 1, border)
                + fx * fy * sample(src, xi + 1, yi + 1, border);
            ((s + 512) >> 10) as u8
        }
    }
}

/// `dst(x, y) = src(map(x, y))` with `interp` and `border`; the output has the map's size.
/// Equals `cv2.remap(src, map16, frac, cv2.INTER_LINEAR, borderMode, borderValue)` for maps
/// from [`RemapMap::from_opencv`].
pub fn remap(
    src: &Image<u8>,
    map: &RemapMap,
    interp: Interp,
    border: RemapBorder,
) -> Result<Image<u8>> {
    ensure_not_empty("src", src)?;
    let (w, h) = (src.width() as i32, src.height() as i32);
    let s = src.as_slice();
    let wu = w as usize;
    let mut out = Image::<u8>::new(map.width, map.height)?;
    let mw = map.width as usize;
    match interp {
        Interp::Bilinear => crate::par::map(&map.xy, out.as_mut_slice(), mw, 4, |&[x, y]| {
            let (xi, yi) = (x >> 5, y >> 5);
            if let (RemapBorder::Constant(v), true) =
                (border, xi < -1 || yi < -1 || xi >= w || yi >= h)
            {
                // The whole 2x2 neighbourhood is outside: its weights sum to 1024.
                v
            } else if xi >= 0 && yi >= 0 && xi + 1 < w && yi + 1 < h {
                // The whole 2x2 neighbourhood is inside: no border logic.
                let i = yi as usize * wu + xi as usize;
                let (fx, fy) = ((x & 31) as u32, (y & 31) as u32);
                let top = (32 - fx) * s[i] as u32 + fx * s[i + 1] as u32;
                let bottom = (32 - fx) * s[i + wu] as u32 + fx * s[i + wu + 1] as u32;
                (((32 - fy) * top + fy * bottom + 512) >> 10) as u8
            } else {
                remap_pixel(src, x, y, interp, border)
            }
        }),
        Interp::Nearest => crate::par::map(&map.xy, out.as_mut_slice(), mw, 4, |&[x, y]| {
            let (xi, yi) = nearest(x, y);
            if xi >= 0 && yi >= 0 && xi < w && yi < h {
                s[yi as usize * wu + xi as usize]
            } else {
                remap_pixel(src, x, y, interp, border)
            }
        }),
    }
    Ok(out)
}

/// Where every one of `maps` sees its source: 255 at the output pixels whose nearest source
/// pixel lies inside a `src_width` x `src_height` source in each map, else 0. Equals the
/// AND of `remap(all-255 source, map, Interp::Nearest, RemapBorder::Constant(0))` over the
/// maps, without a source image or a remap. The maps must share one size.
pub fn valid_mask(maps: &[&RemapMap], src_width: u32, src_height: u32) -> Result<Image<u8>> {
    let Some(first) = maps.first() else {
        return Err(Error::invalid("maps", "no map given"));
    };
    if src_width == 0 || src_height == 0 {
        return Err(Error::invalid(
            "src_width, src_height",
            "the source is empty",
        ));
    }
    for m in &maps[1..] {
        crate::image::ensure_same_size(
            "maps",
            (m.width, m.height),
            "maps[0]",
            (first.width, first.height),
        )?;
    }
    let (w, h) = (src_width as i32, src_height as i32);
    let mw = first.width as usize;
    let mut out = Image::<u8>::new(first.width, first.height)?;
    crate::par::row_bands(out.as_mut_slice(), mw, |y0, band| {
        for (i, o) in band.iter_mut().enumerate() {
            let k = y0 * mw + i;
            let inside = maps.iter().all(|m| {
                let [x, y] = m.xy[k];
                let (xi, yi) = nearest(x, y);
                xi >= 0 && yi >= 0 && xi < w && yi < h
            });
            *o = if inside { 255 } else { 0 };
        }
    });
    Ok(out)
}

/// A rectangle of the ground seen from above, and its resolution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BirdseyeRegion {
    /// Left edge, metres (ground X).
    pub x_min: f64,
    /// Right edge, metres.
    pub x_max: f64,
    /// Near edge, metres (ground Y): the bottom row of the view.
    pub y_min: f64,
    /// Far edge, metres: the top row.
    pub y_max: f64,
    /// Ground size of one output pixel, metres.
    pub m_per_px: f64,
}

impl BirdseyeRegion {
    /// The output size `(width, height)` in pixels: the extents over `m_per_px`, rounded.
    pub fn size(&self) -> Result<(u32, u32)> {
        for (arg, v) in [
            ("x_min", self.x_min),
            ("x_max", self.x_max),
            ("y_min", self.y_min),
            ("y_max", self.y_max),
            ("m_per_px", self.m_per_px),
        ] {
            if !v.is_finite() {
                return Err(Error::invalid(arg, format!("{v} is not finite")));
            }
        }
        if self.m_per_px <= 0.0 {
            return Err(Error::invalid("m_per_px", "metres per pixel must be > 0"));
        }
        if self.x_max <= self.x_min || self.y_max <= self.y_min {
            return Err(Error::invalid(
                "region",
                "x_max must exceed x_min and y_max y_min",
            ));
        }
        let w = ((self.x_max - self.x_min) / self.m_per_px).round();
        let h = ((self.y_max - self.y_min) / self.m_per_px).round();
        if w > MAX_SIDE as f64 || h > MAX_SIDE as f64 {
            return Err(Error::TooLarge {
                what: "bird's-eye view side (px)",
                size: w.max(h) as u64,
                limit: MAX_SIDE as u64,
            });
        }
        Ok((w.max(1.0) as u32, h.max(1.0) as u32))
    }

    /// The ground point at the centre of output pixel (x, y), metres.
    pub fn ground_of(&self, x: u32, y: u32) -> DVec2 {
        DVec2::new(
            self.x_min + (x as f64 + 0.5) * self.m_per_px,
            self.y_max - (y as f64 + 0.5) * self.m_per_px,
        )
    }
}

/// The bird's-eye remap table of `region` seen by `camera` (distortion included), built once
/// per calibration. Fails when the camera sees no ground at all, when part of the region is
/// behind the camera, or when none of it falls inside the image (beyond the horizon or out of
/// the field of view). Parts outside the image read the border.
pub fn birdseye_map(camera: &Camera, region: &BirdseyeRegion) -> Result<RemapMap> {
    camera.validate()?;
    let (w, h) = region.size()?;
    camera.check_ground_visible()?;
    for (x, y) in [(0, 0), (w - 1, 0), (0, h - 1), (w - 1, h - 1)] {
        if camera.ground_to_pixel(region.ground_of(x, y)).is_none() {
            return Err(Error::invalid(
                "region",
                "part of the region lies behind the camera",
            ));
        }
    }
    let inside = |p: DVec2| {
        p.x >= 0.0
            && p.y >= 0.0
            && p.x <= camera.width as f64 - 1.0
            && p.y <= camera.height as f64 - 1.0
    };
    let visible = (0..=16).any(|i| {
        (0..=16).any(|j| {
            let (x, y) = (i * (w - 1) / 16, j * (h - 1) / 16);
            camera
                .ground_to_pixel(region.ground_of(x, y))
                .is_some_and(inside)
        })
    });
    if !visible {
        return Err(Error::invalid(
            "region",
            "no part of the region is in the image (beyond the horizon or out of view)",
        ));
    }
    RemapMap::from_fn(w, h, |x, y| camera.ground_to_pixel(region.ground_of(x, y)))
}

/// The undistortion map of a `width` x `height` image (new camera matrix = the old one, no
/// rectification), as `cv2.initUndistortRectifyMap(K, D, None, K, size, CV_32FC1)` followed
/// by `convertMaps`: each output pixel's normalised ray is distorted and projected; the source
/// position is computed in `f64`, stored as `f32` and rounded to 1/32 px like OpenCV.
pub fn undistort_map(intrinsics: &Intrinsics, width: u32, height: u32) -> Result<RemapMap> {
    check_size(width, height)?;
    let i = intrinsics;
    if !(i.fx > 0.0 && i.fy > 0.0) {
        return Err(Error::invalid("fx, fy", "focal lengths must be > 0 px"));
    }
    let d = &i.distortion;
    let mut xy = Vec::with_capacity(width as usize * height as usize);
    for v in 0..height {
        for u in 0..width {
            let x = (u as f64 - i.cx) / i.fx;
            let y = (v as f64 - i.cy) / i.fy;
            let (x2, y2) = (x * x, y * y);
            let r2 = x2 + y2;
            let two_xy = 2.0 * x * y;
            let kr = 1.0 + ((d.k3 * r2 + d.k2) * r2 + d.k1) * r2;
            let xd = x * kr + d.p1 * two_xy + d.p2 * (r2 + 2.0 * x2);
            let yd = y * kr + d.p1 * (r2 + 2.0 * y2) + d.p2 * two_xy;
            let (mx, my) = ((i.fx * xd + i.cx) as f32, (i.fy * yd + i.cy) as f32);
            xy.push([to_fixed_f32(mx), to_fixed_f32(my)]);
        }
    }
    Ok(RemapMap::from_parts(width, height, xy))
}

/// [`perspective_rows`] compiled for AVX2, where rounding is one instruction (the same
/// IEEE arithmetic, so the same map).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn perspective_rows_avx2(inv: DMat3, width: usize, y0: usize, band: &mut [[i32; 2]]) {
    perspective_rows(inv, width, y0, band)
}

/// The rows from `y0` of a perspective map whose output pixels sample `inv (x, y, 1)`.
#[inline(always)]
fn perspective_rows(inv: DMat3, width: usize, y0: usize, band: &mut [[i32; 2]]) {
    for (k, row) in band.chunks_exact_mut(width).enumerate() {
        let y = (y0 + k) as f64;
        for (x, o) in row.iter_mut().enumerate() {
            let p = inv * DVec3::new(x as f64, y, 1.0);
            // Both sides of the choice are computed and then selected, so the loop
            // vectorises.
            let seen = p.z.abs() > 1e-300;
            let fx = to_fixed(p.x / p.z);
            let fy = to_fixed(p.y / p.z);
            *o = if seen {
                [fx, fy]
            } else {
                [COORD_LIMIT as i32, COORD_LIMIT as i32]
            };
        }
    }
}

/// The map of a perspective warp: `h` maps source pixels to destination pixels (as
/// `cv2.warpPerspective`'s matrix); each output pixel samples `h⁻¹ (x, y, 1)`.
pub fn perspective_map(h: DMat3, width: u32, height: u32) -> Result<RemapMap> {
    check_size(width, height)?;
    if !h.is_finite() || h.determinant().abs() < 1e-300 {
        return Err(Error::invalid(
            "h",
            "the homography must be finite and invertible",
        ));
    }
    let inv = h.inverse();
    // Rows in parallel (each pixel is computed alone, so any schedule gives the same map).
    let mut xy = vec![[0i32; 2]; width as usize * height as usize];
    crate::par::row_bands_costing(&mut xy, width as usize, 8, |y0, band| {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: AVX2 is present, checked just above.
            return unsafe { perspective_rows_avx2(inv, width as usize, y0, band) };
        }
        perspective_rows(inv, width as usize, y0, band)
    });
    Ok(RemapMap::from_parts(width, height, xy))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identity_map_copies() {
        let img = Image::from_fn(13, 7, |x, y| (x * 17 + y * 5) as u8).unwrap();
        let map = RemapMap::from_fn(13, 7, |x, y| Some(DVec2::new(x as f64, y as f64))).unwrap();
        for interp in [Interp::Nearest, Interp::Bilinear] {
            assert_eq!(
                remap(&img, &map, interp, RemapBorder::Constant(9)).unwrap(),
                img
            );
        }
    }

    #[test]
    fn half_pixel_shift_averages() {
        let img = Image::from_fn(4, 1, |x, _| [0u8, 100, 200, 50][x as usize]).unwrap();
        let map = RemapMap::from_fn(3, 1, |x, _| Some(DVec2::new(x as f64 + 0.5, 0.0))).unwrap();
        let out = remap(&img, &map, Interp::Bilinear, RemapBorder::Replicate).unwrap();
        assert_eq!(out.as_slice(), &[50, 150, 125]);
    }

    #[test]
    fn valid_mask_is_the_and_of_nearest_remaps_of_a_white_source() {
        let (sw, sh) = (9u32, 6u32);
        let ones = Image::<u8>::from_vec(sw, sh, vec![255; (sw * sh) as usize]).unwrap();
        // Positions around every border, at and beside the rounding half-way points.
        let a = RemapMap::from_fn(11, 8, |x, y| {
            Some(DVec2::new(x as f64 * 0.97 - 1.0, y as f64 * 0.9 - 0.5))
        })
        .unwrap();
        let b = RemapMap::from_fn(11, 8, |x, y| {
            (x != 3).then(|| DVec2::new(8.6 - x as f64 * 0.8, y as f64 - 0.52))
        })
        .unwrap();
        let want: Vec<u8> = remap(&ones, &a, Interp::Nearest, RemapBorder::Constant(0))
            .unwrap()
            .as_slice()
            .iter()
            .zip(
                remap(&ones, &b, Interp::Nearest, RemapBorder::Constant(0))
                    .unwrap()
                    .as_slice(),
            )
            .map(|(p, q)| p & q)
            .collect();
        let got = valid_mask(&[&a, &b], sw, sh).unwrap();
        assert_eq!(got.as_slice(), &want[..]);
        assert!(want.contains(&0) && want.contains(&255));
        assert!(valid_mask(&[], sw, sh).is_err());
        assert!(valid_mask(&[&a], 0, sh).is_err());
        let c = RemapMap::from_fn(4, 4, |x, y| Some(DVec2::new(x as f64, y as f64))).unwrap();
        assert!(valid_mask(&[&a, &c], sw, sh).is_err());
    }

    #[test]
    fn to_fixed_rounds_half_to_even_and_clamps() {
        let lim = COORD_LIMIT as f64 / 32.0;
        let mut vs = vec![
            0.0,
            -0.0,
            1.0 / 64.0,
            -1.0 / 64.0,
            3.0 / 64.0,
            -3.0 / 64.0,
            lim,
            -lim,
            lim + 1.0 / 64.0,
            -lim - 1.0 / 64.0,
            1e300,
            -1e300,
            f64::MAX,
            f64::MIN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            f64::MIN_POSITIVE,
        ];
        let mut x = 0x9e3779b97f4a7c15u64;
        for _ in 0..20_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            vs.push(f64::from_bits(x));
            vs.push((x % 4_000_000) as f64 / 64.0 - 31_250.0);
        }
        for v in vs {
            // The rule written with branches: non-finite far outside, else rounded and
            // clamped.
            let want = if v.is_finite() {
                ((v * 32.0).round_ties_even() as i64).clamp(-COORD_LIMIT, COORD_LIMIT) as i32
            } else {
                COORD_LIMIT as i32
            };
            assert_eq!(to_fixed(v), want, "{v:e}");
        }
    }

    #[test]
    fn opencv_fixed_maps_decode() {
        let m = RemapMap::from_opencv(2, 1, &[[3, -2], [-1, 0]], &[(7 << 5) | 9, 31]).unwrap();
        assert_eq!(m.coords(), &[[3 * 32 + 9, -2 * 32 + 7], [-32 + 31, 0]]);
    }

    #[test]
    fn bad_regions_are_errors() {
        let r = BirdseyeRegion {
            x_min: -1.0,
            x_max: 1.0,
            y_min: 1.0,
            y_max: 5.0,
            m_per_px: 0.0,
        };
        assert!(r.size().is_err());
        let r = BirdseyeRegion {
            m_per_px: f64::NAN,
            ..r
        };
        assert!(r.size().is_err());
        let r = BirdseyeRegion {
            x_max: -2.0,
            m_per_px: 0.01,
            ..r
        };
        assert!(r.size().is_err());
    }
}
