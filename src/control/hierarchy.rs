//! More than two priority levels (`hierarchy.md`): the middle Cartesian levels `i = 2 … r−1`
//! between the primary task (level 1) and the joint posture (level r).
//!
//! ```text
//! J̄_1 = J_1,   J̄_i = J_i P_iᵀ = J_i − Σ_{k<i} J_i M⁻¹J̄_kᵀ Λ̄_k J̄_k     (Gram–Schmidt in M⁻¹)
//! Λ̄_i = (J̄_i M⁻¹ J̄_iᵀ)⁻¹,   Y_i = M⁻¹ J̄_iᵀ,   τ_i = P_i J_iᵀ F_i = J̄_iᵀ F_i
//! v_i = J̄_i q̇,   ξ_i = J_i q̇ − v_i,   dx̂_i/dt = v_i + α_i (ξ_i + ρ_i (x_i − x̂_i))
//! F_i = −(K_ic + σ_i K_id(t)) x̃_i − D_i v_i   (x̃_i = x̂_i − x_id; rotations: the quaternion spring)
//! Z_r: null space base of J^A_r = [J_1; …; J_{r−1}],  N_r = (Z_r M Z_rᵀ)⁻¹ Z_r M
//! τ_d = Σ_{i<j} (J_e,iᵀ μ_ij w_j − J_e,jᵀ μ_ijᵀ v_i),  μ_ij = Λ̄_i (J̄_i M⁻¹C − J̄̇_i) [J_e⁻¹]_j
//! ```
//!
//! `J̄̇_i` is the exact time derivative of the recursion (with `Ṁ = C + Cᵀ`), so the decoupling
//! needs no finite difference; its accuracy only matters for decoupling, never for passivity:
//! `τ_d` is workless by its skew form whatever `μ` is, and each level's torque is dual to its
//! own flow `v_i`. Tank flows: `β v_iᵀD_i v_i` (refill), `−σ_i v_iᵀF_i,var` (the variable
//! stiffness), `α_i w_iᵀF_i,c` (the projection), all on the joint posture's tank.
//!
//! With no middle level nothing here runs: the paper's two-level law is unchanged to the bit.

use super::ControlError;
use super::diagnostics::Diagnostics;
use super::orientation;
use super::params::{ControllerParams, SingularityParams};
use super::small::gemm_by_columns;
use super::state::{ControllerState, FlowScales};
use super::structure::Shared;
use super::targets::quaternion_rate;
use crate::error::FieldError;
use crate::model::dynamics::frame_jacobian_at;
use crate::model::linalg::{cholesky_in_place, cholesky_solve_matrix};
use crate::model::{Data, RobotModel};
use nalgebra::{DMatrix, DVector, DVectorView, Isometry3, Matrix3, Matrix6xX, Quaternion, UnitQuaternion, Vector3};

/// The primary task's J₁, J̇₁ (R × n), Y₁ = M⁻¹J₁ᵀ (n × R), damped Λ_x (R × R), and its m.
pub(crate) type PrimaryRows<'a, const R: usize> = (
    &'a nalgebra::OMatrix<f64, nalgebra::Const<R>, nalgebra::Dyn>,
    &'a nalgebra::OMatrix<f64, nalgebra::Const<R>, nalgebra::Dyn>,
    &'a nalgebra::OMatrix<f64, nalgebra::Dyn, nalgebra::Const<R>>,
    &'a nalgebra::SMatrix<f64, R, R>,
    usize,
);

/// One middle level's fixed description (its gains that can be commanded are [`LevelGains`]).
#[derive(Clone, Debug)]
pub(crate) struct Level {
    /// The frame of the model the level controls.
    pub frame: usize,
    /// Rows of the frame's 6-D Jacobian (translations first, then 3, 4, 5).
    pub sel: Vec<usize>,
    /// Number of translational rows; whether the three rotation rows follow.
    pub mt: usize,
    pub rot: bool,
    /// Target position (mt) and orientation.
    pub x_d: DVector<f64>,
    pub r_d: UnitQuaternion<f64>,
    /// Weights of the variable stiffness (translations; rotations, target frame).
    pub k_w: DVector<f64>,
    pub k_ow: Matrix3<f64>,
    /// D_i (m × m, world axes; translations then rotations).
    pub d: DMatrix<f64>,
    pub rho: f64,
    /// Where the level's internal state starts in `ControllerState::level_state`.
    pub offset: usize,
}

impl Level {
    /// Rows of the level.
    pub fn m(&self) -> usize {
        self.sel.len()
    }
    /// Entries of the level's internal state: the positions, then a quaternion (w, i, j, k).
    pub fn state_len(&self) -> usize {
        self.mt + if self.rot { 4 } else { 0 }
    }
}

/// A middle level's constant stiffnesses: what [`crate::Controller::set_stiffness`] commands.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct LevelGains {
    pub k_c: DVector<f64>,
    pub k_oc: Matrix3<f64>,
}

/// The scratch of one level ℓ of an evaluation (ℓ = 0 is the primary task).
#[derive(Clone, Debug)]
struct Rows {
    /// J, J̇ (m × n), and J̄, J̄̇.
    j: DMatrix<f64>,
    jd: DMatrix<f64>,
    jbar: DMatrix<f64>,
    jbar_dot: DMatrix<f64>,
    /// Y = M⁻¹J̄ᵀ and Ẏ (n × m).
    y: DMatrix<f64>,
    yd: DMatrix<f64>,
    /// Λ̄ and dΛ̄/dt (m × m); the Gram matrix and its factor.
    lambda: DMatrix<f64>,
    lambda_dot: DMatrix<f64>,
    gram: DMatrix<f64>,
    factor: DMatrix<f64>,
    /// A = J̄ M⁻¹ C − J̄̇ (m × n).
    a: DMatrix<f64>,
    /// v = J̄ q̇ and ẋ = J q̇ (m).
    v: DVector<f64>,
    xd: DVector<f64>,
    /// m-sized scratch of the decoupling (Λ̄ times a task vector; A s).
    lambda_x: DVector<f64>,
    a_s: DVector<f64>,
    /// Per level k above: J Y_k, B = J Y_k Λ̄_k, and J̇ Y_k + J Ẏ_k, Ḃ (m × m_k).
    jy: Vec<DMatrix<f64>>,
    b: Vec<DMatrix<f64>>,
    jy_dot: Vec<DMatrix<f64>>,
    b_dot: Vec<DMatrix<f64>>,
    /// m × m scratch.
    tmp: DMatrix<f64>,
    /// det of the undamped Gram matrix, tr(J M⁻¹Jᵀ), the damping measure w.
    det: f64,
    trace: f64,
    w: f64,
    /// λ_min of the Gram matrix over the mean eigenvalue of J M⁻¹Jᵀ, about.
    rank: f64,
    /// The frame's pose (middle levels).
    pose: Isometry3<f64>,
}

