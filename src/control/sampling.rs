//! The sampled controller's memory of the previous sample, and how a period's books are closed
//! at the next sample (`controller.md`, "Discrete time"): x̂₂ is re-based on the measured
//! displacement Δq, and the energy the held torque delivered beyond what the controller's
//! storage gave up, `δ = ΔS_c + τ_cᵀΔq`, is debited from the tank when positive.

use super::params::ControllerParams;
use super::state::ControllerState;
use nalgebra::{DMatrix, DVector};

/// What the next sample needs of the previous one. Written only when a step succeeds.
#[derive(Clone, Debug)]
pub(crate) struct SampleMemory {
    /// q and x̂₂ at the previous sample.
    pub q: DVector<f64>,
    pub null_state: DVector<f64>,
    /// Pᵀ = ZᵀN at the previous sample.
    pub pt: DMatrix<f64>,
    /// τ_c = τ_law − g(q) of the law over the period, and τ_a − τ_law (the limits' part of the
    /// held torque).
    pub tau_c: DVector<f64>,
    pub tau_sat: DVector<f64>,
    /// α of the previous sample and the period length.
    pub alpha: f64,
    pub dt: f64,
    /// S_c at the previous sample.
    pub storage: f64,
    /// False before the first sample.
    pub valid: bool,
    /// The middle levels' part (`hierarchy.md`).
    pub levels: super::hierarchy::LevelMemory,
}

impl SampleMemory {
    pub fn new(n: usize) -> Self {
        Self {
            q: DVector::zeros(n),
            null_state: DVector::zeros(n),
            pt: DMatrix::zeros(n, n),
            tau_c: DVector::zeros(n),
            tau_sat: DVector::zeros(n),
            alpha: 1.0,
            dt: 0.0,
            storage: 0.0,
            valid: false,
            levels: super::hierarchy::LevelMemory::new(0, n, 0, 0),
        }
    }

    /// With room for middle levels of `rows` rows in all, internal states of `state_len`
    /// entries, and `levels` levels.
    pub fn with_levels(mut self, rows: usize, state_len: usize, levels: usize) -> Self {
        self.levels = super::hierarchy::LevelMemory::new(rows, self.q.len(), state_len, levels);
        self
    }

    /// Re-bases x̂₂ of `st` on the displacement `dq = q − q⁻` measured now:
    /// `x̂₂ = x̂₂⁻ + ((1 − α) Pᵀ + α I) Δq + α h ρ (q⁻ − x̂₂⁻)` (the passive flow and the coupling
    /// along the actual motion, instead of the velocity at the period's start).
    pub fn rebase_null_state(&self, st: &mut ControllerState, dq: &DVector<f64>, drift_gain: f64) {
        let a = self.alpha;
        st.null_state.copy_from(&self.null_state);
        st.null_state.gemv(1.0 - a, &self.pt, dq, 1.0);
        st.null_state.axpy(a, dq, 1.0);
        let h_rho = a * self.dt * drift_gain;
        for i in 0..st.null_state.len() {
            st.null_state[i] += h_rho * (self.q[i] - self.null_state[i]);
        }
    }

    /// Debits `δ = S_c − S_c⁻ + τ_cᵀΔq` from the tanks of `st` when positive (the null-space
    /// level's tank first), never below S_min. Returns the energy debited and the part the tank
    /// could not pay.
    pub fn debit_delivered_energy(
        &self,
        st: &mut ControllerState,
        params: &ControllerParams,
        storage: f64,
        dq: &DVector<f64>,
    ) -> (f64, f64) {
        let tank = &params.tank;
        let delivered = self.tau_c.dot(dq);
        let delta = storage - self.storage + delivered;
        if delta <= 0.0 {
            return (0.0, 0.0);
        }
        let owed = st.tank.debit(tank, delta);
        (delta - owed, owed)
    }

    /// Settles `moved = (τ_a − τ_law)ᵀΔq`, what the torque limits delivered over the period
    /// beyond the law's plan: debited when positive (the null-space level's tank first, never
    /// below S_min), credited when negative (up to S_max; the rest is dissipated). Returns the
    /// part of a debit the tanks could not pay.
    pub fn settle_saturation(&self, st: &mut ControllerState, params: &ControllerParams, moved: f64) -> f64 {
        if moved > 0.0 {
            st.tank.debit(&params.tank, moved)
        } else {
            if moved < 0.0 {
                st.tank.credit(&params.tank, -moved);
            }
            0.0
        }
    }
}
