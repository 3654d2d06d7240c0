//! Kinematics: FK of the three model forms against each other and against
//! NumPy, Jacobian against finite differences, IK success on random
//! reachable targets, and the `aerograsp arm` CLI (including bad input).

use std::path::PathBuf;
use std::process::Command;

use aerograsp::kinematics::{
    chain::manipulability,
    dh::DhModel,
    hecatonquiros::{self, arms_md_chain},
    ik::{rotation_error, SplitMix64},
    model_file, urdf, Chain, IkOptions, IkSolver, Task,
};
use nalgebra::{Isometry3, Matrix6, UnitQuaternion, Vector3};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_aerograsp"))
}

fn builtin(name: &str) -> Chain {
    hecatonquiros::builtin(name).unwrap().unwrap()
}

fn pose_gap(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        (a.rotation * b.rotation.inverse()).angle(),
    )
}

#[test]
fn dh_urdf_and_offset_chain_agree_over_10k_configurations() {
    for (name, dh_file) in [
        ("4dof", "models/arm_4dof.dh.json"),
        ("6dof", "models/arm_6dof.dh.json"),
    ] {
        let reference = arms_md_chain(name).unwrap().unwrap();
        let from_urdf = builtin(name);
        let path = root().join(dh_file);
        let from_dh = model_file::load_arm(path.to_str().unwrap()).unwrap();
        assert_eq!(reference.dof(), from_dh.dof());
        assert_eq!(
            reference.limits(false),
            from_dh.limits(false),
            "{name} limits"
        );
        assert_eq!(
            reference.limits(false),
            from_urdf.limits(false),
            "{name} limits"
        );
        let mut rng = SplitMix64::new(42);
        let lim = reference.limits(true);
        let (mut worst_p, mut worst_r) = (0.0f64, 0.0f64);
        for _ in 0..10_000 {
            let q = rng.joints(&lim);
            let r = reference.fk(&q);
            for other in [&from_dh, &from_urdf] {
                let (dp, dr) = pose_gap(&r, &other.fk(&q));
                worst_p = worst_p.max(dp);
                worst_r = worst_r.max(dr);
            }
            // every URDF link frame is the matching ARMS.md body frame
            let a = reference.fk_all(&q);
            let b = from_urdf.fk_all(&q);
            for (x, y) in a.iter().zip(&b) {
                let (dp, dr) = pose_gap(x, y);
                assert!(dp < 1e-12 && dr < 1e-9);
            }
        }
        assert!(
            worst_p < 1e-9 && worst_r < 1e-9,
            "{name}: {worst_p} m, {worst_r} rad"
        );
    }
}

#[test]
fn fk_6dof_matches_numpy_reference() {
    // tests/ref/fk_numpy.py wrote this from its own reading of ARMS.md
    let text = std::fs::read_to_string(root().join("tests/ref/fk_6dof_numpy.csv")).unwrap();
    let chain = builtin("6dof");
    let mut rows = 0;
    for line in text.lines().skip(1) {
        let v: Vec<f64> = line.split(',').map(|t| t.parse().unwrap()).collect();
        let p = chain.fk(&v[..6]);
        let m = p.to_homogeneous();
        for r in 0..3 {
            for c in 0..4 {
                let want = v[6 + r * 4 + c];
                assert!(
                    (m[(r, c)] - want).abs() < 1e-12,
                    "row {rows}: {} vs {want}",
                    m[(r, c)]
                );
            }
        }
        rows += 1;
    }
    assert!(rows >= 100);
}

/// Finite-difference geometric Jacobian: linear part from the tool point,
/// angular part from the rotation vector of R(q+h) R(q-h)^T.
fn fd_jacobian(chain: &Chain, q: &[f64]) -> Vec<[f64; 6]> {
    let h = 1e-6;
    (0..q.len())
        .map(|j| {
            let mut qp = q.to_vec();
            let mut qm = q.to_vec();
            qp[j] += h;
            qm[j] -= h;
            let (a, b) = (chain.fk(&qp), chain.fk(&qm));
            let v = (a.translation.vector - b.translation.vector) / (2.0 * h);
            let w = rotation_error(&a.rotation, &b.rotation) / (2.0 * h);
            [v.x, v.y, v.z, w.x, w.y, w.z]
        })
        .collect()
}

