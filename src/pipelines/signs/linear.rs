//! The learned verifier and classifier of sign candidates: a HOG and colour descriptor of
//! the candidate's patch, a linear softmax over the kinds of sign ([`verifier_group`])
//! plus [`BACKGROUND`] (not a sign) that decides whether a proposal is a sign, and a second
//! linear softmax over the sign classes alone, on the pictogram inside the border, that
//! names its class; both trained on the database folder, with rare classes weighted up
//! ([`TRAIN_BALANCE`]).
//!
//! Why a stage the paper does not have: on GTSDB's design half the paper's correlation
//! classifier (a 32x32 grey patch against every database entry) could not tell signs from
//! the red clutter the shape models also match (about 10 false detections a frame were
//! left at any threshold that kept the signs), and its top-1 fell to about 45% on the report
//! half because a detection box a few pixels off moves every pixel of the patch. Histograms
//! of gradient orientation over cells tolerate such shifts, and negatives mined from the
//! design half teach what is not a sign. The figures are in the note.
//!
//! Why the pictogram has its own patch and stage: the classes that were confused are those
//! that differ only inside the border (speed limits 80 / 100 / 120, the warning triangles'
//! symbols). On the whole box's patch the pictogram of a 30 px sign spans a few HOG cells;
//! a second patch cut [`INNER_MARGIN`] inside the box resolves it. On GTSDB's report half
//! the inner patch raised top-1 of the found signs from 67.1% to 80.9%, and naming the class
//! by a stage trained on the signs alone, on that patch alone, to 91.2%.
//!
//! Why the first stage reads only the whole box's values ([`BOX_DIMS`]): most proposals
//! (about 190 a frame) are clutter it rejects, so the pictogram's patch is resampled and
//! its HOG computed only for the few it accepts ([`LinearClassifier::classify_box`]). That
//! took the learned classifier from about 42 to 20 ms a 1360x800 frame on the CPU; on the
//! report half the signs >= 20 px found went from 70.3% to 68.3% (two signs) at the same
//! 0.09 false detections a frame, top-1 from 90.1% to 89.9%.
//!
//! The descriptor of a box ([`DIMS`] values), in this order:
//! - the box enlarged by 1/8 of its side each way (clamped to the image), resampled to
//!   [`SIDE`]² (area averaging when reducing, linear interpolation when enlarging) in R, G
//!   and B; the HOG of its grey (`0.299 R + 0.587 G + 0.114 B`): central-difference gradients, 9 unsigned orientation
//!   bins (linear between bins), cells of [`CELL`]² px, 2x2-cell blocks normalised L2-Hys
//!   (clip 0.2): [`HOG_DIMS`] values;
//! - colour: `R / (R + G + B)` and `B / (R + G + B)` of the resampled patch, averaged in
//!   each 8x8 cell, less their patch means (so a white balance of the whole scene does not
//!   matter): 32 values;
//! - the [`PICTOGRAM`]: the HOG of the box shrunk by [`INNER_MARGIN`] of its side each way,
//!   resampled the same way.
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
pub const DIMS: usize = 2 * HOG_DIMS + 32;
/// The length of one patch's HOG: 2x2-cell blocks of 9 bins.
pub const HOG_DIMS: usize = (SIDE / CELL - 1) * (SIDE / CELL - 1) * 36;
/// The values of the [`box_descriptor`]: the whole box's HOG and colour.
pub const BOX_DIMS: usize = HOG_DIMS + 32;
/// The pictogram part of the descriptor: the HOG of the inner patch (the last values).
pub const PICTOGRAM: std::ops::Range<usize> = BOX_DIMS..DIMS;

/// The descriptor of the box `(x0, y0, x1, y1)` (exclusive ends) of `rgb` (see the module
/// docs): [`DIMS`] values.
pub fn descriptor(rgb: &Image<[u8; 3]>, bbox: (u32, u32, u32, u32)) -> Result<Vec<f64>> {
    let mut out = box_descriptor(rgb, bbox)?;
    push_pictogram(rgb, bbox, &mut out);
    Ok(out)
}

