//! `summary.json`: the figures a reader checks against the paper.

use dsas_control::params::StateConstraints;
use dsas_control::GainSet;
use serde::Serialize;

use crate::scenario::{Phase, Scenario};
use crate::sim::{RunStats, Sample};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub struct MaxAbs {
    pub y_front: f64,
    pub r: f64,
    pub psi_l: f64,
    pub delta_dot: f64,
    pub y_l: f64,
    pub offset: f64,
    pub driver_torque: f64,
    pub assist_torque: f64,
}

impl MaxAbs {
    pub(crate) fn add(&mut self, s: &Sample) {
        let m = |a: &mut f64, v: f64| *a = a.max(v.abs());
        m(&mut self.y_front, s.y_front);
        m(&mut self.r, s.r);
        m(&mut self.psi_l, s.psi_l);
        m(&mut self.delta_dot, s.delta_dot);
        m(&mut self.y_l, s.y_l);
        m(&mut self.offset, s.offset);
        m(&mut self.driver_torque, s.driver_torque);
        m(&mut self.assist_torque, s.assist_torque);
    }

    pub fn respects(&self, c: &StateConstraints) -> bool {
        self.y_front <= c.y_front_m
            && self.r <= c.yaw_rate_rad_s
            && self.psi_l <= c.heading_error_rad
            && self.delta_dot <= c.steering_rate_rad_s
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub struct PhaseSummary {
    pub name: String,
    pub description: String,
    pub t_start: f64,
    pub t_end: f64,
    pub mu_mean: f64,
    pub mu_median: f64,
    pub mu_min: f64,
    pub mu_max: f64,
    pub theta_d_mean: f64,
    pub driver_state_mean: f64,
    pub saturated_fraction: f64,
    /// Change of the centre of gravity's lateral offset over the phase, m.
    pub lateral_displacement_m: f64,
    pub offset_end_m: f64,
    pub driver_torque_mean_abs: f64,
    pub assist_torque_mean_abs: f64,
    pub constraints_respected: bool,
    pub left_invariant_set: bool,
    pub max_abs: MaxAbs,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub struct Bounds {
    pub y_front: f64,
    pub r: f64,
    pub psi_l: f64,
    pub delta_dot: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub struct Summary {
    pub scenario: String,
    pub title: String,
    pub controller: String,
    pub gain_set_id: String,
    pub dt_s: f64,
    pub integrator: String,
    pub steps: u64,
    pub duration_s: f64,
    pub wall_seconds: f64,
    pub road: String,
    pub road_length_m: f64,
    /// Wind bound the gain set is guaranteed for, N, and the largest admissible one.
    pub wind_bound_n: f64,
    pub wind_capacity_n: f64,
    /// `sqrt(gamma)`: guaranteed `|y_l|` bound from rest under that wind, m.
    pub output_bound_m: f64,
    pub max_wind_n: f64,
    pub bounds: Bounds,
    pub constraints_respected: bool,
    pub max_abs: MaxAbs,
    /// Some sample had `x' P x > 1`.
    pub left_invariant_set: bool,
    pub first_exit_from_invariant_set_s: Option<f64>,
    pub max_lyapunov: f64,
    pub outside_invariant_set_fraction: f64,
    pub saturated_fraction: f64,
    /// Steps on which the control source gave no output and `T_c = 0` (driver only) was applied.
    pub controller_outage_steps: u64,
    /// The same in simulated seconds.
    pub controller_outage_s: f64,
    pub first_controller_outage: Option<String>,
    /// Times the control source was re-established after a loss (a remote server's stream re-opened).
    pub controller_reconnects: u64,
    pub law_fault_steps: u64,
    /// On curved roads: the constant-radius sections (see [`Cornering`]); absent on straight roads.
    pub cornering: Option<Cornering>,
    pub phases: Vec<PhaseSummary>,
    pub notes: Vec<String>,
}

/// Smallest `|kappa|` of a constant-radius section, 1/m (a 1 km radius).
pub const CORNER_MIN_CURVATURE: f64 = 1e-3;
/// A sample is on a constant-radius section when the curvature over its look-ahead window (the measured
/// one) is within this fraction of the curvature at the vehicle: no clothoid under the car or ahead.
pub const CORNER_CONSTANT_TOLERANCE: f64 = 0.01;
/// Below this `|T_c|` (or `|T_d|`), N m, the assistance counts as not opposing the driver whatever the signs.
pub const OPPOSITION_FLOOR_NM: f64 = 0.5;

/// The samples on constant-radius sections of a curved road and what driver and assistance do there.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub struct Cornering {
    /// Samples with `|kappa(s)| >= CORNER_MIN_CURVATURE` and the look-ahead mean within
    /// `CORNER_CONSTANT_TOLERANCE` of it.
    pub samples: u64,
    pub driver_torque_mean_abs: f64,
    pub assist_torque_mean_abs: f64,
    pub feedforward_mean_abs: f64,
    /// Share of these samples where the assistance does not oppose the driver: `T_c` and `T_d` of the same
    /// sign, or either below `OPPOSITION_FLOOR_NM` (hands off, nothing to oppose).
    pub assist_agrees_fraction: f64,
    pub max_abs_y_l: f64,
    /// The driver's mean `|T_d|` on the same sections with no assistance at all (the same scenario run
    /// in-process with the driver alone), when it was run.
    pub unassisted_driver_torque_mean_abs: Option<f64>,
    /// Share of all samples whose measured curvature is beyond the gain set's `kappa_max(v_x)`.
    pub beyond_curvature_bound_fraction: f64,
}

/// A sample on a constant-radius section.
pub fn on_constant_radius(s: &Sample) -> bool {
    s.road_curvature.abs() >= CORNER_MIN_CURVATURE
        && (s.curvature - s.road_curvature).abs()
            <= CORNER_CONSTANT_TOLERANCE * s.road_curvature.abs()
}

/// The driver's mean `|T_d|` over the constant-radius samples of `trace` (None without any).
pub fn cornering_driver_torque(trace: &[Sample]) -> Option<f64> {
    let v: Vec<f64> = trace
        .iter()
        .filter(|s| on_constant_radius(s))
        .map(|s| s.driver_torque.abs())
        .collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// [`Cornering`] of `trace`, None when it has no constant-radius sample.
pub fn cornering(trace: &[Sample]) -> Option<Cornering> {
    let on: Vec<&Sample> = trace.iter().filter(|s| on_constant_radius(s)).collect();
    if on.is_empty() {
        return None;
    }
    let n = on.len() as f64;
    let mean = |f: &dyn Fn(&Sample) -> f64| on.iter().map(|s| f(s)).sum::<f64>() / n;
    let agrees = |s: &Sample| {
        s.assist_torque.abs() < OPPOSITION_FLOOR_NM
            || s.driver_torque.abs() < OPPOSITION_FLOOR_NM
            || s.assist_torque * s.driver_torque > 0.0
    };
    Some(Cornering {
        samples: on.len() as u64,
        driver_torque_mean_abs: mean(&|s| s.driver_torque.abs()),
        assist_torque_mean_abs: mean(&|s| s.assist_torque.abs()),
        feedforward_mean_abs: mean(&|s| s.feedforward.abs()),
        assist_agrees_fraction: on.iter().filter(|s| agrees(s)).count() as f64 / n,
        max_abs_y_l: on.iter().map(|s| s.y_l.abs()).fold(0.0, f64::max),
        unassisted_driver_torque_mean_abs: None,
        beyond_curvature_bound_fraction: trace.iter().filter(|s| s.beyond_curvature_bound).count()
            as f64
            / trace.len().max(1) as f64,
    })
}

fn phase_summary(p: &Phase, trace: &[Sample], c: &StateConstraints) -> PhaseSummary {
    let inside: Vec<&Sample> = trace
        .iter()
        .filter(|s| s.t >= p.t_start && s.t < p.t_end)
        .collect();
    let n = inside.len().max(1) as f64;
    let mean = |f: &dyn Fn(&Sample) -> f64| inside.iter().map(|s| f(s)).sum::<f64>() / n;
    let mut max_abs = MaxAbs::default();
    inside.iter().for_each(|s| max_abs.add(s));
    let (first, last) = (inside.first(), inside.last());
    PhaseSummary {
        name: p.name.clone(),
        description: p.description.clone(),
        t_start: p.t_start,
        t_end: p.t_end,
        mu_mean: mean(&|s| s.mu),
        mu_median: {
            let mut v: Vec<f64> = inside.iter().map(|s| s.mu).collect();
            v.sort_by(|a, b| a.total_cmp(b));
            v.get(v.len() / 2).copied().unwrap_or(0.0)
        },
        mu_min: inside.iter().map(|s| s.mu).fold(f64::INFINITY, f64::min),
        mu_max: inside
            .iter()
            .map(|s| s.mu)
            .fold(f64::NEG_INFINITY, f64::max),
        theta_d_mean: mean(&|s| s.theta_d),
        driver_state_mean: mean(&|s| s.driver_state),
        saturated_fraction: mean(&|s| f64::from(u8::from(s.saturated))),
        lateral_displacement_m: match (first, last) {
            (Some(a), Some(b)) => b.offset - a.offset,
            _ => 0.0,
        },
        offset_end_m: last.map(|s| s.offset).unwrap_or(0.0),
        driver_torque_mean_abs: mean(&|s| s.driver_torque.abs()),
        assist_torque_mean_abs: mean(&|s| s.assist_torque.abs()),
        constraints_respected: max_abs.respects(c),
        left_invariant_set: inside.iter().any(|s| !s.in_invariant_set),
        max_abs,
    }
}

pub fn summarize(scn: &Scenario, g: &GainSet, stats: &RunStats, trace: &[Sample]) -> Summary {
    let c = g.problem.design.constraints;
    let mut max_abs = MaxAbs::default();
    trace.iter().for_each(|s| max_abs.add(s));
    let n = trace.len().max(1) as f64;
    let outside = trace.iter().filter(|s| !s.in_invariant_set).count();
    Summary {
        scenario: scn.name.clone(),
        title: scn.title.clone(),
        controller: stats.controller.clone(),
        gain_set_id: g.id.clone(),
        dt_s: scn.config.dt_s,
        integrator: "rk4 (classical, fixed step, inputs held over the step)".into(),
        steps: stats.steps,
        duration_s: scn.config.duration_s,
        wall_seconds: stats.wall_seconds,
        road: scn.road.name().to_string(),
        road_length_m: scn.road.length(),
        wind_bound_n: g.wind_bound_n,
        wind_capacity_n: g.wind_capacity_n,
        output_bound_m: g.output_bound,
        max_wind_n: trace.iter().map(|s| s.wind_n.abs()).fold(0.0, f64::max),
        bounds: Bounds {
            y_front: c.y_front_m,
            r: c.yaw_rate_rad_s,
            psi_l: c.heading_error_rad,
            delta_dot: c.steering_rate_rad_s,
        },
        constraints_respected: max_abs.respects(&c),
        max_abs,
        left_invariant_set: outside > 0,
        first_exit_from_invariant_set_s: trace.iter().find(|s| !s.in_invariant_set).map(|s| s.t),
        max_lyapunov: trace.iter().map(|s| s.lyapunov).fold(0.0, f64::max),
        outside_invariant_set_fraction: outside as f64 / n,
        saturated_fraction: trace.iter().filter(|s| s.saturated).count() as f64 / n,
        controller_outage_steps: stats.outage_steps,
        controller_outage_s: stats.outage_steps as f64 * scn.config.dt_s,
        first_controller_outage: stats.first_outage.clone(),
        controller_reconnects: stats.reconnects,
        law_fault_steps: stats.fault_steps,
        cornering: cornering(trace),
        phases: scn
            .phases
            .iter()
            .map(|p| phase_summary(p, trace, &c))
            .collect(),
        notes: {
            let mut n = scn.notes.clone();
            let w = trace.iter().map(|s| s.wind_n.abs()).fold(0.0, f64::max);
            if w > g.wind_bound_n {
                n.push(format!(
                    "the wind ({w:.0} N) exceeds the bound the gain set is guaranteed for ({:.0} N; \
                     capacity {:.0} N): Properties 2-3 do not apply",
                    g.wind_bound_n, g.wind_capacity_n
                ));
            }
            if stats.fault_steps > 0 {
                n.push(
                    "the safety stage withheld the law on some steps (a fault; T_c ramped to 0; see law_fault_steps)".into(),
                );
            }
            n
        },
    }
}
