//! What acts on an arm from outside over one control period, and the port work it does: the
//! push and hand forces (applied at points of the links, `τ = Σ J_pᵀ f`), the contact impulses
//! of every physics substep (`τ = Σ J_pᵀ f` over the contact points), and
//! `W_ext = Σ h τ_extᵀ q̇⁺` (rapier's integrator moves the joints by `h q̇⁺`).
//! Allocation-free after [`ExternalWrench::new`] (a push added at run time may grow one list).

use super::arm::RapierArm;
use crate::engine::ledger::PeriodWork;
use crate::engine::push::{HandForce, ResolvedPush};
use crate::model::{Data, RobotModel};
use nalgebra::{DVector, Matrix3xX, Vector3};
use rapier3d_f64::prelude::PhysicsWorld;

/// External joint torques and forces on an arm over the current period, and the scratch to
/// compute them: the engine's own (its phases run inside [`crate::RapierSim`] and the plugin),
/// read through its getters and [`ExternalWrench::period_work`].
#[derive(Clone, Debug)]
pub struct ExternalWrench {
    /// `Σ J_pᵀ f` of the pushes and hand forces [N m].
    pub(crate) tau_push: DVector<f64>,
    /// `Σ J_pᵀ f` of the contacts (average over the substeps) [N m].
    pub(crate) tau_contact: DVector<f64>,
    /// Total push force on the arm, world frame \[N\].
    pub(crate) push_force: Vector3<f64>,
    /// Total contact force on the arm, world frame \[N\].
    pub(crate) contact_force: Vector3<f64>,
    /// Where the pushes act: force-weighted mean of their points, world \[m\].
    pub(crate) push_point: Vector3<f64>,
    /// Where the contacts act: force-weighted mean of their points, world \[m\].
    pub(crate) contact_point: Vector3<f64>,
    pub(crate) contact_weight: f64,
    /// Port work of the pushes and hand forces this period \[J\].
    pub(crate) work_push: f64,
    /// Port work of the contacts this period \[J\].
    pub(crate) work_contact: f64,
    /// The point forces of this period: body, point in the body frame, force (world).
    pub(crate) forces: Vec<(usize, Vector3<f64>, Vector3<f64>)>,
    pub(crate) substep_tau: DVector<f64>,
    data: Data,
    pub(crate) jp: Matrix3xX<f64>,
    pub(crate) q: Vec<f64>,
    qd: Vec<f64>,
}

impl ExternalWrench {
    /// Zeroed torques and forces, with scratch for `model` and room for `pushes` point forces.
    pub fn new(model: &RobotModel, pushes: usize) -> Self {
        let n = model.nq();
        Self {
            tau_push: DVector::zeros(n),
            tau_contact: DVector::zeros(n),
            push_force: Vector3::zeros(),
            contact_force: Vector3::zeros(),
            push_point: Vector3::zeros(),
            contact_point: Vector3::zeros(),
            contact_weight: 0.0,
            work_push: 0.0,
            work_contact: 0.0,
            forces: Vec::with_capacity(pushes + 4),
            substep_tau: DVector::zeros(n),
            data: Data::new(model),
            jp: Matrix3xX::zeros(n),
            q: vec![0.0; n],
            qd: vec![0.0; n],
        }
    }

    /// Made for an arm of `n` joints, and its point forces act on bodies of such an arm.
    // Read by the plugin (feature `bevy`).
    #[cfg_attr(not(feature = "bevy"), allow(dead_code))]
    pub(crate) fn fits(&self, n: usize) -> bool {
        self.tau_push.len() == n && self.data.nq() == n && self.forces.iter().all(|f| f.0 < n)
    }

    /// The forces of every push and hand force at time `t`.
    pub(crate) fn collect_forces(&mut self, t: f64, pushes: &[ResolvedPush], hands: &[HandForce]) {
        self.forces.clear();
        self.push_force = Vector3::zeros();
        for p in pushes {
            let f = p.force(t);
            if f != Vector3::zeros() {
                self.forces.push((p.body, p.point, f));
                self.push_force += f;
            }
        }
        for h in hands {
            self.forces.push((h.body, h.point, h.force));
            self.push_force += h.force;
        }
    }

