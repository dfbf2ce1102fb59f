//! The public kinematics and dynamics functions: each checks its inputs against the model and
//! the workspace (lengths, finiteness, a workspace made for a model of this size) and then runs
//! the kernel of [`super::dynamics`]. A refused call leaves `data` untouched.

use super::dynamics as k;
use super::linalg::NotPositiveDefinite;
use super::{Data, RobotModel, StateError};
use nalgebra::{DMatrix, DVector, Matrix6xX};

/// Why a dynamics function refused its arguments.
fn check(model: &RobotModel, data: &Data, vectors: &[(&'static str, &[f64])]) -> Result<(), StateError> {
    if data.nq() != model.nq() {
        return Err(StateError::Length {
            what: "data",
            expected: model.nq(),
            got: data.nq(),
        });
    }
    for (what, v) in vectors {
        model.check_vector(what, v)?;
    }
    Ok(())
}

/// `Ok(x)` if every entry of `x` is finite.
fn finite<'a, T>(what: &'static str, x: &'a T, entries: &[f64]) -> Result<&'a T, StateError> {
    if super::linalg::finite(entries) {
        Ok(x)
    } else {
        Err(StateError::NonFiniteResult { what })
    }
}

/// Forward kinematics: body placements and motion subspaces; with `qd`, also the twists.
pub fn forward_kinematics(model: &RobotModel, data: &mut Data, q: &[f64], qd: Option<&[f64]>) -> Result<(), StateError> {
    check(model, data, &[("q", q)])?;
    if let Some(qd) = qd {
        check(model, data, &[("qd", qd)])?;
    }
    k::forward_kinematics(model, data, q, qd);
    let p = data.tip_placement;
    finite("tip placement", &(), p.translation.vector.as_slice()).map(|_| ())
}

/// The mass matrix `M(q)` (composite rigid body algorithm).
pub fn mass_matrix<'d>(model: &RobotModel, data: &'d mut Data, q: &[f64]) -> Result<&'d DMatrix<f64>, StateError> {
    check(model, data, &[("q", q)])?;
    let m = k::mass_matrix(model, data, q);
    finite("mass matrix", m, m.as_slice())
}

/// The Christoffel-consistent Coriolis matrix `C(q, q̇)`, with `Ṁ = C + Cᵀ`.
pub fn coriolis_matrix<'d>(model: &RobotModel, data: &'d mut Data, q: &[f64], qd: &[f64]) -> Result<&'d DMatrix<f64>, StateError> {
    check(model, data, &[("q", q), ("qd", qd)])?;
    let c = k::coriolis_matrix(model, data, q, qd);
    finite("Coriolis matrix", c, c.as_slice())
}

/// The gravity torque `g(q)`.
pub fn gravity_torque<'d>(model: &RobotModel, data: &'d mut Data, q: &[f64]) -> Result<&'d DVector<f64>, StateError> {
    check(model, data, &[("q", q)])?;
    let g = k::gravity_torque(model, data, q);
    finite("gravity torque", g, g.as_slice())
}

/// `C(q, q̇) q̇ + g(q)` (RNEA at q̈ = 0).
pub fn nonlinear_effects<'d>(model: &RobotModel, data: &'d mut Data, q: &[f64], qd: &[f64]) -> Result<&'d DVector<f64>, StateError> {
    check(model, data, &[("q", q), ("qd", qd)])?;
    let h = k::nonlinear_effects(model, data, q, qd);
    finite("nonlinear effects", h, h.as_slice())
}

/// Inverse dynamics `τ = M q̈ + C q̇ + g` (RNEA).
pub fn inverse_dynamics<'d>(
    model: &RobotModel,
    data: &'d mut Data,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
) -> Result<&'d DVector<f64>, StateError> {
    check(model, data, &[("q", q), ("qd", qd), ("qdd", qdd)])?;
    let tau = k::inverse_dynamics(model, data, q, qd, qdd);
    finite("torque", tau, tau.as_slice())
}

