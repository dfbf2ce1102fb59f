//! Campaigns: thousands of randomized cases of a scene, on every core and across a cluster's
//! job array, with no coordinator of our own.
//!
//! A sweep file names base scenes (one per robot) and what varies: seeds of the random push
//! trains, obstacle poses, grids or random samples of controller and tank parameters, dt. Case
//! `k` is fully determined by the sweep and `k` — its parameters come from a generator seeded by
//! the sweep's seed and `k` alone — so the numbers are the same whatever the thread count or the
//! shard. [`run`] runs the cases (rayon), writing one small file per case (a rerun skips the
//! complete ones), then `cases.csv`, `summary.json` (with the worst cases to rerun) and a figure.

pub(crate) mod cases;
#[cfg(feature = "plot")]
mod figure;
pub(crate) mod run;

use crate::scene::{LoadedScene, Scene, SceneError};
use crate::text::{Escaped, Position, path as shown};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub use cases::{Case, CaseResult, CaseRow};
pub use run::{Progress, SweepReport, merge, run, run_case_to_folder};

/// A parameter a sweep varies (SI values, as the base scene's controller has them; the scene's
/// `angle_unit` applies to joint angles only).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Param {
    /// Amplitude of the primary level's sinusoidal variable stiffness [N/m] (a base scene
    /// without one gets `Sinusoid(amplitude, omega: 5)`, as for the three below).
    PrimaryStiffnessAmplitude,
    /// Angular frequency ω of the primary level's sinusoidal variable stiffness [rad/s].
    PrimaryStiffnessOmega,
    /// Amplitude of the null-space level's sinusoidal variable stiffness [N m/rad].
    NullStiffnessAmplitude,
    /// Angular frequency ω of the null-space level's sinusoidal variable stiffness [rad/s].
    NullStiffnessOmega,
    /// Isotropic damping D₁ of the primary level [N s/m].
    PrimaryDamping,
    /// Isotropic damping D₂ of the null-space level [N m s/rad].
    NullDamping,
    /// Both refill factors κ₁ = κ₂.
    Kappa,
    /// The tank's upper energy S_max \[J\].
    SMax,
    /// The tank's initial energy \[J\].
    TankInitial,
    /// The control period \[s\] (the duration is kept).
    Dt,
    /// The speed of the primary task's waypoint trajectory, as a factor on its time axis: the
    /// waypoints after the first come at `t₀ + (t − t₀) / x` (x > 0).
    TargetSpeed,
}

impl Param {
    /// The column name in `cases.csv`.
    pub fn column(self) -> &'static str {
        match self {
            Param::PrimaryStiffnessAmplitude => "primary_stiffness_amplitude",
            Param::PrimaryStiffnessOmega => "primary_stiffness_omega",
            Param::NullStiffnessAmplitude => "null_stiffness_amplitude",
            Param::NullStiffnessOmega => "null_stiffness_omega",
            Param::PrimaryDamping => "primary_damping",
            Param::NullDamping => "null_damping",
            Param::Kappa => "kappa",
            Param::SMax => "s_max",
            Param::TankInitial => "tank_initial",
            Param::Dt => "dt",
            Param::TargetSpeed => "target_speed",
        }
    }
}

