//! The baseline pedestrian detector: OpenCV's `HOGDescriptor` people detector as a user
//! calls it in an afternoon (`hog.setSVMDetector(getDefaultPeopleDetector());
//! hog.detectMultiScale(img)` with the defaults, then the shrink of OpenCV's `peopledetect`
//! sample), reimplemented on the host.
//!
//! - Descriptor (Dalal and Triggs 2005, OpenCV's defaults): 64x128 window, 16x16 blocks at an
//!   8 px stride, 8x8 cells, 9 unsigned orientation bins; square-root gamma, centred
//!   differences (reflect-101 at the image border), the colour channel of largest gradient;
//!   votes split between the two nearest bins and bilinearly between cells, weighted by a
//!   Gaussian of sigma 4 px over the block; L2-Hys block normalisation (clip 0.2). The order
//!   of the 3780 values is OpenCV's (blocks column by column, cells likewise), so the
//!   published linear SVM applies: the INRIA person weights and bias as OpenCV ships them
//!   (`people_svm.txt`, data, BSD-3-Clause). `tests/pipeline_pedestrians.rs` checks the
//!   descriptor against OpenCV 4.10's on a real window.
//! - Search: an image pyramid of scale 1.05 (at most 64 levels, bilinear resize), windows at an
//!   8 px stride, kept where the SVM score is >= 0; then OpenCV's `groupRectangles`
//!   (similarity 0.2, more than 2 members a group, nested groups dropped).
//! - Box: the window shrunk as OpenCV's sample does (10% off each side, 7% off the top, 80%
//!   of the height), since the window has a margin around the person.
//!
//! It sees people of 100 px or more (the window's person is 96 px tall); smaller ones need an
//! upsampled image, which the defaults do not do.

use crate::{Error, Result, RgbImage};

/// Most [`HogParams::padding`], px.
pub const MAX_PADDING: usize = 128;
/// Window width, px.
pub const WIN_W: usize = 64;
/// Window height, px.
pub const WIN_H: usize = 128;
const BINS: usize = 9;
const BLOCK_LEN: usize = 4 * BINS;
const BX: usize = (WIN_W - 16) / 8 + 1; // 7 blocks across a window
const BY: usize = (WIN_H - 16) / 8 + 1; // 15 down
/// Length of a window's descriptor.
pub const DESCRIPTOR_LEN: usize = BX * BY * BLOCK_LEN;

/// The INRIA person SVM (OpenCV's `getDefaultPeopleDetector`): 3780 weights, then the bias.
pub fn people_svm() -> &'static [f32] {
    static SVM: std::sync::OnceLock<Vec<f32>> = std::sync::OnceLock::new();
    SVM.get_or_init(|| {
        include_str!("people_svm.txt")
            .lines()
            .filter(|l| !l.starts_with('#'))
            .flat_map(|l| l.split_whitespace())
            .map(|t| t.parse::<f32>().expect("people_svm.txt holds numbers"))
            .collect()
    })
}

/// Parameters of the baseline (OpenCV's `detectMultiScale` defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HogParams {
    /// Pyramid scale step (> 1).
    pub scale: f64,
    /// Most pyramid levels.
    pub levels: usize,
    /// SVM score a window needs.
    pub hit_threshold: f32,
    /// A group needs more members than this.
    pub group_threshold: usize,
    /// Window stride, px (a multiple of 8).
    pub stride: usize,
    /// Border added around each pyramid level, px (reflect-101, as OpenCV's `padding`; 0 is
    /// `detectMultiScale`'s default): windows may then reach past the image's edges, so a
    /// person filling the image height, whose window's margin does not fit, can be found.
    pub padding: usize,
}

impl HogParams {
    /// Checks every field: a scale above 1, a stride that is a multiple of 8, a border of at
    /// most [`MAX_PADDING`], a finite threshold.
    pub fn validate(&self) -> Result<()> {
        match self.problem() {
            Some(m) => Err(Error::invalid("p", m)),
            None => Ok(()),
        }
    }

