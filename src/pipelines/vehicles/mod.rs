//! IVVI's vehicle detector (seed 002, Section 5): the seven-parameter vehicle model, the
//! energy of the `energy` family, a search over a three-level pyramid.
//!
//! One submission builds the pyramid (the filter family's `pyrDown`) and, for every level,
//! the feature maps — Sobel responses and their 8-bit strengths, the distance family's
//! emphasised distances to vertical and horizontal edges, the symmetry family's vehicle
//! accumulators — and their energy tables, all left on the device. Only populations go up
//! and energies come back.
//!
//! # The road constrains the model
//! For each image row taken as the vehicle's contact with the ground, the camera model gives
//! the pixels per metre there, hence the plausible box widths ([`VehicleParams::width_m`],
//! wide enough for a car seen obliquely), heights ([`VehicleParams::height_m`]) and the
//! columns of the road band ([`VehicleParams::lateral_m`] either side of the camera). An
//! optional lane region ([`VehicleParams::lane`]) narrows the band.
//!
//! # The search (several vehicles a frame)
//! 1. **Exhaustive grids, each box at its own scale.** On every pyramid level, every bottom
//!    row, widths a factor 1.12 apart, three heights, centres an eighth of the width apart,
//!    the windshield, bumper and roof at nominal fractions (0.3 h, 0.8 h, 0.1 w) — but only
//!    the boxes [`VehicleParams::band_px`] to twice that many level px high (the finest level
//!    searched also lower, the coarsest also higher), so that every box is scored where it is about
//!    16-32 px high: the paper's "best resolution for every circumstance". One dispatch a
//!    level.
//! 2. The lowest-energy boxes of all levels, overlaps suppressed (IoU > 0.3 at full
//!    resolution), below [`VehicleParams::seed_energy`], become up to
//!    [`VehicleParams::niches`] *niches*.
//! 3. Each niche is refined by a genetic search one level finer (on its own level at the
//!    finest level searched, [`VehicleParams::finest_level`]), every niche of a level at once (one dispatch a generation): the seed,
//!    doubled, and mutations of it; tournament selection, uniform crossover, bounded
//!    mutations, elitism, within a window around the seed (a quarter of its size either
//!    way) so that niches stay apart.
//! 4. The niches' best individuals, overlaps suppressed, below
//!    [`VehicleParams::max_energy`], at most [`VehicleParams::max_vehicles`], are the
//!    detections.
//!
//! Deterministic: a seeded `rand_pcg` generator and total orders on ties, so every backend
//! gives the same detections.
//!
//! # Parameters chosen here (the paper gives none)
//! Measured on the design half of the KITTI frames (`vv vehicles eval --half design`, the
//! energy analysis of `examples/vehicles_energy.rs`):
//! - weights: symmetry 0 (KITTI's cars are mostly seen obliquely; with the symmetry term no
//!   labelled car was the lowest box of its frame), gradient 1.5, distance 1.25, shadow
//!   1.25, shadow contrast 1 (ours, see the `energy` family), sides 0;
//! - boxes 1.3-5 m wide, 1.1-2.6 m high at their bottom row, height / width 0.3-1.2, at
//!   least 22 px high (the evaluation counts cars from 25 px), centres within 10 m of the
//!   camera's axis;
//! - 16 niches of 48, 12 generations a level, mutation 0.3, crossover 0.7, tournament 3,
//!   2 elite; seed energy -2, at most 4 vehicles a frame;
//! - the finest level searched is the half-size frame (621x187 for KITTI): the full-size
//!   level found fewer cars on the design half (36 % against 44 % at the same bound) at twice
//!   the time;
//! - detection energy -2.9: the lowest bound that keeps the design half under 0.5 false
//!   detections a frame (the target; -2.8 finds 44 % at 0.85).

pub mod baseline;
pub mod eval;
pub mod rig;

/// A box `(x0, y0, x1, y1)` in pixels, exclusive ends.
pub type BoxPx = (u32, u32, u32, u32);

use crate::camera::Camera;
use crate::cpu::distance::DistanceLut;
use crate::cpu::symmetry::{EdgeKind, Selection, SymmetryParams};
use crate::energy::{
    to_f64, DeviceEnergyMaps, DeviceEnergyTables, Individual, Weights, INVALID_ENERGY,
};
use crate::{Border, Context, DeviceImage, Error, Image, Recorder, Result};
use glam::DVec2;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// The most niches [`VehicleParams::niches`] may ask for (16 by default).
pub const MAX_NICHES: usize = 256;
/// The most individuals a niche (48 by default).
pub const MAX_NICHE_POPULATION: usize = 4096;
/// The most generations a level (12 by default). With the other two caps a frame's search
/// is bounded (about 10^9 energy evaluations at the worst), where an unchecked `u32` or
/// `usize` could ask for an allocation that fails or a search that never ends.
pub const MAX_GENERATIONS: u32 = 1000;

/// Parameters of the detector and its search.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleParams {
    /// Energy weights (each finite and >= 0).
    pub weights: Weights,
    /// The search's seed.
    pub seed: u64,
    /// Most niches (vehicles searched at once), 1 to [`MAX_NICHES`].
    pub niches: usize,
    /// Individuals a niche, 8 to [`MAX_NICHE_POPULATION`].
    pub niche_population: usize,
    /// Generations a finer level, 0 to [`MAX_GENERATIONS`].
    pub generations: u32,
    /// Tournament size.
    pub tournament: usize,
    /// Probability of crossover of a pair.
    pub crossover: f64,
    /// Probability of mutating each gene.
    pub mutation: f64,
    /// Individuals a niche copies unchanged to its next generation.
    pub elite: usize,
    /// Pyramid levels (1 = the frame only; 3 = 1/4, 1/2, full size).
    pub levels: u32,
    /// Plausible box widths, metres at the box's bottom row (1.3-5: a car's rear to a car
    /// seen from the side).
    pub width_m: (f64, f64),
    /// Plausible box heights, metres at the box's bottom row.
    pub height_m: (f64, f64),
    /// Plausible height / width of a box (0.3: a car from the side; 1.2: a van from
    /// behind).
    pub aspect: (f64, f64),
    /// The road band searched, metres either side of the camera.
    pub lateral_m: f64,
    /// An optional lane region (the lane module's output): `(left, right)` metres from the
    /// camera's axis on the ground; the box's bottom centre must lie within it.
    pub lane: Option<(f64, f64)>,
    /// Half the ego lane's width, metres.
    pub lane_half_m: f64,
    /// Sobel thresholds for the distance and symmetry maps.
    pub edge_threshold: i32,
    /// The distance emphasis' range, px.
    pub d_max: u32,
    /// The narrowest box searched, full-resolution px.
    pub min_width_px: u32,
    /// The lowest box searched, full-resolution px (vehicles further away than this height
    /// allows are not searched).
    pub min_height_px: u32,
    /// Most detections.
    pub max_vehicles: usize,
    /// The finest pyramid level searched (0: the frame itself; 1: half size).
    pub finest_level: u32,
    /// The height band of each level's grid: boxes this many level px high to twice that
    /// (the finest level also lower, the coarsest also higher), so that every box is scored
    /// at the resolution where it is about this size.
    pub band_px: u32,
    /// Largest energy of a niche's seed on the coarse grid.
    pub seed_energy: f64,
    /// Largest energy of a detection (the energy's float value; lower is better).
    pub max_energy: f64,
}

