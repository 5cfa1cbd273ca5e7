//! SocketCAN error frames (`linux/can/error.h`): what the CAN controller
//! reports about the bus, read into typed [`BusEvent`]s, and written back
//! the way the kernel writes them (a simulator on `vcan` must inject them,
//! since `vcan` never produces any).
//!
//! An error frame carries `CAN_ERR_FLAG` in its id word; the remaining id
//! bits are the error classes (`CAN_ERR_*`), and the eight data bytes the
//! details of some classes: byte 0 the bit where arbitration was lost,
//! byte 1 the controller status, bytes 2–3 the protocol error type and
//! location, byte 4 the transceiver status, bytes 6–7 the transmit and
//! receive error counters. The constants below are the kernel's, and a test
//! reads them from the kernel header to prove it.

/// `CAN_ERR_FLAG`: the id word's error-frame bit.
pub const CAN_ERR_FLAG: u32 = 0x2000_0000;
/// `CAN_ERR_MASK`: the class bits of the id word.
pub const CAN_ERR_MASK: u32 = 0x1FFF_FFFF;
/// `CAN_ERR_DLC`: an error frame always has 8 data bytes.
pub const CAN_ERR_DLC: usize = 8;

/// `CAN_ERR_TX_TIMEOUT`: transmit timeout (by the netdevice driver).
pub const CAN_ERR_TX_TIMEOUT: u32 = 0x0000_0001;
/// `CAN_ERR_LOSTARB`: lost arbitration, bit in data byte 0.
pub const CAN_ERR_LOSTARB: u32 = 0x0000_0002;
/// `CAN_ERR_CRTL`: controller problems, details in data byte 1.
pub const CAN_ERR_CRTL: u32 = 0x0000_0004;
/// `CAN_ERR_PROT`: protocol violations, type and location in bytes 2–3.
pub const CAN_ERR_PROT: u32 = 0x0000_0008;
/// `CAN_ERR_TRX`: transceiver status in data byte 4.
pub const CAN_ERR_TRX: u32 = 0x0000_0010;
/// `CAN_ERR_ACK`: no acknowledgement on transmission.
pub const CAN_ERR_ACK: u32 = 0x0000_0020;
/// `CAN_ERR_BUSOFF`: bus off.
pub const CAN_ERR_BUSOFF: u32 = 0x0000_0040;
/// `CAN_ERR_BUSERROR`: bus error (may flood).
pub const CAN_ERR_BUSERROR: u32 = 0x0000_0080;
/// `CAN_ERR_RESTARTED`: the controller restarted (bus-on again).
pub const CAN_ERR_RESTARTED: u32 = 0x0000_0100;
/// `CAN_ERR_CNT`: transmit error counter in byte 6, receive in byte 7.
pub const CAN_ERR_CNT: u32 = 0x0000_0200;

/// `CAN_ERR_CRTL_RX_OVERFLOW` (byte 1): receive buffer overflow.
pub const CAN_ERR_CRTL_RX_OVERFLOW: u8 = 0x01;
/// `CAN_ERR_CRTL_TX_OVERFLOW` (byte 1): transmit buffer overflow.
pub const CAN_ERR_CRTL_TX_OVERFLOW: u8 = 0x02;
/// `CAN_ERR_CRTL_RX_WARNING` (byte 1): receive errors at warning level.
pub const CAN_ERR_CRTL_RX_WARNING: u8 = 0x04;
/// `CAN_ERR_CRTL_TX_WARNING` (byte 1): transmit errors at warning level.
pub const CAN_ERR_CRTL_TX_WARNING: u8 = 0x08;
/// `CAN_ERR_CRTL_RX_PASSIVE` (byte 1): error passive by receive errors.
pub const CAN_ERR_CRTL_RX_PASSIVE: u8 = 0x10;
/// `CAN_ERR_CRTL_TX_PASSIVE` (byte 1): error passive by transmit errors.
pub const CAN_ERR_CRTL_TX_PASSIVE: u8 = 0x20;
/// `CAN_ERR_CRTL_ACTIVE` (byte 1): recovered to error active.
pub const CAN_ERR_CRTL_ACTIVE: u8 = 0x40;

/// `CAN_ERR_PROT_LOC_ACK` (byte 3): the ACK slot.
pub const CAN_ERR_PROT_LOC_ACK: u8 = 0x19;