/// The first [`BOX_DIMS`] values of the [`descriptor`]: the whole box's HOG and colour.
pub fn box_descriptor(rgb: &Image<[u8; 3]>, bbox: (u32, u32, u32, u32)) -> Result<Vec<f64>> {
    let (w, h) = rgb.dimensions();
    let (x0, y0, x1, y1) = bbox;
    if x1 <= x0 || y1 <= y0 || x0 >= w || y0 >= h {
        return Err(Error::invalid(
            "bbox",
            format!("{bbox:?} is not a box of the {w}x{h} image"),
        ));
    }
    let (mx, my) = ((x1 - x0).div_ceil(8), (y1 - y0).div_ceil(8));
    let outer = (
        x0.saturating_sub(mx),
        y0.saturating_sub(my),
        (x1 + mx).min(w),
        (y1 + my).min(h),
    );
    let [r, g, b] = resample(rgb, outer, |p| p.map(f64::from));
    let grey: Vec<f64> = (0..SIDE * SIDE)
        .map(|i| grey_of(r[i], g[i], b[i]))
        .collect();
    let chroma = |c: &[f64]| -> Vec<f64> {
        (0..SIDE * SIDE)
            .map(|i| c[i] / (r[i] + g[i] + b[i]).max(1.0))
            .collect()
    };
    let (cr, cb) = (chroma(&r), chroma(&b));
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

/// Appends the [`PICTOGRAM`] values of a box that [`box_descriptor`] accepted.
fn push_pictogram(rgb: &Image<[u8; 3]>, bbox: (u32, u32, u32, u32), out: &mut Vec<f64>) {
    let (w, h) = rgb.dimensions();
    let (x0, y0, x1, y1) = (bbox.0, bbox.1, bbox.2.min(w), bbox.3.min(h));
    let (ix, iy) = (
        ((x1 - x0) as f64 * INNER_MARGIN) as u32,
        ((y1 - y0) as f64 * INNER_MARGIN) as u32,
    );
    let inner = (
        x0 + ix,
        y0 + iy,
        (x1 - ix).max(x0 + ix + 1),
        (y1 - iy).max(y0 + iy + 1),
    );
    let [inner_grey] = resample(rgb, inner, |p| {
        [grey_of(p[0] as f64, p[1] as f64, p[2] as f64)]
    });
    hog(&inner_grey, out);
}

/// The share of a box's side cut from each side for the inner (pictogram) patch. Chosen on
/// a two-fold split of the design half (`signs_fit --classify`, two stages, no warps):
/// 0.12, 0.2, 0.25, 0.3 gave 65.0, 68.6, 59.7, 56.8% top-1 of the proposals on signs.
pub const INNER_MARGIN: f64 = 0.2;

/// The source pixels and weights of each of the [`SIDE`] output pixels along an axis of
/// `n` source pixels: when reducing (`n >= SIDE`), the mean of the pixels whose centre falls
/// in the output pixel (at least one); when enlarging, linear interpolation at the output
/// pixel's centre (so a small sign is not made of blocks whose edges HOG would see).
fn axis_weights(n: usize) -> Vec<Vec<(usize, f64)>> {
    (0..SIDE)
        .map(|u| {
            if n >= SIDE {
                let a = u * n / SIDE;
                let b = ((u + 1) * n / SIDE).max(a + 1).min(n);
                let a = a.min(n - 1);
                let k = 1.0 / (b - a) as f64;
                (a..b).map(|i| (i, k)).collect()
            } else {
                let x =
                    ((u as f64 + 0.5) * n as f64 / SIDE as f64 - 0.5).clamp(0.0, (n - 1) as f64);
                let i = x.floor() as usize;
                let f = x - i as f64;
                if i + 1 < n && f > 0.0 {
                    vec![(i, 1.0 - f), (i + 1, f)]
                } else {
                    vec![(i, 1.0)]
                }
            }
        })
        .collect()
}

/// Grey from linear RGB weights (those of `cvtColor`'s BGR2GRAY), unrounded.
fn grey_of(r: f64, g: f64, b: f64) -> f64 {
    0.299 * r + 0.587 * g + 0.114 * b
}

/// The box `b` (exclusive ends, inside the image) of `rgb` resampled to [`SIDE`]² (see
/// [`axis_weights`]) in the `K` channels `px` makes of a pixel: a pass along the rows
/// straight from the image, then one down the columns.
fn resample<const K: usize>(
    rgb: &Image<[u8; 3]>,
    b: (u32, u32, u32, u32),
    px: impl Fn([u8; 3]) -> [f64; K],
) -> [Vec<f64>; K] {
    let (bw, bh) = ((b.2 - b.0) as usize, (b.3 - b.1) as usize);
    let (wx, wy) = (axis_weights(bw), axis_weights(bh));
    let mut rows = vec![[0f64; K]; bh * SIDE];
    for y in 0..bh {
        let row = &rgb.row(b.1 + y as u32)[b.0 as usize..b.2 as usize];
        for (u, ws) in wx.iter().enumerate() {
            let mut acc = [0f64; K];
            for &(i, k) in ws {
                let v = px(row[i]);
                for c in 0..K {
                    acc[c] += k * v[c];
                }
            }
            rows[y * SIDE + u] = acc;
        }
    }
    let mut out: [Vec<f64>; K] = std::array::from_fn(|_| vec![0f64; SIDE * SIDE]);
    for (v, ws) in wy.iter().enumerate() {
        for u in 0..SIDE {
            let mut acc = [0f64; K];
            for &(i, k) in ws {
                for c in 0..K {
                    acc[c] += k * rows[i * SIDE + u][c];
                }
            }
            for c in 0..K {
                out[c][v * SIDE + u] = acc[c];
            }
        }
    }
    out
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

/// A linear softmax classifier over standardised descriptor values.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearClassifier {
    /// The class ids, in the order of the weight rows.
    pub classes: Vec<u32>,
    /// The descriptor values it reads: `0..DIMS` (all) or [`PICTOGRAM`].
    pub features: std::ops::Range<usize>,
    /// The training mean of each feature read.
    pub mean: Vec<f64>,
    /// 1 / the training standard deviation of each feature read (1 where it is 0).
    pub scale: Vec<f64>,
    /// One row a class: a weight a feature read, then the bias.
    pub weights: Vec<Vec<f64>>,
    /// The second stage: a classifier of the sign classes alone on the [`PICTOGRAM`], which
    /// names the class of what this one calls a sign (see [`LinearClassifier::sign_class`]).
    pub pictogram: Option<Box<LinearClassifier>>,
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
    /// Trains on `(class id, descriptor)` samples (at least two classes) over all the
    /// descriptor's values: `epochs` passes of SGD in an order shuffled by `seed`, with
    /// [`TRAIN_LAMBDA`] and [`TRAIN_BALANCE`].
    pub fn train(samples: &[(u32, Vec<f64>)], epochs: usize, seed: u64) -> Result<Self> {
        Self::train_with(samples, epochs, seed, TRAIN_LAMBDA, TRAIN_BALANCE)
    }

    /// [`LinearClassifier::train`] with the L2 penalty `lambda` and the class balance
    /// `balance` (in 0..=1): a sample of a class of `n` among `N` samples and `K` classes
    /// weighs `(N / (K n))^balance` (then all scaled to a mean weight of 1), so 0 weighs
    /// every sample alike and 1 gives every class the same total weight.
    pub fn train_with(
        samples: &[(u32, Vec<f64>)],
        epochs: usize,
        seed: u64,
        lambda: f64,
        balance: f64,
    ) -> Result<Self> {
        Self::train_on(samples, 0..DIMS, epochs, seed, lambda, balance)
    }

    /// The two-stage classifier: the first stage trained on the [`BOX_DIMS`] values of all
    /// samples, each labelled with its [`verifier_group`] (a kind of sign, or
    /// [`BACKGROUND`]), then its [`LinearClassifier::pictogram`] stage on the [`PICTOGRAM`]
    /// values of the sign samples alone (those not of class [`BACKGROUND`]; at least two
    /// sign classes), labelled with their classes; both with the L2 penalty `lambda` and
    /// the class balance `balance` of [`LinearClassifier::train_with`]. The pictogram is
    /// then computed only for the boxes the first stage accepts
    /// ([`LinearClassifier::classify_box`]).
    pub fn train_two_stage(
        samples: &[(u32, Vec<f64>)],
        epochs: usize,
        seed: u64,
        lambda: f64,
        balance: f64,
    ) -> Result<Self> {
        let grouped: Vec<(u32, &[f64])> = samples
            .iter()
            .map(|s| (verifier_group(s.0), s.1.as_slice()))
            .collect();
        let signs: Vec<(u32, &[f64])> = samples
            .iter()
            .filter(|s| s.0 != BACKGROUND)
            .map(|s| (s.0, s.1.as_slice()))
            .collect();
        let mut c = Self::train_on(&grouped, 0..BOX_DIMS, epochs, seed, lambda, balance)?;
        c.pictogram = Some(Box::new(Self::train_on(
            &signs, PICTOGRAM, epochs, seed, lambda, balance,
        )?));
        Ok(c)
    }

    fn train_on<S: AsRef<[f64]>>(
        samples: &[(u32, S)],
        features: std::ops::Range<usize>,
        epochs: usize,
        seed: u64,
        lambda: f64,
        balance: f64,
    ) -> Result<Self> {
        let mut classes: Vec<u32> = samples.iter().map(|s| s.0).collect();
        classes.sort_unstable();
        classes.dedup();
        if classes.len() < 2 {
            return Err(Error::invalid("samples", "need at least two classes"));
        }
        if samples.iter().any(|s| s.1.as_ref().len() != DIMS) {
            return Err(Error::invalid(
                "samples",
                format!("descriptors must have {DIMS} values"),
            ));
        }
        if !lambda.is_finite() || lambda < 0.0 {
            return Err(Error::invalid("lambda", format!("{lambda} is not >= 0")));
        }
        if !(0.0..=1.0).contains(&balance) {
            return Err(Error::invalid(
                "balance",
                format!("{balance} is not within 0..=1"),
            ));
        }
        let d = features.len();
        let n = samples.len() as f64;
        let mut mean = vec![0f64; d];
        for s in samples {
            for (m, v) in mean.iter_mut().zip(&s.1.as_ref()[features.clone()]) {
                *m += v / n;
            }
        }
        let mut var = vec![0f64; d];
        for s in samples {
            for ((q, v), m) in var
                .iter_mut()
                .zip(&s.1.as_ref()[features.clone()])
                .zip(&mean)
            {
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
                let x = s.1.as_ref()[features.clone()]
                    .iter()
                    .zip(&mean)
                    .zip(&scale)
                    .map(|((v, m), c)| (v - m) * c)
                    .collect();
                (k, x)
            })
            .collect();
        let weights = vec![vec![0f64; d + 1]; classes.len()];
        let mut c = LinearClassifier {
            classes,
            features,
            mean,
            scale,
            weights,
            pictogram: None,
        };
        // Class weights (N / (K n))^balance, scaled to a mean of 1 a sample.
        let mut count = vec![0usize; c.classes.len()];
        for (k, _) in &xs {
            count[*k] += 1;
        }
        let raw: Vec<f64> = count
            .iter()
            .map(|&n| (xs.len() as f64 / (count.len() * n) as f64).powf(balance))
            .collect();
        let mean_weight = count
            .iter()
            .zip(&raw)
            .map(|(&n, w)| n as f64 * w)
            .sum::<f64>()
            / xs.len() as f64;
        let class_weight: Vec<f64> = raw.iter().map(|w| w / mean_weight).collect();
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
                    let g = (p[j] - (j == *k) as u8 as f64) * class_weight[*k];
                    for (wv, xv) in row[..d].iter_mut().zip(x) {
                        *wv -= lr * (g * xv + lambda * *wv);
                    }
                    row[d] -= lr * g;
                }
            }
        }
        Ok(c)
    }

    fn probabilities_std(&self, x: &[f64]) -> Vec<f64> {
        let d = x.len();
        let z: Vec<f64> = self
            .weights
            .iter()
            .map(|row| row[d] + dot(&row[..d], x))
            .collect();
        let m = z.iter().copied().fold(f64::MIN, f64::max);
        let e: Vec<f64> = z.iter().map(|v| (v - m).exp()).collect();
        let s: f64 = e.iter().sum();
        e.into_iter().map(|v| v / s).collect()
    }

    /// The class probabilities of a descriptor (all [`DIMS`] values; this stage reads its
    /// [`LinearClassifier::features`]), in the order of [`LinearClassifier::classes`].
    pub fn probabilities(&self, f: &[f64]) -> Vec<f64> {
        let x: Vec<f64> = f[self.features.clone()]
            .iter()
            .zip(&self.mean)
            .zip(&self.scale)
            .map(|((v, m), c)| (v - m) * c)
            .collect();
        self.probabilities_std(&x)
    }

    /// The most probable class and its probability (ties: the smaller id), of this stage.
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

    /// The probability that the descriptor is a sign at all (`1 - P(BACKGROUND)`) and its
    /// most probable sign class (not [`BACKGROUND`]; ties: the smaller id): the
    /// [`LinearClassifier::pictogram`] stage's class when there is one, else this stage's.
    /// `None` when the classifier knows no sign class.
    pub fn sign_class(&self, f: &[f64]) -> Option<(u32, f64)> {
        let c = self.first_stage_above(f, f64::NEG_INFINITY)?;
        Some(self.pictogram.as_ref().map_or(c, |s| (s.predict(f).0, c.1)))
    }

    /// This stage's most probable sign class and the sign probability, where that
    /// reaches `least`.
    fn first_stage_above(&self, f: &[f64], least: f64) -> Option<(u32, f64)> {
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
        let best = best?;
        (1.0 - background >= least).then_some((self.classes[best], 1.0 - background))
    }

    /// [`LinearClassifier::sign_class`] of the box `bbox` of `rgb` where the sign
    /// probability reaches `least`, else `None`; the [`PICTOGRAM`] values are computed only
    /// when the first stage reads them or accepts the box.
    pub fn classify_box(
        &self,
        rgb: &Image<[u8; 3]>,
        bbox: (u32, u32, u32, u32),
        least: f64,
    ) -> Result<Option<(u32, f64)>> {
        let mut f = box_descriptor(rgb, bbox)?;
        if self.features.end > BOX_DIMS {
            push_pictogram(rgb, bbox, &mut f);
        }
        let Some(c) = self.first_stage_above(&f, least) else {
            return Ok(None);
        };
        let Some(s) = &self.pictogram else {
            return Ok(Some(c));
        };
        if f.len() < DIMS {
            push_pictogram(rgb, bbox, &mut f);
        }
        Ok(Some((s.predict(&f).0, c.1)))
    }

    /// The classifier as text: a header line (the format, [`DIMS`] and the features read),
    /// the classes, the means, the scales, one line of weights a class, then the
    /// pictogram stage the same way (Rust's shortest round-trip floats: reading it back
    /// gives the same classifier bit for bit).
    pub fn to_text(&self) -> String {
        let line = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x:?}"))
                .collect::<Vec<_>>()
                .join(" ")
        };
        let mut s = format!(
            "vehicle-vision sign classifier v2 {DIMS} {} {}\n",
            self.features.start, self.features.end
        );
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
        if let Some(p) = &self.pictogram {
            s.push_str(&p.to_text());
        }
        s
    }

    /// Reads [`LinearClassifier::to_text`]'s format.
    pub fn from_text(text: &str) -> Result<Self> {
        let mut lines = text.lines();
        let c = Self::read(&mut lines)?;
        let mut c = c.ok_or_else(|| Error::Io("sign classifier: empty".into()))?;
        if let Some(p) = Self::read(&mut lines)? {
            c.pictogram = Some(Box::new(p));
        }
        if lines.any(|l| !l.trim().is_empty()) {
            return Err(Error::Io(
                "sign classifier: lines after the last stage".into(),
            ));
        }
        Ok(c)
    }

    /// One stage of the text format, or `None` at the end of the text.
    fn read<'a>(lines: &mut impl Iterator<Item = &'a str>) -> Result<Option<Self>> {
        let bad = |why: &str| Error::Io(format!("sign classifier: {why}"));
        let Some(head) = lines.next() else {
            return Ok(None);
        };
        let prefix = format!("vehicle-vision sign classifier v2 {DIMS} ");
        let range: Vec<usize> = head
            .strip_prefix(&prefix)
            .ok_or_else(|| bad("not a v2 classifier of this descriptor"))?
            .split_whitespace()
            .map(|x| x.parse::<usize>().map_err(|_| bad("not a feature range")))
            .collect::<Result<_>>()?;
        let features = match range[..] {
            [a, b] if a < b && b <= DIMS => a..b,
            _ => return Err(bad("not a feature range")),
        };
        let d = features.len();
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
        let mean = nums(lines.next(), d)?;
        let scale = nums(lines.next(), d)?;
        let weights = (0..classes.len())
            .map(|_| nums(lines.next(), d + 1))
            .collect::<Result<Vec<_>>>()?;
        Ok(Some(LinearClassifier {
            classes,
            features,
            mean,
            scale,
            weights,
            pictogram: None,
        }))
    }
}

