//! A bare bevy `World` and `Schedule` running a rapier scene, without an `App` (tests,
//! benchmarks, batch runs): one run of the schedule is one control period. The scene's
//! obstacles and arms are spawned as entities, exactly as an app would spawn them; the first run
//! builds them in the rapier world and runs the first period.

use super::{Engine, LoadedScene};
use crate::bevy::*;
use crate::control::ControllerParams;
use crate::engine::rapier::{ArmParams, SpawnError};
use crate::error::FieldError;
use bevy_ecs::prelude::*;

/// The world of a rapier scene with one arm of `params` at each of `bases` (the scene's own base
/// if empty), the schedule of every system, and the arm entities. With `log`, every arm keeps
/// every period's [`crate::engine::Sample`] in an [`ArmLog`].
pub fn scene_world(
    scene: &LoadedScene,
    params: &ControllerParams,
    bases: &[[f64; 3]],
    log: bool,
) -> Result<(World, Schedule, Vec<Entity>), SpawnError> {
    let Engine::Rapier(settings) = &scene.scene.engine else {
        return Err(SpawnError::Params(FieldError::new("engine", "not a rapier scene")));
    };
    if !settings.humans.is_empty() {
        return Err(SpawnError::Params(FieldError::new(
            "engine.humans",
            "the bevy plugin does not model people yet: run the scene with `run` or `RapierSim`",
        )));
    }
    let mut world = World::new();
    PassiveImpedancePlugin::init_world(
        &mut world,
        PassiveImpedanceParams {
            gravity: scene.model.gravity(),
            control_period: scene.scene.dt,
            substeps: settings.substeps,
            solver_iterations: settings.solver_iterations,
            fault_reaction: settings.fault_reaction,
        },
    );
    for o in &settings.obstacles {
        world.spawn(ObstacleCollider(o.clone()));
    }
    let own = [settings.arm.base];
    let mut arms = Vec::new();
    for base in if bases.is_empty() { &own[..] } else { bases } {
        let mut e = world.spawn((
            Arm::new(scene.model.clone()),
            ArmControllerParams(params.clone()),
            InitialJointState {
                q: scene.q0.clone(),
                qd: scene.qd0.clone(),
            },
            ArmParamsComponent(ArmParams {
                base: *base,
                ..settings.arm.clone()
            }),
            Pushes(scene.pushes.clone()),
            StiffnessSchedule {
                commands: scene.stiffness_commands.clone(),
                next: 0,
            },
        ));
        if log {
            e.insert(ArmLog::default());
        }
        arms.push(e.id());
    }
    // The systems of a period run one after another anyway; without an app, a single-threaded
    // executor spares the thread pool's hand-offs.
    let mut schedule = Schedule::default();
    schedule.set_executor(bevy_ecs::schedule::SingleThreadedExecutor::new());
    PassiveImpedancePlugin::add_to_schedule(&mut schedule);
    Ok((world, schedule, arms))
}
