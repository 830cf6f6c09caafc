//! IVVI's vehicle detector (seed 002, Section 5): a genetic search over the seven-parameter
//! vehicle model, minimising the energy of the `energy` family.
//!
//! One submission builds the pyramid (the filter family's `pyrDown`) and, for every level,
//! the feature maps — Sobel responses and their 8-bit strengths, the distance family's
//! emphasised distances to vertical and horizontal edges, the symmetry family's vehicle
//! accumulators — and their energy tables, all left on the device. The search then runs the
//! levels coarsest first; each generation uploads its population and reads back only the
//! energies.
//!
//! The search is constrained by the road: for each image row taken as the vehicle's contact
//! with the ground, the camera model gives the metres per pixel there, hence the plausible
//! widths ([`VehicleParams::width_m`]) and the columns of the road band
//! ([`VehicleParams::lateral_m`] either side of the camera). Deterministic: a seeded
//! `rand_pcg` generator, tournament selection, uniform crossover, bounded mutations,
//! elitism, and a stop when the best energy has not improved for
//! [`VehicleParams::patience`] generations. The best individuals of a level, doubled, seed
//! the next.

pub mod baseline;
pub mod eval;

use crate::camera::Camera;
use crate::cpu::distance::DistanceLut;
use crate::cpu::symmetry::{EdgeKind, Selection, SymmetryParams};
use crate::energy::{to_f64, DeviceEnergyMaps, Individual, Weights, INVALID_ENERGY};
use crate::{Border, Context, DeviceImage, Error, Image, Recorder, Result};
use glam::DVec2;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// Parameters of the detector and its search.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleParams {
    /// Energy weights.
    pub weights: Weights,
    /// The search's seed.
    pub seed: u64,
    /// Individuals a generation.
    pub population: usize,
    /// Most generations a level.
    pub generations: u32,
    /// Stop a level when the best energy has not improved for this many generations.
    pub patience: u32,
    /// Tournament size.
    pub tournament: usize,
    /// Probability of crossover of a pair.
    pub crossover: f64,
    /// Probability of mutating each gene.
    pub mutation: f64,
    /// Individuals copied unchanged to the next generation.
    pub elite: usize,
    /// Pyramid levels (1 = the frame only; 3 = 1/4, 1/2, full size).
    pub levels: u32,
    /// Plausible vehicle widths, metres.
    pub width_m: (f64, f64),
    /// Plausible height / width of a vehicle's rear.
    pub aspect: (f64, f64),
    /// The road band searched, metres either side of the camera.
    pub lateral_m: f64,
    /// Half the ego lane's width, metres.
    pub lane_half_m: f64,
    /// Sobel thresholds for the distance and symmetry maps.
    pub edge_threshold: i32,
    /// The distance emphasis' range, px.
    pub d_max: u32,
    /// The narrowest box searched, full-resolution px.
    pub min_width_px: u32,
    /// Most detections.
    pub max_vehicles: usize,
    /// Largest energy of a detection (the energy's float value; lower is better).
    pub max_energy: f64,
}

impl Default for VehicleParams {
    fn default() -> Self {
        VehicleParams {
            weights: Weights::default(),
            seed: 0,
            population: 384,
            generations: 100,
            patience: 20,
            tournament: 3,
            crossover: 0.7,
            mutation: 0.25,
            elite: 6,
            levels: 3,
            width_m: (1.4, 2.6),
            aspect: (0.55, 1.25),
            lateral_m: 7.0,
            lane_half_m: 1.8,
            edge_threshold: 120,
            d_max: 12,
            min_width_px: 16,
            max_vehicles: 4,
            max_energy: -1.0,
        }
    }
}

