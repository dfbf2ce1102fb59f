//! Targets faster than the reference engine's step, and kinked ones (piecewise-linear
//! waypoints, whose velocity jumps inside a step): the integration error itself would make
//! energy there. With the tank on, the reference engine refines such steps and debits what
//! a step of dt/64 still makes, so S_o never rises from one step to the next by more than the
//! energy the tank could not pay (plus 1e-9 J) — for random zigzags and circles on both levels,
//! 4R and Panda (proptest). With the tank off the same runs make energy.

mod common;
use passive_impedance::ReferenceSimulator;
use passive_impedance::RobotModel;
use passive_impedance::prelude::*;
use proptest::prelude::*;
use std::sync::Arc;

#[derive(Debug, Clone)]
struct Fast {
    panda: bool,
    linear: bool,
    circle: bool,
    /// Zigzag segment or circle period [s], amplitude or radius [m], null-space zigzag [rad].
    segment: f64,
    amplitude: f64,
    null_amplitude: f64,
    kappa: f64,
}

fn fast() -> impl Strategy<Value = Fast> {
    (
        any::<bool>(),
        any::<bool>(),
        any::<bool>(),
        0.002f64..0.05,
        0.01f64..0.08,
        0.0f64..0.3,
        0.0f64..0.8,
    )
        .prop_map(|(panda, linear, circle, segment, amplitude, null_amplitude, kappa)| Fast {
            panda,
            linear,
            circle,
            segment,
            amplitude,
            null_amplitude,
            kappa,
        })
}

fn params(c: &Fast, model: &RobotModel, q0: &[f64], tank_on: bool) -> ControllerParams {
    let mut data = passive_impedance::Data::new(model);
    passive_impedance::dynamics::forward_kinematics(model, &mut data, q0, None).unwrap();
    let p = data.tip_placement().translation.vector;
    let (r, pi, y) = data.tip_placement().rotation.euler_angles();
    let coords = if c.panda {
        vec![
            Coordinate::X,
            Coordinate::Y,
            Coordinate::Z,
            Coordinate::RX,
            Coordinate::RY,
            Coordinate::RZ,
        ]
    } else {
        vec![Coordinate::X, Coordinate::Y]
    };
    let pos = |dy: f64| -> Vec<f64> { if c.panda { vec![p.x, p.y + dy, p.z] } else { vec![p.x, p.y + dy] } };
    let interpolation = if c.linear {
        Interpolation::Linear
    } else {
        Interpolation::MinimumJerk
    };
    let trajectory = if c.circle {
        let z = if c.panda { p.z } else { 0.0 };
        Trajectory::Circle {
            center: [p.x, p.y - c.amplitude, z],
            radius: c.amplitude,
            normal: [0.0, 0.0, 1.0],
            period: c.segment.max(1e-3),
            phase: std::f64::consts::FRAC_PI_2,
            start: 0.05,
            ramp: 0.0,
        }
    } else {
        let points = (0..(0.3 / c.segment) as usize)
            .map(|k| Waypoint {
                t: 0.05 + k as f64 * c.segment,
                position: pos(if k % 2 == 0 { -c.amplitude } else { c.amplitude }),
                rpy: c.panda.then_some([r + if k % 2 == 0 { 0.2 } else { -0.2 }, pi, y]),
            })
            .collect();
        Trajectory::Waypoints { interpolation, points }
    };
    let null_points = (0..(0.3 / c.segment) as usize)
        .map(|k| JointWaypoint {
            t: 0.05 + k as f64 * c.segment,
            q: q0
                .iter()
                .map(|x| x + if k % 2 == 0 { c.null_amplitude } else { -c.null_amplitude })
                .collect(),
        })
        .collect();
    ControllerParams {
        primary: PrimaryTask {
            coordinates: coords,
            target: pos(0.0),
            orientation: c.panda.then_some([r, pi, y]),
            stiffness: Stiffness::varying(
                400.0,
                Profile::Sinusoid {
                    amplitude: 100.0,
                    omega: 5.0,
                    phase: 0.0,
                },
            ),
            damping: Gain::Isotropic(if c.panda { 30.0 } else { 5.0 }),
            rotational_stiffness: c.panda.then(|| Stiffness::constant(30.0)),
            rotational_damping: c.panda.then_some(Gain::Isotropic(0.5)),
            trajectory: Some(trajectory),
            ..Default::default()
        },
        null_space: NullSpaceTask {
            target: q0.to_vec(),
            stiffness: Stiffness::constant(10.0),
            damping: Gain::Isotropic(0.5),
            drift_gain: 5.0,
            trajectory: Some(JointTrajectory::Waypoints {
                interpolation,
                points: null_points,
            }),
            ..Default::default()
        },
        tank: TankParams {
            enabled: tank_on,
            initial: 3.0,
            kappa: [c.kappa; 2],
            ..Default::default()
        },
        ..Default::default()
    }
}

/// (largest step rise of S_o less that step's unpaid energy, the run's unpaid energy, energy
/// made over any interval) over 0.35 s of 1 ms steps.
fn run(c: &Fast, tank_on: bool) -> (f64, f64, f64) {
    let (model, q0): (RobotModel, Vec<f64>) = if c.panda {
        (common::panda(), vec![0.0, -0.5, 0.0, -2.1, 0.0, 1.6, 0.8])
    } else {
        (RobotModel::planar_4r(), vec![2.36, -1.57, -0.79, -0.79])
    };
    let p = params(c, &model, &q0, tank_on);
    let controller = Controller::new(Arc::new(model), p, &q0).unwrap();
    let mut sim = ReferenceSimulator::new(controller, &q0, &vec![0.0; q0.len()]).unwrap();
    let (mut prev, mut worst) = (None::<(f64, f64)>, f64::NEG_INFINITY);
    let mut residual = Vec::new();
    for _ in 0..350 {
        let s = sim.step(1e-3).unwrap();
        let (e, unpaid) = (s.control.total_energy, s.control.unpaid_energy);
        if let Some((e0, u0)) = prev {
            worst = worst.max(e - e0 - (unpaid - u0));
        }
        prev = Some((e, unpaid));
        residual.push(e - unpaid);
    }
    (worst, prev.unwrap().1, passive_impedance::max_rise(residual))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, failure_persistence: None, ..ProptestConfig::default() })]
    #[test]
    fn fast_and_kinked_targets_do_not_make_energy(c in fast()) {
        let (step, _unpaid, made) = run(&c, true);
        prop_assert!(step <= 1e-9, "S_o rose by {step:.3e} J in one step beyond the unpaid energy: {c:?}");
        prop_assert!(made <= 1e-9, "S_o − unpaid rose by {made:.3e} J over an interval: {c:?}");
    }
}

/// The same fast targets with the tank off make energy (the check is not vacuous).
#[test]
fn with_the_tank_off_fast_targets_make_energy() {
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let mut makes = 0;
    for _ in 0..8 {
        use proptest::strategy::ValueTree;
        let c = fast().new_tree(&mut runner).unwrap().current();
        let (_, _, made) = run(&c, false);
        makes += (made > 1e-3) as usize;
    }
    assert!(makes >= 6, "only {makes} of 8 tank-off runs made energy");
}
