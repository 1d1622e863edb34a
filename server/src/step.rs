//! The Step stream: resolve the gain set once (from the first message), then evaluate the law per
//! message with no store access and no lock. A safety stage before the law turns malformed samples
//! into a zero-torque response with a `fault`; it never ends the stream.

use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Instant;

use dsas_proto::v1 as pb;
use tokio::sync::{watch, OwnedSemaphorePermit};
use tokio_stream::Stream;
use tonic::{Status, Streaming};

use crate::core::{parse_id, Core, ResolvedLaw};
use crate::error::ServiceError;
use crate::metrics::Metrics;

/// Server-side faults, checked before the law's own (non-finite and out-of-range inputs).
pub const FAULT_STATE_MISSING: &str = "state: missing";
pub const FAULT_T_NON_FINITE: &str = "t: non-finite value";
pub const FAULT_OTHER_GAIN_SET: &str =
    "gain_set_id: differs from the stream's gain set (open a new stream to switch)";

/// One Step message through the safety stage and the law.
pub fn evaluate(law: &ResolvedLaw, req: &pb::StepRequest) -> pb::StepResponse {
    let server_fault =
        if !req.gain_set_id.is_empty() && !req.gain_set_id.eq_ignore_ascii_case(&law.id) {
            Some(FAULT_OTHER_GAIN_SET)
        } else if !req.t.is_finite() {
            Some(FAULT_T_NON_FINITE)
        } else if req.state.is_none() {
            Some(FAULT_STATE_MISSING)
        } else {
            None
        };
    let out = match (server_fault, req.law_input()) {
        (None, Some(input)) => law.law.evaluate(&input),
        _ => Default::default(),
    };
    pb::StepResponse::from_law(req.seq, &out, server_fault)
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
    law: ResolvedLaw,
}

enum State {
    Resolving(Resolve),
    Running(Box<Running>),
    Done,
}

/// Keeps the active-stream gauge and the stream slot for the life of the stream.
struct Active {
    metrics: Arc<Metrics>,
    _slot: OwnedSemaphorePermit,
}

impl Drop for Active {
    fn drop(&mut self) {
        self.metrics.active_streams.dec();
    }
}

/// The response stream of one Step call.
pub struct StepStream {
    state: State,
    metrics: Arc<Metrics>,
    shutdown: Pin<Box<dyn Future<Output = ()> + Send>>,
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
    /// `NotFound`); so does a `routing_key` that is not the gain set's (`dsas-routing-key`).
    pub fn new(
        core: Arc<Core>,
        mut inbound: Streaming<pb::StepRequest>,
        routing_key: Option<dsas_gain_store::GainSetId>,
        slot: OwnedSemaphorePermit,
        mut shutdown: watch::Receiver<bool>,
    ) -> Self {
        let metrics = core.metrics.clone();
        metrics.step_streams.inc();
        metrics.active_streams.inc();
        let resolve: Resolve = Box::pin(async move {
            let first = inbound.message().await?.ok_or_else(|| {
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
            shutdown: Box::pin(async move {
                let _ = shutdown.wait_for(|s| *s).await;
            }),
            _active: Active {
                metrics,
                _slot: slot,
            },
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
                        this.state = State::Running(Box::new(Running {
                            inbound,
                            first: Some(first),
                            law,
                        }));
                    }
                },
                State::Running(run) => {
                    let req = match run.first.take() {
                        Some(req) => req,
                        None => match Pin::new(&mut run.inbound).poll_next(cx) {
                            Poll::Pending => return Poll::Pending,
                            Poll::Ready(Some(Ok(req))) => req,
                            Poll::Ready(Some(Err(status))) => {
                                this.state = State::Done;
                                return Poll::Ready(Some(Err(status)));
                            }
                            Poll::Ready(None) => {
                                this.state = State::Done;
                                return Poll::Ready(None);
                            }
                        },
                    };
                    return Poll::Ready(Some(Ok(evaluate_with(&this.metrics, &run.law, &req))));
                }
            }
        }
    }
}

fn evaluate_with(metrics: &Metrics, law: &ResolvedLaw, req: &pb::StepRequest) -> pb::StepResponse {
    let t0 = Instant::now();
    let resp = evaluate(law, req);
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
    use dsas_control::{GainSet, PdcLaw, Problem};

    fn law() -> ResolvedLaw {
        let g = GainSet {
            id: "ab".repeat(32),
            problem: Problem::default(),
            gains: Matrix::from_fn(8, 6, |_, j| if j == 3 { -10.0 } else { 0.0 }),
            lyapunov_p: Matrix::from_fn(6, 6, |i, j| if i == j { 1.0 } else { 0.0 }),
            ..Default::default()
        };
        ResolvedLaw {
            id: g.id.clone(),
            law: PdcLaw::from_gain_set(&g),
        }
    }

    fn req(y_l: f64) -> pb::StepRequest {
        pb::StepRequest {
            gain_set_id: String::new(),
            seq: 7,
            t: 0.1,
            state: Some(pb::VehicleState {
                y_l,
                ..Default::default()
            }),
            v_x: 20.0,
            driver_torque: 0.0,
            driver_state: 1.0,
        }
    }

    #[test]
    fn a_good_sample_gets_the_law() {
        let r = evaluate(&law(), &req(0.5));
        assert_eq!(r.fault, "");
        assert_eq!(r.seq, 7);
        assert_eq!(r.memberships.len(), 8);
        assert!((r.u - -5.0).abs() < 1e-12, "{r:?}");
        assert!(r.assist_torque != 0.0 && !r.saturated);
        assert!(r.in_invariant_set && (r.lyapunov - 0.25).abs() < 1e-12);
    }

    #[test]
    fn bad_samples_get_zero_torque_and_a_fault() {
        let l = law();
        let r = evaluate(&l, &req(f64::NAN));
        assert_eq!(
            (r.assist_torque, r.fault.as_str()),
            (0.0, "state: non-finite value")
        );
        let mut q = req(0.1);
        q.v_x = 100.0;
        assert!(evaluate(&l, &q).fault.starts_with("v_x: outside"));
        q = req(0.1);
        q.state = None;
        assert_eq!(evaluate(&l, &q).fault, FAULT_STATE_MISSING);
        q = req(0.1);
        q.t = f64::INFINITY;
        assert_eq!(evaluate(&l, &q).fault, FAULT_T_NON_FINITE);
        q = req(0.1);
        q.gain_set_id = "cd".repeat(32);
        assert_eq!(evaluate(&l, &q).fault, FAULT_OTHER_GAIN_SET);
        q.gain_set_id = "AB".repeat(32);
        assert_eq!(
            evaluate(&l, &q).fault,
            "",
            "the same id in upper case is fine"
        );
    }
}
