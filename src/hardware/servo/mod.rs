//! The arms' servo bus (issue 24, item 2): two arms of Feetech SCS/STS smart
//! servos on one serial line, as the hecatonquiros arms are built (their
//! driver addresses servo `10 * arm + joint + 1` and the gripper `10 * arm +
//! 7`). [`ServoArms`] implements `mission::ArmBackend`: joint commands go
//! out as one SYNC WRITE of goal positions per arm, [`ServoArms::refresh`]
//! reads back present position and load of every servo, and a watchdog
//! thread freezes an arm whose commands stop.
//!
//! A fault freezes the arm, never panics: a reply that does not come within
//! the timeout, a corrupt reply or a servo's error bits make that arm hold
//! its last measured joints (their goal positions written once more) and
//! refuse further commands; [`ServoArms::faults`] says what happened. The
//! other arm goes on.
//!
//! Owns: the bus transactions, faults and the watchdog; the calibration
//! file is `calibration`'s. Does not own the packets (`hardware::scs`) or the arm
//! controller's limits (`mission::arms`).

mod calibration;

use std::io::{Read, Write};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use serde::Serialize;

use super::scs::{self, addr, Instruction, Series, StatusError};
pub use calibration::{ArmServos, GripperServo, JointServo, ServoCalibration, ServoError};

/// A fault on the bus.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ServoFault {
    /// The arm it froze.
    pub arm: usize,
    /// What happened.
    pub what: String,
}

/// What one servo said in a refresh.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ServoReading {
    /// Servo ID.
    pub id: u8,
    /// Present position (ticks).
    pub position: u16,
    /// Present speed, magnitude (ticks/s; the direction bit dropped).
    pub speed: u16,
    /// Present load, signed by direction (the servo's 0-1023 scale).
    pub load: i16,
    /// Supply voltage (0.1 V).
    pub voltage_dv: u8,
    /// Temperature (deg C).
    pub temperature_c: u8,
}

/// A port: any byte stream whose reads time out (a serial port; a pipe in
/// tests).
pub trait Port: Read + Write + Send {}
impl<T: Read + Write + Send> Port for T {}

/// The bus and what the watchdog shares with the control loop.
struct Shared {
    port: Box<dyn Port>,
    series: Series,
    /// Per arm: the last command's instant, frozen, the last measured ticks.
    last_command: [Instant; 2],
    frozen: [bool; 2],
    measured_ticks: [Vec<u16>; 2],
    faults: Vec<ServoFault>,
    /// Goal speed per joint (ticks/s; 0: the servo's own top speed).
    speeds: [Vec<u16>; 2],
}

impl Shared {
    fn new(port: Box<dyn Port>, series: Series) -> Shared {
        let now = Instant::now();
        Shared {
            port,
            series,
            last_command: [now, now],
            frozen: [false, false],
            measured_ticks: [Vec::new(), Vec::new()],
            faults: Vec::new(),
            speeds: [Vec::new(), Vec::new()],
        }
    }

    fn send(&mut self, bytes: &[u8]) -> Result<(), StatusError> {
        // Drop anything stale before a new question.
        self.port
            .write_all(bytes)
            .and_then(|_| self.port.flush())
            .map_err(|e| StatusError::Io(e.to_string()))
    }

    fn ask(
        &mut self,
        id: u8,
        instr: Instruction,
        params: &[u8],
        n: usize,
    ) -> Result<Vec<u8>, StatusError> {
        self.send(&scs::packet(id, instr, params))?;
        scs::read_status(&mut self.port, id, n)
    }

    fn goals(&mut self, a: usize, arm: &ArmServos, ticks: &[u16]) -> Result<(), StatusError> {
        let rows: Vec<(u8, Vec<u8>)> = arm
            .joints
            .iter()
            .zip(ticks)
            .enumerate()
            .map(|(j, (s, t))| {
                let mut d = self.series.word(*t).to_vec();
                // Goal time 0; the goal speed, 0 for the servo's own top.
                let speed = self.speeds[a].get(j).copied().unwrap_or(0);
                d.extend_from_slice(&[0, 0]);
                d.extend_from_slice(&self.series.word(speed));
                (s.id, d)
            })
            .collect();
        self.send(&scs::sync_write(addr::GOAL_POSITION, &rows))
    }

    /// Freeze `arm` at its last measured ticks (once).
    fn freeze(&mut self, a: usize, arm: &ArmServos, why: String) {
        if self.frozen[a] {
            return;
        }
        self.frozen[a] = true;
        let ticks = self.measured_ticks[a].clone();
        let what = match self.goals(a, arm, &ticks) {
            Ok(()) => why,
            Err(e) => format!("{why}; the freeze could not be sent: {e}"),
        };
        self.faults.push(ServoFault { arm: a, what });
    }
}

