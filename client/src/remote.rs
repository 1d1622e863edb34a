//! The server as the control source: `Synthesize` over gRPC, then one `Step` stream per simulator in
//! lockstep (send sample `seq`, wait for its reply, integrate, send the next). The client owns the clock:
//! every message carries `seq` and `t`.
//!
//! Failure: when the stream breaks, a reply is late (`step_timeout`) or the server cannot be reached, the
//! sample is [`Unavailable`] and the simulator ramps `T_c` to 0 (then the driver alone). The controller then
//! reconnects with exponential backoff (wall clock), so a run outlives a server restart; each re-opened
//! stream is counted in [`Controller::reconnects`]. A stream refused with `NOT_FOUND` (a replica that
//! does not hold the gain set, e.g. the new owner of its key after a failover) is answered by calling
//! `Synthesize` with the problem the controller holds (that replica fills the gain set from a peer or
//! synthesises it) and opening the stream again at once.
//!
//! Every call carries the gain set's routing key (`dsas-routing-key`, [`dsas_proto::routing_key`]), so
//! that a proxy in front of several replicas sends all of them to the key's replica.
//!
//! Every controller owns a current-thread tokio runtime: the simulator is synchronous, and driving the
//! connection from the simulator's own thread keeps a lockstep round trip free of cross-thread wake-ups.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use dsas_control::{GainSet, GainSetId, LawInput, LawOutput, Problem};
use dsas_proto::v1 as pb;
use dsas_proto::v1::shared_control_client::SharedControlClient;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::metadata::AsciiMetadataValue;
use tonic::transport::{Channel, Endpoint};
use tonic::{Code, Request, Status, Streaming};

use crate::connect;
use crate::error::ClientError;
use crate::sim::controller::{Controller, Unavailable};

/// How to reach the server and how patient to be.
#[derive(Debug, Clone)]
pub struct RemoteConfig {
    /// `http://host:port`, or `https://...` with `tls_ca`.
    pub url: String,
    /// Sent as `authorization: Bearer TOKEN`.
    pub auth_token: Option<String>,
    /// PEM CA certificate for `https://` URLs.
    pub tls_ca: Option<PathBuf>,
    /// TLS server name (default: the URL's host).
    pub tls_domain: Option<String>,
    /// Connecting and opening a stream.
    pub connect_timeout: Duration,
    /// One lockstep round trip; a later reply counts as an outage and the stream is re-opened.
    pub step_timeout: Duration,
    /// First reconnection delay; doubles up to `backoff_max`.
    pub backoff_min: Duration,
    pub backoff_max: Duration,
    /// How long `Synthesize` keeps retrying a server it cannot reach (restarting, being replaced), with
    /// the same backoff. Zero: one attempt.
    pub synthesize_retry: Duration,
}

impl RemoteConfig {
    pub fn new(url: impl Into<String>) -> Self {
        Self {
            url: url.into(),
            auth_token: None,
            tls_ca: None,
            tls_domain: None,
            connect_timeout: Duration::from_secs(2),
            step_timeout: Duration::from_secs(1),
            backoff_min: Duration::from_millis(100),
            backoff_max: Duration::from_secs(2),
            synthesize_retry: Duration::from_secs(30),
        }
    }
}

/// A connection to one server on its own current-thread runtime.
pub struct Remote {
    cfg: RemoteConfig,
    endpoint: Endpoint,
    auth: Option<AsciiMetadataValue>,
    rt: tokio::runtime::Runtime,
    channel: Option<Channel>,
}

impl std::fmt::Debug for Remote {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Remote")
            .field("url", &self.cfg.url)
            .field("connected", &self.channel.is_some())
            .finish_non_exhaustive()
    }
}

