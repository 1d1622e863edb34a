//! The synthesis: wind capacity per `tau_1` candidate, the wind bound used, gamma per candidate, the
//! independent verification, and the resulting [`GainSet`] (docs/theorem1.md).

use std::time::Instant;

use nalgebra::RowVector6;

use crate::cornering::{
    equilibrium_share, feedforward_budget, jerk_basis, speed_change_basis, speed_triangle,
    DirectionBasis,
};
use crate::error::ControlError;
use crate::gainset::{
    CertificateData, GainSet, Matrix, PremiseRanges, SolverStats, TauTrial, Vertex,
};
use crate::params::Problem;
use crate::polytope::{Premises, Vertices, R};
use crate::theorem1::{gains, solve, Certificate, Channel, Instance, Objective};
use crate::validate::validate;
use crate::vehicle::b_w_vector;
use crate::verify::verify;

/// Version of the synthesis algorithm; part of every gain-set id.
/// `/2`: the wind capacity as the largest admissible bound with the margins as imposed, and the reduced
/// (exactly equivalent) conic problem of docs/theorem1.md.
/// `/3`: curves (docs/theorem1.md, "Curves"): the feedforward budget split off `u_max` in (17), the rows
/// of (24) shrunk by the equilibrium's share, the lateral-jerk and speed-change channels with a box
/// S-procedure; with `lateral_accel_max_mps2 = 0` the problem and its solution are those of `/2`.
pub const ALGORITHM_VERSION: &str = "dsas-theorem1/3";
/// Wind normalisation of the capacity problem, N.
pub const F_REF_N: f64 = 100.0;
/// Jerk normalisation of its capacity problem, m/s^3.
pub const JERK_REF_MPS3: f64 = 0.1;
/// Speed-change normalisation of its capacity problem, m^2/s^4.
pub const SPEED_CHANGE_REF: f64 = 0.1;
/// Fraction of the capacities designed for, shared by the channels the request leaves unset (0.95 for
/// one, 0.475 each for two: docs/theorem1.md, "Bounds").
pub const CAPACITY_FRACTION: f64 = 0.95;
/// Solver name recorded in the gain set.
pub const SOLVER: &str = "clarabel 0.11.1";

/// The disturbance bounds of one instance; a curve channel with bound 0 is dropped.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Bounds {
    /// Wind force, N.
    pub wind_n: f64,
    /// Lateral jerk `|d a_y/dt|`, m/s^3.
    pub jerk_mps3: f64,
    /// Speed change `|dv_x/dt a_y|`, m^2/s^4.
    pub speed_change: f64,
}

impl Bounds {
    /// The bounds a gain set was designed for.
    pub fn of(g: &GainSet) -> Self {
        Self {
            wind_n: g.wind_bound_n,
            jerk_mps3: g.lateral_jerk_bound_mps3,
            speed_change: g.speed_change_bound,
        }
    }
}

/// A disturbance column of Theorem 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Column {
    /// The lateral wind force.
    Wind,
    /// The lateral jerk channel ([`crate::cornering::jerk_basis`]).
    Jerk,
    /// The speed-change channel ([`crate::cornering::speed_change_basis`]).
    SpeedChange,
}

/// The design field of a curve channel's bound.
pub const JERK_FIELD: &str = "design.lateral_jerk_bound_mps3";
/// The design field the speed-change bound derives from.
pub const SPEED_CHANGE_FIELD: &str = "design.longitudinal_accel_max_mps2";

/// The rows `h_k` of (24) as the problem states them (before the equilibrium's share is taken off).
pub fn constraint_rows(p: &Problem) -> Vec<RowVector6<f64>> {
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
    vec![
        h1,
        unit(1, c.yaw_rate_rad_s),
        unit(2, c.heading_error_rad),
        unit(5, c.steering_rate_rad_s),
    ]
}

/// The equilibrium's shares `c_k` of the rows of (24) (all 0 without curves).
pub fn equilibrium_shares(p: &Problem) -> Vec<f64> {
    let d = &p.design;
    constraint_rows(p)
        .iter()
        .map(|h| {
            if d.lateral_accel_max_mps2 == 0.0 {
                0.0
            } else {
                equilibrium_share(
                    &p.vehicle,
                    h,
                    d.speed_min_mps,
                    d.speed_max_mps,
                    d.lateral_accel_max_mps2,
                )
            }
        })
        .collect()
}

