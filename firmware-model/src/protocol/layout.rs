//! The one Rust statement of every frame layout: a `const` table that
//! `tests/protocol_dbc.rs` checks, field by field, against
//! `protocol/servo.dbc` (parsed with `can-dbc`).
//!
//! Nothing else in the crate knows a start bit, a size, a factor or a COB-ID
//! offset: the typed codec ([`super::Codec`]) and the bus-load budget
//! ([`super::bus_load`]) read them from here. This module has the types of
//! the table and the list [`MESSAGES`]; each message's entry sits in its
//! own module beside its typed form and codec ([`super::message`]),
//! re-exported here as `layout::valve_command::CURRENT_SETPOINT` etc.

pub use super::message::{
    actuator_position, controller_status, emcy, heartbeat, position_setpoint, sync, valve_command,
    valve_command_fd, valve_feedback_fd, valve_pressures, valve_status,
};
use super::{EmitError, NodeIds, NodeRole, ParseError};

/// Byte order of a signal. CANopen (CiA 301) packs every multi-byte value
/// little-endian, so it is the only order the codec implements; it is
/// stated per signal so that the DBC check can compare it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ByteOrder {
    /// Intel order, `@1` in a DBC: least significant byte first.
    LittleEndian,
}

/// Where one signal sits in a frame and how its raw integer maps to SI
/// units: `physical = raw × factor + offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignalLayout {
    /// The signal's DBC name (snake_case).
    pub name: &'static str,
    /// DBC start bit: for little-endian signals the least significant bit,
    /// counted from bit 0 of byte 0.
    pub start_bit: u8,
    /// Width in bits (1..=64).
    pub size: u8,
    /// Byte order.
    pub byte_order: ByteOrder,
    /// Two's-complement signed (`-` in a DBC) or unsigned (`+`).
    pub signed: bool,
    /// Physical units per raw count.
    pub factor: f64,
    /// Physical value of raw 0.
    pub offset: f64,
    /// Smallest raw value a valid frame may carry (the DBC minimum, in
    /// counts).
    pub raw_min: i64,
    /// Largest raw value a valid frame may carry (the DBC maximum, in
    /// counts).
    pub raw_max: i64,
    /// The DBC unit string (SI), empty for counts, codes and bit fields.
    pub unit: &'static str,
}

impl SignalLayout {
    /// The physical value of the raw count `raw`: `raw × factor + offset`.
    ///
    /// A decimal factor below 1 (1e-7, 0.01, …) is not exact in binary, so
    /// for those the count is divided by the exact integer 1/factor instead:
    /// 12 500 µA then gives the double nearest to 0.0125 A, not
    /// 0.012499999999999999.
    pub fn physical(&self, raw: i64) -> f64 {
        let inverse = 1.0 / self.factor;
        let whole = libm::round(inverse);
        if self.factor < 1.0 && libm::fabs(inverse - whole) <= 1e-6 * whole {
            raw as f64 / whole + self.offset
        } else {
            raw as f64 * self.factor + self.offset
        }
    }

    /// The DBC minimum in physical units.
    pub fn min(&self) -> f64 {
        self.physical(self.raw_min)
    }

    /// The DBC maximum in physical units.
    pub fn max(&self) -> f64 {
        self.physical(self.raw_max)
    }

    /// `value` limited to [`SignalLayout::min`]..=[`SignalLayout::max`], for
    /// a value that saturates on the wire (a status figure). NaN stays
    /// NaN, and encoding it is then [`EmitError::NotFinite`].
    pub fn clamp(&self, value: f64) -> f64 {
        if value.is_nan() {
            value
        } else {
            value.clamp(self.min(), self.max())
        }
    }

    fn mask(&self) -> u64 {
        if self.size >= 64 {
            u64::MAX
        } else {
            (1u64 << self.size) - 1
        }
    }

    /// The byte of `data` that holds this signal's lowest bit.
    const fn first_byte(&self) -> usize {
        (self.start_bit / 8) as usize
    }

