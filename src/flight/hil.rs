//! Hardware in the loop: a real autopilot flies the UAV (any
//! `mission::UavBackend`; on hardware `hardware::mavlink::MavlinkUav`),
//! and optionally the real servo bus moves the arms
//! (`hardware::servo::ServoArms`), while the simulated world supplies the
//! object and the camera (and the arms when no bus is given), placed where
//! the vehicle and the servos report themselves every tick (issue 24: `fly
//! --backend mavlink [--arms SERIAL]`). With real arms the object is still
//! the world's, so the grippers' closing and whether they hold it are the
//! world's jaw rule at the measured joints; a servo fault stops the mission
//! (through [`HilWorld::fault_watch`]).
//!
//! With a live camera too (`fly --camera`; `flight::live::LiveVision`) the
//! object is the real one in front of it: the vision is the camera's
//! frames through the perception chain, handed the vehicle's own pose
//! estimate, and whether the grippers closed and hold is the servos' word
//! (their position and load), so a camera flies only with the servo bus
//! ([`FlightError::CameraNeedsArms`]); the world is then only the clock.
//!
//! Owns: [`HilWorld`], the backend that joins the two, and
//! [`Flight::fly_hil`]. Does not own the link (`hardware`) or the world
//! (`sim`).

use std::sync::{Arc, Mutex};
use std::time::Instant;

use crate::flight::live::{LiveStats, LiveVision};
use crate::hardware::servo::ServoArms;
use crate::mission::{
    ArmBackend, Clock, Live, MissionReport, Observation, StopRequest, StopSource, UavBackend,
    UavCommand, UavTelemetry, VisionSource,
};
use crate::sim::world::SimWorld;

use super::{Flight, FlightError};

/// A real UAV and the simulated rest of the world.
pub struct HilWorld<'a, U> {
    /// The vehicle.
    pub uav: U,
    /// Object, camera and arms.
    pub world: SimWorld<'a>,
    /// The real arms, if any.
    pub servos: Option<ServoArms>,
    /// The live camera, if any (then `servos` too).
    pub camera: Option<LiveVision>,
    faults: Arc<Mutex<Vec<(Instant, String)>>>,
}

/// Fires once when the servo bus has faulted (a missed or corrupt reply,
/// a servo's error bits, the watchdog): the arm is frozen already.
pub struct FaultWatch {
    faults: Arc<Mutex<Vec<(Instant, String)>>>,
    fired: bool,
}

impl StopSource for FaultWatch {
    fn poll_stop(&mut self) -> Option<StopRequest> {
        if self.fired {
            return None;
        }
        let f = self.faults.lock().unwrap_or_else(|p| p.into_inner());
        let (at, what) = f.first()?.clone();
        self.fired = true;
        Some(StopRequest {
            received: at,
            channel: "servo".into(),
            detail: what,
        })
    }
}

impl<'a, U: UavBackend> HilWorld<'a, U> {
    /// Join `uav` and `world` (the world's UAV follows the vehicle from now).
    pub fn new(uav: U, mut world: SimWorld<'a>) -> HilWorld<'a, U> {
        world.use_external_uav();
        world.follow_uav(&uav.uav_telemetry());
        HilWorld {
            uav,
            world,
            servos: None,
            camera: None,
            faults: Arc::new(Mutex::new(Vec::new())),
        }
    }

    /// Move the arms with `servos` (the world's arms follow them).
    pub fn with_servos(mut self, servos: ServoArms) -> HilWorld<'a, U> {
        self.world.use_external_arms();
        for arm in 0..2 {
            self.world.follow_arms(arm, servos.joints(arm));
        }
        self.servos = Some(servos);
        self
    }

    /// See through `camera` (frames perceived newest first: a backlog is
    /// dropped), not the world's camera.
    pub fn with_camera(mut self, camera: LiveVision) -> HilWorld<'a, U> {
        self.camera = Some(camera.newest_only(true));
        self
    }

    /// The servos, when the object is the live camera's (real).
    fn real_grasp(&self) -> Option<&ServoArms> {
        self.servos.as_ref().filter(|_| self.camera.is_some())
    }

    /// A stop channel that fires on the servo bus's first fault.
    pub fn fault_watch(&self) -> FaultWatch {
        FaultWatch {
            faults: Arc::clone(&self.faults),
            fired: false,
        }
    }
}

impl<U: UavBackend> UavBackend for HilWorld<'_, U> {
    fn command_uav(&mut self, cmd: UavCommand) {
        self.uav.command_uav(cmd);
    }
    fn uav_telemetry(&self) -> UavTelemetry {
        self.uav.uav_telemetry()
    }
}

