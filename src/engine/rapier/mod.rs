//! The rapier (f64) plant: the arm as multibody joints ([`arm`]), obstacles ([`obstacle`]),
//! human-like pushes (`crate::engine::push`), the external wrench of a period ([`wrench`]), and one control
//! period of an arm as a sequence of phases that the plain driver [`RapierSim`] and the bevy
//! systems both call:
//!
//! `forces → read state → control (or the fault reaction) → apply → physics substeps → ledger`
//!
//! Facts this relies on (rapier 0.36): the free axis of a joint is the X axis of its joint
//! frames; joint coordinates are `coords()[3]` (revolute) or `coords()[0]` (prismatic); joint
//! torques are applied as `+τ·a` on the child link and `−τ·a` on the parent; per-joint damping
//! defaults to 0.1 and is zeroed; user forces persist across steps and are reset every period;
//! multibody self-contacts are on by default and are switched off.

pub(crate) mod arm;
pub(crate) mod human;
pub(crate) mod obstacle;
pub(crate) mod wrench;

pub use super::push::{HandForce, ResolvedPush};
pub use super::scenery::{ArmParams, Human, Obstacle};
pub use arm::{ArmError, ContactSum, RapierArm};
pub use human::{ContactBooks, HumanRig};
pub use obstacle::ObstacleHandle;
pub use wrench::ExternalWrench;

use super::Sample;
use super::ledger::EnergyLedger;
use crate::control::{ControlError, Controller, ControllerParams, FaultReaction};
use crate::error::FieldError;
use crate::model::dynamics::kinetic_energy;
use crate::model::{Data, RobotModel};
use nalgebra::{DVector, Vector3};
use rapier3d_f64::prelude::*;
use std::sync::Arc;

