//! `vv pisala eval`: the paper's evaluation on the synthetic rig (Tables 1-2, the
//! calibration sweep and its heat maps), beside the baseline.

use crate::args::{context, progress, BackendArg};
use clap::{Args, ValueEnum};
use std::path::PathBuf;
use std::time::Instant;
use vehicle_vision::pipelines::pisala::{self, eval, rig};
use vehicle_vision::{write_atomic, Error, Result};

#[derive(Clone, Copy, PartialEq, ValueEnum)]
pub enum GeometryArg {
    Low,
    High,
    Both,
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
pub enum BoardArg {
    White,
    Grey,
    Both,
}

#[derive(Args)]
pub struct EvalArgs {
    /// nominal, cell, clutter, colours, wear or all.
    #[arg(long, default_value = "all")]
    suite: String,
    /// white, grey or both (the colours suite runs on grey and dark floors).
    #[arg(long, value_enum, default_value = "both")]
    board: BoardArg,
    /// The rig: low (0.30 m up, f 180 px, 25 mm line), high (0.60 m up, f 188.717 px,
    /// 30 mm line) or both. The sweep runs on the first.
    #[arg(long, value_enum, default_value = "both")]
    geometry: GeometryArg,
    /// Also run the calibration sweep (yaw error x pitch) on the grey board.
    #[arg(long)]
    sweep: bool,
    /// Write tables.csv (and sweep.csv and the heat maps robustness.png, accuracy.png,
    /// accuracy_strict.png, robustness_baseline.png) here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the tables as JSON (`{suite: {board: {subset: {detector, baseline, oracle,
    /// paper}}}}`, plus `sweep`).
    #[arg(long)]
    json: bool,
    /// Seed of the rig.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// List every experiment that is not a TP, of the detector and of the baseline, with
    /// its pose (and write the detector's failed frames and overlays to --out).
    #[arg(long)]
    failures: bool,
    #[command(flatten)]
    backend: BackendArg,
}

impl EvalArgs {
    pub fn run(self) -> Result<()> {
        let EvalArgs {
            suite,
            board,
            geometry,
            sweep,
            out,
            json,
            seed,
            failures,
            backend,
        } = self;

        let ctx = context(&backend)?;
        let suites: Vec<rig::Suite> = if suite == "all" {
            rig::Suite::ALL.to_vec()
        } else {
            vec![rig::Suite::from_name(&suite).ok_or_else(|| {
                Error::invalid(
                    "suite",
                    format!("`{suite}`: one of nominal, cell, clutter, colours, wear, all"),
                )
            })?]
        };
        let geometries: Vec<rig::Geometry> = match geometry {
            GeometryArg::Low => vec![rig::Geometry::LOW],
            GeometryArg::High => vec![rig::Geometry::HIGH],
            GeometryArg::Both => rig::Geometry::ALL.to_vec(),
        };
        let mut jobs = Vec::new();
        for g in &geometries {
            for s in &suites {
                for b in s.boards() {
                    let keep = match board {
                        BoardArg::Both => true,
                        BoardArg::White => b == rig::Board::White,
                        // The colours suite's boards are grey and dark: both count as "grey".
                        BoardArg::Grey => b != rig::Board::White,
                    };
                    if keep {
                        jobs.push((*g, *s, b));
                    }
                }
            }
        }
        let total = jobs.len() as u64 * 165 + if sweep { 25 * 165 } else { 0 };
        let bar = progress(total, "frames");
        let t = Instant::now();
        let mut runs = Vec::new();
        for (g, s, b) in jobs {
            let r = rig::Rig::with_geometry(s, b, seed, g);
            runs.push(eval::run_rig(&ctx, &r, &|n| bar.inc(n))?);
        }
        let sw = if sweep {
            Some(eval::sweep_on(&ctx, &geometries[0], seed, &|n| bar.inc(n))?)
        } else {
            None
        };
        bar.finish_and_clear();
        let dt = t.elapsed();
        if failures {
            eprint!("{}", eval::failures_text(&runs));
            if let Some(dir) = &out {
                std::fs::create_dir_all(dir).map_err(|e| Error::Io(e.to_string()))?;
                for r in &runs {
                    let rg = rig::Rig::with_geometry(r.suite, r.board, seed, r.geometry);
                    for ((e, d), o) in r.experiments.iter().zip(&r.detections).zip(&r.outcomes) {
                        if matches!(o, eval::Outcome::Found { tp: true, .. }) {
                            continue;
                        }
                        let f = rg.frame(e);
                        let stem = format!(
                            "fail_{}_{}_{}_{:03}",
                            r.geometry.name,
                            r.suite.name(),
                            r.board.name(),
                            e.index
                        );
                        f.image.save(dir.join(format!("{stem}.png")))?;
                        pisala::draw(&f.image, d)?.save(dir.join(format!("{stem}_overlay.png")))?;
                    }
                }
            }
        }
        if let Some(dir) = &out {
            std::fs::create_dir_all(dir)
                .map_err(|e| Error::Io(format!("{}: {e}", dir.display())))?;
            // Atomic: an interrupted run leaves the previous tables or the new ones.
            let write = |name: &str, text: String| write_atomic(dir.join(name), text.as_bytes());
            write("tables.csv", eval::tables_csv(&runs))?;
            if let Some(s) = &sw {
                write("sweep.csv", eval::sweep_csv(s))?;
                let g = geometries[0].name;
                eval::heat_map(
                    &dir.join("robustness.png"),
                    &format!("Robustness: % TP, grey board ({g} rig)"),
                    s,
                    &s.tp,
                )?;
                eval::heat_map(
                    &dir.join("accuracy.png"),
                    &format!("Accuracy: % high of TPs, paper's class ({g} rig)"),
                    s,
                    &s.high,
                )?;
                eval::heat_map(
                    &dir.join("accuracy_strict.png"),
                    &format!("Accuracy: % strict high of TPs ({g} rig)"),
                    s,
                    &s.strict_high,
                )?;
                eval::heat_map(
                    &dir.join("robustness_baseline.png"),
                    &format!("Baseline robustness: % TP ({g} rig)"),
                    s,
                    &s.baseline_tp,
                )?;
            }
        }
        if json {
            let mut v = eval::tables_json(&runs);
            if let Some(s) = &sw {
                v["sweep"] = serde_json::to_value(s).expect("plain numbers");
            }
            println!("{v}");
        } else {
            print!("{}", eval::tables_text(&runs));
            if let Some(s) = &sw {
                print!("{}", eval::sweep_text(s));
            }
        }
        eprintln!(
            "{total} frames in {:.1} s ({:.0} frames/s, rendering included) on {}",
            dt.as_secs_f64(),
            total as f64 / dt.as_secs_f64(),
            ctx.adapter_info()
        );
        Ok(())
    }
}
