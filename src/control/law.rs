//! The part of the law that depends on the controller state and the flow scales
//! (`controller.md`, "Control law" and "The energy tank"; `extensions.md` for rotations and
//! moving targets), on the structure of [`super::structure`]:
//!
//! ```text
//! F₁ = −K₁c x̃₁ − D₁ ẋ₁ − σ K₁d(t) x̃₁  (+ the rotational spring's moments)    x̃₁ = x₁ − x̂₁d
//! F₂ = −K₂c x̃₂ − D₂ v₂ − γ K₂d(t) x̃₂                                         x̃₂ = x̂₂ − x̂₂d
//! τ  = g + τ_d + J₁ᵀ F₁ + Nᵀ(Z F₂)                    (P F₂ = NᵀZ F₂)
//! dx̂₂/dt = v₂ + ν,   ν = α (ξ + ρ (x₂ − x̂₂))
//! dS_t/dt = β₁ ẋ₁ᵀD₁ẋ₁ + β₂ v₂ᵀD₂v₂ + σ ẋ₁ᵀK₁d x̃₁ + γ v₂ᵀK₂d x̃₂ − νᵀK₂c x̃₂
//!           + α₁ (what moving x̂₁d injects) + α₂ ν₂ᵀK₂c x̃₂
//! ```
//!
//! Each tank flow is the exact power its action puts into the robot or the springs: the
//! variable stiffness's `−ẋ₁ᵀF₁,var` (translations `ẋ₁ᵀK₁d x̃₁`, rotations
//! `ω_Fᵀ 2(ηI + S(ε))K_od ε`), the projection's `νᵀK₂c x̃₂`, and a moving equilibrium's
//! `νᵀK x̃` (translations, in the target frame with the frame's own turning) and `−ν_ωᵀm`
//! (rotations).

use super::diagnostics::Diagnostics;
use super::orientation;
use super::params::{ControllerParams, TaskFrame};
use super::state::{ControllerState, FlowScales};
use super::structure::{Shared, TaskRows};
use super::targets::{TargetMotion, quaternion_rate};
use crate::model::linalg::{gemm_tr_slice, gemv_slice};
use nalgebra::{DMatrix, DVector, DVectorView, Matrix3, SMatrix, SVector, UnitQuaternion, Vector3};

/// The primary task's gains in task-row space (rows past m zero; rotation rows carry no
/// translational stiffness).
#[derive(Clone, Debug)]
pub(crate) struct PrimaryGains<const R: usize> {
    pub x1d: SVector<f64, R>,
    pub k1c: SVector<f64, R>,
    /// Weights of the variable stiffness: K₁d(t) = k₁(t) · diag(k1w).
    pub k1w: SVector<f64, R>,
    /// D₁: the translational block and the rotational one (task frame).
    pub d1: SMatrix<f64, R, R>,
}

/// The rotational spring: K_oc and the weights of its variable part (target frame).
#[derive(Clone, Debug)]
pub(crate) struct RotationalGains {
    pub k_c: Matrix3<f64>,
    pub k_w: Matrix3<f64>,
}

/// The null-space task's gains.
#[derive(Clone, Debug)]
pub(crate) struct NullGains {
    pub x2d: DVector<f64>,
    pub k2c: DVector<f64>,
    pub k2w: DVector<f64>,
    pub d2: DMatrix<f64>,
}

/// x̃₁ = x₁ − x₁d on the task's first `m` rows (a fixed target).
pub(crate) fn fixed_target_error<const R: usize>(x1: &SVector<f64, R>, x1d: &SVector<f64, R>, m: usize) -> SVector<f64, R> {
    (x1 - x1d).map_with_location(|i, _, e| if i < m { e } else { 0.0 })
}

/// The energy the robot and the controller store, `S_o = ½q̇ᵀMq̇ + S_c`: the law's record, and the
/// reference engine's end-of-step energy (one definition, so the two agree to the bit).
pub(crate) struct StoredEnergy {
    pub kinetic: f64,
    /// `½x̃₁ᵀK₁c x̃₁ + 2εᵀK_oc ε`.
    pub primary_spring: f64,
    /// `½x̃₂ᵀK₂c x̃₂`.
    pub null_spring: f64,
    pub tank: f64,
}

