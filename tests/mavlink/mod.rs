//! The autopilot link (`hardware::mavlink`, issue 24 item 1) against a
//! scripted vehicle on pymavlink (`tests/ref/mav_vehicle.py`, PyPI's
//! MAVLink implementation, not ours): arming, modes, take-off, set points
//! and landing in PX4's and ArduPilot's ways; every message we send is
//! decoded by pymavlink and its fields and frames checked; NED/FRD against
//! our ENU/FLU; link loss. `link`: the backend in process; `fly`: the
//! CLI on the vehicle (hardware in the loop, the dry run, the stops).

mod fly;
mod link;

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

use aerograsp::hardware::mavlink::MavlinkUav;
use aerograsp::mission::{StopSource, UavBackend, UavCommand};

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
