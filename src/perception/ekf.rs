//! The object pose filter (paper section 3, step 5): an error-state
//! extended Kalman filter with a constant-velocity model on SE(3).
//!
//! Owns: the state (position `p`, orientation `R` of `reference_from_object`,
//! linear velocity `v` and angular velocity `w`, both in the reference
//! frame), prediction to any later timestamp, the update with a pose
//! measurement (an ICP result) and its covariance, Mahalanobis gating,
//! coasting and the Lost state, and [`invert_pose_covariance`] (an ICP result
//! registered the other way round). Does not own: where measurements come
//! from, or time itself (the caller passes timestamps in seconds).
//!
//! Error state (12): `x = (dp, dtheta, dv, dw)` with `p = p^ + dp`,
//! `R = exp(dtheta) R^` (a rotation vector in the reference frame),
//! `v = v^ + dv`, `w = w^ + dw`. Model over `dt`: `p += v dt`,
//! `R = exp(w dt) R`; velocities constant up to white-noise linear and
//! angular accelerations of spectral densities `accel_psd` (m^2/s^3) and
//! `angular_accel_psd` (rad^2/s^3), whose exact discretisation gives the
//! process noise. A measurement is a pose `(p_m, R_m)` with a 6x6
//! covariance in the order `(tx, ty, tz, rx, ry, rz)` of the perturbation
//! `p_m = p + e_t`, `R_m = exp(e_r) R` (the convention of
//! [`super::icp::IcpResult::covariance`]); its innovation is
//! `(p_m - p^, log(R_m R^T))`. Innovations whose squared Mahalanobis
//! distance exceeds `gate_chi2` (a chi-square quantile with 6 degrees of
//! freedom; 22.46 is the 0.999 one) are rejected and leave the state as it
//! was. Without an accepted update for `lost_after` seconds the filter is
//! [`TrackState::Lost`]; the next measurement then re-initialises it.

use nalgebra::{
    Isometry3, Matrix3, Matrix6, SMatrix, SVector, Translation3, UnitQuaternion, Vector3, Vector6,
};

/// 12 x 12 matrix of the error state.
pub type Matrix12 = SMatrix<f64, 12, 12>;
/// 12-vector of the error state.
pub type Vector12 = SVector<f64, 12>;

/// Filter parameters.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EkfParams {
    /// Spectral density of the white-noise linear acceleration, m^2/s^3.
    pub accel_psd: f64,
    /// Spectral density of the white-noise angular acceleration, rad^2/s^3.
    pub angular_accel_psd: f64,
    /// Chi-square (6 dof) bound on the squared Mahalanobis distance of an innovation.
    pub gate_chi2: f64,
    /// Seconds without an accepted update after which the track is Lost.
    pub lost_after: f64,
    /// Initial standard deviation of each linear velocity component, m/s.
    pub initial_velocity_sigma: f64,
    /// Initial standard deviation of each angular velocity component, rad/s.
    pub initial_angular_velocity_sigma: f64,
}

impl Default for EkfParams {
    fn default() -> Self {
        EkfParams {
            accel_psd: 0.5,
            angular_accel_psd: 2.0,
            gate_chi2: 22.46,
            lost_after: 0.5,
            initial_velocity_sigma: 0.5,
            initial_angular_velocity_sigma: 1.0,
        }
    }
}

/// Where the track stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum TrackState {
    /// No measurement yet.
    Uninitialised,
    /// The last measurement was accepted.
    Tracking,
    /// Predicting without accepted measurements, for less than `lost_after`.
    Coasting,
    /// No accepted measurement for `lost_after` seconds or more.
    Lost,
}

/// What [`PoseEkf::update`] did with a measurement.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub enum UpdateOutcome {
    /// The filter was (re-)initialised from this measurement.
    Initialised,
    /// Accepted; `mahalanobis2` is the squared Mahalanobis distance.
    Accepted {
        /// Squared Mahalanobis distance of the innovation.
        mahalanobis2: f64,
    },
    /// Rejected by the gate; the state is unchanged.
    Rejected {
        /// Squared Mahalanobis distance of the innovation.
        mahalanobis2: f64,
    },
}

