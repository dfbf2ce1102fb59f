//! The systems of one control period, each a thin loop over the rapier engine's phase functions
//! (`crate::engine::rapier`), in the ordered sets of [`PassiveImpedanceSet`].

use super::components::*;
use crate::control::{Controller, FaultReaction};
use crate::engine::Sample;
use crate::engine::ledger::EnergyLedger;
use crate::engine::push::{HandForce, ResolvedPush};
use crate::engine::rapier::{ControlPhase, ExternalWrench, RapierArm, SpawnError, book_period, check_gravity, substeps, world_unchecked};
use crate::engine::scenery::{check_isometry, check_obstacle_rate};
use crate::error::FieldError;
use crate::model::Data;
use bevy_ecs::prelude::*;
use bevy_ecs::query::Has;
use bevy_transform::components::Transform;
use nalgebra::{DVector, Isometry3, UnitQuaternion};
use std::sync::Arc;

/// The ordered system sets of one control period.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PassiveImpedanceSet {
    /// Builds new arms and obstacles in the rapier world, removes despawned ones.
    SyncBackend,
    /// The forces of pushes and hands at the period's time.
    ExternalForces,
    /// Reads each arm's joint state from the engine.
    ReadState,
    /// Each arm's controller (or its fault reaction).
    Control,
    /// Applies the joint torques and the point forces.
    ApplyTorques,
    /// The physics substeps, kinematic obstacles moved, contact torques and port work summed.
    StepSimulation,
    /// Books the period in each arm's ledger.
    Ledger,
    /// Writes the link poses into `LinkPose` and `Transform`, advances the clock.
    Writeback,
}

/// The components the init system adds to an arm (taken away again with it).
type ArmRuntime = (
    RapierMultibody,
    ArmController,
    JointState,
    JointTorques,
    ArmWrench,
    ArmLedger,
    ArmSample,
    ArmScratch,
    AcceptedInputs,
);

/// Sends one message to the app.
fn report(messages: &mut MessageWriter<PassiveImpedanceError>, entity: Option<Entity>, error: impl Into<PluginError>) {
    messages.write(PassiveImpedanceError {
        entity,
        error: error.into(),
    });
}

/// Puts back the plugin's resources an app removed (the clock, the registry of what was built,
/// the accepted parameters, the message queue), rebuilding the registry from the components,
/// and undoes an edit of the clock (the plugin's count of periods); reports each.
/// [`AcceptedParams`] removed or replaced is put back from the plugin's own record of what it
/// accepted.
#[allow(clippy::too_many_arguments)]
pub fn ensure_resources(
    mut commands: Commands,
    (clock, clock_record): (Option<Res<SimClock>>, Option<Res<ClockRecord>>),
    registry: Option<Res<BackendRegistry>>,
    accepted: Option<Res<AcceptedParams>>,
    record: Option<Res<AcceptedRecord>>,
    params: Option<Res<PassiveImpedanceParams>>,
    messages: Option<Res<bevy_ecs::message::Messages<PassiveImpedanceError>>>,
    arms: Query<(Entity, &RapierMultibody)>,
    obstacles: Query<(Entity, &ObstacleBody)>,
) {
    let mut missing = Vec::new();
    if messages.is_none() {
        commands.init_resource::<bevy_ecs::message::Messages<PassiveImpedanceError>>();
    }
    // The plugin's count of periods (a bare world set up before it existed takes the clock's).
    let count = match (&clock_record, &clock) {
        (Some(r), _) => r.0,
        (None, c) => {
            let c = c.as_deref().copied().unwrap_or_default();
            commands.insert_resource(ClockRecord(c));
            c
        }
    };
    match &clock {
        None => {
            commands.insert_resource(count);
            missing.push(("SimClock", "was removed; the plugin put it back at its own count of periods"));
        }
        Some(c) if **c != count => {
            commands.insert_resource(count);
            missing.push(("SimClock", "was changed; it is the plugin's count of periods: put back"));
        }
        Some(_) => {}
    }
    if registry.is_none() {
        let mut r = BackendRegistry::default();
        r.arms.extend(arms.iter().map(|(e, a)| (e, a.0.clone())));
        r.obstacles.extend(obstacles.iter().map(|(e, o)| (e, *o)));
        commands.insert_resource(r);
        missing.push((
            "BackendRegistry",
            "was removed; the plugin put it back (rebuilt from the components)",
        ));
    }
    // The plugin's record (an app cannot name it; a bare world set up before it existed gets
    // one from what AcceptedParams shows).
    let truth = match &record {
        Some(r) => r.0.clone(),
        None => {
            let shown = accepted.as_ref().and_then(|a| a.0.clone());
            commands.insert_resource(AcceptedRecord(shown.clone()));
            shown
        }
    };
    match &accepted {
        None => {
            commands.insert_resource(AcceptedParams(truth.clone()));
            missing.push(("AcceptedParams", "was removed; the plugin put back the parameters it accepted"));
        }
        Some(a) if a.0 != truth => {
            commands.insert_resource(AcceptedParams(truth.clone()));
            missing.push((
                "AcceptedParams",
                "was replaced; it is the plugin's record: the parameters it accepted are put back",
            ));
        }
        Some(_) => {}
    }
    if params.is_none() {
        commands.insert_resource(truth.unwrap_or_default());
        missing.push(("PassiveImpedanceParams", "was removed; the plugin put back the accepted ones"));
    }
    if !missing.is_empty() {
        commands.queue(move |world: &mut World| {
            world.init_resource::<bevy_ecs::message::Messages<PassiveImpedanceError>>();
            let mut m = world.resource_mut::<bevy_ecs::message::Messages<PassiveImpedanceError>>();
            for (what, why) in missing {
                m.write(PassiveImpedanceError {
                    entity: None,
                    error: FieldError::new(what, why).into(),
                });
            }
        });
    }
}

/// True once every resource the period's systems read exists.
pub fn resources_ready(
    world: Option<Res<RapierWorld>>,
    clock: Option<Res<SimClock>>,
    (registry, clock_record): (Option<Res<BackendRegistry>>, Option<Res<ClockRecord>>),
    accepted: Option<Res<AcceptedParams>>,
) -> bool {
    world.is_some() && clock.is_some() && clock_record.is_some() && registry.is_some() && accepted.is_some()
}

/// Accepts a changed [`PassiveImpedanceParams`] if it is valid and, once the world exists,
/// changes only what may change while it runs (the fault reaction); otherwise reports it and
/// keeps the accepted one.
pub fn check_params(
    params: Res<PassiveImpedanceParams>,
    mut accepted: ResMut<AcceptedParams>,
    mut record: ResMut<AcceptedRecord>,
    world: Option<Res<RapierWorld>>,
    mut messages: MessageWriter<PassiveImpedanceError>,
) {
    // Checked once per change (an invalid value is reported once, not every period).
    if !params.is_changed() || accepted.0.as_ref() == Some(&*params) {
        return;
    }
    let verdict = params
        .validate()
        .map_err(|e| e.within("PassiveImpedanceParams"))
        .and_then(|()| match &accepted.0 {
            Some(old) if world.is_some() && !old.same_world(&params) => Err(FieldError::new(
                "PassiveImpedanceParams",
                "gravity, control_period, substeps and solver_iterations cannot change once the world runs",
            )),
            _ => Ok(()),
        });
    match verdict {
        Ok(()) => {
            accepted.0 = Some(params.clone());
            record.0 = Some(params.clone());
        }
        Err(e) => report(&mut messages, None, e),
    }
}

