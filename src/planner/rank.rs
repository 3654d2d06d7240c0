//! The ranked list at a pose: feasible single grasps paired across the
//! arms, scored by Q1, gravity margin and balance, the re-check of the
//! current pair. Owns no feasibility rule (see `check`).

use super::*;
use crate::quality::hull::Depth;

/// A pair's score (module docs), its quality and load share, and the
/// normal of the wrench hull's facet nearest the origin (force closure).
#[derive(Debug, Clone, Copy)]
pub struct PairScore {
    /// The ranking score.
    pub score: f64,
    /// Q1, force closure and the gravity margin.
    pub quality: quality::Quality,
    /// Load sharing `(s, balance)`.
    pub share: (f64, f64),
    /// The nearest facet's unit normal, when in force closure.
    pub nearest_facet: Option<quality::Wrench>,
}

/// The score's weights (module docs): Q1 over this scale, the gravity
/// margin over the friction coefficient (capped at 1), the balance.
const Q1_SCALE: f64 = 0.1;
const MARGIN_WEIGHT: f64 = 0.5;
const BALANCE_WEIGHT: f64 = 0.5;

/// The weight of the jaw tolerance in the score: the weaker gripper's
/// [`Gripper::jaw_tolerance`] over its levels, times this.
const TOLERANCE_WEIGHT: f64 = 1.0;

/// The score's jaw-tolerance term of a pair (see [`TOLERANCE_WEIGHT`]).
fn tolerance_term(left: &ArmGrasp, right: &ArmGrasp) -> f64 {
    let levels = super::gripper::JAW_TOLERANCE_LEVELS as f64;
    TOLERANCE_WEIGHT * left.jaw_tolerance.min(right.jaw_tolerance) as f64 / levels
}

/// Load sharing of a pair about the centre of mass (gripper midpoints).
fn pair_share(object: &ObjectModel, left: &ArmGrasp, right: &ArmGrasp) -> (f64, f64) {
    let mid = |g: &ArmGrasp| (g.contacts[0].point + g.contacts[1].point) / 2.0;
    let com = Vector3::from(object.contact_model.center);
    quality::load_sharing(&mid(left), &mid(right), &com)
}

/// The running cut of a top-`n` ranking: the `n`-th best exact score seen
/// so far, shared by the workers. It only rises, and it never passes the
/// final `n`-th best, so a pair certainly below it is not in the top `n`.
/// With it, the nearest-facet normals of the latest exact scores: probes
/// that bound a similar pair's Q1 from above without a hull.
struct Cut {
    n: usize,
    probes: std::sync::RwLock<Vec<quality::Wrench>>,
    /// The best exact scores so far, best first, at most `n`.
    best: std::sync::Mutex<Vec<f64>>,
    bar: std::sync::atomic::AtomicU64,
}

/// Nearest-facet normals kept as probes.
const PROBES: usize = 8;

impl Cut {
    fn new(n: usize) -> Cut {
        Cut {
            n,
            probes: std::sync::RwLock::new(Vec::new()),
            best: std::sync::Mutex::new(Vec::new()),
            bar: std::sync::atomic::AtomicU64::new(f64::NEG_INFINITY.to_bits()),
        }
    }

    fn bar(&self) -> f64 {
        f64::from_bits(self.bar.load(std::sync::atomic::Ordering::Relaxed))
    }

    fn offer(&self, score: f64, normal: quality::Wrench) {
        if self.n == 0 {
            return;
        }
        {
            let mut probes = self.probes.write().unwrap_or_else(|e| e.into_inner());
            if probes.len() == PROBES {
                probes.remove(0);
            }
            probes.push(normal);
        }
        // A poisoned lock only means another worker panicked; the list is
        // still a valid set of scores.
        let mut best = self.best.lock().unwrap_or_else(|e| e.into_inner());
        let at = best.partition_point(|&b| b >= score);
        best.insert(at, score);
        best.truncate(self.n);
        if best.len() == self.n {
            if let Some(&kth) = best.last() {
                self.bar
                    .store(kth.to_bits(), std::sync::atomic::Ordering::Relaxed);
            }
        }
    }
}

