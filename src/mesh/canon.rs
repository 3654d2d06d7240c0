//! The canonical form of a mesh: raw triangles validated (finite
//! coordinates, indices in range), converted to metres, welded exactly
//! (one vertex per distinct bit pattern), degenerate faces dropped,
//! vertices renumbered by first use, and a closed mesh oriented outward;
//! with the report of what was found. Owns the canonicalisation; not the
//! file formats (`mesh::obj`, `mesh::stl`, `mesh::ply`).

use nalgebra::Point3;

use super::{Mesh, MeshProblem, MeshReport, RawMesh, Units};

/// Largest extent (m) above which metres look like millimetres.
const MAX_PLAUSIBLE_METRES: f64 = 5.0;
/// Smallest extent (m) below which millimetres look like metres.
const MIN_PLAUSIBLE_MM_EXTENT: f64 = 0.005;
/// Validate, convert, weld and orient raw triangles (see the module docs).
pub fn canonicalize(raw: RawMesh, units: Units) -> Result<(Mesh, MeshReport), MeshProblem> {
    canonicalize_tracked(raw, units).map(|(m, r, _)| (m, r))
}

/// [`canonicalize`], also giving for each kept face the index of the raw
/// face it came from (faces keep their order; when `report.flipped` every
/// face's corners 1 and 2 were swapped).
pub(crate) fn canonicalize_tracked(
    raw: RawMesh,
    units: Units,
) -> Result<(Mesh, MeshReport, Vec<u32>), MeshProblem> {
    check_raw(&raw)?;
    let n = raw.positions.len();
    let scale = units.to_metres();
    let canon = |c: f64| {
        let v = c * scale;
        if v == 0.0 {
            0.0
        } else {
            v
        }
    };
    let positions: Vec<[f64; 3]> = raw
        .positions
        .iter()
        .map(|p| [canon(p[0]), canon(p[1]), canon(p[2])])
        .collect();

    let (weld_of, welded_pos) = weld(&positions);
    let Kept {
        vertices,
        faces,
        kept,
        degenerate,
    } = drop_degenerate(&raw.faces, &weld_of, &welded_pos);
    if faces.is_empty() {
        return Err(MeshProblem::NoFaces { degenerate });
    }

    let edges = edge_census(&faces);
    let mut mesh = Mesh { vertices, faces };
    let mut volume = mesh.signed_volume();
    let watertight = edges.boundary == 0 && edges.non_manifold == 0 && edges.misoriented == 0;
    let flipped = watertight && volume < 0.0;
    if flipped {
        for f in &mut mesh.faces {
            f.swap(1, 2);
        }
        volume = -volume;
    }
    let extent = mesh.extent();
    let warnings = warnings(units, &extent, &edges, watertight, degenerate);
    let report = MeshReport {
        units: units.name(),
        file_vertices: n,
        file_faces: raw.faces.len(),
        vertices: mesh.vertices.len(),
        faces: mesh.faces.len(),
        degenerate_faces: degenerate,
        boundary_edges: edges.boundary,
        non_manifold_edges: edges.non_manifold,
        misoriented_edges: edges.misoriented,
        watertight,
        flipped,
        extent,
        volume,
        warnings,
    };
    Ok((mesh, report, kept))
}

/// Every coordinate finite and every index a vertex.
fn check_raw(raw: &RawMesh) -> Result<(), MeshProblem> {
    let n = raw.positions.len();
    for (i, p) in raw.positions.iter().enumerate() {
        if !p.iter().all(|c| c.is_finite()) {
            return Err(MeshProblem::NonFinite {
                vertex: i,
                x: p[0],
                y: p[1],
                z: p[2],
            });
        }
    }
    for (f, tri) in raw.faces.iter().enumerate() {
        for &index in tri {
            if index >= n as u64 {
                return Err(MeshProblem::IndexOutOfRange {
                    face: f,
                    index,
                    vertices: n,
                });
            }
        }
    }
    Ok(())
}

/// The hasher of the weld and the edge census: foldhash with a fixed seed.
/// Neither result depends on the hash (ids follow first use; the census
/// only counts), so the faster hash changes no output.
type FastState = foldhash::fast::FixedState;

/// The exact weld: one id per distinct bit pattern of `positions`, and
/// each id's position.
fn weld(positions: &[[f64; 3]]) -> (Vec<u32>, Vec<[f64; 3]>) {
    let n = positions.len();
    let mut weld_of = vec![u32::MAX; n];
    {
        let mut seen: std::collections::HashMap<[u64; 3], u32, FastState> =
            std::collections::HashMap::with_capacity_and_hasher(n, FastState::default());
        for (i, p) in positions.iter().enumerate() {
            let key = [p[0].to_bits(), p[1].to_bits(), p[2].to_bits()];
            let next = seen.len() as u32;
            weld_of[i] = *seen.entry(key).or_insert(next);
        }
    }
    let mut welded_pos = vec![[0.0; 3]; n];
    for (i, &w) in weld_of.iter().enumerate() {
        welded_pos[w as usize] = positions[i];
    }

    (weld_of, welded_pos)
}

/// The faces left when degenerate ones (two corners welded, or collinear)
/// are dropped, over the vertices they use renumbered by first use; each
/// kept face's raw index; how many were dropped.
struct Kept {
    vertices: Vec<Point3<f64>>,
    faces: Vec<[u32; 3]>,
    kept: Vec<u32>,
    degenerate: usize,
}

