//! Conversions between the `dsas.v1` messages and the `dsas_control` types, both ways.
//!
//! The request side applies the paper's defaults: an absent message or scalar takes the value of
//! `Problem::default()`, an empty repeated field its default list. The gain-set side is field for field
//! (the proto3 JSON names equal the serde names; see the schema test below).

use dsas_control::gainset::{
    CertificateData, Matrix, PremiseRanges, SolverStats, TauTrial, Vertex,
};
use dsas_control::params::{
    DesignSpec, DriverParams, StateConstraints, VehicleParams, WeightingParams,
};
use dsas_control::verify::Verification;
use dsas_control::{ControlError, GainSet, Problem};
use dsas_proto::v1 as pb;

/// Number of rules (vertices) of the T-S model, and of states.
const RULES: usize = 8;
const STATES: usize = 6;

// ---------------------------------------------------------------------------------------------
// Problem: request -> control (with defaults) and control -> proto (every field set).
// ---------------------------------------------------------------------------------------------

/// The fully defaulted problem of a `SynthesizeRequest`. Fails only on a structural error the control
/// types cannot even hold (a state scaling that is not 6 long); everything else is left to
/// `dsas_control::validate`.
pub fn problem_from_request(r: &pb::SynthesizeRequest) -> Result<Problem, ControlError> {
    problem_from_parts(r.vehicle.as_ref(), r.driver.as_ref(), r.design.as_ref())
}

/// The fully defaulted problem of a `dsas.v1.Problem`.
pub fn problem_from_pb(p: &pb::Problem) -> Result<Problem, ControlError> {
    problem_from_parts(p.vehicle.as_ref(), p.driver.as_ref(), p.design.as_ref())
}

fn problem_from_parts(
    vehicle: Option<&pb::VehicleParams>,
    driver: Option<&pb::DriverParams>,
    design: Option<&pb::DesignSpec>,
) -> Result<Problem, ControlError> {
    Ok(Problem {
        vehicle: vehicle_from_pb(vehicle),
        driver: driver_from_pb(driver),
        design: design_from_pb(design)?,
    })
}

fn vehicle_from_pb(v: Option<&pb::VehicleParams>) -> VehicleParams {
    let d = VehicleParams::default();
    let Some(v) = v else { return d };
    VehicleParams {
        mass_kg: v.mass_kg.unwrap_or(d.mass_kg),
        front_axle_distance_m: v.front_axle_distance_m.unwrap_or(d.front_axle_distance_m),
        rear_axle_distance_m: v.rear_axle_distance_m.unwrap_or(d.rear_axle_distance_m),
        wind_arm_m: v.wind_arm_m.unwrap_or(d.wind_arm_m),
        look_ahead_m: v.look_ahead_m.unwrap_or(d.look_ahead_m),
        tire_contact_length_m: v.tire_contact_length_m.unwrap_or(d.tire_contact_length_m),
        yaw_inertia_kg_m2: v.yaw_inertia_kg_m2.unwrap_or(d.yaw_inertia_kg_m2),
        steering_inertia_kg_m2: v.steering_inertia_kg_m2.unwrap_or(d.steering_inertia_kg_m2),
        steering_ratio: v.steering_ratio.unwrap_or(d.steering_ratio),
        steering_damping_nms_per_rad: v
            .steering_damping_nms_per_rad
            .unwrap_or(d.steering_damping_nms_per_rad),
        front_cornering_stiffness_n_per_rad: v
            .front_cornering_stiffness_n_per_rad
            .unwrap_or(d.front_cornering_stiffness_n_per_rad),
        rear_cornering_stiffness_n_per_rad: v
            .rear_cornering_stiffness_n_per_rad
            .unwrap_or(d.rear_cornering_stiffness_n_per_rad),
        drag_coefficient_x: v.drag_coefficient_x.unwrap_or(d.drag_coefficient_x),
        drag_coefficient_y: v.drag_coefficient_y.unwrap_or(d.drag_coefficient_y),
        time_to_tangent_s: v.time_to_tangent_s.unwrap_or(d.time_to_tangent_s),
        preview_time_s: v.preview_time_s.unwrap_or(d.preview_time_s),
    }
}

