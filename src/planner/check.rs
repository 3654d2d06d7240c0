//! Feasibility of one arm's grasp at a pose: the approach and grasp IK
//! (damped least squares from the home pose), reach, joint limits,
//! keep-out, and the jaws' contacts, with the reason each candidate is
//! rejected. Owns no ranking.

use super::*;

/// One arm's grasp as its IK gave it, before the checks.
struct Solved {
    object_from_tool: Isometry3<f64>,
    joints: Vec<f64>,
    /// The candidate as the jaws touch it.
    candidate: Candidate,
    roll: f64,
    swapped: bool,
}

impl Planner {
    pub(super) fn ik_opts(&self, task: Task) -> IkOptions {
        IkOptions {
            task,
            position_tolerance: 1e-4,
            rotation_tolerance: 1e-3,
            ..IkOptions::default()
        }
    }

    /// The planner accepts an IK answer within its own tolerances (the
    /// solver aims at 0.1 mm / 1 mrad; the grasp needs 1 mm / 2 degrees).
    pub(super) fn close_enough(&self, s: &crate::kinematics::ik::IkSolution) -> bool {
        s.position_error <= self.options.position_tolerance
            && s.rotation_error <= self.options.rotation_tolerance
    }

    /// Is candidate `c` feasible for `arm` at `body_from_object`? Returns
    /// the grasp for the first roll sample that works.
    pub fn check_single(
        &self,
        object: &ObjectModel,
        c: &Candidate,
        arm: usize,
        body_from_object: &Isometry3<f64>,
        seed: Option<&[f64]>,
    ) -> Result<ArmGrasp, Reject> {
        self.check_single_counted(
            object,
            c,
            arm,
            body_from_object,
            Start { seed, only: None },
            &std::cell::Cell::new(0),
        )
    }

