//! Reading: [`Bag`] opens an MCAP file (`mcap_in.rs`: every chunk,
//! zstd-compressed or not, a truncated file kept to its last whole
//! message) or a ROS 1 bag (`ros1.rs`), indexes its raw messages and
//! decodes a topic lazily, in log-time order. This file owns the index and
//! its queries; the two children fill it.

use super::*;

// The two formats read into a `Bag`: children, for its private types.
#[path = "mcap_in.rs"]
mod mcap_in;
#[path = "ros1.rs"]
mod ros1;

#[derive(Debug, Clone)]
struct ChannelDef {
    topic: String,
    schema_id: u16,
    message_encoding: String,
}

#[derive(Debug, Clone)]
struct SchemaDef {
    name: String,
    encoding: String,
    data: Vec<u8>,
}

#[derive(Debug, Clone)]
enum Loc {
    File(Range<usize>),
    Owned(Range<usize>),
}

#[derive(Debug, Clone)]
struct Entry {
    channel: u16,
    sequence: u32,
    log_time: u64,
    publish_time: u64,
    loc: Loc,
}

/// One undecoded message of a topic.
#[derive(Debug, Clone, Copy)]
pub struct RawMessage<'a> {
    /// Log time (ns since the epoch).
    pub log_time: u64,
    /// Publish time (ns).
    pub publish_time: u64,
    /// The writer's sequence number.
    pub sequence: u32,
    /// The encoded message (CDR, encapsulation header included).
    pub data: &'a [u8],
}

/// A decoded message with its MCAP times.
#[derive(Debug, Clone, PartialEq)]
pub struct Stamped<T> {
    /// Log time (ns since the epoch).
    pub log_time: u64,
    /// Publish time (ns).
    pub publish_time: u64,
    /// The message.
    pub msg: T,
}

/// An MCAP file read into memory and indexed: schemas, channels and every
/// whole message, sorted by log time (file order among equal times).
#[derive(Debug)]
pub struct Bag {
    path: PathBuf,
    bytes: Vec<u8>,
    owned: Vec<u8>,
    profile: String,
    library: String,
    schemas: HashMap<u16, SchemaDef>,
    channels: HashMap<u16, ChannelDef>,
    entries: Vec<Entry>,
    warning: Option<String>,
}

impl Bag {
    /// Read and index an MCAP file. Fails on a file that is not MCAP or on a
    /// record the MCAP specification forbids; a file that ends early (a
    /// recording cut off) is read up to its last whole message and
    /// [`Bag::warning`] says so.
    ///
    /// A ROS 1 bag (`#ROSBAG V2.0`) is read whole: its connections become
    /// channels with `ros1` message encoding and a `ros1msg` schema named
    /// as in ROS 2 ([`msgs::ros2_name_of_ros1`]), its message times the log
    /// and publish times. One cut off before its index was written (the
    /// header's `index_pos` not set) is an error that says so.
    pub fn open(path: &Path) -> Result<Bag, RecordingError> {
        use std::io::Read;
        let io = |e: std::io::Error| err(path, e.into());
        let mut f = std::fs::File::open(path).map_err(io)?;
        // The first 4 KiB hold a ROS 1 bag's magic and header record (the
        // rosbag writer pads it to 4096 bytes): a ROS 1 bag is not read
        // twice (the rosbag crate maps the file itself).
        let mut bytes = Vec::with_capacity(4096);
        (&mut f).take(4096).read_to_end(&mut bytes).map_err(io)?;
        if bytes.starts_with(ros1::MAGIC) {
            let len = f.metadata().map_err(io)?.len();
            return ros1::read(path, &bytes, len);
        }
        f.read_to_end(&mut bytes).map_err(io)?;
        Self::from_bytes(path, bytes)
    }

    /// The file this bag was read from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The MCAP header's profile (`ros2` for ROS 2 bags).
    pub fn profile(&self) -> &str {
        &self.profile
    }