impl StoredEnergy {
    /// From M and q̇ (`momentum` is scratch for M q̇), the primary error with K₁c and the
    /// rotational spring's storage, x̃₂ with K₂c, and the tanks' energy.
    pub fn at<const R: usize>(
        m: &DMatrix<f64>,
        qd: DVectorView<f64>,
        momentum: &mut DVector<f64>,
        (x1err, k1c, rotation): (&SVector<f64, R>, &SVector<f64, R>, Option<f64>),
        (k2c, x2err): (&DVector<f64>, &DVector<f64>),
        tank: f64,
    ) -> Self {
        gemv_slice(momentum.as_mut_slice(), 1.0, m.as_slice(), qd.as_slice(), 0.0);
        let mut null_spring = 0.0;
        for (k, x) in k2c.as_slice()[..x2err.len()].iter().zip(x2err.as_slice()) {
            null_spring += 0.5 * k * x.powi(2);
        }
        Self {
            kinetic: 0.5 * qd.dot(momentum),
            primary_spring: 0.5 * x1err.dot(&k1c.component_mul(x1err)) + rotation.unwrap_or(0.0),
            null_spring,
            tank,
        }
    }

    /// S_o.
    pub fn total(&self) -> f64 {
        self.kinetic + self.primary_spring + self.null_spring + self.tank
    }
}

/// The law's n-sized scratch; every field holds one quantity.
#[derive(Clone, Debug)]
pub(crate) struct LawScratch {
    /// x̃₂ = x̂₂ − x̂₂d.
    pub x2err: DVector<f64>,
    /// w₃ = ξ + ρ (x₂ − x̂₂), so that ν = α w₃.
    pub coupling: DVector<f64>,
    /// D₂ v₂.
    pub damper2: DVector<f64>,
    /// F₂.
    pub force2: DVector<f64>,
    /// Z F₂ (r).
    pub zf2: DVector<f64>,
    /// M q̇.
    pub momentum: DVector<f64>,
}

impl LawScratch {
    pub fn new(n: usize, r: usize) -> Self {
        Self {
            x2err: DVector::zeros(n),
            coupling: DVector::zeros(n),
            damper2: DVector::zeros(n),
            force2: DVector::zeros(n),
            zf2: DVector::zeros(r),
            momentum: DVector::zeros(n),
        }
    }
}

/// The rotational spring's contribution, in task rows (zero outside the rotation rows).
struct Rotation<const R: usize> {
    /// Moments of the constant and (at σ = 1) the variable part, task frame, per row.
    constant: SVector<f64, R>,
    variable: SVector<f64, R>,
    /// World moment of the constant part, for the target's flow; 2εᵀK_oc ε; θ of R̂ᵀR.
    constant_world: Vector3<f64>,
    storage: f64,
}

/// The errors of both levels and the powers of the non-passive actions at unit valves.
struct UnitPowers<const R: usize> {
    x1err: SVector<f64, R>,
    /// k₂(t) and K₁d(t) = k₁(t) · diag(k1w).
    k2: f64,
    k1d: SVector<f64, R>,
    /// ẋ₁ᵀK₁d x̃₁ (and the rotations'), v₂ᵀK₂d x̃₂, −w₃ᵀK₂c x̃₂: the tank flows of the stiffness
    /// variations and of the projection at unit valves.
    u1: f64,
    u2: f64,
    u3: f64,
    /// What moving each level's target injects, as tank flows at unit valves.
    target: [f64; 2],
    /// Damper dissipation ẋ₁ᵀD₁ẋ₁, v₂ᵀD₂v₂.
    diss1: f64,
    diss2: f64,
    rotation: Option<Rotation<R>>,
}

