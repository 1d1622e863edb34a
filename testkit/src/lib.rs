//! dsas-testkit: the real `dsas-server` binary as a child process, for the integration tests and for
//! `dsas bench step --spawn-server`; and [`Process`], any child that announces its address on stdout
//! (the bench's echo floor is one).
//!
//! ```no_run
//! use dsas_testkit::ServerProcess;
//!
//! // 127.0.0.1:0, a temporary store, metrics on; waits (bounded) for the "listening on" line.
//! let mut server = ServerProcess::builder().start().expect("dsas-server starts");
//! let url = server.url();
//! assert_eq!(server.metric("dsas_syntheses_total"), 0.0);
//! server.kill(); // SIGKILL, as a crash would
//! server.restart().expect("a new process on the same store and address");
//! # let _ = url;
//! // Dropped: SIGKILLed and reaped, then its temporary store removed.
//! ```
//!
//! The binary is found one way, [`dsas_server::find_binary`] (`$DSAS_SERVER_BIN`, else next to the
//! running executable or in its parent directory: build the workspace first). Its stderr goes to a log
//! file; a failed start reports the log, and a process dropped while its test panics prints it.

use std::ffi::{OsStr, OsString};
use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use dsas_server::Announcement;

pub use dsas_server::find_binary;

/// How long [`ServerBuilder::start`] waits for the announcement unless told otherwise.
pub const DEFAULT_STARTUP_TIMEOUT: Duration = Duration::from_secs(30);

/// How long [`ServerProcess::terminate`] waits for the exit after SIGTERM.
pub const EXIT_TIMEOUT: Duration = Duration::from_secs(30);

/// Why a child could not be started.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// The `dsas-server` executable was not found.
    #[error(transparent)]
    Binary(#[from] dsas_server::ServerError),
    /// The temporary store or log could not be made.
    #[error("temporary file: {0}")]
    Temp(std::io::Error),
    /// The executable could not be run.
    #[error("cannot start {what}: {source}")]
    Spawn {
        /// The child.
        what: String,
        /// Why.
        source: std::io::Error,
    },
    /// The child ended before it announced its address.
    #[error("{what} exited ({status}) before announcing its address; its log:\n{log}")]
    Exited {
        /// The child.
        what: String,
        /// Its exit status.
        status: String,
        /// Its stderr.
        log: String,
    },
    /// The child did not announce its address in time (it was killed).
    #[error("{what} did not announce its address within {seconds} s; its log:\n{log}")]
    Timeout {
        /// The child.
        what: String,
        /// The time it had.
        seconds: f64,
        /// Its stderr.
        log: String,
    },
}

/// A child process that has printed what its starter waited for. Its stdout is drained on a thread (so
/// that it never blocks on a full pipe), its stderr goes to a log file, its stdin is a pipe held open
/// (a child may take the end of its stdin as the signal to stop). SIGKILLed and reaped on drop; a drop
/// while the thread panics prints the log first.
#[derive(Debug)]
pub struct Process {
    child: Child,
    what: String,
    log: tempfile::NamedTempFile,
    _stdin: Option<ChildStdin>,
}

