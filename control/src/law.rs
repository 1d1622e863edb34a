//! The control law served per Step: driver activity (11), weighting (9), memberships (13), the PDC law
//! (15), saturation and `T_c = mu(theta_d) sat(u)` (8), followed by a safety stage. No allocation.

use crate::activity::theta_d;
use crate::gainset::GainSet;
use crate::params::{DriverParams, WeightingParams};
use crate::polytope::{Premises, R};
use crate::weighting::mu;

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

/// Why the safety stage zeroed the assistance.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    NonFiniteState,
    NonFiniteSpeed,
    NonFiniteDriverTorque,
    NonFiniteDriverState,
    SpeedOutOfRange,
    DriverStateOutOfRange,
}

impl Fault {
    /// A stable, human-readable code (the `fault` field of `StepResponse`).
    pub fn as_str(self) -> &'static str {
        match self {
            Fault::NonFiniteState => "state: non-finite value",
            Fault::NonFiniteSpeed => "v_x: non-finite value",
            Fault::NonFiniteDriverTorque => "driver_torque: non-finite value",
            Fault::NonFiniteDriverState => "driver_state: non-finite value",
            Fault::SpeedOutOfRange => "v_x: outside the premise range of the gain set",
            Fault::DriverStateOutOfRange => "driver_state: outside [0, 1]",
        }
    }
}

/// One evaluation of the law.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LawOutput {
    /// `T_c`, N m (0 on a fault).
    pub assist_torque: f64,
    /// Fictive torque `u` of (15).
    pub u: f64,
    /// `sat(u)`.
    pub u_sat: f64,
    pub saturated: bool,
    pub mu: f64,
    pub theta_d: f64,
    pub memberships: [f64; R],
    /// `x' P x`.
    pub lyapunov: f64,
    /// `x' P x <= 1`.
    pub in_invariant_set: bool,
    pub fault: Option<Fault>,
}

/// The PDC law of one gain set, laid out for evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct PdcLaw {
    gains: [[f64; 6]; R],
    p: [[f64; 6]; 6],
    premises: Premises,
    u_max: f64,
    weighting: WeightingParams,
    driver: DriverParams,
}

impl PdcLaw {
    pub fn from_gain_set(g: &GainSet) -> Self {
        let gains = std::array::from_fn(|i| std::array::from_fn(|j| g.gains.get(i, j)));
        let p = std::array::from_fn(|i| std::array::from_fn(|j| g.lyapunov_p.get(i, j)));
        let d = &g.problem.design;
        Self {
            gains,
            p,
            premises: Premises::from_design(d),
            u_max: d.u_max_nm,
            weighting: d.weighting,
            driver: g.problem.driver,
        }
    }

    fn fault(&self, input: &LawInput) -> Option<Fault> {
        if !input.state.iter().all(|x| x.is_finite()) {
            Some(Fault::NonFiniteState)
        } else if !input.v_x.is_finite() {
            Some(Fault::NonFiniteSpeed)
        } else if !input.driver_torque.is_finite() {
            Some(Fault::NonFiniteDriverTorque)
        } else if !input.driver_state.is_finite() {
            Some(Fault::NonFiniteDriverState)
        } else if !(self.premises.v_lo..=self.premises.v_hi).contains(&input.v_x) {
            Some(Fault::SpeedOutOfRange)
        } else if !(0.0..=1.0).contains(&input.driver_state) {
            Some(Fault::DriverStateOutOfRange)
        } else {
            None
        }
    }

    /// Evaluate (11), (9), (13), (15), (8) and the safety stage.
    #[inline]
    pub fn evaluate(&self, input: &LawInput) -> LawOutput {
        if let Some(f) = self.fault(input) {
            return LawOutput {
                fault: Some(f),
                ..Default::default()
            };
        }
        let x = &input.state;
        let th = theta_d(&self.driver, input.driver_torque, input.driver_state);
        let m = mu(&self.weighting, th);
        let eta = self.premises.memberships(input.v_x, m);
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
        }
    }
}
