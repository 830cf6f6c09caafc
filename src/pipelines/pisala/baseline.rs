//! The baseline every PISALA table is printed beside: the floor-line finder an OpenCV user
//! writes in an afternoon, in Rust on this crate's kernels.
//!
//! 1. **Black hat** (`cv2.morphologyEx(img, MORPH_BLACKHAT, k x k rectangle)`, closing minus
//!    image): a dark line narrower than `k` comes out bright on black. `k` is odd and two
//!    pixels wider than the widest the line gets in the frame (its width square on, at the
//!    bottom row, from the camera). For bright lines the top hat (`image - opening`).
//! 2. **Otsu's threshold** (`cv2.threshold(..., THRESH_BINARY | THRESH_OTSU)`), never below
//!    [`MIN_THRESHOLD`] grey levels so a flat frame gives nothing.
//! 3. **The largest 8-connected component** (`cv2.connectedComponentsWithStats`, the
//!    biggest by area; at least [`MIN_AREA`] pixels).
//! 4. **`cv2.fitLine(DIST_L2)`** on the component's pixel centres (undistorted with the
//!    camera's lens model first, as `cv2.undistortPoints` would): the orthogonal-regression
//!    line is the line's centre; its ends are the extreme projections of the pixels.
//!
//! The centre line goes to the floor through the same camera as the detector's, so both are
//! scored the same way. With [`Polarity::Either`] both hats run and the larger component
//! wins.

use super::{to_line, width_table, Line, LineParams, Polarity};
use crate::camera::Camera;
use crate::morphology::{MorphOp, StructuringElement};
use crate::{Context, Error, Image, Result};
use glam::DVec2;

/// The threshold never goes below this many grey levels of hat response.
pub const MIN_THRESHOLD: u8 = 10;
/// Fewest pixels the kept component needs.
pub const MIN_AREA: usize = 20;

/// What the baseline found in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct BaselineDetection {
    /// The centre line (`None`: no component passed).
    pub centre: Option<Line>,
    /// The threshold Otsu chose (after the floor).
    pub threshold: u8,
    /// Pixels of the kept component.
    pub area: usize,
    /// The polarity of the result.
    pub polarity: Polarity,
}

/// The baseline for one camera (see the module docs).
pub struct Baseline<'c> {
    ctx: &'c Context,
    camera: Camera,
    polarity: Polarity,
    kernel: u32,
}

impl<'c> Baseline<'c> {
    /// A baseline for frames of `camera`, with the line width and polarity of `params`.
    pub fn new(ctx: &'c Context, camera: &Camera, params: &LineParams) -> Result<Self> {
        let square = LineParams {
            width_tolerance: 0.0,
            max_angle_deg: 0.0,
            min_width_px: 0.0,
            ..*params
        };
        let table = width_table(camera, &square)?;
        let widest = table
            .rows
            .iter()
            .filter(|r| r.0 <= r.1)
            .map(|r| r.1)
            .max()
            .ok_or_else(|| Error::invalid("camera", "no image row sees the floor"))?;
        let k = widest.div_ceil(crate::line_edges::SUBPIXEL) + 2;
        Ok(Baseline {
            ctx,
            camera: *camera,
            polarity: params.polarity,
            kernel: (k | 1).min(camera.width.min(camera.height) | 1),
        })
    }

    /// The side of the square structuring element, pixels.
    pub fn kernel(&self) -> u32 {
        self.kernel
    }

    /// Finds the line in one grey frame of the camera's size.
    pub fn detect(&self, frame: &Image<u8>) -> Result<BaselineDetection> {
        super::check_frame(&self.camera, frame)?;
        let se = StructuringElement::rect(self.kernel, self.kernel);
        let mut best: Option<BaselineDetection> = None;
        for (pol, op) in [
            (Polarity::Dark, MorphOp::BlackHat),
            (Polarity::Bright, MorphOp::TopHat),
        ] {
            if self.polarity != Polarity::Either && self.polarity != pol {
                continue;
            }
            let hat = crate::morphology::morphology(self.ctx, frame, op, se, 1)?;
            let d = self.fit(&hat, pol);
            if best.as_ref().is_none_or(|b| d.area > b.area) {
                best = Some(d);
            }
        }
        Ok(best.expect("at least one polarity"))
    }

    fn fit(&self, hat: &Image<u8>, polarity: Polarity) -> BaselineDetection {
        let threshold = otsu(hat).max(MIN_THRESHOLD);
        let (labels, areas) = components(hat, threshold);
        let mut out = BaselineDetection {
            centre: None,
            threshold,
            area: 0,
            polarity,
        };
        // The largest component; the lowest label on a tie.
        let Some((label, &area)) = areas
            .iter()
            .enumerate()
            .skip(1)
            .max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(&a.0)))
        else {
            return out;
        };
        out.area = area;
        if area < MIN_AREA {
            return out;
        }
        let w = hat.width() as usize;
        let pts: Vec<DVec2> = labels
            .iter()
            .enumerate()
            .filter(|(_, &l)| l as usize == label)
            .filter_map(|(k, _)| undistorted(&self.camera, (k % w) as f64, (k / w) as f64))
            .collect();
        out.centre =
            fit_line(&pts).map(|(normal, rho, a, b)| to_line(&self.camera, normal, rho, a, b));
        out
    }
}

