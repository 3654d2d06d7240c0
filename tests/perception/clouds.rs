//! Clouds: pixels back-projected by hand, the distortion round trip,
//! crops, pooling, voxels, normals, PLY round trips.

#[allow(unused_imports)]
use super::*;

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
pub(super) fn z_stats(c: &PointCloud) -> (f64, f64) {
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
