//! Configuration: clap flags with environment fallbacks and embedded defaults.

use std::fmt;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::str::FromStr;
use std::time::Duration;

use clap::{Args, Parser, Subcommand};

/// `--metrics-listen`: an address, or `off`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MetricsListen(pub Option<SocketAddr>);

impl FromStr for MetricsListen {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim() {
            "" | "off" | "none" | "disabled" => Ok(MetricsListen(None)),
            a => a
                .parse()
                .map(|a| MetricsListen(Some(a)))
                .map_err(|e| format!("{a:?}: {e} (an address such as 127.0.0.1:9464, or off)")),
        }
    }
}

impl fmt::Display for MetricsListen {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            Some(a) => write!(f, "{a}"),
            None => f.write_str("off"),
        }
    }
}

/// The defaults, written once: clap's `default_value`s and [`Config::default`] both use them.
pub mod defaults {
    /// `--listen` (and `healthcheck --addr`).
    pub const LISTEN: &str = "127.0.0.1:50051";
    /// `--store`.
    pub const STORE: &str = "dsas-store";
    /// `--metrics-listen` of the process ([`super::Config::default`], for in-process servers, is off).
    pub const METRICS_LISTEN: &str = "127.0.0.1:9464";
    /// `--max-pending-syntheses`.
    pub const MAX_PENDING_SYNTHESES: usize = 64;
    /// `--max-step-streams`.
    pub const MAX_STEP_STREAMS: usize = 1024;
    /// `--max-concurrent-streams`.
    pub const MAX_CONCURRENT_STREAMS: u32 = 1024;
    /// `--max-message-bytes`.
    pub const MAX_MESSAGE_BYTES: usize = 4 * 1024 * 1024;
    /// `--shutdown-grace-secs`.
    pub const SHUTDOWN_GRACE_SECS: f64 = 10.0;
    /// `--http2-keepalive-interval-secs`: a PING on every connection this often.
    pub const HTTP2_KEEPALIVE_INTERVAL_SECS: f64 = 20.0;
    /// `--http2-keepalive-timeout-secs`: a connection whose PING is unanswered this long is closed.
    pub const HTTP2_KEEPALIVE_TIMEOUT_SECS: f64 = 10.0;
    /// `--first-message-timeout-secs`: a Step stream without its first message this long ends.
    pub const FIRST_MESSAGE_TIMEOUT_SECS: f64 = 10.0;
    /// `--step-idle-timeout-secs`: a Step stream without a message this long ends (a 100 Hz client
    /// sends one every 10 ms).
    pub const STEP_IDLE_TIMEOUT_SECS: f64 = 30.0;
    /// `--max-connections`.
    pub const MAX_CONNECTIONS: usize = 2048;
    /// `--max-store-records`.
    pub const MAX_STORE_RECORDS: usize = 10_000;
    /// `--max-store-bytes` (about 4.4 kB a gain set: 10 000 of them are 44 MB).
    pub const MAX_STORE_BYTES: u64 = 256 * 1024 * 1024;
    /// `--memory-trim-secs`: how often freed heap goes back to the kernel after streams ended.
    pub const MEMORY_TRIM_SECS: f64 = 5.0;
    /// `--fault-ramp-rate`, N m/s (the safety stage's default).
    pub const FAULT_RAMP_RATE: f64 = dsas_control::safety::DEFAULT_RAMP_RATE;
    /// `--peer-timeout-ms`.
    pub const PEER_TIMEOUT_MS: u64 = 500;
    /// `--peer-copies`.
    pub const PEER_COPIES: usize = 1;
    /// `--peer-fills`.
    pub const PEER_FILLS: usize = 16;
}

/// `--log-format`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum LogFormat {
    /// Human-readable lines (colour only on a terminal).
    #[default]
    Text,
    /// One JSON object per line (for containers and log collectors).
    Json,
}

/// Seconds from a flag to a [`Duration`]; 0 (or less) is `None`: off.
fn secs(x: f64) -> Option<Duration> {
    (x > 0.0).then(|| Duration::try_from_secs_f64(x).unwrap_or(Duration::MAX))
}

