//! Hardware in the loop: a real autopilot flies the UAV (any
//! `mission::UavBackend`; on hardware `hardware::mavlink::MavlinkUav`)
//! while the simulated world supplies the object, the camera and the arms,
//! placed where the vehicle reports itself every tick (issue 24: `fly
//! --backend mavlink`).
//!
//! Owns: [`HilWorld`], the backend that joins the two, and
//! [`Flight::fly_hil`]. Does not own the link (`hardware`) or the world
//! (`sim`).

use crate::mission::{
    ArmBackend, Clock, Live, MissionReport, Observation, UavBackend, UavCommand, UavTelemetry,
    VisionSource,
};
use crate::sim::world::SimWorld;

use super::{Flight, FlightError};

/// A real UAV and the simulated rest of the world.
pub struct HilWorld<'a, U> {
    /// The vehicle.
    pub uav: U,
    /// Object, camera and arms.
    pub world: SimWorld<'a>,
}

impl<'a, U: UavBackend> HilWorld<'a, U> {
    /// Join `uav` and `world` (the world's UAV follows the vehicle from now).
    pub fn new(uav: U, mut world: SimWorld<'a>) -> HilWorld<'a, U> {
        world.use_external_uav();
        world.follow_uav(&uav.uav_telemetry());
        HilWorld { uav, world }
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

impl<U> ArmBackend for HilWorld<'_, U> {
    fn command_joints(&mut self, arm: usize, q: &[f64]) {
        self.world.command_joints(arm, q);
    }
    fn joints(&self, arm: usize) -> &[f64] {
        self.world.joints(arm)
    }
    fn command_gripper(&mut self, arm: usize, close: bool) {
        self.world.command_gripper(arm, close);
    }
    fn gripper_closed(&self, arm: usize) -> bool {
        self.world.gripper_closed(arm)
    }
    fn holding_object(&self) -> bool {
        self.world.holding_object()
    }
    fn slip_reason(&self) -> Option<String> {
        self.world.slip_reason()
    }
    fn freeze_joints(&mut self, arm: usize, q: &[f64]) {
        self.world.freeze_joints(arm, q);
    }
}

impl<U> VisionSource for HilWorld<'_, U> {
    fn poll_observation(&mut self) -> Option<Observation> {
        self.world.poll_observation()
    }
    fn body_from_camera(&self) -> nalgebra::Isometry3<f64> {
        self.world.body_from_camera()
    }
}

impl<U: UavBackend> Clock for HilWorld<'_, U> {
    fn now(&self) -> f64 {
        self.world.now()
    }
    fn advance(&mut self, dt: f64) {
        self.world.follow_uav(&self.uav.uav_telemetry());
        self.world.advance(dt);
    }
}

impl<'a> Flight<'a> {
    /// Fly once with `seed`, the UAV flown by `uav` (paced and stopped as
    /// `live` says; real time is `pace: Some(1.0)`). Gives the vehicle back.
    pub fn fly_hil<U: UavBackend>(
        &self,
        seed: u64,
        uav: U,
        live: Live<'_>,
    ) -> Result<(MissionReport, U), FlightError> {
        let mut hil = HilWorld::new(uav, self.world(seed)?);
        let mut m = self.mission();
        let report = crate::mission::run_live(&mut m, &mut hil, live, |_, _| {});
        Ok((report, hil.uav))
    }
}
