//! What the fuzz targets share: numbers that reach the interesting ranges (ordinary values,
//! boundaries, NaN, infinities, raw bit patterns), and structured edits of the controller's
//! parameters, its state and its commands, all made from `arbitrary` input.
//!
//! The targets start from valid parameters (the crate's documented examples) and apply the
//! fuzzer's edits, so that most inputs get past validation and exercise the running
//! controller, while any field can still be set to anything.

use arbitrary::Arbitrary;
use passive_impedance::nalgebra::{DVector, Matrix3, Quaternion, Unit, UnitQuaternion, Vector3};
use passive_impedance::prelude::*;
use passive_impedance::{ControllerState, FlowScales};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The main crate's folder (scenes/, robots/).
pub fn crate_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A number: mostly ordinary values, often a boundary or a non-finite one.
#[derive(Arbitrary, Debug, Clone, Copy)]
pub enum Num {
    /// `i`.
    Int(i16),
    /// `i / 1000`.
    Milli(i16),
    /// `m · 10^e`.
    Sci(i8, i8),
    /// One of [`SPECIAL`].
    Special(u8),
    /// Any bit pattern.
    Bits(u64),
}

/// Boundaries of the crate's limits and the values that break arithmetic.
pub const SPECIAL: [f64; 34] = [
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.5,
    1e-3,
    1e-6,
    1e-9,
    1e3,
    1e6,
    1e9,
    1e9 + 1.0,
    1e300,
    -1e300,
    f64::MAX,
    f64::MIN,
    f64::MIN_POSITIVE,
    5e-324,
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    std::f64::consts::PI,
    -std::f64::consts::PI,
    2.0 * std::f64::consts::PI,
    1e7,
    1e-4,
    40.0,
    0.1,
    0.4,
    100.0,
    1e5,
    1e5 + 1.0,
    1.0 - 1e-12,
    1e-12,
];

impl Num {
    pub fn get(self) -> f64 {
        match self {
            Num::Int(i) => i as f64,
            Num::Milli(i) => i as f64 / 1000.0,
            Num::Sci(m, e) => m as f64 * 10f64.powi(e as i32 * 3),
            Num::Special(k) => SPECIAL[k as usize % SPECIAL.len()],
            Num::Bits(b) => f64::from_bits(b),
        }
    }
}

pub fn nums(v: &[Num]) -> Vec<f64> {
    v.iter().map(|x| x.get()).collect()
}

pub fn num3(v: &[Num; 3]) -> [f64; 3] {
    [v[0].get(), v[1].get(), v[2].get()]
}

/// A vector of `n` values: often the right length (`Fit`), sometimes not.
#[derive(Arbitrary, Debug, Clone)]
pub enum Values {
    /// Fitted to the expected length (missing entries from the base value).
    Fit(Vec<Num>),
    /// As given (any length).
    Raw(Vec<Num>),
}

impl Values {
    pub fn get(&self, base: &[f64]) -> Vec<f64> {
        match self {
            Values::Fit(v) => (0..base.len()).map(|i| v.get(i).map_or(base[i], |x| x.get())).collect(),
            Values::Raw(v) => nums(v),
        }
    }
}

/// Joint positions near a nominal configuration, or anything.
#[derive(Arbitrary, Debug, Clone)]
pub enum Joints {
    Nominal,
    /// `nominal + o / 1000` (fitted to the length).
    Offset(Vec<i16>),
    /// As given (any length).
    Values(Vec<Num>),
}

impl Joints {
    pub fn get(&self, nominal: &[f64]) -> Vec<f64> {
        match self {
            Joints::Nominal => nominal.to_vec(),
            Joints::Offset(o) => nominal
                .iter()
                .enumerate()
                .map(|(i, q)| q + o.get(i).map_or(0.0, |&x| x as f64 / 1000.0))
                .collect(),
            Joints::Values(v) => nums(v),
        }
    }
}

/// Joint velocities: at rest, small, or anything.
#[derive(Arbitrary, Debug, Clone)]
pub enum Speeds {
    Zero,
    /// `o / 100` rad/s (fitted to the length).
    Small(Vec<i16>),
    Values(Vec<Num>),
}

