//! Checks a parsed scene against its robot and the bounds of [`crate::limits`], before anything
//! is allocated for the run; every error is located at the span of its field.

use super::spans::Spans;
use super::{AngleUnit, LoadedScene, RobotSpec, Scene, SceneError, SceneErrorKind, Variant, VariantSpec};
use crate::control::{Controller, ControllerParams, FlowScales};
use crate::error::FieldError;
use crate::limits::*;
use crate::model::RobotModel;
use crate::report::output::is_identifier;
use crate::text::{Position, num};
use std::path::Path;
use std::sync::Arc;

/// Makes located errors for one scene.
struct Locator<'a> {
    src: &'a str,
    spans: &'a Spans,
    path: &'a Path,
}

impl Locator<'_> {
    fn error(&self, field: &str, reason: impl Into<String>, kind: SceneErrorKind) -> SceneError {
        let at = self
            .spans
            .offset_of(field)
            .map_or(Position::START, |o| Position::of_offset(self.src, o));
        SceneError {
            file: self.path.to_path_buf(),
            at,
            field: field.to_string(),
            reason: reason.into(),
            kind,
            robot: None,
        }
    }
    fn invalid(&self, field: &str, reason: impl Into<String>) -> SceneError {
        self.error(field, reason, SceneErrorKind::Invalid)
    }
    /// A [`FieldError`] of a nested value under `prefix`.
    fn nested(&self, prefix: &str, e: FieldError) -> SceneError {
        let e = e.within(prefix);
        self.invalid(&e.field, e.reason)
    }
}

pub(super) fn check(scene: Scene, src: &str, spans: &Spans, path: &Path) -> Result<LoadedScene, SceneError> {
    let loc = Locator { src, spans, path };
    check_texts(&loc, &scene)?;
    let model = load_robot(&loc, &scene.robot, path)?;
    let steps = check_timing(&loc, &scene)?;
    let n = model.nq();
    let (q0, qd0) = initial_state(&loc, &scene, &model)?;
    let base = controller_in_si(&scene, &model);
    base.validate(n).map_err(|e| loc.nested("controller", e))?;
    check_gains_against_dt(&loc, &base, scene.dt)?;
    let variants = resolve_variants(&loc, &scene, &base, n)?;
    check_controller_at_start(&loc, &scene.robot, path, &model, &variants, &q0, &qd0)?;
    scene.engine.check_plant().map_err(|e| loc.nested("engine", e))?;
    let pushes = match scene.engine.world() {
        None => Vec::new(),
        Some(r) => check_rapier(&loc, r, &model, (steps, scene.dt), &q0)?,
    };
    let stiffness_commands = match scene.engine.world() {
        None => Vec::new(),
        Some(r) => check_stiffness_commands(&loc, &r.stiffness_commands, &model, &variants, &q0)?,
    };
    Ok(LoadedScene {
        path: path.to_path_buf(),
        scene,
        model: Arc::new(model),
        q0,
        qd0,
        variants,
        pushes,
        steps,
        stiffness_commands,
    })
}

/// The scene's stiffness commands, in time order, each accepted by every variant's controller
/// in sequence (the same checks as [`crate::Controller::set_stiffness`] from code).
fn check_stiffness_commands(
    loc: &Locator,
    steps: &[super::StiffnessStep],
    model: &RobotModel,
    variants: &[super::VariantSpec],
    q0: &[f64],
) -> Result<Vec<crate::control::ScheduledStiffness>, SceneError> {
    let field = |i: usize, f: &str| format!("engine.stiffness_commands[{i}]{f}");
    if steps.len() > crate::limits::MAX_SAMPLES {
        return Err(loc.invalid(
            "engine.stiffness_commands",
            format!("{} commands; at most {}", steps.len(), crate::limits::MAX_SAMPLES),
        ));
    }
    let mut out = Vec::with_capacity(steps.len());
    for (i, s) in steps.iter().enumerate() {
        let previous = i.checked_sub(1).map(|k| steps[k].t);
        crate::control::ScheduledStiffness::check_time(&field(i, ".t"), s.t, previous).map_err(|e| loc.invalid(&e.field, e.reason))?;
        let base = &variants[0].params;
        let command = stiffness_command(s, base, model.nq()).map_err(|e| loc.nested(&field(i, ".stiffness"), e))?;
        out.push(crate::control::ScheduledStiffness {
            t: s.t,
            level: s.level,
            command,
        });
    }
    for v in variants.iter().filter(|_| !out.is_empty()) {
        let mut c =
            crate::control::Controller::new(Arc::new(model.clone()), v.params.clone(), q0).map_err(|e| loc.nested("controller", e))?;
        for (i, s) in out.iter().enumerate() {
            c.set_stiffness(s.level, s.command.clone())
                .map_err(|e| loc.invalid(&field(i, ""), e.to_string()))?;
        }
    }
    Ok(out)
}

