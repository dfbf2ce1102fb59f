//! Rigid-body dynamics of a serial chain, in the world frame, on a preallocated [`Data`].
//!
//! The plant is `M(q) q̈ + C(q, q̇) q̇ + g(q) = τ`. Every algorithm is recursive over the
//! chain, with spatial quantities expressed at the world origin:
//!
//! - [`forward_kinematics`]: body placements, joint motion subspaces `S_i`, twists
//!   `v_i = v_{i−1} + S_i q̇_i` and `Ṡ_i = v_i × S_i`;
//! - [`mass_matrix`]: composite rigid body algorithm, `M_ij = S_iᵀ I^c_j S_j` (i ≤ j);
//! - [`coriolis_matrix`]: the Christoffel-consistent `C` (Echeandia & Wensing 2021), from
//!   `C = Σ_b J_bᵀ (I_b J̇_b + B_b J_b)` with `B_b = ½[(v_b×*) I_b + (I_b v_b)×̄* − I_b (v_b×)]`;
//! - [`nonlinear_effects`], [`inverse_dynamics`]: recursive Newton–Euler;
//! - [`gravity_torque`]: `g_i = S_iᵀ I^c_i a_g` with `a_g = (−g, 0)`;
//! - [`forward_dynamics`]: `q̈ = M⁻¹ (τ − C q̇ − g)` by Cholesky;
//! - [`jacobian`], [`jacobian_time_derivative`]: the tip frame's world-aligned Jacobian
//!   (linear rows, then angular) and its time derivative along q̇.
//!
//! All functions take `q`, `q̇` as slices of length `model.nq()` and panic on a length mismatch
//! (a programming error; validate user input with [`RobotModel::check_vector`]). None allocates.

use super::linalg::{NotPositiveDefinite, cholesky_in_place, cholesky_solve};
use super::spatial::{Force, Motion, SpatialInertia};
use super::{JointConstants, RobotModel, StateError};
use nalgebra::{DMatrix, DVector, Isometry3, Matrix3, Matrix6xX, Translation3, UnitQuaternion, Vector3, Vector6};

/// The workspace of the dynamics algorithms for one [`RobotModel`]: every intermediate and
/// result, allocated once by [`Data::new`].
#[derive(Clone, Debug)]
pub struct Data {
    n: usize,
    /// World rotation and position of each body frame.
    pub(crate) body_rotation: Vec<Matrix3<f64>>,
    pub(crate) body_position: Vec<Vector3<f64>>,
    /// Motion subspace of each joint (world frame, at the origin).
    pub(crate) motion_subspace: Vec<Motion>,
    /// Twist of each body.
    pub(crate) twist: Vec<Motion>,
    /// `Ṡ_i = v_i × S_i`.
    pub(crate) motion_subspace_dot: Vec<Motion>,
    inertia: Vec<SpatialInertia>,
    composite: Vec<SpatialInertia>,
    composite_dot: Vec<SpatialInertia>,
    composite_momentum: Vec<Force>,
    accel: Vec<Motion>,
    force: Vec<Force>,
    /// Mass matrix `M(q)` (after [`mass_matrix`] or [`compute_all_terms`]).
    pub(crate) mass_matrix: DMatrix<f64>,
    /// Christoffel-consistent Coriolis matrix `C(q, q̇)`.
    pub(crate) coriolis_matrix: DMatrix<f64>,
    /// Gravity torque `g(q)`.
    pub(crate) gravity_torque: DVector<f64>,
    /// `C(q, q̇) q̇ + g(q)`.
    pub(crate) nonlinear_effects: DVector<f64>,
    /// Result of [`inverse_dynamics`].
    pub(crate) tau: DVector<f64>,
    /// Result of [`forward_dynamics`].
    pub(crate) qdd: DVector<f64>,
    /// Tip frame Jacobian, world-aligned, at the tip point: rows vx vy vz wx wy wz.
    pub(crate) jacobian: Matrix6xX<f64>,
    /// Its time derivative along q̇.
    pub(crate) jacobian_dot: Matrix6xX<f64>,
    /// World placement of the tip frame.
    pub(crate) tip_placement: Isometry3<f64>,
    /// `J̇ q̇` of the tip (linear part: the classical acceleration of the tip point at q̈ = 0).
    pub(crate) jacobian_dot_qd: Vector6<f64>,
    /// Cholesky factor of M (lower triangle), after [`forward_dynamics`].
    pub(crate) mass_matrix_cholesky: DMatrix<f64>,
}