/// Converts a nalgebra vector to rapier's (glam) vector.
#[inline]
pub fn to_glam(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

/// Converts rapier's (glam) vector to nalgebra.
#[inline]
pub fn to_na(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

/// Converts a nalgebra isometry to rapier's pose.
pub fn pose_of(iso: &nalgebra::Isometry3<f64>) -> Pose {
    let q = iso.rotation.coords;
    let t = iso.translation.vector;
    Pose::from_parts(Vector::new(t.x, t.y, t.z), Rotation::from_xyzw(q.x, q.y, q.z, q.w))
}

/// A new physics world for arms: gravity along `gravity`, steps of `dt`; refused for gravity
/// components outside ±1e3 m/s², a step outside [`crate::limits::DT_RANGE`] (down to its
/// lower end over [`crate::limits::MAX_SUBSTEPS`], a substep) and solver iterations outside
/// [`crate::limits::SOLVER_ITERATIONS_RANGE`].
pub fn new_world(gravity: Vector3<f64>, dt: f64, solver_iterations: usize) -> Result<PhysicsWorld, FieldError> {
    for &g in gravity.iter() {
        crate::error::check_range("gravity", g, -1e3, 1e3, " m/s²")?;
    }
    crate::error::check_physics_step("dt", dt)?;
    crate::error::check_solver_iterations("solver_iterations", solver_iterations)?;
    Ok(world_unchecked(gravity, dt, solver_iterations))
}

/// [`new_world`] for values already checked (a [`Timing`] and gravity that passed their checks).
pub(crate) fn world_unchecked(gravity: Vector3<f64>, dt: f64, solver_iterations: usize) -> PhysicsWorld {
    let mut w = PhysicsWorld::new();
    w.gravity = to_glam(&gravity);
    w.integration_parameters.dt = dt;
    w.integration_parameters.num_solver_iterations = solver_iterations.max(1);
    w
}

/// Why an arm could not be spawned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SpawnError {
    /// The controller's parameters (or the arm's inputs: reaction, pushes) do not fit.
    #[error("controller: {0}")]
    Params(#[from] FieldError),
    /// The multibody could not be built.
    #[error("{0}")]
    Arm(#[from] ArmError),
    /// The world's gravity is not the model's.
    #[error("the world's gravity {world:?} m/s² is not the model's {model:?} m/s² (the controller would compensate the wrong gravity)")]
    Gravity {
        /// The world's gravity \[m/s²\].
        world: [f64; 3],
        /// The model's gravity \[m/s²\].
        model: [f64; 3],
    },
}

/// Checks that the world's gravity is the model's (to 1e-9 m/s²).
pub fn check_gravity(world: &PhysicsWorld, model: &RobotModel) -> Result<(), SpawnError> {
    let w = to_na(world.gravity);
    let m = model.gravity();
    // NaN anywhere is a mismatch too.
    let gap = (w - m).abs().max();
    if gap.is_nan() || gap > 1e-9 {
        return Err(SpawnError::Gravity {
            world: [w.x, w.y, w.z],
            model: [m.x, m.y, m.z],
        });
    }
    Ok(())
}

/// The controller's error that stopped an arm, and when.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("at t = {t} s: {error}")]
pub struct ArmFault {
    /// Time of the control step that failed \[s\].
    pub t: f64,
    /// The controller's error (or [`ControlError::Collision`] when a collision reaction took
    /// over).
    pub error: ControlError,
}

/// The control phase of one arm: the controller's step, or — once it has failed — the safe
/// reaction, which holds until the fault is cleared. Writes the torque to apply and returns
/// whether the arm is faulted.
pub struct ControlPhase<'a> {
    pub controller: &'a mut Controller,
    pub fault: &'a mut Option<ArmFault>,
    pub reaction: FaultReaction,
    /// Scratch for the reaction (its own, since the controller's is not valid after an error).
    pub reaction_data: &'a mut Data,
}

impl ControlPhase<'_> {
    pub fn run(&mut self, t: f64, q: &[f64], qd: &[f64], dt: f64, torque: &mut DVector<f64>) -> bool {
        if self.fault.is_none() {
            let reacts = self
                .controller
                .params()
                .collision
                .as_ref()
                .filter(|c| c.reaction.is_some())
                .map(|c| c.threshold);
            match self.controller.step(t, q, qd, dt) {
                Ok(d) => match reacts {
                    Some(threshold) if d.collision => {
                        let norm = d.external_torque_estimate.norm();
                        *self.fault = Some(ArmFault {
                            t,
                            error: ControlError::Collision { norm, threshold },
                        });
                    }
                    _ => {
                        torque.copy_from(&d.torque);
                        return false;
                    }
                },
                Err(error) => *self.fault = Some(ArmFault { t, error }),
            }
        }
        let model = self.controller.model().clone();
        self.reaction().torque(&model, self.reaction_data, q, qd, dt, torque);
        true
    }

    /// The reaction in force: a detected collision's own (the task's `collision.reaction`), or
    /// the arm's fault reaction.
    fn reaction(&self) -> FaultReaction {
        match (&self.fault, self.controller.params().collision.as_ref()) {
            (
                Some(ArmFault {
                    error: ControlError::Collision { .. },
                    ..
                }),
                Some(c),
            ) => c.reaction.unwrap_or(self.reaction),
            _ => self.reaction,
        }
    }

    /// The kinematics the apply phase needs at this period's q.
    pub fn kinematics(&self, faulted: bool) -> &Data {
        if faulted { self.reaction_data } else { self.controller.dynamics() }
    }
}

/// The ledger phase: books the period into `sample`. A faulted arm's storage is its kinetic
/// energy plus the controller storage frozen at the fault (the reaction is passive on the
/// kinetic energy alone).
#[allow(clippy::too_many_arguments)]
pub fn book_period(
    ledger: &mut EnergyLedger,
    controller: &Controller,
    faulted: bool,
    data: &mut Data,
    torque: &DVector<f64>,
    wrench: &ExternalWrench,
    t: f64,
    sample: &mut Sample,
) {
    sample.control.copy_from(controller.diagnostics());
    if faulted {
        let model = controller.model();
        let (q, qd) = (sample.q.as_slice(), sample.qd.as_slice());
        let d = &mut sample.control;
        // A collision flag stops the arm in the period the controller stepped and raised it.
        let stepped_now = d.t == t;
        let ke = kinetic_energy(model, data, q, qd);
        crate::model::dynamics::gravity_torque(model, data, q);
        d.t = t;
        d.total_energy += ke - d.kinetic_energy;
        d.kinetic_energy = ke;
        d.torque.copy_from(torque);
        d.law_torque.copy_from(torque);
        // The observer does not run under the reaction: no estimate after the period the fault
        // came in (the last one, held, would book r·Δq of work every period).
        if !stepped_now {
            d.external_torque_estimate.fill(0.0);
            d.collision = false;
        }
    }
    let gravity = if faulted {
        &data.gravity_torque
    } else {
        &controller.dynamics().gravity_torque
    };
    sample.ledger = ledger.book_unchecked(&sample.control, sample.q.as_slice(), torque, gravity, &wrench.period_work());
    sample.tau_ext.copy_from(&wrench.tau_push);
    sample.tau_ext += &wrench.tau_contact;
    sample.fault = faulted;
}

/// What [`RapierSim::add_arm`] needs.
#[derive(Clone, Debug)]
pub struct ArmSpec {
    /// The arm's robot model (its gravity must be the world's).
    pub model: Arc<RobotModel>,
    /// The controller's parameters.
    pub params: ControllerParams,
    /// Initial joint positions, one per degree of freedom (rad or m).
    pub q0: Vec<f64>,
    /// Initial joint velocities, one per degree of freedom (rad/s or m/s).
    pub qd0: Vec<f64>,
    /// The multibody's options: base position, link radius, armature.
    pub options: ArmParams,
    /// Pushes on the arm's links, at most [`crate::limits::MAX_PUSHES`].
    pub pushes: Vec<ResolvedPush>,
    /// What the arm does once its controller has failed.
    pub reaction: FaultReaction,
}

impl ArmSpec {
    /// Checks what every plant checks of the arm's inputs before building anything, for a
    /// plant sampled every `dt`: the fault reaction and the pushes (at most
    /// [`crate::limits::MAX_PUSHES`], each on a link, each at least two periods long).
    pub fn validate_inputs(&self, dt: f64) -> Result<(), FieldError> {
        self.reaction.validate().map_err(|e| e.within("reaction"))?;
        crate::engine::push::check_pushes("pushes", &self.pushes, self.model.nq(), dt)
    }
}

/// One arm in a [`RapierSim`]: its plant, controller, external wrench, ledger and the sample of
/// its last period.
#[derive(Clone, Debug)]
pub struct ArmRig {
    pub(crate) plant: RapierArm,
    pub(crate) controller: Controller,
    pub(crate) pushes: Vec<ResolvedPush>,
    pub(crate) hands: Vec<HandForce>,
    pub(crate) wrench: ExternalWrench,
    pub(crate) ledger: EnergyLedger,
    /// The state at the start of the last period, the controller's record and the ledger.
    pub(crate) sample: Sample,
    /// The torque applied over the last period.
    pub(crate) torque: DVector<f64>,
    pub(crate) fault: Option<ArmFault>,
    pub(crate) reaction: FaultReaction,
    reaction_data: Data,
    pub(crate) options: ArmParams,
}

impl ArmRig {
    /// The arm's multibody in the rapier world.
    pub fn plant(&self) -> &RapierArm {
        &self.plant
    }
    /// The arm's controller (its tank, x̂₂, the record of its last step).
    pub fn controller(&self) -> &Controller {
        &self.controller
    }
    /// The pushes on the arm.
    pub fn pushes(&self) -> &[ResolvedPush] {
        &self.pushes
    }
    /// The forces held on the arm's links.
    pub fn hands(&self) -> &[HandForce] {
        &self.hands
    }
    /// The record of the last period: state at its start, the controller's record, the ledger.
    pub fn sample(&self) -> &Sample {
        &self.sample
    }
    /// The torque applied over the last period \[N m\].
    pub fn torque(&self) -> &DVector<f64> {
        &self.torque
    }
    /// The controller's fault, if it failed (the arm is then under its fault reaction).
    pub fn fault(&self) -> Option<&ArmFault> {
        self.fault.as_ref()
    }
    /// The reaction to a controller fault.
    pub fn reaction(&self) -> FaultReaction {
        self.reaction
    }
}

/// Timing of a sampled plant: the control period and the physics substeps in it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Timing {
    /// The control period \[s\].
    pub dt: f64,
    /// Physics substeps per control period (1 to [`crate::limits::MAX_SUBSTEPS`]); each is
    /// `dt / substeps` long.
    pub substeps: usize,
}

