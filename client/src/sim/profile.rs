//! Time profiles: piecewise-linear or piecewise-constant functions of time, used for the driver-state
//! monitor `DS(t)`, the wind force, the driver's engagement, its own lateral target and speed references.

use serde::{Deserialize, Serialize};

/// How a profile moves between its breakpoints.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Interp {
    /// The value of the last breakpoint at or before `t` (a step at each breakpoint).
    Step,
    /// Linear between breakpoints.
    Linear,
    /// Half-cosine (smooth, zero slope at each breakpoint) between breakpoints.
    Smooth,
}

/// `f(t)` given by breakpoints `(t_k, v_k)` sorted by time; constant before the first and after the last.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Profile {
    pub interp: Interp,
    pub points: Vec<(f64, f64)>,
}

impl Profile {
    pub fn constant(v: f64) -> Self {
        Self {
            interp: Interp::Step,
            points: vec![(0.0, v)],
        }
    }

    /// A piecewise-constant profile: `v_0` from the start, then `v_k` from `t_k` on.
    pub fn steps(v0: f64, steps: &[(f64, f64)]) -> Self {
        let mut points = vec![(f64::NEG_INFINITY, v0)];
        points.extend_from_slice(steps);
        Self::new(Interp::Step, points)
    }

    /// Panics if the breakpoints are empty or not sorted by time: profiles are built by code, not parsed.
    pub fn new(interp: Interp, points: Vec<(f64, f64)>) -> Self {
        assert!(!points.is_empty(), "a profile needs a breakpoint");
        assert!(
            points.windows(2).all(|w| w[0].0 <= w[1].0),
            "profile breakpoints must be sorted by time"
        );
        Self { interp, points }
    }

    #[inline]
    pub fn at(&self, t: f64) -> f64 {
        let p = &self.points;
        // Few breakpoints: a linear scan is faster than a binary search here.
        let k = p.iter().rposition(|&(tk, _)| tk <= t);
        let Some(k) = k else { return p[0].1 };
        if k + 1 == p.len() || self.interp == Interp::Step {
            return p[k].1;
        }
        let (t0, v0) = p[k];
        let (t1, v1) = p[k + 1];
        if t1 <= t0 {
            return v1;
        }
        let a = (t - t0) / (t1 - t0);
        let w = match self.interp {
            Interp::Linear => a,
            Interp::Smooth => 0.5 - 0.5 * (std::f64::consts::PI * a).cos(),
            Interp::Step => unreachable!(),
        };
        v0 + (v1 - v0) * w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_linear_and_smooth() {
        let s = Profile::steps(0.0, &[(60.0, 1.0), (65.0, 0.5)]);
        assert_eq!(s.at(-5.0), 0.0);
        assert_eq!(s.at(59.999), 0.0);
        assert_eq!(s.at(60.0), 1.0);
        assert_eq!(s.at(70.0), 0.5);
        let l = Profile::new(Interp::Linear, vec![(0.0, 0.0), (2.0, 4.0)]);
        assert_eq!(l.at(1.0), 2.0);
        assert_eq!(l.at(3.0), 4.0);
        let c = Profile::new(Interp::Smooth, vec![(0.0, 0.0), (2.0, 4.0)]);
        assert!((c.at(1.0) - 2.0).abs() < 1e-12);
        assert!(c.at(0.1) < 0.1);
    }
}
