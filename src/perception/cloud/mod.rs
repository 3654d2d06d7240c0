//! Coloured point clouds: the [`PointCloud`] type, back-projection of a depth
//! image (16-bit millimetres or 32-bit float metres) plus RGB through a
//! pinhole camera with plumb-bob or rational-polynomial distortion
//! ([`CameraInfo`], as in ROS `sensor_msgs/CameraInfo`), cropping by a 2-D box with margin and a depth
//! range, pooling over pixel blocks (noise averaged along the rays),
//! voxel-grid downsampling, and normals by k-nearest-neighbour PCA.
//!
//! Owns: pure maths on in-memory images and clouds. Does not own: reading
//! files (see [`super::cloud_io`]), detection, registration.
//!
//! Clouds made from images are in the camera optical frame (z forward,
//! x right, y down). Points, normals and colours are stored as `f32` (the
//! precision of a depth sensor and of PLY files); arithmetic is in `f64`.
//! Colours are RGB in `[0, 1]`.

use std::collections::HashMap;
use std::num::NonZero;

use kiddo::immutable::float::kdtree::ImmutableKdTree;
use kiddo::SquaredEuclidean;
use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};
use rayon::prelude::*;

mod depth;
pub use depth::*;

pub use crate::camera::CameraInfo;

/// The k-d tree used for every neighbour search in `perception` (kiddo,
/// `f32` coordinates, `u32` point indices, 32 points per leaf).
pub type Tree = ImmutableKdTree<f32, u32, 3, 32>;

/// A point cloud with optional per-point normals and colours. When present,
/// `normals` and `colors` have the same length as `points`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    /// Positions, metres, in the cloud's frame.
    pub points: Vec<[f32; 3]>,
    /// Unit normals (same frame), if known.
    pub normals: Option<Vec<[f32; 3]>>,
    /// RGB colours in `[0, 1]`, if known.
    pub colors: Option<Vec<[f32; 3]>>,
}

/// Why a cloud could not be made or processed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CloudError {
    /// An image buffer does not have `width * height` (times channels) elements.
    #[error("{what} has {got} elements, expected {expected} for a {width}x{height} image")]
    ImageSize {
        /// Which buffer.
        what: &'static str,
        /// Elements given.
        got: usize,
        /// Elements expected.
        expected: usize,
        /// Image width, pixels.
        width: u32,
        /// Image height, pixels.
        height: u32,
    },
    /// The camera intrinsics are not usable (non-positive or non-finite focal length...).
    #[error("bad camera intrinsics: {0}")]
    BadCamera(String),
    /// Nothing is left after cropping (box, depth range, invalid depth).
    #[error(
        "empty crop: no valid depth pixel inside the box and the depth range {min_m}..{max_m} m"
    )]
    EmptyCrop {
        /// Lower depth bound, metres.
        min_m: f64,
        /// Upper depth bound, metres.
        max_m: f64,
    },
    /// A cloud has no points where some are needed.
    #[error("empty point cloud")]
    EmptyCloud,
    /// The per-point arrays of a cloud do not have the same length.
    #[error("{what} has {got} entries for {points} points")]
    Inconsistent {
        /// Which array.
        what: &'static str,
        /// Its length.
        got: usize,
        /// Number of points.
        points: usize,
    },
    /// A parameter is out of its range.
    #[error("bad parameter: {0}")]
    BadParameter(String),
}

