//! `vv lanes detect` and `vv lanes eval`: the IVVI lanes pipeline on frames, and on
//! TuSimple-format folders beside the baseline.

use crate::args::{context, progress, BackendArg, CameraFlags};
use clap::{Args, Subcommand};
use std::path::PathBuf;
use vehicle_vision::pipelines::lanes::eval;
use vehicle_vision::pipelines::lanes::{
    auto_calibrate, default_focal, Indicator, LaneDetector, LaneParams, LaneTracker, Lanes,
    TrackParams, TrackUpdate,
};
use vehicle_vision::{Error, Image, Result};

/// The lanes subcommands.
#[derive(Subcommand)]
pub enum LanesCmd {
    /// Lane lines in frames (bird's-eye marks, Hough): the camera from `--camera` or the
    /// flags of `vv birdseye`, or auto-calibrated on the frames given.
    Detect(DetectArgs),
    /// Evaluate on TuSimple-format folders (label_data.json, or LaneNet's
    /// gt_instance_image/): TuSimple accuracy, false and missed lanes over the near rows and
    /// all rows, for the design and report halves, beside the Canny + Hough baseline. The
    /// camera of each folder is auto-calibrated on its design half.
    Eval(crate::lanes_eval::EvalArgs),
}

impl LanesCmd {
    pub fn run(self) -> Result<()> {
        match self {
            LanesCmd::Detect(a) => a.run(),
            LanesCmd::Eval(a) => a.run(),
        }
    }
}

#[derive(Args)]
pub struct DetectArgs {
    /// Input frames (colour converted as cv2 BGR2GRAY), all of one size.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    #[command(flatten)]
    camera: CameraFlags,
    /// Estimate the camera from the first 200 frames given (straight road) instead of the
    /// flags.
    #[arg(long)]
    auto_calibrate: bool,
    /// Focal length for --auto-calibrate, px (default: a 60° horizontal field of view).
    #[arg(long = "focal")]
    focal: Option<f64>,
    /// The turn indicator during the frames (the departure warning ignores a broken line
    /// on the side it shows).
    #[arg(long, value_enum, default_value_t = Indicator::Off)]
    indicator: Indicator,
    /// Frames a second of the sequence (the frames, in the order given, are one stream for
    /// the lane tracker and the departure warning).
    #[arg(long, default_value_t = 20.0)]
    fps: f64,
    /// Print one JSON object a frame.
    #[arg(long)]
    json: bool,
    /// Write an overlay a frame into this folder, NNNNN_NAME.png by its place in the
    /// stream (ego lane red, other lines magenta).
    #[arg(long)]
    draw: Option<PathBuf>,
    #[command(flatten)]
    backend: BackendArg,
}

/// Frames `vv lanes detect --auto-calibrate` calibrates on: the first of the stream.
const CALIBRATION_FRAMES: usize = 200;

impl DetectArgs {
    pub fn run(self) -> Result<()> {
        let ctx = context(&self.backend)?;
        // Frames are decoded one at a time in the loop below, so memory stays flat however
        // many are given; only --auto-calibrate holds its first CALIBRATION_FRAMES.
        let open = |p: &PathBuf| -> Result<(Image<[u8; 3]>, Image<u8>)> {
            let rgb = Image::<[u8; 3]>::open_rgb(p)?;
            let gray = vehicle_vision::cpu::color::to_gray(&rgb)?;
            Ok((rgb, gray))
        };
        let (w, h) = open(&self.inputs[0])?.1.dimensions();
        let params = LaneParams::default();
        let camera = if self.auto_calibrate {
            let frames = self
                .inputs
                .iter()
                .take(CALIBRATION_FRAMES)
                .map(|p| Ok(open(p)?.1))
                .collect::<Result<Vec<_>>>()?;
            let refs: Vec<&Image<u8>> = frames.iter().collect();
            let fx = self.focal.unwrap_or_else(|| default_focal(w));
            let c = auto_calibrate(&ctx, &refs, fx, &params)?;
            eprintln!(
                "calibrated: pitch {:.2}°, yaw {:.2}°, height {:.2} m (focal {fx:.1} px)",
                c.pose.pitch.to_degrees(),
                c.pose.yaw.to_degrees(),
                c.pose.height
            );
            c
        } else {
            self.camera.camera(w, h)?
        };
        let det = LaneDetector::new(&ctx, &camera, params)?;
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(Error::invalid("--fps", format!("{} must be > 0", self.fps)));
        }
        let mut tracker = LaneTracker::new(TrackParams::default(), params)?;
        if let Some(d) = &self.draw {
            std::fs::create_dir_all(d).map_err(|e| Error::Io(format!("{}: {e}", d.display())))?;
        }
        let bar = progress(self.inputs.len() as u64, "frames");
        for (k, path) in self.inputs.iter().enumerate() {
            bar.inc(1);
            let (rgb, gray) = &open(path)?;
            if gray.dimensions() != (w, h) {
                return Err(Error::invalid(
                    "inputs",
                    format!(
                        "{} is {}x{}, the first frame {w}x{h}: one stream, one size",
                        path.display(),
                        gray.width(),
                        gray.height()
                    ),
                ));
            }
            // Each frame at its own vanishing point's pitch, as the evaluation runs.
            let (lanes, cam) = det.detect_repitched(gray, eval::REPITCH_DEG)?;
            let track = tracker.update(&lanes, 1.0 / self.fps, self.indicator)?;
            let line = if self.json {
                lanes_json(path, &lanes, &track, h).to_string()
            } else {
                format!(
                    "{}: {}, {} lines, ego lane {}, road {}{}",
                    path.display(),
                    status(&lanes),
                    lanes.lines.len(),
                    match (lanes.width_m, lanes.offset_m) {
                        (Some(wm), Some(o)) => format!("{wm:.2} m wide, offset {o:+.2} m"),
                        _ => "not found".into(),
                    },
                    track.road_type.name(),
                    track.departure.map_or(String::new(), |d| format!(
                        ", DEPARTURE {} (TLC {:.2} s)",
                        d.side.name(),
                        d.tlc_s
                    ))
                )
            };
            bar.suspend(|| println!("{line}"));
            if let Some(d) = &self.draw {
                let name = path
                    .file_stem()
                    .map(|s| s.to_string_lossy().to_string())
                    .unwrap_or_default();
                let mut out = rgb.clone();
                draw_lanes(&mut out, &lanes, &cam);
                // Numbered: frames of TuSimple clips all share a name (20.jpg).
                out.save(d.join(format!("{k:05}_{name}.png")))?;
            }
        }
        bar.finish_and_clear();
        Ok(())
    }
}

