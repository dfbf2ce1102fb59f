//! Figures drawn with `plotters` (bitmap backend, DejaVu Sans embedded so no system fonts are
//! needed): the paper's Fig. 3 (tracking) and Fig. 4 (stiffness), and the interaction figure,
//! variants overlaid. Every series is a column of the table ([`super::columns`]), kept during
//! the run as a min/max envelope with one bucket per pixel column, so that a figure's memory does
//! not depend on the run's duration and the drawing is the same as from every sample.

use super::columns::scalar_values;
use super::{FigureKind, RunInfo, VariantInfo};
use crate::engine::Sample;
use plotters::prelude::*;
use plotters::style::FontStyle;
use std::path::Path;
use std::sync::Once;

static FONT: Once = Once::new();

/// Registers the embedded DejaVu Sans as plotters' "sans-serif" (once; figures drawn outside
/// this module, such as the examples', need it before any text).
pub fn register_font() {
    FONT.call_once(|| {
        // The font is a valid TTF shipped by the `dejavu` crate.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
    });
}

const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// Buckets of an envelope: more than the pixel columns of a panel.
const BUCKETS: usize = 1024;

/// One series of a panel: a label suffix, the column (with `level`, a per-level column's
/// level k − 1), dashed or not.
struct Series {
    suffix: &'static str,
    column: &'static str,
    dashed: bool,
    level: Option<usize>,
}

/// How a series reads a sample.
#[derive(Clone, Copy)]
enum Accessor {
    Scalar(fn(&Sample) -> f64),
    Level(fn(&Sample, usize) -> f64, usize),
}

impl Accessor {
    fn of(s: &Series) -> Self {
        match s.level {
            None => Accessor::Scalar(scalar_values(s.column)),
            Some(k) => Accessor::Level(super::columns::level_values(s.column), k),
        }
    }
    fn value(&self, s: &Sample) -> f64 {
        match *self {
            Accessor::Scalar(f) => f(s),
            Accessor::Level(f, k) => f(s, k),
        }
    }
}

/// A panel: title, y label, and the series of each variant.
struct Panel {
    title: &'static str,
    y_label: &'static str,
    series: Vec<Series>,
}

fn solid(suffix: &'static str, column: &'static str) -> Series {
    Series {
        suffix,
        column,
        dashed: false,
        level: None,
    }
}
fn dashed(suffix: &'static str, column: &'static str) -> Series {
    Series {
        suffix,
        column,
        dashed: true,
        level: None,
    }
}
/// A per-level column's series for level `k` (1-based).
fn at_level(s: Series, k: usize) -> Series {
    Series { level: Some(k - 1), ..s }
}
/// Level k's applied stiffness (solid) against its desired one (dashed).
fn level_stiffness(title: &'static str, y_label: &'static str, k: usize) -> Panel {
    Panel {
        title,
        y_label,
        series: vec![
            at_level(solid("", "level<k>_stiffness"), k),
            at_level(dashed("desired", "level<k>_stiffness_desired"), k),
        ],
    }
}

fn single(title: &'static str, y_label: &'static str, column: &'static str) -> Panel {
    Panel {
        title,
        y_label,
        series: vec![solid("", column)],
    }
}

