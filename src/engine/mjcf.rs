//! The MJCF (MuJoCo's XML) of an arm and its world, written from the crate's own
//! [`RobotModel`], so that MuJoCo runs exactly the chain the controller and the other engines
//! use: each body's `inertial` (mass, centre of mass, full inertia about it), hinge and slide
//! joints on the model's axes with no armature (unless the scene sets one), damping or friction
//! loss and no joint limits (the other engines do not enforce them either), capsule geoms along
//! the links like the rapier arm's, with no contact between links, and the obstacles as world
//! geoms — the scripted ones as mocap bodies. Plain text: every build can write it.

use super::scenery::{ArmParams, Obstacle, ObstacleShape};
use crate::error::{FieldError, check_physics_step, check_solver_iterations};
use crate::model::{JointKind, RobotModel};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::fmt::Write;

/// MuJoCo's integrators (`<option integrator=...>`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum MujocoIntegrator {
    /// Classic fourth-order Runge–Kutta: it integrates the arm's continuous response to the
    /// held torque, which makes a little energy against the controller's sampled books (the
    /// 4R arm's first period from rest: 1.3e-7 J, booked as the engine's part).
    RK4,
    /// Semi-implicit Euler (MuJoCo's default, and rapier's scheme).
    #[default]
    Euler,
    /// Implicit in the velocity-dependent forces, without their Coriolis part.
    ImplicitFast,
}

impl MujocoIntegrator {
    /// The attribute value MuJoCo reads.
    pub fn mjcf_name(self) -> &'static str {
        match self {
            MujocoIntegrator::RK4 => "RK4",
            MujocoIntegrator::Euler => "Euler",
            MujocoIntegrator::ImplicitFast => "implicitfast",
        }
    }
}

/// What the MJCF needs besides the model: the arm's options, the obstacles, the physics step.
#[derive(Clone, Debug)]
pub struct MjcfWorld<'a> {
    /// Base position, link radius, armature.
    pub arm: &'a ArmParams,
    /// The world's obstacles (scripted ones become mocap bodies, in order).
    pub obstacles: &'a [Obstacle],
    /// The physics step \[s\].
    pub timestep: f64,
    /// The integrator.
    pub integrator: MujocoIntegrator,
    /// Constraint-solver iterations.
    pub iterations: usize,
}

impl MjcfWorld<'_> {
    /// Checks the world with the checks of the plants that take it: the arm's options
    /// ([`ArmParams::validate`]), every obstacle ([`Obstacle::validate`]), the physics step (as
    /// a rapier world's) and the solver iterations against [`crate::limits`]; the error names
    /// the field (`timestep`, `iterations`, `arm.<field>`, `obstacles[i].<field>`).
    pub fn validate(&self) -> Result<(), FieldError> {
        check_physics_step("timestep", self.timestep)?;
        check_solver_iterations("iterations", self.iterations)?;
        self.arm.validate().map_err(|e| e.within("arm"))?;
        for (i, o) in self.obstacles.iter().enumerate() {
            o.validate().map_err(|e| e.within(&format!("obstacles[{i}]")))?;
        }
        Ok(())
    }
}

/// The collision bits: links (`contype` 2, `conaffinity` 1) touch obstacles (`contype` 1,
/// `conaffinity` 2) and nothing else (MuJoCo pairs two geoms when either's `contype` meets the
/// other's `conaffinity`).
const LINK_BITS: &str = r#"contype="2" conaffinity="1""#;
const OBSTACLE_BITS: &str = r#"contype="1" conaffinity="2""#;

/// The MJCF of `model`'s arm in `world`: body `i + 1` is the model's body `i` (body 0 is
/// MuJoCo's world), joint `i` the model's joint `i`, and mocap body `k` (body `n + 1 + k`) the
/// `k`-th scripted obstacle. Refused, before any text is written, for a world that fails
/// [`MjcfWorld::validate`] (the model checked its own numbers when it was built).
pub fn arm_mjcf(model: &RobotModel, world: &MjcfWorld) -> Result<String, FieldError> {
    world.validate()?;
    Ok(validated_mjcf(model, world))
}

