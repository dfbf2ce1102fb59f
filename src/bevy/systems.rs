//! The systems of one control period, each a thin loop over the rapier engine's phase functions
//! (`crate::engine::rapier`), in the ordered sets of [`PassiveImpedanceSet`].

use super::components::*;
use crate::control::Controller;
use crate::engine::Sample;
use crate::engine::ledger::EnergyLedger;
use crate::engine::rapier::{ControlPhase, ExternalWrench, RapierArm, book_period, check_gravity, new_world, substeps};
use crate::model::Data;
use bevy_ecs::prelude::*;
use bevy_transform::components::Transform;
use nalgebra::{DVector, Isometry3, UnitQuaternion};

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

/// Creates the rapier world from the configuration if there is none.
pub fn init_world(mut commands: Commands, world: Option<Res<RapierWorld>>, config: Res<PassiveImpedanceParams>) {
    if world.is_none() {
        let h = config.control_period / config.substeps.max(1) as f64;
        commands.insert_resource(RapierWorld(new_world(config.gravity, h, config.solver_iterations)));
    }
}

/// Builds every newly spawned arm: its multibody, controller and runtime components, and one
/// child entity per link.
#[allow(clippy::type_complexity)]
pub fn spawn_arms(
    mut commands: Commands,
    mut rw: ResMut<RapierWorld>,
    config: Res<PassiveImpedanceParams>,
    mut registry: ResMut<BackendRegistry>,
    arms: Query<
        (
            Entity,
            &Arm,
            &ArmControllerParams,
            Option<&InitialJointState>,
            Option<&ArmParamsComponent>,
            Option<&Pushes>,
        ),
        (Without<RapierMultibody>, Without<ArmSpawnFailed>),
    >,
) {
    for (entity, arm, params, initial, options, pushes) in &arms {
        let n = arm.model.nq();
        let initial = initial.cloned().unwrap_or_else(|| InitialJointState::at_rest(vec![0.0; n]));
        let options = options.map(|o| o.0.clone()).unwrap_or_default();
        let built = check_gravity(&rw.0, &arm.model).and_then(|_| {
            let controller = Controller::new(arm.model.clone(), params.0.clone(), &initial.q)?;
            let plant = RapierArm::spawn(&mut rw.0, arm.model.clone(), &options, &initial.q, &initial.qd)?;
            Ok((controller, plant))
        });
        let (controller, plant) = match built {
            Ok(b) => b,
            Err(e) => {
                commands.entity(entity).insert(ArmSpawnFailed(e));
                continue;
            }
        };
        registry.arms.insert(entity, plant.clone());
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
            ArmScratch(Data::new(&arm.model)),
            Transform::from_xyz(options.base[0] as f32, options.base[1] as f32, options.base[2] as f32),
        ));
        e.insert_if_new((Pushes::default(), HandForces::default(), ArmFaultReaction(config.fault_reaction)));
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

/// Builds every newly spawned obstacle in the rapier world: kinematic when it has an
/// [`ObstaclePose`] (moved by the app) or a script, fixed otherwise.
pub fn spawn_obstacles(
    mut commands: Commands,
    mut rw: ResMut<RapierWorld>,
    mut registry: ResMut<BackendRegistry>,
    obstacles: Query<(Entity, &ObstacleCollider, Option<&ObstaclePose>), Without<ObstacleBody>>,
) {
    for (entity, o, user_pose) in &obstacles {
        if o.0.validate().is_err() {
            continue;
        }
        let (handle, pose) = match user_pose {
            Some(p) => (o.0.insert_kinematic(&mut rw.0, &p.0), p.0),
            None => (o.0.insert(&mut rw.0), o.0.pose_at(0.0)),
        };
        registry.obstacles.insert(entity, handle);
        commands.entity(entity).insert((ObstacleBody { handle, pose }, transform_of(&pose)));
    }
}

