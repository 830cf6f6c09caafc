//! Flags and helpers shared by several subcommands: the backend, the camera, the edge-map
//! input of the Hough and distance commands, value parsers, and writing results.

use clap::Args;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use vehicle_vision::{Backend, Context, Error, Image, Result};

#[derive(Args, Clone)]
pub struct BackendArg {
    /// Where kernels run: auto picks a hardware GPU, else the CPU reference (software GPUs only with VV_ALLOW_SOFTWARE_GPU=1).
    #[arg(long, default_value = "auto", value_parser = parse_backend)]
    pub backend: Backend,
    /// Host threads for the CPU reference and the pipelines' host stages (default: one a core).
    #[arg(long)]
    pub threads: Option<usize>,
}

impl BackendArg {
    /// The context of `--backend` with `--threads` host threads (default: one a core).
    pub fn open(&self) -> Result<Context> {
        match self.threads {
            Some(n) => Context::with_threads(self.backend, n),
            None => Context::new(self.backend),
        }
    }
}

fn parse_backend(s: &str) -> std::result::Result<Backend, String> {
    s.parse().map_err(|e: Error| e.to_string())
}

/// Opens the context of `--backend`, naming the adapter when it was chosen by name.
pub fn context(b: &BackendArg) -> Result<Context> {
    let ctx = b.open()?;
    if b.backend != Backend::Auto {
        // Auto logs its choice itself.
        eprintln!("adapter: {}", ctx.adapter_info());
    }
    Ok(ctx)
}

/// Milliseconds of a duration.
pub fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// A grey image as cv2 reads it in colour and converts with BGR2GRAY.
pub fn open_cv_gray(path: &Path) -> Result<Image<u8>> {
    vehicle_vision::cpu::color::to_gray(&Image::<[u8; 3]>::open_rgb(path)?)
}

/// Parses `A,B` into two numbers.
pub fn parse_pair(s: &str) -> std::result::Result<(f64, f64), String> {
    let (a, b) = s
        .split_once(',')
        .ok_or_else(|| format!("`{s}` is not A,B"))?;
    let p = |v: &str| v.trim().parse::<f64>().map_err(|e| format!("`{v}`: {e}"));
    Ok((p(a)?, p(b)?))
}

/// The Hough grid of `vv hough` and `vv segments`.
#[derive(Args, Clone)]
pub struct HoughGrid {
    /// Rho resolution, px.
    #[arg(long, default_value_t = 1.0)]
    pub rho: f64,
    /// Theta resolution, degrees.
    #[arg(long, default_value_t = 1.0)]
    pub theta_deg: f64,
}

/// The probabilistic subset of `vv hough` and `vv segments`.
#[derive(Args, Clone)]
pub struct SubsetArgs {
    /// Probabilistic Hough: the fraction of edge pixels that vote, in (0, 1].
    #[arg(long)]
    pub fraction: Option<f64>,
    /// Seed of the probabilistic subset.
    #[arg(long, default_value_t = 1)]
    pub seed: u32,
}

impl HoughGrid {
    /// The Hough parameters of these flags.
    pub fn params(&self, threshold: u32, max_lines: usize) -> vehicle_vision::hough::HoughParams {
        vehicle_vision::hough::HoughParams {
            rho_step: self.rho,
            theta_step: self.theta_deg.to_radians(),
            threshold,
            max_lines,
            ..Default::default()
        }
    }
}

impl SubsetArgs {
    /// The probabilistic subset, if `--fraction` was given.
    pub fn subset(&self) -> Option<vehicle_vision::hough::Subset> {
        self.fraction.map(|fraction| vehicle_vision::hough::Subset {
            seed: self.seed,
            fraction,
        })
    }
}

/// The input of the edge-map commands (hough, segments, distance).
#[derive(Args, Clone)]
pub struct EdgeArgs {
    /// Input image (an edge map with --edges).
    pub input: PathBuf,
    /// The input is already an edge map (non-zero pixels are edge pixels).
    #[arg(long)]
    pub edges: bool,
    /// Canny thresholds low,high for the edge map.
    #[arg(long, value_parser = parse_pair, default_value = "50,150")]
    pub canny: (f64, f64),
}

