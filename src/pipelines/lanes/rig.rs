//! The synthetic road rig: rendered lane lines of known type and position, for what real
//! data cannot give (line types, exact offsets, the true pitch, lane changes with the
//! indicator). TuSimple is the real evidence ([`eval`](super::eval)).
//!
//! A [`Road`] is flat, of random brightness and texture noise, straight or (half of them)
//! gently curved (radius 600-2000 m, seen from the car as a parabola), with 1-4 lanes
//! 3.3-3.9 m wide whose lines are 12-18 cm wide and 40-120 grey levels above the road. Its type fixes
//! the lines (the rule [`road_type`](super::road_type) reads back):
//! - one-way: one lane between two continuous edge lines;
//! - two-way: two lanes, the centre line dashed or double;
//! - highway: three or four lanes, the lines between them dashed or merge.
//!
//! Line types follow the US MUTCD:
//! - continuous ([`LineType::Continuous`]), solid;
//! - dashed ([`LineType::Dashed`]), 3.05 m dashes and 9.15 m gaps (10 ft / 30 ft);
//! - merge ([`LineType::Merge`]), the dotted extension of lane drops, 0.9 m dots and 2.7 m
//!   gaps (3 ft / 9 ft);
//! - double ([`LineType::Double`]), two solid lines 12 cm apart.
//!
//! A worn fraction of the paint (up to 30 %, in random 0.5 m blotches) is missing. Half the
//! roads have tree shadows (discs 1-3 m across, 45-70 % of the light) and a fifth a bridge's
//! shadow (a band 6-10 m long across the road, 35-50 % of the light). Other vehicles (dark
//! boxes 1.8 m wide, 1.5 m high) stand in lanes other than the camera's, covering marks.
//!
//! The camera is 1.2-1.6 m up, pitched 4-8° (±2° around 6°), yawed up to ±1.5°, with a 60°
//! horizontal field of view. Pixels are rendered with 2x2 supersampling on the ground plane
//! and a per-pixel noise of ±6 grey levels (hashed from the seed, so the rows render on every
//! core with the same result). [`render`] gives one random scene, [`Drive`] a sequence: the
//! car drives along a road at 20-30 m/s, weaving in its lane, and changes lane (with the
//! indicator on or off) or drifts over a road edge, with the true times of the crossings.

pub use super::LineType;
use super::{Indicator, RoadType, Side};
use crate::camera::{Camera, Intrinsics, Pose};
use crate::{Error, Image, Result};
use glam::{DVec2, DVec3};
use rand::Rng;

/// A rendered line: its centre X (metres, ground, at every Y), width and type.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigLine {
    /// Lateral position of the line's centre, metres (X right of the camera; on a
    /// [`Road`], right of the road's left edge line).
    pub x: f64,
    /// Paint width, metres (of each of a double line's two lines).
    pub width: f64,
    /// Its type.
    pub kind: LineType,
    /// The dash pattern's phase, metres.
    pub phase: f64,
}

/// A shadow on the road, in road coordinates (X right of the left edge line, S along the
/// road), metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shadow {
    /// A tree's: a disc.
    Tree {
        /// Centre, metres.
        centre: DVec2,
        /// Radius, metres.
        radius: f64,
        /// The fraction of the light left.
        light: f64,
    },
    /// A bridge's: the whole road between two distances along it.
    Bridge {
        /// Start along the road, metres.
        from: f64,
        /// End along the road, metres.
        to: f64,
        /// The fraction of the light left.
        light: f64,
    },
}

/// Another vehicle: a dark box on the road.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vehicle {
    /// Its centre across the road (X right of the left edge line), metres.
    pub x: f64,
    /// Its rear along the road at time 0, metres.
    pub s: f64,
    /// Its speed along the road, m/s.
    pub speed: f64,
    /// Its grey level.
    pub grey: f64,
}

/// A road: lines, shadows, vehicles, surface.
#[derive(Debug, Clone)]
pub struct Road {
    /// Its type, which fixed the lines.
    pub road_type: RoadType,
    /// The lines, left to right (X from the left edge line, which is at 0).
    pub lines: Vec<RigLine>,
    /// The lane width, metres.
    pub lane_width: f64,
    /// Its curvature, 1/m (positive: bending right): seen from a car along it, its lines
    /// lie at `x + curvature y² / 2` at `y` metres ahead.
    pub curvature: f64,
    /// Shadows.
    pub shadows: Vec<Shadow>,
    /// Other vehicles.
    pub vehicles: Vec<Vehicle>,
    road: f64,
    paint: Vec<f64>,
    wear: f64,
    seed: u64,
}

