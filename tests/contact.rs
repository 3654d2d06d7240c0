//! `contact`: closed forms (box, sphere, torus, U prism), eq. 4 on the U
//! prism and the real clamp, an independent brute-force ray caster, and the
//! hit counts of Embree and Open3D on the very same rays.

use aerograsp::contact::{self, BoxKind, ContactSet, GridParams};
use aerograsp::mesh::{self, Mesh, Units};
use nalgebra::Vector3;

use crate::util::{
    brute_force_hits, root, subdivided_cube, torus, u_prism, uv_sphere, ycb_mesh, YCB,
};

fn cast(m: &Mesh, resolution: f64, box_kind: BoxKind) -> ContactSet {
    contact::generate(
        m,
        &GridParams {
            resolution,
            box_kind,
            ..GridParams::default()
        },
        &|_, _| {},
    )
    .unwrap()
}

/// Hit count of every ray must be even and entries/exits must alternate.
fn assert_alternating(set: &ContactSet, what: &str) {
    for ray in set.rays() {
        let hits = set.ray_hits(&ray);
        assert_eq!(
            hits.len() % 2,
            0,
            "{what}: ray {} has {} hits",
            ray.id,
            hits.len()
        );
        for (i, (_, entering)) in hits.iter().enumerate() {
            assert_eq!(*entering, i % 2 == 0, "{what}: ray {} hit {i}", ray.id);
        }
    }
}

#[test]
fn cube_with_rays_through_every_shared_edge_and_vertex() {
    // Cube [-1.25, 1.25]^3, faces split in 10 x 10 quads of 0.25: vertices at
    // multiples of 0.25. Grid spacing 0.5 -> 5 lines at 0, +-0.5, +-1.0: every
    // ray passes exactly through mesh vertices (and so through shared edges).
    let m = subdivided_cube(1.25, 10);
    let set = cast(&m, 0.5, BoxKind::Aabb);
    assert_eq!(set.ray_count(), 3 * 2 * 25);
    assert_alternating(&set, "cube");
    for ray in set.rays() {
        let hits = set.ray_hits(&ray);
        assert_eq!(hits.len(), 2, "ray {} must hit exactly twice", ray.id);
        for (c, entering) in &hits {
            // hit on the face plane, exact
            assert_eq!(c.point[ray.axis].abs(), 1.25);
            let n = Vector3::new(c.normal[0] as f64, c.normal[1] as f64, c.normal[2] as f64);
            assert!((n.dot(&ray.direction) < 0.0) == *entering);
        }
    }
    let s = set.stats();
    assert_eq!(
        (s.rays_hit, s.hits, s.odd_rays, s.max_folds),
        (150, 300, 0, 1)
    );
    assert_eq!(s.pairs, 75, "one pair per line");
}

#[test]
fn cube_face_diagonals_are_hit_once() {
    // Grid points with u == v lie exactly on the quads' diagonals.
    let m = subdivided_cube(1.0, 4);
    let set = cast(&m, 0.25, BoxKind::Aabb);
    for ray in set.rays() {
        assert_eq!(set.ray_hits(&ray).len(), 2, "ray {}", ray.id);
    }
}

#[test]
fn sphere_hits_match_the_closed_form() {
    let r = 0.1;
    let (n, mm) = (96, 48);
    let m = uv_sphere(r, n, mm);
    let set = cast(&m, 0.004, BoxKind::Aabb);
    assert_alternating(&set, "sphere");
    // The polyhedron lies between the inscribed sphere of its facets and r.
    let r_in =
        r * (std::f64::consts::PI / n as f64).cos() * (std::f64::consts::PI / mm as f64).cos();
    let mut checked = 0;
    for ray in set.rays() {
        let hits = set.ray_hits(&ray);
        // distance of the line from the centre
        let o = ray.origin.coords;
        let rho = (o - ray.direction * o.dot(&ray.direction)).norm();
        if rho < r_in * 0.999 {
            assert_eq!(hits.len(), 2, "rho {rho}");
            checked += 1;
        } else if rho > r {
            assert!(hits.is_empty(), "rho {rho}");
        }
        for (c, _) in &hits {
            let d = Vector3::from(c.point).norm();
            assert!(d <= r + 1e-12 && d >= r_in - 1e-12, "|p| = {d}");
            // closed form: t = +-sqrt(r^2 - rho^2) along the line, within the chord error
            let along = Vector3::from(c.point).dot(&ray.direction).abs();
            let exact = (r * r - rho * rho).max(0.0).sqrt();
            assert!((along - exact).abs() < 2e-3, "along {along} vs {exact}");
        }
    }
    assert!(checked > 2000, "{checked}");
}

