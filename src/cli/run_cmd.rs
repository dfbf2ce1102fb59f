//! `passive-impedance run SCENE --out DIR`, and the default job (the paper's experiments with
//! their claims, then the push scene).

use super::println;
use passive_impedance::paper_claims;
use passive_impedance::{OutputWriter, RunSink, SceneRun, Summary, VariantInfo};
use passive_impedance::{run_info, run_scene_to_folder as run_to_folder};
use passive_impedance::{LoadedScene, Scene};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct RunArgs {
    /// The scene file (RON).
    pub scene: PathBuf,
    /// Output folder: the run writes OUT/<scene name>/ and nothing else.
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
    /// If the run fails part-way, still write the logs up to the fault (marked PARTIAL).
    #[arg(long)]
    pub keep_partial: bool,
}

/// The one-line summary of each variant.
fn print_summaries(loaded: &LoadedScene, dir: &Path, summaries: &[Summary]) {
    println(&format!(
        "{}: {} variant(s) → {}",
        loaded.scene.name,
        summaries.len(),
        dir.display()
    ));
    for s in summaries {
        println(&format!(
            "  {:<9} final primary error {:.2e} m, null error {:.4}, tank min {:.3} J, energy made over any interval {:.2e} J, unpaid {:.1e} J, {} steps in {:.3} s",
            s.variant,
            s.final_primary_error,
            s.final_null_error,
            s.min_tank_energy,
            s.max_residual_window,
            s.unpaid_energy,
            s.steps,
            s.wall_seconds
        ));
    }
}

pub fn run(args: &RunArgs) -> Result<Vec<Summary>, String> {
    let loaded = Scene::load(&args.scene).map_err(|e| e.to_string())?;
    let (dir, summaries) = run_to_folder(&loaded, &args.out, args.keep_partial).map_err(|e| e.to_string())?;
    print_summaries(&loaded, &dir, &summaries);
    Ok(summaries)
}

/// Finds a file shipped with the crate: relative to the current folder, else to the crate.
fn shipped(rel: &str) -> PathBuf {
    let here = PathBuf::from(rel);
    if here.exists() {
        here
    } else {
        Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
    }
}

/// Writes a run to `out` and keeps it in memory too (the claims need whole curves; the paper's
/// runs are 3 s).
struct Both {
    writer: OutputWriter,
    memory: passive_impedance::Recorder,
}

impl RunSink for Both {
    fn begin_variant(&mut self, v: &VariantInfo) -> std::io::Result<()> {
        self.writer.begin_variant(v)?;
        self.memory.begin_variant(v)
    }
    fn sample(&mut self, s: &passive_impedance::Sample) -> std::io::Result<()> {
        self.writer.sample(s)?;
        self.memory.sample(s)
    }
    fn end_variant(&mut self, summary: &Summary) -> std::io::Result<()> {
        self.writer.end_variant(summary)?;
        self.memory.end_variant(summary)
    }
}

fn run_recorded(rel: &str, out: &Path) -> Result<(LoadedScene, SceneRun), String> {
    let loaded = Scene::load(shipped(rel)).map_err(|e| e.to_string())?;
    let info = run_info(&loaded);
    let mut both = Both {
        writer: OutputWriter::new(info.clone(), out).map_err(|e| e.to_string())?,
        memory: passive_impedance::Recorder::new(info),
    };
    let summaries = passive_impedance::run_scene(&loaded, &mut both).map_err(|e| e.to_string())?;
    let dir = both.writer.finish(None).map_err(|e| e.to_string())?;
    print_summaries(&loaded, &dir, &summaries);
    Ok((loaded, both.memory.run))
}

/// With no arguments: the paper's two experiments into `out/` with the table of its claims,
/// then human-like pushes on the rapier plant (`scenes/push.ron`).
pub fn default_job() -> Result<(), String> {
    let out = PathBuf::from("out");
    let (loaded, exp1) = run_recorded("scenes/paper_experiment_1.ron", &out)?;
    let (_, exp2) = run_recorded("scenes/paper_experiment_2.ron", &out)?;
    let tank = &loaded.variants[0].params.tank;
    let claims = paper_claims(&exp1, &exp2, tank.s_min, tank.s_max).map_err(|e| e.to_string())?;
    println("\nThe paper's claims, measured (RK4 reference, dt = 1 ms):");
    for c in &claims {
        println(&format!(
            "  [{}] {:<8} {}\n                {}",
            if c.holds { "holds" } else { "FAILS" },
            c.id,
            c.statement,
            c.measured
        ));
    }
    let push = run(&RunArgs {
        scene: shipped("scenes/push.ron"),
        out: out.clone(),
        keep_partial: false,
    })?;
    println("\nHuman-like pushes on the rapier plant (scenes/push.ron), energy made over any interval:");
    for s in &push {
        println(&format!(
            "  {:<10} {:.2e} J (the engine's part alone {:.2e} J, the controller's {:.2e} J, unpaid {:.1e} J); push work {:.3} J; tank in [{:.3}, {:.3}] J",
            s.variant,
            s.max_residual_window,
            s.max_engine_residual_window,
            s.max_controller_residual_window,
            s.unpaid_energy,
            s.final_external_work_push,
            s.min_tank_energy,
            s.max_tank_energy
        ));
    }
    if claims.iter().all(|c| c.holds) {
        Ok(())
    } else {
        Err("some of the paper's claims do not hold".into())
    }
}
