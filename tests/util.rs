//! Shared test helpers: paths, running the CLI, closed-form meshes, and an
//! independent brute-force ray caster (Moller-Trumbore over every triangle).

use std::path::{Path, PathBuf};
use std::process::Output;

use aerograsp::mesh::Mesh;
use nalgebra::{Point3, Vector3};

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A YCB mesh copied into `datasets/` (CC BY 4.0, attribution there).
pub fn ycb_mesh(name: &str) -> PathBuf {
    root().join("datasets").join(name)
}

/// One line on the real stderr saying what a test skipped: written past
/// libtest's capture (which hides `eprintln!` of passing tests), so the
/// line shows in a plain `cargo test` run.
pub fn skip(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "{line}");
}

/// The real ROS 2 bag `nav2_turtlebot.mcap` (evo's test data, GPL-3.0), which
/// is not copied into the repository: `AEROGRASP_NAV2_BAG`, or
/// `../shared/data/bags/` beside the clone. When it is absent the test that
/// asked (`who`) prints one line naming what it skipped and gets `None`.
pub fn nav2_bag(who: &str) -> Option<PathBuf> {
    let path = std::env::var_os("AEROGRASP_NAV2_BAG")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("../shared/data/bags/nav2_turtlebot.mcap"));
    if path.is_file() {
        Some(path)
    } else {
        skip(&format!(
            "skipped: {who}: needs nav2_turtlebot.mcap (GPL-3.0, not in the repository) at {} or AEROGRASP_NAV2_BAG",
            path.display()
        ));
        None
    }
}

pub const YCB: [&str; 6] = [
    "ycb_019_pitcher_base.stl",
    "ycb_025_mug.stl",
    "ycb_035_power_drill.stl",
    "ycb_048_hammer.stl",
    "ycb_050_medium_clamp.ply",
    "ycb_052_extra_large_clamp.stl",
];

pub fn aerograsp(args: &[&str]) -> Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_aerograsp"))
        .args(args)
        .output()
        .expect("run aerograsp")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

pub fn json(o: &Output) -> serde_json::Value {
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| {
        panic!(
            "stdout is not one JSON object ({e}): {}\nstderr: {}",
            String::from_utf8_lossy(&o.stdout),
            stderr(o)
        )
    })
}

/// Build a mesh from positions and faces (welded like a file).
pub fn mesh_of(positions: Vec<[f64; 3]>, faces: Vec<[u32; 3]>) -> Mesh {
    Mesh::from_triangles(positions, faces)
        .expect("valid mesh")
        .0
}

/// Axis-aligned cube [-h, h]^3 with every face split into n x n quads.
pub fn subdivided_cube(h: f64, n: usize) -> Mesh {
    let mut pos = Vec::new();
    let mut faces = Vec::new();
    // For each of the 6 faces: axis k, sign s; (u, v) spans the other two.
    for k in 0..3 {
        for s in [-1.0, 1.0] {
            let (a, b) = ((k + 1) % 3, (k + 2) % 3);
            let base = pos.len() as u32;
            for i in 0..=n {
                for j in 0..=n {
                    let mut p = [0.0; 3];
                    p[k] = s * h;
                    p[a] = -h + 2.0 * h * i as f64 / n as f64;
                    p[b] = -h + 2.0 * h * j as f64 / n as f64;
                    pos.push(p);
                }
            }
            let id = |i: usize, j: usize| base + (i * (n + 1) + j) as u32;
            for i in 0..n {
                for j in 0..n {
                    // (a, b, k) is right-handed, so (+a, +b) winding faces +k.
                    let (p00, p10, p11, p01) =
                        (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
                    if s > 0.0 {
                        faces.push([p00, p10, p11]);
                        faces.push([p00, p11, p01]);
                    } else {
                        faces.push([p00, p11, p10]);
                        faces.push([p00, p01, p11]);
                    }
                }
            }
        }
    }
    mesh_of(pos, faces)
}

/// UV sphere of radius r with `n` longitudes and `m` latitudes (poles shared).
pub fn uv_sphere(r: f64, n: usize, m: usize) -> Mesh {
    use std::f64::consts::PI;
    let mut pos = vec![[0.0, 0.0, r], [0.0, 0.0, -r]];
    for i in 1..m {
        let th = PI * i as f64 / m as f64;
        for j in 0..n {
            let ph = 2.0 * PI * j as f64 / n as f64;
            pos.push([
                r * th.sin() * ph.cos(),
                r * th.sin() * ph.sin(),
                r * th.cos(),
            ]);
        }
    }
    let ring = |i: usize, j: usize| (2 + (i - 1) * n + (j % n)) as u32;
    let mut faces = Vec::new();
    for j in 0..n {
        faces.push([0, ring(1, j), ring(1, j + 1)]);
        faces.push([1, ring(m - 1, j + 1), ring(m - 1, j)]);
    }
    for i in 1..m - 1 {
        for j in 0..n {
            faces.push([ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)]);
            faces.push([ring(i, j), ring(i + 1, j + 1), ring(i, j + 1)]);
        }
    }
    mesh_of(pos, faces)
}

