//! The camera room, on the ground floor: pinhole camera maths shared by
//! the simulator and perception (intrinsics, projection of points in the
//! optical frame to pixels and back, the ray of a pixel) and the exact
//! z-buffer rasteriser of a mesh ([`render`]). Pure functions, no I/O, no
//! noise (the sensor model is in `sim::sensor`). `sim` and `perception`
//! both build on it; it names neither.
//!
//! Conventions: the optical frame has z forward, x right, y down (ROS
//! `*_optical_frame`). Pixel (column `u`, row `v`) has its centre at
//! `u = fx * x / z + cx`, `v = fy * y / z + cy` (OpenCV and ROS CameraInfo
//! convention: integer coordinates are pixel centres, so the image spans
//! u in [-0.5, width - 0.5]). No distortion (the D435's colour stream is
//! published rectified with plumb_bob coefficients of zero).

pub mod render;

use nalgebra::{Point3, Vector3};

/// Pinhole intrinsics in pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Focal length along x (pixels).
    pub fx: f64,
    /// Focal length along y (pixels).
    pub fy: f64,
    /// Principal point, column.
    pub cx: f64,
    /// Principal point, row.
    pub cy: f64,
}

impl Intrinsics {
    /// The simulated Intel RealSense D435 as one aligned RGB-D camera: the
    /// colour imager at 640x480 (fx = fy = 615 px, about 55 x 43 degrees of
    /// field of view, principal point at the image centre), with depth
    /// registered to it (what `aligned_depth_to_color` publishes). The
    /// depth imagers' own focal length (387 px at 640x480) enters only the
    /// noise model (`sim::sensor::DepthNoise`).
    pub fn d435() -> Intrinsics {
        Intrinsics {
            width: 640,
            height: 480,
            fx: 615.0,
            fy: 615.0,
            cx: 320.0,
            cy: 240.0,
        }
    }

    /// The row-major 3x3 matrix K of sensor_msgs/CameraInfo.
    pub fn k(&self) -> [f64; 9] {
        [self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0]
    }

    /// From CameraInfo's K and image size; `None` unless fx, fy > 0 and all finite.
    pub fn from_k(width: u32, height: u32, k: &[f64; 9]) -> Option<Intrinsics> {
        let i = Intrinsics {
            width,
            height,
            fx: k[0],
            fy: k[4],
            cx: k[2],
            cy: k[5],
        };
        (i.fx > 0.0 && i.fy > 0.0 && k.iter().all(|x| x.is_finite())).then_some(i)
    }

    /// The pixel `(u, v)` a point in the optical frame projects to, or
    /// `None` for a point at or behind the camera (z <= 0). The pixel may lie
    /// outside the image.
    pub fn project(&self, point_in_camera: &Point3<f64>) -> Option<(f64, f64)> {
        let p = point_in_camera;
        (p.z > 0.0).then(|| (self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }

    /// The point at depth `z` (along the optical axis, not along the ray)
    /// seen at pixel `(u, v)`.
    pub fn unproject(&self, u: f64, v: f64, z: f64) -> Point3<f64> {
        Point3::new((u - self.cx) / self.fx * z, (v - self.cy) / self.fy * z, z)
    }

    /// The ray through pixel `(u, v)` scaled so that its z is 1: a point at
    /// depth z is `z * ray(u, v)`.
    pub fn ray(&self, u: f64, v: f64) -> Vector3<f64> {
        Vector3::new((u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0)
    }

    /// Whether pixel `(u, v)` lies inside the image (centres of the border
    /// pixels included).
    pub fn contains(&self, u: f64, v: f64) -> bool {
        u >= -0.5 && v >= -0.5 && u < self.width as f64 - 0.5 && v < self.height as f64 - 0.5
    }

    /// Pixels in the image.
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }
}