impl Default for VehicleParams {
    fn default() -> Self {
        VehicleParams {
            // Fitted on the design half (issue 16): symmetry off (it ranks KITTI's oblique
            // cars below the structure around them), shadow contrast on.
            weights: Weights {
                k_sim: 0.0,
                k_grad: 1.5,
                k_dist: 1.25,
                k_shadow: 1.25,
                k_contrast: 1.0,
                k_sides: 0.0,
            },
            seed: 0,
            niches: 16,
            niche_population: 48,
            generations: 12,
            tournament: 3,
            crossover: 0.7,
            mutation: 0.3,
            elite: 2,
            levels: 3,
            width_m: (1.3, 5.0),
            height_m: (1.1, 2.6),
            aspect: (0.3, 1.2),
            lateral_m: 10.0,
            lane: None,
            lane_half_m: 1.8,
            edge_threshold: 120,
            d_max: 12,
            min_width_px: 16,
            min_height_px: 22,
            max_vehicles: 4,
            finest_level: 1,
            band_px: 16,
            seed_energy: -2.0,
            max_energy: -2.9,
        }
    }
}

impl VehicleParams {
    fn check(&self) -> Result<()> {
        self.weights.to_q16()?;
        let w = &self.weights;
        for (arg, k) in [
            ("weights.k_sim", w.k_sim),
            ("weights.k_grad", w.k_grad),
            ("weights.k_dist", w.k_dist),
            ("weights.k_shadow", w.k_shadow),
            ("weights.k_contrast", w.k_contrast),
            ("weights.k_sides", w.k_sides),
        ] {
            if k < 0.0 {
                return Err(Error::invalid(arg, format!("must be >= 0, got {k}")));
            }
        }
        let pos = |arg: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::invalid(
                    arg,
                    format!("must be positive and finite, got {v}"),
                ))
            }
        };
        pos("width_m", self.width_m.0)?;
        pos("width_m", self.width_m.1 - self.width_m.0)?;
        pos("height_m", self.height_m.0)?;
        pos("height_m", self.height_m.1 - self.height_m.0)?;
        pos("aspect", self.aspect.0)?;
        pos("aspect", self.aspect.1 - self.aspect.0)?;
        pos("lateral_m", self.lateral_m)?;
        pos("lane_half_m", self.lane_half_m)?;
        if let Some((l, r)) = self.lane {
            if !(l.is_finite() && r.is_finite() && l < r) {
                return Err(Error::invalid(
                    "lane",
                    format!("needs finite left < right, got ({l}, {r})"),
                ));
            }
        }
        for (arg, e) in [
            ("max_energy", self.max_energy),
            ("seed_energy", self.seed_energy),
        ] {
            if !e.is_finite() {
                return Err(Error::invalid(arg, "must be finite"));
            }
        }
        for (arg, p) in [("crossover", self.crossover), ("mutation", self.mutation)] {
            if !(0.0..=1.0).contains(&p) {
                return Err(Error::invalid(arg, format!("a probability, got {p}")));
            }
        }
        if self.niche_population < 8
            || self.elite >= self.niche_population
            || self.tournament == 0
            || self.tournament > self.niche_population
            || self.niches == 0
        {
            return Err(Error::invalid(
                "niche_population",
                "at least 8 individuals a niche, fewer elite than individuals, a tournament of 1 to the niche's individuals, at least one niche",
            ));
        }
        if self.niches > MAX_NICHES {
            return Err(Error::invalid(
                "niches",
                format!("1..={MAX_NICHES}, got {}", self.niches),
            ));
        }
        if self.niche_population > MAX_NICHE_POPULATION {
            return Err(Error::invalid(
                "niche_population",
                format!("8..={MAX_NICHE_POPULATION}, got {}", self.niche_population),
            ));
        }
        if self.generations > MAX_GENERATIONS {
            return Err(Error::invalid(
                "generations",
                format!("0..={MAX_GENERATIONS}, got {}", self.generations),
            ));
        }
        if !(4..=1024).contains(&self.band_px) {
            return Err(Error::invalid(
                "band_px",
                format!("4..=1024 px, got {}", self.band_px),
            ));
        }
        if !(1..=5).contains(&self.levels) {
            return Err(Error::invalid(
                "levels",
                format!("1..=5 levels, got {}", self.levels),
            ));
        }
        if self.finest_level >= self.levels {
            return Err(Error::invalid(
                "finest_level",
                format!(
                    "must be below levels ({}), got {}",
                    self.levels, self.finest_level
                ),
            ));
        }
        Ok(())
    }
}

/// A detected vehicle (full-resolution pixels).
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleDetection {
    /// The box `(x0, y0, x1, y1)`, px, exclusive ends.
    pub bbox: BoxPx,
    /// The seven model parameters.
    pub model: Individual,
    /// The energy (float value of the Q32 integer; lower is better).
    pub energy: f64,
    /// `P(I|Z) ∝ exp(-E)` as a confidence: `1 / (1 + exp(E))`.
    pub confidence: f64,
    /// True when the box's centre at its bottom lies within the ego lane.
    pub in_ego_lane: bool,
}

