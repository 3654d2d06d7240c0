//! Registration of noisy visible-side scenes of the real YCB meshes
//! against their ground-truth poses, and the convergence basin.

#[allow(unused_imports)]
use super::*;

/// The peer harness's procedural colour (periods 60/50/40 mm).
pub(super) fn ycb_colour(p: &Point3<f64>) -> [f32; 3] {
    let per = [0.060, 0.050, 0.040];
    [0, 1, 2].map(|k| (0.5 + 0.5 * (2.0 * PI * p[k] / per[k] + k as f64).sin()) as f32)
}

pub(super) struct Scene {
    /// The crop in the camera frame (noise, outliers), normals by PCA.
    pub(super) cloud: PointCloud,
    pub(super) camera_from_object: Isometry3<f64>,
    pub(super) centroid_in_object: Vector3<f64>,
}

pub(super) fn camera() -> CameraInfo {
    CameraInfo::pinhole(640, 480, 615.0, 615.0, 320.0, 240.0)
}

/// What a camera 0.45 m away sees of `mesh` at a pose drawn from `seed`:
/// the visible side (samples independent of the model's), Gaussian noise
/// `sigma` per axis, and outliers (a share `outliers` of the total) uniform
/// in the visible part's box grown by 20 mm, with random colours.
pub(super) fn make_scene(
    mesh: &aerograsp::mesh::Mesh,
    n_inliers: usize,
    sigma: f64,
    outliers: f64,
    seed: u64,
    normals: bool,
) -> Scene {
    let mut rng = SplitMix64(seed);
    let axis = nalgebra::Unit::new_normalize(rng.unit_vector());
    let (lo, hi) = mesh.aabb();
    let centre = (lo.coords + hi.coords) / 2.0;
    // Object centre 0.45 m in front of the camera, random orientation.
    let rot = UnitQuaternion::from_axis_angle(&axis, rng.uniform() * 2.0 * PI);
    let camera_from_object = Isometry3::from_parts(
        Translation3::from(Vector3::new(0.0, 0.0, 0.45) - rot * centre),
        rot,
    );
    make_scene_at(
        mesh,
        &camera_from_object,
        n_inliers,
        sigma,
        outliers,
        seed ^ 0xABCD,
        &mut rng,
        normals,
    )
}

/// [`make_scene`] at a given pose (a test helper: one argument per knob).
#[allow(clippy::too_many_arguments)]
pub(super) fn make_scene_at(
    mesh: &aerograsp::mesh::Mesh,
    camera_from_object: &Isometry3<f64>,
    n_inliers: usize,
    sigma: f64,
    outliers: f64,
    dense_seed: u64,
    rng: &mut SplitMix64,
    normals: bool,
) -> Scene {
    let camera_from_object = *camera_from_object;
    let dense = sample_surface(mesh, 4 * n_inliers + 20000, dense_seed, ycb_colour).unwrap();
    let mut vis = visible_part(&dense, &camera(), &camera_from_object, 2.0 * dense.spacing);
    // Keep n_inliers of them at random (partial Fisher-Yates).
    let n = vis.len();
    let mut idx: Vec<usize> = (0..n).collect();
    let keep = n_inliers.min(n);
    for i in 0..keep {
        let j = i + (rng.next_u64() % (n - i) as u64) as usize;
        idx.swap(i, j);
    }
    idx.truncate(keep);
    let mut mask = vec![false; n];
    for &i in &idx {
        mask[i] = true;
    }
    vis.retain_mask(&mask);
    let centroid_in_object = vis
        .points
        .iter()
        .map(|p| Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64))
        .sum::<Vector3<f64>>()
        / vis.len() as f64;
    let mut cloud = PointCloud::default();
    let mut colors = Vec::new();
    let (mut blo, mut bhi) = (Vector3::repeat(f64::MAX), Vector3::repeat(f64::MIN));
    for (p, c) in vis.points.iter().zip(vis.colors.as_ref().unwrap()) {
        let pc = camera_from_object * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        let noisy = pc.coords + Vector3::new(rng.normal(), rng.normal(), rng.normal()) * sigma;
        blo = blo.inf(&pc.coords);
        bhi = bhi.sup(&pc.coords);
        cloud.points.push(f32v(noisy));
        colors.push(c.map(|v| (v + 0.01 * rng.normal() as f32).clamp(0.0, 1.0)));
    }
    let n_out = (outliers / (1.0 - outliers) * cloud.len() as f64).round() as usize;
    for _ in 0..n_out {
        let p = Vector3::from_fn(|k, _| blo[k] - 0.02 + rng.uniform() * (bhi[k] - blo[k] + 0.04));
        cloud.points.push(f32v(p));
        colors.push([
            rng.uniform() as f32,
            rng.uniform() as f32,
            rng.uniform() as f32,
        ]);
    }
    cloud.colors = Some(colors);
    if normals {
        estimate_normals(&mut cloud, 10, &Point3::origin()).unwrap();
    }
    Scene {
        cloud,
        camera_from_object,
        centroid_in_object,
    }
}

