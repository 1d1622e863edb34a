//! dsas-proto: the API of the gain service, the one place of the wire.
//!
//! - [`v1`]: the generated `dsas.v1` messages, the `SharedControl` client
//!   ([`v1::shared_control_client::SharedControlClient`]) and server
//!   ([`v1::shared_control_server::SharedControlServer`]).
//! - Every conversion between those messages and the `dsas_control` types, as `From`/`TryFrom`
//!   (problem, gain set, the Step sample and reply) and inherent constructors on the messages. The
//!   request side applies the paper's defaults to unset fields (see the table below).
//! - [`gain_set_id`]: the one derivation of a problem's gain-set id (the store's key, the wire's
//!   `GainSet.id`, the client's cache name).
//! - [`routing_key`] and [`ROUTING_KEY_HEADER`]: the key a caller sends so that a proxy routes every call
//!   of a gain set to one replica; [`PEER_FETCH_HEADER`]: a replica asking a peer.
//! - [`codec`]: the service's codec, prost's with the `StepBatch` answers' buffers handed back for
//!   reuse after encoding.
//! - [`metrics`]: reading the server's Prometheus endpoint (`/metrics`), its other interface.
//! - [`bench::v1`]: the benchmark's echo service `dsas.bench.v1.StepEcho` (client and server).
//! - [`FILE_DESCRIPTOR_SET`]: the encoded `google.protobuf.FileDescriptorSet` of `dsas/v1/*.proto`,
//!   for gRPC server reflection and for schema checks (proto3 JSON names).
//!
//! The `.proto` sources live in `proto/dsas/v1/`. Their proto3 JSON names equal the serde names of the
//! `dsas_control` types (`massKg`, `kD1NmPerRad`, `tau1Candidates`, ...); a test checks it.
//!
//! # Conversions
//!
//! | from | to | |
//! | --- | --- | --- |
//! | `&v1::SynthesizeRequest`, `&v1::Problem` | `Problem` | `TryFrom` (unset fields: defaults) |
//! | `&Problem` | `v1::Problem`, `v1::SynthesizeRequest` | `From` (every field set) |
//! | `&v1::GainSet` | `GainSet` | `TryFrom` ([`GainSetDecodeError`]: shapes the law needs) |
//! | `&GainSet` | `v1::GainSet` | `From` |
//! | `&LawInput` | `v1::StepRequest` | [`v1::StepRequest::from_law_input`] |
//! | `&v1::StepRequest` | `LawInput` | [`v1::StepRequest::law_input`] |
//! | `&LawOutput` | `v1::StepResponse` | [`v1::StepResponse::from_law`] |
//! | `&v1::StepResponse` | `LawOutput` | `TryFrom` ([`StepDecodeError`]) |

pub mod codec;
mod gain_set;
pub mod metrics;
mod problem;
mod step;

use dsas_control::canonical::canonical_bytes;
use dsas_control::{GainSetId, Problem, ALGORITHM_VERSION};

pub use gain_set::GainSetDecodeError;
pub use step::{fault_code, StepDecodeError};

/// The id of `problem`'s gain set: the hash of [`ALGORITHM_VERSION`] and the problem's canonical bytes
/// ([`GainSetId::derive`]). Problems equal field for field have the same id, whoever computes it.
pub fn gain_set_id(problem: &Problem) -> GainSetId {
    GainSetId::derive(ALGORITHM_VERSION, &canonical_bytes(problem))
}

/// The metadata header that carries a call's routing key ([`routing_key`], 64 lowercase hex digits): a
/// proxy in front of several replicas hashes it onto one replica per key. Optional; a server checks a
/// present one against the request (`INVALID_ARGUMENT` naming this header when it is not the request's).
pub const ROUTING_KEY_HEADER: &str = "dsas-routing-key";

/// The metadata header (value `1`) of a replica's `GetGainSet` to a peer: answered from the peer's own
/// store only (no peer fill of its own, so peers never ask each other in a loop).
pub const PEER_FETCH_HEADER: &str = "dsas-peer-fetch";

/// The routing key of every call about `problem`'s gain set: the id of its *Theorem 1 problem*
/// (`dsas_control::retarget::theorem_problem`: the law-only parameters, i.e. the activity parameters of
/// (11), the weighting (9) and the drag coefficients, at their defaults). A gain set derived from another
/// by those parameters only shares its key, so both meet on the replica that ran
/// their one synthesis (the server's single flight is keyed the same way).
pub fn routing_key(problem: &Problem) -> GainSetId {
    gain_set_id(&dsas_control::retarget::theorem_problem(problem))
}

/// An absent message is the default value.
fn or_default<'a, M: 'a, T: Default + From<&'a M>>(m: Option<&'a M>) -> T {
    m.map(T::from).unwrap_or_default()
}

/// Package `dsas.v1`.
pub mod v1 {
    tonic::include_proto!("dsas.v1");
}

/// Package `dsas.bench.v1`: the bare `StepEcho` stream that `dsas bench step` measures as its floor
/// (same `dsas.v1` messages as `SharedControl/Step`). Not in [`FILE_DESCRIPTOR_SET`], not served by
/// `dsas-server`.
pub mod bench {
    pub mod v1 {
        include!(concat!(env!("OUT_DIR"), "/bench/dsas.bench.v1.rs"));
    }
}

/// The encoded file descriptor set of every `dsas.v1` file.
pub const FILE_DESCRIPTOR_SET: &[u8] = tonic::include_file_descriptor_set!("dsas_v1_descriptor");

/// The fully qualified name of the service, as reflection and health report it.
pub const SHARED_CONTROL_SERVICE: &str = "dsas.v1.SharedControl";

#[cfg(test)]
mod tests {
    use super::*;
    use prost::Message;

    #[test]
    fn descriptor_set_lists_the_three_files_and_the_service() {
        let fds = prost_types::FileDescriptorSet::decode(FILE_DESCRIPTOR_SET).unwrap();
        let names: Vec<_> = fds.file.iter().map(|f| f.name().to_string()).collect();
        for f in [
            "dsas/v1/problem.proto",
            "dsas/v1/gain_set.proto",
            "dsas/v1/shared_control.proto",
        ] {
            assert!(names.iter().any(|n| n == f), "{f} missing from {names:?}");
        }
        let svc = fds
            .file
            .iter()
            .flat_map(|f| {
                f.service
                    .iter()
                    .map(move |s| format!("{}.{}", f.package(), s.name()))
            })
            .collect::<Vec<_>>();
        assert_eq!(svc, vec![SHARED_CONTROL_SERVICE.to_string()]);
    }

    #[test]
    fn the_routing_key_is_the_theorem_problems_id() {
        let mut p = Problem::default();
        assert_eq!(routing_key(&p), gain_set_id(&p));
        p.driver.sigma_2 = 4.0;
        assert_ne!(gain_set_id(&p), gain_set_id(&Problem::default()));
        assert_eq!(routing_key(&p), gain_set_id(&Problem::default()));
        p.vehicle.mass_kg = 1800.0;
        assert_ne!(routing_key(&p), gain_set_id(&Problem::default()));
    }

    #[test]
    fn absent_optional_fields_stay_absent() {
        let r = v1::SynthesizeRequest::decode(&[][..]).unwrap();
        assert!(r.vehicle.is_none() && r.driver.is_none() && r.design.is_none());
        let v = v1::VehicleParams::decode(&[][..]).unwrap();
        assert_eq!(v.mass_kg, None);
    }
}
