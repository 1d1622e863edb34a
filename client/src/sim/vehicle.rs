//! The plant: a nonlinear single-track ("bicycle") vehicle with magic-formula tyres, the steering column of
//! eq. (1) with the self-aligning torque of the front tyre, a lateral wind force acting `l_w` ahead of the
//! centre of gravity, aerodynamic drag and a longitudinal drive force, in road-relative (Frenet)
//! coordinates.
//!
//! State `q = [s, e, psi_l, v_x, v_y, r, delta, delta_dot]`: station of the centre of gravity along the
//! reference line (m), its signed lateral offset (m, > 0 left), heading relative to the road tangent (rad),
//! body-frame velocities (m/s), yaw rate (rad/s), road-wheel angle and its rate (rad, rad/s).
//!
//! ```text
//! alpha_f = delta - atan((v_y + l_f r) / v_x),   alpha_r = -atan((v_y - l_r r) / v_x)
//! M (dv_x - r v_y) = F_x - F_yf sin(delta) - F_drag
//! M (dv_y + r v_x) = F_yf cos(delta) + F_yr + F_w + F_aero,y
//! I_z dr          = l_f F_yf cos(delta) - l_r F_yr + l_w F_w
//! dd(delta)       = (T_c + T_d) / (I_s R_s) - (B_s / I_s) d(delta) - eta_t F_yf / (I_s R_s^2)
//!                   (the column of (1), referred to the road wheel)
//! ds = (v_x cos psi_l - v_y sin psi_l) / (1 - k(s) e),  de = v_x sin psi_l + v_y cos psi_l,
//! dpsi_l = r - k(s) ds
//! ```
//! At zero slip with `F_y ~ C alpha` this is exactly (1)-(3) (tested below): the self-aligning term
//! `-eta_t F_yf / (I_s R_s^2)` gives `T_s1..T_s3`, the damping `T_s4`, the wind `e_1, e_2`.

use dsas_control::params::VehicleParams;
use serde::{Deserialize, Serialize};

use super::fastmath;
use super::road::{Road, RoadCursor};
use super::tyre::{MagicFormula, TyreShape};

/// Indices into the plant state.
pub mod q {
    pub const S: usize = 0;
    pub const E: usize = 1;
    pub const PSI: usize = 2;
    pub const VX: usize = 3;
    pub const VY: usize = 4;
    pub const R: usize = 5;
    pub const DELTA: usize = 6;
    pub const DDELTA: usize = 7;
}

pub type PlantState = [f64; 8];

/// Simulator-only data not in Table 1 (documented choices).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase", default)]
pub struct PlantExtras {
    pub tyre: TyreShape,
    /// m/s^2.
    pub gravity: f64,
    /// kg/m^3.
    pub air_density: f64,
    /// Frontal area for the `C_x` drag, m^2.
    pub frontal_area_m2: f64,
    /// Side area for the `C_y` lateral drag, m^2.
    pub side_area_m2: f64,
    /// Road-wheel angle stop, rad (the rack end).
    pub max_road_wheel_angle_rad: f64,
}

impl Default for PlantExtras {
    fn default() -> Self {
        Self {
            tyre: TyreShape::default(),
            gravity: 9.81,
            air_density: 1.2,
            frontal_area_m2: 2.2,
            side_area_m2: 4.0,
            max_road_wheel_angle_rad: 0.6,
        }
    }
}

/// Inputs held constant over one integration step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantInput {
    /// `T_c + T_d` at the steering column, N m.
    pub column_torque: f64,
    /// Lateral wind force `f_w`, N (> 0 pushes left).
    pub wind_force: f64,
    /// Longitudinal drive (or brake) force, N.
    pub drive_force: f64,
}

/// Forces at one state, for the trace.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantForces {
    pub slip_front: f64,
    pub slip_rear: f64,
    pub force_front: f64,
    pub force_rear: f64,
    /// Self-aligning torque seen at the column, N m.
    pub aligning_torque: f64,
    /// Lateral acceleration `dv_y + r v_x`, m/s^2.
    pub lateral_accel: f64,
}

