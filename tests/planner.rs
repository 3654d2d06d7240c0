//! `planner` and `rank`: dual grasps on real meshes, every returned joint
//! solution re-checked by forward kinematics and every arm link re-checked
//! against the mesh by brute force (independent of parry), re-checks at a
//! new pose, exit 1 out of reach, exit 2 on bad input.

use aerograsp::kinematics::model_file;
use aerograsp::mesh::{self, Mesh, Units};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};

use crate::util::{aerograsp, json, root, segment_mesh_distance, stderr, ycb_mesh};

const CLAMP_POSE_6DOF: &str = "0.25,0,-0.25,0,0,0,1";
const PITCHER_POSE_6DOF: &str = "0.309,0,-0.228,-0.3278286,0.9251469,0.1037491,0.1608344";
const CLAMP_POSE_4DOF: &str = "0.324,0,-0.330,0.6063207,0.6382377,-0.0877978,-0.4661753";

fn pose7(v: &serde_json::Value) -> Isometry3<f64> {
    let a: Vec<f64> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    Isometry3::from_parts(
        Translation3::new(a[0], a[1], a[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(a[6], a[3], a[4], a[5])),
    )
}

fn vec3(v: &serde_json::Value) -> Vector3<f64> {
    let a: Vec<f64> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    Vector3::new(a[0], a[1], a[2])
}

/// Run `rank` and re-check every grasp: FK of the grasp and approach joints,
/// the tool at the contacts' midpoint, arm links clear of the object.
fn rank_and_recheck(
    mesh_name: &str,
    pose: &str,
    arms: &str,
    resolution: &str,
) -> serde_json::Value {
    rank_and_recheck_with(mesh_name, pose, arms, resolution, &[])
}

/// [`rank_and_recheck`] with more `rank` flags.
fn rank_and_recheck_with(
    mesh_name: &str,
    pose: &str,
    arms: &str,
    resolution: &str,
    extra: &[&str],
) -> serde_json::Value {
    let dir = tempfile::tempdir().unwrap();
    let mesh_path = if mesh_name.starts_with('/') {
        std::path::PathBuf::from(mesh_name)
    } else {
        ycb_mesh(mesh_name)
    };
    let pose_arg = format!("--object-pose={pose}");
    let mut args = vec![
        "rank",
        "--mesh",
        mesh_path.to_str().unwrap(),
        &pose_arg,
        "--arms",
        arms,
        "--db-dir",
        dir.path().to_str().unwrap(),
        "--resolution",
        resolution,
        "--top",
        "5",
        "--json",
    ];
    args.extend_from_slice(extra);
    let o = aerograsp(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json(&o);
    let stem = mesh_path.file_stem().unwrap().to_string_lossy();
    if extra.is_empty() {
        // (The shape of `rejected` depends on the pose: one snapshot each.)
        crate::util::assert_json_shape(&format!("rank_{arms}_{stem}"), &j);
    }
    let grasps = j["grasps"].as_array().unwrap();
    assert!(!grasps.is_empty());
    let chain = model_file::load_arm(arms).unwrap();
    let (m, _) = mesh::load(&mesh_path, Units::Metres).unwrap();
    let body_from_object = pose7(&serde_json::json!(pose
        .split(',')
        .map(|s| s.parse::<f64>().unwrap())
        .collect::<Vec<_>>()));
    let approach = j["gripper"]["approach_distance"].as_f64().unwrap();
    let link_radius = j["planner"]["link_radius"].as_f64().unwrap();
    let back = j["gripper"]["finger_length"].as_f64().unwrap()
        + 2.0 * j["gripper"]["palm_radius"].as_f64().unwrap();
    for g in grasps {
        assert_eq!(g["force_closure"], true);
        assert!(g["epsilon"].as_f64().unwrap() > 0.0);
        for (k, a) in g["arms"].as_array().unwrap().iter().enumerate() {
            let body_from_base = pose7(&j["mounts"][k]["body_from_base"]);
            let q: Vec<f64> = a["joints"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            let tool = body_from_base * chain.fk(&q);
            let c = a["contacts"].as_array().unwrap();
            let mid = (vec3(&c[0]["point_in_body"]) + vec3(&c[1]["point_in_body"])) / 2.0;
            assert!(
                (tool.translation.vector - mid).norm() < 1e-3,
                "tool {:?} vs contacts {:?}",
                tool.translation,
                mid
            );
            // the jaws close along the contact line: tool x parallel to it
            let line = (vec3(&c[1]["point_in_body"]) - vec3(&c[0]["point_in_body"])).normalize();
            assert!((tool.rotation * Vector3::x()).dot(&line).abs() > (2f64.to_radians()).cos());
            let qa: Vec<f64> = a["approach_joints"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            let pre = body_from_base * chain.fk(&qa);
            let want = tool.translation.vector - tool.rotation * Vector3::z() * approach;
            assert!(
                (pre.translation.vector - want).norm() < 1e-3,
                "pre-grasp off by {}",
                (pre.translation.vector - want).norm()
            );
            // every link segment clear of the object (brute force)
            let frames = chain.fk_all(&q);
            let pts: Vec<Point3<f64>> = frames
                .iter()
                .map(|f| body_from_base * Point3::from(f.translation.vector))
                .collect();
            for w in 0..pts.len() - 1 {
                let (p, mut e) = (pts[w], pts[w + 1]);
                if w + 2 == pts.len() {
                    e = tool * Point3::new(0.0, 0.0, -back);
                }
                if (e - p).norm() < 1e-6 {
                    continue;
                }
                let d =
                    segment_mesh_distance(&m, &body_from_object, &p, &e, link_radius + 0.01, 0.001);
                assert!(
                    d > link_radius - 2e-3,
                    "arm {k} segment {w} is {d} m from the object"
                );
            }
        }
    }
    j
}

#[test]
fn clamp_6dof_force_closure_grasps_recheck() {
    let j = rank_and_recheck(
        "ycb_052_extra_large_clamp.stl",
        CLAMP_POSE_6DOF,
        "6dof",
        "0.005",
    );
    assert!(j["counts"]["force_closure_pairs"].as_u64().unwrap() > 0);
}

#[test]
fn pitcher_6dof_handle_grasps_recheck() {
    let j = rank_and_recheck(
        "ycb_019_pitcher_base.stl",
        PITCHER_POSE_6DOF,
        "6dof",
        "0.003",
    );
    assert!(j["counts"]["force_closure_pairs"].as_u64().unwrap() > 0);
}

#[test]
fn clamp_4dof_grasps_recheck() {
    let j = rank_and_recheck(
        "ycb_052_extra_large_clamp.stl",
        CLAMP_POSE_4DOF,
        "4dof",
        "0.005",
    );
    assert!(j["counts"]["force_closure_pairs"].as_u64().unwrap() > 0);
}

#[test]
fn clamp_4dof_on_mounts_pitched_forward_grasps_recheck() {
    // The mounts turned 75 deg forward put the 4-DoF arms' grasps ahead of
    // the camera (0.4 m ahead, 0.1 m below, the clamp turned 150 deg);
    // every grasp passes the same independent re-check from the mounts
    // the JSON reports.
    let j = rank_and_recheck_with(
        "ycb_052_extra_large_clamp.stl",
        "0.4,0,-0.1,0,0,0.9659258263,0.2588190451",
        "4dof",
        "0.005",
        &["--mount-pitch", "75"],
    );
    assert!(j["counts"]["force_closure_pairs"].as_u64().unwrap() > 0);
    let m = pose7(&j["mounts"][0]["body_from_base"]);
    // The hanging arm (base +z) points 75 deg ahead of straight down.
    let hang = m.rotation * Vector3::z();
    assert!(
        (hang - Vector3::new(75f64.to_radians().sin(), 0.0, -75f64.to_radians().cos())).norm()
            < 1e-9,
        "{hang}"
    );
}

#[test]
fn out_of_reach_is_exit_1_and_bad_input_is_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let clamp = ycb_mesh("ycb_052_extra_large_clamp.stl");
    let d = dir.path().to_str().unwrap();
    let far = aerograsp(&[
        "rank",
        "--mesh",
        clamp.to_str().unwrap(),
        "--object-pose=2,0,-1,0,0,0,1",
        "--db-dir",
        d,
    ]);
    assert_eq!(far.status.code(), Some(1), "{}", stderr(&far));
    assert!(
        stderr(&far).contains("no feasible dual grasp"),
        "{}",
        stderr(&far)
    );
    // a database of another mesh
    let hammer = ycb_mesh("ycb_048_hammer.stl");
    let g = json(&aerograsp(&[
        "graspgen",
        hammer.to_str().unwrap(),
        "--db",
        d,
        "--json",
    ]));
    let db = g["db"].as_str().unwrap();
    let other = aerograsp(&[
        "rank",
        "--db",
        db,
        "--mesh",
        clamp.to_str().unwrap(),
        &format!("--object-pose={CLAMP_POSE_6DOF}"),
    ]);
    assert_eq!(other.status.code(), Some(2));
    assert!(
        stderr(&other).contains("another mesh"),
        "{}",
        stderr(&other)
    );
    let res = aerograsp(&[
        "rank",
        "--db",
        db,
        "--resolution",
        "0.002",
        &format!("--object-pose={CLAMP_POSE_6DOF}"),
    ]);
    assert_eq!(res.status.code(), Some(2));
    assert!(stderr(&res).contains("resolution"), "{}", stderr(&res));
    for (args, needle) in [
        (vec!["--object-pose=0.2,0,nan,0,0,0,1"], "pose"),
        (vec!["--object-pose=0.2,0,-0.3,0,0,0,2"], "quaternion"),
        (vec!["--object-pose=0.2,0,-0.3"], "7 numbers"),
        (
            vec![
                &format!("--object-pose={CLAMP_POSE_6DOF}"),
                "--arms",
                "/nonexistent/arm.urdf",
            ],
            "arm.urdf",
        ),
    ] {
        let mut a = vec!["rank", "--db", db];
        a.extend(args.iter().map(|s| &**s));
        let o = aerograsp(&a);
        assert_eq!(o.status.code(), Some(2), "{a:?}: {}", stderr(&o));
        assert!(
            stderr(&o).to_lowercase().contains(needle),
            "{a:?}: {}",
            stderr(&o)
        );
        assert_eq!(stderr(&o).trim().lines().count(), 1, "{}", stderr(&o));
    }
    let _ = root();
}

#[test]
fn the_chosen_grasp_stays_feasible_nearby_and_not_far_away() {
    let (_, _, planner, object) = crate::util::clamp_6dof();
    let pose = Isometry3::translation(0.25, 0.0, -0.25);
    let (grasps, stats) = planner.plan(&object, &pose, 3);
    assert!(!grasps.is_empty(), "{stats:?}");
    let best = &grasps[0];
    // 5 mm of hover drift: still feasible (warm-started re-check)
    let moved = Isometry3::translation(0.253, 0.002, -0.252);
    let again = planner
        .still_feasible(&object, best, &moved)
        .expect("feasible 5 mm away");
    for (a, b) in again.iter().zip(&best.arms) {
        let dq: f64 = a
            .joints
            .iter()
            .zip(&b.joints)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(dq < 0.2, "warm start keeps the same IK branch ({dq} rad)");
    }
    // 1.5 m away: infeasible
    assert!(planner
        .still_feasible(&object, best, &Isometry3::translation(1.5, 0.0, -0.25))
        .is_none());
}

#[test]
fn ranking_every_pair_with_the_bound_equals_scoring_every_pair() {
    // The branch and bound keeps the exact top list: the same grasps, in
    // the same order with the same scores, as scoring every collision-free
    // pair (a pool larger than them all, where nothing is bounded out).
    use aerograsp::contact::{self, GridParams};
    use aerograsp::planner::{Gripper, Planner, PlannerOptions, PROMISING_POOL};
    let (m, _) = mesh::load(&ycb_mesh("ycb_051_large_clamp.stl"), Units::Metres).unwrap();
    let set = contact::generate(&m, &GridParams::default(), &|_, _| {}).unwrap();
    let planner = Planner {
        platform: aerograsp::kinematics::platform::DualArm::hecatonquiros(
            model_file::load_arm("6dof").unwrap(),
        ),
        gripper: Gripper::strong().unwrap(),
        options: PlannerOptions::default(),
    };
    let object = planner.object_model(&m, &set).unwrap();
    let pose = Isometry3::translation(0.25, 0.0, -0.25);
    let (bounded, bs) = planner.plan(&object, &pose, 10);
    let (all, us) = planner.plan_with_pool(&object, &pose, 10, usize::MAX);
    assert_eq!(us.bounded_out, 0);
    assert_eq!(us.quality_evaluations, us.collision_free_pairs);
    assert!(bs.bounded_out > bs.collision_free_pairs / 2, "{bs:?}");
    assert_eq!(bounded.len(), 10);
    let key = |g: &aerograsp::planner::DualGrasp| {
        (
            g.arms[0].candidate,
            g.arms[1].candidate,
            g.arms[0].roll,
            g.score,
        )
    };
    let a: Vec<_> = bounded.iter().map(key).collect();
    let b: Vec<_> = all.iter().map(key).collect();
    assert_eq!(a, b);
    // The mission's pool (the most promising 60 by the single grips and
    // the jaw tolerance) can only do as well, rank by rank.
    let (pooled, _) = planner.plan_with_pool(&object, &pose, 10, PROMISING_POOL);
    assert!(!pooled.is_empty());
    for (p, b) in pooled.iter().zip(&bounded) {
        assert!(p.score <= b.score + 1e-12, "{} > {}", p.score, b.score);
    }
}

/// An axis-aligned box of half extents `h`, centred at the origin, its
/// triangles wound outward.
fn slab(h: [f64; 3]) -> Mesh {
    let pos: Vec<[f64; 3]> = (0..8)
        .map(|i| [0, 1, 2].map(|k| if i >> k & 1 == 1 { h[k] } else { -h[k] }))
        .collect();
    let mut faces = Vec::new();
    for k in 0..3 {
        let (a, b) = ((k + 1) % 3, (k + 2) % 3);
        for s in [0u32, 1] {
            let v = |ia: u32, ib: u32| (s << k) | (ia << a) | (ib << b);
            let quad = [v(0, 0), v(1, 0), v(1, 1), v(0, 1)];
            // (a, b, k) is right-handed: counter-clockwise in (a, b) faces +k.
            let tris = [[quad[0], quad[1], quad[2]], [quad[0], quad[2], quad[3]]];
            for t in tris {
                faces.push(if s == 1 { t } else { [t[0], t[2], t[1]] });
            }
        }
    }
    crate::util::mesh_of(pos, faces)
}

#[test]
fn the_jaw_tolerance_across_a_slab_counts_the_steps_inside_its_half_width() {
    // The jaws close along x across a slab 20 mm thick; the tool sits at
    // its centre, approach along z. The jaw line keeps meeting both faces,
    // square to them, until the tool has moved half the slab's width along
    // y: so the tolerance is the number of whole 1 mm steps below that half
    // width (the tilts of 1.5-4.5 degrees and the moves along x and z stay
    // on the faces and inside the cone), capped at the levels tried.
    use aerograsp::collision::ObjectShape;
    use aerograsp::planner::gripper::{Gripper, JAW_TOLERANCE_LEVELS, JAW_TOLERANCE_STEP};
    assert_eq!(JAW_TOLERANCE_STEP.0, 1e-3);
    let g = Gripper::strong().unwrap();
    for (half_y_mm, expect) in [(0.5, 0), (1.5, 1), (2.5, 2), (10.0, JAW_TOLERANCE_LEVELS)] {
        let shape = ObjectShape::new(&slab([0.01, half_y_mm * 1e-3, 0.03])).unwrap();
        let tool = Isometry3::identity();
        assert!(g.jaw_contacts(&shape, &tool).is_ok(), "{half_y_mm} mm");
        assert_eq!(
            g.jaw_tolerance(&shape, &tool),
            expect,
            "half width {half_y_mm} mm"
        );
    }
    // A grasp whose jaw line only grazes the slab's edge tolerates nothing.
    let shape = ObjectShape::new(&slab([0.01, 0.01, 0.03])).unwrap();
    let edge = Isometry3::translation(0.0, 0.0095, 0.0);
    assert!(g.jaw_contacts(&shape, &edge).is_ok());
    assert_eq!(g.jaw_tolerance(&shape, &edge), 0);
}

#[test]
fn a_gripper_sure_to_touch_touches_wherever_the_check_accepts_the_tool() {
    // The feasibility check skips the IK of a roll whose palm or fingers,
    // shrunk by the tolerances' worst motion, already meet the object. Here
    // the full-size parts are moved to the edge of those tolerances (1 mm
    // and 2 degrees, random directions) and measured against the mesh's
    // triangles by brute force: each such tool must still touch.
    use aerograsp::planner::{tool_frame, GripperPart};
    use aerograsp::rng::SplitMix64;
    let (m, _, planner, object) = crate::util::clamp_6dof();
    let (pos_tol, rot_tol) = (
        planner.options.position_tolerance,
        planner.options.rotation_tolerance,
    );
    let mut rng = SplitMix64::new(11);
    let (mut sure, mut not_sure) = (0, 0);
    for c in object.candidates.iter().step_by(4) {
        for i in 0..planner.gripper.roll_samples {
            let roll = std::f64::consts::TAU * i as f64 / planner.gripper.roll_samples as f64;
            let want = tool_frame(c, roll);
            if !planner.gripper_surely_touches(&object, c.width, &want) {
                not_sure += 1;
                continue;
            }
            sure += 1;
            for _ in 0..3 {
                let turn = UnitQuaternion::from_axis_angle(
                    &nalgebra::Unit::new_normalize(rng.unit_vector()),
                    rot_tol,
                );
                let moved = Isometry3::from_parts(
                    Translation3::from(want.translation.vector + rng.unit_vector() * pos_tol),
                    turn * want.rotation,
                );
                let touches = planner
                    .gripper
                    .capsules_in_tool(c.width)
                    .iter()
                    .filter(|(part, _)| *part != GripperPart::Pad)
                    .any(|(_, cap)| {
                        let d = segment_mesh_distance(
                            &m,
                            &Isometry3::identity(),
                            &(moved * cap.a),
                            &(moved * cap.b),
                            cap.radius + 0.01,
                            0.001,
                        );
                        d < cap.radius
                    });
                assert!(touches, "candidate {} roll {roll}: clear of the mesh", c.id);
            }
        }
    }
    assert!(sure > 40 && not_sure > 40, "{sure} sure, {not_sure} not");
}

#[test]
fn the_feasibility_check_stopping_at_a_full_pool_ranks_the_same_grasps() {
    // A 6-DoF arm's candidates are checked best first, and the check stops
    // once the pairing pool is full. Checking every candidate gives the
    // same pool, hence the same ranked list, at every pose.
    let (_, _, planner, object) = crate::util::clamp_6dof();
    let mut every = aerograsp::planner::Planner {
        platform: planner.platform.clone(),
        gripper: planner.gripper.clone(),
        options: planner.options.clone(),
    };
    every.options.count_every_feasible = true;
    let mut fewer = 0;
    for pose in [
        Isometry3::translation(0.25, 0.0, -0.25),
        Isometry3::from_parts(
            Translation3::new(0.28, 0.03, -0.22),
            UnitQuaternion::from_euler_angles(0.3, -0.2, 0.8),
        ),
        Isometry3::from_parts(
            Translation3::new(0.22, -0.02, -0.3),
            UnitQuaternion::from_euler_angles(-0.5, 0.1, 2.5),
        ),
    ] {
        let (a, sa) = planner.plan(&object, &pose, 10);
        let (b, sb) = every.plan(&object, &pose, 10);
        assert!(!b.is_empty(), "{sb:?}");
        assert_eq!(sb.checked_candidates, 2 * object.candidates.len());
        assert!(sa.checked_candidates <= sb.checked_candidates);
        fewer += usize::from(sa.checked_candidates < sb.checked_candidates);
        let key = |g: &aerograsp::planner::DualGrasp| {
            (
                g.arms[0].candidate,
                g.arms[1].candidate,
                g.arms[0].roll.to_bits(),
                g.arms[1].roll.to_bits(),
                g.arms[0].joints.clone(),
                g.arms[1].joints.clone(),
                g.score.to_bits(),
            )
        };
        assert_eq!(
            a.iter().map(key).collect::<Vec<_>>(),
            b.iter().map(key).collect::<Vec<_>>()
        );
    }
    assert!(fewer > 0, "the check never stopped early");
}
