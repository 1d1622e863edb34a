//! The problem messages and the `dsas_control` problem types, both ways.
//!
//! From the wire the paper's defaults apply: an unset scalar or an absent message takes the value of
//! `Problem::default()`, an empty repeated field its default list. To the wire every field is set
//! (`wind_bound_n` only when set), so a problem survives the round trip unchanged.

use dsas_control::params::{
    DesignSpec, DriverParams, StateConstraints, VehicleParams, WeightingParams,
};
use dsas_control::{ControlError, Problem};

use crate::or_default;
use crate::v1 as pb;

/// Number of states (the length of `design.state_scaling`).
const STATES: usize = 6;

/// For a message of optional scalars and the control type with the same fields: from the message
/// (unset fields take the control type's default) and to it (every field set). One field list serves
/// both directions, and a field missing from it fails to compile.
macro_rules! optional_scalars {
    ($ty:ty, $msg:ty { $($f:ident),+ $(,)? }) => {
        impl From<&$msg> for $ty {
            fn from(m: &$msg) -> Self {
                let d = <$ty>::default();
                Self { $($f: m.$f.unwrap_or(d.$f)),+ }
            }
        }

        impl From<&$ty> for $msg {
            fn from(v: &$ty) -> Self {
                Self { $($f: Some(v.$f)),+ }
            }
        }
    };
}

optional_scalars!(
    VehicleParams,
    pb::VehicleParams {
        mass_kg,
        front_axle_distance_m,
        rear_axle_distance_m,
        wind_arm_m,
        look_ahead_m,
        tire_contact_length_m,
        yaw_inertia_kg_m2,
        steering_inertia_kg_m2,
        steering_ratio,
        steering_damping_nms_per_rad,
        front_cornering_stiffness_n_per_rad,
        rear_cornering_stiffness_n_per_rad,
        drag_coefficient_x,
        drag_coefficient_y,
        time_to_tangent_s,
        preview_time_s,
    }
);

optional_scalars!(
    DriverParams,
    pb::DriverParams {
        k_d1_nm_per_rad,
        k_d2_nm_per_rad,
        max_torque_nm,
        sigma_1,
        sigma_2,
        sigma_3,
    }
);

optional_scalars!(
    WeightingParams,
    pb::WeightingParams {
        omega_1,
        omega_2,
        omega_3,
        mu_min,
    }
);

optional_scalars!(
    StateConstraints,
    pb::StateConstraints {
        y_front_m,
        yaw_rate_rad_s,
        heading_error_rad,
        steering_rate_rad_s,
    }
);

impl TryFrom<&pb::DesignSpec> for DesignSpec {
    type Error = ControlError;

    /// Fails only on what the control type cannot hold (a state scaling that is not 6 long); the values
    /// are `dsas_control::validate`'s to judge.
    fn try_from(v: &pb::DesignSpec) -> Result<Self, ControlError> {
        let d = DesignSpec::default();
        let state_scaling = match v.state_scaling.len() {
            0 => d.state_scaling,
            STATES => std::array::from_fn(|i| v.state_scaling[i]),
            n => {
                return Err(ControlError::invalid(
                    "design.state_scaling",
                    format!("must hold {STATES} values, one per state (got {n})"),
                ))
            }
        };
        Ok(DesignSpec {
            speed_min_mps: v.speed_min_mps.unwrap_or(d.speed_min_mps),
            speed_max_mps: v.speed_max_mps.unwrap_or(d.speed_max_mps),
            mu_lo: v.mu_lo.unwrap_or(d.mu_lo),
            mu_hi: v.mu_hi.unwrap_or(d.mu_hi),
            u_max_nm: v.u_max_nm.unwrap_or(d.u_max_nm),
            wind_bound_n: v.wind_bound_n.or(d.wind_bound_n),
            disturbance_level: v.disturbance_level.unwrap_or(d.disturbance_level),
            constraints: or_default(v.constraints.as_ref()),
            tau_1_candidates: if v.tau_1_candidates.is_empty() {
                d.tau_1_candidates
            } else {
                v.tau_1_candidates.clone()
            },
            lmi_margin: v.lmi_margin.unwrap_or(d.lmi_margin),
            state_scaling,
            weighting: or_default(v.weighting.as_ref()),
            lateral_accel_max_mps2: v.lateral_accel_max_mps2.unwrap_or(d.lateral_accel_max_mps2),
            lateral_jerk_bound_mps3: v.lateral_jerk_bound_mps3.or(d.lateral_jerk_bound_mps3),
            longitudinal_accel_max_mps2: v
                .longitudinal_accel_max_mps2
                .unwrap_or(d.longitudinal_accel_max_mps2),
        })
    }
}

