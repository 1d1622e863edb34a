//! Law-only parameters. The driver-activity normalisation of (11) (`T_d,max`, `sigma_1..3`) maps the
//! driver's torque to `theta_d`, and the weighting (9) (`omega_1..3`, `mu_min`) maps `theta_d` to `mu`;
//! Theorem 1 never sees either: its data are the vertex models (12)-(13), built from the vehicle, the
//! driver-model gains `K_d1`, `K_d2` of (4)-(7) and the design spec (the premise box `[mu_lo, mu_hi]`
//! among it), and its certificate holds for every `mu` in the premise box whatever maps `theta_d` to it
//! (validation checks that (9) stays in the box). The aerodynamic drag coefficients enter only the
//! simulator, not the model (1).
//!
//! So two problems that differ only there have the same Theorem 1 solution: the gain set of one is that
//! of the other with those parameters replaced ([`with_law_parameters`]), and [`theorem_problem`] names
//! the one problem a synthesis needs to solve for all of them.

use crate::error::ControlError;
use crate::gainset::GainSet;
use crate::params::{DriverParams, Problem, VehicleParams, WeightingParams};
use crate::validate::validate;

/// `p` with the law-only parameters at their defaults: the activity parameters of (11), the drag
/// coefficients, and the weighting (9) — unless the default weighting leaves `p`'s premise range
/// `[mu_lo, mu_hi]`, in which case `p`'s is kept so that the problem stays valid. The problem Theorem 1
/// actually solves; every other field (new ones included) is kept.
pub fn theorem_problem(p: &Problem) -> Problem {
    let d = DriverParams::default();
    let v = VehicleParams::default();
    let mut out = p.clone();
    out.driver.max_torque_nm = d.max_torque_nm;
    out.driver.sigma_1 = d.sigma_1;
    out.driver.sigma_2 = d.sigma_2;
    out.driver.sigma_3 = d.sigma_3;
    out.vehicle.drag_coefficient_x = v.drag_coefficient_x;
    out.vehicle.drag_coefficient_y = v.drag_coefficient_y;
    let mut with_default_weighting = out.clone();
    with_default_weighting.design.weighting = WeightingParams::default();
    if validate(&with_default_weighting).is_ok() {
        out = with_default_weighting;
    }
    out
}

/// Whether `a` and `b` have the same Theorem 1 data (they differ at most in law-only parameters).
pub fn same_theorem(a: &Problem, b: &Problem) -> bool {
    theorem_problem(a) == theorem_problem(b)
}

/// The gain set of `g`'s problem with the law-only parameters (activity, weighting, drag) of `p`,
/// which must have the same Theorem 1 data ([`same_theorem`]). Everything the synthesis computed is
/// kept; the problem becomes `p`; the id is cleared (it is `p`'s, which the caller derives).
pub fn with_law_parameters(g: &GainSet, p: &Problem) -> Result<GainSet, ControlError> {
    if !same_theorem(&g.problem, p) {
        return Err(ControlError::invalid(
            "problem",
            "differs from the gain set's in Theorem 1 data: synthesise instead of retargeting",
        ));
    }
    validate(p)?;
    let mut out = g.clone();
    out.problem = p.clone();
    out.id.clear();
    Ok(out)
}

/// The gain set of `g`'s problem with the driver parameters `driver`, which must keep `K_d1` and `K_d2`
/// (they enter Theorem 1). Everything the synthesis computed is kept; the id is cleared (it is the new
/// problem's, which the caller derives).
pub fn with_activity(g: &GainSet, driver: &DriverParams) -> Result<GainSet, ControlError> {
    let d = &g.problem.driver;
    if d.k_d1_nm_per_rad != driver.k_d1_nm_per_rad || d.k_d2_nm_per_rad != driver.k_d2_nm_per_rad {
        return Err(ControlError::invalid(
            "driver.k_d1_nm_per_rad",
            "and k_d2_nm_per_rad enter Theorem 1: synthesise instead of retargeting",
        ));
    }
    let mut out = g.clone();
    out.problem.driver = *driver;
    validate(&out.problem)?;
    out.id.clear();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn theorem_problem_resets_only_the_activity_parameters() {
        let mut p = Problem::default();
        p.driver.max_torque_nm = 18.0;
        p.driver.sigma_2 = 4.0;
        p.vehicle.mass_kg = 1800.0;
        let t = theorem_problem(&p);
        assert_eq!(t.driver, DriverParams::default());
        assert_eq!(t.vehicle.mass_kg, 1800.0);
        assert!(same_theorem(&p, &t));
        let mut q = p.clone();
        q.driver.k_d1_nm_per_rad = 20.0;
        assert!(!same_theorem(&p, &q));
    }

    #[test]
    fn drag_and_weighting_are_law_only_and_retarget() {
        let base = Problem::default();
        let mut p = base.clone();
        p.vehicle.drag_coefficient_x = 0.5;
        p.vehicle.drag_coefficient_y = 0.1;
        p.design.weighting.omega_1 = 0.4;
        p.driver.sigma_1 = 2.5;
        assert_eq!(theorem_problem(&p), base);
        assert!(same_theorem(&p, &base));
        let g = GainSet {
            problem: base.clone(),
            gamma: 0.05,
            ..Default::default()
        };
        let r = with_law_parameters(&g, &p).unwrap();
        assert_eq!(r.problem, p);
        assert_eq!(r.gamma, 0.05);
        // Theorem 1 data (here the premise box) are refused.
        let mut q = p.clone();
        q.design.mu_hi = 1.5;
        assert!(with_law_parameters(&g, &q).is_err());
        // A premise box the default weighting leaves: the problem's weighting is kept, and valid.
        let mut n = Problem::default();
        n.design.mu_lo = 0.3;
        n.design.weighting.mu_min = 0.3;
        n.design.weighting.omega_1 = 0.5;
        assert_eq!(validate(&n), Ok(()));
        let t = theorem_problem(&n);
        assert_eq!(t.design.weighting, n.design.weighting);
        assert_eq!(validate(&t), Ok(()));
        assert_eq!(theorem_problem(&t), t, "idempotent");
    }

    #[test]
    fn with_activity_keeps_the_solution_and_refuses_theorem_data() {
        let g = GainSet {
            id: "abc".into(),
            gamma: 0.05,
            ..Default::default()
        };
        let mut d = DriverParams {
            max_torque_nm: 18.0,
            ..Default::default()
        };
        let r = with_activity(&g, &d).unwrap();
        assert_eq!(r.problem.driver.max_torque_nm, 18.0);
        assert_eq!(r.gamma, 0.05);
        assert!(r.id.is_empty());
        d.k_d2_nm_per_rad = 2.0;
        assert!(with_activity(&g, &d).is_err());
        let bad = DriverParams {
            max_torque_nm: -1.0,
            ..Default::default()
        };
        assert!(with_activity(&g, &bad).is_err());
    }
}