impl Data {
    /// Allocates the workspace for `model`.
    pub fn new(model: &RobotModel) -> Self {
        let n = model.nq();
        Self {
            n,
            body_rotation: vec![Matrix3::identity(); n],
            body_position: vec![Vector3::zeros(); n],
            motion_subspace: vec![Motion::ZERO; n],
            twist: vec![Motion::ZERO; n],
            motion_subspace_dot: vec![Motion::ZERO; n],
            inertia: vec![SpatialInertia::ZERO; n],
            composite: vec![SpatialInertia::ZERO; n],
            composite_dot: vec![SpatialInertia::ZERO; n],
            composite_momentum: vec![Force::ZERO; n],
            accel: vec![Motion::ZERO; n],
            force: vec![Force::ZERO; n],
            mass_matrix: DMatrix::zeros(n, n),
            coriolis_matrix: DMatrix::zeros(n, n),
            gravity_torque: DVector::zeros(n),
            nonlinear_effects: DVector::zeros(n),
            tau: DVector::zeros(n),
            qdd: DVector::zeros(n),
            jacobian: Matrix6xX::zeros(n),
            jacobian_dot: Matrix6xX::zeros(n),
            tip_placement: Isometry3::identity(),
            jacobian_dot_qd: Vector6::zeros(),
            mass_matrix_cholesky: DMatrix::zeros(n, n),
        }
    }

    // Read access to the results; the fields are private so that a workspace always has the
    // sizes of the model it was made for.
    /// World rotation of each body, from the last forward kinematics (after
    /// [`mass_matrix`](crate::dynamics::mass_matrix), its lean pass's: equal to rounding).
    pub fn body_rotation(&self) -> &[Matrix3<f64>] {
        &self.body_rotation
    }
    /// World position of each body's joint frame, from the last forward kinematics.
    pub fn body_position(&self) -> &[Vector3<f64>] {
        &self.body_position
    }
    /// The mass matrix `M(q)` of the last [`mass_matrix`](crate::dynamics::mass_matrix) or [`compute_all_terms`](crate::dynamics::compute_all_terms).
    pub fn mass_matrix(&self) -> &DMatrix<f64> {
        &self.mass_matrix
    }
    /// The Coriolis matrix `C(q, q̇)` of the last [`coriolis_matrix`](crate::dynamics::coriolis_matrix) or [`compute_all_terms`](crate::dynamics::compute_all_terms).
    pub fn coriolis_matrix(&self) -> &DMatrix<f64> {
        &self.coriolis_matrix
    }
    /// The gravity torque `g(q)` of the last [`gravity_torque`](crate::dynamics::gravity_torque) or [`compute_all_terms`](crate::dynamics::compute_all_terms).
    pub fn gravity_torque(&self) -> &DVector<f64> {
        &self.gravity_torque
    }
    /// `C(q, q̇) q̇ + g(q)` of the last [`nonlinear_effects`](crate::dynamics::nonlinear_effects) or [`compute_all_terms`](crate::dynamics::compute_all_terms).
    pub fn nonlinear_effects(&self) -> &DVector<f64> {
        &self.nonlinear_effects
    }
    /// The torque of the last [`inverse_dynamics`](crate::dynamics::inverse_dynamics).
    pub fn tau(&self) -> &DVector<f64> {
        &self.tau
    }
    /// The acceleration of the last [`forward_dynamics`](crate::dynamics::forward_dynamics)
    /// (after a braking [`FaultReaction::torque`](crate::FaultReaction::torque), its velocity
    /// at the end of the period, `q̇⁺ = (M + hD)⁻¹ M q̇`).
    pub fn qdd(&self) -> &DVector<f64> {
        &self.qdd
    }
    /// The tip's geometric Jacobian `[v; ω] = J q̇` (world frame) of the last [`jacobian`](crate::dynamics::jacobian) or [`compute_all_terms`](crate::dynamics::compute_all_terms).
    pub fn jacobian(&self) -> &Matrix6xX<f64> {
        &self.jacobian
    }
    /// `J̇(q, q̇)` of the last [`jacobian_time_derivative`](crate::dynamics::jacobian_time_derivative) or [`compute_all_terms`](crate::dynamics::compute_all_terms).
    pub fn jacobian_dot(&self) -> &Matrix6xX<f64> {
        &self.jacobian_dot
    }
    /// World placement of the tip frame, from the last [`forward_kinematics`](crate::dynamics::forward_kinematics),
    /// [`jacobian`](crate::dynamics::jacobian), [`jacobian_time_derivative`](crate::dynamics::jacobian_time_derivative)
    /// or [`compute_all_terms`](crate::dynamics::compute_all_terms) (the mass matrix and the
    /// gravity torque do not place the tip).
    pub fn tip_placement(&self) -> &Isometry3<f64> {
        &self.tip_placement
    }
    /// `J̇ q̇` of the tip, from the last [`jacobian_time_derivative`](crate::dynamics::jacobian_time_derivative) or [`compute_all_terms`](crate::dynamics::compute_all_terms).
    pub fn jacobian_dot_qd(&self) -> &Vector6<f64> {
        &self.jacobian_dot_qd
    }
    /// The Cholesky factor of M (lower triangle), after [`forward_dynamics`](crate::dynamics::forward_dynamics)
    /// (after a braking [`FaultReaction::torque`](crate::FaultReaction::torque), that of M + hD).
    pub fn mass_matrix_cholesky(&self) -> &DMatrix<f64> {
        &self.mass_matrix_cholesky
    }

