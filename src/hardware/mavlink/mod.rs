//! The autopilot over MAVLink 2 (issue 24, item 1): a `mission::UavBackend`
//! for PX4 (offboard) and ArduPilot (GUIDED) on rust-mavlink's
//! `ardupilotmega` dialect (which includes `common`), over UDP, TCP or
//! serial (`udpout:HOST:PORT`, `udpin:HOST:PORT`, `tcpout:HOST:PORT`,
//! `serial:PATH:BAUD`).
//!
//! Two threads: one receives (HEARTBEAT, LOCAL_POSITION_NED,
//! ATTITUDE_QUATERNION, EXTENDED_SYS_STATE, COMMAND_ACK) into a shared
//! state; one sends our HEARTBEAT at 1 Hz and the current set point
//! (SET_POSITION_TARGET_LOCAL_NED) at `setpoint_hz` (>= 10 Hz; PX4 leaves
//! offboard below 2 Hz). Commands (COMMAND_LONG) are sent and re-sent until
//! their COMMAND_ACK, `retries` times `ack_timeout_s`.
//!
//! Frames: MAVLink's local frame is NED (x north, y east, z down) and its
//! body frame FRD (forward, right, down); ours are ENU and FLU. A position
//! or velocity maps as `(x, y, z)_enu = (y, x, -z)_ned`; a heading as
//! `yaw_enu = pi/2 - yaw_ned`; an attitude as `R_enu_flu = C R_ned_frd D`
//! with `C` the NED-to-ENU swap above and `D = diag(1, -1, -1)` (FRD to
//! FLU, a half turn about x). The world's origin is the vehicle's local
//! origin.
//!
//! Owns: the link, its heartbeats and link-loss timeout ([`MavlinkUav::link`],
//! [`LinkWatch`], a `mission::StopSource` that stops the mission when the
//! vehicle falls silent), arming, modes, take-off and landing with their
//! acknowledgements, set points, frame conversions, and the mocap pose
//! streamed in (VISION_POSITION_ESTIMATE). Does not own the mission.

mod commands;
pub mod frames;
mod watch;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavCmd, MavLandedState, MavMessage, MavModeFlag, MavResult, MavState, MavType,
    COMMAND_ACK_DATA, HEARTBEAT_DATA, RC_CHANNELS_DATA,
};
use mavlink::{MavConnection, MavlinkVersion};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::mission::{UavBackend, UavCommand, UavTelemetry};
use commands::{header, setpoint_message};
use frames::swap;
pub use frames::{enu_flu_from_ned_frd, yaw_ned_of_enu};
pub use watch::{check, LinkWatch};

/// Settings of the link.
#[derive(Debug, Clone, PartialEq)]
pub struct MavlinkOptions {
    /// The vehicle is lost after this long without a heartbeat (s).
    pub link_timeout_s: f64,
    /// Set points per second.
    pub setpoint_hz: f64,
    /// Wait this long for a COMMAND_ACK before re-sending (s).
    pub ack_timeout_s: f64,
    /// Sends of a command before it fails.
    pub retries: u32,
    /// Our system ID.
    pub system_id: u8,
    /// Our component ID (191: an onboard computer).
    pub component_id: u8,
    /// The geofence and set-point speed, if any.
    pub fence: Option<Fence>,
    /// An RC channel (1-18) whose switch is the E-stop, and the pulse
    /// width (us) above which it is on.
    pub estop_rc: Option<(u8, u16)>,
}

/// What the backend enforces on the vehicle: every set point is kept
/// inside the box (world frame, ENU) and moves toward the commanded one at
/// most `max_speed` (m/s; the feed-forward velocity is capped too); the
/// link watch stops the mission when the vehicle is found outside the box
/// by more than `breach_margin` (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fence {
    /// Lowest corner (m).
    pub min: Point3<f64>,
    /// Highest corner (m).
    pub max: Point3<f64>,
    /// Largest set-point speed (m/s).
    pub max_speed: f64,
    /// Allowed excursion outside the box (m).
    pub breach_margin: f64,
}

