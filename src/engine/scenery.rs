//! What a sampled plant is made of besides the arm's model, as plain data: the arm's options
//! (base, capsule radius, armature) and the obstacles. The rapier engine builds them
//! (`crate::engine::rapier`); without it they can still be read and checked.

use crate::error::{FieldError, check_range};
use crate::limits::{MAX_ANGLE, MAX_POSITION, OBSTACLE_SIZE_RANGE};
use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

/// Options of the rapier arm.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmParams {
    /// Position of the arm's base in the world \[m\] (the base is not rotated, so the model's
    /// gravity is the world's).
    #[serde(default)]
    pub base: [f64; 3],
    /// Radius of the capsules generated along the links \[m\].
    #[serde(default = "default_radius")]
    pub link_radius: f64,
    /// Armature added to every joint [kg m²] (0: none). Documented remedy for stiff arms.
    #[serde(default)]
    pub armature: f64,
}

fn default_radius() -> f64 {
    0.03
}

impl ArmParams {
    /// Checks the numbers against [`crate::limits`].
    pub fn validate(&self) -> Result<(), FieldError> {
        use crate::limits::{LINK_RADIUS_RANGE, MAX_GAIN, MAX_POSITION};
        for x in self.base {
            check_range("base", x, -MAX_POSITION, MAX_POSITION, " m")?;
        }
        check_range("link_radius", self.link_radius, LINK_RADIUS_RANGE.0, LINK_RADIUS_RANGE.1, " m")?;
        check_range("armature", self.armature, 0.0, MAX_GAIN, " kg m²")
    }
}

impl Default for ArmParams {
    fn default() -> Self {
        Self {
            base: [0.0; 3],
            link_radius: default_radius(),
            armature: 0.0,
        }
    }
}

/// An obstacle shape.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum ObstacleShape {
    /// A box, centred on the obstacle's position.
    Cuboid {
        /// Half of its size along local x, y, z \[m\].
        half_extents: [f64; 3],
    },
    /// A sphere.
    Ball {
        /// Its radius \[m\].
        radius: f64,
    },
    /// Along local z, between `-half_height` and `+half_height`.
    Capsule {
        /// Half the length of its axis segment \[m\].
        half_height: f64,
        /// Its radius \[m\].
        radius: f64,
    },
    /// The half-space below the plane through `position` with the outward normal `normal`.
    HalfSpace {
        /// The outward normal (finite, non-zero; need not be unit).
        normal: [f64; 3],
    },
}

/// One waypoint of a kinematic obstacle's script: its pose at time `t`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseWaypoint {
    /// Time \[s\].
    pub t: f64,
    /// Position in the world \[m\].
    pub position: [f64; 3],
    /// Rotation as roll, pitch, yaw \[rad\].
    #[serde(default)]
    pub rpy: [f64; 3],
}

/// An obstacle at a pose (position and rotation as roll, pitch, yaw). With `script`, it is a
/// kinematic body moved through the waypoints (linear in position and roll/pitch/yaw, held
/// before the first and after the last), pushing whatever it meets.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Obstacle {
    /// Its shape.
    pub shape: ObstacleShape,
    /// Position in the world \[m\] (unused with a script).
    #[serde(default)]
    pub position: [f64; 3],
    /// Rotation as roll, pitch, yaw \[rad\] (unused with a script).
    #[serde(default)]
    pub rpy: [f64; 3],
    /// Friction coefficient of its collider (dimensionless, default 0).
    #[serde(default)]
    pub friction: f64,
    /// Waypoints of a kinematic obstacle, in increasing time (empty: fixed).
    #[serde(default)]
    pub script: Vec<PoseWaypoint>,
}

fn check_size(field: &str, x: f64) -> Result<(), FieldError> {
    check_range(field, x, OBSTACLE_SIZE_RANGE.0, OBSTACLE_SIZE_RANGE.1, " m")
}

