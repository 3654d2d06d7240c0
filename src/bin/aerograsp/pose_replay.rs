//! `aerograsp pose-replay`: the paper's perception pipeline on a recording,
//! scored against the bag's motion capture.
//!
//! Per camera frame the bag's depth and colour images go through
//! `perception::tracker::Tracker::step` (the pipeline lives in the
//! library): region = the detector's best box with `--model`, else the
//! projection of the model's bounding box at the filter's predicted
//! `camera_from_object` (first frame, and after Lost: seeded from the
//! motion-capture truth with `--init-from-mocap`, the default). This file
//! reads the bag, runs the detector, scores and writes. Ground truth: `camera_from_object =
//! (world_from_body * body_from_camera)^-1 * world_from_object`, with both
//! mocap streams interpolated to the camera stamp (linear + SLERP,
//! `report::interpolate`); a frame whose neighbouring mocap samples are
//! more than `--max-gap` apart (or outside the mocap span) has no truth and
//! is not scored.

use std::path::PathBuf;
use std::time::Instant;

use aerograsp::mesh::{self, Units};
use aerograsp::perception::cloud::DepthImage;
use aerograsp::perception::detector::{Detector, LoadOptions, OnnxDetector};
use aerograsp::perception::icp::OBSERVABILITY_RATIO;
use aerograsp::perception::tracker::{RgbdFrame, StageTimes, Tracker, TrackerParams};
use aerograsp::recording::discover::Topics;
use aerograsp::recording::msgs::{
    Header, PointCloud2, PoseStamped, TfMessage, Transform, TransformStamped,
};
use aerograsp::recording::tum::{self, TumPose};
use aerograsp::recording::{topics, Bag, BagWriter, WriteOptions};
use aerograsp::replay::inputs::{image_stream, InputOptions, Inputs};
use aerograsp::replay::tally::Tally;
use aerograsp::replay::{self, FrameRec};
use aerograsp::report::{self, Stats};
use anyhow::{bail, Context};
use nalgebra::{Isometry3, Point3, Vector3};
use serde_json::json;

use crate::graspgen::UnitsArg;
use crate::output::{print_json, progress_bar, warn};
use crate::Outcome;
use aerograsp::perception::detector::backend::auto as auto_backend;
use aerograsp::perception::detector::classes;