#[derive(Debug, Clone)]
pub struct Plant {
    pub params: VehicleParams,
    pub extras: PlantExtras,
    front: MagicFormula,
    rear: MagicFormula,
    inv_m: f64,
    inv_iz: f64,
    col_in: f64,
    col_damp: f64,
    col_align: f64,
    drag_x: f64,
    drag_y: f64,
    /// `eta_t / R_s`: self-aligning torque at the column per newton of front lateral force.
    align_arm: f64,
}

impl Plant {
    pub fn new(params: &VehicleParams, extras: &PlantExtras) -> Self {
        let p = params;
        let wheelbase = p.front_axle_distance_m + p.rear_axle_distance_m;
        let weight = p.mass_kg * extras.gravity;
        let fz_front = weight * p.rear_axle_distance_m / wheelbase;
        let fz_rear = weight * p.front_axle_distance_m / wheelbase;
        let (is, rs) = (p.steering_inertia_kg_m2, p.steering_ratio);
        Self {
            params: *p,
            extras: *extras,
            front: MagicFormula::from_stiffness(
                p.front_cornering_stiffness_n_per_rad,
                fz_front,
                &extras.tyre,
            ),
            rear: MagicFormula::from_stiffness(
                p.rear_cornering_stiffness_n_per_rad,
                fz_rear,
                &extras.tyre,
            ),
            inv_m: 1.0 / p.mass_kg,
            inv_iz: 1.0 / p.yaw_inertia_kg_m2,
            col_in: 1.0 / (is * rs),
            col_damp: p.steering_damping_nms_per_rad / is,
            col_align: p.tire_contact_length_m / (is * rs * rs),
            drag_x: 0.5 * extras.air_density * p.drag_coefficient_x * extras.frontal_area_m2,
            drag_y: 0.5 * extras.air_density * p.drag_coefficient_y * extras.side_area_m2,
            align_arm: p.tire_contact_length_m / rs,
        }
    }

    /// The front and rear characteristics.
    pub fn tyres(&self) -> (&MagicFormula, &MagicFormula) {
        (&self.front, &self.rear)
    }

    #[inline]
    fn slips(&self, x: &PlantState) -> (f64, f64) {
        let p = &self.params;
        let inv_vx = 1.0 / x[q::VX];
        let af =
            x[q::DELTA] - fastmath::atan((x[q::VY] + p.front_axle_distance_m * x[q::R]) * inv_vx);
        let ar = -fastmath::atan((x[q::VY] - p.rear_axle_distance_m * x[q::R]) * inv_vx);
        (af, ar)
    }

    /// The forces at `x` (for the trace).
    pub fn forces(&self, x: &PlantState, u: &PlantInput) -> PlantForces {
        self.derivative_and_forces(x, u, 0.0).1
    }

    /// `dq/dt` with the road curvature `kappa` at the current station.
    #[inline(always)]
    pub fn derivative(&self, x: &PlantState, u: &PlantInput, kappa: f64) -> PlantState {
        self.derivative_and_forces(x, u, kappa).0
    }

    // Always inlined: `rk4_step` then evaluates its four stages without calls, keeping the state in
    // registers, and drops the forces of stages 2-4.
    #[inline(always)]
    fn derivative_and_forces(
        &self,
        x: &PlantState,
        u: &PlantInput,
        kappa: f64,
    ) -> (PlantState, PlantForces) {
        let p = &self.params;
        let (lf, lr) = (p.front_axle_distance_m, p.rear_axle_distance_m);
        let (vx, vy, r) = (x[q::VX], x[q::VY], x[q::R]);
        let (af, ar) = self.slips(x);
        let ff = self.front.force(af);
        let fr = self.rear.force(ar);
        let (sd, cd) = fastmath::sin_cos(x[q::DELTA]);
        let (sp, cp) = fastmath::sin_cos(x[q::PSI]);
        let ffy = ff * cd;
        let dvx = r * vy + (u.drive_force - ff * sd - self.drag_x * vx * vx) * self.inv_m;
        let lat = (ffy + fr + u.wind_force - self.drag_y * vy * vy.abs()) * self.inv_m;
        let dvy = -r * vx + lat;
        let dr = (lf * ffy - lr * fr + p.wind_arm_m * u.wind_force) * self.inv_iz;
        let ddd =
            u.column_torque * self.col_in - self.col_damp * x[q::DDELTA] - self.col_align * ff;
        // Station rate; on a straight (kappa = 0) the divisor is exactly 1: skip the division, which is on
        // the critical path of every stage (the result is the same to the bit).
        let ds_num = vx * cp - vy * sp;
        let ds = if kappa == 0.0 {
            ds_num
        } else {
            ds_num / (1.0 - kappa * x[q::E])
        };
        (
            [
                ds,
                vx * sp + vy * cp,
                r - kappa * ds,
                dvx,
                dvy,
                dr,
                x[q::DDELTA],
                ddd,
            ],
            PlantForces {
                slip_front: af,
                slip_rear: ar,
                force_front: ff,
                force_rear: fr,
                aligning_torque: self.align_arm * ff,
                lateral_accel: lat,
            },
        )
    }

