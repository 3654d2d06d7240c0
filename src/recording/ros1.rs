//! ROS 1 bags (format 2.0) read into a [`Bag`]: the records parsed and the
//! bz2 / lz4 chunks inflated by the `rosbag` crate; each connection a
//! channel with `ros1` encoding and a `ros1msg` schema named as in ROS 2,
//! each message time the log time. The header's `index_pos` is checked
//! first: the crate slices up to it unchecked, and a recording cut off
//! before its index leaves 0 there.

use std::collections::HashMap;
use std::path::Path;

use super::{Bag, ChannelDef, Entry, Loc, SchemaDef};
use crate::recording::{err, msgs, RecordingError, RecordingProblem};

/// The first bytes of a ROS 1 bag (format 2.0).
pub(super) const MAGIC: &[u8] = b"#ROSBAG V2.0\n";

/// The `index_pos` field of a ROS 1 bag's header record (the record right
/// after the magic: header length, `name=value` fields each with its own
/// length), or `None` when there is no such record.
fn index_pos(bytes: &[u8]) -> Option<u64> {
    let u32_at = |i: usize| -> Option<usize> {
        let b = bytes.get(i..i + 4)?;
        Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
    };
    let start = MAGIC.len();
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

/// A ROS 1 bag; `head`: its first bytes (the header record), `len` its
/// size.
pub(super) fn read(path: &Path, head: &[u8], len: u64) -> Result<Bag, RecordingError> {
    let bytes = head;
    let bad = |m: String| err(path, RecordingProblem::Ros1(m));
    // The rosbag crate slices up to the header's index_pos unchecked: a
    // bag whose recording was cut off has 0 there.
    let index_pos = index_pos(bytes).ok_or_else(|| bad("no bag header record".into()))?;
    if index_pos < MAGIC.len() as u64 + 4 || index_pos > len {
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
