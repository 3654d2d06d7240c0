//! The exact lattice cast ([`generate`]): each triangle projected onto
//! the three axis planes, the grid lines it covers found by orientation
//! tests with a simulation-of-simplicity tie rule (`robust`'s exact
//! predicates), so that a line through an edge or a vertex hits exactly
//! one of the triangles that share it. Owns no storage format.

use super::*;

/// Orientation sign of the infinitesimally perturbed point `p + (e, e^2)`
/// relative to the directed edge `p_from -> p_to` when `p` lies exactly on
/// the edge's line (simulation of simplicity). Antisymmetric in the edge.
#[inline]
pub(super) fn sos_sign(from: [f64; 2], to: [f64; 2]) -> f64 {
    if from[1] != to[1] {
        if from[1] > to[1] {
            1.0
        } else {
            -1.0
        }
    } else if to[0] > from[0] {
        1.0
    } else {
        -1.0
    }
}

#[inline]
pub(super) fn orient(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
    robust::orient2d(
        robust::Coord { x: a[0], y: a[1] },
        robust::Coord { x: b[0], y: b[1] },
        robust::Coord { x: c[0], y: c[1] },
    )
}

/// Signed edge value of `p` against edge `from -> to`, never zero.
#[inline]
pub(super) fn edge(from: [f64; 2], to: [f64; 2], p: [f64; 2]) -> (f64, f64) {
    let e = orient(from, to, p);
    if e != 0.0 {
        (e, e.signum())
    } else {
        (0.0, sos_sign(from, to))
    }
}

/// A triangle projected on the grid plane of one axis.
pub(super) struct ProjTri {
    /// Corners in grid-plane coordinates `(u, v)`.
    pub(super) q: [[f64; 2]; 3],
    /// Corner coordinates along the axis.
    pub(super) depth: [f64; 3],
    /// Exact orientation of `q` (never zero).
    pub(super) orientation: f64,
    /// First and last grid column the triangle may cover.
    pub(super) cols: (usize, usize),
    /// Face index in the mesh.
    pub(super) face: u32,
}

/// Grid indices `i` in `0..n` whose coordinate `x0 + i * s` lies in
/// `[lo, hi]`, decided with the same expression the rasteriser evaluates (a
/// superset of the points the exact test can accept), or `None`.
#[inline]
pub(super) fn grid_range(lo: f64, hi: f64, x0: f64, s: f64, n: usize) -> Option<(usize, usize)> {
    let at = |i: usize| x0 + i as f64 * s;
    let guess_lo = ((lo - x0) / s).floor();
    let guess_hi = ((hi - x0) / s).ceil();
    if guess_hi < -1.0 || guess_lo > n as f64 {
        return None;
    }
    let mut a = (guess_lo.max(0.0) as usize).min(n - 1);
    let mut b = (guess_hi.max(0.0) as usize).min(n - 1);
    while a > 0 && at(a - 1) >= lo {
        a -= 1;
    }
    while a < n && at(a) < lo {
        a += 1;
    }
    while b + 1 < n && at(b + 1) <= hi {
        b += 1;
    }
    while b > 0 && at(b) > hi {
        b -= 1;
    }
    if a >= n || at(b) > hi || a > b {
        return None;
    }
    Some((a, b))
}

/// One axis' grid: its lines' counts and first coordinates, and the bands
/// of columns cast in parallel.
struct AxisPlan {
    k: usize,
    nu: usize,
    nv: usize,
    u0: f64,
    v0: f64,
    bands: Vec<(usize, usize)>,
}

