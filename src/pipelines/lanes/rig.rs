//! The synthetic road rig: rendered lane lines of known type and position, for what real
//! data cannot give (line types, exact offsets, the true pitch). TuSimple is the real
//! evidence ([`eval`](super::eval)).
//!
//! A scene: a flat road of random brightness and texture noise seen by a camera 1.2-1.6 m
//! up, pitched 4-8° (±2° around 6°), yawed up to ±1.5°, 1280x720 with a 60° field of view;
//! 1-4 lanes 3.3-3.9 m wide with the camera somewhere in one of them; lines 12-18 cm wide
//! whose brightness is 40-120 grey levels above the road. Line types follow the US MUTCD:
//! - continuous ([`LineType::Continuous`]), solid;
//! - dashed ([`LineType::Dashed`]), 3.05 m dashes and 9.15 m gaps (10 ft / 30 ft);
//! - merge ([`LineType::Merge`]), the dotted extension of lane drops, 0.9 m dots and 2.7 m
//!   gaps (3 ft / 9 ft);
//! - double ([`LineType::Double`]), two solid lines 12 cm apart.
//!
//! The road edges are continuous, the lines between lanes dashed, merge or double. Pixels are
//! rendered with 2x2 supersampling on the ground plane; a worn fraction of the paint (up to
//! 30 %, in random 0.5 m blotches) is missing.

pub use super::LineType;
use crate::camera::{Camera, Intrinsics, Pose};
use crate::{Image, Result};
use glam::DVec2;
use rand::Rng;

/// A rendered line: its centre X (metres, ground, at every Y), width and type.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigLine {
    /// Lateral position of the line's centre, metres (X right of the camera).
    pub x: f64,
    /// Paint width, metres (of each of a double line's two lines).
    pub width: f64,
    /// Its type.
    pub kind: LineType,
    /// The dash pattern's phase, metres.
    pub phase: f64,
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
}

/// The rig's nominal camera pitch, degrees: scenes are pitched 2° either side of it.
pub const NOMINAL_PITCH_DEG: f64 = 6.0;

/// The gap between the two lines of a double line, metres.
pub const DOUBLE_GAP_M: f64 = 0.12;

/// Renders a random scene (see the module docs) of `width` x `height` px.
pub fn render(rng: &mut impl Rng, width: u32, height: u32) -> Result<RigScene> {
    let f = width as f64 / 2.0 / 30f64.to_radians().tan();
    let camera = Camera {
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
            height: rng.random_range(1.2..1.6),
            pitch: (NOMINAL_PITCH_DEG + rng.random_range(-2.0..2.0)).to_radians(),
            yaw: rng.random_range(-1.5f64..1.5).to_radians(),
            ..Default::default()
        },
    };
    let lanes = rng.random_range(1..=4usize);
    let lane_w = rng.random_range(3.3..3.9);
    let ego = rng.random_range(0..lanes);
    let offset = rng.random_range(-0.6..0.6); // camera right of the ego lane's centre
    let left_edge = -(ego as f64 + 0.5) * lane_w - offset;
    let mut lines = Vec::new();
    for k in 0..=lanes {
        let kind = if k == 0 || k == lanes {
            LineType::Continuous
        } else {
            [LineType::Dashed, LineType::Merge, LineType::Double][rng.random_range(0..3)]
        };
        lines.push(RigLine {
            x: left_edge + k as f64 * lane_w,
            width: rng.random_range(0.12..0.18),
            kind,
            phase: rng.random_range(0.0..12.2),
        });
    }
    let road = rng.random_range(70.0..130.0);
    let paint: Vec<f64> = lines
        .iter()
        .map(|_| rng.random_range(40.0..120.0))
        .collect();
    let wear = rng.random_range(0.0..0.3);
    // Worn blotches: a hash of the 0.5 m cell of each line.
    let seed: u64 = rng.random();
    let worn = |li: usize, y: f64| {
        let cell = (y / 0.5).floor() as i64 as u64;
        let mut h = seed
            ^ (li as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ cell.wrapping_mul(0xBF58_476D_1CE4_E5B9);
        h ^= h >> 31;
        h = h.wrapping_mul(0x94D0_49BB_1331_11EB);
        h ^= h >> 29;
        ((h >> 11) as f64 / (1u64 << 53) as f64) < wear
    };
    let painted = |g: DVec2| -> Option<usize> {
        for (li, l) in lines.iter().enumerate() {
            let d = (g.x - l.x).abs();
            let on = match l.kind {
                LineType::Double => (d - (DOUBLE_GAP_M + l.width) / 2.0).abs() <= l.width / 2.0,
                _ => d <= l.width / 2.0,
            };
            if !on {
                continue;
            }
            if let Some((dash, gap)) = l.kind.pattern() {
                if (g.y + l.phase).rem_euclid(dash + gap) >= dash {
                    continue;
                }
            }
            if worn(li, g.y) {
                continue;
            }
            return Some(li);
        }
        None
    };
    let horizon = camera.horizon_row(camera.intrinsics.cx).unwrap_or(0.0);
    let mut noise = || rng.random_range(-6.0..6.0);
    let mut data = Vec::with_capacity(width as usize * height as usize);
    for y in 0..height {
        for x in 0..width {
            let v = if (y as f64) < horizon + 1.0 {
                road + 60.0
            } else {
                let mut sum = 0.0;
                for (dx, dy) in [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)] {
                    let px = DVec2::new(x as f64 + dx - 0.5, y as f64 + dy - 0.5);
                    sum += match camera.pixel_to_ground(px).and_then(&painted) {
                        Some(li) => road + paint[li],
                        None => road,
                    };
                }
                sum / 4.0
            };
            data.push((v + noise()).round().clamp(0.0, 255.0) as u8);
        }
    }
    Ok(RigScene {
        image: Image::from_vec(width, height, data)?,
        camera,
        lines,
        ego_left: ego,
    })
}
