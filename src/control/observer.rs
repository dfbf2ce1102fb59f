//! The generalized-momentum observer of the external joint torque (De Luca and Mattone 2003;
//! De Luca et al. 2006; `extensions.md`, "External torque: the momentum observer"):
//!
//! ```text
//! p = M(q) q̇,    ṗ = τ_a + τ_ext + C(q, q̇)ᵀq̇ − g(q)        (Ṁ = C + Cᵀ)
//! r(t) = K_O ( p(t) − p(0) − ∫₀ᵗ (τ_a + Cᵀq̇ − g + r) ds )   ⇒   ṙ = K_O (τ_ext − r)
//! ```
//!
//! In discrete time, at the samples k the controller has: `τ_a` is held over each period (its
//! integral is exact), `Cᵀq̇ − g` and `r` are integrated by the trapezoidal rule, which makes
//! `r` implicit in itself and solved in closed form:
//!
//! ```text
//! I′ = I_{k−1} + h τ_a,k−1 + h/2 (β_{k−1} + β_k) + h/2 r_{k−1}        β = Cᵀq̇ − g
//! r_k = K_O (p_k − p_0 − I′) / (1 + K_O h/2),      I_k = I′ + h/2 r_k
//! ```
//!
//! so that `r_k − r_{k−1} = K_O (∫τ_ext − h/2 (r_{k−1} + r_k))`: the trapezoidal (Tustin)
//! discretisation of the first-order filter of the true external torque. It needs no joint
//! accelerations and no force sensor. Allocation-free after [`MomentumObserver::new`].

use crate::model::Data;
use nalgebra::DVector;
use serde::{Deserialize, Serialize};

use super::reaction::FaultReaction;

/// Collision detection on the observer's residual.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CollisionDetection {
    /// The flag fires when ‖r‖ exceeds this [N m].
    pub threshold: f64,
    /// What the arm does when it fires (none: only the flag). The engine switches the arm to
    /// this reaction, as on a fault, until the fault is cleared.
    #[serde(default)]
    pub reaction: Option<FaultReaction>,
}

/// The observer's state.
#[derive(Clone, Debug)]
pub(crate) struct MomentumObserver {
    pub gain: f64,
    /// p(0), I, r, β at the last sample, and whether a first sample was taken.
    p0: DVector<f64>,
    integral: DVector<f64>,
    pub residual: DVector<f64>,
    beta: DVector<f64>,
    p: DVector<f64>,
    beta_now: DVector<f64>,
    started: bool,
}

impl MomentumObserver {
    pub fn new(n: usize, gain: f64) -> Self {
        let z = || DVector::zeros(n);
        Self {
            gain,
            p0: z(),
            integral: z(),
            residual: z(),
            beta: z(),
            p: z(),
            beta_now: z(),
            started: false,
        }
    }

    /// The sample at `qd` with `data` holding M, C, g at it; `held` is the torque applied over
    /// the period `h` that just ended (ignored at the first sample, which only sets p(0)).
    pub fn update(&mut self, data: &Data, qd: &[f64], held: &DVector<f64>, h: f64) {
        let qdv = nalgebra::DVectorView::from_slice(qd, qd.len());
        self.p.gemv(1.0, &data.mass_matrix, &qdv, 0.0);
        self.beta_now.gemv_tr(1.0, &data.coriolis_matrix, &qdv, 0.0);
        self.beta_now -= &data.gravity_torque;
        if !self.started {
            self.p0.copy_from(&self.p);
            self.integral.fill(0.0);
            self.residual.fill(0.0);
            self.beta.copy_from(&self.beta_now);
            self.started = true;
            return;
        }
        let k = self.gain;
        for i in 0..qd.len() {
            let i_prime = self.integral[i] + h * held[i] + 0.5 * h * (self.beta[i] + self.beta_now[i]) + 0.5 * h * self.residual[i];
            let r = k * (self.p[i] - self.p0[i] - i_prime) / (1.0 + 0.5 * k * h);
            self.integral[i] = i_prime + 0.5 * h * r;
            self.residual[i] = r;
        }
        self.beta.copy_from(&self.beta_now);
    }

    /// Forgets the samples so far: the next update sets p(0) again, with r = 0.
    pub fn restart(&mut self) {
        self.started = false;
    }

    /// Copies another observer's state without allocating.
    pub fn copy_from(&mut self, other: &Self) {
        self.gain = other.gain;
        self.p0.copy_from(&other.p0);
        self.integral.copy_from(&other.integral);
        self.residual.copy_from(&other.residual);
        self.beta.copy_from(&other.beta);
        self.started = other.started;
    }
}
