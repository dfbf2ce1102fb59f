//! The part of the law that depends on `(q, q̇)` only (`controller.md`, "Two priority levels"):
//! the dynamics, the primary task Jacobian J₁, the task inertia Λ_x = (J₁M⁻¹J₁ᵀ)⁻¹, the
//! null-space base Zᵀ = [−J_a⁻¹J_b; I], the projection N = Λ_n⁻¹ZM with Λ_n = ZMZᵀ, the
//! velocities ẋ₁ = J₁q̇, v_n = Nq̇, v₂ = Zᵀv_n, ξ = q̇ − v₂, and the decoupling torque
//! τ_d = J₁ᵀμ_xn v_n − Nᵀμ_xnᵀẋ₁ with μ_xn = Λ_x(J₁M⁻¹C − J̇₁)Zᵀ.
//!
//! Task-row quantities live in [`TaskRows<R>`], stored with `R` rows (3 for tasks of up to three
//! coordinates, 6 for full pose); the rows past the task's `m` are zero (matrices padded with
//! the identity), which leaves every result unchanged.

use super::ControlError;
use super::hierarchy::Hierarchy;
use super::params::SingularityParams;
use super::small::{damped_spd_inverse, gemm_by_columns, gemm_tr_by_columns};
use crate::model::dynamics::compute_all_terms;
use crate::model::linalg::{cholesky_in_place, cholesky_solve_matrix, difference, gemm_slice, gemm_tr_slice, gemv_slice};
use crate::model::{Data, RobotModel};
use nalgebra::{Const, DMatrix, DVector, DVectorView, Dyn, OMatrix, SMatrix, SVector, UnitQuaternion, Vector3};

/// Scratch of one evaluation that does not depend on the task dimension (n and r = n − m
/// sized). Every field holds one quantity and is overwritten by every evaluation.
#[derive(Clone, Debug)]
pub(crate) struct Shared {
    /// M, C, g, the tip Jacobian and J̇ at (q, q̇).
    pub data: Data,
    /// Cholesky factor of M.
    pub chol_m: DMatrix<f64>,
    /// Zᵀ (n × r).
    pub zt: DMatrix<f64>,
    /// Z M (r × n).
    pub zm: DMatrix<f64>,
    /// Cholesky factor of Λ_n = Z M Zᵀ.
    pub chol_ln: DMatrix<f64>,
    /// N = Λ_n⁻¹ Z M (r × n).
    pub nmat: DMatrix<f64>,
    /// v_n = N q̇.
    pub vn: DVector<f64>,
    /// v₂ = Zᵀ v_n, the passive flow of the null-space task.
    pub v2: DVector<f64>,
    /// ξ = q̇ − v₂ = J₁⁺J₁q̇, the coupling from the primary task.
    pub xi: DVector<f64>,
    /// μ_xnᵀ ẋ₁ (r).
    pub mu_t_xd1: DVector<f64>,
    /// τ_d.
    pub tau_d: DVector<f64>,
    /// Columns of J₁ outside the split (the identity block of Zᵀ).
    pub not_split: Vec<usize>,
    pub task_conditioning: f64,
    pub split_conditioning: f64,
}

impl Shared {
    pub fn new(model: &RobotModel, m: usize) -> Self {
        let n = model.nq();
        let r = n - m;
        Self {
            data: Data::new(model),
            chol_m: DMatrix::zeros(n, n),
            zt: DMatrix::zeros(n, r),
            zm: DMatrix::zeros(r, n),
            chol_ln: DMatrix::zeros(r, r),
            nmat: DMatrix::zeros(r, n),
            vn: DVector::zeros(r),
            v2: DVector::zeros(n),
            xi: DVector::zeros(n),
            mu_t_xd1: DVector::zeros(r),
            tau_d: DVector::zeros(n),
            not_split: vec![0; r],
            task_conditioning: 1.0,
            split_conditioning: 1.0,
        }
    }
}

/// The primary task's rows: which tip coordinates they are, and the scratch of the task-space
/// quantities of one evaluation.
#[derive(Clone, Debug)]
pub(crate) struct TaskRows<const R: usize> {
    /// Number of task coordinates m ≤ R.
    pub m: usize,
    /// Row of the 6-D tip Jacobian (vx vy vz wx wy wz) that each task row is.
    pub sel: [usize; R],
    /// J₁ and J̇₁ (R × n, rows past m zero).
    pub j1: OMatrix<f64, Const<R>, Dyn>,
    pub j1dot: OMatrix<f64, Const<R>, Dyn>,
    /// Y = M⁻¹ J₁ᵀ (n × R).
    pub y: OMatrix<f64, Dyn, Const<R>>,
    /// J₁ M⁻¹ C − J̇₁ (R × n).
    pub a: OMatrix<f64, Const<R>, Dyn>,
    /// (J₁ M⁻¹ C − J̇₁) Zᵀ and μ_xn = Λ_x (J₁ M⁻¹ C − J̇₁) Zᵀ (R × r).
    pub az: OMatrix<f64, Const<R>, Dyn>,
    pub mu: OMatrix<f64, Const<R>, Dyn>,
    /// Task position x₁ and velocity ẋ₁ = J₁ q̇.
    pub x1: SVector<f64, R>,
    pub xd1: SVector<f64, R>,
    /// The columns a of J₁ that span the task (J_a invertible): the committed choice, and the
    /// one this evaluation made (committed with its result).
    pub split: [usize; R],
    pub candidate: [usize; R],
    /// For a three-row task of more than 8 joints (fewer search on the stack): row 0 of J₁ (n),
    /// then the 2 × 2 minors `P(b, c) = J₁[1,b]J₁[2,c] − J₁[2,b]J₁[1,c]` of rows 1, 2 (n × n,
    /// entry `n·b + c`, filled for b < c), shared by the C(n, 3) split candidates.
    minors: Vec<f64>,
}

