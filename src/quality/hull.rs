//! Convex hull of points in 6-D wrench space (quickhull), for Ferrari-Canny
//! Q1 and task-wrench queries.
//!
//! Owns: the hull construction and queries on its facet hyperplanes. Does
//! not own: what the points mean (see `quality`).
//!
//! The hull is simplicial: coplanar points are resolved by a tolerance
//! (`eps`, relative to the largest coordinate), so a flat face of the true
//! hull may be split into several simplices, all on the same hyperplane.
//! Every query here depends only on the hyperplanes, so the split is
//! harmless. Facets are oriented with a strictly interior point (the
//! centroid of the initial simplex).

/// Dimension of wrench space.
pub const D: usize = 6;

/// A point in wrench space.
pub type Wrench = [f64; D];

#[inline]
fn dot(a: &Wrench, b: &Wrench) -> f64 {
    let mut s = 0.0;
    for k in 0..D {
        s += a[k] * b[k];
    }
    s
}

#[inline]
fn sub(a: &Wrench, b: &Wrench) -> Wrench {
    let mut r = [0.0; D];
    for k in 0..D {
        r[k] = a[k] - b[k];
    }
    r
}

/// One facet: the hyperplane `normal . x = offset`, `normal` unit and
/// pointing out of the hull.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Facet {
    /// Outward unit normal.
    pub normal: Wrench,
    /// Signed distance of the hyperplane from the origin along `normal`.
    pub offset: f64,
}

/// Why no full-dimensional hull exists.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum HullError {
    /// Fewer than 7 points, or all points in a hyperplane (rank < 6).
    #[error("the points span fewer than 6 dimensions")]
    Degenerate,
}

struct Face {
    verts: [u32; D],
    normal: Wrench,
    offset: f64,
    outside: Vec<u32>,
    alive: bool,
}

/// Unit normal of the hyperplane through `D` points (Gram-Schmidt on the
/// edge vectors, then the axis most orthogonal to them); `None` when the
/// points are affinely dependent.
fn hyperplane(pts: &[Wrench], verts: &[u32; D], eps: f64) -> Option<(Wrench, f64)> {
    let p0 = pts[verts[0] as usize];
    let mut basis: Vec<Wrench> = Vec::with_capacity(D - 1);
    for &v in &verts[1..] {
        let mut e = sub(&pts[v as usize], &p0);
        for b in &basis {
            let c = dot(&e, b);
            for k in 0..D {
                e[k] -= c * b[k];
            }
        }
        // second pass for stability
        for b in &basis {
            let c = dot(&e, b);
            for k in 0..D {
                e[k] -= c * b[k];
            }
        }
        let n = dot(&e, &e).sqrt();
        if n <= eps {
            return None;
        }
        for x in &mut e {
            *x /= n;
        }
        basis.push(e);
    }
    // The normal: the unit axis with the largest residual after projecting
    // out the basis (residual^2 of e_k = 1 - sum_b b_k^2), orthogonalised.
    let mut axis = 0;
    let mut best_res = f64::NEG_INFINITY;
    for k in 0..D {
        let r = 1.0 - basis.iter().map(|b| b[k] * b[k]).sum::<f64>();
        if r > best_res {
            best_res = r;
            axis = k;
        }
    }
    let mut e = [0.0; D];
    e[axis] = 1.0;
    for _ in 0..2 {
        for b in &basis {
            let c = dot(&e, b);
            for k in 0..D {
                e[k] -= c * b[k];
            }
        }
    }
    let best_norm = dot(&e, &e).sqrt();
    let best = (best_norm > 0.0).then_some(e);
    let mut n = best?;
    for x in &mut n {
        *x /= best_norm;
    }
    let off = dot(&n, &p0);
    Some((n, off))
}

/// The convex hull of `points` as facet hyperplanes.
#[derive(Debug, Clone)]
pub struct Hull {
    /// Facets of the (simplicial) hull.
    pub facets: Vec<Facet>,
    /// The tolerance used for coplanarity.
    pub eps: f64,
}

struct Builder<'p> {
    points: &'p [Wrench],
    faces: Vec<Face>,
    eps: f64,
    interior: Wrench,
    ridges: Vec<[u32; D - 1]>,
}

