//! Block stereo matching (sum of absolute differences) on rectified pairs, equal to OpenCV's
//! `cv::StereoBM` byte for byte, plus the helpers its users need: depth from disparity, the
//! distance-band mask of IVVI's pedestrian detector, a false-colour rendering and the
//! Middlebury error measures.
//!
//! # Definition (identical on every backend, and to `cv2.StereoBM_create(..).compute`)
//! With `r = block_size / 2`, `D = num_disparities`, `m = min_disparity`:
//! 1. **Prefilter** both images ([`prefilter`]): the x-Sobel response (`[1 2 1]ᵀ [-1 0 1]`,
//!    rows mirrored at the top and bottom as OpenCV's `BORDER_REFLECT_101`, the first and
//!    last columns, and the last row of an odd-height image, set to the cap), or the
//!    normalized response (centre-weighted Laplacian-like value minus the box mean over
//!    `prefilter_size`², replicated borders, in OpenCV's fixed point); both clipped to
//!    `[-cap, cap]` and offset by `cap`.
//! 2. **Cost**: for output column `X` (local `x = X - lofs`, `lofs = max(D - 1 + m, 0)`,
//!    `rofs = -min(D - 1 + m, 0)`) and index `d` in `0..D`, the SAD over the block rows
//!    `y - r ..= y + r` and block columns `k = x - r ..= x + r` of
//!    `|L[y][clamp(k, -lofs, W-1-lofs) + lofs] - R[y][clamp(k, -rofs, W-D-rofs) + rofs + d]|`
//!    (the two clamps are OpenCV's: left and right images are clamped apart). Index `d` is
//!    the disparity `D - 1 - d + m`.
//! 3. **Winner**: the first `d` of least SAD. Invalid when the texture sum
//!    `Σ |L - cap|` over the block is below `texture_threshold`, or when some `d` outside
//!    `mind - 1 ..= mind + 1` has `SAD <= min + min * uniqueness_ratio / 100`.
//! 4. **Sub-pixel**: with `p`, `n` the SADs of `mind + 1`, `mind - 1` (none at the ends),
//!    `den = p + n - 2 min + |p - n|`, the output is
//!    `((D - 1 - mind + m) * 256 + (p - n) * 256 / den + 15) >> 4` in 1/16 px ([`DISP_SCALE`]);
//!    integer division truncates as in C.
//! 5. Only rows `r ..= H - 1 - r` are matched; **left-right check** (`disp12_max_diff >= 0`,
//!    OpenCV's `validateDisparity` with the winning SADs as costs) on the matched columns;
//!    then everything outside the valid rectangle `x ∈ [m + D - 1 + r, W - r)`,
//!    `y ∈ [r, H - r)` is invalid.
//! 6. **Speckle filter** (`speckle_window_size > 0`, `speckle_range >= 0`): 4-connected
//!    regions of valid pixels whose neighbours differ by at most `speckle_range` (in 1/16 px,
//!    as OpenCV's StereoBM passes it) with at most `speckle_window_size` pixels become
//!    invalid.
//!
//! Invalid pixels hold `(m - 1) * 16` ([`StereoBmParams::invalid_value`]).
//!
//! # OpenCV quirks not reproduced
//! - With `prefilter_cap > 31` or `block_size > 21` OpenCV takes its 32-bit path, whose
//!   left-right check reads the matching costs from a 16-bit buffer written as 32-bit
//!   values (shifted and partly stale memory); we use the true costs there. Results with
//!   `disp12_max_diff < 0`, or inside OpenCV's 16-bit path, are unaffected.
//! - Where no pixel can be matched (the disparity range leaves no valid column) OpenCV
//!   returns an all-invalid or an uninitialised map; we return [`Error::InvalidInput`].
//! - A normalized prefilter window taller than the image makes OpenCV read outside the
//!   image; we reject it.

use crate::error::{Error, Result};
use crate::image::{ensure_not_empty, Image, RgbImage};

/// Disparities are in 1/16 px.
pub const DISP_SCALE: i32 = 16;

/// The prefilter applied to both images before matching.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum PreFilter {
    /// OpenCV's `PREFILTER_XSOBEL` (its default).
    #[default]
    #[cfg_attr(feature = "clap", value(name = "xsobel"))]
    XSobel,
    /// OpenCV's `PREFILTER_NORMALIZED_RESPONSE` over `prefilter_size`².
    #[cfg_attr(feature = "clap", value(name = "normalized"))]
    NormalizedResponse,
}

/// The parameters of [`stereo_bm`], named and validated as OpenCV's `StereoBM`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StereoBmParams {
    /// The smallest disparity searched, px (may be negative).
    pub min_disparity: i32,
    /// How many disparities are searched: positive, a multiple of 16.
    pub num_disparities: i32,
    /// The matching block side, px: odd, 5..=255, smaller than the image's sides.
    pub block_size: i32,
    /// The prefilter.
    pub prefilter: PreFilter,
    /// The normalized prefilter's window side, px: odd, 5..=255 (checked for both kinds,
    /// as OpenCV does).
    pub prefilter_size: i32,
    /// The prefilter's clip, 1..=63.
    pub prefilter_cap: i32,
    /// The least texture sum `Σ |prefiltered - cap|` over a block (0 disables the test).
    pub texture_threshold: i32,
    /// Percentage by which the best SAD must beat every non-neighbouring disparity,
    /// 0..=100 (0 disables the test).
    pub uniqueness_ratio: i32,
    /// Left-right consistency tolerance, px; negative disables the check.
    pub disp12_max_diff: i32,
    /// Largest region (pixels) the speckle filter removes; 0 disables it.
    pub speckle_window_size: i32,
    /// Largest disparity step inside one region, 1/16 px; negative disables the filter.
    pub speckle_range: i32,
}

