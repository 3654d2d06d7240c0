//! The Feetech SCS/STS smart-servo protocol, from Feetech's public
//! description (the packet layout is Dynamixel protocol 1.0's): an
//! instruction `FF FF id len instr params.. sum` with `len` = params + 2 and
//! `sum` = !(id + len + instr + params) (low byte); a status reply `FF FF id
//! len error params.. sum` the same way. Words are two bytes, high byte
//! first on the SCS series (the hecatonquiros arms' SCS15 servos) and low
//! byte first on the STS series.
//!
//! Owns: encoding instructions, the words' byte order, reading and checking
//! one status packet from a byte stream. Does not own the bus's timing or
//! what a fault does (`hardware::servo`).

use std::io::Read;

/// The broadcast ID (no servo replies to it).
pub const BROADCAST: u8 = 0xFE;

/// Control-table addresses shared by the SCS and STS series.
pub mod addr {
    /// Torque enable (1 byte).
    pub const TORQUE_ENABLE: u8 = 40;
    /// Goal position, then goal time and goal speed (2 bytes each).
    pub const GOAL_POSITION: u8 = 42;
    /// Present position, then present speed and present load (2 bytes
    /// each), voltage (1) and temperature (1).
    pub const PRESENT_POSITION: u8 = 56;
}

/// Instructions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Instruction {
    /// Is the servo there?
    Ping = 0x01,
    /// Read `n` bytes from an address.
    Read = 0x02,
    /// Write bytes at an address.
    Write = 0x03,
    /// The same address range of several servos in one packet (no reply).
    SyncWrite = 0x83,
}

/// Byte order of the two-byte words.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Series {
    /// SCS: high byte first.
    Scs,
    /// STS: low byte first.
    Sts,
}

impl Series {
    /// A word in this series' byte order.
    pub fn word(self, v: u16) -> [u8; 2] {
        match self {
            Series::Scs => v.to_be_bytes(),
            Series::Sts => v.to_le_bytes(),
        }
    }

    /// The word at `b[0..2]`.
    pub fn read_word(self, b: [u8; 2]) -> u16 {
        match self {
            Series::Scs => u16::from_be_bytes(b),
            Series::Sts => u16::from_le_bytes(b),
        }
    }
}

/// The checksum of a packet's body (id, length, instruction or error,
/// parameters).
pub fn checksum(body: &[u8]) -> u8 {
    !body.iter().fold(0u8, |s, b| s.wrapping_add(*b))
}

/// One instruction packet.
pub fn packet(id: u8, instr: Instruction, params: &[u8]) -> Vec<u8> {
    let mut p = Vec::with_capacity(params.len() + 6);
    p.extend_from_slice(&[0xFF, 0xFF, id, (params.len() + 2) as u8, instr as u8]);
    p.extend_from_slice(params);
    p.push(checksum(&p[2..]));
    p
}

/// A SYNC WRITE of `data.len()` bytes at `address` for each `(id, data)`.
pub fn sync_write(address: u8, rows: &[(u8, Vec<u8>)]) -> Vec<u8> {
    let n = rows.first().map_or(0, |r| r.1.len());
    let mut params = vec![address, n as u8];
    for (id, d) in rows {
        params.push(*id);
        params.extend_from_slice(d);
    }
    packet(BROADCAST, Instruction::SyncWrite, &params)
}

/// Why a status packet could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum StatusError {
    /// Nothing, or part of a packet, before the timeout.
    #[error("no reply from servo {id} (timed out)")]
    Timeout {
        /// The servo asked.
        id: u8,
    },
    /// The checksum did not match.
    #[error("corrupt reply from servo {id} (checksum {got:#04x}, expected {want:#04x})")]
    Checksum {
        /// The servo asked.
        id: u8,
        /// The checksum sent.
        got: u8,
        /// The checksum of the bytes.
        want: u8,
    },
    /// Another servo, or a length that does not fit the question.
    #[error("unexpected reply to servo {id}: {what}")]
    Unexpected {
        /// The servo asked.
        id: u8,
        /// What was wrong.
        what: String,
    },
    /// The servo's error byte was set (voltage, angle, overheat, range,
    /// checksum, overload or instruction error bits).
    #[error("servo {id} reports error bits {bits:#010b}")]
    Servo {
        /// The servo.
        id: u8,
        /// Its error byte.
        bits: u8,
    },
    /// The port failed.
    #[error("servo bus: {0}")]
    Io(String),
}

/// Read one status packet of servo `id` carrying `n` parameter bytes from
/// `port` (whose reads time out), skipping bytes before the `FF FF` start.
pub fn read_status(port: &mut dyn Read, id: u8, n: usize) -> Result<Vec<u8>, StatusError> {
    let byte = |port: &mut dyn Read| -> Result<u8, StatusError> {
        let mut b = [0u8; 1];
        match port.read(&mut b) {
            Ok(1) => Ok(b[0]),
            Ok(_) => Err(StatusError::Timeout { id }),
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => Err(StatusError::Timeout { id }),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                Err(StatusError::Timeout { id })
            }
            Err(e) => Err(StatusError::Io(e.to_string())),
        }
    };
    // Start bytes (at most a packet's worth of noise before them).
    let mut run = 0;
    for _ in 0..(n + 64) {
        if byte(port)? == 0xFF {
            run += 1;
            if run == 2 {
                break;
            }
        } else {
            run = 0;
        }
    }
    if run < 2 {
        return Err(StatusError::Unexpected {
            id,
            what: "no packet start".into(),
        });
    }
    let mut rid = byte(port)?;
    while rid == 0xFF {
        rid = byte(port)?;
    }
    let len = byte(port)? as usize;
    if len < 2 {
        return Err(StatusError::Unexpected {
            id,
            what: format!("length {len}"),
        });
    }
    let mut body = vec![rid, len as u8];
    for _ in 0..len - 1 {
        body.push(byte(port)?);
    }
    let sum = byte(port)?;
    let want = checksum(&body);
    if sum != want {
        return Err(StatusError::Checksum { id, got: sum, want });
    }
    if rid != id {
        return Err(StatusError::Unexpected {
            id,
            what: format!("a reply from servo {rid}"),
        });
    }
    if len - 2 != n {
        return Err(StatusError::Unexpected {
            id,
            what: format!("{} parameter bytes, expected {n}", len - 2),
        });
    }
    if body[2] != 0 {
        return Err(StatusError::Servo { id, bits: body[2] });
    }
    Ok(body[3..].to_vec())
}
