//! What one evaluation of the controller computed: the torque, the errors, every energy and power
//! flow, the valves and the stiffnesses. Preallocated; overwritten by every evaluation.

use crate::model::linalg::finite;
use nalgebra::{DVector, Quaternion, Vector3};

/// The controller's record of one evaluation (see `controller.md` for every symbol).
#[derive(Clone, Debug, PartialEq)]
pub struct Diagnostics {
    /// Time of the evaluation \[s\].
    pub t: f64,
    /// Joint torque command τ = g + τ_d + J₁ᵀF₁ + P F₂.
    pub torque: DVector<f64>,
    /// dx̂₂/dt = v₂ + ν.
    pub null_state_rate: DVector<f64>,
    /// dS_t/dt of each tank \[W\].
    pub tank_rate: [f64; 2],
    /// Sum of the positive flows into each tank at unit scales \[W\].
    pub tank_fill: [f64; 2],
    /// Sum of the negative flows into each tank at unit scales \[W\].
    pub tank_drain: [f64; 2],
    /// Task position x₁ (first m entries) \[m\].
    pub primary_position: Vector3<f64>,
    /// ‖x₁ − x₁d‖ \[m\].
    pub primary_error: f64,
    /// ‖x₂ − x₂d‖ \[rad\].
    pub null_error: f64,
    /// ‖x₂ − x̂₂‖ \[rad\].
    pub deviation: f64,
    /// ½ q̇ᵀ M q̇ \[J\].
    pub kinetic_energy: f64,
    /// ½ x̃₁ᵀ K₁c x̃₁ \[J\].
    pub primary_spring_energy: f64,
    /// ½ x̃₂ᵀ K₂c x̃₂ \[J\].
    pub null_spring_energy: f64,
    /// Σ S_t \[J\].
    pub tank_energy: f64,
    /// S_o = kinetic + springs + tank \[J\].
    pub total_energy: f64,
    /// Valve σ ∈ [0, 1] of the primary stiffness variation.
    pub sigma: f64,
    /// Valve γ ∈ [0, 1] of the null-space stiffness variation.
    pub gamma: f64,
    /// Valve α ∈ [0, 1] of the null-space projection.
    pub alpha: f64,
    /// Refill factors β₁, β₂.
    pub beta: [f64; 2],
    /// Damper dissipation ẋ₁ᵀD₁ẋ₁ and v₂ᵀD₂v₂ \[W\].
    pub dissipation: [f64; 2],
    /// Power of the stiffness variations into the tank: σ ẋ₁ᵀK₁d x̃₁, γ v₂ᵀK₂d x̃₂ \[W\].
    pub stiffness_power: [f64; 2],
    /// Power of the projection into the tank: −νᵀK₂c x̃₂ \[W\].
    pub projection_power: f64,
    /// Actual primary stiffness K₁c + σ K₁d, first diagonal entry [N/m].
    pub primary_stiffness: f64,
    /// Desired primary stiffness K₁c + K₁d, first diagonal entry [N/m].
    pub primary_stiffness_desired: f64,
    /// Actual null-space stiffness K₂c + γ K₂d, first diagonal entry [N m/rad].
    pub null_stiffness: f64,
    /// Desired null-space stiffness K₂c + K₂d, first diagonal entry [N m/rad].
    pub null_stiffness_desired: f64,
    /// Conditioning w ∈ [0, 1] of the task inertia (1 is best).
    pub task_conditioning: f64,
    /// Conditioning w ∈ [0, 1] of the null-space split (1 is best).
    pub split_conditioning: f64,
    /// Power of the decoupling torque, q̇ᵀτ_d (zero by construction) \[W\].
    pub decoupling_power: f64,
    /// Sampled controller only: energy debited from the tank at this sample for what the held
    /// torque of the last period delivered beyond the controller's storage \[J\].
    pub sampling_debit: f64,
    /// Running total of the energy the tank owed but could not pay, because paying it would have
    /// taken the tank below S_min \[J\]. The controller's own part of the energy made over any
    /// interval is at most this.
    pub unpaid_energy: f64,
    /// Full-pose tasks: the angle between the tip's orientation and the commanded one \[rad\].
    pub orientation_error: f64,
    /// Moving targets: how far the internal primary target p̂ lags the commanded position \[m\].
    pub target_lag: f64,
    /// How far the internal orientation R̂ lags the commanded one \[rad\].
    pub target_lag_rotation: f64,
    /// How far the internal null-space target x̂₂d lags the commanded joints \[rad\].
    pub null_target_lag: f64,
    /// Rate ν_p of the internal primary target p̂, world frame [m/s].
    pub target_rate: Vector3<f64>,
    /// Angular rate ν_ω of the internal orientation R̂, world frame [rad/s].
    pub target_angular_rate: Vector3<f64>,
    /// dR̂/dt as a quaternion [1/s].
    pub target_quaternion_rate: Quaternion<f64>,
    /// Rate ν₂ of the internal null-space target x̂₂d [rad/s].
    pub null_target_rate: DVector<f64>,
    /// Power of moving each level's target into the tank \[W\].
    pub target_power: [f64; 2],
    /// The valves α₁, α₂ ∈ [0, 1] of the targets' motion.
    pub target_valve: [f64; 2],
    /// The law's torque τ_law; `torque` is what the plant receives, τ_a, which differs only where
    /// a torque limit is active.
    pub law_torque: DVector<f64>,
    /// Power the torque limits add, q̇ᵀ(τ_a − τ_law) \[W\] (see [`crate::TorqueLimits`]).
    pub saturation_power: f64,
    /// Integral of `saturation_power` since t = 0 \[J\].
    pub saturation_energy: f64,
    /// The momentum observer's estimate r of the external joint torque [N m] (zero without it).
    pub external_torque_estimate: DVector<f64>,
    /// The collision flag ‖r‖ > threshold.
    pub collision: bool,
    /// Rates of the middle levels' internal states x̂_i (`hierarchy.md`; per level its
    /// positions, then its orientation as a quaternion w, i, j, k; empty with two levels).
    pub level_state_rate: DVector<f64>,
    /// Spring storage of the middle levels, Σ ½x̃_iᵀK_ic x̃_i + 2εᵀK_oc ε \[J\] (part of
    /// `total_energy`).
    pub level_spring_energy: f64,
    /// The record of each priority level k = 1 … r, highest first (empty with the paper's two
    /// levels, whose record is the fields above).
    pub levels: Vec<LevelRecord>,
}

