//! Spatial (6D) vectors in Plücker coordinates, expressed in the world frame at the world origin.
//!
//! Ordering is **linear first, then angular**, the same as the frame Jacobian rows
//! (Pinocchio's convention). A motion vector `v = (v_O, ω)` holds the velocity of the body-fixed
//! point that momentarily coincides with the world origin and the angular velocity; a force
//! vector `f = (f, n_O)` holds the force and the moment about the world origin.
//!
//! Working in the world frame makes the composite-body algorithms plain sums (no frame
//! transforms in the backward pass), as in Pinocchio's world-frame CRBA and Coriolis algorithms.

use nalgebra::{Matrix3, Vector3};

/// A spatial motion vector (twist, acceleration, motion subspace column): `(linear, angular)`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Motion {
    pub lin: Vector3<f64>,
    pub ang: Vector3<f64>,
}

/// A spatial force vector (wrench, momentum): `(force, moment about the world origin)`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Force {
    pub lin: Vector3<f64>,
    pub ang: Vector3<f64>,
}

impl Motion {
    pub const ZERO: Motion = Motion {
        lin: Vector3::new(0.0, 0.0, 0.0),
        ang: Vector3::new(0.0, 0.0, 0.0),
    };

    #[inline]
    pub fn new(lin: Vector3<f64>, ang: Vector3<f64>) -> Self {
        Self { lin, ang }
    }

    /// Motion cross product `self ×m: m` (derivative of a body-fixed motion vector moving with
    /// twist `self`): `(ω × m_l + v × m_a, ω × m_a)`.
    #[inline]
    pub fn cross(&self, m: &Motion) -> Motion {
        Motion {
            lin: self.ang.cross(&m.lin) + self.lin.cross(&m.ang),
            ang: self.ang.cross(&m.ang),
        }
    }

    /// Force cross product `self ×* f`: `(ω × f, v × f + ω × n)`.
    #[inline]
    pub fn cross_force(&self, f: &Force) -> Force {
        Force {
            lin: self.ang.cross(&f.lin),
            ang: self.lin.cross(&f.lin) + self.ang.cross(&f.ang),
        }
    }

    /// Power pairing `mᵀ f`.
    #[inline]
    pub fn dot(&self, f: &Force) -> f64 {
        self.lin.dot(&f.lin) + self.ang.dot(&f.ang)
    }

    #[inline]
    pub fn scale(&self, s: f64) -> Motion {
        Motion {
            lin: self.lin * s,
            ang: self.ang * s,
        }
    }

    /// The velocity of the point `p` of the moving frame: `v_O + ω × p`.
    #[inline]
    pub fn point_velocity(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.lin + self.ang.cross(p)
    }
}

impl std::ops::Add for Motion {
    type Output = Motion;
    #[inline]
    fn add(self, o: Motion) -> Motion {
        Motion {
            lin: self.lin + o.lin,
            ang: self.ang + o.ang,
        }
    }
}
impl std::ops::AddAssign for Motion {
    #[inline]
    fn add_assign(&mut self, o: Motion) {
        self.lin += o.lin;
        self.ang += o.ang;
    }
}
impl std::ops::Add for Force {
    type Output = Force;
    #[inline]
    fn add(self, o: Force) -> Force {
        Force {
            lin: self.lin + o.lin,
            ang: self.ang + o.ang,
        }
    }
}
impl std::ops::AddAssign for Force {
    #[inline]
    fn add_assign(&mut self, o: Force) {
        self.lin += o.lin;
        self.ang += o.ang;
    }
}
impl std::ops::Sub for Force {
    type Output = Force;
    #[inline]
    fn sub(self, o: Force) -> Force {
        Force {
            lin: self.lin - o.lin,
            ang: self.ang - o.ang,
        }
    }
}
impl Force {
    pub const ZERO: Force = Force {
        lin: Vector3::new(0.0, 0.0, 0.0),
        ang: Vector3::new(0.0, 0.0, 0.0),
    };
    #[inline]
    pub fn scale(&self, s: f64) -> Force {
        Force {
            lin: self.lin * s,
            ang: self.ang * s,
        }
    }
}

/// A spatial inertia expressed at the world origin by its ten parameters:
/// mass `m`, first moment `h = m c` (c: centre of mass) and rotational inertia about the origin
/// `I_O = Ī_c − m [c]×²`. It maps a twist to the momentum
/// `I v = (m v_O − h × ω,  h × v_O + I_O ω)`.
///
/// Spatial inertias add, so composite inertias are sums of the parameters. The same form with
/// `m = 0` holds the time derivative `İ = v ×* I − I v×` of a world-frame inertia.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpatialInertia {
    pub mass: f64,
    pub h: Vector3<f64>,
    pub inertia_o: Matrix3<f64>,
}

impl Default for SpatialInertia {
    fn default() -> Self {
        Self::ZERO
    }
}

#[inline]
fn skew_sq_scaled(c: &Vector3<f64>, m: f64) -> Matrix3<f64> {
    // −m [c]×² = m (|c|² I − c cᵀ)
    let cc = c.norm_squared();
    Matrix3::new(
        m * (cc - c.x * c.x),
        -m * c.x * c.y,
        -m * c.x * c.z,
        -m * c.y * c.x,
        m * (cc - c.y * c.y),
        -m * c.y * c.z,
        -m * c.z * c.x,
        -m * c.z * c.y,
        m * (cc - c.z * c.z),
    )
}