/// The feedforward budget `F` and the feedback's input bound `u_max - F / mu_hi` of (17), N m.
pub fn input_budget(p: &Problem) -> (f64, f64) {
    let d = &p.design;
    if d.lateral_accel_max_mps2 == 0.0 {
        return (0.0, d.u_max_nm);
    }
    let f = feedforward_budget(
        &p.vehicle,
        &p.driver,
        d.speed_min_mps,
        d.speed_max_mps,
        d.lateral_accel_max_mps2,
    );
    (f, d.u_max_nm - f / d.mu_hi)
}

/// A curve channel's directions at the rules and the triangle's vertices:
/// `d_0 + v_a d_1 + iv_b d_2 + p_t d_3 + q_t d_4`.
fn channel(p: &Problem, field: &'static str, basis: &DirectionBasis, bound: f64) -> Channel {
    let pr = Premises::from_design(&p.design);
    let tri = speed_triangle(pr.v_lo, pr.v_hi);
    Channel {
        field,
        dirs: tri
            .iter()
            .map(|&(pt, qt)| {
                std::array::from_fn(|i| {
                    let (v, iv, _) = pr.vertex(i);
                    basis[0] + basis[1] * v + basis[2] * iv + basis[3] * pt + basis[4] * qt
                })
            })
            .collect(),
        bound,
    }
}

/// The instance of `p` at `tau_1` with the disturbance bounds `b`: the constraint rows of (24) shrunk by
/// the equilibrium's share (`h_k / (1 - c_k)`), the input bound of (17) the feedback's budget, the
/// performance output `C = e_4^T` (z = y_l), and the curve channels whose bound is positive (none when
/// `lateral_accel_max_mps2` is 0: then the instance is that of `dsas-theorem1/2`).
pub fn instance(p: &Problem, tau_1: f64, b: &Bounds, objective: Objective) -> Instance {
    let v = &p.vehicle;
    let curves = p.design.lateral_accel_max_mps2 > 0.0;
    let mut h = constraint_rows(p);
    if curves {
        for (h, c) in h.iter_mut().zip(equilibrium_shares(p)) {
            *h /= 1.0 - c;
        }
    }
    let mut channels = Vec::new();
    if curves && b.jerk_mps3 > 0.0 {
        channels.push(channel(p, JERK_FIELD, &jerk_basis(v), b.jerk_mps3));
    }
    if curves && b.speed_change > 0.0 {
        channels.push(channel(
            p,
            SPEED_CHANGE_FIELD,
            &speed_change_basis(v),
            b.speed_change,
        ));
    }
    Instance {
        vertices: Vertices::new(v, &p.driver, &p.design),
        b_w: b_w_vector(v),
        c: RowVector6::new(0.0, 0.0, 0.0, 1.0, 0.0, 0.0),
        h,
        d: p.design.state_scaling,
        u_max: input_budget(p).1,
        tau_1,
        rho: p.design.disturbance_level,
        margin: p.design.lmi_margin,
        wind_n: b.wind_n,
        objective,
        channels,
    }
}

/// The index of a curve column in an instance's channels.
fn channel_index(inst: &Instance, field: &str) -> Option<usize> {
    inst.channels.iter().position(|c| c.field == field)
}

