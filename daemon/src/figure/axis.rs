//! The figures' axes: where a value falls, and the ticks and labels of
//! linear and logarithmic axes (the conventions of [`super`]).

use plotters::coord::combinators::IntoLogRange;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};

/// An axis: where a value falls along it, as a fraction 0..=1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Axis {
    /// Linear from the first to the second value.
    Linear(f64, f64),
    /// Logarithmic from the first to the second value (both > 0).
    Log(f64, f64),
}

impl Axis {
    /// The fraction of the axis at `value`.
    pub fn unit(&self, value: f64) -> f64 {
        match *self {
            Axis::Linear(lo, hi) => (value - lo) / (hi - lo),
            Axis::Log(lo, hi) => (value / lo).ln() / (hi / lo).ln(),
        }
    }

    /// The value at fraction `unit` of the axis.
    pub fn value(&self, unit: f64) -> f64 {
        match *self {
            Axis::Linear(lo, hi) => lo + unit * (hi - lo),
            Axis::Log(lo, hi) => lo * (hi / lo).powf(unit),
        }
    }

    /// The tick label of `value` on this axis.
    pub fn label(&self, value: f64) -> String {
        match *self {
            Axis::Linear(lo, hi) => tick_label(value, linear_ticks(lo, hi).1),
            Axis::Log(..) => decade_label(value),
        }
    }
}

/// A plotters coordinate with our ticks: bold (labelled) and light ones.
/// (plotters' own `with_key_points` loses the value formatter of an f64
/// axis, which the mesh needs even when it is given a label formatter.)
pub struct Ticked<R> {
    inner: R,
    bold: Vec<f64>,
    light: Vec<f64>,
}

impl<R: Ranged<ValueType = f64>> Ranged for Ticked<R> {
    type ValueType = f64;
    type FormatOption = DefaultFormatting;

    fn range(&self) -> std::ops::Range<f64> {
        self.inner.range()
    }

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.inner.map(value, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.light.clone()
        } else {
            self.bold.clone()
        }
    }

    fn axis_pixel_range(&self, limit: (i32, i32)) -> std::ops::Range<i32> {
        self.inner.axis_pixel_range(limit)
    }
}

/// A linear plotters axis from `lo` to `hi` with [`linear_ticks`].
pub fn linear_coord(lo: f64, hi: f64) -> Ticked<plotters::coord::types::RangedCoordf64> {
    Ticked {
        inner: (lo..hi).into(),
        bold: linear_ticks(lo, hi).0,
        light: Vec::new(),
    }
}

/// A log plotters axis from `lo` to `hi` with [`decades`] and
/// [`log_minor_ticks`].
pub fn log_coord(lo: f64, hi: f64) -> Ticked<plotters::coord::combinators::LogCoord<f64>> {
    Ticked {
        inner: (lo..hi).log_scale().into(),
        bold: decades(lo, hi),
        light: log_minor_ticks(lo, hi),
    }
}

/// Ticks at 1, 2 or 5 × 10ᵏ (3 × 10ᵏ where that divides the range) from
/// `lo` to `hi`, at most 9 of them, and the decimals their step needs.
pub fn linear_ticks(lo: f64, hi: f64) -> (Vec<f64>, usize) {
    let span = hi - lo;
    if !(span > 0.0 && span.is_finite()) {
        return (vec![lo], 0);
    }
    let raw = span / 6.0;
    let decade = 10f64.powf(raw.log10().floor());
    // 3 × 10ᵏ only where it divides the range (degrees: 0..180 by 30).
    let whole = |x: f64| (x - x.round()).abs() < 1e-9;
    let step = [1.0, 2.0, 3.0, 5.0, 10.0]
        .iter()
        .map(|m| m * decade)
        .filter(|s| (*s / decade - 3.0).abs() > 0.5 || (whole(span / s) && whole(lo / s)))
        .find(|s| span / s <= 8.0)
        .unwrap_or(10.0 * decade);
    let first = (lo / step - 1e-9).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    let ticks = (first..=last).map(|k| k as f64 * step).collect();
    let decimals = (-step.log10().floor()).max(0.0) as usize;
    (ticks, decimals)
}

/// `value` with `decimals` decimals, a true minus sign, and zero unsigned.
pub fn tick_label(value: f64, decimals: usize) -> String {
    let text = format!("{value:.decimals$}");
    let zero = text
        .trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.');
    if zero {
        text.trim_start_matches('-').to_owned()
    } else {
        text.replace('-', "\u{2212}")
    }
}

/// The decades 10ᵏ within [`lo`, `hi`], both ends included when they are
/// decades.
pub fn decades(lo: f64, hi: f64) -> Vec<f64> {
    let first = (lo.log10() - 1e-9).ceil() as i32;
    let last = (hi.log10() + 1e-9).floor() as i32;
    (first..=last).map(|k| 10f64.powi(k)).collect()
}

/// The decades around [`lo`, `hi`] (both > 0): the largest 10ᵏ ≤ lo and
/// the smallest 10ᵏ ≥ hi, so that a log axis over them has labelled ends.
pub fn decade_bounds(lo: f64, hi: f64) -> (f64, f64) {
    (
        10f64.powi((lo.log10() + 1e-9).floor() as i32),
        10f64.powi((hi.log10() - 1e-9).ceil() as i32),
    )
}

/// The minor ticks of a log axis: 2…9 × 10ᵏ within [`lo`, `hi`].
pub fn log_minor_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let first = lo.log10().floor() as i32;
    let last = hi.log10().ceil() as i32;
    (first..last)
        .flat_map(|k| (2..10).map(move |m| f64::from(m) * 10f64.powi(k)))
        .filter(|v| *v > lo && *v < hi)
        .collect()
}

/// A decade as a person writes it: 0.01, 0.1, 1, 10, 100.
pub fn decade_label(value: f64) -> String {
    let k = value.log10().round() as i32;
    if (-4..=5).contains(&k) {
        format!("{:.*}", k.min(0).unsigned_abs() as usize, 10f64.powi(k))
    } else {
        format!("1e{k}")
    }
}
