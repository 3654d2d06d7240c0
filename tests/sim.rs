//! `sim` and `sim-record`: rendered depth against closed forms (planes, a
//! sphere) and against the independent brute-force caster of `util` on a
//! real mesh; the depth noise statistics against the documented model;
//! holes (range, grazing angles, edges); determinism; TUM input checks; and
//! a 10 s, 30 Hz recording read back by our reader (and by the Python
//! readers when `AEROGRASP_PY` is set).

use std::path::Path;

use aerograsp::mesh::{self, Mesh, Units};
use aerograsp::recording::msgs::{CameraInfo, Image, PoseStamped, TfMessage};
use aerograsp::recording::{topics, tum, Bag};
use aerograsp::sim::camera::CameraInfo as Camera;
use aerograsp::sim::motion::{self, ObjectTrajectory, TrajectorySpec};
use aerograsp::sim::render::{render_depth, NO_FACE};
use aerograsp::sim::sensor::{depth_image_mm, face_normals_in_camera, DepthNoise};
use aerograsp::sim::Scene;
use nalgebra::{Isometry3, Point3, Vector3};

use crate::util::{aerograsp, brute_force_hits, json, mesh_of, root, stderr, uv_sphere, ycb_mesh};

/// A square of half-size `h` in the plane through `center` with normal
/// `normal`, split into 2 n^2 triangles, in the camera frame.
fn square(center: Point3<f64>, normal: Vector3<f64>, h: f64, n: usize) -> Mesh {
    let nz = normal.normalize();
    let a = if nz.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = nz.cross(&a).normalize();
    let e2 = nz.cross(&e1);
    let mut pos = Vec::new();
    for i in 0..=n {
        for j in 0..=n {
            let s = -h + 2.0 * h * i as f64 / n as f64;
            let t = -h + 2.0 * h * j as f64 / n as f64;
            let p = center + e1 * s + e2 * t;
            pos.push([p.x, p.y, p.z]);
        }
    }
    let id = |i: usize, j: usize| (i * (n + 1) + j) as u32;
    let mut faces = Vec::new();
    for i in 0..n {
        for j in 0..n {
            faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    mesh_of(pos, faces)
}

fn d435() -> Camera {
    Camera::d435()
}

#[test]
fn projection_and_unprojection_are_inverse() {
    let k = d435();
    for (u, v, z) in [(0.0, 0.0, 0.3), (639.0, 479.0, 2.0), (320.5, 100.25, 1.0)] {
        let p = k.back_project(u, v, z);
        let (u2, v2) = k.project(&p).unwrap();
        assert!((u2 - u).abs() < 1e-9 && (v2 - v).abs() < 1e-9);
        assert!((k.ray(u, v) * z - p).norm() < 1e-12);
        // The rasteriser's pinhole projection is the full model's on a
        // camera without distortion.
        let (u3, v3) = k.project_pinhole(&Point3::from(p)).unwrap();
        assert!((u3 - u2).abs() < 1e-9 && (v3 - v2).abs() < 1e-9);
    }
    assert!(k.project(&nalgebra::Vector3::new(0.0, 0.0, -1.0)).is_none());
    assert_eq!(Camera::from_k(640, 480, &k.k()), Some(k));
}

#[test]
fn depth_of_planes_equals_the_closed_form() {
    let k = d435();
    // Facing the camera at z = 1.25: every pixel sees z = 1.25.
    let m = square(Point3::new(0.0, 0.0, 1.25), Vector3::z(), 3.0, 3);
    let r = render_depth(&m, &Isometry3::identity(), &k, 0.01);
    assert_eq!(r.covered(), 640 * 480);
    let worst = r.depth.iter().map(|z| (z - 1.25).abs()).fold(0.0, f64::max);
    assert!(worst < 1e-12, "facing plane: {worst}");
    // Tilted 40 degrees about a skew axis: z = (n . p0) / (n . ray(u, v)).
    let n = Vector3::new(0.4, -0.5, 1.0).normalize();
    let p0 = Point3::new(0.1, -0.05, 1.6);
    let m = square(p0, n, 4.0, 4);
    let r = render_depth(&m, &Isometry3::identity(), &k, 0.01);
    assert_eq!(r.covered(), 640 * 480);
    let mut worst: f64 = 0.0;
    for v in 0..480 {
        for u in 0..640 {
            let z = n.dot(&p0.coords) / n.dot(&k.ray(u as f64, v as f64));
            worst = worst.max((r.depth[v * 640 + u] - z).abs() / z);
        }
    }
    assert!(worst < 1e-12, "tilted plane: relative {worst}");
}

#[test]
fn depth_of_a_sphere_equals_the_closed_form() {
    let k = d435();
    let (r0, c) = (0.2, Vector3::new(0.05, -0.03, 1.0));
    let m = uv_sphere(r0, 256, 128);
    let r = render_depth(&m, &Isometry3::translation(c.x, c.y, c.z), &k, 0.01);
    // The tessellation lies inside the sphere by at most the sagitta of a
    // cell, r (1 - cos(pi / 128)) = 6e-5 m, along the normal.
    let sagitta = r0 * (1.0 - (std::f64::consts::PI / 128.0).cos());
    let (mut both, mut analytic_only, mut render_only, mut checked) = (0, 0, 0, 0);
    for v in 0..480 {
        for u in 0..640 {
            let d = k.ray(u as f64, v as f64);
            // |t d - c| = r: t^2 d.d - 2 t d.c + c.c - r^2 = 0.
            let (a, b, cc) = (d.dot(&d), -2.0 * d.dot(&c), c.dot(&c) - r0 * r0);
            let disc = b * b - 4.0 * a * cc;
            let hit = r.face[v * 640 + u] != NO_FACE;
            if disc < 0.0 {
                render_only += hit as usize;
                continue;
            }
            let t = (-b - disc.sqrt()) / (2.0 * a);
            let normal = (d * t - c) / r0;
            let cos = -normal.dot(&d.normalize());
            if !hit {
                analytic_only += 1;
                assert!(cos < 0.05, "hole at ({u}, {v}), cos {cos}");
                continue;
            }
            both += 1;
            if cos > 0.3 {
                let err = r.depth[v * 640 + u] - t; // t is z since d.z = 1
                assert!(
                    err >= -1e-9 && err <= sagitta / cos * d.norm() + 1e-9,
                    "({u}, {v}): {err}"
                );
                checked += 1;
            }
        }
    }
    assert!(checked > 30_000, "{checked}");
    // Silhouette pixels may differ: the polygon lies inside the circle.
    assert_eq!(render_only, 0);
    assert!(analytic_only * 100 < both, "{analytic_only} of {both}");
}

/// Back-face culling, which the refinement turns on for a closed mesh,
/// leaves the depth and face buffers of a closed, outward mesh unchanged
/// (the real pitcher at several poses and ranges); `is_closed_outward`
/// agrees with the loader's own watertight census, and is false for the
/// mug, whose scan has non-manifold edges.
#[test]
fn culling_back_faces_is_exact_on_a_closed_mesh() {
    use aerograsp::sim::render::{render_depth_vertices, vertices_in_camera};
    let k = d435();
    for (name, closed) in [
        ("ycb_019_pitcher_base.stl", true),
        ("ycb_025_mug.stl", false),
    ] {
        let (m, report) = mesh::load(&ycb_mesh(name), Units::Metres).unwrap();
        assert_eq!(report.watertight, closed, "{name}");
        assert_eq!(m.is_closed_outward(), closed, "{name}");
    }
    let (m, _) = mesh::load(&ycb_mesh("ycb_019_pitcher_base.stl"), Units::Metres).unwrap();
    let mut covered = 0;
    for (i, z) in [0.45, 1.0, 2.5].into_iter().enumerate() {
        let camera_from_object = Isometry3::new(
            Vector3::new(0.03 * i as f64, -0.02, z),
            Vector3::new(0.4 + i as f64, -0.7, 0.2 * i as f64),
        );
        let v = vertices_in_camera(&m, &camera_from_object);
        let both = render_depth_vertices(&v, &m.faces, &k, 0.01, false);
        let culled = render_depth_vertices(&v, &m.faces, &k, 0.01, true);
        assert_eq!(both.bbox, culled.bbox, "z {z}");
        assert!(both.depth == culled.depth, "z {z}: depth differs");
        assert!(both.face == culled.face, "z {z}: faces differ");
        covered += both.covered();
    }
    assert!(covered > 10_000, "{covered} pixels");
}

#[test]
fn depth_of_a_real_mesh_matches_the_brute_force_caster() {
    let k = d435();
    let (m, _) = mesh::load(&ycb_mesh("ycb_052_extra_large_clamp.stl"), Units::Metres).unwrap();
    let camera_from_object =
        Isometry3::new(Vector3::new(0.02, 0.01, 0.6), Vector3::new(0.4, -0.7, 0.2));
    let r = render_depth(&m, &camera_from_object, &k, 0.01);
    let moved: Vec<[f64; 3]> = m
        .vertices
        .iter()
        .map(|p| {
            let q = camera_from_object * p;
            [q.x, q.y, q.z]
        })
        .collect();
    let in_camera = mesh_of(moved, m.faces.clone());
    let [c0, r0, c1, r1] = r.bbox.unwrap();
    let (mut n, mut disagree) = (0, 0);
    for v in (r0.saturating_sub(3)..=(r1 + 3).min(479)).step_by(3) {
        for u in (c0.saturating_sub(3)..=(c1 + 3).min(639)).step_by(3) {
            let d = k.ray(u as f64, v as f64);
            let hits = brute_force_hits(&in_camera, Point3::origin(), d);
            let ours = r.depth[v * 640 + u];
            match hits.first() {
                Some(&(t, _)) if ours.is_finite() => {
                    assert!((ours - t).abs() < 1e-9 * t, "({u}, {v}): {ours} vs {t}");
                    n += 1;
                }
                None if !ours.is_finite() => {}
                // Rays through an edge or a vertex: either caster may count it.
                _ => disagree += 1,
            }
        }
    }
    assert!(n > 1000, "{n}");
    assert!(disagree * 500 < n, "{disagree} of {n}");
}

/// Depth error statistics over a plane facing the camera at z.
fn plane_noise(z: f64, noisy: bool) -> (f64, f64, usize) {
    let k = d435();
    let m = square(Point3::new(0.0, 0.0, z), Vector3::z(), 10.0, 1);
    let r = render_depth(&m, &Isometry3::identity(), &k, 0.01);
    let normals = face_normals_in_camera(&m.vertices, &m.faces);
    let noise = DepthNoise {
        noisy,
        ..DepthNoise::d435()
    };
    let mm = depth_image_mm(&r, &normals, &k, &noise, 7, 0);
    let e: Vec<f64> = mm
        .iter()
        .filter(|&&d| d != 0)
        .map(|&d| d as f64 * 1e-3 - z)
        .collect();
    let mean = e.iter().sum::<f64>() / e.len() as f64;
    let var = e.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (e.len() - 1) as f64;
    (mean, var.sqrt(), e.len())
}

#[test]
fn depth_noise_matches_the_documented_model() {
    // sigma_z = z^2 * 0.08 / (387 * 0.05), plus the variance of millimetre
    // rounding, 1 mm^2 / 12.
    for z in [0.8, 1.5, 2.5] {
        let (mean, std, n) = plane_noise(z, true);
        assert_eq!(n, 640 * 480, "every pixel has depth at {z} m");
        let sigma = z * z * 0.08 / (387.0 * 0.05);
        let expect = (sigma * sigma + 1e-6 / 12.0).sqrt();
        assert!(
            (std / expect - 1.0).abs() < 0.02,
            "z {z}: std {std}, model {expect}"
        );
        assert!(
            mean.abs() < 4.0 * expect / (n as f64).sqrt() + 1e-5,
            "z {z}: mean {mean}"
        );
    }
    // Without noise: exactly the rounded millimetres.
    let (mean, std, _) = plane_noise(1.2345, false);
    assert!((mean - (1.235 - 1.2345)).abs() < 1e-12 && std < 1e-12);
}

#[test]
fn no_depth_out_of_range_at_grazing_angles_or_edges() {
    let k = d435();
    let noise = DepthNoise {
        noisy: false,
        ..DepthNoise::d435()
    };
    let run = |m: &Mesh| {
        let r = render_depth(m, &Isometry3::identity(), &k, 0.01);
        let normals = face_normals_in_camera(&m.vertices, &m.faces);
        (depth_image_mm(&r, &normals, &k, &noise, 1, 0), r)
    };
    // Closer than 0.2 m: nothing.
    let (mm, r) = run(&square(Point3::new(0.0, 0.0, 0.15), Vector3::z(), 1.0, 1));
    assert_eq!(r.covered(), 640 * 480);
    assert!(mm.iter().all(|&d| d == 0));
    // A plane through (0, 0, 1) seen at 85 degrees from its normal at the
    // centre: no depth there; at 60 degrees: depth.
    for (deg, expect_depth) in [(85.0f64, false), (60.0, true)] {
        let a = deg.to_radians();
        let n = Vector3::new(a.sin(), 0.0, -a.cos());
        let (mm, _) = run(&square(Point3::new(0.0, 0.0, 1.0), n, 0.5, 4));
        assert_eq!(mm[240 * 640 + 320] != 0, expect_depth, "{deg} degrees");
    }
    // A 20 cm square at 1 m: the ring of pixels at its border has no depth,
    // the inside has.
    let (mm, r) = run(&square(Point3::new(0.0, 0.0, 1.0), Vector3::z(), 0.1, 1));
    let [c0, r0, c1, r1] = r.bbox.unwrap();
    for u in c0..=c1 {
        assert_eq!(mm[r0 * 640 + u], 0);
        assert_eq!(mm[r1 * 640 + u], 0);
    }
    for v in r0 + 1..r1 {
        for u in c0 + 1..c1 {
            assert_eq!(mm[v * 640 + u], 1000, "({u}, {v})");
        }
    }
}

fn sphere_scene() -> Scene {
    let [x, y, z] = motion::DEFAULT_OBJECT_POSITION;
    Scene::new(
        uv_sphere(0.1, 64, 32),
        ObjectTrajectory::Static(Isometry3::translation(x, y, z)),
    )
}

#[test]
fn frames_are_deterministic_from_the_seed() {
    let mut s = sphere_scene();
    s.hover.amplitude_m = 0.05;
    s.hover.frequency_hz = 1.0;
    s.seed = 3;
    let a = s.frame(0.5, 15);
    let b = s.frame(0.5, 15);
    assert_eq!(a, b);
    s.seed = 4;
    let c = s.frame(0.5, 15);
    assert_ne!(a.depth_mm, c.depth_mm);
    assert_ne!(a.rgb, c.rgb);
    assert_eq!(a.camera_from_object, c.camera_from_object);
    // The sphere 1 m ahead, radius 0.1: the centre pixel sees about 0.9 m.
    let s = sphere_scene();
    let f = s.frame(0.0, 0);
    let centre = f.depth_mm[240 * 640 + 320] as f64 * 1e-3;
    assert!((centre - 0.9).abs() < 0.02, "{centre}");
}

#[test]
fn hover_oscillation_has_the_documented_amplitude() {
    let h = motion::Hover {
        amplitude_m: 0.05,
        frequency_hz: 1.0,
        ..Default::default()
    };
    let mut max_y: f64 = 0.0;
    for i in 0..1000 {
        let p = h.world_from_body(i as f64 * 1e-3).translation.vector;
        max_y = max_y.max((p.y - motion::HOVER_POSITION[1]).abs());
    }
    assert!((max_y - 0.05).abs() < 1e-4, "{max_y}");
    // Periodic at 1 Hz in position.
    let (a, b) = (h.world_from_body(0.3), h.world_from_body(1.3));
    assert!((a.translation.vector - b.translation.vector).norm() < 1e-12);
}

#[test]
fn trajectory_specs_parse_and_refuse_bad_input() {
    let at = |spec: &str, t: f64| match motion::parse_spec(spec).unwrap() {
        TrajectorySpec::Ready(tr) => tr.world_from_object(t).translation.vector,
        TrajectorySpec::Tum(_) => panic!(),
    };
    assert_eq!(at("static:1,2,3", 5.0), Vector3::new(1.0, 2.0, 3.0));
    assert!((at("linear:1,0,1,0.1,0,0", 2.0) - Vector3::new(1.2, 0.0, 1.0)).norm() < 1e-12);
    assert!((at("circle:1,0,1,0.2,4", 1.0) - Vector3::new(1.0, 0.0, 1.2)).norm() < 1e-12);
    assert!((at("front:1.0", 0.0) - Vector3::from(motion::DEFAULT_OBJECT_POSITION)).norm() < 1e-12);
    for bad in [
        "static:1,2",
        "linear:1,2,3",
        "circle:0,0,1,-1,2",
        "spiral:1",
        "static:1,nan,2",
        "front:0",
        "nothing",
    ] {
        let e = motion::parse_spec(bad).unwrap_err().to_string();
        assert!(e.contains(bad), "{e}");
    }
}

#[test]
fn tum_files_with_nan_or_unsorted_stamps_are_refused() {
    let good = "# t tx ty tz qx qy qz qw\n1.0 0 0 0 0 0 0 1\n1.5 0.1 0 0 0 0 0 1\n";
    let poses = tum::parse(good).unwrap();
    assert_eq!(poses.len(), 2);
    let e = tum::parse("1.0 0 0 0 0 0 0 1\n2.0 0 nan 0 0 0 0 1\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 2") && e.contains("field 3"), "{e}");
    let e = tum::parse("1.0 0 0 0 0 0 0 1\n0.5 0 0 0 0 0 0 1\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 2") && e.contains("increase"), "{e}");
    assert!(tum::parse("1 0 0 0 0 0 0 0\n").is_err());
    assert!(tum::parse("# only\n").is_err());
    // The real TUM ground truth parses, and a sim trajectory from it starts
    // at the anchor and moves with the file.
    let real =
        tum::read(&root().join("datasets/trajectories/freiburg1_xyz-groundtruth.txt")).unwrap();
    assert_eq!(real.len(), 3000);
    let anchor = Isometry3::translation(1.1, 0.0, 1.45);
    let tr = ObjectTrajectory::from_tum(&real, &anchor);
    assert!(
        (tr.world_from_object(0.0).translation.vector - anchor.translation.vector).norm() < 1e-12
    );
    let dt = real[100].t - real[0].t;
    let moved = tr.world_from_object(dt).translation.vector - anchor.translation.vector;
    let file = real[100].pose.translation.vector - real[0].pose.translation.vector;
    assert!((moved.norm() - file.norm()).abs() < 1e-9);
}