    /// The MCAP header's library string (the writer).
    pub fn library(&self) -> &str {
        &self.library
    }

    /// The warning about a truncated or damaged file, if any (one line).
    pub fn warning(&self) -> Option<&str> {
        self.warning.as_deref()
    }

    /// Every message read.
    pub fn message_count(&self) -> usize {
        self.entries.len()
    }

    /// Earliest and latest log time over all messages (ns).
    pub fn time_range(&self) -> Option<(u64, u64)> {
        Some((
            self.entries.first()?.log_time,
            self.entries.last()?.log_time,
        ))
    }

    /// Every topic, sorted by name, with its type and message count.
    pub fn topics(&self) -> Vec<TopicInfo> {
        let mut by_topic: BTreeMap<&str, TopicInfo> = BTreeMap::new();
        for c in self.channels.values() {
            let s = self.schemas.get(&c.schema_id);
            by_topic.entry(&c.topic).or_insert_with(|| TopicInfo {
                topic: c.topic.clone(),
                type_name: s
                    .map(|s| match s.encoding.as_str() {
                        "ros1msg" => msgs::ros2_name_of_ros1(&s.name),
                        _ => s.name.clone(),
                    })
                    .unwrap_or_default(),
                message_encoding: c.message_encoding.clone(),
                schema_encoding: s.map(|s| s.encoding.clone()).unwrap_or_default(),
                count: 0,
                first_ns: None,
                last_ns: None,
            });
        }
        for e in &self.entries {
            if let Some(t) = self
                .channels
                .get(&e.channel)
                .and_then(|c| by_topic.get_mut(c.topic.as_str()))
            {
                t.count += 1;
                t.first_ns = Some(t.first_ns.map_or(e.log_time, |f| f.min(e.log_time)));
                t.last_ns = Some(t.last_ns.map_or(e.log_time, |l| l.max(e.log_time)));
            }
        }
        by_topic.into_values().collect()
    }

    /// The schema text of a topic (`ros2msg` definitions), if it has one.
    pub fn schema_text(&self, topic: &str) -> Option<String> {
        let c = self.channels.values().find(|c| c.topic == topic)?;
        let s = self.schemas.get(&c.schema_id)?;
        Some(String::from_utf8_lossy(&s.data).into_owned())
    }

    fn no_topic(&self, topic: &str) -> RecordingError {
        let available: Vec<String> = self.topics().into_iter().map(|t| t.topic).collect();
        err(
            &self.path,
            RecordingProblem::NoTopic {
                topic: topic.to_string(),
                available: available.join(", "),
            },
        )
    }

    /// The type name of a topic (ROS 2 style) after checking it is CDR
    /// with a `ros2msg` schema or ROS 1 with a `ros1msg` one: the one check
    /// every decoder makes.
    pub fn ros2_type(&self, topic: &str) -> Result<String, RecordingError> {
        let Some(c) = self.channels.values().find(|c| c.topic == topic) else {
            return Err(self.no_topic(topic));
        };
        if c.message_encoding != "cdr" && c.message_encoding != "ros1" {
            return Err(err(
                &self.path,
                RecordingProblem::Encoding {
                    topic: topic.to_string(),
                    encoding: c.message_encoding.clone(),
                },
            ));
        }
        let s = self.schemas.get(&c.schema_id);
        match s {
            Some(s) if s.encoding == "ros2msg" && c.message_encoding == "cdr" => Ok(s.name.clone()),
            // MCAP files converted from ROS 1 bags carry ROS 1 names.
            Some(s) if s.encoding == "ros1msg" && c.message_encoding == "ros1" => {
                Ok(msgs::ros2_name_of_ros1(&s.name))
            }
            _ => Err(err(
                &self.path,
                RecordingProblem::SchemaEncoding {
                    topic: topic.to_string(),
                    encoding: s.map(|s| s.encoding.clone()).unwrap_or_default(),
                },
            )),
        }
    }