/// In the fixed schedule, `Time<Fixed>`'s timestep follows a valid control period until the
/// world exists, and is then held to the accepted period (which cannot change): an app's other
/// timestep is reported and set back, so that simulated time follows the app's clock. Run in
/// `First`, so that parameters edited in `Startup` or mended after an invalid value set the
/// clock before the next fixed steps are counted.
pub fn follow_fixed_timestep(
    params: Option<Res<PassiveImpedanceParams>>,
    (world, accepted): (Option<Res<RapierWorld>>, Option<Res<AcceptedParams>>),
    time: Option<ResMut<bevy_time::Time<bevy_time::Fixed>>>,
    messages: Option<ResMut<bevy_ecs::message::Messages<PassiveImpedanceError>>>,
) {
    let Some(mut time) = time else { return };
    let running = world.is_some().then(|| accepted.as_ref().and_then(|a| a.0.as_ref())).flatten();
    let period = match (running, params) {
        (Some(accepted), _) => accepted.control_period,
        // Removed by the app: `ensure_resources` puts it back in the period's first set.
        (None, Some(p)) if p.is_changed() && p.validate().is_ok() => p.control_period,
        _ => return,
    };
    let period = std::time::Duration::from_secs_f64(period);
    if time.timestep() == period {
        return;
    }
    if let (Some(_), Some(mut m)) = (running, messages) {
        let why = format!(
            "Time<Fixed>'s timestep was {} s; set back to the control period {} s",
            time.timestep().as_secs_f64(),
            period.as_secs_f64()
        );
        m.write(PassiveImpedanceError {
            entity: None,
            error: FieldError::new("Time<Fixed>", why).into(),
        });
    }
    time.set_timestep(period);
}

/// Creates the rapier world from the accepted parameters if there is none (and none while no
/// valid parameters were given). The world is held to the configuration, one the app inserted
/// or edited too: other gravity or solver iterations are reported and set to the
/// configuration's (the physics steps set its step length).
pub fn init_world(
    mut commands: Commands,
    world: Option<ResMut<RapierWorld>>,
    accepted: Res<AcceptedParams>,
    mut messages: MessageWriter<PassiveImpedanceError>,
) {
    let Some(config) = accepted.0.as_ref() else { return };
    let Some(mut world) = world else {
        let h = config.control_period / config.substeps.max(1) as f64;
        commands.insert_resource(RapierWorld(world_unchecked(config.gravity, h, config.solver_iterations)));
        return;
    };
    // Every period (an edit after it was inserted is held to the configuration too): four
    // numbers compared.
    let (gravity, iterations) = (crate::engine::rapier::to_glam(&config.gravity), config.solver_iterations);
    let w = &world.0;
    if w.gravity != gravity || w.integration_parameters.num_solver_iterations != iterations {
        let (g, c) = (w.gravity, config.gravity);
        let e = FieldError::new(
            "RapierWorld",
            format!(
                "has gravity [{}, {}, {}] m/s² and {} solver iterations; set to the configuration's ([{}, {}, {}] m/s², {iterations})",
                g.x, g.y, g.z, w.integration_parameters.num_solver_iterations, c.x, c.y, c.z
            ),
        );
        report(&mut messages, None, e);
        let w = &mut world.0;
        w.gravity = gravity;
        w.integration_parameters.num_solver_iterations = iterations;
    }
}

/// The inputs of a new arm `owner` of `n` links sampled every `dt`, checked: its fault
/// reaction, pushes and hand forces.
fn check_arm_inputs(
    (owner, n, dt): (Entity, usize, f64),
    (reaction, own_reaction): (FaultReaction, bool),
    pushes: &[ResolvedPush],
    hands: &[HandForce],
) -> Result<AcceptedInputs, FieldError> {
    reaction.validate().map_err(|e| e.within("ArmFaultReaction"))?;
    check_forces(n, dt, pushes, hands)?;
    Ok(AcceptedInputs {
        owner,
        refused: None,
        reaction,
        own_reaction,
        pushes: pushes.to_vec(),
        hands: hands.to_vec(),
    })
}

/// Pushes and hand forces for an arm of `n` links, sampled every control period `dt`.
fn check_forces(n: usize, dt: f64, pushes: &[ResolvedPush], hands: &[HandForce]) -> Result<(), FieldError> {
    crate::engine::push::check_pushes("Pushes", pushes, n, dt)?;
    HandForce::validate_all(hands, n, "HandForces")
}

/// The initial joint velocities an arm may start with (finite, within the controller's bound).
fn check_initial(n: usize, initial: &InitialJointState) -> Result<(), FieldError> {
    if initial.qd.len() != n {
        return Err(FieldError::new(
            "InitialJointState.qd",
            format!("has {} entries, the model has {n}", initial.qd.len()),
        ));
    }
    for &v in &initial.qd {
        crate::error::check_range(
            "InitialJointState.qd",
            v,
            -crate::limits::MAX_JOINT_SPEED,
            crate::limits::MAX_JOINT_SPEED,
            "",
        )?;
    }
    Ok(())
}

/// Applies edits of a built arm's inputs that pass their checks; reports and ignores the rest
/// (the arm keeps the last valid ones). A changed [`ArmControllerParams`] (or one removed and
/// added again) goes to [`crate::Controller::set_params`]. An arm without its own
/// [`ArmFaultReaction`] follows the configuration's `fault_reaction` when it changes.
#[allow(clippy::type_complexity)]
pub fn check_inputs(
    registry: Res<BackendRegistry>,
    config: Res<AcceptedParams>,
    mut messages: MessageWriter<PassiveImpedanceError>,
    mut arms: Query<(
        Entity,
        Ref<Arm>,
        &mut AcceptedInputs,
        &mut ArmController,
        Option<Ref<ArmControllerParams>>,
        Option<Mut<ArmFaultReaction>>,
        Option<Ref<Pushes>>,
        Option<Ref<HandForces>>,
        Ref<RapierMultibody>,
        Option<Ref<ArmParamsComponent>>,
        Option<Ref<InitialJointState>>,
    )>,
) {
    let (no_pushes, no_hands) = (Pushes::default(), HandForces::default());
    for (entity, arm, mut accepted, mut controller, params, reaction, pushes, hands, plant, options, initial) in &mut arms {
        // A controller built this period (a build, or one put back): the descriptions and the
        // parameters were read just now.
        let new = controller.is_added();
        // Read once, when the arm is built: a later change is reported, not applied.
        let spawn_only = [
            ("Arm", arm.is_changed()),
            ("ArmParamsComponent", options.is_some_and(|o| o.is_changed())),
            ("InitialJointState", initial.is_some_and(|i| i.is_changed())),
        ];
        for (what, _) in spawn_only.iter().filter(|(_, changed)| *changed && !new) {
            let e = FieldError::new(
                *what,
                "is read when the arm is built; this change is not applied (despawn the arm and spawn it again to use it)",
            );
            report(&mut messages, Some(entity), e);
        }
        // Checked against the arm that was built (an `Arm` replaced later does not change it;
        // a plant swapped in is put back in ReadState, so the registry's is the one).
        let n = registry.arms.get(&entity).map_or(plant.0.model.nq(), |a| a.model().nq());
        // A removed input is no input: no pushes, no hand forces.
        let pushes_changed = pushes.as_ref().is_none_or(|r| r.is_changed());
        let hands_changed = hands.as_ref().is_none_or(|r| r.is_changed());
        let pushes = pushes.as_deref().unwrap_or(&no_pushes);
        let hands = hands.as_deref().unwrap_or(&no_hands);
        follow_reaction(entity, &mut accepted, reaction, &config, &mut messages);
        let edited = (pushes_changed || hands_changed) && (pushes.0 != accepted.pushes || hands.0 != accepted.hands);
        // Inputs refused before and still there (a removed one counts as changed every period)
        // were reported once.
        let refused_before = accepted.refused.as_ref().is_some_and(|(p, h)| *p == pushes.0 && *h == hands.0);
        if !edited && (pushes_changed || hands_changed) && accepted.refused.is_some() {
            // Back to the accepted inputs: a refused value given again is reported again.
            accepted.refused = None;
        }
        if edited && !refused_before {
            match check_forces(n, config.get().control_period, &pushes.0, &hands.0) {
                Ok(()) => {
                    accepted.pushes.clone_from(&pushes.0);
                    accepted.hands.clone_from(&hands.0);
                    accepted.refused = None;
                }
                Err(e) => {
                    report(&mut messages, Some(entity), e);
                    accepted.refused = Some((pushes.0.clone(), hands.0.clone()));
                }
            }
        }
        // The parameters the arm was built with are applied already; a later change (or new
        // parameters added after they were removed) goes to the running controller.
        if let Some(params) = params
            && params.is_changed()
            && !new
            && &params.0 != controller.0.params()
            && let Err(e) = controller.0.set_params(params.0.clone())
        {
            report(&mut messages, Some(entity), e);
        }
    }
}

