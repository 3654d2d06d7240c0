//! The contact set a cast produces: the contacts along each axis' lines,
//! the rays, the statistics, and the queries and checks over them. Owns no
//! casting.

use super::*;

/// All contacts of a mesh for one grid, untransformed (mesh frame), as the
/// paper stores them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContactSet {
    /// Box the rays start from.
    pub box_kind: BoxKind,
    /// Grid spacing (m).
    pub resolution: f64,
    /// Ray origins lie this far (m) outside the box.
    pub margin: f64,
    /// Rotation of the box frame in the mesh frame, row-major.
    pub mesh_from_box_rotation: [f64; 9],
    /// Origin of the box frame in the mesh frame.
    pub mesh_from_box_translation: [f64; 3],
    /// Box corners in the box frame.
    pub box_min: [f64; 3],
    /// Box corners in the box frame.
    pub box_max: [f64; 3],
    /// Lines along box axes 0, 1, 2.
    pub lines: Vec<AxisLines>,
    /// Every hit, grouped by line (see [`AxisLines::offsets`]).
    pub hits: Vec<Contact>,
}

/// One ray of the grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    /// Ray id (see the module docs for the order).
    pub id: usize,
    /// Box axis the ray runs along.
    pub axis: usize,
    /// Line index within that axis.
    pub line: usize,
    /// True when travelling along `+axis` (cast from the `-axis` face).
    pub forward: bool,
    /// Origin, mesh frame.
    pub origin: Point3<f64>,
    /// Unit direction, mesh frame.
    pub direction: Vector3<f64>,
}

/// Counts over all rays, as `graspgen --json` reports them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct ContactStats {
    /// Rays cast (two per grid line).
    pub rays: u64,
    /// Rays with at least one hit.
    pub rays_hit: u64,
    /// Hits over all rays (every hit is seen by two rays).
    pub hits: u64,
    /// Rays with an odd number of hits (zero on a watertight mesh).
    pub odd_rays: u64,
    /// Largest number of entries along one ray (the paper's M_folds).
    pub max_folds: u64,
    /// Distinct entry/exit pairs (eq. 4, counted once per grid line).
    pub pairs: u64,
}

impl ContactSet {
    /// Rotation of the box frame in the mesh frame.
    pub fn mesh_from_box_rotation(&self) -> Matrix3<f64> {
        Matrix3::from_row_slice(&self.mesh_from_box_rotation)
    }

    /// Box-frame point to mesh frame.
    pub fn box_to_mesh(&self, p: &Point3<f64>) -> Point3<f64> {
        let t = Vector3::from(self.mesh_from_box_translation);
        Point3::from(self.mesh_from_box_rotation() * p.coords + t)
    }

    /// Number of rays (two per grid line).
    pub fn ray_count(&self) -> usize {
        self.lines.iter().map(|l| 2 * l.len()).sum()
    }

    /// Hits of one grid line, sorted along `+axis`.
    pub fn line_hits(&self, axis: usize, line: usize) -> &[Contact] {
        let l = &self.lines[axis];
        &self.hits[l.offsets[line] as usize..l.offsets[line + 1] as usize]
    }