/// `A Bᵀ` for a product known to be symmetric: its upper triangle, mirrored.
#[inline]
fn symmetric_product(a: &Matrix3<f64>, b: &Matrix3<f64>) -> Matrix3<f64> {
    let mut out = Matrix3::zeros();
    for c in 0..3 {
        for r in 0..=c {
            let v = a[(r, 0)] * b[(c, 0)] + a[(r, 1)] * b[(c, 1)] + a[(r, 2)] * b[(c, 2)];
            out[(r, c)] = v;
            out[(c, r)] = v;
        }
    }
    out
}

impl SpatialInertia {
    pub const ZERO: SpatialInertia = SpatialInertia {
        mass: 0.0,
        h: Vector3::new(0.0, 0.0, 0.0),
        inertia_o: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// From mass, world centre of mass and rotational inertia about the centre of mass
    /// (already rotated into world axes).
    #[inline]
    pub fn from_com(mass: f64, com: &Vector3<f64>, inertia_com: &Matrix3<f64>) -> Self {
        Self {
            mass,
            h: com * mass,
            inertia_o: inertia_com + skew_sq_scaled(com, mass),
        }
    }

    /// [`Self::from_com`] with the rotational inertia given in body axes, `Ī_w = (R Ī) Rᵀ`
    /// formed as a symmetric product: the lean kinematics' form for an Ī without a Cholesky
    /// factor, equal to `from_com` up to rounding.
    #[inline]
    pub fn from_body(mass: f64, com: &Vector3<f64>, rot: &Matrix3<f64>, inertia_body: &Matrix3<f64>) -> Self {
        Self::from_com(mass, com, &symmetric_product(&(rot * inertia_body), rot))
    }

    /// [`Self::from_com`] with `Ī_w = B Bᵀ` for `B = R L`, `Ī = L Lᵀ` the body's factor (the
    /// lean kinematics' form for a positive definite Ī: 36 products instead of 45).
    #[inline]
    pub fn from_factor(mass: f64, com: &Vector3<f64>, b: &Matrix3<f64>) -> Self {
        Self::from_com(mass, com, &symmetric_product(b, b))
    }

    /// Momentum (or force) `I v`.
    #[inline]
    pub fn mul(&self, v: &Motion) -> Force {
        Force {
            lin: v.lin * self.mass - self.h.cross(&v.ang),
            ang: self.h.cross(&v.lin) + self.inertia_o * v.ang,
        }
    }

    /// Time derivative of this world-frame inertia for a body moving with twist `v`:
    /// `İ = v ×* I − I v×`. Mass is constant, `ḣ = m v_O + ω × h`, and the angular block is
    /// `[ω]× I_O − I_O [ω]× − [v_O]× [h]× − [h]× [v_O]×`.
    #[inline]
    pub fn derivative(&self, v: &Motion) -> SpatialInertia {
        let w = v.ang;
        let hdot = v.lin * self.mass + w.cross(&self.h);
        let wx = w.cross_matrix();
        let vx = v.lin.cross_matrix();
        let hx = self.h.cross_matrix();
        let idot_o = -vx * hx + wx * self.inertia_o - hx * vx - self.inertia_o * wx;
        SpatialInertia {
            mass: 0.0,
            h: hdot,
            inertia_o: idot_o,
        }
    }
}

impl std::ops::Add for SpatialInertia {
    type Output = SpatialInertia;
    #[inline]
    fn add(self, o: SpatialInertia) -> SpatialInertia {
        SpatialInertia {
            mass: self.mass + o.mass,
            h: self.h + o.h,
            inertia_o: self.inertia_o + o.inertia_o,
        }
    }
}
impl std::ops::AddAssign for SpatialInertia {
    #[inline]
    fn add_assign(&mut self, o: SpatialInertia) {
        self.mass += o.mass;
        self.h += o.h;
        self.inertia_o += o.inertia_o;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn to6(i: &SpatialInertia) -> nalgebra::Matrix6<f64> {
        let mut m = nalgebra::Matrix6::zeros();
        for k in 0..6 {
            let mut e = Motion::ZERO;
            if k < 3 {
                e.lin[k] = 1.0
            } else {
                e.ang[k - 3] = 1.0
            }
            let f = i.mul(&e);
            for r in 0..3 {
                m[(r, k)] = f.lin[r];
                m[(r + 3, k)] = f.ang[r];
            }
        }
        m
    }
    fn crm(v: &Motion) -> nalgebra::Matrix6<f64> {
        let mut m = nalgebra::Matrix6::zeros();
        for k in 0..6 {
            let mut e = Motion::ZERO;
            if k < 3 {
                e.lin[k] = 1.0
            } else {
                e.ang[k - 3] = 1.0
            }
            let f = v.cross(&e);
            for r in 0..3 {
                m[(r, k)] = f.lin[r];
                m[(r + 3, k)] = f.ang[r];
            }
        }
        m
    }

    #[test]
    fn inertia_derivative_matches_cross_operator_form() {
        let i = SpatialInertia::from_com(
            1.3,
            &Vector3::new(0.2, -0.4, 0.7),
            &Matrix3::new(0.3, 0.01, 0.02, 0.01, 0.2, -0.03, 0.02, -0.03, 0.1),
        );
        let v = Motion::new(Vector3::new(0.3, -1.1, 0.4), Vector3::new(-0.7, 0.5, 0.9));
        let c = crm(&v);
        let expected = -c.transpose() * to6(&i) - to6(&i) * c;
        let got = to6(&i.derivative(&v));
        assert!((expected - got).abs().max() < 1e-13, "{expected} {got}");
        // Symmetric spatial inertia.
        let m = to6(&i);
        assert!((m - m.transpose()).abs().max() < 1e-15);
    }
}
