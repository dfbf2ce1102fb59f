//! Full-pose compliance and moving targets, both paid for by the tank: the rotational spring
//! against finite differences of its potential and through 180°, the power balance on the
//! reference engine for random full-pose tasks with varying rotational stiffness and random
//! moving targets (Panda and 4R), what the tank-off variant makes, and the shipped scenes
//! tracking_circle.ron and panda_pose_push.ron.

mod common;
use common::full_pose_cases::*;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use passive_impedance::Scene;
use passive_impedance::max_rise;
use passive_impedance::prelude::*;
use passive_impedance::simulate;
use passive_impedance::{error_quaternion, orientation_spring as spring};
use proptest::prelude::*;
use std::sync::Arc;

fn potential(target: &UnitQuaternion<f64>, tip: &UnitQuaternion<f64>, k: &Matrix3<f64>) -> f64 {
    let (eta, eps) = error_quaternion(target, tip);
    spring(eta, &eps, k).0
}

/// The moment is minus the gradient of the potential: turning the tip by δ about world axis i
/// changes V by −δ m_i (m = R_d μ, world).
#[test]
fn the_moment_is_the_gradient_of_the_potential() {
    let mut worst: f64 = 0.0;
    for (seed, angle) in [(1u64, 0.3), (2, 1.4), (3, 2.6), (4, 3.1)] {
        let r = |k: u64| ((seed * 2654435761 + k * 40503) % 1000) as f64 / 1000.0 - 0.5;
        let a = Matrix3::from_fn(|i, j| r(3 * i as u64 + j as u64 + 1));
        let k = a * a.transpose() * 40.0 + Matrix3::identity() * 5.0; // a full SPD stiffness
        let target = UnitQuaternion::from_euler_angles(r(20), r(21), r(22));
        let axis = nalgebra::Unit::new_normalize(Vector3::new(r(30), r(31), r(32) + 0.7));
        let tip = UnitQuaternion::from_axis_angle(&axis, angle) * target;
        let (eta, eps) = error_quaternion(&target, &tip);
        let m = target * spring(eta, &eps, &k).1;
        let h = 1e-6;
        for i in 0..3 {
            let e = Vector3::ith(i, h);
            let fd = -(potential(&target, &(UnitQuaternion::from_scaled_axis(e) * tip), &k)
                - potential(&target, &(UnitQuaternion::from_scaled_axis(-e) * tip), &k))
                / (2.0 * h);
            worst = worst.max((fd - m[i]).abs());
            assert!(
                (fd - m[i]).abs() < 1e-7 * (1.0 + m.norm()),
                "θ = {angle}: axis {i}: finite difference {fd}, moment {}",
                m[i]
            );
        }
    }
    eprintln!("moment against finite differences of the potential: largest difference {worst:.2e} N m");
}

/// A Panda full-pose controller at rest, its target turned about a fixed axis through 180°:
/// the error quaternion changes sign there, the torque does not jump.
#[test]
fn the_torque_is_continuous_through_180_degrees() {
    let model = Arc::new(common::panda());
    let q0 = [0.0, -0.5, 0.0, -2.1, 0.0, 1.6, 0.8];
    let mut data = passive_impedance::Data::new(&model);
    passive_impedance::dynamics::forward_kinematics(&model, &mut data, &q0, None).unwrap();
    let tip = data.tip_placement();
    let torque_at = |theta: f64| {
        let axis = Vector3::new(0.3, -0.5, 0.8).normalize();
        let target = UnitQuaternion::from_scaled_axis(axis * theta) * tip.rotation;
        let (r, p, y) = target.euler_angles();
        let params = ControllerParams {
            primary: PrimaryTask {
                coordinates: vec![
                    Coordinate::X,
                    Coordinate::Y,
                    Coordinate::Z,
                    Coordinate::RX,
                    Coordinate::RY,
                    Coordinate::RZ,
                ],
                target: tip.translation.vector.as_slice().to_vec(),
                orientation: Some([r, p, y]),
                rotational_stiffness: Some(Stiffness::constant(30.0)),
                rotational_damping: Some(Gain::Isotropic(1.0)),
                ..Default::default()
            },
            null_space: NullSpaceTask {
                target: q0.to_vec(),
                ..Default::default()
            },
            tank: TankParams::default(),
            singularity: Default::default(),
            ..Default::default()
        };
        let mut c = Controller::new(model.clone(), params, &q0).unwrap();
        let st = c.state().clone();
        c.evaluate(0.0, &q0, &[0.0; 7], &st, FlowScales::ONE).unwrap().torque.clone()
    };
    let pi = std::f64::consts::PI;
    let jump = |d: f64| (torque_at(pi - d) - torque_at(pi + d)).abs().max();
    let (j3, j5) = (jump(1e-3), jump(1e-5));
    eprintln!("torque across 180°: |Δτ| = {j3:.2e} N m at ±1e-3 rad, {j5:.2e} N m at ±1e-5 rad");
    // A jump would stay; a continuous torque's difference shrinks with the angle.
    assert!(j5 < 1e-3 && j5 < 0.05 * j3.max(1e-12) + 1e-9, "{j3} {j5}");
}

