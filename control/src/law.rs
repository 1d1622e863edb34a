//! The control law served per Step: driver activity (11), weighting (9), memberships (13), the PDC law
//! (15), saturation and `T_c = mu(theta_d) sat(u)` (8). No allocation. The law trusts its input: samples
//! from outside reach it only through [`crate::safety::SafetyStage`], which checks them and its output.

use crate::gainset::GainSet;
use crate::params::{DriverParams, WeightingParams};
use crate::polytope::{Premises, R};
use crate::safety::Fault;

/// One sample of the vehicle as the law sees it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LawInput {
    /// `[v_y, r, psi_l, y_l, delta, delta_dot]`.
    pub state: [f64; 6],
    /// Longitudinal speed, m/s.
    pub v_x: f64,
    /// Measured driver torque `T_d`, N m.
    pub driver_torque: f64,
    /// Driver-state monitor output `DS`, in `[0, 1]`.
    pub driver_state: f64,
}

/// One evaluation of the law.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LawOutput {
    /// `T_c`, N m (on a fault: the safety stage's ramp towards 0).
    pub assist_torque: f64,
    /// Fictive torque `u` of (15).
    pub u: f64,
    /// `sat(u)`.
    pub u_sat: f64,
    /// `|u| > u_max`.
    pub saturated: bool,
    /// The authority `mu(theta_d)` of (9).
    pub mu: f64,
    /// The driver activity `theta_d` of (11).
    pub theta_d: f64,
    /// The memberships `eta_i` of (13).
    pub memberships: [f64; R],
    /// `x' P x`.
    pub lyapunov: f64,
    /// `x' P x <= 1`.
    pub in_invariant_set: bool,
    /// Why the safety stage withheld the law's torque, if it did (every other output is then 0).
    pub fault: Option<Fault>,
    /// The safety stage limits the torque's rate: on its ramp to zero on a fault, or back to the law's
    /// torque after one.
    pub ramping: bool,
}

/// `x^e` with the choice of [`crate::activity`]'s `pow` (`powi` for a small whole exponent, else `powf`)
/// made once, when the law is built.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Power {
    Whole(i32),
    Real(f64),
}

impl Power {
    fn new(e: f64) -> Self {
        if e.fract() == 0.0 && e.abs() <= 32.0 {
            Power::Whole(e as i32)
        } else {
            Power::Real(e)
        }
    }

    #[inline]
    fn of(self, x: f64) -> f64 {
        match self {
            Power::Whole(n) => x.powi(n),
            Power::Real(e) => x.powf(e),
        }
    }
}

/// Everything of (11), (9) and (13) that does not depend on the sample, computed once: the reciprocals of
/// `T_d,max`, `omega_1` and the premise ranges, and the exponents. Per evaluation that leaves one `exp`,
/// the division `1 / v_x` and the division of the bell (9).
#[derive(Debug, Clone, PartialEq)]
struct Precomputed {
    // (11)
    inv_max_torque: f64,
    sigma_1: f64,
    sigma_2: Power,
    sigma_3: Power,
    // (9): bell = t / (t + 1) with t = |z|^k, k = -2 omega_2 (omega_2 < 0), or 1 / (1 + |z|^(2 omega_2))
    omega_3: f64,
    inv_abs_omega_1: f64,
    bell_power: Power,
    bell_rising: bool,
    mu_min: f64,
    // (13): F^0 = (hi - z) / (hi - lo) as (hi - z) * inv_range
    v_lo: f64,
    v_hi: f64,
    inv_v_range: f64,
    iv_hi: f64,
    inv_iv_range: f64,
    mu_lo: f64,
    mu_hi: f64,
    inv_mu_range: f64,
}

impl Precomputed {
    fn new(pr: &Premises, w: &WeightingParams, d: &DriverParams) -> Self {
        let (iv_lo, iv_hi) = (1.0 / pr.v_hi, 1.0 / pr.v_lo);
        Self {
            inv_max_torque: 1.0 / d.max_torque_nm,
            sigma_1: d.sigma_1,
            sigma_2: Power::new(d.sigma_2),
            sigma_3: Power::new(d.sigma_3),
            omega_3: w.omega_3,
            inv_abs_omega_1: 1.0 / w.omega_1.abs(),
            bell_power: Power::new(if w.omega_2 < 0.0 {
                -2.0 * w.omega_2
            } else {
                2.0 * w.omega_2
            }),
            bell_rising: w.omega_2 < 0.0,
            mu_min: w.mu_min,
            v_lo: pr.v_lo,
            v_hi: pr.v_hi,
            inv_v_range: 1.0 / (pr.v_hi - pr.v_lo),
            iv_hi,
            inv_iv_range: 1.0 / (iv_hi - iv_lo),
            mu_lo: pr.mu_lo,
            mu_hi: pr.mu_hi,
            inv_mu_range: 1.0 / (pr.mu_hi - pr.mu_lo),
        }
    }

    /// `theta_d` of (11), as [`crate::activity::theta_d`].
    #[inline]
    fn theta_d(&self, driver_torque_nm: f64, driver_state: f64) -> f64 {
        let t_dn = driver_torque_nm.abs() * self.inv_max_torque;
        let ds = driver_state.clamp(0.0, 1.0);
        1.0 - (-self.sigma_2.of(self.sigma_1 * t_dn) * self.sigma_3.of(ds)).exp()
    }

    /// `mu` of (9), as [`crate::weighting::mu`].
    #[inline]
    fn mu(&self, theta_d: f64) -> f64 {
        let z = (theta_d - self.omega_3).abs() * self.inv_abs_omega_1;
        let t = self.bell_power.of(z);
        let bell = if self.bell_rising {
            t / (t + 1.0)
        } else {
            1.0 / (1.0 + t)
        };
        bell + self.mu_min
    }