/// A finite number > 0 (`--fault-ramp-rate`).
fn positive_rate(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        Ok(x) => Err(format!("must be finite and > 0 (got {x:e})")),
        Err(e) => Err(format!("{s:?}: {e}")),
    }
}

/// The server's configuration (everything but the listen address is used by [`crate::serve`]).
#[derive(Args, Clone, PartialEq)]
pub struct Config {
    /// gRPC listen address (`127.0.0.1:0` picks a free port; the bound address is printed).
    #[arg(long, env = "DSAS_LISTEN", default_value = defaults::LISTEN)]
    pub listen: SocketAddr,

    /// Directory of the sled gain store (created if missing).
    #[arg(long, env = "DSAS_STORE", default_value = defaults::STORE)]
    pub store: PathBuf,

    /// Prometheus `/metrics` listen address, or `off`.
    #[arg(long, env = "DSAS_METRICS_LISTEN", default_value = defaults::METRICS_LISTEN)]
    pub metrics_listen: MetricsListen,

    /// Syntheses run at once on the blocking pool (default: the number of cores).
    #[arg(long, env = "DSAS_MAX_CONCURRENT_SYNTHESES")]
    pub max_concurrent_syntheses: Option<usize>,

    /// Distinct syntheses running or queued; a new one beyond it is RESOURCE_EXHAUSTED.
    #[arg(long, env = "DSAS_MAX_PENDING_SYNTHESES", default_value_t = defaults::MAX_PENDING_SYNTHESES)]
    pub max_pending_syntheses: usize,

    /// Step streams open at once over all connections; one more is RESOURCE_EXHAUSTED.
    #[arg(long, env = "DSAS_MAX_STEP_STREAMS", default_value_t = defaults::MAX_STEP_STREAMS)]
    pub max_step_streams: usize,

    /// HTTP/2 concurrent streams per connection.
    #[arg(long, env = "DSAS_MAX_CONCURRENT_STREAMS", default_value_t = defaults::MAX_CONCURRENT_STREAMS)]
    pub max_concurrent_streams: u32,

    /// Largest gRPC message accepted or sent, bytes.
    #[arg(long, env = "DSAS_MAX_MESSAGE_BYTES", default_value_t = defaults::MAX_MESSAGE_BYTES)]
    pub max_message_bytes: usize,

    /// PEM certificate chain; with --tls-key, serve gRPC over TLS.
    #[arg(long, env = "DSAS_TLS_CERT", requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,

    /// PEM private key of --tls-cert.
    #[arg(long, env = "DSAS_TLS_KEY", requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,