/// The road band of one level: for each row taken as the bottom of a box, the ranges of the
/// box's width, height and centre column, in the level's pixels.
#[derive(Debug, Clone)]
struct Road {
    rows: Vec<Option<RowRange>>,
    valid_rows: Vec<i32>,
    aspect: (f64, f64),
}

#[derive(Debug, Clone, Copy)]
struct RowRange {
    w: (i32, i32),
    h: (i32, i32),
    c: (i32, i32),
}

/// The ground under image row `v` (full-resolution px) on the camera's axis: its distance
/// ahead (the ground `Y`, metres), the column of the camera's axis there and the pixels per
/// metre across; `None` above the horizon.
pub(crate) fn ground_row(cam: &Camera, v: f64) -> Option<(f64, f64, f64)> {
    let g = cam.pixel_to_ground(DVec2::new(cam.intrinsics.cx, v))?;
    let u0 = cam.ground_to_pixel(DVec2::new(cam.pose.lateral, g.y))?;
    let u1 = cam.ground_to_pixel(DVec2::new(cam.pose.lateral + 1.0, g.y))?;
    Some((g.y, u0.x, (u1.x - u0.x).abs()))
}

fn road(cam: &Camera, p: &VehicleParams, scale: f64, w: u32, h: u32) -> Road {
    let mut rows = vec![None; h as usize];
    let mut valid_rows = Vec::new();
    let (lo, hi) = p.lane.unwrap_or((-p.lateral_m, p.lateral_m));
    for v in 0..h as i32 {
        let vf = (v as f64 + 0.5) * scale - 0.5;
        let Some((ahead, _, ppm)) = ground_row(cam, vf) else {
            continue;
        };
        let ppm = ppm / scale;
        let px = |x: f64| {
            cam.ground_to_pixel(DVec2::new(x, ahead))
                .map(|q| q.x / scale)
        };
        let (Some(ul), Some(ur)) = (px(cam.pose.lateral + lo), px(cam.pose.lateral + hi)) else {
            continue;
        };
        let ppm_y = ppm * cam.intrinsics.fy / cam.intrinsics.fx;
        let wmax = ((p.width_m.1 * ppm).ceil() as i32).min(w as i32 - 2);
        let wmin = ((p.width_m.0 * ppm).floor() as i32)
            .max((p.min_width_px as f64 / scale).ceil() as i32)
            .max(6);
        let hmax = ((p.height_m.1 * ppm_y).ceil() as i32).min(v);
        let hmin = ((p.height_m.0 * ppm_y).floor() as i32)
            .max((p.min_height_px as f64 / scale).ceil() as i32)
            .max(5);
        if wmax < wmin || hmax < hmin {
            continue;
        }
        let (cl, cr) = (ul.min(ur), ul.max(ur));
        rows[v as usize] = Some(RowRange {
            w: (wmin, wmax),
            h: (hmin, hmax),
            c: (cl.floor() as i32, cr.ceil() as i32),
        });
        valid_rows.push(v);
    }
    Road {
        rows,
        valid_rows,
        aspect: p.aspect,
    }
}

/// A window of the search space a niche stays in (level pixels): the bottom row, width,
/// height and centre column ranges.
#[derive(Debug, Clone, Copy)]
struct Window {
    global: bool,
    bottom: (i32, i32),
    w: (i32, i32),
    h: (i32, i32),
    c: (i32, i32),
}

impl Window {
    fn around(ind: &Individual) -> Window {
        let dw = (ind.w / 4).max(2);
        let dh = (ind.h / 4).max(2);
        let b = ind.y + ind.h;
        let c = ind.x + ind.w / 2;
        Window {
            global: false,
            bottom: (b - dh, b + dh),
            w: (ind.w - dw, ind.w + dw),
            h: (ind.h - dh, ind.h + dh),
            c: (c - dw, c + dw),
        }
    }

    fn doubled(&self) -> Window {
        let d = |r: (i32, i32)| (2 * r.0, 2 * r.1 + 1);
        Window {
            global: self.global,
            bottom: d(self.bottom),
            w: d(self.w),
            h: d(self.h),
            c: d(self.c),
        }
    }
}

/// Clamps an individual into the road's constraints (and a niche's window) and the model's
/// bounds of a `w x h` level (the bottom row decides the allowed sizes and columns).
fn repair(ind: &mut Individual, r: &Road, win: Option<&Window>, w: u32, h: u32) -> bool {
    if r.valid_rows.is_empty() {
        return false;
    }
    let mut bottom = (ind.y + ind.h).clamp(0, h as i32 - 1);
    let win = win.filter(|w| !w.global);
    if let Some(win) = win {
        bottom = bottom.clamp(win.bottom.0, win.bottom.1.max(win.bottom.0));
    }
    if r.rows.get(bottom as usize).copied().flatten().is_none() {
        bottom = *r
            .valid_rows
            .iter()
            .min_by_key(|&&v| ((v - bottom).abs(), v))
            .unwrap();
    }
    let rr = r.rows[bottom as usize].unwrap();
    let mut bw = ind.w.clamp(rr.w.0, rr.w.1);
    let mut bh = ind.h.clamp(rr.h.0, rr.h.1);
    let mut c = ind.x + ind.w / 2;
    if let Some(win) = win {
        bw = bw.clamp(
            win.w.0.max(rr.w.0),
            win.w.1.min(rr.w.1).max(win.w.0.max(rr.w.0)),
        );
        bh = bh.clamp(
            win.h.0.max(rr.h.0),
            win.h.1.min(rr.h.1).max(win.h.0.max(rr.h.0)),
        );
        c = c.clamp(win.c.0, win.c.1);
    }
    bh = bh
        .min(bottom)
        .min((bw as f64 * r.aspect.1).floor() as i32)
        .max((bw as f64 * r.aspect.0).ceil() as i32);
    if bh < 4 || bw < 4 || bh > bottom {
        return false;
    }
    ind.w = bw;
    ind.h = bh;
    ind.y = bottom - bh;
    let c = c.clamp(rr.c.0, rr.c.1);
    ind.x = (c - bw / 2).clamp(0, (w as i32 - 1 - bw).max(0));
    ind.m = ind.m.clamp(2, bh - 1);
    ind.t = ind.t.clamp(1, ind.m - 1);
    ind.roof = ind.roof.clamp(0, ((bw - 1) / 2 - 1).max(0));
    ind.is_valid(w, h)
}