    /// What is wrong with the fields, if anything.
    pub(crate) fn problem(&self) -> Option<String> {
        if !(self.scale > 1.0 && self.scale.is_finite()) {
            Some(format!("scale {} must be > 1", self.scale))
        } else if self.stride == 0 || !self.stride.is_multiple_of(8) {
            Some(format!("stride {} must be a multiple of 8", self.stride))
        } else if self.padding > MAX_PADDING {
            Some(format!(
                "padding {} px is more than {MAX_PADDING}",
                self.padding
            ))
        } else if !self.hit_threshold.is_finite() {
            Some("hit_threshold must be finite".into())
        } else {
            None
        }
    }
}

impl Default for HogParams {
    fn default() -> Self {
        HogParams {
            scale: 1.05,
            levels: 64,
            hit_threshold: 0.0,
            group_threshold: 2,
            stride: 8,
            padding: 0,
        }
    }
}

/// Per-pixel gradient votes: the two bins and their weighted magnitudes.
struct Gradients {
    w: usize,
    bins: Vec<[u8; 2]>,
    mags: Vec<[f32; 2]>,
}

fn reflect101(i: isize, n: usize) -> usize {
    crate::Border::Reflect101.index(i as i64, n)
}

fn gradients(img: &[[f32; 3]], w: usize, h: usize) -> Gradients {
    let mut bins = vec![[0u8; 2]; w * h];
    let mut mags = vec![[0f32; 2]; w * h];
    let scale = BINS as f32 / std::f32::consts::PI;
    for y in 0..h {
        let (ym, yp) = (reflect101(y as isize - 1, h), reflect101(y as isize + 1, h));
        for x in 0..w {
            let (xm, xp) = (reflect101(x as isize - 1, w), reflect101(x as isize + 1, w));
            let (mut bdx, mut bdy, mut best) = (0f32, 0f32, -1f32);
            let (r, l, d, u) = (
                img[y * w + xp],
                img[y * w + xm],
                img[yp * w + x],
                img[ym * w + x],
            );
            for c in 0..3 {
                let dx = r[c] - l[c];
                let dy = d[c] - u[c];
                let m = dx * dx + dy * dy;
                if m > best {
                    (bdx, bdy, best) = (dx, dy, m);
                }
            }
            let mag = best.sqrt();
            let mut ang = bdy.atan2(bdx);
            if ang < 0.0 {
                ang += 2.0 * std::f32::consts::PI;
            }
            let a = ang * scale - 0.5;
            let hidx = a.floor();
            let frac = a - hidx;
            let b0 = (hidx as i32).rem_euclid(BINS as i32) as u8;
            let b1 = (b0 + 1) % BINS as u8;
            bins[y * w + x] = [b0, b1];
            mags[y * w + x] = [mag * (1.0 - frac), mag * frac];
        }
    }
    Gradients { w, bins, mags }
}

/// The per-pixel weights of a block: Gaussian times the four cells' bilinear weights, as
/// `(cell offset, weight)` lists, pixel by pixel (row-major over the 16x16 block).
fn block_weights() -> &'static Vec<Vec<(usize, f32)>> {
    static W: std::sync::OnceLock<Vec<Vec<(usize, f32)>>> = std::sync::OnceLock::new();
    W.get_or_init(|| {
        let sigma = 4.0f32;
        let s = 1.0 / (sigma * sigma * 2.0);
        let mut out = Vec::with_capacity(256);
        for i in 0..16 {
            for j in 0..16 {
                let (di, dj) = (i as f32 - 8.0, j as f32 - 8.0);
                let g = (-(di * di + dj * dj) * s).exp();
                let (cx, cy) = ((j as f32 + 0.5) / 8.0 - 0.5, (i as f32 + 0.5) / 8.0 - 0.5);
                let (x0, y0) = (cx.floor() as i32, cy.floor() as i32);
                let (fx, fy) = (cx - x0 as f32, cy - y0 as f32);
                let mut list = Vec::new();
                for (ix, wx) in [(x0, 1.0 - fx), (x0 + 1, fx)] {
                    for (iy, wy) in [(y0, 1.0 - fy), (y0 + 1, fy)] {
                        if (0..2).contains(&ix) && (0..2).contains(&iy) {
                            list.push(((ix as usize * 2 + iy as usize) * BINS, g * wx * wy));
                        }
                    }
                }
                out.push(list);
            }
        }
        out
    })
}

