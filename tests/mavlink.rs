//! The autopilot link (`hardware::mavlink`, issue 24 item 1) against a
//! scripted vehicle on pymavlink (`tests/ref/mav_vehicle.py`, PyPI's
//! MAVLink implementation, not ours): arming, modes, take-off, set points
//! and landing in PX4's and ArduPilot's ways; every message we send is
//! decoded by pymavlink and its fields and frames checked; NED/FRD against
//! our ENU/FLU; link loss.

use std::f64::consts::FRAC_PI_2;
use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

use aerograsp::hardware::mavlink::{Autopilot, Link, MavlinkError, MavlinkOptions, MavlinkUav};
use aerograsp::mission::{StopSource, UavBackend, UavCommand};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::util::root;

struct Vehicle {
    child: Child,
    stdin: ChildStdin,
    out: BufReader<ChildStdout>,
    port: u16,
}

impl Vehicle {
    fn start(autopilot: &str) -> Option<Vehicle> {
        let py = std::env::var("AEROGRASP_PY").unwrap_or_else(|_| "python3".into());
        let has = Command::new(&py)
            .args(["-c", "import pymavlink"])
            .output()
            .is_ok_and(|o| o.status.success());
        if !has {
            crate::util::skip(&format!("MAVLink vehicle tests: no pymavlink for {py}"));
            return None;
        }
        let mut child = Command::new(&py)
            .arg(root().join("tests/ref/mav_vehicle.py"))
            .args(["--autopilot", autopilot])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        let stdin = child.stdin.take().unwrap();
        let mut out = BufReader::new(child.stdout.take().unwrap());
        let mut l = String::new();
        out.read_line(&mut l).unwrap();
        Some(Vehicle {
            child,
            stdin,
            out,
            port: l.trim().parse().unwrap(),
        })
    }

    fn say(&mut self, cmd: &str) -> serde_json::Value {
        writeln!(self.stdin, "{cmd}").unwrap();
        self.stdin.flush().unwrap();
        let mut l = String::new();
        self.out.read_line(&mut l).unwrap();
        serde_json::from_str(&l).unwrap()
    }

    fn url(&self) -> String {
        format!("udpout:127.0.0.1:{}", self.port)
    }
}

impl Drop for Vehicle {
    fn drop(&mut self) {
        let _ = writeln!(self.stdin, "quit");
        let _ = self.child.wait();
    }
}

