//! Scenes: a robot, its initial state, the controller, the engine, and the variants to run and
//! overlay, read from RON files (`scenes/*.ron`).
//!
//! Unknown fields are rejected; every error names the file, the line and column, and the field.
//! Relative URDF paths are resolved against the scene file's folder.

pub mod run;

use crate::control::{ControllerParams, Profile, TankLayout};
use crate::model::{ModelError, RobotModel};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The robot of a scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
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

/// Unit of the scene's joint angles: `initial.q`, `initial.qd` (per second) and
/// `controller.null_space.target` (prismatic joints stay in metres).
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
    /// The rapier (f64) multibody, driven through the bevy_ecs systems.
    Rapier(Box<RapierSettings>),
}

/// The rapier plant of a scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RapierSettings {
    /// Physics steps per control period (torques held).
    #[serde(default = "one")]
    pub substeps: usize,
    #[serde(default = "four")]
    pub solver_iterations: usize,
    #[serde(default)]
    pub arm: crate::plant::ArmOptions,
    #[serde(default)]
    pub obstacles: Vec<crate::plant::Obstacle>,
    #[serde(default)]
    pub pushes: Vec<crate::push::Push>,
    #[serde(default)]
    pub random_pushes: Option<crate::push::PushTrain>,
}

fn one() -> usize {
    1
}
fn four() -> usize {
    4
}

/// Which figure a scene's variants are overlaid in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum FigureKind {
    /// The paper's Fig. 3: primary error, null-space error, tank energy, total energy, deviation.
    #[default]
    Tracking,
    /// The paper's Fig. 4: desired and actual stiffness of both levels, tank and total energy.
    Stiffness,
    /// Interaction: push and contact forces, port work, S_o against S_o(0) + W_ext, residual.
    Interaction,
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

/// Why a scene could not be loaded. Displays as `file:line:column: field: reason`.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{path}: cannot read the file: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}:{line}:{column}: {message}")]
    Syntax {
        path: PathBuf,
        line: usize,
        column: usize,
        message: String,
    },
    #[error("{path}:{line}:{column}: {field}: {reason}")]
    Invalid {
        path: PathBuf,
        line: usize,
        column: usize,
        field: String,
        reason: String,
    },
    #[error("{path}: robot: {source}")]
    Robot { path: PathBuf, source: Box<ModelError> },
}

impl SceneError {
    /// The field the error is about, if it is a validation error.
    pub fn field(&self) -> Option<&str> {
        match self {
            SceneError::Invalid { field, .. } => Some(field),
            _ => None,
        }
    }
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
    /// One entry per variant: its name, label and full controller parameters (SI units).
    pub variants: Vec<(String, String, ControllerParams)>,
    /// The pushes of a rapier scene (listed and random), resolved against the model.
    pub pushes: Vec<crate::push::ResolvedPush>,
}

/// Finds the line and column of a field path such as `controller.primary.damping` or
/// `variants[2].tank.initial` in RON text: each component is searched as `name:` after the
/// previous one, `[i]` steps into the i-th element of a list; (1, 1) if not found.
fn locate(src: &str, field: &str) -> (usize, usize) {
    let bytes = src.as_bytes();
    let mut pos = 0;
    for part in field.split('.') {
        let (name, index) = match part.split_once('[') {
            Some((n, rest)) => (n, rest.trim_end_matches(']').parse::<usize>().ok()),
            None => (part, None),
        };
        let mut found = None;
        let mut from = pos;
        while let Some(i) = src[from..].find(name) {
            let at = from + i;
            let before_ok = at == 0 || !(bytes[at - 1].is_ascii_alphanumeric() || bytes[at - 1] == b'_');
            if before_ok && src[at + name.len()..].trim_start().starts_with(':') {
                found = Some(at);
                break;
            }
            from = at + name.len();
        }
        let Some(at) = found else { break };
        pos = at;
        if let Some(k) = index {
            // Walk into the list: the k-th element opens at depth 1 inside its brackets.
            let mut depth = 0i32;
            let mut count = 0usize;
            for (off, c) in src[at..].char_indices() {
                match c {
                    '[' | '(' | '{' => {
                        depth += 1;
                        if depth == 2 {
                            if count == k {
                                pos = at + off;
                                break;
                            }
                            count += 1;
                        }
                    }
                    ']' | ')' | '}' => {
                        depth -= 1;
                        if depth <= 0 {
                            break;
                        }
                    }
                    _ => {}
                }
            }
        }
    }
    let line = src[..pos].matches('\n').count() + 1;
    let column = pos - src[..pos].rfind('\n').map_or(0, |i| i + 1) + 1;
    (line, column)
}

