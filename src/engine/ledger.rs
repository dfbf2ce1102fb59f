//! The energy ledger of an arm on a sampled plant: storage, port work, and what is left over.
//!
//! Every period k it books, at the period's start, `S_o(t_k) − S_o(0) − W_ext(t_k)` (the
//! residual; passivity holds from any start time, so its largest rise over any interval is the
//! energy made), and closes the previous period's engine books,
//! `ΔKE − τ_cᵀΔq − W_ext` with τ_c = τ − g(q) the held torque less gravity: what the plant's
//! integrator, contact handling and model mismatch made or lost. The rest of the residual is the
//! controller's own balance `ΔS_c + τ_cᵀΔq`. With the controller's momentum observer it also
//! keeps the books a real robot can keep, from the estimate alone: `W_est = Σ r_kᵀΔq_k` and
//! `S_o − S_o(0) − W_est`. Allocation-free after [`EnergyLedger::new`].

use super::LedgerEntry;
use crate::control::Diagnostics;
use crate::error::FieldError;
use nalgebra::{DVector, Vector3};

/// What one period did to the arm from outside: port work and forces.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PeriodWork {
    /// Port work of the pushes over the period \[J\].
    pub push: f64,
    /// Port work of the contacts over the period \[J\].
    pub contact: f64,
    /// Total push force on the arm, world frame \[N\].
    pub push_force: Vector3<f64>,
    /// Total contact force on the arm, world frame \[N\].
    pub contact_force: Vector3<f64>,
    /// Where the pushes act: force-weighted mean of their points, world \[m\].
    pub push_point: Vector3<f64>,
    /// Where the contacts act: force-weighted mean of their points, world \[m\].
    pub contact_point: Vector3<f64>,
}

/// The running books of one arm.
#[derive(Clone, Debug)]
pub struct EnergyLedger {
    initial_total_energy: Option<f64>,
    work_push: f64,
    work_contact: f64,
    engine_residual: f64,
    /// The last period's start: kinetic energy, q, τ_c and the work done during it.
    prev_kinetic: f64,
    prev_q: DVector<f64>,
    prev_tau_c: DVector<f64>,
    prev_work: f64,
    has_prev: bool,
    /// Σ r_kᵀ(q_k − q_{k−1}) of the observer's estimate.
    work_estimate: f64,
}

impl EnergyLedger {
    /// The number of joints these books are for.
    pub fn nq(&self) -> usize {
        self.prev_q.len()
    }

    /// Empty books for an arm with `n` joints (the only allocation).
    pub fn new(n: usize) -> Self {
        Self {
            initial_total_energy: None,
            work_push: 0.0,
            work_contact: 0.0,
            engine_residual: 0.0,
            prev_kinetic: 0.0,
            prev_q: DVector::zeros(n),
            prev_tau_c: DVector::zeros(n),
            prev_work: 0.0,
            has_prev: false,
            work_estimate: 0.0,
        }
    }

    /// Books the start of period k: the controller's record `d` at `q`, the torque `held` over
    /// the period and the gravity torque `gravity` at `q`, and what the period did from outside;
    /// refused (the books unchanged) when a vector is not of the books' length or a number is
    /// not finite (one NaN would stay in the running sums for good).
    pub fn book(
        &mut self,
        d: &Diagnostics,
        q: &[f64],
        held: &DVector<f64>,
        gravity: &DVector<f64>,
        period: &PeriodWork,
    ) -> Result<LedgerEntry, crate::error::FieldError> {
        let n = self.nq();
        let lengths = [
            ("q", q.len()),
            ("held", held.len()),
            ("gravity", gravity.len()),
            ("d.external_torque_estimate", d.external_torque_estimate.len()),
        ];
        if let Some((field, len)) = lengths.into_iter().find(|(_, len)| *len != n) {
            return Err(crate::error::FieldError::new(
                field,
                format!("has {len} entries; the books are for {n} joints"),
            ));
        }
        check_finite_inputs(d, q, held, gravity, period)?;
        Ok(self.book_unchecked(d, q, held, gravity, period))
    }

    /// [`Self::book`] for vectors known to be of the books' length.
    pub(crate) fn book_unchecked(
        &mut self,
        d: &Diagnostics,
        q: &[f64],
        held: &DVector<f64>,
        gravity: &DVector<f64>,
        period: &PeriodWork,
    ) -> LedgerEntry {
        let s0 = *self.initial_total_energy.get_or_insert(d.total_energy);
        if self.has_prev {
            let (mut work, mut estimate) = (0.0, 0.0);
            for i in 0..q.len() {
                let dq = q[i] - self.prev_q[i];
                work += self.prev_tau_c[i] * dq;
                // r_k estimates the external torque of the period that just ended.
                estimate += d.external_torque_estimate[i] * dq;
            }
            self.engine_residual += d.kinetic_energy - self.prev_kinetic - work - self.prev_work;
            self.work_estimate += estimate;
        }
        let entry = LedgerEntry {
            external_work_push: self.work_push,
            external_work_contact: self.work_contact,
            energy_residual: d.total_energy - s0 - self.work_push - self.work_contact,
            engine_residual: self.engine_residual,
            push_force: period.push_force,
            contact_force: period.contact_force,
            push_point: period.push_point,
            contact_point: period.contact_point,
            external_work_estimate: self.work_estimate,
            energy_residual_estimate: d.total_energy - s0 - self.work_estimate,
        };
        self.work_push += period.push;
        self.work_contact += period.contact;
        self.prev_q.copy_from_slice(q);
        for i in 0..q.len() {
            self.prev_tau_c[i] = held[i] - gravity[i];
        }
        self.prev_kinetic = d.kinetic_energy;
        self.prev_work = period.push + period.contact;
        self.has_prev = true;
        entry
    }

    /// W_ext of the pushes and of the contacts booked so far \[J\].
    pub fn external_work(&self) -> (f64, f64) {
        (self.work_push, self.work_contact)
    }
}

/// The inputs of [`EnergyLedger::book`] are finite numbers, else the first that is not.
fn check_finite_inputs(
    d: &Diagnostics,
    q: &[f64],
    held: &DVector<f64>,
    gravity: &DVector<f64>,
    period: &PeriodWork,
) -> Result<(), FieldError> {
    let not_finite = |field: String, x: f64| Err(FieldError::new(field, format!("{} is not a finite number", crate::text::num(x))));
    for (what, v) in [("q", q), ("held", held.as_slice()), ("gravity", gravity.as_slice())] {
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return not_finite(format!("{what}[{i}]"), v[i]);
        }
    }
    if let Some(what) = d.first_non_finite() {
        return Err(FieldError::new(format!("d.{what}"), "is not a finite number"));
    }
    for (what, x) in [("push", period.push), ("contact", period.contact)] {
        if !x.is_finite() {
            return not_finite(format!("period.{what}"), x);
        }
    }
    let vectors = [
        ("push_force", &period.push_force),
        ("contact_force", &period.contact_force),
        ("push_point", &period.push_point),
        ("contact_point", &period.contact_point),
    ];
    for (what, v) in vectors {
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return not_finite(format!("period.{what}[{i}]"), v[i]);
        }
    }
    Ok(())
}
