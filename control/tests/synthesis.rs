//! Synthesis end to end: feasibility as ERRATA reports it, and a verification that rejects what it must.

use std::sync::OnceLock;

use dsas_control::synthesis::{instance, Bounds};
use dsas_control::theorem1::{gains, solve, Certificate, Instance, Objective};
use dsas_control::verify::verify;
use dsas_control::{synthesize, ControlError, Problem};

/// The wind-only problem (straight roads: `lateral_accel_max_mps2 = 0`), one candidate.
fn cheap() -> Problem {
    let mut p = Problem::default();
    p.design.tau_1_candidates = vec![0.5];
    p.design.lateral_accel_max_mps2 = 0.0;
    p
}

fn wind(f: f64) -> Bounds {
    Bounds {
        wind_n: f,
        ..Default::default()
    }
}

/// One solved instance (tau_1 = 0.5, 100 N) shared by the tests of this file.
fn solved() -> &'static (Instance, Certificate) {
    static S: OnceLock<(Instance, Certificate)> = OnceLock::new();
    S.get_or_init(|| {
        let inst = instance(&cheap(), 0.5, &wind(100.0), Objective::Gamma);
        let s = solve(&inst).unwrap();
        (
            inst,
            s.certificate.expect("tau_1 = 0.5 at 100 N is feasible"),
        )
    })
}

#[test]
fn the_papers_1200_n_wind_bound_is_infeasible_and_says_how_much_is_admissible() {
    let mut p = cheap();
    p.design.wind_bound_n = Some(1200.0);
    match synthesize(&p) {
        Err(ControlError::Infeasible {
            solver_status,
            wind_bound_n,
            max_wind_bound_n,
        }) => {
            assert_eq!(wind_bound_n, 1200.0);
            assert!(
                (150.0..250.0).contains(&max_wind_bound_n),
                "capacity {max_wind_bound_n}"
            );
            assert!(
                !solver_status.is_empty() && solver_status != "Solved",
                "{solver_status}"
            );
        }
        other => panic!("expected Infeasible, got {other:?}"),
    }
}

#[test]
fn a_solved_certificate_verifies() {
    let (inst, cert) = solved();
    let p = cheap();
    let (k, pm) = gains(cert, &inst.d).unwrap();
    let v = verify(inst, &p.vehicle, &p.driver, cert, &k);
    assert!(v.passed, "{:?}", v.failures);
    assert!(v.closed_loop_max_real_eigenvalue < 0.0);
    assert!(v.max_h_x_h <= 1.0);
    // P = X^-1 to round-off.
    let err = (pm * cert.x - nalgebra::Matrix6::identity()).abs().max();
    assert!(err < 1e-6, "P X - I = {err}");
}

#[test]
fn verification_rejects_perturbed_certificates() {
    let (inst, cert) = solved();
    let p = cheap();
    let check = |c: &Certificate| {
        let (k, _) = gains(c, &inst.d).unwrap();
        verify(inst, &p.vehicle, &p.driver, c, &k)
    };
    // Larger gains: the input bound (17) or the stability LMIs (21) must break.
    let mut c = cert.clone();
    c.v.iter_mut().for_each(|v| *v *= 3.0);
    let v = check(&c);
    assert!(
        !v.passed && !v.failures.is_empty(),
        "tripled V passed verification"
    );

    // A claimed decay rate it cannot have: tau_2 above tau_1 / rho breaks (19).
    let mut c = cert.clone();
    c.tau_2 = 0.6;
    assert!(check(&c).failures.iter().any(|f| f.starts_with("(19)")));

    // A gamma below lambda_max(C X C^T) breaks (20).
    let mut c = cert.clone();
    c.gamma = Some(cert.x[(3, 3)] * 0.5);
    assert!(check(&c).failures.iter().any(|f| f.starts_with("(20)")));

    // An ellipsoid grown past the constraints breaks (18) and E(P) in (16).
    let mut c = cert.clone();
    c.x *= 2.0;
    let v = check(&c);
    assert!(
        v.failures.iter().any(|f| f.starts_with("(18)")),
        "{:?}",
        v.failures
    );
    assert!(v.max_h_x_h > 1.0);
}

