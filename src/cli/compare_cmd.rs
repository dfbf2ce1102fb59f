//! `passive-impedance compare SCENE --engines rapier,mujoco[,reference] --out DIR`.

use super::println;
use super::run_cmd::parse_engine;
use passive_impedance::{EngineKind, Scene, compare_engines};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct CompareArgs {
    /// The scene file (RON).
    pub scene: PathBuf,
    /// The engines, comma-separated; the first is the one the others are compared with.
    #[arg(long, value_delimiter = ',', value_parser = parse_engine, default_value = "rapier,mujoco")]
    pub engines: Vec<EngineKind>,
    /// Output folder: the comparison writes OUT/<scene>_compare/ and nothing else.
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
}

pub fn run(args: &CompareArgs) -> Result<(), String> {
    let loaded = Scene::load(&args.scene).map_err(|e| e.to_string())?;
    let comparison = compare_engines(&loaded, &args.engines).map_err(|e| e.to_string())?;
    let dir = comparison.write(&loaded, &args.out).map_err(|e| e.to_string())?;
    println(&format!(
        "{} on {} engines → {}",
        comparison.scene,
        args.engines.len(),
        dir.display()
    ));
    for line in comparison.markdown().lines() {
        println(line);
    }
    Ok(())
}
