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
//! `time_s,position_m` rows ([`crate::run::trajectory`]).
//!
//! Everything is checked here, before the socket opens, against what the
//! loop and the rig can do ([`Limits`]): numbers finite, start times ≥ 0,
//! frequencies below the loop's Nyquist rate, offsets within
//! `control.position_limit_m`, ramps no faster than the rig moves (Eq. 50).

use std::path::Path;

use anyhow::{bail, Context, Result};
use firmware_model::control::config::ControlConfig;
use firmware_model::control::reference::{Basic, Reference};
use firmware_model::rig_file::RigFile;

use crate::run::shown;
use crate::run::trajectory::Trajectory;

/// A parsed `--reference`.
#[derive(Debug, Clone, PartialEq)]
pub enum ReferenceSpec {
    /// Built-in parts.
    Program(Reference),
    /// `position_setpoint` frames.
    Bus,
    /// A `csv:FILE` trajectory.
    Trajectory(Trajectory),
}

/// What a reference must stay within.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// `control.loop_hz`: frequencies must stay below half of it.
    pub loop_hz: f64,
    /// `control.position_limit_m`: offsets must stay within ± this.
    pub position_limit_m: f64,
    /// The rig's fastest piston speed (Eq. 50), m/s: the fastest ramp.
    pub max_speed_m_s: f64,
}

impl Limits {
    /// The limits of a configuration on a rig.
    pub fn of(control: &ControlConfig, rig: &RigFile) -> Limits {
        Limits {
            loop_hz: control.loop_hz,
            position_limit_m: control.position_limit_m,
            max_speed_m_s: rig.hydraulics.max_piston_speed_m_s(),
        }
    }

    fn nyquist_hz(&self) -> f64 {
        0.5 * self.loop_hz
    }
}

/// How far and how fast a reference goes: what the limits of a reloaded
/// configuration must still allow (the loop rate cannot change).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reach {
    /// The farthest offset from the position at activation, m (ramps
    /// aside; see [`peak_offset_m`]).
    pub peak_offset_m: f64,
    /// The fastest ramp, m/s (0: none).
    pub fastest_ramp_m_s: f64,
}

impl Reach {
    /// Refuses a reference that goes beyond `limits`.
    pub fn check(&self, limits: &Limits) -> Result<()> {
        if self.peak_offset_m > limits.position_limit_m {
            bail!(
                "it reaches {} m from the position at activation, beyond \
                 control.position_limit_m = {} m (a position fault)",
                shown(self.peak_offset_m),
                limits.position_limit_m
            );
        }
        if self.fastest_ramp_m_s > limits.max_speed_m_s {
            bail!(
                "it ramps at {} m/s, faster than the rig can move, {:.4} m/s (Eq. 50)",
                shown(self.fastest_ramp_m_s),
                limits.max_speed_m_s
            );
        }
        Ok(())
    }
}

impl ReferenceSpec {
    /// The lowest and highest offsets from the position at activation, m
    /// (ramps aside; `bus`: none, its setpoints are absolute).
    pub fn offset_range_m(&self) -> (f64, f64) {
        match self {
            ReferenceSpec::Program(r) => offset_range_m(r.parts()),
            ReferenceSpec::Bus => (0.0, 0.0),
            ReferenceSpec::Trajectory(t) => t.points().iter().fold((0.0, 0.0), |(lo, hi), p| {
                (f64::min(lo, p.1), f64::max(hi, p.1))
            }),
        }
    }

    /// Refuses a reference that, started from `position_m` (the control
    /// socket's references start from the measured position), would take
    /// the actuator beyond ± `control.position_limit_m` (ramps aside).
    pub fn check_from(&self, position_m: f64, limits: &Limits) -> Result<()> {
        let (lowest, highest) = self.offset_range_m();
        for end in [position_m + lowest, position_m + highest] {
            if end.abs() > limits.position_limit_m {
                bail!(
                    "from the measured position {:.6} m it would reach {:.6} m, beyond \
                     control.position_limit_m = {} m (a position fault)",
                    position_m,
                    end,
                    limits.position_limit_m
                );
            }
        }
        Ok(())
    }

