//! The ranked list at a pose: feasible single grasps paired across the
//! arms, scored by Q1, gravity margin and balance, the re-check of the
//! current pair. Owns no feasibility rule (see `check`).

use super::*;

/// (left index, right index, score, quality, load share) of a pair.
pub(super) type ScoredPair = (usize, usize, f64, quality::Quality, (f64, f64));

impl Planner {
    /// Score and quality of a left/right pair (module docs).
    pub fn score_pair(
        &self,
        object: &ObjectModel,
        left: &ArmGrasp,
        right: &ArmGrasp,
        body_from_object: &Isometry3<f64>,
    ) -> (f64, quality::Quality, (f64, f64)) {
        let contacts = [
            left.contacts[0],
            left.contacts[1],
            right.contacts[0],
            right.contacts[1],
        ];
        let gravity_in_object = body_from_object.rotation.inverse() * -Vector3::z();
        let q = quality::evaluate(&contacts, &object.contact_model, &gravity_in_object);
        let com = Vector3::from(object.contact_model.center);
        let mid = |g: &ArmGrasp| (g.contacts[0].point + g.contacts[1].point) / 2.0;
        let share = quality::load_sharing(&mid(left), &mid(right), &com);
        let score = if q.force_closure {
            q.epsilon / 0.1
                + 0.5 * (q.gravity_margin / object.contact_model.mu.max(1e-9)).min(1.0)
                + 0.5 * share.1
        } else {
            0.0
        };
        (score, q, share)
    }

    /// Plan at `body_from_object`: feasible grasps per arm, pairs, ranking.
    pub fn plan(
        &self,
        object: &ObjectModel,
        body_from_object: &Isometry3<f64>,
        top: usize,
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
            let results: Vec<(Result<ArmGrasp, Reject>, usize)> = object
                .candidates
                .par_iter()
                .map(|c| {
                    let n = std::cell::Cell::new(0);
                    let r = self.check_single_counted(
                        object,
                        c,
                        arm,
                        body_from_object,
                        Start::default(),
                        &n,
                    );
                    (r, n.get())
                })
                .collect();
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
        stats.feasible_left = per_arm[0].len();
        stats.feasible_right = per_arm[1].len();
        stats.feasibility_s = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        for v in &mut per_arm {
            v.sort_by(|a, b| b.single_epsilon.total_cmp(&a.single_epsilon));
            v.truncate(self.options.pair_pool);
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
                let mid = |g: &ArmGrasp| (g.contacts[0].point + g.contacts[1].point) / 2.0;
                let com = Vector3::from(object.contact_model.center);
                let balance = quality::load_sharing(&mid(l), &mid(r), &com).1;
                Some((
                    i,
                    j,
                    l.single_epsilon.min(r.single_epsilon) / 0.1 + 0.5 * balance,
                ))
            })
            .collect();
        stats.collision_free_pairs = free.len();
        free.sort_by(|a, b| b.2.total_cmp(&a.2));
        free.truncate(self.options.quality_pool.max(3 * top));
        let scored: Vec<ScoredPair> = free
            .par_iter()
            .map(|&(i, j, _)| {
                let (l, r) = (&per_arm[0][i], &per_arm[1][j]);
                let (s, q, share) = self.score_pair(object, l, r, body_from_object);
                (i, j, s, q, share)
            })
            .collect();
        stats.quality_evaluations = scored.len();
        let mut fc: Vec<_> = scored.into_iter().filter(|x| x.3.force_closure).collect();
        stats.force_closure_pairs = fc.len();
        fc.sort_by(|a, b| b.2.total_cmp(&a.2));
        let out = fc
            .into_iter()
            .take(top)
            .enumerate()
            .map(|(k, (i, j, score, q, share))| DualGrasp {
                rank: k + 1,
                score,
                arms: [per_arm[0][i].clone(), per_arm[1][j].clone()],
                quality: q,
                load_share: share,
            })
            .collect();
        stats.quality_s = t1.elapsed().as_secs_f64();
        stats.candidates_s = 0.0;
        (out, stats)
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
        let (l, r) = (out[0].clone(), out[1].clone());
        if self.arms_collide(&l, &r) {
            return None;
        }
        Some([l, r])
    }
}