impl Fence {
    /// `p` (ENU) moved into the box.
    pub fn clamp(&self, p: Point3<f64>) -> Point3<f64> {
        Point3::from(p.coords.sup(&self.min.coords).inf(&self.max.coords))
    }

    /// How far `p` (ENU) is outside the box (0 inside).
    pub fn outside_by(&self, p: Point3<f64>) -> f64 {
        (p - self.clamp(p)).norm()
    }
}

impl Default for MavlinkOptions {
    fn default() -> Self {
        MavlinkOptions {
            link_timeout_s: 1.5,
            setpoint_hz: 20.0,
            ack_timeout_s: 0.5,
            retries: 3,
            system_id: 1,
            component_id: 191,
            fence: None,
            estop_rc: None,
        }
    }
}

/// Which autopilot the vehicle's heartbeat names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Autopilot {
    /// PX4: offboard mode.
    Px4,
    /// ArduPilot: GUIDED mode.
    ArduPilot,
    /// Another: treated as PX4.
    Other,
}

/// Why the link or a command failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MavlinkError {
    /// The address could not be opened.
    #[error("autopilot link {url}: {problem}")]
    Connect {
        /// The address.
        url: String,
        /// Why.
        problem: String,
    },
    /// No heartbeat within the wait.
    #[error("autopilot link {url}: no heartbeat within {waited_s:.1} s")]
    NoHeartbeat {
        /// The address.
        url: String,
        /// How long it waited (s).
        waited_s: f64,
    },
    /// A command was refused.
    #[error("the vehicle refused {command}: {result}")]
    Refused {
        /// The command.
        command: String,
        /// Its result.
        result: String,
    },
    /// A command was never acknowledged.
    #[error("the vehicle did not acknowledge {command} after {tries} sends")]
    NoAck {
        /// The command.
        command: String,
        /// Sends.
        tries: u32,
    },
}

/// What the receiver thread keeps.
#[derive(Debug, Default)]
struct Seen {
    vehicle: Option<(u8, u8)>,
    autopilot: Option<MavAutopilot>,
    last_heartbeat: Option<Instant>,
    armed: bool,
    custom_mode: u32,
    landed_state: Option<MavLandedState>,
    position_ned: Option<(Vector3<f64>, Vector3<f64>)>,
    attitude_ned: Option<(UnitQuaternion<f64>, Vector3<f64>)>,
    acks: Vec<(MavCmd, MavResult)>,
    positions: u64,
    attitudes: u64,
    /// A command sequence that failed (the take-off), when and why.
    failure: Option<(Instant, String)>,
    /// An emergency stop asked for over the link (a command or the RC
    /// switch), when and why.
    estop: Option<(Instant, String)>,
}

/// The state of the link.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Link {
    /// No heartbeat yet.
    Waiting,
    /// Heartbeats arrive.
    Up,
    /// Silent for this long (s), over the timeout.
    Lost {
        /// Seconds since the last heartbeat.
        silent_s: f64,
    },
}

/// A set point in NED.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Setpoint {
    position: Vector3<f64>,
    velocity: Option<Vector3<f64>>,
    yaw: f64,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

type Conn = mavlink::Connection<MavMessage>;

/// The link to the vehicle: what the threads share, and the commands.
pub struct MavlinkLink {
    conn: Arc<Conn>,
    seen: Arc<Mutex<Seen>>,
    setpoint: Arc<Mutex<Option<Setpoint>>>,
    opts: MavlinkOptions,
}

/// The vehicle over MAVLink: a `mission::UavBackend` (and, through
/// `Deref`, its [`MavlinkLink`]).
pub struct MavlinkUav {
    link: Arc<MavlinkLink>,
    stop: Arc<AtomicBool>,
    last: Option<UavCommand>,
    started: Option<std::thread::JoinHandle<Result<(), MavlinkError>>>,
}

impl std::ops::Deref for MavlinkUav {
    type Target = MavlinkLink;
    fn deref(&self) -> &MavlinkLink {
        &self.link
    }
}