impl<const R: usize> TaskRows<R> {
    /// Rows for the tip coordinates `sel[..m]` of a robot with `n` joints.
    pub fn new(sel: &[usize], n: usize) -> Self {
        let mut rows = [0; R];
        rows[..sel.len()].copy_from_slice(sel);
        let mut split = [0; R];
        for (i, s) in split.iter_mut().enumerate().take(sel.len()) {
            *s = i;
        }
        let r = n - sel.len();
        Self {
            m: sel.len(),
            sel: rows,
            j1: OMatrix::zeros_generic(Const::<R>, Dyn(n)),
            j1dot: OMatrix::zeros_generic(Const::<R>, Dyn(n)),
            y: OMatrix::zeros_generic(Dyn(n), Const::<R>),
            a: OMatrix::zeros_generic(Const::<R>, Dyn(n)),
            az: OMatrix::zeros_generic(Const::<R>, Dyn(r)),
            mu: OMatrix::zeros_generic(Const::<R>, Dyn(r)),
            x1: SVector::zeros(),
            xd1: SVector::zeros(),
            split,
            candidate: split,
            minors: if R == 3 && sel.len() == 3 && n > 8 {
                vec![0.0; n + n * n]
            } else {
                Vec::new()
            },
        }
    }

    /// The whole structure at (q, q̇). With `frame` = (R̂, ν_ω), the task rows are in the axes of
    /// the target frame R̂ turning at ν_ω (world): J₁ = R̂ᵀJ, J̇₁ = R̂ᵀ(J̇ − S(ν_ω)J).
    #[allow(clippy::too_many_arguments)]
    pub fn evaluate(
        &mut self,
        sh: &mut Shared,
        model: &RobotModel,
        sp: &SingularityParams,
        q: &[f64],
        qd: &[f64],
        frame: Option<(&UnitQuaternion<f64>, &Vector3<f64>)>,
        levels: Option<&mut Hierarchy>,
    ) -> Result<(), ControlError> {
        compute_all_terms(model, &mut sh.data, q, qd);
        match frame {
            None => self.select_rows(&sh.data),
            Some((r, nu)) => self.select_rotated_rows(&sh.data, r, nu),
        }
        sh.chol_m.as_mut_slice().copy_from_slice(sh.data.mass_matrix.as_slice());
        cholesky_in_place(&mut sh.chol_m, model.nq()).map_err(|e| ControlError::MassMatrix {
            pivot: e.pivot,
            value: e.value,
        })?;
        if let Some(h) = levels {
            // More than two levels: the primary's rows feed the r-level structure.
            self.task_position(&sh.data);
            let lambda_x = self.task_inertia(sh, sp);
            let qdv = DVectorView::from_slice(qd, qd.len());
            self.xd1 = SVector::zeros();
            self.xd1.gemv(1.0, &self.j1, &qdv, 0.0);
            let w = sh.task_conditioning;
            return h.evaluate(sh, model, sp, qd, (&self.j1, &self.j1dot, &self.y, &lambda_x, self.m), w);
        }
        self.choose_split(model.nq());
        self.task_position(&sh.data);
        let lambda_x = self.task_inertia(sh, sp);
        self.null_space_base(sh, sp);
        let mut split = [0; R];
        split[..self.m].copy_from_slice(&self.candidate[..self.m]);
        split[..self.m].sort_unstable();
        null_space_projection(sh, Some(&split[..self.m]))?;
        self.velocities(sh, qd);
        self.decoupling(sh, &lambda_x);
        Ok(())
    }

    /// J₁ and J̇₁: the task rows of the tip Jacobian and of its derivative.
    fn select_rows(&mut self, data: &Data) {
        let (jac, jac_dot) = (data.jacobian.as_slice(), data.jacobian_dot.as_slice());
        let (j1, j1dot) = (self.j1.as_mut_slice(), self.j1dot.as_mut_slice());
        // Column j of J₁ holds rows `sel` of column j of J (6 rows).
        for (j, (col, col_dot)) in j1.chunks_exact_mut(R).zip(j1dot.chunks_exact_mut(R)).enumerate() {
            for (row, &c) in self.sel.iter().enumerate().take(self.m) {
                col[row] = jac[j * 6 + c];
                col_dot[row] = jac_dot[j * 6 + c];
            }
        }
    }

