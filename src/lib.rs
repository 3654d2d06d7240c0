//! aerograsp: the library behind the `aerograsp` command-line tool for aerial
//! dual-arm grasping (Ramon-Soria, Arrue, Ollero, 2020).
//!
//! Rooms (see ARCHITECTURE.md): [`mesh`] loads and canonicalises meshes,
//! [`contact`] casts the grid rays of paper section 4.1, [`grasp_db`] stores
//! contacts in a checked binary cache, [`kinematics`] models the
//! hecatonquiros arms, [`quality`] scores grasps (force closure, Ferrari-Canny),
//! [`collision`] and [`planner`] find feasible dual-arm grasps, [`perception`]
//! turns RGB-D crops into object poses (clouds, ICP, EKF) and runs ONNX
//! object detectors (`perception::detector`, ort or tract), [`recording`]
//! moves ROS 2 MCAP messages, [`sim`] simulates the sensors and the
//! mission's world, [`mission`] runs the five state machines of paper
//! section 5 and [`report`] scores trajectories (evo-style APE, ADD-S).
//! The library never
//! parses command lines and never
//! picks exit codes: it returns typed errors (thiserror) and plain values.
#![warn(missing_docs)]
// The library reports every failure as a typed error: no unwrap, expect,
// panic or unimplemented (the tests and the binary may; so the lint lives
// here, on the library crate, rather than in Cargo.toml's [lints], which
// would apply to every target).
#![deny(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::unimplemented
)]

pub mod camera;
pub mod collision;
pub mod contact;
pub mod flight;
pub mod fs;
pub mod grasp_db;
pub mod hardware;
pub mod kinematics;
pub mod mesh;
pub mod mission;
pub mod perception;
pub mod planner;
pub mod ply;
pub mod quality;
pub mod recording;
pub mod replay;
pub mod report;
pub mod rng;
pub mod sim;
