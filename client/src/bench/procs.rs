//! The benchmark's child processes, started by the test kit (`dsas-testkit`): the echo floor (this
//! executable's hidden `bench echo-server`) and, with `--spawn-server`, `dsas-server` on
//! `127.0.0.1:0`. Both are killed when dropped.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

use dsas_testkit::{Process, ServerProcess};

use crate::error::ClientError;

/// How long a child may take to announce its address.
const STARTUP: Duration = Duration::from_secs(60);

/// The echo floor, answering with `reply_hex`, and its address.
pub async fn spawn_echo(reply_hex: &str) -> Result<(Process, SocketAddr), ClientError> {
    let exe = std::env::current_exe().map_err(|e| {
        ClientError::Internal(format!(
            "cannot find this executable to spawn the echo: {e}"
        ))
    })?;
    let mut cmd = Command::new(exe);
    cmd.args([
        "bench",
        "echo-server",
        "--listen",
        "127.0.0.1:0",
        "--exit-on-stdin-eof",
        "--reply",
        reply_hex,
    ]);
    blocking(move || {
        let mut addr = None;
        let p = Process::spawn(
            cmd,
            "the echo server (dsas bench echo-server)",
            STARTUP,
            |line| {
                addr = line
                    .strip_prefix(super::echo::LISTENING)
                    .and_then(|a| a.trim().parse().ok());
                addr.is_some()
            },
        )
        .map_err(|e| ClientError::Internal(e.to_string()))?;
        Ok((p, addr.expect("announced")))
    })
    .await
}

/// `dsas-server` on `127.0.0.1:0` with metrics off, on `store` (default: a temporary store removed
/// with the process); logs at `warn` unless `RUST_LOG` says otherwise.
pub async fn spawn_server(store: Option<PathBuf>) -> Result<ServerProcess, ClientError> {
    let level = std::env::var("RUST_LOG").unwrap_or_else(|_| "warn".into());
    let mut b = ServerProcess::builder()
        .metrics(false)
        .env("RUST_LOG", level)
        .startup_timeout(STARTUP);
    if let Some(s) = store {
        b = b.store(s);
    }
    blocking(move || {
        b.start()
            .map_err(|e| ClientError::Internal(e.to_string()).context("--spawn-server"))
    })
    .await
}

/// `f` on the blocking pool (a start waits for the child's line).
async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> Result<T, ClientError> + Send + 'static,
) -> Result<T, ClientError> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| ClientError::Internal(format!("starting a child process: {e}")))?
}
