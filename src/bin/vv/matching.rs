//! `vv match`: the correlation family (cv2.matchTemplate's six methods).

use crate::args::{context, open_cv_gray, BackendArg};
use clap::Args;
use std::path::PathBuf;
use std::time::Instant;
use vehicle_vision::correlation::Method;
use vehicle_vision::{Error, Image, Result};

#[derive(Args)]
pub struct MatchArgs {
    /// Input image (colour converted as cv2 BGR2GRAY).
    input: PathBuf,
    /// Template image.
    template: PathBuf,
    /// The method.
    #[arg(long, value_enum, default_value = "ccoeff-normed")]
    method: Method,
    /// A mask of the template's size (non-zero = used).
    #[arg(long)]
    mask: Option<PathBuf>,
    /// Write the score map as an 8-bit PNG (normed scores: -1..1 to 0..255; others scaled
    /// to their range, best bright).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Least score of a peak (normed: -1..1; the others in their units; for the SqDiff
    /// methods the largest).
    #[arg(long)]
    threshold: Option<f64>,
    /// Most peaks.
    #[arg(long, default_value_t = 10)]
    max: usize,
    /// Peaks closer than this (px, Chebyshev) to a better one are dropped.
    #[arg(long, default_value_t = 4)]
    nms: u32,
    /// Print the peaks as JSON: [{"x", "y", "score"}], best first, score as a float.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    backend: BackendArg,
}

impl MatchArgs {
    pub fn run(self) -> Result<()> {
        let MatchArgs {
            input,
            template,
            method,
            mask,
            output,
            threshold,
            max,
            nms,
            json,
            backend,
        } = self;

        use vehicle_vision::correlation::{self as corr, SCORE_ONE};
        let ctx = context(&backend)?;
        let img = open_cv_gray(&input)?;
        let templ = open_cv_gray(&template)?;
        let mask = mask.map(|m| Image::<u8>::open(&m)).transpose()?;
        let m = method;
        let t = Instant::now();
        let score = corr::match_template(&ctx, &img, &templ, m, mask.as_ref())?;
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let thr = match threshold {
            Some(v) if !v.is_finite() => {
                return Err(Error::invalid("threshold", "must be finite"));
            }
            Some(v) if m.is_normed() => (v * SCORE_ONE as f64).round() as i32,
            Some(v) => v.round().clamp(i32::MIN as f64, i32::MAX as f64) as i32,
            None if m.lower_is_better() => i32::MAX,
            None => i32::MIN,
        };
        let peaks = corr::find_peaks(&score, m, thr, nms, max);
        if json {
            let v: Vec<serde_json::Value> = peaks
                .iter()
                .map(|p| serde_json::json!({"x": p.x, "y": p.y, "score": m.to_f64(p.score)}))
                .collect();
            println!("{}", serde_json::Value::Array(v));
        } else {
            println!(
                "{}x{} scores in {ms:.1} ms on {}",
                score.width(),
                score.height(),
                ctx.adapter_info()
            );
            for p in &peaks {
                println!("peak at ({}, {}) score {:.5}", p.x, p.y, m.to_f64(p.score));
            }
        }
        if let Some(o) = output {
            let (lo, hi) = if m.is_normed() {
                (-(SCORE_ONE as i64), SCORE_ONE as i64)
            } else {
                let s = score.as_slice();
                (
                    *s.iter().min().unwrap() as i64,
                    (*s.iter().max().unwrap() as i64).max(*s.iter().min().unwrap() as i64 + 1),
                )
            };
            let out = Image::from_fn(score.width(), score.height(), |x, y| {
                let v = score.get(x, y).unwrap() as i64;
                let mut t = ((v - lo) * 255 / (hi - lo)).clamp(0, 255) as u8;
                if m.lower_is_better() {
                    t = 255 - t;
                }
                t
            })?;
            out.save(&o)?;
        }
        Ok(())
    }
}