#[test]
fn torus_hit_counts_match_the_closed_form() {
    let (big_r, r) = (0.2, 0.05);
    let m = torus(big_r, r, 128, 48);
    let set = cast(&m, 0.005, BoxKind::Aabb);
    assert_alternating(&set, "torus");
    let tol = 0.003; // well above the tessellation error (~r * 0.002 + R * 0.0003)
    let mut decided = 0;
    for ray in set.rays() {
        let hits = set.ray_hits(&ray).len();
        let o = ray.origin;
        let expected = match ray.axis {
            // along z: hits iff R - r < rho < R + r
            2 => {
                let rho = (o.x * o.x + o.y * o.y).sqrt();
                if (rho - big_r).abs() < r - tol {
                    Some(2)
                } else if (rho - big_r).abs() > r + tol {
                    Some(0)
                } else {
                    None
                }
            }
            // along x (y, z fixed) or y (x, z fixed): see the module docs
            _ => {
                let (c, z) = if ray.axis == 0 {
                    (o.y, o.z)
                } else {
                    (o.x, o.z)
                };
                if z.abs() > r - tol {
                    if z.abs() > r + tol {
                        Some(0)
                    } else {
                        None
                    }
                } else {
                    let w = (r * r - z * z).sqrt();
                    let c = c.abs();
                    if c < big_r - w - tol {
                        Some(4)
                    } else if c > big_r - w + tol && c < big_r + w - tol {
                        Some(2)
                    } else if c > big_r + w + tol {
                        Some(0)
                    } else {
                        None
                    }
                }
            }
        };
        if let Some(e) = expected {
            assert_eq!(hits, e, "ray {} axis {}", ray.id, ray.axis);
            decided += 1;
        }
    }
    assert!(decided > set.ray_count() * 8 / 10, "{decided}");
    assert_eq!(set.stats().max_folds, 2);
}

#[test]
fn eq4_pairs_on_a_u_prism() {
    // Arms of width 1 cm at x in [0,1] and [2,3] cm, joined at y in [0,1] cm.
    let unit = 0.01;
    let m = u_prism(unit);
    let set = cast(&m, 0.001, BoxKind::Aabb);
    assert_alternating(&set, "U");
    let mut two_fold = 0;
    for ray in set.rays().filter(|r| r.axis == 0 && r.forward) {
        let y = ray.origin.y;
        let hits = set.line_hits(0, ray.line);
        let pairs = set.line_pairs(0, ray.line);
        let width = |(a, b): (usize, usize)| (set.hits[b].point[0] - set.hits[a].point[0]).abs();
        if y > unit * 1.01 {
            // through both arms: 2 folds, F(F+1)/2 = 3 pairs of widths 1, 3, 1 cm
            assert_eq!(hits.len(), 4);
            assert_eq!(pairs.len(), 3);
            let mut w: Vec<f64> = pairs.iter().map(|&p| width(p)).collect();
            w.sort_by(f64::total_cmp);
            for (got, want) in w.iter().zip([unit, unit, 3.0 * unit]) {
                assert!((got - want).abs() < 1e-12, "{got} vs {want}");
            }
            two_fold += 1;
        } else if y < unit * 0.99 {
            assert_eq!(hits.len(), 2);
            assert_eq!(pairs.len(), 1);
            assert!((width(pairs[0]) - 3.0 * unit).abs() < 1e-12);
        }
    }
    assert!(two_fold > 100, "{two_fold}");
    assert_eq!(set.stats().max_folds, 2);
}

