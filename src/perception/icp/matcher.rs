//! The correspondence search of one ICP registration: for each source
//! point at the current pose, its nearest target point (in the ray-scaled
//! metric, from the closest-point grid, or from the exact cell index,
//! seeded with the point's match at the last iteration), the gates
//! (distance, back face, normal, colour) and the point's share of the
//! Gauss-Newton sums. Set up once per registration, run once per
//! iteration. Owns the gates and the sums; not the iteration, the stop
//! rule or the solve (`icp`, `icp::solve`).

use std::sync::atomic::{AtomicU32, Ordering::Relaxed};

use nalgebra::{Isometry3, Matrix3, UnitQuaternion, Vector3};
use rayon::prelude::*;

use super::solve::Acc;
use super::{IcpError, IcpParams, IcpTarget};
use crate::perception::cloud::{to_f64, PointCloud};
use crate::perception::nn_cells::{CellIndex, NONE};
use crate::perception::nn_grid::ClosestPointGrid;

/// A colour, RGB in [0, 1].
type Rgb = [f32; 3];

/// What one registration's correspondences are searched with.
pub(super) struct Matcher<'a> {
    source: &'a PointCloud,
    target: &'a IcpTarget,
    t_normals: &'a [[f32; 3]],
    s_normals: Option<&'a [[f32; 3]]>,
    /// The source's and the target's colours.
    colours: Option<(&'a [Rgb], &'a [Rgb])>,
    normal_cos: f64,
    color_l1: f32,
    oriented: bool,
    cull: bool,
    grid: Option<&'a ClosestPointGrid>,
    /// The anisotropic metric and the index over the squeezed target.
    aniso: Option<(Matrix3<f32>, CellIndex)>,
    /// Each source point's match at the last iteration that found one (or
    /// `NONE`): the seed of its next search. Any target point would do as
    /// a seed; one near the answer makes the search short.
    seeds: Vec<AtomicU32>,
}

impl<'a> Matcher<'a> {
    /// The search for `source` (Morton-ordered) onto `target` from `init`
    /// under `params`; fails where a gate lacks its input or the grid's
    /// band is narrower than the distance gate.
    pub(super) fn new(
        source: &'a PointCloud,
        target: &'a IcpTarget,
        init: &Isometry3<f64>,
        params: &IcpParams,
    ) -> Result<Matcher<'a>, IcpError> {
        let tgt = &target.cloud;
        let t_normals = tgt
            .normals
            .as_deref()
            .ok_or(IcpError::TargetWithoutNormals)?;
        let s_normals = match params.normal_cos {
            Some(_) => Some(source.normals.as_deref().ok_or(IcpError::GateInput {
                gate: "normal",
                cloud: "source",
                what: "normals",
            })?),
            None => None,
        };
        let colours = match params.color_l1 {
            Some(_) => {
                let s = source.colors.as_deref().ok_or(IcpError::GateInput {
                    gate: "colour",
                    cloud: "source",
                    what: "colours",
                })?;
                let t = tgt.colors.as_deref().ok_or(IcpError::GateInput {
                    gate: "colour",
                    cloud: "target",
                    what: "colours",
                })?;
                Some((s, t))
            }
            None => None,
        };
        let normal_cos = params.normal_cos.unwrap_or(-2.0);
        let color_l1 = params.color_l1.unwrap_or(f64::INFINITY) as f32;
        let oriented = params.normals_oriented;
        let cull = params.cull_back_faces;
        // The closest-point grid answers in the Euclidean metric only.
        let grid = target.grid.as_ref().filter(|_| params.ray_scale >= 1.0);
        if let Some(g) = grid {
            if params.max_distance > g.band() {
                return Err(IcpError::BadParameter(format!(
                    "max distance {} m exceeds the target grid's band {} m",
                    params.max_distance,
                    g.band()
                )));
            }
        }
        // The anisotropic metric `M = I - (1 - s) d d^T` along the line of
        // sight `d` (target frame, at `init`), and the index over `M q`.
        let aniso = (params.ray_scale < 1.0).then(|| {
            let c = source.points.iter().map(to_f64).sum::<Vector3<f64>>();
            let d = init.rotation * c.try_normalize(1e-12).unwrap_or(Vector3::z());
            let m: Matrix3<f32> =
                (Matrix3::identity() - (1.0 - params.ray_scale) * d * d.transpose()).cast::<f32>();
            let squeezed: Vec<[f32; 3]> = tgt
                .points
                .iter()
                .map(|q| {
                    let v = m * nalgebra::Vector3::new(q[0], q[1], q[2]);
                    [v.x, v.y, v.z]
                })
                .collect();
            (m, CellIndex::build(&squeezed))
        });

