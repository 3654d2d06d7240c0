//! URDF arm descriptions (parsed by urdf-rs) turned into a [`Chain`].
//!
//! Owns: the URDF-to-chain rules: one root link, a serial path of joints
//! (revolute, continuous, prismatic, fixed), limits, cycle / missing-parent /
//! branching checks. Does not own: reading files (`model_file.rs`), FK.
//!
//! URDF joint semantics match the offset chain of ARMS.md exactly:
//! `child = parent * origin(xyz, rpy) * motion(axis, q)`, with
//! `R(rpy) = Rz(yaw) Ry(pitch) Rx(roll)`. The root link is the base frame;
//! the last link of the path is the tool.

use std::collections::{HashMap, HashSet};

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use super::chain::{Chain, JointKind, Link};
use super::KinematicsError;

/// The deepest element nesting a URDF may have: a robot, its links and
/// joints, their visuals and geometry are 5 deep. The XML reader recurses
/// per level, so a deeper file is refused before it overflows the stack.
pub const MAX_XML_DEPTH: usize = 64;

/// Checks the XML outline before it is parsed: the root element is
/// `<robot>` and no element nests deeper than [`MAX_XML_DEPTH`].
fn xml_outline(text: &str) -> Result<(), String> {
    let b = text.as_bytes();
    let (mut depth, mut root): (usize, Option<&str>) = (0, None);
    let mut i = 0;
    while let Some(off) = b[i..].iter().position(|&c| c == b'<') {
        let start = i + off;
        let rest = &text[start..];
        // Comments, CDATA, declarations and processing instructions.
        let skip_to = |end: &str| rest.find(end).map(|e| start + e + end.len());
        let next = if rest.starts_with("<!--") {
            skip_to("-->")
        } else if rest.starts_with("<![CDATA[") {
            skip_to("]]>")
        } else if rest.starts_with("<?") {
            skip_to("?>")
        } else if rest.starts_with("<!") {
            skip_to(">")
        } else {
            let close = rest.find('>').map(|e| start + e);
            if let Some(close) = close {
                let tag = &text[start + 1..close];
                if tag.starts_with('/') {
                    depth = depth.saturating_sub(1);
                } else {
                    if root.is_none() {
                        let name = tag
                            .split(|c: char| c.is_whitespace() || c == '/')
                            .next()
                            .unwrap_or("");
                        if name != "robot" {
                            return Err(format!("the root element is <{name}>, expected <robot>"));
                        }
                        root = Some(name);
                    }
                    if !tag.ends_with('/') {
                        depth += 1;
                        if depth > MAX_XML_DEPTH {
                            return Err(format!(
                                "elements nest deeper than {MAX_XML_DEPTH} levels"
                            ));
                        }
                    }
                }
            }
            close.map(|c| c + 1)
        };
        match next {
            Some(n) if n > start => i = n,
            // An unclosed construct: the XML reader reports it.
            _ => break,
        }
    }
    if root.is_none() {
        return Err("no <robot> element".into());
    }
    Ok(())
}

/// Parse URDF text into a chain; `origin` names the file in errors.
pub fn chain_from_urdf_str(text: &str, origin: &str) -> Result<Chain, KinematicsError> {
    let bad = |problem: String| KinematicsError::Model {
        origin: origin.to_string(),
        problem,
    };
    xml_outline(text).map_err(bad)?;
    let robot = urdf_rs::read_from_string(text).map_err(|e| {
        bad(format!(
            "not a valid URDF: {}",
            e.to_string().replace('\n', " ")
        ))
    })?;
    let Tree {
        link_names,
        children,
        root,
    } = tree(&robot, &bad)?;
    let mut links = Vec::new();
    let mut visited: HashSet<&str> = HashSet::from([root]);
    let mut at = root;
    while let Some(js) = children.get(at) {
        let j = match js.as_slice() {
            [j] => *j,
            _ => {
                return Err(bad(format!(
                    "link {at} has {} child joints: only serial chains are supported",
                    js.len()
                )))
            }
        };
        let child = j.child.link.as_str();
        if !visited.insert(child) {
            return Err(bad(format!("joint {} closes a cycle", j.name)));
        }
        links.push(link_of(j, &bad)?);
        at = child;
    }
    if visited.len() != link_names.len() {
        let mut missing: Vec<&str> = link_names.difference(&visited).copied().collect();
        missing.sort();
        return Err(bad(format!(
            "links not on the chain from {root}: {} (a cycle or a second tree)",
            missing.join(", ")
        )));
    }
    // home: 0 where allowed, else the middle of the range
    let q_home = links
        .iter()
        .filter(|l| l.is_moving())
        .map(|l| match l.limits {
            Some((lo, hi)) if !(lo..=hi).contains(&0.0) => 0.5 * (lo + hi),
            _ => 0.0,
        })
        .collect();
    let name = if robot.name.is_empty() {
        origin.to_string()
    } else {
        robot.name.clone()
    };
    Chain::new(&name, links, q_home).map_err(|e| match e {
        KinematicsError::Model { problem, .. } => bad(problem),
        other => other,
    })
}

