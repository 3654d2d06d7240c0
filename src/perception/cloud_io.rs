//! The file boundary of `perception`: reading and writing PLY point clouds
//! (ASCII and binary little-endian; vertex properties `x y z`, optional
//! `nx ny nz`, optional `red green blue`, as Open3D writes them). This is
//! the only file in `perception` that touches the file system.
//!
//! Owns: the PLY header, property types (char/uchar/short/ushort/int/uint/
//! float/double and their `int8`..`float64` aliases), colour scaling (`uchar`
//! 0..255 to 0..1; float colours taken as 0..1). Does not own: meshes (see
//! `mesh`), or dropping NaN points (the caller decides, see
//! [`super::cloud::PointCloud::drop_non_finite`]). Elements other than
//! `vertex` are allowed after it and ignored; before it only elements without
//! list properties are skipped.

use std::path::{Path, PathBuf};

use super::cloud::PointCloud;

/// Why a PLY point cloud could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum PlyProblem {
    /// The file could not be read or written.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// The header is malformed or uses something this reader does not support.
    #[error("bad PLY header: {0}")]
    Header(String),
    /// The vertex data is malformed.
    #[error("bad PLY data: {0}")]
    Data(String),
    /// The file ends before the vertices its header announces.
    #[error("truncated: header announces {expected} vertices, file holds {got}")]
    Truncated {
        /// Vertices announced.
        expected: usize,
        /// Complete vertices found.
        got: usize,
    },
}

/// A PLY file that could not be read or written: the path and the problem.
#[derive(Debug, thiserror::Error)]
#[error("{}: {problem}", path.display())]
pub struct PlyError {
    /// The file.
    pub path: PathBuf,
    /// What is wrong.
    pub problem: PlyProblem,
}

use crate::mesh::ply::Scalar as Ty;

/// (name, count, scalar properties, has a list property)
type Element = (String, usize, Vec<(String, Ty)>, bool);

struct Header {
    binary: bool,
    vertices: usize,
    /// Bytes of fixed-size elements before the vertex element (binary) or
    /// lines (ASCII).
    skip_bytes: usize,
    skip_lines: usize,
    props: Vec<(String, Ty)>,
    data_start: usize,
}

fn parse_header(bytes: &[u8]) -> Result<Header, PlyProblem> {
    let h = |m: String| PlyProblem::Header(m);
    let mut pos = 0usize;
    let mut lines = Vec::new();
    loop {
        let Some(nl) = bytes[pos..].iter().position(|&b| b == b'\n') else {
            return Err(h("no end_header line".into()));
        };
        let line = String::from_utf8_lossy(&bytes[pos..pos + nl])
            .trim()
            .to_string();
        pos += nl + 1;
        if line == "end_header" {
            break;
        }
        lines.push(line);
        if lines.len() > 10_000 {
            return Err(h("header longer than 10000 lines".into()));
        }
    }
    if lines.first().map(String::as_str) != Some("ply") {
        return Err(h("file does not start with 'ply'".into()));
    }
    let mut binary = None;
    // (name, count, props, has_list)
    let mut elements: Vec<Element> = Vec::new();
    for line in &lines[1..] {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.first().copied() {
            Some("format") => {
                binary = Some(match w.get(1).copied() {
                    Some("ascii") => false,
                    Some("binary_little_endian") => true,
                    Some(f) => {
                        return Err(h(format!(
                            "format {f} is not supported (ascii or binary_little_endian)"
                        )))
                    }
                    None => return Err(h("format line without a format".into())),
                })
            }
            Some("element") => {
                let (Some(name), Some(n)) =
                    (w.get(1), w.get(2).and_then(|s| s.parse::<usize>().ok()))
                else {
                    return Err(h(format!("bad element line '{line}'")));
                };
                elements.push((name.to_string(), n, Vec::new(), false));
            }
            Some("property") => {
                let Some(e) = elements.last_mut() else {
                    return Err(h("property before any element".into()));
                };
                if w.get(1) == Some(&"list") {
                    e.3 = true;
                    continue;
                }
                let (Some(t), Some(name)) = (w.get(1).and_then(|t| Ty::parse(t)), w.get(2)) else {
                    return Err(h(format!("bad property line '{line}'")));
                };
                e.2.push((name.to_string(), t));
            }
            Some("comment") | Some("obj_info") | None => {}
            Some(other) => return Err(h(format!("unknown header keyword '{other}'"))),
        }
    }
    let binary = binary.ok_or_else(|| h("no format line".into()))?;
    let mut skip_bytes = 0;
    let mut skip_lines = 0;
    for (name, n, props, list) in elements {
        if name == "vertex" {
            for need in ["x", "y", "z"] {
                if !props.iter().any(|(p, _)| p == need) {
                    return Err(h(format!("vertex element has no property {need}")));
                }
            }
            return Ok(Header {
                binary,
                vertices: n,
                skip_bytes,
                skip_lines,
                props,
                data_start: pos,
            });
        }
        if list && binary {
            return Err(h(format!(
                "element '{name}' with a list property comes before 'vertex'"
            )));
        }
        skip_bytes += n * props.iter().map(|(_, t)| t.size()).sum::<usize>();
        skip_lines += n;
    }
    Err(h("no vertex element".into()))
}