impl Default for StereoBmParams {
    /// OpenCV's `StereoBM_create()` defaults: 64 disparities from 0, block 21, x-Sobel with
    /// cap 31, texture 10, uniqueness 15, no left-right check, no speckle filter.
    fn default() -> Self {
        StereoBmParams {
            min_disparity: 0,
            num_disparities: 64,
            block_size: 21,
            prefilter: PreFilter::XSobel,
            prefilter_size: 9,
            prefilter_cap: 31,
            texture_threshold: 10,
            uniqueness_ratio: 15,
            disp12_max_diff: -1,
            speckle_window_size: 0,
            speckle_range: 0,
        }
    }
}

/// The matching geometry derived from the parameters and the image size.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Geometry {
    /// Image width, px.
    pub width: i32,
    /// Image height, px.
    pub height: i32,
    /// Half the block side.
    pub r: i32,
    /// `num_disparities`.
    pub ndisp: i32,
    /// `min_disparity`.
    pub mindisp: i32,
    /// The first matched column.
    pub lofs: i32,
    /// OpenCV's right-image offset (non-zero only when every disparity is negative).
    pub rofs: i32,
    /// How many columns from `lofs` are matched.
    pub cols: i32,
    /// The valid rectangle: columns `x0..x1`, rows `y0..y1`.
    pub x0: i32,
    /// See `x0`.
    pub x1: i32,
    /// See `x0`.
    pub y0: i32,
    /// See `x0`.
    pub y1: i32,
}

impl Geometry {
    /// Columns of the extended cost range (`cols + 2 r`); column `c` is block column
    /// `k = c - r`.
    pub fn ext_cols(&self) -> i32 {
        self.cols + 2 * self.r
    }
    /// The left-image column read for block column `k`.
    pub fn lcol(&self, k: i32) -> i32 {
        k.clamp(-self.lofs, self.width - 1 - self.lofs) + self.lofs
    }
    /// The right-image column read for block column `k` at index `d = 0`.
    pub fn rcol(&self, k: i32) -> i32 {
        k.clamp(-self.rofs, self.width - self.ndisp - self.rofs) + self.rofs
    }
}

impl StereoBmParams {
    /// The value of invalid pixels, `(min_disparity - 1) * 16`.
    pub fn invalid_value(&self) -> i16 {
        ((self.min_disparity - 1) * DISP_SCALE) as i16
    }

    /// True when the left-right check runs.
    pub fn uses_lr_check(&self) -> bool {
        self.disp12_max_diff >= 0
    }

    /// True when the speckle filter runs.
    pub fn uses_speckle_filter(&self) -> bool {
        self.speckle_range >= 0 && self.speckle_window_size > 0
    }

    /// Checks the parameters as OpenCV's `StereoBM::compute` does, for `width x height`
    /// images, and returns the matching geometry.
    pub fn geometry(&self, width: u32, height: u32) -> Result<Geometry> {
        let (w, h) = (width as i32, height as i32);
        if self.prefilter_size < 5 || self.prefilter_size > 255 || self.prefilter_size % 2 == 0 {
            return Err(Error::invalid(
                "prefilter_size",
                format!(
                    "must be odd and within 5..=255, got {}",
                    self.prefilter_size
                ),
            ));
        }
        if self.prefilter_cap < 1 || self.prefilter_cap > 63 {
            return Err(Error::invalid(
                "prefilter_cap",
                format!("must be within 1..=63, got {}", self.prefilter_cap),
            ));
        }
        if self.block_size < 5
            || self.block_size > 255
            || self.block_size % 2 == 0
            || self.block_size >= w.min(h)
        {
            return Err(Error::invalid(
                "block_size",
                format!(
                    "must be odd, within 5..=255 and smaller than the image's sides \
                     ({width}x{height}), got {}",
                    self.block_size
                ),
            ));
        }
        if self.num_disparities <= 0 || self.num_disparities % 16 != 0 {
            return Err(Error::invalid(
                "num_disparities",
                format!(
                    "must be positive and divisible by 16, got {}",
                    self.num_disparities
                ),
            ));
        }
        // Every output, the invalid value included, is an i16 in 1/16 px.
        if self.min_disparity < -2047
            || self.min_disparity.saturating_add(self.num_disparities) > 2047
        {
            return Err(Error::invalid(
                "min_disparity",
                format!(
                    "disparities {}..{} do not fit 16-bit output in 1/16 px (-2047..2047)",
                    self.min_disparity,
                    self.min_disparity.saturating_add(self.num_disparities)
                ),
            ));
        }
        if self.texture_threshold < 0 {
            return Err(Error::invalid(
                "texture_threshold",
                format!("must be non-negative, got {}", self.texture_threshold),
            ));
        }
        // OpenCV accepts any non-negative ratio; above 100 % its `min * ratio` can overflow.
        if self.uniqueness_ratio < 0 || self.uniqueness_ratio > 100 {
            return Err(Error::invalid(
                "uniqueness_ratio",
                format!("must be within 0..=100 %, got {}", self.uniqueness_ratio),
            ));
        }
        if self.prefilter == PreFilter::NormalizedResponse && self.prefilter_size / 2 >= h {
            return Err(Error::invalid(
                "prefilter_size",
                format!(
                    "the normalized prefilter's window ({}) must be less than twice the \
                     image height ({height})",
                    self.prefilter_size
                ),
            ));
        }
        let r = self.block_size / 2;
        let (nd, md) = (self.num_disparities, self.min_disparity);
        let lofs = (nd - 1 + md).max(0);
        let rofs = -(nd - 1 + md).min(0);
        let width1 = w - rofs - nd + 1;
        let (x0, x1, y0, y1) = ((md + nd - 1).max(0) + r, w - r, r, h - r);
        if lofs >= w || rofs >= w || width1 < 1 || x1 <= x0 || y1 <= y0 {
            return Err(Error::invalid(
                "num_disparities",
                format!(
                    "disparities {md}..{} with block {} leave no column of a {width}-px wide \
                     image to match",
                    md + nd,
                    self.block_size
                ),
            ));
        }
        Ok(Geometry {
            width: w,
            height: h,
            r,
            ndisp: nd,
            mindisp: md,
            lofs,
            rofs,
            cols: width1.min(w - lofs),
            x0,
            x1,
            y0,
            y1,
        })
    }
}