    /// The 16 bytes of `data` from [`SignalLayout::first_byte`] on (zero
    /// past the end) as one little-endian word: every signal of up to 64
    /// bits lies inside it, whatever its bit offset.
    fn window<const N: usize>(&self, data: &[u8; N]) -> u128 {
        let first = self.first_byte();
        let mut w = [0u8; 16];
        if first < N {
            let end = if first + 16 < N { first + 16 } else { N };
            w[..end - first].copy_from_slice(&data[first..end]);
        }
        u128::from_le_bytes(w)
    }

    /// The raw bits of this signal in `data` (a classic frame's 8 bytes or
    /// an FD payload), sign-extended when signed; no range check.
    pub fn extract_raw<const N: usize>(&self, data: &[u8; N]) -> i64 {
        // (An 8-byte window, as in `insert_raw`, was measured: 4 more
        // instructions a control cycle, not fewer.)
        let bits = ((self.window(data) >> (self.start_bit % 8)) as u64) & self.mask();
        if self.signed && self.size < 64 && bits & (1u64 << (self.size - 1)) != 0 {
            // Sign extension: set every bit above the field.
            (bits | !self.mask()) as i64
        } else {
            bits as i64
        }
    }

    /// Writes `raw` (two's complement, truncated to the field) into `data`;
    /// no range check. Bits of the field past the end of `data` are
    /// dropped.
    pub fn insert_raw<const N: usize>(&self, raw: i64, data: &mut [u8; N]) {
        let shift = self.start_bit % 8;
        let first = self.first_byte();
        if u32::from(shift) + u32::from(self.size) <= 64 && first + 8 <= N {
            // The field lies in 8 bytes (every signal of the classic
            // frames): the same bits through a u64 window, about half the
            // work of the 16-byte one.
            let mask = self.mask() << shift;
            let mut w = [0u8; 8];
            w.copy_from_slice(&data[first..first + 8]);
            let word = (u64::from_le_bytes(w) & !mask) | (((raw as u64) << shift) & mask);
            data[first..first + 8].copy_from_slice(&word.to_le_bytes());
            return;
        }
        self.insert_raw_wide(raw, data);
    }

    /// [`SignalLayout::insert_raw`] through the 16-byte window, for a
    /// field anywhere.
    fn insert_raw_wide<const N: usize>(&self, raw: i64, data: &mut [u8; N]) {
        let shift = self.start_bit % 8;
        let first = self.first_byte();
        let mask = u128::from(self.mask()) << shift;
        let word = (self.window(data) & !mask) | ((u128::from(raw as u64) << shift) & mask);
        let bytes = word.to_le_bytes();
        if first < N {
            let end = if first + 16 < N { first + 16 } else { N };
            data[first..end].copy_from_slice(&bytes[..end - first]);
        }
    }

    /// The raw value of this signal in `data`, checked against
    /// `raw_min..=raw_max`.
    pub fn decode_raw<const N: usize>(
        &self,
        message: &'static str,
        data: &[u8; N],
    ) -> Result<i64, ParseError> {
        let raw = self.extract_raw(data);
        if raw < self.raw_min || raw > self.raw_max {
            return Err(ParseError::OutOfRange {
                message,
                signal: self.name,
                raw,
            });
        }
        Ok(raw)
    }

    /// The physical (SI) value of this signal in `data`, range-checked.
    pub fn decode<const N: usize>(
        &self,
        message: &'static str,
        data: &[u8; N],
    ) -> Result<f64, ParseError> {
        let raw = self.decode_raw(message, data)?;
        Ok(self.physical(raw))
    }

