//! The energy tank: it stores the energy the dampers dissipate and pays for every non-passive
//! action of the controller, so the controlled robot stays passive.
//!
//! `dS_t/dt = β₁ ẋ₁ᵀD₁ẋ₁ + β₂ v₂ᵀD₂v₂ + σ ẋ₁ᵀK₁d x̃₁ + γ v₂ᵀK₂d x̃₂ − νᵀK₂c x̃₂`, with valves
//! `σ, γ, α = valve(S_t)` closing smoothly as `S_t` approaches `S_min`, and refill factors
//! `β_i = κ_i` below `S_max`, 0 above (see `docs` of the crate and `controller.md`).

use serde::{Deserialize, Serialize};

/// One tank shared by both levels (the default), or one per level (no energy exchange across
/// levels: level 1 pays the primary stiffness variation, level 2 the null-space stiffness
/// variation and the projection).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum TankLayout {
    /// One tank for both levels.
    #[default]
    Shared,
    /// One tank per level.
    PerLevel,
}

/// What the controller gives up as the tank runs low.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
pub enum EmptyTank {
    /// The paper's behaviour: every valve (σ, γ, α, and the moving targets' α₁, α₂) closes over
    /// the band above S_min — x̂₂ departs from x₂ and the stiffness falls back to its constant
    /// part together, at the last moment.
    #[default]
    CloseValves,
    /// The stiffness valves σ, γ close first and smoothly, over `width` J above the band
    /// (a raised cosine on [S_min + band, S_min + band + width]): the variable stiffness is
    /// scaled down gradually while the tank still has energy, and the band's energy is kept for
    /// the projection (α) and the moving targets.
    Taper {
        /// Width of the stiffness valves' raised cosine above the band \[J\] (> 0).
        width: f64,
    },
}

/// Parameters of the energy tank.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TankParams {
    /// With `false` the tank is off: σ = γ = α = 1 and the tank is not integrated (case 1a).
    #[serde(default = "yes")]
    pub enabled: bool,
    /// One shared tank or one per level.
    #[serde(default)]
    pub layout: TankLayout,
    /// The tank never goes below this energy \[J\] (> 0).
    pub s_min: f64,
    /// Width of the valves' raised-cosine band above `s_min` \[J\].
    pub band: f64,
    /// Refills stop at this energy \[J\].
    pub s_max: f64,
    /// Initial energy \[J\] (of each tank with `PerLevel`).
    pub initial: f64,
    /// Refill factors κ₁, κ₂ ∈ [0, 1]: the share of the damper dissipation returned to the tank.
    pub kappa: [f64; 2],
    /// With `false`, the stiffness variations are not routed through the tank (σ = γ = 1, not
    /// debited): only the projection is paid for (case 2a).
    #[serde(default = "yes")]
    pub route_stiffness: bool,
    /// Sampled controller (`Controller::step`) only: debit from the tank the energy the held
    /// torque delivered over the last period beyond what the controller's storage gave up
    /// (the zero-order hold and the plant's integrator make it), so that the sampled
    /// controller is passive with respect to the work it actually did.
    #[serde(default = "yes")]
    pub debit_sampling: bool,
    /// What is given up first as the tank runs low.
    #[serde(default)]
    pub empty: EmptyTank,
}

fn yes() -> bool {
    true
}

impl Default for TankParams {
    fn default() -> Self {
        Self {
            enabled: true,
            layout: TankLayout::Shared,
            s_min: 0.1,
            band: 0.4,
            s_max: 40.0,
            initial: 20.0,
            kappa: [0.8, 0.8],
            route_stiffness: true,
            debit_sampling: true,
            empty: EmptyTank::CloseValves,
        }
    }
}

/// 0 at `x ≤ start`, 1 at `x ≥ start + width`, and the raised cosine
/// `½(1 − cos(π (x − start)/width))` between (continuously differentiable): the valves' shape.
fn raised_cosine_step(x: f64, start: f64, width: f64) -> f64 {
    if x <= start {
        0.0
    } else if x >= start + width {
        1.0
    } else {
        0.5 * (1.0 - (std::f64::consts::PI * (x - start) / width).cos())
    }
}

