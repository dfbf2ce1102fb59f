//! # passive-impedance
//!
//! Hierarchical variable-impedance control for redundant manipulators, kept passive by an
//! energy tank (Michel, Ott, Lee: "Passivity-based variable impedance control for redundant
//! manipulators").
//!
//! Layers, with dependencies pointing one way: [`model`] (robot models and rigid-body dynamics,
//! checked against Pinocchio) ← control ← simulation, scenes and the rapier/ECS plant.

pub mod claims;
pub mod control;
pub mod ecs;
pub mod model;
pub mod plant;
pub mod plot;
pub mod push;
pub mod scene;
pub mod sim;

pub use model::{Data, RobotModel};
