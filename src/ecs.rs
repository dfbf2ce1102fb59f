//! The bevy_ecs integration, in the style of bevy_rapier: the f64 rapier world as a resource,
//! components on each arm entity, and systems in named, ordered sets:
//!
//! `Pushes → ReadState → Control → ApplyTorques → PhysicsStep → Ledger`
//!
//! One run of the schedule is one control period (`ControlTiming::dt`), with
//! `ControlTiming::substeps` physics steps in it (torques and push forces held). It runs with a
//! bare `World` + `Schedule` ([`add_systems`]) and in a `bevy_app` `App`
//! ([`PassiveImpedancePlugin`], in `Update` by default). Several arms in one world each have
//! their own controller and tank; arm colliders do not collide with other arms (collision
//! groups), so arms do not interfere.

use crate::control::{Controller, ControllerParams, Diagnostics};
use crate::model::{Data, RobotModel};
use crate::plant::{ArmOptions, Obstacle, PlantError, RapierArm};
use crate::push::ResolvedPush;
use bevy_ecs::prelude::*;
use nalgebra::{DVector, Matrix3xX, Vector3};
use rapier3d_f64::prelude::PhysicsWorld;
use std::sync::Arc;

/// The f64 rapier world shared by every arm.
#[derive(Resource)]
pub struct RapierWorld(pub PhysicsWorld);

/// Control period and physics substeps per control period.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct ControlTiming {
    pub dt: f64,
    pub substeps: usize,
}

/// Simulated time at the start of the current control period.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq)]
pub struct SimClock {
    pub t: f64,
    pub ticks: u64,
}

/// The robot model of an arm (shared with its controller and plant).
#[derive(Component, Clone)]
pub struct ArmModel(pub Arc<RobotModel>);

/// The arm's controller, with its tank and x̂₂.
#[derive(Component, Clone)]
pub struct ImpedanceController(pub Controller);

/// Joint positions and velocities read from the engine at the start of the period.
#[derive(Component, Clone, Debug)]
pub struct JointState {
    pub q: DVector<f64>,
    pub qd: DVector<f64>,
}

/// The joint torque commanded for the current period.
#[derive(Component, Clone, Debug)]
pub struct JointTorques(pub DVector<f64>);

/// The arm's bodies, joints and colliders in the rapier world.
#[derive(Component, Clone)]
pub struct RapierArmHandles(pub RapierArm);

/// The pushes acting on this arm.
#[derive(Component, Clone, Default)]
pub struct Pushes(pub Vec<ResolvedPush>);

/// External joint torques and forces on the arm over the current period.
#[derive(Component, Clone, Debug)]
pub struct ExternalWrench {
    /// `Σ J_pᵀ f` of the pushes.
    pub tau_push: DVector<f64>,
    /// `Σ J_pᵀ f` of the contacts (average over the substeps).
    pub tau_contact: DVector<f64>,
    /// Total push and contact force on the arm [N].
    pub push_force: Vector3<f64>,
    pub contact_force: Vector3<f64>,
    /// Port work of this period [J].
    pub work_push: f64,
    pub work_contact: f64,
    forces: Vec<(usize, Vector3<f64>, Vector3<f64>)>,
    tau_c: DVector<f64>,
    data: Data,
    jp: Matrix3xX<f64>,
    q: Vec<f64>,
    qd: Vec<f64>,
}

/// The energy ledger of an arm: storage, port work, and what is left over.
#[derive(Component, Clone, Debug, Default)]
pub struct EnergyLedger {
    /// S_o at the first period.
    pub initial_total_energy: Option<f64>,
    /// W_ext = Σ q̇ᵀ τ_ext dt by pushes and by contacts, up to the start of the current period.
    pub work_push: f64,
    pub work_contact: f64,
    /// S_o(t) − S_o(0) − W_ext(t) at the start of the current period.
    pub residual: f64,
    /// The engine's part of the residual, Σ ΔKE − τ_cᵀΔq − W_ext over the periods so far
    /// (τ_c = τ − g(q): what the plant's integrator, contact handling and model mismatch made
    /// or lost); the rest of the residual is the controller's balance ΔS_c + τ_cᵀΔq (≤ 0 while
    /// the tank can pay, see `TankParams::debit_sampling`).
    pub engine_residual: f64,
    /// The last period's kinetic energy, q, τ_c and external work (to close its books).
    prev_kinetic: f64,
    prev_q: Vec<f64>,
    prev_tau_c: Vec<f64>,
    prev_work: f64,
    /// The last row.
    pub last: Option<LedgerRow>,
}

