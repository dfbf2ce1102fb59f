//! Obstacles in the rapier world: fixed colliders, or kinematic bodies moved by a script or by
//! the user. Their dimensions were checked against [`crate::limits`] before parry sees them
//! ([`Obstacle::validate`]), and an obstacle that intersects the arm at the start is refused.

use super::arm::RapierArm;
use super::pose_of;
use crate::engine::scenery::Obstacle;
use nalgebra::Isometry3;
use rapier3d_f64::prelude::*;

impl Obstacle {
    /// Inserts the obstacle into the world at its pose at t = 0: a collider without a body
    /// (fixed), or on a kinematic body when it has a script.
    pub fn insert(&self, world: &mut PhysicsWorld) -> ObstacleHandle {
        let pose = pose_of(&self.pose_at(0.0));
        let builder = ColliderBuilder::new(self.shape.shape()).friction(self.friction).restitution(0.0);
        if self.script.is_empty() {
            let collider = world.insert_collider(builder.position(pose).build(), None);
            ObstacleHandle { collider, body: None }
        } else {
            ObstacleHandle::kinematic(world, builder.build(), pose)
        }
    }

    /// Inserts the obstacle as a kinematic body at `pose`, to be moved by the caller with
    /// [`ObstacleHandle::set_next_pose`].
    pub fn insert_kinematic(&self, world: &mut PhysicsWorld, pose: &Isometry3<f64>) -> ObstacleHandle {
        let collider = ColliderBuilder::new(self.shape.shape())
            .friction(self.friction)
            .restitution(0.0)
            .build();
        ObstacleHandle::kinematic(world, collider, pose_of(pose))
    }

    /// The first link of `arm` that the obstacle intersects at the arm's current pose.
    pub fn intersecting_link(&self, world: &PhysicsWorld, arm: &RapierArm) -> Option<usize> {
        arm.touching(world, &pose_of(&self.pose_at(0.0)), self.shape.shape().as_ref())
    }
}

/// An obstacle in the world: its collider and, for a kinematic one, its body.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ObstacleHandle {
    /// The obstacle's collider.
    pub collider: ColliderHandle,
    /// Its kinematic body; `None` for a fixed obstacle (a collider without a body).
    pub body: Option<RigidBodyHandle>,
}

impl ObstacleHandle {
    /// A kinematic (position-based) body at `pose` carrying `collider`.
    pub fn kinematic(world: &mut PhysicsWorld, collider: Collider, pose: Pose) -> Self {
        let body = world.insert_body(RigidBodyBuilder::kinematic_position_based().pose(pose).build());
        let collider = world.insert_collider(collider, Some(body));
        ObstacleHandle {
            collider,
            body: Some(body),
        }
    }

    /// Moves a kinematic obstacle to `pose` over the next physics step (rapier gives it the
    /// velocity that gets it there, so it pushes what it meets); a fixed one is teleported.
    pub fn set_next_pose(&self, world: &mut PhysicsWorld, pose: &Isometry3<f64>) {
        match self.body.and_then(|b| world.bodies.get_mut(b)) {
            Some(rb) => rb.set_next_kinematic_position(pose_of(pose)),
            None => {
                if let Some(c) = world.colliders.get_mut(self.collider) {
                    c.set_position(pose_of(pose));
                }
            }
        }
    }

    /// Removes the obstacle from the world.
    pub fn remove(&self, world: &mut PhysicsWorld) {
        match self.body {
            Some(b) => {
                world.remove_body(b);
            }
            None => {
                world.remove_collider(self.collider);
            }
        }
    }
}
