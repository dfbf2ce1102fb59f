//! The robot model: an immutable description of a serial kinematic chain with its inertias,
//! and ([`Data`]) the preallocated workspace that every dynamics algorithm writes into.
//!
//! The split follows Pinocchio and MuJoCo: a [`RobotModel`] is built once (from URDF with
//! [`RobotModel::from_urdf_file`] or in code, e.g. [`RobotModel::planar_4r`]) and never changes;
//! a [`Data`] made from it holds every intermediate and result, so evaluating the dynamics after
//! setup allocates nothing.

pub(crate) mod checked;
pub(crate) mod dynamics;
pub(crate) mod geometry;
pub(crate) use geometry::ObstacleShape;
pub(crate) mod linalg;
pub(crate) mod spatial;
mod urdf;

pub use dynamics::Data;

use crate::text::{Escaped, Position};
use nalgebra::{Isometry3, Matrix3, Translation3, Unit, UnitQuaternion, Vector3};

/// Errors raised while building a [`RobotModel`]. Each names the source (file or `<code>`) with
/// the line and column of the element, the element, and the reason; every message is one line
/// (names from the file are escaped).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// The URDF file could not be opened or read (or is a folder, or not UTF-8 text).
    #[error("{}: cannot read the file: {reason}", Escaped(file))]
    Io {
        /// The file.
        file: String,
        /// Why reading failed.
        reason: String,
    },
    /// The URDF file is larger than [`limits::MAX_URDF_BYTES`](crate::limits::MAX_URDF_BYTES).
    #[error("{}: the file has {bytes} bytes, more than the {limit} a URDF may have", Escaped(file))]
    TooLarge {
        /// The file.
        file: String,
        /// Its size \[bytes\].
        bytes: u64,
        /// The largest size accepted \[bytes\].
        limit: usize,
    },
    /// The XML is malformed or not allowed in a URDF (a DTD, an unknown entity, an unclosed
    /// element, too many elements, an attribute that is not a finite number where one is due).
    #[error("{}:{at}: {}", Escaped(file), Escaped(reason))]
    Xml {
        /// The file (or `<code>`).
        file: String,
        /// Where the problem is.
        at: Position,
        /// What is wrong.
        reason: String,
    },
    /// The XML is not a URDF robot the URDF reader accepts.
    #[error("{}:{at}: robot: not a valid URDF: {}", Escaped(file), Escaped(reason))]
    NotUrdf {
        /// The file (or `<code>`).
        file: String,
        /// Position of the `<robot>` element.
        at: Position,
        /// The URDF reader's message, on one line.
        reason: String,
    },
    #[error(
        "{}:{at}: robot: unknown tip frame '{}' (links in the file: {})",
        Escaped(file),
        Escaped(frame),
        Escaped(available)
    )]
    /// The requested tip frame is not a link (frame) of the model.
    UnknownFrame {
        /// The file (or `<code>`, or the model's name).
        file: String,
        /// Position of the `<robot>` element.
        at: Position,
        /// The requested frame.
        frame: String,
        /// The first frames that do exist, comma-separated.
        available: String,
    },
    #[error(
        "{}:{at}: joint '{}': type '{kind}' is not supported on the chain (revolute, continuous, prismatic and fixed are)",
        Escaped(file),
        Escaped(joint)
    )]
    /// A joint on the chain has a type other than revolute, continuous, prismatic or fixed.
    UnsupportedJoint {
        /// The file (or `<code>`).
        file: String,
        /// Position of the `<joint>` element.
        at: Position,
        /// The joint's name.
        joint: String,
        /// Its URDF type (e.g. `floating`, `planar`).
        kind: String,
    },
    #[error(
        "{}:{at}: robot: there is no moving joint between the root link '{}' and the tip frame '{}'",
        Escaped(file),
        Escaped(root),
        Escaped(tip)
    )]
    /// The chain from the root to the tip has no moving joint.
    NoMovingJoint {
        /// The file (or `<code>`).
        file: String,
        /// Position of the `<robot>` element.
        at: Position,
        /// The root link.
        root: String,
        /// The tip frame.
        tip: String,
    },
    /// A number of a joint, link or of the robot is out of range (not finite, negative mass,
    /// inertia not symmetric positive semi-definite, lower limit above upper, too many joints...).
    #[error("{}:{at}: {element} '{}': {field}: {}", Escaped(file), Escaped(name), Escaped(reason))]
    Invalid {
        /// The file (or `<code>`).
        file: String,
        /// Position of the element (of `<robot>` for code-built models).
        at: Position,
        /// The kind of element: `robot`, `joint`, `link` or `frame`.
        element: &'static str,
        /// The element's name.
        name: String,
        /// The offending field (e.g. `mass`, `inertia`, `limit`).
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// The links and joints do not form a tree (a link with two parents, a cycle, no root...).
    #[error("{}:{at}: robot: the URDF is not a tree: {}", Escaped(file), Escaped(reason))]
    NotATree {
        /// The file (or `<code>`).
        file: String,
        /// Position of the element where the problem shows.
        at: Position,
        /// What is wrong.
        reason: String,
    },
}

