//! `[[faults.error_frames]]` and `--error-frame KIND[:DETAIL]@S`: which
//! CAN error class hil-sim reports, when, and the error frame the kernel's
//! CAN device layer would write for it.

use firmware_model::bus_health::error_frame::{
    CAN_ERROR_PASSIVE_THRESHOLD, CAN_ERROR_WARNING_THRESHOLD,
};
use firmware_model::bus_health::{BusEvent, ErrorFrame};
use firmware_model::rig_file::KeyError;

use super::FaultConfigError;

/// A CAN error class, as the kernel's CAN device layer reports it in an
/// error frame (`linux/can/error.h`); the frame itself is
/// [`ErrorFrame::reporting`]'s, so hil-sim writes what a real controller's
/// driver would.
///
/// Spelt in kebab case (`bus-off`), in the rig file as on the command line;
/// the snake-case spelling (`bus_off`) is accepted in both.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ErrorFrameKind {
    /// An error counter at the warning level (`CAN_ERR_CRTL_{RX,TX}_WARNING`
    /// by the counter at 96 or more; default counters tx 96, rx 0).
    Warning,
    /// Error passive (`CAN_ERR_CRTL_{RX,TX}_PASSIVE` by the counter at 128
    /// or more; default counters tx 128, rx 0). The default.
    #[default]
    #[serde(alias = "error_passive")]
    ErrorPassive,
    /// Back to error active (`CAN_ERR_CRTL_ACTIVE`).
    #[serde(alias = "error_active")]
    ErrorActive,
    /// Bus off (`CAN_ERR_BUSOFF`; default counters tx 255, rx 0).
    #[serde(alias = "bus_off")]
    BusOff,
    /// The controller restarted, bus-on again (`CAN_ERR_RESTARTED`).
    Restarted,
    /// Nobody acknowledged (`CAN_ERR_ACK`, protocol error in the ACK slot).
    #[serde(alias = "no_ack")]
    NoAck,
    /// A protocol violation with its type and location
    /// ([`ErrorInjection::protocol_type`], [`ErrorInjection::location`]).
    Protocol,
    /// Lost arbitration at [`ErrorInjection::bit`] (`CAN_ERR_LOSTARB`).
    #[serde(alias = "lost_arbitration")]
    LostArbitration,
    /// The driver's transmit timed out (`CAN_ERR_TX_TIMEOUT`).
    #[serde(alias = "tx_timeout")]
    TxTimeout,
    /// The controller's receive buffer overflowed (`CAN_ERR_CRTL_RX_OVERFLOW`).
    #[serde(alias = "rx_overflow")]
    RxOverflow,
    /// The controller's transmit buffer overflowed (`CAN_ERR_CRTL_TX_OVERFLOW`).
    #[serde(alias = "tx_overflow")]
    TxOverflow,
}

impl ErrorFrameKind {
    /// Every class, in the order of the docs.
    pub const ALL: [ErrorFrameKind; 11] = [
        ErrorFrameKind::Warning,
        ErrorFrameKind::ErrorPassive,
        ErrorFrameKind::ErrorActive,
        ErrorFrameKind::BusOff,
        ErrorFrameKind::Restarted,
        ErrorFrameKind::NoAck,
        ErrorFrameKind::Protocol,
        ErrorFrameKind::LostArbitration,
        ErrorFrameKind::TxTimeout,
        ErrorFrameKind::RxOverflow,
        ErrorFrameKind::TxOverflow,
    ];

