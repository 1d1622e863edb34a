//! `dsas bench step`: lockstep Step round trips (send one request, wait for its reply, send the
//! next) on N concurrent streams, against the server and against the echo floor in the same run, with
//! the same client code; then `GetGainSet` latency for a stored gain set.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use dsas_proto::bench::v1::step_echo_client::StepEchoClient;
use dsas_proto::v1::shared_control_client::SharedControlClient;
use dsas_proto::v1::{
    GetGainSetRequest, StepRequest, StepResponse, SynthesizeRequest, VehicleState,
};
use prost::Message;
use serde::Serialize;
use tokio::sync::{mpsc, Barrier};
use tokio_stream::wrappers::ReceiverStream;
use tonic::metadata::AsciiMetadataValue;
use tonic::transport::{Channel, Endpoint};
use tonic::{Request, Status, Streaming};

use super::procs::{self, Spawned};
use crate::stats::{load_average, percentiles, Percentiles};

/// The targets.
pub const P50_RATIO_MAX: f64 = 1.2;
pub const THROUGHPUT_RATIO_MIN: f64 = 0.8;
pub const THROUGHPUT_STREAMS: u32 = 64;
pub const GET_GAIN_SET_P99_MAX_MS: f64 = 1.0;
/// Unmeasured GetGainSet calls before the measured ones.
pub const GET_WARMUP: u32 = 20;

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

/// One target's figures over all rounds.
#[derive(Debug, Clone, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct TargetReport {
    /// Measured round trips (streams x steps x rounds).
    pub steps: u64,
    /// Sum of the rounds' wall times (first measured send to last measured reply).
    pub seconds: f64,
    pub steps_per_second: f64,
    pub latency: Percentiles,
    /// Replies with a non-empty `fault`.
    pub faults: u64,
    /// Mean encoded size of the replies, bytes.
    pub response_bytes_mean: f64,
    pub rounds: Vec<RoundReport>,
}

/// One round of one target.
#[derive(Debug, Clone, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct RoundReport {
    pub round: u32,
    pub seconds: f64,
    pub steps_per_second: f64,
    pub p50_us: f64,
    pub p99_us: f64,
}

/// Server over echo.
#[derive(Debug, Clone, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct Ratios {
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    /// Server steps/s over echo steps/s.
    pub steps_per_second: f64,
}

#[derive(Debug, Clone, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct GetGainSetReport {
    pub calls: u32,
    pub warmup: u32,
    pub response_bytes: u64,
    pub latency: Percentiles,
}

#[derive(Debug, Clone, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct Targets {
    pub p50_ratio_max: f64,
    pub p50_met: bool,
    pub steps_per_second_ratio_min: f64,
    /// The throughput target is defined at this many streams.
    pub steps_per_second_streams: u32,
    /// Judged on this run whatever its stream count; see `streams`.
    pub steps_per_second_met: bool,
    pub get_gain_set_p99_max_ms: f64,
    /// `None` when GetGainSet was not measured.
    pub get_gain_set_met: Option<bool>,
}

/// The whole report of `dsas bench step`.
#[derive(Debug, Clone, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct StepReport {
    /// The server's URL (for a spawned server, its address).
    pub server: String,
    pub spawned_server: bool,
    pub gain_set_id: String,
    /// Synthesize answered from the store (`None` with --gain-set-id).
    pub gain_set_cached: Option<bool>,
    pub streams: u32,
    pub steps_per_stream: u32,
    pub warmup: u32,
    pub rounds: u32,
    /// "per-stream" or "shared".
    pub connections: String,
    /// Encoded size of a measured request, bytes (the first of a stream also carries the id).
    pub request_bytes: u64,
    /// The reply the echo sends (a real reply of the server), bytes.
    pub echo_reply_bytes: u64,
    pub load_average_before: Option<[f64; 3]>,
    pub load_average_after: Option<[f64; 3]>,
    pub echo: TargetReport,
    pub step: TargetReport,
    pub ratios: Ratios,
    pub get_gain_set: Option<GetGainSetReport>,
    pub targets: Targets,
}

/// The two services measured, behind the one lockstep loop.
#[derive(Clone)]
enum StepClient {
    Server(SharedControlClient<Channel>, Option<AsciiMetadataValue>),
    Echo(StepEchoClient<Channel>),
}

