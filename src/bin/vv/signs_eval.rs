//! `vv signs eval`: the signs pipeline and the colour-threshold baseline on labelled scenes,
//! and the overrides of the detector's parameters it takes.

use crate::args::{context, progress, BackendArg};
use crate::signs::HalfArg;
use clap::Args;
use std::path::PathBuf;
use std::time::Instant;
use vehicle_vision::pipelines::signs::baseline::Baseline;
use vehicle_vision::pipelines::signs::eval::*;
use vehicle_vision::pipelines::signs::*;
use vehicle_vision::{Error, Image, Result};

#[derive(Args)]
pub struct EvalArgs {
    /// The folder of frames.
    dir: PathBuf,
    /// The ground truth (GTSDB format: FILE;x1;y1;x2;y2;ClassId).
    #[arg(long)]
    gt: PathBuf,
    /// The classification database (GTSRB format); without it nothing is classified and
    /// no candidate is verified by the classifier.
    #[arg(long)]
    db: Option<PathBuf>,
    /// design, report or all frames.
    #[arg(long, value_enum, default_value = "all")]
    half: HalfArg,
    /// Only every n-th frame (a quick look).
    #[arg(long, default_value_t = 1)]
    every: usize,
    /// Print the result as JSON (the detector's tallies, the baseline's under "baseline").
    #[arg(long)]
    json: bool,
    /// Write an overlay a frame here: labelled signs green, the detector's finds white and
    /// false detections red, the baseline's boxes blue.
    #[arg(long)]
    draw: Option<PathBuf>,
    /// List the missed signs and the false detections of both methods.
    #[arg(long)]
    failures: bool,
    /// Classify with the paper's correlation classifier even when the database has a
    /// learned one.
    #[arg(long)]
    correlation: bool,
    #[command(flatten)]
    tune: SignTuneArgs,
    #[command(flatten)]
    backend: BackendArg,
}

impl EvalArgs {
    pub fn run(self) -> Result<()> {
        let EvalArgs {
            dir,
            gt,
            db,
            half,
            every,
            json,
            draw,
            failures,
            correlation,
            tune,
            backend,
        } = self;

        let ctx = context(&backend)?;
        if every == 0 {
            return Err(Error::invalid("every", "must be at least 1"));
        }
        let labels = load_gt(&gt)?;
        let frames: Vec<_> = frames_of(&dir, &labels)?
            .into_iter()
            .filter(|(f, _)| half.admits(f))
            .step_by(every)
            .collect();
        let db = db.map(SignDatabase::load).transpose()?.map(|d| {
            if correlation {
                d.with_linear(None)
            } else {
                d
            }
        });
        let det = SignDetector::new(tune.params())?;
        let base = Baseline::default();
        if let Some(d) = &draw {
            std::fs::create_dir_all(d).map_err(|e| Error::Io(format!("{}: {e}", d.display())))?;
        }
        let mut sum = Summary::new(2);
        let mut fails = String::new();
        let (mut t_det, mut t_base) = (0.0, 0.0);
        let bar = progress(frames.len() as u64, "frames");
        for (file, signs) in &frames {
            bar.inc(1);
            let frame = Image::<[u8; 3]>::open_rgb(dir.join(file))?;
            check_boxes(signs, frame.width(), frame.height())?;
            let t = Instant::now();
            let found = det.detect(&ctx, &frame, db.as_ref())?;
            t_det += t.elapsed().as_secs_f64();
            let t = Instant::now();
            let bfound = base.detect(&ctx, &frame, db.as_ref(), det.params())?;
            t_base += t.elapsed().as_secs_f64();
            let m = sum.add(0, file, signs, &found);
            let bm = sum.add(1, file, signs, &bfound);
            if failures {
                for (name, dets, mm) in [("detector", &found, &m), ("baseline", &bfound, &bm)] {
                    for (g, f) in signs.iter().zip(&mm.found) {
                        if !is_red(g.class_id) {
                            continue;
                        }
                        match f.and_then(|d| dets[d].class.as_ref()) {
                            None if f.is_none() => fails.push_str(&format!(
                                "{file} {name}: missed class {} {:?} ({} px)\n",
                                g.class_id,
                                g.bbox,
                                g.size()
                            )),
                            Some(c) if c.class_id != g.class_id => fails.push_str(&format!(
                                "{file} {name}: class {} {:?} ({} px) taken for {} ({:.2})\n",
                                g.class_id,
                                g.bbox,
                                g.size(),
                                c.class_id,
                                c.confidence
                            )),
                            _ => {}
                        }
                    }
                    for (d, &f) in dets.iter().zip(&mm.false_detection) {
                        if f {
                            fails.push_str(&format!(
                                "{file} {name}: false {:?} {:?} score {:.2} class {:?}\n",
                                d.shape,
                                d.bbox(),
                                d.score,
                                d.class
                                    .as_ref()
                                    .map(|c| (c.class_id, (c.confidence * 100.0).round() / 100.0))
                            ));
                        }
                    }
                }
            }
            if let Some(d) = &draw {
                let mut out = frame.clone();
                for g in signs {
                    let b = g.bbox;
                    out.draw_rect(
                        (
                            b.0.saturating_sub(2),
                            b.1.saturating_sub(2),
                            b.2 + 2,
                            b.3 + 2,
                        ),
                        [0, 255, 0],
                    );
                }
                for b in &bfound {
                    let r = b.bbox();
                    out.draw_rect(
                        (
                            r.0.saturating_sub(1),
                            r.1.saturating_sub(1),
                            r.2 + 1,
                            r.3 + 1,
                        ),
                        [40, 80, 255],
                    );
                }
                for (x, &f) in found.iter().zip(&m.false_detection) {
                    out.draw_rect(x.bbox(), if f { [255, 0, 0] } else { [255, 255, 255] });
                }
                let stem = file.rsplit_once('.').map(|p| p.0).unwrap_or(file);
                out.save(d.join(format!("{stem}.png")))?;
            }
        }
        bar.finish_and_clear();
        let n = frames.len().max(1) as f64;
        if json {
            let mut j = sum.all[0].to_json();
            j["design"] = sum.design[0].to_json();
            j["report"] = sum.report[0].to_json();
            j["ms_per_frame"] = serde_json::json!(1e3 * t_det / n);
            j["baseline"] = sum.all[1].to_json();
            j["baseline"]["design"] = sum.design[1].to_json();
            j["baseline"]["report"] = sum.report[1].to_json();
            j["baseline"]["ms_per_frame"] = serde_json::json!(1e3 * t_base / n);
            println!("{j}");
        } else {
            println!(
                "{} frames of {} on {} (database: {}); red-bordered signs, IoU >= 0.5",
                frames.len(),
                dir.display(),
                ctx.adapter_info(),
                db.as_ref()
                    .map(|d| format!("{} entries", d.len()))
                    .unwrap_or_else(|| "none".into())
            );
            print!("{}", sum.table(&["detector", "baseline"]));
            println!(
                "time a frame: detector {:.1} ms, baseline {:.1} ms",
                1e3 * t_det / n,
                1e3 * t_base / n
            );
            if failures {
                print!("{fails}");
            }
        }
        Ok(())
    }
}

