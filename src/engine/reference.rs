//! The reference engine: classical RK4 on the model's own dynamics with the controller inside
//! every stage. The ODE state is (q, q̇, x̂₂, S_t, the internal targets), so the only error is
//! integration error; passivity is checked against it to integration precision. There is no
//! external work (`W_ext = 0`): the ledger's residual is `S_o(t) − S_o(0)` and the engine's part
//! is zero.
//!
//! Integration error can itself make energy where a step does not resolve the motion (a target
//! trajectory faster than the step, a kink of a piecewise-linear one inside a step). For a
//! controller that is passive by design (tank on, stiffness routed through it, limits settled),
//! every step is therefore checked: if S_o at its end exceeds S_o at its start by more than
//! the tolerance ([`PASSIVITY_TOLERANCE`], 1e-12 J, plus 1e-13 of |S_o|) plus the external work and the unpaid energy of the step, the step is
//! redone as two half steps, recursively (down to dt/2⁶); what a step of dt/64 still makes is
//! debited from the tank (and is unpaid energy where the tank cannot pay), so that S_o never
//! rises from one step to the next by more than the tolerance.

use super::Sample;
use crate::control::{ControlError, Controller, ControllerState, Diagnostics, FlowScales};
use nalgebra::{DVector, Quaternion, UnitQuaternion, Vector3};

/// RK4 integration of plant and controller together.
#[derive(Clone, Debug)]
pub struct ReferenceSimulator {
    controller: Controller,
    t: f64,
    q: DVector<f64>,
    qd: DVector<f64>,
    /// Constant external joint torque τ_ext (zero by default).
    pub tau_ext: DVector<f64>,
    /// The record of the state at the start of the last step (or of [`Self::observe`]).
    sample: Sample,
    initial_total_energy: Option<f64>,
    stage_q: DVector<f64>,
    stage_qd: DVector<f64>,
    stage_state: ControllerState,
    start_state: ControllerState,
    kq: [DVector<f64>; 4],
    kqd: [DVector<f64>; 4],
    kx: [DVector<f64>; 4],
    ks: [[f64; 2]; 4],
    /// Stage rates of the internal targets: position, orientation (quaternion), joints.
    kp: [Vector3<f64>; 4],
    kr: [Quaternion<f64>; 4],
    kn: [DVector<f64>; 4],
    /// Rates of the middle levels' internal states.
    kl: [DVector<f64>; 4],
    /// Stage torques applied to the plant, and the stage powers of the torque limits.
    kt: [DVector<f64>; 4],
    ksat: [f64; 4],
    /// The torque applied over the last step (its RK4 average) and the step, for the observer,
    /// and the dynamics at the step's start it reads.
    held: DVector<f64>,
    held_dt: f64,
    observer_data: Option<crate::model::Data>,
    /// The first stage of the first attempt of the current step (the record), its S_o, and the
    /// external work and unpaid energy of the current (sub)step.
    first: Diagnostics,
    first_pending: bool,
    start_energy: f64,
    step_work: f64,
    /// The (sub)step start of each refinement depth.
    saved: Vec<Saved>,
    /// Steps in which the tank flows had to be scaled to keep the tank in range.
    pub limited_steps: usize,
    /// Steps redone in halves because they made energy.
    pub refined_steps: usize,
    /// The energy debited from the tank for what a step of dt/64 still made \[J\].
    pub guard_debit: f64,
}

/// Bound on what one step may add to S_o beyond its external work and unpaid energy: this many
/// joules plus [`PASSIVITY_TOLERANCE_RELATIVE`] of |S_o| (rounding).
pub const PASSIVITY_TOLERANCE: f64 = 1e-12;
/// The relative part of that bound: this fraction of |S_o|.
pub const PASSIVITY_TOLERANCE_RELATIVE: f64 = 1e-13;
/// Refinement depth: a step that makes energy is halved down to dt/2⁶.
const MAX_DEPTH: usize = 6;

/// The integrated state at a (sub)step's start.
#[derive(Clone, Debug)]
struct Saved {
    t: f64,
    q: DVector<f64>,
    qd: DVector<f64>,
    state: ControllerState,
}