/// The normalised histogram of the 16x16 block with top-left `(x0, y0)`.
fn block(g: &Gradients, x0: usize, y0: usize) -> [f32; BLOCK_LEN] {
    let mut hist = [0f32; BLOCK_LEN];
    let weights = block_weights();
    for i in 0..16 {
        for j in 0..16 {
            let p = (y0 + i) * g.w + x0 + j;
            let (b, m) = (g.bins[p], g.mags[p]);
            for &(ofs, wt) in &weights[i * 16 + j] {
                hist[ofs + b[0] as usize] += m[0] * wt;
                hist[ofs + b[1] as usize] += m[1] * wt;
            }
        }
    }
    let sum: f32 = hist.iter().map(|v| v * v).sum();
    let scale = 1.0 / (sum.sqrt() + BLOCK_LEN as f32 * 0.1);
    let mut sum2 = 0f32;
    for v in hist.iter_mut() {
        *v = (*v * scale).min(0.2);
        sum2 += *v * *v;
    }
    let scale = 1.0 / (sum2.sqrt() + 1e-3);
    for v in hist.iter_mut() {
        *v *= scale;
    }
    hist
}

fn linear(img: &RgbImage) -> Vec<[f32; 3]> {
    img.as_slice().iter().map(|p| p.map(|v| v as f32)).collect()
}

fn gamma(mut img: Vec<[f32; 3]>) -> Vec<[f32; 3]> {
    for p in img.iter_mut() {
        *p = p.map(f32::sqrt);
    }
    img
}

/// The 3780-value descriptor of a 64x128 image, as OpenCV's `HOGDescriptor::compute` gives
/// it (an error names an image of another size).
pub fn descriptor(win: &RgbImage) -> Result<Vec<f32>> {
    if win.dimensions() != (WIN_W as u32, WIN_H as u32) {
        return Err(Error::invalid("win", "must be 64x128"));
    }
    let g = gradients(&gamma(linear(win)), WIN_W, WIN_H);
    let mut out = Vec::with_capacity(DESCRIPTOR_LEN);
    for bx in 0..BX {
        for by in 0..BY {
            out.extend_from_slice(&block(&g, bx * 8, by * 8));
        }
    }
    Ok(out)
}

/// Bilinear resize to `(w, h)` (pixel centres aligned, as OpenCV's `INTER_LINEAR`).
fn resize(src: &[[f32; 3]], sw: usize, sh: usize, w: usize, h: usize) -> Vec<[f32; 3]> {
    let (fx, fy) = (sw as f32 / w as f32, sh as f32 / h as f32);
    let mut out = vec![[0f32; 3]; w * h];
    for y in 0..h {
        let sy = ((y as f32 + 0.5) * fy - 0.5).max(0.0);
        let y0 = (sy as usize).min(sh - 1);
        let y1 = (y0 + 1).min(sh - 1);
        let ay = sy - y0 as f32;
        for x in 0..w {
            let sx = ((x as f32 + 0.5) * fx - 0.5).max(0.0);
            let x0 = (sx as usize).min(sw - 1);
            let x1 = (x0 + 1).min(sw - 1);
            let ax = sx - x0 as f32;
            let (a, b, c, d) = (
                src[y0 * sw + x0],
                src[y0 * sw + x1],
                src[y1 * sw + x0],
                src[y1 * sw + x1],
            );
            for k in 0..3 {
                let top = a[k] + (b[k] - a[k]) * ax;
                let bot = c[k] + (d[k] - c[k]) * ax;
                out[y * w + x][k] = top + (bot - top) * ay;
            }
        }
    }
    out
}

/// A raw window hit: `(x, y, w, h)` in the image, px, and its score.
type Hit = ([f64; 4], f32);

