//! `vv corners`, `vv flow`, `vv fundamental`, `vv rectify`: the motion-stereo families
//! (Shi-Tomasi corners, pyramidal Lucas-Kanade) and the two-view geometry on top of them.

use crate::args::{context, BackendArg};
use clap::Args;
use std::path::PathBuf;
use vehicle_vision::corners::{good_features, CornerParams, Measure, SelectParams};
use vehicle_vision::epipolar::{ransac, rectify_uncalibrated, vertical_disparities, RansacParams};
use vehicle_vision::flow::{matches, track, FlowParams, Matches};
use vehicle_vision::remap::{perspective_map, remap, Interp, RemapBorder};
use vehicle_vision::{Error, Image, Result};

/// goodFeaturesToTrack's parameters (OpenCV's defaults).
#[derive(Args, Clone)]
pub struct CornerFlags {
    /// At most this many corners (0: no limit).
    #[arg(long = "max", default_value_t = 500)]
    max_corners: usize,
    /// Keep responses above this fraction of the strongest.
    #[arg(long, default_value_t = 0.01)]
    quality: f64,
    /// Corners at least this far apart, px.
    #[arg(long, default_value_t = 10.0)]
    min_distance: f64,
    /// Side of the summing window, px (1 to 7).
    #[arg(long, default_value_t = 3)]
    block: u32,
    /// Harris with this k instead of the minimum eigenvalue (OpenCV's usual k is 0.04).
    #[arg(long)]
    harris: Option<f64>,
}

impl CornerFlags {
    fn params(&self) -> Result<(CornerParams, SelectParams)> {
        let measure = match self.harris {
            Some(k) => Measure::harris(k)?,
            None => Measure::MinEigen,
        };
        Ok((
            CornerParams {
                block: self.block,
                measure,
            },
            SelectParams {
                max_corners: self.max_corners,
                quality: self.quality,
                min_distance: self.min_distance,
            },
        ))
    }
}

/// calcOpticalFlowPyrLK's parameters (OpenCV's defaults).
#[derive(Args, Clone)]
pub struct FlowFlags {
    /// Window side, px.
    #[arg(long, default_value_t = 21)]
    win: u32,
    /// The coarsest pyramid level (fewer on small frames).
    #[arg(long, default_value_t = 3)]
    levels: u32,
    /// Iterations a level at most.
    #[arg(long, default_value_t = 30)]
    iters: u32,
    /// Stop a level when the step is at most this long, px.
    #[arg(long, default_value_t = 0.01)]
    eps: f64,
}

impl FlowFlags {
    fn params(&self) -> FlowParams {
        FlowParams {
            win: self.win,
            max_level: self.levels,
            iters: self.iters,
            eps: self.eps,
            ..FlowParams::default()
        }
    }
}

#[derive(Args)]
pub struct CornersArgs {
    /// Input image (colour is converted to luma).
    input: PathBuf,
    #[command(flatten)]
    corners: CornerFlags,
    /// Print the corners as JSON, strongest first: [{"x", "y", "score"}].
    #[arg(long)]
    json: bool,
    /// Draw the corners (red crosses) over the image.
    #[arg(long)]
    draw: Option<PathBuf>,
    #[command(flatten)]
    backend: BackendArg,
}

fn cross(img: &mut Image<[u8; 3]>, x: f64, y: f64, c: [u8; 3]) {
    let (x, y) = (x.round() as i64, y.round() as i64);
    img.draw_line((x - 3, y), (x + 3, y), c);
    img.draw_line((x, y - 3), (x, y + 3), c);
}

impl CornersArgs {
    pub fn run(self) -> Result<()> {
        let ctx = context(&self.backend)?;
        let img = Image::<u8>::open(&self.input)?;
        let (p, sel) = self.corners.params()?;
        let found = good_features(&ctx, &img, &p, &sel)?;
        if self.json {
            let v: Vec<serde_json::Value> = found
                .iter()
                .map(|c| serde_json::json!({"x": c.x, "y": c.y, "score": c.score}))
                .collect();
            println!("{}", serde_json::Value::Array(v));
        } else {
            for c in &found {
                println!("({}, {})  score {}", c.x, c.y, c.score);
            }
        }
        if let Some(out) = &self.draw {
            let mut rgb = Image::<[u8; 3]>::open_rgb(&self.input)?;
            for c in &found {
                cross(&mut rgb, c.x as f64, c.y as f64, [255, 0, 0]);
            }
            rgb.save(out)?;
        }
        eprintln!("{} corners", found.len());
        Ok(())
    }
}

