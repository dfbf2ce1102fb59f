//! The sampled controller's memory of the previous sample, and how a period's books are closed
//! at the next sample (`controller.md`, "Discrete time"): x̂₂ is re-based on the measured
//! displacement Δq, and the energy the held torque delivered beyond what the controller's
//! storage gave up, `δ = ΔS_c + τ_cᵀΔq`, is debited from the tank when positive.

use super::params::ControllerParams;
use super::small::gemm_by_columns;
use super::state::ControllerState;
use nalgebra::{DMatrix, DVector};

/// What the next sample needs of the previous one. Written only when a step succeeds.
#[derive(Clone, Debug)]
pub(crate) struct SampleMemory {
    /// q and x̂₂ at the previous sample.
    pub q: DVector<f64>,
    pub null_state: DVector<f64>,
    /// Zᵀ (n × r) and N (r × n) at the previous sample, whose product Pᵀ = ZᵀN the re-base
    /// needs only while α < 1.
    pub zt: DMatrix<f64>,
    pub nmat: DMatrix<f64>,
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
    /// For `n` joints and a null-space base of `r` columns.
    pub fn new(n: usize, r: usize) -> Self {
        Self {
            q: DVector::zeros(n),
            null_state: DVector::zeros(n),
            zt: DMatrix::zeros(n, r),
            nmat: DMatrix::zeros(r, n),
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
    /// along the actual motion, instead of the velocity at the period's start). Pᵀ = ZᵀN is
    /// formed in `pt` (n × n) only where its term can change a bit of x̂₂ (see
    /// [`Self::projection_term_is_void`]).
    pub fn rebase_null_state(&self, st: &mut ControllerState, dq: &DVector<f64>, drift_gain: f64, pt: &mut DMatrix<f64>) {
        let a = self.alpha;
        st.null_state.as_mut_slice().copy_from_slice(self.null_state.as_slice());
        if !self.projection_term_is_void(dq) {
            gemm_by_columns(pt, 1.0, &self.zt, &self.nmat, 0.0);
            st.null_state.gemv(1.0 - a, pt, dq, 1.0);
        }
        // nalgebra's axpy, `a·Δq + x̂₂`, then the drift term, entry by entry.
        let h_rho = a * self.dt * drift_gain;
        let (x, dq, q, x0) = (
            st.null_state.as_mut_slice(),
            dq.as_slice(),
            self.q.as_slice(),
            self.null_state.as_slice(),
        );
        assert!(x.len() == dq.len() && dq.len() == q.len() && q.len() == x0.len());
        for i in 0..x.len() {
            x[i] += a * dq[i];
            x[i] += h_rho * (q[i] - x0[i]);
        }
    }

    /// True where `x̂₂⁻ + (1 − α) Pᵀ Δq`, as nalgebra's `gemv` forms it (`y ← (1 − α)Pᵢⱼ Δqⱼ + 1·y`
    /// column by column), is x̂₂⁻ to the bit, so the product can be skipped: at α = 1 every term
    /// is `+0 · Pᵢⱼ · Δqⱼ`, a zero (Pᵀ and Δq finite: |Zᵀ|, |N| < 10¹⁰⁰ bound every |Pᵢⱼ|), and a
    /// zero added to y leaves it unchanged unless y is −0 (`−0 + +0 = +0`).
    fn projection_term_is_void(&self, dq: &DVector<f64>) -> bool {
        const BOUND: f64 = 1e100;
        let bounded = |xs: &[f64]| xs.iter().fold(true, |ok, x| ok & (x.abs() < BOUND));
        self.alpha == 1.0
            && !self
                .null_state
                .as_slice()
                .iter()
                .fold(false, |neg, y| neg | (y.to_bits() == (-0.0f64).to_bits()))
            && crate::model::linalg::finite(dq.as_slice())
            && bounded(self.zt.as_slice())
            && bounded(self.nmat.as_slice())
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::tank::{EnergyTank, TankParams};
    use nalgebra::{Quaternion, Vector3};

    fn state(n: usize) -> ControllerState {
        ControllerState {
            null_state: DVector::zeros(n),
            tank: EnergyTank::new(&TankParams::default()),
            unpaid_energy: 0.0,
            primary_target: Vector3::zeros(),
            primary_orientation: Quaternion::identity(),
            null_target: DVector::zeros(n),
            applied_torque: DVector::zeros(n),
            saturation_energy: 0.0,
            level_state: DVector::zeros(0),
        }
    }

    /// The re-base as it was written before the product was made lazy: Pᵀ = ZᵀN always formed.
    fn rebase_with_product(mem: &SampleMemory, dq: &DVector<f64>, drift_gain: f64) -> DVector<f64> {
        let mut st = state(dq.len());
        let mut pt = DMatrix::zeros(dq.len(), dq.len());
        gemm_by_columns(&mut pt, 1.0, &mem.zt, &mem.nmat, 0.0);
        st.null_state.copy_from(&mem.null_state);
        st.null_state.gemv(1.0 - mem.alpha, &pt, dq, 1.0);
        st.null_state.axpy(mem.alpha, dq, 1.0);
        let h_rho = mem.alpha * mem.dt * drift_gain;
        for i in 0..dq.len() {
            st.null_state[i] += h_rho * (mem.q[i] - mem.null_state[i]);
        }
        st.null_state
    }

    /// Skipping Pᵀ at α = 1 gives x̂₂ to the bit, also where x̂₂⁻ holds −0, where Δq is −0 or
    /// not finite and where Zᵀ or N is huge or not finite (those take the product). A −0 of
    /// x̂₂⁻ reaches the result only through a drift gain of −0 (which the parameters accept).
    #[test]
    fn lazy_projection_is_the_product_to_the_bit() {
        let (n, r) = (4, 2);
        let mut mem = SampleMemory::new(n, r);
        mem.zt = DMatrix::from_fn(n, r, |i, j| ((i * 3 + j * 5) % 7) as f64 - 3.1);
        mem.nmat = DMatrix::from_fn(r, n, |i, j| 0.3 * ((i * 2 + j) % 5) as f64 - 0.55);
        mem.q = DVector::from_vec(vec![0.1, -0.0, 0.3, 0.0]);
        mem.dt = 1e-3;
        let mut cases = Vec::new();
        for alpha in [1.0, 0.5, 0.0] {
            for null_state in [vec![0.2, -0.0, 0.0, -1.5], vec![0.2, 0.7, 0.0, -1.5]] {
                for dq in [vec![1e-4, -0.0, 0.0, -2e-4], vec![1e-4, f64::INFINITY, 0.0, 1.0], vec![f64::NAN; 4]] {
                    for (z, nm) in [(None, None), (Some(1e300), None), (None, Some(1e308)), (None, Some(f64::NAN))] {
                        cases.push((alpha, null_state.clone(), dq.clone(), z, nm));
                    }
                }
            }
        }
        for (alpha, null_state, dq, z, nm) in cases {
            let mut m = mem.clone();
            m.alpha = alpha;
            m.null_state = DVector::from_vec(null_state);
            if let Some(v) = z {
                m.zt[(1, 1)] = v;
            }
            if let Some(v) = nm {
                m.nmat[(0, 2)] = v;
            }
            let dq = DVector::from_vec(dq);
            let mut st = state(n);
            let mut pt = DMatrix::zeros(n, n);
            for drift_gain in [2.0, -0.0] {
                m.rebase_null_state(&mut st, &dq, drift_gain, &mut pt);
                let want = rebase_with_product(&m, &dq, drift_gain);
                // Any NaN equals any NaN: the bits of a NaN that arithmetic makes are unspecified.
                let bits = |v: &DVector<f64>| {
                    v.iter()
                        .map(|x| if x.is_nan() { u64::MAX } else { x.to_bits() })
                        .collect::<Vec<_>>()
                };
                assert_eq!(
                    bits(&st.null_state),
                    bits(&want),
                    "α {alpha}, ρ {drift_gain}, x̂₂⁻ {:?}, Δq {dq:?}",
                    m.null_state
                );
            }
        }
    }
}
