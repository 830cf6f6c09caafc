//! The synthetic stereo street: what real data cannot give the pedestrian pipeline (a
//! rectified pair with true disparities, true silhouettes, identities over a sequence).
//!
//! A level camera 1.2 m above the road (640x480, focal length 500 px, the horizon on row 240)
//! and a right camera 0.3 m to its right, both ray-traced against fronto-parallel layers: a
//! textured wall 45-60 m away, the sky above it, the textured road, 2-5 textured blocks
//! standing on the road or the pavement at 6-40 m (parked cars, bins, poles: in the band
//! too, so they tempt the detector), and 1-3 pedestrians. A pedestrian is an articulated
//! silhouette 1.5-1.9 m tall (head, neck, torso, two arms and two legs swinging with the
//! walking phase) in textured clothes, walking across the road at 0.8-1.6 m/s while the car
//! drives at 0-40 km/h; frames are 0.1 s apart. Everything is drawn from a seed
//! ([`street`]); seed 1 and its neighbours are the design seeds, 2026 and up the report seeds.

use super::eval::Bounds;
use crate::camera::{Camera, Intrinsics, Pose};
use crate::{Image, Result};
use glam::{DVec2, DVec3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// The rig's stereo baseline, metres.
pub const BASELINE_M: f64 = 0.3;
/// Seconds between frames.
pub const FRAME_S: f64 = 0.1;

/// The rig's left camera: 640x480, f = 500 px, 1.2 m high, level.
pub fn rig_camera() -> Camera {
    Camera {
        width: 640,
        height: 480,
        intrinsics: Intrinsics {
            fx: 500.0,
            fy: 500.0,
            cx: 320.0,
            cy: 240.0,
            distortion: Default::default(),
        },
        pose: Pose {
            height: 1.2,
            ..Default::default()
        },
    }
}

/// A pedestrian of the street.
#[derive(Debug, Clone, PartialEq)]
pub struct Walker {
    /// Identity (from 1).
    pub id: u32,
    /// Lateral position at time 0, metres (right +).
    pub x0: f64,
    /// Distance ahead at time 0, metres.
    pub z0: f64,
    /// Lateral speed, m/s.
    pub vx: f64,
    /// Height, metres.
    pub height: f64,
    /// Walking phase at time 0, radians.
    pub phase0: f64,
    /// Grey levels of the skin, the shirt and the trousers.
    pub tones: [f64; 3],
    /// Texture seed.
    pub tex: u64,
}

/// A textured block standing on the ground (car, bin, pole), fronto-parallel.
#[derive(Debug, Clone, PartialEq)]
pub struct Block {
    /// Lateral extent, metres.
    pub x: (f64, f64),
    /// Distance ahead (fixed in the world), metres.
    pub z: f64,
    /// Height, metres.
    pub top: f64,
    /// Grey level.
    pub tone: f64,
    /// Texture seed.
    pub tex: u64,
}

/// One street sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct Street {
    /// The pedestrians.
    pub walkers: Vec<Walker>,
    /// The blocks.
    pub blocks: Vec<Block>,
    /// Distance of the background wall at time 0, metres.
    pub wall_z: f64,
    /// The car's speed, km/h.
    pub speed_kmh: f64,
    /// Texture seed of the road, wall and sky.
    pub tex: u64,
}

/// A pedestrian as the left camera sees it in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct TruePedestrian {
    /// The walker's identity.
    pub id: u32,
    /// Visible pixels' box.
    pub bbox: Bounds,
    /// Visible pixels (255) of the left view.
    pub mask: Image<u8>,
    /// Distance ahead, metres.
    pub distance_m: f64,
    /// Lateral position, metres.
    pub lateral_m: f64,
    /// Visible pixels over the unoccluded silhouette's.
    pub visible: f64,
}

/// One frame of a sequence.
#[derive(Debug, Clone)]
pub struct StreetFrame {
    /// Left view, grey.
    pub left: Image<u8>,
    /// Right view, grey.
    pub right: Image<u8>,
    /// The pedestrians the left view shows (at least 40% visible, at least 12 px tall).
    pub truth: Vec<TruePedestrian>,
}

