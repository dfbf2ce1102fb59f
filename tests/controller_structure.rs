//! The structure of the control law at random states, against quantities recomputed here
//! with plain nalgebra from M, C, J, J̇ (independent of the controller's workspace).

mod common;
use nalgebra::{DMatrix, DVector};
use passive_impedance::RobotModel;
use passive_impedance::prelude::*;
use proptest::prelude::*;
use std::sync::Arc;

fn params(n: usize, m: usize, k1d: Profile, k2d: Profile) -> ControllerParams {
    let coords = [Coordinate::X, Coordinate::Y, Coordinate::Z];
    ControllerParams {
        primary: PrimaryTask {
            coordinates: coords[..m].to_vec(),
            target: vec![0.3; m],
            stiffness: Stiffness::varying(100.0, k1d),
            damping: Gain::Matrix((0..m).map(|i| (0..m).map(|j| if i == j { 5.0 } else { 0.5 }).collect()).collect()),
            ..Default::default()
        },
        null_space: NullSpaceTask {
            target: vec![0.2; n],
            stiffness: Stiffness::varying(20.0, k2d),
            damping: Gain::Isotropic(1.0),
            drift_gain: 5.0,
            ..Default::default()
        },
        tank: TankParams {
            initial: 0.3,
            ..Default::default()
        }, // inside the valve band: σ, γ, α < 1
        singularity: Default::default(),
        ..Default::default()
    }
}