impl StepClient {
    async fn open(
        &mut self,
        outbound: ReceiverStream<StepRequest>,
    ) -> Result<Streaming<StepResponse>, Status> {
        let mut req = Request::new(outbound);
        let resp = match self {
            StepClient::Server(c, auth) => {
                if let Some(a) = auth {
                    req.metadata_mut().insert("authorization", a.clone());
                }
                c.step(req).await?
            }
            StepClient::Echo(c) => c.step(req).await?,
        };
        Ok(resp.into_inner())
    }
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Which {
    Echo,
    Server,
}

impl Which {
    fn name(self) -> &'static str {
        match self {
            Which::Echo => "echo",
            Which::Server => "Step",
        }
    }
}

/// The request of step `seq`: a slow, smooth manoeuvre inside the gain set's premise range.
fn sample(seq: u64, v_x: f64) -> StepRequest {
    let ph = seq as f64 * 0.01;
    StepRequest {
        gain_set_id: String::new(),
        seq,
        t: seq as f64 * 1e-3,
        state: Some(VehicleState {
            v_y: 0.05 * (ph + 0.1).sin(),
            r: 0.02 * (ph + 0.3).sin(),
            psi_l: 0.01 * (ph + 0.6).sin(),
            y_l: 0.2 * (ph + 0.9).sin(),
            delta: 0.005 * (ph + 1.2).sin(),
            delta_dot: 0.01 * (ph + 0.2).cos(),
        }),
        v_x,
        driver_torque: (0.5 * ph + 0.4).sin(),
        driver_state: 0.8,
    }
}

struct StreamOut {
    latencies_ns: Vec<u64>,
    faults: u64,
    response_bytes: u64,
    finished: Instant,
}

/// One open stream in lockstep.
struct Lockstep {
    tx: mpsc::Sender<StepRequest>,
    inbound: Streaming<StepResponse>,
    last_seq: u64,
    /// Sent with the first request only.
    gain_set_id: Option<String>,
    v_x: f64,
}

impl Lockstep {
    async fn open(client: &mut StepClient, gain_set_id: &str, v_x: f64) -> Result<Self, String> {
        let (tx, rx) = mpsc::channel::<StepRequest>(1);
        let inbound = client
            .open(ReceiverStream::new(rx))
            .await
            .map_err(|s| format!("opening the stream: {s}"))?;
        Ok(Self {
            tx,
            inbound,
            last_seq: 0,
            gain_set_id: Some(gain_set_id.to_string()),
            v_x,
        })
    }

    /// Send the next request and wait for its reply: (round trip in ns, reply).
    async fn round_trip(&mut self) -> Result<(u64, StepResponse), String> {
        let seq = self.last_seq + 1;
        self.last_seq = seq;
        let mut req = sample(seq, self.v_x);
        if let Some(id) = self.gain_set_id.take() {
            req.gain_set_id = id;
        }
        let t0 = Instant::now();
        if self.tx.send(req).await.is_err() {
            return Err(match self.inbound.message().await {
                Err(s) => format!("request {seq}: the stream ended: {s}"),
                Ok(_) => format!("request {seq}: the stream ended"),
            });
        }
        let reply = self
            .inbound
            .message()
            .await
            .map_err(|s| format!("reply to request {seq}: {s}"))?
            .ok_or_else(|| format!("the stream ended before the reply to request {seq}"))?;
        let ns = t0.elapsed().as_nanos() as u64;
        if reply.seq != seq {
            return Err(format!("reply seq {} to request seq {seq}", reply.seq));
        }
        Ok((ns, reply))
    }

    /// Half-close and expect the peer to end the stream cleanly.
    async fn finish(self) -> Result<(), String> {
        let Self {
            tx, mut inbound, ..
        } = self;
        drop(tx);
        match inbound.message().await {
            Ok(None) => Ok(()),
            Ok(Some(r)) => Err(format!("a reply (seq {}) after the last request", r.seq)),
            Err(s) => Err(format!("ending the stream: {s}")),
        }
    }
}

