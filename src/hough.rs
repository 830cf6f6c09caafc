//! Hough lines on the GPU — standard and probabilistic — `shaders/hough.wgsl`. Equals
//! [`vehicle_vision_cpu::hough`] exactly: same accumulator, same peaks, same order.
//!
//! In one submission: edge pixels are compacted into a point list (atomic append; with a
//! [`Subset`], only the hashed subset), an indirect dispatch lets every point vote in every
//! angle bin with `atomicAdd`, and the peak finder appends local maxima. Only the peak list
//! comes back; it is sorted on the host (votes, theta, rho), so the order is total.
//!
//! # Example
//! ```
//! use vehicle_vision::hough::{hough_lines, HoughParams};
//! use vehicle_vision::{Backend, Context, Image};
//! # fn main() -> vehicle_vision::Result<()> {
//! let ctx = Context::new(Backend::Auto)?;
//! // A vertical line of edge pixels at x = 20: the strongest line has theta 0, rho 20.
//! let edges = Image::from_fn(48, 40, |x, _| if x == 20 { 255u8 } else { 0 })?;
//! let params = HoughParams { threshold: 20, ..Default::default() };
//! let (lines, _acc) = hough_lines(&ctx, &edges, &params, None)?;
//! assert!((lines[0].rho - 20.0).abs() < 1e-9 && lines[0].theta.abs() < 1e-9);
//! assert_eq!(lines[0].votes, 40);
//! # Ok(()) }
//! ```

use crate::buffers::{DeviceBuffer, DeviceImage, Recorder, SliceReadback};
use crate::dispatch::{linear_groups, Kernel};
use crate::{Context, Image, PixelFormat, Result};
use vehicle_vision_cpu::hough as cpu;
pub use vehicle_vision_cpu::hough::{
    point_hash, HoughParams, HoughTable, Line, Segment, SegmentParams, Subset,
};

const fn k(entry: &'static str) -> Kernel {
    Kernel {
        family: "hough",
        entry,
    }
}
const COMPACT: Kernel = k("compact");
const VOTE_ARGS: Kernel = k("vote_args");
const VOTE: Kernel = k("vote");
const FIND_PEAKS: Kernel = k("find_peaks");
const SEGMENTS: Kernel = k("segments");

crate::dispatch::uniform!(
    "hough",
    /// The uniform of `shaders/hough.wgsl`.
    Params {
        width: u32,
        height: u32,
        stride: u32,
        num_theta: u32,
        num_rho: u32,
        rho_offset: i32,
        seed: u32,
        subset_thr: u32,
        use_subset: u32,
        threshold: u32,
        radius: u32,
        capacity: u32,
        max_groups: u32,
        n_lines: u32,
        min_len_sq: u32,
        max_gap: u32,
        corridor: u32,
        line_stride: u32,
        counted: u32,
        _p2: u32,
    }
);

fn uniforms(
    table: &HoughTable,
    edges: (u32, u32),
    subset: Option<(u32, u32)>,
    capacity: u32,
) -> Params {
    let p = &table.params;
    Params {
        width: edges.0,
        height: edges.1,
        stride: PixelFormat::U8.stride_words(edges.0),
        num_theta: table.num_theta,
        num_rho: table.num_rho,
        rho_offset: table.rho_offset,
        seed: subset.map_or(0, |s| s.0),
        subset_thr: subset.map_or(0, |s| s.1),
        use_subset: subset.is_some() as u32,
        threshold: p.threshold,
        radius: p.nms_radius,
        capacity,
        // `vote` indexes linearly over x and y; 32768 keeps x within every device's limit.
        max_groups: 32_768,
        ..Default::default()
    }
}