    /// How far and how fast this reference goes (`bus`: nowhere; the
    /// setpoints are checked as they arrive).
    pub fn reach(&self) -> Reach {
        match self {
            ReferenceSpec::Program(r) => Reach {
                peak_offset_m: peak_offset_m(r.parts()),
                fastest_ramp_m_s: r
                    .parts()
                    .iter()
                    .map(|p| match *p {
                        Basic::Ramp { speed_m_s, .. } => speed_m_s.abs(),
                        _ => 0.0,
                    })
                    .fold(0.0, f64::max),
            },
            ReferenceSpec::Bus => Reach {
                peak_offset_m: 0.0,
                fastest_ramp_m_s: 0.0,
            },
            ReferenceSpec::Trajectory(t) => Reach {
                peak_offset_m: t.points().iter().map(|p| p.1.abs()).fold(0.0, f64::max),
                fastest_ramp_m_s: 0.0,
            },
        }
    }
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
        bail!("reference part '{part}': {what} = {} must be > 0", shown(v));
    }
    Ok(v)
}

fn amplitude(text: &str, part: &str, limits: &Limits) -> Result<f64> {
    let v = number(text, "amplitude (m)", part)?;
    if v.abs() > limits.position_limit_m {
        bail!(
            "reference part '{part}': amplitude (m) = {} is beyond control.position_limit_m = {} m \
             (a position fault)",
            shown(v),
            limits.position_limit_m
        );
    }
    Ok(v)
}

fn below_nyquist(frequency_hz: f64, part: &str, limits: &Limits) -> Result<()> {
    if frequency_hz >= limits.nyquist_hz() {
        bail!(
            "reference part '{part}': frequency (Hz) = {} is at or above the loop's Nyquist rate, \
             control.loop_hz / 2 = {} Hz",
            shown(frequency_hz),
            limits.nyquist_hz()
        );
    }
    Ok(())
}

