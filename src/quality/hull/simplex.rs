//! The geometry under the builder: the hyperplane through six wrenches and
//! the initial simplex of the quickhull.
//!
//! Owns: those two solves. Does not own: the faces and their adjacency
//! (`builder`).

use super::{dot, sub, HullError, Wrench, D};

/// Unit normal and offset of the hyperplane through `D` points: the null
/// vector of the 5 x 6 matrix of edge vectors by Gaussian elimination with
/// full pivoting; `None` when a pivot is at most `eps` (the points are
/// affinely dependent).
pub(super) fn hyperplane(pts: &[Wrench], verts: &[u32; D], eps: f64) -> Option<(Wrench, f64)> {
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

/// Seven affinely independent points, greedily farthest from the span of
/// those already chosen.
pub(super) fn initial_simplex(points: &[Wrench], eps: f64) -> Result<[u32; D + 1], HullError> {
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
