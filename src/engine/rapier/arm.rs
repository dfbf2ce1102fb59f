//! The arm as rapier (f64) multibody joints built from the same [`RobotModel`] the controller
//! uses: joint torques in, joint state out, and the external joint torque that contacts exert
//! on its links.
//!
//! Facts this relies on (rapier 0.36): the free axis of a joint is the X axis of its joint
//! frames, so `local_frame1 = origin · R_a`, `local_frame2 = R_a` (R_a maps X onto the model's
//! axis) reproduces the model's kinematics; joint coordinates are `coords()[3]` (revolute) or
//! `coords()[0]` (prismatic); joint torques are applied as `+τ·a` on the child link and `−τ·a`
//! on the parent (a force pair at the joint origin for prismatic joints); per-joint damping
//! defaults to 0.1 and is zeroed; user forces persist across steps and are reset every step.

use super::{pose_of, to_glam, to_na};
use crate::engine::scenery::ArmParams;
use crate::model::{Data, RobotModel, StateError};
use nalgebra::{Matrix3xX, Vector3};
use rapier3d_f64::prelude::*;
use std::sync::Arc;

/// Errors building an arm in the rapier world.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ArmError {
    /// Rapier did not insert (or no longer has) a joint of the multibody.
    #[error("rapier refused the multibody joint '{}'", crate::text::Escaped(joint))]
    Joint {
        /// The model's joint (`root` for the fixed root joint).
        joint: String,
    },
    /// The multibody rapier assembled has another number of degrees of freedom than the model.
    #[error("the multibody of the arm was not assembled ({got} degrees of freedom instead of {expected})")]
    Assembly {
        /// Degrees of freedom of rapier's multibody.
        got: usize,
        /// Degrees of freedom of the model.
        expected: usize,
    },
    /// An option of the arm ([`ArmParams`]) is out of range.
    #[error("{0}")]
    Field(#[from] crate::error::FieldError),
    /// A joint state (`q0`, `qd0`, `q`, `qd`) does not fit the model, or is beyond the bounds of
    /// a plant's state: |q| ≤ [`crate::limits::MAX_JOINT_POSITION`] and |q̇| ≤
    /// [`crate::limits::MAX_JOINT_SPEED`] (past its limits the plant may go: the controller
    /// reports that as a fault).
    #[error("{field}: {}", crate::text::Escaped(&source.to_string()))]
    State {
        /// The argument (`q0`, `qd0`, `q` or `qd`).
        field: &'static str,
        /// Why it does not fit.
        #[source]
        source: StateError,
    },
}

impl ArmError {
    /// A joint state the model refuses, under the name of the argument it names.
    fn state(source: StateError) -> Self {
        ArmError::State {
            field: source.what(),
            source,
        }
    }
}

/// The arm in a rapier world: its bodies, joints and colliders, and the model it was built
/// from. Read through its getters: the handles and the model belong together (an arm whose
/// lists did not fit its model would index past them), so they are set once, by
/// [`RapierArm::spawn`]. The root body's `user_data` holds the arm's mark, which every method
/// checks (another world's bodies under the same handles are not this arm's): leave it as it is.
#[derive(Clone, Debug)]
pub struct RapierArm {
    pub(crate) model: Arc<RobotModel>,
    pub(crate) base: Vector3<f64>,
    pub(crate) root: RigidBodyHandle,
    pub(crate) links: Vec<RigidBodyHandle>,
    pub(crate) joints: Vec<MultibodyJointHandle>,
    pub(crate) colliders: Vec<(ColliderHandle, usize)>,
    /// Index of the joint coordinate in `coords()` (3 revolute, 0 prismatic).
    coord: Vec<usize>,
    /// This arm's mark, also in its root body's `user_data`: another world's bodies under the
    /// same handles are not this arm's.
    mark: u128,
}

/// Marks of the arms spawned in this process (one each).
static ARMS_SPAWNED: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);

impl RapierArm {
    /// The model the arm was built from (and its controller uses).
    pub fn model(&self) -> &Arc<RobotModel> {
        &self.model
    }

