//! How a track starts and restarts: the frame's checks, the nearest
//! surface in a box, the cold start from a detector's (or a prior's) box,
//! and the silhouette refinement of a seed. Owns no frame-to-frame step.

use super::*;

impl Tracker {
    pub(super) fn check(&self, frame: &RgbdFrame) -> Result<(), TrackerError> {
        let (w, h) = (self.camera.width, self.camera.height);
        let n = w as usize * h as usize;
        let got = match frame.depth {
            DepthImage::Millimetres(d) => d.len(),
            DepthImage::Metres(d) => d.len(),
        };
        let bad = |what, got, expected| TrackerError::ImageSize {
            what,
            got,
            expected,
            width: w,
            height: h,
        };
        if got != n {
            return Err(bad("depth", got, n));
        }
        if let Some(rgb) = frame.rgb {
            if rgb.len() != 3 * n {
                return Err(bad("rgb", rgb.len(), 3 * n));
            }
        }
        if !frame.t.is_finite() {
            return Err(TrackerError::Time(EkfError::TimeWentBack {
                now: self.ekf.time(),
                got: frame.t,
            }));
        }
        Ok(())
    }

    /// The crop's nearest surface in box `b` ([`nearest_surface`] within
    /// the model's box diagonal).
    pub(super) fn nearest_surface(&self, frame: &RgbdFrame, b: &PixelBox) -> Option<PointCloud> {
        let size = (self.corners[7] - self.corners[0]).norm();
        nearest_surface(frame.depth, &self.camera, b, size)
    }

    /// A cold start from box `b` (and the last estimate's rotation), with
    /// its seconds; the whole model's closest-point grid, over the first
    /// gate's band, is built on first use.
    pub(super) fn cold_start_in(
        &mut self,
        frame: &RgbdFrame,
        b: &PixelBox,
        last_in_camera: Option<Isometry3<f64>>,
        cs: &ColdStartParams,
    ) -> Option<(ColdStart, f64)> {
        let t0 = Instant::now();
        let extra: Vec<UnitQuaternion<f64>> =
            last_in_camera.map(|e| e.rotation).into_iter().collect();
        let crop = self.nearest_surface(frame, b)?;
        if self.whole.is_none() {
            let diag = (self.corners[7] - self.corners[0]).norm();
            let band = (cs.gate_fraction * diag).max(0.05);
            let voxel = self.model.spacing.max(0.002);
            self.whole = IcpTarget::with_grid(self.model.cloud.clone(), voxel, band)
                .ok()
                .map(std::sync::Arc::new);
        }
        let view = View {
            crop: &crop,
            depth: frame.depth,
            camera: &self.camera,
        };
        let found = cold_start(
            &view,
            &self.model,
            self.whole.as_deref()?,
            &self.corners,
            &extra,
            cs,
        )?;
        // A poor fit is no seed: the next frame tries again.
        (found.fitness >= cs.min_fitness && found.model_support >= cs.min_support)
            .then(|| (found, t0.elapsed().as_secs_f64()))
    }

    /// A seed from the crop alone (a box and no pose): the model turned as
    /// `rotation`, its box centre behind the centroid of the crop's nearest
    /// surface by a quarter of the box's extent along the camera's z.
    pub(super) fn seed_from_box(
        &self,
        frame: &RgbdFrame,
        b: &PixelBox,
        rotation: UnitQuaternion<f64>,
    ) -> Option<Isometry3<f64>> {
        let near: Vec<Vector3<f64>> = self
            .nearest_surface(frame, b)?
            .points
            .iter()
            .map(|p| Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64))
            .collect();
        let centroid = near.iter().sum::<Vector3<f64>>() / near.len() as f64;
        let centre = (self.corners[0] + self.corners[7]) / 2.0;
        // The seen surface is the near side: the box centre lies behind
        // it by about a quarter of the box's extent along the line of sight.
        let (z0, z1) = self.corners.iter().fold((f64::MAX, f64::MIN), |(a, b), c| {
            let z = (rotation * c).z;
            (a.min(z), b.max(z))
        });
        let behind = Vector3::new(0.0, 0.0, 0.25 * (z1 - z0));
        let t = centroid + behind - rotation * centre;
        Some(Isometry3::from_parts(Translation3::from(t), rotation))
    }

    /// The projective refinement of `start` over `region` (`None` without a
    /// mesh, with `refine` off, or where it finds no outline), its time
    /// added to `times.refine`.
    pub(super) fn refined(
        &self,
        frame: &RgbdFrame,
        region: &PixelBox,
        start: &Isometry3<f64>,
        times: &mut StageTimes,
    ) -> Option<Refined> {
        let (mesh, rp) = (self.mesh.as_ref()?, self.params.refine.as_ref()?);
        let t = Instant::now();
        let r = refine(
            mesh,
            &self.camera,
            frame.depth,
            region,
            start,
            &self.held,
            rp,
        );
        times.refine += t.elapsed().as_secs_f64();
        r
    }
}
