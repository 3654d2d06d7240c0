//! A live RGB-D source (issue 24, item 3): the frames of an MCAP file that
//! is still being written (`ros2 bag record` of the camera driver's topics,
//! tailed live), decoded on their own thread as they land. No maintained
//! librealsense crate builds here and no zenoh/ROS 2 bridge crate serves
//! rmw_zenoh's key format, so the growing file is the live interface: a
//! recorder writes it, this reads it a few milliseconds behind.
//!
//! The tail reads the file's records with mcap's sans-io linear reader:
//! when the reader asks for more bytes than the file holds yet, it waits
//! (5 ms steps) instead of ending, until the file's footer, or nothing new
//! for `idle_timeout_s` (a recorder that stopped without closing it). Depth (sensor_msgs/Image, 16UC1 mm or 32FC1
//! m), colour (rgb8/bgr8, registered to the depth) and camera info are
//! paired by header stamp; a frame is handed on once its depth and, when a
//! colour topic is given, its colour have both arrived.
//!
//! Owns: tailing, decoding and pairing. Does not own what a frame becomes
//! (`flight::live`, the perception chain).

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{self, Receiver, Sender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader};

use crate::camera::DepthBuffer;
use crate::recording::msgs::{CameraInfo as CameraInfoMsg, Image, RosMessage};

/// The topics to read.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveTopics {
    /// Depth images.
    pub depth: String,
    /// Colour images registered to the depth, if wanted.
    pub color: Option<String>,
    /// The depth camera's calibration.
    pub camera_info: String,
}

/// One decoded RGB-D frame.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveFrame {
    /// Header stamp (s).
    pub stamp_s: f64,
    /// Columns, rows.
    pub size: (u32, u32),
    /// Depth.
    pub depth: DepthBuffer,
    /// rgb8 rows, when a colour topic is read.
    pub rgb: Option<Vec<u8>>,
    /// When the tail handed it on.
    pub received: Instant,
}

/// Why the file could not be tailed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LiveError {
    /// The file is not there.
    #[error("{path}: cannot open the live recording: {problem}")]
    Open {
        /// The file.
        path: PathBuf,
        /// Why.
        problem: String,
    },
}

/// What the thread saw.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct TailStats {
    /// Frames handed on.
    pub frames: u64,
    /// Messages on the topics that did not decode.
    pub undecoded: u64,
    /// Why the tail ended, once it has.
    pub ended: Option<String>,
}

