//! URDF loading: a streaming XML pre-pass that bounds the input (size, nesting, element count,
//! no DTD) and makes the checks of the URDF specification that `urdf-rs` does not (unique names,
//! `<limit>` present on revolute and prismatic joints, no `<mimic>` on the chain, finite numbers
//! everywhere), keeping every element's position for the error messages; then `urdf-rs` for the
//! content; then the chain from the root link to the tip, built without recursion.

use super::{
    Frame, Inertia, Joint, JointKind, JointLimits, ModelError, RobotModel, STANDARD_GRAVITY, frame_name_is_plain, frame_name_rule,
    joint_name_is_plain, joint_name_rule, pose_from_xyz_rpy,
};
use crate::limits::{MAX_DOF, MAX_URDF_BYTES, MAX_XML_DEPTH, MAX_XML_ELEMENTS};
use crate::text::Position;
use nalgebra::{Isometry3, Matrix3, Unit, Vector3};
use quick_xml::events::{BytesStart, Event};
use std::collections::{HashMap, HashSet};

/// What the pre-pass learnt of one `<joint>`.
struct JointInfo {
    at: Position,
    has_limit: bool,
    has_mimic: bool,
}

/// Positions and facts of the pre-pass, by element name.
struct XmlIndex {
    robot_at: Position,
    links: HashMap<String, Position>,
    joints: HashMap<String, JointInfo>,
}

impl XmlIndex {
    fn link_at(&self, name: &str) -> Position {
        self.links.get(name).copied().unwrap_or(self.robot_at)
    }
    fn joint_at(&self, name: &str) -> Position {
        self.joints.get(name).map_or(self.robot_at, |j| j.at)
    }
}

/// Attributes whose value is a list of numbers, wherever they appear.
const NUMERIC_ATTRIBUTES: &[&str] = &[
    "xyz",
    "rpy",
    "value",
    "ixx",
    "ixy",
    "ixz",
    "iyy",
    "iyz",
    "izz",
    "lower",
    "upper",
    "effort",
    "velocity",
    "damping",
    "friction",
    "radius",
    "length",
    "size",
    "scale",
    "multiplier",
    "offset",
    "rising",
    "falling",
    "soft_lower_limit",
    "soft_upper_limit",
    "k_position",
    "k_velocity",
    "rgba",
];

fn invalid(file: &str, at: Position, element: &'static str, name: &str, field: &'static str, reason: impl Into<String>) -> ModelError {
    ModelError::Invalid {
        file: file.to_string(),
        at,
        element,
        name: name.to_string(),
        field,
        reason: reason.into(),
    }
}

fn xml_error(file: &str, at: Position, reason: impl Into<String>) -> ModelError {
    ModelError::Xml {
        file: file.to_string(),
        at,
        reason: reason.into(),
    }
}

/// Reads the element's attributes into (name, value) pairs, checking the numeric ones.
fn attributes(e: &BytesStart, file: &str, at: Position) -> Result<Vec<(String, String)>, ModelError> {
    let element = String::from_utf8_lossy(e.name().as_ref()).into_owned();
    let mut out = Vec::new();
    for a in e.attributes() {
        let a = a.map_err(|err| xml_error(file, at, format!("<{element}>: malformed attribute: {err}")))?;
        let key = String::from_utf8_lossy(a.key.as_ref()).into_owned();
        let value = a
            .unescape_value()
            .map_err(|err| xml_error(file, at, format!("<{element}> {key}: {err}")))?
            .into_owned();
        if NUMERIC_ATTRIBUTES.contains(&key.as_str()) && element != "material" && element != "texture" {
            for token in value.split_whitespace() {
                match token.parse::<f64>() {
                    Ok(x) if x.is_finite() => {}
                    Ok(_) => return Err(xml_error(file, at, format!("<{element}> {key}: '{token}' is not a finite number"))),
                    Err(_) => return Err(xml_error(file, at, format!("<{element}> {key}: '{token}' is not a number"))),
                }
            }
        }
        out.push((key, value));
    }
    Ok(out)
}

fn attribute<'a>(attrs: &'a [(String, String)], key: &str) -> Option<&'a str> {
    attrs.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
}

