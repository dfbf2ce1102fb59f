//! Random full-pose tasks with moving targets on both levels, on the reference engine: shared by
//! `tests/full_pose.rs` (the power balance) and `examples/full_pose_figure.rs` (its figure).
#![allow(dead_code)]

use nalgebra::{UnitQuaternion, Vector3};
use passive_impedance::ReferenceSimulator;
use passive_impedance::RobotModel;
use passive_impedance::prelude::*;
use proptest::prelude::*;
use std::path::Path;
use std::sync::Arc;

pub fn panda() -> RobotModel {
    let urdf = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/panda_arm.urdf");
    RobotModel::from_urdf_file(urdf, "panda_hand_tcp").unwrap()
}

/// A random full-pose task with moving targets on both levels.
#[derive(Debug, Clone)]
pub struct Case {
    pub panda: bool,
    pub target_frame: bool,
    pub offsets: Vec<f64>,
    pub k_rot: [f64; 3],
    pub k_rot_amp: f64,
    pub omega: f64,
    pub tank0: f64,
    pub kappa: f64,
}

pub fn case() -> impl Strategy<Value = Case> {
    (
        any::<bool>(),
        any::<bool>(),
        prop::collection::vec(-1.0f64..1.0, 12),
        prop::array::uniform3(10.0f64..40.0),
        0.0f64..0.9,
        1.0f64..8.0,
        0.3f64..6.0,
        0.0f64..0.8,
    )
        .prop_map(|(panda, target_frame, offsets, k_rot, amp, omega, tank0, kappa)| Case {
            panda,
            target_frame,
            offsets,
            k_rot,
            k_rot_amp: amp * k_rot.iter().cloned().fold(f64::INFINITY, f64::min),
            omega,
            tank0,
            kappa,
        })
}

pub fn params_for(c: &Case, model: &RobotModel, q0: &[f64], tank_on: bool) -> ControllerParams {
    let o = &c.offsets;
    let mut data = passive_impedance::Data::new(model);
    passive_impedance::dynamics::forward_kinematics(model, &mut data, q0, None).unwrap();
    let (p, r) = (data.tip_placement().translation.vector, data.tip_placement().rotation);
    let (coords, frame) = if c.panda {
        (
            vec![
                Coordinate::X,
                Coordinate::Y,
                Coordinate::Z,
                Coordinate::RX,
                Coordinate::RY,
                Coordinate::RZ,
            ],
            if c.target_frame { TaskFrame::Target } else { TaskFrame::World },
        )
    } else {
        (vec![Coordinate::X, Coordinate::Y, Coordinate::RZ], TaskFrame::World)
    };
    let pos = |k: usize| -> Vec<f64> {
        let v = p + Vector3::new(o[k], o[k + 1], if c.panda { o[k + 2] } else { 0.0 }) * 0.06;
        if c.panda { v.as_slice().to_vec() } else { vec![v.x, v.y] }
    };
    let rpy = |k: usize| -> [f64; 3] {
        let turn = if c.panda {
            Vector3::new(o[k], o[k + 1], o[k + 2]) * 0.4
        } else {
            Vector3::new(0.0, 0.0, o[k]) * 0.4
        };
        let (a, b, g) = (UnitQuaternion::from_scaled_axis(turn) * r).euler_angles();
        [a, b, g]
    };
    let waypoint = |t: f64, k: usize| Waypoint {
        t,
        position: pos(k),
        rpy: Some(rpy(k + 3)),
    };
    let qt = |k: f64| -> Vec<f64> { q0.iter().enumerate().map(|(i, x)| x + 0.2 * k * o[(i + 5) % 12]).collect() };
    ControllerParams {
        primary: PrimaryTask {
            coordinates: coords,
            frame,
            target: pos(0),
            orientation: Some(rpy(3)),
            stiffness: Stiffness::varying(
                300.0,
                Profile::Sinusoid {
                    amplitude: 100.0,
                    omega: c.omega,
                    phase: 0.0,
                },
            ),
            damping: Gain::Isotropic(if c.panda { 30.0 } else { 5.0 }),
            rotational_stiffness: Some(Stiffness {
                constant: Gain::Diagonal(c.k_rot.to_vec()),
                variable: Profile::Sinusoid {
                    amplitude: c.k_rot_amp,
                    omega: c.omega + 1.0,
                    phase: 0.3,
                },
                weights: None,
            }),
            rotational_damping: Some(Gain::Isotropic(if c.panda { 0.5 } else { 0.1 })),
            trajectory: Some(Trajectory::Waypoints {
                interpolation: Interpolation::MinimumJerk,
                points: vec![waypoint(0.0, 0), waypoint(0.15, 6), waypoint(0.3, 3)],
            }),
            target_gain: 5.0,
        },
        null_space: NullSpaceTask {
            target: q0.to_vec(),
            stiffness: Stiffness::varying(
                10.0,
                Profile::Sinusoid {
                    amplitude: 5.0,
                    omega: 3.0,
                    phase: 0.0,
                },
            ),
            damping: Gain::Isotropic(if c.panda { 0.5 } else { 0.3 }),
            drift_gain: 5.0,
            trajectory: Some(JointTrajectory::Waypoints {
                interpolation: Interpolation::MinimumJerk,
                points: vec![JointWaypoint { t: 0.0, q: qt(0.0) }, JointWaypoint { t: 0.3, q: qt(1.0) }],
            }),
            target_gain: 5.0,
        },
        tank: TankParams {
            enabled: tank_on,
            initial: c.tank0,
            kappa: [c.kappa; 2],
            ..Default::default()
        },
        singularity: Default::default(),
        ..Default::default()
    }
}

/// S_o after each of `steps` RK4 steps of 1 ms.
pub fn storage_series(c: &Case, tank_on: bool, steps: usize) -> Vec<f64> {
    let (model, q0): (RobotModel, Vec<f64>) = if c.panda {
        (panda(), vec![0.0, -0.5, 0.0, -2.1, 0.0, 1.6, 0.8])
    } else {
        (RobotModel::planar_4r(), vec![2.36, -1.57, -0.79, -0.79])
    };
    let params = params_for(c, &model, &q0, tank_on);
    let model = Arc::new(model);
    let controller = Controller::new(model.clone(), params, &q0).unwrap();
    let mut sim = ReferenceSimulator::new(controller, &q0, &vec![0.0; q0.len()]).unwrap();
    let mut total = Vec::with_capacity(steps);
    for _ in 0..steps {
        total.push(sim.step(1e-3).unwrap().control.total_energy);
    }
    total
}

/// The `count` cases of proptest's deterministic runner, in order.
pub fn deterministic_cases(count: usize) -> Vec<Case> {
    use proptest::strategy::ValueTree;
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    (0..count).map(|_| case().new_tree(&mut runner).unwrap().current()).collect()
}