impl ReferenceSimulator {
    /// Starts at (q0, q̇0) with the controller's current state.
    pub fn new(controller: Controller, q0: &[f64], qd0: &[f64]) -> Result<Self, ControlError> {
        let n = controller.model().nq();
        for (what, v) in [("q0", q0), ("qd0", qd0)] {
            if v.len() != n {
                return Err(ControlError::Length {
                    what,
                    expected: n,
                    got: v.len(),
                });
            }
        }
        crate::control::check_measured_state(controller.model(), q0, qd0)?;
        let z = || DVector::zeros(n);
        let stage_state = controller.state().clone();
        let start_state = controller.state().clone();
        Ok(Self {
            t: 0.0,
            q: DVector::from_column_slice(q0),
            qd: DVector::from_column_slice(qd0),
            tau_ext: z(),
            sample: Sample::zeros(n),
            initial_total_energy: None,
            stage_q: z(),
            stage_qd: z(),
            stage_state,
            start_state,
            kq: [z(), z(), z(), z()],
            kqd: [z(), z(), z(), z()],
            kx: [z(), z(), z(), z()],
            ks: [[0.0; 2]; 4],
            kp: [Vector3::zeros(); 4],
            kr: [Quaternion::new(0.0, 0.0, 0.0, 0.0); 4],
            kn: [z(), z(), z(), z()],
            kl: std::array::from_fn(|_| DVector::zeros(controller.state().level_state.len())),
            kt: [z(), z(), z(), z()],
            ksat: [0.0; 4],
            held: controller.state().applied_torque.clone(),
            held_dt: 0.0,
            observer_data: controller
                .params()
                .observer_gain
                .map(|_| crate::model::Data::new(controller.model())),
            first: Diagnostics::zeros(n),
            first_pending: false,
            start_energy: 0.0,
            step_work: 0.0,
            saved: (0..=MAX_DEPTH)
                .map(|_| Saved {
                    t: 0.0,
                    q: z(),
                    qd: z(),
                    state: controller.state().clone(),
                })
                .collect(),
            limited_steps: 0,
            refined_steps: 0,
            guard_debit: 0.0,
            controller,
        })
    }

    /// The controller inside the simulator.
    pub fn controller(&self) -> &Controller {
        &self.controller
    }
    /// Simulated time \[s\].
    pub fn t(&self) -> f64 {
        self.t
    }
    /// Joint positions [rad, m].
    pub fn q(&self) -> &DVector<f64> {
        &self.q
    }
    /// Joint velocities [rad/s, m/s].
    pub fn qd(&self) -> &DVector<f64> {
        &self.qd
    }

    /// Evaluates controller and plant at the current state without stepping (for the last
    /// sample of a run).
    pub fn observe(&mut self) -> Result<&Sample, ControlError> {
        // `tau_ext` is the app's to set: held to the bounds a step holds it to.
        crate::control::check_external_torque(self.q.len(), self.tau_ext.as_slice())?;
        self.start_state.copy_from(self.controller.state());
        let d = self
            .controller
            .evaluate_stage(self.t, self.q.as_slice(), self.qd.as_slice(), &self.start_state, FlowScales::ONE)?;
        self.sample.control.copy_from(d);
        self.book_sample();
        Ok(&self.sample)
    }

    /// The record of the state at the start of the last step.
    pub fn sample(&self) -> &Sample {
        &self.sample
    }

    /// q, q̇ of the record and its ledger: `S_o − S_o(0)`, no external work.
    fn book_sample(&mut self) {
        self.sample.q.copy_from(&self.q);
        self.sample.qd.copy_from(&self.qd);
        self.sample.tau_ext.copy_from(&self.tau_ext);
        let s0 = *self.initial_total_energy.get_or_insert(self.sample.control.total_energy);
        self.sample.ledger.energy_residual = self.sample.control.total_energy - s0;
    }

