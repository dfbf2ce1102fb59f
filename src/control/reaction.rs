//! The safe reactions of an arm whose controller cannot run (an error, a fault, a detected
//! collision). Both are passive with respect to the arm's kinetic energy alone:
//! with τ = g(q) − D q̇, `d/dt ½q̇ᵀMq̇ = −q̇ᵀDq̇ + q̇ᵀτ_ext`.

use crate::model::dynamics::gravity_torque;
use crate::model::{Data, RobotModel};
use nalgebra::DVector;
use serde::{Deserialize, Serialize};

/// What an arm does when its controller cannot run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum FaultReaction {
    /// Gravity compensation only: the arm floats.
    Float,
    /// Gravity compensation and joint damping `−D q̇` (D in N m s/rad, N s/m): the arm brakes.
    Brake {
        /// Joint damping D [N m s/rad, N s/m], ≥ 0.
        damping: f64,
    },
}

impl Default for FaultReaction {
    /// Braking with 0.5 N m s/rad: a damper held over a sampling period h is stable only for
    /// h·D·λ_max(M⁻¹) < 2, and the point-mass 4R arm has λ_max ≈ 1.8e3 at 1 ms.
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

    /// The reaction torque at (q, q̇) into `tau` (zero where the state is not finite, so a
    /// diverged engine gets no torque at all). Allocates nothing.
    pub fn torque(&self, model: &RobotModel, data: &mut Data, q: &[f64], qd: &[f64], tau: &mut DVector<f64>) {
        if !q.iter().chain(qd).all(|x| x.is_finite()) {
            tau.fill(0.0);
            return;
        }
        tau.copy_from(gravity_torque(model, data, q));
        if let FaultReaction::Brake { damping } = self {
            for i in 0..tau.len() {
                tau[i] -= damping * qd[i];
            }
        }
        if !tau.iter().all(|x| x.is_finite()) {
            tau.fill(0.0);
        }
    }
}
