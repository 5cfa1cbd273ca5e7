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
pub mod valve_command_fd;
pub mod valve_feedback_fd;
pub mod valve_pressures;
pub mod valve_status;

pub use actuator_position::ActuatorPosition;
pub use controller_status::ControllerStatus;
pub use emcy::Emcy;
pub use heartbeat::Heartbeat;
pub use position_setpoint::PositionSetpoint;
pub use sync::SyncObject;
pub use valve_command::ValveCommand;
pub use valve_command_fd::ValveCommandFd;
pub use valve_feedback_fd::ValveFeedbackFd;
pub use valve_pressures::ValvePressures;
pub use valve_status::ValveStatus;

use super::frame::{Payload, MAX_DATA_LEN};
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
    /// `LAYOUT.len` data bytes, zero-padded to [`MAX_DATA_LEN`].
    fn decode(node: NodeRole, data: &Payload) -> Result<Self, ParseError>;

    /// Encodes into `data` (all zero on entry); bytes past `LAYOUT.len`
    /// stay zero.
    fn encode(&self, data: &mut Payload) -> Result<(), Self::EmitError>;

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
        // The layout's constant length (checked equal above): a copy of a
        // known size, without a call to memcpy.
        let mut d = [0u8; MAX_DATA_LEN];
        d[..usize::from(Self::LAYOUT.len)].copy_from_slice(data);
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

/// [`SignalLayout::physical`] in plain arithmetic: the same value for every
/// signal of the protocol (the test `physical_of_is_the_layouts` checks each
/// at its range ends and between), but with the exact divisor 1/factor
/// rounded by an addition instead of `libm::round`, so that for a constant
/// signal the compiler folds it.
#[inline(always)]
fn physical_of(s: &SignalLayout, raw: i64) -> f64 {
    let inverse = 1.0 / s.factor;
    // round(inverse) for inverse > 1 (factor < 1, the only case used).
    let whole = (inverse + 0.5) as u64 as f64;
    if s.factor < 1.0 && libm::fabs(inverse - whole) <= 1e-6 * whole {
        raw as f64 / whole + s.offset
    } else {
        raw as f64 * s.factor + s.offset
    }
}

/// `libm::round` (halves away from zero) for a finite `x`, by truncation:
/// x − trunc(x) is exact, so the comparison with ½ decides as `round` does.
/// (The sign of a zero result may differ; the callers cast it to an
/// integer.)
#[inline(always)]
fn round_half_away(x: f64) -> f64 {
    // 2⁵²: from there on every double is a whole number.
    if x.is_nan() || libm::fabs(x) >= 4_503_599_627_370_496.0 {
        return x;
    }
    let whole = x as i64 as f64;
    let fraction = x - whole;
    if fraction >= 0.5 {
        whole + 1.0
    } else if fraction <= -0.5 {
        whole - 1.0
    } else {
        whole
    }
}

/// [`SignalLayout::clamp`]: `value` limited to the signal's range in
/// physical units (NaN stays NaN), with the range ends from
/// [`physical_of`], so that for a constant signal they fold.
#[inline(always)]
pub(crate) fn saturate(s: &SignalLayout, value: f64) -> f64 {
    if value.is_nan() {
        value
    } else {
        value.clamp(physical_of(s, s.raw_min), physical_of(s, s.raw_max))
    }
}

/// Reads the signals of one received payload; errors name the message.
struct Reader<'a> {
    message: &'static str,
    data: &'a Payload,
}

