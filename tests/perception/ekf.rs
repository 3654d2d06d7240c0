//! The SE(3) EKF: NEES consistency, the gate, coasting and restarts, the
//! pose covariance against Monte Carlo, held rates.

#[allow(unused_imports)]
use super::*;

pub(super) fn gauss6(rng: &mut SplitMix64, chol_l: &Matrix6<f64>) -> Vector6<f64> {
    chol_l * Vector6::from_fn(|_, _| rng.normal())
}

/// Wilson-Hilferty approximation of the chi-square quantile (z: normal quantile).
pub(super) fn chi2_quantile(dof: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * dof);
    dof * (1.0 - a + z * a.sqrt()).powi(3)
}

#[test]
fn ekf_nees_lies_within_chi_square_bounds() {
    // 50 simulated runs of 100 frames at 30 Hz. The truth follows the
    // filter's own model (white-noise accelerations, exactly discretised);
    // measurements have a known covariance. The run-averaged NEES of the
    // 12-dim error must lie inside the two-sided 95 % chi-square bounds
    // (12 x 50 dof) on most frames, and its mean over all frames must be
    // close to 12.
    let params = EkfParams {
        gate_chi2: 1e9,
        ..EkfParams::default()
    };
    let dt: f64 = 1.0 / 30.0;
    let (runs, frames) = (50usize, 100usize);
    let meas_sd = [0.002, 0.002, 0.003, 0.004, 0.006, 0.008];
    let meas_cov = Matrix6::from_diagonal(&Vector6::from_iterator(meas_sd.iter().map(|s| s * s)));
    let meas_l = meas_cov.cholesky().unwrap().l();
    // Discrete process noise of the truth.
    let mut q = Matrix12::zeros();
    for (a, b, psd) in [(0, 6, params.accel_psd), (3, 9, params.angular_accel_psd)] {
        for k in 0..3 {
            q[(a + k, a + k)] = psd * dt.powi(3) / 3.0;
            q[(a + k, b + k)] = psd * dt * dt / 2.0;
            q[(b + k, a + k)] = psd * dt * dt / 2.0;
            q[(b + k, b + k)] = psd * dt;
        }
    }
    let q_l = q.cholesky().unwrap().l();
    let mut nees = vec![0.0; frames];
    let mut rng = SplitMix64(2024);
    for _ in 0..runs {
        let mut p = Vector3::new(0.0, 0.0, 0.5);
        let mut r = UnitQuaternion::from_scaled_axis(rng.unit_vector() * 2.0);
        let mut v = Vector3::from_fn(|_, _| rng.normal() * params.initial_velocity_sigma);
        let mut w = Vector3::from_fn(|_, _| rng.normal() * params.initial_angular_velocity_sigma);
        let mut f = PoseEkf::new(params);
        for (k, slot) in nees.iter_mut().enumerate() {
            if k > 0 {
                let n: nalgebra::SVector<f64, 12> =
                    q_l * nalgebra::SVector::<f64, 12>::from_fn(|_, _| rng.normal());
                p += v * dt + n.fixed_rows::<3>(0);
                r = UnitQuaternion::from_scaled_axis(n.fixed_rows::<3>(3).into_owned())
                    * UnitQuaternion::from_scaled_axis(w * dt)
                    * r;
                v += n.fixed_rows::<3>(6);
                w += n.fixed_rows::<3>(9);
            }
            let e = gauss6(&mut rng, &meas_l);
            let z = Isometry3::from_parts(
                Translation3::from(p + Vector3::new(e[0], e[1], e[2])),
                UnitQuaternion::from_scaled_axis(Vector3::new(e[3], e[4], e[5])) * r,
            );
            f.update(k as f64 * dt, &z, &meas_cov).unwrap();
            let est = f.pose().unwrap();
            let (ve, we) = f.velocities();
            let dth = (r * est.rotation.inverse()).scaled_axis();
            let err = nalgebra::SVector::<f64, 12>::from_iterator(
                (p - est.translation.vector)
                    .iter()
                    .chain(dth.iter())
                    .chain((v - ve).iter())
                    .chain((w - we).iter())
                    .copied(),
            );
            let pinv = f.covariance().cholesky().unwrap();
            *slot += err.dot(&pinv.solve(&err)) / runs as f64;
        }
    }
    let dof = 12.0 * runs as f64;
    let lo = chi2_quantile(dof, -1.96) / runs as f64;
    let hi = chi2_quantile(dof, 1.96) / runs as f64;
    let inside = nees.iter().filter(|&&e| e >= lo && e <= hi).count();
    let mean = nees.iter().sum::<f64>() / frames as f64;
    let outside: Vec<(usize, f64)> = nees
        .iter()
        .copied()
        .enumerate()
        .filter(|(_, e)| *e < lo || *e > hi)
        .collect();
    println!("NEES bounds [{lo:.2}, {hi:.2}], inside {inside}/{frames}, mean {mean:.2}, outside {outside:?}");
    // Frame-to-frame correlation makes the share noisy around its expected
    // 95 %: require 85 %, and the mean within 0.6 of 12 (a covariance 10 %
    // too small or too large moves it by about 1.2).
    assert!(
        inside as f64 >= 0.85 * frames as f64,
        "{inside}/{frames} inside [{lo}, {hi}]: {nees:?}"
    );
    assert!((mean - 12.0).abs() < 0.6, "mean NEES {mean}");
}

