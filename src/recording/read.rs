//! Reading: [`Bag`] opens an MCAP file (every chunk, zstd-compressed or
//! not, a truncated file kept to its last whole message) or a ROS 1 bag
//! (through the `rosbag` crate, which parses the records and inflates bz2
//! and lz4 chunks), indexes its raw messages and decodes a topic lazily, in
//! log-time order.

use super::*;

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

/// Parse the message record header (channel u16, sequence u32, log time u64,
/// publish time u64): 22 bytes.
fn message_header(body: &[u8]) -> Option<(u16, u32, u64, u64)> {
    if body.len() < 22 {
        return None;
    }
    let u64_at = |i: usize| {
        let mut a = [0u8; 8];
        a.copy_from_slice(&body[i..i + 8]);
        u64::from_le_bytes(a)
    };
    Some((
        u16::from_le_bytes([body[0], body[1]]),
        u32::from_le_bytes([body[2], body[3], body[4], body[5]]),
        u64_at(6),
        u64_at(14),
    ))
}

/// The first bytes of a ROS 1 bag (format 2.0).
const ROS1_MAGIC: &[u8] = b"#ROSBAG V2.0\n";

/// The `index_pos` field of a ROS 1 bag's header record (the record right
/// after the magic: header length, `name=value` fields each with its own
/// length), or `None` when there is no such record.
fn ros1_index_pos(bytes: &[u8]) -> Option<u64> {
    let u32_at = |i: usize| -> Option<usize> {
        let b = bytes.get(i..i + 4)?;
        Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
    };
    let start = ROS1_MAGIC.len();
    let header_len = u32_at(start)?;
    let end = (start + 4).checked_add(header_len)?;
    let mut pos = start + 4;
    while pos + 4 <= end {
        let n = u32_at(pos)?;
        let field = bytes.get(pos + 4..(pos + 4).checked_add(n)?)?;
        if let Some(v) = field.strip_prefix(b"index_pos=") {
            let v: [u8; 8] = v.try_into().ok()?;
            return Some(u64::from_le_bytes(v));
        }
        pos += 4 + n;
    }
    None
}

