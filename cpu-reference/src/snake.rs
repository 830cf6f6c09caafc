//! Greedy active contours (snakes) after Williams and Shah (1992), as the IVVI paper extends
//! them for pedestrians: the CPU reference of `shaders/snake.wgsl`.
//!
//! A [`Contour`] is a closed polygon of `n` integer points (`MIN_POINTS <= n <= MAX_POINTS`)
//! around a vertical symmetry axis. Each iteration visits the points in order (Gauss-Seidel,
//! as Williams and Shah do: a point sees its predecessors' new positions) and moves each to the
//! cheapest pixel of its `(2 r + 1)²` neighbourhood ([`SnakeParams::radius`] `r` = 1 or 2).
//! The cost of a candidate `c` for point `i` is the weighted sum of six terms, each scaled to
//! `0..=256` within the neighbourhood:
//!
//! | term | raw value | scaling |
//! |---|---|---|
//! | continuity (α) | `(d̄ - |c - v[i-1]|)²`, distances in 1/16 px, `d̄` the mean spacing at the start of the iteration | `256 e / max` |
//! | curvature (β) | `|v[i-1] - 2 c + v[i+1]|²` px² | `256 e / max` |
//! | fourth order (θ) | `|v[i-2] - 4 v[i-1] + 6 c - 4 v[i+1] + v[i+2]|²` px² (the paper's term against shrinking) | `256 e / max` |
//! | axis (`w_axis`) | distance to the contour's axis segment (half px, L1), **only while no vertical edge lies between the contour's outer reach and `c` on its row**, else 0 | `256 (e - min) / max(max - min, floor)` |
//! | edge distance (`w_distance`) | distance to the nearest vertical-edge pixel, px (clamped to 255) | the same |
//! | gradient (`w_gradient`) | `255 - min((|gv| + |gh|) / 8, 255)` (a strong gradient is cheap) | the same |
//!
//! The axis term pulls points toward the axis (the paper's distance map of the symmetry axes)
//! until they reach the first vertical edge coming from outside, so the snake does not shrink
//! onto the axis; the other two external terms hold it on the edges. The per-pixel inputs come
//! packed in one [`field`] image. Ties go to the current position, then to the lowest
//! candidate index (row-major in the neighbourhood). Candidates off the frame are never taken
//! (points start clamped into it). An iteration that moves fewer than
//! [`SnakeParams::min_moved`] points ends the evolution; [`SnakeParams::max_iterations`] caps
//! it. Scaled values whose range reaches 2²³ are shifted right by the same amount first, so
//! everything stays in `u32`; square roots are integer ([`isqrt`]). The GPU gives the same
//! points bit for bit.
//!
//! Williams and Shah also switch the curvature weight off at detected corners; we do not (a
//! pedestrian outline has few sharp corners and the fourth-order term keeps its shape).

use crate::error::{Error, Result};
use crate::image::{ensure_not_empty, ensure_same_size, Image};

/// Fewest points of a contour.
pub const MIN_POINTS: usize = 5;
/// Most points of a contour (one GPU invocation a point).
pub const MAX_POINTS: usize = 64;
/// Most iterations of one evolution.
pub const MAX_ITERATIONS: u32 = 1000;
/// Largest magnitude of a contour's axis position, rows and reach, px (so that no sum
/// overflows; points themselves may be anywhere, they are clamped into the frame).
pub const MAX_COORD: i32 = 1 << 20;
/// Largest weight (each is stored as an integer in 1/256 units).
pub const MAX_WEIGHT: f32 = 16.0;

/// The six weights of the energy (dimensionless, `0..=16`; they multiply terms scaled to
/// `0..=256`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SnakeWeights {
    /// Continuity: even spacing (α).
    pub alpha: f32,
    /// Curvature: bending (β).
    pub beta: f32,
    /// Fourth-order smoothness, against shrinking (θ).
    pub theta: f32,
    /// Attraction to the symmetry axis until a vertical edge is reached.
    pub axis: f32,
    /// Distance to the nearest vertical edge.
    pub distance: f32,
    /// Gradient magnitude (strong is cheap).
    pub gradient: f32,
}

