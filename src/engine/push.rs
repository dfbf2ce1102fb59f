//! Human-like pushes: a force at a point of a link, along a direction, rising and falling
//! smoothly the way a hand push does, and seeded random trains of them for stress runs.

use crate::error::{FieldError, check_range};
use crate::limits::{MAX_FORCE, MAX_POSITION, MAX_PUSHES, MAX_TIME, MIN_PUSH_DURATION};
use crate::model::RobotModel;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// The time course of a push over its duration, `s = (t − onset)/duration ∈ [0, 1]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum PushProfile {
    /// `16 s² (1 − s)²`: the bell of a minimum-jerk hand motion (zero force and slope at both
    /// ends), peak 1 at `s = ½`.
    #[default]
    MinimumJerk,
    /// `½ (1 − cos 2πs)`.
    RaisedCosine,
}

impl PushProfile {
    /// The profile's value at the normalised time `s`, in \[0, 1\] (peak 1 at `s = ½`); zero
    /// outside `[0, 1]`.
    pub fn shape(self, s: f64) -> f64 {
        if !(0.0..=1.0).contains(&s) {
            return 0.0;
        }
        match self {
            PushProfile::MinimumJerk => 16.0 * s * s * (1.0 - s) * (1.0 - s),
            PushProfile::RaisedCosine => 0.5 * (1.0 - (2.0 * std::f64::consts::PI * s).cos()),
        }
    }
}

/// One push: `peak` newtons along `direction` (world), at `point` (in the frame of `link`),
/// from `onset` for `duration` seconds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Push {
    /// Name of the pushed link (a frame of the model, not one fixed to the base).
    pub link: String,
    /// Point of application in the link's frame \[m\] (default: the frame's origin).
    #[serde(default)]
    pub point: [f64; 3],
    /// Direction of the force (world frame; any non-zero length, normalised when resolved).
    pub direction: [f64; 3],
    /// Peak force \[N\], ≥ 0 and at most [`crate::limits::MAX_FORCE`].
    pub peak: f64,
    /// Time the push starts \[s\].
    pub onset: f64,
    /// Duration of the push \[s\] (> 0).
    pub duration: f64,
    /// Time course of the force (default: [`PushProfile::MinimumJerk`]).
    #[serde(default)]
    pub profile: PushProfile,
}

/// A seeded random train of pushes on the given links.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PushTrain {
    /// Seed of the random generator (the same seed gives the same pushes).
    pub seed: u64,
    /// Number of pushes, at most [`crate::limits::MAX_PUSHES`].
    pub count: usize,
    /// Links to push, each with a point range along its x axis from 0 to `reach` \[m\].
    pub links: Vec<String>,
    /// Largest distance of a push point from the link's origin, along its x axis \[m\].
    pub reach: f64,
    /// The pushes lie in the plane spanned by these directions (world), random in angle.
    pub plane: [[f64; 3]; 2],
    /// Onset of the first push \[s\].
    pub start: f64,
    /// `(min, max)` of the gap between the end of a push and the next onset \[s\], drawn
    /// uniformly.
    pub gap: (f64, f64),
    /// `(min, max)` of the pushes' peak force \[N\], drawn uniformly.
    pub peak: (f64, f64),
    /// `(min, max)` of the pushes' duration \[s\], drawn uniformly.
    pub duration: (f64, f64),
}

/// A push resolved against a model: the body and the point in the body frame.
#[derive(Clone, Debug, PartialEq)]
pub struct ResolvedPush {
    /// Index of the pushed body (as [`crate::Frame::body`]).
    pub body: usize,
    /// Point of application in the body frame \[m\].
    pub point: Vector3<f64>,
    /// Unit direction of the force (world frame).
    pub direction: Vector3<f64>,
    /// Peak force \[N\].
    pub peak: f64,
    /// Time the push starts \[s\].
    pub onset: f64,
    /// Duration of the push \[s\].
    pub duration: f64,
    /// Time course of the force.
    pub profile: PushProfile,
}

