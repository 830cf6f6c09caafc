//! Pyramidal Lucas-Kanade tracking on the GPU (`shaders/flow.wgsl`): both pyramids, the
//! Scharr derivatives of every level and, a level at a time, the first frame's windows (one
//! invocation a point and pixel) and the iterations (a workgroup of 64 invocations a point,
//! sharing the window's pixels; lane 0 adds their exact integer partial sums),
//! all in one submission. Equals [`vehicle_vision_cpu::flow`] bit for bit; see there for the fixed
//! point and how it follows OpenCV's `calcOpticalFlowPyrLK`.
//!
//! The defaults ([`FlowParams::default`]) are OpenCV's: a 21x21 window, `maxLevel` 3, 30
//! iterations or a step of at most 0.01 px, `minEigThreshold` 1e-4.
//!
//! # Example
//! ```
//! use vehicle_vision::flow::{track, FlowParams};
//! use vehicle_vision::{Backend, Context, Image};
//! # fn main() -> vehicle_vision::Result<()> {
//! let ctx = Context::new(Backend::Auto)?;
//! let f = |x: f64, y: f64| (128.0 + 60.0 * (x / 6.0).sin() * (y / 8.0).cos()) as u8;
//! let a = Image::<u8>::from_fn(120, 90, |x, y| f(x as f64, y as f64))?;
//! let b = Image::<u8>::from_fn(120, 90, |x, y| f(x as f64 + 2.5, y as f64))?; // moved 2.5 px left
//! let out = track(&ctx, &a, &b, &[[60.0, 45.0], [30.0, 40.0]], &FlowParams::default())?;
//! for t in &out.tracks {
//!     assert!(t.status && (t.x2 - (t.x - 2.5)).abs() < 0.1 && (t.y2 - t.y).abs() < 0.1, "{t:?}");
//! }
//! # Ok(()) }
//! ```

use crate::buffers::{DeviceImage, Recorder, SliceReadback};
use crate::corners::{CornerParams, SelectParams};
use crate::dispatch::{linear_groups, Kernel};
use crate::{Context, Image, PixelFormat, Result};
use vehicle_vision_cpu::flow as cpu;
pub use vehicle_vision_cpu::flow::{
    levels_used, FlowParams, FlowResult, RawTrack, Track, MAX_LEVEL, MAX_WIN,
};

const SCHARR: Kernel = Kernel {
    family: "flow",
    entry: "scharr",
};
const PATCH: Kernel = Kernel {
    family: "flow",
    entry: "patch_values",
};
const TRACK_GROUP: Kernel = Kernel {
    family: "flow",
    entry: "track_group",
};
const TRACK_LANES: Kernel = Kernel {
    family: "flow",
    entry: "track_lanes",
};

/// How the GPU runs the iterations. Both give the same bits; only the speed differs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TrackKernel {
    /// [`TrackKernel::Lanes`] on software adapters (lavapipe, llvmpipe), else
    /// [`TrackKernel::Group`].
    #[default]
    Auto,
    /// A workgroup of 64 invocations a point, sharing its window's pixels: the parallelism
    /// a hardware GPU needs (2000 points are 128,000 invocations).
    Group,
    /// One invocation a point: fastest on a software adapter, where barriers are coroutine
    /// switches (measured on lavapipe: 0.59 s against 1.02 s for 2000 points at 640x480).
    Lanes,
}

crate::dispatch::uniform!(
    "flow",
    /// The uniform of `shaders/flow.wgsl`.
    Params {
        width: u32,
        height: u32,
        stride8: u32,
        stride16: u32,
        npts: u32,
        win: u32,
        level: u32,
        top: u32,
        half: i32,
        iters: u32,
        eps2: u32,
        min_eig_lo: u32,
        min_eig_hi: u32,
        j0: u32,
        j1: u32,
        _p0: u32,
    }
);

/// Words of per-point state in the shader.
const STATE_WORDS: usize = 12;

/// Iterations one `track_lanes` dispatch runs at most: llvmpipe (lavapipe, GL) stops the
/// loops nested in one outer loop of an invocation after 65535 iterations in all, and an
/// iteration is `win^2 + win` of them.
fn chunk_iters(win: u32) -> u32 {
    (32768 / (win * win + win)).max(1)
}