fn panels(kind: FigureKind) -> Vec<Panel> {
    let pair = |title, y_label, a, b| Panel {
        title,
        y_label,
        series: vec![a, b],
    };
    match kind {
        FigureKind::Tracking => vec![
            single("primary error ‖x₁ − x₁d‖", "m", "primary_error"),
            single("null-space error ‖x₂ − x₂d‖", "rad", "null_error"),
            single("tank energy S_t", "J", "tank_energy"),
            single("total energy S_o", "J", "total_energy"),
            single("deviation ‖x₂ − x̂₂‖", "rad", "deviation"),
            single("valve α", "", "alpha"),
        ],
        FigureKind::Interaction => vec![
            pair(
                "push force (solid) and contact force (dashed)",
                "N",
                solid("push", "push_force"),
                dashed("contact", "contact_force"),
            ),
            pair(
                "port work W_ext: pushes (solid), contacts (dashed)",
                "J",
                solid("pushes", "external_work_push"),
                dashed("contacts", "external_work_contact"),
            ),
            pair(
                "S_o − S_o(0) (solid) against W_ext (dashed)",
                "J",
                solid("S_o - S_o(0)", "storage_change"),
                dashed("W_ext", "external_work"),
            ),
            single("residual S_o − S_o(0) − W_ext", "J", "energy_residual"),
            single("tank energy S_t", "J", "tank_energy"),
            pair(
                "stiffness: primary (solid), null space (dashed)",
                "N/m, N m/rad",
                solid("primary", "primary_stiffness"),
                dashed("null", "null_stiffness"),
            ),
        ],
        FigureKind::Saturation => vec![
            single("energy moved by the limits ∫q̇ᵀ(τ_a − τ_law)dt", "J", "saturation_energy"),
            single("residual S_o − S_o(0) − W_ext", "J", "energy_residual"),
            single("tank energy S_t", "J", "tank_energy"),
            single("primary error ‖x₁ − x₁d‖", "m", "primary_error"),
            single("joints held at a limit", "", "limited_joints"),
            single("unpaid energy", "J", "unpaid_energy"),
        ],
        FigureKind::Stiffness => vec![
            pair(
                "primary stiffness (dashed: desired)",
                "N/m",
                solid("", "primary_stiffness"),
                dashed("desired", "primary_stiffness_desired"),
            ),
            pair(
                "null-space stiffness (dashed: desired)",
                "N m/rad",
                solid("", "null_stiffness"),
                dashed("desired", "null_stiffness_desired"),
            ),
            single("tank energy S_t", "J", "tank_energy"),
            single("total energy S_o", "J", "total_energy"),
            single("primary error ‖x₁ − x₁d‖", "m", "primary_error"),
            single("null-space error ‖x₂ − x₂d‖", "rad", "null_error"),
        ],
        FigureKind::Levels => vec![
            level_stiffness("level 1 stiffness (dashed: desired)", "N/m", 1),
            level_stiffness("level 2 stiffness (dashed: desired)", "N/m, N m/rad", 2),
            pair(
                "errors: level 1 (solid), level 2 (dashed)",
                "m, rad",
                at_level(solid("level 1", "level<k>_error"), 1),
                at_level(dashed("level 2", "level<k>_error"), 2),
            ),
            pair(
                "conditioning of J^A_k M⁻¹J^A_kᵀ: k = 3 (solid), 2 (dashed)",
                "",
                at_level(solid("k = 3", "level<k>_conditioning"), 3),
                at_level(dashed("k = 2", "level<k>_conditioning"), 2),
            ),
            single("tank energy S_t", "J", "tank_energy"),
            single("residual S_o − S_o(0) − W_ext", "J", "energy_residual"),
        ],
    }
}

/// The extremes of a series within one bucket of time, with the times they occurred.
#[derive(Clone, Copy)]
struct Bucket {
    lo: (f64, f64),
    hi: (f64, f64),
    filled: bool,
}

const EMPTY: Bucket = Bucket {
    lo: (0.0, f64::INFINITY),
    hi: (0.0, f64::NEG_INFINITY),
    filled: false,
};

/// The envelopes of one variant: one per series of every panel.
struct Curves {
    label: String,
    series: Vec<Vec<Bucket>>,
    samples: usize,
}

/// What the figure keeps of a run: bounded, whatever the run's length.
pub struct FigureData {
    panels: Vec<Panel>,
    accessors: Vec<Accessor>,
    expected: usize,
    variants: Vec<Curves>,
    t_end: f64,
}

impl FigureData {
    pub fn new(info: &RunInfo) -> Self {
        let panels = panels(info.figure);
        let accessors = panels.iter().flat_map(|p| p.series.iter().map(Accessor::of)).collect();
        Self {
            panels,
            accessors,
            expected: info.samples.max(1),
            variants: Vec::new(),
            t_end: 0.0,
        }
    }

    pub fn begin_variant(&mut self, v: &VariantInfo) {
        let buckets = BUCKETS.min(self.expected);
        self.variants.push(Curves {
            label: v.label.clone(),
            series: vec![vec![EMPTY; buckets]; self.accessors.len()],
            samples: 0,
        });
    }

