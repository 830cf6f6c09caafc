//! The learned verifier and classifier of sign candidates: a HOG and colour descriptor of
//! the candidate's patch and a linear softmax over the sign classes plus
//! [`BACKGROUND`] (not a sign), trained on the database folder.
//!
//! Why a stage the paper does not have: on GTSDB's design half the paper's correlation
//! classifier (a 32x32 grey patch against every database entry) could not tell signs from
//! the red clutter the shape models also match (about 10 false detections a frame were
//! left at any threshold that kept the signs), and its top-1 fell to about 45% on the report
//! half because a detection box a few pixels off moves every pixel of the patch. Histograms
//! of gradient orientation over 8x8-pixel cells tolerate such shifts, and negatives mined
//! from the design half teach what is not a sign. The figures are in the note.
//!
//! The descriptor of a box: the box enlarged by 1/8 of its side each way (clamped to the
//! image), reduced by area averaging to [`SIDE`]² in grey and in two chromaticities; then
//! - HOG: central-difference gradients, 9 unsigned orientation bins (linear between bins),
//!   4x4 cells of 8x8 px, 2x2-cell blocks (9 of them) normalised L2-Hys (clip 0.2): 324;
//! - colour: the mean of `R / (R + G + B)` and `B / (R + G + B)` in each cell, less their
//!   patch means (so a white balance of the whole scene does not matter): 32.
//!
//! Host code in `f64`, the same on every backend. Training is deterministic (a fixed seed
//! and order): plain SGD on the cross-entropy with an L2 penalty, features standardised.

use crate::{Error, Image, Result};
use rand::seq::SliceRandom;
use rand::SeedableRng;

/// The side of the descriptor's patch, px.
pub const SIDE: usize = 32;
/// The class id of a database entry that is not a sign (a mined false detection).
pub const BACKGROUND: u32 = 255;
/// The side of a HOG cell, px.
pub const CELL: usize = 4;
/// The descriptor's length: the HOG values (2x2-cell blocks of 9 bins) and 32 colour values.
pub const DIMS: usize = (SIDE / CELL - 1) * (SIDE / CELL - 1) * 36 + 32;

/// The descriptor of the box `(x0, y0, x1, y1)` (exclusive ends) of `rgb` (see the module
/// docs).
pub fn descriptor(rgb: &Image<[u8; 3]>, bbox: (u32, u32, u32, u32)) -> Result<Vec<f64>> {
    let (w, h) = rgb.dimensions();
    let (x0, y0, x1, y1) = bbox;
    if x1 <= x0 || y1 <= y0 || x0 >= w || y0 >= h {
        return Err(Error::invalid(
            "bbox",
            format!("{bbox:?} is not a box of the {w}x{h} image"),
        ));
    }
    let (mx, my) = ((x1 - x0).div_ceil(8), (y1 - y0).div_ceil(8));
    let (x0, y0) = (x0.saturating_sub(mx), y0.saturating_sub(my));
    let (x1, y1) = ((x1 + mx).min(w), (y1 + my).min(h));
    let (bw, bh) = ((x1 - x0) as usize, (y1 - y0) as usize);
    // Area reduction of grey and chromaticities to SIDE x SIDE (each output pixel the mean
    // of the source pixels whose centre falls in it; at least one).
    let mut grey = vec![0f64; SIDE * SIDE];
    let mut cr = vec![0f64; SIDE * SIDE];
    let mut cb = vec![0f64; SIDE * SIDE];
    let span = |u: usize, n: usize| {
        let a = u * n / SIDE;
        let b = ((u + 1) * n / SIDE).max(a + 1).min(n);
        (a.min(n - 1), b)
    };
    for v in 0..SIDE {
        let (ya, yb) = span(v, bh);
        for u in 0..SIDE {
            let (xa, xb) = span(u, bw);
            let (mut g, mut r, mut b, mut n) = (0.0, 0.0, 0.0, 0.0);
            for y in ya..yb {
                let row = rgb.row(y0 + y as u32);
                for p in &row[x0 as usize + xa..x0 as usize + xb] {
                    let s = (p[0] as f64 + p[1] as f64 + p[2] as f64).max(1.0);
                    g += crate::cpu::color::gray_of(*p) as f64;
                    r += p[0] as f64 / s;
                    b += p[2] as f64 / s;
                    n += 1.0;
                }
            }
            grey[v * SIDE + u] = g / n;
            cr[v * SIDE + u] = r / n;
            cb[v * SIDE + u] = b / n;
        }
    }
    let mut out = Vec::with_capacity(DIMS);
    hog(&grey, &mut out);
    let cells = SIDE / 8;
    for ch in [&cr, &cb] {
        let mean = ch.iter().sum::<f64>() / ch.len() as f64;
        for cy in 0..cells {
            for cx in 0..cells {
                let mut s = 0.0;
                for y in 0..8 {
                    for x in 0..8 {
                        s += ch[(cy * 8 + y) * SIDE + cx * 8 + x];
                    }
                }
                out.push(s / 64.0 - mean);
            }
        }
    }
    Ok(out)
}

