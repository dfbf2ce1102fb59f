//! Parameters of the hierarchical impedance controller (serde, so scenes can embed them).

use super::actuation::TorqueLimits;
use super::observer::CollisionDetection;
use super::profile::Profile;
use super::tank::TankParams;
use crate::error::FieldError;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// A gain matrix: `Isotropic(k)` is `k·I`, `Diagonal([..])` a diagonal matrix, `Matrix([[..]])`
/// a full (symmetric) matrix — the last is accepted for damping only.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Gain {
    /// `k·I`.
    Isotropic(f64),
    /// `diag(d)`, one entry per coordinate.
    Diagonal(Vec<f64>),
    /// A full symmetric matrix, row by row (damping only).
    Matrix(Vec<Vec<f64>>),
}

impl Gain {
    /// The `dim × dim` matrix, or why it cannot be one (the error's field is the gain itself:
    /// put it in place with [`FieldError::within`]).
    pub fn to_matrix(&self, dim: usize) -> Result<DMatrix<f64>, FieldError> {
        if dim > crate::limits::MAX_DOF.max(6) {
            return Err(FieldError::new(
                "",
                format!(
                    "a gain of {dim} × {dim}: at most {} × {}",
                    crate::limits::MAX_DOF,
                    crate::limits::MAX_DOF
                ),
            ));
        }
        self.matrix(dim).map_err(|reason| FieldError::new("", reason))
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
    pub fn diagonal(&self, dim: usize) -> Result<Vec<f64>, FieldError> {
        if matches!(self, Gain::Matrix(_)) {
            return Err(FieldError::new("", "a stiffness must be Isotropic(k) or Diagonal([..])"));
        }
        let m = self.to_matrix(dim)?;
        Ok((0..dim).map(|i| m[(i, i)]).collect())
    }
}

/// `K(t) = constant + k(t) · diag(weights)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stiffness {
    /// The constant part K_c (N/m, N m/rad).
    pub constant: Gain,
    /// The time profile k(t) of the variable part K_d(t) (default: zero).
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
    /// The constant stiffness `k·I`, no variable part.
    pub fn constant(k: f64) -> Self {
        Self {
            constant: Gain::Isotropic(k),
            variable: Profile::Zero,
            weights: None,
        }
    }
    /// The constant part `k·I` plus the variable part `variable` with unit weights.
    pub fn varying(k: f64, variable: Profile) -> Self {
        Self {
            constant: Gain::Isotropic(k),
            variable,
            weights: None,
        }
    }
}

/// A coordinate of the tip: a translation along, or a rotation about, an axis of the task
/// frame. They are the rows of the tip's geometric Jacobian `[v; ω] = J q̇` (in the task frame).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Coordinate {
    /// Translation along x.
    X,
    /// Translation along y.
    Y,
    /// Translation along z.
    Z,
    /// Rotation about x.
    RX,
    /// Rotation about y.
    RY,
    /// Rotation about z.
    RZ,
}

impl Coordinate {
    /// The row of `[v; ω]`: 0–2 translations, 3–5 rotations.
    pub fn index(self) -> usize {
        match self {
            Coordinate::X => 0,
            Coordinate::Y => 1,
            Coordinate::Z => 2,
            Coordinate::RX => 3,
            Coordinate::RY => 4,
            Coordinate::RZ => 5,
        }
    }
    /// True for RX, RY and RZ.
    pub fn is_rotation(self) -> bool {
        self.index() >= 3
    }
}

/// The frame whose axes the task's coordinates, stiffnesses and dampings are expressed in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum TaskFrame {
    /// The world's axes.
    #[default]
    World,
    /// The axes of the (internal) target pose, which move with it.
    Target,
}

fn default_target_gain() -> f64 {
    5.0
}

