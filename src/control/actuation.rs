//! Torque and torque-rate limits of the actuators, inside the tank's books (`extensions.md`,
//! "Torque and torque-rate limits").
//!
//! The law gives `τ_law`; the plant receives
//!
//! ```text
//! τ_a,i = clamp(τ_law,i, max(−τ_max,i, τ_a,i⁻ − ρ_i Δt), min(τ_max,i, τ_a,i⁻ + ρ_i Δt))
//! ```
//!
//! (`τ_a⁻` the torque applied over the previous period). The law's storage balance assumed
//! `τ_law`; the plant's kinetic energy changes with `τ_a`, so
//! `dS_o/dt = q̇ᵀτ_ext − dissipation + q̇ᵀ(τ_a − τ_law)`. The last term is settled through the
//! tank: the flow `−q̇ᵀ(τ_a − τ_law)` on the reference engine, and on a sampled plant the energy
//! `δ_sat = (τ_a − τ_law)ᵀΔq` that the held torques moved over the period, at the next sample —
//! debited when positive, credited (up to S_max) when negative. What the tank cannot pay is
//! unpaid energy.

use crate::error::FieldError;
use crate::model::RobotModel;
use nalgebra::DVector;
use serde::{Deserialize, Serialize};

/// One value for every joint, or one per joint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum JointValues {
    /// The same value for every joint.
    Uniform(f64),
    /// One value per joint, in the model's joint order.
    PerJoint(Vec<f64>),
}

/// Where the effort limits come from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum EffortLimits {
    /// The model's `<limit effort>` (a joint without one is not limited).
    Urdf,
    /// Given here [N m]: overrides the URDF.
    Uniform(f64),
    /// Given per joint, in the model's joint order [N m]: overrides the URDF.
    PerJoint(Vec<f64>),
}

/// The actuators' limits. The default limits nothing, and then the controller's path is the
/// unlimited one, unchanged.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TorqueLimits {
    /// `|τ_a,i| ≤ τ_max,i` [N m].
    #[serde(default)]
    pub effort: Option<EffortLimits>,
    /// `|τ_a,k − τ_a,k−1| ≤ ρ_i Δt` [N m/s] (the Panda: 1000 N m/s). The first period starts
    /// from `g(q₀)`.
    #[serde(default)]
    pub rate: Option<JointValues>,
    /// Settle `q̇ᵀ(τ_a − τ_law)` through the tank (default). `false` only shows what clipping
    /// alone does to passivity.
    #[serde(default = "yes")]
    pub settle: bool,
}

fn yes() -> bool {
    true
}

impl Default for TorqueLimits {
    fn default() -> Self {
        Self {
            effort: None,
            rate: None,
            settle: true,
        }
    }
}

impl TorqueLimits {
    /// True if any limit is set.
    pub fn any(&self) -> bool {
        self.effort.is_some() || self.rate.is_some()
    }

    /// Checks the numbers for a robot with `n` joints: finite and > 0, one per joint.
    pub fn validate(&self, n: usize) -> Result<(), FieldError> {
        let values = |field: &str, v: &[f64], unit: &str| -> Result<(), FieldError> {
            if v.len() != n {
                return Err(FieldError::new(field, format!("has {} entries, expected {n}", v.len())));
            }
            for (i, x) in v.iter().enumerate() {
                crate::error::check_range(&format!("{field}[{i}]"), *x, 0.0, crate::limits::MAX_GAIN, unit)?;
                if *x <= 0.0 {
                    return Err(FieldError::new(format!("{field}[{i}]"), format!("{x} must be > 0")));
                }
            }
            Ok(())
        };
        match &self.effort {
            None | Some(EffortLimits::Urdf) => {}
            Some(EffortLimits::Uniform(x)) => values("limits.effort", &vec![*x; n], " N m")?,
            Some(EffortLimits::PerJoint(v)) => values("limits.effort", v, " N m")?,
        }
        match &self.rate {
            None => {}
            Some(JointValues::Uniform(x)) => values("limits.rate", &vec![*x; n], " N m/s")?,
            Some(JointValues::PerJoint(v)) => values("limits.rate", v, " N m/s")?,
        }
        Ok(())
    }
}

/// The limits resolved for a model: `τ_max` and `ρ` per joint (infinite where unlimited).
#[derive(Clone, Debug)]
pub(crate) struct Actuation {
    pub effort: DVector<f64>,
    pub rate: DVector<f64>,
    pub settle: bool,
}

impl Actuation {
    /// `None` when nothing is limited (the unlimited path).
    pub fn new(limits: &TorqueLimits, model: &RobotModel) -> Option<Self> {
        if !limits.any() {
            return None;
        }
        let n = model.nq();
        let effort = match &limits.effort {
            None => DVector::from_element(n, f64::INFINITY),
            Some(EffortLimits::Urdf) => DVector::from_iterator(n, model.joints().iter().map(|j| j.limits.effort)),
            Some(EffortLimits::Uniform(x)) => DVector::from_element(n, *x),
            Some(EffortLimits::PerJoint(v)) => DVector::from_column_slice(v),
        };
        let rate = match &limits.rate {
            None => DVector::from_element(n, f64::INFINITY),
            Some(JointValues::Uniform(x)) => DVector::from_element(n, *x),
            Some(JointValues::PerJoint(v)) => DVector::from_column_slice(v),
        };
        Some(Self {
            effort,
            rate,
            settle: limits.settle,
        })
    }

    /// `τ_a` from `τ_law` within the effort limits and the rate window around `previous` over
    /// `dt` (the effort limit wins where the two do not meet). Returns the power-like product
    /// `Σ (τ_a − τ_law)ᵢ wᵢ` with `w` (q̇ for the power, 0 for none).
    pub fn limit(&self, law: &DVector<f64>, previous: &DVector<f64>, dt: f64, applied: &mut DVector<f64>, w: &[f64]) -> f64 {
        let mut p = 0.0;
        for i in 0..law.len() {
            let (e, r) = (self.effort[i], self.rate[i] * dt);
            let lo = (previous[i] - r).max(-e);
            let hi = (previous[i] + r).min(e);
            let tau = law[i].max(lo).min(hi).max(-e).min(e);
            applied[i] = tau;
            p += (tau - law[i]) * w[i];
        }
        p
    }
}