impl Rows {
    fn new(m: usize, n: usize, above: &[usize]) -> Self {
        let mm = |r, c| DMatrix::zeros(r, c);
        Self {
            j: mm(m, n),
            jd: mm(m, n),
            jbar: mm(m, n),
            jbar_dot: mm(m, n),
            y: mm(n, m),
            yd: mm(n, m),
            lambda: mm(m, m),
            lambda_dot: mm(m, m),
            gram: mm(m, m),
            factor: mm(m, m),
            a: mm(m, n),
            v: DVector::zeros(m),
            xd: DVector::zeros(m),
            lambda_x: DVector::zeros(m),
            a_s: DVector::zeros(m),
            jy: above.iter().map(|&k| mm(m, k)).collect(),
            b: above.iter().map(|&k| mm(m, k)).collect(),
            jy_dot: above.iter().map(|&k| mm(m, k)).collect(),
            b_dot: above.iter().map(|&k| mm(m, k)).collect(),
            tmp: mm(m, m),
            det: 1.0,
            trace: 1.0,
            w: 1.0,
            rank: 1.0,
            pose: Isometry3::identity(),
        }
    }
}

/// The middle levels, and the scratch of the r-level structure.
#[derive(Clone, Debug)]
pub(crate) struct Hierarchy {
    pub levels: Vec<Level>,
    rows: Vec<Rows>,
    /// A frame's 6-D Jacobian and its derivative.
    jf: Matrix6xX<f64>,
    jf_dot: Matrix6xX<f64>,
    /// J^A_r stacked (m_A × n), the split's columns (committed and this evaluation's), and the
    /// elimination scratch.
    stacked: DMatrix<f64>,
    elim: DMatrix<f64>,
    split: Vec<usize>,
    candidate: Vec<usize>,
    not_split: Vec<usize>,
    ja: DMatrix<f64>,
    gram: DMatrix<f64>,
    factor: DMatrix<f64>,
    gram_inv: DMatrix<f64>,
    /// J_a^#ᵀ.
    pinv: DMatrix<f64>,
    jb: DVector<f64>,
    x: DVector<f64>,
    /// n-sized scratch of the decoupling.
    s: DVector<f64>,
    u: DVector<f64>,
    /// Conditioning of J^A_k M⁻¹ J^A_kᵀ for k = 2 … r.
    pub conditioning: Vec<f64>,
}

/// The middle levels of validated parameters on `model`.
pub(crate) fn levels_of(model: &RobotModel, params: &ControllerParams) -> Result<(Vec<Level>, Vec<LevelGains>), FieldError> {
    let mut offset = 0;
    let (mut levels, mut gains) = (Vec::new(), Vec::new());
    for (i, lp) in params.levels.iter().enumerate() {
        let at = |f: &str| format!("levels[{i}].{f}");
        let frame = match &lp.frame {
            None => model.tip_index(),
            Some(name) => model.frame_index(name).ok_or_else(|| {
                let names: Vec<&str> = model.frames().iter().map(|f| f.name.as_str()).collect();
                FieldError::new(
                    at("frame"),
                    format!("the model has no frame {name:?} (it has {})", names.join(", ")),
                )
            })?,
        };
        let mt = lp.translations().count();
        let rot = lp.has_rotation();
        let sel: Vec<usize> = lp.coordinates.iter().map(|c| c.index()).collect();
        let m = sel.len();
        let kc = lp.stiffness.as_ref().map_or(Ok(vec![]), |k| k.constant.diagonal(mt))?;
        let kw = lp
            .stiffness
            .as_ref()
            .and_then(|k| k.weights.clone())
            .unwrap_or_else(|| vec![1.0; mt]);
        let mut d = DMatrix::zeros(m, m);
        if let Some(g) = &lp.damping {
            d.view_mut((0, 0), (mt, mt)).copy_from(&g.to_matrix(mt)?);
        }
        let (mut k_oc, mut k_ow, mut r_d) = (Matrix3::zeros(), Matrix3::zeros(), UnitQuaternion::identity());
        if let (Some(rpy), Some(k), Some(g)) = (lp.orientation, &lp.rotational_stiffness, &lp.rotational_damping) {
            let kc = k.constant.to_matrix(3)?;
            k_oc = Matrix3::from_fn(|a, b| kc[(a, b)]);
            let w = k.weights.clone().unwrap_or_else(|| vec![1.0; 3]);
            k_ow = Matrix3::from_diagonal(&Vector3::new(w[0], w[1], w[2]));
            d.view_mut((mt, mt), (3, 3)).copy_from(&g.to_matrix(3)?);
            r_d = UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]);
        }
        let level = Level {
            frame,
            sel,
            mt,
            rot,
            x_d: DVector::from_column_slice(&lp.target),
            r_d,
            k_w: DVector::from_vec(kw),
            k_ow,
            d,
            rho: lp.drift_gain,
            offset,
        };
        offset += level.state_len();
        levels.push(level);
        gains.push(LevelGains {
            k_c: DVector::from_vec(kc),
            k_oc,
        });
    }
    Ok((levels, gains))
}

