//! `vv vehicles detect` and `vv vehicles eval`: the vehicles pipeline on frames and on a
//! KITTI-format folder beside the shadow baseline.

use crate::args::{context, open_cv_gray, progress, BackendArg, CameraFlags};
use clap::{Args, Subcommand};
use std::path::PathBuf;
use std::time::Instant;
use vehicle_vision::pipelines::vehicles::eval::{kitti_camera, load_kitti, table, Half, Tally};
use vehicle_vision::pipelines::vehicles::{baseline, detect_vehicles, VehicleParams};
use vehicle_vision::{Error, Image, Result};

/// The vehicles subcommands.
#[derive(Subcommand)]
pub enum VehiclesCmd {
    /// Vehicles in one frame (a road camera: `--camera camera.json` or the flags of
    /// `vv birdseye`).
    Detect(DetectArgs),
    /// Evaluate on a KITTI-format folder (image_2/, label_2/, calib/; the camera 1.65 m up,
    /// level, P2's intrinsics): recall at IoU >= 0.5 and 0.7 of the visible cars and vans,
    /// by box height, false detections a frame, precision, ego lane, beside the shadow
    /// baseline, for the design half (frames < 20) and the report half.
    Eval(EvalArgs),
}

impl VehiclesCmd {
    pub fn run(self) -> Result<()> {
        match self {
            VehiclesCmd::Detect(a) => a.run(),
            VehiclesCmd::Eval(a) => a.run(),
        }
    }
}

#[derive(Args)]
pub struct DetectArgs {
    /// Input frame (colour converted as cv2 BGR2GRAY).
    input: PathBuf,
    #[command(flatten)]
    camera: CameraFlags,
    /// The search's seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Most detections.
    #[arg(long, default_value_t = 4)]
    max: usize,
    /// Print the detections as JSON.
    #[arg(long)]
    json: bool,
    /// Draw the boxes over the frame (ego lane white, others grey).
    #[arg(long)]
    draw: Option<PathBuf>,
    #[command(flatten)]
    backend: BackendArg,
}

impl DetectArgs {
    pub fn run(self) -> Result<()> {
        let DetectArgs {
            input,
            camera,
            seed,
            max,
            json,
            draw,
            backend,
        } = self;

        let ctx = context(&backend)?;
        let img = open_cv_gray(&input)?;
        let cam = camera.camera(img.width(), img.height())?;
        let p = VehicleParams {
            seed,
            max_vehicles: max,
            ..Default::default()
        };
        let t = Instant::now();
        let found = detect_vehicles(&ctx, &img, &cam, &p)?;
        let ms = t.elapsed().as_secs_f64() * 1e3;
        if json {
            let v: Vec<serde_json::Value> = found
                    .iter()
                    .map(|d| {
                        let m = d.model;
                        serde_json::json!({
                            "box": [d.bbox.0, d.bbox.1, d.bbox.2, d.bbox.3],
                            "model": {"x": m.x, "y": m.y, "w": m.w, "h": m.h, "t": m.t, "m": m.m, "roof": m.roof},
                            "energy": d.energy, "confidence": d.confidence, "ego_lane": d.in_ego_lane,
                        })
                    })
                    .collect();
            println!("{}", serde_json::Value::Array(v));
        } else {
            println!(
                "{} vehicles in {ms:.1} ms on {}",
                found.len(),
                ctx.adapter_info()
            );
            for d in &found {
                println!(
                    "box {:?} energy {:.3} confidence {:.3}{}",
                    d.bbox,
                    d.energy,
                    d.confidence,
                    if d.in_ego_lane { " (ego lane)" } else { "" }
                );
            }
        }
        if let Some(p) = draw {
            let mut out = img.clone();
            for d in &found {
                out.draw_rect(d.bbox, if d.in_ego_lane { 255 } else { 160 });
            }
            out.save(&p)?;
        }
        Ok(())
    }
}

#[derive(Args)]
pub struct EvalArgs {
    /// The KITTI folder.
    dir: PathBuf,
    /// Only one half.
    #[arg(long, value_enum)]
    half: Option<Half>,
    /// Every n-th frame.
    #[arg(long, default_value_t = 1)]
    every: usize,
    /// Print the report half's (or the chosen half's) tallies as JSON.
    #[arg(long)]
    json: bool,
    /// Write every frame with the boxes drawn (truth green, detector magenta with a red
    /// inner line in the ego lane, baseline blue) to this folder.
    #[arg(long)]
    draw: Option<PathBuf>,
    /// Print every missed vehicle and false detection.
    #[arg(long)]
    failures: bool,
    /// The search's seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Energy weights: symmetry, gradient, distance, shadow, shadow contrast, sides
    /// (default: the detector's fitted weights).
    #[arg(long, value_delimiter = ',')]
    weights: Option<Vec<f64>>,
    /// Largest energy of a detection (default: the detector's).
    #[arg(long, allow_hyphen_values = true)]
    max_energy: Option<f64>,
    /// Largest energy of a niche's seed (default: the detector's).
    #[arg(long, allow_hyphen_values = true)]
    seed_energy: Option<f64>,
    /// Most niches (default: the detector's).
    #[arg(long)]
    niches: Option<usize>,
    /// Most detections a frame (default: the detector's).
    #[arg(long)]
    max: Option<usize>,
    /// Pyramid levels (default: the detector's).
    #[arg(long)]
    levels: Option<u32>,
    /// Height band of each level's grid, level px (default: the detector's).
    #[arg(long)]
    band: Option<u32>,
    /// The finest pyramid level searched (default: the detector's).
    #[arg(long)]
    finest: Option<u32>,
    #[command(flatten)]
    backend: BackendArg,
}