impl ModelError {
    /// The file (or `<code>`) the error is about.
    pub fn file(&self) -> &str {
        match self {
            ModelError::Io { file, .. }
            | ModelError::TooLarge { file, .. }
            | ModelError::Xml { file, .. }
            | ModelError::NotUrdf { file, .. }
            | ModelError::UnknownFrame { file, .. }
            | ModelError::UnsupportedJoint { file, .. }
            | ModelError::NoMovingJoint { file, .. }
            | ModelError::Invalid { file, .. }
            | ModelError::NotATree { file, .. } => file,
        }
    }
}

/// The kind of a moving joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum JointKind {
    /// Rotation about the axis, with position limits.
    Revolute,
    /// Rotation about the axis, without position limits.
    Continuous,
    /// Translation along the axis.
    Prismatic,
}

/// Position, velocity and effort limits of a joint (infinite where the source gives none; a
/// velocity or effort limit is > 0).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct JointLimits {
    /// Lower position limit [rad, or m for a prismatic joint].
    pub lower: f64,
    /// Upper position limit [rad, or m for a prismatic joint].
    pub upper: f64,
    /// Velocity limit, as a magnitude [rad/s, or m/s].
    pub velocity: f64,
    /// Effort limit, as a magnitude [N·m, or N].
    pub effort: f64,
}

impl JointLimits {
    /// No limits: every bound infinite.
    pub const NONE: JointLimits = JointLimits {
        lower: f64::NEG_INFINITY,
        upper: f64::INFINITY,
        velocity: f64::INFINITY,
        effort: f64::INFINITY,
    };
}

/// One moving joint of the chain.
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    /// The joint's name (from the URDF).
    pub name: String,
    /// Revolute, continuous or prismatic.
    pub kind: JointKind,
    /// Placement of the joint frame in the frame of the previous body (the base for the first
    /// joint), fixed joints in between already composed in.
    pub origin: Isometry3<f64>,
    /// Unit axis in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// Position, velocity and effort limits.
    pub limits: JointLimits,
}

impl Joint {
    /// A revolute joint about `axis` placed at `origin`, without limits.
    pub fn revolute(name: impl Into<String>, origin: Isometry3<f64>, axis: Vector3<f64>) -> Self {
        Self {
            name: name.into(),
            kind: JointKind::Revolute,
            origin,
            axis: Unit::new_normalize(axis),
            limits: JointLimits::NONE,
        }
    }
    /// A prismatic joint along `axis` placed at `origin`, without limits.
    pub fn prismatic(name: impl Into<String>, origin: Isometry3<f64>, axis: Vector3<f64>) -> Self {
        Self {
            name: name.into(),
            kind: JointKind::Prismatic,
            origin,
            axis: Unit::new_normalize(axis),
            limits: JointLimits::NONE,
        }
    }
    /// The same joint with these limits.
    pub fn with_limits(mut self, limits: JointLimits) -> Self {
        self.limits = limits;
        self
    }
    /// True for revolute and continuous joints.
    pub fn is_rotational(&self) -> bool {
        !matches!(self.kind, JointKind::Prismatic)
    }
}

/// Rigid-body inertia of one body, in the body (joint) frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inertia {
    /// Mass \[kg\].
    pub mass: f64,
    /// Centre of mass in the body frame \[m\].
    pub com: Vector3<f64>,
    /// Rotational inertia about the centre of mass, body axes [kg·m²]. Zero is allowed (point
    /// mass).
    pub inertia: Matrix3<f64>,
}