/// The primary task: coordinates of the tip pose held at the target by a spring-damper.
///
/// Translations: `target` gives one value per translational coordinate in the world frame (as
/// before orientation existed), or the target frame's full position (three values) in the
/// target frame. Rotations: the rotational spring `V = 2εᵀK_oε` of the error quaternion of
/// `R_e = R̂_dᵀR` (`extensions.md`), about all three axes; a strict subset of RX, RY, RZ is a
/// potential only for an arm that cannot rotate about the other axes (a planar arm), which is
/// checked at validation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PrimaryTask {
    /// The controlled coordinates of the tip, in order (the rows of x₁).
    pub coordinates: Vec<Coordinate>,
    /// The frame whose axes the coordinates, stiffness and damping use (default: world).
    #[serde(default)]
    pub frame: TaskFrame,
    /// The target position \[m\]: [`PrimaryTask::target_len`] values, as described above.
    pub target: Vec<f64>,
    /// The target orientation as roll, pitch, yaw \[rad\] (needed when the task has rotations).
    #[serde(default)]
    pub orientation: Option<[f64; 3]>,
    /// Translational stiffness K₁ (diagonal) [N/m].
    pub stiffness: Stiffness,
    /// Translational damping D₁ [N s/m].
    pub damping: Gain,
    /// Rotational stiffness K_o [N m/rad] (3 × 3 in the target frame: isotropic, diagonal or a
    /// full SPD matrix; its variable part is diag(weights)·k(t)).
    #[serde(default)]
    pub rotational_stiffness: Option<Stiffness>,
    /// Rotational damping D_o [N m s/rad] (3 × 3, task frame).
    #[serde(default)]
    pub rotational_damping: Option<Gain>,
    /// The commanded target over time (default: fixed).
    #[serde(default)]
    pub trajectory: Option<super::trajectory::Trajectory>,
    /// ρ₁ [1/s]: pulls the internal target back to the commanded one while the valve is open.
    #[serde(default = "default_target_gain")]
    pub target_gain: f64,
}

impl Default for PrimaryTask {
    /// The tip position (X, Y, Z) at the origin, 100 N/m, 10 N s/m.
    fn default() -> Self {
        Self {
            coordinates: vec![Coordinate::X, Coordinate::Y, Coordinate::Z],
            frame: TaskFrame::World,
            target: vec![0.0; 3],
            orientation: None,
            stiffness: Stiffness::constant(100.0),
            damping: Gain::Isotropic(10.0),
            rotational_stiffness: None,
            rotational_damping: None,
            trajectory: None,
            target_gain: default_target_gain(),
        }
    }
}

impl PrimaryTask {
    /// The translational coordinates, in order.
    pub fn translations(&self) -> impl Iterator<Item = Coordinate> + '_ {
        self.coordinates.iter().copied().filter(|c| !c.is_rotation())
    }
    /// True if the task has rotations.
    pub fn has_rotation(&self) -> bool {
        self.coordinates.iter().any(|c| c.is_rotation())
    }
    /// The number of values `target` (and a waypoint's `position`) must have.
    pub fn target_len(&self) -> usize {
        match self.frame {
            TaskFrame::World => self.translations().count(),
            TaskFrame::Target if self.translations().count() > 0 => 3,
            TaskFrame::Target => 0,
        }
    }
}

/// The null-space task: joint positions `x₂ = q` held at `target` by a spring-damper acting
/// through the projection `P`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NullSpaceTask {
    /// The target joint positions x₂d, one per joint [rad, or m for a prismatic joint].
    pub target: Vec<f64>,
    /// Joint stiffness K₂ (diagonal) [N m/rad].
    pub stiffness: Stiffness,
    /// Joint damping D₂ [N m s/rad].
    pub damping: Gain,
    /// ρ [1/s]: pulls the controller state x̂₂ back to x₂ while the valve α is open.
    pub drift_gain: f64,
    /// The commanded joint target over time (default: fixed).
    #[serde(default)]
    pub trajectory: Option<super::trajectory::JointTrajectory>,
    /// [1/s]: pulls the internal joint target back to the commanded one while the valve is open.
    #[serde(default = "default_target_gain")]
    pub target_gain: f64,
}

