//! One tracking step ([`Tracker::step`]): the region from the prediction
//! or a box, the crop, the ICP with held motions carried from frame to
//! frame, the refinement, the gates, and the filter update.

use super::*;

/// Whether two held or unfixed motions are the same kind about nearly the
/// same axis (within about 8 degrees, either sign).
pub(super) fn same_motion(a: &Held, b: &Held) -> bool {
    match (a, b) {
        (Held::Turn(u), Held::Turn(v)) | (Held::Slide(u), Held::Slide(v)) => u.dot(v).abs() > 0.99,
        _ => false,
    }
}

/// `cov` with the floors of `p` added to its diagonal (the registration's
/// covariance sees the sensor noise only, not the model error).
pub(super) fn with_floors(mut cov: Matrix6<f64>, p: &TrackerParams) -> Matrix6<f64> {
    for k in 0..3 {
        cov[(k, k)] += p.floor_translation_m.powi(2);
        cov[(k + 3, k + 3)] += p.floor_rotation_rad.powi(2);
    }
    cov
}

/// What one frame's registration measured.
pub(super) struct Measured {
    /// How it went.
    measurement: Measurement,
    /// The pose and covariance, camera frame, when one was taken.
    measured: Option<(Isometry3<f64>, Matrix6<f64>)>,
    /// Motions the registration held at the seed.
    held: usize,
    /// Motions the frame's geometry did not fix (held ones included).
    unobserved: Vec<Held>,
}

impl Tracker {
    /// Track one frame. `region_hint` is a box in image pixels that holds
    /// the object (a detector's); without it the region is the model's box
    /// projected at the seed. The seed is the filter's prediction while
    /// Tracking or Coasting (a hint must then overlap its box, IoU >=
    /// `min_hint_iou`, or it is ignored); otherwise the [`Tracker::init`]
    /// pose, else a pose made from the hint's crop (re-acquisition by
    /// detector), else the last estimate.
    pub fn step(
        &mut self,
        frame: &RgbdFrame,
        region_hint: Option<PixelBox>,
    ) -> Result<TrackOutput, TrackerError> {
        self.check(frame)?;
        let has_ref = frame.world_from_camera.is_some();
        if *self.with_reference.get_or_insert(has_ref) != has_ref {
            return Err(TrackerError::MixedReference);
        }
        // The filter's frame: the reference when given, else the camera.
        let ref_from_camera = frame.world_from_camera.unwrap_or_else(Isometry3::identity);
        let camera_from_ref = ref_from_camera.inverse();
        let t = frame.t;
        if self.ekf.state() != TrackState::Uninitialised && t < self.ekf.time() {
            return Err(TrackerError::Time(EkfError::TimeWentBack {
                now: self.ekf.time(),
                got: t,
            }));
        }
        let mut times = StageTimes::default();
        let p = self.params;
        let t0 = Instant::now();
        // The seed: the filter's prediction while Tracking or Coasting;
        // else the init pose, else a pose from the caller's box (the
        // object as last seen turned, at the crop), else the last estimate.
        let (seed, seed_from_hint, cold_started) =
            self.seed(frame, &camera_from_ref, region_hint.as_ref())?;
        // A box that does not overlap the seed's is another thing (a
        // detector's false positive): the seed's box is used instead.
        let mut hint_ignored = false;
        let region = seed.and_then(|s| {
            let (b, z0, z1) = self.projected_box(&s)?;
            let hint = region_hint.filter(|h| seed_from_hint || iou(h, &b) >= p.min_hint_iou);
            hint_ignored = region_hint.is_some() && hint.is_none();
            Some((hint.unwrap_or(b), z0, z1, hint.is_some()))
        });
        times.region = t0.elapsed().as_secs_f64();
        let region_source = match &region {
            None => RegionSource::None,
            Some((.., true)) => RegionSource::Hint,
            Some((.., false)) => RegionSource::Projected,
        };
        let region = region.map(|(b, z0, z1, _)| (b, z0, z1));
        let Measured {
            mut measurement,
            measured,
            held,
            unobserved,
        } = match (seed, region) {
            (Some(seed), Some((b, z0, z1))) => {
                self.measure(frame, &seed, b, (z0, z1), has_ref, &mut times)
            }
            _ => Measured {
                measurement: Measurement::NoRegion,
                measured: None,
                held: 0,
                unobserved: Vec::new(),
            },
        };
        let t4 = Instant::now();
        let in_camera = measured;
        self.fuse(t, measured, &ref_from_camera, &mut measurement)?;
        times.filter = t4.elapsed().as_secs_f64();
        let state = self.ekf.state();
        let became_lost = state == TrackState::Lost && self.prev_state != TrackState::Lost;
        if became_lost {
            // Re-acquisition looks afresh (a part of the object seen at
            // the image's edge before it left can be degenerate).
            self.held.clear();
            self.release_streak = 0;
        }
        let reacquired = state == TrackState::Tracking && self.prev_state == TrackState::Lost;
        self.prev_state = state;
        let in_ref = match state {
            TrackState::Tracking | TrackState::Coasting => self.ekf.pose().ok(),
            _ => None,
        };
        let estimate = in_ref.map(|e| camera_from_ref * e);
        if in_ref.is_some() {
            self.last_estimate = in_ref;
            if state == TrackState::Tracking {
                self.init = None;
            }
        }
        Ok(TrackOutput {
            estimate,
            state,
            region: region.map(|r| r.0),
            region_source,
            measurement,
            hint_ignored,
            became_lost,
            reacquired,
            held,
            unobserved,
            cold_start: cold_started,
            measured: in_camera.filter(|_| {
                matches!(
                    measurement,
                    Measurement::Used { .. } | Measurement::RefinedFromSeed { .. }
                )
            }),
            times,
        })
    }

