//! Structural properties of the dynamics at random states of the 4R arm, the Panda, a UR5-sized
//! arm and a 12-joint chain (proptest).

mod common;
use common::*;
use nalgebra::{DMatrix, DVector};
use passive_impedance::dynamics::*;
use passive_impedance::{Data, RobotModel};
use proptest::prelude::*;

fn state(n: usize) -> impl Strategy<Value = (Vec<f64>, Vec<f64>, Vec<f64>)> {
    (
        prop::collection::vec(-3.2f64..3.2, n),
        prop::collection::vec(-2.0f64..2.0, n),
        prop::collection::vec(-5.0f64..5.0, n),
    )
}

fn check_properties(model: &RobotModel, q: &[f64], qd: &[f64], x: &[f64]) -> Result<(), TestCaseError> {
    let mut data = Data::new(model);
    let m = mass_matrix(model, &mut data, q).unwrap().clone();
    // The mass matrix's lean kinematics (coordinate-axis turns, symmetric inertia products)
    // against the controller's pass, which keeps the recorded arithmetic: equal to rounding.
    let j = jacobian(model, &mut data, q).unwrap().clone();
    compute_all_terms(model, &mut data, q, qd).unwrap();
    prop_assert!((&m - data.mass_matrix()).abs().max() <= 1e-13 * m.abs().max(), "lean M differs");
    // The Jacobian's pass skips the inertias only: the same bits.
    prop_assert_eq!(&j, data.jacobian());
    // M symmetric positive definite.
    prop_assert!((&m - m.transpose()).abs().max() <= 1e-14 * m.abs().max());
    let eig = m.clone().symmetric_eigenvalues();
    prop_assert!(eig.min() > 0.0, "M not positive definite: {eig}");
    // Ṁ by a central finite difference along q̇ (independent of C).
    let h = 1e-6;
    let shift = |s: f64| q.iter().zip(qd).map(|(a, b)| a + s * h * b).collect::<Vec<_>>();
    let mdot = (mass_matrix(model, &mut data, &shift(1.0)).unwrap().clone() - mass_matrix(model, &mut data, &shift(-1.0)).unwrap().clone())
        / (2.0 * h);
    let c = coriolis_matrix(model, &mut data, q, qd).unwrap().clone();
    let n_skew = &mdot - &c * 2.0;
    let scale = mdot.abs().max().max(c.abs().max()).max(1e-12);
    // Ṁ − 2C skew-symmetric (to the finite-difference error, ~1e-9 relative).
    prop_assert!((&n_skew + n_skew.transpose()).abs().max() <= 1e-7 * scale, "Ṁ − 2C not skew");
    // q̇ᵀ(Ṁ − 2C)q̇ = 0, and xᵀ(Ṁ − 2C)x = 0 for any x.
    let qdv = DVector::from_column_slice(qd);
    let xv = DVector::from_column_slice(x);
    for v in [&qdv, &xv] {
        let quad = v.dot(&(&n_skew * v));
        prop_assert!(quad.abs() <= 1e-7 * scale * v.norm_squared().max(1e-12), "vᵀ(Ṁ − 2C)v = {quad}");
    }
    // C q̇ + g from the matrix equals RNEA's.
    let g = gravity_torque(model, &mut data, q).unwrap().clone();
    let nle = nonlinear_effects(model, &mut data, q, qd).unwrap().clone();
    prop_assert!((&c * &qdv + &g - &nle).abs().max() <= 1e-12 * (1.0 + nle.abs().max()));
    // Forward dynamics inverts inverse dynamics.
    let tau = inverse_dynamics(model, &mut data, q, qd, x).unwrap().clone();
    let qdd = forward_dynamics(model, &mut data, q, qd, tau.as_slice()).unwrap().clone();
    prop_assert!(
        (&qdd - &xv).abs().max() <= 1e-9 * (1.0 + xv.abs().max()),
        "FD(ID(q̈)) − q̈ = {}",
        (&qdd - &xv).abs().max()
    );
    // Kinetic energy is ½ q̇ᵀ M q̇.
    let ke = kinetic_energy(model, &mut data, q, qd).unwrap();
    prop_assert!((ke - 0.5 * qdv.dot(&(&m * &qdv))).abs() <= 1e-12 * (1.0 + ke));
    // The Jacobian's linear rows are the derivative of the tip position (central difference).
    jacobian(model, &mut data, q).unwrap();
    let j = data.jacobian().clone();
    forward_kinematics(model, &mut data, &shift(1.0), None).unwrap();
    let pp = data.tip_placement().translation.vector;
    forward_kinematics(model, &mut data, &shift(-1.0), None).unwrap();
    let pm = data.tip_placement().translation.vector;
    let v_fd = (pp - pm) / (2.0 * h);
    let v = j.fixed_rows::<3>(0) * &qdv;
    prop_assert!((v - v_fd).abs().max() <= 1e-7 * (1.0 + v.abs().max()));
    let _ = DMatrix::<f64>::zeros(0, 0);
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn planar_4r_properties((q, qd, x) in state(4)) {
        check_properties(&RobotModel::planar_4r(), &q, &qd, &x)?;
    }
    #[test]
    fn panda_properties((q, qd, x) in state(7)) {
        check_properties(&panda(), &q, &qd, &x)?;
    }
    #[test]
    fn ur5_sized_properties((q, qd, x) in state(6)) {
        check_properties(&robot("ur5_sized.urdf", "tool0"), &q, &qd, &x)?;
    }
    /// Joints about x, y, z and one oblique axis, origins turned about one axis: every branch of
    /// the mass matrix's lean kinematics.
    #[test]
    fn chain_12_properties((q, qd, x) in state(12)) {
        check_properties(&robot("chain_12.urdf", "tip"), &q, &qd, &x)?;
    }
}

fn robot(file: &str, tip: &str) -> RobotModel {
    RobotModel::from_urdf_file(format!("{}/robots/{file}", env!("CARGO_MANIFEST_DIR")), tip).unwrap()
}
