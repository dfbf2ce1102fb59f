//! The three-level scenes (`scenes/panda_three_levels*.ron`, issue 17), checked from their CSV
//! logs alone: strict priority (no level's torque accelerates a task above it, with M and the
//! frame Jacobians recomputed from the logged q by the crate's dynamics, not the controller),
//! passivity with the tank and energy made without it; and online stiffness on a middle level:
//! a raise is paid by the tank to the joule, an empty tank does not let it through.

mod common;
use passive_impedance::dynamics::{frame_jacobian, mass_matrix};
use passive_impedance::nalgebra::{DMatrix, Matrix6xX};
use passive_impedance::prelude::*;
use std::collections::HashMap;
use std::path::Path;

fn shipped(name: &str) -> LoadedScene {
    Scene::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(name)).unwrap()
}

/// A CSV log: its columns by name.
struct Log {
    columns: HashMap<String, Vec<f64>>,
    rows: usize,
}

impl Log {
    fn read(path: &Path) -> Log {
        let text = std::fs::read_to_string(path).unwrap();
        let mut lines = text.lines();
        let names: Vec<String> = lines.next().unwrap().split(',').map(str::to_string).collect();
        let mut columns: HashMap<String, Vec<f64>> = names.iter().map(|n| (n.clone(), Vec::new())).collect();
        let mut rows = 0;
        for line in lines {
            for (n, v) in names.iter().zip(line.split(',')) {
                columns.get_mut(n).unwrap().push(v.parse().unwrap());
            }
            rows += 1;
        }
        Log { columns, rows }
    }
    fn col(&self, name: &str) -> &[f64] {
        self.columns.get(name).unwrap_or_else(|| panic!("no column {name}"))
    }
    fn joints(&self, prefix: &str, joints: &[String], row: usize) -> DVector<f64> {
        DVector::from_iterator(joints.len(), joints.iter().map(|j| self.col(&format!("{prefix}_{j}"))[row]))
    }
}

/// Runs a shipped scene into a temporary folder and reads every variant's log.
fn run_logs(name: &str) -> (LoadedScene, HashMap<String, Log>) {
    let scene = shipped(name);
    let out = tempfile::tempdir().unwrap();
    let (folder, _) = run_scene_to_folder(&scene, out.path(), false).unwrap();
    let logs = scene
        .variants
        .iter()
        .map(|v| (v.name.clone(), Log::read(&folder.join(format!("{}.csv", v.name)))))
        .collect();
    (scene, logs)
}

/// The frames and rows of each level above the joint posture.
fn tasks(model: &RobotModel, p: &ControllerParams) -> Vec<(usize, Vec<usize>)> {
    let tip = model.tip_index();
    let mut t = vec![(tip, p.primary.coordinates.iter().map(|c| c.index()).collect())];
    for l in &p.levels {
        let f = l.frame.as_deref().map_or(tip, |name| model.frame_index(name).unwrap());
        t.push((f, l.coordinates.iter().map(|c| c.index()).collect()));
    }
    t
}

/// max over periods and levels k ≥ 2 of ‖J^A_k M⁻¹ τ_k‖ / (‖J^A_k‖ ‖M⁻¹‖ ‖τ_k‖).
fn worst_priority_violation(scene: &LoadedScene, variant: &str, log: &Log) -> f64 {
    let model = &scene.model;
    let p = &scene.variant(variant).unwrap().params;
    let r = 2 + p.levels.len();
    let joints: Vec<String> = model.joints().iter().map(|j| j.name.clone()).collect();
    let tasks = tasks(model, p);
    (0..log.rows)
        .map(|row| {
            let q = log.joints("q", &joints, row);
            priority_violation(model, &tasks, r, q.as_slice(), |k| {
                log.joints(&format!("tau_level{k}"), &joints, row)
            })
        })
        .fold(0.0, f64::max)
}

