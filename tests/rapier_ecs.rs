//! The rapier plant and the bevy_ecs systems: model against engine, passivity under pushes and
//! contacts with the energy ledger, what the tank prevents, several arms in one world,
//! determinism, the ECS systems against the plain driver, and the paper's experiments against
//! the reference simulator.

mod common;
use nalgebra::Vector3;
use passive_impedance::Sample;
use passive_impedance::Scene;
use passive_impedance::SceneRun;
use passive_impedance::dynamics::*;
use passive_impedance::max_rise;
use passive_impedance::paper_claims;
use passive_impedance::prelude::*;
use passive_impedance::simulate;
use passive_impedance::{ArmLog, RapierArm, ResolvedPush, new_rapier_world as new_world, scene_world};
use passive_impedance::{Data, RobotModel};
use std::path::Path;
use std::sync::Arc;

fn scene(name: &str) -> passive_impedance::LoadedScene {
    Scene::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(name)).unwrap()
}

fn lcg(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed;
    move || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

/// One rapier step under a known torque from random states gives the model's forward
/// dynamics; the error is first order in dt (rapier's scheme), so it shrinks 10× with dt.
#[test]
fn one_rapier_step_gives_the_models_acceleration() {
    for model in [RobotModel::planar_4r(), common::panda()] {
        let model = Arc::new(model);
        let n = model.nq();
        let mut r = lcg(99);
        let mut worst = [0.0f64; 2];
        for _ in 0..10 {
            let q: Vec<f64> = (0..n).map(|_| 2.0 * r()).collect();
            let qd: Vec<f64> = (0..n).map(|_| r()).collect();
            let tau: Vec<f64> = (0..n).map(|_| 2.0 * r()).collect();
            let mut data = Data::new(&model);
            let qdd = forward_dynamics(&model, &mut data, &q, &qd, &tau).unwrap().clone();
            for (k, dt) in [1e-3, 1e-4].into_iter().enumerate() {
                let mut w = new_world(model.gravity(), dt, 4).unwrap();
                let arm = RapierArm::spawn(&mut w, model.clone(), &ArmParams::default(), &q, &qd).unwrap();
                forward_kinematics(&model, &mut data, &q, None).unwrap();
                arm.reset_forces(&mut w);
                arm.add_joint_torques(&mut w, &data, &tau).unwrap();
                let (mut q1, mut qd1) = (vec![0.0; n], vec![0.0; n]);
                w.step();
                arm.read_state(&w, &mut q1, &mut qd1).unwrap();
                let e = (0..n).map(|i| ((qd1[i] - qd[i]) / dt - qdd[i]).abs()).fold(0.0, f64::max) / qdd.abs().max();
                worst[k] = worst[k].max(e);
            }
        }
        eprintln!(
            "{}: rapier vs model acceleration, max relative error {:.2e} (dt 1 ms), {:.2e} (dt 0.1 ms)",
            model.name(),
            worst[0],
            worst[1]
        );
        assert!(worst[0] < 1e-2, "{worst:?}");
        assert!(worst[1] < 0.2 * worst[0], "not first order in dt: {worst:?}");
    }
}

/// The uncontrolled arm without gravity over 10 s: the engine's energy drift, measured.
#[test]
fn uncontrolled_energy_drift_over_ten_seconds() {
    for model in [RobotModel::planar_4r(), common::panda()] {
        let model = Arc::new(model);
        let n = model.nq();
        let q: Vec<f64> = (0..n).map(|i| 0.3 * i as f64).collect();
        let qd: Vec<f64> = (0..n).map(|i| if i % 2 == 0 { 0.5 } else { -0.5 }).collect();
        let mut w = new_world(Vector3::zeros(), 1e-3, 4).unwrap();
        let arm = RapierArm::spawn(&mut w, model.clone(), &ArmParams::default(), &q, &qd).unwrap();
        let mut data = Data::new(&model);
        let ke0 = kinetic_energy(&model, &mut data, &q, &qd).unwrap();
        for _ in 0..10_000 {
            w.step();
        }
        let (mut q1, mut qd1) = (vec![0.0; n], vec![0.0; n]);
        arm.read_state(&w, &mut q1, &mut qd1).unwrap();
        let drift = (kinetic_energy(&model, &mut data, &q1, &qd1).unwrap() - ke0) / ke0;
        eprintln!(
            "{}: kinetic energy drift over 10 s of free motion (1 ms, 4 iterations): {:+.4} %",
            model.name(),
            100.0 * drift
        );
        assert!(drift < 0.0 && drift > -2e-3, "drift {drift}");
    }
}

/// The contact torque maps the impulses through Jᵀ with the right sign: an uncontrolled arm
/// lying on the floor under gravity comes to rest with τ_contact = g(q).
#[test]
fn contact_torque_balances_gravity_at_rest() {
    let model = Arc::new(RobotModel::planar_4r());
    let mut w = new_world(model.gravity(), 1e-3, 8).unwrap();
    // Floor just below the stretched arm (capsule radius 0.03).
    Obstacle::fixed(ObstacleShape::HalfSpace { normal: [0.0, 1.0, 0.0] }, [0.0, -0.031, 0.0]).insert(&mut w);
    let arm = RapierArm::spawn(&mut w, model.clone(), &ArmParams::default(), &[0.0; 4], &[0.0; 4]).unwrap();
    let (mut q, mut qd) = (vec![0.0; 4], vec![0.0; 4]);
    let mut data = Data::new(&model);
    let mut jp = nalgebra::Matrix3xX::zeros(4);
    let mut tau_c = vec![0.0; 4];
    for _ in 0..3000 {
        arm.read_state(&w, &mut q, &mut qd).unwrap();
        forward_kinematics(&model, &mut data, &q, None).unwrap();
        w.step();
        tau_c.fill(0.0);
        arm.add_contact_torque(&w, &data, 1e-3, &mut tau_c, &mut jp).unwrap();
    }
    let g = gravity_torque(&model, &mut data, &q).unwrap().clone();
    let err = (0..4).map(|i| (tau_c[i] - g[i]).abs()).fold(0.0, f64::max) / g.abs().max();
    eprintln!(
        "at rest on the floor: τ_contact = {tau_c:.4?}, g(q) = {:.4?}, relative error {err:.2e}",
        g.as_slice()
    );
    assert!(err < 1e-3);
    assert!(qd.iter().all(|v| v.abs() < 1e-3));
}

fn run(name: &str) -> SceneRun {
    simulate(&scene(name)).unwrap()
}

/// Passivity under pushes and contacts: in every tank-on variant of push.ron and
/// contact_wall.ron, over every interval, S_o(t) − S_o(s) − W_ext(s, t) stays below the
/// engine's own residual of the run (ΔKE − τ_cᵀΔq − W_ext, measured by the ledger); the
/// controller's share is zero to round-off; the tank stays in [S_min, S_max]; nothing is NaN.
/// With the tank off, the controller itself makes energy.
#[test]
fn passivity_under_pushes_and_contacts() {
    let mut report = Vec::new();
    for (name, on, off) in [
        ("push.ron", &["refill", "no_refill"][..], "tank_off"),
        ("contact_wall.ron", &["tank_on"][..], "tank_off"),
    ] {
        let loaded = scene(name);
        let tank = loaded.variants[0].params.tank.clone();
        let result = simulate(&loaded).unwrap();
        for log in &result.logs {
            for r in &log.samples {
                assert!(r.first_non_finite().is_none());
            }
        }
        for v in on {
            let log = result.variant(v).unwrap();
            let s = &log.summary;
            let ctrl = max_rise(log.samples.iter().map(|r| r.ledger.controller_residual()));
            let total = max_rise(log.samples.iter().map(|r| r.ledger.energy_residual));
            assert!(ctrl <= 1e-9, "{name}/{v}: the controller made {ctrl:.3e} J");
            // The books balance: what the controller made is at most what the tank could not pay.
            assert!(
                ctrl <= s.unpaid_energy + 1e-9,
                "{name}/{v}: {ctrl:.3e} J made, {:.3e} J unpaid",
                s.unpaid_energy
            );
            let csv_unpaid = log.samples.last().unwrap().control.unpaid_energy;
            assert_eq!(csv_unpaid, s.unpaid_energy, "the summary's unpaid energy is the log's");
            assert!(
                total <= s.max_engine_residual_window + 1e-9,
                "{name}/{v}: {total:.3e} J made, engine residual {:.3e}",
                s.max_engine_residual_window
            );
            for r in &log.samples {
                let e = r.control.tank_energy;
                assert!(e >= tank.s_min && e <= tank.s_max, "{name}/{v}: tank {e} at {}", r.t());
            }
            assert!(
                s.final_external_work_push.abs() + s.final_external_work_contact.abs() > 0.01,
                "{name}/{v}: nothing pushed the arm"
            );
            report.push(format!("{name}/{v}: energy made over any interval {total:.2e} J (engine {:.2e} J, controller {ctrl:.1e} J), W_push {:.3} J, W_contact {:.3} J, tank in [{:.3}, {:.3}] J", s.max_engine_residual_window, s.final_external_work_push, s.final_external_work_contact, s.min_tank_energy, s.max_tank_energy));
        }
        let log = result.variant(off).unwrap();
        let made = log.summary.max_controller_residual_window;
        report.push(format!("{name}/{off}: the controller makes {made:.3} J"));
        assert!(
            made > if name == "push.ron" { 1.0 } else { 0.05 },
            "{name}/{off}: tank off made only {made} J"
        );
    }
    for r in report {
        eprintln!("{r}");
    }
}

/// The uncontrolled arm (gravity compensation only) pressed into the same wall by a hand for
/// the same 6 s, and under the same push train: its engine residual is the scale that the
/// controlled runs' residual is held against.
#[test]
fn the_engine_residual_of_the_uncontrolled_arm_bounds_the_controlled_one() {
    let loaded = scene("contact_wall.ron");
    let model = loaded.model.clone();
    let passive_impedance::Engine::Rapier(settings) = &loaded.scene.engine else {
        panic!("rapier scene")
    };
    let mut w = new_world(model.gravity(), loaded.scene.dt, settings.solver_iterations).unwrap();
    for o in &settings.obstacles {
        o.insert(&mut w);
    }
    let arm = RapierArm::spawn(&mut w, model.clone(), &settings.arm, &loaded.q0, &loaded.qd0).unwrap();
    let push = passive_impedance::Push {
        link: "ee".into(),
        point: [0.0; 3],
        direction: [1.0, 0.2, 0.0],
        peak: 60.0,
        onset: 0.0,
        duration: 12.0,
        profile: PushProfile::MinimumJerk,
    }
    .resolve(&model)
    .unwrap();
    let residual = uncontrolled_engine_residual(&mut w, &arm, &[push], loaded.scene.dt, 6000);
    let controlled = simulate(&loaded).unwrap().variant("tank_on").unwrap().summary.max_residual_window;
    eprintln!("engine residual: uncontrolled arm pressed into the wall {residual:.3e} J, controlled run {controlled:.3e} J");
    assert!(controlled <= residual);

    // The same for push.ron: the uncontrolled arm under the scene's own push train.
    let loaded = scene("push.ron");
    let passive_impedance::Engine::Rapier(settings) = &loaded.scene.engine else {
        panic!("rapier scene")
    };
    let mut w = new_world(loaded.model.gravity(), loaded.scene.dt, settings.solver_iterations).unwrap();
    let arm = RapierArm::spawn(&mut w, loaded.model.clone(), &settings.arm, &loaded.q0, &loaded.qd0).unwrap();
    let steps = (loaded.scene.duration / loaded.scene.dt).round() as usize;
    let residual = uncontrolled_engine_residual(&mut w, &arm, &loaded.pushes, loaded.scene.dt, steps);
    let run = simulate(&loaded).unwrap();
    for v in ["refill", "no_refill"] {
        let controlled = run.variant(v).unwrap().summary.max_residual_window;
        eprintln!(
            "engine residual: uncontrolled arm under the pushes of push.ron {residual:.3e} J, controlled run ({v}) {controlled:.3e} J"
        );
        assert!(controlled <= residual);
    }
}

/// Σ ΔKE − W_push − W_contact of an arm under gravity compensation only, windowed.
fn uncontrolled_engine_residual(
    w: &mut rapier3d_f64::prelude::PhysicsWorld,
    arm: &RapierArm,
    pushes: &[ResolvedPush],
    dt: f64,
    steps: usize,
) -> f64 {
    let model = arm.model().clone();
    let n = model.nq();
    let (mut data, mut cdata) = (Data::new(&model), Data::new(&model));
    let mut jp = nalgebra::Matrix3xX::zeros(n);
    let (mut q, mut qd) = (vec![0.0; n], vec![0.0; n]);
    arm.read_state(w, &mut q, &mut qd).unwrap();
    let mut ke = kinetic_energy(&model, &mut data, &q, &qd).unwrap();
    let mut res = vec![0.0];
    for k in 0..steps {
        let t = k as f64 * dt;
        arm.read_state(w, &mut q, &mut qd).unwrap();
        let g = gravity_torque(&model, &mut data, &q).unwrap().clone();
        arm.reset_forces(w);
        arm.add_joint_torques(w, &data, g.as_slice()).unwrap();
        let mut tau_p = nalgebra::DVector::zeros(n);
        for p in pushes {
            let f = p.force(t);
            let point = data.body_position()[p.body] + data.body_rotation()[p.body] * p.point;
            arm.add_force_at_point(w, p.body, &(point + arm.base()), &f).unwrap();
            data.point_jacobian(p.body, &point, &mut jp).unwrap();
            tau_p += jp.transpose() * f;
        }
        forward_kinematics(&model, &mut cdata, &q, None).unwrap();
        w.step();
        let mut tau_c = vec![0.0; n];
        arm.add_contact_torque(w, &cdata, dt, &mut tau_c, &mut jp).unwrap();
        arm.read_state(w, &mut q, &mut qd).unwrap();
        let work: f64 = (0..n).map(|i| dt * (tau_p[i] + tau_c[i]) * qd[i]).sum();
        let ke1 = kinetic_energy(&model, &mut data, &q, &qd).unwrap();
        res.push(res.last().unwrap() + ke1 - ke - work);
        ke = ke1;
    }
    max_rise(res)
}

#[test]
fn running_a_rapier_scene_twice_gives_bit_identical_logs() {
    let (a, b) = (run("push.ron"), run("push.ron"));
    for (x, y) in a.logs.iter().zip(&b.logs) {
        assert_eq!(a.csv(x).unwrap(), b.csv(y).unwrap(), "{}", x.name);
    }
}

/// Builds a bevy world with the arms (one per base) of push.ron's "refill" variant, runs it,
/// and returns each arm's samples.
fn arms_in_one_world(bases: &[[f64; 3]], steps: usize) -> Vec<Vec<Sample>> {
    let loaded = scene("push.ron");
    let (mut world, mut schedule, entities) = scene_world(&loaded, &loaded.variants[0].params, bases, true).unwrap();
    for _ in 0..steps {
        schedule.run(&mut world);
    }
    entities.iter().map(|e| world.get::<ArmLog>(*e).unwrap().0.clone()).collect()
}

#[test]
fn two_arms_in_one_world_give_the_same_logs_as_each_alone() {
    let steps = 3000; // through the first pushes
    let alone = arms_in_one_world(&[[0.0, 0.0, 0.0]], steps);
    let alone_far = arms_in_one_world(&[[0.0, 0.0, 1.0]], steps);
    let together = arms_in_one_world(&[[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]], steps);
    assert_eq!(together[0].len(), steps);
    let same = |a: &[Sample], b: &[Sample]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| {
                (x.control.total_energy - y.control.total_energy)
                    .abs()
                    .max((x.ledger.external_work_push - y.ledger.external_work_push).abs())
            })
            .fold(0.0, f64::max)
    };
    let d0 = same(&together[0], &alone[0]);
    let d1 = same(&together[1], &alone_far[0]);
    eprintln!("two arms vs alone: max |ΔS_o|, |ΔW| = {d0:.2e}, {d1:.2e} J");
    assert_eq!(d0, 0.0);
    assert_eq!(d1, 0.0);
    assert!(
        together[0].last().unwrap().ledger.external_work_push.abs() > 0.1,
        "the arms were pushed"
    );
}

