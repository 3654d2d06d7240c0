//! The link's commands: COMMAND_LONG sent until acknowledged, arming, the
//! set-point mode, take-off and landing in PX4's and ArduPilot's ways, the
//! mocap pose streamed in, and the set-point message. Owns: those
//! exchanges. Does not own the threads or the backend (`mavlink`).

use std::sync::Arc;
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavCmd, MavFrame, MavMessage, MavModeFlag, MavResult, PositionTargetTypemask,
    COMMAND_LONG_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA, VISION_POSITION_ESTIMATE_DATA,
};
use mavlink::{MavConnection, MavHeader};
use nalgebra::{Isometry3, Vector3};

use super::frames::{enu_flu_from_ned_frd, swap};
use super::{
    link_of, lock, Autopilot, Link, LinkWatch, MavlinkError, MavlinkLink, MavlinkOptions, Setpoint,
};

impl MavlinkLink {
    fn header(&self) -> MavHeader {
        header(&self.opts)
    }

    /// The link now.
    pub fn link(&self) -> Link {
        link_of(&lock(&self.seen), self.opts.link_timeout_s)
    }

    /// The autopilot the heartbeat names.
    pub fn autopilot(&self) -> Autopilot {
        match lock(&self.seen).autopilot {
            Some(MavAutopilot::MAV_AUTOPILOT_PX4) => Autopilot::Px4,
            Some(MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA) => Autopilot::ArduPilot,
            _ => Autopilot::Other,
        }
    }

    /// Armed, as the heartbeat says.
    pub fn armed(&self) -> bool {
        lock(&self.seen).armed
    }

    /// The heartbeat's custom mode.
    pub fn custom_mode(&self) -> u32 {
        lock(&self.seen).custom_mode
    }

    /// LOCAL_POSITION_NED and ATTITUDE_QUATERNION messages received.
    pub fn streams(&self) -> (u64, u64) {
        let s = lock(&self.seen);
        (s.positions, s.attitudes)
    }

