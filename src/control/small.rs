//! Inverse and determinant of the small task-space matrices (R × R, R = 3 or 6), with the closed
//! forms for R = 3 that position tasks have always used, so that their results are unchanged
//! to the last bit, and LU for the full-pose R = 6.

use crate::model::linalg::{gemm_slice, gemm_tr_slice};
use nalgebra::constraint::{AreMultipliable, DimEq, ShapeConstraint};
use nalgebra::{Dim, Dyn, IsContiguous, Matrix, Matrix3, Matrix6, SMatrix, Storage, StorageMut, U1};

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

/// The determinant of the leading `m × m` block of `a` by Gaussian elimination with partial
/// pivoting, in place (for the split candidates of a full-pose task: a plain array kernel,
/// about three times faster than a general LU with its permutation record).
pub(crate) fn det_by_elimination<const R: usize>(a: &mut [[f64; R]; R], m: usize) -> f64 {
    let mut no_rhs = [0.0; R];
    if m == R {
        // Loop bounds known at compile time: unrolled, without bounds checks.
        return eliminate::<R, false>(a, &mut no_rhs, R);
    }
    eliminate::<R, false>(a, &mut no_rhs, m)
}

/// Solves `a x = b` for the leading `m × m` block by the elimination of
/// [`det_by_elimination`] (the same operations on `a`, so the same determinant to the bit),
/// carrying `b` along and substituting back into it: returns det a, and `b[..m]` holds x
/// (`b` is unspecified if det a = 0).
pub(crate) fn solve_by_elimination<const R: usize>(a: &mut [[f64; R]; R], b: &mut [f64; R], m: usize) -> f64 {
    let det = eliminate::<R, true>(a, b, m);
    if det == 0.0 {
        return det;
    }
    for k in (0..m).rev() {
        let mut s = b[k];
        for j in k + 1..m {
            s -= a[k][j] * b[j];
        }
        b[k] = s / a[k][k];
    }
    det
}

/// Gaussian elimination with partial pivoting of the leading `m × m` block of `a` to upper
/// triangular form, returning its determinant (0 at the first zero pivot); with `RHS`, the
/// row operations are applied to `b` as well.
#[inline(always)]
fn eliminate<const R: usize, const RHS: bool>(a: &mut [[f64; R]; R], b: &mut [f64; R], m: usize) -> f64 {
    let mut det = 1.0;
    for k in 0..m {
        let mut p = k;
        for i in k + 1..m {
            if a[i][k].abs() > a[p][k].abs() {
                p = i;
            }
        }
        if a[p][k] == 0.0 {
            return 0.0;
        }
        if p != k {
            a.swap(p, k);
            if RHS {
                b.swap(p, k);
            }
            det = -det;
        }
        let pivot = a[k][k];
        det *= pivot;
        let inv = 1.0 / pivot;
        for i in k + 1..m {
            let f = a[i][k] * inv;
            for j in k + 1..m {
                a[i][j] -= f * a[k][j];
            }
            if RHS {
                b[i] -= f * b[k];
            }
        }
    }
    det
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

/// `(g + λI)⁻¹` for the SPD `g` of a task (leading `m × m` block, padded with identity), with
/// `λ` and the conditioning `w` from [`conditioning`]. For R = 3 by the closed forms (unchanged
/// to the last bit); for R = 6 by one Cholesky factor, which gives `det g` as well (a second
/// one only when λ > 0), instead of an LU for the determinant and another for the inverse.
pub(crate) fn damped_spd_inverse<const R: usize>(
    g: &SMatrix<f64, R, R>,
    m: usize,
    threshold: f64,
    max_damping: f64,
) -> (SMatrix<f64, R, R>, f64) {
    if let Some(out) = (R == 6).then(|| damped_spd_inverse6(g, m, threshold, max_damping)).flatten() {
        return out;
    }
    let (w, lam) = conditioning(g, m, threshold, max_damping);
    let mut gd = *g;
    for i in 0..m {
        gd[(i, i)] += lam;
    }
    (inverse(&gd).unwrap_or_else(SMatrix::zeros), w)
}

/// [`damped_spd_inverse`] for R = 6 by Cholesky; `None` if `g` is not positive definite (the
/// general path then decides).
fn damped_spd_inverse6<const R: usize>(
    g: &SMatrix<f64, R, R>,
    m: usize,
    threshold: f64,
    max_damping: f64,
) -> Option<(SMatrix<f64, R, R>, f64)> {
    let mut a = [[0.0; 6]; 6];
    for (i, row) in a.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            *x = g[(i, j)];
        }
    }
    let tr: f64 = (0..m).map(|i| a[i][i]).sum::<f64>() / m as f64;
    if tr <= 0.0 || !tr.is_finite() {
        return None;
    }
    let mut l = cholesky6(&a)?;
    let det: f64 = (0..6).map(|i| l[i][i] * l[i][i]).product();
    let w = (det.max(0.0).powf(1.0 / m as f64) / tr).clamp(0.0, 1.0);
    if w < threshold {
        let lam = (1.0 - w / threshold).powi(2) * max_damping * tr;
        for (i, row) in a.iter_mut().enumerate().take(m) {
            row[i] += lam;
        }
        l = cholesky6(&a)?;
    }
    let inv = cholesky6_inverse(&l);
    Some((SMatrix::from_fn(|i, j| inv[i][j]), w))
}

