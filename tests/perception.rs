//! `perception`: closed forms and synthetic cases first (pixels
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
use aerograsp::perception::icp::{pose_error, register, Held, IcpError, IcpParams, IcpTarget};
use aerograsp::perception::model::{sample_surface, visible_indices, visible_part, SplitMix64};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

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

// ---------------------------------------------------------------- clouds

#[test]
fn back_projection_matches_hand_computed_pixels() {
    // 4 x 3 image, fx 500, fy 400, cx 1.5, cy 1: pixel (u, v) at depth z is
    // ((u - 1.5) z / 500, (v - 1) z / 400, z).
    let cam = CameraInfo::pinhole(4, 3, 500.0, 400.0, 1.5, 1.0);
    let mut depth = vec![0u16; 12];
    depth[4 + 3] = 1000; // (u 3, v 1): (1.5 / 500, 0, 1) = (0.003, 0, 1)
    depth[8] = 2000; // (u 0, v 2): (-1.5 * 2 / 500, 1 * 2 / 400, 2) = (-0.006, 0.005, 2)
    let rgb: Vec<u8> = (0..36).map(|i| i as u8 * 7).collect();
    let c = depth_to_cloud(
        DepthImage::Millimetres(&depth),
        Some(&rgb),
        &cam,
        &Crop::default(),
    )
    .unwrap();
    assert_eq!(c.len(), 2);
    let close = |a: [f32; 3], b: [f64; 3]| (0..3).all(|k| (a[k] as f64 - b[k]).abs() < 1e-6);
    // Row-major order: (3, 1) comes before (0, 2).
    assert!(close(c.points[0], [0.003, 0.0, 1.0]), "{:?}", c.points[0]);
    assert!(
        close(c.points[1], [-0.006, 0.005, 2.0]),
        "{:?}",
        c.points[1]
    );
    let cols = c.colors.unwrap();
    let px = 7usize; // (3, 1)
    assert_eq!(
        cols[0],
        [0, 1, 2].map(|k| (3 * px + k) as f32 * 7.0 / 255.0)
    );
    // Float metres give the same points; NaN and 0 are no reading.
    let mut dm = vec![f32::NAN; 12];
    dm[7] = 1.0;
    dm[8] = 2.0;
    dm[0] = 0.0;
    let c2 = depth_to_cloud(DepthImage::Metres(&dm), None, &cam, &Crop::default()).unwrap();
    assert_eq!(c2.points, c.points);
    assert!(c2.colors.is_none());
}

#[test]
fn distortion_round_trip_and_projection() {
    let mut cam = CameraInfo::pinhole(640, 480, 615.0, 615.0, 320.0, 240.0);
    cam.distortion = [-0.28, 0.09, 0.0012, -0.0008, -0.01, 0.0, 0.0, 0.0];
    // A known value of the plumb-bob model: x = 0.2, y = -0.1, r2 = 0.05.
    let (xd, yd) = cam.distort(0.2, -0.1);
    let r2: f64 = 0.05;
    let radial = 1.0 - 0.28 * r2 + 0.09 * r2 * r2 - 0.01 * r2 * r2 * r2;
    let ex = 0.2 * radial + 2.0 * 0.0012 * 0.2 * -0.1 + -0.0008 * (r2 + 2.0 * 0.04);
    let ey = -0.1 * radial + 0.0012 * (r2 + 2.0 * 0.01) + 2.0 * -0.0008 * 0.2 * -0.1;
    assert!((xd - ex).abs() < 1e-15 && (yd - ey).abs() < 1e-15);
    let mut worst: f64 = 0.0;
    for i in -10..=10 {
        for j in -10..=10 {
            let (x, y) = (i as f64 * 0.05, j as f64 * 0.04);
            let (a, b) = cam.distort(x, y);
            let (u, v) = cam.undistort(a, b);
            worst = worst.max((u - x).abs().max((v - y).abs()));
        }
    }
    assert!(worst < 1e-10, "undistort(distort(x)) off by {worst}");
    // back_project then project returns the pixel.
    for (u, v) in [(0.0, 0.0), (639.0, 479.0), (100.5, 300.25), (320.0, 240.0)] {
        let p = cam.back_project(u, v, 1.7);
        assert!((p.z - 1.7).abs() < 1e-12);
        let (pu, pv) = cam.project(&p).unwrap();
        assert!(
            (pu - u).abs() < 1e-6 && (pv - v).abs() < 1e-6,
            "{u},{v} -> {pu},{pv}"
        );
    }
}

#[test]
fn crop_by_box_with_margin_and_depth_range() {
    let cam = CameraInfo::pinhole(20, 10, 100.0, 100.0, 10.0, 5.0);
    // Depth = 1 m + 0.1 m * column.
    let depth: Vec<f32> = (0..200).map(|i| 1.0 + 0.1 * (i % 20) as f32).collect();
    let crop = Crop {
        pixel_box: Some(PixelBox {
            u_min: 5.0,
            v_min: 2.0,
            u_max: 9.0,
            v_max: 6.0,
        }),
        margin: 0.25, // 1 px each side: columns 4..=10, rows 1..=7
        depth_min: 0.0,
        depth_max: 100.0,
    };
    let c = depth_to_cloud(DepthImage::Metres(&depth), None, &cam, &crop).unwrap();
    assert_eq!(c.len(), 7 * 7);
    // Depth range keeps columns whose depth is in [1.55, 1.85]: 6, 7, 8.
    let crop2 = Crop {
        depth_min: 1.55,
        depth_max: 1.85,
        ..crop
    };
    let c2 = depth_to_cloud(DepthImage::Metres(&depth), None, &cam, &crop2).unwrap();
    assert_eq!(c2.len(), 3 * 7);
    // An empty crop is an error, not an empty cloud.
    let crop3 = Crop {
        depth_min: 50.0,
        ..crop
    };
    let e = depth_to_cloud(DepthImage::Metres(&depth), None, &cam, &crop3).unwrap_err();
    assert!(matches!(e, CloudError::EmptyCrop { .. }), "{e}");
    assert!(e.to_string().contains("empty crop"));
    // A wrong-size buffer is an error.
    let e = depth_to_cloud(DepthImage::Metres(&depth[..10]), None, &cam, &crop).unwrap_err();
    assert!(matches!(e, CloudError::ImageSize { .. }));
}

/// Mean and standard deviation of the clouds' z.
fn z_stats(c: &PointCloud) -> (f64, f64) {
    let n = c.len() as f64;
    let m = c.points.iter().map(|p| p[2] as f64).sum::<f64>() / n;
    let v = c
        .points
        .iter()
        .map(|p| (p[2] as f64 - m).powi(2))
        .sum::<f64>()
        / n;
    (m, v.sqrt())
}

#[test]
fn pooling_divides_depth_noise_by_the_block_where_a_voxel_grid_does_not() {
    // A wall at 2 m facing a 615 px camera, with the D435's depth noise at
    // 2 m (16.5 mm, Gaussian by Box-Muller, independent per pixel).
    let (w, h, sigma) = (90usize, 60usize, 0.0165);
    let cam = CameraInfo::pinhole(w as u32, h as u32, 615.0, 615.0, 45.0, 30.0);
    let mut rng = SplitMix64(5);
    let depth: Vec<f32> = (0..w * h)
        .map(|_| {
            let (a, b) = (rng.uniform().max(1e-12), rng.uniform());
            (2.0 + sigma * (-2.0 * a.ln()).sqrt() * (2.0 * PI * b).cos()) as f32
        })
        .collect();
    let crop = Crop {
        depth_min: 1.5,
        depth_max: 2.5,
        ..Crop::default()
    };
    let d = DepthImage::Metres(&depth);
    let pooled = depth_to_cloud_pooled(d, None, &cam, &crop, 3, 0.1).unwrap();
    assert_eq!(pooled.len(), (w / 3) * (h / 3));
    let (m, sd) = z_stats(&pooled);
    // The mean of 9: sigma / 3 (600 blocks: the estimate's own error is 3 %).
    assert!((sd - sigma / 3.0).abs() < 0.1 * sigma / 3.0, "{sd}");
    assert!((m - 2.0).abs() < 0.002, "{m}");
    // A voxel grid of the same footprint (3 px at 2 m, 9.8 mm) bins in
    // space: a pixel column's noise spans several cells along z, and each
    // cell's centroid keeps most of it.
    let raw = depth_to_cloud(d, None, &cam, &crop).unwrap();
    let (_, sd_voxel) = z_stats(&voxel_downsample(&raw, 3.0 * 2.0 / 615.0).unwrap());
    assert!(sd_voxel > 0.6 * sigma, "{sd_voxel}");
}

#[test]
fn pooling_keeps_the_median_surface_of_a_block_across_a_step() {
    // Columns 0..=45 at 1.0 m, 46.. at 1.3 m: the block of columns 45-47
    // holds one column of the near surface and two of the far one.
    let (w, h) = (90usize, 60usize);
    let cam = CameraInfo::pinhole(w as u32, h as u32, 615.0, 615.0, 45.0, 30.0);
    let depth: Vec<f32> = (0..w * h)
        .map(|i| if i % w <= 45 { 1.0 } else { 1.3 })
        .collect();
    let d = DepthImage::Metres(&depth);
    let c = depth_to_cloud_pooled(d, None, &cam, &Crop::default(), 3, 0.05).unwrap();
    assert_eq!(c.len(), 30 * 20);
    // Every point is on one surface or the other, at its block's centre
    // of kept pixels: 15 blocks per row at 1.0 m, the straddling one and
    // 14 more at 1.3 m.
    let near = c
        .points
        .iter()
        .filter(|p| (p[2] - 1.0).abs() < 1e-6)
        .count();
    let far = c
        .points
        .iter()
        .filter(|p| (p[2] - 1.3).abs() < 1e-6)
        .count();
    assert_eq!((near, far), (15 * 20, 15 * 20));
    // The straddling block (third of row 0 at 1.3 m) is the mean of
    // columns 46 and 47 (x = (46.5 - 45) / 615 * 1.3) over rows 0-2 (y = -29 / 615 * 1.3).
    let p = c.points[15];
    assert!((p[0] as f64 - 1.5 / 615.0 * 1.3).abs() < 1e-6, "{p:?}");
    assert!((p[1] as f64 + 29.0 / 615.0 * 1.3).abs() < 1e-6, "{p:?}");
    // With a spread that spans the step, the block mixes the two depths.
    let mixed = depth_to_cloud_pooled(d, None, &cam, &Crop::default(), 3, 0.5).unwrap();
    assert!((mixed.points[15][2] as f64 - 1.2).abs() < 1e-6);
    // A block of 0 pixels is a bad parameter.
    let e = depth_to_cloud_pooled(d, None, &cam, &Crop::default(), 0, 0.05).unwrap_err();
    assert!(matches!(e, CloudError::BadParameter(_)), "{e}");
}