/// max over k = 2 … r of ‖J^A_k M⁻¹ τ_k‖ / (‖J^A_k‖ ‖M⁻¹‖ ‖τ_k‖) at `q`, with M and the frames'
/// Jacobians from the crate's dynamics and `tau(k)` the logged torque of level k.
fn priority_violation(model: &RobotModel, tasks: &[(usize, Vec<usize>)], r: usize, q: &[f64], tau: impl Fn(usize) -> DVector<f64>) -> f64 {
    let n = model.nq();
    let mut data = Data::new(model);
    let (mut j, mut jd) = (Matrix6xX::zeros(n), Matrix6xX::zeros(n));
    let m_inv = mass_matrix(model, &mut data, q).unwrap().clone().try_inverse().unwrap();
    let mut stacked: Vec<Vec<f64>> = Vec::new();
    let mut worst: f64 = 0.0;
    for k in 2..=r {
        let (frame, sel) = &tasks[k - 2];
        frame_jacobian(model, &mut data, *frame, q, &vec![0.0; n], &mut j, &mut jd).unwrap();
        stacked.extend(sel.iter().map(|&c| j.row(c).iter().copied().collect::<Vec<f64>>()));
        let ja = DMatrix::from_fn(stacked.len(), n, |a, b| stacked[a][b]);
        let tau = tau(k);
        let scale = ja.norm() * m_inv.norm() * tau.norm();
        if scale > 0.0 {
            worst = worst.max((&ja * &m_inv * &tau).norm() / scale);
        }
    }
    worst
}

/// The largest rise of `x` over any interval, and the largest rise over one step.
fn rises(x: &[f64]) -> (f64, f64) {
    let step = x.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    (max_rise(x.iter().copied()), step)
}

#[test]
fn the_three_level_scenes_are_strictly_prioritised_and_passive_with_the_tank() {
    for (name, engine_tolerance) in [("panda_three_levels.ron", false), ("panda_three_levels_push.ron", true)] {
        let (scene, logs) = run_logs(name);
        for v in &scene.variants {
            let log = &logs[&v.name];
            let worst = worst_priority_violation(&scene, &v.name, log);
            let cond = log.col("level3_conditioning").iter().copied().fold(f64::INFINITY, f64::min);
            eprintln!(
                "{name}/{}: worst ‖J^A M⁻¹ τ_k‖ relative {worst:.1e} over {} periods (level 3 conditioning ≥ {cond:.3})",
                v.name, log.rows
            );
            assert!(
                worst < 1e-12,
                "{name}/{}: a lower level's torque reaches a higher task: {worst:e}",
                v.name
            );
            let residual = log.col("energy_residual");
            let engine = log.col("engine_residual");
            let controller: Vec<f64> = residual.iter().zip(engine).map(|(a, b)| a - b).collect();
            let (made, step) = rises(residual);
            let (controller_made, _) = rises(&controller);
            eprintln!(
                "{name}/{}: S_o − W_ext rises by at most {made:.2e} J over any interval ({step:.1e} J per step), the controller's part {controller_made:.2e} J",
                v.name
            );
            if v.params.tank.enabled {
                if engine_tolerance {
                    // rapier: the controller's part never rises; the rest is the engine's own.
                    assert!(controller_made <= 1e-9, "{name}/{}: {controller_made:e} J", v.name);
                    assert!(made <= rises(engine).0 + 1e-9, "{name}/{}", v.name);
                } else {
                    assert!(
                        step <= 1e-9 && made <= 1e-9 * log.rows as f64,
                        "{name}/{}: {made:e} J, {step:e} J per step",
                        v.name
                    );
                }
            } else {
                assert!(
                    controller_made > 0.5,
                    "{name}/{}: the tank-off run made only {controller_made} J",
                    v.name
                );
            }
        }
    }
}

/// Without refill the tank empties: the valves close, the variable stiffnesses fall back to
/// their constant parts and the internal states lag (the posture's deviation grows), while the
/// refilled tank keeps every valve open.
#[test]
fn without_refill_the_valves_close_and_the_stiffness_falls_back() {
    let (_, logs) = run_logs("panda_three_levels.ron");
    let min = |v: &str, c: &str| logs[v].col(c).iter().copied().fold(f64::INFINITY, f64::min);
    for c in ["level1_sigma", "level2_sigma", "level2_alpha", "level3_alpha"] {
        eprintln!("{c}: tank {:.3}, no_refill {:.2e}", min("tank", c), min("no_refill", c));
        assert!(min("tank", c) > 0.99, "{c}");
        assert!(min("no_refill", c) < 0.01, "{c}");
    }
    let nr = &logs["no_refill"];
    let fallen = nr
        .col("level2_stiffness")
        .iter()
        .zip(nr.col("level2_stiffness_desired"))
        .map(|(a, d)| (d - a).abs())
        .fold(0.0, f64::max);
    eprintln!("no_refill: level 2's stiffness departs from the desired by up to {fallen:.2} N m/rad");
    assert!(fallen > 1.0);
}

