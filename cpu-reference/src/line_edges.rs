//! PISALA's row scan: per image row, the edge pairs (a rising then a falling transition) of a
//! bright line on a dark background whose separation matches the expected line width on that
//! row. The input is the output of background compensation
//! ([`crate::morphology::background_compensation`]), where a dark painted line comes out
//! bright on black.
//!
//! # Definition (identical on every backend)
//! For row `y` with responses `c(x)`:
//! 1. a *run* is a maximal interval `x0 ..= x1` with `c(x) > floor`; runs that touch the
//!    image's left or right border are dropped (their width is cut);
//! 2. with `p` the run's peak, the edges are where the response crosses half the peak
//!    (`2 c = p`), interpolated linearly between pixels to 1/16 px
//!    ([`SUBPIXEL`]; integer division, rounding down): the left edge between the first pixel
//!    of the run with `2 c >= p` and its left neighbour, the right edge between the last such
//!    pixel and its right neighbour. Pixel centres are at integer `x`, so a sharp step
//!    between pixels `i - 1` and `i` is found at `i - 1/2`;
//! 3. the pair is kept when its width (right - left, 1/16 px) lies within the row's window
//!    `[lo, hi]` of the [`WidthTable`] (a row with `lo > hi` is disabled);
//! 4. the pair's *strength* is the sum of `c` over the run; each row keeps its
//!    [`MAX_CANDIDATES`] strongest pairs, strongest first (ties: leftmost first).
//!
//! The result is an `Image<u32>` of [`WORDS_PER_ROW`] words a row: the count, then
//! `(left, right, strength)` for each kept pair, zeros after the last.
//!
//! # Column scan
//! [`line_edges_columns`] applies the same definition down every column (`left` is then the top
//! edge, `right` the bottom edge, both in 1/16 px of the row coordinate), with one
//! difference: the window is that of the row at the pair's centre,
//! `table.rows[(left + right) / 32]`, since a line's vertical thickness depends on the row
//! where a column crosses it, not on the column. Its output has one line of
//! [`WORDS_PER_ROW`] words a column. A near-horizontal line crosses few rows over long runs
//! but every column over a short one, so the columns measure it as the rows measure a
//! near-vertical line.

use crate::error::{Error, Result};
use crate::image::Image;

/// Edge positions are in 1/16 px.
pub const SUBPIXEL: u32 = 16;
/// Pairs kept a row.
pub const MAX_CANDIDATES: usize = 4;
/// Words a row in the raw output: the count, then three words a pair.
pub const WORDS_PER_ROW: u32 = 1 + 3 * MAX_CANDIDATES as u32;

/// The accepted width window of every row, in 1/16 px (see the module docs).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WidthTable {
    /// `(lo, hi)` a row, 1/16 px; `lo > hi` disables the row.
    pub rows: Vec<(u32, u32)>,
}

impl WidthTable {
    /// A table for `height` rows that accepts every width from `lo` to `hi` (1/16 px).
    pub fn uniform(height: u32, lo: u32, hi: u32) -> WidthTable {
        WidthTable {
            rows: vec![(lo, hi); height as usize],
        }
    }

    /// The `2 x height` `u32` image the GPU reads: `lo, hi` a row.
    pub fn to_image(&self) -> Result<Image<u32>> {
        let data = self.rows.iter().flat_map(|&(lo, hi)| [lo, hi]).collect();
        Image::from_vec(2, self.rows.len() as u32, data)
    }

    /// Checks the table against an image height.
    pub fn check(&self, height: u32) -> Result<()> {
        if self.rows.len() != height as usize {
            return Err(Error::invalid(
                "table",
                format!(
                    "the width table has {} rows, the image {height}",
                    self.rows.len()
                ),
            ));
        }
        Ok(())
    }
}

/// One edge pair on a row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct EdgePair {
    /// Image row.
    pub y: u32,
    /// Left (rising) edge, 1/16 px.
    pub left: u32,
    /// Right (falling) edge, 1/16 px.
    pub right: u32,
    /// Sum of the responses over the run.
    pub strength: u32,
}

