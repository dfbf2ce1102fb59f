//! The two empty-tank behaviours side by side on the paper's experiments (the variants whose
//! tank runs low: 1b, 2b) and on push.ron (with and without refill): `CloseValves` (the paper:
//! every valve closes over the band above S_min) against `Taper` (the stiffness valves close
//! first and smoothly over `width` J above the band, keeping the band for the projection).
//! Prints the README's table (markdown).
//!
//! `cargo run --release --example empty_tank_comparison [WIDTH_J]`

use passive_impedance::prelude::*;
use std::path::Path;

/// What the table reports of one run.
struct Row {
    rms_primary: f64,
    rms_null: f64,
    max_deviation: f64,
    departure: (f64, f64),
    tank_min: f64,
    made: f64,
    /// First time the stiffness departs from the desired by more than 0.5 N/m (N m/rad), and
    /// first time the tank is at the valves' band.
    departs_at: Option<f64>,
    empty_at: Option<f64>,
}

fn rms(xs: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = xs.fold((0.0, 0usize), |(s, n), x| (s + x * x, n + 1));
    (s / n.max(1) as f64).sqrt()
}

fn row(samples: &[Sample], band_top: f64) -> Row {
    let departs = |s: &&Sample| {
        let d = &s.control;
        (d.primary_stiffness - d.primary_stiffness_desired).abs() > 0.5 || (d.null_stiffness - d.null_stiffness_desired).abs() > 0.5
    };
    Row {
        departs_at: samples.iter().find(departs).map(|s| s.t()),
        empty_at: samples.iter().find(|s| s.control.tank_energy <= band_top).map(|s| s.t()),
        rms_primary: rms(samples.iter().map(|s| s.control.primary_error)),
        rms_null: rms(samples.iter().map(|s| s.control.null_error)),
        max_deviation: samples.iter().map(|s| s.control.deviation).fold(0.0, f64::max),
        departure: samples.iter().fold((0.0, 0.0), |(a, b), s| {
            let d = &s.control;
            (
                f64::max(a, (d.primary_stiffness - d.primary_stiffness_desired).abs()),
                f64::max(b, (d.null_stiffness - d.null_stiffness_desired).abs()),
            )
        }),
        tank_min: samples.iter().map(|s| s.control.tank_energy).fold(f64::INFINITY, f64::min),
        made: max_rise(samples.iter().map(|s| s.ledger.energy_residual)) - max_rise(samples.iter().map(|s| s.ledger.engine_residual)),
    }
}

fn at(t: Option<f64>) -> String {
    t.map_or("never".into(), |t| format!("{t:.3}"))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let width: f64 = std::env::args().nth(1).map(|w| w.parse()).transpose()?.unwrap_or(2.0);
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    println!(
        "| scene / variant | behaviour | RMS primary error [m] | RMS null error [rad] | max ‖x₂ − x̂₂‖ [rad] | max stiffness departure, primary [N/m] / null [N m/rad] | stiffness departs at [s] | tank at the band at [s] | tank minimum [J] | made beyond the engine's residual [J] |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for (file, variants) in [
        ("paper_experiment_1.ron", &["1b"][..]),
        ("paper_experiment_2.ron", &["2b"][..]),
        ("push.ron", &["refill", "no_refill"][..]),
    ] {
        let base = Scene::load(dir.join(file))?;
        for behaviour in [EmptyTank::CloseValves, EmptyTank::Taper { width }] {
            let mut scene = base.clone();
            scene.variants.retain(|v| variants.contains(&v.name.as_str()));
            for v in &mut scene.variants {
                v.params.tank.empty = behaviour;
                v.params.tank.validate()?;
            }
            let run = simulate(&scene)?;
            for log in &run.logs {
                let tank = &scene.variant(&log.name).expect("a variant of the run").params.tank;
                let r = row(&log.samples, tank.s_min + tank.band);
                let name = match behaviour {
                    EmptyTank::CloseValves => "CloseValves".to_string(),
                    EmptyTank::Taper { width } => format!("Taper {{ width: {width} J }}"),
                };
                println!(
                    "| {} / {} | {name} | {:.4} | {:.4} | {:.3} | {:.2} / {:.2} | {} | {} | {:.3} | {:.1e} |",
                    base.scene.name,
                    log.name,
                    r.rms_primary,
                    r.rms_null,
                    r.max_deviation,
                    r.departure.0,
                    r.departure.1,
                    at(r.departs_at),
                    at(r.empty_at),
                    r.tank_min,
                    r.made.max(0.0)
                );
            }
        }
    }
    Ok(())
}
