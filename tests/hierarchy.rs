//! r strictly prioritised levels (`hierarchy.md`) at random states of the Panda and a 12-joint
//! chain, r = 2 … 4: the extended inertia is block diagonal, the projected Jacobians are
//! M⁻¹-orthogonal, the decoupling torque does no work, and no level's torque accelerates a task
//! above it (`J^A_k M⁻¹ τ_k = 0`), each checked against the crate's dynamics and frame
//! Jacobians computed apart from the controller.

mod common;
use passive_impedance::dynamics::{frame_jacobian, mass_matrix};
use passive_impedance::nalgebra::{DMatrix, Matrix6xX};
use passive_impedance::prelude::*;
use proptest::prelude::*;

/// A Cartesian middle level on `frame` (None: the tip) with `coords`.
pub fn level(frame: Option<&str>, coords: &[Coordinate], target: &[f64]) -> TaskLevel {
    let mt = coords.iter().filter(|c| !c.is_rotation()).count();
    let rot = mt < coords.len();
    TaskLevel {
        frame: frame.map(str::to_string),
        coordinates: coords.to_vec(),
        target: target.to_vec(),
        orientation: rot.then_some([3.1, 0.0, 0.0]),
        stiffness: (mt > 0).then(|| {
            Stiffness::varying(
                200.0,
                Profile::Sinusoid {
                    amplitude: 50.0,
                    omega: 3.0,
                    phase: 0.0,
                },
            )
        }),
        damping: (mt > 0).then_some(Gain::Isotropic(20.0)),
        rotational_stiffness: rot.then(|| {
            Stiffness::varying(
                10.0,
                Profile::Sinusoid {
                    amplitude: 5.0,
                    omega: 2.0,
                    phase: 0.0,
                },
            )
        }),
        rotational_damping: rot.then_some(Gain::Isotropic(1.0)),
        drift_gain: 5.0,
    }
}

/// The hierarchy with `r` levels on `model` (the primary task the tip position).
pub fn params(model: &RobotModel, r: usize) -> ControllerParams {
    use Coordinate::*;
    let n = model.nq();
    let mut p = ControllerParams::default();
    p.primary.target = vec![0.3, 0.1, 0.5];
    p.primary.stiffness = Stiffness::varying(
        300.0,
        Profile::Sinusoid {
            amplitude: 100.0,
            omega: 2.0,
            phase: 0.0,
        },
    );
    p.null_space.target = vec![0.2; n];
    p.null_space.stiffness = Stiffness::varying(
        5.0,
        Profile::Sinusoid {
            amplitude: 2.0,
            omega: 1.0,
            phase: 0.0,
        },
    );
    let rot = level(None, &[RX, RY, RZ], &[]);
    p.levels = match (n, r) {
        (_, 2) => vec![],
        (_, 3) => vec![rot],
        (7, 4) => vec![level(Some("panda_link4"), &[Z], &[0.5]), level(Some("panda_link6"), &[X], &[0.3])],
        (_, 4) => vec![rot, level(Some("l6"), &[X, Y, Z], &[0.2, 0.2, 0.3])],
        _ => unreachable!(),
    };
    p
}

fn joint_limits(model: &RobotModel) -> Vec<(f64, f64)> {
    model
        .joints()
        .iter()
        .map(|j| {
            if j.limits.lower.is_finite() {
                (j.limits.lower + 0.1, j.limits.upper - 0.1)
            } else {
                (-3.0, 3.0)
            }
        })
        .collect()
}

/// The stacked Jacobian rows of the levels above `k` (J^A_k), from the frames' own Jacobians.
fn augmented(model: &RobotModel, p: &ControllerParams, q: &[f64], k: usize) -> DMatrix<f64> {
    let n = model.nq();
    let mut data = Data::new(model);
    let (mut j, mut jd) = (Matrix6xX::zeros(n), Matrix6xX::zeros(n));
    let mut rows: Vec<Vec<f64>> = vec![];
    let tip = model.tip_index();
    let mut tasks: Vec<(usize, Vec<usize>)> = vec![(tip, p.primary.coordinates.iter().map(|c| c.index()).collect())];
    for l in &p.levels {
        let f = l.frame.as_deref().map_or(tip, |name| model.frame_index(name).unwrap());
        tasks.push((f, l.coordinates.iter().map(|c| c.index()).collect()));
    }
    for (f, sel) in tasks.iter().take(k - 1) {
        frame_jacobian(model, &mut data, *f, q, &vec![0.0; n], &mut j, &mut jd).unwrap();
        for &c in sel {
            rows.push(j.row(c).iter().copied().collect());
        }
    }
    DMatrix::from_fn(rows.len(), n, |i, c| rows[i][c])
}

