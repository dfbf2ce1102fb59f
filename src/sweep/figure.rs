//! The campaign's figure: the distribution of the energy made over any interval (a CDF per
//! variant, on a log axis) and the tank's minimum against the first varied number.

use super::cases::CaseResult;
use plotters::prelude::*;
use std::path::Path;

const COLORS: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
];
/// Values below this are drawn at it (log axis).
const FLOOR: f64 = 1e-16;
/// Points beyond this magnitude are not drawn: an axis must stay finite with its margins (a
/// range to infinity never ends the search for its tick marks).
const DRAWN: f64 = 1e300;

/// The first varied value that is a number, its name.
fn axis(all: &[CaseResult]) -> Option<(usize, String)> {
    let first = all.first()?;
    first
        .values
        .iter()
        .position(|(n, v)| n != "push_seed" && n != "scene" && v.parse::<f64>().is_ok_and(f64::is_finite))
        .map(|k| (k, first.values[k].0.clone()))
}

pub(super) fn draw(all: &[CaseResult], path: &Path) -> Result<(), String> {
    crate::report::figure::register_font();
    let root = BitMapBackend::new(path, (1400, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let (left, right) = root.split_horizontally(700);
    let names = super::cases::variant_names(all);
    cdf(&left, all, &names).map_err(|e| e.to_string())?;
    scatter(&right, all, &names).map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}

fn cdf<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    all: &[CaseResult],
    names: &[String],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let series: Vec<Vec<f64>> = names
        .iter()
        .map(|v| {
            let mut xs: Vec<f64> = all
                .iter()
                .flat_map(|c| &c.rows)
                .filter(|r| &r.variant == v)
                .filter_map(|r| r.made)
                .map(|x| x.max(FLOOR).log10())
                .collect();
            xs.sort_by(f64::total_cmp);
            xs
        })
        .collect();
    let hi = series.iter().flatten().copied().fold(FLOOR.log10() + 1.0, f64::max) + 0.5;
    let mut chart = ChartBuilder::on(area)
        .caption("energy made over any interval: CDF per variant", ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(FLOOR.log10()..hi, 0.0..1.0)?;
    chart
        .configure_mesh()
        .x_desc("log10(made) [J]")
        .y_desc("fraction of cases")
        .draw()?;
    for (i, (v, xs)) in names.iter().zip(&series).enumerate() {
        let n = xs.len().max(1) as f64;
        let color = COLORS[i % COLORS.len()];
        let pts: Vec<(f64, f64)> = xs.iter().enumerate().map(|(k, x)| (*x, (k + 1) as f64 / n)).collect();
        chart
            .draw_series(LineSeries::new(pts, color.stroke_width(2)))?
            .label(v.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE)
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()
}

fn scatter<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    all: &[CaseResult],
    names: &[String],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let axis = axis(all);
    let x_of = |c: &CaseResult| match &axis {
        Some((k, _)) => c.values.get(*k).and_then(|(_, v)| v.parse::<f64>().ok()).unwrap_or(0.0),
        None => c.index as f64,
    };
    let points: Vec<(usize, f64, f64)> = all
        .iter()
        .flat_map(|c| {
            c.rows.iter().filter_map(move |r| {
                r.tank_min
                    .map(|t| (names.iter().position(|n| n == &r.variant).unwrap_or(0), x_of(c), t))
            })
        })
        .filter(|p| p.1.abs() <= DRAWN && p.2.abs() <= DRAWN)
        .collect();
    let (x0, x1) = points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.1), b.max(p.1)));
    let (x0, x1) = if x0.is_finite() && x1 > x0 { (x0, x1) } else { (0.0, 1.0) };
    let y1 = points.iter().map(|p| p.2).fold(1.0, f64::max) * 1.05;
    let label = axis.map_or_else(|| "case".to_string(), |(_, n)| n);
    let mut chart = ChartBuilder::on(area)
        .caption(format!("tank minimum against {label}"), ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(x0..x1, 0.0..y1)?;
    chart.configure_mesh().x_desc(label.as_str()).y_desc("tank minimum [J]").draw()?;
    for (i, v) in names.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        chart
            .draw_series(
                points
                    .iter()
                    .filter(|p| p.0 == i)
                    .map(|p| Circle::new((p.1, p.2), 2, color.filled())),
            )?
            .label(v.as_str())
            .legend(move |(x, y)| Circle::new((x + 10, y), 3, color.filled()));
    }
    chart.configure_series_labels().background_style(WHITE).border_style(BLACK).draw()
}
