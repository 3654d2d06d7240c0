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
    // The vehicle stops talking: the link is lost past the timeout, and the
    // link watch asks the mission to stop once.
    let mut watch = uav.link_watch();
    assert!(watch.poll_stop().is_none());
    v.say("silence");
    let t0 = Instant::now();
    let req = loop {
        if let Some(r) = watch.poll_stop() {
            break r;
        }
        assert!(t0.elapsed().as_secs_f64() < 10.0, "never lost");
        std::thread::sleep(Duration::from_millis(10));
    };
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
    assert_eq!(j["checks"].as_array().unwrap().len(), 4);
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
