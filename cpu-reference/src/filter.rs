//! Gaussian blur, Gaussian pyramid, Sobel derivatives and gradient magnitudes on `u8` images:
//! the CPU reference of `shaders/filter.wgsl`.
//!
//! All arithmetic is integer and equals OpenCV's 8-bit paths byte for byte:
//! - [`gaussian_blur`]: OpenCV's bit-exact fixed point — taps in Q8 (sum 256), the row pass
//!   kept exact (at most 255 * 256), the column pass rounded once: `(sum + 2^15) >> 16`.
//! - [`pyr_down`]: taps `1 4 6 4 1` in both directions, `(sum + 128) >> 8`.
//! - [`sobel`]: 3x3 integer kernels (`getDerivKernels`, unnormalised) into `i16`.
//!
//! The border is [`Border::Reflect101`] (OpenCV's default) unless stated.

use crate::border::Border;
use crate::error::{Error, Result};
use crate::image::{ensure_not_empty, Image, Pixel, PixelFormat};

/// A Gaussian kernel in Q8 fixed point (taps sum to 256), built once on the host and read by
/// both the CPU reference and the GPU.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct GaussianKernel {
    taps: Vec<u32>,
}

impl GaussianKernel {
    /// The kernel of `ksize` (3, 5 or 7) taps for `sigma` in pixels; `sigma <= 0` derives it
    /// from the size as OpenCV does (`0.3 * ((ksize - 1) * 0.5 - 1) + 0.8`, which for these
    /// sizes is OpenCV's exact table: `1 2 1`/4, `1 4 6 4 1`/16, `1 3.5 7 9 7 3.5 1`/32).
    ///
    /// For `sigma > 0` the taps follow OpenCV's `getGaussianKernelBitExact` and its
    /// error-diffusion rounding to Q8 (outer taps first, the centre takes the remainder).
    pub fn new(ksize: u32, sigma: f64) -> Result<Self> {
        if !matches!(ksize, 3 | 5 | 7) {
            return Err(Error::invalid(
                "ksize",
                format!("{ksize} is not supported; use 3, 5 or 7"),
            ));
        }
        if !sigma.is_finite() {
            return Err(Error::invalid("sigma", format!("{sigma} is not finite")));
        }
        let n = ksize as usize;
        let half = n / 2;
        let exact: Vec<f64> = if sigma <= 0.0 {
            let t: &[f64] = match n {
                3 => &[0.25, 0.5, 0.25],
                5 => &[0.0625, 0.25, 0.375, 0.25, 0.0625],
                _ => &[
                    0.03125, 0.109375, 0.21875, 0.28125, 0.21875, 0.109375, 0.03125,
                ],
            };
            t.to_vec()
        } else {
            let scale = -0.125 / (sigma * sigma);
            let vals: Vec<f64> = (0..half)
                .map(|i| {
                    let x = 1 - n as i64 + 2 * i as i64;
                    ((x * x) as f64 * scale).exp()
                })
                .collect();
            let sum = 2.0 * vals.iter().sum::<f64>() + 1.0;
            let mul = 1.0 / sum;
            let mut k = vec![0.0; n];
            for (i, v) in vals.iter().enumerate() {
                k[i] = v * mul;
                k[n - 1 - i] = v * mul;
            }
            k[half] = mul;
            k
        };
        let mut taps = vec![0u32; n];
        let mut err = 0.0f64;
        let mut sum = 0u32;
        for i in 0..half {
            let adj = exact[i] * 256.0 + err;
            let v = adj.round_ties_even();
            err = adj - v;
            taps[i] = v as u32;
            taps[n - 1 - i] = v as u32;
            sum += 2 * v as u32;
        }
        taps[half] = 256 - sum;
        Ok(GaussianKernel { taps })
    }

    /// The taps, Q8 (sum 256), left to right.
    pub fn taps(&self) -> &[u32] {
        &self.taps
    }

    /// Half the size: taps reach `radius` pixels either side.
    pub fn radius(&self) -> u32 {
        (self.taps.len() / 2) as u32
    }
}

