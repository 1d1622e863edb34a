//! The Step stream: resolve the gain set once (from the first message), then pass every message through
//! the stream's own safety stage (`dsas_control::safety::SafetyStage`: presence, finiteness and
//! plausibility of the inputs, increasing `seq` and `t`, the premise range, finite outputs, the torque
//! ramp on a fault) with no store access and no lock. A fault never ends the stream.

use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::{Duration, Instant};

use dsas_control::law::LawOutput;
use dsas_control::safety::{Fault, FaultCode, SafetyStage};
use dsas_proto::v1 as pb;
use tokio::sync::{watch, OwnedSemaphorePermit};
use tokio_stream::Stream;
use tonic::{Status, Streaming};

use crate::core::{parse_id, Core, ResolvedLaw};
use crate::error::{inbound_status, ServiceError};
use crate::metrics::Metrics;

/// One Step message of the stream of gain set `id` through its safety stage and the law.
pub fn evaluate(id: &str, stage: &mut SafetyStage, req: &pb::StepRequest) -> pb::StepResponse {
    pb::StepResponse::from_law(req.seq, &stage_output(id, stage, req))
}

/// What [`evaluate`] answers, before it becomes a message: a `gain_set_id` other than the stream's is
/// a fault, anything else goes through the safety stage.
pub fn stage_output(id: &str, stage: &mut SafetyStage, req: &pb::StepRequest) -> LawOutput {
    if !req.gain_set_id.is_empty() && !req.gain_set_id.eq_ignore_ascii_case(id) {
        stage.reject(
            req.seq,
            req.t,
            Fault::new(FaultCode::GainSetMismatch, "gain_set_id"),
        )
    } else {
        stage.step(req.seq, req.t, &req.sample())
    }
}

type Resolve = Pin<
    Box<
        dyn Future<
                Output = Result<(Streaming<pb::StepRequest>, pb::StepRequest, ResolvedLaw), Status>,
            > + Send,
    >,
>;

struct Running {
    inbound: Streaming<pb::StepRequest>,
    /// The first message, read while resolving, not yet answered.
    first: Option<pb::StepRequest>,
    id: String,
    stage: SafetyStage,
}

enum State {
    Resolving(Resolve),
    Running(Box<Running>),
    Done,
}

/// How long a Step stream waits for its client (`None`: forever).
#[derive(Debug, Clone, Copy, Default)]
pub struct StepTimeouts {
    /// For the first message (`--first-message-timeout-secs`).
    pub first_message: Option<Duration>,
    /// Between two messages (`--step-idle-timeout-secs`).
    pub idle: Option<Duration>,
}

/// The idle timeout of a running stream. The timer is re-armed only when it fires (to the last
/// message's time plus the timeout), so a message costs one clock read, not a timer reset.
struct Idle {
    limit: Duration,
    last: tokio::time::Instant,
    timer: Pin<Box<tokio::time::Sleep>>,
}

impl Idle {
    fn new(limit: Duration) -> Self {
        let last = tokio::time::Instant::now();
        Self {
            limit,
            last,
            timer: Box::pin(tokio::time::sleep_until(last + limit)),
        }
    }

    /// Whether the stream has been idle for the whole limit (registers the waker otherwise).
    fn expired(&mut self, cx: &mut Context<'_>) -> bool {
        while self.timer.as_mut().poll(cx).is_ready() {
            let due = self.last + self.limit;
            if tokio::time::Instant::now() >= due {
                return true;
            }
            self.timer.as_mut().reset(due);
        }
        false
    }
}

fn timed_out(metrics: &Metrics, what: String) -> Status {
    metrics.step_stream_timeouts.inc();
    ServiceError::Deadline(what).into()
}

/// Keeps the active-stream gauge and the stream slot for the life of the stream (Step and StepBatch).
pub(crate) struct Active {
    metrics: Arc<Metrics>,
    _slot: OwnedSemaphorePermit,
}

impl Active {
    /// Counts one more active stream until dropped.
    pub(crate) fn new(metrics: Arc<Metrics>, slot: OwnedSemaphorePermit) -> Self {
        metrics.active_streams.inc();
        Active {
            metrics,
            _slot: slot,
        }
    }
}

impl Drop for Active {
    fn drop(&mut self) {
        self.metrics.active_streams.dec();
        self.metrics
            .ends
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    }
}

/// The response stream of one Step call.
pub struct StepStream {
    state: State,
    metrics: Arc<Metrics>,
    fault_ramp_rate: f64,
    shutdown: Pin<Box<dyn Future<Output = ()> + Send>>,
    idle: Option<Idle>,
    idle_limit: Option<Duration>,
    _active: Active,
}

impl std::fmt::Debug for StepStream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let state = match &self.state {
            State::Resolving(_) => "resolving",
            State::Running(_) => "running",
            State::Done => "done",
        };
        f.debug_struct("StepStream")
            .field("state", &state)
            .finish_non_exhaustive()
    }
}

