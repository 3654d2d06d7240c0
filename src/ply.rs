//! The one PLY reader of the library (ASCII, binary little- and
//! big-endian), on the ground floor: the header (format, elements, scalar
//! and list properties of every PLY type and its `int8`..`float64` alias)
//! and a row-by-row read of the body, every value as `f64`. The mesh reader
//! (`mesh::ply`: vertices and faces) and the point-cloud reader
//! (`perception::cloud_io`: positions, normals, colours) are views of it.
//! Owns no geometry and no file access.
//!
//! Absurd counts are refused before anything is allocated: an element
//! announcing more items than the body could hold is `Truncated`.

/// What is wrong with a PLY file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlyError {
    /// The header is malformed or uses something PLY does not have.
    #[error("{}{msg}", line.map(|l| format!("line {l}: ")).unwrap_or_default())]
    Header {
        /// 1-based line, when known.
        line: Option<usize>,
        /// What is wrong.
        msg: String,
    },
    /// A value of the body is malformed.
    #[error("{}{msg}", line.map(|l| format!("line {l}: ")).unwrap_or_default())]
    Data {
        /// 1-based line, for ASCII bodies.
        line: Option<usize>,
        /// What is wrong.
        msg: String,
    },
    /// The body ends before what the header announces.
    #[error("{0}")]
    Truncated(String),
}

fn header_err(line: Option<usize>, msg: impl Into<String>) -> PlyError {
    PlyError::Header {
        line,
        msg: msg.into(),
    }
}

fn data_err(line: Option<usize>, msg: impl Into<String>) -> PlyError {
    PlyError::Data {
        line,
        msg: msg.into(),
    }
}

/// The body's encoding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// `ascii`.
    Ascii,
    /// `binary_little_endian`.
    Little,
    /// `binary_big_endian`.
    Big,
}

/// A PLY scalar property type.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Scalar {
    /// `char`, `int8`.
    I8,
    /// `uchar`, `uint8`.
    U8,
    /// `short`, `int16`.
    I16,
    /// `ushort`, `uint16`.
    U16,
    /// `int`, `int32`.
    I32,
    /// `uint`, `uint32`.
    U32,
    /// `float`, `float32`.
    F32,
    /// `double`, `float64`.
    F64,
}

impl Scalar {
    /// The type of a PLY type name (`float`, `uchar`, `int32`, ...).
    pub fn parse(s: &str) -> Option<Scalar> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }
    /// Bytes of one value.
    pub fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
    /// Whether the type is an integer.
    pub fn is_int(self) -> bool {
        !matches!(self, Scalar::F32 | Scalar::F64)
    }
    /// One little-endian value from the first `size()` bytes of `b`.
    pub fn read_le(self, b: &[u8]) -> f64 {
        let mut a = [0u8; 8];
        a[..self.size()].copy_from_slice(&b[..self.size()]);
        match self {
            Scalar::I8 => a[0] as i8 as f64,
            Scalar::U8 => a[0] as f64,
            Scalar::I16 => i16::from_le_bytes([a[0], a[1]]) as f64,
            Scalar::U16 => u16::from_le_bytes([a[0], a[1]]) as f64,
            Scalar::I32 => i32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Scalar::U32 => u32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Scalar::F32 => f32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Scalar::F64 => f64::from_le_bytes(a),
        }
    }
}

/// One property of an element.
#[derive(Debug, Clone, PartialEq)]
pub enum Property {
    /// A scalar of this type and name.
    Scalar(Scalar, String),
    /// A list: the count's type, the items' type, the name.
    List(Scalar, Scalar, String),
}

impl Property {
    /// The property's name.
    pub fn name(&self) -> &str {
        match self {
            Property::Scalar(_, n) | Property::List(_, _, n) => n,
        }
    }
}

/// An element of the header: its name, item count and properties.
#[derive(Debug, Clone, PartialEq)]
pub struct Element {
    /// `vertex`, `face`, ...
    pub name: String,
    /// Items announced.
    pub count: usize,
    /// Properties in file order.
    pub props: Vec<Property>,
}

impl Element {
    /// The position and type of the scalar property `name`.
    pub fn scalar(&self, name: &str) -> Option<(usize, Scalar)> {
        self.props.iter().enumerate().find_map(|(i, p)| match p {
            Property::Scalar(t, n) if n == name => Some((i, *t)),
            _ => None,
        })
    }

    /// The position of the list property `name`.
    pub fn list(&self, name: &str) -> Option<usize> {
        self.props
            .iter()
            .position(|p| matches!(p, Property::List(_, _, n) if n == name))
    }
}

/// A parsed header and where the body starts.
#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    /// The body's encoding.
    pub format: Format,
    /// Elements in file order.
    pub elements: Vec<Element>,
    /// Byte offset of the body.
    body: usize,
    /// Lines of the header (for ASCII line numbers).
    lines: usize,
}

