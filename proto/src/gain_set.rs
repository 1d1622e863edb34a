//! `dsas.v1.GainSet` and `dsas_control::GainSet`, both ways, field for field (the proto3 JSON names
//! equal the serde names; the schema test below keeps them so).

use dsas_control::gainset::{
    CertificateData, Matrix, PremiseRanges, SolverStats, TauTrial, Vertex,
};
use dsas_control::verify::Verification;
use dsas_control::GainSet;

use crate::or_default;
use crate::v1 as pb;

/// Number of rules (vertices) of the T-S model, and of states: the shapes the Step law relies on.
const RULES: usize = 8;
const STATES: usize = 6;

/// Why a `dsas.v1.GainSet` is not a usable control gain set.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GainSetDecodeError {
    /// A message the law needs is absent.
    #[error("{0} is missing")]
    Missing(&'static str),
    /// A matrix has the wrong shape.
    #[error("{field} is {rows}x{cols} with {len} entries, expected {want_rows}x{want_cols}")]
    Shape {
        /// The gain-set field.
        field: &'static str,
        /// Its `rows`.
        rows: u32,
        /// Its `cols`.
        cols: u32,
        /// Its number of entries.
        len: usize,
        /// The rows the law needs.
        want_rows: usize,
        /// The columns the law needs.
        want_cols: usize,
    },
    /// The problem it carries is not a control problem.
    #[error("{0}")]
    Problem(String),
}

/// For a message and a control type with the same fields, both ways: `copy` fields are copied, `clone`
/// fields cloned, `each` lists converted item by item, `message` fields are optional sub-messages (absent:
/// the default). One field list serves both directions; a field missing from it fails to compile.
macro_rules! same_fields {
    ($ty:ty, $msg:ty {
        $(copy: $($f:ident),+;)?
        $(clone: $($c:ident),+;)?
        $(each: $($e:ident),+;)?
        $(message: $($m:ident),+;)?
    }) => {
        impl From<&$msg> for $ty {
            fn from(x: &$msg) -> Self {
                Self {
                    $($($f: x.$f,)+)?
                    $($($c: x.$c.clone(),)+)?
                    $($($e: each(&x.$e),)+)?
                    $($($m: or_default(x.$m.as_ref()),)+)?
                }
            }
        }

        impl From<&$ty> for $msg {
            fn from(x: &$ty) -> Self {
                Self {
                    $($($f: x.$f,)+)?
                    $($($c: x.$c.clone(),)+)?
                    $($($e: each(&x.$e),)+)?
                    $($($m: Some((&x.$m).into()),)+)?
                }
            }
        }
    };
}

/// A list of messages as control values, or the other way.
fn each<'a, A: 'a, B: From<&'a A>>(items: &'a [A]) -> Vec<B> {
    items.iter().map(B::from).collect()
}

same_fields!(Matrix, pb::Matrix {
    copy: rows, cols;
    clone: data;
});
same_fields!(Vertex, pb::Vertex {
    copy: index, speed_mps, inverse_speed_s_per_m, mu;
});
same_fields!(PremiseRanges, pb::PremiseRanges {
    copy: speed_min_mps, speed_max_mps, inverse_speed_min, inverse_speed_max, mu_lo, mu_hi;
});
same_fields!(TauTrial, pb::TauTrial {
    copy: tau_1, wind_capacity_n, gamma, verified, jerk_capacity_mps3, speed_change_capacity;
    clone: capacity_status, gamma_status;
});
same_fields!(Verification, pb::Verification {
    copy: lmi_margin, x_min_eigenvalue, input_bound_17, polyhedron_18, decay_19, output_20, psi_21,
        max_h_x_h, closed_loop_max_real_eigenvalue, grid_points, passed, gain_consistency_22;
    clone: failures;
});
same_fields!(SolverStats, pb::SolverStats {
    copy: iterations, solve_seconds, setup_seconds, total_seconds, problems_solved;
    clone: solver, status;
    each: trials;
});
same_fields!(CertificateData, pb::CertificateData {
    copy: tau2, gamma;
    clone: s, x22, x23, x32, x33, tau2_channels;
    message: x, v, w, x21, x31;
});