fn cap_value(v: i32, cap: i32) -> u8 {
    (v.clamp(-cap, cap) + cap) as u8
}

/// The prefiltered image (see the module docs, step 1). `params` must be valid.
pub fn prefilter(img: &Image<u8>, params: &StereoBmParams) -> Image<u8> {
    match params.prefilter {
        PreFilter::XSobel => xsobel(img, params.prefilter_cap),
        PreFilter::NormalizedResponse => {
            normalized(img, params.prefilter_size, params.prefilter_cap)
        }
    }
}

fn xsobel(img: &Image<u8>, cap: i32) -> Image<u8> {
    let (w, h) = (img.width() as i32, img.height() as i32);
    let mut out = Image::filled(w as u32, h as u32, cap as u8).unwrap();
    // Rows pair up (0, 1), (2, 3), ...; an odd height leaves the last row at the cap.
    let rows = if h % 2 == 0 { h } else { h - 1 };
    let reflect = |y: i32| -> i32 {
        if y < 0 {
            if h > 1 {
                1
            } else {
                0
            }
        } else if y >= h {
            h - 2
        } else {
            y
        }
    };
    for y in 0..rows {
        let a = img.row(reflect(y - 1) as u32);
        let b = img.row(y as u32);
        let c = img.row(reflect(y + 1) as u32);
        let o = out.row_mut(y as u32);
        for x in 1..(w - 1) as usize {
            let dx = |r: &[u8]| r[x + 1] as i32 - r[x - 1] as i32;
            o[x] = cap_value(dx(a) + 2 * dx(b) + dx(c), cap);
        }
    }
    out
}

fn normalized(img: &Image<u8>, size: i32, cap: i32) -> Image<u8> {
    let (w, h) = (img.width() as i32, img.height() as i32);
    let r = size / 2;
    let scale_g0 = size * size / 8;
    let scale_s = (1024 + scale_g0) / (scale_g0 * 2);
    let scale_g = scale_g0 * scale_s;
    let mut out = Image::<u8>::new(w as u32, h as u32).unwrap();
    // Column sums over the rows `y - r ..= y + r` (replicated), slid down the image.
    let mut vsum = vec![0i32; w as usize];
    for y in 0..h {
        if y == 0 {
            for j in -r..=r {
                let row = img.row(j.clamp(0, h - 1) as u32);
                vsum.iter_mut().zip(row).for_each(|(v, &p)| *v += p as i32);
            }
        } else {
            let add = img.row((y + r).min(h - 1) as u32);
            let sub = img.row((y - r - 1).max(0) as u32);
            vsum.iter_mut()
                .zip(add.iter().zip(sub))
                .for_each(|(v, (&a, &b))| *v += a as i32 - b as i32);
        }
        let cur = img.row(y as u32);
        let prev = img.row((y - 1).max(0) as u32);
        let next = img.row((y + 1).min(h - 1) as u32);
        let vs = |x: i32| vsum[x.clamp(0, w - 1) as usize];
        let mut sum: i32 = (-r..=r).map(vs).sum();
        let o = out.row_mut(y as u32);
        for x in 0..w {
            if x > 0 {
                sum += vs(x + r) - vs(x - r - 1);
            }
            let px = |x: i32| cur[x.clamp(0, w - 1) as usize] as i32;
            let centre = 4 * px(x)
                + px(x - 1)
                + px(x + 1)
                + prev[x as usize] as i32
                + next[x as usize] as i32;
            let v = (centre * scale_g - sum * scale_s) >> 10;
            o[x as usize] = cap_value(v, cap);
        }
    }
    out
}

/// The accumulator of the CPU matcher: `i16` where every block sum fits (OpenCV's 16-bit
/// path has the same bound), else `i32`. Sums use wrapping arithmetic; the values kept are
/// exact. Reductions are written as folds so that they vectorise.
trait Acc: Copy + Ord + Default + Send + Sync {
    const MAX: Self;
    fn of(v: u8) -> Self;
    fn add(self, o: Self) -> Self;
    fn sub(self, o: Self) -> Self;
    fn get(self) -> i32;
    /// `t` clamped into the type.
    fn clamp_from(t: i32) -> Self;
}

macro_rules! acc {
    ($t:ty) => {
        impl Acc for $t {
            const MAX: Self = <$t>::MAX;
            #[inline(always)]
            fn of(v: u8) -> Self {
                v as $t
            }
            #[inline(always)]
            fn add(self, o: Self) -> Self {
                self.wrapping_add(o)
            }
            #[inline(always)]
            fn sub(self, o: Self) -> Self {
                self.wrapping_sub(o)
            }
            #[inline(always)]
            fn get(self) -> i32 {
                self as i32
            }
            #[inline(always)]
            fn clamp_from(t: i32) -> Self {
                t.clamp(<$t>::MIN as i32, <$t>::MAX as i32) as $t
            }
        }
    };
}
acc!(i16);
acc!(i32);