#[test]
fn ekf_gate_rejects_a_wrong_icp_result_and_keeps_the_state() {
    let cov = Matrix6::from_diagonal(&Vector6::new(4e-6, 4e-6, 4e-6, 1e-4, 1e-4, 1e-4));
    let mut f = PoseEkf::new(EkfParams::default());
    let truth = pose([0.05, -0.02, 0.6], [0.0, 1.0, 0.0], 20.0);
    let mut rng = SplitMix64(4);
    let l = cov.cholesky().unwrap().l();
    for k in 0..30 {
        let e = gauss6(&mut rng, &l);
        let z = Isometry3::from_parts(
            Translation3::from(truth.translation.vector + Vector3::new(e[0], e[1], e[2])),
            UnitQuaternion::from_scaled_axis(Vector3::new(e[3], e[4], e[5])) * truth.rotation,
        );
        let o = f.update(k as f64 / 30.0, &z, &cov).unwrap();
        assert!(
            k == 0 || matches!(o, UpdateOutcome::Accepted { .. }),
            "{k}: {o:?}"
        );
    }
    let before = f.pose().unwrap();
    let (dt, dr) = pose_error(&before, &truth);
    assert!(dt < 5e-3 && dr < 0.02, "{dt} {dr}");
    // ICP locked onto something 4 cm away: rejected, state only predicted.
    let wrong = pose([0.09, -0.02, 0.6], [0.0, 1.0, 0.0], 20.0);
    let o = f.update(1.0, &wrong, &cov).unwrap();
    assert!(
        matches!(o, UpdateOutcome::Rejected { mahalanobis2 } if mahalanobis2 > 22.46),
        "{o:?}"
    );
    assert_eq!(f.rejected_in_a_row(), 1);
    assert_eq!(f.state(), TrackState::Coasting);
    let (moved, _) = pose_error(&f.pose().unwrap(), &before);
    let (ve, _) = f.velocities();
    assert!(
        (moved - ve.norm() * (1.0 - 29.0 / 30.0)).abs() < 1e-9,
        "the wrong result must not move the estimate beyond the prediction: {moved}"
    );
    // A wrong rotation (30 degrees) is rejected too.
    let wrong_r = pose([0.05, -0.02, 0.6], [0.0, 1.0, 0.0], 50.0);
    assert!(matches!(
        f.update(1.01, &wrong_r, &cov).unwrap(),
        UpdateOutcome::Rejected { .. }
    ));
    // The truth again: accepted.
    assert!(matches!(
        f.update(1.02, &truth, &cov).unwrap(),
        UpdateOutcome::Accepted { .. }
    ));
    assert_eq!(f.state(), TrackState::Tracking);
    assert_eq!(f.rejected_in_a_row(), 0);
}

#[test]
fn ekf_coasts_through_missing_frames_then_is_lost_then_restarts() {
    // Constant velocity (0.1, 0, -0.05) m/s and 0.5 rad/s about z, measured
    // with small noise for 1 s; then no frames.
    let params = EkfParams {
        lost_after: 0.5,
        ..EkfParams::default()
    };
    let cov = Matrix6::from_diagonal(&Vector6::new(1e-8, 1e-8, 1e-8, 1e-8, 1e-8, 1e-8));
    let v = Vector3::new(0.1, 0.0, -0.05);
    let w = 0.5;
    let truth_at = |t: f64| {
        Isometry3::from_parts(
            Translation3::from(Vector3::new(0.0, 0.0, 0.8) + v * t),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), w * t),
        )
    };
    let mut f = PoseEkf::new(params);
    for k in 0..=30 {
        let t = k as f64 / 30.0;
        f.update(t, &truth_at(t), &cov).unwrap();
    }
    let (ve, we) = f.velocities();
    assert!(
        (ve - v).norm() < 1e-3 && (we - Vector3::new(0.0, 0.0, w)).norm() < 1e-2,
        "{ve} {we}"
    );
    let sigma_before = f.covariance()[(0, 0)];
    // Coasting: the prediction follows the constant-velocity closed form.
    f.predict(1.3).unwrap();
    assert_eq!(f.state(), TrackState::Coasting);
    let (dt, dr) = pose_error(&f.pose().unwrap(), &truth_at(1.3));
    assert!(dt < 1e-3 && dr < 5e-3, "{dt} {dr}");
    assert!(f.covariance()[(0, 0)] > sigma_before);
    f.predict(1.6).unwrap();
    assert_eq!(f.state(), TrackState::Lost);
    // Time cannot go back.
    assert!(matches!(f.predict(1.5), Err(EkfError::TimeWentBack { .. })));
    // A measurement after Lost re-initialises (no gating against a stale state).
    let far = pose([1.0, 1.0, 1.0], [1.0, 0.0, 0.0], 90.0);
    assert_eq!(
        f.update(2.0, &far, &cov).unwrap(),
        UpdateOutcome::Initialised
    );
    assert_eq!(f.state(), TrackState::Tracking);
    let (dt, _) = pose_error(&f.pose().unwrap(), &far);
    assert!(dt < 1e-12);
    assert!(matches!(
        f.update(2.1, &far, &Matrix6::zeros()),
        Err(EkfError::BadMeasurement(_))
    ));
}

