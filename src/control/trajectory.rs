//! Commanded targets over time (`extensions.md`, "Moving targets"): the primary task's pose
//! x₁d(t) with its velocity, and the null-space task's joint target q_d(t) with its velocity.
//!
//! Waypoints are interpolated piecewise linearly or with the minimum-jerk profile
//! `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵` (zero velocity and acceleration at every waypoint); orientations
//! are interpolated along the shortest rotation, `R(s) = exp(s·φ) R_a` with
//! `φ = log(R_b R_aᵀ)` (world frame), so the angular velocity is `ṡ φ`. A circle starts from rest
//! with a minimum-jerk ramp of its angular speed. Before the first waypoint and after the last
//! the target holds still.

use crate::error::{FieldError, check_range};
use crate::limits::{MAX_ANGLE, MAX_JOINT_SPEED, MAX_POSITION, MAX_SAMPLES, MAX_TARGET_SPEED, MAX_TIME, MIN_WAYPOINT_GAP};
use nalgebra::{DVector, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// How waypoints are joined.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Interpolation {
    /// Straight lines at constant speed (the velocity jumps at waypoints).
    Linear,
    /// The minimum-jerk profile between consecutive waypoints (rest at each).
    #[default]
    MinimumJerk,
}

/// A pose waypoint of the primary task: the translational target (one value per translational
/// coordinate of the task, or three in the target frame, as `target`), and the orientation
/// (roll, pitch, yaw, in the scene's angle unit) when the task has rotations.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Waypoint {
    /// Time of the waypoint \[s\].
    pub t: f64,
    /// The translational target \[m\] (empty for a task without translations).
    #[serde(default)]
    pub position: Vec<f64>,
    /// The orientation as roll, pitch, yaw (rad in code; the scene's angle unit in a scene).
    #[serde(default)]
    pub rpy: Option<[f64; 3]>,
}

/// The primary task's commanded target over time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Trajectory {
    /// Waypoints at increasing times, joined by `interpolation`.
    Waypoints {
        /// How consecutive waypoints are joined (default: minimum jerk).
        #[serde(default)]
        interpolation: Interpolation,
        /// The waypoints, in increasing time.
        points: Vec<Waypoint>,
    },
    /// A circle of `radius` about `center` in the plane normal to `normal` (world frame),
    /// starting at angle `phase` at time `start`, one revolution per `period`, its angular speed
    /// ramped up from rest over `ramp` seconds. The orientation holds the task's `orientation`.
    Circle {
        /// Centre of the circle, world frame \[m\].
        center: [f64; 3],
        /// Radius \[m\].
        radius: f64,
        /// Normal of the circle's plane, world frame (need not be unit).
        normal: [f64; 3],
        /// Duration of one revolution \[s\].
        period: f64,
        /// Angle on the circle at `start` \[rad\].
        #[serde(default)]
        phase: f64,
        /// Time the motion starts \[s\].
        #[serde(default)]
        start: f64,
        /// Duration of the minimum-jerk ramp of the angular speed from rest \[s\].
        #[serde(default)]
        ramp: f64,
    },
}

/// A joint-space waypoint of the null-space task (in the scene's angle unit).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointWaypoint {
    /// Time of the waypoint \[s\].
    pub t: f64,
    /// The joint target, one value per joint (rad in code; the scene's angle unit in a scene).
    pub q: Vec<f64>,
}

/// The null-space task's commanded joint target over time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum JointTrajectory {
    /// Joint waypoints at increasing times, joined by `interpolation`.
    Waypoints {
        /// How consecutive waypoints are joined (default: minimum jerk).
        #[serde(default)]
        interpolation: Interpolation,
        /// The waypoints, in increasing time.
        points: Vec<JointWaypoint>,
    },
}

/// A commanded pose with its velocity (world frame): what a trajectory gives at a time, or what
/// an application streams.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseCommand {
    /// Commanded tip position \[m\].
    pub position: Vector3<f64>,
    /// Its velocity [m/s].
    pub velocity: Vector3<f64>,
    /// Commanded tip orientation.
    pub orientation: UnitQuaternion<f64>,
    /// Its angular velocity [rad/s].
    pub angular_velocity: Vector3<f64>,
}