/// The controller's command for a scene's stiffness step: joint stiffness for the joint
/// posture, rotational with `rotational`, else translational (one entry per translation).
fn stiffness_command(s: &super::StiffnessStep, p: &ControllerParams, n: usize) -> Result<crate::control::StiffnessCommand, FieldError> {
    use crate::control::StiffnessCommand as C;
    let r = 2 + p.levels.len();
    if s.level == r && !s.rotational {
        return Ok(C::Joint(s.stiffness.diagonal(n)?));
    }
    if s.rotational {
        let k = s.stiffness.to_matrix(3)?;
        return Ok(C::Rotational(nalgebra::Matrix3::from_fn(|i, j| k[(i, j)])));
    }
    let mt = match s.level {
        1 => p.primary.translations().count(),
        l if (2..r).contains(&l) => p.levels[l - 2].translations().count(),
        l => return Err(FieldError::new("", format!("level {l}: the controller has levels 1 to {r}"))),
    };
    Ok(C::Translational(s.stiffness.diagonal(mt)?))
}

fn check_texts(loc: &Locator, scene: &Scene) -> Result<(), SceneError> {
    check_scene_name(&scene.name).map_err(|e| loc.invalid(&e.field, e.reason))?;
    check_text("description", &scene.description).map_err(|e| loc.invalid(&e.field, e.reason))
}

/// Free text (a description, a label): at most [`MAX_TEXT_CHARS`] characters.
fn check_text(field: &str, text: &str) -> Result<(), FieldError> {
    if text.chars().count() > MAX_TEXT_CHARS {
        return Err(FieldError::new(field, format!("longer than {MAX_TEXT_CHARS} characters")));
    }
    Ok(())
}

/// A name that names a file or folder (`names`, for the message): ASCII letters, digits, `_`
/// or `-`, 1 to `max` characters.
fn check_name(field: &str, name: &str, max: usize, names: &str) -> Result<(), FieldError> {
    if is_identifier(name) && name.chars().count() <= max {
        return Ok(());
    }
    let reason = format!(
        "'{}' must be 1 to {max} ASCII letters, digits, '_' or '-' (it names {names})",
        crate::text::Escaped(name)
    );
    Err(FieldError::new(field, reason))
}

/// A scene's name: it names the output folder, also with the suffix of another engine
/// (`<scene>_reference`) and of a comparison (`<scene>_reference_compare`), so at most
/// [`MAX_SCENE_NAME_CHARS`].
fn check_scene_name(name: &str) -> Result<(), FieldError> {
    check_name("name", name, MAX_SCENE_NAME_CHARS, "the output folder")
}

/// A variant's name: it names a CSV file, also as `<variant>_<engine>` in a comparison, so at
/// most [`MAX_VARIANT_NAME_CHARS`].
pub(crate) fn check_variant_name(field: &str, name: &str) -> Result<(), FieldError> {
    check_name(field, name, MAX_VARIANT_NAME_CHARS, "a CSV file")
}

/// What a run reads of a scene made or changed in code after its check, held to a file's
/// checks (the one check of both): the scene's name, the variants' labels, `dt`, the initial
/// state in SI units, a sampled plant's world (as the loader checks it), and the pushes and
/// stiffness commands, which only such a world has. The runners read these resolved fields,
/// not the scene as written: to change the world's pushes or commands, change the scene and
/// check it again.
pub(crate) fn check_resolved(s: &LoadedScene) -> Result<(), FieldError> {
    // The name it runs under may carry a suffix the crate added (`_<engine>`, `_case_<K>`):
    // an output name, not the scene file's shorter one.
    check_name("name", &s.scene.name, MAX_NAME_CHARS, "the output folder")?;
    for (i, v) in s.variants.iter().enumerate() {
        check_text(&format!("variants[{i}].label"), &v.label)?;
    }
    let dt = s.scene.dt;
    crate::error::check_range("dt", dt, DT_RANGE.0, DT_RANGE.1, " s")?;
    check_initial_si(&s.model, &s.q0, &s.qd0)?;
    let Some(world) = s.scene.engine.world() else {
        for (field, given) in [("pushes", s.pushes.len()), ("stiffness_commands", s.stiffness_commands.len())] {
            if given > 0 {
                let reason = format!("{given} given: the reference engine models none (run the scene on rapier)");
                return Err(FieldError::new(field, reason));
            }
        }
        return Ok(());
    };
    // The world as it now is (its substeps against the run's length, its obstacles, people and
    // arm): the file's check. Its pushes are resolved again only to be checked.
    check_world(world, &s.model, (s.steps, dt), &s.q0)?;
    crate::engine::push::check_pushes("pushes", &s.pushes, s.model.nq(), dt)?;
    crate::control::ScheduledStiffness::check_order(&s.stiffness_commands).map_err(|e| e.within("stiffness_commands"))
}

