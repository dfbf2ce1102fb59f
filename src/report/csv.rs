//! The CSV log of one variant, written row by row as the run produces samples (buffered), with
//! the header and values from the column table. Numbers are written in Rust's shortest
//! round-trip form, so a CSV value reads back as exactly the f64 that was computed.

use super::columns::{COLUMNS, Column, RunFeatures, Values};
use crate::engine::Sample;
use std::io::{self, Write};

/// The columns a run writes, in order.
pub fn columns_for(features: &RunFeatures) -> Vec<&'static Column> {
    COLUMNS.iter().filter(|c| c.when.applies(features)).collect()
}

/// The CSV header line (without the newline).
pub fn header(features: &RunFeatures, joint_names: &[String]) -> String {
    let mut names = Vec::new();
    for c in columns_for(features) {
        match c.values {
            Values::Scalar(_) => names.push(c.name.to_string()),
            Values::PerJoint(_) => names.extend(joint_names.iter().map(|j| format!("{}_{j}", c.name))),
            Values::PerLevel(_) => names.extend((1..=features.levels).map(|k| c.name.replace("<k>", &k.to_string()))),
            Values::PerLevelJoint(_) => {
                for k in 1..=features.levels {
                    let name = c.name.replace("<k>", &k.to_string());
                    names.extend(joint_names.iter().map(|j| format!("{name}_{j}")));
                }
            }
        }
    }
    names.join(",")
}

/// Writes samples as CSV rows to `W` (give it a `BufWriter`).
pub struct CsvWriter<W: Write> {
    out: W,
    columns: Vec<&'static Column>,
    joints: usize,
    levels: usize,
}

impl<W: Write> CsvWriter<W> {
    /// Writes the header.
    pub fn new(mut out: W, features: &RunFeatures, joint_names: &[String]) -> io::Result<Self> {
        writeln!(out, "{}", header(features, joint_names))?;
        Ok(Self {
            out,
            columns: columns_for(features),
            joints: joint_names.len(),
            levels: features.levels,
        })
    }

    /// Writes one row.
    pub fn write(&mut self, s: &Sample) -> io::Result<()> {
        let mut first = true;
        for c in &self.columns {
            match c.values {
                Values::Scalar(f) => {
                    write_value(&mut self.out, &mut first, f(s))?;
                }
                Values::PerJoint(f) => {
                    for j in 0..self.joints {
                        write_value(&mut self.out, &mut first, f(s, j))?;
                    }
                }
                Values::PerLevel(f) => {
                    for k in 0..self.levels {
                        write_value(&mut self.out, &mut first, f(s, k))?;
                    }
                }
                Values::PerLevelJoint(f) => {
                    for k in 0..self.levels {
                        for j in 0..self.joints {
                            write_value(&mut self.out, &mut first, f(s, k, j))?;
                        }
                    }
                }
            }
        }
        self.out.write_all(b"\n")
    }

    /// Flushes and returns the writer.
    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

fn write_value(out: &mut impl Write, first: &mut bool, x: f64) -> io::Result<()> {
    if !*first {
        out.write_all(b",")?;
    }
    *first = false;
    write!(out, "{x}")
}