    /// The undecoded messages of a topic in log-time order.
    pub fn raw(
        &self,
        topic: &str,
    ) -> Result<impl Iterator<Item = RawMessage<'_>> + '_, RecordingError> {
        let ids: Vec<u16> = self
            .channels
            .iter()
            .filter(|(_, c)| c.topic == topic)
            .map(|(id, _)| *id)
            .collect();
        if ids.is_empty() {
            return Err(self.no_topic(topic));
        }
        Ok(self
            .entries
            .iter()
            .filter(move |e| ids.contains(&e.channel))
            .map(|e| RawMessage {
                log_time: e.log_time,
                publish_time: e.publish_time,
                sequence: e.sequence,
                data: match &e.loc {
                    Loc::File(r) => &self.bytes[r.clone()],
                    Loc::Owned(r) => &self.owned[r.clone()],
                },
            }))
    }

    /// The messages of a topic decoded as `T`, in log-time order, each
    /// decoded only when the iterator reaches it. Fails at once if the topic
    /// is missing, neither CDR nor ROS 1, or not of type `T`.
    pub fn read<T: RosMessage>(
        &self,
        topic: &str,
    ) -> Result<impl Iterator<Item = Result<Stamped<T>, RecordingError>> + '_, RecordingError> {
        let found = self.ros2_type(topic)?;
        if found != T::TYPE {
            return Err(err(
                &self.path,
                RecordingProblem::WrongType {
                    topic: topic.to_string(),
                    found,
                    expected: T::TYPE,
                },
            ));
        }
        let topic = topic.to_string();
        let ros1 = self
            .channels
            .values()
            .any(|c| c.topic == topic && c.message_encoding == "ros1");
        Ok(self.raw(&topic)?.enumerate().map(move |(index, m)| {
            let msg = if ros1 {
                T::decode_ros1(m.data)
            } else {
                T::decode(m.data)
            };
            msg.map(|msg| Stamped {
                log_time: m.log_time,
                publish_time: m.publish_time,
                msg,
            })
            .map_err(|source| {
                err(
                    &self.path,
                    RecordingProblem::Decode {
                        topic: topic.clone(),
                        index,
                        log_time: m.log_time,
                        type_name: T::TYPE,
                        source,
                    },
                )
            })
        }))
    }

    /// Decode every message of a topic with the decoder its type names, and
    /// return how many decoded: an error for a type this crate has no
    /// decoder for, or for the first message that does not decode.
    pub fn check_topic(&self, topic: &str) -> Result<usize, RecordingError> {
        use msgs::*;
        fn all<T: RosMessage>(bag: &Bag, topic: &str) -> Result<usize, RecordingError> {
            let mut n = 0;
            for m in bag.read::<T>(topic)? {
                m?;
                n += 1;
            }
            Ok(n)
        }
        let t = self.ros2_type(topic)?;
        match t.as_str() {
            Image::TYPE => all::<Image>(self, topic),
            CompressedImage::TYPE => all::<CompressedImage>(self, topic),
            CameraInfo::TYPE => all::<CameraInfo>(self, topic),
            PoseStamped::TYPE => all::<PoseStamped>(self, topic),
            PoseWithCovarianceStamped::TYPE => all::<PoseWithCovarianceStamped>(self, topic),
            TransformStamped::TYPE => all::<TransformStamped>(self, topic),
            TfMessage::TYPE => all::<TfMessage>(self, topic),
            Odometry::TYPE => all::<Odometry>(self, topic),
            RigidBodies::TYPE => all::<RigidBodies>(self, topic),
            PointCloud2::TYPE => all::<PointCloud2>(self, topic),
            Detection2DArray::TYPE => all::<Detection2DArray>(self, topic),
            _ => Err(err(
                &self.path,
                RecordingProblem::UnknownType {
                    topic: topic.to_string(),
                    found: t,
                },
            )),
        }
    }
}