/// Matrix `field`, which must be `want_rows x want_cols`.
fn shaped(
    field: &'static str,
    m: Option<&pb::Matrix>,
    want_rows: usize,
    want_cols: usize,
) -> Result<Matrix, GainSetDecodeError> {
    let m = m.ok_or(GainSetDecodeError::Missing(field))?;
    if m.rows as usize != want_rows
        || m.cols as usize != want_cols
        || m.data.len() != want_rows * want_cols
    {
        return Err(GainSetDecodeError::Shape {
            field,
            rows: m.rows,
            cols: m.cols,
            len: m.data.len(),
            want_rows,
            want_cols,
        });
    }
    Ok(m.into())
}

impl From<&GainSet> for pb::GainSet {
    fn from(g: &GainSet) -> Self {
        pb::GainSet {
            id: g.id.clone(),
            algorithm_version: g.algorithm_version.clone(),
            problem: Some((&g.problem).into()),
            premises: Some((&g.premises).into()),
            vertices: each(&g.vertices),
            performance_output: Some((&g.performance_output).into()),
            constraint_rows: Some((&g.constraint_rows).into()),
            gains: Some((&g.gains).into()),
            lyapunov_p: Some((&g.lyapunov_p).into()),
            gamma: g.gamma,
            output_bound: g.output_bound,
            tau1: g.tau1,
            tau2: g.tau2,
            wind_bound_n: g.wind_bound_n,
            wind_bound_source: g.wind_bound_source.clone(),
            wind_capacity_n: g.wind_capacity_n,
            lateral_accel_max_mps2: g.lateral_accel_max_mps2,
            feedforward_budget_nm: g.feedforward_budget_nm,
            feedback_input_budget_nm: g.feedback_input_budget_nm,
            lateral_jerk_bound_mps3: g.lateral_jerk_bound_mps3,
            lateral_jerk_bound_source: g.lateral_jerk_bound_source.clone(),
            lateral_jerk_capacity_mps3: g.lateral_jerk_capacity_mps3,
            speed_change_bound: g.speed_change_bound,
            speed_change_capacity: g.speed_change_capacity,
            verification: Some((&g.verification).into()),
            solver: Some((&g.solver).into()),
            certificate: Some((&g.certificate).into()),
        }
    }
}

impl TryFrom<&pb::GainSet> for GainSet {
    type Error = GainSetDecodeError;