impl PoseCommand {
    /// At rest at a pose.
    pub fn at_rest(position: Vector3<f64>, orientation: UnitQuaternion<f64>) -> Self {
        Self {
            position,
            velocity: Vector3::zeros(),
            orientation,
            angular_velocity: Vector3::zeros(),
        }
    }

    /// Every number finite and within [`crate::limits::MAX_POSITION`] (positions) and
    /// [`crate::limits::MAX_TARGET_SPEED`] (velocities).
    pub fn validate(&self) -> Result<(), FieldError> {
        for (f, v, bound) in [
            ("position", self.position, MAX_POSITION),
            ("velocity", self.velocity, crate::limits::MAX_TARGET_SPEED),
            ("angular_velocity", self.angular_velocity, crate::limits::MAX_TARGET_SPEED),
        ] {
            if !v.iter().all(|x| x.is_finite() && x.abs() <= bound) {
                return Err(FieldError::new(f, format!("must be finite, each component within ±{bound:e}")));
            }
        }
        check_unit_quaternion("orientation", self.orientation.quaternion())
    }
}

/// The minimum-jerk profile and its rate: `s(τ)`, `ds/dτ` for τ ∈ [0, 1].
fn minimum_jerk(tau: f64) -> (f64, f64) {
    let t = tau.clamp(0.0, 1.0);
    let s = t * t * t * (10.0 - 15.0 * t + 6.0 * t * t);
    let ds = 30.0 * t * t * (1.0 - t) * (1.0 - t);
    (s, ds)
}

/// The segment of the increasing waypoint times that contains `t` (binary search), and
/// (s, ṡ) along it; `None` before the first or after the last time (hold still).
fn segment<T>(points: &[T], time: impl Fn(&T) -> f64, t: f64, how: Interpolation) -> Option<(usize, f64, f64)> {
    let k = points.partition_point(|p| time(p) <= t);
    if k == 0 || k == points.len() {
        return None;
    }
    let (t0, t1) = (time(&points[k - 1]), time(&points[k]));
    let d = t1 - t0;
    let tau = (t - t0) / d;
    let (s, ds) = match how {
        Interpolation::Linear => (tau, 1.0),
        Interpolation::MinimumJerk => minimum_jerk(tau),
    };
    Some((k - 1, s, ds / d))
}

impl Trajectory {
    /// The command at time `t`. `position_of` turns a waypoint's `position` into the world
    /// position, `hold` is the orientation when waypoints give none.
    pub(crate) fn at(
        &self,
        t: f64,
        position_of: impl Fn(&[f64]) -> Vector3<f64>,
        orientation_of: impl Fn(&Waypoint) -> UnitQuaternion<f64>,
    ) -> PoseCommand {
        match self {
            Trajectory::Waypoints { interpolation, points } => {
                let Some(first) = points.first() else {
                    return PoseCommand::at_rest(Vector3::zeros(), UnitQuaternion::identity());
                };
                let last = points.last().expect("not empty");
                match segment(points, |w| w.t, t, *interpolation) {
                    None if t < first.t => PoseCommand::at_rest(position_of(&first.position), orientation_of(first)),
                    None => PoseCommand::at_rest(position_of(&last.position), orientation_of(last)),
                    Some((i, s, ds)) => {
                        let (a, b) = (&points[i], &points[i + 1]);
                        let (pa, pb) = (position_of(&a.position), position_of(&b.position));
                        let (ra, rb) = (orientation_of(a), orientation_of(b));
                        let phi = (rb * ra.inverse()).scaled_axis();
                        PoseCommand {
                            position: pa + (pb - pa) * s,
                            velocity: (pb - pa) * ds,
                            orientation: UnitQuaternion::from_scaled_axis(phi * s) * ra,
                            angular_velocity: phi * ds,
                        }
                    }
                }
            }
            Trajectory::Circle {
                center,
                radius,
                normal,
                period,
                phase,
                start,
                ramp,
            } => {
                let (u, v) = plane_axes(&Vector3::from(*normal));
                let omega = 2.0 * std::f64::consts::PI / period;
                let tau = (t - start).max(0.0);
                let (angle, rate) = if *ramp > 0.0 && tau < *ramp {
                    let x = tau / ramp;
                    let (s, _) = minimum_jerk(x);
                    (omega * ramp * x.powi(4) * (2.5 - 3.0 * x + x * x), omega * s)
                } else if *ramp > 0.0 {
                    (omega * (0.5 * ramp + tau - ramp), omega)
                } else {
                    (omega * tau, if t >= *start { omega } else { 0.0 })
                };
                let theta = phase + angle;
                let (s, c) = theta.sin_cos();
                PoseCommand {
                    position: Vector3::from(*center) + (u * c + v * s) * *radius,
                    velocity: (v * c - u * s) * (*radius * rate),
                    orientation: orientation_of(&Waypoint {
                        t,
                        position: Vec::new(),
                        rpy: None,
                    }),
                    angular_velocity: Vector3::zeros(),
                }
            }
        }
    }

