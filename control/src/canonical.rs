//! Canonical encoding of a fully defaulted [`Problem`]: the bytes its gain-set id is the hash of.
//!
//! Fixed field order, every number as its IEEE-754 bits little-endian with `-0.0` written as `0.0`,
//! an optional as a tag byte, a list with its length. Only valid problems (finite numbers) are encoded.

use crate::params::Problem;

struct Enc(Vec<u8>);

impl Enc {
    fn f(&mut self, x: f64) {
        let x = if x == 0.0 { 0.0 } else { x };
        self.0.extend_from_slice(&x.to_bits().to_le_bytes());
    }
    fn fs(&mut self, xs: &[f64]) {
        self.0.extend_from_slice(&(xs.len() as u32).to_le_bytes());
        xs.iter().for_each(|&x| self.f(x));
    }
}

/// The canonical bytes of `p` (format tag `dsas-problem/1`).
pub fn canonical_bytes(p: &Problem) -> Vec<u8> {
    let mut e = Enc(b"dsas-problem/1\0".to_vec());
    let v = &p.vehicle;
    e.fs(&[
        v.mass_kg,
        v.front_axle_distance_m,
        v.rear_axle_distance_m,
        v.wind_arm_m,
        v.look_ahead_m,
        v.tire_contact_length_m,
        v.yaw_inertia_kg_m2,
        v.steering_inertia_kg_m2,
        v.steering_ratio,
        v.steering_damping_nms_per_rad,
        v.front_cornering_stiffness_n_per_rad,
        v.rear_cornering_stiffness_n_per_rad,
        v.drag_coefficient_x,
        v.drag_coefficient_y,
        v.time_to_tangent_s,
        v.preview_time_s,
    ]);
    let d = &p.driver;
    e.fs(&[
        d.k_d1_nm_per_rad,
        d.k_d2_nm_per_rad,
        d.max_torque_nm,
        d.sigma_1,
        d.sigma_2,
        d.sigma_3,
    ]);
    let s = &p.design;
    e.fs(&[
        s.speed_min_mps,
        s.speed_max_mps,
        s.mu_lo,
        s.mu_hi,
        s.u_max_nm,
        s.disturbance_level,
        s.lmi_margin,
    ]);
    match s.wind_bound_n {
        None => e.0.push(0),
        Some(w) => {
            e.0.push(1);
            e.f(w);
        }
    }
    let c = &s.constraints;
    e.fs(&[
        c.y_front_m,
        c.yaw_rate_rad_s,
        c.heading_error_rad,
        c.steering_rate_rad_s,
    ]);
    e.fs(&s.tau_1_candidates);
    e.fs(&s.state_scaling);
    let w = &s.weighting;
    e.fs(&[w.omega_1, w.omega_2, w.omega_3, w.mu_min]);
    // dsas-theorem1/3: the curve fields.
    e.f(s.lateral_accel_max_mps2);
    match s.lateral_jerk_bound_mps3 {
        None => e.0.push(0),
        Some(j) => {
            e.0.push(1);
            e.f(j);
        }
    }
    e.f(s.longitudinal_accel_max_mps2);
    e.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn negative_zero_and_field_changes() {
        let a = Problem::default();
        let mut b = a.clone();
        b.design.mu_lo = 0.25;
        assert_eq!(canonical_bytes(&a), canonical_bytes(&b));
        let mut z1 = a.clone();
        z1.driver.k_d2_nm_per_rad = 0.0;
        let mut z2 = a.clone();
        z2.driver.k_d2_nm_per_rad = -0.0;
        assert_eq!(canonical_bytes(&z1), canonical_bytes(&z2));
        let mut c = a.clone();
        c.vehicle.mass_kg = 1500.0000001;
        assert_ne!(canonical_bytes(&a), canonical_bytes(&c));
        let mut w = a.clone();
        w.design.wind_bound_n = Some(0.0);
        assert_ne!(
            canonical_bytes(&a),
            canonical_bytes(&w),
            "unset and 0 N differ"
        );
    }

    #[test]
    fn json_field_order_does_not_matter() {
        let j1 = r#"{"vehicle":{"massKg":1600,"lookAheadM":6},"driver":{"sigma1":2}}"#;
        let j2 = r#"{"driver":{"sigma1":2.0},"vehicle":{"lookAheadM":6.0,"massKg":1600.0}}"#;
        let p1: Problem = serde_json::from_str(j1).unwrap();
        let p2: Problem = serde_json::from_str(j2).unwrap();
        assert_eq!(canonical_bytes(&p1), canonical_bytes(&p2));
    }
}