#[test]
fn jacobian_and_manipulability_match_finite_differences() {
    for name in ["4dof", "6dof"] {
        let chain = builtin(name);
        let mut rng = SplitMix64::new(7);
        for _ in 0..200 {
            let q = rng.joints(&chain.limits(true));
            let j = chain.jacobian(&q);
            let f = fd_jacobian(&chain, &q);
            for (a, b) in j.iter().zip(&f) {
                for k in 0..6 {
                    assert!((a[k] - b[k]).abs() < 1e-7, "{name}: {a:?} vs {b:?}");
                }
            }
            if name == "6dof" {
                let m = Matrix6::from_fn(|r, c| f[c][r]);
                let w = manipulability(&j, &[0, 1, 2, 3, 4, 5]);
                assert!((w - m.determinant().abs()).abs() < 1e-8 * (1.0 + w), "{w}");
            }
        }
    }
}

#[test]
fn modified_and_standard_dh_match_planar_closed_form() {
    let (l1, l2) = (0.3, 0.2);
    let std_json = format!(
        r#"{{"name":"p","links":[{{"a":{l1},"alpha":0,"d":0,"qlim":[-3,3]}},{{"a":{l2},"alpha":0,"d":0,"qlim":[-3,3]}}]}}"#
    );
    let mod_json = format!(
        r#"{{"name":"p","convention":"modified","tool":{{"xyz":[{l2},0,0],"rpy":[0,0,0]}},
            "links":[{{"a":0,"alpha":0,"d":0,"qlim":[-3,3]}},{{"a":{l1},"alpha":0,"d":0,"qlim":[-3,3]}}]}}"#
    );
    for text in [std_json, mod_json] {
        let c = DhModel::from_json_str(&text, "t")
            .unwrap()
            .to_chain("t")
            .unwrap();
        for (q1, q2) in [(0.3, -1.1), (2.0, 0.5), (-2.5, 2.9)] {
            let p = c.fk(&[q1, q2]).translation.vector;
            let want = Vector3::new(
                l1 * f64::cos(q1) + l2 * f64::cos(q1 + q2),
                l1 * f64::sin(q1) + l2 * f64::sin(q1 + q2),
                0.0,
            );
            assert!((p - want).norm() < 1e-12, "{p} vs {want}");
        }
    }
}

#[test]
fn urdf_prismatic_continuous_and_fixed_joints() {
    let text =
        std::fs::read_to_string(root().join("tests/data/kinematics/slider_turn.urdf")).unwrap();
    let c = urdf::chain_from_urdf_str(&text, "slider_turn.urdf").unwrap();
    assert_eq!(c.dof(), 2);
    assert_eq!(c.limits(false)[0], (0.0, 0.5));
    assert_eq!(c.limits(false)[1], (f64::NEG_INFINITY, f64::INFINITY));
    // base -> slide along z by s -> turn about z by t -> tool 0.1 along x
    for (s, t) in [(0.2, 1.0), (0.45, -4.0)] {
        let p = c.fk(&[s, t]).translation.vector;
        let want = Vector3::new(0.1 * f64::cos(t), 0.1 * f64::sin(t), 0.05 + s);
        assert!((p - want).norm() < 1e-12, "{p} vs {want}");
    }
    assert!(c.check_joints(&[0.6, 0.0]).is_err());
}

struct IkStats {
    success: f64,
    mean_iters: f64,
    mean_starts: f64,
}

