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

use super::params::{ControllerParams, ParamError};
use super::tank::{EnergyTank, TankParams};
use crate::model::dynamics::compute_all_terms;
use crate::model::linalg::{NotPositiveDefinite, cholesky_in_place, cholesky_solve_matrix};
use crate::model::{Data, RobotModel, StateError};
use nalgebra::{DMatrix, DVector, DVectorView, Matrix3, Matrix3xX, MatrixXx3, Vector3};
use std::sync::Arc;

/// Failures of a controller evaluation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControlError {
    #[error("invalid state: {0}")]
    State(#[from] StateError),
    #[error("mass matrix: {0}")]
    MassMatrix(NotPositiveDefinite),
    #[error("null-space inertia Z M Zᵀ: {0}")]
    NullSpaceInertia(NotPositiveDefinite),
    #[error("time step {0} is not a finite number > 0")]
    TimeStep(f64),
}

/// The controller's own state: the null-space task state x̂₂ and the tank energy.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerState {
    /// x̂₂, initialised to x₂(0) = q(0).
    pub null_state: DVector<f64>,
    pub tank: EnergyTank,
}

impl ControllerState {
    /// Copies another state without allocating.
    pub fn copy_from(&mut self, other: &ControllerState) {
        self.null_state.copy_from(&other.null_state);
        self.tank.energy = other.tank.energy;
    }
}

/// Per-step multipliers of the tank flows that keep the tank in `[S_min, S_max]` in discrete
/// time: the energy stored from inflows of tank `i` is multiplied by `fill[i]` (the rest is
/// dissipated; the torque is unchanged), and the valves of its outflows by `drain[i]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlowScales {
    pub fill: [f64; 2],
    pub drain: [f64; 2],
}

impl FlowScales {
    pub const ONE: FlowScales = FlowScales {
        fill: [1.0; 2],
        drain: [1.0; 2],
    };
}

/// Everything one evaluation computed: the torque, the errors, each energy, each power flow,
/// the valves and the stiffnesses. Preallocated; overwritten by every evaluation.
#[derive(Clone, Debug)]
pub struct Diagnostics {
    pub t: f64,
    /// Joint torque command τ.
    pub torque: DVector<f64>,
    /// dx̂₂/dt = v₂ + ν.
    pub null_state_rate: DVector<f64>,
    /// dS_t/dt of each tank.
    pub tank_rate: [f64; 2],
    /// Sum of the positive and of the negative flows into each tank at unit scales.
    pub tank_fill: [f64; 2],
    pub tank_drain: [f64; 2],
    /// Task position x₁ (first m entries).
    pub primary_position: Vector3<f64>,
    /// ‖x₁ − x₁d‖.
    pub primary_error: f64,
    /// ‖x₂ − x₂d‖.
    pub null_error: f64,
    /// ‖x₂ − x̂₂‖.
    pub deviation: f64,
    pub kinetic_energy: f64,
    /// ½ x̃₁ᵀ K₁c x̃₁.
    pub primary_spring_energy: f64,
    /// ½ x̃₂ᵀ K₂c x̃₂.
    pub null_spring_energy: f64,
    /// Σ S_t.
    pub tank_energy: f64,
    /// S_o = kinetic + springs + tank.
    pub total_energy: f64,
    pub sigma: f64,
    pub gamma: f64,
    pub alpha: f64,
    pub beta: [f64; 2],
    /// Damper dissipation ẋ₁ᵀD₁ẋ₁ and v₂ᵀD₂v₂ [W].
    pub dissipation: [f64; 2],
    /// Power of the stiffness variations into the tank: σ ẋ₁ᵀK₁d x̃₁, γ v₂ᵀK₂d x̃₂ [W].
    pub stiffness_power: [f64; 2],
    /// Power of the projection into the tank: −νᵀK₂c x̃₂ [W].
    pub projection_power: f64,
    /// Actual and desired stiffness (first diagonal entry) of both levels.
    pub primary_stiffness: f64,
    pub primary_stiffness_desired: f64,
    pub null_stiffness: f64,
    pub null_stiffness_desired: f64,
    /// Conditioning w ∈ [0, 1] of the task inertia and of the null-space split (1 is best).
    pub task_conditioning: f64,
    pub split_conditioning: f64,
    /// Power of the decoupling torque, q̇ᵀτ_d (zero by construction).
    pub decoupling_power: f64,
    /// Sampled controller only: energy debited from the tank at this sample for what the held
    /// torque of the last period delivered beyond the controller's storage, and the running
    /// total the tank could not pay (it stays at S_min) [J].
    pub sampling_debit: f64,
    pub unpaid_sampling_energy: f64,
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
            unpaid_sampling_energy: 0.0,
        }
    }
}