    /// Require `authorization: Bearer TOKEN` on every RPC but grpc.health.v1. Visible to every user
    /// in the process list: prefer --auth-token-file.
    #[arg(
        long,
        env = "DSAS_AUTH_TOKEN",
        hide_env_values = true,
        conflicts_with = "auth_token_file"
    )]
    pub auth_token: Option<String>,

    /// A file holding the bearer token (its first line; surrounding whitespace ignored).
    #[arg(long, env = "DSAS_AUTH_TOKEN_FILE")]
    pub auth_token_file: Option<PathBuf>,

    /// HTTP/2 PING interval on every connection, seconds (0 = no keepalive).
    #[arg(long, env = "DSAS_HTTP2_KEEPALIVE_INTERVAL_SECS", default_value_t = defaults::HTTP2_KEEPALIVE_INTERVAL_SECS)]
    pub http2_keepalive_interval_secs: f64,

    /// Close a connection whose keepalive PING is not answered within this many seconds.
    #[arg(long, env = "DSAS_HTTP2_KEEPALIVE_TIMEOUT_SECS", default_value_t = defaults::HTTP2_KEEPALIVE_TIMEOUT_SECS)]
    pub http2_keepalive_timeout_secs: f64,

    /// A Step stream whose first message has not arrived after this many seconds ends with
    /// DEADLINE_EXCEEDED and frees its slot (0 = wait forever).
    #[arg(long, env = "DSAS_FIRST_MESSAGE_TIMEOUT_SECS", default_value_t = defaults::FIRST_MESSAGE_TIMEOUT_SECS)]
    pub first_message_timeout_secs: f64,

    /// A Step stream with no message for this many seconds ends with DEADLINE_EXCEEDED and frees its
    /// slot (0 = never).
    #[arg(long, env = "DSAS_STEP_IDLE_TIMEOUT_SECS", default_value_t = defaults::STEP_IDLE_TIMEOUT_SECS)]
    pub step_idle_timeout_secs: f64,

    /// TCP connections held at once; further ones wait in the listen backlog until one closes.
    #[arg(long, env = "DSAS_MAX_CONNECTIONS", default_value_t = defaults::MAX_CONNECTIONS)]
    pub max_connections: usize,

    /// Most gain-set records in the store; past it the least recently used are evicted.
    #[arg(long, env = "DSAS_MAX_STORE_RECORDS", default_value_t = defaults::MAX_STORE_RECORDS)]
    pub max_store_records: usize,

    /// Most record bytes in the store; past it the least recently used are evicted.
    #[arg(long, env = "DSAS_MAX_STORE_BYTES", default_value_t = defaults::MAX_STORE_BYTES)]
    pub max_store_bytes: u64,

    /// Refuse to start when the store's integrity check finds lost or damaged records (default:
    /// start, log the loss, report it in the metrics and in health).
    #[arg(long, env = "DSAS_STRICT_STORE")]
    pub strict_store: bool,

    /// Every this many seconds, if a Step stream or a connection ended since the last time and no Step
    /// stream is open, return the freed heap to the kernel (glibc's malloc_trim; 0 = never).
    #[arg(long, env = "DSAS_MEMORY_TRIM_SECS", default_value_t = defaults::MEMORY_TRIM_SECS)]
    pub memory_trim_secs: f64,

    /// Log format on stderr.
    #[arg(long, env = "DSAS_LOG_FORMAT", value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,

    /// On SIGTERM/SIGINT, how long in-flight RPCs may take to finish before the server exits anyway.
    #[arg(long, env = "DSAS_SHUTDOWN_GRACE_SECS", default_value_t = defaults::SHUTDOWN_GRACE_SECS)]
    pub shutdown_grace_secs: f64,

    /// Torque rate of the Step safety stage, N m/s: on a fault the assistance ramps from its last value
    /// to zero at this rate (and back to the law's after the fault), never a step.
    #[arg(long, env = "DSAS_FAULT_RAMP_RATE", default_value_t = defaults::FAULT_RAMP_RATE, value_parser = positive_rate)]
    pub fault_ramp_rate: f64,

    /// Other replicas to fetch a missing gain set from before synthesising it (`http://HOST:PORT`,
    /// comma-separated; a host name stands for every address it resolves to, resolved on each miss).
    #[arg(long, env = "DSAS_PEERS", value_delimiter = ',')]
    pub peers: Vec<String>,

    /// This replica's own address among --peers (`HOST:PORT`), never asked.
    #[arg(long, env = "DSAS_PEER_SELF")]
    pub peer_self: Option<String>,

    /// How long one peer may take to answer (connecting included), ms; all are asked at once.
    #[arg(long, env = "DSAS_PEER_TIMEOUT_MS", default_value_t = defaults::PEER_TIMEOUT_MS)]
    pub peer_timeout_ms: u64,

    /// After a synthesis, on how many peers a copy is made (they fill it from this replica), so that
    /// the gain set outlives this replica; 0: none.
    #[arg(long, env = "DSAS_PEER_COPIES", default_value_t = defaults::PEER_COPIES)]
    pub peer_copies: usize,

    /// How many gain sets may be filled from peers at once (each fill asks every peer); a further miss
    /// waits for one up to two peer timeouts, then is answered UNAVAILABLE without asking (counted in
    /// dsas_peer_fill_shed_total).
    #[arg(long, env = "DSAS_PEER_FILLS", default_value_t = defaults::PEER_FILLS, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=4096))]
    pub peer_fills: usize,
}

