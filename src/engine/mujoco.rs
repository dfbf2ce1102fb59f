//! The MuJoCo 3.17 plant (feature `mujoco`): the arm written as MJCF from the crate's own model
//! ([`super::mjcf`]), stepped through mujoco-rs in the same control period as the rapier plant —
//!
//! `forces → read state → control (or the fault reaction) → apply → physics substeps → ledger`
//!
//! — and booked in the same [`Sample`]: held torques through `qfrc_applied`, pushes through
//! `xfrc_applied` (a force at a point is a force and a torque about the body's centre of mass),
//! the contact torque of every physics step from `qfrc_constraint` (the joints have no limits,
//! so that is the contacts alone), and the port work `τᵀΔq` of every step. MuJoCo's contacts
//! are soft (`solref`, `solimp`), so a contact does work a rigid solver would not: the ledger
//! shows it as the engine's part of the residual. Scripted obstacles are mocap bodies, moved
//! to their next pose before every physics step (MuJoCo gives them no velocity in a contact).

use super::Sample;
use super::ledger::EnergyLedger;
use super::mjcf::{MjcfWorld, MujocoIntegrator, arm_mjcf, validated_mjcf};
use super::push::{HandForce, ResolvedPush};
use super::rapier::{ArmFault, ArmSpec, ControlPhase, ExternalWrench, Timing, book_period};
use super::scenery::{ArmParams, Obstacle};
use crate::control::{ControlError, Controller, FaultReaction};
use crate::error::FieldError;
use crate::model::{Data, RobotModel};
use mujoco_rs::prelude::{MjData, MjModel};
use nalgebra::{DVector, Vector3};
use std::sync::Arc;

/// Why a MuJoCo world could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum MujocoError {
    /// A parameter, the arm's inputs or the state do not fit.
    #[error("{0}")]
    Field(#[from] FieldError),
    /// MuJoCo refused the MJCF written from the model.
    #[error("MuJoCo refused the arm's model: {}", crate::text::Escaped(reason))]
    Load {
        /// MuJoCo's message.
        reason: String,
    },
}

/// What [`MujocoSim::new`] needs: the arm (as for a rapier world) and MuJoCo's world.
#[derive(Clone, Debug)]
pub struct MujocoSpec {
    /// The arm: model, controller parameters, initial state, options, pushes, fault reaction.
    pub arm: ArmSpec,
    /// The world's obstacles.
    pub obstacles: Vec<Obstacle>,
    /// The control period and the physics steps in it.
    pub timing: Timing,
    /// MuJoCo's integrator.
    pub integrator: MujocoIntegrator,
    /// MuJoCo's constraint-solver iterations.
    pub solver_iterations: usize,
}

/// The arm in a MuJoCo world, its controller and its books, stepped one control period at a
/// time.
pub struct MujocoSim {
    mj: MjData<Box<MjModel>>,
    model: Arc<RobotModel>,
    base: Vector3<f64>,
    timing: Timing,
    t: f64,
    ticks: u64,
    controller: Controller,
    fault: Option<ArmFault>,
    reaction: FaultReaction,
    reaction_data: Data,
    pushes: Vec<ResolvedPush>,
    hands: Vec<HandForce>,
    /// The scripted obstacles, in mocap order.
    scripted: Vec<Obstacle>,
    /// MuJoCo's geoms that belong to the arm: geom id → the model's body (or none).
    geom_body: Vec<Option<usize>>,
    wrench: ExternalWrench,
    ledger: EnergyLedger,
    sample: Sample,
    torque: DVector<f64>,
    /// The sum of MuJoCo's counts of the [`BAD_STATE`] warnings seen so far.
    warnings_seen: i32,
    diverged: Option<String>,
}

impl std::fmt::Debug for MujocoSim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MujocoSim")
            .field("t", &self.t)
            .field("ticks", &self.ticks)
            .finish_non_exhaustive()
    }
}

/// MuJoCo's warnings that end a run: it resets a state it cannot integrate (bad q, q̇, q̈), or
/// it ran out of room for contacts or constraints and dropped some (the arm would pass through
/// an obstacle with clean books).
const BAD_STATE: [usize; 5] = [
    mujoco_rs::mujoco_c::mjtWarning::mjWARN_BADQPOS as usize,
    mujoco_rs::mujoco_c::mjtWarning::mjWARN_BADQVEL as usize,
    mujoco_rs::mujoco_c::mjtWarning::mjWARN_BADQACC as usize,
    mujoco_rs::mujoco_c::mjtWarning::mjWARN_CONTACTFULL as usize,
    mujoco_rs::mujoco_c::mjtWarning::mjWARN_CNSTRFULL as usize,
];