impl<U: UavBackend> ArmBackend for HilWorld<'_, U> {
    fn command_joints(&mut self, arm: usize, q: &[f64]) {
        // With servos, the world's joints follow the measured ones instead.
        match self.servos.as_mut() {
            Some(s) => s.command_joints(arm, q),
            None => self.world.command_joints(arm, q),
        }
    }
    fn joints(&self, arm: usize) -> &[f64] {
        match &self.servos {
            Some(s) => s.joints(arm),
            None => self.world.joints(arm),
        }
    }
    fn joint_speeds(&self, arm: usize) -> Option<&[f64]> {
        self.servos.as_ref().and_then(|s| s.joint_speeds(arm))
    }
    fn command_gripper(&mut self, arm: usize, close: bool) {
        if let Some(s) = self.servos.as_mut() {
            s.command_gripper(arm, close);
        }
        self.world.command_gripper(arm, close);
    }
    fn gripper_closed(&self, arm: usize) -> bool {
        match self.real_grasp() {
            Some(s) => s.gripper_closed(arm),
            None => self.world.gripper_closed(arm),
        }
    }
    fn holding_object(&self) -> bool {
        match self.real_grasp() {
            Some(s) => s.holding_object(),
            None => self.world.holding_object(),
        }
    }
    fn slip_reason(&self) -> Option<String> {
        match self.real_grasp() {
            Some(s) => s.slip_reason(),
            None => self.world.slip_reason(),
        }
    }
    fn freeze_joints(&mut self, arm: usize, q: &[f64]) {
        match self.servos.as_mut() {
            Some(s) => s.freeze_joints(arm, q),
            None => self.world.freeze_joints(arm, q),
        }
    }
    fn stop_tolerance(&self, arm: usize) -> Option<&[f64]> {
        self.servos.as_ref().and_then(|s| s.stop_tolerance(arm))
    }
}

impl<U: UavBackend> VisionSource for HilWorld<'_, U> {
    fn poll_observation(&mut self) -> Option<Observation> {
        match self.camera.as_mut() {
            Some(c) => c.poll_at(
                self.world.now(),
                Some(self.uav.uav_telemetry().world_from_body),
            ),
            None => self.world.poll_observation(),
        }
    }
    fn body_from_camera(&self) -> nalgebra::Isometry3<f64> {
        match &self.camera {
            Some(c) => c.body_from_camera(),
            None => self.world.body_from_camera(),
        }
    }
}

impl<U: UavBackend> Clock for HilWorld<'_, U> {
    fn now(&self) -> f64 {
        self.world.now()
    }
    fn advance(&mut self, dt: f64) {
        self.world.follow_uav(&self.uav.uav_telemetry());
        if let Some(s) = self.servos.as_mut() {
            s.refresh();
            // Every fault of the bus, the watchdog thread's included (those
            // freeze an arm outside any refresh).
            let all = s.faults();
            let mut f = self.faults.lock().unwrap_or_else(|p| p.into_inner());
            let known = f.len();
            f.extend(
                all.iter()
                    .skip(known)
                    .map(|x| (Instant::now(), format!("arm {}: {}", x.arm, x.what))),
            );
            for arm in 0..2 {
                self.world.follow_arms(arm, s.joints(arm));
            }
        }
        self.world.advance(dt);
    }
}

/// What a flight in the loop gives back.
pub struct HilRun<U> {
    /// The mission's report.
    pub report: MissionReport,
    /// The vehicle.
    pub uav: U,
    /// The live camera's figures, if one was used.
    pub camera: Option<LiveStats>,
}

impl<'a> Flight<'a> {
    /// Fly once with `seed`, the UAV flown by `uav`, the arms by `servos`
    /// and the vision from `camera` where given (paced and stopped as
    /// `live` says; real time is `pace: Some(1.0)`).
    pub fn fly_hil<U: UavBackend>(
        &self,
        seed: u64,
        uav: U,
        servos: Option<ServoArms>,
        camera: Option<LiveVision>,
        live: Live<'_>,
    ) -> Result<HilRun<U>, FlightError> {
        if camera.is_some() && servos.is_none() {
            return Err(FlightError::CameraNeedsArms);
        }
        let mut hil = HilWorld::new(uav, self.world(seed)?);
        if let Some(s) = servos {
            hil = hil.with_servos(s);
        }
        if let Some(c) = camera {
            hil = hil.with_camera(c);
        }
        let mut watch = hil.fault_watch();
        let Live {
            pace,
            stops: outer,
            on_transition: mut told,
        } = live;
        let outer: &mut dyn StopSource = &mut *outer;
        let mut stops = crate::mission::AnyStop(vec![outer, &mut watch]);
        let live = Live {
            pace,
            stops: &mut stops,
            on_transition: told
                .as_mut()
                .map(|f| &mut **f as &mut dyn FnMut(&crate::mission::Transition)),
        };
        let mut m = self.mission();
        let report = crate::mission::run_live(&mut m, &mut hil, live, |_, _| {});
        Ok(HilRun {
            report,
            camera: hil.camera.as_ref().map(LiveVision::stats),
            uav: hil.uav,
        })
    }
}