    /// Resets the user forces on the arm, applies the joint torques `tau` and the point forces;
    /// `data` holds the model's kinematics at the period's q.
    pub(crate) fn apply(&mut self, world: &mut PhysicsWorld, arm: &RapierArm, data: &Data, tau: &[f64]) {
        arm.reset_forces(world);
        arm.add_joint_torques_unchecked(world, data, tau);
        self.push_torque(data, &arm.base, |body, p_model, f| {
            arm.add_force_at_point_unchecked(world, body, &(p_model + arm.base), f)
        });
    }

    /// The period's push torque `Σ J_pᵀ f` and force-weighted push point from the point forces
    /// at the kinematics `data` (base at `base`); `engine(body, p, f)` applies each force at its
    /// point `p` (model frame) in the engine.
    pub(crate) fn push_torque(&mut self, data: &Data, base: &Vector3<f64>, mut engine: impl FnMut(usize, &Vector3<f64>, &Vector3<f64>)) {
        self.tau_push.fill(0.0);
        let (mut at, mut weight) = (Vector3::zeros(), 0.0);
        for (body, point, f) in &self.forces {
            let p_model = data.body_position[*body] + data.body_rotation[*body] * point;
            engine(*body, &p_model, f);
            at += (p_model + base) * f.norm();
            weight += f.norm();
            data.point_jacobian_at(*body, &p_model, &mut self.jp);
            self.tau_push.gemv_tr(1.0, &self.jp, f, 1.0);
        }
        self.push_point = if weight > 0.0 { at / weight } else { Vector3::zeros() };
    }

    /// Before the first substep: zeroes the period's sums and reads the state at its start.
    pub(crate) fn begin_substeps(&mut self, world: &PhysicsWorld, arm: &RapierArm) {
        self.reset_sums();
        arm.read_state_unchecked(world, &mut self.q, &mut self.qd);
    }

    /// Zeroes the period's work, contact torque and contact forces.
    pub(crate) fn reset_sums(&mut self) {
        self.work_push = 0.0;
        self.work_contact = 0.0;
        self.tau_contact.fill(0.0);
        self.contact_force = Vector3::zeros();
        self.contact_point = Vector3::zeros();
        self.contact_weight = 0.0;
    }

    /// After each of the `substeps` physics steps of length `h`: the contact torque of the
    /// substep (Jacobian at its start, computed only when a contact acted) and the port work
    /// `h τᵀ q̇⁺` of pushes and contacts.
    pub(crate) fn after_substep(&mut self, world: &PhysicsWorld, arm: &RapierArm, h: f64, substeps: usize) {
        self.substep_tau.fill(0.0);
        // The kinematics at the substep's start, computed at the first contact point (a free
        // arm needs none).
        let kinematics = super::arm::Kinematics::Lazy {
            data: &mut self.data,
            q: &self.q,
            done: false,
        };
        let c = arm.add_contact_torque_unchecked(world, kinematics, h, self.substep_tau.as_mut_slice(), &mut self.jp);
        arm.read_state_unchecked(world, &mut self.q, &mut self.qd);
        let qd = nalgebra::DVectorView::from_slice(&self.qd, self.qd.len());
        self.work_push += h * self.tau_push.dot(&qd);
        self.work_contact += h * self.substep_tau.dot(&qd);
        self.tau_contact.axpy(1.0 / substeps as f64, &self.substep_tau, 1.0);
        self.contact_force += c.force / substeps as f64;
        self.contact_point += c.weighted_point;
        self.contact_weight += c.weight;
    }

    /// `Σ J_pᵀ f` of the pushes and hand forces of this period [N m].
    pub fn tau_push(&self) -> &DVector<f64> {
        &self.tau_push
    }

    /// `Σ J_pᵀ f` of the contacts (average over the substeps) [N m].
    pub fn tau_contact(&self) -> &DVector<f64> {
        &self.tau_contact
    }

    /// Total push force on the arm, world frame \[N\].
    pub fn push_force(&self) -> &Vector3<f64> {
        &self.push_force
    }

    /// Total contact force on the arm, world frame \[N\].
    pub fn contact_force(&self) -> &Vector3<f64> {
        &self.contact_force
    }

    /// The period's work and forces, for the ledger.
    pub fn period_work(&self) -> PeriodWork {
        PeriodWork {
            push: self.work_push,
            contact: self.work_contact,
            push_force: self.push_force,
            contact_force: self.contact_force,
            push_point: self.push_point,
            contact_point: if self.contact_weight > 0.0 {
                self.contact_point / self.contact_weight
            } else {
                Vector3::zeros()
            },
        }
    }
}