impl Default for NullSpaceTask {
    /// No target joints (set `target`), 10 N m/rad, 1 N m s/rad, ρ = 5/s.
    fn default() -> Self {
        Self {
            target: Vec::new(),
            stiffness: Stiffness::constant(10.0),
            damping: Gain::Isotropic(1.0),
            drift_gain: 5.0,
            trajectory: None,
            target_gain: default_target_gain(),
        }
    }
}

/// A strictly prioritised Cartesian task between the primary task and the joint posture
/// (`hierarchy.md`): coordinates of a frame of the chain, held by a spring-damper acting
/// through the level's projector `P_i`, so that it never disturbs a level above it.
///
/// Translations are world coordinates of the frame's origin; rotations are all three of RX, RY,
/// RZ (the quaternion spring `V = 2εᵀK_oε` of `R_dᵀR̂`, `extensions.md`) or none. Like the
/// joint posture, the level's spring acts on an internal state `x̂_i` that follows the level's
/// passive flow `v_i = J_i P_iᵀ q̇`; its coupling `ν_i` is paid by the tank.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskLevel {
    /// The frame (a link of the URDF, or a merged fixed frame) whose pose the level controls
    /// (default: the tip).
    #[serde(default)]
    pub frame: Option<String>,
    /// The controlled coordinates of the frame (translations in order, then RX, RY, RZ).
    pub coordinates: Vec<Coordinate>,
    /// The target position \[m\]: one world value per translational coordinate.
    #[serde(default)]
    pub target: Vec<f64>,
    /// The target orientation as roll, pitch, yaw \[rad\] (needed when the level has rotations).
    #[serde(default)]
    pub orientation: Option<[f64; 3]>,
    /// Translational stiffness (diagonal) [N/m] (needed when the level has translations).
    #[serde(default)]
    pub stiffness: Option<Stiffness>,
    /// Translational damping [N s/m] (world axes).
    #[serde(default)]
    pub damping: Option<Gain>,
    /// Rotational stiffness K_o [N m/rad] (3 × 3, target frame).
    #[serde(default)]
    pub rotational_stiffness: Option<Stiffness>,
    /// Rotational damping [N m s/rad] (3 × 3, world axes).
    #[serde(default)]
    pub rotational_damping: Option<Gain>,
    /// ρ_i [1/s]: pulls the internal state x̂_i back to x_i while the valve α_i is open.
    #[serde(default = "default_level_drift_gain")]
    pub drift_gain: f64,
}

fn default_level_drift_gain() -> f64 {
    5.0
}

