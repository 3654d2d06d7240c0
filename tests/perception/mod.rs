//! `perception`, by subject (one file each): closed forms and synthetic cases first (pixels
//! back-projected by hand, the distortion round trip, crops, voxels,
//! normals, PLY round trips, ICP on planes and boxes with known transforms,
//! each gate changing the result where it should), then registration on
//! clouds made from the real YCB meshes against their ground-truth poses,
//! the visibility of the model, the EKF's consistency, and the `icp` CLI.
//! Every expected value is a ground truth or a closed form, never a value
//! the code produced before.

use std::f64::consts::PI;

use aerograsp::mesh::{self, Units};
use aerograsp::perception::cloud::{
    depth_to_cloud, depth_to_cloud_pooled, estimate_normals, voxel_downsample, CameraInfo,
    CloudError, Crop, DepthImage, PixelBox, PointCloud,
};
use aerograsp::perception::cloud_io::{parse_ply, ply_bytes, read_ply, write_ply, PlyFormat};
#[allow(unused_imports)]
use aerograsp::perception::ekf::{
    invert_pose_covariance, EkfError, EkfParams, Matrix12, PoseEkf, TrackState, UpdateOutcome,
};
use aerograsp::perception::icp::{pose_error, register, Held, IcpError, IcpParams, IcpTarget};
use aerograsp::perception::model::{sample_surface, visible_indices, visible_part, SplitMix64};
#[allow(unused_imports)]
use nalgebra::{Isometry3, Matrix6, Point3, Translation3, UnitQuaternion, Vector3, Vector6};

use crate::util::{aerograsp, json, stderr, subdivided_cube, ycb_mesh};

// ---------------------------------------------------------------- helpers

fn pose(t: [f64; 3], axis: [f64; 3], deg: f64) -> Isometry3<f64> {
    let axis = nalgebra::Unit::new_normalize(Vector3::from(axis));
    Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_axis_angle(&axis, deg.to_radians()),
    )
}

fn f32v(v: Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

/// Points on a grid over the axis-aligned square face of a box, with the
/// face's outward normal and a colour.
fn face_grid(
    centre: [f64; 3],
    normal_axis: usize,
    sign: f64,
    half: [f64; 2],
    step: f64,
    color: [f32; 3],
    out: &mut PointCloud,
) {
    let (a, b) = match normal_axis {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    };
    let nu = (2.0 * half[0] / step).round() as i64;
    let nv = (2.0 * half[1] / step).round() as i64;
    for i in 0..=nu {
        for j in 0..=nv {
            let mut p = Vector3::from(centre);
            p[a] += -half[0] + i as f64 * step;
            p[b] += -half[1] + j as f64 * step;
            let mut n = Vector3::zeros();
            n[normal_axis] = sign;
            out.points.push(f32v(p));
            out.normals.get_or_insert_with(Vec::new).push(f32v(n));
            out.colors.get_or_insert_with(Vec::new).push(color);
        }
    }
}

/// The visible half of an axis-aligned box of half-sizes `h` seen from
/// (+x, +y, +z): its three positive faces, sampled every `step`.
fn box_three_faces(h: [f64; 3], step: f64, color: [f32; 3]) -> PointCloud {
    let mut c = PointCloud::default();
    face_grid([h[0], 0.0, 0.0], 0, 1.0, [h[1], h[2]], step, color, &mut c);
    face_grid([0.0, h[1], 0.0], 1, 1.0, [h[0], h[2]], step, color, &mut c);
    face_grid([0.0, 0.0, h[2]], 2, 1.0, [h[0], h[1]], step, color, &mut c);
    c
}

fn exact_params() -> IcpParams {
    IcpParams {
        max_distance: 0.05,
        min_distance: 0.05,
        distance_shrink: 1.0,
        translation_tolerance: 1e-7,
        rotation_tolerance: 1e-7,
        relative_change: 0.0,
        max_iterations: 100,
        // Near the box's edges the nearest target point can lie on the
        // adjacent face; the normal gate drops those pairs, so the planes
        // alone decide and the answer is exact.
        normal_cos: Some(0.9),
        ..IcpParams::default()
    }
}

mod cli;
mod clouds;
mod ekf;
mod icp;
mod nn_cells;
mod tracking;
mod visibility;
mod ycb;

#[allow(unused_imports)]
use {cli::*, clouds::*, ekf::*, icp::*, tracking::*, visibility::*, ycb::*};
