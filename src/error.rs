//! The error for a value that does not fit: which field (a path such as `primary.damping` or
//! `shape.half_extents`) and why. Validation of nested input returns it; the scene loader adds
//! the location of the field in the file.

/// A field of the input and the reason it was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field}: {}", crate::text::Escaped(reason))]
pub struct FieldError {
    /// Path of the field, dot-separated (e.g. `primary.damping`); empty for the value itself.
    pub field: String,
    /// Why the value was refused.
    pub reason: String,
}

impl FieldError {
    /// The error for `field` with `reason`.
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// The same error one level down: `prefix.field`.
    pub fn within(self, prefix: &str) -> Self {
        Self {
            field: if self.field.is_empty() {
                prefix.to_string()
            } else {
                format!("{prefix}.{}", self.field)
            },
            reason: self.reason,
        }
    }
}

/// `Ok` if `x` is finite and within `[lo, hi]`, else the reason.
pub(crate) fn check_range(field: &str, x: f64, lo: f64, hi: f64, unit: &str) -> Result<(), FieldError> {
    if x.is_finite() && (lo..=hi).contains(&x) {
        Ok(())
    } else {
        use crate::text::num;
        Err(FieldError::new(
            field,
            format!("{} is not a finite number in [{}, {}]{unit}", num(x), num(lo), num(hi)),
        ))
    }
}

/// `Ok` if `x` is finite with `|x| ≤ bound`, else the reason.
pub(crate) fn check_within(field: &str, x: f64, bound: f64) -> Result<(), FieldError> {
    if x.is_finite() && x.abs() <= bound {
        Ok(())
    } else {
        use crate::text::num;
        Err(FieldError::new(
            field,
            format!("{} is not a finite number within ±{bound:e}", num(x)),
        ))
    }
}

/// `Ok` if `n` constraint-solver iterations (rapier's or MuJoCo's) are within
/// [`crate::limits::SOLVER_ITERATIONS_RANGE`], else the reason.
pub(crate) fn check_solver_iterations(field: &str, n: usize) -> Result<(), FieldError> {
    let (lo, hi) = crate::limits::SOLVER_ITERATIONS_RANGE;
    if (lo..=hi).contains(&n) {
        Ok(())
    } else {
        Err(FieldError::new(field, format!("{n} is not in {lo}..={hi}")))
    }
}

/// `Ok` if `h` is a physics step a plant may take: finite, from the shortest control period
/// over the most substeps, `DT_RANGE.0 / MAX_SUBSTEPS`, up to the longest period `DT_RANGE.1`
/// ([`crate::limits`]).
pub(crate) fn check_physics_step(field: &str, h: f64) -> Result<(), FieldError> {
    use crate::limits::{DT_RANGE, MAX_SUBSTEPS};
    check_range(field, h, DT_RANGE.0 / MAX_SUBSTEPS as f64, DT_RANGE.1, " s")
}

/// A direction given as three numbers: finite, each within ±10⁶, not zero (norm > 10⁻⁹).
pub(crate) fn check_direction(field: &str, d: &[f64; 3]) -> Result<nalgebra::Vector3<f64>, FieldError> {
    let v = nalgebra::Vector3::from(*d);
    if v.iter().all(|x| x.is_finite() && x.abs() <= 1e6) && v.norm() > 1e-9 {
        Ok(v)
    } else {
        Err(FieldError::new(field, "must be a finite, non-zero direction"))
    }
}

/// `Ok` if a sampled plant may take `n` physics steps per control period: 1 to
/// [`crate::limits::MAX_SUBSTEPS`] (a scene's `substeps`, a sampled plant's `Timing` and the bevy
/// plugin's), else the reason.
pub(crate) fn check_substeps(field: &str, n: usize) -> Result<(), FieldError> {
    use crate::limits::MAX_SUBSTEPS;
    if (1..=MAX_SUBSTEPS).contains(&n) {
        Ok(())
    } else {
        Err(FieldError::new(field, format!("{n} is not in 1..={MAX_SUBSTEPS}")))
    }
}

/// `Ok` if something commanded or scripted to move (a circle's target, a person's anchor) moves
/// at most [`crate::limits::MAX_TARGET_SPEED`]; `what` names it in the reason.
pub(crate) fn check_target_speed(field: &str, what: &str, speed: f64) -> Result<(), FieldError> {
    check_target_rate(field, what, speed, crate::limits::MAX_TARGET_SPEED, "m/s")
}

/// A commanded rate `rate` (a target's speed, turn rate or a joint target's speed) at most `max`
/// `unit`; `what` names what would move, for the message.
pub(crate) fn check_target_rate(field: &str, what: &str, rate: f64, max: f64, unit: &str) -> Result<(), FieldError> {
    if rate <= max {
        Ok(())
    } else {
        Err(FieldError::new(
            field,
            format!("{what} would move at {} {unit}; at most {max} {unit}", crate::text::num(rate)),
        ))
    }
}
