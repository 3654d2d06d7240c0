//! `quality`: the 6-D hull on closed forms (cross-polytope, hypercube),
//! Ferrari-Canny Q1 against Qhull (shared/peers/quality.py through scipy) on
//! 1,000 antipodal box grasps and on 300 dual grasps (64 wrenches) of three
//! real meshes, with their gravity margins, the hard-contact rank
//! deficiency, the grasp matrix against the wrenches, and mass properties.

use aerograsp::mesh::Mesh;
use aerograsp::quality::hull::Depth;
use aerograsp::quality::{self, ContactModel, ContactPoint, Hull};
use nalgebra::{Point3, Vector3};

use crate::util::{root, subdivided_cube};

#[test]
fn hull_of_the_cross_polytope_and_the_hypercube() {
    let mut cross = Vec::new();
    for k in 0..6 {
        for s in [-1.0, 1.0] {
            let mut w = [0.0; 6];
            w[k] = s;
            cross.push(w);
        }
    }
    let h = Hull::new(&cross).unwrap();
    assert_eq!(h.facets.len(), 64, "2^6 facets");
    assert!((h.origin_depth().unwrap() - 1.0 / 6f64.sqrt()).abs() < 1e-12);
    let mut cube = Vec::new();
    for bits in 0..64u32 {
        let mut w = [0.0; 6];
        for (k, x) in w.iter_mut().enumerate() {
            *x = if bits >> k & 1 == 1 { 1.0 } else { -1.0 };
        }
        cube.push(w);
    }
    let h = Hull::new(&cube).unwrap();
    assert!((h.origin_depth().unwrap() - 1.0).abs() < 1e-12);
    // every facet hyperplane is one of the 12 cube faces
    for f in &h.facets {
        let big = f
            .normal
            .iter()
            .filter(|x| (x.abs() - 1.0).abs() < 1e-9)
            .count();
        assert_eq!(big, 1, "{f:?}");
        assert!((f.offset - 1.0).abs() < 1e-9);
    }
    // shifted: the origin outside -> no depth
    let shifted: Vec<[f64; 6]> = cube
        .iter()
        .map(|w| {
            let mut v = *w;
            v[0] += 3.0;
            v
        })
        .collect();
    assert!(Hull::new(&shifted).unwrap().origin_depth().is_none());
    // ray exit along a diagonal of the hypercube: the face x0 = 1 is hit at t = sqrt(6)
    let d = 1.0 / 6f64.sqrt();
    let h = Hull::new(&cube).unwrap();
    assert!((h.ray_exit(&[d; 6]) - 6f64.sqrt()).abs() < 1e-9);
}

#[test]
fn random_points_hull_contains_all_points_and_touches_its_facets() {
    // independent property check: every input point is inside every facet,
    // and every facet has at least 6 points on it.
    let mut rnd = uniform(12345u64);
    let pts: Vec<[f64; 6]> = (0..80)
        .map(|_| [rnd(), rnd(), rnd(), rnd(), rnd(), rnd()])
        .collect();
    assert_facets_hold(&Hull::new(&pts).unwrap(), &pts);
}

#[test]
fn a_hull_of_more_points_than_the_ridge_mask_holds_is_still_valid() {
    // Beyond 128 points the builder keys ridges by sorted vertex indices
    // instead of a bit mask: the same independent checks, and the lazy
    // depth and ray exit against the whole hull's facets.
    let mut rnd = uniform(4242u64);
    for n in [127usize, 128, 129, 300] {
        let pts: Vec<[f64; 6]> = (0..n)
            .map(|_| [rnd(), rnd(), rnd(), rnd(), rnd(), rnd()])
            .collect();
        let h = Hull::new(&pts).unwrap();
        assert_facets_hold(&h, &pts);
        let whole = h
            .facets
            .iter()
            .map(|f| f.offset)
            .fold(f64::INFINITY, f64::min);
        let lazy = quality::hull::origin_depth(&pts).unwrap();
        assert!(
            (whole - lazy).abs() < 1e-12,
            "{n} points: {whole} vs {lazy}"
        );
        let d = [1.0 / 6f64.sqrt(); 6];
        assert!((h.ray_exit(&d) - quality::hull::ray_exit(&pts, &d)).abs() < 1e-12);
    }
}

/// Every point is inside every facet, and every facet has at least six
/// points on it (an independent property check of a hull).
fn assert_facets_hold(h: &Hull, pts: &[[f64; 6]]) {
    for f in &h.facets {
        let mut on = 0;
        for p in pts {
            let d: f64 = (0..6).map(|k| f.normal[k] * p[k]).sum::<f64>() - f.offset;
            assert!(d <= 1e-9, "point outside a facet by {d}");
            if d.abs() < 1e-9 {
                on += 1;
            }
        }
        assert!(on >= 6, "facet supported by {on} points");
    }
}