fn driver_from_pb(v: Option<&pb::DriverParams>) -> DriverParams {
    let d = DriverParams::default();
    let Some(v) = v else { return d };
    DriverParams {
        k_d1_nm_per_rad: v.k_d1_nm_per_rad.unwrap_or(d.k_d1_nm_per_rad),
        k_d2_nm_per_rad: v.k_d2_nm_per_rad.unwrap_or(d.k_d2_nm_per_rad),
        max_torque_nm: v.max_torque_nm.unwrap_or(d.max_torque_nm),
        sigma_1: v.sigma_1.unwrap_or(d.sigma_1),
        sigma_2: v.sigma_2.unwrap_or(d.sigma_2),
        sigma_3: v.sigma_3.unwrap_or(d.sigma_3),
    }
}

fn weighting_from_pb(v: Option<&pb::WeightingParams>) -> WeightingParams {
    let d = WeightingParams::default();
    let Some(v) = v else { return d };
    WeightingParams {
        omega_1: v.omega_1.unwrap_or(d.omega_1),
        omega_2: v.omega_2.unwrap_or(d.omega_2),
        omega_3: v.omega_3.unwrap_or(d.omega_3),
        mu_min: v.mu_min.unwrap_or(d.mu_min),
    }
}

fn constraints_from_pb(v: Option<&pb::StateConstraints>) -> StateConstraints {
    let d = StateConstraints::default();
    let Some(v) = v else { return d };
    StateConstraints {
        y_front_m: v.y_front_m.unwrap_or(d.y_front_m),
        yaw_rate_rad_s: v.yaw_rate_rad_s.unwrap_or(d.yaw_rate_rad_s),
        heading_error_rad: v.heading_error_rad.unwrap_or(d.heading_error_rad),
        steering_rate_rad_s: v.steering_rate_rad_s.unwrap_or(d.steering_rate_rad_s),
    }
}

fn design_from_pb(v: Option<&pb::DesignSpec>) -> Result<DesignSpec, ControlError> {
    let d = DesignSpec::default();
    let Some(v) = v else { return Ok(d) };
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
        constraints: constraints_from_pb(v.constraints.as_ref()),
        tau_1_candidates: if v.tau_1_candidates.is_empty() {
            d.tau_1_candidates
        } else {
            v.tau_1_candidates.clone()
        },
        lmi_margin: v.lmi_margin.unwrap_or(d.lmi_margin),
        state_scaling,
        weighting: weighting_from_pb(v.weighting.as_ref()),
    })
}