impl Remote {
    /// A connection to `cfg.url` (made on first use); checks the URL, the TLS files and the token.
    pub fn new(cfg: RemoteConfig) -> Result<Self, ClientError> {
        let url = cfg.url.trim().to_string();
        let endpoint = connect::endpoint(
            "--server",
            &url,
            cfg.tls_ca.as_deref(),
            cfg.tls_domain.as_deref(),
            cfg.connect_timeout,
        )?;
        let auth = connect::bearer(cfg.auth_token.as_deref())?;
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| ClientError::Internal(format!("cannot start a runtime: {e}")))?;
        Ok(Self {
            cfg: RemoteConfig { url, ..cfg },
            endpoint,
            auth,
            rt,
            channel: None,
        })
    }

    /// The server's URL.
    pub fn url(&self) -> &str {
        &self.cfg.url
    }

    /// Drive `fut` on this connection's runtime for at most `timeout`.
    fn within<T>(
        &self,
        timeout: Duration,
        fut: impl std::future::Future<Output = Result<T, ClientError>>,
    ) -> Result<T, ClientError> {
        self.rt
            .block_on(async { tokio::time::timeout(timeout, fut).await })
            .unwrap_or(Err(ClientError::Timeout(timeout)))
    }

    fn request<T>(&self, msg: T) -> Request<T> {
        connect::request(msg, self.auth.as_ref())
    }

    fn client(&mut self) -> Result<SharedControlClient<Channel>, ClientError> {
        if self.channel.is_none() {
            let timeout = self.cfg.connect_timeout;
            let ch = self.within(timeout, connect::connect(&self.endpoint, &self.cfg.url))?;
            self.channel = Some(ch);
        }
        let ch = self.channel.clone().expect("channel just set");
        Ok(SharedControlClient::new(ch)
            .max_decoding_message_size(64 * 1024 * 1024)
            .max_encoding_message_size(64 * 1024 * 1024))
    }

    /// `Synthesize` the gain set of `problem` (the server's cache or a synthesis there). Returns the gain
    /// set (with the server's id) and whether the server had it stored already.
    ///
    /// `Synthesize` is idempotent (a gain set is a pure function of its problem), so a server that cannot
    /// be reached is retried with the reconnection backoff for up to `synthesize_retry`; any answer of
    /// the server, an error included, is final.
    pub fn synthesize(&mut self, problem: &Problem) -> Result<(GainSet, bool), ClientError> {
        let deadline = Instant::now() + self.cfg.synthesize_retry;
        let mut delay = self.cfg.backoff_min;
        loop {
            match self.synthesize_once(problem, None) {
                Err(e) if e.is_unreachable() && Instant::now() + delay < deadline => {
                    std::thread::sleep(delay);
                    delay = (delay * 2).min(self.cfg.backoff_max);
                }
                r => return r,
            }
        }
    }

    /// One `Synthesize`, given up after `timeout` when there is one.
    fn synthesize_once(
        &mut self,
        problem: &Problem,
        timeout: Option<Duration>,
    ) -> Result<(GainSet, bool), ClientError> {
        let mut c = self.client()?;
        let req = connect::with_routing_key(
            self.request(pb::SynthesizeRequest::from(problem)),
            &dsas_proto::routing_key(problem),
        );
        let answer = match timeout {
            None => self.rt.block_on(c.synthesize(req)),
            // A late answer is `ClientError::Timeout`; the server's status is mapped below.
            Some(t) => self.within(t, async { Ok(c.synthesize(req).await) })?,
        };
        let resp = match answer {
            Ok(r) => r.into_inner(),
            Err(s) => return Err(self.failed(&s)),
        };
        let g = resp.gain_set.ok_or_else(|| {
            ClientError::Protocol("the server's SynthesizeResponse has no gain_set".into())
        })?;
        Ok((decode(&g)?, resp.cached))
    }

    /// `GetGainSet` by id.
    pub fn get_gain_set(&mut self, id: &str) -> Result<GainSet, ClientError> {
        let mut c = self.client()?;
        let mut req = self.request(pb::GetGainSetRequest { id: id.to_string() });
        if let Ok(key) = GainSetId::parse_hex(id) {
            req = connect::with_routing_key(req, &key);
        }
        match self.rt.block_on(c.get_gain_set(req)) {
            Ok(r) => decode(&r.into_inner()),
            Err(s) => Err(self.failed(&s)),
        }
    }

    /// The error of status `s`; a status that says the connection is gone drops it.
    fn failed(&mut self, s: &Status) -> ClientError {
        if matches!(
            s.code(),
            Code::Unavailable | Code::Unknown | Code::Internal | Code::Cancelled
        ) {
            self.channel = None;
        }
        ClientError::from_status(s)
    }

    /// The `Step` controller of gain set `g` on this connection.
    pub fn controller(self, g: &GainSet) -> RemoteController {
        RemoteController {
            gain_set_id: g.id.clone(),
            problem: g.problem.clone(),
            routing_key: dsas_proto::routing_key(&g.problem),
            resyntheses: 0,
            remote: self,
            stream: None,
            next_attempt: None,
            delay: Duration::ZERO,
            streams_opened: 0,
            latencies: None,
        }
    }
}