    /// World placement of body `b` from the last forward kinematics (`None` past the last body).
    pub fn body_placement(&self, b: usize) -> Option<Isometry3<f64>> {
        (b < self.n).then(|| self.body_placement_at(b))
    }

    /// World placement of frame `frame` of `model` from the last forward kinematics (`None` for
    /// a frame the model does not have, or a workspace made for another model's size).
    pub fn frame_placement(&self, model: &RobotModel, frame: usize) -> Option<Isometry3<f64>> {
        let f = model.frames().get(frame)?;
        (model.nq() == self.n && f.body.is_none_or(|b| b < self.n)).then(|| self.frame_placement_at(model, frame))
    }

    /// Fills `out` (3 × n) with the linear Jacobian of the world point `p` rigidly attached to
    /// body `b` (`ṗ = out · q̇`; columns of joints after `b` are zero), from the last forward
    /// kinematics. Refused for a body past the last or an `out` of another width.
    pub fn point_jacobian(&self, b: usize, p: &Vector3<f64>, out: &mut nalgebra::Matrix3xX<f64>) -> Result<(), StateError> {
        if b >= self.n || out.ncols() != self.n {
            return Err(StateError::Length {
                what: if b >= self.n { "body" } else { "out" },
                expected: self.n,
                got: if b >= self.n { b } else { out.ncols() },
            });
        }
        self.point_jacobian_at(b, p, out);
        Ok(())
    }

    /// Number of degrees of freedom this workspace was made for.
    pub fn nq(&self) -> usize {
        self.n
    }

    /// World placement of a frame of the model, from the last forward kinematics.
    pub(crate) fn frame_placement_at(&self, model: &RobotModel, frame: usize) -> Isometry3<f64> {
        let f = &model.frames()[frame];
        match f.body {
            None => f.placement,
            Some(b) => self.body_placement_at(b) * f.placement,
        }
    }

    /// World placement of body `b`, from the last forward kinematics.
    pub(crate) fn body_placement_at(&self, b: usize) -> Isometry3<f64> {
        let r = nalgebra::Rotation3::from_matrix_unchecked(self.body_rotation[b]);
        Isometry3::from_parts(Translation3::from(self.body_position[b]), UnitQuaternion::from_rotation_matrix(&r))
    }

    /// Fills `out` (3 × n) with the linear Jacobian of the world point `p` rigidly attached to
    /// body `b`: `ṗ = out · q̇`; columns of joints after `b` are zero.
    pub(crate) fn point_jacobian_at(&self, b: usize, p: &Vector3<f64>, out: &mut nalgebra::Matrix3xX<f64>) {
        for k in 0..self.n {
            let col = if k <= b {
                self.motion_subspace[k].point_velocity(p)
            } else {
                Vector3::zeros()
            };
            out.set_column(k, &col);
        }
    }
}

