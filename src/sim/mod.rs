//! The simulated world: an object mesh moving along a trajectory, a
//! hovering UAV that carries an Intel RealSense D435-like RGB-D camera, and
//! a motion-capture system that measures both at 120 Hz. Deterministic from
//! a seed: the same [`Scene`] and [`record::RecordConfig`] give the same
//! bytes.
//!
//! Owns the world and the sensors' behaviour; not the file format (the
//! recording is written through `recording::BagWriter`, the one place that
//! touches the file) and no estimation. Rooms: [`camera`] (pinhole maths,
//! reusable by perception), [`render`] (z-buffer rasteriser, exact depth),
//! [`sensor`] (depth noise and holes, colour shading), [`motion`]
//! (trajectories, hover, mocap noise), [`rng`] (seeded streams), [`record`]
//! (a whole sequence into a ROS 2 bag), [`dataset`] (labelled images for
//! detectors, written through `perception::detector::dataset`), [`world`]
//! (the `fly` mission's world: UAV dynamics, arm servos, grippers, the
//! grasp rule, vision model), [`vision_score`] (the pipeline vision scored
//! against the truth, the error model fitted to it) and [`spec`] (the
//! world's settings, as a scenario's sections carry them). `sim` names of
//! the mission only its `backend` traits: the flight that puts a mission in
//! a world, and its log, are the `flight` room's.
//!
//! Frames: world (mocap, z up) -> body (UAV: x forward, y left, z up) ->
//! camera (optical: z forward, x right, y down); poses are `a_from_b`.

/// The camera room, re-exported where the simulator's users found it.
pub use crate::camera;
pub mod dataset;
pub mod motion;
pub mod record;
/// The rasteriser, re-exported where the simulator's users found it.
pub use crate::camera::render;
pub mod rng;
pub mod sensor;
pub mod spec;
pub mod vision_score;
pub mod world;

use nalgebra::Isometry3;

use crate::mesh::Mesh;
use crate::recording::RecordingError;
use camera::CameraInfo;
use motion::{Hover, ObjectTrajectory};
use sensor::{DepthNoise, Shading};

/// What is wrong with a simulation request.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A `--trajectory` SPEC that does not parse.
    #[error("trajectory {spec:?}: {why}")]
    Spec {
        /// The SPEC.
        spec: String,
        /// Why it is refused.
        why: String,
    },
    /// A setting out of range (duration, rates, oscillation).
    #[error("{0}")]
    Config(String),
    /// The object never appears in the camera image.
    #[error("the object is not in view in any of the {frames} camera frames (behind or beside the camera); place it in front, e.g. --trajectory front:1.0")]
    NeverVisible {
        /// Frames rendered.
        frames: u64,
    },
    /// Writing the recording failed.
    #[error(transparent)]
    Recording(#[from] RecordingError),
    /// Writing a dataset file failed (`dataset::write_dataset`).
    #[error(transparent)]
    Dataset(#[from] crate::perception::detector::DetectorError),
}

/// Everything that defines a simulated sequence except its length and rates.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The object, in its own frame (metres).
    pub mesh: Mesh,
    /// `world_from_object` over time.
    pub object: ObjectTrajectory,
    /// The UAV's hover and oscillation.
    pub hover: Hover,
    /// The camera mount.
    pub body_from_camera: Isometry3<f64>,
    /// The camera.
    pub intrinsics: CameraInfo,
    /// The depth model.
    pub noise: DepthNoise,
    /// The colour model.
    pub shading: Shading,
    /// Faces closer than this (m) are not drawn.
    pub near_m: f64,
    /// The mesh is closed and oriented outward (`MeshReport::watertight`):
    /// back faces are skipped, which is exact then and twice as fast.
    pub closed_mesh: bool,
    /// Seed of every random draw.
    pub seed: u64,
    /// The object's texture (an OBJ with its MTL); `None`: `shading.albedo`.
    pub appearance: Option<std::sync::Arc<crate::mesh::appearance::Appearance>>,
}

/// One rendered camera frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Time (s from the start).
    pub t: f64,
    /// The true `camera_from_object` at `t`.
    pub camera_from_object: Isometry3<f64>,
    /// rgb8, rows top to bottom.
    pub rgb: Vec<u8>,
    /// 16UC1 depth in millimetres, 0 = no depth.
    pub depth_mm: Vec<u16>,
    /// Pixels that see the object.
    pub object_pixels: usize,
    /// Pixels with depth.
    pub depth_pixels: usize,
}