impl Timing {
    /// Checks the period, the substeps and the constraint solver's iterations against
    /// [`crate::limits`] (every sampled plant: rapier and MuJoCo).
    pub fn validate(&self, solver_iterations: usize) -> Result<(), FieldError> {
        use crate::limits::DT_RANGE;
        crate::error::check_range("timing.dt", self.dt, DT_RANGE.0, DT_RANGE.1, " s")?;
        crate::error::check_substeps("timing.substeps", self.substeps)?;
        crate::error::check_solver_iterations("solver_iterations", solver_iterations)
    }
}

/// A rapier world with arms and obstacles, stepped one control period at a time by plain
/// function calls (the bevy plugin runs the same phases as systems).
pub struct RapierSim {
    world: PhysicsWorld,
    timing: Timing,
    /// Simulated time at the start of the next period, and periods done.
    t: f64,
    ticks: u64,
    arms: Vec<ArmRig>,
    obstacles: Vec<(Obstacle, ObstacleHandle)>,
    humans: Vec<HumanRig>,
    /// Every arm's link colliders (what a person's contacts are booked against).
    arm_colliders: Vec<ColliderHandle>,
}

impl RapierSim {
    /// An empty world with `gravity`.
    pub fn new(gravity: Vector3<f64>, timing: Timing, solver_iterations: usize) -> Result<Self, FieldError> {
        for &g in gravity.iter() {
            crate::error::check_range("gravity", g, -1e3, 1e3, " m/s²")?;
        }
        timing.validate(solver_iterations)?;
        let h = timing.dt / timing.substeps as f64;
        Ok(Self {
            world: world_unchecked(gravity, h, solver_iterations),
            timing,
            t: 0.0,
            ticks: 0,
            arms: Vec::new(),
            obstacles: Vec::new(),
            humans: Vec::new(),
            arm_colliders: Vec::new(),
        })
    }

