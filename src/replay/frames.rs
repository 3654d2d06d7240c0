//! The depth frames of a recording as the tracker takes them, in stamp
//! order: decoded (`16UC1` millimetres as they are, `32FC1` metres),
//! remapped onto the pinhole camera when the camera is distorted
//! (`perception::undistort`: the cloud, the refinement's rendering and the
//! detector then share one pinhole camera), each paired with the colour
//! frame of the same stamp.
//!
//! What is left out, and said once per kind (`take_warnings`): a depth
//! frame that does not decode is counted and skipped; a colour frame that
//! does not decode, or is not registered to the depth (another size: the
//! RealSense SDK's own bags), leaves its depth frame without colour. A
//! depth frame that decodes but does not fit the camera is an error.
//!
//! Owns [`RecordedFrames`] and [`DecodedFrame`]. Does not own the bag
//! format (`recording`), the topics' choice (`inputs`) or what the frames
//! become (`perception`).

use std::iter::Peekable;
use std::path::PathBuf;

use nalgebra::Isometry3;

use super::inputs::{image_stream, ImageItem, ReplayError};
use crate::camera::{CameraInfo, DepthBuffer};
use crate::perception::tracker::RgbdFrame;
use crate::perception::undistort::Undistorter;
use crate::recording::Bag;

/// One depth frame, decoded, with its colour.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodedFrame {
    /// Header stamp (ns).
    pub stamp_ns: u64,
    /// Header stamp (s).
    pub t: f64,
    /// The depth, on the pinhole camera.
    pub depth: DepthBuffer,
    /// rgb8 rows of the colour frame with the same stamp, registered to
    /// the depth, if there is one.
    pub rgb: Option<Vec<u8>>,
}

impl DecodedFrame {
    /// The tracker's view of it, with the camera's pose if known.
    pub fn rgbd(&self, world_from_camera: Option<Isometry3<f64>>) -> RgbdFrame<'_> {
        RgbdFrame {
            t: self.t,
            depth: self.depth.as_image(),
            rgb: self.rgb.as_deref(),
            world_from_camera,
        }
    }
}

type Stream<'a> = Box<dyn Iterator<Item = ImageItem> + 'a>;

/// The depth frames of a recording, with their colour (an iterator of
/// `Result<DecodedFrame, ReplayError>`).
pub struct RecordedFrames<'a> {
    bag: PathBuf,
    depth_topic: String,
    color_topic: String,
    depths: Stream<'a>,
    colors: Peekable<Stream<'a>>,
    recorded: CameraInfo,
    undistorter: Option<Undistorter>,
    /// Depth frames that did not decode (skipped).
    pub undecoded_depth: usize,
    /// Colour frames that did not decode (their depth tracked without).
    pub undecoded_color: usize,
    colour_size_warned: bool,
    warnings: Vec<String>,
}