/// `CAN_ERROR_WARNING_THRESHOLD`: error counter of the warning level.
pub const CAN_ERROR_WARNING_THRESHOLD: u8 = 96;
/// `CAN_ERROR_PASSIVE_THRESHOLD`: error counter of the passive level.
pub const CAN_ERROR_PASSIVE_THRESHOLD: u8 = 128;

/// The location of a protocol error (data byte 3), as the kernel names it.
pub fn protocol_location_name(location: u8) -> &'static str {
    match location {
        0x00 => "unspecified",
        0x03 => "start of frame",
        0x02 => "ID bits 28-21",
        0x06 => "ID bits 20-18",
        0x04 => "substitute RTR",
        0x05 => "identifier extension",
        0x07 => "ID bits 17-13",
        0x0F => "ID bits 12-5",
        0x0E => "ID bits 4-0",
        0x0C => "RTR",
        0x0D => "reserved bit 1",
        0x09 => "reserved bit 0",
        0x0B => "data length code",
        0x0A => "data section",
        0x08 => "CRC sequence",
        0x18 => "CRC delimiter",
        0x19 => "ACK slot",
        0x1B => "ACK delimiter",
        0x1A => "end of frame",
        0x12 => "intermission",
        _ => "unknown location",
    }
}

/// One thing an error frame reports. An error frame may report several.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BusEvent {
    /// An error counter reached the warning level (96).
    Warning {
        /// By receive errors.
        rx: bool,
        /// By transmit errors.
        tx: bool,
    },
    /// The controller is error passive (a counter at 128 or more): it may
    /// still send, but only passive error flags.
    ErrorPassive {
        /// By receive errors.
        rx: bool,
        /// By transmit errors.
        tx: bool,
    },
    /// Back to error active.
    ErrorActive,
    /// The controller's receive buffer overflowed (frames lost in hardware).
    ControllerRxOverflow,
    /// The controller's transmit buffer overflowed.
    ControllerTxOverflow,
    /// Bus off: the controller takes no part in the bus.
    BusOff,
    /// The controller restarted after bus off (bus-on again).
    Restarted,
    /// Nobody acknowledged a frame: no other node is powered or connected.
    NoAck,
    /// A protocol violation.
    Protocol {
        /// Error type bits (data byte 2, `CAN_ERR_PROT_*`).
        kind: u8,
        /// Where in the frame (data byte 3, see [`protocol_location_name`]).
        location: u8,
    },
    /// Arbitration lost (normal on a shared bus; counted).
    LostArbitration {
        /// The bit where it was lost, 0 if unspecified.
        bit: u8,
    },
    /// The driver's transmit timed out.
    TxTimeout,
    /// A transceiver problem (data byte 4, `CAN_ERR_TRX_*`).
    Transceiver {
        /// The transceiver status byte.
        status: u8,
    },
    /// A bus error without more detail.
    BusError,
}

/// A SocketCAN error frame: its class bits and its eight data bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ErrorFrame {
    /// The `CAN_ERR_*` class bits (the id word without `CAN_ERR_FLAG`).
    pub class_bits: u32,
    /// The details, as `linux/can/error.h` lays them out.
    pub data: [u8; CAN_ERR_DLC],
}

/// Why bytes are not an error frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ErrorFrameError {
    /// The id word lacks `CAN_ERR_FLAG`.
    #[error("id word {id_word:#010x} has no CAN_ERR_FLAG: not an error frame")]
    NotAnErrorFrame {
        /// The id word as read.
        id_word: u32,
    },
    /// Error frames always have 8 data bytes.
    #[error("error frame with {len} data bytes, expected {CAN_ERR_DLC}")]
    Length {
        /// The length read.
        len: usize,
    },
}

/// The events of one error frame, in a fixed order; no allocation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BusEvents {
    list: [Option<BusEvent>; 13],
    len: usize,
}

impl BusEvents {
    fn push(&mut self, event: BusEvent) {
        // Invariant: each class adds at most one event and there are fewer
        // classes than slots, so `len` stays in range.
        self.list[self.len] = Some(event);
        self.len += 1;
    }

    /// The events, in the order of the class bits.
    pub fn iter(&self) -> impl Iterator<Item = BusEvent> + '_ {
        self.list[..self.len].iter().flatten().copied()
    }

    /// How many events.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when the frame reported nothing this module knows.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