fn level_hits(rgb: &[[f32; 3]], sw: usize, sh: usize, s: f64, p: &HogParams) -> Vec<Hit> {
    let (w, h) = (
        (sw as f64 / s).round() as usize,
        (sh as f64 / s).round() as usize,
    );
    if w + 2 * p.padding < WIN_W || h + 2 * p.padding < WIN_H || w < 2 || h < 2 {
        return Vec::new();
    }
    // Resize, then the square-root gamma of the resized values (as OpenCV does).
    let img = gamma(if (w, h) == (sw, sh) {
        rgb.to_vec()
    } else {
        resize(rgb, sw, sh, w, h)
    });
    let pad = p.padding;
    let (img, w, h) = if pad == 0 {
        (img, w, h)
    } else {
        let (pw, ph) = (w + 2 * pad, h + 2 * pad);
        let mut out = Vec::with_capacity(pw * ph);
        for y in 0..ph {
            let sy = reflect101(y as isize - pad as isize, h);
            out.extend((0..pw).map(|x| img[sy * w + reflect101(x as isize - pad as isize, w)]));
        }
        (out, pw, ph)
    };
    let g = gradients(&img, w, h);
    let (nbx, nby) = ((w - 16) / 8 + 1, (h - 16) / 8 + 1);
    let blocks: Vec<[f32; BLOCK_LEN]> = (0..nbx * nby)
        .map(|k| block(&g, (k % nbx) * 8, (k / nbx) * 8))
        .collect();
    let svm = people_svm();
    let bias = svm[DESCRIPTOR_LEN];
    let step = p.stride / 8;
    let mut hits = Vec::new();
    let mut wy = 0;
    while wy + BY <= nby {
        let mut wx = 0;
        while wx + BX <= nbx {
            let mut score = bias;
            for bx in 0..BX {
                for by in 0..BY {
                    let b = &blocks[(wy + by) * nbx + wx + bx];
                    let wt = &svm[(bx * BY + by) * BLOCK_LEN..][..BLOCK_LEN];
                    score += b.iter().zip(wt).map(|(a, b)| a * b).sum::<f32>();
                }
            }
            if score >= p.hit_threshold {
                let (x, y) = (
                    (wx * 8) as f64 * s - pad as f64 * s,
                    (wy * 8) as f64 * s - pad as f64 * s,
                );
                hits.push(([x, y, WIN_W as f64 * s, WIN_H as f64 * s], score));
            }
            wx += step;
        }
        wy += step;
    }
    hits
}

/// OpenCV's `groupRectangles`: groups of similar rectangles (`eps`) with more than
/// `threshold` members, averaged, without those nested in a larger group.
pub fn group_rectangles(rects: &[[i32; 4]], threshold: usize, eps: f64) -> Vec<[i32; 4]> {
    let scores = vec![0.0; rects.len()];
    group_scored(rects, &scores, threshold, eps)
        .into_iter()
        .map(|(r, _)| r)
        .collect()
}

