//! The subcommands of the binary, and printing that survives a closed pipe.

pub mod compare_cmd;
pub mod model_cmd;
pub mod run_cmd;
pub mod sweep_cmd;

use std::io::Write;

/// Prints one line to standard output; a closed pipe (`| head`) ends the program quietly.
pub fn println(line: &str) {
    let mut out = std::io::stdout().lock();
    if writeln!(out, "{line}").is_err() {
        std::process::exit(0);
    }
}

/// Prints an error as one line of visible text on standard error.
pub fn eprint_line(e: &str) {
    let line = passive_impedance::escape(e);
    let _ = writeln!(std::io::stderr().lock(), "{line}");
}