impl ErrorFrame {
    /// Reads an error frame from the raw id word (with `CAN_ERR_FLAG`) and
    /// its data, as a raw socket delivers it.
    pub fn parse(id_word: u32, data: &[u8]) -> Result<Self, ErrorFrameError> {
        if id_word & CAN_ERR_FLAG == 0 {
            return Err(ErrorFrameError::NotAnErrorFrame { id_word });
        }
        let data: [u8; CAN_ERR_DLC] = data
            .try_into()
            .map_err(|_| ErrorFrameError::Length { len: data.len() })?;
        Ok(ErrorFrame {
            class_bits: id_word & CAN_ERR_MASK,
            data,
        })
    }

    /// The raw id word to send this frame with (`CAN_ERR_FLAG` set).
    pub fn id_word(&self) -> u32 {
        CAN_ERR_FLAG | (self.class_bits & CAN_ERR_MASK)
    }

    /// The transmit and receive error counters, when the frame has them.
    pub fn error_counters(&self) -> Option<(u8, u8)> {
        (self.class_bits & CAN_ERR_CNT != 0).then_some((self.data[6], self.data[7]))
    }

    /// What the frame reports.
    pub fn events(&self) -> BusEvents {
        let mut out = BusEvents {
            list: [None; 13],
            len: 0,
        };
        let class = self.class_bits;
        let crtl = self.data[1];
        if class & CAN_ERR_TX_TIMEOUT != 0 {
            out.push(BusEvent::TxTimeout);
        }
        if class & CAN_ERR_LOSTARB != 0 {
            out.push(BusEvent::LostArbitration { bit: self.data[0] });
        }
        if class & CAN_ERR_CRTL != 0 {
            if crtl & (CAN_ERR_CRTL_RX_OVERFLOW) != 0 {
                out.push(BusEvent::ControllerRxOverflow);
            }
            if crtl & (CAN_ERR_CRTL_TX_OVERFLOW) != 0 {
                out.push(BusEvent::ControllerTxOverflow);
            }
            let (rx_w, tx_w) = (
                crtl & CAN_ERR_CRTL_RX_WARNING != 0,
                crtl & CAN_ERR_CRTL_TX_WARNING != 0,
            );
            if rx_w || tx_w {
                out.push(BusEvent::Warning { rx: rx_w, tx: tx_w });
            }
            let (rx_p, tx_p) = (
                crtl & CAN_ERR_CRTL_RX_PASSIVE != 0,
                crtl & CAN_ERR_CRTL_TX_PASSIVE != 0,
            );
            if rx_p || tx_p {
                out.push(BusEvent::ErrorPassive { rx: rx_p, tx: tx_p });
            }
            if crtl & CAN_ERR_CRTL_ACTIVE != 0 {
                out.push(BusEvent::ErrorActive);
            }
        }
        if class & CAN_ERR_PROT != 0 {
            out.push(BusEvent::Protocol {
                kind: self.data[2],
                location: self.data[3],
            });
        }
        if class & CAN_ERR_TRX != 0 {
            out.push(BusEvent::Transceiver {
                status: self.data[4],
            });
        }
        if class & CAN_ERR_ACK != 0 {
            out.push(BusEvent::NoAck);
        }
        if class & CAN_ERR_BUSOFF != 0 {
            out.push(BusEvent::BusOff);
        }
        if class & CAN_ERR_BUSERROR != 0 {
            out.push(BusEvent::BusError);
        }
        if class & CAN_ERR_RESTARTED != 0 {
            out.push(BusEvent::Restarted);
        }
        out
    }

