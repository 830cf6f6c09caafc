//! `vv signs detect` and `vv signs db` (and the halves `vv signs eval` shares): the signs
//! pipeline on frames, and a database from labelled scenes.

use crate::args::{context, progress, BackendArg};
use clap::{Args, Subcommand, ValueEnum};
use std::path::PathBuf;
use std::time::Instant;
use vehicle_vision::pipelines::signs::eval::*;
use vehicle_vision::pipelines::signs::*;
use vehicle_vision::{Image, Result};

/// The signs subcommands.
#[derive(Subcommand)]
pub enum SignsCmd {
    /// Red-border models correlated with the red-enhanced image, then classification
    /// against a database folder (GTSRB format: labels.csv + images).
    Detect(DetectArgs),
    /// Evaluate the detector and the colour-threshold baseline on labelled scenes (GTSDB
    /// gt.txt): recall at IoU >= 0.5, false detections a frame, precision, top-1, by
    /// category and size, for the design half, the report half and all frames.
    Eval(crate::signs_eval::EvalArgs),
    /// Write a GTSRB-format database folder (labels.csv + PNG crops) from labelled scenes.
    Db(DbArgs),
}

impl SignsCmd {
    pub fn run(self) -> Result<()> {
        match self {
            SignsCmd::Detect(a) => a.run(),
            SignsCmd::Eval(a) => a.run(),
            SignsCmd::Db(a) => a.run(),
        }
    }
}

#[derive(Args)]
pub struct DetectArgs {
    /// Input RGB frame.
    input: PathBuf,
    /// The database folder.
    #[arg(long)]
    db: Option<PathBuf>,
    /// Least correlation of a detection (0..1); the detector's default when left out.
    #[arg(long)]
    threshold: Option<f64>,
    /// Correlate circles with the achromatic mask too (end-of-prohibition signs).
    #[arg(long)]
    achromatic: bool,
    /// The vehicle's speed, km/h: run the speed supervisor on the recognised signs.
    #[arg(long)]
    speed: Option<f64>,
    /// Warning signs alert above this speed, km/h.
    #[arg(long, default_value_t = 50.0)]
    warning_speed: f64,
    /// Print the detections as JSON.
    #[arg(long)]
    json: bool,
    /// Draw the boxes over the frame (circles red, triangles yellow, classified white).
    #[arg(long)]
    draw: Option<PathBuf>,
    #[command(flatten)]
    backend: BackendArg,
}

impl DetectArgs {
    pub fn run(self) -> Result<()> {
        let DetectArgs {
            input,
            db,
            threshold,
            achromatic,
            speed,
            warning_speed,
            json,
            draw,
            backend,
        } = self;

        let ctx = context(&backend)?;
        let frame = Image::<[u8; 3]>::open_rgb(&input)?;
        let db = db.map(SignDatabase::load).transpose()?;
        let d = SignParams::default();
        let det = SignDetector::new(SignParams {
            detect_threshold: threshold.unwrap_or(d.detect_threshold),
            achromatic,
            ..d
        })?;
        let t = Instant::now();
        let found = det.detect(&ctx, &frame, db.as_ref())?;
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let ids: Vec<u32> = found
            .iter()
            .filter_map(|d| d.class.as_ref().map(|c| c.class_id))
            .collect();
        let alerts = match speed {
            Some(v) => SpeedSupervisor::new(warning_speed)?.update(&ids, v)?,
            None => Vec::new(),
        };
        if json {
            let v: Vec<serde_json::Value> = found.iter().map(sign_json).collect();
            let a: Vec<String> = alerts.iter().map(|a| format!("{a:?}")).collect();
            println!("{}", serde_json::json!({"signs": v, "alerts": a}));
        } else {
            println!(
                "{} signs in {ms:.1} ms on {}",
                found.len(),
                ctx.adapter_info()
            );
            for d in &found {
                let class = d
                    .class
                    .as_ref()
                    .map(|c| format!("class {} ({:.2})", c.class_id, c.confidence))
                    .unwrap_or_else(|| "unclassified".into());
                println!(
                    "{:?} {}x{} at ({}, {}) score {:.2}: {class}",
                    d.shape, d.size, d.size, d.x, d.y, d.score
                );
            }
            for a in &alerts {
                println!("alert: {a:?}");
            }
        }
        if let Some(p) = draw {
            let mut out = frame.clone();
            for d in &found {
                let col = match (d.class.is_some(), d.shape) {
                    (true, _) => [255, 255, 255],
                    (false, Shape::Circle) => [255, 0, 0],
                    _ => [255, 220, 0],
                };
                out.draw_rect(d.bbox(), col);
            }
            out.save(&p)?;
        }
        Ok(())
    }
}

