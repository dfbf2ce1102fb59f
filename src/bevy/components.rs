//! The components and resources of the plugin, in the style of bevy_rapier: a user spawns an
//! arm or an obstacle with a few description components, an init system builds it in the rapier
//! world and adds the runtime components, and despawning the entity removes it again.
//!
//! Spawn an arm with [`Arm`], [`ArmControllerParams`] and, optionally, [`InitialJointState`],
//! [`ArmParamsComponent`], [`ArmFaultReaction`], [`Pushes`], [`HandForces`]:
//!
//! ```ignore
//! commands.spawn((Arm::new(model), ArmControllerParams(params), InitialJointState::at_rest(q0)));
//! ```
//!
//! The init system adds [`ArmController`], [`JointState`], [`JointTorques`],
//! [`RapierMultibody`], [`ArmWrench`], [`ArmLedger`], [`ArmSample`], a `Transform` at the base,
//! and one child entity per link with [`ArmLink`], [`LinkPose`] and a `Transform` written back
//! every period. A controller error adds [`ArmFaulted`]; removing it resumes control.

use crate::control::{Controller, ControllerParams, FaultReaction};
use crate::engine::Sample;
use crate::engine::ledger::EnergyLedger;
use crate::engine::rapier::{
    ArmFault, ArmParams, ExternalWrench, HandForce, Obstacle, ObstacleHandle, RapierArm, ResolvedPush, SpawnError,
};
use crate::error::FieldError;
use crate::model::{Data, RobotModel};
use bevy_ecs::prelude::*;
use nalgebra::{DVector, Isometry3, Vector3};
use rapier3d_f64::prelude::PhysicsWorld;
use std::collections::HashMap;
use std::sync::Arc;

/// The plugin's configuration. Installed with `init_resource`: one the user inserted first wins.
#[derive(Resource, Clone, Debug, PartialEq)]
pub struct PassiveImpedanceParams {
    /// World gravity \[m/s²\]; every arm's model must have the same.
    pub gravity: Vector3<f64>,
    /// Control period \[s\] (in the fixed schedule, also `Time<Fixed>`'s timestep).
    pub control_period: f64,
    /// Physics steps per control period (torques held).
    pub substeps: usize,
    /// Rapier's solver iterations per physics step (`num_solver_iterations`).
    pub solver_iterations: usize,
    /// The reaction of an arm whose controller fails, unless the arm has its own
    /// [`ArmFaultReaction`].
    pub fault_reaction: FaultReaction,
}

impl PassiveImpedanceParams {
    /// Checks every number against [`crate::limits`] (the same bounds as a scene's `dt`,
    /// `substeps`, `solver_iterations`, gravity and fault reaction).
    pub fn validate(&self) -> Result<(), FieldError> {
        use crate::limits::DT_RANGE;
        for &g in self.gravity.iter() {
            crate::error::check_range("gravity", g, -1e3, 1e3, " m/s²")?;
        }
        crate::error::check_range("control_period", self.control_period, DT_RANGE.0, DT_RANGE.1, " s")?;
        crate::error::check_substeps("substeps", self.substeps)?;
        crate::error::check_solver_iterations("solver_iterations", self.solver_iterations)?;
        self.fault_reaction.validate().map_err(|e| e.within("fault_reaction"))
    }

    /// Whether `other` differs only in what may change while the world runs (the fault
    /// reaction): gravity, the period, substeps and solver iterations are the world's.
    pub(crate) fn same_world(&self, other: &Self) -> bool {
        self.gravity == other.gravity
            && self.control_period == other.control_period
            && self.substeps == other.substeps
            && self.solver_iterations == other.solver_iterations
    }
}

/// The parameters the systems run with: the last [`PassiveImpedanceParams`] that passed
/// [`PassiveImpedanceParams::validate`] (none before the first valid one; then no world is
/// built). An invalid edit is reported and never applied.
#[derive(Resource, Clone, Debug, Default, PartialEq)]
pub struct AcceptedParams(pub(crate) Option<PassiveImpedanceParams>);