/// Each axis' grid over the box, centred on it, `s` apart, and its bands
/// of columns (up to 16 per thread).
fn axis_plans(
    box_min: &[f64; 3],
    box_max: &[f64; 3],
    s: f64,
    count: &dyn Fn(usize) -> u64,
    threads: usize,
) -> Vec<AxisPlan> {
    (0..3)
        .map(|k| {
            let (ua, va) = uv_axes(k);
            let (nu, nv) = (count(ua) as usize, count(va) as usize);
            let u0 = 0.5 * (box_min[ua] + box_max[ua]) - 0.5 * (nu as f64 - 1.0) * s;
            let v0 = 0.5 * (box_min[va] + box_max[va]) - 0.5 * (nv as f64 - 1.0) * s;
            let nb = nu.min(threads * 16).max(1);
            let bands = (0..nb)
                .map(|b| (b * nu / nb, (b + 1) * nu / nb))
                .filter(|(a, b)| b > a)
                .collect();
            AxisPlan {
                k,
                nu,
                nv,
                u0,
                v0,
                bands,
            }
        })
        .collect()
}

/// The mesh's triangles projected on `plan`'s grid plane (edge-on ones
/// left out), and for each band the triangles that may cover its columns.
fn project_triangles(
    mesh: &Mesh,
    vertices: &[[f64; 3]],
    plan: &AxisPlan,
    s: f64,
) -> (Vec<ProjTri>, Vec<Vec<u32>>) {
    let k = plan.k;
    let (ua, va) = uv_axes(k);
    let tris: Vec<ProjTri> = mesh
        .faces
        .iter()
        .enumerate()
        .filter_map(|(fi, f)| {
            let p = f.map(|i| vertices[i as usize]);
            let q = p.map(|v| [v[ua], v[va]]);
            let o = orient(q[0], q[1], q[2]);
            if o == 0.0 {
                return None;
            }
            let umin = q[0][0].min(q[1][0]).min(q[2][0]);
            let umax = q[0][0].max(q[1][0]).max(q[2][0]);
            let (lo, hi) = grid_range(umin, umax, plan.u0, s, plan.nu)?;
            Some(ProjTri {
                q,
                depth: [p[0][k], p[1][k], p[2][k]],
                orientation: o,
                cols: (lo, hi),
                face: fi as u32,
            })
        })
        .collect();
    // Bucket triangle ids by band.
    let nb = plan.bands.len();
    let band_of_col = |c: usize| -> usize {
        // bands are (b*nu/nb .. (b+1)*nu/nb)
        let mut b = (c * nb) / plan.nu.max(1);
        while b + 1 < nb && plan.bands[b + 1].0 <= c {
            b += 1;
        }
        while b > 0 && plan.bands[b].0 > c {
            b -= 1;
        }
        b
    };
    let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); nb];
    for (ti, t) in tris.iter().enumerate() {
        let (b0, b1) = (band_of_col(t.cols.0), band_of_col(t.cols.1));
        for bucket in &mut buckets[b0..=b1] {
            bucket.push(ti as u32);
        }
    }
    (tris, buckets)
}

/// What one axis' band cast needs: the grid of the axis, its projected
/// triangles, the face normals and the box frame.
struct BandCtx<'a> {
    k: usize,
    nv: usize,
    u0: f64,
    v0: f64,
    s: f64,
    sigma: f64,
    tris: &'a [ProjTri],
    normals: &'a [[f32; 3]],
    rotation: nalgebra::Matrix3<f64>,
    origin: Vector3<f64>,
}