/// The server's gain set as a control gain set.
fn decode(g: &pb::GainSet) -> Result<GainSet, ClientError> {
    GainSet::try_from(g)
        .map_err(|e| ClientError::Protocol(format!("the server's gain set does not decode: {e}")))
}

/// A status on a Step stream.
fn stream_status(s: &Status) -> ClientError {
    ClientError::Remote {
        code: s.code(),
        message: s.message().to_string(),
    }
}

/// Send `m` on a stream's request side.
async fn send<T>(tx: &mpsc::Sender<T>, m: T) -> Result<(), ClientError> {
    tx.send(m)
        .await
        .map_err(|_| ClientError::Protocol("the stream closed".into()))
}

/// The next answer on a stream's response side (its end is an error: lockstep expects one).
async fn answer<T>(rx: &mut Streaming<T>) -> Result<T, ClientError> {
    match rx.message().await {
        Ok(Some(r)) => Ok(r),
        Ok(None) => Err(ClientError::Protocol("the server ended the stream".into())),
        Err(s) => Err(stream_status(&s)),
    }
}

/// A `StepBatch` stream (many vehicles per message, `dsas fleet --batch`), in lockstep.
#[derive(Debug)]
pub struct BatchStream {
    tx: mpsc::Sender<pb::StepBatchRequest>,
    rx: Streaming<pb::StepBatchResponse>,
}

impl Remote {
    /// Open a `StepBatch` stream and send `first` (which declares the gain sets) on it, within
    /// `connect_timeout + step_timeout`; returns the stream and the first answer.
    pub fn open_batch(
        &mut self,
        first: pb::StepBatchRequest,
    ) -> Result<(BatchStream, pb::StepBatchResponse), ClientError> {
        let mut client = self.client()?;
        let (tx, rx) = mpsc::channel(2);
        let req = self.request(ReceiverStream::new(rx));
        let fut = async move {
            send(&tx, first).await?;
            let mut rx = client
                .step_batch(req)
                .await
                .map_err(|s| stream_status(&s))?
                .into_inner();
            let r = answer(&mut rx).await?;
            Ok((BatchStream { tx, rx }, r))
        };
        self.within(self.cfg.connect_timeout + self.cfg.step_timeout, fut)
    }

    /// One message on `s` and its answer, within `step_timeout`.
    pub fn exchange_batch(
        &self,
        s: &mut BatchStream,
        req: pb::StepBatchRequest,
    ) -> Result<pb::StepBatchResponse, ClientError> {
        let fut = async {
            send(&s.tx, req).await?;
            answer(&mut s.rx).await
        };
        self.within(self.cfg.step_timeout, fut)
    }

    /// Drop the connection (the next call connects again).
    pub fn disconnect(&mut self) {
        self.channel = None;
    }

    /// The configuration.
    pub fn config(&self) -> &RemoteConfig {
        &self.cfg
    }
}

