//! Two-view geometry on the host, shared by both sides: the fundamental matrix (normalised
//! 8-point and 7-point, RANSAC with the adaptive iteration count, seeded and deterministic)
//! and Hartley's uncalibrated rectification as OpenCV's `stereoRectifyUncalibrated`
//! computes it. The MAV pipeline's motion-stereo branch runs corners, flow, [`ransac`] and
//! [`rectify_uncalibrated`], then remaps both frames with the remap family's perspective
//! maps and runs StereoBM.
//!
//! Conventions: a match is a point `a` of the first image and `b` of the second, pixels;
//! `F` satisfies `b^T F a = 0` (OpenCV's `findFundamentalMat(points1 = a, points2 = b)`),
//! normalised to unit Frobenius norm with a non-negative last element. The error of a match
//! under `F` is OpenCV's: the larger of the two squared distances, px^2, from a point to the
//! epipolar line of its partner; a match is an inlier when it is at most `threshold^2`.
//!
//! Defaults are OpenCV's (`FM_RANSAC`: 3 px, confidence 0.99, at most 1000 iterations);
//! the paper gives none. Three documented choices: models are ranked by MSAC's score (the
//! sum of the errors clipped at the threshold) rather than by the inlier count, which
//! prefers the more accurate of two models with equal support; the best model is refitted
//! on its inliers by the normalised 8-point algorithm weighted by each match's Sampson
//! denominator and Huber's weight (five rounds of reweighting) while that lowers the score
//! (3 refits at most), then three times on the matches within three robust standard
//! deviations of the inliers' errors, which drops outliers that happen to lie within the
//! threshold (kept if it lowers the score at that tighter threshold); the refitted model
//! replaces the sampled one only if the median error over the inliers does not grow (the
//! refit can trade accuracy on the true inliers for outliers that lie within the
//! threshold); and a degenerate configuration is an error instead of an arbitrary `F`: matches
//! on one line in either image, or related by one homography (a planar scene or a pure
//! rotation: at least 95% of the inliers fit a homography within the threshold), for which
//! `F` is not determined.
//!
//! ```
//! use vehicle_vision_cpu::epipolar::{ransac, RansacParams};
//! use glam::DVec3;
//! // Points in front of two cameras 0.3 m apart, looking along +z (f = 500 px).
//! let mut a = Vec::new();
//! let mut b = Vec::new();
//! for i in 0..60 {
//!     let p = DVec3::new((i % 10) as f64 - 4.5, (i / 10) as f64 - 2.5, 6.0 + (i % 7) as f64);
//!     let proj = |q: DVec3| [320.0 + 500.0 * q.x / q.z, 240.0 + 500.0 * q.y / q.z];
//!     a.push(proj(p));
//!     b.push(proj(p - DVec3::new(0.3, 0.05, 0.1)));
//! }
//! let r = ransac(&a, &b, &RansacParams::default()).unwrap();
//! assert_eq!(r.inliers.iter().filter(|&&v| v).count(), 60);
//! assert!(r.rms_error < 1e-6);
//! ```

use crate::{Error, Result};
use glam::{DMat3, DVec2, DVec3};
use rand_pcg::rand_core::{RngCore, SeedableRng};
use rand_pcg::Pcg64;

/// Parameters of [`ransac`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RansacParams {
    /// Inlier distance to the epipolar line, px (OpenCV's `ransacReprojThreshold`, 3).
    pub threshold: f64,
    /// Confidence that a sample without outliers was drawn, in (0, 1) (0.99).
    pub confidence: f64,
    /// Iterations at most (1000).
    pub max_iters: u32,
    /// Seed of the sampler: equal seeds, equal results.
    pub seed: u64,
    /// Refit `F` by the 8-point algorithm on the inliers (true).
    pub refine: bool,
}

impl Default for RansacParams {
    fn default() -> Self {
        RansacParams {
            threshold: 3.0,
            confidence: 0.99,
            max_iters: 1000,
            seed: 0,
            refine: true,
        }
    }
}

impl RansacParams {
    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        if !(self.threshold > 0.0 && self.threshold.is_finite()) {
            return Err(Error::invalid(
                "threshold",
                format!("{} px is not positive", self.threshold),
            ));
        }
        if !(self.confidence > 0.0 && self.confidence < 1.0) {
            return Err(Error::invalid(
                "confidence",
                format!("{} is not in (0, 1)", self.confidence),
            ));
        }
        if self.max_iters == 0 {
            return Err(Error::invalid("max_iters", "must be at least 1"));
        }
        Ok(())
    }
}

/// The result of [`ransac`].
#[derive(Debug, Clone, PartialEq)]
pub struct Fundamental {
    /// `F` (`b^T F a = 0`), unit Frobenius norm, rank 2.
    pub f: DMat3,
    /// One flag per match: within the threshold.
    pub inliers: Vec<bool>,
    /// RANSAC iterations run.
    pub iterations: u32,
    /// Root mean square of the epipolar distance over the inliers, px.
    pub rms_error: f64,
}

fn check_matches(a: &[[f64; 2]], b: &[[f64; 2]], need: usize) -> Result<()> {
    if a.len() != b.len() {
        return Err(Error::invalid(
            "b",
            format!("{} points, a has {}: one point a match", b.len(), a.len()),
        ));
    }
    if a.len() < need {
        return Err(Error::invalid(
            "a",
            format!(
                "{} matches; the fundamental matrix needs at least {need}",
                a.len()
            ),
        ));
    }
    if let Some(i) = a
        .iter()
        .chain(b)
        .position(|p| !(p[0].is_finite() && p[1].is_finite()))
    {
        let (arg, i) = if i < a.len() {
            ("a", i)
        } else {
            ("b", i - a.len())
        };
        return Err(Error::invalid(arg, format!("point {i} is not finite")));
    }
    Ok(())
}