impl SnakeWeights {
    /// The weights in 1/256 units, in the order alpha, beta, theta, axis, distance, gradient;
    /// an error names a weight that is NaN, infinite, negative or above [`MAX_WEIGHT`].
    pub fn q8(&self) -> Result<[u32; 6]> {
        let all = [
            ("alpha", self.alpha),
            ("beta", self.beta),
            ("theta", self.theta),
            ("axis", self.axis),
            ("distance", self.distance),
            ("gradient", self.gradient),
        ];
        let mut out = [0u32; 6];
        for (o, (name, w)) in out.iter_mut().zip(all) {
            if !w.is_finite() || !(0.0..=MAX_WEIGHT).contains(&w) {
                return Err(Error::invalid(
                    name,
                    format!("snake weight {w} must be finite and in 0..={MAX_WEIGHT}"),
                ));
            }
            *o = (w * 256.0).round() as u32;
        }
        Ok(out)
    }
}

/// How the snakes evolve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SnakeParams {
    /// The energy weights.
    pub weights: SnakeWeights,
    /// Neighbourhood radius: 1 (3x3) or 2 (5x5).
    pub radius: u32,
    /// Iteration cap (`1..=1000`; the GPU's loop bound: 1000 iterations of 64 points stay
    /// under llvmpipe's 65,535 loop trips an invocation).
    pub max_iterations: u32,
    /// An iteration moving fewer points than this ends the evolution (0: run to the cap).
    pub min_moved: u32,
    /// Least range of an external term in its neighbourhood before scaling (Williams and Shah
    /// use 5 on the gradient), in that term's units; `>= 1`.
    pub floor: u32,
}

impl Default for SnakeParams {
    /// The pedestrian settings, chosen on the synthetic street rig's design seed and the
    /// design half of PennFudan (see the pedestrians pipeline): α 1, β 0.5, θ 0.5, axis 1.5,
    /// edge distance 1, gradient 1.5; 3x3; 100 iterations; stop below 2 moves; floor 5.
    fn default() -> Self {
        SnakeParams {
            weights: SnakeWeights {
                alpha: 1.0,
                beta: 0.5,
                theta: 0.5,
                axis: 1.5,
                distance: 1.0,
                gradient: 1.5,
            },
            radius: 1,
            max_iterations: 100,
            min_moved: 2,
            floor: 5,
        }
    }
}

impl SnakeParams {
    /// Checks every field (naming the one at fault).
    pub fn validate(&self) -> Result<[u32; 6]> {
        if !(1..=2).contains(&self.radius) {
            return Err(Error::invalid(
                "radius",
                format!("{} must be 1 (3x3) or 2 (5x5)", self.radius),
            ));
        }
        if !(1..=MAX_ITERATIONS).contains(&self.max_iterations) {
            return Err(Error::invalid(
                "max_iterations",
                format!("{} must be in 1..={MAX_ITERATIONS}", self.max_iterations),
            ));
        }
        if self.floor == 0 {
            return Err(Error::invalid("floor", "must be >= 1"));
        }
        self.weights.q8()
    }
}

/// One closed contour and the axis it was initialised on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Contour {
    /// The points, pixels, in order around the contour.
    pub points: Vec<(i32, i32)>,
    /// Twice the axis column (half-pixel axes are exact), pixels.
    pub axis_x2: i32,
    /// First row of the axis segment.
    pub axis_top: i32,
    /// Last row of the axis segment (`>= axis_top`).
    pub axis_bottom: i32,
    /// How far out from the axis (px) the edge gate looks: a candidate is pulled toward the
    /// axis only while no vertical edge lies between `axis ± reach` and it on its row.
    pub reach: i32,
}

