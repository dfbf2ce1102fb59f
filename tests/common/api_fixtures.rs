//! What the hostile-API suite and the adversarial probe share: the 4R arm and its benign
//! controller, bit snapshots of a controller or an arm, and the checks on them.
#![allow(dead_code)]

use super::*;

/// The last lines of a child's stderr that say why it failed.
pub(crate) fn tail(stderr: &str) -> String {
    let lines: Vec<&str> = stderr
        .lines()
        .filter(|l| !l.starts_with("note: run with `RUST_BACKTRACE") && !l.trim().is_empty())
        .collect();
    let from = lines.len().saturating_sub(6);
    lines[from..].iter().map(|l| format!("    | {l}")).collect::<Vec<_>>().join("\n")
}

pub(crate) fn deg(x: f64) -> f64 {
    x.to_radians()
}

pub(crate) fn model4() -> Arc<RobotModel> {
    Arc::new(RobotModel::planar_4r())
}

pub(crate) fn q0() -> Vec<f64> {
    [135.0, -90.0, -45.0, -45.0].map(deg).to_vec()
}

/// push.ron's controller: both stiffnesses varying, a tank with refill.
pub(crate) fn params4() -> ControllerParams {
    ControllerParams {
        primary: PrimaryTask {
            coordinates: vec![Coordinate::X, Coordinate::Y],
            target: vec![0.6, 0.7],
            stiffness: Stiffness::varying(
                100.0,
                Profile::Sinusoid {
                    amplitude: 30.0,
                    omega: 5.0,
                    phase: 0.0,
                },
            ),
            damping: Gain::Isotropic(5.0),
            ..Default::default()
        },
        null_space: NullSpaceTask {
            target: vec![deg(90.0), 0.0, 0.0, 0.0],
            stiffness: Stiffness::varying(
                20.0,
                Profile::Sinusoid {
                    amplitude: 8.0,
                    omega: 3.0,
                    phase: 0.0,
                },
            ),
            damping: Gain::Isotropic(1.0),
            drift_gain: 5.0,
            ..Default::default()
        },
        tank: TankParams {
            initial: 10.0,
            ..Default::default()
        },
        ..Default::default()
    }
}

/// A full-pose (X, Y, RZ) task on the planar arm.
pub(crate) fn with_rotation(p: &mut ControllerParams) {
    p.primary.coordinates = vec![Coordinate::X, Coordinate::Y, Coordinate::RZ];
    p.primary.orientation = Some([0.0, 0.0, 0.5]);
    p.primary.rotational_stiffness = Some(Stiffness::constant(5.0));
    p.primary.rotational_damping = Some(Gain::Isotropic(0.5));
}

pub(crate) fn controller_with(f: impl FnOnce(&mut ControllerParams)) -> Controller {
    let mut p = params4();
    f(&mut p);
    Controller::new(model4(), p, &q0()).unwrap_or_else(|e| panic!("the benign controller was refused: {e}"))
}

pub(crate) fn controller() -> Controller {
    controller_with(|_| {})
}

/// A smooth joint trajectory around q0 (fast enough to work the tank).
pub(crate) fn benign(t: f64) -> (Vec<f64>, Vec<f64>) {
    let mut q = q0();
    let mut qd = vec![0.0; 4];
    for i in 0..4 {
        let w = 5.0 + 3.0 * i as f64;
        q[i] += 0.3 * (w * t).sin();
        qd[i] = 0.3 * w * (w * t).cos();
    }
    (q, qd)
}

pub(crate) fn push_v(v: &mut Vec<f64>, x: &DVector<f64>) {
    v.extend(x.iter().copied());
}

