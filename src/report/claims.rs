//! The paper's claims about its two experiments, each measured on the logs of a run.

use super::summary::{max_or_nan, min_or_nan};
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

/// max_t |a(t) − b(t)| of a column of two logs on the same time grid, over the times both have
/// (the shorter log's): 0 if either is empty, NaN if a difference is NaN.
pub fn max_difference(a: &VariantLog, b: &VariantLog, f: impl Fn(&Sample) -> f64) -> f64 {
    a.samples
        .iter()
        .zip(&b.samples)
        .map(|(x, y)| (f(x) - f(y)).abs())
        .fold(0.0, max_or_nan)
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

/// Why a claim about `logs` has nothing to measure (one of them has no samples); `None` if it
/// can be measured.
fn unmeasurable(logs: &[&VariantLog]) -> Option<String> {
    logs.iter()
        .find(|l| l.samples.is_empty())
        .map(|l| format!("variant '{}' has no samples", crate::text::Escaped(&l.name)))
}

/// The claim `id`: `measure` gives what was measured and whether it holds, unless there is
/// nothing to measure (`unmeasured`, why); then it does not hold and says why.
fn claim(id: &'static str, statement: &'static str, unmeasured: Option<String>, measure: impl FnOnce() -> (String, bool)) -> Claim {
    let (measured, holds) = match unmeasured {
        None => measure(),
        Some(why) => (format!("nothing measured: {why}"), false),
    };
    Claim {
        id,
        statement,
        measured,
        holds,
    }
}

fn find<'a>(run: &'a SceneRun, name: &str) -> Result<&'a VariantLog, MissingVariant> {
    run.variant(name).ok_or_else(|| MissingVariant {
        scene: run.info.scene.clone(),
        variant: name.to_string(),
    })
}