impl Inertia {
    /// No mass, no inertia.
    pub const ZERO: Inertia = Inertia {
        mass: 0.0,
        com: Vector3::new(0.0, 0.0, 0.0),
        inertia: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// A point mass `mass` \[kg\] at `com` \[m\] in the body frame (zero rotational inertia).
    pub fn point_mass(mass: f64, com: Vector3<f64>) -> Self {
        Self {
            mass,
            com,
            inertia: Matrix3::zeros(),
        }
    }

    /// This inertia expressed in another frame, given the placement of its frame in that one.
    pub fn transformed(&self, placement: &Isometry3<f64>) -> Inertia {
        let r = placement.rotation.to_rotation_matrix();
        Inertia {
            mass: self.mass,
            com: (placement * nalgebra::Point3::from(self.com)).coords,
            inertia: r.matrix() * self.inertia * r.matrix().transpose(),
        }
    }

    /// The sum of two rigid bodies expressed in the same frame (parallel-axis theorem). Two
    /// massless bodies add their rotational inertias (a flywheel's: the same about every point).
    pub fn combined(&self, other: &Inertia) -> Inertia {
        let m = self.mass + other.mass;
        if m <= 0.0 {
            return Inertia {
                mass: 0.0,
                com: Vector3::zeros(),
                inertia: self.inertia + other.inertia,
            };
        }
        let c = (self.com * self.mass + other.com * other.mass) / m;
        let shift = |i: &Inertia| {
            let d = i.com - c;
            i.inertia + (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * i.mass
        };
        Inertia {
            mass: m,
            com: c,
            inertia: shift(self) + shift(other),
        }
    }
}

/// A named frame rigidly attached to a body of the chain (every URDF link becomes one).
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// The frame's name (the URDF link's name).
    pub name: String,
    /// Index of the body it is attached to; `None` for frames fixed to the base.
    pub body: Option<usize>,
    /// Placement in the body frame (in the base frame if `body` is `None`).
    pub placement: Isometry3<f64>,
}

/// An immutable model of a serial chain with a fixed base: joints, body inertias, named frames,
/// the tip frame that tasks refer to, and gravity.
#[derive(Clone)]
pub struct RobotModel {
    name: String,
    joints: Vec<Joint>,
    bodies: Vec<Inertia>,
    frames: Vec<Frame>,
    tip: usize,
    gravity: Vector3<f64>,
    excluded_joints: Vec<String>,
    /// What the forward kinematics needs of each joint that does not depend on q.
    kinematics: Vec<JointConstants>,
}

impl std::fmt::Debug for RobotModel {
    // The model's own parts (the derived constants are the joints' again).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RobotModel")
            .field("name", &self.name)
            .field("joints", &self.joints)
            .field("bodies", &self.bodies)
            .field("frames", &self.frames)
            .field("tip", &self.tip)
            .field("gravity", &self.gravity)
            .field("excluded_joints", &self.excluded_joints)
            .finish()
    }
}

/// Two models are equal when their own parts are (name, joints, bodies, frames, tip, gravity,
/// the joints left out): the same robot, to the bit.
impl PartialEq for RobotModel {
    fn eq(&self, other: &Self) -> bool {
        // The derived constants are the joints' again.
        self.name == other.name
            && self.joints == other.joints
            && self.bodies == other.bodies
            && self.frames == other.frames
            && self.tip == other.tip
            && self.gravity == other.gravity
            && self.excluded_joints == other.excluded_joints
    }
}

/// A joint's constants in the forward kinematics: its origin's rotation matrix and, for
/// Rodrigues' `R = I + sin θ [a]× + (1 − cos θ) [a]×²`, `[a]×` and `[a]×²` — computed once with
/// the very operations the kinematics did at every call, so every result keeps its bits.
#[derive(Clone, Debug)]
pub(crate) struct JointConstants {
    pub origin_rotation: Matrix3<f64>,
    pub axis_cross: Matrix3<f64>,
    pub axis_cross_sq: Matrix3<f64>,
    /// For a rotational joint about a coordinate axis `σ e_k` of its frame: `(k, σ)`, so that
    /// the lean kinematics turns two columns instead of multiplying by Rodrigues' matrix.
    pub coordinate_axis: Option<(usize, f64)>,
    /// For an origin rotation about a coordinate axis `e_k` (zeros off its 2 × 2 block to
    /// rounding, as a URDF `rpy` with one non-zero angle gives): `(k, [O_uu, O_vu, O_uv, O_vv])`.
    pub origin_turn: Option<(usize, [f64; 4])>,
    /// The lower Cholesky factor L of the body's rotational inertia, `Ī = L Lᵀ`, when Ī is
    /// positive definite: the lean pass forms `R Ī Rᵀ` as `(R L)(R L)ᵀ`.
    pub inertia_factor: Option<Matrix3<f64>>,
}