impl AcceptedParams {
    /// The accepted parameters (the defaults before any were accepted).
    pub fn get(&self) -> PassiveImpedanceParams {
        self.0.clone().unwrap_or_default()
    }
}

/// What went wrong with an entity or resource of the plugin.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PluginError {
    /// An arm could not be built (it carries [`ArmSpawnFailed`]).
    #[error("the arm could not be built: {0}")]
    Spawn(#[from] SpawnError),
    /// The controller refused a period or a command (the arm carries [`ArmFaulted`] and is
    /// under its fault reaction).
    #[error("controller: {0}")]
    Control(#[from] crate::control::ControlError),
    /// A component or resource value was refused and not applied; the field names the
    /// component (`ArmFaultReaction.damping`, `HandForces[0].force`, ...).
    #[error("{0}")]
    Invalid(#[from] FieldError),
}

/// A message for the app: which entity (none for a resource) and what went wrong. Every
/// refused value, failed spawn and controller fault sends one (read it with a
/// `MessageReader<PassiveImpedanceError>`).
#[derive(bevy_ecs::message::Message, Clone, Debug, PartialEq)]
pub struct PassiveImpedanceError {
    /// The arm or obstacle, or `None` for [`PassiveImpedanceParams`].
    pub entity: Option<Entity>,
    /// What went wrong.
    pub error: PluginError,
}

/// The obstacle could not be built, or its [`ObstaclePose`] was refused: why. A refused pose
/// is not applied (the obstacle stays where it was); a refused collider builds nothing.
#[derive(Component, Clone, Debug, PartialEq)]
pub struct ObstacleFailed(pub FieldError);

/// The last valid values of an arm's inputs, the ones the systems apply (an invalid edit of
/// [`ArmFaultReaction`], [`Pushes`] or [`HandForces`] is refused and reported, and these stay).
/// Only the plugin makes one, for one arm: one copied to another arm is replaced (reported).
#[derive(Component, Clone, Debug)]
pub struct AcceptedInputs {
    /// The arm they were accepted for.
    pub(crate) owner: Entity,
    /// The pushes and hand forces last refused (reported once, not every period they stay).
    pub(crate) refused: Option<(Vec<ResolvedPush>, Vec<HandForce>)>,
    pub(crate) reaction: FaultReaction,
    /// Whether the reaction is the arm's own (its [`ArmFaultReaction`] was given or edited) or
    /// follows the configuration's `fault_reaction`.
    pub(crate) own_reaction: bool,
    pub(crate) pushes: Vec<ResolvedPush>,
    pub(crate) hands: Vec<HandForce>,
}

/// Marks an arm the plugin has built once (it stays when the arm is built again in a replaced
/// world): a first build checks the arm against the obstacles, and reads its descriptions.
#[derive(Component, Clone, Copy, Debug, Default)]
pub(crate) struct WasBuilt;

/// The plugin's own count of periods, which [`SimClock`] shows: an app cannot name it, so an
/// edited or removed clock is put back from it.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct ClockRecord(pub(crate) SimClock);

/// The plugin's own record of the parameters it accepted, which [`AcceptedParams`] shows: an
/// app cannot name it, so a removed or replaced [`AcceptedParams`] is put back from it.
#[derive(Resource, Clone, Debug, Default, PartialEq)]
pub(crate) struct AcceptedRecord(pub(crate) Option<PassiveImpedanceParams>);

impl Default for PassiveImpedanceParams {
    fn default() -> Self {
        Self {
            gravity: crate::model::STANDARD_GRAVITY,
            control_period: 1e-3,
            substeps: 1,
            solver_iterations: 4,
            fault_reaction: FaultReaction::default(),
        }
    }
}

/// The f64 rapier world shared by every arm and obstacle (created from the configuration when
/// the first system runs, unless the user inserted one).
#[derive(Resource)]
pub struct RapierWorld(pub PhysicsWorld);

/// Simulated time at the start of the next control period, and periods done. The plugin's: an
/// edit is reported and undone (its time drives the pushes, trajectories and schedules).
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq)]
pub struct SimClock {
    /// Simulated time at the start of the next control period \[s\] (`ticks` times the period).
    pub t: f64,
    /// Control periods done.
    pub ticks: u64,
}

