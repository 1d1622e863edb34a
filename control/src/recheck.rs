//! Checking a gain set that someone else synthesised (a peer replica, a file): its certificate is taken
//! back to a Theorem 1 [`Certificate`] and run through the same independent [`verify`] that the synthesis
//! runs before a gain set is ever stored — every LMI (17)-(21) re-assembled from the certificate, the
//! ellipsoid inside the polyhedron (16), the frozen closed loop Hurwitz — and the law it serves (the gains
//! `K_i` and `P`) must be the one the certificate yields by (22): `K_i = V_i X^-1`, `P = X^-1`.
//!
//! What is not re-derived: the `tau_1` search and the wind capacity (they would be the synthesis itself).
//! The guarantee does not depend on them: a certificate that verifies at `tau_1` and the stated wind bound
//! proves the bounds of Theorem 1 for that wind bound. Only their consistency with the problem is checked
//! (`tau_1` one of the candidates; the wind bound the design's, or [`CAPACITY_FRACTION`] of the stated
//! capacity).

use nalgebra::{Matrix6, RowVector6};

use crate::error::ControlError;
use crate::gainset::{GainSet, Matrix};
use crate::polytope::R;
use crate::synthesis::{instance, ALGORITHM_VERSION, CAPACITY_FRACTION};
use crate::theorem1::{gains, Certificate, Objective};
use crate::validate::validate;
use crate::verify::{verify, Verification};

/// Relative tolerance between the served `K_i`, `P` and those (22) yields from the certificate. The same
/// build computes them bit for bit; the tolerance only admits another compiler's rounding.
pub const LAW_TOLERANCE: f64 = 1e-9;

fn refuse(why: impl Into<String>) -> ControlError {
    ControlError::VerificationFailed(why.into())
}

fn rows(m: &Matrix, name: &str) -> Result<[RowVector6<f64>; R], ControlError> {
    if m.rows as usize != R || m.cols != 6 || m.data.len() != R * 6 {
        return Err(refuse(format!(
            "certificate.{name}: expected {R} x 6, got {} x {} ({} values)",
            m.rows,
            m.cols,
            m.data.len()
        )));
    }
    Ok(std::array::from_fn(|i| {
        RowVector6::from_fn(|_, j| m.data[i * 6 + j])
    }))
}

fn per_rule(v: &[f64], name: &str) -> Result<[f64; R], ControlError> {
    <[f64; R]>::try_from(v).map_err(|_| {
        refuse(format!(
            "certificate.{name}: expected {R} values, got {}",
            v.len()
        ))
    })
}

fn square6(m: &Matrix, name: &str) -> Result<Matrix6<f64>, ControlError> {
    if m.rows != 6 || m.cols != 6 || m.data.len() != 36 {
        return Err(refuse(format!(
            "{name}: expected 6 x 6, got {} x {} ({} values)",
            m.rows,
            m.cols,
            m.data.len()
        )));
    }
    Ok(Matrix6::from_fn(|i, j| m.data[i * 6 + j]))
}

/// The Theorem 1 certificate carried by `g`.
pub fn certificate(g: &GainSet) -> Result<Certificate, ControlError> {
    let c = &g.certificate;
    let cert = Certificate {
        x: square6(&c.x, "certificate.x")?,
        s: per_rule(&c.s, "s")?,
        v: rows(&c.v, "v")?,
        w: rows(&c.w, "w")?,
        x21: rows(&c.x21, "x21")?,
        x22: per_rule(&c.x22, "x22")?,
        x23: per_rule(&c.x23, "x23")?,
        x31: rows(&c.x31, "x31")?,
        x32: per_rule(&c.x32, "x32")?,
        x33: per_rule(&c.x33, "x33")?,
        tau_2: c.tau2,
        gamma: Some(c.gamma),
    };
    Ok(cert)
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= LAW_TOLERANCE * a.abs().max(b.abs()).max(1.0)
}