/// Uniform numbers in [-1, 1) from a seeded LCG.
fn uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed;
    move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

#[test]
fn duplicated_and_coplanar_points_still_give_a_valid_hull_and_depth() {
    // A coarse lattice (many points on every facet hyperplane) and a cloud
    // with each point twice: the facets must still hold every point and
    // be touched by six, and the lazy depth must be the whole hull's.
    let mut rnd = uniform(777u64);
    for case in 0..40 {
        let mut pts: Vec<[f64; 6]> = (0..30 + case)
            .map(|_| [rnd(), rnd(), rnd(), rnd(), rnd(), rnd()])
            .collect();
        if case % 2 == 0 {
            for p in &mut pts {
                *p = p.map(|x| (x * 2.0).round() / 2.0);
            }
        } else {
            pts.extend(pts.clone());
        }
        let Ok(h) = Hull::new(&pts) else {
            continue;
        };
        assert_facets_hold(&h, &pts);
        match (h.origin_depth(), quality::hull::origin_depth(&pts)) {
            (Some(a), Some(b)) => assert!((a - b).abs() < 1e-12, "case {case}: {a} vs {b}"),
            (a, b) => assert_eq!(a.is_some(), b.is_some(), "case {case}"),
        }
    }
}

fn read_csv(path: &str) -> Vec<Vec<f64>> {
    std::fs::read_to_string(root().join(path))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.trim().parse().unwrap()).collect())
        .collect()
}

#[test]
fn dual_grasp_q1_and_gravity_margin_match_qhull_on_three_meshes() {
    // tests/ref/make_dual_quality_ref.py: `rank --json` grasps of the clamps
    // and the spatula, Q1 and the ray exit by Qhull on the peer's wrenches.
    let text = std::fs::read_to_string(root().join("tests/ref/quality_dual_grasps.csv")).unwrap();
    let mut n = 0;
    for line in text.lines().skip(1) {
        let v: Vec<f64> = line
            .split(',')
            .skip(1)
            .map(|x| x.parse().unwrap())
            .collect();
        let mut model = ContactModel::soft(Vector3::new(v[0], v[1], v[2]), v[3]);
        (model.mu, model.torsion, model.edges) = (v[4], v[5], v[6] as usize);
        let g = Vector3::new(v[7], v[8], v[9]);
        let c: Vec<ContactPoint> = v[10..34]
            .chunks(6)
            .map(|x| ContactPoint {
                point: Vector3::new(x[0], x[1], x[2]),
                normal_in: Vector3::new(x[3], x[4], x[5]),
            })
            .collect();
        let (eps, margin) = (v[34], v[35]);
        let q = quality::evaluate(&c, &model, &g);
        assert!(eps > 0.0 && q.force_closure, "{line}");
        assert!(
            (q.epsilon - eps).abs() < 1e-9,
            "Q1 {} vs Qhull {eps}",
            q.epsilon
        );
        assert!(
            (q.gravity_margin - margin).abs() < 1e-9,
            "margin {} vs Qhull {margin}",
            q.gravity_margin
        );
        // Bounded below by a floor, the query is exact above it and an
        // upper bound below it.
        let w = quality::primitive_wrenches(&c, &model);
        for floor in [0.5 * eps, eps - 1e-6, eps + 1e-6, 2.0 * eps] {
            match quality::hull::origin_depth_above(&w, floor, &[]) {
                Depth::Exact { depth, normal } => {
                    assert!((depth - eps).abs() < 1e-9);
                    // The facet's normal: the support along it is Q1.
                    let h = w
                        .iter()
                        .map(|p| (0..6).map(|k| p[k] * normal[k]).sum::<f64>());
                    assert!((h.fold(f64::MIN, f64::max) - eps).abs() < 1e-9);
                }
                Depth::AtMost(u) => assert!(u <= floor && u >= eps - 1e-12 && eps <= floor + 1e-9),
                Depth::Outside => panic!("force closure lost at floor {floor}"),
            }
        }
        n += 1;
    }
    assert_eq!(n, 300);
}

