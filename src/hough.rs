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

use crate::buffers::{DeviceImage, Recorder};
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

fn uniforms(
    table: &HoughTable,
    edges: (u32, u32),
    subset: Option<(u32, u32)>,
    capacity: u32,
) -> [u32; 20] {
    let p = &table.params;
    [
        edges.0,
        edges.1,
        PixelFormat::U8.stride_words(edges.0),
        table.num_theta,
        table.num_rho,
        table.rho_offset as u32,
        subset.map_or(0, |s| s.0),
        subset.map_or(0, |s| s.1),
        subset.is_some() as u32,
        p.threshold,
        p.nms_radius,
        capacity,
        // `vote` indexes linearly over x and y; 32768 keeps x within every device's limit.
        32_768,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
    ]
}

impl Recorder<'_> {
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
            return Ok(DeviceImage::from_cpu(cpu::hough_accumulate(
                e, table, subset,
            )?));
        }
        let (w, h) = edges.dimensions();
        let sub = subset
            .map(|s| s.threshold().map(|t| (s.seed, t)))
            .transpose()?;
        let p = uniforms(table, (w, h), sub, 0);
        let points = self.alloc_words("Hough point list (bytes)", w as u64 * h as u64)?;
        let counters = self.alloc_words("Hough counters", 4)?;
        let args =
            self.alloc_words_with("Hough dispatch arguments", 4, wgpu::BufferUsages::INDIRECT)?;
        let acc = self.alloc_image(table.num_rho, table.num_theta, PixelFormat::U32)?;
        let trig = self.alloc_words("Hough table (bytes)", 2 * table.num_theta as u64)?;
        self.gpu()
            .unwrap()
            .queue
            .write_buffer(&trig, 0, bytemuck::cast_slice(&table.to_words()));
        self.dispatch(
            COMPACT,
            &p,
            &[(1, edges.buffer().unwrap()), (2, &points), (4, &counters)],
            linear_groups(edges.stride_words() as u64 * h as u64),
        )?;
        self.dispatch(VOTE_ARGS, &p, &[(4, &counters), (6, &args)], [1, 1, 1])?;
        self.dispatch_indirect(
            VOTE,
            &p,
            &[
                (3, &trig),
                (4, &counters),
                (5, acc.buffer().unwrap()),
                (9, &points),
            ],
            &args,
        )?;
        Ok(acc)
    }
}

/// Peaks of more than this many cells are refused (the list is read back as a 192-wide image,
/// 64 peaks a row).
const MAX_PEAKS: u32 = 1 << 20;

type PeakReadback = (crate::Readback<u32>, crate::Readback<u32>);

/// Records the peak finder over `acc` with room for `capacity` peaks, and the readbacks of
/// its counters and list.
fn record_peaks(
    rec: &mut Recorder<'_>,
    acc: &DeviceImage,
    table: &HoughTable,
    dims: (u32, u32),
    capacity: u32,
) -> Result<PeakReadback> {
    let counters = rec.alloc_words("Hough counters", 4)?;
    let list = rec.alloc_words("Hough peak list (bytes)", 3 * capacity as u64)?;
    rec.dispatch(
        FIND_PEAKS,
        &uniforms(table, dims, None, capacity),
        &[(4, &counters), (7, &list), (8, acc.buffer().unwrap())],
        linear_groups(table.num_theta as u64 * table.num_rho as u64),
    )?;
    let c = DeviceImage::from_buffer(4, 1, PixelFormat::U32, counters);
    let l = DeviceImage::from_buffer(192, capacity / 64, PixelFormat::U32, list);
    Ok((rec.readback::<u32>(&c)?, rec.readback::<u32>(&l)?))
}

