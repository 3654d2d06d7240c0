//! `perception::coldstart` through the tracker: from one simulated D435
//! frame and the box of the pixels that see the object (what a perfect
//! detector gives; no pose), the first step finds the object's pose. Scored
//! by ADD-S against the scene's true pose, which the tracker never sees:
//! at least 11 of 12 random poses per object within a tenth of the
//! object's diameter (the BOP / LINEMOD criterion).

use aerograsp::mesh::{self, Units};
use aerograsp::perception::cloud::{CameraInfo, PixelBox};
use aerograsp::perception::tracker::{Tracker, TrackerParams};
use aerograsp::report;
use aerograsp::rng::{stream, SplitMix64 as Rng};
use aerograsp::sim::motion::ObjectTrajectory;
use aerograsp::sim::Scene;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};

use crate::util::ycb_mesh;

/// The box of the pixels with depth (only the object has depth in the
/// simulator's frames).
fn depth_box(depth: &[u16], w: usize) -> Option<PixelBox> {
    let mut b: Option<[usize; 4]> = None;
    for (i, &d) in depth.iter().enumerate() {
        if d != 0 {
            let (c, r) = (i % w, i / w);
            let e = b.get_or_insert([c, r, c, r]);
            *e = [e[0].min(c), e[1].min(r), e[2].max(c), e[3].max(r)];
        }
    }
    b.map(|[c0, r0, c1, r1]| PixelBox {
        u_min: c0 as f64,
        v_min: r0 as f64,
        u_max: c1 as f64,
        v_max: r1 as f64,
    })
}

fn random_rotation(rng: &mut Rng) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        rng.normal(),
        rng.normal(),
        rng.normal(),
        rng.normal(),
    ))
}

/// ADD-S (metres) of the first step's estimate for `trials` random poses
/// of `name` at 0.5-1.5 m, the cold start's seconds, and the mesh's
/// diameter (its largest vertex distance from the box centre, doubled).
fn cold_starts(name: &str, trials: u64) -> (Vec<(f64, f64)>, f64) {
    let (m, rep) = mesh::load(&ycb_mesh(name), Units::Metres).unwrap();
    let (lo, hi) = m.aabb();
    let centre = (lo.coords + hi.coords) / 2.0;
    let model: Vec<Point3<f64>> = m.vertices.iter().step_by(4).copied().collect();
    let diameter = 2.0 * m.max_distance_from(&Point3::from(centre));
    let mut out = Vec::new();
    for k in 0..trials {
        let mut rng = stream(17, 99, k);
        let mut scene = Scene::new(m.clone(), ObjectTrajectory::Static(Isometry3::identity()));
        scene.closed_mesh = rep.watertight;
        scene.seed = k;
        let intr = scene.intrinsics;
        // The object's centre on a ray of the central half of the image.
        let z = 0.5 + rng.uniform();
        let u = intr.width as f64 * (0.25 + 0.5 * rng.uniform());
        let v = intr.height as f64 * (0.25 + 0.5 * rng.uniform());
        let p = intr.back_project(u, v, z);
        let camera_from_object =
            Isometry3::from_parts(Translation3::from(p), random_rotation(&mut rng))
                * Translation3::from(-centre);
        let world_from_camera = scene.world_from_camera(0.0);
        let f = scene.frame_at(
            &world_from_camera,
            &(world_from_camera * camera_from_object),
            0.0,
            k,
        );
        let cam = CameraInfo::pinhole(intr.width, intr.height, intr.fx, intr.fy, intr.cx, intr.cy);
        let mut tracker = Tracker::from_mesh(&m, cam, TrackerParams::default()).unwrap();
        let hint = depth_box(&f.depth_mm, intr.width as usize);
        let o = tracker.step(&f.rgbd(None), hint).unwrap();
        let secs = o.cold_start.map_or(f64::NAN, |c| c.1);
        let err = o
            .estimate
            .or(o.cold_start.map(|c| c.0.camera_from_object))
            .and_then(|e| report::add_s(&model, &f.camera_from_object, &e))
            .unwrap_or(f64::INFINITY);
        out.push((err, secs));
    }
    (out, diameter)
}