/// The links of a URDF as one tree: the link names (each once), each
/// link's child joints, and the root.
struct Tree<'a> {
    link_names: HashSet<&'a str>,
    children: HashMap<&'a str, Vec<&'a urdf_rs::Joint>>,
    root: &'a str,
}

/// The tree of `robot`: unique link and joint names, every joint between
/// existing links, one parent per link, one root.
fn tree<'a>(
    robot: &'a urdf_rs::Robot,
    bad: &dyn Fn(String) -> KinematicsError,
) -> Result<Tree<'a>, KinematicsError> {
    let mut link_names: HashSet<&str> = HashSet::new();
    for l in &robot.links {
        if !link_names.insert(l.name.as_str()) {
            return Err(bad(format!("two links are named {:?}", l.name)));
        }
    }
    let mut joint_names: HashSet<&str> = HashSet::new();
    for j in &robot.joints {
        if !joint_names.insert(j.name.as_str()) {
            return Err(bad(format!("two joints are named {:?}", j.name)));
        }
    }
    let mut child_of: HashMap<&str, &urdf_rs::Joint> = HashMap::new();
    let mut children: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
    for j in &robot.joints {
        if !link_names.contains(j.parent.link.as_str()) {
            return Err(bad(format!(
                "joint {} names parent link {:?}, which does not exist",
                j.name, j.parent.link
            )));
        }
        if !link_names.contains(j.child.link.as_str()) {
            return Err(bad(format!(
                "joint {} names child link {:?}, which does not exist",
                j.name, j.child.link
            )));
        }
        if let Some(prev) = child_of.insert(j.child.link.as_str(), j) {
            return Err(bad(format!(
                "link {} has two parent joints ({} and {})",
                j.child.link, prev.name, j.name
            )));
        }
        children.entry(j.parent.link.as_str()).or_default().push(j);
    }
    let roots: Vec<&str> = robot
        .links
        .iter()
        .map(|l| l.name.as_str())
        .filter(|n| !child_of.contains_key(n))
        .collect();
    let root = match roots.as_slice() {
        [r] => *r,
        [] => return Err(bad("the joints form a cycle (no root link)".into())),
        many => {
            return Err(bad(format!(
                "{} root links ({}): the URDF must be one connected chain",
                many.len(),
                many.join(", ")
            )))
        }
    };
    Ok(Tree {
        link_names,
        children,
        root,
    })
}

/// The link that joint `j` moves: its origin, axis and limits checked;
/// `bad` names the file in an error.
fn link_of(
    j: &urdf_rs::Joint,
    bad: &dyn Fn(String) -> KinematicsError,
) -> Result<Link, KinematicsError> {
    let o = &j.origin;
    let finite = o.xyz.iter().chain(o.rpy.iter()).all(|v| v.is_finite());
    if !finite {
        return Err(bad(format!("joint {} has a non-finite origin", j.name)));
    }
    let parent_from_joint = Isometry3::from_parts(
        Translation3::new(o.xyz[0], o.xyz[1], o.xyz[2]),
        UnitQuaternion::from_euler_angles(o.rpy[0], o.rpy[1], o.rpy[2]),
    );
    let axis = || {
        let a = &j.axis.xyz;
        Unit::try_new(Vector3::new(a[0], a[1], a[2]), 1e-12)
            .filter(|u| u.iter().all(|v| v.is_finite()))
            .ok_or_else(|| bad(format!("joint {} has a zero or non-finite axis", j.name)))
    };
    let lim = || {
        let (lo, hi) = (j.limit.lower, j.limit.upper);
        if lo.is_finite() && hi.is_finite() && lo <= hi {
            Ok(Some((lo, hi)))
        } else {
            Err(bad(format!("joint {} has bad limits {lo}..{hi}", j.name)))
        }
    };
    let (joint, limits) = match j.joint_type {
        urdf_rs::JointType::Fixed => (JointKind::Fixed, None),
        urdf_rs::JointType::Revolute => (JointKind::Revolute { axis: axis()? }, lim()?),
        urdf_rs::JointType::Continuous => (JointKind::Revolute { axis: axis()? }, None),
        urdf_rs::JointType::Prismatic => (JointKind::Prismatic { axis: axis()? }, lim()?),
        ref other => {
            return Err(bad(format!(
                "joint {} has unsupported type {other:?}",
                j.name
            )))
        }
    };
    Ok(Link {
        name: j.child.link.clone(),
        joint_name: j.name.clone(),
        parent_from_joint,
        joint,
        joint_from_link: Isometry3::identity(),
        limits,
    })
}