/// The bevy systems are thin: the ECS worlds of push.ron and of the three-level push scene (its
/// stiffness commands run by the plugin's `StiffnessSchedule`) give exactly the samples of the
/// plain driver that the scene runner uses, every period, every variant.
#[test]
fn ecs_systems_equal_the_plain_driver() {
    for name in ["push.ron", "panda_three_levels_push.ron"] {
        ecs_equals_driver(name);
    }
}

fn ecs_equals_driver(name: &str) {
    let loaded = scene(name);
    let driver = simulate(&loaded).unwrap();
    for (v, log) in loaded.variants.iter().zip(&driver.logs) {
        let (mut world, mut schedule, arms) = scene_world(&loaded, &v.params, &[], true).unwrap();
        for _ in 0..loaded.steps {
            schedule.run(&mut world);
        }
        let ecs = &world.get::<ArmLog>(arms[0]).unwrap().0;
        assert_eq!(ecs.len(), log.samples.len());
        for (k, (a, b)) in ecs.iter().zip(&log.samples).enumerate() {
            assert_eq!(a, b, "{}: period {k} differs", v.name);
        }
    }
}

/// The paper's experiments on rapier agree with the reference simulator. Tolerance: rapier's
/// scheme is first order (one-step acceleration error 2e-3 relative at 1 ms) and the
/// controller is sampled (zero-order hold at 1 kHz); errors of 2 % of the initial 0.43 m
/// primary error and 0.05 rad on the null-space error cover that, and every claim must hold.
#[test]
fn paper_experiments_on_rapier_agree_with_the_reference() {
    let mut runs = Vec::new();
    for (reference, rapier) in [
        ("paper_experiment_1.ron", "paper_experiment_1_rapier.ron"),
        ("paper_experiment_2.ron", "paper_experiment_2_rapier.ron"),
    ] {
        let (a, b) = (run(reference), run(rapier));
        for (x, y) in a.logs.iter().zip(&b.logs) {
            let e1 = passive_impedance::max_difference(x, y, |r| r.control.primary_error);
            let e2 = passive_impedance::max_difference(x, y, |r| r.control.null_error);
            eprintln!("{}: rapier − reference: max |Δe1| = {e1:.2e} m, max |Δe2| = {e2:.2e} rad", x.name);
            assert!(
                e1 < 0.02 * x.samples[0].control.primary_error && e2 < 0.05,
                "{}: {e1} m, {e2} rad",
                x.name
            );
        }
        runs.push(b);
    }
    let tank = scene("paper_experiment_1_rapier.ron").variants[0].params.tank.clone();
    for c in paper_claims(&runs[0], &runs[1], tank.s_min, tank.s_max).unwrap() {
        eprintln!("rapier: [{}] {}: {}", if c.holds { "holds" } else { "FAILS" }, c.id, c.measured);
        assert!(c.holds, "on rapier, claim {} fails: {}", c.id, c.measured);
    }
}
