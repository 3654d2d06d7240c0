//! A closest-point grid: a dense voxel grid over a cloud's bounding box
//! (grown by a band), each voxel holding the index of the cloud point
//! nearest to the voxel's centre, or none when no point lies within the
//! band. A query is one array lookup, so a registration against a fixed
//! target (the object model, prepared once per object) spends nanoseconds
//! per correspondence instead of a k-d tree descent.
//!
//! Owns: building the grid (seeding each point's voxel, then one forward and
//! one backward raster pass of vector propagation over the 13 causal
//! neighbours each, as in Danielsson's / 8SSEDT distance transforms) and the
//! lookup. Does not own: exact nearest neighbours (see
//! [`super::cloud::Tree`]): the answer is the nearest point to the query's
//! voxel centre as found by propagation, which can differ from the exact
//! nearest neighbour of the query by up to about one voxel diagonal; for
//! point-to-plane residuals on a surface sampled no finer than the voxel,
//! the difference is a neighbouring sample on the same local plane.

const NONE: u32 = u32::MAX;

/// See the module doc.
#[derive(Debug, Clone)]
pub struct ClosestPointGrid {
    origin: [f32; 3],
    voxel: f32,
    inv_voxel: f32,
    dims: [usize; 3],
    band: f64,
    cells: Vec<u32>,
}

impl ClosestPointGrid {
    /// Builds the grid over `points` with voxels of side `voxel` metres
    /// (enlarged if the grid would exceed `max_cells` voxels) and a band of
    /// `band` metres around the points. Empty input gives an empty grid.
    pub fn build(points: &[[f32; 3]], voxel: f64, band: f64, max_cells: usize) -> Self {
        let (lo, hi) = super::cloud::bounds(points);
        if points.is_empty() {
            return ClosestPointGrid {
                origin: [0.0; 3],
                voxel: voxel as f32,
                inv_voxel: 1.0 / voxel as f32,
                dims: [0; 3],
                band,
                cells: Vec::new(),
            };
        }
        let pad = band + voxel;
        let ext: [f64; 3] = [0, 1, 2].map(|k| (hi[k] - lo[k]) as f64 + 2.0 * pad);
        let vol = ext[0] * ext[1] * ext[2];
        let h = voxel.max((vol / max_cells.max(1) as f64).cbrt() * 1.0001);
        // Dimensions rounded up to whole 4x4x4 bricks (see `index`).
        let dims = ext.map(|e| ((e / h).ceil() as usize + 1).div_ceil(4) * 4);
        let origin = [0, 1, 2].map(|k| (lo[k] as f64 - pad) as f32);
        let mut g = ClosestPointGrid {
            origin,
            voxel: h as f32,
            inv_voxel: (1.0 / h) as f32,
            dims,
            band,
            cells: vec![NONE; dims[0] * dims[1] * dims[2]],
        };
        let centre = |x: usize, y: usize, z: usize| -> [f32; 3] {
            [
                origin[0] + (x as f32 + 0.5) * h as f32,
                origin[1] + (y as f32 + 0.5) * h as f32,
                origin[2] + (z as f32 + 0.5) * h as f32,
            ]
        };
        let d2 = |a: &[f32; 3], b: &[f32; 3]| {
            (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)
        };
        // Seeds.
        for (i, p) in points.iter().enumerate() {
            let Some((x, y, z)) = g.coords_of(p) else {
                continue;
            };
            let c = g.index(x, y, z);
            let cur = g.cells[c];
            if cur == NONE || d2(p, &centre(x, y, z)) < d2(&points[cur as usize], &centre(x, y, z))
            {
                g.cells[c] = i as u32;
            }
        }
        let band2 = ((band + h * 0.8660254) as f32).powi(2);
        let mask = g.brick_mask(points, h);
        for backward in [false, true] {
            g.sweep(points, &mask, band2, backward);
        }
        g
    }

    /// Bricks that can hold a voxel within the band of some point: the
    /// occupied bricks dilated by the band (plus one brick). The others,
    /// and the outermost layer of voxels (farther than the band from every
    /// point, by the padding), stay empty and are skipped.
    /// `h`: the voxel's size, unrounded.
    fn brick_mask(&self, points: &[[f32; 3]], h: f64) -> Vec<bool> {
        let g = self;
        let [nx, ny, nz] = g.dims;
        let band = g.band;
        let (bx, by, bz) = (nx / 4, ny / 4, nz / 4);
        let mut mask = vec![false; bx * by * bz];
        for p in points {
            if let Some((x, y, z)) = g.coords_of(p) {
                mask[((z >> 2) * by + (y >> 2)) * bx + (x >> 2)] = true;
            }
        }
        let r = ((band + h) / (4.0 * h)).ceil() as usize + 1;
        for axis in 0..3 {
            let src = mask.clone();
            let n_axis = [bx, by, bz][axis];
            for zb in 0..bz {
                for yb in 0..by {
                    for xb in 0..bx {
                        let i = [xb, yb, zb][axis];
                        let lo = i.saturating_sub(r);
                        let hi = (i + r).min(n_axis - 1);
                        let any = (lo..=hi).any(|j| {
                            let mut c = [xb, yb, zb];
                            c[axis] = j;
                            src[(c[2] * by + c[1]) * bx + c[0]]
                        });
                        mask[(zb * by + yb) * bx + xb] = any;
                    }
                }
            }
        }
        mask
    }