    /// J₁ and J̇₁ in the axes of the frame R̂ turning at ν (world).
    fn select_rotated_rows(&mut self, data: &Data, r: &UnitQuaternion<f64>, nu: &Vector3<f64>) {
        let rt = r.inverse().to_rotation_matrix();
        for j in 0..data.nq() {
            let (c, cd) = (data.jacobian.column(j), data.jacobian_dot.column(j));
            let (v, w) = (Vector3::new(c[0], c[1], c[2]), Vector3::new(c[3], c[4], c[5]));
            let (vd, wd) = (Vector3::new(cd[0], cd[1], cd[2]), Vector3::new(cd[3], cd[4], cd[5]));
            let rotated = [rt * v, rt * w];
            let rotated_dot = [rt * (vd - nu.cross(&v)), rt * (wd - nu.cross(&w))];
            for (row, &k) in self.sel.iter().enumerate().take(self.m) {
                self.j1[(row, j)] = rotated[k / 3][k % 3];
                self.j1dot[(row, j)] = rotated_dot[k / 3][k % 3];
            }
        }
    }

    /// The task coordinates of the tip (translation rows; rotation rows have none).
    fn task_position(&mut self, data: &Data) {
        self.x1 = self.coordinates(data);
    }

    /// x₁ of the tip placement in `data` (translation rows; rotation rows have none).
    pub fn coordinates(&self, data: &Data) -> SVector<f64, R> {
        let p_tip = data.tip_placement.translation.vector;
        let mut x1 = SVector::zeros();
        for i in 0..self.m {
            if self.sel[i] < 3 {
                x1[i] = p_tip[self.sel[i]];
            }
        }
        x1
    }

    /// `|det J_a|` of the split `cols`.
    #[inline(always)]
    fn split_determinant(&self, cols: &[usize; R]) -> f64 {
        if self.m <= 3 {
            let mut a = [[0.0; 3]; 3];
            for (i, row) in a.iter_mut().enumerate() {
                row[i] = 1.0;
            }
            for (c, &col) in cols.iter().enumerate().take(self.m) {
                for (r, row) in a.iter_mut().enumerate().take(self.m) {
                    row[c] = self.j1[(r, col)];
                }
            }
            return super::small::det3(&a).abs();
        }
        let mut ja = [[0.0; R]; R];
        for (c, &col) in cols.iter().enumerate().take(self.m) {
            for (r, row) in ja.iter_mut().enumerate().take(self.m) {
                row[c] = self.j1[(r, col)];
            }
        }
        super::small::det_by_elimination(&mut ja, self.m).abs()
    }

    /// Picks the m columns `a` of J₁ for the null-space base `Zᵀ = [−J_a⁻¹ J_b ; I]`: the best
    /// conditioned split, switching from the committed one only when another is better by a
    /// factor 2 (so the base stays smooth within a configuration region).
    fn choose_split(&mut self, n: usize) {
        if R == 3 && self.m == 3 {
            return self.choose_split_by_minors(n);
        }
        let by_cramer = if self.m > 3 && n == self.m + 1 {
            self.split_by_cramer()
        } else {
            None
        };
        self.candidate = by_cramer.unwrap_or_else(|| self.search_split(n));
    }

    /// The split of [`Self::choose_split`], each candidate's determinant by elimination.
    fn search_split(&self, n: usize) -> [usize; R] {
        let current = self.split_determinant(&self.split);
        let mut best = (current, self.split);
        let mut cand = [0usize; R];
        let mut k = combinations(self.m, n);
        while k.next(&mut cand) {
            let d = self.split_determinant(&cand);
            if d > best.0 {
                best = (d, cand);
            }
        }
        if best.0 > 2.0 * current { best.1 } else { self.split }
    }

    /// [`Self::choose_split`] with one joint more than task rows (a full-pose task on a 7-joint
    /// arm): each other candidate is the committed split J_a with one of its columns c traded
    /// for the remaining column b, and by Cramer's rule `|det| = |det J_a| |y_c|` with
    /// `J_a y = b`. One elimination with a right-hand side thus replaces the m + 2 determinants
    /// of the search; `|det J_a|` is the search's own to the bit (the same elimination), the
    /// others agree with the search's to about cond(J_a)·ε relative (J_a is the committed split,
    /// whose |det| is at least half the best candidate's), so the choice is the search's but
    /// where two candidates, or the best one and 2 |det J_a|, agree that closely. `None` (the
    /// search decides) where that could fail: |det J_a| zero, subnormal or not finite, or y not
    /// finite.
    fn split_by_cramer(&self) -> Option<[usize; R]> {
        let m = self.m;
        let other = (0..=m).find(|j| !self.split[..m].contains(j))?;
        let (mut a, mut b) = ([[0.0; R]; R], [0.0; R]);
        for (r, (row, rhs)) in a.iter_mut().zip(&mut b).enumerate().take(m) {
            for (x, &col) in row.iter_mut().zip(&self.split).take(m) {
                *x = self.j1[(r, col)];
            }
            *rhs = self.j1[(r, other)];
        }
        let det = super::small::solve_by_elimination(&mut a, &mut b, m);
        let current = det.abs();
        let finite = b[..m].iter().all(|y| y.is_finite());
        if !((f64::MIN_POSITIVE..f64::INFINITY).contains(&current) && finite) {
            return None;
        }
        // The search's order (lexicographic subsets): the candidate without column m first,
        // down to the one without column 0; the committed split itself never beats itself.
        let mut best = (current, self.split);
        for missing in (0..=m).rev().filter(|&x| x != other) {
            let c = self.split[..m].iter().position(|&s| s == missing)?;
            let d = (det * b[c]).abs();
            if d > best.0 {
                let mut cand = [0usize; R];
                for (slot, j) in cand.iter_mut().zip((0..=m).filter(|&j| j != missing)) {
                    *slot = j;
                }
                best = (d, cand);
            }
        }
        Some(if best.0 > 2.0 * current { best.1 } else { self.split })
    }

