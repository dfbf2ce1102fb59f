//! The plugin as a Bevy developer uses it: an `App` with bevy_time driving `FixedUpdate` at the
//! control period, arms and obstacles spawned with `Commands`, link poses written back, arms
//! spawned and despawned in the middle of a run, a kinematic obstacle moved into an arm, and a
//! controller fault with each safe reaction.

use bevy_app::{App, Startup};
use bevy_ecs::prelude::*;
use bevy_time::{TimePlugin, TimeUpdateStrategy};
use bevy_transform::TransformPlugin;
use bevy_transform::components::Transform;
use nalgebra::{DMatrix, Isometry3, Vector3};
use passive_impedance::RobotModel;
use passive_impedance::Scene;
use passive_impedance::dynamics::{forward_kinematics, gravity_torque, kinetic_energy, mass_matrix};
use passive_impedance::prelude::*;
use passive_impedance::{ControlError, ControllerParams, FaultReaction};
use passive_impedance::{Obstacle, ObstacleShape};
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

fn push_scene() -> passive_impedance::LoadedScene {
    Scene::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/push.ron")).unwrap()
}

#[derive(Resource)]
struct Spec {
    model: Arc<RobotModel>,
    params: ControllerParams,
    q0: Vec<f64>,
}

fn spawn_one(mut commands: Commands, spec: Res<Spec>) {
    commands.spawn((
        Arm::new(spec.model.clone()),
        ArmControllerParams(spec.params.clone()),
        InitialJointState::at_rest(spec.q0.clone()),
    ));
}

/// An app at 0.1 s per frame with the 4R arm of push.ron (without its pushes).
fn app() -> App {
    let s = push_scene();
    let mut app = App::new();
    // The user's configuration, inserted first, is the one the plugin uses.
    app.insert_resource(PassiveImpedanceParams {
        gravity: s.model.gravity(),
        ..Default::default()
    });
    app.add_plugins((TimePlugin, TransformPlugin, PassiveImpedancePlugin::default()))
        .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_millis(100)))
        .insert_resource(Spec {
            model: s.model.clone(),
            params: s.variants[0].params.clone(),
            q0: s.q0.clone(),
        })
        .add_systems(Startup, spawn_one);
    app.finish();
    app.cleanup();
    app
}

fn arms(app: &mut App) -> Vec<Entity> {
    let mut q = app.world_mut().query_filtered::<Entity, With<RapierMultibody>>();
    q.iter(app.world()).collect()
}

#[test]
fn the_fixed_schedule_follows_the_apps_clock_and_links_follow_the_model() {
    let mut app = app();
    assert_eq!(
        app.world().resource::<PassiveImpedanceParams>().gravity,
        Vector3::new(0.0, -9.81, 0.0),
        "the user's configuration was replaced"
    );
    app.update();
    app.update();
    let before = app.world().resource::<SimClock>().ticks;
    app.update();
    let after = app.world().resource::<SimClock>().ticks;
    assert_eq!(
        after - before,
        100,
        "0.1 s of app time ran {} control periods of 1 ms",
        after - before
    );
    // Every link's pose is the model's forward kinematics at the arm's joint state.
    let arm = arms(&mut app)[0];
    let world = app.world_mut();
    let model = world.get::<Arm>(arm).unwrap().model.clone();
    let q = world.get::<JointState>(arm).unwrap().q.clone();
    let mut data = passive_impedance::Data::new(&model);
    forward_kinematics(&model, &mut data, q.as_slice(), None).unwrap();
    let mut links = world.query::<(&ArmLink, &LinkPose, &Transform, &ChildOf)>();
    let mut seen = 0;
    for (link, pose, transform, parent) in links.iter(world) {
        assert_eq!(parent.parent(), arm);
        let fk = data.body_placement(link.body).unwrap();
        let dp = (pose.0.translation.vector - fk.translation.vector).norm();
        let dr = pose.0.rotation.angle_to(&fk.rotation);
        assert!(
            dp < 1e-9 && dr < 1e-9,
            "link {}: LinkPose off the forward kinematics by {dp:.1e} m, {dr:.1e} rad",
            link.body
        );
        // Transform is f32 (Bevy's): equal to the f64 pose to f32 rounding.
        let t = transform.translation;
        let dt =
            ((t.x as f64 - fk.translation.x).powi(2) + (t.y as f64 - fk.translation.y).powi(2) + (t.z as f64 - fk.translation.z).powi(2))
                .sqrt();
        assert!(dt < 1e-6, "link {}: Transform off by {dt:.1e} m", link.body);
        seen += 1;
    }
    assert_eq!(seen, 4);
}