impl<'c> Recorder<'c> {
    /// The Hough accumulator of an edge image (non-zero pixels vote): a `u32` image
    /// `num_rho` wide and `num_theta` tall, left on the device (plot it, or find its peaks).
    pub fn hough_accumulate(
        &mut self,
        edges: &DeviceImage,
        table: &HoughTable,
        subset: Option<&Subset>,
    ) -> Result<DeviceImage> {
        self.check_inputs(PixelFormat::U8, &[("edges", edges)])?;
        if let Some(e) = edges.cpu::<u8>() {
            return Ok(DeviceImage::from_cpu(
                self.ctx
                    .install(|| cpu::hough_accumulate(e, table, subset))?,
            ));
        }
        let (w, h) = edges.dimensions();
        let sub = subset
            .map(|s| s.threshold().map(|t| (s.seed, t)))
            .transpose()?;
        let p = uniforms(table, (w, h), sub, 0);
        let points =
            self.alloc_slice::<u32>("Hough point list (bytes)", w as usize * h as usize)?;
        let counters = self.alloc_slice::<u32>("Hough counters", 4)?;
        let args =
            self.alloc_words_with("Hough dispatch arguments", 4, wgpu::BufferUsages::INDIRECT)?;
        let acc = self.alloc_image(table.num_rho, table.num_theta, PixelFormat::U32)?;
        let trig = self.upload_slice(&table.to_words())?;
        self.dispatch(
            COMPACT,
            &p,
            &[
                (1, edges.buffer().unwrap()),
                (2, points.buffer().unwrap()),
                (4, counters.buffer().unwrap()),
            ],
            linear_groups(edges.stride_words() as u64 * h as u64),
        )?;
        self.dispatch(
            VOTE_ARGS,
            &p,
            &[(4, counters.buffer().unwrap()), (6, &args)],
            [1, 1, 1],
        )?;
        self.dispatch_indirect(
            VOTE,
            &p,
            &[
                (3, trig.buffer().unwrap()),
                (4, counters.buffer().unwrap()),
                (5, acc.buffer().unwrap()),
                (9, points.buffer().unwrap()),
            ],
            &args,
        )?;
        Ok(acc)
    }

    /// Records the Hough lines of an edge map on the device (the output of
    /// [`Recorder::canny`], say) into this submission: voting, peaks and the peak list's
    /// readback. [`PendingLines::wait`] after [`Recorder::submit`] gives the lines (in a
    /// second submission only when there are more peaks than the first guess had room for).
    pub fn hough_lines(
        &mut self,
        edges: &DeviceImage,
        params: &HoughParams,
        subset: Option<&Subset>,
    ) -> Result<PendingLines<'c>> {
        self.check_inputs(PixelFormat::U8, &[("edges", edges)])?;
        let table = HoughTable::new(params, edges.width(), edges.height())?;
        let acc = self.hough_accumulate(edges, &table, subset)?;
        if let Some(a) = acc.cpu::<u32>() {
            let lines = self.ctx.install(|| cpu::peaks(a, &table));
            return Ok(PendingLines {
                ctx: self.context(),
                table,
                acc,
                peaks: None,
                ready: Some(lines),
            });
        }
        let peaks = Peaks::record(self, &acc, &table, first_capacity(&table))?;
        Ok(PendingLines {
            ctx: self.context(),
            table,
            acc,
            peaks: Some(peaks),
            ready: None,
        })
    }

    /// Records the line segments of an edge map on the device into this submission:
    /// voting, peaks, and every peak walked over the edge map (one invocation a peak), with
    /// the readbacks. [`PendingSegments::wait`] after [`Recorder::submit`] keeps the
    /// segments of the `max_lines` strongest lines, in the total order of
    /// [`vehicle_vision_cpu::hough::segments_of`]. Canny, Hough and segments thus take one
    /// submission; a second one runs only when a list overflows its first guess.
    pub fn hough_segments(
        &mut self,
        edges: &DeviceImage,
        sp: &SegmentParams,
        subset: Option<&Subset>,
    ) -> Result<PendingSegments<'c>> {
        self.check_inputs(PixelFormat::U8, &[("edges", edges)])?;
        sp.validate()?;
        let (w, h) = edges.dimensions();
        let table = HoughTable::new(&sp.hough, w, h)?;
        if let Some(e) = edges.cpu::<u8>() {
            return Ok(PendingSegments {
                ctx: self.context(),
                table,
                sp: *sp,
                edges: edges.clone(),
                gpu: None,
                ready: Some(self.ctx.install(|| cpu::hough_segments(e, sp, subset))?),
            });
        }
        let acc = self.hough_accumulate(edges, &table, subset)?;
        let peaks = Peaks::record(self, &acc, &table, first_capacity(&table))?;
        // Every peak in the list is walked; the host keeps the strongest lines' segments.
        let seg_capacity = FIRST_SEGMENTS;
        let segs = self.walk_lines(
            edges,
            &table,
            sp,
            Lines::PeakList(&peaks.list, &peaks.counters),
            seg_capacity,
        )?;
        let segs_rb = self.readback_slice(&segs.0)?;
        let counters_rb = self.readback_slice(&segs.1)?;
        Ok(PendingSegments {
            ctx: self.context(),
            table,
            sp: *sp,
            edges: edges.clone(),
            gpu: Some(FusedSegments {
                acc,
                peaks,
                segs: segs_rb,
                counters: counters_rb,
                capacity: seg_capacity,
            }),
            ready: None,
        })
    }

    /// Records the walk of `lines` over `edges`: the segment list (6 words a segment) and
    /// the counters whose word 2 counts them (past `capacity` nothing is written).
    fn walk_lines(
        &mut self,
        edges: &DeviceImage,
        table: &HoughTable,
        sp: &SegmentParams,
        lines: Lines<'_>,
        capacity: u32,
    ) -> Result<(DeviceBuffer<u32>, DeviceBuffer<u32>)> {
        sp.validate()?;
        let (w, h) = edges.dimensions();
        let trig = self.upload_slice(&table.to_words())?;
        let out = self.alloc_slice::<u32>("segment list (bytes)", 6 * capacity as usize)?;
        let mut p = uniforms(table, (w, h), None, capacity);
        p.min_len_sq = sp.min_line_length.saturating_mul(sp.min_line_length);
        p.max_gap = sp.max_line_gap;
        p.corridor = sp.corridor;
        let (list, counters, n) = match lines {
            Lines::Host(list) => {
                // (theta bin, rho bin) pairs; fresh counters.
                p.line_stride = 2;
                let flat: Vec<u32> = list.iter().flat_map(|l| [l.theta_bin, l.rho_bin]).collect();
                let n = list.len() as u32;
                (
                    self.upload_slice(&flat)?,
                    self.alloc_slice::<u32>("Hough counters", 4)?,
                    n,
                )
            }
            Lines::PeakList(list, counters) => {
                // (votes, theta bin, rho bin) triples, as many as the peak finder counted
                // in word 1 of its counters (at most the list's room).
                p.line_stride = 3;
                p.counted = 1;
                (list.clone(), counters.clone(), (list.len() / 3) as u32)
            }
        };
        p.n_lines = n;
        self.dispatch(
            SEGMENTS,
            &p,
            &[
                (1, edges.buffer().unwrap()),
                (3, trig.buffer().unwrap()),
                (4, counters.buffer().unwrap()),
                (7, out.buffer().unwrap()),
                (10, list.buffer().unwrap()),
            ],
            linear_groups(n as u64),
        )?;
        Ok((out, counters))
    }
}

