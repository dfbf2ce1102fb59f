//! Running a scene: every variant simulated on its engine, each sample streamed into a
//! [`RunSink`] as it is produced. A run that diverges, or whose controller refuses a state,
//! ends with a [`RunError::Fault`] naming the scene, the variant, the time and what failed.

use super::{Engine, LoadedScene, VariantSpec};
#[cfg(feature = "rapier")]
use crate::control::ScheduledStiffness;
use crate::control::{ControlError, Controller};
use crate::engine::Sample;
use crate::engine::reference::ReferenceSimulator;
use crate::report::{OutputError, OutputWriter, Recorder, RunFeatures, RunInfo, RunSink, SceneRun, Summary, SummaryBuilder, VariantInfo};
use crate::text::{Escaped, path as shown};
use std::path::{Path, PathBuf};

/// Why a run failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RunError {
    /// The run diverged or the controller refused a state.
    #[error("{}: scene '{scene}', variant '{variant}', t = {t} s: {}", shown(file), Escaped(what))]
    Fault {
        /// The scene file.
        file: PathBuf,
        /// The scene's name.
        scene: String,
        /// The variant that failed.
        variant: String,
        /// Simulated time of the failure \[s\].
        t: f64,
        /// What failed (`diverged: ...`, `the controller failed: ...`).
        what: String,
    },
    /// The engine could not be built (here: this build has no rapier engine).
    #[error("{}: variant '{variant}': {}", shown(file), Escaped(reason))]
    Engine {
        /// The scene file.
        file: PathBuf,
        /// The variant.
        variant: String,
        /// Why.
        reason: String,
    },
    /// The controller of a variant refused its parameters or the initial state.
    #[error("{}: variant '{variant}': {}", shown(file), Escaped(&source.to_string()))]
    Controller {
        /// The scene file.
        file: PathBuf,
        /// The variant.
        variant: String,
        /// The parameter or state the controller refused, and why.
        #[source]
        source: crate::error::FieldError,
    },
    /// The rapier world of a variant could not be built (an obstacle or the arm refused).
    #[cfg(feature = "rapier")]
    #[error("{}: variant '{variant}': {}", shown(file), Escaped(&source.to_string()))]
    Spawn {
        /// The scene file.
        file: PathBuf,
        /// The variant.
        variant: String,
        /// Why the world could not be built.
        #[source]
        source: crate::engine::rapier::SpawnError,
    },
    /// The scene (a [`LoadedScene`] changed in code) is not one its checks would pass: no
    /// variant, a variant name that is not a file name or is used twice, periods out of range.
    #[error("{}: {}", shown(file), Escaped(&source.to_string()))]
    Scene {
        /// The scene file.
        file: PathBuf,
        /// The field and why.
        #[source]
        source: crate::error::FieldError,
    },
    /// The outputs could not be written.
    #[error("{0}")]
    Output(#[from] OutputError),
}

/// What a run relies on of a [`LoadedScene`] that its public fields could have changed since
/// its checks: 1 to [`crate::limits::MAX_VARIANTS`] variants with distinct names that are file
/// names, and 1 to [`crate::limits::MAX_STEPS`] periods.
fn check_runnable(scene: &LoadedScene) -> Result<(), RunError> {
    use crate::error::FieldError;
    use crate::limits::{MAX_STEPS, MAX_VARIANTS};
    let refuse = |source: FieldError| RunError::Scene {
        file: scene.path.clone(),
        source,
    };
    let n = scene.variants.len();
    if !(1..=MAX_VARIANTS).contains(&n) {
        return Err(refuse(FieldError::new(
            "variants",
            format!("{n} variants; give 1 to {MAX_VARIANTS}"),
        )));
    }
    for (i, v) in scene.variants.iter().enumerate() {
        super::validate::check_variant_name(&format!("variants[{i}].name"), &v.name).map_err(refuse)?;
        if scene.variants[..i].iter().any(|w| w.name == v.name) {
            let reason = format!("'{}' is the name of an earlier variant", v.name);
            return Err(refuse(FieldError::new(format!("variants[{i}].name"), reason)));
        }
    }
    if !(1..=MAX_STEPS as usize).contains(&scene.steps) {
        return Err(refuse(FieldError::new(
            "steps",
            format!("{} periods; give 1 to {MAX_STEPS}", scene.steps),
        )));
    }
    super::validate::check_resolved(scene).map_err(refuse)
}

