//! The arms' servo bus (`hardware::servo`, issue 24 item 2) against a bus
//! of Feetech SCS servos emulated behind a pseudo-terminal by
//! `tests/ref/scs_emulator.py` (written from the protocol's public
//! description, not from our code): goal positions arrive as the
//! calibration says, read-back follows the servos, a missed or corrupt reply
//! freezes the arm without a panic, and the watchdog freezes an arm whose
//! commands stop.

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::time::Duration;

use aerograsp::hardware::servo::{ServoArms, ServoCalibration};
use aerograsp::mission::ArmBackend;

use crate::util::root;

pub struct Emulator {
    child: Child,
    stdin: ChildStdin,
    out: BufReader<ChildStdout>,
    pub path: String,
}

impl Emulator {
    pub fn start(ids: &str) -> Option<Emulator> {
        Self::start_with(ids, &[])
    }

    /// [`Emulator::start`] with more of the emulator's flags.
    pub fn start_with(ids: &str, extra: &[&str]) -> Option<Emulator> {
        let py = std::env::var("AEROGRASP_PY").unwrap_or_else(|_| "python3".into());
        let script = root().join("tests/ref/scs_emulator.py");
        let mut child = match Command::new(&py)
            .arg(&script)
            .args(["--ids", ids])
            .args(extra)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
        {
            Ok(c) => c,
            Err(e) => {
                crate::util::skip(&format!("servo bus tests: no {py} ({e})"));
                return None;
            }
        };
        let stdin = child.stdin.take().unwrap();
        let mut out = BufReader::new(child.stdout.take().unwrap());
        let mut path = String::new();
        out.read_line(&mut path).unwrap();
        Some(Emulator {
            child,
            stdin,
            out,
            path: path.trim().to_string(),
        })
    }

    pub fn say(&mut self, cmd: &str) -> serde_json::Value {
        writeln!(self.stdin, "{cmd}").unwrap();
        self.stdin.flush().unwrap();
        let mut l = String::new();
        self.out.read_line(&mut l).unwrap();
        serde_json::from_str(&l).unwrap_or_else(|e| panic!("{cmd}: {e}: {l}"))
    }

    fn goal(&mut self, id: u8) -> i64 {
        self.say("dump")["servos"][id.to_string()]["goal"]
            .as_i64()
            .unwrap()
    }

    fn present(&mut self, id: u8) -> i64 {
        self.say("dump")["servos"][id.to_string()]["present"]
            .as_i64()
            .unwrap()
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        let _ = writeln!(self.stdin, "quit");
        let _ = self.child.wait();
    }
}

/// The shipped calibration of the 4-DoF arms, with a short watchdog.
fn calibration(watchdog_s: f64) -> ServoCalibration {
    let p = root().join("models/arm_4dof.servos.json");
    let mut c = ServoCalibration::load(&p).unwrap();
    c.watchdog_s = watchdog_s;
    c
}

const IDS: &str = "1,2,3,4,7,11,12,13,14,17";