fn target_ok(chain: &Chain, q: &[f64], t: &Isometry3<f64>, task: Task) -> bool {
    if chain.check_joints(q).is_err() {
        return false;
    }
    let p = chain.fk(q);
    let (dp, dr) = pose_gap(t, &p);
    let dr = match task {
        Task::Pose => dr,
        Task::Position => 0.0,
        Task::Direction => (t.rotation * Vector3::z()).angle(&(p.rotation * Vector3::z())),
    };
    dp < 1e-4 && dr < 1e-3
}

fn ik_stats(name: &str, task: Task, restarts: usize, n: usize) -> IkStats {
    let chain = builtin(name);
    let mut rng = SplitMix64::new(2024);
    let lim = chain.limits(true);
    let opts = IkOptions {
        task,
        restarts,
        ..IkOptions::default()
    };
    let mut solver = IkSolver::new(&chain);
    let (mut ok, mut it, mut st) = (0, 0, 0);
    for _ in 0..n {
        let t = chain.fk(&rng.joints(&lim));
        let s = solver.solve(&t, &chain.q_home, &opts).unwrap();
        // independent check (FK again), not the solver's own flag
        let good = target_ok(&chain, &s.joints, &t, task);
        assert_eq!(good, s.converged || good);
        ok += good as usize;
        it += s.iterations;
        st += s.starts;
    }
    let n = n as f64;
    let r = IkStats {
        success: ok as f64 / n,
        mean_iters: it as f64 / n,
        mean_starts: st as f64 / n,
    };
    println!(
        "IK {name} {:9} restarts {restarts:3}: success {:.2} %, mean iterations {:.1}, mean starts {:.2}",
        task.name(),
        100.0 * r.success,
        r.mean_iters,
        r.mean_starts
    );
    r
}

#[test]
fn ik_success_on_10k_random_reachable_targets() {
    let single = ik_stats("6dof", Task::Pose, 0, 10_000);
    assert!(single.success > 0.5);
    assert!(ik_stats("6dof", Task::Pose, 50, 10_000).success >= 0.995);
    ik_stats("6dof", Task::Position, 0, 10_000);
    ik_stats("6dof", Task::Direction, 0, 10_000);
    for task in [Task::Position, Task::Direction] {
        ik_stats("4dof", task, 0, 10_000);
        let s = ik_stats("4dof", task, 50, 10_000);
        assert!(s.success >= 0.995, "4dof {}: {}", task.name(), s.success);
        assert!(s.mean_iters > 0.0 && s.mean_starts >= 1.0);
    }
}

#[test]
fn ik_warm_start_converges_in_few_iterations() {
    let chain = builtin("6dof");
    let mut rng = SplitMix64::new(5);
    let lim = chain.limits(true);
    let mut solver = IkSolver::new(&chain);
    let mut total = 0;
    for _ in 0..1000 {
        let q = rng.joints(&lim);
        let t = chain.fk(&q);
        let seed: Vec<f64> = q
            .iter()
            .zip(&lim)
            .map(|(v, (lo, hi))| (v + 0.05 * (rng.uniform() - 0.5)).clamp(*lo, *hi))
            .collect();
        let s = solver.solve(&t, &seed, &IkOptions::default()).unwrap();
        assert!(target_ok(&chain, &s.joints, &t, Task::Pose));
        total += s.iterations;
    }
    assert!(
        (total as f64 / 1000.0) < 10.0,
        "mean {}",
        total as f64 / 1000.0
    );
}

#[test]
fn ik_stays_within_limits_for_unreachable_targets() {
    let chain = builtin("4dof");
    let t = Isometry3::from_parts(
        nalgebra::Translation3::new(2.0, 0.0, 0.0),
        UnitQuaternion::identity(),
    );
    let s = IkSolver::new(&chain)
        .solve(
            &t,
            &chain.q_home,
            &IkOptions {
                task: Task::Position,
                restarts: 3,
                ..IkOptions::default()
            },
        )
        .unwrap();
    assert!(!s.converged);
    assert!(chain.check_joints(&s.joints).is_ok());
}

