//! The energy of IVVI's vehicle model (seed 002, Section 5) for a whole population of
//! individuals, in integers and fixed point so that every backend gives the same bits.
//!
//! # The model
//! An [`Individual`] `(x, y, w, h, t, m, roof)`: the box spans columns `x ..= x + w` and rows
//! `y ..= y + h`; the windshield is row `y + t`, the bumper row `y + m` (`0 < t < m < h`); the
//! roof is the top edge narrowed by `roof` px on each side (`0 <= 2 roof < w`), i.e. the top
//! edge is the segment `x + roof ..= x + w - roof` of row `y` — the roof angle is
//! `atan(t / roof)` (90° for `roof = 0`). Individuals outside the image or breaking these
//! bounds get [`INVALID_ENERGY`].
//!
//! # The terms (all `u32` in Q16, `ratio(a, b)` = `floor(65536 a / b)` by integer division)
//! With the input images of [`EnergyMaps`] (`sv`, `sh` are symmetry accumulators with the
//! axis `(xi + xj) / 2` at index `xi + xj`, so the box's axis `x + w / 2` is index `2x + w`):
//! - symmetry `E_Sim = (E_SV + E_SH) / 2`, `E_SV = ratio(Σ_j sv(j, 2x + w), h + 1)`,
//!   `E_SH = ratio(Σ_j sh(j, 2x + w), 4 (w + 1))`, over rows `j = y ..= y + h`;
//! - gradient `E_G = (E_GV + E_GH) / 2`, `E_GV = ratio(Σ_j gv(x, j) + gv(x + w, j), 255 * 2 (h + 1))`,
//!   `E_GH = ratio(Σ gh over the roof segment of row y and columns x ..= x + w of rows
//!   y + t, y + m, y + h, 255 * the number of those pixels)` (mean strengths over 255, in
//!   [0, 1] like the shadow term);
//! - distance `E_D` the same over `dv`, `dh`;
//! - shadow `E_SOM = 65536 - ratio(Σ gray over x ..= x + w, y + m ..= y + h, 255 A)`, `A` the
//!   box's pixel count (1 for a black underside, 0 for a white one);
//! - shadow contrast `E_SC` (ours, not the paper's): how much darker the bumper band
//!   `y + m ..= y + h` is than the road strip just below the box, rows
//!   `y + h + 1 ..= min(y + h + d, H - 1)` with `d = max(1, h / 8)`, both over columns
//!   `x ..= x + w`: `max(0, mean_below - mean_band) / 255` with the means in Q16
//!   (`ratio(sum, count)`); 0 when the box touches the image's bottom row. A dark tree or
//!   wall has no bright road under it; a vehicle does;
//! - sides `E_SIDES` (ours): the weaker of the two sides' mean vertical strengths,
//!   `min(ratio(Σ_j gv(x, j), 255 (h + 1)), ratio(Σ_j gv(x + w, j), 255 (h + 1)))`: a
//!   vehicle has both sides, a building's edge or a pole one;
//! - `E = -(kA E_Sim + kB E_G + kC E_D + kD E_SOM + kE E_SC + kF E_SIDES)` with
//!   the weights in Q16
//!   ([`Weights::to_q16`]): an `i64` in Q32 ([`to_f64`]). Halvings round down.
//!
//! Line and box sums come from prefix tables ([`Tables`]: column prefix sums of `gv`, `dv`,
//! `sv`, `sh`, row prefix sums of `gh`, `dh`, the integral image of `gray`; wrapping `u32`,
//! exact differences), so one energy costs O(1) whatever the box size.

use crate::error::{Error, Result};
use crate::image::{ensure_not_empty, Image};

/// The energy of an individual that breaks the model's bounds or leaves the image.
pub const INVALID_ENERGY: i64 = i64::MAX;