/// A rendered scene with its ground truth.
#[derive(Debug, Clone)]
pub struct RigScene {
    /// The grey frame.
    pub image: Image<u8>,
    /// The true camera.
    pub camera: Camera,
    /// The lines, left to right.
    pub lines: Vec<RigLine>,
    /// Index of the ego lane's left line in `lines` (its right line is the next).
    pub ego_left: usize,
    /// The road's type.
    pub road_type: RoadType,
    /// The road's curvature, 1/m (see [`Road::curvature`]).
    pub curvature: f64,
    /// Metres of each line seen 6-36 m ahead (the detector's default view): inside the
    /// frame, not behind another vehicle.
    pub seen_m: Vec<f64>,
}

/// The rig's nominal camera pitch, degrees: scenes are pitched 2° either side of it.
pub const NOMINAL_PITCH_DEG: f64 = 6.0;

/// The gap between the two lines of a double line, metres.
pub const DOUBLE_GAP_M: f64 = 0.12;

/// Height of the other vehicles' boxes, metres.
const VEHICLE_HEIGHT_M: f64 = 1.5;
/// Width of the other vehicles' boxes, metres.
const VEHICLE_WIDTH_M: f64 = 1.8;

fn hash(mut h: u64) -> u64 {
    h ^= h >> 31;
    h = h.wrapping_mul(0x94D0_49BB_1331_11EB);
    h ^= h >> 29;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^ (h >> 32)
}

fn unit(h: u64) -> f64 {
    (hash(h) >> 11) as f64 / (1u64 << 53) as f64
}

/// A camera of the rig (60° horizontal field of view) at `pitch_deg` and `yaw_deg`.
pub fn rig_camera(width: u32, height: u32, height_m: f64, pitch_deg: f64, yaw_deg: f64) -> Camera {
    let f = width as f64 / 2.0 / 30f64.to_radians().tan();
    Camera {
        width,
        height,
        intrinsics: Intrinsics {
            fx: f,
            fy: f,
            cx: width as f64 / 2.0 - 0.5,
            cy: height as f64 / 2.0 - 0.5,
            distortion: Default::default(),
        },
        pose: Pose {
            height: height_m,
            pitch: pitch_deg.to_radians(),
            yaw: yaw_deg.to_radians(),
            ..Default::default()
        },
    }
}

/// A rig camera 1.2-1.6 m up, pitched within `pitch_spread` degrees of
/// [`NOMINAL_PITCH_DEG`], yawed up to ±1.5°.
fn random_camera(rng: &mut impl Rng, width: u32, height: u32, pitch_spread: f64) -> Camera {
    rig_camera(
        width,
        height,
        rng.random_range(1.2..1.6),
        NOMINAL_PITCH_DEG + rng.random_range(-pitch_spread..pitch_spread),
        rng.random_range(-1.5..1.5),
    )
}

