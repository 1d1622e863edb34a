//! Helpers for the integration tests: start the real `dsas-server` binary on 127.0.0.1:0 with a temp
//! store, talk to it over gRPC and /metrics, and share one synthesised store between tests.
#![allow(dead_code)]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use dsas_proto::v1 as pb;
use dsas_proto::v1::shared_control_client::SharedControlClient;
use tonic::transport::Channel;
use tonic_health::pb::health_check_response::ServingStatus;
use tonic_health::pb::{health_client::HealthClient, HealthCheckRequest};

pub const BIN: &str = env!("CARGO_BIN_EXE_dsas-server");

/// A running `dsas-server` child. Dropping it SIGKILLs the process.
pub struct Server {
    pub child: Child,
    pub addr: SocketAddr,
    pub metrics: Option<SocketAddr>,
    pub store: PathBuf,
    pub log: PathBuf,
}

pub struct Opts<'a> {
    pub metrics: bool,
    pub extra: &'a [&'a str],
}

impl Default for Opts<'_> {
    fn default() -> Self {
        Self {
            metrics: true,
            extra: &[],
        }
    }
}

impl Server {
    /// Start on `store` and wait for the "listening on" line (and the metrics line).
    pub fn start(store: &Path, opts: Opts<'_>) -> Server {
        let log = store.with_extension(format!("log.{}", rand_suffix()));
        let mut cmd = Command::new(BIN);
        cmd.args(["--listen", "127.0.0.1:0", "--store"])
            .arg(store)
            .args([
                "--metrics-listen",
                if opts.metrics { "127.0.0.1:0" } else { "off" },
            ])
            .args(opts.extra)
            .env_remove("DSAS_AUTH_TOKEN")
            .env("RUST_LOG", "info")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(&log).expect("log file"));
        let mut child = cmd.spawn().expect("spawn dsas-server");
        let stdout = child.stdout.take().expect("stdout");
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let deadline = Instant::now() + Duration::from_secs(30);
        let mut addr = None;
        let mut metrics = None;
        while addr.is_none() || (opts.metrics && metrics.is_none()) {
            let left = deadline.saturating_duration_since(Instant::now());
            let line = match rx.recv_timeout(left) {
                Ok(l) => l,
                Err(_) => {
                    let _ = child.kill();
                    panic!(
                        "dsas-server printed no listening line; log:\n{}",
                        std::fs::read_to_string(&log).unwrap_or_default()
                    );
                }
            };
            if let Some(a) = line.strip_prefix("dsas-server listening on ") {
                addr = Some(a.trim().parse().expect("address"));
            } else if let Some(m) = line.strip_prefix("dsas-server metrics on http://") {
                metrics = Some(
                    m.trim()
                        .trim_end_matches("/metrics")
                        .parse()
                        .expect("metrics address"),
                );
            }
        }
        Server {
            child,
            addr: addr.unwrap(),
            metrics,
            store: store.to_path_buf(),
            log,
        }
    }

    pub fn url(&self) -> String {
        format!("http://{}", self.addr)
    }

    pub async fn client(&self) -> SharedControlClient<Channel> {
        SharedControlClient::connect(self.url())
            .await
            .expect("connect")
            .max_decoding_message_size(64 << 20)
    }

    pub async fn health(&self) -> Result<ServingStatus, tonic::Status> {
        let channel = tonic::transport::Endpoint::from_shared(self.url())
            .expect("url")
            .connect()
            .await
            .map_err(|e| tonic::Status::unavailable(e.to_string()))?;
        let mut h = HealthClient::new(channel);
        let r = h
            .check(HealthCheckRequest {
                service: String::new(),
            })
            .await?;
        Ok(r.into_inner().status())
    }

    /// Wait until health reports SERVING.
    pub async fn wait_serving(&self) {
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            if let Ok(ServingStatus::Serving) = self.health().await {
                return;
            }
            assert!(
                Instant::now() < deadline,
                "never SERVING; log:\n{}",
                self.log_text()
            );
            tokio::time::sleep(Duration::from_millis(25)).await;
        }
    }

    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// The /metrics text.
    pub fn metrics_text(&self) -> String {
        let addr = self.metrics.expect("metrics enabled");
        let mut s = TcpStream::connect(addr).expect("metrics connect");
        s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
        write!(
            s,
            "GET /metrics HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
        )
        .unwrap();
        let mut out = String::new();
        s.read_to_string(&mut out).unwrap();
        assert!(out.starts_with("HTTP/1.1 200"), "{out}");
        out
    }

    /// A metric sample without labels, e.g. `dsas_syntheses_total`.
    pub fn metric(&self, name: &str) -> f64 {
        let text = self.metrics_text();
        text.lines()
            .find_map(|l| {
                let (k, v) = l.split_once(' ')?;
                (k == name).then(|| v.trim().parse().ok()).flatten()
            })
            .unwrap_or_else(|| panic!("{name} not in\n{text}"))
    }

    /// SIGTERM; wait for the exit status.
    pub fn terminate(mut self) -> std::process::ExitStatus {
        let st = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status()
            .expect("kill");
        assert!(st.success());
        self.wait_exit(Duration::from_secs(30))
    }

    pub fn wait_exit(&mut self, limit: Duration) -> std::process::ExitStatus {
        let deadline = Instant::now() + limit;
        loop {
            if let Some(st) = self.child.try_wait().expect("wait") {
                return st;
            }
            if Instant::now() > deadline {
                let _ = self.child.kill();
                panic!("dsas-server did not exit; log:\n{}", self.log_text());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// SIGKILL and reap.
    pub fn kill(mut self) {
        self.child.kill().expect("SIGKILL");
        let _ = self.child.wait();
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn rand_suffix() -> String {
    use std::sync::atomic::{AtomicU32, Ordering};
    static N: AtomicU32 = AtomicU32::new(0);
    format!(
        "{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

/// The cheap design: one tau_1 candidate (two SDP solves), everything else the paper's.
pub fn cheap_request() -> pb::SynthesizeRequest {
    pb::SynthesizeRequest {
        design: Some(pb::DesignSpec {
            tau_1_candidates: vec![0.5],
            ..Default::default()
        }),
        ..Default::default()
    }
}

/// A fresh temp dir under cargo's target/tmp, removed when the guard drops (declare it before the
/// `Server`, so that the server is killed first).
pub fn temp_dir() -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix("dsas-server-test-")
        .tempdir_in(env!("CARGO_TARGET_TMPDIR"))
        .expect("tempdir")
}

struct Template {
    store: PathBuf,
    id: String,
}

/// One store holding the cheap design's gain set, synthesised once per test binary by a real server
/// that then exits cleanly (SIGTERM), so the directory is closed and can be copied.
fn template() -> &'static Template {
    static T: OnceLock<Template> = OnceLock::new();
    T.get_or_init(|| {
        // Own thread and runtime: callers are inside #[tokio::test] runtimes.
        std::thread::spawn(|| {
            // Lives as long as the test process (statics are not dropped): kept under target/tmp.
            let store = temp_dir().keep().join("template-store");
            let server = Server::start(&store, Opts::default());
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .unwrap();
            let t0 = Instant::now();
            // The runtime (and so the client connection) is gone before SIGTERM.
            let id = rt.block_on(async {
                server.wait_serving().await;
                let mut c = server.client().await;
                let r = c
                    .synthesize(cheap_request())
                    .await
                    .expect("synthesize")
                    .into_inner();
                r.gain_set.expect("gain set").id
            });
            drop(rt);
            eprintln!(
                "template store: cheap synthesis took {:.1} s",
                t0.elapsed().as_secs_f64()
            );
            let st = server.terminate();
            assert!(st.success(), "{st}");
            Template { store, id }
        })
        .join()
        .expect("template thread")
    })
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let dst = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &dst);
        } else {
            std::fs::copy(e.path(), dst).unwrap();
        }
    }
}

/// The template store itself (copy it before serving from it).
pub fn template_store() -> PathBuf {
    template().store.clone()
}

/// A copy of the template store and the id of its gain set.
pub fn store_with_cheap_gain_set() -> (tempfile::TempDir, PathBuf, String) {
    let t = template();
    let tmp = temp_dir();
    let dst = tmp.path().join("store");
    copy_dir(&t.store, &dst);
    (tmp, dst, t.id.clone())
}

/// A Step request for `id` (empty: none) at a benign state.
pub fn step_req(id: &str, seq: u64, y_l: f64) -> pb::StepRequest {
    pb::StepRequest {
        gain_set_id: id.to_string(),
        seq,
        t: seq as f64 * 0.01,
        state: Some(pb::VehicleState {
            v_y: 0.01,
            r: 0.002,
            psi_l: 0.003,
            y_l,
            delta: 0.001,
            delta_dot: 0.0,
        }),
        v_x: 20.0,
        driver_torque: 0.5,
        driver_state: 0.8,
    }
}
