//! Damped-least-squares inverse kinematics (paper eqs. 7-9) with task
//! weights, joint limits at every step, adaptive damping near
//! singularities, warm start and random restarts.
//!
//! Owns: [`Task`], [`IkOptions`], [`IkSolution`], [`IkSolver`], the rotation
//! vector error. Does not own: the chain or its FK (`chain.rs`), collision.
//!
//! One iteration: FK, task error `e` and task Jacobian `J` (rows scaled by
//! the task weights `W`), then
//! `dq = (J^T W^2 J + lambda^2 I)^-1 J^T W^2 e` (eq. 9 with the `J^T` the
//! paper leaves out), scaled so that no joint moves more than `max_step`,
//! and `q <- clamp(q + dq, limits)`. The position error is clamped to
//! `max_position_error` and the rotation error to `max_rotation_error`
//! before the step (so far targets are approached along a straight line).
//! Damping: `lambda^2 = lambda0^2 + lambda_singular^2 (1 - w/w0)^2` when the
//! manipulability `w` of the task Jacobian is below `w0`, else `lambda0^2`.

use nalgebra::{Isometry3, Vector3};

use super::chain::{cholesky_in_place, cholesky_solve, Chain, Frames};
use super::KinematicsError;

/// Which rows of the pose error the solver drives to zero.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Task {
    /// Position and orientation (6 rows).
    Pose,
    /// Position only (3 rows); orientation free.
    Position,
    /// Position and approach direction (tool +z), 5 rows: rotation about
    /// the approach axis is free.
    Direction,
}

impl Task {
    /// Name as used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Task::Pose => "pose",
            Task::Position => "position",
            Task::Direction => "direction",
        }
    }

    /// Parse a command-line name.
    pub fn from_name(s: &str) -> Option<Task> {
        match s {
            "pose" => Some(Task::Pose),
            "position" => Some(Task::Position),
            "direction" => Some(Task::Direction),
            _ => None,
        }
    }
}

/// Solver settings. Lengths in metres, angles in radians.
#[derive(Debug, Clone, PartialEq)]
pub struct IkOptions {
    /// The task.
    pub task: Task,
    /// Row weights (x, y, z, rx, ry, rz); a zero weight drops the row. For
    /// [`Task::Direction`] the two rotation rows use weights rx and ry.
    pub weights: [f64; 6],
    /// Iterations per start.
    pub max_iterations: usize,
    /// Base damping lambda0.
    pub lambda: f64,
    /// Error-dependent damping c: adds `c |e|^2 / 2` to lambda^2 (Sugihara).
    pub error_damping: f64,
    /// A start is abandoned when its error has not shrunk by 10 %
    /// over this many iterations (0: never).
    pub stall_window: usize,
    /// Extra damping reached at a singularity.
    pub lambda_singular: f64,
    /// Manipulability below which the extra damping starts (w0).
    pub singular_threshold: f64,
    /// Largest joint change per iteration (rad or m).
    pub max_step: f64,
    /// Position error clamp per iteration.
    pub max_position_error: f64,
    /// Rotation error clamp per iteration.
    pub max_rotation_error: f64,
    /// Success: position error below this (m).
    pub position_tolerance: f64,
    /// Success: rotation error below this (rad).
    pub rotation_tolerance: f64,
    /// Random restarts after the first start fails.
    pub restarts: usize,
    /// Seed of the restart generator (deterministic).
    pub rng_seed: u64,
}

impl Default for IkOptions {
    fn default() -> Self {
        IkOptions {
            task: Task::Pose,
            weights: [1.0; 6],
            max_iterations: 100,
            lambda: 0.001,
            error_damping: 1.0,
            lambda_singular: 0.02,
            stall_window: 10,
            singular_threshold: 1e-3,
            max_step: 0.5,
            max_position_error: 0.1,
            max_rotation_error: 0.5,
            position_tolerance: 1e-4,
            rotation_tolerance: 1e-3,
            restarts: 0,
            rng_seed: 1,
        }
    }
}

/// What a solve returns.
#[derive(Debug, Clone, PartialEq)]
pub struct IkSolution {
    /// Joint values (within limits).
    pub joints: Vec<f64>,
    /// Position error (m) on the task's position rows.
    pub position_error: f64,
    /// Rotation error (rad) on the task's rotation rows.
    pub rotation_error: f64,
    /// Iterations over all starts.
    pub iterations: usize,
    /// Starts used (1 + restarts tried).
    pub starts: usize,
    /// Whether both tolerances were met.
    pub converged: bool,
}

