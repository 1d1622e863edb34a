//! Road curvature in the model (1c), the cornering equilibrium of the driver-in-the-loop model (7) and the
//! feedforward torque that holds it (8c). docs/theorem1.md, "Curves", derives every formula of this module.
//!
//! **The one curvature definition of dsas.** `kappa` (1/m, > 0 for a left bend) is the **mean curvature of
//! the lane centre over the look-ahead window** `[s, s + l_s]`, `kappa = (1/l_s) int_0^l_s kappa(s + sigma)
//! d sigma`, with `s` the arc length of the vehicle's closest point; this is what the lane camera must
//! report (for a constant-radius lane it is simply `1/R`). With `psi_l` the heading relative to the lane
//! tangent at the vehicle and `y_l` the lateral offset of the look-ahead point from the lane centre, the
//! vision model of Saleh et al. (the paper's [6]; Rajamani, ch. 2) becomes exactly (1c)
//!
//! ```text
//! dpsi_l/dt = r - v_x kappa + (l_s / 2) dkappa/dt      (exact while kappa(s) is affine over the window)
//! dy_l/dt   = v_y + l_s r + v_x psi_l - v_x l_s kappa  (exact)
//! ```
//!
//! i.e. `dx/dt = A x + B T + B_w f_w + E(v_x) kappa + G dkappa/dt` with [`curvature_input`]
//! `E(v_x) = -v_x (e_3 + l_s e_4)` and [`curvature_rate_input`] `G = (l_s / 2) e_3`.

use nalgebra::Vector6;

use crate::params::{DriverParams, VehicleParams};

/// `E(v_x) = -v_x (e_3 + l_s e_4)` of (1c): the input of the mean lane curvature `kappa`.
pub fn curvature_input(p: &VehicleParams, v_x: f64) -> Vector6<f64> {
    Vector6::new(0.0, 0.0, -v_x, -v_x * p.look_ahead_m, 0.0, 0.0)
}

/// `G = (l_s / 2) e_3` of (1c): the input of the curvature rate `dkappa/dt = v_x dkappa/ds`.
pub fn curvature_rate_input(p: &VehicleParams) -> Vector6<f64> {
    Vector6::new(0.0, 0.0, 0.5 * p.look_ahead_m, 0.0, 0.0, 0.0)
}

/// Wheelbase `L = l_f + l_r`, m.
pub fn wheelbase(p: &VehicleParams) -> f64 {
    p.front_axle_distance_m + p.rear_axle_distance_m
}

/// Understeer gradient `K_us = M (l_r C_r - l_f C_f) / (L C_f C_r)` (road-wheel angle per lateral
/// acceleration, rad s^2/m).
pub fn understeer_gradient(p: &VehicleParams) -> f64 {
    let (cf, cr) = (
        p.front_cornering_stiffness_n_per_rad,
        p.rear_cornering_stiffness_n_per_rad,
    );
    p.mass_kg * (p.rear_axle_distance_m * cr - p.front_axle_distance_m * cf)
        / (wheelbase(p) * cf * cr)
}

/// `c = M l_f / (C_r L)` (s^2/m): the side-slip coefficient of the equilibrium (E1).
pub fn slip_coefficient(p: &VehicleParams) -> f64 {
    p.mass_kg * p.front_axle_distance_m / (p.rear_cornering_stiffness_n_per_rad * wheelbase(p))
}

/// The constants of the cornering equilibrium (E1), computed once (the law evaluates it per Step).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Equilibrium {
    l_r: f64,
    c: f64,
    wheelbase: f64,
    k_us: f64,
}

impl Equilibrium {
    /// The equilibrium of vehicle `p`.
    pub fn new(p: &VehicleParams) -> Self {
        Self {
            l_r: p.rear_axle_distance_m,
            c: slip_coefficient(p),
            wheelbase: wheelbase(p),
            k_us: understeer_gradient(p),
        }
    }