/// MuJoCo's messages go to the `log` crate instead of standard output and a `MUJOCO_LOG.TXT`
/// in the current folder (a run writes nothing outside `--out`); what matters of them — the
/// warnings above — is read from MuJoCo's counters. Done once, before this crate's first MuJoCo
/// call on any thread (every one goes through here).
fn quiet_mujoco() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    // SAFETY: `call_once` blocks every other caller until it returns, and this crate touches
    // MuJoCo only after it.
    ONCE.call_once(|| unsafe { mujoco_rs::logging::install_logging_hook() });
}

impl MujocoSim {
    /// Writes the MJCF of the arm and its world, loads it into MuJoCo, sets (q0, q̇0) and builds
    /// the controller. Refused, before MuJoCo is given anything, for a spec that does not fit (the
    /// timing, the arm's inputs, its MJCF world: [`MjcfWorld::validate`]) or an obstacle that
    /// intersects a link of the arm at q0 (a contact that starts in penetration, which MuJoCo's
    /// soft contact resolves with an arbitrary force: the scene loader's check, naming
    /// `obstacles[i]`).
    pub fn new(spec: MujocoSpec) -> Result<Self, MujocoError> {
        let MujocoSpec {
            arm,
            obstacles,
            timing,
            integrator,
            solver_iterations,
        } = spec;
        quiet_mujoco();
        timing.validate(solver_iterations)?;
        arm.validate_inputs(timing.dt)?;
        let ArmSpec {
            model,
            params,
            q0,
            qd0,
            options,
            pushes,
            reaction,
        } = arm;
        // A plant's state, as on rapier (the controller checks q0 against the joints' limits).
        model
            .check_state_within(["q0", "qd0"], &q0, &qd0, false)
            .map_err(|e| FieldError::new(e.what(), e.to_string()))?;
        let controller = Controller::new(model.clone(), params, &q0)?;
        let world = MjcfWorld {
            arm: &options,
            obstacles: &obstacles,
            timestep: timing.dt / timing.substeps as f64,
            integrator,
            iterations: solver_iterations,
        };
        world.validate()?;
        super::rapier::check_initial_contact(&model, &options, &q0, &obstacles, &[])?;
        let xml = validated_mjcf(&model, &world);
        let mj_model = MjModel::from_xml_string(&xml).map_err(load_error)?;
        let n = model.nq();
        if mj_model.ffi().nv as usize != n || mj_model.ffi().nq as usize != n {
            return Err(MujocoError::Load {
                reason: format!("MuJoCo built {} degrees of freedom instead of {n}", mj_model.ffi().nv),
            });
        }
        let geom_body = mj_model
            .geom_bodyid()
            .iter()
            .map(|&b| (b >= 1 && (b as usize) <= n).then(|| b as usize - 1))
            .collect();
        let mut mj = MjData::new(Box::new(mj_model));
        mj.qpos_mut().copy_from_slice(&q0);
        mj.qvel_mut().copy_from_slice(&qd0);
        let scripted: Vec<Obstacle> = obstacles.into_iter().filter(|o| !o.script.is_empty()).collect();
        let mut sim = Self {
            wrench: ExternalWrench::new(&model, pushes.len()),
            ledger: EnergyLedger::new(n),
            sample: Sample::zeros(n),
            torque: DVector::zeros(n),
            reaction_data: Data::new(&model),
            base: Vector3::from(options.base),
            model,
            mj,
            timing,
            t: 0.0,
            ticks: 0,
            controller,
            fault: None,
            reaction,
            pushes,
            hands: Vec::new(),
            scripted,
            geom_body,
            warnings_seen: 0,
            diverged: None,
        };
        // The MJCF placed the mocap bodies at their poses at t = 0.
        sim.mj.forward();
        Ok(sim)
    }