impl JointConstants {
    fn of(j: &Joint, body: &Inertia) -> Self {
        let k = j.axis.cross_matrix();
        let a = j.axis.into_inner();
        let coordinate_axis = (0..3).find_map(|i| {
            let others_zero = (0..3).all(|o| o == i || a[o] == 0.0);
            (j.is_rotational() && others_zero && a[i].abs() == 1.0).then_some((i, a[i]))
        });
        let o = *j.origin.rotation.to_rotation_matrix().matrix();
        // To rounding: a quaternion's matrix gives w² + x² for the 1, not always 1.0 exactly
        // (the lean pass may differ from the recorded one by rounding).
        let near = |a: f64, b: f64| (a - b).abs() <= 4.0 * f64::EPSILON;
        let origin_turn = (0..3).find_map(|k| {
            let fixed = (0..3).all(|i| near(o[(i, k)], if i == k { 1.0 } else { 0.0 }) && near(o[(k, i)], o[(i, k)]));
            let (u, v) = ((k + 1) % 3, (k + 2) % 3);
            fixed.then_some((k, [o[(u, u)], o[(v, u)], o[(u, v)], o[(v, v)]]))
        });
        Self {
            origin_rotation: o,
            axis_cross: k,
            axis_cross_sq: k * k,
            coordinate_axis,
            origin_turn,
            inertia_factor: nalgebra::Cholesky::new(body.inertia).map(|c| c.l()),
        }
    }
}

/// Gravity used by URDF models unless overridden: −9.81 m/s² along world z.
pub const STANDARD_GRAVITY: Vector3<f64> = Vector3::new(0.0, 0.0, -9.81);

impl RobotModel {
    /// Builds a model from its parts, checking every number and name.
    ///
    /// `frames` must contain a frame named `tip`; `bodies[i]` is the inertia of the body moved by
    /// `joints[i]`, in that joint's frame. Joint names follow the URDF loader's rule (1 to
    /// [`crate::limits::MAX_JOINT_NAME_CHARS`] characters without white space, commas, quotes
    /// or control characters: they name CSV columns) and frame names have 1 to
    /// [`crate::limits::MAX_FRAME_NAME_CHARS`] characters and no control characters; no two
    /// joints, and no two frames, share a name. A joint's velocity and effort limits are > 0
    /// (infinite where there is none).
    pub fn new(
        name: impl Into<String>,
        joints: Vec<Joint>,
        bodies: Vec<Inertia>,
        frames: Vec<Frame>,
        tip: &str,
        gravity: Vector3<f64>,
    ) -> Result<Self, ModelError> {
        Self::assemble(
            "<code>",
            Position::START,
            name.into(),
            joints,
            bodies,
            frames,
            tip,
            gravity,
            Vec::new(),
        )
    }

    #[allow(clippy::too_many_arguments)]
    pub(crate) fn assemble(
        file: &str,
        at: Position,
        name: String,
        joints: Vec<Joint>,
        bodies: Vec<Inertia>,
        frames: Vec<Frame>,
        tip: &str,
        gravity: Vector3<f64>,
        excluded_joints: Vec<String>,
    ) -> Result<Self, ModelError> {
        let bad = |element, name: &str, field, reason: String| ModelError::Invalid {
            file: file.to_string(),
            at,
            element,
            name: name.to_string(),
            field,
            reason,
        };
        if joints.is_empty() {
            return Err(ModelError::NoMovingJoint {
                file: file.into(),
                at,
                root: "base".into(),
                tip: tip.into(),
            });
        }
        if joints.len() > crate::limits::MAX_DOF {
            return Err(bad(
                "robot",
                &name,
                "joints",
                format!("{} joints; at most {} are supported", joints.len(), crate::limits::MAX_DOF),
            ));
        }
        if joints.len() != bodies.len() {
            return Err(bad(
                "robot",
                &name,
                "bodies",
                format!("{} bodies for {} joints", bodies.len(), joints.len()),
            ));
        }
        let mut names = std::collections::HashSet::with_capacity(joints.len());
        for j in &joints {
            if !joint_name_is_plain(&j.name) {
                return Err(bad("joint", &j.name, "name", joint_name_rule()));
            }
            if !names.insert(j.name.as_str()) {
                return Err(bad("joint", &j.name, "name", "this name is used by another joint".into()));
            }
            check_joint(j).map_err(|(field, reason)| bad("joint", &j.name, field, reason))?;
        }
        let mut names = std::collections::HashSet::with_capacity(frames.len());
        for f in &frames {
            if !frame_name_is_plain(&f.name) {
                return Err(bad("frame", &f.name, "name", frame_name_rule()));
            }
            if !names.insert(f.name.as_str()) {
                return Err(bad("frame", &f.name, "name", "this name is used by another frame".into()));
            }
        }
        for (j, b) in joints.iter().zip(&bodies) {
            check_inertia(b).map_err(|(field, reason)| bad("link", &j.name, field, reason))?;
        }
        if !gravity.iter().all(|g| g.is_finite() && g.abs() <= 1e3) {
            return Err(bad("robot", &name, "gravity", "not finite within ±1000 m/s²".into()));
        }
        let tip_idx = frames.iter().position(|f| f.name == tip).ok_or_else(|| ModelError::UnknownFrame {
            file: file.into(),
            at,
            frame: tip.into(),
            available: frames.iter().take(20).map(|f| f.name.as_str()).collect::<Vec<_>>().join(", "),
        })?;
        if frames.iter().any(|f| f.body.is_some_and(|b| b >= joints.len())) {
            return Err(bad("robot", &name, "frames", "a frame refers to a body that does not exist".into()));
        }
        for f in &frames {
            check_placement(&f.placement).map_err(|r| bad("frame", &f.name, "placement", r))?;
        }
        Ok(Self {
            name,
            kinematics: joints.iter().zip(&bodies).map(|(j, b)| JointConstants::of(j, b)).collect(),
            joints,
            bodies,
            frames,
            tip: tip_idx,
            gravity,
            excluded_joints,
        })
    }

