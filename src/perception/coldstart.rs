//! Cold start: the object's pose from one RGB-D crop (a detector's box)
//! with no initial guess, as the tracker needs on its first frame and after
//! Lost. Multi-hypothesis ICP: the crop's nearest surface is registered
//! onto the whole model from [`ColdStartParams::axes`] x
//! [`ColdStartParams::spins`] rotations spread over SO(3) (viewing
//! directions on a Fibonacci sphere, each with evenly spaced turns about
//! the line of sight), each placed so that the model's box centre sits
//! behind the crop's centroid; the back-face gate keeps the far side of the
//! model out of every match. Every hypothesis runs a third of
//! [`ColdStartParams::iterations`] of coarse-to-fine ICP on a subsample of
//! the crop; the best `8 x finalists` by fitness (then inlier RMSE) run the
//! full count from there and are scored by `fitness x model support` (RMSE
//! breaks ties); the best [`ColdStartParams::finalists`] of those run again on a
//! denser subsample, and the best of those by the same score is the answer (model support: the fraction
//! of the model's visible points at the pose that land on the depth image
//! at their depth, which sees what the crop cannot, such as a slender part
//! slid along itself). The caller's own guesses (the last estimate's rotation) join
//! the hypotheses.
//!
//! Owns the crop's nearest surface in a box ([`nearest_surface`]), the
//! hypotheses and their scoring. Not the box (the detector's, through the
//! tracker), the gated ICP and filter that follow (`super::tracker`),
//! nor the detector.

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use super::cloud::{depth_to_cloud, CameraInfo, Crop, DepthImage, PixelBox, PointCloud};
use super::icp::{register, IcpParams, IcpTarget};
use super::model::{visible_part, ModelCloud};

/// Settings of [`cold_start`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColdStartParams {
    /// Viewing directions (object frame) on a Fibonacci sphere.
    pub axes: usize,
    /// Turns about the line of sight per direction.
    pub spins: usize,
    /// Crop points used per hypothesis (an even subsample).
    pub points: usize,
    /// ICP iterations per hypothesis.
    pub iterations: usize,
    /// Hypotheses registered again on the whole crop.
    pub finalists: usize,
    /// First distance gate, fraction of the model's box diagonal.
    pub gate_fraction: f64,
    /// Final distance gate at 1 m, metres (grows with z^2, as stereo noise).
    pub final_gate_m: f64,
    /// Least fitness (crop share within the final gate) of a cold start
    /// the track may start from.
    pub min_fitness: f64,
    /// Least model support (see [`ColdStart::model_support`]) of a cold
    /// start the track may start from.
    pub min_support: f64,
}

impl Default for ColdStartParams {
    /// 24 directions x 8 turns (192 hypotheses, 22 degrees apart at most
    /// about the line of sight), 200 points, 12 iterations, 6 finalists,
    /// a first gate of a quarter of the diagonal, 6 mm at 1 m at the end;
    /// a track starts only from a fit of fitness at least 0.3 and model
    /// support at least 0.15. Measured on the 48 poses of `tests/coldstart.rs` and the
    /// frames of a `fly` approach (the extra-large clamp at 0.3-1.6 m): the
    /// fits below were 16-30 mm off (small or border-cut views) but for
    /// one fork pose (8 mm, at fitness 0.294); every fit above both was
    /// within a tenth of the object's diameter.
    fn default() -> Self {
        ColdStartParams {
            axes: 24,
            spins: 8,
            points: 200,
            iterations: 12,
            finalists: 6,
            gate_fraction: 0.25,
            final_gate_m: 0.006,
            min_fitness: 0.3,
            min_support: 0.15,
        }
    }
}

/// Crop points of the finalists' registration (an even subsample); the
/// tracker's gated ICP that follows uses the whole crop.
const FINE_POINTS: usize = 800;

/// What [`cold_start`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColdStart {
    /// `camera_from_object`.
    pub camera_from_object: Isometry3<f64>,
    /// Fraction of the crop within the final gate.
    pub fitness: f64,
    /// RMSE of those points, metres.
    pub inlier_rmse: f64,
    /// Fraction of the model's visible points that land on the depth image
    /// at their depth (within the final gate).
    pub model_support: f64,
    /// Hypotheses tried.
    pub hypotheses: usize,
}

/// The rotations tried: `axes` viewing directions (object frame) on a
/// Fibonacci sphere, each brought onto the camera's +z (the object seen
/// from that side), then turned about z by `spins` even steps.
pub fn hypothesis_rotations(axes: usize, spins: usize) -> Vec<UnitQuaternion<f64>> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let mut out = Vec::with_capacity(axes * spins);
    for i in 0..axes {
        let y = 1.0 - 2.0 * (i as f64 + 0.5) / axes as f64;
        let r = (1.0 - y * y).max(0.0).sqrt();
        let phi = golden * i as f64;
        let dir = Vector3::new(r * phi.cos(), y, r * phi.sin());
        // The camera looks along +z at the object: the side of the object
        // facing the camera is -dir, so take dir onto +z.
        let align = UnitQuaternion::rotation_between(&dir, &Vector3::z()).unwrap_or_else(|| {
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        });
        for j in 0..spins {
            let a = std::f64::consts::TAU * j as f64 / spins as f64;
            let spin = UnitQuaternion::from_axis_angle(&Unit::new_unchecked(Vector3::z()), a);
            out.push(spin * align);
        }
    }
    out
}

