//! The controller layer: the paper's hierarchical variable-impedance law, the energy tank and
//! the stiffness profiles. It depends on [`crate::model`] only.
//!
//! - [`params`]: what a user sets ([`ControllerParams`]), validated.
//! - [`structure`](self) (private): the `(q, q̇)` part — J₁, Λ_x, Z, N, the velocities, τ_d.
//! - [`law`](self) (private): the state part — errors, valves, tank flows, forces, torque.
//! - [`sampling`](self) (private): the sampled controller's books of the previous period.
//! - [`actuation`]: torque and torque-rate limits, settled through the tank.
//! - [`observer`]: the momentum observer of the external joint torque.
//! - [`Diagnostics`]: the record of an evaluation.

pub(crate) mod actuation;
mod controller;
pub(crate) mod diagnostics;
mod hierarchy;
pub(crate) mod impedance;
mod law;
pub(crate) mod observer;
pub(crate) mod orientation;
pub(crate) mod params;
pub(crate) mod profile;
pub(crate) mod reaction;
pub(crate) mod safety;
mod sampling;
mod small;
mod state;
mod structure;
pub(crate) mod tank;
mod targets;
pub(crate) mod trajectory;

pub use actuation::{EffortLimits, JointValues, TorqueLimits};
pub(crate) use controller::{CANNOT_RUN, check_external_torque, check_state as check_measured_state};
pub use controller::{ControlError, Controller};
pub use diagnostics::{Diagnostics, LevelRecord};
pub use impedance::{ScheduledStiffness, StiffnessCommand};
pub use observer::CollisionDetection;
pub use params::{ControllerParams, Coordinate, Gain, NullSpaceTask, PrimaryTask, SingularityParams, Stiffness, TaskFrame, TaskLevel};
pub use profile::Profile;
pub use reaction::FaultReaction;
pub use safety::{BodyRegion, PersonRecord, SafetyParams};
pub use state::{ControllerState, FlowScales};
pub use tank::{EmptyTank, EnergyTank, TankLayout, TankParams};
pub(crate) use trajectory::check_unit_quaternion;
pub use trajectory::{Interpolation, JointTrajectory, JointWaypoint, PoseCommand, Trajectory, Waypoint};
