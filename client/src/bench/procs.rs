//! Child processes of the benchmark: the echo floor (this executable, `bench echo-server`) and, with
//! `--spawn-server`, a `dsas-server` from the same target directory. Both print `... listening on
//! ADDR` on stdout once bound; both are killed when the benchmark ends (or drops them).

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;

use tokio::io::{AsyncBufReadExt, BufReader, Lines};
use tokio::process::{Child, ChildStdin, ChildStdout, Command};

/// A child that printed its address.
pub struct Spawned {
    pub addr: SocketAddr,
    what: String,
    child: Child,
    // Held open: the echo exits at end of file; the server's later stdout lines have a reader.
    _stdin: Option<ChildStdin>,
    _stdout: Lines<BufReader<ChildStdout>>,
}

impl Spawned {
    /// Start `cmd` and wait (at most `wait`) for the line `prefix ADDR` on its stdout.
    pub async fn start(
        mut cmd: Command,
        what: &str,
        prefix: &str,
        wait: Duration,
    ) -> Result<Self, String> {
        cmd.stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .kill_on_drop(true);
        let mut child = cmd
            .spawn()
            .map_err(|e| format!("cannot start {what}: {e}"))?;
        let stdin = child.stdin.take();
        let stdout = child
            .stdout
            .take()
            .ok_or_else(|| format!("{what}: no stdout"))?;
        let mut lines = BufReader::new(stdout).lines();
        let found = tokio::time::timeout(wait, async {
            while let Some(line) = lines.next_line().await? {
                if let Some(rest) = line.strip_prefix(prefix) {
                    return Ok::<_, std::io::Error>(Some(rest.trim().to_string()));
                }
            }
            Ok(None)
        })
        .await;
        let addr = match found {
            Ok(Ok(Some(a))) => a,
            Ok(Ok(None)) => {
                let status = child.wait().await.map_err(|e| e.to_string())?;
                return Err(format!(
                    "{what} exited ({status}) before printing {prefix:?} ADDR"
                ));
            }
            Ok(Err(e)) => return Err(format!("{what}: reading its stdout: {e}")),
            Err(_) => {
                return Err(format!(
                    "{what} did not print {prefix:?} ADDR within {} s",
                    wait.as_secs()
                ))
            }
        };
        let addr = addr
            .parse()
            .map_err(|e| format!("{what} printed an unreadable address {addr:?}: {e}"))?;
        Ok(Self {
            addr,
            what: what.to_string(),
            child,
            _stdin: stdin,
            _stdout: lines,
        })
    }

    /// Kill the child and reap it.
    pub async fn stop(mut self) {
        if let Err(e) = self.child.start_kill() {
            tracing::debug!(what = %self.what, error = %e, "kill");
        }
        let _ = self.child.wait().await;
    }
}

/// The echo floor: this executable's hidden `bench echo-server`, answering with `reply_hex`.
pub async fn spawn_echo(reply_hex: &str) -> Result<Spawned, String> {
    let exe = std::env::current_exe()
        .map_err(|e| format!("cannot find this executable to spawn the echo: {e}"))?;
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
    Spawned::start(
        cmd,
        "the echo server (dsas bench echo-server)",
        super::echo::LISTENING,
        Duration::from_secs(30),
    )
    .await
}

/// `dsas-server` next to this executable (cargo puts both in `target/PROFILE/`; test binaries sit
/// one level lower, in `deps/`), or `$DSAS_SERVER_BIN`.
pub fn find_server_binary() -> Result<PathBuf, String> {
    if let Some(p) = std::env::var_os("DSAS_SERVER_BIN") {
        let p = PathBuf::from(p);
        return if p.is_file() {
            Ok(p)
        } else {
            Err(format!(
                "--spawn-server: DSAS_SERVER_BIN={} is not a file",
                p.display()
            ))
        };
    }
    let exe = std::env::current_exe()
        .map_err(|e| format!("--spawn-server: cannot find this executable: {e}"))?;
    let name = format!("dsas-server{}", std::env::consts::EXE_SUFFIX);
    let dir = exe.parent().unwrap_or(Path::new("."));
    let candidates = [Some(dir.join(&name)), dir.parent().map(|d| d.join(&name))];
    candidates
        .into_iter()
        .flatten()
        .find(|p| p.is_file())
        .ok_or_else(|| {
            format!(
                "--spawn-server: no {name} next to {} (build it: cargo build --release -p dsas-server; \
                 or set DSAS_SERVER_BIN, or use --server URL)",
                exe.display()
            )
        })
}

/// `dsas-server --listen 127.0.0.1:0 --store STORE --metrics-listen off`; logs at `warn` unless
/// `RUST_LOG` says otherwise.
pub async fn spawn_server(store: &Path) -> Result<Spawned, String> {
    let bin = find_server_binary()?;
    let mut cmd = Command::new(&bin);
    cmd.arg("--listen")
        .arg("127.0.0.1:0")
        .arg("--store")
        .arg(store)
        .arg("--metrics-listen")
        .arg("off");
    if std::env::var_os("RUST_LOG").is_none() {
        cmd.env("RUST_LOG", "warn");
    }
    Spawned::start(
        cmd,
        &format!("{}", bin.display()),
        "dsas-server listening on",
        Duration::from_secs(60),
    )
    .await
}