/// One row of the ledger (the state at the start of a period).
#[derive(Clone, Debug, PartialEq)]
pub struct LedgerRow {
    pub t: f64,
    pub kinetic_energy: f64,
    pub primary_spring_energy: f64,
    pub null_spring_energy: f64,
    pub tank_energy: f64,
    pub total_energy: f64,
    pub external_work_push: f64,
    pub external_work_contact: f64,
    pub energy_residual: f64,
    pub engine_residual: f64,
    pub push_force: Vector3<f64>,
    pub contact_force: Vector3<f64>,
}

/// Every period's controller diagnostics and ledger row, for logs (optional component).
#[derive(Component, Clone, Default)]
pub struct ArmLog {
    pub rows: Vec<(Diagnostics, LedgerRow, Vec<f64>, Vec<f64>)>,
}

/// The ordered system sets of one control period.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PassiveImpedanceSet {
    Pushes,
    ReadState,
    Control,
    ApplyTorques,
    PhysicsStep,
    Ledger,
}

/// The sets of one period, chained in order.
fn period_sets() -> bevy_ecs::schedule::ScheduleConfigs<bevy_ecs::schedule::InternedSystemSet> {
    use PassiveImpedanceSet::*;
    (Pushes, ReadState, Control, ApplyTorques, PhysicsStep, Ledger).chain()
}

/// The systems of one period, each in its set.
fn period_systems() -> bevy_ecs::schedule::ScheduleConfigs<bevy_ecs::system::ScheduleSystem> {
    use PassiveImpedanceSet::*;
    (
        push_forces.in_set(Pushes),
        read_state.in_set(ReadState),
        control.in_set(Control),
        apply_torques.in_set(ApplyTorques),
        physics_step.in_set(PhysicsStep),
        (ledger, advance_clock).chain().in_set(Ledger),
    )
        .into_configs()
}

/// Adds the systems in their chained sets to a schedule (one run = one control period).
pub fn add_systems(schedule: &mut Schedule) {
    schedule.configure_sets(period_sets());
    schedule.add_systems(period_systems());
}

/// Inserts the resources: a rapier world with `gravity`, the timing, the clock.
pub fn insert_resources(world: &mut World, gravity: Vector3<f64>, timing: ControlTiming, solver_iterations: usize) {
    world.insert_resource(RapierWorld(crate::plant::new_world(
        gravity,
        timing.dt / timing.substeps.max(1) as f64,
        solver_iterations,
    )));
    world.insert_resource(timing);
    world.insert_resource(SimClock::default());
}

/// Adds a fixed obstacle to the rapier world resource.
pub fn add_obstacle(world: &mut World, obstacle: &Obstacle) {
    let mut rw = world.resource_mut::<RapierWorld>();
    obstacle.insert(&mut rw.0);
}

/// What [`spawn_arm`] needs.
pub struct ArmSpawn {
    pub model: Arc<RobotModel>,
    pub params: ControllerParams,
    pub q0: Vec<f64>,
    pub qd0: Vec<f64>,
    pub options: ArmOptions,
    pub pushes: Vec<ResolvedPush>,
    /// Keep every period's diagnostics in an [`ArmLog`].
    pub log: bool,
}

