//! Running a scene: every variant simulated in memory, then the logs (CSV), the summary (JSON)
//! and the figures (PNG) written through a staging folder, so that a failed run leaves nothing
//! half-written in the output folder.

use super::{Engine, FigureKind, LoadedScene};
use crate::control::{ControlError, Controller, Diagnostics};
use crate::sim::ReferenceSimulator;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// One logged step.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub t: f64,
    pub primary_error: f64,
    pub null_error: f64,
    pub deviation: f64,
    pub tank_energy: f64,
    pub kinetic_energy: f64,
    pub primary_spring_energy: f64,
    pub null_spring_energy: f64,
    pub total_energy: f64,
    pub primary_stiffness: f64,
    pub primary_stiffness_desired: f64,
    pub null_stiffness: f64,
    pub null_stiffness_desired: f64,
    pub sigma: f64,
    pub gamma: f64,
    pub alpha: f64,
    /// Port work done on the arm by pushes and by contacts since t = 0 [J].
    pub external_work_push: f64,
    pub external_work_contact: f64,
    /// S_o(t) − S_o(0) − W_ext(t) [J].
    pub energy_residual: f64,
    /// The engine's part of it (rapier only; see `ecs::EnergyLedger::engine_residual`) [J].
    pub engine_residual: f64,
    pub push_force: [f64; 3],
    pub contact_force: [f64; 3],
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    pub tau: Vec<f64>,
}

impl Row {
    fn from(d: &Diagnostics, q: &[f64], qd: &[f64]) -> Self {
        Row {
            t: d.t,
            primary_error: d.primary_error,
            null_error: d.null_error,
            deviation: d.deviation,
            tank_energy: d.tank_energy,
            kinetic_energy: d.kinetic_energy,
            primary_spring_energy: d.primary_spring_energy,
            null_spring_energy: d.null_spring_energy,
            total_energy: d.total_energy,
            primary_stiffness: d.primary_stiffness,
            primary_stiffness_desired: d.primary_stiffness_desired,
            null_stiffness: d.null_stiffness,
            null_stiffness_desired: d.null_stiffness_desired,
            sigma: d.sigma,
            gamma: d.gamma,
            alpha: d.alpha,
            external_work_push: 0.0,
            external_work_contact: 0.0,
            energy_residual: 0.0,
            engine_residual: 0.0,
            push_force: [0.0; 3],
            contact_force: [0.0; 3],
            q: q.to_vec(),
            qd: qd.to_vec(),
            tau: d.torque.as_slice().to_vec(),
        }
    }

    fn finite(&self) -> bool {
        [
            self.total_energy,
            self.primary_error,
            self.null_error,
            self.deviation,
            self.tank_energy,
        ]
        .iter()
        .all(|x| x.is_finite())
            && self.q.iter().chain(&self.qd).chain(&self.tau).all(|x| x.is_finite())
    }
}

/// Figures of one variant's run.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    pub variant: String,
    pub label: String,
    pub steps: usize,
    pub wall_seconds: f64,
    pub final_primary_error: f64,
    pub final_null_error: f64,
    pub final_deviation: f64,
    pub max_deviation: f64,
    pub tank_enabled: bool,
    pub min_tank_energy: f64,
    pub max_tank_energy: f64,
    /// First time the tank is below S_min + band (where the valves close), if ever.
    pub tank_empty_at: Option<f64>,
    /// max_k S_o(t_{k+1}) − S_o(t_k).
    pub max_total_energy_step_increase: f64,
    /// max_t S_o(t) − min_{s ≤ t} S_o(s): how far S_o climbs back up.
    pub max_total_energy_rise: f64,
    /// max_t |K(t) − K_des(t)| of each level.
    pub max_primary_stiffness_departure: f64,
    pub max_null_stiffness_departure: f64,
    /// Steps in which the tank flows were scaled to keep the tank in range (reference engine).
    pub limited_steps: usize,
    /// max_t S_o(t) − S_o(0) − W_ext(t) [J].
    pub max_energy_residual: f64,
    pub final_external_work_push: f64,
    pub final_external_work_contact: f64,
    pub max_push_force: f64,
    pub max_contact_force: f64,
    /// Largest energy made over any interval: max over s ≤ t of residual(t) − residual(s), of
    /// the whole residual, of the engine's part and of the controller's part [J]. Passivity
    /// holds from any start time, so these are the measures to hold against zero.
    pub max_residual_window: f64,
    pub max_engine_residual_window: f64,
    pub max_controller_residual_window: f64,
}

