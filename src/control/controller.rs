//! The hierarchical variable-impedance controller made passive by an energy tank
//! (`controller.md`): a primary Cartesian compliance task, a null-space joint compliance task
//! acting through the projection `P = NᵀZ`, the decoupling torque `τ_d`, and one energy tank
//! (or one per level) paying for every non-passive action.
//!
//! ```text
//! τ  = g(q) + τ_d + J₁ᵀ F₁ + P F₂
//! F₁ = −K₁c x̃₁ − D₁ ẋ₁ − σ K₁d(t) x̃₁                 x̃₁ = x₁ − x₁d
//! F₂ = −K₂c x̃₂ − D₂ v₂ − γ K₂d(t) x̃₂                 x̃₂ = x̂₂ − x₂d
//! dx̂₂/dt = v₂ + ν,   ν = α (ξ + ρ (x₂ − x̂₂))
//! τ_d = J₁ᵀ μ_xn v_n + Nᵀ μ_nx ẋ₁,   μ_xn = Λ_x (J₁ M⁻¹ C − J̇₁) Zᵀ,   μ_nx = −μ_xnᵀ
//! ```
//!
//! `μ_nx = −μ_xnᵀ` is the off-diagonal block identity of `μ_e + μ_eᵀ = Λ̇_e` (it holds because C
//! is Christoffel-consistent); using it makes `q̇ᵀ τ_d = 0` hold exactly, not only to round-off
//! of a computed `Ṅ`. With the null-space task on joint positions (`x₂ = q`, `J₂ = I`),
//! `v₂ = Zᵀ N q̇` and `ξ = q̇ − v₂ = J₁⁺ J₁ q̇`.
//!
//! Every call is a transaction: the inputs are checked against the bounds of
//! [`crate::limits`], everything is computed into scratch, and the controller's state (x̂₂, the
//! tank, the memory of the previous sample, the null-space split) changes only if every result
//! is finite. An `Err` leaves the controller bit-identical to before.

use super::actuation::Actuation;
use super::diagnostics::Diagnostics;
use super::hierarchy::{Hierarchy, LevelGains, LevelLaw, level_law, level_storage, levels_of};
use super::impedance::{Candidate, StiffnessCommand, StiffnessGoal, transition};
use super::law::{General, LawInput, LawScratch, NullGains, PrimaryGains, RotationalGains, StoredEnergy, fixed_target_error};
use super::observer::MomentumObserver;
use super::params::{ControllerParams, TaskFrame};
use super::sampling::SampleMemory;
use super::state::{ControllerState, FlowScales};
use super::structure::{Shared, TaskRows};
use super::tank::{EnergyTank, TankParams};
use super::targets::{TargetMotion, Targets};
use super::trajectory::PoseCommand;
use crate::error::FieldError;
use crate::limits::{JOINT_LIMIT_MARGIN, MAX_CONTROL_DT, MAX_CONTROL_TIME, MAX_JOINT_POSITION};
use crate::model::linalg::{cholesky_solve_matrix, difference};
use crate::model::{Data, RobotModel};
use nalgebra::{DVector, Matrix3, SMatrix, SVector, UnitQuaternion};
use std::sync::Arc;

/// Why the controller refused an evaluation. The controller's state is unchanged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ControlError {
    /// A parameter or command does not fit (the field and the reason).
    #[error(transparent)]
    Param(#[from] FieldError),
    /// A vector given to the controller (a measured state, `tau_ext`, an output buffer) does not
    /// have one entry per degree of freedom.
    #[error("{what} has {got} entries, the model has {expected} degrees of freedom")]
    Length {
        /// The vector's name (for example `"q"` or `"qd"`).
        what: &'static str,
        /// The model's number of degrees of freedom.
        expected: usize,
        /// The vector's length.
        got: usize,
    },
    /// An entry of the measured state is NaN or infinite.
    #[error("measured {what}[{index}] is {value}, not a finite number")]
    NotFinite {
        /// The measured vector, `"q"` or `"qd"`.
        what: &'static str,
        /// The joint's index.
        index: usize,
        /// The entry's value.
        value: f64,
    },
    /// An entry is outside its accepted range: a position outside its joint's limits ±
    /// [`crate::limits::JOINT_LIMIT_MARGIN`], a speed beyond ±[`crate::limits::MAX_JOINT_SPEED`],
    /// or an external torque beyond ±[`crate::limits::MAX_GAIN`].
    #[error("measured {what}[{index}] = {value:e} is outside the accepted range [{lower:e}, {upper:e}]")]
    OutOfRange {
        /// The vector's name (`"q"`, `"qd"` or `"tau_ext"`).
        what: &'static str,
        /// The joint's index.
        index: usize,
        /// The entry's value, in the vector's unit (rad or m; rad/s or m/s; N m or N).
        value: f64,
        /// The lowest accepted value, in the same unit.
        lower: f64,
        /// The highest accepted value, in the same unit.
        upper: f64,
    },
    /// The time is not finite or is beyond ±[`crate::limits::MAX_CONTROL_TIME`].
    #[error("time {} s is not a finite number within ±{MAX_CONTROL_TIME:e} s", crate::text::num(*t))]
    Time {
        /// The time given (s).
        t: f64,
    },
    /// The time step is not in (0, [`crate::limits::MAX_CONTROL_DT`]].
    #[error("time step {} s is not in (0, {MAX_CONTROL_DT}] s", crate::text::num(*dt))]
    TimeStep {
        /// The step given (s).
        dt: f64,
    },
    /// The Cholesky factorisation of the mass matrix M(q) failed at this state.
    #[error("the mass matrix is not positive definite at this state (pivot {pivot} is {value:.3e})")]
    MassMatrix {
        /// Index of the first pivot that is not positive and finite.
        pivot: usize,
        /// Its value (the diagonal entry left after elimination).
        value: f64,
    },
    /// The Cholesky factorisation of the null-space inertia Λ_n = Z M Zᵀ failed at this state.
    #[error("the null-space inertia Z M Zᵀ is not positive definite at this state (pivot {pivot} is {value:.3e})")]
    NullSpaceInertia {
        /// Index of the first pivot that is not positive and finite.
        pivot: usize,
        /// Its value (the diagonal entry left after elimination).
        value: f64,
    },
    /// A computed quantity (a torque, a diagnostic, the next state) is not finite.
    #[error("the {quantity} is not a finite number at this state")]
    NonFinite {
        /// The quantity's name.
        quantity: &'static str,
    },
    /// A controller state or streamed null-space target given by the caller is refused (wrong
    /// length, not finite, out of bounds, a tank outside `[S_min, S_max]`), or a call came before
    /// the evaluation it needs.
    #[error("controller state: {reason}")]
    State {
        /// What is wrong.
        reason: String,
    },
    /// Not an error of the controller: the observer's residual crossed the collision threshold
    /// and the task's collision reaction took over (see [`super::CollisionDetection`]).
    #[error("collision detected: ‖r‖ = {norm:.3} N m > {threshold} N m")]
    Collision {
        /// Norm ‖r‖ of the momentum observer's residual, the external torque estimate (N m).
        norm: f64,
        /// The collision threshold it exceeded (N m).
        threshold: f64,
    },
}

/// The primary task's rows and gains, stored with 3 rows (up to three coordinates) or 6.
#[derive(Clone, Debug)]
enum Primary {
    Three(Box<(TaskRows<3>, PrimaryGains<3>)>),
    Six(Box<(TaskRows<6>, PrimaryGains<6>)>),
}

/// Runs `$body` with `$rows` and `$gains` bound to the primary task's rows and gains, whatever
/// their row count.
macro_rules! with_primary {
    ($primary:expr, |$rows:ident, $gains:ident| $body:expr) => {
        match $primary {
            Primary::Three(b) => {
                let (ref mut $rows, ref $gains) = **b;
                $body
            }
            Primary::Six(b) => {
                let (ref mut $rows, ref $gains) = **b;
                $body
            }
        }
    };
}

/// The controller: model, parameters, state, the memory of the last sample and the scratch.
#[derive(Clone, Debug)]
pub struct Controller {
    model: Arc<RobotModel>,
    params: ControllerParams,
    null: NullGains,
    primary: Primary,
    /// The rotational spring (full-pose tasks), the targets, and whether the general law runs
    /// (rotations, the target frame, or moving targets; else the paper's law, unchanged).
    rotation: Option<RotationalGains>,
    targets: Targets,
    general: bool,
    /// The middle levels (`hierarchy.md`; none: the paper's two levels) and their applied
    /// constant stiffnesses.
    levels: Option<Box<Hierarchy>>,
    level_gains: Vec<LevelGains>,
    /// The actuators' limits (none: the unlimited path) and the period of the rate window that
    /// [`Controller::evaluate`] uses (the reference engine's step).
    actuation: Option<Actuation>,
    window_dt: f64,
    /// The last period [`Controller::step`] checked the parameters' gains against (NaN before the
    /// first): the parameters change only through a new controller, so one check per period length.
    checked_dt: f64,
    /// The momentum observer (with `observer_gain`).
    observer: Option<Box<MomentumObserver>>,
    /// The commanded constant stiffnesses the applied ones move towards
    /// ([`Controller::set_stiffness`]).
    goal: Box<StiffnessGoal>,
    /// True once an evaluation succeeded (the dynamics workspace then holds a state).
    evaluated: bool,
    state: ControllerState,
    memory: Box<SampleMemory>,
    /// The record of the last successful evaluation (boxed, so that committing a new one swaps
    /// two pointers rather than two records).
    diag: Box<Diagnostics>,
    scratch: Scratch,
    /// The people the arm watches (none: no engine has given any).
    safety: Option<Box<super::safety::SafetyLayer>>,
}

