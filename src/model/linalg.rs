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

/// `out = a − b` entry by entry (the same operation as nalgebra's `a - b`, without its
/// iterator and shape bookkeeping).
#[inline]
pub(crate) fn difference(out: &mut [f64], a: &[f64], b: &[f64]) {
    assert!(out.len() == a.len() && a.len() == b.len(), "difference: lengths differ");
    for ((o, x), y) in out.iter_mut().zip(a).zip(b) {
        *o = x - y;
    }
}

/// Calls `$fixed::<N>(args)` for a size `N = $n` from 1 to 8, whose loops the compiler unrolls
/// whole, and `$dynamic` for any other size. Both run the same operations in the same order.
macro_rules! by_size {
    ($n:expr, $fixed:ident($($arg:expr),*), $dynamic:expr) => {
        match $n {
            1 => $fixed::<1>($($arg),*),
            2 => $fixed::<2>($($arg),*),
            3 => $fixed::<3>($($arg),*),
            4 => $fixed::<4>($($arg),*),
            5 => $fixed::<5>($($arg),*),
            6 => $fixed::<6>($($arg),*),
            7 => $fixed::<7>($($arg),*),
            8 => $fixed::<8>($($arg),*),
            _ => $dynamic,
        }
    };
}

/// `y ← α A x + β y` for a column-major `A` of `y.len()` rows and `x.len()` columns, term by
/// term as nalgebra's `gemv`: `yᵢ = (α Aᵢ₀) x₀ + β yᵢ` (`y` not read when β = 0), then
/// `yᵢ = (α Aᵢⱼ) xⱼ + 1·yᵢ` for j = 1, 2, … — the same bits, as contiguous column updates.
#[inline]
pub(crate) fn gemv_slice(y: &mut [f64], alpha: f64, a: &[f64], x: &[f64], beta: f64) {
    let rows = y.len();
    gemm_slice(y, alpha, a, x, beta, rows, x.len());
}

/// `Y ← α A B + β Y` (column-major; `A` is `rows × inner`, `B` is `inner × k`), each column
/// of `Y` term by term as [`gemv_slice`] describes: nalgebra's `gemm` column by column, to the bit.
/// The shapes are the caller's to keep consistent (they are asserted where they can be read).
#[inline]
pub(crate) fn gemm_slice(y: &mut [f64], alpha: f64, a: &[f64], b: &[f64], beta: f64, rows: usize, inner: usize) {
    if rows == 0 {
        return;
    }
    assert!(a.len() == rows * inner && y.len().is_multiple_of(rows), "gemm: dimensions mismatch");
    let k = y.len() / rows;
    assert_eq!(b.len(), inner * k, "gemm: dimensions mismatch");
    by_size!(
        rows,
        gemm_fixed(y, alpha, a, b, beta, inner),
        gemm_body(y, rows, alpha, a, b, beta, inner)
    )
}

/// [`gemm_slice`] with `R` rows: every column update unrolled.
#[inline(always)]
fn gemm_fixed<const R: usize>(y: &mut [f64], alpha: f64, a: &[f64], b: &[f64], beta: f64, inner: usize) {
    gemm_body(y, R, alpha, a, b, beta, inner)
}

#[inline(always)]
fn gemm_body(y: &mut [f64], rows: usize, alpha: f64, a: &[f64], b: &[f64], beta: f64, inner: usize) {
    for (j, yj) in y.chunks_exact_mut(rows).enumerate() {
        let bj = &b[j * inner..j * inner + inner];
        let mut cols = a.chunks_exact(rows).zip(bj);
        let Some((c0, &x0)) = cols.next() else {
            if beta == 0.0 {
                yj.fill(0.0);
            } else {
                yj.iter_mut().for_each(|v| *v *= beta);
            }
            continue;
        };
        if beta == 0.0 {
            for (yi, aij) in yj.iter_mut().zip(c0) {
                *yi = alpha * aij * x0;
            }
        } else {
            for (yi, aij) in yj.iter_mut().zip(c0) {
                *yi = alpha * aij * x0 + beta * *yi;
            }
        }
        for (c, &xj) in cols {
            for (yi, aij) in yj.iter_mut().zip(c) {
                *yi += alpha * aij * xj;
            }
        }
    }
}

