//! The per-frame object tracker of paper section 3: one RGB-D frame in, a
//! filtered `camera_from_object` out.
//!
//! Owns the loop that ties the other rooms of `perception` together, for
//! one object seen by one camera: pick the region (a box the caller gives,
//! e.g. a detector's, or else the projection of the model's bounding box at
//! the filter's predicted pose), crop depth and colour into a cloud
//! ([`super::cloud`], pooled over pixel blocks, which averages the stereo
//! noise along the rays), take the model part visible at the seed
//! ([`super::model`]), register the crop onto it seeded with the prediction
//! ([`super::icp`]), and fuse the result in the pose filter
//! ([`super::ekf`]); the track's Tracking / Coasting / Lost life, lost
//! episodes and re-acquisitions; per-stage times. With degeneracy-aware ICP
//! (`icp.degenerate_ratio > 0`) also what the registrations hold: carried
//! from frame to frame in the object frame, released when it becomes
//! observable or on Lost, and its rate held at 0 in the filter after every
//! accepted update.
//!
//! Does not own: where frames come from (a bag in `pose-replay`, the
//! simulator's `sim::Scene::frame` in a mission), the detector (the caller
//! runs it and passes its box), ground truth or scoring (`report`), or any
//! file. Pure but for the clock it reads for the stage times.
//!
//! Frames: images and clouds are in the camera optical frame (z forward, x
//! right, y down); estimates are `camera_from_object`. The filter runs in
//! the camera frame, where a moving camera is seen as a moving object (the
//! constant-velocity model absorbs the UAV's sway), unless the frames
//! carry `world_from_camera`: then it runs in that fixed frame.

use std::time::Instant;

use nalgebra::{Isometry3, Matrix6, Point3, Translation3, UnitQuaternion, Vector3};

use super::cloud::{
    depth_to_cloud, depth_to_cloud_pooled, voxel_downsample, CameraInfo, Crop, DepthImage,
    PixelBox, PointCloud,
};
use super::coldstart::{cold_start, nearest_surface, ColdStart, ColdStartParams, View};
use super::ekf::{invert_pose_covariance, EkfError, EkfParams, PoseEkf, TrackState, UpdateOutcome};
use super::icp::{register_holding, Held, IcpParams, IcpTarget};
use super::model::{sample_surface, visible_part, ModelCloud, ModelError};
use super::refine::{refine, RefineMesh, RefineParams, Refined};
use crate::mesh::Mesh;

mod seed;
mod step;

/// Why the tracker refused a frame or could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrackerError {
    /// The object model could not be sampled from the mesh.
    #[error("object model: {0}")]
    Model(#[from] ModelError),
    /// An image buffer does not match the camera's size.
    #[error("{what} has {got} elements, expected {expected} for the {width}x{height} camera")]
    ImageSize {
        /// Which buffer (`depth` or `rgb`).
        what: &'static str,
        /// Elements given.
        got: usize,
        /// Elements expected.
        expected: usize,
        /// Camera width, pixels.
        width: u32,
        /// Camera height, pixels.
        height: u32,
    },
    /// `RgbdFrame::world_from_camera` given on some frames and not others.
    #[error("world_from_camera is given on some frames and not on others: give it on every frame or on none")]
    MixedReference,
    /// A frame stamp that is not finite or earlier than the last one.
    #[error("frame time: {0}")]
    Time(#[from] EkfError),
}

/// Tracker settings; `Default` holds the values measured in BENCHMARKS.md.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerParams {
    /// ICP settings at 1 m; the distance gates grow with `z^2` (stereo depth
    /// noise does), never below these.
    pub icp: IcpParams,
    /// The pose filter.
    pub ekf: EkfParams,
    /// Voxel size of the crop at 1 m and nearer, metres; beyond, it grows
    /// in proportion to the depth of the seed (the pixel footprint does).
    pub voxel_m: f64,
    /// Pool the crop over pixel blocks of the voxel's footprint (about
    /// 3 x 3 pixels at 1 m and beyond, for a 615 px focal length), averaging
    /// along the rays, instead of a voxel grid in space (see
    /// `cloud::depth_to_cloud_pooled`).
    pub pool_pixels: bool,
    /// With `pool_pixels`, the block shrinks (to 1 pixel at least) where
    /// the seed's box would be cut into fewer blocks than this.
    pub pool_min_blocks: usize,
    /// Margin of the crop box, fraction of its size per side.
    pub crop_margin: f64,
    /// Depth kept in front of and behind the model's box at the seed, metres.
    pub depth_slack_m: f64,
    /// Fewest crop points (after the voxel grid) worth registering.
    pub min_points: usize,
    /// Least IoU of a region hint with the seed's projected box for the
    /// hint to be used (a detector's box elsewhere is another object).
    pub min_hint_iou: f64,
    /// Smallest ICP fitness (fraction of the crop within the final gate)
    /// for a result to reach the filter.
    pub min_fitness: f64,
    /// Standard deviation added to each ICP translation component, metres:
    /// the ICP covariance sees the sensor noise only, not the model error.
    pub floor_translation_m: f64,
    /// Standard deviation added to each ICP rotation component, radians.
    pub floor_rotation_rad: f64,
    /// With degeneracy-aware ICP (`icp.degenerate_ratio > 0`), what one
    /// frame's registration held is held on the following frames too (in
    /// the object frame), until for `hold_release_frames` frames in a row
    /// every held motion would have been fixed with an information ratio of
    /// at least `hold_release_factor` times `degenerate_ratio` (the handle
    /// came into view).
    pub hold_release_factor: f64,
    /// See `hold_release_factor`.
    pub hold_release_frames: usize,
    /// Hold degenerate slides as well as turns when the frames carry
    /// `world_from_camera` (whatever `icp.hold_slides` says): the filter
    /// then runs in a fixed frame, where an object at rest does not move
    /// along them. In the camera frame of a swaying UAV it does, and a held
    /// slide would pin the estimate (hence `icp.hold_slides` false).
    pub hold_slides_with_reference: bool,
    /// Standard deviation of the zero-rate pseudo-measurement on each held
    /// motion after every accepted update (rad/s for a turn, m/s for a slide).
    pub held_rate_sigma: f64,
    /// Refine each accepted registration against the depth image with the
    /// mesh rendered at it (`refine`: depth along the rays and the
    /// silhouette), and give the filter the refinement's covariance; what
    /// the ICP held stays held. Only a tracker made by
    /// [`Tracker::from_mesh`] has the mesh; `None` turns it off.
    pub refine: Option<RefineParams>,
    /// With no seed from outside and a caller's box (first frame, after
    /// Lost), find the pose from the box's crop alone by multi-hypothesis
    /// ICP ([`super::coldstart`]); `None`: one guess, the last estimate's
    /// rotation (or none) at the crop.
    pub cold_start: Option<ColdStartParams>,
}