/// Eigen decomposition of a symmetric `n x n` matrix (row-major) by cyclic Jacobi
/// rotations: eigenvalues ascending, with their unit eigenvectors.
pub fn sym_eigen(m: &[f64], n: usize) -> Vec<(f64, Vec<f64>)> {
    let mut a = m.to_vec();
    let mut v = vec![0.0; n * n];
    for i in 0..n {
        v[i * n + i] = 1.0;
    }
    for _sweep in 0..100 {
        let off: f64 = (0..n)
            .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i * n + j] * a[i * n + j])
            .sum();
        let scale: f64 = (0..n).map(|i| a[i * n + i] * a[i * n + i]).sum::<f64>();
        if off <= 1e-30 * scale.max(1e-300) {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                let apq = a[p * n + q];
                if apq == 0.0 {
                    continue;
                }
                let theta = (a[q * n + q] - a[p * n + p]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let (akp, akq) = (a[k * n + p], a[k * n + q]);
                    a[k * n + p] = c * akp - s * akq;
                    a[k * n + q] = s * akp + c * akq;
                }
                for k in 0..n {
                    let (apk, aqk) = (a[p * n + k], a[q * n + k]);
                    a[p * n + k] = c * apk - s * aqk;
                    a[q * n + k] = s * apk + c * aqk;
                }
                for k in 0..n {
                    let (vkp, vkq) = (v[k * n + p], v[k * n + q]);
                    v[k * n + p] = c * vkp - s * vkq;
                    v[k * n + q] = s * vkp + c * vkq;
                }
            }
        }
    }
    let mut out: Vec<(f64, Vec<f64>)> = (0..n)
        .map(|j| (a[j * n + j], (0..n).map(|i| v[i * n + j]).collect()))
        .collect();
    out.sort_by(|x, y| x.0.total_cmp(&y.0));
    out
}

/// Singular value decomposition `m = U diag(s) V^T` of a 3x3 matrix: `s` descending.
pub fn svd3(m: DMat3) -> (DMat3, DVec3, DMat3) {
    let mtm = m.transpose() * m;
    let arr: Vec<f64> = (0..3)
        .flat_map(|r| (0..3).map(move |c| mtm.col(c)[r]))
        .collect();
    let e = sym_eigen(&arr, 3);
    // Descending singular values; V's columns the eigenvectors.
    let vcols: Vec<DVec3> = (0..3)
        .rev()
        .map(|k| DVec3::new(e[k].1[0], e[k].1[1], e[k].1[2]))
        .collect();
    let s = DVec3::new(
        e[2].0.max(0.0).sqrt(),
        e[1].0.max(0.0).sqrt(),
        e[0].0.max(0.0).sqrt(),
    );
    let mut ucols = [DVec3::ZERO; 3];
    for k in 0..2 {
        let u = m * vcols[k];
        ucols[k] = if s[k] > 1e-300 { u / s[k] } else { u };
    }
    // Complete U orthonormally (the third column is fixed by the first two).
    if ucols[0].length_squared() < 0.5 {
        ucols[0] = DVec3::X;
    }
    if ucols[1].length_squared() < 0.5 {
        ucols[1] = ucols[0].any_orthonormal_vector();
    }
    ucols[2] = ucols[0].cross(ucols[1]).normalize();
    let sign = if (m * vcols[2]).dot(ucols[2]) < 0.0 {
        -1.0
    } else {
        1.0
    };
    let v = DMat3::from_cols(vcols[0], vcols[1], vcols[2] * sign);
    (DMat3::from_cols(ucols[0], ucols[1], ucols[2]), s, v)
}

/// Hartley's normalisation of points: centroid to the origin, mean distance sqrt 2.
fn normaliser(p: &[[f64; 2]]) -> DMat3 {
    let n = p.len() as f64;
    let c = p.iter().fold(DVec2::ZERO, |s, q| s + DVec2::from(*q)) / n;
    let d = p
        .iter()
        .map(|q| (DVec2::from(*q) - c).length())
        .sum::<f64>()
        / n;
    let s = if d > 1e-12 {
        std::f64::consts::SQRT_2 / d
    } else {
        1.0
    };
    DMat3::from_cols(
        DVec3::new(s, 0.0, 0.0),
        DVec3::new(0.0, s, 0.0),
        DVec3::new(-s * c.x, -s * c.y, 1.0),
    )
}

fn h(p: [f64; 2]) -> DVec3 {
    DVec3::new(p[0], p[1], 1.0)
}

/// The normalised design matrix's `A^T A` (9x9, row-major) of matches.
fn gram(a: &[[f64; 2]], b: &[[f64; 2]], ta: DMat3, tb: DMat3) -> Vec<f64> {
    gram_weighted(a, b, ta, tb, None)
}

/// [`gram`] with a weight a match.
fn gram_weighted(
    a: &[[f64; 2]],
    b: &[[f64; 2]],
    ta: DMat3,
    tb: DMat3,
    w: Option<&[f64]>,
) -> Vec<f64> {
    let mut g = vec![0.0; 81];
    for (k, (p, q)) in a.iter().zip(b).enumerate() {
        let wk = w.map_or(1.0, |w| w[k]);
        let x = ta * h(*p);
        let y = tb * h(*q);
        // b^T F a = sum_ij y_i F_ij x_j: row of A indexed i * 3 + j.
        let row = [
            y.x * x.x,
            y.x * x.y,
            y.x,
            y.y * x.x,
            y.y * x.y,
            y.y,
            x.x,
            x.y,
            1.0,
        ];
        for i in 0..9 {
            for j in 0..9 {
                g[i * 9 + j] += wk * row[i] * row[j];
            }
        }
    }
    g
}