impl Process {
    /// Start `cmd` and feed `until` each stdout line until it returns `true`, for at most `wait`.
    pub fn spawn(
        mut cmd: Command,
        what: impl Into<String>,
        wait: Duration,
        mut until: impl FnMut(&str) -> bool,
    ) -> Result<Self, LaunchError> {
        let what = what.into();
        let log = tempfile::Builder::new()
            .prefix("dsas-testkit-log-")
            .suffix(".txt")
            .tempfile()
            .map_err(LaunchError::Temp)?;
        let stderr = log.reopen().map_err(LaunchError::Temp)?;
        cmd.stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(stderr);
        let mut child = cmd.spawn().map_err(|source| LaunchError::Spawn {
            what: what.clone(),
            source,
        })?;
        let stdin = child.stdin.take();
        let stdout = child.stdout.take();
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            let Some(stdout) = stdout else { return };
            let mut tx = Some(tx);
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                // Once nobody listens, keep draining.
                if tx.as_ref().is_some_and(|t| t.send(line).is_err()) {
                    tx = None;
                }
            }
        });
        let mut process = Process {
            child,
            what,
            log,
            _stdin: stdin,
        };
        let deadline = Instant::now() + wait;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match rx.recv_timeout(left) {
                Ok(line) => {
                    if until(&line) {
                        return Ok(process);
                    }
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    let status = process
                        .child
                        .wait()
                        .map_or_else(|e| e.to_string(), |s| s.to_string());
                    return Err(LaunchError::Exited {
                        what: process.what.clone(),
                        status,
                        log: process.log_text(),
                    });
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    process.kill();
                    return Err(LaunchError::Timeout {
                        what: process.what.clone(),
                        seconds: wait.as_secs_f64(),
                        log: process.log_text(),
                    });
                }
            }
        }
    }

    /// What the child is, for messages.
    pub fn what(&self) -> &str {
        &self.what
    }

    /// Its process id.
    pub fn id(&self) -> u32 {
        self.child.id()
    }

    /// What the child wrote on stderr so far.
    pub fn log_text(&self) -> String {
        std::fs::read_to_string(self.log.path()).unwrap_or_default()
    }

    /// SIGKILL and reap (nothing if it has already exited).
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// SIGTERM, then [`Process::wait_exit`] at most `limit`.
    pub fn terminate(&mut self, limit: Duration) -> ExitStatus {
        let sent = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        assert!(
            sent.as_ref().is_ok_and(ExitStatus::success),
            "kill -TERM {}: {sent:?}",
            self.what
        );
        self.wait_exit(limit)
    }

    /// Its exit status, waiting at most `limit`; panics with the log (after a SIGKILL) if it is still
    /// running then.
    pub fn wait_exit(&mut self, limit: Duration) -> ExitStatus {
        let deadline = Instant::now() + limit;
        loop {
            match self.child.try_wait() {
                Ok(Some(st)) => return st,
                Ok(None) => {}
                Err(e) => panic!("waiting for {}: {e}", self.what),
            }
            if Instant::now() > deadline {
                self.kill();
                panic!(
                    "{} did not exit within {limit:?}; its log:\n{}",
                    self.what,
                    self.log_text()
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Process {
    fn drop(&mut self) {
        self.kill();
        if std::thread::panicking() {
            eprintln!(
                "---- log of {} ----\n{}---- end of log ----",
                self.what,
                self.log_text()
            );
        }
    }
}

/// How to start a [`ServerProcess`]: `dsas-server --listen 127.0.0.1:0 --store STORE --metrics-listen
/// 127.0.0.1:0` with a temporary store, `RUST_LOG=info`, no `DSAS_*` variable of the caller's
/// environment.
#[derive(Debug, Clone)]
pub struct ServerBuilder {
    listen: String,
    store: Option<PathBuf>,
    metrics: bool,
    args: Vec<OsString>,
    envs: Vec<(OsString, OsString)>,
    wait: Duration,
}

impl Default for ServerBuilder {
    fn default() -> Self {
        Self {
            listen: "127.0.0.1:0".into(),
            store: None,
            metrics: true,
            args: Vec::new(),
            envs: vec![("RUST_LOG".into(), "info".into())],
            wait: DEFAULT_STARTUP_TIMEOUT,
        }
    }
}

impl ServerBuilder {
    /// Serve from `store` (kept) instead of a temporary store (removed when the process is dropped).
    pub fn store(mut self, store: impl Into<PathBuf>) -> Self {
        self.store = Some(store.into());
        self
    }

    /// Listen on `addr` (default `127.0.0.1:0`).
    pub fn listen(mut self, addr: impl Into<String>) -> Self {
        self.listen = addr.into();
        self
    }

    /// A metrics listener on `127.0.0.1:0` (default), or none.
    pub fn metrics(mut self, on: bool) -> Self {
        self.metrics = on;
        self
    }

    /// Further flags.
    pub fn args<I, S>(mut self, args: I) -> Self
    where
        I: IntoIterator<Item = S>,
        S: AsRef<OsStr>,
    {
        self.args
            .extend(args.into_iter().map(|a| a.as_ref().to_owned()));
        self
    }

    /// An environment variable of the child (`RUST_LOG` is `info` unless set here).
    pub fn env(mut self, key: impl AsRef<OsStr>, value: impl AsRef<OsStr>) -> Self {
        let key = key.as_ref().to_owned();
        self.envs.retain(|(k, _)| *k != key);
        self.envs.push((key, value.as_ref().to_owned()));
        self
    }

    /// How long to wait for the announcement (default [`DEFAULT_STARTUP_TIMEOUT`]).
    pub fn startup_timeout(mut self, wait: Duration) -> Self {
        self.wait = wait;
        self
    }

    /// Start it and wait for its announcement(s).
    pub fn start(self) -> Result<ServerProcess, LaunchError> {
        let (store, store_dir) = match &self.store {
            Some(s) => (s.clone(), None),
            None => {
                let d = tempfile::Builder::new()
                    .prefix("dsas-testkit-store-")
                    .tempdir()
                    .map_err(LaunchError::Temp)?;
                (d.path().join("store"), Some(d))
            }
        };
        let (process, addr, metrics) = self.spawn(&store)?;
        Ok(ServerProcess {
            process,
            addr,
            metrics,
            store,
            builder: self,
            _store_dir: store_dir,
        })
    }

    fn spawn(
        &self,
        store: &Path,
    ) -> Result<(Process, SocketAddr, Option<SocketAddr>), LaunchError> {
        let bin = find_binary()?;
        let mut cmd = Command::new(&bin);
        cmd.arg("--listen")
            .arg(&self.listen)
            .arg("--store")
            .arg(store)
            .arg("--metrics-listen")
            .arg(if self.metrics { "127.0.0.1:0" } else { "off" })
            .args(&self.args);
        for (k, _) in std::env::vars_os() {
            if k.to_string_lossy().starts_with("DSAS_") {
                cmd.env_remove(k);
            }
        }
        cmd.envs(self.envs.iter().map(|(k, v)| (k, v)));
        let (mut addr, mut metrics) = (None, None);
        let process = Process::spawn(cmd, bin.display().to_string(), self.wait, |line| {
            match Announcement::parse(line) {
                Some(Announcement::Listening(a)) => addr = Some(a),
                Some(Announcement::Metrics(a)) => metrics = Some(a),
                None => {}
            }
            addr.is_some() && (metrics.is_some() || !self.metrics)
        })?;
        let addr = addr.expect("announced");
        Ok((process, addr, metrics))
    }
}

/// A running `dsas-server` child (see the crate docs). Dropping it SIGKILLs the process, then removes
/// its temporary store.
#[derive(Debug)]
pub struct ServerProcess {
    // Declared first: dropped (killed) before the store directory is removed.
    process: Process,
    addr: SocketAddr,
    metrics: Option<SocketAddr>,
    store: PathBuf,
    builder: ServerBuilder,
    _store_dir: Option<tempfile::TempDir>,
}

impl ServerProcess {
    /// What to start; [`ServerBuilder::start`] starts it.
    pub fn builder() -> ServerBuilder {
        ServerBuilder::default()
    }

    /// The gRPC address.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// `http://ADDR`.
    pub fn url(&self) -> String {
        format!("http://{}", self.addr)
    }

    /// The metrics address, if metrics are on.
    pub fn metrics_addr(&self) -> Option<SocketAddr> {
        self.metrics
    }

    /// `http://ADDR/metrics`, if metrics are on.
    pub fn metrics_url(&self) -> Option<String> {
        self.metrics.map(|a| format!("http://{a}/metrics"))
    }

    /// The store directory.
    pub fn store(&self) -> &Path {
        &self.store
    }

    /// The child process.
    pub fn process(&mut self) -> &mut Process {
        &mut self.process
    }

    /// What the server logged so far.
    pub fn log_text(&self) -> String {
        self.process.log_text()
    }

    /// The `/metrics` text; panics (with the log) when it cannot be read.
    pub fn metrics_text(&self) -> String {
        let url = self.metrics_url().expect("metrics are off");
        dsas_proto::metrics::scrape(&url, Duration::from_secs(10))
            .unwrap_or_else(|e| panic!("{e}; server log:\n{}", self.log_text()))
    }

    /// An unlabelled sample, e.g. `dsas_syntheses_total`; panics when it is not there.
    pub fn metric(&self, name: &str) -> f64 {
        let text = self.metrics_text();
        dsas_proto::metrics::sample(&text, name).unwrap_or_else(|| panic!("{name} not in\n{text}"))
    }

    /// SIGKILL and reap: a crash, as far as the store can tell.
    pub fn kill(&mut self) {
        self.process.kill();
    }

    /// A new process on the same store and address, with the same flags (the old one is killed first
    /// if it still runs).
    pub fn restart(&mut self) -> Result<(), LaunchError> {
        self.process.kill();
        let again = self.builder.clone().listen(self.addr.to_string());
        let (process, addr, metrics) = again.spawn(&self.store)?;
        (self.process, self.addr, self.metrics) = (process, addr, metrics);
        Ok(())
    }

    /// SIGTERM and the exit status (at most [`EXIT_TIMEOUT`]).
    pub fn terminate(mut self) -> ExitStatus {
        self.process.terminate(EXIT_TIMEOUT)
    }

    /// The exit status, waiting at most `limit`.
    pub fn wait_exit(&mut self, limit: Duration) -> ExitStatus {
        self.process.wait_exit(limit)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sh(script: &str) -> Command {
        let mut c = Command::new("sh");
        c.args(["-c", script]);
        c
    }

    #[test]
    fn a_child_is_ready_when_it_says_so_and_killed_on_drop() {
        let mut seen = Vec::new();
        let p = Process::spawn(
            sh("echo noise; echo >&2 to the log; echo ready 42; exec sleep 30"),
            "sh",
            Duration::from_secs(10),
            |l| {
                seen.push(l.to_string());
                l.starts_with("ready")
            },
        )
        .unwrap();
        assert_eq!(seen, ["noise", "ready 42"]);
        // The log is written by the child; give it the moment it may need.
        let t = Instant::now();
        while p.log_text().is_empty() && t.elapsed() < Duration::from_secs(5) {
            std::thread::sleep(Duration::from_millis(10));
        }
        assert_eq!(p.log_text(), "to the log\n");
        let pid = p.id();
        drop(p);
        let alive = Command::new("kill")
            .args(["-0", &pid.to_string()])
            .stderr(Stdio::null())
            .status()
            .unwrap();
        assert!(!alive.success(), "pid {pid} still running");
    }

    #[test]
    fn an_early_exit_or_a_silent_child_is_an_error_with_its_log() {
        let e = Process::spawn(
            sh("echo >&2 cannot open the store; exit 3"),
            "sh",
            Duration::from_secs(10),
            |_| false,
        )
        .unwrap_err();
        let LaunchError::Exited { status, log, .. } = &e else {
            panic!("{e}")
        };
        assert!(status.contains('3'), "{status}");
        assert_eq!(log, "cannot open the store\n");
        let t = Instant::now();
        let e = Process::spawn(
            sh("echo not yet; exec sleep 30"),
            "sh",
            Duration::from_millis(300),
            |_| false,
        )
        .unwrap_err();
        assert!(matches!(e, LaunchError::Timeout { .. }), "{e}");
        assert!(t.elapsed() < Duration::from_secs(5));
    }

    #[test]
    fn wait_exit_and_terminate_report_the_status() {
        let mut p = Process::spawn(
            sh("echo up; exec sleep 30"),
            "sh",
            Duration::from_secs(10),
            |l| l == "up",
        )
        .unwrap();
        let st = p.terminate(Duration::from_secs(10));
        assert!(!st.success(), "SIGTERM ends sleep with a signal: {st}");
    }
}
