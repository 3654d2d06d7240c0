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
//! u in [-0.5, width - 0.5]). One camera model, [`CameraInfo`]: pinhole with
//! OpenCV's rational distortion (plumb-bob its special case), as ROS
//! `sensor_msgs/CameraInfo` carries it. The rasteriser draws the pinhole
//! (rectified) image; a distorted recording is remapped onto its pinhole
//! twin before perception (`perception::undistort`). Depth images
//! ([`DepthImage`], owned [`DepthBuffer`]): ROS `16UC1` millimetres or
//! `32FC1` metres, as every decoder (recordings, the live camera) hands
//! them over.

pub mod render;

use nalgebra::{Point3, Vector3};

/// A depth image, row-major, `width * height` values.
#[derive(Debug, Clone, Copy)]
pub enum DepthImage<'a> {
    /// 16-bit unsigned millimetres (ROS `16UC1`); 0 means no reading.
    Millimetres(&'a [u16]),
    /// 32-bit float metres (ROS `32FC1`); 0, NaN and infinities mean no reading.
    Metres(&'a [f32]),
}

/// An owned depth image (what a decoder hands over).
#[derive(Debug, Clone, PartialEq)]
pub enum DepthBuffer {
    /// 16UC1, millimetres.
    Millimetres(Vec<u16>),
    /// 32FC1, metres.
    Metres(Vec<f32>),
}

impl DepthBuffer {
    /// The image view of it.
    pub fn as_image(&self) -> DepthImage<'_> {
        match self {
            DepthBuffer::Millimetres(d) => DepthImage::Millimetres(d),
            DepthBuffer::Metres(d) => DepthImage::Metres(d),
        }
    }
}

impl DepthImage<'_> {
    pub(crate) fn len(&self) -> usize {
        match self {
            DepthImage::Millimetres(d) => d.len(),
            DepthImage::Metres(d) => d.len(),
        }
    }

    /// Depth in metres at index `i`, `None` where there is no valid reading.
    pub(crate) fn metres(&self, i: usize) -> Option<f64> {
        let z = match self {
            DepthImage::Millimetres(d) => d[i] as f64 * 1e-3,
            DepthImage::Metres(d) => d[i] as f64,
        };
        (z.is_finite() && z > 0.0).then_some(z)
    }
}

/// A camera no pixel can be projected through (the message says which
/// value is wrong).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("bad camera intrinsics: {0}")]
pub struct BadCamera(pub String);

/// Pinhole intrinsics with distortion, as in ROS `sensor_msgs/CameraInfo`
/// (`K = [fx 0 cx; 0 fy cy; 0 0 1]`): OpenCV's rational model,
/// `D = [k1, k2, t1, t2, k3, k4, k5, k6]` (ROS `rational_polynomial`, the
/// Azure Kinect's), of which plumb-bob (Brown-Conrady, the D435's) is the
/// case `k4 = k5 = k6 = 0`.
///
/// The one camera model of the library: the simulator renders through it,
/// perception back-projects through it, recordings read and write it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CameraInfo {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Coefficients `[k1, k2, t1, t2, k3, k4, k5, k6]` (all zero: no
    /// distortion; plumb-bob's five and three zeros for a plumb-bob camera).
    pub distortion: [f64; 8],
}

impl CameraInfo {
    /// A distortion-free camera.
    pub fn pinhole(width: u32, height: u32, fx: f64, fy: f64, cx: f64, cy: f64) -> Self {
        CameraInfo {
            width,
            height,
            fx,
            fy,
            cx,
            cy,
            distortion: [0.0; 8],
        }
    }

    /// The simulated Intel RealSense D435 as one aligned RGB-D camera: the
    /// colour imager at 640x480 (fx = fy = 615 px, about 55 x 43 degrees of
    /// field of view, principal point at the image centre, published
    /// rectified: no distortion), with depth registered to it (what
    /// `aligned_depth_to_color` publishes). The depth imagers' own focal
    /// length (387 px at 640x480) enters only the noise model
    /// (`sim::sensor::DepthNoise`).
    pub fn d435() -> CameraInfo {
        CameraInfo::pinhole(640, 480, 615.0, 615.0, 320.0, 240.0)
    }

    /// The row-major 3x3 matrix K of sensor_msgs/CameraInfo.
    pub fn k(&self) -> [f64; 9] {
        [self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0]
    }

    /// A distortion-free camera from CameraInfo's K and the image size;
    /// `None` unless fx, fy > 0 and all finite.
    pub fn from_k(width: u32, height: u32, k: &[f64; 9]) -> Option<CameraInfo> {
        let i = CameraInfo::pinhole(width, height, k[0], k[4], k[2], k[5]);
        (i.fx > 0.0 && i.fy > 0.0 && k.iter().all(|x| x.is_finite())).then_some(i)
    }