impl TaskLevel {
    /// Checks the level's own numbers (`at` names a field of it).
    fn validate(&self, _n: usize, at: &dyn Fn(&str) -> String) -> Result<(), FieldError> {
        let c = &self.coordinates;
        if c.is_empty() || c.len() > 6 {
            return Err(err(
                at("coordinates"),
                format!("{} coordinates: choose 1 to 6 of X, Y, Z, RX, RY, RZ", c.len()),
            ));
        }
        for (i, x) in c.iter().enumerate() {
            if c[..i].contains(x) {
                return Err(err(at("coordinates"), format!("{x:?} is listed twice")));
            }
            if !x.is_rotation() && c[..i].iter().any(|y| y.is_rotation()) {
                return Err(err(at("coordinates"), "list the translations first, then RX, RY, RZ"));
            }
        }
        let rotations = c.iter().filter(|x| x.is_rotation()).count();
        if rotations != 0 && rotations != 3 {
            return Err(err(
                at("coordinates"),
                "a middle level's rotations are all three of RX, RY, RZ (the quaternion spring) or none",
            ));
        }
        let mt = self.translations().count();
        check_target(&at("target"), &self.target, mt, "the level has {} translational coordinates")?;
        let pairs = [
            ("stiffness", self.stiffness.is_some(), mt > 0),
            ("damping", self.damping.is_some(), mt > 0),
            ("orientation", self.orientation.is_some(), rotations > 0),
            ("rotational_stiffness", self.rotational_stiffness.is_some(), rotations > 0),
            ("rotational_damping", self.rotational_damping.is_some(), rotations > 0),
        ];
        for (f, given, needed) in pairs {
            match (given, needed) {
                (false, true) => return Err(err(at(f), format!("the level's coordinates need its {}", f.replace('_', " ")))),
                (true, false) => return Err(err(at(f), "the level has no coordinate this applies to")),
                _ => {}
            }
        }
        if let (Some(k), Some(d)) = (&self.stiffness, &self.damping) {
            check_stiffness(&at("stiffness"), k, mt)?;
            let dm = d.to_matrix(mt).map_err(|e| e.within(&at("damping")))?;
            check_spd(&dm).map_err(|r| err(at("damping"), r))?;
        }
        if let (Some(rpy), Some(k), Some(d)) = (self.orientation, &self.rotational_stiffness, &self.rotational_damping) {
            for x in rpy {
                crate::error::check_range(&at("orientation"), x, -crate::limits::MAX_ANGLE, crate::limits::MAX_ANGLE, " rad")?;
            }
            check_rotational_stiffness(&at("rotational_stiffness"), k)?;
            let dm = d.to_matrix(3).map_err(|e| e.within(&at("rotational_damping")))?;
            check_spd(&dm).map_err(|r| err(at("rotational_damping"), r))?;
        }
        check_rate(&at("drift_gain"), self.drift_gain)
    }

    /// The translational coordinates, in order.
    pub fn translations(&self) -> impl Iterator<Item = Coordinate> + '_ {
        self.coordinates.iter().copied().filter(|c| !c.is_rotation())
    }
    /// True if the level has rotations.
    pub fn has_rotation(&self) -> bool {
        self.coordinates.iter().any(|c| c.is_rotation())
    }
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
    /// The primary (task-space) impedance.
    pub primary: PrimaryTask,
    /// The strictly prioritised Cartesian levels between the primary task and the joint posture,
    /// highest first (`hierarchy.md`; default: none, the paper's two levels).
    #[serde(default)]
    pub levels: Vec<TaskLevel>,
    /// The null-space (joint) impedance: the last level, the joint posture.
    pub null_space: NullSpaceTask,
    /// The energy tank.
    pub tank: TankParams,
    /// The handling of singularities of the primary task.
    #[serde(default)]
    pub singularity: SingularityParams,
    /// Torque and torque-rate limits of the actuators (default: none).
    #[serde(default)]
    pub limits: TorqueLimits,
    /// K_O [1/s] of the momentum observer of the external joint torque (default: no observer).
    #[serde(default)]
    pub observer_gain: Option<f64>,
    /// Collision detection on the observer's residual (needs `observer_gain`).
    #[serde(default)]
    pub collision: Option<CollisionDetection>,
    /// The energy budget for contacts with people (default: none; the people are still watched
    /// and logged when the engine has any).
    #[serde(default)]
    pub safety: Option<super::safety::SafetyParams>,
}

impl Default for ControllerParams {
    /// The default tasks (set the null-space target), tank and singularity handling; no limits,
    /// no observer.
    fn default() -> Self {
        Self {
            primary: PrimaryTask::default(),
            levels: Vec::new(),
            null_space: NullSpaceTask::default(),
            tank: TankParams::default(),
            singularity: SingularityParams::default(),
            limits: TorqueLimits::default(),
            observer_gain: None,
            collision: None,
            safety: None,
        }
    }
}

fn err(field: impl Into<String>, reason: impl Into<String>) -> FieldError {
    FieldError::new(field, reason)
}