/// Check `g` from its own certificate (module doc). `Ok` with the verification's measurements when every
/// check passes; otherwise [`ControlError::VerificationFailed`] (or the problem's
/// [`ControlError::InvalidField`]) saying what does not hold. The id is not checked here: it is the
/// content address of `g.problem`, derived by the API crate.
pub fn recheck(g: &GainSet) -> Result<Verification, ControlError> {
    let p = &g.problem;
    validate(p)?;
    if g.algorithm_version != ALGORITHM_VERSION {
        return Err(refuse(format!(
            "algorithm_version {:?} is not this build's {ALGORITHM_VERSION:?}",
            g.algorithm_version
        )));
    }
    if !p.design.tau_1_candidates.contains(&g.tau1) {
        return Err(refuse(format!(
            "tau1 = {} is not one of the problem's candidates {:?}",
            g.tau1, p.design.tau_1_candidates
        )));
    }
    let wind_ok = match p.design.wind_bound_n {
        Some(f) => g.wind_bound_n == f && g.wind_bound_source == "design",
        None => {
            g.wind_bound_n == CAPACITY_FRACTION * g.wind_capacity_n
                && g.wind_bound_source == "capacity"
        }
    };
    if !wind_ok || !(g.wind_bound_n.is_finite() && g.wind_bound_n > 0.0) {
        return Err(refuse(format!(
            "wind_bound_n = {} ({}) does not follow from the design (wind bound {:?}, capacity {})",
            g.wind_bound_n, g.wind_bound_source, p.design.wind_bound_n, g.wind_capacity_n
        )));
    }
    let cert = certificate(g)?;
    if cert.gamma != Some(g.gamma) || cert.tau_2 != g.tau2 || g.output_bound != g.gamma.sqrt() {
        return Err(refuse(
            "gamma, tau2 or output_bound differ from the certificate's",
        ));
    }
    let inst = instance(p, g.tau1, g.wind_bound_n, Objective::Gamma);
    let served_k = rows(&g.gains, "gains").map_err(|_| refuse("gains: expected 8 x 6"))?;
    let served_p = square6(&g.lyapunov_p, "lyapunov_p")?;
    let (k, pm) = gains(&cert, &inst.d)?;
    let k_ok = (0..R).all(|i| (0..6).all(|j| close(served_k[i][j], k[i][j])));
    let p_ok = (0..6).all(|i| (0..6).all(|j| close(served_p[(i, j)], pm[(i, j)])));
    if !(k_ok && p_ok) {
        return Err(refuse(
            "the gains or P served are not the certificate's K_i = V_i X^-1, P = X^-1 (22)",
        ));
    }
    // The frozen-loop check runs on the gains that will be served.
    let v = verify(&inst, &p.vehicle, &p.driver, &cert, &served_k);
    if !v.passed {
        return Err(refuse(v.failures.join("; ")));
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Problem;
    use std::sync::OnceLock;

    /// The one-candidate design (two conic solves), synthesised once for these tests.
    fn solved() -> &'static GainSet {
        static G: OnceLock<GainSet> = OnceLock::new();
        G.get_or_init(|| {
            let mut p = Problem::default();
            p.design.tau_1_candidates = vec![0.5];
            crate::synthesize(&p).expect("the cheap design synthesises")
        })
    }

    #[test]
    fn a_synthesised_gain_set_passes_and_measures_what_the_synthesis_measured() {
        let g = solved();
        let v = recheck(g).expect("recheck");
        assert_eq!(v, g.verification);
    }

    #[test]
    fn a_tampered_gain_set_is_refused_with_the_reason() {
        let g = solved();
        let expect = |g: &GainSet, what: &str| {
            let e = recheck(g).expect_err(what).to_string();
            assert!(e.contains(what), "{what}: {e}");
        };
        let mut t = g.clone();
        t.gains.data[3] *= 1.01;
        expect(&t, "the gains or P served");
        let mut t = g.clone();
        t.lyapunov_p.data[0] *= 1.0 + 1e-6;
        expect(&t, "the gains or P served");
        // A certificate scaled consistently with its gains still must satisfy the LMIs.
        let mut t = g.clone();
        for x in &mut t.certificate.x.data {
            *x *= 40.0;
        }
        for x in &mut t.certificate.v.data {
            *x *= 40.0;
        }
        let (k, pm) = gains(&certificate(&t).unwrap(), &t.problem.design.state_scaling).unwrap();
        t.gains = Matrix::from_fn(R, 6, |i, j| k[i][j]);
        t.lyapunov_p = Matrix::from_fn(6, 6, |i, j| pm[(i, j)]);
        expect(&t, "solution failed verification");
        let mut t = g.clone();
        t.tau1 = 0.8;
        expect(&t, "candidates");
        let mut t = g.clone();
        t.wind_bound_n *= 1.5;
        expect(&t, "wind_bound_n");
        let mut t = g.clone();
        t.gamma *= 0.5;
        expect(&t, "gamma");
        let mut t = g.clone();
        t.certificate.s.pop();
        expect(&t, "certificate.s");
        let mut t = g.clone();
        t.algorithm_version = "dsas-theorem1/1".into();
        expect(&t, "algorithm_version");
        let mut t = g.clone();
        t.problem.vehicle.mass_kg = -1.0;
        assert!(matches!(
            recheck(&t),
            Err(ControlError::InvalidField { .. })
        ));
    }
}