impl Hierarchy {
    /// The structure's scratch for the primary task's `m1` rows and `levels` on `n` joints.
    pub fn new(levels: Vec<Level>, m1: usize, n: usize) -> Self {
        let ms: Vec<usize> = std::iter::once(m1).chain(levels.iter().map(|l| l.m())).collect();
        let rows = (0..ms.len()).map(|l| Rows::new(ms[l], n, &ms[..l])).collect();
        let ma: usize = ms.iter().sum();
        Self {
            rows,
            jf: Matrix6xX::zeros(n),
            jf_dot: Matrix6xX::zeros(n),
            stacked: DMatrix::zeros(ma, n),
            elim: DMatrix::zeros(ma, n),
            split: (0..ma).collect(),
            candidate: (0..ma).collect(),
            not_split: vec![0; n - ma],
            ja: DMatrix::zeros(ma, ma),
            gram: DMatrix::zeros(ma, ma),
            factor: DMatrix::zeros(ma, ma),
            gram_inv: DMatrix::zeros(ma, ma),
            pinv: DMatrix::zeros(ma, ma),
            jb: DVector::zeros(ma),
            x: DVector::zeros(ma),
            s: DVector::zeros(n),
            u: DVector::zeros(n),
            conditioning: vec![1.0; levels.len() + 1],
            levels,
        }
    }

    /// Length of the middle levels' internal state.
    pub fn state_len(&self) -> usize {
        self.levels.iter().map(|l| l.state_len()).sum()
    }

    /// About λ_min of J̄ M⁻¹J̄ᵀ of level ℓ + 1 over the mean eigenvalue of its unprojected
    /// J M⁻¹Jᵀ (ℓ = 0: the primary task): round-off exactly where the level loses rank against
    /// itself or the levels above it.
    pub fn rank_ratio(&self, l: usize) -> f64 {
        self.rows[l].rank
    }

    /// J̄ of level ℓ + 1 (ℓ = 0: the primary task) at the last evaluation.
    pub fn projected_jacobian(&self, l: usize) -> &DMatrix<f64> {
        &self.rows[l].jbar
    }

    /// Keeps the split this evaluation chose (after a successful step).
    pub fn commit(&mut self) {
        self.split.copy_from_slice(&self.candidate);
    }

    /// The initial internal states: each level's frame pose at `q0`.
    pub fn initial_state(&self, model: &RobotModel, q0: &[f64], out: &mut DVector<f64>) {
        let mut data = Data::new(model);
        crate::model::dynamics::forward_kinematics(model, &mut data, q0, None);
        for l in &self.levels {
            let pose = data.frame_placement_at(model, l.frame);
            for (r, &c) in l.sel.iter().take(l.mt).enumerate() {
                out[l.offset + r] = pose.translation.vector[c];
            }
            if l.rot {
                store_quaternion(out, l.offset + l.mt, pose.rotation.quaternion());
            }
        }
    }

    /// The r-level structure at the evaluated dynamics `sh.data` (with `chol_m`), after the
    /// primary task's rows `j1`, `j1dot`, `y1 = M⁻¹J₁ᵀ` and damped `Λ_x` (their first `m1` rows
    /// and columns are the task's): J̄_i, Λ̄_i and their rates, Z_r, N_r, the velocities and τ_d.
    #[allow(clippy::too_many_arguments)]
    pub fn evaluate<const R: usize>(
        &mut self,
        sh: &mut Shared,
        model: &RobotModel,
        sp: &SingularityParams,
        qd: &[f64],
        primary: PrimaryRows<'_, R>,
        primary_w: f64,
    ) -> Result<(), ControlError> {
        self.primary_rows(sh, primary, primary_w, qd);
        for l in 1..self.rows.len() {
            self.level_rows(l, sh, model, sp, qd)?;
        }
        self.stack_conditioning(primary_w);
        self.null_space_base(sh, sp);
        super::structure::null_space_projection(sh, None)?;
        let qdv = DVectorView::from_slice(qd, qd.len());
        sh.vn.gemv(1.0, &sh.nmat, &qdv, 0.0);
        sh.v2.gemv(1.0, &sh.zt, &sh.vn, 0.0);
        sh.xi.copy_from(&qdv);
        sh.xi -= &sh.v2;
        self.decoupling(sh);
        Ok(())
    }

    /// Level 1: J̄₁ = J₁, its Λ̄ the primary's damped Λ_x, and the rates.
    fn primary_rows<const R: usize>(&mut self, sh: &Shared, p: PrimaryRows<'_, R>, w: f64, qd: &[f64]) {
        let (j1, j1dot, y1, lambda, m) = p;
        let r = &mut self.rows[0];
        let n = j1.ncols();
        r.j.copy_from(&j1.view((0, 0), (m, n)));
        r.jd.copy_from(&j1dot.view((0, 0), (m, n)));
        r.jbar.copy_from(&r.j);
        r.jbar_dot.copy_from(&r.jd);
        r.y.copy_from(&y1.view((0, 0), (n, m)));
        r.lambda.copy_from(&lambda.view((0, 0), (m, m)));
        gemm_by_columns(&mut r.gram, 1.0, &r.j, &r.y, 0.0);
        r.factor.copy_from(&r.gram);
        r.det = factor_det(&mut r.factor);
        r.trace = r.gram.trace();
        r.rank = if r.det > 0.0 { pivot_ratio(&r.factor) } else { 0.0 } / (r.trace / m as f64).max(f64::MIN_POSITIVE);
        r.w = w;
        rates(r, &sh.chol_m, &sh.data.coriolis_matrix, qd);
    }