#[test]
fn voxel_grid_gives_centroids_and_mean_colours() {
    let mut c = PointCloud::default();
    // Two voxels of 1 cm: four points in [0, 1 cm)^3, one in [1, 2) cm.
    for (p, col) in [
        ([0.001, 0.002, 0.003], [1.0, 0.0, 0.0]),
        ([0.003, 0.004, 0.005], [0.0, 1.0, 0.0]),
        ([0.005, 0.006, 0.007], [0.0, 0.0, 1.0]),
        ([0.007, 0.008, 0.009], [1.0, 1.0, 1.0]),
        ([0.015, 0.001, 0.001], [0.5, 0.5, 0.5]),
    ] {
        c.points.push(p);
        c.colors.get_or_insert_with(Vec::new).push(col);
    }
    let d = voxel_downsample(&c, 0.01).unwrap();
    assert_eq!(d.len(), 2);
    let close = |a: [f32; 3], b: [f32; 3]| (0..3).all(|k| (a[k] - b[k]).abs() < 1e-6);
    assert!(
        close(d.points[0], [0.004, 0.005, 0.006]),
        "{:?}",
        d.points[0]
    );
    assert!(close(d.colors.as_ref().unwrap()[0], [0.5, 0.5, 0.5]));
    assert!(close(d.points[1], [0.015, 0.001, 0.001]));
}

#[test]
fn pca_normals_of_a_tilted_plane_face_the_camera() {
    // Plane through (0, 0, 1) with normal (0.3, 0, -1)/|.|, seen from the origin.
    let n = Vector3::new(0.3, 0.0, -1.0).normalize();
    let u = n.cross(&Vector3::y()).normalize();
    let v = n.cross(&u);
    let mut c = PointCloud::default();
    let mut rng = SplitMix64(3);
    for _ in 0..2000 {
        let p = Vector3::new(0.0, 0.0, 1.0)
            + u * (rng.uniform() - 0.5) * 0.2
            + v * (rng.uniform() - 0.5) * 0.2;
        c.points.push(f32v(p));
    }
    estimate_normals(&mut c, 10, &Point3::origin()).unwrap();
    for m in c.normals.unwrap() {
        let m = Vector3::new(m[0] as f64, m[1] as f64, m[2] as f64);
        assert!(m.dot(&n) > 0.9999, "{m:?} vs {n:?}");
    }
}

#[test]
fn ply_round_trips_binary_and_ascii_and_counts_nan() {
    let mut c = box_three_faces([0.02, 0.03, 0.04], 0.01, [0.2, 0.4, 1.0]);
    c.points[3] = [f32::NAN, 0.0, 0.0];
    for fmt in [PlyFormat::BinaryLittleEndian, PlyFormat::Ascii] {
        let back = parse_ply(&ply_bytes(&c, fmt)).unwrap();
        assert_eq!(back.len(), c.len());
        assert_eq!(back.normals, c.normals);
        // Colours go through uchar: 0.2 -> 51 -> 0.2, 0.4 -> 102 -> 0.4.
        for col in back.colors.as_ref().unwrap() {
            assert!((col[0] - 0.2).abs() < 1e-6 && (col[1] - 0.4).abs() < 1e-6 && col[2] == 1.0);
        }
        let mut back = back;
        assert_eq!(back.drop_non_finite(), 1);
        assert_eq!(back.len(), c.len() - 1);
    }
    // An Open3D-style header with a face element after the vertices, and a file.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.ply");
    write_ply(&path, &c, PlyFormat::BinaryLittleEndian).unwrap();
    assert_eq!(read_ply(&path).unwrap().len(), c.len());
    let txt = "ply\nformat ascii 1.0\nelement vertex 2\nproperty double x\nproperty double y\nproperty double z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n1 2 3\n4 5 6\n3 0 1 1\n";
    let p = parse_ply(txt.as_bytes()).unwrap();
    assert_eq!(p.points, vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
    assert!(p.normals.is_none() && p.colors.is_none());
    let e = read_ply(&dir.path().join("missing.ply")).unwrap_err();
    assert!(e.to_string().contains("missing.ply"));
    assert!(parse_ply(
        b"ply\nformat binary_big_endian 1.0\nelement vertex 1\nproperty float x\nend_header\n"
    )
    .is_err());
}

// ---------------------------------------------------------------- ICP, synthetic

#[test]
fn icp_recovers_a_known_transform_of_a_box_exactly() {
    // Target: the three visible faces of a box, in the target frame.
    let target = box_three_faces([0.05, 0.03, 0.02], 0.002, [1.0, 0.0, 0.0]);
    let truth = pose([0.012, -0.008, 0.005], [0.3, -0.5, 1.0], 6.0); // target_from_source
                                                                     // Source: the same surface sampled on another grid, expressed in the source frame.
    let src_in_target = box_three_faces([0.05, 0.03, 0.02], 0.0023, [1.0, 0.0, 0.0]);
    let source = src_in_target.transformed(&truth.inverse());
    let t = IcpTarget::new(target).unwrap();
    for grid in [false, true] {
        let tt = if grid {
            IcpTarget::with_grid(t.cloud().clone(), 0.001, 0.05).unwrap()
        } else {
            IcpTarget::new(t.cloud().clone()).unwrap()
        };
        let r = register(&source, &tt, &Isometry3::identity(), &exact_params()).unwrap();
        let (dt, dr) = pose_error(&r.target_from_source, &truth);
        // Exact up to the sampling of planes: points lie on the same planes,
        // so point-to-plane residuals vanish at the truth (edges aside).
        assert!(dt < 1e-6 && dr < 1e-5, "grid {grid}: {dt} m {dr} rad");
        assert!(r.converged);
        assert!(r.fitness > 0.97, "{}", r.fitness);
    }
}

#[test]
fn icp_on_one_plane_fixes_only_what_a_plane_observes() {
    // Target: the plane z = 0 with normal +z. Source: the same plane lifted
    // by 7 mm and tilted 2 degrees about x, starting from identity. The
    // normal offset and the tilt are observable and must vanish; the
    // in-plane translation and the rotation about z are not, so they stay
    // where the initial pose put them, and the covariance says so.
    let mut target = PointCloud::default();
    face_grid(
        [0.0, 0.0, 0.0],
        2,
        1.0,
        [0.05, 0.05],
        0.002,
        [0.5; 3],
        &mut target,
    );
    let truth = pose([0.0, 0.0, -0.007], [1.0, 0.0, 0.0], 2.0); // target_from_source
    let mut src_t = PointCloud::default();
    face_grid(
        [0.0, 0.0, 0.0],
        2,
        1.0,
        [0.04, 0.04],
        0.0025,
        [0.5; 3],
        &mut src_t,
    );
    let source = src_t.transformed(&truth.inverse());
    let t = IcpTarget::new(target).unwrap();
    let r = register(&source, &t, &Isometry3::identity(), &exact_params()).unwrap();
    // Every source point must land on z = 0.
    let worst = source
        .points
        .iter()
        .map(|p| {
            (r.target_from_source * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64))
                .z
                .abs()
        })
        .fold(0.0, f64::max);
    assert!(worst < 1e-6, "{worst}");
    let c = r.covariance;
    // tz, rx, ry well determined; tx, ty, rz not (damped: orders of magnitude larger).
    for (free, fixed) in [(0, 2), (1, 2), (5, 3), (5, 4)] {
        assert!(c[(free, free)] > 1e3 * c[(fixed, fixed)], "cov {c}");
    }
}

#[test]
fn distance_gate_rejects_a_far_cluster_and_the_schedule_shrinks() {
    let target = box_three_faces([0.05, 0.03, 0.02], 0.002, [1.0, 0.0, 0.0]);
    let truth = pose([0.004, 0.003, -0.002], [0.0, 0.0, 1.0], 3.0);
    let mut src_t = box_three_faces([0.05, 0.03, 0.02], 0.0023, [1.0, 0.0, 0.0]);
    // A cluster 12 mm above the top face, 40 % as many points as that face.
    let mut rng = SplitMix64(9);
    for _ in 0..250 {
        let p = Vector3::new(
            (rng.uniform() - 0.5) * 0.08,
            (rng.uniform() - 0.5) * 0.05,
            0.032,
        );
        src_t.points.push(f32v(p));
        src_t.normals.as_mut().unwrap().push([0.0, 0.0, 1.0]);
        src_t.colors.as_mut().unwrap().push([1.0, 0.0, 0.0]);
    }
    let source = src_t.transformed(&truth.inverse());
    let t = IcpTarget::new(target).unwrap();
    let wide = IcpParams {
        max_distance: 0.03,
        min_distance: 0.03,
        ..exact_params()
    };
    let shrinking = IcpParams {
        max_distance: 0.03,
        min_distance: 0.006,
        distance_shrink: 0.7,
        ..exact_params()
    };
    let (dt_wide, _) = pose_error(
        &register(&source, &t, &Isometry3::identity(), &wide)
            .unwrap()
            .target_from_source,
        &truth,
    );
    let r = register(&source, &t, &Isometry3::identity(), &shrinking).unwrap();
    let (dt, dr) = pose_error(&r.target_from_source, &truth);
    assert!(
        dt_wide > 1e-3,
        "the cluster must pull a 30 mm gate off: {dt_wide}"
    );
    assert!(dt < 1e-6 && dr < 1e-5, "{dt} {dr}");
    assert!((r.final_max_distance - 0.006).abs() < 1e-12);
    assert!(r.rejected.distance >= 250);
}

#[test]
fn normal_gate_rejects_a_perpendicular_wall() {
    // Clutter: a wall of points standing on the top face (normals along x),
    // within the distance gate of the face. Its points match the top face
    // with perpendicular normals: the normal gate must drop them.
    let target = box_three_faces([0.05, 0.03, 0.02], 0.002, [1.0, 0.0, 0.0]);
    let truth = pose([0.003, -0.002, 0.001], [1.0, 1.0, 0.0], 2.0);
    let mut src_t = box_three_faces([0.05, 0.03, 0.02], 0.0023, [1.0, 0.0, 0.0]);
    for i in 0..40 {
        for j in 0..6 {
            let p = Vector3::new(
                -0.02,
                -0.028 + i as f64 * 0.0014,
                0.0205 + j as f64 * 0.0015,
            );
            src_t.points.push(f32v(p));
            src_t.normals.as_mut().unwrap().push([1.0, 0.0, 0.0]);
            src_t.colors.as_mut().unwrap().push([1.0, 0.0, 0.0]);
        }
    }
    let source = src_t.transformed(&truth.inverse());
    let t = IcpTarget::new(target).unwrap();
    let p = IcpParams {
        max_distance: 0.01,
        min_distance: 0.01,
        normal_cos: None,
        ..exact_params()
    };
    let off = register(&source, &t, &Isometry3::identity(), &p).unwrap();
    let on = register(
        &source,
        &t,
        &Isometry3::identity(),
        &IcpParams {
            normal_cos: Some(0.8),
            ..p
        },
    )
    .unwrap();
    let (dt_off, _) = pose_error(&off.target_from_source, &truth);
    let (dt_on, dr_on) = pose_error(&on.target_from_source, &truth);
    assert!(
        dt_off > 5e-4,
        "the wall must bias the pose without the gate: {dt_off}"
    );
    assert!(dt_on < 1e-6 && dr_on < 1e-5, "{dt_on} {dr_on}");
    assert!(on.rejected.normal >= 200, "{:?}", on.rejected);
}

