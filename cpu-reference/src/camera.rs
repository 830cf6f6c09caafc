//! A pinhole camera over a flat ground plane: the host-side model behind bird's-eye views,
//! expected line widths and floor coordinates. `f64` throughout; nothing here runs in a shader —
//! the GPU only reads the fixed-point remap tables built from it ([`crate::remap::RemapMap`]).
//!
//! # Axes and units
//! ```text
//!            Z (up)
//!            |   Y (forward, along the vehicle)
//!            |  /
//!            | /
//!  ground ---+------ X (right)        the ground is the plane Z = 0; metres
//! ```
//! The camera centre sits at `(lateral, longitudinal, height)` metres. With every angle zero
//! it looks along +Y, image x to the right (+X) and image y down (-Z). Then, in this order:
//! **yaw** turns it about the vertical axis (positive to the left, counter-clockwise seen from
//! above), **pitch** tilts it down about its own x axis (positive looks at the ground), and
//! **roll** turns the image about the optical axis (positive clockwise in the image). Angles
//! are radians. Image coordinates follow OpenCV: pixel centres at integers, `(cx, cy)` the
//! principal point; distortion is OpenCV's `k1, k2, p1, p2, k3` model.

use crate::error::{Error, Result};
use glam::{DMat3, DVec2, DVec3};

/// OpenCV's radial-tangential distortion (`k1, k2, p1, p2, k3`); all zero for none.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Distortion {
    /// Radial r² coefficient.
    pub k1: f64,
    /// Radial r⁴ coefficient.
    pub k2: f64,
    /// Tangential coefficient 1.
    pub p1: f64,
    /// Tangential coefficient 2.
    pub p2: f64,
    /// Radial r⁶ coefficient.
    pub k3: f64,
}

impl Distortion {
    /// True when every coefficient is zero.
    pub fn is_none(&self) -> bool {
        *self == Distortion::default()
    }

    /// Distorts normalised coordinates (OpenCV's formula).
    pub fn apply(&self, p: DVec2) -> DVec2 {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + ((self.k3 * r2 + self.k2) * r2 + self.k1) * r2;
        let xy2 = 2.0 * x * y;
        DVec2::new(
            x * radial + self.p1 * xy2 + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + self.p2 * xy2,
        )
    }

    /// Inverts [`Distortion::apply`] by fixed-point iteration (as `cv::undistortPoints`),
    /// then polishes with Newton steps; `None` where the model does not invert (outside the
    /// calibrated field, where the polynomial folds back), else exact to ~1e-12.
    pub fn remove(&self, d: DVec2) -> Option<DVec2> {
        if self.is_none() {
            return Some(d);
        }
        let mut p = d;
        for _ in 0..20 {
            let (x, y) = (p.x, p.y);
            let r2 = x * x + y * y;
            let radial = 1.0 + ((self.k3 * r2 + self.k2) * r2 + self.k1) * r2;
            let dx = self.p1 * 2.0 * x * y + self.p2 * (r2 + 2.0 * x * x);
            let dy = self.p1 * (r2 + 2.0 * y * y) + self.p2 * 2.0 * x * y;
            p = DVec2::new((d.x - dx) / radial, (d.y - dy) / radial);
        }
        for _ in 0..8 {
            let e = self.apply(p) - d;
            let (x, y) = (p.x, p.y);
            let r2 = x * x + y * y;
            let radial = 1.0 + ((self.k3 * r2 + self.k2) * r2 + self.k1) * r2;
            let dr = self.k1 + (2.0 * self.k2 + 3.0 * self.k3 * r2) * r2;
            let cross = 2.0 * x * y * dr + 2.0 * self.p1 * x + 2.0 * self.p2 * y;
            let jxx = radial + 2.0 * x * x * dr + 2.0 * self.p1 * y + 6.0 * self.p2 * x;
            let jyy = radial + 2.0 * y * y * dr + 6.0 * self.p1 * y + 2.0 * self.p2 * x;
            let det = jxx * jyy - cross * cross;
            if det.abs() < 1e-12 {
                break;
            }
            p -= DVec2::new(
                (jyy * e.x - cross * e.y) / det,
                (jxx * e.y - cross * e.x) / det,
            );
        }
        let ok = p.is_finite() && (self.apply(p) - d).length() <= 1e-13 * (1.0 + d.length());
        // The inverse must be the branch nearest the centre: the radial factor stays positive.
        let r2 = p.length_squared();
        let radial = 1.0 + ((self.k3 * r2 + self.k2) * r2 + self.k1) * r2;
        (ok && radial > 0.0).then_some(p)
    }
}