/// The arm's fault reaction: an edited [`ArmFaultReaction`] that passes becomes the arm's own;
/// an arm without one of its own (or whose component was removed) takes the configuration's,
/// also when it changes (shown in its component, which is then no edit of the app's).
fn follow_reaction(
    entity: Entity,
    accepted: &mut AcceptedInputs,
    reaction: Option<Mut<ArmFaultReaction>>,
    config: &Res<AcceptedParams>,
    messages: &mut MessageWriter<PassiveImpedanceError>,
) {
    let Some(mut reaction) = reaction else {
        // None of its own (or taken away): the configuration's.
        if config.is_changed() || accepted.own_reaction {
            accepted.reaction = config.get().fault_reaction;
            accepted.own_reaction = false;
        }
        return;
    };
    if reaction.is_changed() && reaction.0 != accepted.reaction {
        match reaction.0.validate() {
            Ok(()) => {
                accepted.reaction = reaction.0;
                accepted.own_reaction = true;
            }
            Err(e) => report(messages, Some(entity), e.within("ArmFaultReaction")),
        }
    } else if config.is_changed() && !accepted.own_reaction {
        accepted.reaction = config.get().fault_reaction;
        reaction.bypass_change_detection().0 = accepted.reaction;
    }
}

/// The commands an app holds on an arm, handed to its controller again when the arm is built
/// again (a replaced world): the held target and stiffness commands, and the schedule from its
/// first command.
type HeldCommands<'a> = (
    Option<Mut<'a, TargetCommand>>,
    Option<Mut<'a, StiffnessCommands>>,
    Option<Mut<'a, StiffnessSchedule>>,
);

/// Builds every newly spawned arm: its multibody, controller and runtime components, and one
/// child entity per link. An arm without [`ArmControllerParams`] is reported when it is
/// spawned (it is built when they are added).
#[allow(clippy::type_complexity, clippy::too_many_arguments)]
pub fn spawn_arms(
    mut commands: Commands,
    mut rw: ResMut<RapierWorld>,
    config: Res<AcceptedParams>,
    mut registry: ResMut<BackendRegistry>,
    mut arms: Query<
        (
            Entity,
            Ref<Arm>,
            &ArmControllerParams,
            Option<&InitialJointState>,
            Option<&ArmParamsComponent>,
            Option<&Pushes>,
            Option<&HandForces>,
            Option<&ArmFaultReaction>,
            HeldCommands,
            Has<WasBuilt>,
        ),
        (Without<RapierMultibody>, Without<ArmSpawnFailed>),
    >,
    orphans: Query<Entity, (Added<Arm>, Without<ArmControllerParams>)>,
    children: Query<&Children>,
    old_links: Query<(), With<ArmLink>>,
    mut messages: MessageWriter<PassiveImpedanceError>,
) {
    for entity in &orphans {
        let e = FieldError::new("ArmControllerParams", "the arm has none; it is built when they are added");
        report(&mut messages, Some(entity), e);
    }
    for (entity, arm, params, initial, options, pushes, hands, reaction, held, built_before) in &mut arms {
        let n = arm.model.nq();
        let initial = initial.cloned().unwrap_or_else(|| InitialJointState::at_rest(vec![0.0; n]));
        let options = options.map(|o| o.0.clone()).unwrap_or_default();
        // Without an `ArmFaultReaction` of its own, the arm follows the configuration's.
        let reaction = (reaction.map_or(config.get().fault_reaction, |r| r.0), reaction.is_some());
        let no_pushes: &[ResolvedPush] = &[];
        let no_hands: &[HandForce] = &[];
        // A contact that would start in penetration (the scene loader's check): refused for a
        // new arm, before it is built; one built again in a replaced world is kept.
        let first = !built_before;
        // Only this world's (a stale handle of a replaced world may name an app's collider).
        let obstacles: Vec<_> = registry
            .obstacles
            .values()
            .filter(|o| o.handle.is_in(&rw.0))
            .map(|o| o.handle.collider)
            .collect();
        let built = check_gravity(&rw.0, &arm.model).and_then(|_| {
            let arm_of = (entity, n, config.get().control_period);
            let inputs = check_arm_inputs(
                arm_of,
                reaction,
                pushes.map_or(no_pushes, |p| &p.0),
                hands.map_or(no_hands, |h| &h.0),
            )?;
            check_initial(n, &initial)?;
            let controller = Controller::new(arm.model.clone(), params.0.clone(), &initial.q)?;
            if first
                && let Some((_, body)) = RapierArm::would_touch(
                    &rw.0,
                    obstacles.iter().copied(),
                    arm.model.clone(),
                    &options,
                    &initial.q,
                    &initial.qd,
                )?
            {
                return Err(SpawnError::Params(FieldError::new(
                    "InitialJointState",
                    format!("body {body} of the arm intersects an obstacle where the arm starts"),
                )));
            }
            let plant = RapierArm::spawn(&mut rw.0, arm.model.clone(), &options, &initial.q, &initial.qd)?;
            Ok((controller, plant, inputs))
        });
        let (controller, plant, inputs) = match built {
            Ok(b) => b,
            Err(e) => {
                report(&mut messages, Some(entity), e.clone());
                commands.entity(entity).insert(ArmSpawnFailed(e));
                continue;
            }
        };
        registry.arms.insert(entity, plant.clone());
        // A new controller: the commands the app holds are handed to it (again).
        hand_over_again(held);
        let pushes = pushes.map_or(0, |p| p.0.len());
        let mut e = commands.entity(entity);
        e.insert((
            ArmController(controller),
            JointState {
                q: DVector::from_column_slice(&initial.q),
                qd: DVector::from_column_slice(&initial.qd),
            },
            JointTorques(DVector::zeros(n)),
            ArmWrench(ExternalWrench::new(&arm.model, pushes)),
            ArmLedger(EnergyLedger::new(n)),
            ArmSample(Sample::zeros(n)),
            ArmScratch(Data::new(&arm.model), false),
            inputs,
            Transform::from_xyz(options.base[0] as f32, options.base[1] as f32, options.base[2] as f32),
        ));
        e.insert_if_new((Pushes::default(), HandForces::default()));
        if first {
            e.insert(WasBuilt);
        }
        // An arm built again (a replaced world, a take-down mended) replaces its old links.
        for link in children
            .get(entity)
            .into_iter()
            .flat_map(|c| c.iter())
            .filter(|c| old_links.contains(*c))
        {
            commands.entity(link).despawn();
        }
        for body in 0..n {
            commands.spawn((
                ArmLink { body },
                LinkPose(Isometry3::identity()),
                Transform::IDENTITY,
                ChildOf(entity),
            ));
        }
        commands.entity(entity).insert(RapierMultibody(plant));
    }
}

/// Marks an arm's held commands changed, so that the control systems hand them to the arm's new
/// controller; a schedule that passed its check starts again from its first command.
fn hand_over_again((target, stiffness, schedule): HeldCommands) {
    if let Some(mut t) = target {
        t.set_changed();
    }
    if let Some(mut k) = stiffness {
        k.set_changed();
    }
    if let Some(mut s) = schedule
        && s.next != REFUSED_SCHEDULE
    {
        s.bypass_change_detection().next = 0;
    }
}