    /// Position of the fixed base in the world \[m\].
    pub fn base(&self) -> &Vector3<f64> {
        &self.base
    }

    /// The fixed root body.
    pub fn root(&self) -> RigidBodyHandle {
        self.root
    }

    /// One rigid body per model body.
    pub fn links(&self) -> &[RigidBodyHandle] {
        &self.links
    }

    /// One multibody joint per model joint.
    pub fn joints(&self) -> &[MultibodyJointHandle] {
        &self.joints
    }

    /// Each link collider and the model body it belongs to.
    pub fn colliders(&self) -> &[(ColliderHandle, usize)] {
        &self.colliders
    }

    /// Whether `other` is this same arm (the same bodies, joints, model and base).
    #[cfg(feature = "bevy")]
    pub(crate) fn is(&self, other: &RapierArm) -> bool {
        self.mark == other.mark
            && self.root == other.root
            && Arc::ptr_eq(&self.model, &other.model)
            && self.links == other.links
            && self.joints == other.joints
            && self.base == other.base
    }
}

impl RapierArm {
    /// Builds the multibody: a fixed root at `options.base`, one joint per DOF with the model's
    /// axes and origins, each link with exactly the model's mass, centre of mass and inertia
    /// (colliders have density 0), capsules along the links, damping zeroed, sleeping off; then
    /// sets (q0, q̇0), which must be within a plant's bounds (see [`ArmError::State`]).
    pub fn spawn(world: &mut PhysicsWorld, model: Arc<RobotModel>, options: &ArmParams, q0: &[f64], qd0: &[f64]) -> Result<Self, ArmError> {
        options.validate()?;
        model.check_state_within(["q0", "qd0"], q0, qd0, false).map_err(ArmError::state)?;
        let n = model.nq();
        let base = Vector3::from(options.base);
        let mark = u128::from(ARMS_SPAWNED.fetch_add(1, std::sync::atomic::Ordering::Relaxed));
        let root = world.insert_body(RigidBodyBuilder::fixed().translation(to_glam(&base)).user_data(mark).build());
        // Bodies (and so their colliders) start at the poses of q0.
        let mut data = Data::new(&model);
        crate::model::dynamics::forward_kinematics(&model, &mut data, q0, None);
        let mut links = Vec::with_capacity(n);
        let mut joints = Vec::with_capacity(n);
        let mut colliders = Vec::new();
        let mut coord = Vec::with_capacity(n);
        let mut parent = root;
        for (i, (joint, body)) in model.joints().iter().zip(model.bodies()).enumerate() {
            let inertia = body.inertia;
            let m3 = rapier3d_f64::math::Matrix::from_cols_array(&[
                inertia[(0, 0)],
                inertia[(1, 0)],
                inertia[(2, 0)],
                inertia[(0, 1)],
                inertia[(1, 1)],
                inertia[(2, 1)],
                inertia[(0, 2)],
                inertia[(1, 2)],
                inertia[(2, 2)],
            ]);
            let mp = MassProperties::with_inertia_matrix(to_glam(&body.com), body.mass, m3);
            let mut pose = pose_of(&data.body_placement_at(i));
            pose.translation += to_glam(&base);
            let rb = RigidBodyBuilder::dynamic()
                .pose(pose)
                .additional_mass_properties(mp)
                .can_sleep(false)
                .build();
            let h = world.insert_body(rb);
            // Joint frames: X of the joint frame along the model's axis.
            let r_a = Rotation::from_rotation_arc(Vector::X, to_glam(&joint.axis.into_inner()));
            let f1 = pose_of(&joint.origin) * Pose::from_rotation(r_a);
            let f2 = Pose::from_rotation(r_a);
            let locked = if joint.is_rotational() {
                JointAxesMask::LOCKED_REVOLUTE_AXES
            } else {
                JointAxesMask::LOCKED_PRISMATIC_AXES
            };
            let gj = GenericJointBuilder::new(locked)
                .local_frame1(f1)
                .local_frame2(f2)
                .contacts_enabled(false)
                .build();
            let jh = world
                .insert_multibody_joint(parent, h, gj)
                .ok_or_else(|| ArmError::Joint { joint: joint.name.clone() })?;
            coord.push(if joint.is_rotational() { 3 } else { 0 });
            // A capsule from this joint to the next one (or to the tip) in the body frame.
            let shape = crate::model::geometry::link_shape(&model, i, options.link_radius);
            // Arms collide with obstacles, not with each other.
            let c = ColliderBuilder::new(shape)
                .density(0.0)
                .friction(0.0)
                .restitution(0.0)
                .collision_groups(InteractionGroups::new(Group::GROUP_32, !Group::GROUP_32, InteractionTestMode::And))
                .build();
            colliders.push((world.insert_collider(c, Some(h)), i));
            links.push(h);
            joints.push(jh);
            parent = h;
        }
        let arm = Self {
            model,
            base,
            root,
            links,
            joints,
            colliders,
            coord,
            mark,
        };
        // Self-contacts are enabled by default in rapier 0.36: the capsules overlap at the joints.
        if let Some((mb, _)) = world.multibody_joints.get_mut(arm.joints[0]) {
            mb.set_self_contacts_enabled(false);
        }
        // One step of length 0 assembles the multibody.
        let dt = world.integration_parameters.dt;
        world.integration_parameters.dt = 0.0;
        world.step();
        world.integration_parameters.dt = dt;
        {
            let (mb, _) = world
                .multibody_joints
                .get_mut(arm.joints[0])
                .ok_or_else(|| ArmError::Joint { joint: "root".into() })?;
            if mb.ndofs() != n {
                return Err(ArmError::Assembly {
                    got: mb.ndofs(),
                    expected: n,
                });
            }
            mb.damping_mut().fill(0.0);
            mb.armature_mut().fill(options.armature);
        }
        arm.set_state(world, q0, qd0)?;
        Ok(arm)
    }