    /// The rapier world.
    pub fn world(&self) -> &PhysicsWorld {
        &self.world
    }
    /// The control period and the physics substeps.
    pub fn timing(&self) -> Timing {
        self.timing
    }
    /// Simulated time at the start of the next period \[s\].
    pub fn t(&self) -> f64 {
        self.t
    }
    /// Control periods done.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }
    /// The arms, in the order they were added.
    pub fn arms(&self) -> &[ArmRig] {
        &self.arms
    }
    /// The obstacles, in the order they were added.
    pub fn obstacles(&self) -> &[(Obstacle, ObstacleHandle)] {
        &self.obstacles
    }
    /// The people, in the order they were added.
    pub fn humans(&self) -> &[HumanRig] {
        &self.humans
    }

    /// Adds a person (validated, named apart from the others, at most
    /// [`crate::limits::MAX_PEOPLE`]); every arm's controller watches it from the next period on.
    /// Returns its index; a refused person changes nothing.
    pub fn add_human(&mut self, human: Human) -> Result<usize, FieldError> {
        human.validate()?;
        human.check_name_distinct(self.humans.iter().map(|r| &r.human))?;
        human.validate_for_step(self.timing.dt / self.timing.substeps.max(1) as f64)?;
        if self.humans.len() >= crate::limits::MAX_PEOPLE {
            return Err(FieldError::new("humans", format!("at most {} people", crate::limits::MAX_PEOPLE)));
        }
        let as_obstacle = human.as_obstacle();
        for a in &self.arms {
            a.options.check_for_people()?;
            if let Some(link) = as_obstacle.intersecting_link(&self.world, &a.plant) {
                return Err(FieldError::new(
                    "human",
                    format!("intersects link {link} of an arm where it starts"),
                ));
            }
        }
        let mut people = watched(&self.humans);
        people.push((human.region.clone(), human.shape.clone()));
        for a in &mut self.arms {
            a.controller.watch_people(a.options.link_radius, &people)?;
        }
        self.humans.push(HumanRig::insert(&mut self.world, human));
        for a in &mut self.arms {
            a.sample.people.resize(self.humans.len(), Default::default());
        }
        Ok(self.humans.len() - 1)
    }

