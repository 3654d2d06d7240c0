//! Undistorting a camera's images before anything looks at them: a remap
//! table from the pixels of an ideal pinhole camera with the same `K` to
//! where the distorted camera saw the same ray ([`Undistorter`]), built
//! once per camera, then applied to every depth image (nearest pixel: a
//! depth is never blended across an edge, and the depth along the axis of
//! a point does not change with the ray it is seen on) and colour image
//! (bilinear).
//!
//! Owns the remap. Does not own the distortion model (that is
//! [`CameraInfo::distort`]), reading images, or choosing when to undistort
//! (`pose-replay` does it for any camera with coefficients, so the cloud,
//! the rendered refinement and the detector all see one pinhole camera).

use super::cloud::CameraInfo;

/// The remap of one distorted camera onto its pinhole twin.
#[derive(Debug, Clone)]
pub struct Undistorter {
    pinhole: CameraInfo,
    /// Per pinhole pixel (row-major): the distorted image's pixel
    /// coordinates of the same ray, `None` outside that image.
    map: Vec<Option<(f32, f32)>>,
}

impl Undistorter {
    /// The remap of `camera`, or `None` when it has no distortion.
    pub fn new(camera: &CameraInfo) -> Option<Undistorter> {
        if !camera.is_distorted() {
            return None;
        }
        let mut pinhole = *camera;
        pinhole.distortion = [0.0; 8];
        let (w, h) = (camera.width as f64, camera.height as f64);
        let mut map = Vec::with_capacity(camera.width as usize * camera.height as usize);
        for v in 0..camera.height {
            for u in 0..camera.width {
                let x = (u as f64 - camera.cx) / camera.fx;
                let y = (v as f64 - camera.cy) / camera.fy;
                let (xd, yd) = camera.distort(x, y);
                let (su, sv) = (camera.fx * xd + camera.cx, camera.fy * yd + camera.cy);
                let inside = su.is_finite()
                    && sv.is_finite()
                    && su >= -0.5
                    && sv >= -0.5
                    && su < w - 0.5
                    && sv < h - 0.5;
                map.push(inside.then_some((su as f32, sv as f32)));
            }
        }
        Some(Undistorter { pinhole, map })
    }

    /// The pinhole camera the remapped images are taken with (the same
    /// `K`, no distortion).
    pub fn camera(&self) -> CameraInfo {
        self.pinhole
    }

    /// Remap a depth image (any pixel type; `none` where the ray falls
    /// outside the distorted image), nearest pixel; `None` when `src` is not
    /// the camera's size.
    pub fn depth<T: Copy>(&self, src: &[T], none: T) -> Option<Vec<T>> {
        let w = self.pinhole.width as usize;
        if src.len() != self.map.len() {
            return None;
        }
        let out = self
            .map
            .iter()
            .map(|m| match m {
                Some((u, v)) => src[v.round() as usize * w + u.round() as usize],
                None => none,
            })
            .collect();
        Some(out)
    }

    /// Remap an interleaved 8-bit RGB image, bilinear (black outside);
    /// `None` when `src` is not the camera's size.
    pub fn rgb(&self, src: &[u8]) -> Option<Vec<u8>> {
        let (w, h) = (self.pinhole.width as usize, self.pinhole.height as usize);
        if src.len() != self.map.len() * 3 {
            return None;
        }
        let mut out = vec![0u8; src.len()];
        for (i, m) in self.map.iter().enumerate() {
            let Some((u, v)) = m else { continue };
            let (u, v) = (u.max(0.0), v.max(0.0));
            let (u0, v0) = (u.floor() as usize, v.floor() as usize);
            let (u1, v1) = ((u0 + 1).min(w - 1), (v0 + 1).min(h - 1));
            let (fu, fv) = (u - u0 as f32, v - v0 as f32);
            for c in 0..3 {
                let p = |uu: usize, vv: usize| src[(vv * w + uu) * 3 + c] as f32;
                let top = p(u0, v0) * (1.0 - fu) + p(u1, v0) * fu;
                let bottom = p(u0, v1) * (1.0 - fu) + p(u1, v1) * fu;
                out[i * 3 + c] = (top * (1.0 - fv) + bottom * fv).round() as u8;
            }
        }
        Some(out)
    }
}
