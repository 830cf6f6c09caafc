//! Long runs that watch for leaks: frames through the PISALA detector's stream, stereo
//! pairs through StereoBM and stereo frames through the pedestrian tracker, with the
//! process's resident memory and the context's live device objects
//! ([`Context::device_objects`]) sampled as they go. Shared by `examples/soak.rs`
//! (the long runs and their curves) and `tests/soak.rs` (a CI-sized run with a bound on
//! growth).

use crate::pipelines::pisala::rig::{self, Board, Suite};
use crate::pipelines::pisala::{eval, LineDetector};
use crate::stereo::{self, StereoBmParams};
use crate::stream::StreamOptions;
use crate::{Context, DeviceObjects, Error, Image, Result};

/// One point of a soak curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Frames (or pairs) done when the sample was taken.
    pub done: u64,
    /// Resident memory of the process, bytes (0 where it cannot be read: not Linux).
    pub rss_bytes: u64,
    /// The context's live device objects.
    pub objects: DeviceObjects,
}

/// The resident set size of this process, bytes (Linux: `/proc/self/statm`; `None`
/// elsewhere).
pub fn rss_bytes() -> Option<u64> {
    let statm = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * 4096)
}

fn sample(ctx: &Context, done: u64) -> Sample {
    Sample {
        done,
        rss_bytes: rss_bytes().unwrap_or(0),
        objects: ctx.device_objects(),
    }
}

/// Runs `step(i)` for `i` in `0..n`, sampling before the first and every `every` steps
/// (and after the last); `what` names the unit in the error for `every == 0`.
fn sampled(
    ctx: &Context,
    n: u64,
    every: u64,
    what: &str,
    on_sample: &mut dyn FnMut(&Sample),
    mut step: impl FnMut(u64) -> Result<()>,
) -> Result<Vec<Sample>> {
    if every == 0 {
        return Err(Error::invalid("every", format!("must be >= 1 {what}")));
    }
    let mut out = vec![sample(ctx, 0)];
    on_sample(&out[0]);
    for i in 0..n {
        step(i)?;
        let done = i + 1;
        if done.is_multiple_of(every) || done == n {
            out.push(sample(ctx, done));
            on_sample(out.last().expect("just pushed"));
        }
    }
    Ok(out)
}

/// A xorshift64 stream from `state` (the soak's synthetic pixels).
fn xorshift(mut state: u64) -> impl FnMut() -> u64 {
    move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    }
}

/// Runs `frames` PISALA rig frames (16 distinct ones of the clutter suite, cycled) through
/// [`LineDetector::stream`] on `ctx`, sampling every `every` frames (and once before the
/// first); `on_sample` sees each sample as it is taken. Every frame must be detected without
/// error.
pub fn pisala(
    ctx: &Context,
    frames: u64,
    every: u64,
    mut on_sample: impl FnMut(&Sample),
) -> Result<Vec<Sample>> {
    if every == 0 {
        return Err(Error::invalid("every", "must be >= 1 frame"));
    }
    let r = rig::Rig::new(Suite::Clutter, Board::Grey, 7);
    let images: Vec<Image<u8>> = rig::experiments()
        .iter()
        .step_by(17)
        .take(16)
        .map(|e| r.frame(e).image)
        .collect();
    let params = eval::detector_params(Suite::Clutter, &rig::Geometry::LOW);
    let det = LineDetector::new(ctx, &r.calibrated_camera(), params)?;
    let input = images.iter().cycle().take(frames as usize).cloned().map(Ok);
    let mut out = vec![sample(ctx, 0)];
    on_sample(&out[0]);
    for (i, d) in det.stream(input, StreamOptions::default()).enumerate() {
        d?;
        let done = i as u64 + 1;
        if done.is_multiple_of(every) || done == frames {
            out.push(sample(ctx, done));
            on_sample(out.last().expect("just pushed"));
        }
    }
    Ok(out)
}

/// Runs `pairs` stereo pairs (four 320x240 random-dot pairs with a ramp of disparities,
/// cycled) through [`stereo::stereo_bm`] on `ctx`, sampling every `every` pairs.
pub fn stereo_pairs(
    ctx: &Context,
    pairs: u64,
    every: u64,
    mut on_sample: impl FnMut(&Sample),
) -> Result<Vec<Sample>> {
    let (w, h) = (320u32, 240u32);
    let mut next = xorshift(0x2545_f491_4f6c_dd1d);
    let set: Vec<(Image<u8>, Image<u8>)> = (0..4)
        .map(|k| {
            let right = Image::from_fn(w + 64, h, |_, _| (next() >> 24) as u8)?;
            let left = Image::from_fn(w, h, |x, y| {
                let d = 8 + (y / 16 + k) % 40;
                right.as_slice()[(y * (w + 64) + x + d) as usize]
            })?;
            let right = Image::from_fn(w, h, |x, y| right.as_slice()[(y * (w + 64) + x) as usize])?;
            Ok((left, right))
        })
        .collect::<Result<_>>()?;
    let p = StereoBmParams::default();
    sampled(ctx, pairs, every, "pair", &mut on_sample, |i| {
        let (l, r) = &set[(i % set.len() as u64) as usize];
        stereo::stereo_bm(ctx, l, r, &p).map(drop)
    })
}

