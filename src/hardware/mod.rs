//! What a mission on the real platform needs besides the simulator: the
//! channels an emergency stop comes in on from outside the process
//! (signals, a UDP datagram, a line on stdin, a file), polled by the
//! mission's run loop before every tick (issue 24).
//!
//! Owns: opening those channels and turning what arrives on them into
//! [`crate::mission::StopRequest`]s. Does not own what a stop does (the
//! mission's E-stop, `mission::global`), the run loop or its pacing
//! (`mission::run_live`), nor the simulator (`sim`).

pub mod estop;