#[inline]
fn check(model: &RobotModel, data: &Data, v: &[f64], what: &str) {
    assert_eq!(
        v.len(),
        model.nq(),
        "{what} has {} entries, the model has {} degrees of freedom",
        v.len(),
        model.nq()
    );
    assert_eq!(data.n, model.nq(), "Data was made for another model");
}

/// `R = I + sin θ [a]× + (1 − cos θ) [a]×²` (Rodrigues), from the joint's `[a]×` and `[a]×²`.
#[inline]
fn axis_angle(k: &JointConstants, theta: f64) -> Matrix3<f64> {
    let (s, c) = theta.sin_cos();
    Matrix3::identity() + k.axis_cross * s + k.axis_cross_sq * (1.0 - c)
}

/// Forward kinematics: body placements, motion subspaces and world inertias, the tip frame's
/// placement; with `qd`, also twists and `Ṡ`.
pub fn forward_kinematics(model: &RobotModel, data: &mut Data, q: &[f64], qd: Option<&[f64]>) {
    body_kinematics(model, data, q, qd);
    data.tip_placement = data.frame_placement_at(model, model.tip_index());
}

/// What a kinematics pass computes besides placements and motion subspaces, and in which
/// arithmetic.
#[derive(Clone, Copy, PartialEq)]
enum Pass {
    /// World inertias too, operation for operation as the shipped scenes were recorded (the
    /// controller's and the engines' pass: their logs stay the same to the bit).
    Stable,
    /// Placements and motion subspaces only (the Jacobian's pass; the same bits as `Stable`).
    NoInertias,
    /// World inertias in fewer operations, equal to `Stable` up to rounding: a joint or an
    /// origin about a coordinate axis turns two columns (no Rodrigues matrix, no matrix
    /// product), the world inertia is `(R L)(R L)ᵀ` with the body's Cholesky factor L (the
    /// mass matrix's pass).
    Lean,
}

/// [`forward_kinematics`] without the tip frame, for the algorithms that do not read it (M and
/// g: its quaternion is a tenth of the mass matrix's time).
fn body_kinematics(model: &RobotModel, data: &mut Data, q: &[f64], qd: Option<&[f64]>) {
    kinematics_pass(model, data, q, qd, Pass::Stable);
}

/// `R L` for a lower triangular `L`: 18 products.
#[inline]
fn times_lower(r: &Matrix3<f64>, l: &Matrix3<f64>) -> Matrix3<f64> {
    let (c0, c1, c2) = (r.column(0), r.column(1), r.column(2));
    Matrix3::from_columns(&[
        c0 * l[(0, 0)] + c1 * l[(1, 0)] + c2 * l[(2, 0)],
        c1 * l[(1, 1)] + c2 * l[(2, 1)],
        c2 * l[(2, 2)],
    ])
}

/// `rot ← rot · R(σ e_k, θ)` for a joint about the coordinate axis `σ e_k`: with (u, v) the
/// other two axes in cyclic order, `c_u ← cos φ c_u + sin φ c_v`, `c_v ← cos φ c_v − sin φ c_u`,
/// φ = σθ.
#[inline]
fn turn_about_coordinate_axis(rot: &mut Matrix3<f64>, k: usize, sigma: f64, theta: f64) {
    let (s, c) = theta.sin_cos();
    let s = sigma * s;
    turn_columns(rot, k, [c, s, -s, c]);
}

/// `rot ← rot · B` for a rotation `B` about `e_k`, given by its block `[B_uu, B_vu, B_uv, B_vv]`
/// on the other two axes (u, v) in cyclic order: only columns u and v change.
#[inline]
fn turn_columns(rot: &mut Matrix3<f64>, k: usize, b: [f64; 4]) {
    let (u, v) = ((k + 1) % 3, (k + 2) % 3);
    let (cu, cv) = (rot.column(u).into_owned(), rot.column(v).into_owned());
    rot.set_column(u, &(cu * b[0] + cv * b[1]));
    rot.set_column(v, &(cu * b[2] + cv * b[3]));
}