/// The lower Cholesky factor `L` of an SPD 6 × 6 `a` (`a = L Lᵀ`), or `None`.
fn cholesky6(a: &[[f64; 6]; 6]) -> Option<[[f64; 6]; 6]> {
    let mut l = [[0.0; 6]; 6];
    for j in 0..6 {
        let mut d = a[j][j];
        for k in 0..j {
            d -= l[j][k] * l[j][k];
        }
        if d.is_nan() || d <= 0.0 {
            return None;
        }
        let ljj = d.sqrt();
        l[j][j] = ljj;
        let inv = 1.0 / ljj;
        for i in j + 1..6 {
            let mut s = a[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            l[i][j] = s * inv;
        }
    }
    Some(l)
}

/// `(L Lᵀ)⁻¹ = L⁻ᵀ L⁻¹` from the Cholesky factor.
fn cholesky6_inverse(l: &[[f64; 6]; 6]) -> [[f64; 6]; 6] {
    // X = L⁻¹ (lower), by forward substitution column by column.
    let mut x = [[0.0; 6]; 6];
    for c in 0..6 {
        x[c][c] = 1.0 / l[c][c];
        for i in c + 1..6 {
            let mut s = 0.0;
            for k in c..i {
                s -= l[i][k] * x[k][c];
            }
            x[i][c] = s / l[i][i];
        }
    }
    // A⁻¹ = Xᵀ X (symmetric).
    let mut inv = [[0.0; 6]; 6];
    for i in 0..6 {
        for j in 0..=i {
            let mut s = 0.0;
            for k in i..6 {
                s += x[k][i] * x[k][j];
            }
            inv[i][j] = s;
            inv[j][i] = s;
        }
    }
    inv
}

/// `y = α a b + β y`, column by column (`yⱼ = α a bⱼ + β yⱼ`): nalgebra's own `gemm` for sizes up
/// to 5, to the last bit (each column through the slice kernel of nalgebra's `gemv`, term by term),
/// but never through matrixmultiply, which allocates packing buffers once every dimension
/// exceeds 5 (a 7-joint arm with a six-row task, or any arm with more than eight joints).
#[inline]
pub(crate) fn gemm_by_columns<R1, C1, R2, C2, R3, C3, S1, S2, S3>(
    y: &mut Matrix<f64, R1, C1, S1>,
    alpha: f64,
    a: &Matrix<f64, R2, C2, S2>,
    b: &Matrix<f64, R3, C3, S3>,
    beta: f64,
) where
    R1: Dim,
    C1: Dim,
    R2: Dim,
    C2: Dim,
    R3: Dim,
    C3: Dim,
    S1: StorageMut<f64, R1, C1> + IsContiguous,
    S2: Storage<f64, R2, C2> + IsContiguous,
    S3: Storage<f64, R3, C3> + IsContiguous,
    ShapeConstraint: DimEq<R1, R2> + AreMultipliable<R2, C2, R3, U1>,
{
    assert_eq!(y.ncols(), b.ncols(), "gemm: dimensions mismatch");
    assert!(y.nrows() == a.nrows() && a.ncols() == b.nrows(), "gemm: dimensions mismatch");
    let (rows, inner) = (y.nrows(), b.nrows());
    gemm_slice(y.as_mut_slice(), alpha, a.as_slice(), b.as_slice(), beta, rows, inner);
}

/// `y = α aᵀ b + β y`, column by column (`yⱼ = α aᵀ bⱼ + β yⱼ`), as nalgebra's `gemm_tr` for a
/// dynamic number of rows of `a` and `b` (its general dot product, from +0), to the bit.
#[inline]
pub(crate) fn gemm_tr_by_columns<R1, C1, C2, C3, S1, S2, S3>(
    y: &mut Matrix<f64, R1, C1, S1>,
    alpha: f64,
    a: &Matrix<f64, Dyn, C2, S2>,
    b: &Matrix<f64, Dyn, C3, S3>,
    beta: f64,
) where
    R1: Dim,
    C1: Dim,
    C2: Dim,
    C3: Dim,
    S1: StorageMut<f64, R1, C1> + IsContiguous,
    S2: Storage<f64, Dyn, C2> + IsContiguous,
    S3: Storage<f64, Dyn, C3> + IsContiguous,
{
    assert!(
        a.nrows() == b.nrows() && y.shape() == (a.ncols(), b.ncols()),
        "gemm_tr: dimensions mismatch"
    );
    if y.nrows() == 0 {
        return;
    }
    gemm_tr_slice(y.as_mut_slice(), alpha, a.as_slice(), b.as_slice(), beta, b.nrows());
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
        for m in 1..=6 {
            let a = Matrix6::from_fn(|i, j| (((i * 5 + j * 7) % 11) as f64 - 5.0) / 3.0);
            let mut rows = [[0.0; 6]; 6];
            for (i, row) in rows.iter_mut().enumerate() {
                for (j, x) in row.iter_mut().enumerate() {
                    *x = a[(i, j)];
                }
            }
            let lead = a.view((0, 0), (m, m)).clone_owned().determinant();
            let d = det_by_elimination(&mut rows, m);
            assert!((d - lead).abs() < 1e-12 * (1.0 + lead.abs()), "m = {m}: {d} vs {lead}");
        }
    }

    /// The Cholesky path for R = 6 equals the LU one (conditioning and damped inverse), well
    /// and badly conditioned.
    #[test]
    fn six_by_six_cholesky_equals_lu() {
        for scale in [1.0, 1e-3, 1e-7] {
            let a = Matrix6::from_fn(|i, j| ((i * 7 + j * 3) % 5) as f64 - 2.0 + if i == j { 3.0 } else { 0.0 });
            // D (A Aᵀ + I) D with D = diag(1, …, 1, √scale): SPD, ill-conditioned as scale → 0.
            let d = Matrix6::from_diagonal(&nalgebra::Vector6::new(1.0, 1.0, 1.0, 1.0, 1.0, f64::sqrt(scale)));
            let g = d * (a * a.transpose() + Matrix6::identity()) * d;
            let (inv, w) = damped_spd_inverse6::<6>(&g, 6, 0.1, 0.05).unwrap();
            let (w_lu, lam) = conditioning(&g, 6, 0.1, 0.05);
            let mut gd = g;
            for i in 0..6 {
                gd[(i, i)] += lam;
            }
            let inv_lu = inverse(&gd).unwrap();
            assert!((w - w_lu).abs() < 1e-12 * (1.0 + w_lu), "{w} {w_lu}");
            assert!((inv - inv_lu).abs().max() < 1e-9 * inv_lu.abs().max(), "scale {scale}");
        }
    }
}