/// The images the energy reads. `gray`, `gv`, `gh`, `dv`, `dh` are `W x H`; `sv` and `sh`
/// are the symmetry accumulators of the symmetry family, `(2 W - 1) x H`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EnergyMaps {
    /// The grey frame.
    pub gray: Image<u8>,
    /// Strength of vertical edges (e.g. `|Sobel dx|` scaled to 8 bits).
    pub gv: Image<u8>,
    /// Strength of horizontal edges.
    pub gh: Image<u8>,
    /// The emphasised distance to vertical edges (the distance family's LUT image).
    pub dv: Image<u8>,
    /// The emphasised distance to horizontal edges.
    pub dh: Image<u8>,
    /// Symmetry votes of vertical edges per row and half-pixel axis.
    pub sv: Image<u32>,
    /// Symmetry votes of horizontal edges.
    pub sh: Image<u32>,
}

impl EnergyMaps {
    /// Checks the sizes; returns `(W, H)`.
    pub fn check(&self) -> Result<(u32, u32)> {
        ensure_not_empty("gray", &self.gray)?;
        let (w, h) = self.gray.dimensions();
        for (arg, d) in [
            ("gv", self.gv.dimensions()),
            ("gh", self.gh.dimensions()),
            ("dv", self.dv.dimensions()),
            ("dh", self.dh.dimensions()),
        ] {
            if d != (w, h) {
                return Err(Error::invalid(
                    arg,
                    format!("is {}x{}, gray is {w}x{h}", d.0, d.1),
                ));
            }
        }
        for (arg, d) in [("sv", self.sv.dimensions()), ("sh", self.sh.dimensions())] {
            if d != (2 * w - 1, h) {
                return Err(Error::invalid(
                    arg,
                    format!(
                        "is {}x{}, expected {}x{h} (2 W - 1 axes)",
                        d.0,
                        d.1,
                        2 * w - 1
                    ),
                ));
            }
        }
        Ok((w, h))
    }
}

/// The 8-bit edge strength of a Sobel response the maps use: `min(255, |s| / 4)`.
pub fn edge_strength(s: &Image<i16>) -> Result<Image<u8>> {
    ensure_not_empty("s", s)?;
    Image::from_vec(
        s.width(),
        s.height(),
        s.as_slice()
            .iter()
            .map(|&v| (v.unsigned_abs() / 4).min(255) as u8)
            .collect(),
    )
}

/// One individual of the vehicle model (pixels; see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Individual {
    /// Left column.
    pub x: i32,
    /// Top row.
    pub y: i32,
    /// Width (the box spans `w + 1` columns).
    pub w: i32,
    /// Height (the box spans `h + 1` rows).
    pub h: i32,
    /// Windshield row below the top.
    pub t: i32,
    /// Bumper row below the top.
    pub m: i32,
    /// Roof inset on each side of the top edge.
    pub roof: i32,
}

impl Individual {
    /// The seven parameters in order, as the GPU reads them.
    pub fn words(&self) -> [u32; 8] {
        let i = |v: i32| v as u32;
        [
            i(self.x),
            i(self.y),
            i(self.w),
            i(self.h),
            i(self.t),
            i(self.m),
            i(self.roof),
            0,
        ]
    }

    /// True when the individual satisfies the model's bounds inside a `width x height` image.
    pub fn is_valid(&self, width: u32, height: u32) -> bool {
        let (wi, hi) = (width as i64, height as i64);
        let s = *self;
        s.x >= 0
            && s.y >= 0
            && s.w >= 2
            && s.h >= 2
            && (s.x as i64 + s.w as i64) < wi
            && (s.y as i64 + s.h as i64) < hi
            && s.t > 0
            && s.t < s.m
            && s.m < s.h
            && s.roof >= 0
            && 2 * (s.roof as i64) < s.w as i64
    }
}

/// The energy weights.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weights {
    /// Symmetry weight kA.
    pub k_sim: f64,
    /// Gradient weight kB.
    pub k_grad: f64,
    /// Distance weight kC.
    pub k_dist: f64,
    /// Shadow weight kD.
    pub k_shadow: f64,
    /// Shadow-contrast weight kE (ours; 0 gives the paper's energy).
    pub k_contrast: f64,
    /// Sides weight kF (ours; 0 gives the paper's energy).
    pub k_sides: f64,
}

impl Default for Weights {
    fn default() -> Self {
        Weights {
            k_sim: 1.0,
            k_grad: 1.0,
            k_dist: 1.0,
            k_shadow: 1.0,
            k_contrast: 0.0,
            k_sides: 0.0,
        }
    }
}