/// What every variant of this scene's run shares.
pub fn run_info(scene: &LoadedScene) -> RunInfo {
    let samples = match scene.scene.engine {
        Engine::Reference => scene.steps.saturating_add(1),
        Engine::Rapier(_) | Engine::Mujoco(_) => scene.steps,
    };
    RunInfo {
        scene: scene.scene.name.clone(),
        figure: scene.scene.figure,
        joint_names: scene.model.joints().iter().map(|j| j.name.clone()).collect(),
        features: RunFeatures {
            rotations: scene.variants.iter().any(|v| v.params.primary.has_rotation()),
            moving_targets: scene.variants.iter().any(|v| v.params.has_moving_targets()),
            limits: scene.variants.iter().any(|v| v.params.limits.any()),
            observer: scene.variants.iter().any(|v| v.params.observer_gain.is_some()),
            humans: scene.scene.engine.world().is_some_and(|w| !w.humans.is_empty()),
            levels: scene
                .variants
                .iter()
                .map(|v| 2 + v.params.levels.len())
                .max()
                .filter(|&r| r > 2)
                .unwrap_or(0),
        },
        samples,
        replay: Some(crate::report::replay::ReplayScene {
            model: scene.model.clone(),
            base: scene.scene.engine.world().map_or([0.0; 3], |r| r.arm.base),
            obstacles: scene.scene.engine.world().map_or_else(Vec::new, |r| r.obstacles.clone()),
            duration: scene.steps as f64 * scene.scene.dt,
            people: scene
                .scene
                .engine
                .world()
                .map_or_else(Vec::new, |w| w.humans.iter().map(|h| h.shape.bounding_radius()).collect()),
        }),
    }
}

/// Runs every variant into `sink`; returns the summaries. On a fault the sink has the samples
/// up to it.
pub fn run(scene: &LoadedScene, sink: &mut dyn RunSink) -> Result<Vec<Summary>, RunError> {
    check_runnable(scene)?;
    let mut summaries = Vec::with_capacity(scene.variants.len());
    for v in &scene.variants {
        let info = VariantInfo {
            name: v.name.clone(),
            label: v.label.clone(),
        };
        sink.begin_variant(&info).map_err(|e| output_error(scene, e))?;
        let tank = &v.params.tank;
        let mut summary = SummaryBuilder::new(&v.name, &v.label, tank.enabled, tank.s_min + tank.band)
            .with_features(v.params.limits.any(), v.params.observer_gain)
            .with_people(people_of(scene), link_names(&scene.model));
        let started = std::time::Instant::now();
        let limited = match scene.scene.engine {
            Engine::Reference => run_reference(scene, v, sink, &mut summary)?,
            Engine::Rapier(_) => run_rapier(scene, v, sink, &mut summary)?,
            Engine::Mujoco(_) => run_mujoco(scene, v, sink, &mut summary)?,
        };
        let s = summary.finish(scene.steps, started.elapsed().as_secs_f64(), limited);
        sink.end_variant(&s).map_err(|e| output_error(scene, e))?;
        summaries.push(s);
    }
    Ok(summaries)
}

/// Each body's name: its first frame's (the URDF link's).
fn link_names(model: &crate::model::RobotModel) -> Vec<String> {
    (0..model.nq())
        .map(|b| {
            model
                .frames()
                .iter()
                .find(|f| f.body == Some(b))
                .map_or_else(|| format!("body {b}"), |f| f.name.clone())
        })
        .collect()
}