    /// Checks the numbers; `position_len` is the length a waypoint's position must have, and
    /// `rotations` whether waypoints may carry orientations.
    pub fn validate(&self, position_len: usize, rotations: bool) -> Result<(), FieldError> {
        match self {
            Trajectory::Waypoints { points, interpolation } => {
                check_waypoint_count(points.len())?;
                for (i, w) in points.iter().enumerate() {
                    let f = |x: &str| format!("points[{i}].{x}");
                    check_waypoint_time(i, w.t, i.checked_sub(1).map(|p| points[p].t))?;
                    check_waypoint_values(
                        &f("position"),
                        &w.position,
                        position_len,
                        || format!("the task needs {position_len}"),
                        " m",
                    )?;
                    match (w.rpy, rotations) {
                        (Some(_), false) => return Err(FieldError::new(f("rpy"), "the task has no rotations")),
                        (Some(r), true) => r.iter().try_for_each(|&x| check_range(&f("rpy"), x, -MAX_ANGLE, MAX_ANGLE, ""))?,
                        _ => {}
                    }
                    if let Some(before) = i.checked_sub(1).map(|p| &points[p]) {
                        check_pose_segment(i, before, w, *interpolation)?;
                    }
                }
                Ok(())
            }
            Trajectory::Circle {
                center,
                radius,
                normal,
                period,
                phase,
                start,
                ramp,
            } => {
                if position_len == 0 {
                    // Its motion would be ignored: a rotations-only task has no position.
                    return Err(FieldError::new(
                        "center",
                        "the task has no position coordinates for a circle to move",
                    ));
                }
                for &x in center {
                    check_range("center", x, -MAX_POSITION, MAX_POSITION, " m")?;
                }
                check_range("radius", *radius, 0.0, MAX_POSITION, " m")?;
                if Vector3::from(*center).norm() + radius > MAX_POSITION {
                    return Err(FieldError::new(
                        "radius",
                        format!("the circle leaves the workspace bound: |center| + radius must be ≤ {MAX_POSITION} m"),
                    ));
                }
                crate::error::check_direction("normal", normal)?;
                check_range("period", *period, 1e-3, MAX_TIME, " s")?;
                crate::error::check_target_speed("period", "the circle's target", 2.0 * std::f64::consts::PI * radius / period)?;
                check_range("phase", *phase, -MAX_ANGLE, MAX_ANGLE, " rad")?;
                check_range("start", *start, -MAX_TIME, MAX_TIME, " s")?;
                check_range("ramp", *ramp, 0.0, MAX_TIME, " s")
            }
        }
    }
}

/// Two unit vectors spanning the plane normal to `n`.
fn plane_axes(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let n = n.normalize();
    let helper = if n.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let u = (helper - n * n.dot(&helper)).normalize();
    (u, n.cross(&u))
}

impl JointTrajectory {
    /// q_d(t) and q̇_d(t) into `q`, `qd`.
    pub(crate) fn at(&self, t: f64, q: &mut DVector<f64>, qd: &mut DVector<f64>) {
        let JointTrajectory::Waypoints { interpolation, points } = self;
        let (Some(first), Some(last)) = (points.first(), points.last()) else {
            return;
        };
        qd.fill(0.0);
        match segment(points, |w| w.t, t, *interpolation) {
            None if t < first.t => q.copy_from_slice(&first.q),
            None => q.copy_from_slice(&last.q),
            Some((i, s, ds)) => {
                let (a, b) = (&points[i].q, &points[i + 1].q);
                for j in 0..q.len() {
                    q[j] = a[j] + (b[j] - a[j]) * s;
                    qd[j] = (b[j] - a[j]) * ds;
                }
            }
        }
    }

