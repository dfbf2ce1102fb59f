//! The plants the controller drives, each producing the same record, [`Sample`], once per control
//! period:
//!
//! - [`reference`]: RK4 on the model's own dynamics with the controller inside every stage
//!   (no external work: `W_ext = 0`);
//! - `rapier` (feature `rapier`): the rapier (f64) multibody with obstacles, pushes and contacts,
//!   and the energy ledger of [`ledger`]; what it is made of ([`scenery`], [`push`]) is plain
//!   data that every build can read and check.

pub(crate) mod ledger;
pub(crate) mod mjcf;
#[cfg(feature = "mujoco")]
pub(crate) mod mujoco;
pub(crate) mod push;
#[cfg(feature = "rapier")]
pub(crate) mod rapier;
pub(crate) mod reference;
pub(crate) mod scenery;

use crate::control::Diagnostics;
use nalgebra::{DVector, Vector3};

/// The energy books of one period, as the engine keeps them (see [`ledger::EnergyLedger`]).
#[derive(Clone, Debug, PartialEq)]
pub struct LedgerEntry {
    /// Port work `W_ext = Σ q̇ᵀτ_ext dt` done on the arm by pushes and by contacts since t = 0 \[J\].
    pub external_work_push: f64,
    /// Port work done on the arm by contacts since t = 0 \[J\].
    pub external_work_contact: f64,
    /// `S_o(t) − S_o(0) − W_ext(t)` \[J\]: what was made (positive) or dissipated (negative).
    pub energy_residual: f64,
    /// The engine's part of it, `Σ ΔKE − τ_cᵀΔq − W_ext` (τ_c = τ − g(q)): what the plant's
    /// integrator, its contact handling and the model mismatch made or lost \[J\]. The rest is
    /// the controller's balance `ΔS_c + τ_cᵀΔq`.
    pub engine_residual: f64,
    /// Total push force on the arm over the period, world frame \[N\].
    pub push_force: Vector3<f64>,
    /// Total contact force on the arm over the period, world frame \[N\].
    pub contact_force: Vector3<f64>,
    /// Where the pushes act: force-weighted mean of their points, world \[m\] (zero without force).
    pub push_point: Vector3<f64>,
    /// Where the contacts act: force-weighted mean of their points, world \[m\] (zero without
    /// force).
    pub contact_point: Vector3<f64>,
    /// The books a real robot can keep, from the momentum observer's estimate r instead of the
    /// engine's truth (zero without an observer): `W_est = Σ r_kᵀ(q_k − q_{k−1})` \[J\].
    pub external_work_estimate: f64,
    /// `S_o(t) − S_o(0) − W_est(t)` \[J\] (zero without an observer).
    pub energy_residual_estimate: f64,
}

impl LedgerEntry {
    /// Empty books: every number zero.
    pub const ZERO: LedgerEntry = LedgerEntry {
        external_work_push: 0.0,
        external_work_contact: 0.0,
        energy_residual: 0.0,
        engine_residual: 0.0,
        push_force: Vector3::new(0.0, 0.0, 0.0),
        contact_force: Vector3::new(0.0, 0.0, 0.0),
        push_point: Vector3::new(0.0, 0.0, 0.0),
        contact_point: Vector3::new(0.0, 0.0, 0.0),
        external_work_estimate: 0.0,
        energy_residual_estimate: 0.0,
    };

    /// The controller's part of the residual, `ΔS_c + τ_cᵀΔq` summed \[J\].
    pub fn controller_residual(&self) -> f64 {
        self.energy_residual - self.engine_residual
    }
}

/// One sample of a run: the state at the start of a control period, the controller's record of
/// it, and the engine's energy books. Every engine fills one preallocated `Sample` per period;
/// the report's column table reads every output column from it.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    /// Joint positions at the period's start [rad, m].
    pub q: DVector<f64>,
    /// Joint velocities at the period's start [rad/s, m/s].
    pub qd: DVector<f64>,
    /// The controller's record of its evaluation at this state.
    pub control: Diagnostics,
    /// The engine's energy books.
    pub ledger: LedgerEntry,
    /// The true external joint torque of the period [N m]: the engine's pushes and contacts
    /// (`Σ J_pᵀ f`; the reference engine's constant τ_ext).
    pub tau_ext: DVector<f64>,
    /// The controller had failed and the arm was under its safe reaction.
    pub fault: bool,
    /// Each person in the world (rapier scenes with `humans`; empty otherwise).
    pub people: Vec<PersonSample>,
}

/// One person in a sample: what the controller computed at the period's start and what the
/// arm's contacts did to the person over the period.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PersonSample {
    /// The controller's record: distance, effective and reduced mass, predicted energy, budget.
    pub control: crate::control::PersonRecord,
    /// The largest force of one link's contact on the person in a physics step of the period
    /// \[N\].
    pub contact_force: f64,
    /// Work of the contact forces on the person over the current contact \[J\] (zero outside
    /// contacts).
    pub energy_transferred: f64,
    /// A contact acted in the period.
    pub in_contact: bool,
    /// The person's position at the period's end, world \[m\].
    pub position: Vector3<f64>,
    /// The controller refused the person's motion at the period's start (out of range: the
    /// engine's person diverged); the run ends with it.
    pub motion_refused: bool,
}

impl Sample {
    /// An empty sample for a robot with `n` joints.
    pub fn zeros(n: usize) -> Self {
        Self {
            q: DVector::zeros(n),
            qd: DVector::zeros(n),
            control: Diagnostics::zeros(n),
            ledger: LedgerEntry::ZERO,
            tau_ext: DVector::zeros(n),
            fault: false,
            people: Vec::new(),
        }
    }

    /// Simulated time \[s\].
    pub fn t(&self) -> f64 {
        self.control.t
    }

    /// Every per-joint vector of the sample (its state, τ_ext, the controller's record) has `n`
    /// entries.
    // Read by the plugin (feature `bevy`).
    #[cfg_attr(not(feature = "bevy"), allow(dead_code))]
    pub(crate) fn fits(&self, n: usize) -> bool {
        self.q.len() == n && self.qd.len() == n && self.tau_ext.len() == n && self.control.fits(n)
    }

    /// The first quantity of the sample that is not finite, naming what diverged.
    pub fn first_non_finite(&self) -> Option<String> {
        for (what, v) in [("q", &self.q), ("qd", &self.qd), ("external torque", &self.tau_ext)] {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Some(format!("the engine's {what}[{i}] became {}", v[i]));
            }
        }
        if let Some(what) = self.control.first_non_finite() {
            return Some(format!("the controller's {what} became non-finite"));
        }
        let l = &self.ledger;
        let sums = [
            l.external_work_push,
            l.external_work_contact,
            l.energy_residual,
            l.engine_residual,
            l.external_work_estimate,
            l.energy_residual_estimate,
        ];
        if !sums
            .iter()
            .chain(l.push_force.iter())
            .chain(l.contact_force.iter())
            .all(|x| x.is_finite())
        {
            return Some("the energy ledger became non-finite (contact forces diverged)".into());
        }
        for (i, p) in self.people.iter().enumerate() {
            let c = &p.control;
            let numbers = [
                c.distance,
                c.approach_speed,
                c.reduced_mass,
                c.energy_predicted,
                c.damping,
                c.yield_force,
                p.contact_force,
                p.energy_transferred,
            ];
            if p.motion_refused || !numbers.iter().chain(p.position.iter()).all(|x| x.is_finite()) {
                return Some(format!("person {i}'s motion or contact diverged"));
            }
        }
        None
    }
}
