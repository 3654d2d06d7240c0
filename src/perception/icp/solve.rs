//! The SE(3) Gauss-Newton solve shared by ICP and the silhouette
//! refinement ([`super::super::refine`]): the normal equations' sums
//! ([`Acc`]), the damped Cholesky step, the degeneracy classification of
//! the normalised Hessian and the step constrained to hold the motions the
//! data does not fix ([`Held`]). Owns no correspondences.

use super::*;

/// Per-chunk sums of one iteration.
#[derive(Clone, Copy)]
pub(super) struct Acc {
    pub(super) h: [f64; 21],
    pub(super) g: [f64; 6],
    /// Sum of the inliers' levers `R p` and of their squared norms (the
    /// centroid and radius of the normalised step).
    pub(super) s1: [f64; 3],
    pub(super) s2: f64,
    pub(super) r2: f64,
    pub(super) d2: f64,
    pub(super) n: usize,
    pub(super) rej: [usize; 4],
}

impl Acc {
    pub(super) fn zero() -> Self {
        Acc {
            h: [0.0; 21],
            g: [0.0; 6],
            s1: [0.0; 3],
            s2: 0.0,
            r2: 0.0,
            d2: 0.0,
            n: 0,
            rej: [0; 4],
        }
    }
    pub(super) fn add(mut self, o: Acc) -> Acc {
        for k in 0..21 {
            self.h[k] += o.h[k];
        }
        for k in 0..6 {
            self.g[k] += o.g[k];
        }
        for k in 0..3 {
            self.s1[k] += o.s1[k];
        }
        self.s2 += o.s2;
        self.r2 += o.r2;
        self.d2 += o.d2;
        self.n += o.n;
        for k in 0..4 {
            self.rej[k] += o.rej[k];
        }
        self
    }
}

pub(super) fn unpack(u: &[f64; 21]) -> Matrix6<f64> {
    let mut h = Matrix6::zeros();
    let mut m = 0;
    for a in 0..6 {
        for b in a..6 {
            h[(a, b)] = u[m];
            h[(b, a)] = u[m];
            m += 1;
        }
    }
    h
}

/// Solves `H x = b` by Cholesky; a rank-deficient `H` (an unobservable
/// direction, e.g. the rotation of a sphere) gets a tiny Levenberg damping
/// so that the step in that direction is zero instead of arbitrary.
pub(super) fn solve(h: &Matrix6<f64>, b: &Vector6<f64>) -> Vector6<f64> {
    damped(h)
        .cholesky()
        .map(|c| c.solve(b))
        .unwrap_or_else(Vector6::zeros)
}

/// A motion held at the seed by a degeneracy-aware registration, in the
/// target frame (the object's, when the model is the target: constant for
/// a rigid object, so a tracker can hand it to the next frame's
/// [`register_holding`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Held {
    /// No rotation about this unit axis.
    Turn(Vector3<f64>),
    /// No translation along this unit direction.
    Slide(Vector3<f64>),
}

/// The Gauss-Newton step that holds `held` (or, when `held` is `None`,
/// the degenerate directions it finds), and what it held.
///
/// In `y = (dt', l dtheta)`, the twist about the centroid `c` of the
/// inliers' levers with its rotation scaled by their RMS radius `l` (so
/// that the six eigenvalues of `H_y = T^T H T` compare; `x = T y`,
/// `dtheta = y_r / l`, `dt = dt' - dtheta x c`), the eigenvectors with
/// `lambda < ratio lambda_max` span the motions the data does not fix.
/// Projecting them out of the step is not enough: which part of a step
/// "moves along" them depends on the metric, and a turn about a mug's axis
/// leaks in through the other directions frame after frame. So the step is
/// constrained by what the unobserved motion is: for each direction of
/// that space that is mostly a turn (a singular value of its rotation
/// rows of at least 1/2), no rotation about that axis; for the rest (a
/// plane's slide), no translation along it. Then
/// `y = Z (Z^T H_y Z)^-1 (-Z^T g_y)` over a basis `Z` of the constraints'
/// null space.
pub(super) fn solve_held(
    h: &Matrix6<f64>,
    g: &Vector6<f64>,
    acc: &Acc,
    ratio: f64,
    hold_slides: bool,
    held: Option<&[Held]>,
) -> Option<(Vector6<f64>, Vec<Held>, Vec<f64>)> {
    let t = normaliser(acc);
    let hy = t.transpose() * h * t;
    let gy = t.transpose() * g;
    let eig = hy.symmetric_eigen();
    let lmax = eig.eigenvalues.max();
    if !(lmax > 0.0 && lmax.is_finite()) {
        return None;
    }
    let found;
    let held = match held {
        Some(hd) => hd,
        None => {
            found = classify(&eig, ratio, hold_slides)?;
            &found[..]
        }
    };
    if held.is_empty() {
        return Some((solve(h, &(-g)), Vec::new(), Vec::new()));
    }
    // Rows of A in y: a turn about u is u . y_r, a slide along s is s . dt'.
    let hy_inv = damped(&hy).cholesky()?.inverse();
    let rows: Vec<Vector6<f64>> = held.iter().map(Held::row).collect();
    let information = rows
        .iter()
        .map(|a| 1.0 / (a.dot(&(hy_inv * a)) * lmax))
        .collect();
    let y = solve_constrained(&hy, &(-gy), &rows)?;
    Some((t * y, held.to_vec(), information))
}

