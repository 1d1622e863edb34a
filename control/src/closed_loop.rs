//! The driver in the loop, eq. (7): the vehicle (1)-(3) with the linear driver (6) closing it,
//! `A_v(v_x) = A(v_x) + B k_d(v_x)^T`, and the affine decomposition in `v_x` and `1/v_x` the T-S model
//! (12) of [`crate::polytope`] is built on.

use nalgebra::Matrix6;

use crate::driver::DriverModel;
use crate::params::{DriverParams, VehicleParams};
use crate::vehicle::{a_matrix, b_vector};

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

    fn max_real_eig(a: &nalgebra::Matrix6<f64>) -> f64 {
        a.complex_eigenvalues()
            .iter()
            .map(|l| l.re)
            .fold(f64::MIN, f64::max)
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

    #[test]
    fn driver_alone_steers_the_car_back_and_without_driver_it_drifts() {
        let p = VehicleParams::default();
        let d = DriverParams::default();
        for v in [9.0, 15.0, 20.0, 25.0] {
            let closed = max_real_eig(&a_v_matrix(&p, &d, v));
            assert!(closed < 0.0, "driver loop unstable at v = {v}: {closed}");
            // Without a driver the lane offset integrates: a zero eigenvalue at best.
            assert!(max_real_eig(&a_matrix(&p, v)) > -1e-9);
        }
    }
}