/// What the init systems built, by entity, so that a despawned entity's bodies, joints and
/// colliders can be removed.
#[derive(Resource, Default)]
pub struct BackendRegistry {
    pub arms: HashMap<Entity, RapierArm>,
    /// Each obstacle as the plugin built and last moved it (its [`ObstacleBody`] is put back
    /// from here).
    pub obstacles: HashMap<Entity, ObstacleBody>,
}

/// Spawns an arm: its robot model.
#[derive(Component, Clone)]
pub struct Arm {
    /// The arm's robot model (its gravity must be the [`RapierWorld`]'s).
    pub model: Arc<RobotModel>,
}

impl Arm {
    /// An arm of `model`.
    pub fn new(model: Arc<RobotModel>) -> Self {
        Self { model }
    }
}

/// The arm's controller parameters. An edit goes to [`crate::Controller::set_params`]. The
/// stiffness commands ([`StiffnessCommands`], [`StiffnessSchedule`]) write the constant
/// stiffnesses they commanded back here, unmarked as changed, so that editing another parameter
/// later keeps them; after a refused edit the component is left as the app set it until then.
#[derive(Component, Clone, Debug)]
pub struct ArmControllerParams(pub ControllerParams);

/// The arm's joint state at spawn (default: the zero configuration at rest).
#[derive(Component, Clone, Debug, PartialEq)]
pub struct InitialJointState {
    /// Joint positions, one per degree of freedom (rad or m).
    pub q: Vec<f64>,
    /// Joint velocities, one per degree of freedom (rad/s or m/s).
    pub qd: Vec<f64>,
}

impl InitialJointState {
    /// At `q`, at rest.
    pub fn at_rest(q: Vec<f64>) -> Self {
        let qd = vec![0.0; q.len()];
        Self { q, qd }
    }
}

/// The arm's rapier options (base position, capsule radius, armature).
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct ArmParamsComponent(pub ArmParams);

/// The arm's own reaction to a controller failure. Without one, the arm follows the
/// configuration's `fault_reaction` (also when it changes).
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct ArmFaultReaction(pub FaultReaction);

/// Pushes on the arm; more may be added at run time.
#[derive(Component, Clone, Debug, Default)]
pub struct Pushes(pub Vec<ResolvedPush>);

/// Forces held on points of the arm's links while present (a mouse drag is one), set by the app
/// every frame.
#[derive(Component, Clone, Debug, Default)]
pub struct HandForces(pub Vec<HandForce>);

/// Targets an app streams to an arm (a game updates it every frame): the control system hands a
/// changed command to the controller before the next period. The controller's internal targets
/// follow it as far as the tank can pay; `ArmSample` reports the lag.
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct TargetCommand {
    /// The primary target: pose and velocity (world frame).
    pub primary: Option<crate::control::PoseCommand>,
    /// The null-space target: joint positions and velocities.
    pub null: Option<(Vec<f64>, Vec<f64>)>,
}

/// Stiffnesses an app commands while the arm runs (online impedance): when the component
/// changes, each `(level, command)` is handed to the controller in order
/// ([`crate::Controller::set_stiffness`]; levels count from 1, the primary task, to r, the joint
/// posture). The applied stiffness follows as far as the tank pays the spring energy a raise
/// adds; `ArmSample` shows it against the desired one. A refused command is reported as a
/// [`PassiveImpedanceError`] message and changes nothing.
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct StiffnessCommands(pub Vec<(usize, crate::control::StiffnessCommand)>);