fn uniforms(size: (u32, u32), npts: usize, c: &cpu::FlowConsts, level: u32, top: u32) -> Params {
    Params {
        width: size.0,
        height: size.1,
        stride8: PixelFormat::U8.stride_words(size.0),
        stride16: PixelFormat::I16.stride_words(size.0),
        npts: npts as u32,
        win: c.win,
        level,
        top,
        half: c.half,
        iters: c.iters,
        eps2: c.eps2,
        min_eig_lo: c.min_eig as u32,
        min_eig_hi: (c.min_eig >> 32) as u32,
        j0: 0,
        j1: c.iters,
        _p0: 0,
    }
}

/// Tracks on their way back from a submission.
pub struct PendingFlow {
    inner: Inner,
    points: Vec<[f32; 2]>,
    win: u32,
    levels_used: u32,
}

enum Inner {
    Cpu(Vec<RawTrack>),
    Gpu(SliceReadback<u32>),
}

impl PendingFlow {
    /// The fixed-point results, one per point in order (after the submission).
    pub fn wait_raw(self) -> Result<Vec<RawTrack>> {
        Ok(match self.inner {
            Inner::Cpu(r) => r,
            Inner::Gpu(rb) => rb
                .wait()?
                .chunks_exact(STATE_WORDS)
                .take(self.points.len())
                .map(|s| RawTrack {
                    x2: s[0] as i32,
                    y2: s[1] as i32,
                    status: s[2],
                    err_sum: s[3],
                })
                .collect(),
        })
    }

    /// The tracks, one per point in order (after the submission).
    pub fn wait(self) -> Result<FlowResult> {
        let (points, win, levels_used) = (self.points.clone(), self.win, self.levels_used);
        let raw = self.wait_raw()?;
        Ok(FlowResult {
            tracks: cpu::finish(&points, &raw, win),
            levels_used,
        })
    }
}

impl Recorder<'_> {
    /// OpenCV's LK derivatives `(Ix, Iy)` (`i16`) of an 8-bit image; see [`cpu::scharr`].
    pub fn flow_scharr(&mut self, img: &DeviceImage) -> Result<(DeviceImage, DeviceImage)> {
        self.check_inputs(PixelFormat::U8, &[("img", img)])?;
        if let Some(c) = img.cpu::<u8>() {
            let (a, b) = self.ctx.install(|| cpu::scharr(c))?;
            return Ok((DeviceImage::from_cpu(a), DeviceImage::from_cpu(b)));
        }
        let (w, h) = img.dimensions();
        let dx = self.alloc_image(w, h, PixelFormat::I16)?;
        let dy = self.alloc_image(w, h, PixelFormat::I16)?;
        let c = FlowParams::default().consts()?;
        let u = uniforms((w, h), 0, &c, 0, 0);
        self.dispatch(
            SCHARR,
            &u,
            &[
                (1, img.buffer().unwrap()),
                (7, dx.buffer().unwrap()),
                (8, dy.buffer().unwrap()),
            ],
            linear_groups(u.stride16 as u64 * h as u64),
        )?;
        Ok((dx, dy))
    }

    /// Tracks `points` (px) from `prev` into `next` (8-bit, one size); the results come back
    /// after the submission, one per point in order.
    pub fn flow_track(
        &mut self,
        prev: &DeviceImage,
        next: &DeviceImage,
        points: &[[f32; 2]],
        p: &FlowParams,
    ) -> Result<PendingFlow> {
        self.flow_track_with(prev, next, points, p, TrackKernel::Auto)
    }

    /// [`Recorder::flow_track`] with the GPU kernel chosen (the same results either way).
    pub fn flow_track_with(
        &mut self,
        prev: &DeviceImage,
        next: &DeviceImage,
        points: &[[f32; 2]],
        p: &FlowParams,
        kernel: TrackKernel,
    ) -> Result<PendingFlow> {
        self.check_inputs(PixelFormat::U8, &[("prev", prev), ("next", next)])?;
        let c = p.consts()?;
        cpu::check_frames(prev.dimensions(), next.dimensions(), p.win)?;
        let pts = cpu::to_fixed(points)?;
        let (w, h) = prev.dimensions();
        let top = levels_used(w, h, p.win, p.max_level);
        let pending = |inner| PendingFlow {
            inner,
            points: points.to_vec(),
            win: p.win,
            levels_used: top,
        };
        if let (Some(a), Some(b)) = (prev.cpu::<u8>(), next.cpu::<u8>()) {
            let (raw, _) = self.ctx.install(|| cpu::track_fixed(a, b, &pts, p))?;
            return Ok(pending(Inner::Cpu(raw)));
        }
        let group = match kernel {
            TrackKernel::Group => true,
            TrackKernel::Lanes => false,
            TrackKernel::Auto => {
                self.ctx.adapter_info().kind != crate::context::DeviceKind::SoftwareGpu
            }
        };
        let mut init = vec![0u32; STATE_WORDS * pts.len().max(1)];
        init.chunks_exact_mut(STATE_WORDS).for_each(|s| s[2] = 1);
        let state = self.upload_slice(&init)?;
        if pts.is_empty() {
            return Ok(pending(Inner::Gpu(self.readback_slice(&state)?)));
        }
        let flat: Vec<i32> = pts.iter().flatten().copied().collect();
        let pbuf = self.upload_slice(&flat)?;
        let area = (p.win * p.win) as usize;
        let patch = self.alloc_slice::<u32>("flow windows (bytes)", 2 * area * pts.len())?;
        let pp = self.pyramid(prev, top + 1)?;
        let np = self.pyramid(next, top + 1)?;
        for l in (0..=top).rev() {
            let li = l as usize;
            let (dx, dy) = self.flow_scharr(&pp[li])?;
            let u = uniforms(pp[li].dimensions(), pts.len(), &c, l, top);
            self.dispatch(
                PATCH,
                &u,
                &[
                    (1, pp[li].buffer().unwrap()),
                    (2, dx.buffer().unwrap()),
                    (3, dy.buffer().unwrap()),
                    (4, pbuf.buffer().unwrap()),
                    (5, patch.buffer().unwrap()),
                ],
                linear_groups((area * pts.len()) as u64),
            )?;
            let bind = [
                (1, np[li].buffer().unwrap()),
                (4, pbuf.buffer().unwrap()),
                (5, patch.buffer().unwrap()),
                (6, state.buffer().unwrap()),
            ];
            if group {
                // A workgroup (64 invocations) a point.
                self.dispatch(TRACK_GROUP, &u, &bind, linear_groups(64 * pts.len() as u64))?;
            } else {
                let step = chunk_iters(p.win);
                for j0 in (0..c.iters).step_by(step as usize) {
                    let uj = Params {
                        j0,
                        j1: (j0 + step).min(c.iters),
                        ..u
                    };
                    self.dispatch(TRACK_LANES, &uj, &bind, linear_groups(pts.len() as u64))?;
                }
            }
        }
        Ok(pending(Inner::Gpu(self.readback_slice(&state)?)))
    }
}