fn check_pose(field: &str, position: &[f64; 3], rpy: &[f64; 3]) -> Result<(), FieldError> {
    for &x in position {
        check_range(&format!("{field}position"), x, -MAX_POSITION, MAX_POSITION, " m")?;
    }
    for &x in rpy {
        check_range(&format!("{field}rpy"), x, -MAX_ANGLE, MAX_ANGLE, " rad")?;
    }
    Ok(())
}

impl ObstacleShape {
    /// Checks the dimensions against [`crate::limits::OBSTACLE_SIZE_RANGE`].
    pub fn validate(&self) -> Result<(), FieldError> {
        match self {
            ObstacleShape::Cuboid { half_extents } => half_extents.iter().try_for_each(|x| check_size("half_extents", *x)),
            ObstacleShape::Ball { radius } => check_size("radius", *radius),
            ObstacleShape::Capsule { half_height, radius } => {
                check_size("half_height", *half_height)?;
                check_size("radius", *radius)
            }
            ObstacleShape::HalfSpace { normal } => crate::error::check_direction("normal", normal).map(|_| ()),
        }
    }
}

impl Obstacle {
    /// A fixed obstacle of `shape` at `position`, frictionless.
    pub fn fixed(shape: ObstacleShape, position: [f64; 3]) -> Self {
        Self {
            shape,
            position,
            rpy: [0.0; 3],
            friction: 0.0,
            script: Vec::new(),
        }
    }

    /// Checks every number; the error names the field.
    pub fn validate(&self) -> Result<(), FieldError> {
        self.shape.validate().map_err(|e| e.within("shape"))?;
        check_pose("", &self.position, &self.rpy)?;
        check_range("friction", self.friction, 0.0, 1e3, "")?;
        if self.script.len() > crate::limits::MAX_SAMPLES {
            return Err(FieldError::new(
                "script",
                format!("{} waypoints; at most {}", self.script.len(), crate::limits::MAX_SAMPLES),
            ));
        }
        for (i, w) in self.script.iter().enumerate() {
            let field = format!("script[{i}]");
            check_range(&format!("{field}.t"), w.t, -crate::limits::MAX_TIME, crate::limits::MAX_TIME, " s")?;
            check_pose(&format!("{field}."), &w.position, &w.rpy)?;
            if i > 0 && w.t <= self.script[i - 1].t {
                return Err(FieldError::new(format!("{field}.t"), "waypoint times must increase"));
            }
        }
        Ok(())
    }

    /// The pose at time `t`: the fixed pose, or the script's.
    pub fn pose_at(&self, t: f64) -> Isometry3<f64> {
        let (position, rpy) = match self.script.as_slice() {
            [] => (self.position, self.rpy),
            // A time that is not a number holds the first pose.
            [first, ..] if t.is_nan() || t <= first.t => (first.position, first.rpy),
            [.., last] if t >= last.t => (last.position, last.rpy),
            points => {
                let k = points.partition_point(|w| w.t <= t).clamp(1, points.len() - 1);
                let (a, b) = (&points[k - 1], &points[k]);
                let s = (t - a.t) / (b.t - a.t);
                let mix = |x: &[f64; 3], y: &[f64; 3]| [0, 1, 2].map(|i| x[i] + s * (y[i] - x[i]));
                (mix(&a.position, &b.position), mix(&a.rpy, &b.rpy))
            }
        };
        crate::model::pose_from_xyz_rpy(position, rpy)
    }
}

/// A pose given in code (an app's [`Isometry3`]): every coordinate within ±[`crate::limits::MAX_POSITION`]
/// and a finite unit rotation (a quaternion built unchecked may be neither).
#[cfg(feature = "bevy")]
pub(crate) fn check_isometry(field: &str, pose: &Isometry3<f64>) -> Result<(), FieldError> {
    for &x in pose.translation.vector.iter() {
        check_range(field, x, -crate::limits::MAX_POSITION, crate::limits::MAX_POSITION, " m")?;
    }
    crate::control::check_unit_quaternion(field, pose.rotation.quaternion())
}
