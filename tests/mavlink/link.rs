//! The MAVLink backend in process against the scripted vehicle.

use std::f64::consts::FRAC_PI_2;
use std::time::{Duration, Instant};

use aerograsp::hardware::mavlink::{Autopilot, Link, MavlinkError, MavlinkOptions, MavlinkUav};
use aerograsp::mission::{StopSource, UavBackend, UavCommand};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use super::{fly_until, wait_stop, yaw_of, Vehicle};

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