/// Everything a step writes before it commits.
#[derive(Clone, Debug)]
struct Scratch {
    shared: Shared,
    law: LawScratch,
    state: ControllerState,
    memory: Box<SampleMemory>,
    diag: Box<Diagnostics>,
    /// Δq = q − q⁻.
    dq: DVector<f64>,
    /// Pᵀ = ZᵀN of the previous sample, where the re-base needs it (n × n).
    pt: nalgebra::DMatrix<f64>,
    /// The targets of this evaluation.
    motion: TargetMotion,
    observer: Option<Box<MomentumObserver>>,
    /// The null-space gains of a stiffness transition (equal to the applied ones but for K₂c).
    null_cand: NullGains,
    /// The middle levels' gains of a stiffness transition.
    level_cand: Vec<LevelGains>,
    /// The workspace of [`Controller::stored_energy_at`].
    energy: EnergyScratch,
}

/// M, the tip, M's factor (its check), x̃₂ and M q̇ of a storage-only evaluation.
#[derive(Clone, Debug)]
struct EnergyScratch {
    data: Data,
    factor: nalgebra::DMatrix<f64>,
    x2err: DVector<f64>,
    momentum: DVector<f64>,
}

/// The primary gains in task rows: the translational stiffness, weights, target and damping on
/// the translation rows (in order), the rotational damping's block on the rotation rows.
fn primary_gains<const R: usize>(params: &ControllerParams) -> PrimaryGains<R> {
    let p = &params.primary;
    let mt = p.translations().count();
    let trans: Vec<usize> = (0..p.coordinates.len()).filter(|&i| !p.coordinates[i].is_rotation()).collect();
    let rot: Vec<(usize, usize)> = (0..p.coordinates.len())
        .filter(|&i| p.coordinates[i].is_rotation())
        .map(|i| (i, p.coordinates[i].index() - 3))
        .collect();
    let k1c = p.stiffness.constant.diagonal(mt).expect("validated");
    let k1w = p.stiffness.weights.clone().unwrap_or_else(|| vec![1.0; mt]);
    let dt = p.damping.to_matrix(mt).expect("validated");
    let mut g = PrimaryGains {
        x1d: SVector::zeros(),
        k1c: SVector::zeros(),
        k1w: SVector::zeros(),
        d1: SMatrix::zeros(),
    };
    for (k, &row) in trans.iter().enumerate() {
        g.x1d[row] = if p.frame == TaskFrame::World { p.target[k] } else { 0.0 };
        g.k1c[row] = k1c[k];
        g.k1w[row] = k1w[k];
        for (l, &col) in trans.iter().enumerate() {
            g.d1[(row, col)] = dt[(k, l)];
        }
    }
    if let Some(dr) = &p.rotational_damping {
        let d = dr.to_matrix(3).expect("validated");
        for &(row, a) in &rot {
            for &(col, b) in &rot {
                g.d1[(row, col)] = d[(a, b)];
            }
        }
    }
    g
}

/// The rotational spring's gains, for a task with rotations.
fn rotational_gains(params: &ControllerParams) -> Option<RotationalGains> {
    let s = params
        .primary
        .rotational_stiffness
        .as_ref()
        .filter(|_| params.primary.has_rotation())?;
    let k = s.constant.to_matrix(3).expect("validated");
    let w = s.weights.clone().unwrap_or_else(|| vec![1.0; 3]);
    Some(RotationalGains {
        k_c: Matrix3::from_fn(|i, j| k[(i, j)]),
        k_w: Matrix3::from_diagonal(&nalgebra::Vector3::new(w[0], w[1], w[2])),
    })
}

/// Configuration `k` of the load-time checks: `q0` for k = 0, else one spread over the joint
/// ranges (±3 rad for a joint without limits) by a fixed low-discrepancy pattern.
fn spread_configuration(model: &RobotModel, q0: &[f64], k: usize) -> Vec<f64> {
    (0..model.nq())
        .map(|i| {
            let l = &model.joints()[i].limits;
            let (lo, hi) = if l.lower.is_finite() { (l.lower, l.upper) } else { (-3.0, 3.0) };
            if k == 0 {
                q0[i]
            } else {
                lo + (hi - lo) * ((0.37 * (k * (i + 1)) as f64 + 0.11).fract())
            }
        })
        .collect()
}

/// Refuses task coordinates along which the tip cannot move at all (the planar arm's Z, RX, RY)
/// and, for rotations, a strict subset of RX, RY, RZ unless the arm cannot rotate about the
/// others: the rotational spring is a potential only when every rotation it resists is a task
/// row (checked on configurations spread over the joint ranges).
fn check_reachable_coordinates(model: &RobotModel, params: &ControllerParams, q0: &[f64]) -> Result<(), FieldError> {
    let p = &params.primary;
    let mut data = Data::new(model);
    let mut moves = [false; 6];
    for k in 0..8 {
        let q = spread_configuration(model, q0, k);
        let j = crate::model::dynamics::jacobian(model, &mut data, &q);
        for (row, m) in moves.iter_mut().enumerate() {
            *m |= j.row(row).iter().any(|x| x.abs() > 1e-9);
        }
    }
    let field = "primary.coordinates";
    if p.frame == TaskFrame::World
        && let Some(c) = p.coordinates.iter().find(|c| !moves[c.index()])
    {
        return Err(FieldError::new(
            field,
            format!("the tip cannot move along {c:?} (that row of its Jacobian is zero)"),
        ));
    }
    let rotations: Vec<usize> = p.coordinates.iter().filter(|c| c.is_rotation()).map(|c| c.index()).collect();
    if !rotations.is_empty() && rotations.len() < 3 {
        let free = (3..6).filter(|r| !rotations.contains(r)).any(|r| moves[r]);
        if p.frame == TaskFrame::Target || free {
            return Err(FieldError::new(
                field,
                "a subset of RX, RY, RZ is a potential only for an arm that cannot rotate about the others (a planar arm, in the world frame); choose all three",
            ));
        }
    }
    Ok(())
}

/// The null-space target and its trajectory's waypoints within the joints' limits ± the margin
/// of a measurement (else the internal target would leave the states the controller accepts).
fn check_joint_targets(model: &RobotModel, params: &ControllerParams) -> Result<(), FieldError> {
    let zeros = vec![0.0; model.nq()];
    let within = |field: &str, q: &[f64]| check_state(model, q, &zeros).map_err(|e| FieldError::new(field, e.to_string()));
    within("null_space.target", &params.null_space.target)?;
    if let Some(super::JointTrajectory::Waypoints { points, .. }) = &params.null_space.trajectory {
        for (i, w) in points.iter().enumerate() {
            within(&format!("null_space.trajectory.points[{i}].q"), &w.q)?;
        }
    }
    Ok(())
}

/// Why a robot is refused that the controller cannot evaluate where it starts (the field `robot`
/// of [`Controller::new`], and of a scene at load).
pub(crate) const CANNOT_RUN: &str = "the controller cannot run at the state it starts from";

impl Controller {
    /// Builds the controller for `model`, with x̂₂ = `q0`, the tank at its initial energy and
    /// the internal targets at the commanded ones. Refused for parameters that do not fit the
    /// model, a `q0` a step would refuse, and a robot the controller cannot run at `q0` (the
    /// field `robot`: a robot without masses, whose mass matrix is singular).
    pub fn new(model: Arc<RobotModel>, params: ControllerParams, q0: &[f64]) -> Result<Self, FieldError> {
        let n = model.nq();
        params.validate(n)?;
        check_state(&model, q0, &vec![0.0; n]).map_err(|e| FieldError::new("initial.q", e.to_string()))?;
        check_reachable_coordinates(&model, &params, q0)?;
        check_joint_targets(&model, &params)?;
        let p = &params.primary;
        let m = p.coordinates.len();
        let sel: Vec<usize> = p.coordinates.iter().map(|c| c.index()).collect();
        let primary = if m <= 3 {
            Primary::Three(Box::new((TaskRows::new(&sel, n), primary_gains(&params))))
        } else {
            Primary::Six(Box::new((TaskRows::new(&sel, n), primary_gains(&params))))
        };
        let (level_specs, level_gains) = levels_of(&model, &params)?;
        let ma = m + level_specs.iter().map(|l| l.m()).sum::<usize>();
        let levels = (!level_specs.is_empty()).then(|| Box::new(Hierarchy::new(level_specs, m, n)));
        let state_len = levels.as_ref().map_or(0, |h| h.state_len());
        let r = 2 + params.levels.len();
        let ns = &params.null_space;
        let null = NullGains {
            x2d: DVector::from_column_slice(&ns.target),
            k2c: DVector::from_vec(ns.stiffness.constant.diagonal(n).expect("validated")),
            k2w: DVector::from_vec(ns.stiffness.weights.clone().unwrap_or_else(|| vec![1.0; n])),
            d2: ns.damping.to_matrix(n).expect("validated"),
        };
        let targets = Targets::new(&params);
        let start = targets.primary_command(0.0);
        let mut state = ControllerState {
            null_state: DVector::from_column_slice(q0),
            tank: EnergyTank::new(&params.tank),
            unpaid_energy: 0.0,
            primary_target: start.position,
            primary_orientation: *start.orientation.quaternion(),
            null_target: DVector::from_column_slice(&ns.target),
            applied_torque: DVector::from_column_slice(
                crate::model::dynamics::gravity_torque(&model, &mut Data::new(&model), q0).as_slice(),
            ),
            saturation_energy: 0.0,
            level_state: DVector::zeros(state_len),
        };
        if let Some(h) = &levels {
            h.initial_state(&model, q0, &mut state.level_state);
        }
        let mut motion = TargetMotion::new(n);
        targets.motion(0.0, &state, &mut motion);
        state.null_target.copy_from(&motion.q_d);
        let scratch = Scratch {
            shared: Shared::new(&model, ma),
            law: LawScratch::new(n, n - ma),
            state: state.clone(),
            memory: Box::new(SampleMemory::new(n, n - ma).with_levels(ma - m, state_len, r - 2)),
            diag: Box::new(Diagnostics::with_levels(n, r, state_len)),
            dq: DVector::zeros(n),
            pt: nalgebra::DMatrix::zeros(n, n),
            motion,
            observer: params.observer_gain.map(|k| Box::new(MomentumObserver::new(n, k))),
            null_cand: null.clone(),
            level_cand: level_gains.clone(),
            energy: EnergyScratch {
                data: Data::new(&model),
                factor: nalgebra::DMatrix::zeros(n, n),
                x2err: DVector::zeros(n),
                momentum: DVector::zeros(n),
            },
        };
        let general = p.has_rotation() || p.frame == TaskFrame::Target || params.has_moving_targets();
        let mut controller = Self {
            null,
            primary,
            rotation: rotational_gains(&params),
            targets,
            general,
            levels,
            level_gains,
            actuation: Actuation::new(&params.limits, &model),
            window_dt: MAX_CONTROL_DT,
            checked_dt: f64::NAN,
            observer: params.observer_gain.map(|k| Box::new(MomentumObserver::new(n, k))),
            goal: Box::new(StiffnessGoal::of(&params, n, &scratch.level_cand)),
            evaluated: false,
            memory: Box::new(SampleMemory::new(n, n - ma).with_levels(ma - m, state_len, r - 2)),
            diag: Box::new(Diagnostics::with_levels(n, r, state_len)),
            state,
            scratch,
            safety: None,
            params,
            model,
        };
        controller.check_level_rank(q0)?;
        controller.check_runs_at(q0)?;
        Ok(controller)
    }

