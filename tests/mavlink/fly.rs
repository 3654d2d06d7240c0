//! `fly` and `uav check` on the scripted vehicle: hardware in the loop,
//! the dry run, and what stops a mission flown on it.

use std::io::BufRead;
use std::io::BufReader;
use std::process::{Command, Stdio};
use std::time::Duration;

use super::Vehicle;
use crate::util::root;

#[test]
fn uav_check_is_a_go_no_go_list_without_arming() {
    let Some(mut v) = Vehicle::start("ardupilot") else {
        return;
    };
    let o = crate::util::aerograsp(&["uav", "check", "--uav", &v.url(), "--json"]);
    assert!(o.status.success(), "{}", crate::util::stderr(&o));
    let j = crate::util::json(&o);
    assert_eq!(j["go"], true, "{j}");
    assert_eq!(j["checks"].as_array().unwrap().len(), 5);
    assert_eq!(j["checks"][1]["check"], "autopilot");
    assert!(
        j["checks"][0]["detail"]
            .as_str()
            .unwrap()
            .starts_with("ArduPilot autopilot"),
        "{j}"
    );
    // Nothing was commanded.
    let d = v.say("dump");
    assert_eq!(d["commands"].as_array().unwrap().len(), 0);
    assert_eq!(d["setpoints"].as_array().unwrap().len(), 0);
    assert_eq!(d["armed"], false);
    // A silent vehicle: no-go, exit 1, one line.
    v.say("silence");
    std::thread::sleep(Duration::from_millis(100));
    let o = crate::util::aerograsp(&["uav", "check", "--uav", &v.url(), "--wait", "1.5"]);
    assert_eq!(o.status.code(), Some(1));
    let e = crate::util::stderr(&o);
    assert!(
        e.contains("no-go: heartbeat") && e.lines().count() == 1,
        "{e}"
    );
    // A bad address: exit 2.
    let o = crate::util::aerograsp(&["uav", "check", "--uav", "carrier-pigeon:here"]);
    assert_eq!(o.status.code(), Some(2));
}

/// A running `fly` whose stderr is read line by line.
struct Running {
    child: std::process::Child,
    err: BufReader<std::process::ChildStderr>,
}

impl Running {
    fn new(mut child: std::process::Child) -> Running {
        let err = BufReader::new(child.stderr.take().unwrap());
        Running { child, err }
    }

    /// Read stderr until a line holding `needle` (the live transitions).
    fn wait_line(&mut self, needle: &str) {
        let mut seen = Vec::new();
        loop {
            let mut l = String::new();
            assert!(
                self.err.read_line(&mut l).unwrap() > 0,
                "fly ended early: {seen:#?}"
            );
            if l.contains(needle) {
                return;
            }
            seen.push(l);
        }
    }

    /// Wait for the end: exit 1, its JSON and the rest of stderr.
    fn stopped(mut self) -> (serde_json::Value, String) {
        let mut rest = String::new();
        std::io::Read::read_to_string(&mut self.err, &mut rest).unwrap();
        let o = self.child.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(1), "{rest}");
        (crate::util::json(&o), rest)
    }
}

/// `fly` on the shipped clamp_hover scenario with the calibrated vision,
/// flown on the scripted vehicle `v`, then `extra`; stdout and stderr piped.
fn fly_hil(v: &Vehicle, db: &str, extra: &[&str]) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_aerograsp"))
        .args(["fly", "--scenario"])
        .arg(root().join("datasets/scenarios/clamp_hover.toml"))
        .args(["--vision", "model", "--seed", "2", "--db-dir", db, "--json"])
        .args(["--backend", "mavlink", "--uav", &v.url()])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

#[test]
fn fly_with_the_mavlink_backend_flies_the_mission_on_the_vehicle_and_lands() {
    let Some(mut v) = Vehicle::start("px4") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let o = fly_hil(&v, dir.path().to_str().unwrap(), &[])
        .wait_with_output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{err}");
    let j = crate::util::json(&o);
    let r = &j["first_run"];
    assert_eq!(r["outcome"], "success", "{err}");
    assert_eq!(j["safety_events"], 0);
    let tr = r["transitions"].as_array().unwrap();
    assert!(tr
        .iter()
        .any(|t| t["from"] == "Landing" && t["to"] == "Landed"));
    // The vehicle flew it: offboard, armed, set points, landed, disarmed.
    let d = v.say("dump");
    assert_eq!(d["armed"], false, "{d}");
    let z = d["position_ned"][2].as_f64().unwrap();
    assert!(z > -0.05, "{z}");
    let ids: Vec<i64> = d["commands"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["command"].as_i64().unwrap())
        .collect();
    assert_eq!(ids, [176, 400, 21], "{d}");
    assert!(
        d["counts"]["SET_POSITION_TARGET_LOCAL_NED"]
            .as_i64()
            .unwrap()
            > 50
    );
    // The live transitions on stderr are the report's.
    assert_eq!(err.lines().filter(|l| l.contains(" -> ")).count(), tr.len());
}

