//! placeholder
mod kinematics;
