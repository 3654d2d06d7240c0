//! Convex hull of points in 6-D wrench space, for Ferrari-Canny Q1 and
//! task-wrench queries.
//!
//! Owns: the hull construction and queries on its facet hyperplanes. Does
//! not own: what the points mean (see `quality`).
//!
//! The builder is a quickhull that keeps facet adjacency: each facet knows
//! the facet across each of its six ridges, so the faces a new point sees
//! are found by a walk from one of them and the horizon is read off that
//! walk (no scan of every face, no sort of every ridge). A new face's
//! hyperplane is the old visible face's rotated about the horizon ridge
//! (a combination of the two normals that meet there, from the heights of
//! the new point over both that the walk measured), with a carried bound
//! on how far its vertices lie off it; where that bound would pass the
//! tolerance it is solved afresh. New faces are paired across the ridges
//! through the apex in a table keyed by the ridge's other four vertices
//! themselves (a bit mask for up to 128 points, else the sorted indices),
//! so a match is exact. Points are found by support queries (the farthest
//! point along a facet normal) instead of outside sets, so a lazy query
//! touches only the facets near its answer, and only faces that can still
//! be the answer are queued. A thread keeps the builder's buffers from one
//! hull to the next.
//!
//! The hull is simplicial: coplanar points are resolved by a tolerance
//! (`eps`, relative to the largest coordinate), so a flat face of the true
//! hull may be split into several simplices, all on the same hyperplane.
//! Every query here depends only on the hyperplanes, so the split is
//! harmless. Facets are oriented with a strictly interior point (the
//! centroid of the initial simplex).

mod builder;
mod ridges;
mod simplex;

use builder::{with_builder, Lazy};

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
    /// The construction could not place a new face or link one to its
    /// neighbours within the tolerance. Not seen on any input tried:
    /// random, lattice, duplicated and shifted sets, and real grasps.
    #[error("the hull construction broke down numerically")]
    Breakdown,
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
    /// Quickhull of `points` in 6-D (every facet).
    pub fn new(points: &[Wrench]) -> Result<Hull, HullError> {
        with_builder(points, |b| {
            let facets = b.every_facet()?;
            Ok(Hull { facets, eps: b.eps })
        })?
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

fn ray_key(dir: &Wrench) -> impl Fn(&(Wrench, f64)) -> f64 + '_ {
    move |(n, off): &(Wrench, f64)| {
        let c = dot(n, dir);
        if c > 0.0 {
            off / c
        } else {
            f64::INFINITY
        }
    }
}

/// What a depth query bounded below by a floor learned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Depth {
    /// The origin is not strictly inside the hull (no force closure).
    Outside,
    /// The distance from the origin to the boundary, and the outward
    /// normal of the facet that attains it (a good probe for the next,
    /// similar query).
    Exact {
        /// Ferrari-Canny Q1.
        depth: f64,
        /// The nearest facet's unit normal.
        normal: Wrench,
    },
    /// The depth is at most this (a support value), which is at most the
    /// floor asked: the query stopped there.
    AtMost(f64),
}

/// Ferrari-Canny depth of the origin in the hull of `points` (the distance
/// to the boundary) without building the whole hull: the lazy quickhull of
/// the builder's `lazy_min` refines only the facets nearest the origin. `None`
/// when the origin is not strictly inside.
pub fn origin_depth(points: &[Wrench]) -> Option<f64> {
    match origin_depth_above(points, f64::NEG_INFINITY, &[]) {
        Depth::Exact { depth, .. } => Some(depth),
        Depth::Outside | Depth::AtMost(_) => None,
    }
}

/// [`origin_depth`], unless the depth is certainly at most `floor`: then
/// the query stops as soon as it has an upper bound that low. A ranking
/// that only needs depths above its current cut-off pays the full query
/// only for the pairs that can still beat it.
///
/// `probes` are unit directions tried first: the support of the points
/// along any of them bounds the depth from above, so one at most `floor`
/// answers without a hull (the nearest facets of similar point sets are
/// good probes).
pub fn origin_depth_above(points: &[Wrench], floor: f64, probes: &[Wrench]) -> Depth {
    for u in probes {
        let support = points
            .iter()
            .map(|p| dot(u, p))
            .fold(f64::NEG_INFINITY, f64::max);
        if support <= floor {
            return Depth::AtMost(support);
        }
    }
    let depth = with_builder(points, |b| {
        match b.lazy_min(&|f: &(Wrench, f64)| f.1, floor) {
            Ok(Lazy::Exact(d, fi)) if d > b.eps && d.is_finite() => Depth::Exact {
                depth: d,
                normal: b.normal(fi),
            },
            Ok(Lazy::AtMost(d)) => Depth::AtMost(d),
            // Not inside, or (never seen) a numerical breakdown: no closure is
            // claimed that was not shown.
            _ => Depth::Outside,
        }
    });
    depth.unwrap_or(Depth::Outside)
}

/// How far the ray from the origin along unit `dir` stays inside the hull
/// of `points` (the origin must be strictly inside), lazily as
/// [`origin_depth`].
pub fn ray_exit(points: &[Wrench], dir: &Wrench) -> f64 {
    let exit = with_builder(points, |b| {
        match b.lazy_min(&ray_key(dir), f64::NEG_INFINITY) {
            Ok(Lazy::Exact(t, _)) => t,
            _ => 0.0,
        }
    });
    exit.unwrap_or(0.0)
}
