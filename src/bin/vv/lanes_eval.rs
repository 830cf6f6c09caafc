//! `vv lanes eval`: the lanes pipeline on TuSimple-format folders beside the baseline, or on
//! the rendered-road rig.

use crate::args::{context, progress, BackendArg};
use crate::lanes::draw_lanes;
use clap::Args;
use std::path::PathBuf;
use vehicle_vision::pipelines::lanes::eval::{self, load_set, FrameOutcome};
use vehicle_vision::pipelines::lanes::{LaneParams, Side, TrackParams};
use vehicle_vision::{Error, Image, Result};

#[derive(Args)]
pub struct EvalArgs {
    /// TuSimple-format folders (label_data.json, or image/ + gt_instance_image/).
    #[arg(required_unless_present_any = ["synthetic", "drives"])]
    dirs: Vec<PathBuf>,
    /// Instead, render this many rig scenes (1280x720, true camera) and print the line-type
    /// confusion, the ego-lane offset error and the pitch error.
    #[arg(long)]
    synthetic: Option<usize>,
    /// Instead, render this many rig drives (640x360, 15 frames a second, lane changes with
    /// the indicator on and off, drifts over the road edge) and print the departure
    /// warnings' hits, misses and false alarms, and the tracked road type.
    #[arg(long, conflicts_with = "synthetic")]
    drives: Option<usize>,
    /// Length of each drive, seconds.
    #[arg(long, default_value_t = 60.0)]
    seconds: f64,
    /// Departure warning: the time to line crossing that warns, seconds (default: the
    /// tracker's).
    #[arg(long)]
    warn_tlc: Option<f64>,
    /// Departure warning: the largest margin from the car's side to the line that warns,
    /// metres (default: the tracker's).
    #[arg(long)]
    warn_margin: Option<f64>,
    /// Lane tracker: the alpha-beta filter's gains (default: the tracker's).
    #[arg(long, num_args = 2, value_names = ["ALPHA", "BETA"])]
    gains: Option<Vec<f64>>,
    /// Lane tracker: where the offset is taken, metres ahead (default: the tracker's).
    #[arg(long)]
    track_ahead: Option<f64>,
    /// Seed of the rig.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Focal length of every folder's camera, px (default: a 60° horizontal field of view).
    #[arg(long = "focal")]
    focal: Option<f64>,
    /// Print the tables as JSON.
    #[arg(long)]
    json: bool,
    /// Write an overlay a frame here: labelled points green, the detector's lines (ego red,
    /// others magenta), the baseline's blue.
    #[arg(long)]
    draw: Option<PathBuf>,
    /// List every frame's scores.
    #[arg(long)]
    failures: bool,
    /// Fewest mark pixels on a line (default: the detector's).
    #[arg(long)]
    min_votes: Option<u32>,
    /// Least Sobel response of a mark's border (default: the detector's).
    #[arg(long)]
    mark_threshold: Option<i32>,
    /// Largest angle of a line from the driving direction, degrees (default: the detector's).
    #[arg(long)]
    max_angle: Option<f64>,
    /// Lane-grid tolerance, metres (0: off; default: the detector's).
    #[arg(long)]
    grid: Option<f64>,
    /// Line types: the duty from which a line is solid (default: the detector's).
    #[arg(long)]
    solid_duty: Option<f64>,
    /// Line types: the spectrum peak's least share for a broken line (default: the
    /// detector's).
    #[arg(long)]
    peak_share: Option<f64>,
    #[command(flatten)]
    backend: BackendArg,
}

impl EvalArgs {
    fn params(&self) -> LaneParams {
        let d = LaneParams::default();
        LaneParams {
            min_votes: self.min_votes.unwrap_or(d.min_votes),
            mark_threshold: self.mark_threshold.unwrap_or(d.mark_threshold),
            max_angle_deg: self.max_angle.unwrap_or(d.max_angle_deg),
            grid_m: self.grid.unwrap_or(d.grid_m),
            solid_duty: self.solid_duty.unwrap_or(d.solid_duty),
            peak_share: self.peak_share.unwrap_or(d.peak_share),
            ..d
        }
    }