/// max over s ≤ t of x(t) − x(s).
pub fn max_rise(xs: impl IntoIterator<Item = f64>) -> f64 {
    let mut lo = f64::INFINITY;
    let mut best = 0.0f64;
    for x in xs {
        lo = lo.min(x);
        best = best.max(x - lo);
    }
    best
}

/// The log of one variant.
#[derive(Clone, Debug)]
pub struct VariantLog {
    pub name: String,
    pub label: String,
    pub rows: Vec<Row>,
    pub summary: Summary,
}

/// All variants of a scene.
#[derive(Clone, Debug)]
pub struct SceneRun {
    pub scene: String,
    pub figure: FigureKind,
    pub joint_names: Vec<String>,
    pub logs: Vec<VariantLog>,
}

impl SceneRun {
    pub fn variant(&self, name: &str) -> Option<&VariantLog> {
        self.logs.iter().find(|l| l.name == name)
    }
}

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("variant '{variant}' at t = {t} s: {source}")]
    Control { variant: String, t: f64, source: ControlError },
    #[error("variant '{variant}': {source}")]
    Spawn { variant: String, source: crate::ecs::SpawnError },
    #[error("variant '{variant}': {source}")]
    Param {
        variant: String,
        source: crate::control::ParamError,
    },
    #[error("variant '{variant}': the state is no longer finite at t = {t} s (diverged; try a smaller dt)")]
    Diverged { variant: String, t: f64 },
    #[error("{path}: {reason}")]
    Output { path: PathBuf, reason: String },
}

/// Simulates every variant of the scene.
pub fn simulate(scene: &LoadedScene) -> Result<SceneRun, RunError> {
    let mut logs = Vec::new();
    for (name, label, params) in &scene.variants {
        let enabled = params.tank.enabled;
        let empty_level = params.tank.s_min + params.tank.band;
        let err = |t: f64| {
            move |source| RunError::Control {
                variant: name.clone(),
                t,
                source,
            }
        };
        let steps = (scene.scene.duration / scene.scene.dt).round() as usize;
        let dt = scene.scene.dt;
        let started = std::time::Instant::now();
        let mut rows = Vec::with_capacity(steps + 1);
        let limited;
        match scene.scene.engine {
            Engine::Reference => {
                let controller = Controller::new(scene.model.clone(), params.clone(), &scene.q0).map_err(|source| RunError::Param {
                    variant: name.clone(),
                    source,
                })?;
                let mut sim = ReferenceSimulator::new(controller, &scene.q0, &scene.qd0).map_err(err(0.0))?;
                for _ in 0..steps {
                    let (q, qd) = (sim.q.as_slice().to_vec(), sim.qd.as_slice().to_vec());
                    let t = sim.t;
                    let d = sim.step(dt).map_err(err(t))?;
                    let row = Row::from(d, &q, &qd);
                    if !row.finite() {
                        return Err(RunError::Diverged { variant: name.clone(), t });
                    }
                    rows.push(row);
                }
                let t = sim.t;
                let (q, qd) = (sim.q.as_slice().to_vec(), sim.qd.as_slice().to_vec());
                let d = sim.observe().map_err(err(t))?;
                let row = Row::from(d, &q, &qd);
                if !row.finite() {
                    return Err(RunError::Diverged { variant: name.clone(), t });
                }
                rows.push(row);
                limited = sim.limited_steps;
                // No external work on the reference plant: the residual is S_o(t) − S_o(0).
                let s0 = rows[0].total_energy;
                for r in &mut rows {
                    r.energy_residual = r.total_energy - s0;
                }
            }
            Engine::Rapier(_) => {
                rows = run_rapier(scene, params, steps, name)?;
                limited = 0;
            }
        }
        let wall = started.elapsed().as_secs_f64();
        let summary = summarize(name, label, &rows, enabled, empty_level, steps, wall, limited);
        logs.push(VariantLog {
            name: name.clone(),
            label: label.clone(),
            rows,
            summary,
        });
    }
    Ok(SceneRun {
        scene: scene.scene.name.clone(),
        figure: scene.scene.figure,
        joint_names: scene.model.joints().iter().map(|j| j.name.clone()).collect(),
        logs,
    })
}

