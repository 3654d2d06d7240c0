//! Wavefront OBJ reader (through `tobj`) into a [`RawMesh`](super::RawMesh).
//!
//! All objects and groups of the file are merged into one mesh; polygons are
//! triangulated by tobj; materials are never opened (a grasp needs geometry
//! only), so a missing `.mtl` file is not an error.

use super::{MeshProblem, RawMesh};

pub(super) fn parse(bytes: &[u8]) -> Result<RawMesh, MeshProblem> {
    if std::str::from_utf8(bytes).is_err() {
        return Err(MeshProblem::Parse {
            line: None,
            msg: "OBJ file is not text".into(),
        });
    }
    // tobj drops an 'f' line of 1 or 2 vertices as a point or a line; the
    // OBJ format gives a face at least 3, so such a line is an error here.
    let text = String::from_utf8_lossy(bytes);
    for (i, line) in text.lines().enumerate() {
        let mut tok = line.split_whitespace();
        if tok.next() == Some("f") {
            let n = tok.count();
            if n < 3 {
                return Err(MeshProblem::Parse {
                    line: Some(i + 1),
                    msg: format!("an 'f' line has {n} vertices; a face needs at least 3"),
                });
            }
        }
    }
    let opts = tobj::LoadOptions {
        single_index: false,
        triangulate: true,
        ignore_points: true,
        ignore_lines: true,
    };
    let mut reader = std::io::BufReader::new(bytes);
    let (models, _materials) =
        tobj::load_obj_buf(&mut reader, &opts, |_| Ok((Vec::new(), Default::default()))).map_err(
            |e| MeshProblem::Parse {
                line: None,
                msg: format!("OBJ: {}", describe(&e)),
            },
        )?;
    let mut raw = RawMesh::default();
    for m in &models {
        let base = raw.positions.len() as u64;
        for p in m.mesh.positions.chunks_exact(3) {
            raw.positions.push([p[0], p[1], p[2]]);
        }
        for t in m.mesh.indices.chunks_exact(3) {
            raw.faces
                .push([base + t[0] as u64, base + t[1] as u64, base + t[2] as u64]);
        }
    }
    Ok(raw)
}

fn describe(e: &tobj::LoadError) -> String {
    use tobj::LoadError as E;
    match e {
        E::PositionParseError => "a 'v' line has an unreadable coordinate".into(),
        E::FaceParseError => "an 'f' line is malformed".into(),
        E::FaceVertexOutOfBounds => "a face refers to a vertex that does not exist".into(),
        E::FaceTexCoordOutOfBounds => {
            "a face refers to a texture coordinate that does not exist".into()
        }
        E::FaceNormalOutOfBounds => "a face refers to a normal that does not exist".into(),
        E::NormalParseError => "a 'vn' line is malformed".into(),
        E::TexcoordParseError => "a 'vt' line is malformed".into(),
        E::InvalidObjectName => "an 'o' line has no name".into(),
        E::InvalidPolygon => "a polygon has fewer than 3 vertices".into(),
        E::ReadError => "read error".into(),
        other => format!("{other}"),
    }
}