/// `T` of the twist normalisation (see [`solve_held`]): `x = T y`, `y =
/// (dt', l dtheta)` about the centroid `c` of the inliers' levers, `l`
/// their RMS radius.
pub(super) fn normaliser(acc: &Acc) -> Matrix6<f64> {
    let n = acc.n as f64;
    let c = Vector3::from_column_slice(&acc.s1) / n;
    let l = (acc.s2 / n - c.norm_squared()).max(1e-12).sqrt();
    let mut t = Matrix6::<f64>::identity();
    t.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(c.cross_matrix() / l));
    t.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&(Matrix3::identity() / l));
    t
}

/// The motions the normalised Hessian `H_y` (eigen-decomposed) does not
/// fix: its eigenvectors below `ratio` of the largest eigenvalue, each
/// direction of their span that is mostly a turn (a singular value of its
/// rotation rows of at least 1/2) as a turn about that axis, the rest (with
/// `slides`) as a slide along it. `None` when `H_y` is not positive.
pub(super) fn classify(
    eig: &nalgebra::SymmetricEigen<f64, nalgebra::U6>,
    ratio: f64,
    slides: bool,
) -> Option<Vec<Held>> {
    use nalgebra::DMatrix;
    let lmax = eig.eigenvalues.max();
    if !(lmax > 0.0 && lmax.is_finite()) {
        return None;
    }
    let cols: Vec<usize> = (0..6)
        .filter(|&i| eig.eigenvalues[i] < ratio * lmax)
        .collect();
    let mut out = Vec::new();
    if cols.is_empty() {
        return Some(out);
    }
    let null = DMatrix::from_fn(6, cols.len(), |r, j| eig.eigenvectors[(r, cols[j])]);
    let svd = null.rows(3, 3).into_owned().svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    for (j, &sv) in svd.singular_values.iter().enumerate() {
        if sv >= 0.5 {
            out.push(Held::Turn(Vector3::new(u[(0, j)], u[(1, j)], u[(2, j)])));
        } else if slides {
            let tr = null.rows(0, 3) * v_t.row(j).transpose();
            let tr = Vector3::new(tr[0], tr[1], tr[2]);
            out.push(Held::Slide(tr.try_normalize(1e-12)?));
        }
    }
    Some(out)
}

/// The ratio below which [`IcpResult::unobserved`] reports a motion when
/// the registration holds none (`degenerate_ratio` 0): the tracker's
/// default hold ratio.
pub const OBSERVABILITY_RATIO: f64 = 0.035;

impl Held {
    /// The constraint row of this motion in a step `(dt, dtheta)`: a turn
    /// about `u` is `u . dtheta`, a slide along `s` is `s . dt`.
    pub(crate) fn row(&self) -> Vector6<f64> {
        let mut a = Vector6::zeros();
        match self {
            Held::Turn(u) => a.fixed_rows_mut::<3>(3).copy_from(u),
            Held::Slide(s) => a.fixed_rows_mut::<3>(0).copy_from(s),
        }
        a
    }
}

/// The `x` solving `h x = b` over the motions orthogonal to every row of
/// `rows` (independent ones): `Z (Z^T h Z)^-1 Z^T b`, `Z` the eigenvectors
/// of `A^T A` with eigenvalue 0 (6 - k of them); `None` where `Z^T h Z` is
/// not positive definite.
pub(crate) fn solve_constrained(
    h: &Matrix6<f64>,
    b: &Vector6<f64>,
    rows: &[Vector6<f64>],
) -> Option<Vector6<f64>> {
    use nalgebra::DMatrix;
    let ata: Matrix6<f64> = rows.iter().map(|a| a * a.transpose()).sum();
    let e2 = ata.symmetric_eigen();
    let mut idx: Vec<usize> = (0..6).collect();
    idx.sort_by(|&p, &q| e2.eigenvalues[p].total_cmp(&e2.eigenvalues[q]));
    let free = DMatrix::from_fn(6, 6 - rows.len().min(6), |r, j| {
        e2.eigenvectors[(r, idx[j])]
    });
    let hd = DMatrix::from_fn(6, 6, |r, q| h[(r, q)]);
    let bd = DMatrix::from_fn(6, 1, |r, _| b[r]);
    let hz = free.transpose() * &hd * &free;
    let z = hz.cholesky()?.solve(&(free.transpose() * bd));
    let xv = &free * z;
    Some(Vector6::from_fn(|r, _| xv[(r, 0)]))
}

pub(super) fn inverse(h: &Matrix6<f64>) -> Matrix6<f64> {
    damped(h)
        .cholesky()
        .map(|c| c.inverse())
        .unwrap_or_else(|| Matrix6::identity() * f64::INFINITY)
}

/// `h` with `1e-9` of its mean diagonal added to the diagonal.
pub(crate) fn damped(h: &Matrix6<f64>) -> Matrix6<f64> {
    let scale = h.trace() / 6.0;
    let mut d = *h;
    for k in 0..6 {
        d[(k, k)] += 1e-9 * scale + 1e-300;
    }
    d
}