/// Every `k`-th point of `c` so that about `n` remain (all when fewer).
fn subsample(c: &PointCloud, n: usize) -> PointCloud {
    let step = (c.len() / n.max(1)).max(1);
    let pick = |v: &Vec<[f32; 3]>| v.iter().step_by(step).copied().collect::<Vec<_>>();
    PointCloud {
        points: pick(&c.points),
        normals: c.normals.as_ref().map(pick),
        colors: c.colors.as_ref().map(pick),
    }
}

/// What the frame shows of the object, for [`cold_start`].
#[derive(Debug, Clone, Copy)]
pub struct View<'a> {
    /// The object's nearest surface in the detector's box, camera frame.
    pub crop: &'a PointCloud,
    /// The whole depth image.
    pub depth: DepthImage<'a>,
    /// The camera.
    pub camera: &'a CameraInfo,
}

/// The object's nearest surface in box `b`: the box's points (camera
/// frame, no colour) within `size` (the model's box diagonal) of their
/// median depth. `None` when none.
pub fn nearest_surface(
    depth: DepthImage,
    camera: &CameraInfo,
    b: &PixelBox,
    size: f64,
) -> Option<PointCloud> {
    let crop = Crop {
        pixel_box: Some(*b),
        margin: 0.0,
        depth_min: 0.05,
        depth_max: 10.0,
    };
    let c = depth_to_cloud(depth, None, camera, &crop).ok()?;
    if c.points.is_empty() {
        return None;
    }
    let mut z: Vec<f32> = c.points.iter().map(|p| p[2]).collect();
    let mid = z.len() / 2;
    let (_, zm, _) = z.select_nth_unstable_by(mid, f32::total_cmp);
    let zm = *zm;
    let size = size as f32;
    let points: Vec<[f32; 3]> = c
        .points
        .into_iter()
        .filter(|p| (p[2] - zm).abs() < size)
        .collect();
    (!points.is_empty()).then_some(PointCloud {
        points,
        normals: None,
        colors: None,
    })
}

/// The fraction of the model's points visible at `camera_from_object` that
/// land on a depth reading within `tol` of their own depth: what the crop
/// cannot say (a slender part slid along itself leaves every crop point on
/// the model, but its far end then sees no depth).
fn model_support(
    model: &ModelCloud,
    view: &View,
    camera_from_object: &Isometry3<f64>,
    tol: f64,
) -> f64 {
    let vis = visible_part(model, view.camera, camera_from_object, 2.0 * model.spacing);
    let (w, h) = (view.camera.width as i64, view.camera.height as i64);
    let mut hit = 0usize;
    for p in &vis.points {
        let q = camera_from_object
            * nalgebra::Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
        let Some((u, v)) = view.camera.project(&q.coords) else {
            continue;
        };
        let (c, r) = (u.round() as i64, v.round() as i64);
        if c < 0 || r < 0 || c >= w || r >= h {
            continue;
        }
        let i = (r * w + c) as usize;
        if view.depth.metres(i).is_some_and(|z| (z - q.z).abs() <= tol) {
            hit += 1;
        }
    }
    hit as f64 / vis.points.len().max(1) as f64
}