/// Draws a street from `seed`.
pub fn street(seed: u64) -> Street {
    let mut rng = Pcg64::seed_from_u64(seed ^ 0x5eed_57ee7);
    let speed_kmh = [0.0, 10.0, 20.0, 30.0, 40.0][rng.random_range(0..5)];
    let n = rng.random_range(1..=3);
    let walkers = (0..n)
        .map(|i| {
            let dir = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            Walker {
                id: i + 1,
                x0: -dir * rng.random_range(0.5..4.0),
                z0: rng.random_range(7.0..26.0),
                vx: dir * rng.random_range(0.8..1.6),
                height: rng.random_range(1.5..1.9),
                phase0: rng.random_range(0.0..std::f64::consts::TAU),
                tones: [
                    rng.random_range(120.0..200.0),
                    rng.random_range(30.0..230.0),
                    rng.random_range(20.0..200.0),
                ],
                tex: rng.random(),
            }
        })
        .collect();
    let blocks = (0..rng.random_range(2..=5))
        .map(|_| {
            let side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            let x = side * rng.random_range(2.5..8.0);
            let w = rng.random_range(0.3..4.0);
            Block {
                x: (x - w / 2.0, x + w / 2.0),
                z: rng.random_range(6.0..40.0),
                top: rng.random_range(0.6..2.5),
                tone: rng.random_range(40.0..220.0),
                tex: rng.random(),
            }
        })
        .collect();
    Street {
        walkers,
        blocks,
        wall_z: rng.random_range(45.0..60.0),
        speed_kmh,
        tex: rng.random(),
    }
}

fn hash(ix: i64, iy: i64, seed: u64) -> f64 {
    let mut h = seed
        ^ (ix as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)
        ^ (iy as u64).wrapping_mul(0xc2b2_ae3d_27d4_eb4f);
    h ^= h >> 31;
    h = h.wrapping_mul(0xbf58_476d_1ce4_e5b9);
    h ^= h >> 29;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// Value noise in 0..1 at `(x, y)` with cells of `scale`.
fn noise(x: f64, y: f64, scale: f64, seed: u64) -> f64 {
    let (u, v) = (x / scale, y / scale);
    let (i, j) = (u.floor(), v.floor());
    let (fu, fv) = (u - i, v - j);
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let (a, b) = (s(fu), s(fv));
    let (i, j) = (i as i64, j as i64);
    let top = hash(i, j, seed) * (1.0 - a) + hash(i + 1, j, seed) * a;
    let bot = hash(i, j + 1, seed) * (1.0 - a) + hash(i + 1, j + 1, seed) * a;
    top * (1.0 - b) + bot * b
}

/// Distance from `p` to the segment `a`-`b`.
fn seg_dist(p: DVec2, a: DVec2, b: DVec2) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
    (p - (a + ab * t)).length()
}

impl Walker {
    /// Lateral position at time `t` seconds, metres.
    pub fn x_at(&self, t: f64) -> f64 {
        self.x0 + self.vx * t
    }

    /// The body part (0 skin, 1 shirt, 2 trousers) at `(x, h)` metres from the body axis and
    /// above the ground at time `t`, if any.
    fn part(&self, x: f64, h: f64, t: f64) -> Option<usize> {
        let s = self.height / 1.75;
        let hh = self.height;
        let phase = self.phase0 + std::f64::consts::TAU * 0.9 * t * self.vx.abs().max(0.5);
        let p = DVec2::new(x, h);
        // Head and neck.
        let (hx, hy) = (x / (0.1 * s), (h - (hh - 0.12 * s)) / (0.12 * s));
        if hx * hx + hy * hy <= 1.0
            || (x.abs() < 0.05 * s && (hh - 0.28 * s..hh - 0.2 * s).contains(&h))
        {
            return Some(0);
        }
        let hip = 0.52 * hh;
        let shoulder = hh - 0.26 * s;
        if (hip..=shoulder).contains(&h) {
            let f = (h - hip) / (shoulder - hip);
            if x.abs() <= (0.15 + 0.06 * f) * s {
                return Some(1);
            }
        }
        let swing = 0.35 * phase.sin();
        for (side, a) in [(-1.0, swing), (1.0, -swing)] {
            let top = DVec2::new(side * 0.2 * s, shoulder - 0.02 * s);
            let end = top + DVec2::new(a.sin(), -a.cos()) * 0.6 * s;
            if seg_dist(p, top, end) <= 0.045 * s {
                return Some(if (p - end).length() < 0.1 * s { 0 } else { 1 });
            }
        }
        let leg = 0.4 * phase.sin();
        for (side, a) in [(-1.0, leg), (1.0, -leg)] {
            let top = DVec2::new(side * 0.08 * s, hip + 0.03 * s);
            let end = top + DVec2::new(a.sin(), -a.cos()) * hip;
            if seg_dist(p, top, end) <= 0.07 * s {
                return Some(2);
            }
        }
        None
    }
}