    /// The raw count nearest to the physical `value`, or why it does not
    /// fit.
    pub fn raw_from_physical(&self, message: &'static str, value: f64) -> Result<i64, EmitError> {
        if !value.is_finite() {
            return Err(EmitError::NotFinite {
                message,
                signal: self.name,
            });
        }
        let raw = libm::round((value - self.offset) / self.factor);
        // Compared as f64 before the cast so that huge values cannot wrap.
        if raw < self.raw_min as f64 || raw > self.raw_max as f64 {
            return Err(EmitError::OutOfRange {
                message,
                signal: self.name,
                value,
            });
        }
        Ok(raw as i64)
    }

    /// Writes the physical `value` into `data`.
    pub fn encode<const N: usize>(
        &self,
        message: &'static str,
        value: f64,
        data: &mut [u8; N],
    ) -> Result<(), EmitError> {
        let raw = self.raw_from_physical(message, value)?;
        self.insert_raw(raw, data);
        Ok(())
    }

    /// Writes the raw count `raw` into `data`, checked against
    /// `raw_min..=raw_max`.
    pub fn encode_raw<const N: usize>(
        &self,
        message: &'static str,
        raw: i64,
        data: &mut [u8; N],
    ) -> Result<(), EmitError> {
        if raw < self.raw_min || raw > self.raw_max {
            return Err(EmitError::OutOfRange {
                message,
                signal: self.name,
                value: raw as f64,
            });
        }
        self.insert_raw(raw, data);
        Ok(())
    }
}

/// How a message's 11-bit COB-ID is formed (CiA 301 pre-defined connection
/// set: function code + node id).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CobId {
    /// A broadcast object with a fixed id (SYNC).
    Fixed(u16),
    /// Function code plus the id of one node: a PDO.
    Node {
        /// The function code (e.g. 0x180 for TPDO1).
        function_code: u16,
        /// Whose node id is added.
        node: NodeRole,
    },
    /// Function code plus the id of each node: one frame per node, sent by
    /// that node (EMCY, heartbeat).
    EveryNode {
        /// The function code (0x080 for EMCY, 0x700 for heartbeat).
        function_code: u16,
    },
}

/// Who transmits a message (the DBC `BO_` transmitter).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sender {
    /// One of the product's CANopen nodes.
    Node(NodeRole),
    /// Each node sends its own instance ([`CobId::EveryNode`]).
    AddressedNode,
    /// Test automation or another outside tool (DBC node `automation`).
    TestAutomation,
}

/// The messages of the protocol, one per layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MessageKind {
    /// CiA 301 SYNC with counter.
    Sync,
    /// Valve RPDO1.
    ValveCommand,
    /// Valve TPDO1.
    ValveStatus,
    /// Sensor TPDO1.
    ActuatorPosition,
    /// Valve TPDO2.
    ValvePressures,
    /// Controller RPDO2.
    PositionSetpoint,
    /// Controller TPDO1.
    ControllerStatus,
    /// CiA 301 heartbeat (every node).
    Heartbeat,
    /// CiA 301 EMCY (every node).
    Emcy,
    /// Valve RPDO3, CAN FD only: the command with its dither.
    ValveCommandFd,
    /// Valve TPDO3, CAN FD only: status, spool and the three pressures.
    ValveFeedbackFd,
}

impl MessageKind {
    /// Whether a frame of this message goes out in the CAN FD format (with
    /// bit-rate switching) on a bus in FD mode: the frames of the control
    /// cycle (`sync`, `valve_command_fd`, `valve_feedback_fd`,
    /// `actuator_position`, `controller_status`). CANopen's management
    /// frames (heartbeat, EMCY, NMT, SDO) and `position_setpoint` stay
    /// classic frames in either mode, readable by any CiA 301 tool; they are
    /// not part of the bus-load budget either.
    pub const fn fd_in_fd_mode(self) -> bool {
        matches!(
            self,
            MessageKind::Sync
                | MessageKind::ValveCommandFd
                | MessageKind::ValveFeedbackFd
                | MessageKind::ActuatorPosition
                | MessageKind::ControllerStatus
        )
    }
}

