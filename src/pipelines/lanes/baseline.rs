//! The afternoon baseline of lane finding, as the classic OpenCV tutorial pipeline (Udacity's
//! CarND "finding lane lines" project) writes it, in the perspective image, host code on the
//! CPU reference:
//!
//! 1. grey frame, Gaussian blur 5x5, Canny 50/150;
//! 2. a trapezoid region of interest: the frame's bottom edge up to row `roi_top` (a fraction
//!    of the height), narrowing to the middle `apex_width` of the frame there;
//! 3. probabilistic line segments (the hough family: rho 1 px, theta 1°, 20 votes, segments
//!    of at least 3 % of the height with gaps up to 2 %);
//! 4. segments split by slope into a left set (`dx/dy < -0.3`, left half) and a right set
//!    (`dx/dy > 0.3`, right half), each fitted by least squares `x = m y + b` over its
//!    endpoints, weighted by length;
//! 5. the two lines from the bottom row up to `roi_top`.
//!
//! It finds the ego lane's two boundaries, never the others. Its region of interest suits a
//! camera whose horizon is a little above `roi_top` (TuSimple's: about 0.33 of the height).

use crate::cpu::hough::{hough_segments, HoughParams, SegmentParams};
use crate::{Image, Result};

/// Parameters of the baseline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaselineParams {
    /// The top of the region of interest, a fraction of the height (0..1).
    pub roi_top: f64,
    /// The width of the region's top edge, a fraction of the frame's width.
    pub apex_width: f64,
    /// Canny's thresholds.
    pub canny: (f64, f64),
}

impl Default for BaselineParams {
    fn default() -> Self {
        BaselineParams {
            roi_top: 0.40,
            apex_width: 0.25,
            canny: (50.0, 150.0),
        }
    }
}

/// A lane line of the image as `x = m y + b` (pixels), drawn from row `y_top` to the bottom.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageLine {
    /// `dx / dy`.
    pub m: f64,
    /// `x` at row 0, px.
    pub b: f64,
    /// The first row the line is drawn from, px.
    pub y_top: f64,
}

impl ImageLine {
    /// `x` at row `y`, px.
    pub fn x_at(&self, y: f64) -> f64 {
        self.m * y + self.b
    }
}

/// The baseline's lines of a grey frame: the left and right boundary of the ego lane, each
/// when found (left first).
pub fn detect(gray: &Image<u8>, p: &BaselineParams) -> Result<Vec<ImageLine>> {
    let (w, h) = gray.dimensions();
    let blurred = crate::cpu::filter::gaussian_blur(gray, 5, 0.0)?;
    let mut edges = crate::cpu::canny::canny(&blurred, p.canny.0, p.canny.1, false)?;
    let top = p.roi_top * h as f64;
    let (wf, hf) = (w as f64, h as f64);
    for y in 0..h {
        // The trapezoid's half-width at row y: from the apex's to the full frame's.
        let t = ((y as f64 - top) / (hf - top)).clamp(0.0, 1.0);
        let half = wf * (p.apex_width / 2.0 + t * (0.5 - p.apex_width / 2.0));
        for x in 0..w {
            let inside = y as f64 >= top && (x as f64 + 0.5 - wf / 2.0).abs() <= half;
            if !inside {
                edges.set(x, y, 0);
            }
        }
    }
    let sp = SegmentParams::new(
        HoughParams {
            threshold: 20,
            max_lines: 60,
            ..Default::default()
        },
        ((0.03 * hf).round() as u32).max(5),
        ((0.02 * hf).round() as u32).max(2),
    );
    let segs = hough_segments(&edges, &sp, None)?;
    let mut out = Vec::new();
    for left in [true, false] {
        // Weighted least squares of x = m y + b over the endpoints.
        let (mut sw, mut sy, mut sx, mut syy, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for s in &segs {
            let (x1, y1, x2, y2) = (s.x1 as f64, s.y1 as f64, s.x2 as f64, s.y2 as f64);
            if (y2 - y1).abs() < 1.0 {
                continue;
            }
            let slope = (x2 - x1) / (y2 - y1);
            let mid = (x1 + x2) / 2.0;
            let is_left = slope < -0.3 && mid < wf / 2.0;
            let is_right = slope > 0.3 && mid >= wf / 2.0;
            if (left && !is_left) || (!left && !is_right) {
                continue;
            }
            let len = ((x2 - x1).powi(2) + (y2 - y1).powi(2)).sqrt();
            for (x, y) in [(x1, y1), (x2, y2)] {
                sw += len;
                sy += len * y;
                sx += len * x;
                syy += len * y * y;
                sxy += len * x * y;
            }
        }
        let den = sw * syy - sy * sy;
        if sw <= 0.0 || den.abs() < 1e-9 {
            continue;
        }
        let m = (sw * sxy - sy * sx) / den;
        let b = (sx - m * sy) / sw;
        out.push(ImageLine { m, b, y_top: top });
    }
    Ok(out)
}