#[inline(always)]
fn min_of<T: Acc>(v: &[T]) -> T {
    v.iter().fold(T::MAX, |m, &s| m.min(s))
}

#[inline(always)]
fn count_le<T: Acc>(v: &[T], t: T) -> usize {
    v.iter().fold(0u32, |c, &s| c + (s <= t) as u32) as usize
}

/// `sad += add - sub`, lane by lane, and the least of the new sums.
#[inline(always)]
fn update_min<T: Acc>(sad: &mut [T], add: &[T], sub: &[T]) -> T {
    sad.iter_mut()
        .zip(add.iter().zip(sub))
        .fold(T::MAX, |m, (s, (&a, &b))| {
            *s = s.add(a).sub(b);
            m.min(*s)
        })
}

/// The first index of `t` in `v` (which holds it), 16 lanes at a time: each chunk's
/// matches as a bit mask, so the comparison vectorises.
#[inline(always)]
fn first_index_of<T: Acc>(v: &[T], t: T) -> usize {
    let mut chunks = v.chunks_exact(16);
    let mut base = 0;
    for ch in &mut chunks {
        let m = ch
            .iter()
            .enumerate()
            .fold(0u32, |m, (i, &s)| m | (((s == t) as u32) << i));
        if m != 0 {
            return base + m.trailing_zeros() as usize;
        }
        base += 16;
    }
    base + chunks.remainder().iter().position(|&s| s == t).unwrap_or(0)
}

/// The disparity and winning SAD of every pixel before the left-right check, the valid
/// rectangle and the speckle filter: rows outside `y0..y1` and columns outside
/// `lofs..lofs + cols` hold the invalid value (cost 0). Inputs are prefiltered.
pub fn match_prefiltered(
    lp: &Image<u8>,
    rp: &Image<u8>,
    params: &StereoBmParams,
    g: &Geometry,
) -> (Image<i32>, Image<i32>) {
    let wsz = (2 * g.r + 1) as i64;
    // The largest block sum: 2 cap per pixel.
    if 2 * params.prefilter_cap as i64 * wsz * wsz <= i16::MAX as i64 {
        match_with::<i16>(lp, rp, params, g)
    } else {
        match_with::<i32>(lp, rp, params, g)
    }
}

fn match_with<T: Acc>(
    lp: &Image<u8>,
    rp: &Image<u8>,
    params: &StereoBmParams,
    g: &Geometry,
) -> (Image<i32>, Image<i32>) {
    let (w, h) = (g.width as usize, g.height as usize);
    let invalid = params.invalid_value() as i32;
    let mut disp = Image::filled(w as u32, h as u32, invalid).unwrap();
    let mut cost = Image::filled(w as u32, h as u32, 0i32).unwrap();
    // Row bands in parallel; each band starts its column sums afresh (exact integer sums, so
    // the split does not change a value).
    crate::par::row_bands2(
        disp.as_mut_slice(),
        w,
        cost.as_mut_slice(),
        w,
        // A pixel costs about one unit a disparity.
        g.ndisp.max(1) as usize,
        |first, drows, crows| {
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: AVX2 is present, checked just above.
                return unsafe { match_rows_avx2::<T>(lp, rp, params, g, first, drows, crows) };
            }
            match_rows::<T>(lp, rp, params, g, first, drows, crows)
        },
    );
    (disp, cost)
}

/// [`match_rows`] compiled for AVX2 (integer arithmetic: the same result).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn match_rows_avx2<T: Acc>(
    lp: &Image<u8>,
    rp: &Image<u8>,
    params: &StereoBmParams,
    g: &Geometry,
    first: usize,
    drows: &mut [i32],
    crows: &mut [i32],
) {
    match_rows::<T>(lp, rp, params, g, first, drows, crows)
}

/// The source columns of the matcher's extended columns, its disparity count and the
/// prefilter cap.
struct ColumnIndex<'a> {
    lcol: &'a [usize],
    rcol: &'a [usize],
    nd: usize,
    cap: i32,
}

/// Adds row `add` to the column sums (and their texture sums) and, with `sub`, takes that
/// row away. A function, not a closure, so that it inlines into the AVX2 build.
#[inline(always)]
fn update_columns<T: Acc>(
    lp: &Image<u8>,
    rp: &Image<u8>,
    ci: &ColumnIndex<'_>,
    vcol: &mut [T],
    vtex: &mut [i32],
    add: usize,
    sub: Option<usize>,
) {
    let nd = ci.nd;
    let tex = |v: u8| (v as i32 - ci.cap).abs();
    let (la, ra) = (lp.row(add as u32), rp.row(add as u32));
    for (c, (vs, vt)) in vcol.chunks_exact_mut(nd).zip(vtex.iter_mut()).enumerate() {
        let lv = la[ci.lcol[c]];
        let rs = &ra[ci.rcol[c]..ci.rcol[c] + nd];
        match sub {
            None => {
                vs.iter_mut()
                    .zip(rs)
                    .for_each(|(v, &p)| *v = v.add(T::of(lv.abs_diff(p))));
                *vt += tex(lv);
            }
            Some(sub) => {
                let (ls, rsub) = (lp.row(sub as u32), rp.row(sub as u32));
                let lsv = ls[ci.lcol[c]];
                let rss = &rsub[ci.rcol[c]..ci.rcol[c] + nd];
                vs.iter_mut()
                    .zip(rs.iter().zip(rss))
                    .for_each(|(v, (&p, &q))| {
                        *v = v.add(T::of(lv.abs_diff(p))).sub(T::of(lsv.abs_diff(q)))
                    });
                *vt += tex(lv) - tex(lsv);
            }
        }
    }
}