/// What one priority level did at an evaluation (`hierarchy.md`).
#[derive(Clone, Debug, PartialEq)]
pub struct LevelRecord {
    /// The level's projected torque τ_k = P_k J_kᵀ F_k [N m].
    pub torque: DVector<f64>,
    /// The level's error: the frame's distance to the target position \[m\] (a rotations-only
    /// level: the angle to the target orientation \[rad\]; the joint posture: ‖q − q_d‖).
    pub error: f64,
    /// Applied and desired stiffness, first diagonal entry (K_c + σ K_d and K_c + K_d).
    pub stiffness: f64,
    /// The stiffness the level would have with its valve open.
    pub stiffness_desired: f64,
    /// Conditioning w ∈ [0, 1] of J^A_k M⁻¹ J^A_kᵀ, the levels above this one (1 is best;
    /// level 1: of its own J₁M⁻¹J₁ᵀ).
    pub conditioning: f64,
    /// Tank flows of the variable stiffness and the projection, and the damper's dissipation
    /// \[W\].
    pub stiffness_power: f64,
    /// Tank flow of the projection \[W\].
    pub projection_power: f64,
    /// The damper's dissipation v_kᵀD_k v_k \[W\].
    pub dissipation: f64,
    /// Valves σ_k (variable stiffness) and α_k (projection).
    pub valves: [f64; 2],
    /// Refill factor β_k.
    pub refill: f64,
}

impl LevelRecord {
    fn zeros(n: usize) -> Self {
        Self {
            torque: DVector::zeros(n),
            error: 0.0,
            stiffness: 0.0,
            stiffness_desired: 0.0,
            conditioning: 1.0,
            stiffness_power: 0.0,
            projection_power: 0.0,
            dissipation: 0.0,
            valves: [1.0; 2],
            refill: 0.0,
        }
    }

