//! Reports of runs: the column table ([`columns`]), streaming CSV ([`csv`]), online summaries
//! ([`summary`]), figures from bounded envelopes ([`figure`], feature `plot`), the paper's claims
//! ([`claims`]), and outputs written through a staging folder ([`output`]).
//!
//! A runner feeds a [`RunSink`] one [`Sample`] at a time; [`Recorder`] keeps every sample in
//! memory (tests, the claims), [`OutputWriter`] streams them to `OUT/<scene>/` and keeps only
//! bounded copies for the figure, so that a run's memory does not depend on its duration.

pub(crate) mod claims;
pub(crate) mod columns;
pub(crate) mod csv;
#[cfg(feature = "plot")]
pub(crate) mod figure;
pub(crate) mod output;
pub(crate) mod replay;
pub(crate) mod summary;

pub use columns::RunFeatures;
pub use output::{OutputError, Staging};
pub use summary::{Summary, SummaryBuilder};

use crate::engine::Sample;
use serde::{Deserialize, Serialize};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// Which figure a scene's variants are overlaid in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum FigureKind {
    /// The paper's Fig. 3: primary error, null-space error, tank energy, total energy, deviation.
    #[default]
    Tracking,
    /// The paper's Fig. 4: desired and actual stiffness of both levels, tank and total energy.
    Stiffness,
    /// Interaction: push and contact forces, port work, S_o against S_o(0) + W_ext, residual.
    Interaction,
    /// Torque limits: the energy they moved, the residual S_o − S_o(0) − W_ext, the tank, the
    /// primary error.
    Saturation,
    /// More than two levels: levels 1 and 2's stiffness against the desired, their errors, the
    /// conditioning of the levels above 2 and 3, the tank, the residual S_o − S_o(0) − W_ext.
    Levels,
}

/// What every variant of a run shares.
#[derive(Clone, Debug, PartialEq)]
pub struct RunInfo {
    /// The scene's name (it names the output folder).
    pub scene: String,
    /// The figure the variants are overlaid in.
    pub figure: FigureKind,
    /// The robot's joint names (they name the per-joint CSV columns).
    pub joint_names: Vec<String>,
    /// Which optional column groups the CSV has.
    pub features: RunFeatures,
    /// Samples each variant produces (periods + 1).
    pub samples: usize,
    /// What `replay.html` needs of the scene (none: no replay is written).
    pub replay: Option<replay::ReplayScene>,
}

/// One variant of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct VariantInfo {
    /// The variant's name (it names its CSV file).
    pub name: String,
    /// Its label in figures.
    pub label: String,
}

/// Receives a run's samples as they are produced.
pub trait RunSink {
    /// A variant starts; its samples follow.
    fn begin_variant(&mut self, variant: &VariantInfo) -> io::Result<()>;
    /// One sample of the current variant.
    fn sample(&mut self, s: &Sample) -> io::Result<()>;
    /// The current variant ended, with its summary.
    fn end_variant(&mut self, summary: &Summary) -> io::Result<()>;
}

/// The samples and summary of one variant, in memory.
#[derive(Clone, Debug)]
pub struct VariantLog {
    /// The variant's name.
    pub name: String,
    /// Its label in figures.
    pub label: String,
    /// Every sample, in time order.
    pub samples: Vec<Sample>,
    /// Its summary.
    pub summary: Summary,
}

/// Every variant of a run, in memory.
#[derive(Clone, Debug)]
pub struct SceneRun {
    /// What the variants share.
    pub info: RunInfo,
    /// One log per variant, in run order.
    pub logs: Vec<VariantLog>,
}

impl SceneRun {
    /// The log of the variant called `name`.
    pub fn variant(&self, name: &str) -> Option<&VariantLog> {
        self.logs.iter().find(|l| l.name == name)
    }

    /// The CSV text of a variant, exactly as the run writes it; refused (`InvalidInput`) for a
    /// log whose samples do not fit the run's joints.
    pub fn csv(&self, log: &VariantLog) -> io::Result<String> {
        let mut w = csv::CsvWriter::new(Vec::new(), &self.info.features, &self.info.joint_names)?;
        for s in &log.samples {
            w.write(s)?;
        }
        String::from_utf8(w.finish()?).map_err(io::Error::other)
    }
}