impl Road {
    /// A random road (see the module docs); shadows are scattered over the first `length`
    /// metres.
    pub fn random(rng: &mut impl Rng, length: f64) -> Road {
        let road_type = match rng.random_range(0..5) {
            0 => RoadType::OneWay,
            1 | 2 => RoadType::TwoWay,
            _ => RoadType::Highway,
        };
        let lanes = match road_type {
            RoadType::OneWay => 1,
            RoadType::TwoWay => 2,
            _ => rng.random_range(3..=4usize),
        };
        let lane_width = rng.random_range(3.3..3.9);
        let lines: Vec<RigLine> = (0..=lanes)
            .map(|k| {
                let kind = if k == 0 || k == lanes {
                    LineType::Continuous
                } else if road_type == RoadType::TwoWay {
                    [LineType::Dashed, LineType::Double][rng.random_range(0..2)]
                } else {
                    [LineType::Dashed, LineType::Merge][rng.random_range(0..2)]
                };
                RigLine {
                    x: k as f64 * lane_width,
                    width: rng.random_range(0.12..0.18),
                    kind,
                    phase: rng.random_range(0.0..12.2),
                }
            })
            .collect();
        let mut shadows = Vec::new();
        let span = lanes as f64 * lane_width;
        if rng.random_bool(0.5) {
            let n = (length / 15.0).ceil() as usize * rng.random_range(1..=3);
            for _ in 0..n {
                shadows.push(Shadow::Tree {
                    centre: DVec2::new(
                        rng.random_range(-3.0..span + 3.0),
                        rng.random_range(0.0..length),
                    ),
                    radius: rng.random_range(0.5..1.5),
                    light: rng.random_range(0.45..0.7),
                });
            }
        }
        if rng.random_bool(0.2) {
            let from = rng.random_range(0.0..length);
            shadows.push(Shadow::Bridge {
                from,
                to: from + rng.random_range(6.0..10.0),
                light: rng.random_range(0.35..0.5),
            });
        }
        // Half the roads straight, half bending at a radius of 600-2000 m either way.
        let curvature = if rng.random_bool(0.5) {
            0.0
        } else {
            let k = rng.random_range(1.0 / 2000.0..1.0 / 600.0);
            if rng.random_bool(0.5) {
                k
            } else {
                -k
            }
        };
        let road = rng.random_range(70.0..130.0);
        let paint = lines
            .iter()
            .map(|_| rng.random_range(40.0..120.0))
            .collect();
        Road {
            road_type,
            lines,
            lane_width,
            curvature,
            shadows,
            vehicles: Vec::new(),
            road,
            paint,
            wear: rng.random_range(0.0..0.3),
            seed: rng.random(),
        }
    }

    /// The lane count.
    pub fn lanes(&self) -> usize {
        self.lines.len() - 1
    }

    /// The centre of lane `k` (0 leftmost), metres from the left edge line.
    pub fn lane_centre(&self, k: usize) -> f64 {
        (k as f64 + 0.5) * self.lane_width
    }