/// Builds every newly spawned obstacle in the rapier world: kinematic when it has an
/// [`ObstaclePose`] (moved by the app) or a script, fixed otherwise.
#[allow(clippy::type_complexity)]
pub fn spawn_obstacles(
    mut commands: Commands,
    clock: Res<SimClock>,
    mut rw: ResMut<RapierWorld>,
    mut registry: ResMut<BackendRegistry>,
    obstacles: Query<(Entity, Ref<ObstacleCollider>, Option<&ObstaclePose>), (Without<ObstacleBody>, Without<ObstacleFailed>)>,
    mut messages: MessageWriter<PassiveImpedanceError>,
) {
    for (entity, o, user_pose) in &obstacles {
        let checked =
            o.0.validate()
                .map_err(|e| e.within("ObstacleCollider"))
                .and_then(|()| match user_pose {
                    Some(p) => check_isometry("ObstaclePose", &p.0),
                    None => Ok(()),
                });
        if let Err(e) = checked {
            report(&mut messages, Some(entity), e.clone());
            commands.entity(entity).insert(ObstacleFailed(e));
            continue;
        }
        // A contact that would start in penetration (the scene loader's check, for arms built):
        // refused for a new obstacle; one built again (edited, or in a replaced world) is kept.
        // Where its script has it now (one built again mid-run does not start over).
        let pose = user_pose.map_or_else(|| o.0.pose_at(clock.t), |p| p.0);
        if o.is_added() {
            let (at, shape) = (crate::engine::rapier::pose_of(&pose), o.0.shape.shape());
            let mut arms = registry.arms.iter();
            if let Some((arm, body)) = arms.find_map(|(e, a)| a.touching(&rw.0, &at, shape.as_ref()).map(|b| (*e, b))) {
                let e = FieldError::new(
                    "ObstacleCollider",
                    format!("intersects body {body} of the arm {arm} where it is (a contact that starts in penetration)"),
                );
                report(&mut messages, Some(entity), e.clone());
                commands.entity(entity).insert(ObstacleFailed(e));
                continue;
            }
        }
        let handle = match user_pose {
            Some(p) => o.0.insert_kinematic(&mut rw.0, &p.0),
            None => o.0.insert(&mut rw.0),
        };
        registry.obstacles.insert(entity, ObstacleBody { handle, pose });
        commands.entity(entity).insert((ObstacleBody { handle, pose }, transform_of(&pose)));
    }
}

/// Refuses an [`ObstaclePose`] that is not a finite pose within the limits, or farther from
/// where the obstacle is than a target may move in one period (the obstacle stays at its last
/// pose), and reports it; a later valid pose clears the refusal (not a refused
/// collider's). A fixed obstacle given a pose is built again, kinematic, at the pose.
#[allow(clippy::type_complexity)]
pub fn check_obstacle_poses(
    mut commands: Commands,
    config: Res<AcceptedParams>,
    mut messages: MessageWriter<PassiveImpedanceError>,
    mut registry: ResMut<BackendRegistry>,
    mut rw_mut: ResMut<RapierWorld>,
    built: Query<(Entity, &ObstacleBody, Ref<ObstacleCollider>)>,
    obstacles: Query<(
        Entity,
        Ref<ObstaclePose>,
        Option<&ObstacleFailed>,
        &ObstacleBody,
        Ref<ObstacleCollider>,
    )>,
) {
    for (entity, body, collider) in &built {
        if collider.is_changed() && !collider.is_added() {
            // An edited collider is built again if it is valid; else it is refused and the
            // obstacle stays as it was.
            match collider.0.validate() {
                Ok(()) => {
                    body.handle.remove(&mut rw_mut.0);
                    registry.obstacles.remove(&entity);
                    commands.entity(entity).remove::<(ObstacleBody, ObstacleFailed)>();
                }
                Err(e) => {
                    let e = e.within("ObstacleCollider");
                    report(&mut messages, Some(entity), e.clone());
                    commands.entity(entity).insert(ObstacleFailed(e));
                }
            }
            continue;
        }
        if !body.handle.is_in(&rw_mut.0) {
            // The rapier world was replaced: the obstacle is built again in this one.
            report(
                &mut messages,
                Some(entity),
                FieldError::new("RapierWorld", "the obstacle is not in the world; it is built again"),
            );
            registry.obstacles.remove(&entity);
            commands.entity(entity).remove::<ObstacleBody>();
        }
    }
    for (entity, pose, failed, body, collider) in &obstacles {
        if !pose.is_changed() || (collider.is_changed() && !collider.is_added()) {
            continue;
        }
        // A refused collider stays refused until the collider is mended: a pose does not
        // clear it (the refused collider's script would drive the obstacle).
        let collider_refused = failed.is_some_and(|f| f.0.field.starts_with("ObstacleCollider"));
        // Reached over one period from where the obstacle is, at a target's speed at most.
        let period = config.get().control_period;
        // It turns along the shortest way (slerp).
        let (from, to) = (&body.pose, &pose.0);
        let step = (
            (to.translation.vector - from.translation.vector).norm(),
            from.rotation.angle_to(&to.rotation),
        );
        let checked = check_isometry("ObstaclePose", &pose.0).and_then(|()| check_obstacle_rate("ObstaclePose", step, period));
        match checked {
            Ok(()) if body.handle.body.is_none() && !collider_refused => {
                // A fixed obstacle given a pose: built again as a kinematic one where it is,
                // which then moves to the pose over the period (as any kinematic obstacle). One
                // of a replaced world is built again by the loop above.
                if !body.handle.is_in(&rw_mut.0) {
                    continue;
                }
                body.handle.remove(&mut rw_mut.0);
                let handle = collider.0.insert_kinematic(&mut rw_mut.0, &body.pose);
                let rebuilt = ObstacleBody { handle, pose: body.pose };
                registry.obstacles.insert(entity, rebuilt);
                let mut e = commands.entity(entity);
                e.insert(rebuilt);
                if failed.is_some() {
                    e.remove::<ObstacleFailed>();
                }
            }
            Ok(()) if failed.is_some() && !collider_refused => {
                commands.entity(entity).remove::<ObstacleFailed>();
            }
            Ok(()) => {}
            Err(e) => {
                report(&mut messages, Some(entity), e.clone());
                if !collider_refused {
                    commands.entity(entity).insert(ObstacleFailed(e));
                }
            }
        }
    }
}

/// Removes the bodies, joints and colliders of despawned arms and obstacles, and of entities
/// whose description ([`Arm`], [`ObstacleCollider`]) was removed: their runtime components go
/// too (an arm's link entities are despawned), so nothing is left behind in the rapier world. A
/// built arm whose [`RapierMultibody`] the app took off gets the plugin's own back. The registry
/// is compared with the entities every period rather than read from removal events, which bevy
/// drops after two app updates (a fixed schedule whose period spans more frames misses them).
#[allow(clippy::too_many_arguments)]
pub fn remove_despawned(
    mut commands: Commands,
    mut rw: ResMut<RapierWorld>,
    mut registry: ResMut<BackendRegistry>,
    arms: Query<(Has<Arm>, Has<RapierMultibody>)>,
    obstacles: Query<(Has<ObstacleCollider>, Has<ObstacleBody>)>,
    links: Query<(Entity, &ChildOf), With<ArmLink>>,
    unbuilt: Query<Entity, (With<WasBuilt>, Without<Arm>)>,
    mut built: Local<Vec<Entity>>,
    mut messages: MessageWriter<PassiveImpedanceError>,
) {
    built.clear();
    built.extend(registry.arms.keys().copied());
    for &e in built.iter() {
        let state = arms.get(e);
        if let Ok((true, has_plant)) = state {
            if !has_plant {
                // Taken off by the app (the plugin takes a plant out of the registry first).
                commands.entity(e).insert(RapierMultibody(registry.arms[&e].clone()));
                let error = FieldError::new("RapierMultibody", "was removed; it is the plugin's: put back").into();
                messages.write(PassiveImpedanceError { entity: Some(e), error });
            }
            continue;
        }
        if let Some(arm) = registry.arms.remove(&e) {
            // An arm whose bodies are not in this world (it was replaced) has nothing here.
            let _not_in_this_world = arm.remove(&mut rw.0);
        }
        if state.is_ok() {
            // Its `Arm` removed: the runtime goes (and the mark of a build: an `Arm` added later
            // is a new arm).
            commands.entity(e).remove::<(ArmRuntime, WasBuilt)>();
        }
    }
    // The links of an entity that is no longer an arm (despawned, its `Arm` removed, also after
    // a take-down) go, and so does its mark of a build; the app's own children stay.
    for (link, parent) in &links {
        if !arms.get(parent.parent()).is_ok_and(|(arm, _)| arm) {
            commands.entity(link).despawn();
        }
    }
    for e in &unbuilt {
        commands.entity(e).remove::<WasBuilt>();
    }
    built.clear();
    built.extend(registry.obstacles.keys().copied());
    for &e in built.iter() {
        let state = obstacles.get(e);
        if let Ok((true, _)) = state {
            // Still an obstacle (a removed `ObstacleBody` is put back by `restore_obstacles`).
            continue;
        }
        if let Some(o) = registry.obstacles.remove(&e) {
            o.handle.remove(&mut rw.0);
        }
        if let Ok((false, true)) = state {
            commands.entity(e).remove::<ObstacleBody>();
        }
    }
}

