//! The fixed-step simulation loop.
//!
//! Per step `k` (time `t = k dt`): measure the lane state from the pose and the road; the driver's torque
//! for this step is its current output; the controller gets `(x, v_x, T_d, DS)` and returns `T_c`; the
//! speed regulator sets the drive force; the sample is recorded; the plant advances one RK4 step with
//! `T_c + T_d`, the wind and the drive force held (zero-order hold, as a sampled controller applies them);
//! the driver's filters advance with what it saw. Everything is plain `f64` arithmetic in a fixed order:
//! the same configuration gives the same trace bit for bit.

use dsas_control::driver::DriverModel;
use dsas_control::params::{DriverParams, VehicleParams};
use dsas_control::safety::DEFAULT_RAMP_RATE;
use dsas_control::{LawInput, LawOutput, TorqueRamp};
use nalgebra::Vector6;
use serde::Serialize;

use super::controller::{Controller, Unavailable};
use super::driver::{HumanDriver, HumanDriverParams, Perception};
use super::fastmath;
use super::profile::Profile;
use super::road::{Road, RoadCursor};
use super::speed::{SpeedProfile, SpeedRegulator};
use super::vehicle::{
    measure, q, EgoLane, LaneLayout, LaneMeasurement, Plant, PlantExtras, PlantInput, PlantState,
};

/// Integration step of every scenario unless overridden: 1 ms (1 kHz, the rate of the control loop).
pub const DEFAULT_DT_S: f64 = 1e-3;

/// Who holds the wheel.
#[derive(Debug, Clone, Serialize)]
#[serde(rename_all = "kebab-case", tag = "type")]
pub enum DriverKind {
    /// The two-point visual driver with a neuromuscular stage ([`HumanDriver`]).
    Human(HumanDriverParams),
    /// The linear driver (6) the synthesis assumed, `T_d = -(K_d1 theta_near + K_d2 theta_far)` on the
    /// measured lane state: the closed loop Theorem 1 certifies.
    Linear(DriverParams),
}

/// Everything a run is a function of (with the road and the controller).
#[derive(Debug, Clone, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct SimConfig {
    pub dt_s: f64,
    pub duration_s: f64,
    pub vehicle: VehicleParams,
    pub plant: PlantExtras,
    pub driver: DriverKind,
    /// 0 hands off, 1 ordinary, > 1 highly involved.
    pub engagement: Profile,
    /// The driver's own lateral target relative to the reference line, m (> 0 left).
    pub target_offset: Profile,
    /// Driver-monitoring output `DS(t)` in `[0, 1]`.
    pub driver_state: Profile,
    /// Lateral wind force, N.
    pub wind_n: Profile,
    pub speed: SpeedProfile,
    /// Initial station, lateral offset, heading error and speed.
    pub start_s: f64,
    pub start_offset_m: f64,
    pub start_heading_rad: f64,
    pub start_speed_mps: f64,
    /// Lanes beside the driven one: the lane camera then measures `psi_l`, `y_l` relative to the lane the
    /// car is in ([`EgoLane`]). None: always relative to the driven line.
    pub lanes: Option<LaneLayout>,
}