/// The scene's people: name and body region.
fn people_of(scene: &LoadedScene) -> Vec<(String, crate::control::BodyRegion)> {
    scene
        .scene
        .engine
        .world()
        .map_or_else(Vec::new, |w| w.humans.iter().map(|h| (h.name.clone(), h.region.clone())).collect())
}

/// Runs every variant in memory (tests, claims, short runs).
pub fn simulate(scene: &LoadedScene) -> Result<SceneRun, RunError> {
    let mut rec = Recorder::new(run_info(scene));
    run(scene, &mut rec)?;
    Ok(rec.run)
}

/// Runs every variant and writes `out/<scene>/` (CSV per variant, `summary.json`, the figure);
/// with `keep_partial`, a faulted run still writes what it had, marked `PARTIAL`, before
/// returning the fault. Returns the folder and the summaries.
pub fn run_to_folder(scene: &LoadedScene, out: &Path, keep_partial: bool) -> Result<(PathBuf, Vec<Summary>), RunError> {
    run_to_folder_with_progress(scene, out, keep_partial, &mut |_| {})
}

/// A sink that counts the samples it forwards (for a progress display).
struct Counting<'a> {
    inner: &'a mut OutputWriter,
    done: u64,
    progress: &'a mut dyn FnMut(u64),
}

impl RunSink for Counting<'_> {
    fn begin_variant(&mut self, variant: &VariantInfo) -> std::io::Result<()> {
        self.inner.begin_variant(variant)
    }
    fn sample(&mut self, s: &crate::engine::Sample) -> std::io::Result<()> {
        self.done += 1;
        if self.done.is_multiple_of(1024) {
            (self.progress)(self.done);
        }
        self.inner.sample(s)
    }
    fn end_variant(&mut self, summary: &Summary) -> std::io::Result<()> {
        self.inner.end_variant(summary)
    }
}

/// [`run_to_folder`], calling `progress` with the number of samples written so far (every 1024
/// samples; the total is the scene's periods times its variants).
pub fn run_to_folder_with_progress(
    scene: &LoadedScene,
    out: &Path,
    keep_partial: bool,
    progress: &mut dyn FnMut(u64),
) -> Result<(PathBuf, Vec<Summary>), RunError> {
    check_runnable(scene)?;
    let mut writer = OutputWriter::new(run_info(scene), out)?;
    let result = run(
        scene,
        &mut Counting {
            inner: &mut writer,
            done: 0,
            progress,
        },
    );
    match result {
        Ok(summaries) => Ok((writer.finish(None)?, summaries)),
        Err(fault @ RunError::Fault { .. }) if keep_partial => {
            writer.finish(Some(&fault.to_string()))?;
            Err(fault)
        }
        Err(e) => Err(e),
    }
}

fn output_error(scene: &LoadedScene, e: std::io::Error) -> RunError {
    RunError::Output(OutputError {
        path: scene.path.clone(),
        reason: e.to_string(),
    })
}

fn fault(scene: &LoadedScene, v: &VariantSpec, t: f64, what: String) -> RunError {
    RunError::Fault {
        file: scene.path.clone(),
        scene: scene.scene.name.clone(),
        variant: v.name.clone(),
        t,
        what,
    }
}

/// What a controller error during a run means: a state that is no longer finite or in range
/// is the engine's divergence, not bad input.
fn describe(e: &ControlError) -> String {
    match e {
        ControlError::NotFinite { .. } | ControlError::OutOfRange { .. } | ControlError::NonFinite { .. } => {
            format!("diverged: {e}")
        }
        _ => format!("the controller failed: {e}"),
    }
}

fn feed(scene: &LoadedScene, v: &VariantSpec, sink: &mut dyn RunSink, summary: &mut SummaryBuilder, s: &Sample) -> Result<(), RunError> {
    if let Some(what) = s.first_non_finite() {
        return Err(fault(scene, v, s.t(), format!("diverged: {what}")));
    }
    summary.push(s);
    sink.sample(s).map_err(|e| output_error(scene, e))
}