fn write_obj(path: &Path, m: &Mesh) {
    let mut s = String::new();
    for p in &m.vertices {
        s += &format!("v {} {} {}\n", p.x, p.y, p.z);
    }
    for f in &m.faces {
        s += &format!("f {} {} {}\n", f[0] + 1, f[1] + 1, f[2] + 1);
    }
    std::fs::write(path, s).unwrap();
}

#[test]
fn sim_record_bad_input_exits_2_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = dir.path().join("sphere.obj");
    write_obj(&mesh, &uv_sphere(0.1, 16, 8));
    let out = dir.path().join("o.mcap");
    let nan = dir.path().join("nan.tum");
    std::fs::write(&nan, "0 0 0 0 0 0 0 1\n0.1 0 NaN 0 0 0 0 1\n").unwrap();
    let unsorted = dir.path().join("unsorted.tum");
    std::fs::write(
        &unsorted,
        "0 0 0 0 0 0 0 1\n0.2 0 0 0 0 0 0 1\n0.1 0 0 0 0 0 0 1\n",
    )
    .unwrap();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec!["--trajectory".into(), format!("tum:{}", nan.display())],
            "nan.tum",
        ),
        (
            vec!["--trajectory".into(), format!("tum:{}", unsorted.display())],
            "unsorted.tum",
        ),
        (
            vec!["--trajectory".into(), "static:-2,0,1.45".into()],
            "not in view",
        ),
        (
            vec!["--trajectory".into(), "static:0.1,0,1.45".into()],
            "not in view",
        ),
        (vec!["--trajectory".into(), "bogus:1".into()], "bogus"),
        (
            vec!["--uav-oscillation".into(), "0.05".into()],
            "--uav-oscillation",
        ),
        (vec!["--duration=-1".into()], "duration"),
    ];
    for (extra, expect) in cases {
        let mut args: Vec<String> = vec![
            "sim-record".into(),
            "--mesh".into(),
            mesh.display().to_string(),
            "--out".into(),
            out.display().to_string(),
        ];
        if !extra.iter().any(|a| a.starts_with("--duration")) {
            args.extend(["--duration".to_string(), "0.5".to_string()]);
        }
        args.extend(extra);
        let a: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
        let o = aerograsp(&a);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert_eq!(e.trim_end().lines().count(), 1, "{e}");
        assert!(e.contains(expect), "{args:?}: {e}");
        assert!(!out.exists(), "no file after an error");
    }
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left.len(), 3, "no temporary files left: {left:?}");
}