    /// [`Planner::check_single`], adding the number of grasp poses tried
    /// (candidate x roll x jaw assignment) to `checks`; `only` restricts the
    /// search to one (roll, jaws swapped) sample, as a re-check does.
    pub fn check_single_counted(
        &self,
        object: &ObjectModel,
        c: &Candidate,
        arm: usize,
        body_from_object: &Isometry3<f64>,
        start: Start<'_>,
        checks: &std::cell::Cell<usize>,
    ) -> Result<ArmGrasp, Reject> {
        let Start { seed, only } = start;
        let chain: &Chain = &self.platform.arms[arm];
        let body_from_base = self.platform.body_from_base[arm];
        let base_from_body = body_from_base.inverse();
        let mut solver = IkSolver::new(chain);
        let home = chain.q_home.clone();
        let seed: Vec<f64> = seed.map(|s| s.to_vec()).unwrap_or(home);
        // Cheap reach test: the tool point must be within the arm's reach of
        // the first joint (sum of link lengths) .
        let center_in_base = base_from_body * (body_from_object * c.center);
        let reach: f64 = {
            let mut f = Frames::default();
            chain.fk_into(&chain.q_home, &mut f);
            let mut r = 0.0;
            for w in f.base_from_link.windows(2) {
                r += (w[1].translation.vector - w[0].translation.vector).norm();
            }
            r
        };
        if center_in_base.coords.norm() > reach + 1e-6 {
            return Err(Reject::OutOfReach);
        }
        let dof = chain.dof();
        let mut why = Reject::NoIk;
        // 6-DoF: roll samples about the closing axis, each with both jaw
        // assignments (a parallel gripper is symmetric under swapping its
        // jaws, i.e. a half turn about the approach axis; the wrist limits
        // make the two differ for the arm).
        let rolls: Vec<(f64, bool)> = if let Some(r) = only {
            vec![r]
        } else if dof >= 6 {
            (0..self.gripper.roll_samples)
                .flat_map(|i| {
                    let r =
                        2.0 * std::f64::consts::PI * i as f64 / self.gripper.roll_samples as f64;
                    [(r, false), (r, true)]
                })
                .collect()
        } else {
            vec![(0.0, false)]
        };
        // The gripper's parts that must not touch, shrunk as
        // `gripper_surely_touches` says: one set for every roll.
        let sure_parts = if dof >= 6 {
            self.sure_parts(c.width)
        } else {
            Vec::new()
        };
        for (roll, swapped) in rolls {
            let mut grasp_c = *c;
            let (object_from_tool, q) = if dof >= 6 {
                let mut object_from_tool = tool_frame(c, roll);
                if swapped {
                    object_from_tool *=
                        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI);
                }
                if touches_any(object, &sure_parts, &object_from_tool) {
                    why = Reject::CollisionAtGrasp;
                    continue;
                }
                let target = base_from_body * body_from_object * object_from_tool;
                // The roll samples already act as restarts: each is seeded
                // with the home pose, random restarts only for the first.
                let opts = IkOptions {
                    restarts: if roll == 0.0 && !swapped {
                        self.options.restarts
                    } else {
                        0
                    },
                    ..self.ik_opts(Task::Pose)
                };
                checks.set(checks.get() + 1);
                let sol = solver
                    .solve(&target, &seed, &opts)
                    .map_err(|_| Reject::NoIk)?;
                if !self.close_enough(&sol) {
                    continue;
                }
                (object_from_tool, sol.joints)
            } else {
                let (t, q, jaw) = self.grasp_4dof(
                    object,
                    (c, arm),
                    &mut solver,
                    &seed,
                    &(base_from_body * body_from_object),
                    checks,
                )?;
                grasp_c = jaw;
                (t, q)
            };
            match self.accept_grasp(
                object,
                arm,
                body_from_object,
                &mut solver,
                Solved {
                    object_from_tool,
                    joints: q,
                    candidate: grasp_c,
                    roll,
                    swapped,
                },
            ) {
                Ok(g) => return Ok(g),
                Err(Some(r)) => why = r,
                Err(None) => {}
            }
        }
        Err(why)
    }

    /// Whether the gripper's palm or fingers must touch the object at any
    /// tool pose `accept_grasp` takes for `object_from_tool`, so that the
    /// IK can be skipped. The FK tool is accepted within the position
    /// tolerance and the rotation tolerance of the asked pose, which moves
    /// a point at distance `r` from the tool origin by at most
    /// `position_tolerance + rotation_tolerance r`; each part, shrunk by
    /// that much (and 10 um for the collision test's single precision),
    /// that still meets the object meets it wherever the tool is accepted.
    pub fn gripper_surely_touches(
        &self,
        object: &ObjectModel,
        width: f64,
        object_from_tool: &Isometry3<f64>,
    ) -> bool {
        touches_any(object, &self.sure_parts(width), object_from_tool)
    }

    /// The palm and fingers at jaw opening `width` (tool frame), each
    /// shrunk by the slack of [`Planner::gripper_surely_touches`]; a part
    /// with nothing left is dropped.
    fn sure_parts(&self, width: f64) -> Vec<Capsule> {
        self.gripper
            .capsules_in_tool(width)
            .into_iter()
            .filter(|(part, _)| *part != GripperPart::Pad)
            .filter_map(|(_, cap)| {
                let reach = cap.a.coords.norm().max(cap.b.coords.norm());
                let slack = self.options.position_tolerance
                    + self.options.rotation_tolerance * reach
                    + 1e-5;
                let radius = cap.radius + self.options.margin - slack;
                (radius > 0.0).then_some(Capsule { radius, ..cap })
            })
            .collect()
    }

    /// The checks of a solved grasp (`Solved`) after its IK: the tool where
    /// asked by FK, no link in the keep-out box, only the pads touching the
    /// object at the grasp, a reachable pre-grasp clear of it. `Err(None)`:
    /// the solution missed its pose (the next roll may do); `Err(Some(r))`:
    /// refused for `r`.
    fn accept_grasp(
        &self,
        object: &ObjectModel,
        arm: usize,
        body_from_object: &Isometry3<f64>,
        solver: &mut IkSolver<'_>,
        solved: Solved,
    ) -> Result<ArmGrasp, Option<Reject>> {
        let Solved {
            object_from_tool,
            joints: q,
            candidate: grasp_c,
            roll,
            swapped,
        } = solved;
        let chain: &Chain = &self.platform.arms[arm];
        let dof = chain.dof();
        let body_from_base = self.platform.body_from_base[arm];
        let base_from_body = body_from_base.inverse();
        let mut frames = Frames::default();
        // verify by FK (independent of the solver's own report)
        chain.fk_into(&q, &mut frames);
        let body_from_tool = body_from_base * frames.base_from_tool();
        let want = body_from_object * object_from_tool;
        if (body_from_tool.translation.vector - want.translation.vector).norm()
            > self.options.position_tolerance
            || body_from_tool.rotation.angle_to(&want.rotation) > self.options.rotation_tolerance
        {
            return Err(None);
        }
        if self.platform.violates_keep_out(arm, &frames) {
            return Err(Some(Reject::KeepOut));
        }
        let c = &grasp_c;
        let caps_grasp = segment_capsules(
            &body_from_base,
            &frames,
            &self.gripper,
            c.width,
            self.options.link_radius,
        );
        // at the grasp only the pads may touch the object
        let parts = self.gripper.capsules_in_tool(c.width);
        let n_links = caps_grasp.len() - parts.len();
        let touches = caps_grasp.iter().enumerate().any(|(i, cap)| {
            let is_pad = i >= n_links && parts[i - n_links].0 == GripperPart::Pad;
            !is_pad
                && object
                    .shape
                    .intersects_capsule(body_from_object, cap, self.options.margin)
        });
        if touches {
            return Err(Some(Reject::CollisionAtGrasp));
        }
        // pre-grasp: backed off along -z, jaws open by the clearance
        let object_from_pre =
            object_from_tool * Isometry3::translation(0.0, 0.0, -self.gripper.approach_distance);
        let target = base_from_body * body_from_object * object_from_pre;
        // 4-DoF: the position fixes the approach, checked below.
        let task = if dof >= 6 { Task::Pose } else { Task::Position };
        let Ok(pre) = solver.solve(&target, &q, &self.ik_opts(task)) else {
            return Err(Some(Reject::NoApproach));
        };
        chain.fk_into(&pre.joints, &mut frames);
        let body_from_pre = body_from_base * frames.base_from_tool();
        let want = body_from_object * object_from_pre;
        let pos_err = (body_from_pre.translation.vector - want.translation.vector).norm();
        let z_err = (body_from_pre.rotation * Vector3::z()).angle(&(want.rotation * Vector3::z()));
        if pos_err > self.options.position_tolerance
            || z_err
                > self
                    .options
                    .axis_tolerance
                    .max(self.options.rotation_tolerance)
            || self.platform.violates_keep_out(arm, &frames)
        {
            return Err(Some(Reject::NoApproach));
        }
        let caps_pre = segment_capsules(
            &body_from_base,
            &frames,
            &self.gripper,
            (c.width + self.gripper.clearance).min(self.gripper.max_opening),
            self.options.link_radius,
        );
        if caps_pre.iter().any(|cap| {
            object
                .shape
                .intersects_capsule(body_from_object, cap, self.options.margin)
        }) {
            return Err(Some(Reject::CollisionAtApproach));
        }
        let single_epsilon = if dof >= 6 {
            object.single_epsilon[c.id]
        } else {
            quality::epsilon(&quality::primitive_wrenches(
                &c.contacts,
                &object.contact_model,
            ))
        };
        Ok(ArmGrasp {
            candidate: c.id,
            arm,
            roll,
            swapped,
            object_from_tool,
            joints: q,
            approach_joints: pre.joints,
            capsules_grasp: caps_grasp,
            capsules_approach: caps_pre,
            single_epsilon,
            contacts: c.contacts,
            width: c.width,
            jaw_tolerance: 0,
        })
    }

    /// One 4-DoF grasp of candidate `c` by `arm` with the object at
    /// `base_from_object` (the arm's base frame): the tool pose (object
    /// frame), the joints, and the candidate as the jaws touch it.
    fn grasp_4dof(
        &self,
        object: &ObjectModel,
        (c, arm): (&Candidate, usize),
        solver: &mut IkSolver<'_>,
        seed: &[f64],
        base_from_object: &Isometry3<f64>,
        checks: &std::cell::Cell<usize>,
    ) -> Result<(Isometry3<f64>, Vec<f64>, Candidate), Reject> {
        let chain: &Chain = &self.platform.arms[arm];
        let mut frames = Frames::default();
        // 4-DoF: position first; the arm then dictates the approach.
        // The jaws close along x' = the closing axis projected
        // perpendicular to that approach (J3 sets that roll). The
        // pads then touch where the line through the tool point
        // along x' meets the surface near the candidate's contacts;
        // those must still lie within the friction cones. Their
        // midpoint is where the tool point must be, and the approach
        // there differs a little: iterate to the fixed point (a few
        // steps; the midpoint moves millimetres), so that the pose
        // asked of the arm is one its four joints can reach.
        let object_from_base = base_from_object.inverse();
        let mut at = *c;
        let mut q_pos = seed.to_vec();
        let mut settled = None;
        let mut first = true;
        for _ in 0..6 {
            let p = base_from_object * at.center;
            let target_pos =
                Isometry3::from_parts(Translation3::from(p.coords), UnitQuaternion::identity());
            let opts = IkOptions {
                restarts: self.options.restarts,
                ..self.ik_opts(Task::Position)
            };
            checks.set(checks.get() + 1);
            // From the last answer; on the first step also from
            // starts whose first joint already faces the target
            // (a position solve from a start that faces away stalls
            // with that joint at its limit).
            let mut starts = vec![q_pos.clone()];
            if first {
                starts.extend(aimed_starts(chain, &q_pos, &p));
            }
            let mut sol = None;
            for st in &starts {
                let s = solver
                    .solve(&target_pos, st, &opts)
                    .map_err(|_| Reject::NoIk)?;
                if s.position_error <= self.options.position_tolerance {
                    sol = Some(s);
                    break;
                }
            }
            first = false;
            let sol = sol.ok_or(Reject::NoIk)?;
            chain.fk_into(&sol.joints, &mut frames);
            let z = object_from_base * (frames.base_from_tool().rotation * Vector3::z());
            if z.dot(&c.axis).abs() > self.options.axis_tolerance.sin() {
                return Err(Reject::ApproachAxis);
            }
            let x = (c.axis - z * z.dot(&c.axis)).normalize();
            let jaw = self.jaw_contacts(object, &at, &x).ok_or(Reject::JawLine)?;
            q_pos = sol.joints;
            let moved = (jaw.center - at.center).norm();
            at = Candidate {
                axis: c.axis,
                ..jaw
            };
            if moved < 0.2 * self.options.position_tolerance {
                settled = Some((z, x, jaw));
                break;
            }
        }
        let (z, x, jaw) = settled.ok_or(Reject::JawLine)?;
        let sol_joints = q_pos;
        let mut best: Option<(Isometry3<f64>, Vec<f64>, Candidate)> = None;
        for sign in [1.0, -1.0] {
            let xs = x * sign;
            let y = z.cross(&xs);
            let r = Rotation3::from_basis_unchecked(&[xs, y, z]);
            let object_from_tool = Isometry3::from_parts(
                Translation3::from(jaw.center.coords),
                UnitQuaternion::from_rotation_matrix(&r),
            );
            let target = base_from_object * object_from_tool;
            if let Ok(s) = solver.solve(&target, &sol_joints, &self.ik_opts(Task::Pose)) {
                if self.close_enough(&s) {
                    best = Some((object_from_tool, s.joints, jaw));
                    break;
                }
            }
        }
        best.ok_or(Reject::NoIk)
    }

    /// The contacts of a jaw line along unit `x` through the candidate's
    /// centre: rays from outside each candidate contact (one clearance
    /// beyond it) toward the centre; `None` when a ray misses, the width no
    /// longer fits, or a normal leaves the friction cone.
    pub(super) fn jaw_contacts(
        &self,
        object: &ObjectModel,
        c: &Candidate,
        x: &Vector3<f64>,
    ) -> Option<Candidate> {
        let x = if x.dot(&c.axis) < 0.0 { -x } else { *x };
        let back = c.width / 2.0 + self.gripper.clearance;
        let cos_cone = (1.0 / (1.0 + self.gripper.mu * self.gripper.mu)).sqrt();
        let start_a = c.center - x * back;
        let start_b = c.center + x * back;
        let (ta, na) = object.shape.first_hit(&start_a, &x, back)?;
        let (tb, nb) = object.shape.first_hit(&start_b, &-x, back)?;
        let pa = start_a + x * ta;
        let pb = start_b - x * tb;
        let width = (pb - pa).norm();
        let (na, nb) = (-na, -nb);
        if !self.gripper.fits(width) || na.dot(&x) < cos_cone || nb.dot(&-x) < cos_cone {
            return None;
        }
        Some(Candidate {
            width,
            center: nalgebra::center(&pa, &pb),
            axis: x,
            contacts: [
                ContactPoint {
                    point: pa.coords,
                    normal_in: na,
                },
                ContactPoint {
                    point: pb.coords,
                    normal_in: nb,
                },
            ],
            ..*c
        })
    }
}

