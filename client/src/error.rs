//! The client's one error type, and the exit codes of `dsas` chosen from it ([`ClientError::exit_code`],
//! listed in `client/README.md`).

use std::path::{Path, PathBuf};

use dsas_control::ControlError;

/// Exit code of a failure that has no more specific code.
pub const EXIT_FAILURE: u8 = 1;
/// Exit code of an infeasible design (Theorem 1 has no solution at the requested wind bound).
pub const EXIT_INFEASIBLE: u8 = 2;
/// Exit code of a command line or option value the command refuses (`EX_USAGE`); clap's own parse
/// errors exit with it too.
pub const EXIT_USAGE: u8 = 64;
/// `dsas campaign`: a run inside the certified envelope left E(P) (the reports are written first).
pub const EXIT_CERTIFICATE_VIOLATED: u8 = 3;

/// Everything a `dsas` command can fail with.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// Theorem 1 has no solution for the design at the requested wind bound, locally or as the server's
    /// `FAILED_PRECONDITION`.
    #[error("{message}")]
    Infeasible {
        /// The solver's (or the server's) account of it.
        message: String,
        /// The largest admissible wind bound, N, when known.
        max_wind_bound_n: Option<f64>,
    },
    /// The server answered with an error status.
    #[error("{code}: {message}")]
    Remote {
        /// The gRPC code.
        code: tonic::Code,
        /// The server's message.
        message: String,
    },
    /// The server could not be reached, or did not answer in time.
    #[error("cannot reach {url}: {reason}")]
    Unreachable {
        /// Where.
        url: String,
        /// Why (the transport error and its sources).
        reason: String,
    },
    /// The server did not answer in time.
    #[error("no reply within {0:?}")]
    Timeout(std::time::Duration),
    /// The server's answer is not what the API promises (a gain set that does not decode, a reply
    /// out of order, a stream that ends early).
    #[error("{0}")]
    Protocol(String),
    /// Reading, writing or creating a file or directory.
    #[error("cannot {action} {}: {source}", path.display())]
    Io {
        /// `read`, `write`, `create`, ...
        action: &'static str,
        /// The file or directory.
        path: PathBuf,
        /// What the system said.
        source: std::io::Error,
    },
    /// An input file that does not hold what it should (JSON of a problem or gain set, a road file).
    #[error("{what} {}: {message}", path.display())]
    Input {
        /// What the file was to be (`problem`, `gain set`, `road file`, ...).
        what: &'static str,
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// A road that cannot be built (its data are inconsistent).
    #[error("{0}")]
    Road(String),
    /// A command line or option value the command refuses.
    #[error("{0}")]
    Usage(String),
    /// A gain set that fails the independent verification, or whose id does not match its problem.
    #[error("{0}")]
    Verification(String),
    /// A problem the mathematics refuses (an invalid field, a solver failure).
    #[error(transparent)]
    Control(ControlError),
    /// The server's metrics could not be read.
    #[error(transparent)]
    Metrics(#[from] dsas_proto::metrics::MetricsError),
    /// A plot could not be drawn or written.
    #[error("{0}")]
    Plot(String),
    /// Some clients of a fleet failed (their errors are in the report).
    #[error("{failed} of {total} clients failed")]
    ClientsFailed {
        /// Clients with an error.
        failed: usize,
        /// All clients.
        total: usize,
    },
    /// `dsas campaign`: runs inside the certified envelope left E(P), each named with its replay command.
    #[error("{0}")]
    CertificateViolated(String),
    /// A local resource failed: a runtime, a thread, the in-process server.
    #[error("{0}")]
    Internal(String),
    /// Another error, with what was being done.
    #[error("{context}: {source}")]
    Context {
        /// What was being done.
        context: String,
        /// The error.
        source: Box<ClientError>,
    },
}

impl ClientError {
    /// The exit code of `dsas` for this error: [`EXIT_INFEASIBLE`], [`EXIT_USAGE`],
    /// [`EXIT_CERTIFICATE_VIOLATED`] or [`EXIT_FAILURE`].
    pub fn exit_code(&self) -> u8 {
        match self {
            ClientError::Infeasible { .. } => EXIT_INFEASIBLE,
            ClientError::Usage(_) => EXIT_USAGE,
            ClientError::CertificateViolated(_) => EXIT_CERTIFICATE_VIOLATED,
            ClientError::Context { source, .. } => source.exit_code(),
            _ => EXIT_FAILURE,
        }
    }

    /// The error without its [`ClientError::Context`] layers.
    pub fn root(&self) -> &ClientError {
        match self {
            ClientError::Context { source, .. } => source.root(),
            e => e,
        }
    }

    /// This error, after `context`.
    pub fn context(self, context: impl Into<String>) -> Self {
        ClientError::Context {
            context: context.into(),
            source: Box::new(self),
        }
    }

    /// A usage error.
    pub fn usage(message: impl Into<String>) -> Self {
        ClientError::Usage(message.into())
    }

    /// An I/O error on `path`.
    pub fn io(action: &'static str, path: &Path, source: std::io::Error) -> Self {
        ClientError::Io {
            action,
            path: path.to_path_buf(),
            source,
        }
    }

    /// An input file that does not hold what it should.
    pub fn input(what: &'static str, path: &Path, message: impl ToString) -> Self {
        ClientError::Input {
            what,
            path: path.to_path_buf(),
            message: message.to_string(),
        }
    }

    /// The server could not be reached (no connection, a connection timeout, or `UNAVAILABLE`): worth
    /// retrying an idempotent call.
    pub fn is_unreachable(&self) -> bool {
        match self {
            ClientError::Unreachable { .. } | ClientError::Timeout(_) => true,
            ClientError::Remote { code, .. } => *code == tonic::Code::Unavailable,
            _ => false,
        }
    }

    /// The server's status: infeasible for `FAILED_PRECONDITION` (with the capacity the server gives
    /// in `dsas-max-wind-bound-n`), else [`ClientError::Remote`].
    pub fn from_status(s: &tonic::Status) -> Self {
        if s.code() == tonic::Code::FailedPrecondition {
            let max_wind_bound_n = s
                .metadata()
                .get("dsas-max-wind-bound-n")
                .and_then(|v| v.to_str().ok()?.parse().ok());
            return ClientError::Infeasible {
                message: format!("{}: {}", s.code(), s.message()),
                max_wind_bound_n,
            };
        }
        ClientError::Remote {
            code: s.code(),
            message: s.message().to_string(),
        }
    }
}

impl From<ControlError> for ClientError {
    fn from(e: ControlError) -> Self {
        match e {
            ControlError::Infeasible {
                max_wind_bound_n, ..
            } => ClientError::Infeasible {
                message: e.to_string(),
                max_wind_bound_n: Some(max_wind_bound_n),
            },
            ControlError::VerificationFailed(_) => ClientError::Verification(e.to_string()),
            e => ClientError::Control(e),
        }
    }
}

/// [`ClientError::context`] on a result.
pub trait Context<T> {
    /// The error, if any, after `context`.
    fn context(self, context: impl Into<String>) -> Result<T, ClientError>;
}

impl<T, E: Into<ClientError>> Context<T> for Result<T, E> {
    fn context(self, context: impl Into<String>) -> Result<T, ClientError> {
        self.map_err(|e| e.into().context(context))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exit_codes_follow_the_variant_through_context() {
        let infeasible = ClientError::from(ControlError::Infeasible {
            solver_status: "PrimalInfeasible".into(),
            wind_bound_n: 1200.0,
            max_wind_bound_n: 194.7,
        });
        assert!(infeasible.to_string().contains("194.700"), "{infeasible}");
        let wrapped = infeasible.context("gain set for wind-gust");
        assert_eq!(wrapped.exit_code(), EXIT_INFEASIBLE);
        assert!(wrapped
            .to_string()
            .starts_with("gain set for wind-gust: design infeasible"));
        let ClientError::Infeasible {
            max_wind_bound_n, ..
        } = wrapped.root()
        else {
            panic!("{wrapped:?}")
        };
        assert_eq!(*max_wind_bound_n, Some(194.7));
        assert_eq!(ClientError::usage("--dt").exit_code(), EXIT_USAGE);
        let io = ClientError::io(
            "read",
            Path::new("/x/p.json"),
            std::io::Error::from(std::io::ErrorKind::NotFound),
        );
        assert_eq!(io.exit_code(), EXIT_FAILURE);
        assert!(
            io.to_string().starts_with("cannot read /x/p.json: "),
            "{io}"
        );
    }

    #[test]
    fn a_failed_precondition_is_infeasible_with_the_servers_capacity() {
        let mut s = tonic::Status::failed_precondition("design infeasible: ...");
        s.metadata_mut()
            .insert("dsas-max-wind-bound-n", "321.5".parse().unwrap());
        let e = ClientError::from_status(&s);
        assert_eq!(e.exit_code(), EXIT_INFEASIBLE);
        assert!(matches!(
            e,
            ClientError::Infeasible {
                max_wind_bound_n: Some(c),
                ..
            } if c == 321.5
        ));
        let e = ClientError::from_status(&tonic::Status::not_found("gain set ab not found"));
        assert!(matches!(
            e,
            ClientError::Remote {
                code: tonic::Code::NotFound,
                ..
            }
        ));
        assert_eq!(e.exit_code(), EXIT_FAILURE);
    }
}
