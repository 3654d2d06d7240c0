//! Plain CDR (OMG XCDR1, little endian) as ROS 2 puts it on the wire: a
//! 4-byte encapsulation header `00 01 00 00`, then the fields in order, each
//! primitive aligned to its own size (at most 8) relative to the first byte
//! after the header; strings as a `u32` length that counts the terminating
//! NUL, the bytes and the NUL; sequences as a `u32` element count then the
//! elements; fixed arrays as the elements alone.
//!
//! [`CdrReader::ros1`] reads the ROS 1 serialisation of the same types
//! with the same calls: no header, no alignment, strings as a `u32` length
//! and the bytes (no NUL), and a `seq` in every std_msgs/Header (the
//! message types ask [`CdrReader::is_ros1`]).
//!
//! Owns the byte layout only: no file I/O, no message types (those are in
//! `msgs`). [`CdrReader`] borrows its input and never panics on bad input: a
//! short or malformed buffer is a [`CdrError`].

/// The little-endian plain-CDR encapsulation header ROS 2 writes.
pub const ENCAPSULATION_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// What is wrong with a CDR buffer.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CdrError {
    /// Fewer than 4 bytes: no encapsulation header.
    #[error("CDR buffer of {0} bytes has no 4-byte encapsulation header")]
    NoHeader(usize),
    /// An encapsulation other than plain CDR (big or little endian).
    #[error("unsupported CDR encapsulation {0:02x} {1:02x} (expected 00 00 or 00 01, plain CDR)")]
    Encapsulation(u8, u8),
    /// The buffer ends inside a field.
    #[error("CDR buffer ends at byte {at} while reading {what} ({need} more bytes needed)")]
    Short {
        /// Offset (after the header) where the read started.
        at: usize,
        /// Bytes missing.
        need: usize,
        /// The field being read.
        what: &'static str,
    },
    /// A string without its terminating NUL, or not UTF-8.
    #[error("CDR string at byte {0} is not NUL-terminated UTF-8")]
    BadString(usize),
    /// A sequence or fixed array whose length does not fit the message type.
    #[error("CDR field {what} has length {got}, expected {expected}")]
    Length {
        /// The field.
        what: &'static str,
        /// Length found.
        got: usize,
        /// Length the type requires.
        expected: usize,
    },
    /// A value out of its type's range (e.g. a bool that is not 0 or 1).
    #[error("CDR field {0} has an invalid value")]
    Invalid(&'static str),
}

/// Appends CDR-encoded fields to a byte buffer (header included).
#[derive(Debug, Clone)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

impl CdrWriter {
    /// A writer holding just the little-endian encapsulation header.
    pub fn new() -> Self {
        Self::with_capacity(64)
    }

    /// Like [`CdrWriter::new`] with room for `n` payload bytes.
    pub fn with_capacity(n: usize) -> Self {
        let mut buf = Vec::with_capacity(n + 4);
        buf.extend_from_slice(&ENCAPSULATION_LE);
        CdrWriter { buf }
    }