#[test]
fn goal_positions_arrive_as_the_calibration_says_and_read_back_follows() {
    let Some(mut emu) = Emulator::start(IDS) else {
        return;
    };
    let cal = calibration(5.0);
    let mut arms = ServoArms::open(&emu.path, cal.clone()).unwrap();
    // Torque on at open, every servo.
    let d = emu.say("dump");
    for id in IDS.split(',') {
        assert_eq!(d["servos"][id]["torque"], 1, "{id}");
    }
    // Joint angles to ticks with the file's own numbers (not the library's).
    let q = [0.30, -0.45, 0.80, -0.10];
    arms.command_joints(0, &q);
    for (j, s) in cal.arms[0].joints.iter().enumerate() {
        let want = (s.zero_tick + s.direction * s.ticks_per_rad * q[j]).round() as i64;
        assert_eq!(emu.goal(s.id), want, "joint {j}");
    }
    // The right arm was not touched.
    assert_eq!(emu.goal(11), 512);
    // Read-back: the servos move at 400 ticks/s; after a second they are
    // there, and the measured angles are the ticks' angles.
    std::thread::sleep(Duration::from_millis(1100));
    assert!(arms.refresh().is_empty());
    for (j, s) in cal.arms[0].joints.iter().enumerate() {
        let t = emu.present(s.id) as f64;
        let want = (t - s.zero_tick) / (s.direction * s.ticks_per_rad);
        assert!((arms.joints(0)[j] - want).abs() < 1e-12, "joint {j}");
        assert!(
            (arms.joints(0)[j] - q[j]).abs() < 0.5 / s.ticks_per_rad + 1e-9,
            "joint {j}"
        );
    }
    // Load, signed by the direction bit.
    emu.say("load 12 -300");
    emu.say("load 13 250");
    assert!(arms.refresh().is_empty());
    assert_eq!(arms.loads(1)[1], -300);
    assert_eq!(arms.loads(1)[2], 250);
    // Gripper: closing writes its closed tick; held once the load says so.
    arms.command_gripper(0, true);
    arms.command_gripper(1, true);
    assert_eq!(emu.goal(7) as u16, cal.arms[0].gripper.closed_tick);
    emu.say(&format!("load 7 {}", cal.arms[0].gripper.hold_load + 10));
    emu.say(&format!("load 17 {}", cal.arms[1].gripper.hold_load + 10));
    assert!(arms.refresh().is_empty());
    assert!(arms.gripper_closed(0) && arms.holding_object());
    emu.say("load 17 5");
    arms.refresh();
    assert!(!arms.holding_object());
    // Torque off.
    arms.torque(1, false).unwrap();
    let d = emu.say("dump");
    assert_eq!(d["servos"]["11"]["torque"], 0);
    assert_eq!(d["servos"]["1"]["torque"], 1);
    // Every packet we sent had a valid checksum.
    assert_eq!(d["bad_packets"], 0, "{d}");
    assert!(arms.faults().is_empty());
}

#[test]
fn a_missed_or_corrupt_reply_freezes_its_arm_and_never_panics() {
    let Some(mut emu) = Emulator::start(IDS) else {
        return;
    };
    let mut arms = ServoArms::open(&emu.path, calibration(5.0)).unwrap();
    // A corrupt reply from a right-arm servo: the right arm freezes.
    emu.say("corrupt 13");
    let f = arms.refresh();
    assert_eq!(f.len(), 1, "{f:?}");
    assert_eq!(f[0].arm, 1);
    assert!(
        f[0].what.contains("corrupt reply from servo 13"),
        "{}",
        f[0].what
    );
    assert!(arms.frozen(1) && !arms.frozen(0));
    // Its commands are refused; the left arm's still arrive.
    arms.command_joints(1, &[0.5, 0.5, 0.5, 0.5]);
    assert_eq!(emu.goal(11), 512);
    arms.command_joints(0, &[1.0, 0.0, 0.0, 0.0]);
    assert_eq!(emu.goal(1), 512 + 293);
    // A servo that stops answering: the left arm freezes at its measured
    // joints, the goals written once more.
    std::thread::sleep(Duration::from_millis(300));
    emu.say("mute 2");
    let f = arms.refresh();
    assert_eq!(f.len(), 1, "{f:?}");
    assert!(f[0].what.contains("no reply from servo 2"), "{}", f[0].what);
    assert!(arms.frozen(0));
    let g = emu.goal(1);
    assert!(
        g > 512 && g < 512 + 293,
        "frozen short of the 1 rad goal: {g}"
    );
    // Later refreshes and commands are quiet, not panics.
    arms.command_joints(0, &[0.0; 4]);
    assert_eq!(emu.goal(1), g);
    assert!(arms.refresh().is_empty());
    assert_eq!(arms.faults().len(), 2);
    // Opening a bus with a servo missing names it.
    drop(arms);
    let e = ServoArms::open(&emu.path, calibration(5.0))
        .err()
        .expect("servo 2 is muted");
    assert!(e.to_string().contains("no answer from servo(s) [2]"), "{e}");
}