/// Errors spawning an arm.
#[derive(Debug, thiserror::Error)]
pub enum SpawnError {
    #[error("{0}")]
    Plant(#[from] PlantError),
    #[error("{0}")]
    Params(#[from] crate::control::ParamError),
    #[error("the world has no RapierWorld resource: call insert_resources or add the plugin first")]
    NoWorld,
}

/// Builds the arm in the rapier world and spawns its entity with every component.
pub fn spawn_arm(world: &mut World, spec: ArmSpawn) -> Result<Entity, SpawnError> {
    let controller = Controller::new(spec.model.clone(), spec.params, &spec.q0)?;
    let arm = {
        let mut rw = world.get_resource_mut::<RapierWorld>().ok_or(SpawnError::NoWorld)?;
        let arm = RapierArm::spawn(&mut rw.0, spec.model.clone(), &spec.options, &spec.q0, &spec.qd0)?;
        // Arms collide with obstacles, not with each other.
        use rapier3d_f64::prelude::{Group, InteractionGroups, InteractionTestMode};
        for (c, _) in &arm.colliders {
            if let Some(col) = rw.0.colliders.get_mut(*c) {
                col.set_collision_groups(InteractionGroups::new(Group::GROUP_32, !Group::GROUP_32, InteractionTestMode::And));
            }
        }
        arm
    };
    let n = spec.model.nq();
    let wrench = ExternalWrench {
        tau_push: DVector::zeros(n),
        tau_contact: DVector::zeros(n),
        push_force: Vector3::zeros(),
        contact_force: Vector3::zeros(),
        work_push: 0.0,
        work_contact: 0.0,
        forces: Vec::with_capacity(spec.pushes.len()),
        tau_c: DVector::zeros(n),
        data: Data::new(&spec.model),
        jp: Matrix3xX::zeros(n),
        q: vec![0.0; n],
        qd: vec![0.0; n],
    };
    let mut e = world.spawn((
        ArmModel(spec.model.clone()),
        ImpedanceController(controller),
        JointState {
            q: DVector::from_column_slice(&spec.q0),
            qd: DVector::from_column_slice(&spec.qd0),
        },
        JointTorques(DVector::zeros(n)),
        RapierArmHandles(arm),
        Pushes(spec.pushes),
        wrench,
        EnergyLedger::default(),
    ));
    if spec.log {
        e.insert(ArmLog::default());
    }
    Ok(e.id())
}

/// Pushes: the force of every push at the current time.
pub fn push_forces(clock: Res<SimClock>, mut arms: Query<(&Pushes, &mut ExternalWrench)>) {
    for (pushes, mut w) in &mut arms {
        let w = &mut *w;
        w.forces.clear();
        w.push_force = Vector3::zeros();
        for p in &pushes.0 {
            let f = p.force(clock.t);
            if f != Vector3::zeros() {
                w.forces.push((p.body, p.point, f));
                w.push_force += f;
            }
        }
    }
}

/// Reads q, q̇ of every arm from the engine.
pub fn read_state(rw: Res<RapierWorld>, mut arms: Query<(&RapierArmHandles, &mut JointState)>) {
    for (arm, mut s) in &mut arms {
        let s = &mut *s;
        arm.0.read_state(&rw.0, s.q.as_mut_slice(), s.qd.as_mut_slice());
    }
}

/// Runs every arm's controller for one period.
pub fn control(
    clock: Res<SimClock>,
    timing: Res<ControlTiming>,
    mut arms: Query<(&mut ImpedanceController, &JointState, &mut JointTorques)>,
) {
    for (mut c, s, mut tau) in &mut arms {
        // A state the controller rejects (NaN from a diverged engine) gives zero torque; the
        // ledger then shows the non-finite state.
        match c.0.step(clock.t, s.q.as_slice(), s.qd.as_slice(), timing.dt) {
            Ok(d) => tau.0.copy_from(&d.torque),
            Err(_) => tau.0.fill(0.0),
        }
    }
}

/// Resets the user forces, applies the joint torques and the push forces.
pub fn apply_torques(
    mut rw: ResMut<RapierWorld>,
    mut arms: Query<(&RapierArmHandles, &ImpedanceController, &JointTorques, &mut ExternalWrench)>,
) {
    for (arm, c, tau, mut w) in &mut arms {
        let arm = &arm.0;
        let data = c.0.dynamics(); // kinematics at the q of this period
        arm.reset_forces(&mut rw.0);
        arm.add_joint_torques(&mut rw.0, data, tau.0.as_slice());
        let w = &mut *w;
        w.tau_push.fill(0.0);
        for (body, point, f) in &w.forces {
            let p_model = data.body_position[*body] + data.body_rotation[*body] * point;
            arm.add_force_at_point(&mut rw.0, *body, &(p_model + arm.base), f);
            data.point_jacobian(*body, &p_model, &mut w.jp);
            w.tau_push.gemv_tr(1.0, &w.jp, f, 1.0);
        }
    }
}

/// Steps the physics `substeps` times; after each, accumulates the port work of pushes and
/// contacts (`h τᵀ q̇⁺`: rapier's integrator moves the joints by `h q̇⁺`).
pub fn physics_step(mut rw: ResMut<RapierWorld>, timing: Res<ControlTiming>, mut arms: Query<(&RapierArmHandles, &mut ExternalWrench)>) {
    let subs = timing.substeps.max(1);
    let h = timing.dt / subs as f64;
    for (_, mut w) in &mut arms {
        w.work_push = 0.0;
        w.work_contact = 0.0;
        w.tau_contact.fill(0.0);
        w.contact_force = Vector3::zeros();
    }
    // The state at the start of the first substep; each substep's read after its step is the
    // start of the next one.
    for (arm, mut w) in &mut arms {
        let w = &mut *w;
        arm.0.read_state(&rw.0, &mut w.q, &mut w.qd);
    }
    for _ in 0..subs {
        rw.0.integration_parameters.dt = h;
        rw.0.step();
        for (arm, mut w) in &mut arms {
            let w = &mut *w;
            let arm = &arm.0;
            // Contact impulses of this substep, with the Jacobian at its start.
            crate::model::dynamics::forward_kinematics(&arm.model, &mut w.data, &w.q, None);
            w.tau_c.fill(0.0);
            let f = arm.add_contact_torque(&rw.0, &w.data, h, w.tau_c.as_mut_slice(), &mut w.jp);
            arm.read_state(&rw.0, &mut w.q, &mut w.qd);
            let qd = nalgebra::DVectorView::from_slice(&w.qd, w.qd.len());
            w.work_push += h * w.tau_push.dot(&qd);
            w.work_contact += h * w.tau_c.dot(&qd);
            w.tau_contact.axpy(1.0 / subs as f64, &w.tau_c, 1.0);
            w.contact_force += f / subs as f64;
        }
    }
}

/// The ledger: S_o at the start of the period against the work done on the arm so far.
pub fn ledger(
    clock: Res<SimClock>,
    mut arms: Query<(
        &ImpedanceController,
        &JointState,
        &ExternalWrench,
        &mut EnergyLedger,
        Option<&mut ArmLog>,
    )>,
) {
    for (c, s, w, mut l, log) in &mut arms {
        let d = c.0.diagnostics();
        let s0 = *l.initial_total_energy.get_or_insert(d.total_energy);
        // Close the engine's books of the last period: ΔKE − τ_cᵀΔq − W_ext.
        let l = &mut *l;
        if !l.prev_q.is_empty() {
            let mut work = 0.0;
            for i in 0..l.prev_q.len() {
                work += l.prev_tau_c[i] * (s.q[i] - l.prev_q[i]);
            }
            l.engine_residual += d.kinetic_energy - l.prev_kinetic - work - l.prev_work;
        }
        let row = LedgerRow {
            t: clock.t,
            kinetic_energy: d.kinetic_energy,
            primary_spring_energy: d.primary_spring_energy,
            null_spring_energy: d.null_spring_energy,
            tank_energy: d.tank_energy,
            total_energy: d.total_energy,
            external_work_push: l.work_push,
            external_work_contact: l.work_contact,
            energy_residual: d.total_energy - s0 - l.work_push - l.work_contact,
            engine_residual: l.engine_residual,
            push_force: w.push_force,
            contact_force: w.contact_force,
        };
        l.residual = row.energy_residual;
        l.work_push += w.work_push;
        l.work_contact += w.work_contact;
        let g = &c.0.dynamics().gravity_torque;
        l.prev_q.clear();
        l.prev_q.extend_from_slice(s.q.as_slice());
        l.prev_tau_c.clear();
        l.prev_tau_c.extend(d.torque.iter().zip(g.iter()).map(|(t, g)| t - g));
        l.prev_kinetic = d.kinetic_energy;
        l.prev_work = w.work_push + w.work_contact;
        if let Some(mut log) = log {
            log.rows
                .push((d.clone(), row.clone(), s.q.as_slice().to_vec(), s.qd.as_slice().to_vec()));
        }
        l.last = Some(row);
    }
}

/// Advances the clock by one control period.
pub fn advance_clock(mut clock: ResMut<SimClock>, timing: Res<ControlTiming>) {
    clock.ticks += 1;
    clock.t = clock.ticks as f64 * timing.dt;
}

/// The schedule label the plugin runs in by default (`bevy_app`'s `Update`).
pub use bevy_app::Update as DefaultSchedule;

/// Installs the resources and systems in a `bevy_app` `App`: one control period per run of
/// `schedule` (default `Update`, i.e. one per `App::update`).
pub struct PassiveImpedancePlugin {
    pub gravity: Vector3<f64>,
    pub timing: ControlTiming,
    pub solver_iterations: usize,
}

impl Default for PassiveImpedancePlugin {
    fn default() -> Self {
        Self {
            gravity: Vector3::new(0.0, 0.0, -9.81),
            timing: ControlTiming { dt: 1e-3, substeps: 1 },
            solver_iterations: 4,
        }
    }
}

impl bevy_app::Plugin for PassiveImpedancePlugin {
    fn build(&self, app: &mut bevy_app::App) {
        insert_resources(app.world_mut(), self.gravity, self.timing, self.solver_iterations);
        app.configure_sets(DefaultSchedule, period_sets());
        app.add_systems(DefaultSchedule, period_systems());
    }
}