    /// Commands a level's constant stiffness of arm `arm` from the next period on
    /// ([`Controller::set_stiffness`]); a refused command changes nothing.
    pub fn set_stiffness(&mut self, arm: usize, level: usize, command: crate::control::StiffnessCommand) -> Result<(), ControlError> {
        let count = self.arms.len();
        let rig = self
            .arms
            .get_mut(arm)
            .ok_or_else(|| FieldError::new("arm", format!("{arm}: the world has {count} arms")))?;
        rig.controller.set_stiffness(level, command)
    }

    /// Sets the forces held on arm `arm`'s links from the next period on (a drag), checked like
    /// the plugin's `HandForces` (at most [`crate::limits::MAX_HAND_FORCES`], each valid); a
    /// refused set changes nothing.
    pub fn set_hand_forces(&mut self, arm: usize, hands: Vec<HandForce>) -> Result<(), FieldError> {
        let rig = self
            .arms
            .get_mut(arm)
            .ok_or_else(|| FieldError::new("arm", format!("no arm {arm}")))?;
        HandForce::validate_all(&hands, rig.plant.model.nq(), "hands")?;
        rig.hands = hands;
        Ok(())
    }

    /// Adds a push on arm `arm`, checked like a scene's (at least two control periods long); a
    /// refused push changes nothing.
    pub fn add_push(&mut self, arm: usize, push: ResolvedPush) -> Result<(), FieldError> {
        let rig = self
            .arms
            .get_mut(arm)
            .ok_or_else(|| FieldError::new("arm", format!("no arm {arm}")))?;
        if rig.pushes.len() >= crate::limits::MAX_PUSHES {
            return Err(FieldError::new("pushes", format!("at most {} pushes", crate::limits::MAX_PUSHES)));
        }
        push.validate(rig.plant.model.nq())
            .and_then(|()| push.check_period(self.timing.dt))
            .map_err(|e| e.within("push"))?;
        rig.pushes.push(push);
        rig.wrench = ExternalWrench::new(&rig.plant.model, rig.pushes.len());
        Ok(())
    }

    /// Adds an obstacle (validated, at most [`crate::limits::MAX_OBSTACLES`] of them, a scene's
    /// bound); returns its index. Refused where it would intersect an
    /// arm's link (a contact that starts in penetration, which the solver resolves with an
    /// arbitrary impulse: the scene loader's check).
    pub fn add_obstacle(&mut self, obstacle: Obstacle) -> Result<usize, FieldError> {
        obstacle.validate()?;
        if self.obstacles.len() >= crate::limits::MAX_OBSTACLES {
            return Err(FieldError::new(
                "obstacles",
                format!("at most {} obstacles", crate::limits::MAX_OBSTACLES),
            ));
        }
        for (i, a) in self.arms.iter().enumerate() {
            if let Some(body) = obstacle.intersecting_link(&self.world, &a.plant) {
                return Err(FieldError::new(
                    "obstacle",
                    format!("intersects body {body} of arm {i} where it is (a contact that starts in penetration)"),
                ));
            }
        }
        let handle = obstacle.insert(&mut self.world);
        self.obstacles.push((obstacle, handle));
        Ok(self.obstacles.len() - 1)
    }