#[test]
fn colour_gate_rejects_a_differently_coloured_layer() {
    // A green sheet lying 4 mm above the red top face (another object on
    // it): same normals, within the distance gate; only colour tells it
    // apart. Gate off: the pose is pulled up; gate on: exact.
    let target = box_three_faces([0.05, 0.03, 0.02], 0.002, [1.0, 0.0, 0.0]);
    let truth = pose([-0.003, 0.002, 0.002], [0.2, 1.0, 0.3], 3.0);
    let mut src_t = box_three_faces([0.05, 0.03, 0.02], 0.0023, [1.0, 0.0, 0.0]);
    face_grid(
        [0.0, 0.0, 0.024],
        2,
        1.0,
        [0.04, 0.025],
        0.002,
        [0.0, 1.0, 0.0],
        &mut src_t,
    );
    let source = src_t.transformed(&truth.inverse());
    let t = IcpTarget::new(target).unwrap();
    let p = IcpParams {
        max_distance: 0.01,
        min_distance: 0.01,
        ..exact_params()
    };
    let off = register(&source, &t, &Isometry3::identity(), &p).unwrap();
    let on = register(
        &source,
        &t,
        &Isometry3::identity(),
        &IcpParams {
            color_l1: Some(0.5),
            ..p
        },
    )
    .unwrap();
    let (dt_off, _) = pose_error(&off.target_from_source, &truth);
    let (dt_on, dr_on) = pose_error(&on.target_from_source, &truth);
    assert!(
        dt_off > 1e-3,
        "the green sheet must pull the pose without the gate: {dt_off}"
    );
    assert!(dt_on < 1e-6 && dr_on < 1e-5, "{dt_on} {dr_on}");
    assert!(on.rejected.color > 500, "{:?}", on.rejected);
    assert_eq!(off.rejected.color, 0);
}

#[test]
fn icp_input_errors_are_typed() {
    let c = box_three_faces([0.05, 0.03, 0.02], 0.01, [1.0, 0.0, 0.0]);
    assert!(matches!(
        IcpTarget::new(PointCloud::default()),
        Err(IcpError::EmptyTarget)
    ));
    assert!(matches!(
        IcpTarget::new(PointCloud::from_points(c.points.clone())),
        Err(IcpError::TargetWithoutNormals)
    ));
    let t = IcpTarget::new(c.clone()).unwrap();
    let bare = PointCloud::from_points(c.points.clone());
    let e = register(
        &bare,
        &t,
        &Isometry3::identity(),
        &IcpParams {
            color_l1: Some(0.3),
            ..IcpParams::default()
        },
    )
    .unwrap_err();
    assert!(matches!(e, IcpError::GateInput { .. }), "{e}");
    let far = c.transformed(&pose([1.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.0));
    let e = register(&far, &t, &Isometry3::identity(), &IcpParams::default()).unwrap_err();
    assert!(matches!(e, IcpError::TooFewCorrespondences { .. }), "{e}");
    assert!(matches!(
        register(
            &PointCloud::default(),
            &t,
            &Isometry3::identity(),
            &IcpParams::default()
        ),
        Err(IcpError::EmptySource)
    ));
}

#[test]
fn closest_point_grid_answers_within_a_voxel_of_the_true_nearest() {
    use aerograsp::perception::nn_grid::ClosestPointGrid;
    // Samples of a real mesh; random queries in the band; brute force truth.
    let (mesh, _) = mesh::load(&ycb_mesh("ycb_025_mug.stl"), Units::Metres).unwrap();
    let model = sample_surface(&mesh, 5000, 3, |_| [1.0; 3]).unwrap();
    let pts = &model.cloud.points;
    let (voxel, band) = (0.002, 0.01);
    let g = ClosestPointGrid::build(pts, voxel, band, 1 << 24);
    let mut rng = SplitMix64(11);
    let (mut checked, mut exact) = (0, 0);
    let slack = g.voxel() * 3f64.sqrt(); // the query and its voxel centre differ by at most a diagonal
    for _ in 0..3000 {
        let base = pts[(rng.next_u64() % pts.len() as u64) as usize];
        let q = [0, 1, 2].map(|k| base[k] + ((rng.uniform() - 0.5) * 0.016) as f32);
        let d = |p: &[f32; 3]| {
            ((0..3)
                .map(|k| (p[k] as f64 - q[k] as f64).powi(2))
                .sum::<f64>())
            .sqrt()
        };
        let best = pts.iter().map(d).fold(f64::INFINITY, f64::min);
        match g.lookup(&q) {
            Some(j) => {
                let got = d(&pts[j as usize]);
                assert!(
                    got <= best + slack + 1e-6,
                    "query {q:?}: grid {got} vs true {best}"
                );
                checked += 1;
                exact += (got <= best + 1e-9) as usize;
            }
            None => assert!(
                best > band - slack,
                "a point {best} m away was missed (band {band})"
            ),
        }
    }
    assert!(checked > 2500, "{checked}");
    println!("grid: {exact}/{checked} exact nearest neighbours");
    assert!(exact as f64 > 0.5 * checked as f64, "{exact}/{checked}");
}

// ---------------------------------------------------------------- model visibility

#[test]
fn only_the_front_face_of_a_cube_is_visible_head_on() {
    let cube = subdivided_cube(0.05, 4);
    let model = sample_surface(&cube, 6000, 1, |_| [1.0; 3]).unwrap();
    // Camera 0.5 m in front of the +z face, looking at it: camera z = -object z.
    let cam = CameraInfo::pinhole(640, 480, 600.0, 600.0, 320.0, 240.0);
    let camera_from_object = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.5),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI),
    );
    let vis = visible_part(&model, &cam, &camera_from_object, 0.003);
    let normals = vis.normals.as_ref().unwrap();
    assert!(normals.iter().all(|n| n[2] > 0.999), "only +z face samples");
    let on_face = model
        .cloud
        .normals
        .as_ref()
        .unwrap()
        .iter()
        .filter(|n| n[2] > 0.999)
        .count();
    assert_eq!(vis.len(), on_face);
}

#[test]
fn a_front_plate_hides_the_plate_behind_it() {
    // Two one-sided squares facing the camera (+z toward it): the front one
    // (z = 0.02, 4 cm wide) hides the centre of the back one (z = 0, 8 cm).
    let sq = |z: f64, h: f64, base: u32| -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
        (
            vec![[-h, -h, z], [h, -h, z], [h, h, z], [-h, h, z]],
            vec![[base, base + 1, base + 2], [base, base + 2, base + 3]],
        )
    };
    let (mut pos, mut faces) = sq(0.0, 0.04, 0);
    let (p2, f2) = sq(0.02, 0.02, 4);
    pos.extend(p2);
    faces.extend(f2);
    let (plates, _) = aerograsp::mesh::Mesh::from_triangles(pos, faces).unwrap();
    let model = sample_surface(&plates, 20000, 5, |_| [1.0; 3]).unwrap();
    let cam = CameraInfo::pinhole(640, 480, 600.0, 600.0, 320.0, 240.0);
    let camera_from_object = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.5),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI),
    );
    let idx = visible_indices(&model, &cam, &camera_from_object, 0.003);
    let pts = &model.cloud.points;
    let hidden_back = idx
        .iter()
        .filter(|&&i| pts[i][2] < 0.01 && pts[i][0].abs() < 0.018 && pts[i][1].abs() < 0.018)
        .count();
    assert_eq!(
        hidden_back, 0,
        "back-plate samples behind the front plate are hidden"
    );
    let front = idx.iter().filter(|&&i| pts[i][2] > 0.01).count();
    let front_all = pts.iter().filter(|p| p[2] > 0.01).count();
    assert_eq!(front, front_all, "the front plate is fully visible");
    // The back plate's ring outside the front plate is visible (most of it).
    let ring = |p: &[f32; 3]| p[2] < 0.01 && (p[0].abs() > 0.022 || p[1].abs() > 0.022);
    let ring_vis = idx.iter().filter(|&&i| ring(&pts[i])).count();
    let ring_all = pts.iter().filter(|p| ring(p)).count();
    assert!(
        ring_vis as f64 > 0.97 * ring_all as f64,
        "{ring_vis} / {ring_all}"
    );
}

// ---------------------------------------------------------------- YCB registration

/// The peer harness's procedural colour (periods 60/50/40 mm).
fn ycb_colour(p: &Point3<f64>) -> [f32; 3] {
    let per = [0.060, 0.050, 0.040];
    [0, 1, 2].map(|k| (0.5 + 0.5 * (2.0 * PI * p[k] / per[k] + k as f64).sin()) as f32)
}

struct Scene {
    /// The crop in the camera frame (noise, outliers), normals by PCA.
    cloud: PointCloud,
    camera_from_object: Isometry3<f64>,
    centroid_in_object: Vector3<f64>,
}

fn camera() -> CameraInfo {
    CameraInfo::pinhole(640, 480, 615.0, 615.0, 320.0, 240.0)
}

/// What a camera 0.45 m away sees of `mesh` at a pose drawn from `seed`:
/// the visible side (samples independent of the model's), Gaussian noise
/// `sigma` per axis, and outliers (a share `outliers` of the total) uniform
/// in the visible part's box grown by 20 mm, with random colours.
fn make_scene(
    mesh: &aerograsp::mesh::Mesh,
    n_inliers: usize,
    sigma: f64,
    outliers: f64,
    seed: u64,
    normals: bool,
) -> Scene {
    let mut rng = SplitMix64(seed);
    let axis = nalgebra::Unit::new_normalize(rng.unit_vector());
    let (lo, hi) = mesh.aabb();
    let centre = (lo.coords + hi.coords) / 2.0;
    // Object centre 0.45 m in front of the camera, random orientation.
    let rot = UnitQuaternion::from_axis_angle(&axis, rng.uniform() * 2.0 * PI);
    let camera_from_object = Isometry3::from_parts(
        Translation3::from(Vector3::new(0.0, 0.0, 0.45) - rot * centre),
        rot,
    );
    make_scene_at(
        mesh,
        &camera_from_object,
        n_inliers,
        sigma,
        outliers,
        seed ^ 0xABCD,
        &mut rng,
        normals,
    )
}