/// An entity that is, or claims to be, an obstacle: its description, or a body.
type ObstacleLike = Or<(With<ObstacleCollider>, With<ObstacleBody>)>;

/// Puts back the plugin's [`ObstacleBody`] of every built obstacle where the app removed it,
/// replaced it with another obstacle's or edited its pose (it is the plugin's record of the
/// obstacle in the world, which moves from that pose), and takes one away from an entity the
/// plugin built no obstacle for (a copy, whose handle would move another's body); each is
/// reported.
pub fn restore_obstacles(
    mut commands: Commands,
    registry: Res<BackendRegistry>,
    mut messages: MessageWriter<PassiveImpedanceError>,
    mut obstacles: Query<(Entity, Option<&mut ObstacleBody>), ObstacleLike>,
) {
    for (entity, body) in &mut obstacles {
        let why = match (registry.obstacles.get(&entity), body) {
            (Some(own), None) => {
                commands.entity(entity).insert(*own);
                "was removed; it is the plugin's: put back"
            }
            (Some(own), Some(mut body)) if *body != *own => {
                *body.bypass_change_detection() = *own;
                "was changed; it is the plugin's record of the obstacle in the world: put back"
            }
            (None, Some(_)) => {
                commands.entity(entity).remove::<ObstacleBody>();
                "is another obstacle's (the plugin built none here): removed"
            }
            _ => continue,
        };
        report(&mut messages, Some(entity), FieldError::new("ObstacleBody", why));
    }
}

/// Which of an arm's runtime components the app removed.
type Present = (
    Has<ArmController>,
    Has<JointState>,
    Has<JointTorques>,
    Has<ArmWrench>,
    Has<ArmLedger>,
    Has<ArmSample>,
    Has<ArmScratch>,
    Has<AcceptedInputs>,
);

/// Puts back the runtime components an app removed from a built arm (they are the plugin's:
/// without them the arm would leave control silently), each rebuilt for the arm and reported:
/// the joint state read from the plant, zero torques, fresh books (the ledger and sample
/// restart), the inputs from the arm's input components, and the controller from its
/// parameters at the present state (without parameters, the arm is taken down).
#[allow(clippy::type_complexity)]
pub fn restore_runtime(
    mut commands: Commands,
    mut rw: ResMut<RapierWorld>,
    config: Res<AcceptedParams>,
    mut registry: ResMut<BackendRegistry>,
    mut messages: MessageWriter<PassiveImpedanceError>,
    mut arms: Query<
        (
            Entity,
            &mut RapierMultibody,
            Present,
            Option<&ArmControllerParams>,
            Option<&Pushes>,
            Option<&HandForces>,
            Option<&ArmFaultReaction>,
            HeldCommands,
            Option<&AcceptedInputs>,
            Has<ArmFaulted>,
        ),
        With<Arm>,
    >,
) {
    for (entity, mut arm, present, params, pushes, hands, reaction, held, accepted, faulted) in &mut arms {
        // The plugin's own plant, in this world, before anything is rebuilt on it (the later
        // sets skip an arm that lacks a component, so this is where a replaced world is seen
        // for every arm).
        if !registry.arms.contains_key(&entity) {
            // Not an arm the plugin built (a copy of another's plant, which both would drive):
            // the copy goes, and the arm is built from its own description.
            let e = FieldError::new(
                "RapierMultibody",
                "is another arm's plant (the plugin built none here): removed; the arm is built from its own description",
            );
            report(&mut messages, Some(entity), e);
            commands.entity(entity).remove::<ArmRuntime>();
            continue;
        }
        if !mend_plant(
            entity,
            arm.bypass_change_detection(),
            &rw,
            &mut registry,
            &mut commands,
            &mut messages,
        ) {
            continue;
        }
        let (controller, state, torques, wrench, ledger, sample, scratch, inputs) = present;
        // Another arm's (a copied component): its inputs were checked for that arm.
        let foreign = accepted.is_some_and(|a| a.owner != entity);
        if controller && state && torques && wrench && ledger && sample && scratch && inputs && !foreign {
            continue;
        }
        let (plant, model) = (&arm.0, arm.0.model.clone());
        let n = model.nq();
        let mut e = commands.entity(entity);
        let mut put_back = Vec::new();
        let (mut q, mut qd) = (vec![0.0; n], vec![0.0; n]);
        plant.read_state_unchecked(&rw.0, &mut q, &mut qd);
        if !state {
            e.insert(JointState {
                q: DVector::from_column_slice(&q),
                qd: DVector::from_column_slice(&qd),
            });
            put_back.push("JointState");
        }
        if !torques {
            e.insert(JointTorques(DVector::zeros(n)));
            put_back.push("JointTorques");
        }
        if !wrench {
            e.insert(ArmWrench(ExternalWrench::new(&model, pushes.map_or(0, |p| p.0.len()))));
            put_back.push("ArmWrench");
        }
        if !ledger {
            e.insert(ArmLedger(EnergyLedger::new(n)));
            put_back.push("ArmLedger (its books restart)");
        }
        if !sample {
            e.insert(ArmSample(Sample::zeros(n)));
            put_back.push("ArmSample");
        }
        if !scratch {
            // Under its reaction the arm resumes once the fault is cleared.
            e.insert(ArmScratch(Data::new(&model), faulted));
            put_back.push("ArmScratch");
        }
        if !inputs || foreign {
            let own = reaction.is_some();
            let reaction = (reaction.map_or(config.get().fault_reaction, |r| r.0), own);
            let no_pushes = Pushes::default();
            let no_hands = HandForces::default();
            let (p, h) = (pushes.unwrap_or(&no_pushes), hands.unwrap_or(&no_hands));
            // Inputs that no longer pass (edited while refused) are not applied: none then, and
            // the arm's own reaction only if it passes (else the configuration's).
            let valid_own = own && reaction.0.validate().is_ok();
            let arm_of = (entity, n, config.get().control_period);
            let accepted = check_arm_inputs(arm_of, reaction, &p.0, &h.0).unwrap_or_else(|_| AcceptedInputs {
                owner: entity,
                refused: None,
                reaction: if valid_own { reaction.0 } else { config.get().fault_reaction },
                own_reaction: valid_own,
                pushes: Vec::new(),
                hands: Vec::new(),
            });
            e.insert(accepted);
            if foreign {
                let why = "was another arm's; it is the plugin's: rebuilt from this arm's inputs";
                report(&mut messages, Some(entity), FieldError::new("AcceptedInputs", why));
            } else {
                put_back.push("AcceptedInputs (from the arm's inputs)");
            }
        }
        if !controller {
            match rebuild_controller(&model, params, &q) {
                Ok(c) => {
                    e.insert(ArmController(c));
                    hand_over_again(held);
                    put_back.push("ArmController (from its parameters at the present state)");
                }
                Err(err) => {
                    report(&mut messages, Some(entity), err.clone());
                    take_down(&mut commands, &mut rw, &mut registry, entity, err);
                    continue;
                }
            }
        }
        for what in put_back {
            report(
                &mut messages,
                Some(entity),
                FieldError::new(what, "was removed; it is the plugin's: rebuilt and put back"),
            );
        }
    }
}

