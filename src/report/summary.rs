//! The figures of one variant's run, computed online from the samples as they come (so a run's
//! memory does not depend on its duration).

use crate::engine::Sample;
use serde::Serialize;

/// The larger of `a` and `b`, NaN if either is NaN: a maximum over a series with a NaN in it is
/// NaN, so a diverged series fails every check on it (`f64::max` would return the other
/// operand and hide the NaN). Equal to `a.max(b)` whenever neither is NaN.
pub(crate) fn max_or_nan(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() { f64::NAN } else { a.max(b) }
}

/// The smaller of `a` and `b`, NaN if either is NaN (as [`max_or_nan`]).
pub(crate) fn min_or_nan(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() { f64::NAN } else { a.min(b) }
}

/// max over s ≤ t of x(t) − x(s), computed online: how far a series climbs back above its
/// running minimum. Passivity holds from any start time, so for the residual
/// `S_o − S_o(0) − W_ext` this is the energy made over any interval. It is 0 for an empty
/// series and NaN from the first NaN or infinite value on (a diverged series has no bound on what
/// it made).
#[derive(Clone, Copy, Debug)]
pub struct MaxRise {
    lo: f64,
    best: f64,
}

impl Default for MaxRise {
    fn default() -> Self {
        Self {
            lo: f64::INFINITY,
            best: 0.0,
        }
    }
}

impl MaxRise {
    /// Takes the next value of the series.
    pub fn push(&mut self, x: f64) {
        self.lo = min_or_nan(self.lo, x);
        self.best = max_or_nan(self.best, x - self.lo);
    }
    /// The largest rise so far (0 for an empty or never-rising series, NaN once a NaN came).
    pub fn value(&self) -> f64 {
        self.best
    }
}

/// max over s ≤ t of x(t) − x(s) of a whole series: 0 for an empty series, NaN for a series
/// with a NaN in it.
pub fn max_rise(xs: impl IntoIterator<Item = f64>) -> f64 {
    let mut r = MaxRise::default();
    xs.into_iter().for_each(|x| r.push(x));
    r.value()
}

/// Figures of one variant's run (written into `summary.json`).
///
/// Every maximum and minimum over the samples is NaN when a sample's value is NaN (written as
/// `null`), so a diverged run fails every check on it. Of a run without samples, the maxima
/// start at 0 except those of signed quantities (`max_tank_energy`,
/// `max_total_energy_step_increase`, `max_energy_residual`: −∞) and the minima are +∞.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Summary {
    /// The variant's name.
    pub variant: String,
    /// Its label in figures.
    pub label: String,
    /// Control periods run.
    pub steps: usize,
    /// Wall-clock time of the run \[s\].
    pub wall_seconds: f64,
    /// ‖x₁ − x₁d‖ at the last sample \[m\].
    pub final_primary_error: f64,
    /// ‖x₂ − x₂d‖ at the last sample \[rad\].
    pub final_null_error: f64,
    /// ‖x₂ − x̂₂‖ at the last sample \[rad\].
    pub final_deviation: f64,
    /// max_t ‖x₂ − x̂₂‖ \[rad\].
    pub max_deviation: f64,
    /// Whether the variant's tank is on.
    pub tank_enabled: bool,
    /// min_t Σ S_t \[J\] (+∞ without samples).
    pub min_tank_energy: f64,
    /// max_t Σ S_t \[J\] (−∞ without samples).
    pub max_tank_energy: f64,
    /// First time the tank is below S_min + band (where the valves close), if ever.
    pub tank_empty_at: Option<f64>,
    /// max_k S_o(t_{k+1}) − S_o(t_k) \[J\] (−∞ with fewer than two samples).
    pub max_total_energy_step_increase: f64,
    /// max_t S_o(t) − min_{s ≤ t} S_o(s): how far S_o climbs back up \[J\].
    pub max_total_energy_rise: f64,
    /// max_t |K₁(t) − K₁,des(t)| of the primary stiffness, first diagonal entry [N/m].
    pub max_primary_stiffness_departure: f64,
    /// max_t |K₂(t) − K₂,des(t)| of the null-space stiffness, first diagonal entry [N m/rad].
    pub max_null_stiffness_departure: f64,
    /// Steps in which the tank flows were scaled to keep the tank in range (reference engine).
    pub limited_steps: usize,
    /// max_t S_o(t) − S_o(0) − W_ext(t) \[J\] (−∞ without samples).
    pub max_energy_residual: f64,
    /// Port work of the pushes over the run \[J\].
    pub final_external_work_push: f64,
    /// Port work of the contacts over the run \[J\].
    pub final_external_work_contact: f64,
    /// Largest total push force on the arm \[N\].
    pub max_push_force: f64,
    /// Largest total contact force on the arm \[N\].
    pub max_contact_force: f64,
    /// Largest energy made over any interval: max over s ≤ t of residual(t) − residual(s), of
    /// the whole residual \[J\].
    pub max_residual_window: f64,
    /// The same of the engine's part of the residual \[J\].
    pub max_engine_residual_window: f64,
    /// The same of the controller's part of the residual \[J\].
    pub max_controller_residual_window: f64,
    /// Energy the tank owed but could not pay, over the run \[J\]; the controller's part of the
    /// energy made over any interval is at most this.
    pub unpaid_energy: f64,
    /// With torque limits: the energy they moved over the run (settled through the tank unless
    /// `settle` is off) \[J\].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub saturation_energy: Option<f64>,
    /// With torque limits: the share ∈ [0, 1] of the samples in which any joint was limited.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub limited_fraction: Option<f64>,
    /// With the momentum observer: its gain K_O [1/s].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub observer_gain: Option<f64>,
    /// With the momentum observer: the energy made over any interval by the books kept from
    /// its estimate, `S_o − S_o(0) − W_est` \[J\].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_residual_estimate_window: Option<f64>,
    /// The first time the collision flag fired \[s\].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub collision_at: Option<f64>,
    /// With more than two priority levels: each level's figures, level 1 first.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub levels: Vec<LevelSummary>,
    /// With people in the world: every contact of the arm with one of them, in time order (at
    /// most [`MAX_CONTACT_RECORDS`]; `human_totals` counts them all).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub human_contacts: Vec<HumanContact>,
    /// With people in the world: the figures over every contact (recorded or not) and the
    /// people's limits (also a campaign's `cases.csv` figures).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub human_totals: Option<HumanTotals>,
}

