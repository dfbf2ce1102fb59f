//! The paper's claims about its two experiments, each measured on the logs of a run.

use super::{SceneRun, VariantLog};
use crate::engine::Sample;

/// One claim, what was measured, and whether it holds.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Claim {
    /// Short identifier (e.g. `primary`).
    pub id: &'static str,
    /// What the paper claims, in words.
    pub statement: &'static str,
    /// What was measured on the runs, with units.
    pub measured: String,
    /// Whether the measurement supports the claim.
    pub holds: bool,
}

/// max_t |a(t) − b(t)| of a column of two logs on the same time grid.
pub fn max_difference(a: &VariantLog, b: &VariantLog, f: impl Fn(&Sample) -> f64) -> f64 {
    a.samples
        .iter()
        .zip(&b.samples)
        .map(|(x, y)| (f(x) - f(y)).abs())
        .fold(0.0, f64::max)
}

fn primary_error(s: &Sample) -> f64 {
    s.control.primary_error
}

fn null_error(s: &Sample) -> f64 {
    s.control.null_error
}

/// Largest step-to-step increase of S_o allowed in a tank-on case \[J\].
pub const ENERGY_STEP_TOLERANCE: f64 = 1e-8;
/// Two runs have "the same" error when they differ by less than this [m or rad].
pub const SAME_ERROR: f64 = 1e-3;
/// The primary error curves of all cases agree within this fraction of the initial error.
pub const PRIMARY_SAME_FRACTION: f64 = 0.05;

/// The claims need a variant the run does not have.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "scene '{}' has no variant '{}' (the paper's claims need it)",
    crate::text::Escaped(scene),
    crate::text::Escaped(variant)
)]
pub struct MissingVariant {
    /// The scene's name.
    pub scene: String,
    /// The variant it lacks.
    pub variant: String,
}

fn find<'a>(run: &'a SceneRun, name: &str) -> Result<&'a VariantLog, MissingVariant> {
    run.variant(name).ok_or_else(|| MissingVariant {
        scene: run.info.scene.clone(),
        variant: name.to_string(),
    })
}

