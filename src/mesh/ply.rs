//! The mesh view of the one PLY reader ([`crate::ply`]): the `vertex`
//! element's `x`, `y`, `z` and the `face` element's `vertex_indices` (or
//! `vertex_index`) list into a [`RawMesh`](super::RawMesh); every other
//! property and element is parsed and skipped. Polygons are
//! fan-triangulated.

use super::{MeshProblem, RawMesh};
use crate::ply::{self, PlyError};

fn perr(line: Option<usize>, msg: impl Into<String>) -> MeshProblem {
    MeshProblem::Parse {
        line,
        msg: msg.into(),
    }
}

impl From<PlyError> for MeshProblem {
    fn from(e: PlyError) -> Self {
        match e {
            PlyError::Header { line, msg } | PlyError::Data { line, msg } => {
                MeshProblem::Parse { line, msg }
            }
            PlyError::Truncated(s) => MeshProblem::Truncated(s),
        }
    }
}

pub(super) fn parse(bytes: &[u8]) -> Result<RawMesh, MeshProblem> {
    let h = ply::parse_header(bytes)?;
    let (vi, vertex) = h
        .element("vertex")
        .ok_or_else(|| perr(None, "PLY has no 'vertex' element"))?;
    let mut xyz = [0usize; 3];
    for (k, n) in ["x", "y", "z"].iter().enumerate() {
        xyz[k] = vertex
            .scalar(n)
            .ok_or_else(|| perr(None, format!("PLY vertex element has no scalar '{n}'")))?
            .0;
    }
    let face = match h.element("face") {
        Some((fi, e)) => {
            let list = e.list("vertex_indices").or_else(|| e.list("vertex_index"));
            match list {
                Some(li) => Some((fi, li)),
                None if e.count > 0 => {
                    return Err(perr(None, "PLY face element has no 'vertex_indices' list"))
                }
                None => None,
            }
        }
        None => None,
    };
    let mut raw = RawMesh::default();
    raw.positions.reserve(vertex.count);
    let as_index = |x: f64| -> u64 {
        if x < 0.0 || x.fract() != 0.0 {
            u64::MAX
        } else {
            x as u64
        }
    };
    h.read_rows(bytes, usize::MAX, |ei, item, s, lists| {
        if ei == vi {
            raw.positions.push([s[xyz[0]], s[xyz[1]], s[xyz[2]]]);
        } else if let Some((_, li)) = face.filter(|(fi, _)| *fi == ei) {
            let idx = &lists[li];
            if idx.len() < 3 {
                return Err(PlyError::Data {
                    line: None,
                    msg: format!("face {item} has {} vertices", idx.len()),
                });
            }
            for k in 1..idx.len() - 1 {
                raw.faces
                    .push([as_index(idx[0]), as_index(idx[k]), as_index(idx[k + 1])]);
            }
        }
        Ok(())
    })?;
    Ok(raw)
}
