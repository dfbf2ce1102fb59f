//! The `passive-impedance` command line: inspect a robot model, run scenes.

use clap::{Parser, Subcommand};
use passive_impedance::scene::{Scene, run};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

mod model_cmd;

#[derive(Parser)]
#[command(
    name = "passive-impedance",
    version,
    about = "Passivity-based hierarchical variable impedance control: models, scenes, plots"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Print a robot's chain (joints, limits, masses) and, with --json, its dynamics at a state.
    Model(model_cmd::ModelArgs),
    /// Run a scene: a CSV log per variant, summary.json and a figure in OUT/<scene name>/.
    Run {
        /// The scene file (RON).
        scene: PathBuf,
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Some(Command::Model(args)) => model_cmd::run(&args),
        Some(Command::Run { scene, out }) => run_scene(&scene, &out).map(|_| ()),
        None => default_job(),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run_scene(path: &Path, out: &Path) -> Result<run::SceneRun, String> {
    let loaded = Scene::load(path).map_err(|e| e.to_string())?;
    let result = run::simulate(&loaded).map_err(|e| format!("{}: {e}", path.display()))?;
    let dir = run::write_outputs(&result, out).map_err(|e| e.to_string())?;
    println!("{}: {} variant(s) → {}", loaded.scene.name, result.logs.len(), dir.display());
    for l in &result.logs {
        let s = &l.summary;
        println!(
            "  {:<9} final primary error {:.2e} m, null error {:.4}, tank min {:.3} J, energy made over any interval {:.2e} J, {} steps in {:.3} s",
            s.variant, s.final_primary_error, s.final_null_error, s.min_tank_energy, s.max_residual_window, s.steps, s.wall_seconds
        );
    }
    Ok(result)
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

/// With no arguments: the paper's two experiments into `out/` with the table of its claims,
/// then human-like pushes on the rapier plant (`scenes/push.ron`).
fn default_job() -> Result<(), String> {
    let out = PathBuf::from("out");
    let exp1 = run_scene(&shipped("scenes/paper_experiment_1.ron"), &out)?;
    let exp2 = run_scene(&shipped("scenes/paper_experiment_2.ron"), &out)?;
    let tank = Scene::load(shipped("scenes/paper_experiment_1.ron"))
        .map_err(|e| e.to_string())?
        .scene
        .controller
        .tank;
    let claims = passive_impedance::claims::paper_claims(&exp1, &exp2, tank.s_min, tank.s_max)?;
    println!("\nThe paper's claims, measured (RK4 reference, dt = 1 ms):");
    for c in &claims {
        println!(
            "  [{}] {:<8} {}\n                {}",
            if c.holds { "holds" } else { "FAILS" },
            c.id,
            c.statement,
            c.measured
        );
    }
    let push = run_scene(&shipped("scenes/push.ron"), &out)?;
    println!("\nHuman-like pushes on the rapier plant (scenes/push.ron), energy made over any interval:");
    for l in &push.logs {
        let s = &l.summary;
        println!(
            "  {:<10} {:.2e} J (the engine's part alone {:.2e} J, the controller's {:.2e} J); push work {:.3} J; tank in [{:.3}, {:.3}] J",
            s.variant,
            s.max_residual_window,
            s.max_engine_residual_window,
            s.max_controller_residual_window,
            s.final_external_work_push,
            s.min_tank_energy,
            s.max_tank_energy
        );
    }
    if claims.iter().all(|c| c.holds) {
        Ok(())
    } else {
        Err("some of the paper's claims do not hold".into())
    }
}
