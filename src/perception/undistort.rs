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

use rayon::prelude::*;

use super::cloud::CameraInfo;

/// No source pixel (the ray falls outside the distorted image).
const NONE: u32 = u32::MAX;

/// A bilinear tap: the top-left source pixel and four weights in 1/65536.
type Tap = (u32, [u32; 4]);

/// The remap of one distorted camera onto its pinhole twin.
#[derive(Debug, Clone)]
pub struct Undistorter {
    pinhole: CameraInfo,
    /// Per pinhole pixel (row-major): the distorted image's nearest pixel
    /// (row-major index) seeing the same ray, [`NONE`] outside it.
    nearest: Vec<u32>,
    /// Per pinhole pixel: the top-left pixel of its bilinear 2x2 in the
    /// distorted image ([`NONE`] outside) and the four weights (top-left,
    /// top-right, bottom-left, bottom-right) in 1/65536, summing to 65536.
    bilinear: Vec<Tap>,
}

impl Undistorter {
    /// The remap of `camera`, or `None` when it has no distortion.
    pub fn new(camera: &CameraInfo) -> Option<Undistorter> {
        if !camera.is_distorted() {
            return None;
        }
        let mut pinhole = *camera;
        pinhole.distortion = [0.0; 8];
        let (w, h) = (camera.width as usize, camera.height as usize);
        let rows: Vec<(Vec<u32>, Vec<Tap>)> = (0..h)
            .into_par_iter()
            .map(|v| {
                let mut nearest = Vec::with_capacity(w);
                let mut bilinear = Vec::with_capacity(w);
                for u in 0..w {
                    let x = (u as f64 - camera.cx) / camera.fx;
                    let y = (v as f64 - camera.cy) / camera.fy;
                    let (xd, yd) = camera.distort(x, y);
                    let (su, sv) = (camera.fx * xd + camera.cx, camera.fy * yd + camera.cy);
                    let inside = su.is_finite()
                        && sv.is_finite()
                        && su >= -0.5
                        && sv >= -0.5
                        && su < w as f64 - 0.5
                        && sv < h as f64 - 0.5;
                    if !inside {
                        nearest.push(NONE);
                        bilinear.push((NONE, [0; 4]));
                        continue;
                    }
                    let (nu, nv) = (su.round() as usize, sv.round() as usize);
                    nearest.push((nv * w + nu) as u32);
                    // The 2x2 clamped to the image (an edge pixel repeats).
                    let (bu, bv) = (su.clamp(0.0, (w - 1) as f64), sv.clamp(0.0, (h - 1) as f64));
                    let (u0, v0) = (
                        (bu.floor() as usize).min(w.saturating_sub(2)),
                        (bv.floor() as usize).min(h.saturating_sub(2)),
                    );
                    let (fu, fv) = (bu - u0 as f64, bv - v0 as f64);
                    let q = |a: f64| (a * 65536.0).round() as u32;
                    let (w00, w01, w10) = (
                        q((1.0 - fu) * (1.0 - fv)),
                        q(fu * (1.0 - fv)),
                        q((1.0 - fu) * fv),
                    );
                    let w11 = 65536u32.saturating_sub(w00 + w01 + w10);
                    bilinear.push(((v0 * w + u0) as u32, [w00, w01, w10, w11]));
                }
                (nearest, bilinear)
            })
            .collect();
        let (mut nearest, mut bilinear) = (Vec::with_capacity(w * h), Vec::with_capacity(w * h));
        for (n, b) in rows {
            nearest.extend(n);
            bilinear.extend(b);
        }
        Some(Undistorter {
            pinhole,
            nearest,
            bilinear,
        })
    }

    /// The pinhole camera the remapped images are taken with (the same
    /// `K`, no distortion).
    pub fn camera(&self) -> CameraInfo {
        self.pinhole
    }

    /// Remap a depth image (any pixel type; `none` where the ray falls
    /// outside the distorted image), nearest pixel; `None` when `src` is not
    /// the camera's size.
    pub fn depth<T: Copy + Send + Sync>(&self, src: &[T], none: T) -> Option<Vec<T>> {
        if src.len() != self.nearest.len() {
            return None;
        }
        Some(
            self.nearest
                .par_iter()
                .with_min_len(4096)
                .map(|&k| if k == NONE { none } else { src[k as usize] })
                .collect(),
        )
    }

    /// Remap an interleaved 8-bit RGB image, bilinear (black outside);
    /// `None` when `src` is not the camera's size.
    pub fn rgb(&self, src: &[u8]) -> Option<Vec<u8>> {
        let w = self.pinhole.width as usize;
        if src.len() != self.bilinear.len() * 3 || w < 2 || self.pinhole.height < 2 {
            return None;
        }
        let mut out = vec![0u8; src.len()];
        out.par_chunks_mut(3 * w)
            .zip(self.bilinear.par_chunks(w))
            .for_each(|(row, map)| {
                for (px, &(k, wt)) in row.chunks_exact_mut(3).zip(map) {
                    if k == NONE {
                        continue;
                    }
                    let i = k as usize * 3;
                    let j = i + 3 * w;
                    for c in 0..3 {
                        let v = wt[0] * src[i + c] as u32
                            + wt[1] * src[i + 3 + c] as u32
                            + wt[2] * src[j + c] as u32
                            + wt[3] * src[j + 3 + c] as u32;
                        px[c] = ((v + 32768) >> 16) as u8;
                    }
                }
            });
        Some(out)
    }
}
