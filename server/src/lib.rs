//! dsas-server: gRPC control-as-a-service for the shared-steering controller.
//!
//! A library first, so that tests and `dsas demo` can run the server in-process:
//!
//! ```no_run
//! # async fn demo() -> Result<(), dsas_server::ServerError> {
//! let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
//! let addr = listener.local_addr()?;
//! let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
//! let server = tokio::spawn(dsas_server::serve(
//!     dsas_server::Config::with_store("/tmp/dsas-demo-store"),
//!     listener,
//!     async { let _ = stop_rx.await; },
//! ));
//! // ... talk to http://{addr} (RPCs wait while the store opens) ...
//! # let _ = addr;
//! let _ = stop_tx.send(());
//! server.await.expect("server task")?;
//! # Ok(()) }
//! ```
//!
//! Services: `dsas.v1.SharedControl` ([`service`]), `grpc.health.v1.Health` (NOT_SERVING until the
//! gain store is open and again during shutdown), server reflection v1 and v1alpha. Optional TLS and
//! bearer-token auth (health exempt). Prometheus text at `/metrics` on its own listener ([`metrics`]).
//! Shutdown: health NOT_SERVING, Step streams end with UNAVAILABLE, in-flight RPCs get
//! `--shutdown-grace-secs` to finish, the store is flushed.

pub mod auth;
pub mod batch;
pub mod config;
pub mod core;
pub mod error;
pub mod memory;
pub mod metrics;
pub mod peers;
pub mod process;
pub mod routing;
pub mod service;
pub mod step;
pub mod transport;

use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use dsas_gain_store::{GainStore, IntegrityReport, StoreLimits, StoreOptions};
use dsas_proto::v1::shared_control_server::SharedControlServer;
use tokio::net::TcpListener;
use tokio::sync::{oneshot, watch};
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Identity, Server, ServerTlsConfig};
use tonic_health::ServingStatus;
use tracing::{error, info, info_span, warn};

pub use crate::config::{Cli, Command, Config, HealthcheckArgs, LogFormat, MetricsListen};
pub use crate::error::ServiceError;
pub use crate::process::{find_binary, Announcement, LISTENING_PREFIX};

use crate::auth::BearerAuth;
use crate::core::{Core, StoreState};
use crate::metrics::Metrics;
use crate::service::SharedControlService;
use crate::step::StepTimeouts;
use crate::transport::{limited_incoming, OversizeIsExhausted};

