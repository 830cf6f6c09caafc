//! `vv mav follow` and `vv mav eval`: MAV line following (seed 001) on frames, and the
//! paper's two experiments on the rig beside real UAV power-line images (PLDU).

use crate::args::{context, progress, BackendArg};
use clap::{Args, Subcommand, ValueEnum};
use std::path::PathBuf;
use vehicle_vision::pipelines::mav::eval::{
    experiment_text, pldu_files, pldu_params, pldu_text, run_experiment, run_pldu, ExperimentRun,
    PlduRun, PlduTally, Tally, RIG_ROWS,
};
use vehicle_vision::pipelines::mav::rig::{Experiment, RigParams};
use vehicle_vision::pipelines::mav::{
    Branch, ColourFilter, FollowOutput, Follower, LineSeg, MavParams, MotionMethod,
};
use vehicle_vision::{Error, Image, Result};

/// The MAV subcommands.
#[derive(Subcommand)]
pub enum MavCmd {
    /// Follow a line through frames (in order): one JSON object a frame.
    Follow(FollowArgs),
    /// The paper's experiments on the rig and the PLDU images, beside the baseline.
    Eval(EvalArgs),
}

impl MavCmd {
    pub fn run(self) -> Result<()> {
        match self {
            MavCmd::Follow(a) => a.run(),
            MavCmd::Eval(a) => a.run(),
        }
    }
}

/// The branch flag.
#[derive(Clone, Copy, ValueEnum)]
pub enum BranchArg {
    /// Colour filter AND Canny.
    Edge,
    /// Motion stereo against an earlier frame.
    Motion,
    /// Both, fused.
    Fused,
}

/// The motion branch's method.
#[derive(Clone, Copy, ValueEnum)]
pub enum MotionMethodArg {
    /// The earlier frame warped onto the current one by the floor's homography; what differs
    /// stands off the floor (the default).
    FloorParallax,
    /// The paper's: F, Hartley's rectification, StereoBM above the floor's disparities.
    Stereo,
}

#[derive(Args)]
pub struct FollowArgs {
    /// Input frames, in flight order.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Which branch gives the line.
    #[arg(long, value_enum, default_value = "edge")]
    branch: BranchArg,
    /// How the motion branch finds the structure above the floor.
    #[arg(long, value_enum, default_value = "floor-parallax")]
    motion_method: MotionMethodArg,
    /// The line's HSV range, H1,S1,V1:H2,S2,V2 (H 0..179; H1 > H2 wraps through red).
    /// Default: orange (5,100,80:25,255,255).
    #[arg(long)]
    colour: Option<String>,
    /// Thin grey structures of any colour (power lines) instead of an HSV range: the PLDU
    /// settings.
    #[arg(long, conflicts_with = "colour")]
    thin: bool,
    /// Print one JSON object a frame (else one line of text).
    #[arg(long)]
    json: bool,
    /// Write an overlay PNG a frame into this folder.
    #[arg(long)]
    draw: Option<PathBuf>,
    #[command(flatten)]
    backend: BackendArg,
}

fn seg_json(l: &LineSeg) -> serde_json::Value {
    let r = |v: f64| (v * 10.0).round() / 10.0;
    serde_json::json!({"x1": r(l.x1), "y1": r(l.y1), "x2": r(l.x2), "y2": r(l.y2)})
}

fn draw(frame: &Image<[u8; 3]>, out: &FollowOutput, path: &std::path::Path) -> Result<()> {
    let mut img = frame.clone();
    for m in out.merged.iter().skip(1).take(10) {
        let s = m.seg;
        img.draw_line(
            (s.x1.round() as i64, s.y1.round() as i64),
            (s.x2.round() as i64, s.y2.round() as i64),
            [255, 255, 0],
        );
    }
    if let Some(l) = out.line {
        for o in -1i64..=1 {
            for (dx, dy) in [(o, 0), (0, o)] {
                img.draw_line(
                    (l.x1.round() as i64 + dx, l.y1.round() as i64 + dy),
                    (l.x2.round() as i64 + dx, l.y2.round() as i64 + dy),
                    [255, 0, 255],
                );
            }
        }
    }
    // The reference row.
    let (w, h) = img.dimensions();
    let y = (MavParams::default().tail.reference_row * (h as f64 - 1.0)).round() as i64;
    img.draw_line(
        (w as i64 / 2 - 10, y),
        (w as i64 / 2 + 10, y),
        [0, 255, 255],
    );
    img.save(path)
}

