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
//! how the GPU crate's `Context` on its CPU backend honours a thread count above 1. Inside
//! [`sequential`] (a count of 1) everything runs on the calling thread, with no hand-over to
//! a pool at all.
//!
//! A band holds at least [`MIN_BAND_WORK`] units of work (an element of a cheap kernel is
//! one unit, of an expensive one several: 4 for a colour conversion or a bilinear sample,
//! one a disparity for StereoBM): handing work to another thread and waking it cost 50 to
//! 150 µs on the 2-core machine this was measured on, which a 640x480 erosion (50 µs on one
//! thread) does not repay, so light kernels on frames up to about 1 Mpx run on one thread.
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
use std::cell::Cell;

/// Units of work a band holds at least by default (see the module docs).
pub const MIN_BAND_WORK: usize = 1 << 20;

static MIN_WORK: std::sync::atomic::AtomicUsize =
    std::sync::atomic::AtomicUsize::new(MIN_BAND_WORK);

/// Sets the least work a band holds (default [`MIN_BAND_WORK`]), for every thread: a tuning
/// knob (and how the tests make small images split into many bands). Only the speed depends
/// on it; 0 is taken as 1.
pub fn set_min_band_work(units: usize) {
    MIN_WORK.store(units.max(1), std::sync::atomic::Ordering::Relaxed);
}

thread_local! {
    static SEQUENTIAL: Cell<bool> = const { Cell::new(false) };
}

/// Runs `f` with every kernel it calls on this thread alone (no thread pool involved).
pub fn sequential<R>(f: impl FnOnce() -> R) -> R {
    struct Restore(bool);
    impl Drop for Restore {
        fn drop(&mut self) {
            SEQUENTIAL.with(|s| s.set(self.0));
        }
    }
    let _restore = Restore(SEQUENTIAL.with(|s| s.replace(true)));
    f()
}

/// Whether this thread is inside [`sequential`].
pub fn is_sequential() -> bool {
    SEQUENTIAL.with(|s| s.get())
}

/// Rows per band for `rows` rows of `row_elems` elements costing `cost` units each: about
/// four bands a thread, none under [`MIN_BAND_WORK`] (one band for small images, and inside
/// [`sequential`]). Only the speed depends on it.
pub(crate) fn band_rows(rows: usize, row_elems: usize, cost: usize) -> usize {
    if is_sequential() {
        return rows.max(1);
    }
    let threads = rayon::current_num_threads().max(1);
    let min = MIN_WORK.load(std::sync::atomic::Ordering::Relaxed);
    let by_size = min.div_ceil((row_elems * cost).max(1));
    let by_threads = rows.div_ceil(4 * threads);
    by_size.max(by_threads).clamp(1, rows.max(1))
}

/// `rayon::join`, or `a` then `b` on this thread inside [`sequential`].
pub(crate) fn join<A: Send, B: Send>(
    a: impl FnOnce() -> A + Send,
    b: impl FnOnce() -> B + Send,
) -> (A, B) {
    if is_sequential() {
        (a(), b())
    } else {
        rayon::join(a, b)
    }
}

/// `f` of every item, in order: in parallel (at least `min_len` items a task) unless inside
/// [`sequential`] or there are fewer than `2 * min_len` items.
pub fn map_items<T: Sync, R: Send>(
    items: &[T],
    min_len: usize,
    f: impl Fn(&T) -> R + Sync + Send,
) -> Vec<R> {
    if is_sequential() || items.len() < 2 * min_len.max(1) {
        return items.iter().map(f).collect();
    }
    items
        .par_iter()
        .with_min_len(min_len.max(1))
        .map(f)
        .collect()
}

/// Runs `f(first_row, band)` over bands of whole rows of `out` (`row_elems` elements a row),
/// in parallel. `f` must compute each row from the inputs alone.
pub(crate) fn row_bands<T: Send>(
    out: &mut [T],
    row_elems: usize,
    f: impl Fn(usize, &mut [T]) + Sync + Send,
) {
    row_bands_costing(out, row_elems, 1, f)
}

/// [`row_bands`] for elements of `cost` units each.
pub(crate) fn row_bands_costing<T: Send>(
    out: &mut [T],
    row_elems: usize,
    cost: usize,
    f: impl Fn(usize, &mut [T]) + Sync + Send,
) {
    if out.is_empty() || row_elems == 0 {
        return;
    }
    let rows = out.len() / row_elems;
    let band = band_rows(rows, row_elems, cost);
    if band >= rows {
        f(0, out);
        return;
    }
    out.par_chunks_mut(band * row_elems)
        .enumerate()
        .for_each(|(i, chunk)| f(i * band, chunk));
}

/// Like [`row_bands_costing`] over two outputs with the same rows (`a_elems` and `b_elems`
/// elements a row, `cost` units a row element of `a`).
pub(crate) fn row_bands2<A: Send, B: Send>(
    a: &mut [A],
    a_elems: usize,
    b: &mut [B],
    b_elems: usize,
    cost: usize,
    f: impl Fn(usize, &mut [A], &mut [B]) + Sync + Send,
) {
    if a.is_empty() || a_elems == 0 || b_elems == 0 {
        return;
    }
    let rows = a.len() / a_elems;
    let band = band_rows(rows, a_elems, cost);
    if band >= rows {
        f(0, a, b);
        return;
    }
    a.par_chunks_mut(band * a_elems)
        .zip(b.par_chunks_mut(band * b_elems))
        .enumerate()
        .for_each(|(i, (ca, cb))| f(i * band, ca, cb));
}

/// `out[i] = f(&src[i])` for every element, in row bands (`row_elems` elements a row, `cost`
/// units each).
pub(crate) fn map<S: Sync, T: Send>(
    src: &[S],
    out: &mut [T],
    row_elems: usize,
    cost: usize,
    f: impl Fn(&S) -> T + Sync + Send,
) {
    row_bands_costing(out, row_elems, cost, |y0, band| {
        let from = &src[y0 * row_elems..y0 * row_elems + band.len()];
        band.iter_mut().zip(from).for_each(|(o, s)| *o = f(s));
    });
}
