//! `vv`: the vehicle-vision command line.
//!
//! One module a subcommand group, each a `clap::Args` struct with its `run`; the flags that
//! several subcommands share (backend, camera, edge-map input, Hough grid) are in `args`.

mod args;
mod bench;
mod color;
mod distance;
mod filter;
mod hough;
mod lanes;
mod lanes_eval;
mod matching;
mod mav;
mod morph;
mod motion;
mod pedestrians;
mod pisala;
mod pisala_eval;
mod remap;
mod signs;
mod signs_eval;
mod stereo;
mod symmetry;
mod vehicles;

use clap::{Parser, Subcommand};
use vehicle_vision::Result;

#[derive(Parser)]
#[command(
    name = "vv",
    version,
    about = "Bit-exact GPU vision kernels for line-following and road-watching vehicles"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// List the adapters and the one `--backend` chooses.
    Info(bench::InfoArgs),

    /// Grayscale morphology of an image (PNG/JPEG/PGM; colour is converted to luma).
    Morph(morph::MorphArgs),

    /// PISALA background compensation: a dark floor line comes out bright on black.
    /// Without an input, runs on a built-in synthetic floor-line frame.
    Bgcomp(morph::BgcompArgs),

    /// Gaussian blur (OpenCV's bit-exact 8-bit arithmetic).
    Blur(filter::BlurArgs),

    /// Gaussian pyramid: writes OUT_0.png (the input) .. OUT_{L-1}.png.
    Pyramid(filter::PyramidArgs),

    /// Sobel derivative (3x3) or gradient magnitude, written as |value| clamped to 255, or raw.
    Sobel(filter::SobelArgs),

    /// Canny edges (equal to cv2.Canny with apertureSize 3).
    Canny(filter::CannyArgs),

    /// Colour conversion of an RGB image: gray (u8) or hsv / hsi (written as an RGB PNG of
    /// H, S, V/I; H in 0..180).
    Color(color::ColorArgs),

    /// HSV colour filter: 255 where H, S, V lie within the bounds (H in 0..180).
    Mask(color::MaskArgs),

    /// IVVI red enhancement: HSI saturation where the hue is near red.
    Red(color::RedArgs),

    /// IVVI achromatic mask: 255 where the colour is within a distance of the grey axis.
    Achromatic(color::AchromaticArgs),

    /// Bird's-eye (inverse perspective) view of the ground under a flat-road camera model.
    ///
    /// The camera comes from `--camera FILE.json` or from the flags. The JSON holds
    /// `fx, fy, cx, cy` (px), optionally `k1, k2, p1, p2, k3` (OpenCV's distortion),
    /// `height_m`, `pitch_deg`, optionally `yaw_deg, roll_deg, lateral_m, longitudinal_m`;
    /// axes: X right, Y forward, Z up, the camera at (lateral, longitudinal, height), pitch
    /// positive looking down, yaw positive to the left.
    Birdseye(remap::BirdseyeArgs),

    /// Hough lines (standard, or probabilistic with --fraction): Canny first unless --edges.
    Hough(hough::HoughArgs),

    /// Line segments along the Hough lines (Canny first unless --edges).
    Segments(hough::SegmentsArgs),

    /// Exact Euclidean distance transform of an edge map (Canny first unless --edges), written
    /// as min(distance, 255) px, or as the IVVI emphasis with --lut-dmax.
    Distance(distance::DistanceArgs),

    /// Block stereo matching (OpenCV StereoBM, byte for byte) of a rectified pair: a 16-bit
    /// PNG of the disparities in 1/16 px (two's-complement bits, invalid = (min-disp - 1) * 16).
    Stereo(stereo::StereoArgs),

    /// Template matching (cv2.matchTemplate's six methods; exact integer sums, Q15 scores).
    Match(matching::MatchArgs),

    /// Shi-Tomasi (or Harris) corners as cv2.goodFeaturesToTrack selects them.
    Corners(motion::CornersArgs),

    /// Pyramidal Lucas-Kanade tracking of points (or of the first frame's corners) from one
    /// frame into the next, as cv2.calcOpticalFlowPyrLK.
    Flow(motion::FlowArgs),

    /// The fundamental matrix of two frames: corners, flow (forward-backward checked),
    /// RANSAC.
    Fundamental(motion::FundamentalArgs),

    /// Hartley's uncalibrated rectification of two frames (as stereoRectifyUncalibrated):
    /// writes both frames warped so that matching points share a row.
    Rectify(motion::RectifyArgs),

    /// IVVI traffic signs: detect and classify in frames, evaluate on labelled scenes
    /// (GTSDB), build a database from labelled scenes.
    Signs {
        #[command(subcommand)]
        cmd: signs::SignsCmd,
    },

    /// IVVI vehicles: detect in a frame (a genetic search over the seven-parameter vehicle
    /// model), evaluate on a KITTI-format folder beside the shadow baseline.
    Vehicles {
        #[command(subcommand)]
        cmd: vehicles::VehiclesCmd,
    },

    /// IVVI pedestrians: contours of the pedestrians of a frame or a rectified stereo pair
    /// (distance band, vertical symmetry, snakes), or `eval` on PennFudan, KITTI or the
    /// synthetic stereo street beside the HOG baseline.
    Pedestrians(pedestrians::PedestriansArgs),

    /// IVVI lanes: lane lines from bird's-eye marks (detect), evaluated on TuSimple-format
    /// folders beside the Canny + Hough baseline (eval).
    Lanes {
        #[command(subcommand)]
        cmd: lanes::LanesCmd,
    },

    /// Symmetry axes (IVVI): pairs of edge pixels on each row vote for the axis between them.
    Symmetry(symmetry::SymmetryArgs),

    /// PISALA floor lines: `detect` on frames, `eval` on the synthetic rig (Tables 1-2 and
    /// the calibration maps).
    Pisala {
        #[command(subcommand)]
        cmd: pisala::PisalaCmd,
    },

    /// MAV line following (seed 001): `follow` a line through frames (edge, motion or fused
    /// branch), `eval` the paper's two experiments on the rig and the PLDU power-line images.
    Mav {
        #[command(subcommand)]
        cmd: mav::MavCmd,
    },

    /// Benchmark every backend in one run and print a markdown table of MPix/s.
    Bench(bench::BenchArgs),
}

