//! The one table of output columns: name, unit, meaning and accessor into the [`Sample`]
//! record. It drives the CSV header and values, the figures' series and the column list of
//! `docs/columns.md` (`tests/readme.rs` checks that it lists exactly these columns).

use crate::engine::Sample;

/// How a column reads its values from a sample.
#[derive(Clone, Copy)]
pub enum Values {
    /// One value per sample.
    Scalar(fn(&Sample) -> f64),
    /// One value per joint; the CSV column is `<name>_<joint>`.
    PerJoint(fn(&Sample, usize) -> f64),
    /// One value per priority level k = 1 … r (the accessor's index is k − 1); the name holds
    /// `<k>`, which the CSV column replaces by k (`level<k>_error` → `level2_error`).
    PerLevel(fn(&Sample, usize) -> f64),
    /// One value per level and joint: `<name>_<joint>` with `<k>` replaced by k.
    PerLevelJoint(fn(&Sample, usize, usize) -> f64),
}

/// Which runs a column appears in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum When {
    /// Every run.
    Always,
    /// Runs whose primary task has rotations.
    Rotations,
    /// Runs with moving targets (a trajectory on either level).
    MovingTargets,
    /// Runs with torque or torque-rate limits.
    Limits,
    /// Runs with the momentum observer.
    Observer,
    /// Runs with more than two priority levels.
    Levels,
    /// Runs with people in the world.
    Humans,
}

/// One output column.
#[derive(Clone, Copy)]
pub struct Column {
    /// The CSV column name (the prefix of `<name>_<joint>` for per-joint columns).
    pub name: &'static str,
    /// Its unit (e.g. `J`, `N m`).
    pub unit: &'static str,
    /// What it is, in words.
    pub meaning: &'static str,
    /// How its values are read from a sample.
    pub values: Values,
    /// Which runs write it.
    pub when: When,
}

/// What a run has, to decide which columns it writes.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunFeatures {
    /// A variant's primary task has rotations.
    pub rotations: bool,
    /// A variant has moving targets (a trajectory on either level).
    pub moving_targets: bool,
    /// A variant has torque or torque-rate limits.
    pub limits: bool,
    /// A variant has the momentum observer.
    pub observer: bool,
    /// The most priority levels of a variant, when more than two (0 otherwise).
    pub levels: usize,
    /// The world has people.
    pub humans: bool,
}

impl RunFeatures {
    /// Checks the level count: 0 (two levels) or 3 to [`MAX_LEVELS`](crate::limits::MAX_LEVELS),
    /// as a controller has them (each level adds its columns).
    pub fn check(&self) -> Result<(), crate::FieldError> {
        let max = crate::limits::MAX_LEVELS;
        if self.levels == 0 || (3..=max).contains(&self.levels) {
            Ok(())
        } else {
            Err(crate::FieldError::new(
                "levels",
                format!("{} levels: 0 (two levels) or 3 to {max}", self.levels),
            ))
        }
    }
}

impl When {
    /// True if a run with features `f` writes a column of this kind.
    pub fn applies(&self, f: &RunFeatures) -> bool {
        match self {
            When::Always => true,
            When::Rotations => f.rotations,
            When::MovingTargets => f.moving_targets,
            When::Limits => f.limits,
            When::Observer => f.observer,
            When::Levels => f.levels > 2,
            When::Humans => f.humans,
        }
    }
}

const fn scalar(name: &'static str, unit: &'static str, meaning: &'static str, f: fn(&Sample) -> f64) -> Column {
    Column {
        name,
        unit,
        meaning,
        values: Values::Scalar(f),
        when: When::Always,
    }
}

const fn scalar_when(when: When, name: &'static str, unit: &'static str, meaning: &'static str, f: fn(&Sample) -> f64) -> Column {
    Column {
        name,
        unit,
        meaning,
        values: Values::Scalar(f),
        when,
    }
}

const fn per_joint(name: &'static str, unit: &'static str, meaning: &'static str, f: fn(&Sample, usize) -> f64) -> Column {
    per_joint_when(When::Always, name, unit, meaning, f)
}

const fn per_joint_when(when: When, name: &'static str, unit: &'static str, meaning: &'static str, f: fn(&Sample, usize) -> f64) -> Column {
    Column {
        name,
        unit,
        meaning,
        values: Values::PerJoint(f),
        when,
    }
}