    /// `g(v_x)` of (E1): `x_ss = kappa g(v_x)` with
    /// `g = [l_r v - c v^3, v, c v^2 - l_r, 0, L + K_us v^2, 0]`, the steady state of (7) (and of (1c)-(2)
    /// with any driver) at constant `v_x` and `kappa` with zero look-ahead offset `y_l`.
    #[inline]
    pub fn direction(&self, v_x: f64) -> [f64; 6] {
        let v2 = v_x * v_x;
        [
            self.l_r * v_x - self.c * v2 * v_x,
            v_x,
            self.c * v2 - self.l_r,
            0.0,
            self.wheelbase + self.k_us * v2,
            0.0,
        ]
    }
}

/// `g(v_x)` of the cornering equilibrium (E1), see [`Equilibrium::direction`].
pub fn equilibrium_direction(p: &VehicleParams, v_x: f64) -> Vector6<f64> {
    Vector6::from(Equilibrium::new(p).direction(v_x))
}

/// `x_ss(v_x, kappa) = kappa g(v_x)` (E1).
pub fn equilibrium(p: &VehicleParams, v_x: f64, kappa: f64) -> Vector6<f64> {
    equilibrium_direction(p, v_x) * kappa
}

/// `g(v_x) / v_x^2`: the equilibrium per unit lateral acceleration `a_y = v_x^2 kappa` (E1'),
/// `[l_r/v - c v, 1/v, c - l_r/v^2, 0, L/v^2 + K_us, 0]`.
pub fn equilibrium_per_lateral_accel(p: &VehicleParams, v_x: f64) -> Vector6<f64> {
    equilibrium_direction(p, v_x) / (v_x * v_x)
}

/// Its derivative in `v_x`: `d(g/v^2)/dv = [-l_r/v^2 - c, -1/v^2, 2 l_r/v^3, 0, -2 L/v^3, 0]`.
pub fn equilibrium_per_lateral_accel_rate(p: &VehicleParams, v_x: f64) -> Vector6<f64> {
    let (c, lr) = (slip_coefficient(p), p.rear_axle_distance_m);
    let v2 = v_x * v_x;
    Vector6::new(
        -lr / v2 - c,
        -1.0 / v2,
        2.0 * lr / (v2 * v_x),
        0.0,
        -2.0 * wheelbase(p) / (v2 * v_x),
        0.0,
    )
}

/// The feedforward polynomial `t(v_x) = t_0 + t_1 v + t_2 v^2` of (E2): `T_ff = kappa t(v_x)` holds
/// `x_ss` in (7). Its terms: the aligning torque of the front tyre force `eta_t M l_r a_y / (L R_s)`, and
/// the opposite of the model driver's torque (6) at `x_ss`,
/// `K_d1 psi_l,ss + K_d2 tau_a r_ss` (the far-point term `tau_a^2 dr/dt` vanishes at a steady state).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Feedforward {
    /// `t_0 = -K_d1 l_r`, N m per 1/m of curvature.
    pub t0: f64,
    /// `t_1 = K_d2 tau_a`, N m per 1/s of yaw rate.
    pub t1: f64,
    /// `t_2 = eta_t M l_r / (L R_s) + K_d1 c`, N m per m/s^2 of lateral acceleration.
    pub t2: f64,
}

impl Feedforward {
    /// The polynomial of a vehicle and its driver model.
    pub fn new(p: &VehicleParams, d: &DriverParams) -> Self {
        let lr = p.rear_axle_distance_m;
        let aligning = p.tire_contact_length_m * p.mass_kg * lr / (wheelbase(p) * p.steering_ratio);
        Self {
            t0: -d.k_d1_nm_per_rad * lr,
            t1: d.k_d2_nm_per_rad * p.time_to_tangent_s,
            t2: aligning + d.k_d1_nm_per_rad * slip_coefficient(p),
        }
    }

    /// `t(v_x)`, N m per 1/m of curvature.
    #[inline]
    pub fn t(&self, v_x: f64) -> f64 {
        self.t0 + v_x * (self.t1 + v_x * self.t2)
    }

    /// `T_ff = kappa t(v_x)` (E2), N m.
    #[inline]
    pub fn torque(&self, v_x: f64, kappa: f64) -> f64 {
        kappa * self.t(v_x)
    }