#[test]
fn a_vehicle_that_falls_silent_mid_mission_stops_it() {
    let Some(mut v) = Vehicle::start("px4") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mut run = Running::new(fly_hil(&v, dir.path().to_str().unwrap(), &[]));
    run.wait_line("planner  Planning -> Servo");
    v.say("silence");
    let (j, rest) = run.stopped();
    let r = &j["first_run"];
    assert_eq!(r["outcome"], "e_stopped", "{rest}");
    assert_eq!(r["external_stop"]["channel"], "mavlink");
    let detail = r["external_stop"]["detail"].as_str().unwrap();
    assert!(
        detail.starts_with("link lost: no heartbeat for"),
        "{detail}"
    );
    assert_eq!(j["safety_events"], 0);
    assert!(
        rest.lines()
            .last()
            .unwrap()
            .contains("emergency stop from outside (mavlink"),
        "{rest}"
    );
}

#[test]
fn fly_on_a_vehicle_that_refuses_to_arm_stops_at_once_and_never_moves_the_arms() {
    let Some(mut v) = Vehicle::start("px4") else {
        return;
    };
    v.say("refuse-arm");
    let dir = tempfile::tempdir().unwrap();
    let o = fly_hil(&v, dir.path().to_str().unwrap(), &[])
        .wait_with_output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(1), "{err}");
    let last = err.lines().last().unwrap();
    assert!(
        last.contains("take-off failed: the vehicle refused MAV_CMD_COMPONENT_ARM_DISARM"),
        "{last}"
    );
    let j = crate::util::json(&o);
    let r = &j["first_run"];
    assert_eq!(r["outcome"], "e_stopped");
    assert_eq!(r["external_stop"]["global"], "Approach");
    assert_eq!(
        r["external_stop"]["planner"], "Idle",
        "the arms were never planned for"
    );
    assert!(r["sim_time_s"].as_f64().unwrap() < 5.0);
    assert_eq!(v.say("dump")["armed"], false);
    // An address nobody answers: exit 2 before anything runs.
    let o = crate::util::fly_hover(
        dir.path().to_str().unwrap(),
        &[
            "--backend",
            "mavlink",
            "--uav",
            "udpout:127.0.0.1:9",
            "--uav-wait",
            "0.5",
        ],
    );
    assert_eq!(o.status.code(), Some(2));
    let e = crate::util::stderr(&o);
    assert!(
        e.contains("no heartbeat within") && e.lines().count() == 1,
        "{e}"
    );
}

#[test]
fn fly_dry_run_checks_the_vehicle_and_the_servo_bus_without_moving_anything() {
    let Some(mut v) = Vehicle::start("px4") else {
        return;
    };
    let Some(mut bus) = crate::servo::Emulator::start("1,2,3,4,5,6,7,11,12,13,14,15,16,17") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let cal = root()
        .join("models/arm_6dof.servos.json")
        .display()
        .to_string();
    let (url, port) = (v.url(), bus.path.clone());
    let run = |cal: &str, extra: &[&str]| {
        let mut args = vec![
            "--dry-run",
            "--backend",
            "mavlink",
            "--uav",
            &url,
            "--arms",
            &port,
            "--servo-calibration",
            cal,
        ];
        args.extend_from_slice(extra);
        crate::util::fly_hover(dir.path().to_str().unwrap(), &args)
    };
    let o = run(&cal, &["--json"]);
    assert!(o.status.success(), "{}", crate::util::stderr(&o));
    let j = crate::util::json(&o);
    assert_eq!(j["go"], true, "{j}");
    let checks = j["checks"].as_array().unwrap();
    let names: Vec<&str> = checks
        .iter()
        .map(|c| c["check"].as_str().unwrap())
        .collect();
    for n in [
        "scenario",
        "uav heartbeat",
        "uav LOCAL_POSITION_NED",
        "servo calibration arm 1",
        "servo 16 (arm 1 joint 5)",
        "camera",
    ] {
        assert!(names.contains(&n), "{n} not in {names:?}");
    }
    // Nothing armed, commanded or switched on.
    let d = v.say("dump");
    assert_eq!(d["commands"].as_array().unwrap().len(), 0);
    assert_eq!(d["setpoints"].as_array().unwrap().len(), 0);
    assert_eq!(bus.say("dump")["servos"]["1"]["torque"], 0);
    // A missing servo and a calibration for the wrong arm: no-go, exit 1.
    bus.say("mute 5");
    let cal4 = root()
        .join("models/arm_4dof.servos.json")
        .display()
        .to_string();
    let o = run(&cal4, &[]);
    assert_eq!(o.status.code(), Some(1));
    let e = crate::util::stderr(&o);
    assert!(
        e.contains("no-go: servo calibration arm 0, servo calibration arm 1"),
        "{e}"
    );
    let o = run(&cal, &[]);
    assert_eq!(o.status.code(), Some(1));
    let e = crate::util::stderr(&o);
    assert!(
        e.contains("no-go: servo 5 (arm 0 joint 4)") && e.lines().count() == 1,
        "{e}"
    );
    let out = String::from_utf8(o.stdout).unwrap();
    assert!(
        out.lines().any(|l| l.starts_with("no-go  servo 5")),
        "{out}"
    );
}