    /// Refuses a robot the controller cannot run at q0 (one without masses, whose M is not
    /// positive definite there; masses so small that the torque overflows): an evaluation at
    /// (q0, 0) of a copy, so nothing of this controller changes. The scene files' rule at load
    /// (the field `robot`), for code.
    fn check_runs_at(&self, q0: &[f64]) -> Result<(), FieldError> {
        let mut probe = self.clone();
        let state = probe.state.clone();
        let zeros = vec![0.0; self.model.nq()];
        match probe.evaluate(0.0, q0, &zeros, &state, FlowScales::ONE) {
            Ok(_) => Ok(()),
            Err(e) => Err(FieldError::new("robot", format!("{CANNOT_RUN}: {e}"))),
        }
    }

    /// Refuses a middle level that loses rank against the levels above it wherever the arm is
    /// (`hierarchy.md`: a frame's X, Y, Z can have rank 2 everywhere): J^A_k M⁻¹J^A_kᵀ checked
    /// at q0 and on configurations spread over the joint ranges.
    fn check_level_rank(&mut self, q0: &[f64]) -> Result<(), FieldError> {
        let Some(h) = self.levels.as_deref_mut() else { return Ok(()) };
        let n = self.model.nq();
        let (model, params, s) = (&self.model, &self.params, &mut self.scratch);
        let zeros = vec![0.0; n];
        let mut full_rank = vec![false; h.levels.len() + 1];
        for k in 0..8 {
            let q = spread_configuration(model, q0, k);
            let ok = with_primary!(&mut self.primary, |rows, _gains| rows
                .evaluate(&mut s.shared, model, &params.singularity, &q, &zeros, None, Some(&mut *h))
                .is_ok());
            if ok {
                for (k, f) in full_rank.iter_mut().enumerate() {
                    *f |= h.rank_ratio(k) > 1e-10;
                }
            }
        }
        match full_rank.iter().skip(1).position(|f| !f) {
            None => Ok(()),
            Some(i) => Err(FieldError::new(
                format!("levels[{i}].coordinates"),
                "these coordinates are not independent of each other and of the levels above wherever the arm is (the stacked Jacobian loses rank): choose coordinates the frame can move along independently",
            )),
        }
    }

    /// Streams the primary task's commanded target (world frame; for a task in the world frame
    /// only the task's translational axes of the position count). It holds until the next
    /// command and replaces the task's trajectory; the internal target follows it at the
    /// task's `target_gain` as the tank allows (refused for a gain of 0, which would never
    /// move it).
    pub fn set_primary_target(&mut self, command: PoseCommand) -> Result<(), ControlError> {
        command.validate().map_err(|e| e.within("primary_target"))?;
        streamed_target_moves("primary", self.params.primary.target_gain)?;
        self.targets.streamed = Some(command);
        self.general = true;
        Ok(())
    }

    /// Streams the null-space task's commanded joint target and its velocity (held until the
    /// next command; it replaces the task's trajectory; refused for a `target_gain` of 0, as
    /// [`Controller::set_primary_target`]).
    pub fn set_null_target(&mut self, q: &[f64], qd: &[f64]) -> Result<(), ControlError> {
        self.check_null_target(q, qd)?;
        match &mut self.targets.null_streamed {
            Some((a, b)) => {
                a.copy_from_slice(q);
                b.copy_from_slice(qd);
            }
            None => self.targets.null_streamed = Some((DVector::from_column_slice(q), DVector::from_column_slice(qd))),
        }
        self.general = true;
        Ok(())
    }

    /// Streams both levels' targets at once: either command may be absent; if either is refused
    /// neither is applied.
    pub fn set_targets(&mut self, primary: Option<PoseCommand>, null: Option<(&[f64], &[f64])>) -> Result<(), ControlError> {
        if let Some(p) = &primary {
            p.validate().map_err(|e| e.within("primary_target"))?;
            streamed_target_moves("primary", self.params.primary.target_gain)?;
        }
        if let Some((q, qd)) = null {
            self.check_null_target(q, qd)?;
        }
        if let Some(p) = primary {
            self.set_primary_target(p)?;
        }
        if let Some((q, qd)) = null {
            self.set_null_target(q, qd)?;
        }
        Ok(())
    }

    /// A streamed joint target: the model's length, finite, within the joints' limits ± the
    /// margin of a measurement; its velocity finite and bounded.
    fn check_null_target(&self, q: &[f64], qd: &[f64]) -> Result<(), ControlError> {
        let n = self.model.nq();
        for (what, v) in [("null target q", q), ("null target qd", qd)] {
            if v.len() != n || !v.iter().all(|x| x.is_finite() && x.abs() <= crate::limits::MAX_POSITION) {
                return Err(ControlError::State {
                    reason: format!("{what} must have {n} finite entries within ±{}", crate::limits::MAX_POSITION),
                });
            }
        }
        // The joint target within the joints' limits ± the margin a measurement may have (its
        // velocity is within MAX_JOINT_SPEED = MAX_POSITION already).
        check_state(&self.model, q, qd).map_err(|e| ControlError::State {
            reason: format!("null target: {e}"),
        })?;
        streamed_target_moves("null_space", self.params.null_space.target_gain)
    }

    /// Commands a level's constant stiffness while the controller runs (online impedance). The
    /// command is checked like the parameters (the same checks as a scene's `stiffness`), and
    /// the parameters' constant stiffness becomes the commanded one. From the next
    /// [`Controller::step`] the applied stiffness moves towards it as far as the tank can pay
    /// the spring energy a raise adds (`½x̃ᵀΔK x̃`, debited from the tank); a lowered stiffness
    /// is applied at once. [`Diagnostics`] reports the applied stiffness against the desired.
    /// A refused command changes nothing.
    ///
    /// `level` counts from 1 (the primary task) to [`Controller::level_count`] (the joint
    /// posture, the only level a `Joint` command fits); the middle levels are 2 … r − 1.
    pub fn set_stiffness(&mut self, level: usize, command: StiffnessCommand) -> Result<(), ControlError> {
        let mut p = self.params.clone();
        let r = self.level_count();
        let matrix = |k: &Matrix3<f64>| super::Gain::Matrix((0..3).map(|i| (0..3).map(|j| k[(i, j)]).collect()).collect());
        let no_rotation = |field: String| Err(FieldError::new(field, "the level has no rotational coordinate (RX, RY, RZ)").into());
        let no_translation = |field: String| Err(FieldError::new(field, "the level has no translational coordinate").into());
        match (level, command) {
            (0, _) => return Err(FieldError::new("level", format!("0: levels count from 1 (the primary task) to {r}")).into()),
            (l, _) if l > r => return Err(FieldError::new("level", format!("{l}: the controller has {r} levels")).into()),
            (l, StiffnessCommand::Joint(k)) if l == r => p.null_space.stiffness.constant = super::Gain::Diagonal(k),
            (l, _) if l == r => {
                return Err(FieldError::new(
                    "level",
                    format!("{l} is the joint posture: command it with StiffnessCommand::Joint"),
                )
                .into());
            }
            (_, StiffnessCommand::Joint(_)) => {
                return Err(FieldError::new(
                    "level",
                    format!("{level} is a Cartesian level: Joint commands the joint posture, level {r}"),
                )
                .into());
            }
            (1, StiffnessCommand::Translational(k)) => p.primary.stiffness.constant = super::Gain::Diagonal(k),
            (1, StiffnessCommand::Rotational(k)) => match p.primary.rotational_stiffness.as_mut() {
                Some(s) if p.primary.coordinates.iter().any(|c| c.is_rotation()) => s.constant = matrix(&k),
                _ => return no_rotation("primary.rotational_stiffness".into()),
            },
            (l, StiffnessCommand::Translational(k)) => match p.levels[l - 2].stiffness.as_mut() {
                Some(s) => s.constant = super::Gain::Diagonal(k),
                None => return no_translation(format!("levels[{}].stiffness", l - 2)),
            },
            (l, StiffnessCommand::Rotational(k)) => match p.levels[l - 2].rotational_stiffness.as_mut() {
                Some(s) => s.constant = matrix(&k),
                None => return no_rotation(format!("levels[{}].rotational_stiffness", l - 2)),
            },
        }
        p.validate(self.model.nq())?;
        self.params = p;
        self.load_goal();
        Ok(())
    }