/// Tick at 100 Hz, sending `cmd` every tick as the mission does, until
/// `done` or `secs`.
fn fly_until(
    uav: &mut MavlinkUav,
    cmd: UavCommand,
    secs: f64,
    done: impl Fn(&MavlinkUav) -> bool,
) -> bool {
    let t0 = Instant::now();
    while t0.elapsed().as_secs_f64() < secs {
        uav.command_uav(cmd);
        if done(uav) {
            return true;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    false
}

/// Poll `watch` until it asks to stop (at most `secs`).
fn wait_stop(
    watch: &mut aerograsp::hardware::mavlink::LinkWatch,
    secs: f64,
    what: &str,
) -> aerograsp::mission::StopRequest {
    let t0 = Instant::now();
    loop {
        if let Some(r) = watch.poll_stop() {
            return r;
        }
        assert!(t0.elapsed().as_secs_f64() < secs, "{what}");
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn yaw_of(uav: &MavlinkUav) -> f64 {
    uav.uav_telemetry()
        .world_from_body
        .rotation
        .euler_angles()
        .2
}

#[test]
fn px4_offboard_take_off_set_points_and_landing_as_pymavlink_decodes_them() {
    let Some(mut v) = Vehicle::start("px4") else {
        return;
    };
    let mut uav = MavlinkUav::connect(&v.url(), MavlinkOptions::default(), 5.0).unwrap();
    assert_eq!(uav.autopilot(), Autopilot::Px4);
    assert_eq!(uav.link(), Link::Up);
    assert!(uav.uav_telemetry().landed);
    // Take-off: set points stream first (PX4 refuses offboard otherwise),
    // then offboard, then arming; the climb is up in ENU.
    let up = fly_until(&mut uav, UavCommand::TakeOff { height: 1.5 }, 15.0, |u| {
        u.uav_telemetry().world_from_body.translation.z > 1.45
    });
    assert!(up, "{}", v.say("dump"));
    assert!(matches!(uav.take_off_result(), Some(Ok(()))));
    let d = v.say("dump");
    assert_eq!(d["armed"], true);
    assert_eq!(d["custom_mode"], 6 << 16, "offboard");
    let cmds: Vec<i64> = d["commands"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["command"].as_i64().unwrap())
        .collect();
    assert_eq!(cmds, [176, 400], "DO_SET_MODE then ARM_DISARM: {d}");
    assert_eq!(d["commands"][0]["params"][1], 6.0);
    assert_eq!(d["commands"][1]["params"][0], 1.0);
    assert_eq!(d["commands"][1]["target"], serde_json::json!([1, 1]));
    let sp = d["setpoints"].as_array().unwrap().last().unwrap().clone();
    assert_eq!(sp["frame"], 1, "MAV_FRAME_LOCAL_NED");
    // Velocity, acceleration and yaw rate ignored: 8|16|32|64|128|256|2048.
    assert_eq!(sp["type_mask"], 2552);
    assert!((sp["z"].as_f64().unwrap() + 1.5).abs() < 1e-6);
    // Our heartbeat: an onboard controller, no autopilot.
    let hb = d["heartbeats"].as_array().unwrap().last().unwrap().clone();
    assert_eq!(hb["type"], 18);
    assert_eq!(hb["autopilot"], 8);
    assert_eq!(hb["src"], serde_json::json!([1, 191]));
    // Goto in ENU: north is our y, east our x, down our -z; the heading
    // turns the same way.
    let goto = UavCommand::Goto {
        position: Point3::new(1.0, 2.0, 1.5),
        yaw: 0.3,
    };
    let there = fly_until(&mut uav, goto, 15.0, |u| {
        (u.uav_telemetry().world_from_body.translation.vector - Vector3::new(1.0, 2.0, 1.5)).norm()
            < 0.02
    });
    assert!(there, "{}", v.say("dump"));
    let d = v.say("dump");
    let sp = d["setpoints"].as_array().unwrap().last().unwrap().clone();
    let f = |k: &str| sp[k].as_f64().unwrap();
    assert!(
        (f("x") - 2.0).abs() < 1e-6 && (f("y") - 1.0).abs() < 1e-6 && (f("z") + 1.5).abs() < 1e-6,
        "{sp}"
    );
    assert!((f("yaw") - (FRAC_PI_2 - 0.3)).abs() < 1e-6, "{sp}");
    let p = d["position_ned"].as_array().unwrap();
    assert!(
        (p[0].as_f64().unwrap() - 2.0).abs() < 0.02 && (p[1].as_f64().unwrap() - 1.0).abs() < 0.02
    );
    assert!((yaw_of(&uav) - 0.3).abs() < 1e-5, "{}", yaw_of(&uav));
    // At least 10 set points per second.
    let ts: Vec<f64> = d["setpoints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["t"].as_f64().unwrap())
        .collect();
    let last = *ts.last().unwrap();
    let in_last_second = ts.iter().filter(|t| **t > last - 1.0).count();
    assert!(
        in_last_second >= 10,
        "{in_last_second} set points in the last second"
    );
    // Track: the feed-forward velocity goes out swapped, not ignored.
    uav.command_uav(UavCommand::Track {
        position: Point3::new(1.0, 2.0, 1.5),
        velocity: Vector3::new(0.2, -0.1, 0.05),
        yaw: 0.3,
    });
    std::thread::sleep(Duration::from_millis(200));
    let d = v.say("dump");
    let sp = d["setpoints"].as_array().unwrap().last().unwrap().clone();
    assert_eq!(sp["type_mask"], 2552 - 8 - 16 - 32);
    let f = |k: &str| sp[k].as_f64().unwrap();
    assert!(
        (f("vx") + 0.1).abs() < 1e-6
            && (f("vy") - 0.2).abs() < 1e-6
            && (f("vz") + 0.05).abs() < 1e-6,
        "{sp}"
    );
    // The mocap pose streamed in, in NED/FRD: a body yawed 0.3 in ENU at
    // (1, 2, 1.5) is yawed pi/2 - 0.3 at (2, 1, -1.5).
    let pose = Isometry3::from_parts(
        Translation3::new(1.0, 2.0, 1.5),
        UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3),
    );
    uav.send_vision_pose(&pose, 123_456);
    std::thread::sleep(Duration::from_millis(100));
    let d = v.say("dump");
    let e = d["vision"].as_array().unwrap().last().unwrap().clone();
    let f = |k: &str| e[k].as_f64().unwrap();
    assert!(
        (f("x") - 2.0).abs() < 1e-6 && (f("y") - 1.0).abs() < 1e-6 && (f("z") + 1.5).abs() < 1e-6,
        "{e}"
    );
    assert!(
        (f("yaw") - (FRAC_PI_2 - 0.3)).abs() < 1e-6 && f("roll").abs() < 1e-6,
        "{e}"
    );
    assert_eq!(e["usec"], 123_456);
    // Land: down, disarmed, landed.
    let down = fly_until(&mut uav, UavCommand::Land, 15.0, |u| {
        u.uav_telemetry().landed
    });
    assert!(down, "{}", v.say("dump"));
    let d = v.say("dump");
    assert_eq!(d["armed"], false);
    assert_eq!(d["counts"].get("BAD_DATA"), None, "{d}");
}

#[test]
fn ardupilot_guided_takes_off_by_nav_takeoff() {
    let Some(mut v) = Vehicle::start("ardupilot") else {
        return;
    };
    let mut uav = MavlinkUav::connect(&v.url(), MavlinkOptions::default(), 5.0).unwrap();
    assert_eq!(uav.autopilot(), Autopilot::ArduPilot);
    let up = fly_until(&mut uav, UavCommand::TakeOff { height: 1.2 }, 15.0, |u| {
        u.uav_telemetry().world_from_body.translation.z > 1.15
    });
    assert!(up, "{}", v.say("dump"));
    let d = v.say("dump");
    assert_eq!(d["custom_mode"], 4, "GUIDED");
    let c = d["commands"].as_array().unwrap();
    let ids: Vec<i64> = c.iter().map(|c| c["command"].as_i64().unwrap()).collect();
    assert_eq!(
        ids,
        [176, 400, 22],
        "DO_SET_MODE, ARM_DISARM, NAV_TAKEOFF: {d}"
    );
    assert!((c[2]["params"][6].as_f64().unwrap() - 1.2).abs() < 1e-6);
}

#[test]
fn a_refused_arming_is_an_error_and_a_silent_vehicle_is_a_lost_link() {
    let Some(mut v) = Vehicle::start("px4") else {
        return;
    };
    let mut uav = MavlinkUav::connect(&v.url(), MavlinkOptions::default(), 5.0).unwrap();
    v.say("refuse-arm");
    let t0 = Instant::now();
    let r = loop {
        uav.command_uav(UavCommand::TakeOff { height: 1.0 });
        if let Some(r) = uav.take_off_result() {
            break r;
        }
        assert!(
            t0.elapsed().as_secs_f64() < 10.0,
            "the take-off never ended"
        );
        std::thread::sleep(Duration::from_millis(10));
    };
    let e = r.expect_err("refused");
    assert_eq!(
        e,
        MavlinkError::Refused {
            command: "MAV_CMD_COMPONENT_ARM_DISARM".into(),
            result: "MAV_RESULT_DENIED".into()
        }
    );
    assert!(!uav.armed());
    // The link watch says so, once.
    let mut watch = uav.link_watch();
    let r = watch.poll_stop().expect("the failed take-off");
    assert!(
        r.detail.starts_with("take-off failed: the vehicle refused"),
        "{}",
        r.detail
    );
    assert!(watch.poll_stop().is_none());
    // Another vehicle stops talking: the link is lost past the timeout, and
    // the link watch asks the mission to stop once.
    drop(uav);
    drop(v);
    let Some(mut v) = Vehicle::start("px4") else {
        return;
    };
    let uav = MavlinkUav::connect(&v.url(), MavlinkOptions::default(), 5.0).unwrap();
    let mut watch = uav.link_watch();
    assert!(watch.poll_stop().is_none());
    v.say("silence");
    let req = wait_stop(&mut watch, 10.0, "never lost");
    assert_eq!(req.channel, "mavlink");
    assert!(
        req.detail.starts_with("link lost: no heartbeat for"),
        "{}",
        req.detail
    );
    assert!(matches!(uav.link(), Link::Lost { silent_s } if silent_s > 1.5));
    assert!(watch.poll_stop().is_none());
    // Nobody there at all.
    drop(v);
    let e = MavlinkUav::connect("udpout:127.0.0.1:9", MavlinkOptions::default(), 0.3)
        .err()
        .unwrap();
    assert!(e.to_string().contains("no heartbeat within 0.3 s"), "{e}");
    let e = MavlinkUav::connect("carrier-pigeon:here", MavlinkOptions::default(), 0.3)
        .err()
        .unwrap();
    assert!(
        e.to_string()
            .starts_with("autopilot link carrier-pigeon:here: "),
        "{e}"
    );
}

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
    let mut child = fly_hil(&v, dir.path().to_str().unwrap(), &[]);
    let mut err = BufReader::new(child.stderr.take().unwrap());
    let mut seen = Vec::new();
    loop {
        let mut l = String::new();
        assert!(
            err.read_line(&mut l).unwrap() > 0,
            "fly ended early: {seen:#?}"
        );
        let servo = l.contains("planner  Planning -> Servo");
        seen.push(l);
        if servo {
            break;
        }
    }
    v.say("silence");
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut err, &mut rest).unwrap();
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(1), "{rest}");
    let j = crate::util::json(&o);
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
fn the_fence_keeps_set_points_inside_and_slow_and_a_breach_stops_the_mission() {
    use aerograsp::hardware::mavlink::Fence;
    let Some(mut v) = Vehicle::start("px4") else {
        return;
    };
    let fence = Fence {
        min: Point3::new(-1.0, -1.0, -0.5),
        max: Point3::new(1.0, 1.0, 2.0),
        max_speed: 1.0,
        breach_margin: 0.3,
    };
    let opts = MavlinkOptions {
        fence: Some(fence),
        ..MavlinkOptions::default()
    };
    let hz = opts.setpoint_hz;
    let mut uav = MavlinkUav::connect(&v.url(), opts, 5.0).unwrap();
    let up = fly_until(&mut uav, UavCommand::TakeOff { height: 1.5 }, 15.0, |u| {
        u.uav_telemetry().world_from_body.translation.z > 1.45
    });
    assert!(up, "{}", v.say("dump"));
    // Sent 4 m east, it stops at the fence's 1 m.
    let goto = UavCommand::Goto {
        position: Point3::new(4.0, 0.0, 1.5),
        yaw: 0.0,
    };
    fly_until(&mut uav, goto, 4.0, |_| false);
    let x = uav.uav_telemetry().world_from_body.translation.x;
    assert!((x - 1.0).abs() < 0.02, "{x}");
    let d = v.say("dump");
    let sps = d["setpoints"].as_array().unwrap();
    // Every set point inside the box (NED: north = y, east = x, down = -z)
    // and each one at most max_speed / rate from the one before.
    let mut last: Option<[f64; 3]> = None;
    for sp in sps {
        let (n, e, dn) = (
            sp["x"].as_f64().unwrap(),
            sp["y"].as_f64().unwrap(),
            sp["z"].as_f64().unwrap(),
        );
        assert!(
            e <= 1.0 + 1e-6 && n.abs() <= 1.0 + 1e-6 && -dn <= 2.0 + 1e-6,
            "{sp}"
        );
        if let Some(l) = last {
            let step = ((n - l[0]).powi(2) + (e - l[1]).powi(2) + (dn - l[2]).powi(2)).sqrt();
            assert!(step <= 1.0 / hz + 1e-5, "a set point jumped {step} m");
        }
        last = Some([n, e, dn]);
    }
    // A gust pushes it 1 m further east, 0.7 m beyond the margin: the
    // link watch stops the mission.
    let mut watch = uav.link_watch();
    assert!(watch.poll_stop().is_none());
    v.say("push 0 1 0");
    let r = wait_stop(&mut watch, 2.0, "no breach seen");
    assert!(
        r.detail.starts_with("geofence breached: the vehicle at ("),
        "{}",
        r.detail
    );
}

#[test]
fn a_fence_that_cannot_be_flown_is_a_one_line_scenario_error() {
    use aerograsp::flight::Scenario;
    let e = |t: &str| {
        Scenario::from_toml_str(t, "s.toml")
            .err()
            .unwrap()
            .to_string()
    };
    let x = e("[fence]\nmin_m = [0, 0, 0]\nmax_m = [-1, 1, 1]\n");
    assert!(
        x.starts_with("s.toml: fence.min_m") && x.contains("below fence.max_m"),
        "{x}"
    );
    // A simulated flight may go anywhere; a flight on hardware must stay in.
    let far = Scenario::from_toml_str("[object]\nposition = [30, 0, 1]\n", "s.toml").unwrap();
    let x = far.fence.holds(&far, "s.toml").err().unwrap().to_string();
    assert!(
        x.contains("fence.max_m") && x.contains("object.position"),
        "{x}"
    );
    let x = e("[fence]\nmax_speed_m_s = 0\n");
    assert!(x.contains("fence.max_speed_m_s = 0"), "{x}");
    let x = e("[fence]\nceiling = 3\n");
    assert!(x.contains("ceiling"), "{x}");
    assert!(Scenario::from_toml_str("[fence]\nmax_speed_m_s = 1.5\n", "s.toml").is_ok());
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
    let scen = root()
        .join("datasets/scenarios/clamp_hover.toml")
        .display()
        .to_string();
    let cal = root()
        .join("models/arm_6dof.servos.json")
        .display()
        .to_string();
    let (url, port) = (v.url(), bus.path.clone());
    let run = |cal: &str, extra: &[&str]| {
        let mut args = vec![
            "fly",
            "--scenario",
            &scen,
            "--vision",
            "model",
            "--db-dir",
            dir.path().to_str().unwrap(),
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
        crate::util::aerograsp(&args)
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
fn a_pause_command_over_the_link_is_an_emergency_stop_and_is_acknowledged() {
    let Some(mut v) = Vehicle::start("px4") else {
        return;
    };
    let uav = MavlinkUav::connect(&v.url(), MavlinkOptions::default(), 5.0).unwrap();
    let mut watch = uav.link_watch();
    assert!(watch.poll_stop().is_none());
    v.say("estop-cmd pause");
    let r = wait_stop(&mut watch, 5.0, "no stop");
    assert_eq!(r.channel, "mavlink");
    assert!(
        r.detail
            .contains("MAV_CMD_DO_PAUSE_CONTINUE from system 1 component 1"),
        "{}",
        r.detail
    );
    std::thread::sleep(Duration::from_millis(100));
    let d = v.say("dump");
    assert_eq!(d["acks"][0]["command"], 193, "{d}");
    assert_eq!(d["acks"][0]["result"], 0, "accepted: {d}");
}

#[test]
fn the_rc_switch_stops_a_mission_flown_on_the_vehicle() {
    let Some(mut v) = Vehicle::start("px4") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mut child = fly_hil(&v, dir.path().to_str().unwrap(), &["--estop-rc", "7:1800"]);
    let mut err = BufReader::new(child.stderr.take().unwrap());
    loop {
        let mut l = String::new();
        assert!(err.read_line(&mut l).unwrap() > 0, "fly ended early");
        if l.contains("global   Idle -> Approach") {
            break;
        }
    }
    v.say("rc 7 1000");
    std::thread::sleep(Duration::from_millis(300));
    v.say("rc 7 1900");
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut err, &mut rest).unwrap();
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(1), "{rest}");
    let j = crate::util::json(&o);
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
    let mut child = fly_hil_arms(&v, &bus, dir.path().to_str().unwrap());
    let mut err = BufReader::new(child.stderr.take().unwrap());
    loop {
        let mut l = String::new();
        assert!(err.read_line(&mut l).unwrap() > 0, "fly ended early");
        if l.contains("planner  Planning -> Servo") {
            break;
        }
    }
    bus.say("mute 3");
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut err, &mut rest).unwrap();
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(1), "{rest}");
    let j = crate::util::json(&o);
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
