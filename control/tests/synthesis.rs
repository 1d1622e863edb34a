//! Synthesis end to end: feasibility as ERRATA reports it, and a verification that rejects what it must.

use std::sync::OnceLock;

use dsas_control::synthesis::instance;
use dsas_control::theorem1::{gains, solve, Certificate, Instance, Objective};
use dsas_control::verify::verify;
use dsas_control::{synthesize, ControlError, Problem};

fn cheap() -> Problem {
    let mut p = Problem::default();
    p.design.tau_1_candidates = vec![0.5];
    p
}

/// One solved instance (tau_1 = 0.5, 100 N) shared by the tests of this file.
fn solved() -> &'static (Instance, Certificate) {
    static S: OnceLock<(Instance, Certificate)> = OnceLock::new();
    S.get_or_init(|| {
        let inst = instance(&cheap(), 0.5, 100.0, Objective::Gamma);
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