/// Every number of a controller record, in a fixed order.
pub(crate) fn push_diag(d: &Diagnostics, v: &mut Vec<f64>) {
    v.push(d.t);
    push_v(v, &d.torque);
    push_v(v, &d.null_state_rate);
    v.extend(d.tank_rate);
    v.extend(d.tank_fill);
    v.extend(d.tank_drain);
    v.extend(d.primary_position.iter().copied());
    v.extend([
        d.primary_error,
        d.null_error,
        d.deviation,
        d.kinetic_energy,
        d.primary_spring_energy,
        d.null_spring_energy,
        d.tank_energy,
        d.total_energy,
        d.sigma,
        d.gamma,
        d.alpha,
    ]);
    v.extend(d.beta);
    v.extend(d.dissipation);
    v.extend(d.stiffness_power);
    v.extend([
        d.projection_power,
        d.primary_stiffness,
        d.primary_stiffness_desired,
        d.null_stiffness,
        d.null_stiffness_desired,
        d.task_conditioning,
        d.split_conditioning,
        d.decoupling_power,
        d.sampling_debit,
        d.unpaid_energy,
        d.orientation_error,
        d.target_lag,
        d.target_lag_rotation,
        d.null_target_lag,
    ]);
    v.extend(d.target_rate.iter().copied());
    v.extend(d.target_angular_rate.iter().copied());
    v.extend(d.target_quaternion_rate.coords.iter().copied());
    push_v(v, &d.null_target_rate);
    v.extend(d.target_power);
    v.extend(d.target_valve);
    push_v(v, &d.law_torque);
    v.extend([d.saturation_power, d.saturation_energy]);
    push_v(v, &d.external_torque_estimate);
    v.push(if d.collision { 1.0 } else { 0.0 });
}

/// Every number of a controller state.
pub(crate) fn push_state(s: &ControllerState, v: &mut Vec<f64>) {
    push_v(v, &s.null_state);
    v.extend(s.tank.energy);
    v.push(s.unpaid_energy);
    v.extend(s.primary_target.iter().copied());
    v.extend(s.primary_orientation.coords.iter().copied());
    push_v(v, &s.null_target);
    push_v(v, &s.applied_torque);
    v.push(s.saturation_energy);
}

pub(crate) fn assert_same_bits(what: &str, a: &[f64], b: &[f64]) {
    assert_eq!(a.len(), b.len(), "{what}: {} numbers against {}", a.len(), b.len());
    if let Some(i) = (0..a.len()).find(|&i| a[i].to_bits() != b[i].to_bits()) {
        panic!("{what}: number {i} of {} differs: {:e} against {:e}", a.len(), a[i], b[i]);
    }
}

pub(crate) fn assert_finite(what: &str, v: &[f64]) {
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        panic!("{what}: an Ok result is not finite (number {i} is {})", v[i]);
    }
}

/// Steps the benign trajectory over `ks`, appending every record and state to `out`.
pub(crate) fn history(c: &mut Controller, ks: std::ops::Range<usize>, out: &mut Vec<f64>) {
    for k in ks {
        let t = k as f64 * DT;
        let (q, qd) = benign(t);
        let mut v = Vec::new();
        match c.step(t, &q, &qd, DT) {
            Ok(d) => push_diag(d, &mut v),
            Err(e) => panic!("the benign step {k} was refused: {e}"),
        }
        assert_finite(&format!("benign step {k}"), &v);
        out.extend(v);
        push_state(c.state(), out);
    }
}

pub(crate) fn arm_spec(base: [f64; 3]) -> ArmSpec {
    ArmSpec {
        model: model4(),
        params: params4(),
        q0: q0(),
        qd0: vec![0.3, -0.2, 0.1, 0.0],
        options: ArmParams {
            base,
            ..Default::default()
        },
        pushes: Vec::new(),
        reaction: FaultReaction::default(),
    }
}

pub(crate) fn ball(radius: f64, position: [f64; 3]) -> Obstacle {
    Obstacle::fixed(ObstacleShape::Ball { radius }, position)
}

pub(crate) fn plugin_config() -> PassiveImpedanceParams {
    PassiveImpedanceParams {
        gravity: Vector3::new(0.0, -9.81, 0.0),
        ..Default::default()
    }
}

pub(crate) fn arm_bundle(base: [f64; 3]) -> impl Bundle {
    (
        Arm::new(model4()),
        ArmControllerParams(params4()),
        InitialJointState {
            q: q0(),
            qd: vec![0.3, -0.2, 0.1, 0.0],
        },
        ArmParamsComponent(ArmParams {
            base,
            ..Default::default()
        }),
    )
}