fn undistorted(cam: &Camera, x: f64, y: f64) -> Option<DVec2> {
    super::undistorted(cam, x, y)
}

/// Otsu's threshold of an 8-bit image: the `t` that maximises the between-class variance of
/// `{v <= t}` and `{v > t}` (OpenCV's convention: pixels above `t` are foreground); the
/// smallest such `t` on a tie, 0 on a flat image.
pub fn otsu(img: &Image<u8>) -> u8 {
    let mut hist = [0u64; 256];
    for &v in img.as_slice() {
        hist[v as usize] += 1;
    }
    let n = img.as_slice().len() as f64;
    let total: f64 = hist
        .iter()
        .enumerate()
        .map(|(v, &c)| v as f64 * c as f64)
        .sum();
    let (mut w0, mut s0) = (0.0f64, 0.0f64);
    let (mut best, mut best_t) = (-1.0f64, 0u8);
    for (t, &c) in hist.iter().enumerate().take(255) {
        w0 += c as f64;
        s0 += t as f64 * c as f64;
        let w1 = n - w0;
        if w0 == 0.0 || w1 == 0.0 {
            continue;
        }
        let (m0, m1) = (s0 / w0, (total - s0) / w1);
        let var = w0 * w1 * (m0 - m1) * (m0 - m1);
        if var > best {
            best = var;
            best_t = t as u8;
        }
    }
    best_t
}

/// 8-connected components of `img > threshold`: a label a pixel (0 = background, then 1, 2,
/// ... in raster order of each component's first pixel) and the area of each label.
pub fn components(img: &Image<u8>, threshold: u8) -> (Vec<u32>, Vec<usize>) {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let px = img.as_slice();
    let mut labels = vec![0u32; w * h];
    let mut areas = vec![0usize];
    let mut stack = Vec::new();
    for start in 0..w * h {
        if px[start] <= threshold || labels[start] != 0 {
            continue;
        }
        let label = areas.len() as u32;
        areas.push(0);
        labels[start] = label;
        stack.push(start);
        while let Some(k) = stack.pop() {
            areas[label as usize] += 1;
            let (x, y) = ((k % w) as isize, (k / w) as isize);
            for dy in -1..=1isize {
                for dx in -1..=1isize {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx < 0 || ny < 0 || nx >= w as isize || ny >= h as isize {
                        continue;
                    }
                    let q = ny as usize * w + nx as usize;
                    if px[q] > threshold && labels[q] == 0 {
                        labels[q] = label;
                        stack.push(q);
                    }
                }
            }
        }
    }
    (labels, areas)
}

/// `cv2.fitLine` with `DIST_L2`: the orthogonal-regression line of the points as
/// `(normal, rho)` with `normal . p = rho`, and the extreme projections of the points on it
/// (the one nearer the top of the frame first). `None` with fewer than two distinct points.
pub fn fit_line(pts: &[DVec2]) -> Option<(DVec2, f64, DVec2, DVec2)> {
    if pts.len() < 2 {
        return None;
    }
    let m = pts.iter().copied().sum::<DVec2>() / pts.len() as f64;
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for p in pts {
        let d = *p - m;
        sxx += d.x * d.x;
        syy += d.y * d.y;
        sxy += d.x * d.y;
    }
    if sxx + syy <= 0.0 {
        return None;
    }
    // The direction of the largest spread.
    let theta = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let dir = DVec2::new(theta.cos(), theta.sin());
    let normal = DVec2::new(-dir.y, dir.x);
    let rho = normal.dot(m);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in pts {
        let t = dir.dot(*p - m);
        lo = lo.min(t);
        hi = hi.max(t);
    }
    let (a, b) = (m + dir * lo, m + dir * hi);
    Some(if a.y <= b.y {
        (normal, rho, a, b)
    } else {
        (normal, rho, b, a)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn otsu_splits_two_levels() {
        let mut v = vec![20u8; 100];
        v.extend(std::iter::repeat_n(200u8, 50));
        let img = Image::from_vec(150, 1, v).unwrap();
        let t = otsu(&img);
        assert!((20..200).contains(&t), "{t}");
        assert_eq!(otsu(&Image::filled(4, 4, 7u8).unwrap()), 0);
    }

    #[test]
    fn components_are_eight_connected() {
        // Two diagonal pixels touch; a third pixel apart.
        let mut img = Image::filled(5, 5, 0u8).unwrap();
        img.set(0, 0, 255);
        img.set(1, 1, 255);
        img.set(4, 4, 255);
        let (labels, areas) = components(&img, 10);
        assert_eq!(areas, vec![0, 2, 1]);
        assert_eq!(labels[0], 1);
        assert_eq!(labels[6], 1);
        assert_eq!(labels[24], 2);
    }

    #[test]
    fn fit_line_recovers_a_line() {
        let pts: Vec<DVec2> = (0..50)
            .map(|k| DVec2::new(3.0 + 0.5 * k as f64, 10.0 + k as f64))
            .collect();
        let (n, rho, a, b) = fit_line(&pts).unwrap();
        for p in &pts {
            assert!((n.dot(*p) - rho).abs() < 1e-9);
        }
        assert!(a.y < b.y && (a - pts[0]).length() < 1e-9);
        assert!(fit_line(&[DVec2::ONE, DVec2::ONE]).is_none());
    }
}
