//! Road-vehicle model with steering column, eq. (1)-(3), and the driver-in-the-loop model (7).
//!
//! State `x = [v_y, r, psi_l, y_l, delta, delta_dot]`; `delta` is the road-wheel angle.

use nalgebra::{Matrix6, Vector6};

use crate::driver::DriverModel;
use crate::params::{DriverParams, VehicleParams};

/// Number of states.
pub const N_X: usize = 6;

/// Index of each state in `x`.
pub mod state {
    pub const V_Y: usize = 0;
    pub const R: usize = 1;
    pub const PSI_L: usize = 2;
    pub const Y_L: usize = 3;
    pub const DELTA: usize = 4;
    pub const DELTA_DOT: usize = 5;
}

/// The coefficients of (3) at one speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coefficients {
    pub a11: f64,
    pub a12: f64,
    pub a21: f64,
    pub a22: f64,
    pub b1: f64,
    pub b2: f64,
    pub e1: f64,
    pub e2: f64,
    pub t_s1: f64,
    pub t_s2: f64,
    pub t_s3: f64,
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

/// Driver-in-the-loop `A_v(v_x)` of (7): `A(v_x) + B k_d(v_x)^T` where `T_d = k_d^T x` is (6).
pub fn a_v_matrix(p: &VehicleParams, d: &DriverParams, v_x: f64) -> Matrix6<f64> {
    let k_d = DriverModel::new(p, d).state_gain(v_x);
    a_matrix(p, v_x) + b_vector(p) * k_d.transpose()
}

/// `A_v(v_x) = A_0 + v_x A_1 + (1/v_x) A_2`: the affine decomposition the sector-nonlinearity T-S model
/// (12) is built on. Obtained from three evaluations of (7), which is exact since every entry of (7) is a
/// combination of `1`, `v_x` and `1/v_x`.
pub fn a_v_affine(p: &VehicleParams, d: &DriverParams) -> [Matrix6<f64>; 3] {
    // Solve [1 v 1/v] c = A_v(v) at v = 1, 2, 4 entry-wise.
    let vs = [1.0_f64, 2.0, 4.0];
    let a = vs.map(|v| a_v_matrix(p, d, v));
    let m = nalgebra::Matrix3::from_fn(|i, j| match j {
        0 => 1.0,
        1 => vs[i],
        _ => 1.0 / vs[i],
    });
    let inv = m
        .try_inverse()
        .expect("the 3x3 Vandermonde-like matrix at v = 1, 2, 4 is invertible");
    let mut out = [Matrix6::zeros(); 3];
    for (k, o) in out.iter_mut().enumerate() {
        *o = a[0] * inv[(k, 0)] + a[1] * inv[(k, 1)] + a[2] * inv[(k, 2)];
    }
    out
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

    #[test]
    fn affine_decomposition_reproduces_a_v() {
        let p = VehicleParams::default();
        let d = DriverParams::default();
        let [a0, a1, a2] = a_v_affine(&p, &d);
        for v in [9.0, 12.3, 25.0] {
            let err = (a0 + a1 * v + a2 / v - a_v_matrix(&p, &d, v)).abs().max();
            assert!(err < 1e-9, "v = {v}: {err}");
        }
    }
}
