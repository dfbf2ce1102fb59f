//! The safe reactions of an arm whose controller cannot run (an error, a fault, a detected
//! collision). Both are passive with respect to the arm's kinetic energy alone:
//! with τ = g(q) − D_h q̇ and D_h symmetric positive semi-definite,
//! `d/dt ½q̇ᵀMq̇ = −q̇ᵀD_h q̇ + q̇ᵀτ_ext`.

use crate::model::dynamics::{gravity_torque, mass_matrix};
use crate::model::linalg::{cholesky_in_place, cholesky_solve};
use crate::model::{Data, RobotModel};
use nalgebra::DVector;
use serde::{Deserialize, Serialize};

/// What an arm does when its controller cannot run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum FaultReaction {
    /// Gravity compensation only: the arm floats.
    Float,
    /// Gravity compensation and joint damping D (N m s/rad, N s/m), discretised implicitly
    /// over the sampling period h: `τ = g(q) − D q̇⁺` with `q̇⁺ = (M + hD)⁻¹ M q̇`, the velocity
    /// the damper leaves at the end of the period (backward Euler, as MuJoCo's implicit
    /// integrator treats joint damping). The arm brakes, stably for every D on a plant at
    /// least half as heavy as the model (the engines' arms are the model, plus armature): each
    /// mode of M with inertia μ keeps the fraction μ/(μ + hD) of its velocity per period. (The damper
    /// `−D q̇` held over h is stable only for h·D·λ_max(M⁻¹) < 2: 30 N m s/rad flung the Panda,
    /// whose wrist is light, off to infinity.) As h → 0 this is `−D q̇`.
    Brake {
        /// Joint damping D [N m s/rad, N s/m], ≥ 0.
        damping: f64,
    },
}

impl Default for FaultReaction {
    /// Braking with 0.5 N m s/rad.
    fn default() -> Self {
        FaultReaction::Brake { damping: 0.5 }
    }
}

impl FaultReaction {
    /// Checks the damping: finite and ≥ 0.
    pub fn validate(&self) -> Result<(), crate::error::FieldError> {
        match self {
            FaultReaction::Float => Ok(()),
            FaultReaction::Brake { damping } => crate::error::check_range("damping", *damping, 0.0, crate::limits::MAX_GAIN, " N m s/rad"),
        }
    }

    /// The reaction torque at (q, q̇), to be held over the sampling period `dt`, into `tau`
    /// (zero where the state is not finite, so a diverged engine gets no torque at all; gravity
    /// compensation alone where M + hD is not positive definite). Allocates nothing.
    pub fn torque(&self, model: &RobotModel, data: &mut Data, q: &[f64], qd: &[f64], dt: f64, tau: &mut DVector<f64>) {
        if !q.iter().chain(qd).all(|x| x.is_finite()) {
            tau.fill(0.0);
            return;
        }
        // The damping of a brake whose q̇⁺ is in data.qdd.
        let brake = match *self {
            FaultReaction::Brake { damping } if damping > 0.0 => {
                implicit_damper_velocity(model, data, q, qd, damping * dt).then_some(damping)
            }
            _ => None,
        };
        tau.copy_from(gravity_torque(model, data, q));
        if let Some(damping) = brake {
            for i in 0..tau.len() {
                tau[i] -= damping * data.qdd[i];
            }
        }
        if !tau.iter().all(|x| x.is_finite()) {
            tau.fill(0.0);
        }
    }
}

/// `q̇⁺ = (M + hD)⁻¹ M q̇` into `data.qdd` (the factor of M + hD in `data.mass_matrix_cholesky`),
/// `hd` = h·D; false if M + hD is not positive definite.
fn implicit_damper_velocity(model: &RobotModel, data: &mut Data, q: &[f64], qd: &[f64], hd: f64) -> bool {
    let n = qd.len();
    mass_matrix(model, data, q);
    data.qdd
        .gemv(1.0, &data.mass_matrix, &nalgebra::DVectorView::from_slice(qd, n), 0.0);
    data.mass_matrix_cholesky.copy_from(&data.mass_matrix);
    for i in 0..n {
        data.mass_matrix_cholesky[(i, i)] += hd;
    }
    if cholesky_in_place(&mut data.mass_matrix_cholesky, n).is_err() {
        return false;
    }
    cholesky_solve(&data.mass_matrix_cholesky, &mut data.qdd);
    true
}