/// The lines a segment walk follows: host lines, or the peak list on the device.
enum Lines<'a> {
    Host(&'a [Line]),
    PeakList(&'a DeviceBuffer<u32>, &'a DeviceBuffer<u32>),
}

/// Peaks of more than this many cells are refused.
const MAX_PEAKS: u32 = 1 << 20;

/// Room for segments in the first walk of every peak (6 words each, 1.5 MiB).
const FIRST_SEGMENTS: u32 = 1 << 16;

/// Room for peaks in the first submission: every cell of small accumulators, else 16384.
fn first_capacity(table: &HoughTable) -> u32 {
    let cells = table.num_theta as u64 * table.num_rho as u64;
    (cells.min(1 << 14) as u32).div_ceil(64) * 64
}

/// A recorded peak finder: its list (3 words a peak) and counters (word 1: peaks found),
/// with their readbacks.
struct Peaks {
    capacity: u32,
    list: DeviceBuffer<u32>,
    counters: DeviceBuffer<u32>,
    list_rb: SliceReadback<u32>,
    counters_rb: SliceReadback<u32>,
}

impl Peaks {
    /// Records the peak finder over `acc` with room for `capacity` peaks, and the readbacks
    /// of its counters and list.
    fn record(
        rec: &mut Recorder<'_>,
        acc: &DeviceImage,
        table: &HoughTable,
        capacity: u32,
    ) -> Result<Peaks> {
        let counters = rec.alloc_slice::<u32>("Hough counters", 4)?;
        let list = rec.alloc_slice::<u32>("Hough peak list (bytes)", 3 * capacity as usize)?;
        rec.dispatch(
            FIND_PEAKS,
            &uniforms(table, (0, 0), None, capacity),
            &[
                (4, counters.buffer().unwrap()),
                (7, list.buffer().unwrap()),
                (8, acc.buffer().unwrap()),
            ],
            linear_groups(table.num_theta as u64 * table.num_rho as u64),
        )?;
        Ok(Peaks {
            capacity,
            list_rb: rec.readback_slice(&list)?,
            counters_rb: rec.readback_slice(&counters)?,
            list,
            counters,
        })
    }

    /// The peaks found, in the list's order (unsorted), or `Err(n)` when `n` peaks did not
    /// fit the list.
    fn wait(self, table: &HoughTable) -> Result<std::result::Result<Vec<Line>, u32>> {
        let found = self.counters_rb.wait()?[1];
        if found > self.capacity {
            return Ok(Err(found));
        }
        let list = self.list_rb.wait()?;
        Ok(Ok(list[..3 * found as usize]
            .chunks_exact(3)
            .map(|t| Line {
                rho: table.rho_of(t[2]),
                theta: table.theta_of(t[1]),
                votes: t[0],
                rho_bin: t[2],
                theta_bin: t[1],
            })
            .collect()))
    }
}

