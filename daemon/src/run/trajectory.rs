//! `--reference csv:FILE`: a position trajectory read before the loop
//! starts and interpolated on the real-time thread.
//!
//! The file's rows are kept as they are (time, offset) and sampled at each
//! active cycle's time by a cursor that only moves forward, so what stays
//! resident is proportional to the file, never to the time it spans (a
//! two-row file to t = 10⁵ s is two rows, not 10⁸ samples), and the file
//! itself may have at most [`MAX_ROWS`] rows.

use std::path::Path;

use anyhow::{bail, Context, Result};

/// The most rows a trajectory file may have (16 bytes each in memory).
pub const MAX_ROWS: usize = 1 << 22;

/// The columns a trajectory file has, in order; a header, when the first
/// row has one, must name exactly these.
pub const HEADER: [&str; 2] = ["time_s", "position_m"];

/// Rows of (time since activation s, offset m), times strictly increasing.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    points: Vec<(f64, f64)>,
}

/// Where a sampling run through a [`Trajectory`] is; starts at the first
/// segment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Cursor {
    segment: usize,
}

impl Trajectory {
    /// The rows.
    pub fn points(&self) -> &[(f64, f64)] {
        &self.points
    }

    /// (offset m, velocity m/s) at `t_s` since activation: linear between
    /// rows, the first row's offset before it and the last row's after it
    /// (velocity 0 outside). `t_s` must not decrease between calls with
    /// the same cursor. Allocation-free, O(1) amortized.
    pub fn sample(&self, cursor: &mut Cursor, t_s: f64) -> (f64, f64) {
        // No index below can fail: `read` keeps at least two rows with
        // increasing times, and the loop stops at the segment that holds
        // `t_s` (< the last time), so `segment + 1` stays a row.
        let p = &self.points;
        let (first, last) = (p[0], p[p.len() - 1]);
        if t_s <= first.0 {
            return (first.1, 0.0);
        }
        if t_s >= last.0 {
            return (last.1, 0.0);
        }
        while p[cursor.segment + 1].0 < t_s {
            cursor.segment += 1;
        }
        let (t0, x0) = p[cursor.segment];
        let (t1, x1) = p[cursor.segment + 1];
        let v = (x1 - x0) / (t1 - t0);
        (x0 + v * (t_s - t0), v)
    }

    /// Reads `time_s,position_m` rows (`#` comments; an optional header
    /// naming exactly those columns); times must be >= 0 and increase,
    /// offsets stay within ± `position_limit_m`. Errors name the file, the
    /// line and the value.
    pub fn read(path: &Path, position_limit_m: f64) -> Result<Trajectory> {
        let shown = path.display();
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(false)
            .trim(csv::Trim::All)
            .comment(Some(b'#'))
            .flexible(true)
            .from_path(path)
            .with_context(|| format!("opening reference trajectory {shown}"))?;
        let mut points: Vec<(f64, f64)> = Vec::new();
        for (i, record) in reader.records().enumerate() {
            let record = record.with_context(|| format!("{shown}: row {}", i + 1))?;
            let line = record.position().map_or(i as u64 + 1, |p| p.line());
            if i == 0 && record.get(0).is_some_and(|f| f.parse::<f64>().is_err()) {
                check_header(&record, path)?;
                continue;
            }
            if record.len() != 2 {
                bail!(
                    "{shown} line {line}: expected 2 columns time_s,position_m, found {}",
                    record.len()
                );
            }
            if points.len() == MAX_ROWS {
                bail!("{shown}: more than {MAX_ROWS} rows; a trajectory may have at most {MAX_ROWS} rows (thin it out, the loop interpolates linearly between rows)");
            }
            let number = |column: usize| -> Result<f64> {
                let name = HEADER[column];
                let text = &record[column];
                let v: f64 = text.parse().with_context(|| {
                    format!("{shown} line {line}: {name} '{text}' is not a number")
                })?;
                if !v.is_finite() {
                    bail!("{shown} line {line}: {name} = {v} is not finite");
                }
                Ok(v)
            };
            let (t, x) = (number(0)?, number(1)?);
            check_row(&points, (t, x), position_limit_m)
                .with_context(|| format!("{shown} line {line}"))?;
            points.push((t, x));
        }
        if points.len() < 2 {
            bail!("{shown}: a trajectory needs at least two rows");
        }
        Ok(Trajectory { points })
    }
}

fn check_header(record: &csv::StringRecord, path: &Path) -> Result<()> {
    let names: Vec<&str> = record.iter().collect();
    if names != HEADER {
        bail!(
            "{}: the header names the columns `{}`, a --reference trajectory has `{}` \
             (positions of the actuator in m, offsets from where the loop becomes active)",
            path.display(),
            names.join(","),
            HEADER.join(",")
        );
    }
    Ok(())
}

fn check_row(points: &[(f64, f64)], (t, x): (f64, f64), position_limit_m: f64) -> Result<()> {
    if t < 0.0 {
        bail!("time_s = {t} is before the loop becomes active (must be >= 0)");
    }
    if x.abs() > position_limit_m {
        bail!(
            "position_m = {x} m is beyond control.position_limit_m = {position_limit_m} m \
             (offsets from the position where the loop becomes active)"
        );
    }
    if let Some(&(pt, _)) = points.last() {
        if t <= pt {
            bail!("time_s = {t} does not increase (previous row {pt})");
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trajectory(points: &[(f64, f64)]) -> Trajectory {
        Trajectory {
            points: points.to_vec(),
        }
    }

    #[test]
    fn samples_are_linear_between_rows_and_held_outside() {
        let t = trajectory(&[(0.5, 0.0), (1.5, 0.002), (2.0, -0.001)]);
        let mut c = Cursor::default();
        assert_eq!(t.sample(&mut c, 0.0), (0.0, 0.0));
        let (x, v) = t.sample(&mut c, 1.0);
        assert!((x - 0.001).abs() < 1e-15 && (v - 0.002).abs() < 1e-15);
        let (x, v) = t.sample(&mut c, 1.75);
        assert!((x - 0.0005).abs() < 1e-15 && (v + 0.006).abs() < 1e-15);
        assert_eq!(t.sample(&mut c, 1e9), (-0.001, 0.0));
    }
}