/// Tracks `points` (px) from `prev` into `next` on `ctx`: one entry per point, in order, and
/// the coarsest level used; one submission.
pub fn track(
    ctx: &Context,
    prev: &Image<u8>,
    next: &Image<u8>,
    points: &[[f32; 2]],
    p: &FlowParams,
) -> Result<FlowResult> {
    track_pending(ctx, prev, next, points, p, TrackKernel::Auto)?.wait()
}

/// [`track`]'s fixed-point results (what parity compares), with the GPU kernel chosen.
pub fn track_raw(
    ctx: &Context,
    prev: &Image<u8>,
    next: &Image<u8>,
    points: &[[f32; 2]],
    p: &FlowParams,
    kernel: TrackKernel,
) -> Result<Vec<RawTrack>> {
    track_pending(ctx, prev, next, points, p, kernel)?.wait_raw()
}

fn track_pending(
    ctx: &Context,
    prev: &Image<u8>,
    next: &Image<u8>,
    points: &[[f32; 2]],
    p: &FlowParams,
    kernel: TrackKernel,
) -> Result<PendingFlow> {
    p.validate()?;
    cpu::check_frames(prev.dimensions(), next.dimensions(), p.win)?;
    let mut rec = ctx.recorder();
    let (a, b) = (rec.upload(prev)?, rec.upload(next)?);
    let pending = rec.flow_track_with(&a, &b, points, p, kernel)?;
    rec.submit()?;
    Ok(pending)
}

/// Point matches between two frames, in pixels: `a[i]` in the first, `b[i]` in the second.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Matches {
    /// Points of the first frame.
    pub a: Vec<[f64; 2]>,
    /// The same points tracked into the second frame.
    pub b: Vec<[f64; 2]>,
    /// Corners found in the first frame (before tracking).
    pub corners: usize,
}

