//! Contact with people (`human_contact.md`): for each person near the arm, the closest point on
//! the arm and the normal u towards the person (parry's queries on the link capsules), the
//! robot's effective mass there along u, `m_R = (uᵀ J_p M⁻¹ J_pᵀ u)⁻¹` (Khatib 1995; Haddadin et
//! al. 2012), the reduced mass with the body region `μ = (1/m_H + 1/m_R)⁻¹`, the approach speed
//! and the energy a contact would transfer, `E = ½ μ v_rel²` (ISO/TS 15066 Annex A).
//!
//! The budget ([`SafetyParams`]) keeps E within the region's limit with two mechanisms, neither
//! of which can make energy unnoticed while the tank debits the sampled periods
//! (`debit_sampling`, on by default):
//! - **the approach damper** `τ_s = −d J_pᵀ u uᵀ J_p q̇`, on only while the point closes in on the
//!   person faster than the braking profile allows, `v_allow(δ) = √(v_safe² + 2 a δ)` with
//!   `v_safe = margin · √(2 E_max / μ)`; `d = (m_R/h)(1 − v_allow/v_R)` brings the closing speed
//!   to v_allow in one period and stays below the held damper's stability bound `2 m_R / h`
//!   (δ is the distance beyond `contact_distance`).
//!   It only dissipates. Its dissipation is not added to the tank's flows (that energy could be
//!   released towards the person again); being part of the held torque (and of the logged
//!   `τ_law`), it is part of τ_c in the sampled books, where it can offset a period's debit;
//! - **the hold in contact**: within `contact_distance` the allowed closing speed is zero, so
//!   the same damper brakes the point's closing motion; and while the point is not moving away
//!   from the person (`uᵀJ_p q̇ ≥ 0`), the one-sided yield removes what the controller still
//!   pushes into the person, `F_u = m_R uᵀ J_p M⁻¹ (τ − g)`: `τ ← τ − F_u J_pᵀ u`. Without it the
//!   held damper leaves a creep `h F_u / m_R` per period, and a resting hand pressed with 38 N
//!   took 1.6 J in half a second. The yield is removed force, not a damper: it can only hold
//!   back work the springs would have done on a point that closes in, and whatever a period
//!   still makes is the sampled controller's `δ = ΔS_c + τ_cᵀΔq`, debited from the tank. (A
//!   two-sided yield, also while the person pushes the arm away, made 0.78 J on the hand scene
//!   that an emptied tank could not pay.)
//!
//! Every link within the band of a person gets its own damper and yield; with k (link, person)
//! pairs near, each damper takes 1/k of its one-period gain, so that together they stay within
//! the held dampers' stability bound. The layer acts in [`super::Controller::step`] only: the
//! continuous-time [`super::Controller::evaluate`] (the reference engine, which has no people)
//! neither records nor keeps it.

use super::params::ControllerParams;
use crate::error::{FieldError, check_range};
use crate::model::geometry::{glam, link_shape, na, parry_pose};
use crate::model::linalg::cholesky_solve_slice;
use crate::model::{Data, ObstacleShape, RobotModel};
use nalgebra::{DMatrix, DVector, Isometry3, Matrix3xX, Vector3};
use parry3d_f64::shape::SharedShape;
use serde::{Deserialize, Serialize};

/// A body region of a person in ISO/TS 15066 Annex A's transient-contact model. The numbers are
/// the user's (the standard's tables or a risk assessment): give their source in the scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyRegion {
    /// The region's effective mass m_H \[kg\].
    pub mass: f64,
    /// Its effective spring constant k \[N/m\].
    pub stiffness: f64,
    /// Its transient contact force limit F_max \[N\].
    pub max_force: f64,
    /// The energy it tolerates \[J\] (default `F_max² / (2 k)`).
    #[serde(default)]
    pub max_energy: Option<f64>,
}

