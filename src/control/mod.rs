//! The controller layer: the paper's hierarchical variable-impedance law, the energy tank and
//! the stiffness profiles. It depends on [`crate::model`] only.

pub mod controller;
pub mod params;
pub mod profile;
pub mod tank;

pub use controller::{ControlError, Controller, ControllerState, Diagnostics, FlowScales};
pub use params::{ControllerParams, Coordinate, Gain, NullSpaceTask, ParamError, PrimaryTask, SingularityParams, Stiffness};
pub use profile::Profile;
pub use tank::{EnergyTank, TankLayout, TankParams};
