//! Grayscale morphology on `u8` images: the CPU reference of `shaders/morphology.wgsl`.
//!
//! # Border rule
//! Pixels outside the image are *skipped*: a minimum (or maximum) is taken over the part of the
//! structuring element that lies inside the image. This is exactly OpenCV's default for
//! `cv2.erode`/`cv2.dilate` (`BORDER_CONSTANT` with `morphologyDefaultBorderValue()`, i.e. +inf
//! for erosion and -inf for dilation), so results equal OpenCV's byte for byte.
//!
//! # Anchors
//! A structuring element `width` x `height` is anchored at `(width / 2, height / 2)` like
//! OpenCV's default anchor: it covers columns `x - width/2 ..= x + (width - 1 - width/2)` and the
//! same for rows. A cross is the union of the anchor's full row and full column.
//!
//! # Cost
//! Rectangles are separable. Along rows the reference uses log-step doubling on whole rows (a few
//! vectorised passes, `ceil(log2 w)` of them); along columns, for up to 7 rows, a direct
//! extremum over a ring of row-pass results (fused, cache-resident), and for taller windows van
//! Herk/Gil-Werman block prefix/suffix extrema (about four row operations per output row
//! whatever the height). The GPU uses van Herk/Gil-Werman in
//! both directions. Min and max are exact, so every schedule gives the same bytes.

use crate::error::{Error, Result};
use crate::image::{ensure_not_empty, Image};

/// Shape of a structuring element.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Shape {
    /// A filled `width` x `height` rectangle.
    Rect,
    /// The anchor's row (`width` long) and column (`height` long), as `cv2.MORPH_CROSS`.
    Cross,
}

/// A rectangle or cross structuring element, anchored at `(width / 2, height / 2)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct StructuringElement {
    /// Rectangle or cross.
    pub shape: Shape,
    /// Width in pixels, at least 1.
    pub width: u32,
    /// Height in pixels, at least 1.
    pub height: u32,
}

impl StructuringElement {
    /// A `width` x `height` rectangle.
    pub const fn rect(width: u32, height: u32) -> Self {
        StructuringElement {
            shape: Shape::Rect,
            width,
            height,
        }
    }

    /// A cross `width` wide and `height` tall.
    pub const fn cross(width: u32, height: u32) -> Self {
        StructuringElement {
            shape: Shape::Cross,
            width,
            height,
        }
    }

    /// The anchor `(x, y)` inside the element, in pixels from its top-left corner.
    pub const fn anchor(&self) -> (u32, u32) {
        (self.width / 2, self.height / 2)
    }

    /// Checks that both sides are at least one pixel.
    pub fn validate(&self) -> Result<()> {
        if self.width == 0 || self.height == 0 {
            return Err(Error::invalid(
                "structuring element",
                format!(
                    "{}x{} has an empty side; both sides must be >= 1 px",
                    self.width, self.height
                ),
            ));
        }
        Ok(())
    }
}

/// Which extremum a morphology pass takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Extremum {
    /// Minimum (erosion).
    Min,
    /// Maximum (dilation).
    Max,
}

impl Extremum {
    /// The value that never wins: 255 for min, 0 for max.
    pub const fn identity(self) -> u8 {
        match self {
            Extremum::Min => 255,
            Extremum::Max => 0,
        }
    }

    /// The shader's op code (0 = min, 1 = max).
    pub const fn code(self) -> u32 {
        match self {
            Extremum::Min => 0,
            Extremum::Max => 1,
        }
    }

    /// The other extremum.
    pub const fn dual(self) -> Self {
        match self {
            Extremum::Min => Extremum::Max,
            Extremum::Max => Extremum::Min,
        }
    }
}