fn drop_degenerate(raw_faces: &[[u64; 3]], weld_of: &[u32], welded_pos: &[[f64; 3]]) -> Kept {
    let n = weld_of.len();
    let mut degenerate = 0usize;
    let mut new_id = vec![u32::MAX; n];
    let mut vertices: Vec<Point3<f64>> = Vec::new();
    let mut faces: Vec<[u32; 3]> = Vec::with_capacity(raw_faces.len());
    let mut kept: Vec<u32> = Vec::with_capacity(raw_faces.len());
    for (raw_face, tri) in raw_faces.iter().enumerate() {
        let w = tri.map(|i| weld_of[i as usize]);
        if w[0] == w[1] || w[1] == w[2] || w[0] == w[2] {
            degenerate += 1;
            continue;
        }
        let [a, b, c] = w.map(|i| welded_pos[i as usize]);
        if collinear(a, b, c) {
            degenerate += 1;
            continue;
        }
        let mut face = [0u32; 3];
        for k in 0..3 {
            let wi = w[k] as usize;
            if new_id[wi] == u32::MAX {
                new_id[wi] = vertices.len() as u32;
                let p = welded_pos[wi];
                vertices.push(Point3::new(p[0], p[1], p[2]));
            }
            face[k] = new_id[wi];
        }
        faces.push(face);
        kept.push(raw_face as u32);
    }
    Kept {
        vertices,
        faces,
        kept,
        degenerate,
    }
}

/// What the user should know about a loaded mesh: implausible units, not
/// watertight, degenerate faces dropped.
fn warnings(
    units: Units,
    extent: &[f64; 3],
    edges: &EdgeCensus,
    watertight: bool,
    degenerate: usize,
) -> Vec<String> {
    let mut warnings = Vec::new();
    let max_extent = extent.iter().cloned().fold(0.0, f64::max);
    match units {
        Units::Metres if max_extent > MAX_PLAUSIBLE_METRES => warnings.push(format!(
            "the mesh is {max_extent:.1} m across; if its coordinates are millimetres pass --units mm"
        )),
        Units::Millimetres if max_extent < MIN_PLAUSIBLE_MM_EXTENT => warnings.push(format!(
            "the mesh is {:.2} mm across after conversion; if its coordinates are metres pass --units m",
            max_extent * 1e3
        )),
        _ => {}
    }
    if !watertight {
        warnings.push(format!(
            "the mesh is not watertight ({} boundary, {} non-manifold, {} misoriented edges): some rays may have an odd number of hits",
            edges.boundary, edges.non_manifold, edges.misoriented
        ));
    }
    if degenerate > 0 {
        warnings.push(format!("dropped {degenerate} degenerate (zero-area) faces"));
    }
    warnings
}

/// Exact test: are three points collinear (zero-area triangle)?
fn collinear(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> bool {
    let o = |i: usize, j: usize| {
        robust::orient2d(
            robust::Coord { x: a[i], y: a[j] },
            robust::Coord { x: b[i], y: b[j] },
            robust::Coord { x: c[i], y: c[j] },
        )
    };
    o(0, 1) == 0.0 && o(1, 2) == 0.0 && o(2, 0) == 0.0
}

struct EdgeCensus {
    boundary: usize,
    non_manifold: usize,
    misoriented: usize,
}

/// Whether `faces` close a volume consistently: no boundary, no
/// non-manifold and no misoriented edge.
pub(crate) fn closes(faces: &[[u32; 3]]) -> bool {
    let e = edge_census(faces);
    e.boundary == 0 && e.non_manifold == 0 && e.misoriented == 0
}

fn edge_census(faces: &[[u32; 3]]) -> EdgeCensus {
    // Each directed edge filed under its lower vertex (a counting sort),
    // then each vertex's few edges grouped by the upper one: an edge used
    // once is a boundary, twice in opposite directions manifold, twice
    // the same way misoriented, more non-manifold.
    let nv = faces
        .iter()
        .flatten()
        .map(|&v| v as usize + 1)
        .max()
        .unwrap_or(0);
    let mut start = vec![0u32; nv + 1];
    for f in faces {
        for k in 0..3 {
            start[f[k].min(f[(k + 1) % 3]) as usize + 1] += 1;
        }
    }
    for i in 0..nv {
        start[i + 1] += start[i];
    }
    let mut cursor = start.clone();
    // (upper vertex, whether the edge runs lower -> upper)
    let mut slots = vec![(0u32, false); faces.len() * 3];
    for f in faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            let c = &mut cursor[a.min(b) as usize];
            slots[*c as usize] = (a.max(b), a < b);
            *c += 1;
        }
    }
    let mut c = EdgeCensus {
        boundary: 0,
        non_manifold: 0,
        misoriented: 0,
    };
    for w in start.windows(2) {
        let list = &mut slots[w[0] as usize..w[1] as usize];
        list.sort_unstable_by_key(|e| e.0);
        for run in list.chunk_by(|x, y| x.0 == y.0) {
            let fw = run.iter().filter(|e| e.1).count();
            match run.len() {
                1 => c.boundary += 1,
                2 if fw != 1 => c.misoriented += 1,
                2 => {}
                _ => c.non_manifold += 1,
            }
        }
    }
    c
}