/// [`make_scene`] at a given pose (a test helper: one argument per knob).
#[allow(clippy::too_many_arguments)]
fn make_scene_at(
    mesh: &aerograsp::mesh::Mesh,
    camera_from_object: &Isometry3<f64>,
    n_inliers: usize,
    sigma: f64,
    outliers: f64,
    dense_seed: u64,
    rng: &mut SplitMix64,
    normals: bool,
) -> Scene {
    let camera_from_object = *camera_from_object;
    let dense = sample_surface(mesh, 4 * n_inliers + 20000, dense_seed, ycb_colour).unwrap();
    let mut vis = visible_part(&dense, &camera(), &camera_from_object, 2.0 * dense.spacing);
    // Keep n_inliers of them at random (partial Fisher-Yates).
    let n = vis.len();
    let mut idx: Vec<usize> = (0..n).collect();
    let keep = n_inliers.min(n);
    for i in 0..keep {
        let j = i + (rng.next_u64() % (n - i) as u64) as usize;
        idx.swap(i, j);
    }
    idx.truncate(keep);
    let mut mask = vec![false; n];
    for &i in &idx {
        mask[i] = true;
    }
    vis.retain_mask(&mask);
    let centroid_in_object = vis
        .points
        .iter()
        .map(|p| Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64))
        .sum::<Vector3<f64>>()
        / vis.len() as f64;
    let mut cloud = PointCloud::default();
    let mut colors = Vec::new();
    let (mut blo, mut bhi) = (Vector3::repeat(f64::MAX), Vector3::repeat(f64::MIN));
    for (p, c) in vis.points.iter().zip(vis.colors.as_ref().unwrap()) {
        let pc = camera_from_object * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        let noisy = pc.coords + Vector3::new(rng.normal(), rng.normal(), rng.normal()) * sigma;
        blo = blo.inf(&pc.coords);
        bhi = bhi.sup(&pc.coords);
        cloud.points.push(f32v(noisy));
        colors.push(c.map(|v| (v + 0.01 * rng.normal() as f32).clamp(0.0, 1.0)));
    }
    let n_out = (outliers / (1.0 - outliers) * cloud.len() as f64).round() as usize;
    for _ in 0..n_out {
        let p = Vector3::from_fn(|k, _| blo[k] - 0.02 + rng.uniform() * (bhi[k] - blo[k] + 0.04));
        cloud.points.push(f32v(p));
        colors.push([
            rng.uniform() as f32,
            rng.uniform() as f32,
            rng.uniform() as f32,
        ]);
    }
    cloud.colors = Some(colors);
    if normals {
        estimate_normals(&mut cloud, 10, &Point3::origin()).unwrap();
    }
    Scene {
        cloud,
        camera_from_object,
        centroid_in_object,
    }
}

/// A perturbation of up to `max_t` metres and `max_deg` degrees (magnitudes
/// uniform, directions uniform), rotating about `centre` (object frame).
fn perturbation(
    rng: &mut SplitMix64,
    max_t: f64,
    max_deg: f64,
    centre: &Vector3<f64>,
) -> (Isometry3<f64>, f64, f64) {
    let t = rng.unit_vector() * rng.uniform() * max_t;
    let deg = rng.uniform() * max_deg;
    let axis = nalgebra::Unit::new_normalize(rng.unit_vector());
    let r = UnitQuaternion::from_axis_angle(&axis, deg.to_radians());
    let about = Isometry3::from_parts(Translation3::from(centre - r * centre + t), r);
    (about, t.norm(), deg)
}

/// One trial: (offset mm, offset deg, error mm, error deg).
type Trial = (f64, f64, f64, f64);

/// Registration of noisy visible-side scenes with outliers onto the model of
/// a real YCB mesh from perturbed initial poses: (successes, trials, worst
/// successful errors, failures as (offset mm, offset deg)).
fn ycb_trials(
    name: &str,
    trials: usize,
    n_inliers: usize,
    max_offset: (f64, f64),
    params: &IcpParams,
    use_grid: bool,
) -> (usize, usize, Vec<Trial>) {
    let (mesh, _) = mesh::load(&ycb_mesh(name), Units::Metres).unwrap();
    let model = sample_surface(&mesh, 20000, 1, ycb_colour).unwrap();
    let mut ok = 0;
    let mut rows = Vec::new();
    for k in 0..trials {
        let scene = make_scene(&mesh, n_inliers, 0.002, 0.2, 100 + k as u64, false);
        let truth = scene.camera_from_object.inverse(); // object_from_camera
        let mut rng = SplitMix64(7000 + k as u64);
        let (delta, off_t, off_deg) = perturbation(
            &mut rng,
            max_offset.0,
            max_offset.1,
            &scene.centroid_in_object,
        );
        let init = delta * truth;
        // The target is the part of the model visible at the initial pose
        // (the filter's prediction in tracking), as the paper does.
        let visible = visible_part(&model, &camera(), &init.inverse(), 2.0 * model.spacing);
        let target = if use_grid {
            IcpTarget::with_grid(visible, 0.0015, params.max_distance).unwrap()
        } else {
            IcpTarget::new(visible).unwrap()
        };
        let (dt, dr) = match register(&scene.cloud, &target, &init, params) {
            // Error of the object's pose in the camera frame.
            Ok(r) => pose_error(&r.target_from_source.inverse(), &scene.camera_from_object),
            Err(_) => (f64::INFINITY, f64::INFINITY),
        };
        let good = dt < 1e-3 && dr.to_degrees() < 0.5;
        ok += good as usize;
        rows.push((off_t * 1e3, off_deg, dt * 1e3, dr.to_degrees()));
    }
    (ok, trials, rows)
}

fn ycb_params() -> IcpParams {
    IcpParams {
        max_distance: 0.04,
        min_distance: 0.005,
        distance_shrink: 0.7,
        ..IcpParams::default()
    }
}

/// Four YCB objects whose visible side constrains all six degrees of
/// freedom, 8 trials each: 8,000 visible-side points with 2 mm noise plus
/// 2,000 outliers (20 %), initial offsets up to 30 mm and 10 degrees. The
/// threshold was measured (see BENCHMARKS.md, "Perception"): 27 of 32
/// trials within 1 mm and 0.5 degree of the truth, the other five near
/// misses (worst 1.11 mm, 1.26 degrees: noise, not a wrong basin). We
/// require 24 of 32 (75 %) within 1 mm / 0.5 degree and every trial within
/// 2 mm / 1.5 degrees (no trial may leave the basin).
#[test]
fn ycb_registration_converges_within_1mm_and_half_a_degree() {
    let mut ok = 0;
    let mut n = 0;
    let mut worst = Vec::new();
    for name in [
        "ycb_035_power_drill.stl",
        "ycb_019_pitcher_base.stl",
        "ycb_048_hammer.stl",
        "ycb_052_extra_large_clamp.stl",
    ] {
        let (k, m, rows) = ycb_trials(name, 8, 8000, (0.03, 10.0), &ycb_params(), false);
        ok += k;
        n += m;
        worst.push((
            name,
            k,
            rows.iter()
                .map(|r| (r.2, r.3))
                .fold((0.0f64, 0.0f64), |a, b| (a.0.max(b.0), a.1.max(b.1))),
        ));
    }
    println!("{ok}/{n} within 1 mm / 0.5 deg; per object (ok, worst mm, worst deg): {worst:?}");
    assert!(ok >= 24, "{ok}/{n} trials converged: {worst:?}");
    for (name, _, (mm, deg)) in &worst {
        assert!(
            *mm < 2.0 && *deg < 1.5,
            "{name} left the basin: {mm} mm {deg} deg"
        );
    }
}

/// The convergence basin (not run by default; its output is in
/// BENCHMARKS.md): success share by the largest initial offset, per object.
/// `cargo test --test tests ycb_basin_report -- --ignored --nocapture`
#[test]
#[ignore]
fn ycb_basin_report() {
    for name in [
        "ycb_035_power_drill.stl",
        "ycb_019_pitcher_base.stl",
        "ycb_048_hammer.stl",
        "ycb_052_extra_large_clamp.stl",
        "ycb_025_mug.stl",
        "ycb_050_medium_clamp.ply",
    ] {
        for off in [(0.01, 3.0), (0.03, 10.0), (0.05, 20.0), (0.08, 30.0)] {
            for (label, p) in [
                ("distance", ycb_params()),
                (
                    "distance+colour0.3",
                    IcpParams {
                        color_l1: Some(0.3),
                        ..ycb_params()
                    },
                ),
                (
                    "distance gate 6cm",
                    IcpParams {
                        max_distance: 0.06,
                        ..ycb_params()
                    },
                ),
            ] {
                let (ok, n, rows) = ycb_trials(name, 10, 8000, off, &p, false);
                let near = rows.iter().filter(|r| r.2 < 2.0 && r.3 < 1.5).count();
                println!(
                    "BASIN {name} offset<= {:.0} mm {:.0} deg {label}: {ok}/{n} < 1 mm & 0.5 deg, {near}/{n} < 2 mm & 1.5 deg",
                    off.0 * 1e3,
                    off.1
                );
            }
        }
    }
}

// ---------------------------------------------------------------- EKF

use aerograsp::perception::ekf::{
    invert_pose_covariance, EkfError, EkfParams, Matrix12, PoseEkf, TrackState, UpdateOutcome,
};
use nalgebra::{Matrix6, Vector6};

fn gauss6(rng: &mut SplitMix64, chol_l: &Matrix6<f64>) -> Vector6<f64> {
    chol_l * Vector6::from_fn(|_, _| rng.normal())
}

/// Wilson-Hilferty approximation of the chi-square quantile (z: normal quantile).
fn chi2_quantile(dof: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * dof);
    dof * (1.0 - a + z * a.sqrt()).powi(3)
}

#[test]
fn ekf_nees_lies_within_chi_square_bounds() {
    // 50 simulated runs of 100 frames at 30 Hz. The truth follows the
    // filter's own model (white-noise accelerations, exactly discretised);
    // measurements have a known covariance. The run-averaged NEES of the
    // 12-dim error must lie inside the two-sided 95 % chi-square bounds
    // (12 x 50 dof) on most frames, and its mean over all frames must be
    // close to 12.
    let params = EkfParams {
        gate_chi2: 1e9,
        ..EkfParams::default()
    };
    let dt: f64 = 1.0 / 30.0;
    let (runs, frames) = (50usize, 100usize);
    let meas_sd = [0.002, 0.002, 0.003, 0.004, 0.006, 0.008];
    let meas_cov = Matrix6::from_diagonal(&Vector6::from_iterator(meas_sd.iter().map(|s| s * s)));
    let meas_l = meas_cov.cholesky().unwrap().l();
    // Discrete process noise of the truth.
    let mut q = Matrix12::zeros();
    for (a, b, psd) in [(0, 6, params.accel_psd), (3, 9, params.angular_accel_psd)] {
        for k in 0..3 {
            q[(a + k, a + k)] = psd * dt.powi(3) / 3.0;
            q[(a + k, b + k)] = psd * dt * dt / 2.0;
            q[(b + k, a + k)] = psd * dt * dt / 2.0;
            q[(b + k, b + k)] = psd * dt;
        }
    }
    let q_l = q.cholesky().unwrap().l();
    let mut nees = vec![0.0; frames];
    let mut rng = SplitMix64(2024);
    for _ in 0..runs {
        let mut p = Vector3::new(0.0, 0.0, 0.5);
        let mut r = UnitQuaternion::from_scaled_axis(rng.unit_vector() * 2.0);
        let mut v = Vector3::from_fn(|_, _| rng.normal() * params.initial_velocity_sigma);
        let mut w = Vector3::from_fn(|_, _| rng.normal() * params.initial_angular_velocity_sigma);
        let mut f = PoseEkf::new(params);
        for (k, slot) in nees.iter_mut().enumerate() {
            if k > 0 {
                let n: nalgebra::SVector<f64, 12> =
                    q_l * nalgebra::SVector::<f64, 12>::from_fn(|_, _| rng.normal());
                p += v * dt + n.fixed_rows::<3>(0);
                r = UnitQuaternion::from_scaled_axis(n.fixed_rows::<3>(3).into_owned())
                    * UnitQuaternion::from_scaled_axis(w * dt)
                    * r;
                v += n.fixed_rows::<3>(6);
                w += n.fixed_rows::<3>(9);
            }
            let e = gauss6(&mut rng, &meas_l);
            let z = Isometry3::from_parts(
                Translation3::from(p + Vector3::new(e[0], e[1], e[2])),
                UnitQuaternion::from_scaled_axis(Vector3::new(e[3], e[4], e[5])) * r,
            );
            f.update(k as f64 * dt, &z, &meas_cov).unwrap();
            let est = f.pose().unwrap();
            let (ve, we) = f.velocities();
            let dth = (r * est.rotation.inverse()).scaled_axis();
            let err = nalgebra::SVector::<f64, 12>::from_iterator(
                (p - est.translation.vector)
                    .iter()
                    .chain(dth.iter())
                    .chain((v - ve).iter())
                    .chain((w - we).iter())
                    .copied(),
            );
            let pinv = f.covariance().cholesky().unwrap();
            *slot += err.dot(&pinv.solve(&err)) / runs as f64;
        }
    }
    let dof = 12.0 * runs as f64;
    let lo = chi2_quantile(dof, -1.96) / runs as f64;
    let hi = chi2_quantile(dof, 1.96) / runs as f64;
    let inside = nees.iter().filter(|&&e| e >= lo && e <= hi).count();
    let mean = nees.iter().sum::<f64>() / frames as f64;
    let outside: Vec<(usize, f64)> = nees
        .iter()
        .copied()
        .enumerate()
        .filter(|(_, e)| *e < lo || *e > hi)
        .collect();
    println!("NEES bounds [{lo:.2}, {hi:.2}], inside {inside}/{frames}, mean {mean:.2}, outside {outside:?}");
    // Frame-to-frame correlation makes the share noisy around its expected
    // 95 %: require 85 %, and the mean within 0.6 of 12 (a covariance 10 %
    // too small or too large moves it by about 1.2).
    assert!(
        inside as f64 >= 0.85 * frames as f64,
        "{inside}/{frames} inside [{lo}, {hi}]: {nees:?}"
    );
    assert!((mean - 12.0).abs() < 0.6, "mean NEES {mean}");
}

