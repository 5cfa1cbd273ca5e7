//! Online tracking of the equivalent first-order model
//! (`firmware_model::control::tracking`) against the real valve and sensor
//! nodes in a `Pair`: the estimate from the loop's own records agrees with
//! the scheduled model (Eq. 49 with the default dither), and follows a rig
//! whose load mass changes mid-run to the model of the new rig.

mod common_loop;

use std::time::Duration;

use common_loop::schedule_for;
use firmware_model::analysis::transfer_function::alpha_beta;
use firmware_model::control::config::ControlConfig;
use firmware_model::control::cycle::{Controller, ReferenceSource};
use firmware_model::control::reference::{Basic, Reference};
use firmware_model::control::schedule::Schedule;
use firmware_model::control::supervisor::State;
use firmware_model::control::tracking::{Estimate, Tracker, TrackerConfig};
use firmware_model::protocol::NodeIds;
use firmware_model::rig_file::RigFile;
use hil_sim::fault_config::{FaultConfig, RigChange, RigKey};
use hil_sim::faults::FaultLayer;
use hil_sim::node::{Node, NodeConfig};
use hil_sim::pair::{Pair, PairConfig};

fn tracker_for(config: &ControlConfig, schedule: &Schedule) -> Tracker {
    Tracker::new(
        TrackerConfig {
            loop_hz: config.loop_hz,
            filter_cycles: (config.loop_hz / config.dither.frequency_hz).round() as u32,
            memory_s: 1.0,
            min_velocity_m_s: 1e-5,
        },
        schedule.kv_per_s,
        schedule.tv_s,
    )
}

fn rig_with_mass(mass_kg: f64) -> RigFile {
    let mut rig = RigFile::FIG11;
    rig.hydraulics.load_mass_kg = mass_kg;
    rig
}

/// A sine of 0.5 mm at 1 Hz and one of 0.1 mm at 7 Hz (the loop's
/// excitation), from the position at activation.
fn reference() -> ReferenceSource {
    let mut r = Reference::single(Basic::Sine {
        amplitude_m: 0.0001,
        frequency_hz: 1.0,
        at_s: 0.0,
    });
    assert!(r.push(Basic::Sine {
        amplitude_m: 0.00002,
        frequency_hz: 7.0,
        at_s: 0.0,
    }));
    ReferenceSource::Program(r)
}

fn report(label: &str, e: &Estimate, model: &Schedule) {
    println!(
        "{label}: K_v {:.2} ± {:.2} 1/s (model {:.2}), T_v {} (model {:.3} ms), {} samples",
        e.kv_per_s,
        e.kv_std_per_s,
        model.kv_per_s,
        e.tv_s.map_or("unresolved".to_string(), |t| format!(
            "{:.3} ± {:.3} ms",
            t * 1e3,
            e.tv_std_s * 1e3
        )),
        model.tv_s * 1e3,
        e.samples,
    );
}

/// The estimate from 4 s at 40 kg, then 6 s after the mass is made 160 kg
/// mid-run (hil-sim's `[[faults.rig_changes]]`, through the fault layer as
/// hil-sim's shell carries it out). Measured (this test's output): 40 kg K_v 32.9 ± 0.3 1/s
/// against Eq. 49's 28.1 (+17 %), T_v unresolved (model 0.95 ms, shorter
/// than the 1 ms cycle resolves); 160 kg K_v 14.1 ± 0.6 1/s against 6.8
/// (2.1×), T_v 2.6 ± 0.4 ms against 1.0 ms. So the tracker sees the
/// change at once and settles, while Eq. 49 at the default dither
/// under-predicts the small-signal gain of the heavier rig by a factor 2:
/// the scheduled model, not the estimate, is what is off (docs/hil-sim.md
/// "Online model tracking").
#[test]
fn the_estimate_follows_a_mass_change_mid_run() {
    let config = ControlConfig::DEFAULT;
    let before = rig_with_mass(40.0);
    let after = rig_with_mass(160.0);
    let model_before = schedule_for(&before, &config, &alpha_beta);
    let model_after = schedule_for(&after, &config, &alpha_beta);
    let ids = NodeIds::DEFAULT;
    let controller = Controller::new(ids, config, model_before, reference());
    let node = Node::new(NodeConfig::default(), &before, Duration::ZERO).expect("valid rig");
    let mut faults = FaultConfig::NONE;
    faults.rig_changes.push(RigChange {
        key: RigKey::LoadMassKg,
        value: after.hydraulics.load_mass_kg,
        at_s: 4.0,
    });
    faults
        .validate_for(&before.hydraulics)
        .expect("a valid change");
    let faults = FaultLayer::new(faults, ids);
    let mut pair = Pair::new(controller, node, faults, PairConfig::default());
    pair.keep = false;
    let mut tracker = tracker_for(&config, &model_before);
    let change_at_cycle = (4.0 * config.loop_hz) as u64;
    let settled_from_cycle = (8.0 * config.loop_hz) as u64;
    let end_cycle = (10.0 * config.loop_hz) as u64;
    let mut at_change = None;
    let mut late_kv = Vec::new();
    for k in 0..end_cycle {
        if k == change_at_cycle {
            at_change = tracker.estimate();
        }
        let out = pair.run_cycle().expect("the controller cycles").output;
        let r = out.record;
        tracker.add(r.position_m, r.spool_demand_m, out.state == State::Active);
        if k >= settled_from_cycle {
            late_kv.push(tracker.estimate().expect("samples").kv_per_s);
        }
    }
    let at_change = at_change.expect("samples before the change");
    let end = tracker.estimate().expect("samples");
    assert_eq!(pair.faults.counters().rig_changes, 1);
    assert_eq!(pair.nodes.plant().rig().load_mass_kg, 160.0);
    report("40 kg", &at_change, &model_before);
    report("160 kg", &end, &model_after);
    // Before: within 25 % of the scheduled model (measured +17 %).
    assert!(
        !at_change.drifted_from(
            model_before.kv_per_s,
            model_before.tv_s,
            config.loop_hz,
            0.25
        ),
        "{at_change:?}"
    );
    // After: the gain fell by at least 2x (the model's ratio is 4.1x) and
    // the old model is left behind, flagged as drift.
    assert!(end.kv_per_s * 2.0 <= at_change.kv_per_s, "{end:?}");
    assert!(end.drifted_from(
        model_before.kv_per_s,
        model_before.tv_s,
        config.loop_hz,
        0.25
    ));
    // Settled: the last 2 s within 10 % of the final estimate.
    let spread = late_kv
        .iter()
        .map(|k| (k / end.kv_per_s - 1.0).abs())
        .fold(0.0, f64::max);
    assert!(spread <= 0.1, "the last 2 s move by {spread}");
    assert!(end.kv_std_per_s <= 0.1 * end.kv_per_s, "{end:?}");
}