impl Default for TrackerParams {
    fn default() -> Self {
        TrackerParams {
            icp: IcpParams {
                max_distance: 0.04,
                min_distance: 0.004,
                distance_shrink: 0.7,
                ray_scale: 0.5,
                hold_slides: false,
                ..IcpParams::default()
            },
            // The default linear densities; slower angular ones (the ICP
            // jitter in rotation must not pass as angular velocity).
            ekf: EkfParams {
                accel_psd: 0.5,
                angular_accel_psd: 0.2,
                initial_velocity_sigma: 0.5,
                initial_angular_velocity_sigma: 0.3,
                ..EkfParams::default()
            },
            voxel_m: 0.005,
            pool_pixels: true,
            pool_min_blocks: 200,
            crop_margin: 0.15,
            depth_slack_m: 0.05,
            min_points: 30,
            min_hint_iou: 0.1,
            min_fitness: 0.2,
            floor_translation_m: 0.003,
            floor_rotation_rad: 0.035,
            hold_release_factor: 1.5,
            hold_release_frames: 15,
            hold_slides_with_reference: true,
            held_rate_sigma: 0.01,
            refine: Some(RefineParams::default()),
            cold_start: Some(ColdStartParams::default()),
        }
    }
}

/// One camera frame as the tracker sees it.
#[derive(Debug, Clone, Copy)]
pub struct RgbdFrame<'a> {
    /// Time, seconds (any epoch; never decreasing from frame to frame).
    pub t: f64,
    /// Depth, registered to the colour image, the camera's size.
    pub depth: DepthImage<'a>,
    /// rgb8 rows top to bottom, the camera's size (`None`: no colour; the
    /// colour gate then passes every pair).
    pub rgb: Option<&'a [u8]>,
    /// The camera's pose in a fixed reference frame (the UAV's odometry or
    /// motion capture composed with the camera mount), when known: the
    /// filter then runs in that frame, so the camera's own motion is not
    /// taken for the object's. Give it on every frame or on none.
    pub world_from_camera: Option<Isometry3<f64>>,
}

/// Where the frame's region came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum RegionSource {
    /// The caller's box (a detector's).
    Hint,
    /// The model's box projected at the seed pose.
    Projected,
    /// No region: no seed and no box, or the seed's box misses the image.
    None,
}

/// Seconds spent in each stage of one [`Tracker::step`].
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct StageTimes {
    /// Seed and region.
    pub region: f64,
    /// Depth to cloud, crop and voxel grid.
    pub cloud: f64,
    /// Visible model part and its search structure.
    pub model: f64,
    /// Registration.
    pub icp: f64,
    /// Projective refinement (rendering the mesh; 0 when off).
    pub refine: f64,
    /// Filter prediction and update.
    pub filter: f64,
}