    fn worn(&self, li: usize, s: f64) -> bool {
        let cell = (s / 0.5).floor() as i64 as u64;
        unit(self.seed ^ (li as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ cell.wrapping_mul(3))
            < self.wear
    }

    /// The other vehicles seen by `camera` at (x, s) and time t, as image boxes of their rear
    /// faces `(distance, [u0, v0, u1, v1], grey)`, farthest first.
    fn boxes(&self, camera: &Camera, x: f64, s: f64, t: f64) -> Vec<(f64, [f64; 4], f64)> {
        let r = camera.rotation();
        let c = camera.centre();
        let project = |p: DVec3| {
            let q = r * (p - c);
            (q.z > 0.5).then(|| camera.intrinsics.to_pixel(DVec2::new(q.x / q.z, q.y / q.z)))
        };
        let mut boxes: Vec<(f64, [f64; 4], f64)> = Vec::new();
        for v in &self.vehicles {
            let ahead = v.s + v.speed * t - s;
            if !(6.0..80.0).contains(&ahead) {
                continue;
            }
            let gx = v.x - x + self.curvature * ahead * ahead / 2.0;
            let corners = [
                DVec3::new(gx - VEHICLE_WIDTH_M / 2.0, ahead, 0.0),
                DVec3::new(gx + VEHICLE_WIDTH_M / 2.0, ahead, VEHICLE_HEIGHT_M),
            ];
            if let (Some(a), Some(b)) = (project(corners[0]), project(corners[1])) {
                boxes.push((
                    ahead,
                    [a.x.min(b.x), b.y.min(a.y), a.x.max(b.x), a.y.max(b.y)],
                    v.grey,
                ));
            }
        }
        boxes.sort_by(|a, b| b.0.total_cmp(&a.0));
        boxes
    }

    /// Metres of line `li` seen between `near` and `far` ahead of `camera` at (x, s), time
    /// t: inside the frame and not behind another vehicle (sampled every 0.25 m).
    pub fn seen_m(
        &self,
        camera: &Camera,
        (x, s, t): (f64, f64, f64),
        li: usize,
        (near, far): (f64, f64),
    ) -> f64 {
        let boxes = self.boxes(camera, x, s, t);
        let (w, h) = (camera.width as f64, camera.height as f64);
        let steps = ((far - near) / 0.25).round() as usize;
        let seen = (0..steps)
            .filter(|&k| {
                let y = near + (k as f64 + 0.5) * 0.25;
                camera
                    .ground_to_pixel(DVec2::new(
                        self.lines[li].x - x + self.curvature * y * y / 2.0,
                        y,
                    ))
                    .is_some_and(|p| {
                        (0.0..w).contains(&p.x)
                            && (0.0..h).contains(&p.y)
                            && !boxes.iter().any(|(d, r, _)| {
                                *d < y
                                    && (r[0]..=r[2]).contains(&p.x)
                                    && (r[1]..=r[3]).contains(&p.y)
                            })
                    })
            })
            .count();
        seen as f64 * 0.25
    }

    /// The ground's grey level at road point (x, s), under `shadows`.
    fn ground(&self, shadows: &[Shadow], x: f64, s: f64) -> f64 {
        let mut v = self.road;
        for (li, l) in self.lines.iter().enumerate() {
            let d = (x - l.x).abs();
            let on = match l.kind {
                LineType::Double => (d - (DOUBLE_GAP_M + l.width) / 2.0).abs() <= l.width / 2.0,
                _ => d <= l.width / 2.0,
            };
            if !on {
                continue;
            }
            if let Some((dash, gap)) = l.kind.pattern() {
                if (s + l.phase).rem_euclid(dash + gap) >= dash {
                    continue;
                }
            }
            if !self.worn(li, s) {
                v += self.paint[li];
            }
            break;
        }
        for sh in shadows {
            match *sh {
                Shadow::Tree {
                    centre,
                    radius,
                    light,
                } if centre.distance_squared(DVec2::new(x, s)) <= radius * radius => v *= light,
                Shadow::Bridge { from, to, light } if (from..to).contains(&s) => v *= light,
                _ => {}
            }
        }
        v
    }

    /// Renders the road seen by `camera` (distortion-free, its centre above its ground
    /// origin) standing at `x` across the road and `s` along it (the camera's ground frame
    /// turned by its yaw is the road's), at time `t` (for the other vehicles), with
    /// per-pixel noise from `noise_seed`.
    pub fn render(
        &self,
        camera: &Camera,
        x: f64,
        s: f64,
        t: f64,
        noise_seed: u64,
    ) -> Result<Image<u8>> {
        if !camera.intrinsics.distortion.is_none() {
            return Err(Error::invalid(
                "camera",
                "the rig renders through distortion-free cameras",
            ));
        }
        let (w, h) = (camera.width, camera.height);
        let horizon = camera.horizon_row(camera.intrinsics.cx).unwrap_or(0.0);
        let boxes = self.boxes(camera, x, s, t);
        let r = camera.rotation();
        // The shadows that can be seen (up to 300 m ahead), and the pixel rays' basis (the
        // rig's cameras have no distortion).
        let shadows: Vec<Shadow> = self
            .shadows
            .iter()
            .copied()
            .filter(|sh| match *sh {
                Shadow::Tree { centre, radius, .. } => {
                    (s - 5.0 - radius..s + 300.0 + radius).contains(&centre.y)
                }
                Shadow::Bridge { from, to, .. } => to > s - 5.0 && from < s + 300.0,
            })
            .collect();
        let rt = r.transpose();
        let i = &camera.intrinsics;
        let view = Rays {
            origin: rt * DVec3::new(-i.cx / i.fx, -i.cy / i.fy, 1.0),
            du: rt * DVec3::new(1.0 / i.fx, 0.0, 0.0),
            dv: rt * DVec3::new(0.0, 1.0 / i.fy, 0.0),
            height: camera.pose.height,
        };
        let mut data = vec![0u8; w as usize * h as usize];
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        let rows_per = (h as usize).div_ceil(threads).max(1);
        std::thread::scope(|scope| {
            for (ci, chunk) in data.chunks_mut(rows_per * w as usize).enumerate() {
                let (boxes, shadows, view) = (&boxes, &shadows, &view);
                scope.spawn(move || {
                    for (ri, row) in chunk.chunks_mut(w as usize).enumerate() {
                        let y = (ci * rows_per + ri) as u32;
                        for (xi, out) in row.iter_mut().enumerate() {
                            let v = self.pixel(
                                view,
                                shadows,
                                horizon,
                                boxes,
                                (xi as f64, y as f64),
                                (x, s),
                            );
                            let idx = (y as u64) << 32 | xi as u64;
                            let noise = unit(noise_seed ^ idx.wrapping_mul(0xD6E8_FEB8_6659_FD93));
                            *out = (v + 12.0 * noise - 6.0).round().clamp(0.0, 255.0) as u8;
                        }
                    }
                });
            }
        });
        Image::from_vec(w, h, data)
    }

    fn pixel(
        &self,
        view: &Rays,
        shadows: &[Shadow],
        horizon: f64,
        boxes: &[(f64, [f64; 4], f64)],
        (u, v): (f64, f64),
        (x, s): (f64, f64),
    ) -> f64 {
        if let Some(b) = boxes
            .iter()
            .rev()
            .find(|(_, r, _)| (r[0]..=r[2]).contains(&u) && (r[1]..=r[3]).contains(&v))
        {
            // A lighter band for the rear window.
            let r = b.1;
            let rel = (v - r[1]) / (r[3] - r[1]).max(1.0);
            return if (0.15..0.45).contains(&rel) {
                b.2 + 30.0
            } else {
                b.2
            };
        }
        if v < horizon + 1.0 {
            return self.road + 60.0;
        }
        let mut sum = 0.0;
        for (dx, dy) in [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)] {
            let ray = view.origin + view.du * (u + dx - 0.5) + view.dv * (v + dy - 0.5);
            sum += if ray.z < -1e-12 {
                let t = view.height / -ray.z;
                let (gx, gy) = (t * ray.x, t * ray.y);
                self.ground(shadows, x + gx - self.curvature * gy * gy / 2.0, s + gy)
            } else {
                self.road + 60.0
            };
        }
        sum / 4.0
    }
}