#[derive(Args)]
pub struct FlowArgs {
    /// First frame.
    a: PathBuf,
    /// Second frame (same size).
    b: PathBuf,
    /// Points to track: a JSON list of {"x", "y"} (as `vv corners --json` prints); without
    /// it, the corners of the first frame.
    #[arg(long)]
    points: Option<PathBuf>,
    #[command(flatten)]
    corners: CornerFlags,
    #[command(flatten)]
    flow: FlowFlags,
    /// Print one entry per point, in input order: [{"x", "y", "x2", "y2", "status", "error"}].
    #[arg(long)]
    json: bool,
    /// Draw the tracks over the first frame (green lines; lost points red).
    #[arg(long)]
    draw: Option<PathBuf>,
    #[command(flatten)]
    backend: BackendArg,
}

/// Reads a JSON list of {"x", "y"} points.
fn read_points(path: &PathBuf) -> Result<Vec<[f32; 2]>> {
    let text =
        std::fs::read_to_string(path).map_err(|e| Error::Io(format!("{}: {e}", path.display())))?;
    let bad = |why: String| Error::invalid("points", format!("{}: {why}", path.display()));
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
    let list = v.as_array().ok_or_else(|| bad("not a JSON list".into()))?;
    list.iter()
        .enumerate()
        .map(|(i, p)| {
            let c = |k: &str| p.get(k).and_then(|v| v.as_f64());
            match (c("x"), c("y")) {
                (Some(x), Some(y)) if x.is_finite() && y.is_finite() => Ok([x as f32, y as f32]),
                _ => Err(bad(format!("entry {i} has no finite \"x\" and \"y\""))),
            }
        })
        .collect()
}

impl FlowArgs {
    pub fn run(self) -> Result<()> {
        let ctx = context(&self.backend)?;
        let (a, b) = (Image::<u8>::open(&self.a)?, Image::<u8>::open(&self.b)?);
        let pts = match &self.points {
            Some(p) => read_points(p)?,
            None => {
                let (p, sel) = self.corners.params()?;
                let c = good_features(&ctx, &a, &p, &sel)?;
                c.iter().map(|c| [c.x as f32, c.y as f32]).collect()
            }
        };
        let p = self.flow.params();
        let out = track(&ctx, &a, &b, &pts, &p)?;
        if out.levels_used < p.max_level {
            eprintln!(
                "note: the frames allow {} pyramid levels below the first, not {}",
                out.levels_used, p.max_level
            );
        }
        if self.json {
            let v: Vec<serde_json::Value> = out
                .tracks
                .iter()
                .map(|t| {
                    serde_json::json!({"x": t.x, "y": t.y, "x2": t.x2, "y2": t.y2,
                        "status": t.status, "error": t.error})
                })
                .collect();
            println!("{}", serde_json::Value::Array(v));
        } else {
            for t in &out.tracks {
                let s = if t.status { "tracked" } else { "lost" };
                println!(
                    "({:.2}, {:.2}) -> ({:.3}, {:.3})  {s}  error {:.2}",
                    t.x, t.y, t.x2, t.y2, t.error
                );
            }
        }
        if let Some(path) = &self.draw {
            let mut rgb = Image::<[u8; 3]>::open_rgb(&self.a)?;
            for t in &out.tracks {
                if t.status {
                    let at = |v: f32| v.round() as i64;
                    rgb.draw_line((at(t.x), at(t.y)), (at(t.x2), at(t.y2)), [0, 255, 0]);
                } else {
                    cross(&mut rgb, t.x as f64, t.y as f64, [255, 0, 0]);
                }
            }
            rgb.save(path)?;
        }
        let n = out.tracks.iter().filter(|t| t.status).count();
        eprintln!("{n} of {} points tracked", out.tracks.len());
        Ok(())
    }
}

/// Corners, flow and the forward-backward check, then RANSAC: shared by both commands.
#[derive(Args)]
pub struct GeometryFlags {
    /// Inlier distance to the epipolar line, px.
    #[arg(long, default_value_t = 3.0)]
    threshold: f64,
    /// RANSAC's confidence.
    #[arg(long, default_value_t = 0.99)]
    confidence: f64,
    /// RANSAC's seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Keep a match when its backward track returns within this, px (0: no check).
    #[arg(long, default_value_t = 0.5)]
    fb_max: f32,
    #[command(flatten)]
    corners: CornerFlags,
    #[command(flatten)]
    flow: FlowFlags,
}