/// [`match_with`] for the output rows `first .. first + drows.len() / width` (`drows`,
/// `crows` those rows of the disparity and cost images).
#[inline(always)]
fn match_rows<T: Acc>(
    lp: &Image<u8>,
    rp: &Image<u8>,
    params: &StereoBmParams,
    g: &Geometry,
    first: usize,
    drows: &mut [i32],
    crows: &mut [i32],
) {
    let w = g.width as usize;
    let (by0, by1) = (first as i32, (first + drows.len() / w) as i32);
    let (y0, y1) = (g.y0.max(by0), g.y1.min(by1));
    let nd = g.ndisp as usize;
    let r = g.r;
    let wsz = (2 * r + 1) as usize;
    let ncols = g.ext_cols() as usize;
    let cap = params.prefilter_cap;
    let lcol: Vec<usize> = (0..ncols as i32).map(|c| g.lcol(c - r) as usize).collect();
    let rcol: Vec<usize> = (0..ncols as i32).map(|c| g.rcol(c - r) as usize).collect();
    // Column sums over the block rows, per extended column and disparity index.
    let mut vcol = vec![T::default(); ncols * nd];
    let mut vtex = vec![0i32; ncols];
    let mut sad = vec![T::default(); nd];
    let cols = ColumnIndex {
        lcol: &lcol,
        rcol: &rcol,
        nd,
        cap,
    };
    let uniq = params.uniqueness_ratio;
    for y in y0..y1 {
        if y == y0 {
            for j in (y - r)..=(y + r) {
                update_columns(lp, rp, &cols, &mut vcol, &mut vtex, j as usize, None);
            }
        } else {
            update_columns(
                lp,
                rp,
                &cols,
                &mut vcol,
                &mut vtex,
                (y + r) as usize,
                Some((y - r - 1) as usize),
            );
        }
        sad.iter_mut().for_each(|s| *s = T::default());
        for c in 0..wsz {
            sad.iter_mut()
                .zip(&vcol[c * nd..(c + 1) * nd])
                .for_each(|(s, &v)| *s = s.add(v));
        }
        let mut tsum: i32 = vtex[..wsz].iter().sum();
        let ry = (y - by0) as usize;
        let drow = &mut drows[ry * w..(ry + 1) * w];
        let crow_start = ry * w;
        let mut min_t = min_of(&sad);
        for x in 0..g.cols as usize {
            if x > 0 {
                let (add, sub) = (
                    &vcol[(x + wsz - 1) * nd..][..nd],
                    &vcol[(x - 1) * nd..][..nd],
                );
                // The update and the least sum in one pass.
                min_t = update_min(&mut sad, add, sub);
                tsum += vtex[x + wsz - 1] - vtex[x - 1];
            }
            let out_x = g.lofs as usize + x;
            if tsum < params.texture_threshold {
                continue;
            }
            let mind = first_index_of(&sad, min_t);
            let minsad = min_t.get();
            if uniq > 0 {
                let thresh = T::clamp_from(minsad + (minsad * uniq / 100));
                let below = count_le(&sad, thresh);
                let lo = mind.saturating_sub(1);
                let hi = (mind + 1).min(nd - 1);
                let near = count_le(&sad[lo..=hi], thresh);
                if below > near {
                    continue;
                }
            }
            let (p, n) = if mind > 0 && mind < nd - 1 {
                (sad[mind + 1].get(), sad[mind - 1].get())
            } else {
                (0, 0)
            };
            let den = p + n - 2 * minsad + (p - n).abs();
            drow[out_x] = subpixel(g.ndisp - mind as i32 - 1 + g.mindisp, p - n, den);
            crows[crow_start + out_x] = minsad;
        }
    }
}

/// OpenCV's `dispDescale` for 16-bit output.
pub fn subpixel(base: i32, diff: i32, den: i32) -> i32 {
    let frac = if den != 0 { diff * 256 / den } else { 0 };
    (base * 256 + frac + 15) >> 4
}

/// OpenCV's `validateDisparity` on rows `g.y0..g.y1`: a pixel is invalidated when both
/// roundings of its disparity land on right-image pixels whose best match (least cost, the
/// leftmost on ties) disagrees by more than `disp12_max_diff` px.
pub fn lr_check(disp: &mut Image<i32>, cost: &Image<i32>, params: &StereoBmParams, g: &Geometry) {
    let w = g.width;
    let invalid = params.invalid_value() as i32;
    let maxdiff = params.disp12_max_diff * DISP_SCALE;
    let min_x1 = (g.mindisp + g.ndisp).max(0);
    let max_x1 = w + g.mindisp.min(0);
    let mut d2 = vec![invalid; w as usize];
    let mut c2 = vec![i32::MAX; w as usize];
    for y in g.y0..g.y1 {
        d2.iter_mut().for_each(|v| *v = invalid);
        c2.iter_mut().for_each(|v| *v = i32::MAX);
        let crow = cost.row(y as u32);
        let drow = disp.row_mut(y as u32);
        for x in min_x1..max_x1 {
            let d = drow[x as usize];
            if d == invalid {
                continue;
            }
            let x2 = (x - ((d + DISP_SCALE / 2) >> 4)) as usize;
            if c2[x2] > crow[x as usize] {
                c2[x2] = crow[x as usize];
                d2[x2] = d;
            }
        }
        for x in min_x1..max_x1 {
            let d = drow[x as usize];
            if d == invalid {
                continue;
            }
            let bad = |xx: i32| {
                (0..w).contains(&xx)
                    && d2[xx as usize] > invalid
                    && (d2[xx as usize] - d).abs() > maxdiff
            };
            if bad(x - (d >> 4)) && bad(x - ((d + DISP_SCALE - 1) >> 4)) {
                drow[x as usize] = invalid;
            }
        }
    }
}

