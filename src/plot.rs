//! Figures drawn with `plotters` (bitmap backend, DejaVu Sans embedded so no system fonts are
//! needed): the paper's Fig. 3 (tracking) and Fig. 4 (stiffness), variants overlaid.

use crate::scene::FigureKind;
use crate::scene::run::{Row, SceneRun};
use plotters::prelude::*;
use plotters::style::FontStyle;
use std::path::Path;
use std::sync::Once;

static FONT: Once = Once::new();

fn register_font() {
    FONT.call_once(|| {
        // The font is a valid TTF shipped by the `dejavu` crate.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
    });
}

fn norm3(v: &[f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// One series of a panel: a label suffix, the column, dashed or not.
type Series<'a> = (&'a str, fn(&Row) -> f64, bool);

/// A panel: title, y label, and the series of each variant (one or two per variant).
struct Panel<'a> {
    title: &'a str,
    y_label: &'a str,
    series: Vec<Series<'a>>,
}

/// A panel with one solid series per variant.
fn single<'a>(title: &'a str, y_label: &'a str, f: fn(&Row) -> f64) -> Panel<'a> {
    Panel {
        title,
        y_label,
        series: vec![("", f, false)],
    }
}

/// Draws the scene's figure into `path` (PNG).
pub fn figure(run: &SceneRun, path: &Path) -> Result<(), String> {
    register_font();
    let panels: Vec<Panel> = match run.figure {
        FigureKind::Tracking => vec![
            single("primary error ‖x₁ − x₁d‖", "m", |r| r.primary_error),
            single("null-space error ‖x₂ − x₂d‖", "rad", |r| r.null_error),
            single("tank energy S_t", "J", |r| r.tank_energy),
            single("total energy S_o", "J", |r| r.total_energy),
            single("deviation ‖x₂ − x̂₂‖", "rad", |r| r.deviation),
            single("valve α", "", |r| r.alpha),
        ],
        FigureKind::Interaction => vec![
            Panel {
                title: "push force (solid) and contact force (dashed)",
                y_label: "N",
                series: vec![
                    ("push", |r| norm3(&r.push_force), false),
                    ("contact", |r| norm3(&r.contact_force), true),
                ],
            },
            Panel {
                title: "port work W_ext: pushes (solid), contacts (dashed)",
                y_label: "J",
                series: vec![
                    ("pushes", |r| r.external_work_push, false),
                    ("contacts", |r| r.external_work_contact, true),
                ],
            },
            Panel {
                title: "S_o − S_o(0) (solid) against W_ext (dashed)",
                y_label: "J",
                series: vec![
                    (
                        "S_o - S_o(0)",
                        |r| r.energy_residual + r.external_work_push + r.external_work_contact,
                        false,
                    ),
                    ("W_ext", |r| r.external_work_push + r.external_work_contact, true),
                ],
            },
            single("residual S_o − S_o(0) − W_ext", "J", |r| r.energy_residual),
            single("tank energy S_t", "J", |r| r.tank_energy),
            Panel {
                title: "stiffness: primary (solid), null space (dashed)",
                y_label: "N/m, N m/rad",
                series: vec![("primary", |r| r.primary_stiffness, false), ("null", |r| r.null_stiffness, true)],
            },
        ],
        FigureKind::Stiffness => vec![
            Panel {
                title: "primary stiffness (dashed: desired)",
                y_label: "N/m",
                series: vec![
                    ("", |r| r.primary_stiffness, false),
                    ("desired", |r| r.primary_stiffness_desired, true),
                ],
            },
            Panel {
                title: "null-space stiffness (dashed: desired)",
                y_label: "N m/rad",
                series: vec![("", |r| r.null_stiffness, false), ("desired", |r| r.null_stiffness_desired, true)],
            },
            single("tank energy S_t", "J", |r| r.tank_energy),
            single("total energy S_o", "J", |r| r.total_energy),
            single("primary error ‖x₁ − x₁d‖", "m", |r| r.primary_error),
            single("null-space error ‖x₂ − x₂d‖", "rad", |r| r.null_error),
        ],
    };
    let root = BitMapBackend::new(path, (1500, 1300)).into_drawing_area();
    let e = |e: &dyn std::fmt::Display| e.to_string();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let root = root.titled(&run.scene, ("sans-serif", 30)).map_err(|x| e(&x))?;
    let areas = root.split_evenly((3, 2));
    let t_end = run
        .logs
        .iter()
        .filter_map(|l| l.rows.last())
        .map(|r| r.t)
        .fold(0.0, f64::max)
        .max(1e-9);
    for (area, panel) in areas.iter().zip(&panels) {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for log in &run.logs {
            for r in &log.rows {
                for (_, f, _) in &panel.series {
                    let v = f(r);
                    if v.is_finite() {
                        lo = lo.min(v);
                        hi = hi.max(v);
                    }
                }
            }
        }
        if !lo.is_finite() {
            lo = 0.0;
            hi = 1.0;
        }
        let pad = ((hi - lo) * 0.05).max(1e-9);
        let mut chart = ChartBuilder::on(area)
            .caption(panel.title, ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..t_end, (lo - pad)..(hi + pad))
            .map_err(|x| e(&x))?;
        chart
            .configure_mesh()
            .x_desc("t [s]")
            .y_desc(panel.y_label)
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(|x| e(&x))?;
        for (i, log) in run.logs.iter().enumerate() {
            let color = COLORS[i % COLORS.len()];
            for (suffix, f, dashed) in &panel.series {
                let pts: Vec<(f64, f64)> = log.rows.iter().map(|r| (r.t, f(r))).collect();
                let label = if suffix.is_empty() {
                    log.label.clone()
                } else {
                    format!("{} ({suffix})", log.label)
                };
                if *dashed {
                    chart
                        .draw_series(DashedLineSeries::new(pts, 6, 4, color.stroke_width(1)))
                        .map_err(|x| e(&x))?
                        .label(label)
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(1)));
                } else {
                    chart
                        .draw_series(LineSeries::new(pts, color.stroke_width(2)))
                        .map_err(|x| e(&x))?
                        .label(label)
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
                }
            }
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(|x| e(&x))?;
    }
    root.present().map_err(|x| e(&x))?;
    Ok(())
}