/// A bevy_ecs world for a rapier scene: the resources, the scene's obstacles, and one arm with
/// `params` and the scene's pushes at each of `bases` (the scene's own base if empty); with a
/// schedule of the systems and the arm entities. Run the schedule once per control period.
pub fn rapier_world(
    scene: &LoadedScene,
    params: &crate::control::ControllerParams,
    bases: &[[f64; 3]],
    log: bool,
) -> Result<(bevy_ecs::world::World, bevy_ecs::schedule::Schedule, Vec<bevy_ecs::entity::Entity>), crate::ecs::SpawnError> {
    use crate::ecs::*;
    let Engine::Rapier(settings) = &scene.scene.engine else {
        return Err(SpawnError::NoWorld);
    };
    let mut world = bevy_ecs::world::World::new();
    let timing = ControlTiming {
        dt: scene.scene.dt,
        substeps: settings.substeps,
    };
    insert_resources(&mut world, scene.model.gravity(), timing, settings.solver_iterations);
    for o in &settings.obstacles {
        add_obstacle(&mut world, o);
    }
    let own = [settings.arm.base];
    let mut entities = Vec::new();
    for base in if bases.is_empty() { &own[..] } else { bases } {
        let spawn = ArmSpawn {
            model: scene.model.clone(),
            params: params.clone(),
            q0: scene.q0.clone(),
            qd0: scene.qd0.clone(),
            options: crate::plant::ArmOptions {
                base: *base,
                ..settings.arm.clone()
            },
            pushes: scene.pushes.clone(),
            log,
        };
        entities.push(spawn_arm(&mut world, spawn)?);
    }
    let mut schedule = bevy_ecs::schedule::Schedule::default();
    add_systems(&mut schedule);
    Ok((world, schedule, entities))
}

/// Runs one variant on the rapier plant through the ECS systems (bare `World` + `Schedule`).
fn run_rapier(scene: &LoadedScene, params: &crate::control::ControllerParams, steps: usize, name: &str) -> Result<Vec<Row>, RunError> {
    use crate::ecs::ArmLog;
    let (mut world, mut schedule, entities) = rapier_world(scene, params, &[], true).map_err(|source| RunError::Spawn {
        variant: name.into(),
        source,
    })?;
    let entity = entities[0];
    for _ in 0..steps {
        schedule.run(&mut world);
        let log = world.get::<ArmLog>(entity).expect("the arm logs");
        let (d, l, q, qd) = log.rows.last().expect("one row per period");
        let finite = d.total_energy.is_finite() && q.iter().chain(qd).all(|x| x.is_finite()) && l.energy_residual.is_finite();
        if !finite {
            return Err(RunError::Diverged {
                variant: name.into(),
                t: l.t,
            });
        }
    }
    let log = world.get::<ArmLog>(entity).expect("the arm logs");
    Ok(log
        .rows
        .iter()
        .map(|(d, l, q, qd)| {
            let mut r = Row::from(d, q, qd);
            r.external_work_push = l.external_work_push;
            r.external_work_contact = l.external_work_contact;
            r.energy_residual = l.energy_residual;
            r.engine_residual = l.engine_residual;
            r.push_force = [l.push_force.x, l.push_force.y, l.push_force.z];
            r.contact_force = [l.contact_force.x, l.contact_force.y, l.contact_force.z];
            r
        })
        .collect())
}

#[allow(clippy::too_many_arguments)]
fn summarize(name: &str, label: &str, rows: &[Row], enabled: bool, empty_level: f64, steps: usize, wall: f64, limited: usize) -> Summary {
    let last = rows.last().expect("at least the initial row");
    let mut s = Summary {
        variant: name.into(),
        label: label.into(),
        steps,
        wall_seconds: wall,
        final_primary_error: last.primary_error,
        final_null_error: last.null_error,
        final_deviation: last.deviation,
        max_deviation: 0.0,
        tank_enabled: enabled,
        min_tank_energy: f64::INFINITY,
        max_tank_energy: f64::NEG_INFINITY,
        tank_empty_at: None,
        max_total_energy_step_increase: f64::NEG_INFINITY,
        max_total_energy_rise: max_rise(rows.iter().map(|r| r.total_energy)),
        max_primary_stiffness_departure: 0.0,
        max_null_stiffness_departure: 0.0,
        limited_steps: limited,
        max_energy_residual: f64::NEG_INFINITY,
        final_external_work_push: last.external_work_push,
        final_external_work_contact: last.external_work_contact,
        max_push_force: 0.0,
        max_contact_force: 0.0,
        max_residual_window: max_rise(rows.iter().map(|r| r.energy_residual)),
        max_engine_residual_window: max_rise(rows.iter().map(|r| r.engine_residual)),
        max_controller_residual_window: max_rise(rows.iter().map(|r| r.energy_residual - r.engine_residual)),
    };
    for (k, r) in rows.iter().enumerate() {
        s.max_deviation = s.max_deviation.max(r.deviation);
        s.min_tank_energy = s.min_tank_energy.min(r.tank_energy);
        s.max_tank_energy = s.max_tank_energy.max(r.tank_energy);
        if enabled && s.tank_empty_at.is_none() && r.tank_energy < empty_level {
            s.tank_empty_at = Some(r.t);
        }
        if k > 0 {
            s.max_total_energy_step_increase = s.max_total_energy_step_increase.max(r.total_energy - rows[k - 1].total_energy);
        }
        s.max_primary_stiffness_departure = s
            .max_primary_stiffness_departure
            .max((r.primary_stiffness - r.primary_stiffness_desired).abs());
        s.max_null_stiffness_departure = s
            .max_null_stiffness_departure
            .max((r.null_stiffness - r.null_stiffness_desired).abs());
        s.max_energy_residual = s.max_energy_residual.max(r.energy_residual);
        s.max_push_force = s.max_push_force.max(nalgebra::Vector3::from(r.push_force).norm());
        s.max_contact_force = s.max_contact_force.max(nalgebra::Vector3::from(r.contact_force).norm());
    }
    s
}

