//! The `--reference` grammar.
//!
//! ```text
//! REFERENCE := hold | bus | csv:FILE | PART ('+' PART)*
//! PART      := step:AMPLITUDE_M[@T_S]                 (default T 0)
//!            | ramp:SPEED_M_S[@T_S]
//!            | sine:AMPLITUDE_M:FREQ_HZ[@T_S]
//!            | trapezoid:AMPLITUDE_M:PERIOD_S:RAMP_S[@T_S]
//! ```
//!
//! Positions are offsets from where the actuator is when the loop becomes
//! active; parts add up (`step:0.005@0.5+sine:0.002:5@2`: a 5 mm step at
//! 0.5 s, then ±2 mm at 5 Hz about it from 2 s). `bus` follows
//! `position_setpoint` frames (absolute positions). `csv:FILE` reads
//! `time_s,position_m` rows (offsets, linear between rows) and resamples
//! them at the loop rate before the loop starts.

use std::path::Path;

use anyhow::{bail, Context, Result};
use firmware_model::control::reference::{Basic, Reference};

/// A parsed `--reference`.
#[derive(Debug, Clone, PartialEq)]
pub enum ReferenceSpec {
    /// Built-in parts.
    Program(Reference),
    /// `position_setpoint` frames.
    Bus,
    /// A trajectory resampled at the loop rate: (offset m, velocity m/s) per cycle.
    Table(Vec<(f64, f64)>),
}

fn number(text: &str, what: &str, part: &str) -> Result<f64> {
    let v: f64 = text
        .parse()
        .with_context(|| format!("reference part '{part}': {what} '{text}' is not a number"))?;
    if !v.is_finite() {
        bail!("reference part '{part}': {what} = {v} is not finite");
    }
    Ok(v)
}

fn positive(text: &str, what: &str, part: &str) -> Result<f64> {
    let v = number(text, what, part)?;
    if v <= 0.0 {
        bail!("reference part '{part}': {what} = {v} must be > 0");
    }
    Ok(v)
}

fn parse_part(part: &str) -> Result<Basic> {
    let (body, at_s) = match part.split_once('@') {
        Some((b, t)) => (b, number(t, "start time (s)", part)?),
        None => (part, 0.0),
    };
    let mut fields = body.split(':');
    let kind = fields.next().unwrap_or_default();
    let args: Vec<&str> = fields.collect();
    let expect = |n: usize, usage: &str| -> Result<()> {
        if args.len() != n {
            bail!("reference part '{part}': expected {usage}");
        }
        Ok(())
    };
    Ok(match kind {
        "step" => {
            expect(1, "step:AMPLITUDE_M[@T_S]")?;
            Basic::Step {
                amplitude_m: number(args[0], "amplitude (m)", part)?,
                at_s,
            }
        }
        "ramp" => {
            expect(1, "ramp:SPEED_M_S[@T_S]")?;
            Basic::Ramp {
                speed_m_s: number(args[0], "speed (m/s)", part)?,
                at_s,
            }
        }
        "sine" => {
            expect(2, "sine:AMPLITUDE_M:FREQ_HZ[@T_S]")?;
            Basic::Sine {
                amplitude_m: number(args[0], "amplitude (m)", part)?,
                frequency_hz: positive(args[1], "frequency (Hz)", part)?,
                at_s,
            }
        }
        "trapezoid" => {
            expect(3, "trapezoid:AMPLITUDE_M:PERIOD_S:RAMP_S[@T_S]")?;
            let period_s = positive(args[1], "period (s)", part)?;
            let ramp_s = positive(args[2], "ramp time (s)", part)?;
            if 2.0 * ramp_s > period_s {
                bail!("reference part '{part}': two ramps of {ramp_s} s do not fit a period of {period_s} s");
            }
            Basic::Trapezoid {
                amplitude_m: number(args[0], "amplitude (m)", part)?,
                period_s,
                ramp_s,
                at_s,
            }
        }
        "hold" => Basic::Hold,
        other => bail!(
            "unknown reference '{other}' in '{part}': use hold, bus, csv:FILE, step:A[@T], ramp:V[@T], \
             sine:A:F[@T] or trapezoid:A:P:R[@T], joined with '+'"
        ),
    })
}