/// OpenCV's `filterSpeckles`: every 4-connected region of pixels other than `invalid`, where
/// neighbours differ by at most `max_diff`, with at most `max_size` pixels is set to `invalid`.
pub fn filter_speckles(disp: &mut Image<i32>, invalid: i32, max_size: i32, max_diff: i32) {
    let (w, h) = (disp.width() as usize, disp.height() as usize);
    let d = disp.as_mut_slice();
    let mut label = vec![0u32; w * h];
    let mut small = vec![false];
    let mut stack = Vec::new();
    for i in 0..w * h {
        if d[i] == invalid {
            continue;
        }
        if label[i] != 0 {
            if small[label[i] as usize] {
                d[i] = invalid;
            }
            continue;
        }
        let l = small.len() as u32;
        label[i] = l;
        stack.push(i);
        let mut count = 0i64;
        while let Some(p) = stack.pop() {
            count += 1;
            let (x, y) = (p % w, p / w);
            let dp = d[p];
            let mut visit = |q: usize, stack: &mut Vec<usize>| {
                if label[q] == 0 && d[q] != invalid && (dp - d[q]).abs() <= max_diff {
                    label[q] = l;
                    stack.push(q);
                }
            };
            if y + 1 < h {
                visit(p + w, &mut stack);
            }
            if y > 0 {
                visit(p - w, &mut stack);
            }
            if x + 1 < w {
                visit(p + 1, &mut stack);
            }
            if x > 0 {
                visit(p - 1, &mut stack);
            }
        }
        let is_small = count <= max_size as i64;
        small.push(is_small);
        if is_small {
            d[i] = invalid;
        }
    }
}

/// Checks a stereo pair: both non-empty and of one size.
pub fn check_pair(left: &Image<u8>, right: &Image<u8>) -> Result<()> {
    ensure_not_empty("left", left)?;
    ensure_not_empty("right", right)?;
    crate::image::ensure_same_size("right", right.dimensions(), "left", left.dimensions())?;
    Ok(())
}

/// Block matching of a rectified pair (see the module docs): the disparity of every left
/// pixel in 1/16 px, invalid pixels at [`StereoBmParams::invalid_value`].
pub fn stereo_bm(
    left: &Image<u8>,
    right: &Image<u8>,
    params: &StereoBmParams,
) -> Result<Image<i16>> {
    check_pair(left, right)?;
    let g = params.geometry(left.width(), left.height())?;
    let lp = prefilter(left, params);
    let rp = prefilter(right, params);
    let (mut disp, cost) = match_prefiltered(&lp, &rp, params, &g);
    if params.uses_lr_check() {
        lr_check(&mut disp, &cost, params, &g);
    }
    let invalid = params.invalid_value() as i32;
    let (x0, x1) = (g.x0, g.x1);
    for y in 0..g.height {
        let row = disp.row_mut(y as u32);
        for (x, v) in row.iter_mut().enumerate() {
            if !(x0..x1).contains(&(x as i32)) || !(g.y0..g.y1).contains(&y) {
                *v = invalid;
            }
        }
    }
    if params.uses_speckle_filter() {
        filter_speckles(
            &mut disp,
            invalid,
            params.speckle_window_size,
            params.speckle_range,
        );
    }
    Image::from_vec(
        disp.width(),
        disp.height(),
        disp.as_slice().iter().map(|&v| v as i16).collect(),
    )
}

/// Depth in metres of every pixel, `focal_px * baseline_m * 16 / disparity`; 0 where the
/// disparity is not positive (invalid or at infinity).
pub fn disparity_to_depth(disp: &Image<i16>, focal_px: f64, baseline_m: f64) -> Result<Vec<f32>> {
    check_camera(focal_px, baseline_m)?;
    let k = focal_px * baseline_m * DISP_SCALE as f64;
    Ok(disp
        .as_slice()
        .iter()
        .map(|&d| if d > 0 { (k / d as f64) as f32 } else { 0.0 })
        .collect())
}

fn check_camera(focal_px: f64, baseline_m: f64) -> Result<()> {
    if !(focal_px.is_finite() && focal_px > 0.0) {
        return Err(Error::invalid(
            "focal_px",
            format!("must be positive and finite, got {focal_px}"),
        ));
    }
    if !(baseline_m.is_finite() && baseline_m > 0.0) {
        return Err(Error::invalid(
            "baseline_m",
            format!("must be positive and finite, got {baseline_m}"),
        ));
    }
    Ok(())
}