    /// Level ℓ ≥ 2: J_ℓ of its frame, the Gram–Schmidt recursion against the levels above, Λ̄_ℓ
    /// (damped like Λ_x), and the rates.
    fn level_rows(&mut self, l: usize, sh: &Shared, model: &RobotModel, sp: &SingularityParams, qd: &[f64]) -> Result<(), ControlError> {
        let level = &self.levels[l - 1];
        let tip = level.frame == model.tip_index();
        if !tip {
            frame_jacobian_at(model, &sh.data, level.frame, &mut self.jf, Some(&mut self.jf_dot));
        }
        let (jf, jf_dot) = if tip {
            (sh.data.jacobian(), sh.data.jacobian_dot())
        } else {
            (&self.jf, &self.jf_dot)
        };
        let (above, rest) = self.rows.split_at_mut(l);
        let r = &mut rest[0];
        r.pose = if tip {
            *sh.data.tip_placement()
        } else {
            sh.data.frame_placement_at(model, level.frame)
        };
        for (row, &c) in level.sel.iter().enumerate() {
            r.j.row_mut(row).copy_from(&jf.row(c));
            r.jd.row_mut(row).copy_from(&jf_dot.row(c));
        }
        r.jbar.copy_from(&r.j);
        r.jbar_dot.copy_from(&r.jd);
        for (k, rk) in above.iter().enumerate() {
            // B = J Y_k Λ̄_k;  Ḃ = (J̇ Y_k + J Ẏ_k) Λ̄_k + J Y_k dΛ̄_k/dt
            gemm_by_columns(&mut r.jy[k], 1.0, &r.j, &rk.y, 0.0);
            gemm_by_columns(&mut r.b[k], 1.0, &r.jy[k], &rk.lambda, 0.0);
            gemm_by_columns(&mut r.jy_dot[k], 1.0, &r.jd, &rk.y, 0.0);
            gemm_by_columns(&mut r.jy_dot[k], 1.0, &r.j, &rk.yd, 1.0);
            gemm_by_columns(&mut r.b_dot[k], 1.0, &r.jy_dot[k], &rk.lambda, 0.0);
            gemm_by_columns(&mut r.b_dot[k], 1.0, &r.jy[k], &rk.lambda_dot, 1.0);
            gemm_by_columns(&mut r.jbar, -1.0, &r.b[k], &rk.jbar, 1.0);
            gemm_by_columns(&mut r.jbar_dot, -1.0, &r.b_dot[k], &rk.jbar, 1.0);
            gemm_by_columns(&mut r.jbar_dot, -1.0, &r.b[k], &rk.jbar_dot, 1.0);
        }
        r.y.tr_copy_from(&r.jbar);
        cholesky_solve_matrix(&sh.chol_m, &mut r.y);
        gemm_by_columns(&mut r.gram, 1.0, &r.jbar, &r.y, 0.0);
        symmetrise(&mut r.gram);
        // tr(J M⁻¹Jᵀ) = tr(Ḡ) + Σ_k tr(B_k Ḡ_k B_kᵀ): J = J̄ + Σ_k B_k J̄_k, the J̄ M⁻¹-orthogonal.
        r.trace = r.gram.trace();
        for (k, rk) in above.iter().enumerate() {
            gemm_by_columns(&mut r.jy_dot[k], 1.0, &r.b[k], &rk.gram, 0.0);
            r.trace += r.jy_dot[k].iter().zip(r.b[k].iter()).map(|(a, b)| a * b).sum::<f64>();
        }
        // The projected Gram matrix Ḡ is measured against the unprojected JM⁻¹Jᵀ: it shrinks as
        // the level runs into what only the levels above can do (an algorithmic singularity),
        // which its own eigenvalue spread does not show (a one-row level's is always 1).
        // (A level whose frame cannot move along its rows here has mean 0: Λ̄ = 0, inert.)
        let mean = r.trace / r.j.nrows() as f64;
        let (w, det, rank) = damped_inverse(&r.gram, &mut r.factor, &mut r.lambda, sp, Some(mean));
        (r.w, r.det, r.rank) = (w, det, rank / mean);
        rates(r, &sh.chol_m, &sh.data.coriolis_matrix, qd);
        Ok(())
    }

    /// `w` of J^A_k M⁻¹ J^A_kᵀ for k = 2 … r, from the blocks: det = Π det(J̄_j M⁻¹J̄_jᵀ) (the
    /// recursion is a unit-triangular change of rows) and tr = Σ tr(J_j M⁻¹ J_jᵀ).
    fn stack_conditioning(&mut self, primary_w: f64) {
        let (mut logdet, mut trace, mut m) = (0.0f64, 0.0, 0usize);
        for (k, r) in self.rows.iter().enumerate() {
            logdet += r.det.max(0.0).ln();
            trace += r.trace;
            m += r.j.nrows();
            let w = if k == 0 {
                primary_w
            } else {
                let mean = trace / m as f64;
                if mean > 0.0 {
                    ((logdet / m as f64).exp() / mean).clamp(0.0, 1.0)
                } else {
                    0.0
                }
            };
            self.conditioning[k] = w;
        }
    }

    /// Z_rᵀ = [−J_a^# J_b ; I] for the stacked J^A_r, its split chosen by column-pivoted
    /// elimination (switching from the committed one only when better by a factor 2, so the
    /// base stays smooth), J_a^# damped like the primary's split.
    fn null_space_base(&mut self, sh: &mut Shared, sp: &SingularityParams) {
        let (ma, n) = self.stacked.shape();
        let mut row = 0;
        for r in &self.rows {
            for i in 0..r.j.nrows() {
                self.stacked.row_mut(row).copy_from(&r.j.row(i));
                row += 1;
            }
        }
        self.choose_split(n);
        let mut k = 0;
        for j in 0..n {
            if !self.candidate.contains(&j) {
                self.not_split[k] = j;
                k += 1;
            }
        }
        for (c, &col) in self.candidate.iter().enumerate() {
            self.ja.column_mut(c).copy_from(&self.stacked.column(col));
        }
        self.gram.gemm_tr(1.0, &self.ja, &self.ja, 0.0);
        let (w, _, _) = damped_inverse(&self.gram, &mut self.factor, &mut self.gram_inv, sp, None);
        sh.split_conditioning = w;
        // J_a^#ᵀ = J_a (J_aᵀJ_a + λI)⁻¹ (the inverse is symmetric).
        gemm_by_columns(&mut self.pinv, 1.0, &self.ja, &self.gram_inv, 0.0);
        sh.zt.fill(0.0);
        for kk in 0..n - ma {
            let col = self.not_split[kk];
            sh.zt[(col, kk)] = 1.0;
            self.jb.copy_from(&self.stacked.column(col));
            self.x.gemv_tr(1.0, &self.pinv, &self.jb, 0.0);
            for i in 0..ma {
                sh.zt[(self.candidate[i], kk)] = -self.x[i];
            }
        }
    }