    /// Builds an arm in the world with its controller; returns its index. Refused where a link
    /// would intersect an obstacle or a person at `q0` (the scene loader's check); a refused
    /// arm's bodies are removed again.
    pub fn add_arm(&mut self, spec: ArmSpec) -> Result<usize, SpawnError> {
        check_gravity(&self.world, &spec.model)?;
        spec.validate_inputs(self.timing.dt)?;
        let mut controller = Controller::new(spec.model.clone(), spec.params, &spec.q0)?;
        if !self.humans.is_empty() {
            spec.options.check_for_people()?;
        }
        controller.watch_people(spec.options.link_radius, &watched(&self.humans))?;
        let obstacles: Vec<ColliderHandle> = self.obstacles.iter().map(|(_, h)| h.collider).collect();
        let people = self.humans.iter().map(|h| h.collider);
        let others = obstacles.iter().copied().chain(people);
        if let Some((hit, body)) = RapierArm::would_touch(&self.world, others, spec.model.clone(), &spec.options, &spec.q0, &spec.qd0)? {
            let what = match obstacles.iter().position(|&c| c == hit) {
                Some(i) => format!("obstacle {i}"),
                None => format!("person {}", self.humans.iter().position(|h| h.collider == hit).unwrap_or(0)),
            };
            return Err(SpawnError::Params(FieldError::new(
                "q0",
                format!("body {body} of the arm intersects {what} where the arm starts"),
            )));
        }
        let plant = RapierArm::spawn(&mut self.world, spec.model.clone(), &spec.options, &spec.q0, &spec.qd0)?;
        self.arm_colliders.extend(plant.colliders.iter().map(|(c, _)| *c));
        let n = spec.model.nq();
        let mut sample = Sample::zeros(n);
        sample.people.resize(self.humans.len(), Default::default());
        self.arms.push(ArmRig {
            options: spec.options,
            wrench: ExternalWrench::new(&spec.model, spec.pushes.len()),
            ledger: EnergyLedger::new(n),
            sample,
            torque: DVector::zeros(n),
            fault: None,
            reaction: spec.reaction,
            reaction_data: Data::new(&spec.model),
            pushes: spec.pushes,
            hands: Vec::new(),
            plant,
            controller,
        });
        Ok(self.arms.len() - 1)
    }

    /// One control period: forces, state, control, apply, physics substeps, ledger.
    pub fn step(&mut self) {
        let (dt, subs) = (self.timing.dt, self.timing.substeps.max(1));
        let t = self.t;
        for a in &mut self.arms {
            a.wrench.collect_forces(t, &a.pushes, &a.hands);
            a.plant
                .read_state_unchecked(&self.world, a.sample.q.as_mut_slice(), a.sample.qd.as_mut_slice());
            for (i, h) in self.humans.iter().enumerate() {
                let (p, v) = h.motion(&self.world);
                let pose = nalgebra::Isometry3::from_parts((p - a.plant.base).into(), h.rotation);
                // A motion the controller refuses (not finite, out of range) is the engine's
                // divergence: the sample reports it and the run ends.
                let refused = a.controller.set_person_motion(i, &pose, &v).is_err();
                if let Some(s) = a.sample.people.get_mut(i) {
                    s.motion_refused = refused;
                }
            }
            let mut phase = ControlPhase {
                controller: &mut a.controller,
                fault: &mut a.fault,
                reaction: a.reaction,
                reaction_data: &mut a.reaction_data,
            };
            let faulted = phase.run(t, a.sample.q.as_slice(), a.sample.qd.as_slice(), dt, &mut a.torque);
            a.sample.fault = faulted;
            a.wrench
                .apply(&mut self.world, &a.plant, phase.kinematics(faulted), a.torque.as_slice());
        }
        self.physics(t, dt, subs);
        for a in &mut self.arms {
            let faulted = a.sample.fault;
            book_period(
                &mut a.ledger,
                &a.controller,
                faulted,
                &mut a.reaction_data,
                &a.torque,
                &a.wrench,
                t,
                &mut a.sample,
            );
            let records = a.controller.people();
            for (i, (p, h)) in a.sample.people.iter_mut().zip(&self.humans).enumerate() {
                let b = h.books();
                *p = crate::engine::PersonSample {
                    // A faulted arm's controller no longer steps: its people are not watched.
                    control: if faulted {
                        crate::control::PersonRecord::default()
                    } else {
                        records.get(i).copied().unwrap_or_default()
                    },
                    contact_force: b.force,
                    energy_transferred: b.transferred,
                    in_contact: b.in_contact,
                    position: h.motion(&self.world).0,
                    motion_refused: p.motion_refused,
                };
            }
        }
        self.ticks += 1;
        self.t = self.ticks as f64 * dt;
    }