/// Torus around z with major radius R, minor radius r.
pub fn torus(big_r: f64, r: f64, n: usize, m: usize) -> Mesh {
    use std::f64::consts::PI;
    let mut pos = Vec::new();
    for i in 0..n {
        let u = 2.0 * PI * i as f64 / n as f64;
        for j in 0..m {
            let v = 2.0 * PI * j as f64 / m as f64;
            let rho = big_r + r * v.cos();
            pos.push([rho * u.cos(), rho * u.sin(), r * v.sin()]);
        }
    }
    let id = |i: usize, j: usize| ((i % n) * m + (j % m)) as u32;
    let mut faces = Vec::new();
    for i in 0..n {
        for j in 0..m {
            faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    mesh_of(pos, faces)
}

/// A U-shaped prism: the octagon (0,0) (3,0) (3,3) (2,3) (2,1) (1,1) (1,3) (0,3)
/// scaled by `unit`, extruded over z in [0, unit]. Two arms of width `unit`
/// separated by a gap of width `unit`.
pub fn u_prism(unit: f64) -> Mesh {
    let poly = [
        (0., 0.),
        (3., 0.),
        (3., 3.),
        (2., 3.),
        (2., 1.),
        (1., 1.),
        (1., 3.),
        (0., 3.),
    ];
    let mut pos = Vec::new();
    for z in [0.0, 1.0] {
        for &(x, y) in &poly {
            pos.push([x * unit, y * unit, z * unit]);
        }
    }
    let caps: [[u32; 3]; 6] = [
        [0, 1, 4],
        [1, 2, 4],
        [2, 3, 4],
        [0, 4, 5],
        [0, 5, 7],
        [5, 6, 7],
    ];
    let mut faces = Vec::new();
    for c in caps {
        faces.push([c[0], c[2], c[1]]); // bottom, facing -z
        faces.push([c[0] + 8, c[1] + 8, c[2] + 8]); // top, facing +z
    }
    for i in 0..8u32 {
        let j = (i + 1) % 8;
        faces.push([i, j, j + 8]);
        faces.push([i, j + 8, i + 8]);
    }
    mesh_of(pos, faces)
}

/// Every intersection of the ray with the mesh by Moller-Trumbore on every
/// triangle, sorted by distance: (t, face). Independent of the rasteriser.
pub fn brute_force_hits(mesh: &Mesh, o: Point3<f64>, d: Vector3<f64>) -> Vec<(f64, usize)> {
    let mut out = Vec::new();
    for f in 0..mesh.faces.len() {
        let [a, b, c] = mesh.triangle(f);
        let e1 = b - a;
        let e2 = c - a;
        let p = d.cross(&e2);
        let det = e1.dot(&p);
        if det.abs() < 1e-300 {
            continue;
        }
        let inv = 1.0 / det;
        let s = o - a;
        let u = s.dot(&p) * inv;
        if !(0.0..=1.0).contains(&u) {
            continue;
        }
        let q = s.cross(&e1);
        let v = d.dot(&q) * inv;
        if v < 0.0 || u + v > 1.0 {
            continue;
        }
        let t = e2.dot(&q) * inv;
        if t > 0.0 {
            out.push((t, f));
        }
    }
    out.sort_by(|x, y| x.0.total_cmp(&y.0));
    out
}

/// The real YCB extra-large clamp (../shared/data) with its 5 mm contacts,
/// the 6-DoF platform, the strong gripper and the planner's object model.
/// Also whether the mesh is watertight.
pub fn clamp_6dof() -> (
    Mesh,
    bool,
    aerograsp::planner::Planner,
    aerograsp::planner::ObjectModel,
) {
    use aerograsp::contact::{self, GridParams};
    use aerograsp::kinematics::{model_file, platform::DualArm};
    use aerograsp::planner::{Gripper, Planner, PlannerOptions};
    let (m, report) = aerograsp::mesh::load(
        &ycb_mesh("ycb_052_extra_large_clamp.stl"),
        aerograsp::mesh::Units::Metres,
    )
    .unwrap();
    let set = contact::generate(&m, &GridParams::default(), &|_, _| {}).unwrap();
    let planner = Planner {
        platform: DualArm::hecatonquiros(model_file::load_arm("6dof").unwrap()),
        gripper: Gripper::strong().unwrap(),
        options: PlannerOptions::default(),
    };
    let object = planner.object_model(&m, &set).unwrap();
    (m, report.watertight, planner, object)
}

/// The database `graspgen` would write for `m` at `resolution` (axis-aligned
/// box), as its key and payload.
pub fn db_of(
    m: &Mesh,
    resolution: f64,
) -> (aerograsp::grasp_db::DbKey, aerograsp::grasp_db::DbPayload) {
    use aerograsp::contact::{self, BoxKind, GridParams};
    use aerograsp::grasp_db::{DbKey, DbPayload, MeshSummary};
    let params = GridParams {
        resolution,
        box_kind: BoxKind::Aabb,
        ..GridParams::default()
    };
    let contacts = contact::generate(m, &params, &|_, _| {}).expect("contacts");
    let key = DbKey {
        mesh_hash: m.content_hash(),
        params,
    };
    let payload = DbPayload {
        mesh: MeshSummary {
            vertices: m.vertices.len() as u32,
            faces: m.faces.len() as u32,
            watertight: true,
            extent: m.extent(),
            volume: m.signed_volume(),
        },
        vertices: m.vertices.iter().map(|p| [p.x, p.y, p.z]).collect(),
        faces: m.faces.clone(),
        contacts,
    };
    (key, payload)
}

/// The shape of a JSON value: object keys (sorted) with their values'
/// shapes, an array by its first item's, and each scalar by its type. Two
/// runs of one command on one input have one shape, whatever their
/// figures; a key renamed, dropped, added or retyped changes it.
pub fn json_shape(v: &serde_json::Value) -> String {
    fn go(v: &serde_json::Value, indent: usize, out: &mut String) {
        use serde_json::Value as V;
        match v {
            V::Null => out.push_str("null"),
            V::Bool(_) => out.push_str("bool"),
            V::Number(_) => out.push_str("number"),
            V::String(_) => out.push_str("string"),
            V::Array(a) => match a.first() {
                None => out.push_str("[]"),
                Some(x) => {
                    out.push('[');
                    go(x, indent, out);
                    out.push(']');
                }
            },
            V::Object(m) => {
                out.push_str("{\n");
                let mut keys: Vec<&String> = m.keys().collect();
                keys.sort();
                for k in keys {
                    out.push_str(&"  ".repeat(indent + 1));
                    out.push_str(k);
                    out.push_str(": ");
                    go(&m[k], indent + 1, out);
                    out.push('\n');
                }
                out.push_str(&"  ".repeat(indent));
                out.push('}');
            }
        }
    }
    let mut s = String::new();
    go(v, 0, &mut s);
    s
}

/// The `--json` shape of a command, against its committed snapshot
/// (tests/snapshots/; `INSTA_UPDATE=always` rewrites them after a
/// deliberate change, to be reviewed in the diff).
pub fn assert_json_shape(name: &str, v: &serde_json::Value) {
    insta::assert_snapshot!(format!("json_{name}"), json_shape(v));
}

/// `aerograsp fly` on the shipped clamp_hover scenario with the calibrated
/// vision, contact databases in `db`, then `extra`.
pub fn fly_hover(db: &str, extra: &[&str]) -> Output {
    let scen = root().join("datasets/scenarios/clamp_hover.toml");
    let scen = scen.display().to_string();
    let mut v = vec![
        "fly",
        "--scenario",
        &scen,
        "--vision",
        "model",
        "--db-dir",
        db,
    ];
    v.extend_from_slice(extra);
    aerograsp(&v)
}

/// The textured large clamp, recorded by `sim-record` for `seconds` from
/// 1 m in front under a 5 cm / 1 Hz sway (seed 4) into `bag`; the mesh.
/// A recorder writing `to` (created now, empty) with the bytes of the
/// finished recording `from`, 32 KiB every 3 ms, as `ros2 bag record`
/// grows a file; join the handle for the end.
pub fn grow_recording(from: &Path, to: &Path) -> std::thread::JoinHandle<()> {
    use std::io::Write;
    let bytes = std::fs::read(from).unwrap();
    let mut out = std::fs::File::create(to).unwrap();
    std::thread::spawn(move || {
        for piece in bytes.chunks(32 * 1024) {
            out.write_all(piece).unwrap();
            out.flush().unwrap();
            std::thread::sleep(std::time::Duration::from_millis(3));
        }
    })
}

pub fn record_swaying_clamp(bag: &Path, seconds: &str) -> PathBuf {
    let mesh = root().join("datasets/textured/ycb_051_large_clamp/textured.obj");
    let o = aerograsp(&[
        "sim-record",
        "--mesh",
        mesh.to_str().unwrap(),
        "--trajectory",
        "front:1.0",
        "--duration",
        seconds,
        "--uav-oscillation",
        "0.05,1",
        "--seed",
        "4",
        "--out",
        bag.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    mesh
}

/// Closest distance from `p` to triangle `abc` (Ericson 5.1.5), written here
/// independently of the library.
pub fn point_triangle_distance(
    p: &Point3<f64>,
    a: &Point3<f64>,
    b: &Point3<f64>,
    c: &Point3<f64>,
) -> f64 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(&ap), ac.dot(&ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return (p - a).norm();
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(&bp), ac.dot(&bp));
    if d3 >= 0.0 && d4 <= d3 {
        return (p - b).norm();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (p - (a + ab * v)).norm();
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(&cp), ac.dot(&cp));
    if d6 >= 0.0 && d5 <= d6 {
        return (p - c).norm();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (p - (a + ac * w)).norm();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (p - (b + (c - b) * w)).norm();
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    (p - (a + ab * v + ac * w)).norm()
}

/// Smallest distance from the segment `a b` (points every `step` along it)
/// to the mesh in the body frame, by brute force over the triangles whose
/// boxes are within `reach` of the segment's: at most `step / 2` above the
/// true distance where that is below `reach` (the distance is 1-Lipschitz).
pub fn segment_mesh_distance(
    mesh: &Mesh,
    body_from_object: &nalgebra::Isometry3<f64>,
    a: &Point3<f64>,
    b: &Point3<f64>,
    reach: f64,
    step: f64,
) -> f64 {
    let tris: Vec<[Point3<f64>; 3]> = (0..mesh.faces.len())
        .map(|f| mesh.triangle(f).map(|p| body_from_object * p))
        .filter(|t| {
            (0..3).all(|k| {
                let lo = t.iter().map(|p| p[k]).fold(f64::INFINITY, f64::min);
                let hi = t.iter().map(|p| p[k]).fold(f64::NEG_INFINITY, f64::max);
                hi >= a[k].min(b[k]) - reach && lo <= a[k].max(b[k]) + reach
            })
        })
        .collect();
    let n = ((b - a).norm() / step).ceil().max(1.0) as usize;
    let mut best = f64::INFINITY;
    for i in 0..=n {
        let p = a + (b - a) * (i as f64 / n as f64);
        for t in &tris {
            best = best.min(point_triangle_distance(&p, &t[0], &t[1], &t[2]));
        }
    }
    best
}