    fn copy_from(&mut self, other: &LevelRecord) {
        self.torque.copy_from(&other.torque);
        let torque = std::mem::replace(&mut self.torque, DVector::zeros(0));
        *self = LevelRecord { torque, ..*other };
    }

    fn all_finite(&self) -> bool {
        let xs = [
            self.error,
            self.stiffness,
            self.stiffness_desired,
            self.conditioning,
            self.stiffness_power,
            self.projection_power,
            self.dissipation,
            self.valves[0],
            self.valves[1],
            self.refill,
        ];
        finite(&xs) & finite(self.torque.as_slice())
    }
}

/// A field of the record as the numbers it holds.
trait Numbers {
    fn numbers(&self) -> &[f64];
}

impl Numbers for f64 {
    fn numbers(&self) -> &[f64] {
        std::slice::from_ref(self)
    }
}

impl<const N: usize> Numbers for [f64; N] {
    fn numbers(&self) -> &[f64] {
        self
    }
}

impl<R: nalgebra::Dim, S: nalgebra::RawStorage<f64, R> + nalgebra::IsContiguous> Numbers for nalgebra::Matrix<f64, R, nalgebra::U1, S> {
    fn numbers(&self) -> &[f64] {
        self.as_slice()
    }
}

impl Numbers for Quaternion<f64> {
    fn numbers(&self) -> &[f64] {
        self.coords.as_slice()
    }
}

impl Diagnostics {
    /// An empty record for a robot with `n` joints.
    pub fn zeros(n: usize) -> Self {
        Self {
            t: 0.0,
            torque: DVector::zeros(n),
            null_state_rate: DVector::zeros(n),
            tank_rate: [0.0; 2],
            tank_fill: [0.0; 2],
            tank_drain: [0.0; 2],
            primary_position: Vector3::zeros(),
            primary_error: 0.0,
            null_error: 0.0,
            deviation: 0.0,
            kinetic_energy: 0.0,
            primary_spring_energy: 0.0,
            null_spring_energy: 0.0,
            tank_energy: 0.0,
            total_energy: 0.0,
            sigma: 1.0,
            gamma: 1.0,
            alpha: 1.0,
            beta: [0.0; 2],
            dissipation: [0.0; 2],
            stiffness_power: [0.0; 2],
            projection_power: 0.0,
            primary_stiffness: 0.0,
            primary_stiffness_desired: 0.0,
            null_stiffness: 0.0,
            null_stiffness_desired: 0.0,
            task_conditioning: 1.0,
            split_conditioning: 1.0,
            decoupling_power: 0.0,
            sampling_debit: 0.0,
            unpaid_energy: 0.0,
            orientation_error: 0.0,
            target_lag: 0.0,
            target_lag_rotation: 0.0,
            null_target_lag: 0.0,
            target_rate: Vector3::zeros(),
            target_angular_rate: Vector3::zeros(),
            target_quaternion_rate: Quaternion::new(0.0, 0.0, 0.0, 0.0),
            null_target_rate: DVector::zeros(n),
            target_power: [0.0; 2],
            target_valve: [1.0; 2],
            law_torque: DVector::zeros(n),
            saturation_power: 0.0,
            saturation_energy: 0.0,
            external_torque_estimate: DVector::zeros(n),
            collision: false,
            level_state_rate: DVector::zeros(0),
            level_spring_energy: 0.0,
            levels: Vec::new(),
        }
    }

    /// An empty record for `r` priority levels (r > 2: with middle levels whose internal states
    /// have `state_len` entries).
    pub(crate) fn with_levels(n: usize, r: usize, state_len: usize) -> Self {
        let mut d = Self::zeros(n);
        if r > 2 {
            d.level_state_rate = DVector::zeros(state_len);
            d.levels = (0..r).map(|_| LevelRecord::zeros(n)).collect();
        }
        d
    }