/// Removes the bodies, joints and colliders of despawned arms and obstacles.
pub fn remove_despawned(
    mut rw: ResMut<RapierWorld>,
    mut registry: ResMut<BackendRegistry>,
    mut arms: RemovedComponents<RapierMultibody>,
    mut obstacles: RemovedComponents<ObstacleBody>,
) {
    for e in arms.read() {
        if let Some(arm) = registry.arms.remove(&e) {
            arm.remove(&mut rw.0);
        }
    }
    for e in obstacles.read() {
        if let Some(h) = registry.obstacles.remove(&e) {
            h.remove(&mut rw.0);
        }
    }
}

/// The forces of every push and hand at the period's time.
pub fn push_forces(clock: Res<SimClock>, mut arms: Query<(&Pushes, &HandForces, &mut ArmWrench)>) {
    for (pushes, hands, mut w) in &mut arms {
        w.0.collect_forces(clock.t, &pushes.0, &hands.0);
    }
}

/// Reads q, q̇ of every arm from the engine.
pub fn read_state(rw: Res<RapierWorld>, mut arms: Query<(&RapierMultibody, &mut JointState)>) {
    for (arm, mut s) in &mut arms {
        let s = &mut *s;
        arm.0.read_state(&rw.0, s.q.as_mut_slice(), s.qd.as_mut_slice());
    }
}

/// The runtime parts of an arm the control phase works on.
#[allow(clippy::type_complexity)]
type ControlQuery<'a> = (
    Entity,
    &'a mut ArmController,
    &'a JointState,
    &'a mut JointTorques,
    &'a ArmFaultReaction,
    &'a mut ArmScratch,
    Option<&'a ArmFaulted>,
);

/// The runtime parts of an arm the apply phase works on.
#[allow(clippy::type_complexity)]
type ApplyQuery<'a> = (
    &'a RapierMultibody,
    &'a ArmController,
    &'a JointTorques,
    &'a mut ArmWrench,
    &'a ArmScratch,
    Option<&'a ArmFaulted>,
);

/// Hands changed target commands to the controllers; a command a controller refuses (not finite,
/// wrong length) records an [`ArmFaulted`].
pub fn stream_targets(
    mut commands: Commands,
    clock: Res<SimClock>,
    mut arms: Query<(Entity, &mut ArmController, Ref<TargetCommand>)>,
) {
    for (entity, mut c, cmd) in &mut arms {
        if !cmd.is_changed() {
            continue;
        }
        let mut result = Ok(());
        if let Some(p) = cmd.primary {
            result = c.0.set_primary_target(p);
        }
        if let (Ok(()), Some((q, qd))) = (&result, &cmd.null) {
            result = c.0.set_null_target(q, qd);
        }
        if let Err(error) = result {
            commands
                .entity(entity)
                .insert(ArmFaulted(crate::engine::rapier::ArmFault { t: clock.t, error }));
        }
    }
}

/// Runs every arm's controller for one period; a controller error records an [`ArmFaulted`]
/// and switches the arm to its fault reaction (never silently to zero torque).
pub fn control(mut commands: Commands, clock: Res<SimClock>, config: Res<PassiveImpedanceParams>, mut arms: Query<ControlQuery>) {
    for (entity, mut c, s, mut tau, reaction, mut scratch, faulted) in &mut arms {
        let mut fault = faulted.map(|f| f.0.clone());
        let was_faulted = fault.is_some();
        let mut phase = ControlPhase {
            controller: &mut c.0,
            fault: &mut fault,
            reaction: reaction.0,
            reaction_data: &mut scratch.0,
        };
        phase.run(clock.t, s.q.as_slice(), s.qd.as_slice(), config.control_period, &mut tau.0);
        if let (false, Some(f)) = (was_faulted, fault) {
            commands.entity(entity).insert(ArmFaulted(f));
        }
    }
}

