//! Law-only parameters. The driver-activity normalisation of (11) (`T_d,max`, `sigma_1..3`) maps the
//! driver's torque to `theta_d`, and through (9) to `mu`; Theorem 1 never sees it: its data are the vertex
//! models (12)-(13), built from the vehicle, the driver-model gains `K_d1`, `K_d2` of (4)-(7) and the
//! design spec, and its certificate holds for every `mu` in the premise box whatever maps `theta_d` to it.
//!
//! So two problems that differ only there have the same Theorem 1 solution: the gain set of one is that
//! of the other with the activity parameters replaced ([`with_activity`]), and [`theorem_problem`] names
//! the one problem a synthesis needs to solve for all of them.

use crate::error::ControlError;
use crate::gainset::GainSet;
use crate::params::{DriverParams, Problem};
use crate::validate::validate;

/// `p` with the activity parameters of (11) at their defaults: the problem Theorem 1 actually solves.
pub fn theorem_problem(p: &Problem) -> Problem {
    let d = DriverParams::default();
    let mut out = p.clone();
    out.driver.max_torque_nm = d.max_torque_nm;
    out.driver.sigma_1 = d.sigma_1;
    out.driver.sigma_2 = d.sigma_2;
    out.driver.sigma_3 = d.sigma_3;
    out
}

/// Whether `a` and `b` have the same Theorem 1 data (they differ at most in the activity parameters).
pub fn same_theorem(a: &Problem, b: &Problem) -> bool {
    theorem_problem(a) == theorem_problem(b)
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
