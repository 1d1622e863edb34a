//! Problem data: vehicle (Table 1), driver model (4)-(6), driver activity (11), weighting (9) and the
//! design specification of Theorem 1 with (23)-(24).
//!
//! Field names carry their unit; serde names are the proto3 JSON names of the `dsas.v1` messages, so one
//! schema serves `dsas synth --local --json` and the gRPC `GainSet`.

use serde::{Deserialize, Serialize};

/// Vehicle parameters, Table 1 of the paper. Paper symbols in brackets.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase", default)]
pub struct VehicleParams {
    /// Total mass [M], kg.
    pub mass_kg: f64,
    /// Distance from the centre of gravity to the front axle [l_f], m.
    pub front_axle_distance_m: f64,
    /// Distance from the centre of gravity to the rear axle [l_r], m.
    pub rear_axle_distance_m: f64,
    /// Distance from the centre of gravity to the wind force's point of impact [l_w], m.
    pub wind_arm_m: f64,
    /// Look-ahead distance [l_s], m.
    pub look_ahead_m: f64,
    /// Tyre contact length [eta_t], m.
    pub tire_contact_length_m: f64,
    /// Yaw moment of inertia [I_z], kg m^2.
    pub yaw_inertia_kg_m2: f64,
    /// Steering system moment of inertia [I_s], kg m^2.
    pub steering_inertia_kg_m2: f64,
    /// Steering gear ratio [R_s], dimensionless.
    pub steering_ratio: f64,
    /// Steering system damping [B_s], N m s/rad.
    pub steering_damping_nms_per_rad: f64,
    /// Front cornering stiffness [C_f], N/rad.
    pub front_cornering_stiffness_n_per_rad: f64,
    /// Rear cornering stiffness [C_r], N/rad.
    pub rear_cornering_stiffness_n_per_rad: f64,
    /// Longitudinal aerodynamic drag coefficient [C_x] (simulator only).
    pub drag_coefficient_x: f64,
    /// Lateral aerodynamic drag coefficient [C_y] (simulator only).
    pub drag_coefficient_y: f64,
    /// Time to tangent point [tau_a], s.
    pub time_to_tangent_s: f64,
    /// Driver preview time [T_p], s.
    pub preview_time_s: f64,
}

impl Default for VehicleParams {
    /// Table 1.
    fn default() -> Self {
        Self {
            mass_kg: 1500.0,
            front_axle_distance_m: 1.0065,
            rear_axle_distance_m: 1.4625,
            wind_arm_m: 0.4,
            look_ahead_m: 5.0,
            tire_contact_length_m: 0.13,
            yaw_inertia_kg_m2: 2454.0,
            steering_inertia_kg_m2: 0.05,
            steering_ratio: 16.0,
            steering_damping_nms_per_rad: 15.0,
            front_cornering_stiffness_n_per_rad: 94270.0,
            rear_cornering_stiffness_n_per_rad: 113272.0,
            drag_coefficient_x: 0.35,
            drag_coefficient_y: 0.45,
            time_to_tangent_s: 0.5,
            preview_time_s: 0.8,
        }
    }
}

/// Driver model (4)-(6) gains and the torque normalisation of (11).
///
/// Sign convention (ERRATA): `T_d = -(K_d1 theta_near + K_d2 theta_far)` with non-negative gains, so a
/// positive lateral error gives a corrective, negative torque.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase", default)]
pub struct DriverParams {
    /// Near-point gain [K_d1], N m/rad.
    pub k_d1_nm_per_rad: f64,
    /// Far-point gain [K_d2], N m/rad.
    pub k_d2_nm_per_rad: f64,
    /// Largest torque the driver can deliver [T_d,max], N m (normalises T_d in (11)).
    pub max_torque_nm: f64,
    /// Driver activity (11) [sigma_1].
    pub sigma_1: f64,
    /// Driver activity (11) [sigma_2].
    pub sigma_2: f64,
    /// Driver activity (11) [sigma_3].
    pub sigma_3: f64,
}

impl Default for DriverParams {
    /// Figure 3 for the sigmas; gains and torque bound are ours (see README, "Numbers the paper leaves out").
    fn default() -> Self {
        Self {
            k_d1_nm_per_rad: 15.0,
            k_d2_nm_per_rad: 1.0,
            max_torque_nm: 5.0,
            sigma_1: 2.0,
            sigma_2: 3.0,
            sigma_3: 3.0,
        }
    }
}

/// Bell-shaped authority weighting (9).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase", default)]
pub struct WeightingParams {
    /// [omega_1], width.
    pub omega_1: f64,
    /// [omega_2], exponent; negative gives the U shape of Figure 2.
    pub omega_2: f64,
    /// [omega_3], centre.
    pub omega_3: f64,
    /// [mu_min], minimal assistance level.
    pub mu_min: f64,
}

