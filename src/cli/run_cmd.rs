//! `passive-impedance run SCENE --out DIR`, and the default job (the paper's experiments with
//! their claims, then the push scene).

use super::println;
use passive_impedance::paper_claims;
use passive_impedance::{LoadedScene, Scene};
use passive_impedance::{OutputWriter, RunSink, SceneRun, Summary, VariantInfo};
use passive_impedance::{run_info, run_scene_to_folder_with_progress};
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
    /// Run on another engine than the scene names: reference, rapier or mujoco (the outputs go
    /// to OUT/<scene>_<engine>/).
    #[arg(long, value_parser = parse_engine)]
    pub engine: Option<passive_impedance::EngineKind>,
}

/// An engine's name on the command line.
pub fn parse_engine(s: &str) -> Result<passive_impedance::EngineKind, String> {
    passive_impedance::EngineKind::from_name(s).ok_or_else(|| format!("'{s}' is not an engine: reference, rapier or mujoco"))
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
    let mut loaded = Scene::load(&args.scene).map_err(|e| e.to_string())?;
    if let Some(kind) = args.engine {
        loaded = loaded.on_engine(kind).map_err(|e| e.to_string())?;
    }
    let total = (run_info(&loaded).samples * loaded.variants.len()) as u64;
    let mut progress = RunProgress::new(total);
    let result = run_scene_to_folder_with_progress(&loaded, &args.out, args.keep_partial, &mut |done| progress.update(done));
    progress.finish();
    let (dir, summaries) = result.map_err(|e| e.to_string())?;
    print_summaries(&loaded, &dir, &summaries);
    Ok(summaries)
}

/// Finds a file shipped with the crate: relative to the current folder, else to the crate.
/// Progress of a run that lasts more than about a second: a bar with rate and ETA on a
/// terminal, a plain line at every tenth otherwise (standard error, so standard output keeps the
/// summaries).
struct RunProgress {
    total: u64,
    started: std::time::Instant,
    bar: Option<indicatif::ProgressBar>,
    tenths: u64,
}

impl RunProgress {
    fn new(total: u64) -> Self {
        Self {
            total: total.max(1),
            started: std::time::Instant::now(),
            bar: None,
            tenths: 0,
        }
    }

    fn update(&mut self, done: u64) {
        if self.started.elapsed().as_secs_f64() < 1.0 {
            return;
        }
        use std::io::IsTerminal;
        if std::io::stderr().is_terminal() {
            let total = self.total;
            let bar = self.bar.get_or_insert_with(|| {
                let b = indicatif::ProgressBar::new(total);
                if let Ok(style) = indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} periods, {per_sec}, ETA {eta}") {
                    b.set_style(style);
                }
                b
            });
            bar.set_position(done);
        } else {
            let tenth = done * 10 / self.total;
            if tenth > self.tenths {
                self.tenths = tenth;
                let s = self.started.elapsed().as_secs_f64();
                let eta = s * (self.total - done.min(self.total)) as f64 / done as f64;
                eprintln!("run: {}0 % of {} periods, {s:.0} s, ETA {eta:.0} s", tenth, self.total);
            }
        }
    }

    fn finish(&mut self) {
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
        }
    }
}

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
        engine: None,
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
