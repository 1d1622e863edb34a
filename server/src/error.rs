//! The service's one error type and its one mapping to `tonic::Status`.

use std::sync::Arc;

use dsas_control::ControlError;
use dsas_gain_store::StoreError;
use tonic::{Code, Status};

/// Everything an RPC can fail with. Cheap to clone: one synthesis result is handed to every waiter.
#[derive(Debug, Clone, thiserror::Error)]
pub enum ServiceError {
    /// Validation, infeasibility, verification and solver failures of `dsas-control`.
    #[error(transparent)]
    Control(#[from] ControlError),
    /// The gain store failed (or holds a corrupt record under the requested id).
    #[error(transparent)]
    Store(Arc<StoreError>),
    /// A stored record verified but does not decode as a usable gain set.
    #[error("stored gain set {id} is unusable: {reason}")]
    Undecodable { id: String, reason: String },
    /// A request field is malformed (not a control-problem field, e.g. a gain-set id).
    #[error("{field}: {message}")]
    BadRequest { field: String, message: String },
    #[error("gain set {0} not found")]
    NotFound(String),
    /// A server limit bit.
    #[error("{0}")]
    Exhausted(String),
    /// The request lacks the bearer token the server requires, or carries another one.
    #[error("{0}")]
    Unauthenticated(String),
    /// The gain store is not open (yet), or the server is shutting down.
    #[error("{0}")]
    Unavailable(String),
    /// A client took too long (a Step stream's first message, or its next one).
    #[error("{0}")]
    Deadline(String),
    #[error("internal error: {0}")]
    Internal(String),
}

impl From<StoreError> for ServiceError {
    fn from(e: StoreError) -> Self {
        ServiceError::Store(Arc::new(e))
    }
}

impl ServiceError {
    pub fn bad_request(field: impl Into<String>, message: impl Into<String>) -> Self {
        ServiceError::BadRequest {
            field: field.into(),
            message: message.into(),
        }
    }

    /// A stored record that cannot be served: corrupt, or not a usable gain set. A caller that can
    /// produce the gain set again may treat it as absent (the next put replaces it).
    pub fn is_unusable_record(&self) -> bool {
        match self {
            ServiceError::Undecodable { .. } => true,
            ServiceError::Store(s) => matches!(s.as_ref(), StoreError::Corrupt { .. }),
            _ => false,
        }
    }

