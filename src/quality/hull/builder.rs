//! The lazy 6-D quickhull behind [`super`]: faces with their adjacency,
//! the walk over the faces a new point sees, rotated hyperplanes, the
//! pairing of new faces, and the lazy search for the face of smallest key.
//!
//! Owns: the construction. Does not own: the public queries and what they
//! mean (the parent module).

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use super::{dot, sub, Facet, HullError, Wrench, D};

/// Unit normal and offset of the hyperplane through `D` points: the null
/// vector of the 5 x 6 matrix of edge vectors by Gaussian elimination with
/// full pivoting; `None` when a pivot is at most `eps` (the points are
/// affinely dependent).
fn hyperplane(pts: &[Wrench], verts: &[u32; D], eps: f64) -> Option<(Wrench, f64)> {
    let p0 = pts[verts[0] as usize];
    let mut m = [[0.0f64; D]; D - 1];
    for (row, &v) in m.iter_mut().zip(&verts[1..]) {
        *row = sub(&pts[v as usize], &p0);
    }
    let mut col: [usize; D] = [0, 1, 2, 3, 4, 5];
    for k in 0..D - 1 {
        let (mut br, mut bc, mut bv) = (k, k, -1.0);
        for (r, row) in m.iter().enumerate().skip(k) {
            for (c, x) in row.iter().enumerate().skip(k) {
                if x.abs() > bv {
                    (br, bc, bv) = (r, c, x.abs());
                }
            }
        }
        if bv <= eps {
            return None;
        }
        m.swap(k, br);
        if bc != k {
            for row in m.iter_mut() {
                row.swap(k, bc);
            }
            col.swap(k, bc);
        }
        let (top, rest) = m.split_at_mut(k + 1);
        let prow = &top[k];
        for row in rest {
            let f = row[k] / prow[k];
            if f != 0.0 {
                for (x, p) in row.iter_mut().zip(prow).skip(k) {
                    *x -= f * p;
                }
            }
        }
    }
    // Back-substitution with the last (free) column set to 1.
    let mut x = [0.0f64; D];
    x[D - 1] = 1.0;
    for k in (0..D - 1).rev() {
        let mut s = 0.0;
        for c in k + 1..D {
            s += m[k][c] * x[c];
        }
        x[k] = -s / m[k][k];
    }
    let mut n = [0.0f64; D];
    for k in 0..D {
        n[col[k]] = x[k];
    }
    let norm = dot(&n, &n).sqrt();
    for v in &mut n {
        *v /= norm;
    }
    Some((n, dot(&n, &p0)))
}

/// No face (a neighbour not yet linked).
const NONE: u32 = u32::MAX;

/// A face in the lazy queue, smallest key first.
struct Queued(f64, u32);