fn lock(m: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// Both arms on one servo bus: a `mission::ArmBackend`.
pub struct ServoArms {
    cal: Arc<ServoCalibration>,
    shared: Arc<Mutex<Shared>>,
    measured: [Vec<f64>; 2],
    loads: [Vec<i16>; 2],
    grippers: [u16; 2],
    gripper_loads: [i16; 2],
    gripper_close: [bool; 2],
    /// Each joint's speed as its servo measured it (rad/s, magnitude).
    speeds: [Vec<f64>; 2],
    /// When the last refresh read them.
    read_at: Instant,
    /// How far each joint may run on from its last hold (rad).
    stop_tolerance: [Vec<f64>; 2],
    /// The goal speed every joint is capped at (rad/s), once set.
    top_speed: Option<f64>,
    stop_watchdog: Arc<std::sync::atomic::AtomicBool>,
}

fn port_err(port: &str, e: impl std::fmt::Display) -> ServoError {
    ServoError::Port {
        port: port.to_string(),
        problem: e.to_string(),
    }
}

/// One servo of a [`check`]: where it sits in the calibration, and what it
/// said (or why it did not).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ServoCheck {
    /// Servo ID.
    pub id: u8,
    /// Arm (0 left, 1 right).
    pub arm: usize,
    /// Joint index, or `None` for the gripper.
    pub joint: Option<usize>,
    /// The reading.
    pub reading: Option<ServoReading>,
    /// The joint angle of its position (rad), for a joint.
    pub angle_rad: Option<f64>,
    /// Why it failed.
    pub error: Option<String>,
}

/// Ping and read every servo of `cal` on `path` without switching torque
/// on or moving anything: a go/no-go list. Fails only when the port cannot
/// be opened.
pub fn check(path: &str, cal: &ServoCalibration) -> Result<Vec<ServoCheck>, ServoError> {
    let port = serialport::new(path, cal.baud)
        .timeout(Duration::from_millis(cal.timeout_ms))
        .open()
        .map_err(|e| port_err(path, e))?;
    let mut sh = Shared::new(Box::new(port), cal.series);
    let mut out = Vec::new();
    for (a, arm) in cal.arms.iter().enumerate() {
        let joints = arm.joints.iter().enumerate().map(|(j, s)| (s.id, Some(j)));
        for (id, joint) in joints.chain([(arm.gripper.id, None)]) {
            let r = sh
                .ask(id, Instruction::Ping, &[], 0)
                .and_then(|_| read_one(&mut sh, id));
            let angle = match (&r, joint) {
                (Ok(r), Some(j)) => Some(arm.joints[j].angle(r.position)),
                _ => None,
            };
            out.push(ServoCheck {
                id,
                arm: a,
                joint,
                angle_rad: angle,
                error: r.as_ref().err().map(|e| e.to_string()),
                reading: r.ok(),
            });
        }
    }
    Ok(out)
}

impl ServoArms {
    /// Open the serial port `path` at the calibration's baud rate (8N1),
    /// then [`ServoArms::on_port`].
    pub fn open(path: &str, cal: ServoCalibration) -> Result<ServoArms, ServoError> {
        let port = serialport::new(path, cal.baud)
            .timeout(Duration::from_millis(cal.timeout_ms))
            .open()
            .map_err(|e| port_err(path, e))?;
        Self::on_port(Box::new(port), path, cal)
    }

    /// Ping every servo (all must answer), switch torque on, read every
    /// position, start the watchdog.
    pub fn on_port(
        port: Box<dyn Port>,
        name: &str,
        cal: ServoCalibration,
    ) -> Result<ServoArms, ServoError> {
        let mut sh = Shared::new(port, cal.series);
        let ids: Vec<u8> = cal
            .arms
            .iter()
            .flat_map(|a| a.joints.iter().map(|j| j.id).chain([a.gripper.id]))
            .collect();
        let mut missing = Vec::new();
        for &id in &ids {
            match sh.ask(id, Instruction::Ping, &[], 0) {
                Ok(_) => {}
                Err(StatusError::Io(e)) => return Err(port_err(name, e)),
                Err(_) => missing.push(id),
            }
        }
        if !missing.is_empty() {
            return Err(ServoError::Missing {
                port: name.to_string(),
                ids: missing,
            });
        }
        let mut arms = ServoArms {
            measured: [
                vec![0.0; cal.arms[0].joints.len()],
                vec![0.0; cal.arms[1].joints.len()],
            ],
            loads: [
                vec![0; cal.arms[0].joints.len()],
                vec![0; cal.arms[1].joints.len()],
            ],
            grippers: [0, 0],
            gripper_loads: [0, 0],
            gripper_close: [false, false],
            speeds: [
                vec![0.0; cal.arms[0].joints.len()],
                vec![0.0; cal.arms[1].joints.len()],
            ],
            read_at: Instant::now(),
            stop_tolerance: [Vec::new(), Vec::new()],
            top_speed: None,
            cal: Arc::new(cal),
            shared: Arc::new(Mutex::new(sh)),
            stop_watchdog: Arc::new(std::sync::atomic::AtomicBool::new(false)),
        };
        for &id in &ids {
            let r = lock(&arms.shared).ask(id, Instruction::Write, &[addr::TORQUE_ENABLE, 1], 0);
            r.map_err(|e| port_err(name, e))?;
        }
        let faults = arms.refresh();
        if let Some(f) = faults.first() {
            return Err(port_err(name, &f.what));
        }
        arms.start_watchdog();
        Ok(arms)
    }

