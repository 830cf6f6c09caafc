//! The baseline vehicle detector: the dark shadow under a vehicle, as a user would write it in
//! an afternoon with OpenCV-style steps (the classic shadow hypothesis of Tzomakas and von
//! Seelen, 1998).
//!
//! 1. The road's grey level: mean `m` and standard deviation `s` of the free road ahead
//!    (the ground patch 6-12 m ahead, 1.5 m either side of the camera; `s` at least 8).
//! 2. The shadow mask: pixels darker than `m - k s` ([`BaselineParams::k_sigma`]), below the
//!    horizon, within [`BaselineParams::lateral_m`] of the camera on the ground.
//! 3. Each row's runs of shadow pixels (gaps up to 2 px closed) as wide as a vehicle there
//!    (the camera's metres per pixel at that row, [`BaselineParams::width_m`]) give a box:
//!    the run's columns, its row as the bottom, and the height of a 1.5 m vehicle there.
//! 4. Non-maximum suppression (IoU > 0.3), strongest first: the score is the run's mean
//!    darkness below `m`, over `s`.
//!
//! No learning, no edges: it finds what casts a dark shadow and is as wide as a car, and it
//! takes tree shadows and dark walls for cars.

use super::BoxPx;
use crate::camera::Camera;
use crate::{Error, Image, Result};
use glam::DVec2;

/// Parameters of the baseline.
#[derive(Debug, Clone, PartialEq)]
pub struct BaselineParams {
    /// Shadow threshold: `m - k_sigma * s` grey levels.
    pub k_sigma: f64,
    /// Plausible shadow widths, metres (wide enough for a car seen obliquely).
    pub width_m: (f64, f64),
    /// Height of the box drawn over a shadow, metres.
    pub height_m: f64,
    /// The road band searched, metres either side of the camera.
    pub lateral_m: f64,
    /// Most detections.
    pub max_vehicles: usize,
}

impl Default for BaselineParams {
    fn default() -> Self {
        BaselineParams {
            k_sigma: 3.0,
            width_m: (1.2, 5.0),
            height_m: 1.5,
            lateral_m: 8.0,
            max_vehicles: 10,
        }
    }
}

/// The baseline's detections: boxes `(x0, y0, x1, y1)` (exclusive ends) with their scores,
/// strongest first.
pub fn detect(frame: &Image<u8>, cam: &Camera, p: &BaselineParams) -> Result<Vec<(BoxPx, f64)>> {
    cam.validate()?;
    if frame.dimensions() != (cam.width, cam.height) {
        return Err(Error::invalid("frame", "is not the camera's size"));
    }
    if !(p.k_sigma.is_finite()
        && p.height_m > 0.0
        && p.width_m.0 > 0.0
        && p.width_m.1 > p.width_m.0)
    {
        return Err(Error::invalid(
            "params",
            "finite k, positive sizes, width_m.0 < width_m.1",
        ));
    }
    let (w, h) = (frame.width() as usize, frame.height() as usize);
    let px = frame.as_slice();
    // 1. The free road ahead.
    let (mut sum, mut sq, mut n) = (0.0f64, 0.0f64, 0usize);
    let a = cam.ground_to_pixel(DVec2::new(
        cam.pose.lateral - 1.5,
        cam.pose.longitudinal + 6.0,
    ));
    let b = cam.ground_to_pixel(DVec2::new(
        cam.pose.lateral + 1.5,
        cam.pose.longitudinal + 12.0,
    ));
    if let (Some(a), Some(b)) = (a, b) {
        let (y0, y1) = (b.y.max(0.0) as usize, (a.y.max(0.0) as usize).min(h));
        for y in y0..y1 {
            for x in (a.x.max(0.0) as usize)..(b.x.max(0.0) as usize).min(w) {
                let v = px[y * w + x] as f64;
                sum += v;
                sq += v * v;
                n += 1;
            }
        }
    }
    if n < 16 {
        return Ok(Vec::new());
    }
    let m = sum / n as f64;
    let s = (sq / n as f64 - m * m).max(0.0).sqrt().max(8.0);
    let thr = m - p.k_sigma * s;
    // 2-3. Runs of shadow on each row below the horizon.
    let mut cands: Vec<(BoxPx, f64)> = Vec::new();
    for y in 0..h {
        let Some((_, u0, ppm)) = super::ground_row(cam, y as f64) else {
            continue;
        };
        let band = (
            (u0 - p.lateral_m * ppm).max(0.0) as usize,
            ((u0 + p.lateral_m * ppm).max(0.0) as usize).min(w),
        );
        let row = &px[y * w..(y + 1) * w];
        let mut x = band.0;
        while x < band.1 {
            if (row[x] as f64) >= thr {
                x += 1;
                continue;
            }
            let start = x;
            let mut end = x + 1; // exclusive end of the last dark pixel
            let mut dark = 0.0;
            while x < band.1 {
                if (row[x] as f64) < thr {
                    end = x + 1;
                    dark += m - row[x] as f64;
                    x += 1;
                } else if x - end < 2 {
                    x += 1;
                } else {
                    break;
                }
            }
            let len = (end - start) as f64;
            if len < p.width_m.0 * ppm || len > p.width_m.1 * ppm {
                continue;
            }
            let bh = (p.height_m * ppm).round() as usize;
            if bh < 4 || bh > y {
                continue;
            }
            cands.push((
                (start as u32, (y - bh) as u32, end as u32, y as u32 + 1),
                dark / len / s,
            ));
        }
    }
    // 4. Strongest first, overlaps suppressed.
    cands.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let mut out: Vec<(BoxPx, f64)> = Vec::new();
    for c in cands {
        if out.len() >= p.max_vehicles {
            break;
        }
        if out.iter().all(|o| super::eval::iou(o.0, c.0) <= 0.3) {
            out.push(c);
        }
    }
    Ok(out)
}
