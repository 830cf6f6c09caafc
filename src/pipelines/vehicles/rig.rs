//! The synthetic rig: rendered vehicle rears on a flat road, for what real data cannot give
//! (exact boxes under controlled variation). KITTI is the real evidence
//! ([`eval`](super::eval)).
//!
//! A scene: sky above the horizon, a road of random brightness with mild noise, and one rear
//! at a random ground point 9-28 m ahead, up to 3 m either side: a body 1.5-2.3 m wide of
//! random grey (dark to light), a rear window darker or lighter than the body under a
//! chamfered roof, a bumper band, the black shadow underneath; the whole scene under a random
//! gain (lighting).

use super::BoxPx;
use crate::camera::{Camera, Distortion, Intrinsics, Pose};
use crate::{Image, Result};
use glam::DVec2;
use rand::Rng;

/// The rig's camera for `w x h` frames: f = 700 px at 640 wide, 1.3 m up, pitched 0.04 rad
/// down, principal point at the centre.
pub fn road_camera(w: u32, h: u32) -> Camera {
    let f = 700.0 * w as f64 / 640.0;
    Camera {
        width: w,
        height: h,
        intrinsics: Intrinsics {
            fx: f,
            fy: f,
            cx: (w as f64 - 1.0) / 2.0,
            cy: (h as f64 - 1.0) / 2.0,
            distortion: Distortion::default(),
        },
        pose: Pose {
            height: 1.3,
            pitch: 0.04,
            ..Default::default()
        },
    }
}

/// A rendered rear (see the module docs): the grey frame and the vehicle's box
/// `(x0, y0, x1, y1)`, px, exclusive ends.
pub fn render_rear(rng: &mut impl Rng, cam: &Camera) -> Result<(Image<u8>, BoxPx)> {
    let (w, h) = (cam.width, cam.height);
    let (xg, yg) = (rng.random_range(-3.0..3.0), rng.random_range(9.0..28.0));
    let width_m = rng.random_range(1.5..2.3);
    let p0 = cam.ground_to_pixel(DVec2::new(xg - width_m / 2.0, yg));
    let p1 = cam.ground_to_pixel(DVec2::new(xg + width_m / 2.0, yg));
    let (Some(p0), Some(p1)) = (p0, p1) else {
        return Err(crate::Error::invalid(
            "cam",
            "the road ahead is not in view",
        ));
    };
    let (x0, x1) = (p0.x.round() as i32, p1.x.round() as i32);
    let bw = x1 - x0;
    let bh = (bw as f64 * rng.random_range(0.75..0.95)).round() as i32;
    let y1 = p0.y.round() as i32;
    let y0 = y1 - bh;
    let horizon = cam.horizon_row(cam.intrinsics.cx).unwrap_or(0.0);
    let body: i32 = rng.random_range(40..170);
    let window: i32 = if rng.random_bool(0.5) {
        (body - rng.random_range(30..60)).max(10)
    } else {
        (body + rng.random_range(30..60)).min(230)
    };
    let road: i32 = rng.random_range(140..200);
    let sky: i32 = rng.random_range(190..240);
    let gain = rng.random_range(0.7..1.15);
    let (t, m) = ((bh as f64 * 0.35) as i32, (bh as f64 * 0.75) as i32);
    let roof = (bw as f64 * 0.12) as i32;
    let img = Image::from_fn(w, h, |x, y| {
        let (x, y) = (x as i32, y as i32);
        let mut v = if (y as f64) < horizon { sky } else { road };
        if (x0..=x1).contains(&x) && (y0..=y1).contains(&y) {
            let dy = y - y0;
            // Chamfered roof corners: the inset shrinks to 0 over the top eighth of the box.
            let cap = (bh / 8).max(1);
            let inset = roof * (cap - dy).max(0) / cap;
            if x >= x0 + inset && x <= x1 - inset {
                v = if dy < t {
                    window
                } else if dy < m {
                    body
                } else if dy < m + 2 {
                    (body - 40).max(5) // bumper
                } else {
                    12 // the shadow underneath
                };
            }
        }
        let v = v as f64 * gain + rng.random_range(-4.0..=4.0);
        v.round().clamp(0.0, 255.0) as u8
    })?;
    Ok((img, (x0 as u32, y0 as u32, x1 as u32 + 1, y1 as u32 + 1)))
}