    /// The paper's planar 4R arm, identical to `robots/planar_4r.urdf`: four revolute joints
    /// about z, links of 0.5 m, a 0.5 kg point mass at each link's centre, the end effector `ee`
    /// at the end of link 4, gravity −9.81 m/s² along y (the arm moves in the vertical x-y
    /// plane).
    // The limits are the URDF's ±6.2832 rad, not 2π.
    #[allow(clippy::approx_constant)]
    pub fn planar_4r() -> Self {
        let link = 0.5;
        let mut joints = Vec::new();
        let mut bodies = Vec::new();
        let mut frames = Vec::new();
        for i in 0..4 {
            let x = if i == 0 { 0.0 } else { link };
            joints.push(
                Joint::revolute(format!("joint{}", i + 1), Isometry3::translation(x, 0.0, 0.0), Vector3::z()).with_limits(JointLimits {
                    lower: -6.2832,
                    upper: 6.2832,
                    velocity: 20.0,
                    effort: 200.0,
                }),
            );
            bodies.push(Inertia::point_mass(0.5, Vector3::new(link / 2.0, 0.0, 0.0)));
            frames.push(Frame {
                name: format!("link{}", i + 1),
                body: Some(i),
                placement: Isometry3::identity(),
            });
        }
        frames.insert(
            0,
            Frame {
                name: "base".into(),
                body: None,
                placement: Isometry3::identity(),
            },
        );
        frames.push(Frame {
            name: "ee".into(),
            body: Some(3),
            placement: Isometry3::translation(link, 0.0, 0.0),
        });
        Self::new("planar_4r", joints, bodies, frames, "ee", Vector3::new(0.0, -9.81, 0.0)).expect("the built-in 4R model is valid")
    }

