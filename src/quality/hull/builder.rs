//! The lazy 6-D quickhull behind [`super`]: faces with their adjacency,
//! the walk over the faces a new point sees, rotated hyperplanes, the
//! pairing of new faces, and the lazy search for the face of smallest key.
//!
//! Owns: the construction. Does not own: the public queries and what they
//! mean (the parent module).

use std::cell::Cell;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

use super::ridges::{bit_keys, slot_of, sorted_keys, Link, SPENT};
use super::simplex::{hyperplane, initial_simplex};
use super::{dot, Facet, HullError, Wrench, D};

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

/// One face of the hull, its hyperplane and bookkeeping together (a walk
/// over neighbours touches all of them).
#[derive(Clone, Copy)]
struct Face {
    /// Outward unit normal and offset.
    plane: (Wrench, f64),
    verts: [u32; D],
    /// `nbr[k]`: the face across the ridge opposite `verts[k]`.
    nbr: [u32; D],
    /// A bound on how far the face's vertices lie off its hyperplane.
    resid: f64,
    /// How far the point being added lies above the hyperplane, when the
    /// face was tested for it (`seen` is the expansion's stamp).
    height: f64,
    /// The last expansion that tested the face / found it visible.
    seen: u32,
    visible: u32,
    alive: bool,
}

/// A builder's buffers, kept from one hull to the next on a thread (a
/// ranking computes thousands of small hulls; allocating and faulting in
/// fresh buffers for each cost a tenth of the time).
#[derive(Default)]
struct Scratch {
    faces: Vec<Face>,
    visible: Vec<u32>,
    horizon: Vec<(u32, u8, u32)>,
    links: Vec<Link>,
    queue: Vec<Queued>,
    /// The last stamp used: links stay valid only under the stamp of the
    /// expansion that wrote them, so stamps keep rising across hulls.
    stamp: u32,
}

thread_local! {
    static SCRATCH: Cell<Scratch> = Cell::new(Scratch::default());
}

/// Run `f` on the builder of `points`' initial simplex, with this thread's
/// buffers (a nested call gets fresh ones).
pub(super) fn with_builder<R>(
    points: &[Wrench],
    f: impl FnOnce(&mut Builder<'_, '_>) -> R,
) -> Result<R, HullError> {
    let mut s = SCRATCH.take();
    let out = Builder::new(points, &mut s).map(|mut b| f(&mut b));
    SCRATCH.set(s);
    out
}

pub(super) struct Builder<'p, 's> {
    points: &'p [Wrench],
    /// The faces and working buffers (this thread's, reused).
    s: &'s mut Scratch,
    pub(super) eps: f64,
    /// The largest coordinate of any point.
    scale: f64,
    interior: Wrench,
}