/// A control problem as a `dsas.v1.Problem` with every field set (`wind_bound_n` only when set).
pub fn problem_to_pb(p: &Problem) -> pb::Problem {
    let v = &p.vehicle;
    let d = &p.driver;
    let s = &p.design;
    let c = &s.constraints;
    let w = &s.weighting;
    pb::Problem {
        vehicle: Some(pb::VehicleParams {
            mass_kg: Some(v.mass_kg),
            front_axle_distance_m: Some(v.front_axle_distance_m),
            rear_axle_distance_m: Some(v.rear_axle_distance_m),
            wind_arm_m: Some(v.wind_arm_m),
            look_ahead_m: Some(v.look_ahead_m),
            tire_contact_length_m: Some(v.tire_contact_length_m),
            yaw_inertia_kg_m2: Some(v.yaw_inertia_kg_m2),
            steering_inertia_kg_m2: Some(v.steering_inertia_kg_m2),
            steering_ratio: Some(v.steering_ratio),
            steering_damping_nms_per_rad: Some(v.steering_damping_nms_per_rad),
            front_cornering_stiffness_n_per_rad: Some(v.front_cornering_stiffness_n_per_rad),
            rear_cornering_stiffness_n_per_rad: Some(v.rear_cornering_stiffness_n_per_rad),
            drag_coefficient_x: Some(v.drag_coefficient_x),
            drag_coefficient_y: Some(v.drag_coefficient_y),
            time_to_tangent_s: Some(v.time_to_tangent_s),
            preview_time_s: Some(v.preview_time_s),
        }),
        driver: Some(pb::DriverParams {
            k_d1_nm_per_rad: Some(d.k_d1_nm_per_rad),
            k_d2_nm_per_rad: Some(d.k_d2_nm_per_rad),
            max_torque_nm: Some(d.max_torque_nm),
            sigma_1: Some(d.sigma_1),
            sigma_2: Some(d.sigma_2),
            sigma_3: Some(d.sigma_3),
        }),
        design: Some(pb::DesignSpec {
            speed_min_mps: Some(s.speed_min_mps),
            speed_max_mps: Some(s.speed_max_mps),
            mu_lo: Some(s.mu_lo),
            mu_hi: Some(s.mu_hi),
            u_max_nm: Some(s.u_max_nm),
            wind_bound_n: s.wind_bound_n,
            disturbance_level: Some(s.disturbance_level),
            constraints: Some(pb::StateConstraints {
                y_front_m: Some(c.y_front_m),
                yaw_rate_rad_s: Some(c.yaw_rate_rad_s),
                heading_error_rad: Some(c.heading_error_rad),
                steering_rate_rad_s: Some(c.steering_rate_rad_s),
            }),
            tau_1_candidates: s.tau_1_candidates.clone(),
            lmi_margin: Some(s.lmi_margin),
            state_scaling: s.state_scaling.to_vec(),
            weighting: Some(pb::WeightingParams {
                omega_1: Some(w.omega_1),
                omega_2: Some(w.omega_2),
                omega_3: Some(w.omega_3),
                mu_min: Some(w.mu_min),
            }),
        }),
    }
}

/// A problem as the request that synthesises it.
pub fn problem_to_request(p: &Problem) -> pb::SynthesizeRequest {
    let pb::Problem {
        vehicle,
        driver,
        design,
    } = problem_to_pb(p);
    pb::SynthesizeRequest {
        vehicle,
        driver,
        design,
    }
}

// ---------------------------------------------------------------------------------------------
// Gain set: control <-> proto.
// ---------------------------------------------------------------------------------------------

/// Why a `dsas.v1.GainSet` is not a usable control gain set.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GainSetDecodeError {
    #[error("{0} is missing")]
    Missing(&'static str),
    #[error("{field} is {rows}x{cols} with {len} entries, expected {want_rows}x{want_cols}")]
    Shape {
        field: &'static str,
        rows: u32,
        cols: u32,
        len: usize,
        want_rows: usize,
        want_cols: usize,
    },
    #[error("{0}")]
    Problem(String),
}

fn matrix_to_pb(m: &Matrix) -> pb::Matrix {
    pb::Matrix {
        rows: m.rows,
        cols: m.cols,
        data: m.data.clone(),
    }
}

fn matrix_from_pb(m: Option<&pb::Matrix>) -> Matrix {
    m.map(|m| Matrix {
        rows: m.rows,
        cols: m.cols,
        data: m.data.clone(),
    })
    .unwrap_or_default()
}

fn shaped(
    field: &'static str,
    m: Option<&pb::Matrix>,
    want_rows: usize,
    want_cols: usize,
) -> Result<Matrix, GainSetDecodeError> {
    let m = m.ok_or(GainSetDecodeError::Missing(field))?;
    if m.rows as usize != want_rows
        || m.cols as usize != want_cols
        || m.data.len() != want_rows * want_cols
    {
        return Err(GainSetDecodeError::Shape {
            field,
            rows: m.rows,
            cols: m.cols,
            len: m.data.len(),
            want_rows,
            want_cols,
        });
    }
    Ok(matrix_from_pb(Some(m)))
}

