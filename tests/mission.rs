//! `mission`, `sim::world` and `fly`: the five state machines flown in the
//! simulated world on the real YCB clamp. Safety invariants are re-checked
//! here from the measured joints with the test's own arithmetic (not the
//! library's monitor), the emergency stop is driven from every state, the
//! grasp rule is checked against the planner's own contacts, and the CLI's
//! Monte Carlo, log, plot and bad inputs are exercised.

use std::path::{Path, PathBuf};

use aerograsp::flight::{Flight, Scenario, VisionMode};
use aerograsp::kinematics::platform::DualArm;
use aerograsp::mission::{
    ArmBackend, Clock, GlobalState, Mission, Outcome, PlannerState, UavCommand, UavState,
    VisionState,
};
use aerograsp::planner::{ObjectModel, Planner};
use aerograsp::sim::world::{GraspVerdict, SimWorld};

use crate::util::{aerograsp, json, root, stderr};

/// A shipped scenario with the calibrated vision model (fast: the tests of
/// the planner, servo and safety; the pipeline's own tests set "pipeline").
fn scenario(name: &str) -> Scenario {
    let p = root().join("datasets/scenarios").join(name);
    let mut sc = Scenario::from_toml_str(
        &std::fs::read_to_string(&p).unwrap(),
        &p.display().to_string(),
    )
    .unwrap();
    sc.vision.mode = VisionMode::Model;
    sc
}

struct Setup {
    mesh: aerograsp::mesh::Mesh,
    watertight: bool,
    planner: Planner,
    object: ObjectModel,
}

fn clamp_setup() -> Setup {
    let (mesh, watertight, planner, object) = crate::util::clamp_6dof();
    Setup {
        mesh,
        watertight,
        planner,
        object,
    }
}

/// What the pipeline vision of the clamp renders: the untextured STL, no
/// detector (the prior's box at the scenario's object position).
fn visual<'a>(s: &'a Setup, sc: &Scenario) -> aerograsp::sim::world::Visual<'a> {
    aerograsp::sim::world::Visual {
        mesh: &s.mesh,
        closed: s.watertight,
        appearance: None,
        detector: None,
        prior_radius_m: sc.vision.prior_radius_m,
        prior: nalgebra::Point3::from(sc.object.position),
        refine: sc.vision.refine,
    }
}

/// A flight of the clamp in `sc` (the calibrated vision: no mesh needed).
fn flight<'a>(s: &'a Setup, sc: &'a Scenario) -> Flight<'a> {
    Flight {
        scenario: sc,
        planner: &s.planner,
        object: &s.object,
        visual: None,
    }
}

/// Link origins of `arm` at `q` in the body frame, from the chain's own FK
/// (every link frame) and the mount.
fn link_points(p: &DualArm, arm: usize, q: &[f64]) -> Vec<nalgebra::Point3<f64>> {
    p.arms[arm]
        .fk_all(q)
        .iter()
        .map(|f| p.body_from_base[arm] * nalgebra::Point3::from(f.translation.vector))
        .collect()
}

/// The invariants, recomputed here: joint limits, joint speed, and no link
/// origin below the mount plate inside the keep-out box.
struct Invariants {
    prev: Option<[Vec<f64>; 2]>,
    violations: Vec<String>,
    vmax: f64,
    dt: f64,
}

impl Invariants {
    /// The checker for a scenario's arm speed limit and control rate.
    fn new(sc: &Scenario) -> Invariants {
        Invariants {
            prev: None,
            violations: Vec::new(),
            vmax: sc.arms.max_joint_speed,
            dt: 1.0 / sc.mission.control_hz,
        }
    }

    fn check(&mut self, p: &DualArm, w: &SimWorld<'_>) {
        let now = [w.joints(0).to_vec(), w.joints(1).to_vec()];
        let b = &p.keep_out_in_body;
        for arm in 0..2 {
            for (j, (&q, (lo, hi))) in now[arm].iter().zip(p.arms[arm].limits(false)).enumerate() {
                if q < lo - 1e-9 || q > hi + 1e-9 {
                    self.violations
                        .push(format!("t {}: arm {arm} joint {j} limit", w.now()));
                }
            }
            if let Some(prev) = &self.prev {
                for (a, b) in now[arm].iter().zip(&prev[arm]) {
                    if (a - b).abs() > self.vmax * self.dt * (1.0 + 1e-6) {
                        self.violations
                            .push(format!("t {}: arm {arm} speed", w.now()));
                    }
                }
            }
            let plate = p.body_from_base[arm].translation.vector.z;
            for pt in link_points(p, arm, &now[arm]) {
                if pt.z < plate - 1e-9
                    && (b.min.x..=b.max.x).contains(&pt.x)
                    && (b.min.y..=b.max.y).contains(&pt.y)
                    && (b.min.z..=b.max.z).contains(&pt.z)
                {
                    self.violations
                        .push(format!("t {}: arm {arm} in keep-out", w.now()));
                }
            }
        }
        self.prev = Some(now);
    }
}

