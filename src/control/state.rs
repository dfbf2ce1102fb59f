//! The controller's state, the part of it that outlives an evaluation, and the per-step scales of
//! the tank flows.

use super::tank::EnergyTank;
use nalgebra::DVector;

/// The controller's own state: the null-space task state x̂₂, the tank energies, and the running
/// total of the energy the tank could not pay.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerState {
    /// x̂₂, initialised to x₂(0) = q(0).
    pub null_state: DVector<f64>,
    pub tank: EnergyTank,
    /// Σ of the energy owed to the tank that it could not pay [J].
    pub unpaid_energy: f64,
}

impl ControllerState {
    /// Copies another state without allocating.
    pub fn copy_from(&mut self, other: &ControllerState) {
        self.null_state.copy_from(&other.null_state);
        self.tank = other.tank;
        self.unpaid_energy = other.unpaid_energy;
    }

    pub(crate) fn first_non_finite(&self) -> Option<&'static str> {
        if !self.null_state.iter().all(|x| x.is_finite()) {
            Some("null-space state x̂₂")
        } else if !self.tank.energy.iter().all(|x| x.is_finite()) {
            Some("tank energy")
        } else if !self.unpaid_energy.is_finite() {
            Some("unpaid energy")
        } else {
            None
        }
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