/// The reference engine: `steps` RK4 steps and the final state; returns the limited steps.
fn run_reference(scene: &LoadedScene, v: &VariantSpec, sink: &mut dyn RunSink, summary: &mut SummaryBuilder) -> Result<usize, RunError> {
    let controller = Controller::new(scene.model.clone(), v.params.clone(), &scene.q0).map_err(|source| RunError::Controller {
        file: scene.path.clone(),
        variant: v.name.clone(),
        source,
    })?;
    let mut sim = ReferenceSimulator::new(controller, &scene.q0, &scene.qd0).map_err(|e| fault(scene, v, 0.0, describe(&e)))?;
    let dt = scene.scene.dt;
    for _ in 0..scene.steps {
        let t = sim.t();
        let s = sim.step(dt).map_err(|e| fault(scene, v, t, describe(&e)))?;
        feed(scene, v, sink, summary, s)?;
    }
    let t = sim.t();
    let s = sim.observe().map_err(|e| fault(scene, v, t, describe(&e)))?;
    feed(scene, v, sink, summary, s)?;
    Ok(sim.limited_steps)
}

#[cfg(feature = "rapier")]
fn run_rapier(scene: &LoadedScene, v: &VariantSpec, sink: &mut dyn RunSink, summary: &mut SummaryBuilder) -> Result<usize, RunError> {
    let mut sim = rapier_sim(scene, &v.params).map_err(|source| RunError::Spawn {
        file: scene.path.clone(),
        variant: v.name.clone(),
        source,
    })?;
    let mut next = 0;
    let dt = scene.scene.dt;
    for _ in 0..scene.steps {
        while let Some(c) = ScheduledStiffness::next_due(&scene.stiffness_commands, &mut next, sim.t(), 0.5 * dt) {
            sim.set_stiffness(0, c.level, c.command.clone())
                .map_err(|e| fault(scene, v, sim.t(), describe(&e)))?;
        }
        sim.step();
        let arm = &sim.arms()[0];
        let s = &arm.sample;
        if s.q.iter().chain(s.qd.iter()).any(|x| !x.is_finite()) {
            return Err(fault(
                scene,
                v,
                s.t(),
                format!("diverged: {}", s.first_non_finite().unwrap_or_default()),
            ));
        }
        // A detected collision is not a failure: the arm is under its collision reaction.
        if let Some(f) = arm.fault.as_ref().filter(|f| !matches!(f.error, ControlError::Collision { .. })) {
            return Err(fault(scene, v, f.t, describe(&f.error)));
        }
        feed(scene, v, sink, summary, s)?;
    }
    Ok(0)
}

#[cfg(not(feature = "rapier"))]
fn run_rapier(scene: &LoadedScene, v: &VariantSpec, _sink: &mut dyn RunSink, _summary: &mut SummaryBuilder) -> Result<usize, RunError> {
    Err(RunError::Engine {
        file: scene.path.clone(),
        variant: v.name.clone(),
        reason: "this build has no rapier engine (built without the `rapier` feature)".into(),
    })
}

#[cfg(feature = "mujoco")]
fn run_mujoco(scene: &LoadedScene, v: &VariantSpec, sink: &mut dyn RunSink, summary: &mut SummaryBuilder) -> Result<usize, RunError> {
    let mut sim = mujoco_sim(scene, &v.params).map_err(|e| RunError::Engine {
        file: scene.path.clone(),
        variant: v.name.clone(),
        reason: e.to_string(),
    })?;
    let mut next = 0;
    let dt = scene.scene.dt;
    for _ in 0..scene.steps {
        while let Some(c) = ScheduledStiffness::next_due(&scene.stiffness_commands, &mut next, sim.t(), 0.5 * dt) {
            sim.set_stiffness(c.level, c.command.clone())
                .map_err(|e| fault(scene, v, sim.t(), describe(&e)))?;
        }
        sim.step();
        if let Some(what) = sim.diverged() {
            return Err(fault(scene, v, sim.sample().t(), format!("diverged: {what}")));
        }
        if let Some(f) = sim.fault().filter(|f| !matches!(f.error, ControlError::Collision { .. })) {
            return Err(fault(scene, v, f.t, describe(&f.error)));
        }
        feed(scene, v, sink, summary, sim.sample())?;
    }
    Ok(0)
}