/// One step of the trace: every signal of the loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct Sample {
    pub t: f64,
    pub s: f64,
    pub x: f64,
    pub y: f64,
    pub heading: f64,
    /// Lateral offset of the centre of gravity from the reference line, m.
    pub offset: f64,
    pub v_x: f64,
    pub v_ref: f64,
    pub v_y: f64,
    pub r: f64,
    pub psi_l: f64,
    pub y_l: f64,
    /// `y_l + (l_f - l_s) psi_l`, the constrained lateral offset of (24).
    pub y_front: f64,
    pub delta: f64,
    pub delta_dot: f64,
    /// Curvature of the road at the vehicle's station, 1/m.
    pub road_curvature: f64,
    /// The curvature sent to the law: the mean over the look-ahead window `[s, s + l_s]`, 1/m.
    pub curvature: f64,
    pub wind_n: f64,
    pub driver_state: f64,
    pub engagement: f64,
    pub target_offset: f64,
    pub theta_near: f64,
    pub theta_far: f64,
    pub driver_torque: f64,
    pub assist_torque: f64,
    pub u: f64,
    pub u_sat: f64,
    /// The feedforward part of `assist_torque` (8c), N m.
    pub feedforward: f64,
    /// The measured curvature is beyond the gain set's `kappa_max(v_x)`: the certificate does not cover it.
    pub beyond_curvature_bound: bool,
    pub saturated: bool,
    pub mu: f64,
    pub theta_d: f64,
    pub lyapunov: f64,
    pub in_invariant_set: bool,
    pub controller_ok: bool,
    /// The safety stage's fault code (`FaultCode::as_str`), `outage` when the controller did not
    /// answer, empty when all is well.
    pub fault: &'static str,
    /// The field the fault names, empty without one.
    pub fault_field: &'static str,
    /// The torque's rate was limited (the safety stage's ramp, or the client's on an outage).
    pub ramping: bool,
    pub slip_front: f64,
    pub slip_rear: f64,
    pub force_front: f64,
    pub force_rear: f64,
    pub aligning_torque: f64,
    pub lateral_accel: f64,
}

/// Run-level facts that are not per sample.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
#[serde(rename_all = "camelCase")]
pub struct RunStats {
    pub steps: u64,
    pub controller: String,
    /// Steps with no controller output (the torque ramps to 0 at the safety stage's default rate) and the
    /// first reason.
    pub outage_steps: u64,
    pub first_outage: Option<String>,
    /// Times the control source was re-established after a loss.
    pub reconnects: u64,
    /// Steps on which the law's safety stage withheld the law (a fault; the torque on its ramp to 0).
    pub fault_steps: u64,
    pub wall_seconds: f64,
}

/// Bearing (rad, > 0 left of the heading) of the point `offset` left of the reference line at station `s`,
/// seen from the vehicle `m`.
#[inline]
fn bearing(road: &Road, s: f64, offset: f64, m: &LaneMeasurement, hint: &mut usize) -> f64 {
    let p = road.point(s, hint);
    let (qx, qy) = (p.x - offset * p.ty, p.y + offset * p.tx);
    let (dx, dy) = (qx - m.px, qy - m.py);
    fastmath::atan2(m.hx * dy - m.hy * dx, m.hx * dx + m.hy * dy)
}

enum Driver {
    Human(HumanDriver),
    Linear(DriverModel),
}

/// What a step measured, kept from [`Vehicle::measure`] to [`Vehicle::advance`].
#[derive(Debug, Clone, Copy)]
struct Measured {
    t: f64,
    s: f64,
    v_x: f64,
    m: LaneMeasurement,
    th_near: f64,
    th_far: f64,
    engagement: f64,
    t_d: f64,
    ds: f64,
    input: LawInput,
}

/// One simulated vehicle, a step at a time: [`Vehicle::measure`] gives the sample the controller sees,
/// [`Vehicle::advance`] applies its answer and integrates one step. [`run`] is this loop with one
/// controller; a fleet can step many vehicles against one batched controller the same way.
pub struct Vehicle<'a> {
    cfg: &'a SimConfig,
    road: &'a Road,
    plant: Plant,
    steps: u64,
    driver: Driver,
    near_t: f64,
    far_t: f64,
    regulator: SpeedRegulator,
    x: PlantState,
    hints: [usize; 5],
    int_cursor: RoadCursor,
    stats: RunStats,
    y_front_arm: f64,
    la_guess: Option<f64>,
    ego_lane: Option<EgoLane>,
    outage_ramp: TorqueRamp,
    k: u64,
    measured: Option<Measured>,
    started: std::time::Instant,
}

impl std::fmt::Debug for Vehicle<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Vehicle")
            .field("step", &self.k)
            .field("steps", &self.steps)
            .finish_non_exhaustive()
    }
}