impl EdgePair {
    /// Left edge in pixels.
    pub fn left_px(&self) -> f64 {
        self.left as f64 / SUBPIXEL as f64
    }
    /// Right edge in pixels.
    pub fn right_px(&self) -> f64 {
        self.right as f64 / SUBPIXEL as f64
    }
    /// Width in pixels.
    pub fn width_px(&self) -> f64 {
        (self.right - self.left) as f64 / SUBPIXEL as f64
    }
}

fn validate(img: &Image<u8>, table: &WidthTable) -> Result<()> {
    if img.is_empty() {
        return Err(Error::invalid("img", "the image is empty"));
    }
    table.check(img.height())
}

/// Where a scan line takes its width window from.
#[derive(Clone, Copy)]
enum Window<'a> {
    /// One window for the whole line (a row).
    Fixed(u32, u32),
    /// The window of the row at each pair's centre (a column).
    AtCentre(&'a [(u32, u32)]),
}

/// Scans one line; `out` receives [`WORDS_PER_ROW`] words (see the module docs).
fn scan_line(c: &[u8], floor: u8, window: Window<'_>, out: &mut [u32]) {
    out.fill(0);
    if let Window::Fixed(lo, hi) = window {
        if lo > hi {
            return;
        }
    }
    let w = c.len();
    let floor = floor as u32;
    let mut count = 0usize;
    let mut x = 0usize;
    while x < w {
        if c[x] as u32 <= floor {
            x += 1;
            continue;
        }
        let x0 = x;
        let (mut peak, mut sum) = (0u32, 0u32);
        while x < w && c[x] as u32 > floor {
            peak = peak.max(c[x] as u32);
            sum += c[x] as u32;
            x += 1;
        }
        let x1 = x - 1;
        if x0 == 0 || x1 == w - 1 {
            continue;
        }
        let mut i = x0;
        while 2 * (c[i] as u32) < peak {
            i += 1;
        }
        let (a, b) = (c[i - 1] as u32, c[i] as u32);
        let num = peak.saturating_sub(2 * a);
        let frac = (SUBPIXEL * num / (2 * (b - a))).min(SUBPIXEL);
        let left = (i as u32 - 1) * SUBPIXEL + frac;
        let mut j = x1;
        while 2 * (c[j] as u32) < peak {
            j -= 1;
        }
        let (a, b) = (c[j] as u32, c[j + 1] as u32);
        let num = 2 * a - peak;
        let frac = (SUBPIXEL * num / (2 * (a - b))).min(SUBPIXEL);
        let right = j as u32 * SUBPIXEL + frac;
        let width = right - left;
        let (lo, hi) = match window {
            Window::Fixed(lo, hi) => (lo, hi),
            Window::AtCentre(rows) => {
                let mid = ((left + right) / (2 * SUBPIXEL)) as usize;
                rows[mid.min(rows.len() - 1)]
            }
        };
        if width < lo || width > hi {
            continue;
        }
        // Insert among the strongest, strongest first; an equal strength stays behind.
        let mut pos = count;
        while pos > 0 && sum > out[1 + 3 * (pos - 1) + 2] {
            pos -= 1;
        }
        if pos >= MAX_CANDIDATES {
            continue;
        }
        let last = count.min(MAX_CANDIDATES - 1);
        let mut k = last;
        while k > pos {
            out.copy_within(1 + 3 * (k - 1)..1 + 3 * k, 1 + 3 * k);
            k -= 1;
        }
        out[1 + 3 * pos] = left;
        out[2 + 3 * pos] = right;
        out[3 + 3 * pos] = sum;
        count = (count + 1).min(MAX_CANDIDATES);
    }
    out[0] = count as u32;
}