fn hog(img: &[f64], out: &mut Vec<f64>) {
    let cells = SIDE / CELL;
    let mut hist = vec![0f64; cells * cells * 9];
    for y in 0..SIDE {
        for x in 0..SIDE {
            let at = |xx: usize, yy: usize| img[yy * SIDE + xx];
            let gx = at((x + 1).min(SIDE - 1), y) - at(x.saturating_sub(1), y);
            let gy = at(x, (y + 1).min(SIDE - 1)) - at(x, y.saturating_sub(1));
            let m = (gx * gx + gy * gy).sqrt();
            if m == 0.0 {
                continue;
            }
            let mut a = gy.atan2(gx).to_degrees();
            if a < 0.0 {
                a += 180.0;
            }
            let pos = a / 20.0 - 0.5;
            let lo = pos.floor();
            let f = pos - lo;
            let b0 = (lo as i64).rem_euclid(9) as usize;
            let b1 = (b0 + 1) % 9;
            let c = (y / CELL) * cells + x / CELL;
            hist[c * 9 + b0] += m * (1.0 - f);
            hist[c * 9 + b1] += m * f;
        }
    }
    for by in 0..cells - 1 {
        for bx in 0..cells - 1 {
            let mut block = Vec::with_capacity(36);
            for (dy, dx) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                let c = (by + dy) * cells + bx + dx;
                block.extend_from_slice(&hist[c * 9..c * 9 + 9]);
            }
            let norm = |v: &mut Vec<f64>| {
                let n = (v.iter().map(|x| x * x).sum::<f64>() + 1e-6).sqrt();
                v.iter_mut().for_each(|x| *x /= n);
            };
            norm(&mut block);
            block.iter_mut().for_each(|x| *x = x.min(0.2));
            norm(&mut block);
            out.extend(block);
        }
    }
}

/// A linear softmax classifier over standardised descriptors.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearClassifier {
    /// The class ids, in the order of the weight rows.
    pub classes: Vec<u32>,
    /// The training mean of each feature.
    pub mean: Vec<f64>,
    /// 1 / the training standard deviation of each feature (1 where it is 0).
    pub scale: Vec<f64>,
    /// One row a class: [`DIMS`] weights, then the bias.
    pub weights: Vec<Vec<f64>>,
}

/// `Σ a_i b_i` with eight running sums (lane `i % 8`), added in a fixed order at the end:
/// vectorised, and the same value on every machine and thread count.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7])) + tail
}

impl LinearClassifier {
    /// Trains on `(class id, descriptor)` samples (at least two classes): `epochs` passes of
    /// SGD in an order shuffled by `seed`.
    pub fn train(samples: &[(u32, Vec<f64>)], epochs: usize, seed: u64) -> Result<Self> {
        Self::train_with(samples, epochs, seed, TRAIN_LAMBDA)
    }