/// Whether `m` is symmetric up to round-off of its entries (a NaN entry is left to the
/// finiteness checks).
fn is_symmetric(m: &DMatrix<f64>) -> bool {
    let asymmetry = (m - m.transpose()).abs().max();
    asymmetry.is_nan() || asymmetry <= 1e-12 * (1.0 + m.abs().max())
}

/// Checks that a symmetric matrix is positive definite (the reason names the eigenvalue).
pub(crate) fn check_spd(m: &DMatrix<f64>) -> Result<(), String> {
    if !is_symmetric(m) {
        return Err("is not symmetric".into());
    }
    let e = m.clone().symmetric_eigenvalues();
    if e.min() <= 0.0 {
        return Err(format!("is not positive definite (smallest eigenvalue {:.3e})", e.min()));
    }
    Ok(())
}

/// A target of `expected` finite entries; `what` says what the length counts (`{}` = expected).
fn check_target(field: &str, v: &[f64], expected: usize, what: &str) -> Result<(), FieldError> {
    if v.len() != expected {
        return Err(err(
            field,
            format!("has {} entries, {}", v.len(), what.replace("{}", &expected.to_string())),
        ));
    }
    for &x in v {
        crate::error::check_within(field, x, crate::limits::MAX_POSITION)?;
    }
    Ok(())
}

fn check_stiffness(field: &str, s: &Stiffness, dim: usize) -> Result<(), FieldError> {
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
    for &x in &w {
        crate::error::check_within(&format!("{field}.weights"), x, crate::limits::MAX_GAIN)?;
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
        let high = c + (kmin * wi).max(kmax * wi);
        if high > crate::limits::MAX_GAIN {
            return Err(err(
                format!("{field}.variable"),
                format!(
                    "the total stiffness of axis {i} would reach {high:e}, beyond the limit of {:e}",
                    crate::limits::MAX_GAIN
                ),
            ));
        }
    }
    Ok(())
}

/// `Ok` if `x` is a rate in [0, MAX_RATE] 1/s.
fn check_rate(field: &str, x: f64) -> Result<(), FieldError> {
    crate::error::check_range(field, x, 0.0, crate::limits::MAX_RATE, " 1/s")
}

/// A 3 × 3 rotational stiffness: K_c + k(t)·diag(w) symmetric positive semi-definite, its
/// largest eigenvalue at most [`crate::limits::MAX_GAIN`], for every value k(t) takes (checked
/// at its extremes: the set of such k is an interval, and both bounds are convex in k).
fn check_rotational_stiffness(field: &str, s: &Stiffness) -> Result<(), FieldError> {
    let kc = s.constant.to_matrix(3).map_err(|e| e.within(&format!("{field}.constant")))?;
    s.variable.validate().map_err(|e| e.within(&format!("{field}.variable")))?;
    let w = match &s.weights {
        Some(w) if w.len() != 3 => return Err(err(format!("{field}.weights"), format!("has {} entries, expected 3", w.len()))),
        Some(w) => w.clone(),
        None => vec![1.0; 3],
    };
    for &x in &w {
        crate::error::check_within(&format!("{field}.weights"), x, crate::limits::MAX_GAIN)?;
    }
    let wd = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(w));
    // The constant part on its own first, so that its own fault is named as its.
    if !is_symmetric(&kc) {
        return Err(err(format!("{field}.constant"), "is not symmetric"));
    }
    let e = kc.clone().symmetric_eigenvalues().min();
    if e < -1e-12 * (1.0 + kc.abs().max()) {
        return Err(err(
            format!("{field}.constant"),
            format!("the rotational stiffness would have the eigenvalue {e:.3e} < 0"),
        ));
    }
    for k in [s.variable.min_value(), s.variable.max_value()] {
        let total = &kc + &wd * k;
        if !is_symmetric(&total) {
            return Err(err(format!("{field}.constant"), "is not symmetric"));
        }
        let eigenvalues = total.symmetric_eigenvalues();
        let e = eigenvalues.min();
        if e < -1e-12 * (1.0 + kc.abs().max()) {
            return Err(err(
                format!("{field}.variable"),
                format!("the rotational stiffness would have the eigenvalue {e:.3e} < 0"),
            ));
        }
        // The translational stiffness's bound, on the largest eigenvalue.
        let high = eigenvalues.max();
        if high > crate::limits::MAX_GAIN {
            return Err(err(
                format!("{field}.variable"),
                format!(
                    "the rotational stiffness would reach the eigenvalue {high:e}, beyond the limit of {:e}",
                    crate::limits::MAX_GAIN
                ),
            ));
        }
    }
    Ok(())
}