/// The disparity window (1/16 px, inclusive) of the distance band `near_m ..= far_m` for a
/// camera of `focal_px` and `baseline_m`: `lo = ceil(16 f B / far)`, `hi = floor(16 f B / near)`
/// (clamped to the `i16` range). Prepared on the host; the mask kernels compare integers.
pub fn band_window(focal_px: f64, baseline_m: f64, near_m: f64, far_m: f64) -> Result<(i32, i32)> {
    check_camera(focal_px, baseline_m)?;
    if !(near_m.is_finite() && near_m > 0.0) {
        return Err(Error::invalid(
            "near_m",
            format!("must be positive and finite, got {near_m}"),
        ));
    }
    if far_m.is_nan() || far_m <= near_m {
        return Err(Error::invalid(
            "far_m",
            format!("must exceed near_m ({near_m}), got {far_m}"),
        ));
    }
    let k = focal_px * baseline_m * DISP_SCALE as f64;
    let lo = if far_m.is_infinite() {
        1.0
    } else {
        (k / far_m).ceil().max(1.0)
    };
    let hi = (k / near_m).floor();
    Ok((
        lo.min(i16::MAX as f64) as i32,
        hi.min(i16::MAX as f64) as i32,
    ))
}

/// IVVI's distance filter: 255 where the disparity lies in `window` (from [`band_window`]),
/// else 0.
pub fn disparity_band_mask(disp: &Image<i16>, window: (i32, i32)) -> Image<u8> {
    let (lo, hi) = window;
    Image::from_vec(
        disp.width(),
        disp.height(),
        disp.as_slice()
            .iter()
            .map(|&d| {
                if (lo..=hi).contains(&(d as i32)) {
                    255
                } else {
                    0
                }
            })
            .collect(),
    )
    .unwrap()
}

/// A plane of disparities over the image, `t(x, y) = (a x + b y + c) / 256` in 1/16 px
/// ([`DISP_SCALE`]): the disparity a surface such as the ground would have at each pixel.
/// [`disparity_above_plane`] keeps what is nearer than it. Built on the host (for example by a
/// robust fit to matched points); the kernels compare integers only.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DisparityPlane {
    /// Change of the threshold a column, 1/4096 px a pixel; `|a| <= 2^14`.
    pub a: i32,
    /// Change a row, 1/4096 px a pixel; `|b| <= 2^14`.
    pub b: i32,
    /// The threshold at pixel (0, 0), 1/4096 px; `|c| <= 2^29`.
    pub c: i32,
}

impl DisparityPlane {
    /// Largest `|a|` and `|b|` (4 px of disparity a pixel).
    pub const MAX_SLOPE: i32 = 1 << 14;
    /// Largest `|c|`.
    pub const MAX_OFFSET: i32 = 1 << 29;

    /// The plane `d(x, y) = ax x + by y + c0` (px of disparity; `ax`, `by` px a pixel),
    /// rounded to the fixed point. Errors name the coefficient that is not finite or too large.
    pub fn from_px(ax: f64, by: f64, c0: f64) -> Result<Self> {
        let q = 256.0 * DISP_SCALE as f64;
        let fix = |name: &'static str, v: f64, max: i32| -> Result<i32> {
            let r = (v * q).round();
            if !(r.is_finite() && r.abs() <= max as f64) {
                return Err(Error::invalid(
                    name,
                    format!("{v} px is not finite or beyond {} px", max as f64 / q),
                ));
            }
            Ok(r as i32)
        };
        Ok(DisparityPlane {
            a: fix("ax", ax, Self::MAX_SLOPE)?,
            b: fix("by", by, Self::MAX_SLOPE)?,
            c: fix("c0", c0, Self::MAX_OFFSET)?,
        })
    }

    /// Checks the coefficients' bounds (so no sum overflows `i32` on images up to 32768 px).
    pub fn validate(&self) -> Result<()> {
        for (name, v, max) in [
            ("a", self.a, Self::MAX_SLOPE),
            ("b", self.b, Self::MAX_SLOPE),
            ("c", self.c, Self::MAX_OFFSET),
        ] {
            if v.unsigned_abs() > max as u32 {
                return Err(Error::invalid(name, format!("{v} is beyond +-{max}")));
            }
        }
        Ok(())
    }

    /// The threshold at `(x, y)` in 1/4096 px.
    #[inline]
    pub fn at(&self, x: u32, y: u32) -> i32 {
        self.a * x as i32 + self.b * y as i32 + self.c
    }
}

/// 255 where a valid disparity (at least `min_valid`, 1/16 px) lies above `plane`
/// (`256 d > t(x, y)`), else 0: the structure nearer than a surface, such as a line hanging
/// above the ground. Errors on an empty image or a plane out of bounds.
pub fn disparity_above_plane(
    disp: &Image<i16>,
    plane: &DisparityPlane,
    min_valid: i32,
) -> Result<Image<u8>> {
    ensure_not_empty("disp", disp)?;
    plane.validate()?;
    let w = disp.width() as usize;
    let mut out = Image::<u8>::new(disp.width(), disp.height())?;
    for (y, (row, o)) in disp
        .as_slice()
        .chunks_exact(w)
        .zip(out.as_mut_slice().chunks_exact_mut(w))
        .enumerate()
    {
        let t0 = plane.at(0, y as u32);
        for (x, (&d, o)) in row.iter().zip(o.iter_mut()).enumerate() {
            let d = d as i32;
            *o = if d >= min_valid && d * 256 > t0 + plane.a * x as i32 {
                255
            } else {
                0
            };
        }
    }
    Ok(out)
}