impl FollowArgs {
    pub fn run(self) -> Result<()> {
        let ctx = context(&self.backend)?;
        let mut p = if self.thin {
            pldu_params()
        } else {
            MavParams::default()
        };
        if let Some(c) = &self.colour {
            p.edge.colour = ColourFilter::parse_hsv(c)?;
        }
        p.motion.method = match self.motion_method {
            MotionMethodArg::FloorParallax => MotionMethod::FloorParallax,
            MotionMethodArg::Stereo => MotionMethod::Stereo,
        };
        let branch = match self.branch {
            BranchArg::Edge => Branch::Edge,
            BranchArg::Motion => Branch::Motion,
            BranchArg::Fused => Branch::Fused,
        };
        if branch != Branch::Edge && self.inputs.len() < 2 {
            return Err(Error::invalid(
                "inputs",
                format!(
                    "the {} branch pairs each frame with an earlier one and needs at least two frames (one given; `--branch edge` runs on one)",
                    branch.name()
                ),
            ));
        }
        if let Some(d) = &self.draw {
            std::fs::create_dir_all(d).map_err(|e| Error::Io(format!("{}: {e}", d.display())))?;
        }
        let mut follower = Follower::new(&ctx, p, branch)?;
        for path in &self.inputs {
            let frame = Image::<[u8; 3]>::open_rgb(path)?;
            let out = follower.push(&frame).map_err(|e| match e {
                Error::InvalidInput {
                    arg: "frame",
                    reason,
                } => Error::invalid("inputs", format!("{}: {reason}", path.display())),
                e => e,
            })?;
            let file = path.display().to_string();
            if self.json {
                let r3 = |v: f64| (v * 1000.0).round() / 1000.0;
                println!(
                    "{}",
                    serde_json::json!({
                        "file": file,
                        "line": out.line.as_ref().map(seg_json),
                        "angle_deg": out.angle_deg.map(|a| (a * 100.0).round() / 100.0),
                        "offset": out.offset.map(r3),
                        "state": out.state.name(),
                        "segments": out.segments,
                        "branch": out.branch.name(),
                        "status": out.status,
                    })
                );
            } else {
                match (out.line, out.angle_deg, out.offset) {
                    (Some(l), Some(a), Some(o)) => println!(
                        "{file}: line ({:.1}, {:.1})-({:.1}, {:.1}), angle {a:.2}°, offset {o:+.3}, {} ({} segments)",
                        l.x1, l.y1, l.x2, l.y2, out.state.name(), out.segments
                    ),
                    _ => println!(
                        "{file}: no line ({}), {}",
                        out.status.as_deref().unwrap_or("-"),
                        out.state.name()
                    ),
                }
            }
            if let Some(d) = &self.draw {
                let name = path.file_stem().and_then(|s| s.to_str()).unwrap_or("frame");
                draw(&frame, &out, &d.join(format!("{name}_mav.png")))?;
            }
        }
        Ok(())
    }
}

/// Which rig experiments.
#[derive(Clone, Copy, ValueEnum, PartialEq)]
pub enum ExperimentArg {
    /// Experiment 1: an orange line on the ground.
    Ground,
    /// Experiment 2: a blue line hanging above a blue background.
    Hanging,
    /// Both.
    Both,
    /// Neither (only PLDU with `--pld`).
    None,
}

#[derive(Args)]
pub struct EvalArgs {
    /// Which experiments to run on the rig.
    #[arg(long, value_enum, default_value = "both")]
    experiment: ExperimentArg,
    /// Sequences an experiment (20 frames each; 27 and 12 match the paper's 540 and 238
    /// frames). Default: 27 for the ground, 12 for the hanging line.
    #[arg(long)]
    sequences: Option<usize>,
    /// The rig's seed (2026 is the report seed; thresholds were set on seed 1).
    #[arg(long, default_value_t = 2026)]
    seed: u64,
    /// The rig's auto-exposure swing: each frame's exposure gain within 1 ± this (0.1 is
    /// ±10%; 0, the default, keeps every frame at one exposure).
    #[arg(long, default_value_t = 0.0)]
    exposure: f64,
    /// The PLDU folder (images/N.jpg and masks/N.png), e.g.
    /// ../shared/data/powerline_pld_uav/PLDU.
    #[arg(long)]
    pld: Option<PathBuf>,
    /// At most this many PLDU images of each half.
    #[arg(long)]
    pld_limit: Option<usize>,
    /// Print JSON instead of the tables.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    backend: BackendArg,
}