    fn start_watchdog(&self) {
        let (shared, cal, stop) = (
            Arc::downgrade(&self.shared),
            Arc::clone(&self.cal),
            Arc::clone(&self.stop_watchdog),
        );
        let limit = Duration::from_secs_f64(cal.watchdog_s);
        std::thread::spawn(move || {
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                std::thread::sleep(limit / 4);
                let Some(shared) = shared.upgrade() else {
                    break;
                };
                let mut sh = lock(&shared);
                for a in 0..2 {
                    let idle = sh.last_command[a].elapsed();
                    if !sh.frozen[a] && idle > limit {
                        let why = format!(
                            "watchdog: no command for {:.0} ms (limit {:.0} ms)",
                            idle.as_secs_f64() * 1e3,
                            limit.as_secs_f64() * 1e3
                        );
                        sh.freeze(a, &cal.arms[a], why);
                    }
                }
            }
        });
    }

    /// Read present position, load, voltage and temperature of every servo;
    /// a servo that fails freezes its arm. Returns the faults of this call.
    pub fn refresh(&mut self) -> Vec<ServoFault> {
        let mut new = Vec::new();
        let cal = Arc::clone(&self.cal);
        let mut sh = lock(&self.shared);
        self.read_at = Instant::now();
        for (a, arm) in cal.arms.iter().enumerate() {
            let mut ticks = Vec::with_capacity(arm.joints.len());
            let mut failed = None;
            for s in arm.joints.iter().map(|j| j.id).chain([arm.gripper.id]) {
                match read_one(&mut sh, s) {
                    Ok(r) => ticks.push(r),
                    Err(e) => {
                        failed = Some(e.to_string());
                        break;
                    }
                }
            }
            if let Some(why) = failed {
                // Freeze where the servos read so far are now, the rest
                // where they were last read.
                for (k, r) in ticks.iter().take(arm.joints.len()).enumerate() {
                    if let Some(t) = sh.measured_ticks[a].get_mut(k) {
                        *t = r.position;
                    }
                }
                let before = sh.faults.len();
                sh.freeze(a, arm, why);
                new.extend(sh.faults[before..].iter().cloned());
                continue;
            }
            let (joints, gripper) = ticks.split_at(arm.joints.len());
            sh.measured_ticks[a] = joints.iter().map(|r| r.position).collect();
            for (k, (s, r)) in arm.joints.iter().zip(joints).enumerate() {
                self.measured[a][k] = s.angle(r.position);
                self.loads[a][k] = r.load;
                self.speeds[a][k] = r.speed as f64 / s.ticks_per_rad;
            }
            self.grippers[a] = gripper[0].position;
            self.gripper_loads[a] = gripper[0].load;
        }
        new
    }

    /// Torque on or off for every servo of `arm`.
    pub fn torque(&mut self, arm: usize, on: bool) -> Result<(), String> {
        let ids: Vec<u8> = {
            let a = &self.cal.arms[arm];
            a.joints
                .iter()
                .map(|j| j.id)
                .chain([a.gripper.id])
                .collect()
        };
        let mut sh = lock(&self.shared);
        for id in ids {
            sh.ask(id, Instruction::Write, &[addr::TORQUE_ENABLE, on as u8], 0)
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    }

    /// Cap every joint's own speed at `rad_s` (the servos' goal speed, in
    /// ticks per second as the STS series counts it), so that a servo
    /// behind its goal never moves faster than the arm controller allows.
    pub fn limit_speed(&mut self, rad_s: f64) {
        let speeds = [0, 1].map(|a| {
            self.cal.arms[a]
                .joints
                .iter()
                .map(|j| {
                    (rad_s * j.ticks_per_rad)
                        .round()
                        .clamp(1.0, u16::MAX as f64) as u16
                })
                .collect()
        });
        lock(&self.shared).speeds = speeds;
        self.top_speed = Some(rad_s);
    }

    /// Every fault so far.
    pub fn faults(&self) -> Vec<ServoFault> {
        lock(&self.shared).faults.clone()
    }

    /// Whether `arm` is frozen by a fault or the watchdog.
    pub fn frozen(&self, arm: usize) -> bool {
        lock(&self.shared).frozen[arm]
    }

    /// Present loads of `arm`'s joints (signed, the servo's scale).
    pub fn loads(&self, arm: usize) -> &[i16] {
        &self.loads[arm]
    }
}