impl Contour {
    /// An ellipse of `n` points around `axis_x2 / 2`, half-width `half_w` and the rows `top
    /// ..= bottom`, starting at the top and going clockwise (on screen); the axis segment is
    /// the ellipse's vertical extent and the reach its half-width plus 2 px.
    pub fn ellipse(n: usize, axis_x2: i32, half_w: i32, top: i32, bottom: i32) -> Contour {
        let (cx, cy) = (axis_x2 as f64 / 2.0, (top + bottom) as f64 / 2.0);
        let (a, b) = (half_w.max(1) as f64, ((bottom - top).max(2) as f64) / 2.0);
        let points = (0..n)
            .map(|i| {
                let t = i as f64 / n as f64 * std::f64::consts::TAU;
                (
                    (cx + a * t.sin()).round() as i32,
                    (cy - b * t.cos()).round() as i32,
                )
            })
            .collect();
        Contour {
            points,
            axis_x2,
            axis_top: top,
            axis_bottom: bottom.max(top),
            reach: half_w.max(1) + 2,
        }
    }

    /// Checks the point count and the axis rows.
    pub fn validate(&self, index: usize) -> Result<()> {
        let n = self.points.len();
        if !(MIN_POINTS..=MAX_POINTS).contains(&n) {
            return Err(Error::invalid(
                "contours",
                format!("contour {index} has {n} points; {MIN_POINTS}..={MAX_POINTS} are needed"),
            ));
        }
        if self.axis_bottom < self.axis_top || self.reach < 0 {
            return Err(Error::invalid(
                "contours",
                format!("contour {index}: axis rows or reach out of order"),
            ));
        }
        let far = [self.axis_x2, self.axis_top, self.axis_bottom, self.reach]
            .iter()
            .any(|v| v.unsigned_abs() > MAX_COORD as u32);
        if far {
            return Err(Error::invalid(
                "contours",
                format!("contour {index}: axis or reach beyond +-{MAX_COORD} px"),
            ));
        }
        Ok(())
    }

    /// The bounding box `(x1, y1, x2, y2)` of the points, inclusive pixels.
    pub fn bbox(&self) -> (i32, i32, i32, i32) {
        let mut b = (i32::MAX, i32::MAX, i32::MIN, i32::MIN);
        for &(x, y) in &self.points {
            b = (b.0.min(x), b.1.min(y), b.2.max(x), b.3.max(y));
        }
        b
    }
}

/// The outcome of one contour's evolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SnakeStatus {
    /// Iterations run.
    pub iterations: u32,
    /// Points moved in the last iteration.
    pub moved: u32,
}

/// Floor of the square root of `v < 2³⁰`, exact (15 fixed steps, as the shader does).
pub fn isqrt(v: u32) -> u32 {
    let mut r = 0u32;
    let mut b = 1u32 << 14;
    while b > 0 {
        let t = r + b;
        if t * t <= v {
            r = t;
        }
        b >>= 1;
    }
    r
}

/// `min(isqrt(v), 255)` without a loop: 255 from `255²` up, below it the `f32` root's floor,
/// which is exact there (every `v < 2^16` is an `f32`, the root is correctly rounded, and
/// `sqrt(k² - 1)` lies more than `1 / 512` below `k <= 255`, far above an `f32` ulp; a test
/// compares every value).
#[inline(always)]
fn root_255(v: u32) -> u32 {
    if v >= 255 * 255 {
        255
    } else {
        (v as f32).sqrt() as u32
    }
}

/// Bits of a [`field`] word.
pub mod bits {
    /// `min((|gv| + |gh|) / 8, 255)`, bits 0..8.
    pub const MAG_SHIFT: u32 = 0;
    /// `min(floor(sqrt(d²)), 255)` to the nearest vertical edge, bits 8..16.
    pub const DIST_SHIFT: u32 = 8;
    /// Vertical-edge pixels at columns `0..=x` of the row (clamped to 65535), bits 16..32.
    pub const COUNT_SHIFT: u32 = 16;
}