fn parse_part(part: &str, limits: &Limits) -> Result<Basic> {
    let (body, at_s) = match part.split_once('@') {
        Some((b, t)) => (b, number(t, "start time (s)", part)?),
        None => (part, 0.0),
    };
    if at_s < 0.0 {
        bail!(
            "reference part '{part}': start time (s) = {} must be >= 0 (times count from when the loop becomes active)",
            shown(at_s)
        );
    }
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
                amplitude_m: amplitude(args[0], part, limits)?,
                at_s,
            }
        }
        "ramp" => {
            expect(1, "ramp:SPEED_M_S[@T_S]")?;
            let speed_m_s = number(args[0], "speed (m/s)", part)?;
            if speed_m_s.abs() > limits.max_speed_m_s {
                bail!(
                    "reference part '{part}': speed (m/s) = {} is faster than the rig can move, \
                     {:.4} m/s (Eq. 50: full stroke, no load)",
                    shown(speed_m_s),
                    limits.max_speed_m_s
                );
            }
            Basic::Ramp { speed_m_s, at_s }
        }
        "sine" => {
            expect(2, "sine:AMPLITUDE_M:FREQ_HZ[@T_S]")?;
            let amplitude_m = amplitude(args[0], part, limits)?;
            let frequency_hz = positive(args[1], "frequency (Hz)", part)?;
            below_nyquist(frequency_hz, part, limits)?;
            Basic::Sine {
                amplitude_m,
                frequency_hz,
                at_s,
            }
        }
        "trapezoid" => {
            expect(3, "trapezoid:AMPLITUDE_M:PERIOD_S:RAMP_S[@T_S]")?;
            let amplitude_m = amplitude(args[0], part, limits)?;
            let period_s = positive(args[1], "period (s)", part)?;
            let ramp_s = positive(args[2], "ramp time (s)", part)?;
            if 2.0 * ramp_s > period_s {
                bail!("reference part '{part}': two ramps of {ramp_s} s do not fit a period of {period_s} s");
            }
            if period_s <= 2.0 / limits.loop_hz {
                bail!(
                    "reference part '{part}': period (s) = {} is not longer than two loop cycles, \
                     2 / control.loop_hz = {} s (the Nyquist rate)",
                    shown(period_s),
                    2.0 / limits.loop_hz
                );
            }
            Basic::Trapezoid {
                amplitude_m,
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

/// The lowest and highest offsets the parts can take the position to from
/// where the loop became active, m (ramps aside): the steps' running sum
/// at its extremes (exact), widened by every oscillating part's amplitude
/// (a bound: they may not peak together). The range holds 0.
fn offset_range_m(parts: &[Basic]) -> (f64, f64) {
    let mut steps: Vec<(f64, f64)> = parts
        .iter()
        .filter_map(|p| match *p {
            Basic::Step { amplitude_m, at_s } => Some((at_s, amplitude_m)),
            _ => None,
        })
        .collect();
    steps.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut sum = 0.0f64;
    let (mut lowest, mut highest) = (0.0f64, 0.0f64);
    for (i, (at_s, a)) in steps.iter().enumerate() {
        sum += a;
        // Steps at the same instant count once, together.
        if steps.get(i + 1).map_or(true, |next| next.0 != *at_s) {
            lowest = lowest.min(sum);
            highest = highest.max(sum);
        }
    }
    let oscillating: f64 = parts
        .iter()
        .map(|p| match *p {
            Basic::Sine { amplitude_m, .. } | Basic::Trapezoid { amplitude_m, .. } => {
                amplitude_m.abs()
            }
            _ => 0.0,
        })
        .sum();
    (lowest - oscillating, highest + oscillating)
}

/// The farthest the parts can take the position from where the loop
/// became active, m (ramps aside; see [`offset_range_m`]).
fn peak_offset_m(parts: &[Basic]) -> f64 {
    let (lowest, highest) = offset_range_m(parts);
    highest.max(-lowest)
}

/// Parses `--reference` and checks it against `limits`.
pub fn parse(text: &str, limits: &Limits) -> Result<ReferenceSpec> {
    let text = text.trim();
    if text == "bus" {
        return Ok(ReferenceSpec::Bus);
    }
    if let Some(path) = text.strip_prefix("csv:") {
        return Trajectory::read(Path::new(path), limits.position_limit_m)
            .map(ReferenceSpec::Trajectory);
    }
    let mut reference = Reference::HOLD;
    for part in text.split('+') {
        let basic = parse_part(part.trim(), limits)?;
        if !reference.push(basic) {
            bail!(
                "reference '{text}' has more than {} parts",
                Reference::MAX_PARTS
            );
        }
    }
    let spec = ReferenceSpec::Program(reference);
    spec.reach()
        .check(limits)
        .with_context(|| format!("reference '{text}'"))?;
    Ok(spec)
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIMITS: Limits = Limits {
        loop_hz: 1000.0,
        position_limit_m: 0.045,
        max_speed_m_s: 0.5,
    };

    #[test]
    fn grammar() {
        let ReferenceSpec::Program(r) = parse("step:0.005@0.5", &LIMITS).unwrap() else {
            panic!()
        };
        assert_eq!(
            r.parts(),
            &[Basic::Step {
                amplitude_m: 0.005,
                at_s: 0.5
            }]
        );
        let ReferenceSpec::Program(r) = parse("step:0.005@0.5+sine:0.002:5@2", &LIMITS).unwrap()
        else {
            panic!()
        };
        assert_eq!(r.parts().len(), 2);
        assert_eq!(parse("bus", &LIMITS).unwrap(), ReferenceSpec::Bus);
        assert!(matches!(
            parse("hold", &LIMITS).unwrap(),
            ReferenceSpec::Program(_)
        ));
    }

    #[test]
    fn a_reference_from_a_position_stays_within_the_limit() {
        let from = |text: &str, position_m: f64| {
            parse(text, &LIMITS)
                .unwrap()
                .check_from(position_m, &LIMITS)
                .map_err(|e| e.to_string())
        };
        // Steps add up over time: +30 mm then -40 mm from +20 mm reaches
        // +50 mm (beyond 45) on the way; the same from -10 mm stays within.
        let e = from("step:0.03+step:-0.04@1", 0.02).unwrap_err();
        assert!(e.contains("reach 0.050000 m"), "{e}");
        from("step:0.03+step:-0.04@1", -0.01).unwrap();
        let e = from("step:0.03+step:-0.04@1", -0.036).unwrap_err();
        assert!(e.contains("reach -0.046000 m"), "{e}");
        // Back towards the middle from near the limit is allowed.
        from("step:-0.04", 0.044).unwrap();
        let e = from("sine:0.002:5", -0.044).unwrap_err();
        assert!(e.contains("reach -0.046000 m"), "{e}");
        from("bus", 0.044).unwrap();
    }

    #[test]
    fn errors_name_the_part_and_value() {
        let e = format!("{:#}", parse("sine:0.002:-5", &LIMITS).unwrap_err());
        assert!(e.contains("frequency (Hz) = -5 must be > 0"), "{e}");
        let e = format!("{:#}", parse("stp:1", &LIMITS).unwrap_err());
        assert!(e.contains("unknown reference 'stp'"), "{e}");
        let e = format!("{:#}", parse("step:abc", &LIMITS).unwrap_err());
        assert!(e.contains("amplitude (m) 'abc' is not a number"), "{e}");
    }
}