#[test]
fn ekf_gate_rejects_a_wrong_icp_result_and_keeps_the_state() {
    let cov = Matrix6::from_diagonal(&Vector6::new(4e-6, 4e-6, 4e-6, 1e-4, 1e-4, 1e-4));
    let mut f = PoseEkf::new(EkfParams::default());
    let truth = pose([0.05, -0.02, 0.6], [0.0, 1.0, 0.0], 20.0);
    let mut rng = SplitMix64(4);
    let l = cov.cholesky().unwrap().l();
    for k in 0..30 {
        let e = gauss6(&mut rng, &l);
        let z = Isometry3::from_parts(
            Translation3::from(truth.translation.vector + Vector3::new(e[0], e[1], e[2])),
            UnitQuaternion::from_scaled_axis(Vector3::new(e[3], e[4], e[5])) * truth.rotation,
        );
        let o = f.update(k as f64 / 30.0, &z, &cov).unwrap();
        assert!(
            k == 0 || matches!(o, UpdateOutcome::Accepted { .. }),
            "{k}: {o:?}"
        );
    }
    let before = f.pose().unwrap();
    let (dt, dr) = pose_error(&before, &truth);
    assert!(dt < 5e-3 && dr < 0.02, "{dt} {dr}");
    // ICP locked onto something 4 cm away: rejected, state only predicted.
    let wrong = pose([0.09, -0.02, 0.6], [0.0, 1.0, 0.0], 20.0);
    let o = f.update(1.0, &wrong, &cov).unwrap();
    assert!(
        matches!(o, UpdateOutcome::Rejected { mahalanobis2 } if mahalanobis2 > 22.46),
        "{o:?}"
    );
    assert_eq!(f.rejected_in_a_row(), 1);
    assert_eq!(f.state(), TrackState::Coasting);
    let (moved, _) = pose_error(&f.pose().unwrap(), &before);
    let (ve, _) = f.velocities();
    assert!(
        (moved - ve.norm() * (1.0 - 29.0 / 30.0)).abs() < 1e-9,
        "the wrong result must not move the estimate beyond the prediction: {moved}"
    );
    // A wrong rotation (30 degrees) is rejected too.
    let wrong_r = pose([0.05, -0.02, 0.6], [0.0, 1.0, 0.0], 50.0);
    assert!(matches!(
        f.update(1.01, &wrong_r, &cov).unwrap(),
        UpdateOutcome::Rejected { .. }
    ));
    // The truth again: accepted.
    assert!(matches!(
        f.update(1.02, &truth, &cov).unwrap(),
        UpdateOutcome::Accepted { .. }
    ));
    assert_eq!(f.state(), TrackState::Tracking);
    assert_eq!(f.rejected_in_a_row(), 0);
}

#[test]
fn ekf_coasts_through_missing_frames_then_is_lost_then_restarts() {
    // Constant velocity (0.1, 0, -0.05) m/s and 0.5 rad/s about z, measured
    // with small noise for 1 s; then no frames.
    let params = EkfParams {
        lost_after: 0.5,
        ..EkfParams::default()
    };
    let cov = Matrix6::from_diagonal(&Vector6::new(1e-8, 1e-8, 1e-8, 1e-8, 1e-8, 1e-8));
    let v = Vector3::new(0.1, 0.0, -0.05);
    let w = 0.5;
    let truth_at = |t: f64| {
        Isometry3::from_parts(
            Translation3::from(Vector3::new(0.0, 0.0, 0.8) + v * t),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), w * t),
        )
    };
    let mut f = PoseEkf::new(params);
    for k in 0..=30 {
        let t = k as f64 / 30.0;
        f.update(t, &truth_at(t), &cov).unwrap();
    }
    let (ve, we) = f.velocities();
    assert!(
        (ve - v).norm() < 1e-3 && (we - Vector3::new(0.0, 0.0, w)).norm() < 1e-2,
        "{ve} {we}"
    );
    let sigma_before = f.covariance()[(0, 0)];
    // Coasting: the prediction follows the constant-velocity closed form.
    f.predict(1.3).unwrap();
    assert_eq!(f.state(), TrackState::Coasting);
    let (dt, dr) = pose_error(&f.pose().unwrap(), &truth_at(1.3));
    assert!(dt < 1e-3 && dr < 5e-3, "{dt} {dr}");
    assert!(f.covariance()[(0, 0)] > sigma_before);
    f.predict(1.6).unwrap();
    assert_eq!(f.state(), TrackState::Lost);
    // Time cannot go back.
    assert!(matches!(f.predict(1.5), Err(EkfError::TimeWentBack { .. })));
    // A measurement after Lost re-initialises (no gating against a stale state).
    let far = pose([1.0, 1.0, 1.0], [1.0, 0.0, 0.0], 90.0);
    assert_eq!(
        f.update(2.0, &far, &cov).unwrap(),
        UpdateOutcome::Initialised
    );
    assert_eq!(f.state(), TrackState::Tracking);
    let (dt, _) = pose_error(&f.pose().unwrap(), &far);
    assert!(dt < 1e-12);
    assert!(matches!(
        f.update(2.1, &far, &Matrix6::zeros()),
        Err(EkfError::BadMeasurement(_))
    ));
}

#[test]
fn inverted_pose_covariance_matches_monte_carlo() {
    // object_from_camera with a known covariance; invert by sampling and
    // compare the empirical covariance of camera_from_object's perturbation
    // with the first-order formula.
    let a_from_b = pose([0.1, -0.3, 0.45], [0.3, 1.0, -0.2], 40.0);
    let sd = Vector6::new(1e-3, 2e-3, 1.5e-3, 3e-3, 1e-3, 2e-3);
    let mut cov = Matrix6::from_diagonal(&sd.component_mul(&sd));
    cov[(0, 4)] = 0.5 * sd[0] * sd[4];
    cov[(4, 0)] = cov[(0, 4)];
    let (b_from_a, cov_inv) = invert_pose_covariance(&a_from_b, &cov);
    let l = cov.cholesky().unwrap().l();
    let mut rng = SplitMix64(77);
    let n = 40000;
    let mut emp = Matrix6::zeros();
    for _ in 0..n {
        let e = gauss6(&mut rng, &l);
        let sample = Isometry3::from_parts(
            Translation3::from(a_from_b.translation.vector + Vector3::new(e[0], e[1], e[2])),
            UnitQuaternion::from_scaled_axis(Vector3::new(e[3], e[4], e[5])) * a_from_b.rotation,
        )
        .inverse();
        let dt = sample.translation.vector - b_from_a.translation.vector;
        let dr = (sample.rotation * b_from_a.rotation.inverse()).scaled_axis();
        let d = Vector6::new(dt.x, dt.y, dt.z, dr.x, dr.y, dr.z);
        emp += d * d.transpose() / n as f64;
    }
    for i in 0..6 {
        let rel = (emp[(i, i)] - cov_inv[(i, i)]).abs() / cov_inv[(i, i)];
        assert!(
            rel < 0.05,
            "diag {i}: {} vs {}",
            emp[(i, i)],
            cov_inv[(i, i)]
        );
    }
    let scale = cov_inv.diagonal().max();
    assert!(
        (emp - cov_inv).abs().max() < 0.05 * scale,
        "{emp}\n{cov_inv}"
    );
}

// ---------------------------------------------------------------- the icp CLI

/// A target box (no normals in the file: the CLI computes them), and a
/// source moved by `truth` (target_from_source), written as PLY files.
fn cli_clouds(dir: &std::path::Path, nan_rows: usize) -> (String, String, Isometry3<f64>) {
    let truth = pose([0.006, -0.004, 0.003], [0.2, 0.3, 1.0], 4.0);
    let mut target = box_three_faces([0.05, 0.03, 0.02], 0.002, [1.0, 0.0, 0.0]);
    target.normals = None;
    let mut source =
        box_three_faces([0.05, 0.03, 0.02], 0.0023, [1.0, 0.0, 0.0]).transformed(&truth.inverse());
    source.normals = None;
    for k in 0..nan_rows {
        source.points[k * 7] = [f32::NAN, 0.0, f32::NAN];
    }
    let (s, t) = (dir.join("source.ply"), dir.join("target.ply"));
    write_ply(&s, &source, PlyFormat::BinaryLittleEndian).unwrap();
    write_ply(&t, &target, PlyFormat::Ascii).unwrap();
    (s.display().to_string(), t.display().to_string(), truth)
}

fn pose_of(j: &serde_json::Value) -> Isometry3<f64> {
    let t = &j["translation"];
    let q = &j["quaternion_xyzw"];
    let f = |v: &serde_json::Value| v.as_f64().unwrap();
    Isometry3::from_parts(
        Translation3::new(f(&t[0]), f(&t[1]), f(&t[2])),
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            f(&q[3]),
            f(&q[0]),
            f(&q[1]),
            f(&q[2]),
        )),
    )
}