impl GeometryFlags {
    fn run(
        &self,
        ctx: &vehicle_vision::Context,
        a: &Image<u8>,
        b: &Image<u8>,
    ) -> Result<(Matches, vehicle_vision::epipolar::Fundamental)> {
        let (p, sel) = self.corners.params()?;
        let fb = (self.fb_max > 0.0).then_some(self.fb_max);
        let m = matches(ctx, a, b, &p, &sel, &self.flow.params(), fb)?;
        let rp = RansacParams {
            threshold: self.threshold,
            confidence: self.confidence,
            seed: self.seed,
            ..RansacParams::default()
        };
        let f = ransac(&m.a, &m.b, &rp)?;
        Ok((m, f))
    }
}

fn rows(m: &glam::DMat3) -> serde_json::Value {
    let r = |i: usize| [m.col(0)[i], m.col(1)[i], m.col(2)[i]];
    serde_json::json!([r(0), r(1), r(2)])
}

#[derive(Args)]
pub struct FundamentalArgs {
    /// First frame.
    a: PathBuf,
    /// Second frame (same size).
    b: PathBuf,
    #[command(flatten)]
    geometry: GeometryFlags,
    /// Print {"F": [[..3], [..3], [..3]], "inliers", "points"}.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    backend: BackendArg,
}

impl FundamentalArgs {
    pub fn run(self) -> Result<()> {
        let ctx = context(&self.backend)?;
        let (a, b) = (Image::<u8>::open(&self.a)?, Image::<u8>::open(&self.b)?);
        let (m, f) = self.geometry.run(&ctx, &a, &b)?;
        let inl = f.inliers.iter().filter(|&&v| v).count();
        if self.json {
            println!(
                "{}",
                serde_json::json!({"F": rows(&f.f), "inliers": inl, "points": m.a.len()})
            );
        } else {
            let r = rows(&f.f);
            println!("F = {r}");
            println!(
                "{inl} inliers of {} matches ({} corners), rms epipolar distance {:.3} px, {} iterations",
                m.a.len(),
                m.corners,
                f.rms_error,
                f.iterations
            );
        }
        Ok(())
    }
}

#[derive(Args)]
pub struct RectifyArgs {
    /// First frame.
    a: PathBuf,
    /// Second frame (same size).
    b: PathBuf,
    /// The two rectified frames.
    #[arg(short, long, num_args = 2, value_names = ["LEFT", "RIGHT"], required = true)]
    output: Vec<PathBuf>,
    #[command(flatten)]
    geometry: GeometryFlags,
    /// Matches farther than this from their epipolar lines are left out of the
    /// rectification, px (stereoRectifyUncalibrated's threshold).
    #[arg(long, default_value_t = 5.0)]
    rectify_threshold: f64,
    /// Print {"H1", "H2", "vertical_disparity_median_px"}.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    backend: BackendArg,
}

impl RectifyArgs {
    pub fn run(self) -> Result<()> {
        let ctx = context(&self.backend)?;
        let (a, b) = (Image::<u8>::open(&self.a)?, Image::<u8>::open(&self.b)?);
        let (m, f) = self.geometry.run(&ctx, &a, &b)?;
        let (ia, ib): (Vec<[f64; 2]>, Vec<[f64; 2]>) = (0..m.a.len())
            .filter(|&i| f.inliers[i])
            .map(|i| (m.a[i], m.b[i]))
            .unzip();
        let (h1, h2) =
            rectify_uncalibrated(&ia, &ib, &f.f, a.dimensions(), self.rectify_threshold)?;
        let mut d = vertical_disparities(&ia, &ib, &h1, &h2);
        d.sort_by(|x, y| x.total_cmp(y));
        let med = d[d.len() / 2];
        let (w, h) = a.dimensions();
        for (img, hm, path) in [(&a, h1, &self.output[0]), (&b, h2, &self.output[1])] {
            let map = perspective_map(hm, w, h)?;
            remap(&ctx, img, &map, Interp::Bilinear, RemapBorder::Constant(0))?.save(path)?;
        }
        if self.json {
            println!(
                "{}",
                serde_json::json!({"H1": rows(&h1), "H2": rows(&h2), "vertical_disparity_median_px": med})
            );
        } else {
            println!("H1 = {}\nH2 = {}", rows(&h1), rows(&h2));
            println!(
                "{} inlier matches, vertical disparity median {med:.3} px",
                ia.len()
            );
        }
        Ok(())
    }
}
