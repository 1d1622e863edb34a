//! Validation of a [`Problem`]: every field finite, positive where physical, ranges ordered. Errors name
//! the field by its protobuf path (`vehicle.mass_kg`).

use crate::error::ControlError;
use crate::params::Problem;
use crate::weighting::mu;

/// `x` for an error message: plain for ordinary magnitudes, scientific (`1e300`, `5e-324`) for very
/// large or very small ones, which plain formatting writes with hundreds of digits.
pub fn compact(x: f64) -> String {
    let a = x.abs();
    if x.is_finite() && a != 0.0 && !(1e-4..1e7).contains(&a) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

fn positive(field: &str, x: f64) -> Result<(), ControlError> {
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        Err(ControlError::invalid(
            field,
            format!("must be finite and > 0 (got {})", compact(x)),
        ))
    }
}

fn non_negative(field: &str, x: f64) -> Result<(), ControlError> {
    if x.is_finite() && x >= 0.0 {
        Ok(())
    } else {
        Err(ControlError::invalid(
            field,
            format!("must be finite and >= 0 (got {})", compact(x)),
        ))
    }
}

fn finite(field: &str, x: f64) -> Result<(), ControlError> {
    if x.is_finite() {
        Ok(())
    } else {
        Err(ControlError::invalid(
            field,
            format!("must be finite (got {})", compact(x)),
        ))
    }
}

/// Physically plausible ranges of the problem's parameters, `(field, min, max, unit)`, inclusive:
/// generous (from a small car to a heavy truck, from a sluggish to a twitchy driver), meant to turn
/// away values no vehicle has (a front axle 5e-324 m from the centre of gravity, a negative wind arm),
/// not to judge a design. Checked after the domain checks by [`plausible`].
pub const PLAUSIBLE_RANGES: &[(&str, f64, f64, &str)] = &[
    ("vehicle.mass_kg", 200.0, 60_000.0, "kg"),
    ("vehicle.front_axle_distance_m", 0.2, 10.0, "m"),
    ("vehicle.rear_axle_distance_m", 0.2, 10.0, "m"),
    ("vehicle.wind_arm_m", 0.0, 10.0, "m"),
    ("vehicle.look_ahead_m", 0.5, 100.0, "m"),
    ("vehicle.tire_contact_length_m", 0.01, 1.0, "m"),
    ("vehicle.yaw_inertia_kg_m2", 50.0, 1e6, "kg m^2"),
    ("vehicle.steering_inertia_kg_m2", 1e-3, 10.0, "kg m^2"),
    ("vehicle.steering_ratio", 1.0, 100.0, ""),
    (
        "vehicle.steering_damping_nms_per_rad",
        1e-2,
        1e3,
        "N m s/rad",
    ),
    (
        "vehicle.front_cornering_stiffness_n_per_rad",
        1e3,
        2e6,
        "N/rad",
    ),
    (
        "vehicle.rear_cornering_stiffness_n_per_rad",
        1e3,
        2e6,
        "N/rad",
    ),
    ("vehicle.drag_coefficient_x", 0.0, 5.0, ""),
    ("vehicle.drag_coefficient_y", 0.0, 5.0, ""),
    ("vehicle.time_to_tangent_s", 0.01, 10.0, "s"),
    ("vehicle.preview_time_s", 0.01, 10.0, "s"),
    ("driver.k_d1_nm_per_rad", 0.0, 1e4, "N m/rad"),
    ("driver.k_d2_nm_per_rad", 0.0, 1e4, "N m/rad"),
    ("driver.max_torque_nm", 0.1, 200.0, "N m"),
    ("design.speed_min_mps", 0.1, 120.0, "m/s"),
    ("design.speed_max_mps", 0.1, 120.0, "m/s"),
    ("design.u_max_nm", 0.1, 200.0, "N m"),
];