#[test]
fn eq4_holds_on_every_ray_of_the_extra_large_clamp() {
    let (m, r) = mesh::load(&ycb_mesh("ycb_052_extra_large_clamp.stl"), Units::Metres).unwrap();
    assert!(r.watertight);
    let set = cast(&m, 0.002, BoxKind::Aabb);
    assert_alternating(&set, "clamp");
    let mut by_folds = std::collections::BTreeMap::new();
    for (k, lines) in set.lines.iter().enumerate() {
        for line in 0..lines.len() {
            let hits = set.line_hits(k, line);
            let f = hits.len() / 2;
            // count eq. 4 independently: pairs (entry a, exit b), a <= b in fold order
            let expected = f * (f + 1) / 2;
            let pairs = set.line_pairs(k, line);
            assert_eq!(pairs.len(), expected, "axis {k} line {line}");
            // every pair is an entry followed by an exit, widths positive
            for (a, b) in pairs {
                assert!(set.hits[a].enters_forward && !set.hits[b].enters_forward && a < b);
            }
            *by_folds.entry(f).or_insert(0usize) += 1;
        }
    }
    // The clamp is the paper's U-shape case: many rays cross it three times or more.
    assert!(
        by_folds.range(3..).map(|(_, n)| n).sum::<usize>() > 100,
        "{by_folds:?}"
    );
}

/// The rasteriser against Moller-Trumbore over all triangles, on real meshes
/// (a strided subset of rays): same counts, same points.
#[test]
fn rasteriser_agrees_with_brute_force_on_real_meshes() {
    for name in ["ycb_019_pitcher_base.stl", "ycb_050_medium_clamp.ply"] {
        let (m, _) = mesh::load(&ycb_mesh(name), Units::Metres).unwrap();
        for box_kind in [BoxKind::Aabb, BoxKind::Pca] {
            let set = cast(&m, 0.004, box_kind);
            let (mut rays, mut mismatched) = (0, 0);
            for ray in set.rays().step_by(7) {
                let ours = set.ray_hits(&ray);
                let theirs = brute_force_hits(&m, ray.origin, ray.direction);
                rays += 1;
                if ours.len() != theirs.len() {
                    mismatched += 1;
                    continue;
                }
                for ((c, _), (t, face)) in ours.iter().zip(&theirs) {
                    let p = ray.origin + ray.direction * *t;
                    let d = (Vector3::from(c.point) - p.coords).norm();
                    assert!(d < 1e-9 || c.face as usize != *face, "{name}: {d}");
                    assert!(d < 1e-6, "{name}: ray {} point off by {d}", ray.id);
                }
            }
            // Moller-Trumbore in floating point may miss or double a hit on
            // an edge; allow 0.1 % of rays.
            assert!(
                mismatched * 1000 <= rays,
                "{name} {box_kind:?}: {mismatched} of {rays}"
            );
        }
    }
}

#[test]
fn watertight_real_meshes_have_even_counts_at_1mm() {
    for name in [
        "ycb_019_pitcher_base.stl",
        "ycb_048_hammer.stl",
        "ycb_052_extra_large_clamp.stl",
        "ycb_050_medium_clamp.ply",
    ] {
        let (m, r) = mesh::load(&ycb_mesh(name), Units::Metres).unwrap();
        for box_kind in [BoxKind::Aabb, BoxKind::Pca] {
            let s = cast(&m, 0.001, box_kind).stats();
            if r.watertight {
                assert_eq!(s.odd_rays, 0, "{name} {box_kind:?}");
            }
            assert!(s.hits > 0);
        }
    }
}

/// Embree (trimesh + embreex) and Open3D cast the rays we export; their
/// counts are in tests/ref/peer_raycast_counts.json (script beside it).
#[test]
fn hit_counts_match_embree_and_open3d_on_the_same_rays() {
    let text = std::fs::read_to_string(root().join("tests/ref/peer_raycast_counts.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let res = v["resolution"].as_f64().unwrap();
    let mut compared = 0;
    for name in YCB {
        let stem = name.rsplit_once('.').unwrap().0;
        let peer = &v["meshes"][stem];
        let (m, r) = mesh::load(&ycb_mesh(name), Units::Metres).unwrap();
        let s = cast(&m, res, BoxKind::Aabb).stats();
        for engine in ["embree", "open3d"] {
            let p = &peer[engine];
            assert_eq!(p["rays"].as_u64().unwrap(), s.rays, "{stem} {engine}");
            let theirs = p["total_hits"].as_u64().unwrap() as f64;
            let rel = (s.hits as f64 - theirs).abs() / theirs;
            if r.watertight {
                assert!(
                    rel <= 1e-3,
                    "{stem} {engine}: ours {} theirs {theirs}",
                    s.hits
                );
            } else {
                assert!(
                    rel <= 1e-2,
                    "{stem} {engine}: ours {} theirs {theirs}",
                    s.hits
                );
            }
            compared += 1;
        }
    }
    assert_eq!(compared, 12);
}