impl From<&DesignSpec> for pb::DesignSpec {
    fn from(s: &DesignSpec) -> Self {
        pb::DesignSpec {
            speed_min_mps: Some(s.speed_min_mps),
            speed_max_mps: Some(s.speed_max_mps),
            mu_lo: Some(s.mu_lo),
            mu_hi: Some(s.mu_hi),
            u_max_nm: Some(s.u_max_nm),
            wind_bound_n: s.wind_bound_n,
            disturbance_level: Some(s.disturbance_level),
            constraints: Some((&s.constraints).into()),
            tau_1_candidates: s.tau_1_candidates.clone(),
            lmi_margin: Some(s.lmi_margin),
            state_scaling: s.state_scaling.to_vec(),
            weighting: Some((&s.weighting).into()),
            lateral_accel_max_mps2: Some(s.lateral_accel_max_mps2),
            lateral_jerk_bound_mps3: s.lateral_jerk_bound_mps3,
            longitudinal_accel_max_mps2: Some(s.longitudinal_accel_max_mps2),
        }
    }
}

fn problem_from_parts(
    vehicle: Option<&pb::VehicleParams>,
    driver: Option<&pb::DriverParams>,
    design: Option<&pb::DesignSpec>,
) -> Result<Problem, ControlError> {
    Ok(Problem {
        vehicle: or_default(vehicle),
        driver: or_default(driver),
        design: design
            .map(DesignSpec::try_from)
            .transpose()?
            .unwrap_or_default(),
    })
}

impl TryFrom<&pb::SynthesizeRequest> for Problem {
    type Error = ControlError;

    /// The fully defaulted problem of a request (see [`DesignSpec`]'s conversion for the one failure).
    fn try_from(r: &pb::SynthesizeRequest) -> Result<Self, ControlError> {
        problem_from_parts(r.vehicle.as_ref(), r.driver.as_ref(), r.design.as_ref())
    }
}

impl TryFrom<&pb::Problem> for Problem {
    type Error = ControlError;

    /// The fully defaulted problem of a `dsas.v1.Problem`.
    fn try_from(p: &pb::Problem) -> Result<Self, ControlError> {
        problem_from_parts(p.vehicle.as_ref(), p.driver.as_ref(), p.design.as_ref())
    }
}

impl From<&Problem> for pb::Problem {
    /// Every field set (`wind_bound_n` only when set).
    fn from(p: &Problem) -> Self {
        pb::Problem {
            vehicle: Some((&p.vehicle).into()),
            driver: Some((&p.driver).into()),
            design: Some((&p.design).into()),
        }
    }
}

impl From<&Problem> for pb::SynthesizeRequest {
    /// The request that synthesises `p`.
    fn from(p: &Problem) -> Self {
        let pb::Problem {
            vehicle,
            driver,
            design,
        } = p.into();
        pb::SynthesizeRequest {
            vehicle,
            driver,
            design,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_request_is_the_default_problem() {
        let p = Problem::try_from(&pb::SynthesizeRequest::default()).unwrap();
        assert_eq!(p, Problem::default());
        // Empty sub-messages are defaults too.
        let r = pb::SynthesizeRequest {
            vehicle: Some(Default::default()),
            driver: Some(Default::default()),
            design: Some(pb::DesignSpec {
                constraints: Some(Default::default()),
                weighting: Some(Default::default()),
                ..Default::default()
            }),
        };
        assert_eq!(Problem::try_from(&r).unwrap(), Problem::default());
    }

    #[test]
    fn problem_round_trips_and_set_fields_win() {
        let mut p = Problem::default();
        p.vehicle.mass_kg = 1600.0;
        p.driver.sigma_2 = 2.5;
        p.design.wind_bound_n = Some(120.0);
        p.design.tau_1_candidates = vec![0.5];
        p.design.state_scaling[3] = 2.0;
        p.design.weighting.omega_3 = 0.4;
        p.design.constraints.y_front_m = 1.5;
        let r = pb::SynthesizeRequest::from(&p);
        assert_eq!(Problem::try_from(&r).unwrap(), p);
        assert_eq!(Problem::try_from(&pb::Problem::from(&p)).unwrap(), p);
        // Unset wind bound stays unset.
        let d = pb::Problem::from(&Problem::default());
        assert_eq!(d.design.unwrap().wind_bound_n, None);
    }

    #[test]
    fn bad_state_scaling_length_names_the_field() {
        let r = pb::SynthesizeRequest {
            design: Some(pb::DesignSpec {
                state_scaling: vec![1.0; 5],
                ..Default::default()
            }),
            ..Default::default()
        };
        let e = Problem::try_from(&r).unwrap_err().to_string();
        assert!(
            e.starts_with("design.state_scaling must hold 6 values"),
            "{e}"
        );
    }
}
