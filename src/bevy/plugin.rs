//! [`PassiveImpedancePlugin`]: installs the configuration, the rapier world and the systems, the
//! way bevy_rapier's `RapierPhysicsPlugin` does.
//!
//! By default the systems run in `FixedUpdate`, and `Time<Fixed>`'s timestep is set to the
//! control period, so that simulated time follows the app's clock: a frame of 1/60 s runs about
//! 17 control periods of 1 ms. `in_schedule(label)` runs one control period per run of another
//! schedule; `with_default_system_setup(false)` adds no systems, and
//! [`PassiveImpedancePlugin::get_systems`] gives the systems of each set to place by hand.

use super::components::*;
use super::systems::*;
use bevy_app::{App, FixedUpdate, Plugin};
use bevy_ecs::intern::Interned;
use bevy_ecs::prelude::*;
use bevy_ecs::schedule::{ScheduleConfigs, ScheduleLabel};
use bevy_ecs::system::ScheduleSystem;

/// The plugin. `PassiveImpedancePlugin::default()` runs in `FixedUpdate` at the control period.
pub struct PassiveImpedancePlugin {
    schedule: Interned<dyn ScheduleLabel>,
    fixed: bool,
    default_system_setup: bool,
}

impl Default for PassiveImpedancePlugin {
    fn default() -> Self {
        Self {
            schedule: FixedUpdate.intern(),
            fixed: true,
            default_system_setup: true,
        }
    }
}

impl PassiveImpedancePlugin {
    /// Runs in `FixedUpdate`, with `Time<Fixed>` at the control period (the default).
    pub fn in_fixed_schedule(mut self) -> Self {
        self.schedule = FixedUpdate.intern();
        self.fixed = true;
        self
    }

    /// Runs one control period per run of `schedule`.
    pub fn in_schedule(mut self, schedule: impl ScheduleLabel) -> Self {
        self.schedule = schedule.intern();
        self.fixed = false;
        self
    }

    /// With `false`, adds none of the period's systems (the sets are still configured): place
    /// the systems of [`Self::get_systems`] yourself. In the fixed schedule the plugin still adds
    /// its `follow_fixed_timestep` system to `First`.
    pub fn with_default_system_setup(mut self, enabled: bool) -> Self {
        self.default_system_setup = enabled;
        self
    }

    /// The systems of one set, in their order.
    pub fn get_systems(set: PassiveImpedanceSet) -> ScheduleConfigs<ScheduleSystem> {
        use PassiveImpedanceSet::*;
        match set {
            SyncBackend => (
                ensure_resources,
                check_params,
                init_world,
                (
                    remove_despawned,
                    restore_obstacles,
                    spawn_obstacles,
                    check_obstacle_poses,
                    spawn_arms,
                    restore_runtime,
                    check_inputs,
                )
                    .chain()
                    .run_if(resources_ready),
            )
                .chain()
                .in_set(SyncBackend),
            ExternalForces => push_forces.in_set(ExternalForces),
            ReadState => (check_runtime, read_state).chain().in_set(ReadState),
            Control => (stream_targets, command_stiffness, scheduled_stiffness, control)
                .chain()
                .in_set(Control),
            ApplyTorques => apply_torques.in_set(ApplyTorques),
            StepSimulation => physics_step.in_set(StepSimulation),
            Ledger => ledger.in_set(Ledger),
            Writeback => (write_link_poses, advance_clock).chain().in_set(Writeback),
        }
    }

    /// The sets of one period, chained in order.
    pub fn sets() -> ScheduleConfigs<bevy_ecs::schedule::InternedSystemSet> {
        // Nothing but the parameters' check runs before a world exists (no valid parameters yet).
        let gated = |set: PassiveImpedanceSet| match set {
            PassiveImpedanceSet::SyncBackend => set.into_configs(),
            _ => set.run_if(resources_ready),
        };
        ScheduleConfigs::Configs {
            configs: ALL_SETS.map(gated).into(),
            collective_conditions: Vec::new(),
            metadata: bevy_ecs::schedule::Chain::Unchained,
        }
        .chain()
    }

    /// Adds every system in its set to a bare `Schedule` (headless use without an `App`).
    pub fn add_to_schedule(schedule: &mut Schedule) {
        schedule.configure_sets(Self::sets());
        for set in ALL_SETS {
            schedule.add_systems(Self::get_systems(set));
        }
    }

    /// Inserts the resources a bare `World` needs (the configuration, if absent, with
    /// `config`).
    pub fn init_world(world: &mut World, config: PassiveImpedanceParams) {
        if !world.contains_resource::<PassiveImpedanceParams>() {
            world.insert_resource(config);
        }
        world.init_resource::<SimClock>();
        world.init_resource::<BackendRegistry>();
        world.init_resource::<AcceptedParams>();
        world.init_resource::<AcceptedRecord>();
        world.init_resource::<bevy_ecs::message::Messages<PassiveImpedanceError>>();
    }
}

/// The sets of one period in their order (the one list of them).
const ALL_SETS: [PassiveImpedanceSet; 8] = {
    use PassiveImpedanceSet::*;
    [
        SyncBackend,
        ExternalForces,
        ReadState,
        Control,
        ApplyTorques,
        StepSimulation,
        Ledger,
        Writeback,
    ]
};

impl Plugin for PassiveImpedancePlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<PassiveImpedanceParams>();
        app.init_resource::<SimClock>();
        app.init_resource::<BackendRegistry>();
        app.init_resource::<AcceptedParams>();
        app.init_resource::<AcceptedRecord>();
        app.add_message::<PassiveImpedanceError>();
        if self.fixed {
            set_fixed_timestep(app);
            app.add_systems(bevy_app::First, follow_fixed_timestep);
        }
        app.configure_sets(self.schedule, Self::sets());
        if self.default_system_setup {
            for set in ALL_SETS {
                app.add_systems(self.schedule, Self::get_systems(set));
            }
        }
    }

    fn finish(&self, app: &mut App) {
        // Again, for a configuration inserted after the plugin was added.
        if self.fixed {
            set_fixed_timestep(app);
        }
    }
}

/// `Time<Fixed>`'s timestep = the configured control period, if the parameters are valid (an
/// invalid period never reaches `Time<Fixed>`: `check_params` reports it and no world is built).
fn set_fixed_timestep(app: &mut App) {
    let params = app.world().resource::<PassiveImpedanceParams>();
    if params.validate().is_ok() {
        let dt = params.control_period;
        app.insert_resource(bevy_time::Time::<bevy_time::Fixed>::from_seconds(dt));
    }
}