/// The nominal windshield, bumper and roof of a `bw x bh` box: 0.3 h, 0.8 h, 0.1 w.
fn nominal(x: i32, y: i32, bw: i32, bh: i32) -> Individual {
    Individual {
        x,
        y,
        w: bw,
        h: bh,
        t: ((bh as f64 * 0.3).round() as i32).max(1),
        m: ((bh as f64 * 0.8).round() as i32).max(2),
        roof: (bw as f64 * 0.1).round() as i32,
    }
}

/// Records the energy maps of one grey level already on the device, with the kernel
/// families: Sobel responses and their 8-bit strengths, the emphasised distances to the
/// thresholded edges, the vehicle symmetry accumulators (zeros when the symmetry weight is
/// 0). Nothing is read back.
pub fn record_energy_maps(
    rec: &mut Recorder<'_>,
    gray: &DeviceImage,
    p: &VehicleParams,
) -> Result<DeviceEnergyMaps> {
    let sx = rec.sobel(gray, 1, 0, 3, Border::Reflect101)?;
    let sy = rec.sobel(gray, 0, 1, 3, Border::Reflect101)?;
    let lut = DistanceLut::new(p.d_max)?;
    let (qv, qh) = rec.edge_distances(&sx, &sy, p.edge_threshold, p.edge_threshold)?;
    let sym = |kind| SymmetryParams {
        mode: Selection::Vehicle,
        kind,
        tv: p.edge_threshold,
        th: p.edge_threshold,
        d_min: 4,
        d_max: gray.width().min(240),
    };
    // With no symmetry weight the accumulators are not computed: zero votes (a fresh device
    // buffer is zeroed), the same energies.
    let (w, h) = gray.dimensions();
    let votes = |rec: &mut Recorder<'_>, kind| {
        if p.weights.k_sim != 0.0 {
            rec.symmetry_accumulate(&sx, &sy, &sym(kind))
        } else if rec.is_gpu() {
            rec.alloc_image(2 * w - 1, h, crate::PixelFormat::U32)
        } else {
            rec.upload(&Image::<u32>::filled(2 * w - 1, h, 0)?)
        }
    };
    Ok(DeviceEnergyMaps {
        gray: gray.clone(),
        gv: rec.edge_strength(&sx)?,
        gh: rec.edge_strength(&sy)?,
        dv: rec.distance_emphasis(&qv, &lut)?,
        dh: rec.distance_emphasis(&qh, &lut)?,
        sv: votes(rec, EdgeKind::Vertical)?,
        sh: votes(rec, EdgeKind::Horizontal)?,
    })
}

/// One pyramid level ready for the search.
struct Level {
    scale: f64,
    road: Road,
    tables: DeviceEnergyTables,
}

impl Level {
    fn size(&self) -> (u32, u32) {
        self.tables.dimensions()
    }
}

fn check_frame(frame: &Image<u8>, camera: &Camera, p: &VehicleParams) -> Result<()> {
    p.check()?;
    camera.validate()?;
    crate::image::ensure_not_empty("frame", frame)?;
    if frame.dimensions() != (camera.width, camera.height) {
        return Err(Error::invalid(
            "frame",
            format!(
                "is {}x{}, the camera {}x{}",
                frame.width(),
                frame.height(),
                camera.width,
                camera.height
            ),
        ));
    }
    Ok(())
}

/// One submission: the pyramid, every level's maps and energy tables, left on the device.
/// Index `k` is the level of scale `2^k`; `None` where the road leaves no box.
fn prepare(
    ctx: &Context,
    frame: &Image<u8>,
    camera: &Camera,
    p: &VehicleParams,
) -> Result<Vec<Option<Level>>> {
    let mut rec = ctx.recorder();
    let f = rec.upload(frame)?;
    let pyramid = rec.pyramid(&f, p.levels)?;
    let mut levels = Vec::with_capacity(pyramid.len());
    for (k, img) in pyramid.iter().enumerate() {
        let (w, h) = img.dimensions();
        let scale = (1u32 << k) as f64;
        let r = road(camera, p, scale, w, h);
        levels.push(
            if (k as u32) < p.finest_level || r.valid_rows.is_empty() || w < 16 || h < 16 {
                None
            } else {
                let maps = record_energy_maps(&mut rec, img, p)?;
                Some(Level {
                    scale,
                    road: r,
                    tables: rec.energy_tables(&maps)?,
                })
            },
        );
    }
    rec.submit()?;
    Ok(levels)
}

/// The exhaustive grid of a level (see the module docs), boxes `h + 1` level px high in
/// `heights` only.
fn grid(level: &Level, heights: (i32, i32)) -> Vec<Individual> {
    grid_of(&level.road, level.size(), heights)
}

