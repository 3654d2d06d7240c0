//! Criterion benchmarks of the perception hot steps on the real YCB pitcher:
//! a 20,000-point registration (16,000 visible-side points with 2 mm noise
//! plus 4,000 outliers, onto a 20,000-sample model, from 8 degrees and
//! 10 mm off, the peer harness's case) with the closest-point grid and
//! with the exact cell index; preparing each; PCA normals of 20,000 points;
//! the visible part of the model; a 640x480 depth image to a cloud; the
//! projective refinement of the real YCB mug (an open scan, so both sides
//! are drawn) 0.5 and 2.5 m and of the pitcher (closed: back faces culled)
//! 2.5 m in front of a simulated D435, from 3 mm and 1 degree off, and one
//! render of its window (the refinement's inner step).
//! Threads: all cores (`RAYON_NUM_THREADS` to change).
use std::f64::consts::PI;
use std::path::PathBuf;

use aerograsp::mesh::{self, Units};
use aerograsp::perception::cloud::{
    depth_to_cloud, estimate_normals, CameraInfo, Crop, DepthImage, PixelBox, PointCloud,
};
use aerograsp::perception::icp::{register, IcpParams, IcpTarget};
use aerograsp::perception::model::{sample_surface, visible_part, SplitMix64};
use aerograsp::perception::refine::{refine, RefineMesh, RefineParams};
use aerograsp::sim::motion::ObjectTrajectory;
use aerograsp::sim::render::{render_depth_vertices, vertices_in_camera};
use aerograsp::sim::Scene;
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

fn colour(p: &Point3<f64>) -> [f32; 3] {
    let per = [0.060, 0.050, 0.040];
    [0, 1, 2].map(|k| (0.5 + 0.5 * (2.0 * PI * p[k] / per[k] + k as f64).sin()) as f32)
}

fn bench(c: &mut Criterion) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("datasets/ycb_019_pitcher_base.stl");
    let Ok((mesh, _)) = mesh::load(&path, Units::Metres) else {
        return;
    };
    let Ok(model) = sample_surface(&mesh, 20000, 1, colour) else {
        return;
    };
    let cam = CameraInfo::pinhole(640, 480, 615.0, 615.0, 320.0, 240.0);
    let (lo, hi) = mesh.aabb();
    let centre = (lo.coords + hi.coords) / 2.0;
    let rot = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 2.2);
    let camera_from_object = Isometry3::from_parts(
        Translation3::from(Vector3::new(0.0, 0.0, 0.45) - rot * centre),
        rot,
    );
    // Scene: 16,000 visible points (independent samples), noise, outliers.
    let Ok(dense) = sample_surface(&mesh, 100_000, 2, colour) else {
        return;
    };
    let vis = visible_part(&dense, &cam, &camera_from_object, 2.0 * dense.spacing);
    let mut rng = SplitMix64(3);
    let mut scene = PointCloud::default();
    let mut colors = Vec::new();
    let step = (vis.len() / 16000).max(1);
    for (p, col) in vis
        .points
        .iter()
        .zip(vis.colors.iter().flatten())
        .step_by(step)
        .take(16000)
    {
        let q = camera_from_object * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        let n = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.002;
        scene
            .points
            .push([(q.x + n.x) as f32, (q.y + n.y) as f32, (q.z + n.z) as f32]);
        colors.push(*col);
    }
    let (mut blo, mut bhi) = ([f32::MAX; 3], [f32::MIN; 3]);
    for p in &scene.points {
        for k in 0..3 {
            blo[k] = blo[k].min(p[k] - 0.02);
            bhi[k] = bhi[k].max(p[k] + 0.02);
        }
    }
    while scene.points.len() < 20000 {
        scene
            .points
            .push([0, 1, 2].map(|k| blo[k] + rng.uniform() as f32 * (bhi[k] - blo[k])));
        colors.push([rng.uniform() as f32; 3]);
    }
    scene.colors = Some(colors);
    let truth = camera_from_object.inverse(); // object_from_camera
    let init = Isometry3::from_parts(
        Translation3::new(0.006, -0.008, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 8f64.to_radians()),
    ) * truth;
    let params = IcpParams::default();

    let mut g = c.benchmark_group("icp_pitcher_20k");
    g.sample_size(20);
    if let Ok(t) = IcpTarget::with_grid(model.cloud.clone(), 0.0015, params.max_distance) {
        g.bench_function("register_grid", |b| {
            b.iter(|| register(&scene, &t, &init, &params).map(|r| r.iterations))
        });
    }
    if let Ok(t) = IcpTarget::new(model.cloud.clone()) {
        g.bench_function("register_cells", |b| {
            b.iter(|| register(&scene, &t, &init, &params).map(|r| r.iterations))
        });
    }
    g.bench_function("prepare_grid_1.5mm", |b| {
        b.iter(|| IcpTarget::with_grid(model.cloud.clone(), 0.0015, params.max_distance).is_ok())
    });
    g.bench_function("prepare_cells", |b| {
        b.iter(|| IcpTarget::new(model.cloud.clone()).is_ok())
    });
    g.finish();

    let mut g = c.benchmark_group("cloud");
    g.sample_size(20);
    g.bench_function("normals_pca_k10_20k", |b| {
        b.iter(|| {
            let mut s = scene.clone();
            estimate_normals(&mut s, 10, &Point3::origin()).is_ok()
        })
    });
    g.bench_function("visible_part_20k_model", |b| {
        b.iter(|| visible_part(&model, &cam, &camera_from_object, 2.0 * model.spacing).len())
    });
    let depth: Vec<u16> = (0..640 * 480).map(|i| 500 + (i % 640) as u16).collect();
    let rgb = vec![128u8; 640 * 480 * 3];
    g.bench_function("depth_to_cloud_640x480", |b| {
        b.iter(|| {
            depth_to_cloud(
                DepthImage::Millimetres(&depth),
                Some(&rgb),
                &cam,
                &Crop::default(),
            )
            .map(|c| c.len())
        })
    });
    g.finish();
}