#[test]
fn scenario_files_parse_and_bad_keys_or_ranges_are_one_line_errors() {
    for f in [
        "clamp_hover.toml",
        "clamp_moving.toml",
        "clamp_turning.toml",
    ] {
        let s = scenario(f);
        assert!(s.object.mesh.is_some(), "{f}");
    }
    assert_eq!(
        Scenario::from_toml_str("", "empty.toml").unwrap(),
        Scenario::default()
    );
    let e = Scenario::from_toml_str("[object]\nmass = 1.0\n", "s.toml")
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("s.toml: ") && e.contains("mass"), "{e}");
    assert!(!e.contains('\n'));
    let e = Scenario::from_toml_str("[uav]\nmax_speed = -1.0\n", "s.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("uav.max_speed") && e.contains("[0.05, 20]"),
        "{e}"
    );
    let e = Scenario::from_toml_str("[vision]\ndrop_rate = 1.5\n", "s.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("vision.drop_rate"), "{e}");
    let e = Scenario::from_toml_str("colour = 3\n", "s.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("colour"), "{e}");
}

#[test]
fn grasp_rule_holds_at_a_planned_grasp_and_slips_when_the_tools_are_off() {
    // The world's rule casts the jaw lines on the mesh by itself; put the
    // tools exactly where the planner's best grasp wants them (the world is
    // driven to the planned joints), and 3 cm back along the approach.
    let s = clamp_setup();
    let sc = Scenario {
        object: aerograsp::flight::scenario::ObjectSpec {
            mass_kg: 0.2,
            ..Default::default()
        },
        vision: aerograsp::flight::scenario::VisionSpec {
            mode: VisionMode::Model,
            ..Default::default()
        },
        ..Scenario::default()
    };
    let flight = flight(&s, &sc);
    let mut w = flight.world(1).unwrap();
    // On the ground: body at home; the object placed in the body frame.
    let body_from_object = nalgebra::Isometry3::translation(0.35, 0.0, -0.25);
    let (grasps, _) = s.planner.plan(&s.object, &body_from_object, 5);
    assert!(!grasps.is_empty());
    let g = &grasps[0];
    // Move the world's object to that pose by building a scenario for it.
    let world_from_body = w.world_from_body();
    let wo = world_from_body * body_from_object;
    let sc2 = Scenario {
        object: aerograsp::flight::scenario::ObjectSpec {
            position: [wo.translation.x, wo.translation.y, wo.translation.z],
            mass_kg: 0.2,
            ..Default::default()
        },
        vision: aerograsp::flight::scenario::VisionSpec {
            mode: VisionMode::Model,
            ..Default::default()
        },
        ..Scenario::default()
    };
    let flight2 = Flight {
        scenario: &sc2,
        ..flight
    };
    let drive = |w: &mut SimWorld<'_>, q: [&Vec<f64>; 2]| {
        for _ in 0..400 {
            for (arm, q) in q.iter().enumerate() {
                w.command_joints(arm, q);
            }
            w.advance(0.01);
        }
    };
    w = flight2.world(1).unwrap();
    drive(&mut w, [&g.arms[0].joints, &g.arms[1].joints]);
    match w.grasp_verdict() {
        GraspVerdict::Holds { grip_force_n } => {
            // The planner's own gravity margin gives the same grip force
            // within the rounding of the re-cast contacts.
            let expect = 0.2 * 9.81 / g.quality.gravity_margin;
            assert!(
                (grip_force_n - expect).abs() < 0.25 * expect,
                "{grip_force_n} vs {expect}"
            );
        }
        v => panic!("planned grasp does not hold: {v:?}"),
    }
    // 3 cm back along the approach axis: the approach joints are 6 cm back.
    let mut w = flight2.world(1).unwrap();
    drive(
        &mut w,
        [&g.arms[0].approach_joints, &g.arms[1].approach_joints],
    );
    assert!(matches!(w.grasp_verdict(), GraspVerdict::Slips(_)));
}

#[test]
fn a_closure_is_judged_with_the_body_the_arms_and_the_object_at_one_instant() {
    // A moving object grasped at the planner's best grasp: at the step the
    // jaws finish closing, the held object must sit where its motion puts
    // it at the world's new time. Judged inside the arms' step (as before
    // this test), the arms had moved for the new time while the object
    // was still at the old one: the held object jumped back by one step
    // of its motion, and the verdict cast the jaws at that mixed state.
    let s = clamp_setup();
    let on_ground = |position: [f64; 3]| Scenario {
        object: aerograsp::flight::scenario::ObjectSpec {
            position,
            mass_kg: 0.2,
            velocity: [0.0, 0.01, 0.0],
            motion_start_s: 4.0,
            motion_duration_s: 10.0,
            ..Default::default()
        },
        vision: aerograsp::flight::scenario::VisionSpec {
            mode: VisionMode::Model,
            ..Default::default()
        },
        ..Scenario::default()
    };
    let sc = on_ground([0.0; 3]);
    let flight0 = flight(&s, &sc);
    let w = flight0.world(1).unwrap();
    let body_from_object = nalgebra::Isometry3::translation(0.35, 0.0, -0.25);
    let (grasps, _) = s.planner.plan(&s.object, &body_from_object, 5);
    let g = &grasps[0];
    let wo = w.world_from_body() * body_from_object;
    let sc2 = on_ground([wo.translation.x, wo.translation.y, wo.translation.z]);
    let flight2 = Flight {
        scenario: &sc2,
        ..flight0
    };
    let mut w = flight2.world(1).unwrap();
    let dt = 0.01;
    for _ in 0..400 {
        for arm in 0..2 {
            w.command_joints(arm, &g.arms[arm].joints);
        }
        w.advance(dt);
    }
    for arm in 0..2 {
        w.command_gripper(arm, true);
    }
    let mut track = vec![w.world_from_object().translation.vector];
    for _ in 0..100 {
        w.advance(dt);
        track.push(w.world_from_object().translation.vector);
        if (0..2).all(|k| w.gripper_closed(k)) {
            break;
        }
    }
    assert!(
        (0..2).all(|k| w.gripper_closed(k)),
        "the grippers never closed"
    );
    assert!(w.holding_object(), "{:?}", w.slip_reason());
    // The object moved 1 cm/s along y while the jaws closed: the step that
    // closed them carries it on by one more step, and it does not jump.
    let n = track.len();
    assert!(n >= 3);
    let expect = track[n - 2] * 2.0 - track[n - 3];
    let jump = (track[n - 1] - expect).norm();
    assert!(
        jump < 1e-9,
        "the held object jumped {jump} m at the closure"
    );
    assert!((track[n - 2] - track[n - 3]).norm() > 0.5 * 0.01 * dt);
}