    /// Simulated time at the start of the next period \[s\].
    pub fn t(&self) -> f64 {
        self.t
    }
    /// The record of the last period: state at its start, the controller's record, the ledger.
    pub fn sample(&self) -> &Sample {
        &self.sample
    }
    /// The arm's controller.
    pub fn controller(&self) -> &Controller {
        &self.controller
    }
    /// The controller's fault, if it failed (the arm is then under its fault reaction).
    pub fn fault(&self) -> Option<&ArmFault> {
        self.fault.as_ref()
    }
    /// Why the physics diverged, if it did (MuJoCo reported an unstable acceleration or the
    /// state is no longer finite).
    pub fn diverged(&self) -> Option<&str> {
        self.diverged.as_deref()
    }
    /// MuJoCo's model and data of the world.
    pub fn mujoco(&self) -> &MjData<Box<MjModel>> {
        &self.mj
    }

    /// Commands a level's constant stiffness from the next period on
    /// ([`Controller::set_stiffness`]).
    pub fn set_stiffness(&mut self, level: usize, command: crate::control::StiffnessCommand) -> Result<(), ControlError> {
        self.controller.set_stiffness(level, command)
    }

    /// Sets the forces held on the arm's links from the next period on (a drag), checked like
    /// [`crate::RapierSim::set_hand_forces`]; a refused set changes nothing.
    pub fn set_hand_forces(&mut self, hands: Vec<HandForce>) -> Result<(), FieldError> {
        HandForce::validate_all(&hands, self.model.nq(), "hands")?;
        // Room for every point force now, not during a period.
        let forces = &mut self.wrench.forces;
        forces.reserve((hands.len() + self.pushes.len()).saturating_sub(forces.len()));
        self.hands = hands;
        Ok(())
    }

    /// One control period: forces, state, control, apply, physics steps, ledger.
    pub fn step(&mut self) {
        let (dt, subs) = (self.timing.dt, self.timing.substeps.max(1));
        let t = self.t;
        self.wrench.collect_forces(t, &self.pushes, &self.hands);
        let n = self.model.nq();
        self.sample.q.as_mut_slice().copy_from_slice(&self.mj.qpos()[..n]);
        self.sample.qd.as_mut_slice().copy_from_slice(&self.mj.qvel()[..n]);
        let mut phase = ControlPhase {
            controller: &mut self.controller,
            fault: &mut self.fault,
            reaction: self.reaction,
            reaction_data: &mut self.reaction_data,
        };
        let faulted = phase.run(t, self.sample.q.as_slice(), self.sample.qd.as_slice(), dt, &mut self.torque);
        apply(
            &mut self.mj,
            &mut self.wrench,
            &self.model,
            phase.kinematics(faulted),
            &self.base,
            self.torque.as_slice(),
        );
        self.physics(t, dt, subs);
        book_period(
            &mut self.ledger,
            &self.controller,
            faulted,
            &mut self.reaction_data,
            &self.torque,
            &self.wrench,
            t,
            &mut self.sample,
        );
        self.ticks += 1;
        self.t = self.ticks as f64 * dt;
    }

    /// Sets the scripted obstacles' mocap poses to their poses at `t`.
    fn move_mocap(&mut self, t: f64) {
        for (k, o) in self.scripted.iter().enumerate() {
            let p = o.pose_at(t);
            let v = p.translation.vector;
            let q = p.rotation.quaternion();
            self.mj.mocap_pos_mut()[k] = [v.x, v.y, v.z];
            self.mj.mocap_quat_mut()[k] = [q.w, q.i, q.j, q.k];
        }
    }

    /// The physics steps of one period, each followed by its contact torque and port work.
    fn physics(&mut self, t: f64, dt: f64, subs: usize) {
        let n = self.model.nq();
        let h = dt / subs as f64;
        self.wrench.reset_sums();
        self.wrench.q.copy_from_slice(&self.mj.qpos()[..n]);
        for k in 0..subs {
            self.move_mocap(t + (k + 1) as f64 * h);
            self.mj.step();
            let seen = BAD_STATE.iter().map(|&k| self.mj.warning()[k].number).sum::<i32>();
            if seen != self.warnings_seen {
                self.warnings_seen = seen;
                self.diverged.get_or_insert_with(|| {
                    format!(
                        "MuJoCo found the state unstable or ran out of room for its contacts at t = {} s",
                        self.mj.time()
                    )
                });
            }
            self.after_step(subs);
        }
    }