    /// [`Self::choose_split`] for three rows: `|det J_a|` of the columns a < b < c by the
    /// cofactors of row 0, `J₁[0,a]P(b,c) − J₁[0,b]P(a,c) + J₁[0,c]P(a,b)` — operation for
    /// operation [`super::small::det3`], so the same bits and the same choice — with each 2 × 2
    /// minor of rows 1, 2 computed once instead of once per candidate.
    fn choose_split_by_minors(&mut self, n: usize) {
        let current = self.split_determinant(&self.split);
        let mut committed = [0; 3];
        committed.copy_from_slice(&self.split[..3]);
        let (cols, best) = (self.j1.as_slice(), (current, committed));
        let (d, abc) = match n {
            3 => best_split_by_minors::<3>(cols, best),
            4 => best_split_by_minors::<4>(cols, best),
            5 => best_split_by_minors::<5>(cols, best),
            6 => best_split_by_minors::<6>(cols, best),
            7 => best_split_by_minors::<7>(cols, best),
            8 => best_split_by_minors::<8>(cols, best),
            _ => best_split_by_minors_dyn(cols, n, &mut self.minors, best),
        };
        self.candidate = self.split;
        if d > 2.0 * current {
            self.candidate[..3].copy_from_slice(&abc);
        }
    }

    /// Y = M⁻¹J₁ᵀ and Λ_x = (J₁M⁻¹J₁ᵀ + λI)⁻¹, λ > 0 only near singularities.
    fn task_inertia(&mut self, sh: &mut Shared, sp: &SingularityParams) -> SMatrix<f64, R, R> {
        let n = sh.data.nq();
        let j1 = self.j1.as_slice();
        for (i, col) in self.y.as_mut_slice().chunks_exact_mut(n).enumerate() {
            for (j, y) in col.iter_mut().enumerate() {
                *y = j1[j * R + i];
            }
        }
        cholesky_solve_matrix(&sh.chol_m, &mut self.y);
        let mut gx = SMatrix::<f64, R, R>::zeros();
        gemm_by_columns(&mut gx, 1.0, &self.j1, &self.y, 0.0);
        for i in self.m..R {
            gx[(i, i)] = 1.0;
        }
        let (lambda_x, w) = damped_spd_inverse(&gx, self.m, sp.threshold, sp.max_damping);
        sh.task_conditioning = w;
        lambda_x
    }

    /// Zᵀ = [−J_a^# J_b ; I] with J_a^# = (J_aᵀJ_a + λI)⁻¹J_aᵀ (λ > 0 only near singularities).
    fn null_space_base(&mut self, sh: &mut Shared, sp: &SingularityParams) {
        let (m, n) = (self.m, sh.data.nq());
        let split = self.candidate;
        let mut k = 0;
        for j in 0..n {
            if !split[..m].contains(&j) {
                sh.not_split[k] = j;
                k += 1;
            }
        }
        let mut ja = SMatrix::<f64, R, R>::identity();
        for (c, &col) in split.iter().enumerate().take(m) {
            for rr in 0..m {
                ja[(rr, c)] = self.j1[(rr, col)];
            }
        }
        // J_aᵀJ_a and (J_aᵀJ_a + λI)⁻¹J_aᵀ through the crate's kernel that does nalgebra's gemm
        // term by term (the same bits as nalgebra's `*`, without its generic product's call).
        let jat = ja.transpose();
        let mut gram = SMatrix::<f64, R, R>::zeros();
        gemm_slice(gram.as_mut_slice(), 1.0, jat.as_slice(), ja.as_slice(), 0.0, R, R);
        for i in m..R {
            gram[(i, i)] = 1.0;
        }
        let (gram_inv, w) = damped_spd_inverse(&gram, m, sp.threshold, sp.max_damping);
        sh.split_conditioning = w;
        let mut ja_pinv = SMatrix::<f64, R, R>::zeros();
        gemm_slice(ja_pinv.as_mut_slice(), 1.0, gram_inv.as_slice(), jat.as_slice(), 0.0, R, R);
        debug_assert_eq!(sh.zt.ncols(), n - m, "Zᵀ: one column per joint outside the split");
        let zt = sh.zt.as_mut_slice();
        zt.fill(0.0);
        let j1 = self.j1.as_slice();
        for (kk, zk) in zt.chunks_exact_mut(n).enumerate() {
            let col = sh.not_split[kk];
            zk[col] = 1.0;
            let jb = SVector::<f64, R>::from_fn(|i, _| if i < m { j1[col * R + i] } else { 0.0 });
            let mut x = SVector::<f64, R>::zeros();
            gemv_slice(x.as_mut_slice(), 1.0, ja_pinv.as_slice(), jb.as_slice(), 0.0);
            for i in 0..m {
                zk[split[i]] = -x[i];
            }
        }
    }