/// The external field of the snakes, one `u32` a pixel (see [`bits`]): the gradient
/// magnitude of `gv` and `gh` (the x and y derivatives, e.g. Sobel 3x3), the distance to the
/// nearest vertical edge (`dist_sq`, squared px as [`crate::distance::distance_transform`]
/// of the edge mask gives it), and the running count of vertical-edge pixels (`|gv| > tv`)
/// along the row. The gradient term uses both components so that the top and bottom of a
/// contour hold on the head and the feet, where the edges are horizontal.
pub fn field(
    gv: &Image<i16>,
    gh: &Image<i16>,
    dist_sq: &Image<u32>,
    tv: i32,
) -> Result<Image<u32>> {
    ensure_not_empty("gv", gv)?;
    ensure_same_size("gh", gh.dimensions(), "gv", gv.dimensions())?;
    ensure_same_size("dist_sq", dist_sq.dimensions(), "gv", gv.dimensions())?;
    if tv < 0 {
        return Err(Error::invalid("tv", "threshold must be >= 0"));
    }
    let (w, h) = gv.dimensions();
    let mut out = Image::<u32>::new(w, h)?;
    let wu = w as usize;
    crate::par::row_bands(out.as_mut_slice(), wu, |y0, rows| {
        for (i, row) in rows.chunks_mut(wu).enumerate() {
            let y = (y0 + i) as u32;
            let (g, gy, d) = (gv.row(y), gh.row(y), dist_sq.row(y));
            let mut count = 0u32;
            for x in 0..wu {
                let a = (g[x] as i32).unsigned_abs();
                if a as i64 > tv as i64 {
                    count = (count + 1).min(65535);
                }
                let mag = ((a + (gy[x] as i32).unsigned_abs()) >> 3).min(255);
                let dist = root_255(d[x]);
                row[x] = mag | dist << bits::DIST_SHIFT | count << bits::COUNT_SHIFT;
            }
        }
    });
    Ok(out)
}

/// Edge pixels at columns `a..=b` of a row of the field (0 when `b < a`).
fn edges_between(row: &[u32], a: i32, b: i32) -> u32 {
    let w = row.len() as i32;
    let (a, b) = (a.max(0), b.min(w - 1));
    if b < a {
        return 0;
    }
    let at = |x: i32| row[x as usize] >> bits::COUNT_SHIFT;
    at(b) - if a > 0 { at(a - 1) } else { 0 }
}

/// `a² + b²` with each clamped to `±16383` first (so the sum fits in `u32`).
#[inline]
pub fn sq2(a: i32, b: i32) -> u32 {
    let (a, b) = (a.clamp(-16383, 16383), b.clamp(-16383, 16383));
    (a * a + b * b) as u32
}

/// The six raw terms of candidate `(x, y)` for point `i` (see the module table).
#[inline]
fn terms(
    f: &Image<u32>,
    c: &Contour,
    pts: &[(i32, i32)],
    i: usize,
    x: i32,
    y: i32,
    dbar16: u32,
) -> [u32; 6] {
    let n = pts.len();
    let at = |k: isize| pts[((i as isize + k).rem_euclid(n as isize)) as usize];
    let (pm2, pm1, pp1, pp2) = (at(-2), at(-1), at(1), at(2));
    let (dx, dy) = (x - pm1.0, y - pm1.1);
    let dist16 = isqrt(sq2(dx, dy).min(1 << 21) << 8);
    let cont = (dbar16 as i32 - dist16 as i32).unsigned_abs().pow(2);
    let kx = pm1.0 - 2 * x + pp1.0;
    let ky = pm1.1 - 2 * y + pp1.1;
    let curv = sq2(kx, ky);
    let fx = pm2.0 - 4 * pm1.0 + 6 * x - 4 * pp1.0 + pp2.0;
    let fy = pm2.1 - 4 * pm1.1 + 6 * y - 4 * pp1.1 + pp2.1;
    let fourth = sq2(fx, fy);
    let row = f.row(y as u32);
    let v = row[x as usize];
    let ax = c.axis_x2 >> 1;
    let blocked = if 2 * x < c.axis_x2 {
        edges_between(row, ax - c.reach, x) > 0
    } else {
        edges_between(row, x, ax + c.reach) > 0
    };
    let axis = if blocked {
        0
    } else {
        let over = (c.axis_top - y).max(y - c.axis_bottom).max(0);
        ((2 * x - c.axis_x2).unsigned_abs() + 2 * over as u32).min(4095)
    };
    let dist = (v >> bits::DIST_SHIFT) & 255;
    let grad = 255 - (v & 255);
    [cont, curv, fourth, axis, dist, grad]
}