#[test]
fn the_watchdog_freezes_an_arm_whose_commands_stop() {
    let Some(mut emu) = Emulator::start(IDS) else {
        return;
    };
    let mut arms = ServoArms::open(&emu.path, calibration(0.4)).unwrap();
    // Keep the right arm alive; send the left arm far away once, then stop.
    arms.command_joints(0, &[1.2, 0.0, 0.0, 0.0]);
    let far = emu.goal(1);
    assert!(far > 800, "{far}");
    let t0 = std::time::Instant::now();
    while t0.elapsed() < Duration::from_millis(650) {
        std::thread::sleep(Duration::from_millis(20));
        arms.command_joints(1, &[0.0; 4]);
        arms.refresh();
    }
    // 0.65 s later the left arm is frozen where it was measured, short of
    // the goal (352 ticks at 400 ticks/s), and says why; the right arm,
    // commanded every 20 ms, is not.
    assert!(arms.frozen(0) && !arms.frozen(1));
    let g = emu.goal(1);
    assert!(g < far && g > 512, "{g} vs {far}");
    let f = arms.faults();
    assert_eq!(f.len(), 1, "{f:?}");
    assert!(
        f[0].what.starts_with("watchdog: no command for"),
        "{}",
        f[0].what
    );
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(emu.present(1), g, "the servo stopped at the frozen goal");
}

#[test]
fn calibration_files_and_ports_that_are_wrong_are_one_line_errors() {
    let c = |t: &str| {
        ServoCalibration::from_json_str(t, "cal.json")
            .err()
            .unwrap()
            .to_string()
    };
    let good = std::fs::read_to_string(root().join("models/arm_4dof.servos.json")).unwrap();
    assert!(c("{").starts_with("cal.json: "));
    let dup = good.replacen("\"id\": 2,", "\"id\": 1,", 1);
    assert!(c(&dup).contains("servo ID 1 is used twice"), "{}", c(&dup));
    let dir = good.replacen("\"direction\": 1.0", "\"direction\": 2.0", 1);
    assert!(c(&dir).contains("direction must be 1 or -1"), "{}", c(&dir));
    let e = ServoArms::open("/dev/no-such-servo-bus", calibration(1.0))
        .err()
        .unwrap()
        .to_string();
    assert!(e.starts_with("servo bus /dev/no-such-servo-bus: "), "{e}");
    assert_eq!(e.lines().count(), 1);
}