    /// Loads the chain from the root link to the frame `tip` of a URDF file.
    ///
    /// Fixed joints are merged into their parent body (their links' inertias included, also off
    /// the chain, such as fixed fingers); moving joints off the chain, and everything beyond
    /// them, are left out and listed by [`RobotModel::excluded_joints`]. Gravity is
    /// [`STANDARD_GRAVITY`]; change it with [`RobotModel::with_gravity`].
    pub fn from_urdf_file(path: impl AsRef<std::path::Path>, tip: &str) -> Result<Self, ModelError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        let xml = read_bounded(path, crate::limits::MAX_URDF_BYTES).map_err(|e| match e {
            ReadError::Io(reason) => ModelError::Io {
                file: file.clone(),
                reason,
            },
            ReadError::TooLarge(bytes) => ModelError::TooLarge {
                file: file.clone(),
                bytes,
                limit: crate::limits::MAX_URDF_BYTES,
            },
        })?;
        urdf::from_urdf_str(&xml, tip, &file)
    }

    /// Like [`RobotModel::from_urdf_file`], from URDF text; `source_name` labels errors.
    pub fn from_urdf_str(xml: &str, tip: &str, source_name: &str) -> Result<Self, ModelError> {
        urdf::from_urdf_str(xml, tip, source_name)
    }

    /// The same model under another gravity vector (world frame, m/s²).
    pub fn with_gravity(mut self, gravity: Vector3<f64>) -> Result<Self, ModelError> {
        if let Some(&g) = gravity.iter().find(|g| !(g.is_finite() && g.abs() <= 1e3)) {
            return Err(ModelError::Invalid {
                file: "<code>".into(),
                at: Position::START,
                element: "robot",
                name: self.name.clone(),
                field: "gravity",
                reason: format!("{} is not a finite number within ±1000 m/s²", crate::text::num(g)),
            });
        }
        self.gravity = gravity;
        Ok(self)
    }

    /// The same model with another tip frame.
    pub fn with_tip(mut self, tip: &str) -> Result<Self, ModelError> {
        self.tip = self.frame_index(tip).ok_or_else(|| ModelError::UnknownFrame {
            file: self.name.clone(),
            at: Position::START,
            frame: tip.into(),
            available: self.frames.iter().take(20).map(|f| f.name.as_str()).collect::<Vec<_>>().join(", "),
        })?;
        Ok(self)
    }

    /// The model's name (the URDF robot's name).
    pub fn name(&self) -> &str {
        &self.name
    }
    /// Number of degrees of freedom (moving joints).
    pub fn nq(&self) -> usize {
        self.joints.len()
    }
    /// The kinematics' constants of each joint.
    pub(crate) fn joint_constants(&self) -> &[JointConstants] {
        &self.kinematics
    }

    /// The moving joints, from the base to the tip.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }
    /// `bodies()[i]` is the inertia of the body moved by joint `i`, in its joint frame.
    pub fn bodies(&self) -> &[Inertia] {
        &self.bodies
    }
    /// Every named frame (one per URDF link).
    pub fn frames(&self) -> &[Frame] {
        &self.frames
    }
    /// Index in [`RobotModel::frames`] of the frame called `name`, if there is one.
    pub fn frame_index(&self, name: &str) -> Option<usize> {
        self.frames.iter().position(|f| f.name == name)
    }
    /// The tip frame the tasks and [`Data::jacobian`](dynamics::Data) refer to.
    pub fn tip(&self) -> &Frame {
        &self.frames[self.tip]
    }
    /// Index of the tip frame in [`RobotModel::frames`].
    pub fn tip_index(&self) -> usize {
        self.tip
    }
    /// Gravity acceleration in the world (base) frame [m/s²].
    pub fn gravity(&self) -> Vector3<f64> {
        self.gravity
    }
    /// Moving joints of the URDF that are not on the chain to the tip (left out of the model).
    pub fn excluded_joints(&self) -> &[String] {
        &self.excluded_joints
    }
    /// Total mass of the moving bodies.
    pub fn total_mass(&self) -> f64 {
        self.bodies.iter().map(|b| b.mass).sum()
    }

    /// Checks a state vector (q, q̇ or τ) given by a user: right length, finite entries.
    pub fn check_vector(&self, what: &'static str, v: &[f64]) -> Result<(), StateError> {
        if v.len() != self.nq() {
            return Err(StateError::Length {
                what,
                expected: self.nq(),
                got: v.len(),
            });
        }
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(StateError::NotFinite {
                what,
                index: i,
                value: v[i],
            });
        }
        Ok(())
    }

    /// Checks a joint state (q, q̇) given by a user or measured, as the controller accepts it:
    /// the model's length, finite entries, each position within its joint's limits ±
    /// [`JOINT_LIMIT_MARGIN`](crate::limits::JOINT_LIMIT_MARGIN) (and within
    /// ±[`MAX_JOINT_POSITION`](crate::limits::MAX_JOINT_POSITION)), each speed within
    /// ±[`MAX_JOINT_SPEED`](crate::limits::MAX_JOINT_SPEED): the states the controller accepts
    /// (a scene's initial state is held to the same bounds at load).
    pub fn check_state(&self, q: &[f64], qd: &[f64]) -> Result<(), StateError> {
        self.check_state_within(["q", "qd"], q, qd, true)
    }

    /// [`Self::check_state`] with the two vectors' names (`q0`, `qd0`...), and with
    /// `joint_limits` false the bounds of a plant's state: any position within
    /// ±[`MAX_JOINT_POSITION`](crate::limits::MAX_JOINT_POSITION) (a plant can be driven past its
    /// limits, which the controller then reports as a fault), speeds as for the controller.
    pub(crate) fn check_state_within(&self, names: [&'static str; 2], q: &[f64], qd: &[f64], joint_limits: bool) -> Result<(), StateError> {
        use crate::limits::{JOINT_LIMIT_MARGIN, MAX_JOINT_POSITION, MAX_JOINT_SPEED};
        self.check_vector(names[0], q)?;
        self.check_vector(names[1], qd)?;
        let out = |what, index, value, (lower, upper)| {
            Err(StateError::OutOfRange {
                what,
                index,
                value,
                lower,
                upper,
            })
        };
        for (index, (j, &x)) in self.joints().iter().zip(q).enumerate() {
            let (lower, upper) = match joint_limits {
                true => (j.limits.lower - JOINT_LIMIT_MARGIN, j.limits.upper + JOINT_LIMIT_MARGIN),
                false => (-MAX_JOINT_POSITION, MAX_JOINT_POSITION),
            };
            let (lower, upper) = (lower.max(-MAX_JOINT_POSITION), upper.min(MAX_JOINT_POSITION));
            if !(lower..=upper).contains(&x) {
                return out(names[0], index, x, (lower, upper));
            }
        }
        match qd.iter().position(|x| x.abs() > MAX_JOINT_SPEED) {
            Some(index) => out(names[1], index, qd[index], (-MAX_JOINT_SPEED, MAX_JOINT_SPEED)),
            None => Ok(()),
        }
    }
}