#[test]
fn arms_spawned_and_despawned_mid_run_behave() {
    let mut app = app();
    for _ in 0..5 {
        app.update();
    }
    let bodies_one = app.world().resource::<RapierWorld>().0.bodies.len();
    // A second arm, spawned at t ≈ 0.5 s with Commands from a system.
    app.add_systems(
        bevy_app::Update,
        |mut commands: Commands, spec: Res<Spec>, mut done: Local<bool>| {
            if !*done {
                *done = true;
                let options = ArmParamsComponent(passive_impedance::ArmParams {
                    base: [0.0, 0.0, 1.0],
                    ..Default::default()
                });
                commands.spawn((
                    Arm::new(spec.model.clone()),
                    ArmControllerParams(spec.params.clone()),
                    InitialJointState::at_rest(spec.q0.clone()),
                    options,
                ));
            }
        },
    );
    for _ in 0..5 {
        app.update();
    }
    let all = arms(&mut app);
    assert_eq!(all.len(), 2);
    assert_eq!(app.world().resource::<RapierWorld>().0.bodies.len(), 2 * bodies_one);
    let (first, second) = (all[0], all[1]);
    let sample = |app: &App, e| app.world().get::<ArmSample>(e).unwrap().0.clone();
    // Both arms run on the world's clock; the second started later, from its initial state.
    assert_eq!(sample(&app, second).t(), sample(&app, first).t());
    assert!(sample(&app, second).control.primary_error > sample(&app, first).control.primary_error);
    // Despawn the first at t ≈ 1 s: its bodies, joints and colliders leave the rapier world.
    app.world_mut().entity_mut(first).despawn();
    app.update();
    app.update();
    assert_eq!(arms(&mut app), vec![second]);
    assert_eq!(app.world().resource::<RapierWorld>().0.bodies.len(), bodies_one);
    let mut links = app.world_mut().query::<&ArmLink>();
    assert_eq!(links.iter(app.world()).count(), 4, "the despawned arm's links were not removed");
    let s = &app.world().get::<ArmSample>(second).unwrap().0;
    assert!(s.first_non_finite().is_none() && s.control.primary_error < 0.5);
}

/// A box moved by the app into the arm's tip does work on the arm through the contact.
#[test]
fn a_kinematic_obstacle_moved_into_the_arm_does_contact_work() {
    let mut app = app();
    for _ in 0..30 {
        app.update(); // 3 s: the arm settles at its target
    }
    let arm = arms(&mut app)[0];
    let tip = {
        let model = app.world().get::<Arm>(arm).unwrap().model.clone();
        let q = app.world().get::<JointState>(arm).unwrap().q.clone();
        let mut data = passive_impedance::Data::new(&model);
        forward_kinematics(&model, &mut data, q.as_slice(), None).unwrap();
        data.tip_placement().translation.vector
    };
    // A ball 20 cm to the right of the tip, moved 25 cm towards it over 0.5 s.
    let start = tip + Vector3::new(0.2, 0.0, 0.0);
    let ball = app
        .world_mut()
        .spawn((
            ObstacleCollider(Obstacle::fixed(ObstacleShape::Ball { radius: 0.05 }, [0.0; 3])),
            ObstaclePose(Isometry3::translation(start.x, start.y, start.z)),
        ))
        .id();
    for k in 1..=10 {
        let p = start - Vector3::new(0.025 * k as f64, 0.0, 0.0);
        app.world_mut().get_mut::<ObstaclePose>(ball).unwrap().0 = Isometry3::translation(p.x, p.y, p.z);
        app.update();
    }
    let s = &app.world().get::<ArmSample>(arm).unwrap().0;
    eprintln!(
        "contact work of the moving ball: {:.4} J, contact force {:.2} N",
        s.ledger.external_work_contact,
        s.ledger.contact_force.norm()
    );
    assert!(
        s.ledger.external_work_contact > 1e-3,
        "no contact work: {}",
        s.ledger.external_work_contact
    );
}