    /// Generalized-coordinate index of joint `i` in the multibody.
    fn dof(&self, world: &PhysicsWorld, i: usize) -> usize {
        let (mb, link) = world.multibody_joints.get(self.joints[i]).expect("the arm's joints exist");
        mb.link(link).expect("link").assembly_id()
    }

    /// Sets the joint positions and velocities (forward kinematics and body poses updated);
    /// refused beyond a plant's bounds (see [`ArmError::State`]), the plant unchanged.
    pub fn set_state(&self, world: &mut PhysicsWorld, q: &[f64], qd: &[f64]) -> Result<(), ArmError> {
        self.model.check_state_within(["q", "qd"], q, qd, false).map_err(ArmError::state)?;
        let n = self.model.nq();
        let mut current = vec![0.0; n];
        let mut dummy = vec![0.0; n];
        self.fits(world, &[("q", q.len()), ("qd", qd.len())])?;
        self.read_state_unchecked(world, &mut current, &mut dummy);
        let dofs: Vec<usize> = (0..n).map(|i| self.dof(world, i)).collect();
        let (mb, _) = world.multibody_joints.get_mut(self.joints[0]).expect("joint");
        let mut disp = vec![0.0; mb.ndofs()];
        for i in 0..n {
            disp[dofs[i]] = q[i] - current[i];
        }
        mb.apply_displacements(&disp);
        {
            let mut v = mb.generalized_velocity_mut();
            for i in 0..n {
                v[dofs[i]] = qd[i];
            }
        }
        mb.forward_kinematics(&world.bodies, false);
        mb.update_rigid_bodies(&mut world.bodies, true);
        // update_rigid_bodies does not move the colliders: flag the bodies as moved so the next
        // step places their colliders before collision detection.
        for &h in &self.links {
            if let Some(rb) = world.bodies.get_mut(h) {
                let pose = *rb.position();
                rb.set_position(pose, false);
            }
        }
        Ok(())
    }

    /// Removes the arm's bodies, joints and colliders from the world; refused for a world that
    /// does not hold them (its handles could name another arm's bodies there).
    pub fn remove(&self, world: &mut PhysicsWorld) -> Result<(), ArmError> {
        self.fits(world, &[])?;
        for &h in self.links.iter().rev() {
            world.remove_body(h);
        }
        world.remove_body(self.root);
        Ok(())
    }