    /// The kebab-case name, as the rig file and the command line spell it.
    pub fn name(self) -> &'static str {
        match self {
            ErrorFrameKind::Warning => "warning",
            ErrorFrameKind::ErrorPassive => "error-passive",
            ErrorFrameKind::ErrorActive => "error-active",
            ErrorFrameKind::BusOff => "bus-off",
            ErrorFrameKind::Restarted => "restarted",
            ErrorFrameKind::NoAck => "no-ack",
            ErrorFrameKind::Protocol => "protocol",
            ErrorFrameKind::LostArbitration => "lost-arbitration",
            ErrorFrameKind::TxTimeout => "tx-timeout",
            ErrorFrameKind::RxOverflow => "rx-overflow",
            ErrorFrameKind::TxOverflow => "tx-overflow",
        }
    }

    /// The class named `text` (kebab or snake case).
    pub fn from_name(text: &str) -> Option<ErrorFrameKind> {
        let text = text.replace('_', "-");
        Self::ALL.into_iter().find(|k| k.name() == text)
    }

    /// The error counters (transmit, receive) a frame of this class reports
    /// when the injection gives none.
    pub fn default_counters(self) -> (u8, u8) {
        match self {
            ErrorFrameKind::Warning => (CAN_ERROR_WARNING_THRESHOLD, 0),
            ErrorFrameKind::ErrorPassive => (CAN_ERROR_PASSIVE_THRESHOLD, 0),
            ErrorFrameKind::BusOff => (u8::MAX, 0),
            _ => (0, 0),
        }
    }
}

/// One error frame to inject: `[[faults.error_frames]]` of the rig file,
/// `--error-frame KIND[:DETAIL]@S` on the command line.
///
/// ```toml
/// [[faults.error_frames]]
/// at_s = 1.0            # simulated time
/// kind = "protocol"     # see ErrorFrameKind
/// location = 0x0A       # protocol: CAN_ERR_PROT_LOC_* (data section)
/// protocol_type = 0x04  # protocol: CAN_ERR_PROT_* bits (bit stuffing)
/// tx_errors = 100       # counters reported (class defaults otherwise)
/// ```
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ErrorInjection {
    /// Simulated time of the frame, s.
    pub at_s: f64,
    /// The class reported.
    #[serde(default)]
    pub kind: ErrorFrameKind,
    /// Transmit error counter reported (data byte 6 where the class has
    /// the counters); default [`ErrorFrameKind::default_counters`]. For
    /// `warning` and `error-passive` the counter(s) at the level decide
    /// the direction (rx, tx), as in the kernel's `can_change_state`.
    #[serde(default)]
    pub tx_errors: Option<u8>,
    /// Receive error counter reported (data byte 7).
    #[serde(default)]
    pub rx_errors: Option<u8>,
    /// `protocol`: where in the frame (data byte 3, `CAN_ERR_PROT_LOC_*`).
    /// Default 0 (unspecified).
    #[serde(default)]
    pub location: u8,
    /// `protocol`: the error type bits (data byte 2, `CAN_ERR_PROT_*`).
    /// Default 0 (unspecified).
    #[serde(default)]
    pub protocol_type: u8,
    /// `lost-arbitration`: the bit where arbitration was lost (data byte
    /// 0). Default 0 (unspecified).
    #[serde(default)]
    pub bit: u8,
}

impl ErrorInjection {
    /// `kind` at `at_s` with the class's default details.
    pub fn new(at_s: f64, kind: ErrorFrameKind) -> Self {
        ErrorInjection {
            at_s,
            kind,
            tx_errors: None,
            rx_errors: None,
            location: 0,
            protocol_type: 0,
            bit: 0,
        }
    }

    /// The error counters reported (transmit, receive).
    pub fn counters(&self) -> (u8, u8) {
        let (tx, rx) = self.kind.default_counters();
        (self.tx_errors.unwrap_or(tx), self.rx_errors.unwrap_or(rx))
    }

    /// The event the frame reports.
    pub fn event(&self) -> BusEvent {
        let (tx, rx) = self.counters();
        match self.kind {
            ErrorFrameKind::Warning => BusEvent::Warning {
                rx: rx >= CAN_ERROR_WARNING_THRESHOLD,
                tx: tx >= CAN_ERROR_WARNING_THRESHOLD,
            },
            ErrorFrameKind::ErrorPassive => BusEvent::ErrorPassive {
                rx: rx >= CAN_ERROR_PASSIVE_THRESHOLD,
                tx: tx >= CAN_ERROR_PASSIVE_THRESHOLD,
            },
            ErrorFrameKind::ErrorActive => BusEvent::ErrorActive,
            ErrorFrameKind::BusOff => BusEvent::BusOff,
            ErrorFrameKind::Restarted => BusEvent::Restarted,
            ErrorFrameKind::NoAck => BusEvent::NoAck,
            ErrorFrameKind::Protocol => BusEvent::Protocol {
                kind: self.protocol_type,
                location: self.location,
            },
            ErrorFrameKind::LostArbitration => BusEvent::LostArbitration { bit: self.bit },
            ErrorFrameKind::TxTimeout => BusEvent::TxTimeout,
            ErrorFrameKind::RxOverflow => BusEvent::ControllerRxOverflow,
            ErrorFrameKind::TxOverflow => BusEvent::ControllerTxOverflow,
        }
    }