/// Largest admissible bound of `column` at `tau_1`, the other columns at `fixed` (docs/theorem1.md,
/// "Wind capacity" and "Bounds"): the largest value for which (17)-(19) and (21) hold with the margins as
/// imposed. Its certificate is verified at that bound like a gamma solution (every LMI re-assembled from
/// it); a capacity that fails is not used. Returns the bound (0 when the capacity problem has no verified
/// solution), Clarabel's status (with the reason when the certificate was rejected) and its iterations.
pub fn capacity(
    p: &Problem,
    tau_1: f64,
    fixed: &Bounds,
    column: Column,
) -> Result<(f64, String, u32), ControlError> {
    let at = |x: f64| {
        let mut b = *fixed;
        match column {
            Column::Wind => b.wind_n = x,
            Column::Jerk => b.jerk_mps3 = x,
            Column::SpeedChange => b.speed_change = x,
        }
        b
    };
    let reference = match column {
        Column::Wind => F_REF_N,
        Column::Jerk => JERK_REF_MPS3,
        Column::SpeedChange => SPEED_CHANGE_REF,
    };
    let objective = |inst: &Instance| match column {
        Column::Wind => Some(Objective::WindCapacity),
        Column::Jerk => channel_index(inst, JERK_FIELD).map(Objective::ChannelCapacity),
        Column::SpeedChange => {
            channel_index(inst, SPEED_CHANGE_FIELD).map(Objective::ChannelCapacity)
        }
    };
    let mut inst = instance(p, tau_1, &at(reference), Objective::Gamma);
    let Some(obj) = objective(&inst) else {
        return Ok((0.0, "no such channel".into(), 0));
    };
    inst.objective = obj;
    let solved = solve(&inst)?;
    let status = format!("{:?}", solved.solution.status);
    let iterations = solved.solution.iterations;
    let (Some(f), Some(cert)) = (solved.capacity, &solved.certificate) else {
        return Ok((0.0, status, iterations));
    };
    let verdict = |bound: f64| -> Result<(), String> {
        let mut at_b = instance(p, tau_1, &at(bound), Objective::Gamma);
        at_b.objective = objective(&at_b).unwrap_or(obj);
        let (k, _) = gains(cert, &at_b.d).map_err(|e| e.to_string())?;
        let v = verify(&at_b, &p.vehicle, &p.driver, cert, &k);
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
                    "{status}; verified at {bound:.4} ({backoff:.0e} below the solver's {f:.4}: {rejected})"
                ),
                iterations,
            ));
        }
    }
    Ok((
        0.0,
        format!("{status}; certificate rejected at {f:.4}: {rejected}"),
        iterations,
    ))
}

/// The wind capacity at `tau_1` with the curve channels the request sets at their bounds (the others at
/// 0): [`capacity`] of [`Column::Wind`].
pub fn wind_capacity(p: &Problem, tau_1: f64) -> Result<(f64, String, u32), ControlError> {
    capacity(p, tau_1, &explicit_bounds(p), Column::Wind)
}

/// The bounds the request sets (unset: 0); the speed-change bound is always set,
/// `longitudinal_accel_max * lateral_accel_max`.
pub fn explicit_bounds(p: &Problem) -> Bounds {
    let d = &p.design;
    let curves = d.lateral_accel_max_mps2 > 0.0;
    Bounds {
        wind_n: d.wind_bound_n.unwrap_or(0.0),
        jerk_mps3: if curves {
            d.lateral_jerk_bound_mps3.unwrap_or(0.0)
        } else {
            0.0
        },
        speed_change: if curves {
            d.longitudinal_accel_max_mps2 * d.lateral_accel_max_mps2
        } else {
            0.0
        },
    }
}

/// The relative back-offs tried, in order, when a capacity's certificate misses the verification's half
/// margin at the solver's optimum ([`capacity`]): the first bound at which the same certificate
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