/// Checks, at one state, that the null-space torque does not disturb the primary task, that
/// τ_d is workless, that ξ + v₂ = q̇, and that each tank flow is the power it pays for.
fn check(model: RobotModel, m: usize, q: &[f64], qd: &[f64], xhat: &[f64]) -> Result<(), TestCaseError> {
    let n = model.nq();
    let model = Arc::new(model);
    let p = params(
        n,
        m,
        Profile::Sinusoid {
            amplitude: 10.0,
            omega: 5.0,
            phase: 0.3,
        },
        Profile::Sinusoid {
            amplitude: 4.0,
            omega: 3.0,
            phase: 0.1,
        },
    );
    let mut c = Controller::new(model.clone(), p.clone(), q).unwrap();
    let mut st = c.state().clone();
    st.null_state.copy_from_slice(xhat);
    let t = 0.37;
    let d = c.evaluate(t, q, qd, &st, FlowScales::ONE).unwrap().clone();
    // Below the conditioning threshold the singularity damping changes the law on purpose
    // (tests/singularity.rs covers that region).
    let w0 = p.singularity.threshold;
    prop_assume!(d.task_conditioning >= w0 && d.split_conditioning >= w0, "damped region");
    let mut qdd = DVector::zeros(n);
    c.plant_acceleration(None, &mut qdd).unwrap();
    let dy = c.dynamics();
    let (mm, cc) = (dy.mass_matrix().clone(), dy.coriolis_matrix().clone());
    let j1 = dy.jacobian().rows(0, m).into_owned();
    let j1dot = dy.jacobian_dot().rows(0, m).into_owned();
    let minv = mm.clone().try_inverse().unwrap();
    let qdv = DVector::from_column_slice(qd);
    let lx_inv = &j1 * &minv * j1.transpose();
    let lx = lx_inv.clone().try_inverse().unwrap();
    let j1pinv = &minv * j1.transpose() * &lx;
    let xd1 = &j1 * &qdv;
    // Task-space closed loop: ẍ₁ = Λ_x⁻¹ F₁ − (J₁M⁻¹C − J̇₁) J₁⁺ ẋ₁.
    let x1 = dy.tip_placement().translation.vector.rows(0, m).into_owned();
    let x1err = DVector::from_iterator(m, (0..m).map(|i| x1[i] - 0.3));
    let k1 = 100.0 + d.sigma * 10.0 * (5.0 * t + 0.3f64).sin();
    let d1 = DMatrix::from_fn(m, m, |i, j| if i == j { 5.0 } else { 0.5 });
    let f1 = -&x1err * k1 - &d1 * &xd1;
    let xdd1 = &j1 * &qdd + &j1dot * &qdv;
    let expected = &lx_inv * &f1 - (&j1 * &minv * &cc - &j1dot) * &j1pinv * &xd1;
    let scale = 1.0 + expected.abs().max();
    prop_assert!(
        (&xdd1 - &expected).abs().max() < 1e-8 * scale,
        "primary task disturbed: {} vs {}",
        xdd1,
        expected
    );
    // τ_d does no work.
    prop_assert!(
        d.decoupling_power.abs() < 1e-10 * (1.0 + d.torque.abs().max() * qdv.abs().max()),
        "q̇ᵀτ_d = {}",
        d.decoupling_power
    );
    // Energy flows: dS/dt = β₁ẋ₁ᵀD₁ẋ₁ + β₂v₂ᵀD₂v₂ + σẋ₁ᵀK₁dx̃₁ + γv₂ᵀK₂dx̃₂ − νᵀK₂c x̃₂,
    // with ν = dx̂₂/dt − v₂ and v₂ = q̇ − J₁⁺J₁q̇.
    let v2 = &qdv - &j1pinv * &xd1;
    let nu = &d.null_state_rate - &v2;
    let x2err = DVector::from_iterator(n, xhat.iter().map(|x| x - 0.2));
    let k2d = 4.0 * (3.0 * t + 0.1f64).sin();
    let expected_rate = d.beta[0] * (xd1.dot(&(&d1 * &xd1)))
        + d.beta[1] * v2.dot(&v2)
        + d.sigma * 10.0 * (5.0 * t + 0.3f64).sin() * xd1.dot(&x1err)
        + d.gamma * k2d * v2.dot(&x2err)
        - 20.0 * nu.dot(&x2err);
    prop_assert!(
        (d.tank_rate[0] - expected_rate).abs() < 1e-8 * (1.0 + expected_rate.abs()),
        "tank rate {} vs {}",
        d.tank_rate[0],
        expected_rate
    );
    // ν = α (ξ + ρ (q − x̂₂)) with ξ = J₁⁺ J₁ q̇.
    let xi = &j1pinv * &xd1;
    let nu_expected = (&xi + (DVector::from_column_slice(q) - DVector::from_column_slice(xhat)) * 5.0) * d.alpha;
    prop_assert!((&nu - &nu_expected).abs().max() < 1e-9 * (1.0 + nu_expected.abs().max()));
    // The null-space torque: τ − g − τ_d − J₁ᵀF₁ = P F₂ lies in the range of Nᵀ, so J₁⁺ᵀ of it is 0.
    let tau_rest = &d.torque - dy.gravity_torque() - j1.transpose() * &f1;
    let seen_by_primary = j1pinv.transpose() * &tau_rest;
    let mu_xn_vn = &lx * (&j1 * &minv * &cc - &j1dot) * &v2;
    prop_assert!((&seen_by_primary - &mu_xn_vn).abs().max() < 1e-8 * (1.0 + mu_xn_vn.abs().max()));
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn planar_4r_structure(q in prop::collection::vec(-2.5f64..2.5, 4), qd in prop::collection::vec(-1.0f64..1.0, 4), xh in prop::collection::vec(-1.0f64..1.0, 4)) {
        check(RobotModel::planar_4r(), 2, &q, &qd, &xh)?;
    }
    #[test]
    fn panda_structure(u in prop::collection::vec(0.0f64..1.0, 7), qd in prop::collection::vec(-1.0f64..1.0, 7), xh in prop::collection::vec(-1.0f64..1.0, 7)) {
        // States within the joint limits (the controller refuses measurements far beyond them).
        let panda = common::panda();
        let q: Vec<f64> = panda.joints().iter().zip(&u).map(|(j, u)| j.limits.lower + u * (j.limits.upper - j.limits.lower)).collect();
        check(panda, 3, &q, &qd, &xh)?;
    }
}