impl MavlinkUav {
    /// Open `url`, start the threads and wait up to `wait_s` for the
    /// vehicle's heartbeat.
    pub fn connect(
        url: &str,
        opts: MavlinkOptions,
        wait_s: f64,
    ) -> Result<MavlinkUav, MavlinkError> {
        let mut conn = mavlink::connect::<MavMessage>(url).map_err(|e| MavlinkError::Connect {
            url: url.to_string(),
            problem: e.to_string(),
        })?;
        conn.set_protocol_version(MavlinkVersion::V2);
        let uav = MavlinkUav {
            link: Arc::new(MavlinkLink {
                conn: Arc::new(conn),
                seen: Arc::new(Mutex::new(Seen::default())),
                setpoint: Arc::new(Mutex::new(None)),
                opts,
            }),
            stop: Arc::new(AtomicBool::new(false)),
            last: None,
            started: None,
        };
        uav.spawn_sender();
        uav.spawn_receiver();
        let t0 = Instant::now();
        while lock(&uav.seen).last_heartbeat.is_none() {
            if t0.elapsed().as_secs_f64() > wait_s {
                return Err(MavlinkError::NoHeartbeat {
                    url: url.to_string(),
                    waited_s: wait_s,
                });
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        Ok(uav)
    }

    fn spawn_receiver(&self) {
        let (conn, seen, stop) = (
            Arc::clone(&self.conn),
            Arc::clone(&self.seen),
            Arc::clone(&self.stop),
        );
        let opts = self.opts.clone();
        std::thread::spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                let Ok((h, msg)) = conn.recv() else {
                    std::thread::sleep(Duration::from_millis(2));
                    continue;
                };
                let mut s = lock(&seen);
                match msg {
                    MavMessage::HEARTBEAT(hb) if hb.mavtype != MavType::MAV_TYPE_GCS => {
                        s.vehicle = Some((h.system_id as u8, h.component_id));
                        s.autopilot = Some(hb.autopilot);
                        s.last_heartbeat = Some(Instant::now());
                        s.armed = hb
                            .base_mode
                            .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                        s.custom_mode = hb.custom_mode;
                    }
                    MavMessage::LOCAL_POSITION_NED(p) => {
                        let f = |a: f32, b: f32, c: f32| Vector3::new(a as f64, b as f64, c as f64);
                        s.position_ned = Some((f(p.x, p.y, p.z), f(p.vx, p.vy, p.vz)));
                        s.positions += 1;
                    }
                    MavMessage::ATTITUDE_QUATERNION(a) => {
                        let q = nalgebra::Quaternion::new(
                            a.q1 as f64,
                            a.q2 as f64,
                            a.q3 as f64,
                            a.q4 as f64,
                        );
                        let w = Vector3::new(
                            a.rollspeed as f64,
                            a.pitchspeed as f64,
                            a.yawspeed as f64,
                        );
                        s.attitude_ned = Some((UnitQuaternion::from_quaternion(q), w));
                        s.attitudes += 1;
                    }
                    MavMessage::EXTENDED_SYS_STATE(e) => s.landed_state = Some(e.landed_state),
                    MavMessage::COMMAND_ACK(a) => s.acks.push((a.command, a.result)),
                    MavMessage::COMMAND_LONG(c)
                        if c.target_component == opts.component_id || c.target_component == 0 =>
                    {
                        let stop = match c.command {
                            MavCmd::MAV_CMD_DO_PAUSE_CONTINUE => c.param1 < 0.5,
                            MavCmd::MAV_CMD_DO_FLIGHTTERMINATION => c.param1 >= 0.5,
                            _ => false,
                        };
                        let result = if stop {
                            if s.estop.is_none() {
                                let why = format!(
                                    "{:?} from system {} component {}",
                                    c.command, h.system_id, h.component_id
                                );
                                s.estop = Some((Instant::now(), why));
                            }
                            MavResult::MAV_RESULT_ACCEPTED
                        } else {
                            MavResult::MAV_RESULT_UNSUPPORTED
                        };
                        let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                            command: c.command,
                            result,
                        });
                        let _ = conn.send(&header(&opts), &ack);
                    }
                    MavMessage::RC_CHANNELS(rc) => {
                        if let Some((ch, threshold)) = opts.estop_rc {
                            let pwm = rc_channel(&rc, ch);
                            if pwm.is_some_and(|p| p > threshold && p != u16::MAX)
                                && s.estop.is_none()
                            {
                                let why = format!(
                                    "RC channel {ch} at {} us (switch above {threshold} us)",
                                    pwm.unwrap_or(0)
                                );
                                s.estop = Some((Instant::now(), why));
                            }
                        }
                    }
                    _ => {}
                }
            }
        });
    }

    fn spawn_sender(&self) {
        let (conn, seen, sp, stop) = (
            Arc::clone(&self.conn),
            Arc::clone(&self.seen),
            Arc::clone(&self.setpoint),
            Arc::clone(&self.stop),
        );
        let opts = self.opts.clone();
        let period = Duration::from_secs_f64(1.0 / opts.setpoint_hz.clamp(10.0, 100.0));
        std::thread::spawn(move || {
            let t0 = Instant::now();
            let mut next_hb = Instant::now();
            // The set point sent last (NED), which walks toward the
            // commanded one at the fence's speed.
            let mut carrot: Option<Vector3<f64>> = None;
            while !stop.load(Ordering::Relaxed) {
                let h = header(&opts);
                if Instant::now() >= next_hb {
                    let _ = conn.send(&h, &MavMessage::HEARTBEAT(our_heartbeat()));
                    next_hb += Duration::from_secs(1);
                }
                let target = lock(&seen).vehicle.unwrap_or((1, 1));
                let here = lock(&seen).position_ned.map(|p| p.0);
                match *lock(&sp) {
                    Some(p) => {
                        let p = fenced(
                            p,
                            opts.fence.as_ref(),
                            &mut carrot,
                            here,
                            period.as_secs_f64(),
                        );
                        let msg = setpoint_message(&p, target, t0.elapsed().as_millis() as u32);
                        let _ = conn.send(&h, &msg);
                    }
                    None => carrot = None,
                }
                std::thread::sleep(period);
            }
        });
    }

    /// Run `f` on its own thread (a take-off or landing), its failure
    /// recorded for the link watch; a new one replaces the last.
    fn sequence(
        &mut self,
        f: impl FnOnce(&MavlinkLink) -> Result<(), MavlinkError> + Send + 'static,
        what: &'static str,
    ) {
        let link = Arc::clone(&self.link);
        self.started = Some(std::thread::spawn(move || {
            let r = f(&link);
            if let Err(e) = &r {
                lock(&link.seen).failure = Some((Instant::now(), format!("{what} failed: {e}")));
            }
            r
        }));
    }

    /// Whether the sequence started by the last `TakeOff` or `Land` failed, and why.
    pub fn take_off_result(&mut self) -> Option<Result<(), MavlinkError>> {
        if self.started.as_ref().is_some_and(|h| h.is_finished()) {
            let h = self.started.take()?;
            return Some(h.join().unwrap_or(Ok(())));
        }
        None
    }
}