impl Scene {
    /// Reads and checks a scene file.
    pub fn load(path: impl AsRef<Path>) -> Result<LoadedScene, SceneError> {
        let path = path.as_ref();
        let src = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::load_str(&src, path)
    }

    /// Parses and checks scene text; `path` labels errors and anchors relative URDF paths.
    pub fn load_str(src: &str, path: &Path) -> Result<LoadedScene, SceneError> {
        let opts = ron::Options::default().with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME);
        let scene: Scene = opts.from_str(src).map_err(|e| SceneError::Syntax {
            path: path.to_path_buf(),
            line: e.span.start.line,
            column: e.span.start.col,
            message: e.code.to_string(),
        })?;
        scene.check(src, path)
    }

    fn check(self, src: &str, path: &Path) -> Result<LoadedScene, SceneError> {
        let invalid = |field: &str, reason: String| {
            let (line, column) = locate(src, field);
            SceneError::Invalid {
                path: path.to_path_buf(),
                line,
                column,
                field: field.to_string(),
                reason,
            }
        };
        let model = match &self.robot {
            RobotSpec::Builtin(name) if name == "planar_4r" => RobotModel::planar_4r(),
            RobotSpec::Builtin(name) => return Err(invalid("robot", format!("unknown built-in robot '{name}' (built-in: planar_4r)"))),
            RobotSpec::Urdf { path: urdf, tip, gravity } => {
                let base = path.parent().unwrap_or(Path::new("."));
                let file = base.join(urdf);
                let m = RobotModel::from_urdf_file(&file, tip).map_err(|source| SceneError::Robot {
                    path: path.to_path_buf(),
                    source: Box::new(source),
                })?;
                match gravity {
                    Some(g) if g.iter().all(|x| x.is_finite()) => m.with_gravity((*g).into()),
                    Some(_) => return Err(invalid("robot.gravity", "not finite".into())),
                    None => m,
                }
            }
        };
        let n = model.nq();
        for (f, x) in [("dt", self.dt), ("duration", self.duration)] {
            if !(x.is_finite() && x > 0.0) {
                return Err(invalid(f, format!("{x} must be a finite number > 0")));
            }
        }
        if self.duration / self.dt > 1e7 {
            return Err(invalid(
                "duration",
                format!("{} steps of {} s is more than 10⁷", (self.duration / self.dt).round(), self.dt),
            ));
        }
        let scale = match self.angle_unit {
            AngleUnit::Radians => 1.0,
            AngleUnit::Degrees => std::f64::consts::PI / 180.0,
        };
        let to_si = |v: &[f64]| -> Vec<f64> {
            v.iter()
                .zip(model.joints())
                .map(|(x, j)| if j.is_rotational() { x * scale } else { *x })
                .collect()
        };
        let joint_vec = |field: &str, v: &[f64]| -> Result<Vec<f64>, SceneError> {
            if v.len() != n {
                return Err(invalid(
                    field,
                    format!("has {} entries, the robot '{}' has {n} joints", v.len(), model.name()),
                ));
            }
            if let Some(x) = v.iter().find(|x| !x.is_finite()) {
                return Err(invalid(field, format!("{x} is not a finite number")));
            }
            Ok(to_si(v))
        };
        let q0 = joint_vec("initial.q", &self.initial.q)?;
        let qd0 = match &self.initial.qd {
            Some(v) => joint_vec("initial.qd", v)?,
            None => vec![0.0; n],
        };
        let mut base = self.controller.clone();
        if base.null_space.target.len() == n {
            base.null_space.target = to_si(&base.null_space.target);
        }
        base.validate(n)
            .map_err(|e| invalid(&format!("controller.{}", e.field), e.reason))?;
        let mut variants = Vec::new();
        let list = if self.variants.is_empty() {
            vec![Variant {
                name: self.name.clone(),
                label: String::new(),
                tank: TankOverride::default(),
                primary_variable: None,
                null_variable: None,
            }]
        } else {
            self.variants.clone()
        };
        for (i, v) in list.iter().enumerate() {
            let field = |f: &str| format!("variants[{i}].{f}");
            if v.name.is_empty() || !v.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
                return Err(invalid(
                    &field("name"),
                    format!("'{}' must be a non-empty file name of letters, digits, '_' or '-'", v.name),
                ));
            }
            if list[..i].iter().any(|o| o.name == v.name) {
                return Err(invalid(&field("name"), format!("'{}' is used twice", v.name)));
            }
            let mut p = base.clone();
            let t = &v.tank;
            if let Some(x) = t.enabled {
                p.tank.enabled = x;
            }
            if let Some(x) = t.kappa {
                p.tank.kappa = x;
            }
            if let Some(x) = t.initial {
                p.tank.initial = x;
            }
            if let Some(x) = t.route_stiffness {
                p.tank.route_stiffness = x;
            }
            if let Some(x) = t.layout {
                p.tank.layout = x;
            }
            if let Some(prof) = &v.primary_variable {
                p.primary.stiffness.variable = prof.clone();
            }
            if let Some(prof) = &v.null_variable {
                p.null_space.stiffness.variable = prof.clone();
            }
            p.validate(n).map_err(|e| {
                let f = e
                    .field
                    .strip_prefix("tank.")
                    .map(|rest| field(&format!("tank.{rest}")))
                    .unwrap_or_else(|| field(&e.field));
                invalid(&f, e.reason)
            })?;
            variants.push((v.name.clone(), if v.label.is_empty() { v.name.clone() } else { v.label.clone() }, p));
        }
        let mut pushes = Vec::new();
        if let Engine::Rapier(r) = &self.engine {
            if !(1..=1000).contains(&r.substeps) {
                return Err(invalid("engine.substeps", format!("{} is not in 1..=1000", r.substeps)));
            }
            if !(1..=100).contains(&r.solver_iterations) {
                return Err(invalid(
                    "engine.solver_iterations",
                    format!("{} is not in 1..=100", r.solver_iterations),
                ));
            }
            if !(r.arm.link_radius.is_finite() && r.arm.link_radius > 0.0) {
                return Err(invalid("engine.arm.link_radius", format!("{} must be > 0", r.arm.link_radius)));
            }
            if !(r.arm.armature.is_finite() && r.arm.armature >= 0.0) {
                return Err(invalid("engine.arm.armature", format!("{} must be ≥ 0", r.arm.armature)));
            }
            if !r.arm.base.iter().all(|x| x.is_finite()) {
                return Err(invalid("engine.arm.base", "not finite".into()));
            }
            for (i, o) in r.obstacles.iter().enumerate() {
                o.validate()
                    .map_err(|(f, why)| invalid(&format!("engine.obstacles[{i}].{f}"), why))?;
            }
            let mut all = r.pushes.clone();
            if let Some(train) = &r.random_pushes {
                all.extend(
                    train
                        .pushes()
                        .map_err(|(f, why)| invalid(&format!("engine.random_pushes.{f}"), why))?,
                );
            }
            for (i, p) in all.iter().enumerate() {
                let field = if i < r.pushes.len() {
                    format!("engine.pushes[{i}]")
                } else {
                    "engine.random_pushes".to_string()
                };
                pushes.push(p.resolve(&model).map_err(|(f, why)| invalid(&format!("{field}.{f}"), why))?);
            }
        }
        Ok(LoadedScene {
            path: path.to_path_buf(),
            scene: self,
            model: Arc::new(model),
            q0,
            qd0,
            variants,
            pushes,
        })
    }
}