    /// The columns of the split: column-pivoted elimination on J^A_r, kept unless it beats the
    /// committed split's |det J_a| by a factor 2.
    fn choose_split(&mut self, n: usize) {
        let ma = self.stacked.nrows();
        self.elim.copy_from(&self.stacked);
        let mut det = 1.0;
        for i in 0..ma {
            let mut best = (0.0, usize::MAX);
            for c in 0..n {
                if !self.candidate[..i].contains(&c) && self.elim[(i, c)].abs() > best.0 {
                    best = (self.elim[(i, c)].abs(), c);
                }
            }
            if best.1 == usize::MAX {
                // Rank lost: keep the committed split.
                self.candidate.copy_from_slice(&self.split);
                return;
            }
            let c = best.1;
            self.candidate[i] = c;
            det *= best.0;
            for r in i + 1..ma {
                let f = self.elim[(r, c)] / self.elim[(i, c)];
                for cc in 0..n {
                    self.elim[(r, cc)] -= f * self.elim[(i, cc)];
                }
            }
        }
        if self.candidate.iter().all(|c| self.split.contains(c)) {
            self.candidate.copy_from_slice(&self.split);
            return;
        }
        let current = self.split_det();
        if det <= 2.0 * current {
            self.candidate.copy_from_slice(&self.split);
        }
    }

    /// |det J_a| of the committed split (partial-pivoting elimination in `ja`).
    fn split_det(&mut self) -> f64 {
        let ma = self.stacked.nrows();
        for (c, &col) in self.split.iter().enumerate() {
            self.ja.column_mut(c).copy_from(&self.stacked.column(col));
        }
        let mut det = 1.0;
        for i in 0..ma {
            let p = (i..ma)
                .max_by(|&a, &b| self.ja[(a, i)].abs().total_cmp(&self.ja[(b, i)].abs()))
                .unwrap_or(i);
            self.ja.swap_rows(i, p);
            let piv = self.ja[(i, i)];
            det *= piv.abs();
            if piv == 0.0 {
                return 0.0;
            }
            for r in i + 1..ma {
                let f = self.ja[(r, i)] / piv;
                for c in i..ma {
                    self.ja[(r, c)] -= f * self.ja[(i, c)];
                }
            }
        }
        det
    }

    /// τ_d = Σ_ℓ J̄_ℓᵀΛ̄_ℓA_ℓ s_ℓ − Σ_{j≥2} J_e,jᵀ E_jᵀ u_j with s_ℓ = Σ_{j>ℓ} E_j w_j and
    /// u_j = Σ_{i<j} A_iᵀΛ̄_i v_i (E_j = Y_jΛ̄_j, E_r = Z_rᵀ, J_e,r = N_r): the skew coupling
    /// blocks of μ_e, workless for any μ.
    fn decoupling(&mut self, sh: &mut Shared) {
        let nl = self.rows.len();
        sh.tau_d.fill(0.0);
        // s from the bottom: s_{L} = Z_rᵀ v_n = v_r, s_ℓ = s_{ℓ+1} + Y_{ℓ+1}Λ̄_{ℓ+1}v_{ℓ+1}.
        self.s.copy_from(&sh.v2);
        for l in (0..nl).rev() {
            if l + 1 < nl {
                let r = &mut self.rows[l + 1];
                r.lambda_x.gemv(1.0, &r.lambda, &r.v, 0.0);
                self.s.gemv(1.0, &r.y, &r.lambda_x, 1.0);
            }
            let r = &mut self.rows[l];
            r.a_s.gemv(1.0, &r.a, &self.s, 0.0);
            r.lambda_x.gemv(1.0, &r.lambda, &r.a_s, 0.0);
            sh.tau_d.gemv_tr(1.0, &r.jbar, &r.lambda_x, 1.0);
        }
        // u from the top: u_j = Σ_{i<j} A_iᵀ Λ̄_i v_i.
        self.u.fill(0.0);
        for l in 0..nl {
            let r = &mut self.rows[l];
            if l > 0 {
                // J̄_ℓᵀ Λ̄_ℓ Y_ℓᵀ u
                r.a_s.gemv_tr(1.0, &r.y, &self.u, 0.0);
                r.lambda_x.gemv(1.0, &r.lambda, &r.a_s, 0.0);
                sh.tau_d.gemv_tr(-1.0, &r.jbar, &r.lambda_x, 1.0);
            }
            r.lambda_x.gemv(1.0, &r.lambda, &r.v, 0.0);
            self.u.gemv_tr(1.0, &r.a, &r.lambda_x, 1.0);
        }
        // The joint posture: N_rᵀ Z_r u_r.
        sh.mu_t_xd1.gemv_tr(1.0, &sh.zt, &self.u, 0.0);
        sh.tau_d.gemv_tr(-1.0, &sh.nmat, &sh.mu_t_xd1, 1.0);
    }
}