/// The refinement of the mug at 0.5 and 2.5 m, and one render of its window.
fn bench_refine(c: &mut Criterion) {
    for (name, range) in [("mug", 0.5), ("mug", 2.5), ("pitcher_base", 2.5)] {
        bench_refine_at(c, name, range);
    }
}

fn bench_refine_at(c: &mut Criterion, name: &str, range: f64) {
    let stem = if name == "mug" {
        "025_mug"
    } else {
        "019_pitcher_base"
    };
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("datasets/ycb_{stem}.stl"));
    let Ok((mesh, _)) = mesh::load(&path, Units::Metres) else {
        return;
    };
    let scene = Scene::new(
        mesh.clone(),
        ObjectTrajectory::Static(Isometry3::translation(0.10 + range, 0.0, 1.45)),
    );
    let frame = scene.frame(0.0, 1);
    let cam = scene.intrinsics;
    let truth = frame.camera_from_object;
    let r = render_depth_vertices(
        &vertices_in_camera(&mesh, &truth),
        &mesh.faces,
        &cam,
        0.05,
        false,
    );
    let Some([u0, v0, u1, v1]) = r.bbox else {
        return;
    };
    let region = PixelBox {
        u_min: u0 as f64,
        v_min: v0 as f64,
        u_max: u1 as f64,
        v_max: v1 as f64,
    };
    let start = Isometry3::from_parts(
        Translation3::new(0.002, -0.002, 0.001),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 1f64.to_radians()),
    ) * truth;
    let m = 8.0;
    let (ww, wh) = (
        (u1 - u0) as f64 + 2.0 * m + 1.0,
        (v1 - v0) as f64 + 2.0 * m + 1.0,
    );
    let window = CameraInfo::pinhole(
        ww as u32,
        wh as u32,
        cam.fx,
        cam.fy,
        cam.cx - (u0 as f64 - m),
        cam.cy - (v0 as f64 - m),
    );
    let verts = vertices_in_camera(&mesh, &start);
    let rm = RefineMesh::new(mesh.clone());
    let params = RefineParams::default();
    let mut g = c.benchmark_group(format!("refine_{name}_{range}m"));
    g.sample_size(30);
    let cull = mesh.is_closed_outward();
    g.bench_function("render_window", |b| {
        b.iter(|| render_depth_vertices(&verts, &mesh.faces, &window, 0.05, cull).bbox)
    });
    g.bench_function("refine_5_iterations", |b| {
        b.iter(|| {
            refine(
                &rm,
                &cam,
                DepthImage::Millimetres(&frame.depth_mm),
                &region,
                &start,
                &[],
                &params,
            )
            .map(|r| r.depth_residuals)
        })
    });
    g.finish();
}

criterion_group!(benches, bench, bench_refine);
criterion_main!(benches);
