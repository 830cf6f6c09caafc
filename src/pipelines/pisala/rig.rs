//! The synthetic evaluation rig of PISALA's Section 4: a CMUCAM3-like camera over a board with
//! a painted line on a turntable, rendered with the error sources of a real robot cell.
//!
//! # Geometry
//! Two set-ups ([`Geometry`]), both a CMUCAM3-like 176x144 camera pitched down
//! [`PITCH_DEG`] = 35° with the principal point at the image centre `(87.5, 71.5)`:
//! - [`Geometry::LOW`] (the default): `fx = fy = 180 px` (a field of view of about
//!   52° x 43°), 0.30 m above the floor, a 25 mm line on a 1 m x 1 m board;
//! - [`Geometry::HIGH`]: the conventions of an independently written rig — `fx = fy =
//!   188.717 px`, 0.60 m above the floor, a 30 mm line, on a 1.6 m x 1.6 m board (which fills
//!   the view at that height). The line is 5-6 px wide there instead of 8-9.
//!
//! No distortion (the `cell` suite adds barrel distortion `k1 = -0.15, k2 = 0.03`, which the
//! detector is calibrated for); yaw and roll 0, at the ground origin of [`crate::camera`].
//! - The turntable's centre is on the floor where the optical axis meets it at the nominal
//!   pitch: `(0, h / tan 35°)`, 428.4 mm ahead for [`Geometry::LOW`]. The board lies on the
//!   turntable with the line through its centre.
//! - An experiment `(Rx, psi)`: the camera moves `Rx` perpendicular to the line (equivalently
//!   the line sits at `X = Rx` in the camera's ground frame), and the turntable turns the
//!   board by `psi` (positive counter-clockwise seen from above). Ground truth: the floor line
//!   `X cos psi + Y sin psi = Rx cos psi + 428.4 sin psi` mm.
//!
//! # Rendering
//! Every pixel averages 3x3 samples, each the floor point it sees (rays through the lens
//! model, so distortion is exact), then: optional motion blur (a 1-D box along the motion,
//! bilinear), a slight optical blur (3x3 binomial), vignetting (`1 - 0.25 r²`, `r` = 1 at the
//! corners), sensor noise (Gaussian, σ = 2.5 grey levels), rounding to `u8`. All seeded.
//!
//! Boards (counts per square metre of board): **white** (reflectance 225, faint texture, 4
//! faint stains), **grey** stained (150 with a fine texture and, to be at least as hard as
//! the stained boards we were shown failing on: 14 soft stains 15-50 levels deep and
//! 20-120 mm across; 20 small stains 6-30 mm across (line-sized), 10-45 levels deep; 5 long
//! streaks parallel to the line, 5-60 mm wide, 150-500 mm long, 8-35 levels deep; 6
//! oil-slick-like dark blotches with ragged borders, 80-300 mm across (wider than the line),
//! 25-70 levels deep; 30 scuffs, thin dark marks 1-4 mm wide and 20-100 mm long at any
//! angle, 15-50 levels deep), **dark** (anthracite floor, 60, for the colours suite). Paint luminances (the Y of YCrCb of the RAL traffic colours): black 25,
//! yellow 180, red 65, blue 70, white 245.

use crate::camera::{Camera, Distortion, Intrinsics, Pose};
use crate::Image;
use glam::{DMat3, DVec2, DVec3};
use rand_pcg::rand_core::{RngCore, SeedableRng};
use rand_pcg::Pcg64;

/// Frame width, pixels.
pub const WIDTH: u32 = 176;
/// Frame height, pixels.
pub const HEIGHT: u32 = 144;
/// Focal length of [`Geometry::LOW`], pixels.
pub const FOCAL_PX: f64 = 180.0;
/// Camera height of [`Geometry::LOW`] above the floor, metres.
pub const CAMERA_HEIGHT_M: f64 = 0.30;
/// Nominal pitch, degrees down.
pub const PITCH_DEG: f64 = 35.0;
/// Width of the painted line of [`Geometry::LOW`], millimetres.
pub const LINE_WIDTH_MM: f64 = 25.0;
/// Half the board's side of [`Geometry::LOW`], metres.
pub const BOARD_HALF_M: f64 = 0.5;

/// The rig's dimensions (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// `"low"` or `"high"`.
    pub name: &'static str,
    /// Focal length, pixels (`fx = fy`).
    pub focal_px: f64,
    /// Camera height above the floor, metres.
    pub camera_height_m: f64,
    /// Width of the painted line, millimetres.
    pub line_width_mm: f64,
    /// Half the board's side, metres.
    pub board_half_m: f64,
}

impl Default for Geometry {
    fn default() -> Self {
        Geometry::LOW
    }
}

