//! `vv pisala detect`: the PISALA floor-line detector on frames.

use crate::args::{context, ms, progress, BackendArg, CameraFlags};
use clap::{Args, Subcommand};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use vehicle_vision::pipelines::pisala::{self, LineDetector, LineParams, Polarity};
use vehicle_vision::{Error, Image, Result};

/// Frames decoded and detected together by `vv pisala detect` (one submission each).
const BATCH: usize = 64;

/// The PISALA subcommands.
#[derive(Subcommand)]
pub enum PisalaCmd {
    /// Detect the floor line in frames (colour frames are reduced to Y of YCrCb).
    Detect(DetectArgs),
    /// Run the paper's evaluation on the synthetic rig and print the tables.
    Eval(crate::pisala_eval::EvalArgs),
}

impl PisalaCmd {
    pub fn run(self) -> Result<()> {
        match self {
            PisalaCmd::Detect(a) => a.run(),
            PisalaCmd::Eval(a) => a.run(),
        }
    }
}

#[derive(Args)]
pub struct DetectArgs {
    /// Input frames.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    #[command(flatten)]
    cam: CameraFlags,
    /// Width of the painted line, mm.
    #[arg(long, default_value_t = 25.0)]
    line_width_mm: f64,
    /// Dark lines (the paper's black tape), bright lines, or either.
    #[arg(long, value_enum, default_value = "dark")]
    polarity: Polarity,
    /// Print one JSON object a frame.
    #[arg(long)]
    json: bool,
    /// Write an overlay PNG a frame into this folder.
    #[arg(long)]
    draw: Option<PathBuf>,
    #[command(flatten)]
    backend: BackendArg,
}

impl DetectArgs {
    pub fn run(self) -> Result<()> {
        let DetectArgs {
            inputs,
            cam,
            line_width_mm,
            polarity,
            json,
            draw,
            backend,
        } = self;

        let ctx = context(&backend)?;
        let open = |p: &PathBuf| -> Result<Image<u8>> {
            vehicle_vision::cpu::color::to_gray(&Image::<[u8; 3]>::open_rgb(p)?)
        };
        let (w, h) = open(&inputs[0])?.dimensions();
        let camera = cam.camera(w, h)?;
        let params = LineParams {
            line_width_mm,
            polarity,
            ..Default::default()
        };
        let det = LineDetector::new(&ctx, &camera, params)?;
        if let Some(d) = &draw {
            std::fs::create_dir_all(d).map_err(|e| Error::Io(format!("{}: {e}", d.display())))?;
        }
        // Frames are decoded and detected BATCH at a time (one submission a batch), so that
        // memory stays bounded however many frames are given.
        let bar = progress(inputs.len() as u64, "frames");
        let (mut n, mut dt) = (0, Duration::ZERO);
        for chunk in inputs.chunks(BATCH) {
            let frames = chunk.iter().map(open).collect::<Result<Vec<_>>>()?;
            let t = Instant::now();
            let refs: Vec<&Image<u8>> = frames.iter().collect();
            let found = det.detect_batch(&refs)?;
            dt += t.elapsed();
            bar.inc(chunk.len() as u64);
            for ((path, frame), d) in chunk.iter().zip(&frames).zip(&found) {
                n += d.centre.is_some() as usize;
                let line = if json {
                    serde_json::json!({
                        "file": path.display().to_string(),
                        "status": d.status.as_str(),
                        "centre": line_json(&d.centre),
                        "left": line_json(&d.left),
                        "right": line_json(&d.right),
                    })
                    .to_string()
                } else {
                    match &d.centre {
                        Some(c) => format!(
                            "{}: centre ({:.1}, {:.1}) - ({:.1}, {:.1}) px, rho {:.1} mm, phi {:.1}°, inliers {}/{}",
                            path.display(), c.x1, c.y1, c.x2, c.y2, c.rho_mm, c.phi_deg,
                            d.inliers[0], d.inliers[1]
                        ),
                        None => format!("{}: {}", path.display(), d.status.as_str()),
                    }
                };
                bar.suspend(|| println!("{line}"));
                if let Some(dir) = &draw {
                    let name = path
                        .file_stem()
                        .map(|s| s.to_string_lossy().to_string())
                        .unwrap_or_default();
                    pisala::draw(frame, d)?.save(dir.join(format!("{name}.png")))?;
                }
            }
        }
        bar.finish_and_clear();
        eprintln!(
            "{n} of {} frames with a line, {:.2} ms a frame ({})",
            inputs.len(),
            ms(dt) / inputs.len() as f64,
            ctx.adapter_info()
        );
        Ok(())
    }
}

fn line_json(l: &Option<vehicle_vision::pipelines::pisala::Line>) -> serde_json::Value {
    match l {
        None => serde_json::Value::Null,
        Some(l) => serde_json::json!({
            "x1": l.x1, "y1": l.y1, "x2": l.x2, "y2": l.y2,
            "rho_mm": l.rho_mm, "phi_deg": l.phi_deg,
        }),
    }
}
