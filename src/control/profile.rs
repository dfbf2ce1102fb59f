//! Time profiles of the variable part of a stiffness, `K(t) = K_c + K_d(t)`.

use serde::{Deserialize, Serialize};

/// A scalar time profile `k(t)`; the variable stiffness is `K_d(t) = k(t) · diag(weights)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Profile {
    /// `k(t) = 0`: constant stiffness.
    Zero,
    /// `k(t) = amplitude · sin(omega t + phase)`: the paper's eq. (45) with amplitude 10, ω = 5.
    Sinusoid {
        /// Amplitude, in the level's stiffness unit (N/m, N m/rad).
        amplitude: f64,
        /// Angular frequency ω [rad/s].
        omega: f64,
        /// Phase at t = 0 \[rad\].
        #[serde(default)]
        phase: f64,
    },
    /// The paper's eq. (46): 0 before `t_min`, `final_value` after `t_max`, and in between the
    /// raised cosine `K_f − (K_f/2 + K_f/2 · cos(π (t − t_min)/(t_max − t_min)))`.
    RaisedCosineRamp {
        /// K_f, the value after `t_max`, in the level's stiffness unit (N/m, N m/rad).
        final_value: f64,
        /// Start of the ramp \[s\].
        t_min: f64,
        /// End of the ramp \[s\].
        t_max: f64,
    },
    /// Linear interpolation of `(t, k)` samples, held constant outside them.
    PiecewiseLinear {
        /// `(t [s], k)` samples in increasing time, at least one (refused when empty: `Zero` is the
        /// profile without a variation).
        samples: Vec<(f64, f64)>,
    },
}

impl Profile {
    /// `k(t)`.
    pub fn value(&self, t: f64) -> f64 {
        match self {
            Profile::Zero => 0.0,
            Profile::Sinusoid { amplitude, omega, phase } => amplitude * (omega * t + phase).sin(),
            Profile::RaisedCosineRamp {
                final_value: kf,
                t_min,
                t_max,
            } => {
                if t <= *t_min {
                    0.0
                } else if t >= *t_max {
                    *kf
                } else {
                    kf - (kf / 2.0 + kf / 2.0 * (std::f64::consts::PI * (t - t_min) / (t_max - t_min)).cos())
                }
            }
            Profile::PiecewiseLinear { samples } => {
                let Some(first) = samples.first() else { return 0.0 };
                if t <= first.0 {
                    return first.1;
                }
                for w in samples.windows(2) {
                    let ((t0, k0), (t1, k1)) = (w[0], w[1]);
                    if t <= t1 {
                        return if t1 > t0 { k0 + (k1 - k0) * (t - t0) / (t1 - t0) } else { k1 };
                    }
                }
                samples.last().map(|s| s.1).unwrap_or(0.0)
            }
        }
    }

    /// The lowest value the profile takes (used to check that `K_c + K_d(t)` stays ≥ 0).
    pub fn min_value(&self) -> f64 {
        match self {
            Profile::Zero => 0.0,
            Profile::Sinusoid { amplitude, .. } => -amplitude.abs(),
            Profile::RaisedCosineRamp { final_value, .. } => final_value.min(0.0),
            Profile::PiecewiseLinear { samples } if samples.is_empty() => 0.0,
            Profile::PiecewiseLinear { samples } => samples.iter().map(|s| s.1).fold(f64::INFINITY, f64::min),
        }
    }

    /// The highest value the profile takes.
    pub fn max_value(&self) -> f64 {
        match self {
            Profile::Zero => 0.0,
            Profile::Sinusoid { amplitude, .. } => amplitude.abs(),
            Profile::RaisedCosineRamp { final_value, .. } => final_value.max(0.0),
            Profile::PiecewiseLinear { samples } if samples.is_empty() => 0.0,
            Profile::PiecewiseLinear { samples } => samples.iter().map(|s| s.1).fold(f64::NEG_INFINITY, f64::max),
        }
    }

    /// Checks the numbers against the limits of [`crate::limits`]; the error says which field
    /// is wrong.
    pub fn validate(&self) -> Result<(), crate::error::FieldError> {
        use crate::error::FieldError;
        use crate::limits::{MAX_GAIN, MAX_RATE, MAX_SAMPLES, MAX_TIME};
        let within = crate::error::check_within;
        match self {
            Profile::Zero => Ok(()),
            Profile::Sinusoid { amplitude, omega, phase } => {
                within("amplitude", *amplitude, MAX_GAIN)?;
                within("omega", *omega, MAX_RATE)?;
                within("phase", *phase, crate::limits::MAX_ANGLE)
            }
            Profile::RaisedCosineRamp { final_value, t_min, t_max } => {
                within("final_value", *final_value, MAX_GAIN)?;
                within("t_min", *t_min, MAX_TIME)?;
                within("t_max", *t_max, MAX_TIME)?;
                if t_max <= t_min {
                    Err(FieldError::new("t_max", format!("{t_max} must be after t_min = {t_min}")))
                } else {
                    Ok(())
                }
            }
            Profile::PiecewiseLinear { samples } => {
                if samples.is_empty() {
                    return Err(FieldError::new(
                        "samples",
                        "no (t, k) samples: a piecewise-linear profile needs at least one (use Zero for none)",
                    ));
                }
                if samples.len() > MAX_SAMPLES {
                    return Err(FieldError::new(
                        "samples",
                        format!("{} samples; at most {MAX_SAMPLES}", samples.len()),
                    ));
                }
                for (i, (t, k)) in samples.iter().enumerate() {
                    within(&format!("samples[{i}].t"), *t, MAX_TIME)?;
                    within(&format!("samples[{i}].k"), *k, MAX_GAIN)?;
                    if i > 0 && *t < samples[i - 1].0 {
                        return Err(FieldError::new(format!("samples[{i}].t"), "times must not decrease"));
                    }
                }
                Ok(())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn paper_profiles() {
        let s = Profile::Sinusoid {
            amplitude: 10.0,
            omega: 5.0,
            phase: 0.0,
        };
        assert!((s.value(0.1) - 10.0 * 0.5f64.sin()).abs() < 1e-15);
        let r = Profile::RaisedCosineRamp {
            final_value: 5.0,
            t_min: 1.0,
            t_max: 2.0,
        };
        assert_eq!(r.value(0.5), 0.0);
        assert!((r.value(1.5) - 2.5).abs() < 1e-12);
        assert_eq!(r.value(3.0), 5.0);
        // continuous at both ends
        assert!(r.value(1.0 + 1e-9).abs() < 1e-12 && (r.value(2.0 - 1e-9) - 5.0).abs() < 1e-12);
        let p = Profile::PiecewiseLinear {
            samples: vec![(0.0, 1.0), (1.0, 3.0)],
        };
        assert_eq!(p.value(-1.0), 1.0);
        assert_eq!(p.value(0.5), 2.0);
        assert_eq!(p.value(5.0), 3.0);
        assert_eq!(p.min_value(), 1.0);
    }
}