    /// Replaces the parameters while the controller runs, keeping its state (x̂₂, the tank, the
    /// internal targets, the memory of the last sample). Checked like [`Controller::new`]; the
    /// task's coordinates, frame and tank layout cannot change (respawn for that), and the
    /// tank must hold an energy the new bounds accept; nor can the middle levels' frames,
    /// coordinates and targets. A new primary or null-space target is reached through the tank:
    /// the general law's internal target moves there at the level's `target_gain` (which must
    /// then be > 0), so the spring's energy never jumps unpaid. While a streamed target is held
    /// ([`Controller::set_primary_target`], [`Controller::set_null_target`]) it replaces the
    /// parameters' one: a new target there is refused, and the gain must stay > 0. A changed
    /// constant stiffness is a commanded one ([`Controller::set_stiffness`]): a raise is applied
    /// as far as the tank pays the spring energy it adds. A refused edit changes nothing.
    pub fn set_params(&mut self, params: ControllerParams) -> Result<(), ControlError> {
        let old = &self.params;
        // The paper's law uses a fixed target as it is: a new one would change the spring's
        // energy unpaid. The general law takes it instead: its internal target moves there at
        // the target gain, paid by the tank (so the gain must move it).
        let moved = [
            (
                "primary",
                old.primary.target != params.primary.target,
                self.targets.streamed.is_some(),
                params.primary.target_gain,
            ),
            (
                "null_space",
                old.null_space.target != params.null_space.target,
                self.targets.null_streamed.is_some(),
                params.null_space.target_gain,
            ),
        ];
        let switch = !self.general && moved.iter().any(|m| m.1);
        for (level, changed, streamed, gain) in moved {
            // A held stream replaces the parameters' target: a new one would be ignored.
            if changed && streamed {
                let why = "a streamed target is held, which replaces this one: stream the new target instead";
                return Err(FieldError::new(format!("{level}.target"), why).into());
            }
            if (changed || streamed) && gain <= 0.0 {
                let what = if streamed { "a streamed" } else { "a new" };
                let why = format!(
                    "is {gain}: {what} target is reached by moving the internal target at this gain (through the tank), so it must be > 0"
                );
                return Err(FieldError::new(format!("{level}.target_gain"), why).into());
            }
        }
        for (field, same) in [
            ("primary.coordinates", old.primary.coordinates == params.primary.coordinates),
            ("primary.frame", old.primary.frame == params.primary.frame),
            ("tank.layout", old.tank.layout == params.tank.layout),
            (
                "levels",
                old.levels.len() == params.levels.len()
                    && old
                        .levels
                        .iter()
                        .zip(&params.levels)
                        // A middle level's target has no internal state the tank could move: a
                        // new one would change the spring's energy unpaid.
                        .all(|(a, b)| {
                            a.frame == b.frame && a.coordinates == b.coordinates && a.target == b.target && a.orientation == b.orientation
                        }),
            ),
        ] {
            if !same {
                return Err(FieldError::new(field, "cannot change while the controller runs (build a new controller)").into());
            }
        }
        let q = if self.memory.valid {
            self.memory.q.clone()
        } else {
            self.state.null_state.clone()
        };
        let mut fresh = Controller::new(self.model.clone(), params, q.as_slice())?;
        if fresh.params.tank.enabled {
            check_controller_state(&self.model, &fresh.params.tank, &self.state, true, fresh.levels.as_deref())?;
        }
        fresh.state.clone_from(&self.state);
        if switch {
            // The general law's internal targets start at the fixed ones the paper's law used (a
            // state set since may hold others, which that law ignored).
            fresh.state.primary_target = self.targets.fixed.position;
            fresh.state.primary_orientation = *self.targets.fixed.orientation.quaternion();
            fresh.state.null_target.copy_from(&self.targets.null_fixed);
        }
        fresh.memory.clone_from(&self.memory);
        fresh.diag.clone_from(&self.diag);
        fresh.targets.streamed = self.targets.streamed;
        fresh.targets.null_streamed.clone_from(&self.targets.null_streamed);
        fresh.general |= self.general || switch;
        fresh.window_dt = self.window_dt;
        if let (Some(new), Some(old)) = (fresh.observer.as_mut(), self.observer.as_ref()) {
            let gain = new.gain;
            new.copy_from(old);
            new.gain = gain;
        }
        fresh.evaluated = self.evaluated;
        fresh.scratch.shared.clone_from(&self.scratch.shared);
        // The applied constant stiffness stays; the new one is the goal.
        fresh.null.k2c.copy_from(&self.null.k2c);
        if fresh.level_gains.len() == self.level_gains.len() {
            fresh.level_gains.clone_from(&self.level_gains);
        }
        if let (Some(new), Some(old)) = (fresh.rotation.as_mut(), self.rotation.as_ref()) {
            new.k_c = old.k_c;
        }
        match (&mut fresh.primary, &self.primary) {
            (Primary::Three(a), Primary::Three(b)) => a.1.k1c = b.1.k1c,
            (Primary::Six(a), Primary::Six(b)) => a.1.k1c = b.1.k1c,
            _ => {}
        }
        fresh.load_goal();
        // The people watched stay watched (the engine's, not the parameters').
        fresh.safety = self.safety.take();
        *self = fresh;
        Ok(())
    }

    /// Takes the goal from the parameters' constant stiffnesses; a transition starts if they
    /// differ from the applied ones.
    fn load_goal(&mut self) {
        let targets = match &self.levels {
            Some(_) => levels_of(&self.model, &self.params).map(|(_, g)| g).unwrap_or_default(),
            None => Vec::new(),
        };
        let goal = StiffnessGoal::of(&self.params, self.model.nq(), &targets);
        *self.goal = goal;
        let differs = with_primary!(&mut self.primary, |_rows, gains| self.goal.differs(
            gains,
            self.rotation.as_ref(),
            &self.null,
            &self.level_gains
        ));
        self.goal.pending = differs;
        self.scratch.null_cand.clone_from(&self.null);
        self.scratch.level_cand.clone_from(&self.level_gains);
    }

    /// Commits the gains a transition step applied.
    fn commit_stiffness(&mut self, k1c: [f64; 6], rotation: Option<RotationalGains>) {
        self.rotation = rotation;
        self.null.k2c.copy_from(&self.scratch.null_cand.k2c);
        for (a, c) in self.level_gains.iter_mut().zip(&self.scratch.level_cand) {
            a.k_c.copy_from(&c.k_c);
            a.k_oc = c.k_oc;
        }
        let differs = match &mut self.primary {
            Primary::Three(b) => {
                b.1.k1c.copy_from_slice(&k1c[..3]);
                self.goal.differs(&b.1, self.rotation.as_ref(), &self.null, &self.level_gains)
            }
            Primary::Six(b) => {
                b.1.k1c.copy_from_slice(&k1c);
                self.goal.differs(&b.1, self.rotation.as_ref(), &self.null, &self.level_gains)
            }
        };
        self.goal.pending = differs;
    }

    /// The commanded primary target at time `t` (stream, trajectory or fixed).
    pub fn primary_command(&self, t: f64) -> PoseCommand {
        self.targets.primary_command(t)
    }

    /// The rows of the extended Jacobian J_e that belong to `level` (1 … r) at the last
    /// evaluation (`hierarchy.md`): J̄_k = J_k P_kᵀ for k < r (J̄₁ = J₁), and N_r for the joint
    /// posture. `None` before an evaluation or for a level the controller does not have. (A
    /// diagnostic: it allocates the returned matrix.)
    pub fn level_jacobian(&self, level: usize) -> Option<nalgebra::DMatrix<f64>> {
        let r = self.level_count();
        if !self.evaluated || level == 0 || level > r {
            return None;
        }
        if level == r {
            return Some(self.scratch.shared.nmat.clone());
        }
        if let Some(h) = &self.levels {
            return Some(h.projected_jacobian(level - 1).clone());
        }
        let m = self.params.primary.coordinates.len();
        let n = self.model.nq();
        Some(match &self.primary {
            Primary::Three(b) => nalgebra::DMatrix::from_fn(m, n, |i, j| b.0.j1[(i, j)]),
            Primary::Six(b) => nalgebra::DMatrix::from_fn(m, n, |i, j| b.0.j1[(i, j)]),
        })
    }

    /// The number r of priority levels: the primary task, the middle levels, the joint posture.
    pub fn level_count(&self) -> usize {
        2 + self.params.levels.len()
    }