/// Overrides of the detector's fitted parameters (to refit them on other data).
#[derive(Args)]
pub struct SignTuneArgs {
    /// Least correlation of a detection (0..1).
    #[arg(long)]
    pub threshold: Option<f64>,
    /// Least correlation of a classification by the paper's correlation classifier (0..1).
    #[arg(long)]
    pub class_threshold: Option<f64>,
    /// Least probability that a proposal is a sign, by the learned classifier (0..1).
    #[arg(long)]
    pub sign_probability: Option<f64>,
    /// Least probability of a proposal whose class has another shape than its model, by the
    /// learned classifier (0..1).
    #[arg(long, conflicts_with = "shapes_agree")]
    pub other_shape_probability: Option<f64>,
    /// Keep only proposals whose class has the shape of their model.
    #[arg(long)]
    pub shapes_agree: bool,
    /// The gate's least red level on the half-resolution map.
    #[arg(long)]
    pub gate: Option<u8>,
    /// Half-width of the red hue window, OpenCV hue units (2 degrees).
    #[arg(long)]
    pub hue_window: Option<u8>,
    /// Least HSI saturation of a red pixel.
    #[arg(long)]
    pub sat_min: Option<u8>,
    /// The suppression's bonus for larger models, score units per octave.
    #[arg(long)]
    pub size_bonus: Option<f64>,
    /// The Gaussian sigma of the models' borders as a fraction of the side (0: sharp).
    #[arg(long)]
    pub sigma: Option<f64>,
    /// The red enhancement's colour space (the paper compares the two).
    #[arg(long, value_enum)]
    pub space: Option<RedSpace>,
    /// No grey-world white balance before the red enhancement.
    #[arg(long)]
    pub no_white_balance: bool,
    /// Also filled-disc models (no entry, stop), besides rings and triangles.
    #[arg(long)]
    pub discs: bool,
}

impl SignTuneArgs {
    /// The detector's parameters with these overrides.
    pub fn params(&self) -> vehicle_vision::pipelines::signs::SignParams {
        let mut p = vehicle_vision::pipelines::signs::SignParams::default();
        if let Some(v) = self.threshold {
            p.detect_threshold = v;
        }
        if let Some(v) = self.class_threshold {
            p.class_threshold = v;
        }
        if let Some(v) = self.sign_probability {
            p.sign_probability = v;
        }
        if let Some(v) = self.other_shape_probability {
            p.other_shape_probability = Some(v);
        }
        if self.shapes_agree {
            p.other_shape_probability = None;
        }
        if let Some(v) = self.gate {
            p.gate = v;
        }
        if let Some(v) = self.hue_window {
            p.red.hue_window = v;
        }
        if let Some(v) = self.sat_min {
            p.red.sat_min = v;
        }
        if let Some(v) = self.size_bonus {
            p.size_bonus = v;
        }
        if let Some(v) = self.sigma {
            p.sigma = v;
        }
        if let Some(v) = self.space {
            p.space = v;
        }
        if self.no_white_balance {
            p.white_balance = false;
        }
        if self.discs {
            p.discs = true;
        }
        p
    }
}