impl<'p> Builder<'p> {
    /// The initial simplex (greedy farthest points) with outside sets.
    fn new(points: &'p [Wrench]) -> Result<Builder<'p>, HullError> {
        let n = points.len();
        if n < D + 1 {
            return Err(HullError::Degenerate);
        }
        let scale = points
            .iter()
            .flat_map(|p| p.iter())
            .fold(0.0f64, |m, x| m.max(x.abs()));
        if scale == 0.0 || !scale.is_finite() {
            return Err(HullError::Degenerate);
        }
        let eps = 1e-11 * scale;
        let mut simplex: Vec<u32> = Vec::with_capacity(D + 1);
        let first = (0..n)
            .max_by(|&a, &b| points[a][0].total_cmp(&points[b][0]))
            .unwrap_or(0); // ok: n >= 7
        simplex.push(first as u32);
        let mut basis: Vec<Wrench> = Vec::new();
        for _ in 0..D {
            let p0 = points[simplex[0] as usize];
            let mut best = (0.0, usize::MAX, [0.0; D]);
            for (i, p) in points.iter().enumerate() {
                let mut e = sub(p, &p0);
                for _ in 0..2 {
                    for b in &basis {
                        let c = dot(&e, b);
                        for k in 0..D {
                            e[k] -= c * b[k];
                        }
                    }
                }
                let r = dot(&e, &e).sqrt();
                if r > best.0 {
                    best = (r, i, e);
                }
            }
            if best.1 == usize::MAX || best.0 <= 1e3 * eps {
                return Err(HullError::Degenerate);
            }
            let mut e = best.2;
            for x in &mut e {
                *x /= best.0;
            }
            basis.push(e);
            simplex.push(best.1 as u32);
        }
        let mut interior = [0.0; D];
        for &v in &simplex {
            for k in 0..D {
                interior[k] += points[v as usize][k] / (D + 1) as f64;
            }
        }
        let mut b = Builder {
            points,
            faces: Vec::new(),
            eps,
            interior,
            ridges: Vec::new(),
        };
        for skip in 0..=D {
            let mut verts = [0u32; D];
            let mut j = 0;
            for (i, &v) in simplex.iter().enumerate() {
                if i != skip {
                    verts[j] = v;
                    j += 1;
                }
            }
            if !b.make_face(verts) {
                return Err(HullError::Degenerate);
            }
        }
        for i in 0..n as u32 {
            if simplex.contains(&i) {
                continue;
            }
            b.assign(i, 0);
        }
        Ok(b)
    }

    fn make_face(&mut self, verts: [u32; D]) -> bool {
        let Some((mut normal, mut offset)) = hyperplane(self.points, &verts, self.eps * 1e-3)
        else {
            return false;
        };
        if dot(&normal, &self.interior) > offset {
            for x in &mut normal {
                *x = -*x;
            }
            offset = -offset;
        }
        self.faces.push(Face {
            verts,
            normal,
            offset,
            outside: Vec::new(),
            alive: true,
        });
        true
    }

    /// Put point `i` in the outside set of the face (from `first` on) it is
    /// farthest beyond, if any.
    fn assign(&mut self, i: u32, first: usize) {
        let p = &self.points[i as usize];
        let mut best = (self.eps, usize::MAX);
        for (fi, f) in self.faces.iter().enumerate().skip(first) {
            if !f.alive {
                continue;
            }
            let d = dot(&f.normal, p) - f.offset;
            if d > best.0 {
                best = (d, fi);
            }
        }
        if best.1 != usize::MAX {
            self.faces[best.1].outside.push(i);
        }
    }

    /// Add the farthest outside point of face `fi` to the hull.
    fn expand(&mut self, fi: usize) {
        let f = &self.faces[fi];
        let pts = self.points;
        let apex = *f
            .outside
            .iter()
            .max_by(|&&a, &&b| {
                (dot(&f.normal, &pts[a as usize])).total_cmp(&dot(&f.normal, &pts[b as usize]))
            })
            .unwrap_or(&f.outside[0]); // ok: callers pass faces with outside points
        self.expand_with(apex);
    }

    /// Add point `apex` (beyond at least one face) to the hull.
    fn expand_with(&mut self, apex: u32) {
        let pts = self.points;
        let p = pts[apex as usize];
        let eps = self.eps;
        let visible: Vec<usize> = (0..self.faces.len())
            .filter(|&g| {
                self.faces[g].alive && dot(&self.faces[g].normal, &p) - self.faces[g].offset > eps
            })
            .collect();
        // Horizon: the ridges of visible faces that belong to one of them only.
        self.ridges.clear();
        for &g in &visible {
            let v = self.faces[g].verts;
            for skip in 0..D {
                let mut r = [0u32; D - 1];
                let mut j = 0;
                for (i, &x) in v.iter().enumerate() {
                    if i != skip {
                        r[j] = x;
                        j += 1;
                    }
                }
                r.sort_unstable();
                self.ridges.push(r);
            }
        }
        let mut orphans: Vec<u32> = Vec::new();
        for &g in &visible {
            self.faces[g].alive = false;
            orphans.append(&mut self.faces[g].outside);
        }
        let first_new = self.faces.len();
        self.ridges.sort_unstable();
        let mut horizon: Vec<[u32; D - 1]> = Vec::new();
        let mut i = 0;
        while i < self.ridges.len() {
            let mut j = i + 1;
            while j < self.ridges.len() && self.ridges[j] == self.ridges[i] {
                j += 1;
            }
            if j - i == 1 {
                horizon.push(self.ridges[i]);
            }
            i = j;
        }
        for r in horizon {
            let mut verts = [0u32; D];
            verts[..D - 1].copy_from_slice(&r);
            verts[D - 1] = apex;
            // A degenerate (flat) new facet is skipped: its ridge is then
            // covered by the neighbouring new facets' hyperplanes.
            self.make_face(verts);
        }
        for o in orphans {
            if o != apex {
                self.assign(o, first_new);
            }
        }
    }

    /// Lazy quickhull: repeatedly expand the alive face of smallest `key`
    /// until that face has no outside point; it is then a face of the true
    /// hull and its key is returned. Valid for keys where the current
    /// polytope (inside the hull) bounds the answer from below: the
    /// distance of the origin to the boundary, or a ray's exit distance.
    fn lazy_min(&mut self, key: &dyn Fn(&Face) -> f64) -> f64 {
        loop {
            let mut best = (f64::INFINITY, usize::MAX);
            for (fi, f) in self.faces.iter().enumerate() {
                if f.alive {
                    let k = key(f);
                    if k < best.0 {
                        best = (k, fi);
                    }
                }
            }
            if best.1 == usize::MAX {
                return f64::INFINITY;
            }
            // Outside sets hold each pending point once (at its farthest
            // face), so the face is final only when no pending point at
            // all lies beyond it.
            let f = &self.faces[best.1];
            let mut beyond = (self.eps, u32::MAX);
            for g in self.faces.iter().filter(|g| g.alive) {
                for &i in &g.outside {
                    let d = dot(&f.normal, &self.points[i as usize]) - f.offset;
                    if d > beyond.0 {
                        beyond = (d, i);
                    }
                }
            }
            if beyond.1 == u32::MAX {
                return best.0;
            }
            self.expand_with(beyond.1);
        }
    }
}

impl Hull {
    /// Quickhull of `points` in 6-D (every facet).
    pub fn new(points: &[Wrench]) -> Result<Hull, HullError> {
        let mut b = Builder::new(points)?;
        let mut work: Vec<usize> = (0..b.faces.len()).collect();
        while let Some(fi) = work.pop() {
            if !b.faces[fi].alive || b.faces[fi].outside.is_empty() {
                continue;
            }
            let before = b.faces.len();
            b.expand(fi);
            work.extend(before..b.faces.len());
        }
        let eps = b.eps;
        let facets = b
            .faces
            .into_iter()
            .filter(|f| f.alive)
            .map(|f| Facet {
                normal: f.normal,
                offset: f.offset,
            })
            .collect();
        Ok(Hull { facets, eps })
    }