/// The streaming pre-pass: bounds, positions, names, and the presence of `<limit>`/`<mimic>`.
fn pre_pass(xml: &str, file: &str) -> Result<XmlIndex, ModelError> {
    let mut reader = quick_xml::Reader::from_str(xml);
    reader.config_mut().check_end_names = true;
    let mut cursor = crate::text::PositionCursor::new(xml);
    let mut stack: Vec<String> = Vec::new();
    let mut index = XmlIndex {
        robot_at: Position::START,
        links: HashMap::new(),
        joints: HashMap::new(),
    };
    let mut current_joint: Option<String> = None;
    let mut elements = 0usize;
    let mut seen_root = false;
    loop {
        let at = cursor.at(reader.buffer_position() as usize);
        let event = reader.read_event().map_err(|e| {
            let at = Position::of_offset(xml, reader.error_position() as usize);
            xml_error(file, at, format!("malformed XML: {e}"))
        })?;
        let (e, empty) = match &event {
            Event::Start(e) => (e, false),
            Event::Empty(e) => (e, true),
            Event::End(_) => {
                if stack.pop().as_deref() == Some("joint") {
                    current_joint = None;
                }
                continue;
            }
            Event::DocType(_) => return Err(xml_error(file, at, "a document type declaration (DTD) is not allowed in a URDF")),
            Event::GeneralRef(r) => {
                let name = String::from_utf8_lossy(r.as_ref()).into_owned();
                if !matches!(name.as_str(), "lt" | "gt" | "amp" | "apos" | "quot") && !name.starts_with('#') {
                    return Err(xml_error(file, at, format!("unknown entity '&{name};'")));
                }
                continue;
            }
            Event::Eof => {
                if let Some(open) = stack.last() {
                    return Err(xml_error(file, at, format!("malformed XML: the element <{open}> is not closed")));
                }
                break;
            }
            _ => continue,
        };
        elements += 1;
        if elements > MAX_XML_ELEMENTS {
            return Err(xml_error(file, at, format!("more than {MAX_XML_ELEMENTS} elements")));
        }
        if stack.len() + 1 > MAX_XML_DEPTH {
            return Err(xml_error(file, at, format!("elements nested deeper than {MAX_XML_DEPTH}")));
        }
        let name = String::from_utf8_lossy(e.name().as_ref()).into_owned();
        let attrs = attributes(e, file, at)?;
        match (stack.len(), name.as_str()) {
            (0, "robot") => {
                index.robot_at = at;
                seen_root = true;
            }
            (0, other) => return Err(xml_error(file, at, format!("the root element is <{other}>, not <robot>"))),
            (1, "link") => {
                let link = attribute(&attrs, "name").unwrap_or_default().to_string();
                if index.links.insert(link.clone(), at).is_some() {
                    return Err(invalid(file, at, "link", &link, "name", "this name is used by another link"));
                }
            }
            (1, "joint") => {
                let joint = attribute(&attrs, "name").unwrap_or_default().to_string();
                let info = JointInfo {
                    at,
                    has_limit: false,
                    has_mimic: false,
                };
                if index.joints.insert(joint.clone(), info).is_some() {
                    return Err(invalid(file, at, "joint", &joint, "name", "this name is used by another joint"));
                }
                current_joint = (!empty).then_some(joint);
            }
            (2, "limit" | "mimic") if stack.last().map(String::as_str) == Some("joint") => {
                if let Some(j) = current_joint.as_ref().and_then(|j| index.joints.get_mut(j)) {
                    if name == "limit" {
                        j.has_limit = true;
                    } else {
                        j.has_mimic = true;
                    }
                }
            }
            _ => {}
        }
        if !empty {
            stack.push(name);
        }
    }
    if !seen_root {
        return Err(xml_error(file, Position::START, "no <robot> element"));
    }
    Ok(index)
}

pub(super) fn from_urdf_str(xml: &str, tip: &str, file: &str) -> Result<RobotModel, ModelError> {
    if xml.len() > MAX_URDF_BYTES {
        return Err(ModelError::TooLarge {
            file: file.into(),
            bytes: xml.len() as u64,
            limit: MAX_URDF_BYTES,
        });
    }
    let index = pre_pass(xml, file)?;
    let robot = urdf_rs::read_from_string(xml).map_err(|e| ModelError::NotUrdf {
        file: file.into(),
        at: index.robot_at,
        reason: one_line(&e.to_string()),
    })?;
    check_joints(&robot, &index, file)?;
    for link in &robot.links {
        // The model's rule for a frame's name, refused at the link's own line.
        if !frame_name_is_plain(&link.name) {
            let at = index.link_at(&link.name);
            return Err(invalid(file, at, "link", &link.name, "name", frame_name_rule()));
        }
        link_inertia(link, &index, file)?;
    }
    Chain::new(&robot, &index, file, tip)?.build()
}

