//! Arm-arm collision: each arm's links as capsules along its joint
//! origins, checked pairwise at given joints or at two grasps.

use super::*;

pub(super) fn segment_capsules(
    body_from_base: &Isometry3<f64>,
    frames: &Frames,
    gripper: &Gripper,
    opening: f64,
    link_radius: f64,
) -> Vec<Capsule> {
    let mut caps = Vec::new();
    let n = frames.base_from_link.len();
    let tool = body_from_base * frames.base_from_tool();
    // the gripper body begins behind the palm
    let palm_back =
        tool * Point3::new(0.0, 0.0, -gripper.finger_length - 2.0 * gripper.palm_radius);
    let mut prev: Option<Point3<f64>> = None;
    for (i, f) in frames.base_from_link.iter().enumerate() {
        let mut p = body_from_base * Point3::from(f.translation.vector);
        if i + 1 == n {
            p = palm_back;
        }
        if let Some(q) = prev {
            if (p - q).norm() > 1e-6 {
                caps.push(Capsule {
                    a: q,
                    b: p,
                    radius: link_radius,
                });
            }
        }
        prev = Some(p);
    }
    for (_, c) in gripper.capsules_in_tool(opening) {
        caps.push(c.transformed(&tool));
    }
    caps
}

impl Planner {
    /// Whether the two arms' links at joints `q` touch each other: their
    /// link capsules (the planner's link radius, from the base to the back
    /// of the palm) intersect, with no margin. The grippers are left out:
    /// two grippers on one object come close by design, and their shape
    /// depends on how far they are open. What the mission checks on every
    /// servo command and its safety monitor on every tick.
    pub fn links_collide_at(&self, q: [&[f64]; 2]) -> bool {
        self.links_within(q, 0.0)
    }

    /// Whether the two arms' links at joints `q` come within `margin` (m)
    /// of each other ([`Planner::links_collide_at`] with a clearance).
    pub fn links_within(&self, q: [&[f64]; 2], margin: f64) -> bool {
        let mut frames = Frames::default();
        let caps: Vec<Vec<Capsule>> = (0..2)
            .map(|arm| {
                self.platform.arms[arm].fk_into(q[arm], &mut frames);
                let mut c = segment_capsules(
                    &self.platform.body_from_base[arm],
                    &frames,
                    &self.gripper,
                    self.gripper.max_opening,
                    self.options.link_radius,
                );
                c.truncate(c.len() - self.gripper.capsules_in_tool(0.0).len());
                c
            })
            .collect();
        caps[0].iter().any(|x| {
            caps[1]
                .iter()
                .any(|y| collision::intersects_capsule_capsule(x, y, margin))
        })
    }

    /// Whether the two arm grasps collide with each other (grasp or approach).
    pub fn arms_collide(&self, a: &ArmGrasp, b: &ArmGrasp) -> bool {
        let m = self.options.margin;
        for (ca, cb) in [
            (&a.capsules_grasp, &b.capsules_grasp),
            (&a.capsules_approach, &b.capsules_approach),
        ] {
            for x in ca {
                for y in cb {
                    if collision::intersects_capsule_capsule(x, y, m) {
                        return true;
                    }
                }
            }
        }
        false
    }
}