    /// The pixel `(u, v)` a point in the optical frame projects to through
    /// the pinhole part alone (distortion ignored: the rasteriser's
    /// projection, which draws the rectified image), or `None` for a point
    /// at or behind the camera (z <= 0). The pixel may lie outside the image.
    pub fn project_pinhole(&self, point_in_camera: &Point3<f64>) -> Option<(f64, f64)> {
        let p = point_in_camera;
        (p.z > 0.0).then(|| (self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }

    /// The ray through pixel `(u, v)` of the pinhole part, scaled so that
    /// its z is 1: a point at depth z is `z * ray(u, v)` (for a distorted
    /// camera, [`CameraInfo::back_project`] is the ray of the raw pixel).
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

    /// Whether any distortion coefficient is set.
    pub fn is_distorted(&self) -> bool {
        self.distortion.iter().any(|d| *d != 0.0)
    }

    /// The radial factor `(1 + k1 r2 + k2 r4 + k3 r6) / (1 + k4 r2 + k5 r4
    /// + k6 r6)` at `r2` and its derivative with respect to `r2`.
    fn radial(&self, r2: f64) -> (f64, f64) {
        let [k1, k2, _, _, k3, k4, k5, k6] = self.distortion;
        let n = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let d = 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6));
        let dn = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2);
        let dd = k4 + r2 * (2.0 * k5 + 3.0 * k6 * r2);
        (n / d, (dn * d - n * dd) / (d * d))
    }

    /// Refuses a camera no pixel can be projected through: zero width or
    /// height, a focal length that is not finite and positive, a principal
    /// point or distortion coefficient that is not finite.
    pub fn check(&self) -> Result<(), BadCamera> {
        let ok = |v: f64| v.is_finite();
        let fine = self.width > 0
            && self.height > 0
            && self.fx > 0.0
            && self.fy > 0.0
            && ok(self.fx)
            && ok(self.fy)
            && ok(self.cx)
            && ok(self.cy)
            && self.distortion.iter().all(|d| d.is_finite());
        if !fine {
            return Err(BadCamera(format!(
                "{}x{} fx {} fy {} cx {} cy {} D {:?}",
                self.width, self.height, self.fx, self.fy, self.cx, self.cy, self.distortion
            )));
        }
        Ok(())
    }

    /// Applies the distortion model to normalised image coordinates
    /// `(x, y) = (X/Z, Y/Z)`: returns the distorted normalised coordinates.
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let [_, _, t1, t2, ..] = self.distortion;
        let r2 = x * x + y * y;
        let (radial, _) = self.radial(r2);
        (
            x * radial + 2.0 * t1 * x * y + t2 * (r2 + 2.0 * x * x),
            y * radial + t1 * (r2 + 2.0 * y * y) + 2.0 * t2 * x * y,
        )
    }

    /// Inverts [`CameraInfo::distort`] by Newton's method (analytic 2x2
    /// Jacobian, at most 20 steps, stops below 1e-12): distorted normalised
    /// coordinates to undistorted ones.
    pub fn undistort(&self, xd: f64, yd: f64) -> (f64, f64) {
        if !self.is_distorted() {
            return (xd, yd);
        }
        let [_, _, t1, t2, ..] = self.distortion;
        let (mut x, mut y) = (xd, yd);
        for _ in 0..20 {
            let (fx, fy) = self.distort(x, y);
            let (ex, ey) = (fx - xd, fy - yd);
            if ex.abs() < 1e-12 && ey.abs() < 1e-12 {
                break;
            }
            let r2 = x * x + y * y;
            let (radial, dradial) = self.radial(r2); // and d radial / d r2
            let j11 = radial + 2.0 * x * x * dradial + 2.0 * t1 * y + 6.0 * t2 * x;
            let j12 = 2.0 * x * y * dradial + 2.0 * t1 * x + 2.0 * t2 * y;
            let j21 = 2.0 * x * y * dradial + 2.0 * t1 * x + 2.0 * t2 * y;
            let j22 = radial + 2.0 * y * y * dradial + 6.0 * t1 * y + 2.0 * t2 * x;
            let det = j11 * j22 - j12 * j21;
            if det.abs() < 1e-15 || !det.is_finite() {
                break;
            }
            x -= (j22 * ex - j12 * ey) / det;
            y -= (-j21 * ex + j11 * ey) / det;
        }
        (x, y)
    }

    /// Projects a point in the camera optical frame to pixel coordinates
    /// (with distortion); `None` behind the camera.
    pub fn project(&self, point_in_camera: &Vector3<f64>) -> Option<(f64, f64)> {
        if point_in_camera.z <= 0.0 {
            return None;
        }
        let (xd, yd) = self.distort(
            point_in_camera.x / point_in_camera.z,
            point_in_camera.y / point_in_camera.z,
        );
        Some((self.fx * xd + self.cx, self.fy * yd + self.cy))
    }

    /// The point at depth `z` (metres along the optical axis) seen at pixel
    /// `(u, v)` (pixel centres at integer coordinates, as in ROS).
    pub fn back_project(&self, u: f64, v: f64, z: f64) -> Vector3<f64> {
        let (x, y) = self.undistort((u - self.cx) / self.fx, (v - self.cy) / self.fy);
        Vector3::new(x * z, y * z, z)
    }
}