/// The arm's plant made the plugin's own again where the app swapped in another (reported), and
/// whether it is in this world: if not (the world was replaced), the arm is built again in this
/// one (reported) and false is returned.
fn mend_plant(
    entity: Entity,
    arm: &mut RapierMultibody,
    rw: &RapierWorld,
    registry: &mut BackendRegistry,
    commands: &mut Commands,
    messages: &mut MessageWriter<PassiveImpedanceError>,
) -> bool {
    if let Some(built) = registry.arms.get(&entity)
        && !built.is(&arm.0)
    {
        // Another arm's plant (a swapped or copied component): the arm's own is put back.
        let e = FieldError::new(
            "RapierMultibody",
            "is not the plant the plugin built for this arm; its own is put back",
        );
        report(messages, Some(entity), e);
        arm.0 = built.clone();
    }
    if arm.0.fits(&rw.0, &[]).is_ok() {
        return true;
    }
    report(
        messages,
        Some(entity),
        FieldError::new("RapierWorld", "the arm's bodies are not in the world; it is built again"),
    );
    registry.arms.remove(&entity);
    commands.entity(entity).remove::<ArmRuntime>();
    false
}

/// A controller for the arm's model from its parameters at `q` (the arm's own, rebuilt).
fn rebuild_controller(
    model: &Arc<crate::model::RobotModel>,
    params: Option<&ArmControllerParams>,
    q: &[f64],
) -> Result<Controller, FieldError> {
    match params {
        Some(p) => Controller::new(model.clone(), p.0.clone(), q),
        None => Err(FieldError::new(
            "ArmControllerParams",
            "the arm has no parameters to rebuild its controller from",
        )),
    }
}

/// Takes a built arm down: its bodies leave the world, its runtime components the entity, and it
/// carries [`ArmSpawnFailed`] with why.
fn take_down(commands: &mut Commands, rw: &mut RapierWorld, registry: &mut BackendRegistry, entity: Entity, why: FieldError) {
    if let Some(plant) = registry.arms.remove(&entity) {
        let _not_in_this_world = plant.remove(&mut rw.0);
    }
    // Built again once mended, where it starts: a first build then, checked against the obstacles.
    commands
        .entity(entity)
        .remove::<(ArmRuntime, WasBuilt)>()
        .insert(ArmSpawnFailed(SpawnError::Params(why)));
}

/// The forces of every push and hand at the period's time.
pub fn push_forces(clock: Res<SimClock>, mut arms: Query<(&AcceptedInputs, &mut ArmWrench)>) {
    for (inputs, mut w) in &mut arms {
        w.0.collect_forces(clock.t, &inputs.pushes, &inputs.hands);
    }
}

/// The runtime components of an arm the app could replace with values of another arm's size.
#[allow(clippy::type_complexity)]
type RuntimeQuery<'a> = (
    Entity,
    &'a mut RapierMultibody,
    &'a mut JointState,
    &'a mut JointTorques,
    &'a mut ArmSample,
    &'a mut ArmWrench,
    &'a mut ArmLedger,
    &'a mut ArmController,
    &'a mut ArmScratch,
    Option<&'a ArmControllerParams>,
);

/// Makes the plugin's own runtime components of every arm whole again where the app replaced
/// one with a value of another size (they are the engine's outputs and books; a replaced one
/// is rebuilt for the arm and reported), and replaces a controller made for another robot model
/// by the arm's own, rebuilt from its parameters at the present state (reported; without
/// parameters that fit there, the arm is taken down).
pub fn check_runtime(
    mut commands: Commands,
    mut rw: ResMut<RapierWorld>,
    mut registry: ResMut<BackendRegistry>,
    mut messages: MessageWriter<PassiveImpedanceError>,
    mut arms: Query<RuntimeQuery>,
) {
    for (entity, mut arm, mut s, mut tau, mut sample, mut wrench, mut ledger, mut controller, mut scratch, params) in &mut arms {
        if !mend_plant(
            entity,
            arm.bypass_change_detection(),
            &rw,
            &mut registry,
            &mut commands,
            &mut messages,
        ) {
            continue;
        }
        let model = &arm.0.model;
        let n = model.nq();
        let mut replaced = Vec::new();
        if s.q.len() != n || s.qd.len() != n {
            *s = JointState {
                q: DVector::zeros(n),
                qd: DVector::zeros(n),
            };
            replaced.push("JointState");
        }
        if tau.0.len() != n {
            tau.0 = DVector::zeros(n);
            replaced.push("JointTorques");
        }
        if !sample.0.fits(n) {
            sample.0 = Sample::zeros(n);
            replaced.push("ArmSample");
        }
        if !wrench.0.fits(n) {
            wrench.0 = ExternalWrench::new(model, 0);
            replaced.push("ArmWrench");
        }
        if ledger.0.nq() != n {
            ledger.0 = EnergyLedger::new(n);
            replaced.push("ArmLedger");
        }
        if scratch.0.nq() != n {
            // Read by the fault reaction only: checked before it is needed.
            scratch.0 = Data::new(model);
            replaced.push("ArmScratch");
        }
        for what in replaced {
            let e = FieldError::new(
                what,
                format!("has another arm's size; rebuilt for this arm's {n} joints (it is the plugin's output)"),
            );
            report(&mut messages, Some(entity), e);
        }
        let theirs = controller.0.model();
        if !Arc::ptr_eq(theirs, model) && **theirs != **model {
            // Another model's controller: the arm's own is rebuilt from its parameters at the
            // arm's present state (or, if they do not fit there, the arm is taken down).
            let e = FieldError::new(
                "ArmController",
                match theirs.nq() {
                    m if m != n => format!("was made for a model with {m} joints; the arm has {n}"),
                    _ => format!("was made for another robot model ('{}'), not the arm's", theirs.name()),
                },
            );
            report(&mut messages, Some(entity), e.clone());
            let (mut q, mut qd) = (vec![0.0; n], vec![0.0; n]);
            arm.0.read_state_unchecked(&rw.0, &mut q, &mut qd);
            match rebuild_controller(model, params, &q) {
                Ok(c) => controller.0 = c,
                Err(e) => {
                    report(&mut messages, Some(entity), e.clone());
                    take_down(&mut commands, &mut rw, &mut registry, entity, e);
                }
            }
        }
    }
}

/// Reads q, q̇ of every arm from the engine.
pub fn read_state(rw: Res<RapierWorld>, mut arms: Query<(&RapierMultibody, &mut JointState)>) {
    for (arm, mut s) in &mut arms {
        let s = &mut *s;
        arm.0.read_state_unchecked(&rw.0, s.q.as_mut_slice(), s.qd.as_mut_slice());
    }
}

/// The runtime parts of an arm the control phase works on.
#[allow(clippy::type_complexity)]
type ControlQuery<'a> = (
    Entity,
    &'a mut ArmController,
    &'a JointState,
    &'a mut JointTorques,
    &'a AcceptedInputs,
    &'a mut ArmScratch,
    Option<&'a ArmFaulted>,
);

/// The runtime parts of an arm the apply phase works on.
#[allow(clippy::type_complexity)]
type ApplyQuery<'a> = (
    Entity,
    &'a RapierMultibody,
    &'a ArmController,
    &'a mut JointTorques,
    &'a mut ArmWrench,
    &'a ArmScratch,
    Option<&'a ArmFaulted>,
);

/// Hands changed target commands to the controllers; a command a controller refuses (not finite,
/// wrong length, a target gain of 0) is reported as a [`PassiveImpedanceError`] message and
/// changes nothing (the arm keeps its last accepted targets).
pub fn stream_targets(
    mut messages: MessageWriter<PassiveImpedanceError>,
    mut arms: Query<(Entity, &mut ArmController, Ref<TargetCommand>)>,
) {
    for (entity, mut c, cmd) in &mut arms {
        if !cmd.is_changed() {
            continue;
        }
        let null = cmd.null.as_ref().map(|(q, qd)| (q.as_slice(), qd.as_slice()));
        if let Err(error) = c.0.set_targets(cmd.primary, null) {
            report(&mut messages, Some(entity), error);
        }
    }
}