fn read_one(sh: &mut Shared, id: u8) -> Result<ServoReading, StatusError> {
    let b = sh.ask(id, Instruction::Read, &[addr::PRESENT_POSITION, 8], 8)?;
    let w = |i: usize| sh.series.read_word([b[i], b[i + 1]]);
    let raw = w(4);
    let mag = (raw & 0x3FF) as i16;
    Ok(ServoReading {
        id,
        position: w(0),
        speed: w(2) & 0x7FFF,
        load: if raw & 0x400 != 0 { -mag } else { mag },
        voltage_dv: b[6],
        temperature_c: b[7],
    })
}

impl Drop for ServoArms {
    fn drop(&mut self) {
        self.stop_watchdog
            .store(true, std::sync::atomic::Ordering::Relaxed);
        // Close the port now, not when the watchdog next wakes.
        lock(&self.shared).port = Box::new(std::io::Cursor::new(Vec::new()));
    }
}

impl crate::mission::ArmBackend for ServoArms {
    fn command_joints(&mut self, arm: usize, q: &[f64]) {
        let cal = Arc::clone(&self.cal);
        let a = &cal.arms[arm];
        let ticks: Vec<u16> = a.joints.iter().zip(q).map(|(s, q)| s.tick(*q)).collect();
        let mut sh = lock(&self.shared);
        if sh.frozen[arm] {
            return;
        }
        sh.last_command[arm] = Instant::now();
        if let Err(e) = sh.goals(arm, a, &ticks) {
            sh.freeze(arm, a, format!("goal positions not sent: {e}"));
        }
    }

    fn joints(&self, arm: usize) -> &[f64] {
        &self.measured[arm]
    }

    fn joint_speeds(&self, arm: usize) -> Option<&[f64]> {
        Some(&self.speeds[arm])
    }

    fn command_gripper(&mut self, arm: usize, close: bool) {
        let g = self.cal.arms[arm].gripper.clone();
        self.gripper_close[arm] = close;
        let t = if close { g.closed_tick } else { g.open_tick };
        let mut sh = lock(&self.shared);
        if sh.frozen[arm] {
            return;
        }
        let w = sh.series.word(t);
        if let Err(e) = sh.ask(
            g.id,
            Instruction::Write,
            &[addr::GOAL_POSITION, w[0], w[1]],
            0,
        ) {
            let a = self.cal.arms[arm].clone();
            sh.freeze(arm, &a, format!("gripper goal not sent: {e}"));
        }
    }

    fn gripper_closed(&self, arm: usize) -> bool {
        let g = &self.cal.arms[arm].gripper;
        self.gripper_close[arm]
            && (self.grippers[arm].abs_diff(g.closed_tick) <= g.closed_within_ticks
                || self.gripper_loads[arm].unsigned_abs() >= g.hold_load)
    }

    fn holding_object(&self) -> bool {
        (0..2).all(|a| {
            self.gripper_close[a]
                && self.gripper_loads[a].unsigned_abs() >= self.cal.arms[a].gripper.hold_load
        })
    }

    fn freeze_joints(&mut self, arm: usize, q: &[f64]) {
        // The reading is `age` old (since the read, and the read's own
        // lag): the joint may be up to `brake x age` faster than it read by
        // now (the servo's acceleration taken as its braking; at most the
        // goal speed it is capped at). At that speed it runs on for the
        // reading's age, then brakes; a held servo sits within its dead band.
        let age = self.read_at.elapsed().as_secs_f64() + self.cal.read_lag_ms / 1e3;
        let (brake, band) = (self.cal.brake_rad_s2, self.cal.deadband_ticks as f64);
        let top = self.top_speed.unwrap_or(f64::INFINITY);
        self.stop_tolerance[arm] = self.cal.arms[arm]
            .joints
            .iter()
            .zip(&self.speeds[arm])
            .map(|(s, v)| {
                let v = (v + brake * age).min(top.max(*v));
                v * age + v * v / (2.0 * brake) + band / s.ticks_per_rad
            })
            .collect();
        self.command_joints(arm, q);
    }

    fn stop_tolerance(&self, arm: usize) -> Option<&[f64]> {
        Some(&self.stop_tolerance[arm])
    }
}
