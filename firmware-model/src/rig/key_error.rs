//! A rig-file value outside its range, naming the key as the file writes
//! it (`section.key`): the one error shape of every rig-file section's
//! range checks (`[hydraulics]`, the plant's sections, hil-sim's
//! `[faults]`).

use thiserror::Error;

use crate::readable::Readable;

/// Why one rig-file value was rejected; every variant names the key as
/// `section.key` (e.g. `pilot.time_constant_s`).
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum KeyError {
    /// The value is NaN or infinite.
    #[error("rig file key `{key}` must be a finite number, got {}", Readable(*value))]
    NotFinite {
        /// The key, as `section.key`.
        key: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// A value that must be strictly positive is not.
    #[error("rig file key `{key}` must be > 0, got {}", Readable(*value))]
    NotPositive {
        /// The key, as `section.key`.
        key: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// A value that must be ≥ 0 is negative.
    #[error("rig file key `{key}` must be >= 0, got {}", Readable(*value))]
    Negative {
        /// The key, as `section.key`.
        key: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// A fraction lies outside 0..=1.
    #[error("rig file key `{key}` must be a fraction in [0, 1], got {}", Readable(*value))]
    NotAFraction {
        /// The key, as `section.key`.
        key: &'static str,
        /// The rejected value.
        value: f64,
    },
}

impl KeyError {
    /// Checks that `value` is finite (any sign).
    pub fn finite(key: &'static str, value: f64) -> Result<(), KeyError> {
        if value.is_finite() {
            Ok(())
        } else {
            Err(KeyError::NotFinite { key, value })
        }
    }

    /// Checks that `value` is finite and > 0.
    pub fn positive(key: &'static str, value: f64) -> Result<(), KeyError> {
        KeyError::finite(key, value)?;
        if value <= 0.0 {
            return Err(KeyError::NotPositive { key, value });
        }
        Ok(())
    }

    /// Checks that `value` is finite and ≥ 0.
    pub fn non_negative(key: &'static str, value: f64) -> Result<(), KeyError> {
        KeyError::finite(key, value)?;
        if value < 0.0 {
            return Err(KeyError::Negative { key, value });
        }
        Ok(())
    }

    /// Checks that `value` is a fraction in [0, 1].
    pub fn fraction(key: &'static str, value: f64) -> Result<(), KeyError> {
        KeyError::finite(key, value)?;
        if !(0.0..=1.0).contains(&value) {
            return Err(KeyError::NotAFraction { key, value });
        }
        Ok(())
    }

    /// The key, as `section.key`.
    pub fn key(&self) -> &'static str {
        match *self {
            KeyError::NotFinite { key, .. }
            | KeyError::NotPositive { key, .. }
            | KeyError::Negative { key, .. }
            | KeyError::NotAFraction { key, .. } => key,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_check_names_the_key_and_the_bound() {
        assert_eq!(KeyError::positive("a.b", 1.0), Ok(()));
        assert_eq!(
            KeyError::positive("a.b", 0.0),
            Err(KeyError::NotPositive {
                key: "a.b",
                value: 0.0
            })
        );
        assert_eq!(KeyError::non_negative("a.b", 0.0), Ok(()));
        assert!(matches!(
            KeyError::non_negative("a.b", f64::NAN),
            Err(KeyError::NotFinite { key: "a.b", .. })
        ));
        assert_eq!(KeyError::fraction("a.b", 1.0), Ok(()));
        assert_eq!(
            KeyError::fraction("a.b", -0.5).map_err(|e| e.key()),
            Err("a.b")
        );
        assert!(matches!(
            KeyError::finite("a.b", f64::NEG_INFINITY),
            Err(KeyError::NotFinite { .. })
        ));
    }
}