/// Reads a PLY point cloud. Faces and other elements after the vertices are
/// ignored. NaN coordinates are kept (see
/// [`PointCloud::drop_non_finite`]).
pub fn read_ply(path: &Path) -> Result<PointCloud, PlyError> {
    let err = |problem| PlyError {
        path: path.to_path_buf(),
        problem,
    };
    let bytes = std::fs::read(path).map_err(|e| err(PlyProblem::Io(e)))?;
    parse_ply(&bytes).map_err(err)
}

/// Parses the bytes of a PLY point cloud (see [`read_ply`]).
pub fn parse_ply(bytes: &[u8]) -> Result<PointCloud, PlyProblem> {
    let hd = parse_header(bytes)?;
    let idx = |name: &str| hd.props.iter().position(|(p, _)| p == name);
    let xyz = [idx("x"), idx("y"), idx("z")];
    let nrm = [idx("nx"), idx("ny"), idx("nz")];
    let rgb = [idx("red"), idx("green"), idx("blue")];
    let has_n = nrm.iter().all(Option::is_some);
    let has_c = rgb.iter().all(Option::is_some);
    let color_scale: [f64; 3] = [0, 1, 2].map(|k| match rgb[k] {
        Some(i) if hd.props[i].1.is_int() => 1.0 / 255.0,
        _ => 1.0,
    });
    let n = hd.vertices;
    // Guard against absurd header counts before allocating: a binary vertex
    // takes its stride, an ASCII one at least a digit and a separator per
    // property.
    let stride: usize = hd.props.iter().map(|(_, t)| t.size()).sum();
    let min_vertex = if hd.binary {
        stride
    } else {
        2 * hd.props.len()
    }
    .max(1);
    let body_len = bytes.len().saturating_sub(hd.data_start);
    if n.saturating_mul(min_vertex) > body_len {
        return Err(PlyProblem::Truncated {
            expected: n,
            got: body_len / min_vertex,
        });
    }
    let mut points = Vec::with_capacity(n);
    let mut normals = has_n.then(|| Vec::with_capacity(n));
    let mut colors = has_c.then(|| Vec::with_capacity(n));
    let mut row = vec![0f64; hd.props.len()];
    let mut push = |row: &[f64]| {
        let g = |o: [Option<usize>; 3], s: [f64; 3]| {
            [0, 1, 2].map(|k| o[k].map(|i| (row[i] * s[k]) as f32).unwrap_or(0.0))
        };
        points.push(g(xyz, [1.0; 3]));
        if let Some(v) = normals.as_mut() {
            v.push(g(nrm, [1.0; 3]));
        }
        if let Some(v) = colors.as_mut() {
            v.push(g(rgb, color_scale));
        }
    };
    let data = &bytes[hd.data_start..];
    if hd.binary {
        let body = data.get(hd.skip_bytes..).unwrap_or(&[]);
        let got = body.len() / stride.max(1);
        if got < n {
            return Err(PlyProblem::Truncated { expected: n, got });
        }
        for v in 0..n {
            let mut off = v * stride;
            for (k, (_, t)) in hd.props.iter().enumerate() {
                row[k] = t.read_le(&body[off..]);
                off += t.size();
            }
            push(&row);
        }
    } else {
        let text = String::from_utf8_lossy(data);
        let mut lines = text
            .lines()
            .filter(|l| !l.trim().is_empty())
            .skip(hd.skip_lines);
        for v in 0..n {
            let Some(line) = lines.next() else {
                return Err(PlyProblem::Truncated {
                    expected: n,
                    got: v,
                });
            };
            let mut it = line.split_whitespace();
            for (k, slot) in row.iter_mut().enumerate() {
                let tok = it.next().ok_or_else(|| {
                    PlyProblem::Data(format!(
                        "vertex {v}: {} values, expected {}",
                        k,
                        hd.props.len()
                    ))
                })?;
                *slot = parse_num(tok).ok_or_else(|| {
                    PlyProblem::Data(format!("vertex {v}: '{tok}' is not a number"))
                })?;
            }
            push(&row);
        }
    }
    Ok(PointCloud {
        points,
        normals,
        colors,
    })
}