impl EvalArgs {
    pub fn run(self) -> Result<()> {
        let EvalArgs {
            dir,
            half,
            every,
            json,
            draw,
            failures,
            seed,
            weights,
            max_energy,
            seed_energy,
            niches,
            max,
            levels,
            band,
            finest,
            backend,
        } = self;

        let ctx = context(&backend)?;
        if every == 0 {
            return Err(Error::invalid("every", "must be at least 1"));
        }
        let frames: Vec<_> = load_kitti(&dir)?
            .into_iter()
            .filter(|f| half.is_none_or(|h| f.half() == h))
            .step_by(every)
            .collect();
        if let Some(d) = &draw {
            std::fs::create_dir_all(d).map_err(|e| Error::Io(format!("{}: {e}", d.display())))?;
        }
        let mut p = VehicleParams {
            seed,
            ..Default::default()
        };
        if let Some(w) = weights {
            if w.len() != 6 {
                return Err(Error::invalid("weights", "six comma-separated numbers"));
            }
            p.weights = vehicle_vision::energy::Weights {
                k_sim: w[0],
                k_grad: w[1],
                k_dist: w[2],
                k_shadow: w[3],
                k_contrast: w[4],
                k_sides: w[5],
            };
        }
        p.max_energy = max_energy.unwrap_or(p.max_energy);
        p.seed_energy = seed_energy.unwrap_or(p.seed_energy);
        p.niches = niches.unwrap_or(p.niches);
        p.max_vehicles = max.unwrap_or(p.max_vehicles);
        p.levels = levels.unwrap_or(p.levels);
        p.band_px = band.unwrap_or(p.band_px);
        p.finest_level = finest.unwrap_or(p.finest_level);
        let bp = baseline::BaselineParams::default();
        // [design, report] x [detector, baseline]
        let mut tallies = vec![vec![Tally::default(); 2]; 2];
        let (mut t_det, mut t_base) = (0.0, 0.0);
        let bar = progress(frames.len() as u64, "frames");
        for f in &frames {
            bar.inc(1);
            let rgb = Image::<[u8; 3]>::open_rgb(&f.image)?;
            let gray = vehicle_vision::cpu::color::to_gray(&rgb)?;
            let cam = kitti_camera(f.intrinsics, gray.width(), gray.height());
            let t = Instant::now();
            let found = detect_vehicles(&ctx, &gray, &cam, &p)?;
            t_det += t.elapsed().as_secs_f64();
            let t = Instant::now();
            let bfound = baseline::detect(&gray, &cam, &bp)?;
            t_base += t.elapsed().as_secs_f64();
            let dets: Vec<_> = found.iter().map(|d| (d.bbox, d.in_ego_lane)).collect();
            let bdets: Vec<_> = bfound.iter().map(|d| (d.0, false)).collect();
            let h = (f.half() == Half::Report) as usize;
            for (m, d) in [(0, &dets), (1, &bdets)] {
                let before = tallies[h][m].clone();
                tallies[h][m].add(&f.objects, d, &cam);
                if failures {
                    let now = &tallies[h][m];
                    println!(
                        "{:06} {}: {} visible, {} found, {} false of {} detections {:?}",
                        f.number,
                        ["detector", "baseline"][m],
                        now.vehicles - before.vehicles,
                        now.found - before.found,
                        now.false_detections - before.false_detections,
                        d.len(),
                        d.iter().map(|x| x.0).collect::<Vec<_>>()
                    );
                }
            }
            if let Some(dir) = &draw {
                let mut out = rgb.clone();
                for o in f.objects.iter().filter(|o| o.is_visible()) {
                    let b = o.pixel_box();
                    out.draw_rect(
                        (
                            b.0.saturating_sub(1),
                            b.1.saturating_sub(1),
                            b.2 + 1,
                            b.3 + 1,
                        ),
                        [0, 255, 0],
                    );
                }
                for b in &bdets {
                    out.draw_rect(b.0, [60, 120, 255]);
                }
                for d in &found {
                    let b = d.bbox;
                    out.draw_rect(b, [255, 0, 255]);
                    out.draw_rect(
                        (
                            b.0 + 1,
                            b.1 + 1,
                            b.2.saturating_sub(1).max(b.0 + 2),
                            b.3.saturating_sub(1).max(b.1 + 2),
                        ),
                        if d.in_ego_lane {
                            [255, 0, 0]
                        } else {
                            [255, 0, 255]
                        },
                    );
                }
                out.save(dir.join(format!("{:06}.png", f.number)))?;
            }
        }
        bar.finish_and_clear();
        if json {
            let h = match half {
                Some(Half::Design) => 0,
                _ => 1,
            };
            println!(
                "{}",
                serde_json::json!({
                    "detector": tallies[h][0].to_json(),
                    "baseline": tallies[h][1].to_json(),
                })
            );
            return Ok(());
        }
        let mut rows = Vec::new();
        for (h, name) in [(0, "design"), (1, "report")] {
            if tallies[h][0].frames > 0 {
                rows.push((name, "detector", &tallies[h][0]));
                rows.push((name, "baseline", &tallies[h][1]));
            }
        }
        print!("{}", table(&rows));
        let n = frames.len().max(1) as f64;
        println!(
            "{} frames on {}: detector {:.1} ms a frame, baseline {:.1} ms",
            frames.len(),
            ctx.adapter_info(),
            1e3 * t_det / n,
            1e3 * t_base / n
        );
        Ok(())
    }
}