impl PointCloud {
    /// A cloud of bare points.
    pub fn from_points(points: Vec<[f32; 3]>) -> Self {
        PointCloud {
            points,
            normals: None,
            colors: None,
        }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when the cloud has no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Checks that normals and colours, when present, match the points in length.
    pub fn validate(&self) -> Result<(), CloudError> {
        let n = self.points.len();
        for (what, len) in [
            ("normals", self.normals.as_ref().map(Vec::len)),
            ("colors", self.colors.as_ref().map(Vec::len)),
        ] {
            if let Some(got) = len {
                if got != n {
                    return Err(CloudError::Inconsistent {
                        what,
                        got,
                        points: n,
                    });
                }
            }
        }
        Ok(())
    }

    /// Drops every point whose position (or normal, or colour) is not finite;
    /// returns how many were dropped. Order is preserved.
    pub fn drop_non_finite(&mut self) -> usize {
        let n = self.points.len();
        let finite3 = |v: &[f32; 3]| v.iter().all(|c| c.is_finite());
        let keep: Vec<bool> = (0..n)
            .map(|i| {
                finite3(&self.points[i])
                    && self.normals.as_ref().is_none_or(|v| finite3(&v[i]))
                    && self.colors.as_ref().is_none_or(|v| finite3(&v[i]))
            })
            .collect();
        let dropped = keep.iter().filter(|k| !**k).count();
        if dropped > 0 {
            self.retain_mask(&keep);
        }
        dropped
    }

    /// Keeps the points whose `keep` entry is true (same length as points).
    pub fn retain_mask(&mut self, keep: &[bool]) {
        fn filt(v: &mut Vec<[f32; 3]>, keep: &[bool]) {
            let mut i = 0;
            v.retain(|_| {
                let k = keep.get(i).copied().unwrap_or(false);
                i += 1;
                k
            });
        }
        filt(&mut self.points, keep);
        if let Some(v) = self.normals.as_mut() {
            filt(v, keep);
        }
        if let Some(v) = self.colors.as_mut() {
            filt(v, keep);
        }
    }

    /// The cloud with every point (and normal) mapped by `b_from_a`.
    pub fn transformed(&self, b_from_a: &nalgebra::Isometry3<f64>) -> PointCloud {
        let points = self
            .points
            .iter()
            .map(|p| to_f32(&(b_from_a * Point3::from(to_f64(p))).coords))
            .collect();
        let normals = self.normals.as_ref().map(|ns| {
            ns.iter()
                .map(|n| to_f32(&(b_from_a.rotation * to_f64(n))))
                .collect()
        });
        PointCloud {
            points,
            normals,
            colors: self.colors.clone(),
        }
    }

    /// Builds the k-d tree over the points.
    pub fn tree(&self) -> Tree {
        Tree::new_from_slice(&self.points)
    }
}

/// The per-axis least and greatest coordinates of `points`
/// (`[inf; 3]` and `[-inf; 3]` for none).
pub fn bounds(points: &[[f32; 3]]) -> ([f32; 3], [f32; 3]) {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in points {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// `[f32; 3]` to an `f64` vector.
#[inline]
pub fn to_f64(p: &[f32; 3]) -> Vector3<f64> {
    Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64)
}

/// An `f64` vector to `[f32; 3]`.
#[inline]
pub fn to_f32(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

impl From<crate::camera::BadCamera> for CloudError {
    fn from(e: crate::camera::BadCamera) -> Self {
        CloudError::BadCamera(e.0)
    }
}

/// Voxel-grid downsampling: points are binned into cubes of side `voxel`
/// (metres, a hash grid keyed by the integer cell), and each occupied cell
/// becomes one point at the centroid of its points, with the mean colour and
/// the re-normalised mean normal. Cells come out in order of first occupancy,
/// so the result is deterministic.
pub fn voxel_downsample(cloud: &PointCloud, voxel: f64) -> Result<PointCloud, CloudError> {
    cloud.validate()?;
    if !(voxel > 0.0 && voxel.is_finite()) {
        return Err(CloudError::BadParameter(format!("voxel size {voxel} m")));
    }
    #[derive(Default, Clone, Copy)]
    struct Acc {
        p: [f64; 3],
        n: [f64; 3],
        c: [f64; 3],
        count: u32,
    }
    let mut cells: HashMap<[i64; 3], usize> = HashMap::with_capacity(cloud.len() / 4 + 1);
    let mut accs: Vec<Acc> = Vec::new();
    for (i, p) in cloud.points.iter().enumerate() {
        let key = [0, 1, 2].map(|k| (p[k] as f64 / voxel).floor() as i64);
        let slot = *cells.entry(key).or_insert_with(|| {
            accs.push(Acc::default());
            accs.len() - 1
        });
        let a = &mut accs[slot];
        a.count += 1;
        for k in 0..3 {
            a.p[k] += p[k] as f64;
            if let Some(ns) = &cloud.normals {
                a.n[k] += ns[i][k] as f64;
            }
            if let Some(cs) = &cloud.colors {
                a.c[k] += cs[i][k] as f64;
            }
        }
    }
    let mean = |v: [f64; 3], n: u32| v.map(|x| (x / n as f64) as f32);
    Ok(PointCloud {
        points: accs.iter().map(|a| mean(a.p, a.count)).collect(),
        normals: cloud.normals.as_ref().map(|_| {
            accs.iter()
                .map(|a| {
                    let v = Vector3::from(a.n);
                    to_f32(&v.try_normalize(1e-12).unwrap_or(Vector3::z()))
                })
                .collect()
        }),
        colors: cloud
            .colors
            .as_ref()
            .map(|_| accs.iter().map(|a| mean(a.c, a.count)).collect()),
    })
}

/// Estimates a unit normal at every point: the eigenvector of the smallest
/// eigenvalue of the covariance of its `k` nearest neighbours (itself
/// included), flipped to point toward `viewpoint` (the camera centre, the
/// origin for clouds in the camera frame). Runs in parallel (rayon).
/// Points with fewer than 3 neighbours get the direction toward the viewpoint.
pub fn estimate_normals(
    cloud: &mut PointCloud,
    k: usize,
    viewpoint: &Point3<f64>,
) -> Result<(), CloudError> {
    if cloud.is_empty() {
        return Err(CloudError::EmptyCloud);
    }
    let tree = cloud.tree();
    let normals = normals_with_tree(&cloud.points, &tree, k, |_, p| viewpoint - p);
    cloud.normals = Some(normals);
    Ok(())
}

/// Like [`estimate_normals`] but orients each normal by `outward(i, p)`
/// (the normal is flipped to have a positive dot product with it), with a
/// prebuilt tree over `points`.
pub fn normals_with_tree(
    points: &[[f32; 3]],
    tree: &Tree,
    k: usize,
    outward: impl Fn(usize, &Point3<f64>) -> Vector3<f64> + Sync,
) -> Vec<[f32; 3]> {
    let k = NonZero::new(k.max(3).min(points.len().max(1))).unwrap_or(NonZero::<usize>::MIN);
    points
        .par_iter()
        .enumerate()
        .with_min_len(256)
        .map(|(i, p)| {
            let here = Point3::from(to_f64(p));
            let out = outward(i, &here);
            let nn = tree.nearest_n::<SquaredEuclidean>(p, k);
            let n = pca_normal(nn.iter().map(|m| to_f64(&points[m.item as usize])))
                .unwrap_or_else(|| out.try_normalize(1e-12).unwrap_or(Vector3::z()));
            let n = if n.dot(&out) < 0.0 { -n } else { n };
            to_f32(&n)
        })
        .collect()
}

/// The unit eigenvector of the smallest eigenvalue of the covariance of
/// `pts` (the least-squares plane normal); `None` for fewer than 3 points.
pub fn pca_normal(pts: impl Iterator<Item = Vector3<f64>> + Clone) -> Option<Vector3<f64>> {
    let mut n = 0usize;
    let mut sum = Vector3::zeros();
    for p in pts.clone() {
        sum += p;
        n += 1;
    }
    if n < 3 {
        return None;
    }
    let mean = sum / n as f64;
    let mut c = Matrix3::zeros();
    for p in pts {
        let d = p - mean;
        c += d * d.transpose();
    }
    let e = SymmetricEigen::new(c);
    let imin = e.eigenvalues.imin();
    let v: Vector3<f64> = e.eigenvectors.column(imin).into_owned();
    v.try_normalize(1e-12)
}