/// Where the edge map of a Hough call is: on the host (uploaded in the voting's submission)
/// or already on the device (from an earlier stage, never read back).
#[derive(Clone, Copy)]
enum Edges<'a> {
    Host(&'a Image<u8>),
    Device(&'a DeviceImage),
}

impl Edges<'_> {
    fn dimensions(&self) -> (u32, u32) {
        match self {
            Edges::Host(i) => i.dimensions(),
            Edges::Device(d) => d.dimensions(),
        }
    }

    /// The host image when `ctx` is the CPU reference (a device image there is a host image);
    /// `None` on a GPU. A device image of the other backend is an error.
    fn on_cpu(&self, ctx: &Context) -> Result<Option<&Image<u8>>> {
        match self {
            Edges::Host(i) => Ok((!ctx.is_gpu()).then_some(*i)),
            Edges::Device(d) if d.buffer().is_some() != ctx.is_gpu() => Err(crate::Error::invalid(
                "edges",
                "image belongs to another backend",
            )),
            Edges::Device(d) => {
                d.expect_format("edges", PixelFormat::U8)?;
                Ok(d.cpu::<u8>())
            }
        }
    }
}

/// The lines of an edge image on a GPU context, with the accumulator and the edges left on the
/// device. Upload (of a host edge map), voting and peaks go in one submission; only when more
/// peaks than the first guess are found does the peak finder run again, with room for all of
/// them.
fn lines_on_device(
    ctx: &Context,
    edges: Edges<'_>,
    table: &HoughTable,
    subset: Option<&Subset>,
) -> Result<(Vec<Line>, DeviceImage, DeviceImage)> {
    let cells = table.num_theta as u64 * table.num_rho as u64;
    let mut capacity = (cells.min(1 << 14) as u32).div_ceil(64) * 64;
    let mut rec = ctx.recorder();
    let input = match edges {
        Edges::Host(i) => rec.upload(i)?,
        Edges::Device(d) => d.clone(),
    };
    let acc = rec.hough_accumulate(&input, table, subset)?;
    let (mut rc, mut rl) = record_peaks(&mut rec, &acc, table, edges.dimensions(), capacity)?;
    rec.submit()?;
    loop {
        let found = rc.wait()?.as_slice()[1];
        if found <= capacity {
            let list = rl.wait()?;
            let mut lines: Vec<Line> = list.as_slice()[..3 * found as usize]
                .chunks_exact(3)
                .map(|t| Line {
                    rho: table.rho_of(t[2]),
                    theta: table.theta_of(t[1]),
                    votes: t[0],
                    rho_bin: t[2],
                    theta_bin: t[1],
                })
                .collect();
            cpu::sort_lines(&mut lines, table.params.max_lines);
            return Ok((lines, acc, input));
        }
        if found > MAX_PEAKS {
            return Err(crate::Error::TooLarge {
                what: "Hough peaks above the threshold",
                size: found as u64,
                limit: MAX_PEAKS as u64,
            });
        }
        capacity = found.div_ceil(64) * 64;
        let mut rec = ctx.recorder();
        (rc, rl) = record_peaks(&mut rec, &acc, table, edges.dimensions(), capacity)?;
        rec.submit()?;
    }
}

/// Standard (`subset` = `None`) or probabilistic Hough lines of an edge image on `ctx`, with
/// the accumulator (`num_rho` x `num_theta`); see [`vehicle_vision_cpu::hough`].
pub fn hough_lines(
    ctx: &Context,
    edges: &Image<u8>,
    params: &HoughParams,
    subset: Option<&Subset>,
) -> Result<(Vec<Line>, Image<u32>)> {
    crate::image::ensure_not_empty("edges", edges)?;
    let (lines, acc) = lines_of(ctx, Edges::Host(edges), params, subset)?;
    Ok((lines, ctx.download::<u32>(&acc)?))
}

/// [`hough_lines`] of an edge map already on `ctx`'s device (the output of
/// [`Recorder::canny`], say, from a submitted recorder): nothing but the peaks is read back;
/// the accumulator stays on the device.
pub fn hough_lines_on(
    ctx: &Context,
    edges: &DeviceImage,
    params: &HoughParams,
    subset: Option<&Subset>,
) -> Result<(Vec<Line>, DeviceImage)> {
    lines_of(ctx, Edges::Device(edges), params, subset)
}

fn lines_of(
    ctx: &Context,
    edges: Edges<'_>,
    params: &HoughParams,
    subset: Option<&Subset>,
) -> Result<(Vec<Line>, DeviceImage)> {
    let (w, h) = edges.dimensions();
    let table = HoughTable::new(params, w, h)?;
    if let Some(e) = edges.on_cpu(ctx)? {
        let (lines, acc) = cpu::hough_lines(e, params, subset)?;
        return Ok((lines, DeviceImage::from_cpu(acc)));
    }
    let (lines, acc, _) = lines_on_device(ctx, edges, &table, subset)?;
    Ok((lines, acc))
}