impl<'a> Reader<'a> {
    fn new(layout: &MessageLayout, data: &'a Payload) -> Self {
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

    /// The physical (SI) value, range-checked: [`SignalLayout::decode`],
    /// inlined so that on a signal known at compile time everything but the
    /// bit extraction, the range check and one multiply or divide folds
    /// away ([`physical_of`]).
    #[inline(always)]
    fn physical(&self, s: &SignalLayout) -> Result<f64, ParseError> {
        let raw = s.decode_raw(self.message, self.data)?;
        Ok(physical_of(s, raw))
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
    data: &'a mut Payload,
}

impl<'a> Writer<'a> {
    fn new(layout: &MessageLayout, data: &'a mut Payload) -> Self {
        Writer {
            message: layout.name,
            data,
        }
    }

    /// The physical value, or why it does not fit (not finite, out of
    /// range): [`SignalLayout::encode`], inlined and with its rounding in
    /// plain arithmetic ([`round_half_away`]), so that for a constant
    /// signal only the division, the rounding and the range check remain
    /// (the test `writer_is_the_layouts_encode` compares the two).
    #[inline(always)]
    fn physical(&mut self, s: &SignalLayout, value: f64) -> Result<(), EmitError> {
        if !value.is_finite() {
            return Err(EmitError::NotFinite {
                message: self.message,
                signal: s.name,
            });
        }
        let raw = round_half_away((value - s.offset) / s.factor);
        // Compared as f64 before the cast so that huge values cannot wrap.
        if raw < s.raw_min as f64 || raw > s.raw_max as f64 {
            return Err(EmitError::OutOfRange {
                message: self.message,
                signal: s.name,
                value,
            });
        }
        s.insert_raw(raw as i64, self.data);
        Ok(())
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
            pub(crate) fn encode(&self, data: &mut Payload) -> Result<(), EmitError> {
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
    /// Valve RPDO3 (CAN FD).
    ValveCommandFd(ValveCommandFd),
    /// Valve TPDO3 (CAN FD).
    ValveFeedbackFd(ValveFeedbackFd),
}

#[cfg(test)]
mod tests {
    use super::*;

    struct SameAsLayout(usize);

    impl MessageVisitor for SameAsLayout {
        fn visit<M: MessageRepr>(&mut self) {
            for s in M::LAYOUT.signals {
                let (lo, hi) = (s.raw_min, s.raw_max);
                let mid = lo / 2 + hi / 2;
                for raw in [
                    lo,
                    lo + 1,
                    mid - 7,
                    mid,
                    mid + 13,
                    hi - 1,
                    hi,
                    0,
                    1,
                    -1,
                    12_345,
                ] {
                    assert_eq!(
                        physical_of(s, raw).to_bits(),
                        s.physical(raw).to_bits(),
                        "{}.{} raw {raw}",
                        M::LAYOUT.name,
                        s.name
                    );
                    self.0 += 1;
                }
            }
        }
    }

    #[test]
    fn round_half_away_is_libm_round() {
        let mut x: f64 = 1e-3;
        while x < 1e17 {
            for v in [
                x,
                x + 0.5,
                x - 0.5,
                libm::floor(x) + 0.5,
                0.49999999999999994,
                2.5,
            ] {
                for v in [v, -v] {
                    assert_eq!(round_half_away(v), libm::round(v), "{v:e}");
                }
            }
            x *= 1.37;
        }
    }

    struct EncodeAsLayout(usize);

    impl MessageVisitor for EncodeAsLayout {
        fn visit<M: MessageRepr>(&mut self) {
            let name = M::LAYOUT.name;
            for s in M::LAYOUT.signals {
                let (lo, hi) = (s.physical(s.raw_min), s.physical(s.raw_max));
                let span = hi - lo;
                let mut check = |value: f64| {
                    let (mut a, mut b) = ([0u8; MAX_DATA_LEN], [0u8; MAX_DATA_LEN]);
                    let ours = Writer::new(M::LAYOUT, &mut a).physical(s, value);
                    let theirs = s.encode(name, value, &mut b);
                    assert_eq!(ours, theirs, "{name}.{} {value:e}", s.name);
                    assert_eq!(a, b, "{name}.{} {value:e}", s.name);
                    self.0 += 1;
                };
                for value in [f64::NAN, f64::INFINITY, lo - span, hi + span, 1e300, 0.0] {
                    check(value);
                }
                for k in 0..=200 {
                    // Across the range, on and between the counts.
                    let value = lo + span * f64::from(k) / 200.0;
                    check(value);
                    check(value + 0.5 * s.factor);
                    check(value - 0.5 * s.factor);
                }
            }
        }
    }

    #[test]
    fn writer_is_the_layouts_encode() {
        let mut v = EncodeAsLayout(0);
        visit_messages(&mut v);
        assert!(v.0 > 1000, "{} values compared", v.0);
    }

    struct SaturateAsLayout(usize);

    impl MessageVisitor for SaturateAsLayout {
        fn visit<M: MessageRepr>(&mut self) {
            for s in M::LAYOUT.signals {
                let (lo, hi) = (s.min(), s.max());
                for v in [
                    f64::NAN,
                    f64::NEG_INFINITY,
                    lo - 1.0,
                    lo,
                    0.5 * (lo + hi),
                    hi,
                    1e300,
                ] {
                    assert_eq!(saturate(s, v).to_bits(), s.clamp(v).to_bits(), "{}", s.name);
                    self.0 += 1;
                }
            }
        }
    }

    #[test]
    fn saturate_is_the_layouts_clamp() {
        let mut v = SaturateAsLayout(0);
        visit_messages(&mut v);
        assert!(v.0 > 100, "{} values compared", v.0);
    }

    #[test]
    fn physical_of_is_the_layouts() {
        let mut v = SameAsLayout(0);
        visit_messages(&mut v);
        assert!(v.0 > 100, "{} values compared", v.0);
    }
}