impl Weights {
    /// The weights in Q16 (`round(k * 65536)`): each finite with `|k| <= 1024` (so that the
    /// `i64` energy cannot overflow); zero weights are allowed (that term drops out).
    pub fn to_q16(&self) -> Result<[i32; 6]> {
        let mut out = [0i32; 6];
        for (o, (arg, k)) in out.iter_mut().zip([
            ("k_sim", self.k_sim),
            ("k_grad", self.k_grad),
            ("k_dist", self.k_dist),
            ("k_shadow", self.k_shadow),
            ("k_contrast", self.k_contrast),
            ("k_sides", self.k_sides),
        ]) {
            if !k.is_finite() || k.abs() > 1024.0 {
                return Err(Error::invalid(
                    arg,
                    format!("must be finite with |k| <= 1024, got {k}"),
                ));
            }
            *o = (k * 65536.0).round() as i32;
        }
        Ok(out)
    }
}

/// An energy (Q32) as a float.
pub fn to_f64(e: i64) -> f64 {
    e as f64 / 4_294_967_296.0
}

/// `floor(65536 a / b)` for `0 < b < 2^31`, saturating at `u32::MAX` (the GPU computes the
/// same in 16 fixed steps of long division).
pub fn ratio(a: u32, b: u32) -> u32 {
    // The GPU has no 64-bit integers and long-divides in 16 steps; one u64 division gives the
    // same floor (tested below against the definition).
    (((a as u64) << 16) / b as u64).min(u32::MAX as u64) as u32
}

/// The prefix tables of the module docs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Tables {
    w: usize,
    h: usize,
    /// Column prefix sums, `(H + 1) x W`: `gv`, `dv`.
    cgv: Vec<u32>,
    cdv: Vec<u32>,
    /// Column prefix sums, `(H + 1) x (2W - 1)`: `sv`, `sh`.
    csv: Vec<u32>,
    csh: Vec<u32>,
    /// Row prefix sums, `H x (W + 1)`: `gh`, `dh`.
    rgh: Vec<u32>,
    rdh: Vec<u32>,
    /// Integral image, `(H + 1) x (W + 1)`.
    ii: Vec<u32>,
}

fn column_prefix<T: Copy + Into<u32>>(src: &[T], w: usize, h: usize) -> Vec<u32> {
    let mut out = vec![0u32; (h + 1) * w];
    for y in 0..h {
        for x in 0..w {
            out[(y + 1) * w + x] = out[y * w + x].wrapping_add(src[y * w + x].into());
        }
    }
    out
}

fn row_prefix(src: &[u8], w: usize, h: usize) -> Vec<u32> {
    let mut out = vec![0u32; h * (w + 1)];
    for y in 0..h {
        for x in 0..w {
            out[y * (w + 1) + x + 1] = out[y * (w + 1) + x].wrapping_add(src[y * w + x] as u32);
        }
    }
    out
}

impl Tables {
    /// Builds the tables of `maps`.
    pub fn new(maps: &EnergyMaps) -> Result<Tables> {
        let (w, h) = maps.check()?;
        let (w, h) = (w as usize, h as usize);
        // The symmetry tables (the largest) beside the others on the current pool; each table
        // is computed whole by one thread, so the result does not depend on the threads.
        let ((csv, csh), (cgv, cdv, rgh, rdh, ii)) = crate::par::join(
            || {
                (
                    column_prefix(maps.sv.as_slice(), 2 * w - 1, h),
                    column_prefix(maps.sh.as_slice(), 2 * w - 1, h),
                )
            },
            || {
                let rows = row_prefix(maps.gray.as_slice(), w, h);
                (
                    column_prefix(maps.gv.as_slice(), w, h),
                    column_prefix(maps.dv.as_slice(), w, h),
                    row_prefix(maps.gh.as_slice(), w, h),
                    row_prefix(maps.dh.as_slice(), w, h),
                    column_prefix(&rows, w + 1, h),
                )
            },
        );
        Ok(Tables {
            w,
            h,
            cgv,
            cdv,
            csv,
            csh,
            rgh,
            rdh,
            ii,
        })
    }