/// The 8-point fit of matches weighted by their Sampson denominators under `f` (so the
/// algebraic error approximates the geometric one) and by Huber's weight at `t2 / 4`, five
/// rounds of iteratively reweighted least squares from `f`.
fn refit(a: &[[f64; 2]], b: &[[f64; 2]], f: DMat3, t2: f64) -> Option<DMat3> {
    let (ta, tb) = (normaliser(a), normaliser(b));
    let mut f = f;
    for _ in 0..5 {
        let w: Vec<f64> = a
            .iter()
            .zip(b)
            .map(|(p, q)| {
                let (x, y) = (h(*p), h(*q));
                let (l2, l1) = (f * x, f.transpose() * y);
                let den = l2.x * l2.x + l2.y * l2.y + l1.x * l1.x + l1.y * l1.y;
                let e = epipolar_error(&f, *p, *q);
                let huber = if e <= t2 / 4.0 {
                    1.0
                } else {
                    (t2 / 4.0 / e).sqrt()
                };
                // Sampson weight in the normalised frame: 1 / den scaled to it.
                huber / den.max(1e-300)
            })
            .collect();
        let scale = w.iter().sum::<f64>() / w.len() as f64;
        let w: Vec<f64> = w.iter().map(|v| v / scale).collect();
        let e = sym_eigen(&gram_weighted(a, b, ta, tb, Some(&w)), 9);
        f = normalise_f(tb.transpose() * rank2(mat_of(&e[0].1)) * ta)?;
    }
    Some(f)
}

fn mat_of(v: &[f64]) -> DMat3 {
    // v is row-major F_ij.
    DMat3::from_cols(
        DVec3::new(v[0], v[3], v[6]),
        DVec3::new(v[1], v[4], v[7]),
        DVec3::new(v[2], v[5], v[8]),
    )
}

/// Unit Frobenius norm, non-negative last element.
fn normalise_f(f: DMat3) -> Option<DMat3> {
    let n = f.to_cols_array().iter().map(|v| v * v).sum::<f64>().sqrt();
    if n.is_nan() || n <= 1e-300 || !n.is_finite() {
        return None;
    }
    let f = f * (1.0 / n);
    Some(if f.z_axis.z < 0.0 { f * -1.0 } else { f })
}

fn rank2(f: DMat3) -> DMat3 {
    let (u, s, v) = svd3(f);
    u * DMat3::from_diagonal(DVec3::new(s.x, s.y, 0.0)) * v.transpose()
}

/// True when the points (normalised) lie on one line: the smaller eigenvalue of their
/// scatter is below 1e-8 of the larger.
fn collinear(p: &[[f64; 2]]) -> bool {
    let t = normaliser(p);
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for q in p {
        let v = t * h(*q);
        sxx += v.x * v.x;
        sxy += v.x * v.y;
        syy += v.y * v.y;
    }
    let e = sym_eigen(&[sxx, sxy, sxy, syy], 2);
    e[0].0 <= 1e-8 * e[1].0.max(1e-300)
}

/// The normalised 8-point algorithm on at least 8 matches (rank 2 enforced).
pub fn eight_point(a: &[[f64; 2]], b: &[[f64; 2]]) -> Result<DMat3> {
    check_matches(a, b, 8)?;
    if collinear(a) || collinear(b) {
        return Err(Error::invalid(
            "a",
            "the points lie on one line: the fundamental matrix is not determined",
        ));
    }
    let (ta, tb) = (normaliser(a), normaliser(b));
    let e = sym_eigen(&gram(a, b, ta, tb), 9);
    let f = rank2(mat_of(&e[0].1));
    normalise_f(tb.transpose() * f * ta)
        .ok_or_else(|| Error::invalid("a", "degenerate matches: no fundamental matrix"))
}

/// Real roots of `c3 x^3 + c2 x^2 + c1 x + c0`.
fn cubic_roots(c3: f64, c2: f64, c1: f64, c0: f64) -> Vec<f64> {
    if c3.abs() < 1e-14 * (c2.abs() + c1.abs() + c0.abs()).max(1e-300) {
        if c2.abs() < 1e-300 {
            return if c1.abs() > 1e-300 {
                vec![-c0 / c1]
            } else {
                vec![]
            };
        }
        let d = c1 * c1 - 4.0 * c2 * c0;
        if d < 0.0 {
            return vec![];
        }
        let s = d.sqrt();
        return vec![(-c1 + s) / (2.0 * c2), (-c1 - s) / (2.0 * c2)];
    }
    let (a, b, c) = (c2 / c3, c1 / c3, c0 / c3);
    let q = (a * a - 3.0 * b) / 9.0;
    let r = (2.0 * a * a * a - 9.0 * a * b + 27.0 * c) / 54.0;
    if r * r < q * q * q {
        let t = (r / (q * q * q).sqrt()).clamp(-1.0, 1.0).acos();
        let m = -2.0 * q.sqrt();
        let tau = 2.0 * std::f64::consts::PI;
        vec![
            m * (t / 3.0).cos() - a / 3.0,
            m * ((t + tau) / 3.0).cos() - a / 3.0,
            m * ((t - tau) / 3.0).cos() - a / 3.0,
        ]
    } else {
        let big = -r.signum() * (r.abs() + (r * r - q * q * q).sqrt()).cbrt();
        let small = if big != 0.0 { q / big } else { 0.0 };
        vec![big + small - a / 3.0]
    }
}