fn parse_num(tok: &str) -> Option<f64> {
    match tok.to_ascii_lowercase().as_str() {
        "nan" | "-nan" => Some(f64::NAN),
        "inf" | "+inf" => Some(f64::INFINITY),
        "-inf" => Some(f64::NEG_INFINITY),
        _ => tok.parse().ok(),
    }
}

/// PLY encoding to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlyFormat {
    /// Text, one vertex per line.
    Ascii,
    /// Binary little-endian (what Open3D writes by default).
    BinaryLittleEndian,
}

/// Serialises a cloud as PLY: `float x y z`, `float nx ny nz` when it has
/// normals, `uchar red green blue` when it has colours (rounded from 0..1).
pub fn ply_bytes(cloud: &PointCloud, format: PlyFormat) -> Vec<u8> {
    let mut out = Vec::with_capacity(cloud.len() * 27 + 256);
    let fmt = match format {
        PlyFormat::Ascii => "ascii",
        PlyFormat::BinaryLittleEndian => "binary_little_endian",
    };
    let mut hdr = format!(
        "ply\nformat {fmt} 1.0\ncomment written by aerograsp\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\n",
        cloud.len()
    );
    if cloud.normals.is_some() {
        hdr.push_str("property float nx\nproperty float ny\nproperty float nz\n");
    }
    if cloud.colors.is_some() {
        hdr.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
    }
    hdr.push_str("end_header\n");
    out.extend_from_slice(hdr.as_bytes());
    let byte = |c: f32| (c.clamp(0.0, 1.0) * 255.0).round() as u8;
    for i in 0..cloud.len() {
        let p = cloud.points[i];
        let n = cloud.normals.as_ref().map(|v| v[i]);
        let c = cloud.colors.as_ref().map(|v| v[i].map(byte));
        match format {
            PlyFormat::BinaryLittleEndian => {
                for v in p.iter().chain(n.iter().flatten()) {
                    out.extend_from_slice(&v.to_le_bytes());
                }
                if let Some(c) = c {
                    out.extend_from_slice(&c);
                }
            }
            PlyFormat::Ascii => {
                let mut line = format!("{} {} {}", p[0], p[1], p[2]);
                if let Some(n) = n {
                    line.push_str(&format!(" {} {} {}", n[0], n[1], n[2]));
                }
                if let Some(c) = c {
                    line.push_str(&format!(" {} {} {}", c[0], c[1], c[2]));
                }
                line.push('\n');
                out.extend_from_slice(line.as_bytes());
            }
        }
    }
    out
}

/// Writes a cloud as PLY (see [`ply_bytes`]) with `fs::write_atomic`.
pub fn write_ply(path: &Path, cloud: &PointCloud, format: PlyFormat) -> Result<(), PlyError> {
    let err = |e: std::io::Error| PlyError {
        path: path.to_path_buf(),
        problem: PlyProblem::Io(e),
    };
    crate::fs::write_atomic(path, &ply_bytes(cloud, format)).map_err(err)
}
