//! A TF tree from a recording's `/tf_static` and `/tf` messages: any chain
//! of frames, static or time-stamped, resolved between two frames at a
//! time (dynamic edges interpolated, linear + SLERP, by
//! [`tum::interpolate`]).
//!
//! Owns the frame graph and lookups. Does not own reading the bag (the
//! caller hands it the messages, or [`TfTree::from_bag`] reads the two
//! topics) nor choosing which frames a tool needs (`pose-replay` does).
//! A `TransformStamped` with `header.frame_id = P` and `child_frame_id = C`
//! is `P_from_C`; each frame has at most one parent (the first one a
//! message names wins, as tf2 warns and keeps the old one).

use std::collections::{BTreeMap, BTreeSet};

use nalgebra::Isometry3;

use super::msgs::{TfMessage, TransformStamped};
use super::tum::{self, TumPose};
use super::{Bag, RecordingError};

/// One edge, `parent_from_child`.
#[derive(Debug, Clone)]
enum Edge {
    Static(Isometry3<f64>),
    /// Time-sorted samples (seconds).
    Dynamic(Vec<TumPose>),
}

/// The frames of a recording and how they hang together.
#[derive(Debug, Clone, Default)]
pub struct TfTree {
    /// child -> (parent, edge)
    edges: BTreeMap<String, (String, Edge)>,
}

impl TfTree {
    /// Reads `static_topic` and `dynamic_topic` of `bag`; a topic that is
    /// not in the bag adds nothing.
    pub fn from_bag(
        bag: &Bag,
        static_topic: &str,
        dynamic_topic: &str,
    ) -> Result<TfTree, RecordingError> {
        let mut tree = TfTree::default();
        let has = |t: &str| bag.topics().iter().any(|i| i.topic == t);
        for (topic, is_static) in [(static_topic, true), (dynamic_topic, false)] {
            if !has(topic) {
                continue;
            }
            for m in bag.read::<TfMessage>(topic)? {
                for tf in m?.msg.transforms {
                    tree.add(&tf, is_static);
                }
            }
        }
        tree.sort();
        Ok(tree)
    }

    /// Adds one transform (call [`TfTree::sort`] after adding dynamic ones
    /// out of order). A transform that is not finite is skipped, and so is
    /// one that would give its child a second parent.
    pub fn add(&mut self, tf: &TransformStamped, is_static: bool) {
        let (parent, child) = (
            tf.header.frame_id.trim_start_matches('/'),
            tf.child_frame_id.trim_start_matches('/'),
        );
        let Some(pose) = tf.transform.to_isometry() else {
            return;
        };
        if parent == child || parent.is_empty() || child.is_empty() {
            return;
        }
        match self.edges.get_mut(child) {
            Some((p, _)) if p != parent => {}
            Some((_, Edge::Dynamic(v))) if !is_static => v.push(TumPose {
                t: tf.header.stamp.to_secs(),
                pose,
            }),
            Some((_, e)) if is_static => *e = Edge::Static(pose),
            Some(_) => {}
            None => {
                // A parent that is a descendant of the child would close a
                // cycle: refused like a second parent.
                if self.is_ancestor(child, parent) {
                    return;
                }
                let edge = if is_static {
                    Edge::Static(pose)
                } else {
                    Edge::Dynamic(vec![TumPose {
                        t: tf.header.stamp.to_secs(),
                        pose,
                    }])
                };
                self.edges
                    .insert(child.to_string(), (parent.to_string(), edge));
            }
        }
    }

    /// Sorts the dynamic samples by time, dropping repeated stamps.
    pub fn sort(&mut self) {
        for (_, e) in self.edges.values_mut() {
            if let Edge::Dynamic(v) = e {
                v.sort_by(|a, b| a.t.total_cmp(&b.t));
                v.dedup_by(|b, a| b.t == a.t);
            }
        }
    }

    /// True when `a` is `b` or one of its ancestors (`b` hangs from `a`).
    pub fn is_ancestor(&self, a: &str, b: &str) -> bool {
        let mut f = b;
        for _ in 0..=self.edges.len() {
            if f == a {
                return true;
            }
            match self.edges.get(f) {
                Some((p, _)) => f = p,
                None => return false,
            }
        }
        false
    }

