//! `vv pisala detect`: the PISALA floor-line detector on frames.

use crate::args::{context, ms, progress, BackendArg, CameraFlags};
use clap::{Args, Subcommand};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use vehicle_vision::pipelines::pisala::{self, LineDetector, LineParams, Polarity};
use vehicle_vision::stream::StreamOptions;
use vehicle_vision::{Error, Image, Result};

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
    #[arg(required_unless_present = "list")]
    inputs: Vec<PathBuf>,
    /// A file listing more input frames, one path a line (`-`: standard input), read as the
    /// frames are processed (for recorded drives of any length).
    #[arg(long)]
    list: Option<PathBuf>,
    /// Frames a batch (one submission); default: from the device's limits.
    #[arg(long)]
    batch: Option<usize>,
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
            list,
            batch,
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
        let bar = match list {
            None => progress(inputs.len() as u64, "frames"),
            Some(_) => crate::args::progress_count("frames"),
        };
        let mut paths = crate::args::frame_paths(inputs, list.as_deref())?.peekable();
        let first = match paths.peek() {
            Some(Ok(p)) => p.clone(),
            Some(Err(e)) => return Err(e.clone()),
            None => return Err(Error::invalid("inputs", "no frame given")),
        };
        let (w, h) = open(&first)?.dimensions();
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
        // Frames are decoded as the stream pulls them, in bounded batches (one submission a
        // batch), and printed as they come, so memory stays flat however many are given.
        let pulled = std::cell::RefCell::new(std::collections::VecDeque::new());
        let frames = paths.map(|p| {
            let p = p?;
            pulled.borrow_mut().push_back(p.clone());
            open(&p)
        });
        let (mut n, mut total) = (0usize, 0usize);
        let mut failed: Vec<String> = Vec::new();
        let t = Instant::now();
        let opts = StreamOptions { batch };
        for found in det.stream(frames, opts) {
            let path = pulled.borrow_mut().pop_front().unwrap_or_default();
            total += 1;
            bar.inc(1);
            let d = match found {
                Ok(d) => d,
                Err(e) => {
                    let msg = format!("{}: {e}", path.display());
                    bar.suspend(|| eprintln!("{msg}"));
                    failed.push(msg);
                    continue;
                }
            };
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
                pisala::draw(&open(&path)?, &d)?.save(dir.join(format!("{name}.png")))?;
            }
        }
        bar.finish_and_clear();
        let dt: Duration = t.elapsed();
        eprintln!(
            "{n} of {total} frames with a line, {:.2} ms a frame including decoding ({})",
            ms(dt) / total.max(1) as f64,
            ctx.adapter_info()
        );
        match failed.first() {
            None => Ok(()),
            Some(first) => Err(Error::invalid(
                "inputs",
                format!(
                    "{} of {total} frames could not be processed (the first: {first})",
                    failed.len()
                ),
            )),
        }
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