#[derive(clap::Args)]
pub struct Args {
    /// The recording (.mcap, ROS 2).
    bag: PathBuf,
    /// Object mesh (.obj, .stl, .ply), the one the bag shows.
    #[arg(long)]
    mesh: PathBuf,
    /// Units of the mesh coordinates.
    #[arg(long, value_enum, default_value_t = UnitsArg::M)]
    units: UnitsArg,
    /// Topic overrides, KEY=TOPIC comma-separated; keys: color, depth,
    /// camera_info, mocap_object, mocap_uav, tf_static, tf. Defaults:
    /// sim-record's, and colour, depth and camera info found by type and
    /// driver naming. The motion capture may be PoseStamped,
    /// TransformStamped or Odometry, or `TOPIC#NAME`: rigid body NAME of a
    /// mocap4r2_msgs/RigidBodies topic, or TF frame NAME of a TF topic
    /// (e.g. `mocap_uav=/tf#kinect`).
    #[arg(long, value_name = "KEY=TOPIC,...")]
    topics: Option<String>,
    /// The TF frame the UAV's motion capture tracks (default: `body` when
    /// the TF tree has it, else the root of the camera frame's tree, e.g.
    /// realsense-ros's `base_link` or `camera_link`).
    #[arg(long, value_name = "FRAME")]
    body_frame: Option<String>,
    /// The camera's optical frame (default: the depth image's
    /// `header.frame_id`).
    #[arg(long, value_name = "FRAME")]
    camera_frame: Option<String>,
    /// The motion capture's world frame, for motion capture given as TF
    /// (`--topics mocap_object=/tf#FRAME`): the frame the poses are taken
    /// in (default: the root of the tracked frame's TF tree).
    #[arg(long, value_name = "FRAME")]
    world_frame: Option<String>,
    /// The camera's optical frame in the UAV's mocap body frame, for a
    /// recording with no TF between them: `x,y,z,qx,qy,qz,qw` (metres,
    /// quaternion). Overrides the TF tree.
    #[arg(long, value_name = "X,Y,Z,QX,QY,QZ,QW", allow_negative_numbers = true)]
    body_from_camera: Option<String>,
    /// Seed the first frame (and re-acquisition after Lost) from the
    /// motion-capture truth, to score the tracker alone. Off by default:
    /// a track starts from the detector's box (`--model`) by a cold start
    /// (multi-hypothesis ICP, no initial pose), and the truth only scores.
    #[arg(long, default_value_t = false, action = clap::ArgAction::Set, value_name = "BOOL")]
    init_from_mocap: bool,
    /// Give the tracker the camera's pose from the UAV's motion capture (and
    /// the mount's TF), so its filter runs in the world frame and the UAV's
    /// sway is not taken for object motion. Off by default.
    #[arg(long)]
    ego_motion: bool,
    /// Largest motion-capture gap (s) bridged by interpolation (default:
    /// 1.5 times the slower mocap stream's median sample interval, at
    /// least 0.05 s: 0.05 s for 100 Hz mocap, 0.15 s for 10 Hz).
    #[arg(long, value_name = "S")]
    max_gap: Option<f64>,
    /// Write estimate.tum and truth.tum (camera_from_object) here.
    #[arg(long, value_name = "DIR")]
    tum: Option<PathBuf>,
    /// Write the estimate as a ROS 2 MCAP (PoseStamped + TF).
    #[arg(long, value_name = "OUT.mcap")]
    out: Option<PathBuf>,
    /// Write axes.png (x, y, z of `camera_from_object` over time, truth
    /// black, estimate red; figure 12) and trajectory.png (camera-frame
    /// x-z top view and z-y side view; figure 13a) here. No text.
    #[arg(long, value_name = "DIR")]
    plot: Option<PathBuf>,
    /// Detector model: its best box (of `--class`) is the region; when it
    /// finds none, the projected predicted pose's box is (tract backend, or
    /// ort when ORT_DYLIB_PATH names an ONNX Runtime library).
    #[arg(long, value_name = "M.onnx")]
    model: Option<PathBuf>,
    /// The detector class that is the object: a name from the model's
    /// class list or an index (default: the mesh's name, its file stem or,
    /// for `textured.obj` / `model.obj`, its folder; exit 2 when the model
    /// has no such class).
    #[arg(long, value_name = "NAME|ID")]
    class: Option<String>,
    /// The object's axis of rotational symmetry (object frame; a point on
    /// it, default the origin, and its direction): also report the angle
    /// between true and estimated axis and the position error of the axis
    /// point, the errors a turn about the axis cannot change. The plain
    /// rotation and position RMSEs are reported as before.
    #[arg(long, value_name = "[PX,PY,PZ,]DX,DY,DZ")]
    symmetry_axis: Option<String>,
    /// Degeneracy-aware ICP: hold at the filter's prediction every motion
    /// whose eigenvalue of the normalised ICP Hessian is below RATIO times
    /// the largest (a body of revolution seen without its handle: the turn
    /// about its axis), from frame to frame, with its rate held at 0.
    /// 0.035 holds the mug's and pitcher's turn and the hammer's roll; 0
    /// turns it off (see BENCHMARKS.md). Only turns are held, unless
    /// `--ego-motion`: in the camera frame the sway moves the object along
    /// what would be held slides, in the world it does not.
    #[arg(
        long,
        value_name = "RATIO",
        default_value_t = 0.035,
        allow_negative_numbers = true
    )]
    hold_degenerate: f64,
    /// ICP correspondences in a metric that counts distance along the
    /// camera's line of sight times S (1: Euclidean). The stereo depth
    /// error is along the rays and, beyond about 1.5 m, larger than the
    /// model's detail: the drill at 2 m under a 5 cm sway is at 4.14 mm /
    /// 1.23 deg with 0.5 and 4.99 mm / 2.05 deg with 1 (see BENCHMARKS.md).
    #[arg(
        long,
        value_name = "S",
        default_value_t = 0.5,
        allow_negative_numbers = true
    )]
    ray_scale: f64,
    /// Refine each registration against the depth image with the mesh
    /// rendered at it: each pixel's depth against the rendered depth along
    /// the same ray, and the rendered outline against the measured
    /// silhouette (the object's edge pixels, which the D435 leaves without
    /// depth, taken into account). Far away this is what fixes a small
    /// object across the line of sight: the mug at 2.5 m under a 5 cm sway
    /// is at 9.23 mm / 6.22 deg without it (see BENCHMARKS.md).
    #[arg(long, value_name = "BOOL", default_value_t = true, action = clap::ArgAction::Set)]
    refine: bool,
    /// The motion capture's clock minus the camera's, in seconds: a number,
    /// or `auto` to estimate it from the track (the offset under which the
    /// tracked motion best agrees with the mocap motion, searched within
    /// --max-time-offset; with --calibrate-object, jointly). Default 0.
    #[arg(long, value_name = "S|auto", allow_negative_numbers = true)]
    time_offset: Option<String>,
    /// The widest clock offset `--time-offset auto` searches (s, either way).
    #[arg(long, value_name = "S", default_value_t = 0.3)]
    max_time_offset: f64,
    /// Estimate the constant offset between the mocap rigid body and the
    /// mesh's frame from the track (`marker_from_mesh`, hand-eye style), and
    /// score against the truth corrected by it. Reported in the JSON.
    #[arg(long)]
    calibrate_object: bool,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

