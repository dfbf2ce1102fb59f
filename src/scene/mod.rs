//! Scenes: a robot, its initial state, the controller, the engine, and the variants to run and
//! overlay, read from RON files (`scenes/*.ron`).
//!
//! Unknown fields are rejected in every type a scene can contain. Every error is one line,
//! `FILE:LINE:COLUMN: FIELD.PATH: reason`, with the location of the field from the parser
//! ([`spans`]) and the column counted in characters; echoed strings are escaped. Relative URDF
//! paths are resolved against the scene file's folder.

pub(crate) mod compare;
#[cfg(feature = "bevy")]
pub(crate) mod ecs;
pub(crate) mod run;
pub(crate) mod spans;
mod validate;

use crate::control::{ControllerParams, EmptyTank, FaultReaction, Gain, Profile, TankLayout};
use crate::engine::push::{Push, PushTrain, ResolvedPush};
use crate::engine::scenery::{ArmParams, Obstacle};
use crate::model::RobotModel;
use crate::report::FigureKind;
use crate::text::{Escaped, Position};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The robot of a scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum RobotSpec {
    /// A built-in model: `Builtin("planar_4r")`.
    Builtin(String),
    /// A URDF file (relative to the scene file), the tip frame, and gravity (default
    /// `(0, 0, -9.81)`).
    Urdf {
        /// Path of the URDF file, relative to the scene file's folder unless absolute.
        path: String,
        /// The tip frame (a link of the URDF) the primary task refers to.
        tip: String,
        /// Gravity in the world frame [m/s²].
        #[serde(default)]
        gravity: Option<[f64; 3]>,
    },
}

/// Unit of the scene's angles: `initial.q`, `initial.qd` (per second), the null-space target and
/// trajectory (prismatic joints stay in metres), and the primary task's orientations (roll,
/// pitch, yaw of `orientation` and of trajectory waypoints). Rates and circle phases stay in
/// radians.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum AngleUnit {
    /// Radians (the default).
    #[default]
    Radians,
    /// Degrees.
    Degrees,
}

/// The robot's state at t = 0, in the scene's angle unit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialState {
    /// Joint positions q(0), one per joint.
    pub q: Vec<f64>,
    /// Joint velocities q̇(0), one per joint (per second). Default: zeros.
    #[serde(default)]
    pub qd: Option<Vec<f64>>,
}

/// The plant the controller drives.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
pub enum Engine {
    /// RK4 on the model's own dynamics with the controller inside every stage.
    #[default]
    Reference,
    /// The rapier (f64) multibody (feature `rapier`).
    Rapier(Box<RapierParams>),
    /// MuJoCo 3.17 (feature `mujoco`): the same world as a rapier scene's, with MuJoCo's
    /// integrator and its solver iterations (default 100, MuJoCo's own).
    Mujoco(Box<MujocoParams>),
}

/// The engines a scene can run on (`run SCENE --engine ...`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum EngineKind {
    /// The crate's RK4 reference engine.
    Reference,
    /// The rapier multibody.
    Rapier,
    /// MuJoCo.
    Mujoco,
}

impl EngineKind {
    /// Every engine, in the order `compare` lists them.
    pub const ALL: [EngineKind; 3] = [EngineKind::Reference, EngineKind::Rapier, EngineKind::Mujoco];

    /// The engine's name on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            EngineKind::Reference => "reference",
            EngineKind::Rapier => "rapier",
            EngineKind::Mujoco => "mujoco",
        }
    }

    /// The engine called `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }
}

impl Engine {
    /// Which engine this is.
    pub fn kind(&self) -> EngineKind {
        match self {
            Engine::Reference => EngineKind::Reference,
            Engine::Rapier(_) => EngineKind::Rapier,
            Engine::Mujoco(_) => EngineKind::Mujoco,
        }
    }

    /// The world of a sampled plant (rapier or MuJoCo): arm, obstacles, pushes, stiffness
    /// commands; none for the reference engine.
    pub fn world(&self) -> Option<&RapierParams> {
        match self {
            Engine::Reference => None,
            Engine::Rapier(r) => Some(r),
            Engine::Mujoco(m) => Some(&m.world),
        }
    }

    /// [`Engine::world`], to change.
    pub fn world_mut(&mut self) -> Option<&mut RapierParams> {
        match self {
            Engine::Reference => None,
            Engine::Rapier(r) => Some(r),
            Engine::Mujoco(m) => Some(&mut m.world),
        }
    }