/// Why the server could not start or stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    #[error("I/O: {0}")]
    Io(#[from] std::io::Error),
    #[error("gRPC transport: {0}")]
    Transport(#[from] tonic::transport::Error),
    #[error("reflection: {0}")]
    Reflection(#[from] tonic_reflection::server::Error),
    #[error("TLS: {0}")]
    Tls(String),
    /// A flag's value cannot be used (a token file that cannot be read, ...).
    #[error("configuration: {0}")]
    Config(String),
    #[error("gain store: {0}")]
    Store(String),
    /// The `dsas-server` executable was not found ([`process::find_binary`]).
    #[error("{0}")]
    Binary(String),
    /// `dsas-server healthcheck` could not ask (the status it got is its `Ok`).
    #[error("{0}")]
    Healthcheck(String),
}

/// The health-reported name of the main service.
const SERVICE_NAME: &str = dsas_proto::SHARED_CONTROL_SERVICE;

/// The health entry of the gain store's integrity check: SERVING when the store opened clean,
/// NOT_SERVING when records were lost or damaged (the server itself still serves what is intact).
pub const STORE_INTEGRITY_HEALTH: &str = "dsas.v1.GainStore/integrity";

/// The error and its sources, `: `-separated (tonic's transport errors say only "transport error"
/// and keep the reason in their sources).
fn error_chain(e: &dyn std::error::Error) -> String {
    let mut out = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        out.push_str(": ");
        out.push_str(&s.to_string());
        source = s.source();
    }
    out
}

/// Log, count and report (health) what the store's integrity check found.
async fn report_integrity(
    report: &IntegrityReport,
    metrics: &Metrics,
    health: &tonic_health::server::HealthReporter,
) {
    metrics
        .store_records_missing
        .set(report.missing.len() as i64);
    metrics
        .store_records_damaged
        .set(report.damaged.len() as i64);
    if report.is_clean() {
        if !report.manifest_found && report.found > 0 {
            warn!(records = report.found, "gain store has no manifest: records checked by their checksums only (a manifest is written now)");
        }
        health
            .set_service_status(STORE_INTEGRITY_HEALTH, ServingStatus::Serving)
            .await;
        return;
    }
    let list = |ids: &[dsas_gain_store::GainSetId]| {
        let mut s: Vec<String> = ids.iter().take(20).map(|i| i.to_hex()).collect();
        if ids.len() > 20 {
            s.push(format!("... {} more", ids.len() - 20));
        }
        s.join(", ")
    };
    error!(
        report = %report,
        missing = %list(&report.missing),
        damaged = %list(&report.damaged),
        "GAIN STORE INTEGRITY CHECK FAILED: records were lost or damaged while the server was stopped; \
         they are not served and will be synthesised again on request (use --strict-store to refuse \
         to start instead)"
    );
    health
        .set_service_status(STORE_INTEGRITY_HEALTH, ServingStatus::NotServing)
        .await;
}
async fn set_health(h: &tonic_health::server::HealthReporter, status: ServingStatus) {
    h.set_service_status("", status).await;
    h.set_service_status(SERVICE_NAME, status).await;
}

/// Serve on `listener` until `shutdown` resolves; metrics on `config.metrics_listen` if set.
pub async fn serve(
    config: Config,
    listener: TcpListener,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServerError> {
    let metrics_listener = match config.metrics_listen.0 {
        Some(a) => Some(TcpListener::bind(a).await?),
        None => None,
    };
    serve_with(config, listener, metrics_listener, shutdown).await
}

/// Like [`serve`], with the metrics listener bound by the caller (`None`: no metrics endpoint).
pub async fn serve_with(
    config: Config,
    listener: TcpListener,
    metrics_listener: Option<TcpListener>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServerError> {
    serve_announced(config, listener, metrics_listener, shutdown, || Ok(())).await
}

/// Like [`serve_with`]; `announce` runs once the configuration (TLS, the token) has loaded, right
/// before the first connection is accepted.
async fn serve_announced(
    config: Config,
    listener: TcpListener,
    metrics_listener: Option<TcpListener>,
    shutdown: impl Future<Output = ()> + Send + 'static,
    announce: impl FnOnce() -> std::io::Result<()>,
) -> Result<(), ServerError> {
    let grpc_addr = listener.local_addr()?;
    let metrics_addr = metrics_listener
        .as_ref()
        .map(|l| l.local_addr())
        .transpose()?;
    info!(
        config = ?config,
        grpc = %grpc_addr,
        metrics = %metrics::describe(metrics_addr),
        "effective configuration"
    );

    let metrics = Arc::new(Metrics::new());
    let (store_tx, store_rx) = watch::channel(StoreState::Opening);
    let token = config.auth_token().map_err(ServerError::Config)?;
    let peers = peers::Peers::new(
        &config.peers,
        config.peer_self.as_deref(),
        config.peer_timeout(),
        config.peer_copies,
        config.peer_fills,
        token.as_deref(),
    )
    .map_err(ServerError::Config)?;
    let core = Core::with_peers(
        store_rx,
        config.max_concurrent_syntheses(),
        config.max_pending_syntheses,
        metrics.clone(),
        peers,
    );
    let (drain_tx, drain_rx) = watch::channel(false);

    let (mut health, health_svc) = tonic_health::server::health_reporter();
    set_health(&health, ServingStatus::NotServing).await;

    let reflection = || {
        tonic_reflection::server::Builder::configure()
            .register_encoded_file_descriptor_set(dsas_proto::FILE_DESCRIPTOR_SET)
            .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
    };
    let reflection_v1 = reflection().build_v1()?;
    let reflection_v1alpha = reflection().build_v1alpha()?;

    let auth = BearerAuth::new(token.as_deref());
    let timeouts = StepTimeouts {
        first_message: config.first_message_timeout(),
        idle: config.step_idle_timeout(),
    };
    let control = SharedControlServer::new(SharedControlService::new(
        core.clone(),
        config.max_step_streams,
        config.fault_ramp_rate,
        timeouts,
        drain_rx.clone(),
    ))
    .max_decoding_message_size(config.max_message_bytes)
    .max_encoding_message_size(config.max_message_bytes);

    let mut builder = Server::builder()
        .max_concurrent_streams(config.max_concurrent_streams)
        .http2_keepalive_interval(config.http2_keepalive_interval())
        .http2_keepalive_timeout(Some(config.http2_keepalive_timeout()))
        .trace_fn(|req| info_span!("rpc", method = %req.uri().path()));
    if let (Some(cert), Some(key)) = (&config.tls_cert, &config.tls_key) {
        let read = |flag: &str, p: &std::path::Path| {
            std::fs::read(p).map_err(|e| ServerError::Tls(format!("{flag} {}: {e}", p.display())))
        };
        let identity = Identity::from_pem(read("--tls-cert", cert)?, read("--tls-key", key)?);
        builder = builder
            .tls_config(ServerTlsConfig::new().identity(identity))
            .map_err(|e| {
                ServerError::Tls(format!(
                    "--tls-cert {} / --tls-key {}: {}",
                    cert.display(),
                    key.display(),
                    error_chain(&e)
                ))
            })?;
    }
    let router = builder
        .add_service(health_svc)
        .add_service(OversizeIsExhausted(InterceptedService::new(
            control,
            auth.clone(),
        )))
        .add_service(InterceptedService::new(reflection_v1, auth.clone()))
        .add_service(InterceptedService::new(reflection_v1alpha, auth));

    let incoming = limited_incoming(
        listener,
        config.max_connections,
        config.first_message_timeout(),
        metrics.clone(),
    );
    announce()?;
    let mut drain_signal = drain_rx.clone();
    let server = router.serve_with_incoming_shutdown(incoming, async move {
        let _ = drain_signal.wait_for(|d| *d).await;
    });
    tokio::pin!(server);

    // Metrics endpoint.
    let metrics_task = metrics_listener.map(|l| {
        let mut stop = drain_rx.clone();
        tokio::spawn(metrics::serve_metrics(l, metrics.clone(), async move {
            let _ = stop.wait_for(|d| *d).await;
        }))
    });

    if let Some(every) = config.memory_trim() {
        tokio::spawn(memory::trim_after_load(
            metrics.clone(),
            every,
            drain_rx.clone(),
        ));
    }

    // Open the store off the runtime; SERVING once it is open.
    let (fatal_tx, fatal_rx) = oneshot::channel::<String>();
    {
        let dir = config.store.clone();
        let health = health.clone();
        let store_tx = store_tx.clone();
        let evicted = metrics.clone();
        let options = StoreOptions {
            limits: StoreLimits {
                max_records: config.max_store_records.max(1),
                max_bytes: config.max_store_bytes.max(1),
            },
            strict: config.strict_store,
            on_evict: Some(Arc::new(move |id: &dsas_gain_store::GainSetId| {
                evicted.store_evictions.inc();
                info!(gain_set_id = %id, "gain set evicted (least recently used; the store is at its bound)");
            })),
            ..StoreOptions::default()
        };
        let metrics = metrics.clone();
        tokio::spawn(async move {
            let opened =
                tokio::task::spawn_blocking(move || GainStore::open_with(&dir, options)).await;
            match opened {
                Ok(Ok((store, report))) => {
                    report_integrity(&report, &metrics, &health).await;
                    info!(
                        records = store.len(),
                        bytes = store.bytes(),
                        "gain store open"
                    );
                    let _ = store_tx.send(StoreState::Open(store));
                    set_health(&health, ServingStatus::Serving).await;
                }
                Ok(Err(e)) => {
                    let _ = store_tx.send(StoreState::Failed(e.to_string()));
                    let _ = fatal_tx.send(e.to_string());
                }
                Err(e) => {
                    let _ = store_tx.send(StoreState::Failed(e.to_string()));
                    let _ = fatal_tx.send(e.to_string());
                }
            }
        });
    }

    let mut outcome: Result<(), ServerError> = Ok(());
    let mut shutdown = std::pin::pin!(shutdown);
    let mut fatal_rx = fatal_rx;
    let ended_early = tokio::select! {
        r = &mut server => {
            if let Err(e) = r {
                error!(error = %e, "gRPC server failed");
                outcome = Err(e.into());
            }
            true
        }
        _ = &mut shutdown => {
            info!("shutdown requested");
            false
        }
        Ok(msg) = &mut fatal_rx => {
            error!(error = %msg, "cannot open the gain store");
            outcome = Err(ServerError::Store(msg));
            false
        }
    };

    // Drain: NOT_SERVING, stop accepting, end Step and health-watch streams, let RPCs finish.
    set_health(&health, ServingStatus::NotServing).await;
    let _ = drain_tx.send(true);
    health.clear_service_status("").await;
    health.clear_service_status(SERVICE_NAME).await;
    health.clear_service_status(STORE_INTEGRITY_HEALTH).await;
    if !ended_early {
        let grace = config.shutdown_grace();
        match tokio::time::timeout(grace, &mut server).await {
            Ok(Ok(())) => info!("all connections drained"),
            Ok(Err(e)) => {
                warn!(error = %e, "gRPC server ended with an error while draining");
            }
            Err(_) => warn!(
                grace_secs = grace.as_secs_f64(),
                "in-flight RPCs still running after the grace period; closing them"
            ),
        }
    }
    if let Some(t) = metrics_task {
        match tokio::time::timeout(Duration::from_secs(2), t).await {
            Ok(Ok(Err(e))) => warn!(error = %e, "metrics endpoint failed"),
            Err(_) => warn!("metrics endpoint did not stop in time"),
            _ => {}
        }
    }

    // Flush the store.
    let store = match &*store_tx.borrow() {
        StoreState::Open(s) => Some(s.clone()),
        _ => None,
    };
    if let Some(store) = store {
        match tokio::task::spawn_blocking(move || store.flush()).await {
            Ok(Ok(())) => info!("gain store flushed"),
            Ok(Err(e)) => {
                error!(error = %e, "gain store flush failed");
                if outcome.is_ok() {
                    outcome = Err(ServerError::Store(e.to_string()));
                }
            }
            Err(e) => error!(error = %e, "gain store flush task failed"),
        }
    }
    info!("server stopped");
    outcome
}

/// Resolves on SIGTERM or SIGINT.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        if let Err(e) = tokio::signal::ctrl_c().await {
            warn!(error = %e, "cannot listen for SIGINT");
            std::future::pending::<()>().await;
        }
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(e) => {
                warn!(error = %e, "cannot listen for SIGTERM");
                std::future::pending::<()>().await;
            }
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => info!("SIGINT"),
        _ = term => info!("SIGTERM"),
    }
}

