//! The rotational spring of a full-pose primary task (`extensions.md`, "Orientation in the
//! primary task"): the quaternion potential of Caccavale et al. (1999),
//!
//! ```text
//! R_e = R̂_dᵀ R = (η, ε)                       error rotation, target frame
//! V   = 2 εᵀ K ε                              (K = k I:  V = k (1 − cos θ) ≈ ½ k θ²)
//! μ   = −2 (η I + S(ε)) K ε                   moment, target frame;  world m = R̂_d μ
//! V̇   = −ω_dᵀ μ,   ω_d = R̂_dᵀ (ω − ν)         ν: the internal target's angular velocity
//! ```
//!
//! so the moment is minus the gradient of V (`ωᵀm` is the power the spring gives the robot),
//! and moving the target injects `νᵀm` into the spring. V and μ are unchanged under
//! `(η, ε) → (−η, −ε)`: whichever sign the error quaternion has, the torque is the same, so the
//! shorter rotation needs no choice and nothing jumps (at θ = π the moment is zero).

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// The error quaternion `(η, ε)` of `R_e = R_dᵀ R`.
#[inline]
pub fn error_quaternion(target: &UnitQuaternion<f64>, tip: &UnitQuaternion<f64>) -> (f64, Vector3<f64>) {
    let q = target.inverse() * tip;
    (q.w, q.imag())
}

/// The spring's potential `2εᵀKε` and moment `−2(ηI + S(ε))Kε` (in the target frame).
#[inline]
pub fn spring(eta: f64, eps: &Vector3<f64>, k: &Matrix3<f64>) -> (f64, Vector3<f64>) {
    let ke = k * eps;
    let potential = 2.0 * eps.dot(&ke);
    let moment = -2.0 * (ke * eta + eps.cross(&ke));
    (potential, moment)
}

/// The rotation angle θ ∈ [0, π] of an error quaternion.
#[inline]
pub fn angle(eta: f64, eps: &Vector3<f64>) -> f64 {
    2.0 * eps.norm().atan2(eta.abs())
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn isotropic_spring_is_one_minus_cosine() {
        let target = UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3);
        let tip = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.7) * target;
        let (eta, eps) = error_quaternion(&target, &tip);
        let (v, _) = spring(eta, &eps, &(Matrix3::identity() * 3.0));
        assert!((v - 3.0 * (1.0 - 0.7f64.cos())).abs() < 1e-14);
        assert!((angle(eta, &eps) - 0.7).abs() < 1e-14);
        // The sign of the quaternion changes nothing.
        let (v2, m2) = spring(-eta, &-eps, &(Matrix3::identity() * 3.0));
        let (_, m) = spring(eta, &eps, &(Matrix3::identity() * 3.0));
        assert_eq!(v, v2);
        assert_eq!(m, m2);
    }
}
