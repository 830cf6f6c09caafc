//! Symmetry accumulators (IVVI): pairs of edge pixels on a row vote for the axis half-way
//! between them. The CPU reference of `shaders/symmetry.wgsl`.
//!
//! Inputs are Sobel responses as `i16` images: `gv`, the response to **vertical** edges (the x
//! derivative, `sobel(dx = 1, dy = 0)`), and `gh`, the response to **horizontal** edges (the y
//! derivative). A pixel is selected for the vertical-edge accumulator `Sv` when `|gv| > tv`
//! (in [`Selection::Vehicle`] mode only if also `|gh| <= th`: high in one component, low in the
//! other), and for the horizontal-edge accumulator `Sh` when `|gh| > th` (vehicle mode: and
//! `|gv| <= tv`). On each row every pair of selected pixels `xi > xj` with
//! `d_min < xi - xj < d_max` adds one vote at index `xi + xj` (the axis `(xi + xj) / 2`, so
//! half-pixel axes are exact). Cost: `W (d_max - d_min)` per row, whatever the edge count.

use crate::error::{Error, Result};
use crate::image::{ensure_not_empty, Image};

/// Which pixels vote.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Selection {
    /// Vertical edges: `|gv| > tv` (pedestrians: the `Sv` accumulator).
    Vertical,
    /// Horizontal edges: `|gh| > th` (the `Sh` accumulator).
    Horizontal,
    /// Vehicles: vertical edges with a weak horizontal component (`|gv| > tv, |gh| <= th`) for
    /// `Sv`, and the converse for `Sh`.
    Vehicle,
    /// Mirror pairs of vertical edges: `|gv| > tv` at both pixels and `gv` of opposite signs
    /// (a mirror-symmetric intensity profile has mirrored x derivatives), so a pair across a
    /// body votes and most pairs of unrelated texture edges do not (pedestrians).
    Mirror,
}

/// Which accumulator of a [`Selection::Vehicle`] selection (ignored otherwise).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EdgeKind {
    /// `Sv`, from vertical edges.
    Vertical,
    /// `Sh`, from horizontal edges.
    Horizontal,
}

/// Parameters of the symmetry accumulator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SymmetryParams {
    /// Which pixels vote.
    pub mode: Selection,
    /// For [`Selection::Vehicle`], which accumulator (`Sv` or `Sh`).
    pub kind: EdgeKind,
    /// Threshold on `|gv|` (>= 0).
    pub tv: i32,
    /// Threshold on `|gh|` (>= 0).
    pub th: i32,
    /// Pairs closer than this do not vote (exclusive), pixels.
    pub d_min: u32,
    /// Pairs this far apart or more do not vote (exclusive), pixels; `d_min < d_max <= width`.
    pub d_max: u32,
}

impl SymmetryParams {
    /// Checks the thresholds and the distance range against an image `width` px wide.
    pub fn validate(&self, width: u32) -> Result<()> {
        if self.tv < 0 || self.th < 0 {
            return Err(Error::invalid("tv, th", "thresholds must be >= 0"));
        }
        if self.d_min >= self.d_max {
            return Err(Error::invalid(
                "d_min",
                format!("d_min {} must be below d_max {}", self.d_min, self.d_max),
            ));
        }
        if self.d_max > width {
            return Err(Error::invalid(
                "d_max",
                format!("{} exceeds the image width {width}", self.d_max),
            ));
        }
        Ok(())
    }

    /// The selection code of the shader: 0 vertical, 1 horizontal, 2 vehicle-Sv, 3 vehicle-Sh,
    /// 4 mirror.
    pub fn code(&self) -> u32 {
        match (self.mode, self.kind) {
            (Selection::Vertical, _) => 0,
            (Selection::Mirror, _) => 4,
            (Selection::Horizontal, _) => 1,
            (Selection::Vehicle, EdgeKind::Vertical) => 2,
            (Selection::Vehicle, EdgeKind::Horizontal) => 3,
        }
    }

    /// Whether a pixel with responses `gv`, `gh` votes.
    #[inline]
    pub fn selects(&self, gv: i16, gh: i16) -> bool {
        let (v, h) = ((gv as i32).abs(), (gh as i32).abs());
        match self.code() {
            0 | 4 => v > self.tv,
            1 => h > self.th,
            2 => v > self.tv && h <= self.th,
            _ => h > self.th && v <= self.tv,
        }
    }
}

fn check(gv: &Image<i16>, gh: &Image<i16>, p: &SymmetryParams) -> Result<()> {
    ensure_not_empty("gv", gv)?;
    crate::image::ensure_same_size("gh", gh.dimensions(), "gv", gv.dimensions())?;
    p.validate(gv.width())
}

