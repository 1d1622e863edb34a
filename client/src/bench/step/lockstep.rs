//! The lockstep loop both targets are measured with: send one request, wait for its reply, send the
//! next, on N streams at once.

use std::sync::Arc;
use std::time::Instant;

use dsas_proto::bench::v1::step_echo_client::StepEchoClient;
use dsas_proto::v1::shared_control_client::SharedControlClient;
use dsas_proto::v1::{StepRequest, StepResponse, VehicleState};
use prost::Message;
use tokio::sync::{mpsc, Barrier};
use tokio_stream::wrappers::ReceiverStream;
use tonic::metadata::AsciiMetadataValue;
use tonic::transport::Channel;
use tonic::{Status, Streaming};

use crate::connect;
use crate::error::ClientError;

/// The two services measured, behind the one lockstep loop.
#[derive(Debug, Clone)]
pub(super) enum StepClient {
    Server(SharedControlClient<Channel>, Option<AsciiMetadataValue>),
    Echo(StepEchoClient<Channel>),
}

impl StepClient {
    async fn open(
        &mut self,
        outbound: ReceiverStream<StepRequest>,
    ) -> Result<Streaming<StepResponse>, Status> {
        let resp = match self {
            StepClient::Server(c, auth) => {
                c.step(connect::request(outbound, auth.as_ref())).await?
            }
            StepClient::Echo(c) => c.step(outbound).await?,
        };
        Ok(resp.into_inner())
    }
}

/// Which target a round measures.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub(super) enum Which {
    /// The bare echo floor.
    Echo,
    /// `dsas-server`'s `SharedControl/Step`.
    Server,
}

impl Which {
    /// How reports name it.
    pub(super) fn name(self) -> &'static str {
        match self {
            Which::Echo => "echo",
            Which::Server => "Step",
        }
    }
}

/// The request of step `seq`: a slow, smooth manoeuvre inside the gain set's premise range.
pub(super) fn sample(seq: u64, v_x: f64) -> StepRequest {
    let ph = seq as f64 * 0.01;
    StepRequest {
        gain_set_id: String::new(),
        seq,
        t: seq as f64 * 1e-3,
        state: Some(VehicleState {
            v_y: Some(0.05 * (ph + 0.1).sin()),
            r: Some(0.02 * (ph + 0.3).sin()),
            psi_l: Some(0.01 * (ph + 0.6).sin()),
            y_l: Some(0.2 * (ph + 0.9).sin()),
            delta: Some(0.005 * (ph + 1.2).sin()),
            delta_dot: Some(0.01 * (ph + 0.2).cos()),
        }),
        v_x: Some(v_x),
        driver_torque: Some((0.5 * ph + 0.4).sin()),
        driver_state: Some(0.8),
        curvature: None,
    }
}

/// What one stream measured.
#[derive(Debug)]
struct StreamOut {
    latencies_ns: Vec<u64>,
    faults: u64,
    response_bytes: u64,
    finished: Instant,
}

/// One open stream in lockstep.
#[derive(Debug)]
pub(super) struct Lockstep {
    tx: mpsc::Sender<StepRequest>,
    inbound: Streaming<StepResponse>,
    last_seq: u64,
    /// Sent with the first request only.
    gain_set_id: Option<String>,
    v_x: f64,
}

impl Lockstep {
    /// Open a stream on `client` for gain set `gain_set_id`, samples at speed `v_x`.
    pub(super) async fn open(
        client: &mut StepClient,
        gain_set_id: &str,
        v_x: f64,
    ) -> Result<Self, ClientError> {
        let (tx, rx) = mpsc::channel::<StepRequest>(1);
        let inbound = client
            .open(ReceiverStream::new(rx))
            .await
            .context_status("opening the stream")?;
        Ok(Self {
            tx,
            inbound,
            last_seq: 0,
            gain_set_id: Some(gain_set_id.to_string()),
            v_x,
        })
    }