/// The integer lanes of [`separable`]: `i16` (16 lanes of AVX2) where the result fits 16 bits,
/// else `i32`. Arithmetic wraps, so it is exact modulo 2^16 (or 2^32) whatever the order.
trait Lane: Copy + Default + Send + Sync + 'static {
    fn from_u8(v: u8) -> Self;
    fn from_tap(t: i32) -> Self;
    /// `self * t`, wrapping.
    fn times(self, t: Self) -> Self;
    /// `self + a * t`, wrapping.
    fn mul_add(self, a: Self, t: Self) -> Self;
    /// `self + a`, wrapping.
    fn add(self, a: Self) -> Self;
    /// `self - a`, wrapping.
    fn sub(self, a: Self) -> Self;
}

/// `Lane` for a primitive integer: wrapping arithmetic, taps and pixels by `as`.
macro_rules! lane {
    ($($t:ty),*) => {$(
        impl Lane for $t {
            #[inline(always)]
            fn from_u8(v: u8) -> Self {
                v as $t
            }
            #[inline(always)]
            fn from_tap(t: i32) -> Self {
                t as $t
            }
            #[inline(always)]
            fn times(self, t: Self) -> Self {
                self.wrapping_mul(t)
            }
            #[inline(always)]
            fn mul_add(self, a: Self, t: Self) -> Self {
                self.wrapping_add(a.wrapping_mul(t))
            }
            #[inline(always)]
            fn add(self, a: Self) -> Self {
                self.wrapping_add(a)
            }
            #[inline(always)]
            fn sub(self, a: Self) -> Self {
                self.wrapping_sub(a)
            }
        }
    )*};
}
lane!(i16, i32);

/// How a list of taps mirrors about its centre.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Fold {
    /// `t[j] == t[n - 1 - j]`.
    Symmetric,
    /// `t[j] == -t[n - 1 - j]` (so the centre tap is 0).
    Antisymmetric,
    None,
}

impl Fold {
    fn of(t: &[i32]) -> Fold {
        let n = t.len();
        if (0..n).all(|j| t[j] == t[n - 1 - j]) {
            Fold::Symmetric
        } else if (0..n).all(|j| t[j] == -t[n - 1 - j]) {
            Fold::Antisymmetric
        } else {
            Fold::None
        }
    }
}

/// The row pass's lanes `H` made from the column pass's `V`: the same for 16-bit filters;
/// for 32-bit row passes after a 16-bit column pass (the Gaussian), the column sums are read
/// as unsigned (exact when the column taps are non-negative and a sum stays under 2^16).
trait Widen<V>: Lane {
    fn widen(v: V) -> Self;
}

impl Widen<i16> for i16 {
    #[inline(always)]
    fn widen(v: i16) -> i16 {
        v
    }
}

impl Widen<i16> for i32 {
    #[inline(always)]
    fn widen(v: i16) -> i32 {
        v as u16 as i32
    }
}

impl Widen<i32> for i32 {
    #[inline(always)]
    fn widen(v: i32) -> i32 {
        v
    }
}

/// A separable integer filter of a `u8` image: output pixel `(x, y)` is the exact sum
/// `sum_k sum_j col_taps[k] * row_taps[j] * src[b(step*y + k - rc)][b(step*x + j - rr)]`
/// (`b` the border, `rr`, `rc` the taps' radii), handed a row at a time to
/// `finish(sums, out_row)`.
///
/// Each row is made column pass first (the `col_taps` over whole source rows, contiguous),
/// then row pass over that one row, padded by the border; for `step == 2` the row is split
/// into its even and odd columns so that the decimated pass reads contiguous memory too. Row
/// bands run on the current thread pool ([`crate::par`]); nothing image-sized is allocated
/// but the output.
///
/// The lanes `T` are `i16` where the exact result fits 16 bits (signed, or unsigned read back
/// through `as u16`): wrapping arithmetic is exact modulo 2^16, so intermediate overflow does
/// not matter. On x86-64 with AVX2 the code is compiled a second time for AVX2 and chosen at
/// run time; integer arithmetic either way, so the results are the same.
#[allow(clippy::too_many_arguments)]
fn separable<V: Lane, T: Widen<V>, O: Pixel>(
    src: &Image<u8>,
    row_taps: &[i32],
    col_taps: &[i32],
    step: usize,
    border: Border,
    out: &mut Image<O>,
    direct: bool,
    finish: impl Fn(&[T], &mut [O]) + Sync + Send,
) {
    let out_w = out.width() as usize;
    let band = |y0: usize, rows: &mut [O]| {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: AVX2 is present, checked just above.
            unsafe {
                return separable_band_avx2::<V, T, O>(
                    src, row_taps, col_taps, step, border, y0, rows, out_w, direct, &finish,
                );
            }
        }
        separable_band::<V, T, O>(
            src, row_taps, col_taps, step, border, y0, rows, out_w, direct, &finish,
        )
    };
    crate::par::row_bands(out.as_mut_slice(), out_w, band);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
