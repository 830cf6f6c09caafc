//! `vv`: the vehicle-vision command line.

use clap::{Args, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use vehicle_vision::bench;
use vehicle_vision::color::RedParams;
use vehicle_vision::filter::Norm;
use vehicle_vision::morphology::{BackgroundParams, MorphOp, Shape, StructuringElement};
use vehicle_vision::{Backend, Border, Context, Error, Image, Result};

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

#[derive(Args, Clone)]
struct BackendArg {
    /// Where kernels run: auto picks a hardware GPU, else the CPU reference (software GPUs only with VV_ALLOW_SOFTWARE_GPU=1).
    #[arg(long, default_value = "auto", value_parser = parse_backend)]
    backend: Backend,
}

fn parse_backend(s: &str) -> std::result::Result<Backend, String> {
    s.parse().map_err(|e: Error| e.to_string())
}

/// OpenCV StereoBM's parameters, with its defaults except the block (15).
#[derive(Args, Clone)]
struct StereoArgs {
    /// Smallest disparity searched, px.
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    min_disp: i32,
    /// Disparities searched (a positive multiple of 16).
    #[arg(long, default_value_t = 64)]
    num_disp: i32,
    /// Block side, px (odd, 5..=255).
    #[arg(long, default_value_t = 15)]
    block: i32,
    /// Prefilter.
    #[arg(long, value_enum, default_value = "xsobel")]
    prefilter: PrefilterArg,
    /// Normalized prefilter window, px (odd, 5..=255).
    #[arg(long, default_value_t = 9)]
    prefilter_size: i32,
    /// Prefilter clip (1..=63).
    #[arg(long, default_value_t = 31)]
    prefilter_cap: i32,
    /// Least texture sum over a block.
    #[arg(long, default_value_t = 10)]
    texture: i32,
    /// Uniqueness ratio, % (0..=100).
    #[arg(long, default_value_t = 15)]
    uniqueness: i32,
    /// Left-right check tolerance, px (negative: off).
    #[arg(long, default_value_t = -1, allow_negative_numbers = true)]
    disp12: i32,
    /// Speckle filter: largest region removed, px (0: off).
    #[arg(long, default_value_t = 0)]
    speckle_window: i32,
    /// Speckle filter: largest step inside a region, 1/16 px.
    #[arg(long, default_value_t = 0)]
    speckle_range: i32,
}

#[derive(Clone, Copy, ValueEnum)]
enum MethodArg {
    Sqdiff,
    SqdiffNormed,
    Ccorr,
    CcorrNormed,
    Ccoeff,
    CcoeffNormed,
}

impl MethodArg {
    fn method(self) -> vehicle_vision::correlation::Method {
        use vehicle_vision::correlation::Method as M;
        match self {
            MethodArg::Sqdiff => M::SqDiff,
            MethodArg::SqdiffNormed => M::SqDiffNormed,
            MethodArg::Ccorr => M::CCorr,
            MethodArg::CcorrNormed => M::CCorrNormed,
            MethodArg::Ccoeff => M::CCoeff,
            MethodArg::CcoeffNormed => M::CCoeffNormed,
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum PrefilterArg {
    Xsobel,
    Normalized,
}

impl StereoArgs {
    fn params(&self) -> vehicle_vision::stereo::StereoBmParams {
        use vehicle_vision::stereo::{PreFilter, StereoBmParams};
        StereoBmParams {
            min_disparity: self.min_disp,
            num_disparities: self.num_disp,
            block_size: self.block,
            prefilter: match self.prefilter {
                PrefilterArg::Xsobel => PreFilter::XSobel,
                PrefilterArg::Normalized => PreFilter::NormalizedResponse,
            },
            prefilter_size: self.prefilter_size,
            prefilter_cap: self.prefilter_cap,
            texture_threshold: self.texture,
            uniqueness_ratio: self.uniqueness,
            disp12_max_diff: self.disp12,
            speckle_window_size: self.speckle_window,
            speckle_range: self.speckle_range,
        }
    }
}

/// A grey image as cv2 reads it in colour and converts with BGR2GRAY.
fn open_cv_gray(path: &std::path::Path) -> Result<Image<u8>> {
    vehicle_vision::cpu::color::to_gray(&Image::<[u8; 3]>::open_rgb(path)?)
}

#[derive(Clone, Copy, ValueEnum)]
enum OpArg {
    Erode,
    Dilate,
    Open,
    Close,
    Tophat,
    Blackhat,
    Gradient,
}

#[derive(Clone, Copy, ValueEnum)]
enum ShapeArg {
    Rect,
    Cross,
}

#[derive(Subcommand)]
enum Cmd {
    /// List the adapters and the one `--backend` chooses.
    Info {
        #[command(flatten)]
        backend: BackendArg,
    },
    /// Grayscale morphology of an image (PNG/JPEG/PGM; colour is converted to luma).
    Morph {
        /// Operation.
        #[arg(long, value_enum, default_value = "erode")]
        op: OpArg,
        /// Structuring element shape.
        #[arg(long, value_enum, default_value = "rect")]
        shape: ShapeArg,
        /// Structuring element size WxH in pixels.
        #[arg(long, default_value = "3x3", value_parser = parse_size)]
        size: (u32, u32),
        /// How many times the operation is applied.
        #[arg(long, default_value_t = 1)]
        iterations: u32,
        /// Input image.
        input: PathBuf,
        /// Output PNG.
        #[arg(short, long)]
        output: PathBuf,
        #[command(flatten)]
        backend: BackendArg,
    },
    /// PISALA background compensation: a dark floor line comes out bright on black.
    /// Without an input, runs on a built-in synthetic floor-line frame.
    Bgcomp {
        /// Input image (default: a built-in synthetic 176x144 floor-line frame).
        input: Option<PathBuf>,
        /// Output PNG.
        #[arg(short, long, default_value = "bgcomp.png")]
        output: PathBuf,
        /// Neighbour distance of the noise filter, pixels.
        #[arg(long, default_value_t = 1)]
        n_small: u32,
        /// Neighbour distance of the background estimate, pixels.
        #[arg(long, default_value_t = 10)]
        n_large: u32,
        /// Repetitions of the large max and min.
        #[arg(long, default_value_t = 2)]
        repeat: u32,
        #[command(flatten)]
        backend: BackendArg,
    },
    /// Gaussian blur (OpenCV's bit-exact 8-bit arithmetic).
    Blur {
        /// Input image.
        input: PathBuf,
        /// Output PNG.
        #[arg(short, long)]
        output: PathBuf,
        /// Kernel size: 3, 5 or 7.
        #[arg(long, default_value_t = 5)]
        ksize: u32,
        /// Sigma in pixels (0: from the size, as OpenCV).
        #[arg(long, default_value_t = 0.0)]
        sigma: f64,
        #[command(flatten)]
        backend: BackendArg,
    },
    /// Gaussian pyramid: writes OUT_0.png (the input) .. OUT_{L-1}.png.
    Pyramid {
        /// Input image.
        input: PathBuf,
        /// Output stem: `-o pyr` writes pyr_0.png, pyr_1.png, ...
        #[arg(short, long)]
        output: PathBuf,
        /// Number of levels, the input included.
        #[arg(long, default_value_t = 3)]
        levels: u32,
        #[command(flatten)]
        backend: BackendArg,
    },
    /// Sobel derivative (3x3) or gradient magnitude, written as |value| clamped to 255, or raw.
    Sobel {
        /// Input image.
        input: PathBuf,
        /// Output PNG.
        #[arg(short, long)]
        output: PathBuf,
        /// Order in x (0..=2).
        #[arg(long, default_value_t = 1)]
        dx: u32,
        /// Order in y (0..=2).
        #[arg(long, default_value_t = 0)]
        dy: u32,
        /// Border: reflect101 (OpenCV's default) or replicate.
        #[arg(long, value_enum, default_value = "reflect101")]
        border: BorderArg,
        /// Write the magnitude of (dx=1, dy=0) and (dx=0, dy=1) instead.
        #[arg(long, value_enum)]
        magnitude: Option<NormArg>,
        /// Write a 16-bit PNG of value + 32768 instead of |value| clamped to 255.
        #[arg(long)]
        raw16: bool,
        #[command(flatten)]
        backend: BackendArg,
    },
    /// Canny edges (equal to cv2.Canny with apertureSize 3).
    Canny {
        /// Input image.
        input: PathBuf,
        /// Output PNG (255 on edges).
        #[arg(short, long)]
        output: PathBuf,
        /// Low threshold (gradient units).
        #[arg(long, default_value_t = 50.0)]
        low: f64,
        /// High threshold (gradient units).
        #[arg(long, default_value_t = 150.0)]
        high: f64,
        /// Euclidean gradient magnitude.
        #[arg(long)]
        l2: bool,
        /// Gaussian blur of this size (3, 5, 7) first.
        #[arg(long)]
        blur: Option<u32>,
        #[command(flatten)]
        backend: BackendArg,
    },
    /// Colour conversion of an RGB image: gray (u8) or hsv / hsi (written as an RGB PNG of
    /// H, S, V/I; H in 0..180).
    Color {
        /// Target space.
        #[arg(long, value_enum)]
        to: ColorArg,
        /// Input image (read as RGB).
        input: PathBuf,
        /// Output PNG.
        #[arg(short, long)]
        output: PathBuf,
        #[command(flatten)]
        backend: BackendArg,
    },
    /// HSV colour filter: 255 where H, S, V lie within the bounds (H in 0..180).
    Mask {
        /// Lower bounds H,S,V.
        #[arg(long, value_parser = parse_triple)]
        hsv_min: [u8; 3],
        /// Upper bounds H,S,V.
        #[arg(long, value_parser = parse_triple)]
        hsv_max: [u8; 3],
        /// Input image (read as RGB).
        input: PathBuf,
        /// Output PNG.
        #[arg(short, long)]
        output: PathBuf,
        #[command(flatten)]
        backend: BackendArg,
    },
    /// IVVI red enhancement: HSI saturation where the hue is near red.
    Red {
        /// Input image (read as RGB).
        input: PathBuf,
        /// Output PNG.
        #[arg(short, long)]
        output: PathBuf,
        /// Half-width of the hue window around red, hue units (2°).
        #[arg(long, default_value_t = 10)]
        hue_window: u8,
        /// Minimum HSI saturation, 0..=255.
        #[arg(long, default_value_t = 80)]
        sat_min: u8,
        #[command(flatten)]
        backend: BackendArg,
    },
    /// IVVI achromatic mask: 255 where the colour is within a distance of the grey axis.
    Achromatic {
        /// Input image (read as RGB).
        input: PathBuf,
        /// Output PNG.
        #[arg(short, long)]
        output: PathBuf,
        /// Distance from the grey diagonal, grey levels (Euclidean, RGB).
        #[arg(long, default_value_t = 30)]
        threshold: u32,
        #[command(flatten)]
        backend: BackendArg,
    },
    /// Bird's-eye (inverse perspective) view of the ground under a flat-road camera model.
    ///
    /// The camera comes from `--camera FILE.json` or from the flags. The JSON holds
    /// `fx, fy, cx, cy` (px), optionally `k1, k2, p1, p2, k3` (OpenCV's distortion),
    /// `height_m`, `pitch_deg`, optionally `yaw_deg, roll_deg, lateral_m, longitudinal_m`;
    /// axes: X right, Y forward, Z up, the camera at (lateral, longitudinal, height), pitch
    /// positive looking down, yaw positive to the left.
    Birdseye {
        /// Input image.
        input: PathBuf,
        /// Output PNG.
        #[arg(short, long)]
        output: PathBuf,
        #[command(flatten)]
        cam: CameraFlags,
        /// Ground X range a,b (m).
        #[arg(long, value_parser = parse_pair, allow_hyphen_values = true)]
        x_range: (f64, f64),
        /// Ground Y range c,d (m).
        #[arg(long, value_parser = parse_pair, allow_hyphen_values = true)]
        y_range: (f64, f64),
        /// Ground size of an output pixel, m.
        #[arg(long)]
        m_per_px: f64,
        #[command(flatten)]
        backend: BackendArg,
    },
    /// Hough lines (standard, or probabilistic with --fraction): Canny first unless --edges.
    Hough {
        #[command(flatten)]
        edge_args: EdgeArgs,
        #[command(flatten)]
        grid: HoughGrid,
        /// Fewest votes of a line.
        #[arg(long, default_value_t = 100)]
        threshold: u32,
        /// Most lines.
        #[arg(long, default_value_t = 50)]
        max_lines: usize,
        /// NMS half-size, bins.
        #[arg(long, default_value_t = 1)]
        nms_radius: u32,
        #[command(flatten)]
        subset: SubsetArgs,
        /// Print the lines as JSON: [{"rho", "theta", "votes"}], theta in radians.
        #[arg(long)]
        json: bool,
        /// Write the accumulator (scaled to 0..255) as a PNG.
        #[arg(long)]
        accumulator: Option<PathBuf>,
        #[command(flatten)]
        backend: BackendArg,
    },
    /// Line segments along the Hough lines (Canny first unless --edges).
    Segments {
        #[command(flatten)]
        edge_args: EdgeArgs,
        #[command(flatten)]
        grid: HoughGrid,
        /// Fewest votes of a line.
        #[arg(long, default_value_t = 50)]
        threshold: u32,
        /// Most lines walked.
        #[arg(long, default_value_t = 50)]
        max_lines: usize,
        /// Shortest segment, px.
        #[arg(long, default_value_t = 30)]
        min_line_length: u32,
        /// Longest gap inside a segment, px.
        #[arg(long, default_value_t = 5)]
        max_line_gap: u32,
        #[command(flatten)]
        subset: SubsetArgs,
        /// Print the segments as JSON: [{"x1", "y1", "x2", "y2", "votes"}].
        #[arg(long)]
        json: bool,
        /// Draw the segments in red over the image.
        #[arg(long)]
        draw: Option<PathBuf>,
        #[command(flatten)]
        backend: BackendArg,
    },
    /// Exact Euclidean distance transform of an edge map (Canny first unless --edges), written
    /// as min(distance, 255) px, or as the IVVI emphasis with --lut-dmax.
    Distance {
        #[command(flatten)]
        edge_args: EdgeArgs,
        /// Output PNG.
        #[arg(short, long)]
        output: PathBuf,
        /// Write the emphasis 255 (1 - sqrt(D / DMAX)) for distances D < DMAX px instead.
        #[arg(long)]
        lut_dmax: Option<u32>,
        /// Use the 3-4 chamfer distance (written as chamfer / 3, about pixels) instead.
        #[arg(long)]
        chamfer: bool,
        #[command(flatten)]
        backend: BackendArg,
    },
    /// Block stereo matching (OpenCV StereoBM, byte for byte) of a rectified pair: a 16-bit
    /// PNG of the disparities in 1/16 px (two's-complement bits, invalid = (min-disp - 1) * 16).
    Stereo {
        /// Left image (RGB converted as cv2 BGR2GRAY).
        left: PathBuf,
        /// Right image.
        right: PathBuf,
        /// Output 16-bit PNG.
        #[arg(short, long)]
        output: PathBuf,
        #[command(flatten)]
        bm: StereoArgs,
        /// Also write a false-colour rendering (far blue, near red, invalid black).
        #[arg(long)]
        color: Option<PathBuf>,
        /// Ground truth disparity (8-bit, 0 = unknown) to score against.
        #[arg(long)]
        gt: Option<PathBuf>,
        /// Ground-truth levels a pixel (Middlebury: tsukuba 16, venus 8, aloe 1).
        #[arg(long, default_value_t = 1.0)]
        gt_scale: f64,
        /// Print the statistics as JSON.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        backend: BackendArg,
    },
    /// Template matching (cv2.matchTemplate's six methods; exact integer sums, Q15 scores).
    Match {
        /// Input image (colour converted as cv2 BGR2GRAY).
        input: PathBuf,
        /// Template image.
        template: PathBuf,
        /// The method.
        #[arg(long, value_enum, default_value = "ccoeff-normed")]
        method: MethodArg,
        /// A mask of the template's size (non-zero = used).
        #[arg(long)]
        mask: Option<PathBuf>,
        /// Write the score map as an 8-bit PNG (normed scores: -1..1 to 0..255; others scaled
        /// to their range, best bright).
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Least score of a peak (normed: -1..1; the others in their units; for the SqDiff
        /// methods the largest).
        #[arg(long)]
        threshold: Option<f64>,
        /// Most peaks.
        #[arg(long, default_value_t = 10)]
        max: usize,
        /// Peaks closer than this (px, Chebyshev) to a better one are dropped.
        #[arg(long, default_value_t = 4)]
        nms: u32,
        /// Print the peaks as JSON: [{"x", "y", "score"}], best first, score as a float.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        backend: BackendArg,
    },
    /// IVVI traffic signs: detect and classify in frames, evaluate on labelled scenes
    /// (GTSDB), build a database from labelled scenes.
    Signs {
        #[command(subcommand)]
        cmd: SignsCmd,
    },
    /// IVVI vehicles: detect in a frame (a genetic search over the seven-parameter vehicle
    /// model), evaluate on a KITTI-format folder beside the shadow baseline.
    Vehicles {
        #[command(subcommand)]
        cmd: VehiclesCmd,
    },
    /// Symmetry axes (IVVI): pairs of edge pixels on each row vote for the axis between them.
    Symmetry {
        /// Input image.
        input: PathBuf,
        /// Which pixels vote: vertical or horizontal edges, or the vehicle mode (strong in
        /// one gradient component and weak in the other).
        #[arg(long, value_enum, default_value = "vertical")]
        mode: ModeArg,
        /// Threshold on the response to vertical edges (|Sobel dx|).
        #[arg(long, default_value_t = 100)]
        tv: i32,
        /// Threshold on the response to horizontal edges (|Sobel dy|).
        #[arg(long, default_value_t = 100)]
        th: i32,
        /// Pairs closer than this do not vote, px.
        #[arg(long, default_value_t = 4)]
        dmin: u32,
        /// Pairs this far apart or more do not vote, px.
        #[arg(long, default_value_t = 100)]
        dmax: u32,
        /// Fewest votes of an axis.
        #[arg(long, default_value_t = 50)]
        threshold: u32,
        /// Most axes.
        #[arg(long, default_value_t = 10)]
        max_axes: usize,
        /// Print the axes as JSON: [{"x", "votes", "y_min", "y_max"}], x in px (maybe a half).
        #[arg(long)]
        json: bool,
        /// Plot the column histogram S under the image as a PNG.
        #[arg(long)]
        plot: Option<PathBuf>,
        #[command(flatten)]
        backend: BackendArg,
    },
    /// PISALA floor lines: `detect` on frames, `eval` on the synthetic rig (Tables 1-2 and
    /// the calibration maps).
    Pisala {
        #[command(subcommand)]
        cmd: PisalaCmd,
    },
    /// Benchmark every backend in one run and print a markdown table of MPix/s.
    Bench {
        /// Kernel family (default: all).
        #[arg(long)]
        kernel: Option<String>,
        /// Frame sizes, e.g. 640x480,1280x720 (default: 176x144 to 1920x1080).
        #[arg(long, value_delimiter = ',', value_parser = parse_size)]
        sizes: Vec<(u32, u32)>,
        /// Time budget per measurement, milliseconds.
        #[arg(long, default_value_t = 300)]
        budget_ms: u64,
    },
}

#[derive(Subcommand)]
enum VehiclesCmd {
    /// Vehicles in one frame (a road camera: `--camera camera.json` or the flags of
    /// `vv birdseye`).
    Detect {
        /// Input frame (colour converted as cv2 BGR2GRAY).
        input: PathBuf,
        #[command(flatten)]
        camera: CameraFlags,
        /// The search's seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Most detections.
        #[arg(long, default_value_t = 4)]
        max: usize,
        /// Print the detections as JSON.
        #[arg(long)]
        json: bool,
        /// Draw the boxes over the frame (ego lane white, others grey).
        #[arg(long)]
        draw: Option<PathBuf>,
        #[command(flatten)]
        backend: BackendArg,
    },
    /// Evaluate on a KITTI-format folder (image_2/, label_2/, calib/; the camera 1.65 m up,
    /// level, P2's intrinsics): recall at IoU >= 0.5 and 0.7 of the visible cars and vans,
    /// by box height, false detections a frame, precision, ego lane, beside the shadow
    /// baseline, for the design half (frames < 20) and the report half.
    Eval {
        /// The KITTI folder.
        dir: PathBuf,
        /// Only one half.
        #[arg(long, value_enum)]
        half: Option<VehicleHalfArg>,
        /// Every n-th frame.
        #[arg(long, default_value_t = 1)]
        every: usize,
        /// Print the report half's (or the chosen half's) tallies as JSON.
        #[arg(long)]
        json: bool,
        /// Write every frame with the boxes drawn (truth green, detector magenta with a red
        /// inner line in the ego lane, baseline blue) to this folder.
        #[arg(long)]
        draw: Option<PathBuf>,
        /// Print every missed vehicle and false detection.
        #[arg(long)]
        failures: bool,
        /// The search's seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Energy weights: symmetry, gradient, distance, shadow, shadow contrast, sides,
        /// flat road below (default: the detector's fitted weights).
        #[arg(long, value_delimiter = ',')]
        weights: Option<Vec<f64>>,
        /// Largest energy of a detection (default: the detector's).
        #[arg(long, allow_hyphen_values = true)]
        max_energy: Option<f64>,
        /// Largest energy of a niche's seed (default: the detector's).
        #[arg(long, allow_hyphen_values = true)]
        seed_energy: Option<f64>,
        /// Most niches (default: the detector's).
        #[arg(long)]
        niches: Option<usize>,
        /// Most detections a frame (default: the detector's).
        #[arg(long)]
        max: Option<usize>,
        /// Pyramid levels (default: the detector's).
        #[arg(long)]
        levels: Option<u32>,
        /// Height band of each level's grid, level px (default: the detector's).
        #[arg(long)]
        band: Option<u32>,
        /// The finest pyramid level searched (default: the detector's).
        #[arg(long)]
        finest: Option<u32>,
        #[command(flatten)]
        backend: BackendArg,
    },
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum VehicleHalfArg {
    Design,
    Report,
}

#[derive(Subcommand)]
enum SignsCmd {
    /// Red-border models correlated with the red-enhanced image, then classification
    /// against a database folder (GTSRB format: labels.csv + images).
    Detect {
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
    },
    /// Evaluate the detector and the colour-threshold baseline on labelled scenes (GTSDB
    /// gt.txt): recall at IoU >= 0.5, false detections a frame, precision, top-1, by
    /// category and size, for the design half, the report half and all frames.
    Eval {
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
    },
    /// Write a GTSRB-format database folder (labels.csv + PNG crops) from labelled scenes.
    Db {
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
        #[arg(long, default_value_t = 30)]
        negatives: usize,
        /// Training passes of the learned classifier.
        #[arg(long, default_value_t = 30)]
        epochs: usize,
        /// Its L2 penalty.
        #[arg(long, default_value_t = vehicle_vision::pipelines::signs::linear::TRAIN_LAMBDA)]
        lambda: f64,
        #[command(flatten)]
        backend: BackendArg,
    },
}

/// Overrides of the detector's fitted parameters (to refit them on other data).
#[derive(Args)]
struct SignTuneArgs {
    /// Least correlation of a detection (0..1).
    #[arg(long)]
    threshold: Option<f64>,
    /// Least correlation of a classification (0..1).
    #[arg(long)]
    class_threshold: Option<f64>,
    /// The gate's least red level on the half-resolution map.
    #[arg(long)]
    gate: Option<u8>,
    /// Half-width of the red hue window, OpenCV hue units (2 degrees).
    #[arg(long)]
    hue_window: Option<u8>,
    /// Least HSI saturation of a red pixel.
    #[arg(long)]
    sat_min: Option<u8>,
    /// The suppression's bonus for larger models, score units per octave.
    #[arg(long)]
    size_bonus: Option<f64>,
    /// The Gaussian sigma of the models' borders as a fraction of the side (0: sharp).
    #[arg(long)]
    sigma: Option<f64>,
    /// The red enhancement's colour space (the paper compares the two).
    #[arg(long, value_enum)]
    space: Option<SpaceArg>,
    /// No grey-world white balance before the red enhancement.
    #[arg(long)]
    no_white_balance: bool,
}

#[derive(Clone, Copy, ValueEnum)]
enum SpaceArg {
    Hsi,
    NormalisedRgb,
}

impl SignTuneArgs {
    fn params(&self) -> vehicle_vision::pipelines::signs::SignParams {
        let mut p = vehicle_vision::pipelines::signs::SignParams::default();
        if let Some(v) = self.threshold {
            p.detect_threshold = v;
        }
        if let Some(v) = self.class_threshold {
            p.class_threshold = v;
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
            p.space = match v {
                SpaceArg::Hsi => vehicle_vision::pipelines::signs::RedSpace::Hsi,
                SpaceArg::NormalisedRgb => {
                    vehicle_vision::pipelines::signs::RedSpace::NormalisedRgb
                }
            };
        }
        if self.no_white_balance {
            p.white_balance = false;
        }
        p
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum HalfArg {
    Design,
    Report,
    All,
}

impl HalfArg {
    fn admits(self, file: &str) -> bool {
        use vehicle_vision::pipelines::signs::eval::Half;
        match self {
            HalfArg::All => true,
            HalfArg::Design => Half::of(file) == Half::Design,
            HalfArg::Report => Half::of(file) == Half::Report,
        }
    }
}

#[derive(Subcommand)]
enum PisalaCmd {
    /// Detect the floor line in frames (colour frames are reduced to Y of YCrCb).
    Detect {
        /// Input frames.
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        #[command(flatten)]
        cam: CameraFlags,
        /// Width of the painted line, mm.
        #[arg(long, default_value_t = 25.0)]
        line_width_mm: f64,
        /// Dark lines (the paper's black tape), bright lines, or either.
        #[arg(long, value_enum, default_value = "dark")]
        polarity: PolarityArg,
        /// Print one JSON object a frame.
        #[arg(long)]
        json: bool,
        /// Write an overlay PNG a frame into this folder.
        #[arg(long)]
        draw: Option<PathBuf>,
        #[command(flatten)]
        backend: BackendArg,
    },
    /// Run the paper's evaluation on the synthetic rig and print the tables.
    Eval {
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
    },
}

#[derive(Clone, Copy, ValueEnum)]
enum PolarityArg {
    Dark,
    Bright,
    Either,
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum GeometryArg {
    Low,
    High,
    Both,
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum BoardArg {
    White,
    Grey,
    Both,
}

#[derive(Clone, Copy, ValueEnum)]
enum BorderArg {
    Reflect101,
    Replicate,
}

#[derive(Clone, Copy, ValueEnum)]
enum NormArg {
    L1,
    L2,
}

#[derive(Clone, Copy, ValueEnum)]
enum ModeArg {
    Vertical,
    Horizontal,
    Vehicle,
}

#[derive(Clone, Copy, ValueEnum)]
enum ColorArg {
    Gray,
    Hsv,
    Hsi,
}

/// Draws a segment (Bresenham) in `colour`.
fn parse_pair(s: &str) -> std::result::Result<(f64, f64), String> {
    let (a, b) = s
        .split_once(',')
        .ok_or_else(|| format!("`{s}` is not A,B"))?;
    let p = |v: &str| v.trim().parse::<f64>().map_err(|e| format!("`{v}`: {e}"));
    Ok((p(a)?, p(b)?))
}

/// The Hough grid of `vv hough` and `vv segments`.
#[derive(Args, Clone)]
struct HoughGrid {
    /// Rho resolution, px.
    #[arg(long, default_value_t = 1.0)]
    rho: f64,
    /// Theta resolution, degrees.
    #[arg(long, default_value_t = 1.0)]
    theta_deg: f64,
}

/// The probabilistic subset of `vv hough` and `vv segments`.
#[derive(Args, Clone)]
struct SubsetArgs {
    /// Probabilistic Hough: the fraction of edge pixels that vote, in (0, 1].
    #[arg(long)]
    fraction: Option<f64>,
    /// Seed of the probabilistic subset.
    #[arg(long, default_value_t = 1)]
    seed: u32,
}

impl HoughGrid {
    fn params(&self, threshold: u32, max_lines: usize) -> vehicle_vision::hough::HoughParams {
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
    fn subset(&self) -> Option<vehicle_vision::hough::Subset> {
        self.fraction.map(|fraction| vehicle_vision::hough::Subset {
            seed: self.seed,
            fraction,
        })
    }
}

/// The input of the edge-map commands (hough, segments, distance).
#[derive(Args, Clone)]
struct EdgeArgs {
    /// Input image (an edge map with --edges).
    input: PathBuf,
    /// The input is already an edge map (non-zero pixels are edge pixels).
    #[arg(long)]
    edges: bool,
    /// Canny thresholds low,high for the edge map.
    #[arg(long, value_parser = parse_pair, default_value = "50,150")]
    canny: (f64, f64),
}

impl EdgeArgs {
    /// Records the edge map of the uploaded input `i`: itself with `--edges`, else its Canny
    /// edges.
    fn record(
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

    /// The edge map of `img` left on `ctx`'s device: one submission, nothing read back.
    fn on_device(&self, ctx: &Context, img: &Image<u8>) -> Result<vehicle_vision::DeviceImage> {
        let mut rec = ctx.recorder();
        let i = rec.upload(img)?;
        let e = self.record(&mut rec, &i)?;
        rec.submit()?;
        Ok(e)
    }
}

#[derive(Args, Clone)]
struct CameraFlags {
    /// Camera JSON (see above); overrides the camera flags.
    #[arg(long)]
    camera: Option<PathBuf>,
    /// Focal length x, px.
    #[arg(long)]
    fx: Option<f64>,
    /// Focal length y, px.
    #[arg(long)]
    fy: Option<f64>,
    /// Principal point x, px (default: image centre).
    #[arg(long)]
    cx: Option<f64>,
    /// Principal point y, px (default: image centre).
    #[arg(long)]
    cy: Option<f64>,
    /// Camera height above the ground, m.
    #[arg(long)]
    height: Option<f64>,
    /// Pitch (down), degrees.
    #[arg(long, allow_hyphen_values = true)]
    pitch_deg: Option<f64>,
    /// Yaw (left), degrees.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    yaw_deg: f64,
    /// Roll, degrees.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    roll_deg: f64,
}

impl CameraFlags {
    /// The camera of `--camera` or the flags, for `w` x `h` frames.
    fn camera(&self, w: u32, h: u32) -> Result<vehicle_vision::camera::Camera> {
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

fn parse_triple(s: &str) -> std::result::Result<[u8; 3], String> {
    let v: Vec<u8> = s
        .split(',')
        .map(|x| x.trim().parse::<u8>().map_err(|e| format!("`{x}`: {e}")))
        .collect::<std::result::Result<_, _>>()?;
    v.try_into()
        .map_err(|_| format!("`{s}` is not three values A,B,C"))
}

/// An image a subcommand writes.
trait SaveImage {
    fn save_to(&self, path: &std::path::Path) -> Result<()>;
}

impl SaveImage for Image<u8> {
    fn save_to(&self, path: &std::path::Path) -> Result<()> {
        self.save(path)
    }
}

impl SaveImage for Image<[u8; 3]> {
    fn save_to(&self, path: &std::path::Path) -> Result<()> {
        self.save(path)
    }
}

/// The common shape of the image subcommands: open the backend, run `f` on `img` (timed),
/// write the result, report.
fn image_command<I: vehicle_vision::Pixel, O: SaveImage>(
    backend: &BackendArg,
    img: &Image<I>,
    output: &std::path::Path,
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

fn done(what: &str, img: (u32, u32), t: Duration, out: &std::path::Path) {
    eprintln!(
        "{what}: {}x{} in {:.2} ms -> {}",
        img.0,
        img.1,
        ms(t),
        out.display()
    );
}

fn parse_size(s: &str) -> std::result::Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("`{s}` is not WxH"))?;
    let p = |v: &str| v.trim().parse::<u32>().map_err(|e| format!("`{v}`: {e}"));
    Ok((p(w)?, p(h)?))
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

fn context(b: &BackendArg) -> Result<Context> {
    let ctx = Context::new(b.backend)?;
    if b.backend != Backend::Auto {
        // Auto logs its choice itself.
        eprintln!("adapter: {}", ctx.adapter_info());
    }
    Ok(ctx)
}

fn run(cli: Cli) -> Result<()> {
    match cli.cmd {
        Cmd::Info { backend } => {
            println!("adapters (best first):");
            for a in Context::adapters(Backend::Auto) {
                println!("  {a}");
            }
            let ctx = Context::new(backend.backend)?;
            println!(
                "chosen for --backend {}: {}",
                backend.backend,
                ctx.adapter_info()
            );
            Ok(())
        }
        Cmd::Morph {
            op,
            shape,
            size,
            iterations,
            input,
            output,
            backend,
        } => {
            let img = Image::<u8>::open(&input)?;
            let se = StructuringElement {
                shape: match shape {
                    ShapeArg::Rect => Shape::Rect,
                    ShapeArg::Cross => Shape::Cross,
                },
                width: size.0,
                height: size.1,
            };
            let op = match op {
                OpArg::Erode => MorphOp::Erode,
                OpArg::Dilate => MorphOp::Dilate,
                OpArg::Open => MorphOp::Open,
                OpArg::Close => MorphOp::Close,
                OpArg::Tophat => MorphOp::TopHat,
                OpArg::Blackhat => MorphOp::BlackHat,
                OpArg::Gradient => MorphOp::Gradient,
            };
            image_command(
                &backend,
                &img,
                &output,
                &format!("{op:?} {se:?} x{iterations}"),
                |ctx, img| vehicle_vision::morphology::morphology(ctx, img, op, se, iterations),
            )
        }
        Cmd::Bgcomp {
            input,
            output,
            n_small,
            n_large,
            repeat,
            backend,
        } => {
            let ctx = context(&backend)?;
            let (img, what) = match &input {
                Some(p) => (Image::<u8>::open(p)?, p.display().to_string()),
                None => (
                    vehicle_vision::cpu::synthetic::floor_line_frame(176, 144, 1)?.image,
                    "built-in synthetic floor-line frame".to_string(),
                ),
            };
            let params = BackgroundParams {
                n_small,
                n_large,
                repeat,
            };
            // The first call compiles the pipelines; report a warm call too.
            let t = Instant::now();
            let out = vehicle_vision::morphology::background_compensation(&ctx, &img, &params)?;
            let first = t.elapsed();
            let t = Instant::now();
            vehicle_vision::morphology::background_compensation(&ctx, &img, &params)?;
            let warm = t.elapsed();
            out.save(&output)?;
            println!(
                "background compensation of {what} ({}x{}) on {}: {:.2} ms per frame, upload and download included (first call {:.2} ms{}) -> {}",
                img.width(),
                img.height(),
                ctx.adapter_info(),
                ms(warm),
                ms(first),
                if ctx.is_gpu() { ", with pipeline compilation" } else { "" },
                output.display()
            );
            Ok(())
        }
        Cmd::Blur {
            input,
            output,
            ksize,
            sigma,
            backend,
        } => image_command(
            &backend,
            &Image::<u8>::open(&input)?,
            &output,
            &format!("blur {ksize}x{ksize} sigma {sigma}"),
            |ctx, img| vehicle_vision::filter::gaussian_blur(ctx, img, ksize, sigma),
        ),
        Cmd::Pyramid {
            input,
            output,
            levels,
            backend,
        } => {
            let ctx = context(&backend)?;
            let img = Image::<u8>::open(&input)?;
            let t = Instant::now();
            let pyr = vehicle_vision::filter::pyramid(&ctx, &img, levels)?;
            let dt = t.elapsed();
            let stem = output.with_extension("");
            for (i, level) in pyr.iter().enumerate() {
                let p = PathBuf::from(format!("{}_{i}.png", stem.display()));
                level.save(&p)?;
                eprintln!(
                    "level {i}: {}x{} -> {}",
                    level.width(),
                    level.height(),
                    p.display()
                );
            }
            done(
                &format!("pyramid of {levels} levels"),
                img.dimensions(),
                dt,
                &output,
            );
            Ok(())
        }
        Cmd::Sobel {
            input,
            output,
            dx,
            dy,
            border,
            magnitude,
            raw16,
            backend,
        } => {
            let ctx = context(&backend)?;
            let img = Image::<u8>::open(&input)?;
            let border = match border {
                BorderArg::Reflect101 => Border::Reflect101,
                BorderArg::Replicate => Border::Replicate,
            };
            let t = Instant::now();
            let values: Vec<i32> = match magnitude {
                None => vehicle_vision::filter::sobel(&ctx, &img, dx, dy, 3, border)?
                    .into_vec()
                    .into_iter()
                    .map(i32::from)
                    .collect(),
                Some(n) => {
                    let gx = vehicle_vision::filter::sobel(&ctx, &img, 1, 0, 3, border)?;
                    let gy = vehicle_vision::filter::sobel(&ctx, &img, 0, 1, 3, border)?;
                    let norm = match n {
                        NormArg::L1 => Norm::L1,
                        NormArg::L2 => Norm::L2,
                    };
                    vehicle_vision::filter::magnitude_u16(&ctx, &gx, &gy, norm)?
                        .into_vec()
                        .into_iter()
                        .map(i32::from)
                        .collect()
                }
            };
            let dt = t.elapsed();
            let (w, h) = img.dimensions();
            if raw16 {
                let data = values
                    .iter()
                    .map(|&v| (v + 32768).clamp(0, 65535) as u16)
                    .collect();
                let img16 = Image::<u16>::from_vec(w, h, data)?;
                image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from(&img16)
                    .save(&output)
                    .map_err(|e| Error::Io(format!("{}: {e}", output.display())))?;
            } else {
                let data = values
                    .iter()
                    .map(|&v| v.unsigned_abs().min(255) as u8)
                    .collect();
                Image::<u8>::from_vec(w, h, data)?.save(&output)?;
            }
            done("sobel", (w, h), dt, &output);
            Ok(())
        }
        Cmd::Canny {
            input,
            output,
            low,
            high,
            l2,
            blur,
            backend,
        } => {
            let ctx = context(&backend)?;
            let img = Image::<u8>::open(&input)?;
            let t = Instant::now();
            let out = match blur {
                Some(k) => vehicle_vision::canny::blur_canny(&ctx, &img, k, low, high, l2)?,
                None => vehicle_vision::canny::canny(&ctx, &img, low, high, l2)?,
            };
            let dt = t.elapsed();
            out.save(&output)?;
            let edges = out.as_slice().iter().filter(|&&v| v != 0).count();
            done(
                &format!(
                    "canny {low}/{high}{} ({edges} edge pixels)",
                    if l2 { " L2" } else { "" }
                ),
                img.dimensions(),
                dt,
                &output,
            );
            Ok(())
        }
        Cmd::Color {
            to,
            input,
            output,
            backend,
        } => {
            let img = Image::open_rgb(&input)?;
            match to {
                ColorArg::Gray => image_command(
                    &backend,
                    &img,
                    &output,
                    "to gray",
                    vehicle_vision::color::to_gray,
                ),
                ColorArg::Hsv => image_command(
                    &backend,
                    &img,
                    &output,
                    "to HSV",
                    vehicle_vision::color::to_hsv,
                ),
                ColorArg::Hsi => image_command(
                    &backend,
                    &img,
                    &output,
                    "to HSI",
                    vehicle_vision::color::to_hsi,
                ),
            }
        }
        Cmd::Mask {
            hsv_min,
            hsv_max,
            input,
            output,
            backend,
        } => image_command(
            &backend,
            &Image::open_rgb(&input)?,
            &output,
            "HSV mask",
            |ctx, img| {
                ctx.run::<[u8; 3], u8>(img, |r, i| {
                    let hsv = r.to_hsv(i)?;
                    r.in_range(&hsv, hsv_min, hsv_max)
                })
            },
        ),
        Cmd::Red {
            input,
            output,
            hue_window,
            sat_min,
            backend,
        } => {
            let params = RedParams {
                hue_window,
                sat_min,
            };
            image_command(
                &backend,
                &Image::open_rgb(&input)?,
                &output,
                "red enhancement",
                |ctx, img| vehicle_vision::color::red_enhance(ctx, img, params),
            )
        }
        Cmd::Achromatic {
            input,
            output,
            threshold,
            backend,
        } => image_command(
            &backend,
            &Image::open_rgb(&input)?,
            &output,
            "achromatic mask",
            |ctx, img| vehicle_vision::color::achromatic_mask(ctx, img, threshold),
        ),
        Cmd::Birdseye {
            input,
            output,
            cam,
            x_range,
            y_range,
            m_per_px,
            backend,
        } => {
            let ctx = context(&backend)?;
            let img = Image::<u8>::open(&input)?;
            let (w, h) = img.dimensions();
            let cam = cam.camera(w, h)?;
            let region = vehicle_vision::remap::BirdseyeRegion {
                x_min: x_range.0,
                x_max: x_range.1,
                y_min: y_range.0,
                y_max: y_range.1,
                m_per_px,
            };
            let t = Instant::now();
            let map = vehicle_vision::remap::birdseye_map(&cam, &region)?;
            let build = t.elapsed();
            let dmap = ctx.upload_map(&map)?;
            let t = Instant::now();
            let out = ctx.run::<u8, u8>(&img, |r, i| r.birdseye(i, &dmap))?;
            let dt = t.elapsed();
            out.save(&output)?;
            eprintln!(
                "map built in {:.2} ms ({}x{})",
                ms(build),
                map.width(),
                map.height()
            );
            done("bird's-eye view", (w, h), dt, &output);
            Ok(())
        }
        Cmd::Hough {
            edge_args,
            grid,
            threshold,
            max_lines,
            nms_radius,
            subset,
            json,
            accumulator,
            backend,
        } => {
            let ctx = context(&backend)?;
            let img = Image::<u8>::open(&edge_args.input)?;
            let t = Instant::now();
            let edge_map = edge_args.on_device(&ctx, &img)?;
            let params = vehicle_vision::hough::HoughParams {
                nms_radius,
                ..grid.params(threshold, max_lines)
            };
            let subset = subset.subset();
            let (lines, acc) =
                vehicle_vision::hough::hough_lines_on(&ctx, &edge_map, &params, subset.as_ref())?;
            let dt = t.elapsed();
            if let Some(p) = accumulator {
                let acc = ctx.download::<u32>(&acc)?;
                let max = acc.as_slice().iter().copied().max().unwrap_or(0).max(1);
                let data = acc
                    .as_slice()
                    .iter()
                    .map(|&v| (v as u64 * 255 / max as u64) as u8)
                    .collect();
                Image::<u8>::from_vec(acc.width(), acc.height(), data)?.save(&p)?;
            }
            if json {
                let v: Vec<serde_json::Value> = lines
                    .iter()
                    .map(|l| serde_json::json!({"rho": l.rho, "theta": l.theta, "votes": l.votes}))
                    .collect();
                println!("{}", serde_json::Value::Array(v));
            } else {
                for l in &lines {
                    println!(
                        "rho {:8.1} px  theta {:7.2} deg  votes {}",
                        l.rho,
                        l.theta.to_degrees(),
                        l.votes
                    );
                }
            }
            eprintln!("{} lines in {:.2} ms", lines.len(), ms(dt));
            Ok(())
        }
        Cmd::Segments {
            edge_args,
            grid,
            threshold,
            max_lines,
            min_line_length,
            max_line_gap,
            subset,
            json,
            draw,
            backend,
        } => {
            use vehicle_vision::hough::SegmentParams;
            let ctx = context(&backend)?;
            let rgb = Image::<[u8; 3]>::open_rgb(&edge_args.input)?;
            let img = Image::<u8>::open(&edge_args.input)?;
            let t = Instant::now();
            let edge_map = edge_args.on_device(&ctx, &img)?;
            let sp = SegmentParams::new(
                grid.params(threshold, max_lines),
                min_line_length,
                max_line_gap,
            );
            let subset = subset.subset();
            let segs =
                vehicle_vision::hough::hough_segments_on(&ctx, &edge_map, &sp, subset.as_ref())?;
            let dt = t.elapsed();
            if json {
                let v: Vec<serde_json::Value> = segs
                    .iter()
                    .map(|s| serde_json::json!({"x1": s.x1, "y1": s.y1, "x2": s.x2, "y2": s.y2, "votes": s.votes}))
                    .collect();
                println!("{}", serde_json::Value::Array(v));
            } else {
                for s in &segs {
                    println!(
                        "({}, {}) - ({}, {})  votes {}",
                        s.x1, s.y1, s.x2, s.y2, s.votes
                    );
                }
            }
            if let Some(p) = draw {
                let mut out = rgb;
                for s in &segs {
                    out.draw_line(
                        (s.x1 as i64, s.y1 as i64),
                        (s.x2 as i64, s.y2 as i64),
                        [255, 0, 0],
                    );
                }
                out.save(&p)?;
            }
            eprintln!("{} segments in {:.2} ms", segs.len(), ms(dt));
            Ok(())
        }
        Cmd::Distance {
            edge_args,
            output,
            lut_dmax,
            chamfer,
            backend,
        } => {
            let img = Image::<u8>::open(&edge_args.input)?;
            // The edge map and the transform in one submission; only the result comes back.
            image_command(&backend, &img, &output, "distance transform", |ctx, img| {
                if chamfer {
                    let c = ctx.run::<u8, u32>(img, |r, i| {
                        let e = edge_args.record(r, i)?;
                        r.chamfer_transform(&e)
                    })?;
                    let px = c
                        .as_slice()
                        .iter()
                        .map(|&v| (v / 3).min(255) as u8)
                        .collect();
                    return Image::from_vec(c.width(), c.height(), px);
                }
                match lut_dmax {
                    Some(d) => {
                        let lut = vehicle_vision::distance::DistanceLut::new(d)?;
                        ctx.run::<u8, u8>(img, |r, i| {
                            let e = edge_args.record(r, i)?;
                            let d2 = r.distance_transform(&e)?;
                            r.distance_emphasis(&d2, &lut)
                        })
                    }
                    None => {
                        let d2 = ctx.run::<u8, u32>(img, |r, i| {
                            let e = edge_args.record(r, i)?;
                            r.distance_transform(&e)
                        })?;
                        let px = d2
                            .as_slice()
                            .iter()
                            .map(|&v| vehicle_vision::filter::isqrt(v).min(255) as u8)
                            .collect();
                        Image::from_vec(d2.width(), d2.height(), px)
                    }
                }
            })
        }
        Cmd::Stereo {
            left,
            right,
            output,
            bm,
            color,
            gt,
            gt_scale,
            json,
            backend,
        } => {
            use vehicle_vision::stereo;
            let ctx = context(&backend)?;
            let l = open_cv_gray(&left)?;
            let r = open_cv_gray(&right)?;
            let p = bm.params();
            let t = Instant::now();
            let d = stereo::stereo_bm(&ctx, &l, &r, &p)?;
            let ms = t.elapsed().as_secs_f64() * 1e3;
            let bits: Vec<u16> = d.as_slice().iter().map(|&v| v as u16).collect();
            image::ImageBuffer::<image::Luma<u16>, _>::from_raw(d.width(), d.height(), bits)
                .expect("buffer of the image's size")
                .save(&output)
                .map_err(|e| Error::Io(format!("{}: {e}", output.display())))?;
            if let Some(c) = color {
                stereo::false_colour(&d, &p).save(&c)?;
            }
            let valid: Vec<i16> = d
                .as_slice()
                .iter()
                .copied()
                .filter(|&v| v != p.invalid_value())
                .collect();
            let n = d.as_slice().len();
            let mut stats = serde_json::json!({
                "width": d.width(), "height": d.height(),
                "adapter": ctx.adapter_info().to_string(),
                "ms": ms,
                "valid_fraction": valid.len() as f64 / n as f64,
                "min_disparity_px": valid.iter().min().map(|&v| v as f64 / 16.0),
                "max_disparity_px": valid.iter().max().map(|&v| v as f64 / 16.0),
            });
            if let Some(g) = gt {
                let gt = Image::<u8>::open(&g)?;
                let e = stereo::disparity_errors(&d, &gt, gt_scale, p.invalid_value())?;
                stats["known"] = e.known.into();
                stats["invalid_fraction_of_known"] = e.invalid.into();
                stats["bad1"] = e.bad1.into();
                stats["bad2"] = e.bad2.into();
                stats["mean_abs_px"] = e.mean_abs.into();
            }
            if json {
                println!("{stats}");
            } else {
                println!(
                    "{}x{} in {ms:.1} ms on {}: {:.1} % valid",
                    d.width(),
                    d.height(),
                    ctx.adapter_info(),
                    100.0 * valid.len() as f64 / n as f64
                );
                if stats.get("bad2").is_some() {
                    println!(
                        "vs ground truth ({} known px): invalid {:.1} %, bad-1.0 {:.2} %, bad-2.0 {:.2} %, mean |e| {:.2} px",
                        stats["known"],
                        100.0 * stats["invalid_fraction_of_known"].as_f64().unwrap(),
                        100.0 * stats["bad1"].as_f64().unwrap(),
                        100.0 * stats["bad2"].as_f64().unwrap(),
                        stats["mean_abs_px"].as_f64().unwrap()
                    );
                }
            }
            Ok(())
        }
        Cmd::Match {
            input,
            template,
            method,
            mask,
            output,
            threshold,
            max,
            nms,
            json,
            backend,
        } => {
            use vehicle_vision::correlation::{self as corr, SCORE_ONE};
            let ctx = context(&backend)?;
            let img = open_cv_gray(&input)?;
            let templ = open_cv_gray(&template)?;
            let mask = mask.map(|m| Image::<u8>::open(&m)).transpose()?;
            let m = method.method();
            let t = Instant::now();
            let score = corr::match_template(&ctx, &img, &templ, m, mask.as_ref())?;
            let ms = t.elapsed().as_secs_f64() * 1e3;
            let thr = match threshold {
                Some(v) if !v.is_finite() => {
                    return Err(Error::invalid("threshold", "must be finite"));
                }
                Some(v) if m.is_normed() => (v * SCORE_ONE as f64).round() as i32,
                Some(v) => v.round().clamp(i32::MIN as f64, i32::MAX as f64) as i32,
                None if m.lower_is_better() => i32::MAX,
                None => i32::MIN,
            };
            let peaks = corr::find_peaks(&score, m, thr, nms, max);
            if json {
                let v: Vec<serde_json::Value> = peaks
                    .iter()
                    .map(|p| serde_json::json!({"x": p.x, "y": p.y, "score": m.to_f64(p.score)}))
                    .collect();
                println!("{}", serde_json::Value::Array(v));
            } else {
                println!(
                    "{}x{} scores in {ms:.1} ms on {}",
                    score.width(),
                    score.height(),
                    ctx.adapter_info()
                );
                for p in &peaks {
                    println!("peak at ({}, {}) score {:.5}", p.x, p.y, m.to_f64(p.score));
                }
            }
            if let Some(o) = output {
                let (lo, hi) = if m.is_normed() {
                    (-(SCORE_ONE as i64), SCORE_ONE as i64)
                } else {
                    let s = score.as_slice();
                    (
                        *s.iter().min().unwrap() as i64,
                        (*s.iter().max().unwrap() as i64).max(*s.iter().min().unwrap() as i64 + 1),
                    )
                };
                let out = Image::from_fn(score.width(), score.height(), |x, y| {
                    let v = score.get(x, y).unwrap() as i64;
                    let mut t = ((v - lo) * 255 / (hi - lo)).clamp(0, 255) as u8;
                    if m.lower_is_better() {
                        t = 255 - t;
                    }
                    t
                })?;
                out.save(&o)?;
            }
            Ok(())
        }
        Cmd::Signs { cmd } => signs(cmd),
        Cmd::Vehicles { cmd } => vehicles(cmd),
        Cmd::Symmetry {
            input,
            mode,
            tv,
            th,
            dmin,
            dmax,
            threshold,
            max_axes,
            json,
            plot,
            backend,
        } => {
            use vehicle_vision::symmetry::{EdgeKind, Selection, SymmetryParams};
            let ctx = context(&backend)?;
            let img = Image::<u8>::open(&input)?;
            let t = Instant::now();
            let gv = vehicle_vision::filter::sobel(&ctx, &img, 1, 0, 3, Border::Reflect101)?;
            let gh = vehicle_vision::filter::sobel(&ctx, &img, 0, 1, 3, Border::Reflect101)?;
            let p = SymmetryParams {
                mode: match mode {
                    ModeArg::Vertical => Selection::Vertical,
                    ModeArg::Horizontal => Selection::Horizontal,
                    ModeArg::Vehicle => Selection::Vehicle,
                },
                kind: if matches!(mode, ModeArg::Horizontal) {
                    EdgeKind::Horizontal
                } else {
                    EdgeKind::Vertical
                },
                tv,
                th,
                d_min: dmin,
                d_max: dmax,
            };
            let (axes, s) = vehicle_vision::symmetry::symmetry_axes(
                &ctx, &gv, &gh, &p, None, threshold, 4, max_axes,
            )?;
            let dt = t.elapsed();
            if json {
                let v: Vec<serde_json::Value> = axes
                    .iter()
                    .map(|a| serde_json::json!({"x": a.x, "votes": a.votes, "y_min": a.y_min, "y_max": a.y_max}))
                    .collect();
                println!("{}", serde_json::Value::Array(v));
            } else {
                for a in &axes {
                    println!(
                        "axis x {:7.1} px  votes {:6}  rows {}..={}",
                        a.x, a.votes, a.y_min, a.y_max
                    );
                }
            }
            if let Some(path) = plot {
                // The image on top, the histogram (one column per pixel, two bins each) below.
                let (w, h) = img.dimensions();
                let ph = 120u32;
                let max = s.iter().copied().max().unwrap_or(0).max(1) as u64;
                let out = Image::from_fn(w, h + ph, |x, y| {
                    if y < h {
                        return img.get(x, y).unwrap();
                    }
                    let k = (2 * x) as usize;
                    let v = s
                        .get(k)
                        .copied()
                        .unwrap_or(0)
                        .max(s.get(k + 1).copied().unwrap_or(0)) as u64;
                    let bar = (v * ph as u64 / max) as u32;
                    if h + ph - 1 - y < bar {
                        255
                    } else {
                        0
                    }
                })?;
                out.save(&path)?;
            }
            eprintln!("{} axes in {:.2} ms", axes.len(), ms(dt));
            Ok(())
        }
        Cmd::Pisala { cmd } => pisala(cmd),
        Cmd::Bench {
            kernel,
            sizes,
            budget_ms,
        } => bench_table(kernel.as_deref(), &sizes, Duration::from_millis(budget_ms)),
    }
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn bench_table(kernel: Option<&str>, sizes: &[(u32, u32)], budget: Duration) -> Result<()> {
    if let Some(k) = kernel {
        if !bench::FAMILIES.iter().any(|(f, _)| *f == k) {
            let names: Vec<&str> = bench::FAMILIES.iter().map(|(f, _)| *f).collect();
            return Err(Error::invalid(
                "kernel",
                format!("`{k}` has no bench cases; families: {}", names.join(", ")),
            ));
        }
    }
    let mut backends: Vec<(String, Context)> = Vec::new();
    for b in [Backend::Vulkan, Backend::Gl] {
        match Context::new(b) {
            Ok(c) => backends.push((format!("{b}"), c)),
            Err(e) => eprintln!("{b}: not measured ({e})"),
        }
    }
    backends.push(("cpu-ref".into(), Context::cpu()));
    println!("Adapters:");
    for (n, c) in &backends {
        println!("- {n}: {}", c.adapter_info());
    }
    println!();
    let peer = cfg!(feature = "peers");
    if !peer {
        eprintln!("peer columns need `--features peers` (imageproc)");
    }
    let mut header = String::from("| case | size |");
    let mut rule = String::from("|---|---|");
    for (n, _) in &backends {
        header += &format!(" {n} MPix/s (ms) |");
        rule += "---:|";
    }
    if peer {
        header += " imageproc MPix/s (ms) |";
        rule += "---:|";
    }
    for (n, _) in backends.iter().filter(|(n, _)| n != "cpu-ref") {
        header += &format!(" {n}/cpu-ref |");
        rule += "---:|";
    }
    if peer {
        header += " cpu-ref/imageproc |";
        rule += "---:|";
    }
    for (n, _) in backends.iter().filter(|(n, _)| n != "cpu-ref") {
        header += &format!(" {n} upload / download ms |");
        rule += "---:|";
    }
    println!("{header}\n{rule}");
    let cell = |px: u64, t: Duration| format!("{:.0} ({:.3})", bench::mpix_per_s(px, t), ms(t));
    for case in bench::cases(kernel) {
        if !sizes.is_empty() && !sizes.contains(&(case.width, case.height)) {
            continue;
        }
        let mut row = format!("| {} | {}x{} |", case.name, case.width, case.height);
        let mut times = Vec::new();
        for (_, ctx) in &backends {
            let t = bench::time_on(ctx, &case, budget)?;
            row += &format!(" {} |", cell(case.pixels(), t.kernel));
            times.push(t);
        }
        let cpu_t = times.last().unwrap().kernel;
        #[cfg(feature = "peers")]
        let peer_t = {
            match bench::peers::prepare(&case.op).zip(bench::peers::input(&case.input())) {
                Some((f, g)) => {
                    let t = bench::time_median(budget, || {
                        f(std::hint::black_box(&g));
                        Ok(())
                    })?;
                    row += &format!(" {} |", cell(case.pixels(), t));
                    Some(t)
                }
                None => {
                    row += " n/a |";
                    None
                }
            }
        };
        for t in &times[..times.len() - 1] {
            row += &format!(" {:.2} |", cpu_t.as_secs_f64() / t.kernel.as_secs_f64());
        }
        #[cfg(feature = "peers")]
        match peer_t {
            Some(p) => row += &format!(" {:.2} |", p.as_secs_f64() / cpu_t.as_secs_f64()),
            None => row += " n/a |",
        }
        for t in &times[..times.len() - 1] {
            row += &format!(" {:.3} / {:.3} |", ms(t.upload), ms(t.download));
        }
        println!("{row}");
    }
    for case in bench::cases(kernel) {
        if !sizes.is_empty() && !sizes.contains(&(case.width, case.height)) {
            continue;
        }
        if case.build_map()?.is_some() {
            let t = bench::time_median(budget, || case.build_map().map(drop))?;
            println!(
                "\nMap build for {} from {}x{} (host, once per calibration): {:.3} ms",
                case.name,
                case.width,
                case.height,
                ms(t)
            );
        }
    }
    println!(
        "\nMPix/s = frame pixels / median kernel time (record + submit + wait; data on the device). \
         Ratios > 1 mean the first is faster. Single run on one machine; compare within a run."
    );
    Ok(())
}

fn line_json(l: &Option<vehicle_vision::pipelines::pisala::Line>) -> serde_json::Value {
    match l {
        None => serde_json::Value::Null,
        Some(l) => serde_json::json!({
            "x1": l.x1, "y1": l.y1, "x2": l.x2, "y2": l.y2,
            "rho_mm": l.rho_mm, "phi_deg": l.phi_deg,
        }),
    }
}

fn vehicles(cmd: VehiclesCmd) -> Result<()> {
    use vehicle_vision::pipelines::vehicles::eval::{kitti_camera, load_kitti, table, Half, Tally};
    use vehicle_vision::pipelines::vehicles::{baseline, detect_vehicles, VehicleParams};
    match cmd {
        VehiclesCmd::Detect {
            input,
            camera,
            seed,
            max,
            json,
            draw,
            backend,
        } => {
            use vehicle_vision::pipelines::vehicles::{detect_vehicles, VehicleParams};
            let ctx = context(&backend)?;
            let img = open_cv_gray(&input)?;
            let cam = camera.camera(img.width(), img.height())?;
            let p = VehicleParams {
                seed,
                max_vehicles: max,
                ..Default::default()
            };
            let t = Instant::now();
            let found = detect_vehicles(&ctx, &img, &cam, &p)?;
            let ms = t.elapsed().as_secs_f64() * 1e3;
            if json {
                let v: Vec<serde_json::Value> = found
                    .iter()
                    .map(|d| {
                        let m = d.model;
                        serde_json::json!({
                            "box": [d.bbox.0, d.bbox.1, d.bbox.2, d.bbox.3],
                            "model": {"x": m.x, "y": m.y, "w": m.w, "h": m.h, "t": m.t, "m": m.m, "roof": m.roof},
                            "energy": d.energy, "confidence": d.confidence, "ego_lane": d.in_ego_lane,
                        })
                    })
                    .collect();
                println!("{}", serde_json::Value::Array(v));
            } else {
                println!(
                    "{} vehicles in {ms:.1} ms on {}",
                    found.len(),
                    ctx.adapter_info()
                );
                for d in &found {
                    println!(
                        "box {:?} energy {:.3} confidence {:.3}{}",
                        d.bbox,
                        d.energy,
                        d.confidence,
                        if d.in_ego_lane { " (ego lane)" } else { "" }
                    );
                }
            }
            if let Some(p) = draw {
                let mut out = img.clone();
                for d in &found {
                    out.draw_rect(d.bbox, if d.in_ego_lane { 255 } else { 160 });
                }
                out.save(&p)?;
            }
            Ok(())
        }
        VehiclesCmd::Eval {
            dir,
            half,
            every,
            json,
            draw,
            failures,
            seed,
            weights,
            max_energy,
            seed_energy,
            niches,
            max,
            levels,
            band,
            finest,
            backend,
        } => {
            let ctx = context(&backend)?;
            if every == 0 {
                return Err(Error::invalid("every", "must be at least 1"));
            }
            let frames: Vec<_> = load_kitti(&dir)?
                .into_iter()
                .filter(|f| match half {
                    Some(VehicleHalfArg::Design) => f.half() == Half::Design,
                    Some(VehicleHalfArg::Report) => f.half() == Half::Report,
                    None => true,
                })
                .step_by(every)
                .collect();
            if let Some(d) = &draw {
                std::fs::create_dir_all(d)
                    .map_err(|e| Error::Io(format!("{}: {e}", d.display())))?;
            }
            let mut p = VehicleParams {
                seed,
                ..Default::default()
            };
            if let Some(w) = weights {
                if w.len() != 6 {
                    return Err(Error::invalid("weights", "six comma-separated numbers"));
                }
                p.weights = vehicle_vision::energy::Weights {
                    k_sim: w[0],
                    k_grad: w[1],
                    k_dist: w[2],
                    k_shadow: w[3],
                    k_contrast: w[4],
                    k_sides: w[5],
                };
            }
            p.max_energy = max_energy.unwrap_or(p.max_energy);
            p.seed_energy = seed_energy.unwrap_or(p.seed_energy);
            p.niches = niches.unwrap_or(p.niches);
            p.max_vehicles = max.unwrap_or(p.max_vehicles);
            p.levels = levels.unwrap_or(p.levels);
            p.band_px = band.unwrap_or(p.band_px);
            p.finest_level = finest.unwrap_or(p.finest_level);
            let bp = baseline::BaselineParams::default();
            // [design, report] x [detector, baseline]
            let mut tallies = vec![vec![Tally::default(); 2]; 2];
            let (mut t_det, mut t_base) = (0.0, 0.0);
            for f in &frames {
                let rgb = Image::<[u8; 3]>::open_rgb(&f.image)?;
                let gray = vehicle_vision::cpu::color::to_gray(&rgb)?;
                let cam = kitti_camera(f.intrinsics, gray.width(), gray.height());
                let t = Instant::now();
                let found = detect_vehicles(&ctx, &gray, &cam, &p)?;
                t_det += t.elapsed().as_secs_f64();
                let t = Instant::now();
                let bfound = baseline::detect(&gray, &cam, &bp)?;
                t_base += t.elapsed().as_secs_f64();
                let dets: Vec<_> = found.iter().map(|d| (d.bbox, d.in_ego_lane)).collect();
                let bdets: Vec<_> = bfound.iter().map(|d| (d.0, false)).collect();
                let h = (f.half() == Half::Report) as usize;
                for (m, d) in [(0, &dets), (1, &bdets)] {
                    let before = tallies[h][m].clone();
                    tallies[h][m].add(&f.objects, d, &cam);
                    if failures {
                        let now = &tallies[h][m];
                        println!(
                            "{:06} {}: {} visible, {} found, {} false of {} detections {:?}",
                            f.number,
                            ["detector", "baseline"][m],
                            now.vehicles - before.vehicles,
                            now.found - before.found,
                            now.false_detections - before.false_detections,
                            d.len(),
                            d.iter().map(|x| x.0).collect::<Vec<_>>()
                        );
                    }
                }
                if let Some(dir) = &draw {
                    let mut out = rgb.clone();
                    for o in f.objects.iter().filter(|o| o.is_visible()) {
                        let b = o.pixel_box();
                        out.draw_rect(
                            (
                                b.0.saturating_sub(1),
                                b.1.saturating_sub(1),
                                b.2 + 1,
                                b.3 + 1,
                            ),
                            [0, 255, 0],
                        );
                    }
                    for b in &bdets {
                        out.draw_rect(b.0, [60, 120, 255]);
                    }
                    for d in &found {
                        let b = d.bbox;
                        out.draw_rect(b, [255, 0, 255]);
                        out.draw_rect(
                            (
                                b.0 + 1,
                                b.1 + 1,
                                b.2.saturating_sub(1).max(b.0 + 2),
                                b.3.saturating_sub(1).max(b.1 + 2),
                            ),
                            if d.in_ego_lane {
                                [255, 0, 0]
                            } else {
                                [255, 0, 255]
                            },
                        );
                    }
                    out.save(dir.join(format!("{:06}.png", f.number)))?;
                }
            }
            if json {
                let h = match half {
                    Some(VehicleHalfArg::Design) => 0,
                    _ => 1,
                };
                println!(
                    "{}",
                    serde_json::json!({
                        "detector": tallies[h][0].to_json(),
                        "baseline": tallies[h][1].to_json(),
                    })
                );
                return Ok(());
            }
            let mut rows = Vec::new();
            for (h, name) in [(0, "design"), (1, "report")] {
                if tallies[h][0].frames > 0 {
                    rows.push((name, "detector", &tallies[h][0]));
                    rows.push((name, "baseline", &tallies[h][1]));
                }
            }
            print!("{}", table(&rows));
            let n = frames.len().max(1) as f64;
            println!(
                "{} frames on {}: detector {:.1} ms a frame, baseline {:.1} ms",
                frames.len(),
                ctx.adapter_info(),
                1e3 * t_det / n,
                1e3 * t_base / n
            );
            Ok(())
        }
    }
}

fn signs(cmd: SignsCmd) -> Result<()> {
    use vehicle_vision::pipelines::signs::baseline::Baseline;
    use vehicle_vision::pipelines::signs::eval::*;
    use vehicle_vision::pipelines::signs::*;
    match cmd {
        SignsCmd::Detect {
            input,
            db,
            threshold,
            achromatic,
            speed,
            warning_speed,
            json,
            draw,
            backend,
        } => {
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
        SignsCmd::Eval {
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
        } => {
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
                std::fs::create_dir_all(d)
                    .map_err(|e| Error::Io(format!("{}: {e}", d.display())))?;
            }
            let mut sum = Summary::new(2);
            let mut fails = String::new();
            let (mut t_det, mut t_base) = (0.0, 0.0);
            for (file, signs) in &frames {
                let frame = Image::<[u8; 3]>::open_rgb(dir.join(file))?;
                check_boxes(signs, frame.width(), frame.height())?;
                let t = Instant::now();
                let found = det.detect(&ctx, &frame, db.as_ref())?;
                t_det += t.elapsed().as_secs_f64();
                let t = Instant::now();
                let bfound =
                    base.detect(&ctx, &frame, db.as_ref(), det.params().class_threshold)?;
                t_base += t.elapsed().as_secs_f64();
                let m = sum.add(0, file, signs, &found);
                let bm = sum.add(1, file, signs, &bfound);
                if failures {
                    for (name, dets, mm) in [("detector", &found, &m), ("baseline", &bfound, &bm)] {
                        for (g, f) in signs.iter().zip(&mm.found) {
                            if is_red(g.class_id) && f.is_none() {
                                fails.push_str(&format!(
                                    "{file} {name}: missed class {} {:?} ({} px)\n",
                                    g.class_id,
                                    g.bbox,
                                    g.size()
                                ));
                            }
                        }
                        for (d, &f) in dets.iter().zip(&mm.false_detection) {
                            if f {
                                fails.push_str(&format!(
                                    "{file} {name}: false {:?} {:?} score {:.2} class {:?}\n",
                                    d.shape,
                                    d.bbox(),
                                    d.score,
                                    d.class.as_ref().map(|c| (
                                        c.class_id,
                                        (c.confidence * 100.0).round() / 100.0
                                    ))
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
        SignsCmd::Db {
            from_gtsdb,
            gt,
            out,
            with,
            half,
            negatives,
            epochs,
            lambda,
            backend,
        } => {
            let labels = load_gt(&gt)?;
            let frames = frames_of(&from_gtsdb, &labels)?;
            let ctx = context(&backend)?;
            let det = SignDetector::new(SignParams::default())?;
            let miner = (negatives > 0).then_some(Miner {
                ctx: &ctx,
                detector: &det,
                per_frame: negatives,
            });
            let n = write_database(
                &from_gtsdb,
                &frames,
                |f| half.admits(f),
                miner.as_ref(),
                with.as_deref(),
                &out,
            )?;
            println!("{n} entries written to {}", out.display());
            if negatives > 0 {
                let t = Instant::now();
                let c = train_classifier_with(&out, 1, epochs, lambda)?;
                let p = out.join(CLASSIFIER_FILE);
                std::fs::write(&p, c.to_text())
                    .map_err(|e| Error::Io(format!("{}: {e}", p.display())))?;
                println!(
                    "classifier of {} classes trained in {:.1} s: {}",
                    c.classes.len(),
                    t.elapsed().as_secs_f64(),
                    p.display()
                );
            }
            Ok(())
        }
    }
}

fn sign_json(d: &vehicle_vision::pipelines::signs::Detection) -> serde_json::Value {
    serde_json::json!({
        "x": d.x, "y": d.y, "size": d.size, "box": d.bbox(),
        "shape": format!("{:?}", d.shape),
        "channel": format!("{:?}", d.channel),
        "score": d.score,
        "class_id": d.class.as_ref().map(|c| c.class_id),
        "confidence": d.class.as_ref().map(|c| c.confidence),
    })
}

fn pisala(cmd: PisalaCmd) -> Result<()> {
    use vehicle_vision::pipelines::pisala::{self, eval, rig, LineDetector, LineParams, Polarity};
    match cmd {
        PisalaCmd::Detect {
            inputs,
            cam,
            line_width_mm,
            polarity,
            json,
            draw,
            backend,
        } => {
            let ctx = context(&backend)?;
            let mut frames = Vec::new();
            for p in &inputs {
                let rgb = Image::<[u8; 3]>::open_rgb(p)?;
                frames.push(vehicle_vision::cpu::color::to_gray(&rgb)?);
            }
            let (w, h) = frames[0].dimensions();
            let camera = cam.camera(w, h)?;
            let params = LineParams {
                line_width_mm,
                polarity: match polarity {
                    PolarityArg::Dark => Polarity::Dark,
                    PolarityArg::Bright => Polarity::Bright,
                    PolarityArg::Either => Polarity::Either,
                },
                ..Default::default()
            };
            let det = LineDetector::new(&ctx, &camera, params)?;
            if let Some(d) = &draw {
                std::fs::create_dir_all(d)
                    .map_err(|e| Error::Io(format!("{}: {e}", d.display())))?;
            }
            let t = Instant::now();
            let refs: Vec<&Image<u8>> = frames.iter().collect();
            let found = det.detect_batch(&refs)?;
            let dt = t.elapsed();
            let mut n = 0;
            for ((path, frame), d) in inputs.iter().zip(&frames).zip(&found) {
                n += d.centre.is_some() as usize;
                if json {
                    println!(
                        "{}",
                        serde_json::json!({
                            "file": path.display().to_string(),
                            "status": d.status.as_str(),
                            "centre": line_json(&d.centre),
                            "left": line_json(&d.left),
                            "right": line_json(&d.right),
                        })
                    );
                } else {
                    match &d.centre {
                        Some(c) => println!(
                            "{}: centre ({:.1}, {:.1}) - ({:.1}, {:.1}) px, rho {:.1} mm, phi {:.1}°, inliers {}/{}",
                            path.display(), c.x1, c.y1, c.x2, c.y2, c.rho_mm, c.phi_deg,
                            d.inliers[0], d.inliers[1]
                        ),
                        None => println!("{}: {}", path.display(), d.status.as_str()),
                    }
                }
                if let Some(dir) = &draw {
                    let name = path
                        .file_stem()
                        .map(|s| s.to_string_lossy().to_string())
                        .unwrap_or_default();
                    pisala::draw(frame, d)?.save(dir.join(format!("{name}.png")))?;
                }
            }
            eprintln!(
                "{n} of {} frames with a line, {:.2} ms a frame ({})",
                frames.len(),
                ms(dt) / frames.len() as f64,
                ctx.adapter_info()
            );
            Ok(())
        }
        PisalaCmd::Eval {
            suite,
            board,
            geometry,
            sweep,
            out,
            json,
            seed,
            failures,
            backend,
        } => {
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
            let bar = indicatif::ProgressBar::new(total);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:40} {pos}/{len} frames {elapsed} ({per_sec})",
                )
                .expect("valid template"),
            );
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
                        for ((e, d), o) in r.experiments.iter().zip(&r.detections).zip(&r.outcomes)
                        {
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
                            pisala::draw(&f.image, d)?
                                .save(dir.join(format!("{stem}_overlay.png")))?;
                        }
                    }
                }
            }
            if let Some(dir) = &out {
                std::fs::create_dir_all(dir)
                    .map_err(|e| Error::Io(format!("{}: {e}", dir.display())))?;
                let write = |name: &str, text: String| {
                    std::fs::write(dir.join(name), text)
                        .map_err(|e| Error::Io(format!("{}: {e}", dir.join(name).display())))
                };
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
}