impl EdgeArgs {
    /// Records the edge map of the uploaded input `i`: itself with `--edges`, else its Canny
    /// edges.
    pub fn record(
        &self,
        rec: &mut vehicle_vision::Recorder<'_>,
        i: &vehicle_vision::DeviceImage,
    ) -> Result<vehicle_vision::DeviceImage> {
        if self.edges {
            Ok(i.clone())
        } else {
            rec.canny(i, self.canny.0, self.canny.1, false)
        }
    }
}

#[derive(Args, Clone)]
pub struct CameraFlags {
    /// Camera JSON (see above); overrides the camera flags.
    #[arg(long)]
    pub camera: Option<PathBuf>,
    /// Focal length x, px.
    #[arg(long)]
    pub fx: Option<f64>,
    /// Focal length y, px.
    #[arg(long)]
    pub fy: Option<f64>,
    /// Principal point x, px (default: image centre).
    #[arg(long)]
    pub cx: Option<f64>,
    /// Principal point y, px (default: image centre).
    #[arg(long)]
    pub cy: Option<f64>,
    /// Camera height above the ground, m.
    #[arg(long)]
    pub height: Option<f64>,
    /// Pitch (down), degrees.
    #[arg(long, allow_hyphen_values = true)]
    pub pitch_deg: Option<f64>,
    /// Yaw (left), degrees.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub yaw_deg: f64,
    /// Roll, degrees.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub roll_deg: f64,
}

impl CameraFlags {
    /// The camera of `--camera` or the flags, for `w` x `h` frames.
    pub fn camera(&self, w: u32, h: u32) -> Result<vehicle_vision::camera::Camera> {
        use vehicle_vision::camera::{Camera, Distortion, Intrinsics, Pose};
        let j = match &self.camera {
            Some(p) => {
                let text = std::fs::read_to_string(p)
                    .map_err(|e| Error::Io(format!("{}: {e}", p.display())))?;
                serde_json::from_str::<CameraJson>(&text)
                    .map_err(|e| Error::invalid("camera", format!("{}: {e}", p.display())))?
            }
            None => {
                let need = |v: Option<f64>, arg: &'static str| {
                    v.ok_or_else(|| Error::invalid(arg, "required without --camera"))
                };
                let fx = need(self.fx, "fx")?;
                CameraJson {
                    fx,
                    fy: self.fy.unwrap_or(fx),
                    cx: self.cx.unwrap_or(w as f64 / 2.0 - 0.5),
                    cy: self.cy.unwrap_or(h as f64 / 2.0 - 0.5),
                    k1: 0.0,
                    k2: 0.0,
                    p1: 0.0,
                    p2: 0.0,
                    k3: 0.0,
                    height_m: need(self.height, "height")?,
                    pitch_deg: need(self.pitch_deg, "pitch-deg")?,
                    yaw_deg: self.yaw_deg,
                    roll_deg: self.roll_deg,
                    lateral_m: 0.0,
                    longitudinal_m: 0.0,
                }
            }
        };
        Ok(Camera {
            width: w,
            height: h,
            intrinsics: Intrinsics {
                fx: j.fx,
                fy: j.fy,
                cx: j.cx,
                cy: j.cy,
                distortion: Distortion {
                    k1: j.k1,
                    k2: j.k2,
                    p1: j.p1,
                    p2: j.p2,
                    k3: j.k3,
                },
            },
            pose: Pose {
                height: j.height_m,
                pitch: j.pitch_deg.to_radians(),
                yaw: j.yaw_deg.to_radians(),
                roll: j.roll_deg.to_radians(),
                lateral: j.lateral_m,
                longitudinal: j.longitudinal_m,
            },
        })
    }
}

/// The camera JSON of `--camera`.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraJson {
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    #[serde(default)]
    k1: f64,
    #[serde(default)]
    k2: f64,
    #[serde(default)]
    p1: f64,
    #[serde(default)]
    p2: f64,
    #[serde(default)]
    k3: f64,
    height_m: f64,
    pitch_deg: f64,
    #[serde(default)]
    yaw_deg: f64,
    #[serde(default)]
    roll_deg: f64,
    #[serde(default)]
    lateral_m: f64,
    #[serde(default)]
    longitudinal_m: f64,
}