/// A scripted sequence of stiffness commands (a rapier scene's `stiffness_commands`): each is
/// handed to the controller before the first period starting at or after `t − dt/2`; `next`
/// counts those handed over (0 for a new schedule: commands replaced in place keep it, so the
/// first `next` of them count as handed over). A refused command is reported and skipped; a
/// `next` past the commands is reported, and nothing of the schedule is handed over until it
/// changes.
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct StiffnessSchedule {
    /// The commands, in time order.
    pub commands: Vec<crate::control::ScheduledStiffness>,
    /// How many have been handed to the controller.
    pub next: usize,
}

/// The arm could not be built; the entity is left as it is.
#[derive(Component, Clone, Debug)]
pub struct ArmSpawnFailed(pub SpawnError);

/// The arm's controller, with its tank and x̂₂.
#[derive(Component, Clone)]
pub struct ArmController(pub Controller);

/// Joint positions and velocities read from the engine at the start of the period.
#[derive(Component, Clone, Debug)]
pub struct JointState {
    /// Joint positions (rad or m).
    pub q: DVector<f64>,
    /// Joint velocities (rad/s or m/s).
    pub qd: DVector<f64>,
}

/// The joint torque applied over the current period (the controller's, or the fault reaction's).
#[derive(Component, Clone, Debug)]
pub struct JointTorques(pub DVector<f64>);

/// The arm's multibody in the rapier world: bodies, joints, colliders and the model.
#[derive(Component, Clone)]
pub struct RapierMultibody(pub RapierArm);

/// The forces on the arm over the current period and the port work they did.
#[derive(Component, Clone)]
pub struct ArmWrench(pub ExternalWrench);

/// The arm's energy ledger.
#[derive(Component, Clone)]
pub struct ArmLedger(pub EnergyLedger);

/// The record of the arm's last period: state, the controller's record, the ledger's books.
#[derive(Component, Clone)]
pub struct ArmSample(pub Sample);

/// Every period's record, when present (for tests and headless runs; grows with the run).
#[derive(Component, Clone, Default)]
pub struct ArmLog(pub Vec<Sample>);

/// A dynamics workspace for the arm's fault reaction and its link poses, and whether the arm
/// ran its fault reaction in the last period (its controller then resumes with
/// [`crate::Controller::resume`] once the fault is cleared).
#[derive(Component, Clone)]
pub struct ArmScratch(pub Data, pub(crate) bool);

/// The controller failed: when, and why. The arm is under its fault reaction until this is
/// removed.
#[derive(Component, Clone, Debug, PartialEq)]
pub struct ArmFaulted(pub ArmFault);

/// A link of an arm (a child entity of the arm): the model body it is.
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq)]
pub struct ArmLink {
    /// Index of the body in the arm's model (as [`crate::Frame::body`]).
    pub body: usize,
}

/// The link's world pose in f64, from the model's forward kinematics at the period's joint state
/// (its `Transform`, relative to the arm at its base, is the same in f32).
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct LinkPose(pub Isometry3<f64>);

/// Spawns an obstacle: shape, friction, and its pose at spawn (a script makes it kinematic).
#[derive(Component, Clone, Debug)]
pub struct ObstacleCollider(pub Obstacle);

/// A kinematic obstacle's pose set by the app: the obstacle moves there over the next period
/// (pushing what it meets), at most [`crate::limits::MAX_TARGET_SPEED`] m/s and rad/s away (a
/// farther pose is refused and reported). Without it, a scripted obstacle follows its script
/// and one without a script stays where it is. Given to a fixed obstacle, it makes it
/// kinematic.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct ObstaclePose(pub Isometry3<f64>);

/// The obstacle in the rapier world.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct ObstacleBody {
    /// The obstacle's collider and, for a kinematic obstacle, its rigid body.
    pub handle: ObstacleHandle,
    /// Its pose at the end of the last period.
    pub pose: Isometry3<f64>,
}