/// One stream of a round: `warmup` unmeasured round trips, the barrier, `steps` measured ones,
/// then a clean end of stream. Reaches the barrier even when it fails, so a round never hangs.
async fn lockstep(
    mut client: StepClient,
    gain_set_id: String,
    v_x: f64,
    warmup: u32,
    steps: u32,
    barrier: Arc<Barrier>,
) -> Result<StreamOut, String> {
    let warmed = async {
        let mut ls = Lockstep::open(&mut client, &gain_set_id, v_x).await?;
        for _ in 0..warmup {
            ls.round_trip().await?;
        }
        Ok::<_, String>(ls)
    }
    .await;
    barrier.wait().await;
    let mut ls = warmed?;
    let mut out = StreamOut {
        latencies_ns: Vec::with_capacity(steps as usize),
        faults: 0,
        response_bytes: 0,
        finished: Instant::now(),
    };
    for _ in 0..steps {
        let (ns, reply) = ls.round_trip().await?;
        out.latencies_ns.push(ns);
        out.faults += u64::from(!reply.fault.is_empty());
        out.response_bytes += reply.encoded_len() as u64;
    }
    out.finished = Instant::now();
    ls.finish().await?;
    Ok(out)
}

struct RoundOut {
    latencies_ns: Vec<u64>,
    seconds: f64,
    faults: u64,
    response_bytes: u64,
}

/// All streams of one target at once; wall time from the barrier to the last measured reply.
async fn run_round(
    clients: &[StepClient],
    gain_set_id: &str,
    v_x: f64,
    warmup: u32,
    steps: u32,
) -> Result<RoundOut, String> {
    let barrier = Arc::new(Barrier::new(clients.len() + 1));
    let tasks: Vec<_> = clients
        .iter()
        .map(|c| {
            tokio::spawn(lockstep(
                c.clone(),
                gain_set_id.to_string(),
                v_x,
                warmup,
                steps,
                barrier.clone(),
            ))
        })
        .collect();
    barrier.wait().await;
    let t0 = Instant::now();
    let mut outs = Vec::with_capacity(tasks.len());
    let mut first_error = None;
    for (k, t) in tasks.into_iter().enumerate() {
        match t.await {
            Ok(Ok(o)) => outs.push(o),
            Ok(Err(e)) => {
                first_error.get_or_insert(format!("stream {k}: {e}"));
            }
            Err(e) => {
                first_error.get_or_insert(format!("stream {k}: task failed: {e}"));
            }
        }
    }
    if let Some(e) = first_error {
        return Err(e);
    }
    let end = outs.iter().map(|o| o.finished).max().unwrap_or(t0);
    let mut r = RoundOut {
        latencies_ns: Vec::with_capacity(outs.len() * steps as usize),
        seconds: end.duration_since(t0).as_secs_f64(),
        faults: 0,
        response_bytes: 0,
    };
    for o in outs {
        r.latencies_ns.extend_from_slice(&o.latencies_ns);
        r.faults += o.faults;
        r.response_bytes += o.response_bytes;
    }
    Ok(r)
}

#[derive(Default)]
struct Accum {
    latencies_ns: Vec<u64>,
    seconds: f64,
    faults: u64,
    response_bytes: u64,
    rounds: Vec<RoundReport>,
}

impl Accum {
    fn add(&mut self, round: u32, mut r: RoundOut) {
        let n = r.latencies_ns.len() as u64;
        let p = percentiles(&mut r.latencies_ns);
        self.rounds.push(RoundReport {
            round,
            seconds: r.seconds,
            steps_per_second: rate(n, r.seconds),
            p50_us: p.as_ref().map_or(0.0, |p| p.p50_us),
            p99_us: p.as_ref().map_or(0.0, |p| p.p99_us),
        });
        self.latencies_ns.append(&mut r.latencies_ns);
        self.seconds += r.seconds;
        self.faults += r.faults;
        self.response_bytes += r.response_bytes;
    }

    fn report(mut self) -> Result<TargetReport, String> {
        let steps = self.latencies_ns.len() as u64;
        let latency = percentiles(&mut self.latencies_ns).ok_or("no round trips measured")?;
        Ok(TargetReport {
            steps,
            seconds: self.seconds,
            steps_per_second: rate(steps, self.seconds),
            latency,
            faults: self.faults,
            response_bytes_mean: self.response_bytes as f64 / steps as f64,
            rounds: self.rounds,
        })
    }
}

fn rate(n: u64, seconds: f64) -> f64 {
    if seconds > 0.0 {
        n as f64 / seconds
    } else {
        0.0
    }
}