    pub fn run(self) -> Result<()> {
        let ctx = context(&self.backend)?;
        if let Some(n) = self.synthetic {
            return self.run_rig(&ctx, n);
        }
        if let Some(n) = self.drives {
            return self.run_drives(&ctx, n);
        }
        let sets = self
            .dirs
            .iter()
            .map(|d| load_set(d))
            .collect::<Result<Vec<_>>>()?;
        if let Some(d) = &self.draw {
            std::fs::create_dir_all(d).map_err(|e| Error::Io(format!("{}: {e}", d.display())))?;
        }
        let total: usize = sets.iter().map(|s| s.frames.len()).sum();
        let bar = progress(total as u64, "frames");
        let mut reports = Vec::new();
        for set in &sets {
            let draw = self.draw.clone();
            let failures = self.failures;
            let r = eval::evaluate(&ctx, set, &self.params(), self.focal, |o| {
                bar.inc(1);
                if failures {
                    bar.suspend(|| outcome_line(o));
                }
                if let Some(d) = &draw {
                    save_overlay(o, d)?;
                }
                Ok(())
            })?;
            reports.push(r);
        }
        bar.finish_and_clear();
        if self.json {
            let v: Vec<serde_json::Value> = reports.iter().map(report_json).collect();
            println!("{}", serde_json::Value::Array(v));
            return Ok(());
        }
        print!("{}", eval::table(&reports));
        for r in &reports {
            println!(
                "{}: camera pitch {:.2}°, yaw {:.2}°, height {:.2} m, focal {:.1} px (auto-calibrated on the design half); the first near row lies {} ahead ({})",
                r.name,
                r.camera.pose.pitch.to_degrees(),
                r.camera.pose.yaw.to_degrees(),
                r.camera.pose.height,
                r.camera.intrinsics.fx,
                r.near_row_m.map_or("beyond the horizon".into(), |m| format!("{m:.1} m")),
                ctx.adapter_info()
            );
        }
        Ok(())
    }
}

impl EvalArgs {
    fn run_drives(&self, ctx: &vehicle_vision::Context, n: usize) -> Result<()> {
        if let Some(d) = &self.draw {
            std::fs::create_dir_all(d).map_err(|e| Error::Io(format!("{}: {e}", d.display())))?;
        }
        let d = TrackParams::default();
        let track = TrackParams {
            warn_tlc_s: self.warn_tlc.unwrap_or(d.warn_tlc_s),
            max_margin_m: self.warn_margin.unwrap_or(d.max_margin_m),
            alpha: self.gains.as_ref().map_or(d.alpha, |g| g[0]),
            beta: self.gains.as_ref().map_or(d.beta, |g| g[1]),
            ahead_m: self.track_ahead.unwrap_or(d.ahead_m),
            ..d
        };
        let params = self.params();
        let bar = progress(n as u64, "drives");
        let mut err: Option<Error> = None;
        let r = eval::evaluate_drives(ctx, n, self.seconds, self.seed, &params, &track, |f| {
            if f.frame + 1 == f.drive.frames {
                bar.inc(1);
            }
            // The first drive's frames, one a second and every warned one, drawn.
            if let (Some(dir), 0, None) = (&self.draw, f.index, &err) {
                if let Err(e) = draw_drive_frame(f, dir) {
                    err = Some(e);
                }
            }
        })?;
        bar.finish_and_clear();
        if let Some(e) = err {
            return Err(e);
        }
        if self.json {
            println!(
                "{}",
                serde_json::json!({
                    "drives": r.drives, "frames": r.frames, "due": r.due, "in_time": r.in_time,
                    "late": r.late, "lead_median_s": eval::RigReport::median(&r.lead_s),
                    "intended": r.intended, "intended_warned": r.intended_warned,
                    "false_alarms": r.false_alarms, "false_per_1000": r.false_per_1000(),
                    "offset_error_median_m": eval::RigReport::median(&r.offset_errors),
                    "roads": r.roads,
                })
            );
        } else {
            print!("{}", r.text());
            println!(
                "rig drives seed {}, {} s each, warn at TLC <= {} s within {} m of the line and {} m off the lane's centre, car half-width {} m, on {}",
                self.seed,
                self.seconds,
                track.warn_tlc_s,
                track.max_margin_m,
                track.centre_band_m,
                track.vehicle_half_width_m,
                ctx.adapter_info()
            );
        }
        Ok(())
    }

    fn run_rig(&self, ctx: &vehicle_vision::Context, n: usize) -> Result<()> {
        if let Some(d) = &self.draw {
            std::fs::create_dir_all(d).map_err(|e| Error::Io(format!("{}: {e}", d.display())))?;
        }
        let bar = progress(n as u64, "scenes");
        let mut k = 0;
        let mut err = None;
        let r = eval::evaluate_rig(ctx, n, self.seed, &self.params(), |scene, lanes| {
            bar.inc(1);
            if let Some(d) = &self.draw {
                let rgb = Image::from_fn(scene.image.width(), scene.image.height(), |x, y| {
                    let v = scene.image.get(x, y).unwrap();
                    [v, v, v]
                });
                if let Ok(mut out) = rgb {
                    draw_lanes(&mut out, lanes, &scene.camera);
                    if let Err(e) = out.save(d.join(format!("rig_{k:03}.png"))) {
                        err = Some(e);
                    }
                }
            }
            k += 1;
        })?;
        bar.finish_and_clear();
        if let Some(e) = err {
            return Err(e);
        }
        if self.json {
            println!(
                "{}",
                serde_json::json!({
                    "scenes": r.scenes, "lines": r.lines, "matched": r.matched,
                    "false_lines": r.false_lines, "type_accuracy": r.type_accuracy(),
                    "confusion": r.confusion, "confusion_short": r.confusion_short,
                    "offset_error_median_m": eval::RigReport::median(&r.offset_errors),
                    "pitch_error_median_deg": eval::RigReport::median(&r.pitch_errors),
                    "roads": r.roads,
                })
            );
        } else {
            print!("{}", r.text());
            println!("rig seed {}, on {}", self.seed, ctx.adapter_info());
        }
        Ok(())
    }
}

