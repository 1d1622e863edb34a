//! The simulated human driver: a two-point visual model with a neuromuscular stage, after the structure of
//! Saleh, Chevrel, Claveau, Lafay and Mars (IEEE T-ITS 14(2), 2013) with the parameters ERRATA lists.
//!
//! ```text
//! u_vis = K_p theta_far + K_c (1 + T_L s)/(1 + T_I s) theta_near          (anticipation + compensation)
//! u_del = u_vis(t - tau_p)                                                 (processing delay)
//! T_N dT_d/dt = -T_d + g (K_t u_del - K_r delta_sw),  delta_sw = R_s delta  (neuromuscular stage)
//! ```
//! `theta_near` and `theta_far` are the bearings (rad, > 0 to the left of the vehicle's heading) of two
//! points of the driver's intended path: the near point `v_x T_near` ahead and the far point `v_x T_far`
//! ahead along the road, both offset laterally by the driver's own target (a lane change the controller does
//! not know about). With positive gains the torque steers towards the points: this is the corrective sign
//! of ERRATA (`T_d = -(K_d1 theta_near + K_d2 theta_far)` in the paper's angles, whose near angle is minus
//! our bearing). `g` is the driver's engagement: 0 hands off (`T_d` decays to exactly 0 in a few `T_N`),
//! 1 an ordinary driver, > 1 a highly involved one. `T_d` is limited to what arms deliver.
//!
//! The stages are discretised exactly for inputs held over a step (zero-order hold), so the driver is a
//! deterministic discrete-time system running at the simulator's rate.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase", default)]
pub struct HumanDriverParams {
    /// Anticipation gain on the far point [K_p].
    pub k_p: f64,
    /// Compensation gain on the near point [K_c].
    pub k_c: f64,
    /// Lead time constant [T_L], s.
    pub t_lead_s: f64,
    /// Lag time constant [T_I], s.
    pub t_lag_s: f64,
    /// Processing delay [tau_p], s.
    pub delay_s: f64,
    /// Kinaesthetic (steering-wheel angle) feedback [K_r], N m/rad.
    pub k_r: f64,
    /// Neuromuscular gain [K_t], N m/rad.
    pub k_t: f64,
    /// Neuromuscular time constant [T_N], s.
    pub t_n_s: f64,
    /// Near-point preview time, s (the paper's `T_p`).
    pub near_preview_s: f64,
    /// Far-point preview time, s.
    pub far_preview_s: f64,
    /// Largest torque the arms deliver, N m.
    pub torque_limit_nm: f64,
}

impl Default for HumanDriverParams {
    fn default() -> Self {
        Self {
            k_p: 3.4,
            k_c: 15.0,
            t_lead_s: 3.0,
            t_lag_s: 1.0,
            delay_s: 0.04,
            k_r: 1.0,
            k_t: 12.0,
            t_n_s: 0.1,
            near_preview_s: 0.8,
            far_preview_s: 2.0,
            torque_limit_nm: 25.0,
        }
    }
}

/// What the driver perceives at one step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Perception {
    pub theta_near: f64,
    pub theta_far: f64,
    /// Road-wheel angle `delta`; the driver feels `R_s delta` at the wheel.
    pub road_wheel_angle: f64,
}

#[derive(Debug, Clone)]
pub struct HumanDriver {
    p: HumanDriverParams,
    steering_ratio: f64,
    /// Lag state of the lead-lag filter.
    lag: f64,
    /// Ring buffer of `u_vis`, one entry per step.
    delay: Vec<f64>,
    head: usize,
    torque: f64,
    a_lag: f64,
    a_nm: f64,
    primed: bool,
}

impl HumanDriver {
    pub fn new(p: &HumanDriverParams, steering_ratio: f64, dt: f64) -> Self {
        let n = ((p.delay_s / dt).round() as usize).max(1);
        Self {
            p: *p,
            steering_ratio,
            lag: 0.0,
            delay: vec![0.0; n],
            head: 0,
            torque: 0.0,
            a_lag: (-dt / p.t_lag_s).exp(),
            a_nm: (-dt / p.t_n_s).exp(),
            primed: false,
        }
    }

    pub fn params(&self) -> &HumanDriverParams {
        &self.p
    }

    /// The torque the driver applies during the current step, N m.
    #[inline]
    pub fn torque(&self) -> f64 {
        self.torque
    }

    /// Advance one step with what was perceived at its start and the engagement `g` (0 hands off).
    #[inline]
    pub fn update(&mut self, seen: &Perception, engagement: f64) {
        let p = &self.p;
        if !self.primed {
            // Start in equilibrium with the first view (no artificial transient from zero filter states).
            self.lag = seen.theta_near;
            let u0 = p.k_p * seen.theta_far + p.k_c * seen.theta_near;
            self.delay.iter_mut().for_each(|d| *d = u0);
            self.primed = true;
        }
        // Lead-lag (1 + T_L s)/(1 + T_I s) = T_L/T_I + (1 - T_L/T_I)/(1 + T_I s): output with the lag state
        // of this step, then the exact ZOH update of the lag state.
        let ratio = p.t_lead_s / p.t_lag_s;
        let comp = ratio * seen.theta_near + (1.0 - ratio) * self.lag;
        self.lag = self.a_lag * self.lag + (1.0 - self.a_lag) * seen.theta_near;
        let u_vis = p.k_p * seen.theta_far + p.k_c * comp;
        let u_del = std::mem::replace(&mut self.delay[self.head], u_vis);
        self.head += 1;
        if self.head == self.delay.len() {
            self.head = 0;
        }
        let target =
            engagement * (p.k_t * u_del - p.k_r * self.steering_ratio * seen.road_wheel_angle);
        let t = self.a_nm * self.torque + (1.0 - self.a_nm) * target;
        self.torque = if engagement == 0.0 && t.abs() < 1e-6 {
            0.0
        } else {
            t.clamp(-p.torque_limit_nm, p.torque_limit_nm)
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steers_towards_the_points_and_releases_when_hands_off() {
        let mut d = HumanDriver::new(&HumanDriverParams::default(), 16.0, 1e-3);
        let seen = Perception {
            theta_near: 0.01,
            theta_far: 0.0,
            road_wheel_angle: 0.0,
        };
        for _ in 0..2000 {
            d.update(&seen, 1.0);
        }
        // Steady state: K_t K_c theta_near = 12 * 15 * 0.01
        assert!((d.torque() - 1.8).abs() < 1e-3, "{}", d.torque());
        for _ in 0..2000 {
            d.update(&seen, 0.0);
        }
        assert_eq!(d.torque(), 0.0);
    }

    #[test]
    fn delay_is_tau_p() {
        let mut d = HumanDriver::new(&HumanDriverParams::default(), 16.0, 1e-3);
        let zero = Perception::default();
        d.update(&zero, 1.0);
        let step = Perception {
            theta_far: 0.1,
            ..zero
        };
        let mut first = None;
        for k in 0..100 {
            d.update(&step, 1.0);
            if first.is_none() && d.torque() != 0.0 {
                first = Some(k);
            }
        }
        assert_eq!(
            first,
            Some(40),
            "the far-point step reaches the torque after 40 ms"
        );
    }
}