    /// `(W, H)`.
    pub fn dimensions(&self) -> (u32, u32) {
        (self.w as u32, self.h as u32)
    }

    /// The tables as the GPU lays them out, one after the other: `cgv, cdv, csv, csh, rgh,
    /// rdh, ii`.
    pub fn words(&self) -> Vec<u32> {
        [
            &self.cgv, &self.cdv, &self.csv, &self.csh, &self.rgh, &self.rdh, &self.ii,
        ]
        .iter()
        .flat_map(|v| v.iter().copied())
        .collect()
    }

    /// The energies of a population (weights `k` from [`Weights::to_q16`]). Large
    /// populations (exhaustive grids) share out over the current thread pool; each
    /// energy is independent, so the result is the same for any thread count.
    pub fn energies(&self, pop: &[Individual], k: &[i32; 6]) -> Vec<i64> {
        crate::par::map_items(pop, 4096, |i| self.energy(i, k))
    }

    /// The energy of one individual (Q32; see the module docs).
    pub fn energy(&self, ind: &Individual, k: &[i32; 6]) -> i64 {
        if !ind.is_valid(self.w as u32, self.h as u32) {
            return INVALID_ENERGY;
        }
        let (w, sw) = (self.w, 2 * self.w - 1);
        let (x, y, bw, bh) = (
            ind.x as usize,
            ind.y as usize,
            ind.w as usize,
            ind.h as usize,
        );
        let (t, m, r) = (ind.t as usize, ind.m as usize, ind.roof as usize);
        let col = |tab: &[u32], stride: usize, c: usize, y0: usize, y1: usize| {
            tab[(y1 + 1) * stride + c].wrapping_sub(tab[y0 * stride + c])
        };
        let row = |tab: &[u32], yy: usize, x0: usize, x1: usize| {
            tab[yy * (w + 1) + x1 + 1].wrapping_sub(tab[yy * (w + 1) + x0])
        };
        let axis = 2 * x + bw;
        let e_sv = ratio(col(&self.csv, sw, axis, y, y + bh), (bh + 1) as u32);
        let e_sh = ratio(col(&self.csh, sw, axis, y, y + bh), 4 * (bw + 1) as u32);
        let vert =
            |tab: &[u32]| col(tab, w, x, y, y + bh).wrapping_add(col(tab, w, x + bw, y, y + bh));
        let horiz = |tab: &[u32]| {
            row(tab, y, x + r, x + bw - r)
                .wrapping_add(row(tab, y + t, x, x + bw))
                .wrapping_add(row(tab, y + m, x, x + bw))
                .wrapping_add(row(tab, y + bh, x, x + bw))
        };
        // Means of 8-bit strengths, divided by 255: the terms lie in [0, 1] as E_SOM does.
        let n_v = 255 * 2 * (bh + 1) as u32;
        let n_h = 255 * ((bw - 2 * r + 1) as u32 + 3 * (bw + 1) as u32);
        let (gv_l, gv_r) = (
            col(&self.cgv, w, x, y, y + bh),
            col(&self.cgv, w, x + bw, y, y + bh),
        );
        let e_gv = ratio(gv_l.wrapping_add(gv_r), n_v);
        let e_gh = ratio(horiz(&self.rgh), n_h);
        let e_dv = ratio(vert(&self.cdv), n_v);
        let e_dh = ratio(horiz(&self.rdh), n_h);
        // The grey sum over columns x ..= x + w of rows y0 .. y1.
        let x1 = x + bw + 1;
        let rect = |y0: usize, y1: usize| {
            self.ii[y1 * (w + 1) + x1]
                .wrapping_sub(self.ii[y0 * (w + 1) + x1])
                .wrapping_sub(self.ii[y1 * (w + 1) + x])
                .wrapping_add(self.ii[y0 * (w + 1) + x])
        };
        let s = rect(y + m, y + bh + 1);
        let area = ((bw + 1) * (bh - m + 1)) as u32;
        let mean = ratio(s, area); // Q16, at most 255 << 16
        let e_som = 65536 - mean / 255;
        // The road strip below the box.
        let (hh, d) = (self.h, (bh / 8).max(1));
        let e_sc = if y + bh + 1 < hh {
            let (b0, b1) = (y + bh + 1, (y + bh + d).min(hh - 1) + 1);
            let below = ratio(rect(b0, b1), ((bw + 1) * (b1 - b0)) as u32);
            below.saturating_sub(mean) / 255
        } else {
            0
        };
        let half = |a: u32, b: u32| ((a as u64 + b as u64) >> 1) as u32;
        let n_side = 255 * (bh + 1) as u32;
        let e_sides = ratio(gv_l, n_side).min(ratio(gv_r, n_side));
        let terms = [
            half(e_sv, e_sh),
            half(e_gv, e_gh),
            half(e_dv, e_dh),
            e_som.min(65536),
            e_sc.min(65536),
            e_sides.min(65536),
        ];
        let sum: i64 = terms
            .iter()
            .zip(k)
            .map(|(&term, &kk)| kk as i64 * term as i64)
            .sum();
        -sum
    }
}