/// An initial state in SI units: the model's length, finite, within the joints' limits ± the
/// margin and the speed bound (the scene loader's rule, for a file and for code).
fn check_initial_si(model: &RobotModel, q0: &[f64], qd0: &[f64]) -> Result<(), FieldError> {
    check_initial_q(model, q0)?;
    check_initial_qd(model, qd0)
}

/// `field` has the model's length and finite entries.
fn check_joint_values(model: &RobotModel, field: &str, v: &[f64]) -> Result<(), FieldError> {
    let n = model.nq();
    if v.len() != n {
        let reason = format!("has {} entries, the robot '{}' has {n} joints", v.len(), model.name());
        return Err(FieldError::new(field, reason));
    }
    match v.iter().find(|x| !x.is_finite()) {
        Some(x) => Err(FieldError::new(field, format!("{} is not a finite number", num(*x)))),
        None => Ok(()),
    }
}

fn check_initial_q(model: &RobotModel, q0: &[f64]) -> Result<(), FieldError> {
    check_joint_values(model, "initial.q", q0)?;
    for (i, (j, &x)) in model.joints().iter().zip(q0).enumerate() {
        let (lo, hi) = (j.limits.lower - JOINT_LIMIT_MARGIN, j.limits.upper + JOINT_LIMIT_MARGIN);
        if !(lo..=hi).contains(&x) || x.abs() > MAX_JOINT_POSITION {
            let reason = format!(
                "joint {i} ('{}') at {x} is beyond its limits [{}, {}] by more than {JOINT_LIMIT_MARGIN}",
                j.name, j.limits.lower, j.limits.upper
            );
            return Err(FieldError::new("initial.q", reason));
        }
    }
    Ok(())
}

fn check_initial_qd(model: &RobotModel, qd0: &[f64]) -> Result<(), FieldError> {
    check_joint_values(model, "initial.qd", qd0)?;
    match qd0.iter().find(|x| x.abs() > MAX_JOINT_SPEED) {
        Some(x) => Err(FieldError::new("initial.qd", format!("{} is beyond ±{MAX_JOINT_SPEED}", num(*x)))),
        None => Ok(()),
    }
}

fn load_robot(loc: &Locator, robot: &RobotSpec, path: &Path) -> Result<RobotModel, SceneError> {
    match robot {
        RobotSpec::Builtin(name) if name == "planar_4r" => Ok(RobotModel::planar_4r()),
        RobotSpec::Builtin(name) => Err(loc.invalid("robot", format!("unknown built-in robot '{name}' (built-in: planar_4r)"))),
        RobotSpec::Urdf { path: urdf, tip, gravity } => {
            let base = path.parent().unwrap_or(Path::new("."));
            let file = base.join(urdf);
            let m = RobotModel::from_urdf_file(&file, tip).map_err(|e| SceneError {
                robot: Some(Box::new(e.clone())),
                ..loc.error("robot", e.to_string(), SceneErrorKind::Robot)
            })?;
            match gravity {
                Some(g) => m
                    .with_gravity((*g).into())
                    .map_err(|_| loc.invalid("robot.gravity", "must be finite, each component within ±1000 m/s²")),
                None => Ok(m),
            }
        }
    }
}

/// The first-order gains a control period must resolve: ρ·dt ≤ [`MAX_GAIN_TIMES_DT`] (an
/// explicit step is unstable beyond about 2).
fn check_gains_against_dt(loc: &Locator, p: &crate::control::ControllerParams, dt: f64) -> Result<(), SceneError> {
    p.validate_against_dt(dt).map_err(|e| loc.nested("controller", e))
}

