//! Criterion benchmarks of grasp planning on the real extra-large clamp:
//! one single-arm feasibility check (6-DoF, one grasp pose: IK + FK check +
//! keep-out + collisions), the exact quality of a dual grasp (4 soft
//! contacts, 64 wrenches, lazy 6-D hull: Q1 alone, and Q1 with the gravity
//! margin as `rank` scores a pair), a whole plan at the pose (every pair
//! ranked exactly, and the mission's pool of 60), and Q1 of the peers' 2-contact
//! box grasps (32 wrenches, the shared/peers/quality.py case).
use std::path::PathBuf;

use aerograsp::contact::{self, GridParams};
use aerograsp::kinematics::{model_file, platform::DualArm};
use aerograsp::mesh::{self, Units};
use aerograsp::planner::{Gripper, Planner, PlannerOptions};
use aerograsp::quality::{self, ContactModel, ContactPoint};
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Isometry3, Vector3};

fn bench(c: &mut Criterion) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let Ok((m, _)) = mesh::load(
        &root.join("datasets/ycb_052_extra_large_clamp.stl"),
        Units::Metres,
    ) else {
        return;
    };
    let Ok(set) = contact::generate(&m, &GridParams::default(), &|_, _| {}) else {
        return;
    };
    let (Ok(arm), Ok(gripper)) = (model_file::load_arm("6dof"), Gripper::strong()) else {
        return;
    };
    let planner = Planner {
        platform: DualArm::hecatonquiros(arm),
        gripper,
        options: PlannerOptions::default(),
    };
    let Ok(object) = planner.object_model(&m, &set) else {
        return;
    };
    let pose = Isometry3::translation(0.25, 0.0, -0.25);
    let (grasps, _) = planner.plan(&object, &pose, 1);
    let Some(best) = grasps.first() else {
        return;
    };
    let mut g = c.benchmark_group("planner");
    g.sample_size(10);
    let left = &best.arms[0];
    let cand = object.candidates[left.candidate];
    let n = std::cell::Cell::new(0);
    g.bench_function("single_arm_feasibility_warm", |b| {
        b.iter(|| {
            planner
                .check_single_counted(
                    &object,
                    &cand,
                    0,
                    &pose,
                    aerograsp::planner::Start {
                        seed: Some(&left.joints),
                        only: Some((left.roll, left.swapped)),
                    },
                    &n,
                )
                .is_ok()
        })
    });
    g.bench_function("single_arm_feasibility_cold_all_rolls", |b| {
        b.iter(|| planner.check_single(&object, &cand, 0, &pose, None).is_ok())
    });
    g.bench_function("dual_grasp_quality_64_wrenches", |b| {
        b.iter(|| {
            planner
                .score_pair(&object, &best.arms[0], &best.arms[1], &pose)
                .0
        })
    });
    let dual_contacts = [
        best.arms[0].contacts[0],
        best.arms[0].contacts[1],
        best.arms[1].contacts[0],
        best.arms[1].contacts[1],
    ];
    let dual = quality::primitive_wrenches(&dual_contacts, &object.contact_model);
    g.bench_function("dual_grasp_q1_64_wrenches", |b| {
        b.iter(|| quality::epsilon(&dual))
    });
    g.bench_function("plan_top10_every_pair", |b| {
        b.iter(|| planner.plan(&object, &pose, 10).0.len())
    });
    g.bench_function("plan_top10_pool_60", |b| {
        b.iter(|| planner.plan_with_pool(&object, &pose, 10, 60).0.len())
    });
    g.bench_function("still_feasible_dual", |b| {
        b.iter(|| planner.still_feasible(&object, best, &pose).is_some())
    });
    let model = ContactModel::soft(Vector3::zeros(), 0.0616441400296898);
    let box_grasp = [
        ContactPoint {
            point: Vector3::new(0.05, -4.3e-5, 0.00406),
            normal_in: -Vector3::x(),
        },
        ContactPoint {
            point: Vector3::new(-0.05, 0.00502, 0.01085),
            normal_in: Vector3::x(),
        },
    ];
    let w = quality::primitive_wrenches(&box_grasp, &model);
    g.bench_function("q1_box_grasp_32_wrenches", |b| {
        b.iter(|| quality::epsilon(&w))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