    /// Every frame named.
    pub fn frames(&self) -> BTreeSet<String> {
        let mut s = BTreeSet::new();
        for (c, (p, _)) in &self.edges {
            s.insert(c.clone());
            s.insert(p.clone());
        }
        s
    }

    /// The parent of `frame`, if it has one.
    pub fn parent(&self, frame: &str) -> Option<&str> {
        self.edges.get(frame).map(|(p, _)| p.as_str())
    }

    /// The root of the tree `frame` hangs in (itself when it has no parent).
    pub fn root_of<'a>(&'a self, frame: &'a str) -> &'a str {
        let mut f = frame;
        for _ in 0..=self.edges.len() {
            match self.edges.get(f) {
                Some((p, _)) => f = p,
                None => break,
            }
        }
        f
    }

    /// Whether every edge between `a` and `b` is static (then a lookup does
    /// not depend on time); `None` when they are not connected.
    pub fn is_static_between(&self, a: &str, b: &str) -> Option<bool> {
        let (pa, pb) = (self.chain(a), self.chain(b));
        let common = pa.iter().find(|f| pb.contains(f))?;
        let edges_static = |chain: &[String]| {
            chain
                .iter()
                .take_while(|f| *f != common)
                .all(|f| matches!(self.edges.get(f.as_str()), Some((_, Edge::Static(_)))))
        };
        Some(edges_static(&pa) && edges_static(&pb))
    }

    /// The frames from `a` to `b`: up from `a` to their nearest common
    /// ancestor, then down to `b`; `None` when they are not connected.
    pub fn path(&self, a: &str, b: &str) -> Option<Vec<String>> {
        let (pa, pb) = (self.chain(a), self.chain(b));
        let common = pa.iter().position(|f| pb.contains(f))?;
        let down = pb.iter().position(|f| *f == pa[common])?;
        let mut out: Vec<String> = pa[..=common].to_vec();
        out.extend(pb[..down].iter().rev().cloned());
        Some(out)
    }

    /// The stamps (s) of `frame`'s own time-stamped edge to its parent:
    /// when the node publishing it (a motion-capture node's TF) sampled
    /// it. Empty for a static edge or a frame without a parent.
    pub fn stamps(&self, frame: &str) -> Vec<f64> {
        match self.edges.get(frame.trim_start_matches('/')) {
            Some((_, Edge::Dynamic(v))) => v.iter().map(|p| p.t).collect(),
            _ => Vec::new(),
        }
    }

    /// `frame`, its parent, its grandparent, ... up to the root.
    fn chain(&self, frame: &str) -> Vec<String> {
        let mut out = vec![frame.to_string()];
        let mut f = frame;
        for _ in 0..self.edges.len() {
            match self.edges.get(f) {
                Some((p, _)) => {
                    out.push(p.clone());
                    f = p;
                }
                None => break,
            }
        }
        out
    }

    /// `ancestor_from_frame` at `t` along the chain, or `None` when a
    /// dynamic edge has no sample pair within `max_gap` around `t`.
    fn up_to(&self, frame: &str, ancestor: &str, t: f64, max_gap: f64) -> Option<Isometry3<f64>> {
        let mut pose = Isometry3::identity();
        let mut f = frame;
        for _ in 0..=self.edges.len() {
            if f == ancestor {
                return Some(pose);
            }
            let (p, e) = self.edges.get(f)?;
            let parent_from_f = match e {
                Edge::Static(x) => *x,
                Edge::Dynamic(v) => tum::interpolate(v, t, max_gap)?,
            };
            pose = parent_from_f * pose;
            f = p;
        }
        None
    }

    /// `target_from_source` at time `t` (s), through their nearest common
    /// ancestor; dynamic edges interpolated between samples at most
    /// `max_gap` apart. `None` when the frames are not connected or a
    /// dynamic edge has no sample around `t`.
    pub fn lookup(
        &self,
        target: &str,
        source: &str,
        t: f64,
        max_gap: f64,
    ) -> Option<Isometry3<f64>> {
        let (pt, ps) = (self.chain(target), self.chain(source));
        let common = pt.iter().find(|f| ps.contains(f))?;
        let c_from_target = self.up_to(target, common, t, max_gap)?;
        let c_from_source = self.up_to(source, common, t, max_gap)?;
        Some(c_from_target.inverse() * c_from_source)
    }
}