/// A composite morphology operation (as `cv2.morphologyEx`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum MorphOp {
    /// Minimum over the element.
    Erode,
    /// Maximum over the element.
    Dilate,
    /// Erode then dilate (removes bright details smaller than the element).
    Open,
    /// Dilate then erode (removes dark details smaller than the element).
    Close,
    /// `src - open(src)`: bright details smaller than the element.
    #[cfg_attr(feature = "clap", value(name = "tophat"))]
    TopHat,
    /// `close(src) - src`: dark details smaller than the element.
    #[cfg_attr(feature = "clap", value(name = "blackhat"))]
    BlackHat,
    /// `dilate(src) - erode(src)`: a morphological edge strength.
    Gradient,
}

impl MorphOp {
    /// Every operation, in declaration order.
    pub const ALL: [MorphOp; 7] = [
        MorphOp::Erode,
        MorphOp::Dilate,
        MorphOp::Open,
        MorphOp::Close,
        MorphOp::TopHat,
        MorphOp::BlackHat,
        MorphOp::Gradient,
    ];
}

/// Parameters of PISALA's background compensation (see [`background_compensation`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct BackgroundParams {
    /// Neighbour distance, in pixels, of the noise filter (min then max cross). Default 1.
    pub n_small: u32,
    /// Neighbour distance, in pixels, of the background estimate (max then min cross). Default 10.
    pub n_large: u32,
    /// How many times the large max (then the large min) is applied. Default 2, which removes
    /// dark lines up to `2 * n_large * repeat - 1` = 39 px wide.
    pub repeat: u32,
}

impl Default for BackgroundParams {
    fn default() -> Self {
        BackgroundParams {
            n_small: 1,
            n_large: 10,
            repeat: 2,
        }
    }
}

impl BackgroundParams {
    /// The passes of each large cross that change a `width` x `height` image: `repeat`, cut
    /// to `(width - 1) / n_large + (height - 1) / n_large`. After that many passes every pixel
    /// holds the extremum of all pixels a whole number of `n_large` steps away in x and y,
    /// and further passes are the identity, so the cut changes no result; it keeps a huge
    /// `repeat` from running for hours. Both backends use it.
    pub fn effective_repeat(&self, width: u32, height: u32) -> u32 {
        if self.n_large == 0 {
            return 0;
        }
        let n = self.n_large;
        let span = (width.saturating_sub(1) / n).saturating_add(height.saturating_sub(1) / n);
        self.repeat.min(span)
    }
}

/// The separable extents, in pixels, of one pass after iterations and clipping.
///
/// A pass takes the extremum over columns `x - left ..= x + right` and rows
/// `y - up ..= y + down` (clipped to the image). Extents never exceed the image side minus
/// one, beyond which they change nothing. Both backends plan with this type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Extents {
    /// Columns to the left of the anchor.
    pub left: u32,
    /// Columns to the right of the anchor.
    pub right: u32,
    /// Rows above the anchor.
    pub up: u32,
    /// Rows below the anchor.
    pub down: u32,
}

/// How an erosion/dilation with `iterations` is carried out on an image of a given size.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Plan {
    /// Rectangle (separable, one pass) or cross (union of a row and a column, per pass).
    pub shape: Shape,
    /// Extents of one pass.
    pub extents: Extents,
    /// Number of passes: 0 means a plain copy.
    pub passes: u32,
}