/// Runs `frames` frames of a rig street (its first 8 stereo pairs, cycled) through a
/// [`PedestrianTracker`](crate::pipelines::pedestrians::PedestrianTracker) on `ctx`, sampling
/// every `every` frames. The pipeline runs StereoBM, the symmetry accumulators, the distance
/// transform and the snakes every frame.
pub fn pedestrians(
    ctx: &Context,
    frames: u64,
    every: u64,
    mut on_sample: impl FnMut(&Sample),
) -> Result<Vec<Sample>> {
    use crate::pipelines::pedestrians::{rig as street, PedestrianParams, PedestrianTracker};
    let st = street::street(11);
    let set = (0..8)
        .map(|i| street::render(&st, i))
        .collect::<Result<Vec<_>>>()?;
    let cam = street::rig_camera();
    let mut tracker = PedestrianTracker::new(PedestrianParams::default())?;
    sampled(ctx, frames, every, "frame", &mut on_sample, |i| {
        let f = &set[(i % set.len() as u64) as usize];
        tracker.update(ctx, &f.left, Some(&f.right), &cam).map(drop)
    })
}

/// Runs `calls` submissions of the snakes' edge field ([`crate::Recorder::snake_field_of`]:
/// Sobel, the distance transform, the field) of a 64x48 random image on `ctx`, sampling
/// every `every` calls: small dispatches, many of them, where a driver's per-dispatch cost
/// (a leak of the Mesa 22.3 lavapipe once grew this run by about 0.16 MB a call) shows.
pub fn edge_fields(
    ctx: &Context,
    calls: u64,
    every: u64,
    mut on_sample: impl FnMut(&Sample),
) -> Result<Vec<Sample>> {
    let mut next = xorshift(0x9e37_79b9_7f4a_7c15);
    let img = Image::from_fn(64, 48, |_, _| (next() >> 56) as u8)?;
    sampled(ctx, calls, every, "call", &mut on_sample, |_| {
        let mut rec = ctx.recorder();
        let up = rec.upload(&img)?;
        let field = rec.snake_field_of(&up, 40)?;
        let rb = rec.readback::<u32>(&field)?;
        rec.submit()?;
        rb.wait().map(drop)
    })
}

/// Runs `calls` morphological openings (3x3 rectangle, [`crate::morphology::morphology`],
/// upload to readback) of random images whose width and height are drawn anew each call
/// from 1 to 120 px, sampling every `every` calls: the pattern of a caller whose frame size
/// keeps changing (crops, regions of interest), where a pool keyed by exact sizes fills with
/// single-use buffers (see `buffers::size_class`).
pub fn varied_sizes(
    ctx: &Context,
    calls: u64,
    every: u64,
    mut on_sample: impl FnMut(&Sample),
) -> Result<Vec<Sample>> {
    use crate::morphology::{self, MorphOp, Shape, StructuringElement};
    let mut next = xorshift(0x2545_f491_4f6c_dd1d);
    let se = StructuringElement {
        shape: Shape::Rect,
        width: 3,
        height: 3,
    };
    sampled(ctx, calls, every, "call", &mut on_sample, |_| {
        let (w, h) = (1 + (next() % 120) as u32, 1 + (next() % 120) as u32);
        let img = Image::from_fn(w, h, |_, _| (next() >> 56) as u8)?;
        morphology::morphology(ctx, &img, MorphOp::Open, se, 1).map(drop)
    })
}

/// Growth over a soak after its warm-up (the first `warmup` of the samples, a fraction in
/// 0..1): `(rss, buffers)`, each the largest later value over the value at the end of the
/// warm-up, minus one (0.05 = grew 5%). Buffers count from 1 so that a context holding none
/// reads 0 growth.
pub fn growth(samples: &[Sample], warmup: f64) -> (f64, f64) {
    if samples.len() < 2 {
        return (0.0, 0.0);
    }
    let k = ((samples.len() as f64 * warmup.clamp(0.0, 1.0)) as usize).clamp(1, samples.len() - 1);
    let base = samples[k];
    let after = &samples[k..];
    let max_rss = after.iter().map(|s| s.rss_bytes).max().unwrap_or(0);
    let max_buf = after.iter().map(|s| s.objects.buffers).max().unwrap_or(0);
    let rss = if base.rss_bytes == 0 {
        0.0
    } else {
        max_rss as f64 / base.rss_bytes as f64 - 1.0
    };
    let buf = (max_buf + 1) as f64 / (base.objects.buffers + 1) as f64 - 1.0;
    (rss, buf)
}
