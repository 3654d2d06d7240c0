//! The exact bounded nearest-neighbour index (`perception::nn_cells`)
//! against a brute-force scan of every point and against the k-d tree, on
//! samples of real YCB scans (a tall pitcher, a flat spatula) with queries
//! near the surface, inside and outside the bounding box and far away, at
//! the ICP's gates and unbounded; then degenerate clouds.

use aerograsp::perception::nn_cells::{CellIndex, NONE};

#[allow(unused_imports)]
use super::*;

/// The least squared distance from `q` strictly under `bound2` (and the
/// lowest index at it), by scanning every point, with the same f32
/// expression.
fn brute(points: &[[f32; 3]], q: &[f32; 3], bound2: f32) -> Option<(u32, f32)> {
    let mut best: Option<(u32, f32)> = None;
    for (j, p) in points.iter().enumerate() {
        let d = (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2);
        if d < bound2 && best.is_none_or(|(_, b)| d < b) {
            best = Some((j as u32, d));
        }
    }
    best
}

/// Queries around a cloud: surface points with 2 mm of noise, points
/// spread over the box grown by 5 cm, and points a metre away.
fn queries(points: &[[f32; 3]], rng: &mut SplitMix64) -> Vec<[f32; 3]> {
    let (mut lo, mut hi) = ([f32::MAX; 3], [f32::MIN; 3]);
    for p in points {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let mut q = Vec::new();
    for p in points.iter().step_by(37) {
        q.push([0, 1, 2].map(|k| p[k] + 0.002 * rng.normal() as f32));
    }
    for _ in 0..600 {
        q.push([0, 1, 2].map(|k| lo[k] - 0.05 + rng.uniform() as f32 * (hi[k] - lo[k] + 0.1)));
    }
    for _ in 0..50 {
        q.push([0, 1, 2].map(|k| (rng.uniform() as f32 - 0.5) * 2.0 + lo[k]));
    }
    q
}

fn check_against_brute(name: &str, points: &[[f32; 3]], index: &CellIndex, qs: &[[f32; 3]]) {
    for bound in [0.001f32, 0.005, 0.015, 0.05, f32::INFINITY] {
        let bound2 = bound * bound;
        let mut found = 0;
        for (n, q) in qs.iter().enumerate() {
            let (j, d) = index.nearest(q, bound2, NONE);
            match brute(points, q, bound2) {
                None => assert_eq!(j, NONE, "{name}: query {n} at bound {bound}: {j} found"),
                Some((_, want)) => {
                    found += 1;
                    // The least distance; ties may go to any point at it.
                    assert_ne!(j, NONE, "{name}: query {n} at bound {bound}: none found");
                    assert_eq!(d, want, "{name}: query {n} at bound {bound}");
                    assert_eq!(index.distance2(j, q), want, "{name}: query {n}");
                    // Any seed gives the same distance: the last iteration's
                    // match, the last point, a point in the middle.
                    for seed in [j, (points.len() - 1) as u32, (points.len() / 2) as u32] {
                        let (js, ds) = index.nearest(q, bound2, seed);
                        assert_eq!(ds, want, "{name}: seed {seed}");
                        assert_eq!(index.distance2(js, q), want, "{name}: seed {seed}");
                    }
                }
            }
        }
        // The bounds reach from a few queries to all of them.
        if bound.is_infinite() {
            assert_eq!(found, qs.len(), "{name}");
        }
    }
}

#[test]
fn the_cell_index_finds_the_same_nearest_points_as_a_scan_of_every_point_on_ycb_scans() {
    for (name, n) in [
        ("ycb_019_pitcher_base.stl", 20_000),
        ("ycb_033_spatula.stl", 5_000),
        ("ycb_030_fork.stl", 300),
    ] {
        let (mesh, _) = mesh::load(&ycb_mesh(name), Units::Metres).unwrap();
        let model = sample_surface(&mesh, n, 7, |_| [0.5; 3]).unwrap();
        let points = &model.cloud.points;
        let index = CellIndex::build(points);
        assert_eq!(index.len(), n);
        let mut rng = SplitMix64(11);
        let qs = queries(points, &mut rng);
        check_against_brute(name, points, &index, &qs);
        // The k-d tree's nearest point is at the same distance.
        let tree = model.cloud.tree();
        for q in &qs {
            let nn = tree.nearest_one::<kiddo::SquaredEuclidean>(q);
            let (_, d) = index.nearest(q, f32::INFINITY, NONE);
            assert!(
                (d - nn.distance).abs() <= 1e-6 * d.max(1e-9),
                "{name}: {d} vs kiddo {}",
                nn.distance
            );
        }
    }
}

#[test]
fn the_cell_index_answers_on_degenerate_clouds() {
    let mut rng = SplitMix64(5);
    // Empty: nothing, at any bound.
    let empty = CellIndex::build(&[]);
    assert!(empty.is_empty());
    assert_eq!(
        empty.nearest(&[0.0; 3], f32::INFINITY, NONE),
        (NONE, f32::INFINITY)
    );
    // One point; many copies of one point (every query a tie); a line (two
    // axes flat); a plane; a cluster with one point 100 m away (the cell
    // cap); a lattice (ties between neighbours).
    let mut line = Vec::new();
    let mut plane = Vec::new();
    for i in 0..500 {
        line.push([i as f32 * 1e-3, 0.2, -0.1]);
        plane.push([rng.uniform() as f32 * 0.1, 0.3, rng.uniform() as f32 * 0.1]);
    }
    let mut far = plane.clone();
    far.push([100.0, -40.0, 7.0]);
    let mut lattice = Vec::new();
    for i in 0..10 {
        for j in 0..10 {
            for k in 0..10 {
                lattice.push([i as f32 * 0.004, j as f32 * 0.004, k as f32 * 0.004]);
            }
        }
    }
    let clouds: Vec<(&str, Vec<[f32; 3]>)> = vec![
        ("one point", vec![[0.1, -0.2, 0.3]]),
        ("copies", vec![[0.1, -0.2, 0.3]; 64]),
        ("line", line),
        ("plane", plane),
        ("far point", far),
        ("lattice", lattice.clone()),
    ];
    for (name, points) in &clouds {
        let index = CellIndex::build(points);
        let qs = queries(points, &mut rng);
        check_against_brute(name, points, &index, &qs);
    }
    // Lattice sites and midpoints between them: equidistant points.
    let index = CellIndex::build(&lattice);
    let mids: Vec<[f32; 3]> = lattice
        .iter()
        .flat_map(|p| {
            [
                *p,
                [p[0] + 0.002, p[1], p[2]],
                [p[0] + 0.002, p[1] + 0.002, p[2] + 0.002],
            ]
        })
        .collect();
    check_against_brute("lattice midpoints", &lattice, &index, &mids);
}