    /// The seed of this frame (camera frame), whether it came from the
    /// caller's box, and the cold start that placed it, if one ran.
    #[allow(clippy::type_complexity)]
    fn seed(
        &mut self,
        frame: &RgbdFrame,
        camera_from_ref: &Isometry3<f64>,
        region_hint: Option<&PixelBox>,
    ) -> Result<(Option<Isometry3<f64>>, bool, Option<(ColdStart, f64)>), TrackerError> {
        let p = self.params;
        let t = frame.t;
        let mut seed_from_hint = false;
        let mut cold_started: Option<(ColdStart, f64)> = None;
        let last_in_camera = self.last_estimate.map(|e| camera_from_ref * e);
        let seed = if !self.needs_init() {
            let mut f = self.ekf.clone();
            f.predict(t)?;
            f.pose().ok().map(|e| camera_from_ref * e)
        } else if let Some(s) = self.init {
            Some(s)
        } else if let Some(b) = region_hint {
            let s = match p.cold_start {
                Some(cs) => {
                    cold_started = self.cold_start_in(frame, b, last_in_camera, &cs);
                    cold_started.map(|c| c.0.camera_from_object)
                }
                None => {
                    let r = last_in_camera.map_or(UnitQuaternion::identity(), |e| e.rotation);
                    self.seed_from_box(frame, b, r)
                }
            };
            seed_from_hint = s.is_some();
            s
        } else {
            last_in_camera
        };
        Ok((seed, seed_from_hint, cold_started))
    }