/// Every column, in CSV order.
pub static COLUMNS: &[Column] = &[
    scalar("t", "s", "simulated time at the start of the period", |s| s.control.t),
    scalar(
        "primary_error",
        "m",
        "‖x₁ − x₁d‖, the primary task's position error",
        |s| s.control.primary_error,
    ),
    scalar("null_error", "rad", "‖x₂ − x₂d‖, the null-space task's error", |s| {
        s.control.null_error
    }),
    scalar(
        "deviation",
        "rad",
        "‖x₂ − x̂₂‖, how far the null-space state has departed",
        |s| s.control.deviation,
    ),
    scalar("tank_energy", "J", "S_t, the energy in the tank(s)", |s| s.control.tank_energy),
    scalar("kinetic_energy", "J", "½ q̇ᵀMq̇", |s| s.control.kinetic_energy),
    scalar("primary_spring_energy", "J", "½ x̃₁ᵀK₁c x̃₁", |s| {
        s.control.primary_spring_energy
    }),
    scalar("null_spring_energy", "J", "½ x̃₂ᵀK₂c x̃₂", |s| {
        s.control.null_spring_energy
    }),
    scalar("total_energy", "J", "S_o = kinetic + springs + tank", |s| s.control.total_energy),
    scalar("primary_stiffness", "N/m", "K₁ actually applied (first axis)", |s| {
        s.control.primary_stiffness
    }),
    scalar("primary_stiffness_desired", "N/m", "K₁c + K₁d(t) (first axis)", |s| {
        s.control.primary_stiffness_desired
    }),
    scalar("null_stiffness", "N m/rad", "K₂ actually applied (first joint)", |s| {
        s.control.null_stiffness
    }),
    scalar("null_stiffness_desired", "N m/rad", "K₂c + K₂d(t) (first joint)", |s| {
        s.control.null_stiffness_desired
    }),
    scalar("sigma", "", "valve σ of the primary stiffness variation", |s| s.control.sigma),
    scalar("gamma", "", "valve γ of the null-space stiffness variation", |s| s.control.gamma),
    scalar("alpha", "", "valve α of the null-space projection", |s| s.control.alpha),
    scalar("external_work_push", "J", "port work of the pushes since t = 0", |s| {
        s.ledger.external_work_push
    }),
    scalar("external_work_contact", "J", "port work of the contacts since t = 0", |s| {
        s.ledger.external_work_contact
    }),
    scalar("energy_residual", "J", "S_o(t) − S_o(0) − W_ext(t)", |s| {
        s.ledger.energy_residual
    }),
    scalar(
        "engine_residual",
        "J",
        "the engine's part of the residual, Σ ΔKE − τ_cᵀΔq − W_ext",
        |s| s.ledger.engine_residual,
    ),
    scalar("push_force", "N", "total push force on the arm over the period", |s| {
        s.ledger.push_force.norm()
    }),
    scalar("contact_force", "N", "total contact force on the arm over the period", |s| {
        s.ledger.contact_force.norm()
    }),
    scalar("push_fx", "N", "push force, x", |s| s.ledger.push_force.x),
    scalar("push_fy", "N", "push force, y", |s| s.ledger.push_force.y),
    scalar("push_fz", "N", "push force, z", |s| s.ledger.push_force.z),
    scalar("contact_fx", "N", "contact force, x", |s| s.ledger.contact_force.x),
    scalar("contact_fy", "N", "contact force, y", |s| s.ledger.contact_force.y),
    scalar("contact_fz", "N", "contact force, z", |s| s.ledger.contact_force.z),
    scalar(
        "unpaid_energy",
        "J",
        "energy owed to the tank that it could not pay, since t = 0",
        |s| s.control.unpaid_energy,
    ),
    scalar("external_work", "J", "W_ext = pushes + contacts", |s| {
        s.ledger.external_work_push + s.ledger.external_work_contact
    }),
    scalar("storage_change", "J", "S_o(t) − S_o(0)", |s| {
        s.ledger.energy_residual + s.ledger.external_work_push + s.ledger.external_work_contact
    }),
    scalar_when(
        When::Rotations,
        "orientation_error",
        "rad",
        "angle between the tip's and the commanded orientation",
        |s| s.control.orientation_error,
    ),
    scalar_when(
        When::MovingTargets,
        "target_lag",
        "m",
        "‖x₁d − x̂₁d‖: how far the internal target lags the commanded one",
        |s| s.control.target_lag,
    ),
    scalar_when(
        When::MovingTargets,
        "target_lag_rotation",
        "rad",
        "angle between the internal and the commanded orientation",
        |s| s.control.target_lag_rotation,
    ),
    scalar_when(
        When::MovingTargets,
        "null_target_lag",
        "rad",
        "‖q_d − x̂₂d‖: the internal joint target's lag",
        |s| s.control.null_target_lag,
    ),
    scalar_when(
        When::Limits,
        "saturation_energy",
        "J",
        "∫ q̇ᵀ(τ_a − τ_law) dt: the energy the torque limits moved (settled through the tank)",
        |s| s.control.saturation_energy,
    ),
    scalar_when(
        When::Limits,
        "limited_joints",
        "",
        "how many joints are held at a torque or rate limit (τ_a ≠ τ_law)",
        |s| {
            s.control
                .torque
                .iter()
                .zip(s.control.law_torque.iter())
                .filter(|(a, l)| a != l)
                .count() as f64
        },
    ),
    scalar_when(
        When::Observer,
        "collision",
        "",
        "1 while ‖r‖ of the momentum observer is above the collision threshold (0 under a fault reaction after the period it began)",
        |s| s.control.collision as u8 as f64,
    ),
    scalar_when(
        When::Observer,
        "external_work_estimate",
        "J",
        "W_est = Σ r_kᵀΔq_k: the port work from the observer's estimate",
        |s| s.ledger.external_work_estimate,
    ),
    scalar_when(
        When::Observer,
        "energy_residual_estimate",
        "J",
        "S_o(t) − S_o(0) − W_est(t): the books a real robot can keep",
        |s| s.ledger.energy_residual_estimate,
    ),
    per_joint("q", "rad", "joint position", |s, i| s.q[i]),
    per_joint("qd", "rad/s", "joint velocity", |s, i| s.qd[i]),
    per_joint("tau", "N m", "joint torque commanded by the law, τ_law", |s, i| {
        s.control.law_torque[i]
    }),
    per_joint_when(
        When::Limits,
        "tau_applied",
        "N m",
        "joint torque applied, τ_a (within the torque and rate limits)",
        |s, i| s.control.torque[i],
    ),
    per_joint_when(
        When::Limits,
        "limited",
        "",
        "1 where the joint's torque is held at a limit (τ_a ≠ τ_law)",
        |s, i| (s.control.torque[i] != s.control.law_torque[i]) as u8 as f64,
    ),
    per_joint_when(
        When::Observer,
        "tau_ext",
        "N m",
        "true external joint torque of the period (the engine's pushes and contacts)",
        |s, i| s.tau_ext[i],
    ),
    per_joint_when(
        When::Observer,
        "tau_ext_est",
        "N m",
        "the momentum observer's estimate r of the external joint torque (from the samples up to t; 0 under a fault reaction after the period it began)",
        |s, i| s.control.external_torque_estimate[i],
    ),
    scalar_when(
        When::Levels,
        "level_spring_energy",
        "J",
        "Σ ½x̃_iᵀK_ic x̃_i + 2εᵀK_oc ε of the middle levels (part of S_o)",
        |s| s.control.level_spring_energy,
    ),
    per_level(
        "level<k>_error",
        "m",
        "level k's error (a rotations-only level: rad; the joint posture: ‖q − q_d‖ in rad)",
        |s, k| level(s, k).map_or(0.0, |l| l.error),
    ),
    per_level(
        "level<k>_stiffness",
        "N/m",
        "level k's applied stiffness, first diagonal entry",
        |s, k| level(s, k).map_or(0.0, |l| l.stiffness),
    ),
    per_level(
        "level<k>_stiffness_desired",
        "N/m",
        "level k's desired stiffness (profile and commands), first diagonal entry",
        |s, k| level(s, k).map_or(0.0, |l| l.stiffness_desired),
    ),
    per_level(
        "level<k>_conditioning",
        "",
        "conditioning w ∈ [0, 1] of J^A_k M⁻¹ J^A_kᵀ, the levels above k (level 1: its own J₁M⁻¹J₁ᵀ)",
        |s, k| level(s, k).map_or(0.0, |l| l.conditioning),
    ),
    per_level("level<k>_sigma", "", "level k's valve on its variable stiffness", |s, k| {
        level(s, k).map_or(0.0, |l| l.valves[0])
    }),
    per_level("level<k>_alpha", "", "level k's valve on its projection (level 1: 1)", |s, k| {
        level(s, k).map_or(0.0, |l| l.valves[1])
    }),
    per_level(
        "level<k>_stiffness_power",
        "W",
        "tank flow of level k's stiffness variation",
        |s, k| level(s, k).map_or(0.0, |l| l.stiffness_power),
    ),
    per_level("level<k>_projection_power", "W", "tank flow of level k's projection", |s, k| {
        level(s, k).map_or(0.0, |l| l.projection_power)
    }),
    Column {
        name: "tau_level<k>",
        unit: "N m",
        meaning: "level k's projected torque τ_k = P_k J_kᵀ F_k",
        values: Values::PerLevelJoint(|s, k, i| level(s, k).map_or(0.0, |l| l.torque[i])),
        when: When::Levels,
    },
    scalar_when(
        When::Humans,
        "human_distance",
        "m",
        "distance from the arm to the nearest person (negative: penetration); the human_* columns are that person's",
        |s| person(s).map_or(0.0, |p| p.control.distance),
    ),
    scalar_when(
        When::Humans,
        "human_approach_speed",
        "m/s",
        "v_rel = uᵀ(J_p q̇ − v_H) at the closest point, along the normal u towards the person",
        |s| person(s).map_or(0.0, |p| p.control.approach_speed),
    ),
    scalar_when(
        When::Humans,
        "human_reduced_mass",
        "kg",
        "μ = (1/m_H + 1/m_R)⁻¹, with m_R = (uᵀJ_p M⁻¹J_pᵀu)⁻¹ the arm's effective mass",
        |s| person(s).map_or(0.0, |p| p.control.reduced_mass),
    ),
    scalar_when(
        When::Humans,
        "human_energy_predicted",
        "J",
        "½ μ max(v_rel, 0)²: the energy a contact now would transfer",
        |s| person(s).map_or(0.0, |p| p.control.energy_predicted),
    ),
    scalar_when(
        When::Humans,
        "human_energy_limit",
        "J",
        "the body region's energy limit (max_energy, default F_max²/(2k))",
        |s| person(s).map_or(0.0, |p| p.control.energy_limit),
    ),
    scalar_when(
        When::Humans,
        "human_contact_force",
        "N",
        "largest contact force of the arm on the person in a physics step of the period",
        |s| person(s).map_or(0.0, |p| p.contact_force),
    ),
    scalar_when(
        When::Humans,
        "human_energy_transferred",
        "J",
        "work of the contact force on the person's body over the current contact (0 outside contacts)",
        |s| person(s).map_or(0.0, |p| p.energy_transferred),
    ),
    scalar_when(
        When::Humans,
        "safety_damping",
        "N s/m",
        "Σ of the approach dampers' gains d over the people (0: off)",
        |s| s.people.iter().map(|p| p.control.damping).sum(),
    ),
];