/// The energies of a population (see the module docs).
pub fn energies(maps: &EnergyMaps, pop: &[Individual], weights: &Weights) -> Result<Vec<i64>> {
    if pop.is_empty() {
        return Err(Error::invalid("pop", "the population is empty"));
    }
    let k = weights.to_q16()?;
    Ok(Tables::new(maps)?.energies(pop, &k))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ratio_is_the_gpus_long_division() {
        // The shader's algorithm: the integer quotient, then 16 steps of long division.
        fn long_division(a: u32, b: u32) -> u32 {
            let q = a / b;
            if q >= 1 << 16 {
                return u32::MAX;
            }
            let (mut rem, mut frac) = (a % b, 0u32);
            for _ in 0..16 {
                rem <<= 1;
                frac <<= 1;
                if rem >= b {
                    rem -= b;
                    frac |= 1;
                }
            }
            (q << 16) | frac
        }
        let mut cases = vec![
            (0u32, 1u32),
            (1, 3),
            (7, 7),
            (123_456, 789),
            (u32::MAX, 1 << 30),
            (5, 2_000_000_000),
            (65535, 1),
            (65536, 1),
            ((1 << 31) - 1, (1 << 31) - 1),
        ];
        // A fixed xorshift sequence over the whole domain (0 < b < 2^31), small and large.
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..200_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let a = (x >> 32) as u32 >> (x as u32 % 32);
            let b = ((x as u32 >> 1) >> ((x >> 8) as u32 % 31)).max(1);
            cases.push((a, b));
        }
        for (a, b) in cases {
            assert_eq!(ratio(a, b), long_division(a, b), "{a}/{b}");
        }
    }

    #[test]
    fn a_dark_underside_with_edges_scores_lower() {
        let (w, h) = (40u32, 30u32);
        let mut maps = EnergyMaps {
            gray: Image::filled(w, h, 200).unwrap(),
            gv: Image::filled(w, h, 0).unwrap(),
            gh: Image::filled(w, h, 0).unwrap(),
            dv: Image::filled(w, h, 0).unwrap(),
            dh: Image::filled(w, h, 0).unwrap(),
            sv: Image::filled(2 * w - 1, h, 0).unwrap(),
            sh: Image::filled(2 * w - 1, h, 0).unwrap(),
        };
        let car = Individual {
            x: 10,
            y: 5,
            w: 20,
            h: 16,
            t: 5,
            m: 12,
            roof: 3,
        };
        for y in 17..=21 {
            for x in 10..=30 {
                maps.gray.set(x, y, 10);
            }
        }
        for y in 5..=21 {
            maps.gv.set(10, y, 250);
            maps.gv.set(30, y, 250);
            maps.sv.set(2 * 10 + 20, y, 3);
        }
        let k = Weights::default().to_q16().unwrap();
        let t = Tables::new(&maps).unwrap();
        let good = t.energy(&car, &k);
        let off = t.energy(&Individual { x: 2, ..car }, &k);
        assert!(good < off, "{good} vs {off}");
        assert_eq!(t.energy(&Individual { m: 16, ..car }, &k), INVALID_ENERGY);
        assert_eq!(t.energy(&Individual { x: 25, ..car }, &k), INVALID_ENERGY);
    }
}