#[test]
fn epsilon_matches_qhull_on_1000_box_grasps() {
    let grasps = read_csv("tests/ref/quality_box_grasps.csv");
    let eps_ref = read_csv("tests/ref/quality_box_eps_soft.csv");
    assert_eq!(grasps.len(), 1000);
    // box.obj of the peers: 0.1 x 0.06 x 0.04 m centred at the origin
    let rho = (0.05f64.powi(2) + 0.03f64.powi(2) + 0.02f64.powi(2)).sqrt();
    let model = ContactModel::soft(Vector3::zeros(), rho);
    let mut fc = 0;
    for (g, e) in grasps.iter().zip(&eps_ref) {
        let c = [
            ContactPoint {
                point: Vector3::new(g[0], g[1], g[2]),
                normal_in: Vector3::new(g[3], g[4], g[5]).normalize(),
            },
            ContactPoint {
                point: Vector3::new(g[6], g[7], g[8]),
                normal_in: Vector3::new(g[9], g[10], g[11]).normalize(),
            },
        ];
        let ours = quality::epsilon(&quality::primitive_wrenches(&c, &model));
        assert!(
            (ours - e[0]).abs() < 1e-6,
            "grasp {g:?}: ours {ours} qhull {}",
            e[0]
        );
        if ours > 0.0 {
            fc += 1;
        }
    }
    assert_eq!(fc, 947, "Qhull finds 94.7 % force closure");
}

#[test]
fn two_hard_point_contacts_are_never_force_closure() {
    let model = ContactModel {
        torsion: 0.0,
        ..ContactModel::soft(Vector3::zeros(), 0.06)
    };
    let c = [
        ContactPoint {
            point: Vector3::new(0.05, 0.0, 0.0),
            normal_in: -Vector3::x(),
        },
        ContactPoint {
            point: Vector3::new(-0.05, 0.0, 0.0),
            normal_in: Vector3::x(),
        },
    ];
    let q = quality::evaluate(&c, &model, &-Vector3::z());
    assert!(!q.force_closure && q.epsilon == 0.0);
    // the same grasp with soft fingers is force closure
    let soft = ContactModel::soft(Vector3::zeros(), 0.06);
    let q = quality::evaluate(&c, &soft, &-Vector3::z());
    assert!(q.force_closure && q.epsilon > 0.0 && q.gravity_margin > 0.0);
    // Closed form of the gravity margin: holding against gravity (-z) needs
    // a +z force. Half the weight on each contact's cone edge n + mu z (both
    // torsion signs equally) sums to the pure force mu z with zero moment,
    // and no convex combination of unit-normal-force edges gives more: the
    // pure-force ray leaves the hull at mu.
    assert!(
        (q.gravity_margin - 0.5).abs() < 1e-9,
        "{}",
        q.gravity_margin
    );
}

#[test]
fn grasp_matrix_maps_unit_forces_to_the_primitive_wrenches() {
    let model = ContactModel::soft(Vector3::new(0.01, -0.02, 0.03), 0.07);
    let c = [
        ContactPoint {
            point: Vector3::new(0.05, 0.01, 0.0),
            normal_in: -Vector3::x(),
        },
        ContactPoint {
            point: Vector3::new(-0.04, 0.0, 0.02),
            normal_in: Vector3::new(1.0, 0.0, 1.0).normalize(),
        },
    ];
    let g = quality::grasp_matrix(&c, &model);
    let w = quality::primitive_wrenches(&c, &model);
    // first contact, first edge, + torsion: f = n + mu t1, torsion +0.005 along n
    let n = c[0].normal_in;
    let (t1, _) = quality::tangent_basis(&n);
    let f = n + t1 * 0.5;
    let x = nalgebra::DVector::from_vec(vec![f.x, f.y, f.z, 0.005, 0.0, 0.0, 0.0, 0.0]);
    let gw = &g * x;
    for k in 0..6 {
        assert!(
            (gw[k] - w[0][k]).abs() < 1e-12,
            "{k}: {} vs {}",
            gw[k],
            w[0][k]
        );
    }
}

#[test]
fn mass_properties_of_closed_forms() {
    let cube = subdivided_cube(0.5, 3);
    let (v, c) = cube.mass_properties().unwrap();
    assert!((v - 1.0).abs() < 1e-12 && c.coords.norm() < 1e-12);
    // the same cube moved: the centre follows
    let pos: Vec<[f64; 3]> = cube
        .vertices
        .iter()
        .map(|p| [p.x + 1.0, p.y - 2.0, p.z + 0.5])
        .collect();
    let (moved, _) = Mesh::from_triangles(pos, cube.faces.clone()).unwrap();
    let (v2, c2) = moved.mass_properties().unwrap();
    assert!((v2 - 1.0).abs() < 1e-12);
    assert!((c2 - Point3::new(1.0, -2.0, 0.5)).norm() < 1e-12);
    let s = crate::util::uv_sphere(0.1, 128, 64);
    let (vs, cs) = s.mass_properties().unwrap();
    let exact = 4.0 / 3.0 * std::f64::consts::PI * 0.001;
    assert!((vs - exact).abs() / exact < 2e-3 && cs.coords.norm() < 1e-12);
}