#[inline(always)]
fn kinematics_pass(model: &RobotModel, data: &mut Data, q: &[f64], qd: Option<&[f64]>, pass: Pass) {
    check(model, data, q, "q");
    if let Some(qd) = qd {
        check(model, data, qd, "qd");
    }
    let mut rot = Matrix3::identity();
    let mut pos = Vector3::zeros();
    let mut v_parent = Motion::ZERO;
    let constants = model.joint_constants();
    for (i, (joint, body)) in model.joints().iter().zip(model.bodies()).enumerate() {
        let k = &constants[i];
        pos += rot * joint.origin.translation.vector;
        match k.origin_turn.filter(|_| pass == Pass::Lean) {
            Some((a, block)) => turn_columns(&mut rot, a, block),
            None => rot *= k.origin_rotation,
        }
        let lean_axis = k.coordinate_axis.filter(|_| pass == Pass::Lean);
        let axis_w = match lean_axis {
            Some((a, sigma)) => rot.column(a) * sigma,
            None => rot * joint.axis.into_inner(),
        };
        let s = if joint.is_rotational() {
            // The joint frame rotates about its own axis: origin unchanged.
            match lean_axis {
                Some((a, sigma)) => turn_about_coordinate_axis(&mut rot, a, sigma, q[i]),
                None => rot *= axis_angle(k, q[i]),
            }
            Motion::new(pos.cross(&axis_w), axis_w)
        } else {
            pos += axis_w * q[i];
            Motion::new(axis_w, Vector3::zeros())
        };
        data.body_rotation[i] = rot;
        data.body_position[i] = pos;
        data.motion_subspace[i] = s;
        if pass != Pass::NoInertias {
            let com_w = pos + rot * body.com;
            data.inertia[i] = if pass == Pass::Lean {
                match &k.inertia_factor {
                    Some(l) => SpatialInertia::from_factor(body.mass, &com_w, &times_lower(&rot, l)),
                    None => SpatialInertia::from_body(body.mass, &com_w, &rot, &body.inertia),
                }
            } else {
                SpatialInertia::from_com(body.mass, &com_w, &(rot * body.inertia * rot.transpose()))
            };
        }
        if let Some(qd) = qd {
            data.motion_subspace_dot[i] = v_parent.cross(&s);
            v_parent += s.scale(qd[i]);
            data.twist[i] = v_parent;
        }
    }
}

fn composite_inertias(data: &mut Data) {
    let n = data.n;
    let mut acc = SpatialInertia::ZERO;
    for i in (0..n).rev() {
        acc += data.inertia[i];
        data.composite[i] = acc;
    }
}

fn crba_from_kinematics(data: &mut Data) {
    // Backward pass: I^c_j = I_j + I^c_{j+1}, and M_ij = S_iᵀ (I^c_j S_j) for i ≤ j (column j's
    // upper part, then mirrored).
    let n = data.n;
    let (s, m) = (&data.motion_subspace[..n], data.mass_matrix.as_mut_slice());
    let mut acc = SpatialInertia::ZERO;
    for j in (0..n).rev() {
        acc += data.inertia[j];
        let f = acc.mul(&s[j]);
        for (i, si) in s[..=j].iter().enumerate() {
            m[j * n + i] = si.dot(&f);
        }
    }
    mirror_upper(m, n);
}

/// `A_ji = A_ij` for i < j, in a column-major `n × n` slice.
fn mirror_upper(m: &mut [f64], n: usize) {
    for j in 0..n {
        for i in 0..j {
            m[i * n + j] = m[j * n + i];
        }
    }
}

/// Mass matrix `M(q)` by the composite rigid body algorithm.
pub fn mass_matrix<'d>(model: &RobotModel, data: &'d mut Data, q: &[f64]) -> &'d DMatrix<f64> {
    kinematics_pass(model, data, q, None, Pass::Lean);
    crba_from_kinematics(data);
    &data.mass_matrix
}

/// M(q) and the tip placement, each to the bit as [`compute_all_terms`] gives them (the same
/// kinematics, and the CRBA's `S_iᵀ I^c_j S_j` is the Coriolis pass's): the reference engine's
/// end-of-step energy, which needs no more.
pub(crate) fn mass_matrix_and_tip(model: &RobotModel, data: &mut Data, q: &[f64]) {
    forward_kinematics(model, data, q, None);
    crba_from_kinematics(data);
}