    /// Send COMMAND_LONG `cmd` until it is acknowledged.
    pub fn command(&self, cmd: MavCmd, params: [f32; 7]) -> Result<(), MavlinkError> {
        let target = lock(&self.seen).vehicle.unwrap_or((1, 1));
        let name = format!("{cmd:?}");
        for k in 0..self.opts.retries.max(1) {
            let before = lock(&self.seen).acks.len();
            let msg = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                param1: params[0],
                param2: params[1],
                param3: params[2],
                param4: params[3],
                param5: params[4],
                param6: params[5],
                param7: params[6],
                command: cmd,
                target_system: target.0,
                target_component: target.1,
                confirmation: k as u8,
            });
            let _ = self.conn.send(&self.header(), &msg);
            let t0 = Instant::now();
            while t0.elapsed().as_secs_f64() < self.opts.ack_timeout_s {
                let ack = lock(&self.seen).acks[before..]
                    .iter()
                    .find(|a| a.0 == cmd)
                    .copied();
                match ack {
                    Some((_, MavResult::MAV_RESULT_ACCEPTED)) => return Ok(()),
                    Some((_, MavResult::MAV_RESULT_IN_PROGRESS)) => {}
                    Some((_, r)) => {
                        return Err(MavlinkError::Refused {
                            command: name,
                            result: format!("{r:?}"),
                        })
                    }
                    None => {}
                }
                std::thread::sleep(Duration::from_millis(5));
            }
        }
        Err(MavlinkError::NoAck {
            command: name,
            tries: self.opts.retries.max(1),
        })
    }

    /// Arm (or disarm).
    pub fn arm(&self, on: bool) -> Result<(), MavlinkError> {
        self.command(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [on as u8 as f32, 0., 0., 0., 0., 0., 0.],
        )
    }

    /// The mode that takes set points: PX4 offboard (custom main mode 6),
    /// ArduPilot copter GUIDED (custom mode 4).
    pub fn enter_setpoint_mode(&self) -> Result<(), MavlinkError> {
        let custom = match self.autopilot() {
            Autopilot::ArduPilot => 4.0,
            _ => 6.0,
        };
        let flag = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32;
        self.command(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [flag, custom, 0., 0., 0., 0., 0.],
        )
    }

    /// Mode, arm and climb to `height` (m above the local origin): PX4 by an
    /// offboard set point above where it stands (streamed first, as PX4
    /// requires), ArduPilot by NAV_TAKEOFF.
    pub fn take_off(&self, height: f64) -> Result<(), MavlinkError> {
        let here = lock(&self.seen)
            .position_ned
            .map_or(Vector3::zeros(), |p| p.0);
        let yaw = self.telemetry_yaw_ned();
        let climb = Setpoint {
            position: Vector3::new(here.x, here.y, -height),
            velocity: None,
            yaw,
        };
        match self.autopilot() {
            Autopilot::ArduPilot => {
                self.enter_setpoint_mode()?;
                self.arm(true)?;
                self.command(
                    MavCmd::MAV_CMD_NAV_TAKEOFF,
                    [0., 0., 0., 0., 0., 0., height as f32],
                )?;
                *lock(&self.setpoint) = Some(climb);
            }
            _ => {
                *lock(&self.setpoint) = Some(climb);
                std::thread::sleep(Duration::from_secs_f64(
                    3.0 / self.opts.setpoint_hz.max(10.0),
                ));
                self.enter_setpoint_mode()?;
                self.arm(true)?;
            }
        }
        Ok(())
    }

    /// Land where it is (NAV_LAND); the set points stop.
    pub fn land(&self) -> Result<(), MavlinkError> {
        *lock(&self.setpoint) = None;
        self.command(MavCmd::MAV_CMD_NAV_LAND, [0.0; 7])
    }

    pub(super) fn telemetry_yaw_ned(&self) -> f64 {
        lock(&self.seen)
            .attitude_ned
            .map_or(0.0, |a| a.0.euler_angles().2)
    }

    /// Stream a motion-capture pose (`world_from_body`, ENU/FLU) to the
    /// autopilot's estimator as VISION_POSITION_ESTIMATE (NED/FRD).
    pub fn send_vision_pose(&self, world_from_body: &Isometry3<f64>, usec: u64) {
        let p = swap(world_from_body.translation.vector);
        // R_ned_frd = C R_enu_flu D (C and D are their own inverses).
        let (roll, pitch, yaw) = enu_flu_from_ned_frd(&world_from_body.rotation).euler_angles();
        let msg = MavMessage::VISION_POSITION_ESTIMATE(VISION_POSITION_ESTIMATE_DATA {
            usec,
            x: p.x as f32,
            y: p.y as f32,
            z: p.z as f32,
            roll: roll as f32,
            pitch: pitch as f32,
            yaw: yaw as f32,
        });
        let _ = self.conn.send(&self.header(), &msg);
    }

    /// A stop channel that fires when the vehicle falls silent.
    pub fn link_watch(&self) -> LinkWatch {
        LinkWatch {
            seen: Arc::clone(&self.seen),
            fence: self.opts.fence,
            timeout_s: self.opts.link_timeout_s,
            fired: false,
        }
    }
}

pub(super) fn header(o: &MavlinkOptions) -> MavHeader {
    MavHeader {
        system_id: o.system_id as u32,
        component_id: o.component_id,
        sequence: 0,
    }
}

pub(super) fn setpoint_message(p: &Setpoint, target: (u8, u8), ms: u32) -> MavMessage {
    use PositionTargetTypemask as M;
    let mut mask = M::POSITION_TARGET_TYPEMASK_AX_IGNORE
        | M::POSITION_TARGET_TYPEMASK_AY_IGNORE
        | M::POSITION_TARGET_TYPEMASK_AZ_IGNORE
        | M::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE;
    let v = match p.velocity {
        Some(v) => v,
        None => {
            mask |= M::POSITION_TARGET_TYPEMASK_VX_IGNORE
                | M::POSITION_TARGET_TYPEMASK_VY_IGNORE
                | M::POSITION_TARGET_TYPEMASK_VZ_IGNORE;
            Vector3::zeros()
        }
    };
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms: ms,
        x: p.position.x as f32,
        y: p.position.y as f32,
        z: p.position.z as f32,
        vx: v.x as f32,
        vy: v.y as f32,
        vz: v.z as f32,
        afx: 0.0,
        afy: 0.0,
        afz: 0.0,
        yaw: p.yaw as f32,
        yaw_rate: 0.0,
        type_mask: mask,
        target_system: target.0,
        target_component: target.1,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
    })
}