impl Speeds {
    pub fn get(&self, n: usize) -> Vec<f64> {
        match self {
            Speeds::Zero => vec![0.0; n],
            Speeds::Small(o) => (0..n).map(|i| o.get(i).map_or(0.0, |&x| x as f64 / 100.0)).collect(),
            Speeds::Values(v) => nums(v),
        }
    }
}

#[derive(Arbitrary, Debug, Clone)]
pub enum GainA {
    Isotropic(Num),
    Diagonal(Values),
    Matrix(Vec<Vec<Num>>),
    /// A symmetric matrix `a·I + b·(ones)` of the right size.
    Symmetric(Num, Num),
}

impl GainA {
    pub fn get(&self, dim: usize) -> Gain {
        match self {
            GainA::Isotropic(k) => Gain::Isotropic(k.get()),
            GainA::Diagonal(v) => Gain::Diagonal(v.get(&vec![1.0; dim])),
            GainA::Matrix(rows) => Gain::Matrix(rows.iter().map(|r| nums(r)).collect()),
            GainA::Symmetric(a, b) => {
                let (a, b) = (a.get(), b.get());
                Gain::Matrix(
                    (0..dim)
                        .map(|i| (0..dim).map(|j| if i == j { a + b } else { b }).collect())
                        .collect(),
                )
            }
        }
    }
}

#[derive(Arbitrary, Debug, Clone)]
pub enum ProfileA {
    Zero,
    Sinusoid(Num, Num, Num),
    Ramp(Num, Num, Num),
    Piecewise(Vec<(Num, Num)>),
}

impl ProfileA {
    pub fn get(&self) -> Profile {
        match self {
            ProfileA::Zero => Profile::Zero,
            ProfileA::Sinusoid(a, w, p) => Profile::Sinusoid {
                amplitude: a.get(),
                omega: w.get(),
                phase: p.get(),
            },
            ProfileA::Ramp(k, t0, t1) => Profile::RaisedCosineRamp {
                final_value: k.get(),
                t_min: t0.get(),
                t_max: t1.get(),
            },
            ProfileA::Piecewise(s) => Profile::PiecewiseLinear {
                samples: s.iter().map(|(t, k)| (t.get(), k.get())).collect(),
            },
        }
    }
}

#[derive(Arbitrary, Debug, Clone)]
pub struct StiffnessA {
    pub constant: GainA,
    pub variable: ProfileA,
    pub weights: Option<Values>,
}

impl StiffnessA {
    pub fn get(&self, dim: usize) -> Stiffness {
        Stiffness {
            constant: self.constant.get(dim),
            variable: self.variable.get(),
            weights: self.weights.as_ref().map(|w| w.get(&vec![1.0; dim])),
        }
    }
}

#[derive(Arbitrary, Debug, Clone, Copy)]
pub enum CoordA {
    X,
    Y,
    Z,
    RX,
    RY,
    RZ,
}

impl CoordA {
    pub fn get(self) -> Coordinate {
        match self {
            CoordA::X => Coordinate::X,
            CoordA::Y => Coordinate::Y,
            CoordA::Z => Coordinate::Z,
            CoordA::RX => Coordinate::RX,
            CoordA::RY => Coordinate::RY,
            CoordA::RZ => Coordinate::RZ,
        }
    }
}

#[derive(Arbitrary, Debug, Clone)]
pub enum TrajectoryA {
    Waypoints {
        linear: bool,
        points: Vec<(Num, Values, Option<[Num; 3]>)>,
    },
    /// Waypoints at 0.1 s steps around the current target.
    Steps(Vec<[i16; 3]>),
    Circle {
        center: [Num; 3],
        radius: Num,
        normal: [Num; 3],
        period: Num,
        phase: Num,
        start: Num,
        ramp: Num,
    },
}