impl Planner {
    /// Score and quality of a left/right pair (module docs).
    pub fn score_pair(
        &self,
        object: &ObjectModel,
        left: &ArmGrasp,
        right: &ArmGrasp,
        body_from_object: &Isometry3<f64>,
    ) -> (f64, quality::Quality, (f64, f64)) {
        // No bar excludes a pair: an unbounded query always scores.
        match self.score_pair_above(
            object,
            left,
            right,
            body_from_object,
            f64::NEG_INFINITY,
            &[],
        ) {
            Some(p) => (p.score, p.quality, p.share),
            None => (0.0, quality::Quality::NONE, pair_share(object, left, right)),
        }
    }

    /// [`Planner::score_pair`], unless the pair's score is certainly below
    /// `bar`: then `None`, found from an upper bound before the exact
    /// quality is done. The score is Q1 / 0.1 + 0.5 min(margin / mu, 1) +
    /// 0.5 balance + tolerance, so a Q1 below (bar - 0.5 - 0.5 balance -
    /// tolerance) 0.1 cannot reach the bar whatever the margin, and the
    /// hull query stops as soon as it has an upper bound on Q1 that low.
    pub fn score_pair_above(
        &self,
        object: &ObjectModel,
        left: &ArmGrasp,
        right: &ArmGrasp,
        body_from_object: &Isometry3<f64>,
        bar: f64,
        probes: &[quality::Wrench],
    ) -> Option<PairScore> {
        let contacts = [
            left.contacts[0],
            left.contacts[1],
            right.contacts[0],
            right.contacts[1],
        ];
        let model = &object.contact_model;
        let share = pair_share(object, left, right);
        let tolerance = tolerance_term(left, right);
        let best_rest = MARGIN_WEIGHT + BALANCE_WEIGHT * share.1 + tolerance;
        // Strictly below the bar: ties are scored exactly.
        let floor = (bar - best_rest) * Q1_SCALE - 1e-12;
        let w = quality::primitive_wrenches(&contacts, model);
        let (epsilon, normal) = match quality::hull::origin_depth_above(&w, floor, probes) {
            Depth::AtMost(_) => return None,
            Depth::Outside => {
                return Some(PairScore {
                    score: 0.0,
                    quality: quality::Quality::NONE,
                    share,
                    nearest_facet: None,
                })
            }
            Depth::Exact { depth, normal } => (depth, normal),
        };
        if epsilon / Q1_SCALE + best_rest < bar {
            return None;
        }
        let gravity_in_object = body_from_object.rotation.inverse() * -Vector3::z();
        let gravity_margin = quality::gravity_margin(&w, &gravity_in_object);
        let score = epsilon / Q1_SCALE
            + MARGIN_WEIGHT * (gravity_margin / model.mu.max(1e-9)).min(1.0)
            + BALANCE_WEIGHT * share.1
            + tolerance;
        let q = quality::Quality {
            force_closure: true,
            epsilon,
            gravity_margin,
        };
        Some(PairScore {
            score,
            quality: q,
            share,
            nearest_facet: Some(normal),
        })
    }