    /// Distance from the origin to the hull's boundary when the origin is
    /// strictly inside, else `None`.
    pub fn origin_depth(&self) -> Option<f64> {
        let mut m = f64::INFINITY;
        for f in &self.facets {
            if f.offset <= self.eps {
                return None;
            }
            m = m.min(f.offset);
        }
        m.is_finite().then_some(m)
    }

    /// How far the ray from the origin along unit `dir` stays inside the
    /// hull (the origin must be inside): `min offset / (normal . dir)` over
    /// facets facing the ray.
    pub fn ray_exit(&self, dir: &Wrench) -> f64 {
        let mut t = f64::INFINITY;
        for f in &self.facets {
            let c = dot(&f.normal, dir);
            if c > 0.0 {
                t = t.min(f.offset / c);
            }
        }
        t
    }
}

/// Ferrari-Canny depth of the origin in the hull of `points` (the distance
/// to the boundary) without building the whole hull: the lazy quickhull of
/// [`Builder::lazy_min`] refines only the facets nearest the origin. `None`
/// when the origin is not strictly inside.
pub fn origin_depth(points: &[Wrench]) -> Option<f64> {
    let mut b = Builder::new(points).ok()?;
    let d = b.lazy_min(&|f: &Face| f.offset);
    (d > b.eps && d.is_finite()).then_some(d)
}

/// How far the ray from the origin along unit `dir` stays inside the hull
/// of `points` (the origin must be strictly inside), lazily as
/// [`origin_depth`].
pub fn ray_exit(points: &[Wrench], dir: &Wrench) -> f64 {
    let Ok(mut b) = Builder::new(points) else {
        return 0.0;
    };
    b.lazy_min(&|f: &Face| {
        let c = dot(&f.normal, dir);
        if c > 0.0 {
            f.offset / c
        } else {
            f64::INFINITY
        }
    })
}
