//! `vv signs eval`: the signs pipeline and the colour-threshold baseline on labelled scenes.

use crate::args::{context, progress, BackendArg};
use crate::signs::{HalfArg, SignTuneArgs};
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
