//! The bevy_ecs / bevy_app layer (feature `bevy`), in the style of bevy_rapier: a
//! builder-configured [`PassiveImpedancePlugin`] running in the fixed schedule, description
//! components that an init system builds into the rapier world ([`components`]), thin systems
//! in ordered sets ([`systems`]), and `Transform` writeback of every link.
//!
//! bevy_rapier3d itself needs a newer rustc than this crate's (and only exists for f32 rapier),
//! so the plugin owns its f64 rapier world as the [`RapierWorld`] resource.

pub(crate) mod components;
pub(crate) mod plugin;
pub(crate) mod systems;

pub use components::*;
pub use plugin::PassiveImpedancePlugin;
pub use systems::PassiveImpedanceSet;
