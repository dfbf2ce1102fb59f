//! Resident memory of a long run: push.ron stretched to 600 s (three variants of 600,000
//! control periods each, every row written to CSV), run and written the way `passive-impedance
//! run` does it, then the process's peak resident set size (VmHWM, Linux) is printed.
//!
//!     cargo run --release --example memory_long_run [-- SECONDS]
//!
//! The CSVs (about 1.5 GB for 600 s) go to a temporary folder that is removed at the end.

use passive_impedance::prelude::*;

fn peak_rss_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let seconds: f64 = std::env::args().nth(1).map(|s| s.parse()).transpose()?.unwrap_or(600.0);
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/push.ron");
    let text = std::fs::read_to_string(&path)?.replace("duration: 6.0,", &format!("duration: {seconds:.1},"));
    let scene = Scene::load_str(&text, &path)?;
    let out = tempfile::tempdir()?;
    let started = std::time::Instant::now();
    let (dir, summaries) = run_scene_to_folder(&scene, out.path(), false)?;
    let wall = started.elapsed().as_secs_f64();
    let bytes: u64 = std::fs::read_dir(&dir)?
        .filter_map(|e| e.ok()?.metadata().ok())
        .map(|m| m.len())
        .sum();
    for s in &summaries {
        println!(
            "{:<10} {} periods, energy made over any interval {:.2e} J, unpaid {:.1e} J",
            s.variant, s.steps, s.max_residual_window, s.unpaid_energy
        );
    }
    println!(
        "push.ron for {seconds} s: {} variants in {wall:.1} s wall, {:.0} MB written, peak resident memory {} MB",
        summaries.len(),
        bytes as f64 / 1e6,
        peak_rss_kib().map_or("unknown".into(), |k| format!("{:.1}", k as f64 / 1024.0))
    );
    Ok(())
}