fn run_until(
    m: &mut Mission<'_>,
    w: &mut SimWorld<'_>,
    pred: &dyn Fn(&Mission<'_>) -> bool,
) -> bool {
    let dt = m.params().dt;
    while !pred(m) {
        if w.now() > 120.0 {
            return false;
        }
        m.tick(w);
        w.advance(dt);
    }
    true
}

#[test]
fn emergency_stop_freezes_the_arms_and_holds_the_uav_within_one_tick_from_every_state() {
    let s = clamp_setup();
    let sc = scenario("clamp_hover.toml");
    let flight = flight(&s, &sc);
    type Pred = Box<dyn Fn(&Mission<'_>) -> bool>;
    let cases: Vec<(&str, Pred)> = vec![
        ("idle", Box::new(|m| m.global == GlobalState::Idle)),
        ("take-off", Box::new(|m| m.uav == UavState::TakeOff)),
        ("waypoint", Box::new(|m| m.uav == UavState::Waypoint)),
        (
            "tracking",
            Box::new(|m| m.uav == UavState::Tracking && m.vision == VisionState::Found),
        ),
        (
            "servo",
            Box::new(|m| m.planner_state == PlannerState::Servo),
        ),
        (
            "grasp",
            Box::new(|m| m.planner_state == PlannerState::Grasp),
        ),
        (
            "closing",
            Box::new(|m| m.planner_state == PlannerState::Closing),
        ),
        ("homing", Box::new(|m| m.global == GlobalState::Homing)),
        ("landing", Box::new(|m| m.uav == UavState::Landing)),
    ];
    for (name, pred) in cases {
        let mut w = flight.world(2).unwrap();
        let mut m = flight.mission();
        let dt = m.params().dt;
        assert!(run_until(&mut m, &mut w, &*pred), "{name}: never reached");
        // Let the arms move for a while where they can, so that freezing
        // is a real change.
        m.request_estop("test");
        m.tick(&mut w);
        let frozen = [w.joints(0).to_vec(), w.joints(1).to_vec()];
        assert_eq!(m.arm, aerograsp::mission::ArmState::EStop, "{name}");
        assert_eq!(m.global, GlobalState::EStopped, "{name}");
        assert_eq!(w.uav_command(), UavCommand::Hold, "{name}");
        for k in 0..100 {
            w.advance(dt);
            for (arm, f) in frozen.iter().enumerate() {
                assert_eq!(w.joints(arm), &f[..], "{name}: arm {arm} moved at tick {k}");
            }
            assert_eq!(w.uav_command(), UavCommand::Hold, "{name}");
            m.tick(&mut w);
        }
        assert!(m
            .transitions()
            .iter()
            .any(|t| t.to == "EStop" && t.cause == "test"));
    }
}

#[test]
fn missions_succeed_with_oscillation_and_a_moving_object_and_keep_every_invariant() {
    // 6 seeded missions checked tick by tick with this file's arithmetic
    // (at most one may fail); the 200-run rate is the ignored CLI campaign.
    let s = clamp_setup();
    let sc = scenario("clamp_moving.toml");
    let flight = flight(&s, &sc);
    use rayon::prelude::*;
    let results: Vec<(u64, Outcome, Vec<String>, usize)> = (100..106u64)
        .into_par_iter()
        .map(|seed| {
            let mut inv = Invariants::new(&sc);
            let r = flight
                .fly(seed, |_, w| inv.check(&s.planner.platform, w))
                .unwrap();
            (seed, r.outcome, inv.violations, r.safety.len())
        })
        .collect();
    let ok = results.iter().filter(|r| r.1 == Outcome::Success).count();
    for (seed, _, v, monitor) in &results {
        assert!(v.is_empty(), "seed {seed}: {:?}", &v[..v.len().min(3)]);
        assert_eq!(*monitor, 0, "seed {seed}: the monitor saw violations");
    }
    assert!(ok >= 5, "{ok}/6 succeeded");
}

#[test]
fn at_the_grasp_the_tools_stay_on_the_grasp_while_the_uav_sways() {
    // While the jaws close (the planner in Closing), the UAV sways 5 cm at 1 Hz: the arms must cancel it, and
    // each tool sit on its grasp in the object's *true* frame (the world's,
    // which the mission never sees) to within a few millimetres. Braking
    // every joint to a standstill at a target that moves on each tick (as
    // the controller did) lags the servo by v^2 / (2 a_max): a median of
    // 3.1 mm over the closures of these seeds, against 1.7 mm with the
    // target's motion fed forward.
    let s = clamp_setup();
    let sc = scenario("clamp_moving.toml");
    let flight = flight(&s, &sc);
    let mut errors_mm = Vec::new();
    for seed in 1..=6u64 {
        let r = flight
            .fly(seed, |m, w| {
                let at_grasp = m
                    .transitions()
                    .iter()
                    .rev()
                    .find(|t| t.machine == aerograsp::mission::Machine::Planner)
                    .is_some_and(|t| t.to == "Closing");
                let Some(grasp) = m.current_grasp() else {
                    return;
                };
                if !at_grasp {
                    return;
                }
                let object_from_body = w.world_from_object().inverse() * w.world_from_body();
                for g in grasp.iter() {
                    let p = &s.planner.platform;
                    let have = object_from_body
                        * p.body_from_base[g.arm]
                        * p.arms[g.arm].fk(w.joints(g.arm));
                    let d = have.translation.vector - g.object_from_tool.translation.vector;
                    errors_mm.push(d.norm() * 1e3);
                }
            })
            .unwrap();
        assert_eq!(r.outcome, Outcome::Success, "seed {seed}: {:?}", r.reason);
    }
    assert!(errors_mm.len() > 50, "{} samples", errors_mm.len());
    errors_mm.sort_by(f64::total_cmp);
    let median = errors_mm[errors_mm.len() / 2];
    assert!(
        median < 2.0,
        "median tool error {median:.2} mm at the grasp"
    );
}

#[test]
fn a_turning_object_forces_a_grasp_switch_and_the_mission_still_succeeds() {
    let s = clamp_setup();
    let turning = scenario("clamp_turning.toml");
    let mut still = turning.clone();
    still.object.yaw_rate_deg_s = 0.0;
    let fly = |sc: &Scenario| flight(&s, sc).fly(2, |_, _| {}).unwrap();
    let r = fly(&turning);
    assert_eq!(r.outcome, Outcome::Success, "{:?}", r.reason);
    // The turn (30 deg over 1.5 s) makes the grasp infeasible: a switch
    // within 3 s of its start (the turn, then 8 failed re-checks in a row;
    // 1.2 s on this seed). A still object can force a switch too, by three
    // closures stopped in a row: that one is logged as a grasp that
    // "failed where it was tried", not as infeasible.
    let t0 = turning.object.motion_start_s;
    let window = 3.0;
    let rechecked = |m: &aerograsp::mission::MissionReport| -> Vec<f64> {
        m.transitions
            .iter()
            .filter(|t| t.cause.contains("infeasible: switched"))
            .map(|t| t.t)
            .filter(|&t| t >= t0 && t <= t0 + window)
            .collect()
    };
    let during = rechecked(&r);
    assert!(
        !during.is_empty(),
        "no switch after the turn: {:?}",
        r.switches
    );
    // The same seed without the turn needs no switch in that window.
    let q = fly(&still);
    assert_eq!(q.outcome, Outcome::Success);
    assert!(rechecked(&q).is_empty(), "{:?}", q.switches);
    // Every switch is logged as a transition with its cause.
    assert_eq!(
        r.transitions
            .iter()
            .filter(|t| t.cause.contains(": switched to"))
            .count(),
        r.switches.len()
    );
}

#[test]
fn missions_are_deterministic_from_the_seed() {
    let s = clamp_setup();
    let sc = scenario("clamp_moving.toml");
    let flight = flight(&s, &sc);
    let a = flight.fly(7, |_, _| {}).unwrap();
    let b = flight.fly(7, |_, _| {}).unwrap();
    let c = flight.fly(8, |_, _| {}).unwrap();
    assert_eq!(a, b);
    assert_ne!(a.transitions, c.transitions);
}

#[test]
fn the_rendered_pipeline_vision_flies_the_mission_too() {
    // Every camera frame rendered and perceived (prior box, cold start,
    // tracker: no truth in the loop) instead of the calibrated model; the
    // mission must still grasp, and the filtered estimate must be close to
    // the truth each tick while grasping, by ADD-S (the clamp seen in depth
    // alone is nearly symmetric: a pose turned half about it is as good a
    // fit, and as good a grasp, so the frame origin may be far off).
    let s = clamp_setup();
    let model: Vec<nalgebra::Point3<f64>> = s.mesh.vertices.iter().step_by(4).copied().collect();
    let mut sc = scenario("clamp_hover.toml");
    sc.vision.mode = VisionMode::Pipeline;
    let flight = Flight {
        scenario: &sc,
        planner: &s.planner,
        object: &s.object,
        visual: Some(visual(&s, &sc)),
    };
    let mut worst: f64 = 0.0;
    let mut n = 0;
    let r = flight
        .fly(2, |mi, w| {
            if let (Some(e), GlobalState::Grasp) = (mi.estimate(), mi.global) {
                let t = w.world_from_object();
                let err = aerograsp::report::add_s(&model, &t, &e).unwrap_or(f64::INFINITY);
                worst = worst.max(err);
                n += 1;
            }
        })
        .unwrap();
    assert_eq!(r.outcome, Outcome::Success, "{:?}", r.reason);
    assert!(n > 100);
    assert!(
        worst < 0.02,
        "worst estimate ADD-S while grasping {worst} m"
    );
    assert!(
        r.vision_frames[1] > r.vision_frames[0] / 2,
        "{:?}",
        r.vision_frames
    );
    // Without a mesh the pipeline cannot run: a clean error.
    let no_mesh = Flight {
        visual: None,
        ..flight
    };
    assert!(no_mesh.world(1).is_err());
}

/// `fly ARGS`, with the calibrated vision model unless ARGS name one (the
/// CLI tests of reports, logs and bad inputs; the pipeline is flown by the
/// main job's test).
fn fly_cli(args: &[&str]) -> std::process::Output {
    let mut v = vec!["fly"];
    v.extend_from_slice(args);
    if !args.contains(&"--vision") {
        v.extend_from_slice(&["--vision", "model"]);
    }
    aerograsp(&v)
}

fn scen_path(name: &str) -> String {
    root()
        .join("datasets/scenarios")
        .join(name)
        .display()
        .to_string()
}

/// `fly --runs RUNS` on the moving clamp: the Monte Carlo report, checked
/// for the paper's >= 95 % success and no safety event.
fn monte_carlo(runs: u64, min_rate: f64) -> serde_json::Value {
    let db = tempfile::tempdir().unwrap();
    let o = fly_cli(&[
        "--scenario",
        &scen_path("clamp_moving.toml"),
        "--runs",
        &runs.to_string(),
        "--db-dir",
        db.path().to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json(&o);
    assert_eq!(j["runs"], runs);
    let rate = j["success_rate"].as_f64().unwrap();
    assert!(rate >= min_rate, "success {rate}: {}", j["failures"]);
    assert_eq!(j["safety_events"], 0);
    assert!(j["time_to_grasp_s"]["p95"].as_f64().unwrap() > 0.0);
    assert!(j["sim_over_wall"].as_f64().unwrap() > 0.0);
    j
}

/// `fly --json` of the shipped scenario `name`, seeds `seed..seed+runs`,
/// the calibrated vision; it must exit 0 or 1 (a report).
fn fly_runs(name: &str, seed: u64, runs: u64, db: &Path) -> serde_json::Value {
    let o = fly_cli(&[
        "--scenario",
        &scen_path(name),
        "--seed",
        &seed.to_string(),
        "--runs",
        &runs.to_string(),
        "--db-dir",
        db.to_str().unwrap(),
        "--json",
    ]);
    assert!(
        matches!(o.status.code(), Some(0 | 1)),
        "{name}: {}",
        stderr(&o)
    );
    json(&o)
}

#[test]
fn the_4dof_versions_of_the_shipped_scenarios_fly() {
    // The paper's 4-DoF arms on the forward-turned mounts (their scenario
    // files): 4 seeded runs of each, 0 safety events, at most one failure
    // (before the 4-DoF grasp fixed point and the position-only settle
    // every run aborted: "no feasible dual grasp").
    let db = tempfile::tempdir().unwrap();
    for name in [
        "clamp_moving_4dof.toml",
        "clamp_hover_4dof.toml",
        "clamp_turning_4dof.toml",
    ] {
        let j = fly_runs(name, 11, 4, db.path());
        assert_eq!(j["safety_events"], 0, "{name}");
        let ok = j["successes"].as_u64().unwrap();
        assert!(ok >= 3, "{name}: {ok}/4: {}", j["failures"]);
    }
}

/// The 4-DoF figure of BENCHMARKS.md (about 50 s on 2 cores):
/// `cargo test --release -- --ignored fly_4dof_monte_carlo_200`.
#[test]
#[ignore = "long campaign: cargo test --release -- --ignored"]
fn fly_4dof_monte_carlo_200_runs_succeeds_at_least_95_percent() {
    let db = tempfile::tempdir().unwrap();
    let j = fly_runs("clamp_moving_4dof.toml", 1, 200, db.path());
    assert_eq!(j["safety_events"], 0);
    let rate = j["success_rate"].as_f64().unwrap();
    eprintln!(
        "fly 4dof --runs 200: success {rate}, time to grasp {}, slips {} in {} closures",
        j["time_to_grasp_s"], j["slips"], j["closures"]
    );
    assert!(rate >= 0.95, "success {rate}: {}", j["failures"]);
}

/// The figure of BENCHMARKS.md (about 90 s on 2 cores):
/// `cargo test --release -- --ignored fly_cli_monte_carlo_200`.
#[test]
#[ignore = "long campaign: cargo test --release -- --ignored"]
fn fly_cli_monte_carlo_200_runs_succeeds_at_least_95_percent() {
    let j = monte_carlo(200, 0.95);
    eprintln!(
        "fly --runs 200 clamp_moving: success {} time to grasp mean {} p95 {} s",
        j["success_rate"], j["time_to_grasp_s"]["mean"], j["time_to_grasp_s"]["p95"]
    );
}

#[test]
fn fly_cli_writes_a_foxglove_log_and_the_joint_plot() {
    use aerograsp::recording::msgs::{JointState, PoseStamped, StringMsg};
    use aerograsp::recording::Bag;
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("mission.mcap");
    let plots = dir.path().join("plots");
    let o = fly_cli(&[
        "--scenario",
        &scen_path("clamp_turning.toml"),
        "--seed",
        "2",
        "--db-dir",
        dir.path().to_str().unwrap(),
        "--log",
        log.to_str().unwrap(),
        "--log-camera-hz",
        "1",
        "--plot",
        plots.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json(&o);
    let run = &j["first_run"];
    assert_eq!(run["outcome"], "success");
    let bag = Bag::open(&log).unwrap();
    let texts: Vec<String> = bag
        .read::<StringMsg>("/mission/transitions")
        .unwrap()
        .map(|m| m.unwrap().msg.data)
        .collect();
    assert_eq!(texts.len(), run["transitions"].as_array().unwrap().len());
    assert!(texts.iter().any(|t| t.contains("Homing -> Done")));
    let joints: Vec<JointState> = bag
        .read::<JointState>("/arms/left/joint_states")
        .unwrap()
        .map(|m| m.unwrap().msg)
        .collect();
    assert_eq!(joints.len() as u64, run["ticks"].as_u64().unwrap());
    assert_eq!(joints[0].name.len(), 6);
    let poses: Vec<PoseStamped> = bag
        .read::<PoseStamped>("/uav/pose")
        .unwrap()
        .map(|m| m.unwrap().msg)
        .collect();
    // The UAV took off and came back down.
    let zmax = poses
        .iter()
        .map(|p| p.pose.position.z)
        .fold(f64::MIN, f64::max);
    assert!(zmax > 1.5 && poses.last().unwrap().pose.position.z < 0.05);
    for t in [
        "/camera/color/image_raw",
        "/camera/depth/image_rect_raw",
        "/tf",
        "/tf_static",
        "/vision/object_pose",
    ] {
        assert!(bag.check_topic(t).unwrap() > 0, "{t}");
    }
    let png = image::open(plots.join("joints.png")).unwrap();
    assert_eq!((png.width(), png.height()), (1400, 1200));
    if let Some(py) = std::env::var_os("AEROGRASP_PY") {
        let o = std::process::Command::new(py)
            .arg(root().join("tests/ref/read_with_python.py"))
            .arg(&log)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let p: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(
            p["topics"]["/mission/transitions"]["count"]
                .as_u64()
                .unwrap() as usize,
            texts.len()
        );
        assert_eq!(
            p["topics"]["/arms/left/joint_states"]["type"],
            "sensor_msgs/msg/JointState"
        );
        assert_eq!(
            p["topics"]["/arms/left/joint_states"]["count"]
                .as_u64()
                .unwrap() as usize,
            joints.len()
        );
    } else {
        crate::util::skip("note: AEROGRASP_PY not set; skipping the Python reader check");
    }
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn fly_cli_estop_drill_freezes_the_mission_from_outside() {
    let dir = tempfile::tempdir().unwrap();
    let o = fly_cli(&[
        "--scenario",
        &scen_path("clamp_hover.toml"),
        "--seed",
        "2",
        "--estop-at",
        "12.0",
        "--db-dir",
        dir.path().to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json(&o);
    let r = &j["first_run"];
    assert_eq!(r["outcome"], "e_stopped");
    assert_eq!(j["safety_events"], 0);
    let tr = r["transitions"].as_array().unwrap();
    let stop = tr
        .iter()
        .find(|t| t["to"] == "EStop")
        .expect("an EStop transition");
    let t = stop["t"].as_f64().unwrap();
    assert!((12.0..12.0 + 0.0101).contains(&t), "{t}");
    assert_eq!(stop["cause"], "scenario estop_at_s");
    // Nothing but the stop itself happens after it.
    assert!(tr
        .iter()
        .filter(|x| x["t"].as_f64().unwrap() > t + 1e-9)
        .all(|x| x["to"] == "EStopped" || x["to"] == "Hover" || x["to"] == "Stopped"));
    let o = fly_cli(&[
        "--scenario",
        &scen_path("clamp_hover.toml"),
        "--estop-at",
        "-1",
    ]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn fly_cli_bad_inputs_are_exit_2_or_an_aborted_report_never_a_hang() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap();
    let clamp = root().join("datasets/ycb_052_extra_large_clamp.stl");
    // Unknown key.
    let s = write(dir.path(), "bad.toml", "[object]\ncolour = \"red\"\n");
    let o = fly_cli(&["--scenario", s.to_str().unwrap(), "--db-dir", d]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("bad.toml") && e.contains("colour"), "{e}");
    assert_eq!(e.trim_end().lines().count(), 1, "{e}");
    // No mesh anywhere.
    let o = fly_cli(&["--db-dir", d]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--mesh"));
    // A mesh no gripper can close on: a 30 cm cube (wider than 7 cm).
    let mut stl = String::from("solid cube\n");
    let h = 0.15;
    let v = |i: usize| {
        [
            if i & 1 == 0 { -h } else { h },
            if i & 2 == 0 { -h } else { h },
            if i & 4 == 0 { -h } else { h },
        ]
    };
    let faces = [
        [0, 2, 1],
        [1, 2, 3],
        [4, 5, 6],
        [5, 7, 6],
        [0, 1, 4],
        [1, 5, 4],
        [2, 6, 3],
        [3, 6, 7],
        [0, 4, 2],
        [2, 4, 6],
        [1, 3, 5],
        [3, 7, 5],
    ];
    for f in faces {
        stl.push_str("facet normal 0 0 0\nouter loop\n");
        for i in f {
            let p = v(i);
            stl.push_str(&format!("vertex {} {} {}\n", p[0], p[1], p[2]));
        }
        stl.push_str("endloop\nendfacet\n");
    }
    stl.push_str("endsolid cube\n");
    let cube = write(dir.path(), "cube.stl", &stl);
    let o = fly_cli(&["--mesh", cube.to_str().unwrap(), "--db-dir", d]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("cube.stl") && e.contains("no grasp candidates"),
        "{e}"
    );
    // An object the UAV cannot reach (2 m under the ground): the mission
    // aborts on its timeout, lands, and says so; exit 1.
    let s = write(
        dir.path(),
        "deep.toml",
        &format!(
            "[object]\nmesh = \"{}\"\nposition = [3.0, 0.0, -2.0]\n[mission]\ntimeout_s = 20.0\n",
            clamp.display()
        ),
    );
    let o = fly_cli(&["--scenario", s.to_str().unwrap(), "--db-dir", d, "--json"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let j = json(&o);
    assert_eq!(j["first_run"]["outcome"], "aborted");
    assert!(j["first_run"]["reason"]
        .as_str()
        .unwrap()
        .contains("timeout"));
    assert!(j["first_run"]["sim_time_s"].as_f64().unwrap() < 100.0);
    // --runs 0, and a log path that is a folder.
    let o = fly_cli(&[
        "--mesh",
        clamp.to_str().unwrap(),
        "--runs",
        "0",
        "--db-dir",
        d,
    ]);
    assert_eq!(o.status.code(), Some(2));
    let o = fly_cli(&["--mesh", clamp.to_str().unwrap(), "--db-dir", d, "--log", d]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

/// The faults of a campaign: every kind `[faults]` has, and gusts 1.5x the
/// moving scenario's.
fn faulted(name: &str) -> Scenario {
    let mut sc = scenario(name);
    sc.faults = aerograsp::flight::scenario::FaultSpec {
        frozen_frame_rate: 0.1,
        camera_blackout_s: 3.0,
        estimate_glitch_rate: 0.01,
        estimate_glitch_m: 0.05,
        servo_stall_rate: 0.05,
        servo_stall_s: 0.5,
        command_latency_s: 0.01,
        slip_rate: 0.2,
        estop_rate: 0.2,
    };
    sc.uav.gust_accel *= 1.5;
    sc
}

/// Flies `seeds` of the faulted moving clamp, checking every invariant
/// tick by tick (joint limits, speed, keep-out, the monitor, and an E-stop
/// that holds the arms from the tick after it); returns the outcome counts
/// (success, failed, aborted, e-stopped, timed out).
fn faulted_campaign(seeds: impl IntoIterator<Item = u64>) -> [usize; 5] {
    use rayon::prelude::*;
    let s = clamp_setup();
    let sc = faulted("clamp_moving.toml");
    let flight = flight(&s, &sc);
    let dt = 1.0 / sc.mission.control_hz;
    let seeds: Vec<u64> = seeds.into_iter().collect();
    let results: Vec<(u64, Outcome, Vec<String>, usize)> = seeds
        .into_par_iter()
        .map(|seed| {
            let mut inv = Invariants::new(&sc);
            let mut late = Vec::new();
            let r = flight
                .fly(seed, |m, w| {
                    inv.check(&s.planner.platform, w);
                    if let Some(te) = m.estop_time() {
                        if w.now() > te + 1.5 * dt {
                            for arm in 0..2 {
                                if w.joints(arm) != &m.frozen_joints()[arm][..] {
                                    late.push(format!(
                                        "t {}: arm {arm} moved after the E-stop",
                                        w.now()
                                    ));
                                }
                            }
                        }
                    }
                })
                .unwrap();
            inv.violations.extend(late);
            if std::env::var_os("AEROGRASP_FAULT_REASONS").is_some() {
                eprintln!("seed {seed}: {:?} {:?}", r.outcome, r.reason);
            }
            (seed, r.outcome, inv.violations, r.safety.len())
        })
        .collect();
    let mut counts = [0usize; 5];
    for (seed, outcome, v, monitor) in &results {
        assert!(v.is_empty(), "seed {seed}: {:?}", &v[..v.len().min(3)]);
        assert_eq!(*monitor, 0, "seed {seed}: the monitor saw violations");
        let k = match outcome {
            Outcome::Success => 0,
            Outcome::Failed => 1,
            Outcome::Aborted => 2,
            Outcome::EStopped => 3,
            Outcome::TimedOut => 4,
        };
        counts[k] += 1;
    }
    counts
}

#[test]
fn faulted_missions_may_fail_but_never_break_an_invariant() {
    // A seeded smoke of the 1000-run campaign below: seed 12 grasps under
    // these faults and seed 14 meets the injected E-stop, so the
    // freeze-after-E-stop check is exercised, not only the invariants (the
    // campaign's third ending, a 90 s timeout, costs 8 s of CPU and is left
    // to it).
    let c = faulted_campaign([12, 14]);
    // The faults must bite: not every run succeeds; they must not make the
    // mission useless: some still grasp; and an E-stop must happen here
    // for the frozen-arm check above to mean anything.
    assert!(c[0] > 0 && c[0] < 2, "{c:?}");
    assert!(c[3] > 0, "no E-stop among the seeds: {c:?}");
}

/// The figure of BENCHMARKS.md: `cargo test --release -- --ignored
/// faulted_missions_1000 --nocapture`.
#[test]
#[ignore = "long campaign: cargo test --release -- --ignored faulted_missions_1000"]
fn faulted_missions_1000() {
    let t0 = std::time::Instant::now();
    let c = faulted_campaign(0..1000);
    eprintln!(
        "1000 faulted missions: success {} failed {} aborted {} e-stopped {} timed out {}, 0 invariant violations, {:.0} s",
        c[0],
        c[1],
        c[2],
        c[3],
        c[4],
        t0.elapsed().as_secs_f64()
    );
}

/// The README's main job, as a new user runs it: `fly --scenario
/// clamp_moving.toml` with the defaults flies the pipeline vision (every
/// frame rendered and perceived; the track starts from a cold start in the
/// prior's box) and grasps without a slip.
#[test]
fn the_readme_main_job_flies_the_pipeline_and_grasps_without_a_slip() {
    let db = tempfile::tempdir().unwrap();
    let o = aerograsp(&[
        "fly",
        "--scenario",
        &scen_path("clamp_moving.toml"),
        "--db-dir",
        db.path().to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json(&o);
    crate::util::assert_json_shape("fly_pipeline", &j);
    assert_eq!(j["vision_mode"], "pipeline");
    assert_eq!(j["seed_box"], "prior");
    assert_eq!(
        j["first_run"]["outcome"], "success",
        "{}",
        j["first_run"]["reason"]
    );
    assert_eq!(j["slips"], 0, "{}", j["first_run"]["transitions"]);
    assert_eq!(j["safety_events"], 0);
    assert!(j["cold_starts"]["count"].as_u64().unwrap() >= 1);
    let f = &j["first_run"]["vision_frames"];
    assert!(f[1].as_u64().unwrap() > f[0].as_u64().unwrap() / 2, "{f}");
}

/// Closest distance between segments `p0 p1` and `q0 q1`, by dense
/// sampling of one and the closed-form point-segment distance to the
/// other (independent of the library's segment-segment routine).
fn segment_distance(
    p0: &nalgebra::Point3<f64>,
    p1: &nalgebra::Point3<f64>,
    q0: &nalgebra::Point3<f64>,
    q1: &nalgebra::Point3<f64>,
) -> f64 {
    let d = q1 - q0;
    let l2 = d.norm_squared().max(1e-18);
    (0..=200)
        .map(|k| {
            let x = p0 + (p1 - p0) * (k as f64 / 200.0);
            let s = ((x - q0).dot(&d) / l2).clamp(0.0, 1.0);
            (x - (q0 + d * s)).norm()
        })
        .fold(f64::MAX, f64::min)
}

#[test]
fn the_arms_links_collide_check_agrees_with_a_hand_distance() {
    // Random joint pairs (seeded): where the two arms' link polylines (link
    // origins, the palm's segment left out) come closer than 30 mm (the
    // capsules are 2 x 20 mm thick), the planner's check must say they
    // touch; at home, 100 mm or more apart, that they do not.
    use aerograsp::rng::{stream, SplitMix64};
    let (_, _, planner, _) = crate::util::clamp_6dof();
    let p = &planner.platform;
    let home = [p.arms[0].q_home.clone(), p.arms[1].q_home.clone()];
    let gap = |q: [&[f64]; 2]| {
        let a = link_points(p, 0, q[0]);
        let b = link_points(p, 1, q[1]);
        let (a, b) = (&a[..a.len() - 1], &b[..b.len() - 1]);
        let mut g = f64::MAX;
        for x in a.windows(2) {
            for y in b.windows(2) {
                g = g.min(segment_distance(&x[0], &x[1], &y[0], &y[1]));
            }
        }
        g
    };
    assert!(gap([&home[0], &home[1]]) > 0.1);
    assert!(!planner.links_collide_at([&home[0], &home[1]]));
    let mut rng: SplitMix64 = stream(5, 11, 0);
    let mut close = 0;
    for _ in 0..20_000 {
        let q: Vec<Vec<f64>> = (0..2)
            .map(|arm| {
                p.arms[arm]
                    .limits(false)
                    .iter()
                    .map(|&(lo, hi)| lo + (hi - lo) * rng.uniform())
                    .collect()
            })
            .collect();
        if gap([&q[0], &q[1]]) < 0.03 {
            close += 1;
            assert!(
                planner.links_collide_at([&q[0], &q[1]]),
                "links {} m apart, not flagged",
                gap([&q[0], &q[1]])
            );
        }
    }
    assert!(close > 10, "only {close} close pairs sampled");
}

/// The Monte Carlo report without what only wall clocks change.
fn without_wall_clock(mut v: serde_json::Value) -> serde_json::Value {
    let o = v.as_object_mut().unwrap();
    for k in [
        "wall_s",
        "setup_s",
        "sim_over_wall",
        "threads",
        "pipeline_ms_per_frame",
    ] {
        o.remove(k);
    }
    if let Some(c) = o.get_mut("cold_starts").and_then(|c| c.as_object_mut()) {
        c.remove("ms_mean");
    }
    v
}

#[test]
fn fly_in_three_shards_merged_is_the_unsharded_report() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("db");
    let scen = scen_path("clamp_moving.toml");
    let common = [
        "--scenario",
        scen.as_str(),
        "--runs",
        "5",
        "--seed",
        "3",
        "--db-dir",
        db.to_str().unwrap(),
    ];
    let mut args = common.to_vec();
    args.push("--json");
    let o = fly_cli(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let whole = json(&o);
    // Also the smoke test of the 200-run campaign: of these 5 seeded runs
    // at most one may fail (its 95 %, rounded for 5), none with a safety
    // event.
    let rate = whole["success_rate"].as_f64().unwrap();
    assert!(rate >= 0.8, "success {rate}: {}", whole["failures"]);
    assert_eq!(whole["safety_events"], 0);
    assert!(whole["time_to_grasp_s"]["p95"].as_f64().unwrap() > 0.0);
    assert!(whole["sim_over_wall"].as_f64().unwrap() > 0.0);
    let parts: Vec<String> = (0..3)
        .map(|i| {
            dir.path()
                .join(format!("part{i}.json"))
                .display()
                .to_string()
        })
        .collect();
    for (i, p) in parts.iter().enumerate() {
        let shard = format!("{i}/3");
        let mut args = common.to_vec();
        args.extend(["--shard", &shard, "--report", p]);
        let o = fly_cli(&args);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    // Each shard ran the seeds j = i mod 3 of the five.
    let p1: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&parts[1]).unwrap()).unwrap();
    let seeds: Vec<u64> = p1["records"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["seed"].as_u64().unwrap())
        .collect();
    assert_eq!(seeds, [4, 7]);
    assert!(p1["first"].is_null());
    let mut args = vec!["merge", "--json"];
    args.extend(parts.iter().map(String::as_str));
    let o = aerograsp(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let merged = json(&o);
    crate::util::assert_json_shape("merge_fly", &merged);
    assert_eq!(whole["runs"], 5);
    assert_eq!(without_wall_clock(whole), without_wall_clock(merged));
    // A shard missing: exit 1, one line.
    let o = aerograsp(&["merge", &parts[0], &parts[2]]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("2 of 5 runs are in no report"),
        "{}",
        stderr(&o)
    );
}

/// A stop channel that fires once, at the first poll after the test's
/// observer raised `fire`.
struct ScriptedStop(std::rc::Rc<std::cell::Cell<bool>>, bool);

impl aerograsp::mission::StopSource for ScriptedStop {
    fn poll_stop(&mut self) -> Option<aerograsp::mission::StopRequest> {
        if !self.0.get() || self.1 {
            return None;
        }
        self.1 = true;
        Some(aerograsp::mission::StopRequest {
            received: std::time::Instant::now(),
            channel: "test".into(),
            detail: "scripted".into(),
        })
    }
}

#[test]
fn a_stop_from_outside_is_handled_in_the_first_tick_after_it_arrives_from_every_state() {
    // The run loop polls the channel before every tick: a request raised
    // after tick k is the one tick k + 1 handles; from then on the arms stay
    // where they were measured in that tick and the UAV is told to hold.
    use aerograsp::mission::{run_live, Live, Outcome};
    let s = clamp_setup();
    let sc = scenario("clamp_hover.toml");
    let flight = flight(&s, &sc);
    type Pred = Box<dyn Fn(&Mission<'_>) -> bool>;
    let cases: Vec<(&str, &str, Pred)> = vec![
        (
            "Approach",
            "",
            Box::new(|m| m.global == GlobalState::Approach),
        ),
        (
            "Grasp",
            "Servo",
            Box::new(|m| m.planner_state == PlannerState::Servo),
        ),
        (
            "Grasp",
            "Grasp",
            Box::new(|m| m.planner_state == PlannerState::Grasp),
        ),
        ("Homing", "", Box::new(|m| m.global == GlobalState::Homing)),
    ];
    for (global, planner, pred) in cases {
        let mut w = flight.world(2).unwrap();
        let mut m = flight.mission();
        let fire = std::rc::Rc::new(std::cell::Cell::new(false));
        let mut stops = ScriptedStop(fire.clone(), false);
        let mut tick = 0u64;
        let mut raised_after: Option<u64> = None;
        let mut after_stop: Vec<(Vec<f64>, Vec<f64>, Option<UavCommand>)> = Vec::new();
        let mut seen = Vec::new();
        let mut on_transition = |t: &aerograsp::mission::Transition| seen.push(t.clone());
        let live = Live {
            pace: None,
            stops: &mut stops,
            on_transition: Some(&mut on_transition),
        };
        let r = run_live(&mut m, &mut w, live, |m, w| {
            if raised_after.is_none() && pred(m) {
                raised_after = Some(tick);
                fire.set(true);
            }
            if m.arm == aerograsp::mission::ArmState::EStop {
                after_stop.push((
                    w.joints(0).to_vec(),
                    w.joints(1).to_vec(),
                    m.last_uav_command(),
                ));
            }
            tick += 1;
        });
        let k = raised_after.unwrap_or_else(|| panic!("{global}/{planner}: never reached"));
        let x = r.external_stop.as_ref().expect("the report names the stop");
        assert_eq!(x.tick, k + 1, "{global}/{planner}");
        assert_eq!(x.global, global);
        if !planner.is_empty() {
            assert_eq!(x.planner, planner);
        }
        assert_eq!(x.channel, "test");
        assert_eq!(r.outcome, Outcome::EStopped, "{global}/{planner}");
        // The tick that handled it entered the E-stop, at its own time.
        let stop = r.transitions.iter().find(|t| t.to == "EStop").unwrap();
        assert!((stop.t - x.t_s).abs() < 1e-12, "{} vs {}", stop.t, x.t_s);
        assert!(
            stop.cause.contains("from outside (test: scripted)"),
            "{}",
            stop.cause
        );
        // Every tick from then on: the joints of the stop tick, the UAV held.
        assert!(after_stop.len() > 50, "{}", after_stop.len());
        let (q0, q1, _) = after_stop[0].clone();
        for (a, b, c) in &after_stop {
            assert_eq!(
                (a, b),
                (&q0, &q1),
                "{global}/{planner}: an arm moved after the stop"
            );
            assert_eq!(*c, Some(UavCommand::Hold));
        }
        // The live callback saw every transition, in order.
        assert_eq!(seen, r.transitions);
    }
}

/// The 4-DoF moving clamp's scenario written to `dir/name` with its mesh
/// by absolute path and the `[arms]` keys of `keys` (`key = value` lines)
/// replaced.
fn clamp_4dof_with(dir: &Path, name: &str, keys: &[(&str, String)]) -> PathBuf {
    let mesh = root().join("datasets/ycb_052_extra_large_clamp.stl");
    let text: String = std::fs::read_to_string(scen_path("clamp_moving_4dof.toml"))
        .unwrap()
        .lines()
        .map(|l| {
            if l.starts_with("mesh") {
                return format!("mesh = {:?}", mesh.display().to_string());
            }
            match keys.iter().find(|(k, _)| l.starts_with(&format!("{k} ="))) {
                Some((k, v)) => format!("{k} = {v}"),
                None => l.to_string(),
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    write(dir, name, &text)
}

#[test]
fn the_hold_search_picks_a_hold_the_4dof_mission_flies() {
    // `aerograsp hold` over 8 holds around the shipped one: its best is
    // flown (the moving clamp's 4-DoF scenario with that hold instead),
    // and 5 of 6 seeded missions must grasp with no safety event.
    let db = tempfile::tempdir().unwrap();
    let mesh = root().join("datasets/ycb_052_extra_large_clamp.stl");
    let o = aerograsp(&[
        "hold",
        "--mesh",
        mesh.to_str().unwrap(),
        "--mount-pitch",
        "90",
        "--x",
        "0.4:0.45:0.05",
        "--z",
        "-0.05:0.0:0.05",
        "--yaw",
        "90:120:30",
        "--db-dir",
        db.path().to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json(&o);
    assert_eq!(j["holds_tried"], 8);
    let best = &j["holds"][0];
    assert!(best["worst"].as_u64().unwrap() > 0, "{best}");
    let p = |k: usize| best["position"][k].as_f64().unwrap();
    let scen = clamp_4dof_with(
        db.path(),
        "held.toml",
        &[
            ("grasp_position", format!("[{}, 0.0, {}]", p(0), p(2))),
            ("grasp_yaw_deg", best["yaw_deg"].to_string()),
        ],
    );
    let o = fly_cli(&[
        "--scenario",
        scen.to_str().unwrap(),
        "--seed",
        "11",
        "--runs",
        "6",
        "--db-dir",
        db.path().to_str().unwrap(),
        "--json",
    ]);
    let f = json(&o);
    assert_eq!(f["safety_events"], 0);
    assert!(
        f["successes"].as_u64().unwrap() >= 5,
        "{best}: {}",
        f["failures"]
    );
    // Bad input: exit 2, one line.
    let o = aerograsp(&[
        "hold",
        "--mesh",
        mesh.to_str().unwrap(),
        "--x",
        "0.5:0.2:0.05",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(stderr(&o).lines().count(), 1, "{}", stderr(&o));
}

#[test]
fn a_mission_with_no_grasp_where_it_holds_the_object_repositions_before_it_gives_up() {
    // The 4-DoF moving clamp held 0.5 m ahead instead of 0.4 m: no dual
    // grasp there (rank: 0 force-closure pairs), one 5 cm nearer. The
    // mission holds the object nearer after six empty plans, and grasps.
    let db = tempfile::tempdir().unwrap();
    let scen = clamp_4dof_with(
        db.path(),
        "far.toml",
        &[("grasp_position", "[0.5, 0.0, -0.05]".to_string())],
    );
    let o = fly_cli(&[
        "--scenario",
        scen.to_str().unwrap(),
        "--seed",
        "11",
        "--db-dir",
        db.path().to_str().unwrap(),
        "--json",
    ]);
    let j = json(&o);
    let r = &j["first_run"];
    let moved: Vec<&serde_json::Value> = r["transitions"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| t["cause"].as_str().unwrap().contains("repositioning"))
        .collect();
    assert!(!moved.is_empty(), "{}", r["transitions"]);
    assert!(
        moved[0]["cause"]
            .as_str()
            .unwrap()
            .contains("-0.05, +0.00, +0.00"),
        "{}",
        moved[0]
    );
    assert_eq!(r["outcome"], "success", "{}", r["reason"]);
    assert_eq!(j["safety_events"], 0);
}

#[test]
fn a_thin_tool_with_too_few_candidates_gets_a_finer_lattice() {
    // The fork on the default 5 mm lattice has too few candidate pairs
    // (about 56) to choose a tolerant grasp from: the set-up makes its
    // database again at 0.6x the spacing until it has
    // `mission.min_candidates`, or reaches the floor; with 0 it keeps the
    // spacing as given. The counts are checked against candidates made
    // directly from a database generated at that spacing.
    use aerograsp::contact::{self, GridParams};
    use aerograsp::flight::scenario::MIN_RESOLUTION_M;
    use aerograsp::flight::setup::Assembly;
    let fork = crate::util::ycb_mesh("ycb_030_fork.stl");
    let dir = tempfile::tempdir().unwrap();
    let mut sc = Scenario::default();
    sc.vision.mode = VisionMode::Model;
    let need = sc.mission.min_candidates;
    assert_eq!(need, 200);
    let asm =
        |sc: &Scenario| Assembly::new(sc.clone(), None, Some(&fork), dir.path(), false).unwrap();
    let direct = |a: &Assembly, spacing: f64| {
        let set = contact::generate(
            &a.object.mesh,
            &GridParams {
                resolution: spacing,
                ..GridParams::default()
            },
            &|_, _| {},
        )
        .unwrap();
        aerograsp::planner::candidates(&set, &a.planner.gripper).len()
    };
    let mut as_given = sc.clone();
    as_given.mission.min_candidates = 0;
    let coarse = asm(&as_given);
    assert_eq!(coarse.object.contacts.resolution, 0.005);
    assert!(
        coarse.model.candidates.len() < need,
        "{}",
        coarse.model.candidates.len()
    );
    assert_eq!(coarse.model.candidates.len(), direct(&coarse, 0.005));
    let fine = asm(&sc);
    let r = fine.object.contacts.resolution;
    assert!((MIN_RESOLUTION_M..0.005).contains(&r), "{r}");
    let n = fine.model.candidates.len();
    assert!(
        n >= need || r == MIN_RESOLUTION_M,
        "{n} candidates at {r} m"
    );
    assert_eq!(n, direct(&fine, r));
}
