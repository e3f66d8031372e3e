//! Cameras: orthographic and perspective, and the per-frame basis the ray
//! caster turns into one ray per pixel.

use glam::Vec3;

use crate::{Error, Result};

/// How rays leave the camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Projection {
    /// Parallel rays along the view direction.
    Orthographic,
    /// Rays from the eye through each pixel.
    Perspective,
}

/// A camera with its film: image size and background.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    /// Orthographic or perspective.
    pub projection: Projection,
    /// The eye (perspective) or the centre of the view plane (orthographic), world units.
    pub eye: Vec3,
    /// The point looked at.
    pub target: Vec3,
    /// Roughly up on screen; need not be orthogonal to the view direction.
    pub up: Vec3,
    /// Vertical field of view in degrees (perspective).
    pub fov_y_degrees: f32,
    /// Height of the view in world units (orthographic).
    pub view_height: f32,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Colour where rays see nothing, RGB in [0, 1].
    pub background: [f32; 3],
}

/// The largest image side voxcast accepts before asking a device.
pub const MAX_IMAGE_SIDE: u32 = 16384;
/// The most pixels in an image (8192 x 8192): a frame and its readback take
/// 20 bytes a pixel, so this bounds them at 1.3 GB.
pub const MAX_PIXELS: u64 = 1 << 26;

/// The camera as the ray caster uses it: `right` and `up` are scaled so that
/// screen coordinates in [-1, 1] reach the edges of the view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraBasis {
    /// Ray origin (perspective) or view-plane centre (orthographic).
    pub eye: Vec3,
    /// Screen x axis, scaled.
    pub right: Vec3,
    /// Screen y axis, scaled.
    pub up: Vec3,
    /// Unit view direction.
    pub forward: Vec3,
}

impl Camera {
    /// A camera on a sphere around a box of size `extent` centred on the origin,
    /// at azimuth / elevation in degrees (z up), framing the whole box.
    pub fn orbit(
        extent: [f32; 3],
        azimuth_degrees: f32,
        elevation_degrees: f32,
        projection: Projection,
        width: u32,
        height: u32,
    ) -> Camera {
        let radius = 0.5 * Vec3::from(extent).length();
        let (az, el) = (azimuth_degrees.to_radians(), elevation_degrees.to_radians());
        let direction = Vec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
        let fov_y_degrees = 30.0f32;
        let margin = 1.05;
        let distance = match projection {
            Projection::Perspective => margin * radius / (0.5 * fov_y_degrees.to_radians()).sin(),
            // Far enough that the view plane starts outside the box.
            Projection::Orthographic => 2.0 * radius,
        };
        Camera {
            projection,
            eye: direction * distance,
            target: Vec3::ZERO,
            up: Vec3::Z,
            fov_y_degrees,
            view_height: 2.0 * margin * radius,
            width,
            height,
            background: [0.0; 3],
        }
    }

    /// The camera turned `degrees` about its up axis through its target
    /// (counter-clockwise seen from above): a turntable's frame. Only the
    /// eye moves; the target, up vector and film stay.
    pub fn turned(&self, degrees: f32) -> Camera {
        let axis = self.up.normalize_or_zero();
        let rotation = glam::Quat::from_axis_angle(axis, degrees.to_radians());
        Camera {
            eye: self.target + rotation * (self.eye - self.target),
            ..self.clone()
        }
    }

    /// Checks sizes and geometry: image sides in 1..=MAX_IMAGE_SIDE, finite
    /// vectors, eye != target, up not along the view, field of view in (0, 180).
    pub fn validate(&self) -> Result<()> {
        for (name, side) in [("width", self.width), ("height", self.height)] {
            if side == 0 || side > MAX_IMAGE_SIDE {
                return Err(Error::input(format!(
                    "image {name} {side} is outside 1..={MAX_IMAGE_SIDE}"
                )));
            }
        }
        let pixels = self.width as u64 * self.height as u64;
        if pixels > MAX_PIXELS {
            return Err(Error::input(format!(
                "image {}x{} has {pixels} pixels, more than voxcast's limit of {MAX_PIXELS}",
                self.width, self.height
            )));
        }
        let finite = [self.eye, self.target, self.up]
            .iter()
            .all(|v| v.is_finite())
            && self.fov_y_degrees.is_finite()
            && self.view_height.is_finite();
        if !finite {
            return Err(Error::input("camera vectors and angles must be finite"));
        }
        let view = self.target - self.eye;
        if view.length() == 0.0 {
            return Err(Error::input("camera eye and target coincide"));
        }
        if view.normalize().cross(self.up.normalize_or_zero()).length() < 1e-6 {
            return Err(Error::input(
                "camera up vector is parallel to the view direction",
            ));
        }
        match self.projection {
            Projection::Perspective
                if !(self.fov_y_degrees > 0.0 && self.fov_y_degrees < 180.0) =>
            {
                Err(Error::input(format!(
                    "field of view {} degrees is outside (0, 180)",
                    self.fov_y_degrees
                )))
            }
            Projection::Orthographic if self.view_height <= 0.0 => {
                Err(Error::input("orthographic view height must be positive"))
            }
            _ => Ok(()),
        }
    }

    /// The basis the ray caster uses (call `validate` first).
    pub fn basis(&self) -> CameraBasis {
        let forward = (self.target - self.eye).normalize();
        let right = forward.cross(self.up).normalize();
        let up = right.cross(forward);
        let aspect = self.width as f32 / self.height as f32;
        let half_height = match self.projection {
            Projection::Perspective => (0.5 * self.fov_y_degrees.to_radians()).tan(),
            Projection::Orthographic => 0.5 * self.view_height,
        };
        CameraBasis {
            eye: self.eye,
            right: right * (half_height * aspect),
            up: up * half_height,
            forward,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Turning keeps the eye's distance and height along up, a full turn
    /// comes back to the eye, and a quarter turn is the orbit 90 degrees on.
    #[test]
    fn turning_orbits_the_eye_about_up() {
        let orbit = |azimuth| Camera::orbit([2.0; 3], azimuth, 45.0, Projection::Perspective, 8, 8);
        let camera = orbit(30.0);
        for degrees in [0.0, 10.0, 90.0, 200.0, 360.0] {
            let turned = camera.turned(degrees);
            let (a, b) = (camera.eye - camera.target, turned.eye - turned.target);
            assert!((a.length() - b.length()).abs() < 1e-4);
            assert!((a.dot(camera.up) - b.dot(camera.up)).abs() < 1e-4);
        }
        assert!((camera.turned(360.0).eye - camera.eye).length() < 1e-4);
        let (quarter, expected) = (camera.turned(90.0).eye, orbit(120.0).eye);
        assert!(
            (quarter - expected).length() < 1e-3,
            "{quarter} against {expected}"
        );
    }
}