impl TrajectoryA {
    pub fn get(&self, target: &[f64], orientation: Option<[f64; 3]>) -> Trajectory {
        let how = |linear: bool| {
            if linear {
                Interpolation::Linear
            } else {
                Interpolation::MinimumJerk
            }
        };
        match self {
            TrajectoryA::Waypoints { linear, points } => Trajectory::Waypoints {
                interpolation: how(*linear),
                points: points
                    .iter()
                    .map(|(t, p, rpy)| Waypoint {
                        t: t.get(),
                        position: p.get(target),
                        rpy: rpy.as_ref().map(num3).or(orientation),
                    })
                    .collect(),
            },
            TrajectoryA::Steps(steps) => Trajectory::Waypoints {
                interpolation: Interpolation::MinimumJerk,
                points: steps
                    .iter()
                    .enumerate()
                    .map(|(k, o)| Waypoint {
                        t: 0.1 * k as f64,
                        position: target.iter().enumerate().map(|(i, x)| x + o[i % 3] as f64 / 10_000.0).collect(),
                        rpy: orientation.map(|r| [r[0] + o[0] as f64 / 10_000.0, r[1], r[2] + o[2] as f64 / 10_000.0]),
                    })
                    .collect(),
            },
            TrajectoryA::Circle {
                center,
                radius,
                normal,
                period,
                phase,
                start,
                ramp,
            } => Trajectory::Circle {
                center: num3(center),
                radius: radius.get(),
                normal: num3(normal),
                period: period.get(),
                phase: phase.get(),
                start: start.get(),
                ramp: ramp.get(),
            },
        }
    }
}

#[derive(Arbitrary, Debug, Clone)]
pub enum JointTrajectoryA {
    Waypoints {
        linear: bool,
        points: Vec<(Num, Joints)>,
    },
    /// Waypoints at 0.1 s steps around the target.
    Steps(Vec<i16>),
}

impl JointTrajectoryA {
    pub fn get(&self, target: &[f64]) -> JointTrajectory {
        match self {
            JointTrajectoryA::Waypoints { linear, points } => JointTrajectory::Waypoints {
                interpolation: if *linear {
                    Interpolation::Linear
                } else {
                    Interpolation::MinimumJerk
                },
                points: points
                    .iter()
                    .map(|(t, q)| JointWaypoint {
                        t: t.get(),
                        q: q.get(target),
                    })
                    .collect(),
            },
            JointTrajectoryA::Steps(s) => JointTrajectory::Waypoints {
                interpolation: Interpolation::MinimumJerk,
                points: s
                    .iter()
                    .enumerate()
                    .map(|(k, o)| JointWaypoint {
                        t: 0.1 * k as f64,
                        q: target.iter().map(|q| q + *o as f64 / 1000.0).collect(),
                    })
                    .collect(),
            },
        }
    }
}

#[derive(Arbitrary, Debug, Clone)]
pub enum ReactionA {
    Float,
    Brake(Num),
}

impl ReactionA {
    pub fn get(&self) -> FaultReaction {
        match self {
            ReactionA::Float => FaultReaction::Float,
            ReactionA::Brake(d) => FaultReaction::Brake { damping: d.get() },
        }
    }
}

#[derive(Arbitrary, Debug, Clone)]
pub enum JointValuesA {
    Uniform(Num),
    PerJoint(Values),
}

impl JointValuesA {
    fn get(&self, n: usize) -> JointValues {
        match self {
            JointValuesA::Uniform(x) => JointValues::Uniform(x.get()),
            JointValuesA::PerJoint(v) => JointValues::PerJoint(v.get(&vec![100.0; n])),
        }
    }
}

#[derive(Arbitrary, Debug, Clone)]
pub enum EffortA {
    Urdf,
    Uniform(Num),
    PerJoint(Values),
}

/// One edit of a [`ControllerParams`].
#[derive(Arbitrary, Debug, Clone)]
pub enum ParamEdit {
    Coordinates(Vec<CoordA>),
    TargetFrame(bool),
    PrimaryTarget(Values),
    PrimaryTargetOffset([i16; 3]),
    Orientation(Option<[Num; 3]>),
    PrimaryStiffness(StiffnessA),
    PrimaryVariable(ProfileA),
    PrimaryDamping(GainA),
    RotationalStiffness(Option<StiffnessA>),
    RotationalDamping(Option<GainA>),
    PrimaryTrajectory(Option<TrajectoryA>),
    PrimaryTargetGain(Num),
    NullTarget(Joints),
    NullStiffness(StiffnessA),
    NullVariable(ProfileA),
    NullDamping(GainA),
    DriftGain(Num),
    NullTrajectory(Option<JointTrajectoryA>),
    NullTargetGain(Num),
    TankEnabled(bool),
    TankPerLevel(bool),
    TankSMin(Num),
    TankBand(Num),
    TankSMax(Num),
    TankInitial(Num),
    TankKappa(Num, Num),
    TankRouteStiffness(bool),
    TankDebitSampling(bool),
    TankTaper(Option<Num>),
    Singularity(Num, Num),
    Effort(Option<EffortA>),
    Rate(Option<JointValuesA>),
    Settle(bool),
    ObserverGain(Option<Num>),
    Collision(Option<(Num, Option<ReactionA>)>),
}

