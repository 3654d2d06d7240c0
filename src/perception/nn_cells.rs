//! An exact nearest-neighbour index for searches within a distance bound:
//! the cloud's points sorted into a dense grid of cubic cells (one counting
//! sort), cells stored row by row along x, so that the points of a run of
//! cells along a row are one contiguous span. A search walks the rows of
//! the ball of its current bound, the query's own slab and row first, and
//! shrinks the ball as it finds nearer points; a query with nothing within
//! the bound costs a few empty spans, where a k-d tree descends to the far
//! leaves to find its nearest point anyway. Building it costs a pass over
//! the points and one over the cells (about a millisecond for 20,000), so
//! a single-shot registration pays little for it.
//!
//! Owns: the cell size (from the cloud's spread), the build and the bounded
//! search, with a seed (a point already known to be near, such as the last
//! iteration's match) that tightens the bound from the start. Does not own:
//! k-nearest searches (normals use the k-d tree [`super::cloud::Tree`]) or
//! the approximate closest-point look-up of [`super::nn_grid`].
//!
//! The answer is exact: the point of least squared distance (computed in
//! `f32` as `dx*dx + dy*dy + dz*dz`) among those strictly nearer than the
//! bound; of equally near points, the seed if it is one, else whichever
//! the search meets first (so a tie can go another way than in a k-d
//! tree: both answers are at the least distance). Cell bounds are
//! widened by a few rounding units of the coordinates, so that no point
//! is pruned by rounding.

/// No point.
pub const NONE: u32 = u32::MAX;

/// Points per occupied cell the cell size aims at.
const TARGET_OCCUPANCY: f32 = 32.0;

/// See the module doc.
#[derive(Debug, Clone)]
pub struct CellIndex {
    origin: [f32; 3],
    cell: f32,
    inv: f32,
    dims: [usize; 3],
    /// `start[c]..start[c + 1]`: the points of cell `c = (z * ny + y) * nx + x`.
    start: Vec<u32>,
    /// The points' coordinates in cell order, one array per axis (so that
    /// a span's distances are computed four at a time).
    xyz: [Vec<f32>; 3],
    /// The points' indices in cell order.
    ids: Vec<u32>,
    /// Point `j` is at `slot[j]` in cell order.
    slot: Vec<u32>,
    /// How far rounding can put a point outside its cell, metres.
    slack: f32,
}

impl CellIndex {
    /// Builds the index over `points` (finite coordinates), with a cell
    /// size chosen so that an occupied cell holds about
    /// `TARGET_OCCUPANCY` (32) points.
    pub fn build(points: &[[f32; 3]]) -> Self {
        let (mut lo, mut hi) = super::cloud::bounds(points);
        if points.is_empty() {
            lo = [0.0; 3];
            hi = [0.0; 3];
        }
        let ext = [0, 1, 2].map(|k| (hi[k] - lo[k]).max(0.0));
        let mag = (0..3).fold(0.0f32, |m, k| m.max(lo[k].abs()).max(hi[k].abs()));
        // A first guess for points on a surface of half the box's area,
        // then one correction from the occupancy it gives.
        let area = (ext[0] * ext[1] + ext[1] * ext[2] + ext[2] * ext[0]).max(0.0);
        let n = points.len().max(1) as f32;
        let floor = (mag * 1e-5).max(1e-6);
        let mut cell = (TARGET_OCCUPANCY * area / n).sqrt().max(floor);
        let mut index = CellIndex::with_cell(points, lo, ext, cell, mag);
        let occupied = index
            .start
            .windows(2)
            .filter(|w| w[1] > w[0])
            .count()
            .max(1);
        let occupancy = n / occupied as f32;
        let factor = (TARGET_OCCUPANCY / occupancy).sqrt().clamp(0.5, 2.0);
        if !(0.8..=1.25).contains(&factor) {
            cell = (cell * factor).max(floor);
            index = CellIndex::with_cell(points, lo, ext, cell, mag);
        }
        index
    }

