//! Driver model (4)-(6), with the sign fixed per ERRATA: `T_d = -(K_d1 theta_near + K_d2 theta_far)`.
//!
//! `theta_far = tau_a r + tau_a^2 dr/dt` uses the road-wheel angle directly: the paper's
//! `delta_d = R_s delta` is dimensionally inconsistent with `b_2` (docs/theorem1.md).

use nalgebra::Vector6;

use crate::params::{DriverParams, VehicleParams};
use crate::vehicle::Coefficients;

/// The linear driver of (6).
#[derive(Debug, Clone, Copy)]
pub struct DriverModel {
    vehicle: VehicleParams,
    driver: DriverParams,
}

impl DriverModel {
    /// The driver of `driver` steering the vehicle `vehicle`.
    pub fn new(vehicle: &VehicleParams, driver: &DriverParams) -> Self {
        Self {
            vehicle: *vehicle,
            driver: *driver,
        }
    }

    /// Near-point angle of (5): `y_l / (v_x T_p) + psi_l`.
    pub fn theta_near(&self, x: &Vector6<f64>, v_x: f64) -> f64 {
        x[3] / (v_x * self.vehicle.preview_time_s) + x[2]
    }

    /// Far-point angle of (5), corrected: `tau_a^2 a21 v_y + (tau_a + tau_a^2 a22) r + tau_a^2 b2 delta`.
    pub fn theta_far(&self, x: &Vector6<f64>, v_x: f64) -> f64 {
        let c = Coefficients::new(&self.vehicle, v_x);
        let ta = self.vehicle.time_to_tangent_s;
        ta * ta * c.a21 * x[0] + (ta + ta * ta * c.a22) * x[1] + ta * ta * c.b2 * x[4]
    }

    /// Driver torque (4): `-(K_d1 theta_near + K_d2 theta_far)`, N m.
    pub fn torque(&self, x: &Vector6<f64>, v_x: f64) -> f64 {
        -(self.driver.k_d1_nm_per_rad * self.theta_near(x, v_x)
            + self.driver.k_d2_nm_per_rad * self.theta_far(x, v_x))
    }

    /// `k_d` with `T_d = k_d^T x`, eq. (6): `-[T_d1, T_d2, K_d1, T_d3, T_d4, 0]`.
    pub fn state_gain(&self, v_x: f64) -> Vector6<f64> {
        let c = Coefficients::new(&self.vehicle, v_x);
        let ta = self.vehicle.time_to_tangent_s;
        let (k1, k2) = (self.driver.k_d1_nm_per_rad, self.driver.k_d2_nm_per_rad);
        let t_d1 = k2 * ta * ta * c.a21;
        let t_d2 = k2 * (ta + ta * ta * c.a22);
        let t_d3 = k1 / (v_x * self.vehicle.preview_time_s);
        let t_d4 = k2 * ta * ta * c.b2;
        -Vector6::new(t_d1, t_d2, k1, t_d3, t_d4, 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn state_gain_equals_the_angle_form() {
        let m = DriverModel::new(&VehicleParams::default(), &DriverParams::default());
        let x = Vector6::new(0.3, -0.05, 0.02, 0.4, 0.01, -0.02);
        for v in [9.0, 15.0, 25.0] {
            assert!((m.state_gain(v).dot(&x) - m.torque(&x, v)).abs() < 1e-12);
        }
    }

    #[test]
    fn positive_lateral_error_gives_negative_torque() {
        let m = DriverModel::new(&VehicleParams::default(), &DriverParams::default());
        let x = Vector6::new(0.0, 0.0, 0.0, 0.3, 0.0, 0.0);
        assert!(m.torque(&x, 15.0) < 0.0);
    }
}