/// `--server`: a plaintext http URL (a bare host:port gets `http://`).
fn server_url(s: &str) -> Result<String, String> {
    let url = if s.contains("://") {
        s.to_string()
    } else {
        format!("http://{s}")
    };
    if url.starts_with("https://") {
        return Err(format!(
            "--server {s}: TLS is not supported by dsas bench (it measures the plaintext transport)"
        ));
    }
    if !url.starts_with("http://") {
        return Err(format!("--server {s}: expected http://HOST:PORT"));
    }
    Endpoint::from_shared(url.clone()).map_err(|e| format!("--server {s}: {e}"))?;
    Ok(url)
}

async fn connect(url: &str, flag: &str) -> Result<Channel, String> {
    Endpoint::from_shared(url.to_string())
        .map_err(|e| format!("{flag} {url}: {e}"))?
        .tcp_nodelay(true)
        .connect_timeout(Duration::from_secs(10))
        .connect()
        .await
        .map_err(|e| format!("{flag} {url}: cannot connect: {}", chain(&e)))
}

/// An error and its sources, `a: b: c` (tonic's transport error alone says only "transport error").
fn chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cur = e.source();
    while let Some(c) = cur {
        let t = c.to_string();
        if !s.ends_with(&t) {
            s.push_str(": ");
            s.push_str(&t);
        }
        cur = c.source();
    }
    s
}

/// `streams` channels: each its own connection, or one shared.
async fn channels(
    url: &str,
    flag: &str,
    streams: u32,
    shared: bool,
) -> Result<Vec<Channel>, String> {
    if shared {
        let c = connect(url, flag).await?;
        return Ok(vec![c; streams as usize]);
    }
    let mut v = Vec::with_capacity(streams as usize);
    for _ in 0..streams {
        v.push(connect(url, flag).await?);
    }
    Ok(v)
}

fn with_auth<T>(msg: T, auth: &Option<AsciiMetadataValue>) -> Request<T> {
    let mut r = Request::new(msg);
    if let Some(a) = auth {
        r.metadata_mut().insert("authorization", a.clone());
    }
    r
}

fn progress(quiet: bool, msg: impl std::fmt::Display) {
    if !quiet {
        eprintln!("dsas bench: {msg}");
    }
}

/// A spawned server and its temporary store, removed on drop of the guard.
struct TempStore(Option<PathBuf>);

impl Drop for TempStore {
    fn drop(&mut self) {
        if let Some(d) = self.0.take() {
            let _ = std::fs::remove_dir_all(d);
        }
    }
}

/// `dsas bench step`: measure and report (human text, or JSON with `--json`).
pub async fn run(args: StepArgs) -> Result<(), String> {
    let report = measure(&args).await?;
    if args.json {
        let text = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
        println!("{text}");
    } else {
        print!("{}", describe(&report));
    }
    Ok(())
}

/// Everything `dsas bench step` measures.
pub async fn measure(args: &StepArgs) -> Result<StepReport, String> {
    let auth = match &args.auth_token {
        Some(t) => Some(
            format!("Bearer {t}")
                .parse::<AsciiMetadataValue>()
                .map_err(|_| "--auth-token: not a valid header value".to_string())?,
        ),
        None => None,
    };
    if args.store.is_some() && !args.spawn_server {
        return Err(
            "--store is the store of --spawn-server's server; with --server it has no use".into(),
        );
    }
    let wanted_id = match &args.gain_set_id {
        Some(id) => {
            let id = id.trim().to_ascii_lowercase();
            if id.len() != 64 || !id.bytes().all(|b| b.is_ascii_hexdigit()) {
                return Err(format!(
                    "--gain-set-id {id:?}: expected 64 hex digits (the id of a stored gain set)"
                ));
            }
            Some(id)
        }
        None => None,
    };
    let request = match &args.problem {
        Some(p) => {
            let problem: dsas_control::Problem =
                crate::synth::read_json(p, "--problem").map_err(|e| e.to_string())?;
            SynthesizeRequest::from(&problem)
        }
        None => SynthesizeRequest::default(),
    };
    let load_before = load_average();

    // The server: given, or spawned on a temporary (or the given) store.
    let mut _temp = TempStore(None);
    let mut spawned: Option<Spawned> = None;
    let url = match &args.server {
        Some(s) => server_url(s)?,
        None => {
            let store = match &args.store {
                Some(d) => d.clone(),
                None => {
                    let nanos = std::time::SystemTime::now()
                        .duration_since(std::time::UNIX_EPOCH)
                        .map_or(0, |d| d.subsec_nanos());
                    let d = std::env::temp_dir()
                        .join(format!("dsas-bench-store-{}-{nanos}", std::process::id()));
                    _temp = TempStore(Some(d.clone()));
                    d
                }
            };
            let s = procs::spawn_server(&store).await?;
            let url = format!("http://{}", s.addr);
            progress(
                args.quiet,
                format_args!("spawned dsas-server on {url}, store {}", store.display()),
            );
            spawned = Some(s);
            url
        }
    };
    let result = measure_against(args, &url, wanted_id, request, auth).await;
    if let Some(s) = spawned {
        s.stop().await;
    }
    let mut report = result?;
    report.spawned_server = args.spawn_server;
    report.load_average_before = load_before;
    report.load_average_after = load_average();
    Ok(report)
}