    fn align(&mut self, n: usize) {
        let pos = self.buf.len() - 4;
        let pad = (n - pos % n) % n;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    /// A `uint8` / `byte` / `char`.
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    /// A `bool` (one byte, 0 or 1).
    pub fn bool(&mut self, v: bool) {
        self.buf.push(v as u8);
    }
    /// A `uint16`.
    pub fn u16(&mut self, v: u16) {
        self.align(2);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// A `uint32`.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// An `int32`.
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// A `uint64`.
    pub fn u64(&mut self, v: u64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// A `float32`.
    pub fn f32(&mut self, v: f32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// A `float64`.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// A `string`: `u32` length counting the NUL, the bytes, the NUL.
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }
    /// A sequence length (`T[]`); the elements follow.
    pub fn seq_len(&mut self, n: usize) {
        self.u32(n as u32);
    }
    /// A `uint8[]` sequence.
    pub fn bytes(&mut self, b: &[u8]) {
        self.seq_len(b.len());
        self.buf.extend_from_slice(b);
    }
    /// A `float64[N]` fixed array (no count).
    pub fn f64_array(&mut self, v: &[f64]) {
        for &x in v {
            self.f64(x);
        }
    }
    /// A `float64[]` sequence.
    pub fn f64_seq(&mut self, v: &[f64]) {
        self.seq_len(v.len());
        self.f64_array(v);
    }
    /// The encoded message, header included.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

/// Reads CDR fields in order from a borrowed buffer.
#[derive(Debug, Clone)]
pub struct CdrReader<'a> {
    data: &'a [u8],
    pos: usize,
    big_endian: bool,
    ros1: bool,
}

impl<'a> CdrReader<'a> {
    /// Check the encapsulation header (plain CDR, either endianness) and
    /// start after it.
    pub fn new(buf: &'a [u8]) -> Result<Self, CdrError> {
        if buf.len() < 4 {
            return Err(CdrError::NoHeader(buf.len()));
        }
        let big_endian = match (buf[0], buf[1]) {
            (0x00, 0x01) => false,
            (0x00, 0x00) => true,
            (a, b) => return Err(CdrError::Encapsulation(a, b)),
        };
        Ok(CdrReader {
            data: &buf[4..],
            pos: 0,
            big_endian,
            ros1: false,
        })
    }

    /// A reader of the ROS 1 serialisation (little endian, packed, no
    /// header): a ROS 1 bag's message data.
    pub fn ros1(buf: &'a [u8]) -> Self {
        CdrReader {
            data: buf,
            pos: 0,
            big_endian: false,
            ros1: true,
        }
    }

    /// Whether this reads the ROS 1 serialisation (std_msgs/Header then
    /// starts with a `uint32 seq`).
    pub fn is_ros1(&self) -> bool {
        self.ros1
    }

    /// Bytes left after the current position.
    pub fn remaining(&self) -> usize {
        self.data.len().saturating_sub(self.pos)
    }

    fn take(&mut self, align: usize, n: usize, what: &'static str) -> Result<&'a [u8], CdrError> {
        let align = if self.ros1 { 1 } else { align };
        let start = self.pos.div_ceil(align) * align;
        let end = start.checked_add(n).ok_or(CdrError::Invalid(what))?;
        if end > self.data.len() {
            return Err(CdrError::Short {
                at: self.pos,
                need: end - self.data.len(),
                what,
            });
        }
        self.pos = end;
        Ok(&self.data[start..end])
    }

    fn arr<const N: usize>(&mut self, what: &'static str) -> Result<[u8; N], CdrError> {
        let s = self.take(N, N, what)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        if self.big_endian {
            a.reverse();
        }
        Ok(a)
    }

    /// A `uint8`.
    pub fn u8(&mut self, what: &'static str) -> Result<u8, CdrError> {
        Ok(self.take(1, 1, what)?[0])
    }
    /// A `bool`; anything but 0 or 1 is an error.
    pub fn bool(&mut self, what: &'static str) -> Result<bool, CdrError> {
        match self.u8(what)? {
            0 => Ok(false),
            1 => Ok(true),
            _ => Err(CdrError::Invalid(what)),
        }
    }
    /// A `uint16`.
    pub fn u16(&mut self, what: &'static str) -> Result<u16, CdrError> {
        Ok(u16::from_le_bytes(self.arr(what)?))
    }
    /// A `uint32`.
    pub fn u32(&mut self, what: &'static str) -> Result<u32, CdrError> {
        Ok(u32::from_le_bytes(self.arr(what)?))
    }
    /// An `int32`.
    pub fn i32(&mut self, what: &'static str) -> Result<i32, CdrError> {
        Ok(i32::from_le_bytes(self.arr(what)?))
    }
    /// A `uint64`.
    pub fn u64(&mut self, what: &'static str) -> Result<u64, CdrError> {
        Ok(u64::from_le_bytes(self.arr(what)?))
    }
    /// A `float32`.
    pub fn f32(&mut self, what: &'static str) -> Result<f32, CdrError> {
        Ok(f32::from_le_bytes(self.arr(what)?))
    }
    /// A `float64`.
    pub fn f64(&mut self, what: &'static str) -> Result<f64, CdrError> {
        Ok(f64::from_le_bytes(self.arr(what)?))
    }
    /// A `string` (length counts the NUL; a zero length is read as empty;
    /// in ROS 1 the length counts the bytes alone).
    pub fn string(&mut self, what: &'static str) -> Result<String, CdrError> {
        let n = self.u32(what)? as usize;
        if n == 0 {
            return Ok(String::new());
        }
        let at = self.pos;
        let s = self.take(1, n, what)?;
        if self.ros1 {
            return std::str::from_utf8(s)
                .map(str::to_owned)
                .map_err(|_| CdrError::BadString(at));
        }
        match s.split_last() {
            Some((0, body)) => std::str::from_utf8(body)
                .map(str::to_owned)
                .map_err(|_| CdrError::BadString(at)),
            _ => Err(CdrError::BadString(at)),
        }
    }
    /// A sequence count; checked against the bytes left assuming each
    /// element takes at least `min_elem_bytes`.
    pub fn seq_len(
        &mut self,
        what: &'static str,
        min_elem_bytes: usize,
    ) -> Result<usize, CdrError> {
        let n = self.u32(what)? as usize;
        if n.saturating_mul(min_elem_bytes.max(1)) > self.remaining() {
            return Err(CdrError::Short {
                at: self.pos,
                need: n.saturating_mul(min_elem_bytes.max(1)) - self.remaining(),
                what,
            });
        }
        Ok(n)
    }
    /// A `uint8[]` sequence, borrowed.
    pub fn bytes(&mut self, what: &'static str) -> Result<&'a [u8], CdrError> {
        let n = self.u32(what)? as usize;
        self.take(1, n, what)
    }
    /// A `float64[N]` fixed array.
    pub fn f64_array<const N: usize>(&mut self, what: &'static str) -> Result<[f64; N], CdrError> {
        let mut a = [0.0; N];
        for x in a.iter_mut() {
            *x = self.f64(what)?;
        }
        Ok(a)
    }
    /// A `float64[]` sequence.
    pub fn f64_seq(&mut self, what: &'static str) -> Result<Vec<f64>, CdrError> {
        let n = self.seq_len(what, 8)?;
        (0..n).map(|_| self.f64(what)).collect()
    }
}