/// Starts for a position solve toward `target` (base frame): `seed` with
/// its second joint swung each way by 0.8 rad and its first joint then
/// turned about its own axis so that the tool faces the target's azimuth
/// (within the limits). Empty for a chain of fewer than two joints.
fn aimed_starts(chain: &Chain, seed: &[f64], target: &Point3<f64>) -> Vec<Vec<f64>> {
    let limits = chain.limits(false);
    if seed.len() < 2 || limits.len() < 2 {
        return Vec::new();
    }
    let mut f = Frames::default();
    let mut out = Vec::new();
    for swing in [-0.8, 0.8] {
        let mut q = seed.to_vec();
        q[1] = (q[1] + swing).clamp(limits[1].0, limits[1].1);
        chain.fk_into(&q, &mut f);
        let (Some(a), Some(o)) = (f.axis_in_base.first(), f.origin_in_base.first()) else {
            return out;
        };
        if f.prismatic.first() == Some(&true) {
            return out;
        }
        let a = a.normalize();
        let flat = |v: Vector3<f64>| v - a * a.dot(&v);
        let u = flat(f.base_from_tool().translation.vector - o.coords);
        let w = flat(target.coords - o.coords);
        if u.norm() < 1e-6 || w.norm() < 1e-6 {
            continue;
        }
        let turn = a.dot(&u.cross(&w)).atan2(u.dot(&w));
        q[0] = (q[0] + turn).clamp(limits[0].0, limits[0].1);
        out.push(q);
    }
    out
}

/// Whether any of `parts` (tool frame) at `object_from_tool` meets the
/// object.
fn touches_any(object: &ObjectModel, parts: &[Capsule], object_from_tool: &Isometry3<f64>) -> bool {
    parts.iter().any(|cap| {
        object.shape.intersects_capsule(
            &Isometry3::identity(),
            &cap.transformed(object_from_tool),
            0.0,
        )
    })
}