/// The topics of `--topics` (sim-record's defaults for the rest), and
/// which keys were given.
fn parse_topics(s: Option<&str>) -> anyhow::Result<(Topics, Vec<String>)> {
    let mut t = Topics::default();
    let mut given = Vec::new();
    for kv in s.unwrap_or("").split(',').filter(|x| !x.trim().is_empty()) {
        let Some((k, v)) = kv.split_once('=') else {
            bail!("--topics {kv:?}: expected KEY=TOPIC");
        };
        let slot = match k.trim() {
            "color" => &mut t.color,
            "depth" => &mut t.depth,
            "camera_info" => &mut t.camera_info,
            "mocap_object" => &mut t.mocap_object,
            "mocap_uav" => &mut t.mocap_uav,
            "tf_static" => &mut t.tf_static,
            "tf" => &mut t.tf,
            other => bail!("--topics: unknown key {other:?} (color, depth, camera_info, mocap_object, mocap_uav, tf_static, tf)"),
        };
        *slot = v.trim().to_string();
        given.push(k.trim().to_string());
    }
    Ok((t, given))
}

/// Per-frame seconds outside the tracker.
#[derive(Default)]
struct Times {
    decode: f64,
    detect: f64,
    stages: StageTimes,
}

pub fn run(a: Args) -> anyhow::Result<Outcome> {
    if let Some(g) = a.max_gap {
        if !(g.is_finite() && g > 0.0) {
            bail!("--max-gap {g}: must be a positive number of seconds");
        }
    }
    if !a.init_from_mocap && a.model.is_none() {
        bail!(
            "no detector: give --model (a detector of the object, e.g. models/ycb_tools.onnx) or --init-from-mocap true (seed from the truth, to score the tracker alone)"
        );
    }
    if !(0.0..1.0).contains(&a.hold_degenerate) {
        bail!(
            "--hold-degenerate {}: must be a ratio in [0, 1) (0: off)",
            a.hold_degenerate
        );
    }
    if !(a.ray_scale > 0.0 && a.ray_scale <= 1.0) {
        bail!(
            "--ray-scale {}: must be in (0, 1] (1: Euclidean)",
            a.ray_scale
        );
    }
    if a.class.is_some() && a.model.is_none() {
        bail!("--class: needs --model (the detector whose class it names)");
    }
    let (tp, given) = parse_topics(a.topics.as_deref())?;
    let mut detector = match &a.model {
        Some(p) => {
            let opts = LoadOptions {
                backend: auto_backend(None),
                ..LoadOptions::default()
            };
            Some(OnnxDetector::load(p, &opts)?)
        }
        None => None,
    };
    let class = match &detector {
        Some(d) => match a.class.as_deref() {
            Some(c) => classes::class_index(d.class_names(), d.path(), Some(c))?,
            None => Some(classes::class_of_mesh(d.class_names(), d.path(), &a.mesh)?),
        },
        None => None,
    };
    let bag = Bag::open(&a.bag)?;
    let fixed_mount = a
        .body_from_camera
        .as_deref()
        .map(parse_pose)
        .transpose()
        .context("--body-from-camera")?;
    let inputs = Inputs::open(
        &bag,
        &aerograsp::mesh::object_name(&a.mesh),
        &InputOptions {
            topics: tp,
            given,
            body_frame: a.body_frame.clone(),
            camera_frame: a.camera_frame.clone(),
            world_frame: a.world_frame.clone(),
            body_from_camera: fixed_mount,
            max_gap: a.max_gap,
        },
    )?;
    for w in &inputs.warnings {
        warn(w);
    }
    let tp = &inputs.topics;
    let cam = inputs.camera;
    let max_gap = inputs.max_gap;
    let uav_mocap = &inputs.uav_mocap;
    let body_from_camera_at = |t: f64| inputs.body_from_camera_at(t);
    let (m, rep) = mesh::load(&a.mesh, Units::from(a.units))?;
    for w in &rep.warnings {
        warn(&format!("{}: {w}", a.mesh.display()));
    }
    let mut params = TrackerParams::default();
    params.icp.degenerate_ratio = a.hold_degenerate;
    params.icp.ray_scale = a.ray_scale;
    if !a.refine {
        params.refine = None;
    }
    // A distorted camera's images are remapped onto its pinhole twin before
    // anything looks at them: the cloud, the refinement's rendering and the
    // detector then share one pinhole camera.
    let undistorter = aerograsp::perception::undistort::Undistorter::new(&cam);
    let cam = undistorter.as_ref().map_or(cam, |u| u.camera());
    let mut tracker =
        Tracker::from_mesh(&m, cam, params).with_context(|| format!("{}", a.mesh.display()))?;
    let add_model: Vec<Point3<f64>> = tracker
        .model()
        .cloud
        .points
        .iter()
        .step_by(8) // 500 points: ADD-S and the --out cloud
        .map(|p| Point3::new(p[0] as f64, p[1] as f64, p[2] as f64))
        .collect();
    let truth_shifted = |t: f64, clock: f64| inputs.truth_shifted(t, clock);
    let given_clock = match a.time_offset.as_deref() {
        None | Some("auto") => 0.0,
        Some(v) => v
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| anyhow::anyhow!("--time-offset {v:?}: seconds, or auto"))?,
    };
    let truth_at = |t: f64| truth_shifted(t, given_clock);
    let depth_n = bag
        .topics()
        .iter()
        .find(|t| t.topic == tp.depth)
        .map_or(0, |t| t.count);
    let mut colors = image_stream(&bag, &tp.color)?.peekable();
    let depths = image_stream(&bag, &tp.depth)?;
    let (mut undecoded_depth, mut undecoded_color) = (0usize, 0usize);
    let mut colour_size_warned = false;
    let mut writer = match &a.out {
        Some(p) => {
            let mut w = BagWriter::create(p, WriteOptions::default())?;
            let pose_t = w.add_topic::<PoseStamped>("/object/pose", &Default::default())?;
            let tf_t = w.add_topic::<TfMessage>("/tf", &Default::default())?;
            let cloud_t = w.add_topic::<PointCloud2>("/object/model_cloud", &Default::default())?;
            Some((w, pose_t, tf_t, cloud_t))
        }
        None => None,
    };
    let pb = progress_bar(depth_n as u64, "replaying");
    let mut times = Times::default();
    let mut tally = Tally::default();
    let symmetry_axis = a.symmetry_axis.as_deref().map(parse_axis).transpose()?;
    let mut est_tum = vec![];
    let mut recs: Vec<FrameRec> = Vec::new();
    for d in depths {
        let t0 = Instant::now();
        let (dh, d) = d?;
        let stamp_ns = dh.stamp.to_nanos();
        let t = dh.stamp.to_secs();
        let d = match d {
            Ok(d) => d,
            Err(e) => {
                undecoded_depth += 1;
                if undecoded_depth == 1 {
                    warn(&format!(
                        "{}: {} at {stamp_ns} ns: {e} (such frames are counted and skipped)",
                        a.bag.display(),
                        tp.depth
                    ));
                }
                continue;
            }
        };
        // 16UC1 millimetres as they are; 32FC1 metres (Azure Kinect, many
        // ROS 2 pipelines) through depth_m.
        let depth_ctx = || format!("{}: {} at {stamp_ns} ns", a.bag.display(), tp.depth);
        let (mut depth_mm, mut depth_m) = if d.encoding == "32FC1" {
            (Vec::new(), d.depth_m().with_context(depth_ctx)?)
        } else {
            (d.depth_mm().with_context(depth_ctx)?, Vec::new())
        };
        if let Some(u) = &undistorter {
            let size = || {
                anyhow::anyhow!(
                    "{}: the image is {}x{}, the camera info {}x{}",
                    depth_ctx(),
                    d.width,
                    d.height,
                    cam.width,
                    cam.height
                )
            };
            if depth_m.is_empty() {
                depth_mm = u.depth(&depth_mm, 0).ok_or_else(size)?;
            } else {
                depth_m = u.depth(&depth_m, f32::NAN).ok_or_else(size)?;
            }
        }
        // The colour frame with the same stamp, if any.
        while colors
            .peek()
            .is_some_and(|c| c.as_ref().is_ok_and(|(h, _)| h.stamp.to_nanos() < stamp_ns))
        {
            colors.next();
        }
        let rgb: Option<Vec<u8>> = match colors.peek() {
            Some(Ok((h, c))) if h.stamp.to_nanos() == stamp_ns => match c {
                // Colour not registered to the depth (another size: the
                // RealSense SDK's own bags) is left out, said once.
                Ok(c) if (c.width, c.height) != (cam.width, cam.height) => {
                    if !colour_size_warned {
                        colour_size_warned = true;
                        warn(&format!(
                            "{}: {} is {}x{}, the depth's camera {}x{}: colour not registered to the depth is left out",
                            a.bag.display(),
                            tp.color,
                            c.width,
                            c.height,
                            cam.width,
                            cam.height
                        ));
                    }
                    None
                }
                Ok(c) => c.rgb8().ok().and_then(|v| {
                    let flat: Vec<u8> = v.into_iter().flatten().collect();
                    match &undistorter {
                        Some(u) => u.rgb(&flat),
                        None => Some(flat),
                    }
                }),
                Err(e) => {
                    undecoded_color += 1;
                    if undecoded_color == 1 {
                        warn(&format!(
                            "{}: {} at {stamp_ns} ns: {e} (such frames are tracked without colour)",
                            a.bag.display(),
                            tp.color
                        ));
                    }
                    None
                }
            },
            _ => None,
        };
        times.decode += t0.elapsed().as_secs_f64();
        let truth = truth_at(t);
        if a.init_from_mocap && tracker.needs_init() {
            if let Some(g) = truth {
                tracker.init(g);
            }
        }
        // The detector's best box of the class, if one is asked for.
        let mut hint = None;
        if let (Some(det), Some(rgb)) = (detector.as_mut(), rgb.as_ref()) {
            let t1 = Instant::now();
            let img = image::RgbImage::from_raw(cam.width, cam.height, rgb.clone()).with_context(
                || {
                    format!(
                        "{}: {} at {stamp_ns} ns: image size",
                        a.bag.display(),
                        tp.color
                    )
                },
            )?;
            let (dets, _) = det.detect(&img)?;
            hint = aerograsp::perception::pipeline::best_box(&dets, class);
            times.detect += t1.elapsed().as_secs_f64();
            tally.detector.frames_detector_missed += usize::from(hint.is_none());
        }
        let frame = RgbdFrame {
            t,
            depth: if depth_m.is_empty() {
                DepthImage::Millimetres(&depth_mm)
            } else {
                DepthImage::Metres(&depth_m)
            },
            rgb: rgb.as_deref(),
            world_from_camera: a
                .ego_motion
                .then(|| body_from_camera_at(t).map(|bc| held_pose(uav_mocap, t) * bc))
                .flatten(),
        };
        let out = tracker
            .step(&frame, hint)
            .with_context(|| format!("{}: frame at {stamp_ns} ns", a.bag.display()))?;
        times.stages.add(&out.times);
        let in_view = truth.is_some_and(|g| tracker.projected_box(&g).is_some());
        let rec = tally.record(t, &out, in_view, detector.is_some());
        let estimate = out.estimate;
        if let Some(e) = estimate {
            est_tum.push(TumPose { t, pose: e });
            if let Some((w, pose_t, tf_t, cloud_t)) = writer.as_mut() {
                let header = Header::new(stamp_ns, topics::CAMERA);
                w.write(
                    *pose_t,
                    stamp_ns,
                    &PoseStamped {
                        header: header.clone(),
                        pose: (&e).into(),
                    },
                )?;
                let tf = TfMessage {
                    transforms: vec![TransformStamped {
                        header,
                        child_frame_id: "object_estimate".into(),
                        transform: Transform::from(&e),
                    }],
                };
                w.write(*tf_t, stamp_ns, &tf)?;
                // The model at the estimate, camera frame (the ADD-S subsample).
                let pts: Vec<[f32; 3]> = add_model
                    .iter()
                    .map(|p| {
                        let q = e * p;
                        [q.x as f32, q.y as f32, q.z as f32]
                    })
                    .collect();
                let cloud =
                    PointCloud2::from_points(Header::new(stamp_ns, topics::CAMERA), &pts, None);
                w.write(*cloud_t, stamp_ns, &cloud)?;
            }
        }
        recs.push(rec);
        pb.inc(1);
    }
    pb.finish_and_clear();
    let (frames, tracked) = (tally.frames, tally.frames_tracked);
    let (lost_episodes, reacquired) = (tally.lost_episodes, tally.reacquisitions);
    let d = &tally.detector;
    let (det_box, det_fallback, det_ignored) =
        (d.frames_with_box, d.frames_fallback, d.boxes_ignored);
    if frames == 0 {
        bail!("{}: topic {} has no frames", a.bag.display(), tp.depth);
    }
    if detector.is_some() && det_box == 0 {
        // The object never detected: a failed check, not empty metrics.
        crate::output::check_failed(format!(
            "{}: the detector never found {} in {frames} frames ({})",
            a.bag.display(),
            class
                .and_then(|c| detector
                    .as_ref()
                    .and_then(|d| d.class_names().get(c).cloned()))
                .map_or("the object".to_string(), |n| format!("class {n:?}")),
            a.model
                .as_ref()
                .map_or(String::new(), |p| p.display().to_string())
        ));
        return Ok(Outcome::CheckFailed);
    }
    if let Some((w, ..)) = writer {
        w.finish()?;
    }
    // The mocap's clock and rigid-body offsets, from the track's own
    // measurements (unfiltered: no filter lag in them).
    let calibration = if a.time_offset.as_deref() == Some("auto") || a.calibrate_object {
        // Each counts along the motions its geometry fixed only.
        let measured = replay::calibration_samples(&recs);
        let opts = report::calibrate::CalibrateOptions {
            clock_range_s: (a.time_offset.as_deref() == Some("auto"))
                .then_some((-a.max_time_offset, a.max_time_offset)),
            clock_s: given_clock,
            object: a.calibrate_object,
            ..Default::default()
        };
        match report::calibrate::calibrate(&measured, |t| truth_shifted(t, 0.0), &opts) {
            Some(c) => Some(c),
            None => {
                crate::output::check_failed(format!(
                    "{}: cannot calibrate: {} measured frames have motion-capture truth over the whole clock range (at least {} needed)",
                    a.bag.display(),
                    measured.len(),
                    report::calibrate::MIN_FRAMES
                ));
                return Ok(Outcome::CheckFailed);
            }
        }
    } else {
        None
    };
    let clock = calibration.as_ref().map_or(given_clock, |c| c.clock_s);
    let marker_from_mesh = calibration
        .as_ref()
        .map_or(Isometry3::identity(), |c| c.marker_from_mesh);
    if let Some(c) = calibration.as_ref().filter(|_| a.calibrate_object) {
        for (kind, dirs) in [
            ("turn about", &c.undetermined_turns),
            ("slide along", &c.undetermined_slides),
        ] {
            for d in dirs {
                warn(&format!(
                    "{}: --calibrate-object: too few frames fix a {kind} the object's ({:.2}, {:.2}, {:.2}): that part of the offset is the plain mean of the track, not determined by it",
                    a.bag.display(),
                    d.x,
                    d.y,
                    d.z
                ));
            }
        }
    }
    let (scores, truth_tum) = replay::score(
        &recs,
        |t| truth_shifted(t, clock).map(|g| g * marker_from_mesh),
        &add_model,
        symmetry_axis.as_ref(),
    );
    if let Some(dir) = &a.tum {
        std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
        if !est_tum.is_empty() {
            tum::write(&dir.join("estimate.tum"), &est_tum)?;
        }
        if !truth_tum.is_empty() {
            tum::write(&dir.join("truth.tum"), &truth_tum)?;
        }
    }
    if let Some(dir) = &a.plot {
        std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
        plot(dir, &truth_tum, &est_tum)?;
    }
    let observability = replay::observability(
        &recs,
        if a.hold_degenerate > 0.0 {
            a.hold_degenerate
        } else {
            OBSERVABILITY_RATIO
        },
    );
    for m in observability
        .unfixed_motions
        .iter()
        .filter(|m| m.share >= 0.2)
    {
        let turn = m.kind == replay::MotionKind::Turn;
        warn(&format!(
            "{}: the geometry does not fix a {} the object's ({:.2}, {:.2}, {:.2}) in {:.0} % of the registered frames: the estimate can drift {} it (see \"observability\" in --json)",
            a.bag.display(),
            if turn { "turn about" } else { "slide along" },
            m.axis_object[0],
            m.axis_object[1],
            m.axis_object[2],
            100.0 * m.share,
            if turn { "about" } else { "along" },
        ));
    }
    let per = |x: f64| x * 1e3 / frames as f64;
    let st = &times.stages;
    let ms_total = per(times.decode + st.total());
    let scored = scores.frames_scored;
    let no_truth = scores.frames_without_truth;
    let rp = scores.rmse_position;
    if a.json {
        let mut out = json!({
            "bag": a.bag.display().to_string(),
            "mesh": a.mesh.display().to_string(),
            "frames_undecoded_depth": undecoded_depth,
            "frames_undecoded_color": undecoded_color,
            "init_from_mocap": a.init_from_mocap,
            "seed": if a.init_from_mocap { "mocap" } else { "detector_cold_start" },
            "cold_starts": tally.cold_start_s.len(),
            "cold_start_ms": Stats::of(&tally.cold_start_s).map(|s| json!({"mean": s.mean * 1e3, "max": s.max * 1e3})),
            "lock_delay_s": tally.lock_delay_s(),
            "max_gap_s": max_gap,
            "time_offset_s": clock,
            "calibration": calibration.as_ref().map(|c| {
                let mfm = c.marker_from_mesh.inverse();
                let q = mfm.rotation.quaternion();
                json!({
                    "time_offset_estimated": a.time_offset.as_deref() == Some("auto"),
                    "object_estimated": a.calibrate_object,
                    "mesh_from_marker": {
                        "t": [mfm.translation.x, mfm.translation.y, mfm.translation.z],
                        "q_xyzw": [q.i, q.j, q.k, q.w],
                        "translation_mm": mfm.translation.vector.norm() * 1e3,
                        "rotation_deg": mfm.rotation.angle().to_degrees(),
                    },
                    "residual_mm": c.residual_m * 1e3,
                    "frames": c.frames,
                    "undetermined_turns_object": c.undetermined_turns.iter().map(|v| [v.x, v.y, v.z]).collect::<Vec<_>>(),
                    "undetermined_slides_object": c.undetermined_slides.iter().map(|v| [v.x, v.y, v.z]).collect::<Vec<_>>(),
                })
            }),
            "topics": {
                "color": tp.color, "depth": tp.depth, "camera_info": tp.camera_info,
                "mocap_object": tp.mocap_object, "mocap_uav": tp.mocap_uav,
            },
            "frames_tf": {
                "body": inputs.body_frame, "camera": inputs.camera_frame, "static": inputs.tf_static_chain,
                "chain": inputs.tf_chain, "from": if inputs.fixed_mount.is_some() { "--body-from-camera" } else { "tf" },
            },
            "ego_motion": a.ego_motion,
            "hold_degenerate": a.hold_degenerate,
            "ray_scale": a.ray_scale,
            "undistorted": undistorter.is_some(),
            "refine": a.refine,
            "observability": serde_json::to_value(&observability)?,
            "detector": match (a.model.as_ref(), serde_json::to_value(&tally.detector)?) {
                (Some(p), serde_json::Value::Object(mut d)) => {
                    d.insert("model".into(), json!(p.display().to_string()));
                    d.insert("class".into(), json!(class));
                    serde_json::Value::Object(d)
                }
                _ => serde_json::Value::Null,
            },
            "ms_per_frame": {
                "decode": per(times.decode),
                "region": per(st.region),
                "cloud": per(st.cloud),
                "model": per(st.model),
                "icp": per(st.icp),
                "refine": per(st.refine),
                "filter": per(st.filter),
                "total": ms_total,
                "detector": per(times.detect),
            },
        });
        for part in [
            serde_json::to_value(&scores)?,
            serde_json::to_value(&tally)?,
        ] {
            if let (Some(o), serde_json::Value::Object(p)) = (out.as_object_mut(), part) {
                o.extend(p);
            }
        }
        print_json(&out)?;
    } else {
        outln!("frames     {frames} ({tracked} tracked, {scored} scored, {lost_episodes} lost episodes, {reacquired} re-acquired)");
        if detector.is_some() {
            outln!("detector   {det_box} frames on its box, {det_fallback} on the projected box ({det_ignored} boxes off the prediction ignored)");
        }
        let mm = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{:.2} mm", x * 1e3));
        outln!(
            "rmse       x {}  y {}  z {}  position {}",
            mm(scores.rmse_x),
            mm(scores.rmse_y),
            mm(scores.rmse_z),
            mm(rp)
        );
        let deg = |v: Option<f64>| v.map_or("-".into(), |x| format!("{x:.3}"));
        outln!(
            "rotation   {} deg rmse, ADD-S {}",
            deg(scores.rmse_rotation_deg),
            mm(scores.add_s)
        );
        if symmetry_axis.is_some() {
            outln!(
                "symmetric  axis direction {} deg rmse, axis point {} rmse",
                deg(scores.rmse_rotation_symmetric_deg),
                mm(scores.rmse_position_axis_point)
            );
        }
        outln!(
            "ms/frame   decode {:.2} region {:.2} cloud {:.2} model {:.2} icp {:.2} refine {:.2} filter {:.2} total {:.2}",
            per(times.decode),
            per(st.region),
            per(st.cloud),
            per(st.model),
            per(st.icp),
            per(st.refine),
            per(st.filter),
            ms_total
        );
        if detector.is_some() {
            outln!(
                "detector   {:.2} ms/frame (not in the total)",
                per(times.detect)
            );
        }
    }
    if scored == 0 {
        // Never a silent success with empty metrics.
        crate::output::check_failed(format!(
            "{}: no frame could be scored: {frames} frames, {no_truth} without motion-capture truth within --max-gap {max_gap} s, {tracked} tracked",
            a.bag.display()
        ));
        return Ok(Outcome::CheckFailed);
    }
    Ok(Outcome::Success)
}