    /// ẋ₁ = J₁ q̇, v_n = N q̇, v₂ = Zᵀ v_n, ξ = q̇ − v₂.
    fn velocities(&mut self, sh: &mut Shared, qd: &[f64]) {
        gemv_slice(self.xd1.as_mut_slice(), 1.0, self.j1.as_slice(), qd, 0.0);
        gemv_slice(sh.vn.as_mut_slice(), 1.0, sh.nmat.as_slice(), qd, 0.0);
        gemv_slice(sh.v2.as_mut_slice(), 1.0, sh.zt.as_slice(), sh.vn.as_slice(), 0.0);
        difference(sh.xi.as_mut_slice(), qd, sh.v2.as_slice());
    }

    /// τ_d = J₁ᵀ μ_xn v_n − Nᵀ μ_xnᵀ ẋ₁ with μ_xn = Λ_x (J₁ M⁻¹ C − J̇₁) Zᵀ: the skew form of
    /// the coupling blocks of μ_e (μ_nx = −μ_xnᵀ), which does no work for any μ_xn.
    fn decoupling(&mut self, sh: &mut Shared, lambda_x: &SMatrix<f64, R, R>) {
        gemm_tr_by_columns(&mut self.a, 1.0, &self.y, &sh.data.coriolis_matrix, 0.0);
        for (a, jd) in self.a.as_mut_slice().iter_mut().zip(self.j1dot.as_slice()) {
            *a -= jd;
        }
        gemm_by_columns(&mut self.az, 1.0, &self.a, &sh.zt, 0.0);
        gemm_by_columns(&mut self.mu, 1.0, lambda_x, &self.az, 0.0);
        let mut mu_vn = SVector::<f64, R>::zeros();
        gemv_slice(mu_vn.as_mut_slice(), 1.0, self.mu.as_slice(), sh.vn.as_slice(), 0.0);
        sh.tau_d.gemv_tr(1.0, &self.j1, &mu_vn, 0.0);
        sh.mu_t_xd1.gemv_tr(1.0, &self.mu, &self.xd1, 0.0);
        let r = sh.nmat.nrows();
        gemm_tr_slice(sh.tau_d.as_mut_slice(), -1.0, sh.nmat.as_slice(), sh.mu_t_xd1.as_slice(), 1.0, r);
    }
}

/// [`best_split_by_minors`] for any number of joints n, with its minors in `minors` (row 0 of
/// J₁, then `P(b, c)` at `n·b + c`).
fn best_split_by_minors_dyn(cols: &[f64], n: usize, minors: &mut [f64], mut best: (f64, [usize; 3])) -> (f64, [usize; 3]) {
    let (row0, minors) = minors.split_at_mut(n);
    for (x, col) in row0.iter_mut().zip(cols.chunks_exact(3)) {
        *x = col[0];
    }
    for (b, row) in minors.chunks_exact_mut(n).enumerate() {
        let (r1b, r2b) = (cols[b * 3 + 1], cols[b * 3 + 2]);
        for (p, col) in row.iter_mut().zip(cols.chunks_exact(3)).skip(b + 1) {
            *p = r1b * col[2] - r2b * col[1];
        }
    }
    let (row0, minors) = (&*row0, &*minors);
    for a in 0..n {
        let pa = &minors[a * n..a * n + n];
        for b in a + 1..n {
            let pb = &minors[b * n..b * n + n];
            let (ja, jb, pab) = (row0[a], row0[b], pa[b]);
            let tail = pb[b + 1..].iter().zip(&pa[b + 1..]).zip(&row0[b + 1..]);
            for (c, ((pbc, pac), jc)) in tail.enumerate() {
                let d = (ja * pbc - jb * pac + jc * pab).abs();
                if d > best.0 {
                    best = (d, [a, b, b + 1 + c]);
                }
            }
        }
    }
    best
}

