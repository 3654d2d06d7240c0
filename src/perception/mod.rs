//! Perception (paper section 3): from an RGB-D crop to a filtered object pose.
//!
//! Owns: coloured point clouds from depth images and their preprocessing
//! ([`cloud`]), the object's model cloud and its camera-visible part
//! ([`model`]), point-to-plane ICP with the paper's three correspondence
//! gates ([`icp`]), its exact bounded nearest-neighbour index
//! ([`nn_cells`]) and its closest-point grid ([`nn_grid`]), the
//! constant-velocity pose filter on SE(3) ([`ekf`]), the per-frame loop
//! that ties them into one object's track ([`tracker`]; it takes the
//! detector's box as a hint), the chain from frames to measurements with
//! no truth in it ([`pipeline`]: detector or prior box, cold start,
//! tracker), undistorting images onto a pinhole camera ([`undistort`]),
//! the PLY point-cloud file boundary
//! ([`cloud_io`]) and the ONNX object detectors ([`detector`]: models,
//! images, labelled datasets, detections over recordings); those two are
//! the only parts here that touch the file system. Does not own:
//! recordings, or anything about grasps.
//!
//! Frames: clouds made from images are in the camera optical frame (z
//! forward, x right, y down); poses are `Isometry3<f64>` named `a_from_b`
//! (maps points in b to a), e.g. `camera_from_object`.

pub mod cloud;
pub mod cloud_io;
pub mod coldstart;
pub mod detector;
pub mod ekf;
pub mod icp;
pub mod model;
pub mod nn_cells;
pub mod nn_grid;
pub mod pipeline;
pub mod refine;
pub mod tracker;
pub mod undistort;