    /// The physics substeps of one period, with the kinematic obstacles moved along their
    /// scripts and each arm's contact torque and port work accumulated.
    fn physics(&mut self, t: f64, dt: f64, subs: usize) {
        let Self {
            world,
            obstacles,
            arms,
            humans,
            arm_colliders,
            ..
        } = self;
        for a in arms.iter_mut() {
            a.wrench.begin_substeps(world, &a.plant);
        }
        for p in humans.iter_mut() {
            p.begin_period();
        }
        substeps(
            world,
            dt,
            subs,
            |world, k, h| {
                for (o, handle) in obstacles.iter() {
                    if handle.body.is_some() {
                        handle.set_next_pose(world, &o.pose_at(t + (k + 1) as f64 * h));
                    }
                }
                // The people's books of the substep before, then their tethers for this one.
                for p in humans.iter_mut() {
                    if k > 0 {
                        p.after_substep(world, arm_colliders, h);
                    }
                    p.pull(world, t + k as f64 * h);
                }
            },
            |world, h| {
                for a in arms.iter_mut() {
                    a.wrench.after_substep(world, &a.plant, h, subs);
                }
            },
        );
        for p in humans.iter_mut() {
            p.after_substep(world, arm_colliders, dt / subs as f64);
            p.end_period();
        }
    }
}

/// What a controller watches of the world's people: each one's body region and shape.
fn watched(humans: &[HumanRig]) -> Vec<(crate::control::BodyRegion, crate::engine::scenery::ObstacleShape)> {
    humans.iter().map(|h| (h.human.region.clone(), h.human.shape.clone())).collect()
}

/// The physics phase of one period, as both drivers run it: `subs` steps of `h = dt / subs`,
/// each after `move_obstacles(world, k, h)` has set the kinematic obstacles' next poses and
/// followed by `after_substep(world, h)` (the arms' contact torques and port work).
pub fn substeps(
    world: &mut PhysicsWorld,
    dt: f64,
    subs: usize,
    mut move_obstacles: impl FnMut(&mut PhysicsWorld, usize, f64),
    mut after_substep: impl FnMut(&PhysicsWorld, f64),
) {
    let h = dt / subs as f64;
    for k in 0..subs {
        move_obstacles(world, k, h);
        world.integration_parameters.dt = h;
        world.step();
        after_substep(world, h);
    }
}

/// Refuses a world where an obstacle or a person (as an obstacle at its initial pose)
/// intersects a link of an arm of `model` at `q0`: a contact at t = 0 starts with an arbitrary
/// penetration that the solver resolves with an arbitrary impulse (17 kN on MuJoCo). The one
/// check of the scene loader and of every plant built from a spec of obstacles (rapier's own
/// worlds test their colliders, [`RapierSim::add_arm`]); the error names `obstacles[i]`,
/// `humans[k]` or, for an arm that cannot be built, `arm`.
pub(crate) fn check_initial_contact(
    model: &Arc<RobotModel>,
    options: &ArmParams,
    q0: &[f64],
    obstacles: &[Obstacle],
    people: &[Obstacle],
) -> Result<(), FieldError> {
    let all: Vec<Obstacle> = obstacles.iter().chain(people).cloned().collect();
    match initial_contact(model, options, q0, &all) {
        Ok(None) => Ok(()),
        Ok(Some((i, link))) => {
            let field = match i.checked_sub(obstacles.len()) {
                None => format!("obstacles[{i}]"),
                Some(k) => format!("humans[{k}]"),
            };
            Err(FieldError::new(
                field,
                format!("intersects the link '{link}' at the initial state (move it, or start the arm elsewhere)"),
            ))
        }
        Err(e) => Err(FieldError::new("arm", e.to_string())),
    }
}

/// The first obstacle that intersects a link of an arm of `model` at `q0`, and the link.
pub fn initial_contact(
    model: &Arc<RobotModel>,
    options: &ArmParams,
    q0: &[f64],
    obstacles: &[Obstacle],
) -> Result<Option<(usize, String)>, SpawnError> {
    let mut world = world_unchecked(model.gravity(), 1e-3, 1);
    let arm = RapierArm::spawn(&mut world, model.clone(), options, q0, &vec![0.0; model.nq()])?;
    for (i, o) in obstacles.iter().enumerate() {
        if let Some(body) = o.intersecting_link(&world, &arm) {
            let link = model
                .frames()
                .iter()
                .find(|f| f.body == Some(body))
                .map_or_else(|| format!("body {body}"), |f| f.name.clone());
            return Ok(Some((i, link)));
        }
    }
    Ok(None)
}