unsafe fn separable_band_avx2<V: Lane, T: Widen<V>, O: Copy + 'static>(
    src: &Image<u8>,
    row_taps: &[i32],
    col_taps: &[i32],
    step: usize,
    border: Border,
    y0: usize,
    rows: &mut [O],
    out_w: usize,
    direct: bool,
    finish: &impl Fn(&[T], &mut [O]),
) {
    separable_band(
        src, row_taps, col_taps, step, border, y0, rows, out_w, direct, finish,
    )
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn separable_band<V: Lane, T: Widen<V>, O: Copy + 'static>(
    src: &Image<u8>,
    row_taps: &[i32],
    col_taps: &[i32],
    step: usize,
    border: Border,
    y0: usize,
    rows: &mut [O],
    out_w: usize,
    direct: bool,
    finish: &impl Fn(&[T], &mut [O]),
) {
    let (w, h) = (src.width() as usize, src.height() as usize);
    let (rr, rc) = (row_taps.len() / 2, col_taps.len() / 2);
    let n = row_taps.len();
    let rt: Vec<T> = row_taps.iter().map(|&t| T::from_tap(t)).collect();
    let ct: Vec<V> = col_taps.iter().map(|&t| V::from_tap(t)).collect();
    // Symmetric taps (Gaussians, pyrDown, Sobel's smoothing) add pairs of rows or columns
    // first, antisymmetric ones (the first derivative) subtract them: half the passes and
    // multiplies. Taps j and n - 1 - j have the same parity, so with `step == 2` a pair of
    // columns comes from one of the even / odd rows.
    let (row_fold, col_fold) = (Fold::of(row_taps), Fold::of(col_taps));
    let nc = col_taps.len();
    // Column sums of the source columns -rr..w+rr.
    let mut vs = vec![V::default(); w];
    let mut v = vec![T::default(); w + 2 * rr];
    let half = v.len().div_ceil(2);
    let (mut even, mut odd) = if step == 2 {
        (vec![T::default(); half], vec![T::default(); half])
    } else {
        (Vec::new(), Vec::new())
    };
    // `direct`: the row pass writes the output row itself (no `finish`).
    assert!(!direct || std::any::TypeId::of::<O>() == std::any::TypeId::of::<T>());
    let mut acc = vec![T::default(); if direct { 0 } else { out_w }];
    // Where the column and row lanes are one type, the column pass writes straight into the
    // padded row (no widening copy).
    let same = std::any::TypeId::of::<V>() == std::any::TypeId::of::<T>();
    for (i, orow) in rows.chunks_exact_mut(out_w).enumerate() {
        let y = y0 + i;
        let vs: &mut [V] = if same {
            // SAFETY: V and T are the same type (checked just above), and v[rr..rr + w] is
            // in bounds.
            unsafe { std::slice::from_raw_parts_mut(v[rr..].as_mut_ptr() as *mut V, w) }
        } else {
            &mut vs
        };
        let row = |k: usize| {
            let sy = border.index((step * y + k) as i64 - rc as i64, h);
            &src.row(sy as u32)[..w]
        };
        match col_fold {
            Fold::Symmetric | Fold::Antisymmetric => {
                // The centre row (or zeros), then one pass a pair of rows.
                if col_fold == Fold::Symmetric {
                    let c = ct[rc];
                    vs.iter_mut()
                        .zip(row(rc))
                        .for_each(|(d, &s)| *d = V::from_u8(s).times(c));
                } else {
                    vs.fill(V::default());
                }
                let anti = col_fold == Fold::Antisymmetric;
                for k in 0..rc {
                    if col_taps[k] == 0 {
                        continue;
                    }
                    let (t, a, b) = (ct[k], row(k), row(nc - 1 - k));
                    vs.iter_mut()
                        .zip(a.iter().zip(b))
                        .for_each(|(d, (&p, &q))| {
                            let (p, q) = (V::from_u8(p), V::from_u8(q));
                            *d = d.mul_add(if anti { p.sub(q) } else { p.add(q) }, t)
                        });
                }
            }
            Fold::None => {
                for (k, &t) in ct.iter().enumerate() {
                    if k == 0 {
                        vs.iter_mut()
                            .zip(row(k))
                            .for_each(|(d, &s)| *d = V::from_u8(s).times(t));
                    } else {
                        vs.iter_mut()
                            .zip(row(k))
                            .for_each(|(d, &s)| *d = d.mul_add(V::from_u8(s), t));
                    }
                }
            }
        }
        if !same {
            v[rr..rr + w]
                .iter_mut()
                .zip(vs.iter())
                .for_each(|(d, &s)| *d = T::widen(s));
        }
        for p in 0..rr {
            v[p] = v[rr + border.index(p as i64 - rr as i64, w)];
            v[rr + w + p] = v[rr + border.index((w + p) as i64, w)];
        }
        if step == 2 {
            let pairs = v.len() / 2;
            for (j, pair) in v[..2 * pairs].chunks_exact(2).enumerate() {
                even[j] = pair[0];
                odd[j] = pair[1];
            }
            if !v.len().is_multiple_of(2) {
                even[pairs] = v[v.len() - 1];
            }
        }
        let from = |j: usize| -> &[T] {
            match step {
                1 => &v[j..j + out_w],
                _ if j.is_multiple_of(2) => &even[j / 2..j / 2 + out_w],
                _ => &odd[j / 2..j / 2 + out_w],
            }
        };
        let acc: &mut [T] = if direct {
            // SAFETY: `direct` is only set where O and T are one type (asserted on entry),
            // and `orow` holds `out_w` of them.
            unsafe { std::slice::from_raw_parts_mut(orow.as_mut_ptr() as *mut T, out_w) }
        } else {
            &mut acc
        };
        if row_fold != Fold::None {
            let mut start = 0;
            if row_fold == Fold::Symmetric {
                let c = rt[rr];
                acc.iter_mut()
                    .zip(from(rr))
                    .for_each(|(a, &s)| *a = s.times(c));
            } else {
                // The first pair assigns.
                match (0..rr).find(|&j| row_taps[j] != 0) {
                    Some(j) => {
                        let t = rt[j];
                        acc.iter_mut()
                            .zip(from(j).iter().zip(from(n - 1 - j)))
                            .for_each(|(a, (&p, &q))| *a = p.sub(q).times(t));
                        start = j + 1;
                    }
                    None => acc.fill(T::default()),
                }
            }
            let anti = row_fold == Fold::Antisymmetric;
            for j in start..rr {
                if row_taps[j] == 0 {
                    continue;
                }
                let t = rt[j];
                acc.iter_mut()
                    .zip(from(j).iter().zip(from(n - 1 - j)))
                    .for_each(|(a, (&p, &q))| {
                        *a = a.mul_add(if anti { p.sub(q) } else { p.add(q) }, t)
                    });
            }
        } else {
            let mut first = true;
            for (j, &t) in rt.iter().enumerate() {
                if row_taps[j] == 0 {
                    continue;
                }
                if first {
                    acc.iter_mut()
                        .zip(from(j))
                        .for_each(|(a, &s)| *a = s.times(t));
                    first = false;
                } else {
                    acc.iter_mut()
                        .zip(from(j))
                        .for_each(|(a, &s)| *a = a.mul_add(s, t));
                }
            }
        }
        if !direct {
            finish(acc, orow);
        }
    }
}

