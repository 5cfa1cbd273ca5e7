//! The bus-health policy, row by row and as sequences: every input in both
//! phases from every bus state, the episodes of the issue (error passive,
//! bus off and restart, node reset, transmit drops), and random sequences.

use firmware_model::bus_health::policy::ClassCounts;
use firmware_model::bus_health::table::{Trigger, CLASS_COUNT, POLICY};
use firmware_model::bus_health::{
    BusEvent, BusHealth, BusState, Class, Fault, Input, Phase, PolicyConfig, Recover,
};
use proptest::prelude::*;

const VALVE: u8 = 0x10;
const SENSOR: u8 = 0x20;
const NODES: [u8; 2] = [VALVE, SENSOR];

fn health(recover: Recover) -> BusHealth {
    BusHealth::new(
        PolicyConfig {
            recover,
            tx_drop_fault_count: 3,
        },
        &NODES,
    )
}

/// One input of each class (and the inputs that are not classes).
fn every_input() -> Vec<Input> {
    vec![
        Input::Bus(BusEvent::Warning {
            rx: true,
            tx: false,
        }),
        Input::Bus(BusEvent::ErrorPassive {
            rx: false,
            tx: true,
        }),
        Input::Bus(BusEvent::ErrorActive),
        Input::Bus(BusEvent::BusOff),
        Input::Bus(BusEvent::Restarted),
        Input::Bus(BusEvent::NoAck),
        Input::Bus(BusEvent::Protocol {
            kind: 0x04,
            location: 0x0A,
        }),
        Input::Bus(BusEvent::LostArbitration { bit: 3 }),
        Input::Bus(BusEvent::TxTimeout),
        Input::Bus(BusEvent::ControllerRxOverflow),
        Input::Bus(BusEvent::Transceiver { status: 0x04 }),
        Input::Bus(BusEvent::BusError),
        Input::TxDropped,
        Input::RxOverflow { dropped: 5 },
        Input::NodeBootUp { node: VALVE },
        Input::HeartbeatLost { node: SENSOR },
        Input::TxSent,
        Input::NodeConfigured { node: VALVE },
        Input::OperatorReset,
    ]
}

/// A policy in each bus state, reached by the events that lead there.
fn in_state(state: BusState) -> BusHealth {
    let mut h = health(Recover::Reset);
    let lead = match state {
        BusState::ErrorActive => None,
        BusState::Warning => Some(BusEvent::Warning { rx: true, tx: true }),
        BusState::ErrorPassive => Some(BusEvent::ErrorPassive { rx: true, tx: true }),
        BusState::BusOff => Some(BusEvent::BusOff),
    };
    if let Some(e) = lead {
        let _ = h.on_input(Phase::Running, Input::Bus(e));
    }
    assert_eq!(h.state(), state);
    h
}

#[test]
fn the_table_has_a_row_per_class_in_order_with_unique_names() {
    assert_eq!(Class::ALL.len(), CLASS_COUNT);
    for (i, class) in Class::ALL.iter().enumerate() {
        assert_eq!(*class as usize, i, "{class:?} out of order");
        assert_eq!(class.name(), POLICY[i].name);
    }
    let mut names: Vec<&str> = POLICY.iter().map(|r| r.name).collect();
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), CLASS_COUNT);
}