impl ParamEdit {
    pub fn apply(&self, p: &mut ControllerParams, n: usize) {
        let mt = p.primary.translations().count();
        let tl = p.primary.target_len();
        match self {
            ParamEdit::Coordinates(c) => p.primary.coordinates = c.iter().map(|c| c.get()).collect(),
            ParamEdit::TargetFrame(t) => p.primary.frame = if *t { TaskFrame::Target } else { TaskFrame::World },
            ParamEdit::PrimaryTarget(v) => p.primary.target = v.get(&p.primary.target.clone()),
            ParamEdit::PrimaryTargetOffset(o) => {
                for (i, x) in p.primary.target.iter_mut().enumerate() {
                    *x += o[i % 3] as f64 / 1000.0;
                }
            }
            ParamEdit::Orientation(o) => p.primary.orientation = o.as_ref().map(num3),
            ParamEdit::PrimaryStiffness(s) => p.primary.stiffness = s.get(mt),
            ParamEdit::PrimaryVariable(v) => p.primary.stiffness.variable = v.get(),
            ParamEdit::PrimaryDamping(g) => p.primary.damping = g.get(mt),
            ParamEdit::RotationalStiffness(s) => p.primary.rotational_stiffness = s.as_ref().map(|s| s.get(3)),
            ParamEdit::RotationalDamping(g) => p.primary.rotational_damping = g.as_ref().map(|g| g.get(3)),
            ParamEdit::PrimaryTrajectory(t) => {
                let target = if p.primary.target.len() == tl {
                    p.primary.target.clone()
                } else {
                    vec![0.0; tl]
                };
                p.primary.trajectory = t.as_ref().map(|t| t.get(&target, p.primary.orientation));
            }
            ParamEdit::PrimaryTargetGain(k) => p.primary.target_gain = k.get(),
            ParamEdit::NullTarget(q) => p.null_space.target = q.get(&p.null_space.target.clone()),
            ParamEdit::NullStiffness(s) => p.null_space.stiffness = s.get(n),
            ParamEdit::NullVariable(v) => p.null_space.stiffness.variable = v.get(),
            ParamEdit::NullDamping(g) => p.null_space.damping = g.get(n),
            ParamEdit::DriftGain(k) => p.null_space.drift_gain = k.get(),
            ParamEdit::NullTrajectory(t) => {
                let target = p.null_space.target.clone();
                p.null_space.trajectory = t.as_ref().map(|t| t.get(&target));
            }
            ParamEdit::NullTargetGain(k) => p.null_space.target_gain = k.get(),
            ParamEdit::TankEnabled(b) => p.tank.enabled = *b,
            ParamEdit::TankPerLevel(b) => p.tank.layout = if *b { TankLayout::PerLevel } else { TankLayout::Shared },
            ParamEdit::TankSMin(x) => p.tank.s_min = x.get(),
            ParamEdit::TankBand(x) => p.tank.band = x.get(),
            ParamEdit::TankSMax(x) => p.tank.s_max = x.get(),
            ParamEdit::TankInitial(x) => p.tank.initial = x.get(),
            ParamEdit::TankKappa(a, b) => p.tank.kappa = [a.get(), b.get()],
            ParamEdit::TankRouteStiffness(b) => p.tank.route_stiffness = *b,
            ParamEdit::TankDebitSampling(b) => p.tank.debit_sampling = *b,
            ParamEdit::TankTaper(w) => {
                p.tank.empty = match w {
                    Some(w) => EmptyTank::Taper { width: w.get() },
                    None => EmptyTank::CloseValves,
                }
            }
            ParamEdit::Singularity(t, d) => {
                p.singularity = SingularityParams {
                    threshold: t.get(),
                    max_damping: d.get(),
                }
            }
            ParamEdit::Effort(e) => {
                p.limits.effort = e.as_ref().map(|e| match e {
                    EffortA::Urdf => EffortLimits::Urdf,
                    EffortA::Uniform(x) => EffortLimits::Uniform(x.get()),
                    EffortA::PerJoint(v) => EffortLimits::PerJoint(v.get(&vec![50.0; n])),
                })
            }
            ParamEdit::Rate(r) => p.limits.rate = r.as_ref().map(|r| r.get(n)),
            ParamEdit::Settle(b) => p.limits.settle = *b,
            ParamEdit::ObserverGain(k) => p.observer_gain = k.map(|k| k.get()),
            ParamEdit::Collision(c) => {
                p.collision = c.as_ref().map(|(t, r)| CollisionDetection {
                    threshold: t.get(),
                    reaction: r.as_ref().map(|r| r.get()),
                })
            }
        }
    }
}