/// Hands changed stiffness commands to the controllers; a refused command is reported. The
/// arm's [`ArmControllerParams`] then hold the commanded constant stiffnesses (unmarked as
/// changed), so that a later edit of another parameter keeps them instead of undoing them.
#[allow(clippy::type_complexity)]
pub fn command_stiffness(
    mut messages: MessageWriter<PassiveImpedanceError>,
    mut arms: Query<(Entity, &mut ArmController, Ref<StiffnessCommands>, Option<Mut<ArmControllerParams>>)>,
) {
    for (entity, mut c, cmd, params) in &mut arms {
        if !cmd.is_changed() {
            continue;
        }
        for (level, command) in &cmd.0 {
            if let Err(error) = c.0.set_stiffness(*level, command.clone()) {
                report(&mut messages, Some(entity), error);
            }
        }
        keep_commanded(&c.0, params);
    }
}

/// The controller's parameters (with the stiffnesses commanded online) into the arm's
/// [`ArmControllerParams`], without marking them changed (they are no edit of the app's).
fn keep_commanded(c: &Controller, params: Option<Mut<ArmControllerParams>>) {
    if let Some(mut p) = params {
        p.bypass_change_detection().0.clone_from(c.params());
    }
}

/// The `next` of a refused [`StiffnessSchedule`]: nothing is due.
const REFUSED_SCHEDULE: usize = usize::MAX;

/// Hands the scheduled stiffness commands that are due to the controllers. A schedule whose
/// times are not in [0, MAX_TIME] s and in order, or whose `next` is past its commands, is
/// reported when it is added or changed (or its arm is built), and none of it is handed over
/// (its `next` is set to `usize::MAX`) until it is changed into one that passes, which then
/// starts from its first command.
#[allow(clippy::type_complexity)]
pub fn scheduled_stiffness(
    clock: Res<SimClock>,
    config: Res<AcceptedParams>,
    mut messages: MessageWriter<PassiveImpedanceError>,
    mut arms: Query<(Entity, &mut ArmController, &mut StiffnessSchedule, Option<Mut<ArmControllerParams>>)>,
) {
    use crate::control::ScheduledStiffness;
    let half = 0.5 * config.get().control_period;
    for (entity, mut c, mut schedule, params) in &mut arms {
        // Checked when it changes, and when its arm is built (it may be older than the arm).
        if schedule.is_changed() || c.is_added() {
            let schedule = schedule.bypass_change_detection();
            if let Err(e) = ScheduledStiffness::check_order(&schedule.commands) {
                report(&mut messages, Some(entity), e.within("StiffnessSchedule"));
                schedule.next = REFUSED_SCHEDULE;
                continue;
            }
            if schedule.next == REFUSED_SCHEDULE {
                schedule.next = 0; // refused before, mended in place
            } else if schedule.next > schedule.commands.len() {
                let reason = format!(
                    "is {}, past the schedule's {} commands (it counts those handed over: 0 for a new schedule)",
                    schedule.next,
                    schedule.commands.len()
                );
                report(&mut messages, Some(entity), FieldError::new("StiffnessSchedule.next", reason));
                schedule.next = REFUSED_SCHEDULE;
                continue;
            }
        }
        // Advancing `next` is the plugin's own bookkeeping, not a change of the schedule.
        let StiffnessSchedule { commands, next } = schedule.bypass_change_detection();
        let handed = *next;
        while let Some(s) = crate::control::ScheduledStiffness::next_due(commands, next, clock.t, half) {
            if let Err(error) = c.0.set_stiffness(s.level, s.command.clone()) {
                report(&mut messages, Some(entity), error);
            }
        }
        if *next != handed {
            keep_commanded(&c.0, params);
        }
    }
}

/// Runs every arm's controller for one period; a controller error records an [`ArmFaulted`]
/// and switches the arm to its fault reaction (never silently to zero torque).
pub fn control(
    mut commands: Commands,
    clock: Res<SimClock>,
    config: Res<AcceptedParams>,
    mut messages: MessageWriter<PassiveImpedanceError>,
    mut arms: Query<ControlQuery>,
) {
    for (entity, mut c, s, mut tau, reaction, mut scratch, faulted) in &mut arms {
        let mut fault = faulted.map(|f| f.0.clone());
        let was_faulted = fault.is_some();
        if scratch.1 && !was_faulted {
            resume(&mut c.0, s, &mut tau.0);
        }
        let mut phase = ControlPhase {
            controller: &mut c.0,
            fault: &mut fault,
            reaction: reaction.reaction,
            reaction_data: &mut scratch.0,
        };
        scratch.1 = phase.run(clock.t, s.q.as_slice(), s.qd.as_slice(), config.get().control_period, &mut tau.0);
        if let (false, Some(f)) = (was_faulted, fault) {
            report(&mut messages, Some(entity), f.error.clone());
            commands.entity(entity).insert(ArmFaulted(f));
        }
    }
}

/// A cleared fault: the controller takes the arm over from the torque the reaction held (none
/// if an app left in [`JointTorques`] what [`check_applied`] refuses).
fn resume(c: &mut Controller, s: &JointState, held: &mut DVector<f64>) {
    let (q, qd, n) = (s.q.as_slice(), s.qd.as_slice(), c.model().nq());
    if check_applied(held, n, None).is_err() {
        *held = DVector::zeros(n);
    }
    // A state the controller refuses is left to its step, which reports it.
    let _ = c.resume(q, qd, held.as_slice());
}

/// Resets the user forces, applies the joint torques and the point forces (with the
/// kinematics of this period's q: the controller's, or the fault reaction's). A torque an app's
/// system changed after the control set into one that is not one finite number per joint is
/// reported and replaced in [`JointTorques`] by the controller's (under the fault reaction, by
/// none); a wrench or kinematics workspace replaced there by another arm's is reported and the
/// arm gets no force this period.
pub fn apply_torques(mut rw: ResMut<RapierWorld>, mut messages: MessageWriter<PassiveImpedanceError>, mut arms: Query<ApplyQuery>) {
    for (entity, arm, c, mut tau, mut w, scratch, faulted) in &mut arms {
        let n = arm.0.model.nq();
        let data = if faulted.is_some() { &scratch.0 } else { c.0.dynamics() };
        if data.nq() != n || !w.0.fits(n) {
            let e = FieldError::new(
                "ArmWrench",
                "the wrench or the kinematics workspace was replaced during the period by another arm's; no force this period",
            );
            report(&mut messages, Some(entity), e);
            arm.0.reset_forces(&mut rw.0);
            continue;
        }
        let own = faulted.is_none().then(|| c.0.torque());
        if let Err(e) = check_applied(&tau.0, n, own) {
            let what = if faulted.is_some() { "no torque" } else { "the controller's" };
            let e = FieldError::new(e.field, format!("{}; {what} is applied this period", e.reason));
            report(&mut messages, Some(entity), e);
            tau.0 = match faulted {
                Some(_) => DVector::zeros(n),
                None => c.0.torque().clone(),
            };
        }
        w.0.apply(&mut rw.0, &arm.0, data, tau.0.as_slice());
    }
}

/// A joint torque the plant can take: one finite number per joint, and within
/// ±[`crate::limits::MAX_JOINT_TORQUE`] (the bound of [`crate::RapierArm::add_joint_torques`])
/// unless it is `own`, the controller's own torque (held to its own bounds).
fn check_applied(tau: &DVector<f64>, n: usize, own: Option<&DVector<f64>>) -> Result<(), FieldError> {
    if tau.len() != n {
        return Err(FieldError::new(
            "JointTorques",
            format!("has {} entries, the arm has {n} joints", tau.len()),
        ));
    }
    let bound = crate::limits::MAX_JOINT_TORQUE;
    match tau.iter().position(|x| !(x.is_finite() && x.abs() <= bound)) {
        Some(i) if !tau[i].is_finite() => Err(FieldError::new(
            format!("JointTorques[{i}]"),
            format!("{} is not a finite number", tau[i]),
        )),
        Some(i) if own != Some(tau) => crate::error::check_within(&format!("JointTorques[{i}]"), tau[i], bound),
        _ => Ok(()),
    }
}

