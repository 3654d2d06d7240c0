//! MCAP files read into a [`Bag`]: our own record framing over
//! `mcap::read::parse_record`, every chunk (zstd-compressed or not,
//! through `mcap::read::ChunkReader`), a truncated file kept to its last
//! whole message with one warning.

use super::*;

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
}
