//! People in the rapier world (`human_contact.md`): each body region a dynamic body of its
//! effective mass, translating only and without gravity, pulled by a spring-damper towards an
//! anchor on its scripted path; and the books of its contacts with the arms, apart from the
//! obstacles': the force on the person and the work that force does on the person's body,
//! `∫ F_c · v_H dt`, over each contact.

use super::{pose_of, to_glam, to_na};
use crate::engine::scenery::Human;
use nalgebra::Vector3;
use rapier3d_f64::prelude::*;

/// A person in the world: its description, body and collider, and the books of its contacts.
#[derive(Clone, Debug)]
pub struct HumanRig {
    pub(crate) human: Human,
    pub(crate) body: RigidBodyHandle,
    pub(crate) collider: ColliderHandle,
    /// Its rotation, held (the body does not rotate).
    pub(crate) rotation: nalgebra::UnitQuaternion<f64>,
    pub(crate) books: ContactBooks,
}

/// What the arms' contacts did to one person over the current period and contact.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ContactBooks {
    /// The largest force of one link's contact on the person in a substep of the period \[N\]
    /// (a hand pinched between two links shows the larger of the two, not their vector sum).
    pub force: f64,
    /// Work of the contact forces on the person's body over the current contact \[J\] (zero
    /// outside contacts).
    pub transferred: f64,
    /// A contact acted in this period.
    pub in_contact: bool,
}

impl HumanRig {
    /// Inserts `human` into `world` at its initial pose, at rest.
    pub(crate) fn insert(world: &mut PhysicsWorld, human: Human) -> Self {
        let start = human.initial_pose();
        let body = RigidBodyBuilder::dynamic()
            .pose(pose_of(&start))
            .additional_mass(human.region.mass)
            .lock_rotations()
            .gravity_scale(0.0)
            .can_sleep(false)
            .build();
        let body = world.insert_body(body);
        let collider = ColliderBuilder::new(human.shape.shape())
            .density(0.0)
            .friction(0.0)
            .restitution(0.0)
            .build();
        let collider = world.insert_collider(collider, Some(body));
        HumanRig {
            human,
            body,
            collider,
            rotation: start.rotation,
            books: ContactBooks::default(),
        }
    }

    /// The person's description.
    pub fn human(&self) -> &Human {
        &self.human
    }
    /// Its rigid body.
    pub fn body(&self) -> RigidBodyHandle {
        self.body
    }
    /// The books of its contacts in the last period.
    pub fn books(&self) -> &ContactBooks {
        &self.books
    }

    /// The body's position and velocity (world) \[m, m/s\].
    pub fn motion(&self, world: &PhysicsWorld) -> (Vector3<f64>, Vector3<f64>) {
        world.bodies.get(self.body).map_or((Vector3::zeros(), Vector3::zeros()), |rb| {
            (to_na(rb.translation()), to_na(rb.linvel()))
        })
    }

    /// Before a period's substeps: the period's force and contact flag zeroed.
    pub(crate) fn begin_period(&mut self) {
        self.books.force = 0.0;
        self.books.in_contact = false;
    }

    /// Before the substep starting at `t`: the tether force `k (p_a − p) + c (v_a − v)`.
    pub(crate) fn pull(&self, world: &mut PhysicsWorld, t: f64) {
        let h = &self.human;
        let (k, c) = (h.tether.stiffness, h.tether_damping());
        let Some(rb) = world.bodies.get_mut(self.body) else { return };
        let (p, v) = (to_na(rb.translation()), to_na(rb.linvel()));
        let f = k * (h.anchor(t) - p) + c * (h.anchor_velocity(t) - v);
        rb.reset_forces(false);
        rb.add_force(to_glam(&f), true);
    }

    /// After a substep of length `h`: the forces of the arms' contacts on the person (the
    /// negative of theirs on the arms), the largest one link's contact exerts, and the work of
    /// their sum `h F · v⁺` (rapier's integrator moves the body by `h v⁺`), added to the current
    /// contact's. With several arms in the world, these are all the arms' contacts together.
    pub(crate) fn after_substep(&mut self, world: &PhysicsWorld, arm_colliders: &[ColliderHandle], h: f64) {
        let (mut net, mut largest, mut touching) = (Vector3::zeros(), 0.0f64, false);
        for pair in world.narrow_phase.contact_pairs_with(self.collider) {
            let person_is_1 = pair.collider1 == self.collider;
            let other = if person_is_1 { pair.collider2 } else { pair.collider1 };
            if !arm_colliders.contains(&other) {
                continue;
            }
            // The solver pushes collider 1 along −n and collider 2 along +n.
            let sign = if person_is_1 { -1.0 } else { 1.0 };
            let mut f = Vector3::zeros();
            for m in pair.solver_manifolds() {
                let n = to_na(m.data.normal);
                for p in m.points.iter().filter(|p| p.data.impulse != 0.0) {
                    f += n * (sign * p.data.impulse / h);
                    touching = true;
                }
            }
            net += f;
            largest = largest.max(f.norm());
        }
        if touching {
            let v = world.bodies.get(self.body).map_or(Vector3::zeros(), |rb| to_na(rb.linvel()));
            self.books.transferred += h * net.dot(&v);
            self.books.force = self.books.force.max(largest);
            self.books.in_contact = true;
        }
    }

    /// After a period: a period without contact ends the current contact.
    pub(crate) fn end_period(&mut self) {
        if !self.books.in_contact {
            self.books.transferred = 0.0;
        }
    }
}
