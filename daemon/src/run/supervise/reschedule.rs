//! Re-scheduling while the loop runs: on a drift of the measured supply
//! pressure (a schedule computed again for it), and on a drift of the
//! online model estimate (`[model_tracking]`,
//! `firmware_model::control::tracking`; the tracker is fed by the
//! telemetry's drain): its estimate is compared with the schedule's K_v
//! and T_v, drift is logged once per episode, and with `reschedule` a
//! schedule retuned for the estimate is handed to the loop.

use firmware_model::control::config::ControlConfig;
use firmware_model::control::schedule::Schedule;
use firmware_model::control::tracking::{Tracker, TrackerConfig};
use tracing::{info, warn};

use super::Supervisor;
use crate::run::config::ModelTrackingConfig;
use crate::run::{log_schedule, schedule_for};

/// The tracker of `[model_tracking]` for a loop of `control`, starting at
/// `schedule`'s model; none when disabled.
pub(super) fn tracker(
    tracking: &ModelTrackingConfig,
    control: &ControlConfig,
    schedule: &Schedule,
) -> Option<Tracker> {
    tracking.enabled.then(|| {
        // The moving average spans one dither period (whole cycles: the
        // dither frequency is an allowed divisor of the loop rate).
        let filter_cycles = if control.dither.is_on() {
            (control.loop_hz / control.dither.frequency_hz).round() as u32
        } else {
            1
        };
        Tracker::new(
            TrackerConfig {
                loop_hz: control.loop_hz,
                filter_cycles,
                memory_s: tracking.memory_s,
                min_velocity_m_s: tracking.min_velocity_m_s,
            },
            schedule.kv_per_s,
            schedule.tv_s,
        )
    })
}

impl Supervisor {
    pub(super) fn reschedule_on_supply_drift(&mut self) {
        let h = &self.running.rig.hydraulics;
        let plausible = |p: f64| p > h.friction_n / h.piston_area_m2;
        let Some(measured) = self.shared.supply_pressure_pa().filter(|p| plausible(*p)) else {
            return;
        };
        let running = &self.running;
        if !running
            .schedule
            .supply_drifted(measured, running.control.supply_drift_fraction)
        {
            return;
        }
        match schedule_for(&running.rig, &running.control, Some(measured)) {
            Ok(s) => {
                let why = format!(
                    "supply pressure {measured:.0} Pa (was {:.0} Pa)",
                    running.schedule.supply_pressure_pa
                );
                log_schedule(&why, &s);
                if self.install(self.running.control, s) {
                    self.running.schedule = s;
                }
            }
            Err(e) => warn!("supply pressure {measured:.0} Pa: {e:#}"),
        }
    }

    /// Compares the estimate with the running schedule once it has
    /// `min_samples`; logs a change into or out of drift; re-schedules on
    /// drift with `reschedule`.
    pub(super) fn check_model_drift(&mut self) {
        let t = self.loaded.config.model_tracking;
        let Some(e) = self
            .telemetry
            .model()
            .filter(|e| e.samples >= t.min_samples)
        else {
            return;
        };
        let s = self.running.schedule;
        let loop_hz = self.running.control.loop_hz;
        let drifted = e.drifted_from(s.kv_per_s, s.tv_s, loop_hz, t.drift_fraction);
        if drifted == self.model_drifted {
            return;
        }
        self.model_drifted = drifted;
        let tv = e
            .tv_s
            .map_or("unresolved".to_string(), |tv| format!("{:.3} ms", tv * 1e3));
        if !drifted {
            info!(
                "model estimate back within {} of the schedule: K_v {:.1} 1/s (schedule {:.1}), T_v {tv}",
                t.drift_fraction, e.kv_per_s, s.kv_per_s
            );
            return;
        }
        warn!(
            "model drift: the estimate K_v {:.1} ± {:.1} 1/s, T_v {tv} differs from the schedule's \
             K_v {:.1} 1/s, T_v {:.3} ms by more than {} ({} samples){}",
            e.kv_per_s,
            e.kv_std_per_s,
            s.kv_per_s,
            s.tv_s * 1e3,
            t.drift_fraction,
            e.samples,
            if t.reschedule {
                ""
            } else {
                "; set model_tracking.reschedule to follow it"
            }
        );
        if !t.reschedule {
            return;
        }
        let control = self.running.control;
        match s.retuned(e.kv_per_s, e.tv_s, &control) {
            Some(new) => {
                log_schedule("model estimate (model_tracking.reschedule)", &new);
                if self.install(control, new) {
                    self.running.schedule = new;
                    // Compared with the new schedule from now on.
                    self.model_drifted = false;
                }
            }
            None => warn!(
                "the estimate is not a model (K_v {}): no new schedule",
                e.kv_per_s
            ),
        }
    }
}