/// The rays of a distortion-free camera's pixels in ground axes: `origin + u du + v dv`.
struct Rays {
    origin: DVec3,
    du: DVec3,
    dv: DVec3,
    height: f64,
}

/// Renders a random scene (see the module docs) of `width` x `height` px.
pub fn render(rng: &mut impl Rng, width: u32, height: u32) -> Result<RigScene> {
    let camera = random_camera(rng, width, height, 2.0);
    let mut road = Road::random(rng, 40.0);
    let ego = rng.random_range(0..road.lanes());
    let x = road.lane_centre(ego) + rng.random_range(-0.6..0.6);
    // Up to two vehicles in the other lanes, 8-30 m ahead.
    let others: Vec<usize> = (0..road.lanes()).filter(|&k| k != ego).collect();
    if !others.is_empty() {
        for _ in 0..rng.random_range(0..=2) {
            let k = others[rng.random_range(0..others.len())];
            road.vehicles.push(Vehicle {
                x: road.lane_centre(k) + rng.random_range(-0.3..0.3),
                s: rng.random_range(8.0..30.0),
                speed: 0.0,
                grey: rng.random_range(20.0..70.0),
            });
        }
    }
    let image = road.render(&camera, x, 0.0, 0.0, rng.random())?;
    let seen_m = (0..road.lines.len())
        .map(|li| road.seen_m(&camera, (x, 0.0, 0.0), li, (6.0, 36.0)))
        .collect();
    let lines = road
        .lines
        .iter()
        .map(|l| RigLine { x: l.x - x, ..*l })
        .collect();
    Ok(RigScene {
        image,
        camera,
        lines,
        ego_left: ego,
        road_type: road.road_type,
        curvature: road.curvature,
        seen_m,
    })
}

/// What a [`Drive`]'s manoeuvre is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Manoeuvre {
    /// A change to the next lane over a broken line.
    LaneChange,
    /// A drift over a road edge (a continuous line) and back.
    Drift,
}

/// A manoeuvre of a [`Drive`] and the true time its line is crossed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveEvent {
    /// What it is.
    pub kind: Manoeuvre,
    /// Its side.
    pub side: Side,
    /// The indicator during it.
    pub indicator: Indicator,
    /// The type of the line crossed.
    pub line: LineType,
    /// When the vehicle's side (`half_width_m` from the camera) reaches the line's centre, s.
    pub crossing_s: f64,
    /// Whether a departure warning is due: every drift, and lane changes with the indicator
    /// off.
    pub should_warn: bool,
}

/// A rendered drive: a road, the car's lateral path, the manoeuvres.
#[derive(Debug, Clone)]
pub struct Drive {
    /// The road.
    pub road: Road,
    /// Frames a second.
    pub fps: f64,
    /// Frame count.
    pub frames: usize,
    /// Speed along the road, m/s.
    pub speed: f64,
    /// The camera (pitch and yaw at rest; the car pitches ±0.4° as it drives).
    pub camera: Camera,
    /// The manoeuvres, by time.
    pub events: Vec<DriveEvent>,
    /// The camera's distance from the road's left edge line at each frame, metres.
    pub x: Vec<f64>,
    /// The indicator at each frame.
    pub indicator: Vec<Indicator>,
    noise_seed: u64,
    half_width_m: f64,
}