impl Frame {
    /// The frame as the tracker takes it (colour and millimetre depth),
    /// with `world_from_camera` when its filter should run in the world.
    pub fn rgbd(
        &self,
        world_from_camera: Option<Isometry3<f64>>,
    ) -> crate::perception::tracker::RgbdFrame<'_> {
        crate::perception::tracker::RgbdFrame {
            t: self.t,
            depth: crate::perception::cloud::DepthImage::Millimetres(&self.depth_mm),
            rgb: (!self.rgb.is_empty()).then_some(self.rgb.as_slice()),
            world_from_camera,
        }
    }
}

impl Scene {
    /// A scene with the defaults: hover without oscillation at
    /// `motion::HOVER_POSITION`, the default camera mount, the D435 camera
    /// and noise, the default shading, seed 0.
    pub fn new(mesh: Mesh, object: ObjectTrajectory) -> Scene {
        Scene {
            mesh,
            object,
            hover: Hover::default(),
            body_from_camera: motion::body_from_camera_default(),
            intrinsics: CameraInfo::d435(),
            noise: DepthNoise::d435(),
            shading: Shading::default(),
            near_m: 0.05,
            closed_mesh: false,
            seed: 0,
            appearance: None,
        }
    }

    /// `world_from_camera` at `t`.
    pub fn world_from_camera(&self, t: f64) -> Isometry3<f64> {
        self.hover.world_from_body(t) * self.body_from_camera
    }

    /// The true `camera_from_object` at `t`.
    pub fn camera_from_object(&self, t: f64) -> Isometry3<f64> {
        self.world_from_camera(t).inverse() * self.object.world_from_object(t)
    }

    /// Render camera frame number `index` at time `t` (the index selects the
    /// noise streams).
    pub fn frame(&self, t: f64, index: u64) -> Frame {
        self.frame_at(
            &self.world_from_camera(t),
            &self.object.world_from_object(t),
            t,
            index,
        )
    }

    /// Render frame number `index` at time `t` from the given camera and
    /// object poses (a `fly` mission's world moves them itself); the scene's
    /// hover and trajectory are not used.
    pub fn frame_at(
        &self,
        world_from_camera: &Isometry3<f64>,
        world_from_object: &Isometry3<f64>,
        t: f64,
        index: u64,
    ) -> Frame {
        self.frame_with(world_from_camera, world_from_object, t, index, true)
    }

    /// [`Scene::frame_at`] with the colour image only when `colour`
    /// (else `rgb` is empty): for a consumer that reads depth alone on
    /// this frame. The depth image is the same either way.
    pub fn frame_with(
        &self,
        world_from_camera: &Isometry3<f64>,
        world_from_object: &Isometry3<f64>,
        t: f64,
        index: u64,
        colour: bool,
    ) -> Frame {
        let world_from_camera = *world_from_camera;
        let camera_from_object = world_from_camera.inverse() * world_from_object;
        let vertices = render::vertices_in_camera(&self.mesh, &camera_from_object);
        // The depth and face buffers are this thread's, reused frame
        // after frame.
        render::with_scratch(|r| {
            render::render_depth_vertices_into(
                r,
                &vertices,
                &self.mesh.faces,
                &self.intrinsics,
                self.near_m,
                self.closed_mesh,
            );
            let r = &*r;
            let normals = sensor::face_normals_in_camera(&vertices, &self.mesh.faces);
            let depth_mm = sensor::depth_image_mm(
                r,
                &normals,
                &self.intrinsics,
                &self.noise,
                self.seed,
                index,
            );
            let rgb = if !colour {
                Vec::new()
            } else {
                sensor::color_image(
                    r,
                    &normals,
                    &self.intrinsics,
                    &world_from_camera.rotation,
                    &self.shading,
                    self.appearance.as_deref().map(|a| sensor::Surface {
                        appearance: a,
                        vertices_in_camera: &vertices,
                        faces: &self.mesh.faces,
                    }),
                    self.seed,
                    index,
                )
            };
            Frame {
                t,
                camera_from_object,
                object_pixels: r.covered(),
                depth_pixels: depth_mm.iter().filter(|&&d| d != 0).count(),
                rgb,
                depth_mm,
            }
        })
    }
}