/// The Coriolis matrix and, with `with_mass`, M in the same pass: `M_ij = S_iᵀ I^c_j S_j` is the
/// `S_iᵀ f₂` of the Coriolis loop.
fn coriolis_and_mass(data: &mut Data, with_mass: bool) {
    // Composite sums over the subtree b ⪰ j of I_b, İ_b and the momenta I_b v_b.
    let n = data.n;
    let mut ic = SpatialInertia::ZERO;
    let mut icd = SpatialInertia::ZERO;
    let mut hc = Force::ZERO;
    for b in (0..n).rev() {
        let ib = data.inertia[b];
        ic += ib;
        icd += ib.derivative(&data.twist[b]);
        hc += ib.mul(&data.twist[b]);
        data.composite[b] = ic;
        data.composite_dot[b] = icd;
        data.composite_momentum[b] = hc;
    }
    // With B^c_j = ½[İ^c_j + (h^c_j)×̄*] (the sum of the B_b of the subtree):
    //   C_ij = S_iᵀ (I^c_j Ṡ_j + B^c_j S_j)          for i ⪯ j
    //   C_ji = Ṡ_iᵀ I^c_j S_j + S_iᵀ (B^c_j)ᵀ S_j     for i ≺ j
    // where (f ×̄*) m = m ×* f and ×̄* is skew, so (B^c)ᵀ S = ½[İ^c S − S ×* h^c].
    for j in 0..n {
        let s = data.motion_subspace[j];
        let sd = data.motion_subspace_dot[j];
        let idot_s = data.composite_dot[j].mul(&s);
        let s_x_h = s.cross_force(&data.composite_momentum[j]);
        let f1 = data.composite[j].mul(&sd) + (idot_s + s_x_h).scale(0.5);
        let f2 = data.composite[j].mul(&s);
        let f3 = (idot_s - s_x_h).scale(0.5);
        for i in 0..=j {
            let si = data.motion_subspace[i];
            data.coriolis_matrix[(i, j)] = si.dot(&f1);
            if i < j {
                data.coriolis_matrix[(j, i)] = data.motion_subspace_dot[i].dot(&f2) + si.dot(&f3);
            }
            if with_mass {
                let mij = si.dot(&f2);
                data.mass_matrix[(i, j)] = mij;
                data.mass_matrix[(j, i)] = mij;
            }
        }
    }
}

/// The Christoffel-consistent Coriolis matrix `C(q, q̇)`, `C_ij = Σ_k Γ_ijk q̇_k`, so that
/// `Ṁ = C + Cᵀ` (Echeandia & Wensing 2021; equals Pinocchio's `computeCoriolisMatrix`).
pub fn coriolis_matrix<'d>(model: &RobotModel, data: &'d mut Data, q: &[f64], qd: &[f64]) -> &'d DMatrix<f64> {
    forward_kinematics(model, data, q, Some(qd));
    coriolis_and_mass(data, false);
    &data.coriolis_matrix
}

fn gravity_from_kinematics(model: &RobotModel, data: &mut Data) {
    // Needs the composite inertias of the current kinematics.
    let ag = Motion::new(-model.gravity(), Vector3::zeros());
    for i in 0..data.n {
        data.gravity_torque[i] = data.motion_subspace[i].dot(&data.composite[i].mul(&ag));
    }
}

/// Gravity torque `g(q) = ∂V/∂q`: the torque that holds the arm still against gravity.
pub fn gravity_torque<'d>(model: &RobotModel, data: &'d mut Data, q: &[f64]) -> &'d DVector<f64> {
    body_kinematics(model, data, q, None);
    composite_inertias(data);
    gravity_from_kinematics(model, data);
    &data.gravity_torque
}