/// Pinhole intrinsics in pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Lens distortion.
    pub distortion: Distortion,
}

impl Intrinsics {
    /// Normalised coordinates to pixels (distortion applied).
    pub fn to_pixel(&self, n: DVec2) -> DVec2 {
        let d = self.distortion.apply(n);
        DVec2::new(self.fx * d.x + self.cx, self.fy * d.y + self.cy)
    }

    /// Pixels to normalised coordinates (distortion removed); `None` where the distortion
    /// model does not invert.
    pub fn to_normalised(&self, px: DVec2) -> Option<DVec2> {
        let d = DVec2::new((px.x - self.cx) / self.fx, (px.y - self.cy) / self.fy);
        self.distortion.remove(d)
    }

    /// The 3x3 camera matrix (no distortion).
    pub fn matrix(&self) -> DMat3 {
        DMat3::from_cols(
            DVec3::new(self.fx, 0.0, 0.0),
            DVec3::new(0.0, self.fy, 0.0),
            DVec3::new(self.cx, self.cy, 1.0),
        )
    }
}

/// Where the camera is and how it is turned, over the ground plane.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    /// Height of the camera centre above the ground, metres (> 0).
    pub height: f64,
    /// Tilt down, radians.
    pub pitch: f64,
    /// Turn to the left about the vertical, radians.
    pub yaw: f64,
    /// Turn about the optical axis, radians.
    pub roll: f64,
    /// Camera centre along X (right), metres.
    pub lateral: f64,
    /// Camera centre along Y (forward), metres.
    pub longitudinal: f64,
}

/// A calibrated camera over the ground: image size, intrinsics, pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Intrinsics.
    pub intrinsics: Intrinsics,
    /// Pose over the ground.
    pub pose: Pose,
}

fn finite(arg: &'static str, v: f64) -> Result<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(Error::invalid(arg, format!("{v} is not finite")))
    }
}

impl Camera {
    /// Checks every parameter: finite, positive focal lengths and height, a non-empty image.
    pub fn validate(&self) -> Result<()> {
        let i = &self.intrinsics;
        let d = &i.distortion;
        let p = &self.pose;
        for (arg, v) in [
            ("fx", i.fx),
            ("fy", i.fy),
            ("cx", i.cx),
            ("cy", i.cy),
            ("k1", d.k1),
            ("k2", d.k2),
            ("p1", d.p1),
            ("p2", d.p2),
            ("k3", d.k3),
            ("height", p.height),
            ("pitch", p.pitch),
            ("yaw", p.yaw),
            ("roll", p.roll),
            ("lateral", p.lateral),
            ("longitudinal", p.longitudinal),
        ] {
            finite(arg, v)?;
        }
        if i.fx <= 0.0 || i.fy <= 0.0 {
            return Err(Error::invalid("fx, fy", "focal lengths must be > 0 px"));
        }
        if p.height <= 0.0 {
            return Err(Error::invalid(
                "height",
                "the camera must be above the ground (> 0 m)",
            ));
        }
        if self.width == 0 || self.height == 0 {
            return Err(Error::invalid("width, height", "the image is empty"));
        }
        Ok(())
    }

    /// The rotation from ground coordinates to camera coordinates (OpenCV's camera axes).
    pub fn rotation(&self) -> DMat3 {
        let p = &self.pose;
        // Ground axes to a level camera looking along +Y: x = X, y = -Z, z = Y (rows).
        let base = DMat3::from_cols(
            DVec3::new(1.0, 0.0, 0.0),
            DVec3::new(0.0, 0.0, 1.0),
            DVec3::new(0.0, -1.0, 0.0),
        );
        let (sy, cy) = p.yaw.sin_cos();
        // Points turn by -yaw when the camera turns by +yaw about Z.
        let yaw = DMat3::from_cols(
            DVec3::new(cy, -sy, 0.0),
            DVec3::new(sy, cy, 0.0),
            DVec3::new(0.0, 0.0, 1.0),
        );
        let (sp, cp) = p.pitch.sin_cos();
        // Rx(pitch): (y, z) -> (y cos - z sin, y sin + z cos).
        let pitch = DMat3::from_cols(
            DVec3::new(1.0, 0.0, 0.0),
            DVec3::new(0.0, cp, sp),
            DVec3::new(0.0, -sp, cp),
        );
        let (sr, cr) = p.roll.sin_cos();
        let roll = DMat3::from_cols(
            DVec3::new(cr, sr, 0.0),
            DVec3::new(-sr, cr, 0.0),
            DVec3::new(0.0, 0.0, 1.0),
        );
        roll * pitch * base * yaw
    }