/// v = J̄q̇, ẋ = Jq̇, Ẏ = M⁻¹(J̄̇ᵀ − ṀY) with Ṁ = C + Cᵀ, dΛ̄/dt = −Λ̄(J̄̇Y + J̄Ẏ)Λ̄, A = YᵀC − J̄̇.
fn rates(r: &mut Rows, chol_m: &DMatrix<f64>, c: &DMatrix<f64>, qd: &[f64]) {
    let qdv = DVectorView::from_slice(qd, qd.len());
    r.v.gemv(1.0, &r.jbar, &qdv, 0.0);
    r.xd.gemv(1.0, &r.j, &qdv, 0.0);
    r.yd.tr_copy_from(&r.jbar_dot);
    gemm_by_columns(&mut r.yd, -1.0, c, &r.y, 1.0);
    r.yd.gemm_tr(-1.0, c, &r.y, 1.0);
    cholesky_solve_matrix(chol_m, &mut r.yd);
    // Ġ = J̄̇Y + J̄Ẏ into `factor` (free here), then −Λ̄ĠΛ̄.
    gemm_by_columns(&mut r.factor, 1.0, &r.jbar_dot, &r.y, 0.0);
    gemm_by_columns(&mut r.factor, 1.0, &r.jbar, &r.yd, 1.0);
    gemm_by_columns(&mut r.tmp, 1.0, &r.lambda, &r.factor, 0.0);
    gemm_by_columns(&mut r.lambda_dot, -1.0, &r.tmp, &r.lambda, 0.0);
    r.a.gemm_tr(1.0, &r.y, c, 0.0);
    r.a -= &r.jbar_dot;
}

fn symmetrise(g: &mut DMatrix<f64>) {
    let m = g.nrows();
    for i in 0..m {
        for j in 0..i {
            let x = 0.5 * (g[(i, j)] + g[(j, i)]);
            g[(i, j)] = x;
            g[(j, i)] = x;
        }
    }
}

/// det of an SPD matrix by its Cholesky factor (0 if it is not positive definite); overwrites
/// `a` with the factor.
fn factor_det(a: &mut DMatrix<f64>) -> f64 {
    let m = a.nrows();
    match cholesky_in_place(a, m) {
        Ok(()) => (0..m).map(|i| a[(i, i)] * a[(i, i)]).product(),
        Err(_) => 0.0,
    }
}

/// The smallest squared pivot of a Cholesky factor (about λ_min).
fn pivot_ratio(l: &DMatrix<f64>) -> f64 {
    (0..l.nrows()).map(|i| l[(i, i)] * l[(i, i)]).fold(f64::INFINITY, f64::min)
}

/// `(g + λI)⁻¹` into `out` with the damping of [`SingularityParams`] (the measure w = det^{1/m}
/// over the mean eigenvalue, as for Λ_x, or over `reference`, and λ in its unit); returns w,
/// det g and its smallest squared pivot.
fn damped_inverse(
    g: &DMatrix<f64>,
    factor: &mut DMatrix<f64>,
    out: &mut DMatrix<f64>,
    sp: &SingularityParams,
    reference: Option<f64>,
) -> (f64, f64, f64) {
    let m = g.nrows();
    let tr = reference.unwrap_or(g.trace() / m as f64);
    factor.copy_from(g);
    let det = factor_det(factor);
    let rank = if det > 0.0 { pivot_ratio(factor) } else { 0.0 };
    if !(tr > 0.0 && tr.is_finite()) {
        out.fill(0.0);
        return (0.0, det, rank);
    }
    let w = (det.max(0.0).powf(1.0 / m as f64) / tr).clamp(0.0, 1.0);
    let lam = if w < sp.threshold {
        (1.0 - w / sp.threshold).powi(2) * sp.max_damping * tr
    } else {
        0.0
    };
    if lam > 0.0 || det <= 0.0 {
        factor.copy_from(g);
        for i in 0..m {
            factor[(i, i)] += lam.max(1e-12 * tr);
        }
        if cholesky_in_place(factor, m).is_err() {
            out.fill(0.0);
            return (w, det, rank);
        }
    }
    out.fill(0.0);
    out.fill_diagonal(1.0);
    cholesky_solve_matrix(factor, out);
    (w, det, rank)
}

/// What the middle levels add to one law evaluation.
pub(crate) struct LevelLaw<'a> {
    pub h: &'a Hierarchy,
    pub gains: &'a [LevelGains],
    pub params: &'a ControllerParams,
}

/// A level's state at an evaluation: x̂ (positions) and R̂.
fn internal<'s>(l: &Level, st: &'s ControllerState) -> (nalgebra::DVectorView<'s, f64>, UnitQuaternion<f64>) {
    let x = st.level_state.rows(l.offset, l.mt);
    let r = if l.rot {
        UnitQuaternion::from_quaternion(quaternion_at(&st.level_state, l.offset + l.mt))
    } else {
        UnitQuaternion::identity()
    };
    (x, r)
}

/// `½x̃ᵀK x̃ + 2εᵀK_o ε` of a level's internal state in `st`, with K = diag(k(i)).
fn spring_energy(l: &Level, st: &ControllerState, k: impl Fn(usize) -> f64, k_o: &Matrix3<f64>) -> f64 {
    let (x, r) = internal(l, st);
    let mut v = 0.0;
    for i in 0..l.mt {
        v += 0.5 * k(i) * (x[i] - l.x_d[i]).powi(2);
    }
    if l.rot {
        let (eta, eps) = orientation::error_quaternion(&l.r_d, &r);
        v += orientation::spring(eta, &eps, k_o).0;
    }
    v
}

/// A level's spring storage `½x̃ᵀK_c x̃ + 2εᵀK_oc ε` at the state `st`.
pub(crate) fn level_storage(l: &Level, g: &LevelGains, st: &ControllerState) -> f64 {
    spring_energy(l, st, |i| g.k_c[i], &g.k_oc)
}

