//! Plants that the controller drives: the RK4 reference simulator on the model's own dynamics.

pub mod reference;

pub use reference::ReferenceSimulator;