impl ResolvedPush {
    /// The force at time t (world frame).
    pub fn force(&self, t: f64) -> Vector3<f64> {
        self.direction * (self.peak * self.profile.shape((t - self.onset) / self.duration))
    }
}

use crate::error::check_direction;

impl Push {
    /// Checks the numbers against [`crate::limits`] and finds the link; the error names the
    /// field.
    pub fn resolve(&self, model: &RobotModel) -> Result<ResolvedPush, FieldError> {
        let f = model
            .frame_index(&self.link)
            .ok_or_else(|| FieldError::new("link", format!("'{}' is not a link of the robot", self.link)))?;
        let frame = &model.frames()[f];
        let body = frame
            .body
            .ok_or_else(|| FieldError::new("link", format!("'{}' is fixed to the base and cannot be pushed", self.link)))?;
        check_point("point", &Vector3::from(self.point))?;
        let d = check_direction("direction", &self.direction)?;
        let point = (frame.placement * nalgebra::Point3::from(Vector3::from(self.point))).coords;
        let resolved = ResolvedPush {
            body,
            point,
            direction: d.normalize(),
            peak: self.peak,
            onset: self.onset,
            duration: self.duration,
            profile: self.profile,
        };
        resolved.validate(model.nq())?;
        Ok(resolved)
    }
}

/// A point within ±[`MAX_POSITION`] on every axis.
fn check_point(field: &str, p: &Vector3<f64>) -> Result<(), FieldError> {
    for &x in p.iter() {
        check_range(field, x, -MAX_POSITION, MAX_POSITION, " m")?;
    }
    Ok(())
}

/// A body of an arm with `bodies` links.
fn check_body(body: usize, bodies: usize) -> Result<(), FieldError> {
    if body < bodies {
        Ok(())
    } else {
        Err(FieldError::new(
            "body",
            format!(
                "{body} is not a link of the arm (it has {bodies}: 0 to {})",
                bodies.saturating_sub(1)
            ),
        ))
    }
}

impl ResolvedPush {
    /// Checks a push for an arm of `bodies` links (the same bounds as a scene's pushes): the
    /// body exists, the point is within reach of the limits, the direction is a finite unit
    /// vector, the peak, onset and duration are in range.
    pub fn validate(&self, bodies: usize) -> Result<(), FieldError> {
        check_body(self.body, bodies)?;
        check_point("point", &self.point)?;
        let d = self.direction;
        if !(d.iter().all(|x| x.is_finite()) && (d.norm() - 1.0).abs() <= 1e-6) {
            return Err(FieldError::new("direction", "must be a finite unit vector"));
        }
        check_range("peak", self.peak, 0.0, MAX_FORCE, " N")?;
        check_range("onset", self.onset, 0.0, MAX_TIME, " s")?;
        check_range("duration", self.duration, MIN_PUSH_DURATION, MAX_TIME, " s")
    }
}

impl ResolvedPush {
    /// Checks a push for a plant sampled every `dt` (the engines read a push's force once, at
    /// the start of each control period): it must last at least two periods, or it would act in
    /// one sample at most, or in none.
    pub fn check_period(&self, dt: f64) -> Result<(), FieldError> {
        match under_two_periods(self.duration, dt) {
            Some((d, two)) => Err(FieldError::new(
                "duration",
                format!(
                    "{d} s is shorter than two control periods ({two} s): the force is read once per period, so the push would be lost"
                ),
            )),
            None => Ok(()),
        }
    }
}

/// The rule of [`ResolvedPush::check_period`]: a push of `duration` read once per period `dt`
/// must last two periods. `Some` (the duration and two periods, formatted) where it does not.
fn under_two_periods(duration: f64, dt: f64) -> Option<(String, String)> {
    (duration < 2.0 * dt).then(|| (crate::text::num(duration), crate::text::num(2.0 * dt)))
}