    /// Send the next request and wait for its reply: (round trip in ns, reply).
    pub(super) async fn round_trip(&mut self) -> Result<(u64, StepResponse), ClientError> {
        let seq = self.last_seq + 1;
        self.last_seq = seq;
        let mut req = sample(seq, self.v_x);
        if let Some(id) = self.gain_set_id.take() {
            req.gain_set_id = id;
        }
        let t0 = Instant::now();
        if self.tx.send(req).await.is_err() {
            let ended = ClientError::Protocol(format!("request {seq}: the stream ended"));
            return Err(match self.inbound.message().await {
                Err(s) => remote(&s).context(ended.to_string()),
                Ok(_) => ended,
            });
        }
        let reply = self
            .inbound
            .message()
            .await
            .context_status(format!("reply to request {seq}"))?
            .ok_or_else(|| {
                ClientError::Protocol(format!(
                    "the stream ended before the reply to request {seq}"
                ))
            })?;
        let ns = t0.elapsed().as_nanos() as u64;
        if reply.seq != seq {
            return Err(ClientError::Protocol(format!(
                "reply seq {} to request seq {seq}",
                reply.seq
            )));
        }
        Ok((ns, reply))
    }

    /// Half-close and expect the peer to end the stream cleanly.
    pub(super) async fn finish(self) -> Result<(), ClientError> {
        let Self {
            tx, mut inbound, ..
        } = self;
        drop(tx);
        match inbound.message().await {
            Ok(None) => Ok(()),
            Ok(Some(r)) => Err(ClientError::Protocol(format!(
                "a reply (seq {}) after the last request",
                r.seq
            ))),
            Err(s) => Err(remote(&s).context("ending the stream")),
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
) -> Result<StreamOut, ClientError> {
    let warmed = async {
        let mut ls = Lockstep::open(&mut client, &gain_set_id, v_x).await?;
        for _ in 0..warmup {
            ls.round_trip().await?;
        }
        Ok::<_, ClientError>(ls)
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

/// What all streams of one round measured.
#[derive(Debug)]
pub(super) struct RoundOut {
    pub(super) latencies_ns: Vec<u64>,
    pub(super) seconds: f64,
    pub(super) faults: u64,
    pub(super) response_bytes: u64,
}

/// All streams of one target at once; wall time from the barrier to the last measured reply.
pub(super) async fn run_round(
    clients: &[StepClient],
    gain_set_id: &str,
    v_x: f64,
    warmup: u32,
    steps: u32,
) -> Result<RoundOut, ClientError> {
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
                first_error.get_or_insert(e.context(format!("stream {k}")));
            }
            Err(e) => {
                first_error.get_or_insert(ClientError::Internal(format!(
                    "stream {k}: task failed: {e}"
                )));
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

/// A status on a Step stream.
fn remote(s: &Status) -> ClientError {
    ClientError::Remote {
        code: s.code(),
        message: s.message().to_string(),
    }
}

/// A stream's status as a [`ClientError::Remote`], after `context`.
trait ContextStatus<T> {
    fn context_status(self, context: impl Into<String>) -> Result<T, ClientError>;
}

impl<T> ContextStatus<T> for Result<T, Status> {
    fn context_status(self, context: impl Into<String>) -> Result<T, ClientError> {
        self.map_err(|s| remote(&s).context(context))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_are_finite_and_of_constant_size() {
        let n = sample(2, 17.0).encoded_len();
        for seq in 2..100 {
            let r = sample(seq, 17.0);
            let s = r.state.unwrap();
            for v in [s.v_y, s.r, s.psi_l, s.y_l, s.delta, s.delta_dot, Some(r.t)] {
                let v = v.expect("every entry present");
                assert!(v.is_finite() && v != 0.0);
            }
            assert_eq!(sample(seq, 17.0).encoded_len(), n, "seq {seq}");
        }
    }
}