/// One thing a sweep varies.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Vary {
    /// A fresh seed for the base scene's random push train in every case.
    PushSeed,
    /// A uniform random value in `[low, high]` in every case.
    Uniform {
        /// The parameter.
        param: Param,
        /// Lower end of the range.
        low: f64,
        /// Upper end of the range (≥ `low`).
        high: f64,
    },
    /// Every one of `values` (the cases are the product of the grids, times `samples`).
    Grid {
        /// The parameter.
        param: Param,
        /// Its values.
        values: Vec<f64>,
    },
    /// The pose of obstacle `obstacle`: each coordinate uniform in its `(low, high)` range
    /// (position \[m\], roll/pitch/yaw \[rad\], as a scene's obstacles have them).
    ObstaclePose {
        /// Index of the obstacle in the base scene's `obstacles`.
        obstacle: usize,
        /// `(low, high)` of each coordinate of the position \[m\].
        position: [(f64, f64); 3],
        /// `(low, high)` of roll, pitch and yaw \[rad\] (default: all zero).
        #[serde(default)]
        rpy: [(f64, f64); 3],
    },
    /// Waypoint `waypoint` of person `human`'s path: its time uniform in `t` and each coordinate
    /// of its position uniform in its `(low, high)` range \[s, m\].
    HumanWaypoint {
        /// Index of the person in the base scene's `humans`.
        human: usize,
        /// Index of the waypoint in its path.
        waypoint: usize,
        /// `(low, high)` of its time \[s\].
        t: (f64, f64),
        /// `(low, high)` of each coordinate of its position \[m\].
        position: [(f64, f64); 3],
    },
}

/// A sweep as written in its RON file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sweep {
    /// The sweep's name: ASCII letters, digits, `_` or `-`, at most
    /// [`limits::MAX_SWEEP_NAME_CHARS`](crate::limits::MAX_SWEEP_NAME_CHARS) (it names the output
    /// folder).
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// The base scenes, relative to the sweep file (more than one: a grid over them).
    pub scenes: Vec<PathBuf>,
    /// Random cases per grid point (and base scene).
    pub samples: usize,
    /// The seed every case's random draws derive from (with the case's index).
    pub seed: u64,
    /// What varies across the cases.
    #[serde(default)]
    pub vary: Vec<Vary>,
    /// The variants to run (default: every variant of the base scene).
    #[serde(default)]
    pub variants: Vec<String>,
    /// Replaces the base scenes' duration \[s\].
    #[serde(default)]
    pub duration: Option<f64>,
    /// Runs every base scene on this engine instead of its own (`Reference`, `Rapier`,
    /// `Mujoco`; see [`LoadedScene::on_engine`]): the push campaign on MuJoCo is the push sweep
    /// with `engine: Some(Mujoco)`.
    #[serde(default)]
    pub engine: Option<crate::scene::EngineKind>,
}

/// Why a sweep could not be loaded: the file, where, which field, why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}:{at}: {}{}", shown(file), if field.is_empty() { String::new() } else { format!("{}: ", Escaped(field)) }, Escaped(reason))]
#[non_exhaustive]
pub struct SweepError {
    /// The sweep file (or the base scene file, for its syntax errors).
    pub file: PathBuf,
    /// Where in the file ([`Position::START`] when there is no location).
    pub at: Position,
    /// The field path; empty for the sweep as a whole.
    pub field: String,
    /// What is wrong.
    pub reason: String,
}

/// A sweep checked and its base scenes loaded, ready to make cases. Its parts are read through
/// getters: a campaign is what [`Campaign::load`] checked (its name names the output folder, its
/// grids and indices must fit its base scenes), so it cannot be edited into one it would refuse.
#[derive(Clone, Debug)]
pub struct Campaign {
    path: PathBuf,
    sweep: Sweep,
    scenes: Vec<LoadedScene>,
    id: String,
    /// The grid axes (their values) in the order of `vary`.
    grids: Vec<(Param, Vec<f64>)>,
}

impl Campaign {
    /// The sweep file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The sweep as written.
    pub fn sweep(&self) -> &Sweep {
        &self.sweep
    }

    /// Its base scenes, loaded and checked, in the order of `sweep.scenes`.
    pub fn scenes(&self) -> &[LoadedScene] {
        &self.scenes
    }

    /// A fingerprint of the sweep file and its base scenes' files: case files of another sweep
    /// are never mixed in.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// Number of cases: base scenes × the grids' product × samples.
    pub fn len(&self) -> usize {
        self.scenes.len() * self.grids.iter().map(|(_, v)| v.len()).product::<usize>() * self.sweep.samples
    }