/// Rotation vector (axis * angle, angle in [0, pi]) of the rotation that
/// takes `from` to `to`: `log(R_to R_from^T)`.
pub fn rotation_error(
    to: &nalgebra::UnitQuaternion<f64>,
    from: &nalgebra::UnitQuaternion<f64>,
) -> Vector3<f64> {
    let d = to * from.inverse();
    let (w, v) = (d.w, d.imag());
    let (w, v) = if w < 0.0 { (-w, -v) } else { (w, v) };
    let s = v.norm();
    if s < 1e-12 {
        return v * 2.0;
    }
    v * (2.0 * s.atan2(w) / s)
}

pub use crate::rng::SplitMix64;

/// Reusable IK workspace for one chain (no allocation per iteration).
#[derive(Debug, Clone)]
pub struct IkSolver<'a> {
    chain: &'a Chain,
    limits: Vec<(f64, f64)>,
    sample_limits: Vec<(f64, f64)>,
    frames: Frames,
    rows: Vec<[f64; 6]>,
    jac: Vec<[f64; 6]>,
    a: Vec<f64>,
    b: Vec<f64>,
    err: Vec<f64>,
    task_jac: Vec<f64>,
    locked: Vec<bool>,
}

struct Eval {
    pos: f64,
    rot: f64,
}

impl<'a> IkSolver<'a> {
    /// A solver for `chain`.
    pub fn new(chain: &'a Chain) -> Self {
        let n = chain.dof();
        IkSolver {
            chain,
            limits: chain.limits(false),
            sample_limits: chain.limits(true),
            frames: Frames::default(),
            rows: Vec::with_capacity(6),
            jac: Vec::with_capacity(n),
            a: vec![0.0; n * n],
            b: vec![0.0; n],
            err: Vec::with_capacity(6),
            task_jac: Vec::with_capacity(6 * n),
            locked: vec![false; n],
        }
    }

    /// The chain.
    pub fn chain(&self) -> &Chain {
        self.chain
    }

    /// Solve for `base_from_tool_target` starting at `seed` (warm start),
    /// then from up to `opts.restarts` random joint vectors within limits.
    /// Returns the first converged answer, else the best one found.
    pub fn solve(
        &mut self,
        base_from_tool_target: &Isometry3<f64>,
        seed: &[f64],
        opts: &IkOptions,
    ) -> Result<IkSolution, KinematicsError> {
        self.chain.check_joints(seed)?;
        let t = base_from_tool_target;
        if !(t.translation.vector.iter().all(|v| v.is_finite())
            && t.rotation.coords.iter().all(|v| v.is_finite()))
        {
            return Err(KinematicsError::NotFinite("IK target".into()));
        }
        let mut rng = SplitMix64::new(opts.rng_seed);
        let mut best: Option<IkSolution> = None;
        let mut total = 0;
        let mut q = seed.to_vec();
        for start in 0..=opts.restarts {
            if start > 0 {
                q = rng.joints(&self.sample_limits);
            }
            let (it, ev, ok) = self.run(t, &mut q, opts);
            total += it;
            let cand = IkSolution {
                joints: q.clone(),
                position_error: ev.pos,
                rotation_error: ev.rot,
                iterations: total,
                starts: start + 1,
                converged: ok,
            };
            let better = match &best {
                None => true,
                Some(b) => {
                    ok || cand.position_error + 0.1 * cand.rotation_error
                        < b.position_error + 0.1 * b.rotation_error
                }
            };
            if better {
                best = Some(cand);
            }
            if ok {
                break;
            }
        }
        let mut sol = best.ok_or_else(|| KinematicsError::NotFinite("IK".into()))?;
        sol.iterations = total;
        Ok(sol)
    }

