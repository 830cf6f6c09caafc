//! `vv pedestrians LEFT [RIGHT]` and `vv pedestrians eval`: the IVVI pedestrian pipeline on a
//! frame (or a rectified pair), and its evaluations beside the HOG baseline.

use crate::args::{context, BackendArg, CameraFlags};
use clap::{Args, Subcommand};
use std::path::PathBuf;
use std::time::Instant;
use vehicle_vision::pipelines::pedestrians::eval::{
    kitti_params, load_pennfudan, pennfudan_half, pennfudan_params, run_kitti, run_pennfudan,
    run_synthetic,
};
use vehicle_vision::pipelines::pedestrians::{detect_pedestrians_rgb, warning, PedestrianParams};
use vehicle_vision::pipelines::vehicles::eval::Half;
use vehicle_vision::{Error, Result, RgbImage};

/// `vv pedestrians`: detect in a frame, or `eval`.
#[derive(Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct PedestriansArgs {
    #[command(subcommand)]
    cmd: Option<PedestriansCmd>,
    #[command(flatten)]
    detect: DetectArgs,
}

#[derive(Subcommand)]
enum PedestriansCmd {
    /// Evaluate beside the HOG baseline: PennFudan (recall at IoU >= 0.5, false detections an
    /// image, contour IoU with the masks; design and report halves), KITTI (pedestrians >= 40
    /// px), or the synthetic stereo street (recall, contour IoU, track continuity, warnings).
    Eval(EvalArgs),
}

impl PedestriansArgs {
    pub fn run(self) -> Result<()> {
        match self.cmd {
            Some(PedestriansCmd::Eval(a)) => a.run(),
            None => self.detect.run(),
        }
    }
}

#[derive(Args)]
struct DetectArgs {
    /// The (left) frame: the kernels see it converted to grey as cv2 BGR2GRAY, the monocular
    /// appearance stage in colour.
    left: Option<PathBuf>,
    /// The rectified right frame of a stereo pair (enables the distance band).
    right: Option<PathBuf>,
    #[command(flatten)]
    camera: CameraFlags,
    /// Stereo baseline, m.
    #[arg(long, default_value_t = 0.3)]
    baseline: f64,
    /// Distance band `near,far`, m.
    #[arg(long, value_delimiter = ',')]
    band: Option<Vec<f64>>,
    /// Least candidate score of a symmetric region (default 0.6 with a right image, 0.4
    /// without).
    #[arg(long)]
    min_score: Option<f64>,
    /// Monocular: propose by symmetry alone (the paper's method) instead of by appearance.
    #[arg(long)]
    symmetry_only: bool,
    /// The vehicle's speed, km/h (for the warning).
    #[arg(long, default_value_t = 0.0)]
    speed: f64,
    /// Speed above which a pedestrian in the path warns, km/h.
    #[arg(long, default_value_t = 15.0)]
    warn_kmh: f64,
    /// Print JSON.
    #[arg(long)]
    json: bool,
    /// Draw the contours and boxes over the frame.
    #[arg(long)]
    draw: Option<PathBuf>,
    #[command(flatten)]
    backend: BackendArg,
}

impl DetectArgs {
    fn run(self) -> Result<()> {
        let Some(left) = self.left else {
            return Err(Error::invalid(
                "LEFT",
                "give a frame (or use `vv pedestrians eval`)",
            ));
        };
        let ctx = context(&self.backend)?;
        let lc = RgbImage::open_rgb(&left)?;
        let rc = self.right.as_deref().map(RgbImage::open_rgb).transpose()?;
        let l = vehicle_vision::cpu::color::to_gray(&lc)?;
        let r = rc.is_some();
        let cam = self.camera.camera(l.width(), l.height())?;
        let mut p = PedestrianParams {
            baseline_m: self.baseline,
            ..if r {
                PedestrianParams::default()
            } else {
                PedestrianParams::monocular()
            }
        };
        if let Some(m) = self.min_score {
            p.min_score = m;
        }
        if self.symmetry_only {
            p.appearance = None;
        }
        if let Some(b) = &self.band {
            let [near, far] = b[..] else {
                return Err(Error::invalid(
                    "band",
                    "give two distances: --band NEAR,FAR",
                ));
            };
            p.band_m = (near, far);
        }
        let t = Instant::now();
        let found = detect_pedestrians_rgb(&ctx, &lc, rc.as_ref(), &cam, &p)?;
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let warn = warning(&found, self.speed, self.warn_kmh);
        if self.json {
            let v: Vec<serde_json::Value> = found
                .iter()
                .map(|d| {
                    serde_json::json!({
                        "bbox": [d.bbox.0, d.bbox.1, d.bbox.2, d.bbox.3],
                        "contour": d.contour.iter().map(|&(x, y)| [x, y]).collect::<Vec<_>>(),
                        "distance_m": d.distance_m,
                        "in_path": d.in_path,
                    })
                })
                .collect();
            println!("{}", serde_json::json!({"pedestrians": v, "warning": warn}));
        } else {
            println!(
                "{} pedestrians in {ms:.1} ms on {}{}",
                found.len(),
                ctx.adapter_info(),
                if warn { " - WARNING" } else { "" }
            );
            for d in &found {
                println!(
                    "box {:?} distance {} score {:.2}{}",
                    d.bbox,
                    d.distance_m
                        .map(|m| format!("{m:.1} m"))
                        .unwrap_or_else(|| "-".into()),
                    d.score,
                    if d.in_path { " (in path)" } else { "" }
                );
            }
        }
        if let Some(path) = self.draw {
            let mut out = l.clone();
            for d in &found {
                out.draw_rect(d.bbox, 160);
                let n = d.contour.len();
                for i in 0..n {
                    let (a, b) = (d.contour[i], d.contour[(i + 1) % n]);
                    out.draw_line((a.0 as i64, a.1 as i64), (b.0 as i64, b.1 as i64), 255);
                }
            }
            out.save(&path)?;
        }
        Ok(())
    }
}