impl StepStream {
    /// A stream that reads its first message, resolves the gain set it names, then answers every
    /// message. Errors of the first message end the stream with that status (`InvalidArgument`,
    /// `NotFound`), and so does a `routing_key` that is not the gain set's (`dsas-routing-key`); a client
    /// that sends nothing for the [`StepTimeouts`] gets `DEADLINE_EXCEEDED`.
    pub fn new(
        core: Arc<Core>,
        mut inbound: Streaming<pb::StepRequest>,
        routing_key: Option<dsas_gain_store::GainSetId>,
        slot: OwnedSemaphorePermit,
        fault_ramp_rate: f64,
        mut shutdown: watch::Receiver<bool>,
        timeouts: StepTimeouts,
    ) -> Self {
        let metrics = core.metrics.clone();
        metrics.step_streams.inc();
        let active = Active::new(metrics.clone(), slot);
        let resolve: Resolve = Box::pin(async move {
            let first = match timeouts.first_message {
                Some(limit) => tokio::time::timeout(limit, inbound.message())
                    .await
                    .map_err(|_| {
                        timed_out(
                            &core.metrics,
                            format!(
                                "no first message within {} s (--first-message-timeout-secs)",
                                limit.as_secs_f64()
                            ),
                        )
                    })?,
                None => inbound.message().await,
            };
            let first = first.map_err(inbound_status)?.ok_or_else(|| {
                ServiceError::bad_request(
                    "gain_set_id",
                    "the stream ended before its first message, which must carry it",
                )
            })?;
            if first.gain_set_id.is_empty() {
                return Err(ServiceError::bad_request(
                    "gain_set_id",
                    "the first message of a Step stream must carry it",
                )
                .into());
            }
            let id = parse_id("gain_set_id", &first.gain_set_id)?;
            let law = core.resolve_law(id, routing_key).await?;
            tracing::info!(gain_set_id = %law.id, "step stream resolved");
            Ok((inbound, first, law))
        });
        Self {
            state: State::Resolving(resolve),
            metrics: metrics.clone(),
            fault_ramp_rate,
            shutdown: Box::pin(async move {
                let _ = shutdown.wait_for(|s| *s).await;
            }),
            idle: None,
            idle_limit: timeouts.idle,
            _active: active,
        }
    }
}

impl Stream for StepStream {
    type Item = Result<pb::StepResponse, Status>;

    fn poll_next(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Self::Item>> {
        let this = self.get_mut();
        if matches!(this.state, State::Done) {
            return Poll::Ready(None);
        }
        if this.shutdown.as_mut().poll(cx).is_ready() {
            this.state = State::Done;
            return Poll::Ready(Some(Err(ServiceError::Unavailable(
                "server is shutting down".into(),
            )
            .into())));
        }
        loop {
            match &mut this.state {
                State::Done => return Poll::Ready(None),
                State::Resolving(fut) => match fut.as_mut().poll(cx) {
                    Poll::Pending => return Poll::Pending,
                    Poll::Ready(Err(status)) => {
                        this.state = State::Done;
                        return Poll::Ready(Some(Err(status)));
                    }
                    Poll::Ready(Ok((inbound, first, law))) => {
                        this.idle = this.idle_limit.map(Idle::new);
                        this.state = State::Running(Box::new(Running {
                            inbound,
                            first: Some(first),
                            id: law.id,
                            stage: SafetyStage::new(law.law, this.fault_ramp_rate),
                        }));
                    }
                },
                State::Running(run) => {
                    let req = match run.first.take() {
                        Some(req) => req,
                        None => match Pin::new(&mut run.inbound).poll_next(cx) {
                            Poll::Pending => {
                                if let Some(idle) = &mut this.idle {
                                    if idle.expired(cx) {
                                        this.state = State::Done;
                                        let what = format!(
                                            "no message for {} s (--step-idle-timeout-secs)",
                                            idle.limit.as_secs_f64()
                                        );
                                        return Poll::Ready(Some(Err(timed_out(
                                            &this.metrics,
                                            what,
                                        ))));
                                    }
                                }
                                return Poll::Pending;
                            }
                            Poll::Ready(Some(Ok(req))) => {
                                if let Some(idle) = &mut this.idle {
                                    idle.last = tokio::time::Instant::now();
                                }
                                req
                            }
                            Poll::Ready(Some(Err(status))) => {
                                this.state = State::Done;
                                return Poll::Ready(Some(Err(inbound_status(status))));
                            }
                            Poll::Ready(None) => {
                                this.state = State::Done;
                                return Poll::Ready(None);
                            }
                        },
                    };
                    let resp = evaluate_with(&this.metrics, &run.id, &mut run.stage, &req);
                    return Poll::Ready(Some(Ok(resp)));
                }
            }
        }
    }
}

fn evaluate_with(
    metrics: &Metrics,
    id: &str,
    stage: &mut SafetyStage,
    req: &pb::StepRequest,
) -> pb::StepResponse {
    let t0 = Instant::now();
    let resp = evaluate(id, stage, req);
    metrics.step_requests.inc();
    if !resp.fault.is_empty() {
        metrics.step_faults.inc();
    }
    metrics.observe_step(t0.elapsed());
    resp
}

#[cfg(test)]
mod tests {
    use super::*;
    use dsas_control::gainset::Matrix;
    use dsas_control::safety::DEFAULT_RAMP_RATE;
    use dsas_control::{GainSet, PdcLaw, Problem};

