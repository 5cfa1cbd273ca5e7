//! The command line's value parsers: each takes the text as typed and
//! returns the value or a message naming the allowed range (clap prints it
//! with the option's name).

use firmware_model::readable::Readable;
use hil_sim::fault_config::{
    Babble, ErrorFrameKind, ErrorInjection, HeartbeatSilence, NodeReset, RigChange, SilentNodes,
};

pub(super) fn parse_error_frame_kind(text: &str) -> Result<ErrorFrameKind, String> {
    ErrorFrameKind::from_name(text).ok_or_else(|| {
        let names: Vec<&str> = ErrorFrameKind::ALL.iter().map(|k| k.name()).collect();
        format!("unknown error class `{text}` (one of {})", names.join(", "))
    })
}

pub(super) fn parse_error_injection(text: &str) -> Result<ErrorInjection, String> {
    text.parse()
}

pub(super) fn parse_heartbeat_silence(text: &str) -> Result<HeartbeatSilence, String> {
    let (node, at) = SilentNodes::split_at_time(text, "sensor@2.5")?;
    let at_s = non_negative(at).map_err(|e| format!("`{text}`: {e}"))?;
    Ok(HeartbeatSilence { at_s, node })
}

pub(super) fn parse_node_reset(text: &str) -> Result<NodeReset, String> {
    text.parse()
}

pub(super) fn parse_rig_change(text: &str) -> Result<RigChange, String> {
    text.parse()
}

pub(super) fn parse_babble(text: &str) -> Result<Babble, String> {
    let (load, rest) = text
        .split_once('@')
        .ok_or_else(|| format!("`{text}`: expected LOAD@S[:D], e.g. 0.5@1:0.5"))?;
    let (at, duration) = match rest.split_once(':') {
        Some((a, d)) => (a, Some(d)),
        None => (rest, None),
    };
    let bus_load = fraction(load).map_err(|e| format!("`{text}`: the load: {e}"))?;
    if bus_load == 0.0 {
        return Err(format!("`{text}`: the load must be > 0"));
    }
    let at_s = non_negative(at).map_err(|e| format!("`{text}`: the start: {e}"))?;
    let mut b = Babble {
        at_s,
        bus_load,
        ..Babble::default()
    };
    if let Some(d) = duration {
        b.duration_s = positive(d).map_err(|e| format!("`{text}`: the duration: {e}"))?;
        if b.duration_s > Babble::MAX_DURATION_S {
            return Err(format!(
                "`{text}`: the duration must be at most {} s",
                Babble::MAX_DURATION_S
            ));
        }
    }
    Ok(b)
}

pub(super) fn parse_babble_id(text: &str) -> Result<u16, String> {
    let value = match text.strip_prefix("0x").or_else(|| text.strip_prefix("0X")) {
        Some(hex) => u16::from_str_radix(hex, 16).ok(),
        None => text.parse().ok(),
    };
    value
        .filter(|id| *id <= 0x7FF)
        .ok_or_else(|| format!("`{text}` is no 11-bit CAN id (0..=0x7ff, decimal or 0x hex)"))
}

/// The longest SYNC period, µs (1 s; a servo loop is far faster).
pub const MAX_SYNC_PERIOD_US: u64 = 1_000_000;
/// The longest receive timeout or feedback delay, ms (one hour).
pub const MAX_WAIT_MS: f64 = hil_sim::fault_config::FaultConfig::MAX_DELAY_S * 1e3;
/// The longest `--duration-s` (about 32 years; leave it out to run until
/// a signal).
pub const MAX_DURATION_S: f64 = 1e9;

/// `text` as a finite number, or a message that says what was typed.
pub(super) fn number(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err("must be a finite number".into()),
        Err(_) => Err("not a number".into()),
    }
}

/// A clap value parser: a finite number > 0.
pub(super) fn positive(text: &str) -> Result<f64, String> {
    let v = number(text)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err("must be > 0".into())
    }
}

/// A clap value parser: a finite number ≥ 0.
pub(super) fn non_negative(text: &str) -> Result<f64, String> {
    let v = number(text)?;
    if v >= 0.0 {
        Ok(v)
    } else {
        Err("must be >= 0".into())
    }
}

/// A clap value parser: a fraction, 0..=1.
pub(super) fn fraction(text: &str) -> Result<f64, String> {
    let v = number(text)?;
    if (0.0..=1.0).contains(&v) {
        Ok(v)
    } else {
        Err("must be a fraction, 0..=1".into())
    }
}

/// A clap value parser: a finite number in (0, `max`].
pub(super) fn positive_up_to(
    max: f64,
) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync {
    move |text| {
        let v = positive(text)?;
        if v <= max {
            Ok(v)
        } else {
            Err(format!("must be at most {max:e}"))
        }
    }
}

/// A clap value parser: a finite number in [0, `max`].
pub(super) fn non_negative_up_to(
    max: f64,
) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync {
    move |text| {
        let v = non_negative(text)?;
        if v <= max {
            Ok(v)
        } else {
            Err(format!("must be at most {max:e}"))
        }
    }
}

/// A clap value parser: a whole number in `lo..=hi` (which fits `T`).
pub(super) fn whole_in<T: TryFrom<u64>>(
    lo: u64,
    hi: u64,
) -> impl Fn(&str) -> Result<T, String> + Clone + Send + Sync {
    move |text| {
        text.trim()
            .parse::<u64>()
            .ok()
            .filter(|v| (lo..=hi).contains(v))
            .and_then(|v| T::try_from(v).ok())
            .ok_or_else(|| format!("must be a whole number in {lo}..={hi}"))
    }
}

/// A number in a message (see [`Readable`]).
pub fn shown(value: f64) -> String {
    Readable(value).to_string()
}

/// A CANopen node id: decimal or `0x` hex, 1..=127.
pub(super) fn parse_node_id(text: &str) -> Result<u8, String> {
    let t = text.trim();
    let parsed = match t.strip_prefix("0x").or_else(|| t.strip_prefix("0X")) {
        Some(hex) => u8::from_str_radix(hex, 16),
        None => t.parse::<u8>(),
    };
    match parsed {
        Ok(id @ 1..=127) => Ok(id),
        _ => Err(format!(
            "`{text}` is not a CANopen node id (1..=127, decimal or 0x hex)"
        )),
    }
}