/// The contacts of the grid lines in columns `c0..c1` of one axis from the
/// triangles of `bucket`, each line's sorted along +axis (ties by face),
/// and the lines' offsets into them.
fn cast_band(
    ctx: &BandCtx<'_>,
    (c0, c1): (usize, usize),
    bucket: &[u32],
) -> (Vec<u32>, Vec<Contact>) {
    let (ua, va) = uv_axes(ctx.k);
    let nv = ctx.nv;
    let mut raw: Vec<(u32, f64, u32, bool)> = Vec::new();
    for &ti in bucket {
        let ProjTri {
            q,
            depth,
            orientation: o,
            cols: (lo, hi),
            face,
        } = &ctx.tris[ti as usize];
        let sign = o.signum();
        let vmin = q[0][1].min(q[1][1]).min(q[2][1]);
        let vmax = q[0][1].max(q[1][1]).max(q[2][1]);
        let Some((jlo, jhi)) = grid_range(vmin, vmax, ctx.v0, ctx.s, nv) else {
            continue;
        };
        let enters_forward = ctx.sigma * o < 0.0;
        for iu in (*lo).max(c0)..=(*hi).min(c1 - 1) {
            let pu = ctx.u0 + iu as f64 * ctx.s;
            for iv in jlo..=jhi {
                let p = [pu, ctx.v0 + iv as f64 * ctx.s];
                let (e0, s0) = edge(q[1], q[2], p);
                if s0 != sign {
                    continue;
                }
                let (e1, s1) = edge(q[2], q[0], p);
                if s1 != sign {
                    continue;
                }
                let (e2, s2) = edge(q[0], q[1], p);
                if s2 != sign {
                    continue;
                }
                let t = (e0 * depth[0] + e1 * depth[1] + e2 * depth[2]) / (e0 + e1 + e2);
                let t = if t.is_finite() {
                    t
                } else {
                    (depth[0] + depth[1] + depth[2]) / 3.0
                };
                let local = ((iu - c0) * nv + iv) as u32;
                raw.push((local, t, *face, enters_forward));
            }
        }
    }
    // Counting sort by line, then sort each line along +axis.
    let nlines = (c1 - c0) * nv;
    let mut offsets = vec![0u32; nlines + 1];
    for r in &raw {
        offsets[r.0 as usize + 1] += 1;
    }
    for i in 0..nlines {
        offsets[i + 1] += offsets[i];
    }
    let mut cursor = offsets.clone();
    let mut sorted = vec![(0u32, 0.0f64, 0u32, false); raw.len()];
    for r in raw {
        let c = &mut cursor[r.0 as usize];
        sorted[*c as usize] = r;
        *c += 1;
    }
    for w in offsets.windows(2) {
        sorted[w[0] as usize..w[1] as usize]
            .sort_unstable_by(|a, b| a.1.total_cmp(&b.1).then(a.2.cmp(&b.2)));
    }
    let contacts: Vec<Contact> = sorted
        .iter()
        .map(|&(local, t, face, enters_forward)| {
            let l = local as usize;
            let mut pb = Vector3::zeros();
            pb[ua] = ctx.u0 + (c0 + l / nv) as f64 * ctx.s;
            pb[va] = ctx.v0 + (l % nv) as f64 * ctx.s;
            pb[ctx.k] = t;
            let pm = ctx.rotation * pb + ctx.origin;
            Contact {
                point: [pm.x, pm.y, pm.z],
                normal: ctx.normals[face as usize],
                face,
                enters_forward,
            }
        })
        .collect();
    (offsets, contacts)
}