/// The best of the C(N, 3) splits of a three-row J₁ (`j`: column-major, 3 × N) against `best`
/// (the committed one): the first largest `|J₁[0,a]P(b,c) − J₁[0,b]P(a,c) + J₁[0,c]P(a,b)|` in
/// the order a < b < c, exactly as [`TaskRows::choose_split_by_minors`] forms it, unrolled.
#[inline(always)]
fn best_split_by_minors<const N: usize>(j: &[f64], mut best: (f64, [usize; 3])) -> (f64, [usize; 3]) {
    // A copy of a known size: the indexing below needs no bounds checks (N ≤ 8).
    let j: [f64; 24] = std::array::from_fn(|k| if k < 3 * N { j[k] } else { 0.0 });
    let row0: [f64; N] = std::array::from_fn(|c| j[3 * c]);
    let mut p = [[0.0; N]; N];
    for b in 0..N {
        let (r1b, r2b) = (j[3 * b + 1], j[3 * b + 2]);
        for c in b + 1..N {
            p[b][c] = r1b * j[3 * c + 2] - r2b * j[3 * c + 1];
        }
    }
    // Every determinant first (free of branches, so the compiler can pair them), then the
    // first largest in the same order.
    let mut dets = [0.0; 56];
    let mut k = 0;
    for a in 0..N {
        for b in a + 1..N {
            for c in b + 1..N {
                dets[k] = (row0[a] * p[b][c] - row0[b] * p[a][c] + row0[c] * p[a][b]).abs();
                k += 1;
            }
        }
    }
    let mut first = None;
    for (k, &d) in dets[..k].iter().enumerate() {
        if d > best.0 {
            best.0 = d;
            first = Some(k);
        }
    }
    if let Some(first) = first {
        best.1 = nth_split::<N>(first);
    }
    best
}

/// The `k`-th split a < b < c of N columns in lexicographic order.
#[inline(always)]
fn nth_split<const N: usize>(mut k: usize) -> [usize; 3] {
    for a in 0..N {
        for b in a + 1..N {
            let count = N - b - 1;
            if k < count {
                return [a, b, b + 1 + k];
            }
            k -= count;
        }
    }
    unreachable!("split index out of range")
}

/// Λ_n = Z M Zᵀ (factorised) and N = Λ_n⁻¹ Z M. `split`: the columns a of J₁ in increasing
/// order when Zᵀ has the form `[−J_a^# J_b ; I]` (every other entry an exact zero).
pub(crate) fn null_space_projection(sh: &mut Shared, split: Option<&[usize]>) -> Result<(), ControlError> {
    let r = sh.zt.ncols();
    match split {
        Some(split) if sh.zt.nrows() < 8 => z_times_mass(sh, split),
        _ => gemm_tr_by_columns(&mut sh.zm, 1.0, &sh.zt, &sh.data.mass_matrix, 0.0),
    }
    gemm_by_columns(&mut sh.chol_ln, 1.0, &sh.zm, &sh.zt, 0.0);
    cholesky_in_place(&mut sh.chol_ln, r).map_err(|e| ControlError::NullSpaceInertia {
        pivot: e.pivot,
        value: e.value,
    })?;
    sh.nmat.as_mut_slice().copy_from_slice(sh.zm.as_slice());
    cholesky_solve_matrix(&sh.chol_ln, &mut sh.nmat);
    Ok(())
}

/// `Z M`, entry by entry the dot products `(Zᵀ)ᵢ · Mₖ` of nalgebra's `gemm_tr` (from +0, term
/// by term in increasing row, for fewer than 8 rows), without the terms of the exact zeros of
/// Zᵀ: a sum from +0 is never −0, so adding `+0 · Mⱼₖ` (±0, M finite: its Cholesky factor
/// exists) leaves it unchanged, and `1 · Mⱼₖ` is `Mⱼₖ`. The same bits, with m + 1 terms of n.
/// Row i of ZM is summed as a whole, `Σⱼ Zᵀⱼᵢ Mⱼ`, along the columns Mⱼ (= rows: CRBA fills M
/// symmetric to the bit).
fn z_times_mass(sh: &mut Shared, split: &[usize]) {
    let n = sh.zt.nrows();
    let (m, zt, unit) = (sh.data.mass_matrix.as_slice(), sh.zt.as_slice(), sh.not_split.as_slice());
    let zm = sh.zm.as_mut_slice();
    match n {
        1 => z_times_mass_fixed::<1>(m, zt, unit, split, zm),
        2 => z_times_mass_fixed::<2>(m, zt, unit, split, zm),
        3 => z_times_mass_fixed::<3>(m, zt, unit, split, zm),
        4 => z_times_mass_fixed::<4>(m, zt, unit, split, zm),
        5 => z_times_mass_fixed::<5>(m, zt, unit, split, zm),
        6 => z_times_mass_fixed::<6>(m, zt, unit, split, zm),
        7 => z_times_mass_fixed::<7>(m, zt, unit, split, zm),
        _ => unreachable!("fewer than 8 joints"),
    }
}

#[inline(always)]
fn z_times_mass_fixed<const N: usize>(m: &[f64], zt: &[f64], unit: &[usize], split: &[usize], zm: &mut [f64]) {
    let r = unit.len();
    let cols: [&[f64; N]; N] = std::array::from_fn(|j| m[j * N..j * N + N].try_into().expect("N × N"));
    for (i, (zti, &u)) in zt.chunks_exact(N).zip(unit).enumerate() {
        let zti: &[f64; N] = zti.try_into().expect("N rows");
        let mut acc = [0.0; N];
        let mut add = |j: usize| {
            let (c, mj) = (zti[j], cols[j]);
            for (a, x) in acc.iter_mut().zip(mj) {
                *a += c * x;
            }
        };
        // The rows of column i that are not exact zeros, in increasing order: the split and u.
        let mut placed = false;
        for &a in split {
            if !placed && u < a {
                add(u);
                placed = true;
            }
            add(a);
        }
        if !placed {
            add(u);
        }
        for (k, a) in acc.iter().enumerate() {
            zm[k * r + i] = *a;
        }
    }
}