    pub fn sample(&mut self, s: &Sample) {
        let Some(c) = self.variants.last_mut() else { return };
        let buckets = c.series.first().map_or(1, |b| b.len());
        let b = (c.samples * buckets / self.expected).min(buckets - 1);
        c.samples += 1;
        let t = s.control.t;
        self.t_end = self.t_end.max(t);
        for (series, f) in c.series.iter_mut().zip(&self.accessors) {
            let v = f.value(s);
            if !v.is_finite() {
                continue;
            }
            let bk = &mut series[b];
            if v < bk.lo.1 {
                bk.lo = (t, v);
            }
            if v > bk.hi.1 {
                bk.hi = (t, v);
            }
            bk.filled = true;
        }
    }

    /// Draws the figure into `path` (PNG); the error is plotters' reason.
    pub fn draw(&self, info: &RunInfo, path: &Path) -> Result<(), FigureError> {
        self.draw_inner(info, path).map_err(|reason| FigureError { reason })
    }

    fn draw_inner(&self, info: &RunInfo, path: &Path) -> Result<(), String> {
        register_font();
        let root = BitMapBackend::new(path, (1500, 1300)).into_drawing_area();
        let e = |e: &dyn std::fmt::Display| e.to_string();
        root.fill(&WHITE).map_err(|x| e(&x))?;
        let root = root.titled(&info.scene, ("sans-serif", 30)).map_err(|x| e(&x))?;
        let areas = root.split_evenly((3, 2));
        let t_end = self.t_end.max(1e-9);
        let mut first_series = 0;
        for (area, panel) in areas.iter().zip(&self.panels) {
            let range = first_series..first_series + panel.series.len();
            first_series = range.end;
            self.draw_panel(area, panel, range, t_end).map_err(|x| e(&x))?;
        }
        root.present().map_err(|x| e(&x))?;
        Ok(())
    }

    fn draw_panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, plotters::coord::Shift>,
        panel: &Panel,
        series: std::ops::Range<usize>,
        t_end: f64,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for c in &self.variants {
            for b in c.series[series.clone()].iter().flatten().filter(|b| b.filled) {
                lo = lo.min(b.lo.1);
                hi = hi.max(b.hi.1);
            }
        }
        if !lo.is_finite() {
            (lo, hi) = (0.0, 1.0);
        }
        // A flat series gets a readable range around its value.
        let pad = if hi - lo > 1e-12 * (1.0 + hi.abs().max(lo.abs())) {
            (hi - lo) * 0.05
        } else {
            0.1 * lo.abs().max(1.0)
        };
        let mut chart = ChartBuilder::on(area)
            .caption(panel.title, ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..t_end, (lo - pad)..(hi + pad))?;
        chart
            .configure_mesh()
            .x_desc("t [s]")
            .y_desc(panel.y_label)
            .label_style(("sans-serif", 14))
            .draw()?;
        for (i, c) in self.variants.iter().enumerate() {
            let color = COLORS[i % COLORS.len()];
            for (spec, buckets) in panel.series.iter().zip(&c.series[series.clone()]) {
                let pts = polyline(buckets);
                let label = if spec.suffix.is_empty() {
                    c.label.clone()
                } else {
                    format!("{} ({})", c.label, spec.suffix)
                };
                let width = if spec.dashed { 1 } else { 2 };
                let legend = move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(width));
                if spec.dashed {
                    chart
                        .draw_series(DashedLineSeries::new(pts, 6, 4, color.stroke_width(1)))?
                        .label(label)
                        .legend(legend);
                } else {
                    chart
                        .draw_series(LineSeries::new(pts, color.stroke_width(2)))?
                        .label(label)
                        .legend(legend);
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
    }
}

/// The figure could not be drawn.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("cannot draw the figure: {}", crate::text::Escaped(reason))]
#[non_exhaustive]
pub struct FigureError {
    /// Why.
    pub reason: String,
}

/// The points of an envelope in time order: each bucket's extremes, earlier first.
fn polyline(buckets: &[Bucket]) -> Vec<(f64, f64)> {
    let mut pts = Vec::with_capacity(2 * buckets.len());
    for b in buckets.iter().filter(|b| b.filled) {
        let (a, c) = if b.lo.0 <= b.hi.0 { (b.lo, b.hi) } else { (b.hi, b.lo) };
        pts.push(a);
        if c != a {
            pts.push(c);
        }
    }
    pts
}