    /// `eta_i` of (13), as [`Premises::memberships`].
    #[inline]
    fn memberships(&self, v_x: f64, mu: f64) -> [f64; R] {
        let v = v_x.clamp(self.v_lo, self.v_hi);
        let m = mu.clamp(self.mu_lo, self.mu_hi);
        let f1 = (self.v_hi - v) * self.inv_v_range;
        let f2 = (self.iv_hi - 1.0 / v) * self.inv_iv_range;
        let f3 = (self.mu_hi - m) * self.inv_mu_range;
        let w12 = [
            f1 * f2,
            f1 * (1.0 - f2),
            (1.0 - f1) * f2,
            (1.0 - f1) * (1.0 - f2),
        ];
        let w3 = [f3, 1.0 - f3];
        std::array::from_fn(|i| w12[i >> 1] * w3[i & 1])
    }
}

/// The PDC law of one gain set, laid out for evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct PdcLaw {
    gains: [[f64; 6]; R],
    p: [[f64; 6]; 6],
    premises: Premises,
    u_max: f64,
    pre: Precomputed,
}

impl PdcLaw {
    /// The law of gain set `g` (its gains, `P`, premises and activity parameters), ready to evaluate.
    pub fn from_gain_set(g: &GainSet) -> Self {
        let gains = std::array::from_fn(|i| std::array::from_fn(|j| g.gains.get(i, j)));
        let p = std::array::from_fn(|i| std::array::from_fn(|j| g.lyapunov_p.get(i, j)));
        let d = &g.problem.design;
        let premises = Premises::from_design(d);
        Self {
            gains,
            p,
            premises,
            u_max: d.u_max_nm,
            pre: Precomputed::new(&premises, &d.weighting, &g.problem.driver),
        }
    }

    /// `v_x` inside the premise range `[v_min, v_max]` of the gain set (the speed Theorem 1 covers).
    #[inline]
    pub fn covers_speed(&self, v_x: f64) -> bool {
        (self.premises.v_lo..=self.premises.v_hi).contains(&v_x)
    }

    /// The actuator bound `u_max`, N m.
    pub fn u_max(&self) -> f64 {
        self.u_max
    }

    /// Evaluate (11), (9), (13), (15) and (8) on an admitted input (finite, plausible, `v_x` in the
    /// premise range: [`crate::safety::SafetyStage`] checks that and the output's finiteness).
    #[inline]
    pub fn evaluate(&self, input: &LawInput) -> LawOutput {
        let x = &input.state;
        let th = self.pre.theta_d(input.driver_torque, input.driver_state);
        let m = self.pre.mu(th);
        let eta = self.pre.memberships(input.v_x, m);
        let mut u = 0.0;
        for (e, k) in eta.iter().zip(&self.gains) {
            u += e
                * (k[0] * x[0]
                    + k[1] * x[1]
                    + k[2] * x[2]
                    + k[3] * x[3]
                    + k[4] * x[4]
                    + k[5] * x[5]);
        }
        let u_sat = u.clamp(-self.u_max, self.u_max);
        let mut v = 0.0;
        for (xi, p_row) in x.iter().zip(&self.p) {
            v += xi * p_row.iter().zip(x).map(|(p, xj)| p * xj).sum::<f64>();
        }
        LawOutput {
            assist_torque: m * u_sat,
            u,
            u_sat,
            saturated: u.abs() > self.u_max,
            mu: m,
            theta_d: th,
            memberships: eta,
            lyapunov: v,
            in_invariant_set: v <= 1.0,
            fault: None,
            ramping: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::activity::theta_d;
    use crate::params::DesignSpec;

    use crate::weighting::mu;

    /// A few units in the last place of values of order one (`theta_d = 1 - exp(..)` carries the rounding
    /// of its argument as an absolute, not a relative, error).
    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 4.0 * f64::EPSILON * a.abs().max(b.abs()).max(1.0)
    }

    /// The reciprocals computed once change at most the last bits of (11), (9) and (13).
    #[test]
    fn precomputed_law_pieces_match_the_equations() {
        let design = DesignSpec::default();
        let pr = Premises::from_design(&design);
        let mut cases = vec![(design.weighting, DriverParams::default())];
        // Fractional exponents (powf) and a falling bell (omega_2 > 0) too.
        let mut w = design.weighting;
        w.omega_2 = 1.5;
        let d = DriverParams {
            sigma_2: 2.5,
            sigma_3: 0.7,
            ..Default::default()
        };
        cases.push((w, d));
        for (w, d) in cases {
            let pre = Precomputed::new(&pr, &w, &d);
            for k in 0..=200 {
                let torque = -7.0 + 14.0 * k as f64 / 200.0;
                for ds in [0.0, 0.3, 0.8, 1.0, 1.5] {
                    let (a, b) = (pre.theta_d(torque, ds), theta_d(&d, torque, ds));
                    assert!(close(a, b), "theta_d({torque}, {ds}): {a} vs {b}");
                }
                let th = k as f64 / 200.0;
                let (a, b) = (pre.mu(th), mu(&w, th));
                assert!(close(a, b), "mu({th}): {a} vs {b}");
            }
            for kv in 0..=64 {
                let v = 8.0 + 18.0 * kv as f64 / 64.0; // beyond the box on both sides: clamped
                for km in 0..=20 {
                    let m = 0.2 + 0.85 * km as f64 / 20.0;
                    let (a, b) = (pre.memberships(v, m), pr.memberships(v, m));
                    for i in 0..R {
                        assert!((a[i] - b[i]).abs() <= 1e-15, "eta_{i}({v}, {m})");
                    }
                }
            }
        }
    }
}