/// Gaussian blur with `ksize` (3, 5 or 7) taps and `sigma` pixels (`<= 0`: from the size),
/// border reflect-101. Equals `cv2.GaussianBlur(img, (k, k), sigma)` on `u8`.
pub fn gaussian_blur(img: &Image<u8>, ksize: u32, sigma: f64) -> Result<Image<u8>> {
    gaussian_blur_with(img, &GaussianKernel::new(ksize, sigma)?)
}

/// Gaussian blur with a prepared kernel (see [`gaussian_blur`]).
pub fn gaussian_blur_with(img: &Image<u8>, kernel: &GaussianKernel) -> Result<Image<u8>> {
    ensure_not_empty("img", img)?;
    let taps: Vec<i32> = kernel.taps().iter().map(|&t| t as i32).collect();
    let mut out = Image::<u8>::new(img.width(), img.height())?;
    // Column sums reach 255 * 256 (16-bit lanes, read as unsigned), the whole sum
    // 255 * 256 * 256 (32-bit lanes for the row pass).
    separable::<i16, i32, u8>(
        img,
        &taps,
        &taps,
        1,
        Border::Reflect101,
        &mut out,
        false,
        |acc, o| {
            o.iter_mut()
                .zip(acc)
                .for_each(|(o, &a)| *o = ((a + (1 << 15)) >> 16) as u8);
        },
    );
    Ok(out)
}