/// All peaks of `acc` (on a GPU context), unsorted: `first` when it was complete, else the
/// peak finder again with room for all `n` of them.
fn all_peaks(
    ctx: &Context,
    acc: &DeviceImage,
    table: &HoughTable,
    first: std::result::Result<Vec<Line>, u32>,
) -> Result<Vec<Line>> {
    match first {
        Ok(lines) => Ok(lines),
        Err(n) if n > MAX_PEAKS => Err(crate::Error::TooLarge {
            what: "Hough peaks above the threshold",
            size: n as u64,
            limit: MAX_PEAKS as u64,
        }),
        Err(n) => {
            let mut rec = ctx.recorder();
            let p = Peaks::record(&mut rec, acc, table, n.div_ceil(64) * 64)?;
            rec.submit()?;
            p.wait(table)?.map_err(|_| {
                crate::Error::DeviceLost("the Hough peak count changed between runs".into())
            })
        }
    }
}

/// Hough lines recorded by [`Recorder::hough_lines`], ready after the recorder's submission.
pub struct PendingLines<'c> {
    ctx: &'c Context,
    table: HoughTable,
    acc: DeviceImage,
    peaks: Option<Peaks>,
    ready: Option<Vec<Line>>,
}

impl PendingLines<'_> {
    /// The accumulator (`num_rho` x `num_theta` `u32`), on the device.
    pub fn accumulator(&self) -> &DeviceImage {
        &self.acc
    }

    /// The lines, strongest first (votes, then theta, then rho), at most `max_lines`.
    pub fn wait(self) -> Result<Vec<Line>> {
        if let Some(lines) = self.ready {
            return Ok(lines);
        }
        let peaks = self.peaks.expect("a GPU recording has its peaks");
        let first = peaks.wait(&self.table)?;
        let mut lines = all_peaks(self.ctx, &self.acc, &self.table, first)?;
        cpu::sort_lines(&mut lines, self.table.params.max_lines);
        Ok(lines)
    }
}

struct FusedSegments {
    acc: DeviceImage,
    peaks: Peaks,
    segs: SliceReadback<u32>,
    counters: SliceReadback<u32>,
    capacity: u32,
}

/// Line segments recorded by [`Recorder::hough_segments`], ready after the recorder's
/// submission.
pub struct PendingSegments<'c> {
    ctx: &'c Context,
    table: HoughTable,
    sp: SegmentParams,
    edges: DeviceImage,
    gpu: Option<FusedSegments>,
    ready: Option<Vec<Segment>>,
}

impl PendingSegments<'_> {
    /// The segments in their total order (see [`vehicle_vision_cpu::hough::sort_segments`]),
    /// each naming its line's rank among the `max_lines` strongest.
    pub fn wait(self) -> Result<Vec<Segment>> {
        if let Some(s) = self.ready {
            return Ok(s);
        }
        let f = self.gpu.expect("a GPU recording has its lists");
        let room = f.peaks.capacity as usize;
        let first = f.peaks.wait(&self.table)?;
        let complete = first.is_ok();
        let mut lines: Vec<(usize, Line)> = all_peaks(self.ctx, &f.acc, &self.table, first)?
            .into_iter()
            .enumerate()
            .collect();
        lines.sort_by(|(_, a), (_, b)| {
            b.votes
                .cmp(&a.votes)
                .then(a.theta_bin.cmp(&b.theta_bin))
                .then(a.rho_bin.cmp(&b.rho_bin))
        });
        lines.truncate(self.table.params.max_lines);
        if lines.is_empty() {
            return Ok(Vec::new());
        }
        let found = f.counters.wait()?[2];
        let mut segs = if complete && found <= f.capacity {
            // The walk of every peak: keep the strongest lines' segments, numbered by rank.
            let mut rank = vec![u32::MAX; room];
            for (r, (k, _)) in lines.iter().enumerate() {
                rank[*k] = r as u32;
            }
            let list = f.segs.wait()?;
            list[..6 * found as usize]
                .chunks_exact(6)
                .filter(|v| rank[v[5] as usize] != u32::MAX)
                .map(|v| segment(v, rank[v[5] as usize]))
                .collect()
        } else {
            // A list overflowed: walk the kept lines alone, with room for all their segments.
            let kept: Vec<Line> = lines.into_iter().map(|(_, l)| l).collect();
            walk_kept(self.ctx, &self.edges, &self.table, &self.sp, &kept)?
        };
        cpu::sort_segments(&mut segs);
        Ok(segs)
    }
}

