//! The one integration-test binary. Each module holds the tests of one room
//! of the library (or of the CLI); shared helpers live in `util`.
//! Fixture paths come from `CARGO_MANIFEST_DIR`; real data from `datasets/`
//! (the GPL-3.0 nav2 bag from outside the repository, see `util::nav2_bag`).

mod cli;
mod coldstart;
mod collision;
mod contact;
mod detector;
mod estop;
mod foreign_bags;
mod fuzz;
mod grasp_db;
mod kinematics;
mod layering;
mod live;
mod mavlink;
mod mesh;
mod mission;
mod perception;
mod pipeline;
mod planner;
mod props;
mod quality;
mod real_recordings;
mod recording;
mod reliability;
mod replay;
mod servo;
mod sim;
mod util;
