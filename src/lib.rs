#![doc = include_str!("../docs/crate.md")]
#![warn(missing_docs)]
// The numeric kernels index several arrays with one loop variable, as the equations do.
#![allow(clippy::needless_range_loop)]

// The layers are private; every public item has exactly one path: the crate root (types,
// errors, functions of the scene and campaign runners) or one of the function modules
// `dynamics` and `limits`. `prelude` gathers what an application needs.
mod control;
mod engine;
mod error;
pub mod limits;
mod model;
mod report;
mod rng;
mod scene;
#[cfg(feature = "sweep")]
mod sweep;
mod text;

#[cfg(feature = "bevy")]
mod bevy;

/// nalgebra, whose types the public signatures use (so an app needs no second copy).
pub use nalgebra;
/// rapier (f64), whose world the rapier engine and the plugin own.
#[cfg(feature = "rapier")]
pub use rapier3d_f64;

pub use error::FieldError;

// The robot model and its workspace.
pub use model::linalg::NotPositiveDefinite;
pub use model::{
    Data, Frame, Inertia, Joint, JointKind, JointLimits, ModelError, RobotModel, STANDARD_GRAVITY, StateError, pose_from_xyz_rpy,
};

// The controller.
pub use control::orientation::{error_quaternion, spring as orientation_spring};
pub use control::{
    BodyRegion, CollisionDetection, ControlError, Controller, ControllerParams, ControllerState, Coordinate, Diagnostics, EffortLimits,
    EmptyTank, EnergyTank, FaultReaction, FlowScales, Gain, Interpolation, JointTrajectory, JointValues, JointWaypoint, LevelRecord,
    NullSpaceTask, PersonRecord, PoseCommand, PrimaryTask, Profile, SafetyParams, ScheduledStiffness, SingularityParams, Stiffness,
    StiffnessCommand, TankLayout, TankParams, TaskFrame, TaskLevel, TorqueLimits, Trajectory, Waypoint,
};

// The engines: the record of a period, the reference engine, the scenery and the rapier plant.
pub use engine::ledger::{EnergyLedger, PeriodWork};
pub use engine::mjcf::{MjcfWorld, MujocoIntegrator, arm_mjcf};
#[cfg(feature = "mujoco")]
pub use engine::mujoco::{MujocoError, MujocoSim, MujocoSpec, mujoco_mass_matrix};
pub use engine::push::{HandForce, Push, PushProfile, PushTrain, ResolvedPush};
#[cfg(feature = "rapier")]
pub use engine::rapier::{
    ArmError, ArmFault, ArmSpec, ContactBooks, ContactSum, ExternalWrench, HumanRig, ObstacleHandle, RapierArm, RapierSim, SpawnError,
    Timing, new_world as new_rapier_world,
};
pub use engine::reference::{PASSIVITY_TOLERANCE, PASSIVITY_TOLERANCE_RELATIVE, ReferenceSimulator};
pub use engine::scenery::{ArmParams, Human, Obstacle, ObstacleShape, PoseWaypoint, Tether};
pub use engine::{LedgerEntry, PersonSample, Sample};
/// The mujoco-rs crate this build binds (MuJoCo 3.17.0).
#[cfg(feature = "mujoco")]
pub use mujoco_rs;

// Reports: columns, CSV, summaries, figures, outputs, the paper's claims.
pub use report::claims::{Claim, ENERGY_STEP_TOLERANCE, MissingVariant, PRIMARY_SAME_FRACTION, SAME_ERROR, max_difference, paper_claims};
pub use report::columns::{COLUMNS, Column, RunFeatures, Values, When, column, markdown_table as columns_markdown_table};
pub use report::csv::{CsvWriter, csv_row_values, write_f64};
#[cfg(feature = "plot")]
pub use report::figure::{FigureError, register_font};
pub use report::output::{CAMPAIGN_MARKER, MARKER, OutputError, Staging, remove_unfinished};
pub use report::summary::{HumanContact, HumanTotals, LevelSummary, MAX_CONTACT_RECORDS, MaxRise, Summary, SummaryBuilder, max_rise};
pub use report::{FigureKind, OutputWriter, Recorder, RunInfo, RunSink, SceneRun, VariantInfo, VariantLog};

// Scenes and their runner.
pub use scene::compare::{CompareError, Comparison, EngineRow, compare as compare_engines};
#[cfg(feature = "mujoco")]
pub use scene::run::mujoco_sim;
#[cfg(feature = "rapier")]
pub use scene::run::rapier_sim;
pub use scene::run::{
    RunError, run as run_scene, run_info, run_to_folder as run_scene_to_folder,
    run_to_folder_with_progress as run_scene_to_folder_with_progress, simulate,
};
pub use scene::{
    AngleUnit, Engine, EngineKind, InitialState, LimitsOverride, LoadedScene, MujocoParams, RapierParams, RobotSpec, Scene, SceneError,
    SceneErrorKind, StiffnessStep, TankOverride, Variant, VariantSpec,
};
pub use text::{Position, escape};