    /// The robot model the controller was made for.
    pub fn model(&self) -> &Arc<RobotModel> {
        &self.model
    }
    /// The controller's parameters (as given to [`Controller::new`] or the last
    /// [`Controller::set_params`]).
    pub fn params(&self) -> &ControllerParams {
        &self.params
    }
    /// The energy tank's parameters (the `tank` of [`Controller::params`]).
    pub fn tank_params(&self) -> &TankParams {
        &self.params.tank
    }
    /// x̂₂, the tank energies and the unpaid energy.
    pub fn state(&self) -> &ControllerState {
        &self.state
    }
    /// Replaces the controller state (for example to restore a saved one). Refused unless x̂₂
    /// has the model's length and finite entries, and every tank is in `[S_min, S_max]`.
    pub fn set_state(&mut self, state: &ControllerState) -> Result<(), ControlError> {
        check_controller_state(&self.model, &self.params.tank, state, true, self.levels.as_deref())?;
        self.state.copy_from(state);
        Ok(())
    }
    /// Takes the arm over again at (q, q̇) after the plant ran without this controller (under a
    /// fault reaction, or paused), before the next [`Controller::step`]. The springs do not
    /// snap back: a spring stretched by the motion since would release energy that nothing paid
    /// for. Instead the arm is held where it is, and the targets are reached through the tank:
    ///
    /// - the internal targets (the general law's, `controller.md`, "Moving targets") start at
    ///   the tip pose at q and at x̂₂ = q, and move to the commanded ones at the levels'
    ///   `target_gain` as the tank pays (with a gain of 0 the arm holds the pose it resumed at);
    /// - the period since the last step is closed as one in which the controller held no
    ///   torque: a rise of the controller storage over it (the middle levels' springs, which
    ///   have no internal target) is debited from the tank;
    /// - the momentum observer restarts at the arm's momentum (r = 0), so the momentum the
    ///   reaction changed is not read as a collision;
    /// - `held` is the torque the motors hold now (the reaction's), from which the torque-rate
    ///   limit ramps.
    ///
    /// Refused, with nothing changed, for a state a step would refuse or unless `held` has one
    /// finite entry per joint within ±[`crate::limits::MAX_GAIN`] N m (the bound of a state that
    /// [`Controller::set_state`] restores).
    pub fn resume(&mut self, q: &[f64], qd: &[f64], held: &[f64]) -> Result<(), ControlError> {
        check_state(&self.model, q, qd)?;
        check_held_torque(q.len(), held)?;
        let data = &mut self.scratch.energy.data;
        crate::model::dynamics::forward_kinematics(&self.model, data, q, None);
        self.state.primary_target = data.tip_placement.translation.vector;
        self.state.primary_orientation = *data.tip_placement.rotation.quaternion();
        let m = &mut self.memory;
        if m.valid {
            // The next step re-bases x̂₂ = x̂₂⁻ + ((1 − α)Pᵀ + αI)Δq + αhρ(q⁻ − x̂₂⁻): with
            // x̂₂⁻ = q⁻ and α = 1 that is q⁻ + (q − q⁻), the internal null-space target's bits.
            m.null_state.copy_from(&m.q);
            m.alpha = 1.0;
            m.tau_c.fill(0.0);
            m.tau_sat.fill(0.0);
            m.levels.hold();
            for i in 0..q.len() {
                self.state.null_target[i] = m.q[i] + (q[i] - m.q[i]);
            }
        } else {
            // No books to close: the middle levels start at their frames, as at construction.
            if let Some(h) = self.levels.as_deref() {
                h.initial_state(&self.model, q, &mut self.state.level_state);
            }
            self.state.null_target.copy_from_slice(q);
        }
        self.state.null_state.copy_from_slice(q);
        if let Some(o) = self.observer.as_mut() {
            o.restart();
        }
        self.state.applied_torque.copy_from_slice(held);
        self.general = true;
        Ok(())
    }

    /// The period of the rate limits' window for [`Controller::evaluate`] (the reference
    /// engine's step; [`Controller::step`] uses its own `dt`).
    pub(crate) fn set_window_dt(&mut self, dt: f64) {
        self.window_dt = dt;
    }

    /// True if torque limits are set and settled through the tank.
    pub(crate) fn settles_saturation(&self) -> bool {
        self.actuation.as_ref().is_some_and(|a| a.settle) && self.params.tank.enabled
    }

    /// The reference engine's observer update: `data` holds M, C, g at (q, `qd`), `held` the
    /// torque applied over the last step `h` (the next evaluations record the estimate).
    pub(crate) fn observe_external_torque(&mut self, data: &Data, qd: &[f64], held: &DVector<f64>, h: f64) {
        if let Some(obs) = self.observer.as_mut() {
            obs.update(data, qd, held, h);
        }
    }

    /// True if the parameters make the controller passive by design: the tank is on, the
    /// stiffness variations go through it, and torque limits (if any) are settled.
    pub(crate) fn passive_by_design(&self) -> bool {
        let tank = &self.params.tank;
        tank.enabled && tank.route_stiffness && self.actuation.as_ref().is_none_or(|a| a.settle)
    }

    /// Normalises the middle levels' internal orientations after an integration step.
    pub(crate) fn normalise_level_orientations(&mut self) {
        if let Some(h) = &self.levels {
            super::hierarchy::normalise_orientations(&h.levels, &mut self.state);
        }
    }

    /// Watches `people` (a body region and a shape each) with the arm's link capsules of
    /// `link_radius` (the engine's, [`crate::ArmParams::link_radius`]): from the next step on,
    /// each one's distance, effective mass and predicted contact energy are recorded
    /// ([`Controller::people`]) and, with [`ControllerParams::safety`], kept within its budget.
    /// Each person acts on nothing (and is logged at 10 km) until its first
    /// [`Controller::set_person_motion`]. Replaces the people watched before; a refused list
    /// changes nothing; [`Controller::set_params`] keeps them. Only [`Controller::step`] watches
    /// them, not [`Controller::evaluate`].
    pub fn watch_people(
        &mut self,
        link_radius: f64,
        people: &[(super::BodyRegion, crate::model::ObstacleShape)],
    ) -> Result<(), FieldError> {
        let layer = super::safety::SafetyLayer::new(&self.model, link_radius, people)?;
        self.safety = (!people.is_empty()).then(|| Box::new(layer));
        Ok(())
    }

    /// Sets where person `i` (of [`Controller::watch_people`]) is at the next step: its pose
    /// and velocity in the arm's base frame. A refused motion changes nothing.
    pub fn set_person_motion(
        &mut self,
        i: usize,
        pose: &nalgebra::Isometry3<f64>,
        velocity: &nalgebra::Vector3<f64>,
    ) -> Result<(), FieldError> {
        match self.safety.as_deref_mut() {
            Some(layer) => layer.set_motion(i, pose, velocity),
            None => Err(FieldError::new("person", format!("{i}: the controller watches no people"))),
        }
    }

    /// The last step's record of every watched person (empty without people).
    pub fn people(&self) -> &[super::PersonRecord] {
        self.safety.as_deref().map_or(&[], |l| l.records())
    }

    /// The state, for the reference engine, which integrates it with the plant.
    pub(crate) fn state_mut(&mut self) -> &mut ControllerState {
        &mut self.state
    }
    /// The record of the last successful evaluation.
    pub fn diagnostics(&self) -> &Diagnostics {
        &self.diag
    }
    /// The torque of the last successful evaluation.
    pub fn torque(&self) -> &DVector<f64> {
        &self.diag.torque
    }
    /// The dynamics workspace of the last evaluation (M, C, g, J at the evaluated state; valid
    /// after a successful one).
    pub fn dynamics(&self) -> &Data {
        &self.scratch.shared.data
    }

    /// One control step of a sampled controller: closes the books of the last period on the
    /// measured displacement, evaluates the law at (t, q, q̇), scales the tank flows so that the
    /// tank stays in `[S_min, S_max]` over the step (refills credited first, then the draining
    /// flows scaled down together), and advances x̂₂ and the tank by `dt` (the torque is held
    /// over the step). Allocates nothing; on `Err` nothing changes.
    pub fn step(&mut self, t: f64, q: &[f64], qd: &[f64], dt: f64) -> Result<&Diagnostics, ControlError> {
        if !(dt.is_finite() && dt > 0.0 && dt <= MAX_CONTROL_DT) {
            return Err(ControlError::TimeStep { dt });
        }
        if dt.to_bits() != self.checked_dt.to_bits() {
            self.params.validate_against_dt(dt)?;
            self.checked_dt = dt;
        }
        check_time(t)?;
        check_state(&self.model, q, qd)?;
        // From here the dynamics workspace is overwritten: valid again only if the step succeeds.
        self.evaluated = false;
        let s = &mut self.scratch;
        let (model, params, null) = (&self.model, &self.params, &self.null);
        let (state, memory, actuation, goal) = (&self.state, &self.memory, self.actuation.as_ref(), &self.goal);
        let task = TaskRefs {
            rotation: self.rotation.as_ref(),
            targets: &self.targets,
            general: self.general,
        };
        // What a pending stiffness transition reached this step (committed with the step).
        let mut committed = ([0.0; 6], None);
        let (mut levels, level_gains) = (self.levels.as_deref_mut(), &self.level_gains);
        let mut safety = self.safety.as_deref_mut();
        with_primary!(&mut self.primary, |rows, gains| {
            s.state.copy_from(state);
            task.prepare(t, &s.state, &mut s.motion);
            rows.evaluate(
                &mut s.shared,
                model,
                &params.singularity,
                q,
                qd,
                task.frame(params, &s.motion),
                levels.as_deref_mut(),
            )?;
            let levels = levels.as_deref();
            let lv = (levels, level_gains.as_slice());
            let (debit, unpaid, springs) = settle_previous_sample(s, memory, params, actuation, rows, gains, null, &task, t, q, lv);
            s.state.unpaid_energy += unpaid;
            // The step's gains: the applied ones, or those of a pending stiffness transition.
            let cand = goal.pending.then(|| {
                let mut cand = Candidate {
                    primary: gains.clone(),
                    rotation: task.rotation.cloned(),
                };
                let law = task.law(rows, gains, null, &s.shared, params, &s.motion, level_law(lv.0, lv.1, params));
                transition(
                    goal,
                    &law,
                    task.rotation,
                    &mut s.state,
                    params,
                    &mut cand,
                    &mut s.null_cand,
                    &mut s.level_cand,
                );
                cand
            });
            let (gains, null, level_gains, rotation) = match &cand {
                Some(c) => (&c.primary, &s.null_cand, s.level_cand.as_slice(), c.rotation.as_ref()),
                None => (gains, null, level_gains.as_slice(), task.rotation),
            };
            let task = TaskRefs { rotation, ..task };
            let law = task.law(
                rows,
                gains,
                null,
                &s.shared,
                params,
                &s.motion,
                level_law(levels, level_gains, params),
            );
            law_with_step_scales(&law, &mut s.law, &mut s.diag, &s.state, t, q, qd, dt);
            if let Some(layer) = safety.as_mut() {
                layer.evaluate(&s.shared.data, &s.shared.chol_m, qd, dt, params, &mut s.diag.torque);
            }
            apply_limits(actuation, &mut s.diag, &state.applied_torque, dt, qd);
            if let (Some(obs), Some(own)) = (s.observer.as_mut(), self.observer.as_ref()) {
                obs.copy_from(own);
                obs.update(&s.shared.data, qd, &state.applied_torque, memory.dt);
                record_observer(obs, params, &mut s.diag);
            }
            s.diag.sampling_debit = debit;
            s.diag.unpaid_energy = s.state.unpaid_energy;
            s.diag.saturation_energy = s.state.saturation_energy;
            if goal.pending {
                s.diag.primary_stiffness_desired += goal.k1c[0] - gains.k1c[0];
                s.diag.null_stiffness_desired += goal.k2c[0] - null.k2c[0];
                record_commanded_levels(&mut s.diag, goal, level_gains, levels);
            }
            // S_c at this sample: the springs as the settlement found them unless the gains
            // moved since, the tank after its debit.
            let storage = match springs {
                Some(v) if !goal.pending => v + s.state.tank.total(&params.tank),
                _ => controller_storage(&law, null, &s.state, params, t),
            };
            remember_sample(&mut s.memory, &s.shared, &s.diag, storage, &s.state, q, dt);
            if let Some(h) = levels {
                s.memory.levels.remember(h, &s.diag, &s.state);
            }
            advance(&mut s.state, &s.diag, params, dt, task.general, levels);
            s.state.applied_torque.copy_from(&s.diag.torque);
            if let Some(quantity) = s.diag.first_non_finite().or(s.state.first_non_finite()) {
                return Err(ControlError::NonFinite { quantity });
            }
            rows.split = rows.candidate;
            if let Some(c) = cand {
                committed.0[..c.primary.k1c.len()].copy_from_slice(c.primary.k1c.as_slice());
                committed.1 = c.rotation;
            }
        });
        if let Some(h) = self.levels.as_deref_mut() {
            h.commit();
        }
        if let Some(layer) = self.safety.as_deref_mut() {
            layer.commit();
        }
        if self.goal.pending {
            self.commit_stiffness(committed.0, committed.1);
        }
        std::mem::swap(&mut self.state, &mut self.scratch.state);
        std::mem::swap(&mut self.memory, &mut self.scratch.memory);
        std::mem::swap(&mut self.diag, &mut self.scratch.diag);
        std::mem::swap(&mut self.observer, &mut self.scratch.observer);
        self.evaluated = true;
        Ok(&self.diag)
    }