/// Why the filter refused an input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EkfError {
    /// A timestamp earlier than the filter's time.
    #[error("timestamp {got} s is before the filter's time {now} s")]
    TimeWentBack {
        /// The filter's time.
        now: f64,
        /// The timestamp given.
        got: f64,
    },
    /// A covariance that is not symmetric positive definite, or non-finite input.
    #[error("bad measurement: {0}")]
    BadMeasurement(String),
    /// Asked for a state before the first measurement.
    #[error("the filter has no state yet (no measurement)")]
    Uninitialised,
}

/// The constant-velocity SE(3) pose filter (see the module doc).
#[derive(Debug, Clone)]
pub struct PoseEkf {
    params: EkfParams,
    time: f64,
    last_accepted: f64,
    position: Vector3<f64>,
    rotation: UnitQuaternion<f64>,
    velocity: Vector3<f64>,
    angular_velocity: Vector3<f64>,
    covariance: Matrix12,
    state: TrackState,
    rejected_in_a_row: usize,
}

impl PoseEkf {
    /// A filter with no state; the first [`PoseEkf::update`] initialises it.
    pub fn new(params: EkfParams) -> Self {
        PoseEkf {
            params,
            time: f64::NEG_INFINITY,
            last_accepted: f64::NEG_INFINITY,
            position: Vector3::zeros(),
            rotation: UnitQuaternion::identity(),
            velocity: Vector3::zeros(),
            angular_velocity: Vector3::zeros(),
            covariance: Matrix12::identity(),
            state: TrackState::Uninitialised,
            rejected_in_a_row: 0,
        }
    }

    /// Track status at the filter's current time.
    pub fn state(&self) -> TrackState {
        self.state
    }

    /// The filter's time, seconds.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Measurements rejected by the gate since the last accepted one.
    pub fn rejected_in_a_row(&self) -> usize {
        self.rejected_in_a_row
    }

    /// The estimated `reference_from_object` pose.
    pub fn pose(&self) -> Result<Isometry3<f64>, EkfError> {
        if self.state == TrackState::Uninitialised {
            return Err(EkfError::Uninitialised);
        }
        Ok(Isometry3::from_parts(
            Translation3::from(self.position),
            self.rotation,
        ))
    }

    /// Linear velocity (m/s) and angular velocity (rad/s), reference frame.
    pub fn velocities(&self) -> (Vector3<f64>, Vector3<f64>) {
        (self.velocity, self.angular_velocity)
    }

    /// The 12x12 error-state covariance, order `(dp, dtheta, dv, dw)`.
    pub fn covariance(&self) -> &Matrix12 {
        &self.covariance
    }

    /// Predicts the state to time `t` (seconds, not before the filter's time).
    pub fn predict(&mut self, t: f64) -> Result<(), EkfError> {
        if self.state == TrackState::Uninitialised {
            self.time = t;
            return Ok(());
        }
        if !t.is_finite() || t < self.time {
            return Err(EkfError::TimeWentBack {
                now: self.time,
                got: t,
            });
        }
        let dt = t - self.time;
        if dt > 0.0 {
            let step = self.angular_velocity * dt;
            let exp_step = UnitQuaternion::from_scaled_axis(step);
            self.position += self.velocity * dt;
            self.rotation = exp_step * self.rotation;
            let mut f = Matrix12::identity();
            let i3 = Matrix3::identity();
            f.fixed_view_mut::<3, 3>(0, 6).copy_from(&(i3 * dt));
            f.fixed_view_mut::<3, 3>(3, 3)
                .copy_from(exp_step.to_rotation_matrix().matrix());
            f.fixed_view_mut::<3, 3>(3, 9).copy_from(&(i3 * dt));
            let mut q = Matrix12::zeros();
            for (a, b, psd) in [
                (0, 6, self.params.accel_psd),
                (3, 9, self.params.angular_accel_psd),
            ] {
                q.fixed_view_mut::<3, 3>(a, a)
                    .copy_from(&(i3 * (psd * dt.powi(3) / 3.0)));
                q.fixed_view_mut::<3, 3>(a, b)
                    .copy_from(&(i3 * (psd * dt * dt / 2.0)));
                q.fixed_view_mut::<3, 3>(b, a)
                    .copy_from(&(i3 * (psd * dt * dt / 2.0)));
                q.fixed_view_mut::<3, 3>(b, b).copy_from(&(i3 * (psd * dt)));
            }
            self.covariance = f * self.covariance * f.transpose() + q;
            self.covariance = (self.covariance + self.covariance.transpose()) * 0.5;
            self.time = t;
        }
        self.refresh_state();
        Ok(())
    }

