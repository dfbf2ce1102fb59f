//! The controller on the 7-DOF Panda (reference simulator), and the sampled controller's
//! discrete-time tank guarantee.

mod common;
use passive_impedance::Scene;
use passive_impedance::prelude::*;
use passive_impedance::simulate;
use std::path::Path;
use std::sync::Arc;

#[test]
fn panda_primary_error_converges_and_s_o_never_increases() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/panda_variable_stiffness.ron");
    let loaded = Scene::load(&path).unwrap();
    let tank = loaded.variants[0].params.tank.clone();
    let run = simulate(&loaded).unwrap();
    for log in &run.logs {
        let e0 = log.samples[0].control.primary_error;
        let e_end = log.samples.last().unwrap().control.primary_error;
        assert!(e0 > 0.05, "the scene should start away from the target ({e0} m)");
        assert!(e_end < 1e-4 * e0, "{}: primary error {e0:.3} → {e_end:.3e} m", log.name);
        // The null-space target conflicts with the primary task: its error cannot vanish.
        assert!(log.samples.last().unwrap().control.null_error > 0.1);
        // The stiffness varies on both levels.
        assert!(log.summary.max_primary_stiffness_departure < 1e-9 || log.name == "no_refill");
        let k2 = log.samples.last().unwrap().control.null_stiffness_desired;
        assert!((k2 - 20.0).abs() < 1e-12, "null stiffness should end at 10 + 10");
        for w in log.samples.windows(2) {
            let inc = w[1].control.total_energy - w[0].control.total_energy;
            assert!(inc <= 1e-8, "{}: S_o rose by {inc:.3e} J at t = {}", log.name, w[1].t());
        }
        for r in &log.samples {
            let e = r.control.tank_energy;
            let per_tank = if log.name == "per_level" { e / 2.0 } else { e };
            assert!(per_tank >= tank.s_min - 1e-12 && e <= 2.0 * tank.s_max);
        }
        eprintln!(
            "{}: e1 {e0:.3} → {e_end:.2e} m, min tank {:.3} J",
            log.name, log.summary.min_tank_energy
        );
    }
}

/// Drives the sampled controller along a fast, arbitrary joint trajectory that keeps the
/// springs working against the motion: the tank must stay in [S_min, S_max] exactly every step.
#[test]
fn sampled_controller_keeps_the_tank_in_range_exactly() {
    for layout in [TankLayout::Shared, TankLayout::PerLevel] {
        for (initial, kappa) in [(0.6, 0.0), (39.9, 1.0)] {
            let model = Arc::new(passive_impedance::RobotModel::planar_4r());
            let p = ControllerParams {
                primary: PrimaryTask {
                    coordinates: vec![Coordinate::X, Coordinate::Y],
                    target: vec![0.6, 0.7],
                    stiffness: Stiffness::varying(
                        100.0,
                        Profile::Sinusoid {
                            amplitude: 50.0,
                            omega: 20.0,
                            phase: 0.0,
                        },
                    ),
                    damping: Gain::Isotropic(5.0),
                    ..Default::default()
                },
                null_space: NullSpaceTask {
                    target: vec![1.5, 0.0, 0.0, 0.0],
                    stiffness: Stiffness::varying(
                        20.0,
                        Profile::Sinusoid {
                            amplitude: 15.0,
                            omega: 13.0,
                            phase: 0.0,
                        },
                    ),
                    damping: Gain::Isotropic(1.0),
                    drift_gain: 5.0,
                    ..Default::default()
                },
                tank: TankParams {
                    initial,
                    kappa: [kappa; 2],
                    layout,
                    ..Default::default()
                },
                singularity: Default::default(),
                ..Default::default()
            };
            let q = |t: f64| {
                [
                    2.3 + 0.5 * (3.0 * t).sin(),
                    -1.5 + 0.7 * (5.0 * t).cos(),
                    -0.8 + 0.4 * (7.0 * t).sin(),
                    -0.8,
                ]
            };
            let qd = |t: f64| [1.5 * (3.0 * t).cos(), -3.5 * (5.0 * t).sin(), 2.8 * (7.0 * t).cos(), 0.0];
            let mut c = Controller::new(model, p, &q(0.0)).unwrap();
            let (mut below, mut above) = (0, 0);
            let tp = c.tank_params().clone();
            let mut touched = false;
            for k in 0..3000 {
                let t = k as f64 * 1e-3;
                c.step(t, &q(t), &qd(t), 1e-3).unwrap();
                for i in 0..tp.count() {
                    let s = c.state().tank.energy[i];
                    below += (s < tp.s_min) as usize;
                    above += (s > tp.s_max) as usize;
                    touched |= s < tp.s_min + 1e-3 || s > tp.s_max - 1e-3;
                }
            }
            assert_eq!((below, above), (0, 0), "{layout:?}, initial {initial}: tank left [S_min, S_max]");
            assert!(
                touched,
                "{layout:?}, initial {initial}: the run never reached a bound, the test shows nothing"
            );
        }
    }
}

#[test]
fn controller_rejects_bad_input_without_panicking() {
    let model = Arc::new(passive_impedance::RobotModel::planar_4r());
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper_experiment_1.ron")).unwrap();
    let loaded = Scene::load_str(&text, Path::new("scenes/paper_experiment_1.ron")).unwrap();
    let params = loaded.variants[1].params.clone();
    let mut c = Controller::new(model.clone(), params.clone(), &loaded.q0).unwrap();
    assert!(matches!(c.step(0.0, &[0.0; 3], &[0.0; 4], 1e-3), Err(ControlError::Length { .. })));
    assert!(matches!(
        c.step(0.0, &[0.0, f64::NAN, 0.0, 0.0], &[0.0; 4], 1e-3),
        Err(ControlError::NotFinite { .. })
    ));
    assert!(matches!(
        c.step(0.0, &loaded.q0, &[0.0; 4], 0.0),
        Err(ControlError::TimeStep { .. })
    ));
    assert!(Controller::new(model, params, &[0.0; 2]).is_err());
}
