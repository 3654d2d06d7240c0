//! Depth images to clouds: the image variants, pixel boxes and crops,
//! back-projection through the pinhole model (plain or pooled over
//! blocks), with the colour of each point where an image is given.

use super::*;

pub use crate::camera::{DepthBuffer, DepthImage};

/// An axis-aligned box in pixel coordinates (e.g. a detector's box):
/// columns `u_min..=u_max`, rows `v_min..=v_max`, before the margin.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PixelBox {
    /// First column.
    pub u_min: f64,
    /// First row.
    pub v_min: f64,
    /// Last column.
    pub u_max: f64,
    /// Last row.
    pub v_max: f64,
}

/// Which pixels become points.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Crop {
    /// Keep only pixels in this box grown by `margin` (`None`: whole image).
    pub pixel_box: Option<PixelBox>,
    /// Margin added on every side of the box, as a fraction of the box's
    /// width (left/right) and height (top/bottom); 0.1 = 10 %.
    pub margin: f64,
    /// Nearest depth kept, metres.
    pub depth_min: f64,
    /// Farthest depth kept, metres.
    pub depth_max: f64,
}

impl Default for Crop {
    fn default() -> Self {
        Crop {
            pixel_box: None,
            margin: 0.0,
            depth_min: 0.1,
            depth_max: 10.0,
        }
    }
}

/// Back-projects the pixels of a depth image inside `crop` into a cloud in
/// the camera optical frame. The depth value is the z coordinate (the ROS
/// convention for registered depth). `rgb`, when given, is 8-bit RGB
/// interleaved (`width * height * 3` bytes) registered to the depth image.
/// Points come in row-major pixel order. An empty result is an error
/// ([`CloudError::EmptyCrop`]).
pub fn depth_to_cloud(
    depth: DepthImage<'_>,
    rgb: Option<&[u8]>,
    camera: &CameraInfo,
    crop: &Crop,
) -> Result<PointCloud, CloudError> {
    let (u0, u1, v0, v1) = checked_range(depth, rgb, camera, crop)?;
    let w = camera.width as usize;
    let mut points = Vec::new();
    let mut colors = rgb.map(|_| Vec::new());
    // Undistorted normalised coordinates per column / row are not
    // separable under distortion: compute per pixel.
    for v in v0..=v1 {
        for u in u0..=u1 {
            let i = v * w + u;
            let Some(z) = depth.metres(i) else { continue };
            if z < crop.depth_min || z > crop.depth_max {
                continue;
            }
            points.push(to_f32(&camera.back_project(u as f64, v as f64, z)));
            if let (Some(cs), Some(img)) = (colors.as_mut(), rgb) {
                cs.push(rgb_at(img, i));
            }
        }
    }
    finish(points, colors, crop)
}

/// [`depth_to_cloud`] pooled over blocks of `block x block` pixels (laid
/// from the crop's top-left corner): each block gives one point, the mean
/// of its pixels' back-projections whose depth lies within `spread_m` of
/// the block's median depth (the others are another surface: the object's
/// silhouette over what is behind it), with their mean colour, when at
/// least half of the block's pixels are kept. Points come in row-major
/// block order.
///
/// Unlike a voxel grid, which bins in space, this averages along the
/// camera's rays: stereo depth noise is along the ray and, at range,
/// larger than any useful voxel (26 mm at 2.5 m for a D435), so a voxel
/// grid splits one pixel column's noise over several cells and averages
/// little of it away, where a block of `k x k` pixels divides it by `k`.
pub fn depth_to_cloud_pooled(
    depth: DepthImage<'_>,
    rgb: Option<&[u8]>,
    camera: &CameraInfo,
    crop: &Crop,
    block: usize,
    spread_m: f64,
) -> Result<PointCloud, CloudError> {
    if block == 0 || spread_m.is_nan() || spread_m < 0.0 {
        return Err(CloudError::BadParameter(format!(
            "pooling block {block} px, spread {spread_m} m"
        )));
    }
    let (u0, u1, v0, v1) = checked_range(depth, rgb, camera, crop)?;
    let w = camera.width as usize;
    let mut points = Vec::new();
    let mut colors = rgb.map(|_| Vec::new());
    let mut zs: Vec<(f64, usize)> = Vec::with_capacity(block * block);
    let need = (block * block).div_ceil(2);
    for bv in (v0..=v1).step_by(block) {
        for bu in (u0..=u1).step_by(block) {
            zs.clear();
            for v in bv..(bv + block).min(v1 + 1) {
                for u in bu..(bu + block).min(u1 + 1) {
                    let i = v * w + u;
                    if let Some(z) = depth.metres(i) {
                        if z >= crop.depth_min && z <= crop.depth_max {
                            zs.push((z, i));
                        }
                    }
                }
            }
            if zs.len() < need {
                continue;
            }
            let mid = zs.len() / 2;
            let (_, &mut (zm, _), _) = zs.select_nth_unstable_by(mid, |a, b| a.0.total_cmp(&b.0));
            let (mut p, mut c, mut n) = (Vector3::zeros(), [0f32; 3], 0usize);
            for &(z, i) in zs.iter().filter(|(z, _)| (z - zm).abs() <= spread_m) {
                p += camera.back_project((i % w) as f64, (i / w) as f64, z);
                if let Some(img) = rgb {
                    let q = rgb_at(img, i);
                    (0..3).for_each(|k| c[k] += q[k]);
                }
                n += 1;
            }
            if n < need {
                continue;
            }
            points.push(to_f32(&(p / n as f64)));
            if let Some(cs) = colors.as_mut() {
                cs.push(c.map(|x| x / n as f32));
            }
        }
    }
    finish(points, colors, crop)
}