    /// Whether the plant can hold the world: MuJoCo holds no people yet (they are modelled on
    /// rapier only), so a MuJoCo world with `humans` is refused, naming `humans`. The one check
    /// of a scene's world against its plant: [`Scene::check`], [`Scene::load`],
    /// [`Engine::on`] and `mujoco_sim` go through it.
    pub fn check_plant(&self) -> Result<(), crate::error::FieldError> {
        match self {
            Engine::Mujoco(m) if !m.world.humans.is_empty() => Err(crate::error::FieldError::new(
                "humans",
                "MuJoCo cannot hold the scene's humans yet (people are modelled on rapier only)",
            )),
            _ => Ok(()),
        }
    }

    /// The same world on the engine `kind`: a sampled plant's world carries over (with the
    /// other engine's default solver iterations, and MuJoCo's default integrator) if the plant
    /// can hold it ([`Engine::check_plant`]); the reference engine has none, so a world with
    /// obstacles, pushes, stiffness commands or an armature cannot move there (its substeps,
    /// base and fault reaction do not apply there: the reference engine integrates the
    /// controller inside every RK4 stage and ends a run at a fault). The error's field is
    /// within the engine (empty for the engine itself).
    pub fn on(&self, kind: EngineKind) -> Result<Engine, crate::error::FieldError> {
        if kind == self.kind() {
            self.check_plant()?;
            return Ok(self.clone());
        }
        let world = self.world().cloned();
        let engine = match kind {
            EngineKind::Reference => {
                if let Some(w) = &world {
                    let what = [
                        (!w.obstacles.is_empty(), "obstacles"),
                        (!w.pushes.is_empty() || w.random_pushes.is_some(), "pushes"),
                        (!w.stiffness_commands.is_empty(), "stiffness commands"),
                        // The armature is part of the plant's M, which the reference engine's is not.
                        (w.arm.armature != 0.0, "armature"),
                        (!w.humans.is_empty(), "humans"),
                    ];
                    if let Some((_, what)) = what.iter().find(|(has, _)| *has) {
                        return Err(crate::error::FieldError::new(
                            "",
                            format!("the reference engine cannot model the scene's {what} (it has no world: run it on rapier or mujoco)"),
                        ));
                    }
                }
                Engine::Reference
            }
            EngineKind::Rapier => Engine::Rapier(Box::new(RapierParams {
                solver_iterations: four(),
                ..world.unwrap_or_default()
            })),
            EngineKind::Mujoco => Engine::Mujoco(Box::new(MujocoParams {
                integrator: crate::engine::mjcf::MujocoIntegrator::default(),
                world: RapierParams {
                    solver_iterations: hundred(),
                    ..world.unwrap_or_default()
                },
            })),
        };
        engine.check_plant()?;
        Ok(engine)
    }
}

/// The MuJoCo plant of a scene: MuJoCo's integrator and the world, written flat in the file
/// like a rapier scene's (`Mujoco((integrator: RK4, substeps: 4, obstacles: [...]))`), with
/// `solver_iterations` MuJoCo's constraint-solver iterations.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(from = "MujocoFile", into = "MujocoFile")]
pub struct MujocoParams {
    /// MuJoCo's integrator (default Euler, MuJoCo's own default).
    pub integrator: crate::engine::mjcf::MujocoIntegrator,
    /// The world (arm, obstacles, pushes, substeps, solver iterations, stiffness commands).
    pub world: RapierParams,
}

/// [`MujocoParams`] as a file writes it.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct MujocoFile {
    #[serde(default)]
    integrator: crate::engine::mjcf::MujocoIntegrator,
    #[serde(default = "one")]
    substeps: usize,
    #[serde(default = "hundred")]
    solver_iterations: usize,
    #[serde(default)]
    arm: ArmParams,
    #[serde(default)]
    obstacles: Vec<Obstacle>,
    #[serde(default)]
    pushes: Vec<Push>,
    #[serde(default)]
    random_pushes: Option<PushTrain>,
    #[serde(default)]
    fault_reaction: FaultReaction,
    #[serde(default)]
    stiffness_commands: Vec<StiffnessStep>,
}

impl From<MujocoFile> for MujocoParams {
    fn from(f: MujocoFile) -> Self {
        MujocoParams {
            integrator: f.integrator,
            world: RapierParams {
                substeps: f.substeps,
                solver_iterations: f.solver_iterations,
                arm: f.arm,
                obstacles: f.obstacles,
                pushes: f.pushes,
                random_pushes: f.random_pushes,
                fault_reaction: f.fault_reaction,
                stiffness_commands: f.stiffness_commands,
                humans: Vec::new(),
            },
        }
    }
}