impl BodyRegion {
    /// The energy limit: `max_energy`, or `F_max² / (2 k)`.
    pub fn energy_limit(&self) -> f64 {
        self.max_energy.unwrap_or(self.max_force * self.max_force / (2.0 * self.stiffness))
    }

    /// Checks every number: the mass in [`crate::limits::BODY_MASS_RANGE`], the stiffness in
    /// \[1, [`crate::limits::MAX_GAIN`]\] N/m, the force positive and finite, and the energy
    /// limit ([`Self::energy_limit`], given or derived) in \[1e-9, [`crate::limits::MAX_ENERGY`]\] J.
    pub fn validate(&self) -> Result<(), FieldError> {
        let (lo, hi) = crate::limits::BODY_MASS_RANGE;
        check_range("mass", self.mass, lo, hi, " kg")?;
        check_range("stiffness", self.stiffness, 1.0, crate::limits::MAX_GAIN, " N/m")?;
        check_range("max_force", self.max_force, 1e-3, crate::limits::MAX_FORCE, " N")?;
        // The limit in force, given or derived, within the bounds a given one is held to.
        let field = if self.max_energy.is_some() { "max_energy" } else { "max_force" };
        let unit = if self.max_energy.is_some() {
            " J"
        } else {
            " J (the energy limit F_max²/(2k) without max_energy)"
        };
        check_range(field, self.energy_limit(), 1e-9, crate::limits::MAX_ENERGY, unit)
    }
}

/// Checks a person's shape: its dimensions, and a ball, a capsule or a box (a half-space is no
/// body region). The one check of scenes, worlds and controllers.
pub fn check_person_shape(shape: &ObstacleShape) -> Result<(), FieldError> {
    shape.validate().map_err(|e| e.within("shape"))?;
    if matches!(shape, ObstacleShape::HalfSpace { .. }) {
        return Err(FieldError::new("shape", "a person is a ball, a capsule or a box, not a half-space"));
    }
    Ok(())
}

/// The energy budget for contacts with people: the approach damper's band and braking profile,
/// and where the hold in contact starts (see the module's documentation).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetyParams {
    /// Distance from a person within which the approach damper acts \[m\] (default 0.3).
    #[serde(default = "default_band")]
    pub band: f64,
    /// The braking profile's deceleration a \[m/s²\] (default 2).
    #[serde(default = "default_braking")]
    pub braking: f64,
    /// The fraction of the region's limit speed allowed at contact (default 0.8: 64 % of the
    /// energy limit).
    #[serde(default = "default_margin")]
    pub margin: f64,
    /// Distance below which the arm may not close in at all (the hold in contact) \[m\] (default
    /// 0.015: rapier's contact manifolds were seen pushing across gaps of up to 1.1 cm, so a
    /// contact can act before the shapes touch).
    #[serde(default = "default_contact_distance")]
    pub contact_distance: f64,
}

fn default_band() -> f64 {
    0.3
}
fn default_braking() -> f64 {
    2.0
}
fn default_margin() -> f64 {
    0.8
}
fn default_contact_distance() -> f64 {
    0.015
}

impl Default for SafetyParams {
    fn default() -> Self {
        Self {
            band: default_band(),
            braking: default_braking(),
            margin: default_margin(),
            contact_distance: default_contact_distance(),
        }
    }
}

impl SafetyParams {
    /// Checks every number: band and contact distance in \[0, 10\] m (the contact distance within
    /// the band), braking in \[0, 1e3\] m/s², margin in (0, 1].
    pub fn validate(&self) -> Result<(), FieldError> {
        check_range("band", self.band, 0.0, 10.0, " m")?;
        check_range("braking", self.braking, 0.0, 1e3, " m/s²")?;
        check_range("margin", self.margin, 1e-6, 1.0, "")?;
        check_range("contact_distance", self.contact_distance, 0.0, self.band, " m")
    }
}