    /// Evaluates the control law at (t, q, q̇) and the given controller state, without changing
    /// the controller's own state: the torque, dx̂₂/dt, dS_t/dt and all diagnostics. This is
    /// the right-hand side that a reference simulator integrates with the plant.
    pub fn evaluate(
        &mut self,
        t: f64,
        q: &[f64],
        qd: &[f64],
        state: &ControllerState,
        scales: FlowScales,
    ) -> Result<&Diagnostics, ControlError> {
        self.evaluate_with(t, q, qd, state, scales, false)
    }

    /// [`Controller::evaluate`] that also commits the null-space split it chose (the reference
    /// engine's stages: the split's hysteresis follows the integrated trajectory).
    pub(crate) fn evaluate_stage(
        &mut self,
        t: f64,
        q: &[f64],
        qd: &[f64],
        state: &ControllerState,
        scales: FlowScales,
    ) -> Result<&Diagnostics, ControlError> {
        self.evaluate_with(t, q, qd, state, scales, true)
    }

    fn evaluate_with(
        &mut self,
        t: f64,
        q: &[f64],
        qd: &[f64],
        state: &ControllerState,
        scales: FlowScales,
        commit_split: bool,
    ) -> Result<&Diagnostics, ControlError> {
        check_time(t)?;
        check_state(&self.model, q, qd)?;
        check_controller_state(&self.model, &self.params.tank, state, false, self.levels.as_deref())?;
        check_scales(&scales)?;
        self.evaluated = false;
        let s = &mut self.scratch;
        let (model, params, null) = (&self.model, &self.params, &self.null);
        let task = TaskRefs {
            rotation: self.rotation.as_ref(),
            targets: &self.targets,
            general: self.general,
        };
        let (actuation, window_dt) = (self.actuation.as_ref(), self.window_dt);
        let (mut levels, level_gains) = (self.levels.as_deref_mut(), &self.level_gains);
        with_primary!(&mut self.primary, |rows, gains| {
            task.prepare(t, state, &mut s.motion);
            rows.evaluate(
                &mut s.shared,
                model,
                &params.singularity,
                q,
                qd,
                task.frame(params, &s.motion),
                levels.as_deref_mut(),
            )?;
            let law = task.law(
                rows,
                gains,
                null,
                &s.shared,
                params,
                &s.motion,
                level_law(levels.as_deref(), level_gains, params),
            );
            law.evaluate(&mut s.law, t, q, qd, state, scales, &mut s.diag);
            apply_limits(actuation, &mut s.diag, &state.applied_torque, window_dt, qd);
            settle_saturation_flow(actuation, params, scales, &mut s.diag);
            s.diag.sampling_debit = 0.0;
            s.diag.unpaid_energy = state.unpaid_energy;
            s.diag.saturation_energy = state.saturation_energy;
            if let Some(obs) = self.observer.as_ref() {
                record_observer(obs, params, &mut s.diag);
            }
            if let Some(quantity) = s.diag.first_non_finite() {
                return Err(ControlError::NonFinite { quantity });
            }
            if commit_split {
                rows.split = rows.candidate;
            }
        });
        if let (true, Some(h)) = (commit_split, self.levels.as_deref_mut()) {
            h.commit();
        }
        std::mem::swap(&mut self.diag, &mut self.scratch.diag);
        self.evaluated = true;
        Ok(&self.diag)
    }

    /// S_o = ½q̇ᵀMq̇ + S_c at (q, q̇) and `state`, without the law (the reference engine's
    /// end-of-step energy): M and the tip from the kinematics an evaluation runs, then the
    /// law's own [`StoredEnergy`], so the same bits as [`Controller::evaluate`]'s
    /// `total_energy`. In its own workspace: the last evaluation's record and dynamics stay.
    /// `None` where the storage needs more (moving targets, orientation, more than two levels)
    /// and where an evaluation would refuse the state (its checks, M not positive definite, a
    /// storage that is not finite): evaluate then, which says why. An evaluation can still
    /// refuse what these checks pass (Λ_n not positive definite while M is, a torque that
    /// overflows while the energy is finite); the engine's next stage reports it.
    pub(crate) fn stored_energy_at(&mut self, q: &[f64], qd: &[f64], state: &ControllerState) -> Option<f64> {
        let levels = self.levels.as_deref();
        let refused = check_state(&self.model, q, qd).is_err()
            || check_controller_state(&self.model, &self.params.tank, state, false, levels).is_err();
        if self.general || levels.is_some() || refused {
            return None;
        }
        let Primary::Three(b) = &self.primary else { return None };
        let (rows, gains) = &**b;
        let w = &mut self.scratch.energy;
        crate::model::dynamics::mass_matrix_and_tip(&self.model, &mut w.data, q);
        w.factor.copy_from(&w.data.mass_matrix);
        crate::model::linalg::cholesky_in_place(&mut w.factor, q.len()).ok()?;
        let x1err = fixed_target_error(&rows.coordinates(&w.data), &gains.x1d, rows.m);
        w.x2err.copy_from(&state.null_state);
        w.x2err -= &self.null.x2d;
        let e = StoredEnergy::at(
            &w.data.mass_matrix,
            nalgebra::DVectorView::from_slice(qd, qd.len()),
            &mut w.momentum,
            (&x1err, &gains.k1c, None),
            (&self.null.k2c, &w.x2err),
            state.tank.total(&self.params.tank),
        );
        Some(e.total()).filter(|e| e.is_finite())
    }

    /// Plant acceleration at the last evaluated state under the controller's torque plus
    /// `tau_ext`: `q̈ = M⁻¹ (τ + τ_ext − C q̇ − g)` (reuses the factorised M).
    pub fn plant_acceleration(&mut self, tau_ext: Option<&[f64]>, qdd: &mut DVector<f64>) -> Result<(), ControlError> {
        let n = self.model.nq();
        if qdd.len() != n {
            return Err(ControlError::Length {
                what: "qdd",
                expected: n,
                got: qdd.len(),
            });
        }
        if let Some(t) = tau_ext {
            check_external_torque(n, t)?;
        }
        if !self.evaluated {
            return Err(ControlError::State {
                reason: "no state evaluated yet: call step or evaluate first".into(),
            });
        }
        let sh = &self.scratch.shared;
        for i in 0..qdd.len() {
            qdd[i] = self.diag.torque[i] - sh.data.nonlinear_effects[i] + tau_ext.map_or(0.0, |t| t[i]);
        }
        cholesky_solve_matrix(&sh.chol_m, qdd);
        match qdd.iter().all(|x| x.is_finite()) {
            true => Ok(()),
            false => Err(ControlError::NonFinite {
                quantity: "plant acceleration",
            }),
        }
    }
}

/// A streamed target is reached by moving the internal target at the level's gain: a gain of 0
/// would never move it.
fn streamed_target_moves(level: &str, gain: f64) -> Result<(), ControlError> {
    match gain > 0.0 {
        true => Ok(()),
        false => Err(FieldError::new(
            format!("{level}.target_gain"),
            format!(
                "is {gain}: a streamed target is reached by moving the internal target at this gain (through the tank), so it must be > 0"
            ),
        )
        .into()),
    }
}

/// An external joint torque the plant may take: one entry per joint, each finite and within
/// ±[`crate::limits::MAX_GAIN`] N m.
pub(crate) fn check_external_torque(n: usize, tau_ext: &[f64]) -> Result<(), ControlError> {
    if tau_ext.len() != n {
        return Err(ControlError::Length {
            what: "tau_ext",
            expected: n,
            got: tau_ext.len(),
        });
    }
    match tau_ext.iter().position(|x| !torque_in_range(*x)) {
        Some(index) => Err(ControlError::OutOfRange {
            what: "tau_ext",
            index,
            value: tau_ext[index],
            lower: -crate::limits::MAX_GAIN,
            upper: crate::limits::MAX_GAIN,
        }),
        None => Ok(()),
    }
}