/// A smooth step from 0 to 1 over `[0, 1]` (half a cosine).
fn smooth(u: f64) -> f64 {
    (1.0 - (std::f64::consts::PI * u.clamp(0.0, 1.0)).cos()) / 2.0
}

impl Drive {
    /// A random drive of `seconds` at `fps` frames a second on `width` x `height` frames;
    /// `half_width_m` is the car's half-width for the crossing times (the tracker's
    /// `vehicle_half_width_m`). Manoeuvres come every 6-12 s: a lane change where a broken
    /// line is beside the lane (3-6 s long, the indicator on from 1 s before for every other
    /// one), else a drift over the road edge (the car's side 0.35-0.6 m over it, 4-6 s there
    /// and back, the indicator on for every third). The alternations start at random; they
    /// are not drawn afresh each time, so that no drive is all indicated lane changes (a
    /// test's three drives once drew one warning due in seven manoeuvres).
    pub fn random(
        rng: &mut impl Rng,
        seconds: f64,
        fps: f64,
        width: u32,
        height: u32,
        half_width_m: f64,
    ) -> Result<Drive> {
        if !(seconds.is_finite() && seconds > 0.0 && fps.is_finite() && fps > 0.0) {
            return Err(Error::invalid("seconds, fps", "must be finite and > 0"));
        }
        let speed = rng.random_range(20.0..30.0);
        let length = seconds * speed + 100.0;
        let mut road = Road::random(rng, length);
        let camera = random_camera(rng, width, height, 1.5);
        let frames = (seconds * fps).round() as usize;
        let dt = 1.0 / fps;
        let mut lane = rng.random_range(0..road.lanes());
        // The lateral path: the lane centre's steps, then the weave on top.
        let mut base = vec![road.lane_centre(lane); frames];
        let mut indicator = vec![Indicator::Off; frames];
        let mut plans = Vec::new();
        // Which lane change (drift) of the alternation comes first.
        let (mut changes, mut drifts) = (rng.random_range(0..2u32), rng.random_range(0..3u32));
        let mut t = rng.random_range(3.0..6.0);
        while t + 7.0 < seconds {
            let i0 = (t * fps) as usize;
            let broken =
                |k: usize| matches!(road.lines[k].kind, LineType::Dashed | LineType::Merge);
            let mut sides = Vec::new();
            if broken(lane) {
                sides.push(Side::Left);
            }
            if broken(lane + 1) {
                sides.push(Side::Right);
            }
            let (kind, side, dur, dx) = if sides.is_empty() {
                let side = if rng.random_bool(0.5) {
                    Side::Left
                } else {
                    Side::Right
                };
                // From the lane centre to the car's side 0.2-0.5 m over the line.
                let over = road.lane_width / 2.0 - half_width_m + rng.random_range(0.35..0.6);
                (Manoeuvre::Drift, side, rng.random_range(4.0..6.0), over)
            } else {
                let side = sides[rng.random_range(0..sides.len())];
                (
                    Manoeuvre::LaneChange,
                    side,
                    rng.random_range(3.0..6.0),
                    road.lane_width,
                )
            };
            let sign = if side == Side::Left { -1.0 } else { 1.0 };
            // Alternated, not drawn, so that every drive has its share of warnings due.
            let on = match kind {
                Manoeuvre::LaneChange => {
                    changes += 1;
                    changes % 2 == 0
                }
                Manoeuvre::Drift => {
                    drifts += 1;
                    drifts % 3 == 0
                }
            };
            let start = base[i0];
            for (i, b) in base.iter_mut().enumerate().skip(i0) {
                let u = (i as f64 * dt - t) / dur;
                *b = start
                    + sign
                        * dx
                        * match kind {
                            Manoeuvre::LaneChange => smooth(u),
                            // Out over half the time, back over the other half.
                            Manoeuvre::Drift => smooth(2.0 * u) - smooth(2.0 * u - 1.0),
                        };
            }
            if on {
                let from = ((t - 1.0) * fps).max(0.0) as usize;
                let to = (((t + dur) * fps) as usize).min(frames);
                for ind in &mut indicator[from..to] {
                    *ind = match side {
                        Side::Left => Indicator::Left,
                        Side::Right => Indicator::Right,
                    };
                }
            }
            let line = if side == Side::Left { lane } else { lane + 1 };
            plans.push((kind, side, line, t, on));
            if kind == Manoeuvre::LaneChange {
                lane = if side == Side::Left {
                    lane - 1
                } else {
                    lane + 1
                };
            }
            t += dur + rng.random_range(6.0..12.0);
        }
        // The weave: two slow sines, 0.05-0.2 m.
        let (a1, p1, a2, p2) = (
            rng.random_range(0.05..0.12),
            rng.random_range(6.0..12.0),
            rng.random_range(0.0..0.08),
            rng.random_range(3.0..5.0),
        );
        let x: Vec<f64> = base
            .iter()
            .enumerate()
            .map(|(i, b)| {
                let t = i as f64 * dt;
                b + a1 * (std::f64::consts::TAU * t / p1).sin()
                    + a2 * (std::f64::consts::TAU * t / p2).sin()
            })
            .collect();
        // The true crossings: the first frame-to-frame step where the side reaches the line,
        // interpolated linearly between the frames.
        let mut events = Vec::new();
        for (kind, side, line, t0, on) in plans {
            let lx = road.lines[line].x;
            let gap = |xc: f64| match side {
                Side::Left => (xc - half_width_m) - lx,
                Side::Right => lx - (xc + half_width_m),
            };
            let i0 = (t0 * fps) as usize;
            let Some(i) = (i0.max(1)..frames).find(|&i| gap(x[i]) <= 0.0) else {
                continue;
            };
            let (g0, g1) = (gap(x[i - 1]), gap(x[i]));
            let crossing_s = (i as f64 - g1 / (g1 - g0).min(-1e-9)) * dt;
            events.push(DriveEvent {
                kind,
                side,
                indicator: if on {
                    match side {
                        Side::Left => Indicator::Left,
                        Side::Right => Indicator::Right,
                    }
                } else {
                    Indicator::Off
                },
                line: road.lines[line].kind,
                crossing_s: crossing_s.max(0.0),
                should_warn: kind == Manoeuvre::Drift || !on,
            });
        }
        // A few vehicles in the other lanes, within 2 m/s of the car.
        for _ in 0..rng.random_range(0..=3usize) {
            if road.lanes() < 2 {
                break;
            }
            let k = rng.random_range(0..road.lanes());
            road.vehicles.push(Vehicle {
                x: road.lane_centre(k),
                s: rng.random_range(10.0..40.0),
                speed: speed + rng.random_range(-2.0..2.0),
                grey: rng.random_range(20.0..70.0),
            });
        }
        Ok(Drive {
            road,
            fps,
            frames,
            speed,
            camera,
            events,
            x,
            indicator,
            noise_seed: rng.random(),
            half_width_m,
        })
    }

