//! One scene on several engines (`compare SCENE --engines rapier,mujoco[,reference]`): per
//! variant and engine, the errors against the first engine's, the energy made over any interval
//! and its engine/controller split, the work of pushes and contacts, the peak contact force and
//! the wall time per step; written as `compare.csv`, `compare.md` and an overlay figure.

use super::run::{RunError, simulate};
use super::{EngineKind, LoadedScene, SceneError};
use crate::report::output::{OutputError, Staging};
#[cfg(feature = "plot")]
use crate::report::{RunInfo, VariantInfo};
use crate::report::{SceneRun, VariantLog};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Why a comparison failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CompareError {
    /// The scene cannot move to an engine (the reference engine has no world).
    #[error("{0}")]
    Scene(#[from] SceneError),
    /// A run failed.
    #[error("{0}")]
    Run(#[from] RunError),
    /// Fewer than two engines, or one twice.
    #[error("compare: {reason}")]
    Engines {
        /// Why.
        reason: String,
    },
}

/// One variant on one engine.
#[derive(Clone, Debug, PartialEq)]
pub struct EngineRow {
    /// The variant.
    pub variant: String,
    /// The engine.
    pub engine: EngineKind,
    /// Control periods run.
    pub steps: usize,
    /// Primary error at the last time every engine logged \[m\].
    pub final_primary_error: f64,
    /// max_t |e₁ − e₁ of the first engine| \[m\] (0 for the first engine).
    pub primary_difference: f64,
    /// max_t |e₂ − e₂ of the first engine| \[rad\].
    pub null_difference: f64,
    /// Energy made over any interval \[J\].
    pub energy_made: f64,
    /// Its engine part: the largest rise of the engine's residual \[J\].
    pub engine_part: f64,
    /// Its controller part \[J\].
    pub controller_part: f64,
    /// Port work of the contacts on the arm over the run \[J\].
    pub contact_work: f64,
    /// Port work of the pushes on the arm \[J\].
    pub push_work: f64,
    /// Largest total contact force on the arm \[N\].
    pub peak_contact_force: f64,
    /// Wall time per control period \[µs\].
    pub wall_us_per_step: f64,
}

/// The runs of a comparison and their rows.
#[derive(Clone, Debug)]
pub struct Comparison {
    /// The scene's name.
    pub scene: String,
    /// Each engine's run, in the order asked.
    pub runs: Vec<(EngineKind, SceneRun)>,
    /// One row per variant and engine, variant by variant.
    pub rows: Vec<EngineRow>,
}

/// Runs `scene` on each of `engines` (at least two, each once) and compares them with the first.
pub fn compare(scene: &LoadedScene, engines: &[EngineKind]) -> Result<Comparison, CompareError> {
    if engines.len() < 2 {
        return Err(CompareError::Engines {
            reason: "name at least two engines (e.g. --engines rapier,mujoco)".into(),
        });
    }
    if let Some(e) = engines.iter().enumerate().find(|(i, e)| engines[..*i].contains(e)) {
        return Err(CompareError::Engines {
            reason: format!("{} is named twice", e.1.name()),
        });
    }
    let mut runs = Vec::with_capacity(engines.len());
    for &kind in engines {
        let moved = scene.clone().on_engine(kind)?;
        runs.push((kind, simulate(&moved)?));
    }
    let mut rows = Vec::new();
    for (v, first) in runs[0].1.logs.iter().enumerate() {
        for (kind, run) in &runs {
            rows.push(row(&first.name, *kind, first, &run.logs[v]));
        }
    }
    Ok(Comparison {
        scene: scene.scene.name.clone(),
        runs,
        rows,
    })
}

fn row(variant: &str, engine: EngineKind, first: &VariantLog, log: &VariantLog) -> EngineRow {
    let s = &log.summary;
    // The reference engine logs one sample more (the final state): the common times.
    let (mut e1, mut e2) = (0.0f64, 0.0f64);
    for (a, b) in first.samples.iter().zip(&log.samples) {
        e1 = e1.max((a.control.primary_error - b.control.primary_error).abs());
        e2 = e2.max((a.control.null_error - b.control.null_error).abs());
    }
    // The last time every engine logged (the reference engine adds the final state).
    let last = first.samples.len().min(log.samples.len());
    EngineRow {
        variant: variant.to_string(),
        engine,
        steps: s.steps,
        final_primary_error: last.checked_sub(1).map_or(0.0, |k| log.samples[k].control.primary_error),
        primary_difference: e1,
        null_difference: e2,
        energy_made: s.max_residual_window,
        engine_part: s.max_engine_residual_window,
        controller_part: s.max_controller_residual_window,
        contact_work: s.final_external_work_contact,
        push_work: s.final_external_work_push,
        peak_contact_force: s.max_contact_force,
        wall_us_per_step: 1e6 * s.wall_seconds / s.steps.max(1) as f64,
    }
}

const HEADER: [&str; 13] = [
    "variant",
    "engine",
    "steps",
    "final_primary_error",
    "primary_difference",
    "null_difference",
    "energy_made",
    "engine_part",
    "controller_part",
    "contact_work",
    "push_work",
    "peak_contact_force",
    "wall_us_per_step",
];

impl EngineRow {
    fn cells(&self, round: bool) -> Vec<String> {
        let f = |x: f64| if round { format!("{x:.3e}") } else { x.to_string() };
        vec![
            self.variant.clone(),
            self.engine.name().to_string(),
            self.steps.to_string(),
            f(self.final_primary_error),
            f(self.primary_difference),
            f(self.null_difference),
            f(self.energy_made),
            f(self.engine_part),
            f(self.controller_part),
            f(self.contact_work),
            f(self.push_work),
            f(self.peak_contact_force),
            if round {
                format!("{:.2}", self.wall_us_per_step)
            } else {
                self.wall_us_per_step.to_string()
            },
        ]
    }
}

impl Comparison {
    /// `compare.csv`: one row per variant and engine, full precision.
    pub fn csv(&self) -> String {
        let mut out = HEADER.join(",");
        out.push('\n');
        for r in &self.rows {
            out.push_str(&r.cells(false).join(","));
            out.push('\n');
        }
        out
    }

    /// `compare.md`: the same as a Markdown table (differences against the first engine).
    pub fn markdown(&self) -> String {
        let mut out = format!("| {} |\n|{}\n", HEADER.join(" | "), "---|".repeat(HEADER.len()));
        for r in &self.rows {
            let _ = writeln!(out, "| {} |", r.cells(true).join(" | "));
        }
        out
    }

    /// Writes `OUT/<scene>_compare/` (`compare.csv`, `compare.md` and, with the `plot` feature,
    /// `compare.png`: every variant on every engine overlaid in the scene's figure).
    pub fn write(&self, scene: &LoadedScene, out: &Path) -> Result<PathBuf, CompareError> {
        let staging = Staging::new(out, &format!("{}_compare", self.scene)).map_err(RunError::from)?;
        let dir = staging.path().to_path_buf();
        let io = |e: std::io::Error| OutputError {
            path: dir.clone(),
            reason: e.to_string(),
        };
        std::fs::write(dir.join("compare.csv"), self.csv())
            .map_err(io)
            .map_err(RunError::from)?;
        std::fs::write(dir.join("compare.md"), self.markdown())
            .map_err(io)
            .map_err(RunError::from)?;
        #[cfg(feature = "plot")]
        self.figure(scene, &dir.join("compare.png"))?;
        #[cfg(not(feature = "plot"))]
        let _ = scene;
        Ok(staging.commit().map_err(RunError::from)?)
    }

    #[cfg(feature = "plot")]
    fn figure(&self, scene: &LoadedScene, path: &Path) -> Result<(), CompareError> {
        let mut info: RunInfo = super::run::run_info(scene);
        info.scene = format!(
            "{}: {}",
            self.scene,
            self.runs.iter().map(|r| r.0.name()).collect::<Vec<_>>().join(" vs ")
        );
        info.samples = self
            .runs
            .iter()
            .flat_map(|r| r.1.logs.iter().map(|l| l.samples.len()))
            .max()
            .unwrap_or(1);
        let mut fig = crate::report::figure::FigureData::new(&info);
        for (kind, run) in &self.runs {
            for log in &run.logs {
                fig.begin_variant(&VariantInfo {
                    name: format!("{}_{}", log.name, kind.name()),
                    label: format!("{} on {}", log.label, kind.name()),
                });
                for s in &log.samples {
                    fig.sample(s);
                }
            }
        }
        fig.draw(&info, path).map_err(|e| {
            RunError::Output(OutputError {
                path: path.to_path_buf(),
                reason: e.to_string(),
            })
            .into()
        })
    }
}
