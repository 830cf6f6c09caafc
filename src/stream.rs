//! Streams of frames: [`FrameStream`], the sequence API of every pipeline.
//!
//! A recorded drive has 10^5 to 10^6 frames; a stream takes them from any iterator and gives
//! one result a frame, in order, while holding at most two batches in memory:
//!
//! - frames are pulled [`StreamOptions::batch`] at a time (by default a size chosen from the
//!   device's limits, [`default_batch`]); each batch is one submission;
//! - double buffering: the next batch is uploaded and submitted *before* the previous one is
//!   read back and finished on the host, so on a GPU the host part of batch `k` (readback,
//!   decoding, fitting) overlaps the kernels of batch `k + 1`;
//! - a frame that cannot be used gives its own `Err` in its place and the stream goes on:
//!   an `Err` from the input iterator is passed through, and a frame whose size differs from
//!   the first frame's is an [`Error::InvalidInput`] naming `frames` and its index;
//! - a failed batch (a lost device: [`Error::DeviceLost`]) gives its error for each of its
//!   frames; the stream goes on pulling, so later frames give the same error rather than
//!   hang, and the caller decides when to stop.
//!
//! ```
//! use vehicle_vision::pipelines::pisala::{rig, LineDetector, LineParams};
//! use vehicle_vision::{Backend, Context, Image};
//! # fn main() -> vehicle_vision::Result<()> {
//! let ctx = Context::new(Backend::Cpu)?;
//! let det = LineDetector::new(&ctx, &rig::nominal_camera(), LineParams::default())?;
//! // Any iterator of frames: here 10 synthetic ones, made as they are pulled.
//! let frames = (0..10).map(|i| Image::<u8>::from_fn(176, 144, |x, _| 200 - (x + i) as u8 % 50));
//! let mut n = 0;
//! for found in det.stream(frames, Default::default()) {
//!     let _detection = found?;
//!     n += 1;
//! }
//! assert_eq!(n, 10);
//! # Ok(()) }
//! ```

use crate::{Context, Error, Image, Pixel, Result};
use std::collections::VecDeque;

/// How a [`FrameStream`] batches its frames.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StreamOptions {
    /// Frames a batch (one submission); `None` takes [`default_batch`]. Must be >= 1.
    pub batch: Option<usize>,
}

/// The batch size a stream takes by default for frames of `frame_bytes` bytes on `ctx`.
///
/// On a GPU: as many frames as fit in a quarter of the largest buffer the device allows when
/// each frame needs 32 times its size in intermediate images, at most 32 and at least 1 (a
/// 640x480 grey frame: 32). On the CPU reference: two frames a host thread (the host stages
/// of a batch's frames run in parallel), at most 32.
pub fn default_batch(ctx: &Context, frame_bytes: usize) -> usize {
    const MOST: usize = 32;
    match ctx.gpu() {
        Some(g) => {
            let budget = (g.limits.max_buffer_size / 4) as usize;
            (budget / (32 * frame_bytes.max(1))).clamp(1, MOST)
        }
        None => (2 * ctx.threads()).clamp(1, MOST),
    }
}

/// The two stages of a batch: `submit` records and submits the kernels of a batch of frames
/// and returns what is pending; `finish` waits for it and gives one result a frame (an `Err`
/// for the whole batch, or per frame).
type Submit<'a, T, P> = Box<dyn FnMut(&[&Image<T>]) -> Result<P> + 'a>;
type Finish<'a, P, O> = Box<dyn FnMut(P) -> Result<Vec<Result<O>>> + 'a>;

/// A batch in flight: per frame, the error it already has (or `None` where it was submitted),
/// and the pending work of the submitted frames.
struct InFlight<P> {
    slots: Vec<Option<Error>>,
    pending: Result<P>,
}

/// One result a frame, in order, from frames pulled in bounded batches (see the module docs).
/// Made by a pipeline's `stream` method.
pub struct FrameStream<'a, T: Pixel, P, O> {
    frames: Box<dyn Iterator<Item = Result<Image<T>>> + 'a>,
    submit: Submit<'a, T, P>,
    finish: Finish<'a, P, O>,
    batch: usize,
    size: Option<(u32, u32)>,
    pulled: usize,
    exhausted: bool,
    in_flight: Option<InFlight<P>>,
    ready: VecDeque<Result<O>>,
}