pub fn edited(base: &ControllerParams, edits: &[ParamEdit], n: usize) -> ControllerParams {
    let mut p = base.clone();
    for e in edits.iter().take(16) {
        e.apply(&mut p, n);
    }
    p
}

/// A streamed pose command.
#[derive(Arbitrary, Debug, Clone)]
pub struct PoseA {
    pub position: PositionA,
    pub velocity: Option<[Num; 3]>,
    pub orientation: OrientationA,
    pub angular_velocity: Option<[Num; 3]>,
}

#[derive(Arbitrary, Debug, Clone)]
pub enum PositionA {
    /// The current command plus `o / 1000` m.
    Near([i16; 3]),
    Raw([Num; 3]),
}

#[derive(Arbitrary, Debug, Clone)]
pub enum OrientationA {
    Current,
    /// The current command turned by `rpy / 1000` rad.
    Turn([i16; 3]),
    Rpy([Num; 3]),
    /// Not normalised: what the caller claims is a unit quaternion.
    Unchecked([Num; 4]),
}

impl PoseA {
    pub fn get(&self, current: &PoseCommand) -> PoseCommand {
        let v3 = |v: &Option<[Num; 3]>| v.as_ref().map_or(Vector3::zeros(), |v| Vector3::from(num3(v)));
        PoseCommand {
            position: match &self.position {
                PositionA::Near(o) => current.position + Vector3::new(o[0] as f64, o[1] as f64, o[2] as f64) / 1000.0,
                PositionA::Raw(v) => Vector3::from(num3(v)),
            },
            velocity: v3(&self.velocity),
            orientation: match &self.orientation {
                OrientationA::Current => current.orientation,
                OrientationA::Turn(r) => {
                    UnitQuaternion::from_euler_angles(r[0] as f64 / 1000.0, r[1] as f64 / 1000.0, r[2] as f64 / 1000.0)
                        * current.orientation
                }
                OrientationA::Rpy(r) => {
                    let [a, b, c] = num3(r);
                    UnitQuaternion::from_euler_angles(a, b, c)
                }
                OrientationA::Unchecked(q) => Unit::new_unchecked(Quaternion::new(q[0].get(), q[1].get(), q[2].get(), q[3].get())),
            },
            angular_velocity: v3(&self.angular_velocity),
        }
    }
}

#[derive(Arbitrary, Debug, Clone)]
pub enum StiffnessCommandA {
    Translational(Values),
    Rotational([Num; 9]),
    /// `a·I + b·(ones)`: symmetric.
    RotationalSymmetric(Num, Num),
    Joint(Values),
}

impl StiffnessCommandA {
    pub fn get(&self, mt: usize, n: usize) -> StiffnessCommand {
        match self {
            StiffnessCommandA::Translational(v) => StiffnessCommand::Translational(v.get(&vec![100.0; mt])),
            StiffnessCommandA::Rotational(k) => StiffnessCommand::Rotational(Matrix3::from_iterator(k.iter().map(|x| x.get()))),
            StiffnessCommandA::RotationalSymmetric(a, b) => {
                let (a, b) = (a.get(), b.get());
                StiffnessCommand::Rotational(Matrix3::from_element(b) + Matrix3::identity() * a)
            }
            StiffnessCommandA::Joint(v) => StiffnessCommand::Joint(v.get(&vec![10.0; n])),
        }
    }
}