/// The size of [`pyr_down`]'s output: `((w + 1) / 2, (h + 1) / 2)`.
pub fn pyr_down_size(width: u32, height: u32) -> (u32, u32) {
    (width.div_ceil(2), height.div_ceil(2))
}

/// One pyramid level down: 5x5 Gaussian (`1 4 6 4 1` squared, /256) then every other row and
/// column, border reflect-101. Equals `cv2.pyrDown(img)`.
pub fn pyr_down(img: &Image<u8>) -> Result<Image<u8>> {
    ensure_not_empty("img", img)?;
    let (ow, oh) = pyr_down_size(img.width(), img.height());
    const TAPS: [i32; 5] = [1, 4, 6, 4, 1];
    let mut out = Image::<u8>::new(ow, oh)?;
    // The sum is at most 255 * 256 = 65280 (+ 128 for rounding): exact in 16-bit lanes,
    // read as unsigned.
    separable::<i16, i16, u8>(
        img,
        &TAPS,
        &TAPS,
        2,
        Border::Reflect101,
        &mut out,
        false,
        |acc, o| {
            o.iter_mut()
                .zip(acc)
                .for_each(|(o, &a)| *o = ((a as u16).wrapping_add(128) >> 8) as u8);
        },
    );
    Ok(out)
}

/// A Gaussian pyramid of `levels` images: `[img, pyr_down(img), ...]` (`levels` in
/// 1..=[`MAX_PYRAMID_LEVELS`]).
pub fn pyramid(img: &Image<u8>, levels: u32) -> Result<Vec<Image<u8>>> {
    ensure_not_empty("img", img)?;
    check_levels(levels)?;
    let mut v = vec![img.clone()];
    for _ in 1..levels {
        let next = pyr_down(v.last().unwrap())?;
        v.push(next);
    }
    Ok(v)
}

/// The most levels a pyramid may have: a [`crate::MAX_SIDE`] (32,768 px) side is 1 px after
/// 15 halvings, and every level after that would be another 1x1 image.
pub const MAX_PYRAMID_LEVELS: u32 = 16;

/// Checks a pyramid's level count: 1..=[`MAX_PYRAMID_LEVELS`].
pub fn check_levels(levels: u32) -> Result<()> {
    if !(1..=MAX_PYRAMID_LEVELS).contains(&levels) {
        return Err(Error::invalid(
            "levels",
            format!("{levels} is not in 1..={MAX_PYRAMID_LEVELS}"),
        ));
    }
    Ok(())
}

/// The 3-tap derivative kernels of OpenCV's `getDerivKernels(order, 3)`, unnormalised.
pub fn deriv_taps(order: u32) -> [i32; 3] {
    match order {
        0 => [1, 2, 1],
        1 => [-1, 0, 1],
        _ => [1, -2, 1],
    }
}

/// Checks Sobel's orders and aperture.
pub fn check_sobel(dx: u32, dy: u32, ksize: u32) -> Result<()> {
    if ksize != 3 {
        return Err(Error::invalid(
            "ksize",
            format!("{ksize} is not supported; use 3"),
        ));
    }
    if dx > 2 || dy > 2 || dx + dy == 0 {
        return Err(Error::invalid(
            "dx, dy",
            format!("orders ({dx}, {dy}) unsupported: each 0..=2, not both 0"),
        ));
    }
    Ok(())
}