    /// The camera centre in ground coordinates, metres.
    pub fn centre(&self) -> DVec3 {
        DVec3::new(self.pose.lateral, self.pose.longitudinal, self.pose.height)
    }

    /// A ground point (X, Y) in metres to its image pixel; `None` behind the camera.
    pub fn ground_to_pixel(&self, g: DVec2) -> Option<DVec2> {
        let p = self.rotation() * (DVec3::new(g.x, g.y, 0.0) - self.centre());
        if p.z <= 1e-12 {
            return None;
        }
        Some(self.intrinsics.to_pixel(DVec2::new(p.x / p.z, p.y / p.z)))
    }

    /// An image pixel to the ground point it sees, metres; `None` at or above the horizon
    /// (or where the distortion model does not invert).
    pub fn pixel_to_ground(&self, px: DVec2) -> Option<DVec2> {
        let n = self.intrinsics.to_normalised(px)?;
        let ray = self.rotation().transpose() * DVec3::new(n.x, n.y, 1.0);
        if ray.z >= -1e-12 {
            return None;
        }
        let c = self.centre();
        let t = -c.z / ray.z;
        Some(DVec2::new(c.x + t * ray.x, c.y + t * ray.y))
    }

    /// Fails when no pixel of the image's bottom row sees the ground (the camera looks above
    /// the horizon).
    pub fn check_ground_visible(&self) -> Result<()> {
        let y = self.height as f64 - 0.5;
        let seen = (0..=16).any(|i| {
            let x = i as f64 / 16.0 * (self.width as f64 - 1.0);
            self.pixel_to_ground(DVec2::new(x, y)).is_some()
        });
        if seen {
            Ok(())
        } else {
            Err(Error::invalid(
                "pitch",
                "the camera sees no ground: the whole image is at or above the horizon",
            ))
        }
    }

    /// The homography from ground points (X, Y, 1) to undistorted image pixels.
    pub fn ground_homography(&self) -> DMat3 {
        let r = self.rotation();
        let t = -(r * self.centre());
        self.intrinsics.matrix() * DMat3::from_cols(r.x_axis, r.y_axis, t)
    }

    /// The image line `a u + b v + c = 0` (normalised `a² + b² = 1`) where the ground meets
    /// the sky, ignoring distortion; `None` when the camera looks straight down.
    pub fn horizon(&self) -> Option<DVec3> {
        // Directions with no vertical component: world ray z = (R^T n).z = R.row? -> column 2.
        let r = self.rotation();
        // Camera directions d with (R^T d).z = 0: d . (the third column of R) = 0.
        let nz = r.z_axis;
        let k = self.intrinsics.matrix();
        let l = k.inverse().transpose() * nz;
        let s = (l.x * l.x + l.y * l.y).sqrt();
        (s > 1e-12).then(|| l / s)
    }

    /// The image row of the horizon at column `u`, ignoring distortion.
    pub fn horizon_row(&self, u: f64) -> Option<f64> {
        let l = self.horizon()?;
        (l.y.abs() > 1e-12).then(|| -(l.x * u + l.z) / l.y)
    }

    /// The vanishing point of ground lines along direction (dx, dy), pixels, ignoring
    /// distortion; `None` when they vanish behind the camera or at infinity in the image.
    pub fn vanishing_point(&self, dir: DVec2) -> Option<DVec2> {
        let p = self.rotation() * DVec3::new(dir.x, dir.y, 0.0);
        if p.z <= 1e-12 {
            return None;
        }
        let i = &self.intrinsics;
        Some(DVec2::new(i.fx * p.x / p.z + i.cx, i.fy * p.y / p.z + i.cy))
    }

    /// The pitch (radians) that puts the vanishing point of lines along +Y at image row `v`,
    /// for zero yaw and roll: `atan((cy - v) / fy)` (IVVI's pitch from the lane vanishing point).
    pub fn pitch_from_vanishing_row(intrinsics: &Intrinsics, v: f64) -> f64 {
        ((intrinsics.cy - v) / intrinsics.fy).atan()
    }

    /// A ground line `X cos phi + Y sin phi = rho` (metres, radians) to the image line
    /// `a u + b v + c = 0`, normalised, ignoring distortion.
    pub fn ground_line_to_image(&self, rho: f64, phi: f64) -> Option<DVec3> {
        let h = self.ground_homography();
        let l = h.inverse().transpose() * DVec3::new(phi.cos(), phi.sin(), -rho);
        let s = (l.x * l.x + l.y * l.y).sqrt();
        (s > 1e-12 && l.is_finite()).then(|| l / s)
    }