impl ControllerParams {
    /// Checks every number against a robot with `n` joints (the checks that need the robot's
    /// kinematics are [`super::Controller::new`]'s).
    pub fn validate(&self, n: usize) -> Result<(), FieldError> {
        self.validate_primary(n)?;
        self.validate_levels(n)?;
        self.validate_null_space(n)?;
        self.tank.validate().map_err(|e| e.within("tank"))?;
        let s = &self.singularity;
        if !(s.threshold > 0.0 && s.threshold <= 1.0) {
            return Err(err("singularity.threshold", format!("{} is not in (0, 1]", s.threshold)));
        }
        crate::error::check_range(
            "singularity.max_damping",
            s.max_damping,
            0.0,
            crate::limits::MAX_SINGULARITY_DAMPING,
            "",
        )?;
        self.limits.validate(n)?;
        if let Some(s) = &self.safety {
            s.validate().map_err(|e| e.within("safety"))?;
        }
        self.validate_observer()
    }

    fn validate_observer(&self) -> Result<(), FieldError> {
        if let Some(k) = self.observer_gain {
            crate::error::check_range("observer_gain", k, 0.0, crate::limits::MAX_RATE, " 1/s")?;
            if k <= 0.0 {
                return Err(err("observer_gain", format!("{k} must be > 0")));
            }
        }
        if let Some(c) = &self.collision {
            if self.observer_gain.is_none() {
                return Err(err("collision", "collision detection needs the observer: set observer_gain"));
            }
            crate::error::check_range("collision.threshold", c.threshold, 0.0, crate::limits::MAX_GAIN, " N m")?;
            if c.threshold <= 0.0 {
                return Err(err("collision.threshold", format!("{} must be > 0", c.threshold)));
            }
            if let Some(r) = &c.reaction {
                r.validate().map_err(|e| e.within("collision.reaction"))?;
            }
        }
        Ok(())
    }