/// Sobel derivative of order (`dx`, `dy`) with a 3x3 aperture (`ksize` must be 3), into
/// `i16` without scaling. Equals `cv2.Sobel(img, cv2.CV_16S, dx, dy, ksize=3,
/// borderType=...)` for reflect-101 (OpenCV's default) or replicate.
pub fn sobel(img: &Image<u8>, dx: u32, dy: u32, ksize: u32, border: Border) -> Result<Image<i16>> {
    ensure_not_empty("img", img)?;
    check_sobel(dx, dy, ksize)?;
    let mut out = Image::<i16>::new(img.width(), img.height())?;
    // |sum| <= 255 * 4 * 4 (the taps' absolute sums are at most 4): exact in 16-bit lanes.
    separable::<i16, i16, i16>(
        img,
        &deriv_taps(dx),
        &deriv_taps(dy),
        1,
        border,
        &mut out,
        true,
        |_, _| {},
    );
    Ok(out)
}

fn same_size(gx: &Image<i16>, gy: &Image<i16>) -> Result<()> {
    ensure_not_empty("gx", gx)?;
    crate::image::ensure_same_size("gy", gy.dimensions(), "gx", gx.dimensions())?;
    Ok(())
}

/// `floor(sqrt(v))` for any `u32`, exactly (integer Newton-free bit method, as the shader).
pub fn isqrt(v: u32) -> u32 {
    let mut rem = v;
    let mut root = 0u32;
    let mut bit = 1u32 << 30;
    while bit > rem {
        bit >>= 2;
    }
    while bit != 0 {
        if rem >= root + bit {
            rem -= root + bit;
            root = (root >> 1) + bit;
        } else {
            root >>= 1;
        }
        bit >>= 2;
    }
    root
}

/// Gradient-magnitude norms of [`magnitude`] (and of the GPU crate's `magnitude` and
/// `Recorder::magnitude`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Norm {
    /// `|gx| + |gy|` as `u16`.
    L1,
    /// `floor(sqrt(gx² + gy²))` as `u16` (integer square root).
    L2,
    /// `gx² + gy²` as `u32`.
    L2Squared,
}

impl Norm {
    /// The pixel format of this norm's magnitude: `U16` for L1 and L2, `U32` for L2Squared.
    pub const fn format(self) -> PixelFormat {
        match self {
            Norm::L1 | Norm::L2 => PixelFormat::U16,
            Norm::L2Squared => PixelFormat::U32,
        }
    }

    /// `Ok` when `format` is this norm's [`Norm::format`], else an error naming `norm`.
    pub fn ensure_format(self, format: PixelFormat) -> Result<()> {
        if format == self.format() {
            return Ok(());
        }
        Err(Error::invalid(
            "norm",
            format!("{self:?} gives {:?} pixels, not {format:?}", self.format()),
        ))
    }

    /// The magnitude of one gradient, exactly (the kernels' arithmetic).
    #[inline]
    pub fn of(self, gx: i16, gy: i16) -> u32 {
        let sq = || (gx as i32 * gx as i32 + gy as i32 * gy as i32) as u32;
        match self {
            Norm::L1 => gx.unsigned_abs() as u32 + gy.unsigned_abs() as u32,
            Norm::L2 => isqrt(sq()),
            Norm::L2Squared => sq(),
        }
    }
}

/// The pixel types a gradient magnitude comes in: `u16` (L1, L2) and `u32` (L2Squared).
pub trait MagnitudePixel: Pixel + sealed::Sealed {}
impl MagnitudePixel for u16 {}
impl MagnitudePixel for u32 {}
mod sealed {
    pub trait Sealed {}
    impl Sealed for u16 {}
    impl Sealed for u32 {}
}