/// [`group_rectangles`] with each group's best member score (`scores[i]` is `rects[i]`'s).
fn group_scored(
    rects: &[[i32; 4]],
    scores: &[f32],
    threshold: usize,
    eps: f64,
) -> Vec<([i32; 4], f32)> {
    let n = rects.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    let similar = |a: &[i32; 4], b: &[i32; 4]| {
        let d = eps * (a[2].min(b[2]) + a[3].min(b[3])) as f64 * 0.5;
        (a[0] - b[0]).abs() as f64 <= d
            && (a[1] - b[1]).abs() as f64 <= d
            && (a[0] + a[2] - b[0] - b[2]).abs() as f64 <= d
            && (a[1] + a[3] - b[1] - b[3]).abs() as f64 <= d
    };
    for i in 0..n {
        for j in i + 1..n {
            if similar(&rects[i], &rects[j]) {
                let (a, b) = (find(&mut parent, i), find(&mut parent, j));
                parent[a.max(b)] = a.min(b);
            }
        }
    }
    // root, sums, count, best score
    let mut classes: Vec<(usize, [i64; 4], usize, f32)> = Vec::new();
    for (i, rect) in rects.iter().enumerate() {
        let r = find(&mut parent, i);
        let k = match classes.iter().position(|c| c.0 == r) {
            Some(k) => k,
            None => {
                classes.push((r, [0; 4], 0, f32::MIN));
                classes.len() - 1
            }
        };
        for (sum, v) in classes[k].1.iter_mut().zip(rect) {
            *sum += *v as i64;
        }
        classes[k].2 += 1;
        classes[k].3 = classes[k].3.max(scores[i]);
    }
    let avg: Vec<([i32; 4], usize)> = classes
        .iter()
        .map(|(_, s, c, _)| (s.map(|v| (v as f64 / *c as f64).round() as i32), *c))
        .collect();
    let mut out = Vec::new();
    for (i, &(r1, n1)) in avg.iter().enumerate() {
        if n1 <= threshold {
            continue;
        }
        let nested = avg.iter().enumerate().any(|(j, &(r2, n2))| {
            if j == i || n2 <= threshold {
                return false;
            }
            let (dx, dy) = (
                (r2[2] as f64 * eps).round() as i32,
                (r2[3] as f64 * eps).round() as i32,
            );
            r1[0] >= r2[0] - dx
                && r1[1] >= r2[1] - dy
                && r1[0] + r1[2] <= r2[0] + r2[2] + dx
                && r1[1] + r1[3] <= r2[1] + r2[3] + dy
                && (n2 > n1.max(3) || n1 < 3)
        });
        if !nested {
            out.push((r1, classes[i].3));
        }
    }
    out
}

/// A box `(x1, y1, x2, y2)`, inclusive pixels.
pub type PixelBox = (i32, i32, i32, i32);

/// People in an RGB image: boxes `(x1, y1, x2, y2)` (inclusive pixels), largest group
/// first.
pub fn detect(img: &RgbImage, p: &HogParams) -> Result<Vec<PixelBox>> {
    Ok(detect_scored(img, p)?.into_iter().map(|(b, _)| b).collect())
}

/// [`detect`] with each box's SVM score (the best window of its group; 0 is the SVM's
/// boundary).
pub fn detect_scored(img: &RgbImage, p: &HogParams) -> Result<Vec<(PixelBox, f32)>> {
    p.validate()?;
    let (sw, sh) = (img.width() as usize, img.height() as usize);
    let rgb = linear(img);
    let mut scales = Vec::new();
    let mut s = 1.0f64;
    let pad = 2.0 * p.padding as f64;
    while scales.len() < p.levels
        && sw as f64 / s + pad >= WIN_W as f64
        && sh as f64 / s + pad >= WIN_H as f64
    {
        scales.push(s);
        s *= p.scale;
    }
    let hits: Vec<Hit> =
        vehicle_vision_cpu::par::map_items(&scales, 1, |&s| level_hits(&rgb, sw, sh, s, p))
            .into_iter()
            .flatten()
            .collect();
    let rects: Vec<[i32; 4]> = hits
        .iter()
        .map(|(r, _)| r.map(|v| v.round() as i32))
        .collect();
    let scores: Vec<f32> = hits.iter().map(|h| h.1).collect();
    let mut grouped = group_scored(&rects, &scores, p.group_threshold, 0.2);
    grouped.sort_by_key(|(r, _)| std::cmp::Reverse(r[2] * r[3]));
    Ok(grouped
        .into_iter()
        .map(|(r, score)| {
            let (x, y) = (
                r[0] + (r[2] as f64 * 0.1).round() as i32,
                r[1] + (r[3] as f64 * 0.07).round() as i32,
            );
            let (w, h) = (
                (r[2] as f64 * 0.8).round() as i32,
                (r[3] as f64 * 0.8).round() as i32,
            );
            (
                (
                    x.max(0),
                    y.max(0),
                    (x + w - 1).min(sw as i32 - 1),
                    (y + h - 1).min(sh as i32 - 1),
                ),
                score,
            )
        })
        .collect())
}