impl Diagnostics {
    /// Copies another record without allocating.
    pub fn copy_from(&mut self, other: &Diagnostics) {
        let mut torque = std::mem::replace(&mut self.torque, DVector::zeros(0));
        let mut rate = std::mem::replace(&mut self.null_state_rate, DVector::zeros(0));
        torque.copy_from(&other.torque);
        rate.copy_from(&other.null_state_rate);
        *self = Diagnostics {
            torque,
            null_state_rate: rate,
            ..*other
        };
    }
}

/// Gains and targets resolved once from [`ControllerParams`] (m-dimensional quantities padded
/// to 3 with zeros).
#[derive(Clone, Debug)]
struct Gains {
    m: usize,
    sel: [usize; 3],
    x1d: Vector3<f64>,
    k1c: Vector3<f64>,
    k1w: Vector3<f64>,
    d1: Matrix3<f64>,
    x2d: DVector<f64>,
    k2c: DVector<f64>,
    k2w: DVector<f64>,
    d2: DMatrix<f64>,
}

/// The preallocated workspace of one controller.
#[derive(Clone, Debug)]
struct Workspace {
    data: Data,
    chol_m: DMatrix<f64>,
    j1: Matrix3xX<f64>,
    j1dot: Matrix3xX<f64>,
    y: MatrixXx3<f64>,
    a: Matrix3xX<f64>,
    zt: DMatrix<f64>,
    zm: DMatrix<f64>,
    chol_ln: DMatrix<f64>,
    nmat: DMatrix<f64>,
    az: Matrix3xX<f64>,
    mu: Matrix3xX<f64>,
    vn: DVector<f64>,
    v2: DVector<f64>,
    xi: DVector<f64>,
    x2err: DVector<f64>,
    f2: DVector<f64>,
    tmp_n: DVector<f64>,
    tmp_r: DVector<f64>,
    zf2: DVector<f64>,
    qdd: DVector<f64>,
    tau_d: DVector<f64>,
    prev_q: DVector<f64>,
    prev_null_state: DVector<f64>,
    prev_pt: DMatrix<f64>,
    prev_tau_c: DVector<f64>,
    prev_alpha: f64,
    prev_dt: f64,
    prev_storage: f64,
    has_prev: bool,
    x1: Vector3<f64>,
    xd1: Vector3<f64>,
    split: [usize; 3],
    not_split: Vec<usize>,
    diag: Diagnostics,
}

/// Conditioning measure of the leading `m × m` block of an SPD `g` (padded with identity):
/// `w = det^{1/m} / (tr/m)` ∈ [0, 1], and the damping to add: `(1 − w/w₀)² · d_max · tr/m`
/// below the threshold `w₀`, else 0.
fn conditioning(g: &Matrix3<f64>, m: usize, threshold: f64, max_damping: f64) -> (f64, f64) {
    let tr: f64 = (0..m).map(|i| g[(i, i)]).sum::<f64>() / m as f64;
    if tr <= 0.0 || !tr.is_finite() {
        return (0.0, max_damping.max(1e-12));
    }
    let w = (g.determinant().max(0.0)).powf(1.0 / m as f64) / tr;
    let w = w.clamp(0.0, 1.0);
    let lam = if w < threshold {
        (1.0 - w / threshold).powi(2) * max_damping * tr
    } else {
        0.0
    };
    (w, lam)
}

/// The controller: model, parameters, state and workspace together.
#[derive(Clone, Debug)]
pub struct Controller {
    model: Arc<RobotModel>,
    params: ControllerParams,
    gains: Gains,
    /// x̂₂ and the tank; advanced by [`Controller::step`].
    pub state: ControllerState,
    ws: Workspace,
}