/// The specification's rules for every joint of the file: `<limit>` on revolute and prismatic
/// joints, limits that make sense, no `<mimic>` (not modelled), a usable axis and name.
fn check_joints(robot: &urdf_rs::Robot, index: &XmlIndex, file: &str) -> Result<(), ModelError> {
    use urdf_rs::JointType as T;
    for j in &robot.joints {
        let at = index.joint_at(&j.name);
        let bad = |field, reason: String| invalid(file, at, "joint", &j.name, field, reason);
        let info = index.joints.get(&j.name);
        if info.is_some_and(|i| i.has_mimic) {
            return Err(bad(
                "mimic",
                "<mimic> joints are not supported (the joint would become an independent degree of freedom)".into(),
            ));
        }
        let limited = matches!(j.joint_type, T::Revolute | T::Prismatic);
        if limited && !info.is_some_and(|i| i.has_limit) {
            return Err(bad(
                "limit",
                format!("a {} joint must have a <limit> element", type_name(&j.joint_type)),
            ));
        }
        let l = &j.limit;
        if l.velocity < 0.0 || l.effort < 0.0 {
            return Err(bad("limit", format!("velocity {} and effort {} must be ≥ 0", l.velocity, l.effort)));
        }
        if limited && l.lower > l.upper {
            return Err(bad("limit", format!("lower {} is above upper {}", l.lower, l.upper)));
        }
        if !matches!(j.joint_type, T::Fixed) {
            let a = Vector3::from(j.axis.xyz.0);
            if !(a.iter().all(|x| x.is_finite()) && a.norm() > 1e-12) {
                return Err(bad("axis", format!("{:?} is not a direction", j.axis.xyz.0)));
            }
        }
        // Every moving joint of the file (on the chain or not) follows the model's rule, so a
        // file is refused at the joint's own line.
        if !matches!(j.joint_type, T::Fixed) && !joint_name_is_plain(&j.name) {
            return Err(bad("name", joint_name_rule()));
        }
    }
    Ok(())
}

fn type_name(t: &urdf_rs::JointType) -> String {
    format!("{t:?}").to_lowercase()
}

/// The inertia of a link in its link frame, checked: finite mass ≥ 0, and a rotational inertia
/// that is zero (a point mass) or positive definite with principal moments that satisfy the
/// triangle inequality (I₁ + I₂ ≥ I₃, the condition for a physical body).
fn link_inertia(link: &urdf_rs::Link, index: &XmlIndex, file: &str) -> Result<Inertia, ModelError> {
    let at = index.link_at(&link.name);
    let bad = |field, reason: String| invalid(file, at, "link", &link.name, field, reason);
    let i = &link.inertial;
    let t = &i.inertia;
    let inertia = Matrix3::new(t.ixx, t.ixy, t.ixz, t.ixy, t.iyy, t.iyz, t.ixz, t.iyz, t.izz);
    if !(i.mass.value.is_finite() && i.mass.value >= 0.0) {
        return Err(bad("mass", format!("{} is not a finite mass ≥ 0", i.mass.value)));
    }
    if !inertia.iter().all(|x| x.is_finite()) {
        return Err(bad("inertia", "not finite".into()));
    }
    if inertia != Matrix3::zeros() {
        let e = inertia.symmetric_eigenvalues();
        let (lo, hi) = (e.min(), e.max());
        if lo <= 1e-12 * hi.abs().max(1e-300) {
            return Err(bad(
                "inertia",
                format!("not positive definite (principal moments {:.3e}, {:.3e}, {:.3e})", e[0], e[1], e[2]),
            ));
        }
        let sum = e.sum();
        if 2.0 * hi > sum * (1.0 + 1e-6) {
            return Err(bad(
                "inertia",
                format!(
                    "principal moments {:.4e}, {:.4e}, {:.4e} violate the triangle inequality (no rigid body has them)",
                    e[0], e[1], e[2]
                ),
            ));
        }
    }
    let local = Inertia {
        mass: i.mass.value,
        com: Vector3::zeros(),
        inertia,
    };
    Ok(local.transformed(&pose_from_xyz_rpy(i.origin.xyz.0, i.origin.rpy.0)))
}

