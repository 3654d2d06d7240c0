//! The `icp` subcommand: missing normals, NaN points, bad inputs.

#[allow(unused_imports)]
use super::*;

/// A target box (no normals in the file: the CLI computes them), and a
/// source moved by `truth` (target_from_source), written as PLY files.
pub(super) fn cli_clouds(
    dir: &std::path::Path,
    nan_rows: usize,
) -> (String, String, Isometry3<f64>) {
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

pub(super) fn pose_of(j: &serde_json::Value) -> Isometry3<f64> {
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
    crate::util::assert_json_shape("icp", &j);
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