/// What a ray hits: distance ahead, the grey level, and the walker (index) if one.
fn trace(st: &Street, origin: DVec3, dir: DVec3, t: f64) -> (f64, f64, Option<usize>) {
    // The car has moved `drive` metres; the world moves toward the camera.
    let drive = st.speed_kmh / 3.6 * t;
    let at_depth = |z: f64| {
        let k = (z - origin.z) / dir.z;
        origin + dir * k
    };
    // Wall and sky.
    let wz = st.wall_z - drive;
    let p = at_depth(wz);
    let mut best = if p.y <= 8.0 {
        let brick =
            noise(p.x, p.y, 0.25, st.tex ^ 1) * 60.0 + noise(p.x, p.y, 2.0, st.tex ^ 2) * 60.0;
        (wz, 70.0 + brick, None)
    } else {
        (1e9, 200.0 + 30.0 * noise(p.x, p.y, 6.0, st.tex ^ 3), None)
    };
    // The road: y = 0 (world height), reached where dir.y < 0.
    if dir.y < -1e-9 {
        let k = -origin.y / dir.y;
        let g = origin + dir * k;
        if g.z < best.0 {
            let gz = g.z + drive;
            let lane = if (g.x.abs() - 1.8).abs() < 0.06 && (gz % 6.0) < 3.0 {
                90.0
            } else {
                0.0
            };
            let tone = 85.0
                + 40.0 * noise(g.x, gz, 0.15, st.tex ^ 4)
                + 20.0 * noise(g.x, gz, 1.5, st.tex ^ 5)
                + lane;
            best = (g.z, tone, None);
        }
    }
    for b in &st.blocks {
        let z = b.z - drive;
        if z <= origin.z + 0.5 || z >= best.0 {
            continue;
        }
        let p = at_depth(z);
        if (b.x.0..=b.x.1).contains(&p.x) && (0.0..=b.top).contains(&p.y) {
            let tone = b.tone
                + 50.0 * (noise(p.x, p.y, 0.12, b.tex) - 0.5)
                + 30.0 * (noise(p.x, p.y, 0.6, b.tex ^ 9) - 0.5);
            best = (z, tone, None);
        }
    }
    for (i, w) in st.walkers.iter().enumerate() {
        let z = w.z0 - drive;
        if z <= origin.z + 0.5 || z >= best.0 {
            continue;
        }
        let p = at_depth(z);
        let x = p.x - w.x_at(t);
        if x.abs() > 0.6 || p.y < 0.0 || p.y > w.height + 0.05 {
            continue;
        }
        if let Some(part) = w.part(x, p.y, t) {
            let stripes = if part == 1 {
                25.0 * ((p.y / 0.07).floor() % 2.0)
            } else {
                0.0
            };
            let tone =
                w.tones[part] + stripes + 40.0 * (noise(x, p.y, 0.05, w.tex ^ part as u64) - 0.5);
            best = (z, tone, Some(i));
        }
    }
    best
}