/// An edit of a controller state (for `set_state` and `evaluate`).
#[derive(Arbitrary, Debug, Clone)]
pub enum StateEdit {
    NullState(u8, Num),
    NullStateLength(u8),
    Tank(u8, Num),
    Unpaid(Num),
    PrimaryTarget(u8, Num),
    Orientation([Num; 4]),
    NullTarget(u8, Num),
    AppliedTorque(u8, Num),
    AppliedTorqueLength(u8),
    Saturation(Num),
    LevelState(u8, Num),
    LevelStateLength(u8),
}

fn set_entry(v: &mut DVector<f64>, i: u8, x: f64) {
    if !v.is_empty() {
        let k = i as usize % v.len();
        v[k] = x;
    }
}

fn resized(v: &DVector<f64>, len: u8) -> DVector<f64> {
    let len = len as usize % 40;
    DVector::from_fn(len, |i, _| v.get(i).copied().unwrap_or(0.0))
}

pub fn edited_state(base: &ControllerState, edits: &[StateEdit]) -> ControllerState {
    let mut s = base.clone();
    for e in edits.iter().take(8) {
        match e {
            StateEdit::NullState(i, x) => set_entry(&mut s.null_state, *i, x.get()),
            StateEdit::NullStateLength(l) => s.null_state = resized(&s.null_state, *l),
            StateEdit::Tank(i, x) => s.tank.energy[*i as usize % 2] = x.get(),
            StateEdit::Unpaid(x) => s.unpaid_energy = x.get(),
            StateEdit::PrimaryTarget(i, x) => s.primary_target[*i as usize % 3] = x.get(),
            StateEdit::Orientation(q) => s.primary_orientation = Quaternion::new(q[0].get(), q[1].get(), q[2].get(), q[3].get()),
            StateEdit::NullTarget(i, x) => set_entry(&mut s.null_target, *i, x.get()),
            StateEdit::AppliedTorque(i, x) => set_entry(&mut s.applied_torque, *i, x.get()),
            StateEdit::AppliedTorqueLength(l) => s.applied_torque = resized(&s.applied_torque, *l),
            StateEdit::Saturation(x) => s.saturation_energy = x.get(),
            StateEdit::LevelState(i, x) => set_entry(&mut s.level_state, *i, x.get()),
            StateEdit::LevelStateLength(l) => s.level_state = resized(&s.level_state, *l),
        }
    }
    s
}

#[derive(Arbitrary, Debug, Clone)]
pub enum ScalesA {
    One,
    Given([Num; 4]),
}

impl ScalesA {
    pub fn get(&self) -> FlowScales {
        match self {
            ScalesA::One => FlowScales::ONE,
            ScalesA::Given(s) => FlowScales {
                fill: [s[0].get(), s[1].get()],
                drain: [s[2].get(), s[3].get()],
            },
        }
    }
}

/// A robot with valid controller parameters and a start configuration to edit.
pub struct Preset {
    pub model: Arc<RobotModel>,
    pub params: ControllerParams,
    pub q0: Vec<f64>,
}

pub fn panda() -> Arc<RobotModel> {
    static PANDA: OnceLock<Arc<RobotModel>> = OnceLock::new();
    PANDA
        .get_or_init(|| {
            Arc::new(
                RobotModel::from_urdf_file(crate_dir().join("robots/panda_arm.urdf"), "panda_hand_tcp").expect("the shipped Panda loads"),
            )
        })
        .clone()
}

pub fn planar_4r() -> Arc<RobotModel> {
    static ARM: OnceLock<Arc<RobotModel>> = OnceLock::new();
    ARM.get_or_init(|| Arc::new(RobotModel::planar_4r())).clone()
}