fn gamma_trial(p: &Problem, tau_1: f64, b: &Bounds) -> Result<GammaTrial, ControlError> {
    let inst = instance(p, tau_1, b, Objective::Gamma);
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

/// What the synthesis decided about the disturbance bounds.
struct Chosen {
    bounds: Bounds,
    wind_source: &'static str,
    jerk_source: &'static str,
    /// Wind capacity reported: the largest over the candidates.
    wind_capacity: f64,
    /// Jerk and speed-change capacities at the chosen `tau_1`.
    jerk_capacity: f64,
    speed_capacity: f64,
}

/// Synthesise and verify the gain set of `p`. The returned gain set has an empty `id`.
///
/// For every `tau_1` candidate and every column, the capacity with the columns the request sets at their
/// bounds and the others at 0; the unset bounds are a share of the capacities at the candidate whose
/// capacities of the unset columns have the largest product (docs/theorem1.md, "Bounds"); then the gamma
/// problems of the candidates where these bounds are certainly admissible. The independent problems are
/// solved concurrently and the results taken in candidate order, so the outcome is the same as solving
/// one after the other.
pub fn synthesize(p: &Problem) -> Result<GainSet, ControlError> {
    validate(p)?;
    let t0 = Instant::now();
    let d = &p.design;
    let curves = d.lateral_accel_max_mps2 > 0.0;
    if let Some((k, c)) = equilibrium_shares(p)
        .into_iter()
        .enumerate()
        .find(|(_, c)| *c >= 1.0)
    {
        return Err(ControlError::invalid(
            "design.lateral_accel_max_mps2",
            format!(
                "the cornering equilibrium alone takes {:.1} % of constraint row {} of (24)",
                100.0 * c,
                k + 1
            ),
        ));
    }
    let explicit = explicit_bounds(p);
    let mut columns = vec![Column::Wind];
    if curves {
        columns.push(Column::Jerk);
        if explicit.speed_change > 0.0 {
            columns.push(Column::SpeedChange);
        }
    }
    let unset: Vec<Column> = columns
        .iter()
        .copied()
        .filter(|c| match c {
            Column::Wind => d.wind_bound_n.is_none(),
            Column::Jerk => d.lateral_jerk_bound_mps3.is_none(),
            Column::SpeedChange => false,
        })
        .collect();
    let mut problems = 0u32;
    let tasks: Vec<(f64, Column)> = d
        .tau_1_candidates
        .iter()
        .flat_map(|&t| columns.iter().map(move |&c| (t, c)))
        .collect();
    let caps = par_map(&tasks, |&(tau_1, c)| capacity(p, tau_1, &explicit, c));
    let mut trials: Vec<TauTrial> = d
        .tau_1_candidates
        .iter()
        .map(|&tau_1| TauTrial {
            tau_1,
            ..Default::default()
        })
        .collect();
    let n_cols = columns.len();
    for (k, c) in caps.into_iter().enumerate() {
        let (f, status, _) = c?;
        problems += 1;
        let t = &mut trials[k / n_cols];
        match tasks[k].1 {
            Column::Wind => {
                t.wind_capacity_n = f;
                t.capacity_status = status;
            }
            Column::Jerk => {
                t.jerk_capacity_mps3 = f;
                t.capacity_status += &format!("; jerk: {status}");
            }
            Column::SpeedChange => {
                t.speed_change_capacity = f;
                t.capacity_status += &format!("; speed change: {status}");
            }
        }
    }
    let cap = |t: &TauTrial, c: Column| match c {
        Column::Wind => t.wind_capacity_n,
        Column::Jerk => t.jerk_capacity_mps3,
        Column::SpeedChange => t.speed_change_capacity,
    };
    let bound = |b: &Bounds, c: Column| match c {
        Column::Wind => b.wind_n,
        Column::Jerk => b.jerk_mps3,
        Column::SpeedChange => b.speed_change,
    };
    // The candidate of the largest box: the product of the unset columns' capacities (first on a tie).
    let score = |t: &TauTrial| unset.iter().map(|&c| cap(t, c)).product::<f64>();
    let best_idx = trials
        .iter()
        .enumerate()
        .map(|(i, t)| (i, score(t)))
        .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a })
        .0;
    let fraction = CAPACITY_FRACTION / unset.len().max(1) as f64;
    let mut bounds = explicit;
    for &c in &unset {
        let x = fraction * cap(&trials[best_idx], c);
        match c {
            Column::Wind => bounds.wind_n = x,
            Column::Jerk => bounds.jerk_mps3 = x,
            Column::SpeedChange => bounds.speed_change = x,
        }
    }
    let max_cap = |c: Column| trials.iter().map(|t| cap(t, c)).fold(0.0, f64::max);
    let wind_capacity = max_cap(Column::Wind);
    // An explicit bound at or beyond its capacity at every candidate: infeasible, with the capacity.
    for &c in columns.iter().filter(|c| !unset.contains(*c)) {
        let (b, m) = (bound(&bounds, c), max_cap(c));
        if b < m {
            continue;
        }
        return Err(match c {
            Column::Wind => {
                // Solve the gamma problem anyway at the most capable tau_1 to report the solver's verdict.
                let i = (0..trials.len()).fold(0, |a, i| {
                    if cap(&trials[i], c) > cap(&trials[a], c) {
                        i
                    } else {
                        a
                    }
                });
                let mut at = bounds;
                at.wind_n = b.max(1e-9);
                let solved = solve(&instance(p, trials[i].tau_1, &at, Objective::Gamma))?;
                // The capacity problems are the proof, unless one of them gave up.
                if trials.iter().any(|t| solver_gave_up(&t.capacity_status)) {
                    infeasible_or_solver_failure(
                        trials.iter().map(|t| t.capacity_status.clone()).collect(),
                        b,
                        m,
                    )
                } else {
                    ControlError::Infeasible {
                        solver_status: format!("{:?}", solved.solution.status),
                        wind_bound_n: b,
                        max_wind_bound_n: m,
                    }
                }
            }
            Column::Jerk => ControlError::InfeasibleCurve {
                field: JERK_FIELD.into(),
                bound: b,
                capacity: m,
            },
            Column::SpeedChange => ControlError::InfeasibleCurve {
                field: SPEED_CHANGE_FIELD.into(),
                bound: b,
                capacity: m,
            },
        });
    }
    // Candidates where the bounds are certainly admissible: every explicit bound below its capacity and
    // the unset ones inside the simplex of their capacities (the feasible set is convex and closed
    // downwards: docs/theorem1.md, "Bounds").
    let admissible_at = |t: &TauTrial| {
        let explicit_ok = columns
            .iter()
            .filter(|c| !unset.contains(*c))
            .all(|&c| bound(&bounds, c) < cap(t, c));
        let share: f64 = unset
            .iter()
            .map(|&c| {
                let m = cap(t, c);
                if m > 0.0 {
                    bound(&bounds, c) / m
                } else {
                    f64::INFINITY
                }
            })
            .sum();
        explicit_ok && (unset.is_empty() || share < 1.0)
    };
    let admissible: Vec<f64> = trials
        .iter()
        .filter(|t| admissible_at(t))
        .map(|t| t.tau_1)
        .collect();
    let mut results = par_map(&admissible, |&tau_1| gamma_trial(p, tau_1, &bounds)).into_iter();
    let mut best: Option<Best> = None;
    let mut last_failure = String::new();
    for t in trials.iter_mut() {
        if !admissible_at(t) {
            t.gamma_status = "skipped: capacity below the bounds".into();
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
                bounds.wind_n,
                wind_capacity,
            )
        } else {
            ControlError::VerificationFailed(last_failure)
        });
    };
    let chosen_trial = trials
        .iter()
        .find(|t| t.tau_1 == b.inst.tau_1)
        .expect("the winner is a candidate");
    let chosen = Chosen {
        bounds,
        wind_source: if d.wind_bound_n.is_some() {
            "design"
        } else {
            "capacity"
        },
        jerk_source: match (curves, d.lateral_jerk_bound_mps3) {
            (false, _) => "",
            (true, Some(_)) => "design",
            (true, None) => "capacity",
        },
        wind_capacity,
        jerk_capacity: chosen_trial.jerk_capacity_mps3,
        speed_capacity: chosen_trial.speed_change_capacity,
    };
    Ok(assemble(
        p,
        b,
        trials,
        problems,
        &chosen,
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
    chosen: &Chosen,
    total_seconds: f64,
) -> GainSet {
    let (feedforward_budget_nm, feedback_input_budget_nm) = input_budget(p);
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
        wind_bound_n: chosen.bounds.wind_n,
        wind_bound_source: chosen.wind_source.into(),
        wind_capacity_n: chosen.wind_capacity,
        lateral_accel_max_mps2: p.design.lateral_accel_max_mps2,
        feedforward_budget_nm,
        feedback_input_budget_nm,
        lateral_jerk_bound_mps3: chosen.bounds.jerk_mps3,
        lateral_jerk_bound_source: chosen.jerk_source.into(),
        lateral_jerk_capacity_mps3: chosen.jerk_capacity,
        speed_change_bound: chosen.bounds.speed_change,
        speed_change_capacity: chosen.speed_capacity,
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
            tau2_channels: b.cert.tau_2_channels.clone(),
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
