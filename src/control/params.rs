//! Parameters of the hierarchical impedance controller (serde, so scenes can embed them).

use super::profile::Profile;
use super::tank::TankParams;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// A gain matrix: `Isotropic(k)` is `k·I`, `Diagonal([..])` a diagonal matrix, `Matrix([[..]])`
/// a full (symmetric) matrix — the last is accepted for damping only.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Gain {
    Isotropic(f64),
    Diagonal(Vec<f64>),
    Matrix(Vec<Vec<f64>>),
}

impl Gain {
    /// The `dim × dim` matrix, or why it cannot be one (the error's field is the gain itself:
    /// put it in place with [`ParamError::within`]).
    pub fn to_matrix(&self, dim: usize) -> Result<DMatrix<f64>, ParamError> {
        self.matrix(dim).map_err(|reason| ParamError::new("", reason))
    }

    fn matrix(&self, dim: usize) -> Result<DMatrix<f64>, String> {
        let m = match self {
            Gain::Diagonal(d) if d.len() > crate::limits::MAX_SAMPLES => return Err(format!("has {} entries, expected {dim}", d.len())),
            Gain::Matrix(rows) if rows.len() > crate::limits::MAX_SAMPLES => return Err(format!("must be {dim} × {dim}")),
            Gain::Isotropic(k) => DMatrix::from_diagonal_element(dim, dim, *k),
            Gain::Diagonal(d) => {
                if d.len() != dim {
                    return Err(format!("has {} entries, expected {dim}", d.len()));
                }
                DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(d))
            }
            Gain::Matrix(rows) => {
                if rows.len() != dim || rows.iter().any(|r| r.len() != dim) {
                    return Err(format!("must be {dim} × {dim}"));
                }
                DMatrix::from_fn(dim, dim, |i, j| rows[i][j])
            }
        };
        if let Some(x) = m.iter().find(|x| !x.is_finite()) {
            return Err(format!("entry {} is not a finite number", crate::text::num(*x)));
        }
        if let Some(x) = m.iter().find(|x| x.abs() > crate::limits::MAX_GAIN) {
            return Err(format!("entry {x:e} is beyond the limit of {:e}", crate::limits::MAX_GAIN));
        }
        Ok(m)
    }

    /// The diagonal (for stiffness, which must be diagonal).
    pub fn diagonal(&self, dim: usize) -> Result<Vec<f64>, ParamError> {
        if matches!(self, Gain::Matrix(_)) {
            return Err(ParamError::new("", "a stiffness must be Isotropic(k) or Diagonal([..])"));
        }
        let m = self.to_matrix(dim)?;
        Ok((0..dim).map(|i| m[(i, i)]).collect())
    }
}

/// `K(t) = constant + k(t) · diag(weights)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stiffness {
    pub constant: Gain,
    #[serde(default = "zero_profile")]
    pub variable: Profile,
    /// Per-axis weights of the variable part (default: all ones).
    #[serde(default)]
    pub weights: Option<Vec<f64>>,
}

fn zero_profile() -> Profile {
    Profile::Zero
}

impl Stiffness {
    pub fn constant(k: f64) -> Self {
        Self {
            constant: Gain::Isotropic(k),
            variable: Profile::Zero,
            weights: None,
        }
    }
    pub fn varying(k: f64, variable: Profile) -> Self {
        Self {
            constant: Gain::Isotropic(k),
            variable,
            weights: None,
        }
    }
}

/// A Cartesian coordinate of the tip position.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Coordinate {
    X,
    Y,
    Z,
}

impl Coordinate {
    pub fn index(self) -> usize {
        match self {
            Coordinate::X => 0,
            Coordinate::Y => 1,
            Coordinate::Z => 2,
        }
    }
}

/// The primary task: `m` coordinates of the tip position, held at `target` by a spring-damper.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PrimaryTask {
    pub coordinates: Vec<Coordinate>,
    pub target: Vec<f64>,
    pub stiffness: Stiffness,
    pub damping: Gain,
}

/// The null-space task: joint positions `x₂ = q` held at `target` by a spring-damper acting
/// through the projection `P`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NullSpaceTask {
    pub target: Vec<f64>,
    pub stiffness: Stiffness,
    pub damping: Gain,
    /// ρ [1/s]: pulls the controller state x̂₂ back to x₂ while the valve α is open.
    pub drift_gain: f64,
}

/// How the controller behaves near kinematic singularities of the primary task.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SingularityParams {
    /// Below this conditioning measure w ∈ (0, 1] (geometric over arithmetic mean of the
    /// eigenvalues of the task Gram matrix), damping is added.
    pub threshold: f64,
    /// The damping added at w = 0, relative to the mean eigenvalue.
    pub max_damping: f64,
}

impl Default for SingularityParams {
    fn default() -> Self {
        Self {
            threshold: 0.05,
            max_damping: 0.01,
        }
    }
}

/// Everything the controller needs besides the robot model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerParams {
    pub primary: PrimaryTask,
    pub null_space: NullSpaceTask,
    pub tank: TankParams,
    #[serde(default)]
    pub singularity: SingularityParams,
}

/// A parameter that does not fit: the field (a path such as `primary.damping`) and the reason.
pub type ParamError = crate::error::FieldError;

