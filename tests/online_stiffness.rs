//! Stiffness commanded while the controller runs (`Controller::set_stiffness`, and an edit of
//! an arm's `ArmControllerParams` in the plugin): a raise stores `½x̃ᵀΔK x̃` in the spring,
//! which the tank pays exactly; an empty tank cannot pay it and the applied stiffness stays.
//!
//! The arm is held still at its start (q̇ = 0, the same measured q every step): no damper, no
//! projection and no profile moves energy, so the only difference between two controllers, one
//! commanded and one not, is the payment for the raise.

use bevy_ecs::prelude::{Messages, World};
use passive_impedance::prelude::*;
use std::path::Path;

/// The push.ron arm and its first variant's parameters with constant stiffnesses.
fn setup(tank_initial: f64) -> (Arc<RobotModel>, ControllerParams, Vec<f64>) {
    let s = Scene::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/push.ron")).unwrap();
    let mut p = s.variants[0].params.clone();
    p.primary.stiffness.variable = Profile::Zero;
    p.null_space.stiffness.variable = Profile::Zero;
    p.tank.initial = tank_initial;
    // The null-space target away from the start, so that the joint spring is stretched.
    for (x, q) in p.null_space.target.iter_mut().zip(&s.q0) {
        *x = q + 0.3;
    }
    (s.model.clone(), p, s.q0.clone())
}

fn tank(c: &Controller) -> f64 {
    c.state().tank.total(c.tank_params())
}

#[test]
fn a_raised_stiffness_debits_the_tank_by_the_spring_energy_added() {
    let (model, p, q0) = setup(35.0);
    let n = q0.len();
    let qd = vec![0.0; n];
    let mut commanded = Controller::new(model.clone(), p.clone(), &q0).unwrap();
    let mut reference = Controller::new(model, p.clone(), &q0).unwrap();
    let dt = 1e-3;
    for k in 0..3 {
        commanded.step(k as f64 * dt, &q0, &qd, dt).unwrap();
        reference.step(k as f64 * dt, &q0, &qd, dt).unwrap();
    }
    let e_primary = commanded.diagnostics().primary_error;
    let x2err: Vec<f64> = commanded
        .state()
        .null_state
        .iter()
        .zip(&p.null_space.target)
        .map(|(a, b)| a - b)
        .collect();
    let (k1, k2) = match (&p.primary.stiffness.constant, &p.null_space.stiffness.constant) {
        (Gain::Isotropic(a), Gain::Isotropic(b)) => (*a, *b),
        other => panic!("push.ron's stiffnesses are isotropic, got {other:?}"),
    };
    let m = p.primary.coordinates.len();
    commanded
        .set_stiffness(1, StiffnessCommand::Translational(vec![k1 + 150.0; m]))
        .unwrap();
    commanded.set_stiffness(2, StiffnessCommand::Joint(vec![k2 + 4.0; n])).unwrap();
    let added = 0.5 * 150.0 * e_primary * e_primary + 0.5 * 4.0 * x2err.iter().map(|e| e * e).sum::<f64>();
    assert!(added > 0.05, "the springs are stretched: {added} J");
    let (s_ref, s_cmd) = (tank(&reference), tank(&commanded));
    assert_eq!(s_ref, s_cmd, "a command alone changes nothing before the next step");
    let d_cmd = commanded.step(3.0 * dt, &q0, &qd, dt).unwrap().clone();
    let d_ref = reference.step(3.0 * dt, &q0, &qd, dt).unwrap().clone();
    let debit = tank(&reference) - tank(&commanded);
    assert!((debit - added).abs() < 1e-9, "debited {debit} J for {added} J of spring energy");
    // S_o does not jump: what the springs gained, the tank lost.
    assert!(
        (d_cmd.total_energy - d_ref.total_energy).abs() < 1e-9,
        "S_o {} vs {}",
        d_cmd.total_energy,
        d_ref.total_energy
    );
    assert_eq!(d_cmd.null_stiffness, k2 + 4.0);
    assert_eq!(d_cmd.primary_stiffness, k1 + 150.0);
    // Lowering it again is applied at once and debits nothing.
    let before = tank(&commanded);
    commanded.set_stiffness(2, StiffnessCommand::Joint(vec![k2; n])).unwrap();
    let d = commanded.step(4.0 * dt, &q0, &qd, dt).unwrap();
    assert_eq!(d.null_stiffness, k2);
    assert!(tank(&commanded) <= before + 1e-12);
}

