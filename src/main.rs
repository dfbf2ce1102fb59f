//! The `passive-impedance` command line: inspect a robot model, run scenes.

use clap::{Parser, Subcommand};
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
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Some(Command::Model(args)) => model_cmd::run(&args),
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

/// With no arguments: the main job on the built-in defaults.
fn default_job() -> Result<(), String> {
    for (robot, tip) in [("planar_4r", None), ("robots/panda_arm.urdf", Some("panda_hand_tcp"))] {
        let args = model_cmd::ModelArgs {
            robot: robot.into(),
            tip: tip.map(String::from),
            q: None,
            qd: None,
            json: false,
        };
        model_cmd::run(&args)?;
        println!();
    }
    Ok(())
}