/// Scales `e` in `lo..=hi` to `0..=256` over `max(hi - lo, floor)` (internal terms pass
/// `lo = 0`, `floor = 1`), shifting both right first where the range reaches 2²³.
#[inline]
pub fn scale(e: u32, lo: u32, hi: u32, floor: u32) -> u32 {
    let mut r = (hi - lo).max(floor);
    let mut v = e - lo;
    if r >= 1 << 23 {
        let s = 31 - r.leading_zeros() - 22;
        r >>= s;
        v >>= s;
    }
    (v * 256) / r.max(1)
}

/// Evolves one contour in place on a [`field`] image; returns its status.
pub fn evolve_one(f: &Image<u32>, c: &mut Contour, p: &SnakeParams, w8: &[u32; 6]) -> SnakeStatus {
    let (w, h) = (f.width() as i32, f.height() as i32);
    let n = c.points.len();
    let mut pts: Vec<(i32, i32)> = c
        .points
        .iter()
        .map(|&(x, y)| (x.clamp(0, w - 1), y.clamp(0, h - 1)))
        .collect();
    let r = p.radius as i32;
    let side = 2 * r + 1;
    let mut status = SnakeStatus {
        iterations: 0,
        moved: 0,
    };
    let mut cand: Vec<Option<[u32; 6]>> = vec![None; (side * side) as usize];
    for _ in 0..p.max_iterations {
        let mut sum = 0u32;
        for i in 0..n {
            let (a, b) = (pts[i], pts[(i + n - 1) % n]);
            let (dx, dy) = (a.0 - b.0, a.1 - b.1);
            sum += isqrt(sq2(dx, dy).min(1 << 21) << 8);
        }
        let dbar16 = sum / n as u32;
        let mut moved = 0u32;
        for i in 0..n {
            let (x0, y0) = pts[i];
            let mut lo = [u32::MAX; 6];
            let mut hi = [0u32; 6];
            for (k, slot) in cand.iter_mut().enumerate() {
                let (x, y) = (x0 + k as i32 % side - r, y0 + k as i32 / side - r);
                *slot = if x >= 0 && y >= 0 && x < w && y < h {
                    let t = terms(f, c, &pts, i, x, y, dbar16);
                    for j in 0..6 {
                        lo[j] = lo[j].min(t[j]);
                        hi[j] = hi[j].max(t[j]);
                    }
                    Some(t)
                } else {
                    None
                };
            }
            let centre = (side * side / 2) as usize;
            let mut best = (u32::MAX, usize::MAX);
            for (k, slot) in cand.iter().enumerate() {
                if let Some(t) = slot {
                    let mut e = 0u32;
                    for j in 0..6 {
                        let s = if j < 3 {
                            scale(t[j], 0, hi[j], 1)
                        } else {
                            scale(t[j], lo[j], hi[j], p.floor)
                        };
                        e += w8[j] * s;
                    }
                    let rank = if k == centre { 0 } else { k + 1 };
                    let key = (e << 5) | rank as u32;
                    if key < best.0 {
                        best = (key, k);
                    }
                }
            }
            let k = best.1 as i32;
            let np = (x0 + k % side - r, y0 + k / side - r);
            if np != pts[i] {
                moved += 1;
                pts[i] = np;
            }
        }
        status.iterations += 1;
        status.moved = moved;
        if moved < p.min_moved {
            break;
        }
    }
    c.points = pts;
    status
}

