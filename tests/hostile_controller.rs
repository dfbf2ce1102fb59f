//! A transactional controller: hostile samples (NaN, ±inf, 1e300, far beyond the joint limits
//! or the speed bound, wrong lengths, bad times and steps, singular configurations, absurd
//! controller states) interleaved with a benign trajectory. Every call the controller refuses
//! leaves it bit-identical (the benign steps equal those of the same trajectory run alone),
//! every `Ok` is finite, and the tank never holds NaN.

mod common;
use passive_impedance::RobotModel;
use passive_impedance::prelude::*;
use std::sync::Arc;

fn params(n: usize, m: usize) -> ControllerParams {
    let coords = [Coordinate::X, Coordinate::Y, Coordinate::Z];
    ControllerParams {
        primary: PrimaryTask {
            coordinates: coords[..m].to_vec(),
            target: vec![0.4; m],
            stiffness: Stiffness::varying(
                100.0,
                Profile::Sinusoid {
                    amplitude: 40.0,
                    omega: 9.0,
                    phase: 0.0,
                },
            ),
            damping: Gain::Isotropic(5.0),
            ..Default::default()
        },
        null_space: NullSpaceTask {
            target: vec![0.1; n],
            stiffness: Stiffness::varying(
                20.0,
                Profile::Sinusoid {
                    amplitude: 10.0,
                    omega: 7.0,
                    phase: 0.0,
                },
            ),
            damping: Gain::Isotropic(1.0),
            drift_gain: 5.0,
            ..Default::default()
        },
        tank: TankParams {
            initial: 0.6,
            kappa: [0.0; 2],
            ..Default::default()
        },
        singularity: Default::default(),
        ..Default::default()
    }
}

/// A smooth joint trajectory within the limits, fast enough to work the tank.
fn benign(model: &RobotModel, t: f64) -> (Vec<f64>, Vec<f64>) {
    let mut q = Vec::new();
    let mut qd = Vec::new();
    for (i, j) in model.joints().iter().enumerate() {
        let mid = if j.limits.lower.is_finite() {
            0.5 * (j.limits.lower + j.limits.upper)
        } else {
            0.0
        };
        let amp = if j.limits.lower.is_finite() {
            0.3 * (j.limits.upper - j.limits.lower).min(2.0)
        } else {
            0.6
        };
        let w = 2.0 + i as f64;
        q.push(mid + amp * (w * t).sin());
        qd.push(amp * w * (w * t).cos());
    }
    (q, qd)
}

/// A small deterministic generator.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() * n as f64) as usize % n
    }
}

const POISON: [f64; 8] = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e300, -1e300, 1e153, 5e3, -2e4];

/// One hostile call that the controller must refuse; returns the kind for the report.
fn refused_call(c: &mut Controller, model: &RobotModel, rng: &mut Lcg, t: f64) -> &'static str {
    let n = model.nq();
    let (mut q, mut qd) = benign(model, t);
    let (mut tt, mut dt) = (t, 1e-3);
    let kind = match rng.below(8) {
        0 => {
            q[rng.below(n)] = POISON[rng.below(POISON.len())];
            "q poisoned"
        }
        1 => {
            qd[rng.below(n)] = POISON[rng.below(POISON.len())];
            "qd poisoned"
        }
        2 => {
            let i = rng.below(n);
            let j = &model.joints()[i].limits;
            q[i] = if j.upper.is_finite() {
                j.upper + 1.5 + 10.0 * rng.next()
            } else {
                2e6
            };
            "q far beyond the limits"
        }
        3 => {
            qd[rng.below(n)] = 1.5e3 * if rng.next() < 0.5 { 1.0 } else { -1.0 };
            "qd beyond the speed bound"
        }
        4 => {
            if rng.next() < 0.5 {
                q.pop();
            } else {
                qd.push(0.0);
            }
            "wrong length"
        }
        5 => {
            dt = [0.0, -1e-3, f64::NAN, f64::INFINITY, 2.0][rng.below(5)];
            "bad dt"
        }
        6 => {
            tt = [f64::NAN, f64::INFINITY, -1e12][rng.below(3)];
            "bad t"
        }
        _ => {
            q[rng.below(n)] = f64::NAN;
            qd[rng.below(n)] = f64::INFINITY;
            "everything"
        }
    };
    let r = c.step(tt, &q, &qd, dt);
    assert!(
        r.is_err(),
        "{kind}: the controller accepted q = {q:?}, qd = {qd:?}, t = {tt}, dt = {dt}"
    );
    kind
}

