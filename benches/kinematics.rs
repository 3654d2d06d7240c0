//! Kinematics benches: FK, Jacobian, warm-started and cold (home + random
//! restarts) DLS IK on the built-in arms. Targets are FK of random joints
//! within the limits; each iteration solves the next target of a fixed set.

use std::hint::black_box;
use std::time::Duration;

use aerograsp::kinematics::{hecatonquiros, ik::SplitMix64, Chain, IkOptions, IkSolver, Task};
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Isometry3;

fn arm(name: &str) -> Chain {
    hecatonquiros::builtin(name)
        .expect("built-in")
        .expect("valid")
}

fn targets(chain: &Chain, n: usize, seed: u64) -> Vec<(Vec<f64>, Isometry3<f64>)> {
    let mut rng = SplitMix64::new(seed);
    let lim = chain.limits(true);
    (0..n)
        .map(|_| {
            let q = rng.joints(&lim);
            let t = chain.fk(&q);
            (q, t)
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let six = arm("6dof");
    let four = arm("4dof");
    let q6 = [0.3, -0.5, 0.7, 0.2, 0.4, -0.3];
    c.bench_function("fk_6dof_tool", |b| {
        b.iter(|| black_box(six.fk(black_box(&q6))))
    });
    c.bench_function("jacobian_6dof", |b| {
        b.iter(|| black_box(six.jacobian(black_box(&q6))))
    });

    // warm start: seed = witness joints + up to 0.025 rad noise (a servo step)
    let t6 = targets(&six, 1000, 11);
    let mut rng = SplitMix64::new(3);
    let lim = six.limits(true);
    let seeds: Vec<Vec<f64>> = t6
        .iter()
        .map(|(q, _)| {
            q.iter()
                .zip(&lim)
                .map(|(v, (lo, hi))| (v + 0.05 * (rng.uniform() - 0.5)).clamp(*lo, *hi))
                .collect()
        })
        .collect();
    let mut solver = IkSolver::new(&six);
    let opts = IkOptions::default();
    let mut i = 0;
    c.bench_function("ik_6dof_pose_warm", |b| {
        b.iter(|| {
            i = (i + 1) % t6.len();
            black_box(solver.solve(&t6[i].1, &seeds[i], &opts).expect("solve"))
        })
    });

    for (name, chain, task) in [
        ("ik_6dof_pose_cold_restarts", &six, Task::Pose),
        ("ik_4dof_position_cold_restarts", &four, Task::Position),
        ("ik_4dof_direction_cold_restarts", &four, Task::Direction),
    ] {
        let ts = targets(chain, 2000, 17);
        let mut solver = IkSolver::new(chain);
        let opts = IkOptions {
            task,
            restarts: 50,
            ..IkOptions::default()
        };
        let home = chain.q_home.clone();
        let mut i = 0;
        c.bench_function(name, |b| {
            b.iter(|| {
                i = (i + 1) % ts.len();
                black_box(solver.solve(&ts[i].1, &home, &opts).expect("solve"))
            })
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().measurement_time(Duration::from_secs(4)).warm_up_time(Duration::from_secs(1));
    targets = bench
}
criterion_main!(benches);