#[test]
fn sim_record_10s_at_30hz_reads_back_with_every_topic() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = dir.path().join("sphere.obj");
    write_obj(&mesh, &uv_sphere(0.1, 64, 32));
    let out = dir.path().join("ten.mcap");
    let o = aerograsp(&[
        "sim-record",
        "--mesh",
        mesh.to_str().unwrap(),
        "--trajectory",
        "front:1.0",
        "--duration",
        "10",
        "--uav-oscillation",
        "0,0",
        "--seed",
        "5",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json(&o);
    crate::util::assert_json_shape("sim_record", &j);
    assert_eq!(j["frames"], 300);
    assert_eq!(j["mocap_samples"], 1200);
    assert_eq!(
        j["bytes"].as_u64().unwrap(),
        std::fs::metadata(&out).unwrap().len()
    );
    assert!(j["seconds"].as_f64().unwrap() > 0.0);

    let bag = Bag::open(&out).unwrap();
    assert_eq!(bag.warning(), None);
    assert_eq!(bag.profile(), "ros2");
    let counts: Vec<(String, String, usize)> = bag
        .topics()
        .into_iter()
        .map(|t| (t.topic, t.type_name, t.count))
        .collect();
    let expect = [
        (topics::CAMERA_INFO, "sensor_msgs/msg/CameraInfo", 300),
        (topics::COLOR, "sensor_msgs/msg/Image", 300),
        (topics::DEPTH, "sensor_msgs/msg/Image", 300),
        (topics::MOCAP_OBJECT, "geometry_msgs/msg/PoseStamped", 1200),
        (topics::MOCAP_UAV, "geometry_msgs/msg/PoseStamped", 1200),
        (topics::TF_STATIC, "tf2_msgs/msg/TFMessage", 1),
    ];
    let expect: Vec<(String, String, usize)> = expect
        .iter()
        .map(|(a, b, c)| (a.to_string(), b.to_string(), *c))
        .collect();
    assert_eq!(counts, expect);
    for t in bag.topics() {
        assert_eq!(bag.check_topic(&t.topic).unwrap(), t.count);
    }
    // Frames every 1/30 s from the start stamp.
    let depth: Vec<_> = bag
        .read::<Image>(topics::DEPTH)
        .unwrap()
        .map(|m| m.unwrap())
        .collect();
    let t0 = depth[0].log_time;
    for (k, m) in depth.iter().enumerate().step_by(37) {
        assert_eq!(m.log_time - t0, (k as f64 * 1e9 / 30.0).round() as u64);
        assert_eq!(m.msg.header.stamp.to_nanos(), m.log_time);
        assert_eq!(
            (m.msg.width, m.msg.height, m.msg.encoding.as_str()),
            (640, 480, "16UC1")
        );
        assert_eq!(m.msg.header.frame_id, topics::CAMERA);
        // The sphere (radius 0.1) 1 m ahead: about 0.9 m at the centre pixel.
        let z = m.msg.depth_m().unwrap()[240 * 640 + 320];
        assert!((z - 0.9).abs() < 0.02, "frame {k}: {z}");
    }
    let color = bag
        .read::<Image>(topics::COLOR)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .msg;
    assert_eq!(color.encoding, "rgb8");
    assert_eq!(color.rgb8().unwrap().len(), 640 * 480);
    let info = bag
        .read::<CameraInfo>(topics::CAMERA_INFO)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .msg;
    assert_eq!(
        info.k,
        [615.0, 0.0, 320.0, 0.0, 615.0, 240.0, 0.0, 0.0, 1.0]
    );
    // The static TF: body -> camera, the optical axis along body +x.
    let tf = bag
        .read::<TfMessage>(topics::TF_STATIC)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .msg;
    let t = &tf.transforms[0];
    assert_eq!(
        (t.header.frame_id.as_str(), t.child_frame_id.as_str()),
        (topics::BODY, topics::CAMERA)
    );
    let body_from_camera = t.transform.to_isometry().unwrap();
    assert!((body_from_camera * Vector3::z() - Vector3::x()).norm() < 1e-12);
    assert!((body_from_camera * Vector3::x() + Vector3::y()).norm() < 1e-12);
    // Motion capture: the object at the default spot, within the noise.
    let [x, y, z] = motion::DEFAULT_OBJECT_POSITION;
    for m in bag
        .read::<PoseStamped>(topics::MOCAP_OBJECT)
        .unwrap()
        .step_by(50)
    {
        let m = m.unwrap();
        assert_eq!(m.msg.header.frame_id, topics::WORLD);
        let p = m.msg.pose.to_isometry().unwrap().translation.vector;
        assert!((p - Vector3::new(x, y, z)).norm() < 0.002, "{p}");
    }
    // The Python readers, when available.
    if let Some(py) = std::env::var_os("AEROGRASP_PY") {
        let o = std::process::Command::new(py)
            .arg(root().join("tests/ref/read_with_python.py"))
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(j["profile"], "ros2");
        for (topic, ty, n) in &expect {
            assert_eq!(j["topics"][topic]["type"], ty.as_str(), "{topic}");
            assert_eq!(j["topics"][topic]["count"], *n, "{topic}");
        }
        let d = &j["topics"][topics::DEPTH]["first"];
        assert_eq!(
            (d["width"].as_u64(), d["height"].as_u64()),
            (Some(640), Some(480))
        );
        assert_eq!(d["data_len"], 640 * 480 * 2);
        let p = &j["topics"][topics::MOCAP_OBJECT]["first"]["pose"]["position"];
        assert!((p["x"].as_f64().unwrap() - x).abs() < 0.002);
    } else {
        crate::util::skip("note: AEROGRASP_PY not set; skipping the Python reader check");
    }
}

#[test]
fn bag_info_reports_the_real_bag() {
    let Some(bag) = crate::util::nav2_bag("bag_info_reports_the_real_bag") else {
        return;
    };
    let o = aerograsp(&["bag", "info", bag.to_str().unwrap(), "--decode", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json(&o);
    crate::util::assert_json_shape("bag_info", &j);
    assert_eq!(j["profile"], "ros2");
    assert_eq!(j["messages"], 2639 + 5422 + 1 + 135);
    assert_eq!(j["truncated"], false);
    let topics = j["topics"].as_array().unwrap();
    let find = |n: &str| topics.iter().find(|t| t["topic"] == n).unwrap();
    assert_eq!(find("/odom")["count"], 2639);
    assert_eq!(find("/odom")["decoded"], 2639);
    assert_eq!(find("/tf")["type"], "tf2_msgs/msg/TFMessage");
    // Truncated: a warning on stderr, every whole message, exit 0.
    let dir = tempfile::tempdir().unwrap();
    let cut = dir.path().join("cut.mcap");
    let bytes = std::fs::read(&bag).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() - 100]).unwrap();
    let o = aerograsp(&["bag", "info", cut.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(json(&o)["truncated"], true);
    assert_eq!(json(&o)["messages"], 2639 + 5422 + 1 + 135);
    assert_eq!(stderr(&o).lines().count(), 1);
    let o = aerograsp(&["bag", "info", mesh_path().to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("not an MCAP"), "{}", stderr(&o));
}

fn mesh_path() -> std::path::PathBuf {
    ycb_mesh("ycb_048_hammer.stl")
}

#[test]
fn dropped_frames_are_a_seeded_fraction_and_refused_out_of_range() {
    use aerograsp::sim::record::RecordConfig;
    let cfg = RecordConfig {
        drop_fraction: 0.1,
        ..RecordConfig::default()
    };
    let n = 20_000u64;
    let picks = |seed| -> Vec<u64> { (0..n).filter(|&k| cfg.dropped(seed, k)).collect() };
    let a = picks(7);
    // Binomial(20000, 0.1): sd 42; 5 sd either side.
    assert!((1790..=2210).contains(&a.len()), "{}", a.len());
    assert_eq!(a, picks(7));
    assert_ne!(a, picks(8));
    let none = RecordConfig::default();
    assert!((0..1000).all(|k| !none.dropped(7, k)));
}

/// The pixel box `[c0, r0, c1 + 1, r1 + 1]` of the non-zero pixels of a
/// 16-bit depth PNG written by `sim-dataset`, found by reading the file.
fn depth_png_box(path: &Path) -> Option<[f64; 4]> {
    let d = image::open(path).unwrap().into_luma16();
    let mut b: Option<[u32; 4]> = None;
    for (x, y, p) in d.enumerate_pixels() {
        if p.0[0] != 0 {
            let e = b.get_or_insert([x, y, x, y]);
            *e = [e[0].min(x), e[1].min(y), e[2].max(x), e[3].max(y)];
        }
    }
    b.map(|[c0, r0, c1, r1]| [c0 as f64, r0 as f64, c1 as f64 + 1.0, r1 as f64 + 1.0])
}

/// `class [x1, y1, x2, y2]` rows of a YOLO label, in pixels.
fn yolo_boxes(path: &Path, w: f64, h: f64) -> Vec<(usize, [f64; 4])> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| {
            let f: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            let (cx, cy, bw, bh) = (f[1] * w, f[2] * h, f[3] * w, f[4] * h);
            (
                f[0] as usize,
                [cx - bw / 2.0, cy - bh / 2.0, cx + bw / 2.0, cy + bh / 2.0],
            )
        })
        .collect()
}

fn sim_dataset(meshes: &[&str], count: &str, seed: &str, out: &Path, extra: &[&str]) {
    let paths: Vec<String> = meshes
        .iter()
        .map(|m| ycb_mesh(m).to_str().unwrap().to_string())
        .collect();
    let mut args = vec!["sim-dataset", "--mesh"];
    args.extend(paths.iter().map(String::as_str));
    args.extend([
        "--count",
        count,
        "--seed",
        seed,
        "--out",
        out.to_str().unwrap(),
    ]);
    args.extend(extra);
    let o = aerograsp(&args);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn sim_dataset_labels_are_the_object_pixels_box_and_load_with_our_loader() {
    use aerograsp::perception::detector::dataset::{self, LabelFormat};
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("ds");
    let meshes = ["ycb_019_pitcher_base.stl", "ycb_048_hammer.stl"];
    sim_dataset(
        &meshes,
        "6",
        "3",
        &dir,
        &["--format", "both", "--randomize", "none"],
    );
    let names: Vec<String> = std::fs::read_to_string(dir.join("names.txt"))
        .unwrap()
        .lines()
        .map(str::to_string)
        .collect();
    assert_eq!(names, ["ycb_019_pitcher_base", "ycb_048_hammer"]);
    let loaded: Vec<Mesh> = meshes
        .iter()
        .map(|m| mesh::load(&ycb_mesh(m), Units::Metres).unwrap().0)
        .collect();
    let poses = std::fs::read_to_string(dir.join("poses.csv")).unwrap();
    let poses: Vec<Vec<String>> = poses
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    assert_eq!(poses.len(), 6);
    let (w, h) = (640.0, 480.0);
    let mut yolo_all = Vec::new();
    let mut smallest: Option<(f64, usize)> = None;
    for (i, row) in poses.iter().enumerate() {
        let stem = format!("{i:06}");
        let lbl = yolo_boxes(&dir.join(format!("labels/{stem}.txt")), w, h);
        assert_eq!(lbl.len(), 1, "{stem}");
        let (class, b) = lbl[0];
        assert_eq!(class, i % 2, "classes in turn");
        // The label against the depth coverage read back from the file.
        let d = depth_png_box(&dir.join(format!("depth/{stem}.png"))).unwrap();
        for k in 0..4 {
            assert!((b[k] - d[k]).abs() <= 1.0, "{stem}: {b:?} vs depth {d:?}");
        }
        // In view, not touching the border.
        assert!(b[0] > 0.0 && b[1] > 0.0 && b[2] < w && b[3] < h, "{b:?}");
        // The object's box centre at 0.4-2.5 m depth.
        let f: Vec<f64> = row[2..].iter().map(|x| x.parse().unwrap()).collect();
        assert_eq!(row[0], format!("{stem}.png"));
        let pose = Isometry3::from_parts(
            nalgebra::Translation3::new(f[0], f[1], f[2]),
            nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                f[6], f[3], f[4], f[5],
            )),
        );
        let (lo, hi) = loaded[class].aabb();
        let c = pose * Point3::from((lo.coords + hi.coords) / 2.0);
        assert!((0.4..=2.5).contains(&c.z), "{stem}: {c}");
        let area = (b[2] - b[0]) * (b[3] - b[1]);
        if smallest.is_none_or(|(a, _)| area < a) {
            smallest = Some((area, i));
        }
        yolo_all.push((class, b, pose));
    }
    // The smallest box against the brute-force caster: rays through every
    // pixel centre of the box grown by 2 px, in the mesh frame.
    let (_, i) = smallest.unwrap();
    let (class, b, pose) = yolo_all[i];
    let intr = Camera::d435();
    let inv = pose.inverse();
    let origin = inv * Point3::origin();
    let (c0, r0) = (b[0].round() as i64 - 2, b[1].round() as i64 - 2);
    let (c1, r1) = (b[2].round() as i64 + 1, b[3].round() as i64 + 1);
    let mut hit: Option<[i64; 4]> = None;
    for r in r0.max(0)..=r1.min(479) {
        for c in c0.max(0)..=c1.min(639) {
            let d = inv.rotation * intr.ray(c as f64, r as f64);
            if !brute_force_hits(&loaded[class], origin, d).is_empty() {
                let e = hit.get_or_insert([c, r, c, r]);
                *e = [e[0].min(c), e[1].min(r), e[2].max(c), e[3].max(r)];
            }
        }
    }
    let [hc0, hr0, hc1, hr1] = hit.unwrap();
    let caster = [hc0 as f64, hr0 as f64, hc1 as f64 + 1.0, hr1 as f64 + 1.0];
    for k in 0..4 {
        assert!(
            (caster[k] - b[k]).abs() <= 1.0,
            "image {i}: {b:?} vs caster {caster:?}"
        );
    }
    assert!(
        hc0 > c0 && hr0 > r0 && hc1 < c1 && hr1 < r1,
        "the grown box holds the object"
    );

    // Our loader: COCO (annotations.json is found first), names mapped to ids.
    let ds = dataset::load(&dir, &names).unwrap();
    assert_eq!(ds.labels, LabelFormat::Coco);
    assert_eq!(ds.samples.len(), 6);
    for (s, (class, b, _)) in ds.samples.iter().zip(&yolo_all) {
        assert_eq!(s.boxes.len(), 1);
        assert_eq!(s.boxes[0].class_id, *class);
        for (got, want) in s.boxes[0].bbox.iter().zip(b) {
            assert!((*got as f64 - want).abs() < 0.01);
        }
        assert!(s.image.is_file());
    }
    // And the YOLO side alone (no annotations.json).
    let ydir = tmp.path().join("yolo");
    for sub in ["images", "labels"] {
        std::fs::create_dir_all(ydir.join(sub)).unwrap();
        for e in std::fs::read_dir(dir.join(sub)).unwrap() {
            let e = e.unwrap();
            std::fs::copy(e.path(), ydir.join(sub).join(e.file_name())).unwrap();
        }
    }
    let ys = dataset::load(&ydir, &names).unwrap();
    assert_eq!(ys.labels, LabelFormat::Yolo);
    assert_eq!(ys.samples.len(), 6);
    for (a, b) in ys.samples.iter().zip(&ds.samples) {
        assert_eq!(a.boxes[0].class_id, b.boxes[0].class_id);
        for k in 0..4 {
            assert!((a.boxes[0].bbox[k] - b.boxes[0].bbox[k]).abs() < 0.01);
        }
    }
    // detect-bench runs on it.
    let fd = root().join("datasets/models/FastestDet.onnx");
    let o = aerograsp(&[
        "detect-bench",
        "--model",
        fd.to_str().unwrap(),
        "--dataset",
        dir.to_str().unwrap(),
        "--backend",
        "tract",
        "--warmup",
        "0",
        "--runs",
        "1",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json(&o);
    assert_eq!(j["images"], 6);
    assert_eq!(j["labels"], "coco");
}

#[test]
fn sim_dataset_is_deterministic_from_its_seed_and_refuses_bad_input() {
    let tmp = tempfile::tempdir().unwrap();
    let m = ["ycb_048_hammer.stl"];
    let (a, b, c) = (
        tmp.path().join("a"),
        tmp.path().join("b"),
        tmp.path().join("c"),
    );
    sim_dataset(
        &m,
        "3",
        "7",
        &a,
        &["--format", "yolo", "--image-format", "jpg"],
    );
    sim_dataset(
        &m,
        "3",
        "7",
        &b,
        &["--format", "yolo", "--image-format", "jpg"],
    );
    sim_dataset(
        &m,
        "3",
        "8",
        &c,
        &["--format", "yolo", "--image-format", "jpg"],
    );
    let files = |d: &Path| -> Vec<(String, Vec<u8>)> {
        let mut v = Vec::new();
        for sub in ["images", "labels", "depth"] {
            for e in std::fs::read_dir(d.join(sub)).unwrap() {
                let e = e.unwrap();
                v.push((
                    format!("{sub}/{}", e.file_name().to_string_lossy()),
                    std::fs::read(e.path()).unwrap(),
                ));
            }
        }
        v.sort();
        v
    };
    let (fa, fb, fc) = (files(&a), files(&b), files(&c));
    assert_eq!(fa.len(), 9);
    assert!(fa.iter().any(|(n, _)| n == "images/000002.jpg"));
    assert!(fa == fb, "same seed, same bytes");
    assert_eq!(
        std::fs::read(a.join("poses.csv")).unwrap(),
        std::fs::read(b.join("poses.csv")).unwrap()
    );
    for ((n, x), (_, y)) in fa.iter().zip(&fc) {
        if n.starts_with("images") {
            assert_ne!(x, y, "{n}: another seed, another image");
        }
    }
    assert!(!a.join("annotations.json").exists());

    // Bad input: exit 2, one line naming the problem.
    let check = |args: &[&str], needle: &str| {
        let o = aerograsp(args);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert_eq!(e.trim_end().lines().count(), 1, "{args:?}: {e}");
        assert!(e.contains(needle), "{args:?}: {e}");
    };
    let hammer = ycb_mesh("ycb_048_hammer.stl");
    let hammer = hammer.to_str().unwrap();
    let fresh = tmp.path().join("fresh");
    let fresh = fresh.to_str().unwrap();
    check(
        &[
            "sim-dataset",
            "--mesh",
            "/nonexistent/m.stl",
            "--count",
            "2",
            "--out",
            fresh,
        ],
        "/nonexistent/m.stl",
    );
    check(
        &[
            "sim-dataset",
            "--mesh",
            hammer,
            "--count",
            "0",
            "--out",
            fresh,
        ],
        "--count 0",
    );
    check(
        &[
            "sim-dataset",
            "--mesh",
            hammer,
            "--count",
            "1",
            "--out",
            a.to_str().unwrap(),
        ],
        "not empty",
    );
    check(
        &[
            "sim-dataset",
            "--mesh",
            hammer,
            "--count",
            "1",
            "--distance",
            "2,1",
            "--out",
            fresh,
        ],
        "distance",
    );
    assert!(!Path::new(fresh).exists());
}

/// Full domain randomisation: every label is the box of its instance's
/// pixels in the mask file (read back here), objects of a class that are
/// seen enough are labelled and distractors never are, and the images hold
/// clutter, occlusion and truncation.
#[test]
fn sim_dataset_with_clutter_labels_every_seen_class_object_by_its_mask() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("ds");
    let textured = root().join("datasets/textured/ycb_051_large_clamp/textured.obj");
    let fork = ycb_mesh("ycb_030_fork.stl");
    let hammer = ycb_mesh("ycb_048_hammer.stl");
    let o = aerograsp(&[
        "sim-dataset",
        "--mesh",
        textured.to_str().unwrap(),
        fork.to_str().unwrap(),
        "--distractor",
        hammer.to_str().unwrap(),
        "--count",
        "40",
        "--seed",
        "11",
        "--format",
        "yolo",
        "--out",
        dir.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json(&o);
    assert_eq!(
        j["classes"][0]["name"], "ycb_051_large_clamp",
        "named by folder"
    );
    assert_eq!(j["classes"][0]["textured"], true);
    assert_eq!(j["classes"][1]["textured"], false);
    let poses = std::fs::read_to_string(dir.join("poses.csv")).unwrap();
    let rows: Vec<Vec<String>> = poses
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    let (w, h) = (640.0, 480.0);
    let (mut several, mut occluded, mut truncated, mut distractor_seen) = (0, 0, 0, 0);
    for i in 0..40 {
        let stem = format!("{i:06}");
        let mask = image::open(dir.join(format!("masks/{stem}.png")))
            .unwrap()
            .into_luma8();
        let mut labels = yolo_boxes(&dir.join(format!("labels/{stem}.txt")), w, h);
        let mine: Vec<&Vec<String>> = rows
            .iter()
            .filter(|r| r[0] == format!("{stem}.png"))
            .collect();
        several += usize::from(mine.len() > 1);
        for r in &mine {
            let inst: u8 = r[9].parse().unwrap();
            let labelled = r[10] == "1";
            let visible: usize = r[11].parse().unwrap();
            let alone: usize = r[12].parse().unwrap();
            let mut count = 0;
            let mut b: Option<[u32; 4]> = None;
            for (x, y, p) in mask.enumerate_pixels() {
                if p.0[0] == inst {
                    count += 1;
                    let e = b.get_or_insert([x, y, x, y]);
                    *e = [e[0].min(x), e[1].min(y), e[2].max(x), e[3].max(y)];
                }
            }
            assert_eq!(count, visible, "{stem} instance {inst}");
            assert!(visible <= alone);
            occluded += usize::from(visible > 0 && visible < alone);
            if r[1] == "-1" {
                assert!(!labelled, "{stem}: a distractor is never labelled");
                distractor_seen += usize::from(visible > 0);
                continue;
            }
            if !labelled {
                assert!(
                    visible < 40 || (visible as f64) < 0.3 * alone as f64,
                    "{stem}"
                );
                continue;
            }
            let [c0, r0, c1, r1] = b.unwrap();
            let want = [c0 as f64, r0 as f64, c1 as f64 + 1.0, r1 as f64 + 1.0];
            truncated +=
                usize::from(want[0] == 0.0 || want[1] == 0.0 || want[2] == w || want[3] == h);
            let class: usize = r[1].parse().unwrap();
            let k = labels
                .iter()
                .position(|(c, l)| *c == class && (0..4).all(|q| (l[q] - want[q]).abs() < 0.01))
                .unwrap_or_else(|| panic!("{stem}: no label {class} {want:?} in {labels:?}"));
            labels.remove(k);
        }
        assert!(
            labels.is_empty(),
            "{stem}: labels without an instance: {labels:?}"
        );
    }
    assert!(several >= 10, "{several} images with more than one object");
    assert!(occluded >= 3, "{occluded} occluded instances");
    assert!(truncated >= 2, "{truncated} labels cut by the border");
    assert!(distractor_seen >= 3, "{distractor_seen} distractors seen");
}

/// A textured OBJ is rendered in its texture's colours: the chromaticity
/// of the object's pixels is the texture's (read here from the PNG), not
/// the default albedo's.
#[test]
fn scene_frames_show_a_textured_object_in_its_texture_colours() {
    use aerograsp::mesh::appearance::load_with_appearance;
    let dir = root().join("datasets/textured/ycb_051_large_clamp");
    let (m, _, look) = load_with_appearance(&dir.join("textured.obj"), Units::Metres).unwrap();
    let mut scene = Scene::new(
        m,
        ObjectTrajectory::Static(Isometry3::translation(0.8, 0.0, 1.45)),
    );
    scene.appearance = look.map(std::sync::Arc::new);
    scene.noise.noisy = false;
    let f = scene.frame(0.0, 0);
    let mut sum = [0.0f64; 3];
    let mut n = 0.0;
    for (i, d) in f.depth_mm.iter().enumerate() {
        if *d != 0 {
            for (k, v) in sum.iter_mut().enumerate() {
                *v += f64::from(f.rgb[3 * i + k]);
            }
            n += 1.0;
        }
    }
    assert!(n > 500.0, "{n} object pixels");
    let chroma = |c: [f64; 3]| {
        let s = c[0] + c[1] + c[2];
        c.map(|x| x / s)
    };
    let seen = chroma(sum);
    let tex = image::open(dir.join("texture_map.png"))
        .unwrap()
        .into_rgb8();
    let mut t = [0.0f64; 3];
    for p in tex.pixels() {
        for (v, c) in t.iter_mut().zip(p.0) {
            *v += f64::from(c);
        }
    }
    let want = chroma(t);
    let orange = chroma([0.85, 0.35, 0.12]);
    let dist = |a: [f64; 3], b: [f64; 3]| (0..3).map(|k| (a[k] - b[k]).abs()).sum::<f64>();
    assert!(
        dist(seen, want) < 0.1 && dist(seen, orange) > 0.3,
        "seen {seen:?}, texture {want:?}, orange {orange:?}"
    );
}

/// The rasteriser as first written (every pixel centre of each
/// triangle's bounding box tested with three edge functions, triangles in
/// index order, one thread): what `render_depth_vertices` must still
/// produce bit for bit, however it schedules the work.
fn reference_raster(
    v: &[Point3<f64>],
    faces: &[[u32; 3]],
    k: &Camera,
    near: f64,
    cull: bool,
) -> (Vec<f64>, Vec<u32>) {
    let (w, h) = (k.width as usize, k.height as usize);
    let mut depth = vec![f64::INFINITY; w * h];
    let mut face = vec![NO_FACE; w * h];
    let edge = |ax: f64, ay: f64, bx: f64, by: f64, px: f64, py: f64| {
        (bx - ax) * (py - ay) - (by - ay) * (px - ax)
    };
    for (fi, f) in faces.iter().enumerate() {
        let p = f.map(|i| v[i as usize]);
        if p.iter().any(|q| q.z.is_nan() || q.z < near) {
            continue;
        }
        let n = (p[1] - p[0]).cross(&(p[2] - p[0]));
        let d = n.dot(&p[0].coords);
        if cull && d >= 0.0 {
            continue;
        }
        let uv = p.map(|q| k.project_pinhole(&q).unwrap());
        let (u, vv) = (uv.map(|x| x.0), uv.map(|x| x.1));
        let area = edge(u[0], vv[0], u[1], vv[1], u[2], vv[2]);
        if area == 0.0 || !area.is_finite() || d == 0.0 || !d.is_finite() {
            continue;
        }
        let s = area.signum();
        let a = n.x / (k.fx * d);
        let b = n.y / (k.fy * d);
        let c = (n.z - n.x * k.cx / k.fx - n.y * k.cy / k.fy) / d;
        let lo_u = u.iter().cloned().fold(f64::MAX, f64::min).ceil().max(0.0);
        let hi_u = u
            .iter()
            .cloned()
            .fold(f64::MIN, f64::max)
            .floor()
            .min(w as f64 - 1.0);
        let lo_v = vv.iter().cloned().fold(f64::MAX, f64::min).ceil().max(0.0);
        let hi_v = vv
            .iter()
            .cloned()
            .fold(f64::MIN, f64::max)
            .floor()
            .min(h as f64 - 1.0);
        if lo_u > hi_u || lo_v > hi_v {
            continue;
        }
        for row in lo_v as usize..=hi_v as usize {
            for col in lo_u as usize..=hi_u as usize {
                let (px, py) = (col as f64, row as f64);
                let w0 = edge(u[1], vv[1], u[2], vv[2], px, py) * s;
                let w1 = edge(u[2], vv[2], u[0], vv[0], px, py) * s;
                let w2 = edge(u[0], vv[0], u[1], vv[1], px, py) * s;
                let inv_z = a * px + b * py + c;
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 || inv_z <= 0.0 {
                    continue;
                }
                let z = 1.0 / inv_z;
                if z < depth[row * w + col] {
                    depth[row * w + col] = z;
                    face[row * w + col] = fi as u32;
                }
            }
        }
    }
    (depth, face)
}

/// `render_depth_vertices` gives bit for bit the buffers of the plain
/// rasteriser (`reference_raster`), and the box of the pixels they see,
/// on real scans (an open one, closed ones, a thin tool), from 0.3 m
/// (triangles of many pixels) to 2.5 m (most covering no pixel centre),
/// whole images and refinement-like windows read on every second pixel,
/// with and without culling.
#[test]
fn the_rasteriser_matches_the_plain_one_bit_for_bit() {
    use aerograsp::sim::render::{render_depth_vertices, vertices_in_camera};
    let k = d435();
    let window = Camera::pinhole(
        120,
        90,
        k.fx / 2.0,
        k.fy / 2.0,
        (k.cx - 200.0) / 2.0,
        (k.cy - 150.0) / 2.0,
    );
    let mut compared = 0;
    for name in [
        "ycb_025_mug.stl",
        "ycb_019_pitcher_base.stl",
        "ycb_033_spatula.stl",
        "ycb_052_extra_large_clamp.stl",
    ] {
        let (m, _) = mesh::load(&ycb_mesh(name), Units::Metres).unwrap();
        let (lo, hi) = m.aabb();
        let centre = (lo.coords + hi.coords) / 2.0;
        for (i, z) in [0.3, 0.5, 0.9, 1.6, 2.5].into_iter().enumerate() {
            let rot = nalgebra::UnitQuaternion::new(Vector3::new(
                0.7 * i as f64,
                -0.5 + 0.3 * i as f64,
                1.1,
            ));
            let t = Vector3::new(0.02 * i as f64 - 0.03, 0.01, z) - rot * centre;
            let pose = Isometry3::from_parts(t.into(), rot);
            let v = vertices_in_camera(&m, &pose);
            for cam in [&k, &window] {
                for cull in [false, true] {
                    let r = render_depth_vertices(&v, &m.faces, cam, 0.05, cull);
                    let (depth, face) = reference_raster(&v, &m.faces, cam, 0.05, cull);
                    let same = r
                        .depth
                        .iter()
                        .zip(&depth)
                        .all(|(a, b)| a.to_bits() == b.to_bits());
                    assert!(same, "{name} at {z} m, cull {cull}: depths differ");
                    assert!(r.face == face, "{name} at {z} m, cull {cull}: faces differ");
                    let w = cam.width as usize;
                    let seen = face.iter().enumerate().filter(|(_, &f)| f != NO_FACE);
                    let bbox = seen.fold(None, |b: Option<[usize; 4]>, (i, _)| {
                        let (c, r) = (i % w, i / w);
                        Some(b.map_or([c, r, c, r], |b| {
                            [b[0].min(c), b[1].min(r), b[2].max(c), b[3].max(r)]
                        }))
                    });
                    assert_eq!(r.bbox, bbox, "{name} at {z} m, cull {cull}: boxes differ");
                    compared += face.iter().filter(|&&f| f != NO_FACE).count();
                }
            }
        }
    }
    assert!(compared > 100_000, "only {compared} pixels saw a mesh");
}