/// The largest step increase of S_o and the largest rise over any interval, over `steps` RK4
/// steps of 1 ms.
fn run(c: &Case, tank_on: bool, steps: usize) -> (f64, f64) {
    let total = storage_series(c, tank_on, steps);
    let step_increase = total.windows(2).map(|w| w[1] - w[0]).fold(f64::NEG_INFINITY, f64::max);
    (step_increase, max_rise(total))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, failure_persistence: None, ..ProptestConfig::default() })]
    /// With the tank on, S_o never rises by more than 1e-9 J from one step to the next.
    #[test]
    fn full_pose_and_moving_targets_keep_s_o_from_rising(c in case()) {
        let (inc, _) = run(&c, true, 300);
        prop_assert!(inc <= 1e-9, "S_o rose by {inc:.3e} J in one step: {c:?}");
    }
}

/// The same tasks with the tank off make energy: the moving equilibria and the varying
/// stiffnesses are no longer paid for.
#[test]
fn with_the_tank_off_the_same_tasks_make_energy() {
    let mut made = Vec::new();
    for c in deterministic_cases(12) {
        let (_, rise_on) = run(&c, true, 300);
        let (_, rise_off) = run(&c, false, 300);
        made.push((rise_on, rise_off));
    }
    let makes = made.iter().filter(|(on, off)| *off > 1e-3 && *on < 1e-9).count();
    eprintln!("energy made over any interval (tank on, tank off): {made:?}");
    assert!(makes >= 9, "only {makes} of 12 tank-off runs made energy: {made:?}");
}

fn shipped(name: &str) -> passive_impedance::LoadedScene {
    Scene::load(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(name)).unwrap()
}

/// tracking_circle.ron: the tip tracks the circle while the tank can pay, the internal target
/// lags once it cannot, and in every tank-on variant the energy made over any interval is at
/// most the engine's own residual.
#[test]
fn tracking_circle_tracks_lags_and_stays_passive() {
    let run = simulate(&shipped("tracking_circle.ron")).unwrap();
    for v in ["refill", "no_refill"] {
        let s = &run.variant(v).unwrap().summary;
        eprintln!(
            "tracking_circle/{v}: made {:.2e} J, engine {:.2e} J, controller {:.1e} J",
            s.max_residual_window, s.max_engine_residual_window, s.max_controller_residual_window
        );
        assert!(s.max_residual_window <= s.max_engine_residual_window + 1e-9, "{v}");
        assert!(s.max_controller_residual_window <= 1e-9, "{v}");
    }
    let refill = &run.variant("refill").unwrap().samples;
    // On the circle (after its ramp), away from the pushes (and 0.5 s of recovery after each),
    // while the internal target keeps up with the commanded one (the tank pays).
    let pushed = |t: f64| (3.0..3.8).contains(&t) || (5.5..6.3).contains(&t);
    let paying: Vec<_> = refill
        .iter()
        .filter(|s| s.t() > 2.5 && !pushed(s.t()) && s.control.target_lag < 1e-3)
        .collect();
    let worst = paying.iter().map(|s| s.control.primary_error).fold(0.0, f64::max);
    eprintln!("tracking while the tank pays: error ≤ {worst:.4} m over {} periods", paying.len());
    assert!(paying.len() > 2000 && worst < 0.03);
    // The refill variant still runs dry once (the posture and the circle both draw on it): the
    // internal target then lags and catches up when the tank refills.
    let lag_refill = refill.iter().map(|s| s.control.target_lag).fold(0.0, f64::max);
    let last = refill.last().unwrap().control.target_lag;
    eprintln!("refill: lag up to {lag_refill:.3} m, {last:.1e} m at the end");
    assert!(lag_refill > 0.05 && last < 1e-3);
    let dry = &run.variant("no_refill").unwrap().samples;
    let lag_dry = dry.iter().map(|s| s.control.target_lag).fold(0.0, f64::max);
    eprintln!("without refill the internal target lags by up to {lag_dry:.3} m");
    assert!(lag_dry > 0.2);
    let off = &run.variant("tank_off").unwrap().summary;
    eprintln!("tank off: the controller makes {:.2} J", off.max_controller_residual_window);
    assert!(off.max_controller_residual_window > 1.0);
}

/// panda_pose_push.ron: the full pose is held under pushes; the tank-on variant makes nothing
/// beyond the engine's residual, the tank-off one makes energy.
#[test]
fn panda_pose_push_holds_the_pose_passively() {
    let run = simulate(&shipped("panda_pose_push.ron")).unwrap();
    let on = &run.variant("tank").unwrap();
    let s = &on.summary;
    assert!(s.max_residual_window <= s.max_engine_residual_window + 1e-9);
    let before_pushes = on.samples.iter().find(|x| x.t() >= 0.45).unwrap();
    assert!(
        before_pushes.control.orientation_error < 1e-3,
        "{}",
        before_pushes.control.orientation_error
    );
    let off = &run.variant("tank_off").unwrap().summary;
    eprintln!(
        "panda_pose_push: tank on makes {:.1e} J (engine {:.1e} J), tank off {:.3} J",
        s.max_residual_window, s.max_engine_residual_window, off.max_controller_residual_window
    );
    assert!(off.max_controller_residual_window > 0.1);
}