/// A variant's summary given at the end of another variant.
fn not_its_summary(summary: &Summary, begun: &str) -> io::Error {
    io::Error::new(
        io::ErrorKind::InvalidInput,
        format!(
            "the summary of variant '{}' cannot end variant '{}'",
            crate::text::escape(&summary.variant),
            crate::text::escape(begun)
        ),
    )
}

/// A variant begun while `open` is not ended yet.
fn still_open(open: &str) -> io::Error {
    let reason = format!("variant '{}' is still open: end it first (end_variant)", crate::text::escape(open));
    io::Error::new(io::ErrorKind::InvalidInput, reason)
}

/// A sample or the end of a variant before its `begin_variant`.
fn not_begun() -> io::Error {
    io::Error::new(
        io::ErrorKind::InvalidInput,
        "a sample or a variant's end without a variant begun (begin_variant)",
    )
}

/// Keeps every sample (memory grows with the run: for tests and short runs).
pub struct Recorder {
    /// What was recorded so far.
    pub run: SceneRun,
    /// A variant is begun and not ended yet.
    open: bool,
}

impl Recorder {
    /// An empty recorder for a run described by `info`.
    pub fn new(info: RunInfo) -> Self {
        Self {
            run: SceneRun { info, logs: Vec::new() },
            open: false,
        }
    }
}

impl RunSink for Recorder {
    fn begin_variant(&mut self, v: &VariantInfo) -> io::Result<()> {
        if let Some(open) = self.run.logs.last().filter(|_| self.open) {
            return Err(still_open(&open.name));
        }
        // Room for the run's samples, up to 2¹⁶ (a `RunInfo` may promise far more than it
        // brings: the rest grows as the samples come).
        let room = self.run.info.samples.min(1 << 16);
        self.run.logs.push(VariantLog {
            name: v.name.clone(),
            label: v.label.clone(),
            samples: Vec::with_capacity(room),
            summary: SummaryBuilder::new("", "", false, 0.0).finish(0, 0.0, 0),
        });
        self.open = true;
        Ok(())
    }
    fn sample(&mut self, s: &Sample) -> io::Result<()> {
        let log = self.run.logs.last_mut().filter(|_| self.open).ok_or_else(not_begun)?;
        log.samples.push(s.clone());
        Ok(())
    }
    fn end_variant(&mut self, summary: &Summary) -> io::Result<()> {
        // The end of the variant begun last, once (as the output writer's).
        let log = self.run.logs.last_mut().filter(|_| self.open).ok_or_else(not_begun)?;
        if summary.variant != log.name {
            return Err(not_its_summary(summary, &log.name));
        }
        log.summary = summary.clone();
        self.open = false;
        Ok(())
    }
}

/// Streams a run to `OUT/<scene>/` through a staging folder: one CSV per variant (rows written
/// as they come), then `summary.json` and the figure, then the move into place.
pub struct OutputWriter {
    info: RunInfo,
    staging: Staging,
    csv: Option<csv::CsvWriter<BufWriter<std::fs::File>>>,
    summaries: Vec<Summary>,
    /// The variants begun (their CSV files).
    begun: Vec<String>,
    #[cfg(feature = "plot")]
    figure: figure::FigureData,
    replay: Option<replay::ReplayData>,
}

impl OutputWriter {
    /// Prepares `out/<scene>/` (checked before the run starts). Refused, with nothing created,
    /// when the replay's model has another number of joints than the run's joint names (its
    /// rows could not be drawn).
    pub fn new(info: RunInfo, out: &Path) -> Result<Self, OutputError> {
        if let Some(r) = info.replay.as_ref().filter(|r| r.model.nq() != info.joint_names.len()) {
            return Err(OutputError {
                path: out.to_path_buf(),
                reason: format!(
                    "the run has {} joint names and its replay's model {} joints",
                    info.joint_names.len(),
                    r.model.nq()
                ),
            });
        }
        let staging = Staging::new(out, &info.scene)?;
        Ok(Self {
            #[cfg(feature = "plot")]
            figure: figure::FigureData::new(&info),
            replay: info.replay.clone().map(replay::ReplayData::new),
            staging,
            csv: None,
            summaries: Vec::new(),
            begun: Vec::new(),
            info,
        })
    }