/// dt in range and 1 ≤ duration/dt ≤ MAX_STEPS; returns the number of control periods.
fn check_timing(loc: &Locator, scene: &Scene) -> Result<usize, SceneError> {
    if !(scene.dt.is_finite() && (DT_RANGE.0..=DT_RANGE.1).contains(&scene.dt)) {
        return Err(loc.invalid(
            "dt",
            format!("{} s is not in [{}, {}] s", num(scene.dt), num(DT_RANGE.0), num(DT_RANGE.1)),
        ));
    }
    if !(scene.duration.is_finite() && scene.duration > 0.0) {
        return Err(loc.invalid(
            "duration",
            format!("{} must be a finite number of seconds > 0", num(scene.duration)),
        ));
    }
    let steps = (scene.duration / scene.dt).round();
    if steps < 1.0 {
        return Err(loc.invalid(
            "duration",
            format!(
                "{} s is less than half a control period of {} s: the run would have no step",
                scene.duration, scene.dt
            ),
        ));
    }
    if steps > MAX_STEPS as f64 {
        return Err(loc.invalid("duration", format!("{steps} steps of {} s is more than {MAX_STEPS}", scene.dt)));
    }
    Ok(steps as usize)
}

fn to_si(scene: &Scene, model: &RobotModel, v: &[f64]) -> Vec<f64> {
    let scale = match scene.angle_unit {
        AngleUnit::Radians => 1.0,
        AngleUnit::Degrees => std::f64::consts::PI / 180.0,
    };
    v.iter()
        .zip(model.joints())
        .map(|(x, j)| if j.is_rotational() { x * scale } else { *x })
        .collect()
}

/// The initial state in SI units: the robot's length, finite, within the bounds the controller
/// accepts (see [`crate::limits::JOINT_LIMIT_MARGIN`], [`crate::limits::MAX_JOINT_SPEED`]);
/// q first, then q̇ (each length before the conversion, which pairs values with joints).
fn initial_state(loc: &Locator, scene: &Scene, model: &RobotModel) -> Result<(Vec<f64>, Vec<f64>), SceneError> {
    let n = model.nq();
    let at = |e: FieldError| loc.invalid(&e.field, e.reason);
    let length = |field: &str, len: usize| match len == n {
        true => Ok(()),
        false => Err(loc.invalid(field, format!("has {len} entries, the robot '{}' has {n} joints", model.name()))),
    };
    length("initial.q", scene.initial.q.len())?;
    let q0 = to_si(scene, model, &scene.initial.q);
    check_initial_q(model, &q0).map_err(at)?;
    let qd0 = match &scene.initial.qd {
        Some(v) => {
            length("initial.qd", v.len())?;
            to_si(scene, model, v)
        }
        None => vec![0.0; n],
    };
    check_initial_qd(model, &qd0).map_err(at)?;
    Ok((q0, qd0))
}

/// The scene's controller in SI units: joint angles (null-space target and trajectory) and
/// orientations (roll, pitch, yaw) converted from the scene's angle unit.
fn controller_in_si(scene: &Scene, model: &RobotModel) -> ControllerParams {
    let mut c = scene.controller.clone();
    let n = model.nq();
    if c.null_space.target.len() == n {
        c.null_space.target = to_si(scene, model, &c.null_space.target);
    }
    if let Some(tr) = &c.null_space.trajectory {
        c.null_space.trajectory = Some(tr.map_q(|q| if q.len() == n { to_si(scene, model, q) } else { q.to_vec() }));
    }
    let scale = match scene.angle_unit {
        AngleUnit::Radians => 1.0,
        AngleUnit::Degrees => std::f64::consts::PI / 180.0,
    };
    let convert = |r: [f64; 3]| r.map(|x| x * scale);
    c.primary.orientation = c.primary.orientation.map(convert);
    for l in &mut c.levels {
        l.orientation = l.orientation.map(convert);
    }
    if let Some(crate::control::Trajectory::Waypoints { points, .. }) = &mut c.primary.trajectory {
        for w in points {
            w.rpy = w.rpy.map(convert);
        }
    }
    c
}

fn apply_override(p: &mut ControllerParams, v: &Variant) {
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
    if let Some(x) = t.empty {
        p.tank.empty = x;
    }
    if v.limits.enabled == Some(false) {
        p.limits = Default::default();
    }
    if let Some(x) = v.limits.settle {
        p.limits.settle = x;
    }
    if let Some(prof) = &v.primary_variable {
        p.primary.stiffness.variable = prof.clone();
    }
    if let Some(prof) = &v.null_variable {
        p.null_space.stiffness.variable = prof.clone();
    }
    match (v.safety, &p.safety) {
        (Some(false), _) => p.safety = None,
        (Some(true), None) => p.safety = Some(Default::default()),
        _ => {}
    }
}

