//! Shapes in the world and the arm's link capsules as parry (f64) shapes: what the rapier plant
//! collides and what the controller's distance queries to people measure, defined once.

use crate::error::{FieldError, check_range};
use crate::limits::OBSTACLE_SIZE_RANGE;
use nalgebra::{Isometry3, Vector3};
use parry3d_f64::math::{Pose, Rotation, Vector};
use parry3d_f64::shape::SharedShape;
use serde::{Deserialize, Serialize};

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

fn check_size(field: &str, x: f64) -> Result<(), FieldError> {
    check_range(field, x, OBSTACLE_SIZE_RANGE.0, OBSTACLE_SIZE_RANGE.1, " m")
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

    /// The radius of the smallest sphere about the shape's centre that holds it \[m\] (infinite
    /// for a half-space).
    pub fn bounding_radius(&self) -> f64 {
        match self {
            ObstacleShape::Cuboid { half_extents: h } => (h[0] * h[0] + h[1] * h[1] + h[2] * h[2]).sqrt(),
            ObstacleShape::Ball { radius } => *radius,
            ObstacleShape::Capsule { half_height, radius } => half_height + radius,
            ObstacleShape::HalfSpace { .. } => f64::INFINITY,
        }
    }

    /// The parry shape.
    pub(crate) fn shape(&self) -> SharedShape {
        match self {
            ObstacleShape::Cuboid { half_extents: h } => SharedShape::cuboid(h[0], h[1], h[2]),
            ObstacleShape::Ball { radius } => SharedShape::ball(*radius),
            ObstacleShape::Capsule { half_height, radius } => SharedShape::capsule_z(*half_height, *radius),
            ObstacleShape::HalfSpace { normal } => SharedShape::halfspace(glam(&Vector3::from(*normal).normalize())),
        }
    }
}

/// The end of link `i`'s capsule in its body frame: the next joint's origin, or the tip's for
/// the last link (the capsule runs from the body origin to it).
pub(crate) fn link_end(model: &super::RobotModel, i: usize) -> Vector3<f64> {
    match model.joints().get(i + 1) {
        Some(next) => next.origin.translation.vector,
        None => model.tip().placement.translation.vector,
    }
}

/// Link `i`'s collision shape: a capsule of `radius` from the body origin to [`link_end`], or a
/// ball where the two coincide.
pub(crate) fn link_shape(model: &super::RobotModel, i: usize, radius: f64) -> SharedShape {
    let end = link_end(model, i);
    if end.norm() > 1e-6 {
        SharedShape::capsule(Vector::ZERO, glam(&end), radius)
    } else {
        SharedShape::ball(radius)
    }
}

/// A nalgebra vector as parry's (glam) vector.
#[inline]
pub(crate) fn glam(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

/// Parry's (glam) vector as nalgebra's.
#[inline]
pub(crate) fn na(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

/// A nalgebra isometry as parry's pose.
pub(crate) fn parry_pose(iso: &Isometry3<f64>) -> Pose {
    let q = iso.rotation.coords;
    let t = iso.translation.vector;
    Pose::from_parts(Vector::new(t.x, t.y, t.z), Rotation::from_xyzw(q.x, q.y, q.z, q.w))
}