/// A state vector that does not fit the model.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
#[non_exhaustive]
pub enum StateError {
    /// The vector's length is not the model's number of degrees of freedom.
    #[error("{what} has {got} entries, the model has {expected} degrees of freedom")]
    Length {
        /// The vector's name (`q`, `qd`, `tau`...).
        what: &'static str,
        /// The model's number of degrees of freedom.
        expected: usize,
        /// The vector's length.
        got: usize,
    },
    /// An entry is NaN or infinite.
    #[error("{what}[{index}] is {value}, not a finite number")]
    NotFinite {
        /// The vector's name (`q`, `qd`, `tau`...).
        what: &'static str,
        /// Index of the first entry that is not finite.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// An entry is outside its accepted range ([`RobotModel::check_state`]).
    #[error("{what}[{index}] = {value:e} is outside the accepted range [{lower:e}, {upper:e}]")]
    OutOfRange {
        /// The vector's name (`q`, `qd`...).
        what: &'static str,
        /// Index of the first entry out of range.
        index: usize,
        /// Its value (rad or m; rad/s or m/s).
        value: f64,
        /// The lowest accepted value, in the same unit.
        lower: f64,
        /// The highest accepted value, in the same unit.
        upper: f64,
    },
    /// The result is not a finite number at this state (inputs too large for the model).
    #[error("the {what} is not a finite number at this state")]
    NonFiniteResult {
        /// The quantity.
        what: &'static str,
    },
}

impl StateError {
    /// The name of the refused vector (`q`, `qd0`, `tau`...; for a result, the quantity).
    pub fn what(&self) -> &'static str {
        match self {
            StateError::Length { what, .. }
            | StateError::NotFinite { what, .. }
            | StateError::OutOfRange { what, .. }
            | StateError::NonFiniteResult { what } => what,
        }
    }
}

/// The rule for a moving joint's name, in words (it names CSV columns and MJCF joints).
pub(crate) fn joint_name_rule() -> String {
    format!(
        "a moving joint's name must be 1 to {} characters without spaces, commas, quotes or control characters (it names CSV columns)",
        crate::limits::MAX_JOINT_NAME_CHARS
    )
}

/// A moving joint's name: 1 to [`crate::limits::MAX_JOINT_NAME_CHARS`] characters, none of them
/// a control character, white space, `,` or `"` (the CSV header's separators and quotes). The
/// one rule of models built in code and loaded from URDF.
pub(crate) fn joint_name_is_plain(name: &str) -> bool {
    let n = name.chars().count();
    (1..=crate::limits::MAX_JOINT_NAME_CHARS).contains(&n)
        && !name.chars().any(|c| c.is_control() || c.is_whitespace() || c == ',' || c == '"')
}

/// The rule for a frame's name, in words.
pub(crate) fn frame_name_rule() -> String {
    format!(
        "a frame's name must have 1 to {} characters and no control characters",
        crate::limits::MAX_FRAME_NAME_CHARS
    )
}

/// A frame's name (a URDF link's, a pushed link's): 1 to
/// [`crate::limits::MAX_FRAME_NAME_CHARS`] characters, no control characters (it is looked up
/// by name and shown in messages and reports, one line each).
pub(crate) fn frame_name_is_plain(name: &str) -> bool {
    (1..=crate::limits::MAX_FRAME_NAME_CHARS).contains(&name.chars().count()) && !name.chars().any(char::is_control)
}

/// Checks a joint's numbers; returns the field and the reason.
fn check_joint(j: &Joint) -> Result<(), (&'static str, String)> {
    if !(j.axis.iter().all(|a| a.is_finite()) && (j.axis.norm() - 1.0).abs() <= 1e-9) {
        return Err((
            "axis",
            format!("the axis has norm {}: it must be a finite unit vector", j.axis.norm()),
        ));
    }
    check_placement(&j.origin).map_err(|r| ("origin", r))?;
    let l = &j.limits;
    if l.lower.is_nan() || l.upper.is_nan() || l.lower > l.upper || l.lower == f64::INFINITY || l.upper == f64::NEG_INFINITY {
        return Err((
            "limit",
            format!("lower {} and upper {} are not a range of positions", l.lower, l.upper),
        ));
    }
    // The explicit torque limits' rule (> 0); a URDF's 0, "not given", is loaded as ∞.
    if !(l.velocity > 0.0 && l.effort > 0.0) {
        return Err((
            "limit",
            format!(
                "velocity {} and effort {} must be > 0 (infinite where there is no limit)",
                l.velocity, l.effort
            ),
        ));
    }
    Ok(())
}