impl<'p, 's> Builder<'p, 's> {
    /// The initial simplex (greedy farthest points), its seven faces
    /// linked, in the buffers of `s`.
    fn new(points: &'p [Wrench], s: &'s mut Scratch) -> Result<Builder<'p, 's>, HullError> {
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
        if s.links.len() < 256 || s.stamp > u32::MAX - n as u32 - 1 {
            // Every expansion takes a stamp (at most one per point): start
            // again at 1 on a clean table rather than run out.
            s.links = vec![Link::default(); s.links.len().max(256)];
            s.stamp = 0;
        }
        s.faces.clear();
        let mut b = Builder {
            points,
            s,
            eps,
            scale,
            interior,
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
        self.s.faces.push(Face {
            plane: (normal, offset),
            verts,
            nbr,
            resid,
            height: 0.0,
            seen: 0,
            visible: 0,
            alive: true,
        });
    }

    /// The plane through horizon ridge `f` | `g` and the apex, by rotation:
    /// both hyperplanes contain the ridge, so the new normal is the
    /// combination of theirs orthogonal to `apex - ridge`. Returns the plane
    /// and its residual bound, or `None` (compute it afresh) when the bound
    /// would exceed the tolerance, as it does for nearly parallel faces.
    /// The apex's heights over both faces are those the walk measured.
    fn rotated(&self, f: usize, g: usize) -> Option<((Wrench, f64), f64)> {
        let (nf, of) = &self.s.faces[f].plane;
        let (ng, og) = &self.s.faces[g].plane;
        let a = self.s.faces[f].height;
        let b = self.s.faces[g].height;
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
        let resid = (ra * self.s.faces[g].resid + rb * self.s.faces[f].resid) / norm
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
        let (n, off) = &self.s.faces[fi].plane;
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
        let stamp = self.s.stamp;
        let eps = self.eps;
        let fs = &mut self.s.faces;
        self.s.visible.clear();
        self.s.horizon.clear();
        self.s.visible.push(seed as u32);
        let (n, off) = &fs[seed].plane;
        fs[seed].height = dot(n, p) - off;
        fs[seed].seen = stamp;
        fs[seed].visible = stamp;
        let mut at = 0;
        while let Some(&f) = self.s.visible.get(at) {
            at += 1;
            let nbr = fs[f as usize].nbr;
            for (k, &g) in nbr.iter().enumerate() {
                let gi = g as usize;
                if fs[gi].seen != stamp {
                    fs[gi].seen = stamp;
                    let (n, off) = &fs[gi].plane;
                    let height = dot(n, p) - off;
                    fs[gi].height = height;
                    if height > eps {
                        fs[gi].visible = stamp;
                        self.s.visible.push(g);
                    }
                }
                if fs[gi].visible != stamp {
                    self.s.horizon.push((f, k as u8, g));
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
        self.s.stamp = self.s.stamp.checked_add(1).ok_or(HullError::Breakdown)?;
        self.horizon_from(&p, seed);
        for &f in &self.s.visible {
            self.s.faces[f as usize].alive = false;
        }
        // One new face per horizon ridge: the visible face's vertices with
        // the one opposite the ridge replaced by the apex, so its neighbour
        // across that slot is the hidden face.
        let first = self.s.faces.len();
        for h in 0..self.s.horizon.len() {
            let (f, k, g) = self.s.horizon[h];
            let (f, k, g) = (f as usize, k as usize, g as usize);
            let mut verts = self.s.faces[f].verts;
            verts[k] = apex;
            let mut nbr = [NONE; D];
            nbr[k] = g as u32;
            match self.rotated(f, g) {
                Some((plane, resid)) => self.push_face(verts, nbr, plane, Some(resid)),
                None => {
                    let plane = hyperplane(self.points, &verts, self.eps * 1e-3)
                        .ok_or(HullError::Breakdown)?;
                    self.push_face(verts, nbr, plane, None);
                }
            }
            let new = (self.s.faces.len() - 1) as u32;
            let back = self.s.faces[g]
                .nbr
                .iter_mut()
                .find(|s| **s == f as u32)
                .ok_or(HullError::Breakdown)?;
            *back = new;
        }
        self.link_cone(first, apex)?;
        Ok(first)
    }

    /// Pair the new faces (from `first` on) across the ridges through the
    /// apex: two faces meet there when their other four vertices agree.
    /// Those four vertices themselves are the ridge's key in an
    /// open-addressed table, so a match is exact.
    fn link_cone(&mut self, first: usize, apex: u32) -> Result<(), HullError> {
        let count = self.s.faces.len() - first;
        let want = (count * (D - 1) * 2).next_power_of_two();
        if self.s.links.len() < want {
            self.s.links = vec![Link::default(); want];
        }
        let bits = self.s.links.len().trailing_zeros();
        let mask = self.s.links.len() - 1;
        let stamp = self.s.stamp;
        for fi in first..first + count {
            let verts = self.s.faces[fi].verts;
            let keys = if self.points.len() <= 128 {
                bit_keys(&verts, apex)
            } else {
                sorted_keys(&verts, apex)
            }
            .ok_or(HullError::Breakdown)?;
            for (j, key) in keys {
                let j = j as usize;
                if self.s.faces[fi].nbr[j] != NONE {
                    continue;
                }
                let mut at = slot_of(key, bits);
                loop {
                    let l = self.s.links[at];
                    if l.stamp != stamp {
                        self.s.links[at] = Link {
                            key,
                            stamp,
                            face: fi as u32,
                            slot: j as u8,
                        };
                        break;
                    }
                    let other = l.face as usize;
                    // The same ridge, and not the same face twice.
                    if l.key == key && self.s.faces[other].verts[l.slot as usize] != verts[j] {
                        self.s.faces[fi].nbr[j] = l.face;
                        self.s.faces[other].nbr[l.slot as usize] = fi as u32;
                        // A matched entry is spent: no third face shares it.
                        self.s.links[at].key = SPENT;
                        break;
                    }
                    at = (at + 1) & mask;
                }
            }
        }
        let linked =
            (first..first + count).all(|fi| self.s.faces[fi].nbr.iter().all(|&x| x != NONE));
        if linked {
            Ok(())
        } else {
            Err(HullError::Breakdown)
        }
    }

    /// Face `fi`'s outward unit normal.
    pub(super) fn normal(&self, fi: usize) -> Wrench {
        self.s.faces[fi].plane.0
    }

    /// Refine until no face has a point beyond it: the whole hull.
    pub(super) fn every_facet(&mut self) -> Result<Vec<Facet>, HullError> {
        let mut work: Vec<usize> = (0..self.s.faces.len()).collect();
        while let Some(fi) = work.pop() {
            if !self.s.faces[fi].alive {
                continue;
            }
            if let Some((apex, _)) = self.support(fi) {
                let first = self.expand_with(apex, fi)?;
                work.extend(first..self.s.faces.len());
            }
        }
        Ok(self
            .s
            .faces
            .iter()
            .filter(|f| f.alive)
            .map(|f| Facet {
                normal: f.plane.0,
                offset: f.plane.1,
            })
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
        let mut buf = std::mem::take(&mut self.s.queue);
        buf.clear();
        buf.extend(
            (0..self.s.faces.len())
                .filter(|&i| self.s.faces[i].alive)
                .map(|i| Queued(key(&self.s.faces[i].plane), i as u32))
                .filter(|q| q.0.is_finite()),
        );
        let mut queue = BinaryHeap::from(buf);
        let out = self.lazy_search(&mut queue, key, floor);
        self.s.queue = queue.into_vec();
        out
    }

    /// The loop of [`Builder::lazy_min`] on its queue.
    ///
    /// A face is queued only if its key is at most the least positive key
    /// of a popped face's supporting hyperplane (its normal with the
    /// support along it): the true hull lies inside that hyperplane, so
    /// the answer is at most that bound and a face above it would be popped
    /// only after the answer. The bound holds for both keys here when the
    /// answer is positive, and a positive bound cannot cut off an answer at
    /// or below zero, so the faces popped, and the answer, are the same as
    /// with every face queued.
    fn lazy_search(
        &mut self,
        queue: &mut BinaryHeap<Queued>,
        key: &dyn Fn(&(Wrench, f64)) -> f64,
        floor: f64,
    ) -> Result<Lazy, HullError> {
        let mut bound = f64::INFINITY;
        while let Some(Queued(k, fi)) = queue.pop() {
            let fi = fi as usize;
            if !self.s.faces[fi].alive {
                continue;
            }
            let Some((apex, support)) = self.support(fi) else {
                return Ok(Lazy::Exact(k, fi));
            };
            if support <= floor {
                return Ok(Lazy::AtMost(support));
            }
            let above = key(&(self.s.faces[fi].plane.0, support));
            if above > 0.0 && above < bound {
                bound = above;
            }
            let first = self.expand_with(apex, fi)?;
            for i in first..self.s.faces.len() {
                let k = key(&self.s.faces[i].plane);
                if k.is_finite() && k <= bound {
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
