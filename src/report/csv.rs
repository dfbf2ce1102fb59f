//! The CSV log of one variant, written row by row as the run produces samples (buffered), with
//! the header and values from the column table. Numbers are written in Rust's shortest
//! round-trip form, so a CSV value reads back as exactly the f64 that was computed: the text of
//! `format!("{x}")` (positional, no exponent), byte for byte, but from ryu's shortest digits laid
//! out in a stack buffer ([`write_f64`]) — no formatting machinery, no allocation per row.

use super::columns::{COLUMNS, Column, RunFeatures, Values};
use crate::engine::Sample;
use crate::error::FieldError;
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
    text: F64Text,
}

impl<W: Write> CsvWriter<W> {
    /// Writes the header; refused with `InvalidInput` for a level count no controller has
    /// ([`RunFeatures::check`]) and for joint names a model would refuse ([`RobotModel::new`]:
    /// a comma, quote or line break would break the header; a name twice, two columns of one
    /// name).
    ///
    /// [`RobotModel::new`]: crate::RobotModel::new
    pub fn new(mut out: W, features: &RunFeatures, joint_names: &[String]) -> io::Result<Self> {
        features.check().map_err(|e| io::Error::new(io::ErrorKind::InvalidInput, e))?;
        for (i, n) in joint_names.iter().enumerate() {
            let reason = if !crate::model::joint_name_is_plain(n) {
                crate::model::joint_name_rule()
            } else if joint_names[..i].contains(n) {
                "the name of another joint (two columns of one name)".to_string()
            } else {
                continue;
            };
            let reason = format!("joint name '{}': {reason}", crate::text::escape(n));
            return Err(io::Error::new(io::ErrorKind::InvalidInput, reason));
        }
        writeln!(out, "{}", header(features, joint_names))?;
        Ok(Self {
            out,
            columns: columns_for(features),
            joints: joint_names.len(),
            levels: features.levels,
            text: F64Text::new(),
        })
    }

    /// Writes one row; a sample of another arm's size (its joint vectors not of the header's
    /// length) is refused with `InvalidInput`.
    pub fn write(&mut self, s: &Sample) -> io::Result<()> {
        check_sample(s, self.joints).map_err(|e| io::Error::new(io::ErrorKind::InvalidInput, e))?;
        let mut first = true;
        let (out, text) = (&mut self.out, &mut self.text);
        each_value(&self.columns, self.joints, self.levels, s, |x| {
            if !first {
                out.write_all(b",")?;
            }
            first = false;
            text.write(out, x)
        })?;
        self.out.write_all(b"\n")
    }

    /// The writer rows go to.
    pub fn get_ref(&self) -> &W {
        &self.out
    }

    /// The writer rows go to, to change (e.g. to clear a buffer).
    pub fn get_mut(&mut self) -> &mut W {
        &mut self.out
    }

    /// Flushes and returns the writer.
    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

/// Calls `f` with every number of the row of `s`, in column order.
fn each_value<E>(columns: &[&Column], joints: usize, levels: usize, s: &Sample, mut f: impl FnMut(f64) -> Result<(), E>) -> Result<(), E> {
    for c in columns {
        match c.values {
            Values::Scalar(g) => f(g(s))?,
            Values::PerJoint(g) => (0..joints).try_for_each(|j| f(g(s, j)))?,
            Values::PerLevel(g) => (0..levels).try_for_each(|k| f(g(s, k)))?,
            Values::PerLevelJoint(g) => (0..levels).try_for_each(|k| (0..joints).try_for_each(|j| f(g(s, k, j))))?,
        }
    }
    Ok(())
}

/// The numbers of one row, in the order [`CsvWriter::write`] writes them; refused for a sample
/// whose joint vectors are not of length `joints`, and for features [`RunFeatures::check`] refuses.
pub fn csv_row_values(features: &RunFeatures, joints: usize, s: &Sample) -> Result<Vec<f64>, FieldError> {
    features.check()?;
    check_sample(s, joints)?;
    let mut v = Vec::new();
    let _ = each_value::<()>(&columns_for(features), joints, features.levels, s, |x| {
        v.push(x);
        Ok(())
    });
    Ok(v)
}

/// The joint vectors the per-joint columns read have `joints` entries.
fn check_sample(s: &Sample, joints: usize) -> Result<(), FieldError> {
    let c = &s.control;
    let levels = c.levels.iter().map(|l| ("control.levels.torque", l.torque.len()));
    let vectors = [
        ("q", s.q.len()),
        ("qd", s.qd.len()),
        ("tau_ext", s.tau_ext.len()),
        ("control.torque", c.torque.len()),
        ("control.law_torque", c.law_torque.len()),
        ("control.external_torque_estimate", c.external_torque_estimate.len()),
    ];
    match vectors.into_iter().chain(levels).find(|(_, len)| *len != joints) {
        Some((field, len)) => Err(FieldError::new(
            format!("sample.{field}"),
            format!("has {len} entries; the rows have {joints} joints"),
        )),
        None => Ok(()),
    }
}

/// True if `x`'s exact decimal expansion has at most 18 significant digits — the only case in
/// which it can lie exactly halfway between two shortest candidates of 16 or 17 digits. ryu then
/// picks the even digit and `Display` may not (89539950982745.125: ryu `…745.12`, `Display`
/// `…745.13`), so these go through `Display`. `x = n·2^e` with n odd: an integer (e ≥ 0), or
/// `n·5^k / 10^k` with k = −e, whose digits are those of `n·5^k` (more than 18 once k > 27).
fn may_tie(x: f64) -> bool {
    let bits = x.to_bits();
    let biased = ((bits >> 52) & 0x7ff) as i32;
    if biased == 0 {
        // Zero (ryu writes it) or subnormal (k ≥ 1074).
        return false;
    }
    let mut n = (bits & ((1 << 52) - 1)) | (1 << 52);
    let zeros = n.trailing_zeros();
    n >>= zeros;
    let e = biased - 1075 + zeros as i32;
    if e >= 0 {
        return true;
    }
    let k = (-e) as u32;
    k <= 27 && u128::from(n) * 5u128.pow(k) < 10u128.pow(18)
}

/// Writes `x` as `format!("{x}")` does (the shortest digits that read back as `x`, positional:
/// `0.0000001`, `1000000000000000000000`, `-0`, `NaN`, `inf`).
pub fn write_f64(out: &mut impl Write, x: f64) -> io::Result<()> {
    F64Text::new().write(out, x)
}

/// The longest positional f64: `-0.` and 323 zeros before the digits of 5e-324, or 309 digits
/// of 1.8e308.
const F64_TEXT: usize = 400;

/// The buffer one number's text is laid out in (a writer keeps one).
#[derive(Clone)]
struct F64Text {
    ryu: ryu::Buffer,
    out: [u8; F64_TEXT],
}

impl F64Text {
    fn new() -> Self {
        Self {
            ryu: ryu::Buffer::new(),
            out: [0; F64_TEXT],
        }
    }