    /// The error frame the kernel's CAN device layer sends for `event`
    /// (`can_change_state`, `can_bus_off`, `can_restart` in
    /// `drivers/net/can/dev`), with the error counters `tx_errors`,
    /// `rx_errors` where it reports them. For a simulator.
    pub fn reporting(event: BusEvent, tx_errors: u8, rx_errors: u8) -> Self {
        let mut data = [0u8; CAN_ERR_DLC];
        let counters = |data: &mut [u8; CAN_ERR_DLC]| {
            data[6] = tx_errors;
            data[7] = rx_errors;
        };
        let class_bits = match event {
            BusEvent::Warning { rx, tx } => {
                data[1] = flag(rx, CAN_ERR_CRTL_RX_WARNING) | flag(tx, CAN_ERR_CRTL_TX_WARNING);
                counters(&mut data);
                CAN_ERR_CRTL | CAN_ERR_CNT
            }
            BusEvent::ErrorPassive { rx, tx } => {
                data[1] = flag(rx, CAN_ERR_CRTL_RX_PASSIVE) | flag(tx, CAN_ERR_CRTL_TX_PASSIVE);
                counters(&mut data);
                CAN_ERR_CRTL | CAN_ERR_CNT
            }
            BusEvent::ErrorActive => {
                data[1] = CAN_ERR_CRTL_ACTIVE;
                counters(&mut data);
                CAN_ERR_CRTL | CAN_ERR_CNT
            }
            BusEvent::ControllerRxOverflow => {
                data[1] = CAN_ERR_CRTL_RX_OVERFLOW;
                CAN_ERR_CRTL
            }
            BusEvent::ControllerTxOverflow => {
                data[1] = CAN_ERR_CRTL_TX_OVERFLOW;
                CAN_ERR_CRTL
            }
            BusEvent::BusOff => {
                counters(&mut data);
                CAN_ERR_BUSOFF | CAN_ERR_CNT
            }
            BusEvent::Restarted => CAN_ERR_RESTARTED,
            BusEvent::NoAck => {
                data[3] = CAN_ERR_PROT_LOC_ACK;
                counters(&mut data);
                CAN_ERR_ACK | CAN_ERR_PROT | CAN_ERR_BUSERROR | CAN_ERR_CNT
            }
            BusEvent::Protocol { kind, location } => {
                data[2] = kind;
                data[3] = location;
                counters(&mut data);
                CAN_ERR_PROT | CAN_ERR_BUSERROR | CAN_ERR_CNT
            }
            BusEvent::LostArbitration { bit } => {
                data[0] = bit;
                CAN_ERR_LOSTARB
            }
            BusEvent::TxTimeout => CAN_ERR_TX_TIMEOUT,
            BusEvent::Transceiver { status } => {
                data[4] = status;
                CAN_ERR_TRX
            }
            BusEvent::BusError => {
                counters(&mut data);
                CAN_ERR_BUSERROR | CAN_ERR_CNT
            }
        };
        ErrorFrame { class_bits, data }
    }
}