/// The frame format a message is defined in: the DBC's `VFrameFormat`
/// (`StandardCAN` or `StandardCAN_FD`).
///
/// A [`FrameFormat::Classic`] message fits a classic frame; on a bus run in
/// FD mode (`can.fd = true`) the cycle's ones go out with the same id and
/// bytes in the FD format, with bit-rate switching
/// ([`MessageKind::fd_in_fd_mode`]). A [`FrameFormat::Fd`] message exists
/// only in FD mode: it is longer than 8 bytes, or it takes the place of
/// classic messages that FD mode does not send.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameFormat {
    /// Classic CAN (`VFrameFormat` 0, `StandardCAN`, the DBC default).
    Classic,
    /// CAN FD (`VFrameFormat` 14, `StandardCAN_FD`).
    Fd,
}

/// One message: its id rule, sender, data length and signals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MessageLayout {
    /// Which message this is.
    pub kind: MessageKind,
    /// The DBC name; for [`CobId::EveryNode`] messages the DBC has one
    /// message per node named `{name}_{node}` (e.g. `heartbeat_valve`).
    pub name: &'static str,
    /// How the COB-ID is formed.
    pub cob_id: CobId,
    /// Who sends it.
    pub sender: Sender,
    /// The exact number of data bytes: 0..=8, or for an FD message one of
    /// the FD lengths (12, 16, …, 64), padding included.
    pub len: u8,
    /// The frame format the message is defined in.
    pub format: FrameFormat,
    /// The signals, in DBC order.
    pub signals: &'static [SignalLayout],
}

impl MessageLayout {
    /// The 11-bit id of this message with node ids `nodes`; for
    /// [`CobId::EveryNode`] messages, of the instance sent by `node`.
    pub fn id(&self, nodes: &NodeIds, node: NodeRole) -> u16 {
        match self.cob_id {
            CobId::Fixed(id) => id,
            CobId::Node {
                function_code,
                node,
            } => function_code + u16::from(nodes.get(node)),
            CobId::EveryNode { function_code } => function_code + u16::from(nodes.get(node)),
        }
    }

    /// The node whose id forms the COB-ID of a node-addressed message
    /// ([`CobId::Node`]); `None` for a fixed id and for messages that every
    /// node sends.
    pub const fn addressed_node(&self) -> Option<NodeRole> {
        match self.cob_id {
            CobId::Node { node, .. } => Some(node),
            CobId::Fixed(_) | CobId::EveryNode { .. } => None,
        }
    }

    /// The signal called `name`, if this message has one.
    pub fn signal(&self, name: &str) -> Option<&'static SignalLayout> {
        self.signals.iter().find(|s| s.name == name)
    }
}

/// CiA 301 function codes (upper 4 bits of the 11-bit COB-ID).
pub mod function_code {
    /// SYNC (with node id 0) and EMCY (with node id 1..=127).
    pub const SYNC_EMCY: u16 = 0x080;
    /// Transmit PDO 1.
    pub const TPDO1: u16 = 0x180;
    /// Receive PDO 1.
    pub const RPDO1: u16 = 0x200;
    /// Transmit PDO 2.
    pub const TPDO2: u16 = 0x280;
    /// Receive PDO 2.
    pub const RPDO2: u16 = 0x300;
    /// Transmit PDO 3.
    pub const TPDO3: u16 = 0x380;
    /// Receive PDO 3.
    pub const RPDO3: u16 = 0x400;
    /// NMT error control (heartbeat).
    pub const HEARTBEAT: u16 = 0x700;
}

pub(super) const fn unsigned(
    name: &'static str,
    start_bit: u8,
    size: u8,
    raw_min: i64,
    raw_max: i64,
) -> SignalLayout {
    SignalLayout {
        name,
        start_bit,
        size,
        byte_order: ByteOrder::LittleEndian,
        signed: false,
        factor: 1.0,
        offset: 0.0,
        raw_min,
        raw_max,
        unit: "",
    }
}

/// SYNC counter field (1..=240) at `start_bit`.
pub(super) const fn sync_counter(start_bit: u8) -> SignalLayout {
    unsigned("sync_counter", start_bit, 8, 1, 240)
}