/// [`grid`] over a road band of a `w x h` level. A box's left column is clamped into the
/// frame, so the centres left (right) of the frame all give the box at column 0 (at the
/// right edge): the grid walks its centre step only over the first of those, the frame and
/// the last, which bounds it by the frame's width whatever the camera (a camera turned
/// nearly across the road puts the band's columns millions of px outside the frame).
fn grid_of(road: &Road, (w, h): (u32, u32), heights: (i32, i32)) -> Vec<Individual> {
    let mut out = Vec::new();
    for &v in &road.valid_rows {
        let rr = road.rows[v as usize].unwrap();
        let mut bw = rr.w.0;
        while bw <= rr.w.1 {
            let a = road.aspect;
            let h0 =
                rr.h.0
                    .max((bw as f64 * a.0).ceil() as i32)
                    .max(heights.0 - 1);
            let h1 =
                rr.h.1
                    .min((bw as f64 * a.1).floor() as i32)
                    .min(heights.1 - 2);
            if h1 < h0 {
                bw = (bw + 1).max((bw as f64 * 1.12).round() as i32);
                continue;
            }
            let hs = [h0, ((h0 as f64 * h1 as f64).sqrt().round() as i32), h1];
            for (i, &bh) in hs.iter().enumerate() {
                if i > 0 && bh == hs[i - 1] {
                    continue;
                }
                let step = i64::from((bw / 8).max(1));
                let half = i64::from(bw / 2);
                let x_max = i64::from((w as i32 - 1 - bw).max(0));
                let (c0, c1) = (i64::from(rr.c.0), i64::from(rr.c.1));
                // The last centre of the walk whose box starts at or left of column 0 (or
                // the band's last, if that is further left).
                let mut c = if c0 < half {
                    c0 + ((half - c0) / step).min((c1 - c0).max(0) / step) * step
                } else {
                    c0
                };
                while c <= c1 {
                    let mut ind = nominal((c - half) as i32, v - bh, bw, bh);
                    if repair(&mut ind, road, None, w, h) && ind.w == bw && ind.h == bh {
                        out.push(ind);
                    }
                    if c - half >= x_max {
                        break;
                    }
                    c += step;
                }
            }
            bw = (bw + 1).max((bw as f64 * 1.12).round() as i32);
        }
    }
    out
}

/// The heights (`h + 1`, level px) of the grid of level `k` of `finest ..= coarsest`: each level
/// searches the boxes [`VehicleParams::band_px`] to twice that high, the finest everything
/// lower, the coarsest everything higher.
fn band(k: usize, finest: usize, coarsest: usize, p: &VehicleParams) -> (i32, i32) {
    let b = p.band_px as i32;
    let lo = if k == finest { 0 } else { b };
    let hi = if k == coarsest { i32::MAX / 2 } else { 2 * b };
    (lo, hi)
}

/// The parameters as a tie-break key (with the energy first, a total order).
fn params_key(i: &Individual) -> (i32, i32, i32, i32, i32, i32, i32) {
    (i.y, i.x, i.w, i.h, i.t, i.m, i.roof)
}

fn sort_scored(scored: &mut [(i64, Individual)]) {
    scored.sort_by_key(|(e, i)| (*e, params_key(i)));
}

fn level_box(ind: &Individual) -> BoxPx {
    (
        ind.x as u32,
        ind.y as u32,
        (ind.x + ind.w + 1) as u32,
        (ind.y + ind.h + 1) as u32,
    )
}

/// A scored individual of level `k` (scale `2^k`).
type Scored = (i64, usize, Individual);

/// The box of level `k`'s individual at full resolution.
fn full_box(k: usize, ind: &Individual) -> BoxPx {
    let b = level_box(ind);
    let s = 1u32 << k;
    (b.0 * s, b.1 * s, b.2 * s, b.3 * s)
}

/// Sorts by energy, then level and parameters (a total order).
fn sort_levels(list: &mut [Scored]) {
    list.sort_by_key(|(e, k, i)| (*e, *k, params_key(i)));
}

/// The lowest-energy individuals of a sorted list with overlaps (IoU > 0.3 at full
/// resolution) removed, at most `n`, each at most `bound`.
fn distinct(sorted: &[Scored], n: usize, bound: f64) -> Vec<Scored> {
    let mut out: Vec<Scored> = Vec::new();
    for &(e, k, ind) in sorted {
        if out.len() >= n || e == INVALID_ENERGY || to_f64(e) > bound {
            break;
        }
        let b = full_box(k, &ind);
        if out.iter().all(|o| eval::iou(full_box(o.1, &o.2), b) <= 0.3) {
            out.push((e, k, ind));
        }
    }
    out
}

fn doubled(s: &Individual) -> Individual {
    Individual {
        x: s.x * 2,
        y: s.y * 2,
        w: s.w * 2,
        h: s.h * 2,
        t: s.t * 2,
        m: s.m * 2,
        roof: s.roof * 2,
    }
}

/// A mutation of `c` (each gene with probability `p.mutation`, by up to a twelfth of the
/// width), then repaired into the niche's window.
fn mutate(
    rng: &mut Pcg64,
    mut c: Individual,
    p: &VehicleParams,
    level: &Level,
    win: &Window,
) -> Option<Individual> {
    let (w, h) = level.size();
    let step = (c.w / 12).max(1);
    let mut m = |v: &mut i32, s: i32| {
        if rng.random_bool(p.mutation) {
            *v += rng.random_range(-s..=s);
        }
    };
    let mut bottom = c.y + c.h;
    m(&mut c.x, step);
    m(&mut bottom, step);
    m(&mut c.w, step);
    m(&mut c.h, step);
    m(&mut c.t, (step / 2).max(1));
    m(&mut c.m, (step / 2).max(1));
    m(&mut c.roof, (step / 2).max(1));
    c.y = bottom - c.h;
    repair(&mut c, &level.road, Some(win), w, h).then_some(c)
}

