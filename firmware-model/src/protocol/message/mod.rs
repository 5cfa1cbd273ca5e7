//! The messages of the protocol, one module each, like smoltcp's `Repr`s:
//! each module holds the message's layout entry (its signals and
//! [`MessageLayout`]), its typed struct with SI field names
//! (`current_setpoint_a`, `spool_position_m`, …) and its [`MessageRepr`]
//! impl, the one place that maps fields to signals both ways. Ids, roles
//! and lengths come from the layout; the [`Codec`](super::Codec) only
//! looks up the id and dispatches.
//!
//! The list of messages is written once, in the `messages!` invocation
//! below: it makes the [`Message`] enum, the dispatch of parse and emit,
//! and [`visit_messages`], over which the tests iterate.

pub mod actuator_position;
pub mod controller_status;
pub mod emcy;
pub mod heartbeat;
pub mod position_setpoint;
pub mod sync;
pub mod valve_command;
pub mod valve_pressures;
pub mod valve_status;

pub use actuator_position::ActuatorPosition;
pub use controller_status::ControllerStatus;
pub use emcy::Emcy;
pub use heartbeat::Heartbeat;
pub use position_setpoint::PositionSetpoint;
pub use sync::SyncObject;
pub use valve_command::ValveCommand;
pub use valve_pressures::ValvePressures;
pub use valve_status::ValveStatus;

use super::layout::{MessageKind, MessageLayout, SignalLayout};
use super::{EmitError, NodeRole, ParseError, SyncCounter};

/// One message's typed form and its codec: decode from and encode into
/// the payload that [`MessageRepr::LAYOUT`] describes.
///
/// The COB-ID is formed from the layout and [`MessageRepr::node`]; the
/// [`Codec`](super::Codec) adds it ([`Codec::emit_repr`](super::Codec::emit_repr)).
pub trait MessageRepr: Copy + core::fmt::Debug + PartialEq + Into<Message> {
    /// The layout entry: id rule, sender, length and signals.
    const LAYOUT: &'static MessageLayout;

    /// Why [`MessageRepr::encode`] can fail: [`core::convert::Infallible`]
    /// for messages whose field types hold only encodable values.
    type EmitError: Into<EmitError> + core::fmt::Debug;

    /// The node whose id forms the COB-ID: the layout's for node-addressed
    /// messages (the controller for SYNC's fixed id); messages sent by
    /// every node ([`CobId::EveryNode`](super::layout::CobId::EveryNode))
    /// carry it in a field and override this.
    fn node(&self) -> NodeRole {
        Self::LAYOUT
            .addressed_node()
            .unwrap_or(NodeRole::Controller)
    }

    /// Decodes the payload received on the id of `node`: exactly
    /// `LAYOUT.len` data bytes, zero-padded to 8.
    fn decode(node: NodeRole, data: &[u8; 8]) -> Result<Self, ParseError>;

    /// Encodes into `data` (all zero on entry); bytes past `LAYOUT.len`
    /// stay zero.
    fn encode(&self, data: &mut [u8; 8]) -> Result<(), Self::EmitError>;

    /// Decodes `data` of any length received on the id of `node`: a length
    /// other than `LAYOUT.len` is [`ParseError::WrongLength`].
    fn parse(node: NodeRole, data: &[u8]) -> Result<Self, ParseError> {
        if data.len() != usize::from(Self::LAYOUT.len) {
            return Err(ParseError::WrongLength {
                message: Self::LAYOUT.name,
                expected: Self::LAYOUT.len,
                actual: data.len(),
            });
        }
        let mut d = [0u8; 8];
        d[..data.len()].copy_from_slice(data);
        Self::decode(node, &d)
    }
}

/// Something done once per message type, e.g. a test run for each
/// ([`visit_messages`]).
pub trait MessageVisitor {
    /// Called once with each message type.
    fn visit<M: MessageRepr>(&mut self);
}

/// Raw value as the unsigned integer type of an in-range field.
///
/// Only used on values that [`SignalLayout::decode_raw`] range-checked
/// against a layout whose `raw_min..=raw_max` fits the target type, so the
/// conversion is exact; the fallback is never taken.
fn narrow<T: TryFrom<i64> + Default>(raw: i64) -> T {
    T::try_from(raw).unwrap_or_default()
}

/// Reads the signals of one received payload; errors name the message.
struct Reader<'a> {
    message: &'static str,
    data: &'a [u8; 8],
}

impl<'a> Reader<'a> {
    fn new(layout: &MessageLayout, data: &'a [u8; 8]) -> Self {
        Reader {
            message: layout.name,
            data,
        }
    }

    /// The raw count, range-checked.
    fn raw(&self, s: &SignalLayout) -> Result<i64, ParseError> {
        s.decode_raw(self.message, self.data)
    }

    /// The raw count as an unsigned type the signal's range fits.
    fn unsigned<T: TryFrom<i64> + Default>(&self, s: &SignalLayout) -> Result<T, ParseError> {
        self.raw(s).map(narrow)
    }

