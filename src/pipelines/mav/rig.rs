//! A synthetic MAV rig for the paper's two experiments (seeded, so every run renders the
//! same frames): a pinhole camera 1-2 m up, tilted 45° down, flying along or across a straight
//! line, ray-cast at 2x2 samples a pixel with sensor noise.
//!
//! - [`Experiment::Ground`] (the paper's experiment 1): an orange tape 5 cm wide on a
//!   textured grey-brown floor. High contrast, no height: hard for motion stereo.
//! - [`Experiment::Hanging`] (experiment 2): a blue rope (3 cm thick, twisted strands) stretched 0.5-0.9 m
//!   above a blue textured cloth, the rope's colour the cloth's mean. Low contrast, with
//!   height: hard for edges.
//!
//! The world: `x` along the line, `y` to the left, `z` up; the line runs along `x` at
//! `y = 0`. A sequence flies either **along** the line (heading within 20° of it, a lateral
//! start within 0.5 m, a sway of up to 0.15 m and a yaw wobble of up to 6°) or **across**
//! it (heading 55-80° from it); 0.2-1 m/s at 10-30 fps, as a drone flown by hand. The
//! ground truth is the line's image: the projection of its axis, clipped to the frame.
//!
//! The camera's focal length is 380 px at 640x360 (80° across; the AR.Drone's front camera
//! sees 93° but its lens distorts, which this rig does not model), scaled with the width.

use super::{Frame, LineSeg};
use crate::{Error, Image, Result};
use glam::DVec3;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// Which of the paper's experiments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Experiment {
    /// Experiment 1: an orange line on the ground.
    Ground,
    /// Experiment 2: a blue line hanging above a blue background.
    Hanging,
}

impl Experiment {
    /// `ground` or `hanging`.
    pub fn name(self) -> &'static str {
        match self {
            Experiment::Ground => "ground",
            Experiment::Hanging => "hanging",
        }
    }

    /// The paper's frame count (540 and 238).
    pub fn paper_frames(self) -> usize {
        match self {
            Experiment::Ground => 540,
            Experiment::Hanging => 238,
        }
    }

    /// The HSV range of the line's colour (for the edge branch).
    pub fn colour(self) -> super::ColourFilter {
        match self {
            Experiment::Ground => super::ColourFilter::Hsv {
                lo: [5, 100, 80],
                hi: [25, 255, 255],
            },
            Experiment::Hanging => super::ColourFilter::Hsv {
                lo: [100, 80, 40],
                hi: [130, 255, 255],
            },
        }
    }
}

/// The rig's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigParams {
    /// Frame width, px (640).
    pub width: u32,
    /// Frame height, px (360).
    pub height: u32,
    /// Frames a sequence (20).
    pub frames: usize,
    /// Sensor noise, grey levels (standard deviation, 3).
    pub noise: f64,
    /// Auto exposure's swing: each frame's exposure gain is drawn (seeded) from `1 - e
    /// ..= 1 + e` and scales the scene's grey levels before the noise (0: every frame at the
    /// same exposure, the default; the sequences' poses and noise do not depend on it).
    pub exposure: f64,
}

impl Default for RigParams {
    fn default() -> Self {
        RigParams {
            width: 640,
            height: 360,
            frames: 20,
            noise: 3.0,
            exposure: 0.0,
        }
    }
}

/// A camera pose: position (m), heading from the line's direction (radians, about `z`),
/// tilt below the horizon (radians) and roll (radians).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Position, m.
    pub position: DVec3,
    /// Heading, radians from `+x` towards `+y`.
    pub yaw: f64,
    /// Tilt below the horizon, radians.
    pub tilt: f64,
    /// Roll, radians.
    pub roll: f64,
}

impl Pose {
    /// The camera's axes in the world: right, down (the image's `x` and `y`) and forward.
    pub fn axes(&self) -> (DVec3, DVec3, DVec3) {
        let (sy, cy) = self.yaw.sin_cos();
        let (st, ct) = self.tilt.sin_cos();
        let f = DVec3::new(cy * ct, sy * ct, -st);
        let r0 = DVec3::new(sy, -cy, 0.0);
        let d0 = f.cross(r0);
        let (sr, cr) = self.roll.sin_cos();
        (r0 * cr + d0 * sr, d0 * cr - r0 * sr, f)
    }
}

