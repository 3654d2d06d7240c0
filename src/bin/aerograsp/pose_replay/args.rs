//! The command line of `pose-replay` and the parsing of its values
//! (`--topics`, `--body-from-camera`, `--symmetry-axis`).

use std::path::PathBuf;

use anyhow::{bail, Context};
use nalgebra::{Isometry3, Point3, Vector3};

use crate::common::UnitsArg;

#[derive(clap::Args)]
pub struct Args {
    /// The recording (.mcap, ROS 2).
    pub(super) bag: PathBuf,
    /// Object mesh (.obj, .stl, .ply), the one the bag shows.
    #[arg(long)]
    pub(super) mesh: PathBuf,
    /// Units of the mesh coordinates.
    #[arg(long, value_enum, default_value_t = UnitsArg::M)]
    pub(super) units: UnitsArg,
    /// Topic overrides, KEY=TOPIC comma-separated; keys: color, depth,
    /// camera_info, mocap_object, mocap_uav, tf_static, tf. Defaults:
    /// sim-record's, and colour, depth and camera info found by type and
    /// driver naming. The motion capture may be PoseStamped,
    /// TransformStamped or Odometry, or `TOPIC#NAME`: rigid body NAME of a
    /// mocap4r2_msgs/RigidBodies topic, or TF frame NAME of a TF topic
    /// (e.g. `mocap_uav=/tf#kinect`).
    #[arg(long, value_name = "KEY=TOPIC,...")]
    pub(super) topics: Option<String>,
    /// The TF frame the UAV's motion capture tracks (default: `body` when
    /// the TF tree has it, else the root of the camera frame's tree, e.g.
    /// realsense-ros's `base_link` or `camera_link`).
    #[arg(long, value_name = "FRAME")]
    pub(super) body_frame: Option<String>,
    /// The camera's optical frame (default: the depth image's
    /// `header.frame_id`).
    #[arg(long, value_name = "FRAME")]
    pub(super) camera_frame: Option<String>,
    /// The motion capture's world frame, for motion capture given as TF
    /// (`--topics mocap_object=/tf#FRAME`): the frame the poses are taken
    /// in (default: the root of the tracked frame's TF tree).
    #[arg(long, value_name = "FRAME")]
    pub(super) world_frame: Option<String>,
    /// The camera's optical frame in the UAV's mocap body frame, for a
    /// recording with no TF between them: `x,y,z,qx,qy,qz,qw` (metres,
    /// quaternion). Overrides the TF tree.
    #[arg(long, value_name = "X,Y,Z,QX,QY,QZ,QW", allow_negative_numbers = true)]
    pub(super) body_from_camera: Option<String>,
    /// Seed the first frame (and re-acquisition after Lost) from the
    /// motion-capture truth, to score the tracker alone. Off by default:
    /// a track starts from the detector's box (`--model`) by a cold start
    /// (multi-hypothesis ICP, no initial pose), and the truth only scores.
    #[arg(long, default_value_t = false, action = clap::ArgAction::Set, value_name = "BOOL")]
    pub(super) init_from_mocap: bool,
    /// Give the tracker the camera's pose from the UAV's motion capture (and
    /// the mount's TF), so its filter runs in the world frame and the UAV's
    /// sway is not taken for object motion. Off by default.
    #[arg(long)]
    pub(super) ego_motion: bool,
    /// Largest motion-capture gap (s) bridged by interpolation (default:
    /// 1.5 times the slower mocap stream's median sample interval, at
    /// least 0.05 s: 0.05 s for 100 Hz mocap, 0.15 s for 10 Hz).
    #[arg(long, value_name = "S")]
    pub(super) max_gap: Option<f64>,
    /// Write estimate.tum and truth.tum (camera_from_object) here.
    #[arg(long, value_name = "DIR")]
    pub(super) tum: Option<PathBuf>,
    /// Write the estimate as a ROS 2 MCAP (PoseStamped + TF).
    #[arg(long, value_name = "OUT.mcap")]
    pub(super) out: Option<PathBuf>,
    /// Write axes.png (x, y, z of `camera_from_object` over time, truth
    /// black, estimate red; figure 12) and trajectory.png (camera-frame
    /// x-z top view and z-y side view; figure 13a) here. No text.
    #[arg(long, value_name = "DIR")]
    pub(super) plot: Option<PathBuf>,
    /// Detector model: its best box (of `--class`) is the region; when it
    /// finds none, the projected predicted pose's box is (tract backend, or
    /// ort when ORT_DYLIB_PATH names an ONNX Runtime library).
    #[arg(long, value_name = "M.onnx")]
    pub(super) model: Option<PathBuf>,
    /// The detector class that is the object: a name from the model's
    /// class list or an index (default: the mesh's name, its file stem or,
    /// for `textured.obj` / `model.obj`, its folder; exit 2 when the model
    /// has no such class).
    #[arg(long, value_name = "NAME|ID")]
    pub(super) class: Option<String>,
    /// The object's axis of rotational symmetry (object frame; a point on
    /// it, default the origin, and its direction): also report the angle
    /// between true and estimated axis and the position error of the axis
    /// point, the errors a turn about the axis cannot change. The plain
    /// rotation and position RMSEs are reported as before.
    #[arg(long, value_name = "[PX,PY,PZ,]DX,DY,DZ")]
    pub(super) symmetry_axis: Option<String>,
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
        default_value_t = aerograsp::replay::run::DEFAULT_HOLD_DEGENERATE,
        allow_negative_numbers = true
    )]
    pub(super) hold_degenerate: f64,
    /// ICP correspondences in a metric that counts distance along the
    /// camera's line of sight times S (1: Euclidean). The stereo depth
    /// error is along the rays and, beyond about 1.5 m, larger than the
    /// model's detail: the drill at 2 m under a 5 cm sway is at 4.14 mm /
    /// 1.23 deg with 0.5 and 4.99 mm / 2.05 deg with 1 (see BENCHMARKS.md).
    #[arg(
        long,
        value_name = "S",
        default_value_t = aerograsp::perception::tracker::TrackerParams::default().icp.ray_scale,
        allow_negative_numbers = true
    )]
    pub(super) ray_scale: f64,
    /// Refine each registration against the depth image with the mesh
    /// rendered at it: each pixel's depth against the rendered depth along
    /// the same ray, and the rendered outline against the measured
    /// silhouette (the object's edge pixels, which the D435 leaves without
    /// depth, taken into account). Far away this is what fixes a small
    /// object across the line of sight: the mug at 2.5 m under a 5 cm sway
    /// is at 9.23 mm / 6.22 deg without it (see BENCHMARKS.md).
    #[arg(long, value_name = "BOOL", default_value_t = true, action = clap::ArgAction::Set)]
    pub(super) refine: bool,
    /// The motion capture's clock minus the camera's, in seconds: a number,
    /// or `auto` to estimate it from the track (the offset under which the
    /// tracked motion best agrees with the mocap motion, searched within
    /// --max-time-offset; with --calibrate-object, jointly). Default 0.
    #[arg(long, value_name = "S|auto", allow_negative_numbers = true)]
    pub(super) time_offset: Option<String>,
    /// The widest clock offset `--time-offset auto` searches (s, either way).
    #[arg(long, value_name = "S", default_value_t = 0.3)]
    pub(super) max_time_offset: f64,
    /// Estimate the constant offset between the mocap rigid body and the
    /// mesh's frame from the track (`marker_from_mesh`, hand-eye style), and
    /// score against the truth corrected by it. Reported in the JSON.
    #[arg(long)]
    pub(super) calibrate_object: bool,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub(super) json: bool,
}

/// `x,y,z,qx,qy,qz,qw`: a pose (the quaternion normalised; a zero one is
/// an error).
pub(super) fn parse_pose(s: &str) -> anyhow::Result<Isometry3<f64>> {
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
pub(super) fn parse_axis(s: &str) -> anyhow::Result<(Point3<f64>, Vector3<f64>)> {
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