fn tally_json(t: &Tally) -> serde_json::Value {
    let f = |v: f64| {
        if v.is_finite() {
            serde_json::json!((v * 100.0).round() / 100.0)
        } else {
            serde_json::Value::Null
        }
    };
    serde_json::json!({
        "frames": t.frames, "detected": t.detected, "direction": t.direction,
        "detected_pct": f(t.detected_pct()), "direction_pct": f(t.direction_pct()),
        "median_angle_deg": f(t.median_angle()), "median_place_px": f(t.median_offset()),
        "false_lines": t.false_lines, "frames_without_line": t.empty_frames,
    })
}

fn pldu_json(t: &PlduTally) -> serde_json::Value {
    serde_json::json!({
        "images": t.images, "followed_on_line": t.followed_on_line, "no_line": t.no_line,
        "true_lines": t.true_lines, "recovered": t.recovered,
        "followed_pct": (t.followed_pct() * 10.0).round() / 10.0,
        "recovered_pct": (t.recovered_pct() * 10.0).round() / 10.0,
    })
}

impl EvalArgs {
    pub fn run(self) -> Result<()> {
        let ctx = context(&self.backend)?;
        let rig = RigParams {
            exposure: self.exposure,
            ..RigParams::default()
        };
        let exps: Vec<Experiment> = match self.experiment {
            ExperimentArg::Ground => vec![Experiment::Ground],
            ExperimentArg::Hanging => vec![Experiment::Hanging],
            ExperimentArg::Both => vec![Experiment::Ground, Experiment::Hanging],
            ExperimentArg::None => vec![],
        };
        if exps.is_empty() && self.pld.is_none() {
            return Err(Error::invalid(
                "experiment",
                "`none` needs --pld".to_string(),
            ));
        }
        let mut runs: Vec<ExperimentRun> = Vec::new();
        for exp in exps {
            let n = self.sequences.unwrap_or(match exp {
                Experiment::Ground => 27,
                Experiment::Hanging => 12,
            });
            if n == 0 {
                return Err(Error::invalid(
                    "sequences",
                    "must be at least 1".to_string(),
                ));
            }
            let bar = progress((n * rig.frames) as u64, "frames");
            let r = run_experiment(&ctx, exp, self.seed, n, &rig, &|k| {
                bar.set_position(k as u64)
            })?;
            bar.finish_and_clear();
            runs.push(r);
        }
        let pld: Option<PlduRun> = match &self.pld {
            Some(dir) => {
                let total = pldu_files(dir, self.pld_limit)?.len();
                let bar = progress(total as u64, "images");
                let r = run_pldu(&ctx, dir, self.pld_limit, &|k| bar.set_position(k as u64))?;
                bar.finish_and_clear();
                Some(r)
            }
            None => None,
        };
        if self.json {
            let exps: Vec<serde_json::Value> = runs
                .iter()
                .map(|r| {
                    let rows: serde_json::Map<String, serde_json::Value> = RIG_ROWS
                        .iter()
                        .zip(&r.rows)
                        .map(|(n, t)| (n.to_string(), tally_json(t)))
                        .collect();
                    serde_json::json!({"experiment": r.experiment.name(), "seed": r.seed,
                        "sequences": r.sequences, "rows": rows})
                })
                .collect();
            let pld = pld.as_ref().map(|r| {
                serde_json::json!({
                    "design": {"edge": pldu_json(&r.edge[0]), "baseline": pldu_json(&r.baseline[0])},
                    "report": {"edge": pldu_json(&r.edge[1]), "baseline": pldu_json(&r.baseline[1])},
                })
            });
            println!("{}", serde_json::json!({"experiments": exps, "pldu": pld}));
        } else {
            for r in &runs {
                println!("{}", experiment_text(r));
            }
            if let Some(r) = &pld {
                print!("{}", pldu_text(r));
            }
        }
        Ok(())
    }
}