/// The change of storage if the constant stiffnesses went from `from` to `to` at `st`, and its
/// parts: each translational row's `½Δkᵢx̃ᵢ²` into `rows` (zeros past the level's rows) and the
/// rotational spring's change (0 without one). The sum in [`spring_energy`]'s order.
pub(crate) fn storage_change(l: &Level, from: &LevelGains, to: &LevelGains, st: &ControllerState, rows: &mut [f64; 3]) -> (f64, f64) {
    let (x, r) = internal(l, st);
    *rows = [0.0; 3];
    let mut v = 0.0;
    for (i, part) in rows.iter_mut().enumerate().take(l.mt) {
        *part = 0.5 * (to.k_c[i] - from.k_c[i]) * (x[i] - l.x_d[i]).powi(2);
        v += *part;
    }
    if !l.rot {
        return (v, 0.0);
    }
    let (eta, eps) = orientation::error_quaternion(&l.r_d, &r);
    let turn = orientation::spring(eta, &eps, &(to.k_oc - from.k_oc)).0;
    (v + turn, turn)
}

/// The quaternion stored as (w, i, j, k) at `at` of a state vector.
fn quaternion_at(v: &DVector<f64>, at: usize) -> Quaternion<f64> {
    let c = v.fixed_rows::<4>(at);
    Quaternion::new(c[0], c[1], c[2], c[3])
}

/// Stores `q` as (w, i, j, k) at `at` of a state vector (nalgebra's own order is i, j, k, w).
fn store_quaternion(v: &mut DVector<f64>, at: usize, q: &Quaternion<f64>) {
    v.fixed_rows_mut::<4>(at).copy_from(&nalgebra::Vector4::new(q.w, q.i, q.j, q.k));
}

impl LevelLaw<'_> {
    /// Adds each middle level's torque J̄ᵀF, its tank flows, its state's rate and its record to
    /// `d`, with the valves from the tank of the joint posture at `st`.
    pub fn evaluate(&self, t: f64, st: &ControllerState, scales: FlowScales, d: &mut Diagnostics) {
        let tank = &self.params.tank;
        let ti = tank.tank_of(1);
        let energy = st.tank.energy[ti];
        let mut storage = 0.0;
        for (i, l) in self.h.levels.iter().enumerate() {
            let r = &self.h.rows[i + 1];
            let g = &self.gains[i];
            let (mut coupling, mut force) = ([0.0; 6], [0.0; 6]);
            let lp = &self.params.levels[i];
            let k = lp.stiffness.as_ref().map_or(0.0, |s| s.variable.value(t));
            let ko = lp.rotational_stiffness.as_ref().map_or(0.0, |s| s.variable.value(t));
            let (x, rh) = internal(l, st);
            // Constant and variable forces at unit valve, and the coupling w = ξ + ρ(x − x̂).
            let mut fc = [0.0; 6];
            let mut fv = [0.0; 6];
            let (mut err2, mut spring) = (0.0, 0.0);
            for row in 0..l.mt {
                let e = x[row] - l.x_d[row];
                fc[row] = -g.k_c[row] * e;
                fv[row] = -k * l.k_w[row] * e;
                spring += 0.5 * g.k_c[row] * e * e;
                let actual = r.pose.translation.vector[l.sel[row]];
                err2 += (actual - l.x_d[row]).powi(2);
                coupling[row] = (r.xd[row] - r.v[row]) + l.rho * (actual - x[row]);
            }
            let mut angle = 0.0;
            if l.rot {
                let (eta, eps) = orientation::error_quaternion(&l.r_d, &rh);
                let (v, mu_c) = orientation::spring(eta, &eps, &g.k_oc);
                let (_, mu_v) = orientation::spring(eta, &eps, &(l.k_ow * ko));
                spring += v;
                let (mc, mv) = (l.r_d * mu_c, l.r_d * mu_v);
                let drift = (r.pose.rotation * rh.inverse()).scaled_axis();
                for a in 0..3 {
                    fc[l.mt + a] = mc[a];
                    fv[l.mt + a] = mv[a];
                    let row = l.mt + a;
                    coupling[row] = (r.xd[row] - r.v[row]) + l.rho * drift[a];
                }
                let (eta, eps) = orientation::error_quaternion(&l.r_d, &r.pose.rotation);
                angle = orientation::angle(eta, &eps);
            }
            let m = l.m();
            let (mut u_var, mut u_proj, mut diss) = (0.0, 0.0, 0.0);
            for row in 0..m {
                let dv: f64 = (0..m).map(|c| l.d[(row, c)] * r.v[c]).sum();
                diss += r.v[row] * dv;
                u_var -= r.v[row] * fv[row];
                u_proj += coupling[row] * fc[row];
                force[row] = fc[row] - dv;
            }
            let drain = |u: f64| if u < 0.0 { scales.drain[ti] } else { 1.0 };
            let (sigma, alpha, beta) = if tank.enabled {
                let route = tank.route_stiffness;
                let stiff = tank.stiffness_valve(energy);
                let sigma = if route { stiff * drain(u_var) } else { 1.0 };
                let alpha = tank.valve(energy) * drain(u_proj);
                let beta = tank.beta(1, energy);
                super::law::add_flow(d, ti, beta * diss, beta * diss, scales);
                if route {
                    super::law::add_flow(d, ti, stiff * u_var, sigma * u_var, scales);
                }
                super::law::add_flow(d, ti, tank.valve(energy) * u_proj, alpha * u_proj, scales);
                (sigma, alpha, beta)
            } else {
                (1.0, 1.0, 0.0)
            };
            for row in 0..m {
                force[row] += sigma * fv[row];
            }
            // τ_ℓ = J̄ᵀF into the torque and the level's record.
            let rec = &mut d.levels[i + 1];
            for c in 0..rec.torque.len() {
                let tau: f64 = (0..m).map(|row| r.jbar[(row, c)] * force[row]).sum();
                rec.torque[c] = tau;
                d.torque[c] += tau;
            }
            rec.error = if l.mt > 0 { err2.sqrt() } else { angle };
            let (k0, w0) = if l.mt > 0 {
                (g.k_c[0], k * l.k_w[0])
            } else {
                (g.k_oc[(0, 0)], ko * l.k_ow[(0, 0)])
            };
            rec.stiffness = k0 + sigma * w0;
            rec.stiffness_desired = k0 + w0;
            rec.conditioning = self.h.conditioning[i];
            rec.stiffness_power = sigma * u_var;
            rec.projection_power = alpha * u_proj;
            rec.dissipation = diss;
            rec.valves = [sigma, alpha];
            rec.refill = beta;
            // dx̂/dt = v + α w; dR̂/dt from ω̂ = v_ω + α w_ω.
            for row in 0..l.mt {
                d.level_state_rate[l.offset + row] = r.v[row] + alpha * coupling[row];
            }
            if l.rot {
                let w = Vector3::from_fn(|a, _| r.v[l.mt + a] + alpha * coupling[l.mt + a]);
                let qd = quaternion_rate(&quaternion_at(&st.level_state, l.offset + l.mt), &w);
                store_quaternion(&mut d.level_state_rate, l.offset + l.mt, &qd);
            }
            storage += spring;
        }
        let last = d.levels.len() - 1;
        d.levels[0].conditioning = self.h.conditioning[0];
        d.levels[last].conditioning = self.h.conditioning[last - 1];
        d.level_spring_energy = storage;
        d.total_energy += storage;
    }
}