impl<'a> Vehicle<'a> {
    /// The vehicle of `cfg` at its start on `road`; `controller` names the control source in the stats.
    pub fn new(cfg: &'a SimConfig, road: &'a Road, controller: String) -> Self {
        let vp = &cfg.vehicle;
        let dt = cfg.dt_s;
        let driver = match &cfg.driver {
            DriverKind::Human(p) => Driver::Human(HumanDriver::new(p, vp.steering_ratio, dt)),
            DriverKind::Linear(d) => Driver::Linear(DriverModel::new(vp, d)),
        };
        let (near_t, far_t) = match &cfg.driver {
            DriverKind::Human(p) => (p.near_preview_s, p.far_preview_s),
            DriverKind::Linear(_) => (vp.preview_time_s, 2.0),
        };
        Vehicle {
            cfg,
            road,
            plant: Plant::new(vp, &cfg.plant),
            steps: (cfg.duration_s / dt).round() as u64,
            driver,
            near_t,
            far_t,
            regulator: SpeedRegulator::default(),
            x: [
                cfg.start_s,
                cfg.start_offset_m,
                cfg.start_heading_rad,
                cfg.start_speed_mps,
                0.0,
                0.0,
                0.0,
                0.0,
            ],
            hints: [0; 5],
            int_cursor: RoadCursor::default(),
            stats: RunStats {
                controller,
                ..Default::default()
            },
            y_front_arm: vp.front_axle_distance_m - vp.look_ahead_m,
            la_guess: None,
            ego_lane: cfg.lanes.map(EgoLane::new),
            // An outage ramps the torque down (and the return up) as the safety stage does a fault.
            outage_ramp: TorqueRamp::new(DEFAULT_RAMP_RATE),
            k: 0,
            measured: None,
            started: std::time::Instant::now(),
        }
    }

    /// Whether every step of the run is done.
    pub fn done(&self) -> bool {
        self.k >= self.steps
    }

    /// The steps of the run.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Step `k`'s sample for the controller: `(seq = k, t, input)`.
    pub fn measure(&mut self) -> (u64, f64, LawInput) {
        let (cfg, road, vp) = (self.cfg, self.road, &self.cfg.vehicle);
        let x = &self.x;
        let t = self.k as f64 * cfg.dt_s;
        let [hint, la_hint, _, near_hint, far_hint] = &mut self.hints;
        let mut m = measure(road, vp, x, hint, la_hint, self.la_guess);
        if let Some(ego) = self.ego_lane.as_mut() {
            m.x[3] -= ego.update(x[q::E]).1;
        }
        self.la_guess = Some(m.s_look_ahead + cfg.dt_s * x[q::VX]);
        let v_x = x[q::VX];
        let s = x[q::S];
        let o_near = cfg.target_offset.at(t + self.near_t);
        let o_far = cfg.target_offset.at(t + self.far_t);
        let th_near = bearing(road, s + v_x * self.near_t, o_near, &m, near_hint);
        let th_far = bearing(road, s + v_x * self.far_t, o_far, &m, far_hint);
        let engagement = cfg.engagement.at(t);
        let t_d = match &self.driver {
            Driver::Human(h) => h.torque(),
            Driver::Linear(l) => engagement * l.torque(&Vector6::from(m.x), v_x),
        };
        let ds = cfg.driver_state.at(t);
        let input = LawInput {
            state: m.x,
            v_x,
            driver_torque: t_d,
            driver_state: ds,
            // What the lane camera reports: the mean curvature of the lane centre over the look-ahead
            // window [s, s + l_s] (dsas_control::cornering, the one definition the law and the synthesis
            // use).
            curvature: road.mean_curvature(s, s + vp.look_ahead_m),
        };
        self.measured = Some(Measured {
            t,
            s,
            v_x,
            m,
            th_near,
            th_far,
            engagement,
            t_d,
            ds,
            input,
        });
        (self.k, t, input)
    }