    /// The index with cells of side `cell` (enlarged where the grid would
    /// pass four cells per point and 64k cells) over the box `lo + [0, ext]`.
    fn with_cell(points: &[[f32; 3]], lo: [f32; 3], ext: [f32; 3], cell: f32, mag: f32) -> Self {
        let cap = (4 * points.len()).max(1 << 16) as f32;
        let mut cell = cell;
        let dims_for = |c: f32| ext.map(|e| (e / c).floor() as usize + 1);
        loop {
            let d = dims_for(cell);
            if (d[0] as f32) * (d[1] as f32) * (d[2] as f32) <= cap {
                break;
            }
            cell *= 1.25;
        }
        let dims = dims_for(cell);
        let inv = 1.0 / cell;
        let [nx, ny, nz] = dims;
        let coord = |v: f32, k: usize| (((v - lo[k]) * inv) as usize).min(dims[k] - 1);
        let cells: Vec<u32> = points
            .iter()
            .map(|p| ((coord(p[2], 2) * ny + coord(p[1], 1)) * nx + coord(p[0], 0)) as u32)
            .collect();
        let mut start = vec![0u32; nx * ny * nz + 1];
        for &c in &cells {
            start[c as usize + 1] += 1;
        }
        for c in 1..start.len() {
            start[c] += start[c - 1];
        }
        let mut next = start.clone();
        let n = points.len();
        let mut xyz = [vec![0.0f32; n], vec![0.0f32; n], vec![0.0f32; n]];
        let mut order = vec![0u32; n];
        let mut slot = vec![0u32; n];
        for (j, (p, &c)) in points.iter().zip(&cells).enumerate() {
            let s = next[c as usize];
            next[c as usize] += 1;
            for k in 0..3 {
                xyz[k][s as usize] = p[k];
            }
            order[s as usize] = j as u32;
            slot[j] = s;
        }
        CellIndex {
            origin: lo,
            cell,
            inv,
            dims,
            start,
            xyz,
            ids: order,
            slot,
            slack: 8.0 * f32::EPSILON * (mag + cell),
        }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    /// Whether the index holds no point.
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    /// Side of a cell, metres.
    pub fn cell(&self) -> f64 {
        self.cell as f64
    }

    /// Squared distance from `q` to point `j`, as the search computes it.
    #[inline]
    pub fn distance2(&self, j: u32, q: &[f32; 3]) -> f32 {
        let s = self.slot[j as usize] as usize;
        d2([self.xyz[0][s], self.xyz[1][s], self.xyz[2][s]], q)
    }

    /// The point nearest to `q` of those strictly nearer than `bound2`
    /// (squared metres), with its squared distance; `(NONE, bound2)` when
    /// there is none. A `seed` (or [`NONE`]) nearer than the bound starts
    /// the search at its distance: the answer is the same, found sooner.
    #[inline]
    pub fn nearest(&self, q: &[f32; 3], bound2: f32, seed: u32) -> (u32, f32) {
        let mut best = (NONE, bound2);
        if seed != NONE {
            let d = self.distance2(seed, q);
            if d < bound2 {
                best = (seed, d);
            }
        }
        if self.ids.is_empty() {
            return best;
        }
        let [_, _, nz] = self.dims;
        let zc = self.home(q[2], 2);
        for z in zc..nz {
            if !self.slab(q, z, &mut best) {
                break;
            }
        }
        for z in (0..zc).rev() {
            if !self.slab(q, z, &mut best) {
                break;
            }
        }
        best
    }

    /// The cell coordinate along axis `k` nearest to `v`.
    #[inline]
    fn home(&self, v: f32, k: usize) -> usize {
        let f = (v - self.origin[k]) * self.inv;
        if f >= 0.0 {
            (f as usize).min(self.dims[k] - 1)
        } else {
            0
        }
    }

    /// How far `v` lies outside the cells at coordinate `i` along axis `k`
    /// (0 inside), less the rounding slack.
    #[inline]
    fn gap(&self, v: f32, i: usize, k: usize) -> f32 {
        let a = self.origin[k] + i as f32 * self.cell;
        let b = a + self.cell;
        ((a - v).max(v - b) - self.slack).max(0.0)
    }

    /// Searches slab `z`; false when the whole slab lies beyond the bound
    /// (and so do the slabs beyond it).
    #[inline]
    fn slab(&self, q: &[f32; 3], z: usize, best: &mut (u32, f32)) -> bool {
        let gz = self.gap(q[2], z, 2);
        let gz2 = gz * gz;
        if gz2 >= best.1 {
            return false;
        }
        let ny = self.dims[1];
        let yc = self.home(q[1], 1);
        for y in yc..ny {
            if !self.row(q, z, y, gz2, best) {
                break;
            }
        }
        for y in (0..yc).rev() {
            if !self.row(q, z, y, gz2, best) {
                break;
            }
        }
        true
    }

    /// Searches row `(y, z)` over the cells the ball reaches; false when
    /// the row lies beyond the bound.
    #[inline]
    fn row(&self, q: &[f32; 3], z: usize, y: usize, gz2: f32, best: &mut (u32, f32)) -> bool {
        let gy = self.gap(q[1], y, 1);
        let g2 = gz2 + gy * gy;
        if g2 >= best.1 {
            return false;
        }
        let w = (best.1 - g2).sqrt() + self.slack;
        let nx = self.dims[0];
        let fx0 = (q[0] - w - self.origin[0]) * self.inv;
        let fx1 = (q[0] + w - self.origin[0]) * self.inv;
        if fx1 < 0.0 || fx0 >= nx as f32 {
            return true;
        }
        let x0 = if fx0 > 0.0 { fx0 as usize } else { 0 };
        let x1 = (fx1 as usize).min(nx - 1);
        let base = (z * self.dims[1] + y) * nx;
        let (s, e) = (self.start[base + x0], self.start[base + x1 + 1]);
        self.scan(s as usize..e as usize, q, best);
        true
    }

    /// The span `r` of points (cell order) searched for one nearer than
    /// `best`: the least distance four lanes at a time, then, only when it
    /// beats `best`, the first point at that distance.
    #[inline]
    fn scan(&self, r: std::ops::Range<usize>, q: &[f32; 3], best: &mut (u32, f32)) {
        let (xs, ys, zs) = (
            &self.xyz[0][r.clone()],
            &self.xyz[1][r.clone()],
            &self.xyz[2][r.clone()],
        );
        let mut lanes = [f32::INFINITY; 4];
        let quads = xs
            .chunks_exact(4)
            .zip(ys.chunks_exact(4))
            .zip(zs.chunks_exact(4));
        for ((x, y), z) in quads {
            for l in 0..4 {
                let d = d2([x[l], y[l], z[l]], q);
                lanes[l] = if d < lanes[l] { d } else { lanes[l] };
            }
        }
        let mut least = lanes
            .iter()
            .fold(f32::INFINITY, |m, &d| if d < m { d } else { m });
        for k in xs.len() / 4 * 4..xs.len() {
            let d = d2([xs[k], ys[k], zs[k]], q);
            least = if d < least { d } else { least };
        }
        if least < best.1 {
            let k = (0..xs.len())
                .find(|&k| d2([xs[k], ys[k], zs[k]], q) == least)
                .unwrap_or(0);
            *best = (self.ids[r.start + k], least);
        }
    }
}

/// `dx*dx + dy*dy + dz*dz` in `f32`, the order the ICP's gate uses.
#[inline]
fn d2(p: [f32; 3], q: &[f32; 3]) -> f32 {
    (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2)
}