/// Why [`forward_dynamics`] failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ForwardDynamicsError {
    /// An argument does not fit the model.
    #[error(transparent)]
    State(#[from] StateError),
    /// M is not positive definite at q (a chain with massless bodies at its end).
    #[error(transparent)]
    MassMatrix(#[from] NotPositiveDefinite),
}

/// Forward dynamics `q̈ = M(q)⁻¹ (τ − C(q, q̇) q̇ − g(q))`.
pub fn forward_dynamics<'d>(
    model: &RobotModel,
    data: &'d mut Data,
    q: &[f64],
    qd: &[f64],
    tau: &[f64],
) -> Result<&'d DVector<f64>, ForwardDynamicsError> {
    check(model, data, &[("q", q), ("qd", qd), ("tau", tau)])?;
    let qdd = k::forward_dynamics(model, data, q, qd, tau)?;
    Ok(finite("acceleration", qdd, qdd.as_slice())?)
}

/// The kinetic energy `½ q̇ᵀ M(q) q̇`.
pub fn kinetic_energy(model: &RobotModel, data: &mut Data, q: &[f64], qd: &[f64]) -> Result<f64, StateError> {
    check(model, data, &[("q", q), ("qd", qd)])?;
    let e = k::kinetic_energy(model, data, q, qd);
    finite("kinetic energy", &e, &[e]).copied()
}

/// The tip's geometric Jacobian `[v; ω] = J q̇` (world frame).
pub fn jacobian<'d>(model: &RobotModel, data: &'d mut Data, q: &[f64]) -> Result<&'d Matrix6xX<f64>, StateError> {
    check(model, data, &[("q", q)])?;
    let j = k::jacobian(model, data, q);
    finite("Jacobian", j, j.as_slice())
}

/// The geometric Jacobian `[v; ω] = J q̇` (6 × n, world axes at the frame's origin) of frame
/// `frame` of the model (an index of [`RobotModel::frames`]), and into `jd` its time derivative
/// along `qd`. Refused for a frame the model does not have or outputs of another width.
pub fn frame_jacobian(
    model: &RobotModel,
    data: &mut Data,
    frame: usize,
    q: &[f64],
    qd: &[f64],
    j: &mut Matrix6xX<f64>,
    jd: &mut Matrix6xX<f64>,
) -> Result<(), StateError> {
    check(model, data, &[("q", q), ("qd", qd)])?;
    if frame >= model.frames().len() {
        return Err(StateError::Length {
            what: "frame",
            expected: model.frames().len(),
            got: frame,
        });
    }
    for (what, m) in [("j", &*j), ("jd", &*jd)] {
        if m.ncols() != model.nq() {
            return Err(StateError::Length {
                what,
                expected: model.nq(),
                got: m.ncols(),
            });
        }
    }
    k::forward_kinematics(model, data, q, Some(qd));
    k::frame_jacobian_at(model, data, frame, j, Some(jd));
    finite("frame Jacobian", j, j.as_slice())?;
    finite("frame Jacobian derivative", jd, jd.as_slice()).map(|_| ())
}

/// `J̇(q, q̇)` of the tip Jacobian (also sets the Jacobian and `J̇ q̇`).
pub fn jacobian_time_derivative<'d>(
    model: &RobotModel,
    data: &'d mut Data,
    q: &[f64],
    qd: &[f64],
) -> Result<&'d Matrix6xX<f64>, StateError> {
    check(model, data, &[("q", q), ("qd", qd)])?;
    let j = k::jacobian_time_derivative(model, data, q, qd);
    finite("Jacobian derivative", j, j.as_slice())
}

/// Everything from one kinematics pass: M, C, g, `C q̇ + g`, the tip placement, J, `J̇`, `J̇ q̇`.
pub fn compute_all_terms(model: &RobotModel, data: &mut Data, q: &[f64], qd: &[f64]) -> Result<(), StateError> {
    check(model, data, &[("q", q), ("qd", qd)])?;
    k::compute_all_terms(model, data, q, qd);
    let d = &*data;
    for (what, v) in [
        ("mass matrix", d.mass_matrix.as_slice()),
        ("Coriolis matrix", d.coriolis_matrix.as_slice()),
        ("nonlinear effects", d.nonlinear_effects.as_slice()),
        ("Jacobian", d.jacobian.as_slice()),
    ] {
        finite(what, &(), v)?;
    }
    Ok(())
}