/// A lockstep `StepBatch` session over one [`Remote`]: the gain sets declared once per stream, one
/// message a step for the vehicles listed in it, their answers checked and converted. A lost stream (or a
/// late or malformed answer) is an outage for every vehicle of that message; the stream is opened again
/// after the reconnection backoff (wall clock), declaring the gain sets again (the server's stages start
/// afresh; the simulator ramps each torque as after any outage).
#[derive(Debug)]
pub struct BatchSession {
    remote: Remote,
    ids: Vec<String>,
    stream: Option<BatchStream>,
    opened: u64,
    delay: Duration,
    next_attempt: Option<Instant>,
    round_trips: Vec<u32>,
}

impl BatchSession {
    /// A session declaring `ids` (vehicle samples name them by index); no stream is opened yet.
    pub fn new(remote: Remote, ids: Vec<String>) -> Self {
        BatchSession {
            remote,
            ids,
            stream: None,
            opened: 0,
            delay: Duration::ZERO,
            next_attempt: None,
            round_trips: Vec::new(),
        }
    }

    /// Send `samples` as one message and wait for its answer: one result per sample, in order, each
    /// the answer to that sample's vehicle and `seq`, or [`Unavailable`] for all of them.
    pub fn exchange(
        &mut self,
        samples: Vec<pb::VehicleSample>,
    ) -> Vec<Result<LawOutput, Unavailable>> {
        let expected: Vec<(u32, u64)> = samples
            .iter()
            .map(|v| (v.vehicle, v.step.as_ref().map_or(0, |s| s.seq)))
            .collect();
        let sent = Instant::now();
        let answer = match self.stream.as_mut() {
            Some(s) => self.remote.exchange_batch(
                s,
                pb::StepBatchRequest {
                    gain_set_ids: Vec::new(),
                    samples,
                },
            ),
            None if self.next_attempt.is_some_and(|at| sent < at) => Err(ClientError::Protocol(
                "disconnected, waiting to reconnect".into(),
            )),
            None => self
                .remote
                .open_batch(pb::StepBatchRequest {
                    gain_set_ids: self.ids.clone(),
                    samples,
                })
                .map(|(s, r)| {
                    self.stream = Some(s);
                    self.opened += 1;
                    self.delay = Duration::ZERO;
                    self.next_attempt = None;
                    r
                }),
        };
        match answer.and_then(|r| check_batch(r, &expected)) {
            Ok(r) => {
                self.round_trips
                    .push(sent.elapsed().as_nanos().min(u128::from(u32::MAX)) as u32);
                r.results
                    .iter()
                    .map(|v| {
                        let step = v.step.as_ref().expect("checked");
                        LawOutput::try_from(step).map_err(|e| Unavailable(e.to_string()))
                    })
                    .collect()
            }
            Err(e) => {
                let why = format!("{}: {e}", self.remote.url());
                if self.stream.take().is_some() || self.next_attempt.is_none_or(|at| sent >= at) {
                    self.remote.disconnect();
                    let cfg = self.remote.config();
                    self.delay = if self.delay.is_zero() {
                        cfg.backoff_min
                    } else {
                        (self.delay * 2).min(cfg.backoff_max)
                    };
                    self.next_attempt = Some(Instant::now() + self.delay);
                }
                vec![Err(Unavailable(why)); expected.len()]
            }
        }
    }

    /// Times a stream was opened again after the first.
    pub fn reconnects(&self) -> u64 {
        self.opened.saturating_sub(1)
    }

    /// The round trips of the answered messages, ns.
    pub fn take_round_trips(&mut self) -> Vec<u32> {
        std::mem::take(&mut self.round_trips)
    }
}

/// A batch answer must have one result per sample, in order: the answer to that vehicle's `seq`.
fn check_batch(
    r: pb::StepBatchResponse,
    expected: &[(u32, u64)],
) -> Result<pb::StepBatchResponse, ClientError> {
    if r.results.len() != expected.len() {
        return Err(ClientError::Protocol(format!(
            "{} results for {} vehicles",
            r.results.len(),
            expected.len()
        )));
    }
    for (v, &(vehicle, seq)) in r.results.iter().zip(expected) {
        match &v.step {
            Some(s) if v.vehicle == vehicle && s.seq == seq => {}
            _ => {
                return Err(ClientError::Protocol(format!(
                    "a result is not vehicle {vehicle}'s answer to step {seq}"
                )))
            }
        }
    }
    Ok(r)
}