/// The pose at `t` from sorted samples: interpolated inside their span
/// (across any gap), the first or last one outside it.
fn held_pose(samples: &[TumPose], t: f64) -> Isometry3<f64> {
    tum::interpolate_clamped(samples, t).unwrap_or_else(Isometry3::identity)
}

/// `x,y,z,qx,qy,qz,qw`: a pose (the quaternion normalised; a zero one is
/// an error).
fn parse_pose(s: &str) -> anyhow::Result<Isometry3<f64>> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("{s:?}: expected seven numbers x,y,z,qx,qy,qz,qw"))?;
    if v.len() != 7 || !v.iter().all(|x| x.is_finite()) {
        bail!("{s:?}: expected seven finite numbers x,y,z,qx,qy,qz,qw");
    }
    let q = nalgebra::Quaternion::new(v[6], v[3], v[4], v[5]);
    if q.norm() < 1e-9 {
        bail!("{s:?}: the quaternion is zero");
    }
    Ok(Isometry3::from_parts(
        nalgebra::Translation3::new(v[0], v[1], v[2]),
        nalgebra::UnitQuaternion::from_quaternion(q),
    ))
}

/// `--symmetry-axis [PX,PY,PZ,]DX,DY,DZ` (object frame): a point on the
/// axis (default the origin) and its direction, normalised.
fn parse_axis(s: &str) -> anyhow::Result<(Point3<f64>, Vector3<f64>)> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .ok()
        .filter(|v: &Vec<f64>| v.iter().all(|x| x.is_finite()))
        .ok_or_else(|| {
            anyhow::anyhow!("--symmetry-axis {s:?}: expected DX,DY,DZ or PX,PY,PZ,DX,DY,DZ")
        })?;
    let (p, d) = match v.as_slice() {
        [x, y, z] => (Point3::origin(), Vector3::new(*x, *y, *z)),
        [px, py, pz, x, y, z] => (Point3::new(*px, *py, *pz), Vector3::new(*x, *y, *z)),
        _ => {
            bail!("--symmetry-axis {s:?}: expected DX,DY,DZ or PX,PY,PZ,DX,DY,DZ (3 or 6 numbers)")
        }
    };
    let d = d
        .try_normalize(1e-12)
        .ok_or_else(|| anyhow::anyhow!("--symmetry-axis {s:?}: the direction is zero"))?;
    Ok((p, d))
}