impl From<MujocoParams> for MujocoFile {
    fn from(m: MujocoParams) -> Self {
        let w = m.world;
        MujocoFile {
            integrator: m.integrator,
            substeps: w.substeps,
            solver_iterations: w.solver_iterations,
            arm: w.arm,
            obstacles: w.obstacles,
            pushes: w.pushes,
            random_pushes: w.random_pushes,
            fault_reaction: w.fault_reaction,
            stiffness_commands: w.stiffness_commands,
        }
    }
}

impl Default for RapierParams {
    fn default() -> Self {
        RapierParams {
            substeps: one(),
            solver_iterations: four(),
            arm: ArmParams::default(),
            obstacles: Vec::new(),
            pushes: Vec::new(),
            random_pushes: None,
            fault_reaction: FaultReaction::default(),
            stiffness_commands: Vec::new(),
            humans: Vec::new(),
        }
    }
}

/// The rapier plant of a scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RapierParams {
    /// Physics steps per control period (torques held).
    #[serde(default = "one")]
    pub substeps: usize,
    /// Rapier's constraint-solver iterations per physics step (default 4).
    #[serde(default = "four")]
    pub solver_iterations: usize,
    /// The arm's base position, link capsule radius and armature.
    #[serde(default)]
    pub arm: ArmParams,
    /// Obstacles in the world, fixed or moved by a script.
    #[serde(default)]
    pub obstacles: Vec<Obstacle>,
    /// Pushes on the arm's links, listed one by one.
    #[serde(default)]
    pub pushes: Vec<Push>,
    /// A seeded random train of pushes, added to `pushes`.
    #[serde(default)]
    pub random_pushes: Option<PushTrain>,
    /// What the arm does if its controller fails (the run then ends with the fault).
    #[serde(default)]
    pub fault_reaction: FaultReaction,
    /// Stiffnesses commanded while the scene runs (online impedance), in time order.
    #[serde(default)]
    pub stiffness_commands: Vec<StiffnessStep>,
    /// People's body regions in the world (rapier only), each tethered to an anchor on its path.
    #[serde(default)]
    pub humans: Vec<crate::engine::scenery::Human>,
}

/// A stiffness a rapier scene commands at a time (`Controller::set_stiffness`): the new
/// constant stiffness of one level, paid by the tank when it is a raise.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StiffnessStep {
    /// When \[s\] (applied from the first control period starting at or after it).
    pub t: f64,
    /// The level: 1 (the primary task), 2 … r − 1 (the middle `levels`), r (the joint posture).
    pub level: usize,
    /// The level's new constant stiffness: translational (one entry per translation), joint
    /// (one per joint) or, with `rotational`, the 3 × 3 rotational one.
    pub stiffness: Gain,
    /// True to command a Cartesian level's rotational stiffness.
    #[serde(default)]
    pub rotational: bool,
}

fn one() -> usize {
    1
}
fn four() -> usize {
    4
}
fn hundred() -> usize {
    100
}

/// Changes a variant makes to the scene's tank.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct TankOverride {
    /// Replaces [`TankParams::enabled`](crate::TankParams::enabled).
    #[serde(default)]
    pub enabled: Option<bool>,
    /// Replaces the refill factors κ₁, κ₂.
    #[serde(default)]
    pub kappa: Option<[f64; 2]>,
    /// Replaces the initial tank energy \[J\].
    #[serde(default)]
    pub initial: Option<f64>,
    /// Replaces [`TankParams::route_stiffness`](crate::TankParams::route_stiffness).
    #[serde(default)]
    pub route_stiffness: Option<bool>,
    /// Replaces the tank layout (shared or per level).
    #[serde(default)]
    pub layout: Option<TankLayout>,
    /// Replaces what is given up as the tank runs low.
    #[serde(default)]
    pub empty: Option<EmptyTank>,
}

/// Changes a variant makes to the scene's torque limits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct LimitsOverride {
    /// `false` removes the limits.
    #[serde(default)]
    pub enabled: Option<bool>,
    /// Replaces [`TorqueLimits::settle`](crate::TorqueLimits::settle).
    #[serde(default)]
    pub settle: Option<bool>,
}