#[derive(Debug)]
struct StepStream {
    tx: mpsc::Sender<pb::StepRequest>,
    rx: Streaming<pb::StepResponse>,
}

/// One simulator's `Step` stream, in lockstep.
#[derive(Debug)]
pub struct RemoteController {
    remote: Remote,
    gain_set_id: String,
    /// The gain set's problem: `Synthesize`d again when a replica answers the stream `NOT_FOUND`.
    problem: Problem,
    routing_key: GainSetId,
    resyntheses: u64,
    stream: Option<StepStream>,
    /// While disconnected: not before this instant.
    next_attempt: Option<Instant>,
    delay: Duration,
    streams_opened: u64,
    /// Round-trip times, ns (when recording).
    latencies: Option<Vec<u32>>,
}

impl RemoteController {
    /// Record every successful round trip's duration (for `dsas fleet`).
    pub fn record_latencies(&mut self, capacity: usize) {
        self.latencies = Some(Vec::with_capacity(capacity));
    }

    pub fn take_latencies(&mut self) -> Vec<u32> {
        self.latencies.take().unwrap_or_default()
    }

    /// `Synthesize` calls made because a stream was refused with `NOT_FOUND`.
    pub fn resyntheses(&self) -> u64 {
        self.resyntheses
    }

    fn request(&self, seq: u64, t: f64, input: &LawInput, first: bool) -> pb::StepRequest {
        let id = if first {
            self.gain_set_id.clone()
        } else {
            String::new()
        };
        pb::StepRequest::from_law_input(id, seq, t, input)
    }

    fn lost(&mut self, why: String) -> Unavailable {
        self.stream = None;
        self.remote.channel = None;
        self.delay = if self.delay.is_zero() {
            self.remote.cfg.backoff_min
        } else {
            (self.delay * 2).min(self.remote.cfg.backoff_max)
        };
        self.next_attempt = Some(Instant::now() + self.delay);
        Unavailable(why)
    }

    /// Open a stream and send `first` on it; returns the stream and the first reply.
    fn open(
        &mut self,
        first: pb::StepRequest,
    ) -> Result<(StepStream, pb::StepResponse), ClientError> {
        let mut client = self.remote.client()?;
        let (tx, rx) = mpsc::channel(4);
        let req = connect::with_routing_key(
            self.remote.request(ReceiverStream::new(rx)),
            &self.routing_key,
        );
        let timeout = self.remote.cfg.connect_timeout + self.remote.cfg.step_timeout;
        let fut = async move {
            send(&tx, first).await?;
            let mut rx = client
                .step(req)
                .await
                .map_err(|s| stream_status(&s))?
                .into_inner();
            let r = answer(&mut rx).await?;
            Ok((StepStream { tx, rx }, r))
        };
        self.remote.within(timeout, fut)
    }

    /// [`Self::open`]; a `NOT_FOUND` (this replica does not hold the gain set) is answered with a
    /// `Synthesize` of the held problem and one more attempt. The Synthesize waits at most
    /// `connect_timeout + step_timeout`, like opening a stream, so a sample is answered or an outage
    /// within that bound (the fail-safe); a peer fill takes milliseconds (a server whose fill slots are
    /// all busy answers UNAVAILABLE instead: an outage, retried), and a synthesis that outlasts
    /// the wait goes on on the server and is stored (callers that left do not cancel a solve that
    /// started), so a later attempt finds it.
    fn open_or_resynthesize(
        &mut self,
        first: pb::StepRequest,
    ) -> Result<(StepStream, pb::StepResponse), ClientError> {
        match self.open(first.clone()) {
            Err(ClientError::Remote {
                code: Code::NotFound,
                message,
            }) => {
                self.resyntheses += 1;
                let timeout = self.remote.cfg.connect_timeout + self.remote.cfg.step_timeout;
                let (g, _) = self
                    .remote
                    .synthesize_once(&self.problem, Some(timeout))
                    .map_err(|e| {
                        ClientError::Protocol(format!(
                            "stream refused ({message}); Synthesize again failed: {e}"
                        ))
                    })?;
                if g.id != self.gain_set_id {
                    return Err(ClientError::Protocol(format!(
                        "Synthesize of the held problem answered gain set {}, not {}",
                        g.id, self.gain_set_id
                    )));
                }
                self.open(first)
            }
            r => r,
        }
    }