impl Plan {
    /// Plans `iterations` applications of `se` on a `width` x `height` image.
    ///
    /// A rectangle applied k times equals one rectangle k times larger (as OpenCV does it); a
    /// cross is applied k times, capped at `(width - 1) + (height - 1)` passes, after which
    /// more passes change nothing. A cross one pixel wide or tall is a rectangle.
    pub fn new(se: StructuringElement, iterations: u32, width: u32, height: u32) -> Result<Plan> {
        se.validate()?;
        let (ax, ay) = se.anchor();
        let clamp = |v: u64, side: u32| v.min(side.saturating_sub(1) as u64) as u32;
        let is_line = se.width == 1 || se.height == 1;
        let shape = if is_line { Shape::Rect } else { se.shape };
        let k = match shape {
            Shape::Rect => iterations.min(1) as u64 * iterations as u64,
            Shape::Cross => 1,
        };
        let extents = Extents {
            left: clamp(ax as u64 * k, width),
            right: clamp((se.width - 1 - ax) as u64 * k, width),
            up: clamp(ay as u64 * k, height),
            down: clamp((se.height - 1 - ay) as u64 * k, height),
        };
        let passes = match shape {
            Shape::Rect => iterations.min(1),
            Shape::Cross => iterations.min((width - 1).saturating_add(height - 1).max(1)),
        };
        let identity = extents.left + extents.right + extents.up + extents.down == 0;
        Ok(Plan {
            shape,
            extents,
            passes: if identity { 0 } else { passes },
        })
    }
}

#[inline(always)]
fn ext(op: Extremum, a: u8, b: u8) -> u8 {
    match op {
        Extremum::Min => a.min(b),
        Extremum::Max => a.max(b),
    }
}

/// `dst[i] = op(dst[i], src[i])`, written so that it vectorises.
#[inline(always)]
fn combine_into(op: Extremum, dst: &mut [u8], src: &[u8]) {
    match op {
        Extremum::Min => dst.iter_mut().zip(src).for_each(|(d, s)| *d = (*d).min(*s)),
        Extremum::Max => dst.iter_mut().zip(src).for_each(|(d, s)| *d = (*d).max(*s)),
    }
}

/// `dst[i] = op(a[i], b[i])`.
#[inline(always)]
fn combine2(op: Extremum, dst: &mut [u8], a: &[u8], b: &[u8]) {
    match op {
        Extremum::Min => dst
            .iter_mut()
            .zip(a.iter().zip(b))
            .for_each(|(d, (x, y))| *d = (*x).min(*y)),
        Extremum::Max => dst
            .iter_mut()
            .zip(a.iter().zip(b))
            .for_each(|(d, (x, y))| *d = (*x).max(*y)),
    }
}

/// Scratch rows for [`row_into`]: the row padded with the identity, and a ping-pong buffer.
struct RowScratch {
    pad: Vec<u8>,
    tmp: Vec<u8>,
}

impl RowScratch {
    fn new(op: Extremum, w: usize, l: usize, r: usize) -> Self {
        let len = w + l + r;
        RowScratch {
            pad: vec![op.identity(); len],
            tmp: vec![op.identity(); len],
        }
    }
}

/// `dst[x] = op(src[x - l ..= x + r])`, clipped; `l, r < src.len()`.
fn row_into(op: Extremum, src: &[u8], dst: &mut [u8], l: usize, r: usize, s: &mut RowScratch) {
    let w = src.len();
    let n = l + r + 1;
    if n == 1 {
        dst.copy_from_slice(src);
        return;
    }
    let len = w + n - 1;
    let id = op.identity();
    s.pad[l..l + w].copy_from_slice(src);
    if n <= 3 {
        dst.copy_from_slice(&s.pad[..w]);
        for k in 1..n {
            combine_into(op, dst, &s.pad[k..k + w]);
        }
        return;
    }
    // Doubling: after the step with span s, cur[i] = op(pad[i ..= i + 2s - 1]).
    let (mut cur, mut nxt) = (&mut s.pad, &mut s.tmp);
    let mut span = 1usize;
    while span * 2 <= n {
        let valid = len - (2 * span - 1);
        combine2(
            op,
            &mut nxt[..valid],
            &cur[..valid],
            &cur[span..span + valid],
        );
        std::mem::swap(&mut cur, &mut nxt);
        span *= 2;
    }
    combine2(op, dst, &cur[..w], &cur[n - span..n - span + w]);
    // The doubling steps may have overwritten the padding of either buffer: restore `pad`'s.
    s.pad[..l].fill(id);
    s.pad[l + w..].fill(id);
}