impl Default for WeightingParams {
    /// Figure 2.
    fn default() -> Self {
        Self {
            omega_1: 0.38,
            omega_2: -2.0,
            omega_3: 0.5,
            mu_min: 0.25,
        }
    }
}

/// State constraints (24): symmetric bounds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase", default)]
pub struct StateConstraints {
    /// `|y_l + (l_f - l_s) psi_l| <=` this, m (lateral offset at the front axle).
    pub y_front_m: f64,
    /// `|r| <=` this, rad/s.
    pub yaw_rate_rad_s: f64,
    /// `|psi_l| <=` this, rad.
    pub heading_error_rad: f64,
    /// `|delta_dot| <=` this, rad/s.
    pub steering_rate_rad_s: f64,
}

impl Default for StateConstraints {
    /// (24).
    fn default() -> Self {
        Self {
            y_front_m: 1.75,
            yaw_rate_rad_s: 0.51,
            heading_error_rad: 0.087,
            steering_rate_rad_s: 0.1047,
        }
    }
}

/// Theorem 1 design specification, with the premise box (23).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase", default)]
pub struct DesignSpec {
    /// Premise range of v_x (23), m/s.
    pub speed_min_mps: f64,
    /// Premise range of v_x (23), m/s.
    pub speed_max_mps: f64,
    /// Premise range of mu (23).
    pub mu_lo: f64,
    /// Premise range of mu (23).
    pub mu_hi: f64,
    /// Bound of the fictive torque u [u_max], N m.
    pub u_max_nm: f64,
    /// Wind force bound f_w,max (R = 1/f^2 in (14)), N. `None`: 95 % of the largest admissible bound.
    pub wind_bound_n: Option<f64>,
    /// Disturbance level [rho] of (14) and (19).
    pub disturbance_level: f64,
    /// Largest lateral acceleration `a_max` of the curves the design covers, m/s^2: the feedforward budget
    /// is sized for `|kappa| <= kappa_max(v_x) = a_max / v_x^2` (docs/theorem1.md, "Curves"). 0: straight
    /// roads only (the problem of `dsas-theorem1/2`), the default for now; 1.25 is the design value.
    pub lateral_accel_max_mps2: f64,
    /// Bound of the lateral jerk `d a_y/dt` (a clothoid entry at constant speed: `v_x^3 dkappa/ds`), m/s^3.
    /// `None`: 47.5 % of its capacity. Ignored when `lateral_accel_max_mps2` is 0.
    pub lateral_jerk_bound_mps3: Option<f64>,
    /// Largest `|dv_x/dt|` while cornering, m/s^2: the speed-change channel is bounded by
    /// `|dv_x/dt a_y| <= longitudinal_accel_max_mps2 * lateral_accel_max_mps2`. 0 drops the channel.
    pub longitudinal_accel_max_mps2: f64,
    /// State constraints (24).
    pub constraints: StateConstraints,
    /// Decay-rate candidates [tau_1] of Property 2; the best verified gamma wins.
    pub tau_1_candidates: Vec<f64>,
    /// Margin for every LMI, in scaled coordinates (docs/theorem1.md).
    pub lmi_margin: f64,
    /// Diagonal state scaling `d` (x = diag(d) x^), one entry per state.
    pub state_scaling: [f64; 6],
    /// Authority weighting (9) used by the Step law.
    pub weighting: WeightingParams,
}

impl Default for DesignSpec {
    fn default() -> Self {
        Self {
            speed_min_mps: 9.0,
            speed_max_mps: 25.0,
            mu_lo: 0.25,
            mu_hi: 1.0,
            u_max_nm: 15.0,
            wind_bound_n: None,
            disturbance_level: 1.0,
            // Opt-in until the simulator sends the road curvature (issue 10 item 8): 1.25 is the design
            // value of docs/theorem1.md, "Curves".
            lateral_accel_max_mps2: 0.0,
            lateral_jerk_bound_mps3: None,
            longitudinal_accel_max_mps2: 0.05,
            constraints: StateConstraints::default(),
            tau_1_candidates: vec![0.3, 0.5, 0.8],
            lmi_margin: 1e-6,
            state_scaling: [0.5, 0.51, 0.087, 1.75, 0.02, 0.1047],
            weighting: WeightingParams::default(),
        }
    }
}

/// Everything a gain set is a pure function of.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "camelCase", default)]
pub struct Problem {
    /// The vehicle (Table 1).
    pub vehicle: VehicleParams,
    /// The driver model and its activity normalisation.
    pub driver: DriverParams,
    /// What Theorem 1 is asked for.
    pub design: DesignSpec,
}
