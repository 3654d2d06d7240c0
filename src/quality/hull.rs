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

use std::collections::HashMap;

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
    // The normal: the unit axis with the largest residual, orthogonalised.
    let mut best: Option<Wrench> = None;
    let mut best_norm = 0.0;
    for axis in 0..D {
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
        let n = dot(&e, &e).sqrt();
        if n > best_norm {
            best_norm = n;
            best = Some(e);
        }
    }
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

impl Hull {
    /// Quickhull of `points` in 6-D.
    pub fn new(points: &[Wrench]) -> Result<Hull, HullError> {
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

        // Initial simplex: greedy farthest points from the growing affine hull.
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

        let mut faces: Vec<Face> = Vec::new();
        let make_face = |verts: [u32; D], faces: &mut Vec<Face>| -> bool {
            let Some((mut normal, mut offset)) = hyperplane(points, &verts, eps * 1e-3) else {
                return false;
            };
            if dot(&normal, &interior) > offset {
                for x in &mut normal {
                    *x = -*x;
                }
                offset = -offset;
            }
            faces.push(Face {
                verts,
                normal,
                offset,
                outside: Vec::new(),
                alive: true,
            });
            true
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
            if !make_face(verts, &mut faces) {
                return Err(HullError::Degenerate);
            }
        }
        // Outside sets.
        let in_simplex = |i: u32| simplex.contains(&i);
        for i in 0..n as u32 {
            if in_simplex(i) {
                continue;
            }
            let p = &points[i as usize];
            let mut best = (eps, usize::MAX);
            for (fi, f) in faces.iter().enumerate() {
                let d = dot(&f.normal, p) - f.offset;
                if d > best.0 {
                    best = (d, fi);
                }
            }
            if best.1 != usize::MAX {
                faces[best.1].outside.push(i);
            }
        }

        let mut work: Vec<usize> = (0..faces.len()).collect();
        let mut ridges: HashMap<[u32; D - 1], (u32, usize)> = HashMap::new();
        while let Some(fi) = work.pop() {
            if !faces[fi].alive || faces[fi].outside.is_empty() {
                continue;
            }
            // farthest outside point
            let f = &faces[fi];
            let apex = *f
                .outside
                .iter()
                .max_by(|&&a, &&b| {
                    (dot(&f.normal, &points[a as usize]))
                        .total_cmp(&dot(&f.normal, &points[b as usize]))
                })
                .unwrap_or(&f.outside[0]); // ok: outside is non-empty
            let p = points[apex as usize];
            let visible: Vec<usize> = (0..faces.len())
                .filter(|&g| faces[g].alive && dot(&faces[g].normal, &p) - faces[g].offset > eps)
                .collect();
            ridges.clear();
            for &g in &visible {
                let v = faces[g].verts;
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
                    ridges.entry(r).or_insert((0, g)).0 += 1;
                }
            }
            let mut orphans: Vec<u32> = Vec::new();
            for &g in &visible {
                faces[g].alive = false;
                orphans.append(&mut faces[g].outside);
            }
            let first_new = faces.len();
            for (r, &(count, _)) in &ridges {
                if count != 1 {
                    continue;
                }
                let mut verts = [0u32; D];
                verts[..D - 1].copy_from_slice(r);
                verts[D - 1] = apex;
                // A degenerate (flat) new facet is skipped: its ridge is
                // then covered by the neighbouring new facets' hyperplanes.
                make_face(verts, &mut faces);
            }
            for o in orphans {
                if o == apex {
                    continue;
                }
                let q = &points[o as usize];
                let mut best = (eps, usize::MAX);
                for (gi, g) in faces.iter().enumerate().skip(first_new) {
                    let d = dot(&g.normal, q) - g.offset;
                    if d > best.0 {
                        best = (d, gi);
                    }
                }
                if best.1 != usize::MAX {
                    faces[best.1].outside.push(o);
                }
            }
            work.extend(first_new..faces.len());
        }
        let facets = faces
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