fn our_heartbeat() -> HEARTBEAT_DATA {
    HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    }
}

/// `p` (NED) as the fence lets it out: inside the box, at most
/// `max_speed * dt` from the last one sent (`carrot`, which starts where
/// the vehicle is), its feed-forward velocity capped.
fn fenced(
    p: Setpoint,
    fence: Option<&Fence>,
    carrot: &mut Option<Vector3<f64>>,
    here: Option<Vector3<f64>>,
    dt: f64,
) -> Setpoint {
    let Some(f) = fence else { return p };
    let want = swap(f.clamp(Point3::from(swap(p.position))).coords);
    let from = carrot.or(here).unwrap_or(want);
    let step = want - from;
    let max = f.max_speed * dt;
    let next = if step.norm() > max {
        from + step * (max / step.norm())
    } else {
        want
    };
    *carrot = Some(next);
    Setpoint {
        position: next,
        velocity: p.velocity.map(|v| {
            if v.norm() > f.max_speed {
                v * (f.max_speed / v.norm())
            } else {
                v
            }
        }),
        yaw: p.yaw,
    }
}

/// Pulse width of RC channel `n` (1-18), `None` for another number.
fn rc_channel(m: &RC_CHANNELS_DATA, n: u8) -> Option<u16> {
    let c = [
        m.chan1_raw,
        m.chan2_raw,
        m.chan3_raw,
        m.chan4_raw,
        m.chan5_raw,
        m.chan6_raw,
        m.chan7_raw,
        m.chan8_raw,
        m.chan9_raw,
        m.chan10_raw,
        m.chan11_raw,
        m.chan12_raw,
        m.chan13_raw,
        m.chan14_raw,
        m.chan15_raw,
        m.chan16_raw,
        m.chan17_raw,
        m.chan18_raw,
    ];
    c.get(usize::from(n).checked_sub(1)?).copied()
}