impl TankParams {
    /// The valve `valve(S)`: 0 at `S ≤ S_min`, 1 at `S ≥ S_min + band`, a raised cosine between
    /// (continuously differentiable).
    pub fn valve(&self, s: f64) -> f64 {
        raised_cosine_step(s, self.s_min, self.band)
    }

    /// The valve of the stiffness variations (σ, γ before the step scaling): [`Self::valve`],
    /// or with [`EmptyTank::Taper`] the raised cosine over `width` J above the band.
    pub fn stiffness_valve(&self, s: f64) -> f64 {
        match self.empty {
            EmptyTank::CloseValves => self.valve(s),
            EmptyTank::Taper { width } => raised_cosine_step(s, self.s_min + self.band, width),
        }
    }

    /// Refill factor `β_i`: κ_i below `S_max`, 0 at or above.
    pub(crate) fn beta(&self, level: usize, s: f64) -> f64 {
        if s < self.s_max { self.kappa[level] } else { 0.0 }
    }

    /// Number of tanks (1 shared or 2 per level).
    pub fn count(&self) -> usize {
        match self.layout {
            TankLayout::Shared => 1,
            TankLayout::PerLevel => 2,
        }
    }

    /// Index of the tank that level `level` (0 primary, 1 null space) uses.
    pub(crate) fn tank_of(&self, level: usize) -> usize {
        match self.layout {
            TankLayout::Shared => 0,
            TankLayout::PerLevel => level,
        }
    }