/// Line segments of an edge image on `ctx` (see [`vehicle_vision_cpu::hough::segments_of`]):
/// the Hough lines, then every line walked over the edge map on the GPU, one invocation a
/// line; the segments come back and are put in their total order on the host.
pub fn hough_segments(
    ctx: &Context,
    edges: &Image<u8>,
    sp: &SegmentParams,
    subset: Option<&Subset>,
) -> Result<Vec<Segment>> {
    crate::image::ensure_not_empty("edges", edges)?;
    segments_of(ctx, Edges::Host(edges), sp, subset)
}

/// [`hough_segments`] of an edge map already on `ctx`'s device: only the peaks and the
/// segments are read back.
pub fn hough_segments_on(
    ctx: &Context,
    edges: &DeviceImage,
    sp: &SegmentParams,
    subset: Option<&Subset>,
) -> Result<Vec<Segment>> {
    segments_of(ctx, Edges::Device(edges), sp, subset)
}

fn segments_of(
    ctx: &Context,
    edges: Edges<'_>,
    sp: &SegmentParams,
    subset: Option<&Subset>,
) -> Result<Vec<Segment>> {
    if let Some(e) = edges.on_cpu(ctx)? {
        return cpu::hough_segments(e, sp, subset);
    }
    let (w, h) = edges.dimensions();
    let table = HoughTable::new(&sp.hough, w, h)?;
    // The edges stay on the device from the voting; the accumulator is not read back.
    let (lines, _, input) = lines_on_device(ctx, edges, &table, subset)?;
    if lines.is_empty() {
        return Ok(Vec::new());
    }
    // At most one segment every two steps along a line.
    let capacity = (lines.len() as u32 * (w.max(h) / 2 + 1)).div_ceil(256) * 256;
    let mut rec = ctx.recorder();
    let g = rec.gpu().unwrap().clone();
    let trig = rec.alloc_words("Hough table (bytes)", 2 * table.num_theta as u64)?;
    g.queue
        .write_buffer(&trig, 0, bytemuck::cast_slice(&table.to_words()));
    let list: Vec<u32> = lines
        .iter()
        .flat_map(|l| [l.theta_bin, l.rho_bin])
        .collect();
    let lines_buf = rec.alloc_words("Hough line list (bytes)", list.len() as u64)?;
    g.queue
        .write_buffer(&lines_buf, 0, bytemuck::cast_slice(&list));
    let counters = rec.alloc_words("Hough counters", 4)?;
    let out = rec.alloc_words("segment list (bytes)", 6 * capacity as u64)?;
    let mut p = uniforms(&table, (w, h), None, capacity);
    p[13] = lines.len() as u32;
    p[14] = sp.min_line_length.saturating_mul(sp.min_line_length);
    p[15] = sp.max_line_gap;
    p[16] = sp.corridor;
    rec.dispatch(
        SEGMENTS,
        &p,
        &[
            (1, input.buffer().unwrap()),
            (3, &trig),
            (4, &counters),
            (7, &out),
            (10, &lines_buf),
        ],
        linear_groups(lines.len() as u64),
    )?;
    let c = DeviceImage::from_buffer(4, 1, PixelFormat::U32, counters);
    let o = DeviceImage::from_buffer(1536, capacity / 256, PixelFormat::U32, out);
    let (rc, ro) = (rec.readback::<u32>(&c)?, rec.readback::<u32>(&o)?);
    rec.submit()?;
    let n = (rc.wait()?.as_slice()[2]).min(capacity) as usize;
    let o = ro.wait()?;
    let mut segs: Vec<Segment> = o.as_slice()[..6 * n]
        .chunks_exact(6)
        .map(|v| Segment {
            x1: v[0],
            y1: v[1],
            x2: v[2],
            y2: v[3],
            votes: v[4],
            line: v[5],
        })
        .collect();
    cpu::sort_segments(&mut segs);
    Ok(segs)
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