impl StageTimes {
    /// The sum of the stages.
    pub fn total(&self) -> f64 {
        self.region + self.cloud + self.model + self.icp + self.refine + self.filter
    }
    /// Every stage times `k` (e.g. seconds in all to milliseconds per
    /// frame).
    pub fn scaled(&self, k: f64) -> StageTimes {
        StageTimes {
            region: self.region * k,
            cloud: self.cloud * k,
            model: self.model * k,
            icp: self.icp * k,
            refine: self.refine * k,
            filter: self.filter * k,
        }
    }
    /// Adds `o` stage by stage.
    pub fn add(&mut self, o: &StageTimes) {
        self.region += o.region;
        self.cloud += o.cloud;
        self.model += o.model;
        self.icp += o.icp;
        self.refine += o.refine;
        self.filter += o.filter;
    }
}

/// What happened to the measurement of one frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub enum Measurement {
    /// No region, or too few crop points: nothing to register.
    NoRegion,
    /// ICP could not run to an answer (too few correspondences left in
    /// the gates: the seed, or the crop, too far off).
    RegistrationFailed,
    /// ICP ran but its fit was too poor to use (fitness, inliers).
    PoorFit {
        /// Fraction of the crop within the final gate.
        fitness: f64,
    },
    /// The filter took it (initialised or accepted).
    Used {
        /// ICP fitness.
        fitness: f64,
    },
    /// The crop had too few points, or the ICP failed or fit poorly, and
    /// the projective refinement from the seed alone gave the measurement
    /// the filter took.
    RefinedFromSeed {
        /// ICP fitness (0 when it did not run or ran out of correspondences).
        fitness: f64,
    },
    /// The filter's gate rejected it (or it was not a valid measurement).
    Rejected {
        /// ICP fitness.
        fitness: f64,
    },
}

/// The result of one [`Tracker::step`].
#[derive(Debug, Clone, PartialEq)]
pub struct TrackOutput {
    /// The filtered `camera_from_object` while Tracking or Coasting.
    pub estimate: Option<Isometry3<f64>>,
    /// The track's state after this frame.
    pub state: TrackState,
    /// The region used and where it came from.
    pub region: Option<PixelBox>,
    /// See [`RegionSource`].
    pub region_source: RegionSource,
    /// What became of this frame's measurement.
    pub measurement: Measurement,
    /// A region hint was given but did not overlap the seed's box (IoU
    /// below `TrackerParams::min_hint_iou`), so the projected box was used.
    pub hint_ignored: bool,
    /// This frame began a Lost episode.
    pub became_lost: bool,
    /// This frame re-acquired a Lost track.
    pub reacquired: bool,
    /// Motions the registration held at the prediction (see
    /// `IcpParams::degenerate_ratio`; 0 when that is off or nothing was
    /// registered).
    pub held: usize,
    /// The motions this frame's registration could not fix (object frame;
    /// see `IcpResult::unobserved`) and those it held at the prediction;
    /// empty when nothing was registered.
    pub unobserved: Vec<Held>,
    /// The cold start this frame ran (its seed, fitness, hypotheses) and
    /// its seconds, if one ran.
    pub cold_start: Option<(ColdStart, f64)>,
    /// This frame's own measurement, when the filter took it
    /// (`Measurement::Used` or `RefinedFromSeed`): `camera_from_object`
    /// and its 6x6 covariance in the camera frame (position m^2, rotation
    /// rad^2, the floors included). Unfiltered, so a second filter (the
    /// mission's) can fuse it without counting a frame twice.
    pub measured: Option<(Isometry3<f64>, Matrix6<f64>)>,
    /// Per-stage seconds.
    pub times: StageTimes,
}

/// The tracker of one object (see the module doc).
#[derive(Debug, Clone)]
pub struct Tracker {
    model: ModelCloud,
    corners: [Vector3<f64>; 8],
    camera: CameraInfo,
    params: TrackerParams,
    ekf: PoseEkf,
    init: Option<Isometry3<f64>>,
    /// `reference_from_object` (the filter's frame).
    last_estimate: Option<Isometry3<f64>>,
    prev_state: TrackState,
    /// Whether frames carry `world_from_camera` (fixed by the first step).
    with_reference: Option<bool>,
    /// Motions held by the ICP (object frame), carried from frame to frame.
    held: Vec<Held>,
    /// Frames in a row on which every held motion was well observed.
    release_streak: usize,
    /// The mesh, for the projective refinement.
    mesh: Option<RefineMesh>,
    /// The whole model's search structure, for cold starts (built on first use).
    whole: Option<std::sync::Arc<IcpTarget>>,
}

/// Points sampled on the mesh for the model cloud by [`Tracker::from_mesh`].
pub const MODEL_SAMPLES: usize = 4000;