/// How a scan of a run of records ended.
enum ScanEnd {
    /// Every byte consumed.
    Complete,
    /// A footer (the data and summary sections are over).
    Footer,
    /// The bytes end inside the record starting at this offset.
    Cut(usize),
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
        if bytes.starts_with(ROS1_MAGIC) {
            let len = f.metadata().map_err(io)?.len();
            return Self::from_ros1(path, &bytes, len);
        }
        f.read_to_end(&mut bytes).map_err(io)?;
        Self::from_bytes(path, bytes)
    }

    /// A ROS 1 bag; `head`: its first bytes (the header record), `len` its
    /// size.
    fn from_ros1(path: &Path, head: &[u8], len: u64) -> Result<Bag, RecordingError> {
        let bytes = head;
        let bad = |m: String| err(path, RecordingProblem::Ros1(m));
        // The rosbag crate slices up to the header's index_pos unchecked: a
        // bag whose recording was cut off has 0 there.
        let index_pos = ros1_index_pos(bytes).ok_or_else(|| bad("no bag header record".into()))?;
        if index_pos < ROS1_MAGIC.len() as u64 + 4 || index_pos > len {
            return Err(bad(format!(
                "the header's index position {index_pos} is outside the file's {len} bytes (a recording cut off before its index was written; `rosbag reindex` repairs it)"
            )));
        }
        let rb = rosbag::RosBag::new(path).map_err(|e| bad(e.to_string()))?;
        let mut bag = Bag {
            path: path.to_path_buf(),
            bytes: Vec::new(),
            owned: Vec::new(),
            profile: "ros1".into(),
            library: "ROS 1 bag format 2.0".into(),
            schemas: HashMap::new(),
            channels: HashMap::new(),
            entries: Vec::new(),
            warning: None,
        };
        let mut sequence = 0u32;
        for rec in rb.chunk_records() {
            let rosbag::ChunkRecord::Chunk(chunk) = rec.map_err(|e| bad(e.to_string()))? else {
                continue; // index data: the chunk's own records are read instead
            };
            for m in chunk.messages() {
                match m.map_err(|e| bad(e.to_string()))? {
                    rosbag::MessageRecord::Connection(c) => {
                        let id = u16::try_from(c.id)
                            .map_err(|_| bad(format!("connection id {} over 65535", c.id)))?;
                        bag.schemas.entry(id).or_insert_with(|| SchemaDef {
                            name: msgs::ros2_name_of_ros1(c.tp),
                            encoding: "ros1msg".into(),
                            data: c.message_definition.as_bytes().to_vec(),
                        });
                        bag.channels.entry(id).or_insert_with(|| ChannelDef {
                            topic: c.topic.to_string(),
                            schema_id: id,
                            message_encoding: "ros1".into(),
                        });
                    }
                    rosbag::MessageRecord::MessageData(d) => {
                        let channel = u16::try_from(d.conn_id)
                            .map_err(|_| bad(format!("connection id {} over 65535", d.conn_id)))?;
                        if !bag.channels.contains_key(&channel) {
                            return Err(bad(format!(
                                "a message refers to connection {channel}, which no record before it defines"
                            )));
                        }
                        // ROS 1 time: u32 seconds in the low half, u32 ns.
                        let log_time = (d.time & 0xffff_ffff) * 1_000_000_000 + (d.time >> 32);
                        let start = bag.owned.len();
                        bag.owned.extend_from_slice(d.data);
                        bag.entries.push(Entry {
                            channel,
                            sequence,
                            log_time,
                            publish_time: log_time,
                            loc: Loc::Owned(start..bag.owned.len()),
                        });
                        sequence = sequence.wrapping_add(1);
                    }
                }
            }
        }
        bag.entries.sort_by_key(|e| e.log_time);
        Ok(bag)
    }

    /// Like [`Bag::open`] for bytes already in memory; `path` names them in errors.
    pub fn from_bytes(path: &Path, bytes: Vec<u8>) -> Result<Bag, RecordingError> {
        if bytes.len() < 8 || &bytes[..8] != MAGIC {
            return Err(err(path, RecordingProblem::NotMcap));
        }
        let mut bag = Bag {
            path: path.to_path_buf(),
            bytes: Vec::new(),
            owned: Vec::new(),
            profile: String::new(),
            library: String::new(),
            schemas: HashMap::new(),
            channels: HashMap::new(),
            entries: Vec::new(),
            warning: None,
        };
        let end = bag.scan(&bytes, 8, bytes.len(), false)?;
        let size = bytes.len();
        match end {
            ScanEnd::Footer => {
                if !bytes.ends_with(MAGIC) {
                    bag.warning = Some(format!(
                        "{}: no MCAP magic at the end of the file; read {} messages",
                        path.display(),
                        bag.entries.len()
                    ));
                }
            }
            ScanEnd::Complete => {
                bag.warning = Some(format!(
                    "{}: file is truncated (ends after {size} bytes without a footer); read {} whole messages",
                    path.display(),
                    bag.entries.len()
                ));
            }
            ScanEnd::Cut(at) => {
                bag.warning = Some(format!(
                    "{}: file is truncated (ends after {size} bytes, inside the record at byte {at}); read {} whole messages, the rest is lost",
                    path.display(),
                    bag.entries.len()
                ));
            }
        }
        // Check channels refer to known schemas, messages to known channels.
        for e in &bag.entries {
            if !bag.channels.contains_key(&e.channel) {
                let offset = match &e.loc {
                    Loc::File(r) => r.start,
                    Loc::Owned(_) => 0,
                };
                return Err(err(
                    path,
                    RecordingProblem::UnknownChannel {
                        offset,
                        channel: e.channel,
                    },
                ));
            }
        }
        bag.entries.sort_by_key(|e| e.log_time);
        bag.bytes = bytes;
        Ok(bag)
    }

    /// Scan records in `buf[start..end]` (file offsets), recording schemas,
    /// channels and messages. `in_chunk`: the records of an uncompressed chunk.
    fn scan(
        &mut self,
        buf: &[u8],
        start: usize,
        end: usize,
        in_chunk: bool,
    ) -> Result<ScanEnd, RecordingError> {
        let path = self.path.clone();
        let mut pos = start;
        loop {
            if pos == end {
                return Ok(ScanEnd::Complete);
            }
            if pos + 9 > end {
                return Ok(ScanEnd::Cut(pos));
            }
            let op = buf[pos];
            let mut l = [0u8; 8];
            l.copy_from_slice(&buf[pos + 1..pos + 9]);
            let len = u64::from_le_bytes(l);
            let body_start = pos + 9;
            let available = (end - body_start) as u64;
            if len > available {
                if op == mcap::records::op::CHUNK && !in_chunk {
                    self.salvage_chunk(buf, body_start, end)?;
                }
                return Ok(ScanEnd::Cut(pos));
            }
            let body_end = body_start + len as usize;
            let body = &buf[body_start..body_end];
            let bad = |source| {
                err(
                    &path,
                    RecordingProblem::Mcap {
                        offset: pos,
                        source,
                    },
                )
            };
            match op {
                mcap::records::op::MESSAGE => {
                    let (channel, sequence, log_time, publish_time) =
                        message_header(body).ok_or_else(|| bad(mcap::McapError::UnexpectedEoc))?;
                    self.entries.push(Entry {
                        channel,
                        sequence,
                        log_time,
                        publish_time,
                        loc: Loc::File(body_start + 22..body_end),
                    });
                }
                mcap::records::op::CHUNK if !in_chunk => {
                    self.chunk(buf, pos, body_start, body_end)?;
                }
                mcap::records::op::FOOTER if !in_chunk => return Ok(ScanEnd::Footer),
                mcap::records::op::HEADER
                | mcap::records::op::SCHEMA
                | mcap::records::op::CHANNEL => {
                    let rec = mcap::read::parse_record(op, body).map_err(bad)?;
                    self.definition(rec);
                }
                _ => {}
            }
            pos = body_end;
        }
    }

    fn definition(&mut self, rec: mcap::records::Record<'_>) {
        use mcap::records::Record;
        match rec {
            Record::Header(h) => {
                self.profile = h.profile;
                self.library = h.library;
            }
            Record::Schema { header, data } => {
                self.schemas.entry(header.id).or_insert(SchemaDef {
                    name: header.name,
                    encoding: header.encoding,
                    data: data.into_owned(),
                });
            }
            Record::Channel(c) => {
                self.channels.entry(c.id).or_insert(ChannelDef {
                    topic: c.topic,
                    schema_id: c.schema_id,
                    message_encoding: c.message_encoding,
                });
            }
            _ => {}
        }
    }

    /// A whole chunk record at `pos` with body `buf[body_start..body_end]`.
    fn chunk(
        &mut self,
        buf: &[u8],
        pos: usize,
        body_start: usize,
        body_end: usize,
    ) -> Result<(), RecordingError> {
        let path = self.path.clone();
        let bad = |source| {
            err(
                &path,
                RecordingProblem::Mcap {
                    offset: pos,
                    source,
                },
            )
        };
        let body = &buf[body_start..body_end];
        // The compression string's length is read from the file: check it
        // against the body before the mcap crate allocates that much.
        // Layout: start, end, uncompressed size (u64 x 3), uncompressed CRC
        // (u32), compression (u32 length + bytes), compressed size (u64).
        let clen = body
            .get(28..32)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
            .ok_or_else(|| bad(mcap::McapError::UnexpectedEoc))?;
        if clen.saturating_add(40) > body.len() {
            return Err(bad(mcap::McapError::UnexpectedEoc));
        }
        let rec = mcap::read::parse_record(mcap::records::op::CHUNK, body).map_err(bad)?;
        let mcap::records::Record::Chunk { header, data } = rec else {
            return Err(bad(mcap::McapError::BadIndex));
        };
        if header.compression.is_empty() {
            // Records lie in the file as they are: index them in place.
            let records_start = body_start + 40 + header.compression.len();
            let records_end = records_start + header.compressed_size as usize;
            // zstd and lz4 chunks are checked by the crate; an uncompressed
            // chunk's CRC (0 = not written) is checked here.
            if header.uncompressed_crc != 0 {
                let calculated =
                    crc32fast::hash(buf.get(records_start..records_end).unwrap_or(&[]));
                if calculated != header.uncompressed_crc {
                    return Err(bad(mcap::McapError::BadChunkCrc {
                        saved: header.uncompressed_crc,
                        calculated,
                    }));
                }
            }
            return match self.scan(buf, records_start, records_end, true)? {
                ScanEnd::Complete => Ok(()),
                _ => Err(bad(mcap::McapError::UnexpectedEoc)),
            };
        }
        let reader = mcap::read::ChunkReader::new(header, &data).map_err(bad)?;
        for rec in reader {
            match rec.map_err(bad)? {
                mcap::records::Record::Message { header, data } => {
                    let start = self.owned.len();
                    self.owned.extend_from_slice(&data);
                    self.entries.push(Entry {
                        channel: header.channel_id,
                        sequence: header.sequence,
                        log_time: header.log_time,
                        publish_time: header.publish_time,
                        loc: Loc::Owned(start..self.owned.len()),
                    });
                }
                other => self.definition(other),
            }
        }
        Ok(())
    }

    /// The file ends inside a chunk whose body starts at `body_start`: keep
    /// the whole records of an uncompressed chunk (a compressed one is lost).
    fn salvage_chunk(
        &mut self,
        buf: &[u8],
        body_start: usize,
        end: usize,
    ) -> Result<(), RecordingError> {
        // message_start_time, message_end_time, uncompressed_size (u64 x 3),
        // uncompressed_crc (u32), compression (u32 length + bytes), compressed_size (u64).
        let fixed = body_start + 28;
        if fixed + 4 > end {
            return Ok(());
        }
        let clen = u32::from_le_bytes([buf[fixed], buf[fixed + 1], buf[fixed + 2], buf[fixed + 3]])
            as usize;
        let records_start = fixed + 4 + clen + 8;
        if clen != 0 || records_start > end {
            return Ok(());
        }
        self.scan(buf, records_start, end, true)?;
        Ok(())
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