/// The Panda with the tip position, its orientation and the posture, held still at its start
/// with the orientation target away from the hand's, so that the middle level's spring is
/// stretched.
fn three_levels(tank_initial: f64) -> (Arc<RobotModel>, ControllerParams, Vec<f64>) {
    let s = shipped("panda_three_levels.ron");
    let mut p = s.variants[0].params.clone();
    p.primary.stiffness.variable = Profile::Zero;
    p.levels[0].rotational_stiffness.as_mut().unwrap().variable = Profile::Zero;
    p.null_space.stiffness.variable = Profile::Zero;
    p.levels[0].orientation = Some([2.9, 0.2, 0.1]);
    p.tank.initial = tank_initial;
    (s.model.clone(), p, s.q0.clone())
}

fn tank(c: &Controller) -> f64 {
    c.state().tank.total(c.tank_params())
}

/// 2εᵀΔKε of the middle level's internal orientation against its target, from the state alone.
fn rotational_energy(c: &Controller, rpy: [f64; 3], dk: f64) -> f64 {
    let s = &c.state().level_state;
    let r_hat = UnitQuaternion::from_quaternion(passive_impedance::nalgebra::Quaternion::new(s[0], s[1], s[2], s[3]));
    let target = UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]);
    let e = target.inverse() * r_hat;
    2.0 * dk * e.imag().norm_squared()
}

#[test]
fn a_raise_of_a_middle_level_is_paid_by_the_tank_and_an_empty_tank_refuses_it() {
    let (model, p, q0) = three_levels(20.0);
    let n = q0.len();
    let qd = vec![0.0; n];
    let dt = 1e-3;
    let mut commanded = Controller::new(model.clone(), p.clone(), &q0).unwrap();
    let mut reference = Controller::new(model.clone(), p.clone(), &q0).unwrap();
    assert_eq!(commanded.level_count(), 3);
    for k in 0..3 {
        commanded.step(k as f64 * dt, &q0, &qd, dt).unwrap();
        reference.step(k as f64 * dt, &q0, &qd, dt).unwrap();
    }
    let rpy = p.levels[0].orientation.unwrap();
    let added = rotational_energy(&commanded, rpy, 40.0);
    assert!(added > 0.05, "the orientation spring is stretched: {added} J");
    commanded
        .set_stiffness(2, StiffnessCommand::Rotational(Matrix3::identity() * 60.0))
        .unwrap();
    let d_cmd = commanded.step(3.0 * dt, &q0, &qd, dt).unwrap().clone();
    let d_ref = reference.step(3.0 * dt, &q0, &qd, dt).unwrap().clone();
    let debit = tank(&reference) - tank(&commanded);
    eprintln!("a raise of 40 N m/rad stores {added:.6} J; the tank paid {debit:.6} J");
    assert!((debit - added).abs() < 1e-9, "debited {debit} J for {added} J");
    assert!((d_cmd.total_energy - d_ref.total_energy).abs() < 1e-9);
    assert_eq!(d_cmd.levels[1].stiffness, 60.0);
    // Level numbers are checked: the posture takes joint stiffness only, levels count from 1.
    assert!(
        commanded
            .set_stiffness(3, StiffnessCommand::Rotational(Matrix3::identity()))
            .is_err()
    );
    assert!(commanded.set_stiffness(2, StiffnessCommand::Joint(vec![1.0; n])).is_err());
    assert!(commanded.set_stiffness(0, StiffnessCommand::Translational(vec![1.0; 3])).is_err());
    assert!(commanded.set_stiffness(4, StiffnessCommand::Joint(vec![1.0; n])).is_err());
    assert!(commanded.set_stiffness(2, StiffnessCommand::Translational(vec![1.0; 3])).is_err());

    // An empty tank: the applied stiffness stays, the log shows the command, S_o never rises.
    let (model, mut p, q0) = three_levels(0.0);
    p.tank.initial = p.tank.s_min;
    let mut c = Controller::new(model, p, &q0).unwrap();
    let mut last = c.step(0.0, &q0, &qd, dt).unwrap().total_energy;
    c.set_stiffness(2, StiffnessCommand::Rotational(Matrix3::identity() * 200.0))
        .unwrap();
    for k in 1..50 {
        let d = c.step(k as f64 * dt, &q0, &qd, dt).unwrap();
        assert_eq!(d.levels[1].stiffness, 20.0, "followed without payment at step {k}");
        assert_eq!(d.levels[1].stiffness_desired, 200.0);
        assert!(d.total_energy <= last + 1e-12, "S_o rose at step {k}");
        last = d.total_energy;
    }
}