    fn write(&mut self, out: &mut impl Write, x: f64) -> io::Result<()> {
        if x.is_finite() && may_tie(x) {
            write!(out, "{x}")
        } else {
            out.write_all(self.format(x))
        }
    }

    /// ryu's shortest digits `d₁…d_m` and decimal exponent (value `0.d₁…d_m × 10^k`), laid
    /// out positionally as `Display` lays them out.
    fn format(&mut self, x: f64) -> &[u8] {
        if x.is_nan() {
            return b"NaN";
        }
        if x.is_infinite() {
            return if x > 0.0 { b"inf" } else { b"-inf" };
        }
        let text = self.ryu.format_finite(x).as_bytes();
        let (negative, text) = match text.split_first() {
            Some((b'-', rest)) => (true, rest),
            _ => (false, text),
        };
        let (mantissa, exponent) = match text.iter().position(|&c| c == b'e') {
            Some(e) => (&text[..e], parse_exponent(&text[e + 1..])),
            None => (text, 0),
        };
        // The digits without the point, and where the point sat.
        let mut digits = [0u8; 32];
        let (mut len, mut point) = (0, None);
        for &c in mantissa {
            if c == b'.' {
                point = Some(len);
            } else {
                digits[len] = c;
                len += 1;
            }
        }
        let mut k = point.unwrap_or(len) as i32 + exponent;
        let mut digits = &digits[..len];
        while let [b'0', rest @ ..] = digits {
            digits = rest;
            k -= 1;
        }
        while let [rest @ .., b'0'] = digits {
            digits = rest;
        }
        let mut at = 0;
        let mut push = |out: &mut [u8; F64_TEXT], bytes: &[u8]| {
            out[at..at + bytes.len()].copy_from_slice(bytes);
            at += bytes.len();
        };
        if negative {
            push(&mut self.out, b"-");
        }
        if digits.is_empty() {
            push(&mut self.out, b"0");
        } else if k <= 0 {
            push(&mut self.out, b"0.");
            for _ in 0..-k {
                push(&mut self.out, b"0");
            }
            push(&mut self.out, digits);
        } else if k as usize >= digits.len() {
            push(&mut self.out, digits);
            for _ in digits.len()..k as usize {
                push(&mut self.out, b"0");
            }
        } else {
            let (int, frac) = digits.split_at(k as usize);
            push(&mut self.out, int);
            push(&mut self.out, b".");
            push(&mut self.out, frac);
        }
        &self.out[..at]
    }
}

fn parse_exponent(text: &[u8]) -> i32 {
    let (sign, digits) = match text.split_first() {
        Some((b'-', rest)) => (-1, rest),
        _ => (1, text),
    };
    sign * digits.iter().fold(0i32, |e, &d| 10 * e + i32::from(d - b'0'))
}

#[cfg(test)]
mod tests {
    use super::F64Text;

    fn same(x: f64) {
        let mut t = Vec::new();
        super::write_f64(&mut t, x).unwrap();
        assert_eq!(std::str::from_utf8(&t).unwrap(), format!("{x}"), "{x:e} ({:#x})", x.to_bits());
        if !super::may_tie(x) {
            // The fast path itself, not the fallback.
            assert_eq!(F64Text::new().format(x), t.as_slice());
        }
    }

    #[test]
    fn numbers_read_as_display_writes_them() {
        for x in [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.1,
            1e-7,
            1.2803840832020796e-7,
            123456.789,
            1e15,
            1e16,
            1e21,
            1e22,
            f64::MAX,
            f64::MIN_POSITIVE,
            5e-324,
            -5e-324,
            f64::EPSILON,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            0.3,
            2.0f64.powi(53),
            9007199254740993.0,
        ] {
            same(x);
        }
        // Random bit patterns (every exponent), and random numbers of the sizes a log holds.
        let mut s = 0x2545F4914F6CDD1Du64;
        for _ in 0..1_000_000 {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            same(f64::from_bits(s));
            same((s >> 11) as f64 / (1u64 << 53) as f64 * 10f64.powi((s % 40) as i32 - 20));
            // Few fractional bits: the numbers where ties live, on both sides of the test.
            same((s >> (11 + s % 40)) as f64 / (1u64 << (s % 12)) as f64);
        }
        // How rare the fallback is among numbers of the sizes a log holds.
        let slow = (0..100_000).filter(|i| super::may_tie((*i as f64 + 0.37) * 1.234567e-3)).count();
        assert!(slow < 10, "{slow}");
    }
}