impl VehicleParams {
    fn check(&self) -> Result<()> {
        self.weights.to_q16()?;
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
        pos("aspect", self.aspect.0)?;
        pos("aspect", self.aspect.1 - self.aspect.0)?;
        pos("lateral_m", self.lateral_m)?;
        pos("lane_half_m", self.lane_half_m)?;
        if !self.max_energy.is_finite() {
            return Err(Error::invalid("max_energy", "must be finite"));
        }
        for (arg, p) in [("crossover", self.crossover), ("mutation", self.mutation)] {
            if !(0.0..=1.0).contains(&p) {
                return Err(Error::invalid(arg, format!("a probability, got {p}")));
            }
        }
        if self.population < 8 || self.elite >= self.population || self.tournament == 0 {
            return Err(Error::invalid(
                "population",
                "at least 8 individuals, fewer elite than individuals, a tournament of 1 or more",
            ));
        }
        if !(1..=4).contains(&self.levels) || self.generations == 0 {
            return Err(Error::invalid(
                "levels",
                "1..=4 levels and at least one generation",
            ));
        }
        Ok(())
    }
}

/// A detected vehicle (full-resolution pixels).
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleDetection {
    /// The box `(x0, y0, x1, y1)`, px, exclusive ends.
    pub bbox: (u32, u32, u32, u32),
    /// The seven model parameters.
    pub model: Individual,
    /// The energy (float value of the Q32 integer; lower is better).
    pub energy: f64,
    /// `P(I|Z) ∝ exp(-E)` as a confidence: `1 / (1 + exp(E))`.
    pub confidence: f64,
    /// True when the box's centre at its bottom lies within the ego lane.
    pub in_ego_lane: bool,
}

/// The road band of one level: for each row taken as the bottom of a box, the width range
/// and the column range, in the level's pixels.
struct Road {
    rows: Vec<Option<(i32, i32, i32, i32)>>, // (w_min, w_max, x_min, x_max) of the box
    valid_rows: Vec<i32>,
}

fn road(cam: &Camera, p: &VehicleParams, scale: f64, w: u32, h: u32) -> Road {
    let mut rows = vec![None; h as usize];
    let mut valid_rows = Vec::new();
    for v in 0..h as i32 {
        let vf = (v as f64 + 0.5) * scale - 0.5;
        let Some(g) = cam.pixel_to_ground(DVec2::new(cam.intrinsics.cx, vf)) else {
            continue;
        };
        let px = |x: f64| cam.ground_to_pixel(DVec2::new(x, g.y)).map(|q| q.x / scale);
        let (Some(u0), Some(u1), Some(ul), Some(ur)) = (
            px(cam.pose.lateral),
            px(cam.pose.lateral + 1.0),
            px(cam.pose.lateral - p.lateral_m),
            px(cam.pose.lateral + p.lateral_m),
        ) else {
            continue;
        };
        let ppm = (u1 - u0).abs();
        let (wmin, wmax) = (
            (p.width_m.0 * ppm).floor() as i32,
            (p.width_m.1 * ppm).ceil() as i32,
        );
        let wmax = wmax.min(w as i32 - 2);
        let wmin = wmin
            .max((p.min_width_px as f64 / scale).ceil() as i32)
            .max(6);
        if wmax < wmin {
            continue;
        }
        // The box's centre within the band, the box inside the image.
        let (cl, cr) = (ul.min(ur), ul.max(ur));
        rows[v as usize] = Some((wmin, wmax, cl.floor() as i32, cr.ceil() as i32));
        valid_rows.push(v);
    }
    Road { rows, valid_rows }
}

/// Clamps an individual into the road's constraints and the model's bounds of a `w x h`
/// level (the bottom row decides the allowed widths and columns).
fn repair(ind: &mut Individual, r: &Road, p: &VehicleParams, w: u32, h: u32) -> bool {
    if r.valid_rows.is_empty() {
        return false;
    }
    let mut bottom = (ind.y + ind.h).clamp(0, h as i32 - 1);
    if r.rows[bottom as usize].is_none() {
        // The nearest allowed row.
        bottom = *r
            .valid_rows
            .iter()
            .min_by_key(|&&v| ((v - bottom).abs(), v))
            .unwrap();
    }
    let (wmin, wmax, cl, cr) = r.rows[bottom as usize].unwrap();
    ind.w = ind.w.clamp(wmin, wmax);
    let hmin = ((ind.w as f64 * p.aspect.0).round() as i32).max(4);
    let hmax = ((ind.w as f64 * p.aspect.1).round() as i32).min(bottom);
    if hmax < hmin {
        return false;
    }
    ind.h = ind.h.clamp(hmin, hmax);
    ind.y = bottom - ind.h;
    let c = (ind.x + ind.w / 2).clamp(cl, cr);
    ind.x = (c - ind.w / 2).clamp(0, w as i32 - 1 - ind.w);
    ind.m = ind.m.clamp(2, ind.h - 1);
    ind.t = ind.t.clamp(1, ind.m - 1);
    ind.roof = ind.roof.clamp(0, (ind.w - 1) / 2 - 1).max(0);
    ind.is_valid(w, h)
}