/// The tree of the URDF and the path from its root link to the tip.
struct Chain<'a> {
    robot: &'a urdf_rs::Robot,
    index: &'a XmlIndex,
    file: &'a str,
    tip: &'a str,
    link_index: HashMap<&'a str, usize>,
    children: HashMap<&'a str, Vec<usize>>,
    root: &'a str,
    path: Vec<usize>,
}

impl<'a> Chain<'a> {
    fn new(robot: &'a urdf_rs::Robot, index: &'a XmlIndex, file: &'a str, tip: &'a str) -> Result<Self, ModelError> {
        let link_index: HashMap<&str, usize> = robot.links.iter().enumerate().map(|(i, l)| (l.name.as_str(), i)).collect();
        let not_tree = |at, reason: String| ModelError::NotATree {
            file: file.into(),
            at,
            reason,
        };
        // Every link is the child of at most one joint; exactly one link (the root) of none.
        let mut joint_of_child: HashMap<&str, usize> = HashMap::new();
        let mut children: HashMap<&str, Vec<usize>> = HashMap::new();
        for (ji, j) in robot.joints.iter().enumerate() {
            let at = index.joint_at(&j.name);
            for l in [&j.parent.link, &j.child.link] {
                if !link_index.contains_key(l.as_str()) {
                    return Err(not_tree(
                        at,
                        format!("joint '{}' refers to the link '{}', which is not defined", j.name, l),
                    ));
                }
            }
            if joint_of_child.insert(j.child.link.as_str(), ji).is_some() {
                return Err(not_tree(at, format!("link '{}' is the child of two joints", j.child.link)));
            }
            children.entry(j.parent.link.as_str()).or_default().push(ji);
        }
        let roots: Vec<&str> = robot
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|l| !joint_of_child.contains_key(l))
            .collect();
        let root = match roots.as_slice() {
            [r] => *r,
            [] => return Err(not_tree(index.robot_at, "every link has a parent (a cycle)".into())),
            many => {
                let shown: Vec<&str> = many.iter().take(8).copied().collect();
                return Err(not_tree(index.robot_at, format!("{} root links: {}", many.len(), shown.join(", "))));
            }
        };
        if !link_index.contains_key(tip) {
            let shown: Vec<&str> = robot.links.iter().take(20).map(|l| l.name.as_str()).collect();
            return Err(ModelError::UnknownFrame {
                file: file.into(),
                at: index.robot_at,
                frame: tip.into(),
                available: format!("{}{}", shown.join(", "), if robot.links.len() > 20 { ", ..." } else { "" }),
            });
        }
        // The joints on the path root → tip (a cycle would have no root, checked above).
        let mut path = Vec::new();
        let mut link = tip;
        while let Some(&ji) = joint_of_child.get(link) {
            path.push(ji);
            link = robot.joints[ji].parent.link.as_str();
            if path.len() > robot.joints.len() {
                return Err(not_tree(index.robot_at, "the parent chain of the tip has a cycle".into()));
            }
        }
        path.reverse();
        Ok(Self {
            robot,
            index,
            file,
            tip,
            link_index,
            children,
            root,
            path,
        })
    }

    fn build(self) -> Result<RobotModel, ModelError> {
        use urdf_rs::JointType as T;
        for &ji in &self.path {
            let j = &self.robot.joints[ji];
            if !matches!(j.joint_type, T::Revolute | T::Continuous | T::Prismatic | T::Fixed) {
                return Err(ModelError::UnsupportedJoint {
                    file: self.file.into(),
                    at: self.index.joint_at(&j.name),
                    joint: j.name.clone(),
                    kind: type_name(&j.joint_type),
                });
            }
        }
        let moving = self.path.iter().filter(|&&ji| self.robot.joints[ji].joint_type != T::Fixed).count();
        if moving > MAX_DOF {
            return Err(invalid(
                self.file,
                self.index.robot_at,
                "robot",
                &self.robot.name,
                "joints",
                format!("{moving} moving joints on the chain to the tip; at most {MAX_DOF} are supported"),
            ));
        }
        let on_path: HashSet<usize> = self.path.iter().copied().collect();
        let mut b = Bodies::default();
        // Walk the path: `placement` is the current link's frame in the current body's frame.
        let mut placement = Isometry3::identity();
        let mut body: Option<usize> = None;
        self.attach_link(&mut b, &on_path, self.root, body, placement)?;
        for &ji in &self.path {
            let j = &self.robot.joints[ji];
            let origin = placement * pose_from_xyz_rpy(j.origin.xyz.0, j.origin.rpy.0);
            if j.joint_type == T::Fixed {
                placement = origin;
            } else {
                b.joints.push(self.moving_joint(j, origin));
                b.bodies.push(Inertia::ZERO);
                body = Some(b.bodies.len() - 1);
                placement = Isometry3::identity();
            }
            self.attach_link(&mut b, &on_path, &j.child.link, body, placement)?;
        }
        if b.joints.is_empty() {
            return Err(ModelError::NoMovingJoint {
                file: self.file.into(),
                at: self.index.robot_at,
                root: self.root.into(),
                tip: self.tip.into(),
            });
        }
        RobotModel::assemble(
            self.file,
            self.index.robot_at,
            self.robot.name.clone(),
            b.joints,
            b.bodies,
            b.frames,
            self.tip,
            STANDARD_GRAVITY,
            b.excluded,
        )
    }

    /// Adds the link as a frame of `body` and merges its inertia into the body, then does the
    /// same for every link fixed to it off the path; moving joints off the path are excluded
    /// with their subtrees. Iterative (a URDF may hang thousands of fixed links on one body),
    /// visiting in the depth-first order of the file, which fixes the order of the inertia sums.
    fn attach_link(
        &self,
        b: &mut Bodies,
        on_path: &HashSet<usize>,
        name: &str,
        body: Option<usize>,
        placement: Isometry3<f64>,
    ) -> Result<(), ModelError> {
        enum Visit {
            Link(String, Isometry3<f64>),
            Exclude(usize),
        }
        let mut pending = vec![Visit::Link(name.to_string(), placement)];
        while let Some(visit) = pending.pop() {
            let (name, placement) = match visit {
                Visit::Exclude(ji) => {
                    let j = &self.robot.joints[ji];
                    b.excluded.push(j.name.clone());
                    pending.extend(self.children_of(&j.child.link).iter().rev().map(|&c| Visit::Exclude(c)));
                    continue;
                }
                Visit::Link(name, placement) => (name, placement),
            };
            let link = &self.robot.links[self.link_index[name.as_str()]];
            b.frames.push(Frame {
                name: link.name.clone(),
                body,
                placement,
            });
            let inertia = link_inertia(link, self.index, self.file)?;
            if let Some(bi) = body {
                b.bodies[bi] = b.bodies[bi].combined(&inertia.transformed(&placement));
            }
            for &ji in self.children_of(&link.name).iter().rev() {
                if on_path.contains(&ji) {
                    continue;
                }
                let j = &self.robot.joints[ji];
                pending.push(if j.joint_type == urdf_rs::JointType::Fixed {
                    Visit::Link(j.child.link.clone(), placement * pose_from_xyz_rpy(j.origin.xyz.0, j.origin.rpy.0))
                } else {
                    Visit::Exclude(ji)
                });
            }
        }
        Ok(())
    }

    fn children_of(&self, link: &str) -> &[usize] {
        self.children.get(link).map(|v| v.as_slice()).unwrap_or(&[])
    }

    fn moving_joint(&self, j: &urdf_rs::Joint, origin: Isometry3<f64>) -> Joint {
        let kind = match j.joint_type {
            urdf_rs::JointType::Revolute => JointKind::Revolute,
            urdf_rs::JointType::Continuous => JointKind::Continuous,
            _ => JointKind::Prismatic,
        };
        let l = &j.limit;
        // A velocity or effort limit of 0 in URDF means "not given".
        let or_inf = |x: f64| if x > 0.0 { x } else { f64::INFINITY };
        let (lower, upper) = if kind == JointKind::Continuous {
            (f64::NEG_INFINITY, f64::INFINITY)
        } else {
            (l.lower, l.upper)
        };
        Joint {
            name: j.name.clone(),
            kind,
            origin,
            axis: Unit::new_normalize(Vector3::from(j.axis.xyz.0)),
            limits: JointLimits {
                lower,
                upper,
                velocity: or_inf(l.velocity),
                effort: or_inf(l.effort),
            },
        }
    }
}

#[derive(Default)]
struct Bodies {
    joints: Vec<Joint>,
    bodies: Vec<Inertia>,
    frames: Vec<Frame>,
    excluded: Vec<String>,
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}