/// One run of the scene with some parameters changed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    /// The variant's name: 1 to [`limits::MAX_NAME_CHARS`](crate::limits::MAX_NAME_CHARS) ASCII
    /// letters, digits, `_` or `-`, unique in the scene (it names a CSV file).
    pub name: String,
    /// The label in figures (default: the name).
    #[serde(default)]
    pub label: String,
    /// Changes to the tank.
    #[serde(default)]
    pub tank: TankOverride,
    /// Replaces the variable part of the primary stiffness.
    #[serde(default)]
    pub primary_variable: Option<Profile>,
    /// Replaces the variable part of the null-space stiffness.
    #[serde(default)]
    pub null_variable: Option<Profile>,
    /// Changes to the torque limits.
    #[serde(default)]
    pub limits: LimitsOverride,
    /// `false` removes the energy budget for people ([`crate::SafetyParams`]); `true` adds the
    /// default one where the controller has none.
    #[serde(default)]
    pub safety: Option<bool>,
}

/// A scene as written in its RON file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// The scene's name: 1 to [`limits::MAX_NAME_CHARS`](crate::limits::MAX_NAME_CHARS) ASCII
    /// letters, digits, `_` or `-` (it names the output folder).
    pub name: String,
    /// Free text, at most [`limits::MAX_TEXT_CHARS`](crate::limits::MAX_TEXT_CHARS) characters.
    #[serde(default)]
    pub description: String,
    /// The robot.
    pub robot: RobotSpec,
    /// The unit of the scene's angles (default: radians).
    #[serde(default)]
    pub angle_unit: AngleUnit,
    /// The robot's state at t = 0.
    pub initial: InitialState,
    /// The controller, in the scene's angle unit.
    pub controller: ControllerParams,
    /// The plant (default: the reference engine).
    #[serde(default)]
    pub engine: Engine,
    /// Control and integration step \[s\].
    pub dt: f64,
    /// Simulated time \[s\].
    pub duration: f64,
    /// Runs to overlay; none means one run named after the scene.
    #[serde(default)]
    pub variants: Vec<Variant>,
    /// The figure the variants are overlaid in.
    #[serde(default)]
    pub figure: FigureKind,
}

/// What kind of problem a [`SceneError`] is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum SceneErrorKind {
    /// The file cannot be read (missing, too large, not UTF-8).
    Read,
    /// Not valid RON, a wrong type, an unknown field or variant, a missing field.
    Syntax,
    /// A value out of its range or inconsistent with the robot.
    Invalid,
    /// The robot's URDF cannot be used.
    Robot,
}

/// Why a scene could not be loaded: `FILE:LINE:COLUMN: FIELD.PATH: reason`, one line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}:{at}: {}: {}", crate::text::path(file), Escaped(field_or_scene(field)), Escaped(reason))]
#[non_exhaustive]
pub struct SceneError {
    /// The scene file (or the path given to [`Scene::check`]).
    pub file: PathBuf,
    /// Where in the file ([`Position::START`] when there is no location).
    pub at: Position,
    /// The field path (`controller.primary.damping`, `variants[1].tank.kappa`); empty for the
    /// scene as a whole.
    pub field: String,
    /// What is wrong.
    pub reason: String,
    /// The kind of problem.
    pub kind: SceneErrorKind,
    /// The robot's own error, for [`SceneErrorKind::Robot`] (its text is in `reason`).
    #[source]
    pub robot: Option<Box<crate::model::ModelError>>,
}

fn field_or_scene(f: &str) -> &str {
    if f.is_empty() { "scene" } else { f }
}

impl SceneError {
    /// The field the error is about (empty for the whole scene).
    pub fn field(&self) -> &str {
        &self.field
    }

    /// `FIELD.PATH: reason`, without the file and location (for scenes made in code).
    pub fn field_and_reason(&self) -> String {
        format!("{}: {}", Escaped(field_or_scene(&self.field)), Escaped(&self.reason))
    }
}

/// One variant, resolved: its name, label and full controller parameters (SI units).
#[derive(Clone, Debug, PartialEq)]
pub struct VariantSpec {
    /// The variant's name (the scene's name when it lists no variants).
    pub name: String,
    /// The label in figures (the name when none is given).
    pub label: String,
    /// The scene's controller with the variant's changes, in SI units.
    pub params: ControllerParams,
}

/// A scene checked against its robot, ready to run.
#[derive(Clone, Debug)]
pub struct LoadedScene {
    /// The scene file (or the path given to [`Scene::check`]).
    pub path: PathBuf,
    /// The scene as written (angles in its own unit).
    pub scene: Scene,
    /// The robot model.
    pub model: Arc<RobotModel>,
    /// Initial joint positions in SI units [rad, m].
    pub q0: Vec<f64>,
    /// Initial joint velocities in SI units [rad/s, m/s].
    pub qd0: Vec<f64>,
    /// The variants to run, resolved (one named after the scene if it lists none).
    pub variants: Vec<VariantSpec>,
    /// The pushes of a rapier scene (listed and random), resolved against the model.
    pub pushes: Vec<ResolvedPush>,
    /// Control periods of a run (duration / dt, at least 1).
    pub steps: usize,
    /// The stiffness commands of a rapier scene, resolved and checked against its controller.
    pub stiffness_commands: Vec<crate::control::ScheduledStiffness>,
}

