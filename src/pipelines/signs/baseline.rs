//! The baseline of `vv signs eval`: the colour-threshold detector a user would write in an
//! afternoon with OpenCV, in host code.
//!
//! 1. `cv2.cvtColor(frame, COLOR_RGB2HSV)`, then `inRange` on the two red hue ranges
//!    (H <= 10 or H >= 170 of OpenCV's 0..180, S >= 70, V >= 50), OR-ed.
//! 2. 8-connected components of the mask (`connectedComponentsWithStats`); a component is a
//!    candidate when its box is 16..=160 px on its longer side, its aspect ratio (w / h) is
//!    within 0.6..=1.6 and it fills 15%..=85% of its box (a red border, not a red patch).
//! 3. A shape test on the component's rows: a triangle pointing up is narrow in the top
//!    fifth of its box and wide in the bottom fifth (widths < 0.5x), pointing down the
//!    reverse, otherwise a circle.
//! 4. The same classifier as the detector ([`SignDatabase::classify`](super::SignDatabase)),
//!    with the same rule: a candidate the database does not accept is dropped.

use super::{Channel, Detection, Shape, SignDatabase};
use crate::cpu::color::{hsv_of, HsvTables};
use crate::{Context, Image, Result};

/// The baseline's thresholds (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct BaselineParams {
    /// Red hues: `H <= hue_low` or `H >= hue_high` (OpenCV units, 2°).
    pub hue_low: u8,
    /// See `hue_low`.
    pub hue_high: u8,
    /// Least HSV saturation.
    pub sat_min: u8,
    /// Least HSV value.
    pub val_min: u8,
    /// Candidate sizes (the box's longer side), px.
    pub sizes: (u32, u32),
    /// Aspect ratios (w / h) of a candidate.
    pub aspect: (f64, f64),
    /// Fractions of its box a candidate fills.
    pub fill: (f64, f64),
}

impl Default for BaselineParams {
    fn default() -> Self {
        BaselineParams {
            hue_low: 10,
            hue_high: 170,
            sat_min: 70,
            val_min: 50,
            sizes: (16, 160),
            aspect: (0.6, 1.6),
            fill: (0.15, 0.85),
        }
    }
}

/// A connected component's box and pixel count.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Blob {
    /// `(x0, y0, x1, y1)`, px, exclusive ends.
    pub bbox: (u32, u32, u32, u32),
    /// Pixels in the component.
    pub area: usize,
    /// Its label in the label image.
    pub label: u32,
}

/// The boxes of the 8-connected components of `mask > 0` with the label image (see
/// [`components`](crate::pipelines::pisala::baseline::components)).
pub fn blobs(mask: &Image<u8>) -> (Vec<u32>, Vec<Blob>) {
    let (labels, areas) = crate::pipelines::pisala::baseline::components(mask, 0);
    let w = mask.width() as usize;
    let mut boxes = vec![(u32::MAX, u32::MAX, 0u32, 0u32); areas.len()];
    for (k, &l) in labels.iter().enumerate() {
        if l == 0 {
            continue;
        }
        let (x, y) = ((k % w) as u32, (k / w) as u32);
        let b = &mut boxes[l as usize];
        b.0 = b.0.min(x);
        b.1 = b.1.min(y);
        b.2 = b.2.max(x + 1);
        b.3 = b.3.max(y + 1);
    }
    let out = (1..areas.len())
        .map(|l| Blob {
            bbox: boxes[l],
            area: areas[l],
            label: l as u32,
        })
        .collect();
    (labels, out)
}

/// The shape of a component from the widths of its top and bottom fifths (module docs).
pub fn shape_of(labels: &[u32], width: u32, blob: &Blob) -> Shape {
    let (x0, y0, x1, y1) = blob.bbox;
    let band = ((y1 - y0) / 5).max(1);
    let span = |ys: std::ops::Range<u32>| {
        let (mut lo, mut hi) = (u32::MAX, 0u32);
        for y in ys {
            for x in x0..x1 {
                if labels[(y * width + x) as usize] == blob.label {
                    lo = lo.min(x);
                    hi = hi.max(x + 1);
                }
            }
        }
        hi.saturating_sub(lo) as f64
    };
    let (top, bottom) = (span(y0..y0 + band), span(y1 - band..y1));
    if top < 0.5 * bottom {
        Shape::TriangleUp
    } else if bottom < 0.5 * top {
        Shape::TriangleDown
    } else {
        Shape::Circle
    }
}

/// The baseline detector.
#[derive(Debug, Clone, Default)]
pub struct Baseline {
    /// Its thresholds.
    pub params: BaselineParams,
}

impl Baseline {
    /// The red mask of step 1.
    pub fn mask(&self, frame: &Image<[u8; 3]>) -> Result<Image<u8>> {
        let t = HsvTables::new();
        let p = &self.params;
        super::map_pixels(frame, |px| {
            let [h, s, v] = hsv_of(&t, px);
            let red = (h <= p.hue_low || h >= p.hue_high) && s >= p.sat_min && v >= p.val_min;
            if red {
                255
            } else {
                0
            }
        })
    }

    /// Candidates (steps 1-3), unclassified, with score = the fill fraction.
    pub fn candidates(&self, frame: &Image<[u8; 3]>) -> Result<Vec<Detection>> {
        let mask = self.mask(frame)?;
        let (labels, blobs) = blobs(&mask);
        let p = &self.params;
        let mut out = Vec::new();
        for b in &blobs {
            let (w, h) = (b.bbox.2 - b.bbox.0, b.bbox.3 - b.bbox.1);
            let side = w.max(h);
            let aspect = w as f64 / h as f64;
            let fill = b.area as f64 / (w as f64 * h as f64);
            if side < p.sizes.0
                || side > p.sizes.1
                || aspect < p.aspect.0
                || aspect > p.aspect.1
                || fill < p.fill.0
                || fill > p.fill.1
            {
                continue;
            }
            let shape = shape_of(&labels, mask.width(), b);
            // A square box on the component: triangles are placed so that their rows match.
            let (x, y, size) = match shape {
                Shape::Circle => (b.bbox.0, b.bbox.1, side),
                _ => {
                    let s = w.max((h * 25).div_ceil(21));
                    (b.bbox.0, b.bbox.1.saturating_sub((2 * s + 12) / 25), s)
                }
            };
            out.push(Detection {
                x,
                y,
                size,
                shape,
                channel: Channel::Red,
                score: fill,
                class: None,
            });
        }
        Ok(out)
    }

    /// Candidates, classified with `db` when given (unaccepted ones dropped), with the
    /// classifiers' thresholds of `params`.
    pub fn detect(
        &self,
        ctx: &Context,
        frame: &Image<[u8; 3]>,
        db: Option<&SignDatabase>,
        params: &super::SignParams,
    ) -> Result<Vec<Detection>> {
        let mut found = self.candidates(frame)?;
        if let Some(db) = db {
            let gray = crate::cpu::color::to_gray(frame)?;
            super::classify_detections(ctx, frame, &gray, db, params, &mut found)?;
            found.retain(|d| d.class.is_some());
        }
        Ok(found)
    }
}