/// The genetic search of every niche on one level, one dispatch a generation for all;
/// returns each niche's best (energy, individual).
fn search_niches(
    ctx: &Context,
    level: &Level,
    p: &VehicleParams,
    seeds: &[(Individual, Window)],
    rng: &mut Pcg64,
) -> Result<Vec<(i64, Individual)>> {
    let n = p.niche_population;
    let mut pops: Vec<Vec<Individual>> = seeds
        .iter()
        .map(|(s, win)| {
            let mut pop = if win.global { Vec::new() } else { vec![*s] };
            if win.global {
                // A search over the whole road: random individuals.
                let (w, h) = level.size();
                let r = &level.road;
                while pop.len() < n {
                    let v = r.valid_rows[rng.random_range(0..r.valid_rows.len())];
                    let rr = r.rows[v as usize].unwrap();
                    let bw = rng.random_range(rr.w.0..=rr.w.1);
                    let bh = rng.random_range(rr.h.0..=rr.h.1);
                    let c = rng.random_range(rr.c.0..=rr.c.1.max(rr.c.0));
                    let mut ind = nominal(c - bw / 2, v - bh, bw, bh);
                    if repair(&mut ind, r, None, w, h) {
                        pop.push(ind);
                    }
                }
            }
            let mut tries = 0;
            while pop.len() < n && tries < 8 * n {
                tries += 1;
                if let Some(c) = mutate(rng, *s, p, level, win) {
                    pop.push(c);
                }
            }
            while pop.len() < n {
                pop.push(*s);
            }
            pop
        })
        .collect();
    let mut best: Vec<(i64, Individual)> = seeds.iter().map(|s| (i64::MAX, s.0)).collect();
    for g in 0..=p.generations {
        let all: Vec<Individual> = pops.iter().flatten().copied().collect();
        let e = level.tables.energies(ctx, &all, &p.weights)?;
        for (k, pop) in pops.iter_mut().enumerate() {
            let mut scored: Vec<(i64, Individual)> = e[k * n..(k + 1) * n]
                .iter()
                .copied()
                .zip(pop.iter().copied())
                .collect();
            sort_scored(&mut scored);
            if scored[0].0 < best[k].0 {
                best[k] = scored[0];
            }
            if g == p.generations {
                continue;
            }
            let win = &seeds[k].1;
            let mut next: Vec<Individual> = scored.iter().take(p.elite).map(|s| s.1).collect();
            let pick = |rng: &mut Pcg64| {
                let mut b = rng.random_range(0..n);
                for _ in 1..p.tournament {
                    b = b.min(rng.random_range(0..n));
                }
                scored[b].1
            };
            while next.len() < n {
                let (a, b) = (pick(rng), pick(rng));
                let mut c = a;
                if rng.random_bool(p.crossover) {
                    let ga = [a.x, a.y + a.h, a.w, a.h, a.t, a.m, a.roof];
                    let gb = [b.x, b.y + b.h, b.w, b.h, b.t, b.m, b.roof];
                    let mut gc = [0i32; 7];
                    for i in 0..6 {
                        gc[i] = if rng.random_bool(0.5) { ga[i] } else { gb[i] };
                    }
                    c = Individual {
                        x: gc[0],
                        y: gc[1] - gc[3],
                        w: gc[2],
                        h: gc[3],
                        t: gc[4],
                        m: gc[5],
                        roof: gc[6],
                    };
                }
                next.push(mutate(rng, c, p, level, win).unwrap_or(a));
            }
            *pop = next;
        }
    }
    Ok(best)
}

/// Streams grey `frames` of `camera`'s size (any iterator; see [`crate::stream`]):
/// [`detect_vehicles`] of each frame, in order, in bounded batches.
pub fn stream_vehicles<'s>(
    ctx: &'s Context,
    frames: impl IntoIterator<Item = Result<Image<u8>>> + 's,
    camera: &'s Camera,
    p: &'s VehicleParams,
    opts: crate::stream::StreamOptions,
) -> crate::stream::FrameStream<'s, u8, Vec<Result<Vec<VehicleDetection>>>, Vec<VehicleDetection>> {
    let px = camera.width as usize * camera.height as usize;
    match crate::stream::batch_of(ctx, opts, px) {
        Ok(batch) => crate::stream::FrameStream::new(
            frames.into_iter(),
            batch,
            move |f: &[&Image<u8>]| {
                Ok(f.iter()
                    .map(|f| detect_vehicles(ctx, f, camera, p))
                    .collect())
            },
            Ok,
        ),
        Err(e) => crate::stream::FrameStream::failed(e),
    }
}

/// Detects vehicles in a grey frame of the camera's size (see the module docs).
pub fn detect_vehicles(
    ctx: &Context,
    frame: &Image<u8>,
    camera: &Camera,
    p: &VehicleParams,
) -> Result<Vec<VehicleDetection>> {
    check_frame(frame, camera, p)?;
    let levels = prepare(ctx, frame, camera, p)?;
    let (Some(fine_k), Some(coarse_k)) = (
        levels.iter().position(|l| l.is_some()),
        levels.iter().rposition(|l| l.is_some()),
    ) else {
        return Ok(Vec::new());
    };
    // 1. Each level's grid over the boxes of its height band, all in full-resolution terms.
    let mut all: Vec<Scored> = Vec::new();
    for (k, level) in levels.iter().enumerate() {
        let Some(level) = level else {
            continue;
        };
        let pop = grid(level, band(k, fine_k, coarse_k, p));
        if pop.is_empty() {
            continue;
        }
        let e = level.tables.energies(ctx, &pop, &p.weights)?;
        all.extend(
            e.into_iter()
                .zip(pop)
                .filter(|&(e, _)| e != INVALID_ENERGY && to_f64(e) <= p.seed_energy)
                .map(|(e, i)| (e, k, i)),
        );
    }
    sort_levels(&mut all);
    // 2. Niches: the lowest distinct boxes over all levels.
    let niches: Vec<(usize, Individual)> = distinct(&all, p.niches, p.seed_energy)
        .into_iter()
        .map(|(_, k, i)| (k, i))
        .collect();
    // 3. Each niche refined one level finer (on its own level at full resolution), all
    // niches of a level in one dispatch a generation.
    let mut rng = Pcg64::seed_from_u64(p.seed);
    let mut best: Vec<Scored> = Vec::new();
    for (k, level) in levels.iter().enumerate() {
        let Some(level) = level else {
            continue;
        };
        let (w, h) = level.size();
        let mut seeds = Vec::new();
        for &(nk, ind) in &niches {
            let (seed, win) = if nk == k + 1 {
                (doubled(&ind), Window::around(&ind).doubled())
            } else if nk == fine_k && k == fine_k {
                (ind, Window::around(&ind))
            } else {
                continue;
            };
            let mut s = seed;
            if repair(&mut s, &level.road, Some(&win), w, h) {
                seeds.push((s, win));
            }
        }
        if seeds.is_empty() {
            continue;
        }
        for (e, i) in search_niches(ctx, level, p, &seeds, &mut rng)? {
            best.push((e, k, i));
        }
    }
    sort_levels(&mut best);
    let kept = distinct(&best, p.max_vehicles, p.max_energy);
    let mut out: Vec<VehicleDetection> = Vec::new();
    for (e, k, ind) in kept {
        let scale = (1u32 << k) as f64;
        let up = |v: i32| (v as f64 * scale).round() as u32;
        let bbox = (
            up(ind.x),
            up(ind.y),
            up(ind.x + ind.w + 1).min(camera.width),
            up(ind.y + ind.h + 1).min(camera.height),
        );
        let centre = DVec2::new((bbox.0 + bbox.2) as f64 / 2.0, bbox.3 as f64 - 0.5);
        let in_ego_lane = camera
            .pixel_to_ground(centre)
            .is_some_and(|g| (g.x - camera.pose.lateral).abs() <= p.lane_half_m);
        let energy = to_f64(e);
        out.push(VehicleDetection {
            bbox,
            model: Individual {
                x: up(ind.x) as i32,
                y: up(ind.y) as i32,
                w: up(ind.w) as i32,
                h: up(ind.h) as i32,
                t: up(ind.t) as i32,
                m: up(ind.m) as i32,
                roof: up(ind.roof) as i32,
            },
            energy,
            confidence: 1.0 / (1.0 + energy.exp()),
            in_ego_lane,
        });
    }
    Ok(out)
}