/// The claims of the paper's Figs. 3 and 4 on runs of `paper_experiment_1` (variants 1a, 1b,
/// 1c) and `paper_experiment_2` (2a, 2b, 2c).
///
/// A claim holds only on something measured: a claim about a variant without samples, or
/// (`passive`) with no tank-on variant, does not hold, and its `measured` text says why; a NaN
/// among the figures it compares makes it fail.
pub fn paper_claims(exp1: &SceneRun, exp2: &SceneRun, s_min: f64, s_max: f64) -> Result<Vec<Claim>, MissingVariant> {
    let (a1, b1, c1) = (find(exp1, "1a")?, find(exp1, "1b")?, find(exp1, "1c")?);
    let (a2, b2, c2) = (find(exp2, "2a")?, find(exp2, "2b")?, find(exp2, "2c")?);
    let mut claims = Vec::new();

    // The null-space torque does not disturb the primary task, but the primary closed loop
    // Λ_x(q) ẍ₁ + μ_x ẋ₁ = F₁ still depends on the null-space posture through Λ_x(q): the
    // curves agree to a few percent of the initial error, not to round-off.
    const PRIMARY: &str = "the primary error is the same in every case: curves within 5 % of the initial error, final errors below 1e-4 m";
    claims.push(claim("primary", PRIMARY, unmeasurable(&[a1, b1, c1, a2, b2, c2]), || {
        let e0 = max_or_nan(a1.samples[0].control.primary_error, 1e-12);
        let d1 = max_or_nan(max_difference(b1, a1, primary_error), max_difference(c1, a1, primary_error));
        let d2 = max_or_nan(max_difference(a2, c2, primary_error), max_difference(b2, c2, primary_error));
        let finals = [a1, b1, c1, a2, b2, c2]
            .iter()
            .map(|l| l.summary.final_primary_error)
            .fold(0.0, max_or_nan);
        let d = max_or_nan(d1, d2);
        let measured = format!(
            "max |e1 - e1_ref| = {d1:.2e} m (exp. 1), {d2:.2e} m (exp. 2) = {:.1} % of the initial {e0:.3} m; largest final error {finals:.1e} m",
            100.0 * d / e0
        );
        (measured, d < PRIMARY_SAME_FRACTION * e0 && finals < 1e-4)
    }));

    const CLAIM_1A: &str = "1a (tank off): S_o rises by more than 0.5 J at some point";
    claims.push(claim("1a", CLAIM_1A, unmeasurable(&[a1]), || {
        let rise = a1.summary.max_total_energy_rise;
        (format!("S_o climbs {rise:.3} J above its running minimum"), rise > 0.5)
    }));

    const CLAIM_1B: &str = "1b: the tank empties between 0.1 s and 0.3 s, then x̂₂ departs from x₂ (deviation > 1e-3) and the final null-space error exceeds 1a's";
    claims.push(claim("1b", CLAIM_1B, unmeasurable(&[b1, a1]), || {
        let t_empty = b1.summary.tank_empty_at;
        let after = t_empty
            .map(|t| {
                b1.samples
                    .iter()
                    .filter(|r| r.control.t > t)
                    .map(|r| r.control.deviation)
                    .fold(0.0, max_or_nan)
            })
            .unwrap_or(0.0);
        let (fb, fa) = (b1.summary.final_null_error, a1.summary.final_null_error);
        (
            format!(
                "empty at {}, max deviation after {after:.3} rad, final null error {fb:.6} vs {fa:.6} rad",
                t_empty.map_or("never".into(), |t| format!("{t:.3} s"))
            ),
            t_empty.is_some_and(|t| (0.1..=0.3).contains(&t)) && after > 1e-3 && fb > fa,
        )
    }));

    const CLAIM_1C: &str = "1c: the refilled tank never empties and the errors equal 1a's";
    claims.push(claim("1c", CLAIM_1C, unmeasurable(&[c1, a1]), || {
        let de = max_or_nan(max_difference(c1, a1, primary_error), max_difference(c1, a1, null_error));
        (
            format!("min tank {:.3} J, max |error - 1a| = {de:.2e}", c1.summary.min_tank_energy),
            c1.summary.tank_empty_at.is_none() && de < SAME_ERROR,
        )
    }));

    const CLAIM_2B: &str = "2b: the tank empties and the actual stiffness then departs from the desired";
    claims.push(claim("2b", CLAIM_2B, unmeasurable(&[b2]), || {
        let dep_b = max_or_nan(b2.summary.max_primary_stiffness_departure, b2.summary.max_null_stiffness_departure);
        (
            format!(
                "empty at {}, max |K - K_des| = {:.3} N/m (primary), {:.3} N m/rad (null space)",
                b2.summary.tank_empty_at.map_or("never".into(), |t| format!("{t:.3} s")),
                b2.summary.max_primary_stiffness_departure,
                b2.summary.max_null_stiffness_departure
            ),
            b2.summary.tank_empty_at.is_some() && dep_b > 1.0,
        )
    }));

    const CLAIM_2C: &str = "2c: the actual stiffness equals the desired throughout and the tank never empties";
    claims.push(claim("2c", CLAIM_2C, unmeasurable(&[c2]), || {
        let dep_c = max_or_nan(c2.summary.max_primary_stiffness_departure, c2.summary.max_null_stiffness_departure);
        (
            format!("max |K - K_des| = {dep_c:.2e}, min tank {:.3} J", c2.summary.min_tank_energy),
            dep_c < 1e-9 && c2.summary.tank_empty_at.is_none(),
        )
    }));

    const PASSIVE: &str = "every tank-on case: S_o never increases from one step to the next (by more than 1e-8 J), the tank stays in [S_min, S_max] and owes nothing it could not pay";
    let tank_on: Vec<&VariantLog> = [b1, c1, a2, b2, c2].into_iter().filter(|l| l.summary.tank_enabled).collect();
    let unmeasured = if tank_on.is_empty() {
        Some("no variant of 1b, 1c, 2a, 2b, 2c has its tank on".to_string())
    } else {
        unmeasurable(&tank_on)
    };
    claims.push(claim("passive", PASSIVE, unmeasured, || {
        let worst = tank_on
            .iter()
            .map(|l| l.summary.max_total_energy_step_increase)
            .fold(f64::NEG_INFINITY, max_or_nan);
        let tmin = tank_on.iter().map(|l| l.summary.min_tank_energy).fold(f64::INFINITY, min_or_nan);
        let unpaid = tank_on.iter().map(|l| l.summary.unpaid_energy).fold(0.0, max_or_nan);
        let tmax = tank_on
            .iter()
            .map(|l| l.summary.max_tank_energy)
            .fold(f64::NEG_INFINITY, max_or_nan);
        (
            format!("largest step increase of S_o {worst:.2e} J; tank in [{tmin:.4}, {tmax:.4}] J; unpaid energy {unpaid:.1e} J"),
            worst <= ENERGY_STEP_TOLERANCE && tmin >= s_min && tmax <= s_max && unpaid <= ENERGY_STEP_TOLERANCE,
        )
    }));
    Ok(claims)
}