/// One rendered frame with its truth.
#[derive(Debug, Clone)]
pub struct RigFrame {
    /// The image.
    pub image: Frame,
    /// The line's image (visible part), `None` when under 80 px of it are in view.
    pub truth: Option<LineSeg>,
    /// The camera.
    pub pose: Pose,
    /// Sequence number.
    pub sequence: usize,
    /// Frame number in the sequence.
    pub index: usize,
    /// Whether the sequence flies along the line (else across it).
    pub along: bool,
}

fn hash(mut h: u64) -> u64 {
    h ^= h >> 31;
    h = h.wrapping_mul(0x94D0_49BB_1331_11EB);
    h ^= h >> 29;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^ (h >> 32)
}

fn lattice(ix: i64, iy: i64, salt: u64) -> f64 {
    let h = hash(
        (ix as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ (iy as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
            ^ salt,
    );
    (h >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
}

/// Smooth value noise in -1..1 at `(x, y)` in lattice cells.
fn value_noise(x: f64, y: f64, salt: u64) -> f64 {
    let (fx, fy) = (x.floor(), y.floor());
    let (ix, iy) = (fx as i64, fy as i64);
    let (tx, ty) = (x - fx, y - fy);
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let (sx, sy) = (s(tx), s(ty));
    let a = lattice(ix, iy, salt) * (1.0 - sx) + lattice(ix + 1, iy, salt) * sx;
    let b = lattice(ix, iy + 1, salt) * (1.0 - sx) + lattice(ix + 1, iy + 1, salt) * sx;
    a * (1.0 - sy) + b * sy
}

/// The floor's texture at `(x, y)` m: a brightness factor around 1.
fn floor_texture(x: f64, y: f64, salt: u64, contrast: f64) -> f64 {
    let n = 0.45 * value_noise(x / 0.6, y / 0.6, salt)
        + 0.35 * value_noise(x / 0.12, y / 0.12, salt ^ 1)
        + 0.2 * value_noise(x / 0.035, y / 0.035, salt ^ 2);
    1.0 + contrast * n
}

struct Scene {
    exp: Experiment,
    line_z: f64,
    salt: u64,
}

const TAPE_HALF_M: f64 = 0.025;
const ROPE_R_M: f64 = 0.015;

impl Scene {
    fn shade(&self, c: DVec3, d: DVec3) -> [f64; 3] {
        // The rope first (it hangs in front of the floor).
        if self.exp == Experiment::Hanging {
            let (cy, cz) = (c.y, c.z - self.line_z);
            let a = d.y * d.y + d.z * d.z;
            let b = 2.0 * (cy * d.y + cz * d.z);
            let k = cy * cy + cz * cz - ROPE_R_M * ROPE_R_M;
            let disc = b * b - 4.0 * a * k;
            if a > 0.0 && disc >= 0.0 {
                let t = (-b - disc.sqrt()) / (2.0 * a);
                if t > 0.0 {
                    let p = c + d * t;
                    let n = DVec3::new(0.0, p.y, p.z - self.line_z) / ROPE_R_M;
                    let l = DVec3::new(0.3, 0.4, 0.87).normalize();
                    let lit = 0.7 + 0.35 * n.dot(l).max(0.0);
                    // A twisted rope: a helix of strands (period 2 cm) and fibre noise.
                    let ang = (p.z - self.line_z).atan2(p.y);
                    let stripe = 1.0
                        + 0.12 * (p.x / 0.02 * std::f64::consts::TAU + 3.0 * ang).sin()
                        + 0.08 * value_noise(p.x / 0.004, ang * 2.0, self.salt ^ 7);
                    let k = lit * stripe;
                    return [45.0 * k, 72.0 * k, 150.0 * k];
                }
            }
        }
        if d.z >= -1e-9 {
            return [200.0, 200.0, 200.0];
        }
        let t = -c.z / d.z;
        let p = c + d * t;
        match self.exp {
            Experiment::Ground => {
                let tex = floor_texture(p.x, p.y, self.salt, 0.35);
                if p.y.abs() <= TAPE_HALF_M {
                    let k = 0.92 + 0.08 * (tex - 1.0) / 0.35;
                    [235.0 * k, 120.0 * k, 35.0 * k]
                } else {
                    [125.0 * tex, 112.0 * tex, 98.0 * tex]
                }
            }
            Experiment::Hanging => {
                let tex = floor_texture(p.x, p.y, self.salt, 0.3);
                [42.0 * tex, 70.0 * tex, 148.0 * tex]
            }
        }
    }
}

/// The focal length of the rig's camera, px, for a frame `width` px wide.
pub fn focal_px(width: u32) -> f64 {
    380.0 * width as f64 / 640.0
}

fn project(pose: &Pose, f: f64, cx: f64, cy: f64, p: DVec3) -> Option<(f64, f64)> {
    let (r, d, fw) = pose.axes();
    let q = p - pose.position;
    let z = q.dot(fw);
    (z > 0.05).then(|| (cx + f * q.dot(r) / z, cy + f * q.dot(d) / z))
}

/// The visible image of the line `y = 0, z = line_z` from `pose`: the extreme projected
/// points inside the frame, sampled every 1 cm over 30 m; `None` under 80 px.
pub fn line_image(pose: &Pose, line_z: f64, width: u32, height: u32) -> Option<LineSeg> {
    let f = focal_px(width);
    let (cx, cy) = ((width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0);
    let mut first: Option<(f64, f64)> = None;
    let mut last = None;
    for i in -1500..=1500 {
        let p = DVec3::new(pose.position.x + i as f64 * 0.01, 0.0, line_z);
        if let Some((u, v)) = project(pose, f, cx, cy, p) {
            if u >= 0.0 && v >= 0.0 && u <= width as f64 - 1.0 && v <= height as f64 - 1.0 {
                if first.is_none() {
                    first = Some((u, v));
                }
                last = Some((u, v));
            }
        }
    }
    let (a, b) = (first?, last?);
    let s = LineSeg {
        x1: a.0,
        y1: a.1,
        x2: b.0,
        y2: b.1,
    };
    (s.length() >= 80.0).then_some(s)
}

/// Renders one frame.
pub fn render(
    exp: Experiment,
    pose: &Pose,
    line_z: f64,
    salt: u64,
    noise_seed: u64,
    p: &RigParams,
) -> Result<Frame> {
    render_at(exp, pose, line_z, salt, noise_seed, 1.0, p)
}

/// [`render`] at an exposure gain (the scene's grey levels times `gain`, before the noise).
fn render_at(
    exp: Experiment,
    pose: &Pose,
    line_z: f64,
    salt: u64,
    noise_seed: u64,
    gain: f64,
    p: &RigParams,
) -> Result<Frame> {
    let (w, h) = (p.width, p.height);
    let f = focal_px(w);
    let (cx, cy) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
    let (r, d, fw) = pose.axes();
    let scene = Scene { exp, line_z, salt };
    let mut img = Image::<[u8; 3]>::new(w, h)?;
    let rows: Vec<Vec<[u8; 3]>> = {
        use rayon::prelude::*;
        (0..h)
            .into_par_iter()
            .map(|y| {
                let mut rng = Pcg64::seed_from_u64(noise_seed ^ hash(y as u64 + 1));
                (0..w)
                    .map(|x| {
                        let mut acc = [0.0f64; 3];
                        for (ox, oy) in [(-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25)]
                        {
                            let u = (x as f64 + ox - cx) / f;
                            let v = (y as f64 + oy - cy) / f;
                            let ray = (fw + r * u + d * v).normalize();
                            let c = scene.shade(pose.position, ray);
                            for k in 0..3 {
                                acc[k] += c[k] / 4.0;
                            }
                        }
                        let n: f64 = if p.noise > 0.0 {
                            // A sum of uniforms: close to Gaussian, cheap and seeded.
                            let s: f64 = (0..4).map(|_| rng.random::<f64>() - 0.5).sum();
                            s * p.noise * 1.732
                        } else {
                            0.0
                        };
                        [0, 1, 2].map(|k| (gain * acc[k] + n).round().clamp(0.0, 255.0) as u8)
                    })
                    .collect()
            })
            .collect()
    };
    for (y, row) in rows.into_iter().enumerate() {
        let wu = w as usize;
        img.as_mut_slice()[y * wu..(y + 1) * wu].copy_from_slice(&row);
    }
    Ok(img)
}

/// Sequence `index` of an experiment for `seed`: the same seed and index, the same frames.
pub fn sequence(exp: Experiment, seed: u64, index: usize, p: &RigParams) -> Result<Vec<RigFrame>> {
    if !(p.exposure.is_finite() && (0.0..1.0).contains(&p.exposure)) {
        return Err(Error::invalid(
            "exposure",
            format!("{}: must be in 0..1", p.exposure),
        ));
    }
    if p.width < 64 || p.height < 48 || p.frames == 0 {
        return Err(Error::invalid(
            "rig",
            format!(
                "{}x{} with {} frames: needs at least 64x48 and one frame",
                p.width, p.height, p.frames
            ),
        ));
    }
    let mut rng = Pcg64::seed_from_u64(hash(seed ^ hash(index as u64 + 17) ^ exp as u64));
    let along = rng.random::<f64>() < 0.7;
    let line_z: f64 = match exp {
        Experiment::Ground => 0.0,
        Experiment::Hanging => rng.random_range(0.5..0.9),
    };
    // 1-2 m up, and at least 0.9 m above a hanging line.
    let height = rng.random_range((line_z + 0.9).max(1.0)..2.0);
    let fps = rng.random_range(10.0..30.0);
    let speed = rng.random_range(0.2..1.0);
    let step = speed / fps;
    let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
    let (yaw0, y0) = if along {
        (
            rng.random_range(-20f64..20.0).to_radians(),
            rng.random_range(-0.5..0.5),
        )
    } else {
        // Across: start to one side, heading over the line.
        let yaw = sign * rng.random_range(55f64..80.0).to_radians();
        (yaw, -sign * rng.random_range(1.2..2.0))
    };
    let sway = rng.random_range(0.0..0.15);
    let wobble = rng.random_range(0.0..6f64).to_radians();
    let phase = rng.random_range(0.0..std::f64::consts::TAU);
    let x0 = rng.random_range(-50.0..50.0);
    let salt = hash(seed.wrapping_add(0xF100_0000) ^ exp as u64);
    // Its own generator, so that the exposure leaves the poses and the noise as they are.
    let mut exposure = Pcg64::seed_from_u64(hash(salt ^ hash(index as u64 + 0xE5)));
    let mut out = Vec::with_capacity(p.frames);
    for i in 0..p.frames {
        let t = i as f64 / fps;
        let s = i as f64 * step;
        let wob = (t * 2.1 + phase).sin();
        let pos = DVec3::new(
            x0 + s * yaw0.cos(),
            y0 + s * yaw0.sin() + sway * (t * 1.3 + phase).sin(),
            height + 0.03 * (t * 3.0 + phase).sin(),
        );
        let pose = Pose {
            position: pos,
            yaw: yaw0 + wobble * wob,
            tilt: 45f64.to_radians() + 0.03 * (t * 2.7 + phase).cos(),
            roll: 0.02 * (t * 1.9 + phase).sin(),
        };
        let gain = 1.0 + p.exposure * (2.0 * exposure.random::<f64>() - 1.0);
        let image = render_at(
            exp,
            &pose,
            line_z,
            salt,
            hash(seed ^ (index as u64) << 20 ^ i as u64),
            gain,
            p,
        )?;
        out.push(RigFrame {
            truth: line_image(&pose, line_z, p.width, p.height),
            image,
            pose,
            sequence: index,
            index: i,
            along,
        });
    }
    Ok(out)
}
