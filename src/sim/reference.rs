//! The reference simulator: classical RK4 on the model's own dynamics with the controller
//! inside every stage. The ODE state is (q, q̇, x̂₂, S_t), so the only error is integration
//! error; passivity is checked against it to integration precision.

use crate::control::{ControlError, Controller, ControllerState, Diagnostics, FlowScales};
use nalgebra::DVector;

/// RK4 integration of plant and controller together.
#[derive(Clone, Debug)]
pub struct ReferenceSimulator {
    pub controller: Controller,
    pub t: f64,
    pub q: DVector<f64>,
    pub qd: DVector<f64>,
    /// Constant external joint torque τ_ext (zero by default).
    pub tau_ext: DVector<f64>,
    /// The record of the state at the start of the last step (time `t − dt`).
    record: Diagnostics,
    stage_q: DVector<f64>,
    stage_qd: DVector<f64>,
    stage_state: ControllerState,
    start_state: ControllerState,
    kq: [DVector<f64>; 4],
    kqd: [DVector<f64>; 4],
    kx: [DVector<f64>; 4],
    ks: [[f64; 2]; 4],
    /// Steps in which the tank flows had to be scaled to keep the tank in range.
    pub limited_steps: usize,
}

impl ReferenceSimulator {
    /// Starts at (q0, q̇0) with the controller's current state.
    pub fn new(controller: Controller, q0: &[f64], qd0: &[f64]) -> Result<Self, ControlError> {
        let model = controller.model().clone();
        model.check_vector("q0", q0)?;
        model.check_vector("qd0", qd0)?;
        let n = model.nq();
        let z = || DVector::zeros(n);
        let stage_state = controller.state.clone();
        let start_state = controller.state.clone();
        Ok(Self {
            t: 0.0,
            q: DVector::from_column_slice(q0),
            qd: DVector::from_column_slice(qd0),
            tau_ext: z(),
            record: Diagnostics::zeros(n),
            stage_q: z(),
            stage_qd: z(),
            stage_state,
            start_state,
            kq: [z(), z(), z(), z()],
            kqd: [z(), z(), z(), z()],
            kx: [z(), z(), z(), z()],
            ks: [[0.0; 2]; 4],
            limited_steps: 0,
            controller,
        })
    }

    /// Evaluates controller and plant at the current state without stepping (for the first
    /// log row, or the last).
    pub fn observe(&mut self) -> Result<&Diagnostics, ControlError> {
        self.start_state.copy_from(&self.controller.state);
        self.controller
            .evaluate(self.t, self.q.as_slice(), self.qd.as_slice(), &self.start_state, FlowScales::ONE)?;
        self.record.copy_from(self.controller.diagnostics());
        Ok(&self.record)
    }

    /// The record of the state at the start of the last step.
    pub fn record(&self) -> &Diagnostics {
        &self.record
    }

    fn rk4(&mut self, dt: f64, scales: FlowScales) -> Result<(), ControlError> {
        const C: [f64; 4] = [0.0, 0.5, 0.5, 1.0];
        self.start_state.copy_from(&self.controller.state);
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
            }
            let t = self.t + C[s] * dt;
            let d = self
                .controller
                .evaluate(t, self.stage_q.as_slice(), self.stage_qd.as_slice(), &self.stage_state, scales)?;
            self.kx[s].copy_from(&d.null_state_rate);
            self.ks[s] = d.tank_rate;
            if s == 0 {
                self.record.copy_from(d);
            }
            self.kq[s].copy_from(&self.stage_qd);
            let qdd = self.controller.plant_acceleration(Some(self.tau_ext.as_slice()));
            self.kqd[s].copy_from(qdd);
        }
        Ok(())
    }

    fn tank_after(&self, dt: f64, i: usize) -> f64 {
        let k = &self.ks;
        self.controller.state.tank.energy[i] + dt / 6.0 * (k[0][i] + 2.0 * k[1][i] + 2.0 * k[2][i] + k[3][i])
    }

    /// One RK4 step of length `dt`. If the step would take a tank out of `[S_min, S_max]`, the
    /// offending flows are scaled down for this step (bisection; scale 0 always succeeds,
    /// because with no outflow — or no inflow — the tank cannot cross the bound).
    pub fn step(&mut self, dt: f64) -> Result<&Diagnostics, ControlError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ControlError::TimeStep(dt));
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
        // Commit y + dt/6 (k1 + 2k2 + 2k3 + k4).
        let w = [1.0, 2.0, 2.0, 1.0];
        for s in 0..4 {
            let h = dt / 6.0 * w[s];
            self.q.axpy(h, &self.kq[s], 1.0);
            self.qd.axpy(h, &self.kqd[s], 1.0);
            self.controller.state.null_state.axpy(h, &self.kx[s], 1.0);
        }
        for i in 0..count {
            let e = self.tank_after(dt, i);
            self.controller.state.tank.energy[i] = e.clamp(tp.s_min, tp.s_max);
        }
        self.t += dt;
        Ok(&self.record)
    }
}