    /// True if the campaign has no case.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Reads and checks a sweep file and its base scenes.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, SweepError> {
        let path = path.as_ref();
        let src = crate::model::read_bounded(path, crate::limits::MAX_SWEEP_BYTES).map_err(|e| SweepError {
            file: path.to_path_buf(),
            at: Position::START,
            field: String::new(),
            reason: match e {
                crate::model::ReadError::Io(r) => format!("cannot read the sweep file: {r}"),
                crate::model::ReadError::TooLarge(b) => format!("the file has {b} bytes, more than {}", crate::limits::MAX_SWEEP_BYTES),
            },
        })?;
        let (sweep, spans) = crate::scene::parse::<Sweep>(&src, path).map_err(|e| SweepError {
            file: e.file,
            at: e.at,
            field: e.field,
            reason: e.reason,
        })?;
        let located = |field: &str, reason: String| SweepError {
            file: path.to_path_buf(),
            at: spans.offset_of(field).map_or(Position::START, |o| Position::of_offset(&src, o)),
            field: field.to_string(),
            reason,
        };
        let grids = cases::check(&sweep).map_err(|e| located(&e.field, e.reason))?;
        // What decides the numbers: the sweep's text, each base scene's text and model (a URDF
        // changed on disk changes the model), and the crate's version.
        let mut fingerprint = crate::rng::Fnv::new();
        fingerprint.write(src.as_bytes());
        let mut scenes = Vec::with_capacity(sweep.scenes.len());
        for (i, rel) in sweep.scenes.iter().enumerate() {
            let file = path.parent().unwrap_or(Path::new(".")).join(rel);
            let field = format!("scenes[{i}]");
            let scene_src = Scene::read_source(&file).map_err(|e| located(&field, scene_error(&e)))?;
            let mut scene = Scene::load_str(&scene_src, &file).map_err(|e| located(&field, scene_error(&e)))?;
            if let Some(kind) = sweep.engine {
                scene = scene.on_engine(kind).map_err(|e| located("engine", e.field_and_reason()))?;
            }
            cases::check_against_scene(&sweep, &scene).map_err(|e| located(&e.field, e.reason))?;
            // The `scene` column tells the cases' base scenes apart by name (two paths to one
            // file name it twice).
            if let Some(j) = scenes.iter().position(|s: &LoadedScene| s.scene.name == scene.scene.name) {
                let reason = format!(
                    "has the name '{}' of scenes[{j}] (the scene column tells base scenes apart by name: rename one)",
                    scene.scene.name
                );
                return Err(located(&field, reason));
            }
            fingerprint.write(scene_src.as_bytes());
            fingerprint.write(format!("{:?}", scene.model).as_bytes());
            check_duration(&sweep, &scene).map_err(|reason| located("duration", reason))?;
            scenes.push(scene);
        }
        fingerprint.write(env!("CARGO_PKG_VERSION").as_bytes());
        Ok(Self {
            path: path.to_path_buf(),
            id: format!("{:016x}", fingerprint.finish()),
            sweep,
            scenes,
            grids,
        })
    }
}

/// The sweep's duration on a base scene, unless a grid or sample varies dt (then each case is
/// checked on its own): a duration no case could run is an error of the sweep, not of every case.
fn check_duration(sweep: &Sweep, base: &LoadedScene) -> Result<(), String> {
    let varies_dt = sweep
        .vary
        .iter()
        .any(|v| matches!(v, Vary::Uniform { param: Param::Dt, .. } | Vary::Grid { param: Param::Dt, .. }));
    match sweep.duration {
        Some(d) if !varies_dt => {
            let mut scene = base.scene.clone();
            scene.duration = d;
            Scene::check(scene, &base.path)
                .map(|_| ())
                .map_err(|e| format!("on the base scene {}: {}", base.scene.name, e.field_and_reason()))
        }
        _ => Ok(()),
    }
}

/// A base scene's error, as one reason.
fn scene_error(e: &SceneError) -> String {
    format!("the base scene: {e}")
}
