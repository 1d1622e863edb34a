//! The synthesis: wind capacity per `tau_1` candidate, the wind bound used, gamma per candidate, the
//! independent verification, and the resulting [`GainSet`] (docs/theorem1.md).

use std::time::Instant;

use nalgebra::RowVector6;

use crate::error::ControlError;
use crate::gainset::{
    CertificateData, GainSet, Matrix, PremiseRanges, SolverStats, TauTrial, Vertex,
};
use crate::params::Problem;
use crate::polytope::{Vertices, R};
use crate::theorem1::{gains, solve, Certificate, Instance, Objective};
use crate::validate::validate;
use crate::vehicle::b_w_vector;
use crate::verify::verify;

/// Version of the synthesis algorithm; part of every gain-set id.
pub const ALGORITHM_VERSION: &str = "dsas-theorem1/1";
/// Wind normalisation of the capacity problem, N.
pub const F_REF_N: f64 = 100.0;
/// Fraction of the wind capacity designed for when the request leaves the bound unset.
pub const CAPACITY_FRACTION: f64 = 0.95;
/// Solver name recorded in the gain set.
pub const SOLVER: &str = "clarabel 0.11.1";

/// The constraint rows `h_k` of (24) and the performance output `C = e_4^T` (z = y_l).
pub fn instance(p: &Problem, tau_1: f64, wind_n: f64, objective: Objective) -> Instance {
    let v = &p.vehicle;
    let c = &p.design.constraints;
    let mut h1 = RowVector6::zeros();
    h1[2] = (v.front_axle_distance_m - v.look_ahead_m) / c.y_front_m;
    h1[3] = 1.0 / c.y_front_m;
    let unit = |k: usize, b: f64| {
        let mut h = RowVector6::zeros();
        h[k] = 1.0 / b;
        h
    };
    Instance {
        vertices: Vertices::new(v, &p.driver, &p.design),
        b_w: b_w_vector(v),
        c: RowVector6::new(0.0, 0.0, 0.0, 1.0, 0.0, 0.0),
        h: vec![
            h1,
            unit(1, c.yaw_rate_rad_s),
            unit(2, c.heading_error_rad),
            unit(5, c.steering_rate_rad_s),
        ],
        d: p.design.state_scaling,
        u_max: p.design.u_max_nm,
        tau_1,
        rho: p.design.disturbance_level,
        margin: p.design.lmi_margin,
        wind_n,
        objective,
    }
}

/// Largest admissible wind bound at `tau_1` (ERRATA "Feasibility"): `f_ref sqrt(tau_1 / (rho sigma))`.
/// Returns the bound (0 when the capacity problem is infeasible) and Clarabel's status.
pub fn wind_capacity(p: &Problem, tau_1: f64) -> Result<(f64, String, u32), ControlError> {
    let inst = instance(p, tau_1, F_REF_N, Objective::WindCapacity);
    let solved = solve(&inst)?;
    let status = format!("{:?}", solved.solution.status);
    let f = match &solved.certificate {
        Some(c) if c.tau_2 > 0.0 => {
            F_REF_N * (tau_1 / (p.design.disturbance_level * c.tau_2)).sqrt()
        }
        _ => 0.0,
    };
    Ok((f, status, solved.solution.iterations))
}

struct Best {
    inst: Instance,
    cert: Certificate,
    k: [RowVector6<f64>; R],
    p: nalgebra::Matrix6<f64>,
    verification: crate::verify::Verification,
    status: String,
    iterations: u32,
    solve_seconds: f64,
    setup_seconds: f64,
}

