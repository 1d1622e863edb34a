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
/// `/2`: the wind capacity as the largest admissible bound with the margins as imposed, and the reduced
/// (exactly equivalent) conic problem of docs/theorem1.md; the capacities and hence the default wind bound
/// differ from `/1` in the fifth digit.
pub const ALGORITHM_VERSION: &str = "dsas-theorem1/2";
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

/// Largest admissible wind bound at `tau_1`: the largest `f` for which (17)-(19) and (21) hold with the
/// margins as imposed (docs/theorem1.md, "Wind capacity"). Its certificate is verified at that bound like a
/// gamma solution (every LMI re-assembled from it); a capacity that fails is not used. Returns the bound (0
/// when the capacity problem has no verified solution), Clarabel's status (with the reason when the
/// certificate was rejected) and its iteration count.
pub fn wind_capacity(p: &Problem, tau_1: f64) -> Result<(f64, String, u32), ControlError> {
    let inst = instance(p, tau_1, F_REF_N, Objective::WindCapacity);
    let solved = solve(&inst)?;
    let status = format!("{:?}", solved.solution.status);
    let iterations = solved.solution.iterations;
    let (Some(f), Some(cert)) = (solved.wind_capacity_n, &solved.certificate) else {
        return Ok((0.0, status, iterations));
    };
    let verdict = |bound: f64| -> Result<(), String> {
        let at = instance(p, tau_1, bound, Objective::WindCapacity);
        let (k, _) = gains(cert, &at.d).map_err(|e| e.to_string())?;
        let v = verify(&at, &p.vehicle, &p.driver, cert, &k);
        if v.passed {
            Ok(())
        } else {
            Err(v.failures.join("; "))
        }
    };
    let rejected = match verdict(f) {
        Ok(()) => return Ok((f, status, iterations)),
        Err(e) => e,
    };
    // The optimum sits on the margins by construction, and the solver's tolerance can leave a check a
    // little short of the half margin the verification demands. The same certificate at a slightly
    // smaller bound (the feasible set is closed downwards: docs/theorem1.md) is the capacity then, if it
    // verifies there.
    for backoff in CAPACITY_BACKOFF {
        let bound = f * (1.0 - backoff);
        if verdict(bound).is_ok() {
            return Ok((
                bound,
                format!(
                    "{status}; verified at {bound:.4} N ({backoff:.0e} below the solver's {f:.4} N: {rejected})"
                ),
                iterations,
            ));
        }
    }
    Ok((
        0.0,
        format!("{status}; certificate rejected at {f:.3} N: {rejected}"),
        iterations,
    ))
}

/// The relative back-offs tried, in order, when a capacity's certificate misses the verification's half
/// margin at the solver's optimum ([`wind_capacity`]): the first bound at which the same certificate
/// verifies is the capacity; none (1 % at most): the capacity is 0 at that `tau_1`, as before.
pub const CAPACITY_BACKOFF: [f64; 9] = [1e-6, 3e-6, 1e-5, 3e-5, 1e-4, 3e-4, 1e-3, 3e-3, 1e-2];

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

/// `f` over `items` on scoped threads, results in the order of `items`. The tasks are independent conic
/// problems, each solved on one thread (faer on one thread, OpenBLAS serial: [`crate::lmi`]); up to two
/// per core run at once, so that three problems on two cores take 1.5 problem-times rather than two.
fn par_map<T: Sync, U: Send>(items: &[T], f: impl Fn(&T) -> U + Sync) -> Vec<U> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let workers = items.len().min(2 * cores);
    if workers <= 1 {
        return items.iter().map(f).collect();
    }
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut out: Vec<(usize, U)> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..workers)
            .map(|_| {
                scope.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(item) = items.get(k) else { break };
                        done.push((k, f(item)));
                    }
                    done
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
            .collect()
    });
    out.sort_by_key(|r| r.0);
    out.into_iter().map(|r| r.1).collect()
}

/// A verified-or-not gamma solution: certificate, gains `K_i`, `P` and what the verification found.
type GammaSolution = (
    Certificate,
    [RowVector6<f64>; R],
    nalgebra::Matrix6<f64>,
    crate::verify::Verification,
);

/// One gamma solve with its gains and verification (a worker's share of [`synthesize`]).
struct GammaTrial {
    inst: Instance,
    solved: crate::theorem1::Solved,
    /// `Err` with the reason (empty when Clarabel returned no solution).
    outcome: Result<GammaSolution, String>,
}

fn gamma_trial(p: &Problem, tau_1: f64, wind: f64) -> Result<GammaTrial, ControlError> {
    let inst = instance(p, tau_1, wind, Objective::Gamma);
    let solved = solve(&inst)?;
    let outcome = match &solved.certificate {
        None => Err(String::new()),
        Some(cert) => match gains(cert, &inst.d) {
            Err(e) => Err(e.to_string()),
            Ok((k, pm)) => {
                let verification = verify(&inst, &p.vehicle, &p.driver, cert, &k);
                Ok((cert.clone(), k, pm, verification))
            }
        },
    };
    Ok(GammaTrial {
        inst,
        solved,
        outcome,
    })
}

