//! The control law served per Step: driver activity (11), weighting (9), memberships (13), the PDC law
//! (15) on the error to the cornering equilibrium, saturation and `T_c = T_ff + mu(theta_d) sat_L(u)`
//! (8c). No allocation. The law trusts its input: samples from outside reach it only through
//! [`crate::safety::SafetyStage`], which checks them and its output.
//!
//! **(8c)**, docs/theorem1.md "The law in a curve": with the measured mean lane curvature `kappa`
//! ([`crate::cornering`]), `e = x - kappa g(v_x)`, `T_ff = clamp(kappa t(v_x), -F, F)`, the feedback
//! saturation level `L = u_max - |T_ff| / mu_hi` and `T_c = T_ff + mu sat_L(sum eta_i K_i e)`.
//! `mu` does not weight `T_ff`: the feedforward is the road's torque (what holds the car on the curve with
//! the model driver in the loop), not authority taken from the driver, so a driver who takes the curve is
//! helped rather than opposed, and `mu` shares only the correction. `|T_c| <= |T_ff| + mu_hi L = mu_hi
//! u_max`, and `T_c` is clamped to `u_max` besides. `kappa = 0` takes the paper's path, bit for bit.

use crate::cornering::{Equilibrium, Feedforward};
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
    /// Mean lane curvature over the look-ahead window, 1/m, > 0 to the left ([`crate::cornering`]);
    /// 0 on a straight road.
    pub curvature: f64,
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
    /// `e' P e` with `e = x - x_ss` (`x' P x` on a straight road).
    pub lyapunov: f64,
    /// `e' P e <= 1`.
    pub in_invariant_set: bool,
    /// The feedforward part `T_ff` of `T_c` (8c), N m (0 on a straight road).
    pub feedforward: f64,
    /// `|kappa| > kappa_max(v_x) = a_max / v_x^2`: the law answers (the feedforward clamped to its
    /// budget) but the gain set's certificate does not cover this sample.
    pub beyond_curvature_bound: bool,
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
    // (8c)
    equilibrium: Equilibrium,
    feedforward: Feedforward,
    feedforward_budget: f64,
    lateral_accel_max: f64,
    inv_mu_hi: f64,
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
            equilibrium: Equilibrium::new(&g.problem.vehicle),
            feedforward: Feedforward::new(&g.problem.vehicle, &g.problem.driver),
            // The gain set's own figures: one older than dsas-theorem1/3 has 0, i.e. no feedforward.
            feedforward_budget: g.feedforward_budget_nm,
            lateral_accel_max: g.lateral_accel_max_mps2,
            inv_mu_hi: 1.0 / premises.mu_hi,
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
        let kappa = input.curvature;
        let mut e = input.state;
        let mut t_ff = 0.0;
        // A gain set without a feedforward budget (a_max = 0, or older than dsas-theorem1/3) covers
        // straight roads only: it ignores the curvature (and flags it, below).
        if kappa != 0.0 && self.feedforward_budget > 0.0 {
            let g = self.equilibrium.direction(input.v_x);
            for (ek, gk) in e.iter_mut().zip(g) {
                *ek -= kappa * gk;
            }
            t_ff = self
                .feedforward
                .torque(input.v_x, kappa)
                .clamp(-self.feedforward_budget, self.feedforward_budget);
        }
        let x = &e;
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
        // The feedback's saturation level L = (mu_hi u_max - |T_ff|) / mu_hi (8c).
        let level = if t_ff == 0.0 {
            self.u_max
        } else {
            self.u_max - t_ff.abs() * self.inv_mu_hi
        };
        let u_sat = u.clamp(-level, level);
        let mut v = 0.0;
        for (xi, p_row) in x.iter().zip(&self.p) {
            v += xi * p_row.iter().zip(x).map(|(p, xj)| p * xj).sum::<f64>();
        }
        let assist_torque = if t_ff == 0.0 {
            m * u_sat
        } else {
            (t_ff + m * u_sat).clamp(-self.u_max, self.u_max)
        };
        LawOutput {
            assist_torque,
            u,
            u_sat,
            saturated: u.abs() > level,
            mu: m,
            theta_d: th,
            memberships: eta,
            lyapunov: v,
            in_invariant_set: v <= 1.0,
            feedforward: t_ff,
            beyond_curvature_bound: kappa.abs() * input.v_x * input.v_x > self.lateral_accel_max,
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

    const A_MAX: f64 = 1.25;

    fn curve_problem() -> crate::params::Problem {
        let mut p = crate::params::Problem::default();
        p.design.lateral_accel_max_mps2 = A_MAX;
        p
    }

    /// A gain set with arbitrary (not synthesised) gains and `P`: the law's arithmetic does not depend on
    /// where they come from.
    fn test_gain_set(budget: f64) -> GainSet {
        use crate::gainset::Matrix;
        GainSet {
            gains: Matrix::from_fn(R, 6, |i, j| {
                [-3.0, -20.0, -60.0, -8.0, -150.0, -2.0][j] * (1.0 + 0.1 * i as f64)
            }),
            lyapunov_p: Matrix::from_fn(6, 6, |i, j| if i == j { 2.0 + i as f64 } else { 0.3 }),
            lateral_accel_max_mps2: A_MAX,
            feedforward_budget_nm: budget,
            problem: curve_problem(),
            ..Default::default()
        }
    }

    /// The law as it was before curves (dsas-theorem1/2), for the bit-for-bit comparison.
    fn straight_law(law: &PdcLaw, input: &LawInput) -> LawOutput {
        let x = &input.state;
        let th = law.pre.theta_d(input.driver_torque, input.driver_state);
        let m = law.pre.mu(th);
        let eta = law.pre.memberships(input.v_x, m);
        let mut u = 0.0;
        for (e, k) in eta.iter().zip(&law.gains) {
            u += e
                * (k[0] * x[0]
                    + k[1] * x[1]
                    + k[2] * x[2]
                    + k[3] * x[3]
                    + k[4] * x[4]
                    + k[5] * x[5]);
        }
        let u_sat = u.clamp(-law.u_max, law.u_max);
        let mut v = 0.0;
        for (xi, p_row) in x.iter().zip(&law.p) {
            v += xi * p_row.iter().zip(x).map(|(p, xj)| p * xj).sum::<f64>();
        }
        LawOutput {
            assist_torque: m * u_sat,
            u,
            u_sat,
            saturated: u.abs() > law.u_max,
            mu: m,
            theta_d: th,
            memberships: eta,
            lyapunov: v,
            in_invariant_set: v <= 1.0,
            feedforward: 0.0,
            beyond_curvature_bound: false,
            fault: None,
            ramping: false,
        }
    }

    /// A deterministic spread of samples (a linear congruential sequence), saturating ones included.
    fn samples(n: usize) -> Vec<LawInput> {
        let mut s: u64 = 0x2545_f491_4f6c_dd1d;
        let mut next = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        (0..n)
            .map(|_| LawInput {
                state: std::array::from_fn(|k| (next() - 0.5) * [1.0, 0.6, 0.2, 3.0, 0.05, 0.3][k]),
                v_x: 9.0 + 16.0 * next(),
                driver_torque: (next() - 0.5) * 12.0,
                driver_state: next(),
                curvature: 0.0,
            })
            .collect()
    }

    fn same_bits(a: &LawOutput, b: &LawOutput) -> bool {
        let f = |x: f64| x.to_bits();
        f(a.assist_torque) == f(b.assist_torque)
            && f(a.u) == f(b.u)
            && f(a.u_sat) == f(b.u_sat)
            && f(a.mu) == f(b.mu)
            && f(a.theta_d) == f(b.theta_d)
            && f(a.lyapunov) == f(b.lyapunov)
            && f(a.feedforward) == f(b.feedforward)
            && a.memberships.map(f) == b.memberships.map(f)
            && (
                a.saturated,
                a.in_invariant_set,
                a.fault,
                a.beyond_curvature_bound,
            ) == (
                b.saturated,
                b.in_invariant_set,
                b.fault,
                b.beyond_curvature_bound,
            )
    }

    #[test]
    fn zero_curvature_is_the_papers_law_bit_for_bit() {
        for budget in [0.0, 9.1] {
            let law = PdcLaw::from_gain_set(&test_gain_set(budget));
            let mut saturated = 0;
            for mut input in samples(20_000) {
                for kappa in [0.0, -0.0] {
                    input.curvature = kappa;
                    let (a, b) = (law.evaluate(&input), straight_law(&law, &input));
                    assert!(same_bits(&a, &b), "{input:?}: {a:?} vs {b:?}");
                    saturated += a.saturated as usize;
                }
            }
            assert!(
                saturated > 100,
                "the samples must saturate too: {saturated}"
            );
        }
    }

    #[test]
    fn curve_law_holds_the_equilibrium_and_the_torque_bound() {
        use crate::cornering::{equilibrium, feedforward_budget, Feedforward};
        let p = curve_problem();
        let d = &p.design;
        let budget = feedforward_budget(
            &p.vehicle,
            &p.driver,
            d.speed_min_mps,
            d.speed_max_mps,
            d.lateral_accel_max_mps2,
        );
        let g = test_gain_set(budget);
        let law = PdcLaw::from_gain_set(&g);
        let ff = Feedforward::new(&g.problem.vehicle, &g.problem.driver);
        let a_max = g.lateral_accel_max_mps2;
        let u_max = g.problem.design.u_max_nm;
        let mut beyond = 0;
        for (n, mut input) in samples(5_000).into_iter().enumerate() {
            let v = input.v_x;
            // |a_y| up to twice a_max: inside and beyond the design's curvature bound.
            input.curvature = (n as f64 / 2500.0 - 1.0) * 2.0 * a_max / (v * v);
            let out = law.evaluate(&input);
            assert!(out.fault.is_none());
            assert!(out.assist_torque.abs() <= u_max, "{input:?}: {out:?}");
            let inside = input.curvature.abs() * v * v <= a_max;
            assert_eq!(out.beyond_curvature_bound, !inside);
            beyond += !inside as usize;
            let t_ff = ff.torque(v, input.curvature);
            if inside {
                assert!(
                    (out.feedforward - t_ff).abs() <= 1e-12 * t_ff.abs().max(1.0),
                    "{out:?} vs {t_ff}"
                );
            } else {
                assert!(out.feedforward.abs() <= budget && out.feedforward * t_ff >= 0.0);
            }
            // mu weights the feedback only, saturated at L = u_max - |T_ff| / mu_hi.
            let level = u_max - out.feedforward.abs() / g.problem.design.mu_hi;
            assert!(out.u_sat.abs() <= level);
            let fb = out.assist_torque - out.feedforward;
            assert!((fb - out.mu * out.u_sat).abs() < 1e-12, "{out:?}");
            // At the cornering equilibrium the error is zero: the torque is the feedforward alone.
            let mut at = input;
            at.state = equilibrium(&g.problem.vehicle, v, input.curvature).into();
            let o = law.evaluate(&at);
            assert!(o.u.abs() < 1e-9 && o.lyapunov < 1e-18, "{o:?}");
            assert!((o.assist_torque - o.feedforward).abs() < 1e-9);
        }
        assert!(beyond > 1000);
    }

    #[test]
    fn a_gain_set_without_a_feedforward_budget_is_the_straight_law_and_flags_curves() {
        let g = GainSet {
            lateral_accel_max_mps2: 0.0,
            ..test_gain_set(0.0)
        };
        let law = PdcLaw::from_gain_set(&g);
        for mut input in samples(200) {
            input.curvature = 1.0 / 300.0;
            let mut out = law.evaluate(&input);
            assert!(out.beyond_curvature_bound);
            out.beyond_curvature_bound = false;
            assert!(same_bits(&out, &straight_law(&law, &input)));
        }
    }
}