/// A person near the arm, as the controller sees it at a period's start: the body region, its
/// shape, its pose and velocity in the arm's base frame.
#[derive(Clone, Debug)]
pub(crate) struct PersonSlot {
    region: BodyRegion,
    shape: SharedShape,
    /// False until the first motion: an unplaced person is logged at the horizon, and acts on
    /// nothing.
    placed: bool,
    pose: Isometry3<f64>,
    velocity: Vector3<f64>,
}

/// What the controller computed for one person at a period's start.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PersonRecord {
    /// Distance between the arm and the person \[m\] (negative: penetration).
    pub distance: f64,
    /// The link (body index) with the closest point.
    pub link: usize,
    /// The closest point on the arm, base frame \[m\].
    pub point: Vector3<f64>,
    /// u: the unit normal from the arm towards the person, base frame.
    pub normal: Vector3<f64>,
    /// `uᵀ J_p q̇`: how fast the arm's point closes in \[m/s\].
    pub robot_speed: f64,
    /// `v_rel = uᵀ (J_p q̇ − v_H)`: how fast the two close in \[m/s\].
    pub approach_speed: f64,
    /// `m_R = (uᵀ J_p M⁻¹ J_pᵀ u)⁻¹` \[kg\] (infinite where the point cannot move along u).
    pub effective_mass: f64,
    /// `μ = (1/m_H + 1/m_R)⁻¹` \[kg\].
    pub reduced_mass: f64,
    /// `½ μ max(v_rel, 0)²`: the energy a contact now would transfer \[J\].
    pub energy_predicted: f64,
    /// The region's energy limit \[J\].
    pub energy_limit: f64,
    /// The arm's allowed closing speed at the nearest link, `max(v_allow(δ) − max(−uᵀv_H, 0), 0)`
    /// \[m/s\] (0 without a budget, or with the person beyond the band).
    pub allowed_speed: f64,
    /// The approach damper's gain d \[N s/m\] (0: off).
    pub damping: f64,
    /// The push into the person removed by the one-sided yield \[N\] (0: none).
    pub yield_force: f64,
}

/// The people the controller watches, their last records and the scratch of the queries.
#[derive(Clone, Debug)]
pub(crate) struct SafetyLayer {
    links: Vec<SharedShape>,
    /// The last query's closest point of each link to each person (person-major): distance,
    /// point, normal.
    near: Vec<(f64, Vector3<f64>, Vector3<f64>)>,
    people: Vec<PersonSlot>,
    records: Vec<PersonRecord>,
    scratch: Vec<PersonRecord>,
    w: DVector<f64>,
    y: DVector<f64>,
    jp: Matrix3xX<f64>,
}

/// How far the queries look \[m\]: a person farther away is logged at this distance.
const HORIZON: f64 = 1e4;

/// `‖J_pᵀu‖ / ‖J_p‖` at or below which a point is taken not to move along `u`. Rounding leaves
/// about `1e-16 · |p|` over the lever arms in `J_p` and over the gap in a normal `u` found by
/// parry's GJK (a ball's is exact): far below for positions within
/// ±[`crate::limits::MAX_POSITION`] and millimetre levers and gaps, though a gap under 0.1 mm at
/// 1e3 m from the origin can reach it. A direction the arm can move along by a nanometre per
/// metre of its reach is above it. Just above, `m_R ≈ 1/‖w‖²` is real and very large: the damper
/// then brakes the point's approach in one period, as it should.
const IMMOBILE_DIRECTION: f64 = 1e-9;

