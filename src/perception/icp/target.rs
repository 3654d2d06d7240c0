//! A prepared registration target: the cloud with its nearest-neighbour
//! cell index, and optionally a closest-point grid for repeated
//! registrations against one model. Owns the search structures' set-up,
//! not the search loop.

use super::*;

/// A target cloud prepared for registration: points with normals (and
/// colours) plus the exact nearest-neighbour index over them
/// ([`CellIndex`]). Build once, register many times.
#[derive(Debug)]
pub struct IcpTarget {
    pub(super) cloud: PointCloud,
    pub(super) cells: CellIndex,
    pub(super) grid: Option<ClosestPointGrid>,
}

impl IcpTarget {
    /// Prepares a target; it must have normals. Its points are reordered
    /// along a Morton curve (memory locality for the searches).
    pub fn new(cloud: PointCloud) -> Result<Self, IcpError> {
        cloud.validate()?;
        if cloud.is_empty() {
            return Err(IcpError::EmptyTarget);
        }
        if cloud.normals.is_none() {
            return Err(IcpError::TargetWithoutNormals);
        }
        check_finite(&cloud, "target")?;
        let cloud = permuted(&cloud, &morton_order(&cloud.points));
        let cells = CellIndex::build(&cloud.points);
        Ok(IcpTarget {
            cloud,
            cells,
            grid: None,
        })
    }

    /// Prepares a target whose correspondences come from a
    /// [`ClosestPointGrid`] (voxel side `voxel`, band `band` metres, at most
    /// 16 M voxels) instead of the cell index: a slower preparation (tens of
    /// milliseconds for an object) and much faster iterations, for a target
    /// registered against many times (the object model in tracking).
    /// Registrations must use `max_distance <= band`.
    pub fn with_grid(cloud: PointCloud, voxel: f64, band: f64) -> Result<Self, IcpError> {
        if !(voxel > 0.0 && band > 0.0 && voxel.is_finite() && band.is_finite()) {
            return Err(IcpError::BadParameter(format!(
                "grid voxel {voxel} m and band {band} m must be positive"
            )));
        }
        let mut t = IcpTarget::new(cloud)?;
        t.grid = Some(ClosestPointGrid::build(
            &t.cloud.points,
            voxel,
            band,
            16 << 20,
        ));
        Ok(t)
    }

    /// The closest-point grid, when the target was prepared with one.
    pub fn grid(&self) -> Option<&ClosestPointGrid> {
        self.grid.as_ref()
    }

    /// The target cloud.
    pub fn cloud(&self) -> &PointCloud {
        &self.cloud
    }
}