/// Parses the header of `bytes` and checks every element's count against
/// the body's size.
pub fn parse_header(bytes: &[u8]) -> Result<Header, PlyError> {
    if !(bytes.starts_with(b"ply\n") || bytes.starts_with(b"ply\r\n")) {
        return Err(header_err(
            Some(1),
            "not a PLY file (it does not start with 'ply')",
        ));
    }
    let mut pos = 0usize;
    let mut lines: Vec<&str> = Vec::new();
    loop {
        let Some(nl) = bytes[pos..].iter().position(|&b| b == b'\n') else {
            return Err(PlyError::Truncated(
                "PLY header has no 'end_header' line".into(),
            ));
        };
        let line = std::str::from_utf8(&bytes[pos..pos + nl])
            .map_err(|_| header_err(Some(lines.len() + 1), "PLY header is not text"))?
            .trim_end_matches('\r');
        pos += nl + 1;
        lines.push(line);
        if line.trim() == "end_header" {
            break;
        }
        if lines.len() > 10_000 {
            return Err(header_err(
                None,
                "PLY header has no 'end_header' in 10,000 lines",
            ));
        }
    }
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    for (i, line) in lines.iter().enumerate().skip(1) {
        let ln = Some(i + 1);
        let t: Vec<&str> = line.split_whitespace().collect();
        match t.first().copied() {
            None | Some("comment") | Some("obj_info") | Some("end_header") => {}
            Some("format") => {
                format = Some(match t.get(1).copied() {
                    Some("ascii") => Format::Ascii,
                    Some("binary_little_endian") => Format::Little,
                    Some("binary_big_endian") => Format::Big,
                    other => {
                        return Err(header_err(
                            ln,
                            format!("unknown PLY format {:?}", other.unwrap_or("")),
                        ))
                    }
                });
            }
            Some("element") => {
                if t.len() != 3 {
                    return Err(header_err(ln, "'element' needs a name and a count"));
                }
                let count = t[2].parse::<usize>().map_err(|_| {
                    header_err(ln, format!("element count '{}' is not a number", t[2]))
                })?;
                elements.push(Element {
                    name: t[1].to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            Some("property") => {
                let Some(el) = elements.last_mut() else {
                    return Err(header_err(ln, "'property' before any 'element'"));
                };
                let bad = || header_err(ln, format!("bad property line '{line}'"));
                let prop = if t.get(1) == Some(&"list") {
                    if t.len() != 5 {
                        return Err(bad());
                    }
                    let c = Scalar::parse(t[2]).ok_or_else(bad)?;
                    let v = Scalar::parse(t[3]).ok_or_else(bad)?;
                    Property::List(c, v, t[4].to_string())
                } else {
                    if t.len() != 3 {
                        return Err(bad());
                    }
                    Property::Scalar(Scalar::parse(t[1]).ok_or_else(bad)?, t[2].to_string())
                };
                el.props.push(prop);
            }
            Some(other) => {
                return Err(header_err(
                    ln,
                    format!("unknown PLY header keyword '{other}'"),
                ))
            }
        }
    }
    let format = format.ok_or_else(|| header_err(None, "PLY header has no 'format' line"))?;
    // Guard against absurd counts before anything is allocated: a binary
    // item takes at least a byte per property, an ASCII one a digit and a
    // separator.
    let body_len = bytes.len() - pos;
    let min_size = if format == Format::Ascii { 2 } else { 1 };
    for e in &elements {
        if e.count.saturating_mul(e.props.len().max(1) * min_size) > body_len.saturating_mul(2) + 16
        {
            return Err(PlyError::Truncated(format!(
                "PLY header announces {} '{}' elements but the body has only {body_len} bytes",
                e.count, e.name
            )));
        }
    }
    Ok(Header {
        format,
        elements,
        body: pos,
        lines: lines.len(),
    })
}

impl Header {
    /// The element named `name` and its position.
    pub fn element(&self, name: &str) -> Option<(usize, &Element)> {
        self.elements
            .iter()
            .enumerate()
            .find(|(_, e)| e.name == name)
    }

    /// Reads the body of `bytes` (the file the header came from) element by
    /// element up to and including element `last`, calling `row(element,
    /// item, scalars, lists)` for every item: `scalars[p]` is property
    /// `p`'s value (a list's length for a list), `lists[p]` a list
    /// property's items (empty for a scalar). Elements after `last` are not
    /// read.
    pub fn read_rows(
        &self,
        bytes: &[u8],
        last: usize,
        mut row: impl FnMut(usize, usize, &[f64], &[Vec<f64>]) -> Result<(), PlyError>,
    ) -> Result<(), PlyError> {
        let body = bytes.get(self.body..).unwrap_or(&[]);
        let mut reader: Box<dyn ValueReader> = match self.format {
            Format::Ascii => Box::new(AsciiReader::new(body, self.lines)?),
            Format::Little | Format::Big => Box::new(BinReader {
                data: body,
                at: 0,
                big: self.format == Format::Big,
            }),
        };
        for (ei, e) in self
            .elements
            .iter()
            .enumerate()
            .take(last.saturating_add(1))
        {
            let mut scalars = vec![0.0f64; e.props.len()];
            let mut lists: Vec<Vec<f64>> = vec![Vec::new(); e.props.len()];
            for item in 0..e.count {
                for (pi, p) in e.props.iter().enumerate() {
                    match p {
                        Property::Scalar(s, _) => scalars[pi] = reader.read(*s, &e.name, item)?,
                        Property::List(c, v, _) => {
                            let n = reader.read(*c, &e.name, item)?;
                            if !(0.0..=1e6).contains(&n) || n.fract() != 0.0 {
                                return Err(data_err(
                                    reader.line(),
                                    format!("{} {item}: bad list length {n}", e.name),
                                ));
                            }
                            scalars[pi] = n;
                            let l = &mut lists[pi];
                            l.clear();
                            for _ in 0..n as usize {
                                l.push(reader.read(*v, &e.name, item)?);
                            }
                        }
                    }
                }
                row(ei, item, &scalars, &lists)?;
            }
        }
        Ok(())
    }
}

/// An ASCII number, with the spellings of non-finite values other writers
/// use (`nan`, `-nan`, `inf`, `-inf`).
fn parse_num(tok: &str) -> Option<f64> {
    match tok.to_ascii_lowercase().as_str() {
        "nan" | "-nan" => Some(f64::NAN),
        "inf" | "+inf" => Some(f64::INFINITY),
        "-inf" => Some(f64::NEG_INFINITY),
        _ => tok.parse().ok(),
    }
}

trait ValueReader {
    fn read(&mut self, s: Scalar, element: &str, item: usize) -> Result<f64, PlyError>;
    fn line(&self) -> Option<usize>;
}

struct BinReader<'a> {
    data: &'a [u8],
    at: usize,
    big: bool,
}

impl ValueReader for BinReader<'_> {
    fn read(&mut self, s: Scalar, element: &str, item: usize) -> Result<f64, PlyError> {
        let n = s.size();
        let Some(b) = self.data.get(self.at..self.at + n) else {
            return Err(PlyError::Truncated(format!(
                "PLY body ends inside {element} {item}"
            )));
        };
        self.at += n;
        if self.big {
            let mut a = [0u8; 8];
            a[..n].copy_from_slice(b);
            a[..n].reverse();
            return Ok(s.read_le(&a));
        }
        Ok(s.read_le(b))
    }
    fn line(&self) -> Option<usize> {
        None
    }
}

struct AsciiReader<'a> {
    lines: std::iter::Enumerate<std::str::Lines<'a>>,
    current: std::str::SplitWhitespace<'a>,
    line_no: usize,
    header_lines: usize,
}