/// The raw row scan of `img` (see the module docs): `WORDS_PER_ROW x height` words.
///
/// `floor` is the response (grey levels) a pixel must exceed to belong to a line; `table`
/// has one width window a row.
pub fn line_edges(img: &Image<u8>, table: &WidthTable, floor: u8) -> Result<Image<u32>> {
    validate(img, table)?;
    let (w, h) = img.dimensions();
    let mut out = Image::<u32>::new(WORDS_PER_ROW, h)?;
    let wu = w as usize;
    let words = WORDS_PER_ROW as usize;
    crate::par::row_bands(out.as_mut_slice(), words, |y0, band| {
        for (i, o) in band.chunks_exact_mut(words).enumerate() {
            let y = y0 + i;
            let row = &img.as_slice()[y * wu..(y + 1) * wu];
            let (lo, hi) = table.rows[y];
            scan_line(row, floor, Window::Fixed(lo, hi), o);
        }
    });
    Ok(out)
}

/// The raw column scan of `img` (see the module docs): `WORDS_PER_ROW x width` words, one
/// line a column; `table` has one window a row (the vertical thickness of a line crossing
/// that row).
pub fn line_edges_columns(img: &Image<u8>, table: &WidthTable, floor: u8) -> Result<Image<u32>> {
    validate(img, table)?;
    let (w, h) = img.dimensions();
    let mut out = Image::<u32>::new(WORDS_PER_ROW, w)?;
    let data = out.as_mut_slice();
    // Transposed once (in tiles, for the cache), then scanned as rows.
    let (wu, hu) = (w as usize, h as usize);
    let px = img.as_slice();
    let mut t = vec![0u8; wu * hu];
    const TILE: usize = 32;
    for y0 in (0..hu).step_by(TILE) {
        for x0 in (0..wu).step_by(TILE) {
            for y in y0..(y0 + TILE).min(hu) {
                let row = &px[y * wu..(y + 1) * wu];
                for x in x0..(x0 + TILE).min(wu) {
                    t[x * hu + y] = row[x];
                }
            }
        }
    }
    let words = WORDS_PER_ROW as usize;
    crate::par::row_bands(data, words, |x0, band| {
        for (i, o) in band.chunks_exact_mut(words).enumerate() {
            let column = &t[(x0 + i) * hu..(x0 + i + 1) * hu];
            scan_line(column, floor, Window::AtCentre(&table.rows), o);
        }
    });
    Ok(out)
}

/// The pairs of a raw scan, row by row, strongest first within a row.
pub fn decode(raw: &Image<u32>) -> Result<Vec<EdgePair>> {
    if raw.width() != WORDS_PER_ROW {
        return Err(Error::invalid(
            "raw",
            format!("expected {WORDS_PER_ROW} words a row, got {}", raw.width()),
        ));
    }
    let mut v = Vec::new();
    for (y, row) in raw
        .as_slice()
        .chunks_exact(WORDS_PER_ROW as usize)
        .enumerate()
    {
        let n = (row[0] as usize).min(MAX_CANDIDATES);
        for k in 0..n {
            v.push(EdgePair {
                y: y as u32,
                left: row[1 + 3 * k],
                right: row[2 + 3 * k],
                strength: row[3 + 3 * k],
            });
        }
    }
    Ok(v)
}

/// [`line_edges`] then [`decode`].
pub fn edge_pairs(img: &Image<u8>, table: &WidthTable, floor: u8) -> Result<Vec<EdgePair>> {
    decode(&line_edges(img, table, floor)?)
}