/// A placement given in code: finite, and its rotation a unit quaternion (to 1e-9).
fn check_placement(p: &Isometry3<f64>) -> Result<(), String> {
    let q = p.rotation.quaternion();
    if !p.translation.vector.iter().chain(q.coords.iter()).all(|a| a.is_finite()) {
        return Err("not finite".into());
    }
    if (q.norm() - 1.0).abs() > 1e-9 {
        return Err(format!("the rotation's quaternion has norm {}, not 1", q.norm()));
    }
    if p.translation.vector.iter().any(|x| x.abs() > crate::limits::MAX_POSITION) {
        return Err(format!("the translation is beyond ±{} m", crate::limits::MAX_POSITION));
    }
    Ok(())
}

/// Checks a body's inertia: finite mass ≥ 0, finite, symmetric, positive semi-definite.
fn check_inertia(b: &Inertia) -> Result<(), (&'static str, String)> {
    if !b.mass.is_finite() || b.mass < 0.0 {
        return Err(("mass", format!("{} is not a finite mass ≥ 0", b.mass)));
    }
    if !b.com.iter().all(|c| c.is_finite()) {
        return Err(("origin", "centre of mass not finite".into()));
    }
    if !b.inertia.iter().all(|c| c.is_finite()) {
        return Err(("inertia", "not finite".into()));
    }
    let scale = 1e-12 * (1.0 + b.inertia.abs().max());
    if (b.inertia - b.inertia.transpose()).abs().max() > scale {
        return Err(("inertia", "not symmetric".into()));
    }
    let eig = b.inertia.symmetric_eigenvalues();
    if eig.iter().any(|&e| e < -scale) {
        return Err((
            "inertia",
            format!(
                "not positive semi-definite (eigenvalues {:.3e}, {:.3e}, {:.3e})",
                eig[0], eig[1], eig[2]
            ),
        ));
    }
    // A rigid body's principal moments satisfy the triangle inequality I₁ + I₂ ≥ I₃ (as the
    // URDF loader checks of each link; sums and shifts of bodies keep it).
    if 2.0 * eig.max() > eig.sum() * (1.0 + 1e-6) + scale {
        return Err((
            "inertia",
            format!(
                "principal moments {:.4e}, {:.4e}, {:.4e} violate the triangle inequality (no rigid body has them)",
                eig[0], eig[1], eig[2]
            ),
        ));
    }
    if b.mass > crate::limits::MAX_GAIN || b.com.iter().any(|c| c.abs() > crate::limits::MAX_POSITION) {
        return Err(("mass", format!("mass {:e} kg or centre of mass beyond the limits", b.mass)));
    }
    Ok(())
}

/// Why a bounded read failed.
pub(crate) enum ReadError {
    Io(String),
    TooLarge(u64),
}

impl std::fmt::Display for ReadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ReadError::Io(r) => f.write_str(r),
            ReadError::TooLarge(b) => write!(f, "{b} bytes, too large"),
        }
    }
}

/// Reads a UTF-8 text file of at most `limit` bytes, without reading more than that.
pub(crate) fn read_bounded(path: &std::path::Path, limit: usize) -> Result<String, ReadError> {
    use std::io::Read;
    let f = std::fs::File::open(path).map_err(|e| ReadError::Io(e.to_string()))?;
    let meta = f.metadata().map_err(|e| ReadError::Io(e.to_string()))?;
    if meta.is_dir() {
        return Err(ReadError::Io("it is a folder".into()));
    }
    if meta.len() > limit as u64 {
        return Err(ReadError::TooLarge(meta.len()));
    }
    let mut bytes = Vec::new();
    f.take(limit as u64 + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| ReadError::Io(e.to_string()))?;
    if bytes.len() > limit {
        return Err(ReadError::TooLarge(bytes.len() as u64));
    }
    String::from_utf8(bytes).map_err(|e| ReadError::Io(format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to())))
}

/// `origin xyz rpy` of URDF as an isometry (roll about x, then pitch about y, then yaw about z,
/// in fixed axes: R = Rz(yaw) Ry(pitch) Rx(roll)).
pub fn pose_from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

#[cfg(test)]
mod tests {
    /// The Panda's joints all turn about their z axis, and every origin is a rotation about one
    /// coordinate axis: the mass matrix's lean pass takes its two-column turns everywhere.
    #[test]
    fn the_pandas_joints_and_origins_are_coordinate_turns() {
        let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/robots/panda_arm.urdf");
        let model = super::RobotModel::from_urdf_file(urdf, "panda_hand_tcp").unwrap();
        for (j, k) in model.joints().iter().zip(model.joint_constants()) {
            assert_eq!(k.coordinate_axis, Some((2, 1.0)), "{}", j.name);
            assert!(k.origin_turn.is_some(), "{}: origin {:?}", j.name, k.origin_rotation);
        }
    }
}