fn err(field: impl Into<String>, reason: impl Into<String>) -> ParamError {
    ParamError::new(field, reason)
}

/// Checks that a symmetric matrix is positive definite (the reason names the eigenvalue).
pub(crate) fn check_spd(m: &DMatrix<f64>) -> Result<(), String> {
    if (m - m.transpose()).abs().max() > 1e-12 * (1.0 + m.abs().max()) {
        return Err("is not symmetric".into());
    }
    let e = m.clone().symmetric_eigenvalues();
    if e.min() <= 0.0 {
        return Err(format!("is not positive definite (smallest eigenvalue {:.3e})", e.min()));
    }
    Ok(())
}

/// A target of `expected` finite entries; `what` says what the length counts (`{}` = expected).
fn check_target(field: &str, v: &[f64], expected: usize, what: &str) -> Result<(), ParamError> {
    if v.len() != expected {
        return Err(err(
            field,
            format!("has {} entries, {}", v.len(), what.replace("{}", &expected.to_string())),
        ));
    }
    if let Some(x) = v.iter().find(|x| !x.is_finite() || x.abs() > crate::limits::MAX_POSITION) {
        return Err(err(
            field,
            format!("{x} is not a finite number within ±{}", crate::limits::MAX_POSITION),
        ));
    }
    Ok(())
}

fn check_stiffness(field: &str, s: &Stiffness, dim: usize) -> Result<(), ParamError> {
    let kc = s.constant.diagonal(dim).map_err(|e| e.within(&format!("{field}.constant")))?;
    if let Some(k) = kc.iter().find(|k| **k < 0.0) {
        return Err(err(
            format!("{field}.constant"),
            format!("{k} is negative: a stiffness must be ≥ 0"),
        ));
    }
    s.variable.validate().map_err(|e| e.within(&format!("{field}.variable")))?;
    let w = match &s.weights {
        Some(w) if w.len() != dim || w.len() > crate::limits::MAX_SAMPLES => {
            return Err(err(format!("{field}.weights"), format!("has {} entries, expected {dim}", w.len())));
        }
        Some(w) => w.clone(),
        None => vec![1.0; dim],
    };
    if let Some(x) = w.iter().find(|x| !x.is_finite() || x.abs() > crate::limits::MAX_GAIN) {
        return Err(err(
            format!("{field}.weights"),
            format!("{x} is not a finite number within ±{:e}", crate::limits::MAX_GAIN),
        ));
    }
    // K_c + k(t) w ≥ 0 for every t: the lowest value of k times each weight.
    let (kmin, kmax) = (s.variable.min_value(), s.variable.max_value());
    for (i, (c, wi)) in kc.iter().zip(&w).enumerate() {
        let low = c + (kmin * wi).min(kmax * wi);
        if low < 0.0 {
            return Err(err(
                format!("{field}.variable"),
                format!("the total stiffness of axis {i} would reach {low:.3} < 0"),
            ));
        }
    }
    Ok(())
}

impl ControllerParams {
    /// Checks every number against a robot with `n` joints.
    pub fn validate(&self, n: usize) -> Result<(), ParamError> {
        let p = &self.primary;
        let m = p.coordinates.len();
        if m == 0 || m > 3 {
            return Err(err("primary.coordinates", format!("{m} coordinates: choose 1 to 3 of X, Y, Z")));
        }
        for (i, c) in p.coordinates.iter().enumerate() {
            if p.coordinates[..i].contains(c) {
                return Err(err("primary.coordinates", format!("{c:?} is listed twice")));
            }
        }
        if m >= n {
            return Err(err(
                "primary.coordinates",
                format!("{m} task coordinates leave no null space on a {n}-joint arm"),
            ));
        }
        check_target("primary.target", &p.target, m, "the task has {} coordinates")?;
        check_stiffness("primary.stiffness", &p.stiffness, m)?;
        let d1 = p.damping.to_matrix(m).map_err(|e| e.within("primary.damping"))?;
        check_spd(&d1).map_err(|r| err("primary.damping", r))?;
        let ns = &self.null_space;
        check_target("null_space.target", &ns.target, n, "the robot has {} joints")?;
        check_stiffness("null_space.stiffness", &ns.stiffness, n)?;
        let d2 = ns.damping.to_matrix(n).map_err(|e| e.within("null_space.damping"))?;
        check_spd(&d2).map_err(|r| err("null_space.damping", r))?;
        if !(ns.drift_gain.is_finite() && (0.0..=crate::limits::MAX_RATE).contains(&ns.drift_gain)) {
            return Err(err(
                "null_space.drift_gain",
                format!(
                    "{} must be a finite number in [0, {:e}] 1/s",
                    ns.drift_gain,
                    crate::limits::MAX_RATE
                ),
            ));
        }
        self.tank.validate().map_err(|e| err(format!("tank.{}", e.field), e.reason))?;
        let s = &self.singularity;
        if !(s.threshold > 0.0 && s.threshold <= 1.0) {
            return Err(err("singularity.threshold", format!("{} is not in (0, 1]", s.threshold)));
        }
        if !(s.max_damping.is_finite() && s.max_damping >= 0.0) {
            return Err(err("singularity.max_damping", format!("{} must be ≥ 0", s.max_damping)));
        }
        Ok(())
    }
}
