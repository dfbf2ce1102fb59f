//! What a sampled plant is made of besides the arm's model, as plain data: the arm's options
//! (base, capsule radius, armature) and the obstacles. The rapier engine builds them
//! (`crate::engine::rapier`); without it they can still be read and checked.

use crate::error::{FieldError, check_range};
use crate::limits::{MAX_ANGLE, MAX_POSITION};
pub use crate::model::geometry::ObstacleShape;
use nalgebra::{Isometry3, Vector3};
use serde::{Deserialize, Serialize};

/// Options of the rapier arm.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmParams {
    /// Position of the arm's base in the world \[m\] (the base is not rotated, so the model's
    /// gravity is the world's).
    #[serde(default)]
    pub base: [f64; 3],
    /// Radius of the capsules generated along the links \[m\].
    #[serde(default = "default_radius")]
    pub link_radius: f64,
    /// Armature added to every joint [kg m²] (0: none). Documented remedy for stiff arms.
    #[serde(default)]
    pub armature: f64,
}

fn default_radius() -> f64 {
    0.03
}

impl ArmParams {
    /// Checks the numbers against [`crate::limits`].
    pub fn validate(&self) -> Result<(), FieldError> {
        use crate::limits::{LINK_RADIUS_RANGE, MAX_GAIN, MAX_POSITION};
        for x in self.base {
            check_range("base", x, -MAX_POSITION, MAX_POSITION, " m")?;
        }
        check_range("link_radius", self.link_radius, LINK_RADIUS_RANGE.0, LINK_RADIUS_RANGE.1, " m")?;
        check_range("armature", self.armature, 0.0, MAX_GAIN, " kg m²")
    }

    /// People need an arm without armature: the controller's M has none, so with it the
    /// effective mass, and the energy a contact would transfer, would be under-estimated.
    pub fn check_for_people(&self) -> Result<(), FieldError> {
        if self.armature != 0.0 {
            return Err(FieldError::new(
                "arm.armature",
                "must be 0 with people in the world (the controller's M has no armature: it would under-estimate the effective mass)",
            ));
        }
        Ok(())
    }
}

impl Default for ArmParams {
    fn default() -> Self {
        Self {
            base: [0.0; 3],
            link_radius: default_radius(),
            armature: 0.0,
        }
    }
}

/// One waypoint of a kinematic obstacle's script: its pose at time `t`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseWaypoint {
    /// Time \[s\].
    pub t: f64,
    /// Position in the world \[m\].
    pub position: [f64; 3],
    /// Rotation as roll, pitch, yaw \[rad\].
    #[serde(default)]
    pub rpy: [f64; 3],
}

/// An obstacle at a pose (position and rotation as roll, pitch, yaw). With `script`, it is a
/// kinematic body moved through the waypoints (linear in position and roll/pitch/yaw, held
/// before the first and after the last), pushing whatever it meets.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Obstacle {
    /// Its shape.
    pub shape: ObstacleShape,
    /// Position in the world \[m\] (unused with a script).
    #[serde(default)]
    pub position: [f64; 3],
    /// Rotation as roll, pitch, yaw \[rad\] (unused with a script).
    #[serde(default)]
    pub rpy: [f64; 3],
    /// Friction coefficient of its collider (dimensionless, default 0).
    #[serde(default)]
    pub friction: f64,
    /// Waypoints of a kinematic obstacle, in increasing time (empty: fixed).
    #[serde(default)]
    pub script: Vec<PoseWaypoint>,
}

fn check_pose(field: &str, position: &[f64; 3], rpy: &[f64; 3]) -> Result<(), FieldError> {
    for &x in position {
        check_range(&format!("{field}position"), x, -MAX_POSITION, MAX_POSITION, " m")?;
    }
    for &x in rpy {
        check_range(&format!("{field}rpy"), x, -MAX_ANGLE, MAX_ANGLE, " rad")?;
    }
    Ok(())
}

impl Obstacle {
    /// A fixed obstacle of `shape` at `position`, frictionless.
    pub fn fixed(shape: ObstacleShape, position: [f64; 3]) -> Self {
        Self {
            shape,
            position,
            rpy: [0.0; 3],
            friction: 0.0,
            script: Vec::new(),
        }
    }

    /// Checks every number; the error names the field.
    pub fn validate(&self) -> Result<(), FieldError> {
        self.shape.validate().map_err(|e| e.within("shape"))?;
        check_pose("", &self.position, &self.rpy)?;
        check_range("friction", self.friction, 0.0, 1e3, "")?;
        check_script("script", &self.script)?;
        Ok(())
    }

    /// The pose at time `t`: the fixed pose, or the script's.
    pub fn pose_at(&self, t: f64) -> Isometry3<f64> {
        let (position, rpy) = script_at(&self.script, t).unwrap_or((self.position, self.rpy));
        crate::model::pose_from_xyz_rpy(position, rpy)
    }
}