impl SafetyLayer {
    /// For an arm of `model` with link capsules of `radius`, watching `people` (each unplaced,
    /// so logged at the horizon and acting on nothing, until its first motion).
    pub fn new(model: &RobotModel, radius: f64, people: &[(BodyRegion, ObstacleShape)]) -> Result<Self, FieldError> {
        check_range(
            "link_radius",
            radius,
            crate::limits::LINK_RADIUS_RANGE.0,
            crate::limits::LINK_RADIUS_RANGE.1,
            " m",
        )?;
        if people.len() > crate::limits::MAX_PEOPLE {
            return Err(FieldError::new(
                "people",
                format!("{} people; at most {}", people.len(), crate::limits::MAX_PEOPLE),
            ));
        }
        let mut slots = Vec::with_capacity(people.len());
        for (i, (region, shape)) in people.iter().enumerate() {
            region.validate().map_err(|e| e.within(&format!("people[{i}].region")))?;
            check_person_shape(shape).map_err(|e| e.within(&format!("people[{i}]")))?;
            slots.push(PersonSlot {
                region: region.clone(),
                shape: shape.shape(),
                placed: false,
                pose: Isometry3::identity(),
                velocity: Vector3::zeros(),
            });
        }
        let n = model.nq();
        Ok(Self {
            links: (0..n).map(|i| link_shape(model, i, radius)).collect(),
            near: vec![(HORIZON, Vector3::zeros(), Vector3::x()); n * slots.len()],
            records: vec![PersonRecord::default(); slots.len()],
            scratch: vec![PersonRecord::default(); slots.len()],
            people: slots,
            w: DVector::zeros(n),
            y: DVector::zeros(n),
            jp: Matrix3xX::zeros(n),
        })
    }

    /// Sets person `i`'s pose and velocity (base frame), checked: finite, within twice the
    /// position bound (a world point within it, seen from a base within it), a unit rotation, a
    /// speed below 1e3 m/s.
    pub fn set_motion(&mut self, i: usize, pose: &Isometry3<f64>, velocity: &Vector3<f64>) -> Result<(), FieldError> {
        let count = self.people.len();
        let slot = self
            .people
            .get_mut(i)
            .ok_or_else(|| FieldError::new("person", format!("{i}: the controller watches {count} people")))?;
        for &x in pose.translation.vector.iter() {
            check_range(
                "pose",
                x,
                -2.0 * crate::limits::MAX_POSITION,
                2.0 * crate::limits::MAX_POSITION,
                " m",
            )?;
        }
        super::check_unit_quaternion("pose", pose.rotation.quaternion())?;
        for &v in velocity.iter() {
            check_range(
                "velocity",
                v,
                -crate::limits::MAX_TARGET_SPEED,
                crate::limits::MAX_TARGET_SPEED,
                " m/s",
            )?;
        }
        slot.pose = *pose;
        slot.velocity = *velocity;
        slot.placed = true;
        Ok(())
    }

    /// The records of the last successful step, one per person.
    pub fn records(&self) -> &[PersonRecord] {
        &self.records
    }

    /// The records as the step being evaluated writes them (committed by [`Self::commit`]).
    pub fn commit(&mut self) {
        std::mem::swap(&mut self.records, &mut self.scratch);
    }

    /// Every person's record at the evaluated dynamics `data` (kinematics, M's Cholesky factor
    /// `chol_m`, g) and q̇; with a budget, the approach damper added into `torque`, held
    /// over the period `h`. Allocates nothing.
    pub fn evaluate(
        &mut self,
        data: &Data,
        chol_m: &DMatrix<f64>,
        qd: &[f64],
        h: f64,
        params: &ControllerParams,
        torque: &mut DVector<f64>,
    ) {
        for i in 0..self.people.len() {
            let mut r = self.closest(data, i);
            if self.people[i].placed {
                self.effective_mass(data, chol_m, qd, &mut r);
                self.predict(i, &mut r);
            }
            self.scratch[i] = r;
        }
        let Some(budget) = &params.safety else { return };
        // Every link within the band of any person gets its damper, each at 1/k of its
        // one-period gain when k (link, person) pairs are near, so that together they stay
        // below the held dampers' stability bound `2 m_R / h`.
        let near = self.near.iter().filter(|(d, _, _)| *d <= budget.band).count();
        for i in 0..self.people.len() {
            let mut logged = self.scratch[i];
            self.keep_budget_on_every_link(budget, data, chol_m, qd, h * near as f64, i, &mut logged, torque);
            self.scratch[i] = logged;
        }
    }