/// The `dsas-server` process: bind, load the configuration (TLS, the token), print the
/// [`Announcement`]s `dsas-server listening on ADDR` (and `dsas-server metrics on
/// http://ADDR/metrics`) on stdout, serve until SIGTERM/SIGINT.
pub async fn run(config: Config) -> Result<(), ServerError> {
    use std::io::Write;
    let listener = TcpListener::bind(config.listen).await?;
    let metrics_listener = match config.metrics_listen.0 {
        Some(a) => Some(TcpListener::bind(a).await?),
        None => None,
    };
    let grpc = Announcement::Listening(listener.local_addr()?);
    let metrics = metrics_listener
        .as_ref()
        .map(|l| l.local_addr().map(Announcement::Metrics))
        .transpose()?;
    let announce = move || {
        let mut out = std::io::stdout().lock();
        writeln!(out, "{}", grpc.line())?;
        if let Some(m) = metrics {
            writeln!(out, "{}", m.line())?;
        }
        out.flush()
    };
    serve_announced(
        config,
        listener,
        metrics_listener,
        shutdown_signal(),
        announce,
    )
    .await
}

/// `dsas-server healthcheck`: the serving status of `args.service` as grpc.health.v1 reports it.
pub async fn healthcheck(args: &HealthcheckArgs) -> Result<ServingStatus, ServerError> {
    let fail = ServerError::Healthcheck;
    use tonic::transport::{Certificate, ClientTlsConfig, Endpoint};
    use tonic_health::pb::health_check_response::ServingStatus as Pb;
    use tonic_health::pb::{health_client::HealthClient, HealthCheckRequest};

    let url = if args.addr.contains("://") {
        args.addr.clone()
    } else if args.tls_ca.is_some() {
        format!("https://{}", args.addr)
    } else {
        format!("http://{}", args.addr)
    };
    let timeout = Duration::try_from_secs_f64(args.timeout_secs.max(0.001))
        .map_err(|e| fail(format!("--timeout-secs: {e}")))?;
    let mut endpoint = Endpoint::from_shared(url.clone())
        .map_err(|e| fail(format!("{url}: {e}")))?
        .connect_timeout(timeout)
        .timeout(timeout);
    if let Some(ca) = &args.tls_ca {
        let pem = std::fs::read(ca).map_err(|e| fail(format!("{}: {e}", ca.display())))?;
        let mut tls = ClientTlsConfig::new().ca_certificate(Certificate::from_pem(pem));
        if let Some(d) = &args.tls_domain {
            tls = tls.domain_name(d.clone());
        }
        endpoint = endpoint.tls_config(tls).map_err(|e| fail(e.to_string()))?;
    }
    let channel = tokio::time::timeout(timeout, endpoint.connect())
        .await
        .map_err(|_| fail(format!("{url}: connect timed out")))?
        .map_err(|e| fail(format!("{url}: {e}")))?;
    let resp = HealthClient::new(channel)
        .check(HealthCheckRequest {
            service: args.service.clone(),
        })
        .await
        .map_err(|s| fail(format!("{url}: {:?}: {}", s.code(), s.message())))?;
    Ok(match resp.into_inner().status() {
        Pb::Serving => ServingStatus::Serving,
        Pb::NotServing => ServingStatus::NotServing,
        Pb::Unknown | Pb::ServiceUnknown => ServingStatus::Unknown,
    })
}