#[test]
fn cli_icp_computes_missing_normals_and_counts_nan_points() {
    let dir = tempfile::tempdir().unwrap();
    let (s, t, truth) = cli_clouds(dir.path(), 5);
    let o = aerograsp(&[
        "icp",
        &s,
        &t,
        "--max-distance",
        "0.02",
        "--normal-cos",
        "0.9",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json(&o);
    assert_eq!(j["source_nan_dropped"], 5);
    assert_eq!(j["target_nan_dropped"], 0);
    assert_eq!(j["target_normals_computed"], true);
    assert_eq!(j["source_normals_computed"], true);
    let (dt, dr) = pose_error(&pose_of(&j), &truth);
    assert!(dt < 1e-4 && dr < 1e-3, "{dt} m {dr} rad: {j}");
    for f in [
        "iterations",
        "inliers",
        "fitness",
        "inlier_rmse_m",
        "covariance_txyz_rxyz",
        "seconds",
        "rejected",
    ] {
        assert!(!j[f].is_null(), "missing {f}");
    }
    // The warm start: --init at the truth converges in few iterations.
    let q = truth.rotation.coords;
    let init = format!(
        "{},{},{},{},{},{},{}",
        truth.translation.x, truth.translation.y, truth.translation.z, q.x, q.y, q.z, q.w
    );
    let o = aerograsp(&["icp", &s, &t, "--init", &init, "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (dt, _) = pose_error(&pose_of(&json(&o)), &truth);
    assert!(dt < 1e-4);
    // Human output names the NaN drop on stderr.
    let o = aerograsp(&["icp", &s, &t]);
    assert!(o.status.success());
    assert!(stderr(&o).contains("dropped 5 points"), "{}", stderr(&o));
}

#[test]
fn cli_icp_bad_inputs_exit_2_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let (s, t, _) = cli_clouds(dir.path(), 0);
    let empty = dir.path().join("empty.ply");
    std::fs::write(&empty, "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n").unwrap();
    let all_nan = dir.path().join("nan.ply");
    std::fs::write(&all_nan, "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\nnan 0 0\n0 nan 0\n").unwrap();
    let garbage = dir.path().join("garbage.ply");
    std::fs::write(&garbage, "not a ply at all\n").unwrap();
    let bare = dir.path().join("bare.ply");
    std::fs::write(&bare, "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n0.01 0 0\n0 0.01 0\n").unwrap();
    let b = bare.display().to_string();
    let e = empty.display().to_string();
    let n = all_nan.display().to_string();
    let g = garbage.display().to_string();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["icp", &e, &t], "empty point cloud"),
        (vec!["icp", &s, &n], "NaN"),
        (vec!["icp", &g, &t], "garbage.ply"),
        (vec!["icp", &s, "/nonexistent/x.ply"], "x.ply"),
        (vec!["icp", &s, &t, "--init", "0,0,0,0,0,0,2"], "norm"),
        (vec!["icp", &s, &t, "--init", "0,0,0,1"], "7"),
        (vec!["icp", &s, &t, "--max-distance=-1"], "max distance"),
        (vec!["icp", &b, &t, "--color-l1", "0.3"], "colour"),
        (vec!["icp", &s, &t, "--normal-cos", "2"], "normal cosine"),
    ];
    for (args, needle) in cases {
        let o = aerograsp(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        let err = stderr(&o);
        assert_eq!(
            err.trim_end().lines().count(),
            1,
            "{args:?}: one line, got {err}"
        );
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"));
    }
}

// ---------------------------------------------------------------- the loop

#[test]
fn tracking_loop_follows_a_moving_ycb_object() {
    // The paper's loop on a simulated moving drill: each frame, the model's
    // part visible at the filter's prediction is the target, the noisy crop
    // (with outliers) the source, ICP is seeded with the prediction, and
    // its inverted result and covariance update the filter. The position
    // error against the truth must stay well under the paper's 2 cm RMSE
    // (measured: 0.25 mm, 30 of 30 updates accepted; asserted: < 5 mm).
    let (mesh, _) = mesh::load(&ycb_mesh("ycb_035_power_drill.stl"), Units::Metres).unwrap();
    let model = sample_surface(&mesh, 20000, 1, ycb_colour).unwrap();
    let scene0 = make_scene(&mesh, 4000, 0.002, 0.2, 500, false);
    let start = scene0.camera_from_object;
    let v = Vector3::new(0.05, -0.02, 0.03); // m/s in the camera frame
    let w = Vector3::new(0.0, 0.3, 0.1); // rad/s
    let truth_at = |t: f64| {
        let r = UnitQuaternion::from_scaled_axis(w * t);
        let c = start * Point3::from(scene0.centroid_in_object);
        // Rotate about the visible centroid, translate at v.
        Isometry3::from_parts(Translation3::from(c.coords + v * t), r)
            * Isometry3::from_parts(Translation3::from(-c.coords), UnitQuaternion::identity())
            * start
    };
    let mut f = PoseEkf::new(EkfParams::default());
    let params = IcpParams {
        max_distance: 0.02,
        ..ycb_params()
    };
    let dt = 1.0 / 30.0;
    let mut sq = 0.0;
    let mut n = 0;
    let mut accepted = 0;
    let mut rng = SplitMix64(99);
    let mut predicted = start; // the first frame is seeded with the truth
    for k in 0..30 {
        let t = k as f64 * dt;
        let truth = truth_at(t);
        // The crop at this frame (the object moved: regenerate the scene).
        let scene = make_scene_at(&mesh, &truth, 4000, 0.002, 0.2, 600 + k, &mut rng, false).cloud;
        if k > 0 {
            f.predict(t).unwrap();
            predicted = f.pose().unwrap();
        }
        let visible = visible_part(&model, &camera(), &predicted, 2.0 * model.spacing);
        let target = IcpTarget::new(visible).unwrap();
        let r = register(&scene, &target, &predicted.inverse(), &params).unwrap();
        let (camera_from_object, cov) =
            invert_pose_covariance(&r.target_from_source, &r.covariance);
        // ICP's sigma^2 H^-1 ignores correlated errors; floor it at 1 mm / 0.5 deg.
        let mut cov = cov;
        for i in 0..3 {
            cov[(i, i)] = cov[(i, i)].max(1e-6);
            cov[(i + 3, i + 3)] = cov[(i + 3, i + 3)].max(0.0087f64.powi(2));
        }
        let o = f.update(t, &camera_from_object, &cov).unwrap();
        accepted += matches!(
            o,
            UpdateOutcome::Accepted { .. } | UpdateOutcome::Initialised
        ) as usize;
        let (dp, _) = pose_error(&f.pose().unwrap(), &truth);
        sq += dp * dp;
        n += 1;
    }
    let rmse = (sq / n as f64).sqrt();
    println!(
        "tracking: position RMSE {:.2} mm, {accepted}/30 accepted, velocity {:?}",
        rmse * 1e3,
        f.velocities()
    );
    assert!(rmse < 0.005, "RMSE {rmse} m");
    assert!(accepted >= 27, "{accepted}/30");
    let (ve, _) = f.velocities();
    assert!((ve - v).norm() < 0.05, "{ve} vs {v}");
}

/// `perception::tracker` driven live by the simulator (`sim::Scene::frame`,
/// no bag), as a mission calls it; scored against the scene's true
/// `camera_from_object`.
mod tracker {
    use aerograsp::mesh::{self, Units};
    use aerograsp::perception::cloud::{CameraInfo, DepthImage, PixelBox};
    use aerograsp::perception::ekf::TrackState;
    use aerograsp::perception::tracker::{
        Measurement, RegionSource, RgbdFrame, Tracker, TrackerError, TrackerParams,
    };
    use aerograsp::sim::motion::ObjectTrajectory;
    use aerograsp::sim::Scene;
    use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

    use crate::util::ycb_mesh;

    fn drill_scene(radius: f64) -> (Scene, Tracker) {
        let (m, rep) = mesh::load(&ycb_mesh("ycb_035_power_drill.stl"), Units::Metres).unwrap();
        let object = ObjectTrajectory::Circle {
            center: Point3::new(1.1, 0.0, 1.45),
            radius,
            period_s: 4.0,
            rotation: UnitQuaternion::identity(),
        };
        let mut scene = Scene::new(m.clone(), object);
        scene.closed_mesh = rep.watertight;
        scene.hover.amplitude_m = 0.05;
        scene.hover.frequency_hz = 1.0;
        scene.seed = 5;
        let i = scene.intrinsics;
        let cam = CameraInfo::pinhole(i.width, i.height, i.fx, i.fy, i.cx, i.cy);
        let tracker = Tracker::from_mesh(&m, cam, TrackerParams::default()).unwrap();
        (scene, tracker)
    }

    fn errors(e: &Isometry3<f64>, g: &Isometry3<f64>) -> (f64, f64) {
        (
            (e.translation.vector - g.translation.vector).norm(),
            (g.rotation.inverse() * e.rotation).angle().to_degrees(),
        )
    }

    #[test]
    fn tracker_follows_a_moving_drill_under_sway_from_live_frames() {
        let (scene, mut tracker) = drill_scene(0.15);
        // Seeded 1 cm and 3 degrees off the truth.
        let g0 = scene.camera_from_object(0.0);
        tracker.init(
            Isometry3::translation(0.01, -0.005, 0.005)
                * g0
                * UnitQuaternion::from_scaled_axis(Vector3::y() * 3f64.to_radians()),
        );
        let (mut sq_p, mut sq_r, mut n, mut ignored) = (0.0, 0.0, 0, 0);
        for k in 0..45u64 {
            let t = k as f64 / 30.0;
            let f = scene.frame(t, k);
            let frame = f.rgbd(None);
            // Every 5th frame a "detector" box in the far corner, on nothing.
            let hint = (k % 5 == 4).then_some(PixelBox {
                u_min: 0.0,
                v_min: 0.0,
                u_max: 40.0,
                v_max: 40.0,
            });
            let out = tracker.step(&frame, hint).unwrap();
            if hint.is_some() {
                assert!(out.hint_ignored, "frame {k}");
                assert_eq!(out.region_source, RegionSource::Projected);
                ignored += 1;
            }
            assert_eq!(
                out.state,
                TrackState::Tracking,
                "frame {k}: {:?} {:?}",
                out.measurement,
                out.region
            );
            if k >= 3 {
                let (p, r) = errors(&out.estimate.unwrap(), &f.camera_from_object);
                sq_p += p * p;
                sq_r += r * r;
                n += 1;
            }
        }
        let (rp, rr) = ((sq_p / n as f64).sqrt(), (sq_r / n as f64).sqrt());
        assert!(rp < 0.005, "position RMSE {rp} m");
        assert!(rr < 2.0, "rotation RMSE {rr} deg");
        assert_eq!(ignored, 9);
    }

    /// Position and rotation RMSE of a static drill under 5 cm / 1 Hz sway
    /// over 60 frames (from the 3rd), with or without the camera's pose.
    fn static_drill_under_sway(with_reference: bool) -> (f64, f64) {
        let (mut scene, mut tracker) = drill_scene(0.15);
        scene.object = ObjectTrajectory::Static(Isometry3::translation(1.1, 0.0, 1.45));
        tracker.init(scene.camera_from_object(0.0));
        let (mut sq_p, mut sq_r, mut n) = (0.0, 0.0, 0);
        for k in 0..60u64 {
            let t = k as f64 / 30.0;
            let f = scene.frame(t, k);
            let frame = f.rgbd(with_reference.then(|| scene.world_from_camera(t)));
            let out = tracker.step(&frame, None).unwrap();
            assert_eq!(out.state, TrackState::Tracking, "frame {k}");
            if k >= 3 {
                let (p, r) = errors(&out.estimate.unwrap(), &f.camera_from_object);
                sq_p += p * p;
                sq_r += r * r;
                n += 1;
            }
        }
        ((sq_p / n as f64).sqrt(), (sq_r / n as f64).sqrt())
    }

    #[test]
    fn tracker_with_the_camera_pose_filters_in_the_world_and_stays_on_the_truth() {
        let (p_cam, r_cam) = static_drill_under_sway(false);
        let (p_world, r_world) = static_drill_under_sway(true);
        assert!(
            p_world < 0.005 && r_world < 2.0,
            "{p_world} m {r_world} deg"
        );
        assert!(p_cam < 0.005 && r_cam < 2.0, "{p_cam} m {r_cam} deg");
        // A still object in a still frame: the filter averages instead of
        // chasing the sway.
        assert!(p_world < p_cam, "world {p_world} m, camera {p_cam} m");
    }

    #[test]
    fn tracker_reacquires_from_a_box_after_the_object_leaves_the_view() {
        // A 0.45 m circle at 1 m leaves the view and comes back. Seeded once
        // at the start; afterwards only a box around the object while it is
        // in view (a perfect detector: the model's box at the true pose).
        let (scene, mut tracker) = drill_scene(0.45);
        tracker.init(scene.camera_from_object(0.0));
        let (mut lost, mut reacq) = (0, 0);
        let mut after: Vec<f64> = vec![];
        let mut since: Option<usize> = None;
        for k in 0..120u64 {
            let t = k as f64 / 30.0;
            let f = scene.frame(t, k);
            let frame = f.rgbd(None);
            let hint = if f.object_pixels > 500 {
                tracker.projected_box(&f.camera_from_object).map(|b| b.0)
            } else {
                None
            };
            let out = tracker.step(&frame, hint).unwrap();
            lost += out.became_lost as usize;
            if out.reacquired {
                reacq += 1;
                since = Some(0);
            }
            // From the 5th frame after a re-acquisition until the track
            // next stops Tracking.
            if out.state != TrackState::Tracking {
                since = None;
            }
            if let (Some(s), Some(e)) = (since.as_mut(), out.estimate) {
                if *s >= 5 {
                    after.push(errors(&e, &f.camera_from_object).0);
                }
                *s += 1;
            }
        }
        assert!(lost >= 1, "never lost");
        // The last episode may still be out of view when the sequence ends.
        assert!(
            reacq >= 1 && reacq + 1 >= lost,
            "re-acquired {reacq} of {lost}"
        );
        assert!(
            after.len() >= 10,
            "{} frames after re-acquisition",
            after.len()
        );
        let rmse = (after.iter().map(|x| x * x).sum::<f64>() / after.len() as f64).sqrt();
        assert!(rmse < 0.01, "RMSE after re-acquisition {rmse} m");
    }

    #[test]
    fn tracker_refuses_images_of_the_wrong_size_and_time_going_back() {
        let (scene, mut tracker) = drill_scene(0.0);
        let f = scene.frame(0.0, 0);
        let short = vec![0u16; 10];
        let e = tracker
            .step(
                &RgbdFrame {
                    t: 0.0,
                    depth: DepthImage::Millimetres(&short),
                    rgb: None,
                    world_from_camera: None,
                },
                None,
            )
            .unwrap_err();
        assert!(
            matches!(e, TrackerError::ImageSize { what: "depth", .. }),
            "{e}"
        );
        assert_eq!(e.to_string().lines().count(), 1);
        let frame = |t| RgbdFrame {
            t,
            depth: DepthImage::Millimetres(&f.depth_mm),
            rgb: Some(&f.rgb[..30]),
            world_from_camera: None,
        };
        assert!(matches!(
            tracker.step(&frame(0.0), None),
            Err(TrackerError::ImageSize { what: "rgb", .. })
        ));
        tracker.init(scene.camera_from_object(0.0));
        let ok = RgbdFrame {
            t: 1.0,
            depth: DepthImage::Millimetres(&f.depth_mm),
            rgb: Some(&f.rgb),
            world_from_camera: None,
        };
        assert_eq!(tracker.step(&ok, None).unwrap().state, TrackState::Tracking);
        let back = RgbdFrame { t: 0.5, ..ok };
        assert!(matches!(
            tracker.step(&back, None),
            Err(TrackerError::Time(_))
        ));
        let with_ref = RgbdFrame {
            t: 1.1,
            world_from_camera: Some(Isometry3::identity()),
            ..ok
        };
        let e = tracker.step(&with_ref, None).unwrap_err();
        assert!(matches!(e, TrackerError::MixedReference), "{e}");
    }

    /// A still object (`mesh`, a file in datasets/) `distance` metres in front of
    /// the hover camera, swaying `sway` metres at 1 Hz, noise seed `seed`,
    /// and a tracker of its mesh with `params`.
    fn still_object(
        mesh: &str,
        distance: f64,
        sway: f64,
        seed: u64,
        params: TrackerParams,
    ) -> (Scene, Tracker) {
        let (m, rep) = mesh::load(&ycb_mesh(mesh), Units::Metres).unwrap();
        let probe = Scene::new(m.clone(), ObjectTrajectory::Static(Isometry3::identity()));
        let at = probe.world_from_camera(0.0) * Point3::new(0.0, 0.0, distance);
        let mut scene = Scene::new(
            m.clone(),
            ObjectTrajectory::Static(Isometry3::translation(at.x, at.y, at.z)),
        );
        scene.closed_mesh = rep.watertight;
        scene.hover.amplitude_m = sway;
        scene.hover.frequency_hz = 1.0;
        scene.seed = seed;
        let i = scene.intrinsics;
        let cam = CameraInfo::pinhole(i.width, i.height, i.fx, i.fy, i.cx, i.cy);
        let tracker = Tracker::from_mesh(&m, cam, params).unwrap();
        (scene, tracker)
    }

    /// The mug 2.5 m away under the 5 cm sway.
    fn far_mug(params: TrackerParams) -> (Scene, Tracker) {
        still_object("ycb_025_mug.stl", 2.5, 0.05, 7, params)
    }

    #[test]
    fn refinement_fixes_a_far_mug_across_the_line_of_sight_from_a_shifted_seed() {
        // Seeded 5 mm across the line of sight and 2 mm along it, each
        // frame on its own (no ICP, no filter): the outline (a pixel is
        // 4 mm at 2.5 m; about 75 outline pixels, 330 with depth) and the
        // depths along the rays bring the pose back towards the truth
        // (measured 2.8 mm RMS across, single frames).
        use aerograsp::perception::icp::Held;
        use aerograsp::perception::refine::{refine, RefineMesh, RefineParams};
        let (scene, tracker) = far_mug(TrackerParams::default());
        let m = &RefineMesh::new(scene.mesh.clone());
        let (mut lateral, mut along, mut n) = (0.0, 0.0, 0);
        for k in 0..12u64 {
            let f = scene.frame(k as f64 / 30.0, k);
            let truth = f.camera_from_object;
            let seed = Isometry3::translation(0.004, -0.003, 0.002) * truth;
            let (b, _, _) = tracker
                .projected_box(&seed)
                .unwrap_or_else(|| panic!("{seed}"));
            let r = refine(
                m,
                tracker.camera(),
                DepthImage::Millimetres(&f.depth_mm),
                &b,
                &seed,
                // The turn about the mug's axis (object z), which nothing
                // shows with the handle hidden, held as the tracker would.
                &[Held::Turn(Vector3::z())],
                &RefineParams::default(),
            )
            .unwrap();
            assert!(r.contour_residuals >= 40, "{}", r.contour_residuals);
            let d = r.camera_from_object.translation.vector - truth.translation.vector;
            lateral += d.x * d.x + d.y * d.y;
            along += d.z * d.z;
            n += 1;
        }
        let (lateral, along) = ((lateral / n as f64).sqrt(), (along / n as f64).sqrt());
        assert!(
            lateral < 0.003,
            "across the line of sight {lateral} m (seed 5 mm)"
        );
        assert!(along < 0.004, "along the line of sight {along} m");
    }

    #[test]
    fn refinement_of_a_near_drill_on_every_third_pixel_lands_where_every_pixel_does() {
        // The drill at 0.5 m, lying across the view, fills a 335 x 122
        // pixel window (the default reads it on every 2nd pixel). Read on
        // every 3rd (at most 10 000 samples) and on every pixel, from a
        // seed 4 mm and 1.5 deg off, both land within 1.5 mm / 1 deg of the
        // scene's truth, and within 1 mm of each other.
        use aerograsp::perception::refine::{refine, RefineMesh, RefineParams};
        let (scene, tracker) = still_object(
            "ycb_035_power_drill.stl",
            0.5,
            0.0,
            3,
            TrackerParams::default(),
        );
        let (m, cam) = (&RefineMesh::new(scene.mesh.clone()), tracker.camera());
        let third = RefineParams {
            max_window_pixels: 10_000,
            ..RefineParams::default()
        };
        let every = RefineParams {
            max_window_pixels: usize::MAX,
            ..RefineParams::default()
        };
        for k in 0..4u64 {
            let f = scene.frame(k as f64 / 30.0, k);
            let truth = f.camera_from_object;
            let seed = Isometry3::translation(0.003, -0.002, 0.002)
                * truth
                * UnitQuaternion::from_scaled_axis(Vector3::x() * 1.5f64.to_radians());
            let (b, _, _) = tracker.projected_box(&seed).unwrap();
            // The window: the box and 8 pixels on each side.
            let window = (b.u_max - b.u_min + 17.0) * (b.v_max - b.v_min + 17.0);
            assert!(window > 4.0 * 10_000.0, "{b:?}");
            let run = |p: &RefineParams| {
                let depth = DepthImage::Millimetres(&f.depth_mm);
                refine(m, cam, depth, &b, &seed, &[], p)
                    .unwrap()
                    .camera_from_object
            };
            let (sampled, full) = (run(&third), run(&every));
            for r in [&sampled, &full] {
                let (p, a) = errors(r, &truth);
                assert!(p < 0.0015 && a < 1.0, "frame {k}: {p} m {a} deg");
            }
            let gap = (sampled.translation.vector - full.translation.vector).norm();
            assert!(gap < 0.001, "frame {k}: {gap} m apart");
        }
    }

    #[test]
    fn the_tracker_meets_5mm_and_2deg_on_a_far_mug_with_refinement_and_misses_without() {
        // The mug at 2.5 m in the camera frame of a swaying UAV: the ICP
        // alone is off across the line of sight (the depth error is 26 mm
        // per pixel, as large as the mug's curvature); refined against the
        // rendered mesh, the bounds hold against the scene's truth
        // (measured 2.5 mm / 1.7 deg, against 10.7 mm / 7.3 deg).
        let run = |params: TrackerParams| {
            let (scene, mut tracker) = far_mug(params);
            tracker.init(scene.camera_from_object(0.0));
            let (mut sq_p, mut sq_r, mut n) = (0.0, 0.0, 0);
            for k in 0..60u64 {
                let f = scene.frame(k as f64 / 30.0, k);
                let out = tracker.step(&f.rgbd(None), None).unwrap();
                if let Some(e) = out.estimate {
                    let (p, r) = errors(&e, &f.camera_from_object);
                    sq_p += p * p;
                    sq_r += r * r;
                    n += 1;
                }
            }
            assert!(n >= 57, "{n} of 60 frames with an estimate");
            ((sq_p / n as f64).sqrt(), (sq_r / n as f64).sqrt())
        };
        // Degeneracy-aware, as pose-replay runs it: the turn about the
        // mug's axis is held.
        let mut held = TrackerParams::default();
        held.icp.degenerate_ratio = 0.035;
        let (p, r) = run(held);
        let (p_icp, r_icp) = run(TrackerParams {
            refine: None,
            ..held
        });
        assert!(p < 0.005 && r < 2.0, "refined {p} m {r} deg");
        assert!(
            p < 0.75 * p_icp,
            "refined {p} m, ICP alone {p_icp} m ({r_icp} deg)"
        );
    }

    #[test]
    fn with_every_icp_fit_refused_the_refinement_from_the_seed_tracks_a_drill_at_2m() {
        // The ICP's fits are all refused (fitness can never reach 1.1): each
        // frame's measurement is then the refinement from the filter's
        // prediction alone. It keeps the drill at 2 m under the 5 cm sway
        // within the bounds against the scene's truth (measured
        // 1.66 mm / 0.61 deg).
        let params = TrackerParams {
            min_fitness: 1.1,
            ..TrackerParams::default()
        };
        let (scene, mut tracker) = still_object("ycb_035_power_drill.stl", 2.0, 0.05, 4, params);
        tracker.init(scene.camera_from_object(0.0));
        let (mut sq_p, mut sq_r, mut n) = (0.0, 0.0, 0);
        for k in 0..60u64 {
            let f = scene.frame(k as f64 / 30.0, k);
            let out = tracker.step(&f.rgbd(None), None).unwrap();
            assert!(
                matches!(out.measurement, Measurement::RefinedFromSeed { .. }),
                "frame {k}: {:?}",
                out.measurement
            );
            let (p, r) = errors(&out.estimate.unwrap(), &f.camera_from_object);
            sq_p += p * p;
            sq_r += r * r;
            n += 1;
        }
        let (p, r) = ((sq_p / n as f64).sqrt(), (sq_r / n as f64).sqrt());
        assert!(p < 0.005 && r < 2.0, "{p} m {r} deg");
    }
}

/// Degeneracy-aware ICP on a closed form: the side of a cylinder (the
/// mug's radius, 40 mm, its axis z through (-20.7, 17.3) mm), seen on its
/// front half over the middle 60 of its 100 mm, with 0.5 mm of noise
/// along the normals. A turn about the axis and a slide along it are
/// unobservable; an offset across it is not. Seeded 15 deg turned, 3 mm
/// slid and (4, 2) mm off, the held registration must undo the offset and
/// nothing else: the result is the truth turned and slid exactly as the
/// seed was, with both motions held.
#[test]
fn held_icp_keeps_a_cylinders_turn_and_slide_at_the_seed_and_fixes_the_offset() {
    let (ax, ay, r) = (-0.0207, 0.0173, 0.040);
    let mut rng = SplitMix64(41);
    let mut target = PointCloud::default();
    let mut source_obj = Vec::new();
    for i in 0..200 {
        for j in 0..100 {
            let phi = i as f64 / 200.0 * 2.0 * PI;
            let z = -0.05 + j as f64 * 0.001;
            let n = Vector3::new(phi.cos(), phi.sin(), 0.0);
            let p = Vector3::new(ax, ay, z) + r * n;
            target.points.push(f32v(p));
            target.normals.get_or_insert_with(Vec::new).push(f32v(n));
            // The camera looks from +x: the front half, middle 60 mm.
            if phi.cos() > 0.0 && z.abs() <= 0.03 && (i + j) % 2 == 0 {
                source_obj.push(p + n * (0.0005 * (2.0 * rng.uniform() - 1.0) * 3f64.sqrt()));
            }
        }
    }
    // object_from_camera: the camera 0.9 m out on +x, turned to face the object.
    let truth = pose([0.9, 0.05, 0.1], [0.2, 1.0, 0.1], 80.0);
    let camera_from_object = truth.inverse();
    let source = PointCloud {
        points: source_obj
            .iter()
            .map(|p| f32v((camera_from_object * Point3::from(*p)).coords))
            .collect(),
        normals: None,
        colors: None,
    };
    let turn = {
        let c = Vector3::new(ax, ay, 0.0);
        let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 15f64.to_radians());
        Isometry3::from_parts(Translation3::from(c - q * c), q)
    };
    let slide = pose([0.0, 0.0, 0.003], [0.0, 0.0, 1.0], 0.0);
    let offset = pose([0.004, 0.002, 0.0], [0.0, 0.0, 1.0], 0.0);
    let init = turn * slide * offset * truth;
    let target = IcpTarget::new(target).unwrap();
    let params = IcpParams {
        max_distance: 0.02,
        min_distance: 0.003,
        degenerate_ratio: 0.035,
        ..IcpParams::default()
    };
    let held = register(&source, &target, &init, &params).unwrap();
    assert_eq!(held.held.len(), 2, "{held:?}");
    // Compared as the tracker reports it, the object in the camera frame.
    let expected = (turn * slide * truth).inverse();
    let (dt, dr) = pose_error(&held.target_from_source.inverse(), &expected);
    assert!(
        dt < 2e-4 && dr.to_degrees() < 0.15,
        "{} mm {} deg: {:?}",
        dt * 1e3,
        dr.to_degrees(),
        held.held
    );
    assert!(
        matches!(held.held[0], Held::Turn(u) if u.z.abs() > 0.999),
        "{:?}",
        held.held
    );
    assert!(
        matches!(held.held[1], Held::Slide(s) if s.z.abs() > 0.999),
        "{:?}",
        held.held
    );
    // The seed itself is off by the offset: the held result moved.
    let (dt0, _) = pose_error(&init.inverse(), &expected);
    assert!(dt0 > 4e-3, "{dt0}");
}

/// `hold_rate`: a turn measured at 0.3 rad/s about z for 2 s gives the
/// filter that rate; holding the z rate at 0 (sigma 1e-4 rad/s) takes it
/// out, leaves the x and y rates (0 and 0.1 rad/s here) where they were,
/// and shrinks the z rate's variance to about sigma^2.
#[test]
fn ekf_hold_rate_zeroes_the_held_component_and_only_it() {
    let mut f = PoseEkf::new(EkfParams::default());
    let cov = nalgebra::Matrix6::<f64>::identity() * 1e-6;
    for k in 0..=60 {
        let t = k as f64 / 30.0;
        let q = UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.1 * t, 0.3 * t));
        let m = Isometry3::from_parts(Translation3::new(0.0, 0.0, 1.0), q);
        f.update(t, &m, &cov).unwrap();
    }
    let (_, w) = f.velocities();
    assert!(
        (w.z - 0.3).abs() < 0.01 && (w.y - 0.1).abs() < 0.01,
        "{w:?}"
    );
    f.hold_rate(&Vector3::z(), true, 1e-4);
    let (_, w2) = f.velocities();
    assert!(w2.z.abs() < 1e-3, "{w2:?}");
    assert!(
        (w2.x - w.x).abs() < 1e-3 && (w2.y - w.y).abs() < 1e-3,
        "{w:?} -> {w2:?}"
    );
    assert!(
        f.covariance()[(11, 11)] < 2e-8,
        "{}",
        f.covariance()[(11, 11)]
    );
    // Sigma <= 0 or NaN: nothing changes.
    let before = f.clone();
    f.hold_rate(&Vector3::x(), true, 0.0);
    f.hold_rate(&Vector3::x(), false, f64::NAN);
    assert_eq!(f.velocities(), before.velocities());
}