/// Extremum over `x - left ..= x + right` along every row (clipped).
pub fn row_pass(src: &Image<u8>, op: Extremum, left: u32, right: u32) -> Image<u8> {
    let (w, h) = src.dimensions();
    let (l, r) = (
        left.min(w.saturating_sub(1)) as usize,
        right.min(w.saturating_sub(1)) as usize,
    );
    if l + r == 0 {
        return src.clone();
    }
    let mut out = Image::<u8>::new(w, h).expect("same size as src");
    let wu = w as usize;
    crate::par::row_bands(out.as_mut_slice(), wu, |y0, band| {
        let mut scratch = RowScratch::new(op, wu, l, r);
        for (i, dst) in band.chunks_exact_mut(wu).enumerate() {
            row_into(op, src.row((y0 + i) as u32), dst, l, r, &mut scratch);
        }
    });
    out
}

/// Short column windows (up to [`FUSED_MAX_ROWS`] rows), fused with the row pass: row-pass
/// results live in a ring of `up + down + 1` rows, so the working set stays in cache. For a
/// cross (`cross = true`) the column part reads the source rows instead.
fn fused_pass(src: &Image<u8>, op: Extremum, e: Extents, cross: bool) -> Image<u8> {
    let (w, h) = src.dimensions();
    let (wu, hu) = (w as usize, h as usize);
    let l = e.left.min(w - 1) as usize;
    let r = e.right.min(w - 1) as usize;
    let u = e.up.min(h - 1) as usize;
    let d = e.down.min(h - 1) as usize;
    let mut out = Image::<u8>::new(w, h).expect("same size as src");
    if cross {
        crate::par::row_bands(out.as_mut_slice(), wu, |y0, band| {
            let mut scratch = RowScratch::new(op, wu, l, r);
            for (i, dst) in band.chunks_exact_mut(wu).enumerate() {
                let y = y0 + i;
                row_into(op, src.row(y as u32), dst, l, r, &mut scratch);
                for yy in y.saturating_sub(u)..=(y + d).min(hu - 1) {
                    if yy != y {
                        combine_into(op, dst, src.row(yy as u32));
                    }
                }
            }
        });
        return out;
    }
    crate::par::row_bands(out.as_mut_slice(), wu, |y0, band| {
        fused_rows(src, op, (l, r, u, d), y0, band)
    });
    out
}

/// The rows `y0 ..` of [`fused_pass`]'s rectangle case into `band`, with a ring of its own.
fn fused_rows(
    src: &Image<u8>,
    op: Extremum,
    (l, r, u, d): (usize, usize, usize, usize),
    y0: usize,
    band: &mut [u8],
) {
    let (wu, hu) = (src.width() as usize, src.height() as usize);
    let mut scratch = RowScratch::new(op, wu, l, r);
    let n = u + d + 1;
    let mut ring = vec![0u8; n * wu];
    let mut next = y0.saturating_sub(u);
    for (i, dst) in band.chunks_exact_mut(wu).enumerate() {
        let y = y0 + i;
        let lo = y.saturating_sub(u);
        let hi = (y + d).min(hu - 1);
        while next <= hi {
            let slot = (next % n) * wu;
            row_into(
                op,
                src.row(next as u32),
                &mut ring[slot..slot + wu],
                l,
                r,
                &mut scratch,
            );
            next += 1;
        }
        let first = (lo % n) * wu;
        dst.copy_from_slice(&ring[first..first + wu]);
        for yy in lo + 1..=hi {
            let slot = (yy % n) * wu;
            combine_into(op, dst, &ring[slot..slot + wu]);
        }
    }
}

/// Column windows up to this many rows take [`fused_pass`].
const FUSED_MAX_ROWS: u32 = 7;