fn random_individual(rng: &mut Pcg64, r: &Road, p: &VehicleParams, w: u32, h: u32) -> Individual {
    for _ in 0..64 {
        let bottom = r.valid_rows[rng.random_range(0..r.valid_rows.len())];
        let (wmin, wmax, cl, cr) = r.rows[bottom as usize].unwrap();
        let bw = rng.random_range(wmin..=wmax);
        let bh = (bw as f64 * rng.random_range(p.aspect.0..p.aspect.1)).round() as i32;
        let mut ind = Individual {
            x: rng.random_range(cl..=cr.max(cl)) - bw / 2,
            y: bottom - bh,
            w: bw,
            h: bh,
            t: (bh as f64 * rng.random_range(0.15..0.45)) as i32,
            m: (bh as f64 * rng.random_range(0.6..0.9)) as i32,
            roof: (bw as f64 * rng.random_range(0.0..0.2)) as i32,
        };
        if repair(&mut ind, r, p, w, h) {
            return ind;
        }
    }
    Individual::default()
}

/// Records the energy maps of one grey level already on the device, with the kernel
/// families: Sobel responses and their 8-bit strengths, the emphasised distances to the
/// thresholded edges, the vehicle symmetry accumulators. Nothing is read back.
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
    Ok(DeviceEnergyMaps {
        gray: gray.clone(),
        gv: rec.edge_strength(&sx)?,
        gh: rec.edge_strength(&sy)?,
        dv: rec.distance_emphasis(&qv, &lut)?,
        dh: rec.distance_emphasis(&qh, &lut)?,
        sv: rec.symmetry_accumulate(&sx, &sy, &sym(EdgeKind::Vertical))?,
        sh: rec.symmetry_accumulate(&sx, &sy, &sym(EdgeKind::Horizontal))?,
    })
}

fn iou(a: (u32, u32, u32, u32), b: (u32, u32, u32, u32)) -> f64 {
    crate::pipelines::signs::iou(a, b)
}

