//! The flags of `dsas bench step`, and the checks of their values.

use std::path::PathBuf;

use dsas_control::GainSetId;

use crate::error::ClientError;

/// `dsas bench step`.
#[derive(clap::Args, Debug, Clone)]
#[command(group(
    clap::ArgGroup::new("target").required(true).args(["server", "spawn_server"])
))]
pub struct StepArgs {
    /// The dsas server, e.g. http://127.0.0.1:50051 (plaintext).
    #[arg(long, value_name = "URL")]
    pub server: Option<String>,
    /// Start dsas-server from this executable's directory on 127.0.0.1:0 with a temporary store
    /// (or --store) and stop it at the end.
    #[arg(long)]
    pub spawn_server: bool,
    /// Store of the spawned server; kept, so a synthesis is paid once across runs.
    #[arg(long, value_name = "DIR")]
    pub store: Option<PathBuf>,
    /// Gain set to step (64 hex digits). Default: Synthesize the --problem (a cache hit once stored).
    #[arg(long, value_name = "ID")]
    pub gain_set_id: Option<String>,
    /// JSON of the Problem to Synthesize (camelCase, missing keys default). Default: `{}`, the
    /// paper's design.
    #[arg(long, value_name = "FILE", conflicts_with = "gain_set_id")]
    pub problem: Option<PathBuf>,
    /// Concurrent Step streams (each against the server and, separately, the echo).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=4096))]
    pub streams: u32,
    /// Measured round trips per stream and round.
    #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u32).range(1..))]
    pub steps: u32,
    /// Unmeasured round trips per stream before each round's measurement.
    #[arg(long, default_value_t = 200)]
    pub warmup: u32,
    /// Rounds; each measures the echo and the server in turn (the order alternates).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub rounds: u32,
    /// Measured GetGainSet calls (0: skip).
    #[arg(long, default_value_t = 2000)]
    pub get_calls: u32,
    /// Multiplex all streams of a target on one HTTP/2 connection (default: one connection per
    /// stream, as independent vehicles would have). The same for the echo and the server.
    #[arg(long)]
    pub shared_connection: bool,
    /// Bearer token for the server (`authorization: Bearer ...`).
    #[arg(
        long,
        value_name = "TOKEN",
        env = "DSAS_AUTH_TOKEN",
        hide_env_values = true
    )]
    pub auth_token: Option<String>,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// No progress lines on stderr.
    #[arg(long, short)]
    pub quiet: bool,
}

impl StepArgs {
    /// `--server` as a plaintext http URL (a bare `host:port` gets `http://`).
    pub fn server_url(&self) -> Result<Option<String>, ClientError> {
        self.server.as_deref().map(server_url).transpose()
    }

    /// `--gain-set-id`, checked (any case; lowercase out).
    pub fn gain_set_id(&self) -> Result<Option<String>, ClientError> {
        self.gain_set_id
            .as_deref()
            .map(|id| {
                GainSetId::parse_hex(id.trim())
                    .map(|id| id.to_hex())
                    .map_err(|e| {
                        ClientError::usage(format!(
                            "--gain-set-id {id:?}: {e} (the id of a stored gain set)"
                        ))
                    })
            })
            .transpose()
    }
}

/// A plaintext http URL (a bare `host:port` gets `http://`): the bench measures the plaintext
/// transport.
fn server_url(s: &str) -> Result<String, ClientError> {
    let url = if s.contains("://") {
        s.to_string()
    } else {
        format!("http://{s}")
    };
    if url.starts_with("https://") {
        return Err(ClientError::usage(format!(
            "--server {s}: TLS is not supported by dsas bench (it measures the plaintext transport)"
        )));
    }
    if !url.starts_with("http://") {
        return Err(ClientError::usage(format!(
            "--server {s}: expected http://HOST:PORT"
        )));
    }
    tonic::transport::Endpoint::from_shared(url.clone())
        .map_err(|e| ClientError::usage(format!("--server {s}: {e}")))?;
    Ok(url)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn server_urls() {
        assert_eq!(server_url("127.0.0.1:1").unwrap(), "http://127.0.0.1:1");
        assert_eq!(server_url("http://h:2").unwrap(), "http://h:2");
        assert!(server_url("https://h:2")
            .unwrap_err()
            .to_string()
            .starts_with("--server"));
        assert!(server_url("ftp://h:2")
            .unwrap_err()
            .to_string()
            .starts_with("--server"));
    }
}