impl Geometry {
    /// 0.30 m up, `f` 180 px, 25 mm line, 1 m board.
    pub const LOW: Geometry = Geometry {
        name: "low",
        focal_px: FOCAL_PX,
        camera_height_m: CAMERA_HEIGHT_M,
        line_width_mm: LINE_WIDTH_MM,
        board_half_m: BOARD_HALF_M,
    };
    /// 0.60 m up, `f` 188.717 px, 30 mm line, 1.6 m board.
    pub const HIGH: Geometry = Geometry {
        name: "high",
        focal_px: 188.717,
        camera_height_m: 0.60,
        line_width_mm: 30.0,
        board_half_m: 0.8,
    };
    /// Both set-ups.
    pub const ALL: [Geometry; 2] = [Geometry::LOW, Geometry::HIGH];

    /// The geometry of a name (`"low"`, `"high"`).
    pub fn from_name(s: &str) -> Option<Geometry> {
        Geometry::ALL.into_iter().find(|g| g.name == s)
    }

    /// The rig camera at `pitch_deg` down and `yaw_deg` to the left, `height_m` up, with
    /// `distortion`.
    pub fn camera(
        &self,
        pitch_deg: f64,
        yaw_deg: f64,
        height_m: f64,
        distortion: Distortion,
    ) -> Camera {
        Camera {
            width: WIDTH,
            height: HEIGHT,
            intrinsics: Intrinsics {
                fx: self.focal_px,
                fy: self.focal_px,
                cx: (WIDTH as f64 - 1.0) / 2.0,
                cy: (HEIGHT as f64 - 1.0) / 2.0,
                distortion,
            },
            pose: Pose {
                height: height_m,
                pitch: pitch_deg.to_radians(),
                yaw: yaw_deg.to_radians(),
                ..Default::default()
            },
        }
    }

    /// The nominal camera (no distortion).
    pub fn nominal_camera(&self) -> Camera {
        self.camera(PITCH_DEG, 0.0, self.camera_height_m, Distortion::default())
    }

    /// The turntable's centre on the floor, metres.
    pub fn turntable_centre(&self) -> DVec2 {
        DVec2::new(0.0, self.camera_height_m / PITCH_DEG.to_radians().tan())
    }

    /// The ground truth of an experiment.
    pub fn ground_truth(&self, e: &Experiment) -> FloorLine {
        let psi = e.psi_deg.to_radians();
        let c = self.turntable_centre() * 1000.0;
        FloorLine {
            rho_mm: e.rx_mm * psi.cos() + c.y * psi.sin(),
            phi_deg: e.psi_deg,
        }
    }

    /// The image of an experiment's true floor line under `camera` (undistorted pixels,
    /// `a u + b v + c = 0`), when at least `min_px` pixels of the painted line's centre are
    /// in view; `None` otherwise.
    pub fn true_image_line(&self, e: &Experiment, camera: &Camera, min_px: f64) -> Option<DVec3> {
        let psi = e.psi_deg.to_radians();
        let centre = self.turntable_centre() + DVec2::new(e.rx_mm / 1000.0, 0.0);
        let d = DVec2::new(-psi.sin(), psi.cos());
        let mut first: Option<DVec2> = None;
        let mut last = DVec2::ZERO;
        for k in 0..=400 {
            let t = (k as f64 / 400.0 - 0.5) * 2.0 * self.board_half_m;
            if let Some(p) = camera.ground_to_pixel(centre + d * t) {
                if p.x >= 0.0
                    && p.y >= 0.0
                    && p.x <= WIDTH as f64 - 1.0
                    && p.y <= HEIGHT as f64 - 1.0
                {
                    first.get_or_insert(p);
                    last = p;
                }
            }
        }
        let first = first?;
        if (last - first).length() < min_px {
            return None;
        }
        let t = self.ground_truth(e);
        camera.ground_line_to_image(t.rho_mm / 1000.0, t.phi_deg.to_radians())
    }
}
/// Camera offsets perpendicular to the line, mm: -150 to 150 in 30 mm steps.
pub const RX_MM: [f64; 11] = [
    -150.0, -120.0, -90.0, -60.0, -30.0, 0.0, 30.0, 60.0, 90.0, 120.0, 150.0,
];
/// Turntable angles, degrees: -70 to 70 in 10° steps.
pub const PSI_DEG: [f64; 15] = [
    -70.0, -60.0, -50.0, -40.0, -30.0, -20.0, -10.0, 0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0,
];

/// The lens distortion of the `cell` suite.
pub const CELL_DISTORTION: Distortion = Distortion {
    k1: -0.15,
    k2: 0.03,
    p1: 0.0,
    p2: 0.0,
    k3: 0.0,
};

