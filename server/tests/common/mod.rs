//! Helpers for the integration tests: the real `dsas-server` binary on 127.0.0.1:0 (started by
//! `dsas-testkit`), gRPC and health on it, and one synthesised store shared between tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use dsas_proto::v1 as pb;
use dsas_proto::v1::shared_control_client::SharedControlClient;
use dsas_testkit::ServerProcess;
use tonic::transport::Channel;
use tonic_health::pb::health_check_response::ServingStatus;
use tonic_health::pb::{health_client::HealthClient, HealthCheckRequest};

/// The real `dsas-server`, started by the test kit.
pub(crate) type Server = ServerProcess;

pub(crate) struct Opts<'a> {
    pub(crate) metrics: bool,
    pub(crate) extra: &'a [&'a str],
}

impl Default for Opts<'_> {
    fn default() -> Self {
        Self {
            metrics: true,
            extra: &[],
        }
    }
}

/// Start on `store` and wait for the "listening on" line (and the metrics line).
pub(crate) fn start(store: &Path, opts: Opts<'_>) -> Server {
    ServerProcess::builder()
        .store(store)
        .metrics(opts.metrics)
        .args(opts.extra)
        .start()
        .unwrap_or_else(|e| panic!("{e}"))
}

/// The `dsas-server` executable (for its subcommands and scripts).
pub(crate) fn bin() -> PathBuf {
    dsas_testkit::find_binary().unwrap_or_else(|e| panic!("{e}"))
}

/// gRPC and health on a [`Server`].
pub(crate) trait Grpc {
    async fn client(&self) -> SharedControlClient<Channel>;
    async fn health(&self) -> Result<ServingStatus, tonic::Status>;
    /// Wait until health reports SERVING.
    async fn wait_serving(&self);
}

impl Grpc for Server {
    async fn client(&self) -> SharedControlClient<Channel> {
        SharedControlClient::connect(self.url())
            .await
            .expect("connect")
            .max_decoding_message_size(64 << 20)
    }

    async fn health(&self) -> Result<ServingStatus, tonic::Status> {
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

    async fn wait_serving(&self) {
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
}

/// The cheap design: one tau_1 candidate (two SDP solves), everything else the paper's.
pub(crate) fn cheap_request() -> pb::SynthesizeRequest {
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
pub(crate) fn temp_dir() -> tempfile::TempDir {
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
            let server = start(&store, Opts::default());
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
pub(crate) fn template_store() -> PathBuf {
    template().store.clone()
}

/// A copy of the template store and the id of its gain set.
pub(crate) fn store_with_cheap_gain_set() -> (tempfile::TempDir, PathBuf, String) {
    let t = template();
    let tmp = temp_dir();
    let dst = tmp.path().join("store");
    copy_dir(&t.store, &dst);
    (tmp, dst, t.id.clone())
}

/// A Step request for `id` (empty: none) at a benign state.
pub(crate) fn step_req(id: &str, seq: u64, y_l: f64) -> pb::StepRequest {
    pb::StepRequest {
        gain_set_id: id.to_string(),
        seq,
        t: seq as f64 * 0.01,
        state: Some((&[0.01, 0.002, 0.003, y_l, 0.001, 0.0]).into()),
        v_x: Some(20.0),
        driver_torque: Some(0.5),
        driver_state: Some(0.8),
        curvature: None,
    }
}
