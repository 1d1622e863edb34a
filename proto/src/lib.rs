//! dsas-proto: the `dsas.v1` protocol of the gain service.
//!
//! - [`v1`]: the generated messages, the `SharedControl` client
//!   ([`v1::shared_control_client::SharedControlClient`]) and server
//!   ([`v1::shared_control_server::SharedControlServer`]).
//! - [`bench::v1`]: the benchmark's echo service `dsas.bench.v1.StepEcho` (client and server).
//! - [`FILE_DESCRIPTOR_SET`]: the encoded `google.protobuf.FileDescriptorSet` of `dsas/v1/*.proto`,
//!   for gRPC server reflection and for schema checks (proto3 JSON names).
//!
//! The `.proto` sources live in `proto/dsas/v1/`. Their proto3 JSON names equal the serde names of the
//! `dsas_control` types (`massKg`, `kD1NmPerRad`, `tau1Candidates`, ...); the conversions between the
//! two are in `dsas_server::convert`.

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
    fn absent_optional_fields_stay_absent() {
        let r = v1::SynthesizeRequest::decode(&[][..]).unwrap();
        assert!(r.vehicle.is_none() && r.driver.is_none() && r.design.is_none());
        let v = v1::VehicleParams::decode(&[][..]).unwrap();
        assert_eq!(v.mass_kg, None);
    }
}
