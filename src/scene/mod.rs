//! Scenes: a robot, its initial state, the controller, the engine, and the variants to run and
//! overlay, read from RON files (`scenes/*.ron`).
//!
//! Unknown fields are rejected in every type a scene can contain. Every error is one line,
//! `FILE:LINE:COLUMN: FIELD.PATH: reason`, with the location of the field from the parser
//! ([`spans`]) and the column counted in characters; echoed strings are escaped. Relative URDF
//! paths are resolved against the scene file's folder.

pub(crate) mod run;
pub(crate) mod spans;
mod validate;

use crate::control::{ControllerParams, EmptyTank, FaultReaction, Profile, TankLayout};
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
        path: String,
        tip: String,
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
    #[default]
    Radians,
    Degrees,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialState {
    pub q: Vec<f64>,
    /// Default: zeros.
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
}

/// The rapier plant of a scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RapierParams {
    /// Physics steps per control period (torques held).
    #[serde(default = "one")]
    pub substeps: usize,
    #[serde(default = "four")]
    pub solver_iterations: usize,
    #[serde(default)]
    pub arm: ArmParams,
    #[serde(default)]
    pub obstacles: Vec<Obstacle>,
    #[serde(default)]
    pub pushes: Vec<Push>,
    #[serde(default)]
    pub random_pushes: Option<PushTrain>,
    /// What the arm does if its controller fails (the run then ends with the fault).
    #[serde(default)]
    pub fault_reaction: FaultReaction,
}

fn one() -> usize {
    1
}
fn four() -> usize {
    4
}

/// Changes a variant makes to the scene's tank.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct TankOverride {
    #[serde(default)]
    pub enabled: Option<bool>,
    #[serde(default)]
    pub kappa: Option<[f64; 2]>,
    #[serde(default)]
    pub initial: Option<f64>,
    #[serde(default)]
    pub route_stiffness: Option<bool>,
    #[serde(default)]
    pub layout: Option<TankLayout>,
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
    #[serde(default)]
    pub settle: Option<bool>,
}

/// One run of the scene with some parameters changed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    pub name: String,
    #[serde(default)]
    pub label: String,
    #[serde(default)]
    pub tank: TankOverride,
    /// Replaces the variable part of the primary stiffness.
    #[serde(default)]
    pub primary_variable: Option<Profile>,
    /// Replaces the variable part of the null-space stiffness.
    #[serde(default)]
    pub null_variable: Option<Profile>,
    #[serde(default)]
    pub limits: LimitsOverride,
}

/// A scene as written in its RON file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub robot: RobotSpec,
    #[serde(default)]
    pub angle_unit: AngleUnit,
    pub initial: InitialState,
    pub controller: ControllerParams,
    #[serde(default)]
    pub engine: Engine,
    /// Control and integration step [s].
    pub dt: f64,
    /// Simulated time [s].
    pub duration: f64,
    /// Runs to overlay; none means one run named after the scene.
    #[serde(default)]
    pub variants: Vec<Variant>,
    #[serde(default)]
    pub figure: FigureKind,
}

/// What kind of problem a [`SceneError`] is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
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
pub struct SceneError {
    pub file: PathBuf,
    pub at: Position,
    /// The field path (`controller.primary.damping`, `variants[1].tank.kappa`); empty for the
    /// scene as a whole.
    pub field: String,
    pub reason: String,
    pub kind: SceneErrorKind,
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
    pub name: String,
    pub label: String,
    pub params: ControllerParams,
}

/// A scene checked against its robot, ready to run.
#[derive(Clone, Debug)]
pub struct LoadedScene {
    pub path: PathBuf,
    pub scene: Scene,
    pub model: Arc<RobotModel>,
    /// Initial state in SI units (radians).
    pub q0: Vec<f64>,
    pub qd0: Vec<f64>,
    pub variants: Vec<VariantSpec>,
    /// The pushes of a rapier scene (listed and random), resolved against the model.
    pub pushes: Vec<ResolvedPush>,
    /// Control periods of a run (duration / dt, at least 1).
    pub steps: usize,
}

impl LoadedScene {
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