/// A drive's frame, when it is warned or on a whole second, with the lines and a red bar on
/// the warned side.
fn draw_drive_frame(f: &eval::DriveFrame<'_>, dir: &std::path::Path) -> Result<()> {
    let side = f.update.departure.map(|d| d.side);
    if side.is_none() && !f.frame.is_multiple_of(f.drive.fps as usize) {
        return Ok(());
    }
    let g = f.image;
    let mut out = Image::from_fn(g.width(), g.height(), |x, y| {
        let v = g.get(x, y).unwrap_or(0);
        [v, v, v]
    })?;
    draw_lanes(&mut out, f.lanes, f.camera);
    if let Some(side) = side {
        let x0 = if side == Side::Left {
            0
        } else {
            g.width() - 12
        };
        for y in 0..g.height() {
            for x in x0..x0 + 12 {
                out.set(x, y, [255, 0, 0]);
            }
        }
    }
    out.save(dir.join(format!("drive_{:04}.png", f.frame)))
}

fn outcome_line(o: &FrameOutcome<'_>) {
    let f = &o.set.frames[o.index];
    println!(
        "{} {}: detector acc {:.2} false {:.2} missed {:.2} ({} lines) | baseline acc {:.2} false {:.2} missed {:.2}",
        if o.set.is_report(o.index) { "report" } else { "design" },
        f.image.display(),
        o.scores[0].accuracy,
        o.scores[0].false_rate,
        o.scores[0].miss_rate,
        o.lanes.lines.len(),
        o.scores[1].accuracy,
        o.scores[1].false_rate,
        o.scores[1].miss_rate,
    );
}

fn save_overlay(o: &FrameOutcome<'_>, dir: &std::path::Path) -> Result<()> {
    let f = &o.set.frames[o.index];
    let mut out = o.rgb.clone();
    let dot = |out: &mut Image<[u8; 3]>, x: i32, y: u32, c: [u8; 3]| {
        for dy in -1i32..=1 {
            for dx in -1i32..=1 {
                let (px, py) = (x + dx, y as i32 + dy);
                if px >= 0 && py >= 0 {
                    out.set(px as u32, py as u32, c);
                }
            }
        }
    };
    for (m, colour) in [(1, [60, 120, 255]), (0, [255, 0, 255])] {
        for (li, lane) in o.rows[m].iter().enumerate() {
            let ego = m == 0 && o.lanes.ego.is_some_and(|(a, b)| a == li || b == li);
            for (&x, &y) in lane.iter().zip(&f.rows) {
                if x >= 0 {
                    dot(&mut out, x, y, if ego { [255, 0, 0] } else { colour });
                }
            }
        }
    }
    for lane in &f.lanes {
        for (&x, &y) in lane.iter().zip(&f.rows) {
            if x >= 0 {
                out.set(x as u32, y, [0, 255, 0]);
            }
        }
    }
    out.save(dir.join(format!("{}_{:03}.png", o.set.name, o.index)))
}

fn report_json(r: &eval::SetReport) -> serde_json::Value {
    let mut v = serde_json::json!({
        "set": r.name,
        "camera": {"pitch_deg": r.camera.pose.pitch.to_degrees(), "yaw_deg": r.camera.pose.yaw.to_degrees(),
                   "height_m": r.camera.pose.height, "focal_px": r.camera.intrinsics.fx},
        "near_row_m": r.near_row_m,
    });
    for (h, half) in ["design", "report"].iter().enumerate() {
        for (m, method) in ["detector", "baseline"].iter().enumerate() {
            for (k, rows) in ["near", "all"].iter().enumerate() {
                let t = &r.tallies[h][m][k];
                let (a, f, x) = t.means();
                v[half][method][rows] = serde_json::json!({
                    "frames": t.frames, "lanes": t.lanes,
                    "accuracy": a, "false_lanes": f, "missed_lanes": x,
                });
            }
        }
    }
    v
}