/// The 7-point algorithm on exactly 7 matches: one or three fundamental matrices.
pub fn seven_point(a: &[[f64; 2]], b: &[[f64; 2]]) -> Result<Vec<DMat3>> {
    check_matches(a, b, 7)?;
    if a.len() != 7 {
        return Err(Error::invalid(
            "a",
            format!("{} matches; exactly 7", a.len()),
        ));
    }
    let (ta, tb) = (normaliser(a), normaliser(b));
    let e = sym_eigen(&gram(a, b, ta, tb), 9);
    let (f1, f2) = (mat_of(&e[0].1), mat_of(&e[1].1));
    // det(x F1 + (1 - x) F2) = 0: sample the cubic at four points and interpolate.
    let d = |x: f64| (f1 * x + f2 * (1.0 - x)).determinant();
    let (d0, d1, dm, d2) = (d(0.0), d(1.0), d(-1.0), d(2.0));
    // p(x) = c3 x^3 + c2 x^2 + c1 x + c0 through (0, d0), (1, d1), (-1, dm), (2, d2).
    let c0 = d0;
    let c2 = (d1 + dm) / 2.0 - d0;
    let odd = (d1 - dm) / 2.0; // c3 + c1
    let c3 = (d2 - 4.0 * c2 - c0 - 2.0 * odd) / 6.0;
    let c1 = odd - c3;
    let mut out = Vec::new();
    for x in cubic_roots(c3, c2, c1, c0) {
        let f = f1 * x + f2 * (1.0 - x);
        if let Some(f) = normalise_f(tb.transpose() * f * ta) {
            out.push(f);
        }
    }
    Ok(out)
}

/// OpenCV's error of a match under `f`: the larger squared distance to the epipolar line.
pub fn epipolar_error(f: &DMat3, a: [f64; 2], b: [f64; 2]) -> f64 {
    let (x, y) = (h(a), h(b));
    let l2 = *f * x; // line in the second image
    let l1 = f.transpose() * y; // line in the first image
    let d2 = y.dot(l2);
    let d1 = x.dot(l1);
    let s2 = l2.x * l2.x + l2.y * l2.y;
    let s1 = l1.x * l1.x + l1.y * l1.y;
    let e2 = if s2 > 0.0 {
        d2 * d2 / s2
    } else {
        f64::INFINITY
    };
    let e1 = if s1 > 0.0 {
        d1 * d1 / s1
    } else {
        f64::INFINITY
    };
    e1.max(e2)
}

/// MSAC's score of `f` (the sum of the errors clipped at `t2`: lower is better) and its
/// inliers.
fn score(f: &DMat3, a: &[[f64; 2]], b: &[[f64; 2]], t2: f64) -> (f64, usize, Vec<bool>) {
    let mut total = 0.0;
    let v: Vec<bool> = a
        .iter()
        .zip(b)
        .map(|(p, q)| {
            let e = epipolar_error(f, *p, *q);
            total += e.min(t2);
            e <= t2
        })
        .collect();
    (total, v.iter().filter(|&&x| x).count(), v)
}

/// RANSAC's adaptive iteration count (OpenCV's `RANSACUpdateNumIters`).
fn update_iters(confidence: f64, outlier_ratio: f64, model_points: i32, max_iters: u32) -> u32 {
    let num = (1.0 - confidence).max(f64::MIN_POSITIVE).ln();
    let denom = 1.0 - (1.0 - outlier_ratio).powi(model_points);
    if denom < f64::MIN_POSITIVE {
        return 0;
    }
    let denom = denom.ln();
    if denom >= 0.0 || -num >= max_iters as f64 * (-denom) {
        return max_iters;
    }
    (num / denom).round() as u32
}

/// A homography `b ~ H a` by the normalised DLT on at least 4 matches.
pub fn homography_dlt(a: &[[f64; 2]], b: &[[f64; 2]]) -> Option<DMat3> {
    if a.len() < 4 || a.len() != b.len() {
        return None;
    }
    let (ta, tb) = (normaliser(a), normaliser(b));
    let mut g = vec![0.0; 81];
    for (p, q) in a.iter().zip(b) {
        let x = ta * h(*p);
        let y = tb * h(*q);
        let rows = [
            [0.0, 0.0, 0.0, -x.x, -x.y, -1.0, y.y * x.x, y.y * x.y, y.y],
            [x.x, x.y, 1.0, 0.0, 0.0, 0.0, -y.x * x.x, -y.x * x.y, -y.x],
        ];
        for r in rows {
            for i in 0..9 {
                for j in 0..9 {
                    g[i * 9 + j] += r[i] * r[j];
                }
            }
        }
    }
    let e = sym_eigen(&g, 9);
    let hn = mat_of(&e[0].1);
    let hm = tb.inverse() * hn * ta;
    hm.is_finite().then_some(hm)
}

fn transfer_error(hm: &DMat3, a: [f64; 2], b: [f64; 2]) -> f64 {
    let p = *hm * h(a);
    if p.z.abs() < 1e-300 {
        return f64::INFINITY;
    }
    (DVec2::new(p.x / p.z, p.y / p.z) - DVec2::from(b)).length_squared()
}