impl PartialEq for Queued {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for Queued {}
impl PartialOrd for Queued {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Queued {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
    }
}

/// A 64-bit tag per vertex; the XOR of a vertex set's tags names the set.
#[inline]
fn tag(v: u32) -> u64 {
    let mut z = u64::from(v).wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// One slot of the table that pairs new faces across their shared ridges.
#[derive(Clone, Copy, Default)]
struct Link {
    stamp: u32,
    key: u64,
    face: u32,
    slot: u8,
}

/// The faces, as parallel arrays (the hot hyperplanes apart from the
/// bookkeeping).
#[derive(Default)]
struct Faces {
    /// Outward unit normal and offset.
    plane: Vec<(Wrench, f64)>,
    verts: Vec<[u32; D]>,
    /// `nbr[f][k]`: the face across the ridge opposite `verts[f][k]`.
    nbr: Vec<[u32; D]>,
    /// A bound on how far the face's vertices lie off its hyperplane.
    resid: Vec<f64>,
    alive: Vec<bool>,
    /// The last expansion that tested the face / found it visible.
    seen: Vec<u32>,
    visible: Vec<u32>,
}

pub(super) struct Builder<'p> {
    points: &'p [Wrench],
    faces: Faces,
    pub(super) eps: f64,
    /// The largest coordinate of any point.
    scale: f64,
    interior: Wrench,
    stamp: u32,
    visible: Vec<u32>,
    horizon: Vec<(u32, u8, u32)>,
    links: Vec<Link>,
}

impl<'p> Builder<'p> {
    /// The initial simplex (greedy farthest points), its seven faces linked.
    pub(super) fn new(points: &'p [Wrench]) -> Result<Builder<'p>, HullError> {
        let n = points.len();
        if n < D + 1 || n > u32::MAX as usize / 2 {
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
        let simplex = initial_simplex(points, eps)?;
        let mut interior = [0.0; D];
        for &v in &simplex {
            for k in 0..D {
                interior[k] += points[v as usize][k] / (D + 1) as f64;
            }
        }
        let mut b = Builder {
            points,
            faces: Faces::default(),
            eps,
            scale,
            interior,
            stamp: 0,
            visible: Vec::new(),
            horizon: Vec::new(),
            links: vec![Link::default(); 256],
        };
        // Face `s` leaves out simplex vertex `s`; across the ridge opposite
        // its vertex `simplex[t]` lies face `t`.
        for skip in 0..=D {
            let mut verts = [0u32; D];
            let mut nbr = [0u32; D];
            let mut j = 0;
            for (i, &v) in simplex.iter().enumerate() {
                if i != skip {
                    verts[j] = v;
                    nbr[j] = i as u32;
                    j += 1;
                }
            }
            let plane = hyperplane(points, &verts, eps * 1e-3).ok_or(HullError::Degenerate)?;
            b.push_face(verts, nbr, plane, None);
        }
        Ok(b)
    }

    /// Append a face, oriented away from the interior point. `resid` is
    /// the bound carried over when the plane was derived from others;
    /// `None` measures it on the vertices.
    fn push_face(
        &mut self,
        verts: [u32; D],
        nbr: [u32; D],
        plane: (Wrench, f64),
        resid: Option<f64>,
    ) {
        let (mut normal, mut offset) = plane;
        if dot(&normal, &self.interior) > offset {
            for x in &mut normal {
                *x = -*x;
            }
            offset = -offset;
        }
        let resid = resid.unwrap_or_else(|| {
            verts
                .iter()
                .map(|&v| (dot(&normal, &self.points[v as usize]) - offset).abs())
                .fold(0.0, f64::max)
                + 8.0 * f64::EPSILON * self.scale
        });
        let f = &mut self.faces;
        f.plane.push((normal, offset));
        f.verts.push(verts);
        f.nbr.push(nbr);
        f.resid.push(resid);
        f.alive.push(true);
        f.seen.push(0);
        f.visible.push(0);
    }

    /// The plane through horizon ridge `f` | `g` and the apex, by rotation:
    /// both hyperplanes contain the ridge, so the new normal is the
    /// combination of theirs orthogonal to `apex - ridge`. Returns the plane
    /// and its residual bound, or `None` (compute it afresh) when the bound
    /// would exceed the tolerance, as it does for nearly parallel faces.
    fn rotated(&self, f: usize, g: usize, apex: &Wrench) -> Option<((Wrench, f64), f64)> {
        let (nf, of) = &self.faces.plane[f];
        let (ng, og) = &self.faces.plane[g];
        let a = dot(nf, apex) - of;
        let b = dot(ng, apex) - og;
        let mut n = [0.0; D];
        for k in 0..D {
            n[k] = a * ng[k] - b * nf[k];
        }
        let norm = dot(&n, &n).sqrt();
        if norm.is_nan() || norm <= 0.0 {
            return None;
        }
        // Each ridge vertex is off the new plane by at most
        // (|a| rf + |b| rg) / norm; the apex only by rounding.
        let (ra, rb) = (a.abs(), b.abs());
        let resid = (ra * self.faces.resid[g] + rb * self.faces.resid[f]) / norm
            + 16.0 * f64::EPSILON * self.scale * (1.0 + (ra + rb) / norm);
        if resid > self.eps * 1e-2 {
            return None;
        }
        for x in &mut n {
            *x /= norm;
        }
        Some(((n, (a * og - b * of) / norm), resid))
    }

    /// The point farthest beyond face `fi` by more than `eps`, if any, and
    /// its distance along the face normal (the support there).
    fn support(&self, fi: usize) -> Option<(u32, f64)> {
        let (n, off) = &self.faces.plane[fi];
        let mut best = (off + self.eps, None);
        for (i, p) in self.points.iter().enumerate() {
            let d = dot(n, p);
            if d > best.0 {
                best = (d, Some(i as u32));
            }
        }
        best.1.map(|i| (i, best.0))
    }

    /// Walk the faces that `p` sees from `seed` (visible itself) and
    /// collect the horizon: (visible face, slot, hidden face across it).
    fn horizon_from(&mut self, p: &Wrench, seed: usize) {
        let stamp = self.stamp;
        let eps = self.eps;
        let fs = &mut self.faces;
        self.visible.clear();
        self.horizon.clear();
        self.visible.push(seed as u32);
        fs.seen[seed] = stamp;
        fs.visible[seed] = stamp;
        let mut at = 0;
        while let Some(&f) = self.visible.get(at) {
            at += 1;
            let nbr = fs.nbr[f as usize];
            for (k, &g) in nbr.iter().enumerate() {
                let gi = g as usize;
                if fs.seen[gi] != stamp {
                    fs.seen[gi] = stamp;
                    let (n, off) = &fs.plane[gi];
                    if dot(n, p) - off > eps {
                        fs.visible[gi] = stamp;
                        self.visible.push(g);
                    }
                }
                if fs.visible[gi] != stamp {
                    self.horizon.push((f, k as u8, g));
                }
            }
        }
    }

    /// Add point `apex`, which lies beyond face `seed`, to the hull: walk
    /// the faces it sees from `seed`, replace them by the cone from `apex`
    /// over their horizon, and link the new faces. Returns the index of the
    /// first new face.
    fn expand_with(&mut self, apex: u32, seed: usize) -> Result<usize, HullError> {
        let p = self.points[apex as usize];
        self.stamp = self.stamp.checked_add(1).ok_or(HullError::Breakdown)?;
        self.horizon_from(&p, seed);
        for &f in &self.visible {
            self.faces.alive[f as usize] = false;
        }
        // One new face per horizon ridge: the visible face's vertices with
        // the one opposite the ridge replaced by the apex, so its neighbour
        // across that slot is the hidden face.
        let first = self.faces.plane.len();
        for h in 0..self.horizon.len() {
            let (f, k, g) = self.horizon[h];
            let (f, k, g) = (f as usize, k as usize, g as usize);
            let mut verts = self.faces.verts[f];
            verts[k] = apex;
            let mut nbr = [NONE; D];
            nbr[k] = g as u32;
            match self.rotated(f, g, &p) {
                Some((plane, resid)) => self.push_face(verts, nbr, plane, Some(resid)),
                None => {
                    let plane = hyperplane(self.points, &verts, self.eps * 1e-3)
                        .ok_or(HullError::Breakdown)?;
                    self.push_face(verts, nbr, plane, None);
                }
            }
            let new = (self.faces.plane.len() - 1) as u32;
            let back = self.faces.nbr[g]
                .iter_mut()
                .find(|s| **s == f as u32)
                .ok_or(HullError::Breakdown)?;
            *back = new;
        }
        self.link_cone(first, apex)?;
        Ok(first)
    }

    /// Pair the new faces (from `first` on) across the ridges through the
    /// apex: two faces meet there when their other four vertices agree,
    /// found by the XOR of those vertices' tags in an open-addressed table
    /// and confirmed on the vertices themselves.
    fn link_cone(&mut self, first: usize, apex: u32) -> Result<(), HullError> {
        let count = self.faces.plane.len() - first;
        let want = (count * (D - 1) * 2).next_power_of_two();
        if self.links.len() < want {
            self.links = vec![Link::default(); want];
        }
        let mask = self.links.len() - 1;
        let stamp = self.stamp;
        for fi in first..first + count {
            let verts = self.faces.verts[fi];
            let all = verts
                .iter()
                .filter(|&&v| v != apex)
                .fold(0u64, |acc, &v| acc ^ tag(v));
            for (j, &vj) in verts.iter().enumerate() {
                if vj == apex || self.faces.nbr[fi][j] != NONE {
                    continue;
                }
                let key = all ^ tag(vj);
                let mut at = (key as usize) & mask;
                loop {
                    let l = self.links[at];
                    if l.stamp != stamp {
                        self.links[at] = Link {
                            stamp,
                            key,
                            face: fi as u32,
                            slot: j as u8,
                        };
                        break;
                    }
                    let other = l.face as usize;
                    if l.key == key
                        && same_ridge(&verts, j, &self.faces.verts[other], l.slot as usize)
                    {
                        self.faces.nbr[fi][j] = l.face;
                        self.faces.nbr[other][l.slot as usize] = fi as u32;
                        // A matched entry is spent: no third face shares it.
                        self.links[at].key ^= u64::MAX;
                        break;
                    }
                    at = (at + 1) & mask;
                }
            }
        }
        let linked = (first..first + count).all(|fi| self.faces.nbr[fi].iter().all(|&x| x != NONE));
        if linked {
            Ok(())
        } else {
            Err(HullError::Breakdown)
        }
    }

    /// Face `fi`'s outward unit normal.
    pub(super) fn normal(&self, fi: usize) -> Wrench {
        self.faces.plane[fi].0
    }

    /// Refine until no face has a point beyond it: the whole hull.
    pub(super) fn every_facet(&mut self) -> Result<Vec<Facet>, HullError> {
        let mut work: Vec<usize> = (0..self.faces.plane.len()).collect();
        while let Some(fi) = work.pop() {
            if !self.faces.alive[fi] {
                continue;
            }
            if let Some((apex, _)) = self.support(fi) {
                let first = self.expand_with(apex, fi)?;
                work.extend(first..self.faces.plane.len());
            }
        }
        Ok(self
            .faces
            .plane
            .iter()
            .zip(&self.faces.alive)
            .filter(|(_, &alive)| alive)
            .map(|(&(normal, offset), _)| Facet { normal, offset })
            .collect())
    }

    /// Lazy quickhull: repeatedly take the alive face of smallest `key`
    /// and add the point farthest beyond it, until that face has no point
    /// beyond it; it is then a face of the true hull and its key is
    /// returned. Valid for keys where the current polytope (inside the
    /// hull) bounds the answer from below: the distance of the origin to
    /// the boundary, or a ray's exit distance.
    ///
    /// With `floor`, the key is the offset and the search stops early once
    /// the support along a face normal, an upper bound on the origin's
    /// depth, is at most `floor`.
    pub(super) fn lazy_min(
        &mut self,
        key: &dyn Fn(&(Wrench, f64)) -> f64,
        floor: f64,
    ) -> Result<Lazy, HullError> {
        let mut queue: BinaryHeap<Queued> = (0..self.faces.plane.len())
            .filter(|&i| self.faces.alive[i])
            .map(|i| Queued(key(&self.faces.plane[i]), i as u32))
            .filter(|q| q.0.is_finite())
            .collect();
        while let Some(Queued(k, fi)) = queue.pop() {
            let fi = fi as usize;
            if !self.faces.alive[fi] {
                continue;
            }
            let Some((apex, support)) = self.support(fi) else {
                return Ok(Lazy::Exact(k, fi));
            };
            if support <= floor {
                return Ok(Lazy::AtMost(support));
            }
            let first = self.expand_with(apex, fi)?;
            for i in first..self.faces.plane.len() {
                let k = key(&self.faces.plane[i]);
                if k.is_finite() {
                    queue.push(Queued(k, i as u32));
                }
            }
        }
        Ok(Lazy::Exact(f64::INFINITY, usize::MAX))
    }
}

/// How a lazy query ended.
pub(super) enum Lazy {
    /// The key of a face of the true hull (the answer), and the face
    /// (`usize::MAX` when no face had a finite key).
    Exact(f64, usize),
    /// An upper bound on the origin's depth, at most the floor asked.
    AtMost(f64),
}

/// Do the ridge of face `a` opposite its slot `sa` and that of face `b`
/// opposite its slot `sb` hold the same vertices? (Then the faces share
/// exactly five vertices, and the one each leaves out is not in the other.)
fn same_ridge(a: &[u32; D], sa: usize, b: &[u32; D], sb: usize) -> bool {
    let mut shared = 0u32;
    let mut out = 0u32;
    for x in a {
        for y in b {
            shared += u32::from(x == y);
        }
        out += u32::from(*x == b[sb]);
    }
    for y in b {
        out += u32::from(*y == a[sa]);
    }
    shared == (D - 1) as u32 && out == 0
}

/// Seven affinely independent points, greedily farthest from the span of
/// those already chosen.
fn initial_simplex(points: &[Wrench], eps: f64) -> Result<[u32; D + 1], HullError> {
    let first = (0..points.len())
        .max_by(|&a, &b| points[a][0].total_cmp(&points[b][0]))
        .unwrap_or(0);
    let mut simplex = [first as u32; D + 1];
    let p0 = points[first];
    let mut basis: Vec<Wrench> = Vec::with_capacity(D);
    for slot in simplex.iter_mut().skip(1) {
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
        *slot = best.1 as u32;
    }
    Ok(simplex)
}