impl Controller {
    /// Builds the controller for `model`, with x̂₂ = `q0` and the tank at its initial energy.
    pub fn new(model: Arc<RobotModel>, params: ControllerParams, q0: &[f64]) -> Result<Self, ParamError> {
        let n = model.nq();
        params.validate(n)?;
        model.check_vector("q0", q0).map_err(|e| ParamError {
            field: "initial.q".into(),
            reason: e.to_string(),
        })?;
        let p = &params.primary;
        let m = p.coordinates.len();
        let pad3 = |v: &[f64]| Vector3::from_fn(|i, _| v.get(i).copied().unwrap_or(0.0));
        let mut sel = [0; 3];
        for (i, c) in p.coordinates.iter().enumerate() {
            sel[i] = c.index();
        }
        let d1m = p.damping.to_matrix(m).expect("validated");
        let mut d1 = Matrix3::zeros();
        d1.view_mut((0, 0), (m, m)).copy_from(&d1m);
        let ns = &params.null_space;
        let gains = Gains {
            m,
            sel,
            x1d: pad3(&p.target),
            k1c: pad3(&p.stiffness.constant.diagonal(m).expect("validated")),
            k1w: pad3(&p.stiffness.weights.clone().unwrap_or_else(|| vec![1.0; m])),
            d1,
            x2d: DVector::from_column_slice(&ns.target),
            k2c: DVector::from_vec(ns.stiffness.constant.diagonal(n).expect("validated")),
            k2w: DVector::from_vec(ns.stiffness.weights.clone().unwrap_or_else(|| vec![1.0; n])),
            d2: ns.damping.to_matrix(n).expect("validated"),
        };
        let r = n - m;
        let mut split = [0; 3];
        for (i, s) in split.iter_mut().enumerate().take(m) {
            *s = i;
        }
        let ws = Workspace {
            data: Data::new(&model),
            chol_m: DMatrix::zeros(n, n),
            j1: Matrix3xX::zeros(n),
            j1dot: Matrix3xX::zeros(n),
            y: MatrixXx3::zeros(n),
            a: Matrix3xX::zeros(n),
            zt: DMatrix::zeros(n, r),
            zm: DMatrix::zeros(r, n),
            chol_ln: DMatrix::zeros(r, r),
            nmat: DMatrix::zeros(r, n),
            az: Matrix3xX::zeros(r),
            mu: Matrix3xX::zeros(r),
            vn: DVector::zeros(r),
            v2: DVector::zeros(n),
            xi: DVector::zeros(n),
            x2err: DVector::zeros(n),
            f2: DVector::zeros(n),
            tmp_n: DVector::zeros(n),
            tmp_r: DVector::zeros(r),
            zf2: DVector::zeros(r),
            qdd: DVector::zeros(n),
            tau_d: DVector::zeros(n),
            prev_q: DVector::zeros(n),
            prev_null_state: DVector::zeros(n),
            prev_pt: DMatrix::zeros(n, n),
            prev_tau_c: DVector::zeros(n),
            prev_alpha: 1.0,
            prev_dt: 0.0,
            prev_storage: 0.0,
            has_prev: false,
            x1: Vector3::zeros(),
            xd1: Vector3::zeros(),
            split,
            not_split: vec![0; r],
            diag: Diagnostics::zeros(n),
        };
        let state = ControllerState {
            null_state: DVector::from_column_slice(q0),
            tank: EnergyTank::new(params.tank.clone()),
        };
        let mut c = Self {
            model,
            params,
            gains,
            state,
            ws,
        };
        c.choose_split(true);
        Ok(c)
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
    /// The diagnostics of the last evaluation.
    pub fn diagnostics(&self) -> &Diagnostics {
        &self.ws.diag
    }
    /// The torque of the last evaluation.
    pub fn torque(&self) -> &DVector<f64> {
        &self.ws.diag.torque
    }
    /// The dynamics workspace of the last evaluation (M, C, g, J at the evaluated state).
    pub fn dynamics(&self) -> &Data {
        &self.ws.data
    }

    /// One control step of a sampled controller: evaluates the law at (t, q, q̇) with the
    /// current state, scales the tank flows so that the tank stays in `[S_min, S_max]` over the
    /// step (refills credited first, then the draining flows scaled down together), and
    /// advances x̂₂ and the tank by `dt` (the torque is held over the step). Allocates nothing.
    pub fn step(&mut self, t: f64, q: &[f64], qd: &[f64], dt: f64) -> Result<&Diagnostics, ControlError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ControlError::TimeStep(dt));
        }
        self.model.check_vector("q", q)?;
        self.model.check_vector("qd", qd)?;
        self.evaluate_structure(q, qd)?;
        let (debit, unpaid) = self.settle_previous_sample(q);
        // Borrow the state out for the evaluation (a zero-length vector does not allocate).
        let placeholder = ControllerState {
            null_state: DVector::zeros(0),
            tank: self.state.tank.clone(),
        };
        let st = std::mem::replace(&mut self.state, placeholder);
        self.law_with_step_scales(t, q, qd, dt, &st);
        self.state = st;
        self.ws.diag.sampling_debit = debit;
        self.ws.diag.unpaid_sampling_energy += unpaid;
        self.remember_sample(q, dt);
        // Advance the state with the flows of this step (x̂₂ is re-based on the measured
        // displacement at the next sample).
        let d = &self.ws.diag;
        self.state.null_state.axpy(dt, &d.null_state_rate, 1.0);
        if self.params.tank.enabled {
            let p = &self.params.tank;
            for i in 0..p.count() {
                let e = self.state.tank.energy[i] + dt * d.tank_rate[i];
                // The scales make this exact up to rounding; the clamp only removes rounding.
                self.state.tank.energy[i] = e.clamp(p.s_min, p.s_max.max(self.state.tank.energy[i]));
            }
        }
        Ok(&self.ws.diag)
    }

    /// The law at the current structure, with the tank flows scaled so that the tank stays in
    /// `[S_min, S_max]` over the step.
    fn law_with_step_scales(&mut self, t: f64, q: &[f64], qd: &[f64], dt: f64, st: &ControllerState) {
        self.evaluate_law(t, q, qd, st, FlowScales::ONE);
        if self.params.tank.enabled {
            let mut scales = FlowScales::ONE;
            let mut limited = false;
            for i in 0..self.params.tank.count() {
                let (f, d) = st.tank.step_scales(i, self.ws.diag.tank_fill[i], self.ws.diag.tank_drain[i], dt);
                scales.fill[i] = f;
                scales.drain[i] = d;
                limited |= f < 1.0 || d < 1.0;
            }
            if limited {
                // Only the valves and forces change with the scales: reuse the structure.
                self.evaluate_law(t, q, qd, st, scales);
            }
        }
    }

    /// Controller storage `S_c = ½x̃₁ᵀK₁c x̃₁ + ½x̃₂ᵀK₂c x̃₂ + S_t` at the current structure and
    /// state.
    fn controller_storage(&self) -> f64 {
        let g = &self.gains;
        let mut v = 0.0;
        for i in 0..g.m {
            v += 0.5 * g.k1c[i] * (self.ws.x1[i] - g.x1d[i]).powi(2);
        }
        for i in 0..self.model.nq() {
            v += 0.5 * g.k2c[i] * (self.state.null_state[i] - g.x2d[i]).powi(2);
        }
        v + self.state.tank.energy[..self.params.tank.count()].iter().sum::<f64>()
    }

    /// Closes the books of the last sampling period with the displacement Δq measured now:
    /// x̂₂ is advanced by `((1 − α)Pᵀ + α I) Δq + α h ρ (q − x̂₂)` (the passive flow and the
    /// coupling along the actual motion, instead of the velocity at the period's start), and
    /// the energy the held torque delivered beyond what the controller's storage gave up,
    /// `δ = ΔS_c + τ_cᵀ Δq`, is debited from the tank when positive (the zero-order hold and
    /// the plant's integrator make it; `controller.md`, discrete time). Returns the energy
    /// debited and what the tank could not pay (it never goes below S_min).
    fn settle_previous_sample(&mut self, q: &[f64]) -> (f64, f64) {
        let n = self.model.nq();
        let tank = &self.params.tank;
        if !self.ws.has_prev {
            return (0.0, 0.0);
        }
        let ws = &mut self.ws;
        for i in 0..n {
            ws.tmp_n[i] = q[i] - ws.prev_q[i];
        }
        let a = ws.prev_alpha;
        // x̂₂ = x̂₂⁻ + ((1 − α) Pᵀ + α I) Δq + α h ρ (q⁻ − x̂₂⁻)
        self.state.null_state.copy_from(&ws.prev_null_state);
        self.state.null_state.gemv(1.0 - a, &ws.prev_pt, &ws.tmp_n, 1.0);
        self.state.null_state.axpy(a, &ws.tmp_n, 1.0);
        let h_rho = a * ws.prev_dt * self.params.null_space.drift_gain;
        for i in 0..n {
            self.state.null_state[i] += h_rho * (ws.prev_q[i] - ws.prev_null_state[i]);
        }
        if !tank.enabled || !tank.debit_sampling {
            return (0.0, 0.0);
        }
        let delivered = ws.prev_tau_c.dot(&ws.tmp_n);
        let delta = self.controller_storage() - self.ws.prev_storage + delivered;
        if delta <= 0.0 {
            return (0.0, 0.0);
        }
        // Charge the null-space level's tank first (with one tank, the shared one).
        let mut owed = delta;
        for level in [1, 0] {
            let i = tank.tank_of(level);
            let e = &mut self.state.tank.energy[i];
            let pay = owed.min((*e - tank.s_min).max(0.0));
            *e -= pay;
            owed -= pay;
        }
        (delta - owed, owed)
    }

    /// Remembers what the next sample needs to settle this one.
    fn remember_sample(&mut self, q: &[f64], dt: f64) {
        let storage = self.controller_storage();
        let ws = &mut self.ws;
        ws.prev_q.copy_from_slice(q);
        ws.prev_null_state.copy_from(&self.state.null_state);
        ws.prev_pt.gemm(1.0, &ws.zt, &ws.nmat, 0.0);
        ws.prev_tau_c.copy_from(&ws.diag.torque);
        ws.prev_tau_c -= &ws.data.gravity_torque;
        ws.prev_alpha = ws.diag.alpha;
        ws.prev_dt = dt;
        ws.prev_storage = storage;
        ws.has_prev = true;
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
        self.model.check_vector("q", q)?;
        self.model.check_vector("qd", qd)?;
        self.evaluate_with(t, q, qd, state, scales)?;
        Ok(&self.ws.diag)
    }

    /// Plant acceleration at the last evaluated state under the controller's torque plus
    /// `tau_ext`: `q̈ = M⁻¹ (τ + τ_ext − C q̇ − g)` (reuses the factorised M).
    pub fn plant_acceleration(&mut self, tau_ext: Option<&[f64]>) -> &DVector<f64> {
        let ws = &mut self.ws;
        for i in 0..ws.qdd.len() {
            ws.qdd[i] = ws.diag.torque[i] - ws.data.nonlinear_effects[i] + tau_ext.map_or(0.0, |t| t[i]);
        }
        cholesky_solve_matrix(&ws.chol_m, &mut ws.qdd);
        &ws.qdd
    }

    /// Picks the m columns `a` of J₁ for the null-space base `Zᵀ = [−J_a⁻¹ J_b ; I]`: the best
    /// conditioned split, switching only when another one is better by a factor 2 (so the
    /// base stays smooth within a configuration region).
    fn choose_split(&mut self, force: bool) {
        let (m, n) = (self.gains.m, self.model.nq());
        let ws = &mut self.ws;
        let det_of = |cols: &[usize; 3], j1: &Matrix3xX<f64>| -> f64 {
            let mut ja = Matrix3::identity();
            for (c, &col) in cols.iter().enumerate().take(m) {
                for r in 0..m {
                    ja[(r, c)] = j1[(r, col)];
                }
            }
            ja.determinant().abs()
        };
        let current = if force { -1.0 } else { det_of(&ws.split, &ws.j1) };
        let mut best = (current, ws.split);
        let mut cand = [0usize; 3];
        let mut visit = |cand: &[usize; 3]| {
            let d = det_of(cand, &ws.j1);
            if d > best.0 {
                best = (d, *cand);
            }
        };
        match m {
            1 => {
                for a in 0..n {
                    cand[0] = a;
                    visit(&cand);
                }
            }
            2 => {
                for a in 0..n {
                    for b in a + 1..n {
                        cand[0] = a;
                        cand[1] = b;
                        visit(&cand);
                    }
                }
            }
            _ => {
                for a in 0..n {
                    for b in a + 1..n {
                        for c in b + 1..n {
                            cand = [a, b, c];
                            visit(&cand);
                        }
                    }
                }
            }
        }
        if force || best.0 > 2.0 * current {
            ws.split = best.1;
        }
        let mut k = 0;
        for j in 0..n {
            if !ws.split[..m].contains(&j) {
                ws.not_split[k] = j;
                k += 1;
            }
        }
    }

    fn evaluate_with(&mut self, t: f64, q: &[f64], qd: &[f64], st: &ControllerState, scales: FlowScales) -> Result<(), ControlError> {
        self.evaluate_structure(q, qd)?;
        self.evaluate_law(t, q, qd, st, scales);
        Ok(())
    }

    /// The part of the law that depends on (q, q̇) only: dynamics, the task decomposition, the
    /// velocities of both levels and the decoupling torque τ_d.
    fn evaluate_structure(&mut self, q: &[f64], qd: &[f64]) -> Result<(), ControlError> {
        let n = self.model.nq();
        let m = self.gains.m;
        let r = n - m;
        // --- dynamics and the primary task kinematics
        compute_all_terms(&self.model, &mut self.ws.data, q, qd);
        {
            let ws = &mut self.ws;
            for (row, &c) in self.gains.sel.iter().enumerate().take(m) {
                for j in 0..n {
                    ws.j1[(row, j)] = ws.data.jacobian[(c, j)];
                    ws.j1dot[(row, j)] = ws.data.jacobian_dot[(c, j)];
                }
            }
            ws.chol_m.copy_from(&ws.data.mass_matrix);
            cholesky_in_place(&mut ws.chol_m, n).map_err(ControlError::MassMatrix)?;
        }
        self.choose_split(false);
        let g = &self.gains;
        let sp = &self.params.singularity;
        let ws = &mut self.ws;
        let p_tip = ws.data.tip_placement.translation.vector;
        let mut x1 = Vector3::zeros();
        for i in 0..m {
            x1[i] = p_tip[g.sel[i]];
        }
        let qdv = DVectorView::from_slice(qd, n);

        // --- Y = M⁻¹ J₁ᵀ, task inertia Λ_x = (J₁ M⁻¹ J₁ᵀ)⁻¹ (damped near singularities)
        for i in 0..3 {
            for j in 0..n {
                ws.y[(j, i)] = ws.j1[(i, j)];
            }
        }
        cholesky_solve_matrix(&ws.chol_m, &mut ws.y);
        let mut gx = Matrix3::zeros();
        gx.gemm(1.0, &ws.j1, &ws.y, 0.0);
        for i in m..3 {
            gx[(i, i)] = 1.0;
        }
        let (w_task, lam_task) = conditioning(&gx, m, sp.threshold, sp.max_damping);
        for i in 0..m {
            gx[(i, i)] += lam_task;
        }
        let lambda_x = gx.try_inverse().unwrap_or_else(Matrix3::zeros);

        // --- null-space base Zᵀ = [−J_a^# J_b ; I] (damped J_a^# near singularities)
        let mut ja = Matrix3::identity();
        for (c, &col) in ws.split.iter().enumerate().take(m) {
            for rr in 0..m {
                ja[(rr, c)] = ws.j1[(rr, col)];
            }
        }
        let mut gram = ja.transpose() * ja;
        for i in m..3 {
            gram[(i, i)] = 1.0;
        }
        let (w_split, lam_split) = conditioning(&gram, m, sp.threshold, sp.max_damping);
        for i in 0..m {
            gram[(i, i)] += lam_split;
        }
        let ja_pinv = gram.try_inverse().unwrap_or_else(Matrix3::zeros) * ja.transpose();
        ws.zt.fill(0.0);
        for k in 0..r {
            let col = ws.not_split[k];
            ws.zt[(col, k)] = 1.0;
            let jb = Vector3::from_fn(|i, _| if i < m { ws.j1[(i, col)] } else { 0.0 });
            let x = ja_pinv * jb;
            for i in 0..m {
                ws.zt[(ws.split[i], k)] = -x[i];
            }
        }
        // --- Λ_n = Z M Zᵀ, N = Λ_n⁻¹ Z M
        ws.zm.gemm_tr(1.0, &ws.zt, &ws.data.mass_matrix, 0.0);
        ws.chol_ln.gemm(1.0, &ws.zm, &ws.zt, 0.0);
        cholesky_in_place(&mut ws.chol_ln, r).map_err(ControlError::NullSpaceInertia)?;
        ws.nmat.copy_from(&ws.zm);
        cholesky_solve_matrix(&ws.chol_ln, &mut ws.nmat);

        // --- velocities: ẋ₁ = J₁ q̇, v_n = N q̇, v₂ = Zᵀ v_n, ξ = q̇ − v₂
        let mut xd1 = Vector3::zeros();
        xd1.gemv(1.0, &ws.j1, &qdv, 0.0);
        ws.vn.gemv(1.0, &ws.nmat, &qdv, 0.0);
        ws.v2.gemv(1.0, &ws.zt, &ws.vn, 0.0);
        ws.xi.copy_from(&qdv);
        ws.xi -= &ws.v2;

        // --- decoupling τ_d = J₁ᵀ μ_xn v_n − Nᵀ μ_xnᵀ ẋ₁,  μ_xn = Λ_x (J₁ M⁻¹ C − J̇₁) Zᵀ
        ws.a.gemm_tr(1.0, &ws.y, &ws.data.coriolis_matrix, 0.0);
        ws.a -= &ws.j1dot;
        ws.az.gemm(1.0, &ws.a, &ws.zt, 0.0);
        ws.mu.gemm(1.0, &lambda_x, &ws.az, 0.0);
        let mut mu_vn = Vector3::zeros();
        mu_vn.gemv(1.0, &ws.mu, &ws.vn, 0.0);
        ws.tau_d.gemv_tr(1.0, &ws.j1, &mu_vn, 0.0);
        ws.tmp_r.gemv_tr(1.0, &ws.mu, &xd1, 0.0);
        ws.tau_d.gemv_tr(-1.0, &ws.nmat, &ws.tmp_r, 1.0);
        ws.diag.decoupling_power = ws.tau_d.dot(&qdv);
        ws.x1 = x1;
        ws.xd1 = xd1;
        ws.diag.task_conditioning = w_task;
        ws.diag.split_conditioning = w_split;
        Ok(())
    }

    /// The part of the law that depends on the controller state and the flow scales: errors,
    /// valves, tank flows, forces and torque (on the structure of [`Self::evaluate_structure`]).
    fn evaluate_law(&mut self, t: f64, q: &[f64], qd: &[f64], st: &ControllerState, scales: FlowScales) {
        let n = self.model.nq();
        let g = &self.gains;
        let m = g.m;
        let tank = &self.params.tank;
        let ws = &mut self.ws;
        let (x1, xd1) = (ws.x1, ws.xd1);
        let qv = DVectorView::from_slice(q, n);
        let qdv = DVectorView::from_slice(qd, n);
        let d = &mut ws.diag;
        d.torque.copy_from(&ws.tau_d);

        // --- errors, stiffness variations and unit powers of the non-passive actions
        let x1err = (x1 - g.x1d).map_with_location(|i, _, e| if i < m { e } else { 0.0 });
        let k1 = self.params.primary.stiffness.variable.value(t);
        let k2 = self.params.null_space.stiffness.variable.value(t);
        let k1d = g.k1w * k1;
        ws.x2err.copy_from(&st.null_state);
        ws.x2err -= &g.x2d;
        let rho = self.params.null_space.drift_gain;
        // w₃ = ξ + ρ (x₂ − x̂₂), so that ν = α w₃
        ws.tmp_n.copy_from(&qv);
        ws.tmp_n -= &st.null_state;
        ws.tmp_n *= rho;
        ws.tmp_n += &ws.xi;
        let u1 = xd1.dot(&k1d.component_mul(&x1err));
        let mut u2 = 0.0;
        let mut u3 = 0.0;
        for i in 0..n {
            u2 += ws.v2[i] * g.k2w[i] * k2 * ws.x2err[i];
            u3 -= ws.tmp_n[i] * g.k2c[i] * ws.x2err[i];
        }
        let diss1 = xd1.dot(&(g.d1 * xd1));
        ws.f2.gemv(1.0, &g.d2, &ws.v2, 0.0); // D₂ v₂
        let diss2 = ws.v2.dot(&ws.f2);

        // --- valves and tank flows
        let (t1, t2) = (tank.tank_of(0), tank.tank_of(1));
        let energy = st.tank.energy;
        let (sigma, gamma, alpha, beta);
        d.tank_rate = [0.0; 2];
        d.tank_fill = [0.0; 2];
        d.tank_drain = [0.0; 2];
        if tank.enabled {
            // Outflows the tank cannot pay are refused by closing the valve further (this
            // changes the torque); inflows a full tank cannot store are discarded (dissipated),
            // which leaves the torque unchanged and is always passive.
            let drain = |u: f64, i: usize| if u < 0.0 { scales.drain[i] } else { 1.0 };
            let route = tank.route_stiffness;
            sigma = if route { tank.valve(energy[t1]) * drain(u1, t1) } else { 1.0 };
            gamma = if route { tank.valve(energy[t2]) * drain(u2, t2) } else { 1.0 };
            alpha = tank.valve(energy[t2]) * drain(u3, t2);
            beta = [tank.beta(0, energy[t1]), tank.beta(1, energy[t2])];
            let mut add = |i: usize, unit: f64, actual: f64| {
                d.tank_rate[i] += if actual > 0.0 { actual * scales.fill[i] } else { actual };
                if unit >= 0.0 {
                    d.tank_fill[i] += unit
                } else {
                    d.tank_drain[i] += unit
                }
            };
            // Unit-scale flows (for the step scaling) and the actual ones.
            add(t1, beta[0] * diss1, beta[0] * diss1);
            add(t2, beta[1] * diss2, beta[1] * diss2);
            if route {
                add(t1, tank.valve(energy[t1]) * u1, sigma * u1);
                add(t2, tank.valve(energy[t2]) * u2, gamma * u2);
            }
            add(t2, tank.valve(energy[t2]) * u3, alpha * u3);
        } else {
            sigma = 1.0;
            gamma = 1.0;
            alpha = 1.0;
            beta = [0.0; 2];
        }

        // --- primary force F₁ = −K₁c x̃₁ − D₁ ẋ₁ − σ K₁d x̃₁, torque J₁ᵀ F₁
        let f1 = -(g.k1c + k1d * sigma).component_mul(&x1err) - g.d1 * xd1;
        d.torque.gemv_tr(1.0, &ws.j1, &f1, 1.0);
        // --- null-space force F₂ = −K₂c x̃₂ − D₂ v₂ − γ K₂d x̃₂, torque P F₂ = Nᵀ (Z F₂)
        for i in 0..n {
            ws.f2[i] = -(g.k2c[i] + gamma * k2 * g.k2w[i]) * ws.x2err[i] - ws.f2[i];
        }
        ws.zf2.gemv_tr(1.0, &ws.zt, &ws.f2, 0.0);
        d.torque.gemv_tr(1.0, &ws.nmat, &ws.zf2, 1.0);
        d.torque += &ws.data.gravity_torque;
        // --- dx̂₂/dt = v₂ + α w₃
        d.null_state_rate.copy_from(&ws.v2);
        d.null_state_rate.axpy(alpha, &ws.tmp_n, 1.0);

        // --- diagnostics
        d.t = t;
        d.primary_position = x1;
        d.primary_error = x1err.norm();
        let mut null_err2 = 0.0;
        let mut dev2 = 0.0;
        let mut null_spring = 0.0;
        for i in 0..n {
            null_err2 += (q[i] - g.x2d[i]).powi(2);
            dev2 += (q[i] - st.null_state[i]).powi(2);
            null_spring += 0.5 * g.k2c[i] * ws.x2err[i].powi(2);
        }
        d.null_error = null_err2.sqrt();
        d.deviation = dev2.sqrt();
        ws.tmp_n.gemv(1.0, &ws.data.mass_matrix, &qdv, 0.0);
        d.kinetic_energy = 0.5 * qdv.dot(&ws.tmp_n);
        d.primary_spring_energy = 0.5 * x1err.dot(&g.k1c.component_mul(&x1err));
        d.null_spring_energy = null_spring;
        d.tank_energy = energy[..tank.count()].iter().sum();
        d.total_energy = d.kinetic_energy + d.primary_spring_energy + d.null_spring_energy + d.tank_energy;
        d.sigma = sigma;
        d.gamma = gamma;
        d.alpha = alpha;
        d.beta = beta;
        d.dissipation = [diss1, diss2];
        d.stiffness_power = [sigma * u1, gamma * u2];
        d.projection_power = alpha * u3;
        d.primary_stiffness = g.k1c[0] + sigma * k1d[0];
        d.primary_stiffness_desired = g.k1c[0] + k1d[0];
        d.null_stiffness = g.k2c[0] + gamma * k2 * g.k2w[0];
        d.null_stiffness_desired = g.k2c[0] + k2 * g.k2w[0];
    }
}