    /// One chamfer pass over the voxels in the bricks of `mask`, forward
    /// or `backward` in raster order: each voxel takes the nearest point
    /// (within `band2`, squared) of its 13 preceding neighbours.
    fn sweep(&mut self, points: &[[f32; 3]], mask: &[bool], band2: f32, backward: bool) {
        // The 13 neighbours that precede a voxel in raster order (z, y, x).
        let mut causal = Vec::with_capacity(13);
        for dz in -1i64..=0 {
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    if dz < 0 || (dz == 0 && dy < 0) || (dz == 0 && dy == 0 && dx < 0) {
                        causal.push((dx, dy, dz));
                    }
                }
            }
        }
        let g = self;
        let [nx, ny, nz] = g.dims;
        let (bx, by) = (nx / 4, ny / 4);
        let (origin, h) = (g.origin, g.voxel);
        let centre = |x: usize, y: usize, z: usize| -> [f32; 3] {
            [
                origin[0] + (x as f32 + 0.5) * h,
                origin[1] + (y as f32 + 0.5) * h,
                origin[2] + (z as f32 + 0.5) * h,
            ]
        };
        let d2 = |a: &[f32; 3], b: &[f32; 3]| {
            (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)
        };
        let sign = if backward { -1 } else { 1 };
        for zi in 1..nz - 1 {
            let z = if backward { nz - 1 - zi } else { zi };
            for yi in 1..ny - 1 {
                let y = if backward { ny - 1 - yi } else { yi };
                let row = ((z >> 2) * by + (y >> 2)) * bx;
                for xi in 1..nx - 1 {
                    let x = if backward { nx - 1 - xi } else { xi };
                    if !mask[row + (x >> 2)] {
                        continue;
                    }
                    let c = g.index(x, y, z);
                    let here = centre(x, y, z);
                    let mut best = g.cells[c];
                    let mut best_d = if best == NONE {
                        f32::INFINITY
                    } else {
                        d2(&points[best as usize], &here)
                    };
                    let mut changed = false;
                    for &(dx, dy, dz) in &causal {
                        // In range: x, y, z are not on the outer layer.
                        let xx = (x as i64 + sign * dx) as usize;
                        let yy = (y as i64 + sign * dy) as usize;
                        let zz = (z as i64 + sign * dz) as usize;
                        let j = g.cells[g.index(xx, yy, zz)];
                        if j == NONE || j == best {
                            continue;
                        }
                        let d = d2(&points[j as usize], &here);
                        if d < best_d && d <= band2 {
                            best = j;
                            best_d = d;
                            changed = true;
                        }
                    }
                    if changed {
                        g.cells[c] = best;
                    }
                }
            }
        }
    }

    /// Storage index of voxel `(x, y, z)`: voxels are stored in 4x4x4
    /// bricks (64 consecutive entries, 256 bytes), bricks in raster order,
    /// so that nearby queries touch nearby memory.
    #[inline]
    fn index(&self, x: usize, y: usize, z: usize) -> usize {
        let (bx, by) = (self.dims[0] / 4, self.dims[1] / 4);
        let brick = ((z >> 2) * by + (y >> 2)) * bx + (x >> 2);
        (brick << 6) | ((z & 3) << 4) | ((y & 3) << 2) | (x & 3)
    }

    #[inline]
    fn coords_of(&self, q: &[f32; 3]) -> Option<(usize, usize, usize)> {
        let mut idx = [0usize; 3];
        for k in 0..3 {
            let f = (q[k] - self.origin[k]) * self.inv_voxel;
            if f.is_nan() || f < 0.0 || f >= self.dims[k] as i64 as f32 {
                return None;
            }
            // Through i32 (0 <= f < dims): f32 -> u64 takes several
            // instructions on x86-64.
            idx[k] = f as i32 as usize;
        }
        Some((idx[0], idx[1], idx[2]))
    }

    #[inline]
    fn cell_of(&self, q: &[f32; 3]) -> Option<usize> {
        self.coords_of(q).map(|(x, y, z)| self.index(x, y, z))
    }

    /// The index of the (approximately) nearest point to `q`, `None` outside
    /// the band.
    #[inline]
    pub fn lookup(&self, q: &[f32; 3]) -> Option<u32> {
        let c = self.cell_of(q)?;
        let j = self.cells[c];
        (j != NONE).then_some(j)
    }

    /// Voxel side actually used, metres.
    pub fn voxel(&self) -> f64 {
        self.voxel as f64
    }

    /// Band around the points within which lookups answer, metres.
    pub fn band(&self) -> f64 {
        self.band
    }

    /// Number of voxels.
    pub fn cells(&self) -> usize {
        self.cells.len()
    }
}