/// The figures of a run's contacts with people, over all of them (`summary.json`, and a
/// campaign's `cases.csv`).
#[derive(Clone, Debug, Default, Serialize, serde::Deserialize, PartialEq)]
pub struct HumanTotals {
    /// How many contacts there were.
    pub contacts: usize,
    /// The smallest energy limit of the people \[J\] (each contact is held against its own
    /// person's in `over_energy_limit`).
    pub energy_limit: f64,
    /// The smallest force limit of the people \[N\].
    pub force_limit: f64,
    /// Contacts whose energy at onset or transferred exceeds their person's energy limit.
    pub over_energy_limit: usize,
    /// Contacts whose peak force exceeds their person's force limit.
    pub over_force_limit: usize,
    /// The largest energy at a contact's onset \[J\].
    pub energy_onset_max: f64,
    /// The largest energy a contact transferred \[J\].
    pub energy_transferred_max: f64,
    /// The largest peak force of a contact \[N\].
    pub force_max: f64,
}

/// Most contact records a summary keeps.
pub const MAX_CONTACT_RECORDS: usize = 1000;

/// One contact of the arm with a person (`summary.json`): from the first period in which a
/// contact force acted to the first period without one.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct HumanContact {
    /// The person's name.
    pub person: String,
    /// The start of the first period with contact \[s\].
    pub onset: f64,
    /// The arm's link closest to the person at the onset.
    pub link: String,
    /// `½ μ v_rel²` predicted at the onset's period start \[J\].
    pub energy_onset: f64,
    /// The largest work of the contact force on the person over the contact \[J\].
    pub energy_transferred: f64,
    /// The largest contact force on the person over the contact \[N\].
    pub peak_force: f64,
    /// The region's energy limit \[J\].
    pub max_energy: f64,
    /// The region's force limit \[N\].
    pub max_force: f64,
}

/// One priority level's figures over a run (`summary.json`).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct LevelSummary {
    /// The level k, 1 (the primary task) … r (the joint posture).
    pub level: usize,
    /// The level's error at the end and its largest (`level<k>_error`).
    pub final_error: f64,
    /// The largest error over the run.
    pub max_error: f64,
    /// The smallest conditioning of J^A_k M⁻¹J^A_kᵀ over the run (`level<k>_conditioning`).
    pub min_conditioning: f64,
    /// The largest |applied − desired| stiffness (what the tank could not pay).
    pub max_stiffness_departure: f64,
    /// The smallest of the level's valves σ_k, α_k over the run.
    pub min_valve: f64,
}

/// Builds a [`Summary`] from samples as they come.
#[derive(Clone, Debug)]
pub struct SummaryBuilder {
    s: Summary,
    empty_level: f64,
    prev_total: Option<f64>,
    total_rise: MaxRise,
    residual: MaxRise,
    engine: MaxRise,
    controller: MaxRise,
    estimate: MaxRise,
    samples: usize,
    limited_samples: usize,
    people: Vec<(String, crate::control::BodyRegion)>,
    links: Vec<String>,
    open: Vec<Option<HumanContact>>,
}