/// A position in metres, 0.1 µm per count, ±10 m, as an INTEGER32.
pub(super) const fn position_m(name: &'static str, start_bit: u8) -> SignalLayout {
    SignalLayout {
        name,
        start_bit,
        size: 32,
        byte_order: ByteOrder::LittleEndian,
        signed: true,
        factor: 1e-7,
        offset: 0.0,
        raw_min: -100_000_000,
        raw_max: 100_000_000,
        unit: "m",
    }
}

/// A gauge pressure in pascals: 1 kPa per count from −100 kPa (vacuum) to
/// 65.435 MPa, as an UNSIGNED16.
pub(super) const fn pressure_pa(name: &'static str, start_bit: u8) -> SignalLayout {
    SignalLayout {
        name,
        start_bit,
        size: 16,
        byte_order: ByteOrder::LittleEndian,
        signed: false,
        factor: 1000.0,
        offset: -100_000.0,
        raw_min: 0,
        raw_max: 65_535,
        unit: "Pa",
    }
}

/// Every message of the protocol.
pub const MESSAGES: &[MessageLayout] = &[
    sync::MESSAGE,
    valve_command::MESSAGE,
    valve_status::MESSAGE,
    actuator_position::MESSAGE,
    valve_pressures::MESSAGE,
    position_setpoint::MESSAGE,
    controller_status::MESSAGE,
    heartbeat::MESSAGE,
    emcy::MESSAGE,
    valve_command_fd::MESSAGE,
    valve_feedback_fd::MESSAGE,
];

#[cfg(test)]
mod tests {
    use super::*;

    fn signal(start_bit: u8, size: u8, signed: bool) -> SignalLayout {
        SignalLayout {
            name: "test",
            start_bit,
            size,
            byte_order: ByteOrder::LittleEndian,
            signed,
            factor: 1.0,
            offset: 0.0,
            raw_min: i64::MIN,
            raw_max: i64::MAX,
            unit: "",
        }
    }

    /// Bytes that are not all alike (an xorshift), so that a field read
    /// one bit off shows.
    fn bytes<const N: usize>(seed: u64) -> [u8; N] {
        let mut x = seed | 1;
        core::array::from_fn(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x as u8
        })
    }

    /// The 8-byte window of `insert_raw` writes the bits that its 16-byte
    /// one (`insert_raw_wide`) does, at every offset and width in a classic
    /// frame or an FD payload, and `extract_raw` reads them back.
    fn both_windows_agree<const N: usize>() {
        for start_bit in 0..(8 * N).min(256) as u8 {
            for size in 1..=64u8 {
                for signed in [false, true] {
                    let s = signal(start_bit, size, signed);
                    let data = bytes::<N>(u64::from(start_bit) << 8 | u64::from(size));
                    let raw = bytes::<8>(u64::from(size) << 8 | 7);
                    let raw = i64::from_le_bytes(raw);
                    let mut fast = data;
                    s.insert_raw(raw, &mut fast);
                    let mut wide = data;
                    s.insert_raw_wide(raw, &mut wide);
                    assert_eq!(fast, wide, "{s:?}");
                    // Read back: the field's bits of `raw`, sign-extended
                    // when signed, where the field lies inside `data`.
                    if usize::from(start_bit) + usize::from(size) <= 8 * N {
                        let bits = (raw as u64) & s.mask();
                        let back = if signed && size < 64 && bits >> (size - 1) & 1 == 1 {
                            (bits | !s.mask()) as i64
                        } else {
                            bits as i64
                        };
                        assert_eq!(s.extract_raw(&fast), back, "{s:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn the_narrow_window_is_the_wide_one_in_a_classic_frame() {
        both_windows_agree::<8>();
    }

    #[test]
    fn the_narrow_window_is_the_wide_one_in_an_fd_payload() {
        both_windows_agree::<64>();
    }
}