impl Tracker {
    /// A tracker of `model` (object frame, with normals) seen by `camera`.
    pub fn new(model: ModelCloud, camera: CameraInfo, params: TrackerParams) -> Tracker {
        let (mut lo, mut hi) = (Vector3::repeat(f64::MAX), Vector3::repeat(f64::MIN));
        for p in &model.cloud.points {
            let v = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            lo = lo.inf(&v);
            hi = hi.sup(&v);
        }
        let corners = std::array::from_fn(|k| {
            Vector3::new(
                if k & 1 == 0 { lo.x } else { hi.x },
                if k & 2 == 0 { lo.y } else { hi.y },
                if k & 4 == 0 { lo.z } else { hi.z },
            )
        });
        Tracker {
            model,
            corners,
            camera,
            ekf: PoseEkf::new(params.ekf),
            params,
            init: None,
            last_estimate: None,
            prev_state: TrackState::Uninitialised,
            with_reference: None,
            held: Vec::new(),
            release_streak: 0,
            mesh: None,
            whole: None,
        }
    }

    /// A tracker of `mesh` (metres): [`MODEL_SAMPLES`] area-uniform samples
    /// (seed 1, grey), as `pose-replay` uses.
    pub fn from_mesh(
        mesh: &Mesh,
        camera: CameraInfo,
        params: TrackerParams,
    ) -> Result<Tracker, TrackerError> {
        let model = sample_surface(mesh, MODEL_SAMPLES, 1, |_| [0.5, 0.5, 0.5])?;
        let mut t = Tracker::new(model, camera, params);
        t.mesh = Some(RefineMesh::new(mesh.clone()));
        Ok(t)
    }

    /// The model cloud (object frame).
    pub fn model(&self) -> &ModelCloud {
        &self.model
    }

    /// The corners of the model's bounding box (object frame; corner `k`
    /// takes the high side of x, y, z where bits 0, 1, 2 of `k` are set).
    pub fn box_corners(&self) -> &[Vector3<f64>; 8] {
        &self.corners
    }

    /// The camera.
    pub fn camera(&self) -> &CameraInfo {
        &self.camera
    }

    /// The track's state.
    pub fn state(&self) -> TrackState {
        self.ekf.state()
    }

    /// Whether the next frame needs a seed from outside: the track is not
    /// Tracking or Coasting, so the next step is seeded by the pose of
    /// [`Tracker::init`], or else by the last estimate.
    pub fn needs_init(&self) -> bool {
        !matches!(
            self.ekf.state(),
            TrackState::Tracking | TrackState::Coasting
        )
    }

    /// Seed the track at `camera_from_object` (a first guess: motion
    /// capture, a mission's plan, a previous run). Used by the following
    /// steps while the track is not Tracking or Coasting; the filter itself
    /// starts from the first registration, not from this pose.
    pub fn init(&mut self, camera_from_object: Isometry3<f64>) {
        self.init = Some(camera_from_object);
    }

    /// The pixel box of the model's bounding box at `camera_from_object`
    /// and the depth range it spans; `None` when a corner is behind the
    /// camera or the box misses the image.
    pub fn projected_box(
        &self,
        camera_from_object: &Isometry3<f64>,
    ) -> Option<(PixelBox, f64, f64)> {
        let cam = &self.camera;
        let (mut u0, mut v0, mut u1, mut v1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        let (mut z0, mut z1) = (f64::MAX, f64::MIN);
        for c in &self.corners {
            let p = camera_from_object * Point3::from(*c);
            let (u, v) = cam.project(&p.coords)?;
            u0 = u0.min(u);
            u1 = u1.max(u);
            v0 = v0.min(v);
            v1 = v1.max(v);
            z0 = z0.min(p.z);
            z1 = z1.max(p.z);
        }
        let (w, h) = (cam.width as f64 - 1.0, cam.height as f64 - 1.0);
        if u1 < 0.0 || v1 < 0.0 || u0 > w || v0 > h {
            return None;
        }
        Some((
            PixelBox {
                u_min: u0.max(0.0),
                v_min: v0.max(0.0),
                u_max: u1.min(w),
                v_max: v1.min(h),
            },
            z0,
            z1,
        ))
    }
}

/// Intersection over union of two pixel boxes (0 when either is empty).
pub fn iou(a: &PixelBox, b: &PixelBox) -> f64 {
    let w = (a.u_max.min(b.u_max) - a.u_min.max(b.u_min)).max(0.0);
    let h = (a.v_max.min(b.v_max) - a.v_min.max(b.v_min)).max(0.0);
    let area = |x: &PixelBox| (x.u_max - x.u_min).max(0.0) * (x.v_max - x.v_min).max(0.0);
    let inter = w * h;
    let union = area(a) + area(b) - inter;
    if union > 0.0 {
        inter / union
    } else {
        0.0
    }
}