/// The CSV log of one variant: the named columns, then `q_*`, `qd_*`, `tau_*` per joint.
pub fn csv(log: &VariantLog, joint_names: &[String]) -> String {
    let mut out = String::from(
        "t,primary_error,null_error,deviation,tank_energy,kinetic_energy,primary_spring_energy,null_spring_energy,total_energy,\
primary_stiffness,primary_stiffness_desired,null_stiffness,null_stiffness_desired,sigma,gamma,alpha,\
external_work_push,external_work_contact,energy_residual,engine_residual,push_force,contact_force,push_fx,push_fy,push_fz,contact_fx,contact_fy,contact_fz",
    );
    for prefix in ["q", "qd", "tau"] {
        for j in joint_names {
            out.push_str(&format!(",{prefix}_{j}"));
        }
    }
    out.push('\n');
    for r in &log.rows {
        let fixed = [
            r.t,
            r.primary_error,
            r.null_error,
            r.deviation,
            r.tank_energy,
            r.kinetic_energy,
            r.primary_spring_energy,
            r.null_spring_energy,
            r.total_energy,
            r.primary_stiffness,
            r.primary_stiffness_desired,
            r.null_stiffness,
            r.null_stiffness_desired,
            r.sigma,
            r.gamma,
            r.alpha,
            r.external_work_push,
            r.external_work_contact,
            r.energy_residual,
            r.engine_residual,
            nalgebra::Vector3::from(r.push_force).norm(),
            nalgebra::Vector3::from(r.contact_force).norm(),
            r.push_force[0],
            r.push_force[1],
            r.push_force[2],
            r.contact_force[0],
            r.contact_force[1],
            r.contact_force[2],
        ];
        let line: Vec<String> = fixed
            .iter()
            .chain(&r.q)
            .chain(&r.qd)
            .chain(&r.tau)
            .map(|x| format!("{x}"))
            .collect();
        out.push_str(&line.join(","));
        out.push('\n');
    }
    out
}

/// Writes `<out>/<scene>/`: one CSV per variant, `summary.json` and the figure, through a
/// staging folder next to it (renamed into place at the end). Returns the folder.
pub fn write_outputs(run: &SceneRun, out: &Path) -> Result<PathBuf, RunError> {
    let io = |path: &Path, e: std::io::Error| RunError::Output {
        path: path.to_path_buf(),
        reason: e.to_string(),
    };
    std::fs::create_dir_all(out).map_err(|e| io(out, e))?;
    let staging = tempfile::Builder::new()
        .prefix(".staging-")
        .tempdir_in(out)
        .map_err(|e| io(out, e))?;
    for log in &run.logs {
        let p = staging.path().join(format!("{}.csv", log.name));
        std::fs::write(&p, csv(log, &run.joint_names)).map_err(|e| io(&p, e))?;
    }
    let summaries: Vec<&Summary> = run.logs.iter().map(|l| &l.summary).collect();
    let json = serde_json::json!({ "scene": run.scene, "variants": summaries });
    let p = staging.path().join("summary.json");
    std::fs::write(&p, serde_json::to_string_pretty(&json).expect("summary serializes")).map_err(|e| io(&p, e))?;
    let fig = staging.path().join(format!("{}.png", run.scene));
    crate::plot::figure(run, &fig).map_err(|reason| RunError::Output { path: fig.clone(), reason })?;
    let dest = out.join(&run.scene);
    if dest.exists() {
        std::fs::remove_dir_all(&dest).map_err(|e| io(&dest, e))?;
    }
    let staged = staging.keep();
    std::fs::rename(&staged, &dest).map_err(|e| io(&dest, e))?;
    Ok(dest)
}