    /// [`LinearClassifier::train`] with the L2 penalty `lambda`.
    pub fn train_with(
        samples: &[(u32, Vec<f64>)],
        epochs: usize,
        seed: u64,
        lambda: f64,
    ) -> Result<Self> {
        let mut classes: Vec<u32> = samples.iter().map(|s| s.0).collect();
        classes.sort_unstable();
        classes.dedup();
        if classes.len() < 2 {
            return Err(Error::invalid("samples", "need at least two classes"));
        }
        if samples.iter().any(|s| s.1.len() != DIMS) {
            return Err(Error::invalid(
                "samples",
                format!("descriptors must have {DIMS} values"),
            ));
        }
        let n = samples.len() as f64;
        let mut mean = vec![0f64; DIMS];
        for s in samples {
            for (m, v) in mean.iter_mut().zip(&s.1) {
                *m += v / n;
            }
        }
        let mut var = vec![0f64; DIMS];
        for s in samples {
            for ((q, v), m) in var.iter_mut().zip(&s.1).zip(&mean) {
                *q += (v - m) * (v - m) / n;
            }
        }
        let scale: Vec<f64> = var
            .iter()
            .map(|&v| if v > 1e-12 { 1.0 / v.sqrt() } else { 1.0 })
            .collect();
        let xs: Vec<(usize, Vec<f64>)> = samples
            .iter()
            .map(|s| {
                let k = classes.binary_search(&s.0).unwrap();
                let x =
                    s.1.iter()
                        .zip(&mean)
                        .zip(&scale)
                        .map(|((v, m), c)| (v - m) * c)
                        .collect();
                (k, x)
            })
            .collect();
        let weights = vec![vec![0f64; DIMS + 1]; classes.len()];
        let mut c = LinearClassifier {
            classes,
            mean,
            scale,
            weights,
        };
        let mut order: Vec<usize> = (0..xs.len()).collect();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let mut step = 0usize;
        for _ in 0..epochs {
            order.shuffle(&mut rng);
            for &i in &order {
                let (k, x) = &xs[i];
                let lr = 0.05 / (1.0 + step as f64 * 1e-4);
                step += 1;
                let p = c.probabilities_std(x);
                for (j, row) in c.weights.iter_mut().enumerate() {
                    let g = p[j] - (j == *k) as u8 as f64;
                    for (wv, xv) in row[..DIMS].iter_mut().zip(x) {
                        *wv -= lr * (g * xv + lambda * *wv);
                    }
                    row[DIMS] -= lr * g;
                }
            }
        }
        Ok(c)
    }

    fn probabilities_std(&self, x: &[f64]) -> Vec<f64> {
        let z: Vec<f64> = self
            .weights
            .iter()
            .map(|row| row[DIMS] + dot(&row[..DIMS], x))
            .collect();
        let m = z.iter().copied().fold(f64::MIN, f64::max);
        let e: Vec<f64> = z.iter().map(|v| (v - m).exp()).collect();
        let s: f64 = e.iter().sum();
        e.into_iter().map(|v| v / s).collect()
    }

    /// The class probabilities of a descriptor, in the order of [`LinearClassifier::classes`].
    pub fn probabilities(&self, f: &[f64]) -> Vec<f64> {
        let x: Vec<f64> = f
            .iter()
            .zip(&self.mean)
            .zip(&self.scale)
            .map(|((v, m), c)| (v - m) * c)
            .collect();
        self.probabilities_std(&x)
    }

    /// The most probable class and its probability (ties: the smaller id).
    pub fn predict(&self, f: &[f64]) -> (u32, f64) {
        let p = self.probabilities(f);
        let mut best = 0;
        for (i, v) in p.iter().enumerate() {
            if *v > p[best] {
                best = i;
            }
        }
        (self.classes[best], p[best])
    }

    /// The most probable sign class (not [`BACKGROUND`]; ties: the smaller id) and the
    /// probability that the descriptor is a sign at all (`1 - P(BACKGROUND)`); `None` when
    /// the classifier knows no sign class.
    pub fn sign_class(&self, f: &[f64]) -> Option<(u32, f64)> {
        let p = self.probabilities(f);
        let mut best: Option<usize> = None;
        let mut background = 0.0;
        for (i, v) in p.iter().enumerate() {
            if self.classes[i] == BACKGROUND {
                background = *v;
            } else if best.is_none_or(|b| *v > p[b]) {
                best = Some(i);
            }
        }
        best.map(|b| (self.classes[b], 1.0 - background))
    }