/// Synthesise and verify the gain set of `p`. The returned gain set has an empty `id`.
///
/// The capacity problems of the `tau_1` candidates are independent and solved concurrently, then the gamma
/// problems of the candidates whose capacity exceeds the wind bound; the results are taken in candidate
/// order, so the outcome is the same as solving one after the other.
pub fn synthesize(p: &Problem) -> Result<GainSet, ControlError> {
    validate(p)?;
    let t0 = Instant::now();
    let mut problems = 0u32;
    let mut trials: Vec<TauTrial> = Vec::new();
    let capacities = par_map(&p.design.tau_1_candidates, |&tau_1| wind_capacity(p, tau_1));
    for (&tau_1, c) in p.design.tau_1_candidates.iter().zip(capacities) {
        let (f, status, _) = c?;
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
        // The capacity problems are the proof: at each candidate, no certificate admits a wind bound
        // beyond its capacity, unless a capacity solve gave up (then nothing is proved). Solve the gamma
        // problem anyway at the most capable tau_1 to report the solver's own verdict.
        let tau_1 = trials[best_idx].tau_1;
        let solved = solve(&instance(p, tau_1, wind.max(1e-9), Objective::Gamma))?;
        let gamma_status = format!("{:?}", solved.solution.status);
        if trials.iter().any(|t| solver_gave_up(&t.capacity_status)) {
            return Err(infeasible_or_solver_failure(
                trials.iter().map(|t| t.capacity_status.clone()).collect(),
                wind,
                capacity,
            ));
        }
        return Err(ControlError::Infeasible {
            solver_status: gamma_status,
            wind_bound_n: wind,
            max_wind_bound_n: capacity,
        });
    }

    let admissible: Vec<f64> = trials
        .iter()
        .filter(|t| t.wind_capacity_n > wind)
        .map(|t| t.tau_1)
        .collect();
    let mut results = par_map(&admissible, |&tau_1| gamma_trial(p, tau_1, wind)).into_iter();
    let mut best: Option<Best> = None;
    let mut last_failure = String::new();
    for t in trials.iter_mut() {
        if t.wind_capacity_n <= wind {
            t.gamma_status = "skipped: capacity below the wind bound".into();
            continue;
        }
        let GammaTrial {
            inst,
            solved,
            outcome,
        } = results
            .next()
            .expect("one result per admissible candidate")?;
        problems += 1;
        t.gamma_status = format!("{:?}", solved.solution.status);
        if let Some(c) = &solved.certificate {
            t.gamma = c.gamma.unwrap_or(0.0);
        }
        let (cert, k, pm, verification) = match outcome {
            Ok(o) => o,
            Err(e) => {
                if !e.is_empty() {
                    last_failure = e;
                }
                continue;
            }
        };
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
            infeasible_or_solver_failure(
                trials.iter().map(|t| t.gamma_status.clone()).collect(),
                wind,
                capacity,
            )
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

/// Clarabel statuses that say the solver gave up, not that the problem has no solution: a
/// `NumericalError` or a `MaxIterations` proves nothing about the design.
const SOLVER_GAVE_UP: [&str; 6] = [
    "NumericalError",
    "InsufficientProgress",
    "MaxIterations",
    "MaxTime",
    "Unsolved",
    "CallbackTerminated",
];

/// Whether a status (`{:?}` of Clarabel's, possibly with a note after it) is one where the solver gave up.
pub fn solver_gave_up(status: &str) -> bool {
    SOLVER_GAVE_UP.iter().any(|s| status.starts_with(s))
}

/// No verified design at `wind`: [`ControlError::Infeasible`] unless every gamma solve behind
/// `statuses` merely gave up ([`solver_gave_up`]), which is a [`ControlError::Solver`] failure: nothing
/// proved the design infeasible.
fn infeasible_or_solver_failure(statuses: Vec<String>, wind: f64, capacity: f64) -> ControlError {
    let solved: Vec<&String> = statuses
        .iter()
        .filter(|s| !s.starts_with("skipped"))
        .collect();
    if !solved.is_empty() && solved.iter().all(|s| solver_gave_up(s)) {
        return ControlError::Solver(format!(
            "the solver gave up ({}) at wind bound {wind:.3} N (largest verified capacity \
             {capacity:.3} N); nothing proved the design infeasible",
            statuses.join(", ")
        ));
    }
    ControlError::Infeasible {
        solver_status: statuses.join(", "),
        wind_bound_n: wind,
        max_wind_bound_n: capacity,
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_solver_that_gave_up_is_not_an_infeasible_design() {
        let e = infeasible_or_solver_failure(vec!["NumericalError".into()], 500.0, 300.0);
        match &e {
            ControlError::Solver(m) => {
                assert!(
                    m.contains("NumericalError") && m.contains("nothing proved"),
                    "{m}"
                )
            }
            other => panic!("{other:?}"),
        }
        let mixed = vec![
            "skipped: capacity below the wind bound".into(),
            "MaxIterations".into(),
            "PrimalInfeasible".into(),
        ];
        assert!(matches!(
            infeasible_or_solver_failure(mixed, 500.0, 300.0),
            ControlError::Infeasible { .. }
        ));
        assert!(matches!(
            infeasible_or_solver_failure(vec!["PrimalInfeasible".into()], 1.0, 0.5),
            ControlError::Infeasible { .. }
        ));
        assert!(solver_gave_up("InsufficientProgress; certificate rejected"));
        assert!(!solver_gave_up("AlmostPrimalInfeasible"));
    }
}