/// A homography `b ~ H a` by RANSAC over 4-point samples (seeded): the model with the most
/// matches within `threshold` px (transfer error in `b`), refitted by the DLT on them. At
/// most `iterations` samples, fewer as the best inlier share grows (OpenCV's adaptive count
/// at confidence 0.995). `None` with fewer than 8 matches or no model.
pub fn ransac_homography(
    a: &[[f64; 2]],
    b: &[[f64; 2]],
    threshold: f64,
    iterations: u32,
    seed: u64,
) -> Option<(DMat3, Vec<bool>)> {
    let n = a.len();
    if n < 8 || b.len() != n || threshold.is_nan() || threshold <= 0.0 {
        return None;
    }
    let t2 = threshold * threshold;
    let mut rng = Pcg64::seed_from_u64(seed ^ 0x4855_4d47);
    let mut best: Option<(usize, DMat3)> = None;
    let score = |hm: &DMat3| {
        (0..n)
            .filter(|&i| transfer_error(hm, a[i], b[i]) <= t2)
            .count()
    };
    let mut limit = iterations;
    let mut k = 0;
    while k < limit {
        k += 1;
        let idx = sample(&mut rng, n, 4);
        let sa: Vec<[f64; 2]> = idx.iter().map(|&i| a[i]).collect();
        let sb: Vec<[f64; 2]> = idx.iter().map(|&i| b[i]).collect();
        let Some(hm) = homography_dlt(&sa, &sb) else {
            continue;
        };
        let c = score(&hm);
        if best.as_ref().is_none_or(|(k, _)| c > *k) {
            best = Some((c, hm));
            limit = limit.min(update_iters(
                0.995,
                1.0 - c as f64 / n as f64,
                4,
                iterations,
            ));
        }
    }
    let (_, mut hm) = best?;
    for _ in 0..2 {
        let keep: Vec<usize> = (0..n)
            .filter(|&i| transfer_error(&hm, a[i], b[i]) <= t2)
            .collect();
        let ka: Vec<[f64; 2]> = keep.iter().map(|&i| a[i]).collect();
        let kb: Vec<[f64; 2]> = keep.iter().map(|&i| b[i]).collect();
        match homography_dlt(&ka, &kb) {
            Some(r) if score(&r) >= keep.len() => hm = r,
            _ => break,
        }
    }
    let inl = (0..n)
        .map(|i| transfer_error(&hm, a[i], b[i]) <= t2)
        .collect();
    Some((hm, inl))
}

/// The settings of [`plane_parallax`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParallaxParams {
    /// Fewest matches off the plane (at least 2).
    pub min_parallax: usize,
    /// A match is off the plane at a transfer error of at least this, px (at least the
    /// RANSAC threshold).
    pub parallax_px: f64,
    /// Only epipoles (in `b`) outside a frame of this size, px: rectification by
    /// homographies needs one there, and parallax along a single line (a rope seen along the
    /// flight) leaves the epipole's place on that line undetermined. `None`: anywhere.
    pub outside: Option<(u32, u32)>,
}

/// `F` of a scene that is mostly one plane (a floor, with a few things above it), by plane
/// and parallax: the plane's homography `H` ([`ransac_homography`], within `p.threshold`),
/// then the epipole `e'` in `b` from the off-plane matches (each lies on the line through
/// `H a` and `b`; two lines meet at a candidate, RANSAC over pairs, seeded), and
/// `F = [e']x H` with the most support (clipped squared epipolar errors). Matches count as
/// off the plane at a transfer error of at least `parallax_px` (`>= p.threshold`). Where RANSAC on 7-point
/// samples rarely draws two off-plane points, this needs two. Errors: fewer than 8 matches,
/// no homography, or fewer than `min_parallax` matches off the plane (the scene is planar,
/// `F` is not determined).
pub fn plane_parallax(
    a: &[[f64; 2]],
    b: &[[f64; 2]],
    p: &RansacParams,
    pp: &ParallaxParams,
) -> Result<(Fundamental, DMat3)> {
    let (min_parallax, parallax_px) = (pp.min_parallax, pp.parallax_px);
    if !(parallax_px.is_finite() && parallax_px >= p.threshold) {
        return Err(Error::invalid(
            "parallax_px",
            format!(
                "{parallax_px} must be finite and at least the threshold {}",
                p.threshold
            ),
        ));
    }
    p.validate()?;
    check_matches(a, b, 8)?;
    let n = a.len();
    let (hm, on_plane) = ransac_homography(a, b, p.threshold, 200, p.seed)
        .ok_or_else(|| Error::invalid("a", "no homography fits the matches".to_string()))?;
    // Off the plane: a transfer error of at least `parallax_px` (above the tracking noise).
    let t4 = parallax_px * parallax_px;
    let off: Vec<usize> = (0..n)
        .filter(|&i| !on_plane[i] && transfer_error(&hm, a[i], b[i]) >= t4)
        .collect();
    if off.len() < min_parallax.max(2) {
        return Err(Error::invalid(
            "a",
            format!(
                "{} of {n} matches lie off the dominant plane, fewer than {}: no parallax, F is not determined",
                off.len(),
                min_parallax.max(2)
            ),
        ));
    }
    // Each off-plane match: the line through H a and b, unit normal.
    let lines: Vec<DVec3> = off
        .iter()
        .filter_map(|&i| {
            let ha = hm * h(a[i]);
            let l = ha.cross(h(b[i]));
            let s = l.x.hypot(l.y);
            (s > 1e-12 && ha.z.abs() > 1e-12).then(|| l / s)
        })
        .collect();
    if lines.len() < 2 {
        return Err(Error::invalid(
            "a",
            "the parallax lines are degenerate".to_string(),
        ));
    }
    let t2 = p.threshold * p.threshold;
    let f_of = |e: DVec3| -> DMat3 {
        let ex = DMat3::from_cols(
            DVec3::new(0.0, e.z, -e.y),
            DVec3::new(-e.z, 0.0, e.x),
            DVec3::new(e.y, -e.x, 0.0),
        );
        let f = ex * hm;
        let nrm = f.to_cols_array().iter().map(|v| v * v).sum::<f64>().sqrt();
        let f = f * (1.0 / nrm);
        if f.z_axis.z < 0.0 {
            -f
        } else {
            f
        }
    };
    // Plane points fit every `[e']x H` alike: only the matches off the plane tell
    // epipoles apart.
    let score = |f: &DMat3| -> f64 {
        off.iter()
            .map(|&i| epipolar_error(f, a[i], b[i]).min(t2))
            .sum()
    };
    let mut rng = Pcg64::seed_from_u64(p.seed ^ 0x5041_5241);
    let mut best: Option<(f64, DMat3)> = None;
    let pairs = (lines.len() * (lines.len() - 1) / 2).min(p.max_iters as usize);
    for _ in 0..pairs {
        let idx = sample(&mut rng, lines.len(), 2);
        let e = lines[idx[0]].cross(lines[idx[1]]);
        if e.length() < 1e-12 {
            continue;
        }
        if let Some((w, h)) = pp.outside {
            if e.z.abs() > 1e-12 {
                let (x, y) = (e.x / e.z, e.y / e.z);
                if (0.0..w as f64).contains(&x) && (0.0..h as f64).contains(&y) {
                    continue;
                }
            }
        }
        let f = f_of(e);
        if !f.is_finite() {
            continue;
        }
        let s = score(&f);
        if best.as_ref().is_none_or(|(k, _)| s < *k) {
            best = Some((s, f));
        }
    }
    let (_, f) =
        best.ok_or_else(|| Error::invalid("a", "no epipole from the parallax".to_string()))?;
    let inliers: Vec<bool> = (0..n)
        .map(|i| epipolar_error(&f, a[i], b[i]) <= t2)
        .collect();
    let k = inliers.iter().filter(|&&v| v).count().max(1);
    let rms = ((0..n)
        .filter(|&i| inliers[i])
        .map(|i| epipolar_error(&f, a[i], b[i]))
        .sum::<f64>()
        / k as f64)
        .sqrt();
    Ok((
        Fundamental {
            f,
            inliers,
            iterations: pairs as u32,
            rms_error: rms,
        },
        hm,
    ))
}