fn link_of(s: &Seen, timeout_s: f64) -> Link {
    match s.last_heartbeat {
        None => Link::Waiting,
        Some(t) if t.elapsed().as_secs_f64() > timeout_s => Link::Lost {
            silent_s: t.elapsed().as_secs_f64(),
        },
        Some(_) => Link::Up,
    }
}

impl Drop for MavlinkUav {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

impl UavBackend for MavlinkUav {
    fn command_uav(&mut self, cmd: UavCommand) {
        // The mission sends its command every tick: act on changes only.
        if self.last.replace(cmd) == Some(cmd) {
            return;
        }
        match cmd {
            UavCommand::Idle => *lock(&self.setpoint) = None,
            // Take-off and landing take acknowledged commands (re-sent
            // until acknowledged): on their own thread, so that the control
            // tick never waits; a failure reaches the link watch.
            UavCommand::TakeOff { height } => {
                self.sequence(move |l| l.take_off(height), "take-off")
            }
            UavCommand::Land => self.sequence(MavlinkLink::land, "landing"),
            UavCommand::Goto { position, yaw } => {
                *lock(&self.setpoint) = Some(Setpoint {
                    position: swap(position.coords),
                    velocity: None,
                    yaw: yaw_ned_of_enu(yaw),
                })
            }
            UavCommand::Track {
                position,
                velocity,
                yaw,
            } => {
                *lock(&self.setpoint) = Some(Setpoint {
                    position: swap(position.coords),
                    velocity: Some(swap(velocity)),
                    yaw: yaw_ned_of_enu(yaw),
                })
            }
            UavCommand::Hold => {
                let here = lock(&self.seen)
                    .position_ned
                    .map_or(Vector3::zeros(), |p| p.0);
                let yaw = self.telemetry_yaw_ned();
                *lock(&self.setpoint) = Some(Setpoint {
                    position: here,
                    velocity: None,
                    yaw,
                })
            }
        }
    }

    fn uav_telemetry(&self) -> UavTelemetry {
        let s = lock(&self.seen);
        let (p, v) = s
            .position_ned
            .unwrap_or((Vector3::zeros(), Vector3::zeros()));
        let (q, w) = s
            .attitude_ned
            .unwrap_or((UnitQuaternion::identity(), Vector3::zeros()));
        let r = enu_flu_from_ned_frd(&q);
        // Body rates are FRD: into FLU, then the world.
        let w_world = r * Vector3::new(w.x, -w.y, -w.z);
        let on_ground = s.landed_state == Some(MavLandedState::MAV_LANDED_STATE_ON_GROUND);
        UavTelemetry {
            world_from_body: Isometry3::from_parts(Translation3::from(swap(p)), r),
            velocity: swap(v),
            angular_velocity: w_world,
            landed: !s.armed && (on_ground || s.landed_state.is_none()),
        }
    }
}