/// The [`PLAUSIBLE_RANGES`] fields of a problem, written once for shared (`&`) and mutable (`&mut`)
/// access: `Some(reference)`, or `None` for a field without one.
macro_rules! plausible_field {
    ($p:expr, $field:expr, $($borrow:tt)*) => {
        match $field {
            "vehicle.mass_kg" => $($borrow)* $p.vehicle.mass_kg,
            "vehicle.front_axle_distance_m" => $($borrow)* $p.vehicle.front_axle_distance_m,
            "vehicle.rear_axle_distance_m" => $($borrow)* $p.vehicle.rear_axle_distance_m,
            "vehicle.wind_arm_m" => $($borrow)* $p.vehicle.wind_arm_m,
            "vehicle.look_ahead_m" => $($borrow)* $p.vehicle.look_ahead_m,
            "vehicle.tire_contact_length_m" => $($borrow)* $p.vehicle.tire_contact_length_m,
            "vehicle.yaw_inertia_kg_m2" => $($borrow)* $p.vehicle.yaw_inertia_kg_m2,
            "vehicle.steering_inertia_kg_m2" => $($borrow)* $p.vehicle.steering_inertia_kg_m2,
            "vehicle.steering_ratio" => $($borrow)* $p.vehicle.steering_ratio,
            "vehicle.steering_damping_nms_per_rad" => $($borrow)* $p.vehicle.steering_damping_nms_per_rad,
            "vehicle.front_cornering_stiffness_n_per_rad" => $($borrow)* $p.vehicle.front_cornering_stiffness_n_per_rad,
            "vehicle.rear_cornering_stiffness_n_per_rad" => $($borrow)* $p.vehicle.rear_cornering_stiffness_n_per_rad,
            "vehicle.drag_coefficient_x" => $($borrow)* $p.vehicle.drag_coefficient_x,
            "vehicle.drag_coefficient_y" => $($borrow)* $p.vehicle.drag_coefficient_y,
            "vehicle.time_to_tangent_s" => $($borrow)* $p.vehicle.time_to_tangent_s,
            "vehicle.preview_time_s" => $($borrow)* $p.vehicle.preview_time_s,
            "driver.k_d1_nm_per_rad" => $($borrow)* $p.driver.k_d1_nm_per_rad,
            "driver.k_d2_nm_per_rad" => $($borrow)* $p.driver.k_d2_nm_per_rad,
            "driver.max_torque_nm" => $($borrow)* $p.driver.max_torque_nm,
            "design.speed_min_mps" => $($borrow)* $p.design.speed_min_mps,
            "design.speed_max_mps" => $($borrow)* $p.design.speed_max_mps,
            "design.u_max_nm" => $($borrow)* $p.design.u_max_nm,
            _ => None?,
        }
    };
}

/// The value of the [`PLAUSIBLE_RANGES`] field `field` in `p`.
fn plausible_value(p: &Problem, field: &str) -> Option<f64> {
    Some(*plausible_field!(p, field, &))
}

/// Check the [`PLAUSIBLE_RANGES`] (the error names the field, the range and the value).
pub fn plausible(p: &Problem) -> Result<(), ControlError> {
    PLAUSIBLE_RANGES
        .iter()
        .try_for_each(|&(field, ..)| plausible_field(p, field))
}

/// Check the [`PLAUSIBLE_RANGES`] entry of `field` (none: nothing to check).
fn plausible_field(p: &Problem, field: &str) -> Result<(), ControlError> {
    for &(f, lo, hi, unit) in PLAUSIBLE_RANGES.iter().filter(|r| r.0 == field) {
        let Some(x) = plausible_value(p, f) else {
            continue;
        };
        if !(lo..=hi).contains(&x) {
            let unit = if unit.is_empty() {
                String::new()
            } else {
                format!(" {unit}")
            };
            return Err(ControlError::invalid(
                field,
                format!(
                    "must be within [{}, {}]{unit}, the physically plausible range (got {})",
                    compact(lo),
                    compact(hi),
                    compact(x)
                ),
            ));
        }
    }
    Ok(())
}