impl<'a> AsciiReader<'a> {
    fn new(body: &'a [u8], header_lines: usize) -> Result<Self, PlyError> {
        let text = std::str::from_utf8(body)
            .map_err(|_| data_err(None, "ASCII PLY body is not valid UTF-8"))?;
        Ok(AsciiReader {
            lines: text.lines().enumerate(),
            current: "".split_whitespace(),
            line_no: header_lines,
            header_lines,
        })
    }
}

impl ValueReader for AsciiReader<'_> {
    fn read(&mut self, s: Scalar, element: &str, item: usize) -> Result<f64, PlyError> {
        loop {
            if let Some(tok) = self.current.next() {
                let v = parse_num(tok).ok_or_else(|| {
                    data_err(Some(self.line_no), format!("'{tok}' is not a number"))
                })?;
                if matches!(s, Scalar::F32) {
                    // A `float` property holds single precision, as in a binary file.
                    return Ok(v as f32 as f64);
                }
                if s.is_int() && v.fract() != 0.0 {
                    return Err(data_err(
                        Some(self.line_no),
                        format!("'{tok}' is not an integer"),
                    ));
                }
                return Ok(v);
            }
            match self.lines.next() {
                Some((i, l)) => {
                    self.line_no = self.header_lines + i + 1;
                    self.current = l.split_whitespace();
                }
                None => {
                    return Err(PlyError::Truncated(format!(
                        "PLY body ends inside {element} {item}"
                    )))
                }
            }
        }
    }
    fn line(&self) -> Option<usize> {
        Some(self.line_no)
    }
}