/// A script's position and roll/pitch/yaw at time `t`: linear between waypoints, held before
/// the first and after the last (a time that is not a number holds the first); `None` for an
/// empty script.
fn script_at(script: &[PoseWaypoint], t: f64) -> Option<([f64; 3], [f64; 3])> {
    Some(match script {
        [] => return None,
        [first, ..] if t.is_nan() || t <= first.t => (first.position, first.rpy),
        [.., last] if t >= last.t => (last.position, last.rpy),
        points => {
            let k = points.partition_point(|w| w.t <= t).clamp(1, points.len() - 1);
            let (a, b) = (&points[k - 1], &points[k]);
            let s = (t - a.t) / (b.t - a.t);
            let mix = |x: &[f64; 3], y: &[f64; 3]| [0, 1, 2].map(|i| x[i] + s * (y[i] - x[i]));
            (mix(&a.position, &b.position), mix(&a.rpy, &b.rpy))
        }
    })
}

/// Checks a script's waypoints: at most [`crate::limits::MAX_SAMPLES`], times increasing, poses
/// in range.
fn check_script(field: &str, script: &[PoseWaypoint]) -> Result<(), FieldError> {
    if script.len() > crate::limits::MAX_SAMPLES {
        return Err(FieldError::new(
            field,
            format!("{} waypoints; at most {}", script.len(), crate::limits::MAX_SAMPLES),
        ));
    }
    for (i, w) in script.iter().enumerate() {
        let at = format!("{field}[{i}]");
        check_range(&format!("{at}.t"), w.t, -crate::limits::MAX_TIME, crate::limits::MAX_TIME, " s")?;
        check_pose(&format!("{at}."), &w.position, &w.rpy)?;
        if i > 0 && w.t <= script[i - 1].t {
            return Err(FieldError::new(format!("{at}.t"), "waypoint times must increase"));
        }
        if let Some(before) = i.checked_sub(1).map(|p| &script[p]) {
            // The script moves roll, pitch and yaw in a straight line: the angular speed is at
            // most the sum of their rates (each a turn about a unit axis).
            let distance = (Vector3::from(w.position) - Vector3::from(before.position)).norm();
            let angle: f64 = w.rpy.iter().zip(&before.rpy).map(|(a, b)| (a - b).abs()).sum();
            check_obstacle_rate(&at, (distance, angle), w.t - before.t)?;
        }
    }
    Ok(())
}

/// A kinematic obstacle's move of `distance` m and `angle` rad in `dt` at most
/// [`crate::limits::MAX_TARGET_SPEED`] m/s and rad/s (a target's bound): a script segment, or
/// an app's next pose of it.
pub(crate) fn check_obstacle_rate(field: &str, (distance, angle): (f64, f64), dt: f64) -> Result<(), FieldError> {
    crate::error::check_target_speed(field, "the obstacle", distance / dt)?;
    let max = crate::limits::MAX_TARGET_SPEED;
    crate::error::check_target_rate(field, "the obstacle's rotation", angle / dt, max, "rad/s")
}

/// The spring-damper that holds a person's body region to its anchor (the person's own arm).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tether {
    /// Its stiffness \[N/m\] (default 500).
    #[serde(default = "default_tether_stiffness")]
    pub stiffness: f64,
    /// Its damping \[N s/m\] (default: critical, `2 √(k m_H)`).
    #[serde(default)]
    pub damping: Option<f64>,
}

fn default_tether_stiffness() -> f64 {
    500.0
}

impl Default for Tether {
    fn default() -> Self {
        Self {
            stiffness: default_tether_stiffness(),
            damping: None,
        }
    }
}

/// A person's body region in the world (`human_contact.md`): a dynamic body of the region's
/// effective mass, translating only, without gravity, tethered by a spring-damper to an anchor
/// that follows `path` (a hand reaching into the workspace, a forearm resting on the table).
/// Contacts with it are booked apart from other obstacles'.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Human {
    /// Its name (1 to [`crate::limits::MAX_NAME_CHARS`] ASCII letters, digits, `_` or `-`), not
    /// another person's of the same world.
    pub name: String,
    /// The body region: effective mass, stiffness, force and energy limits.
    pub region: crate::control::BodyRegion,
    /// Its shape (a ball, a capsule or a box), rotated by the first waypoint's roll/pitch/yaw.
    pub shape: ObstacleShape,
    /// The anchor's waypoints (at least one), linear between them, at most
    /// [`crate::limits::MAX_TARGET_SPEED`] apart per second.
    pub path: Vec<PoseWaypoint>,
    /// The tether to the anchor.
    #[serde(default)]
    pub tether: Tether,
}