/// Generate every contact of `mesh` on the grid of `params`.
///
/// `progress(done, total)` is called as bands of grid lines complete.
pub fn generate(
    mesh: &Mesh,
    params: &GridParams,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<ContactSet, ContactError> {
    let s = params.resolution;
    if !(s.is_finite() && s > 0.0) {
        return Err(ContactError::BadResolution(s));
    }
    if !(params.margin_fraction.is_finite() && params.margin_fraction >= 0.0) {
        return Err(ContactError::BadMargin(params.margin_fraction));
    }
    let frame = box_frame(mesh, params.box_kind);
    let (box_min, box_max, ext) = grid_box(&frame.vertices, s)?;
    let count = |k: usize| -> u64 { ((ext[k] / s).floor() as u64).max(1) };
    let margin = params.margin_fraction * ext.iter().cloned().fold(0.0, f64::max);
    let normals: Vec<[f32; 3]> = (0..mesh.faces.len())
        .map(|f| {
            let n = mesh.face_normal(f);
            [n.x as f32, n.y as f32, n.z as f32]
        })
        .collect();

    // Per axis: grid geometry and bands of columns.
    let threads = rayon::current_num_threads().max(1);
    let plans = axis_plans(&box_min, &box_max, s, &count, threads);
    let total_bands: usize = plans.iter().map(|p| p.bands.len()).sum();
    let done = AtomicUsize::new(0);
    let rotation = frame.rotation;
    let origin = frame.origin;

    let mut lines_out = Vec::with_capacity(3);
    let mut hits: Vec<Contact> = Vec::new();
    for plan in &plans {
        let k = plan.k;
        let sigma = if k == 1 { -1.0 } else { 1.0 };
        // Projected triangles and their column ranges, bucketed by band.
        let (tris, buckets) = project_triangles(mesh, &frame.vertices, plan, s);
        let ctx = BandCtx {
            k,
            nv: plan.nv,
            u0: plan.u0,
            v0: plan.v0,
            s,
            sigma,
            tris: &tris,
            normals: &normals,
            rotation,
            origin,
        };
        let band_results: Vec<(Vec<u32>, Vec<Contact>)> = plan
            .bands
            .par_iter()
            .zip(buckets.par_iter())
            .map(|(&band, bucket)| {
                let out = cast_band(&ctx, band, bucket);
                let n = done.fetch_add(1, Ordering::Relaxed) + 1;
                progress(n, total_bands);
                out
            })
            .collect();
        let mut offsets = Vec::with_capacity(plan.nu * plan.nv + 1);
        offsets.push(hits.len() as u32);
        for (off, contacts) in band_results {
            let base = hits.len() as u32;
            offsets.extend(off[1..].iter().map(|o| base + o));
            hits.extend(contacts);
        }
        lines_out.push(AxisLines {
            axis: k as u8,
            nu: plan.nu as u32,
            nv: plan.nv as u32,
            u0: plan.u0,
            v0: plan.v0,
            offsets,
        });
    }
    let r = frame.rotation;
    Ok(ContactSet {
        box_kind: params.box_kind,
        resolution: s,
        margin,
        mesh_from_box_rotation: [
            r[(0, 0)],
            r[(0, 1)],
            r[(0, 2)],
            r[(1, 0)],
            r[(1, 1)],
            r[(1, 2)],
            r[(2, 0)],
            r[(2, 1)],
            r[(2, 2)],
        ],
        mesh_from_box_translation: [frame.origin.x, frame.origin.y, frame.origin.z],
        box_min,
        box_max,
        lines: lines_out,
        hits,
    })
}

/// The lattice box's lower and upper corners and extent (box frame).
type GridBox = ([f64; 3], [f64; 3], Vec<f64>);

/// The box of `vertices` (box frame): its corners and extent, refused when
/// a lattice of spacing `s` over it would cast more than [`MAX_LINES`]
/// lines.
fn grid_box(vertices: &[[f64; 3]], s: f64) -> Result<GridBox, ContactError> {
    let mut box_min = [f64::INFINITY; 3];
    let mut box_max = [f64::NEG_INFINITY; 3];
    for v in vertices {
        for k in 0..3 {
            box_min[k] = box_min[k].min(v[k]);
            box_max[k] = box_max[k].max(v[k]);
        }
    }
    let ext: Vec<f64> = (0..3).map(|k| box_max[k] - box_min[k]).collect();
    let count = |k: usize| -> u64 { ((ext[k] / s).floor() as u64).max(1) };
    let total_lines: u64 = (0..3)
        .map(|k| {
            let (u, v) = uv_axes(k);
            count(u).saturating_mul(count(v))
        })
        .fold(0u64, |a, b| a.saturating_add(b));
    if total_lines > MAX_LINES || ext.iter().any(|e| (e / s) > 1e9) {
        return Err(ContactError::TooManyRays {
            resolution: s,
            lines: total_lines,
            limit: MAX_LINES,
        });
    }
    Ok((box_min, box_max, ext))
}