// Campaigns.
#[cfg(feature = "sweep")]
pub use sweep::run::cases_csv;
#[cfg(feature = "sweep")]
pub use sweep::{
    Campaign, Case, CaseResult, CaseRow, Param, Progress, Sweep, SweepError, SweepReport, Vary, merge as merge_sweeps, run as run_sweep,
    run_case_to_folder as run_sweep_case,
};

// The bevy plugin.
#[cfg(feature = "bevy")]
pub use bevy::{
    AcceptedInputs, AcceptedParams, Arm, ArmController, ArmControllerParams, ArmFaultReaction, ArmFaulted, ArmLedger, ArmLink, ArmLog,
    ArmParamsComponent, ArmSample, ArmSpawnFailed, ArmWrench, HandForces, InitialJointState, JointState, JointTorques, LinkPose,
    ObstacleBody, ObstacleCollider, ObstacleFailed, ObstaclePose, PassiveImpedanceError, PassiveImpedanceParams, PassiveImpedancePlugin,
    PassiveImpedanceSet, PluginError, Pushes, RapierMultibody, RapierWorld, SimClock, StiffnessCommands, StiffnessSchedule, TargetCommand,
};
#[cfg(feature = "bevy")]
pub use scene::ecs::scene_world;

/// Rigid-body kinematics and dynamics of a [`RobotModel`] in a [`Data`] workspace (the
/// algorithms of Featherstone and Pinocchio: forward kinematics, CRBA, RNEA, the
/// Christoffel-consistent Coriolis matrix). Each function checks that `q` (and `qd`, `qdd`)
/// have the model's length and that `data` was made for a model of this size, and returns a
/// [`StateError`] otherwise; none allocates.
pub mod dynamics {
    pub use crate::model::checked::*;
}

/// The types most programs need: the model, the controller and its parameters, the engines,
/// scenes, and (with `bevy`) the plugin's components; with the nalgebra types their signatures
/// use.
pub mod prelude {
    pub use crate::nalgebra::{DMatrix, DVector, Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
    #[cfg(feature = "bevy")]
    pub use crate::{
        Arm, ArmController, ArmControllerParams, ArmFaultReaction, ArmFaulted, ArmLedger, ArmLink, ArmLog, ArmParamsComponent, ArmSample,
        ArmSpawnFailed, ArmWrench, HandForces, InitialJointState, JointState, JointTorques, LinkPose, ObstacleBody, ObstacleCollider,
        ObstacleFailed, ObstaclePose, PassiveImpedanceError, PassiveImpedanceParams, PassiveImpedancePlugin, PassiveImpedanceSet,
        PluginError, Pushes, RapierMultibody, RapierWorld, SimClock, StiffnessCommands, StiffnessSchedule, TargetCommand, scene_world,
    };
    #[cfg(feature = "rapier")]
    pub use crate::{ArmError, ArmSpec, RapierSim, SpawnError, Timing};
    pub use crate::{
        ArmParams, CollisionDetection, ControlError, Controller, ControllerParams, ControllerState, Coordinate, Data, Diagnostics,
        EffortLimits, EmptyTank, FaultReaction, FieldError, FlowScales, Gain, HandForce, Interpolation, Joint, JointKind, JointLimits,
        JointTrajectory, JointValues, JointWaypoint, LoadedScene, ModelError, NullSpaceTask, Obstacle, ObstacleShape, PoseCommand,
        PoseWaypoint, PrimaryTask, Profile, Push, PushProfile, ReferenceSimulator, RobotModel, Sample, Scene, SceneError,
        ScheduledStiffness, SingularityParams, StateError, Stiffness, StiffnessCommand, TankLayout, TankParams, TaskFrame, TaskLevel,
        TorqueLimits, Trajectory, Waypoint, dynamics, max_rise, run_scene_to_folder, simulate,
    };
    pub use crate::{BodyRegion, Human, PersonRecord, PersonSample, SafetyParams, Tether};
    pub use crate::{Engine, EngineKind, MujocoIntegrator};
    #[cfg(feature = "mujoco")]
    pub use crate::{MujocoSim, MujocoSpec};
    pub use std::sync::Arc;
}

/// The README's examples, compiled and run as doctests (`cargo test --doc`).
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