    /// The first of the arm's links (its body) whose collider intersects `shape` at `pose`, in
    /// `world` (none if the arm is not in it).
    pub(crate) fn touching(&self, world: &PhysicsWorld, pose: &Pose, shape: &dyn rapier3d_f64::parry::shape::Shape) -> Option<usize> {
        if world.bodies.get(self.root).is_none_or(|r| r.user_data != self.mark) {
            return None; // not in this world
        }
        self.colliders.iter().find_map(|&(ch, body)| {
            let c = world.colliders.get(ch)?;
            let hit = rapier3d_f64::parry::query::intersection_test(pose, shape, c.position(), c.shape()).ok()?;
            hit.intersecting.then_some(body)
        })
    }

    /// The first collider of `others` in `world` that a link of this arm would intersect
    /// at (q0, q̇0), and the link's body — tested on a copy of the arm in a scratch world, so
    /// that `world` is not touched (a body inserted and removed again before a step upsets
    /// rapier's islands).
    pub(crate) fn would_touch(
        world: &PhysicsWorld,
        others: impl IntoIterator<Item = ColliderHandle>,
        model: Arc<RobotModel>,
        options: &ArmParams,
        q0: &[f64],
        qd0: &[f64],
    ) -> Result<Option<(ColliderHandle, usize)>, ArmError> {
        let mut scratch = super::world_unchecked(super::to_na(world.gravity), 1e-3, 1);
        let probe = Self::spawn(&mut scratch, model, options, q0, qd0)?;
        Ok(others.into_iter().find_map(|h| {
            let c = world.colliders.get(h)?;
            probe.touching(&scratch, c.position(), c.shape()).map(|body| (h, body))
        }))
    }

    /// The world pose of a placement in the arm's base frame (a body's, from the model's
    /// forward kinematics): the base offset added.
    pub fn world_pose(&self, mut local: nalgebra::Isometry3<f64>) -> nalgebra::Isometry3<f64> {
        local.translation.vector += self.base;
        local
    }

    /// Reads q and q̇ from the multibody.
    pub(crate) fn read_state_unchecked(&self, world: &PhysicsWorld, q: &mut [f64], qd: &mut [f64]) {
        for i in 0..self.joints.len() {
            // A joint not in `world` (checked by `fits`) is not read.
            let Some((mb, link_id)) = world.multibody_joints.get(self.joints[i]) else {
                continue;
            };
            let Some(link) = mb.link(link_id) else { continue };
            q[i] = link.joint().coords()[self.coord[i]];
            qd[i] = mb.generalized_velocity()[link.assembly_id()];
        }
    }