    /// Task error and Jacobian rows at the current FK; returns the errors.
    fn task(&mut self, target: &Isometry3<f64>, opts: &IkOptions) -> Eval {
        let tool = self.frames.base_from_tool();
        let ep = target.translation.vector - tool.translation.vector;
        self.err.clear();
        self.rows.clear();
        let w = &opts.weights;
        let push = |err: &mut Vec<f64>, rows: &mut Vec<[f64; 6]>, e: f64, dir: [f64; 6]| {
            err.push(e);
            rows.push(dir);
        };
        let mut pos2 = 0.0;
        for k in 0..3 {
            if w[k] != 0.0 {
                pos2 += ep[k] * ep[k];
                let mut d = [0.0; 6];
                d[k] = w[k];
                push(&mut self.err, &mut self.rows, ep[k] * w[k], d);
            }
        }
        let mut rot2 = 0.0;
        match opts.task {
            Task::Position => {}
            Task::Pose => {
                let er = rotation_error(&target.rotation, &tool.rotation);
                for k in 0..3 {
                    if w[3 + k] != 0.0 {
                        rot2 += er[k] * er[k];
                        let mut d = [0.0; 6];
                        d[3 + k] = w[3 + k];
                        push(&mut self.err, &mut self.rows, er[k] * w[3 + k], d);
                    }
                }
            }
            Task::Direction => {
                let a = tool.rotation * Vector3::z();
                let at = target.rotation * Vector3::z();
                let c = a.cross(&at);
                let s = c.norm();
                let cosv = a.dot(&at);
                let ang = s.atan2(cosv);
                let tx = tool.rotation * Vector3::x();
                let ty = tool.rotation * Vector3::y();
                let omega = if s > 1e-12 {
                    c * (ang / s)
                } else if cosv < 0.0 {
                    tx * std::f64::consts::PI
                } else {
                    Vector3::zeros()
                };
                rot2 = ang * ang;
                for (k, ax) in [(3, tx), (4, ty)] {
                    if w[k] != 0.0 {
                        let d = [0.0, 0.0, 0.0, ax.x * w[k], ax.y * w[k], ax.z * w[k]];
                        push(&mut self.err, &mut self.rows, omega.dot(&ax) * w[k], d);
                    }
                }
            }
        }
        Eval {
            pos: pos2.sqrt(),
            rot: rot2.sqrt(),
        }
    }

    /// One start: iterate in place; returns (iterations, errors, converged).
    fn run(
        &mut self,
        target: &Isometry3<f64>,
        q: &mut [f64],
        opts: &IkOptions,
    ) -> (usize, Eval, bool) {
        let n = q.len();
        let mut it = 0;
        let mut window_err = f64::INFINITY;
        loop {
            self.chain.fk_into(q, &mut self.frames);
            self.jac.clear();
            let f = &self.frames;
            let p_tool = f.base_from_tool().translation.vector;
            for ((z, o), &pr) in f
                .axis_in_base
                .iter()
                .zip(&f.origin_in_base)
                .zip(&f.prismatic)
            {
                if pr {
                    self.jac.push([z.x, z.y, z.z, 0.0, 0.0, 0.0]);
                } else {
                    let v = z.cross(&(p_tool - o.coords));
                    self.jac.push([v.x, v.y, v.z, z.x, z.y, z.z]);
                }
            }
            let ev = self.task(target, opts);
            let ok = ev.pos < opts.position_tolerance && ev.rot < opts.rotation_tolerance;
            if ok || it >= opts.max_iterations {
                return (it, ev, ok);
            }
            if opts.stall_window > 0 && it % opts.stall_window == 0 {
                let e = ev.pos + 0.1 * ev.rot;
                if e > 0.9 * window_err {
                    return (it, ev, false);
                }
                window_err = e;
            }
            it += 1;
            // error clamping (position rows first, then rotation rows)
            let m = self.rows.len();
            let pscale = if ev.pos > opts.max_position_error {
                opts.max_position_error / ev.pos
            } else {
                1.0
            };
            let rscale = if ev.rot > opts.max_rotation_error {
                opts.max_rotation_error / ev.rot
            } else {
                1.0
            };
            // task Jacobian rows: row r = dir_r . column
            self.task_jac.clear();
            for r in 0..m {
                let d = &self.rows[r];
                for c in &self.jac {
                    self.task_jac.push((0..6).map(|k| d[k] * c[k]).sum());
                }
                let is_pos = d[3] == 0.0 && d[4] == 0.0 && d[5] == 0.0;
                self.err[r] *= if is_pos { pscale } else { rscale };
            }
            // damping
            let mut lam2 = opts.lambda * opts.lambda;
            if opts.lambda_singular > 0.0 {
                let wm = manip_rows(&self.task_jac, m, n);
                if wm < opts.singular_threshold {
                    let k = 1.0 - wm / opts.singular_threshold;
                    lam2 += opts.lambda_singular * opts.lambda_singular * k * k;
                }
            }
            // error-dependent damping (Sugihara): lambda^2 += c * |e|^2 / 2
            let e2: f64 = self.err.iter().map(|v| v * v).sum();
            lam2 += opts.error_damping * 0.5 * e2;
            // joint-limit active set: a joint at a limit whose step pushes
            // outward is locked (its column removed) and the step re-solved
            self.locked.clear();
            self.locked.resize(n, false);
            for _pass in 0..=n {
                self.normal_step(m, n, lam2);
                if cholesky_in_place(&mut self.a, n).is_none() {
                    return (it, ev, false);
                }
                cholesky_solve(&self.a, n, &mut self.b);
                let mut changed = false;
                for (i, &qi) in q.iter().enumerate() {
                    let (lo, hi) = self.limits[i];
                    if !self.locked[i]
                        && ((qi <= lo && self.b[i] < 0.0) || (qi >= hi && self.b[i] > 0.0))
                    {
                        self.locked[i] = true;
                        changed = true;
                    }
                }
                if !changed {
                    break;
                }
            }
            let big = self.b.iter().fold(0.0f64, |acc, v| acc.max(v.abs()));
            if big < 1e-14 {
                return (it, ev, false);
            }
            let s = if big > opts.max_step {
                opts.max_step / big
            } else {
                1.0
            };
            for (i, qi) in q.iter_mut().enumerate() {
                let (lo, hi) = self.limits[i];
                *qi = (*qi + s * self.b[i]).clamp(lo, hi);
            }
        }
    }