/// Line-of-sight correspondences against Euclidean ones on the real drill
/// at 2 m, seen with noise along the camera's rays (6 mm: the D435's
/// 16.5 mm at 2 m pooled over 3 x 3 pixels), registered from the truth
/// with the tracker's gates at 2 m, 24 poses. A Euclidean nearest
/// neighbour pairs a point pushed behind the surface with the nearest side
/// wall: the pull turns the estimate away from the truth it started at.
#[test]
fn ray_scaled_correspondences_stay_at_the_truth_where_euclidean_ones_drift() {
    let (mesh, _) = mesh::load(&ycb_mesh("ycb_035_power_drill.stl"), Units::Metres).unwrap();
    let model = sample_surface(&mesh, 4000, 1, |_| [0.5, 0.5, 0.5]).unwrap();
    let dense = sample_surface(&mesh, 40000, 2, |_| [0.5, 0.5, 0.5]).unwrap();
    let cam = camera();
    let params = |ray_scale| IcpParams {
        max_distance: 0.16,
        min_distance: 0.016,
        distance_shrink: 0.7,
        ray_scale,
        ..IcpParams::default()
    };
    let (mut euclid, mut ray) = (Vec::new(), Vec::new());
    for k in 0..24u64 {
        let mut rng = SplitMix64(40 + k);
        let axis = [
            rng.uniform() - 0.5,
            rng.uniform() - 0.5,
            rng.uniform() - 0.5,
        ];
        let camera_from_object = pose([0.0, 0.0, 2.0], axis, 180.0 * rng.uniform());
        // About 250 scene points (a pooled crop's count), each moved along
        // its ray by N(0, 6 mm).
        let seen = visible_part(&dense, &cam, &camera_from_object, 2.0 * dense.spacing);
        let step = (seen.len() / 250).max(1);
        let mut scene = PointCloud::default();
        for p in seen.points.iter().step_by(step) {
            let c = camera_from_object * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            let (a, b) = (rng.uniform().max(1e-12), rng.uniform());
            let e = 0.006 * (-2.0 * a.ln()).sqrt() * (2.0 * PI * b).cos();
            let q = c.coords * (1.0 + e / c.coords.norm());
            scene.points.push([q.x as f32, q.y as f32, q.z as f32]);
        }
        let target = IcpTarget::new(visible_part(
            &model,
            &cam,
            &camera_from_object,
            2.0 * model.spacing,
        ))
        .unwrap();
        let truth = camera_from_object.inverse();
        for (s, out) in [(1.0, &mut euclid), (0.5, &mut ray)] {
            let r = register(&scene, &target, &truth, &params(s)).unwrap();
            let (_, dr) = pose_error(&r.target_from_source.inverse(), &camera_from_object);
            out.push(dr.to_degrees());
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    println!("rotation error (deg), Euclidean {euclid:?}, ray-scaled {ray:?}");
    // Measured: 1.98 deg mean against 2.76, better in 20 of 24 poses. Were
    // the two alike, 16 or more of 24 would happen 3 % of the time.
    let better = ray.iter().zip(&euclid).filter(|(r, e)| r < e).count();
    assert!(better >= 16, "{better}/24: {ray:?} vs {euclid:?}");
    assert!(mean(&ray) < 0.85 * mean(&euclid), "{ray:?} vs {euclid:?}");
}
