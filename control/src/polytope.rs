//! The 8-rule T-S model of (12)-(13) by sector nonlinearity on `v_x`, `1/v_x` and `mu` (23).
//!
//! Vertex `i = 4a + 2b + c` (0-based; 0 is a premise's lower bound) has `v_x = v_a`, `1/v_x = iv_b`,
//! `mu = mu_c`; `eta_i = F_1^a(v_x) F_2^b(1/v_x) F_3^c(mu)` with `F^0(z) = (z_hi - z)/(z_hi - z_lo)`.

use nalgebra::{Matrix6, Vector6};

use crate::closed_loop::a_v_affine;
use crate::params::{DesignSpec, DriverParams, VehicleParams};
use crate::vehicle::b_vector;

/// Number of rules r.
pub const R: usize = 8;

/// The premise box (23).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Premises {
    /// Lowest speed, m/s.
    pub v_lo: f64,
    /// Highest speed, m/s.
    pub v_hi: f64,
    /// Lowest authority.
    pub mu_lo: f64,
    /// Highest authority.
    pub mu_hi: f64,
}

impl Premises {
    /// The box of a design spec.
    pub fn from_design(d: &DesignSpec) -> Self {
        Self {
            v_lo: d.speed_min_mps,
            v_hi: d.speed_max_mps,
            mu_lo: d.mu_lo,
            mu_hi: d.mu_hi,
        }
    }

    /// `(v_x, 1/v_x, mu)` of vertex `i`.
    pub fn vertex(&self, i: usize) -> (f64, f64, f64) {
        let v = if i & 4 == 0 { self.v_lo } else { self.v_hi };
        let iv = if i & 2 == 0 {
            1.0 / self.v_hi
        } else {
            1.0 / self.v_lo
        };
        let m = if i & 1 == 0 { self.mu_lo } else { self.mu_hi };
        (v, iv, m)
    }

    /// Memberships `eta_i(v_x, mu)`, eq. (13). The premises are clamped to the box, so the result always
    /// satisfies (13); callers that must reject out-of-box premises check [`Self::contains`] first.
    #[inline]
    pub fn memberships(&self, v_x: f64, mu: f64) -> [f64; R] {
        let v = v_x.clamp(self.v_lo, self.v_hi);
        let m = mu.clamp(self.mu_lo, self.mu_hi);
        let f1 = (self.v_hi - v) / (self.v_hi - self.v_lo);
        let (iv_lo, iv_hi) = (1.0 / self.v_hi, 1.0 / self.v_lo);
        let f2 = (iv_hi - 1.0 / v) / (iv_hi - iv_lo);
        let f3 = (self.mu_hi - m) / (self.mu_hi - self.mu_lo);
        let w1 = [f1, 1.0 - f1];
        let w2 = [f2, 1.0 - f2];
        let w3 = [f3, 1.0 - f3];
        let mut eta = [0.0; R];
        for (i, e) in eta.iter_mut().enumerate() {
            *e = w1[(i >> 2) & 1] * w2[(i >> 1) & 1] * w3[i & 1];
        }
        eta
    }

    /// `(v_x, mu)` lies in the box.
    pub fn contains(&self, v_x: f64, mu: f64) -> bool {
        (self.v_lo..=self.v_hi).contains(&v_x) && (self.mu_lo..=self.mu_hi).contains(&mu)
    }
}

/// The local models `(A_i, B_i)` of (12): `A_i = A_0 + v_a A_1 + iv_b A_2`, `B_i = mu_c B`.
#[derive(Debug, Clone)]
pub struct Vertices {
    /// The premise box.
    pub premises: Premises,
    /// `A_i`, the driver-in-the-loop matrix (7) at vertex `i`.
    pub a: [Matrix6<f64>; R],
    /// `B_i = mu_i B`.
    pub b_u: [Vector6<f64>; R],
}

impl Vertices {
    /// The 8 vertex models of a problem.
    pub fn new(vehicle: &VehicleParams, driver: &DriverParams, design: &DesignSpec) -> Self {
        let premises = Premises::from_design(design);
        let [a0, a1, a2] = a_v_affine(vehicle, driver);
        let b = b_vector(vehicle);
        let a = std::array::from_fn(|i| {
            let (v, iv, _) = premises.vertex(i);
            a0 + a1 * v + a2 * iv
        });
        let b_u = std::array::from_fn(|i| b * premises.vertex(i).2);
        Self { premises, a, b_u }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::closed_loop::a_v_matrix;

    #[test]
    fn memberships_are_a_convex_combination_that_reproduces_the_model() {
        let (p, d, s) = (
            VehicleParams::default(),
            DriverParams::default(),
            DesignSpec::default(),
        );
        let verts = Vertices::new(&p, &d, &s);
        let b = b_vector(&p);
        for kv in 0..=64 {
            let v = 9.0 + 16.0 * kv as f64 / 64.0;
            let a_true = a_v_matrix(&p, &d, v);
            for km in 0..=30 {
                let m = 0.25 + 0.75 * km as f64 / 30.0;
                let eta = verts.premises.memberships(v, m);
                assert!(eta.iter().all(|&e| e >= 0.0));
                assert!((eta.iter().sum::<f64>() - 1.0).abs() < 1e-14);
                let a: Matrix6<f64> = (0..R).map(|i| verts.a[i] * eta[i]).sum();
                let bu: Vector6<f64> = (0..R).map(|i| verts.b_u[i] * eta[i]).sum();
                let scale = a_true.abs().max();
                assert!(
                    (a - a_true).abs().max() < 1e-12 * scale,
                    "A at v={v}, mu={m}"
                );
                assert!((bu - b * m).abs().max() < 1e-13, "B_u at v={v}, mu={m}");
            }
        }
    }

    #[test]
    fn vertex_memberships_are_indicator_vectors() {
        let pr = Premises::from_design(&DesignSpec::default());
        for i in 0..R {
            let (v, iv, m) = pr.vertex(i);
            // only corners with consistent v and 1/v are reachable: check those.
            if (v * iv - 1.0).abs() < 1e-12 {
                let eta = pr.memberships(v, m);
                assert!((eta[i] - 1.0).abs() < 1e-12, "vertex {i}: {eta:?}");
            }
        }
    }
}