impl LoadedScene {
    /// The scene on the engine `kind` (`run SCENE --engine ...`): the same robot, controller,
    /// variants and world (see [`Engine::on`]), named `<scene>_<engine>` when the engine changes
    /// so that its outputs do not take the place of the scene's own.
    pub fn on_engine(mut self, kind: EngineKind) -> Result<LoadedScene, SceneError> {
        if kind == self.scene.engine.kind() {
            return Ok(self);
        }
        let engine = self.scene.engine.on(kind).map_err(|e| {
            let e = e.within("engine");
            SceneError {
                file: self.path.clone(),
                at: Position::START,
                field: e.field,
                reason: e.reason,
                kind: SceneErrorKind::Invalid,
                robot: None,
            }
        })?;
        self.scene.engine = engine;
        self.scene.name = format!("{}_{}", self.scene.name, kind.name());
        Ok(self)
    }

    /// The variant called `name`.
    pub fn variant(&self, name: &str) -> Option<&VariantSpec> {
        self.variants.iter().find(|v| v.name == name)
    }
}

impl Scene {
    /// Reads and checks a scene file (at most [`crate::limits::MAX_SCENE_BYTES`]).
    pub fn load(path: impl AsRef<Path>) -> Result<LoadedScene, SceneError> {
        let path = path.as_ref();
        Self::load_str(&Self::read_source(path)?, path)
    }

    /// A scene file's text, read with the size bound.
    pub(crate) fn read_source(path: &Path) -> Result<String, SceneError> {
        crate::model::read_bounded(path, crate::limits::MAX_SCENE_BYTES).map_err(|e| SceneError {
            file: path.to_path_buf(),
            at: Position::START,
            field: String::new(),
            reason: match e {
                crate::model::ReadError::Io(r) => format!("cannot read the scene file: {r}"),
                crate::model::ReadError::TooLarge(b) => {
                    format!(
                        "the file has {b} bytes, more than the {} a scene may have",
                        crate::limits::MAX_SCENE_BYTES
                    )
                }
            },
            kind: SceneErrorKind::Read,
            robot: None,
        })
    }

    /// Checks a scene made or changed in code (a sweep's case) as [`Scene::load`] checks a
    /// file; `path` anchors relative URDF paths. Errors name the field but have no location.
    pub fn check(self, path: &Path) -> Result<LoadedScene, SceneError> {
        validate::check(self, "", &spans::Spans::default(), path)
    }

    /// Parses and checks scene text; `path` labels errors and anchors relative URDF paths.
    pub fn load_str(src: &str, path: &Path) -> Result<LoadedScene, SceneError> {
        let (scene, spans) = parse::<Scene>(src, path)?;
        validate::check(scene, src, &spans, path)
    }
}

/// Parses RON text into `T` with the locations of its fields; a syntax, type or unknown-field
/// error is located by ron's span and named by the path the parser was at.
pub fn parse<T: serde::de::DeserializeOwned>(src: &str, path: &Path) -> Result<(T, spans::Spans), SceneError> {
    let opts = ron::Options::default().with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME);
    let syntax = |at: Position, field: String, reason: String| SceneError {
        file: path.to_path_buf(),
        at,
        field,
        reason,
        kind: SceneErrorKind::Syntax,
        robot: None,
    };
    let mut de = ron::de::Deserializer::from_str_with_options(src, &opts).map_err(|e| {
        syntax(
            Position {
                line: e.span.start.line,
                column: e.span.start.col,
            },
            String::new(),
            one_line(&e.code.to_string()),
        )
    })?;
    let (result, spans) = spans::deserialize::<T>(src, &mut de);
    let located = |e: ron::Error, spans: &spans::Spans, de: &ron::de::Deserializer| {
        let span = de.span_error(e.clone()).span;
        let field = spans.error_path().unwrap_or("").to_string();
        syntax(
            Position {
                line: span.start.line,
                column: span.start.col,
            },
            field,
            one_line(&e.to_string()),
        )
    };
    let value = result.map_err(|e| located(e, &spans, &de))?;
    de.end().map_err(|e| located(e, &spans, &de))?;
    Ok((value, spans))
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}
