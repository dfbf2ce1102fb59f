//! The controller's state, the part of it that outlives an evaluation, and the per-step scales of
//! the tank flows.

use super::tank::EnergyTank;
use nalgebra::{DVector, Quaternion, Vector3};

/// The controller's own state: the null-space task state x̂₂, the tank energies, the internal
/// targets of both levels, and the running total of the energy the tank could not pay.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerState {
    /// x̂₂, initialised to x₂(0) = q(0).
    pub null_state: DVector<f64>,
    /// The tank energies S_t.
    pub tank: EnergyTank,
    /// Σ of the energy owed to the tank that it could not pay \[J\].
    pub unpaid_energy: f64,
    /// The internal primary target position p̂ (world) \[m\].
    pub primary_target: Vector3<f64>,
    /// The internal primary target orientation R̂ (a unit quaternion; a reference engine's
    /// intermediate stages may hold one that is not quite unit).
    pub primary_orientation: Quaternion<f64>,
    /// The internal null-space target x̂₂d.
    pub null_target: DVector<f64>,
    /// The torque applied over the last period, τ_a⁻ (the centre of the rate limit's window;
    /// `g(q₀)` before the first period).
    pub applied_torque: DVector<f64>,
    /// Σ of the energy the torque limits moved, `∫ q̇ᵀ(τ_a − τ_law) dt` \[J\] (settled through the
    /// tank when the limits' `settle` is on).
    pub saturation_energy: f64,
    /// The middle levels' internal states x̂_i (`hierarchy.md`): per level its positions, then
    /// its orientation R̂_i as a quaternion (w, i, j, k); empty with the paper's two levels.
    pub level_state: DVector<f64>,
}

impl ControllerState {
    /// Copies another state; without allocating when both have the same layout (a state of
    /// another robot or another number of levels takes the other's layout, which allocates).
    pub fn copy_from(&mut self, other: &ControllerState) {
        let same = self.null_state.len() == other.null_state.len()
            && self.null_target.len() == other.null_target.len()
            && self.applied_torque.len() == other.applied_torque.len()
            && self.level_state.len() == other.level_state.len();
        if !same {
            self.clone_from(other);
            return;
        }
        self.null_state.as_mut_slice().copy_from_slice(other.null_state.as_slice());
        self.tank = other.tank;
        self.unpaid_energy = other.unpaid_energy;
        self.primary_target = other.primary_target;
        self.primary_orientation = other.primary_orientation;
        self.null_target.as_mut_slice().copy_from_slice(other.null_target.as_slice());
        self.applied_torque.as_mut_slice().copy_from_slice(other.applied_torque.as_slice());
        self.saturation_energy = other.saturation_energy;
        self.level_state.as_mut_slice().copy_from_slice(other.level_state.as_slice());
    }

    pub(crate) fn first_non_finite(&self) -> Option<&'static str> {
        use crate::model::linalg::finite;
        let target = self.primary_target.as_slice();
        if finite(self.null_state.as_slice())
            & finite(&self.tank.energy)
            & self.unpaid_energy.is_finite()
            & finite(target)
            & finite(self.primary_orientation.coords.as_slice())
            & finite(self.null_target.as_slice())
            & finite(self.applied_torque.as_slice())
            & self.saturation_energy.is_finite()
            & finite(self.level_state.as_slice())
            && self.primary_orientation.norm() > 1e-6
        {
            return None;
        }
        if !self.null_state.iter().all(|x| x.is_finite()) {
            Some("null-space state x̂₂")
        } else if !self.tank.energy.iter().all(|x| x.is_finite()) {
            Some("tank energy")
        } else if !self.unpaid_energy.is_finite() {
            Some("unpaid energy")
        } else if !(self
            .primary_target
            .iter()
            .chain(self.primary_orientation.coords.iter())
            .all(|x| x.is_finite())
            && self.primary_orientation.norm() > 1e-6)
        {
            Some("internal primary target")
        } else if !self.null_target.iter().all(|x| x.is_finite()) {
            Some("internal null-space target")
        } else if !(self.applied_torque.iter().all(|x| x.is_finite()) && self.saturation_energy.is_finite()) {
            Some("applied torque")
        } else if !self.level_state.iter().all(|x| x.is_finite()) {
            Some("middle levels' internal states")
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
    /// Multiplier ∈ [0, 1] of the energy stored from the inflows of each tank.
    pub fill: [f64; 2],
    /// Multiplier ∈ [0, 1] of the valves of the outflows of each tank.
    pub drain: [f64; 2],
}

impl FlowScales {
    /// No scaling: every multiplier 1.
    pub const ONE: FlowScales = FlowScales {
        fill: [1.0; 2],
        drain: [1.0; 2],
    };
}