fn segment(v: &[u32], line: u32) -> Segment {
    Segment {
        x1: v[0],
        y1: v[1],
        x2: v[2],
        y2: v[3],
        votes: v[4],
        line,
    }
}

/// The segments of `lines` (host lines, walked in their order) in a submission of their own.
fn walk_kept(
    ctx: &Context,
    edges: &DeviceImage,
    table: &HoughTable,
    sp: &SegmentParams,
    lines: &[Line],
) -> Result<Vec<Segment>> {
    let (w, h) = edges.dimensions();
    // At most one segment every two steps along a line.
    let capacity = (lines.len() as u32 * (w.max(h) / 2 + 1)).div_ceil(256) * 256;
    let mut rec = ctx.recorder();
    let (out, counters) = rec.walk_lines(edges, table, sp, Lines::Host(lines), capacity)?;
    let (rc, ro) = (rec.readback_slice(&counters)?, rec.readback_slice(&out)?);
    rec.submit()?;
    let n = rc.wait()?[2].min(capacity) as usize;
    Ok(ro.wait()?[..6 * n]
        .chunks_exact(6)
        .map(|v| segment(v, v[5]))
        .collect())
}

/// Standard (`subset` = `None`) or probabilistic Hough lines of an edge image on `ctx`, with
/// the accumulator (`num_rho` x `num_theta`); see [`vehicle_vision_cpu::hough`]. One
/// submission (upload, voting, peaks, the accumulator's readback).
pub fn hough_lines(
    ctx: &Context,
    edges: &Image<u8>,
    params: &HoughParams,
    subset: Option<&Subset>,
) -> Result<(Vec<Line>, Image<u32>)> {
    crate::image::ensure_not_empty("edges", edges)?;
    let mut rec = ctx.recorder();
    let e = rec.upload(edges)?;
    let pending = rec.hough_lines(&e, params, subset)?;
    let acc = rec.readback::<u32>(pending.accumulator())?;
    rec.submit()?;
    Ok((pending.wait()?, acc.wait()?))
}

/// [`hough_lines`] of an edge map already on `ctx`'s device (the output of
/// [`Recorder::canny`], say, from a submitted recorder): nothing but the peaks is read back;
/// the accumulator stays on the device. To record the lines into the edge map's own
/// submission, use [`Recorder::hough_lines`].
pub fn hough_lines_on(
    ctx: &Context,
    edges: &DeviceImage,
    params: &HoughParams,
    subset: Option<&Subset>,
) -> Result<(Vec<Line>, DeviceImage)> {
    let mut rec = ctx.recorder();
    let pending = rec.hough_lines(edges, params, subset)?;
    rec.submit()?;
    let acc = pending.accumulator().clone();
    Ok((pending.wait()?, acc))
}

/// Line segments of an edge image on `ctx` (see [`vehicle_vision_cpu::hough::segments_of`]):
/// the Hough lines, then every line walked over the edge map on the GPU, one invocation a
/// line; the segments come back and are put in their total order on the host. One
/// submission (see [`Recorder::hough_segments`]).
pub fn hough_segments(
    ctx: &Context,
    edges: &Image<u8>,
    sp: &SegmentParams,
    subset: Option<&Subset>,
) -> Result<Vec<Segment>> {
    crate::image::ensure_not_empty("edges", edges)?;
    let mut rec = ctx.recorder();
    let e = rec.upload(edges)?;
    let pending = rec.hough_segments(&e, sp, subset)?;
    rec.submit()?;
    pending.wait()
}

/// [`hough_segments`] of an edge map already on `ctx`'s device: only the peaks and the
/// segments are read back. To record them into the edge map's own submission, use
/// [`Recorder::hough_segments`].
pub fn hough_segments_on(
    ctx: &Context,
    edges: &DeviceImage,
    sp: &SegmentParams,
    subset: Option<&Subset>,
) -> Result<Vec<Segment>> {
    let mut rec = ctx.recorder();
    let pending = rec.hough_segments(edges, sp, subset)?;
    rec.submit()?;
    pending.wait()
}

/// The accumulator alone, on `ctx`.
pub fn accumulator(
    ctx: &Context,
    edges: &Image<u8>,
    params: &HoughParams,
    subset: Option<&Subset>,
) -> Result<Image<u32>> {
    let table = HoughTable::new(params, edges.width(), edges.height())?;
    ctx.run(edges, |r, i| r.hough_accumulate(i, &table, subset))
}