/// The valves and refill factors chosen for one evaluation.
struct Valves {
    sigma: f64,
    gamma: f64,
    alpha: f64,
    beta: [f64; 2],
    /// α₁, α₂ of the targets' motion.
    target: [f64; 2],
}

/// What a full-pose or moving-target task adds to the law's input.
pub(crate) struct General<'a> {
    pub motion: &'a TargetMotion,
    pub frame: TaskFrame,
    pub rotation: Option<&'a RotationalGains>,
    /// The tip's world position and orientation.
    pub tip: (Vector3<f64>, UnitQuaternion<f64>),
}

/// Everything the law reads: the structure, the gains, the parameters.
pub(crate) struct LawInput<'a, const R: usize> {
    pub rows: &'a TaskRows<R>,
    pub primary: &'a PrimaryGains<R>,
    pub null: &'a NullGains,
    pub sh: &'a Shared,
    pub params: &'a ControllerParams,
    /// `None`: a fixed position target in the world frame (the paper's task).
    pub general: Option<General<'a>>,
    /// The middle levels (`None`: the paper's two levels).
    pub levels: Option<super::hierarchy::LevelLaw<'a>>,
}

impl<const R: usize> LawInput<'_, R> {
    /// The law at (t, q, q̇) and the controller state `st`, with the tank flows scaled by
    /// `scales`; writes the torque, the state rates and the whole record into `d`.
    #[allow(clippy::too_many_arguments)]
    pub fn evaluate(
        &self,
        ls: &mut LawScratch,
        t: f64,
        q: &[f64],
        qd: &[f64],
        st: &ControllerState,
        scales: FlowScales,
        d: &mut Diagnostics,
    ) {
        d.torque.as_mut_slice().copy_from_slice(self.sh.tau_d.as_slice());
        let p = self.unit_powers(ls, t, q, st);
        let v = self.valves_and_flows(&p, st, scales, d);
        self.torque(ls, &p, &v, d);
        self.record(ls, &p, &v, t, q, qd, st, d);
        if let Some(levels) = &self.levels {
            levels.evaluate(t, st, scales, d);
            record_ends(&v, d);
        }
    }

    /// x̃₁ per task row: against the fixed target, or against the internal one p̂ in the task
    /// frame (target frame: R̂ᵀ(p − p̂)).
    pub fn primary_error(&self) -> SVector<f64, R> {
        let (rows, g) = (self.rows, self.primary);
        let m = rows.m;
        match &self.general {
            None => fixed_target_error(&rows.x1, &g.x1d, m),
            Some(gp) => {
                let e = gp.motion.frame_vector(gp.frame, &(gp.tip.0 - gp.motion.position));
                SVector::from_fn(|i, _| if i < m && rows.sel[i] < 3 { e[rows.sel[i]] } else { 0.0 })
            }
        }
    }

    /// The primary springs' storage `½x̃₁ᵀK₁c x̃₁ + 2εᵀK_oc ε` (the law's record, for the
    /// sampled controller's books).
    pub fn primary_storage(&self, t: f64) -> f64 {
        let x1err = self.primary_error();
        0.5 * x1err.dot(&self.primary.k1c.component_mul(&x1err)) + self.rotation(t).map_or(0.0, |r| r.storage)
    }

    /// The rotational spring at the internal target, in task rows.
    fn rotation(&self, t: f64) -> Option<Rotation<R>> {
        let gp = self.general.as_ref()?;
        let k = gp.rotation?;
        let rows = self.rows;
        let (eta, eps) = orientation::error_quaternion(&gp.motion.orientation, &gp.tip.1);
        let kv = self
            .params
            .primary
            .rotational_stiffness
            .as_ref()
            .map_or(0.0, |s| s.variable.value(t));
        let (storage, mu_c) = orientation::spring(eta, &eps, &k.k_c);
        let (_, mu_d) = orientation::spring(eta, &eps, &(k.k_w * kv));
        let r_hat = gp.motion.orientation;
        let in_frame = |mu: Vector3<f64>| match gp.frame {
            TaskFrame::Target => mu,
            TaskFrame::World => r_hat * mu,
        };
        let (fc, fv) = (in_frame(mu_c), in_frame(mu_d));
        let pick =
            |f: &Vector3<f64>| SVector::<f64, R>::from_fn(|i, _| if i < rows.m && rows.sel[i] >= 3 { f[rows.sel[i] - 3] } else { 0.0 });
        Some(Rotation {
            constant: pick(&fc),
            variable: pick(&fv),
            constant_world: r_hat * mu_c,
            storage,
        })
    }

    /// What moving the primary target injects into its springs, as a tank flow at α₁ = 1:
    /// `Σ k x̃ (ν in the task frame)` for translations and `−ν_ωᵀm` for the rotational spring.
    fn primary_target_flow(&self, x1err: &SVector<f64, R>, rotation: &Option<Rotation<R>>) -> f64 {
        let Some(gp) = &self.general else { return 0.0 };
        let (rows, g, mo) = (self.rows, self.primary, gp.motion);
        let nu = match gp.frame {
            TaskFrame::World => mo.nu_p,
            TaskFrame::Target => mo.frame_vector(TaskFrame::Target, &(mo.nu_p + mo.nu_w.cross(&(gp.tip.0 - mo.position)))),
        };
        let mut u = 0.0;
        for i in 0..rows.m {
            if rows.sel[i] < 3 {
                u += g.k1c[i] * x1err[i] * nu[rows.sel[i]];
            }
        }
        if let Some(r) = rotation {
            u -= mo.nu_w.dot(&r.constant_world);
        }
        u
    }

    fn unit_powers(&self, ls: &mut LawScratch, t: f64, q: &[f64], st: &ControllerState) -> UnitPowers<R> {
        let (rows, g, ng, sh) = (self.rows, self.primary, self.null, self.sh);
        let n = q.len();
        let x1err = self.primary_error();
        let k1 = self.params.primary.stiffness.variable.value(t);
        let k2 = self.params.null_space.stiffness.variable.value(t);
        let k1d = g.k1w * k1;
        let rotation = self.rotation(t);
        let mut u1 = rows.xd1.dot(&k1d.component_mul(&x1err));
        if let Some(r) = &rotation {
            u1 -= rows.xd1.dot(&r.variable);
        }
        // x̃₂ = x̂₂ − x̂₂d, w₃ = ρ(x₂ − x̂₂) + ξ, and the flows u₂ = Σ v₂ K₂w k₂ x̃₂,
        // u₃ = −Σ w₃ K₂c x̃₂, in one pass.
        let target = if self.general.is_some() { &st.null_target } else { &ng.x2d };
        let rho = self.params.null_space.drift_gain;
        let (x2err, coupling) = (&mut ls.x2err.as_mut_slice()[..n], &mut ls.coupling.as_mut_slice()[..n]);
        let (xs, xt, xi) = (&st.null_state.as_slice()[..n], &target.as_slice()[..n], &sh.xi.as_slice()[..n]);
        let (v2, k2w, k2c) = (&sh.v2.as_slice()[..n], &ng.k2w.as_slice()[..n], &ng.k2c.as_slice()[..n]);
        let (mut u2, mut u3, mut ut2) = (0.0, 0.0, 0.0);
        for i in 0..n {
            x2err[i] = xs[i] - xt[i];
            coupling[i] = (q[i] - xs[i]) * rho + xi[i];
            u2 += v2[i] * k2w[i] * k2 * x2err[i];
            u3 -= coupling[i] * k2c[i] * x2err[i];
        }
        if let Some(gp) = &self.general {
            for i in 0..n {
                ut2 += gp.motion.nu_2[i] * ng.k2c[i] * ls.x2err[i];
            }
        }
        let diss1 = rows.xd1.dot(&(g.d1 * rows.xd1));
        gemv_slice(ls.damper2.as_mut_slice(), 1.0, ng.d2.as_slice(), sh.v2.as_slice(), 0.0);
        let diss2 = sh.v2.dot(&ls.damper2);
        let target = [self.primary_target_flow(&x1err, &rotation), ut2];
        UnitPowers {
            x1err,
            k2,
            k1d,
            u1,
            u2,
            u3,
            target,
            diss1,
            diss2,
            rotation,
        }
    }

    /// Valves from the tank energies, and the tank rates. Outflows the tank cannot pay are
    /// refused by closing the valve further (this changes the torque or slows the target);
    /// inflows a full tank cannot store are discarded (dissipated), which leaves the torque
    /// unchanged and is always passive.
    fn valves_and_flows(&self, p: &UnitPowers<R>, st: &ControllerState, scales: FlowScales, d: &mut Diagnostics) -> Valves {
        let tank = &self.params.tank;
        d.tank_rate = [0.0; 2];
        d.tank_fill = [0.0; 2];
        d.tank_drain = [0.0; 2];
        if !tank.enabled {
            return Valves {
                sigma: 1.0,
                gamma: 1.0,
                alpha: 1.0,
                beta: [0.0; 2],
                target: [1.0; 2],
            };
        }
        let (t1, t2) = (tank.tank_of(0), tank.tank_of(1));
        let energy = st.tank.energy;
        let drain = |u: f64, i: usize| if u < 0.0 { scales.drain[i] } else { 1.0 };
        let route = tank.route_stiffness;
        let (stiff1, stiff2) = (tank.stiffness_valve(energy[t1]), tank.stiffness_valve(energy[t2]));
        let sigma = if route { stiff1 * drain(p.u1, t1) } else { 1.0 };
        let gamma = if route { stiff2 * drain(p.u2, t2) } else { 1.0 };
        let alpha = tank.valve(energy[t2]) * drain(p.u3, t2);
        let beta = [tank.beta(0, energy[t1]), tank.beta(1, energy[t2])];
        let target = [
            tank.valve(energy[t1]) * drain(p.target[0], t1),
            tank.valve(energy[t2]) * drain(p.target[1], t2),
        ];
        let mut add = |i: usize, unit: f64, actual: f64| add_flow(d, i, unit, actual, scales);
        // Unit-scale flows (for the step scaling) and the actual ones.
        add(t1, beta[0] * p.diss1, beta[0] * p.diss1);
        add(t2, beta[1] * p.diss2, beta[1] * p.diss2);
        if route {
            add(t1, stiff1 * p.u1, sigma * p.u1);
            add(t2, stiff2 * p.u2, gamma * p.u2);
        }
        add(t2, tank.valve(energy[t2]) * p.u3, alpha * p.u3);
        if self.general.is_some() {
            add(t1, tank.valve(energy[t1]) * p.target[0], target[0] * p.target[0]);
            add(t2, tank.valve(energy[t2]) * p.target[1], target[1] * p.target[1]);
        }
        Valves {
            sigma,
            gamma,
            alpha,
            beta,
            target,
        }
    }

    /// τ = g + τ_d + J₁ᵀF₁ + Nᵀ(Z F₂), dx̂₂/dt = v₂ + α w₃, and the internal targets' rates.
    fn torque(&self, ls: &mut LawScratch, p: &UnitPowers<R>, v: &Valves, d: &mut Diagnostics) {
        let (rows, g, ng, sh) = (self.rows, self.primary, self.null, self.sh);
        let mut f1 = -(g.k1c + p.k1d * v.sigma).component_mul(&p.x1err) - g.d1 * rows.xd1;
        if let Some(r) = &p.rotation {
            f1 += r.constant + r.variable * v.sigma;
        }
        d.torque.gemv_tr(1.0, &rows.j1, &f1, 1.0);
        if let Some(level1) = d.levels.first_mut() {
            level1.torque.gemv_tr(1.0, &rows.j1, &f1, 0.0);
        }
        let n = ls.force2.len();
        let (k2c, k2w) = (&ng.k2c.as_slice()[..n], &ng.k2w.as_slice()[..n]);
        let (x2err, damper2) = (&ls.x2err.as_slice()[..n], &ls.damper2.as_slice()[..n]);
        for (i, f) in ls.force2.as_mut_slice().iter_mut().enumerate() {
            *f = -(k2c[i] + v.gamma * p.k2 * k2w[i]) * x2err[i] - damper2[i];
        }
        let (n, r) = sh.zt.shape();
        gemm_tr_slice(ls.zf2.as_mut_slice(), 1.0, sh.zt.as_slice(), ls.force2.as_slice(), 0.0, n);
        gemm_tr_slice(d.torque.as_mut_slice(), 1.0, sh.nmat.as_slice(), ls.zf2.as_slice(), 1.0, r);
        if let Some(posture) = d.levels.last_mut() {
            gemm_tr_slice(posture.torque.as_mut_slice(), 1.0, sh.nmat.as_slice(), ls.zf2.as_slice(), 0.0, r);
        }
        // τ += g; dx̂₂/dt = α w₃ + v₂ (nalgebra's axpy, term for term).
        let (g, v2, w3) = (
            &sh.data.gravity_torque.as_slice()[..n],
            &sh.v2.as_slice()[..n],
            &ls.coupling.as_slice()[..n],
        );
        for (i, (tau, rate)) in d.torque.as_mut_slice()[..n]
            .iter_mut()
            .zip(&mut d.null_state_rate.as_mut_slice()[..n])
            .enumerate()
        {
            *tau += g[i];
            *rate = v.alpha * w3[i] + v2[i];
        }
        if let Some(gp) = &self.general {
            let mo = gp.motion;
            d.target_rate = mo.nu_p * v.target[0];
            d.target_angular_rate = mo.nu_w * v.target[0];
            d.target_quaternion_rate = quaternion_rate(mo.orientation.quaternion(), &d.target_angular_rate);
            d.null_target_rate.copy_from(&mo.nu_2);
            d.null_target_rate *= v.target[1];
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn record(
        &self,
        ls: &mut LawScratch,
        p: &UnitPowers<R>,
        v: &Valves,
        t: f64,
        q: &[f64],
        qd: &[f64],
        st: &ControllerState,
        d: &mut Diagnostics,
    ) {
        let (rows, g, ng, sh) = (self.rows, self.primary, self.null, self.sh);
        let qdv = DVectorView::from_slice(qd, qd.len());
        let q_d = self.general.as_ref().map_or(&ng.x2d, |gp| &gp.motion.q_d);
        d.t = t;
        d.primary_position = nalgebra::Vector3::from_fn(|i, _| if i < R { rows.x1[i] } else { 0.0 });
        d.primary_error = p.x1err.norm();
        let (mut null_err2, mut dev2) = (0.0, 0.0);
        let n = q.len();
        let (q_d, x2) = (&q_d.as_slice()[..n], &st.null_state.as_slice()[..n]);
        for i in 0..n {
            null_err2 += (q[i] - q_d[i]).powi(2);
            dev2 += (q[i] - x2[i]).powi(2);
        }
        d.null_error = null_err2.sqrt();
        d.deviation = dev2.sqrt();
        let e = StoredEnergy::at(
            &sh.data.mass_matrix,
            qdv,
            &mut ls.momentum,
            (&p.x1err, &g.k1c, p.rotation.as_ref().map(|r| r.storage)),
            (&ng.k2c, &ls.x2err),
            st.tank.total(&self.params.tank),
        );
        d.kinetic_energy = e.kinetic;
        d.primary_spring_energy = e.primary_spring;
        d.null_spring_energy = e.null_spring;
        d.tank_energy = e.tank;
        d.total_energy = e.total();
        d.sigma = v.sigma;
        d.gamma = v.gamma;
        d.alpha = v.alpha;
        d.beta = v.beta;
        d.dissipation = [p.diss1, p.diss2];
        d.stiffness_power = [v.sigma * p.u1, v.gamma * p.u2];
        d.projection_power = v.alpha * p.u3;
        d.primary_stiffness = g.k1c[0] + v.sigma * p.k1d[0];
        d.primary_stiffness_desired = g.k1c[0] + p.k1d[0];
        d.null_stiffness = ng.k2c[0] + v.gamma * p.k2 * ng.k2w[0];
        d.null_stiffness_desired = ng.k2c[0] + p.k2 * ng.k2w[0];
        d.task_conditioning = sh.task_conditioning;
        d.split_conditioning = sh.split_conditioning;
        d.decoupling_power = sh.tau_d.dot(&qdv);
        d.target_power = [v.target[0] * p.target[0], v.target[1] * p.target[1]];
        d.target_valve = v.target;
        if let Some(gp) = &self.general {
            self.record_targets(gp, st, d);
        }
    }

    /// The errors against the commanded targets, and the internal targets' lags.
    fn record_targets(&self, gp: &General, st: &ControllerState, d: &mut Diagnostics) {
        let (rows, mo) = (self.rows, gp.motion);
        let cmd = &mo.command;
        let e = match gp.frame {
            TaskFrame::World => gp.tip.0 - cmd.position,
            TaskFrame::Target => cmd.orientation.inverse() * (gp.tip.0 - cmd.position),
        };
        let lag = mo.frame_vector(gp.frame, &(cmd.position - mo.position));
        let (mut err2, mut lag2) = (0.0, 0.0);
        for i in 0..rows.m {
            if rows.sel[i] < 3 {
                err2 += e[rows.sel[i]].powi(2);
                lag2 += lag[rows.sel[i]].powi(2);
            }
        }
        d.primary_error = err2.sqrt();
        d.target_lag = lag2.sqrt();
        if gp.rotation.is_some() {
            let (eta, eps) = orientation::error_quaternion(&cmd.orientation, &gp.tip.1);
            d.orientation_error = orientation::angle(eta, &eps);
            d.target_lag_rotation = cmd.orientation.angle_to(&mo.orientation);
        }
        let mut lag2 = 0.0;
        for i in 0..mo.q_d.len() {
            lag2 += (mo.q_d[i] - st.null_target[i]).powi(2);
        }
        d.null_target_lag = lag2.sqrt();
    }
}

/// With middle levels: the scalar records of level 1 and of the joint posture, from the
/// two-level fields (their torques are written by `torque`).
fn record_ends(v: &Valves, d: &mut Diagnostics) {
    let last = d.levels.len() - 1;
    let (first, rest) = d.levels.split_at_mut(1);
    let (e, prim) = (&mut rest[last - 1], &mut first[0]);
    prim.error = d.primary_error;
    prim.stiffness = d.primary_stiffness;
    prim.stiffness_desired = d.primary_stiffness_desired;
    prim.stiffness_power = d.stiffness_power[0];
    prim.dissipation = d.dissipation[0];
    prim.valves = [v.sigma, 1.0];
    prim.refill = v.beta[0];
    e.error = d.null_error;
    e.stiffness = d.null_stiffness;
    e.stiffness_desired = d.null_stiffness_desired;
    e.stiffness_power = d.stiffness_power[1];
    e.projection_power = d.projection_power;
    e.dissipation = d.dissipation[1];
    e.valves = [v.gamma, v.alpha];
    e.refill = v.beta[1];
}

/// Books a tank flow of tank `i`: `actual` into its rate (an inflow scaled by the fill scale),
/// `unit` (the flow at unit scales) into its fill or drain sum, which the step scaling reads.
pub(crate) fn add_flow(d: &mut Diagnostics, i: usize, unit: f64, actual: f64, scales: FlowScales) {
    d.tank_rate[i] += if actual > 0.0 { actual * scales.fill[i] } else { actual };
    if unit >= 0.0 {
        d.tank_fill[i] += unit
    } else {
        d.tank_drain[i] += unit
    }
}

impl TargetMotion {
    /// A world vector in the task frame's axes (the internal target's for the target frame).
    pub fn frame_vector(&self, frame: TaskFrame, v: &Vector3<f64>) -> Vector3<f64> {
        match frame {
            TaskFrame::World => *v,
            TaskFrame::Target => self.orientation.inverse() * v,
        }
    }
}