#[test]
fn every_input_in_both_phases_from_every_state_follows_its_row() {
    let states = [
        BusState::ErrorActive,
        BusState::Warning,
        BusState::ErrorPassive,
        BusState::BusOff,
    ];
    for state in states {
        for phase in [Phase::Starting, Phase::Running] {
            for input in every_input() {
                let mut h = in_state(state);
                let r = h.on_input(phase, input);
                let what = format!("{input:?} in {phase:?} from {state:?}: {r:?}");
                let node_event = matches!(
                    input,
                    Input::NodeBootUp { .. } | Input::HeartbeatLost { .. }
                );
                let class = class_of(input);
                let row = class.map(|c| POLICY[c as usize]);
                // A fault exactly where the row says, and a node's fault
                // only while running.
                let expect_fault = match row.map(|r| r.fault) {
                    Some(Trigger::Always) => !node_event || phase == Phase::Running,
                    _ => false, // one drop is not three in a row
                };
                assert_eq!(r.fault.is_some(), expect_fault, "{what}");
                // The EMCY is the row's, once per episode.
                if let Some(code) = r.emcy {
                    assert_eq!(Some(code), row.and_then(|r| r.emcy), "{what}");
                }
                if input
                    == Input::Bus(BusEvent::ErrorPassive {
                        rx: false,
                        tx: true,
                    })
                {
                    assert_eq!(r.emcy.is_some(), state != BusState::ErrorPassive, "{what}");
                }
                assert_eq!(
                    r.queue_safe_command,
                    input == Input::Bus(BusEvent::BusOff),
                    "{what}"
                );
                assert_eq!(
                    r.reboot_nodes,
                    input == Input::Bus(BusEvent::Restarted),
                    "{what}"
                );
                assert_eq!(
                    r.refuse_start,
                    input == Input::Bus(BusEvent::NoAck) && phase == Phase::Starting,
                    "{what}"
                );
                assert_eq!(
                    r.reconfigure_node.is_some(),
                    node_event && phase == Phase::Running,
                    "{what}"
                );
                // Counted in its class, and in no other.
                for c in Class::ALL {
                    let before = in_state(state).counts().get(c);
                    let expect = before
                        + match (class, input) {
                            (Some(k), Input::RxOverflow { dropped }) if k == c => {
                                u64::from(dropped)
                            }
                            (Some(k), _) if k == c => 1,
                            _ => 0,
                        };
                    assert_eq!(h.counts().get(c), expect, "{what}: count of {c:?}");
                }
                // Whatever happened, going active needs no fault and the bus on.
                if h.may_go_active() {
                    assert!(
                        h.fault().is_none() && h.state() != BusState::BusOff,
                        "{what}"
                    );
                }
            }
        }
    }
}

fn class_of(input: Input) -> Option<Class> {
    Some(match input {
        Input::Bus(BusEvent::Warning { .. }) => Class::Warning,
        Input::Bus(BusEvent::ErrorPassive { .. }) => Class::ErrorPassive,
        Input::Bus(BusEvent::ErrorActive) => Class::ErrorActive,
        Input::Bus(BusEvent::BusOff) => Class::BusOff,
        Input::Bus(BusEvent::Restarted) => Class::Restarted,
        Input::Bus(BusEvent::NoAck) => Class::NoAck,
        Input::Bus(BusEvent::Protocol { .. }) => Class::Protocol,
        Input::Bus(BusEvent::LostArbitration { .. }) => Class::LostArbitration,
        Input::Bus(BusEvent::TxTimeout) => Class::TxTimeout,
        Input::Bus(BusEvent::ControllerRxOverflow | BusEvent::ControllerTxOverflow) => {
            Class::ControllerOverflow
        }
        Input::Bus(BusEvent::Transceiver { .. }) => Class::Transceiver,
        Input::Bus(BusEvent::BusError) => Class::BusError,
        Input::TxDropped => Class::TxDropped,
        Input::RxOverflow { .. } => Class::RxOverflow,
        Input::NodeBootUp { .. } => Class::NodeBootUp,
        Input::HeartbeatLost { .. } => Class::HeartbeatLost,
        Input::TxSent | Input::NodeConfigured { .. } | Input::OperatorReset => return None,
    })
}

#[test]
fn error_passive_keeps_running_and_announces_each_episode_once() {
    let mut h = health(Recover::Reset);
    let passive = Input::Bus(BusEvent::ErrorPassive {
        rx: true,
        tx: false,
    });
    let first = h.on_input(Phase::Running, passive);
    assert_eq!(first.emcy.map(|c| c.0), Some(0x8120));
    assert!(first.log && first.fault.is_none());
    let again = h.on_input(Phase::Running, passive);
    assert_eq!(again.emcy, None, "the same episode is announced once");
    assert!(!again.log);
    let back = h.on_input(Phase::Running, Input::Bus(BusEvent::ErrorActive));
    assert!(back.log && back.emcy.is_none());
    assert_eq!(h.state(), BusState::ErrorActive);
    assert!(h.may_go_active());
    let next = h.on_input(Phase::Running, passive);
    assert_eq!(next.emcy.map(|c| c.0), Some(0x8120), "a new episode");
}