async fn measure_against(
    args: &StepArgs,
    url: &str,
    wanted_id: Option<String>,
    request: SynthesizeRequest,
    auth: Option<AsciiMetadataValue>,
) -> Result<StepReport, String> {
    let control_channel = connect(url, "--server").await?;
    let mut control = SharedControlClient::new(control_channel);

    // The gain set.
    let (gain_set_id, cached) = match wanted_id {
        Some(id) => (id, None),
        None => {
            progress(
                args.quiet,
                "Synthesize (a cache hit if the store has the gain set; else about 40 s of synthesis)",
            );
            let r = control
                .synthesize(with_auth(request, &auth))
                .await
                .map_err(|s| format!("Synthesize: {s}"))?
                .into_inner();
            let g = r.gain_set.ok_or("Synthesize: the reply has no gain set")?;
            (g.id, Some(r.cached))
        }
    };
    let g = control
        .get_gain_set(with_auth(
            GetGainSetRequest {
                id: gain_set_id.clone(),
            },
            &auth,
        ))
        .await
        .map_err(|s| {
            if s.code() == tonic::Code::NotFound {
                format!("--gain-set-id {gain_set_id}: the server has no such gain set ({s})")
            } else {
                format!("GetGainSet {gain_set_id}: {s}")
            }
        })?
        .into_inner();
    let premises = g.premises.unwrap_or_default();
    let v_x = 0.5 * (premises.speed_min_mps + premises.speed_max_mps);

    // A real reply for the echo to send.
    let mut probe_client = StepClient::Server(control.clone(), auth.clone());
    let mut probe = Lockstep::open(&mut probe_client, &gain_set_id, v_x)
        .await
        .map_err(|e| format!("Step: {e}"))?;
    let (_, first) = probe.round_trip().await.map_err(|e| format!("Step: {e}"))?;
    let (_, reply) = probe.round_trip().await.map_err(|e| format!("Step: {e}"))?;
    probe.finish().await.map_err(|e| format!("Step: {e}"))?;
    for r in [&first, &reply] {
        if !r.fault.is_empty() {
            return Err(format!(
                "Step: the benchmark's sample faulted on gain set {gain_set_id}: {}",
                r.fault
            ));
        }
    }
    let reply_bytes = reply.encode_to_vec();
    let request_bytes = sample(2, v_x).encoded_len() as u64;

    // The echo floor, in its own process.
    let echo = procs::spawn_echo(&hex::encode(&reply_bytes)).await?;
    let echo_url = format!("http://{}", echo.addr);
    let result = async {
        let echo_clients: Vec<StepClient> =
            channels(&echo_url, "echo", args.streams, args.shared_connection)
                .await?
                .into_iter()
                .map(|c| StepClient::Echo(StepEchoClient::new(c)))
                .collect();
        let server_clients: Vec<StepClient> =
            channels(url, "--server", args.streams, args.shared_connection)
                .await?
                .into_iter()
                .map(|c| StepClient::Server(SharedControlClient::new(c), auth.clone()))
                .collect();
        let (mut echo_acc, mut server_acc) = (Accum::default(), Accum::default());
        for round in 1..=args.rounds {
            let order = if round % 2 == 1 {
                [Which::Echo, Which::Server]
            } else {
                [Which::Server, Which::Echo]
            };
            for which in order {
                let clients = match which {
                    Which::Echo => &echo_clients,
                    Which::Server => &server_clients,
                };
                let r = run_round(clients, &gain_set_id, v_x, args.warmup, args.steps)
                    .await
                    .map_err(|e| format!("{} round {round}: {e}", which.name()))?;
                progress(
                    args.quiet,
                    format_args!(
                        "round {round}/{}: {:<4} {} streams x {} steps in {:.3} s",
                        args.rounds,
                        which.name(),
                        args.streams,
                        args.steps,
                        r.seconds
                    ),
                );
                match which {
                    Which::Echo => echo_acc.add(round, r),
                    Which::Server => server_acc.add(round, r),
                }
            }
        }
        Ok::<_, String>((echo_acc.report()?, server_acc.report()?))
    }
    .await;
    echo.stop().await;
    let (echo, step) = result?;

    // GetGainSet of the stored gain set, one call at a time.
    let get_gain_set = if args.get_calls > 0 {
        let mut ns = Vec::with_capacity(args.get_calls as usize);
        let mut bytes = 0;
        for k in 0..GET_WARMUP + args.get_calls {
            let req = with_auth(
                GetGainSetRequest {
                    id: gain_set_id.clone(),
                },
                &auth,
            );
            let t0 = Instant::now();
            let g = control
                .get_gain_set(req)
                .await
                .map_err(|s| format!("GetGainSet {gain_set_id}: {s}"))?
                .into_inner();
            let el = t0.elapsed().as_nanos() as u64;
            if k >= GET_WARMUP {
                ns.push(el);
            }
            bytes = g.encoded_len() as u64;
        }
        let latency = percentiles(&mut ns).ok_or("no GetGainSet call measured")?;
        Some(GetGainSetReport {
            calls: args.get_calls,
            warmup: GET_WARMUP,
            response_bytes: bytes,
            latency,
        })
    } else {
        None
    };

    let ratio = |a: f64, b: f64| if b > 0.0 { a / b } else { f64::NAN };
    let ratios = Ratios {
        p50: ratio(step.latency.p50_us, echo.latency.p50_us),
        p90: ratio(step.latency.p90_us, echo.latency.p90_us),
        p99: ratio(step.latency.p99_us, echo.latency.p99_us),
        steps_per_second: ratio(step.steps_per_second, echo.steps_per_second),
    };
    let targets = Targets {
        p50_ratio_max: P50_RATIO_MAX,
        p50_met: ratios.p50 <= P50_RATIO_MAX,
        steps_per_second_ratio_min: THROUGHPUT_RATIO_MIN,
        steps_per_second_streams: THROUGHPUT_STREAMS,
        steps_per_second_met: ratios.steps_per_second >= THROUGHPUT_RATIO_MIN,
        get_gain_set_p99_max_ms: GET_GAIN_SET_P99_MAX_MS,
        get_gain_set_met: get_gain_set
            .as_ref()
            .map(|g| g.latency.p99_us <= GET_GAIN_SET_P99_MAX_MS * 1e3),
    };
    Ok(StepReport {
        server: url.to_string(),
        spawned_server: false,
        gain_set_id,
        gain_set_cached: cached,
        streams: args.streams,
        steps_per_stream: args.steps,
        warmup: args.warmup,
        rounds: args.rounds,
        connections: if args.shared_connection {
            "shared"
        } else {
            "per-stream"
        }
        .to_string(),
        request_bytes,
        echo_reply_bytes: reply_bytes.len() as u64,
        load_average_before: None,
        load_average_after: None,
        echo,
        step,
        ratios,
        get_gain_set,
        targets,
    })
}