#[derive(Args)]
struct EvalArgs {
    /// A PennFudan folder (PNGImages/, PedMasks/, Annotation/).
    #[arg(long, conflicts_with_all = ["kitti", "synthetic"])]
    pennfudan: Option<PathBuf>,
    /// A KITTI folder (image_2/, label_2/, calib/).
    #[arg(long, conflicts_with = "synthetic")]
    kitti: Option<PathBuf>,
    /// The synthetic stereo street.
    #[arg(long)]
    synthetic: bool,
    /// Only one half (PennFudan: by name; KITTI: frames < 20 design; synthetic: design seeds
    /// from 1, report seeds from 2026).
    #[arg(long, value_enum)]
    half: Option<Half>,
    /// Synthetic: sequences of each half.
    #[arg(long, default_value_t = 12)]
    sequences: u32,
    /// Synthetic: frames a sequence.
    #[arg(long, default_value_t = 20)]
    frames: u32,
    /// PennFudan and KITTI: propose by symmetry alone (the paper's method) instead of by
    /// appearance.
    #[arg(long)]
    symmetry_only: bool,
    /// Print the (report half's, or the chosen half's) results as JSON.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    backend: BackendArg,
}

impl EvalArgs {
    fn monocular(&self, mut p: PedestrianParams) -> PedestrianParams {
        if self.symmetry_only {
            p.appearance = None;
        }
        p
    }

    fn run(self) -> Result<()> {
        let ctx = context(&self.backend)?;
        let halves: Vec<Half> = match self.half {
            Some(h) => vec![h],
            None => vec![Half::Design, Half::Report],
        };
        let mut last_json = serde_json::Value::Null;
        if let Some(dir) = &self.pennfudan {
            let imgs = load_pennfudan(dir)?;
            let p = self.monocular(pennfudan_params());
            for &h in &halves {
                let n = imgs.iter().filter(|i| pennfudan_half(&i.name) == h).count();
                let r = run_pennfudan(&ctx, &imgs, Some(h), &p)?;
                if !self.json {
                    println!(
                        "{}",
                        r.table(&format!("PennFudan, {h:?} half ({n} images)"))
                    );
                }
                last_json = r.to_json();
            }
        } else if let Some(dir) = &self.kitti {
            let p = self.monocular(kitti_params());
            for &h in &halves {
                let r = run_kitti(&ctx, dir, Some(h), &p, None)?;
                if !self.json {
                    println!(
                        "{}",
                        r.table(&format!("KITTI pedestrians >= 40 px, {h:?} half"))
                    );
                }
                last_json = r.to_json();
            }
        } else if self.synthetic {
            let p = PedestrianParams::default();
            for &h in &halves {
                let seed = if h == Half::Design { 1 } else { 2026 };
                let t = Instant::now();
                let r = run_synthetic(&ctx, seed, self.sequences, self.frames, &p)?;
                if !self.json {
                    println!(
                        "{}({:.0} ms a frame, rendering included, on {})\n",
                        r.table(&format!(
                            "Synthetic stereo street, {h:?} seeds from {seed}: {} sequences of {} frames",
                            self.sequences, self.frames
                        )),
                        t.elapsed().as_secs_f64() * 1e3 / (self.sequences * self.frames).max(1) as f64,
                        ctx.adapter_info()
                    );
                }
                last_json = r.to_json();
            }
        } else {
            return Err(Error::invalid(
                "eval",
                "give --pennfudan DIR, --kitti DIR or --synthetic",
            ));
        }
        if self.json {
            println!("{last_json}");
        }
        Ok(())
    }
}