#[test]
fn bus_off_faults_at_once_and_needs_the_bus_back_the_nodes_and_a_reset() {
    let mut h = health(Recover::Reset);
    let off = h.on_input(Phase::Running, Input::Bus(BusEvent::BusOff));
    assert_eq!(off.fault, Some(Fault::BusOff));
    assert_eq!(off.fault.unwrap().code().0, 0x8100);
    assert!(off.queue_safe_command);
    assert!(!h.may_go_active());
    let refused = h.on_input(Phase::Running, Input::OperatorReset);
    assert!(!refused.cleared, "no reset while the bus is off");
    let restarted = h.on_input(Phase::Running, Input::Bus(BusEvent::Restarted));
    assert_eq!(restarted.emcy.map(|c| c.0), Some(0x8140));
    assert!(restarted.reboot_nodes && restarted.fault.is_none());
    assert_eq!(h.state(), BusState::ErrorActive);
    assert!(h.needs_configuration(VALVE) && h.needs_configuration(SENSOR));
    assert!(!h.needs_configuration(0x30), "only the bus's own nodes");
    let _ = h.on_input(Phase::Running, Input::NodeConfigured { node: VALVE });
    let _ = h.on_input(Phase::Running, Input::NodeConfigured { node: SENSOR });
    assert_eq!(
        h.fault(),
        Some(Fault::BusOff),
        "recover = reset: still latched"
    );
    assert!(!h.may_go_active());
    let reset = h.on_input(Phase::Running, Input::OperatorReset);
    assert!(reset.cleared);
    assert!(h.may_go_active());
}

#[test]
fn recover_auto_clears_once_every_node_is_configured_again() {
    let mut h = health(Recover::Auto);
    let _ = h.on_input(Phase::Running, Input::Bus(BusEvent::BusOff));
    let _ = h.on_input(Phase::Running, Input::Bus(BusEvent::Restarted));
    let one = h.on_input(Phase::Running, Input::NodeConfigured { node: VALVE });
    assert!(!one.cleared, "the sensor is not configured yet");
    let both = h.on_input(Phase::Running, Input::NodeConfigured { node: SENSOR });
    assert!(both.cleared);
    assert!(h.may_go_active());
}

#[test]
fn a_node_that_resets_while_running_faults_and_must_be_configured() {
    let mut h = health(Recover::Auto);
    let r = h.on_input(Phase::Running, Input::NodeBootUp { node: VALVE });
    assert_eq!(r.fault, Some(Fault::NodeReset { node: VALVE }));
    assert_eq!(r.reconfigure_node, Some(VALVE));
    assert!(r.fault.unwrap().to_string().contains("node 16"));
    let _ = h.on_input(Phase::Running, Input::OperatorReset);
    assert!(
        !h.may_go_active(),
        "reset alone is not enough: configure it"
    );
    let _ = h.on_input(Phase::Running, Input::NodeConfigured { node: VALVE });
    assert!(h.may_go_active());
    // While starting, a boot-up is what the boot sequence waits for.
    let mut s = health(Recover::Reset);
    let r = s.on_input(Phase::Starting, Input::NodeBootUp { node: SENSOR });
    assert_eq!(r.fault, None);
    assert_eq!(s.counts().get(Class::NodeBootUp), 1);
    assert!(s.may_go_active());
}