    fn refresh_state(&mut self) {
        if self.state == TrackState::Uninitialised {
            return;
        }
        let since = self.time - self.last_accepted;
        self.state = if since >= self.params.lost_after {
            TrackState::Lost
        } else if since > 0.0 {
            TrackState::Coasting
        } else {
            TrackState::Tracking
        };
    }

    /// Predicts to `t`, then fuses the measured `reference_from_object` pose
    /// with its 6x6 covariance (see the module doc). An uninitialised or Lost
    /// filter is (re-)initialised from the measurement, with the initial
    /// velocity uncertainties of the parameters.
    pub fn update(
        &mut self,
        t: f64,
        measured: &Isometry3<f64>,
        covariance: &Matrix6<f64>,
    ) -> Result<UpdateOutcome, EkfError> {
        if !covariance.iter().all(|v| v.is_finite())
            || !measured.translation.vector.iter().all(|v| v.is_finite())
        {
            return Err(EkfError::BadMeasurement(
                "non-finite pose or covariance".into(),
            ));
        }
        if covariance.cholesky().is_none() {
            return Err(EkfError::BadMeasurement(
                "covariance is not positive definite".into(),
            ));
        }
        if self.state != TrackState::Uninitialised {
            self.predict(t)?;
        }
        if matches!(self.state, TrackState::Uninitialised | TrackState::Lost) {
            self.time = t;
            self.last_accepted = t;
            self.position = measured.translation.vector;
            self.rotation = measured.rotation;
            self.velocity = Vector3::zeros();
            self.angular_velocity = Vector3::zeros();
            let mut p = Matrix12::zeros();
            p.fixed_view_mut::<6, 6>(0, 0).copy_from(covariance);
            let sv = self.params.initial_velocity_sigma.powi(2);
            let sw = self.params.initial_angular_velocity_sigma.powi(2);
            for k in 0..3 {
                p[(6 + k, 6 + k)] = sv;
                p[(9 + k, 9 + k)] = sw;
            }
            self.covariance = p;
            self.state = TrackState::Tracking;
            self.rejected_in_a_row = 0;
            return Ok(UpdateOutcome::Initialised);
        }
        let innovation = self.innovation(measured);
        let p = &self.covariance;
        let s = p.fixed_view::<6, 6>(0, 0).into_owned() + covariance;
        let Some(s_chol) = s.cholesky() else {
            return Err(EkfError::BadMeasurement(
                "innovation covariance is not positive definite".into(),
            ));
        };
        let d2 = innovation.dot(&s_chol.solve(&innovation));
        // NaN counts as outside the gate.
        if d2.is_nan() || d2 > self.params.gate_chi2 {
            self.rejected_in_a_row += 1;
            return Ok(UpdateOutcome::Rejected { mahalanobis2: d2 });
        }
        // K = P H^T S^-1 with H = [I6 0].
        let pht: SMatrix<f64, 12, 6> = p.fixed_view::<12, 6>(0, 0).into_owned();
        let k: SMatrix<f64, 12, 6> = (s_chol.solve(&pht.transpose())).transpose();
        let dx: Vector12 = k * innovation;
        self.position += dx.fixed_rows::<3>(0);
        self.rotation =
            UnitQuaternion::from_scaled_axis(dx.fixed_rows::<3>(3).into_owned()) * self.rotation;
        self.velocity += dx.fixed_rows::<3>(6);
        self.angular_velocity += dx.fixed_rows::<3>(9);
        // Joseph form: (I - KH) P (I - KH)^T + K R K^T.
        let mut kh = Matrix12::zeros();
        kh.fixed_view_mut::<12, 6>(0, 0).copy_from(&k);
        let ikh = Matrix12::identity() - kh;
        self.covariance = ikh * self.covariance * ikh.transpose() + k * covariance * k.transpose();
        self.covariance = (self.covariance + self.covariance.transpose()) * 0.5;
        self.last_accepted = t;
        self.rejected_in_a_row = 0;
        self.state = TrackState::Tracking;
        Ok(UpdateOutcome::Accepted { mahalanobis2: d2 })
    }