/// An obstacle the physics phase moves (kinematic) and writes back.
type MovingObstacle<'a> = (
    Entity,
    &'a ObstacleCollider,
    &'a mut ObstacleBody,
    Option<&'a ObstaclePose>,
    Option<&'a mut Transform>,
);

/// The physics substeps of one period: kinematic obstacles moved towards their next pose, and
/// each arm's contact torque and port work summed.
pub fn physics_step(
    mut rw: ResMut<RapierWorld>,
    mut registry: ResMut<BackendRegistry>,
    config: Res<AcceptedParams>,
    clock: Res<SimClock>,
    mut arms: Query<(&RapierMultibody, &mut ArmWrench)>,
    mut obstacles: Query<MovingObstacle, Without<ObstacleFailed>>,
) {
    let config = config.get();
    let subs = config.substeps.max(1);
    // A wrench an app's system replaced by another arm's since the apply set (reported there,
    // or in the next period's check) sums nothing.
    let fits = |arm: &RapierMultibody, w: &ArmWrench| w.0.fits(arm.0.model.nq());
    for (arm, mut w) in &mut arms {
        if fits(arm, &w) {
            w.0.begin_substeps(&rw.0, &arm.0);
        }
    }
    substeps(
        &mut rw.0,
        config.control_period,
        subs,
        |world, k, h| {
            let s = (k + 1) as f64 / subs as f64;
            for (_, o, body, pose, _) in &obstacles {
                if body.handle.body.is_none() {
                    continue;
                }
                let next = match pose {
                    Some(p) => interpolate(&body.pose, &p.0, s),
                    None => scripted_pose(&o.0, body, clock.t + (k + 1) as f64 * h),
                };
                body.handle.set_next_pose(world, &next);
            }
        },
        |world, h| {
            for (arm, mut w) in &mut arms {
                if fits(arm, &w) {
                    w.0.after_substep(world, &arm.0, h, subs);
                }
            }
        },
    );
    for (entity, o, mut body, pose, transform) in &mut obstacles {
        let end = pose.map_or_else(|| scripted_pose(&o.0, &body, clock.t + config.control_period), |p| p.0);
        body.pose = end;
        if let Some(own) = registry.obstacles.get_mut(&entity) {
            own.pose = end;
        }
        if let (Some(mut transform), Some(_)) = (transform, body.handle.body) {
            // Kinematic ones move; a fixed one's Transform is left to the app after spawn.
            transform.set_if_neq(transform_of(&end));
        }
    }
}

/// Where a kinematic obstacle without an [`ObstaclePose`] is at `t`: on its script, or, with no
/// script (its pose was the app's and was taken away), where it is.
fn scripted_pose(o: &crate::engine::rapier::Obstacle, body: &ObstacleBody, t: f64) -> Isometry3<f64> {
    if o.script.is_empty() { body.pose } else { o.pose_at(t) }
}

fn interpolate(a: &Isometry3<f64>, b: &Isometry3<f64>, s: f64) -> Isometry3<f64> {
    let t = a.translation.vector.lerp(&b.translation.vector, s);
    let r: UnitQuaternion<f64> = a.rotation.slerp(&b.rotation, s);
    Isometry3::from_parts(t.into(), r)
}

/// Books the period in each arm's ledger and its sample (and log, if it keeps one).
#[allow(clippy::type_complexity)]
pub fn ledger(
    clock: Res<SimClock>,
    mut messages: MessageWriter<PassiveImpedanceError>,
    mut arms: Query<(
        Entity,
        &ArmController,
        &JointState,
        &JointTorques,
        &ArmWrench,
        &mut ArmLedger,
        &mut ArmSample,
        &mut ArmScratch,
        Option<&ArmFaulted>,
        Option<&mut ArmLog>,
    )>,
) {
    for (entity, c, s, tau, w, mut l, mut sample, mut scratch, faulted, log) in &mut arms {
        let n = c.0.model().nq();
        let fits = [s.q.len(), s.qd.len(), tau.0.len(), l.0.nq(), scratch.0.nq()]
            .iter()
            .all(|&len| len == n);
        if !(fits && w.0.fits(n) && sample.0.fits(n) && check_applied(&tau.0, n, (faulted.is_none()).then(|| c.0.torque())).is_ok()) {
            // Changed by an app's system since the period's checks: the books skip this period.
            let e = FieldError::new(
                "ArmLedger",
                "the arm's state, torque or books were replaced during the period; it is not booked",
            );
            report(&mut messages, Some(entity), e);
            continue;
        }
        let sample = &mut sample.0;
        sample.q.copy_from(&s.q);
        sample.qd.copy_from(&s.qd);
        book_period(&mut l.0, &c.0, faulted.is_some(), &mut scratch.0, &tau.0, &w.0, clock.t, sample);
        if let Some(mut log) = log {
            log.0.push(sample.clone());
        }
    }
}

/// A link's outputs: its pose and, if it has one, its `Transform`.
type LinkOut<'a> = (Ref<'a, ArmLink>, &'a mut LinkPose, Option<Mut<'a, Transform>>);

/// Writes every link's pose (the model's forward kinematics at the period's joint state, as the
/// controller — or the fault reaction — computed it) into its [`LinkPose`] and, relative to the
/// arm at its base, its `Transform`. A link whose [`ArmLink::body`] is not a body of its arm is
/// reported (when it is added or changed) and left as it is.
pub fn write_link_poses(
    mut messages: MessageWriter<PassiveImpedanceError>,
    arms: Query<(&RapierMultibody, &ArmController, &ArmScratch, &Children, Option<&ArmFaulted>)>,
    mut links: Query<LinkOut>,
) {
    for (arm, c, scratch, children, faulted) in &arms {
        let data = if faulted.is_some() { &scratch.0 } else { c.0.dynamics() };
        for child in children.iter() {
            if let Ok((link, mut pose, transform)) = links.get_mut(child) {
                if link.body >= data.nq() {
                    if link.is_changed() {
                        let e = FieldError::new(
                            "ArmLink.body",
                            format!("{} is not a body of the arm (it has {})", link.body, data.nq()),
                        );
                        report(&mut messages, Some(child), e);
                    }
                    continue;
                }
                let local = data.body_placement_at(link.body);
                if let Some(mut transform) = transform {
                    *transform = transform_of(&local);
                }
                pose.0 = arm.0.world_pose(local);
            }
        }
    }
}

/// Advances the clock by one control period, from the plugin's own count (an edit made during
/// the period is reported and undone).
pub fn advance_clock(
    mut clock: ResMut<SimClock>,
    mut record: ResMut<ClockRecord>,
    config: Res<AcceptedParams>,
    mut messages: MessageWriter<PassiveImpedanceError>,
) {
    if *clock != record.0 {
        report(
            &mut messages,
            None,
            FieldError::new(
                "SimClock",
                "was changed during the period; it is the plugin's count of periods: put back",
            ),
        );
    }
    let ticks = record.0.ticks.saturating_add(1);
    record.0 = SimClock {
        t: ticks as f64 * config.get().control_period,
        ticks,
    };
    *clock = record.0;
}

/// A `Transform` (f32) from an f64 pose.
pub fn transform_of(iso: &Isometry3<f64>) -> Transform {
    let t = iso.translation.vector;
    let q = iso.rotation.coords;
    Transform::from_xyz(t.x as f32, t.y as f32, t.z as f32)
        .with_rotation(bevy_math::Quat::from_xyzw(q.x as f32, q.y as f32, q.z as f32, q.w as f32))
}