/// The L2 penalty of [`LinearClassifier::train`]. Checked again with the two-round database
/// (`signs_fit --classify`, the design half's two folds): 0.001, 0.003, 0.01 and 0.03 gave
/// 57.4, 60.2, 60.8 and 56.2% top-1 of the 324 proposals on signs.
pub const TRAIN_LAMBDA: f64 = 1e-2;

/// The class balance of [`LinearClassifier::train`] (see
/// [`LinearClassifier::train_with`]): 0.5, the square root of the inverse class
/// frequency. The mined non-signs outnumber the crops of a rare sign by about 500 to 1
/// (9,000 against 12 x 15 yield samples), and unweighted the verifier learnt to reject the
/// rare kinds: on the design half's two folds (each verifier trained on one, run on the
/// other; 60 mined non-signs a frame) 0.5 with [`verifier_group`] gave 75.7% of the red
/// signs at 0.19 false detections a frame (sign probability 0.6) and 75.2% at 0.16 (0.7),
/// against 74.8% at 0.19 (0.5) and 71.3% at 0.09 (0.7) unweighted with every class in the
/// first stage; grouping alone gave 75.2% at 0.17 (0.6), weighting alone 74.8% at 0.18
/// (0.7).
pub const TRAIN_BALANCE: f64 = 0.5;