/// The per-row accumulator: `2 W - 1` wide (index `xi + xj`), one row per image row.
pub fn symmetry_accumulate(
    gv: &Image<i16>,
    gh: &Image<i16>,
    p: &SymmetryParams,
) -> Result<Image<u32>> {
    check(gv, gh, p)?;
    let (w, h) = gv.dimensions();
    let aw = 2 * w - 1;
    let mut acc = Image::<u32>::new(aw, h)?;
    // 0: not selected; otherwise the sign of gv in mirror mode (1 in the others), and a pair
    // votes when its two entries are non-zero and, in mirror mode, differ.
    let mirror = p.code() == 4;
    let mut sel = vec![0i8; w as usize];
    for y in 0..h {
        for (x, s) in sel.iter_mut().enumerate() {
            let g = gv.row(y)[x];
            *s = if !p.selects(g, gh.row(y)[x]) {
                0
            } else if mirror && g < 0 {
                -1
            } else {
                1
            };
        }
        let row = acc.row_mut(y);
        for xi in 0..w as usize {
            let si = sel[xi];
            if si == 0 {
                continue;
            }
            for d in p.d_min as usize + 1..p.d_max as usize {
                if d > xi {
                    break;
                }
                let sj = sel[xi - d];
                if sj != 0 && (!mirror || sj != si) {
                    row[2 * xi - d] += 1;
                }
            }
        }
    }
    Ok(acc)
}

/// The first and last row that voted at an axis index (`u32::MAX, 0` where none did).
pub type RowSpan = (u32, u32);

/// The column histogram `S(k)` over rows `rows` of an accumulator, with, for each `k`, the
/// first and last row that voted there (`u32::MAX, 0` where none did).
pub fn histogram(acc: &Image<u32>, rows: std::ops::Range<u32>) -> Result<(Vec<u32>, Vec<RowSpan>)> {
    if rows.start >= rows.end || rows.end > acc.height() {
        return Err(Error::invalid(
            "rows",
            format!("{rows:?} is empty or beyond {} rows", acc.height()),
        ));
    }
    let aw = acc.width() as usize;
    let mut s = vec![0u32; aw];
    let mut span = vec![(u32::MAX, 0u32); aw];
    for y in rows {
        for (k, &v) in acc.row(y).iter().enumerate() {
            if v > 0 {
                s[k] += v;
                span[k].0 = span[k].0.min(y);
                span[k].1 = span[k].1.max(y);
            }
        }
    }
    Ok((s, span))
}

/// A symmetry axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Axis {
    /// Axis position, pixels (a multiple of 0.5).
    pub x: f64,
    /// Index `xi + xj` in the accumulator.
    pub k: u32,
    /// Votes summed over the rows.
    pub votes: u32,
    /// First row that voted.
    pub y_min: u32,
    /// Last row that voted.
    pub y_max: u32,
}

/// Axes: local maxima of `S` (plateaus resolved by index) within `nms_radius` indices, at or
/// above `threshold` votes; order votes descending, then position.
pub fn axes(
    s: &[u32],
    span: &[(u32, u32)],
    threshold: u32,
    nms_radius: u32,
    max_axes: usize,
) -> Vec<Axis> {
    let n = s.len();
    let r = nms_radius as usize;
    let mut out: Vec<Axis> = (0..n)
        .filter(|&k| {
            let v = s[k];
            v >= threshold.max(1)
                && (k.saturating_sub(r)..k).all(|j| s[j] < v)
                && (k + 1..(k + r + 1).min(n)).all(|j| s[j] <= v)
        })
        .map(|k| Axis {
            x: k as f64 / 2.0,
            k: k as u32,
            votes: s[k],
            y_min: span[k].0,
            y_max: span[k].1,
        })
        .collect();
    out.sort_by(|a, b| b.votes.cmp(&a.votes).then(a.k.cmp(&b.k)));
    out.truncate(max_axes);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_columns_vote_for_their_middle() {
        let gv = Image::from_fn(40, 10, |x, _| if x == 10 || x == 25 { 100 } else { 0 }).unwrap();
        let gh = Image::<i16>::new(40, 10).unwrap();
        let p = SymmetryParams {
            mode: Selection::Vertical,
            kind: EdgeKind::Vertical,
            tv: 50,
            th: 50,
            d_min: 2,
            d_max: 30,
        };
        let acc = symmetry_accumulate(&gv, &gh, &p).unwrap();
        let (s, span) = histogram(&acc, 0..10).unwrap();
        let a = axes(&s, &span, 1, 2, 5);
        assert_eq!(a.len(), 1);
        assert_eq!(
            (a[0].x, a[0].votes, a[0].y_min, a[0].y_max),
            (17.5, 10, 0, 9)
        );
        let far = SymmetryParams { d_max: 15, ..p };
        assert!(symmetry_accumulate(&gv, &gh, &far)
            .unwrap()
            .as_slice()
            .iter()
            .all(|&v| v == 0));
        // Mirror pairs: the same two columns vote only with opposite signs.
        let mirror = SymmetryParams {
            mode: Selection::Mirror,
            ..p
        };
        assert!(symmetry_accumulate(&gv, &gh, &mirror)
            .unwrap()
            .as_slice()
            .iter()
            .all(|&v| v == 0));
        let opposite = Image::from_fn(40, 10, |x, _| match x {
            10 => 100,
            25 => -100,
            _ => 0,
        })
        .unwrap();
        let acc = symmetry_accumulate(&opposite, &gh, &mirror).unwrap();
        assert_eq!(acc.row(3)[35], 1);
        assert!(symmetry_accumulate(&gv, &gh, &SymmetryParams { d_min: 30, ..p }).is_err());
        assert!(symmetry_accumulate(&gv, &gh, &SymmetryParams { d_max: 41, ..p }).is_err());
        assert!(symmetry_accumulate(&gv, &gh, &SymmetryParams { tv: -1, ..p }).is_err());
    }
}