#[test]
fn the_rc_switch_stops_a_mission_flown_on_the_vehicle() {
    let Some(mut v) = Vehicle::start("px4") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mut run = Running::new(fly_hil(
        &v,
        dir.path().to_str().unwrap(),
        &["--estop-rc", "7:1800"],
    ));
    run.wait_line("global   Idle -> Approach");
    v.say("rc 7 1000");
    std::thread::sleep(Duration::from_millis(300));
    v.say("rc 7 1900");
    let (j, _) = run.stopped();
    let x = &j["first_run"]["external_stop"];
    assert_eq!(x["channel"], "mavlink", "{x}");
    assert!(
        x["detail"]
            .as_str()
            .unwrap()
            .contains("RC channel 7 at 1900 us"),
        "{x}"
    );
    assert_eq!(j["safety_events"], 0);
    // A bad switch: exit 2.
    let o = crate::util::fly_hover(
        dir.path().to_str().unwrap(),
        &[
            "--backend",
            "mavlink",
            "--uav",
            &v.url(),
            "--estop-rc",
            "19:1800",
        ],
    );
    assert_eq!(o.status.code(), Some(2));
}

/// [`fly_hil`] with the arms on the emulated servo bus `bus`.
fn fly_hil_arms(v: &Vehicle, bus: &crate::servo::Emulator, db: &str) -> std::process::Child {
    let cal = root().join("models/arm_6dof.servos.json");
    let cal = cal.display().to_string();
    fly_hil(v, db, &["--arms", &bus.path, "--servo-calibration", &cal])
}

const BUS_6DOF: &str = "1,2,3,4,5,6,7,11,12,13,14,15,16,17";

#[test]
fn fly_on_the_vehicle_and_the_servo_bus_grasps_the_simulated_object_and_lands() {
    let Some(mut v) = Vehicle::start("px4") else {
        return;
    };
    let Some(mut bus) = crate::servo::Emulator::start_with(BUS_6DOF, &["--speed", "3000"]) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let o = fly_hil_arms(&v, &bus, dir.path().to_str().unwrap())
        .wait_with_output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{err}");
    let j = crate::util::json(&o);
    assert_eq!(j["first_run"]["outcome"], "success", "{err}");
    // The servos' own speeds, checked by the monitor, never passed the
    // arms' limit (their goal speed is capped at it).
    assert_eq!(j["safety_events"], 0, "{}", j["first_run"]["safety_events"]);
    let d = bus.say("dump");
    // The arms moved (off the 512 they started at), at the capped speed,
    // and both grippers are at their closed tick, holding.
    let moved = ["1", "2", "3", "11", "12", "13"]
        .iter()
        .filter(|id| d["servos"][**id]["goal"] != 512)
        .count();
    assert!(moved >= 4, "{d}");
    assert_eq!(
        d["servos"]["1"]["speed"], 1465,
        "5 rad/s x 293.07 ticks/rad"
    );
    assert_eq!(d["servos"]["7"]["goal"], 300);
    assert_eq!(d["servos"]["17"]["goal"], 300);
    assert_eq!(d["bad_packets"], 0);
    assert_eq!(v.say("dump")["armed"], false);
}

#[test]
fn a_servo_that_stops_answering_mid_mission_stops_it() {
    let Some(v) = Vehicle::start("px4") else {
        return;
    };
    let Some(mut bus) = crate::servo::Emulator::start_with(BUS_6DOF, &["--speed", "3000"]) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mut run = Running::new(fly_hil_arms(&v, &bus, dir.path().to_str().unwrap()));
    run.wait_line("planner  Planning -> Servo");
    bus.say("mute 3");
    let (j, _) = run.stopped();
    let x = &j["first_run"]["external_stop"];
    assert_eq!(x["channel"], "servo", "{x}");
    assert!(
        x["detail"]
            .as_str()
            .unwrap()
            .contains("no reply from servo 3"),
        "{x}"
    );
    assert_eq!(j["first_run"]["outcome"], "e_stopped");
}

