//! # passive-impedance
//!
//! Hierarchical variable-impedance control for redundant manipulators, kept passive by an
//! energy tank (Michel, Ott, Lee: "Passivity-based variable impedance control for redundant
//! manipulators").
//!
//! Layers, with dependencies pointing one way (each uses only those to its left):
//!
//! ```text
//! model ← control ← engine::{reference, rapier*} ← report ← scene ← sweep* ← CLI*
//!                               ↖ bevy* (the plugin, on engine::rapier)
//! ```
//!
//! (* behind the features `rapier`, `bevy`, `sweep`, `cli`; `plot` draws the figures.)
//! [`model`] and [`control`] know nothing of rapier or bevy. `report` does not depend on
//! `scene`: the scene runner streams [`engine::Sample`]s into a [`report::RunSink`].

// The numeric kernels index several arrays with one loop variable, as the equations do.
#![allow(clippy::needless_range_loop)]

pub mod control;
pub mod engine;
pub mod error;
pub mod limits;
pub mod model;
pub mod report;
pub mod rng;
pub mod scene;
#[cfg(feature = "sweep")]
pub mod sweep;
pub mod text;

#[cfg(feature = "bevy")]
pub mod bevy;

pub use model::{Data, RobotModel};

/// The types most programs need.
pub mod prelude {
    #[cfg(feature = "bevy")]
    pub use crate::bevy::{Arm, ArmController, InitialJointState, PassiveImpedanceConfig, PassiveImpedancePlugin, PassiveImpedanceSet};
    pub use crate::control::{
        CollisionDetection, ControlError, Controller, ControllerParams, ControllerState, Coordinate, Diagnostics, EffortLimits, EmptyTank,
        FaultReaction, Gain, Interpolation, JointTrajectory, JointValues, JointWaypoint, NullSpaceTask, PoseCommand, PrimaryTask, Profile,
        Stiffness, TankLayout, TankParams, TaskFrame, TorqueLimits, Trajectory, Waypoint,
    };
    pub use crate::engine::Sample;
    #[cfg(feature = "rapier")]
    pub use crate::engine::rapier::{ArmOptions, Obstacle, ObstacleShape, Push, PushProfile, RapierSim};
    pub use crate::engine::reference::ReferenceSimulator;
    pub use crate::error::FieldError;
    pub use crate::model::{Data, ModelError, RobotModel};
    pub use crate::scene::{LoadedScene, Scene, SceneError};
}
