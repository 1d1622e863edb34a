//! Driver activity `theta_d`, eq. (11).

use crate::params::DriverParams;

/// `theta_d = 1 - exp(-(sigma_1 T_d,N)^sigma_2 * DS^sigma_3)` with `T_d,N = |T_d / T_d,max|`, eq. (11).
///
/// `driver_state` (the monitoring unit's DS) is clamped to `[0, 1]`; the result lies in `[0, 1)`.
#[inline]
pub fn theta_d(p: &DriverParams, driver_torque_nm: f64, driver_state: f64) -> f64 {
    let t_dn = (driver_torque_nm / p.max_torque_nm).abs();
    let ds = driver_state.clamp(0.0, 1.0);
    1.0 - (-pow(p.sigma_1 * t_dn, p.sigma_2) * pow(ds, p.sigma_3)).exp()
}

/// `x^e`, through `powi` when `e` is a small whole number (the paper's exponents are: 3, 3 and -4), which
/// is exact and several times faster than `powf` on the Step hot path.
#[inline]
pub(crate) fn pow(x: f64, e: f64) -> f64 {
    if e.fract() == 0.0 && e.abs() <= 32.0 {
        x.powi(e as i32)
    } else {
        x.powf(e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figure_3_values_by_hand() {
        let p = DriverParams::default(); // sigma = (2, 3, 3), T_d,max = 5 N m
        assert_eq!(theta_d(&p, 0.0, 1.0), 0.0);
        assert_eq!(theta_d(&p, 4.0, 0.0), 0.0);
        // T_d,N = 0.5: (2*0.5)^3 * 1 = 1 -> 1 - e^-1
        assert!((theta_d(&p, 2.5, 1.0) - (1.0 - (-1.0f64).exp())).abs() < 1e-15);
        // DS = 0.5: 1 * 0.125 -> 1 - e^-0.125
        assert!((theta_d(&p, -2.5, 0.5) - (1.0 - (-0.125f64).exp())).abs() < 1e-15);
    }

    #[test]
    fn whole_and_fractional_exponents_agree_with_powf() {
        for (x, e) in [(0.7, 3.0), (1.3, -4.0), (0.0, 3.0), (2.0, 2.5), (0.4, 0.0)] {
            assert!((pow(x, e) - f64::powf(x, e)).abs() <= 1e-15 * f64::powf(x, e).abs().max(1.0));
        }
    }

    #[test]
    fn monotone_in_torque_and_state() {
        let p = DriverParams::default();
        let mut last = -1.0;
        for k in 0..=100 {
            let v = theta_d(&p, 0.06 * k as f64, 0.8);
            assert!(v >= last && (0.0..1.0).contains(&v));
            last = v;
        }
        let mut last = -1.0;
        for k in 0..=100 {
            let v = theta_d(&p, 3.0, 0.01 * k as f64);
            assert!(v >= last);
            last = v;
        }
    }
}