#[test]
fn fly_with_the_live_camera_sees_the_object_through_its_frames_on_the_vehicle() {
    let Some(v) = Vehicle::start("px4") else {
        return;
    };
    let Some(bus) = crate::servo::Emulator::start_with(BUS_6DOF, &["--speed", "3000"]) else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let bag = tmp.path().join("clamp.mcap");
    crate::util::record_swaying_clamp(&bag, "2");
    let growing = tmp.path().join("growing.mcap");
    std::fs::File::create(&growing).unwrap();
    let cal = root().join("models/arm_6dof.servos.json");
    let child = Command::new(env!("CARGO_BIN_EXE_aerograsp"))
        .args(["fly", "--scenario"])
        .arg(root().join("datasets/scenarios/clamp051_detector.toml"))
        .args(["--db-dir", tmp.path().to_str().unwrap(), "--json"])
        .args(["--backend", "mavlink", "--uav", &v.url()])
        .args(["--arms", &bus.path, "--servo-calibration"])
        .arg(&cal)
        .arg("--camera")
        .arg(&growing)
        .args(["--estop-from", "stdin"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut run = Running::new(child);
    run.wait_line("global   Idle -> Approach");
    // The camera's recorder starts once the mission flies, and stops.
    crate::util::grow_recording(&bag, &growing).join().unwrap();
    std::thread::sleep(Duration::from_millis(1000));
    let mut stdin = run.child.stdin.take().unwrap();
    std::io::Write::write_all(&mut stdin, b"estop\n").unwrap();
    let (j, rest) = run.stopped();
    let r = &j["first_run"];
    assert_eq!(r["external_stop"]["channel"], "stdin", "{rest}");
    let c = &r["camera"];
    let frames = c["tail"]["frames"].as_u64().unwrap();
    let n = |k: &str| c[k].as_u64().unwrap();
    // Every frame landed and was perceived or passed over for a newer one.
    assert_eq!(frames, 60, "{c}");
    assert_eq!(n("perceived") + n("dropped") + n("skipped"), frames, "{c}");
    // The recording does not move with the vehicle, and the tracker's
    // filter runs in the world frame of the vehicle's own estimate: once
    // the UAV flies, the object seems to fly along and much is gated out;
    // a measurement of it is what this shows (the frame-for-frame
    // comparison is tests/live.rs's).
    assert!(n("measured") >= 1, "{c}");
    // The mission's vision was the camera's: at most one observation per
    // perceived frame (the simulated world's camera would have given one
    // per period of the whole flight, frames or not), the object in some.
    let vf = |k: usize| r["vision_frames"][k].as_u64().unwrap();
    assert!(vf(0) >= 1 && vf(0) <= n("perceived"), "{r}");
    assert!(vf(1) >= 1 && vf(1) <= n("measured"), "{r}");
    assert!(
        rest.lines()
            .any(|l| l.starts_with("camera: 60 frames landed")),
        "{rest}"
    );
    eprintln!("fly --camera: {c}, vision_frames {}", r["vision_frames"]);
}

#[test]
fn an_estop_while_real_servos_move_is_no_safety_event_as_they_brake() {
    let Some(v) = Vehicle::start("px4") else {
        return;
    };
    // Servos at 5 rad/s whose readings lag 15 ms: held where they were
    // read, they run on past it and come back (tests/servo.rs measures it).
    let Some(bus) =
        crate::servo::Emulator::start_with(BUS_6DOF, &["--speed", "1465", "--lag-ms", "15"])
    else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let stop = dir.path().join("stop");
    // (Before the allowance counted the speed a joint may have gained since
    // its stale reading, a joint that read 0 rad/s as it started moved 2-3
    // ticks past its hold: 4 events on a loaded machine. The stops-dead
    // calibration's counterpart is tests/servo.rs's.)
    let cal = root().join("models/arm_6dof.servos.json");
    let mut run = Running::new(fly_hil(
        &v,
        dir.path().to_str().unwrap(),
        &[
            "--arms",
            &bus.path,
            "--servo-calibration",
            cal.to_str().unwrap(),
            "--estop-from",
            &format!("file:{}", stop.display()),
        ],
    ));
    run.wait_line("planner  Planning -> Servo");
    std::thread::sleep(Duration::from_millis(150));
    std::fs::write(&stop, "estop").unwrap();
    let (j, rest) = run.stopped();
    let r = &j["first_run"];
    assert_eq!(r["external_stop"]["planner"], "Servo", "{rest}");
    assert_eq!(j["safety_events"], 0, "{}", r["safety_events"]);
}
