//! Wavefront OBJ reader (through `tobj`) into a [`RawMesh`](super::RawMesh).
//!
//! All objects and groups of the file are merged into one mesh; polygons are
//! triangulated by tobj. [`parse`] never opens materials (a grasp needs
//! geometry only), so a missing `.mtl` file is not an error there;
//! [`parse_with_materials`] also gives each face's material and texture
//! coordinates, for `super::appearance`.

use super::{MeshProblem, RawMesh};

pub(super) fn parse(bytes: &[u8]) -> Result<RawMesh, MeshProblem> {
    parse_with_materials(bytes, &|_| Ok((Vec::new(), Default::default()))).map(|p| p.raw)
}

/// What one raw face of the file looks like: its material (index into
/// [`Parsed::materials`], `None` when it has none) and the texture
/// coordinates of its corners (`None` when the file gives none).
#[derive(Debug, Clone, Copy)]
pub(super) struct FaceLook {
    pub material: Option<u32>,
    pub uv: Option<[[f32; 2]; 3]>,
}

/// The whole file: triangles, each face's look, and the materials.
pub(super) struct Parsed {
    pub raw: RawMesh,
    pub looks: Vec<FaceLook>,
    pub materials: Vec<tobj::Material>,
}

/// [`parse`] with the materials: `load_mtl` opens a material library named
/// by an `mtllib` line (the name as written in the file).
pub(super) fn parse_with_materials(
    bytes: &[u8],
    load_mtl: &dyn Fn(&std::path::Path) -> tobj::MTLLoadResult,
) -> Result<Parsed, MeshProblem> {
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
    let (models, materials) =
        tobj::load_obj_buf(&mut reader, &opts, |p| load_mtl(p)).map_err(|e| {
            MeshProblem::Parse {
                line: None,
                msg: format!("OBJ: {}", describe(&e)),
            }
        })?;
    let materials = materials.map_err(|e| MeshProblem::Parse {
        line: None,
        msg: format!("material library: {}", describe(&e)),
    })?;
    let mut raw = RawMesh::default();
    let mut looks = Vec::new();
    for m in &models {
        let base = raw.positions.len() as u64;
        for p in m.mesh.positions.chunks_exact(3) {
            raw.positions.push([p[0], p[1], p[2]]);
        }
        let material = m
            .mesh
            .material_id
            .filter(|&k| k < materials.len())
            .map(|k| k as u32);
        let tc = &m.mesh.texcoords;
        let ti = &m.mesh.texcoord_indices;
        let has_uv = !tc.is_empty() && ti.len() == m.mesh.indices.len();
        for (f, t) in m.mesh.indices.chunks_exact(3).enumerate() {
            raw.faces
                .push([base + t[0] as u64, base + t[1] as u64, base + t[2] as u64]);
            let uv = has_uv
                .then(|| {
                    let corner = |k: usize| {
                        let j = ti[3 * f + k] as usize;
                        Some([*tc.get(2 * j)? as f32, *tc.get(2 * j + 1)? as f32])
                    };
                    Some([corner(0)?, corner(1)?, corner(2)?])
                })
                .flatten();
            looks.push(FaceLook { material, uv });
        }
    }
    Ok(Parsed {
        raw,
        looks,
        materials,
    })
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