    /// After one physics step: its contact torque `qfrc_constraint`, the contact forces on the
    /// links, and the port work `τᵀΔq` of pushes and contacts.
    fn after_step(&mut self, subs: usize) {
        let n = self.model.nq();
        let w = &mut self.wrench;
        w.substep_tau.as_mut_slice().copy_from_slice(&self.mj.qfrc_constraint()[..n]);
        let (mut push, mut contact) = (0.0, 0.0);
        for (i, (&q, q0)) in self.mj.qpos()[..n].iter().zip(w.q.iter_mut()).enumerate() {
            let dq = q - *q0;
            push += w.tau_push[i] * dq;
            contact += w.substep_tau[i] * dq;
            *q0 = q;
        }
        w.work_push += push;
        w.work_contact += contact;
        w.tau_contact.axpy(1.0 / subs as f64, &w.substep_tau, 1.0);
        for (i, c) in self.mj.contact().iter().enumerate() {
            let (b1, b2) = (self.geom_body[c.geom1 as usize], self.geom_body[c.geom2 as usize]);
            // The force of contact i acts on geom2 along the frame and on geom1 against it.
            let sign = match (b1, b2) {
                (None, Some(_)) => 1.0,
                (Some(_), None) => -1.0,
                _ => continue,
            };
            let local = self.mj.contact_force(i);
            let fr = &c.frame;
            let f = sign
                * (Vector3::new(fr[0], fr[1], fr[2]) * local[0]
                    + Vector3::new(fr[3], fr[4], fr[5]) * local[1]
                    + Vector3::new(fr[6], fr[7], fr[8]) * local[2]);
            w.contact_force += f / subs as f64;
            w.contact_point += Vector3::from(c.pos) * f.norm();
            w.contact_weight += f.norm();
        }
        if self.diverged.is_none() && self.mj.qpos().iter().chain(self.mj.qvel()).any(|x| !x.is_finite()) {
            self.diverged = Some("MuJoCo's state became non-finite".into());
        }
    }
}

/// Apply phase: the held torque as `qfrc_applied`, each point force as the force and its
/// moment about the body's centre of mass in `xfrc_applied` (at the period's start, like the
/// rapier plant's), and the period's push torque `Σ J_pᵀ f`.
fn apply(mj: &mut MjData<Box<MjModel>>, w: &mut ExternalWrench, model: &RobotModel, data: &Data, base: &Vector3<f64>, tau: &[f64]) {
    let n = tau.len();
    mj.qfrc_applied_mut()[..n].copy_from_slice(tau);
    for x in mj.xfrc_applied_mut().iter_mut() {
        *x = [0.0; 6];
    }
    w.push_torque(data, base, |body, p, f| {
        let com = data.body_position[body] + data.body_rotation[body] * model.bodies()[body].com;
        let m = (p - com).cross(f);
        let x = &mut mj.xfrc_applied_mut()[body + 1];
        for k in 0..3 {
            x[k] += f[k];
            x[k + 3] += m[k];
        }
    });
}

/// MuJoCo's refusal, on one line.
fn load_error(e: impl std::fmt::Display) -> MujocoError {
    let reason = e.to_string().split_whitespace().collect::<Vec<_>>().join(" ");
    MujocoError::Load { reason }
}

/// MuJoCo's joint-space inertia `M(q)` (`mj_fullM` after `mj_forward`) of the MJCF written from
/// `model`, row-major: the check that every engine runs the same chain. Refused, as
/// [`crate::dynamics::mass_matrix`] refuses it, for a `q` of another length or with an entry
/// that is not finite, and for a state where M is not a finite number.
pub fn mujoco_mass_matrix(model: &RobotModel, q: &[f64]) -> Result<Vec<f64>, MujocoError> {
    quiet_mujoco();
    let options = ArmParams::default();
    let world = MjcfWorld {
        arm: &options,
        obstacles: &[],
        timestep: 1e-3,
        integrator: MujocoIntegrator::RK4,
        iterations: 100,
    };
    // q is checked as the crate's dynamics check it (right length, finite entries), and so is
    // the result: an entry of q that is finite but too large for the model gives a NaN M.
    model.check_vector("q", q).map_err(|e| FieldError::new("q", e.to_string()))?;
    let m = MjModel::from_xml_string(&arm_mjcf(model, &world)?).map_err(load_error)?;
    let mut d = MjData::new(Box::new(m));
    d.qpos_mut().copy_from_slice(q);
    d.forward();
    let n = model.nq();
    let mut out = vec![0.0; n * n];
    d.full_m(&mut out).map_err(|e| MujocoError::Load { reason: e.to_string() })?;
    if out.iter().any(|x| !x.is_finite()) {
        let e = crate::model::StateError::NonFiniteResult { what: "mass matrix" };
        return Err(FieldError::new("q", e.to_string()).into());
    }
    Ok(out)
}