impl<'a, T: Pixel, P, O> FrameStream<'a, T, P, O> {
    /// A stream over `frames` with the two stages of a pipeline. `batch` >= 1.
    pub(crate) fn new(
        frames: impl Iterator<Item = Result<Image<T>>> + 'a,
        batch: usize,
        submit: impl FnMut(&[&Image<T>]) -> Result<P> + 'a,
        finish: impl FnMut(P) -> Result<Vec<Result<O>>> + 'a,
    ) -> Self {
        FrameStream {
            frames: Box::new(frames),
            submit: Box::new(submit),
            finish: Box::new(finish),
            batch: batch.max(1),
            size: None,
            pulled: 0,
            exhausted: false,
            in_flight: None,
            ready: VecDeque::new(),
        }
    }

    /// A stream that gives `err` once and ends (a bad option, say).
    pub(crate) fn failed(err: Error) -> Self {
        let mut s = FrameStream::new(
            std::iter::empty(),
            1,
            |_: &[&Image<T>]| Err(Error::invalid("frames", "unused")),
            |_: P| Ok(Vec::new()),
        );
        s.exhausted = true;
        s.ready.push_back(Err(err));
        s
    }

    /// The batch size in use.
    pub fn batch(&self) -> usize {
        self.batch
    }

    /// Frames pulled from the input so far (including those of the batch in flight).
    pub fn frames_pulled(&self) -> usize {
        self.pulled
    }

    /// Pulls and submits the next batch; `None` once the input is exhausted.
    fn launch(&mut self) -> Option<InFlight<P>> {
        let mut frames = Vec::with_capacity(self.batch);
        let mut slots = Vec::with_capacity(self.batch);
        while frames.len() < self.batch {
            let Some(item) = self.frames.next() else {
                self.exhausted = true;
                break;
            };
            let index = self.pulled;
            self.pulled += 1;
            let checked = item.and_then(|f| {
                let dims = f.dimensions();
                match self.size {
                    None => {
                        self.size = Some(dims);
                        Ok(f)
                    }
                    Some(s) if s == dims => Ok(f),
                    Some((w, h)) => Err(Error::invalid(
                        "frames",
                        format!(
                            "frame {index} is {}x{}; the stream's frames are {w}x{h}",
                            dims.0, dims.1
                        ),
                    )),
                }
            });
            match checked {
                Ok(f) => {
                    frames.push(f);
                    slots.push(None);
                }
                Err(e) => slots.push(Some(e)),
            }
        }
        if slots.is_empty() {
            return None;
        }
        let refs: Vec<&Image<T>> = frames.iter().collect();
        let pending = if refs.is_empty() {
            Err(Error::invalid("frames", "no usable frame in the batch"))
        } else {
            (self.submit)(&refs)
        };
        Some(InFlight { slots, pending })
    }

    /// Finishes a batch into `ready`, in frame order.
    fn drain(&mut self, b: InFlight<P>) {
        let used = b.slots.iter().filter(|s| s.is_none()).count();
        let outputs = b.pending.and_then(|p| (self.finish)(p)).and_then(|v| {
            if v.len() == used {
                Ok(v)
            } else {
                Err(Error::invalid(
                    "frames",
                    format!("the pipeline gave {} results for {used} frames", v.len()),
                ))
            }
        });
        match outputs {
            Ok(v) => {
                let mut v = v.into_iter();
                for s in b.slots {
                    self.ready.push_back(match s {
                        Some(e) => Err(e),
                        None => v.next().expect("one output a used frame"),
                    });
                }
            }
            Err(e) => {
                for s in b.slots {
                    self.ready.push_back(Err(s.unwrap_or_else(|| e.clone())));
                }
            }
        }
    }
}

impl<T: Pixel, P, O> Iterator for FrameStream<'_, T, P, O> {
    type Item = Result<O>;

    fn next(&mut self) -> Option<Result<O>> {
        loop {
            if let Some(r) = self.ready.pop_front() {
                return Some(r);
            }
            // Submit the next batch first, then finish the one before it: on a GPU the
            // host work below overlaps the kernels just submitted.
            let next = if self.exhausted { None } else { self.launch() };
            let prev = self.in_flight.take();
            self.in_flight = next;
            match prev {
                Some(b) => self.drain(b),
                None if self.in_flight.is_none() => return None,
                None => {}
            }
        }
    }
}

/// The batch size of `opts` for frames of `frame_bytes` bytes on `ctx`, or the error naming
/// `opts.batch` when it is 0.
pub(crate) fn batch_of(ctx: &Context, opts: StreamOptions, frame_bytes: usize) -> Result<usize> {
    match opts.batch {
        Some(0) => Err(Error::invalid("batch", "0 frames a batch: give at least 1")),
        Some(n) => Ok(n),
        None => Ok(default_batch(ctx, frame_bytes)),
    }
}