/// `Y ← α Aᵀ B + β Y` (column-major; `A` is `inner × p`, `B` is `inner × k`, `Y` is `p × k`),
/// as nalgebra's `gemm_tr` forms it: `Yᵢⱼ = α (Aᵢ · Bⱼ) + β Yᵢⱼ` (`Y` not read when β = 0) with
/// nalgebra's dot product ([`dot_body`]), to the bit; one dispatch on the size for the whole
/// product.
#[inline]
pub(crate) fn gemm_tr_slice(y: &mut [f64], alpha: f64, a: &[f64], b: &[f64], beta: f64, inner: usize) {
    let p = a.len().checked_div(inner).unwrap_or(0);
    assert!(
        p * inner == a.len() && (p == 0 || y.len().is_multiple_of(p)),
        "gemm_tr: dimensions mismatch"
    );
    if p == 0 || inner == 0 {
        // Empty dot products (nalgebra's +0), or nothing to write.
        y.iter_mut()
            .for_each(|v| *v = if beta == 0.0 { alpha * 0.0 } else { alpha * 0.0 + beta * *v });
        return;
    }
    assert_eq!(b.len(), inner * (y.len() / p), "gemm_tr: dimensions mismatch");
    by_size!(
        inner,
        gemm_tr_fixed(y, alpha, a, b, beta, p),
        gemm_tr_body(y, alpha, a, b, beta, p, inner)
    )
}

#[inline(always)]
fn gemm_tr_fixed<const N: usize>(y: &mut [f64], alpha: f64, a: &[f64], b: &[f64], beta: f64, p: usize) {
    gemm_tr_body(y, alpha, a, b, beta, p, N)
}

#[inline(always)]
fn gemm_tr_body(y: &mut [f64], alpha: f64, a: &[f64], b: &[f64], beta: f64, p: usize, inner: usize) {
    for (yj, bj) in y.chunks_exact_mut(p).zip(b.chunks_exact(inner)) {
        for (yij, ai) in yj.iter_mut().zip(a.chunks_exact(inner)) {
            let d = dot_body(ai, bj);
            *yij = if beta == 0.0 { alpha * d } else { alpha * d + beta * *yij };
        }
    }
}

/// nalgebra's dot product of two dynamic-length vectors, to the bit: from +0, eight interleaved
/// sums while eight or more terms are left (then folded in as `(s₀ + s₄) + …`), the remainder
/// in order.
#[inline(always)]
fn dot_body(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut res = 0.0;
    let mut i = 0;
    if n >= 8 {
        let mut acc = [0.0; 8];
        while n - i >= 8 {
            for (l, s) in acc.iter_mut().enumerate() {
                *s += a[i + l] * b[i + l];
            }
            i += 8;
        }
        res += acc[0] + acc[4];
        res += acc[1] + acc[5];
        res += acc[2] + acc[6];
        res += acc[3] + acc[7];
    }
    for (x, y) in a[i..].iter().zip(&b[i..]) {
        res += x * y;
    }
    res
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
    let ld = a.nrows();
    assert!(n <= ld && n <= a.ncols(), "cholesky_in_place: sizes");
    let s = a.as_mut_slice();
    by_size!(n, cholesky_fixed(s, ld), cholesky_dyn(s, ld, n))
}