/// Checks the parameters and every contour; returns the weights in 1/256 units.
pub fn check_contours(contours: &[Contour], p: &SnakeParams) -> Result<[u32; 6]> {
    let w8 = p.validate()?;
    for (i, c) in contours.iter().enumerate() {
        c.validate(i)?;
    }
    Ok(w8)
}

/// Checks the inputs of [`evolve`].
pub fn check(f: &Image<u32>, contours: &[Contour], p: &SnakeParams) -> Result<[u32; 6]> {
    ensure_not_empty("field", f)?;
    check_contours(contours, p)
}

/// Evolves every contour (in parallel, one task a contour) on a [`field`] image. The
/// contours are left untouched when an argument is wrong.
pub fn evolve(
    f: &Image<u32>,
    contours: &mut [Contour],
    p: &SnakeParams,
) -> Result<Vec<SnakeStatus>> {
    let w8 = check(f, contours, p)?;
    let out = crate::par::map_items(contours, 1, |c| {
        let mut c = c.clone();
        let s = evolve_one(f, &mut c, p, &w8);
        (c.points, s)
    });
    Ok(contours
        .iter_mut()
        .zip(out)
        .map(|(c, (pts, s))| {
            c.points = pts;
            s
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_field_root_is_the_clamped_integer_root() {
        for v in (0..70_000u32).chain([1 << 29, (1 << 30) - 1, u32::MAX]) {
            assert_eq!(root_255(v), isqrt(v.min(1 << 29)).min(255), "{v}");
        }
    }

    #[test]
    fn isqrt_is_the_floor_root() {
        for v in (0..1u32 << 20).chain([(1 << 30) - 1, 1 << 29, 12345678]) {
            let r = isqrt(v) as u64;
            assert!(r * r <= v as u64 && (r + 1) * (r + 1) > v as u64, "{v}");
        }
    }

    #[test]
    fn a_wide_ellipse_closes_on_a_bar() {
        // A bright bar (columns 40..60) on a dark frame: the snake starts wide and ends on
        // the bar's vertical edges.
        let img = Image::<u8>::from_fn(100, 80, |x, y| {
            if (40..60).contains(&x) && (10..70).contains(&y) {
                200
            } else {
                20
            }
        })
        .unwrap();
        let gv = crate::filter::sobel(&img, 1, 0, 3, crate::Border::Reflect101).unwrap();
        let gh = crate::filter::sobel(&img, 0, 1, 3, crate::Border::Reflect101).unwrap();
        let edges = crate::distance::threshold_abs(&gv, 100).unwrap();
        let d = crate::distance::distance_transform(&edges).unwrap();
        let f = field(&gv, &gh, &d, 100).unwrap();
        let mut c = vec![Contour::ellipse(32, 99, 30, 8, 72)];
        let s = evolve(&f, &mut c, &SnakeParams::default()).unwrap();
        assert!(s[0].iterations >= 2);
        let b = c[0].bbox();
        assert!(
            (37..=42).contains(&b.0) && (57..=62).contains(&b.2),
            "{b:?}"
        );
        let bad = SnakeParams {
            weights: SnakeWeights {
                alpha: f32::NAN,
                ..SnakeParams::default().weights
            },
            ..SnakeParams::default()
        };
        let before = c.clone();
        assert!(evolve(&f, &mut c, &bad).is_err());
        assert_eq!(c, before);
    }
}
