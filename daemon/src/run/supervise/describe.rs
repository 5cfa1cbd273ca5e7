//! What a record says about its run besides the cycles: the MCAP
//! record's metadata.

use anyhow::{Context, Result};

use firmware_model::control::schedule::Schedule;

use crate::run::config::Loaded;
use crate::run::telemetry::Telemetry;

/// The MCAP record's metadata: the configuration file (as it reads when
/// the record starts), the running schedule and reference (nothing for a
/// CSV record).
pub(super) fn describe_run(
    telemetry: &mut Telemetry,
    loaded: &Loaded,
    s: &Schedule,
    reference_text: &str,
) -> Result<()> {
    let mut config = std::collections::BTreeMap::new();
    if let Some(path) = loaded.path.as_deref() {
        config.insert("path".to_string(), path.display().to_string());
        config.insert(
            "toml".to_string(),
            std::fs::read_to_string(path)
                .with_context(|| format!("reading {} for the record", path.display()))?,
        );
    }
    if let Some(rig) = loaded.rig_override.as_deref() {
        config.insert("rig".to_string(), rig.display().to_string());
    }
    config.insert(
        "loop_hz".to_string(),
        loaded.config.control.loop_hz.to_string(),
    );
    telemetry.mcap_metadata("servod.config", config)?;
    let schedule = [
        ("gain_a_per_m", s.gain_a_per_m),
        ("kv_per_s", s.kv_per_s),
        ("tv_s", s.tv_s),
        ("m_omega", s.m_omega),
        ("kp", s.kp),
        ("supply_pressure_pa", s.supply_pressure_pa),
        ("closed_loop_time_constant_s", s.closed_loop_time_constant_s),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v.to_string()))
    .collect();
    telemetry.mcap_metadata("servod.schedule", schedule)?;
    telemetry.mcap_metadata(
        "servod.reference",
        [("spec".to_string(), reference_text.to_string())].into(),
    )
}
