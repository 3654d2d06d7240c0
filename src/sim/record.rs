//! A whole simulated sequence into a ROS 2 MCAP recording: camera frames at
//! `camera_hz` (colour, depth, camera info), motion capture of the object
//! and the UAV body at `mocap_hz`, and the static body-to-camera TF. The
//! topic names are `recording::topics`. Frames are rendered in parallel
//! batches and written in time order; every draw comes from a seeded
//! stream, so the file does not depend on the number of threads.
//!
//! Owns the sequencing only: the file is written (atomically) by
//! `recording::BagWriter`; a sequence in which the object never appears is
//! an error and leaves no file.

use std::path::Path;

use nalgebra::Isometry3;
use rayon::prelude::*;

use super::motion::mocap_noise;
use super::rng::stream;
use super::{Scene, SimError};
use crate::recording::msgs::{
    CameraInfo, Header, Image, Pose, PoseStamped, RegionOfInterest, RosMessage, TfMessage,
    TransformStamped,
};
use crate::recording::{latched_qos, topics, BagWriter, TopicId, WriteOptions};

const MOCAP_STREAM: u64 = 3;
const DROP_STREAM: u64 = 4;

/// Length, rates and clock of a recorded sequence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecordConfig {
    /// Seconds of simulated time.
    pub duration_s: f64,
    /// Camera frame rate (Hz).
    pub camera_hz: f64,
    /// Motion-capture rate (Hz).
    pub mocap_hz: f64,
    /// Stamp of t = 0 (ns since the Unix epoch).
    pub start_ns: u64,
    /// Motion-capture position noise per axis (m).
    pub mocap_position_sigma_m: f64,
    /// Motion-capture rotation noise per axis (rad).
    pub mocap_rotation_sigma_rad: f64,
    /// Fraction of camera frames dropped (0 <= f < 1): a dropped frame is
    /// not written at all (no colour, depth or camera info); the others keep
    /// their true stamps. Which ones is drawn from the scene's seed.
    pub drop_fraction: f64,
    /// How the file is written.
    pub write: WriteOptions,
}

impl Default for RecordConfig {
    /// 10 s at 30 Hz with motion capture at 120 Hz (0.2 mm and 0.05 degrees
    /// of noise, a marker-based system's figures), starting at
    /// 2023-11-14T22:13:20Z (1.7e9 s), uncompressed chunks.
    fn default() -> Self {
        RecordConfig {
            duration_s: 10.0,
            camera_hz: 30.0,
            mocap_hz: 120.0,
            start_ns: 1_700_000_000_000_000_000,
            mocap_position_sigma_m: 0.0002,
            mocap_rotation_sigma_rad: 0.05f64.to_radians(),
            drop_fraction: 0.0,
            write: WriteOptions::default(),
        }
    }
}

impl RecordConfig {
    /// Camera frames: round(duration * camera_hz), at t = k / camera_hz.
    pub fn frames(&self) -> u64 {
        (self.duration_s * self.camera_hz).round() as u64
    }
    /// Mocap samples: round(duration * mocap_hz), at t = k / mocap_hz.
    pub fn mocap_samples(&self) -> u64 {
        (self.duration_s * self.mocap_hz).round() as u64
    }
    /// Whether camera frame `k` is dropped for a scene seeded with `seed`
    /// (a draw per frame from its own stream: the same frames on any
    /// number of threads).
    pub fn dropped(&self, seed: u64, k: u64) -> bool {
        self.drop_fraction > 0.0 && stream(seed, DROP_STREAM, k).uniform() < self.drop_fraction
    }
    fn ns(&self, t: f64) -> u64 {
        self.start_ns + (t * 1e9).round() as u64
    }
    fn check(&self) -> Result<(), SimError> {
        let bad = |m: String| Err(SimError::Config(m));
        if !(self.duration_s.is_finite() && self.duration_s > 0.0 && self.duration_s <= 86_400.0) {
            return bad(format!(
                "duration {} s must be in (0, 86400]",
                self.duration_s
            ));
        }
        if !(self.camera_hz.is_finite()
            && self.camera_hz > 0.0
            && self.mocap_hz.is_finite()
            && self.mocap_hz > 0.0)
        {
            return bad("camera and mocap rates must be positive".into());
        }
        if !(self.drop_fraction.is_finite() && (0.0..1.0).contains(&self.drop_fraction)) {
            return bad(format!(
                "drop fraction {} must be in [0, 1)",
                self.drop_fraction
            ));
        }
        if self.frames() == 0 {
            return bad(format!(
                "duration {} s holds no camera frame at {} Hz",
                self.duration_s, self.camera_hz
            ));
        }
        Ok(())
    }
}