impl Default for Config {
    /// The embedded defaults, without reading the environment (for in-process servers); metrics off.
    fn default() -> Self {
        Self {
            listen: defaults::LISTEN.parse().expect("valid address"),
            store: PathBuf::from(defaults::STORE),
            metrics_listen: MetricsListen(None),
            max_concurrent_syntheses: None,
            max_pending_syntheses: defaults::MAX_PENDING_SYNTHESES,
            max_step_streams: defaults::MAX_STEP_STREAMS,
            max_concurrent_streams: defaults::MAX_CONCURRENT_STREAMS,
            max_message_bytes: defaults::MAX_MESSAGE_BYTES,
            tls_cert: None,
            tls_key: None,
            auth_token: None,
            auth_token_file: None,
            shutdown_grace_secs: defaults::SHUTDOWN_GRACE_SECS,
            fault_ramp_rate: defaults::FAULT_RAMP_RATE,
            http2_keepalive_interval_secs: defaults::HTTP2_KEEPALIVE_INTERVAL_SECS,
            http2_keepalive_timeout_secs: defaults::HTTP2_KEEPALIVE_TIMEOUT_SECS,
            first_message_timeout_secs: defaults::FIRST_MESSAGE_TIMEOUT_SECS,
            step_idle_timeout_secs: defaults::STEP_IDLE_TIMEOUT_SECS,
            max_connections: defaults::MAX_CONNECTIONS,
            max_store_records: defaults::MAX_STORE_RECORDS,
            max_store_bytes: defaults::MAX_STORE_BYTES,
            strict_store: false,
            memory_trim_secs: defaults::MEMORY_TRIM_SECS,
            log_format: LogFormat::Text,
            peers: Vec::new(),
            peer_self: None,
            peer_timeout_ms: defaults::PEER_TIMEOUT_MS,
            peer_copies: defaults::PEER_COPIES,
            peer_fills: defaults::PEER_FILLS,
        }
    }
}

impl Config {
    /// Defaults with the store at `store`.
    pub fn with_store(store: impl Into<PathBuf>) -> Self {
        Self {
            store: store.into(),
            ..Self::default()
        }
    }

    pub fn max_concurrent_syntheses(&self) -> usize {
        self.max_concurrent_syntheses
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
            .max(1)
    }

    pub fn peer_timeout(&self) -> Duration {
        Duration::from_millis(self.peer_timeout_ms.max(1))
    }

    pub fn shutdown_grace(&self) -> Duration {
        Duration::try_from_secs_f64(self.shutdown_grace_secs.max(0.0)).unwrap_or(Duration::MAX)
    }

    /// `--http2-keepalive-interval-secs`, `None` when off.
    pub fn http2_keepalive_interval(&self) -> Option<Duration> {
        secs(self.http2_keepalive_interval_secs)
    }

    /// `--http2-keepalive-timeout-secs` (at least 1 ms).
    pub fn http2_keepalive_timeout(&self) -> Duration {
        secs(self.http2_keepalive_timeout_secs).unwrap_or(Duration::from_millis(1))
    }

    /// `--first-message-timeout-secs`, `None` when off.
    pub fn first_message_timeout(&self) -> Option<Duration> {
        secs(self.first_message_timeout_secs)
    }

    /// `--step-idle-timeout-secs`, `None` when off.
    pub fn step_idle_timeout(&self) -> Option<Duration> {
        secs(self.step_idle_timeout_secs)
    }

    /// `--memory-trim-secs`, `None` when off.
    pub fn memory_trim(&self) -> Option<Duration> {
        secs(self.memory_trim_secs)
    }

    /// The bearer token: `--auth-token`, or the first line of `--auth-token-file`.
    pub fn auth_token(&self) -> Result<Option<String>, String> {
        if let Some(t) = &self.auth_token {
            return Ok(Some(t.clone()));
        }
        let Some(path) = &self.auth_token_file else {
            return Ok(None);
        };
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("--auth-token-file {}: {e}", path.display()))?;
        let token = text.lines().next().unwrap_or("").trim();
        if token.is_empty() {
            return Err(format!(
                "--auth-token-file {}: the first line is empty (it must hold the token)",
                path.display()
            ));
        }
        Ok(Some(token.to_string()))
    }
}