/// A growing MCAP file, read as it grows.
pub struct McapTail {
    rx: Receiver<LiveFrame>,
    camera: Arc<Mutex<Option<crate::camera::CameraInfo>>>,
    stats: Arc<Mutex<TailStats>>,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl McapTail {
    /// Start tailing `path` (it must exist; it may still be empty or short).
    pub fn open(
        path: &Path,
        topics: LiveTopics,
        idle_timeout_s: f64,
    ) -> Result<McapTail, LiveError> {
        let file = std::fs::File::open(path).map_err(|e| LiveError::Open {
            path: path.to_path_buf(),
            problem: e.to_string(),
        })?;
        let (tx, rx) = mpsc::channel();
        let camera = Arc::new(Mutex::new(None));
        let stats = Arc::new(Mutex::new(TailStats::default()));
        let (c, s) = (Arc::clone(&camera), Arc::clone(&stats));
        std::thread::spawn(move || {
            let why = tail(file, &topics, idle_timeout_s, &tx, &c, &s);
            lock(&s).ended = Some(why);
        });
        Ok(McapTail { rx, camera, stats })
    }

    /// The next frame, if one has landed.
    pub fn try_next(&self) -> Option<LiveFrame> {
        self.rx.try_recv().ok()
    }

    /// The camera, once its calibration has landed.
    pub fn camera(&self) -> Option<crate::camera::CameraInfo> {
        *lock(&self.camera)
    }

    /// What the tail saw so far.
    pub fn stats(&self) -> TailStats {
        lock(&self.stats).clone()
    }
}

#[derive(Default)]
struct Pending {
    depth: Option<(u32, u32, DepthBuffer)>,
    rgb: Option<Vec<u8>>,
}

fn decode_depth(im: &Image) -> Option<(u32, u32, DepthBuffer)> {
    let d = match im.encoding.as_str() {
        "32FC1" => DepthBuffer::Metres(im.depth_m().ok()?),
        _ => DepthBuffer::Millimetres(im.depth_mm().ok()?),
    };
    Some((im.width, im.height, d))
}

fn decode_rgb(im: &Image) -> Option<Vec<u8>> {
    Some(im.rgb8().ok()?.into_iter().flatten().collect())
}

/// The tail's loop; returns why it ended.
fn tail(
    mut file: std::fs::File,
    topics: &LiveTopics,
    idle_timeout_s: f64,
    tx: &Sender<LiveFrame>,
    camera: &Mutex<Option<crate::camera::CameraInfo>>,
    stats: &Mutex<TailStats>,
) -> String {
    let mut reader = LinearReader::new();
    let mut channels: BTreeMap<u16, String> = BTreeMap::new();
    let mut pending: BTreeMap<u64, Pending> = BTreeMap::new();
    let mut last_growth = Instant::now();
    let mut total = 0u64;
    while let Some(event) = reader.next_event() {
        let event = match event {
            Ok(e) => e,
            Err(e) => return format!("the recording is not MCAP, or broken: {e}"),
        };
        match event {
            LinearReadEvent::ReadRequest(need) => {
                let n = match file.read(reader.insert(need)) {
                    Ok(n) => n,
                    Err(e) => return format!("read failed: {e}"),
                };
                if n > 0 {
                    total += n as u64;
                    last_growth = Instant::now();
                    reader.notify_read(n);
                    continue;
                }
                if last_growth.elapsed().as_secs_f64() > idle_timeout_s {
                    return match total {
                        0 => format!("nothing was written to it in {idle_timeout_s:.1} s"),
                        n => format!(
                            "nothing new for {idle_timeout_s:.1} s after {n} bytes (the recorder stopped)"
                        ),
                    };
                }
                // Not written yet: wait for the recorder (the reader asks
                // again; telling it 0 bytes would mean the end).
                std::thread::sleep(Duration::from_millis(5));
            }
            LinearReadEvent::Record { opcode, data } => {
                let Ok(rec) = mcap::parse_record(opcode, data) else {
                    continue;
                };
                match rec {
                    Record::Channel(ch) => {
                        channels.insert(ch.id, ch.topic.clone());
                    }
                    Record::Message { header, data } => {
                        let Some(topic) = channels.get(&header.channel_id) else {
                            continue;
                        };
                        if *topic == topics.camera_info {
                            if let Ok(m) = CameraInfoMsg::decode(&data) {
                                let (c, _) = m.camera();
                                if c.check().is_ok() {
                                    *lock(camera) = Some(c);
                                }
                            }
                            continue;
                        }
                        let is_depth = *topic == topics.depth;
                        let is_color = topics.color.as_deref() == Some(topic.as_str());
                        if !(is_depth || is_color) {
                            continue;
                        }
                        let Ok(im) = Image::decode(&data) else {
                            lock(stats).undecoded += 1;
                            continue;
                        };
                        let ns = im.header.stamp.to_secs();
                        let key = (ns * 1e9).round() as u64;
                        let slot = pending.entry(key).or_default();
                        let ok = if is_depth {
                            slot.depth = decode_depth(&im);
                            slot.depth.is_some()
                        } else {
                            slot.rgb = decode_rgb(&im);
                            slot.rgb.is_some()
                        };
                        if !ok {
                            lock(stats).undecoded += 1;
                        }
                        let ready =
                            slot.depth.is_some() && (topics.color.is_none() || slot.rgb.is_some());
                        if ready {
                            if let Some(p) = pending.remove(&key) {
                                // Older, unpaired halves will never be completed.
                                pending.retain(|k, _| *k > key);
                                let Some((w, h, depth)) = p.depth else {
                                    continue;
                                };
                                let frame = LiveFrame {
                                    stamp_s: ns,
                                    size: (w, h),
                                    depth,
                                    rgb: p.rgb,
                                    received: Instant::now(),
                                };
                                lock(stats).frames += 1;
                                if tx.send(frame).is_err() {
                                    return "the reader went away".into();
                                }
                            }
                        }
                    }
                    Record::Footer(_) => return "the recording ended (footer)".into(),
                    _ => {}
                }
            }
        }
    }
    "the recording ended".into()
}