/// Extremum over `y - up ..= y + down` along every column (clipped).
pub fn column_pass(src: &Image<u8>, op: Extremum, up: u32, down: u32) -> Image<u8> {
    let (w, h) = src.dimensions();
    let (u, d) = (
        up.min(h.saturating_sub(1)) as usize,
        down.min(h.saturating_sub(1)) as usize,
    );
    let mut out = src.clone();
    if u + d == 0 {
        return out;
    }
    let (wu, hu) = (w as usize, h as usize);
    let n = u + d + 1;
    if n <= 7 {
        crate::par::row_bands(out.as_mut_slice(), wu, |y0, band| {
            for (i, dst) in band.chunks_exact_mut(wu).enumerate() {
                let y = y0 + i;
                for yy in y.saturating_sub(u)..=(y + d).min(hu - 1) {
                    if yy != y {
                        combine_into(op, dst, src.row(yy as u32));
                    }
                }
            }
        });
        return out;
    }
    // van Herk/Gil-Werman, as the GPU's `cols_vhgw`: padded row j is image row j - u. The n
    // output rows y0 .. y0 + n - 1 have windows spanning blocks A = [y0, y0 + n) and
    // B = [y0 + n, y0 + 2n): out(y0 + k) = op(suffix_A(k), prefix_B(k - 1)). Suffixes are
    // written straight into the output, then finished by the prefix pass.
    let id_row = vec![op.identity(); wu];
    let padded = |j: usize| -> &[u8] {
        if j >= u && j - u < hu {
            src.row((j - u) as u32)
        } else {
            &id_row
        }
    };
    let mut acc = vec![0u8; wu];
    for y0 in (0..hu).step_by(n) {
        let cnt = n.min(hu - y0);
        acc.copy_from_slice(padded(y0 + n - 1));
        for k in (0..n).rev() {
            if k < n - 1 {
                combine_into(op, &mut acc, padded(y0 + k));
            }
            if k < cnt {
                out.row_mut((y0 + k) as u32).copy_from_slice(&acc);
            }
        }
        acc.fill(op.identity());
        for k in 1..cnt {
            combine_into(op, &mut acc, padded(y0 + n + k - 1));
            combine_into(op, out.row_mut((y0 + k) as u32), &acc);
        }
    }
    out
}

/// One pass of `plan`: a separable rectangle, or a cross (row line combined with column line).
fn apply_pass(src: &Image<u8>, op: Extremum, plan: &Plan) -> Image<u8> {
    let e = plan.extents;
    if e.up.min(src.height() - 1) + e.down.min(src.height() - 1) < FUSED_MAX_ROWS {
        return fused_pass(src, op, e, plan.shape == Shape::Cross);
    }
    match plan.shape {
        Shape::Rect => column_pass(&row_pass(src, op, e.left, e.right), op, e.up, e.down),
        Shape::Cross => {
            let mut a = row_pass(src, op, e.left, e.right);
            let b = column_pass(src, op, e.up, e.down);
            combine_into(op, a.as_mut_slice(), b.as_slice());
            a
        }
    }
}

/// Erosion (`Extremum::Min`) or dilation (`Extremum::Max`) applied `iterations` times.
pub fn extremum(
    img: &Image<u8>,
    op: Extremum,
    se: StructuringElement,
    iterations: u32,
) -> Result<Image<u8>> {
    ensure_not_empty("img", img)?;
    let plan = Plan::new(se, iterations, img.width(), img.height())?;
    let mut cur = img.clone();
    for _ in 0..plan.passes {
        cur = apply_pass(&cur, op, &plan);
    }
    Ok(cur)
}

/// Grayscale erosion: each pixel becomes the minimum under `se`, `iterations` times
/// (0 iterations returns a copy). Equals `cv2.erode(img, kernel, iterations=k)`.
pub fn erode(img: &Image<u8>, se: StructuringElement, iterations: u32) -> Result<Image<u8>> {
    extremum(img, Extremum::Min, se, iterations)
}

