//! `report` and `ape` (evo's figure on TUM fr1/xyz, closed forms) and
//! replays of short `sim-record` bags, scored against the bag's
//! motion-capture truth: in process through `aerograsp::replay::run`,
//! and through the `pose-replay` command line where its flags, files,
//! messages and exit codes are what is tested.

use aerograsp::recording::tum::{self, TumPose};
use aerograsp::report::{self, Align};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::util::{aerograsp, json, root, stderr};

fn traj(name: &str) -> std::path::PathBuf {
    root().join("datasets/trajectories").join(name)
}

#[test]
fn ape_reproduces_evo_on_fr1_xyz_rgbdslam() {
    let gt = tum::read(&traj("freiburg1_xyz-groundtruth.txt")).unwrap();
    let est = tum::read(&traj("freiburg1_xyz-rgbdslam.txt")).unwrap();
    let r = report::ape(&gt, &est, Align::Se3, 0.01).unwrap();
    // evo_ape tum freiburg1_xyz-groundtruth.txt freiburg1_xyz-rgbdslam.txt -a
    assert!(
        (r.translation.rmse - 0.013470).abs() < 1e-6,
        "{}",
        r.translation.rmse
    );
    assert_eq!(r.pairs.len(), r.translation.n);
}

#[test]
fn ape_cli_json_matches_the_library() {
    let g = traj("freiburg1_xyz-groundtruth.txt");
    let e = traj("freiburg1_xyz-rgbdslam.txt");
    let o = aerograsp(&["ape", g.to_str().unwrap(), e.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json(&o);
    crate::util::assert_json_shape("ape", &j);
    let rmse = j["translation_m"]["rmse"].as_f64().unwrap();
    assert!((rmse - 0.013470).abs() < 1e-6, "{rmse}");
    for k in ["mean", "median", "std", "min", "max", "sse", "n"] {
        assert!(j["translation_m"][k].is_number(), "{k}");
    }
    // Unaligned: Umeyama minimises the squared error, so never better.
    let o = aerograsp(&[
        "ape",
        g.to_str().unwrap(),
        e.to_str().unwrap(),
        "--align",
        "none",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(json(&o)["translation_m"]["rmse"].as_f64().unwrap() > rmse);
}

#[test]
fn ape_bad_input_exits_2_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.tum");
    std::fs::write(&bad, "0 1 2 3\n").unwrap();
    let g = traj("freiburg1_xyz-groundtruth.txt");
    for args in [
        vec!["ape", g.to_str().unwrap(), bad.to_str().unwrap()],
        vec!["ape", g.to_str().unwrap(), "/nonexistent.tum"],
        vec![
            "ape",
            g.to_str().unwrap(),
            g.to_str().unwrap(),
            "--max-diff=-1",
        ],
    ] {
        let o = aerograsp(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert_eq!(stderr(&o).trim_end().lines().count(), 1, "{}", stderr(&o));
    }
    // Epochs that never meet.
    let shifted = dir.path().join("shifted.tum");
    let mut p = tum::read(&g).unwrap();
    for x in &mut p {
        x.t += 1000.0;
    }
    tum::write(&shifted, &p).unwrap();
    let o = aerograsp(&["ape", g.to_str().unwrap(), shifted.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("no estimate stamp"), "{}", stderr(&o));
}

fn pose(t: [f64; 3], axis: Vector3<f64>, angle: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_scaled_axis(axis * angle),
    )
}

#[test]
fn umeyama_recovers_a_known_rigid_transform_and_ape_is_zero() {
    let known = pose(
        [0.3, -1.2, 2.0],
        Vector3::new(1.0, 2.0, -0.5).normalize(),
        0.7,
    );
    let gt: Vec<TumPose> = (0..50)
        .map(|k| {
            let s = k as f64 * 0.1;
            TumPose {
                t: s,
                pose: pose([s.sin(), (2.0 * s).cos(), 0.3 * s], Vector3::z(), s),
            }
        })
        .collect();
    // estimate = known^-1 * gt, stamps off by 3 ms.
    let est: Vec<TumPose> = gt
        .iter()
        .map(|p| TumPose {
            t: p.t + 0.003,
            pose: known.inverse() * p.pose,
        })
        .collect();
    let r = report::ape(&gt, &est, Align::Se3, 0.01).unwrap();
    assert_eq!(r.pairs.len(), 50);
    assert!(r.translation.rmse < 1e-9, "{}", r.translation.rmse);
    assert!(r.rotation_deg.rmse < 1e-6);
    assert!((r.alignment.translation.vector - known.translation.vector).norm() < 1e-9);
    // Unaligned APE equals the closed form |t_gt - known^-1 t_gt| per pose.
    let r = report::ape(&gt, &est, Align::None, 0.01).unwrap();
    let first = (gt[0].pose.translation.vector - est[0].pose.translation.vector).norm();
    assert!((r.translation_errors[0] - first).abs() < 1e-12);
    // A window smaller than the offset: nothing matches.
    assert!(report::ape(&gt, &est, Align::Se3, 0.002).is_err());
}

#[test]
fn stats_median_std_closed_form() {
    let s = report::Stats::of(&[1.0, 2.0, 3.0, 4.0]).unwrap();
    assert_eq!(s.median, 2.5);
    assert!((s.rmse - 7.5f64.sqrt()).abs() < 1e-12);
    assert!((s.std - 1.25f64.sqrt()).abs() < 1e-12);
    assert_eq!((s.min, s.max, s.n), (1.0, 4.0, 4));
}

#[test]
fn interpolation_is_linear_and_slerp_and_refuses_gaps() {
    let a = TumPose {
        t: 0.0,
        pose: pose([0.0, 0.0, 0.0], Vector3::z(), 0.0),
    };
    let b = TumPose {
        t: 1.0,
        pose: pose([1.0, 2.0, 0.0], Vector3::z(), 1.0),
    };
    let c = TumPose {
        t: 5.0,
        pose: pose([1.0, 2.0, 0.0], Vector3::z(), 1.0),
    };
    let p = report::interpolate(&[a, b, c], 0.25, 1.5).unwrap();
    assert!((p.translation.vector - Vector3::new(0.25, 0.5, 0.0)).norm() < 1e-12);
    assert!((p.rotation.angle() - 0.25).abs() < 1e-12);
    assert!(report::interpolate(&[a, b, c], 3.0, 1.5).is_none());
    assert!(report::interpolate(&[a, b, c], -0.1, 1.5).is_none());
    assert!(report::interpolate(&[a, b, c], 5.0, 1.5).is_some());
}

#[test]
fn add_s_is_zero_for_a_symmetric_flip_and_the_offset_for_a_shift() {
    // A square in the xy plane: a 90-degree turn about z maps it onto itself.
    let model: Vec<Point3<f64>> = [[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]]
        .iter()
        .map(|&[x, y]| Point3::new(x, y, 0.0))
        .collect();
    let truth = Isometry3::translation(0.0, 0.0, 2.0);
    let turned = truth * pose([0.0; 3], Vector3::z(), std::f64::consts::FRAC_PI_2);
    assert!(report::add_s(&model, &truth, &turned).unwrap() < 1e-12);
    let shifted = Isometry3::translation(0.0, 0.0, 2.1);
    assert!((report::add_s(&model, &truth, &shifted).unwrap() - 0.1).abs() < 1e-12);
}

mod pose_replay {
    use aerograsp::recording::msgs::{Image, PoseStamped, TfMessage};
    use aerograsp::recording::tum;
    use aerograsp::recording::{topics, Bag};
    use aerograsp::replay::{ReplayOptions, ReplayReport};
    use nalgebra::{Isometry3, Point3, Vector3};
    use std::path::{Path, PathBuf};

    use crate::util::{aerograsp, json, stderr, ycb_mesh};

    const DRILL: &str = "ycb_035_power_drill.stl";

    fn record(dir: &Path, seconds: &str) -> PathBuf {
        record_along(dir, seconds, "front:1.0")
    }

    fn record_along(dir: &Path, seconds: &str, trajectory: &str) -> PathBuf {
        let out = dir.join("drill.mcap");
        let o = aerograsp(&[
            "sim-record",
            "--mesh",
            ycb_mesh(DRILL).to_str().unwrap(),
            "--trajectory",
            trajectory,
            "--duration",
            seconds,
            "--seed",
            "3",
            "--out",
            out.to_str().unwrap(),
            "--json",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        out
    }

    /// The truth straight from the bag's mocap messages at a camera stamp
    /// (mocap at 120 Hz shares every 4th stamp with the 30 Hz camera, so no
    /// interpolation: independent of `report::interpolate`).
    fn truth_from_bag(bag: &Bag) -> Vec<(u64, Isometry3<f64>)> {
        let read = |t: &str| -> Vec<(u64, Isometry3<f64>)> {
            bag.read::<PoseStamped>(t)
                .unwrap()
                .map(|m| {
                    let m = m.unwrap().msg;
                    (m.header.stamp.to_nanos(), m.pose.to_isometry().unwrap())
                })
                .collect()
        };
        let obj = read(topics::MOCAP_OBJECT);
        let uav = read(topics::MOCAP_UAV);
        let tf = bag
            .read::<TfMessage>(topics::TF_STATIC)
            .unwrap()
            .next()
            .unwrap()
            .unwrap()
            .msg
            .transforms[0]
            .transform
            .to_isometry()
            .unwrap();
        obj.iter()
            .zip(&uav)
            .map(|((t, wo), (t2, wb))| {
                assert_eq!(t, t2);
                (*t, (wb * tf).inverse() * wo)
            })
            .collect()
    }

    #[test]
    fn replay_of_a_drill_bag_is_within_2cm_of_mocap_per_axis() {
        let dir = tempfile::tempdir().unwrap();
        let bag_path = record(dir.path(), "1");
        let tum_dir = dir.path().join("tum");
        let out = dir.path().join("est.mcap");
        let o = aerograsp(&[
            "pose-replay",
            "--init-from-mocap",
            "true",
            bag_path.to_str().unwrap(),
            "--mesh",
            ycb_mesh(DRILL).to_str().unwrap(),
            "--tum",
            tum_dir.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--plot",
            dir.path().join("plots").to_str().unwrap(),
            "--json",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        for f in ["axes.png", "trajectory.png"] {
            let png = std::fs::read(dir.path().join("plots").join(f)).unwrap();
            assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{f}");
        }
        let j = json(&o);
        for k in [
            "frames",
            "frames_tracked",
            "lost_episodes",
            "rmse_x",
            "rmse_y",
            "rmse_z",
            "rmse_position",
            "rmse_rotation_deg",
            "add_s",
        ] {
            assert!(j[k].is_number(), "{k}: {j}");
        }
        for k in ["decode", "cloud", "model", "icp", "filter", "total"] {
            assert!(j["ms_per_frame"][k].is_number(), "{k}");
        }
        assert_eq!(j["frames"], 30);
        assert!(j["frames_tracked"].as_u64().unwrap() >= 27, "{j}");
        let rmse = j["rmse_position"].as_f64().unwrap();
        assert!(rmse < 0.02, "position RMSE {rmse} m");
        assert!(j["rmse_rotation_deg"].as_f64().unwrap() < 5.0, "{j}");

        // Independent scoring: the estimate file against the bag's mocap.
        let bag = Bag::open(&bag_path).unwrap();
        let truth = truth_from_bag(&bag);
        let est = tum::read(&tum_dir.join("estimate.tum")).unwrap();
        let mut sq = [0.0f64; 3];
        for e in &est {
            let ns = (e.t * 1e9).round() as u64;
            // TUM stamps carry 9 decimals of a 1.7e9 s epoch: within 1 us.
            let (_, g) = truth
                .iter()
                .find(|(t, _)| t.abs_diff(ns) < 1000)
                .unwrap_or_else(|| panic!("no mocap at {ns}"));
            let d = e.pose.translation.vector - g.translation.vector;
            for k in 0..3 {
                sq[k] += d[k] * d[k];
            }
        }
        let n = est.len() as f64;
        for (k, key) in ["rmse_x", "rmse_y", "rmse_z"].iter().enumerate() {
            let mine = (sq[k] / n).sqrt();
            let theirs = j[key].as_f64().unwrap();
            assert!((mine - theirs).abs() < 2e-4, "{key}: {mine} vs {theirs}");
            assert!(mine < 0.02, "{key} {mine}");
        }
        // ape on the written files, unaligned, is the same position RMSE.
        let o = aerograsp(&[
            "ape",
            tum_dir.join("truth.tum").to_str().unwrap(),
            tum_dir.join("estimate.tum").to_str().unwrap(),
            "--align",
            "none",
            "--json",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let ape = json(&o)["translation_m"]["rmse"].as_f64().unwrap();
        assert!((ape - rmse).abs() < 1e-6, "{ape} vs {rmse}");
        // --out: one PoseStamped per estimate.
        let out_bag = Bag::open(&out).unwrap();
        assert_eq!(
            out_bag.read::<PoseStamped>("/object/pose").unwrap().count(),
            est.len()
        );
        let clouds = out_bag
            .read::<aerograsp::recording::msgs::PointCloud2>("/object/model_cloud")
            .unwrap()
            .count();
        assert_eq!(clouds, est.len());
    }

    #[test]
    fn replay_bad_input_exits_2_with_one_line() {
        let dir = tempfile::tempdir().unwrap();
        let bag_path = record(dir.path(), "0.1");
        let b = bag_path.to_str().unwrap();
        let m = ycb_mesh(DRILL);
        let m = m.to_str().unwrap();
        let cases: Vec<(Vec<&str>, &str)> = vec![
            (
                vec![b, "--mesh", m, "--topics", "depth=/nope"],
                "/camera/color/image_raw",
            ),
            (vec!["/nonexistent.mcap", "--mesh", m], "nonexistent"),
            (vec![b, "--mesh", m, "--model", "x.onnx"], "x.onnx"),
            (vec![b, "--mesh", m, "--class", "cup"], "--model"),
            (
                vec![b, "--mesh", m, "--symmetry-axis", "0,0"],
                "--symmetry-axis",
            ),
            (vec![b, "--mesh", m, "--topics", "bogus=/x"], "unknown key"),
            // Wrong encoding: the colour stream read as depth.
            (
                vec![b, "--mesh", m, "--topics", "depth=/camera/color/image_raw"],
                "rgb8",
            ),
            // No motion capture: a topic of another type.
            (
                vec![
                    b,
                    "--mesh",
                    m,
                    "--topics",
                    "mocap_object=/camera/camera_info",
                ],
                "/camera/camera_info",
            ),
        ];
        for (args, needle) in cases {
            let mut all = vec!["pose-replay", "--init-from-mocap", "true"];
            all.extend(args);
            let o = aerograsp(&all);
            let e = stderr(&o);
            assert_eq!(o.status.code(), Some(2), "{all:?}: {e}");
            let lines: Vec<&str> = e.lines().filter(|l| !l.starts_with("warning")).collect();
            assert_eq!(lines.len(), 1, "{e}");
            assert!(lines[0].contains(needle), "{all:?}: {e}");
        }
    }

    #[test]
    fn replay_loses_the_object_out_of_view_and_reacquires_it() {
        let dir = tempfile::tempdir().unwrap();
        // A 0.45 m circle at 1 m: out of view about a fifth of the time.
        let bag = record_along(dir.path(), "4", "circle:1.1,0,1.45,0.45,4");
        let o = ReplayOptions {
            init_from_mocap: true,
            ..ReplayOptions::new(&bag, ycb_mesh(DRILL))
        };
        let j = aerograsp::replay::run(&o, &mut |_, _| {}).unwrap().report;
        let t = &j.tally;
        assert!(t.lost_episodes >= 1, "{j:?}");
        assert_eq!(t.reacquisitions, t.lost_episodes, "{j:?}");
        assert!(t.frames_tracked < 120, "{j:?}");
        // Out of view there is no region; what is counted apart (ICP that
        // ran out of correspondences) cannot exceed the frames.
        let (none, failed) = (t.frames_without_region, t.frames_registration_failed);
        assert!(none >= 1 && none + failed <= t.frames, "{j:?}");
        assert!(j.scores.rmse_position_tracking.unwrap() < 0.005, "{j:?}");
        // From the 5th frame after each re-acquisition on, every estimate.
        let after = j.scores.rmse_position_after_reacquisition.unwrap();
        assert!(after < 0.005, "{j:?}");
    }

    #[test]
    fn a_truncated_bag_replays_to_its_last_whole_message_and_says_so() {
        let dir = tempfile::tempdir().unwrap();
        let bag = record(dir.path(), "0.5");
        let bytes = std::fs::read(&bag).unwrap();
        let cut = dir.path().join("cut.mcap");
        std::fs::write(&cut, &bytes[..bytes.len() * 3 / 4]).unwrap();
        let o = ReplayOptions {
            init_from_mocap: true,
            ..ReplayOptions::new(&cut, ycb_mesh(DRILL))
        };
        let r = aerograsp::replay::run(&o, &mut |_, _| {}).unwrap();
        let said = r.warnings.join("\n");
        assert!(said.contains(cut.to_str().unwrap()), "{said}");
        let frames = r.report.tally.frames;
        assert!((1..15).contains(&frames), "{frames}");
        // Without a detector and without the truth there is nothing to
        // start the track from: said before the bag is read.
        let e = aerograsp::replay::run(&ReplayOptions::new(&cut, ycb_mesh(DRILL)), &mut |_, _| {})
            .unwrap_err();
        assert!(
            matches!(e, aerograsp::replay::ReplayError::NoDetector),
            "{e}"
        );
        assert!(!e.is_failed_check());
    }

    #[test]
    fn ten_percent_dropped_frames_keep_the_moving_drill_within_5mm_and_2deg() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("drop.mcap");
        let o = aerograsp(&[
            "sim-record",
            "--mesh",
            ycb_mesh(DRILL).to_str().unwrap(),
            "--trajectory",
            "circle:1.1,0,1.45,0.15,4",
            "--uav-oscillation",
            "0.05,1",
            "--duration",
            "3",
            "--seed",
            "3",
            "--drop",
            "0.1",
            "--out",
            out.to_str().unwrap(),
            "--json",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let s = json(&o);
        let written = s["frames"].as_u64().unwrap();
        let dropped = s["frames_dropped"].as_u64().unwrap();
        assert_eq!(written + dropped, 90);
        assert!((2..=20).contains(&dropped), "{dropped} of 90 dropped");
        // The frames left keep their true stamps, start + k / 30 s.
        let bag = Bag::open(&out).unwrap();
        let start = 1_700_000_000_000_000_000u64;
        let ks: Vec<u64> = bag
            .read::<Image>(topics::DEPTH)
            .unwrap()
            .map(|m| {
                let ns = m.unwrap().msg.header.stamp.to_nanos();
                let k = ((ns - start) as f64 * 30e-9).round() as u64;
                assert_eq!(ns, start + (k as f64 / 30.0 * 1e9).round() as u64);
                k
            })
            .collect();
        assert_eq!(ks.len() as u64, written);
        assert!(ks.windows(2).all(|w| w[1] > w[0]));
        let gaps: u64 = ks.windows(2).map(|w| w[1] - w[0] - 1).sum();
        assert_eq!(gaps + ks[0] + (89 - ks[ks.len() - 1]), dropped);
        // Filtered in the camera frame, and in the world (--ego-motion).
        for ego in [None, Some("--ego-motion")] {
            let mesh = ycb_mesh(DRILL);
            let mut args = vec![
                "pose-replay",
                "--init-from-mocap",
                "true",
                out.to_str().unwrap(),
                "--mesh",
                mesh.to_str().unwrap(),
                "--json",
            ];
            args.extend(ego);
            let o = aerograsp(&args);
            assert!(o.status.success(), "{}", stderr(&o));
            let j = json(&o);
            assert_eq!(j["ego_motion"], ego.is_some());
            assert_eq!(j["frames"].as_u64().unwrap(), written);
            assert_eq!(j["lost_episodes"], 0, "{j}");
            let rp = j["rmse_position"].as_f64().unwrap();
            assert!(rp <= 0.005, "{ego:?}: position RMSE {rp} m: {j}");
            let rr = j["rmse_rotation_deg"].as_f64().unwrap();
            assert!(rr <= 2.0, "{ego:?}: rotation RMSE {rr} deg: {j}");
        }
    }

    #[test]
    fn replay_with_the_fastestdet_detector_runs_and_counts_its_fallbacks() {
        let dir = tempfile::tempdir().unwrap();
        let bag = record(dir.path(), "0.5");
        let model = crate::util::root().join("datasets/models/FastestDet.onnx");
        let mesh = ycb_mesh(DRILL);
        let o = aerograsp(&[
            "pose-replay",
            "--init-from-mocap",
            "true",
            bag.to_str().unwrap(),
            "--mesh",
            mesh.to_str().unwrap(),
            "--json",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let plain = json(&o);
        assert!(plain["detector"].is_null());
        // With no --class the object's class is the mesh's name: the COCO
        // model has none, and says which it has.
        let o = aerograsp(&[
            "pose-replay",
            bag.to_str().unwrap(),
            "--mesh",
            mesh.to_str().unwrap(),
            "--model",
            model.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        let e = stderr(&o);
        let lines: Vec<&str> = e.lines().filter(|l| !l.starts_with("warning")).collect();
        assert_eq!(lines.len(), 1, "{e}");
        assert!(
            lines[0].contains("no class \"ycb_035_power_drill\"") && lines[0].contains("person"),
            "{e}"
        );
        for class in ["person", "bottle", "0"] {
            let args = vec![
                "pose-replay",
                "--init-from-mocap",
                "true",
                bag.to_str().unwrap(),
                "--mesh",
                mesh.to_str().unwrap(),
                "--json",
                "--model",
                model.to_str().unwrap(),
                "--class",
                class,
            ];
            let o = aerograsp(&args);
            if o.status.code() == Some(1) {
                // Never detected: one line that says so, no metrics.
                let e = stderr(&o);
                assert!(e.contains("the detector never found"), "{e}");
                assert!(
                    o.stdout.is_empty(),
                    "{}",
                    String::from_utf8_lossy(&o.stdout)
                );
                continue;
            }
            assert!(o.status.success(), "{args:?}: {}", stderr(&o));
            let j = json(&o);
            let d = &j["detector"];
            let (boxes, fallback) = (
                d["frames_with_box"].as_u64().unwrap(),
                d["frames_fallback"].as_u64().unwrap(),
            );
            assert!(boxes > 0, "{j}");
            assert_eq!(boxes + fallback, j["frames"].as_u64().unwrap(), "{j}");
            assert!(
                d["frames_detector_missed"].as_u64().unwrap() <= fallback,
                "{j}"
            );
            assert!(j["ms_per_frame"]["detector"].as_f64().unwrap() > 0.0);
            // Boxes on the drill or ignored as off the prediction: the
            // estimate stays on the truth.
            let rp = j["rmse_position"].as_f64().unwrap();
            assert!(rp < 0.005, "{class:?}: {j}");
        }
        // A class the model does not have, and an index past its list.
        for c in ["no_such_class", "999"] {
            let o = aerograsp(&[
                "pose-replay",
                "--init-from-mocap",
                "true",
                bag.to_str().unwrap(),
                "--mesh",
                ycb_mesh(DRILL).to_str().unwrap(),
                "--model",
                model.to_str().unwrap(),
                "--class",
                c,
            ]);
            assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
            let e = stderr(&o);
            let lines: Vec<&str> = e.lines().filter(|l| !l.starts_with("warning")).collect();
            assert_eq!(lines.len(), 1, "{e}");
            assert!(lines[0].contains("FastestDet.onnx"), "{e}");
        }
    }

    /// A change to `pose-replay`'s defaults.
    type Tweak<'a> = &'a dyn Fn(&mut ReplayOptions);
    const DEFAULTS: Tweak = &|_| {};
    const NO_REFINE: Tweak = &|o| o.refine = false;

    /// Records `seconds` of `mesh` on `trajectory` with seed 2 and replays it
    /// with each `hold_degenerate` of `ratios` (plus `extra`).
    fn replay_ratios(
        dir: &Path,
        mesh: &str,
        record: &[&str],
        ratios: &[f64],
        extra: Tweak,
    ) -> Vec<ReplayReport> {
        let runs: Vec<_> = ratios
            .iter()
            .map(|&r| {
                move |o: &mut ReplayOptions| {
                    o.hold_degenerate = r;
                    extra(o)
                }
            })
            .collect();
        let runs: Vec<Tweak> = runs.iter().map(|f| f as Tweak).collect();
        replay_runs(dir, mesh, record, &runs)
    }

    /// Records `mesh` with `record` (seed 2), then replays it in process
    /// once per entry of `runs`, seeded from the truth; their reports.
    fn replay_runs(dir: &Path, mesh: &str, record: &[&str], runs: &[Tweak]) -> Vec<ReplayReport> {
        let mesh = ycb_mesh(mesh);
        let bag = dir.join("bag.mcap");
        let mut args = vec!["sim-record", "--mesh", mesh.to_str().unwrap()];
        args.extend(record);
        args.extend(["--seed", "2", "--out", bag.to_str().unwrap()]);
        let o = aerograsp(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        runs.iter()
            .map(|tweak| {
                let mut o = ReplayOptions {
                    init_from_mocap: true,
                    ..ReplayOptions::new(&bag, &mesh)
                };
                tweak(&mut o);
                aerograsp::replay::run(&o, &mut |_, _| {})
                    .unwrap_or_else(|e| panic!("{o:?}: {e}"))
                    .report
            })
            .collect()
    }

    /// [`replay_runs`] on a 3 s bag of `mesh` at `front:D` under the
    /// issue's 5 cm / 1 Hz sway.
    fn swaying_runs(dir: &Path, mesh: &str, distance: &str, runs: &[Tweak]) -> Vec<ReplayReport> {
        let trajectory = format!("front:{distance}");
        let record = [
            "--trajectory",
            trajectory.as_str(),
            "--uav-oscillation",
            "0.05,1",
            "--duration",
            "3",
        ];
        replay_runs(dir, mesh, &record, runs)
    }

    /// At least `percent` of the frames tracked and the 5 mm /
    /// 2 deg against the mocap; the rotation RMSE (deg).
    fn assert_bounds(j: &ReplayReport, percent: usize) -> f64 {
        let (t, f) = (j.tally.frames_tracked, j.tally.frames);
        assert!(t * 100 >= percent * f, "{t} of {f} frames tracked: {j:?}");
        let rp = j.scores.rmse_position.unwrap();
        let rr = j.scores.rmse_rotation_deg.unwrap();
        assert!(rp <= 0.005 && rr <= 2.0, "{rp} m, {rr} deg: {j:?}");
        rr
    }

    /// Every frame tracked and the bounds.
    fn assert_plain_bounds(j: &ReplayReport) -> f64 {
        assert_bounds(j, 100)
    }

    #[test]
    fn the_mug_at_1_5m_under_sway_meets_the_plain_bounds_by_its_outline_or_by_ego_motion() {
        // Upright, handle hidden: at 1.5 m the slide along its axis (camera
        // y, the sway's direction) is barely seen by the ICP. In the camera
        // frame the sway moves the mug along it, so it is not held, and the
        // ICP's estimate swings behind the sway (measured 5.78 mm, 5.49 mm
        // of it in y, on this bag). With --ego-motion the filter runs in the
        // world, where the mug is at rest: the slide is held, and 5 mm /
        // 2 deg hold against the mocap (measured 1.38 mm / 0.65 deg). The
        // default refinement sees the slide in the mug's outline (its rim
        // and base): the bounds hold in the camera frame too.
        let dir = tempfile::tempdir().unwrap();
        let runs = swaying_runs(
            dir.path(),
            "ycb_025_mug.stl",
            "1.5",
            &[
                &|o| {
                    o.ego_motion = true;
                    o.refine = false;
                },
                NO_REFINE,
                DEFAULTS,
            ],
        );
        let (w, c, r) = (&runs[0], &runs[1], &runs[2]);
        assert_plain_bounds(w);
        // The camera-frame ICP's error is along the axis, camera y.
        let (wy, cy) = (w.scores.rmse_y.unwrap(), c.scores.rmse_y.unwrap());
        assert!(
            cy > 3.0 * wy,
            "camera frame y {cy} m vs world {wy} m: {c:?}"
        );
        assert_plain_bounds(r);
        let ry = r.scores.rmse_y.unwrap();
        assert!(ry < 0.6 * cy, "refined y {ry} m vs ICP {cy} m: {r:?}");
    }

    #[test]
    fn the_mug_and_the_drill_at_2_5m_under_sway_meet_the_plain_bounds_in_the_camera_frame() {
        // The far end of the range (26 mm of depth error per pixel)
        // for its two smallest objects, in the camera frame of the swaying
        // UAV. The ICP alone misses: 9.23 mm / 6.22 deg (mug) and 8.44 mm /
        // 2.60 deg (drill) on 5 s bags (BENCHMARKS.md). Refined against the
        // rendered mesh, depth along the rays and the outline, both hold.
        for mesh in ["ycb_025_mug.stl", DRILL] {
            let dir = tempfile::tempdir().unwrap();
            let runs = swaying_runs(dir.path(), mesh, "2.5", &[DEFAULTS, NO_REFINE]);
            let (r, c) = (&runs[0], &runs[1]);
            // A registration may fail on a few frames at 2.5 m (45 crop points).
            assert_bounds(r, 95);
            let (rp, cp) = (
                r.scores.rmse_position.unwrap(),
                c.scores.rmse_position.unwrap(),
            );
            assert!(
                rp < 0.75 * cp,
                "{mesh}: refined {rp} m vs ICP {cp} m: {c:?}"
            );
        }
    }

    #[test]
    fn the_mug_drill_and_hammer_moving_at_2_5m_under_sway_meet_the_bounds_in_the_camera_frame() {
        // A 15 cm circle at 0.24 m/s, 2.5 m away, under the 5 cm / 1 Hz
        // sway, on 5 s bags. With the outline taken at edge pixels' centres
        // the mug's tilt towards the camera followed its height in the
        // image and missed the rotation bound (4.63 mm / 2.25 deg); on the
        // silhouette edges' sub-pixel outline, compared where the sensor
        // sees it, it holds. The hammer, lying across the view, leaves the
        // ICP under 30 points on some frames: the track coasted off at the
        // end of the bag (141 of 150 frames tracked, 12.1 mm) until those
        // frames were refined from the seed (BENCHMARKS.md).
        for mesh in ["ycb_025_mug.stl", DRILL, "ycb_048_hammer.stl"] {
            assert_bounds(
                &default_run_on_5s_sway(mesh, "circle:2.6,0,1.45,0.15,4"),
                95,
            );
        }
    }

    #[test]
    fn the_mug_15cm_above_the_optical_axis_at_2_5m_meets_the_bounds_in_the_camera_frame() {
        // Seen 3.4 deg from below, its bottom spans 5 cm of depth within a
        // pixel and the sensor drops it. The outline compared there made
        // the estimate tilt its bottom out of view (4.39 mm / 2.18 deg;
        // 4.99 / 2.99 with the outline at edge pixels' centres); compared
        // only where the sensor sees the surface just inside the outline,
        // the bounds hold (BENCHMARKS.md).
        let j = default_run_on_5s_sway("ycb_025_mug.stl", "static:2.6,0,1.60");
        assert_bounds(&j, 95);
    }

    /// `pose-replay` with its defaults on a 5 s bag of `mesh` along
    /// `trajectory` under the 5 cm / 1 Hz sway.
    fn default_run_on_5s_sway(mesh: &str, trajectory: &str) -> ReplayReport {
        let dir = tempfile::tempdir().unwrap();
        let record = [
            "--trajectory",
            trajectory,
            "--uav-oscillation",
            "0.05,1",
            "--duration",
            "5",
        ];
        replay_runs(dir.path(), mesh, &record, &[DEFAULTS]).remove(0)
    }

    #[test]
    fn the_pitcher_at_2_5m_under_sway_meets_the_plain_bounds_with_ego_motion() {
        // The far end of the range, with its 5 cm / 1 Hz sway: the
        // D435's error is 26 mm per pixel. In the world frame (the camera's
        // pose from the UAV's mocap) the pooled, line-of-sight registration
        // meets 5 mm / 2 deg against the object's mocap (measured 2.79 mm /
        // 0.61 deg; 8.40 mm in the camera frame, BENCHMARKS.md).
        let dir = tempfile::tempdir().unwrap();
        let runs = swaying_runs(
            dir.path(),
            "ycb_019_pitcher_base.stl",
            "2.5",
            &[&|o| o.ego_motion = true],
        );
        assert_plain_bounds(&runs[0]);
    }

    #[test]
    fn the_drill_at_2m_with_5cm_sway_meets_the_plain_bounds_with_ray_scaled_correspondences() {
        // The ICP's own figures (--refine false). At 2 m the D435's depth
        // error (16.5 mm per pixel) is larger than the drill's detail. The crop pooled over pixel blocks averages it
        // along the rays, and the default correspondences count distance
        // along the line of sight at half weight: the 5 mm / 2 deg
        // hold against the mocap. Euclidean correspondences (--ray-scale 1)
        // pair noise behind the surface with side walls, a pull that turns
        // the estimate (measured 5.06 mm / 2.05 deg on this bag, against
        // 4.38 mm / 1.17 deg; BENCHMARKS.md).
        let dir = tempfile::tempdir().unwrap();
        let runs = swaying_runs(
            dir.path(),
            DRILL,
            "2.0",
            &[NO_REFINE, &|o| {
                o.refine = false;
                o.ray_scale = 1.0;
            }],
        );
        let (d, e) = (&runs[0], &runs[1]);
        assert_eq!(d.ray_scale, 0.5, "the default: {d:?}");
        let rr = assert_plain_bounds(d);
        let er = e.scores.rmse_rotation_deg.unwrap();
        assert!(er > rr + 0.5, "Euclidean {er} deg vs {rr} deg: {e:?}");
    }

    #[test]
    fn a_mug_seen_handle_behind_meets_the_plain_bounds_with_degeneracy_aware_icp() {
        // The mug (a body of revolution, axis z through (-20.7, 17.3) mm by
        // a circle fit of its mesh) with its handle hidden behind it: a turn
        // about the axis is not observable. Plain ICP (--hold-degenerate 0)
        // lets the turn drift (measured 12 mm / 22 deg on this bag,
        // BENCHMARKS.md): its rotation is reported, not bounded; the axis
        // direction and the position of a point on it are, against the mocap.
        // The default holds the turn (and its rate) at the filter's
        // prediction, seeded from the mocap: the plain bounds then hold.
        let dir = tempfile::tempdir().unwrap();
        let runs = replay_ratios(
            dir.path(),
            "ycb_025_mug.stl",
            &["--trajectory", "front:1.0", "--duration", "2"],
            &[0.0, 0.035],
            &|o| {
                o.symmetry_axis = Some((Point3::new(-0.0207, 0.0173, 0.0), Vector3::z()));
            },
        );
        let (j, h) = (&runs[0], &runs[1]);
        let plain = j.scores.rmse_rotation_deg.unwrap();
        let axis = j.scores.rmse_rotation_symmetric_deg.unwrap();
        assert!(axis <= 2.0, "axis direction RMSE {axis} deg: {j:?}");
        let point = j.scores.rmse_position_axis_point.unwrap();
        assert!(point <= 0.005, "axis point RMSE {point} m: {j:?}");
        // A turn about the axis never shows in the axis: never above the plain error.
        assert!(axis <= plain + 1e-9);
        assert_eq!(j.tally.frames_held, 0, "{j:?}");
        assert!(h.tally.frames_held * 10 >= 9 * h.tally.frames, "{h:?}");
        let rr = assert_plain_bounds(h);
        assert!(rr < plain, "{h:?} vs {j:?}");
    }

    #[test]
    fn the_pitcher_at_1_5m_with_5cm_sway_meets_the_plain_bounds() {
        // Handle edge-on at the silhouette, spout at the top: the turn about
        // its axis is barely observed and plain ICP is off by 4-5 degrees
        // (measured 4.59 mm / 4.48 deg on this bag); held, it meets the
        // issue's 5 mm / 2 degrees against the mocap.
        let dir = tempfile::tempdir().unwrap();
        let runs = swaying_runs(
            dir.path(),
            "ycb_019_pitcher_base.stl",
            "1.5",
            &[&|o| o.hold_degenerate = 0.035],
        );
        assert_plain_bounds(&runs[0]);
    }

    #[test]
    fn hold_degenerate_or_ray_scale_out_of_range_exits_2_with_one_line() {
        let dir = tempfile::tempdir().unwrap();
        let bag = record(dir.path(), "0.2");
        let bad = [
            ("--hold-degenerate", ["1", "-0.1", "nan"].as_slice()),
            ("--ray-scale", ["0", "1.5", "-1", "nan"].as_slice()),
        ];
        for (flag, values) in bad {
            for v in values {
                let o = aerograsp(&[
                    "pose-replay",
                    "--init-from-mocap",
                    "true",
                    bag.to_str().unwrap(),
                    "--mesh",
                    ycb_mesh(DRILL).to_str().unwrap(),
                    flag,
                    v,
                ]);
                assert_eq!(o.status.code(), Some(2), "{flag} {v}: {}", stderr(&o));
                let e = stderr(&o);
                assert_eq!(e.lines().count(), 1, "{e}");
                assert!(e.contains(flag), "{e}");
            }
        }
    }
}

/// The replay room's scores in process, against closed forms: three
/// scored frames with known offsets and turns, one without truth, one
/// without an estimate; the unfixed motions grouped by direction within
/// 20 degrees.
#[test]
fn replay_scores_and_observability_match_closed_forms() {
    use aerograsp::perception::icp::Held;
    use aerograsp::replay::{observability, score, FrameRec, MotionKind};
    use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
    let at = |x: f64, y: f64, z: f64, deg: f64| {
        Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), deg.to_radians()),
        )
    };
    let rec = |t: f64, e: Option<Isometry3<f64>>, un: Vec<Held>| FrameRec {
        t,
        estimate: e,
        measured: e,
        registered: e.is_some(),
        unobserved: un,
        tracking: e.is_some(),
        settled: t >= 2.0,
    };
    let z = Vector3::z();
    let near_z =
        (UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 10f64.to_radians()) * z).normalize();
    let recs = vec![
        rec(0.0, Some(at(0.003, 0.0, 1.0, 0.0)), vec![Held::Turn(z)]),
        rec(
            1.0,
            Some(at(0.003, 0.0, 1.0, 0.0)),
            vec![Held::Turn(-near_z), Held::Slide(Vector3::x())],
        ),
        rec(2.0, Some(at(0.0, 0.004, 1.0, 2.0)), vec![]),
        rec(3.0, None, vec![]),
        rec(4.0, Some(at(0.0, 0.0, 1.0, 0.0)), vec![]), // no truth here
    ];
    let truth = |t: f64| (t < 3.5).then(|| at(0.0, 0.0, 1.0, 0.0));
    // Model points 1 m apart: the nearest model point to a shifted one is
    // its own image, so ADD-S is the shift (the 2 degree turn moves the
    // points at 1 m by 2 sin(1 deg)).
    let model = [
        Point3::new(1.0, 0.0, 0.0),
        Point3::new(0.0, 1.0, 0.0),
        Point3::new(-1.0, 0.0, 0.0),
    ];
    let (s, truth_tum) = score(
        &recs,
        truth,
        &model,
        Some(&(Point3::origin(), Vector3::x())),
    );
    assert_eq!(s.frames_scored, 3);
    assert_eq!(s.frames_without_truth, 1);
    assert_eq!(truth_tum.len(), 4);
    let close = |a: Option<f64>, b: f64| (a.unwrap() - b).abs() < 1e-9;
    assert!(
        close(s.rmse_x, (2.0 * 0.003f64.powi(2) / 3.0).sqrt()),
        "{s:?}"
    );
    assert!(close(s.rmse_y, (0.004f64.powi(2) / 3.0).sqrt()), "{s:?}");
    assert!(close(s.rmse_z, 0.0));
    assert!(close(
        s.rmse_position,
        ((2.0 * 9.0 + 16.0) / 3.0f64).sqrt() * 1e-3
    ));
    assert!(close(s.rmse_position_after_reacquisition, 0.004));
    assert!(close(s.rmse_rotation_deg, (4.0f64 / 3.0).sqrt()));
    // The x axis turned 2 degrees about z: its direction is off by 2.
    assert!(close(s.rmse_rotation_symmetric_deg, (4.0f64 / 3.0).sqrt()));
    // ADD-S: 3 mm on the first two frames; on the third each model point
    // moved by the 4 mm shift and the 2 degree turn about the origin.
    let (c, sn) = (2f64.to_radians().cos(), 2f64.to_radians().sin());
    let third =
        ((1.0 - c).hypot(sn + 0.004) + sn.hypot(c - 1.0 + 0.004) + (1.0 - c).hypot(0.004 - sn))
            / 3.0;
    assert!(close(s.add_s, (0.003 + 0.003 + third) / 3.0), "{s:?}");
    let o = observability(&recs, 0.035);
    assert_eq!(o.frames_registered, 4);
    assert_eq!(o.frames_with_unfixed_motion, 2);
    assert_eq!(o.unfixed_motions.len(), 2, "{o:?}");
    assert_eq!(o.unfixed_motions[0].kind, MotionKind::Turn);
    assert_eq!(o.unfixed_motions[0].frames, 2);
    assert!((o.unfixed_motions[0].share - 0.5).abs() < 1e-12);
    assert_eq!(o.unfixed_motions[1].kind, MotionKind::Slide);
    assert_eq!(o.per_frame.len(), 2);
    assert_eq!(o.per_frame[1].slides, vec![[1.0, 0.0, 0.0]]);
}
