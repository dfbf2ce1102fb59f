//! Small allocation-free dense linear algebra on preallocated nalgebra storage: the Cholesky
//! factorisation and solves that forward dynamics and the controller's weighted inverses use.

use nalgebra::{DMatrix, DVector, Dim, Dyn, OMatrix};

/// True if no entry of `xs` is infinite or NaN: an OR over the exponent bits (all ones exactly
/// for those), without branches, so that it vectorises.
#[inline]
pub(crate) fn finite(xs: &[f64]) -> bool {
    const EXP: u64 = 0x7ff0_0000_0000_0000;
    !xs.iter().fold(false, |bad, x| bad | (x.to_bits() & EXP == EXP))
}

/// A matrix that should have been symmetric positive definite was not.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("matrix is not positive definite (pivot {pivot} is {value:.3e})")]
pub struct NotPositiveDefinite {
    /// Index of the first pivot that is not positive and finite.
    pub pivot: usize,
    /// Its value (the diagonal entry left after elimination).
    pub value: f64,
}

/// Cholesky factorisation `A = L Lᵀ` in place: reads the lower triangle of the `n × n` leading
/// block of `a`, writes `L` there and zeros the strict upper triangle.
pub fn cholesky_in_place(a: &mut DMatrix<f64>, n: usize) -> Result<(), NotPositiveDefinite> {
    // Column-major, `A[(i, k)] = s[k·ld + i]`; the sums run in the order of the indexed form
    // `d −= A_jk²`, `s −= A_ik A_jk` (k increasing), so the factor is the same to the bit.
    let ld = a.nrows();
    assert!(n <= ld && n <= a.ncols(), "cholesky_in_place: sizes");
    let s = a.as_mut_slice();
    for j in 0..n {
        let mut d = s[j * ld + j];
        for k in 0..j {
            let v = s[k * ld + j];
            d -= v * v;
        }
        if d.is_nan() || d <= 0.0 || d.is_infinite() {
            return Err(NotPositiveDefinite { pivot: j, value: d });
        }
        let d = d.sqrt();
        s[j * ld + j] = d;
        for i in j + 1..n {
            let mut t = s[j * ld + i];
            for k in 0..j {
                t -= s[k * ld + i] * s[k * ld + j];
            }
            s[j * ld + i] = t / d;
        }
        s[j * ld..j * ld + j].fill(0.0);
    }
    Ok(())
}

/// Solves `L Lᵀ x = b` in place for one right-hand side, with `L` from [`cholesky_in_place`].
pub fn cholesky_solve_slice(l: &DMatrix<f64>, n: usize, b: &mut [f64]) {
    // Column-major: L[(i, k)] = a[k·ld + i]. The sums run in the same order as the indexed
    // form (k increasing), so the results are the same to the bit; only the bounds checks of
    // the inner loops are gone (the slices are cut to length first).
    let (a, ld) = (l.as_slice(), l.nrows());
    assert!(n <= ld && n <= l.ncols() && n <= b.len(), "cholesky_solve_slice: sizes");
    for i in 0..n {
        let mut s = b[i];
        let (done, _) = b.split_at(i);
        for (k, bk) in done.iter().enumerate() {
            s -= a[k * ld + i] * bk;
        }
        b[i] = s / a[i * ld + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        let col = &a[i * ld + i + 1..i * ld + n];
        for (lk, bk) in col.iter().zip(&b[i + 1..n]) {
            s -= lk * bk;
        }
        b[i] = s / a[i * ld + i];
    }
}

/// Solves `L Lᵀ x = b` in place for a vector.
pub fn cholesky_solve(l: &DMatrix<f64>, b: &mut DVector<f64>) {
    let n = b.len();
    cholesky_solve_slice(l, n, b.as_mut_slice());
}

/// Solves `L Lᵀ X = B` in place (`B` is `n × k`, any column count type). Each column goes
/// through exactly the operations of [`cholesky_solve_slice`] (the same bits); the columns are
/// interleaved row by row, so that their divisions, which chain within a column, overlap.
pub fn cholesky_solve_matrix<C: Dim>(l: &DMatrix<f64>, b: &mut OMatrix<f64, Dyn, C>)
where
    nalgebra::DefaultAllocator: nalgebra::allocator::Allocator<Dyn, C>,
{
    let n = b.nrows();
    if n == 0 {
        return;
    }
    let (a, ld) = (l.as_slice(), l.nrows());
    assert!(n <= ld && n <= l.ncols(), "cholesky_solve_matrix: sizes");
    let x = b.as_mut_slice();
    // Forward substitution L y = b.
    for i in 0..n {
        let row = |k: usize| a[k * ld + i];
        let d = a[i * ld + i];
        for col in x.chunks_exact_mut(n) {
            let mut s = col[i];
            for (k, bk) in col[..i].iter().enumerate() {
                s -= row(k) * bk;
            }
            col[i] = s / d;
        }
    }
    // Back substitution Lᵀ x = y.
    for i in (0..n).rev() {
        let lcol = &a[i * ld + i + 1..i * ld + n];
        let d = a[i * ld + i];
        for col in x.chunks_exact_mut(n) {
            let mut s = col[i];
            for (lk, bk) in lcol.iter().zip(&col[i + 1..n]) {
                s -= lk * bk;
            }
            col[i] = s / d;
        }
    }
}

/// Inverse of an SPD matrix from its Cholesky factor, written into `out` (`n × n`) (used by the
/// tests).
#[cfg(test)]
pub fn cholesky_inverse(l: &DMatrix<f64>, out: &mut DMatrix<f64>) {
    out.fill(0.0);
    out.fill_diagonal(1.0);
    cholesky_solve_matrix(l, out);
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn cholesky_solves_spd_system() {
        let a = DMatrix::from_row_slice(3, 3, &[4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0]);
        let mut l = a.clone();
        cholesky_in_place(&mut l, 3).unwrap();
        assert!((&l * l.transpose() - &a).abs().max() < 1e-14);
        let b = DVector::from_vec(vec![1.0, -2.0, 0.3]);
        let mut x = b.clone();
        cholesky_solve(&l, &mut x);
        assert!((&a * &x - &b).abs().max() < 1e-14);
        let mut inv = DMatrix::zeros(3, 3);
        cholesky_inverse(&l, &mut inv);
        assert!((&a * &inv - DMatrix::identity(3, 3)).abs().max() < 1e-14);
        let mut bad = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        assert_eq!(cholesky_in_place(&mut bad, 2).unwrap_err().pivot, 1);
    }
}
