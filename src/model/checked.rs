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

/// Forward kinematics: body placements and motion subspaces; with `qd`, also the twists.
pub fn forward_kinematics(model: &RobotModel, data: &mut Data, q: &[f64], qd: Option<&[f64]>) -> Result<(), StateError> {
    check(model, data, &[("q", q)])?;
    if let Some(qd) = qd {
        check(model, data, &[("qd", qd)])?;
    }
    k::forward_kinematics(model, data, q, qd);
    Ok(())
}

/// The mass matrix `M(q)` (composite rigid body algorithm).
pub fn mass_matrix<'d>(model: &RobotModel, data: &'d mut Data, q: &[f64]) -> Result<&'d DMatrix<f64>, StateError> {
    check(model, data, &[("q", q)])?;
    Ok(k::mass_matrix(model, data, q))
}

/// The Christoffel-consistent Coriolis matrix `C(q, q̇)`, with `Ṁ = C + Cᵀ`.
pub fn coriolis_matrix<'d>(model: &RobotModel, data: &'d mut Data, q: &[f64], qd: &[f64]) -> Result<&'d DMatrix<f64>, StateError> {
    check(model, data, &[("q", q), ("qd", qd)])?;
    Ok(k::coriolis_matrix(model, data, q, qd))
}

/// The gravity torque `g(q)`.
pub fn gravity_torque<'d>(model: &RobotModel, data: &'d mut Data, q: &[f64]) -> Result<&'d DVector<f64>, StateError> {
    check(model, data, &[("q", q)])?;
    Ok(k::gravity_torque(model, data, q))
}

/// `C(q, q̇) q̇ + g(q)` (RNEA at q̈ = 0).
pub fn nonlinear_effects<'d>(model: &RobotModel, data: &'d mut Data, q: &[f64], qd: &[f64]) -> Result<&'d DVector<f64>, StateError> {
    check(model, data, &[("q", q), ("qd", qd)])?;
    Ok(k::nonlinear_effects(model, data, q, qd))
}

/// Inverse dynamics `τ = M q̈ + C q̇ + g` (RNEA).
pub fn inverse_dynamics<'d>(model: &RobotModel, data: &'d mut Data, q: &[f64], qd: &[f64], qdd: &[f64]) -> Result<&'d DVector<f64>, StateError> {
    check(model, data, &[("q", q), ("qd", qd), ("qdd", qdd)])?;
    Ok(k::inverse_dynamics(model, data, q, qd, qdd))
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
pub fn forward_dynamics<'d>(model: &RobotModel, data: &'d mut Data, q: &[f64], qd: &[f64], tau: &[f64]) -> Result<&'d DVector<f64>, ForwardDynamicsError> {
    check(model, data, &[("q", q), ("qd", qd), ("tau", tau)])?;
    Ok(k::forward_dynamics(model, data, q, qd, tau)?)
}

/// The kinetic energy `½ q̇ᵀ M(q) q̇`.
pub fn kinetic_energy(model: &RobotModel, data: &mut Data, q: &[f64], qd: &[f64]) -> Result<f64, StateError> {
    check(model, data, &[("q", q), ("qd", qd)])?;
    Ok(k::kinetic_energy(model, data, q, qd))
}

/// The tip's geometric Jacobian `[v; ω] = J q̇` (world frame).
pub fn jacobian<'d>(model: &RobotModel, data: &'d mut Data, q: &[f64]) -> Result<&'d Matrix6xX<f64>, StateError> {
    check(model, data, &[("q", q)])?;
    Ok(k::jacobian(model, data, q))
}

/// `J̇(q, q̇)` of the tip Jacobian (also sets the Jacobian and `J̇ q̇`).
pub fn jacobian_time_derivative<'d>(model: &RobotModel, data: &'d mut Data, q: &[f64], qd: &[f64]) -> Result<&'d Matrix6xX<f64>, StateError> {
    check(model, data, &[("q", q), ("qd", qd)])?;
    Ok(k::jacobian_time_derivative(model, data, q, qd))
}

/// Everything from one kinematics pass: M, C, g, `C q̇ + g`, the tip placement, J, `J̇`, `J̇ q̇`.
pub fn compute_all_terms(model: &RobotModel, data: &mut Data, q: &[f64], qd: &[f64]) -> Result<(), StateError> {
    check(model, data, &[("q", q), ("qd", qd)])?;
    k::compute_all_terms(model, data, q, qd);
    Ok(())
}
