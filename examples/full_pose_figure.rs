//! The figure of issue 9's power-balance test: the same random full-pose tasks with moving
//! targets (proptest's deterministic cases of `tests/full_pose.rs`, Panda and 4R, reference
//! engine, 0.3 s), tank on and tank off. Left: the controlled robot's storage S_o(t) − S_o(0);
//! right: the energy each run makes over any interval. Writes `docs/full_pose_tank_off.png`
//! (or the path given as the first argument).
//!
//! `cargo run --release --example full_pose_figure`

#[path = "../tests/common/full_pose_cases.rs"]
mod cases;

use passive_impedance::prelude::*;
use passive_impedance::register_font;
use plotters::prelude::*;

const CASES: usize = 12;
const STEPS: usize = 300;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| concat!(env!("CARGO_MANIFEST_DIR"), "/docs/full_pose_tank_off.png").into());
    let runs: Vec<(bool, Vec<f64>, Vec<f64>)> = cases::deterministic_cases(CASES)
        .iter()
        .map(|c| {
            (
                c.panda,
                cases::storage_series(c, true, STEPS),
                cases::storage_series(c, false, STEPS),
            )
        })
        .collect();
    register_font();
    let root = BitMapBackend::new(&out, (1400, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, right) = root.split_horizontally(800);
    let relative = |s: &[f64]| -> Vec<(f64, f64)> { s.iter().enumerate().map(|(k, x)| ((k + 1) as f64 * 1e-3, x - s[0])).collect() };
    let top = runs
        .iter()
        .flat_map(|(_, on, off)| relative(on).into_iter().chain(relative(off)))
        .map(|p| p.1)
        .fold(0.0, f64::max);
    let bottom = runs
        .iter()
        .flat_map(|(_, on, off)| relative(on).into_iter().chain(relative(off)))
        .map(|p| p.1)
        .fold(0.0, f64::min);
    let mut chart = ChartBuilder::on(&left)
        .caption("S_o(t) − S_o(0): tank on (blue), tank off (red)", ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..STEPS as f64 * 1e-3, bottom * 1.05..top * 1.05)?;
    chart.configure_mesh().x_desc("t [s]").y_desc("J").draw()?;
    for (_, on, off) in &runs {
        chart.draw_series(LineSeries::new(relative(off), RGBColor(214, 39, 40).stroke_width(1)))?;
        chart.draw_series(LineSeries::new(relative(on), RGBColor(31, 119, 180).stroke_width(2)))?;
    }
    let made: Vec<(f64, f64)> = runs
        .iter()
        .map(|(_, on, off)| (max_rise(on.iter().copied()), max_rise(off.iter().copied())))
        .collect();
    let highest = made.iter().map(|m| m.1).fold(1e-3, f64::max);
    let most_on = made.iter().map(|m| m.0).fold(0.0, f64::max);
    let caption = format!("made over any interval: off (red); on (blue) ≤ {most_on:.1e} J");
    let mut bars = ChartBuilder::on(&right)
        .caption(caption, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(-0.5..CASES as f64 - 0.5, 0.0..highest * 1.1)?;
    bars.configure_mesh()
        .x_desc("case (P = Panda, 4R = planar arm)")
        .y_desc("J")
        .x_labels(CASES)
        .x_label_formatter(&|x| {
            let k = x.round() as usize;
            runs.get(k)
                .map(|r| if r.0 { format!("{k} P") } else { format!("{k} 4R") })
                .unwrap_or_default()
        })
        .draw()?;
    for (k, (on, off)) in made.iter().enumerate() {
        let x = k as f64;
        bars.draw_series([Rectangle::new([(x - 0.4, 0.0), (x - 0.02, *off)], RGBColor(214, 39, 40).filled())])?;
        bars.draw_series([Rectangle::new([(x + 0.02, 0.0), (x + 0.4, *on)], RGBColor(31, 119, 180).filled())])?;
        println!(
            "case {k:2} ({}): made over any interval: tank on {on:.2e} J, tank off {off:.3} J",
            if runs[k].0 { "Panda" } else { "4R" }
        );
    }
    root.present()?;
    println!("wrote {out}");
    Ok(())
}