/// The nearest person in a sample (the first of equals), whose record the `human_*` columns show.
fn person(s: &Sample) -> Option<&crate::engine::PersonSample> {
    s.people
        .iter()
        .reduce(|a, b| if b.control.distance < a.control.distance { b } else { a })
}

/// A level's record in a sample (`None` in a variant with fewer levels).
fn level(s: &Sample, k: usize) -> Option<&crate::control::LevelRecord> {
    s.control.levels.get(k)
}

const fn per_level(name: &'static str, unit: &'static str, meaning: &'static str, f: fn(&Sample, usize) -> f64) -> Column {
    Column {
        name,
        unit,
        meaning,
        values: Values::PerLevel(f),
        when: When::Levels,
    }
}

/// The column called `name`.
pub fn column(name: &str) -> Option<&'static Column> {
    COLUMNS.iter().find(|c| c.name == name)
}

/// The scalar accessor of the column called `name` (for figures); panics on a name that is not
/// a scalar column (a programming error, caught by the figures' tests).
#[cfg(feature = "plot")]
pub fn scalar_values(name: &str) -> fn(&Sample) -> f64 {
    match column(name).map(|c| c.values) {
        Some(Values::Scalar(f)) => f,
        _ => panic!("no scalar column '{name}'"),
    }
}