    /// Checks the numbers against a robot with `n` joints.
    pub fn validate(&self, n: usize) -> Result<(), FieldError> {
        let JointTrajectory::Waypoints { points, interpolation } = self;
        check_waypoint_count(points.len())?;
        for (i, w) in points.iter().enumerate() {
            let f = |x: &str| format!("points[{i}].{x}");
            check_waypoint_time(i, w.t, i.checked_sub(1).map(|p| points[p].t))?;
            check_waypoint_values(&f("q"), &w.q, n, || format!("the robot has {n} joints"), "")?;
            if let Some(before) = i.checked_sub(1).map(|p| &points[p]) {
                // The fastest joint of the segment (the message is formed only for a refusal).
                let peak = peak_rate(*interpolation) / (w.t - before.t);
                let rates = before.q.iter().zip(&w.q).map(|(a, b)| peak * (b - a).abs());
                if let Some((j, rate)) = rates.enumerate().find(|(_, r)| *r > MAX_JOINT_SPEED) {
                    let what = format!("joint {j}'s target");
                    crate::error::check_target_rate(&f("q"), &what, rate, MAX_JOINT_SPEED, "rad/s (m/s)")?;
                }
            }
        }
        Ok(())
    }

    /// The same trajectory with every joint value mapped (unit conversion).
    pub fn map_q(&self, f: impl Fn(&[f64]) -> Vec<f64>) -> Self {
        let JointTrajectory::Waypoints { interpolation, points } = self;
        JointTrajectory::Waypoints {
            interpolation: *interpolation,
            points: points.iter().map(|w| JointWaypoint { t: w.t, q: f(&w.q) }).collect(),
        }
    }
}

/// 1 to `MAX_SAMPLES` waypoints.
fn check_waypoint_count(n: usize) -> Result<(), FieldError> {
    if n == 0 || n > MAX_SAMPLES {
        return Err(FieldError::new("points", format!("{n} waypoints; 1 to {MAX_SAMPLES}")));
    }
    Ok(())
}

/// A waypoint's position or joint values: `len` of them (`expected` says why, for the error),
/// each within ±`MAX_POSITION`.
fn check_waypoint_values(field: &str, values: &[f64], len: usize, expected: impl Fn() -> String, unit: &str) -> Result<(), FieldError> {
    if values.len() != len {
        return Err(FieldError::new(field, format!("has {} entries, {}", values.len(), expected())));
    }
    values
        .iter()
        .try_for_each(|&x| check_range(field, x, -MAX_POSITION, MAX_POSITION, unit))
}

/// The largest `ds/dτ` of an interpolation: 1 for a line, `30τ²(1 − τ)²` at τ = ½ for the
/// minimum-jerk profile. A segment's peak speed is this times its distance over its duration.
fn peak_rate(how: Interpolation) -> f64 {
    match how {
        Interpolation::Linear => 1.0,
        Interpolation::MinimumJerk => 1.875,
    }
}

/// The segment from `a` to waypoint `i` = `b`: its peak speed and (both with orientations)
/// its peak turn rate at most [`MAX_TARGET_SPEED`], as a streamed target's.
fn check_pose_segment(i: usize, a: &Waypoint, b: &Waypoint, how: Interpolation) -> Result<(), FieldError> {
    let peak = peak_rate(how) / (b.t - a.t);
    let distance: f64 = a.position.iter().zip(&b.position).map(|(x, y)| (y - x).powi(2)).sum::<f64>().sqrt();
    crate::error::check_target_speed(&format!("points[{i}].position"), "the target", peak * distance)?;
    if let (Some(ra), Some(rb)) = (a.rpy, b.rpy) {
        let qa = UnitQuaternion::from_euler_angles(ra[0], ra[1], ra[2]);
        let qb = UnitQuaternion::from_euler_angles(rb[0], rb[1], rb[2]);
        let angle = (qb * qa.inverse()).angle();
        crate::error::check_target_rate(
            &format!("points[{i}].rpy"),
            "the target's orientation",
            peak * angle,
            MAX_TARGET_SPEED,
            "rad/s",
        )?;
    }
    Ok(())
}

