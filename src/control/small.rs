//! Inverse and determinant of the small task-space matrices (R × R, R = 3 or 6), with the closed
//! forms for R = 3 that position tasks have always used, so that their results are unchanged
//! to the last bit, and LU for the full-pose R = 6.

use nalgebra::{Matrix3, Matrix6, SMatrix};

/// `g⁻¹`, or `None` if `g` is singular.
pub(crate) fn inverse<const R: usize>(g: &SMatrix<f64, R, R>) -> Option<SMatrix<f64, R, R>> {
    match R {
        3 => Matrix3::from_fn(|i, j| g[(i, j)])
            .try_inverse()
            .map(|m| SMatrix::from_fn(|i, j| m[(i, j)])),
        6 => Matrix6::from_fn(|i, j| g[(i, j)])
            .try_inverse()
            .map(|m| SMatrix::from_fn(|i, j| m[(i, j)])),
        _ => unreachable!("task rows are 3 or 6"),
    }
}

/// `det g`.
pub(crate) fn determinant<const R: usize>(g: &SMatrix<f64, R, R>) -> f64 {
    match R {
        3 => Matrix3::from_fn(|i, j| g[(i, j)]).determinant(),
        6 => Matrix6::from_fn(|i, j| g[(i, j)]).determinant(),
        _ => unreachable!("task rows are 3 or 6"),
    }
}

/// The determinant of a 3 × 3 matrix by nalgebra's closed form, operation for operation (so
/// that it equals `Matrix3::determinant` to the last bit).
#[inline]
pub(crate) fn det3(a: &[[f64; 3]; 3]) -> f64 {
    let (m11, m12, m13) = (a[0][0], a[0][1], a[0][2]);
    let (m21, m22, m23) = (a[1][0], a[1][1], a[1][2]);
    let (m31, m32, m33) = (a[2][0], a[2][1], a[2][2]);
    let minor_m12_m23 = m22 * m33 - m32 * m23;
    let minor_m11_m23 = m21 * m33 - m31 * m23;
    let minor_m11_m22 = m21 * m32 - m31 * m22;
    m11 * minor_m12_m23 - m12 * minor_m11_m23 + m13 * minor_m11_m22
}

/// Conditioning measure of the leading `m × m` block of an SPD `g` (padded with identity):
/// `w = det^{1/m} / (tr/m)` ∈ [0, 1], and the damping to add: `(1 − w/w₀)² · d_max · tr/m`
/// below the threshold `w₀`, else 0.
pub(crate) fn conditioning<const R: usize>(g: &SMatrix<f64, R, R>, m: usize, threshold: f64, max_damping: f64) -> (f64, f64) {
    let tr: f64 = (0..m).map(|i| g[(i, i)]).sum::<f64>() / m as f64;
    if tr <= 0.0 || !tr.is_finite() {
        return (0.0, max_damping.max(1e-12));
    }
    let w = (determinant(g).max(0.0)).powf(1.0 / m as f64) / tr;
    let w = w.clamp(0.0, 1.0);
    let lam = if w < threshold {
        (1.0 - w / threshold).powi(2) * max_damping * tr
    } else {
        0.0
    };
    (w, lam)
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn three_by_three_is_the_closed_form() {
        let g = Matrix3::new(4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0);
        assert_eq!(inverse::<3>(&g).unwrap(), g.try_inverse().unwrap());
        assert_eq!(determinant::<3>(&g), g.determinant());
        let a = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
        assert_eq!(det3(&a), g.determinant());
        let g6 = Matrix6::from_fn(|i, j| if i == j { 2.0 + i as f64 } else { 0.1 });
        let inv = inverse::<6>(&g6).unwrap();
        assert!((g6 * inv - Matrix6::identity()).abs().max() < 1e-14);
    }
}