/// A perturbation of up to `max_t` metres and `max_deg` degrees (magnitudes
/// uniform, directions uniform), rotating about `centre` (object frame).
pub(super) fn perturbation(
    rng: &mut SplitMix64,
    max_t: f64,
    max_deg: f64,
    centre: &Vector3<f64>,
) -> (Isometry3<f64>, f64, f64) {
    let t = rng.unit_vector() * rng.uniform() * max_t;
    let deg = rng.uniform() * max_deg;
    let axis = nalgebra::Unit::new_normalize(rng.unit_vector());
    let r = UnitQuaternion::from_axis_angle(&axis, deg.to_radians());
    let about = Isometry3::from_parts(Translation3::from(centre - r * centre + t), r);
    (about, t.norm(), deg)
}

/// One trial: (offset mm, offset deg, error mm, error deg).
pub(super) type Trial = (f64, f64, f64, f64);

/// Registration of noisy visible-side scenes with outliers onto the model of
/// a real YCB mesh from perturbed initial poses: (successes, trials, worst
/// successful errors, failures as (offset mm, offset deg)).
pub(super) fn ycb_trials(
    name: &str,
    trials: usize,
    n_inliers: usize,
    max_offset: (f64, f64),
    params: &IcpParams,
    use_grid: bool,
) -> (usize, usize, Vec<Trial>) {
    let (mesh, _) = mesh::load(&ycb_mesh(name), Units::Metres).unwrap();
    let model = sample_surface(&mesh, 20000, 1, ycb_colour).unwrap();
    let mut ok = 0;
    let mut rows = Vec::new();
    for k in 0..trials {
        let scene = make_scene(&mesh, n_inliers, 0.002, 0.2, 100 + k as u64, false);
        let truth = scene.camera_from_object.inverse(); // object_from_camera
        let mut rng = SplitMix64(7000 + k as u64);
        let (delta, off_t, off_deg) = perturbation(
            &mut rng,
            max_offset.0,
            max_offset.1,
            &scene.centroid_in_object,
        );
        let init = delta * truth;
        // The target is the part of the model visible at the initial pose
        // (the filter's prediction in tracking), as the paper does.
        let visible = visible_part(&model, &camera(), &init.inverse(), 2.0 * model.spacing);
        let target = if use_grid {
            IcpTarget::with_grid(visible, 0.0015, params.max_distance).unwrap()
        } else {
            IcpTarget::new(visible).unwrap()
        };
        let (dt, dr) = match register(&scene.cloud, &target, &init, params) {
            // Error of the object's pose in the camera frame.
            Ok(r) => pose_error(&r.target_from_source.inverse(), &scene.camera_from_object),
            Err(_) => (f64::INFINITY, f64::INFINITY),
        };
        let good = dt < 1e-3 && dr.to_degrees() < 0.5;
        ok += good as usize;
        rows.push((off_t * 1e3, off_deg, dt * 1e3, dr.to_degrees()));
    }
    (ok, trials, rows)
}