impl fmt::Debug for Config {
    /// The effective configuration, secrets redacted.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Config")
            .field("listen", &self.listen)
            .field("store", &self.store)
            .field("metrics_listen", &format_args!("{}", self.metrics_listen))
            .field("max_concurrent_syntheses", &self.max_concurrent_syntheses())
            .field("max_pending_syntheses", &self.max_pending_syntheses)
            .field("max_step_streams", &self.max_step_streams)
            .field("fault_ramp_rate", &self.fault_ramp_rate)
            .field("max_concurrent_streams", &self.max_concurrent_streams)
            .field("max_message_bytes", &self.max_message_bytes)
            .field("tls_cert", &self.tls_cert)
            .field("tls_key", &self.tls_key)
            .field(
                "auth_token",
                &format_args!(
                    "{}",
                    if self.auth_token.is_some() {
                        "<set>"
                    } else {
                        "<none>"
                    }
                ),
            )
            .field("auth_token_file", &self.auth_token_file)
            .field("shutdown_grace_secs", &self.shutdown_grace_secs)
            .field(
                "http2_keepalive_interval_secs",
                &self.http2_keepalive_interval_secs,
            )
            .field(
                "http2_keepalive_timeout_secs",
                &self.http2_keepalive_timeout_secs,
            )
            .field(
                "first_message_timeout_secs",
                &self.first_message_timeout_secs,
            )
            .field("step_idle_timeout_secs", &self.step_idle_timeout_secs)
            .field("memory_trim_secs", &self.memory_trim_secs)
            .field("max_connections", &self.max_connections)
            .field("max_store_records", &self.max_store_records)
            .field("max_store_bytes", &self.max_store_bytes)
            .field("strict_store", &self.strict_store)
            .field("log_format", &self.log_format)
            .field("peers", &self.peers)
            .field("peer_self", &self.peer_self)
            .field("peer_timeout_ms", &self.peer_timeout_ms)
            .field("peer_copies", &self.peer_copies)
            .field("peer_fills", &self.peer_fills)
            .finish()
    }
}

/// `dsas-server healthcheck`: one grpc.health.v1 Check, exit 0 when SERVING, 1 otherwise.
#[derive(Args, Clone, Debug)]
pub struct HealthcheckArgs {
    /// Server address: `host:port` or a URL (`http://...`, `https://...`).
    #[arg(long, env = "DSAS_HEALTHCHECK_ADDR", default_value = defaults::LISTEN)]
    pub addr: String,
    /// Service to check ("" = the whole server).
    #[arg(long, default_value = "")]
    pub service: String,
    /// PEM CA certificate to verify a TLS server with (implies https).
    #[arg(long, env = "DSAS_HEALTHCHECK_TLS_CA")]
    pub tls_ca: Option<PathBuf>,
    /// TLS server name to verify (default: the host of --addr).
    #[arg(long)]
    pub tls_domain: Option<String>,
    /// Give up after this many seconds.
    #[arg(long, default_value_t = 3.0)]
    pub timeout_secs: f64,
}

#[derive(Subcommand, Clone, Debug)]
pub enum Command {
    /// Check a running server's health (for container health checks).
    Healthcheck(HealthcheckArgs),
}