fn load(l: &Option<[f64; 3]>) -> String {
    match l {
        Some([a, b, c]) => format!("{a:.2} {b:.2} {c:.2}"),
        None => "unknown".to_string(),
    }
}

fn met(ok: bool) -> &'static str {
    if ok {
        "met"
    } else {
        "NOT met"
    }
}

/// The human report.
pub fn describe(r: &StepReport) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ =
        writeln!(
        s,
        "dsas bench step: {} streams x {} steps x {} rounds (warm-up {} per stream and round), \
         {} HTTP/2 connection{}",
        r.streams,
        r.steps_per_stream,
        r.rounds,
        r.warmup,
        if r.connections == "shared" { "one shared" } else { "one per stream:" },
        if r.connections == "shared" { "" } else { " each its own" },
    );
    let _ = writeln!(
        s,
        "server {}{}, gain set {}{}",
        r.server,
        if r.spawned_server { " (spawned)" } else { "" },
        r.gain_set_id,
        match r.gain_set_cached {
            Some(true) => " (Synthesize: cached)",
            Some(false) => " (Synthesize: synthesised now)",
            None => "",
        }
    );
    let _ = writeln!(
        s,
        "request {} B, reply {:.1} B (echo {:.1} B); load average before {}, after {}",
        r.request_bytes,
        r.step.response_bytes_mean,
        r.echo.response_bytes_mean,
        load(&r.load_average_before),
        load(&r.load_average_after)
    );
    let _ = writeln!(
        s,
        "\n{:<22}{:>9}{:>9}{:>9}{:>9}{:>9}{:>12}",
        "round trip (us)", "p50", "p90", "p99", "p99.9", "max", "steps/s"
    );
    for (name, t) in [("echo (floor)", &r.echo), ("Step (dsas-server)", &r.step)] {
        let l = &t.latency;
        let _ = writeln!(
            s,
            "{name:<22}{:>9.1}{:>9.1}{:>9.1}{:>9.1}{:>9.1}{:>12.0}",
            l.p50_us, l.p90_us, l.p99_us, l.p999_us, l.max_us, t.steps_per_second
        );
    }
    let _ = writeln!(
        s,
        "{:<22}{:>8.2}x{:>8.2}x{:>8.2}x{:>18}{:>11.2}x",
        "Step / echo", r.ratios.p50, r.ratios.p90, r.ratios.p99, "", r.ratios.steps_per_second
    );
    for (name, t) in [("echo", &r.echo), ("Step", &r.step)] {
        let per: Vec<String> = t
            .rounds
            .iter()
            .map(|x| format!("{:.0}/s p50 {:.1}", x.steps_per_second, x.p50_us))
            .collect();
        let _ = writeln!(s, "  {name} per round: {}", per.join("; "));
    }
    if r.step.faults > 0 {
        let _ = writeln!(s, "  Step replies with a fault: {}", r.step.faults);
    }
    if let Some(g) = &r.get_gain_set {
        let l = &g.latency;
        let _ = writeln!(
            s,
            "\nGetGainSet (cache hit, {} calls after {} warm-up, {} B): p50 {:.1} us, p90 {:.1} us, \
             p99 {:.1} us, max {:.1} us",
            g.calls, g.warmup, g.response_bytes, l.p50_us, l.p90_us, l.p99_us, l.max_us
        );
    }
    let t = &r.targets;
    let _ = writeln!(s, "\ntargets:");
    let _ = writeln!(
        s,
        "  Step p50 <= {:.1}x echo p50: {} ({:.2}x)",
        t.p50_ratio_max,
        met(t.p50_met),
        r.ratios.p50
    );
    let _ = writeln!(
        s,
        "  Step steps/s >= {:.0} % of echo at {} streams: {} ({:.0} %){}",
        t.steps_per_second_ratio_min * 100.0,
        t.steps_per_second_streams,
        met(t.steps_per_second_met),
        r.ratios.steps_per_second * 100.0,
        if r.streams == t.steps_per_second_streams {
            String::new()
        } else {
            format!(" -- this run has {} streams", r.streams)
        }
    );
    match (&r.get_gain_set, t.get_gain_set_met) {
        (Some(g), Some(ok)) => {
            let _ = writeln!(
                s,
                "  GetGainSet p99 <= {:.0} ms: {} ({:.3} ms)",
                t.get_gain_set_p99_max_ms,
                met(ok),
                g.latency.p99_us / 1e3
            );
        }
        _ => {
            let _ = writeln!(s, "  GetGainSet: not measured (--get-calls 0)");
        }
    }
    s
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
            .starts_with("--server"));
        assert!(server_url("ftp://h:2").unwrap_err().starts_with("--server"));
    }

    #[test]
    fn samples_are_finite_and_of_constant_size() {
        let n = sample(2, 17.0).encoded_len();
        for seq in 2..100 {
            let r = sample(seq, 17.0);
            let s = r.state.unwrap();
            for v in [s.v_y, s.r, s.psi_l, s.y_l, s.delta, s.delta_dot, r.t] {
                assert!(v.is_finite() && v != 0.0);
            }
            assert_eq!(sample(seq, 17.0).encoded_len(), n, "seq {seq}");
        }
    }
}