/// [`arm_mjcf`] of a world that passed [`MjcfWorld::validate`] (for a caller that had to check
/// it before, so that it is checked once).
pub(super) fn validated_mjcf(model: &RobotModel, world: &MjcfWorld) -> String {
    let g = model.gravity();
    let mut x = String::with_capacity(4096);
    let _ = writeln!(x, r#"<mujoco model="{}">"#, escape(model.name()));
    // Inertias are the model's (not from the geoms), angles in radians, no automatic limits.
    x.push_str(
        r#"  <compiler angle="radian" inertiafromgeom="false" autolimits="false" balanceinertia="false" boundmass="0" boundinertia="0"/>"#,
    );
    x.push('\n');
    let _ = writeln!(
        x,
        r#"  <option timestep="{}" integrator="{}" iterations="{}" gravity="{} {} {}"/>"#,
        num(world.timestep),
        world.integrator.mjcf_name(),
        world.iterations,
        num(g.x),
        num(g.y),
        num(g.z)
    );
    x.push_str("  <worldbody>\n");
    // The chain first: MuJoCo numbers bodies in the order they are written, so that link i is
    // body i + 1 whatever obstacles follow.
    write_chain(&mut x, model, world.arm);
    for o in world.obstacles.iter().filter(|o| o.script.is_empty()) {
        let pose = o.pose_at(0.0);
        let _ = writeln!(x, "    {}", obstacle_geom(o, &pose));
    }
    for o in world.obstacles.iter().filter(|o| !o.script.is_empty()) {
        let pose = o.pose_at(0.0);
        let _ = writeln!(x, r#"    <body mocap="true" {}>"#, placement(&pose));
        let _ = writeln!(x, "      {}", obstacle_geom(o, &Isometry3::identity()));
        x.push_str("    </body>\n");
    }
    x.push_str("  </worldbody>\n</mujoco>\n");
    x
}

/// The chain: one nested body per joint, placed at the joint's origin (the first one offset by
/// the base), the joint at the body's origin along its axis.
fn write_chain(x: &mut String, model: &RobotModel, arm: &ArmParams) {
    let n = model.nq();
    for (i, (joint, body)) in model.joints().iter().zip(model.bodies()).enumerate() {
        let indent = "  ".repeat(i + 2);
        let mut origin = joint.origin;
        if i == 0 {
            origin.translation.vector += Vector3::from(arm.base);
        }
        let _ = writeln!(x, r#"{indent}<body name="link{i}" {}>"#, placement(&origin));
        let kind = match joint.kind {
            JointKind::Revolute | JointKind::Continuous => "hinge",
            JointKind::Prismatic => "slide",
        };
        let a = joint.axis;
        let _ = writeln!(
            x,
            r#"{indent}  <joint name="{}" type="{kind}" pos="0 0 0" axis="{} {} {}" limited="false" armature="{}" damping="0" frictionloss="0"/>"#,
            escape(&joint.name),
            num(a.x),
            num(a.y),
            num(a.z),
            num(arm.armature)
        );
        let c = body.com;
        let j = &mujoco_inertia(&body.inertia);
        // fullinertia: Ixx Iyy Izz Ixy Ixz Iyz about the centre of mass, body axes.
        let _ = writeln!(
            x,
            r#"{indent}  <inertial pos="{} {} {}" mass="{}" fullinertia="{} {} {} {} {} {}"/>"#,
            num(c.x),
            num(c.y),
            num(c.z),
            num(body.mass.max(MIN_MASS)),
            num(j[(0, 0)]),
            num(j[(1, 1)]),
            num(j[(2, 2)]),
            num(j[(0, 1)]),
            num(j[(0, 2)]),
            num(j[(1, 2)])
        );
        // The rapier arm's capsule: from this joint to the next one (or to the tip).
        let end = if i + 1 < n {
            model.joints()[i + 1].origin.translation.vector
        } else {
            model.tip().placement.translation.vector
        };
        let r = num(arm.link_radius);
        if end.norm() > 1e-6 {
            let _ = writeln!(
                x,
                r#"{indent}  <geom type="capsule" fromto="0 0 0 {} {} {}" size="{r}" {LINK_BITS} condim="1" friction="0 0 0" mass="0"/>"#,
                num(end.x),
                num(end.y),
                num(end.z)
            );
        } else {
            let _ = writeln!(
                x,
                r#"{indent}  <geom type="sphere" size="{r}" {LINK_BITS} condim="1" friction="0 0 0" mass="0"/>"#
            );
        }
    }
    for i in (0..n).rev() {
        let _ = writeln!(x, "{}</body>", "  ".repeat(i + 2));
    }
}

/// The smallest mass MuJoCo is given \[kg\]: it refuses a moving body without mass, so a
/// massless link (a frame the model allows) gets this much, which moves M by about 1e-15.
pub const MIN_MASS: f64 = 1e-14;

/// The smallest principal inertia MuJoCo is given \[kg m²\]: it refuses a body whose inertia is
/// not positive definite, so a point mass (the paper's 4R arm) gets this much about every axis,
/// which moves M by about 1e-13 relative (the 4R arm: 3e-13).
pub const MIN_INERTIA: f64 = 1e-14;

/// The inertia MuJoCo is given: the model's, shifted by `δ I` where MuJoCo would refuse it —
/// a principal moment below [`MIN_INERTIA`] (the model accepts round-off negatives) or moments
/// `A + B < C` (the model accepts a 1e-6 relative violation); `δ` is the least that satisfies
/// both, so M moves by about δ.
fn mujoco_inertia(i: &nalgebra::Matrix3<f64>) -> nalgebra::Matrix3<f64> {
    let mut e: Vec<f64> = i.symmetric_eigenvalues().iter().copied().collect();
    e.sort_by(f64::total_cmp);
    let (a, b, c) = (e[0], e[1], e[2]);
    let positive = MIN_INERTIA - a;
    let triangle = c - a - b + MIN_INERTIA;
    let delta = positive.max(triangle).max(0.0);
    if delta > 0.0 {
        i + nalgebra::Matrix3::identity() * delta
    } else {
        *i
    }
}

/// An obstacle's geom at `pose` (relative to its body): frictionless ones with normal contact
/// only, the others with sliding friction.
fn obstacle_geom(o: &Obstacle, pose: &Isometry3<f64>) -> String {
    // rapier averages the two colliders' coefficients and the links have none: a contact with
    // an obstacle of friction μ slides with μ/2 there, so MuJoCo (which takes the larger of the
    // pair) is given μ/2.
    let contact = if o.friction > 0.0 {
        format!(r#"condim="3" friction="{} 0 0""#, num(0.5 * o.friction))
    } else {
        r#"condim="1" friction="0 0 0""#.to_string()
    };
    let shape = match &o.shape {
        ObstacleShape::Cuboid { half_extents: h } => format!(r#"type="box" size="{} {} {}""#, num(h[0]), num(h[1]), num(h[2])),
        ObstacleShape::Ball { radius } => format!(r#"type="sphere" size="{}""#, num(*radius)),
        ObstacleShape::Capsule { half_height, radius } => {
            format!(r#"type="capsule" size="{} {}""#, num(*radius), num(*half_height))
        }
        ObstacleShape::HalfSpace { normal } => {
            // MuJoCo's plane is the half-space below local z = 0: turn z onto the normal.
            let n = Vector3::from(*normal).normalize();
            let turn = UnitQuaternion::rotation_between(&Vector3::z(), &n)
                .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI));
            let plane = Isometry3::from_parts(pose.translation, pose.rotation * turn);
            return format!(
                r#"<geom type="plane" size="0 0 1" {} {OBSTACLE_BITS} {contact}/>"#,
                placement(&plane)
            );
        }
    };
    format!(r#"<geom {shape} {} {OBSTACLE_BITS} {contact}/>"#, placement(pose))
}

/// `pos="…" quat="w x y z"` of a placement.
fn placement(p: &Isometry3<f64>) -> String {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    format!(
        r#"pos="{} {} {}" quat="{} {} {} {}""#,
        num(t.x),
        num(t.y),
        num(t.z),
        num(q.w),
        num(q.i),
        num(q.j),
        num(q.k)
    )
}

/// A number MuJoCo reads back bit for bit (Rust's shortest round-trip form; MuJoCo parses
/// with `strtod`).
fn num(x: f64) -> String {
    format!("{x:e}")
}

/// XML attribute text.
fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('"', "&quot;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