/// Parses `A,B,C` into three bytes.
pub fn parse_triple(s: &str) -> std::result::Result<[u8; 3], String> {
    let v: Vec<u8> = s
        .split(',')
        .map(|x| x.trim().parse::<u8>().map_err(|e| format!("`{x}`: {e}")))
        .collect::<std::result::Result<_, _>>()?;
    v.try_into()
        .map_err(|_| format!("`{s}` is not three values A,B,C"))
}

/// An image a subcommand writes.
pub trait SaveImage {
    fn save_to(&self, path: &Path) -> Result<()>;
}

impl SaveImage for Image<u8> {
    fn save_to(&self, path: &Path) -> Result<()> {
        self.save(path)
    }
}

impl SaveImage for Image<[u8; 3]> {
    fn save_to(&self, path: &Path) -> Result<()> {
        self.save(path)
    }
}

/// The common shape of the image subcommands: open the backend, run `f` on `img` (timed),
/// write the result, report.
pub fn image_command<I: vehicle_vision::Pixel, O: SaveImage>(
    backend: &BackendArg,
    img: &Image<I>,
    output: &Path,
    what: &str,
    f: impl FnOnce(&Context, &Image<I>) -> Result<O>,
) -> Result<()> {
    let ctx = context(backend)?;
    let t = Instant::now();
    let out = f(&ctx, img)?;
    let dt = t.elapsed();
    out.save_to(output)?;
    done(what, img.dimensions(), dt, output);
    Ok(())
}

/// Reports a finished image command on stderr.
pub fn done(what: &str, img: (u32, u32), t: Duration, out: &Path) {
    eprintln!(
        "{what}: {}x{} in {:.2} ms -> {}",
        img.0,
        img.1,
        ms(t),
        out.display()
    );
}

pub fn parse_size(s: &str) -> std::result::Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("`{s}` is not WxH"))?;
    let p = |v: &str| v.trim().parse::<u32>().map_err(|e| format!("`{v}`: {e}"));
    Ok((p(w)?, p(h)?))
}

/// A progress bar of `len` `unit`s on stderr: position, elapsed time and rate. It draws only
/// when stderr is a terminal, so piped output and logs stay clean.
pub fn progress(len: u64, unit: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len);
    bar.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{{bar:40}} {{pos}}/{{len}} {unit} {{elapsed}} ({{per_sec}})"
        ))
        .expect("a valid template"),
    );
    bar
}

/// The frames of a command: `inputs`, then the paths listed in `list` (one a line, blank lines
/// skipped; `-` reads standard input), read lazily so that a list of any length costs no
/// memory.
pub fn frame_paths(
    inputs: Vec<PathBuf>,
    list: Option<&Path>,
) -> Result<Box<dyn Iterator<Item = Result<PathBuf>>>> {
    use std::io::BufRead;
    let listed: Box<dyn Iterator<Item = Result<PathBuf>>> = match list {
        None => Box::new(std::iter::empty()),
        Some(l) => {
            let reader: Box<dyn BufRead> = if l == Path::new("-") {
                Box::new(std::io::BufReader::new(std::io::stdin()))
            } else {
                let f = std::fs::File::open(l)
                    .map_err(|e| Error::Io(format!("--list {}: {e}", l.display())))?;
                Box::new(std::io::BufReader::new(f))
            };
            let name = l.display().to_string();
            Box::new(reader.lines().filter_map(move |line| match line {
                Ok(s) if s.trim().is_empty() => None,
                Ok(s) => Some(Ok(PathBuf::from(s.trim()))),
                Err(e) => Some(Err(Error::Io(format!("--list {name}: {e}")))),
            }))
        }
    };
    Ok(Box::new(inputs.into_iter().map(Ok).chain(listed)))
}

/// A progress display for `unit`s of unknown number (a counter and the rate).
pub fn progress_count(unit: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new_spinner();
    bar.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{{spinner}} {{pos}} {unit} {{elapsed}} ({{per_sec}})"
        ))
        .expect("a valid template"),
    );
    bar
}
