//! PLY reader (ASCII, binary little- and big-endian) into a [`RawMesh`](super::RawMesh).
//!
//! Reads the `vertex` element's `x`, `y`, `z` and the `face` element's
//! `vertex_indices` (or `vertex_index`) list; every other property and
//! element is parsed and skipped. Polygons are fan-triangulated.

use super::{MeshProblem, RawMesh};

#[derive(Clone, Copy, PartialEq)]
enum Format {
    Ascii,
    Little,
    Big,
}

/// A PLY scalar property type (shared with `perception::cloud_io`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    /// The type of a PLY type name (`float`, `uchar`, `int32`, ...).
    pub(crate) fn parse(s: &str) -> Option<Scalar> {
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
    pub(crate) fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
    /// Whether the type is an integer.
    pub(crate) fn is_int(self) -> bool {
        !matches!(self, Scalar::F32 | Scalar::F64)
    }
    /// One little-endian value from the first `size()` bytes of `b`.
    pub(crate) fn read_le(self, b: &[u8]) -> f64 {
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

enum Property {
    Scalar(Scalar, String),
    List(Scalar, Scalar, String),
}

struct Element {
    name: String,
    count: usize,
    props: Vec<Property>,
}

fn perr(line: Option<usize>, msg: impl Into<String>) -> MeshProblem {
    MeshProblem::Parse {
        line,
        msg: msg.into(),
    }
}

pub(super) fn parse(bytes: &[u8]) -> Result<RawMesh, MeshProblem> {
    if !(bytes.starts_with(b"ply\n") || bytes.starts_with(b"ply\r\n")) {
        return Err(perr(
            Some(1),
            "not a PLY file (it does not start with 'ply')",
        ));
    }
    // Header: ASCII lines up to and including "end_header".
    let mut pos = 0usize;
    let mut lines: Vec<&str> = Vec::new();
    loop {
        let Some(nl) = bytes[pos..].iter().position(|&b| b == b'\n') else {
            return Err(MeshProblem::Truncated(
                "PLY header has no 'end_header' line".into(),
            ));
        };
        let line = std::str::from_utf8(&bytes[pos..pos + nl])
            .map_err(|_| perr(Some(lines.len() + 1), "PLY header is not text"))?
            .trim_end_matches('\r');
        pos += nl + 1;
        lines.push(line);
        if line.trim() == "end_header" {
            break;
        }
        if lines.len() > 10_000 {
            return Err(perr(None, "PLY header has no 'end_header' in 10,000 lines"));
        }
    }
    if lines[0].trim() != "ply" {
        return Err(perr(Some(1), "not a PLY file (first line is not 'ply')"));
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
                        return Err(perr(
                            ln,
                            format!("unknown PLY format {:?}", other.unwrap_or("")),
                        ))
                    }
                });
            }
            Some("element") => {
                if t.len() != 3 {
                    return Err(perr(ln, "'element' needs a name and a count"));
                }
                let count = t[2]
                    .parse::<usize>()
                    .map_err(|_| perr(ln, format!("element count '{}' is not a number", t[2])))?;
                elements.push(Element {
                    name: t[1].to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            Some("property") => {
                let Some(el) = elements.last_mut() else {
                    return Err(perr(ln, "'property' before any 'element'"));
                };
                let bad = || perr(ln, format!("bad property line '{line}'"));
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
            Some(other) => return Err(perr(ln, format!("unknown PLY header keyword '{other}'"))),
        }
    }
    let format = format.ok_or_else(|| perr(None, "PLY header has no 'format' line"))?;
    let vertex = elements
        .iter()
        .find(|e| e.name == "vertex")
        .ok_or_else(|| perr(None, "PLY has no 'vertex' element"))?;
    let xyz: Vec<usize> = ["x", "y", "z"]
        .iter()
        .map(|n| {
            vertex
                .props
                .iter()
                .position(|p| matches!(p, Property::Scalar(_, name) if name == n))
                .ok_or_else(|| perr(None, format!("PLY vertex element has no scalar '{n}'")))
        })
        .collect::<Result<_, _>>()?;
    // Guard against absurd counts before allocating.
    let body_len = bytes.len() - pos;
    for e in &elements {
        let min_size = if format == Format::Ascii { 2 } else { 1 };
        if e.count.saturating_mul(e.props.len().max(1) * min_size) > body_len.saturating_mul(2) + 16
        {
            return Err(MeshProblem::Truncated(format!(
                "PLY header announces {} '{}' elements but the body has only {body_len} bytes",
                e.count, e.name
            )));
        }
    }

    let mut reader: Box<dyn ValueReader> = match format {
        Format::Ascii => Box::new(AsciiReader::new(&bytes[pos..], lines.len())?),
        Format::Little => Box::new(BinReader {
            data: &bytes[pos..],
            at: 0,
            big: false,
        }),
        Format::Big => Box::new(BinReader {
            data: &bytes[pos..],
            at: 0,
            big: true,
        }),
    };
    let mut raw = RawMesh::default();
    for e in &elements {
        let is_vertex = e.name == "vertex";
        let is_face = e.name == "face";
        if is_vertex {
            raw.positions.reserve(e.count);
        }
        let mut row = vec![0.0f64; e.props.len()];
        let mut list: Vec<f64> = Vec::new();
        for item in 0..e.count {
            let mut face_list: Option<Vec<f64>> = None;
            for (pi, p) in e.props.iter().enumerate() {
                match p {
                    Property::Scalar(s, _) => row[pi] = reader.read(*s, &e.name, item)?,
                    Property::List(c, v, name) => {
                        let n = reader.read(*c, &e.name, item)?;
                        if !(0.0..=1e6).contains(&n) || n.fract() != 0.0 {
                            return Err(perr(
                                reader.line(),
                                format!("{} {item}: bad list length {n}", e.name),
                            ));
                        }
                        list.clear();
                        for _ in 0..n as usize {
                            list.push(reader.read(*v, &e.name, item)?);
                        }
                        if is_face && (name == "vertex_indices" || name == "vertex_index") {
                            face_list = Some(list.clone());
                        }
                    }
                }
            }
            if is_vertex {
                raw.positions.push([row[xyz[0]], row[xyz[1]], row[xyz[2]]]);
            }
            if is_face {
                let Some(idx) = face_list else {
                    return Err(perr(None, "PLY face element has no 'vertex_indices' list"));
                };
                if idx.len() < 3 {
                    return Err(perr(
                        reader.line(),
                        format!("face {item} has {} vertices", idx.len()),
                    ));
                }
                let as_index = |x: f64| -> u64 {
                    if x < 0.0 || x.fract() != 0.0 {
                        u64::MAX
                    } else {
                        x as u64
                    }
                };
                for k in 1..idx.len() - 1 {
                    raw.faces
                        .push([as_index(idx[0]), as_index(idx[k]), as_index(idx[k + 1])]);
                }
            }
        }
    }
    Ok(raw)
}

trait ValueReader {
    fn read(&mut self, s: Scalar, element: &str, item: usize) -> Result<f64, MeshProblem>;
    fn line(&self) -> Option<usize>;
}

struct BinReader<'a> {
    data: &'a [u8],
    at: usize,
    big: bool,
}

