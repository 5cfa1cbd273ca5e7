//! SIGHUP's reload: the config read again, `[control]` and the rig
//! applied (checked against the running reference), every other table
//! that changed named in a warning (those take effect at the next start).

use anyhow::{Context, Result};
use firmware_model::control::config::ControlConfig;
use firmware_model::control::schedule::Schedule;
use firmware_model::rig_file::RigFile;
use tracing::warn;

use crate::run::config::{self, Loaded, ServodConfig};
use crate::run::reference_arg::{Limits, Reach};
use crate::run::schedule_for;

/// The tables of the config that a reload does not apply (they take
/// effect when servod starts), of those that changed from `was` to `now`.
fn not_reloaded(was: &ServodConfig, now: &ServodConfig) -> Vec<&'static str> {
    // Every table by name, so that a new one has to be placed: applied by
    // the reload (as `rig` and `control`) or listed here.
    let ServodConfig {
        rig: _,
        control: _,
        can,
        nodes,
        realtime,
        canopen,
        control_socket,
        metrics,
        model_tracking,
    } = now;
    [
        ("[can]", was.can != *can),
        ("[nodes]", was.nodes != *nodes),
        ("[realtime]", was.realtime != *realtime),
        ("[canopen]", was.canopen != *canopen),
        ("[control_socket]", was.control_socket != *control_socket),
        ("[metrics]", was.metrics != *metrics),
        ("[model_tracking]", was.model_tracking != *model_tracking),
    ]
    .into_iter()
    .filter_map(|(name, differs)| differs.then_some(name))
    .collect()
}

/// Re-reads the config (and its rig, or the `--rig` given at start):
/// the new control settings, their schedule and the rig that later
/// re-schedules (supply drift) must use. Only `[control]` and the rig
/// are applied; a change to any other table is named in a warning.
pub(super) fn reload(
    loaded: &Loaded,
    running: &ControlConfig,
    reach: &Reach,
) -> Result<(ControlConfig, Schedule, RigFile)> {
    let Some(path) = loaded.path.as_deref() else {
        anyhow::bail!("servod was started without --config: nothing to reload");
    };
    let fresh = config::load(Some(path), loaded.rig_override.as_deref())?;
    if fresh.config.control.loop_hz != running.loop_hz {
        anyhow::bail!(
            "control.loop_hz changed from {} to {}: the loop rate cannot change while running; restart servod",
            running.loop_hz,
            fresh.config.control.loop_hz
        );
    }
    reach
        .check(&Limits::of(&fresh.config.control, &fresh.rig))
        .context("the running --reference does not fit the new configuration")?;
    let schedule = schedule_for(&fresh.rig, &fresh.config.control, None)?;
    let ignored = not_reloaded(&loaded.config, &fresh.config);
    if !ignored.is_empty() {
        warn!(
            "reload: {} changed in {}; a reload applies [control] and the rig only, \
             the rest takes effect when servod restarts",
            ignored.join(", "),
            path.display()
        );
    }
    Ok((fresh.config.control, schedule, fresh.rig))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reload_that_the_running_reference_leaves_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("servod.toml");
        std::fs::write(&path, "").unwrap();
        let loaded = config::load(Some(&path), None).unwrap();
        let running = loaded.config.control;
        let reach = Reach {
            peak_offset_m: 0.04,
            fastest_ramp_m_s: 0.0,
        };
        reload(&loaded, &running, &reach).unwrap();
        std::fs::write(&path, "[control]\nposition_limit_m = 0.03\n").unwrap();
        assert!(not_reloaded(
            &loaded.config,
            &config::load(Some(&path), None).unwrap().config
        )
        .is_empty());
        let e = format!("{:#}", reload(&loaded, &running, &reach).unwrap_err());
        assert!(
            e.contains("does not fit") && e.contains("0.04 m") && e.contains("= 0.03 m"),
            "{e}"
        );
    }

    #[test]
    fn a_reload_names_the_tables_it_does_not_apply() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("servod.toml");
        std::fs::write(&path, "").unwrap();
        let was = config::load(Some(&path), None).unwrap().config;
        std::fs::write(
            &path,
            "[realtime]\ncpu_dma_latency_us = 10\n[model_tracking]\ndrift_fraction = 0.5\n\
             [control]\nposition_limit_m = 0.03\n",
        )
        .unwrap();
        let now = config::load(Some(&path), None).unwrap().config;
        assert_eq!(not_reloaded(&was, &now), ["[realtime]", "[model_tracking]"]);
    }
}