    /// The physical (SI) value, range-checked.
    fn physical(&self, s: &SignalLayout) -> Result<f64, ParseError> {
        s.decode(self.message, self.data)
    }

    /// A SYNC counter (1..=240).
    fn counter(&self, s: &SignalLayout) -> Result<SyncCounter, ParseError> {
        self.enumerated(s, SyncCounter::new)
    }

    /// A bit field whose bits in `reserved` must be clear.
    fn word<T: TryFrom<i64> + Default>(
        &self,
        s: &SignalLayout,
        reserved: u64,
    ) -> Result<T, ParseError> {
        let raw = self.raw(s)?;
        let bits = (raw as u64) & reserved;
        if bits != 0 {
            return Err(ParseError::ReservedBits {
                message: self.message,
                signal: s.name,
                bits,
            });
        }
        Ok(narrow(raw))
    }

    /// One of the enumerated values `from_raw` knows.
    fn enumerated<T>(
        &self,
        s: &SignalLayout,
        from_raw: impl Fn(u8) -> Option<T>,
    ) -> Result<T, ParseError> {
        let raw = self.raw(s)?;
        from_raw(narrow(raw)).ok_or(ParseError::OutOfRange {
            message: self.message,
            signal: s.name,
            raw,
        })
    }
}

/// Writes the signals of one payload; errors name the message and signal.
struct Writer<'a> {
    message: &'static str,
    data: &'a mut [u8; 8],
}

impl<'a> Writer<'a> {
    fn new(layout: &MessageLayout, data: &'a mut [u8; 8]) -> Self {
        Writer {
            message: layout.name,
            data,
        }
    }

    /// The physical value, or why it does not fit (not finite, out of
    /// range).
    fn physical(&mut self, s: &SignalLayout, value: f64) -> Result<(), EmitError> {
        s.encode(self.message, value, self.data)
    }

    /// A value whose Rust type holds exactly the signal's range (a `u8` in
    /// an 8-bit field, a [`SyncCounter`] in 1..=240, an enum's wire byte):
    /// nothing to check.
    fn exact(&mut self, s: &SignalLayout, raw: u64) {
        s.insert_raw(raw as i64, self.data);
    }

    /// A bit field whose bits in `reserved` must be clear.
    fn word(&mut self, s: &SignalLayout, bits: u64, reserved: u64) -> Result<(), EmitError> {
        if bits & reserved != 0 {
            return Err(EmitError::ReservedBits {
                message: self.message,
                signal: s.name,
                bits: bits & reserved,
            });
        }
        s.insert_raw(bits as i64, self.data);
        Ok(())
    }
}

/// Writes the list of messages once: the [`Message`] enum, `From` each
/// message, the dispatch by [`MessageKind`] and [`visit_messages`].
macro_rules! messages {
    ($($(#[$doc:meta])* $kind:ident($ty:ident),)*) => {
        /// Any message of the protocol.
        #[derive(Debug, Clone, Copy, PartialEq)]
        pub enum Message {
            $($(#[$doc])* $kind($ty),)*
        }

        $(impl From<$ty> for Message {
            fn from(m: $ty) -> Message {
                Message::$kind(m)
            }
        })*

        impl Message {
            /// The layout of this message.
            pub fn layout(&self) -> &'static MessageLayout {
                match self {
                    $(Message::$kind(_) => <$ty as MessageRepr>::LAYOUT,)*
                }
            }

            /// The node whose id forms this message's COB-ID.
            pub fn node(&self) -> NodeRole {
                match self {
                    $(Message::$kind(m) => m.node(),)*
                }
            }

            /// Decodes `data` as the message `kind`, received on the id of
            /// `node`.
            pub(crate) fn parse(
                kind: MessageKind,
                node: NodeRole,
                data: &[u8],
            ) -> Result<Message, ParseError> {
                match kind {
                    $(MessageKind::$kind => $ty::parse(node, data).map(Message::$kind),)*
                }
            }

            /// Encodes into `data` (all zero on entry).
            pub(crate) fn encode(&self, data: &mut [u8; 8]) -> Result<(), EmitError> {
                match self {
                    $(Message::$kind(m) => m.encode(data).map_err(Into::into),)*
                }
            }
        }

        /// Calls `visitor` once with each message type, in the order of
        /// [`layout::MESSAGES`](super::layout::MESSAGES).
        pub fn visit_messages(visitor: &mut impl MessageVisitor) {
            $(visitor.visit::<$ty>();)*
        }
    };
}

messages! {
    /// SYNC.
    Sync(SyncObject),
    /// Valve RPDO1.
    ValveCommand(ValveCommand),
    /// Valve TPDO1.
    ValveStatus(ValveStatus),
    /// Sensor TPDO1.
    ActuatorPosition(ActuatorPosition),
    /// Valve TPDO2.
    ValvePressures(ValvePressures),
    /// Controller RPDO2.
    PositionSetpoint(PositionSetpoint),
    /// Controller TPDO1.
    ControllerStatus(ControllerStatus),
    /// Heartbeat of any node.
    Heartbeat(Heartbeat),
    /// EMCY of any node.
    Emcy(Emcy),
}