/// Largest number of `tau_1` candidates a request may carry (each costs two SDP solves).
pub const MAX_TAU_1_CANDIDATES: usize = 16;

/// Check every field of `p`.
pub fn validate(p: &Problem) -> Result<(), ControlError> {
    let v = &p.vehicle;
    for (f, x) in [
        ("vehicle.mass_kg", v.mass_kg),
        ("vehicle.front_axle_distance_m", v.front_axle_distance_m),
        ("vehicle.rear_axle_distance_m", v.rear_axle_distance_m),
        ("vehicle.look_ahead_m", v.look_ahead_m),
        ("vehicle.tire_contact_length_m", v.tire_contact_length_m),
        ("vehicle.yaw_inertia_kg_m2", v.yaw_inertia_kg_m2),
        ("vehicle.steering_inertia_kg_m2", v.steering_inertia_kg_m2),
        ("vehicle.steering_ratio", v.steering_ratio),
        (
            "vehicle.steering_damping_nms_per_rad",
            v.steering_damping_nms_per_rad,
        ),
        (
            "vehicle.front_cornering_stiffness_n_per_rad",
            v.front_cornering_stiffness_n_per_rad,
        ),
        (
            "vehicle.rear_cornering_stiffness_n_per_rad",
            v.rear_cornering_stiffness_n_per_rad,
        ),
        ("vehicle.time_to_tangent_s", v.time_to_tangent_s),
        ("vehicle.preview_time_s", v.preview_time_s),
    ] {
        positive(f, x)?;
    }
    finite("vehicle.wind_arm_m", v.wind_arm_m)?;
    non_negative("vehicle.drag_coefficient_x", v.drag_coefficient_x)?;
    non_negative("vehicle.drag_coefficient_y", v.drag_coefficient_y)?;

    let d = &p.driver;
    non_negative("driver.k_d1_nm_per_rad", d.k_d1_nm_per_rad)?;
    non_negative("driver.k_d2_nm_per_rad", d.k_d2_nm_per_rad)?;
    positive("driver.max_torque_nm", d.max_torque_nm)?;
    positive("driver.sigma_1", d.sigma_1)?;
    positive("driver.sigma_2", d.sigma_2)?;
    positive("driver.sigma_3", d.sigma_3)?;

    let s = &p.design;
    positive("design.speed_min_mps", s.speed_min_mps)?;
    positive("design.speed_max_mps", s.speed_max_mps)?;
    // A speed outside its plausible range is named before the order of the two is judged.
    plausible_field(p, "design.speed_min_mps")?;
    plausible_field(p, "design.speed_max_mps")?;
    if s.speed_max_mps <= s.speed_min_mps {
        return Err(ControlError::invalid(
            "design.speed_max_mps",
            "must be > design.speed_min_mps",
        ));
    }
    positive("design.mu_lo", s.mu_lo)?;
    positive("design.mu_hi", s.mu_hi)?;
    if s.mu_hi <= s.mu_lo {
        return Err(ControlError::invalid(
            "design.mu_hi",
            "must be > design.mu_lo",
        ));
    }
    positive("design.u_max_nm", s.u_max_nm)?;
    if let Some(w) = s.wind_bound_n {
        positive("design.wind_bound_n", w)?;
    }
    positive("design.disturbance_level", s.disturbance_level)?;
    non_negative("design.lateral_accel_max_mps2", s.lateral_accel_max_mps2)?;
    if let Some(j) = s.lateral_jerk_bound_mps3 {
        positive("design.lateral_jerk_bound_mps3", j)?;
    }
    non_negative(
        "design.longitudinal_accel_max_mps2",
        s.longitudinal_accel_max_mps2,
    )?;
    let c = &s.constraints;
    positive("design.constraints.y_front_m", c.y_front_m)?;
    positive("design.constraints.yaw_rate_rad_s", c.yaw_rate_rad_s)?;
    positive("design.constraints.heading_error_rad", c.heading_error_rad)?;
    positive(
        "design.constraints.steering_rate_rad_s",
        c.steering_rate_rad_s,
    )?;
    if s.tau_1_candidates.is_empty() || s.tau_1_candidates.len() > MAX_TAU_1_CANDIDATES {
        return Err(ControlError::invalid(
            "design.tau_1_candidates",
            format!(
                "must hold 1 to {MAX_TAU_1_CANDIDATES} values (got {})",
                s.tau_1_candidates.len()
            ),
        ));
    }
    for &t in &s.tau_1_candidates {
        positive("design.tau_1_candidates", t)?;
    }
    positive("design.lmi_margin", s.lmi_margin)?;
    if s.lmi_margin > 1e-2 {
        return Err(ControlError::invalid(
            "design.lmi_margin",
            "must be <= 1e-2",
        ));
    }
    for &x in &s.state_scaling {
        positive("design.state_scaling", x)?;
    }
    let w = &s.weighting;
    positive("design.weighting.omega_1", w.omega_1)?;
    finite("design.weighting.omega_2", w.omega_2)?;
    if w.omega_2 == 0.0 {
        return Err(ControlError::invalid(
            "design.weighting.omega_2",
            "must be non-zero",
        ));
    }
    finite("design.weighting.omega_3", w.omega_3)?;
    positive("design.weighting.mu_min", w.mu_min)?;
    plausible(p)?;
    // The weighting must stay inside the premise range of mu over theta_d in [0, 1]. The bell (9) is
    // monotone on each side of omega_3, so its extremes over [0, 1] are at 0, 1 and omega_3 (clamped):
    // exact, not sampled.
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for theta in [0.0, 1.0, w.omega_3.clamp(0.0, 1.0)] {
        let m = mu(w, theta);
        lo = lo.min(m);
        hi = hi.max(m);
    }
    if lo < s.mu_lo - 1e-12 || hi > s.mu_hi + 1e-12 {
        return Err(ControlError::invalid(
            "design.weighting",
            format!(
                "mu(theta_d) spans [{lo:.4}, {hi:.4}], outside the premise range [mu_lo, mu_hi]"
            ),
        ));
    }
    // The feedforward budget must leave the feedback a positive share of u_max (17).
    let budget = crate::cornering::feedforward_budget(
        &p.vehicle,
        &p.driver,
        s.speed_min_mps,
        s.speed_max_mps,
        s.lateral_accel_max_mps2,
    );
    if budget >= s.mu_hi * s.u_max_nm {
        return Err(ControlError::invalid(
            "design.lateral_accel_max_mps2",
            format!(
                "needs a feedforward budget of {budget:.3} N m, which leaves no feedback within \
                 mu_hi u_max = {:.3} N m",
                s.mu_hi * s.u_max_nm
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn implausible_values_are_refused_with_compact_numbers() {
        assert_eq!(plausible(&Problem::default()), Ok(()));
        let mut p = Problem::default();
        p.vehicle.front_axle_distance_m = 5e-324;
        let e = validate(&p).unwrap_err().to_string();
        assert!(
            e.starts_with("vehicle.front_axle_distance_m must be within [0.2, 10] m")
                && e.ends_with("(got 5e-324)"),
            "{e}"
        );
        let mut p = Problem::default();
        p.vehicle.wind_arm_m = -1.0;
        let e = validate(&p).unwrap_err().to_string();
        assert!(
            e.starts_with("vehicle.wind_arm_m") && e.contains("(got -1)"),
            "{e}"
        );
        let mut p = Problem::default();
        p.vehicle.mass_kg = 1e300;
        let e = validate(&p).unwrap_err().to_string();
        assert!(e.ends_with("(got 1e300)"), "{e}");
        // Every listed field has an accessor.
        for (field, ..) in PLAUSIBLE_RANGES {
            assert!(plausible_value(&p, field).is_some(), "{field}");
        }
        assert_eq!(compact(-1e-300), "-1e-300");
        assert_eq!(compact(1500.0), "1500");
        assert_eq!(compact(0.013), "0.013");
    }

    #[test]
    fn defaults_are_valid_and_bad_fields_are_named() {
        assert_eq!(validate(&Problem::default()), Ok(()));
        let mut p = Problem::default();
        p.vehicle.mass_kg = -1.0;
        let e = validate(&p).unwrap_err().to_string();
        assert!(
            e.starts_with("vehicle.mass_kg must be finite and > 0"),
            "{e}"
        );
        let mut p = Problem::default();
        p.design.speed_max_mps = 5.0;
        assert!(validate(&p)
            .unwrap_err()
            .to_string()
            .starts_with("design.speed_max_mps"));
        let mut p = Problem::default();
        p.design.wind_bound_n = Some(f64::NAN);
        assert!(validate(&p)
            .unwrap_err()
            .to_string()
            .starts_with("design.wind_bound_n"));
        let mut p = Problem::default();
        p.design.weighting.mu_min = 0.1;
        assert!(validate(&p)
            .unwrap_err()
            .to_string()
            .starts_with("design.weighting"));
    }

    /// Issue 11 item 6: a narrow bell between two of 1001 samples (mu(5e-4) = 1.25 > mu_hi) is caught.
    #[test]
    fn a_narrow_bell_between_samples_is_out_of_range() {
        let mut p = Problem::default();
        p.design.weighting.omega_1 = 1e-4;
        p.design.weighting.omega_2 = 5.0;
        p.design.weighting.omega_3 = 5e-4;
        assert!((mu(&p.design.weighting, 5e-4) - 1.25).abs() < 1e-12);
        let e = validate(&p).unwrap_err().to_string();
        assert!(
            e.starts_with("design.weighting") && e.contains("1.2500"),
            "{e}"
        );
    }

    /// The [`PLAUSIBLE_RANGES`] field `field` of `p`, mutable (the same table as [`plausible_value`]).
    fn field_mut<'a>(p: &'a mut Problem, field: &str) -> Option<&'a mut f64> {
        Some(plausible_field!(p, field, &mut))
    }

    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: std::env::var("DSAS_PROPTEST_CASES").ok().and_then(|c| c.parse().ok()).unwrap_or(100_000),
            failure_persistence: None,
            ..ProptestConfig::default()
        })]

        /// Request validation (issue 11): one parameter of the default problem set to anything, hostile
        /// values included. Never a panic; a value outside its plausible range (or not finite) is refused
        /// naming exactly that field; an accepted problem has every parameter in its range.
        #[test]
        fn validation_names_the_one_bad_field(
            k in 0..PLAUSIBLE_RANGES.len(),
            x in prop_oneof![
                Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY), Just(0.0), Just(-0.0),
                Just(5e-324), Just(-1.0), Just(1e300), Just(f64::MAX), Just(f64::MIN_POSITIVE),
                any::<f64>(), -1e7f64..1e7,
            ],
            inside in 0.0f64..=1.0,
            in_range in any::<bool>(),
        ) {
            let (field, lo, hi, _) = PLAUSIBLE_RANGES[k];
            let mut p = Problem::default();
            let value = if in_range { lo + inside * (hi - lo) } else { x };
            *field_mut(&mut p, field).expect("a PLAUSIBLE_RANGES field") = value;
            let r = validate(&p);
            if !(lo..=hi).contains(&value) {
                match &r {
                    Err(ControlError::InvalidField { field: f, .. }) => prop_assert_eq!(f.as_str(), field),
                    other => prop_assert!(false, "{field} = {value}: {other:?}"),
                }
            }
            if r.is_ok() {
                for &(f, lo, hi, _) in PLAUSIBLE_RANGES {
                    let v = plausible_value(&p, f).unwrap();
                    prop_assert!((lo..=hi).contains(&v), "{f} = {v} accepted");
                }
            }
        }
    }
}