/// Matches of two frames as the motion-stereo branch makes them: goodFeaturesToTrack corners
/// of `a`, tracked into `b`, and, with `fb_max_px`, tracked back into `a`: a match is kept
/// where both tracks succeed and the backward track returns within `fb_max_px` of its corner
/// (the forward-backward check, a documented addition to the paper's steps; 0.5 px in the
/// CLI). Both frames are uploaded once, in the corners' submission; the forward and the
/// backward tracks take one submission each (the corner list and the forward ends are
/// needed on the host in between). See [`matches_on`] for frames already on the device.
pub fn matches(
    ctx: &Context,
    a: &Image<u8>,
    b: &Image<u8>,
    corner: &CornerParams,
    sel: &SelectParams,
    p: &FlowParams,
    fb_max_px: Option<f32>,
) -> Result<Matches> {
    check_fb(fb_max_px)?;
    cpu::check_frames(a.dimensions(), b.dimensions(), p.win)?;
    sel.validate()?;
    corner.validate()?;
    let mut rec = ctx.recorder();
    let (da, db) = (rec.upload(a)?, rec.upload(b)?);
    let resp = rec.corner_response(&da, corner)?;
    let pending = rec.corner_candidates(&resp, sel)?;
    rec.submit()?;
    let c = crate::corners::space(&pending.wait()?, a.width(), a.height(), sel);
    matches_from(ctx, &da, &db, &c, p, fb_max_px)
}

/// [`matches()`] of two 8-bit frames already on `ctx`'s device (three submissions; nothing
/// but the corner list and the tracks comes back).
pub fn matches_on(
    ctx: &Context,
    a: &DeviceImage,
    b: &DeviceImage,
    corner: &CornerParams,
    sel: &SelectParams,
    p: &FlowParams,
    fb_max_px: Option<f32>,
) -> Result<Matches> {
    check_fb(fb_max_px)?;
    sel.validate()?;
    corner.validate()?;
    let mut rec = ctx.recorder();
    let resp = rec.corner_response(a, corner)?;
    let pending = rec.corner_candidates(&resp, sel)?;
    rec.submit()?;
    let c = crate::corners::space(&pending.wait()?, a.width(), a.height(), sel);
    matches_from(ctx, a, b, &c, p, fb_max_px)
}

fn check_fb(fb_max_px: Option<f32>) -> Result<()> {
    if let Some(m) = fb_max_px {
        if !(m.is_finite() && m > 0.0) {
            return Err(crate::Error::invalid(
                "fb_max_px",
                format!("{m} is not a positive distance"),
            ));
        }
    }
    Ok(())
}

/// The tracking half of [`matches_on`]: `corners` of `a` (from
/// [`Recorder::corner_candidates`] and [`crate::corners::space`], for instance recorded
/// into the frame's own first submission) tracked into `b` and, with `fb_max_px`, back.
/// One submission a direction.
pub fn matches_from(
    ctx: &Context,
    a: &DeviceImage,
    b: &DeviceImage,
    corners: &[crate::corners::Corner],
    p: &FlowParams,
    fb_max_px: Option<f32>,
) -> Result<Matches> {
    check_fb(fb_max_px)?;
    p.validate()?;
    cpu::check_frames(a.dimensions(), b.dimensions(), p.win)?;
    let pts: Vec<[f32; 2]> = corners.iter().map(|c| [c.x as f32, c.y as f32]).collect();
    let run = |x: &DeviceImage, y: &DeviceImage, pts: &[[f32; 2]]| -> Result<Vec<Track>> {
        let mut rec = ctx.recorder();
        let pending = rec.flow_track(x, y, pts, p)?;
        rec.submit()?;
        Ok(pending.wait()?.tracks)
    };
    let fwd = run(a, b, &pts)?;
    let back = match fb_max_px {
        Some(_) => {
            let ends: Vec<[f32; 2]> = fwd.iter().map(|t| [t.x2, t.y2]).collect();
            Some(run(b, a, &ends)?)
        }
        None => None,
    };
    let mut out = Matches {
        corners: corners.len(),
        ..Matches::default()
    };
    for (i, f) in fwd.iter().enumerate() {
        let ok = f.status
            && match (&back, fb_max_px) {
                (Some(bk), Some(m)) => bk[i].status && (bk[i].x2 - f.x).hypot(bk[i].y2 - f.y) <= m,
                _ => true,
            };
        if ok {
            out.a.push([f.x as f64, f.y as f64]);
            out.b.push([f.x2 as f64, f.y2 as f64]);
        }
    }
    Ok(out)
}