    const ID: &str = "abababababababababababababababababababababababababababababababab";

    fn stage() -> SafetyStage {
        let g = GainSet {
            id: ID.into(),
            problem: Problem::default(),
            gains: Matrix::from_fn(8, 6, |_, j| if j == 3 { -10.0 } else { 0.0 }),
            lyapunov_p: Matrix::from_fn(6, 6, |i, j| if i == j { 1.0 } else { 0.0 }),
            ..Default::default()
        };
        SafetyStage::new(PdcLaw::from_gain_set(&g), DEFAULT_RAMP_RATE)
    }

    fn req(seq: u64, y_l: f64) -> pb::StepRequest {
        pb::StepRequest {
            gain_set_id: String::new(),
            seq,
            t: seq as f64 * 1e-3,
            state: Some((&[0.0, 0.0, 0.0, y_l, 0.0, 0.0]).into()),
            v_x: Some(20.0),
            driver_torque: Some(0.0),
            driver_state: Some(1.0),
            curvature: None,
        }
    }

    #[test]
    fn a_good_sample_gets_the_law() {
        let r = evaluate(ID, &mut stage(), &req(7, 0.5));
        assert_eq!(
            (r.fault.as_str(), r.fault_code()),
            ("", pb::FaultCode::None)
        );
        assert_eq!(r.seq, 7);
        assert_eq!(r.memberships.len(), 8);
        assert!((r.u - -5.0).abs() < 1e-12, "{r:?}");
        assert!(r.assist_torque != 0.0 && !r.saturated && !r.ramping);
        assert!(r.in_invariant_set && (r.lyapunov - 0.25).abs() < 1e-12);
    }

    #[test]
    fn bad_samples_get_a_coded_fault_and_no_torque() {
        let code = |q: &pb::StepRequest| {
            let r = evaluate(ID, &mut stage(), q);
            assert_eq!(r.assist_torque, 0.0, "{r:?}");
            (r.fault_code(), r.fault_field, r.fault)
        };
        assert_eq!(
            code(&req(1, f64::NAN)),
            (
                pb::FaultCode::NonFiniteInput,
                "state.y_l".into(),
                "state.y_l: non-finite value".into()
            )
        );
        let mut q = req(1, 0.1);
        q.v_x = Some(100.0);
        assert_eq!(code(&q).0, pb::FaultCode::ImplausibleInput);
        q.v_x = Some(30.0);
        assert_eq!(code(&q).0, pb::FaultCode::SpeedOutsidePremise);
        q = req(1, 0.1);
        q.state = None;
        assert_eq!(
            code(&q).1,
            "state.v_y",
            "an absent state: its first entry is missing"
        );
        q = req(1, 0.1);
        q.driver_state = None;
        assert_eq!(
            code(&q),
            (
                pb::FaultCode::MissingInput,
                "driver_state".into(),
                "driver_state: missing".into()
            )
        );
        q = req(1, 0.1);
        q.t = f64::INFINITY;
        assert_eq!(code(&q).1, "t");
        q = req(1, 0.1);
        q.gain_set_id = "cd".repeat(32);
        assert_eq!(code(&q).0, pb::FaultCode::GainSetMismatch);
        q.gain_set_id = ID.to_uppercase();
        assert_eq!(
            evaluate(ID, &mut stage(), &q).fault,
            "",
            "the same id in upper case is fine"
        );
    }

    #[test]
    fn a_repeated_sample_is_stale_and_ramps() {
        let mut st = stage();
        // u = -14 N m: more than the 5 N m one stale sample takes off (50 N m/s over 0.1 s).
        let first = evaluate(ID, &mut st, &req(1, 1.4));
        assert!(first.assist_torque.abs() > 10.0, "{first:?}");
        let again = evaluate(ID, &mut st, &req(1, 1.4));
        assert_eq!(again.fault_code(), pb::FaultCode::StaleSample);
        assert!(again.ramping, "{again:?}");
        assert!((again.assist_torque.abs() - (first.assist_torque.abs() - 5.0)).abs() < 1e-12);
    }
}