    /// One classical Runge-Kutta step of length `dt` with the inputs held (zero-order hold); the road
    /// curvature is looked up at each stage's station (through `cursor`, which remembers the interval of
    /// constant curvature it was in). Also returns the forces at the start of the step.
    #[inline]
    pub fn rk4_step(
        &self,
        x: &PlantState,
        u: &PlantInput,
        road: &Road,
        cursor: &mut RoadCursor,
        dt: f64,
    ) -> (PlantState, PlantForces) {
        #[inline(always)]
        fn add(a: &PlantState, b: &PlantState, h: f64) -> PlantState {
            std::array::from_fn(|i| a[i] + h * b[i])
        }
        // A function, not a closure: closures are not always inlined, and a call between the stages would
        // spill the whole state.
        #[inline(always)]
        fn f(
            plant: &Plant,
            y: &PlantState,
            u: &PlantInput,
            road: &Road,
            cursor: &mut RoadCursor,
        ) -> PlantState {
            let k = road.kinematic_curvature_at(y[q::S], cursor);
            plant.derivative(y, u, k)
        }
        let (k1, forces) =
            self.derivative_and_forces(x, u, road.kinematic_curvature_at(x[q::S], cursor));
        let k2 = f(self, &add(x, &k1, 0.5 * dt), u, road, cursor);
        let k3 = f(self, &add(x, &k2, 0.5 * dt), u, road, cursor);
        let k4 = f(self, &add(x, &k3, dt), u, road, cursor);
        let mut out: PlantState =
            std::array::from_fn(|i| x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
        // Rack end stop: clamp the angle and kill the rate pushing into the stop.
        let lim = self.extras.max_road_wheel_angle_rad;
        if out[q::DELTA].abs() > lim {
            out[q::DELTA] = out[q::DELTA].clamp(-lim, lim);
            if out[q::DDELTA] * out[q::DELTA] > 0.0 {
                out[q::DDELTA] = 0.0;
            }
        }
        (out, forces)
    }
}

/// What the lane camera and the vehicle sensors report: the state `x` of (1) and the vehicle pose.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LaneMeasurement {
    /// `[v_y, r, psi_l, y_l, delta, delta_dot]`.
    pub x: [f64; 6],
    /// Global position of the centre of gravity, m, and heading, rad.
    pub px: f64,
    pub py: f64,
    pub heading: f64,
    /// Unit vector of the heading.
    pub hx: f64,
    pub hy: f64,
    /// Station of the look-ahead point's projection.
    pub s_look_ahead: f64,
}

/// `psi_l` is the heading relative to the road tangent at the centre of gravity's station; `y_l` is the
/// signed distance from the reference line (plus `lane_offset`, > 0 left) of the point `l_s` ahead of the
/// centre of gravity along the vehicle axis, found by projecting that point onto the road.
#[inline]
pub fn measure(
    road: &Road,
    params: &VehicleParams,
    x: &PlantState,
    hint: &mut usize,
    la_hint: &mut usize,
    la_guess: Option<f64>,
) -> LaneMeasurement {
    let p = road.point(x[q::S], hint);
    let (e, psi) = (x[q::E], x[q::PSI]);
    let (px, py) = (p.x - e * p.ty, p.y + e * p.tx);
    let (sp, cp) = fastmath::sin_cos(psi);
    let (hx, hy) = (p.tx * cp - p.ty * sp, p.ty * cp + p.tx * sp);
    let ls = params.look_ahead_m;
    let (lx, ly) = (px + ls * hx, py + ls * hy);
    let (s_la, y_l) = road.project(lx, ly, la_guess.unwrap_or(x[q::S] + ls * cp), la_hint);
    LaneMeasurement {
        x: [x[q::VY], x[q::R], psi, y_l, x[q::DELTA], x[q::DDELTA]],
        px,
        py,
        heading: p.heading + psi,
        hx,
        hy,
        s_look_ahead: s_la,
    }
}