impl<'a> RecordedFrames<'a> {
    /// The frames of `depth_topic` in `bag`, with `color_topic`'s, seen by
    /// the camera `camera` (as recorded: distorted or not).
    pub fn open(
        bag: &'a Bag,
        depth_topic: &str,
        color_topic: &str,
        camera: CameraInfo,
    ) -> Result<RecordedFrames<'a>, ReplayError> {
        Ok(RecordedFrames {
            bag: bag.path().to_path_buf(),
            depth_topic: depth_topic.to_string(),
            color_topic: color_topic.to_string(),
            depths: image_stream(bag, depth_topic)?,
            colors: image_stream(bag, color_topic)?.peekable(),
            recorded: camera,
            undistorter: Undistorter::new(&camera),
            undecoded_depth: 0,
            undecoded_color: 0,
            colour_size_warned: false,
            warnings: Vec::new(),
        })
    }

    /// The camera the frames are on: the recorded one's pinhole twin when
    /// it is distorted, else the recorded one.
    pub fn camera(&self) -> CameraInfo {
        self.undistorter
            .as_ref()
            .map_or(self.recorded, Undistorter::camera)
    }

    /// Whether the images are remapped onto the pinhole twin.
    pub fn undistorted(&self) -> bool {
        self.undistorter.is_some()
    }

    /// The warnings since the last call (each kind once per recording).
    pub fn take_warnings(&mut self) -> Vec<String> {
        std::mem::take(&mut self.warnings)
    }

    fn frame_error(&self, stamp_ns: u64, problem: String) -> ReplayError {
        ReplayError::Frame {
            bag: self.bag.clone(),
            topic: self.depth_topic.clone(),
            stamp_ns,
            problem,
        }
    }

    /// The colour frame with stamp `stamp_ns`, if any (earlier ones are
    /// passed over: they have no depth frame).
    fn colour_at(&mut self, stamp_ns: u64) -> Option<Vec<u8>> {
        while self
            .colors
            .peek()
            .is_some_and(|c| c.as_ref().is_ok_and(|(h, _)| h.stamp.to_nanos() < stamp_ns))
        {
            self.colors.next();
        }
        let cam = self.recorded;
        let c = match self.colors.peek() {
            Some(Ok((h, c))) if h.stamp.to_nanos() == stamp_ns => c,
            _ => return None,
        };
        match c {
            Ok(c) if (c.width, c.height) != (cam.width, cam.height) => {
                if !self.colour_size_warned {
                    self.colour_size_warned = true;
                    self.warnings.push(format!(
                        "{}: {} is {}x{}, the depth's camera {}x{}: colour not registered to the depth is left out",
                        self.bag.display(),
                        self.color_topic,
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
                match &self.undistorter {
                    Some(u) => u.rgb(&flat),
                    None => Some(flat),
                }
            }),
            Err(e) => {
                let e = e.clone();
                self.undecoded_color += 1;
                if self.undecoded_color == 1 {
                    self.warnings.push(format!(
                        "{}: {} at {stamp_ns} ns: {e} (such frames are tracked without colour)",
                        self.bag.display(),
                        self.color_topic
                    ));
                }
                None
            }
        }
    }
}

impl Iterator for RecordedFrames<'_> {
    type Item = Result<DecodedFrame, ReplayError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            let (dh, d) = match self.depths.next()? {
                Ok(x) => x,
                Err(e) => return Some(Err(e.into())),
            };
            let stamp_ns = dh.stamp.to_nanos();
            let d = match d {
                Ok(d) => d,
                Err(e) => {
                    self.undecoded_depth += 1;
                    if self.undecoded_depth == 1 {
                        self.warnings.push(format!(
                            "{}: {} at {stamp_ns} ns: {e} (such frames are counted and skipped)",
                            self.bag.display(),
                            self.depth_topic
                        ));
                    }
                    continue;
                }
            };
            let decoded = if d.encoding == "32FC1" {
                d.depth_m().map(DepthBuffer::Metres)
            } else {
                d.depth_mm().map(DepthBuffer::Millimetres)
            };
            let depth = match decoded {
                Ok(x) => x,
                Err(e) => return Some(Err(self.frame_error(stamp_ns, e.to_string()))),
            };
            let depth = match (&self.undistorter, depth) {
                (None, depth) => Some(depth),
                (Some(u), DepthBuffer::Millimetres(v)) => {
                    u.depth(&v, 0).map(DepthBuffer::Millimetres)
                }
                (Some(u), DepthBuffer::Metres(v)) => u.depth(&v, f32::NAN).map(DepthBuffer::Metres),
            };
            let Some(depth) = depth else {
                let cam = self.recorded;
                let why = format!(
                    "the image is {}x{}, the camera info {}x{}",
                    d.width, d.height, cam.width, cam.height
                );
                return Some(Err(self.frame_error(stamp_ns, why)));
            };
            let rgb = self.colour_at(stamp_ns);
            return Some(Ok(DecodedFrame {
                stamp_ns,
                t: dh.stamp.to_secs(),
                depth,
                rgb,
            }));
        }
    }
}