/// Waypoint `i`'s time: in range, and at least `MIN_WAYPOINT_GAP` after the one before, to
/// the rounding of the times (so that decimal times 1 ms apart, whose difference rounds below
/// 1 ms, pass): a few ulps of the larger time.
fn check_waypoint_time(i: usize, t: f64, before: Option<f64>) -> Result<(), FieldError> {
    let field = format!("points[{i}].t");
    check_range(&field, t, -MAX_TIME, MAX_TIME, " s")?;
    match before {
        Some(b) if t - b < MIN_WAYPOINT_GAP - 4.0 * f64::EPSILON * t.abs().max(b.abs()).max(1.0) => Err(FieldError::new(
            field,
            format!("waypoint times must increase by at least {MIN_WAYPOINT_GAP} s"),
        )),
        _ => Ok(()),
    }
}

/// A rotation given in code: a finite quaternion of unit norm (to 1e-6). A quaternion built
/// with `new_unchecked` may be zero or of any norm; it is refused rather than normalised.
pub(crate) fn check_unit_quaternion(field: &str, q: &nalgebra::Quaternion<f64>) -> Result<(), FieldError> {
    let norm = q.norm();
    if q.coords.iter().all(|x| x.is_finite()) && (norm - 1.0).abs() <= 1e-6 {
        Ok(())
    } else {
        Err(FieldError::new(
            field,
            format!(
                "the rotation's quaternion has norm {}: it must be a finite unit quaternion",
                crate::text::num(norm)
            ),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn minimum_jerk_starts_and_ends_at_rest() {
        assert_eq!(minimum_jerk(0.0), (0.0, 0.0));
        assert_eq!(minimum_jerk(1.0), (1.0, 0.0));
        let (s, _) = minimum_jerk(0.5);
        assert!((s - 0.5).abs() < 1e-15);
        // ds/dτ is the derivative of s.
        let h = 1e-6;
        let fd = (minimum_jerk(0.3 + h).0 - minimum_jerk(0.3 - h).0) / (2.0 * h);
        assert!((fd - minimum_jerk(0.3).1).abs() < 1e-8);
    }

    #[test]
    fn circle_velocity_is_the_derivative_of_its_position() {
        let c = Trajectory::Circle {
            center: [0.5, 0.3, 0.0],
            radius: 0.1,
            normal: [0.0, 0.0, 1.0],
            period: 2.0,
            phase: 0.4,
            start: 0.5,
            ramp: 1.0,
        };
        let at = |t: f64| c.at(t, |_| Vector3::zeros(), |_| UnitQuaternion::identity());
        for t in [0.2, 0.7, 1.3, 2.5] {
            let h = 1e-6;
            let fd = (at(t + h).position - at(t - h).position) / (2.0 * h);
            assert!((fd - at(t).velocity).norm() < 1e-7, "t = {t}: {fd} vs {}", at(t).velocity);
            assert!(((at(t).position - Vector3::new(0.5, 0.3, 0.0)).norm() - 0.1).abs() < 1e-12);
        }
    }

    #[test]
    fn waypoint_angular_velocity_is_the_derivative_of_the_orientation() {
        let w = |t: f64, rpy: [f64; 3]| Waypoint {
            t,
            position: vec![0.0; 3],
            rpy: Some(rpy),
        };
        let tr = Trajectory::Waypoints {
            interpolation: Interpolation::MinimumJerk,
            points: vec![w(0.0, [0.0, 0.0, 0.0]), w(1.0, [0.4, -0.3, 1.2])],
        };
        let ori = |p: &Waypoint| {
            let r = p.rpy.unwrap_or([0.0; 3]);
            UnitQuaternion::from_euler_angles(r[0], r[1], r[2])
        };
        let at = |t: f64| tr.at(t, Vector3::from_column_slice, ori);
        let (t, h) = (0.37, 1e-6);
        // ω (world) from R(t + h) R(t − h)ᵀ.
        let fd = (at(t + h).orientation * at(t - h).orientation.inverse()).scaled_axis() / (2.0 * h);
        assert!((fd - at(t).angular_velocity).norm() < 1e-6, "{fd} vs {}", at(t).angular_velocity);
        assert!(at(1.0).orientation.angle_to(&ori(&w(1.0, [0.4, -0.3, 1.2]))) < 1e-12);
    }
}