impl Human {
    /// Checks that no person of `others` (those already in the world) has this one's name: the
    /// name is how the records, the summary and the figures tell people apart.
    pub(crate) fn check_name_distinct<'a>(&self, mut others: impl Iterator<Item = &'a Human>) -> Result<(), FieldError> {
        if others.any(|o| o.name == self.name) {
            return Err(FieldError::new(
                "name",
                format!("'{}' is the name of another person in the world", crate::text::escape(&self.name)),
            ));
        }
        Ok(())
    }

    /// Checks every number; the error names the field.
    pub fn validate(&self) -> Result<(), FieldError> {
        if !crate::report::output::is_identifier(&self.name) {
            return Err(FieldError::new(
                "name",
                format!(
                    "'{}' must be 1 to {} ASCII letters, digits, '_' or '-'",
                    crate::text::escape(&self.name),
                    crate::limits::MAX_NAME_CHARS
                ),
            ));
        }
        self.region.validate().map_err(|e| e.within("region"))?;
        crate::control::safety::check_person_shape(&self.shape)?;
        if self.path.is_empty() {
            return Err(FieldError::new("path", "give at least one waypoint"));
        }
        check_script("path", &self.path)?;
        // The anchor moves at the path's slope: no faster than a streamed or moving target.
        for (i, w) in self.path.windows(2).enumerate() {
            let d = (Vector3::from(w[1].position) - Vector3::from(w[0].position)).norm();
            crate::error::check_target_speed(&format!("path[{}]", i + 1), "the anchor", d / (w[1].t - w[0].t))?;
        }
        check_range("tether.stiffness", self.tether.stiffness, 0.0, crate::limits::MAX_GAIN, " N/m")?;
        if let Some(d) = self.tether.damping {
            check_range("tether.damping", d, 0.0, crate::limits::MAX_GAIN, " N s/m")?;
        }
        Ok(())
    }

    /// Checks the tether against the physics step `h`: it is applied explicitly, so it needs
    /// `h √(k / m_H) < 1` and `h c / m_H < 1`; and the path's waypoints at least
    /// [`crate::limits::MIN_WAYPOINT_GAP`] apart (its slope is the anchor's velocity).
    pub fn validate_for_step(&self, h: f64) -> Result<(), FieldError> {
        let m = self.region.mass;
        let (k, c) = (self.tether.stiffness, self.tether_damping());
        if !(h * (k / m).sqrt() < 1.0 && h * c / m < 1.0) {
            return Err(FieldError::new(
                "tether",
                format!(
                    "stiffness {k} N/m and damping {c} N s/m on {m} kg are too stiff for physics steps of {h} s (needs h √(k/m) < 1 and h c / m < 1)"
                ),
            ));
        }
        for (i, w) in self.path.windows(2).enumerate() {
            if w[1].t - w[0].t < crate::limits::MIN_WAYPOINT_GAP {
                return Err(FieldError::new(
                    format!("path[{}].t", i + 1),
                    format!("within {} s of the waypoint before", crate::limits::MIN_WAYPOINT_GAP),
                ));
            }
        }
        Ok(())
    }

    /// The tether's damping: the given one, or critical.
    pub fn tether_damping(&self) -> f64 {
        self.tether
            .damping
            .unwrap_or(2.0 * (self.tether.stiffness * self.region.mass).sqrt())
    }

    /// The anchor's position at `t` \[m\].
    pub fn anchor(&self, t: f64) -> Vector3<f64> {
        Vector3::from(script_at(&self.path, t).map_or([0.0; 3], |(p, _)| p))
    }

    /// The anchor's velocity at `t`: the slope of the path's segment (zero outside it) \[m/s\].
    pub fn anchor_velocity(&self, t: f64) -> Vector3<f64> {
        let p = &self.path;
        if p.len() < 2 || t.is_nan() || t < p[0].t || t >= p[p.len() - 1].t {
            return Vector3::zeros();
        }
        let k = p.partition_point(|w| w.t <= t).clamp(1, p.len() - 1);
        (Vector3::from(p[k].position) - Vector3::from(p[k - 1].position)) / (p[k].t - p[k - 1].t)
    }

    /// The person at t = 0 as a fixed obstacle (for the checks that nothing starts inside the
    /// arm).
    pub fn as_obstacle(&self) -> Obstacle {
        let p = self.anchor(0.0);
        Obstacle {
            rpy: self.path.first().map_or([0.0; 3], |w| w.rpy),
            ..Obstacle::fixed(self.shape.clone(), [p.x, p.y, p.z])
        }
    }

    /// The body's pose at t = 0: the anchor's, rotated by the first waypoint's roll/pitch/yaw.
    pub fn initial_pose(&self) -> Isometry3<f64> {
        let rpy = self.path.first().map_or([0.0; 3], |w| w.rpy);
        let p = self.anchor(0.0);
        crate::model::pose_from_xyz_rpy([p.x, p.y, p.z], rpy)
    }
}

/// A pose given in code (an app's [`Isometry3`]): every coordinate within ±[`crate::limits::MAX_POSITION`]
/// and a finite unit rotation (a quaternion built unchecked may be neither).
#[cfg(feature = "bevy")]
pub(crate) fn check_isometry(field: &str, pose: &Isometry3<f64>) -> Result<(), FieldError> {
    for &x in pose.translation.vector.iter() {
        check_range(field, x, -crate::limits::MAX_POSITION, crate::limits::MAX_POSITION, " m")?;
    }
    crate::control::check_unit_quaternion(field, pose.rotation.quaternion())
}