/// `lateral_accel_max_mps2 = 0` is the problem of `dsas-theorem1/2`: the instance is exactly the wind-only
/// one (no channels, the same rows of (24) and `u_max`), and the default design solved by this code gives
/// the gamma, wind bound and `tau_1` of the gain set `dsas-theorem1/2` produced (the client's scenario
/// fixture before the curves, made on another machine; kept in `tests/fixtures`) to 1e-4 relative. Not
/// closer, and not the gains: the solver's floating-point path depends on the CPU (OpenBLAS kernels), and
/// the same code of `dsas-theorem1/2` gives gamma 0.054586802 here against the fixture's 0.054587078
/// (5.1e-6), with gains that differ by up to 0.58 (-594.85 against -594.27: the optimum is flat in them).
/// On one machine the results are reproducible bit for bit (the scenario fixtures rely on it).
#[test]
fn straight_roads_only_is_the_previous_algorithm() {
    let old: dsas_control::GainSet = serde_json::from_str(include_str!(
        "fixtures/dsas-theorem1-2-default-gain-set.json"
    ))
    .unwrap();
    assert_eq!(old.algorithm_version, "dsas-theorem1/2");
    let mut p = Problem::default();
    p.design.lateral_accel_max_mps2 = 0.0;
    let inst = instance(&p, 0.5, &wind(old.wind_bound_n), Objective::Gamma);
    assert!(inst.channels.is_empty());
    assert_eq!(inst.u_max, p.design.u_max_nm);
    assert_eq!(inst.h, dsas_control::synthesis::constraint_rows(&p));
    let g = synthesize(&p).unwrap();
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1e-300);
    assert!(
        rel(g.gamma, old.gamma) < 1e-4,
        "{} vs {}",
        g.gamma,
        old.gamma
    );
    assert!(rel(g.wind_bound_n, old.wind_bound_n) < 1e-4);
    assert_eq!(g.tau1, old.tau1);
    assert_eq!(
        (g.feedforward_budget_nm, g.lateral_jerk_bound_mps3),
        (0.0, 0.0)
    );
}

/// The curve design (one candidate): the budget split, the channels at their default shares of the
/// capacities, the whole gain set re-verified from its own data, and an explicit jerk bound beyond the
/// capacity refused with the capacity.
#[test]
fn curves_split_the_budget_and_cover_the_jerk_as_far_as_the_capacity() {
    let mut p = Problem::default();
    p.design.tau_1_candidates = vec![0.5];
    p.design.lateral_accel_max_mps2 = 1.25;
    let g = synthesize(&p).unwrap();
    assert!(g.verification.passed, "{:?}", g.verification.failures);
    assert_eq!(g.lateral_accel_max_mps2, 1.25);
    assert!((8.0..10.0).contains(&g.feedforward_budget_nm));
    let u_fb = p.design.u_max_nm - g.feedforward_budget_nm / p.design.mu_hi;
    assert_eq!(g.feedback_input_budget_nm, u_fb);
    assert_eq!(g.speed_change_bound, 0.05 * 1.25);
    assert_eq!(g.lateral_jerk_bound_source, "capacity");
    let t = &g.solver.trials[0];
    assert!(t.jerk_capacity_mps3 > 0.0 && t.speed_change_capacity > g.speed_change_bound);
    assert!((g.lateral_jerk_bound_mps3 - 0.475 * t.jerk_capacity_mps3).abs() < 1e-12);
    assert!((g.wind_bound_n - 0.475 * t.wind_capacity_n).abs() < 1e-9);
    assert_eq!(g.certificate.tau2_channels.len(), 2);
    let v = dsas_control::verify::verify_gain_set(&g).unwrap();
    assert!(v.passed, "{:?}", v.failures);
    assert!(v.gain_consistency_22 < 1e-9, "{}", v.gain_consistency_22);
    println!(
        "curves: gamma {:.6e}, wind {:.2} N (capacity {:.2}), jerk {:.4} m/s^3 (capacity {:.4}), \
         speed change {:.4} (capacity {:.4}), F {:.3} N m, u_fb {:.3} N m",
        g.gamma,
        g.wind_bound_n,
        t.wind_capacity_n,
        g.lateral_jerk_bound_mps3,
        t.jerk_capacity_mps3,
        g.speed_change_bound,
        t.speed_change_capacity,
        g.feedforward_budget_nm,
        g.feedback_input_budget_nm
    );

    // A gain set whose jerk bound is raised beyond what the certificate covers no longer verifies.
    let mut bad = g.clone();
    bad.lateral_jerk_bound_mps3 = 3.0 * t.jerk_capacity_mps3;
    assert!(!dsas_control::verify::verify_gain_set(&bad).unwrap().passed);
    // So does one that serves a P other than X^-1 (the Step's x'Px: off by 0.1 % in one entry, or NaN
    // there), or another gamma.
    type Spoil = fn(&mut dsas_control::GainSet);
    let spoiled: [(&str, Spoil); 3] = [
        ("(16)", |b| b.lyapunov_p.data[7] *= 1.001),
        ("(16)", |b| b.lyapunov_p.data[7] = f64::NAN),
        ("gamma", |b| b.gamma *= 0.5),
    ];
    for (first_failure, spoil) in spoiled {
        let mut bad = g.clone();
        spoil(&mut bad);
        let v = dsas_control::verify::verify_gain_set(&bad).unwrap();
        assert!(
            !v.passed && v.failures[0].starts_with(first_failure),
            "{:?}",
            v.failures
        );
    }

    p.design.lateral_jerk_bound_mps3 = Some(1.5 * t.jerk_capacity_mps3);
    match synthesize(&p) {
        Err(ControlError::InfeasibleCurve {
            field,
            bound,
            capacity,
        }) => {
            assert_eq!(field, "design.lateral_jerk_bound_mps3");
            assert_eq!(bound, 1.5 * t.jerk_capacity_mps3);
            // The capacity with the wind unset (0) exceeds the one next to the designed wind.
            assert!(capacity >= t.jerk_capacity_mps3 * 0.999, "{capacity}");
        }
        other => panic!("expected InfeasibleCurve, got {other:?}"),
    }
}