fn verification_to_pb(v: &Verification) -> pb::Verification {
    pb::Verification {
        lmi_margin: v.lmi_margin,
        x_min_eigenvalue: v.x_min_eigenvalue,
        input_bound_17: v.input_bound_17,
        polyhedron_18: v.polyhedron_18,
        decay_19: v.decay_19,
        output_20: v.output_20,
        psi_21: v.psi_21,
        max_h_x_h: v.max_h_x_h,
        closed_loop_max_real_eigenvalue: v.closed_loop_max_real_eigenvalue,
        grid_points: v.grid_points,
        passed: v.passed,
        failures: v.failures.clone(),
    }
}

fn verification_from_pb(v: &pb::Verification) -> Verification {
    Verification {
        lmi_margin: v.lmi_margin,
        x_min_eigenvalue: v.x_min_eigenvalue,
        input_bound_17: v.input_bound_17,
        polyhedron_18: v.polyhedron_18,
        decay_19: v.decay_19,
        output_20: v.output_20,
        psi_21: v.psi_21,
        max_h_x_h: v.max_h_x_h,
        closed_loop_max_real_eigenvalue: v.closed_loop_max_real_eigenvalue,
        grid_points: v.grid_points,
        passed: v.passed,
        failures: v.failures.clone(),
    }
}

fn trial_to_pb(t: &TauTrial) -> pb::TauTrial {
    pb::TauTrial {
        tau_1: t.tau_1,
        wind_capacity_n: t.wind_capacity_n,
        capacity_status: t.capacity_status.clone(),
        gamma: t.gamma,
        gamma_status: t.gamma_status.clone(),
        verified: t.verified,
    }
}

fn trial_from_pb(t: &pb::TauTrial) -> TauTrial {
    TauTrial {
        tau_1: t.tau_1,
        wind_capacity_n: t.wind_capacity_n,
        capacity_status: t.capacity_status.clone(),
        gamma: t.gamma,
        gamma_status: t.gamma_status.clone(),
        verified: t.verified,
    }
}

fn solver_to_pb(s: &SolverStats) -> pb::SolverStats {
    pb::SolverStats {
        solver: s.solver.clone(),
        status: s.status.clone(),
        iterations: s.iterations,
        solve_seconds: s.solve_seconds,
        setup_seconds: s.setup_seconds,
        total_seconds: s.total_seconds,
        problems_solved: s.problems_solved,
        trials: s.trials.iter().map(trial_to_pb).collect(),
    }
}

fn solver_from_pb(s: &pb::SolverStats) -> SolverStats {
    SolverStats {
        solver: s.solver.clone(),
        status: s.status.clone(),
        iterations: s.iterations,
        solve_seconds: s.solve_seconds,
        setup_seconds: s.setup_seconds,
        total_seconds: s.total_seconds,
        problems_solved: s.problems_solved,
        trials: s.trials.iter().map(trial_from_pb).collect(),
    }
}

fn certificate_to_pb(c: &CertificateData) -> pb::CertificateData {
    pb::CertificateData {
        x: Some(matrix_to_pb(&c.x)),
        s: c.s.clone(),
        v: Some(matrix_to_pb(&c.v)),
        w: Some(matrix_to_pb(&c.w)),
        x21: Some(matrix_to_pb(&c.x21)),
        x22: c.x22.clone(),
        x23: c.x23.clone(),
        x31: Some(matrix_to_pb(&c.x31)),
        x32: c.x32.clone(),
        x33: c.x33.clone(),
        tau2: c.tau2,
        gamma: c.gamma,
    }
}

fn certificate_from_pb(c: &pb::CertificateData) -> CertificateData {
    CertificateData {
        x: matrix_from_pb(c.x.as_ref()),
        s: c.s.clone(),
        v: matrix_from_pb(c.v.as_ref()),
        w: matrix_from_pb(c.w.as_ref()),
        x21: matrix_from_pb(c.x21.as_ref()),
        x22: c.x22.clone(),
        x23: c.x23.clone(),
        x31: matrix_from_pb(c.x31.as_ref()),
        x32: c.x32.clone(),
        x33: c.x33.clone(),
        tau2: c.tau2,
        gamma: c.gamma,
    }
}