/// Synthesise and verify the gain set of `p`. The returned gain set has an empty `id`.
pub fn synthesize(p: &Problem) -> Result<GainSet, ControlError> {
    validate(p)?;
    let t0 = Instant::now();
    let mut problems = 0u32;
    let mut trials: Vec<TauTrial> = Vec::new();
    for &tau_1 in &p.design.tau_1_candidates {
        let (f, status, _) = wind_capacity(p, tau_1)?;
        problems += 1;
        trials.push(TauTrial {
            tau_1,
            wind_capacity_n: f,
            capacity_status: status,
            ..Default::default()
        });
    }
    let (best_idx, capacity) = trials
        .iter()
        .enumerate()
        .map(|(i, t)| (i, t.wind_capacity_n))
        .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
    let (wind, source) = match p.design.wind_bound_n {
        Some(f) => (f, "design"),
        None => (CAPACITY_FRACTION * capacity, "capacity"),
    };

    if wind >= capacity {
        // Solve the gamma problem anyway at the most capable tau_1 to report the solver's own verdict.
        let tau_1 = trials[best_idx].tau_1;
        let solved = solve(&instance(p, tau_1, wind.max(1e-9), Objective::Gamma))?;
        return Err(ControlError::Infeasible {
            solver_status: format!("{:?}", solved.solution.status),
            wind_bound_n: wind,
            max_wind_bound_n: capacity,
        });
    }

    let mut best: Option<Best> = None;
    let mut last_failure = String::new();
    for t in trials.iter_mut() {
        if t.wind_capacity_n <= wind {
            t.gamma_status = "skipped: capacity below the wind bound".into();
            continue;
        }
        let inst = instance(p, t.tau_1, wind, Objective::Gamma);
        let solved = solve(&inst)?;
        problems += 1;
        t.gamma_status = format!("{:?}", solved.solution.status);
        let Some(cert) = solved.certificate else {
            continue;
        };
        t.gamma = cert.gamma.unwrap_or(0.0);
        let (k, pm) = match gains(&cert, &inst.d) {
            Ok(g) => g,
            Err(e) => {
                last_failure = e.to_string();
                continue;
            }
        };
        let verification = verify(&inst, &p.vehicle, &p.driver, &cert, &k);
        t.verified = verification.passed;
        if !verification.passed {
            last_failure = format!("tau_1 = {}: {}", t.tau_1, verification.failures.join("; "));
            continue;
        }
        if best
            .as_ref()
            .is_none_or(|b| t.gamma < b.cert.gamma.unwrap_or(f64::INFINITY))
        {
            best = Some(Best {
                inst,
                cert,
                k,
                p: pm,
                verification,
                status: t.gamma_status.clone(),
                iterations: solved.solution.iterations,
                solve_seconds: solved.solution.solve_seconds,
                setup_seconds: solved.setup_seconds,
            });
        }
    }
    let Some(b) = best else {
        return Err(if last_failure.is_empty() {
            ControlError::Infeasible {
                solver_status: trials
                    .iter()
                    .map(|t| t.gamma_status.clone())
                    .collect::<Vec<_>>()
                    .join(", "),
                wind_bound_n: wind,
                max_wind_bound_n: capacity,
            }
        } else {
            ControlError::VerificationFailed(last_failure)
        });
    };
    Ok(assemble(
        p,
        b,
        trials,
        problems,
        wind,
        source,
        capacity,
        t0.elapsed().as_secs_f64(),
    ))
}

#[allow(clippy::too_many_arguments)]
fn assemble(
    p: &Problem,
    b: Best,
    trials: Vec<TauTrial>,
    problems: u32,
    wind: f64,
    source: &str,
    capacity: f64,
    total_seconds: f64,
) -> GainSet {
    let pr = b.inst.vertices.premises;
    let rows = |m: &[RowVector6<f64>; R]| Matrix::from_fn(R, 6, |i, j| m[i][j]);
    let gamma = b.cert.gamma.unwrap_or(0.0);
    GainSet {
        id: String::new(),
        algorithm_version: ALGORITHM_VERSION.into(),
        problem: p.clone(),
        premises: PremiseRanges {
            speed_min_mps: pr.v_lo,
            speed_max_mps: pr.v_hi,
            inverse_speed_min: 1.0 / pr.v_hi,
            inverse_speed_max: 1.0 / pr.v_lo,
            mu_lo: pr.mu_lo,
            mu_hi: pr.mu_hi,
        },
        vertices: (0..R)
            .map(|i| {
                let (v, iv, mu) = pr.vertex(i);
                Vertex {
                    index: i as u32,
                    speed_mps: v,
                    inverse_speed_s_per_m: iv,
                    mu,
                }
            })
            .collect(),
        performance_output: Matrix::from_fn(1, 6, |_, j| b.inst.c[j]),
        constraint_rows: Matrix::from_fn(b.inst.h.len(), 6, |i, j| b.inst.h[i][j]),
        gains: rows(&b.k),
        lyapunov_p: Matrix::from_fn(6, 6, |i, j| b.p[(i, j)]),
        gamma,
        output_bound: gamma.sqrt(),
        tau1: b.inst.tau_1,
        tau2: b.cert.tau_2,
        wind_bound_n: wind,
        wind_bound_source: source.into(),
        wind_capacity_n: capacity,
        verification: b.verification,
        solver: SolverStats {
            solver: SOLVER.into(),
            status: b.status,
            iterations: b.iterations,
            solve_seconds: b.solve_seconds,
            setup_seconds: b.setup_seconds,
            total_seconds,
            problems_solved: problems,
            trials,
        },
        certificate: CertificateData {
            x: Matrix::from_fn(6, 6, |i, j| b.cert.x[(i, j)]),
            s: b.cert.s.to_vec(),
            v: rows(&b.cert.v),
            w: rows(&b.cert.w),
            x21: rows(&b.cert.x21),
            x22: b.cert.x22.to_vec(),
            x23: b.cert.x23.to_vec(),
            x31: rows(&b.cert.x31),
            x32: b.cert.x32.to_vec(),
            x33: b.cert.x33.to_vec(),
            tau2: b.cert.tau_2,
            gamma,
        },
    }
}