/// The energy and the search measured apart on one frame (the offline analysis of issue 16;
/// not the detector).
#[derive(Debug, Clone, PartialEq)]
pub struct EnergyAnalysis {
    /// The level analysed (scale `2^level`).
    pub level: usize,
    /// Individuals of the exhaustive grid.
    pub grid_size: usize,
    /// The grid's lowest energy.
    pub grid_min: f64,
    /// The lowest energy a global genetic search (the paper's: random individuals over the
    /// whole road, population 384, 100 generations) reaches on the same level.
    pub ga_min: f64,
    /// Per labelled vehicle: its box, the energy of the model fitted to it (the best of 48
    /// windshield, bumper and roof choices; `None` outside the road's constraints), and the
    /// number of distinct wrong boxes (grid boxes, overlaps suppressed at IoU > 0.3, that
    /// overlap no labelled object) of lower energy: 0 means the energy ranks the vehicle
    /// first.
    pub truths: Vec<(BoxPx, Option<f64>, usize)>,
    /// The energy of each distinct wrong box, lowest first (at most 200).
    pub wrong: Vec<f64>,
    /// The distinct wrong boxes (full-resolution px), in the order of `wrong`.
    pub wrong_boxes: Vec<BoxPx>,
    /// The per-term values (symmetry, gradient, distance, shadow, shadow contrast, sides; each in [0, 1]) of each
    /// truth's fitted model and of each distinct wrong box, for fitting the weights.
    pub truth_terms: Vec<[f64; 6]>,
    /// See `truth_terms`.
    pub wrong_terms: Vec<[f64; 6]>,
}