/// Detects vehicles in a grey frame of the camera's size (see the module docs).
pub fn detect_vehicles(
    ctx: &Context,
    frame: &Image<u8>,
    camera: &Camera,
    p: &VehicleParams,
) -> Result<Vec<VehicleDetection>> {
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
    // One submission: the pyramid, every level's maps and energy tables, all on the device.
    let mut rec = ctx.recorder();
    let f = rec.upload(frame)?;
    let levels = rec.pyramid(&f, p.levels)?;
    let mut tables = Vec::with_capacity(levels.len());
    for (k, img) in levels.iter().enumerate() {
        let (w, h) = img.dimensions();
        let r = road(camera, p, (1u32 << k) as f64, w, h);
        tables.push(if r.valid_rows.is_empty() || w < 16 || h < 16 {
            None
        } else {
            let maps = record_energy_maps(&mut rec, img, p)?;
            Some((r, rec.energy_tables(&maps)?))
        });
    }
    rec.submit()?;
    let mut rng = Pcg64::seed_from_u64(p.seed);
    let mut seeds: Vec<Individual> = Vec::new();
    let mut last: Vec<(i64, Individual)> = Vec::new();
    let mut scale = 1.0;
    for (k, level) in tables.iter().enumerate().rev() {
        let Some((r, tables)) = level else {
            continue;
        };
        let (w, h) = tables.dimensions();
        scale = (1u32 << k) as f64;
        // The previous level's best, doubled, then random individuals.
        let mut pop: Vec<Individual> = seeds
            .iter()
            .map(|s| Individual {
                x: s.x * 2,
                y: s.y * 2,
                w: s.w * 2,
                h: s.h * 2,
                t: s.t * 2,
                m: s.m * 2,
                roof: s.roof * 2,
            })
            .filter_map(|mut s| repair(&mut s, r, p, w, h).then_some(s))
            .collect();
        pop.truncate(p.population / 2);
        while pop.len() < p.population {
            pop.push(random_individual(&mut rng, r, p, w, h));
        }
        let mut best = i64::MAX;
        let mut stale = 0;
        let mut scored: Vec<(i64, Individual)> = Vec::new();
        for _ in 0..p.generations {
            let e = tables.energies(ctx, &pop, &p.weights)?;
            scored = e.into_iter().zip(pop.iter().copied()).collect();
            // A total order: energy, then the parameters.
            scored.sort_by_key(|&(e, i)| (e, i.y, i.x, i.w, i.h, i.t, i.m, i.roof));
            if scored[0].0 < best {
                best = scored[0].0;
                stale = 0;
            } else {
                stale += 1;
                if stale >= p.patience {
                    break;
                }
            }
            let mut next: Vec<Individual> = scored.iter().take(p.elite).map(|s| s.1).collect();
            let pick = |rng: &mut Pcg64| {
                let mut b = rng.random_range(0..scored.len());
                for _ in 1..p.tournament {
                    b = b.min(rng.random_range(0..scored.len()));
                }
                scored[b].1
            };
            while next.len() < p.population {
                let (a, b) = (pick(&mut rng), pick(&mut rng));
                let mut c = a;
                if rng.random_bool(p.crossover) {
                    let ga = [a.x, a.y + a.h, a.w, a.h, a.t, a.m, a.roof];
                    let gb = [b.x, b.y + b.h, b.w, b.h, b.t, b.m, b.roof];
                    let g: Vec<i32> = ga
                        .iter()
                        .zip(gb)
                        .map(|(&u, v)| if rng.random_bool(0.5) { u } else { v })
                        .collect();
                    c = Individual {
                        x: g[0],
                        y: g[1] - g[3],
                        w: g[2],
                        h: g[3],
                        t: g[4],
                        m: g[5],
                        roof: g[6],
                    };
                }
                let step = (c.w / 12).max(1);
                let mut mutate = |v: &mut i32, s: i32| {
                    if rng.random_bool(p.mutation) {
                        *v += rng.random_range(-s..=s);
                    }
                };
                let bottom0 = c.y + c.h;
                let mut bottom = bottom0;
                mutate(&mut c.x, step);
                mutate(&mut bottom, step);
                mutate(&mut c.w, step);
                mutate(&mut c.h, step);
                mutate(&mut c.t, (step / 2).max(1));
                mutate(&mut c.m, (step / 2).max(1));
                mutate(&mut c.roof, (step / 2).max(1));
                c.y = bottom - c.h;
                if repair(&mut c, r, p, w, h) {
                    next.push(c);
                } else {
                    next.push(random_individual(&mut rng, r, p, w, h));
                }
            }
            pop = next;
        }
        seeds = scored.iter().take(p.population / 4).map(|s| s.1).collect();
        last = scored;
    }
    // Distinct low-energy individuals of the finest level searched, best first.
    let mut out: Vec<VehicleDetection> = Vec::new();
    for (e, ind) in last {
        if e == INVALID_ENERGY || to_f64(e) > p.max_energy || out.len() >= p.max_vehicles {
            continue;
        }
        let s = scale;
        let up = |v: i32| (v as f64 * s).round() as u32;
        let bbox = (
            up(ind.x),
            up(ind.y),
            up(ind.x + ind.w + 1).min(camera.width),
            up(ind.y + ind.h + 1).min(camera.height),
        );
        if out.iter().any(|d| iou(d.bbox, bbox) > 0.3) {
            continue;
        }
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