    /// Checks what the Step law relies on: the problem is present, the gains are 8 x 6 and `P` is
    /// 6 x 6.
    fn try_from(g: &pb::GainSet) -> Result<Self, GainSetDecodeError> {
        let problem = g
            .problem
            .as_ref()
            .ok_or(GainSetDecodeError::Missing("problem"))?
            .try_into()
            .map_err(|e: dsas_control::ControlError| GainSetDecodeError::Problem(e.to_string()))?;
        Ok(GainSet {
            id: g.id.clone(),
            algorithm_version: g.algorithm_version.clone(),
            problem,
            premises: or_default(g.premises.as_ref()),
            vertices: each(&g.vertices),
            performance_output: or_default(g.performance_output.as_ref()),
            constraint_rows: or_default(g.constraint_rows.as_ref()),
            gains: shaped("gains", g.gains.as_ref(), RULES, STATES)?,
            lyapunov_p: shaped("lyapunov_p", g.lyapunov_p.as_ref(), STATES, STATES)?,
            gamma: g.gamma,
            output_bound: g.output_bound,
            tau1: g.tau1,
            tau2: g.tau2,
            wind_bound_n: g.wind_bound_n,
            wind_bound_source: g.wind_bound_source.clone(),
            wind_capacity_n: g.wind_capacity_n,
            lateral_accel_max_mps2: g.lateral_accel_max_mps2,
            feedforward_budget_nm: g.feedforward_budget_nm,
            feedback_input_budget_nm: g.feedback_input_budget_nm,
            lateral_jerk_bound_mps3: g.lateral_jerk_bound_mps3,
            lateral_jerk_bound_source: g.lateral_jerk_bound_source.clone(),
            lateral_jerk_capacity_mps3: g.lateral_jerk_capacity_mps3,
            speed_change_bound: g.speed_change_bound,
            speed_change_capacity: g.speed_change_capacity,
            verification: or_default(g.verification.as_ref()),
            solver: or_default(g.solver.as_ref()),
            certificate: or_default(g.certificate.as_ref()),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dsas_control::Problem;
    use prost::Message;
    use std::collections::{BTreeSet, HashMap};

    /// A gain set with every list non-empty, so that every nested message shows up in its JSON.
    fn full_gain_set() -> GainSet {
        let m = |r: usize, c: usize| Matrix::from_fn(r, c, |i, j| (i * 10 + j) as f64 + 0.5);
        let mut p = Problem::default();
        p.design.wind_bound_n = Some(100.0);
        GainSet {
            id: "ab".repeat(32),
            algorithm_version: "test/1".into(),
            problem: p,
            premises: PremiseRanges {
                speed_min_mps: 9.0,
                speed_max_mps: 25.0,
                inverse_speed_min: 0.04,
                inverse_speed_max: 1.0 / 9.0,
                mu_lo: 0.25,
                mu_hi: 1.0,
            },
            vertices: vec![Vertex {
                index: 1,
                speed_mps: 9.0,
                inverse_speed_s_per_m: 0.04,
                mu: 1.0,
            }],
            performance_output: m(1, 6),
            constraint_rows: m(4, 6),
            gains: m(8, 6),
            lyapunov_p: m(6, 6),
            gamma: 0.1,
            output_bound: 0.3,
            tau1: 0.5,
            tau2: 0.4,
            wind_bound_n: 100.0,
            wind_bound_source: "design".into(),
            wind_capacity_n: 200.0,
            verification: Verification {
                lmi_margin: 1e-6,
                x_min_eigenvalue: 1.0,
                input_bound_17: 1.0,
                polyhedron_18: 1.0,
                decay_19: 1.0,
                output_20: 1.0,
                psi_21: 1.0,
                max_h_x_h: 0.5,
                closed_loop_max_real_eigenvalue: -1.0,
                grid_points: 3,
                gain_consistency_22: 1e-9,
                passed: false,
                failures: vec!["x".into()],
            },
            solver: SolverStats {
                solver: "clarabel".into(),
                status: "Solved".into(),
                iterations: 3,
                solve_seconds: 1.0,
                setup_seconds: 1.0,
                total_seconds: 2.0,
                problems_solved: 2,
                trials: vec![TauTrial {
                    tau_1: 0.5,
                    wind_capacity_n: 200.0,
                    capacity_status: "Solved".into(),
                    gamma: 0.1,
                    gamma_status: "Solved".into(),
                    verified: true,
                    jerk_capacity_mps3: 0.1,
                    speed_change_capacity: 0.2,
                }],
            },
            certificate: CertificateData {
                x: m(6, 6),
                s: vec![1.0; 8],
                v: m(8, 6),
                w: m(8, 6),
                x21: m(8, 6),
                x22: vec![1.0; 8],
                x23: vec![1.0; 8],
                x31: m(8, 6),
                x32: vec![1.0; 8],
                x33: vec![1.0; 8],
                tau2: 0.4,
                tau2_channels: vec![0.01, 0.02],
                gamma: 0.1,
            },
            lateral_accel_max_mps2: 1.25,
            feedforward_budget_nm: 9.0,
            feedback_input_budget_nm: 6.0,
            lateral_jerk_bound_mps3: 0.05,
            lateral_jerk_bound_source: "capacity".into(),
            lateral_jerk_capacity_mps3: 0.1,
            speed_change_bound: 0.06,
            speed_change_capacity: 0.2,
        }
    }

    #[test]
    fn gain_set_round_trips_through_proto_and_its_encoding() {
        let g = full_gain_set();
        let pbg = pb::GainSet::from(&g);
        let bytes = pbg.encode_to_vec();
        let back = pb::GainSet::decode(&bytes[..]).unwrap();
        assert_eq!(GainSet::try_from(&back).unwrap(), g);
    }

    #[test]
    fn misshapen_gains_are_rejected() {
        let mut pbg = pb::GainSet::from(&full_gain_set());
        pbg.gains.as_mut().unwrap().data.pop();
        assert!(matches!(
            GainSet::try_from(&pbg),
            Err(GainSetDecodeError::Shape { field: "gains", .. })
        ));
        pbg.gains = None;
        assert_eq!(
            GainSet::try_from(&pbg),
            Err(GainSetDecodeError::Missing("gains"))
        );
    }

    // -- Schema drift: serde JSON keys of dsas_control::GainSet == proto3 JSON names of dsas.v1.GainSet.

    fn messages() -> HashMap<String, prost_types::DescriptorProto> {
        let fds = prost_types::FileDescriptorSet::decode(crate::FILE_DESCRIPTOR_SET).unwrap();
        let mut out = HashMap::new();
        for f in &fds.file {
            for m in &f.message_type {
                out.insert(format!(".{}.{}", f.package(), m.name()), m.clone());
            }
        }
        out
    }

    /// Compare the keys of `value` (recursively) with the JSON names of message `type_name`.
    fn check(
        path: &str,
        value: &serde_json::Value,
        type_name: &str,
        msgs: &HashMap<String, prost_types::DescriptorProto>,
        visited: &mut BTreeSet<String>,
    ) {
        use prost_types::field_descriptor_proto::Type;
        let desc = msgs
            .get(type_name)
            .unwrap_or_else(|| panic!("{path}: no message {type_name}"));
        visited.insert(type_name.to_string());
        let obj = value
            .as_object()
            .unwrap_or_else(|| panic!("{path}: serde gave {value}, not an object"));
        let serde_keys: BTreeSet<&str> = obj.keys().map(String::as_str).collect();
        let proto_keys: BTreeSet<&str> = desc.field.iter().map(|f| f.json_name()).collect();
        assert_eq!(
            serde_keys, proto_keys,
            "{path} ({type_name}): serde keys differ from proto3 JSON names"
        );
        for f in &desc.field {
            if f.r#type() != Type::Message {
                continue;
            }
            let child = &obj[f.json_name()];
            let child_path = format!("{path}.{}", f.json_name());
            match child {
                serde_json::Value::Array(items) => {
                    assert!(!items.is_empty(), "{child_path}: fill the list in the test");
                    for (i, it) in items.iter().enumerate() {
                        check(
                            &format!("{child_path}[{i}]"),
                            it,
                            f.type_name(),
                            msgs,
                            visited,
                        );
                    }
                }
                other => check(&child_path, other, f.type_name(), msgs, visited),
            }
        }
    }

    #[test]
    fn serde_names_of_the_gain_set_equal_the_proto3_json_names() {
        let msgs = messages();
        let json = serde_json::to_value(full_gain_set()).unwrap();
        let mut visited = BTreeSet::new();
        check("GainSet", &json, ".dsas.v1.GainSet", &msgs, &mut visited);
        // Every message reachable from GainSet was compared.
        for m in [
            "Matrix",
            "Vertex",
            "TauTrial",
            "SolverStats",
            "Verification",
            "CertificateData",
            "PremiseRanges",
            "Problem",
            "VehicleParams",
            "DriverParams",
            "DesignSpec",
            "StateConstraints",
            "WeightingParams",
        ] {
            assert!(
                visited.contains(&format!(".dsas.v1.{m}")),
                "{m} not visited"
            );
        }
        // A default problem (wind bound unset) serialises the same key set.
        let json = serde_json::to_value(Problem::default()).unwrap();
        check("Problem", &json, ".dsas.v1.Problem", &msgs, &mut visited);
    }

    #[test]
    fn request_fields_mirror_the_problem() {
        let msgs = messages();
        let req: BTreeSet<_> = msgs[".dsas.v1.SynthesizeRequest"]
            .field
            .iter()
            .map(|f| (f.json_name().to_string(), f.type_name().to_string()))
            .collect();
        let prob: BTreeSet<_> = msgs[".dsas.v1.Problem"]
            .field
            .iter()
            .map(|f| (f.json_name().to_string(), f.type_name().to_string()))
            .collect();
        assert_eq!(req, prob);
    }
}
