//! What a mission on the real platform needs besides the simulator (issue
//! 24): the channels an emergency stop comes in on from outside the process
//! (signals, a UDP datagram, a line on stdin, a file), polled by the
//! mission's run loop before every tick (`estop`); the arms' Feetech servo
//! bus, a `mission::ArmBackend` (`servo`, on the protocol of `scs`).
//!
//! Owns: opening those channels and turning what arrives on them into
//! [`crate::mission::StopRequest`]s; the servo bus, its calibration file,
//! faults and watchdog. Does not own what a stop does (the
//! mission's E-stop, `mission::global`), the run loop or its pacing
//! (`mission::run_live`), nor the simulator (`sim`).

pub mod estop;
pub mod live;
pub mod mavlink;
pub mod scs;
pub mod servo;

/// One line of a go/no-go list (`uav check`, `servo check`, `fly --dry-run`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Check {
    /// What was checked.
    pub check: String,
    /// Whether it may fly.
    pub go: bool,
    /// What was found.
    pub detail: String,
}
