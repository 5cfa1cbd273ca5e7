//! Gauss–Legendre quadrature, for the few integrals that have no closed form:
//! the Fourier fundamental of the response (Fig. 5) and ζ_C (Sec. 4 (c)),
//! exactly where the paper integrates numerically too.

use core::ops::{Add, Mul};

/// What a rule can integrate: a number, or several integrals of the same
/// points at once ([`Two`]: the integrand is evaluated once per node).
pub(crate) trait Integrand: Copy + Add<Output = Self> + Mul<f64, Output = Self> {
    /// The empty sum.
    const ZERO: Self;
}

impl Integrand for f64 {
    const ZERO: f64 = 0.0;
}

/// Two integrals at once (e.g. a Fourier coefficient pair).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Two(pub(crate) f64, pub(crate) f64);

impl Add for Two {
    type Output = Two;
    fn add(self, other: Two) -> Two {
        Two(self.0 + other.0, self.1 + other.1)
    }
}

impl Mul<f64> for Two {
    type Output = Two;
    fn mul(self, k: f64) -> Two {
        Two(self.0 * k, self.1 * k)
    }
}

impl Integrand for Two {
    const ZERO: Two = Two(0.0, 0.0);
}

/// An N-point Gauss–Legendre rule on [−1, 1], nodes found by Newton's method
/// on the Legendre polynomial P_N (no tables to mistype, no allocation).
#[derive(Debug, Clone, Copy)]
pub(crate) struct GaussLegendre<const N: usize> {
    nodes: [f64; N],
    weights: [f64; N],
}

impl<const N: usize> GaussLegendre<N> {
    /// Computes the rule (about N² · 10 flops; build it once and reuse it).
    pub(crate) fn new() -> Self {
        let mut nodes = [0.0; N];
        let mut weights = [0.0; N];
        let n = N as f64;
        for i in 0..N {
            // Chebyshev-like first guess of the i-th root, then Newton.
            let mut x = libm::cos(core::f64::consts::PI * (i as f64 + 0.75) / (n + 0.5));
            let mut derivative = 0.0;
            for _ in 0..100 {
                let (p, dp) = legendre(N, x);
                derivative = dp;
                let step = p / dp;
                x -= step;
                if libm::fabs(step) < 1e-16 {
                    break;
                }
            }
            nodes[i] = x;
            weights[i] = 2.0 / ((1.0 - x * x) * derivative * derivative);
        }
        GaussLegendre { nodes, weights }
    }

    /// ∫_a^b f(x) dx over one panel.
    pub(crate) fn integrate<T: Integrand>(&self, a: f64, b: f64, mut f: impl FnMut(f64) -> T) -> T {
        let half = 0.5 * (b - a);
        let mid = 0.5 * (a + b);
        let mut sum = T::ZERO;
        for (x, w) in self.nodes.iter().zip(self.weights.iter()) {
            sum = sum + f(mid + half * x) * *w;
        }
        sum * half
    }

    /// ∫_a^b f over `panels` equal panels.
    pub(crate) fn integrate_panels<T: Integrand>(
        &self,
        a: f64,
        b: f64,
        panels: usize,
        mut f: impl FnMut(f64) -> T,
    ) -> T {
        let width = (b - a) / panels as f64;
        (0..panels).fold(T::ZERO, |sum, k| {
            let lo = a + width * k as f64;
            sum + self.integrate(lo, lo + width, &mut f)
        })
    }

    /// ∫_a^b f with `levels` panels graded geometrically towards `b` (ratio
    /// ½, down to a width of (b − a)·2^−levels) and one for the rest, for integrands that are smooth except for a
    /// power-law behaviour at `b`, such as q ∝ τ₂ (1 + c τ₂^φ) at the end of
    /// a closing segment.
    pub(crate) fn integrate_graded_to_end<T: Integrand>(
        &self,
        a: f64,
        b: f64,
        levels: u32,
        mut f: impl FnMut(f64) -> T,
    ) -> T {
        let mut sum = T::ZERO;
        let mut lo = a;
        let mut width = 0.5 * (b - a);
        for _ in 0..levels {
            sum = sum + self.integrate(lo, lo + width, &mut f);
            lo += width;
            width *= 0.5;
        }
        sum + self.integrate(lo, b, &mut f)
    }
}

impl<const N: usize> Default for GaussLegendre<N> {
    fn default() -> Self {
        Self::new()
    }
}

/// P_n(x) and P_n'(x) by the three-term recurrence.
fn legendre(n: usize, x: f64) -> (f64, f64) {
    let (mut p0, mut p1) = (1.0, x);
    for k in 2..=n {
        let k = k as f64;
        let p2 = ((2.0 * k - 1.0) * x * p1 - (k - 1.0) * p0) / k;
        p0 = p1;
        p1 = p2;
    }
    let nf = n as f64;
    (p1, nf * (x * p1 - p0) / (x * x - 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integrates_polynomials_exactly_and_smooth_functions_well() {
        let rule = GaussLegendre::<10>::new();
        // Exact for degree ≤ 19.
        let exact = 2.0 / 19.0 + 2.0 / 3.0;
        let got = rule.integrate(-1.0, 1.0, |x| libm::pow(x, 18.0) + x * x);
        assert!((got - exact).abs() < 1e-14, "{got} vs {exact}");
        let got = rule.integrate_panels(0.0, core::f64::consts::PI, 4, libm::sin);
        assert!((got - 2.0).abs() < 1e-14);
        // x^1.05 has an unbounded second derivative at 0 (mirrored to the end).
        let got = rule.integrate_graded_to_end(0.0, 1.0, 40, |x| libm::pow(1.0 - x, 1.05));
        assert!((got - 1.0 / 2.05).abs() < 1e-13, "{got}");
    }
}