/// Gradient magnitude of Sobel gradients `gx`, `gy` under `norm`, exact; `T` is the norm's
/// pixel type ([`Norm::format`]): `u16` for L1 and L2, `u32` for L2Squared.
///
/// Errors: `gx` empty, `gy` of another size, or `T` not the norm's type (named `norm`).
///
/// ```
/// use vehicle_vision_cpu::filter::{magnitude, Norm};
/// use vehicle_vision_cpu::Image;
/// let gx = Image::<i16>::from_vec(2, 1, vec![3, -300]).unwrap();
/// let gy = Image::<i16>::from_vec(2, 1, vec![-4, 400]).unwrap();
/// let l1: Image<u16> = magnitude(&gx, &gy, Norm::L1).unwrap();
/// let l2: Image<u16> = magnitude(&gx, &gy, Norm::L2).unwrap();
/// let sq: Image<u32> = magnitude(&gx, &gy, Norm::L2Squared).unwrap();
/// assert_eq!((l1.as_slice(), l2.as_slice(), sq.as_slice()), (&[7, 700][..], &[5, 500][..], &[25, 250_000][..]));
/// assert!(magnitude::<u32>(&gx, &gy, Norm::L1).is_err());
/// ```
pub fn magnitude<T: MagnitudePixel>(
    gx: &Image<i16>,
    gy: &Image<i16>,
    norm: Norm,
) -> Result<Image<T>> {
    same_size(gx, gy)?;
    norm.ensure_format(T::FORMAT)?;
    fn map<T: Pixel>(gx: &[i16], gy: &[i16], f: impl Fn(i16, i16) -> u32) -> Vec<T> {
        gx.iter()
            .zip(gy)
            .map(|(&a, &b)| T::from_bits(f(a, b)))
            .collect()
    }
    let (a, b) = (gx.as_slice(), gy.as_slice());
    // One loop a norm, so that each vectorises.
    let data = match norm {
        Norm::L1 => map(a, b, |x, y| Norm::L1.of(x, y)),
        Norm::L2 => map(a, b, |x, y| Norm::L2.of(x, y)),
        Norm::L2Squared => map(a, b, |x, y| Norm::L2Squared.of(x, y)),
    };
    Image::from_vec(gx.width(), gx.height(), data)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pyramid_levels_are_bounded() {
        // A huge count used to loop for ever at 1x1 (found by tests/robustness.rs).
        let one = Image::<u8>::filled(1, 1, 5).unwrap();
        for bad in [0, MAX_PYRAMID_LEVELS + 1, u32::MAX] {
            let e = pyramid(&one, bad).unwrap_err();
            assert!(
                matches!(e, Error::InvalidInput { arg: "levels", .. }),
                "{e}"
            );
        }
        let p = pyramid(&one, MAX_PYRAMID_LEVELS).unwrap();
        assert_eq!(p.len(), MAX_PYRAMID_LEVELS as usize);
        assert!(p.iter().all(|l| l == &one));
    }

    #[test]
    fn default_kernels_are_opencvs_tables() {
        assert_eq!(GaussianKernel::new(3, 0.0).unwrap().taps(), [64, 128, 64]);
        assert_eq!(
            GaussianKernel::new(5, -1.0).unwrap().taps(),
            [16, 64, 96, 64, 16]
        );
        assert_eq!(
            GaussianKernel::new(7, 0.0).unwrap().taps(),
            [8, 28, 56, 72, 56, 28, 8]
        );
        for s in [0.3, 0.8, 1.5, 4.0, 100.0] {
            for k in [3, 5, 7] {
                let g = GaussianKernel::new(k, s).unwrap();
                assert_eq!(g.taps().iter().sum::<u32>(), 256);
            }
        }
        assert!(GaussianKernel::new(4, 1.0).is_err());
        assert!(GaussianKernel::new(3, f64::NAN).is_err());
    }

    #[test]
    fn isqrt_is_exact() {
        for v in (0..100_000u32).chain([
            u32::MAX,
            u32::MAX - 1,
            1 << 31,
            65535 * 65535,
            65535 * 65535 - 1,
        ]) {
            let r = isqrt(v) as u64;
            assert!(r * r <= v as u64 && (r + 1) * (r + 1) > v as u64, "{v}");
        }
    }

    #[test]
    fn sobel_of_a_ramp() {
        let img = Image::from_fn(9, 5, |x, _| (x * 10) as u8).unwrap();
        let gx = sobel(&img, 1, 0, 3, Border::Reflect101).unwrap();
        assert_eq!(gx.get(4, 2), Some(80));
        assert_eq!(gx.get(0, 2), Some(0)); // reflect-101 mirrors the ramp
        let gy = sobel(&img, 0, 1, 3, Border::Reflect101).unwrap();
        assert!(gy.as_slice().iter().all(|&v| v == 0));
        assert!(sobel(&img, 0, 0, 3, Border::Reflect101).is_err());
        assert!(sobel(&img, 1, 0, 5, Border::Reflect101).is_err());
    }
}