/// Whether one homography explains at least 95% of the given matches within `t2` px^2:
/// RANSAC over 4-point samples (seeded). If one does, a sample is all within it with
/// probability at least 0.95^4 = 0.81, so 24 samples miss it with probability below 1e-17.
fn planar(a: &[[f64; 2]], b: &[[f64; 2]], t2: f64, seed: u64) -> bool {
    let n = a.len();
    if n < 8 {
        return false;
    }
    let mut rng = Pcg64::seed_from_u64(seed ^ 0x9e37_79b9_7f4a_7c15);
    let need = (0.95 * n as f64).ceil() as usize;
    for _ in 0..24 {
        let idx = sample(&mut rng, n, 4);
        let sa: Vec<[f64; 2]> = idx.iter().map(|&i| a[i]).collect();
        let sb: Vec<[f64; 2]> = idx.iter().map(|&i| b[i]).collect();
        let Some(hm) = homography_dlt(&sa, &sb) else {
            continue;
        };
        let fit = a
            .iter()
            .zip(b)
            .filter(|(p, q)| transfer_error(&hm, **p, **q) <= t2)
            .count();
        if fit >= need {
            return true;
        }
    }
    false
}

/// `k` distinct indices below `n`, uniformly (Floyd's algorithm), in draw order.
fn sample(rng: &mut Pcg64, n: usize, k: usize) -> Vec<usize> {
    let mut out: Vec<usize> = Vec::with_capacity(k);
    for j in n - k..n {
        let t = (rng.next_u64() % (j as u64 + 1)) as usize;
        if out.contains(&t) {
            out.push(j);
        } else {
            out.push(t);
        }
    }
    out
}

/// Refits `f` on its inliers ([`refit`]) while that lowers the score (3 refits at most):
/// `(score, inliers, f)`.
fn local_optimise(
    a: &[[f64; 2]],
    b: &[[f64; 2]],
    f: DMat3,
    sc: f64,
    c: usize,
    t2: f64,
) -> (f64, usize, DMat3) {
    let (mut sc, mut c, mut f) = (sc, c, f);
    for _ in 0..3 {
        let near: Vec<usize> = (0..a.len())
            .filter(|&i| epipolar_error(&f, a[i], b[i]) <= t2)
            .collect();
        if near.len() < 8 {
            break;
        }
        let ia: Vec<[f64; 2]> = near.iter().map(|&i| a[i]).collect();
        let ib: Vec<[f64; 2]> = near.iter().map(|&i| b[i]).collect();
        let Some(f8) = refit(&ia, &ib, f, t2) else {
            break;
        };
        let (s8, c8, _) = score(&f8, a, b, t2);
        if s8 >= sc {
            break;
        }
        (sc, c, f) = (s8, c8, f8);
    }
    (sc, c, f)
}

/// The median error of `f` over its matches within `t2`, px^2 (infinite with none).
fn median_error(f: &DMat3, a: &[[f64; 2]], b: &[[f64; 2]], t2: f64) -> f64 {
    let mut e: Vec<f64> = a
        .iter()
        .zip(b)
        .map(|(p, q)| epipolar_error(f, *p, *q))
        .filter(|&e| e <= t2)
        .collect();
    if e.is_empty() {
        return f64::INFINITY;
    }
    e.sort_by(|x, y| x.total_cmp(y));
    e[e.len() / 2]
}

