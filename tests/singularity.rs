//! At and near the singular configuration of the 4R arm (stretched straight, J₁ of rank 1)
//! the torque stays finite and S_o still never increases.

use passive_impedance::ReferenceSimulator;
use passive_impedance::RobotModel;
use passive_impedance::prelude::*;
use std::sync::Arc;

fn params(target: [f64; 2], k1: Profile) -> ControllerParams {
    ControllerParams {
        primary: PrimaryTask {
            coordinates: vec![Coordinate::X, Coordinate::Y],
            target: target.to_vec(),
            stiffness: Stiffness::varying(100.0, k1),
            damping: Gain::Isotropic(5.0),
            ..Default::default()
        },
        null_space: NullSpaceTask {
            target: vec![0.3, -0.2, 0.1, 0.0],
            stiffness: Stiffness::constant(20.0),
            damping: Gain::Isotropic(1.0),
            drift_gain: 5.0,
            ..Default::default()
        },
        tank: TankParams {
            initial: 5.0,
            ..Default::default()
        },
        singularity: Default::default(),
        ..Default::default()
    }
}

/// Runs 2 s and returns (max |τ|, max S_o step increase, min task conditioning).
fn run(q0: [f64; 4], target: [f64; 2]) -> (f64, f64, f64) {
    let model = Arc::new(RobotModel::planar_4r());
    let c = Controller::new(
        model,
        params(
            target,
            Profile::Sinusoid {
                amplitude: 10.0,
                omega: 5.0,
                phase: 0.0,
            },
        ),
        &q0,
    )
    .unwrap();
    let mut sim = ReferenceSimulator::new(c, &q0, &[0.0; 4]).unwrap();
    let (mut max_tau, mut max_inc, mut min_w) = (0.0f64, f64::NEG_INFINITY, 1.0f64);
    let mut prev = None;
    for _ in 0..2000 {
        let d = sim.step(1e-3).unwrap().control.clone();
        assert!(d.torque.iter().all(|t| t.is_finite()), "torque not finite at t = {}", d.t);
        max_tau = max_tau.max(d.torque.abs().max());
        min_w = min_w.min(d.task_conditioning);
        if let Some(p) = prev {
            max_inc = f64::max(max_inc, d.total_energy - p);
        }
        prev = Some(d.total_energy);
        let tp = sim.controller().tank_params();
        let s = sim.controller().state().tank.energy[0];
        assert!(s >= tp.s_min && s <= tp.s_max);
    }
    (max_tau, max_inc, min_w)
}

#[test]
fn pulled_straight_towards_an_unreachable_target() {
    // Starting stretched, pulled further out along the arm: the arm stays at the singularity.
    let (tau, inc, w) = run([0.0; 4], [2.5, 0.0]);
    eprintln!("unreachable: max |τ| = {tau:.3} N m, max S_o step increase {inc:.2e} J, min conditioning {w:.2e}");
    assert!(w < 1e-3, "the run did not sit at the singularity (w = {w})");
    assert!(tau < 200.0, "torque {tau} N m");
    assert!(inc <= 1e-8, "S_o increased by {inc}");
}

#[test]
fn starting_exactly_singular_and_leaving() {
    let (tau, inc, w) = run([0.0; 4], [1.2, 0.8]);
    eprintln!("leaving: max |τ| = {tau:.3} N m, max S_o step increase {inc:.2e} J, min conditioning {w:.2e}");
    assert!(w < 1e-6);
    assert!(tau < 200.0);
    assert!(inc <= 1e-8, "S_o increased by {inc}");
}

#[test]
fn passing_near_the_singularity() {
    let (tau, inc, w) = run([0.02, -0.01, 0.01, 0.0], [1.95, 0.1]);
    eprintln!("near: max |τ| = {tau:.3} N m, max S_o step increase {inc:.2e} J, min conditioning {w:.2e}");
    assert!(tau < 200.0);
    assert!(inc <= 1e-8, "S_o increased by {inc}");
}