    fn rk4(&mut self, dt: f64, scales: FlowScales) -> Result<(), ControlError> {
        const C: [f64; 4] = [0.0, 0.5, 0.5, 1.0];
        self.start_state.copy_from(self.controller.state());
        for s in 0..4 {
            // Stage state y + c_s dt k_{s−1}.
            self.stage_q.copy_from(&self.q);
            self.stage_qd.copy_from(&self.qd);
            self.stage_state.copy_from(&self.start_state);
            if s > 0 {
                let h = C[s] * dt;
                self.stage_q.axpy(h, &self.kq[s - 1], 1.0);
                self.stage_qd.axpy(h, &self.kqd[s - 1], 1.0);
                self.stage_state.null_state.axpy(h, &self.kx[s - 1], 1.0);
                for i in 0..2 {
                    self.stage_state.tank.energy[i] += h * self.ks[s - 1][i];
                }
                self.stage_state.primary_target += self.kp[s - 1] * h;
                self.stage_state.primary_orientation += self.kr[s - 1] * h;
                self.stage_state.null_target.axpy(h, &self.kn[s - 1], 1.0);
                self.stage_state.level_state.axpy(h, &self.kl[s - 1], 1.0);
            }
            let t = self.t + C[s] * dt;
            let d = self
                .controller
                .evaluate_stage(t, self.stage_q.as_slice(), self.stage_qd.as_slice(), &self.stage_state, scales)?;
            self.kx[s].copy_from(&d.null_state_rate);
            self.ks[s] = d.tank_rate;
            self.kp[s] = d.target_rate;
            self.kr[s] = d.target_quaternion_rate;
            self.kn[s].copy_from(&d.null_target_rate);
            self.kl[s].copy_from(&d.level_state_rate);
            self.kt[s].copy_from(&d.torque);
            self.ksat[s] = d.saturation_power;
            if s == 0 {
                self.start_energy = d.total_energy;
                if self.first_pending {
                    self.first.copy_from(d);
                }
            }
            self.kq[s].copy_from(&self.stage_qd);
            self.controller
                .plant_acceleration(Some(self.tau_ext.as_slice()), &mut self.kqd[s])?;
        }
        Ok(())
    }

    fn tank_after(&self, dt: f64, i: usize) -> f64 {
        let k = &self.ks;
        self.controller.state().tank.energy[i] + dt / 6.0 * rk4_sum([k[0][i], k[1][i], k[2][i], k[3][i]])
    }

    /// One RK4 step of length `dt`; returns the record of the state at the step's start. If the
    /// step would take a tank out of `[S_min, S_max]`, the offending flows are scaled down for
    /// this step (bisection; scale 0 always succeeds, because with no outflow — or no inflow —
    /// the tank cannot cross the bound). A step that makes energy is refined (see the module).
    /// On `Err` nothing changes.
    pub fn step(&mut self, dt: f64) -> Result<&Sample, ControlError> {
        if !(dt.is_finite() && dt > 0.0 && dt <= crate::limits::MAX_CONTROL_DT) {
            return Err(ControlError::TimeStep { dt });
        }
        self.controller.params().validate_against_dt(dt)?;
        let t0 = self.t;
        self.save(0);
        self.controller.set_window_dt(dt);
        self.observe_external_torque();
        self.first_pending = true;
        self.held.fill(0.0);
        let result = if self.controller.passive_by_design() {
            self.checked_step(dt, 0)
        } else {
            self.advance(dt)
        };
        if let Err(e) = result {
            self.restore(0);
            return Err(e);
        }
        // The record is the state at the step's start (stage 0 of the first attempt).
        self.finish_step(t0, dt);
        Ok(&self.sample)
    }

    /// The controller's momentum observer at the step's start, on the torque held over the
    /// last step (the RK4 average of its stage torques, which integrates as the plant saw it to
    /// the method's order); the step's first stage records the estimate.
    fn observe_external_torque(&mut self) {
        let Some(data) = self.observer_data.as_mut() else { return };
        crate::model::dynamics::compute_all_terms(self.controller.model(), data, self.q.as_slice(), self.qd.as_slice());
        self.controller
            .observe_external_torque(data, self.qd.as_slice(), &self.held, self.held_dt);
    }

    /// Books the record of the step that started at `t0` and took `dt`.
    fn finish_step(&mut self, t0: f64, dt: f64) {
        self.sample.control.copy_from(&self.first);
        self.sample.q.copy_from(&self.saved[0].q);
        self.sample.qd.copy_from(&self.saved[0].qd);
        self.sample.tau_ext.copy_from(&self.tau_ext);
        let s0 = *self.initial_total_energy.get_or_insert(self.sample.control.total_energy);
        self.sample.ledger.energy_residual = self.sample.control.total_energy - s0;
        self.controller.state_mut().applied_torque.copy_from(&self.sample.control.torque);
        self.held /= dt;
        self.held_dt = dt;
        self.t = t0 + dt;
    }