    /// The budget at every link within the band of person `i` (a hand can touch two links at
    /// once): each link's closest point gets its damper and yield, over a period `h` (scaled
    /// by the caller). The yields are applied link after link, so a later link's may put back a
    /// little push at an earlier link's point (the `J_pᵀu` are not M⁻¹-orthogonal). Their gains
    /// and yields add up in `logged`.
    #[allow(clippy::too_many_arguments)]
    fn keep_budget_on_every_link(
        &mut self,
        budget: &SafetyParams,
        data: &Data,
        chol_m: &DMatrix<f64>,
        qd: &[f64],
        h: f64,
        i: usize,
        logged: &mut PersonRecord,
        torque: &mut DVector<f64>,
    ) {
        let n = self.links.len();
        for b in 0..n {
            let (distance, point, normal) = self.near[i * n + b];
            if distance > budget.band {
                continue;
            }
            let mut r = PersonRecord {
                distance,
                link: b,
                point,
                normal,
                ..PersonRecord::default()
            };
            self.effective_mass(data, chol_m, qd, &mut r);
            self.predict(i, &mut r);
            self.keep_budget(budget, &data.gravity_torque, h, &mut r, torque);
            logged.damping += r.damping;
            logged.yield_force += r.yield_force;
            if b == logged.link {
                logged.allowed_speed = r.allowed_speed;
            }
        }
    }

    /// The closest point between the link capsules and person `i`, and the normal u from the
    /// arm towards the person; each link's own closest point is kept in `near`. A ball person
    /// takes parry's `contact` query (ball against convex: it also gives penetrations); any
    /// other shape takes the GJK closest points, since parry's penetration depth for two convex
    /// shapes (EPA) allocates and can fail: an intersecting link is then at distance 0, its
    /// normal from its segment's point nearest the person's centre towards that centre.
    fn closest(&mut self, data: &Data, i: usize) -> PersonRecord {
        let n = self.links.len();
        let mut best = PersonRecord {
            distance: HORIZON,
            normal: Vector3::x(),
            ..PersonRecord::default()
        };
        for b in 0..n {
            self.near[i * n + b].0 = HORIZON;
            if !self.people[i].placed {
                continue;
            }
            let Some(c) = self.link_to_person(data, b, i) else {
                continue;
            };
            self.near[i * n + b] = c;
            if c.0 < best.distance {
                (best.distance, best.link, best.point, best.normal) = (c.0, b, c.1, c.2);
            }
        }
        best
    }

    /// Link `b`'s closest point to person `i`: distance, point, normal (see [`Self::closest`]).
    fn link_to_person(&self, data: &Data, b: usize, i: usize) -> Option<(f64, Vector3<f64>, Vector3<f64>)> {
        use parry3d_f64::query::{ClosestPoints, PointQuery, closest_points, contact};
        let p = &self.people[i];
        let (link, person) = (data.body_placement_at(b), parry_pose(&p.pose));
        let pose = parry_pose(&link);
        let (shape, other) = (self.links[b].as_ref(), p.shape.as_ref());
        if p.shape.as_ball().is_some() {
            let c = contact(&pose, shape, &person, other, HORIZON).ok()??;
            return Some((c.dist, na(c.point1), na(c.normal1)));
        }
        match closest_points(&pose, shape, &person, other, HORIZON).ok()? {
            ClosestPoints::WithinMargin(a, o) => {
                let (a, o) = (na(a), na(o));
                let d = (o - a).norm();
                (d > 0.0).then(|| (d, a, (o - a) / d))
            }
            ClosestPoints::Intersecting => {
                // The point of the link's segment nearest the person's centre (a ball link's:
                // its centre), and the way to that centre.
                let centre = nalgebra::Point3::from(p.pose.translation.vector);
                let local = link.inverse_transform_point(&centre).coords;
                let on_segment = self.links[b]
                    .as_capsule()
                    .map_or(Vector3::zeros(), |c| na(c.segment.project_local_point(glam(&local), true).point));
                let at = (link * nalgebra::Point3::from(on_segment)).coords;
                let u = centre.coords - at;
                let u = if u.norm() > 0.0 { u.normalize() } else { Vector3::x() };
                Some((0.0, at, u))
            }
            ClosestPoints::Disjoint => None,
        }
    }