/// Parses `--reference`; `loop_hz` resamples a CSV trajectory.
pub fn parse(text: &str, loop_hz: f64) -> Result<ReferenceSpec> {
    let text = text.trim();
    if text == "bus" {
        return Ok(ReferenceSpec::Bus);
    }
    if let Some(path) = text.strip_prefix("csv:") {
        return read_trajectory(Path::new(path), loop_hz).map(ReferenceSpec::Table);
    }
    let mut reference = Reference::HOLD;
    for part in text.split('+') {
        let basic = parse_part(part.trim())?;
        if !reference.push(basic) {
            bail!(
                "reference '{text}' has more than {} parts",
                Reference::MAX_PARTS
            );
        }
    }
    Ok(ReferenceSpec::Program(reference))
}

/// Reads `time_s,position_m` and resamples it every 1/`loop_hz` s.
pub fn read_trajectory(path: &Path, loop_hz: f64) -> Result<Vec<(f64, f64)>> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_path(path)
        .with_context(|| format!("opening reference trajectory {}", path.display()))?;
    let mut points: Vec<(f64, f64)> = Vec::new();
    for (i, record) in reader.records().enumerate() {
        let record = record.with_context(|| format!("{}: row {}", path.display(), i + 1))?;
        let line = record.position().map_or(i as u64 + 1, |p| p.line());
        if i == 0 && record.get(0).is_some_and(|f| f.parse::<f64>().is_err()) {
            continue;
        }
        if record.len() != 2 {
            bail!("{} line {line}: expected time_s,position_m", path.display());
        }
        let t: f64 = record[0].parse().with_context(|| {
            format!(
                "{} line {line}: time_s '{}' is not a number",
                path.display(),
                &record[0]
            )
        })?;
        let x: f64 = record[1].parse().with_context(|| {
            format!(
                "{} line {line}: position_m '{}' is not a number",
                path.display(),
                &record[1]
            )
        })?;
        if let Some(&(pt, _)) = points.last() {
            if t <= pt {
                bail!(
                    "{} line {line}: time_s = {t} does not increase",
                    path.display()
                );
            }
        }
        points.push((t, x));
    }
    if points.len() < 2 {
        bail!("{}: a trajectory needs at least two rows", path.display());
    }
    let dt = 1.0 / loop_hz;
    let end = points[points.len() - 1].0;
    let mut table = Vec::with_capacity((end / dt) as usize + 2);
    let mut j = 0;
    let mut t = points[0].0;
    while t <= end {
        while j + 2 < points.len() && points[j + 1].0 < t {
            j += 1;
        }
        let (t0, x0) = points[j];
        let (t1, x1) = points[j + 1];
        let v = (x1 - x0) / (t1 - t0);
        table.push((x0 + v * (t - t0), v));
        t += dt;
    }
    Ok(table)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grammar() {
        let ReferenceSpec::Program(r) = parse("step:0.005@0.5", 1000.0).unwrap() else {
            panic!()
        };
        assert_eq!(
            r.parts(),
            &[Basic::Step {
                amplitude_m: 0.005,
                at_s: 0.5
            }]
        );
        let ReferenceSpec::Program(r) = parse("step:0.005@0.5+sine:0.002:5@2", 1000.0).unwrap()
        else {
            panic!()
        };
        assert_eq!(r.parts().len(), 2);
        assert_eq!(parse("bus", 1000.0).unwrap(), ReferenceSpec::Bus);
        assert!(matches!(
            parse("hold", 1000.0).unwrap(),
            ReferenceSpec::Program(_)
        ));
    }

    #[test]
    fn errors_name_the_part_and_value() {
        let e = format!("{:#}", parse("sine:0.002:-5", 1000.0).unwrap_err());
        assert!(e.contains("frequency (Hz) = -5 must be > 0"), "{e}");
        let e = format!("{:#}", parse("stp:1", 1000.0).unwrap_err());
        assert!(e.contains("unknown reference 'stp'"), "{e}");
        let e = format!("{:#}", parse("step:abc", 1000.0).unwrap_err());
        assert!(e.contains("amplitude (m) 'abc' is not a number"), "{e}");
    }
}