/// The lanes beside the driven one, for the camera's lane association: the driven line is the centre of
/// lane 0; lanes `1..=left` lie to its left and `-right..=-1` to its right, each `width_m` wide.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LaneLayout {
    pub width_m: f64,
    pub left: u32,
    pub right: u32,
}

/// Hysteresis of the lane association, m: the ego lane changes once the centre of gravity is this far
/// past the marking, so that a car on the marking does not flip between the two lanes.
pub const LANE_ASSOCIATION_HYSTERESIS_M: f64 = 0.2;

/// The ego lane, as a lane camera associates it: the lane whose markings the centre of gravity is
/// between. A camera measures `psi_l` and `y_l` relative to that lane, so after a lane change the
/// assistance keeps the new lane rather than pulling back to the old one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EgoLane {
    layout: LaneLayout,
    lane: i64,
}

impl EgoLane {
    pub fn new(layout: LaneLayout) -> Self {
        Self { layout, lane: 0 }
    }

    /// The ego lane for the centre of gravity's offset `e` (m, > 0 left of the driven line), and the
    /// offset of its centre, m.
    pub fn update(&mut self, e: f64) -> (i64, f64) {
        let w = self.layout.width_m;
        let h = LANE_ASSOCIATION_HYSTERESIS_M;
        let (lo, hi) = (-i64::from(self.layout.right), i64::from(self.layout.left));
        while self.lane < hi && e > (self.lane as f64 + 0.5) * w + h {
            self.lane += 1;
        }
        while self.lane > lo && e < (self.lane as f64 - 0.5) * w - h {
            self.lane -= 1;
        }
        (self.lane, self.lane as f64 * w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::road::Segment;
    use nalgebra::{Matrix6, Vector6};

    /// `x = [v_y, r, psi_l, y_l, delta, delta_dot]` to a plant state on a straight road at speed `v_x`
    /// (`y_l = e + l_s sin psi_l` there).
    fn plant_state(x: &Vector6<f64>, vx: f64, ls: f64) -> PlantState {
        [
            100.0,
            x[3] - ls * x[2].sin(),
            x[2],
            vx,
            x[0],
            x[1],
            x[4],
            x[5],
        ]
    }

    /// `dx/dt` of the lane state, through the plant and the measurement map.
    fn lane_rate(
        plant: &Plant,
        road: &Road,
        x: &Vector6<f64>,
        vx: f64,
        u: &PlantInput,
    ) -> Vector6<f64> {
        let ls = plant.params.look_ahead_m;
        let st = plant_state(x, vx, ls);
        let d = plant.derivative(&st, u, 0.0);
        // y_l = e + l_s sin(psi_l) on a straight road: its rate by the chain rule.
        let dyl = d[q::E] + ls * st[q::PSI].cos() * d[q::PSI];
        // cross-check the map against the geometric measurement
        let m = measure(road, &plant.params, &st, &mut 0, &mut 0, None);
        assert!((m.x[3] - x[3]).abs() < 1e-9, "{} vs {}", m.x[3], x[3]);
        Vector6::new(d[q::VY], d[q::R], d[q::PSI], dyl, d[q::DELTA], d[q::DDELTA])
    }

    #[test]
    fn linearisation_at_zero_slip_is_the_paper_model() {
        let p = VehicleParams::default();
        let plant = Plant::new(&p, &PlantExtras::default());
        let road = Road::from_segments(
            "straight",
            (0.0, 0.0, 0.0),
            &[Segment::Straight { length: 1000.0 }],
            0.5,
        )
        .unwrap();
        for vx in [9.0, 15.0, 25.0] {
            let zero = Vector6::zeros();
            // Drag is balanced by the drive force so that the equilibrium is exact.
            let u0 = PlantInput {
                drive_force: plant.drag_x * vx * vx,
                ..Default::default()
            };
            let f0 = lane_rate(&plant, &road, &zero, vx, &u0);
            assert!(f0.abs().max() < 1e-12);
            let scale = [0.5, 0.51, 0.087, 1.75, 0.02, 0.1047];
            let mut jac = Matrix6::zeros();
            for j in 0..6 {
                let h = 1e-6 * scale[j];
                let mut xp = zero;
                xp[j] = h;
                let mut xm = zero;
                xm[j] = -h;
                let col = (lane_rate(&plant, &road, &xp, vx, &u0)
                    - lane_rate(&plant, &road, &xm, vx, &u0))
                    / (2.0 * h);
                jac.set_column(j, &col);
            }
            let a = dsas_control::vehicle::a_matrix(&p, vx);
            for i in 0..6 {
                for j in 0..6 {
                    let tol = 1e-6 * a[(i, j)].abs().max(1.0);
                    assert!(
                        (jac[(i, j)] - a[(i, j)]).abs() < tol,
                        "v_x = {vx}: A[{i}][{j}] = {} but the plant gives {}",
                        a[(i, j)],
                        jac[(i, j)]
                    );
                }
            }
            // B (column torque) and B_w (wind force).
            let h = 1e-3;
            let mut ut = u0;
            ut.column_torque = h;
            let b = (lane_rate(&plant, &road, &zero, vx, &ut) - f0) / h;
            assert!(
                (b - dsas_control::vehicle::b_vector(&p)).abs().max() < 1e-9,
                "{b}"
            );
            let mut uw = u0;
            uw.wind_force = h;
            let bw = (lane_rate(&plant, &road, &zero, vx, &uw) - f0) / h;
            assert!(
                (bw - dsas_control::vehicle::b_w_vector(&p)).abs().max() < 1e-12,
                "{bw}"
            );
        }
    }

    #[test]
    fn steady_circle_matches_the_bicycle_kinematics() {
        // Hold a constant steering angle at 15 m/s on a huge straight road: the car settles on a circle with
        // r = v_x * kappa and the understeer gradient of the linear model at small lateral acceleration.
        let p = VehicleParams::default();
        let plant = Plant::new(&p, &PlantExtras::default());
        let road = Road::from_segments(
            "s",
            (0.0, 0.0, 0.0),
            &[Segment::Straight { length: 5000.0 }],
            0.5,
        )
        .unwrap();
        let vx = 15.0;
        let delta = 0.01;
        let mut x: PlantState = [0.0, 0.0, 0.0, vx, 0.0, 0.0, delta, 0.0];
        let mut cursor = RoadCursor::default();
        for _ in 0..20000 {
            // Steering locked: integrate without the column.
            x[q::DELTA] = delta;
            x[q::DDELTA] = 0.0;
            let u = PlantInput {
                drive_force: plant.drag_x * vx * vx,
                ..Default::default()
            };
            x = plant.rk4_step(&x, &u, &road, &mut cursor, 1e-3).0;
            x[q::VX] = vx;
        }
        let wheelbase = p.front_axle_distance_m + p.rear_axle_distance_m;
        let k_us = p.mass_kg / wheelbase
            * (p.rear_axle_distance_m / p.front_cornering_stiffness_n_per_rad
                - p.front_axle_distance_m / p.rear_cornering_stiffness_n_per_rad);
        let r_lin = vx * delta / (wheelbase + k_us * vx * vx);
        assert!(
            (x[q::R] / r_lin - 1.0).abs() < 5e-3,
            "{} vs {}",
            x[q::R],
            r_lin
        );
    }

    #[test]
    fn the_ego_lane_changes_past_the_marking_with_hysteresis() {
        let mut ego = EgoLane::new(LaneLayout {
            width_m: 3.5,
            left: 1,
            right: 0,
        });
        assert_eq!(ego.update(1.9), (0, 0.0), "on the marking: still lane 0");
        assert_eq!(ego.update(1.96), (1, 3.5), "0.21 m past it: lane 1");
        assert_eq!(
            ego.update(1.6),
            (1, 3.5),
            "back on the marking: still lane 1"
        );
        assert_eq!(ego.update(1.5), (0, 0.0));
        assert_eq!(ego.update(9.0), (1, 3.5), "no lane beyond the layout");
        assert_eq!(ego.update(-9.0), (0, 0.0));
    }
}