/// What [`record`] wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordSummary {
    /// Camera frames written.
    pub frames: u64,
    /// Camera frames dropped (`RecordConfig::drop_fraction`), not written.
    pub frames_dropped: u64,
    /// Written frames in which no pixel sees the object.
    pub frames_without_object: u64,
    /// Motion-capture samples (per tracked body).
    pub mocap_samples: u64,
    /// Messages in the file.
    pub messages: u64,
    /// File size.
    pub bytes: u64,
}

/// The CameraInfo of the scene's camera (plumb_bob, no distortion).
pub fn camera_info(scene: &Scene, header: Header) -> CameraInfo {
    let i = &scene.intrinsics;
    CameraInfo {
        header,
        height: i.height,
        width: i.width,
        distortion_model: "plumb_bob".into(),
        d: vec![0.0; 5],
        k: i.k(),
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [
            i.fx, 0.0, i.cx, 0.0, 0.0, i.fy, i.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
        binning_x: 0,
        binning_y: 0,
        roi: RegionOfInterest::default(),
    }
}

/// A world-frame PoseStamped at `ns`.
pub(crate) fn pose_msg(ns: u64, pose: &Isometry3<f64>) -> PoseStamped {
    PoseStamped {
        header: Header::new(ns, topics::WORLD),
        pose: Pose::from(pose),
    }
}

/// Simulate the sequence and write it to `out`; `progress(done, total)` is
/// called after each batch of frames.
pub fn record(
    scene: &Scene,
    cfg: &RecordConfig,
    out: &Path,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<RecordSummary, SimError> {
    cfg.check()?;
    let frames = cfg.frames();
    let mocap = cfg.mocap_samples();
    let mut w = BagWriter::create(out, cfg.write)?;
    let none = Default::default();
    let t_color = w.add_topic::<Image>(topics::COLOR, &none)?;
    let t_depth = w.add_topic::<Image>(topics::DEPTH, &none)?;
    let t_info = w.add_topic::<CameraInfo>(topics::CAMERA_INFO, &none)?;
    let t_obj = w.add_topic::<PoseStamped>(topics::MOCAP_OBJECT, &none)?;
    let t_uav = w.add_topic::<PoseStamped>(topics::MOCAP_UAV, &none)?;
    let t_tf = w.add_topic::<TfMessage>(topics::TF_STATIC, &latched_qos())?;

    let t0 = cfg.start_ns;
    w.write(
        t_tf,
        t0,
        &TfMessage {
            transforms: vec![TransformStamped {
                header: Header::new(t0, topics::BODY),
                child_frame_id: topics::CAMERA.into(),
                transform: (&scene.body_from_camera).into(),
            }],
        },
    )?;

    // The writer thread owns the file: it writes the motion capture up to
    // each frame's time, then the frame, while this thread renders the next
    // batch (and the disk syncs overlap the rendering).
    let batch = (rayon::current_num_threads() * 2).max(4) as u64;
    let (tx, rx) = std::sync::mpsc::sync_channel::<(u64, Vec<u8>, Vec<u8>)>(batch as usize * 2);
    let ids = Ids {
        color: t_color,
        depth: t_depth,
        info: t_info,
        obj: t_obj,
        uav: t_uav,
    };
    let (written, without_object) = std::thread::scope(|s| {
        let handle = s.spawn(move || write_stream(w, rx, scene, cfg, &ids));
        let mut without_object = 0u64;
        let mut k0 = 0u64;
        'render: while k0 < frames {
            let k1 = (k0 + batch).min(frames);
            let rendered: Vec<(u64, Vec<u8>, Vec<u8>, usize)> = (k0..k1)
                .into_par_iter()
                .filter(|&k| !cfg.dropped(scene.seed, k))
                .map(|k| {
                    let t = k as f64 / cfg.camera_hz;
                    let f = scene.frame(t, k);
                    let header = Header::new(cfg.ns(t), topics::CAMERA);
                    let (wd, ht) = (scene.intrinsics.width, scene.intrinsics.height);
                    let color = Image::from_rgb8(header.clone(), wd, ht, f.rgb).encode();
                    let depth = Image::from_depth_mm(header, wd, ht, &f.depth_mm).encode();
                    (k, color, depth, f.object_pixels)
                })
                .collect();
            for (k, color, depth, object_pixels) in rendered {
                if object_pixels == 0 {
                    without_object += 1;
                }
                if tx.send((k, color, depth)).is_err() {
                    break 'render; // the writer failed: its error is returned below
                }
            }
            progress(k1, frames);
            k0 = k1;
        }
        drop(tx);
        let written = handle
            .join()
            // ok: a panic in the writer thread is re-raised here, not turned into an error
            .unwrap_or_else(|p| std::panic::resume_unwind(p));
        (written, without_object)
    });
    let w = written?;
    let dropped = (0..frames).filter(|&k| cfg.dropped(scene.seed, k)).count() as u64;
    if without_object == frames - dropped {
        return Err(SimError::NeverVisible { frames });
    }
    let s = w.finish()?;
    Ok(RecordSummary {
        frames: frames - dropped,
        frames_dropped: dropped,
        frames_without_object: without_object,
        mocap_samples: mocap,
        messages: s.messages,
        bytes: s.bytes,
    })
}

/// The recording's topics.
struct Ids {
    color: TopicId<Image>,
    depth: TopicId<Image>,
    info: TopicId<CameraInfo>,
    obj: TopicId<PoseStamped>,
    uav: TopicId<PoseStamped>,
}

/// The writer thread: the motion capture up to each frame's time, then the
/// frame's camera info and images (as `rx` hands them over, encoded), then
/// the rest of the motion capture.
fn write_stream(
    mut w: BagWriter,
    rx: std::sync::mpsc::Receiver<(u64, Vec<u8>, Vec<u8>)>,
    scene: &Scene,
    cfg: &RecordConfig,
    ids: &Ids,
) -> Result<BagWriter, SimError> {
    let mocap = cfg.mocap_samples();
    let mut rng = stream(scene.seed, MOCAP_STREAM, 0);
    let mut next_mocap = 0u64;
    let mut mocap_until = |w: &mut BagWriter, t_end: f64| -> Result<(), SimError> {
        while next_mocap < mocap {
            let t = next_mocap as f64 / cfg.mocap_hz;
            if t > t_end {
                break;
            }
            let ns = cfg.ns(t);
            let obj = mocap_noise(
                &scene.object.world_from_object(t),
                cfg.mocap_position_sigma_m,
                cfg.mocap_rotation_sigma_rad,
                &mut rng,
            );
            let uav = mocap_noise(
                &scene.hover.world_from_body(t),
                cfg.mocap_position_sigma_m,
                cfg.mocap_rotation_sigma_rad,
                &mut rng,
            );
            w.write(ids.obj, ns, &pose_msg(ns, &obj))?;
            w.write(ids.uav, ns, &pose_msg(ns, &uav))?;
            next_mocap += 1;
        }
        Ok(())
    };
    for (k, color, depth) in rx {
        let t = k as f64 / cfg.camera_hz;
        mocap_until(&mut w, t)?;
        let ns = cfg.ns(t);
        w.write(
            ids.info,
            ns,
            &camera_info(scene, Header::new(ns, topics::CAMERA)),
        )?;
        w.write_encoded(ids.color, ns, &color)?;
        w.write_encoded(ids.depth, ns, &depth)?;
    }
    mocap_until(&mut w, f64::INFINITY)?;
    Ok(w)
}