    /// `w = J_pᵀ u`, `y = M⁻¹ w`, `m_R = 1 / (wᵀ y)` and the arm's closing speed `wᵀ q̇`. Along a
    /// direction the point cannot move (`‖w‖ ≤ IMMOBILE_DIRECTION · ‖J_p‖`, as on a planar
    /// arm touched across its plane) `m_R = ∞`, so no damper and no yield: `w` there is rounding
    /// noise, whose finite `m_R ≈ 1/‖w‖²` would brake (or yield along) a direction the noise chose.
    fn effective_mass(&mut self, data: &Data, chol_m: &DMatrix<f64>, qd: &[f64], r: &mut PersonRecord) {
        let n = self.w.len();
        data.point_jacobian_at(r.link, &r.point, &mut self.jp);
        self.w.gemv_tr(1.0, &self.jp, &r.normal, 0.0);
        self.y.copy_from(&self.w);
        cholesky_solve_slice(chol_m, n, self.y.as_mut_slice());
        let inverse = self.w.dot(&self.y);
        let mobile = self.w.norm() > IMMOBILE_DIRECTION * self.jp.norm();
        r.effective_mass = if inverse > 0.0 && mobile { 1.0 / inverse } else { f64::INFINITY };
        r.robot_speed = self.w.iter().zip(qd).map(|(w, v)| w * v).sum();
    }

    /// μ, the approach speed and `E = ½ μ max(v_rel, 0)²` of person `i`.
    fn predict(&self, i: usize, r: &mut PersonRecord) {
        let p = &self.people[i];
        let m_h = p.region.mass;
        r.reduced_mass = if r.effective_mass.is_finite() {
            m_h * r.effective_mass / (m_h + r.effective_mass)
        } else {
            m_h
        };
        r.approach_speed = r.robot_speed - r.normal.dot(&p.velocity);
        let v = r.approach_speed.max(0.0);
        r.energy_predicted = 0.5 * r.reduced_mass * v * v;
        r.energy_limit = p.region.energy_limit();
    }

    /// The approach damper (module documentation) into `torque`.
    fn keep_budget(&self, budget: &SafetyParams, gravity: &DVector<f64>, h: f64, r: &mut PersonRecord, torque: &mut DVector<f64>) {
        let v_safe = budget.margin * (2.0 * r.energy_limit / r.reduced_mass).sqrt();
        // In contact the arm may not close in at all: the damper holds it (it cannot press on).
        let v_allow = if r.distance <= budget.contact_distance {
            0.0
        } else {
            (v_safe * v_safe + 2.0 * budget.braking * (r.distance - budget.contact_distance)).sqrt()
        };
        let person_closing = (r.approach_speed - r.robot_speed).max(0.0);
        r.allowed_speed = (v_allow - person_closing).max(0.0);
        if !r.effective_mass.is_finite() {
            return;
        }
        if r.distance <= budget.band && r.robot_speed > r.allowed_speed {
            r.damping = (r.effective_mass / h) * (1.0 - r.allowed_speed / r.robot_speed);
            torque.axpy(-r.damping * r.robot_speed, &self.w, 1.0);
        }
        if r.distance <= budget.contact_distance && r.robot_speed >= 0.0 {
            // F_u = m_R yᵀ(τ − g): what the controller (with the damper) still pushes into the
            // person at the point; removed while the point is not moving away.
            let push = r.effective_mass
                * self
                    .y
                    .iter()
                    .zip(torque.iter().zip(gravity.iter()))
                    .map(|(y, (t, g))| y * (t - g))
                    .sum::<f64>();
            if push > 0.0 {
                r.yield_force = push;
                torque.axpy(-push, &self.w, 1.0);
            }
        }
    }
}