    /// One arm's feasible single grasps at `body_from_object`, as the
    /// pairing takes them: the best `pair_pool` by single-grasp Q1 (ties in
    /// candidate order); the count found goes to `stats`. A 6-DoF grasp's
    /// Q1 is its candidate's, known before
    /// any IK, so the candidates are checked best first, a chunk at a time,
    /// and the check stops once the pool is full: the same pool as checking
    /// them all and then sorting (`count_every_feasible` does that, for the
    /// counts). A 4-DoF grasp's Q1 is that of the jaws the arm lands, so
    /// every candidate is checked.
    pub(super) fn feasible_pool(
        &self,
        object: &ObjectModel,
        arm: usize,
        body_from_object: &Isometry3<f64>,
        stats: &mut PlanStats,
    ) -> Vec<ArmGrasp> {
        use rayon::prelude::*;
        let pool = self.options.pair_pool;
        let early = self.platform.arms[arm].dof() >= 6 && !self.options.count_every_feasible;
        let mut order: Vec<usize> = (0..object.candidates.len()).collect();
        if early {
            order.sort_by(|&a, &b| {
                let (ea, eb) = (
                    object.single_epsilon[object.candidates[a].id],
                    object.single_epsilon[object.candidates[b].id],
                );
                eb.total_cmp(&ea)
            });
        }
        let mut slot = Vec::new();
        let mut next = 0;
        while next < order.len() && !(early && slot.len() >= pool) {
            // A chunk of twice the grasps still wanted (at least 16), so
            // that both threads have work and little is checked past the
            // pool's end.
            let want = if early {
                (2 * (pool - slot.len())).max(16)
            } else {
                order.len()
            };
            let chunk = &order[next..(next + want).min(order.len())];
            next += chunk.len();
            let results: Vec<(Result<ArmGrasp, Reject>, usize)> = chunk
                .par_iter()
                .map(|&k| {
                    let n = std::cell::Cell::new(0);
                    let r = self.check_single_counted(
                        object,
                        &object.candidates[k],
                        arm,
                        body_from_object,
                        Start::default(),
                        &n,
                    );
                    (r, n.get())
                })
                .collect();
            stats.checked_candidates += chunk.len();
            for (r, n) in results {
                stats.feasibility_checks += n;
                match r {
                    Ok(g) => slot.push(g),
                    Err(why) => {
                        let name = serde_json::to_value(why)
                            .ok()
                            .and_then(|v| v.as_str().map(str::to_string))
                            .unwrap_or_default();
                        *stats.rejected.entry(name).or_insert(0) += 1;
                    }
                }
            }
        }
        *if arm == 0 {
            &mut stats.feasible_left
        } else {
            &mut stats.feasible_right
        } = slot.len();
        // Stable: the early stop's slot is in this order already.
        slot.sort_by(|a, b| b.single_epsilon.total_cmp(&a.single_epsilon));
        slot.truncate(pool);
        slot
    }

    /// Plan at `body_from_object`: feasible grasps per arm, pairs, ranking.
    pub fn plan(
        &self,
        object: &ObjectModel,
        body_from_object: &Isometry3<f64>,
        top: usize,
    ) -> (Vec<DualGrasp>, PlanStats) {
        self.plan_with_pool(object, body_from_object, top, self.options.quality_pool)
    }

    /// [`Planner::plan`] with `quality_pool` in place of the option's.
    pub fn plan_with_pool(
        &self,
        object: &ObjectModel,
        body_from_object: &Isometry3<f64>,
        top: usize,
        quality_pool: usize,
    ) -> (Vec<DualGrasp>, PlanStats) {
        use rayon::prelude::*;
        use std::time::Instant;
        let mut stats = PlanStats {
            candidates: object.candidates.len(),
            ..PlanStats::default()
        };
        let t0 = Instant::now();
        let mut per_arm: [Vec<ArmGrasp>; 2] = [Vec::new(), Vec::new()];
        for (arm, slot) in per_arm.iter_mut().enumerate() {
            *slot = self.feasible_pool(object, arm, body_from_object, &mut stats);
        }
        stats.feasibility_s = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        for v in &mut per_arm {
            v.par_iter_mut().for_each(|g| {
                g.jaw_tolerance = self
                    .gripper
                    .jaw_tolerance(&object.shape, &g.object_from_tool);
            });
        }
        let pairs: Vec<(usize, usize)> = (0..per_arm[0].len())
            .flat_map(|i| (0..per_arm[1].len()).map(move |j| (i, j)))
            .collect();
        stats.pairs = pairs.len();
        // Arm-arm collisions first (cheap), then the exact 6-D hull only for
        // the most promising pairs: ranked by the weaker gripper's own Q1
        // plus the balance term, the best `quality_pool` go through
        // `score_pair`.
        let mut free: Vec<(usize, usize, f64)> = pairs
            .par_iter()
            .filter_map(|&(i, j)| {
                let (l, r) = (&per_arm[0][i], &per_arm[1][j]);
                if l.candidate == r.candidate || self.arms_collide(l, r) {
                    return None;
                }
                let balance = pair_share(object, l, r).1;
                Some((
                    i,
                    j,
                    l.single_epsilon.min(r.single_epsilon) / Q1_SCALE
                        + BALANCE_WEIGHT * balance
                        + tolerance_term(l, r),
                ))
            })
            .collect();
        stats.collision_free_pairs = free.len();
        free.sort_by(|a, b| b.2.total_cmp(&a.2));
        let scored = self.score_pairs(object, &per_arm, free, body_from_object, top, quality_pool);
        stats.quality_evaluations = scored.len();
        stats.bounded_out = stats.collision_free_pairs - scored.len();
        let fc: Vec<_> = scored
            .into_iter()
            .filter(|x| x.2.quality.force_closure)
            .collect();
        stats.force_closure_pairs = fc.len();
        let out = fc
            .into_iter()
            .take(top)
            .enumerate()
            .map(|(k, (i, j, p))| DualGrasp {
                rank: k + 1,
                score: p.score,
                arms: [per_arm[0][i].clone(), per_arm[1][j].clone()],
                quality: p.quality,
                load_share: p.share,
            })
            .collect();
        stats.quality_s = t1.elapsed().as_secs_f64();
        stats.candidates_s = 0.0;
        (out, stats)
    }

