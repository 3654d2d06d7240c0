//! Arm models, forward kinematics, Jacobians and damped-least-squares IK.
//!
//! Owns: pure kinematics maths. Does not own: files or collision.