/// Where a variant's parameter error is: in the variant if it overrides the field, else in
/// the scene's controller.
fn variant_field(i: usize, e: &FieldError) -> String {
    let f = &e.field;
    if let Some(rest) = f.strip_prefix("primary.stiffness.variable") {
        format!("variants[{i}].primary_variable{rest}")
    } else if let Some(rest) = f.strip_prefix("null_space.stiffness.variable") {
        format!("variants[{i}].null_variable{rest}")
    } else {
        format!("variants[{i}].{f}")
    }
}

fn resolve_variants(loc: &Locator, scene: &Scene, base: &ControllerParams, n: usize) -> Result<Vec<VariantSpec>, SceneError> {
    if scene.variants.len() > MAX_VARIANTS {
        return Err(loc.invalid("variants", format!("{} variants; at most {MAX_VARIANTS}", scene.variants.len())));
    }
    let list = if scene.variants.is_empty() {
        vec![Variant {
            name: scene.name.clone(),
            label: String::new(),
            tank: Default::default(),
            primary_variable: None,
            null_variable: None,
            limits: Default::default(),
            safety: None,
        }]
    } else {
        scene.variants.clone()
    };
    let mut out = Vec::with_capacity(list.len());
    for (i, v) in list.iter().enumerate() {
        let field = |f: &str| format!("variants[{i}].{f}");
        check_variant_name(&field("name"), &v.name).map_err(|e| loc.invalid(&e.field, e.reason))?;
        if list[..i].iter().any(|o| o.name == v.name) {
            return Err(loc.invalid(&field("name"), format!("'{}' is used twice", v.name)));
        }
        check_text(&field("label"), &v.label).map_err(|e| loc.invalid(&e.field, e.reason))?;
        let mut p = base.clone();
        apply_override(&mut p, v);
        p.validate(n).map_err(|e| {
            let f = if scene.variants.is_empty() {
                format!("controller.{}", e.field)
            } else {
                variant_field(i, &e)
            };
            loc.invalid(&f, e.reason)
        })?;
        let label = if v.label.is_empty() { v.name.clone() } else { v.label.clone() };
        out.push(VariantSpec {
            name: v.name.clone(),
            label,
            params: p,
        });
    }
    Ok(out)
}

/// The controller must evaluate at the initial state on every engine (a URDF without masses
/// gives a mass matrix that is not positive definite there): what the reference engine would
/// reject at t = 0, every engine rejects at load.
#[allow(clippy::too_many_arguments)]
fn check_controller_at_start(
    loc: &Locator,
    robot: &RobotSpec,
    path: &Path,
    model: &RobotModel,
    variants: &[VariantSpec],
    q0: &[f64],
    qd0: &[f64],
) -> Result<(), SceneError> {
    let source = match robot {
        RobotSpec::Urdf { path: urdf, .. } => format!("the robot of {}: ", path.parent().unwrap_or(Path::new(".")).join(urdf).display()),
        RobotSpec::Builtin(_) => String::new(),
    };
    let model = Arc::new(model.clone());
    for v in variants {
        // A robot the controller cannot run at q0 is the robot's fault, not the controller's.
        let mut c = Controller::new(model.clone(), v.params.clone(), q0).map_err(|e| match e.field == "robot" {
            true => loc.error("robot", format!("{source}{}", e.reason), SceneErrorKind::Robot),
            false => loc.nested("controller", e),
        })?;
        let state = c.state().clone();
        if let Err(e) = c.evaluate(0.0, q0, qd0, &state, FlowScales::ONE) {
            return Err(loc.error(
                "robot",
                format!("{source}{}: {e}", crate::control::CANNOT_RUN),
                SceneErrorKind::Robot,
            ));
        }
    }
    Ok(())
}

fn check_rapier(
    loc: &Locator,
    r: &super::RapierParams,
    model: &RobotModel,
    (steps, dt): (usize, f64),
    q0: &[f64],
) -> Result<Vec<crate::engine::push::ResolvedPush>, SceneError> {
    check_world(r, model, (steps, dt), q0).map_err(|e| loc.invalid(&e.field, e.reason))
}