#[test]
fn an_empty_tank_cannot_pay_a_raise_and_the_stiffness_stays() {
    let (model, p, q0) = setup(0.0);
    let s_min = p.tank.s_min;
    let n = q0.len();
    let qd = vec![0.0; n];
    let mut c = Controller::new(
        model,
        ControllerParams {
            tank: TankParams {
                initial: s_min,
                ..p.tank.clone()
            },
            ..p.clone()
        },
        &q0,
    )
    .unwrap();
    let dt = 1e-3;
    let k2 = match p.null_space.stiffness.constant {
        Gain::Isotropic(k) => k,
        _ => unreachable!(),
    };
    let first = c.step(0.0, &q0, &qd, dt).unwrap().total_energy;
    c.set_stiffness(2, StiffnessCommand::Joint(vec![k2 * 10.0; n])).unwrap();
    let mut last = first;
    for k in 1..50 {
        let d = c.step(k as f64 * dt, &q0, &qd, dt).unwrap();
        assert_eq!(d.null_stiffness, k2, "the applied stiffness followed without payment at step {k}");
        assert_eq!(d.null_stiffness_desired, k2 * 10.0, "the log shows what was commanded");
        assert!(
            d.total_energy <= last + 1e-12,
            "S_o rose at step {k}: {} -> {}",
            last,
            d.total_energy
        );
        last = d.total_energy;
    }
    assert!((tank(&c) - s_min).abs() < 1e-12);
}

#[test]
fn refused_commands_change_nothing() {
    let (model, p, q0) = setup(10.0);
    let n = q0.len();
    let qd = vec![0.0; n];
    let mut a = Controller::new(model.clone(), p.clone(), &q0).unwrap();
    let mut b = Controller::new(model, p, &q0).unwrap();
    for cmd in [
        StiffnessCommand::Joint(vec![1.0; n + 1]),
        StiffnessCommand::Joint(vec![f64::NAN; n]),
        StiffnessCommand::Joint(vec![-1.0; n]),
        StiffnessCommand::Translational(vec![1e300; 2]),
        StiffnessCommand::Rotational(Matrix3::identity()),
    ] {
        let level = if matches!(cmd, StiffnessCommand::Joint(_)) { 2 } else { 1 };
        assert!(a.set_stiffness(level, cmd.clone()).is_err(), "{cmd:?} was accepted");
    }
    for k in 0..5 {
        let da = a.step(k as f64 * 1e-3, &q0, &qd, 1e-3).unwrap().torque.clone();
        let db = b.step(k as f64 * 1e-3, &q0, &qd, 1e-3).unwrap().torque.clone();
        assert_eq!(da, db);
    }
    assert_eq!(a.state(), b.state());
}

/// Runs the push.ron world (pushes removed) for `periods`, editing the arm's parameters to
/// `edit` before period `at`; returns the samples.
fn ecs_run(edit: Option<&ControllerParams>, at: usize, periods: usize) -> Vec<Sample> {
    let mut scene = Scene::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/push.ron")).unwrap();
    scene.pushes.clear();
    let (mut world, mut schedule, arms) = scene_world(&scene, &scene.variants[0].params, &[], true).unwrap();
    for k in 0..periods {
        if k == at
            && let Some(p) = edit
        {
            world.entity_mut(arms[0]).insert(ArmControllerParams(p.clone()));
        }
        schedule.run(&mut world);
    }
    world.entity(arms[0]).get::<ArmLog>().unwrap().0.clone()
}