pub(super) fn ycb_params() -> IcpParams {
    IcpParams {
        max_distance: 0.04,
        min_distance: 0.005,
        distance_shrink: 0.7,
        ..IcpParams::default()
    }
}

/// Four YCB objects whose visible side constrains all six degrees of
/// freedom, 8 trials each: 8,000 visible-side points with 2 mm noise plus
/// 2,000 outliers (20 %), initial offsets up to 30 mm and 10 degrees. The
/// threshold was measured (see BENCHMARKS.md, "Perception"): 27 of 32
/// trials within 1 mm and 0.5 degree of the truth, the other five near
/// misses (worst 1.11 mm, 1.26 degrees: noise, not a wrong basin). We
/// require 24 of 32 (75 %) within 1 mm / 0.5 degree and every trial within
/// 2 mm / 1.5 degrees (no trial may leave the basin).
#[test]
fn ycb_registration_converges_within_1mm_and_half_a_degree() {
    let mut ok = 0;
    let mut n = 0;
    let mut worst = Vec::new();
    for name in [
        "ycb_035_power_drill.stl",
        "ycb_019_pitcher_base.stl",
        "ycb_048_hammer.stl",
        "ycb_052_extra_large_clamp.stl",
    ] {
        let (k, m, rows) = ycb_trials(name, 8, 8000, (0.03, 10.0), &ycb_params(), false);
        ok += k;
        n += m;
        worst.push((
            name,
            k,
            rows.iter()
                .map(|r| (r.2, r.3))
                .fold((0.0f64, 0.0f64), |a, b| (a.0.max(b.0), a.1.max(b.1))),
        ));
    }
    println!("{ok}/{n} within 1 mm / 0.5 deg; per object (ok, worst mm, worst deg): {worst:?}");
    assert!(ok >= 24, "{ok}/{n} trials converged: {worst:?}");
    for (name, _, (mm, deg)) in &worst {
        assert!(
            *mm < 2.0 && *deg < 1.5,
            "{name} left the basin: {mm} mm {deg} deg"
        );
    }
}

/// The convergence basin (not run by default; its output is in
/// BENCHMARKS.md): success share by the largest initial offset, per object.
/// `cargo test --test tests ycb_basin_report -- --ignored --nocapture`
#[test]
#[ignore]
fn ycb_basin_report() {
    for name in [
        "ycb_035_power_drill.stl",
        "ycb_019_pitcher_base.stl",
        "ycb_048_hammer.stl",
        "ycb_052_extra_large_clamp.stl",
        "ycb_025_mug.stl",
        "ycb_050_medium_clamp.ply",
    ] {
        for off in [(0.01, 3.0), (0.03, 10.0), (0.05, 20.0), (0.08, 30.0)] {
            for (label, p) in [
                ("distance", ycb_params()),
                (
                    "distance+colour0.3",
                    IcpParams {
                        color_l1: Some(0.3),
                        ..ycb_params()
                    },
                ),
                (
                    "distance gate 6cm",
                    IcpParams {
                        max_distance: 0.06,
                        ..ycb_params()
                    },
                ),
            ] {
                let (ok, n, rows) = ycb_trials(name, 10, 8000, off, &p, false);
                let near = rows.iter().filter(|r| r.2 < 2.0 && r.3 < 1.5).count();
                println!(
                    "BASIN {name} offset<= {:.0} mm {:.0} deg {label}: {ok}/{n} < 1 mm & 0.5 deg, {near}/{n} < 2 mm & 1.5 deg",
                    off.0 * 1e3,
                    off.1
                );
            }
        }
    }
}