impl SummaryBuilder {
    /// For a variant whose tank (if `tank_enabled`) is "empty" below `empty_level` = S_min + band.
    pub fn new(variant: &str, label: &str, tank_enabled: bool, empty_level: f64) -> Self {
        Self {
            s: Summary {
                variant: variant.into(),
                label: label.into(),
                steps: 0,
                wall_seconds: 0.0,
                final_primary_error: 0.0,
                final_null_error: 0.0,
                final_deviation: 0.0,
                max_deviation: 0.0,
                tank_enabled,
                min_tank_energy: f64::INFINITY,
                max_tank_energy: f64::NEG_INFINITY,
                tank_empty_at: None,
                max_total_energy_step_increase: f64::NEG_INFINITY,
                max_total_energy_rise: 0.0,
                max_primary_stiffness_departure: 0.0,
                max_null_stiffness_departure: 0.0,
                limited_steps: 0,
                max_energy_residual: f64::NEG_INFINITY,
                final_external_work_push: 0.0,
                final_external_work_contact: 0.0,
                max_push_force: 0.0,
                max_contact_force: 0.0,
                max_residual_window: 0.0,
                max_engine_residual_window: 0.0,
                max_controller_residual_window: 0.0,
                unpaid_energy: 0.0,
                saturation_energy: None,
                limited_fraction: None,
                observer_gain: None,
                max_residual_estimate_window: None,
                collision_at: None,
                levels: Vec::new(),
                human_contacts: Vec::new(),
                human_totals: None,
            },
            empty_level,
            prev_total: None,
            total_rise: MaxRise::default(),
            residual: MaxRise::default(),
            engine: MaxRise::default(),
            controller: MaxRise::default(),
            estimate: MaxRise::default(),
            samples: 0,
            limited_samples: 0,
            people: Vec::new(),
            links: Vec::new(),
            open: Vec::new(),
        }
    }

    /// A run with `people` (name and body region, in the world's order) near an arm whose
    /// bodies are called `links`: its contacts with them are recorded.
    pub fn with_people(mut self, people: Vec<(String, crate::control::BodyRegion)>, links: Vec<String>) -> Self {
        if !people.is_empty() {
            self.s.human_totals = Some(HumanTotals {
                energy_limit: people.iter().map(|(_, r)| r.energy_limit()).fold(f64::INFINITY, f64::min),
                force_limit: people.iter().map(|(_, r)| r.max_force).fold(f64::INFINITY, f64::min),
                ..HumanTotals::default()
            });
        }
        self.open = vec![None; people.len()];
        self.people = people;
        self.links = links;
        self
    }

    /// A person's contact: opened at its first period, followed, closed at the first period
    /// without contact.
    fn push_people(&mut self, x: &Sample) {
        for (i, p) in x.people.iter().enumerate().take(self.open.len()) {
            match (&mut self.open[i], p.in_contact) {
                (Some(c), true) => {
                    c.energy_transferred = max_or_nan(c.energy_transferred, p.energy_transferred);
                    c.peak_force = max_or_nan(c.peak_force, p.contact_force);
                }
                (slot @ None, true) => {
                    let (name, region) = &self.people[i];
                    *slot = Some(HumanContact {
                        person: name.clone(),
                        onset: x.t(),
                        link: self.links.get(p.control.link).cloned().unwrap_or_default(),
                        energy_onset: p.control.energy_predicted,
                        energy_transferred: p.energy_transferred,
                        peak_force: p.contact_force,
                        max_energy: region.energy_limit(),
                        max_force: region.max_force,
                    });
                }
                (slot @ Some(_), false) => {
                    let c = slot.take();
                    self.close(c);
                }
                (None, false) => {}
            }
        }
    }

    fn close(&mut self, contact: Option<HumanContact>) {
        let Some(c) = contact else { return };
        if let Some(t) = self.s.human_totals.as_mut() {
            t.contacts += 1;
            // A contact is within its limits only if its figures are known to be: NaN counts
            // as over.
            let energy = max_or_nan(c.energy_onset, c.energy_transferred);
            t.over_energy_limit += (energy.is_nan() || energy > c.max_energy) as usize;
            t.over_force_limit += (c.peak_force.is_nan() || c.peak_force > c.max_force) as usize;
            t.energy_onset_max = max_or_nan(t.energy_onset_max, c.energy_onset);
            t.energy_transferred_max = max_or_nan(t.energy_transferred_max, c.energy_transferred);
            t.force_max = max_or_nan(t.force_max, c.peak_force);
        }
        if self.s.human_contacts.len() < MAX_CONTACT_RECORDS {
            self.s.human_contacts.push(c);
        }
    }