/// The pushes on one arm of `bodies` links sampled every `dt` (a scene's, an [`crate::ArmSpec`]'s,
/// the plugin's): at most [`MAX_PUSHES`], each valid and at least two periods long; `field`
/// names the list.
pub(crate) fn check_pushes(field: &str, pushes: &[ResolvedPush], bodies: usize, dt: f64) -> Result<(), FieldError> {
    if pushes.len() > MAX_PUSHES {
        return Err(FieldError::new(field, format!("{} pushes; at most {MAX_PUSHES}", pushes.len())));
    }
    for (i, p) in pushes.iter().enumerate() {
        p.validate(bodies)
            .and_then(|()| p.check_period(dt))
            .map_err(|e| e.within(&format!("{field}[{i}]")))?;
    }
    Ok(())
}

impl HandForce {
    /// Checks the forces held on an arm of `bodies` links together: at most
    /// [`crate::limits::MAX_HAND_FORCES`], each valid; fields are within `what` (`hands[1].force`).
    #[cfg_attr(not(any(feature = "rapier", feature = "mujoco")), allow(dead_code))]
    pub(crate) fn validate_all(hands: &[HandForce], bodies: usize, what: &str) -> Result<(), FieldError> {
        let max = crate::limits::MAX_HAND_FORCES;
        if hands.len() > max {
            return Err(FieldError::new(what, format!("{} forces; at most {max}", hands.len())));
        }
        for (i, h) in hands.iter().enumerate() {
            h.validate(bodies).map_err(|e| e.within(&format!("{what}[{i}]")))?;
        }
        Ok(())
    }

    /// Checks a held force for an arm of `bodies` links: the body exists, the point and the
    /// force are finite and within the limits ([`MAX_POSITION`], [`MAX_FORCE`]).
    pub fn validate(&self, bodies: usize) -> Result<(), FieldError> {
        check_body(self.body, bodies)?;
        check_point("point", &self.point)?;
        let f = self.force.norm();
        if !(self.force.iter().all(|x| x.is_finite()) && f <= MAX_FORCE) {
            return Err(FieldError::new(
                "force",
                format!("|force| = {} N is not a finite number in [0, {MAX_FORCE:e}] N", crate::text::num(f)),
            ));
        }
        Ok(())
    }
}

use crate::rng::SplitMix64 as SplitMix;

impl PushTrain {
    /// Checks the train's numbers (the count against [`crate::limits::MAX_PUSHES`], before
    /// anything is generated).
    pub fn validate(&self) -> Result<(), FieldError> {
        if self.count > MAX_PUSHES {
            return Err(FieldError::new("count", format!("{} pushes; at most {MAX_PUSHES}", self.count)));
        }
        if self.links.is_empty() {
            return Err(FieldError::new("links", "no link to push"));
        }
        if self.links.len() > 1000 {
            return Err(FieldError::new("links", "more than 1000 links"));
        }
        // Each push the train draws holds a copy of its link's name.
        if let Some(i) = self.links.iter().position(|l| !crate::model::frame_name_is_plain(l)) {
            return Err(FieldError::new(format!("links[{i}]"), crate::model::frame_name_rule()));
        }
        check_range("reach", self.reach, 0.0, MAX_POSITION, " m")?;
        check_range("start", self.start, 0.0, MAX_TIME, " s")?;
        for (f, (a, b), hi) in [
            ("gap", self.gap, MAX_TIME),
            ("peak", self.peak, MAX_FORCE),
            ("duration", self.duration, MAX_TIME),
        ] {
            if !(a.is_finite() && b.is_finite() && a >= 0.0 && a <= b && b <= hi) {
                return Err(FieldError::new(f, format!("({a}, {b}) must be finite with 0 ≤ min ≤ max ≤ {hi:e}")));
            }
        }
        if self.duration.0 < MIN_PUSH_DURATION {
            // Each push it draws is checked against the same shortest duration.
            return Err(FieldError::new("duration", format!("must be at least {MIN_PUSH_DURATION:e} s")));
        }
        // The latest onset of the last push (every duration and gap at its largest): each push's
        // onset must be within MAX_TIME, as a listed push's.
        let onset = self.start + (self.count as f64 - 1.0).max(0.0) * (self.duration.1 + self.gap.1);
        if onset > MAX_TIME {
            return Err(FieldError::new(
                "count",
                format!(
                    "{} pushes with these durations and gaps can start as late as {} s, after the largest time {MAX_TIME:e} s",
                    self.count,
                    crate::text::num(onset)
                ),
            ));
        }
        let u = check_direction("plane", &self.plane[0])?;
        let v = check_direction("plane", &self.plane[1])?;
        if u.normalize().cross(&v.normalize()).norm() < 1e-9 {
            return Err(FieldError::new("plane", "the two directions must not be parallel"));
        }
        Ok(())
    }