/// The pose of `model` (`target`: its search structure, object frame, with
/// outward normals; `corners`: its bounding box) that best explains the
/// `view` (no colour needed), trying [`hypothesis_rotations`] and `extra`
/// rotations. `None` when the crop is empty or no hypothesis registers.
pub fn cold_start(
    view: &View,
    model: &ModelCloud,
    target: &IcpTarget,
    corners: &[Vector3<f64>; 8],
    extra: &[UnitQuaternion<f64>],
    params: &ColdStartParams,
) -> Option<ColdStart> {
    let crop = view.crop;
    if crop.is_empty() {
        return None;
    }
    let centre = (corners[0] + corners[7]) / 2.0;
    let (centroid, final_gate, coarse) = coarse_params(crop, corners, target, params);
    let small = subsample(crop, params.points);
    let mut rotations = hypothesis_rotations(params.axes, params.spins);
    rotations.extend_from_slice(extra);
    let seed_of = |r: &UnitQuaternion<f64>| {
        // The seen surface is the near side: the box centre lies behind
        // the crop's centroid by about a quarter of the box's depth.
        let (z0, z1) = corners.iter().fold((f64::MAX, f64::MIN), |(a, b), c| {
            let z = (r * c).z;
            (a.min(z), b.max(z))
        });
        let t = centroid + Vector3::new(0.0, 0.0, 0.25 * (z1 - z0)) - r * centre;
        Isometry3::from_parts(Translation3::from(t), *r)
    };
    // object_from_camera = target_from_source. Stage 1: a few iterations
    // of every hypothesis; stage 2: the best `4 * finalists` go on.
    let rank = |v: &mut Vec<(f64, f64, Isometry3<f64>)>| {
        v.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.total_cmp(&b.1)));
    };
    let first = IcpParams {
        max_iterations: params.iterations.div_ceil(3).max(1),
        ..coarse
    };
    let mut scored: Vec<(f64, f64, Isometry3<f64>)> = rotations
        .iter()
        .filter_map(|r| {
            let seed = seed_of(r);
            let res = register(&small, target, &seed.inverse(), &first).ok()?;
            Some((res.fitness, res.inlier_rmse, res.target_from_source))
        })
        .collect();
    let hypotheses = rotations.len();
    rank(&mut scored);
    let second = IcpParams {
        max_distance: first.max_distance * first.distance_shrink.powi(first.max_iterations as i32),
        max_iterations: params.iterations,
        ..coarse
    };
    // Stage 2 scored as the answer is: crop on the model, model on the
    // depth image, tightly.
    let score = |fitness: f64, rmse: f64, camera_from_object: &Isometry3<f64>| {
        let support = model_support(model, view, camera_from_object, final_gate);
        // RMSE breaks ties only (a hundredth of a fraction at the gate).
        (fitness * support - 0.01 * rmse / final_gate, support)
    };
    // (score, fitness, inlier RMSE, object_from_camera), best first.
    let mut stage2: Vec<(f64, f64, f64, Isometry3<f64>)> = scored
        .iter()
        .take(8 * params.finalists.max(1))
        .map(|&(f, e, pose)| {
            let (f, e, pose) = match register(&small, target, &pose, &second) {
                Ok(res) => (res.fitness, res.inlier_rmse, res.target_from_source),
                Err(_) => (f, e, pose),
            };
            (score(f, e, &pose.inverse()).0, f, e, pose)
        })
        .collect();
    stage2.sort_by(|a, b| b.0.total_cmp(&a.0));
    let fine = IcpParams {
        max_distance: 3.0 * final_gate,
        max_iterations: 30,
        coarse_stride: 1,
        ..coarse
    };
    let crop = &subsample(crop, FINE_POINTS);
    // The finalists on a denser subsample, scored by how much of the crop
    // lies on the model, how much of the model lies on the depth image,
    // and how tightly.
    let finals: Vec<(f64, ColdStart)> = stage2
        .iter()
        .take(params.finalists.max(1))
        .map(|&(_, fitness, inlier_rmse, object_from_camera)| {
            let found = refine_finalist(
                crop,
                target,
                &fine,
                (fitness, inlier_rmse, object_from_camera),
                hypotheses,
            );
            let (score, support) =
                score(found.fitness, found.inlier_rmse, &found.camera_from_object);
            (
                score,
                ColdStart {
                    model_support: support,
                    ..found
                },
            )
        })
        .collect();
    finals
        .into_iter()
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, c)| c)
}

/// The crop's centroid, the final distance gate (grown with the square of
/// the depth, within the target grid's band) and the coarse registration's
/// parameters of a cold start.
fn coarse_params(
    crop: &PointCloud,
    corners: &[Vector3<f64>; 8],
    target: &IcpTarget,
    params: &ColdStartParams,
) -> (Vector3<f64>, f64, IcpParams) {
    let n = crop.len() as f64;
    let centroid = crop
        .points
        .iter()
        .map(|p| Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
        .sum::<Vector3<f64>>()
        / n;
    let diagonal = (corners[7] - corners[0]).norm();
    let z2 = (centroid.z * centroid.z).max(1.0);
    let final_gate = params.final_gate_m * z2;
    // A target with a closest-point grid answers within its band only.
    let band = target.grid().map_or(f64::INFINITY, |g| g.band());
    let final_gate = final_gate.min(band / 3.0);
    let coarse = IcpParams {
        max_distance: (params.gate_fraction * diagonal)
            .max(2.0 * final_gate)
            .min(band),
        min_distance: final_gate,
        distance_shrink: 0.7,
        normal_cos: None,
        color_l1: None,
        cull_back_faces: true,
        max_iterations: params.iterations,
        coarse_stride: 1,
        ..IcpParams::default()
    };
    (centroid, final_gate, coarse)
}

/// A finalist `(fitness, inlier RMSE, object_from_camera)` registered on
/// the denser `crop` with `fine`; the subsample's answer where nothing lies
/// within the fine gate. Its model support is left to the caller.
fn refine_finalist(
    crop: &PointCloud,
    target: &IcpTarget,
    fine: &IcpParams,
    finalist: (f64, f64, Isometry3<f64>),
    hypotheses: usize,
) -> ColdStart {
    let (fitness, inlier_rmse, object_from_camera) = finalist;
    match register(crop, target, &object_from_camera, fine) {
        Ok(res) => ColdStart {
            camera_from_object: res.target_from_source.inverse(),
            fitness: res.fitness,
            inlier_rmse: res.inlier_rmse,
            model_support: 0.0,
            hypotheses,
        },
        // Nothing within the fine gate: the subsample's answer.
        Err(_) => ColdStart {
            camera_from_object: object_from_camera.inverse(),
            fitness,
            inlier_rmse,
            model_support: 0.0,
            hypotheses,
        },
    }
}