    fn validate_primary(&self, n: usize) -> Result<(), FieldError> {
        let p = &self.primary;
        let m = p.coordinates.len();
        if m == 0 || m > 6 {
            return Err(err(
                "primary.coordinates",
                format!("{m} coordinates: choose 1 to 6 of X, Y, Z, RX, RY, RZ"),
            ));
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
        let mt = p.translations().count();
        let what = match p.frame {
            TaskFrame::World => "the task has {} translational coordinates",
            TaskFrame::Target => "the target frame's position has {} coordinates",
        };
        check_target("primary.target", &p.target, p.target_len(), what)?;
        check_stiffness("primary.stiffness", &p.stiffness, mt)?;
        let d1 = p.damping.to_matrix(mt).map_err(|e| e.within("primary.damping"))?;
        if mt > 0 {
            check_spd(&d1).map_err(|r| err("primary.damping", r))?;
        }
        self.validate_rotations()?;
        if let Some(tr) = &p.trajectory {
            tr.validate(p.target_len(), p.has_rotation())
                .map_err(|e| e.within("primary.trajectory"))?;
        }
        check_rate("primary.target_gain", p.target_gain)
    }

    fn validate_levels(&self, n: usize) -> Result<(), FieldError> {
        if self.levels.len() + 2 > crate::limits::MAX_LEVELS {
            return Err(err(
                "levels",
                format!(
                    "{} middle levels: at most {} priority levels in all",
                    self.levels.len(),
                    crate::limits::MAX_LEVELS
                ),
            ));
        }
        let mut rows = self.primary.coordinates.len();
        for (i, level) in self.levels.iter().enumerate() {
            let at = |f: &str| format!("levels[{i}].{f}");
            level.validate(n, &at)?;
            rows += level.coordinates.len();
            if rows >= n {
                return Err(err(
                    at("coordinates"),
                    format!("the levels above the joint posture have {rows} coordinates in all: a {n}-joint arm needs fewer than {n}"),
                ));
            }
        }
        Ok(())
    }

    fn validate_rotations(&self) -> Result<(), FieldError> {
        let p = &self.primary;
        if !p.has_rotation() {
            for (f, given) in [
                ("primary.orientation", p.orientation.is_some()),
                ("primary.rotational_stiffness", p.rotational_stiffness.is_some()),
                ("primary.rotational_damping", p.rotational_damping.is_some()),
            ] {
                if given {
                    return Err(err(f, "the task has no rotational coordinate (RX, RY, RZ)"));
                }
            }
            return Ok(());
        }
        let rpy = p.orientation.ok_or_else(|| {
            err(
                "primary.orientation",
                "a task with rotations needs the target orientation (roll, pitch, yaw)",
            )
        })?;
        for x in rpy {
            crate::error::check_range(
                "primary.orientation",
                x,
                -crate::limits::MAX_ANGLE,
                crate::limits::MAX_ANGLE,
                " rad",
            )?;
        }
        let ks = p
            .rotational_stiffness
            .as_ref()
            .ok_or_else(|| err("primary.rotational_stiffness", "a task with rotations needs a rotational stiffness"))?;
        check_rotational_stiffness("primary.rotational_stiffness", ks)?;
        let dg = p
            .rotational_damping
            .as_ref()
            .ok_or_else(|| err("primary.rotational_damping", "a task with rotations needs a rotational damping"))?;
        let d = dg.to_matrix(3).map_err(|e| e.within("primary.rotational_damping"))?;
        check_spd(&d).map_err(|r| err("primary.rotational_damping", r))
    }

    fn validate_null_space(&self, n: usize) -> Result<(), FieldError> {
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
        if let Some(tr) = &ns.trajectory {
            tr.validate(n).map_err(|e| e.within("null_space.trajectory"))?;
        }
        check_rate("null_space.target_gain", ns.target_gain)
    }

    /// The first-order gains a control period `dt` must resolve: ρ·dt ≤
    /// [`crate::limits::MAX_GAIN_TIMES_DT`] for the drift, target and observer gains (an explicit
    /// step is unstable beyond about 2).
    pub fn validate_against_dt(&self, dt: f64) -> Result<(), FieldError> {
        use crate::limits::MAX_GAIN_TIMES_DT;
        for (field, gain) in [
            ("null_space.drift_gain", Some(self.null_space.drift_gain)),
            ("primary.target_gain", Some(self.primary.target_gain)),
            ("null_space.target_gain", Some(self.null_space.target_gain)),
            ("observer_gain", self.observer_gain),
        ]
        .into_iter()
        .chain(self.levels.iter().map(|l| ("levels.drift_gain", Some(l.drift_gain))))
        {
            if let Some(k) = gain.filter(|k| k * dt > MAX_GAIN_TIMES_DT) {
                return Err(err(
                    field,
                    format!(
                        "{k} 1/s times dt = {dt} s is {}, more than {MAX_GAIN_TIMES_DT}: the control period cannot resolve it",
                        k * dt
                    ),
                ));
            }
        }
        Ok(())
    }

    /// True if either level's target moves (a trajectory).
    pub fn has_moving_targets(&self) -> bool {
        self.primary.trajectory.is_some() || self.null_space.trajectory.is_some()
    }
}