    /// One attempt at a (sub)step of `h`: RK4, the tank scaling, the commit.
    fn advance(&mut self, h: f64) -> Result<(), ControlError> {
        let tp = self.controller.tank_params().clone();
        let count = if tp.enabled { tp.count() } else { 0 };
        self.rk4(h, FlowScales::ONE)?;
        // Which bound each tank would cross at unit scales: −1 below S_min, +1 above S_max.
        let mut crossing = [0i8; 2];
        for (i, c) in crossing.iter_mut().enumerate().take(count) {
            let e = self.tank_after(h, i);
            *c = if e < tp.s_min {
                -1
            } else if e > tp.s_max {
                1
            } else {
                0
            };
        }
        if crossing.iter().any(|&c| c != 0) {
            self.limited_steps += 1;
            let scales_for = |s: f64| {
                let mut sc = FlowScales::ONE;
                for i in 0..2 {
                    match crossing[i] {
                        -1 => sc.drain[i] = s,
                        1 => sc.fill[i] = s,
                        _ => {}
                    }
                }
                sc
            };
            let in_range = |sim: &Self| (0..count).all(|i| (tp.s_min..=tp.s_max).contains(&sim.tank_after(h, i)));
            // The largest scale in [0, 1] that keeps every tank in range (to 2⁻³⁰).
            let (mut lo, mut hi) = (0.0, 1.0);
            for _ in 0..30 {
                let mid = 0.5 * (lo + hi);
                self.rk4(h, scales_for(mid))?;
                if in_range(self) { lo = mid } else { hi = mid }
            }
            self.rk4(h, scales_for(lo))?;
        }
        self.commit(h, count, &tp);
        // The record is stage 0 of the last pass of the first attempt.
        self.first_pending = false;
        Ok(())
    }

    /// [`Self::advance`], redone in halves while it makes energy (see the module).
    fn checked_step(&mut self, h: f64, depth: usize) -> Result<(), ControlError> {
        self.save(depth);
        let unpaid0 = self.controller.state().unpaid_energy;
        self.advance(h)?;
        let start = self.start_energy;
        let excess = self.end_energy()? - start - self.step_work - (self.controller.state().unpaid_energy - unpaid0);
        if excess <= PASSIVITY_TOLERANCE + PASSIVITY_TOLERANCE_RELATIVE * start.abs() {
            return Ok(());
        }
        if depth == MAX_DEPTH {
            self.debit(excess);
            return Ok(());
        }
        if depth == 0 {
            self.refined_steps += 1;
        }
        self.restore(depth);
        self.held_remove_last(h);
        self.checked_step(0.5 * h, depth + 1)?;
        self.checked_step(0.5 * h, depth + 1)
    }

    /// S_o at the current (end) state: the storage alone where the controller can give it
    /// (the same bits as a whole evaluation, a fifth of the RK4 step's time saved), else an
    /// evaluation.
    fn end_energy(&mut self) -> Result<f64, ControlError> {
        self.stage_state.copy_from(self.controller.state());
        let (q, qd) = (self.q.as_slice(), self.qd.as_slice());
        if let Some(e) = self.controller.stored_energy_at(q, qd, &self.stage_state) {
            return Ok(e);
        }
        let d = self
            .controller
            .evaluate(self.t, self.q.as_slice(), self.qd.as_slice(), &self.stage_state, FlowScales::ONE)?;
        Ok(d.total_energy)
    }

    /// Debits what a finest step still made from the tanks (the null-space level's first, never
    /// below S_min); the rest is unpaid.
    fn debit(&mut self, excess: f64) {
        let tp = self.controller.tank_params().clone();
        let st = self.controller.state_mut();
        let owed = st.tank.debit(&tp, excess);
        st.unpaid_energy += owed;
        self.guard_debit += excess - owed;
    }

    fn save(&mut self, depth: usize) {
        let s = &mut self.saved[depth];
        s.t = self.t;
        s.q.copy_from(&self.q);
        s.qd.copy_from(&self.qd);
        s.state.copy_from(self.controller.state());
    }

    fn restore(&mut self, depth: usize) {
        let s = &self.saved[depth];
        self.t = s.t;
        self.q.copy_from(&s.q);
        self.qd.copy_from(&s.qd);
        self.controller.state_mut().copy_from(&s.state);
    }

