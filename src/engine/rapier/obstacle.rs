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
            ObstacleHandle::fixed(world, builder.position(pose).build())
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

/// An obstacle in the world: its collider and, for a kinematic one, its body. The collider's
/// `user_data` holds the obstacle's mark, which [`ObstacleHandle::is_in`] and
/// [`ObstacleHandle::remove`] check: another world's collider under the same handle (a world
/// replaced) is not this obstacle's.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ObstacleHandle {
    /// The obstacle's collider.
    pub collider: ColliderHandle,
    /// Its kinematic body; `None` for a fixed obstacle (a collider without a body).
    pub body: Option<RigidBodyHandle>,
    /// This obstacle's mark, also in its collider's `user_data`.
    mark: u128,
}

/// Marks of the obstacles inserted in this process (one each; arms count apart).
static OBSTACLES_INSERTED: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);

fn next_mark() -> u128 {
    // The high bit tells obstacles' marks from arms'.
    (1 << 127) | u128::from(OBSTACLES_INSERTED.fetch_add(1, std::sync::atomic::Ordering::Relaxed))
}

impl ObstacleHandle {
    /// A kinematic (position-based) body at `pose` carrying `collider`.
    pub fn kinematic(world: &mut PhysicsWorld, mut collider: Collider, pose: Pose) -> Self {
        let mark = next_mark();
        collider.user_data = mark;
        let body = world.insert_body(RigidBodyBuilder::kinematic_position_based().pose(pose).build());
        let collider = world.insert_collider(collider, Some(body));
        ObstacleHandle {
            collider,
            body: Some(body),
            mark,
        }
    }

    /// A fixed obstacle: `collider` without a body.
    fn fixed(world: &mut PhysicsWorld, mut collider: Collider) -> Self {
        let mark = next_mark();
        collider.user_data = mark;
        ObstacleHandle {
            collider: world.insert_collider(collider, None),
            body: None,
            mark,
        }
    }

    /// Whether the obstacle is in `world` (its collider there, with its mark).
    pub fn is_in(&self, world: &PhysicsWorld) -> bool {
        world.colliders.get(self.collider).is_some_and(|c| c.user_data == self.mark)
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

    /// Removes the obstacle from the world; nothing where it is not in `world` (another
    /// world's collider under its handle is left alone).
    pub fn remove(&self, world: &mut PhysicsWorld) {
        if !self.is_in(world) {
            return;
        }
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