    /// Every ray, in id order.
    pub fn rays(&self) -> impl Iterator<Item = Ray> + '_ {
        let rot = self.mesh_from_box_rotation();
        let mut base = 0usize;
        let mut all = Vec::new();
        for (k, lines) in self.lines.iter().enumerate() {
            let (ua, va) = lines.uv_axes();
            for forward in [false, true] {
                let start = base;
                base += lines.len();
                all.push((k, ua, va, forward, start));
            }
        }
        all.into_iter()
            .flat_map(move |(k, ua, va, forward, start)| {
                let lines = &self.lines[k];
                let nv = lines.nv as usize;
                (0..lines.len()).map(move |line| {
                    let mut p = [0.0; 3];
                    p[ua] = lines.u0 + (line / nv) as f64 * self.resolution;
                    p[va] = lines.v0 + (line % nv) as f64 * self.resolution;
                    p[k] = if forward {
                        self.box_min[k] - self.margin
                    } else {
                        self.box_max[k] + self.margin
                    };
                    let mut d = Vector3::zeros();
                    d[k] = if forward { 1.0 } else { -1.0 };
                    Ray {
                        id: start + line,
                        axis: k,
                        line,
                        forward,
                        origin: self.box_to_mesh(&Point3::from(p)),
                        direction: rot * d,
                    }
                })
            })
    }

    /// Hits of one ray in the order the ray meets them, with `entering`
    /// flags for that ray's direction.
    pub fn ray_hits(&self, ray: &Ray) -> Vec<(Contact, bool)> {
        let hits = self.line_hits(ray.axis, ray.line);
        if ray.forward {
            hits.iter().map(|h| (*h, h.enters_forward)).collect()
        } else {
            hits.iter().rev().map(|h| (*h, !h.enters_forward)).collect()
        }
    }

    /// Entry/exit pairs of one grid line (eq. 4) as indices into
    /// [`ContactSet::hits`]: `(entry, exit)` for a ray along `+axis`; the same
    /// two contacts form the pair of the opposite ray.
    pub fn line_pairs(&self, axis: usize, line: usize) -> Vec<(usize, usize)> {
        let l = &self.lines[axis];
        let (a, b) = (l.offsets[line] as usize, l.offsets[line + 1] as usize);
        let mut out = Vec::new();
        for i in a..b {
            if self.hits[i].enters_forward {
                for j in i + 1..b {
                    if !self.hits[j].enters_forward {
                        out.push((i, j));
                    }
                }
            }
        }
        out
    }

    /// Checks that the set is one [`generate`] could have made for `mesh`:
    /// three axes in order, `offsets` of `nu * nv + 1` entries from 0,
    /// monotone, ending at the number of hits; every hit on a face of
    /// `mesh`, with that face's normal, on its grid line, on the face's
    /// plane, sorted along the line, with the entry flag the normal gives.
    /// A database whose CRC was recomputed over a changed payload fails
    /// here instead of planning on wrong contacts. The error names the
    /// first thing wrong.
    pub fn validate(&self, mesh: &Mesh) -> Result<(), String> {
        // Geometry tolerance (m): far above the rounding of a hit (1e-16 m),
        // far below any change that moves a grasp.
        const TOL: f64 = 1e-6;
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        let grid_ok = self.resolution.is_finite()
            && self.resolution > 0.0
            && finite(&self.mesh_from_box_rotation)
            && finite(&self.mesh_from_box_translation)
            && finite(&self.box_min)
            && finite(&self.box_max)
            && self.margin.is_finite();
        if !grid_ok {
            return Err("grid parameters are not finite".into());
        }
        if self.lines.len() != 3 {
            return Err(format!("{} axes of lines, expected 3", self.lines.len()));
        }
        let nverts = mesh.vertices.len();
        if let Some(f) = mesh
            .faces
            .iter()
            .position(|f| f.iter().any(|&v| v as usize >= nverts))
        {
            return Err(format!(
                "face {f} names a vertex beyond the {nverts} vertices"
            ));
        }
        if !mesh.vertices.iter().all(|v| finite(v.coords.as_slice())) {
            return Err("a vertex is not finite".into());
        }
        let rot = self.mesh_from_box_rotation();
        let origin = Vector3::from(self.mesh_from_box_translation);
        let normals: Vec<[f32; 3]> = (0..mesh.faces.len())
            .map(|f| {
                let n = mesh.face_normal(f);
                [n.x as f32, n.y as f32, n.z as f32]
            })
            .collect();
        for (k, l) in self.lines.iter().enumerate() {
            if l.axis as usize != k || !l.u0.is_finite() || !l.v0.is_finite() {
                return Err(format!("axis {k}: bad line header"));
            }
            let n = (l.nu as usize)
                .checked_mul(l.nv as usize)
                .and_then(|n| n.checked_add(1));
            if n != Some(l.offsets.len()) {
                return Err(format!(
                    "axis {k}: {} offsets for a {}x{} grid",
                    l.offsets.len(),
                    l.nu,
                    l.nv
                ));
            }
            let (ua, va) = l.uv_axes();
            let nv = l.nv as usize;
            for (line, w) in l.offsets.windows(2).enumerate() {
                let (a, b) = (w[0] as usize, w[1] as usize);
                if a > b || b > self.hits.len() {
                    return Err(format!(
                        "axis {k} line {line}: offsets {a}..{b} out of order"
                    ));
                }
                let u = l.u0 + (line / nv) as f64 * self.resolution;
                let v = l.v0 + (line % nv) as f64 * self.resolution;
                let mut along = f64::NEG_INFINITY;
                for (i, h) in self.hits[a..b].iter().enumerate() {
                    let what = || format!("axis {k} line {line} hit {i}");
                    let f = h.face as usize;
                    if f >= mesh.faces.len() {
                        return Err(format!("{}: face {f} of {}", what(), mesh.faces.len()));
                    }
                    if h.normal != normals[f] {
                        return Err(format!("{}: normal is not face {f}'s", what()));
                    }
                    let pm = Vector3::from(h.point);
                    if !finite(&h.point) {
                        return Err(format!("{}: point is not finite", what()));
                    }
                    let pb = rot.transpose() * (pm - origin);
                    if (pb[ua] - u).abs() > TOL || (pb[va] - v).abs() > TOL {
                        return Err(format!("{}: point is off its grid line", what()));
                    }
                    if pb[k] < along - TOL {
                        return Err(format!("{}: hits are not sorted along the line", what()));
                    }
                    along = along.max(pb[k]);
                    let nm = mesh.face_normal(f);
                    let v0 = mesh.vertices[mesh.faces[f][0] as usize].coords;
                    if nm.dot(&(pm - v0)).abs() > TOL {
                        return Err(format!("{}: point is off face {f}", what()));
                    }
                    let n_along = (rot.transpose() * nm)[k];
                    if n_along.abs() > TOL && (n_along < 0.0) != h.enters_forward {
                        return Err(format!("{}: entry flag disagrees with face {f}", what()));
                    }
                }
            }
        }
        if self.lines[0].offsets.first() != Some(&0)
            || self.lines[2].offsets.last().map(|&o| o as usize) != Some(self.hits.len())
            || self.lines[0].offsets.last() != self.lines[1].offsets.first()
            || self.lines[1].offsets.last() != self.lines[2].offsets.first()
        {
            return Err(format!(
                "line offsets do not cover the {} hits",
                self.hits.len()
            ));
        }
        Ok(())
    }

    /// Ray, hit, fold and pair counts.
    pub fn stats(&self) -> ContactStats {
        let mut s = ContactStats {
            rays: self.ray_count() as u64,
            rays_hit: 0,
            hits: 0,
            odd_rays: 0,
            max_folds: 0,
            pairs: 0,
        };
        for l in &self.lines {
            for w in l.offsets.windows(2) {
                let hits = &self.hits[w[0] as usize..w[1] as usize];
                let n = hits.len() as u64;
                if n > 0 {
                    s.rays_hit += 2;
                }
                s.hits += 2 * n;
                if n % 2 == 1 {
                    s.odd_rays += 2;
                }
                let mut entries = 0u64;
                let mut pairs = 0u64;
                for h in hits {
                    if h.enters_forward {
                        entries += 1;
                    } else {
                        pairs += entries;
                    }
                }
                let exits = n - entries;
                s.max_folds = s.max_folds.max(entries).max(exits);
                s.pairs += pairs;
            }
        }
        s
    }
}