    fn exchange(&mut self, req: pb::StepRequest) -> Result<pb::StepResponse, ClientError> {
        let timeout = self.remote.cfg.step_timeout;
        let s = self.stream.as_mut().expect("connected");
        let fut = async {
            send(&s.tx, req).await?;
            answer(&mut s.rx).await
        };
        self.remote.within(timeout, fut)
    }
}

impl Controller for RemoteController {
    fn describe(&self) -> String {
        self.remote.url().to_string()
    }

    fn reconnects(&self) -> u64 {
        self.streams_opened.saturating_sub(1)
    }

    fn step(&mut self, seq: u64, t: f64, input: &LawInput) -> Result<LawOutput, Unavailable> {
        let started = Instant::now();
        let resp = if self.stream.is_none() {
            if let Some(at) = self.next_attempt {
                if started < at {
                    return Err(Unavailable(format!(
                        "{}: disconnected, next attempt in {:.0} ms",
                        self.remote.url(),
                        (at - started).as_secs_f64() * 1e3
                    )));
                }
            }
            let req = self.request(seq, t, input, true);
            match self.open_or_resynthesize(req) {
                Ok((s, r)) => {
                    self.stream = Some(s);
                    self.streams_opened += 1;
                    self.delay = Duration::ZERO;
                    self.next_attempt = None;
                    r
                }
                Err(e) => return Err(self.lost(format!("{}: {e}", self.remote.url()))),
            }
        } else {
            let req = self.request(seq, t, input, false);
            match self.exchange(req) {
                Ok(r) => r,
                Err(e) => return Err(self.lost(format!("{}: {e}", self.remote.url()))),
            }
        };
        if resp.seq != seq {
            return Err(self.lost(format!(
                "{}: reply for seq {} to seq {seq}",
                self.remote.url(),
                resp.seq
            )));
        }
        if let Some(l) = self.latencies.as_mut() {
            l.push(started.elapsed().as_nanos().min(u32::MAX as u128) as u32);
        }
        LawOutput::try_from(&resp).map_err(|e| Unavailable(e.to_string()))
    }
}

/// Paces a controller at `factor` times wall-clock speed: sample `t` is not sent before
/// `start + t / factor`. The trace does not depend on it; only when things happen in wall time does.
#[derive(Debug)]
pub struct Paced<C> {
    inner: C,
    factor: f64,
    start: Option<(Instant, f64)>,
}

impl<C: Controller> Paced<C> {
    pub fn new(inner: C, factor: f64) -> Self {
        Self {
            inner,
            factor,
            start: None,
        }
    }

    pub fn into_inner(self) -> C {
        self.inner
    }
}

impl<C: Controller> Controller for Paced<C> {
    fn describe(&self) -> String {
        self.inner.describe()
    }

    fn reconnects(&self) -> u64 {
        self.inner.reconnects()
    }

    fn step(&mut self, seq: u64, t: f64, input: &LawInput) -> Result<LawOutput, Unavailable> {
        let (t0, s0) = *self.start.get_or_insert((Instant::now(), t));
        let due = t0 + Duration::from_secs_f64(((t - s0) / self.factor).max(0.0));
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
        self.inner.step(seq, t, input)
    }
}
