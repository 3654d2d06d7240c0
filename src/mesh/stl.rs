//! STL reader, binary and ASCII, into a [`RawMesh`](super::RawMesh).
//!
//! A file is binary when its size is exactly `84 + 50 n` for the triangle
//! count `n` in its header; otherwise it is ASCII when it starts with
//! `solid`; otherwise it is a truncated (or padded) binary file. Facet
//! normals in the file are ignored: normals come from the winding. ASCII
//! coordinates are rounded to f32, the precision of the format.

use super::{parse_f64, MeshProblem, RawMesh};

pub(super) fn parse(bytes: &[u8]) -> Result<RawMesh, MeshProblem> {
    if bytes.len() >= 84 {
        let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as u64;
        let expected = 84 + 50 * n;
        if expected == bytes.len() as u64 {
            return Ok(parse_binary(&bytes[84..], n as usize));
        }
        if !looks_ascii(bytes) {
            return Err(MeshProblem::Truncated(format!(
                "binary STL header announces {n} triangles ({expected} bytes) but the file has {} bytes",
                bytes.len()
            )));
        }
    } else if !looks_ascii(bytes) {
        return Err(MeshProblem::Truncated(format!(
            "{} bytes is shorter than a binary STL header (84 bytes) and the file is not ASCII STL",
            bytes.len()
        )));
    }
    parse_ascii(bytes)
}

fn looks_ascii(bytes: &[u8]) -> bool {
    let head = &bytes[..bytes.len().min(512)];
    let start = head
        .iter()
        .position(|b| !b.is_ascii_whitespace())
        .unwrap_or(0);
    head[start..].starts_with(b"solid") && std::str::from_utf8(bytes).is_ok()
}

fn parse_binary(body: &[u8], n: usize) -> RawMesh {
    let mut positions = Vec::with_capacity(3 * n);
    let mut faces = Vec::with_capacity(n);
    for (t, rec) in body.chunks_exact(50).enumerate() {
        for v in 0..3 {
            let off = 12 + 12 * v;
            let c = |k: usize| {
                let o = off + 4 * k;
                f32::from_le_bytes([rec[o], rec[o + 1], rec[o + 2], rec[o + 3]]) as f64
            };
            positions.push([c(0), c(1), c(2)]);
        }
        let b = 3 * t as u64;
        faces.push([b, b + 1, b + 2]);
    }
    RawMesh { positions, faces }
}

fn parse_ascii(bytes: &[u8]) -> Result<RawMesh, MeshProblem> {
    // looks_ascii checked UTF-8 validity.
    let text = std::str::from_utf8(bytes).map_err(|_| MeshProblem::Parse {
        line: None,
        msg: "ASCII STL is not valid UTF-8".into(),
    })?;
    let mut raw = RawMesh::default();
    let mut in_facet: Option<(usize, usize)> = None; // (line of `facet`, vertices seen)
    let mut ended = false;
    for (i, line) in text.lines().enumerate() {
        let ln = i + 1;
        let mut tok = line.split_whitespace();
        let Some(word) = tok.next() else { continue };
        match word {
            "solid" if raw.faces.is_empty() && in_facet.is_none() => {}
            "facet" => {
                if in_facet.is_some() {
                    return Err(parse_err(ln, "'facet' inside another facet"));
                }
                in_facet = Some((ln, 0));
            }
            "outer" | "endloop" => {}
            "vertex" => {
                let Some((_, seen)) = in_facet.as_mut() else {
                    return Err(parse_err(ln, "'vertex' outside a facet"));
                };
                let mut c = [0.0; 3];
                for (k, slot) in c.iter_mut().enumerate() {
                    let t = tok
                        .next()
                        .ok_or_else(|| parse_err(ln, "vertex needs 3 coordinates"))?;
                    // STL coordinates are single precision (binary STL is
                    // f32 by definition): ASCII values are rounded the same way.
                    *slot = parse_f64(t, ln, ["x", "y", "z"][k])? as f32 as f64;
                }
                *seen += 1;
                if *seen > 3 {
                    return Err(parse_err(ln, "facet with more than 3 vertices"));
                }
                raw.positions.push(c);
            }
            "endfacet" => {
                let Some((_, seen)) = in_facet.take() else {
                    return Err(parse_err(ln, "'endfacet' without 'facet'"));
                };
                if seen != 3 {
                    return Err(parse_err(ln, &format!("facet with {seen} vertices")));
                }
                let b = raw.positions.len() as u64 - 3;
                raw.faces.push([b, b + 1, b + 2]);
            }
            "endsolid" => {
                ended = true;
                break;
            }
            other => {
                return Err(parse_err(ln, &format!("unexpected '{other}' in ASCII STL")));
            }
        }
    }
    if let Some((ln, _)) = in_facet {
        return Err(MeshProblem::Truncated(format!(
            "ASCII STL ends inside the facet opened on line {ln}"
        )));
    }
    if !ended {
        return Err(MeshProblem::Truncated(
            "ASCII STL has no 'endsolid' line".into(),
        ));
    }
    Ok(raw)
}

fn parse_err(line: usize, msg: &str) -> MeshProblem {
    MeshProblem::Parse {
        line: Some(line),
        msg: msg.to_string(),
    }
}