    /// Checks the train for a plant sampled every `dt`: every push it can draw lasts at least
    /// two periods (see [`ResolvedPush::check_period`]), whatever the seed.
    pub(crate) fn check_period(&self, dt: f64) -> Result<(), FieldError> {
        match under_two_periods(self.duration.0, dt) {
            Some((d, two)) => Err(FieldError::new(
                "duration",
                format!(
                    "the shortest, {d} s, is shorter than two control periods ({two} s): the force is read once per period, so a push would be lost"
                ),
            )),
            None => Ok(()),
        }
    }

    /// The pushes of the train (deterministic for a seed).
    pub fn pushes(&self) -> Result<Vec<Push>, FieldError> {
        self.validate()?;
        let (u, v) = (Vector3::from(self.plane[0]).normalize(), Vector3::from(self.plane[1]).normalize());
        let mut rng = SplitMix(self.seed);
        let mut t = self.start;
        let mut out = Vec::with_capacity(self.count);
        for _ in 0..self.count {
            let link = self.links[(rng.next_f64() * self.links.len() as f64) as usize % self.links.len()].clone();
            let angle = 2.0 * std::f64::consts::PI * rng.next_f64();
            let d = u * angle.cos() + v * angle.sin();
            let duration = rng.range(self.duration);
            out.push(Push {
                link,
                point: [self.reach * rng.next_f64(), 0.0, 0.0],
                direction: [d.x, d.y, d.z],
                peak: rng.range(self.peak),
                onset: t,
                duration,
                profile: PushProfile::MinimumJerk,
            });
            t += duration + rng.range(self.gap);
        }
        Ok(out)
    }
}

/// A force held on a point of a link while it is set, such as a mouse drag in a game.
#[derive(Clone, Debug, PartialEq)]
pub struct HandForce {
    /// Index of the body the force acts on (as [`crate::Frame::body`]).
    pub body: usize,
    /// The point in the body frame \[m\].
    pub point: Vector3<f64>,
    /// The force (world frame) \[N\].
    pub force: Vector3<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn push_profiles_rise_and_fall_without_steps() {
        for p in [PushProfile::MinimumJerk, PushProfile::RaisedCosine] {
            assert_eq!(p.shape(0.0), 0.0);
            assert!(p.shape(1.0).abs() < 1e-15);
            assert!((p.shape(0.5) - 1.0).abs() < 1e-15);
            // no step: small near the ends
            assert!(p.shape(1e-3) < 1e-4 && p.shape(1.0 - 1e-3) < 1e-4);
        }
    }
    #[test]
    fn trains_are_deterministic() {
        let t = PushTrain {
            seed: 7,
            count: 5,
            links: vec!["link2".into(), "link4".into()],
            reach: 0.5,
            plane: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            start: 0.5,
            gap: (0.1, 0.3),
            peak: (5.0, 20.0),
            duration: (0.1, 0.3),
        };
        assert_eq!(t.pushes().unwrap(), t.pushes().unwrap());
        let p = t.pushes().unwrap();
        assert!(p.windows(2).all(|w| w[1].onset >= w[0].onset + w[0].duration));
    }
}