    /// The gRPC code of this error.
    pub fn code(&self) -> Code {
        match self {
            ServiceError::Control(c) => match c {
                ControlError::InvalidField { .. } => Code::InvalidArgument,
                // Deterministic for the design: retrying the same request cannot help.
                ControlError::Infeasible { .. }
                | ControlError::InfeasibleCurve { .. }
                | ControlError::VerificationFailed(_) => Code::FailedPrecondition,
                // The solver failed (NumericalError, MaxIterations, ...): nothing was proved about
                // the design, so not FAILED_PRECONDITION; the solve is deterministic, so a retry of
                // the same request would fail again: not UNAVAILABLE either.
                ControlError::Solver(_) => Code::Internal,
            },
            ServiceError::Store(s) => match s.as_ref() {
                StoreError::Corrupt { .. } => Code::DataLoss,
                StoreError::BadId(_) => Code::InvalidArgument,
                StoreError::Locked { .. } => Code::Unavailable,
                StoreError::Io { .. }
                | StoreError::Sled(_)
                | StoreError::ForeignKey { .. }
                | StoreError::Manifest { .. } => Code::Internal,
                StoreError::Integrity { .. } => Code::DataLoss,
            },
            ServiceError::Undecodable { .. } => Code::DataLoss,
            ServiceError::BadRequest { .. } => Code::InvalidArgument,
            ServiceError::NotFound(_) => Code::NotFound,
            ServiceError::Exhausted(_) => Code::ResourceExhausted,
            ServiceError::Unauthenticated(_) => Code::Unauthenticated,
            ServiceError::Unavailable(_) => Code::Unavailable,
            ServiceError::Deadline(_) => Code::DeadlineExceeded,
            ServiceError::Internal(_) => Code::Internal,
        }
    }
}

/// Whether `message` is the one tonic gives a request message over `--max-message-bytes`.
pub fn is_oversized_message(message: &str) -> bool {
    message.starts_with("Error, decoded message length too large")
}

/// A status tonic built while reading a request, with the code this service documents: an oversized
/// message is `RESOURCE_EXHAUSTED` (gRPC's code for it; tonic says `OUT_OF_RANGE`), anything else
/// unchanged. Unary calls get the same rewrite in [`crate::transport::OversizeIsExhausted`].
pub fn inbound_status(status: Status) -> Status {
    if status.code() == Code::OutOfRange && is_oversized_message(status.message()) {
        Status::new(Code::ResourceExhausted, status.message())
    } else {
        status
    }
}

impl From<ServiceError> for Status {
    fn from(e: ServiceError) -> Status {
        let mut status = Status::new(e.code(), e.to_string());
        // Machine-readable details of an infeasible design, beside the message.
        if let ServiceError::Control(ControlError::Infeasible {
            solver_status,
            wind_bound_n,
            max_wind_bound_n,
        }) = &e
        {
            let md = status.metadata_mut();
            if let Ok(v) = solver_status.parse() {
                md.insert("dsas-solver-status", v);
            }
            if let Ok(v) = format!("{wind_bound_n}").parse() {
                md.insert("dsas-wind-bound-n", v);
            }
            if let Ok(v) = format!("{max_wind_bound_n}").parse() {
                md.insert("dsas-max-wind-bound-n", v);
            }
        }
        if let ServiceError::Control(ControlError::InfeasibleCurve {
            bound, capacity, ..
        }) = &e
        {
            let md = status.metadata_mut();
            if let Ok(v) = format!("{bound}").parse() {
                md.insert("dsas-bound", v);
            }
            if let Ok(v) = format!("{capacity}").parse() {
                md.insert("dsas-capacity", v);
            }
        }
        if let ServiceError::Control(ControlError::InvalidField { field, .. })
        | ServiceError::Control(ControlError::InfeasibleCurve { field, .. })
        | ServiceError::BadRequest { field, .. } = &e
        {
            if let Ok(v) = field.parse() {
                status.metadata_mut().insert("dsas-field", v);
            }
        }
        status
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dsas_gain_store::{CorruptReason, GainSetId};

    #[test]
    fn control_errors_map_to_the_documented_codes() {
        let s: Status = ServiceError::from(ControlError::invalid(
            "vehicle.mass_kg",
            "must be finite and > 0 (got -1)",
        ))
        .into();
        assert_eq!(s.code(), Code::InvalidArgument);
        assert_eq!(
            s.message(),
            "vehicle.mass_kg must be finite and > 0 (got -1)"
        );
        assert_eq!(s.metadata().get("dsas-field").unwrap(), "vehicle.mass_kg");

        let s: Status = ServiceError::from(ControlError::Infeasible {
            solver_status: "PrimalInfeasible".into(),
            wind_bound_n: 5000.0,
            max_wind_bound_n: 321.5,
        })
        .into();
        assert_eq!(s.code(), Code::FailedPrecondition);
        assert!(s.message().contains("PrimalInfeasible"), "{}", s.message());
        assert!(s.message().contains("321.500"), "{}", s.message());
        assert_eq!(s.metadata().get("dsas-max-wind-bound-n").unwrap(), "321.5");

        let s: Status = ServiceError::from(ControlError::Solver("boom".into())).into();
        assert_eq!(s.code(), Code::Internal);
    }

    #[test]
    fn oversized_inbound_messages_are_resource_exhausted_and_deadlines_deadline_exceeded() {
        let s = Status::out_of_range(
            "Error, decoded message length too large: found 5000000 bytes, the limit is: 4194304 bytes",
        );
        let r = inbound_status(s);
        assert_eq!(r.code(), Code::ResourceExhausted);
        assert!(r.message().contains("5000000"));
        assert_eq!(
            inbound_status(Status::out_of_range("other")).code(),
            Code::OutOfRange
        );
        assert_eq!(
            Status::from(ServiceError::Deadline("late".into())).code(),
            Code::DeadlineExceeded
        );
    }

    #[test]
    fn store_and_service_errors_map_to_the_documented_codes() {
        let id = GainSetId::derive("t", b"x");
        let corrupt = StoreError::Corrupt {
            id,
            reason: CorruptReason::ChecksumMismatch {
                stored: 1,
                computed: 2,
            },
        };
        let corrupt = ServiceError::from(corrupt);
        assert!(corrupt.is_unusable_record());
        assert_eq!(Status::from(corrupt).code(), Code::DataLoss);
        let undecodable = ServiceError::Undecodable {
            id: id.to_hex(),
            reason: "x".into(),
        };
        assert!(undecodable.is_unusable_record());
        assert_eq!(Status::from(undecodable).code(), Code::DataLoss);
        assert!(!ServiceError::NotFound(id.to_hex()).is_unusable_record());
        assert!(!ServiceError::Unavailable("closed".into()).is_unusable_record());
        let nf: Status = ServiceError::NotFound(id.to_hex()).into();
        assert_eq!(nf.code(), Code::NotFound);
        assert!(nf.message().contains(&id.to_hex()));
        assert_eq!(
            Status::from(ServiceError::Exhausted("limit".into())).code(),
            Code::ResourceExhausted
        );
        let b: Status = ServiceError::bad_request("id", "a gain-set id is 64 hex digits").into();
        assert_eq!(b.code(), Code::InvalidArgument);
        assert_eq!(b.message(), "id: a gain-set id is 64 hex digits");
    }
}