/// `dsas-server`: gRPC control-as-a-service for the shared-steering controller.
#[derive(Parser, Clone, Debug)]
#[command(name = "dsas-server", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    #[command(flatten)]
    pub config: Config,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_parse_and_metrics_can_be_off() {
        let cli = Cli::try_parse_from([
            "dsas-server",
            "--listen",
            "127.0.0.1:0",
            "--store",
            "/tmp/x",
            "--metrics-listen",
            "off",
            "--max-concurrent-syntheses",
            "3",
            "--auth-token",
            "secret",
        ])
        .unwrap();
        assert!(cli.command.is_none());
        let c = cli.config;
        assert_eq!(c.metrics_listen, MetricsListen(None));
        assert_eq!(c.max_concurrent_syntheses(), 3);
        let dbg = format!("{c:?}");
        assert!(!dbg.contains("secret") && dbg.contains("<set>"), "{dbg}");
        assert_eq!(c.auth_token().unwrap().as_deref(), Some("secret"));
    }

    #[test]
    fn hardening_flags_parse_and_zero_turns_a_timeout_off() {
        let cli = Cli::try_parse_from([
            "dsas-server",
            "--first-message-timeout-secs",
            "0",
            "--step-idle-timeout-secs",
            "2.5",
            "--max-connections",
            "7",
            "--log-format",
            "json",
            "--strict-store",
        ])
        .unwrap();
        let c = cli.config;
        assert_eq!(c.first_message_timeout(), None);
        assert_eq!(c.step_idle_timeout(), Some(Duration::from_millis(2500)));
        assert_eq!(c.max_connections, 7);
        assert_eq!(c.log_format, LogFormat::Json);
        assert!(c.strict_store);
        assert_eq!(
            Config::default().http2_keepalive_interval(),
            Some(Duration::from_secs(20))
        );
    }

    #[test]
    fn auth_token_file_is_read_and_conflicts_with_auth_token() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("token");
        std::fs::write(&f, "  s3cret \nignored\n").unwrap();
        let c = Config {
            auth_token_file: Some(f.clone()),
            ..Config::default()
        };
        assert_eq!(c.auth_token().unwrap().as_deref(), Some("s3cret"));
        std::fs::write(&f, "\n").unwrap();
        assert!(c.auth_token().unwrap_err().contains("first line is empty"));
        let missing = Config {
            auth_token_file: Some(dir.path().join("nope")),
            ..Config::default()
        };
        let e = missing.auth_token().unwrap_err();
        assert!(e.contains("--auth-token-file") && e.contains("nope"), "{e}");
        let f = f.to_str().unwrap();
        assert!(
            Cli::try_parse_from(["dsas-server", "--auth-token", "x", "--auth-token-file", f])
                .is_err()
        );
    }

    #[test]
    fn peer_fills_is_bounded_and_its_error_names_the_flag() {
        let parse = |v: &str| Cli::try_parse_from(["dsas-server", &format!("--peer-fills={v}")]);
        assert_eq!(parse("1").unwrap().config.peer_fills, 1);
        assert_eq!(parse("4096").unwrap().config.peer_fills, 4096);
        for bad in ["0", "4097", "-1", "many"] {
            let e = parse(bad).unwrap_err().to_string();
            assert!(e.contains("--peer-fills"), "{bad}: {e}");
        }
    }

    #[test]
    fn default_is_the_flags_defaults_with_metrics_off() {
        use clap::{CommandFactory, FromArgMatches};
        // The flags' defaults alone: the environment fallbacks switched off.
        let cmd = Cli::command().mut_args(|a| a.env(None));
        let matches = cmd.try_get_matches_from(["dsas-server"]).unwrap();
        let parsed = Cli::from_arg_matches(&matches).unwrap().config;
        assert_eq!(parsed.metrics_listen.to_string(), defaults::METRICS_LISTEN);
        let in_process = Config {
            metrics_listen: MetricsListen(None),
            ..parsed
        };
        assert!(in_process == Config::default(), "{in_process:?}");
    }

    #[test]
    fn tls_needs_both_files_and_healthcheck_is_a_subcommand() {
        assert!(Cli::try_parse_from(["dsas-server", "--tls-cert", "c.pem"]).is_err());
        let cli =
            Cli::try_parse_from(["dsas-server", "healthcheck", "--addr", "127.0.0.1:1"]).unwrap();
        match cli.command {
            Some(Command::Healthcheck(h)) => assert_eq!(h.addr, "127.0.0.1:1"),
            None => panic!("no subcommand"),
        }
    }
}