/// The plugin's `StiffnessCommands`: a changed command reaches the controller (a middle level
/// of the three-level scene), a refused one is a `PassiveImpedanceError` message and changes
/// nothing.
#[test]
fn stiffness_commands_reach_the_controller_or_are_reported() {
    use passive_impedance::nalgebra::Matrix3;
    let mut scene = Scene::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/panda_three_levels_push.ron")).unwrap();
    scene.stiffness_commands.clear();
    let (mut world, mut schedule, arms) = scene_world(&scene, &scene.variants[0].params, &[], false).unwrap();
    for _ in 0..50 {
        schedule.run(&mut world);
    }
    world.entity_mut(arms[0]).insert(StiffnessCommands(vec![(
        2,
        StiffnessCommand::Rotational(Matrix3::identity() * 45.0),
    )]));
    schedule.run(&mut world);
    let level = |w: &World| {
        w.get::<ArmController>(arms[0]).unwrap().0.params().levels[0]
            .rotational_stiffness
            .clone()
            .unwrap()
    };
    assert_eq!(
        level(&world).constant,
        Gain::Matrix(vec![vec![45.0, 0.0, 0.0], vec![0.0, 45.0, 0.0], vec![0.0, 0.0, 45.0]])
    );
    let d = &world.get::<ArmSample>(arms[0]).unwrap().0.control;
    assert_eq!(
        d.levels[1].stiffness_desired - d.levels[1].stiffness,
        0.0,
        "paid at once by a full tank"
    );
    let drain = |w: &mut World| w.resource_mut::<Messages<PassiveImpedanceError>>().drain().collect::<Vec<_>>();
    drain(&mut world);
    let before = level(&world);
    world
        .entity_mut(arms[0])
        .insert(StiffnessCommands(vec![(9, StiffnessCommand::Joint(vec![1.0; 7]))]));
    schedule.run(&mut world);
    let messages = drain(&mut world);
    assert_eq!(messages.len(), 1, "{messages:?}");
    assert_eq!(messages[0].entity, Some(arms[0]));
    assert!(format!("{}", messages[0].error).contains("level"), "{}", messages[0].error);
    assert_eq!(level(&world), before);
}

#[test]
fn an_edit_of_the_arms_parameters_raises_the_stiffness_paid_by_the_tank() {
    let scene = Scene::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/push.ron")).unwrap();
    let mut raised = scene.variants[0].params.clone();
    let Gain::Isotropic(k2) = raised.null_space.stiffness.constant else {
        unreachable!()
    };
    raised.null_space.stiffness.constant = Gain::Isotropic(k2 * 3.0);
    let (at, periods) = (200, 260);
    let plain = ecs_run(None, at, periods);
    let edited = ecs_run(Some(&raised), at, periods);
    // Identical before the edit; at its period the springs gain what the tank loses.
    for k in 0..at {
        assert_eq!(plain[k].control.torque, edited[k].control.torque, "period {k}");
    }
    let (a, b) = (&edited[at].control, &plain[at].control);
    let gained = a.null_spring_energy - b.null_spring_energy;
    let paid = b.tank_energy - a.tank_energy;
    assert!(gained > 1e-3, "the joint spring was stretched: {gained} J");
    assert!(
        (gained - paid).abs() < 1e-9,
        "the springs gained {gained} J, the tank paid {paid} J"
    );
    // Applied as far as the tank pays (the rest follows as it refills); the log shows the command.
    assert!((a.null_stiffness_desired - b.null_stiffness_desired - 2.0 * k2).abs() < 1e-9);
    // A refused edit (a negative damping) is reported and changes nothing.
    let mut bad = scene.variants[0].params.clone();
    bad.null_space.damping = Gain::Isotropic(-1.0);
    let refused = ecs_run(Some(&bad), at, periods);
    for k in 0..periods {
        assert_eq!(plain[k].control.torque, refused[k].control.torque, "period {k}");
    }
}