/// A controller fault in the ECS: recorded with its time and error, the arm switched to the
/// configured reaction (never to zero torque), visible in the ledger; removing the record
/// resumes control.
#[test]
fn a_fault_is_recorded_and_each_reaction_is_applied() {
    for reaction in [FaultReaction::Float, FaultReaction::Brake { damping: 0.5 }] {
        let s = push_scene();
        let (mut world, mut schedule, entities) = scene_world(&s, &s.variants[0].params, &[], false).unwrap();
        let arm = entities[0];
        // The reaction alone: no pushes.
        world.entity_mut(arm).insert((ArmFaultReaction(reaction), Pushes::default()));
        for _ in 0..500 {
            schedule.run(&mut world);
        }
        assert!(world.get::<ArmFaulted>(arm).is_none());
        // The engine reports the last joint past its limit (6.28 rad) by more than the margin
        // the controller accepts (1 rad), turning back at 20 rad/s.
        let plant = world.get::<RapierMultibody>(arm).unwrap().0.clone();
        let mut q = world.get::<JointState>(arm).unwrap().q.clone();
        q[3] = 7.35;
        let mut qd = vec![0.0; 4];
        qd[3] = -20.0;
        plant
            .set_state(&mut world.resource_mut::<RapierWorld>().0, q.as_slice(), &qd)
            .unwrap();
        schedule.run(&mut world);
        let fault = world.get::<ArmFaulted>(arm).expect("the fault is recorded").0.clone();
        assert!((fault.t - 0.5).abs() < 1e-9, "fault at {}", fault.t);
        assert!(
            matches!(fault.error, ControlError::OutOfRange { what: "q", index: 3, .. }),
            "{:?}",
            fault.error
        );
        // The applied torque is the reaction's at the period's state.
        let model = s.model.clone();
        let mut data = passive_impedance::Data::new(&model);
        let mut ke = Vec::new();
        for period in 0..1000 {
            let state = world.get::<JointState>(arm).unwrap().clone();
            let tau = world.get::<JointTorques>(arm).unwrap().0.clone();
            let mut want = gravity_torque(&model, &mut data, state.q.as_slice()).unwrap().clone();
            if let FaultReaction::Brake { damping } = reaction {
                // The implicit damper: −D (M + hD)⁻¹ M q̇, by nalgebra's LU.
                let m = mass_matrix(&model, &mut data, state.q.as_slice()).unwrap().clone();
                let shifted = &m + DMatrix::identity(4, 4) * (damping * s.scene.dt);
                let qd_after = shifted.lu().solve(&(&m * &state.qd)).unwrap();
                want -= qd_after * damping;
            }
            assert!(
                (&tau - &want).abs().max() < 1e-9,
                "{reaction:?}, period {period}: τ = {tau}, reaction {want}"
            );
            let sample = &world.get::<ArmSample>(arm).unwrap().0;
            assert!(sample.fault, "the ledger does not show the fault");
            ke.push(kinetic_energy(&model, &mut data, state.q.as_slice(), state.qd.as_slice()).unwrap());
            schedule.run(&mut world);
        }
        match reaction {
            FaultReaction::Brake { .. } => {
                // Passive and dissipative: the kinetic energy climbs back above its running
                // minimum only by the sampling error of the held gravity torque (≈ 1e-4 J here).
                let rise = passive_impedance::max_rise(ke.iter().copied());
                assert!(rise < 1e-3 * ke[0], "braking: kinetic energy rose by {rise} J");
                assert!(ke[999] < 0.7 * ke[0], "braking: kinetic energy {} → {}", ke[0], ke[999]);
                eprintln!(
                    "braking with 0.5 N m s/rad: kinetic energy {:.3} J → {:.3} J in 1 s",
                    ke[0], ke[999]
                );
                // Cleared, the controller takes over again.
                world.entity_mut(arm).remove::<ArmFaulted>();
                schedule.run(&mut world);
                schedule.run(&mut world);
                assert!(world.get::<ArmFaulted>(arm).is_none(), "control did not resume");
                assert!(!world.get::<ArmSample>(arm).unwrap().0.fault);
            }
            FaultReaction::Float => {
                // Floating keeps the energy (up to the engine's own losses).
                assert!(ke[999] > 0.95 * ke[0], "floating: kinetic energy {} → {}", ke[0], ke[999]);
            }
        }
    }
}