/// The hierarchy with the rest of the controller: torque limits settled in the tank, the
/// momentum observer, and a primary target that moves (a scripted circle), on rapier under the
/// push scene's pushes and commands. Strict priority still holds for the law's level torques,
/// and the controller's part of S_o − W_ext still never rises.
#[test]
fn levels_with_limits_the_observer_and_a_moving_target_stay_prioritised_and_passive() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let src = std::fs::read_to_string(root.join("scenes/panda_three_levels_push.ron")).unwrap();
    let anchor = "        tank: (s_min: 0.1, band: 0.4, s_max: 40.0, initial: 5.0, kappa: (0.8, 0.8)),";
    assert!(src.contains(anchor));
    let text = src
        .replace(
            anchor,
            &format!("{anchor}\n        limits: (effort: Uniform(30.0), rate: Uniform(2000.0), settle: true),\n        observer_gain: 200.0,"),
        )
        .replace(
            "            damping: Isotropic(40.0),\n        ),\n        levels:",
            "            damping: Isotropic(40.0),\n            trajectory: Circle(center: (0.385447, 0.0, 0.520014), radius: 0.05, normal: (0.0, 0.0, 1.0), period: 2.0, ramp: 0.5),\n        ),\n        levels:",
        );
    assert!(text.contains("Circle(") && text.contains("observer_gain"), "the edits applied");
    let scene = Scene::load_str(&text, &root.join("scenes/combined.ron")).unwrap();
    let run = simulate(&scene).unwrap();
    let on = run.variant("tank").unwrap();
    let s = &on.summary;
    eprintln!(
        "limits, observer, circle: controller's part {:.2e} J, limited {:?}, levels {:?}",
        s.max_controller_residual_window,
        s.limited_fraction,
        s.levels.iter().map(|l| l.min_conditioning).collect::<Vec<_>>()
    );
    assert!(s.max_controller_residual_window <= 1e-9 + s.unpaid_energy);
    assert!(s.limited_fraction.unwrap() > 0.0, "the limits were active");
    let tasks = tasks(&scene.model, &scene.variants[0].params);
    let worst = on
        .samples
        .iter()
        .step_by(10)
        .map(|x| priority_violation(&scene.model, &tasks, 3, x.q.as_slice(), |k| x.control.levels[k - 1].torque.clone()))
        .fold(0.0, f64::max);
    eprintln!("worst relative ‖J^A_k M⁻¹ τ_k‖ {worst:.1e}");
    assert!(worst < 1e-12);
}

/// An algorithmic singularity (`hierarchy.md`): with the tip held, a one-row level asks the
/// wrist (`panda_link6`) to rise 1 m above the tip, which only the tip's own motion could give.
/// The wrist climbs to the top of what the tip leaves it, the level's projected Jacobian
/// shrinks, and its Λ̄ is damped as it does (measured against the unprojected JM⁻¹Jᵀ, which a
/// one-row level's own eigenvalue spread cannot show): the run stays finite, the torques
/// bounded, the books closed.
#[test]
fn a_level_asking_for_what_only_a_higher_one_can_do_is_damped() {
    let s = shipped("panda_three_levels.ron");
    let mut p = s.variants[0].params.clone();
    p.levels = vec![TaskLevel {
        frame: Some("panda_link6".into()),
        coordinates: vec![Coordinate::Z],
        target: vec![1.5],
        orientation: None,
        stiffness: Some(Stiffness::constant(300.0)),
        damping: Some(Gain::Isotropic(20.0)),
        rotational_stiffness: None,
        rotational_damping: None,
        drift_gain: 5.0,
    }];
    let c = Controller::new(s.model.clone(), p, &s.q0).unwrap();
    let mut sim = ReferenceSimulator::new(c, &s.q0, &s.qd0).unwrap();
    let (mut min_cond, mut max_tau, mut residual) = (f64::INFINITY, 0.0f64, Vec::new());
    for _ in 0..3000 {
        let x = sim.step(1e-3).unwrap();
        min_cond = min_cond.min(x.control.levels[2].conditioning);
        max_tau = max_tau.max(x.control.law_torque.amax());
        residual.push(x.ledger.energy_residual);
    }
    let (made, step) = rises(&residual);
    eprintln!(
        "conflicting wrist level: conditioning of J^A_3 down to {min_cond:.2e}, |τ| ≤ {max_tau:.1} N m, made {made:.1e} J ({step:.1e} J per step)"
    );
    assert!(min_cond < 0.05, "the conflict drove the stack towards rank loss: {min_cond}");
    assert!(max_tau < 500.0, "{max_tau} N m");
    assert!(step <= 1e-9 && made <= 1e-9 * 3000.0);
}