    /// Checks the numbers: `s_min > 0`, `band > 0`, `s_max > s_min + band`,
    /// `s_min ≤ initial ≤ s_max`, κ ∈ [0, 1], energies within [`crate::limits::MAX_ENERGY`].
    pub fn validate(&self) -> Result<(), crate::error::FieldError> {
        let bad = |field: &str, reason: String| crate::error::FieldError::new(field, reason);
        for (f, x) in [
            ("s_min", self.s_min),
            ("band", self.band),
            ("s_max", self.s_max),
            ("initial", self.initial),
        ] {
            if !(x.is_finite() && x.abs() <= crate::limits::MAX_ENERGY) {
                return Err(bad(
                    f,
                    format!("{x} is not a finite energy within ±{:e} J", crate::limits::MAX_ENERGY),
                ));
            }
        }
        if self.s_min <= 0.0 {
            return Err(bad(
                "s_min",
                format!("{} must be > 0 (the tank state would be singular)", self.s_min),
            ));
        }
        if self.band <= 0.0 {
            return Err(bad("band", format!("{} must be > 0", self.band)));
        }
        if self.s_max <= self.s_min + self.band {
            return Err(bad(
                "s_max",
                format!("{} must be above s_min + band = {}", self.s_max, self.s_min + self.band),
            ));
        }
        if self.initial < self.s_min {
            return Err(bad("initial", format!("{} J is below s_min = {} J", self.initial, self.s_min)));
        }
        if self.initial > self.s_max {
            return Err(bad("initial", format!("{} J is above s_max = {} J", self.initial, self.s_max)));
        }
        for k in self.kappa {
            if !(0.0..=1.0).contains(&k) {
                return Err(bad("kappa", format!("{k} is not in [0, 1]")));
            }
        }
        if let EmptyTank::Taper { width } = self.empty {
            if !(width.is_finite() && width > 0.0) {
                return Err(bad(
                    "empty.width",
                    format!("{} must be a finite energy > 0 J", crate::text::num(width)),
                ));
            }
            if self.s_min + self.band + width >= self.s_max {
                return Err(bad(
                    "empty.width",
                    format!(
                        "s_min + band + width = {} J must stay below s_max = {} J",
                        self.s_min + self.band + width,
                        self.s_max
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Scales for one step of length `dt` with inflow power `fill` (≥ 0) and outflow power
    /// `drain` (≤ 0) into a tank holding `s`: inflows are credited first, the part that would
    /// fill the tank above `S_max` discarded (dissipated), then the outflow is scaled down so
    /// that the tank ends at or above `S_min`. Returns `(fill_scale, drain_scale)` in [0, 1].
    pub(crate) fn step_scales(&self, s: f64, fill: f64, drain: f64, dt: f64) -> (f64, f64) {
        let fill_scale = if fill > 0.0 && s + dt * fill > self.s_max {
            ((self.s_max - s) / (dt * fill)).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let after_fill = s + dt * fill * fill_scale;
        let drain_scale = if drain < 0.0 && after_fill + dt * drain < self.s_min {
            ((after_fill - self.s_min) / (-dt * drain)).clamp(0.0, 1.0)
        } else {
            1.0
        };
        (fill_scale, drain_scale)
    }
}

/// The energy `S_t` of each tank (one entry used with the shared layout). Its parameters are the
/// controller's [`TankParams`]; the controller keeps every entry finite and in
/// `[S_min, S_max]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnergyTank {
    /// S_t of each tank \[J\]; the second entry is unused (0) with the shared layout.
    pub energy: [f64; 2],
}

impl EnergyTank {
    /// The tanks of `params` at their initial energy.
    pub fn new(params: &TankParams) -> Self {
        let e = params.initial;
        let second = if params.layout == TankLayout::PerLevel { e } else { 0.0 };
        Self { energy: [e, second] }
    }

    /// Total stored energy of the `params.count()` tanks.
    pub fn total(&self, params: &TankParams) -> f64 {
        self.energy[..params.count()].iter().sum()
    }

    /// Takes `amount` ≥ 0 \[J\] from the tanks, the null-space level's first, never below S_min;
    /// returns the part they could not pay.
    pub(crate) fn debit(&mut self, params: &TankParams, amount: f64) -> f64 {
        let mut owed = amount;
        for level in [1, 0] {
            let e = &mut self.energy[params.tank_of(level)];
            let pay = owed.min((*e - params.s_min).max(0.0));
            *e -= pay;
            owed -= pay;
            if params.count() == 1 {
                break;
            }
        }
        owed
    }

    /// Gives `amount` ≥ 0 \[J\] to the tanks, the null-space level's first, never above S_max;
    /// returns the part they could not hold (dissipated).
    pub(crate) fn credit(&mut self, params: &TankParams, amount: f64) -> f64 {
        let mut left = amount;
        for level in [1, 0] {
            let e = &mut self.energy[params.tank_of(level)];
            let take = left.min((params.s_max - *e).max(0.0));
            *e += take;
            left -= take;
            if params.count() == 1 {
                break;
            }
        }
        left
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn valve_is_smooth_and_bounded() {
        let p = TankParams::default();
        assert_eq!(p.valve(0.05), 0.0);
        assert_eq!(p.valve(0.1), 0.0);
        assert!((p.valve(0.3) - 0.5).abs() < 1e-15);
        assert_eq!(p.valve(0.5), 1.0);
        // derivative continuous at the ends: quadratic start
        assert!(p.valve(0.1 + 1e-4) < 1e-6);
    }
    #[test]
    fn step_scales_keep_the_tank_in_range() {
        let p = TankParams::default();
        let (f, d) = p.step_scales(0.2, 1.0, -200.0, 1e-3);
        assert_eq!(f, 1.0);
        let end = 0.2 + 1e-3 * (1.0 * f - 200.0 * d);
        assert!((end - 0.1).abs() < 1e-15 && d < 1.0);
        let (f, d) = p.step_scales(39.9999, 1.0, 0.0, 1e-3);
        assert!((39.9999 + 1e-3 * f - 40.0).abs() < 1e-12 && d == 1.0);
    }
}