/// Grayscale dilation: each pixel becomes the maximum under `se`, `iterations` times.
/// Equals `cv2.dilate(img, kernel, iterations=k)`.
pub fn dilate(img: &Image<u8>, se: StructuringElement, iterations: u32) -> Result<Image<u8>> {
    extremum(img, Extremum::Max, se, iterations)
}

/// `sat(a - b)` per pixel (negative results clamp to 0). Both images must have one size.
pub fn subtract_saturating(a: &Image<u8>, b: &Image<u8>) -> Result<Image<u8>> {
    crate::image::ensure_same_size("b", b.dimensions(), "a", a.dimensions())?;
    let mut out = a.clone();
    out.as_mut_slice()
        .iter_mut()
        .zip(b.as_slice())
        .for_each(|(x, y)| *x = x.saturating_sub(*y));
    Ok(out)
}

/// A composite operation as `cv2.morphologyEx(img, op, kernel, iterations=k)`: for open and
/// close, k erosions then k dilations (or the converse).
pub fn morphology(
    img: &Image<u8>,
    op: MorphOp,
    se: StructuringElement,
    iterations: u32,
) -> Result<Image<u8>> {
    let er = |i: &Image<u8>| erode(i, se, iterations);
    let di = |i: &Image<u8>| dilate(i, se, iterations);
    match op {
        MorphOp::Erode => er(img),
        MorphOp::Dilate => di(img),
        MorphOp::Open => di(&er(img)?),
        MorphOp::Close => er(&di(img)?),
        MorphOp::TopHat => subtract_saturating(img, &di(&er(img)?)?),
        MorphOp::BlackHat => subtract_saturating(&er(&di(img)?)?, img),
        MorphOp::Gradient => subtract_saturating(&di(img)?, &er(img)?),
    }
}

/// PISALA's cross filter: each pixel and its four neighbours at distance exactly `n`
/// (`I(x±n, y)`, `I(x, y±n)`), neighbours outside the image skipped; `n = 0` is a copy.
pub fn cross_extremum(img: &Image<u8>, op: Extremum, n: u32) -> Result<Image<u8>> {
    ensure_not_empty("img", img)?;
    let (w, h) = img.dimensions();
    let mut out = img.clone();
    if n == 0 {
        return Ok(out);
    }
    let (nu, wu, hu) = (n as usize, w as usize, h as usize);
    crate::par::row_bands(out.as_mut_slice(), wu, |y0, band| {
        for (i, dst) in band.chunks_exact_mut(wu).enumerate() {
            let y = y0 + i;
            if nu < wu {
                let src = img.row(y as u32);
                combine_into(op, &mut dst[nu..], &src[..wu - nu]);
                combine_into(op, &mut dst[..wu - nu], &src[nu..]);
            }
            if y >= nu {
                combine_into(op, dst, img.row((y - nu) as u32));
            }
            if y + nu < hu {
                combine_into(op, dst, img.row((y + nu) as u32));
            }
        }
    });
    Ok(out)
}

/// `min{I(x,y), I(x-n,y), I(x,y-n), I(x+n,y), I(x,y+n)}` (see [`cross_extremum`]).
pub fn min_cross(img: &Image<u8>, n: u32) -> Result<Image<u8>> {
    cross_extremum(img, Extremum::Min, n)
}

/// `max{I(x,y), I(x-n,y), I(x,y-n), I(x+n,y), I(x,y+n)}` (see [`cross_extremum`]).
pub fn max_cross(img: &Image<u8>, n: u32) -> Result<Image<u8>> {
    cross_extremum(img, Extremum::Max, n)
}