/// The [`Geometry::LOW`] camera at `pitch_deg` down and `yaw_deg` to the left, with
/// `distortion`.
pub fn camera(pitch_deg: f64, yaw_deg: f64, height_m: f64, distortion: Distortion) -> Camera {
    Geometry::LOW.camera(pitch_deg, yaw_deg, height_m, distortion)
}

/// The nominal [`Geometry::LOW`] camera (no distortion).
pub fn nominal_camera() -> Camera {
    Geometry::LOW.nominal_camera()
}

/// The [`Geometry::LOW`] turntable's centre on the floor, metres.
pub fn turntable_centre() -> DVec2 {
    Geometry::LOW.turntable_centre()
}

/// A board.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Board {
    /// White board.
    White,
    /// Grey stained board.
    Grey,
    /// Dark (anthracite) floor, for the colours suite.
    Dark,
}

impl Board {
    /// `"white"`, `"grey"`, `"dark"`.
    pub fn name(&self) -> &'static str {
        match self {
            Board::White => "white",
            Board::Grey => "grey",
            Board::Dark => "dark",
        }
    }
}

/// A suite of experiments: the error sources it carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Suite {
    /// The rig as calibrated: no pose error, no distortion, slight blur and noise.
    Nominal,
    /// Robot-cell errors: true pose jitter (pitch, yaw ±0.5°, height ±5 mm), barrel
    /// distortion the detector is calibrated for, motion blur 1-4 px.
    Cell,
    /// The paper's Figure 5 cases, one an experiment in turn: a second, shorter stretch of
    /// line alongside (same width, 100-180 mm long), a thinner (12 mm) line crossing at
    /// 50-90°, tape scraps and bolts, a cast shadow.
    Clutter,
    /// Yellow, red, blue and white paint in turn on the grey board; yellow and white in turn
    /// on the dark floor ([`DARK_FLOOR_PAINTS`]).
    Colours,
    /// Paint missing in 2-4 stretches of 20-80 mm, contrast 20-100 grey levels.
    Wear,
}

impl Suite {
    /// Every suite.
    pub const ALL: [Suite; 5] = [
        Suite::Nominal,
        Suite::Cell,
        Suite::Clutter,
        Suite::Colours,
        Suite::Wear,
    ];

    /// `"nominal"`, `"cell"`, `"clutter"`, `"colours"`, `"wear"`.
    pub fn name(&self) -> &'static str {
        match self {
            Suite::Nominal => "nominal",
            Suite::Cell => "cell",
            Suite::Clutter => "clutter",
            Suite::Colours => "colours",
            Suite::Wear => "wear",
        }
    }

    /// The suite of a name.
    pub fn from_name(s: &str) -> Option<Suite> {
        Suite::ALL.into_iter().find(|x| x.name() == s)
    }

    /// The two boards of the suite (the colours suite runs on grey and dark floors).
    pub fn boards(&self) -> [Board; 2] {
        match self {
            Suite::Colours => [Board::Grey, Board::Dark],
            _ => [Board::White, Board::Grey],
        }
    }
}

/// One experiment: camera offset and turntable angle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Experiment {
    /// Index in [`experiments`] (0..165).
    pub index: usize,
    /// Camera offset perpendicular to the line, mm.
    pub rx_mm: f64,
    /// Turntable angle, degrees.
    pub psi_deg: f64,
}

/// The 165 experiments: every `psi` of [`PSI_DEG`] for every `Rx` of [`RX_MM`].
pub fn experiments() -> Vec<Experiment> {
    let mut v = Vec::new();
    for &psi_deg in &PSI_DEG {
        for &rx_mm in &RX_MM {
            v.push(Experiment {
                index: v.len(),
                rx_mm,
                psi_deg,
            });
        }
    }
    v
}

/// A floor line `X cos phi + Y sin phi = rho` in the camera's ground frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloorLine {
    /// Millimetres.
    pub rho_mm: f64,
    /// Degrees.
    pub phi_deg: f64,
}

/// The ground truth of an experiment on the [`Geometry::LOW`] rig.
pub fn ground_truth(e: &Experiment) -> FloorLine {
    Geometry::LOW.ground_truth(e)
}