/// A series of 2-D points.
type Series = Vec<(f64, f64)>;

/// Draw series (black truth, red estimate) into `area`, each axis scaled to
/// the data with a 5 % margin, a light frame around it.
fn draw_series<DB: plotters::prelude::DrawingBackend>(
    area: &plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    truth: &Series,
    est: &Series,
    equal: bool,
) -> anyhow::Result<()> {
    use plotters::prelude::*;
    let e =
        |e: plotters::drawing::DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("plot: {e}");
    let (w, h) = area.dim_in_pixel();
    let all = truth.iter().chain(est);
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in all {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if x0 > x1 {
        return Ok(());
    }
    let (mut sx, mut sy) = ((x1 - x0).max(1e-3), (y1 - y0).max(1e-3));
    if equal {
        let k = sx.max(sy);
        x0 -= (k - sx) / 2.0;
        y0 -= (k - sy) / 2.0;
        sx = k;
        sy = k;
    }
    let (x0, y0, sx, sy) = (x0 - 0.05 * sx, y0 - 0.05 * sy, 1.1 * sx, 1.1 * sy);
    let px = |x: f64, y: f64| -> (i32, i32) {
        (
            (5.0 + (x - x0) / sx * (w as f64 - 10.0)) as i32,
            (5.0 + (1.0 - (y - y0) / sy) * (h as f64 - 10.0)) as i32,
        )
    };
    area.draw(&Rectangle::new(
        [(2, 2), (w as i32 - 3, h as i32 - 3)],
        RGBColor(200, 200, 200).stroke_width(1),
    ))
    .map_err(e)?;
    for (series, col) in [(truth, BLACK), (est, RGBColor(220, 40, 30))] {
        let pts: Vec<(i32, i32)> = series.iter().map(|&(x, y)| px(x, y)).collect();
        area.draw(&PathElement::new(pts, col.stroke_width(2)))
            .map_err(e)?;
    }
    Ok(())
}

/// axes.png and trajectory.png (see `--plot`).
fn plot(dir: &std::path::Path, truth: &[TumPose], est: &[TumPose]) -> anyhow::Result<()> {
    use plotters::prelude::*;
    let t0 = truth.first().or(est.first()).map_or(0.0, |p| p.t);
    let axis = |v: &[TumPose], k: usize| -> Series {
        v.iter()
            .map(|p| (p.t - t0, p.pose.translation.vector[k]))
            .collect()
    };
    let path = dir.join("axes.png");
    let (w, h) = (1200u32, 900u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let e = |e: plotters::drawing::DrawingAreaErrorKind<_>| {
            anyhow::anyhow!("{}: {e}", path.display())
        };
        root.fill(&WHITE).map_err(e)?;
        for (k, area) in root.split_evenly((3, 1)).iter().enumerate() {
            draw_series(area, &axis(truth, k), &axis(est, k), false)?;
        }
        root.present().map_err(e)?;
    }
    crate::output::save_png(&path, w, h, buf)?;
    let plane = |v: &[TumPose], a: usize, b: usize, flip: f64| -> Series {
        v.iter()
            .map(|p| {
                let t = p.pose.translation.vector;
                (t[a], flip * t[b])
            })
            .collect()
    };
    let path = dir.join("trajectory.png");
    let (w, h) = (1400u32, 700u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let e = |e: plotters::drawing::DrawingAreaErrorKind<_>| {
            anyhow::anyhow!("{}: {e}", path.display())
        };
        root.fill(&WHITE).map_err(e)?;
        let (left, right) = root.split_horizontally(700);
        // Top view: x right, z (depth) up. Side view: z right, y down (so -y up).
        draw_series(
            &left,
            &plane(truth, 0, 2, 1.0),
            &plane(est, 0, 2, 1.0),
            true,
        )?;
        draw_series(
            &right,
            &plane(truth, 2, 1, -1.0),
            &plane(est, 2, 1, -1.0),
            true,
        )?;
        root.present().map_err(e)?;
    }
    crate::output::save_png(&path, w, h, buf)
}