/// A last refit on the matches within three robust standard deviations of the inliers'
/// errors (1.4826 times their median distance), which drops the outliers that happen to lie
/// within the threshold; kept when it lowers the score at that tighter threshold.
fn polish(a: &[[f64; 2]], b: &[[f64; 2]], f: DMat3, t2: f64) -> DMat3 {
    let mut d: Vec<f64> = a
        .iter()
        .zip(b)
        .map(|(p, q)| epipolar_error(&f, *p, *q))
        .filter(|&e| e <= t2)
        .map(f64::sqrt)
        .collect();
    if d.len() < 8 {
        return f;
    }
    d.sort_by(|x, y| x.total_cmp(y));
    let sigma = 1.4826 * d[d.len() / 2];
    let ta2 = (3.0 * sigma).max(1e-6).powi(2).min(t2);
    let near: Vec<usize> = (0..a.len())
        .filter(|&i| epipolar_error(&f, a[i], b[i]) <= ta2)
        .collect();
    if near.len() < 8 {
        return f;
    }
    let ia: Vec<[f64; 2]> = near.iter().map(|&i| a[i]).collect();
    let ib: Vec<[f64; 2]> = near.iter().map(|&i| b[i]).collect();
    match refit(&ia, &ib, f, ta2) {
        Some(g) if score(&g, a, b, ta2).0 < score(&f, a, b, ta2).0 => g,
        _ => f,
    }
}

/// The fundamental matrix of matches `a[i] <-> b[i]` by RANSAC over 7-point samples (see the
/// module docs): at least 8 matches; an error on a degenerate configuration.
pub fn ransac(a: &[[f64; 2]], b: &[[f64; 2]], p: &RansacParams) -> Result<Fundamental> {
    p.validate()?;
    check_matches(a, b, 8)?;
    if collinear(a) || collinear(b) {
        return Err(Error::invalid(
            "a",
            "the points lie on one line: the fundamental matrix is not determined",
        ));
    }
    let n = a.len();
    let t2 = p.threshold * p.threshold;
    let mut rng = Pcg64::seed_from_u64(p.seed);
    let mut best: Option<(f64, usize, DMat3)> = None;
    let mut iters = p.max_iters;
    let mut done = 0;
    while done < iters {
        done += 1;
        let idx = sample(&mut rng, n, 7);
        let sa: Vec<[f64; 2]> = idx.iter().map(|&i| a[i]).collect();
        let sb: Vec<[f64; 2]> = idx.iter().map(|&i| b[i]).collect();
        if collinear(&sa) || collinear(&sb) {
            continue;
        }
        let Ok(models) = seven_point(&sa, &sb) else {
            continue;
        };
        for f in models {
            let (sc, c, _) = score(&f, a, b, t2);
            if best.as_ref().is_none_or(|(bs, _, _)| sc < *bs) {
                best = Some((sc, c, f));
                let outliers = (n - c) as f64 / n as f64;
                iters = update_iters(p.confidence, outliers, 7, iters).max(done);
            }
        }
    }
    let Some((_, _, f)) = best else {
        return Err(Error::invalid(
            "a",
            "no 7-point sample gave a fundamental matrix",
        ));
    };
    let f = if p.refine {
        let (sc, c, _) = score(&f, a, b, t2);
        let mut g = local_optimise(a, b, f, sc, c, t2).2;
        for _ in 0..3 {
            g = polish(a, b, g, t2);
        }
        // The refit can trade accuracy on the true inliers for outliers that lie within the
        // threshold: keep it only if the median error over the inliers does not grow.
        if median_error(&g, a, b, t2) <= median_error(&f, a, b, t2) {
            g
        } else {
            f
        }
    } else {
        f
    };
    let (_, count, inl) = score(&f, a, b, t2);
    if count < 8 {
        return Err(Error::invalid(
            "a",
            format!("only {count} matches agree on one epipolar geometry (8 needed)"),
        ));
    }
    let ia: Vec<[f64; 2]> = (0..n).filter(|&i| inl[i]).map(|i| a[i]).collect();
    let ib: Vec<[f64; 2]> = (0..n).filter(|&i| inl[i]).map(|i| b[i]).collect();
    if planar(&ia, &ib, t2, p.seed) {
        return Err(Error::invalid(
            "a",
            "the matches are related by one homography (a planar scene or a pure rotation): \
             the fundamental matrix is not determined",
        ));
    }
    let rms = (ia
        .iter()
        .zip(&ib)
        .map(|(x, y)| epipolar_error(&f, *x, *y))
        .sum::<f64>()
        / count as f64)
        .sqrt();
    Ok(Fundamental {
        f,
        inliers: inl,
        iterations: done,
        rms_error: rms,
    })
}

fn apply(hm: &DMat3, p: [f64; 2]) -> [f64; 2] {
    let v = *hm * h(p);
    [v.x / v.z, v.y / v.z]
}