    /// Apply the controller's answer to the last [`Self::measure`] (an error: an outage, the torque on
    /// its ramp to 0) and integrate one step; returns the step's sample.
    ///
    /// # Panics
    /// Without a [`Self::measure`] before it.
    pub fn advance(&mut self, answer: Result<LawOutput, Unavailable>) -> Sample {
        let Measured {
            t,
            s,
            v_x,
            m,
            th_near,
            th_far,
            engagement,
            t_d,
            ds,
            input,
        } = self.measured.take().expect("measure() before advance()");
        let (cfg, road, vp, dt) = (self.cfg, self.road, &self.cfg.vehicle, self.cfg.dt_s);
        let (law, ok) = match answer {
            Ok(o) => (o, true),
            Err(e) => {
                self.stats.outage_steps += 1;
                if self.stats.first_outage.is_none() {
                    self.stats.first_outage = Some(format!("t = {t:.3} s: {}", e.0));
                }
                (Default::default(), false)
            }
        };
        if law.fault.is_some() {
            self.stats.fault_steps += 1;
        }
        let (t_c, client_ramping) = if ok {
            self.outage_ramp.follow(law.assist_torque, dt)
        } else {
            let t_c = self.outage_ramp.fall(dt);
            (t_c, t_c != 0.0)
        };
        let x = self.x;
        let wind = cfg.wind_n.at(t);
        let v_ref = cfg.speed.at(t, s);
        let drag = 0.5
            * cfg.plant.air_density
            * vp.drag_coefficient_x
            * cfg.plant.frontal_area_m2
            * v_x
            * v_x;
        let drive = self.regulator.force(v_ref, v_x, vp.mass_kg, drag, dt);
        let u = PlantInput {
            column_torque: t_c + t_d,
            wind_force: wind,
            drive_force: drive,
        };
        let (next, f) = self.plant.rk4_step(&x, &u, road, &mut self.int_cursor, dt);
        let sample = Sample {
            t,
            s,
            x: m.px,
            y: m.py,
            heading: m.heading,
            offset: x[q::E],
            v_x,
            v_ref,
            v_y: x[q::VY],
            r: x[q::R],
            psi_l: m.x[2],
            y_l: m.x[3],
            y_front: m.x[3] + self.y_front_arm * m.x[2],
            delta: x[q::DELTA],
            delta_dot: x[q::DDELTA],
            road_curvature: road.curvature(s, &mut self.hints[2]),
            curvature: input.curvature,
            wind_n: wind,
            driver_state: ds,
            engagement,
            target_offset: cfg.target_offset.at(t),
            theta_near: th_near,
            theta_far: th_far,
            driver_torque: t_d,
            assist_torque: t_c,
            u: law.u,
            u_sat: law.u_sat,
            feedforward: law.feedforward,
            beyond_curvature_bound: law.beyond_curvature_bound,
            saturated: law.saturated,
            mu: law.mu,
            theta_d: law.theta_d,
            lyapunov: law.lyapunov,
            in_invariant_set: law.in_invariant_set,
            controller_ok: ok,
            fault: match law.fault {
                Some(f) => f.code.as_str(),
                None if !ok => dsas_control::FaultCode::Outage.as_str(),
                None => "",
            },
            fault_field: law.fault.map_or("", |f| f.field),
            ramping: law.ramping || client_ramping,
            slip_front: f.slip_front,
            slip_rear: f.slip_rear,
            force_front: f.force_front,
            force_rear: f.force_rear,
            aligning_torque: f.aligning_torque,
            lateral_accel: f.lateral_accel,
        };
        self.x = next;
        if let Driver::Human(h) = &mut self.driver {
            h.update(
                &Perception {
                    theta_near: th_near,
                    theta_far: th_far,
                    road_wheel_angle: m.x[4],
                },
                engagement,
            );
        }
        self.k += 1;
        sample
    }

    /// The run's stats, with `reconnects` of the control source.
    pub fn finish(mut self, reconnects: u64) -> RunStats {
        self.stats.steps = self.steps;
        self.stats.reconnects = reconnects;
        self.stats.wall_seconds = self.started.elapsed().as_secs_f64();
        self.stats
    }
}

/// Run `cfg` on `road` with `controller`, handing every sample to `observe`.
pub fn run(
    cfg: &SimConfig,
    road: &Road,
    controller: &mut dyn Controller,
    mut observe: impl FnMut(&Sample),
) -> RunStats {
    let mut v = Vehicle::new(cfg, road, controller.describe());
    while !v.done() {
        let (k, t, input) = v.measure();
        let answer = controller.step(k, t, &input);
        observe(&v.advance(answer));
    }
    v.finish(controller.reconnects())
}