/// [`cholesky_in_place`] of any size: `d = A_jj − Σₖ L_jk²`, `L_ij = (A_ij − Σₖ L_ik L_jk) / √d`,
/// the sums in increasing k (column-major, `A[(i, k)] = s[k·ld + i]`).
#[inline(always)]
fn cholesky_dyn(s: &mut [f64], ld: usize, n: usize) -> Result<(), NotPositiveDefinite> {
    assert!(n == 0 || (n - 1) * ld + n <= s.len(), "cholesky: sizes");
    for j in 0..n {
        let mut d = s[j * ld + j];
        for k in 0..j {
            let v = s[k * ld + j];
            d -= v * v;
        }
        // Positive and finite (a NaN fails the first comparison).
        if !(d > 0.0 && d < f64::INFINITY) {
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

/// [`cholesky_dyn`] for `N × N`: the same code with the size known, which the compiler unrolls
/// (the same operations in the same order, so the same bits).
#[inline(always)]
fn cholesky_fixed<const N: usize>(s: &mut [f64], ld: usize) -> Result<(), NotPositiveDefinite> {
    cholesky_dyn(s, ld, N)
}

/// Solves `L Lᵀ x = b` in place for one right-hand side, with `L` from [`cholesky_in_place`].
pub fn cholesky_solve_slice(l: &DMatrix<f64>, n: usize, b: &mut [f64]) {
    let (a, ld) = (l.as_slice(), l.nrows());
    assert!(n <= ld && n <= l.ncols() && n <= b.len(), "cholesky_solve_slice: sizes");
    let b = &mut b[..n];
    by_size!(n, solve_fixed(a, ld, b), solve_dyn(a, ld, b))
}

/// `L Lᵀ x = b` of any size: `yᵢ = (bᵢ − Σₖ Lᵢₖ yₖ) / Lᵢᵢ` (k increasing), then
/// `xᵢ = (yᵢ − Σₖ Lₖᵢ xₖ) / Lᵢᵢ` (k increasing from i + 1).
fn solve_dyn(a: &[f64], ld: usize, b: &mut [f64]) {
    let n = b.len();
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

/// [`solve_dyn`] for `N` unknowns, unrolled: the same operations in the same order.
#[inline(always)]
fn solve_fixed<const N: usize>(a: &[f64], ld: usize, b: &mut [f64]) {
    let cols: [&[f64]; N] = std::array::from_fn(|k| &a[k * ld..k * ld + N]);
    let b: &mut [f64; N] = b.try_into().expect("N unknowns");
    for i in 0..N {
        let mut s = b[i];
        for k in 0..i {
            s -= cols[k][i] * b[k];
        }
        b[i] = s / cols[i][i];
    }
    for i in (0..N).rev() {
        let mut s = b[i];
        for k in i + 1..N {
            s -= cols[i][k] * b[k];
        }
        b[i] = s / cols[i][i];
    }
}

/// Solves `L Lᵀ x = b` in place for a vector.
pub fn cholesky_solve(l: &DMatrix<f64>, b: &mut DVector<f64>) {
    let n = b.len();
    cholesky_solve_slice(l, n, b.as_mut_slice());
}

/// Solves `L Lᵀ X = B` in place (`B` is `n × k`, any column count type): each column through
/// exactly the operations of [`cholesky_solve_slice`] (the same bits; up to 8 unknowns, two
/// columns side by side).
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
    by_size!(n, solve_columns_fixed(a, ld, b.as_mut_slice()), {
        for col in b.as_mut_slice().chunks_exact_mut(n) {
            solve_dyn(a, ld, col)
        }
    })
}

/// [`solve_fixed`] for every column of `b` (`N` rows), two columns at a time side by side (each
/// lane runs exactly the operations of [`solve_fixed`], so the same bits; the compiler pairs the
/// lanes).
#[inline(always)]
fn solve_columns_fixed<const N: usize>(a: &[f64], ld: usize, b: &mut [f64]) {
    let cols: [&[f64]; N] = std::array::from_fn(|k| &a[k * ld..k * ld + N]);
    let mut pairs = b.chunks_exact_mut(2 * N);
    for pair in &mut pairs {
        let mut z = [[0.0; 2]; N];
        for (i, zi) in z.iter_mut().enumerate() {
            *zi = [pair[i], pair[N + i]];
        }
        for i in 0..N {
            let mut s = z[i];
            for k in 0..i {
                s[0] -= cols[k][i] * z[k][0];
                s[1] -= cols[k][i] * z[k][1];
            }
            z[i] = [s[0] / cols[i][i], s[1] / cols[i][i]];
        }
        for i in (0..N).rev() {
            let mut s = z[i];
            for k in i + 1..N {
                s[0] -= cols[i][k] * z[k][0];
                s[1] -= cols[i][k] * z[k][1];
            }
            z[i] = [s[0] / cols[i][i], s[1] / cols[i][i]];
        }
        for (i, zi) in z.iter().enumerate() {
            (pair[i], pair[N + i]) = (zi[0], zi[1]);
        }
    }
    let rest = pairs.into_remainder();
    if !rest.is_empty() {
        solve_fixed::<N>(a, ld, rest);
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

    /// Entries with exact zeros of both signs, ones, infinities, NaNs of both signs and spread
    /// magnitudes: where a different order or a skipped term would show in the last bits, the
    /// sign of a zero or the NaN kept.
    fn entries(rng: &mut crate::rng::SplitMix64, len: usize) -> Vec<f64> {
        (0..len)
            .map(|_| match rng.next_u64() % 10 {
                0 => 0.0,
                1 => -0.0,
                2 => 1.0,
                3 => [f64::INFINITY, f64::NEG_INFINITY, f64::NAN, -f64::NAN][(rng.next_u64() % 4) as usize],
                _ => rng.range((-1.0, 1.0)) * 10f64.powi((rng.next_u64() % 9) as i32 - 4),
            })
            .collect()
    }

    /// Equal to the bit, except that any NaN equals any NaN: the bits of a NaN that arithmetic
    /// makes are unspecified in Rust (LLVM may swap the operands of a sum of two NaNs).
    fn same_bits(a: &[f64], b: &[f64]) -> bool {
        let bits = |x: &f64| if x.is_nan() { f64::NAN.to_bits() } else { x.to_bits() };
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| bits(x) == bits(y))
    }

    /// The slice kernels are nalgebra's `gemv`, `gemm` and `gemm_tr` to the bit, for every
    /// size the dispatch unrolls and beyond (the eight-sum dot products from 8 rows on).
    #[test]
    fn kernels_equal_nalgebra_to_the_bit() {
        let mut rng = crate::rng::SplitMix64(7);
        for rows in 0..=12 {
            for inner in 0..=12 {
                for (alpha, beta) in [(1.0, 0.0), (1.0, 1.0), (-1.0, 1.0), (0.3, -0.7), (1.0, -0.0)] {
                    let a = DMatrix::from_vec(rows, inner, entries(&mut rng, rows * inner));
                    let b = DMatrix::from_vec(inner, 3, entries(&mut rng, inner * 3));
                    let y0 = DMatrix::from_vec(rows, 3, entries(&mut rng, rows * 3));
                    let mut want = y0.clone();
                    for j in 0..3 {
                        want.column_mut(j).gemv(alpha, &a, &b.column(j), beta);
                    }
                    let mut got = y0.clone();
                    gemm_slice(got.as_mut_slice(), alpha, a.as_slice(), b.as_slice(), beta, rows, inner);
                    assert!(same_bits(got.as_slice(), want.as_slice()), "gemm {rows} x {inner}, {alpha} {beta}");
                    let c = DMatrix::from_vec(rows, 2, entries(&mut rng, rows * 2));
                    let y2 = DMatrix::from_vec(inner, 2, entries(&mut rng, inner * 2));
                    let mut want = y2.clone();
                    want.gemm_tr(alpha, &a, &c, beta);
                    let mut got = y2.clone();
                    gemm_tr_slice(got.as_mut_slice(), alpha, a.as_slice(), c.as_slice(), beta, rows);
                    assert!(
                        same_bits(got.as_slice(), want.as_slice()),
                        "gemm_tr {rows} x {inner}, {alpha} {beta}"
                    );
                }
            }
        }
    }

    /// The unrolled factorisation and solves (1 to 8 unknowns) equal the indexed forms to the
    /// bit, also in what a failed factorisation leaves; every size, 9 to 12 too, equals
    /// nalgebra's Cholesky to rounding.
    #[test]
    fn unrolled_cholesky_equals_the_indexed_form() {
        let mut rng = crate::rng::SplitMix64(11);
        for n in 1..=12 {
            for _ in 0..20 {
                let b = DMatrix::from_vec(n, n, entries(&mut rng, n * n)).map(|x| if x.is_finite() { x } else { 0.5 });
                let spd = &b * b.transpose() + DMatrix::identity(n, n) * rng.range((1e-6, 1.0));
                let (mut fixed, mut indexed) = (spd.clone(), spd.clone());
                cholesky_in_place(&mut fixed, n).unwrap();
                cholesky_dyn(indexed.as_mut_slice(), n, n).unwrap();
                assert!(same_bits(fixed.as_slice(), indexed.as_slice()), "factor {n}");
                let reference = nalgebra::Cholesky::new(spd.clone()).unwrap().l();
                let scale = reference.abs().max();
                assert!((&fixed - &reference).abs().max() <= 1e-12 * scale, "factor {n} against nalgebra");
                let rhs = DMatrix::from_vec(n, 4, entries(&mut rng, n * 4)).map(|x| if x.is_finite() { x } else { 0.5 });
                let mut got = rhs.clone();
                cholesky_solve_matrix(&fixed, &mut got);
                let mut want = rhs.clone();
                for col in want.as_mut_slice().chunks_exact_mut(n) {
                    solve_dyn(indexed.as_slice(), n, col);
                }
                assert!(same_bits(got.as_slice(), want.as_slice()), "solve {n}");
            }
            let mut bad = DMatrix::<f64>::identity(n, n) * 4.0;
            bad[(n - 1, n - 1)] = -1.0;
            let mut bad_indexed = bad.clone();
            let err = cholesky_in_place(&mut bad, n).unwrap_err();
            assert_eq!((err.pivot, err.value), (n - 1, -1.0));
            assert!(cholesky_dyn(bad_indexed.as_mut_slice(), n, n).is_err());
            assert!(same_bits(bad.as_slice(), bad_indexed.as_slice()), "failed factor {n}");
        }
    }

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