    /// The measurement `measured` (camera frame) into the filter at `t`,
    /// turned into its frame; `measurement` becomes Rejected when the
    /// filter's gate refuses it. Without one, the filter predicts.
    fn fuse(
        &mut self,
        t: f64,
        measured: Option<(Isometry3<f64>, Matrix6<f64>)>,
        ref_from_camera: &Isometry3<f64>,
        measurement: &mut Measurement,
    ) -> Result<(), TrackerError> {
        let p = self.params;
        // Into the filter's frame: pose and covariance (both blocks turn
        // with the reference's rotation, see `ekf`'s perturbation).
        let has_ref = self.with_reference == Some(true);
        let measured = measured.map(|(pose, cov)| {
            if has_ref {
                let r = ref_from_camera.rotation.to_rotation_matrix().into_inner();
                let mut j = Matrix6::zeros();
                j.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
                j.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
                (ref_from_camera * pose, j * cov * j.transpose())
            } else {
                (pose, cov)
            }
        });
        match measured {
            Some((pose, cov)) => match self.ekf.update(t, &pose, &cov) {
                Ok(UpdateOutcome::Rejected { .. }) | Err(_) => {
                    if let Measurement::Used { fitness }
                    | Measurement::RefinedFromSeed { fitness } = *measurement
                    {
                        *measurement = Measurement::Rejected { fitness };
                    }
                }
                Ok(_) => {
                    // What the registration held, no measurement sees:
                    // its rate is held at 0 too, or the prediction (the
                    // next seed) would drift by what correlations gave it.
                    if let Ok(e) = self.ekf.pose() {
                        for h in &self.held {
                            let (axis, angular) = match h {
                                Held::Turn(u) => (e.rotation * u, true),
                                Held::Slide(s) => (e.rotation * s, false),
                            };
                            self.ekf.hold_rate(&axis, angular, p.held_rate_sigma);
                        }
                    }
                }
            },
            None => self.ekf.predict(t)?,
        }
        Ok(())
    }

    /// The cloud of `frame` in box `b` between the depths `z` (with the
    /// slack), for a seed `z_seed` metres away: pooled over pixel blocks
    /// or voxel-binned (`pool_pixels`); `None` where nothing is left.
    fn crop_cloud(
        &self,
        frame: &RgbdFrame,
        z_seed: f64,
        b: PixelBox,
        (z0, z1): (f64, f64),
    ) -> Option<PointCloud> {
        let p = self.params;
        // Beyond 1 m the voxel grows with depth, as a pixel's footprint
        // does: about one voxel per 3 x 3 pixels at any range.
        let voxel = p.voxel_m * z_seed.max(1.0);
        let crop = Crop {
            pixel_box: Some(b),
            margin: p.crop_margin,
            depth_min: (z0 - p.depth_slack_m).max(0.05),
            depth_max: z1 + p.depth_slack_m,
        };
        // Pooled over pixel blocks rather than binned in space: the
        // depth noise is along the rays (see `depth_to_cloud_pooled`).
        // The block is the voxel's footprint, or smaller where the
        // seed's box would give fewer than `pool_min_blocks` blocks (a
        // small object far away: the ICP needs points more than less
        // noise). It keeps the depths within three noise deviations
        // (the final gate is one) plus the depth a surface at 80
        // degrees spans over it.
        let footprint = (voxel * self.camera.fx / z_seed).round().max(1.0);
        let area = (b.u_max - b.u_min + 1.0) * (b.v_max - b.v_min + 1.0);
        let fit = (area / p.pool_min_blocks.max(1) as f64)
            .sqrt()
            .round()
            .max(1.0);
        let block = footprint.min(fit) as usize;
        let spread = 3.0 * p.icp.min_distance * z_seed * z_seed + 6.0 * voxel;
        if p.pool_pixels {
            depth_to_cloud_pooled(frame.depth, frame.rgb, &self.camera, &crop, block, spread).ok()
        } else {
            depth_to_cloud(frame.depth, frame.rgb, &self.camera, &crop)
                .ok()
                .and_then(|c| voxel_downsample(&c, voxel).ok())
        }
    }

