//! Longitudinal speed: a reference (a time profile, or a road profile bounded by lateral acceleration) and a
//! PI regulator producing the drive force, with the aerodynamic drag fed forward.

use serde::Serialize;

use super::profile::Profile;
use super::road::Road;

/// A speed limit along the road: `v(s) = min(v_max, sqrt(a_lat / |k(s)|))`, then limited backwards by the
/// deceleration and forwards by the acceleration bound, and kept at or above `v_min`.
#[derive(Debug, Clone, Serialize)]
pub struct RoadSpeed {
    pub v_max: f64,
    pub v_min: f64,
    pub lateral_accel_max: f64,
    pub decel_max: f64,
    pub accel_max: f64,
    #[serde(skip)]
    s0: f64,
    #[serde(skip)]
    ds: f64,
    #[serde(skip)]
    v: Vec<f64>,
}

impl RoadSpeed {
    pub fn new(
        road: &Road,
        v_min: f64,
        v_max: f64,
        lateral_accel_max: f64,
        decel_max: f64,
        accel_max: f64,
    ) -> Self {
        let ds = 1.0;
        let n = (road.length() / ds).ceil() as usize + 1;
        let s0 = road.start_s();
        let mut hint = 0;
        let mut v: Vec<f64> = (0..n)
            .map(|i| {
                // The tightest curvature within +-5 m (curvature data can be noisy sample to sample).
                let s = s0 + i as f64 * ds;
                let k = (-5..=5)
                    .map(|j| road.curvature(s + j as f64, &mut hint).abs())
                    .fold(0.0, f64::max);
                if k > 0.0 {
                    (lateral_accel_max / k).sqrt().min(v_max)
                } else {
                    v_max
                }
            })
            .collect();
        for i in (0..n - 1).rev() {
            v[i] = v[i].min((v[i + 1] * v[i + 1] + 2.0 * decel_max * ds).sqrt());
        }
        for i in 1..n {
            v[i] = v[i].min((v[i - 1] * v[i - 1] + 2.0 * accel_max * ds).sqrt());
        }
        v.iter_mut().for_each(|x| *x = x.max(v_min));
        Self {
            v_max,
            v_min,
            lateral_accel_max,
            decel_max,
            accel_max,
            s0,
            ds,
            v,
        }
    }

    #[inline]
    pub fn at(&self, s: f64) -> f64 {
        let u = ((s - self.s0) / self.ds).max(0.0);
        let i = (u as usize).min(self.v.len() - 1);
        let j = (i + 1).min(self.v.len() - 1);
        let a = (u - i as f64).min(1.0);
        self.v[i] + a * (self.v[j] - self.v[i])
    }
}

#[derive(Debug, Clone, Serialize)]
#[serde(rename_all = "kebab-case", tag = "type")]
pub enum SpeedProfile {
    Time { profile: Profile },
    Road(RoadSpeed),
}

impl SpeedProfile {
    pub fn constant(v: f64) -> Self {
        Self::Time {
            profile: Profile::constant(v),
        }
    }

    #[inline]
    pub fn at(&self, t: f64, s: f64) -> f64 {
        match self {
            SpeedProfile::Time { profile } => profile.at(t),
            SpeedProfile::Road(r) => r.at(s),
        }
    }
}

/// PI speed regulator: `a = k_p (v_ref - v) + k_i int(v_ref - v)`, limited, `F = M a + drag`.
#[derive(Debug, Clone)]
pub struct SpeedRegulator {
    pub k_p: f64,
    pub k_i: f64,
    pub accel_limits: (f64, f64),
    integral: f64,
}

impl Default for SpeedRegulator {
    fn default() -> Self {
        Self {
            k_p: 1.0,
            k_i: 0.2,
            accel_limits: (-4.0, 2.0),
            integral: 0.0,
        }
    }
}

impl SpeedRegulator {
    /// Drive force for this step; `drag` is the drag force at the current speed.
    #[inline]
    pub fn force(&mut self, v_ref: f64, v: f64, mass: f64, drag: f64, dt: f64) -> f64 {
        let err = v_ref - v;
        let a = self.k_p * err + self.k_i * self.integral;
        let (lo, hi) = self.accel_limits;
        let a_sat = a.clamp(lo, hi);
        if a == a_sat {
            self.integral += err * dt; // anti-windup: integrate only when not limited
        }
        mass * a_sat + drag
    }
}