#[test]
fn inverted_pose_covariance_matches_monte_carlo() {
    // object_from_camera with a known covariance; invert by sampling and
    // compare the empirical covariance of camera_from_object's perturbation
    // with the first-order formula.
    let a_from_b = pose([0.1, -0.3, 0.45], [0.3, 1.0, -0.2], 40.0);
    let sd = Vector6::new(1e-3, 2e-3, 1.5e-3, 3e-3, 1e-3, 2e-3);
    let mut cov = Matrix6::from_diagonal(&sd.component_mul(&sd));
    cov[(0, 4)] = 0.5 * sd[0] * sd[4];
    cov[(4, 0)] = cov[(0, 4)];
    let (b_from_a, cov_inv) = invert_pose_covariance(&a_from_b, &cov);
    let l = cov.cholesky().unwrap().l();
    let mut rng = SplitMix64(77);
    let n = 40000;
    let mut emp = Matrix6::zeros();
    for _ in 0..n {
        let e = gauss6(&mut rng, &l);
        let sample = Isometry3::from_parts(
            Translation3::from(a_from_b.translation.vector + Vector3::new(e[0], e[1], e[2])),
            UnitQuaternion::from_scaled_axis(Vector3::new(e[3], e[4], e[5])) * a_from_b.rotation,
        )
        .inverse();
        let dt = sample.translation.vector - b_from_a.translation.vector;
        let dr = (sample.rotation * b_from_a.rotation.inverse()).scaled_axis();
        let d = Vector6::new(dt.x, dt.y, dt.z, dr.x, dr.y, dr.z);
        emp += d * d.transpose() / n as f64;
    }
    for i in 0..6 {
        let rel = (emp[(i, i)] - cov_inv[(i, i)]).abs() / cov_inv[(i, i)];
        assert!(
            rel < 0.05,
            "diag {i}: {} vs {}",
            emp[(i, i)],
            cov_inv[(i, i)]
        );
    }
    let scale = cov_inv.diagonal().max();
    assert!(
        (emp - cov_inv).abs().max() < 0.05 * scale,
        "{emp}\n{cov_inv}"
    );
}

/// `hold_rate`: a turn measured at 0.3 rad/s about z for 2 s gives the
/// filter that rate; holding the z rate at 0 (sigma 1e-4 rad/s) takes it
/// out, leaves the x and y rates (0 and 0.1 rad/s here) where they were,
/// and shrinks the z rate's variance to about sigma^2.
#[test]
fn ekf_hold_rate_zeroes_the_held_component_and_only_it() {
    let mut f = PoseEkf::new(EkfParams::default());
    let cov = nalgebra::Matrix6::<f64>::identity() * 1e-6;
    for k in 0..=60 {
        let t = k as f64 / 30.0;
        let q = UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.1 * t, 0.3 * t));
        let m = Isometry3::from_parts(Translation3::new(0.0, 0.0, 1.0), q);
        f.update(t, &m, &cov).unwrap();
    }
    let (_, w) = f.velocities();
    assert!(
        (w.z - 0.3).abs() < 0.01 && (w.y - 0.1).abs() < 0.01,
        "{w:?}"
    );
    f.hold_rate(&Vector3::z(), true, 1e-4);
    let (_, w2) = f.velocities();
    assert!(w2.z.abs() < 1e-3, "{w2:?}");
    assert!(
        (w2.x - w.x).abs() < 1e-3 && (w2.y - w.y).abs() < 1e-3,
        "{w:?} -> {w2:?}"
    );
    assert!(
        f.covariance()[(11, 11)] < 2e-8,
        "{}",
        f.covariance()[(11, 11)]
    );
    // Sigma <= 0 or NaN: nothing changes.
    let before = f.clone();
    f.hold_rate(&Vector3::x(), true, 0.0);
    f.hold_rate(&Vector3::x(), false, f64::NAN);
    assert_eq!(f.velocities(), before.velocities());
}