/// A sampled plant's world (rapier's or MuJoCo's) for a run of `steps` periods of `dt`, and its
/// pushes resolved on the model: the one check of a scene file's world and of one changed in
/// code (field names from the scene's root).
fn check_world(
    r: &super::RapierParams,
    model: &RobotModel,
    (steps, dt): (usize, f64),
    q0: &[f64],
) -> Result<Vec<crate::engine::push::ResolvedPush>, FieldError> {
    crate::error::check_substeps("substeps", r.substeps).map_err(|e| e.within("engine"))?;
    if steps as u64 * r.substeps as u64 > MAX_PHYSICS_STEPS {
        return Err(FieldError::new(
            "engine.substeps",
            format!(
                "{steps} periods × {} substeps is more than {MAX_PHYSICS_STEPS} physics steps",
                r.substeps
            ),
        ));
    }
    crate::error::check_solver_iterations("solver_iterations", r.solver_iterations).map_err(|e| e.within("engine"))?;
    r.arm.validate().map_err(|e| e.within("engine.arm"))?;
    r.fault_reaction.validate().map_err(|e| e.within("engine.fault_reaction"))?;
    if r.obstacles.len() > MAX_OBSTACLES {
        return Err(FieldError::new(
            "engine.obstacles",
            format!("{} obstacles; at most {MAX_OBSTACLES}", r.obstacles.len()),
        ));
    }
    for (i, o) in r.obstacles.iter().enumerate() {
        o.validate().map_err(|e| e.within(&format!("engine.obstacles[{i}]")))?;
    }
    if r.humans.len() > crate::limits::MAX_PEOPLE {
        return Err(FieldError::new(
            "engine.humans",
            format!("{} people; at most {}", r.humans.len(), crate::limits::MAX_PEOPLE),
        ));
    }
    let step = dt / r.substeps as f64;
    for (i, h) in r.humans.iter().enumerate() {
        h.validate().map_err(|e| e.within(&format!("engine.humans[{i}]")))?;
        h.check_name_distinct(r.humans[..i].iter())
            .map_err(|e| e.within(&format!("engine.humans[{i}]")))?;
        h.validate_for_step(step).map_err(|e| e.within(&format!("engine.humans[{i}]")))?;
    }
    if !r.humans.is_empty() {
        r.arm.check_for_people().map_err(|e| e.within("engine"))?;
    }
    let pushes = resolve_pushes(r, model, dt)?;
    check_initial_contact(r, model, q0)?;
    Ok(pushes)
}

/// The world's pushes, listed and drawn, resolved on the model and checked for a plant sampled
/// every `dt`.
fn resolve_pushes(r: &super::RapierParams, model: &RobotModel, dt: f64) -> Result<Vec<crate::engine::push::ResolvedPush>, FieldError> {
    let sampled = |p: &crate::engine::push::Push| p.resolve(model).and_then(|r| r.check_period(dt).map(|()| r));
    let random = match &r.random_pushes {
        Some(train) => {
            train
                .validate()
                .and_then(|()| train.check_period(dt))
                .map_err(|e| e.within("engine.random_pushes"))?;
            train.count
        }
        None => 0,
    };
    if r.pushes.len() + random > MAX_PUSHES {
        return Err(FieldError::new(
            "engine.pushes",
            format!("{} pushes in all; at most {MAX_PUSHES}", r.pushes.len() + random),
        ));
    }
    let mut out = Vec::with_capacity(r.pushes.len() + random);
    for (i, p) in r.pushes.iter().enumerate() {
        out.push(sampled(p).map_err(|e| e.within(&format!("engine.pushes[{i}]")))?);
    }
    if let Some(train) = &r.random_pushes {
        let list = train.pushes().map_err(|e| e.within("engine.random_pushes"))?;
        for p in list {
            out.push(sampled(&p).map_err(|e| e.within("engine.random_pushes"))?);
        }
    }
    Ok(out)
}

#[cfg(feature = "rapier")]
fn check_initial_contact(r: &super::RapierParams, model: &RobotModel, q0: &[f64]) -> Result<(), FieldError> {
    let model = Arc::new(model.clone());
    // The people at their initial poses, as obstacles there.
    let people: Vec<_> = r.humans.iter().map(|h| h.as_obstacle()).collect();
    crate::engine::rapier::check_initial_contact(&model, &r.arm, q0, &r.obstacles, &people).map_err(|e| e.within("engine"))
}

#[cfg(not(feature = "rapier"))]
fn check_initial_contact(_r: &super::RapierParams, _model: &RobotModel, _q0: &[f64]) -> Result<(), FieldError> {
    Err(FieldError::new(
        "engine",
        "this build has no rapier engine (it was built without the `rapier` feature)",
    ))
}
