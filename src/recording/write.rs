//! Writing: [`BagWriter`] writes a ROS 2 MCAP file atomically (a locked
//! temporary file beside the target, fsync as it grows, rename at
//! `finish`).

use super::*;

/// Options of a [`BagWriter`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WriteOptions {
    /// zstd-compress chunks (at this level, 1..=19); `None` stores them as
    /// they are (what `ros2 bag record` does by default).
    pub zstd_level: Option<u32>,
    /// Target uncompressed chunk size in bytes.
    pub chunk_size: u64,
}

impl Default for WriteOptions {
    fn default() -> Self {
        WriteOptions {
            zstd_level: None,
            chunk_size: 4 << 20,
        }
    }
}

/// A topic added to a [`BagWriter`], to write messages of type `T` to.
#[derive(Debug)]
pub struct TopicId<T> {
    index: usize,
    _type: std::marker::PhantomData<fn(T)>,
}

impl<T> Clone for TopicId<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for TopicId<T> {}

/// What [`BagWriter::finish`] wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WriteSummary {
    /// Messages written.
    pub messages: u64,
    /// File size in bytes.
    pub bytes: u64,
}

/// The temporary file of a [`BagWriter`]: every `SYNC_EVERY` bytes it
/// starts a `sync_data` of the file on a helper thread (through a cloned
/// handle), so that the disk writes overlap the work that produces the data
/// and the final fsync of a large recording has little left to wait for.
struct SyncingFile {
    tmp: tempfile::NamedTempFile,
    unsynced: u64,
    syncing: Option<std::thread::JoinHandle<std::io::Result<()>>>,
}

/// Bytes between two background `sync_data` calls of a [`SyncingFile`].
const SYNC_EVERY: u64 = 64 << 20;

impl SyncingFile {
    /// Wait for the sync in flight, if any, and return its result.
    fn join_sync(&mut self) -> std::io::Result<()> {
        match self.syncing.take() {
            Some(h) => h
                .join()
                .unwrap_or_else(|_| Err(std::io::Error::other("background sync panicked"))),
            None => Ok(()),
        }
    }
}

impl Write for SyncingFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.tmp.as_file_mut().write(buf)?;
        self.unsynced += n as u64;
        let idle = self.syncing.as_ref().is_none_or(|h| h.is_finished());
        if self.unsynced >= SYNC_EVERY && idle {
            self.join_sync()?;
            let f = self.tmp.as_file().try_clone()?;
            self.syncing = Some(std::thread::spawn(move || f.sync_data()));
            self.unsynced = 0;
        }
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.tmp.as_file_mut().flush()
    }
}

impl std::io::Seek for SyncingFile {
    fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
        self.tmp.as_file_mut().seek(pos)
    }
}

type McapFileWriter = mcap::Writer<BufWriter<SyncingFile>>;

/// Writes a ROS 2 MCAP file atomically: everything goes to a temporary file
/// beside the target, which [`BagWriter::finish`] fsyncs and renames into
/// place; dropped unfinished, the target is untouched.
pub struct BagWriter {
    path: PathBuf,
    writer: Option<McapFileWriter>,
    topics: Vec<(String, &'static str, u16, u32)>,
    messages: u64,
}

impl std::fmt::Debug for BagWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BagWriter")
            .field("path", &self.path)
            .field("messages", &self.messages)
            .finish_non_exhaustive()
    }
}