/// One hostile evaluation, which may succeed: singular or extreme but admissible states, and
/// absurd controller states. An `Ok` must be finite; the controller's own state is not touched.
fn evaluation(c: &mut Controller, model: &RobotModel, rng: &mut Lcg, t: f64) {
    let n = model.nq();
    let (mut q, mut qd) = benign(model, t);
    let mut st = c.state().clone();
    match rng.below(4) {
        0 => {
            // Stretched straight (the 4R arm's singularity) or all joints at zero.
            q.iter_mut().for_each(|x| *x = 0.0);
        }
        1 => {
            qd.iter_mut().for_each(|x| *x = (rng.next() - 0.5) * 1.9e3);
        }
        2 => {
            st.null_state[rng.below(n)] = [1e300, -1e300, 1e153][rng.below(3)];
        }
        _ => {
            st.tank.energy[0] = [1e300, 1e-300, -5.0][rng.below(3)];
            st.unpaid_energy = 1e300;
        }
    }
    if let Ok(d) = c.evaluate(t, &q, &qd, &st, FlowScales::ONE) {
        assert!(
            d.torque.iter().all(|x| x.is_finite()),
            "Ok with a non-finite torque: {:?}",
            d.torque
        );
        assert!(d.first_non_finite().is_none());
    }
    // Absurd states are refused by set_state and change nothing.
    let mut bad = c.state().clone();
    bad.tank.energy[0] = f64::NAN;
    assert!(c.set_state(&bad).is_err());
}

fn run(model: RobotModel, m: usize, steps: usize, hostile_per_step: usize) -> (Vec<Diagnostics>, Vec<ControllerState>, usize) {
    let model = Arc::new(model);
    let (q0, _) = benign(&model, 0.0);
    let mut c = Controller::new(model.clone(), params(model.nq(), m), &q0).unwrap();
    let mut rng = Lcg(42);
    let mut hostile = 0;
    let (mut diags, mut states) = (Vec::new(), Vec::new());
    for k in 0..steps {
        let t = k as f64 * 1e-3;
        for _ in 0..hostile_per_step {
            if rng.next() < 0.7 {
                refused_call(&mut c, &model, &mut rng, t);
            } else {
                evaluation(&mut c, &model, &mut rng, t);
            }
            hostile += 1;
        }
        let (q, qd) = benign(&model, t);
        let d = c.step(t, &q, &qd, 1e-3).unwrap().clone();
        assert!(c.state().tank.energy.iter().all(|e| e.is_finite()));
        diags.push(d);
        states.push(c.state().clone());
    }
    (diags, states, hostile)
}

#[test]
fn hostile_samples_leave_the_benign_trajectory_bit_identical() {
    let mut total = 0;
    for (model, m) in [(RobotModel::planar_4r(), 2), (common::panda(), 3)] {
        let name = model.name().to_string();
        let (clean_d, clean_s, _) = run(model.clone(), m, 1000, 0);
        let (d, s, hostile) = run(model, m, 1000, 50);
        total += hostile;
        for k in 0..clean_d.len() {
            assert_eq!(d[k], clean_d[k], "{name}: step {k}'s record differs after hostile samples");
            assert_eq!(s[k], clean_s[k], "{name}: step {k}'s state differs after hostile samples");
        }
        // The trajectory worked the tank (the test would show little otherwise).
        let lo = clean_s.iter().map(|s| s.tank.energy[0]).fold(f64::INFINITY, f64::min);
        assert!(lo < 0.5, "{name}: the tank stayed at {lo} J or more");
    }
    assert!(total >= 100_000, "{total} hostile samples");
}
