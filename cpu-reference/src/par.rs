//! How the CPU reference uses threads: independent row bands (or items) on rayon's current
//! thread pool.
//!
//! Every kernel that runs in parallel splits its output into bands of whole rows (or its work
//! into independent items) whose results do not depend on how the work is split, and joins
//! partial sums only with exact, order-independent integer operations. So the output is the
//! same byte for byte for any number of threads, 1 included (the tests run 1, 2 and 7).
//!
//! The pool is rayon's *current* one: the global pool (one thread a core, or
//! `RAYON_NUM_THREADS`) unless the call runs inside [`rayon::ThreadPool::install`], which is
//! how the GPU crate's `Context` on its CPU backend honours its thread count.
//!
//! ```
//! use vehicle_vision_cpu::{filter, Image};
//! let img = Image::<u8>::from_fn(64, 48, |x, y| (x * 3 + y * 5) as u8).unwrap();
//! let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
//! let seven = rayon::ThreadPoolBuilder::new().num_threads(7).build().unwrap();
//! let a = one.install(|| filter::gaussian_blur(&img, 5, 0.0)).unwrap();
//! let b = seven.install(|| filter::gaussian_blur(&img, 5, 0.0)).unwrap();
//! assert_eq!(a, b);
//! ```

use rayon::prelude::*;

/// Elements a band should hold at least, so that a band's set-up is paid back.
const MIN_BAND_ELEMS: usize = 16 * 1024;

/// Rows per band for `rows` rows of `row_elems` elements: about four bands a thread, none
/// smaller than [`MIN_BAND_ELEMS`] (one band for small images). Only the speed depends on it.
pub(crate) fn band_rows(rows: usize, row_elems: usize) -> usize {
    let threads = rayon::current_num_threads().max(1);
    let by_size = MIN_BAND_ELEMS.div_ceil(row_elems.max(1));
    let by_threads = rows.div_ceil(4 * threads);
    by_size.max(by_threads).clamp(1, rows.max(1))
}

/// Runs `f(first_row, band)` over bands of whole rows of `out` (`row_elems` elements a row),
/// in parallel. `f` must compute each row from the inputs alone.
pub(crate) fn row_bands<T: Send>(
    out: &mut [T],
    row_elems: usize,
    f: impl Fn(usize, &mut [T]) + Sync + Send,
) {
    if out.is_empty() || row_elems == 0 {
        return;
    }
    let rows = out.len() / row_elems;
    let band = band_rows(rows, row_elems);
    if band >= rows {
        f(0, out);
        return;
    }
    out.par_chunks_mut(band * row_elems)
        .enumerate()
        .for_each(|(i, chunk)| f(i * band, chunk));
}

/// Like [`row_bands`] over two outputs with the same rows (`a_elems` and `b_elems` elements a
/// row).
pub(crate) fn row_bands2<A: Send, B: Send>(
    a: &mut [A],
    a_elems: usize,
    b: &mut [B],
    b_elems: usize,
    f: impl Fn(usize, &mut [A], &mut [B]) + Sync + Send,
) {
    if a.is_empty() || a_elems == 0 || b_elems == 0 {
        return;
    }
    let rows = a.len() / a_elems;
    let band = band_rows(rows, a_elems + b_elems);
    if band >= rows {
        f(0, a, b);
        return;
    }
    a.par_chunks_mut(band * a_elems)
        .zip(b.par_chunks_mut(band * b_elems))
        .enumerate()
        .for_each(|(i, (ca, cb))| f(i * band, ca, cb));
}

/// `out[i] = f(&src[i])` for every element, in row bands (`row_elems` elements a row).
pub(crate) fn map<S: Sync, T: Send>(
    src: &[S],
    out: &mut [T],
    row_elems: usize,
    f: impl Fn(&S) -> T + Sync + Send,
) {
    row_bands(out, row_elems, |y0, band| {
        let from = &src[y0 * row_elems..y0 * row_elems + band.len()];
        band.iter_mut().zip(from).for_each(|(o, s)| *o = f(s));
    });
}