impl BagWriter {
    /// Start a recording that [`BagWriter::finish`] will place at `path`.
    pub fn create(path: &Path, options: WriteOptions) -> Result<BagWriter, RecordingError> {
        let io = |e: std::io::Error| err(path, e.into());
        // Locked while written; a killed recorder's file is removed by the
        // next writer of the same path.
        let tmp = crate::fs::temp_beside(path).map_err(io)?;
        let mut opts = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!(
                "aerograsp ",
                env!("CARGO_PKG_VERSION"),
                "; ",
                "mcap-rust"
            ))
            .chunk_size(Some(options.chunk_size))
            .compression(options.zstd_level.map(|_| mcap::Compression::Zstd));
        if let Some(level) = options.zstd_level {
            opts = opts.compression_level(level).compression_threads(0);
        }
        let writer = opts
            .create(BufWriter::with_capacity(
                1 << 20,
                SyncingFile {
                    tmp,
                    unsynced: 0,
                    syncing: None,
                },
            ))
            .map_err(|e| err(path, RecordingProblem::Write(e)))?;
        Ok(BagWriter {
            path: path.to_path_buf(),
            writer: Some(writer),
            topics: Vec::new(),
            messages: 0,
        })
    }

    fn writer(&mut self) -> Result<&mut McapFileWriter, RecordingError> {
        match self.writer.as_mut() {
            Some(w) => Ok(w),
            None => Err(err(
                &self.path,
                RecordingProblem::Write(mcap::McapError::AttemptedWriteAfterFailure),
            )),
        }
    }

    /// Add a topic of type `T` (schema and channel records); `metadata` is
    /// the channel's (rosbag2 puts `offered_qos_profiles` there). Adding
    /// the same topic and type again returns the same id.
    pub fn add_topic<T: RosMessage>(
        &mut self,
        topic: &str,
        metadata: &BTreeMap<String, String>,
    ) -> Result<TopicId<T>, RecordingError> {
        if let Some((index, t)) = self.topics.iter().enumerate().find(|(_, t)| t.0 == topic) {
            if t.1 != T::TYPE {
                return Err(err(
                    &self.path,
                    RecordingProblem::TopicConflict {
                        topic: topic.to_string(),
                        first: t.1.to_string(),
                        second: T::TYPE.to_string(),
                    },
                ));
            }
            return Ok(TopicId {
                index,
                _type: std::marker::PhantomData,
            });
        }
        let path = self.path.clone();
        let w = self.writer()?;
        let schema = T::schema();
        let sid = w
            .add_schema(T::TYPE, "ros2msg", schema.as_bytes())
            .map_err(|e| err(&path, RecordingProblem::Write(e)))?;
        let cid = w
            .add_channel(sid, topic, "cdr", metadata)
            .map_err(|e| err(&path, RecordingProblem::Write(e)))?;
        self.topics.push((topic.to_string(), T::TYPE, cid, 0));
        Ok(TopicId {
            index: self.topics.len() - 1,
            _type: std::marker::PhantomData,
        })
    }

    /// Write one message with log and publish time `log_time_ns`.
    pub fn write<T: RosMessage>(
        &mut self,
        topic: TopicId<T>,
        log_time_ns: u64,
        msg: &T,
    ) -> Result<(), RecordingError> {
        self.write_encoded(topic, log_time_ns, &msg.encode())
    }

    /// Write one message already CDR-encoded as `T` (e.g. in parallel).
    pub fn write_encoded<T: RosMessage>(
        &mut self,
        topic: TopicId<T>,
        log_time_ns: u64,
        cdr: &[u8],
    ) -> Result<(), RecordingError> {
        let path = self.path.clone();
        let Some(t) = self.topics.get_mut(topic.index) else {
            return Err(err(&path, RecordingProblem::NoSuchTopicId(topic.index)));
        };
        let header = mcap::records::MessageHeader {
            channel_id: t.2,
            sequence: t.3,
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        t.3 = t.3.wrapping_add(1);
        self.writer()?
            .write_to_known_channel(&header, cdr)
            .map_err(|e| err(&path, RecordingProblem::Write(e)))?;
        self.messages += 1;
        Ok(())
    }

    /// Write the summary, fsync, and rename the file into place.
    pub fn finish(mut self) -> Result<WriteSummary, RecordingError> {
        let path = self.path.clone();
        let io = |e: std::io::Error| err(&path, e.into());
        let mut w = self.writer.take().ok_or_else(|| {
            err(
                &path,
                RecordingProblem::Write(mcap::McapError::AttemptedWriteAfterFailure),
            )
        })?;
        w.finish()
            .map_err(|e| err(&path, RecordingProblem::Write(e)))?;
        let mut buf = w.into_inner();
        buf.flush().map_err(io)?;
        let mut file = buf.into_inner().map_err(|e| io(e.into_error()))?;
        file.join_sync().map_err(io)?;
        let tmp = file.tmp;
        tmp.as_file().sync_all().map_err(io)?;
        let bytes = tmp.as_file().metadata().map_err(io)?.len();
        tmp.persist(&path).map_err(|e| io(e.error))?;
        if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            if let Ok(d) = std::fs::File::open(d) {
                // Directory fsync makes the rename durable; not supported everywhere.
                let _ = d.sync_all();
            }
        }
        Ok(WriteSummary {
            messages: self.messages,
            bytes,
        })
    }
}

/// Channel metadata rosbag2 writes for a latched topic such as /tf_static
/// (durability transient_local), so `ros2 bag play` republishes it latched.
pub fn latched_qos() -> BTreeMap<String, String> {
    let qos = "- history: keep_last\n  depth: 1\n  reliability: reliable\n  durability: transient_local\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: automatic\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false";
    BTreeMap::from([("offered_qos_profiles".to_string(), qos.to_string())])
}