/// The first stage's label of a sign class (GTSRB ids): the kind of sign, so that the
/// verifier tells signs from clutter by kind and a class with few crops borrows from the
/// others of its kind. GTSDB's categories ([`Category`](super::eval::Category)) give the
/// kinds: prohibitory is 0, danger 11, mandatory 33; of "other", the grey end-of signs (6,
/// 32, 41, 42) are 6, and yield (13), priority road (12), stop (14), no entry (17),
/// [`BACKGROUND`] and any other id stay themselves. The [`LinearClassifier::pictogram`]
/// stage names the class.
pub fn verifier_group(class_id: u32) -> u32 {
    use super::eval::Category;
    match (Category::of(class_id), class_id) {
        (Category::Prohibitory, _) => 0,
        (Category::Danger, _) => 11,
        (Category::Mandatory, _) => 33,
        (Category::Other, 6 | 32 | 41 | 42) => 6,
        (Category::Other, c) => c,
    }
}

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

/// A box `(x0, y0, x1, y1)`, exclusive ends, px.
pub type Rect = (u32, u32, u32, u32);

/// A photometric and geometric variant of a labelled crop: the crop warped by a rotation of
/// up to ±`10°`, a shear of up to ±0.12 and scales of 0.9–1.1 per axis about the box's
/// centre (bilinear, the border replicated), then a gamma of 0.6–1.6 and a contrast of
/// 0.55–1.0 about the mean. Returns the image and the box; `rng` fixes the variant. An
/// error when `roi` is not a box inside the image.
pub fn warped(
    image: &Image<[u8; 3]>,
    roi: (u32, u32, u32, u32),
    rng: &mut rand_pcg::Pcg64,
) -> Result<(Image<[u8; 3]>, Rect)> {
    use rand::Rng;
    let (w, h) = image.dimensions();
    if roi.2 <= roi.0 || roi.3 <= roi.1 || roi.2 > w || roi.3 > h {
        return Err(Error::invalid(
            "roi",
            format!("{roi:?} is not a box of the {w}x{h} image"),
        ));
    }
    let a = rng.random_range(-10.0f64..10.0).to_radians();
    let sh = rng.random_range(-0.12..0.12);
    let (sx, sy) = (rng.random_range(0.9..1.1), rng.random_range(0.9..1.1));
    let gamma = rng.random_range(0.6f64..1.6);
    let contrast = rng.random_range(0.55..1.0);
    // Forward map M = R · Sh · S about the centre; the inverse samples the source.
    let (c, s) = (a.cos(), a.sin());
    let m = [[c * sx, (c * sh - s) * sy], [s * sx, (s * sh + c) * sy]];
    let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    let inv = [
        [m[1][1] / det, -m[0][1] / det],
        [-m[1][0] / det, m[0][0] / det],
    ];
    let (cx, cy) = ((roi.0 + roi.2) as f64 / 2.0, (roi.1 + roi.3) as f64 / 2.0);
    let lut: Vec<f64> = (0..256)
        .map(|v| 255.0 * (v as f64 / 255.0).powf(gamma))
        .collect();
    let at = |x: i64, y: i64| {
        image
            .get(
                x.clamp(0, w as i64 - 1) as u32,
                y.clamp(0, h as i64 - 1) as u32,
            )
            .unwrap()
    };
    let mut mean = 0.0;
    let mut px = Vec::with_capacity((w * h) as usize);
    for y in 0..h {
        for x in 0..w {
            let (dx, dy) = (x as f64 + 0.5 - cx, y as f64 + 0.5 - cy);
            let u = inv[0][0] * dx + inv[0][1] * dy + cx - 0.5;
            let v = inv[1][0] * dx + inv[1][1] * dy + cy - 0.5;
            let (x0, y0) = (u.floor(), v.floor());
            let (fx, fy) = (u - x0, v - y0);
            let (x0, y0) = (x0 as i64, y0 as i64);
            let mut p = [0f64; 3];
            for (ox, oy, k) in [
                (0, 0, (1.0 - fx) * (1.0 - fy)),
                (1, 0, fx * (1.0 - fy)),
                (0, 1, (1.0 - fx) * fy),
                (1, 1, fx * fy),
            ] {
                let q = at(x0 + ox, y0 + oy);
                for ch in 0..3 {
                    p[ch] += k * lut[q[ch] as usize];
                }
            }
            mean += (p[0] + p[1] + p[2]) / 3.0;
            px.push(p);
        }
    }
    mean /= px.len().max(1) as f64;
    let px: Vec<[u8; 3]> = px
        .into_iter()
        .map(|p| p.map(|v| (mean + contrast * (v - mean)).round().clamp(0.0, 255.0) as u8))
        .collect();
    // The box: the warped corners' extent, clamped.
    let (hw, hh) = ((roi.2 - roi.0) as f64 / 2.0, (roi.3 - roi.1) as f64 / 2.0);
    let (mut ex, mut ey) = (0f64, 0f64);
    for (qx, qy) in [(hw, hh), (hw, -hh)] {
        ex = ex.max((m[0][0] * qx + m[0][1] * qy).abs());
        ey = ey.max((m[1][0] * qx + m[1][1] * qy).abs());
    }
    // A round sign's box grows less under rotation than its corners say: take the mean of
    // the corners' extent and the scaled box.
    let (ex, ey) = ((ex + hw * sx) / 2.0, (ey + hh * sy) / 2.0);
    let cl = |v: f64, n: u32| v.round().clamp(0.0, n as f64) as u32;
    let (bx0, by0) = (cl(cx - ex, w - 1), cl(cy - ey, h - 1));
    let b = (
        bx0,
        by0,
        cl(cx + ex, w).max(bx0 + 1),
        cl(cy + ey, h).max(by0 + 1),
    );
    Ok((Image::from_vec(w, h, px)?, b))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `n` samples of `class`: value `centre` plus an even spread of ±1 in the first
    /// coordinate of both stages' features, zero elsewhere.
    fn cloud(class: u32, centre: f64, n: usize) -> Vec<(u32, Vec<f64>)> {
        (0..n)
            .map(|i| {
                let mut f = vec![0.0; DIMS];
                let v = centre + 2.0 * (i as f64 + 0.5) / n as f64 - 1.0;
                f[0] = v;
                f[PICTOGRAM.start] = v;
                (class, f)
            })
            .collect()
    }

    #[test]
    fn kinds_of_sign_share_a_verifier_label() {
        for c in [0, 2, 5, 7, 10, 15, 16] {
            assert_eq!(verifier_group(c), 0, "{c}");
        }
        for c in [11, 18, 25, 31] {
            assert_eq!(verifier_group(c), 11, "{c}");
        }
        for c in [12, 13, 14, 17, BACKGROUND, 99] {
            assert_eq!(verifier_group(c), c, "{c}");
        }
        assert_eq!(verifier_group(33), 33);
        assert_eq!(verifier_group(40), 33);
        assert_eq!(verifier_group(42), 6);
        // The first stage learns the kinds, the pictogram stage the classes.
        let mut s = cloud(1, -2.0, 6);
        s.extend(cloud(2, -2.0, 6));
        s.extend(cloud(13, 0.0, 6));
        s.extend(cloud(BACKGROUND, 2.0, 6));
        let c = LinearClassifier::train_two_stage(&s, 2, 1, TRAIN_LAMBDA, 0.5).unwrap();
        assert_eq!(c.classes, vec![0, 13, BACKGROUND]);
        assert_eq!(c.pictogram.unwrap().classes, vec![1, 2, 13]);
    }

    #[test]
    fn balance_lifts_a_rare_class_and_is_checked() {
        // 400 samples of a common class centred at 0, 8 of a rare one at 1.5: the clouds
        // overlap over [0.5, 1], where unweighted the common class wins.
        let mut s = cloud(1, 0.0, 400);
        s.extend(cloud(2, 1.5, 8));
        let rare_found = |balance: f64| {
            let c = LinearClassifier::train_with(&s, 5, 1, TRAIN_LAMBDA, balance).unwrap();
            s.iter()
                .filter(|x| x.0 == 2 && c.predict(&x.1).0 == 2)
                .count()
        };
        let (none, full) = (rare_found(0.0), rare_found(1.0));
        assert!(full > none, "balance 1 finds {full} of 8, balance 0 {none}");
        for bad in [f64::NAN, -0.1, 1.5] {
            let e = LinearClassifier::train_with(&s, 1, 1, TRAIN_LAMBDA, bad)
                .unwrap_err()
                .to_string();
            assert!(e.contains("balance"), "{e}");
        }
    }
}