fn run(args: &[&str]) -> (i32, String, String) {
    let o = bin().args(args).output().unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn assert_bad_input(args: &[&str], needle: &str) {
    let (code, out, err) = run(args);
    assert_eq!(code, 2, "{args:?}: {out} {err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.starts_with("error: ") && err.contains(needle), "{err}");
}

#[test]
fn cli_bad_input_exits_2_with_one_line() {
    let d = root().join("tests/data/kinematics");
    let f = |n: &str| d.join(n).to_str().unwrap().to_string();
    assert_bad_input(&["arm", "info", "--arm", &f("cycle.urdf")], "cycle");
    assert_bad_input(
        &["arm", "info", "--arm", &f("missing_parent.urdf")],
        "does not exist",
    );
    assert_bad_input(&["arm", "info", "--arm", &f("nan.dh.json")], "nan.dh.json");
    assert_bad_input(&["arm", "info", "--arm", "no_such.urdf"], "no_such.urdf");
    assert_bad_input(&["arm", "info", "--arm", "7dof"], "unknown arm");
    assert_bad_input(
        &[
            "arm",
            "ik",
            "--arm",
            "6dof",
            "--target",
            "0.1,0.1,0.3,0,0,0,0.9",
        ],
        "norm",
    );
    assert_bad_input(
        &["arm", "fk", "--arm", "4dof", "--joints", "0,2.0,0,0"],
        "J1",
    );
    assert_bad_input(
        &["arm", "fk", "--arm", "4dof", "--joints", "0,0,0"],
        "expected 4",
    );
    assert_bad_input(
        &["arm", "fk", "--arm", "4dof", "--joints", "0,x,0,0"],
        "not a number",
    );
}

#[test]
fn cli_fk_ik_info_reach_json() {
    let chain = builtin("6dof");
    let q = [0.3, -0.5, 0.7, 0.2, 0.4, -0.3];
    let qs = "0.3,-0.5,0.7,0.2,0.4,-0.3";
    let (code, out, _) = run(&[
        "arm", "fk", "--arm", "6dof", "--joints", qs, "--all", "--json",
    ]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let want = chain.fk(&q);
    let xyz: Vec<f64> = serde_json::from_value(v["tool"]["xyz"].clone()).unwrap();
    assert!((Vector3::from_column_slice(&xyz) - want.translation.vector).norm() < 1e-12);
    assert_eq!(v["links"].as_array().unwrap().len(), chain.links.len());

    let x = aerograsp::kinematics::pose_to_xyz_quat(&want);
    let target: Vec<String> = x.iter().map(|v| format!("{v:.17}")).collect();
    let (code, out, _) = run(&[
        "arm",
        "ik",
        "--arm",
        "6dof",
        "--target",
        &target.join(","),
        "--json",
    ]);
    assert_eq!(code, 0, "{out}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["converged"], true);
    let qa: Vec<f64> = serde_json::from_value(v["joints"].clone()).unwrap();
    assert!(target_ok(&chain, &qa, &want, Task::Pose));

    let (code, out, _) = run(&["arm", "info", "--arm", "4dof", "--json"]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["dof"], 4);

    let png = std::env::temp_dir().join(format!("aerograsp_reach_{}.png", std::process::id()));
    let (code, out, err) = run(&[
        "arm",
        "reach",
        "--arm",
        "4dof",
        "--samples",
        "20000",
        "--json",
        "--plot",
        png.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(v["both_front_below_volume_m3"].as_f64().unwrap() > 0.001);
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    let _ = std::fs::remove_file(&png);
}

#[test]
fn builtin_names_load_the_model_files() {
    for (name, text) in [
        ("4dof", hecatonquiros::ARM_4DOF_DH),
        ("6dof", hecatonquiros::ARM_6DOF_DH),
    ] {
        let file = format!("models/arm_{name}.urdf");
        let from_file = model_file::load_arm(root().join(&file).to_str().unwrap()).unwrap();
        assert_eq!(from_file.links, builtin(name).links);
        let dh = DhModel::from_json_str(text, name).unwrap();
        assert_eq!(dh.links.len(), builtin(name).dof());
    }
}