        Ok(Matcher {
            source,
            target,
            t_normals,
            s_normals,
            colours,
            normal_cos,
            color_l1,
            oriented,
            cull,
            grid,
            aniso,
            seeds: (0..source.len()).map(|_| AtomicU32::new(NONE)).collect(),
        })
    }

    /// The sums over the source points `order` at the pose (`rot`, `t`)
    /// with the distance gate `gate` (m).
    pub(super) fn accumulate(
        &self,
        order: &[u32],
        rot: &UnitQuaternion<f64>,
        t: &Vector3<f64>,
        gate: f64,
    ) -> Acc {
        let gate2 = (gate * gate) as f32;
        // The searches take points strictly nearer than their bound; the
        // gate keeps a point at exactly `gate`.
        let bound2 = if gate2.is_finite() {
            f32::from_bits(gate2.to_bits() + 1)
        } else {
            gate2
        };
        let r: Matrix3<f32> = rot.to_rotation_matrix().matrix().cast::<f32>();
        let tf: Vector3<f32> = t.cast::<f32>();
        order
            .par_chunks(1024)
            .map(|chunk| {
                let mut acc = Acc::zero();
                for &i in chunk {
                    self.add_point(i as usize, &r, &tf, (gate2, bound2), &mut acc);
                }
                acc
            })
            .reduce(Acc::zero, Acc::add)
    }

    /// The target point nearest to `q` within `bound2` (squared) in
    /// `cells`, searched from source point `i`'s last match.
    #[inline]
    fn nearest(&self, i: usize, cells: &CellIndex, q: &[f32; 3], bound2: f32) -> Option<usize> {
        let (j, _) = cells.nearest(q, bound2, self.seeds[i].load(Relaxed));
        if j == NONE {
            return None;
        }
        self.seeds[i].store(j, Relaxed);
        Some(j as usize)
    }

    /// Source point `i`'s correspondence, gated, added to `acc` (or
    /// counted as rejected by its gate).
    #[inline]
    fn add_point(
        &self,
        i: usize,
        r: &Matrix3<f32>,
        tf: &Vector3<f32>,
        (gate2, bound2): (f32, f32),
        acc: &mut Acc,
    ) {
        let (source, target, tgt, t_normals) =
            (self.source, self.target, &self.target.cloud, self.t_normals);
        let (s_normals, colours, grid, aniso) =
            (self.s_normals, self.colours, self.grid, &self.aniso);
        let (normal_cos, color_l1, oriented, cull) =
            (self.normal_cos, self.color_l1, self.oriented, self.cull);
        let p = source.points[i];
        let rp = r * nalgebra::Vector3::new(p[0], p[1], p[2]);
        let pt = rp + tf;
        let query = [pt.x, pt.y, pt.z];
        // The nearest target point within the gate: in the squeezed
        // metric (no longer than the Euclidean one, so the gate bounds it
        // too), from the grid (none within its band: a distance
        // rejection), or from the cell index.
        let j = match (&aniso, grid) {
            (Some((m, cells)), _) => {
                let sq = m * pt;
                self.nearest(i, cells, &[sq.x, sq.y, sq.z], bound2)
            }
            (None, Some(g)) => g.lookup(&query).map(|j| j as usize),
            (None, None) => self.nearest(i, &target.cells, &query, bound2),
        };
        let Some(j) = j else {
            acc.rej[0] += 1;
            return;
        };
        let q = tgt.points[j];
        let dist2 = (pt.x - q[0]).powi(2) + (pt.y - q[1]).powi(2) + (pt.z - q[2]).powi(2);
        if dist2 > gate2 {
            acc.rej[0] += 1;
            return;
        }
        let nq = t_normals[j];
        if cull {
            let v = (q[0] - tf.x) * nq[0] + (q[1] - tf.y) * nq[1] + (q[2] - tf.z) * nq[2];
            if v > 0.0 {
                acc.rej[3] += 1;
                return;
            }
        }
        if let Some(sn) = s_normals {
            let ns = r * nalgebra::Vector3::new(sn[i][0], sn[i][1], sn[i][2]);
            let c = (ns.x * nq[0] + ns.y * nq[1] + ns.z * nq[2]) as f64;
            let c = if oriented { c } else { c.abs() };
            if c < normal_cos {
                acc.rej[1] += 1;
                return;
            }
        }
        if let Some((sc, tc)) = colours {
            let (a, b) = (sc[i], tc[j]);
            let l1 = (a[0] - b[0]).abs() + (a[1] - b[1]).abs() + (a[2] - b[2]).abs();
            if l1 > color_l1 {
                acc.rej[2] += 1;
                return;
            }
        }
        let n = Vector3::new(nq[0] as f64, nq[1] as f64, nq[2] as f64);
        let d = Vector3::new(
            (pt.x - q[0]) as f64,
            (pt.y - q[1]) as f64,
            (pt.z - q[2]) as f64,
        );
        let res = n.dot(&d);
        let lever = Vector3::new(rp.x as f64, rp.y as f64, rp.z as f64);
        let c = lever.cross(&n);
        let jac = [n.x, n.y, n.z, c.x, c.y, c.z];
        let mut m = 0;
        for a in 0..6 {
            for b in a..6 {
                acc.h[m] += jac[a] * jac[b];
                m += 1;
            }
            acc.g[a] += jac[a] * res;
        }
        acc.s1[0] += lever.x;
        acc.s1[1] += lever.y;
        acc.s1[2] += lever.z;
        acc.s2 += lever.norm_squared();
        acc.r2 += res * res;
        acc.d2 += dist2 as f64;
        acc.n += 1;
    }
}