/// The m-element subsets of 0..n in lexicographic order, without allocating.
pub(crate) struct Combinations {
    m: usize,
    n: usize,
    idx: [usize; 6],
    started: bool,
}

fn combinations(m: usize, n: usize) -> Combinations {
    Combinations {
        m,
        n,
        idx: [0; 6],
        started: false,
    }
}

impl Combinations {
    /// Writes the next subset into `out[..m]`; false when there is none left.
    fn next<const R: usize>(&mut self, out: &mut [usize; R]) -> bool {
        let m = self.m;
        if !self.started {
            self.started = true;
            if m > self.n {
                return false;
            }
            for i in 0..m {
                self.idx[i] = i;
            }
        } else {
            // Rightmost index that can still move right.
            let mut i = m;
            loop {
                if i == 0 {
                    return false;
                }
                i -= 1;
                if self.idx[i] < self.n - m + i {
                    break;
                }
            }
            self.idx[i] += 1;
            for k in i + 1..m {
                self.idx[k] = self.idx[k - 1] + 1;
            }
        }
        // A fixed-length copy (entries past m are unused): a variable-length one is a memcpy call.
        let k = const { if R < 6 { R } else { 6 } };
        out[..k].copy_from_slice(&self.idx[..k]);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The unrolled split search is the general one: the same determinant bits and the same
    /// choice, for 3 to 8 joints, with ties (repeated and zero columns) among the candidates.
    #[test]
    fn unrolled_split_search_equals_the_general_one() {
        fn check<const N: usize>(rng: &mut crate::rng::SplitMix64) {
            let mut j = vec![0.0; 3 * N];
            for x in j.iter_mut() {
                *x = match rng.next_u64() % 6 {
                    0 => 0.0,
                    1 => 1.0,
                    _ => rng.range((-1.0, 1.0)),
                };
            }
            if N > 3 && rng.next_u64().is_multiple_of(2) {
                let (a, b) = j.split_at_mut(3);
                b[..3].copy_from_slice(a);
            }
            let start = (rng.range((0.0, 0.3)), [0, 1, 2]);
            let mut minors = vec![0.0; N + N * N];
            let want = best_split_by_minors_dyn(&j, N, &mut minors, start);
            let got = best_split_by_minors::<N>(&j, start);
            assert_eq!((got.0.to_bits(), got.1), (want.0.to_bits(), want.1), "{N} joints");
        }
        let mut rng = crate::rng::SplitMix64(5);
        for _ in 0..200 {
            check::<3>(&mut rng);
            check::<4>(&mut rng);
            check::<5>(&mut rng);
            check::<6>(&mut rng);
            check::<7>(&mut rng);
            check::<8>(&mut rng);
        }
    }

    /// The split by Cramer's rule (one joint more than rows) makes the search's choice: on
    /// random Jacobians of 4 to 6 rows, from every committed split, with one column nearly a
    /// multiple of another (ill-conditioned candidates) in a third of them; and it leaves a
    /// singular or non-finite committed split to the search.
    #[test]
    fn split_by_cramer_equals_the_search() {
        let mut rng = crate::rng::SplitMix64(11);
        let (mut decided, mut switched) = (0, 0);
        for m in 4..=6 {
            let n = m + 1;
            let mut rows = TaskRows::<6>::new(&(0..m).collect::<Vec<_>>(), n);
            for trial in 0..300 {
                for x in rows.j1.iter_mut() {
                    *x = rng.range((-1.0, 1.0));
                }
                if trial % 3 == 0 {
                    let (a, b) = ((rng.next_u64() % n as u64) as usize, (rng.next_u64() % n as u64) as usize);
                    let scale = rng.range((-2.0, 2.0));
                    for r in 0..6 {
                        rows.j1[(r, b)] = scale * rows.j1[(r, a)] + 1e-9 * rows.j1[(r, b)];
                    }
                }
                for missing in 0..n {
                    let mut split = [0; 6];
                    for (slot, j) in split.iter_mut().zip((0..n).filter(|&j| j != missing)) {
                        *slot = j;
                    }
                    rows.split = split;
                    let search = rows.search_split(n);
                    if let Some(got) = rows.split_by_cramer() {
                        assert_eq!(got, search, "m = {m}, trial {trial}, split without {missing}");
                        decided += 1;
                        switched += usize::from(got != split);
                    }
                    // The step's own entry takes the fast path or the search, with the same result.
                    rows.choose_split(n);
                    assert_eq!(rows.candidate, search, "m = {m}, trial {trial}, choose_split");
                }
            }
            // A committed split with a zero column (singular) and one with a NaN go to the search.
            rows.split = [0, 1, 2, 3, 4, 5];
            for bad in [0.0, f64::NAN] {
                for r in 0..6 {
                    rows.j1[(r, 0)] = bad;
                }
                assert_eq!(rows.split_by_cramer(), None, "m = {m}, column 0 = {bad}");
            }
        }
        assert!(decided > 5000 && switched > 1000, "{decided} decided, {switched} switched");
    }

    /// Exact ties go to the first candidate in the search's order, as in the search; a committed
    /// split with a subnormal pivot (y overflows) is left to the search.
    #[test]
    fn split_by_cramer_ties_and_tiny_pivots() {
        let mut rows = TaskRows::<6>::new(&[0, 1, 2, 3], 5);
        // J_a = diag(¼, ¼, 1, 1), b = (1, 1, 0, 0): dropping column 0 or 1 both give |det| 1/4.
        for (j, col) in [
            [0.25, 0.0, 0.0, 0.0],
            [0.0, 0.25, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [1.0, 1.0, 0.0, 0.0],
        ]
        .iter()
        .enumerate()
        {
            for (r, &x) in col.iter().enumerate() {
                rows.j1[(r, j)] = x;
            }
        }
        rows.split = [0, 1, 2, 3, 0, 0];
        assert_eq!(rows.search_split(5), [0, 2, 3, 4, 0, 0]);
        assert_eq!(rows.split_by_cramer(), Some([0, 2, 3, 4, 0, 0]));
        // det J_a = 1e-310: y = J_a⁻¹ b overflows; the search picks [0, 1, 3, 4] (|det| 2).
        let eps = 1e-310;
        rows.j1.fill(0.0);
        for (j, col) in [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 2.0, eps],
            [0.0, 0.0, 0.0, 1.0],
        ]
        .iter()
        .enumerate()
        {
            for (r, &x) in col.iter().enumerate() {
                rows.j1[(r, j)] = x;
            }
        }
        assert_eq!(rows.split_by_cramer(), None);
        rows.choose_split(5);
        assert_eq!(rows.candidate, [0, 1, 3, 4, 0, 0]);
    }

    /// Z M without the exact zeros of Zᵀ equals nalgebra's `gemm_tr` over all of it to the bit,
    /// for every split of every size up to 7 joints, with zeros of both signs in M and in the
    /// split block.
    #[test]
    fn z_times_mass_equals_the_full_product_to_the_bit() {
        let mut rng = crate::rng::SplitMix64(3);
        let pick = |rng: &mut crate::rng::SplitMix64| match rng.next_u64() % 6 {
            0 => 0.0,
            1 => -0.0,
            _ => rng.range((-2.0, 2.0)),
        };
        for n in 2..8 {
            for m in 1..n {
                for _ in 0..30 {
                    let mut mass = DMatrix::zeros(n, n);
                    for i in 0..n {
                        for j in 0..=i {
                            let x = pick(&mut rng);
                            mass[(i, j)] = x;
                            mass[(j, i)] = x;
                        }
                    }
                    let mut split: Vec<usize> = (0..n).collect();
                    for i in (1..n).rev() {
                        split.swap(i, (rng.next_u64() % (i as u64 + 1)) as usize);
                    }
                    let (split, unit) = split.split_at(m);
                    let mut sorted = split.to_vec();
                    sorted.sort_unstable();
                    let r = n - m;
                    let mut zt = DMatrix::zeros(n, r);
                    for (k, &u) in unit.iter().enumerate() {
                        zt[(u, k)] = 1.0;
                        for &a in split {
                            zt[(a, k)] = pick(&mut rng);
                        }
                    }
                    let mut want = DMatrix::zeros(r, n);
                    want.gemm_tr(1.0, &zt, &mass, 0.0);
                    let mut got = DMatrix::zeros(r, n);
                    match n {
                        2 => z_times_mass_fixed::<2>(mass.as_slice(), zt.as_slice(), unit, &sorted, got.as_mut_slice()),
                        3 => z_times_mass_fixed::<3>(mass.as_slice(), zt.as_slice(), unit, &sorted, got.as_mut_slice()),
                        4 => z_times_mass_fixed::<4>(mass.as_slice(), zt.as_slice(), unit, &sorted, got.as_mut_slice()),
                        5 => z_times_mass_fixed::<5>(mass.as_slice(), zt.as_slice(), unit, &sorted, got.as_mut_slice()),
                        6 => z_times_mass_fixed::<6>(mass.as_slice(), zt.as_slice(), unit, &sorted, got.as_mut_slice()),
                        _ => z_times_mass_fixed::<7>(mass.as_slice(), zt.as_slice(), unit, &sorted, got.as_mut_slice()),
                    }
                    let bits = |x: &DMatrix<f64>| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&got), bits(&want), "n {n}, split {split:?}");
                }
            }
        }
    }

    #[test]
    fn combinations_in_lexicographic_order() {
        let mut c = combinations(2, 4);
        let mut out = [0usize; 3];
        let mut all = Vec::new();
        while c.next(&mut out) {
            all.push([out[0], out[1]]);
        }
        assert_eq!(all, vec![[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]]);
        let mut c = combinations(1, 3);
        let mut n = 0;
        while c.next(&mut out) {
            n += 1;
        }
        assert_eq!(n, 3);
    }
}