/// The energy analysis of one frame at pyramid level `level`: `truths` are the labelled
/// vehicles' boxes, `others` every other labelled box (full-resolution px).
pub fn analyse_energy(
    ctx: &Context,
    frame: &Image<u8>,
    camera: &Camera,
    p: &VehicleParams,
    level: usize,
    truths: &[BoxPx],
    others: &[BoxPx],
) -> Result<EnergyAnalysis> {
    check_frame(frame, camera, p)?;
    let levels = prepare(ctx, frame, camera, p)?;
    let lv = levels
        .get(level)
        .and_then(|l| l.as_ref())
        .ok_or_else(|| Error::invalid("level", "no such level with a road"))?;
    let (w, h) = lv.size();
    let pop = grid(lv, (0, i32::MAX / 2));
    let e = lv.tables.energies(ctx, &pop, &p.weights)?;
    let mut scored: Vec<(i64, Individual)> = e.into_iter().zip(pop.iter().copied()).collect();
    sort_scored(&mut scored);
    let s = lv.scale;
    let to_level = |b: BoxPx| {
        (
            (b.0 as f64 / s).round() as u32,
            (b.1 as f64 / s).round() as u32,
            (b.2 as f64 / s).round() as u32,
            (b.3 as f64 / s).round() as u32,
        )
    };
    let labelled: Vec<_> = truths.iter().chain(others).map(|&b| to_level(b)).collect();
    let wrong_all: Vec<(i64, Individual)> = scored
        .iter()
        .copied()
        .filter(|(_, i)| labelled.iter().all(|&l| eval::iou(level_box(i), l) < 0.3))
        .collect();
    let wrong_sel: Vec<(i64, Individual)> = distinct(
        &wrong_all
            .iter()
            .map(|&(e, i)| (e, level, i))
            .collect::<Vec<_>>(),
        200,
        f64::INFINITY,
    )
    .into_iter()
    .map(|(e, _, i)| (e, i))
    .collect();
    let unit = |k: usize| {
        let mut v = [0.0; 6];
        v[k] = 1.0;
        Weights {
            k_sim: v[0],
            k_grad: v[1],
            k_dist: v[2],
            k_shadow: v[3],
            k_contrast: v[4],
            k_sides: v[5],
        }
    };
    let terms = |inds: &[Individual]| -> Result<Vec<[f64; 6]>> {
        let mut out = vec![[0.0; 6]; inds.len()];
        if inds.is_empty() {
            return Ok(out);
        }
        for k in 0..6 {
            for (o, e) in out.iter_mut().zip(lv.tables.energies(ctx, inds, &unit(k))?) {
                o[k] = -to_f64(e);
            }
        }
        Ok(out)
    };
    let mut out_truths = Vec::new();
    let mut fitted = Vec::new();
    for &t in truths {
        let b = to_level(t);
        let (bw, bh) = ((b.2 - b.0) as i32 - 1, (b.3 - b.1) as i32 - 1);
        let mut cands = Vec::new();
        for tf in [0.2, 0.3, 0.4, 0.5] {
            for mf in [0.6, 0.7, 0.8, 0.9] {
                for rf in [0.0, 0.1, 0.2] {
                    let ind = Individual {
                        x: b.0 as i32,
                        y: b.1 as i32,
                        w: bw,
                        h: bh,
                        t: ((bh as f64 * tf).round() as i32).max(1),
                        m: (bh as f64 * mf).round() as i32,
                        roof: (bw as f64 * rf).round() as i32,
                    };
                    if ind.is_valid(w, h) {
                        cands.push(ind);
                    }
                }
            }
        }
        let best = if cands.is_empty() {
            None
        } else {
            let e = lv.tables.energies(ctx, &cands, &p.weights)?;
            let mut sc: Vec<(i64, Individual)> = e.into_iter().zip(cands).collect();
            sort_scored(&mut sc);
            Some(sc[0])
        };
        let rank = best.map_or(wrong_sel.len(), |(e, _)| {
            wrong_sel.iter().filter(|w| w.0 < e).count()
        });
        out_truths.push((t, best.map(|b| to_f64(b.0)), rank));
        if let Some(b) = best {
            fitted.push(b.1);
        }
    }
    let wrong_inds: Vec<Individual> = wrong_sel.iter().map(|w| w.1).collect();
    let gp = VehicleParams {
        niche_population: 384,
        generations: 100,
        elite: 6,
        ..p.clone()
    };
    let all = Window {
        global: true,
        bottom: (0, 0),
        w: (0, 0),
        h: (0, 0),
        c: (0, 0),
    };
    let mut rng = Pcg64::seed_from_u64(p.seed);
    let ga = search_niches(ctx, lv, &gp, &[(scored[0].1, all)], &mut rng)?;
    Ok(EnergyAnalysis {
        level,
        grid_size: pop.len(),
        grid_min: scored.first().map_or(f64::INFINITY, |s| to_f64(s.0)),
        ga_min: to_f64(ga[0].0),
        truths: out_truths,
        wrong: wrong_sel.iter().map(|w| to_f64(w.0)).collect(),
        wrong_boxes: wrong_sel
            .iter()
            .map(|w| {
                let b = level_box(&w.1);
                let up = |v: u32| (v as f64 * s).round() as u32;
                (up(b.0), up(b.1), up(b.2), up(b.3))
            })
            .collect(),
        truth_terms: terms(&fitted)?,
        wrong_terms: terms(&wrong_inds)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one_row(c: (i32, i32)) -> Road {
        let mut rows = vec![None; 48];
        rows[40] = Some(RowRange {
            w: (6, 40),
            h: (5, 30),
            c,
        });
        Road {
            rows,
            valid_rows: vec![40],
            aspect: (0.3, 1.2),
        }
    }

    /// The walk before the bound: every centre of the band, duplicates of the clamped edge
    /// boxes kept.
    fn every_centre(road: &Road, (w, h): (u32, u32)) -> Vec<Individual> {
        let mut out = Vec::new();
        for &v in &road.valid_rows {
            let rr = road.rows[v as usize].unwrap();
            let mut bw = rr.w.0;
            while bw <= rr.w.1 {
                let h0 = rr.h.0.max((bw as f64 * road.aspect.0).ceil() as i32);
                let h1 = rr.h.1.min((bw as f64 * road.aspect.1).floor() as i32);
                if h1 >= h0 {
                    let hs = [h0, ((h0 as f64 * h1 as f64).sqrt().round() as i32), h1];
                    for (i, &bh) in hs.iter().enumerate() {
                        if i > 0 && bh == hs[i - 1] {
                            continue;
                        }
                        let mut c = rr.c.0;
                        while c <= rr.c.1 {
                            let mut ind = nominal(c - bw / 2, v - bh, bw, bh);
                            if repair(&mut ind, road, None, w, h) && ind.w == bw && ind.h == bh {
                                out.push(ind);
                            }
                            c += (bw / 8).max(1);
                        }
                    }
                }
                bw = (bw + 1).max((bw as f64 * 1.12).round() as i32);
            }
        }
        out.dedup();
        out
    }

    #[test]
    fn the_grid_is_every_centre_without_repeated_edge_boxes() {
        let mut bands = vec![
            (-90, 150),
            (-7, 20),
            (10, 11),
            (30, 300),
            (-300, -200),
            (70, 90),
        ];
        for a in (-130..200).step_by(23) {
            bands.extend((0..260).step_by(29).map(|d| (a, a + d)));
        }
        for c in bands {
            let road = one_row(c);
            assert_eq!(
                grid_of(&road, (64, 48), (0, i32::MAX / 2)),
                every_centre(&road, (64, 48)),
                "centres {c:?}"
            );
        }
    }

    #[test]
    fn a_band_far_outside_the_frame_gives_a_grid_bounded_by_the_frame() {
        // Saturated columns (a camera turned across the road) once made the walk push
        // billions of copies of the edge boxes.
        let road = one_row((i32::MIN, i32::MAX));
        let g = grid_of(&road, (64, 48), (0, i32::MAX / 2));
        assert!(!g.is_empty());
        // Widths 6..=40 (at most 16 of them), 3 heights, at most 64 + 2 columns.
        assert!(g.len() <= 16 * 3 * 66, "{} boxes", g.len());
        assert!(g.iter().all(|i| i.is_valid(64, 48)));
        assert!(g.iter().any(|i| i.x == 0) && g.iter().any(|i| i.x + i.w == 63));
    }

    #[test]
    fn a_camera_turned_from_the_road_gives_a_grid_bounded_by_the_frame() {
        use crate::camera::{Distortion, Intrinsics, Pose};
        // Yawed 30 degrees, the road band's columns reach 144,000 px at the horizon: the
        // unbounded walk pushed hundreds of millions of boxes (a robustness run was killed
        // at 24 GB).
        let cam = Camera {
            width: 200,
            height: 150,
            intrinsics: Intrinsics {
                fx: 200.0,
                fy: 200.0,
                cx: 100.0,
                cy: 75.0,
                distortion: Distortion::default(),
            },
            pose: Pose {
                height: 1.5,
                pitch: 5f64.to_radians(),
                yaw: 30f64.to_radians(),
                roll: 0.0,
                lateral: 0.0,
                longitudinal: 0.0,
            },
        };
        let road = road(&cam, &VehicleParams::default(), 1.0, 200, 150);
        let far = road
            .valid_rows
            .iter()
            .map(|&v| road.rows[v as usize].unwrap().c.1)
            .max()
            .unwrap();
        assert!(far > 100_000, "the band reaches column {far}");
        let g = grid_of(&road, (200, 150), (0, i32::MAX / 2));
        // At most 3 heights of ~20 widths at 202 columns a row.
        let bound = road.valid_rows.len() * 20 * 3 * 202;
        assert!(!g.is_empty() && g.len() <= bound, "{} boxes", g.len());
    }
}