fn check_state(model: &RobotModel, r: usize, q: &[f64], qd: &[f64], t: f64) -> Result<(), TestCaseError> {
    let n = model.nq();
    let p = params(model, r);
    let mut c = Controller::new(Arc::new(model.clone()), p.clone(), q).unwrap();
    let st = c.state().clone();
    let d = c.evaluate(t, q, qd, &st, FlowScales::ONE).unwrap().clone();
    // Damping near (algorithmic) singularities makes priority hold only up to the damping.
    if r > 2 {
        prop_assume!(d.levels.iter().all(|l| l.conditioning > 0.06));
    }
    prop_assume!(d.task_conditioning > 0.06 && d.split_conditioning > 0.06);
    let mut data = Data::new(model);
    let m_inv = mass_matrix(model, &mut data, q).unwrap().clone().try_inverse().unwrap();
    let je: Vec<DMatrix<f64>> = (1..=r).map(|k| c.level_jacobian(k).unwrap()).collect();
    // A middle level is damped where its own block's measure, det(Ḡ_k)^(1/m) over the mean of
    // tr(J_k M⁻¹J_kᵀ), falls below the threshold (hierarchy.rs): a measure apart from the
    // stacked one the record logs, so it is filtered on too.
    for k in 2..r {
        let above = augmented(model, &p, q, k).nrows();
        let all = augmented(model, &p, q, k + 1);
        let jk = all.rows(above, all.nrows() - above).into_owned();
        let g = &je[k - 1] * &m_inv * je[k - 1].transpose();
        let m = g.nrows() as f64;
        let mean = (&jk * &m_inv * jk.transpose()).trace() / m;
        prop_assume!(g.determinant().max(0.0).powf(1.0 / m) / mean > 0.06);
    }
    // J̄_i M⁻¹ J̄_jᵀ = 0 and J̄_i M⁻¹ N_rᵀ = 0.
    for i in 0..r {
        for j in i + 1..r {
            let x = &je[i] * &m_inv * je[j].transpose();
            let scale = je[i].norm() * m_inv.norm() * je[j].norm();
            prop_assert!(
                x.norm() <= 1e-9 * scale,
                "J̄_{} M⁻¹ J̄_{}ᵀ = {:e} (scale {scale:e})",
                i + 1,
                j + 1,
                x.norm()
            );
        }
    }
    // Λ_e = J_e⁻ᵀ M J_e⁻¹ block diagonal.
    let rows: usize = je.iter().map(|b| b.nrows()).sum();
    prop_assert_eq!(rows, n);
    let mut j_e = DMatrix::zeros(n, n);
    let mut at = 0;
    for b in &je {
        j_e.view_mut((at, 0), (b.nrows(), n)).copy_from(b);
        at += b.nrows();
    }
    let m = m_inv.clone().try_inverse().unwrap();
    let j_inv = j_e.clone().try_inverse().unwrap();
    let lambda_e = j_inv.transpose() * &m * &j_inv;
    let mut at_i = 0;
    for bi in &je {
        let mut at_j = 0;
        for bj in &je {
            if at_i != at_j {
                let block = lambda_e.view((at_i, at_j), (bi.nrows(), bj.nrows()));
                prop_assert!(
                    block.norm() <= 1e-9 * lambda_e.norm(),
                    "Λ_e block ({at_i}, {at_j}) = {:e} of {:e}",
                    block.norm(),
                    lambda_e.norm()
                );
            }
            at_j += bj.nrows();
        }
        at_i += bi.nrows();
    }
    // q̇ᵀτ_d = 0.
    let qdv = DVector::from_column_slice(qd);
    let tau = &d.law_torque;
    prop_assert!(
        d.decoupling_power.abs() <= 1e-9 * qdv.norm() * tau.norm() + 1e-12,
        "q̇ᵀτ_d = {:e}",
        d.decoupling_power
    );
    // Strict priority: ‖J^A_k M⁻¹ τ_k‖ at round-off of ‖J^A_k‖‖M⁻¹‖‖τ_k‖.
    if r > 2 {
        for k in 2..=r {
            let ja = augmented(model, &p, q, k);
            let tk = &d.levels[k - 1].torque;
            let x = &ja * &m_inv * tk;
            let scale = ja.norm() * m_inv.norm() * tk.norm();
            prop_assert!(
                x.norm() <= 1e-9 * scale + 1e-300,
                "level {k}: ‖J^A M⁻¹ τ‖ = {:e}, scale {scale:e}",
                x.norm()
            );
        }
        // The levels' torques, τ_d and g make up the law's torque.
        let mut sum = c.dynamics().gravity_torque().clone();
        for l in &d.levels {
            sum += &l.torque;
        }
        let rest = tau - sum;
        prop_assert!((rest.dot(&qdv) - d.decoupling_power).abs() <= 1e-9 * tau.norm() * qdv.norm() + 1e-9);
    }
    Ok(())
}

fn states(model: &RobotModel) -> impl Strategy<Value = (Vec<f64>, Vec<f64>, f64)> {
    let lim = joint_limits(model);
    let n = lim.len();
    (
        lim.into_iter().map(|(a, b)| a..b).collect::<Vec<_>>(),
        proptest::collection::vec(-1.5..1.5f64, n),
        0.0..3.0f64,
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]
    #[test]
    fn panda_levels_are_strictly_prioritised((q, qd, t) in states(&common::panda()), r in 2usize..=4) {
        check_state(&common::panda(), r, &q, &qd, t)?;
    }
    #[test]
    fn chain_levels_are_strictly_prioritised((q, qd, t) in states(&common::chain(12)), r in 2usize..=4) {
        check_state(&common::chain(12), r, &q, &qd, t)?;
    }
}

/// A frame whose X, Y, Z have rank 2 everywhere (the Panda's `panda_link4` origin stays at a
/// fixed distance from the shoulder) is refused at load, naming the level.
#[test]
fn a_level_without_full_rank_anywhere_is_refused() {
    use Coordinate::*;
    let model = common::panda();
    let mut p = params(&model, 2);
    p.levels = vec![level(Some("panda_link3"), &[X, Y, Z], &[0.1, 0.0, 0.5])];
    let q0 = vec![0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8];
    let e = Controller::new(Arc::new(model.clone()), p.clone(), &q0).expect_err("refused");
    assert!(e.to_string().contains("levels[0].coordinates"), "{e}");
    // An unknown frame names the frames there are.
    p.levels = vec![level(Some("elbow"), &[X], &[0.1])];
    let e = Controller::new(Arc::new(model), p, &q0).expect_err("refused");
    assert!(
        e.to_string().contains("levels[0].frame") && e.to_string().contains("panda_link4"),
        "{e}"
    );
}