/// Hartley's uncalibrated rectification, as OpenCV's `stereoRectifyUncalibrated`: the
/// homographies `(H1, H2)` that send the epipoles to infinity along x (after which
/// matching rows agree) with the least horizontal disparity over the matches within
/// `threshold` px of their epipolar lines (OpenCV's default 5; 0 uses every match). `size`
/// is the image size, px.
pub fn rectify_uncalibrated(
    a: &[[f64; 2]],
    b: &[[f64; 2]],
    f: &DMat3,
    size: (u32, u32),
    threshold: f64,
) -> Result<(DMat3, DMat3)> {
    check_matches(a, b, 1)?;
    if !f.is_finite() {
        return Err(Error::invalid("f", "is not finite"));
    }
    if threshold.is_nan() || threshold < 0.0 {
        return Err(Error::invalid(
            "threshold",
            format!("{threshold} is negative"),
        ));
    }
    let (u, s, v) = svd3(*f);
    if s.y.is_nan() || s.y <= 1e-12 * s.x {
        return Err(Error::invalid("f", "has rank below 2"));
    }
    // The rank-2 F and its epipoles: e2 (left null vector) in the second image.
    let f = u * DMat3::from_diagonal(DVec3::new(s.x, s.y, 0.0)) * v.transpose();
    let (cx, cy) = (
        ((size.0 as f64 - 1.0) * 0.5).round(),
        ((size.1 as f64 - 1.0) * 0.5).round(),
    );
    let mut ma = Vec::new();
    let mut mb = Vec::new();
    for (p, q) in a.iter().zip(b) {
        if threshold > 0.0 {
            let l2 = f * h(*p);
            let l1 = f.transpose() * h(*q);
            let d2 = h(*q).dot(l2).abs() / (l2.x * l2.x + l2.y * l2.y).sqrt();
            let d1 = h(*p).dot(l1).abs() / (l1.x * l1.x + l1.y * l1.y).sqrt();
            if !(d1 <= threshold && d2 <= threshold) {
                continue;
            }
        }
        ma.push(*p);
        mb.push(*q);
    }
    if ma.len() < 3 {
        return Err(Error::invalid(
            "a",
            format!(
                "{} matches within the threshold; rectification needs 3",
                ma.len()
            ),
        ));
    }
    let e2_raw = u.z_axis;
    let e2 = if e2_raw.z > 0.0 { e2_raw } else { -e2_raw };
    let t = DMat3::from_cols(
        DVec3::new(1.0, 0.0, 0.0),
        DVec3::new(0.0, 1.0, 0.0),
        DVec3::new(-cx, -cy, 1.0),
    );
    let e = t * e2;
    let mirror = e.x < 0.0;
    let d = (e.x * e.x + e.y * e.y).sqrt().max(f64::EPSILON);
    let (alpha, beta) = (e.x / d, e.y / d);
    let r = DMat3::from_cols(
        DVec3::new(alpha, -beta, 0.0),
        DVec3::new(beta, alpha, 0.0),
        DVec3::new(0.0, 0.0, 1.0),
    );
    let rt = r * t;
    let e = r * e;
    let invf = if e.z.abs() < 1e-6 * e.x.abs() {
        0.0
    } else {
        -e.z / e.x
    };
    let k = DMat3::from_cols(
        DVec3::new(1.0, 0.0, invf),
        DVec3::new(0.0, 1.0, 0.0),
        DVec3::new(0.0, 0.0, 1.0),
    );
    let it = DMat3::from_cols(
        DVec3::new(1.0, 0.0, 0.0),
        DVec3::new(0.0, 1.0, 0.0),
        DVec3::new(cx, cy, 1.0),
    );
    let mut h2 = it * k * rt;
    // H0 = H2 ([e2]x F + e2 1^T): sends the first image's epipolar lines to H2's rows.
    let ex = DMat3::from_cols(
        DVec3::new(0.0, e2.z, -e2.y),
        DVec3::new(-e2.z, 0.0, e2.x),
        DVec3::new(e2.y, -e2.x, 0.0),
    );
    let e111 = DMat3::from_cols(e2, e2, e2);
    let h0 = h2 * (ex * f + e111);
    // Least squares: Ha = [x; 0 1 0; 0 0 1] minimising sum (Ha H0 a)_x - (H2 b)_x.
    let mut ata = [[0.0f64; 3]; 3];
    let mut atb = [0.0f64; 3];
    for (p, q) in ma.iter().zip(&mb) {
        let pa = apply(&h0, *p);
        let pb = apply(&h2, *q);
        let row = [pa[0], pa[1], 1.0];
        for i in 0..3 {
            for j in 0..3 {
                ata[i][j] += row[i] * row[j];
            }
            atb[i] += row[i] * pb[0];
        }
    }
    let m = DMat3::from_cols(
        DVec3::new(ata[0][0], ata[1][0], ata[2][0]),
        DVec3::new(ata[0][1], ata[1][1], ata[2][1]),
        DVec3::new(ata[0][2], ata[1][2], ata[2][2]),
    );
    if m.determinant().abs() < 1e-300 {
        return Err(Error::invalid(
            "a",
            "the matches do not determine the rectification",
        ));
    }
    let x = m.inverse() * DVec3::from(atb);
    let ha = DMat3::from_cols(
        DVec3::new(x.x, 0.0, 0.0),
        DVec3::new(x.y, 1.0, 0.0),
        DVec3::new(x.z, 0.0, 1.0),
    );
    let mut h1 = ha * h0;
    if mirror {
        let mm = DMat3::from_cols(
            DVec3::new(-1.0, 0.0, 0.0),
            DVec3::new(0.0, -1.0, 0.0),
            DVec3::new(cx * 2.0, cy * 2.0, 1.0),
        );
        h1 = mm * h1;
        h2 = mm * h2;
    }
    if !(h1.is_finite() && h2.is_finite()) || h1.determinant().abs() < 1e-300 {
        return Err(Error::invalid("f", "gives a singular rectification"));
    }
    Ok((h1, h2))
}

/// The vertical disparities `|y1' - y2'|` of matches after rectification by `(h1, h2)`, px.
pub fn vertical_disparities(a: &[[f64; 2]], b: &[[f64; 2]], h1: &DMat3, h2: &DMat3) -> Vec<f64> {
    a.iter()
        .zip(b)
        .map(|(p, q)| (apply(h1, *p)[1] - apply(h2, *q)[1]).abs())
        .collect()
}