/// [`line_edges_columns`] then [`decode`]: each pair's `y` is its column, `left`/`right` its top
/// and bottom edges (1/16 px).
pub fn column_edge_pairs(img: &Image<u8>, table: &WidthTable, floor: u8) -> Result<Vec<EdgePair>> {
    decode(&line_edges_columns(img, table, floor)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row_image(row: &[u8]) -> Image<u8> {
        Image::from_vec(row.len() as u32, 1, row.to_vec()).unwrap()
    }

    #[test]
    fn sharp_step_is_found_between_pixels() {
        let img = row_image(&[0, 0, 0, 100, 100, 100, 100, 0, 0, 0]);
        let p = edge_pairs(&img, &WidthTable::uniform(1, 0, 1000), 5).unwrap();
        assert_eq!(p.len(), 1);
        assert_eq!(p[0].left, 2 * 16 + 8); // 2.5 px
        assert_eq!(p[0].right, 6 * 16 + 8); // 6.5 px
        assert_eq!(p[0].strength, 400);
    }

    #[test]
    fn partial_coverage_moves_the_edge() {
        // Pixel 3 covered by 1/4: the true edge is at 3.25 px; the half-peak crossing between
        // pixels 3 (25) and 4 (100) is at 3 + 50/150 = 3.33, truncated to 3 + 5/16.
        let img = row_image(&[0, 0, 0, 25, 100, 100, 100, 100, 0, 0]);
        let p = edge_pairs(&img, &WidthTable::uniform(1, 0, 1000), 5).unwrap();
        assert_eq!(p[0].left, 3 * 16 + 5);
    }

    #[test]
    fn width_window_and_border_runs() {
        let img = row_image(&[50, 50, 0, 0, 90, 90, 0, 0, 80, 80, 80, 80, 80, 80, 0, 60]);
        let all = edge_pairs(&img, &WidthTable::uniform(1, 0, 10_000), 5).unwrap();
        // The runs touching the borders are dropped; the wide one is the strongest.
        assert_eq!(all.len(), 2);
        assert!(all[0].strength > all[1].strength);
        let narrow = edge_pairs(&img, &WidthTable::uniform(1, 16, 48), 5).unwrap();
        assert_eq!(narrow.len(), 1);
        assert_eq!(narrow[0].left, 3 * 16 + 8);
        let disabled = edge_pairs(&img, &WidthTable::uniform(1, 5, 4), 5).unwrap();
        assert!(disabled.is_empty());
    }

    #[test]
    fn keeps_the_strongest_pairs() {
        let mut row = vec![0u8; 64];
        for (k, v) in [30u8, 90, 60, 120, 10 + 30, 200].iter().enumerate() {
            row[3 + 9 * k..6 + 9 * k].fill(*v);
        }
        let p = edge_pairs(&row_image(&row), &WidthTable::uniform(1, 0, 1000), 5).unwrap();
        let s: Vec<u32> = p.iter().map(|e| e.strength).collect();
        assert_eq!(s, vec![600, 360, 270, 180]);
    }

    #[test]
    fn columns_scan_the_transpose_with_the_window_of_the_centre_row() {
        // A horizontal bar 4 px thick (rows 5..=8) across columns 2..=9 of a 12x16 image.
        let mut img = Image::filled(12, 16, 0u8).unwrap();
        for y in 5..9 {
            for x in 2..10 {
                img.set(x, y, 100);
            }
        }
        let all = column_edge_pairs(&img, &WidthTable::uniform(16, 0, 1000), 5).unwrap();
        assert_eq!(all.len(), 8);
        assert!(all
            .iter()
            .all(|p| p.left == 4 * 16 + 8 && p.right == 8 * 16 + 8));
        assert_eq!(all[0].y, 2);
        // The window of the centre row (6.5 -> row 6) decides, not the column's.
        let mut t = WidthTable::uniform(16, 5, 4);
        t.rows[6] = (3 * 16, 5 * 16);
        assert_eq!(column_edge_pairs(&img, &t, 5).unwrap().len(), 8);
        t.rows[6] = (5 * 16, 6 * 16);
        assert!(column_edge_pairs(&img, &t, 5).unwrap().is_empty());
        // Equal to the row scan of the transposed image under a uniform window.
        let tr = Image::from_fn(16, 12, |x, y| img.get(y, x).unwrap()).unwrap();
        let u = WidthTable::uniform(16, 0, 1000);
        assert_eq!(
            line_edges_columns(&img, &u, 5).unwrap(),
            line_edges(&tr, &WidthTable::uniform(12, 0, 1000), 5).unwrap()
        );
        assert!(line_edges_columns(&img, &WidthTable::uniform(12, 0, 9), 0).is_err());
    }

    #[test]
    fn bad_input() {
        let img = row_image(&[1, 2, 3]);
        assert!(line_edges(&img, &WidthTable::uniform(2, 0, 9), 0).is_err());
        assert!(decode(&Image::<u32>::new(3, 1).unwrap()).is_err());
    }
}