/// A control gain set as a `dsas.v1.GainSet`.
pub fn gain_set_to_pb(g: &GainSet) -> pb::GainSet {
    let p = &g.premises;
    pb::GainSet {
        id: g.id.clone(),
        algorithm_version: g.algorithm_version.clone(),
        problem: Some(problem_to_pb(&g.problem)),
        premises: Some(pb::PremiseRanges {
            speed_min_mps: p.speed_min_mps,
            speed_max_mps: p.speed_max_mps,
            inverse_speed_min: p.inverse_speed_min,
            inverse_speed_max: p.inverse_speed_max,
            mu_lo: p.mu_lo,
            mu_hi: p.mu_hi,
        }),
        vertices: g
            .vertices
            .iter()
            .map(|v| pb::Vertex {
                index: v.index,
                speed_mps: v.speed_mps,
                inverse_speed_s_per_m: v.inverse_speed_s_per_m,
                mu: v.mu,
            })
            .collect(),
        performance_output: Some(matrix_to_pb(&g.performance_output)),
        constraint_rows: Some(matrix_to_pb(&g.constraint_rows)),
        gains: Some(matrix_to_pb(&g.gains)),
        lyapunov_p: Some(matrix_to_pb(&g.lyapunov_p)),
        gamma: g.gamma,
        output_bound: g.output_bound,
        tau1: g.tau1,
        tau2: g.tau2,
        wind_bound_n: g.wind_bound_n,
        wind_bound_source: g.wind_bound_source.clone(),
        wind_capacity_n: g.wind_capacity_n,
        verification: Some(verification_to_pb(&g.verification)),
        solver: Some(solver_to_pb(&g.solver)),
        certificate: Some(certificate_to_pb(&g.certificate)),
    }
}