    /// Whether `world` holds this arm's joints and links, and the lengths given are the model's
    /// (the checks of the public methods below).
    pub(crate) fn fits(&self, world: &PhysicsWorld, lengths: &[(&'static str, usize)]) -> Result<(), ArmError> {
        let n = self.model.nq();
        if let Some(&(what, got)) = lengths.iter().find(|(_, len)| *len != n) {
            return Err(ArmError::State {
                field: what,
                source: StateError::Length { what, expected: n, got },
            });
        }
        let joints = self.joints.iter().all(|&j| world.multibody_joints.get(j).is_some());
        let own = world.bodies.get(self.root).is_some_and(|r| r.user_data == self.mark);
        if !own || !joints || !self.links.iter().all(|&l| world.bodies.get(l).is_some()) {
            return Err(ArmError::Joint {
                joint: "a joint or link of the arm is not in this world".into(),
            });
        }
        Ok(())
    }

    /// Reads q and q̇ from the multibody (refused for another world or other lengths).
    pub fn read_state(&self, world: &PhysicsWorld, q: &mut [f64], qd: &mut [f64]) -> Result<(), ArmError> {
        self.fits(world, &[("q", q.len()), ("qd", qd.len())])?;
        self.read_state_unchecked(world, q, qd);
        Ok(())
    }

    /// Adds the joint torques τ as generalized forces (world axes from the model kinematics in
    /// `data`, at the current q); refused for another world, other sizes or a torque that is
    /// not finite within ±[`crate::limits::MAX_JOINT_TORQUE`].
    pub fn add_joint_torques(&self, world: &mut PhysicsWorld, data: &Data, tau: &[f64]) -> Result<(), ArmError> {
        self.fits(world, &[("data", data.nq()), ("tau", tau.len())])?;
        let bound = crate::limits::MAX_JOINT_TORQUE;
        if let Some(i) = tau.iter().position(|x| !(x.is_finite() && x.abs() <= bound)) {
            crate::error::check_within(&format!("tau[{i}]"), tau[i], bound).map_err(ArmError::Field)?;
        }
        self.add_joint_torques_unchecked(world, data, tau);
        Ok(())
    }

    /// Adds a force (world frame, N) at a world point of body `body`; refused for a body past
    /// the last, non-finite numbers or another world.
    pub fn add_force_at_point(
        &self,
        world: &mut PhysicsWorld,
        body: usize,
        point: &Vector3<f64>,
        force: &Vector3<f64>,
    ) -> Result<(), ArmError> {
        self.fits(world, &[])?;
        crate::engine::push::HandForce {
            body,
            point: *point - self.base,
            force: *force,
        }
        .validate(self.model.nq())
        .map_err(|e| ArmError::Field(e.within("force")))?;
        self.add_force_at_point_unchecked(world, body, point, force);
        Ok(())
    }

    /// The generalized force of the contacts of the last step, `Σ J_pᵀ f`, added into `tau`
    /// (see the crate's ledger); `dt` is that step's length (the forces are its impulses over
    /// `dt`). Refused for another world, other sizes, a `dt` that is not a physics step's
    /// (a control period of [`crate::limits::DT_RANGE`] over at most
    /// [`crate::limits::MAX_SUBSTEPS`] substeps) and a `tau` that is not finite.
    pub fn add_contact_torque(
        &self,
        world: &PhysicsWorld,
        data: &Data,
        dt: f64,
        tau: &mut [f64],
        jp: &mut Matrix3xX<f64>,
    ) -> Result<ContactSum, ArmError> {
        self.fits(world, &[("data", data.nq()), ("tau", tau.len()), ("jp", jp.ncols())])?;
        let (lo, hi) = crate::limits::DT_RANGE;
        crate::error::check_range("dt", dt, lo / crate::limits::MAX_SUBSTEPS as f64, hi, " s")?;
        if !crate::model::linalg::finite(tau) {
            return Err(crate::error::FieldError::new("tau", "holds a number that is not finite").into());
        }
        Ok(self.add_contact_torque_unchecked(world, Kinematics::Ready(data), dt, tau, jp))
    }

    /// Resets the user forces on the arm's links (they persist across steps otherwise).
    pub fn reset_forces(&self, world: &mut PhysicsWorld) {
        for &h in &self.links {
            if let Some(rb) = world.bodies.get_mut(h) {
                rb.reset_forces(false);
                rb.reset_torques(false);
            }
        }
    }

    /// Adds the joint torques τ as generalized forces: `+τ_i a_i` on link i, `−τ_i a_i` on its
    /// parent (world axes from the last model kinematics in `data`, which must be at the
    /// current q).
    /// A link not in `world` (checked by `fits`) gets nothing.
    pub(crate) fn add_joint_torques_unchecked(&self, world: &mut PhysicsWorld, data: &Data, tau: &[f64]) {
        for i in 0..self.links.len() {
            let s = &data.motion_subspace[i];
            let parent = i.checked_sub(1).map(|p| self.links[p]);
            if self.model.joints()[i].is_rotational() {
                let t = to_glam(&(s.ang * tau[i]));
                if let Some(b) = world.bodies.get_mut(self.links[i]) {
                    b.add_torque(t, true);
                }
                if let Some(b) = parent.and_then(|p| world.bodies.get_mut(p)) {
                    b.add_torque(-t, true);
                }
            } else {
                let f = to_glam(&(s.lin * tau[i]));
                let p = to_glam(&(data.body_position[i] + self.base));
                if let Some(b) = world.bodies.get_mut(self.links[i]) {
                    b.add_force_at_point(f, p, true);
                }
                if let Some(b) = parent.and_then(|p| world.bodies.get_mut(p)) {
                    b.add_force_at_point(-f, p, true);
                }
            }
        }
    }

    /// Adds a force (world frame, N) at a world point of body `body`.
    /// A link not in `world` (checked by `fits`) gets nothing.
    pub(crate) fn add_force_at_point_unchecked(&self, world: &mut PhysicsWorld, body: usize, point: &Vector3<f64>, force: &Vector3<f64>) {
        if let Some(b) = world.bodies.get_mut(self.links[body]) {
            b.add_force_at_point(to_glam(force), to_glam(point), true);
        }
    }

    /// The generalized force of the contacts of the last step, `Σ J_pᵀ f` over the contact
    /// points on the arm's links (f = normal impulse / dt), added into `tau`; also returns the
    /// total contact force on the arm (world, N). `data` must be at the q of the step's start;
    /// `jp` is a 3 × n scratch matrix.
    pub(crate) fn add_contact_torque_unchecked(
        &self,
        world: &PhysicsWorld,
        mut data: Kinematics,
        dt: f64,
        tau: &mut [f64],
        jp: &mut Matrix3xX<f64>,
    ) -> ContactSum {
        let mut sum = ContactSum::default();
        if dt <= 0.0 {
            return sum;
        }
        for &(ch, body) in &self.colliders {
            for pair in world.narrow_phase.contact_pairs_with(ch) {
                let arm_is_1 = pair.collider1 == ch;
                let other = if arm_is_1 { pair.collider2 } else { pair.collider1 };
                // Contacts between two links of the same multibody are disabled; skip any other
                // collider of this arm defensively.
                if self.colliders.iter().any(|(c, _)| *c == other) {
                    continue;
                }
                let (Some(c1), Some(c2)) = (world.colliders.get(pair.collider1), world.colliders.get(pair.collider2)) else {
                    continue;
                };
                for m in pair.solver_manifolds() {
                    let n = to_na(m.data.normal);
                    for p in &m.points {
                        if p.data.impulse == 0.0 {
                            continue;
                        }
                        // The solver pushes collider 1 along −n and collider 2 along +n.
                        let f = if arm_is_1 {
                            -n * (p.data.impulse / dt)
                        } else {
                            n * (p.data.impulse / dt)
                        };
                        let w1 = to_na(c1.position() * p.local_p1);
                        let w2 = to_na(c2.position() * p.local_p2);
                        let point = 0.5 * (w1 + w2) - self.base;
                        data.get(&self.model).point_jacobian_at(body, &point, jp);
                        for k in 0..tau.len() {
                            tau[k] += jp.column(k).dot(&f);
                        }
                        sum.force += f;
                        sum.weighted_point += 0.5 * (w1 + w2) * f.norm();
                        sum.weight += f.norm();
                    }
                }
            }
        }
        sum
    }
}

/// The kinematics a contact torque needs: given, or computed at `q` when the first contact
/// point asks for it (a free arm needs none).
pub(crate) enum Kinematics<'a> {
    /// Already at the step's start.
    Ready(&'a Data),
    /// To compute at `q` into `data` (`done` once computed).
    Lazy { data: &'a mut Data, q: &'a [f64], done: bool },
}

impl Kinematics<'_> {
    fn get(&mut self, model: &RobotModel) -> &Data {
        match self {
            Kinematics::Ready(d) => d,
            Kinematics::Lazy { data, q, done } => {
                if !*done {
                    crate::model::dynamics::forward_kinematics(model, data, q, None);
                    *done = true;
                }
                data
            }
        }
    }
}

/// The contact forces on an arm over one physics step: their total \[N\] and their points
/// weighted by the force magnitudes (world), for where to draw the total.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ContactSum {
    /// Total contact force on the arm, world frame \[N\].
    pub force: Vector3<f64>,
    /// Σ of the contact points weighted by their force magnitudes, world frame [N·m].
    pub weighted_point: Vector3<f64>,
    /// Σ of the force magnitudes \[N\]; `weighted_point / weight` is the mean contact point.
    pub weight: f64,
}
