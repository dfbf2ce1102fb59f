//! Human-like pushes: a force at a point of a link, along a direction, rising and falling
//! smoothly the way a hand push does, and seeded random trains of them for stress runs.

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
    pub link: String,
    #[serde(default)]
    pub point: [f64; 3],
    pub direction: [f64; 3],
    pub peak: f64,
    pub onset: f64,
    pub duration: f64,
    #[serde(default)]
    pub profile: PushProfile,
}

/// A seeded random train of pushes on the given links.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PushTrain {
    pub seed: u64,
    pub count: usize,
    /// Links to push, each with a point range along its x axis from 0 to `reach` [m].
    pub links: Vec<String>,
    pub reach: f64,
    /// The pushes lie in the plane spanned by these directions (world), random in angle.
    pub plane: [[f64; 3]; 2],
    pub start: f64,
    /// Gap between the end of a push and the next onset [s].
    pub gap: (f64, f64),
    pub peak: (f64, f64),
    pub duration: (f64, f64),
}

/// A push resolved against a model: the body and the point in the body frame.
#[derive(Clone, Debug, PartialEq)]
pub struct ResolvedPush {
    pub body: usize,
    pub point: Vector3<f64>,
    pub direction: Vector3<f64>,
    pub peak: f64,
    pub onset: f64,
    pub duration: f64,
    pub profile: PushProfile,
}

impl ResolvedPush {
    /// The force at time t (world frame).
    pub fn force(&self, t: f64) -> Vector3<f64> {
        self.direction * (self.peak * self.profile.shape((t - self.onset) / self.duration))
    }
}

impl Push {
    /// Checks the numbers and finds the link; the error names the field.
    pub fn resolve(&self, model: &RobotModel) -> Result<ResolvedPush, (&'static str, String)> {
        let f = model
            .frame_index(&self.link)
            .ok_or_else(|| ("link", format!("'{}' is not a link of the robot", self.link)))?;
        let frame = &model.frames()[f];
        let body = frame
            .body
            .ok_or_else(|| ("link", format!("'{}' is fixed to the base and cannot be pushed", self.link)))?;
        if !self.point.iter().all(|x| x.is_finite()) {
            return Err(("point", "not finite".into()));
        }
        let d = Vector3::from(self.direction);
        if !(d.iter().all(|x| x.is_finite()) && d.norm() > 1e-12) {
            return Err(("direction", "must be a finite, non-zero direction".into()));
        }
        if !(self.peak.is_finite() && self.peak >= 0.0) {
            return Err(("peak", format!("{} must be a finite force ≥ 0", self.peak)));
        }
        if !(self.onset.is_finite() && self.onset >= 0.0) {
            return Err(("onset", format!("{} must be ≥ 0", self.onset)));
        }
        if !(self.duration.is_finite() && self.duration > 0.0) {
            return Err(("duration", format!("{} must be > 0", self.duration)));
        }
        let point = (frame.placement * nalgebra::Point3::from(Vector3::from(self.point))).coords;
        Ok(ResolvedPush {
            body,
            point,
            direction: d.normalize(),
            peak: self.peak,
            onset: self.onset,
            duration: self.duration,
            profile: self.profile,
        })
    }
}

/// SplitMix64: a small, seeded, platform-independent generator.
struct SplitMix(u64);
impl SplitMix {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, (a, b): (f64, f64)) -> f64 {
        a + (b - a) * self.next()
    }
}

impl PushTrain {
    /// The pushes of the train (deterministic for a seed).
    pub fn pushes(&self) -> Result<Vec<Push>, (&'static str, String)> {
        if self.links.is_empty() {
            return Err(("links", "no link to push".into()));
        }
        for (f, (a, b)) in [("gap", self.gap), ("peak", self.peak), ("duration", self.duration)] {
            if !(a.is_finite() && b.is_finite() && a >= 0.0 && a <= b) {
                return Err((f, format!("({a}, {b}) must be finite with 0 ≤ min ≤ max")));
            }
        }
        if self.duration.0 <= 0.0 {
            return Err(("duration", "must be > 0".into()));
        }
        let (u, v) = (Vector3::from(self.plane[0]), Vector3::from(self.plane[1]));
        if u.cross(&v).norm() < 1e-9 {
            return Err(("plane", "the two directions must not be parallel".into()));
        }
        let (u, v) = (u.normalize(), v.normalize());
        let mut rng = SplitMix(self.seed);
        let mut t = self.start;
        let mut out = Vec::with_capacity(self.count);
        for _ in 0..self.count {
            let link = self.links[(rng.next() * self.links.len() as f64) as usize % self.links.len()].clone();
            let angle = 2.0 * std::f64::consts::PI * rng.next();
            let d = u * angle.cos() + v * angle.sin();
            let duration = rng.range(self.duration);
            out.push(Push {
                link,
                point: [self.reach * rng.next(), 0.0, 0.0],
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