impl ValueReader for BinReader<'_> {
    fn read(&mut self, s: Scalar, element: &str, item: usize) -> Result<f64, MeshProblem> {
        let n = s.size();
        let Some(b) = self.data.get(self.at..self.at + n) else {
            return Err(MeshProblem::Truncated(format!(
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
    fn new(body: &'a [u8], header_lines: usize) -> Result<Self, MeshProblem> {
        let text = std::str::from_utf8(body)
            .map_err(|_| perr(None, "ASCII PLY body is not valid UTF-8"))?;
        Ok(AsciiReader {
            lines: text.lines().enumerate(),
            current: "".split_whitespace(),
            line_no: header_lines,
            header_lines,
        })
    }
}

impl ValueReader for AsciiReader<'_> {
    fn read(&mut self, s: Scalar, element: &str, item: usize) -> Result<f64, MeshProblem> {
        loop {
            if let Some(tok) = self.current.next() {
                let v = tok
                    .parse::<f64>()
                    .map_err(|_| perr(Some(self.line_no), format!("'{tok}' is not a number")))?;
                if matches!(s, Scalar::F32) {
                    // A `float` property holds single precision, as in a binary file.
                    return Ok(v as f32 as f64);
                }
                if s.is_int() && v.fract() != 0.0 {
                    return Err(perr(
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
                    return Err(MeshProblem::Truncated(format!(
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