#[test]
fn servo_check_is_a_go_no_go_list_that_moves_nothing() {
    let Some(mut emu) = Emulator::start(IDS) else {
        return;
    };
    let cal = root()
        .join("models/arm_4dof.servos.json")
        .display()
        .to_string();
    let run = |args: &[&str]| {
        let mut v = vec!["servo", "check", "--calibration", &cal];
        v.extend_from_slice(args);
        crate::util::aerograsp(&v)
    };
    let o = run(&["--port", &emu.path, "--json"]);
    assert!(o.status.success(), "{}", crate::util::stderr(&o));
    let j = crate::util::json(&o);
    assert_eq!(j["go"], true);
    let s = j["servos"].as_array().unwrap();
    assert_eq!(s.len(), 10);
    assert_eq!(s[0]["reading"]["position"], 512);
    assert_eq!(s[0]["reading"]["voltage_dv"], 74);
    assert_eq!(s[4]["joint"], serde_json::Value::Null);
    // Nothing was switched on.
    let d = emu.say("dump");
    assert_eq!(d["servos"]["1"]["torque"], 0);
    // A missing servo: no-go, exit 1, one line naming it.
    emu.say("mute 13");
    let o = run(&["--port", &emu.path]);
    assert_eq!(o.status.code(), Some(1));
    let e = crate::util::stderr(&o);
    assert!(e.contains("servo(s) [13]") && e.lines().count() == 1, "{e}");
    let out = String::from_utf8(o.stdout).unwrap();
    assert!(
        out.lines().any(|l| l.starts_with("no-go  servo  13")),
        "{out}"
    );
    // No such port: exit 2.
    let o = run(&["--port", "/dev/no-such-servo-bus"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn packets_are_the_protocol_descriptions_bytes() {
    use aerograsp::hardware::scs::{packet, sync_write, Instruction, Series};
    // The PING of servo 1 as the protocol description spells it.
    assert_eq!(
        packet(1, Instruction::Ping, &[]),
        [0xFF, 0xFF, 0x01, 0x02, 0x01, 0xFB]
    );
    // READ 2 bytes at 56 from servo 1: checksum !(1 + 4 + 2 + 56 + 2).
    assert_eq!(
        packet(1, Instruction::Read, &[56, 2]),
        [0xFF, 0xFF, 0x01, 0x04, 0x02, 0x38, 0x02, 0xBE]
    );
    // SYNC WRITE to the broadcast ID: address, length, then ID and data rows.
    let p = sync_write(42, &[(1, vec![2, 0]), (2, vec![1, 0])]);
    assert_eq!(&p[..7], &[0xFF, 0xFF, 0xFE, 10, 0x83, 42, 2]);
    assert_eq!(&p[7..13], &[1, 2, 0, 2, 1, 0]);
    assert_eq!(
        p[13],
        !(0xFEu8.wrapping_add(10 + 0x83 + 42 + 2 + 1 + 2 + 2 + 1))
    );
    assert_eq!(Series::Scs.word(0x1234), [0x12, 0x34]);
    assert_eq!(Series::Sts.word(0x1234), [0x34, 0x12]);
}

/// Drive arm 0's first joint at the top speed, hold it where it was last
/// read, and watch it stop for 0.4 s (re-held every 10 ms, as the mission
/// does): its speed when held, the farthest a reading was from the hold,
/// and the tolerance the bus gave the hold.
fn stop_from_speed(path: &str, cal: ServoCalibration) -> (f64, f64, f64) {
    let mut arms = ServoArms::open(path, cal).unwrap();
    arms.limit_speed(5.0);
    let start = arms.joints(0)[0];
    let goal = if start < 0.5 { 1.5 } else { -1.5 };
    arms.command_joints(0, &[goal, 0.0, 0.0, 0.0]);
    let mut v = 0.0;
    for _ in 0..100 {
        std::thread::sleep(Duration::from_millis(10));
        assert!(arms.refresh().is_empty());
        v = arms.joint_speeds(0).unwrap()[0];
        if v > 4.5 {
            break;
        }
    }
    assert!(v > 4.5, "the joint never reached speed: {v}");
    let held = arms.joints(0).to_vec();
    std::thread::sleep(Duration::from_millis(10));
    arms.freeze_joints(0, &held);
    let tol = arms.stop_tolerance(0).unwrap()[0];
    let mut worst: f64 = 0.0;
    for _ in 0..40 {
        std::thread::sleep(Duration::from_millis(10));
        assert!(arms.refresh().is_empty());
        arms.command_joints(0, &held);
        worst = worst.max((arms.joints(0)[0] - held[0]).abs());
    }
    // It came back to the hold.
    assert!(
        (arms.joints(0)[0] - held[0]).abs() < 2.0 / 293.07,
        "{:?}",
        arms.joints(0)
    );
    (v, worst, tol)
}

#[test]
fn a_held_servo_runs_on_past_its_reading_within_the_stop_tolerance_and_no_farther() {
    // Servos whose readings lag their motion by 30 ms, at 5 rad/s.
    let Some(emu) = Emulator::start_with(IDS, &["--speed", "1465", "--lag-ms", "30"]) else {
        return;
    };
    let mut cal = calibration(5.0);
    cal.read_lag_ms = 30.0;
    let (v, worst, tol) = stop_from_speed(&emu.path, cal.clone());
    // It ran on past the reading it was held at: about v x (30 ms of lag
    // + the 10 ms since the read), then came back.
    assert!(worst > v * 0.030, "v {v}, ran on {worst}");
    assert!(worst <= tol, "ran on {worst} rad, {tol} allowed");
    eprintln!("stop from {v:.2} rad/s: ran on {worst:.3} rad, {tol:.3} allowed");
    // A calibration that says the servo stops dead where it was read (no
    // lag, no braking distance, no dead band) allows less than happened:
    // the safety monitor would call that arm moved.
    cal.read_lag_ms = 0.0;
    cal.brake_rad_s2 = 1e9;
    cal.deadband_ticks = 0;
    let (v, worst, tol) = stop_from_speed(&emu.path, cal);
    assert!(worst > tol, "v {v}, ran on {worst}, {tol} allowed");
}