/// A frame's status: `ok`, `no ego lane` (lines, but no pair around the camera at a lane's
/// width) or `no lane marks`.
fn status(lanes: &Lanes) -> &'static str {
    match (lanes.lines.is_empty(), lanes.ego.is_some()) {
        (true, _) => "no lane marks",
        (false, false) => "no ego lane",
        (false, true) => "ok",
    }
}

/// A frame's JSON object: the fields (`lines`, `lane`, `departure`, `road_type`,
/// `vanishing_point`, `pitch_deg`) plus the frame's own road type and the tracked lane.
fn lanes_json(
    path: &std::path::Path,
    lanes: &Lanes,
    track: &TrackUpdate,
    h: u32,
) -> serde_json::Value {
    let lines: Vec<serde_json::Value> = lanes
        .lines
        .iter()
        .enumerate()
        .map(|(i, l)| {
            let side = match lanes.ego {
                Some((a, _)) if a == i => "left",
                Some((_, b)) if b == i => "right",
                _ => "other",
            };
            let pts: Vec<[f64; 2]> = [h as f64 - 1.0, h as f64 * 0.6]
                .iter()
                .filter_map(|&v| l.x_at(v).map(|x| [x, v]))
                .collect();
            serde_json::json!({
                "points": pts, "side": side, "votes": l.votes, "type": l.kind.name(),
                "ground_near_m": [l.near.x, l.near.y], "ground_far_m": [l.far.x, l.far.y],
            })
        })
        .collect();
    let ego = |k: usize| lanes.ego.map(|e| if k == 0 { e.0 } else { e.1 });
    serde_json::json!({
        "file": path.display().to_string(),
        "status": status(lanes),
        "lines": lines,
        "lane": {"left": ego(0), "right": ego(1), "width_m": lanes.width_m, "offset_m": lanes.offset_m},
        "tracked": track.lane.map(|t| serde_json::json!({
            "offset_m": t.offset_m, "rate_m_s": t.rate_m_s, "width_m": t.width_m,
            "left": t.left.map(|k| k.name()), "right": t.right.map(|k| k.name()),
            "measured": t.measured,
        })),
        "departure": track.departure.map(|d| serde_json::json!({
            "side": d.side.name(), "tlc_s": d.tlc_s, "margin_m": d.margin_m,
            "line": d.line.map(|k| k.name()),
        })),
        "lane_change": track.lane_change.map(|s| s.name()),
        "road_type": track.road_type.name(),
        "road_type_frame": track.frame_road_type.name(),
        "vanishing_point": lanes.vanishing_point.map(|p| [p.x, p.y]),
        "pitch_deg": lanes.pitch_deg,
    })
}

/// Draws the lines from the bottom of the frame to their far ground point.
pub fn draw_lanes(
    out: &mut Image<[u8; 3]>,
    lanes: &Lanes,
    camera: &vehicle_vision::camera::Camera,
) {
    let h = out.height() as f64;
    for (i, l) in lanes.lines.iter().enumerate() {
        let ego = lanes.ego.is_some_and(|(a, b)| a == i || b == i);
        let colour = if ego { [255, 0, 0] } else { [255, 0, 255] };
        let top = camera.ground_to_pixel(l.far).map_or(h * 0.6, |p| p.y);
        if let (Some(x0), Some(x1)) = (l.x_at(h - 1.0), l.x_at(top)) {
            for dx in -1..=1 {
                out.draw_line(
                    (x0.round() as i64 + dx, h as i64 - 1),
                    (x1.round() as i64 + dx, top.round() as i64),
                    colour,
                );
            }
        }
    }
}