fn main() {
    env_logger::Builder::from_env(
        env_logger::Env::default().default_filter_or("vehicle_vision=info"),
    )
    .format_timestamp(None)
    .init();
    if let Err(e) = run(Cli::parse()) {
        eprintln!("vv: {e}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.cmd {
        Cmd::Info(a) => a.run(),
        Cmd::Morph(a) => a.run(),
        Cmd::Bgcomp(a) => a.run(),
        Cmd::Blur(a) => a.run(),
        Cmd::Pyramid(a) => a.run(),
        Cmd::Sobel(a) => a.run(),
        Cmd::Canny(a) => a.run(),
        Cmd::Color(a) => a.run(),
        Cmd::Mask(a) => a.run(),
        Cmd::Red(a) => a.run(),
        Cmd::Achromatic(a) => a.run(),
        Cmd::Birdseye(a) => a.run(),
        Cmd::Hough(a) => a.run(),
        Cmd::Segments(a) => a.run(),
        Cmd::Distance(a) => a.run(),
        Cmd::Stereo(a) => a.run(),
        Cmd::Match(a) => a.run(),
        Cmd::Corners(a) => a.run(),
        Cmd::Flow(a) => a.run(),
        Cmd::Fundamental(a) => a.run(),
        Cmd::Rectify(a) => a.run(),
        Cmd::Signs { cmd } => cmd.run(),
        Cmd::Vehicles { cmd } => cmd.run(),
        Cmd::Pedestrians(a) => a.run(),
        Cmd::Lanes { cmd } => cmd.run(),
        Cmd::Symmetry(a) => a.run(),
        Cmd::Pisala { cmd } => cmd.run(),
        Cmd::Mav { cmd } => cmd.run(),
        Cmd::Bench(a) => a.run(),
    }
}