    /// The crop of `frame` in box `b` between the depths `z`, its
    /// registration from `seed` with the motions held from frame to frame,
    /// the refinement, and the fit gates; or, where no fit is good, a
    /// refinement from the seed alone (one step's measurement).
    fn measure(
        &mut self,
        frame: &RgbdFrame,
        seed: &Isometry3<f64>,
        b: PixelBox,
        (z0, z1): (f64, f64),
        has_ref: bool,
        times: &mut StageTimes,
    ) -> Measured {
        let p = self.params;
        let seed = *seed;
        let mut measurement = Measurement::NoRegion;
        let mut measured: Option<(Isometry3<f64>, Matrix6<f64>)> = None;
        let mut held = 0;
        let mut unobserved: Vec<Held> = Vec::new();
        let t1 = Instant::now();
        let z_seed = seed.translation.vector.z.max(0.1);
        let cloud = self.crop_cloud(frame, z_seed, b, (z0, z1));
        times.cloud = t1.elapsed().as_secs_f64();
        if let Some(c) = cloud.filter(|c| c.len() >= p.min_points) {
            let t2 = Instant::now();
            let visible = visible_part(&self.model, &self.camera, &seed, 2.0 * self.model.spacing);
            let target = IcpTarget::new(visible).ok();
            times.model = t2.elapsed().as_secs_f64();
            let t3 = Instant::now();
            if let Some(target) = target {
                // Stereo depth noise grows with z^2: so do the gates
                // (4 mm final gate at 1 m).
                let z2 = z_seed * z_seed;
                let icp = IcpParams {
                    min_distance: (p.icp.min_distance * z2).max(p.icp.min_distance),
                    max_distance: (p.icp.max_distance * z2).max(p.icp.max_distance),
                    hold_slides: p.icp.hold_slides || (has_ref && p.hold_slides_with_reference),
                    ..p.icp
                };
                if let Ok(r) = register_holding(&c, &target, &seed.inverse(), &icp, &self.held) {
                    held = r.held.len();
                    // What it held came from the prediction, not the
                    // data: unfixed by this frame too.
                    unobserved.clone_from(&r.unobserved);
                    for h in &r.held {
                        if !unobserved.iter().any(|u| same_motion(u, h)) {
                            unobserved.push(*h);
                        }
                    }
                    let good = r.fitness >= p.min_fitness && r.inliers >= p.min_points;
                    if good && icp.degenerate_ratio > 0.0 {
                        if self.held.is_empty() {
                            self.held = r.held.clone();
                            self.release_streak = 0;
                        } else if r
                            .held_information
                            .iter()
                            .all(|&i| i >= p.hold_release_factor * icp.degenerate_ratio)
                        {
                            self.release_streak += 1;
                            if self.release_streak >= p.hold_release_frames {
                                self.held.clear();
                                self.release_streak = 0;
                            }
                        } else {
                            self.release_streak = 0;
                        }
                    }
                    if good {
                        let (mut pose, mut cov) =
                            invert_pose_covariance(&r.target_from_source, &r.covariance);
                        if let Some(r) = self.refined(frame, &b, &pose, times) {
                            pose = r.camera_from_object;
                            // Singular where nothing is seen (a turn
                            // about a mug's axis): the ICP's then.
                            if let Some(c) = r.information.try_inverse() {
                                cov = c;
                            }
                        }
                        measured = Some((pose, with_floors(cov, &p)));
                        measurement = Measurement::Used { fitness: r.fitness };
                    } else {
                        measurement = Measurement::PoorFit { fitness: r.fitness };
                    }
                } else {
                    measurement = Measurement::RegistrationFailed;
                }
            }
            times.icp = t3.elapsed().as_secs_f64() - times.refine;
        }
        // Far away a small object leaves a few dozen crop points: on
        // some frames fewer than the ICP needs (a hammer lying across
        // the view at 2.5 m), or the ICP fails or fits poorly. The
        // refinement needs no correspondences, so it measures from the
        // seed alone. Not at the image's edge: there the outline is the
        // image's, and the seed alone would follow it out.
        let (w, h) = (
            self.camera.width as f64 - 1.0,
            self.camera.height as f64 - 1.0,
        );
        let inside = b.u_min > 0.0 && b.v_min > 0.0 && b.u_max < w && b.v_max < h;
        let fitness = match measurement {
            _ if !inside => None,
            Measurement::NoRegion | Measurement::RegistrationFailed => Some(0.0),
            Measurement::PoorFit { fitness } => Some(fitness),
            _ => None,
        };
        if let Some(fitness) = fitness {
            let r = self.refined(frame, &b, &seed, times);
            if let Some((r, cov)) = r.and_then(|r| r.information.try_inverse().map(|c| (r, c))) {
                measured = Some((r.camera_from_object, with_floors(cov, &p)));
                measurement = Measurement::RefinedFromSeed { fitness };
            }
        }
        Measured {
            measurement,
            measured,
            held,
            unobserved,
        }
    }
}