    /// The record's vectors, each one entry per joint (the levels' torques included).
    fn joint_vectors(&self) -> impl Iterator<Item = usize> + '_ {
        let own = [
            &self.torque,
            &self.null_state_rate,
            &self.null_target_rate,
            &self.law_torque,
            &self.external_torque_estimate,
        ];
        own.into_iter().chain(self.levels.iter().map(|l| &l.torque)).map(|v| v.len())
    }

    /// Both records have the same vectors, of the same lengths.
    fn same_layout(&self, other: &Diagnostics) -> bool {
        self.level_state_rate.len() == other.level_state_rate.len()
            && self.levels.len() == other.levels.len()
            && self.joint_vectors().eq(other.joint_vectors())
    }

    /// Every per-joint vector of the record has `n` entries.
    // Read by the plugin (feature `bevy`).
    #[cfg_attr(not(feature = "bevy"), allow(dead_code))]
    pub(crate) fn fits(&self, n: usize) -> bool {
        self.joint_vectors().all(|len| len == n)
    }

    /// Copies another record; without allocating when both have the same layout (a record of
    /// another robot or another number of levels takes the other's layout, which allocates).
    pub fn copy_from(&mut self, other: &Diagnostics) {
        if !self.same_layout(other) {
            self.clone_from(other);
            return;
        }
        let mut torque = std::mem::replace(&mut self.torque, DVector::zeros(0));
        let mut rate = std::mem::replace(&mut self.null_state_rate, DVector::zeros(0));
        let mut target_rate = std::mem::replace(&mut self.null_target_rate, DVector::zeros(0));
        let mut law_torque = std::mem::replace(&mut self.law_torque, DVector::zeros(0));
        let mut estimate = std::mem::replace(&mut self.external_torque_estimate, DVector::zeros(0));
        let mut level_rate = std::mem::replace(&mut self.level_state_rate, DVector::zeros(0));
        let mut levels = std::mem::take(&mut self.levels);
        level_rate.copy_from(&other.level_state_rate);
        for (a, b) in levels.iter_mut().zip(&other.levels) {
            a.copy_from(b);
        }
        torque.copy_from(&other.torque);
        rate.copy_from(&other.null_state_rate);
        target_rate.copy_from(&other.null_target_rate);
        law_torque.copy_from(&other.law_torque);
        estimate.copy_from(&other.external_torque_estimate);
        *self = Diagnostics {
            torque,
            null_state_rate: rate,
            null_target_rate: target_rate,
            law_torque,
            external_torque_estimate: estimate,
            level_state_rate: level_rate,
            levels,
            ..*other
        };
    }

    /// Calls `f` with every number of the record, by its field's name: the one list that
    /// [`Self::all_finite`] and [`Self::first_non_finite`] read (the levels' records apart).
    #[inline(always)]
    fn for_each_number(&self, mut f: impl FnMut(&'static str, &[f64])) {
        macro_rules! each {
            ($($field:ident),* $(,)?) => { $(f(stringify!($field), Numbers::numbers(&self.$field));)* };
        }
        each!(
            tank_rate,
            tank_fill,
            tank_drain,
            primary_error,
            null_error,
            deviation,
            kinetic_energy,
            primary_spring_energy,
            null_spring_energy,
            total_energy,
            sigma,
            gamma,
            alpha,
            dissipation,
            stiffness_power,
            projection_power,
            orientation_error,
            target_lag,
            target_lag_rotation,
            null_target_lag,
            target_power,
            saturation_power,
            saturation_energy,
            level_spring_energy,
            torque,
            null_state_rate,
            null_target_rate,
            target_rate,
            target_angular_rate,
            target_quaternion_rate,
            law_torque,
            external_torque_estimate,
            level_state_rate,
        );
    }

    /// True if every number of the record is finite (branch-free passes over its numbers).
    pub fn all_finite(&self) -> bool {
        let mut ok = self.levels.iter().fold(true, |ok, l| ok & l.all_finite());
        self.for_each_number(|_, xs| ok &= finite(xs));
        ok
    }

    /// The first quantity of the record (its field's name) that is not a finite number, if any.
    pub fn first_non_finite(&self) -> Option<&'static str> {
        if self.all_finite() {
            return None;
        }
        let mut first = None;
        self.for_each_number(|name, xs| {
            if first.is_none() && !finite(xs) {
                first = Some(name);
            }
        });
        first.or_else(|| self.levels.iter().any(|l| !l.all_finite()).then_some("levels"))
    }
}