/// The per-level accessor of the column called `name` (for figures); panics on a name that is
/// not a per-level column (a programming error, caught by the figures' tests).
#[cfg(feature = "plot")]
pub fn level_values(name: &str) -> fn(&Sample, usize) -> f64 {
    match column(name).map(|c| c.values) {
        Some(Values::PerLevel(f)) => f,
        _ => panic!("no per-level column '{name}'"),
    }
}

/// The column table as `docs/columns.md` lists it (markdown): name, unit, meaning; per-joint
/// columns as `name_<joint>`.
pub fn markdown_table() -> String {
    let mut out = String::from("| column | unit | meaning |\n|---|---|---|\n");
    for c in COLUMNS {
        let name = match c.values {
            Values::Scalar(_) => c.name.to_string(),
            Values::PerJoint(_) | Values::PerLevelJoint(_) => format!("{}_<joint>", c.name),
            Values::PerLevel(_) => c.name.to_string(),
        };
        let when = match c.when {
            When::Always => "",
            When::Rotations => " (tasks with rotations)",
            When::MovingTargets => " (moving targets)",
            When::Limits => " (torque limits)",
            When::Observer => " (momentum observer)",
            When::Levels => " (more than two levels)",
            When::Humans => " (people in the world)",
        };
        out.push_str(&format!(
            "| `{name}` | {} | {}{when} |\n",
            if c.unit.is_empty() { "–" } else { c.unit },
            c.meaning
        ));
    }
    out
}