/// The torque the motors hold when the controller takes over ([`Controller::resume`]): one entry
/// per joint, each within the bound of a restored state's applied torque.
fn check_held_torque(n: usize, held: &[f64]) -> Result<(), ControlError> {
    if held.len() != n {
        return Err(ControlError::Length {
            what: "held",
            expected: n,
            got: held.len(),
        });
    }
    match held.iter().position(|x| !torque_in_range(*x)) {
        Some(i) => Err(ControlError::State {
            reason: format!(
                "held[{i}] = {} N m is not a finite number within ±{:e} N m (the bound of an applied torque)",
                crate::text::num(held[i]),
                crate::limits::MAX_GAIN
            ),
        }),
        None => Ok(()),
    }
}

/// A torque entry that is finite and within ±[`crate::limits::MAX_GAIN`] N m.
fn torque_in_range(x: f64) -> bool {
    x.is_finite() && x.abs() <= crate::limits::MAX_GAIN
}

/// Flow scales of an evaluation: each in [0, 1] (a valve can only close a flow).
fn check_scales(scales: &FlowScales) -> Result<(), ControlError> {
    for &x in scales.fill.iter().chain(&scales.drain) {
        if !(0.0..=1.0).contains(&x) {
            return Err(FieldError::new("scales", format!("{} is not a flow scale in [0, 1]", crate::text::num(x))).into());
        }
    }
    Ok(())
}

fn check_time(t: f64) -> Result<(), ControlError> {
    if t.is_finite() && t.abs() <= MAX_CONTROL_TIME {
        Ok(())
    } else {
        Err(ControlError::Time { t })
    }
}

/// A measured state the controller accepts: [`RobotModel::check_state`], the one rule.
pub(crate) fn check_state(model: &RobotModel, q: &[f64], qd: &[f64]) -> Result<(), ControlError> {
    model.check_state(q, qd).map_err(ControlError::from)
}

impl From<crate::model::StateError> for ControlError {
    /// A measured state the model refuses, as the controller reports it.
    fn from(e: crate::model::StateError) -> Self {
        use crate::model::StateError as S;
        match e {
            S::Length { what, expected, got } => ControlError::Length { what, expected, got },
            S::NotFinite { what, index, value } => ControlError::NotFinite { what, index, value },
            S::OutOfRange {
                what,
                index,
                value,
                lower,
                upper,
            } => ControlError::OutOfRange {
                what,
                index,
                value,
                lower,
                upper,
            },
            S::NonFiniteResult { what } => ControlError::NonFinite { quantity: what },
        }
    }
}

/// A controller state given by a caller: x̂₂ of the model's length, everything finite, and with
/// `in_range` every tank in `[S_min, S_max]`.
fn check_controller_state(
    model: &RobotModel,
    tank: &TankParams,
    st: &ControllerState,
    in_range: bool,
    levels: Option<&Hierarchy>,
) -> Result<(), ControlError> {
    check_level_state(levels, st, in_range)?;
    for (what, len) in [
        ("x̂₂", st.null_state.len()),
        ("the internal null-space target", st.null_target.len()),
        ("the applied torque", st.applied_torque.len()),
    ] {
        if len != model.nq() {
            return Err(ControlError::State {
                reason: format!("{what} has {len} entries, the model has {}", model.nq()),
            });
        }
    }
    if let Some(what) = st.first_non_finite() {
        return Err(ControlError::State {
            reason: format!("the {what} is not finite"),
        });
    }
    check_state_bounds(model, st, in_range)?;
    if in_range && tank.enabled {
        for &e in &st.tank.energy[..tank.count()] {
            if !(tank.s_min..=tank.s_max).contains(&e) {
                return Err(ControlError::State {
                    reason: format!("tank energy {e} J is outside [{}, {}] J", tank.s_min, tank.s_max),
                });
            }
        }
    }
    Ok(())
}

/// The middle levels' internal states of a state given by a caller: the layout's length,
/// positions within ±[`crate::limits::MAX_POSITION`] (twice that for a trial state), and
/// orientations unit quaternions (a trial state's only non-zero).
fn check_level_state(levels: Option<&Hierarchy>, st: &ControllerState, strict: bool) -> Result<(), ControlError> {
    let expected = levels.map_or(0, |h| h.state_len());
    let bad = |reason: String| Err(ControlError::State { reason });
    if st.level_state.len() != expected {
        return bad(format!(
            "the middle levels' internal states have {} entries, the controller's levels need {expected}",
            st.level_state.len()
        ));
    }
    let reach = if strict {
        crate::limits::MAX_POSITION
    } else {
        2.0 * crate::limits::MAX_POSITION
    };
    for (i, l) in levels.map_or(&[][..], |h| &h.levels).iter().enumerate() {
        let x = st.level_state.rows(l.offset, l.mt);
        if x.iter().any(|v| v.is_nan() || v.abs() > reach) {
            return bad(format!("the internal state of levels[{i}] is beyond ±{reach} m"));
        }
        if l.rot {
            let c = st.level_state.fixed_rows::<4>(l.offset + l.mt);
            let norm = c.norm();
            if !(norm.is_finite() && if strict { (norm - 1.0).abs() <= 1e-6 } else { norm > 1e-6 }) {
                return bad(format!(
                    "the internal orientation of levels[{i}] is not a unit quaternion (norm {norm:e})"
                ));
            }
        }
    }
    Ok(())
}

/// The bounds of a controller state given by a caller: x̂₂ and the internal joint target within
/// the joints' limits ± [`JOINT_LIMIT_MARGIN`] (as a measured q) when `strict` (a state to
/// restore), else within ±[`MAX_JOINT_POSITION`] (an evaluation's trial state), the internal primary target
/// within ±[`crate::limits::MAX_POSITION`], energies within ±[`crate::limits::MAX_ENERGY`] and
/// the unpaid energy ≥ 0, the held torque within ±[`crate::limits::MAX_GAIN`].
fn check_state_bounds(model: &RobotModel, st: &ControllerState, strict: bool) -> Result<(), ControlError> {
    use crate::limits::{MAX_ENERGY, MAX_GAIN, MAX_POSITION};
    let bad = |reason: String| Err(ControlError::State { reason });
    for (what, v) in [("x̂₂", &st.null_state), ("internal null-space target", &st.null_target)] {
        for (i, (j, &x)) in model.joints().iter().zip(v.iter()).enumerate() {
            let (lower, upper) = if strict {
                (
                    (j.limits.lower - JOINT_LIMIT_MARGIN).max(-MAX_JOINT_POSITION),
                    (j.limits.upper + JOINT_LIMIT_MARGIN).min(MAX_JOINT_POSITION),
                )
            } else {
                (-MAX_JOINT_POSITION, MAX_JOINT_POSITION)
            };
            if !(lower..=upper).contains(&x) {
                return bad(format!("{what}[{i}] = {x:e} is outside [{lower:e}, {upper:e}]"));
            }
        }
    }
    // A trial state of an evaluation may hold a target slightly past the commanded bound
    // (it moves towards the command); a state to restore must be within it.
    let reach = if strict { MAX_POSITION } else { 2.0 * MAX_POSITION };
    if st.primary_target.iter().any(|x| x.abs() > reach) {
        return bad(format!("the internal primary target is beyond ±{reach} m"));
    }
    if strict {
        crate::control::check_unit_quaternion("the internal primary orientation", &st.primary_orientation)?;
    }
    if !st.applied_torque.iter().all(|x| torque_in_range(*x)) {
        return bad(format!("the applied torque is beyond ±{MAX_GAIN:e}"));
    }
    if !(0.0..=MAX_ENERGY).contains(&st.unpaid_energy) {
        return bad(format!(
            "the unpaid energy {:e} J is not in [0, {MAX_ENERGY:e}] J",
            st.unpaid_energy
        ));
    }
    if st.saturation_energy.abs() > MAX_ENERGY || st.tank.energy.iter().any(|e| e.abs() > MAX_ENERGY) {
        return bad(format!("an energy is beyond ±{MAX_ENERGY:e} J"));
    }
    Ok(())
}

/// The law at the current structure, with the tank flows scaled so that the tank stays in
/// `[S_min, S_max]` over the step: evaluated at unit scales, and again with the scales if a
/// bound would be crossed.
#[allow(clippy::too_many_arguments)]
fn law_with_step_scales<const R: usize>(
    law: &LawInput<R>,
    ls: &mut LawScratch,
    d: &mut Diagnostics,
    st: &ControllerState,
    t: f64,
    q: &[f64],
    qd: &[f64],
    dt: f64,
) {
    law.evaluate(ls, t, q, qd, st, FlowScales::ONE, d);
    let tank = &law.params.tank;
    if !tank.enabled {
        return;
    }
    let mut scales = FlowScales::ONE;
    let mut limited = false;
    for i in 0..tank.count() {
        let (f, dr) = tank.step_scales(st.tank.energy[i], d.tank_fill[i], d.tank_drain[i], dt);
        scales.fill[i] = f;
        scales.drain[i] = dr;
        limited |= f < 1.0 || dr < 1.0;
    }
    if limited {
        // Only the valves and forces change with the scales: the structure is reused.
        law.evaluate(ls, t, q, qd, st, scales, d);
    }
}

/// The parts of the task an evaluation reads besides the rows and gains.
struct TaskRefs<'a> {
    rotation: Option<&'a RotationalGains>,
    targets: &'a Targets,
    general: bool,
}

impl<'a> TaskRefs<'a> {
    /// This evaluation's commanded targets and the internal targets' rates.
    fn prepare(&self, t: f64, st: &ControllerState, motion: &mut TargetMotion) {
        if self.general {
            self.targets.motion(t, st, motion);
        }
    }