/// Resets the user forces, applies the joint torques and the point forces (with the
/// kinematics of this period's q: the controller's, or the fault reaction's).
pub fn apply_torques(mut rw: ResMut<RapierWorld>, mut arms: Query<ApplyQuery>) {
    for (arm, c, tau, mut w, scratch, faulted) in &mut arms {
        let data = if faulted.is_some() { &scratch.0 } else { c.0.dynamics() };
        w.0.apply(&mut rw.0, &arm.0, data, tau.0.as_slice());
    }
}

/// The physics substeps of one period: kinematic obstacles moved towards their next pose, and
/// each arm's contact torque and port work summed.
pub fn physics_step(
    mut rw: ResMut<RapierWorld>,
    config: Res<PassiveImpedanceParams>,
    clock: Res<SimClock>,
    mut arms: Query<(&RapierMultibody, &mut ArmWrench)>,
    mut obstacles: Query<(&ObstacleCollider, &mut ObstacleBody, Option<&ObstaclePose>)>,
) {
    let subs = config.substeps.max(1);
    for (arm, mut w) in &mut arms {
        w.0.begin_substeps(&rw.0, &arm.0);
    }
    substeps(
        &mut rw.0,
        config.control_period,
        subs,
        |world, k, h| {
            let s = (k + 1) as f64 / subs as f64;
            for (o, body, pose) in &obstacles {
                if body.handle.body.is_none() {
                    continue;
                }
                let next = match pose {
                    Some(p) => interpolate(&body.pose, &p.0, s),
                    None => o.0.pose_at(clock.t + (k + 1) as f64 * h),
                };
                body.handle.set_next_pose(world, &next);
            }
        },
        |world, h| {
            for (arm, mut w) in &mut arms {
                w.0.after_substep(world, &arm.0, h, subs);
            }
        },
    );
    for (o, mut body, pose) in &mut obstacles {
        body.pose = pose.map_or_else(|| o.0.pose_at(clock.t + config.control_period), |p| p.0);
    }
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
    mut arms: Query<(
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
    for (c, s, tau, w, mut l, mut sample, mut scratch, faulted, log) in &mut arms {
        let sample = &mut sample.0;
        sample.q.copy_from(&s.q);
        sample.qd.copy_from(&s.qd);
        book_period(&mut l.0, &c.0, faulted.is_some(), &mut scratch.0, &tau.0, &w.0, clock.t, sample);
        if let Some(mut log) = log {
            log.0.push(sample.clone());
        }
    }
}

/// Writes every link's pose (the model's forward kinematics at the period's joint state, as the
/// controller — or the fault reaction — computed it) into its [`LinkPose`] and, relative to the
/// arm at its base, its `Transform`.
pub fn write_link_poses(
    arms: Query<(&RapierMultibody, &ArmController, &ArmScratch, &Children, Option<&ArmFaulted>)>,
    mut links: Query<(&ArmLink, &mut LinkPose, &mut Transform)>,
) {
    for (arm, c, scratch, children, faulted) in &arms {
        let data = if faulted.is_some() { &scratch.0 } else { c.0.dynamics() };
        for child in children.iter() {
            if let Ok((link, mut pose, mut transform)) = links.get_mut(child) {
                let local = data.body_placement(link.body);
                *transform = transform_of(&local);
                pose.0 = arm.0.world_pose(local);
            }
        }
    }
}

/// Advances the clock by one control period.
pub fn advance_clock(mut clock: ResMut<SimClock>, config: Res<PassiveImpedanceParams>) {
    clock.ticks += 1;
    clock.t = clock.ticks as f64 * config.control_period;
}

/// A `Transform` (f32) from an f64 pose.
pub fn transform_of(iso: &Isometry3<f64>) -> Transform {
    let t = iso.translation.vector;
    let q = iso.rotation.coords;
    Transform::from_xyz(t.x as f32, t.y as f32, t.z as f32)
        .with_rotation(bevy_math::Quat::from_xyzw(q.x as f32, q.y as f32, q.z as f32, q.w as f32))
}
