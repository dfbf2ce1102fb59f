//! The `passive-impedance` command line: inspect a robot model, run scenes and campaigns.
//!
//! Every error is one line on standard error and the exit status is 1; nothing is written
//! outside `--out`, and a failed or interrupted run leaves nothing half-written in it.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod cli;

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
    Model(cli::model_cmd::ModelArgs),
    /// Run a scene: a CSV log per variant, summary.json and a figure in OUT/<scene name>/.
    Run(cli::run_cmd::RunArgs),
    /// Run a scene on several engines and compare them: OUT/<scene>_compare/ (a table and an
    /// overlay figure).
    Compare(cli::compare_cmd::CompareArgs),
    /// Run a campaign of randomized cases (cases.csv, summary.json, a figure), or merge shards.
    Sweep(cli::sweep_cmd::SweepArgs),
}

fn main() -> ExitCode {
    // Interrupted (Ctrl-C, SIGTERM, SIGHUP): remove the unfinished outputs, then exit like a
    // program killed by SIGINT.
    let _ = ctrlc::set_handler(|| {
        passive_impedance::remove_unfinished();
        eprintln!("passive-impedance: interrupted; unfinished outputs removed");
        std::process::exit(130);
    });
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => e.exit(),
        Err(e) => {
            // clap's message without its usage block and tips: one line, like every error.
            let text = e.to_string();
            let message: Vec<&str> = text.lines().take_while(|l| !l.trim().is_empty()).map(str::trim).collect();
            cli::eprint_line(&format!("{} (see --help)", message.join(" ").trim_start_matches("error: ")));
            return ExitCode::FAILURE;
        }
    };
    let result = match cli.command {
        Some(Command::Model(args)) => cli::model_cmd::run(&args),
        Some(Command::Run(args)) => cli::run_cmd::run(&args).map(|_| ()),
        Some(Command::Sweep(args)) => cli::sweep_cmd::run_sweep(&args),
        Some(Command::Compare(args)) => cli::compare_cmd::run(&args),
        None => cli::run_cmd::default_job(),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            cli::eprint_line(&e);
            ExitCode::FAILURE
        }
    }
}