/// The crate's documented examples: the 4R arm's position task (paper experiment 2c), the
/// Panda's position and full-pose tasks, and the Panda's three levels (position, orientation,
/// posture; `scenes/panda_three_levels.ron`).
pub fn preset(k: u8) -> Preset {
    let deg = std::f64::consts::PI / 180.0;
    if k % 5 == 4 {
        let mut p = preset(2);
        p.params.levels = vec![TaskLevel {
            frame: None,
            coordinates: vec![Coordinate::RX, Coordinate::RY, Coordinate::RZ],
            target: vec![],
            orientation: Some([180.0 * deg, 0.0, 0.0]),
            stiffness: None,
            damping: None,
            rotational_stiffness: Some(Stiffness::varying(
                20.0,
                Profile::Sinusoid {
                    amplitude: 10.0,
                    omega: 3.0,
                    phase: 0.0,
                },
            )),
            rotational_damping: Some(Gain::Isotropic(0.8)),
            drift_gain: 5.0,
        }];
        return p;
    }
    match k % 4 {
        0 | 1 => {
            let q0: Vec<f64> = [135.0, -90.0, -45.0, -45.0].iter().map(|a| a * deg).collect();
            let params = ControllerParams {
                primary: PrimaryTask {
                    coordinates: vec![Coordinate::X, Coordinate::Y],
                    target: vec![0.6, 0.7],
                    stiffness: Stiffness::varying(
                        100.0,
                        Profile::Sinusoid {
                            amplitude: 50.0,
                            omega: 4.0,
                            phase: 0.0,
                        },
                    ),
                    damping: Gain::Isotropic(5.0),
                    ..Default::default()
                },
                null_space: NullSpaceTask {
                    target: vec![90.0 * deg, 0.0, 0.0, 0.0],
                    stiffness: Stiffness::varying(
                        20.0,
                        Profile::Sinusoid {
                            amplitude: 10.0,
                            omega: 3.0,
                            phase: 0.0,
                        },
                    ),
                    ..Default::default()
                },
                tank: TankParams {
                    initial: 20.0,
                    ..Default::default()
                },
                ..Default::default()
            };
            Preset {
                model: planar_4r(),
                params,
                q0,
            }
        }
        2 => {
            let q0: Vec<f64> = [0.0, -30.0, 0.0, -120.0, 0.0, 90.0, 45.0].iter().map(|a| a * deg).collect();
            let params = ControllerParams {
                primary: PrimaryTask {
                    coordinates: vec![Coordinate::X, Coordinate::Y, Coordinate::Z],
                    target: vec![0.45, 0.15, 0.45],
                    stiffness: Stiffness::varying(
                        400.0,
                        Profile::Sinusoid {
                            amplitude: 100.0,
                            omega: 4.0,
                            phase: 0.0,
                        },
                    ),
                    damping: Gain::Isotropic(40.0),
                    ..Default::default()
                },
                null_space: NullSpaceTask {
                    target: q0.clone(),
                    stiffness: Stiffness::constant(10.0),
                    damping: Gain::Isotropic(1.0),
                    drift_gain: 5.0,
                    ..Default::default()
                },
                tank: TankParams {
                    initial: 5.0,
                    ..Default::default()
                },
                ..Default::default()
            };
            Preset {
                model: panda(),
                params,
                q0,
            }
        }
        _ => {
            let q0: Vec<f64> = [0.0, -30.0, 0.0, -120.0, 0.0, 90.0, 45.0].iter().map(|a| a * deg).collect();
            let params = ControllerParams {
                primary: PrimaryTask {
                    coordinates: vec![
                        Coordinate::X,
                        Coordinate::Y,
                        Coordinate::Z,
                        Coordinate::RX,
                        Coordinate::RY,
                        Coordinate::RZ,
                    ],
                    target: vec![0.385447, 0.0, 0.520014],
                    orientation: Some([180.0 * deg, 0.0, 0.0]),
                    stiffness: Stiffness::constant(500.0),
                    damping: Gain::Isotropic(40.0),
                    rotational_stiffness: Some(Stiffness::varying(
                        30.0,
                        Profile::Sinusoid {
                            amplitude: 20.0,
                            omega: 4.0,
                            phase: 0.0,
                        },
                    )),
                    rotational_damping: Some(Gain::Isotropic(0.8)),
                    ..Default::default()
                },
                null_space: NullSpaceTask {
                    target: q0.clone(),
                    damping: Gain::Isotropic(0.5),
                    ..Default::default()
                },
                tank: TankParams {
                    initial: 5.0,
                    ..Default::default()
                },
                ..Default::default()
            };
            Preset {
                model: panda(),
                params,
                q0,
            }
        }
    }
}

/// Panics unless `text` is one line.
pub fn assert_one_line(what: &str, text: &str) {
    assert!(
        !text.contains('\n') && !text.contains('\r'),
        "{what}: the message is not one line: {text:?}"
    );
}