#[test]
fn a_cold_start_from_the_box_alone_finds_the_pose() {
    let mut fails = Vec::new();
    for name in [
        "ycb_052_extra_large_clamp.stl",
        "ycb_030_fork.stl",
        "ycb_043_phillips_screwdriver.stl",
        "ycb_035_power_drill.stl",
    ] {
        // BOP's and LINEMOD's test: ADD-S within a tenth of the diameter.
        let (r, diameter) = cold_starts(name, 12);
        let within_5mm = r.iter().filter(|(e, _)| *e < 0.005).count();
        let good = r.iter().filter(|(e, _)| *e < 0.1 * diameter).count();
        let mut t: Vec<f64> = r.iter().map(|x| x.1).collect();
        t.sort_by(f64::total_cmp);
        eprintln!(
            "cold start {name}: {good}/{} within {:.1} mm (a tenth of the diameter), {within_5mm} within 5 mm ADD-S, errors {:?} mm, median {:.1} ms",
            r.len(),
            100.0 * diameter,
            r.iter().map(|x| (x.0 * 1e4).round() / 10.0).collect::<Vec<_>>(),
            t[t.len() / 2] * 1e3
        );
        fails.extend((good + 1 < r.len()).then(|| format!("{name}: {good}/{}", r.len())));
    }
    assert!(fails.is_empty(), "{fails:?}");
}

/// `pose-replay` with its defaults on a `sim-record` bag of the textured
/// large clamp under a 5 cm / 1 Hz sway: the committed detector's box and
/// the cold start begin the track, the truth only scores it.
#[test]
fn pose_replay_starts_from_the_committed_detector_with_no_truth_in_the_loop() {
    use crate::util::{aerograsp, json, root, stderr};
    let tmp = tempfile::tempdir().unwrap();
    let bag = tmp.path().join("clamp.mcap");
    let mesh = crate::util::record_swaying_clamp(&bag, "3");
    let model = root().join("models/ycb_051_large_clamp.onnx");
    let o = aerograsp(&[
        "pose-replay",
        bag.to_str().unwrap(),
        "--mesh",
        mesh.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json(&o);
    eprintln!(
        "pose-replay from the detector: lock delay {} s, RMSE {} m / {} deg, cold starts {}, detector missed {} of {} frames, cold start {}",
        j["lock_delay_s"], j["rmse_position"], j["rmse_rotation_deg"], j["cold_starts"],
        j["detector"]["frames_detector_missed"], j["frames"], j["cold_start_ms"]
    );
    assert_eq!(j["init_from_mocap"], false);
    assert_eq!(j["seed"], "detector_cold_start");
    assert_eq!(j["detector"]["class"], 0, "ycb_051_large_clamp: {j}");
    assert!(j["cold_starts"].as_u64().unwrap() >= 1, "{j}");
    let delay = j["lock_delay_s"].as_f64().unwrap();
    assert!(
        delay <= 1.0,
        "locked {delay} s after the object was first in view: {j}"
    );
    let rp = j["rmse_position"].as_f64().unwrap();
    assert!(rp <= 0.005, "position RMSE {rp} m: {j}");
    let rr = j["rmse_rotation_deg"].as_f64().unwrap();
    assert!(rr <= 2.0, "rotation RMSE {rr} deg: {j}");
}

/// The campaign behind BENCHMARKS.md: 100 seeded cold starts per object of
/// issue 17 (the seven tools and the scenarios' clamp), one table.
/// `cargo test --release -- --ignored cold_start_campaign --nocapture`.
#[test]
#[ignore = "a campaign for BENCHMARKS.md (about 2 minutes), not a check"]
fn cold_start_campaign_100_per_object() {
    println!("| object | within 10 % of diameter | within 5 mm | median ms | max ms |");
    println!("|---|---|---|---|---|");
    for name in [
        "ycb_050_medium_clamp.ply",
        "ycb_051_large_clamp.stl",
        "ycb_052_extra_large_clamp.stl",
        "ycb_030_fork.stl",
        "ycb_032_knife.stl",
        "ycb_033_spatula.stl",
        "ycb_043_phillips_screwdriver.stl",
        "ycb_044_flat_screwdriver.stl",
    ] {
        let (r, diameter) = cold_starts(name, 100);
        let good = r.iter().filter(|(e, _)| *e < 0.1 * diameter).count();
        let within_5mm = r.iter().filter(|(e, _)| *e < 0.005).count();
        let mut t: Vec<f64> = r.iter().map(|x| x.1).filter(|x| x.is_finite()).collect();
        t.sort_by(f64::total_cmp);
        println!(
            "| {name} | {good}/100 | {within_5mm}/100 | {:.0} | {:.0} |",
            t.get(t.len() / 2).copied().unwrap_or(f64::NAN) * 1e3,
            t.last().copied().unwrap_or(f64::NAN) * 1e3
        );
    }
}