    /// A run with torque limits and/or the momentum observer of gain `observer_gain`: their
    /// figures are added to the summary.
    pub fn with_features(mut self, limits: bool, observer_gain: Option<f64>) -> Self {
        if limits {
            self.s.saturation_energy = Some(0.0);
            self.s.limited_fraction = Some(0.0);
        }
        if observer_gain.is_some() {
            self.s.observer_gain = observer_gain;
            self.s.max_residual_estimate_window = Some(0.0);
        }
        self
    }

    /// Takes one sample into account.
    pub fn push(&mut self, x: &Sample) {
        let (d, l, s) = (&x.control, &x.ledger, &mut self.s);
        s.final_primary_error = d.primary_error;
        s.final_null_error = d.null_error;
        s.final_deviation = d.deviation;
        s.max_deviation = max_or_nan(s.max_deviation, d.deviation);
        s.min_tank_energy = min_or_nan(s.min_tank_energy, d.tank_energy);
        s.max_tank_energy = max_or_nan(s.max_tank_energy, d.tank_energy);
        // A tank whose energy is not a number is not known to hold anything: empty.
        if s.tank_enabled && s.tank_empty_at.is_none() && (d.tank_energy.is_nan() || d.tank_energy < self.empty_level) {
            s.tank_empty_at = Some(d.t);
        }
        if let Some(prev) = self.prev_total {
            s.max_total_energy_step_increase = max_or_nan(s.max_total_energy_step_increase, d.total_energy - prev);
        }
        self.prev_total = Some(d.total_energy);
        self.total_rise.push(d.total_energy);
        s.max_primary_stiffness_departure = max_or_nan(
            s.max_primary_stiffness_departure,
            (d.primary_stiffness - d.primary_stiffness_desired).abs(),
        );
        s.max_null_stiffness_departure = max_or_nan(s.max_null_stiffness_departure, (d.null_stiffness - d.null_stiffness_desired).abs());
        s.max_energy_residual = max_or_nan(s.max_energy_residual, l.energy_residual);
        s.final_external_work_push = l.external_work_push;
        s.final_external_work_contact = l.external_work_contact;
        s.max_push_force = max_or_nan(s.max_push_force, l.push_force.norm());
        s.max_contact_force = max_or_nan(s.max_contact_force, l.contact_force.norm());
        self.residual.push(l.energy_residual);
        self.engine.push(l.engine_residual);
        self.controller.push(l.energy_residual - l.engine_residual);
        s.unpaid_energy = d.unpaid_energy;
        if s.levels.len() != d.levels.len() {
            s.levels = (1..=d.levels.len())
                .map(|level| LevelSummary {
                    level,
                    final_error: 0.0,
                    max_error: 0.0,
                    min_conditioning: f64::INFINITY,
                    max_stiffness_departure: 0.0,
                    min_valve: f64::INFINITY,
                })
                .collect();
        }
        for (ls, l) in s.levels.iter_mut().zip(&d.levels) {
            ls.final_error = l.error;
            ls.max_error = max_or_nan(ls.max_error, l.error);
            ls.min_conditioning = min_or_nan(ls.min_conditioning, l.conditioning);
            ls.max_stiffness_departure = max_or_nan(ls.max_stiffness_departure, (l.stiffness - l.stiffness_desired).abs());
            ls.min_valve = min_or_nan(ls.min_valve, min_or_nan(l.valves[0], l.valves[1]));
        }
        self.samples += 1;
        if !x.people.is_empty() {
            self.push_people(x);
        }
        let s = &mut self.s;
        if s.saturation_energy.is_some() {
            s.saturation_energy = Some(d.saturation_energy);
            self.limited_samples += (d.torque != d.law_torque) as usize;
        }
        if s.observer_gain.is_some() {
            self.estimate.push(l.energy_residual_estimate);
            if d.collision && s.collision_at.is_none() {
                s.collision_at = Some(d.t);
            }
        }
    }

    /// The summary of a run of `steps` periods in `wall_seconds` (the caller's measurement,
    /// recorded as given).
    pub fn finish(mut self, steps: usize, wall_seconds: f64, limited_steps: usize) -> Summary {
        for i in 0..self.open.len() {
            let c = self.open[i].take();
            self.close(c);
        }
        let s = &mut self.s;
        s.steps = steps;
        s.wall_seconds = wall_seconds;
        s.limited_steps = limited_steps;
        s.max_total_energy_rise = self.total_rise.value();
        s.max_residual_window = self.residual.value();
        s.max_engine_residual_window = self.engine.value();
        s.max_controller_residual_window = self.controller.value();
        if s.limited_fraction.is_some() {
            s.limited_fraction = Some(self.limited_samples as f64 / self.samples.max(1) as f64);
        }
        if s.max_residual_estimate_window.is_some() {
            s.max_residual_estimate_window = Some(self.estimate.value());
        }
        self.s
    }
}