#[derive(Args)]
pub struct DbArgs {
    /// The folder of frames.
    #[arg(long = "from-gtsdb")]
    from_gtsdb: PathBuf,
    /// Their ground truth (GTSDB format).
    #[arg(long)]
    gt: PathBuf,
    /// The output folder.
    #[arg(long)]
    out: PathBuf,
    /// Also copy the entries of this GTSRB-format folder (e.g. traffic_sign_gtsrb).
    #[arg(long)]
    with: Option<PathBuf>,
    /// Which frames give crops: the design half (default; the report half stays unseen).
    #[arg(long, value_enum, default_value = "design")]
    half: HalfArg,
    /// Mine this many non-signs a frame with the detector and train the learned
    /// classifier (classifier.txt); 0 writes the crops only (the paper's correlation
    /// classifier).
    #[arg(long, default_value_t = vehicle_vision::pipelines::signs::eval::MINED_PER_FRAME)]
    negatives: usize,
    /// Then mine this many hard non-signs a frame (proposals away from every sign that the
    /// first classifier takes for signs) and train again; 0: one round.
    #[arg(long, default_value_t = vehicle_vision::pipelines::signs::eval::HARD_PER_FRAME)]
    hard: usize,
    /// Training passes of the learned classifier.
    #[arg(long, default_value_t = 30)]
    epochs: usize,
    /// Its L2 penalty.
    #[arg(long, default_value_t = vehicle_vision::pipelines::signs::linear::TRAIN_LAMBDA)]
    lambda: f64,
    /// Its class balance, 0..=1 (0: every sample weighs alike; 1: every class alike).
    #[arg(long, default_value_t = vehicle_vision::pipelines::signs::linear::TRAIN_BALANCE)]
    balance: f64,
    /// Warped variants of each labelled crop among its training samples.
    #[arg(long, default_value_t = 9)]
    warps: usize,
    /// Train one stage only (no pictogram classifier).
    #[arg(long)]
    one_stage: bool,
    /// Mine with the filled-disc models too (for a detector run with `--discs`).
    #[arg(long)]
    discs: bool,
    #[command(flatten)]
    backend: BackendArg,
}

impl DbArgs {
    pub fn run(self) -> Result<()> {
        let DbArgs {
            from_gtsdb,
            gt,
            out,
            with,
            half,
            negatives,
            hard,
            epochs,
            lambda,
            balance,
            warps,
            one_stage,
            discs,
            backend,
        } = self;

        let labels = load_gt(&gt)?;
        let frames = frames_of(&from_gtsdb, &labels)?;
        let ctx = context(&backend)?;
        let det = SignDetector::new(SignParams {
            discs,
            ..SignParams::default()
        })?;
        let miner = (negatives > 0).then_some(Miner {
            ctx: &ctx,
            detector: &det,
            per_frame: negatives,
        });
        // The bar advances as each frame is considered (crops, and mining when asked).
        let bar = progress(frames.len() as u64, "frames");
        let n = write_database(
            &from_gtsdb,
            &frames,
            |f| {
                bar.inc(1);
                half.admits(f)
            },
            miner.as_ref(),
            with.as_deref(),
            &out,
        )?;
        bar.finish_and_clear();
        println!("{n} entries written to {}", out.display());
        if negatives > 0 {
            let t = Instant::now();
            let training = Training {
                epochs,
                lambda,
                balance,
                warps,
                two_stage: !one_stage,
            };
            let (c, found) = train_in_two_rounds(
                &ctx,
                &det,
                &from_gtsdb,
                &frames,
                |f| half.admits(f),
                hard,
                &out,
                &training,
            )?;
            if hard > 0 {
                println!("{found} hard non-signs mined, classifier trained again");
            }
            let p = out.join(CLASSIFIER_FILE);
            vehicle_vision::write_atomic(&p, c.to_text().as_bytes())?;
            println!(
                "classifier of {} classes trained in {:.1} s: {}",
                c.pictogram
                    .as_ref()
                    .map_or(c.classes.len(), |s| s.classes.len()),
                t.elapsed().as_secs_f64(),
                p.display()
            );
        }
        Ok(())
    }
}

#[derive(Clone, Copy, ValueEnum)]
pub enum HalfArg {
    Design,
    Report,
    All,
    /// The design half's even-numbered frames: a database built on them, evaluated on the
    /// odd ones (and the other way), gives thresholds on frames its classifier never saw.
    DesignEven,
    /// The design half's odd-numbered frames.
    DesignOdd,
}

impl HalfArg {
    /// Whether the frame file `file` is in this half.
    pub fn admits(self, file: &str) -> bool {
        use vehicle_vision::pipelines::signs::eval::Half;
        match self {
            HalfArg::All => true,
            HalfArg::Design => Half::of(file) == Half::Design,
            HalfArg::Report => Half::of(file) == Half::Report,
            HalfArg::DesignEven | HalfArg::DesignOdd => {
                let odd = file
                    .split('.')
                    .next()
                    .and_then(|n| n.parse::<u32>().ok())
                    .map(|n| n % 2 == 1);
                Half::of(file) == Half::Design && odd == Some(matches!(self, HalfArg::DesignOdd))
            }
        }
    }
}

pub fn sign_json(d: &vehicle_vision::pipelines::signs::Detection) -> serde_json::Value {
    serde_json::json!({
        "x": d.x, "y": d.y, "size": d.size, "box": d.bbox(),
        "shape": format!("{:?}", d.shape),
        "channel": format!("{:?}", d.channel),
        "score": d.score,
        "class_id": d.class.as_ref().map(|c| c.class_id),
        "confidence": d.class.as_ref().map(|c| c.confidence),
    })
}

#[cfg(test)]
mod tests {
    use super::HalfArg;

    #[test]
    fn the_design_folds_split_the_design_half() {
        let (even, odd) = (HalfArg::DesignEven, HalfArg::DesignOdd);
        assert!(even.admits("00300.jpg") && !odd.admits("00300.jpg"));
        assert!(odd.admits("00449.jpg") && !even.admits("00449.jpg"));
        // Report frames and unnumbered names are in neither fold.
        for f in ["00450.jpg", "00451.jpg", "frame.jpg"] {
            assert!(!even.admits(f) && !odd.admits(f), "{f}");
        }
    }
}