/// The claims of the paper's Figs. 3 and 4 on runs of `paper_experiment_1` (variants 1a, 1b,
/// 1c) and `paper_experiment_2` (2a, 2b, 2c).
pub fn paper_claims(exp1: &SceneRun, exp2: &SceneRun, s_min: f64, s_max: f64) -> Result<Vec<Claim>, MissingVariant> {
    let (a1, b1, c1) = (find(exp1, "1a")?, find(exp1, "1b")?, find(exp1, "1c")?);
    let (a2, b2, c2) = (find(exp2, "2a")?, find(exp2, "2b")?, find(exp2, "2c")?);
    let mut claims = Vec::new();

    // The null-space torque does not disturb the primary task, but the primary closed loop
    // Λ_x(q) ẍ₁ + μ_x ẋ₁ = F₁ still depends on the null-space posture through Λ_x(q): the
    // curves agree to a few percent of the initial error, not to round-off.
    let e0 = a1.samples[0].control.primary_error.max(1e-12);
    let d1 = max_difference(b1, a1, primary_error).max(max_difference(c1, a1, primary_error));
    let d2 = max_difference(a2, c2, primary_error).max(max_difference(b2, c2, primary_error));
    let finals = [a1, b1, c1, a2, b2, c2]
        .iter()
        .map(|l| l.summary.final_primary_error)
        .fold(0.0, f64::max);
    claims.push(Claim {
        id: "primary",
        statement: "the primary error is the same in every case: curves within 5 % of the initial error, final errors below 1e-4 m",
        measured: format!(
            "max |e1 - e1_ref| = {d1:.2e} m (exp. 1), {d2:.2e} m (exp. 2) = {:.1} % of the initial {e0:.3} m; largest final error {finals:.1e} m",
            100.0 * d1.max(d2) / e0
        ),
        holds: d1.max(d2) < PRIMARY_SAME_FRACTION * e0 && finals < 1e-4,
    });

    let rise = a1.summary.max_total_energy_rise;
    claims.push(Claim {
        id: "1a",
        statement: "1a (tank off): S_o rises by more than 0.5 J at some point",
        measured: format!("S_o climbs {rise:.3} J above its running minimum"),
        holds: rise > 0.5,
    });

    let t_empty = b1.summary.tank_empty_at;
    let after = t_empty
        .map(|t| {
            b1.samples
                .iter()
                .filter(|r| r.control.t > t)
                .map(|r| r.control.deviation)
                .fold(0.0, f64::max)
        })
        .unwrap_or(0.0);
    let (fb, fa) = (b1.summary.final_null_error, a1.summary.final_null_error);
    claims.push(Claim {
        id: "1b",
        statement: "1b: the tank empties between 0.1 s and 0.3 s, then x̂₂ departs from x₂ (deviation > 1e-3) and the final null-space error exceeds 1a's",
        measured: format!(
            "empty at {}, max deviation after {after:.3} rad, final null error {fb:.6} vs {fa:.6} rad",
            t_empty.map_or("never".into(), |t| format!("{t:.3} s"))
        ),
        holds: t_empty.is_some_and(|t| (0.1..=0.3).contains(&t)) && after > 1e-3 && fb > fa,
    });

    let de = max_difference(c1, a1, primary_error).max(max_difference(c1, a1, null_error));
    claims.push(Claim {
        id: "1c",
        statement: "1c: the refilled tank never empties and the errors equal 1a's",
        measured: format!("min tank {:.3} J, max |error - 1a| = {de:.2e}", c1.summary.min_tank_energy),
        holds: c1.summary.tank_empty_at.is_none() && de < SAME_ERROR,
    });

    let dep_b = b2
        .summary
        .max_primary_stiffness_departure
        .max(b2.summary.max_null_stiffness_departure);
    claims.push(Claim {
        id: "2b",
        statement: "2b: the tank empties and the actual stiffness then departs from the desired",
        measured: format!(
            "empty at {}, max |K - K_des| = {:.3} N/m (primary), {:.3} N m/rad (null space)",
            b2.summary.tank_empty_at.map_or("never".into(), |t| format!("{t:.3} s")),
            b2.summary.max_primary_stiffness_departure,
            b2.summary.max_null_stiffness_departure
        ),
        holds: b2.summary.tank_empty_at.is_some() && dep_b > 1.0,
    });

    let dep_c = c2
        .summary
        .max_primary_stiffness_departure
        .max(c2.summary.max_null_stiffness_departure);
    claims.push(Claim {
        id: "2c",
        statement: "2c: the actual stiffness equals the desired throughout and the tank never empties",
        measured: format!("max |K - K_des| = {dep_c:.2e}, min tank {:.3} J", c2.summary.min_tank_energy),
        holds: dep_c < 1e-9 && c2.summary.tank_empty_at.is_none(),
    });

    let tank_on: Vec<&VariantLog> = [b1, c1, a2, b2, c2].into_iter().filter(|l| l.summary.tank_enabled).collect();
    let worst = tank_on
        .iter()
        .map(|l| l.summary.max_total_energy_step_increase)
        .fold(f64::NEG_INFINITY, f64::max);
    let tmin = tank_on.iter().map(|l| l.summary.min_tank_energy).fold(f64::INFINITY, f64::min);
    let unpaid = tank_on.iter().map(|l| l.summary.unpaid_energy).fold(0.0, f64::max);
    let tmax = tank_on.iter().map(|l| l.summary.max_tank_energy).fold(f64::NEG_INFINITY, f64::max);
    claims.push(Claim {
        id: "passive",
        statement: "every tank-on case: S_o never increases from one step to the next (by more than 1e-8 J), the tank stays in [S_min, S_max] and owes nothing it could not pay",
        measured: format!("largest step increase of S_o {worst:.2e} J; tank in [{tmin:.4}, {tmax:.4}] J; unpaid energy {unpaid:.1e} J"),
        holds: worst <= ENERGY_STEP_TOLERANCE && tmin >= s_min && tmax <= s_max && unpaid <= ENERGY_STEP_TOLERANCE,
    });
    Ok(claims)
}
