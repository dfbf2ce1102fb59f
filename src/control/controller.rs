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

use super::diagnostics::Diagnostics;
use super::law::{LawInput, LawScratch, NullGains, PrimaryGains};
use super::params::{ControllerParams, ParamError};
use super::sampling::SampleMemory;
use super::state::{ControllerState, FlowScales};
use super::structure::{Shared, TaskRows};
use super::tank::{EnergyTank, TankParams};
use crate::limits::{JOINT_LIMIT_MARGIN, MAX_CONTROL_DT, MAX_CONTROL_TIME, MAX_JOINT_POSITION, MAX_JOINT_SPEED};
use crate::model::linalg::cholesky_solve_matrix;
use crate::model::{Data, RobotModel};
use nalgebra::{DVector, SMatrix, SVector};
use std::sync::Arc;

/// Why the controller refused an evaluation. The controller's state is unchanged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControlError {
    #[error("{what} has {got} entries, the model has {expected} degrees of freedom")]
    Length { what: &'static str, expected: usize, got: usize },
    #[error("measured {what}[{index}] is {value}, not a finite number")]
    NotFinite { what: &'static str, index: usize, value: f64 },
    #[error("measured {what}[{index}] = {value:e} is outside the accepted range [{lower:e}, {upper:e}]")]
    OutOfRange {
        what: &'static str,
        index: usize,
        value: f64,
        lower: f64,
        upper: f64,
    },
    #[error("time {t} s is not a finite number within ±{MAX_CONTROL_TIME:e} s")]
    Time { t: f64 },
    #[error("time step {dt} s is not in (0, {MAX_CONTROL_DT}] s")]
    TimeStep { dt: f64 },
    #[error("the mass matrix is not positive definite at this state (pivot {pivot} is {value:.3e})")]
    MassMatrix { pivot: usize, value: f64 },
    #[error("the null-space inertia Z M Zᵀ is not positive definite at this state (pivot {pivot} is {value:.3e})")]
    NullSpaceInertia { pivot: usize, value: f64 },
    #[error("the {quantity} is not a finite number at this state")]
    NonFinite { quantity: &'static str },
    #[error("controller state: {reason}")]
    State { reason: String },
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
    state: ControllerState,
    memory: Box<SampleMemory>,
    /// The record of the last successful evaluation (boxed, so that committing a new one swaps
    /// two pointers rather than two records).
    diag: Box<Diagnostics>,
    scratch: Scratch,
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
}

fn primary_gains<const R: usize>(params: &ControllerParams) -> PrimaryGains<R> {
    let p = &params.primary;
    let m = p.coordinates.len();
    let pad = |v: &[f64]| SVector::<f64, R>::from_fn(|i, _| v.get(i).copied().unwrap_or(0.0));
    let d1m = p.damping.to_matrix(m).expect("validated");
    let mut d1 = SMatrix::<f64, R, R>::zeros();
    d1.view_mut((0, 0), (m, m)).copy_from(&d1m);
    PrimaryGains {
        x1d: pad(&p.target),
        k1c: pad(&p.stiffness.constant.diagonal(m).expect("validated")),
        k1w: pad(&p.stiffness.weights.clone().unwrap_or_else(|| vec![1.0; m])),
        d1,
    }
}

impl Controller {
    /// Builds the controller for `model`, with x̂₂ = `q0` and the tank at its initial energy.
    pub fn new(model: Arc<RobotModel>, params: ControllerParams, q0: &[f64]) -> Result<Self, ParamError> {
        let n = model.nq();
        params.validate(n)?;
        check_state(&model, q0, &vec![0.0; n]).map_err(|e| ParamError {
            field: "initial.q".into(),
            reason: e.to_string(),
        })?;
        let p = &params.primary;
        let m = p.coordinates.len();
        let sel: Vec<usize> = p.coordinates.iter().map(|c| c.index()).collect();
        let primary = if m <= 3 {
            Primary::Three(Box::new((TaskRows::new(&sel, n), primary_gains(&params))))
        } else {
            Primary::Six(Box::new((TaskRows::new(&sel, n), primary_gains(&params))))
        };
        let ns = &params.null_space;
        let null = NullGains {
            x2d: DVector::from_column_slice(&ns.target),
            k2c: DVector::from_vec(ns.stiffness.constant.diagonal(n).expect("validated")),
            k2w: DVector::from_vec(ns.stiffness.weights.clone().unwrap_or_else(|| vec![1.0; n])),
            d2: ns.damping.to_matrix(n).expect("validated"),
        };
        let state = ControllerState {
            null_state: DVector::from_column_slice(q0),
            tank: EnergyTank::new(&params.tank),
            unpaid_energy: 0.0,
        };
        let scratch = Scratch {
            shared: Shared::new(&model, m),
            law: LawScratch::new(n, n - m),
            state: state.clone(),
            memory: Box::new(SampleMemory::new(n)),
            diag: Box::new(Diagnostics::zeros(n)),
            dq: DVector::zeros(n),
        };
        Ok(Self {
            null,
            primary,
            memory: Box::new(SampleMemory::new(n)),
            diag: Box::new(Diagnostics::zeros(n)),
            state,
            scratch,
            params,
            model,
        })
    }

    pub fn model(&self) -> &Arc<RobotModel> {
        &self.model
    }
    pub fn params(&self) -> &ControllerParams {
        &self.params
    }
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
        check_controller_state(&self.model, &self.params.tank, state, true)?;
        self.state.copy_from(state);
        Ok(())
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
        check_time(t)?;
        check_state(&self.model, q, qd)?;
        let s = &mut self.scratch;
        let (model, params, null) = (&self.model, &self.params, &self.null);
        let (state, memory) = (&self.state, &self.memory);
        with_primary!(&mut self.primary, |rows, gains| {
            rows.evaluate(&mut s.shared, model, &params.singularity, q, qd)?;
            s.state.copy_from(state);
            let (debit, unpaid) = settle_previous_sample(s, memory, params, rows, gains, null, q);
            s.state.unpaid_energy += unpaid;
            let law = LawInput {
                rows,
                primary: gains,
                null,
                sh: &s.shared,
                params,
            };
            law_with_step_scales(&law, &mut s.law, &mut s.diag, &s.state, t, q, qd, dt);
            s.diag.sampling_debit = debit;
            s.diag.unpaid_energy = s.state.unpaid_energy;
            remember_sample(
                &mut s.memory,
                &s.shared,
                &s.diag,
                controller_storage(rows, gains, null, &s.state, params),
                &s.state,
                q,
                dt,
            );
            advance(&mut s.state, &s.diag, params, dt);
            if let Some(quantity) = s.diag.first_non_finite().or(s.state.first_non_finite()) {
                return Err(ControlError::NonFinite { quantity });
            }
            rows.split = rows.candidate;
        });
        std::mem::swap(&mut self.state, &mut self.scratch.state);
        std::mem::swap(&mut self.memory, &mut self.scratch.memory);
        std::mem::swap(&mut self.diag, &mut self.scratch.diag);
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
        check_controller_state(&self.model, &self.params.tank, state, false)?;
        let s = &mut self.scratch;
        let (model, params, null) = (&self.model, &self.params, &self.null);
        with_primary!(&mut self.primary, |rows, gains| {
            rows.evaluate(&mut s.shared, model, &params.singularity, q, qd)?;
            let law = LawInput {
                rows,
                primary: gains,
                null,
                sh: &s.shared,
                params,
            };
            law.evaluate(&mut s.law, t, q, qd, state, scales, &mut s.diag);
            s.diag.sampling_debit = 0.0;
            s.diag.unpaid_energy = state.unpaid_energy;
            if let Some(quantity) = s.diag.first_non_finite() {
                return Err(ControlError::NonFinite { quantity });
            }
            if commit_split {
                rows.split = rows.candidate;
            }
        });
        std::mem::swap(&mut self.diag, &mut self.scratch.diag);
        Ok(&self.diag)
    }

    /// Plant acceleration at the last evaluated state under the controller's torque plus
    /// `tau_ext`: `q̈ = M⁻¹ (τ + τ_ext − C q̇ − g)` (reuses the factorised M).
    pub fn plant_acceleration(&mut self, tau_ext: Option<&[f64]>, qdd: &mut DVector<f64>) {
        let sh = &self.scratch.shared;
        for i in 0..qdd.len() {
            qdd[i] = self.diag.torque[i] - sh.data.nonlinear_effects[i] + tau_ext.map_or(0.0, |t| t[i]);
        }
        cholesky_solve_matrix(&sh.chol_m, qdd);
    }
}

fn check_time(t: f64) -> Result<(), ControlError> {
    if t.is_finite() && t.abs() <= MAX_CONTROL_TIME {
        Ok(())
    } else {
        Err(ControlError::Time { t })
    }
}

/// A measured state the controller accepts: the model's length, finite, each position within
/// its joint's limits ± [`JOINT_LIMIT_MARGIN`] (and |q| ≤ [`MAX_JOINT_POSITION`]), each speed
/// within ± [`MAX_JOINT_SPEED`].
fn check_state(model: &RobotModel, q: &[f64], qd: &[f64]) -> Result<(), ControlError> {
    let n = model.nq();
    for (what, v) in [("q", q), ("qd", qd)] {
        if v.len() != n {
            return Err(ControlError::Length {
                what,
                expected: n,
                got: v.len(),
            });
        }
        if let Some(index) = v.iter().position(|x| !x.is_finite()) {
            return Err(ControlError::NotFinite {
                what,
                index,
                value: v[index],
            });
        }
    }
    for (index, (j, &x)) in model.joints().iter().zip(q).enumerate() {
        let lower = (j.limits.lower - JOINT_LIMIT_MARGIN).max(-MAX_JOINT_POSITION);
        let upper = (j.limits.upper + JOINT_LIMIT_MARGIN).min(MAX_JOINT_POSITION);
        if !(lower..=upper).contains(&x) {
            return Err(ControlError::OutOfRange {
                what: "q",
                index,
                value: x,
                lower,
                upper,
            });
        }
    }
    if let Some(index) = qd.iter().position(|x| x.abs() > MAX_JOINT_SPEED) {
        return Err(ControlError::OutOfRange {
            what: "qd",
            index,
            value: qd[index],
            lower: -MAX_JOINT_SPEED,
            upper: MAX_JOINT_SPEED,
        });
    }
    Ok(())
}

/// A controller state given by a caller: x̂₂ of the model's length, everything finite, and with
/// `in_range` every tank in `[S_min, S_max]`.
fn check_controller_state(model: &RobotModel, tank: &TankParams, st: &ControllerState, in_range: bool) -> Result<(), ControlError> {
    if st.null_state.len() != model.nq() {
        return Err(ControlError::State {
            reason: format!("x̂₂ has {} entries, the model has {}", st.null_state.len(), model.nq()),
        });
    }
    if let Some(what) = st.first_non_finite() {
        return Err(ControlError::State {
            reason: format!("the {what} is not finite"),
        });
    }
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

/// Controller storage `S_c = ½x̃₁ᵀK₁c x̃₁ + ½x̃₂ᵀK₂c x̃₂ + S_t` at the evaluated structure and
/// the state `st`.
fn controller_storage<const R: usize>(
    rows: &TaskRows<R>,
    g: &PrimaryGains<R>,
    null: &NullGains,
    st: &ControllerState,
    params: &ControllerParams,
) -> f64 {
    let mut v = 0.0;
    for i in 0..rows.m {
        v += 0.5 * g.k1c[i] * (rows.x1[i] - g.x1d[i]).powi(2);
    }
    for i in 0..st.null_state.len() {
        v += 0.5 * null.k2c[i] * (st.null_state[i] - null.x2d[i]).powi(2);
    }
    v + st.tank.total(&params.tank)
}

/// Closes the books of the last sampling period on the displacement measured now (see
/// [`SampleMemory`]); returns the energy debited and what the tank could not pay.
fn settle_previous_sample<const R: usize>(
    s: &mut Scratch,
    memory: &SampleMemory,
    params: &ControllerParams,
    rows: &TaskRows<R>,
    gains: &PrimaryGains<R>,
    null: &NullGains,
    q: &[f64],
) -> (f64, f64) {
    if !memory.valid {
        return (0.0, 0.0);
    }
    for i in 0..q.len() {
        s.dq[i] = q[i] - memory.q[i];
    }
    memory.rebase_null_state(&mut s.state, &s.dq, params.null_space.drift_gain);
    let tank = &params.tank;
    if !tank.enabled || !tank.debit_sampling {
        return (0.0, 0.0);
    }
    let storage = controller_storage(rows, gains, null, &s.state, params);
    memory.debit_delivered_energy(&mut s.state, params, storage, &s.dq)
}

/// Remembers what the next sample needs to settle this one.
fn remember_sample(mem: &mut SampleMemory, sh: &Shared, d: &Diagnostics, storage: f64, st: &ControllerState, q: &[f64], dt: f64) {
    mem.q.copy_from_slice(q);
    mem.null_state.copy_from(&st.null_state);
    mem.pt.gemm(1.0, &sh.zt, &sh.nmat, 0.0);
    mem.tau_c.copy_from(&d.torque);
    mem.tau_c -= &sh.data.gravity_torque;
    mem.alpha = d.alpha;
    mem.dt = dt;
    mem.storage = storage;
    mem.valid = true;
}

/// Advances x̂₂ and the tanks with the flows of this step (x̂₂ is re-based on the measured
/// displacement at the next sample). The step scales make the tank land in `[S_min, S_max]` up
/// to rounding; the clamp only removes the rounding.
fn advance(st: &mut ControllerState, d: &Diagnostics, params: &ControllerParams, dt: f64) {
    st.null_state.axpy(dt, &d.null_state_rate, 1.0);
    let p = &params.tank;
    if p.enabled {
        for i in 0..p.count() {
            let e = st.tank.energy[i] + dt * d.tank_rate[i];
            st.tank.energy[i] = e.clamp(p.s_min, p.s_max.max(st.tank.energy[i]));
        }
    }
}