/// PISALA background compensation: a dark line on any slowly varying background comes out
/// bright on black.
///
/// 1. noise filter: `f = max_cross(min_cross(img, n_small), n_small)`;
/// 2. background: `b = min_cross^repeat(max_cross^repeat(f, n_large), n_large)` — the max
///    passes fill dark structures narrower than about `2 * n_large * repeat` px, the min
///    passes restore the background level;
/// 3. output `sat(b - f)`.
pub fn background_compensation(img: &Image<u8>, params: &BackgroundParams) -> Result<Image<u8>> {
    let f = noise_filter(img, params)?;
    let mut b = f.clone();
    let repeat = params.effective_repeat(img.width(), img.height());
    for _ in 0..repeat {
        b = max_cross(&b, params.n_large)?;
    }
    for _ in 0..repeat {
        b = min_cross(&b, params.n_large)?;
    }
    subtract_saturating(&b, &f)
}

/// The inverse polarity of [`background_compensation`]: a line *brighter* than a slowly
/// varying floor (white or yellow paint on grey) comes out bright on black. Same noise filter
/// `f`, then the background as the opening `b = max_cross^repeat(min_cross^repeat(f, n_large),
/// n_large)` (the min passes remove bright structures narrower than about
/// `2 * n_large * repeat`), output `sat(f - b)`.
pub fn bright_line_compensation(img: &Image<u8>, params: &BackgroundParams) -> Result<Image<u8>> {
    let f = noise_filter(img, params)?;
    let mut b = f.clone();
    let repeat = params.effective_repeat(img.width(), img.height());
    for _ in 0..repeat {
        b = min_cross(&b, params.n_large)?;
    }
    for _ in 0..repeat {
        b = max_cross(&b, params.n_large)?;
    }
    subtract_saturating(&f, &b)
}

/// Step 1 of both compensations: `max_cross(min_cross(img, n_small), n_small)`.
fn noise_filter(img: &Image<u8>, params: &BackgroundParams) -> Result<Image<u8>> {
    ensure_not_empty("img", img)?;
    max_cross(&min_cross(img, params.n_small)?, params.n_small)
}