    /// Takes back the held-torque share of a (sub)step of `h` that is redone.
    fn held_remove_last(&mut self, h: f64) {
        for (s, w) in RK4_WEIGHTS.into_iter().enumerate() {
            self.held.axpy(-h * w / 6.0, &self.kt[s], 1.0);
        }
    }

    /// y ← y + dt/6 (k1 + 2k2 + 2k3 + k4); the tanks land in range up to rounding, which the
    /// clamp removes.
    fn commit(&mut self, dt: f64, count: usize, tp: &crate::control::TankParams) {
        let w = RK4_WEIGHTS;
        self.step_work = 0.0;
        for s in 0..4 {
            let h = dt / 6.0 * w[s];
            self.step_work += h * self.kq[s].dot(&self.tau_ext);
            self.q.axpy(h, &self.kq[s], 1.0);
            self.qd.axpy(h, &self.kqd[s], 1.0);
            let st = self.controller.state_mut();
            st.null_state.axpy(h, &self.kx[s], 1.0);
            st.primary_target += self.kp[s] * h;
            st.primary_orientation += self.kr[s] * h;
            st.null_target.axpy(h, &self.kn[s], 1.0);
            st.level_state.axpy(h, &self.kl[s], 1.0);
            self.held.axpy(h, &self.kt[s], 1.0);
        }
        let st = self.controller.state_mut();
        st.primary_orientation = *UnitQuaternion::from_quaternion(st.primary_orientation).quaternion();
        st.saturation_energy += dt / 6.0 * rk4_sum(self.ksat);
        self.controller.normalise_level_orientations();
        let settles = self.controller.settles_saturation();
        for i in 0..count {
            let e = self.tank_after(dt, i);
            // A settlement the tank cannot pay even with every valve closed (the limits' flow
            // cannot be refused) is unpaid energy.
            if settles && e < tp.s_min {
                self.controller.state_mut().unpaid_energy += tp.s_min - e;
            }
            self.controller.state_mut().tank.energy[i] = e.clamp(tp.s_min, tp.s_max);
        }
        self.t += dt;
    }
}

/// The classical RK4 weights of the four stages (divided by 6).
const RK4_WEIGHTS: [f64; 4] = [1.0, 2.0, 2.0, 1.0];

/// `k₁ + 2k₂ + 2k₃ + k₄` of scalar stage rates (in this order, so that the sum rounds as written).
fn rk4_sum(k: [f64; 4]) -> f64 {
    k[0] + 2.0 * k[1] + 2.0 * k[2] + k[3]
}

#[cfg(test)]
mod tests {
    use crate::Scene;
    use crate::control::FlowScales;

    /// The end-of-step storage without the law is the evaluation's S_o to the bit, along the
    /// runs of a 4R and a Panda scene (the controller's own state and a perturbed one).
    #[test]
    fn stored_energy_is_the_evaluations_to_the_bit() {
        for scene in ["paper_experiment_2.ron", "panda_variable_stiffness.ron", "paper_experiment_1.ron"] {
            let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(scene);
            let loaded = Scene::load(path).unwrap();
            for v in &loaded.variants {
                let c = crate::Controller::new(loaded.model.clone(), v.params.clone(), &loaded.q0).unwrap();
                let mut sim = super::ReferenceSimulator::new(c, &loaded.q0, &loaded.qd0).unwrap();
                let mut checked = 0;
                for k in 0..400 {
                    sim.step(1e-3).unwrap();
                    if k % 40 != 0 {
                        continue;
                    }
                    let (q, qd) = (sim.q().as_slice().to_vec(), sim.qd().as_slice().to_vec());
                    let mut st = sim.controller().state().clone();
                    st.null_state.iter_mut().for_each(|x| *x += 0.01);
                    let mut c = sim.controller().clone();
                    let Some(fast) = c.stored_energy_at(&q, &qd, &st) else { continue };
                    let full = c.evaluate(sim.t(), &q, &qd, &st, FlowScales::ONE).unwrap().total_energy;
                    assert_eq!(fast.to_bits(), full.to_bits(), "{scene}/{}: {fast} against {full}", v.name);
                    checked += 1;
                }
                assert!(checked > 0, "{scene}/{}: the storage path never applied", v.name);
            }
        }
    }
}
