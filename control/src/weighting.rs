//! Authority weighting `mu(theta_d)`, eq. (9): a generalised bell.

use crate::activity::pow;
use crate::params::WeightingParams;

/// `mu = 1 / (1 + |(theta_d - omega_3)/omega_1|^(2 omega_2)) + mu_min`, eq. (9).
///
/// With `omega_2 < 0` the textbook form is `1/(1 + 0^-k)` at `theta_d = omega_3`; it is evaluated as
/// `|z|^k / (|z|^k + 1)` with `k = -2 omega_2`, whose value there is the limit, `mu_min`.
#[inline]
pub fn mu(p: &WeightingParams, theta_d: f64) -> f64 {
    let z = ((theta_d - p.omega_3) / p.omega_1).abs();
    let bell = if p.omega_2 < 0.0 {
        let t = pow(z, -2.0 * p.omega_2);
        t / (t + 1.0)
    } else {
        1.0 / (1.0 + pow(z, 2.0 * p.omega_2))
    };
    bell + p.mu_min
}

#[cfg(test)]
mod tests {
    use super::*;

    fn by_hand(theta: f64) -> f64 {
        // omega = (0.38, -2, 0.5): 1/(1 + z^-4) = z^4/(z^4 + 1)
        let z4 = ((theta - 0.5) / 0.38f64).powi(4);
        z4 / (z4 + 1.0) + 0.25
    }

    #[test]
    fn figure_2_values() {
        let p = WeightingParams::default();
        assert!((mu(&p, 0.97) - 0.951).abs() < 5e-4, "{}", mu(&p, 0.97));
        assert_eq!(mu(&p, 0.5), 0.25);
        for t in [0.0, 0.1, 0.34, 0.66, 0.97, 1.0] {
            assert!((mu(&p, t) - by_hand(t)).abs() < 1e-14);
        }
        assert!((mu(&p, 0.34) - 0.28).abs() < 5e-3);
        assert!((mu(&p, 0.66) - 0.28).abs() < 5e-3);
    }

    #[test]
    fn range_and_u_shape() {
        let p = WeightingParams::default();
        let v: Vec<f64> = (0..=1000).map(|k| mu(&p, k as f64 / 1000.0)).collect();
        let (lo, hi) = v
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
        assert_eq!(lo, 0.25);
        assert!((hi - 0.9998).abs() < 1e-4, "{hi}");
        // decreasing up to omega_3, increasing after it
        assert!(v[..=500].windows(2).all(|w| w[1] <= w[0]));
        assert!(v[500..].windows(2).all(|w| w[1] >= w[0]));
    }
}
