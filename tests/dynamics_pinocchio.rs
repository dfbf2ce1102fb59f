//! The dynamics against Pinocchio 4.1 (an independent implementation): every quantity at 24
//! random states of the planar 4R arm, the Panda, a UR5-sized arm and a 12-joint chain (axes
//! about x, y, z and one oblique axis; origins turned about one axis), within 1e-9 relative.
//! The last two fixtures are written by `scripts/pinocchio_fixture.py`.

mod common;
use common::*;
use nalgebra::Vector3;
use passive_impedance::dynamics::*;
use passive_impedance::{Data, RobotModel};

const TOL: f64 = 1e-9;

fn check_against(model: &RobotModel, fx: &Fixture) {
    assert_eq!(model.nq(), fx.joint_names.len());
    for (j, name) in model.joints().iter().zip(&fx.joint_names) {
        assert_eq!(&j.name, name);
    }
    assert_eq!(model.gravity(), Vector3::from(fx.gravity));
    let mut data = Data::new(model);
    let mut worst = [0.0f64; 10];
    for (k, s) in fx.samples.iter().enumerate() {
        let (q, qd) = (&s.q[..], &s.qd[..]);
        let e = [
            rel_err(mass_matrix(model, &mut data, q).unwrap().as_slice(), mat(&s.M).as_slice()),
            rel_err(coriolis_matrix(model, &mut data, q, qd).unwrap().as_slice(), mat(&s.C).as_slice()),
            rel_err(gravity_torque(model, &mut data, q).unwrap().as_slice(), &s.g),
            rel_err(nonlinear_effects(model, &mut data, q, qd).unwrap().as_slice(), &s.nle),
            {
                jacobian(model, &mut data, q).unwrap();
                rel_err(data.tip_placement().translation.vector.as_slice(), &s.ee_pos)
            },
            rel_err(
                data.tip_placement().rotation.to_rotation_matrix().matrix().as_slice(),
                mat(&s.ee_rot).as_slice(),
            ),
            rel_err(data.jacobian().fixed_rows::<3>(0).into_owned().as_slice(), mat(&s.J_pos).as_slice()),
            {
                jacobian_time_derivative(model, &mut data, q, qd).unwrap();
                rel_err(&data.jacobian_dot_qd().as_slice()[..3], &s.Jdot_qd_pos)
            },
            {
                // Ṁ = C + Cᵀ against Pinocchio's Ṁ
                let c = coriolis_matrix(model, &mut data, q, qd).unwrap().clone();
                rel_err((&c + c.transpose()).as_slice(), mat(&s.Mdot).as_slice())
            },
            {
                // compute_all_terms gives the same as the separate algorithms
                compute_all_terms(model, &mut data, q, qd).unwrap();
                rel_err(data.mass_matrix().as_slice(), mat(&s.M).as_slice())
                    .max(rel_err(data.coriolis_matrix().as_slice(), mat(&s.C).as_slice()))
                    .max(rel_err(data.nonlinear_effects().as_slice(), &s.nle))
                    .max(rel_err(data.gravity_torque().as_slice(), &s.g))
                    .max(rel_err(
                        data.jacobian().fixed_rows::<3>(0).into_owned().as_slice(),
                        mat(&s.J_pos).as_slice(),
                    ))
                    .max(rel_err(&data.jacobian_dot_qd().as_slice()[..3], &s.Jdot_qd_pos))
            },
        ];
        for (w, e) in worst.iter_mut().zip(e) {
            *w = w.max(e);
        }
        let names = [
            "M",
            "C",
            "g",
            "nle",
            "ee_pos",
            "ee_rot",
            "J_pos",
            "Jdot_qd_pos",
            "Mdot=C+C^T",
            "all_terms",
        ];
        for (n, e) in names.iter().zip(e) {
            assert!(e < TOL, "{}: sample {k}: {n} relative error {e:.3e}", fx.urdf);
        }
    }
    eprintln!(
        "{}: worst relative errors [M, C, g, nle, pos, rot, J, Jdq, Mdot, all] = {:?}",
        fx.urdf,
        worst.map(|w| format!("{w:.1e}"))
    );
}

#[test]
fn planar_4r_builtin_matches_pinocchio() {
    check_against(&RobotModel::planar_4r(), &load_fixture("planar_4r"));
}

#[test]
fn planar_4r_urdf_matches_pinocchio() {
    check_against(&planar_4r_urdf(), &load_fixture("planar_4r"));
}

#[test]
fn panda_matches_pinocchio() {
    check_against(&panda(), &load_fixture("panda_arm"));
}

#[test]
fn ur5_sized_matches_pinocchio() {
    let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/robots/ur5_sized.urdf");
    check_against(&RobotModel::from_urdf_file(urdf, "tool0").unwrap(), &load_fixture("ur5_sized"));
}

#[test]
fn chain_12_matches_pinocchio() {
    let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/robots/chain_12.urdf");
    check_against(&RobotModel::from_urdf_file(urdf, "tip").unwrap(), &load_fixture("chain_12"));
}

/// Ṁ = C + Cᵀ against a central finite difference of M along q̇ (independent of Pinocchio).
#[test]
fn mdot_equals_c_plus_ct_by_finite_difference() {
    for (model, fx) in [
        (RobotModel::planar_4r(), load_fixture("planar_4r")),
        (panda(), load_fixture("panda_arm")),
    ] {
        let mut data = Data::new(&model);
        for s in &fx.samples {
            let h = 1e-6;
            let qp: Vec<f64> = s.q.iter().zip(&s.qd).map(|(q, v)| q + h * v).collect();
            let qm: Vec<f64> = s.q.iter().zip(&s.qd).map(|(q, v)| q - h * v).collect();
            let mp = mass_matrix(&model, &mut data, &qp).unwrap().clone();
            let mm = mass_matrix(&model, &mut data, &qm).unwrap().clone();
            let mdot_fd = (mp - mm) / (2.0 * h);
            let c = coriolis_matrix(&model, &mut data, &s.q, &s.qd).unwrap().clone();
            let e = rel_err((&c + c.transpose()).as_slice(), mdot_fd.as_slice());
            assert!(e < 1e-7, "{}: finite-difference Ṁ differs by {e:.2e}", model.name());
        }
    }
}
