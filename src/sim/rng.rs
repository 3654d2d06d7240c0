//! The simulation's random numbers: re-exports of [`crate::rng`] (one
//! SplitMix64 for the whole library) under the names the simulator uses.

pub use crate::rng::{hash01, stream, SplitMix64 as Rng};
