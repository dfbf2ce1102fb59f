//! The reference engine: classical RK4 on the model's own dynamics with the controller inside
//! every stage. The ODE state is (q, q̇, x̂₂, S_t), so the only error is integration error;
//! passivity is checked against it to integration precision. There is no external work
//! (`W_ext = 0`): the ledger's residual is `S_o(t) − S_o(0)` and the engine's part is zero.

use super::Sample;
use crate::control::{ControlError, Controller, ControllerState, FlowScales};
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
    /// Steps in which the tank flows had to be scaled to keep the tank in range.
    pub limited_steps: usize,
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
            limited_steps: 0,
            controller,
        })
    }

    pub fn controller(&self) -> &Controller {
        &self.controller
    }
    /// Simulated time [s].
    pub fn t(&self) -> f64 {
        self.t
    }
    pub fn q(&self) -> &DVector<f64> {
        &self.q
    }
    pub fn qd(&self) -> &DVector<f64> {
        &self.qd
    }

    /// Evaluates controller and plant at the current state without stepping (for the last
    /// sample of a run).
    pub fn observe(&mut self) -> Result<&Sample, ControlError> {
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
            if s == 0 {
                self.sample.control.copy_from(d);
            }
            self.kq[s].copy_from(&self.stage_qd);
            self.controller.plant_acceleration(Some(self.tau_ext.as_slice()), &mut self.kqd[s]);
        }
        Ok(())
    }

    fn tank_after(&self, dt: f64, i: usize) -> f64 {
        let k = &self.ks;
        self.controller.state().tank.energy[i] + dt / 6.0 * (k[0][i] + 2.0 * k[1][i] + 2.0 * k[2][i] + k[3][i])
    }

    /// One RK4 step of length `dt`; returns the record of the state at the step's start. If the
    /// step would take a tank out of `[S_min, S_max]`, the offending flows are scaled down for
    /// this step (bisection; scale 0 always succeeds, because with no outflow — or no inflow —
    /// the tank cannot cross the bound). On `Err` nothing changes.
    pub fn step(&mut self, dt: f64) -> Result<&Sample, ControlError> {
        if !(dt.is_finite() && dt > 0.0 && dt <= crate::limits::MAX_CONTROL_DT) {
            return Err(ControlError::TimeStep { dt });
        }
        let tp = self.controller.tank_params().clone();
        let count = if tp.enabled { tp.count() } else { 0 };
        self.rk4(dt, FlowScales::ONE)?;
        // Which bound each tank would cross at unit scales: −1 below S_min, +1 above S_max.
        let mut crossing = [0i8; 2];
        for (i, c) in crossing.iter_mut().enumerate().take(count) {
            let e = self.tank_after(dt, i);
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
            let in_range = |sim: &Self| (0..count).all(|i| (tp.s_min..=tp.s_max).contains(&sim.tank_after(dt, i)));
            // The largest scale in [0, 1] that keeps every tank in range (to 2⁻³⁰).
            let (mut lo, mut hi) = (0.0, 1.0);
            for _ in 0..30 {
                let mid = 0.5 * (lo + hi);
                self.rk4(dt, scales_for(mid))?;
                if in_range(self) { lo = mid } else { hi = mid }
            }
            self.rk4(dt, scales_for(lo))?;
        }
        // The record is the state at the step's start (stage 0 of the last pass).
        self.book_sample();
        self.commit(dt, count, &tp);
        Ok(&self.sample)
    }

    /// y ← y + dt/6 (k1 + 2k2 + 2k3 + k4); the tanks land in range up to rounding, which the
    /// clamp removes.
    fn commit(&mut self, dt: f64, count: usize, tp: &crate::control::TankParams) {
        let w = [1.0, 2.0, 2.0, 1.0];
        for s in 0..4 {
            let h = dt / 6.0 * w[s];
            self.q.axpy(h, &self.kq[s], 1.0);
            self.qd.axpy(h, &self.kqd[s], 1.0);
            let st = self.controller.state_mut();
            st.null_state.axpy(h, &self.kx[s], 1.0);
            st.primary_target += self.kp[s] * h;
            st.primary_orientation += self.kr[s] * h;
            st.null_target.axpy(h, &self.kn[s], 1.0);
        }
        let st = self.controller.state_mut();
        st.primary_orientation = *UnitQuaternion::from_quaternion(st.primary_orientation).quaternion();
        for i in 0..count {
            let e = self.tank_after(dt, i);
            self.controller.state_mut().tank.energy[i] = e.clamp(tp.s_min, tp.s_max);
        }
        self.t += dt;
    }
}