    /// The error frame, exactly as the kernel writes it
    /// ([`ErrorFrame::reporting`]).
    pub fn frame(&self) -> ErrorFrame {
        let (tx, rx) = self.counters();
        ErrorFrame::reporting(self.event(), tx, rx)
    }

    /// Checks the time and that a warning or error-passive frame has a
    /// counter at its level (else the kernel would not send it).
    pub fn validate(&self) -> Result<(), FaultConfigError> {
        KeyError::non_negative("faults.error_frames.at_s", self.at_s)?;
        let (tx, rx) = self.counters();
        let level = match self.kind {
            ErrorFrameKind::Warning => CAN_ERROR_WARNING_THRESHOLD,
            ErrorFrameKind::ErrorPassive => CAN_ERROR_PASSIVE_THRESHOLD,
            _ => return Ok(()),
        };
        if tx.max(rx) < level {
            return Err(FaultConfigError::CountersBelowLevel {
                kind: self.kind.name(),
                tx,
                rx,
                level,
            });
        }
        Ok(())
    }
}

impl std::str::FromStr for ErrorInjection {
    type Err = String;

    /// `KIND[:DETAIL]@S`: `bus-off@1.5`, `protocol:0x0a@2` (the location),
    /// `lost-arbitration:12@2` (the bit), `error-passive:200@1` (the
    /// transmit error counter; `warning` and `bus-off` alike).
    fn from_str(text: &str) -> Result<Self, String> {
        let names = || {
            ErrorFrameKind::ALL
                .iter()
                .map(|k| k.name())
                .collect::<Vec<_>>()
                .join(", ")
        };
        let (head, at) = text
            .rsplit_once('@')
            .ok_or_else(|| format!("`{text}`: expected KIND[:DETAIL]@S, e.g. bus-off@1.5"))?;
        let at_s: f64 = at
            .parse()
            .ok()
            .filter(|t: &f64| t.is_finite() && *t >= 0.0)
            .ok_or_else(|| format!("`{text}`: the time `{at}` is not a number of seconds >= 0"))?;
        let (name, detail) = match head.split_once(':') {
            Some((n, d)) => (n, Some(d)),
            None => (head, None),
        };
        let kind = ErrorFrameKind::from_name(name).ok_or_else(|| {
            format!(
                "`{text}`: unknown error class `{name}` (one of {})",
                names()
            )
        })?;
        let mut injection = ErrorInjection::new(at_s, kind);
        if let Some(d) = detail {
            let value = parse_byte(d).ok_or_else(|| {
                format!("`{text}`: the detail `{d}` is not a byte (0..=255, decimal or 0x hex)")
            })?;
            match kind {
                ErrorFrameKind::Protocol => injection.location = value,
                ErrorFrameKind::LostArbitration => injection.bit = value,
                ErrorFrameKind::Warning | ErrorFrameKind::ErrorPassive | ErrorFrameKind::BusOff => {
                    injection.tx_errors = Some(value)
                }
                _ => {
                    return Err(format!(
                        "`{text}`: {name} takes no detail (protocol: the location, \
                         lost-arbitration: the bit, warning/error-passive/bus-off: the transmit error counter)"
                    ))
                }
            }
        }
        injection.validate().map_err(|e| format!("`{text}`: {e}"))?;
        Ok(injection)
    }
}

fn parse_byte(text: &str) -> Option<u8> {
    match text.strip_prefix("0x").or_else(|| text.strip_prefix("0X")) {
        Some(hex) => u8::from_str_radix(hex, 16).ok(),
        None => text.parse().ok(),
    }
}