/// A false-colour rendering: valid disparities from `min_disparity` (blue, far) to
/// `min_disparity + num_disparities` (red, near) on a jet-like ramp, invalid pixels black.
pub fn false_colour(disp: &Image<i16>, params: &StereoBmParams) -> RgbImage {
    let lo = params.min_disparity * DISP_SCALE;
    let span = (params.num_disparities * DISP_SCALE).max(1);
    let invalid = params.invalid_value();
    let px: Vec<[u8; 3]> = disp
        .as_slice()
        .iter()
        .map(|&d| {
            if d == invalid {
                return [0, 0, 0];
            }
            let t = ((d as i32 - lo) * 1020 / span).clamp(0, 1020);
            // Blue -> cyan -> green -> yellow -> red in four linear pieces.
            let f = (t % 255) as u8;
            match t / 255 {
                0 => [0, f, 255],
                1 => [0, 255, 255 - f],
                2 => [f, 255, 0],
                3 => [255, 255 - f, 0],
                _ => [255, 0, 0],
            }
        })
        .collect();
    Image::from_vec(disp.width(), disp.height(), px).unwrap()
}

/// Error measures of a disparity map against ground truth over the pixels where the truth
/// is known.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DisparityErrors {
    /// Pixels with known ground truth.
    pub known: u64,
    /// Fraction of those without a valid disparity.
    pub invalid: f64,
    /// Fraction of those whose disparity is valid and off by more than 1 px, over the
    /// valid ones (Middlebury's bad-1.0 over non-occluded valid pixels).
    pub bad1: f64,
    /// The same with 2 px (bad-2.0).
    pub bad2: f64,
    /// Mean absolute error over valid known pixels, px.
    pub mean_abs: f64,
}

/// Compares `disp` (1/16 px) with ground truth `gt` of `gt_scale` levels a pixel (0 =
/// unknown), as the Middlebury files store it (tsukuba 16, venus 8, aloe 1).
pub fn disparity_errors(
    disp: &Image<i16>,
    gt: &Image<u8>,
    gt_scale: f64,
    invalid: i16,
) -> Result<DisparityErrors> {
    crate::image::ensure_same_size("gt", gt.dimensions(), "disp", disp.dimensions())?;
    if !(gt_scale.is_finite() && gt_scale > 0.0) {
        return Err(Error::invalid("gt_scale", "must be positive and finite"));
    }
    let (mut known, mut valid, mut b1, mut b2, mut sum) = (0u64, 0u64, 0u64, 0u64, 0f64);
    for (&d, &t) in disp.as_slice().iter().zip(gt.as_slice()) {
        if t == 0 {
            continue;
        }
        known += 1;
        if d == invalid {
            continue;
        }
        valid += 1;
        let e = (d as f64 / DISP_SCALE as f64 - t as f64 / gt_scale).abs();
        sum += e;
        b1 += (e > 1.0) as u64;
        b2 += (e > 2.0) as u64;
    }
    let v = valid.max(1) as f64;
    Ok(DisparityErrors {
        known,
        invalid: (known - valid) as f64 / known.max(1) as f64,
        bad1: b1 as f64 / v,
        bad2: b2 as f64 / v,
        mean_abs: sum / v,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn textured(w: u32, h: u32, seed: u32) -> Image<u8> {
        Image::from_fn(w, h, |x, y| {
            let v = (x.wrapping_mul(2654435761) ^ y.wrapping_mul(40503) ^ seed)
                .wrapping_mul(2246822519);
            (v >> 24) as u8
        })
        .unwrap()
    }

    #[test]
    fn constant_shift_is_found_exactly() {
        let right = textured(120, 60, 7);
        let shift = 9u32;
        let left = Image::from_fn(120, 60, |x, y| {
            right.get(x.saturating_sub(shift), y).unwrap()
        })
        .unwrap();
        let p = StereoBmParams {
            num_disparities: 16,
            block_size: 9,
            ..Default::default()
        };
        let d = stereo_bm(&left, &right, &p).unwrap();
        let g = p.geometry(120, 60).unwrap();
        let mut n = 0;
        for y in g.y0..g.y1 {
            for x in g.x0..g.x1 {
                let v = d.get(x as u32, y as u32).unwrap();
                // Sub-pixel refinement may move the exact shift by a fraction.
                let ok = (v - 9 * 16).abs() <= 8;
                assert!(ok || v == p.invalid_value(), "({x},{y}) = {v}");
                n += ok as u32;
            }
        }
        assert!(n > 3000, "{n} pixels matched");
    }

    #[test]
    fn speckles_are_sized_by_connectivity() {
        let mut d = Image::from_vec(
            5,
            3,
            vec![
                0, 0, 5, 5, 9, //
                0, 0, 5, -16, 9, //
                7, 0, 5, -16, 9,
            ],
        )
        .unwrap();
        filter_speckles(&mut d, -16, 3, 1);
        assert_eq!(
            d.as_slice(),
            &[0, 0, 5, 5, -16, 0, 0, 5, -16, -16, -16, 0, 5, -16, -16]
        );
    }

    #[test]
    fn opencv_checks() {
        let p = StereoBmParams::default();
        assert!(p.geometry(100, 100).is_ok());
        for bad in [
            StereoBmParams {
                num_disparities: 24,
                ..p
            },
            StereoBmParams {
                num_disparities: 0,
                ..p
            },
            StereoBmParams {
                block_size: 20,
                ..p
            },
            StereoBmParams { block_size: 3, ..p },
            StereoBmParams {
                prefilter_cap: 0,
                ..p
            },
            StereoBmParams {
                prefilter_size: 4,
                ..p
            },
            StereoBmParams {
                num_disparities: 96,
                ..p
            },
        ] {
            assert!(
                matches!(bad.geometry(100, 100), Err(Error::InvalidInput { .. })),
                "{bad:?}"
            );
        }
        assert!(p.geometry(20, 100).is_err());
    }
}