    /// The car's half-width the crossing times assume, metres.
    pub fn half_width_m(&self) -> f64 {
        self.half_width_m
    }

    /// The true camera at frame `i`: the drive's, yawed by the car's heading and pitched by
    /// its ±0.4° sway.
    pub fn camera_at(&self, i: usize) -> Camera {
        let dt = 1.0 / self.fps;
        let (a, b) = (i.saturating_sub(1), (i + 1).min(self.frames - 1));
        let vx = (self.x[b] - self.x[a]) / ((b - a).max(1) as f64 * dt);
        let t = i as f64 * dt;
        let mut c = self.camera;
        // Heading to the right (x growing) turns the camera right: negative yaw.
        c.pose.yaw -= (vx / self.speed).atan();
        c.pose.pitch += 0.4f64.to_radians() * (std::f64::consts::TAU * t / 2.7).sin();
        c
    }

    /// Renders frame `i`.
    pub fn frame(&self, i: usize) -> Result<Image<u8>> {
        if i >= self.frames {
            return Err(Error::invalid(
                "i",
                format!("frame {i} of a drive of {}", self.frames),
            ));
        }
        let t = i as f64 / self.fps;
        self.road.render(
            &self.camera_at(i),
            self.x[i],
            self.speed * t,
            t,
            self.noise_seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
        )
    }
}