/// Straightforward definition used to test the fast paths: for each pixel, scan the whole
/// (iterated) element. Slow; for tests only.
#[doc(hidden)]
pub fn naive_extremum(
    img: &Image<u8>,
    op: Extremum,
    se: StructuringElement,
    iterations: u32,
) -> Image<u8> {
    let (w, h) = img.dimensions();
    let (ax, ay) = se.anchor();
    let mut cur = img.clone();
    for _ in 0..iterations {
        let prev = cur.clone();
        cur = Image::from_fn(w, h, |x, y| {
            let mut v = op.identity();
            for j in 0..se.height {
                for i in 0..se.width {
                    let inside = match se.shape {
                        Shape::Rect => true,
                        Shape::Cross => i == ax || j == ay,
                    };
                    let (sx, sy) = (
                        x as i64 + i as i64 - ax as i64,
                        y as i64 + j as i64 - ay as i64,
                    );
                    if inside && sx >= 0 && sy >= 0 && sx < w as i64 && sy < h as i64 {
                        v = ext(op, v, prev.get(sx as u32, sy as u32).unwrap());
                    }
                }
            }
            v
        })
        .unwrap();
    }
    cur
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn arb_image() -> impl Strategy<Value = Image<u8>> {
        (1u32..24, 1u32..24).prop_flat_map(|(w, h)| {
            proptest::collection::vec(any::<u8>(), (w * h) as usize)
                .prop_map(move |d| Image::from_vec(w, h, d).unwrap())
        })
    }

    proptest! {
        #[test]
        fn fast_paths_equal_definition(
            img in arb_image(),
            w in 1u32..30, h in 1u32..30, cross in any::<bool>(), max in any::<bool>(), k in 0u32..4
        ) {
            let se = if cross { StructuringElement::cross(w, h) } else { StructuringElement::rect(w, h) };
            let op = if max { Extremum::Max } else { Extremum::Min };
            let fast = extremum(&img, op, se, k).unwrap();
            let slow = naive_extremum(&img, op, se, k);
            prop_assert_eq!(fast.first_difference(&slow), None);
        }

        #[test]
        fn erosion_is_dual_of_dilation(img in arb_image(), w in 1u32..12, h in 1u32..12) {
            let inv = |i: &Image<u8>| Image::from_vec(i.width(), i.height(), i.as_slice().iter().map(|v| 255 - v).collect()).unwrap();
            let se = StructuringElement::rect(w, h);
            prop_assert_eq!(erode(&img, se, 1).unwrap(), inv(&dilate(&inv(&img), se, 1).unwrap()));
        }

        #[test]
        fn cut_repeat_changes_no_result(img in arb_image(), n_small in 0u32..3, n_large in 0u32..8, extra in 0u32..3) {
            // Every pass of the definition, `span + extra` times, against the cut passes.
            let p = BackgroundParams { n_small, n_large, repeat: u32::MAX };
            let span = p.effective_repeat(img.width(), img.height());
            prop_assert!(n_large == 0 || span as u64 <= (img.width() + img.height()) as u64);
            let f = max_cross(&min_cross(&img, n_small).unwrap(), n_small).unwrap();
            let (mut dark, mut bright) = (f.clone(), f.clone());
            for _ in 0..span + extra { dark = max_cross(&dark, n_large).unwrap(); }
            for _ in 0..span + extra { dark = min_cross(&dark, n_large).unwrap(); }
            for _ in 0..span + extra { bright = min_cross(&bright, n_large).unwrap(); }
            for _ in 0..span + extra { bright = max_cross(&bright, n_large).unwrap(); }
            prop_assert_eq!(background_compensation(&img, &p).unwrap(), subtract_saturating(&dark, &f).unwrap());
            prop_assert_eq!(bright_line_compensation(&img, &p).unwrap(), subtract_saturating(&f, &bright).unwrap());
        }

        #[test]
        fn cross_extremum_matches_definition(img in arb_image(), n in 0u32..30) {
            let out = min_cross(&img, n).unwrap();
            for y in 0..img.height() { for x in 0..img.width() {
                let mut v = img.get(x, y).unwrap();
                for (dx, dy) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
                    let (sx, sy) = (x as i64 + dx * n as i64, y as i64 + dy * n as i64);
                    if sx >= 0 && sy >= 0 { if let Some(p) = img.get(sx as u32, sy as u32) { v = v.min(p); } }
                }
                prop_assert_eq!(out.get(x, y).unwrap(), v);
            }}
        }
    }

    #[test]
    fn open_removes_small_bright_spots() {
        let mut img = Image::<u8>::filled(20, 20, 10).unwrap();
        img.set(5, 5, 200);
        let out = morphology(&img, MorphOp::Open, StructuringElement::rect(3, 3), 1).unwrap();
        assert!(out.as_slice().iter().all(|&v| v == 10));
        let th = morphology(&img, MorphOp::TopHat, StructuringElement::rect(3, 3), 1).unwrap();
        assert_eq!(th.get(5, 5), Some(190));
    }

    #[test]
    fn bad_input_is_an_error() {
        let empty = Image::<u8>::new(0, 5).unwrap();
        assert!(erode(&empty, StructuringElement::rect(3, 3), 1).is_err());
        let img = Image::<u8>::filled(4, 4, 1).unwrap();
        assert!(erode(&img, StructuringElement::rect(0, 3), 1).is_err());
        assert_eq!(erode(&img, StructuringElement::rect(3, 3), 0).unwrap(), img);
    }

    #[test]
    fn plan_caps_huge_parameters() {
        let p = Plan::new(StructuringElement::rect(u32::MAX, 5), u32::MAX, 10, 10).unwrap();
        assert_eq!(
            p.extents,
            Extents {
                left: 9,
                right: 9,
                up: 9,
                down: 9
            }
        );
        let c = Plan::new(StructuringElement::cross(3, 3), u32::MAX, 10, 7).unwrap();
        assert_eq!(c.passes, 15);
    }
}