fn flag(on: bool, bit: u8) -> u8 {
    if on {
        bit
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_without_the_error_flag_is_refused() {
        assert_eq!(
            ErrorFrame::parse(0x040, &[0; 8]),
            Err(ErrorFrameError::NotAnErrorFrame { id_word: 0x040 })
        );
        assert_eq!(
            ErrorFrame::parse(CAN_ERR_FLAG | CAN_ERR_BUSOFF, &[0; 5]),
            Err(ErrorFrameError::Length { len: 5 })
        );
    }

    #[test]
    fn each_event_survives_the_trip_through_the_kernel_layout() {
        let events = [
            BusEvent::Warning {
                rx: true,
                tx: false,
            },
            BusEvent::Warning {
                rx: false,
                tx: true,
            },
            BusEvent::ErrorPassive { rx: true, tx: true },
            BusEvent::ErrorActive,
            BusEvent::ControllerRxOverflow,
            BusEvent::ControllerTxOverflow,
            BusEvent::BusOff,
            BusEvent::Restarted,
            BusEvent::LostArbitration { bit: 7 },
            BusEvent::TxTimeout,
            BusEvent::Transceiver { status: 0x04 },
            BusEvent::BusError,
        ];
        for event in events {
            let frame = ErrorFrame::reporting(event, 100, 3);
            let read = ErrorFrame::parse(frame.id_word(), &frame.data).unwrap();
            let got: Vec<BusEvent> = read.events().iter().collect();
            assert_eq!(got, vec![event], "{frame:?}");
        }
    }

    #[test]
    fn no_ack_is_reported_with_its_protocol_location() {
        let frame = ErrorFrame::reporting(BusEvent::NoAck, 128, 0);
        let got: Vec<BusEvent> = frame.events().iter().collect();
        assert!(got.contains(&BusEvent::NoAck));
        assert!(got.contains(&BusEvent::Protocol {
            kind: 0,
            location: CAN_ERR_PROT_LOC_ACK
        }));
        assert_eq!(protocol_location_name(CAN_ERR_PROT_LOC_ACK), "ACK slot");
        assert_eq!(frame.error_counters(), Some((128, 0)));
    }

    #[test]
    fn every_class_bit_at_once_fits_the_event_list() {
        let frame = ErrorFrame {
            class_bits: CAN_ERR_MASK,
            data: [0xFF; 8],
        };
        // Every class, with every controller detail: the controller byte's
        // warning and passive pairs fold into one event each, so 13 is the
        // most there can be (and what the fixed list holds).
        assert_eq!(frame.events().len(), 13);
    }

    /// The constants are the kernel's: read from `linux/can/error.h` where
    /// the machine has the kernel headers (Debian's linux-libc-dev, which
    /// the build's C toolchain brings). Without them the test says so and
    /// fails, rather than passing on nothing.
    #[test]
    fn constants_match_the_kernel_header() {
        let path = "/usr/include/linux/can/error.h";
        let header = std::fs::read_to_string(path)
            .unwrap_or_else(|e| panic!("{path}: {e} (apt-get install linux-libc-dev)"));
        let value = |name: &str| -> u32 {
            let line = header
                .lines()
                .find(|l| l.split_whitespace().nth(1) == Some(name))
                .unwrap_or_else(|| panic!("{name} not in {path}"));
            let token = line
                .split_whitespace()
                .nth(2)
                .unwrap()
                .trim_end_matches('U');
            match token.strip_prefix("0x") {
                Some(hex) => u32::from_str_radix(hex, 16).unwrap(),
                None => token.parse().unwrap(),
            }
        };
        let ours: [(&str, u32); 24] = [
            ("CAN_ERR_DLC", CAN_ERR_DLC as u32),
            ("CAN_ERR_TX_TIMEOUT", CAN_ERR_TX_TIMEOUT),
            ("CAN_ERR_LOSTARB", CAN_ERR_LOSTARB),
            ("CAN_ERR_CRTL", CAN_ERR_CRTL),
            ("CAN_ERR_PROT", CAN_ERR_PROT),
            ("CAN_ERR_TRX", CAN_ERR_TRX),
            ("CAN_ERR_ACK", CAN_ERR_ACK),
            ("CAN_ERR_BUSOFF", CAN_ERR_BUSOFF),
            ("CAN_ERR_BUSERROR", CAN_ERR_BUSERROR),
            ("CAN_ERR_RESTARTED", CAN_ERR_RESTARTED),
            ("CAN_ERR_CNT", CAN_ERR_CNT),
            ("CAN_ERR_CRTL_RX_OVERFLOW", CAN_ERR_CRTL_RX_OVERFLOW.into()),
            ("CAN_ERR_CRTL_TX_OVERFLOW", CAN_ERR_CRTL_TX_OVERFLOW.into()),
            ("CAN_ERR_CRTL_RX_WARNING", CAN_ERR_CRTL_RX_WARNING.into()),
            ("CAN_ERR_CRTL_TX_WARNING", CAN_ERR_CRTL_TX_WARNING.into()),
            ("CAN_ERR_CRTL_RX_PASSIVE", CAN_ERR_CRTL_RX_PASSIVE.into()),
            ("CAN_ERR_CRTL_TX_PASSIVE", CAN_ERR_CRTL_TX_PASSIVE.into()),
            ("CAN_ERR_CRTL_ACTIVE", CAN_ERR_CRTL_ACTIVE.into()),
            ("CAN_ERR_PROT_LOC_ACK", CAN_ERR_PROT_LOC_ACK.into()),
            ("CAN_ERR_PROT_LOC_SOF", 0x03),
            ("CAN_ERR_PROT_LOC_CRC_DEL", 0x18),
            ("CAN_ERR_PROT_LOC_INTERM", 0x12),
            (
                "CAN_ERROR_WARNING_THRESHOLD",
                CAN_ERROR_WARNING_THRESHOLD.into(),
            ),
            (
                "CAN_ERROR_PASSIVE_THRESHOLD",
                CAN_ERROR_PASSIVE_THRESHOLD.into(),
            ),
        ];
        for (name, v) in ours {
            assert_eq!(value(name), v, "{name}");
        }
        // Every location the kernel defines has a name here.
        for line in header.lines().filter(|l| l.contains("CAN_ERR_PROT_LOC_")) {
            let name = line.split_whitespace().nth(1).unwrap();
            let loc = value(name) as u8;
            assert_ne!(protocol_location_name(loc), "unknown location", "{name}");
        }
    }
}