pub(super) fn rgb_at(img: &[u8], i: usize) -> [f32; 3] {
    [
        img[3 * i] as f32 / 255.0,
        img[3 * i + 1] as f32 / 255.0,
        img[3 * i + 2] as f32 / 255.0,
    ]
}

pub(super) fn finish(
    points: Vec<[f32; 3]>,
    colors: Option<Vec<[f32; 3]>>,
    crop: &Crop,
) -> Result<PointCloud, CloudError> {
    if points.is_empty() {
        return Err(CloudError::EmptyCrop {
            min_m: crop.depth_min,
            max_m: crop.depth_max,
        });
    }
    Ok(PointCloud {
        points,
        normals: None,
        colors,
    })
}

/// Checks the images and the crop; the crop's pixel range (inclusive,
/// clamped to the image; empty when `u0 > u1` or `v0 > v1`).
pub(super) fn checked_range(
    depth: DepthImage<'_>,
    rgb: Option<&[u8]>,
    camera: &CameraInfo,
    crop: &Crop,
) -> Result<(usize, usize, usize, usize), CloudError> {
    camera.check()?;
    let (w, h) = (camera.width, camera.height);
    let npx = w as usize * h as usize;
    if depth.len() != npx {
        return Err(CloudError::ImageSize {
            what: "depth image",
            got: depth.len(),
            expected: npx,
            width: w,
            height: h,
        });
    }
    if let Some(c) = rgb {
        if c.len() != 3 * npx {
            return Err(CloudError::ImageSize {
                what: "rgb image",
                got: c.len(),
                expected: 3 * npx,
                width: w,
                height: h,
            });
        }
    }
    if !(crop.depth_min.is_finite() && crop.depth_max >= crop.depth_min && crop.margin >= 0.0) {
        return Err(CloudError::BadParameter(format!(
            "crop depth range {}..{} m, margin {}",
            crop.depth_min, crop.depth_max, crop.margin
        )));
    }
    let (u0, u1, v0, v1) = match crop.pixel_box {
        None => (0i64, w as i64 - 1, 0i64, h as i64 - 1),
        Some(b) => {
            let mu = crop.margin * (b.u_max - b.u_min);
            let mv = crop.margin * (b.v_max - b.v_min);
            (
                ((b.u_min - mu).floor() as i64).max(0),
                ((b.u_max + mu).ceil() as i64).min(w as i64 - 1),
                ((b.v_min - mv).floor() as i64).max(0),
                ((b.v_max + mv).ceil() as i64).min(h as i64 - 1),
            )
        }
    };
    if u0 > u1 || v0 > v1 {
        // An empty range (the box is off the image): no pixel.
        return Ok((1, 0, 1, 0));
    }
    Ok((u0 as usize, u1 as usize, v0 as usize, v1 as usize))
}