    /// `max |t(v)/v^2|` over `[v_lo, v_hi]` (N m per m/s^2 of lateral acceleration): `t(v)/v^2 = t_2 + t_1 w
    /// + t_0 w^2` with `w = 1/v` is a parabola in `w`, maximised in modulus at an end or at its vertex.
    pub fn max_per_lateral_accel(&self, v_lo: f64, v_hi: f64) -> f64 {
        let f = |w: f64| self.t2 + w * (self.t1 + w * self.t0);
        let (w_lo, w_hi) = (1.0 / v_hi, 1.0 / v_lo);
        let mut m = f(w_lo).abs().max(f(w_hi).abs());
        if self.t0 != 0.0 {
            let w = -self.t1 / (2.0 * self.t0);
            if (w_lo..=w_hi).contains(&w) {
                m = m.max(f(w).abs());
            }
        }
        m
    }
}

/// The feedforward budget `F = a_max max_v |t(v)/v^2|` (N m): the largest `|T_ff|` for
/// `|kappa| <= kappa_max(v) = a_max / v^2` over the premise speeds.
pub fn feedforward_budget(
    p: &VehicleParams,
    d: &DriverParams,
    v_lo: f64,
    v_hi: f64,
    lateral_accel_max: f64,
) -> f64 {
    lateral_accel_max * Feedforward::new(p, d).max_per_lateral_accel(v_lo, v_hi)
}

/// A speed-dependent direction `d(v) = d_0 + v d_1 + (1/v) d_2 + (1/v^2) d_3 + (1/v^3) d_4` of a curve
/// channel in the error dynamics (E3). The `v` and `1/v` parts are reproduced exactly by the rules of the
/// T-S model (12); the `(1/v^2, 1/v^3)` part by the vertices of [`speed_triangle`].
pub type DirectionBasis = [Vector6<f64>; 5];

/// `d(v)` of a [`DirectionBasis`].
pub fn direction(b: &DirectionBasis, v_x: f64) -> Vector6<f64> {
    let w = 1.0 / v_x;
    b[0] + b[1] * v_x + b[2] * w + b[3] * (w * w) + b[4] * (w * w * w)
}

/// The lateral-jerk channel of the error dynamics (E3): `w = d a_y/dt` enters `de/dt` through
/// `G / v^2 - g(v) / v^2`, i.e. `d_0 = -c e_3 - K_us e_5`, `d_1 = c e_1`, `d_2 = -l_r e_1 - e_2`,
/// `d_3 = (l_r + l_s/2) e_3 - L e_5`, `d_4 = 0`.
pub fn jerk_basis(p: &VehicleParams) -> DirectionBasis {
    let (c, lr, l, kus) = (
        slip_coefficient(p),
        p.rear_axle_distance_m,
        wheelbase(p),
        understeer_gradient(p),
    );
    [
        Vector6::new(0.0, 0.0, -c, 0.0, -kus, 0.0),
        Vector6::new(c, 0.0, 0.0, 0.0, 0.0, 0.0),
        Vector6::new(-lr, -1.0, 0.0, 0.0, 0.0, 0.0),
        Vector6::new(0.0, 0.0, lr + 0.5 * p.look_ahead_m, 0.0, -l, 0.0),
        Vector6::zeros(),
    ]
}

/// The speed-change channel of (E3): `w = (dv_x/dt) a_y` enters through
/// `-(2 G / v^3 + d(g/v^2)/dv)`, i.e. `d_0 = c e_1`, `d_3 = l_r e_1 + e_2`,
/// `d_4 = -(2 l_r + l_s) e_3 + 2 L e_5`, `d_1 = d_2 = 0`.
pub fn speed_change_basis(p: &VehicleParams) -> DirectionBasis {
    let (c, lr, l) = (slip_coefficient(p), p.rear_axle_distance_m, wheelbase(p));
    [
        Vector6::new(c, 0.0, 0.0, 0.0, 0.0, 0.0),
        Vector6::zeros(),
        Vector6::zeros(),
        Vector6::new(lr, 1.0, 0.0, 0.0, 0.0, 0.0),
        Vector6::new(0.0, 0.0, -(2.0 * lr + p.look_ahead_m), 0.0, 2.0 * l, 0.0),
    ]
}