fn uniform(rng: &mut Pcg64, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

fn gaussian(rng: &mut Pcg64) -> f64 {
    let u1 = uniform(rng, 1e-12, 1.0);
    let u2 = uniform(rng, 0.0, 1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The board's reflectance raster (board coordinates, 2 mm a texel), built once a board.
#[derive(Debug, Clone)]
struct Texture {
    n: usize,
    half: f64,
    /// The board's mean reflectance, grey levels.
    base: f64,
    data: Vec<f32>,
}

const TEXEL_M: f64 = 0.002;

/// A soft elongated stain: centre, unit direction of its long axis, half length and half
/// width (m), depth (grey levels). Its profile is `(1 - r²)²` in the elliptic radius `r`.
#[derive(Debug, Clone, Copy)]
struct Streak {
    centre: DVec2,
    dir: DVec2,
    half_length: f64,
    half_width: f64,
    depth: f64,
}

impl Texture {
    fn new(board: Board, seed: u64, half: f64) -> Texture {
        let n = (2.0 * half / TEXEL_M) as usize + 1;
        let mut rng = Pcg64::seed_from_u64(seed ^ 0xb0a2d ^ (board as u64 * 0x9e37));
        // Counts per square metre of board.
        let area = 4.0 * half * half;
        let count = |per_m2: f64| (per_m2 * area).round() as usize;
        let (base, amp, n_stains, depth, n_slicks) = match board {
            Board::White => (225.0, 1.5, count(4.0), (3.0, 8.0), 0),
            Board::Grey => (150.0, 4.0, count(14.0), (15.0, 50.0), count(6.0)),
            Board::Dark => (60.0, 2.5, count(6.0), (5.0, 12.0), 0),
        };
        let tau = std::f64::consts::TAU;
        let waves: Vec<(f64, f64, f64)> = (0..6)
            .map(|_| {
                let a = uniform(&mut rng, 0.0, tau);
                let k = tau / uniform(&mut rng, 0.01, 0.08);
                (k * a.cos(), k * a.sin(), uniform(&mut rng, 0.0, tau))
            })
            .collect();
        let h = half;
        let mut streaks: Vec<Streak> = (0..n_stains)
            .map(|_| {
                let r = uniform(&mut rng, 0.01, 0.06);
                Streak {
                    centre: DVec2::new(uniform(&mut rng, -h, h), uniform(&mut rng, -h, h)),
                    dir: DVec2::X,
                    half_length: r,
                    half_width: r,
                    depth: uniform(&mut rng, depth.0, depth.1),
                }
            })
            .collect();
        if board == Board::Grey {
            // Small, line-sized stains.
            for _ in 0..count(20.0) {
                let r = uniform(&mut rng, 0.003, 0.015);
                streaks.push(Streak {
                    centre: DVec2::new(uniform(&mut rng, -h, h), uniform(&mut rng, -h, h)),
                    dir: DVec2::X,
                    half_length: r,
                    half_width: r * uniform(&mut rng, 0.6, 1.0),
                    depth: uniform(&mut rng, 10.0, 45.0),
                });
            }
            // Long streaks parallel to the line (the board's v axis), within 10° of it.
            for _ in 0..count(5.0) {
                let a = uniform(&mut rng, -10.0, 10.0).to_radians();
                streaks.push(Streak {
                    centre: DVec2::new(uniform(&mut rng, -h, h), uniform(&mut rng, -h, h)),
                    dir: DVec2::new(a.sin(), a.cos()),
                    half_length: uniform(&mut rng, 0.075, 0.25),
                    half_width: uniform(&mut rng, 0.0025, 0.03),
                    depth: uniform(&mut rng, 8.0, 35.0),
                });
            }
            // Scuffs: thin dark marks at any angle.
            for _ in 0..count(30.0) {
                let a = uniform(&mut rng, 0.0, std::f64::consts::PI);
                streaks.push(Streak {
                    centre: DVec2::new(uniform(&mut rng, -h, h), uniform(&mut rng, -h, h)),
                    dir: DVec2::new(a.cos(), a.sin()),
                    half_length: uniform(&mut rng, 0.01, 0.05),
                    half_width: uniform(&mut rng, 0.0005, 0.002),
                    depth: uniform(&mut rng, 15.0, 50.0),
                });
            }
        }
        let slicks: Vec<(DVec2, f64, f64, [f64; 6])> = (0..n_slicks)
            .map(|_| {
                let mut harm = [0.0; 6];
                for v in harm.iter_mut() {
                    *v = uniform(&mut rng, 0.0, tau);
                }
                (
                    DVec2::new(uniform(&mut rng, -h, h), uniform(&mut rng, -h, h)),
                    uniform(&mut rng, 0.04, 0.15),
                    uniform(&mut rng, 25.0, 70.0),
                    harm,
                )
            })
            .collect();
        let mut data = vec![0f32; n * n];
        for (j, row) in data.chunks_mut(n).enumerate() {
            for (i, px) in row.iter_mut().enumerate() {
                let p = DVec2::new(i as f64 * TEXEL_M - h, j as f64 * TEXEL_M - h);
                let mut v = base;
                for &(kx, ky, ph) in &waves {
                    v += amp * (kx * p.x + ky * p.y + ph).sin();
                }
                *px = v as f32;
            }
        }
        // Stains and streaks touch only the texels of their bounding box.
        let texel = |x: f64| ((x + h) / TEXEL_M).clamp(0.0, (n - 1) as f64) as usize;
        for st in &streaks {
            let ext = st.half_length.max(st.half_width);
            let (i0, i1) = (texel(st.centre.x - ext), texel(st.centre.x + ext));
            let (j0, j1) = (texel(st.centre.y - ext), texel(st.centre.y + ext));
            for j in j0..=j1 {
                for i in i0..=i1 {
                    let p = DVec2::new(i as f64 * TEXEL_M - h, j as f64 * TEXEL_M - h);
                    let q = p - st.centre;
                    let along = q.dot(st.dir) / st.half_length;
                    let across = q.perp_dot(st.dir) / st.half_width.max(TEXEL_M / 2.0);
                    let r2 = along * along + across * across;
                    if r2 < 1.0 {
                        let s = 1.0 - r2;
                        data[j * n + i] -= (st.depth * s * s) as f32;
                    }
                }
            }
        }
        for (c, r, d, harm) in &slicks {
            let ext = r * 1.5;
            let (i0, i1) = (texel(c.x - ext), texel(c.x + ext));
            let (j0, j1) = (texel(c.y - ext), texel(c.y + ext));
            for j in j0..=j1 {
                for i in i0..=i1 {
                    let p = DVec2::new(i as f64 * TEXEL_M - h, j as f64 * TEXEL_M - h);
                    let q = p - *c;
                    let ang = q.y.atan2(q.x);
                    let edge = r
                        * (1.0
                            + 0.25 * (2.0 * ang + harm[0]).sin()
                            + 0.15 * (3.0 * ang + harm[1]).sin()
                            + 0.08 * (5.0 * ang + harm[2]).sin());
                    let dist = q.length();
                    if dist < edge {
                        // A dark core with a narrow (4 mm) ragged rim.
                        let t = ((edge - dist) / 0.004).min(1.0);
                        data[j * n + i] -=
                            (d * t * (0.85 + 0.15 * (7.0 * ang + harm[3]).sin())) as f32;
                    }
                }
            }
        }
        let mut grain = Pcg64::seed_from_u64(seed ^ 0x6a1e ^ board as u64);
        for v in data.iter_mut() {
            *v += uniform(&mut grain, -amp, amp) as f32;
        }
        Texture {
            n,
            half,
            base,
            data,
        }
    }

    /// Bilinear lookup at board coordinates (metres), inside the board.
    fn at(&self, u: f64, v: f64) -> f64 {
        let fx = ((u + self.half) / TEXEL_M).clamp(0.0, (self.n - 1) as f64 - 1e-9);
        let fy = ((v + self.half) / TEXEL_M).clamp(0.0, (self.n - 1) as f64 - 1e-9);
        let (i, j) = (fx as usize, fy as usize);
        let (ax, ay) = (fx - i as f64, fy - j as f64);
        let d = &self.data;
        let k = j * self.n + i;
        let top = d[k] as f64 * (1.0 - ax) + d[k + 1] as f64 * ax;
        let bot = d[k + self.n] as f64 * (1.0 - ax) + d[k + self.n + 1] as f64 * ax;
        top * (1.0 - ay) + bot * ay
    }
}

/// A painted strip in board coordinates (metres): centre, unit direction, half sizes.
#[derive(Debug, Clone, Copy)]
struct Strip {
    centre: DVec2,
    dir: DVec2,
    half_width: f64,
    half_length: f64,
    lum: f64,
}

impl Strip {
    fn contains(&self, p: DVec2) -> bool {
        let q = p - self.centre;
        let along = q.dot(self.dir);
        let across = q.perp_dot(self.dir);
        across.abs() <= self.half_width && along.abs() <= self.half_length
    }
}

/// Everything drawn in one experiment besides the board.
#[derive(Debug, Clone, Default)]
struct Scene {
    line_lum: f64,
    /// Relative contrast of the main line: its luminance is `board + (line_lum - board) * k`
    /// when `contrast` is `Some(levels)` (wear), else `line_lum`.
    contrast: Option<f64>,
    gaps: Vec<(f64, f64)>,
    extras: Vec<Strip>,
    discs: Vec<(DVec2, f64, f64)>,
    /// Ground-frame shadow: unit normal, offset (m), softness (m), factor.
    shadow: Option<(DVec2, f64, f64, f64)>,
    motion_px: DVec2,
}

/// One rendered experiment.
#[derive(Debug, Clone)]
pub struct RigFrame {
    /// The experiment.
    pub experiment: Experiment,
    /// The rendered grey frame (the Y channel).
    pub image: Image<u8>,
    /// Ground truth in the camera's ground frame.
    pub truth: FloorLine,
    /// The camera the frame was rendered with (the true pose).
    pub true_camera: Camera,
}

/// Paint luminances (Y of the RAL traffic colours).
pub const PAINTS: [(&str, f64); 4] = [
    ("yellow", 180.0),
    ("red", 65.0),
    ("blue", 70.0),
    ("white", 245.0),
];

/// The paints of the colours suite on the dark floor: those at least 20 grey levels from it
/// (red and blue, Y 65-70 against the floor's 60, cannot be told from an anthracite floor in
/// a grey image; 20 levels is the contrast the detector is specified for, as in the wear
/// suite).
pub const DARK_FLOOR_PAINTS: [(&str, f64); 2] = [("yellow", 180.0), ("white", 245.0)];

/// A rig for one suite and board: the board raster and the per-sample rays, built once.
pub struct Rig {
    suite: Suite,
    board: Board,
    seed: u64,
    geometry: Geometry,
    texture: Texture,
    distortion: Distortion,
    rays: Vec<DVec2>,
}

const SUB: usize = 3;

impl Rig {
    /// Builds the [`Geometry::LOW`] rig (a few tens of milliseconds).
    pub fn new(suite: Suite, board: Board, seed: u64) -> Rig {
        Rig::with_geometry(suite, board, seed, Geometry::LOW)
    }

    /// Builds the rig of `geometry`.
    pub fn with_geometry(suite: Suite, board: Board, seed: u64, geometry: Geometry) -> Rig {
        let distortion = if suite == Suite::Cell {
            CELL_DISTORTION
        } else {
            Distortion::default()
        };
        let cam = geometry.camera(PITCH_DEG, 0.0, geometry.camera_height_m, distortion);
        let mut rays = Vec::with_capacity((WIDTH * HEIGHT) as usize * SUB * SUB);
        for y in 0..HEIGHT {
            for x in 0..WIDTH {
                for sy in 0..SUB {
                    for sx in 0..SUB {
                        let px = DVec2::new(
                            x as f64 + (sx as f64 + 0.5) / SUB as f64 - 0.5,
                            y as f64 + (sy as f64 + 0.5) / SUB as f64 - 0.5,
                        );
                        rays.push(
                            cam.intrinsics
                                .to_normalised(px)
                                .unwrap_or(DVec2::new(f64::NAN, f64::NAN)),
                        );
                    }
                }
            }
        }
        Rig {
            suite,
            board,
            seed,
            geometry,
            texture: Texture::new(board, seed, geometry.board_half_m),
            distortion,
            rays,
        }
    }

    /// The suite.
    pub fn suite(&self) -> Suite {
        self.suite
    }

    /// The board.
    pub fn board(&self) -> Board {
        self.board
    }

    /// The geometry.
    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    /// The camera the detector is given: nominal pose, the suite's lens model.
    pub fn calibrated_camera(&self) -> Camera {
        let g = &self.geometry;
        g.camera(PITCH_DEG, 0.0, g.camera_height_m, self.distortion)
    }

    fn rng(&self, e: &Experiment, salt: u64) -> Pcg64 {
        Pcg64::seed_from_u64(
            self.seed
                ^ (self.suite as u64) << 40
                ^ (self.board as u64) << 48
                ^ (e.index as u64) << 8
                ^ salt,
        )
    }

    fn scene(&self, e: &Experiment) -> Scene {
        let mut rng = self.rng(e, 0x5c);
        let hw = self.geometry.line_width_mm / 2000.0;
        let mut s = Scene {
            line_lum: 25.0,
            ..Default::default()
        };
        match self.suite {
            Suite::Nominal => {}
            Suite::Cell => {
                let a = uniform(&mut rng, 0.0, std::f64::consts::TAU);
                let len = uniform(&mut rng, 1.0, 4.0);
                s.motion_px = DVec2::new(a.cos(), a.sin()) * len;
            }
            Suite::Clutter => match e.index % 4 {
                0 => {
                    // A second, shorter stretch of line alongside.
                    let side = if rng.next_u32().is_multiple_of(2) {
                        1.0
                    } else {
                        -1.0
                    };
                    let off = side * uniform(&mut rng, 0.08, 0.14);
                    s.extras.push(Strip {
                        centre: DVec2::new(off, uniform(&mut rng, -0.15, 0.15)),
                        dir: DVec2::Y,
                        half_width: hw,
                        half_length: uniform(&mut rng, 0.05, 0.09),
                        lum: 25.0,
                    });
                }
                1 => {
                    // A thinner (12 mm) marking line crossing at 50-90° to the main one.
                    let a = uniform(&mut rng, 50.0, 90.0).to_radians()
                        * if rng.next_u32().is_multiple_of(2) {
                            1.0
                        } else {
                            -1.0
                        };
                    s.extras.push(Strip {
                        centre: DVec2::new(0.0, uniform(&mut rng, -0.12, 0.12)),
                        dir: DVec2::new(a.sin(), a.cos()),
                        half_width: 0.006,
                        half_length: self.geometry.board_half_m * 2.0,
                        lum: 25.0,
                    });
                }
                2 => {
                    // Tape scraps and bolts.
                    for _ in 0..5 {
                        let a = uniform(&mut rng, 0.0, std::f64::consts::PI);
                        s.extras.push(Strip {
                            centre: DVec2::new(
                                uniform(&mut rng, -0.25, 0.25),
                                uniform(&mut rng, -0.2, 0.3),
                            ),
                            dir: DVec2::new(a.cos(), a.sin()),
                            half_width: uniform(&mut rng, 0.008, 0.03),
                            half_length: uniform(&mut rng, 0.015, 0.05),
                            lum: uniform(&mut rng, 20.0, 90.0),
                        });
                    }
                    for _ in 0..4 {
                        s.discs.push((
                            DVec2::new(
                                uniform(&mut rng, -0.25, 0.25),
                                uniform(&mut rng, -0.2, 0.3),
                            ),
                            uniform(&mut rng, 0.004, 0.012),
                            uniform(&mut rng, 20.0, 60.0),
                        ));
                    }
                }
                _ => {
                    // A cast shadow over part of the view.
                    let a = uniform(&mut rng, 0.0, std::f64::consts::TAU);
                    let n = DVec2::new(a.cos(), a.sin());
                    let c = self.geometry.turntable_centre() + n * uniform(&mut rng, -0.1, 0.1);
                    s.shadow = Some((
                        n,
                        n.dot(c),
                        uniform(&mut rng, 0.01, 0.05),
                        uniform(&mut rng, 0.45, 0.7),
                    ));
                }
            },
            Suite::Colours => {
                s.line_lum = if self.board == Board::Dark {
                    DARK_FLOOR_PAINTS[e.index % 2].1
                } else {
                    PAINTS[e.index % 4].1
                }
            }
            Suite::Wear => {
                s.contrast = Some(uniform(&mut rng, 20.0, 100.0));
                let n = 2 + rng.next_u32() % 3;
                for _ in 0..n {
                    let v0 = uniform(&mut rng, -0.3, 0.35);
                    s.gaps.push((v0, v0 + uniform(&mut rng, 0.02, 0.08)));
                }
            }
        }
        s
    }

    /// Reflectance of the floor point `g` (metres, ground frame).
    fn reflectance(&self, s: &Scene, g: DVec2, centre: DVec2, n: DVec2, d: DVec2) -> f64 {
        let q = g - centre;
        let (u, v) = (q.dot(n), q.dot(d));
        let h = self.geometry.board_half_m;
        let mut r = if u.abs() <= h && v.abs() <= h {
            let board = self.texture.at(u, v);
            let p = DVec2::new(u, v);
            let mut r = board;
            if u.abs() <= self.geometry.line_width_mm / 2000.0
                && !s.gaps.iter().any(|&(a, b)| v >= a && v <= b)
            {
                r = match s.contrast {
                    Some(c) => board - c,
                    None => s.line_lum + 0.2 * (board - self.texture.base),
                };
            }
            for e in &s.extras {
                if e.contains(p) {
                    r = e.lum;
                }
            }
            for &(c, rad, lum) in &s.discs {
                if (p - c).length_squared() <= rad * rad {
                    r = lum;
                }
            }
            r
        } else {
            // The shop floor around the board.
            110.0 + 4.0 * (37.0 * g.x).sin() * (29.0 * g.y).sin()
        };
        if let Some((sn, off, soft, k)) = s.shadow {
            let t = ((sn.dot(g) - off) / soft + 0.5).clamp(0.0, 1.0);
            r *= 1.0 - (1.0 - k) * t;
        }
        r
    }

    /// Renders an experiment with the suite's true pose (nominal, or jittered in `cell`).
    pub fn frame(&self, e: &Experiment) -> RigFrame {
        let mut pose = self.calibrated_camera();
        if self.suite == Suite::Cell {
            let mut rng = self.rng(e, 0x905e);
            pose.pose.pitch += uniform(&mut rng, -0.5, 0.5).to_radians();
            pose.pose.yaw += uniform(&mut rng, -0.5, 0.5).to_radians();
            pose.pose.height += uniform(&mut rng, -0.005, 0.005);
        }
        self.frame_with(e, &pose)
    }

    /// Renders an experiment seen by `true_camera` (its pose; the lens stays the suite's).
    pub fn frame_with(&self, e: &Experiment, true_camera: &Camera) -> RigFrame {
        let s = self.scene(e);
        let r: DMat3 = true_camera.rotation().transpose();
        let c3 = true_camera.centre();
        let psi = e.psi_deg.to_radians();
        let centre = self.geometry.turntable_centre() + DVec2::new(e.rx_mm / 1000.0, 0.0);
        let n = DVec2::new(psi.cos(), psi.sin());
        let d = DVec2::new(-psi.sin(), psi.cos());
        let (w, h) = (WIDTH as usize, HEIGHT as usize);
        let per = SUB * SUB;
        let mut img = vec![0f64; w * h];
        for (k, px) in img.iter_mut().enumerate() {
            let mut acc = 0.0;
            for ray in &self.rays[k * per..(k + 1) * per] {
                let world = r * DVec3::new(ray.x, ray.y, 1.0);
                let val = if world.z < -1e-9 && ray.x.is_finite() {
                    let t = -c3.z / world.z;
                    let g = DVec2::new(c3.x + t * world.x, c3.y + t * world.y);
                    self.reflectance(&s, g, centre, n, d)
                } else {
                    // Above the horizon: a dim wall.
                    90.0
                };
                acc += val;
            }
            *px = acc / per as f64;
        }
        if s.motion_px.length() > 0.0 {
            img = motion_blur(&img, w, h, s.motion_px);
        }
        let img = binomial(&img, w, h);
        let mut noise = self.rng(e, 0x401e);
        let (cx, cy) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
        let r2max = cx * cx + cy * cy;
        let data = img
            .iter()
            .enumerate()
            .map(|(k, &v)| {
                let (x, y) = ((k % w) as f64 - cx, (k / w) as f64 - cy);
                let vig = 1.0 - 0.25 * (x * x + y * y) / r2max;
                (v * vig + 2.5 * gaussian(&mut noise))
                    .round()
                    .clamp(0.0, 255.0) as u8
            })
            .collect();
        RigFrame {
            experiment: *e,
            image: Image::from_vec(WIDTH, HEIGHT, data).expect("rig size"),
            truth: self.geometry.ground_truth(e),
            true_camera: *true_camera,
        }
    }
}

fn sample(img: &[f64], w: usize, h: usize, x: f64, y: f64) -> f64 {
    let x = x.clamp(0.0, w as f64 - 1.0);
    let y = y.clamp(0.0, h as f64 - 1.0);
    let (i, j) = ((x as usize).min(w - 2), (y as usize).min(h - 2));
    let (ax, ay) = (x - i as f64, y - j as f64);
    let k = j * w + i;
    let top = img[k] * (1.0 - ax) + img[k + 1] * ax;
    let bot = img[k + w] * (1.0 - ax) + img[k + w + 1] * ax;
    top * (1.0 - ay) + bot * ay
}

fn motion_blur(img: &[f64], w: usize, h: usize, m: DVec2) -> Vec<f64> {
    let taps = 7;
    (0..w * h)
        .map(|k| {
            let (x, y) = ((k % w) as f64, (k / w) as f64);
            (0..taps)
                .map(|t| {
                    let f = t as f64 / (taps - 1) as f64 - 0.5;
                    sample(img, w, h, x + f * m.x, y + f * m.y)
                })
                .sum::<f64>()
                / taps as f64
        })
        .collect()
}

fn binomial(img: &[f64], w: usize, h: usize) -> Vec<f64> {
    let at = |x: isize, y: isize| {
        let x = x.clamp(0, w as isize - 1) as usize;
        let y = y.clamp(0, h as isize - 1) as usize;
        img[y * w + x]
    };
    let k = [1.0, 2.0, 1.0];
    (0..w * h)
        .map(|i| {
            let (x, y) = ((i % w) as isize, (i / w) as isize);
            let mut s = 0.0;
            for (dy, ky) in k.iter().enumerate() {
                for (dx, kx) in k.iter().enumerate() {
                    s += kx * ky * at(x + dx as isize - 1, y + dy as isize - 1);
                }
            }
            s / 16.0
        })
        .collect()
}

/// [`Geometry::true_image_line`] on the [`Geometry::LOW`] rig.
pub fn true_image_line(e: &Experiment, camera: &Camera, min_px: f64) -> Option<DVec3> {
    Geometry::LOW.true_image_line(e, camera, min_px)
}