    /// The task frame for the structure: the internal target's, turning at its rate at unit
    /// valve (J̇₁ only enters the workless τ_d, so the valve's exact value does not matter).
    fn frame<'m>(
        &self,
        params: &ControllerParams,
        motion: &'m TargetMotion,
    ) -> Option<(&'m UnitQuaternion<f64>, &'m nalgebra::Vector3<f64>)> {
        (self.general && params.primary.frame == TaskFrame::Target).then_some((&motion.orientation, &motion.nu_w))
    }

    #[allow(clippy::too_many_arguments)]
    fn law<'l, const R: usize>(
        &self,
        rows: &'l TaskRows<R>,
        primary: &'l PrimaryGains<R>,
        null: &'l NullGains,
        sh: &'l Shared,
        params: &'l ControllerParams,
        motion: &'l TargetMotion,
        levels: Option<LevelLaw<'l>>,
    ) -> LawInput<'l, R>
    where
        'a: 'l,
    {
        let tip = &sh.data.tip_placement;
        LawInput {
            rows,
            primary,
            null,
            sh,
            params,
            general: self.general.then_some(General {
                motion,
                frame: params.primary.frame,
                rotation: self.rotation,
                tip: (tip.translation.vector, tip.rotation),
            }),
            levels,
        }
    }
}

/// Controller storage `S_c = ½x̃₁ᵀK₁c x̃₁ (+ 2εᵀK_oc ε) + ½x̃₂ᵀK₂c x̃₂ + S_t` at the evaluated
/// structure and the state `st`.
fn controller_storage<const R: usize>(law: &LawInput<R>, null: &NullGains, st: &ControllerState, params: &ControllerParams, t: f64) -> f64 {
    spring_storage(law, null, st, t) + st.tank.total(&params.tank)
}

/// The springs' part of [`controller_storage`]: `S_c − S_t`.
fn spring_storage<const R: usize>(law: &LawInput<R>, null: &NullGains, st: &ControllerState, t: f64) -> f64 {
    let (rows, g) = (law.rows, law.primary);
    let mut v = 0.0;
    let target = match &law.general {
        None => {
            for i in 0..rows.m {
                v += 0.5 * g.k1c[i] * (rows.x1[i] - g.x1d[i]).powi(2);
            }
            &null.x2d
        }
        Some(_) => {
            v += law.primary_storage(t);
            &st.null_target
        }
    };
    // ½ x̃₂ᵀ K₂c x̃₂, term by term.
    let n = st.null_state.len();
    let (k2c, x2d) = (&null.k2c.as_slice()[..n], &target.as_slice()[..n]);
    for (i, x2) in st.null_state.as_slice().iter().enumerate() {
        v += 0.5 * k2c[i] * (x2 - x2d[i]).powi(2);
    }
    if let Some(ll) = &law.levels {
        for (l, g) in ll.h.levels.iter().zip(ll.gains) {
            v += level_storage(l, g, st);
        }
    }
    v
}

/// Closes the books of the last sampling period on the displacement measured now (see
/// [`SampleMemory`]); returns the energy debited, what the tank could not pay, and the springs'
/// storage at the re-based state where it was needed (for the sample's own books, when the
/// gains stay as they are).
#[allow(clippy::too_many_arguments)]
fn settle_previous_sample<const R: usize>(
    s: &mut Scratch,
    memory: &SampleMemory,
    params: &ControllerParams,
    actuation: Option<&Actuation>,
    rows: &TaskRows<R>,
    gains: &PrimaryGains<R>,
    null: &NullGains,
    task: &TaskRefs,
    t: f64,
    q: &[f64],
    levels: (Option<&Hierarchy>, &[LevelGains]),
) -> (f64, f64, Option<f64>) {
    if !memory.valid {
        return (0.0, 0.0, None);
    }
    difference(s.dq.as_mut_slice(), q, memory.q.as_slice());
    memory.rebase_null_state(&mut s.state, &s.dq, params.null_space.drift_gain, &mut s.pt);
    if let Some(h) = levels.0 {
        memory.levels.rebase(&h.levels, &mut s.state, &s.dq, memory.dt);
    }
    let tank = &params.tank;
    let mut unpaid = 0.0;
    if let Some(a) = actuation {
        let moved = memory.tau_sat.dot(&s.dq);
        s.state.saturation_energy += moved;
        if a.settle && tank.enabled {
            unpaid += memory.settle_saturation(&mut s.state, params, moved);
        }
    }
    if !tank.enabled || !tank.debit_sampling {
        return (0.0, unpaid, None);
    }
    let law = task.law(
        rows,
        gains,
        null,
        &s.shared,
        params,
        &s.motion,
        level_law(levels.0, levels.1, params),
    );
    let springs = spring_storage(&law, null, &s.state, t);
    let storage = springs + s.state.tank.total(tank);
    let (debit, owed) = memory.debit_delivered_energy(&mut s.state, params, storage, &s.dq);
    (debit, owed + unpaid, Some(springs))
}

/// τ_a from the law's torque in `d` (see [`super::actuation`]): `d.law_torque` keeps τ_law,
/// `d.torque` becomes τ_a, `d.saturation_power` = q̇ᵀ(τ_a − τ_law). Without limits τ_a = τ_law.
fn apply_limits(actuation: Option<&Actuation>, d: &mut Diagnostics, previous: &DVector<f64>, dt: f64, qd: &[f64]) {
    d.law_torque.copy_from(&d.torque);
    d.saturation_power = match actuation {
        Some(a) => a.limit(&d.law_torque, previous, dt, &mut d.torque, qd),
        None => 0.0,
    };
}

/// The continuous-time settlement: the tank flow `−q̇ᵀ(τ_a − τ_law)`, on the null-space
/// level's tank (the shared one by default). It cannot be refused by a valve (the torque is
/// already at its limit): a debit the tank cannot pay is the engine's to report; a credit into
/// a full tank is scaled by the fill scale (discarded, dissipated).
fn settle_saturation_flow(actuation: Option<&Actuation>, params: &ControllerParams, scales: FlowScales, d: &mut Diagnostics) {
    let tank = &params.tank;
    if !(actuation.is_some_and(|a| a.settle) && tank.enabled) {
        return;
    }
    let i = tank.tank_of(1);
    let flow = -d.saturation_power;
    d.tank_rate[i] += if flow > 0.0 { flow * scales.fill[i] } else { flow };
    if flow >= 0.0 {
        d.tank_fill[i] += flow;
    } else {
        d.tank_drain[i] += flow;
    }
}

/// The observer's estimate and the collision flag into the record.
fn record_observer(obs: &MomentumObserver, params: &ControllerParams, d: &mut Diagnostics) {
    d.external_torque_estimate.copy_from(&obs.residual);
    d.collision = params.collision.as_ref().is_some_and(|c| obs.residual.norm() > c.threshold);
}

/// Remembers what the next sample needs to settle this one.
fn remember_sample(mem: &mut SampleMemory, sh: &Shared, d: &Diagnostics, storage: f64, st: &ControllerState, q: &[f64], dt: f64) {
    mem.q.as_mut_slice().copy_from_slice(q);
    mem.null_state.as_mut_slice().copy_from_slice(st.null_state.as_slice());
    mem.zt.as_mut_slice().copy_from_slice(sh.zt.as_slice());
    mem.nmat.as_mut_slice().copy_from_slice(sh.nmat.as_slice());
    difference(mem.tau_c.as_mut_slice(), d.law_torque.as_slice(), sh.data.gravity_torque.as_slice());
    difference(mem.tau_sat.as_mut_slice(), d.torque.as_slice(), d.law_torque.as_slice());
    mem.alpha = d.alpha;
    mem.dt = dt;
    mem.storage = storage;
    mem.valid = true;
}

/// With more than two levels, each level's desired stiffness includes what was commanded but is
/// not applied yet (the records of levels 1 and r copy the two-level fields).
fn record_commanded_levels(d: &mut Diagnostics, goal: &StiffnessGoal, applied: &[LevelGains], levels: Option<&Hierarchy>) {
    let Some(h) = levels else { return };
    let last = d.levels.len() - 1;
    d.levels[0].stiffness_desired = d.primary_stiffness_desired;
    d.levels[last].stiffness_desired = d.null_stiffness_desired;
    for (i, (l, (a, g))) in h.levels.iter().zip(applied.iter().zip(&goal.levels)).enumerate() {
        d.levels[i + 1].stiffness_desired += if l.mt > 0 {
            g.k_c[0] - a.k_c[0]
        } else {
            g.k_oc[(0, 0)] - a.k_oc[(0, 0)]
        };
    }
}

/// Advances x̂₂, the internal targets and the tanks with the flows of this step (x̂₂ is
/// re-based on the measured displacement at the next sample; the internal orientation turns
/// exactly, `R̂ ← exp(h ν_ω) R̂`). The step scales make the tank land in `[S_min, S_max]` up to
/// rounding; the clamp only removes the rounding.
fn advance(st: &mut ControllerState, d: &Diagnostics, params: &ControllerParams, dt: f64, general: bool, levels: Option<&Hierarchy>) {
    st.null_state.axpy(dt, &d.null_state_rate, 1.0);
    if let Some(h) = levels {
        st.level_state.axpy(dt, &d.level_state_rate, 1.0);
        super::hierarchy::normalise_orientations(&h.levels, st);
    }
    if general {
        st.primary_target += d.target_rate * dt;
        let r = UnitQuaternion::from_scaled_axis(d.target_angular_rate * dt) * UnitQuaternion::from_quaternion(st.primary_orientation);
        st.primary_orientation = *r.quaternion();
        st.null_target.axpy(dt, &d.null_target_rate, 1.0);
    }
    let p = &params.tank;
    if p.enabled {
        for i in 0..p.count() {
            let e = st.tank.energy[i] + dt * d.tank_rate[i];
            st.tank.energy[i] = e.clamp(p.s_min, p.s_max.max(st.tank.energy[i]));
        }
    }
}