    fn io_error(&self, e: io::Error) -> OutputError {
        OutputError {
            path: self.staging.path().to_path_buf(),
            reason: e.to_string(),
        }
    }

    /// Writes `summary.json` (with `fault` when the run ended at one, and then a `PARTIAL`
    /// file) and the figure, and moves the folder into place. A run without a fault must have
    /// ended every variant it began (a CSV without its summary is not a complete run).
    pub fn finish(mut self, fault: Option<&str>) -> Result<PathBuf, OutputError> {
        if fault.is_none() && self.summaries.len() != self.begun.len() {
            let open = self.begun.last().map_or(String::new(), |v| crate::text::escape(v));
            let reason = format!("variant '{open}' was begun and not ended (end_variant)");
            return Err(self.io_error(io::Error::new(io::ErrorKind::InvalidInput, reason)));
        }
        if let Some(w) = self.csv.take() {
            w.finish().map_err(|e| self.io_error(e))?;
        }
        let json = serde_json::json!({ "scene": self.info.scene, "fault": fault, "variants": self.summaries });
        let text = serde_json::to_string_pretty(&json).map_err(|e| self.io_error(io::Error::other(e)))?;
        std::fs::write(self.staging.path().join("summary.json"), text).map_err(|e| self.io_error(e))?;
        if let Some(r) = &self.replay {
            let write = || -> io::Result<()> {
                let mut f = BufWriter::new(std::fs::File::create(self.staging.path().join("replay.html"))?);
                r.write_html(&self.info.scene, &mut f)?;
                f.flush()
            };
            write().map_err(|e| self.io_error(e))?;
        }
        if let Some(f) = fault {
            std::fs::write(self.staging.path().join("PARTIAL"), format!("{}\n", crate::text::escape(f))).map_err(|e| self.io_error(e))?;
        }
        #[cfg(feature = "plot")]
        {
            let path = self.staging.path().join(format!("{}.png", self.info.scene));
            self.figure.draw(&self.info, &path).map_err(|e| OutputError {
                path,
                reason: e.to_string(),
            })?;
        }
        self.staging.commit()
    }
}

impl RunSink for OutputWriter {
    fn begin_variant(&mut self, v: &VariantInfo) -> io::Result<()> {
        // The name is a file name in the staging folder: nothing else (no path, no second use).
        if !output::is_identifier(&v.name) || self.begun.contains(&v.name) {
            let reason = format!(
                "variant name '{}': not a name of 1 to {} letters, digits, '_' or '-', or used twice",
                crate::text::escape(&v.name),
                crate::limits::MAX_NAME_CHARS
            );
            return Err(io::Error::new(io::ErrorKind::InvalidInput, reason));
        }
        if let Some(open) = self.csv.as_ref().and(self.begun.last()) {
            return Err(still_open(open));
        }
        self.begun.push(v.name.clone());
        let f = std::fs::File::create(self.staging.path().join(format!("{}.csv", v.name)))?;
        self.csv = Some(csv::CsvWriter::new(
            BufWriter::with_capacity(1 << 16, f),
            &self.info.features,
            &self.info.joint_names,
        )?);
        #[cfg(feature = "plot")]
        self.figure.begin_variant(v);
        if let Some(r) = &mut self.replay {
            r.begin_variant(&v.name, &v.label);
        }
        Ok(())
    }
    fn sample(&mut self, s: &Sample) -> io::Result<()> {
        // The row first: it refuses a sample of another size before the figure and replay read it.
        self.csv.as_mut().ok_or_else(not_begun)?.write(s)?;
        #[cfg(feature = "plot")]
        self.figure.sample(s);
        if let Some(r) = &mut self.replay {
            r.sample(s);
        }
        Ok(())
    }
    fn end_variant(&mut self, summary: &Summary) -> io::Result<()> {
        // The end of the variant begun last, once, with its own summary: a summary without its
        // CSV is refused.
        let begun = self.begun.last().filter(|_| self.csv.is_some()).ok_or_else(not_begun)?;
        if summary.variant != *begun {
            return Err(not_its_summary(summary, begun));
        }
        let w = self.csv.take().ok_or_else(not_begun)?;
        self.summaries.push(summary.clone());
        w.finish().map(|_| ())
    }
}
