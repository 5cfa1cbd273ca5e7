//! A number as a person reads it in a message: as typed when ordinary
//! (`0.25`, `-3`, `125000.5`), in shortest scientific notation when huge
//! or tiny (`1e300`, not 301 digits; `2.5e-7`). Every error and table that
//! repeats a user's number shows it through [`Readable`].

/// `Display` of an `f64` for people: plain for 1e-4 ≤ |v| < 1e6 and for 0,
/// NaN and the infinities; scientific otherwise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Readable(pub f64);

impl core::fmt::Display for Readable {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let v = self.0;
        if v != 0.0 && v.is_finite() && !(1e-4..1e6).contains(&v.abs()) {
            write!(f, "{v:e}")
        } else {
            write!(f, "{v}")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Readable;

    #[test]
    fn ordinary_numbers_as_typed_extreme_ones_scientific() {
        for (v, text) in [
            (0.25, "0.25"),
            (-3.0, "-3"),
            (125000.5, "125000.5"),
            (0.0, "0"),
            (1e300, "1e300"),
            (-1e6, "-1e6"),
            (2.5e-7, "2.5e-7"),
            (f64::NAN, "NaN"),
            (f64::NEG_INFINITY, "-inf"),
        ] {
            assert_eq!(Readable(v).to_string(), text, "{v:?}");
        }
    }
}