/// A `dsas.v1.GainSet` as a control gain set. Checks what the Step law relies on: the problem is
/// present, the gains are 8 x 6 and `P` is 6 x 6.
pub fn gain_set_from_pb(g: &pb::GainSet) -> Result<GainSet, GainSetDecodeError> {
    let problem = problem_from_pb(
        g.problem
            .as_ref()
            .ok_or(GainSetDecodeError::Missing("problem"))?,
    )
    .map_err(|e| GainSetDecodeError::Problem(e.to_string()))?;
    let premises = g
        .premises
        .as_ref()
        .map(|p| PremiseRanges {
            speed_min_mps: p.speed_min_mps,
            speed_max_mps: p.speed_max_mps,
            inverse_speed_min: p.inverse_speed_min,
            inverse_speed_max: p.inverse_speed_max,
            mu_lo: p.mu_lo,
            mu_hi: p.mu_hi,
        })
        .unwrap_or_default();
    Ok(GainSet {
        id: g.id.clone(),
        algorithm_version: g.algorithm_version.clone(),
        problem,
        premises,
        vertices: g
            .vertices
            .iter()
            .map(|v| Vertex {
                index: v.index,
                speed_mps: v.speed_mps,
                inverse_speed_s_per_m: v.inverse_speed_s_per_m,
                mu: v.mu,
            })
            .collect(),
        performance_output: matrix_from_pb(g.performance_output.as_ref()),
        constraint_rows: matrix_from_pb(g.constraint_rows.as_ref()),
        gains: shaped("gains", g.gains.as_ref(), RULES, STATES)?,
        lyapunov_p: shaped("lyapunov_p", g.lyapunov_p.as_ref(), STATES, STATES)?,
        gamma: g.gamma,
        output_bound: g.output_bound,
        tau1: g.tau1,
        tau2: g.tau2,
        wind_bound_n: g.wind_bound_n,
        wind_bound_source: g.wind_bound_source.clone(),
        wind_capacity_n: g.wind_capacity_n,
        verification: g
            .verification
            .as_ref()
            .map(verification_from_pb)
            .unwrap_or_default(),
        solver: g.solver.as_ref().map(solver_from_pb).unwrap_or_default(),
        certificate: g
            .certificate
            .as_ref()
            .map(certificate_from_pb)
            .unwrap_or_default(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use prost::Message;
    use std::collections::{BTreeSet, HashMap};

    #[test]
    fn empty_request_is_the_default_problem() {
        let p = problem_from_request(&pb::SynthesizeRequest::default()).unwrap();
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
        assert_eq!(problem_from_request(&r).unwrap(), Problem::default());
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
        let r = problem_to_request(&p);
        assert_eq!(problem_from_request(&r).unwrap(), p);
        assert_eq!(problem_from_pb(&problem_to_pb(&p)).unwrap(), p);
        // Unset wind bound stays unset.
        let d = problem_to_pb(&Problem::default());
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
        let e = problem_from_request(&r).unwrap_err().to_string();
        assert!(
            e.starts_with("design.state_scaling must hold 6 values"),
            "{e}"
        );
    }

    /// A gain set with every list non-empty, so that every nested message shows up in its JSON.
    fn full_gain_set() -> GainSet {
        let m = |r: usize, c: usize| Matrix::from_fn(r, c, |i, j| (i * 10 + j) as f64 + 0.5);
        let mut p = Problem::default();
        p.design.wind_bound_n = Some(100.0);
        GainSet {
            id: "ab".repeat(32),
            algorithm_version: "test/1".into(),
            problem: p,
            premises: PremiseRanges {
                speed_min_mps: 9.0,
                speed_max_mps: 25.0,
                inverse_speed_min: 0.04,
                inverse_speed_max: 1.0 / 9.0,
                mu_lo: 0.25,
                mu_hi: 1.0,
            },
            vertices: vec![Vertex {
                index: 1,
                speed_mps: 9.0,
                inverse_speed_s_per_m: 0.04,
                mu: 1.0,
            }],
            performance_output: m(1, 6),
            constraint_rows: m(4, 6),
            gains: m(8, 6),
            lyapunov_p: m(6, 6),
            gamma: 0.1,
            output_bound: 0.3,
            tau1: 0.5,
            tau2: 0.4,
            wind_bound_n: 100.0,
            wind_bound_source: "design".into(),
            wind_capacity_n: 200.0,
            verification: Verification {
                lmi_margin: 1e-6,
                x_min_eigenvalue: 1.0,
                input_bound_17: 1.0,
                polyhedron_18: 1.0,
                decay_19: 1.0,
                output_20: 1.0,
                psi_21: 1.0,
                max_h_x_h: 0.5,
                closed_loop_max_real_eigenvalue: -1.0,
                grid_points: 3,
                passed: false,
                failures: vec!["x".into()],
            },
            solver: SolverStats {
                solver: "clarabel".into(),
                status: "Solved".into(),
                iterations: 3,
                solve_seconds: 1.0,
                setup_seconds: 1.0,
                total_seconds: 2.0,
                problems_solved: 2,
                trials: vec![TauTrial {
                    tau_1: 0.5,
                    wind_capacity_n: 200.0,
                    capacity_status: "Solved".into(),
                    gamma: 0.1,
                    gamma_status: "Solved".into(),
                    verified: true,
                }],
            },
            certificate: CertificateData {
                x: m(6, 6),
                s: vec![1.0; 8],
                v: m(8, 6),
                w: m(8, 6),
                x21: m(8, 6),
                x22: vec![1.0; 8],
                x23: vec![1.0; 8],
                x31: m(8, 6),
                x32: vec![1.0; 8],
                x33: vec![1.0; 8],
                tau2: 0.4,
                gamma: 0.1,
            },
        }
    }

    #[test]
    fn gain_set_round_trips_through_proto_and_its_encoding() {
        let g = full_gain_set();
        let pbg = gain_set_to_pb(&g);
        let bytes = pbg.encode_to_vec();
        let back = pb::GainSet::decode(&bytes[..]).unwrap();
        assert_eq!(gain_set_from_pb(&back).unwrap(), g);
    }

    #[test]
    fn misshapen_gains_are_rejected() {
        let mut pbg = gain_set_to_pb(&full_gain_set());
        pbg.gains.as_mut().unwrap().data.pop();
        assert!(matches!(
            gain_set_from_pb(&pbg),
            Err(GainSetDecodeError::Shape { field: "gains", .. })
        ));
        pbg.gains = None;
        assert_eq!(
            gain_set_from_pb(&pbg),
            Err(GainSetDecodeError::Missing("gains"))
        );
    }

    // -- Schema drift: serde JSON keys of dsas_control::GainSet == proto3 JSON names of dsas.v1.GainSet.

    fn messages() -> HashMap<String, prost_types::DescriptorProto> {
        let fds = prost_types::FileDescriptorSet::decode(dsas_proto::FILE_DESCRIPTOR_SET).unwrap();
        let mut out = HashMap::new();
        for f in &fds.file {
            for m in &f.message_type {
                out.insert(format!(".{}.{}", f.package(), m.name()), m.clone());
            }
        }
        out
    }

    /// Compare the keys of `value` (recursively) with the JSON names of message `type_name`.
    fn check(
        path: &str,
        value: &serde_json::Value,
        type_name: &str,
        msgs: &HashMap<String, prost_types::DescriptorProto>,
        visited: &mut BTreeSet<String>,
    ) {
        use prost_types::field_descriptor_proto::Type;
        let desc = msgs
            .get(type_name)
            .unwrap_or_else(|| panic!("{path}: no message {type_name}"));
        visited.insert(type_name.to_string());
        let obj = value
            .as_object()
            .unwrap_or_else(|| panic!("{path}: serde gave {value}, not an object"));
        let serde_keys: BTreeSet<&str> = obj.keys().map(String::as_str).collect();
        let proto_keys: BTreeSet<&str> = desc.field.iter().map(|f| f.json_name()).collect();
        assert_eq!(
            serde_keys, proto_keys,
            "{path} ({type_name}): serde keys differ from proto3 JSON names"
        );
        for f in &desc.field {
            if f.r#type() != Type::Message {
                continue;
            }
            let child = &obj[f.json_name()];
            let child_path = format!("{path}.{}", f.json_name());
            match child {
                serde_json::Value::Array(items) => {
                    assert!(!items.is_empty(), "{child_path}: fill the list in the test");
                    for (i, it) in items.iter().enumerate() {
                        check(
                            &format!("{child_path}[{i}]"),
                            it,
                            f.type_name(),
                            msgs,
                            visited,
                        );
                    }
                }
                other => check(&child_path, other, f.type_name(), msgs, visited),
            }
        }
    }

    #[test]
    fn serde_names_of_the_gain_set_equal_the_proto3_json_names() {
        let msgs = messages();
        let json = serde_json::to_value(full_gain_set()).unwrap();
        let mut visited = BTreeSet::new();
        check("GainSet", &json, ".dsas.v1.GainSet", &msgs, &mut visited);
        // Every message reachable from GainSet was compared.
        for m in [
            "Matrix",
            "Vertex",
            "TauTrial",
            "SolverStats",
            "Verification",
            "CertificateData",
            "PremiseRanges",
            "Problem",
            "VehicleParams",
            "DriverParams",
            "DesignSpec",
            "StateConstraints",
            "WeightingParams",
        ] {
            assert!(
                visited.contains(&format!(".dsas.v1.{m}")),
                "{m} not visited"
            );
        }
        // A default problem (wind bound unset) serialises the same key set.
        let json = serde_json::to_value(Problem::default()).unwrap();
        check("Problem", &json, ".dsas.v1.Problem", &msgs, &mut visited);
    }

    #[test]
    fn request_fields_mirror_the_problem() {
        let msgs = messages();
        let req: BTreeSet<_> = msgs[".dsas.v1.SynthesizeRequest"]
            .field
            .iter()
            .map(|f| (f.json_name().to_string(), f.type_name().to_string()))
            .collect();
        let prob: BTreeSet<_> = msgs[".dsas.v1.Problem"]
            .field
            .iter()
            .map(|f| (f.json_name().to_string(), f.type_name().to_string()))
            .collect();
        assert_eq!(req, prob);
    }
}
