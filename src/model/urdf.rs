//! URDF loading with `urdf-rs`: the chain from the root link to a tip frame.

use super::{Frame, Inertia, Joint, JointKind, JointLimits, ModelError, RobotModel, STANDARD_GRAVITY, pose_from_xyz_rpy};
use nalgebra::{Isometry3, Matrix3, Unit, Vector3};
use std::collections::HashMap;

pub(super) fn from_urdf_str(xml: &str, tip: &str, src: &str) -> Result<RobotModel, ModelError> {
    let robot = urdf_rs::read_from_string(xml).map_err(|e| ModelError::Urdf {
        source_name: src.into(),
        reason: one_line(&e.to_string()),
    })?;
    let link_index: HashMap<&str, usize> = robot.links.iter().enumerate().map(|(i, l)| (l.name.as_str(), i)).collect();
    let not_tree = |reason: String| ModelError::NotATree {
        source_name: src.into(),
        reason,
    };

    // Every link is the child of at most one joint; exactly one link (the root) of none.
    let mut joint_of_child: HashMap<&str, usize> = HashMap::new();
    let mut children: HashMap<&str, Vec<usize>> = HashMap::new();
    for (ji, j) in robot.joints.iter().enumerate() {
        for l in [&j.parent.link, &j.child.link] {
            if !link_index.contains_key(l.as_str()) {
                return Err(not_tree(format!(
                    "joint '{}' refers to the link '{}', which is not defined",
                    j.name, l
                )));
            }
        }
        if joint_of_child.insert(j.child.link.as_str(), ji).is_some() {
            return Err(not_tree(format!("link '{}' is the child of two joints", j.child.link)));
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
        [] => return Err(not_tree("every link has a parent (a cycle)".into())),
        many => return Err(not_tree(format!("several root links: {}", many.join(", ")))),
    };
    if !link_index.contains_key(tip) {
        return Err(ModelError::UnknownFrame {
            source_name: src.into(),
            frame: tip.into(),
            available: robot.links.iter().map(|l| l.name.as_str()).collect::<Vec<_>>().join(", "),
        });
    }

    // The joints on the path root → tip.
    let mut path = Vec::new();
    let mut link = tip;
    while let Some(&ji) = joint_of_child.get(link) {
        path.push(ji);
        link = robot.joints[ji].parent.link.as_str();
        if path.len() > robot.joints.len() {
            return Err(not_tree("the parent chain of the tip has a cycle".into()));
        }
    }
    path.reverse();
    let on_path: std::collections::HashSet<usize> = path.iter().copied().collect();

    for &ji in &path {
        let j = &robot.joints[ji];
        use urdf_rs::JointType as T;
        if !matches!(j.joint_type, T::Revolute | T::Continuous | T::Prismatic | T::Fixed) {
            return Err(ModelError::UnsupportedJoint {
                source_name: src.into(),
                joint: j.name.clone(),
                kind: format!("{:?}", j.joint_type).to_lowercase(),
            });
        }
    }

    let mut b = Builder {
        robot: &robot,
        link_index: &link_index,
        children: &children,
        on_path: &on_path,
        src,
        joints: vec![],
        bodies: vec![],
        frames: vec![],
        excluded: vec![],
    };
    // Walk the path: `placement` is the current link's frame in the current body's frame.
    let mut placement = Isometry3::identity();
    let mut body: Option<usize> = None;
    b.attach_link(root, body, placement)?;
    for &ji in &path {
        let j = &robot.joints[ji];
        let origin = placement * pose_from_xyz_rpy(j.origin.xyz.0, j.origin.rpy.0);
        let child = j.child.link.as_str();
        match j.joint_type {
            urdf_rs::JointType::Fixed => placement = origin,
            _ => {
                b.joints.push(b.moving_joint(j, origin)?);
                b.bodies.push(Inertia::ZERO);
                body = Some(b.bodies.len() - 1);
                placement = Isometry3::identity();
            }
        }
        b.attach_link(child, body, placement)?;
    }
    if b.joints.is_empty() {
        return Err(ModelError::NoMovingJoint {
            source_name: src.into(),
            root: root.into(),
            tip: tip.into(),
        });
    }
    let Builder {
        joints,
        bodies,
        frames,
        excluded,
        ..
    } = b;
    RobotModel::assemble(src, robot.name.clone(), joints, bodies, frames, tip, STANDARD_GRAVITY, excluded)
}

struct Builder<'a> {
    robot: &'a urdf_rs::Robot,
    link_index: &'a HashMap<&'a str, usize>,
    children: &'a HashMap<&'a str, Vec<usize>>,
    on_path: &'a std::collections::HashSet<usize>,
    src: &'a str,
    joints: Vec<Joint>,
    bodies: Vec<Inertia>,
    frames: Vec<Frame>,
    excluded: Vec<String>,
}