    /// Score the collision-free pairs `free` (best by the heuristic first),
    /// best score first, equal scores in the heuristic's order. Every pair
    /// is ranked exactly (branch and bound on the top `top`, the most
    /// promising first so the cut rises early) or, with a pool, only the
    /// pool's best by the heuristic. Pairs bounded out are not returned.
    fn score_pairs(
        &self,
        object: &ObjectModel,
        per_arm: &[Vec<ArmGrasp>; 2],
        mut free: Vec<(usize, usize, f64)>,
        body_from_object: &Isometry3<f64>,
        top: usize,
        quality_pool: usize,
    ) -> Vec<(usize, usize, PairScore)> {
        use rayon::prelude::*;
        let cut = if quality_pool == 0 {
            Cut::new(top)
        } else {
            free.truncate(quality_pool.max(3 * top));
            Cut::new(0)
        };
        let mut scored: Vec<(usize, (usize, usize, PairScore))> = free
            .par_iter()
            .enumerate()
            .filter_map(|(at, &(i, j, _))| {
                let (l, r) = (&per_arm[0][i], &per_arm[1][j]);
                let bar = cut.bar();
                let probes = cut
                    .probes
                    .read()
                    .map_or_else(|e| e.into_inner().clone(), |p| p.clone());
                let p = self.score_pair_above(object, l, r, body_from_object, bar, &probes)?;
                if let (true, Some(n)) = (p.quality.force_closure, p.nearest_facet) {
                    cut.offer(p.score, n);
                }
                Some((at, (i, j, p)))
            })
            .collect();
        scored.sort_by(|a, b| b.1 .2.score.total_cmp(&a.1 .2.score).then(a.0.cmp(&b.0)));
        scored.into_iter().map(|x| x.1).collect()
    }

    /// Is this dual grasp still feasible at a new object pose? Re-runs both
    /// arms' checks seeded with the current joints (warm start) and the
    /// arm-arm test; the candidates and quality do not depend on the pose
    /// and are reused.
    pub fn still_feasible(
        &self,
        object: &ObjectModel,
        grasp: &DualGrasp,
        body_from_object: &Isometry3<f64>,
    ) -> Option<[ArmGrasp; 2]> {
        let mut out = Vec::with_capacity(2);
        for g in &grasp.arms {
            let c = &object.candidates[g.candidate];
            let only = Some((g.roll, g.swapped));
            let n = std::cell::Cell::new(0);
            out.push(
                self.check_single_counted(
                    object,
                    c,
                    g.arm,
                    body_from_object,
                    Start {
                        seed: Some(&g.joints),
                        only,
                    },
                    &n,
                )
                .ok()?,
            );
        }
        for (g, now) in grasp.arms.iter().zip(out.iter_mut()) {
            now.jaw_tolerance = g.jaw_tolerance;
        }
        let (l, r) = (out[0].clone(), out[1].clone());
        if self.arms_collide(&l, &r) {
            return None;
        }
        Some([l, r])
    }
}