/// A triangle in the plane `(1/v^2, 1/v^3)` that contains the curve `v in [v_lo, v_hi]`: the chord between
/// the ends and the two end tangents (the curve `q = p^(3/2)` is convex, so it lies between its chord and
/// its tangents). Vertices: the two ends and the tangents' intersection
/// `p = (s_1^2 + s_1 s_2 + s_2^2) / 3`, `q = s_1^3 + (3/2) s_1 (p - s_1^2)` with `s = 1/v`.
pub fn speed_triangle(v_lo: f64, v_hi: f64) -> [(f64, f64); 3] {
    let (s1, s2) = (1.0 / v_hi, 1.0 / v_lo);
    let p = (s1 * s1 + s1 * s2 + s2 * s2) / 3.0;
    let q = s1 * s1 * s1 + 1.5 * s1 * (p - s1 * s1);
    [(s1 * s1, s1 * s1 * s1), (s2 * s2, s2 * s2 * s2), (p, q)]
}

/// The share `c_k = a_max max_v |h_k g(v)/v^2|` of the constraint row `h_k` (24) taken by the
/// equilibrium over the premise speeds: the error must then satisfy `|h_k e| <= 1 - c_k`. Evaluated at
/// the ends and on a grid of 2001 speeds; for the rows of (24) (entries on `r`, `psi_l`, `y_l`,
/// `delta_dot` only) `h_k g(v)/v^2` is monotone in `v`, so the ends already give the exact maximum.
pub fn equilibrium_share(
    p: &VehicleParams,
    h: &nalgebra::RowVector6<f64>,
    v_lo: f64,
    v_hi: f64,
    lateral_accel_max: f64,
) -> f64 {
    let m = (0..=2000)
        .map(|k| v_lo + (v_hi - v_lo) * k as f64 / 2000.0)
        .map(|v| (h * equilibrium_per_lateral_accel(p, v))[0].abs())
        .fold(0.0, f64::max);
    lateral_accel_max * m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::closed_loop::a_v_matrix;
    use crate::vehicle::b_vector;
    use nalgebra::{DMatrix, DVector};

    /// Solve `[A_v(v), B; e_4^T, 0] [x; T] = [-E(v) kappa; 0]` by LU: the steady state of (7) with (1c) at
    /// zero look-ahead offset, and its torque.
    fn numerical(p: &VehicleParams, d: &DriverParams, v: f64, kappa: f64) -> (Vector6<f64>, f64) {
        let a = a_v_matrix(p, d, v);
        let b = b_vector(p);
        let mut m = DMatrix::zeros(7, 7);
        for i in 0..6 {
            for j in 0..6 {
                m[(i, j)] = a[(i, j)];
            }
            m[(i, 6)] = b[i];
        }
        m[(6, 3)] = 1.0;
        let e = curvature_input(p, v) * kappa;
        let rhs = DVector::from_fn(7, |i, _| if i < 6 { -e[i] } else { 0.0 });
        let sol = m
            .lu()
            .solve(&rhs)
            .expect("the equilibrium system is regular");
        (Vector6::from_fn(|i, _| sol[i]), sol[6])
    }

    fn cases() -> Vec<(VehicleParams, DriverParams)> {
        let heavy = VehicleParams {
            mass_kg: 1900.0,
            front_axle_distance_m: 1.3,
            look_ahead_m: 8.0,
            ..Default::default()
        };
        let d = DriverParams {
            k_d1_nm_per_rad: 9.0,
            k_d2_nm_per_rad: 2.5,
            ..Default::default()
        };
        vec![
            (VehicleParams::default(), DriverParams::default()),
            (heavy, d),
        ]
    }

    #[test]
    fn closed_form_equilibrium_and_feedforward_match_a_numerical_solve() {
        for (p, d) in cases() {
            let ff = Feedforward::new(&p, &d);
            for kv in 0..=32 {
                let v = 5.0 + 25.0 * kv as f64 / 32.0;
                for kappa in [1.0 / 300.0, -1.0 / 100.0, 2e-3] {
                    let (x_num, t_num) = numerical(&p, &d, v, kappa);
                    let x = equilibrium(&p, v, kappa);
                    let err = (x - x_num).abs().max();
                    assert!(
                        err <= 1e-9 * x_num.abs().max(),
                        "v {v}, kappa {kappa}: {err}"
                    );
                    let t = ff.torque(v, kappa);
                    assert!(
                        (t - t_num).abs() <= 1e-9 * t_num.abs(),
                        "v {v}: {t} vs {t_num}"
                    );
                    // A steady state indeed: every derivative of (7) + (1c) vanishes with T = T_ff.
                    let dx = a_v_matrix(&p, &d, v) * x
                        + b_vector(&p) * t
                        + curvature_input(&p, v) * kappa;
                    assert!(dx.abs().max() < 1e-9, "v {v}: {dx:?}");
                }
            }
        }
    }

    #[test]
    fn derivative_of_the_per_acceleration_equilibrium_matches_a_difference_quotient() {
        let p = VehicleParams::default();
        for v in [9.0, 14.0, 25.0] {
            let h = 1e-5;
            let fd = (equilibrium_per_lateral_accel(&p, v + h)
                - equilibrium_per_lateral_accel(&p, v - h))
                / (2.0 * h);
            let err = (fd - equilibrium_per_lateral_accel_rate(&p, v)).abs().max();
            assert!(err < 1e-7, "v {v}: {err}");
        }
    }

    #[test]
    fn feedforward_budget_is_the_largest_torque_over_the_speed_range() {
        for (p, d) in cases() {
            let ff = Feedforward::new(&p, &d);
            let budget = ff.max_per_lateral_accel(9.0, 25.0);
            let sampled = (0..=4000)
                .map(|k| 9.0 + 16.0 * k as f64 / 4000.0)
                .map(|v| (ff.t(v) / (v * v)).abs())
                .fold(0.0, f64::max);
            assert!(
                budget >= sampled && budget - sampled < 1e-9,
                "{budget} {sampled}"
            );
        }
        // The default car: about 7.3 N m per m/s^2, mostly the front tyre's aligning torque.
        let ff = Feedforward::new(&VehicleParams::default(), &DriverParams::default());
        let b = ff.max_per_lateral_accel(9.0, 25.0);
        assert!((7.0..7.6).contains(&b), "{b}");
    }

    #[test]
    fn channel_bases_are_the_error_dynamics_directions() {
        let p = VehicleParams::default();
        let g = curvature_rate_input(&p);
        for kv in 0..=16 {
            let v = 9.0 + kv as f64;
            let jerk = g / (v * v) - equilibrium_per_lateral_accel(&p, v);
            let err = (direction(&jerk_basis(&p), v) - jerk).abs().max();
            assert!(err < 1e-12, "jerk at {v}: {err}");
            let speed = -(g * (2.0 / (v * v * v)) + equilibrium_per_lateral_accel_rate(&p, v));
            let err = (direction(&speed_change_basis(&p), v) - speed).abs().max();
            assert!(err < 1e-12, "speed change at {v}: {err}");
        }
    }

    #[test]
    fn the_speed_triangle_contains_the_curve() {
        let t = speed_triangle(9.0, 25.0);
        let (a, b, c) = (t[0], t[1], t[2]);
        let det = (b.0 - a.0) * (c.1 - a.1) - (c.0 - a.0) * (b.1 - a.1);
        for k in 0..=1000 {
            let v = 9.0 + 16.0 * k as f64 / 1000.0;
            let (x, y) = (1.0 / (v * v), 1.0 / (v * v * v));
            let l1 = ((b.0 - x) * (c.1 - y) - (c.0 - x) * (b.1 - y)) / det;
            let l2 = ((c.0 - x) * (a.1 - y) - (a.0 - x) * (c.1 - y)) / det;
            let l3 = 1.0 - l1 - l2;
            let tol = -1e-12;
            assert!(l1 >= tol && l2 >= tol && l3 >= tol, "v {v}: {l1} {l2} {l3}");
        }
    }
}