impl Builder<'_> {
    /// Adds the link as a frame of `body`, merges its inertia into the body, and does the same
    /// for every link fixed to it off the path; moving joints off the path are excluded.
    fn attach_link(&mut self, name: &str, body: Option<usize>, placement: Isometry3<f64>) -> Result<(), ModelError> {
        let link = &self.robot.links[self.link_index[name]];
        self.frames.push(Frame {
            name: link.name.clone(),
            body,
            placement,
        });
        let inertia = self.link_inertia(link)?;
        if let Some(bi) = body {
            self.bodies[bi] = self.bodies[bi].combined(&inertia.transformed(&placement));
        }
        for &ji in self.children.get(name).map(|v| v.as_slice()).unwrap_or(&[]) {
            if self.on_path.contains(&ji) {
                continue;
            }
            let j = &self.robot.joints[ji];
            if j.joint_type == urdf_rs::JointType::Fixed {
                let p = placement * pose_from_xyz_rpy(j.origin.xyz.0, j.origin.rpy.0);
                self.attach_link(&j.child.link, body, p)?;
            } else {
                self.exclude_subtree(ji);
            }
        }
        Ok(())
    }

    fn exclude_subtree(&mut self, ji: usize) {
        let j = &self.robot.joints[ji];
        self.excluded.push(j.name.clone());
        for &c in self.children.get(j.child.link.as_str()).map(|v| v.as_slice()).unwrap_or(&[]) {
            self.exclude_subtree(c);
        }
    }

    fn link_inertia(&self, link: &urdf_rs::Link) -> Result<Inertia, ModelError> {
        let i = &link.inertial;
        let t = &i.inertia;
        let inertia = Matrix3::new(t.ixx, t.ixy, t.ixz, t.ixy, t.iyy, t.iyz, t.ixz, t.iyz, t.izz);
        let local = Inertia {
            mass: i.mass.value,
            com: Vector3::zeros(),
            inertia,
        };
        super::check_inertia(self.src, &link.name, &local)?;
        Ok(local.transformed(&pose_from_xyz_rpy(i.origin.xyz.0, i.origin.rpy.0)))
    }

    fn moving_joint(&self, j: &urdf_rs::Joint, origin: Isometry3<f64>) -> Result<Joint, ModelError> {
        let axis = Vector3::from(j.axis.xyz.0);
        let bad = |field, reason: String| ModelError::Invalid {
            source_name: self.src.into(),
            element: "joint",
            name: j.name.clone(),
            field,
            reason,
        };
        if !axis.iter().all(|a| a.is_finite()) || axis.norm() < 1e-12 {
            return Err(bad("axis", format!("{:?} is not a direction", j.axis.xyz.0)));
        }
        let kind = match j.joint_type {
            urdf_rs::JointType::Revolute => JointKind::Revolute,
            urdf_rs::JointType::Continuous => JointKind::Continuous,
            urdf_rs::JointType::Prismatic => JointKind::Prismatic,
            _ => unreachable!("checked above"),
        };
        let l = &j.limit;
        let limits = if kind == JointKind::Continuous {
            JointLimits {
                lower: f64::NEG_INFINITY,
                upper: f64::INFINITY,
                ..limits_of(l)
            }
        } else {
            limits_of(l)
        };
        let joint = Joint {
            name: j.name.clone(),
            kind,
            origin,
            axis: Unit::new_normalize(axis),
            limits,
        };
        super::check_joint(self.src, &joint)?;
        Ok(joint)
    }
}

fn limits_of(l: &urdf_rs::JointLimit) -> JointLimits {
    // A velocity or effort limit of 0 in URDF means "not given".
    let or_inf = |x: f64| if x > 0.0 { x } else { f64::INFINITY };
    JointLimits {
        lower: l.lower,
        upper: l.upper,
        velocity: or_inf(l.velocity),
        effort: or_inf(l.effort),
    }
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}