/// A collision fault cleared after the brake: control resumes without re-tripping the
/// collision flag (the observer had read the momentum the brake changed as an external torque
/// of 577 N m), without energy on the books (the springs, stretched by the motion under the
/// brake, had been booked as 486 J the tank could not pay). The arm is held where the brake
/// left it and moves back towards its target as far as the tank pays: 2 m away, the 15.7 J in
/// the tank take it about 0.8 m, and the non-passive rest would need energy the tank has not.
#[test]
fn a_cleared_collision_resumes_control_passively() {
    use passive_impedance::CollisionDetection;
    let s = push_scene();
    let mut params = s.variants[0].params.clone();
    params.collision = Some(CollisionDetection {
        threshold: 5.0,
        reaction: Some(FaultReaction::Brake { damping: 0.5 }),
    });
    let (mut world, mut schedule, entities) = scene_world(&s, &params, &[], false).unwrap();
    let arm = entities[0];
    schedule.run(&mut world);
    // The first push alone (link3, 25 N from 1.0 s for 0.4 s): it trips the flag, then nothing.
    let first = world.get::<Pushes>(arm).unwrap().0[0].clone();
    world.entity_mut(arm).insert(Pushes(vec![first]));
    for _ in 1..2500 {
        schedule.run(&mut world);
    }
    let fault = world.get::<ArmFaulted>(arm).expect("the push trips the collision flag").0.clone();
    assert!(matches!(fault.error, ControlError::Collision { .. }) && fault.t < 1.2, "{fault:?}");
    let sample = |w: &World| w.get::<ArmSample>(arm).unwrap().0.clone();
    let before = sample(&world);
    world.entity_mut(arm).remove::<ArmFaulted>();
    let (mut worst_r, mut residual_rise, mut errors) = (0.0f64, 0.0f64, Vec::new());
    for _ in 0..2000 {
        schedule.run(&mut world);
        let now = sample(&world);
        assert!(
            world.get::<ArmFaulted>(arm).is_none(),
            "re-faulted at t = {}: {:?}",
            now.t(),
            world.get::<ArmFaulted>(arm)
        );
        worst_r = worst_r.max(now.control.external_torque_estimate.norm());
        residual_rise = residual_rise.max(now.ledger.energy_residual - before.ledger.energy_residual);
        errors.push(now.control.primary_error);
    }
    let after = sample(&world);
    let tank = |smp: &passive_impedance::Sample| smp.control.total_energy - smp.control.kinetic_energy;
    eprintln!(
        "resumed at 2.5 s: largest ‖r‖ {worst_r:.3} N m, residual rise {residual_rise:.2e} J, primary error {:.3} m → {:.3} m, unpaid {:.2e} J, S_o {:.3} J → {:.3} J",
        errors[0], errors[1999], after.control.unpaid_energy, before.control.total_energy, after.control.total_energy
    );
    assert!(worst_r < 1.0, "the observer read {worst_r} N m with no push");
    assert!(
        after.control.unpaid_energy - before.control.unpaid_energy < 1e-9,
        "unpaid energy booked"
    );
    assert!(residual_rise < 1e-3, "the ledger made {residual_rise} J");
    assert!(after.control.total_energy < before.control.total_energy, "the storage rose");
    assert!(
        errors[1999] < 0.8 * errors[0],
        "the arm did not move back: {} → {}",
        errors[0],
        errors[1999]
    );
    let spent = world.get::<ArmController>(arm).unwrap().0.state().tank.energy[0];
    assert!(
        spent < params.tank.s_min + params.tank.band,
        "the tank was not spent on it: {spent} J (S_c {})",
        tank(&after)
    );
}

/// An arm whose model's gravity is not the world's is not built, and says why.
#[test]
fn gravity_is_checked_at_spawn() {
    let s = push_scene();
    let mut world = World::new();
    PassiveImpedancePlugin::init_world(&mut world, PassiveImpedanceParams::default()); // −9.81 along z
    let arm = world
        .spawn((
            Arm::new(s.model.clone()),
            ArmControllerParams(s.variants[0].params.clone()),
            InitialJointState::at_rest(s.q0.clone()),
        ))
        .id();
    let mut schedule = Schedule::default();
    PassiveImpedancePlugin::add_to_schedule(&mut schedule);
    schedule.run(&mut world);
    let failed = world.get::<ArmSpawnFailed>(arm).expect("the arm is refused");
    assert!(failed.0.to_string().contains("gravity"), "{}", failed.0);
    assert!(world.get::<RapierMultibody>(arm).is_none());
}