/// Renders frame `index` of a street: both views and the truth.
pub fn render(st: &Street, index: u32) -> Result<StreetFrame> {
    let cam = rig_camera();
    let t = index as f64 * FRAME_S;
    let (w, h) = (cam.width, cam.height);
    let i = cam.intrinsics;
    let eye = cam.pose.height;
    let view = |dx: f64| -> Vec<(u8, Option<usize>)> {
        let rows: Vec<u32> = (0..h).collect();
        vehicle_vision_cpu::par::map_items(&rows, 8, |&y| {
            (0..w)
                .map(|x| {
                    // Camera frame: x right, y down, z ahead; world: x right, y up, z ahead.
                    let d = DVec3::new(
                        (x as f64 + 0.5 - i.cx) / i.fx,
                        -(y as f64 + 0.5 - i.cy) / i.fy,
                        1.0,
                    );
                    let (_, tone, who) = trace(st, DVec3::new(dx, eye, 0.0), d, t);
                    (tone.round().clamp(0.0, 255.0) as u8, who)
                })
                .collect::<Vec<_>>()
        })
        .into_iter()
        .flatten()
        .collect()
    };
    let left = view(0.0);
    let right = view(BASELINE_M);
    let limg = Image::from_vec(w, h, left.iter().map(|p| p.0).collect())?;
    let rimg = Image::from_vec(w, h, right.iter().map(|p| p.0).collect())?;
    let drive = st.speed_kmh / 3.6 * t;
    let mut truth = Vec::new();
    for (k, wk) in st.walkers.iter().enumerate() {
        let z = wk.z0 - drive;
        if z <= 1.0 {
            continue;
        }
        let mask = Image::from_vec(
            w,
            h,
            left.iter()
                .map(|p| if p.1 == Some(k) { 255 } else { 0 })
                .collect(),
        )?;
        let mut b = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        let mut n = 0usize;
        for y in 0..h {
            for (x, &v) in mask.row(y).iter().enumerate() {
                if v > 0 {
                    n += 1;
                    b = (
                        b.0.min(x as f64),
                        b.1.min(y as f64),
                        b.2.max(x as f64),
                        b.3.max(y as f64),
                    );
                }
            }
        }
        // The unoccluded silhouette's area: the walker alone against nothing.
        let alone = Street {
            walkers: vec![wk.clone()],
            blocks: vec![],
            ..st.clone()
        };
        let full = silhouette_area(&alone, &cam, t);
        if n == 0 || full == 0 || (b.3 - b.1) < 12.0 {
            continue;
        }
        let visible = n as f64 / full as f64;
        if visible < 0.4 {
            continue;
        }
        truth.push(TruePedestrian {
            id: wk.id,
            bbox: b,
            mask,
            distance_m: z,
            lateral_m: wk.x_at(t),
            visible,
        });
    }
    Ok(StreetFrame {
        left: limg,
        right: rimg,
        truth,
    })
}

/// Pixels of the left view showing the (single) walker of `st` with nothing in front.
fn silhouette_area(st: &Street, cam: &Camera, t: f64) -> usize {
    let i = cam.intrinsics;
    let wk = &st.walkers[0];
    let z = wk.z0 - st.speed_kmh / 3.6 * t;
    // The walker's image box, generously, then the part test per pixel.
    let px = |x: f64, y: f64| {
        DVec2::new(
            i.fx * x / z + i.cx,
            -i.fy * (y - cam.pose.height) / z + i.cy,
        )
    };
    let a = px(wk.x_at(t) - 0.7, wk.height + 0.1);
    let b = px(wk.x_at(t) + 0.7, -0.1);
    let (x0, x1) = (
        a.x.floor().max(0.0) as u32,
        (b.x.ceil().min(cam.width as f64 - 1.0)).max(0.0) as u32,
    );
    let (y0, y1) = (
        a.y.floor().max(0.0) as u32,
        (b.y.ceil().min(cam.height as f64 - 1.0)).max(0.0) as u32,
    );
    let mut n = 0;
    for y in y0..=y1 {
        for x in x0..=x1 {
            let wx = (x as f64 + 0.5 - i.cx) / i.fx * z;
            let wy = cam.pose.height - (y as f64 + 0.5 - i.cy) / i.fy * z;
            if wk.part(wx - wk.x_at(t), wy, t).is_some() {
                n += 1;
            }
        }
    }
    n
}