    /// An image line `a u + b v + c = 0` to the ground line `(rho, phi)` (metres, radians,
    /// `rho >= 0`), ignoring distortion.
    pub fn image_line_to_ground(&self, line: DVec3) -> Option<(f64, f64)> {
        let g = self.ground_homography().transpose() * line;
        let s = (g.x * g.x + g.y * g.y).sqrt();
        if s < 1e-15 || !g.is_finite() {
            return None;
        }
        let (mut a, mut b, mut c) = (g.x / s, g.y / s, g.z / s);
        if -c < 0.0 {
            a = -a;
            b = -b;
            c = -c;
        }
        Some((-c, b.atan2(a)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn test_camera() -> Camera {
        Camera {
            width: 640,
            height: 480,
            intrinsics: Intrinsics {
                fx: 535.9,
                fy: 535.9,
                cx: 342.3,
                cy: 235.6,
                distortion: Distortion {
                    k1: -0.1,
                    k2: 0.01,
                    p1: 0.001,
                    p2: -0.0005,
                    k3: 0.0,
                },
            },
            pose: Pose {
                height: 1.3,
                pitch: 0.3,
                yaw: 0.05,
                roll: -0.02,
                lateral: 0.2,
                longitudinal: -1.0,
            },
        }
    }

    #[test]
    fn level_camera_sees_the_principal_point_on_the_horizon() {
        let mut c = test_camera();
        c.pose = Pose {
            height: 1.0,
            ..Default::default()
        };
        c.intrinsics.distortion = Distortion::default();
        let r = c.horizon_row(c.intrinsics.cx).unwrap();
        assert!((r - c.intrinsics.cy).abs() < 1e-9);
        let g = c
            .pixel_to_ground(DVec2::new(c.intrinsics.cx, c.intrinsics.cy + 50.0))
            .unwrap();
        assert!(g.x.abs() < 1e-6 && g.y > 0.0);
    }

    #[test]
    fn the_horizon_passes_through_every_ground_vanishing_point() {
        // A pitched, yawed and rolled camera: the horizon is not symmetric about cy.
        let mut c = test_camera();
        c.intrinsics.distortion = Distortion::default();
        c.pose.pitch = 0.12;
        c.pose.yaw = -0.05;
        c.pose.roll = 0.02;
        for dir in [
            DVec2::new(0.0, 1.0),
            DVec2::new(0.3, 1.0),
            DVec2::new(-0.2, 1.0),
        ] {
            let vp = c.vanishing_point(dir).unwrap();
            let row = c.horizon_row(vp.x).unwrap();
            assert!((row - vp.y).abs() < 1e-6, "{dir:?}: {vp:?} vs row {row}");
        }
        // Looking down, the horizon is above the principal point.
        assert!(c.horizon_row(c.intrinsics.cx).unwrap() < c.intrinsics.cy);
    }

    #[test]
    fn pixel_ground_round_trip() {
        let c = test_camera();
        for v in (260..480).step_by(20) {
            for u in (0..640).step_by(40) {
                let px = DVec2::new(u as f64, v as f64);
                let g = c.pixel_to_ground(px).expect("below the horizon");
                let back = c.ground_to_pixel(g).unwrap();
                assert!((back - px).length() < 1e-9, "{px:?} -> {g:?} -> {back:?}");
            }
        }
    }

    #[test]
    fn pitch_from_vanishing_point_inverts() {
        let mut c = test_camera();
        c.pose.yaw = 0.0;
        c.pose.roll = 0.0;
        let vp = c.vanishing_point(DVec2::new(0.0, 1.0)).unwrap();
        let pitch = Camera::pitch_from_vanishing_row(&c.intrinsics, vp.y);
        assert!((pitch - c.pose.pitch).abs() < 1e-12);
    }

    #[test]
    fn ground_lines_round_trip() {
        let mut c = test_camera();
        c.intrinsics.distortion = Distortion::default();
        for (rho, phi) in [(0.5, 0.0), (1.2, 0.3), (0.1, 1.2), (2.0, -0.4)] {
            let l = c.ground_line_to_image(rho, phi).unwrap();
            let (r2, p2) = c.image_line_to_ground(l).unwrap();
            assert!(
                (r2 - rho).abs() < 1e-9 && (p2 - phi).abs() < 1e-9,
                "{rho} {phi} -> {r2} {p2}"
            );
        }
    }
}
