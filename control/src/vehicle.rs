//! Road-vehicle model with steering column, eq. (1)-(3). The driver closes the loop in
//! [`crate::closed_loop`] (7).
//!
//! State `x = [v_y, r, psi_l, y_l, delta, delta_dot]`; `delta` is the road-wheel angle.

use nalgebra::{Matrix6, Vector6};

use crate::params::VehicleParams;

/// Number of states.
pub const N_X: usize = 6;

/// Index of each state in `x`.
pub mod state {
    /// Lateral speed `v_y`, m/s.
    pub const V_Y: usize = 0;
    /// Yaw rate `r`, rad/s.
    pub const R: usize = 1;
    /// Heading error `psi_l`, rad.
    pub const PSI_L: usize = 2;
    /// Lateral offset at the look-ahead distance `y_l`, m.
    pub const Y_L: usize = 3;
    /// Road-wheel angle `delta`, rad.
    pub const DELTA: usize = 4;
    /// Its rate `delta_dot`, rad/s.
    pub const DELTA_DOT: usize = 5;
}

/// The coefficients of (3) at one speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coefficients {
    /// `a11 = -(C_r + C_f) / (M v_x)`.
    pub a11: f64,
    /// `a12 = -v_x + (l_r C_r - l_f C_f) / (M v_x)`.
    pub a12: f64,
    /// `a21 = (l_r C_r - l_f C_f) / (I_z v_x)`.
    pub a21: f64,
    /// `a22 = -(l_r^2 C_r + l_f^2 C_f) / (I_z v_x)`.
    pub a22: f64,
    /// `b1 = C_f / M`.
    pub b1: f64,
    /// `b2 = l_f C_f / I_z`.
    pub b2: f64,
    /// `e1 = 1 / M` (wind).
    pub e1: f64,
    /// `e2 = l_w / I_z` (wind).
    pub e2: f64,
    /// `T_s1 = C_f eta_t / (I_s R_s^2 v_x)`.
    pub t_s1: f64,
    /// `T_s2 = C_f eta_t l_f / (I_s R_s^2 v_x)`.
    pub t_s2: f64,
    /// `T_s3 = -C_f eta_t / (I_s R_s^2)`.
    pub t_s3: f64,
    /// `T_s4 = -B_s / I_s`.
    pub t_s4: f64,
    /// Column input gain `rho = 1/(I_s R_s)` of (3) (not the disturbance level of (14)).
    pub rho_s: f64,
}

impl Coefficients {
    /// Eq. (3) at longitudinal speed `v_x` (m/s, > 0).
    pub fn new(p: &VehicleParams, v_x: f64) -> Self {
        let (m, lf, lr) = (p.mass_kg, p.front_axle_distance_m, p.rear_axle_distance_m);
        let (cf, cr, iz) = (
            p.front_cornering_stiffness_n_per_rad,
            p.rear_cornering_stiffness_n_per_rad,
            p.yaw_inertia_kg_m2,
        );
        let (is, rs) = (p.steering_inertia_kg_m2, p.steering_ratio);
        let column = cf * p.tire_contact_length_m / (is * rs * rs);
        Self {
            a11: -(cr + cf) / (m * v_x),
            a12: -v_x + (lr * cr - lf * cf) / (m * v_x),
            a21: (lr * cr - lf * cf) / (iz * v_x),
            a22: -(lr * lr * cr + lf * lf * cf) / (iz * v_x),
            b1: cf / m,
            b2: lf * cf / iz,
            e1: 1.0 / m,
            e2: p.wind_arm_m / iz,
            t_s1: column / v_x,
            t_s2: column * lf / v_x,
            t_s3: -column,
            t_s4: -p.steering_damping_nms_per_rad / is,
            rho_s: 1.0 / (is * rs),
        }
    }
}

/// `A(v_x)` of (2).
pub fn a_matrix(p: &VehicleParams, v_x: f64) -> Matrix6<f64> {
    let c = Coefficients::new(p, v_x);
    #[rustfmt::skip]
    let a = Matrix6::new(
        c.a11,  c.a12,  0.0, 0.0, c.b1,  0.0,
        c.a21,  c.a22,  0.0, 0.0, c.b2,  0.0,
        0.0,    1.0,    0.0, 0.0, 0.0,   0.0,
        1.0,    p.look_ahead_m, v_x, 0.0, 0.0, 0.0,
        0.0,    0.0,    0.0, 0.0, 0.0,   1.0,
        c.t_s1, c.t_s2, 0.0, 0.0, c.t_s3, c.t_s4,
    );
    a
}

/// `B` of (2): the column torque input (`T_c + T_d` enter through it).
pub fn b_vector(p: &VehicleParams) -> Vector6<f64> {
    let rho_s = 1.0 / (p.steering_inertia_kg_m2 * p.steering_ratio);
    Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, rho_s)
}

/// `B_w` of (2): the lateral wind force input (N).
pub fn b_w_vector(p: &VehicleParams) -> Vector6<f64> {
    Vector6::new(
        1.0 / p.mass_kg,
        p.wind_arm_m / p.yaw_inertia_kg_m2,
        0.0,
        0.0,
        0.0,
        0.0,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_1_coefficients_match_hand_values() {
        let p = VehicleParams::default();
        let c = Coefficients::new(&p, 15.0);
        // a11 = -(113272 + 94270) / (1500 * 15)
        assert!((c.a11 - (-207542.0 / 22500.0)).abs() < 1e-12);
        // rho = 1 / (0.05 * 16) = 1.25, T_s4 = -15 / 0.05 = -300
        assert!((c.rho_s - 1.25).abs() < 1e-12);
        assert!((c.t_s4 + 300.0).abs() < 1e-12);
        // T_s3 = -94270 * 0.13 / (0.05 * 256)
        assert!((c.t_s3 + 94270.0 * 0.13 / 12.8).abs() < 1e-9);
    }
}