    /// The classifier as text: a header line, the classes, the means, the scales, then one
    /// line of weights a class (Rust's shortest round-trip floats: reading it back gives the
    /// same classifier bit for bit).
    pub fn to_text(&self) -> String {
        let line = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x:?}"))
                .collect::<Vec<_>>()
                .join(" ")
        };
        let mut s = format!("vehicle-vision sign classifier v1 {DIMS}\n");
        s.push_str(
            &self
                .classes
                .iter()
                .map(|c| c.to_string())
                .collect::<Vec<_>>()
                .join(" "),
        );
        s.push('\n');
        s.push_str(&line(&self.mean));
        s.push('\n');
        s.push_str(&line(&self.scale));
        s.push('\n');
        for row in &self.weights {
            s.push_str(&line(row));
            s.push('\n');
        }
        s
    }

    /// Reads [`LinearClassifier::to_text`]'s format.
    pub fn from_text(text: &str) -> Result<Self> {
        let bad = |why: &str| Error::Io(format!("sign classifier: {why}"));
        let mut lines = text.lines();
        if lines.next() != Some(&format!("vehicle-vision sign classifier v1 {DIMS}")) {
            return Err(bad("not a v1 classifier of this descriptor"));
        }
        let nums = |l: Option<&str>, n: usize| -> Result<Vec<f64>> {
            let v: Vec<f64> = l
                .ok_or_else(|| bad("truncated"))?
                .split_whitespace()
                .map(|x| x.parse::<f64>().map_err(|_| bad("not a number")))
                .collect::<Result<_>>()?;
            if v.len() != n {
                return Err(bad("a line has the wrong length"));
            }
            Ok(v)
        };
        let classes: Vec<u32> = lines
            .next()
            .ok_or_else(|| bad("truncated"))?
            .split_whitespace()
            .map(|x| x.parse::<u32>().map_err(|_| bad("not a class id")))
            .collect::<Result<_>>()?;
        let mean = nums(lines.next(), DIMS)?;
        let scale = nums(lines.next(), DIMS)?;
        let weights = (0..classes.len())
            .map(|_| nums(lines.next(), DIMS + 1))
            .collect::<Result<Vec<_>>>()?;
        Ok(LinearClassifier {
            classes,
            mean,
            scale,
            weights,
        })
    }
}

/// The L2 penalty of [`LinearClassifier::train`].
pub const TRAIN_LAMBDA: f64 = 1e-2;

/// The jitters of a labelled box used as training samples: `(dx, dy, scale)` with shifts as
/// fractions of the box's side — what a detection box that found the sign may look like.
pub const JITTERS: [(f64, f64, f64); 9] = [
    (0.0, 0.0, 1.0),
    (0.08, 0.0, 1.0),
    (-0.08, 0.0, 1.0),
    (0.0, 0.08, 1.0),
    (0.0, -0.08, 1.0),
    (0.0, 0.0, 0.9),
    (0.0, 0.0, 1.1),
    (0.06, 0.06, 1.05),
    (-0.06, -0.06, 0.95),
];

/// The box `b` moved by `(dx, dy)` of its size and scaled about its centre, clamped to a
/// `w x h` image (at least 1 px).
pub fn jitter(b: (u32, u32, u32, u32), j: (f64, f64, f64), w: u32, h: u32) -> (u32, u32, u32, u32) {
    let (bw, bh) = ((b.2 - b.0) as f64, (b.3 - b.1) as f64);
    let (cx, cy) = (
        (b.0 + b.2) as f64 / 2.0 + j.0 * bw,
        (b.1 + b.3) as f64 / 2.0 + j.1 * bh,
    );
    let (hw, hh) = (bw * j.2 / 2.0, bh * j.2 / 2.0);
    let c = |v: f64, n: u32| v.round().clamp(0.0, n as f64) as u32;
    let (x0, y0) = (c(cx - hw, w - 1), c(cy - hh, h - 1));
    (x0, y0, c(cx + hw, w).max(x0 + 1), c(cy + hh, h).max(y0 + 1))
}