/// Recursive Newton–Euler on the current kinematics (with velocities), base acceleration
/// `a_g = (−g, 0)` when `with_gravity`; writes `τ` into `data.tau`.
fn rnea_from_kinematics(model: &RobotModel, data: &mut Data, qd: &[f64], qdd: Option<&[f64]>, with_gravity: bool) {
    let n = data.n;
    let mut a = if with_gravity {
        Motion::new(-model.gravity(), Vector3::zeros())
    } else {
        Motion::ZERO
    };
    for i in 0..n {
        a += data.motion_subspace_dot[i].scale(qd[i]);
        if let Some(qdd) = qdd {
            a += data.motion_subspace[i].scale(qdd[i]);
        }
        data.accel[i] = a;
        let ib = &data.inertia[i];
        let v = &data.twist[i];
        data.force[i] = ib.mul(&a) + v.cross_force(&ib.mul(v));
    }
    let mut f = Force::ZERO;
    for i in (0..n).rev() {
        f += data.force[i];
        data.tau[i] = data.motion_subspace[i].dot(&f);
    }
}

/// `C(q, q̇) q̇ + g(q)` by recursive Newton–Euler (q̈ = 0).
pub fn nonlinear_effects<'d>(model: &RobotModel, data: &'d mut Data, q: &[f64], qd: &[f64]) -> &'d DVector<f64> {
    forward_kinematics(model, data, q, Some(qd));
    rnea_from_kinematics(model, data, qd, None, true);
    data.nonlinear_effects.copy_from(&data.tau);
    &data.nonlinear_effects
}

/// Inverse dynamics `τ = M(q) q̈ + C(q, q̇) q̇ + g(q)` by recursive Newton–Euler.
pub fn inverse_dynamics<'d>(model: &RobotModel, data: &'d mut Data, q: &[f64], qd: &[f64], qdd: &[f64]) -> &'d DVector<f64> {
    check(model, data, qdd, "qdd");
    forward_kinematics(model, data, q, Some(qd));
    rnea_from_kinematics(model, data, qd, Some(qdd), true);
    &data.tau
}

/// Forward dynamics `q̈ = M(q)⁻¹ (τ − C(q, q̇) q̇ − g(q))`. Fails only if M is not positive
/// definite (a chain with massless bodies at the end).
pub fn forward_dynamics<'d>(
    model: &RobotModel,
    data: &'d mut Data,
    q: &[f64],
    qd: &[f64],
    tau: &[f64],
) -> Result<&'d DVector<f64>, NotPositiveDefinite> {
    check(model, data, tau, "tau");
    forward_kinematics(model, data, q, Some(qd));
    rnea_from_kinematics(model, data, qd, None, true);
    crba_from_kinematics(data);
    data.mass_matrix_cholesky.copy_from(&data.mass_matrix);
    cholesky_in_place(&mut data.mass_matrix_cholesky, data.n)?;
    for i in 0..data.n {
        data.qdd[i] = tau[i] - data.tau[i];
    }
    cholesky_solve(&data.mass_matrix_cholesky, &mut data.qdd);
    Ok(&data.qdd)
}

/// Kinetic energy `½ q̇ᵀ M q̇ = ½ Σ_b v_bᵀ I_b v_b`.
pub fn kinetic_energy(model: &RobotModel, data: &mut Data, q: &[f64], qd: &[f64]) -> f64 {
    forward_kinematics(model, data, q, Some(qd));
    (0..data.n)
        .map(|b| 0.5 * data.twist[b].dot(&data.inertia[b].mul(&data.twist[b])))
        .sum()
}

fn tip_jacobian_from_kinematics(model: &RobotModel, data: &mut Data, with_derivative: bool, qd: Option<&[f64]>) {
    let p = data.tip_placement.translation.vector;
    // Moved out and back (a zero-column matrix does not allocate), so the kernel can read the
    // rest of the workspace while it writes them.
    let mut j = std::mem::replace(&mut data.jacobian, Matrix6xX::zeros(0));
    let mut jd = std::mem::replace(&mut data.jacobian_dot, Matrix6xX::zeros(0));
    frame_jacobian_kernel(data, model.tip().body, &p, &mut j, with_derivative.then_some(&mut jd));
    data.jacobian = j;
    data.jacobian_dot = jd;
    if let (true, Some(qd)) = (with_derivative, qd) {
        let mut acc = Vector6::zeros();
        for k in 0..data.n {
            acc += data.jacobian_dot.column(k) * qd[k];
        }
        data.jacobian_dot_qd = acc;
    }
}