#[cfg(not(feature = "mujoco"))]
fn run_mujoco(scene: &LoadedScene, v: &VariantSpec, _sink: &mut dyn RunSink, _summary: &mut SummaryBuilder) -> Result<usize, RunError> {
    Err(RunError::Engine {
        file: scene.path.clone(),
        variant: v.name.clone(),
        reason: "this build has no MuJoCo engine: run `bash scripts/install-mujoco.sh`, then build with `--features mujoco`".into(),
    })
}

/// The MuJoCo world of a scene: its obstacles and its arm with `params` and the scene's pushes;
/// refused for a world MuJoCo cannot hold ([`Engine::check_plant`]: people).
#[cfg(feature = "mujoco")]
pub fn mujoco_sim(
    scene: &LoadedScene,
    params: &crate::control::ControllerParams,
) -> Result<crate::engine::mujoco::MujocoSim, crate::engine::mujoco::MujocoError> {
    use crate::engine::mujoco::*;
    let Engine::Mujoco(settings) = &scene.scene.engine else {
        return Err(crate::error::FieldError::new("engine", "not a MuJoCo scene").into());
    };
    // A LoadedScene's fields may have changed since its check: the plant's check again.
    scene.scene.engine.check_plant().map_err(|e| e.within("engine"))?;
    let w = &settings.world;
    MujocoSim::new(MujocoSpec {
        arm: arm_spec(scene, w, params),
        obstacles: w.obstacles.clone(),
        timing: timing(scene, w),
        integrator: settings.integrator,
        solver_iterations: w.solver_iterations,
    })
}

/// The rapier world of a scene: its obstacles and its arm with `params` and the scene's pushes.
#[cfg(feature = "rapier")]
pub fn rapier_sim(
    scene: &LoadedScene,
    params: &crate::control::ControllerParams,
) -> Result<crate::engine::rapier::RapierSim, crate::engine::rapier::SpawnError> {
    use crate::engine::rapier::*;
    let Engine::Rapier(settings) = &scene.scene.engine else {
        return Err(SpawnError::Params(crate::error::FieldError::new(
            "engine",
            "not a rapier scene (move it with LoadedScene::on_engine first)",
        )));
    };
    let mut sim = RapierSim::new(scene.model.gravity(), timing(scene, settings), settings.solver_iterations)?;
    for o in &settings.obstacles {
        sim.add_obstacle(o.clone())?;
    }
    for h in &settings.humans {
        sim.add_human(h.clone())?;
    }
    sim.add_arm(arm_spec(scene, settings, params))?;
    Ok(sim)
}

/// The arm of a sampled plant's scene with `params`: the scene's model, initial state and
/// resolved pushes, the world's arm options and fault reaction.
#[cfg(feature = "rapier")]
fn arm_spec(scene: &LoadedScene, world: &super::RapierParams, params: &crate::control::ControllerParams) -> crate::engine::rapier::ArmSpec {
    crate::engine::rapier::ArmSpec {
        model: scene.model.clone(),
        params: params.clone(),
        q0: scene.q0.clone(),
        qd0: scene.qd0.clone(),
        options: world.arm.clone(),
        pushes: scene.pushes.clone(),
        reaction: world.fault_reaction,
    }
}

/// The control period of a scene and the world's physics substeps.
#[cfg(feature = "rapier")]
fn timing(scene: &LoadedScene, world: &super::RapierParams) -> crate::engine::rapier::Timing {
    crate::engine::rapier::Timing {
        dt: scene.scene.dt,
        substeps: world.substeps,
    }
}