    /// A zero-rate pseudo-measurement: the component of the angular
    /// velocity (`angular`) or of the linear velocity along the unit `axis`
    /// (reference frame) is 0 with standard deviation `sigma` (rad/s or
    /// m/s), fused as a scalar Kalman update (Joseph form). For a motion
    /// no measurement sees (a turn about a mug's axis), where the rate
    /// would otherwise keep what correlations gave it and the prediction
    /// would drift by it. Does nothing before the filter is initialised.
    pub fn hold_rate(&mut self, axis: &Vector3<f64>, angular: bool, sigma: f64) {
        if matches!(self.state, TrackState::Uninitialised) || sigma.is_nan() || sigma <= 0.0 {
            return;
        }
        let off = if angular { 9 } else { 6 };
        let mut h = Vector12::zeros();
        h.fixed_rows_mut::<3>(off).copy_from(axis);
        let rate = if angular {
            self.angular_velocity
        } else {
            self.velocity
        };
        let innovation = -axis.dot(&rate);
        let ph = self.covariance * h;
        let s = h.dot(&ph) + sigma * sigma;
        if !(s > 0.0 && s.is_finite()) {
            return;
        }
        let k = ph / s;
        let dx = k * innovation;
        self.position += dx.fixed_rows::<3>(0);
        self.rotation =
            UnitQuaternion::from_scaled_axis(dx.fixed_rows::<3>(3).into_owned()) * self.rotation;
        self.velocity += dx.fixed_rows::<3>(6);
        self.angular_velocity += dx.fixed_rows::<3>(9);
        let ikh = Matrix12::identity() - k * h.transpose();
        self.covariance =
            ikh * self.covariance * ikh.transpose() + k * k.transpose() * (sigma * sigma);
        self.covariance = (self.covariance + self.covariance.transpose()) * 0.5;
    }

    /// `(p_m - p^, log(R_m R^T))` for a measured pose.
    pub fn innovation(&self, measured: &Isometry3<f64>) -> Vector6<f64> {
        let dp = measured.translation.vector - self.position;
        let dr = (measured.rotation * self.rotation.inverse()).scaled_axis();
        Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
    }
}

/// Given `a_from_b` with covariance `cov` in the convention
/// `a_from_b_true = (exp(e_r) R, t + e_t)`, returns `b_from_a` and its
/// covariance in the same convention (first order). Use it for an ICP
/// result registered scene-onto-model (`object_from_camera`) before the
/// filter, which wants `camera_from_object`.
pub fn invert_pose_covariance(
    a_from_b: &Isometry3<f64>,
    cov: &Matrix6<f64>,
) -> (Isometry3<f64>, Matrix6<f64>) {
    let inv = a_from_b.inverse();
    let rt = a_from_b
        .rotation
        .inverse()
        .to_rotation_matrix()
        .into_inner();
    let t = a_from_b.translation.vector;
    let tx = Matrix3::new(0.0, -t.z, t.y, t.z, 0.0, -t.x, -t.y, t.x, 0.0);
    let mut j = Matrix6::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-rt));
    j.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-rt * tx));
    j.fixed_view_mut::<3, 3>(3, 3).copy_from(&(-rt));
    (inv, j * cov * j.transpose())
}