/// `J` (and `J̇`) of the world point `p` rigidly attached to `body` (`None`: the world), with
/// world-aligned axes, `[ṗ; ω] = J q̇`, from the last forward kinematics (with velocities for
/// `J̇`): column k is `[S_k,lin + S_k,ang × p; S_k,ang]` for the joints up to `body`.
fn frame_jacobian_kernel(data: &Data, body: Option<usize>, p: &Vector3<f64>, j: &mut Matrix6xX<f64>, mut jd: Option<&mut Matrix6xX<f64>>) {
    let last = body.map(|b| b as isize).unwrap_or(-1);
    let with_derivative = jd.is_some();
    let p_dot = if with_derivative && last >= 0 {
        data.twist[last as usize].point_velocity(p)
    } else {
        Vector3::zeros()
    };
    for k in 0..data.n {
        let (col, dcol) = if (k as isize) <= last {
            let s = &data.motion_subspace[k];
            let lin = s.point_velocity(p);
            let col = Vector6::new(lin.x, lin.y, lin.z, s.ang.x, s.ang.y, s.ang.z);
            let dcol = if with_derivative {
                // d/dt (S_lin + S_ang × p) = Ṡ_lin + Ṡ_ang × p + S_ang × ṗ
                let sd = &data.motion_subspace_dot[k];
                let dl = sd.point_velocity(p) + s.ang.cross(&p_dot);
                Vector6::new(dl.x, dl.y, dl.z, sd.ang.x, sd.ang.y, sd.ang.z)
            } else {
                Vector6::zeros()
            };
            (col, dcol)
        } else {
            (Vector6::zeros(), Vector6::zeros())
        };
        j.set_column(k, &col);
        if let Some(jd) = jd.as_deref_mut() {
            jd.set_column(k, &dcol);
        }
    }
}

/// The Jacobian `J` (6 × n) of frame `frame` of the model, world-aligned axes at the frame's
/// origin (`[ṗ; ω] = J q̇`), and with `jd` its time derivative `J̇` along q̇, from the last
/// [`forward_kinematics`] (with velocities for `J̇`; [`compute_all_terms`] runs one).
pub(crate) fn frame_jacobian_at(model: &RobotModel, data: &Data, frame: usize, j: &mut Matrix6xX<f64>, jd: Option<&mut Matrix6xX<f64>>) {
    let p = data.frame_placement_at(model, frame).translation.vector;
    frame_jacobian_kernel(data, model.frames()[frame].body, &p, j, jd);
}

/// The tip frame's Jacobian `J(q)` (6 × n), world-aligned axes at the tip point:
/// `[ṗ; ω] = J q̇`.
pub fn jacobian<'d>(model: &RobotModel, data: &'d mut Data, q: &[f64]) -> &'d Matrix6xX<f64> {
    kinematics_pass(model, data, q, None, Pass::NoInertias);
    data.tip_placement = data.frame_placement_at(model, model.tip_index());
    tip_jacobian_from_kinematics(model, data, false, None);
    &data.jacobian
}

/// The time derivative `J̇(q, q̇)` of the tip Jacobian along q̇ (also sets `data.jacobian` and
/// `data.jacobian_dot_qd`).
pub fn jacobian_time_derivative<'d>(model: &RobotModel, data: &'d mut Data, q: &[f64], qd: &[f64]) -> &'d Matrix6xX<f64> {
    forward_kinematics(model, data, q, Some(qd));
    tip_jacobian_from_kinematics(model, data, true, Some(qd));
    &data.jacobian_dot
}

/// Everything from one kinematics pass: M, C, g, `C q̇ + g` (= `C q̇ + g` from the matrix, which
/// equals RNEA's), the tip placement, Jacobian, `J̇` and `J̇ q̇`.
pub fn compute_all_terms(model: &RobotModel, data: &mut Data, q: &[f64], qd: &[f64]) {
    forward_kinematics(model, data, q, Some(qd));
    coriolis_and_mass(data, true);
    gravity_from_kinematics(model, data);
    for i in 0..data.n {
        let mut s = data.gravity_torque[i];
        for k in 0..data.n {
            s += data.coriolis_matrix[(i, k)] * qd[k];
        }
        data.nonlinear_effects[i] = s;
    }
    tip_jacobian_from_kinematics(model, data, true, Some(qd));
}