#[test]
fn transmit_drops_fault_only_in_a_row() {
    let mut h = health(Recover::Reset);
    for _ in 0..2 {
        assert_eq!(h.on_input(Phase::Running, Input::TxDropped).fault, None);
    }
    let _ = h.on_input(Phase::Running, Input::TxSent);
    for _ in 0..2 {
        assert_eq!(h.on_input(Phase::Running, Input::TxDropped).fault, None);
    }
    let third = h.on_input(Phase::Running, Input::TxDropped);
    assert_eq!(third.fault, Some(Fault::TxDrops { in_a_row: 3 }));
    assert_eq!(third.emcy.map(|c| c.0), Some(0x8110));
    assert_eq!(h.counts().get(Class::TxDropped), 5);
}

#[test]
fn no_ack_refuses_a_start_and_is_only_counted_while_running() {
    let mut h = health(Recover::Reset);
    assert!(
        h.on_input(Phase::Starting, Input::Bus(BusEvent::NoAck))
            .refuse_start
    );
    let r = h.on_input(Phase::Running, Input::Bus(BusEvent::NoAck));
    assert!(!r.refuse_start && r.fault.is_none());
    assert_eq!(h.counts().get(Class::NoAck), 2);
}

#[test]
fn receive_overflow_counts_frames_and_never_faults_by_itself() {
    let mut h = health(Recover::Reset);
    let r = h.on_input(Phase::Running, Input::RxOverflow { dropped: 40 });
    assert_eq!(r.fault, None);
    assert_eq!(h.counts().get(Class::RxOverflow), 40);
}

#[test]
fn the_docs_print_the_table_the_code_applies() {
    let mut table = String::from("| class | reaction | EMCY | fault |\n|---|---|---|---|\n");
    for row in POLICY {
        let emcy = row
            .emcy
            .map_or("-".to_string(), |c| format!("0x{:04X}", c.0));
        let fault = match row.fault {
            Trigger::Never => "no",
            Trigger::Always => "yes",
            Trigger::InARow => "after N in a row",
        };
        table.push_str(&format!(
            "| `{}` | {} | {} | {} |\n",
            row.name, row.text, emcy, fault
        ));
    }
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/reliability.md");
    let doc = std::fs::read_to_string(path).expect("docs/reliability.md");
    assert!(
        doc.contains(&table),
        "docs/reliability.md must contain the policy table exactly as the code has it:\n{table}"
    );
}

fn any_input() -> impl Strategy<Value = Input> {
    let nodes = prop_oneof![Just(VALVE), Just(SENSOR), Just(0u8), Just(200u8)];
    prop_oneof![
        (0usize..16).prop_map(|i| every_input()[i]),
        Just(Input::TxSent),
        Just(Input::OperatorReset),
        nodes
            .clone()
            .prop_map(|node| Input::NodeConfigured { node }),
        nodes.clone().prop_map(|node| Input::NodeBootUp { node }),
        nodes.prop_map(|node| Input::HeartbeatLost { node }),
        any::<u32>().prop_map(|dropped| Input::RxOverflow { dropped }),
    ]
}

proptest! {
    /// Whatever arrives, in whatever order: no panic, counts only grow,
    /// going active needs no fault and the bus on, and a reset after every
    /// node is configured on a live bus always clears.
    #[test]
    fn random_sequences_keep_the_invariants(
        inputs in proptest::collection::vec((any::<bool>(), any_input()), 0..80),
        auto in any::<bool>(),
    ) {
        let mut h = health(if auto { Recover::Auto } else { Recover::Reset });
        let mut last = ClassCounts::default();
        for (running, input) in inputs {
            let phase = if running { Phase::Running } else { Phase::Starting };
            let _ = h.on_input(phase, input);
            for c in Class::ALL {
                prop_assert!(h.counts().get(c) >= last.get(c));
            }
            last = *h.counts();
            if h.may_go_active() {
                prop_assert!(h.fault().is_none());
                prop_assert!(h.state() != BusState::BusOff);
            }
        }
        if h.state() != BusState::BusOff {
            for node in NODES {
                let _ = h.on_input(Phase::Running, Input::NodeConfigured { node });
            }
            let _ = h.on_input(Phase::Running, Input::OperatorReset);
            prop_assert!(h.may_go_active(), "{h:?}");
        }
    }
}