    /// Fill `a = J^T J + lam2 I` and `b = J^T e`, leaving locked joints out.
    fn normal_step(&mut self, m: usize, n: usize, lam2: f64) {
        for i in 0..n {
            for j in 0..=i {
                let mut s = 0.0;
                if !self.locked[i] && !self.locked[j] {
                    for r in 0..m {
                        s += self.task_jac[r * n + i] * self.task_jac[r * n + j];
                    }
                }
                self.a[i * n + j] = s;
                self.a[j * n + i] = s;
            }
            self.a[i * n + i] += lam2.max(1e-300) + if self.locked[i] { 1.0 } else { 0.0 };
            self.b[i] = if self.locked[i] {
                0.0
            } else {
                (0..m).map(|r| self.task_jac[r * n + i] * self.err[r]).sum()
            };
        }
    }
}

/// Manipulability of an m x n row-major task Jacobian (the rule of
/// [`manipulability`](super::chain::manipulability), without allocating).
fn manip_rows(tj: &[f64], m: usize, n: usize) -> f64 {
    let mut use_col = [0usize; 16];
    let mut k = 0;
    if n > 16 || m > 6 {
        return 1.0;
    }
    for c in 0..n {
        if (0..m).map(|r| tj[r * n + c] * tj[r * n + c]).sum::<f64>() > 1e-18 {
            use_col[k] = c;
            k += 1;
        }
    }
    let cols = &use_col[..k];
    let d = m.min(k);
    if d == 0 {
        return 0.0;
    }
    let mut a = [0.0; 36];
    for i in 0..d {
        for j in 0..d {
            a[i * d + j] = if m <= k {
                cols.iter().map(|&c| tj[i * n + c] * tj[j * n + c]).sum()
            } else {
                (0..m)
                    .map(|r| tj[r * n + cols[i]] * tj[r * n + cols[j]])
                    .sum()
            };
        }
    }
    match cholesky_in_place(&mut a[..d * d], d) {
        Some(()) => (0..d).map(|i| a[i * d + i]).product::<f64>().abs(),
        None => 0.0,
    }
}

/// Convenience: solve once with a throw-away solver.
pub fn solve(
    chain: &Chain,
    base_from_tool_target: &Isometry3<f64>,
    seed: &[f64],
    opts: &IkOptions,
) -> Result<IkSolution, KinematicsError> {
    IkSolver::new(chain).solve(base_from_tool_target, seed, opts)
}