/// What the next sample needs to re-base the middle levels' internal states on the measured
/// displacement (as x̂₂ is, `sampling.rs`): `x̂_i = x̂_i⁻ + B_i Δq + α_i h ρ_i (x_i⁻ − x̂_i⁻)` with
/// `B_i = (1 − α_i) J̄_i + α_i J_i` of the previous sample (the passive flow and the coupling
/// along the actual motion); rotations turn by the angular rows, `R̂ ← exp(ω) R̂⁻`.
#[derive(Clone, Debug)]
pub(crate) struct LevelMemory {
    /// B of every middle level, stacked (Σ m_i × n).
    b: DMatrix<f64>,
    /// x_i⁻ (the frames' coordinates) and x̂_i⁻, in the internal states' layout.
    x: DVector<f64>,
    state: DVector<f64>,
    alpha: Vec<f64>,
}

impl LevelMemory {
    pub fn new(rows: usize, n: usize, state_len: usize, levels: usize) -> Self {
        Self {
            b: DMatrix::zeros(rows, n),
            x: DVector::zeros(state_len),
            state: DVector::zeros(state_len),
            alpha: vec![1.0; levels],
        }
    }

    /// Remembers the structure `h` and the record `d` of this sample, and the state `st`.
    pub fn remember(&mut self, h: &Hierarchy, d: &Diagnostics, st: &ControllerState) {
        self.state.copy_from(&st.level_state);
        let mut row = 0;
        for (i, l) in h.levels.iter().enumerate() {
            let r = &h.rows[i + 1];
            let a = d.levels[i + 1].valves[1];
            self.alpha[i] = a;
            for k in 0..l.m() {
                for c in 0..self.b.ncols() {
                    self.b[(row + k, c)] = (1.0 - a) * r.jbar[(k, c)] + a * r.j[(k, c)];
                }
            }
            row += l.m();
            for (k, &c) in l.sel.iter().take(l.mt).enumerate() {
                self.x[l.offset + k] = r.pose.translation.vector[c];
            }
            if l.rot {
                store_quaternion(&mut self.x, l.offset + l.mt, r.pose.rotation.quaternion());
            }
        }
    }

    /// Holds the internal states over a gap in which the controller did not run: the next
    /// re-base leaves each x̂_i where it was (B = 0, x⁻ = x̂⁻), so its spring keeps the energy
    /// it had, and the drift reconciles it with its frame from there.
    pub fn hold(&mut self) {
        self.b.fill(0.0);
        self.x.copy_from(&self.state);
    }

    /// Re-bases the internal states of `st` on the displacement `dq` over the period `dt`.
    pub fn rebase(&self, levels: &[Level], st: &mut ControllerState, dq: &DVector<f64>, dt: f64) {
        let mut row = 0;
        for (i, l) in levels.iter().enumerate() {
            let a = self.alpha[i];
            let h_rho = a * dt * l.rho;
            let moved = |k: usize| (0..dq.len()).map(|c| self.b[(row + k, c)] * dq[c]).sum::<f64>();
            for k in 0..l.mt {
                let j = l.offset + k;
                st.level_state[j] = self.state[j] + moved(k) + h_rho * (self.x[j] - self.state[j]);
            }
            if l.rot {
                let quat = |v: &DVector<f64>| UnitQuaternion::from_quaternion(quaternion_at(v, l.offset + l.mt));
                let (r_prev, r_hat) = (quat(&self.x), quat(&self.state));
                let drift = (r_prev * r_hat.inverse()).scaled_axis();
                let w = Vector3::from_fn(|k, _| moved(l.mt + k) + h_rho * drift[k]);
                let q = UnitQuaternion::from_scaled_axis(w) * r_hat;
                store_quaternion(&mut st.level_state, l.offset + l.mt, q.quaternion());
            }
            row += l.m();
        }
    }
}

/// Normalises the middle levels' orientations in a state (after an integration step).
pub(crate) fn normalise_orientations(levels: &[Level], st: &mut ControllerState) {
    for l in levels.iter().filter(|l| l.rot) {
        let mut c = st.level_state.fixed_rows_mut::<4>(l.offset + l.mt);
        let norm = c.norm();
        if norm > 0.0 {
            c /= norm;
        }
    }
}

/// The middle levels' law for an evaluation (`None` without middle levels).
pub(crate) fn level_law<'a>(h: Option<&'a Hierarchy>, gains: &'a [LevelGains], params: &'a ControllerParams) -> Option<LevelLaw<'a>> {
    h.map(|h| LevelLaw { h, gains, params })
}
