//! The `dsas.v1.SharedControl` gRPC handlers: thin adapters over [`Core`].

use std::sync::Arc;

use dsas_proto::v1 as pb;
use dsas_proto::v1::shared_control_server::SharedControl;
use tokio::sync::{watch, Semaphore};
use tonic::{Request, Response, Status, Streaming};
use tracing::info;

use crate::batch::{self, StepBatchStream};
use crate::core::{parse_id, Core};
use crate::error::ServiceError;
use crate::routing;
use crate::step::{StepStream, StepTimeouts};

/// How long a Step stream refused before it starts (past `--max-step-streams`, or a malformed routing
/// key) keeps its request side open after the answer (see [`refuse_step`]).
const REFUSED_LINGER: std::time::Duration = std::time::Duration::from_secs(2);

/// `err` as the answer to a Step stream that is refused before it starts. Dropping the request stream
/// with the answer makes h2 reset the stream (RST_STREAM) right behind the trailers, and a client still
/// sending its first message may see the reset before the status. Keep the request side open a little
/// (reading and dropping what arrives) so that the status is read first.
fn refuse_step<T: Send + 'static>(request: Request<Streaming<T>>, err: ServiceError) -> Status {
    let mut inbound = request.into_inner();
    tokio::spawn(async move {
        let _ = tokio::time::timeout(REFUSED_LINGER, async {
            while let Ok(Some(_)) = inbound.message().await {}
        })
        .await;
    });
    err.into()
}

/// The `dsas.v1.SharedControl` service over a [`Core`].
#[derive(Debug)]
pub struct SharedControlService {
    core: Arc<Core>,
    step_slots: Arc<Semaphore>,
    max_step_streams: usize,
    fault_ramp_rate: f64,
    step_timeouts: StepTimeouts,
    shutdown: watch::Receiver<bool>,
}

impl SharedControlService {
    pub fn new(
        core: Arc<Core>,
        max_step_streams: usize,
        fault_ramp_rate: f64,
        step_timeouts: StepTimeouts,
        shutdown: watch::Receiver<bool>,
    ) -> Self {
        Self {
            core,
            step_slots: Arc::new(Semaphore::new(max_step_streams)),
            max_step_streams,
            fault_ramp_rate,
            step_timeouts,
            shutdown,
        }
    }
}

impl SharedControlService {
    /// One of the `--max-step-streams` slots (Step and StepBatch streams share them).
    fn step_slot(&self) -> Result<tokio::sync::OwnedSemaphorePermit, ServiceError> {
        self.step_slots.clone().try_acquire_owned().map_err(|_| {
            ServiceError::Exhausted(format!(
                "{} Step streams are open (limit --max-step-streams = {})",
                self.max_step_streams, self.max_step_streams
            ))
        })
    }
}

#[tonic::async_trait]
impl SharedControl for SharedControlService {
    async fn synthesize(
        &self,
        request: Request<pb::SynthesizeRequest>,
    ) -> Result<Response<pb::SynthesizeResponse>, Status> {
        let t0 = std::time::Instant::now();
        let key = routing::key_of(request.metadata())?;
        let r = self.core.synthesize(request.get_ref(), key).await;
        match &r {
            Ok((g, cached)) => info!(
                gain_set_id = %g.id,
                cached,
                ms = t0.elapsed().as_secs_f64() * 1e3,
                "synthesize ok"
            ),
            Err(e) => info!(code = ?e.code(), error = %e, "synthesize failed"),
        }
        let (g, cached) = r?;
        let key = routing::key_header(&g);
        let msg = pb::SynthesizeResponse {
            gain_set: Some(Arc::unwrap_or_clone(g)),
            cached,
        };
        Ok(routing::with_key(msg, key))
    }

    async fn get_gain_set(
        &self,
        request: Request<pb::GetGainSetRequest>,
    ) -> Result<Response<pb::GainSet>, Status> {
        let id = parse_id("id", &request.get_ref().id)?;
        let key = routing::key_of(request.metadata())?;
        let from_peer = routing::is_peer_fetch(request.metadata());
        let g = self.core.get(id, key, from_peer).await?;
        let key = routing::key_header(&g);
        Ok(routing::with_key(Arc::unwrap_or_clone(g), key))
    }

    async fn list_gain_sets(
        &self,
        request: Request<pb::ListGainSetsRequest>,
    ) -> Result<Response<pb::ListGainSetsResponse>, Status> {
        Ok(Response::new(self.core.list(request.get_ref()).await?))
    }

    type StepStream = StepStream;
    type StepBatchStream = StepBatchStream;

    /// Many vehicles on one stream ([`crate::batch`]): one `--max-step-streams` slot, the Step timeouts;
    /// not routed by key (its vehicles may use any gain sets), so a routing-key header is ignored.
    async fn step_batch(
        &self,
        request: Request<Streaming<pb::StepBatchRequest>>,
    ) -> Result<Response<Self::StepBatchStream>, Status> {
        let slot = match self.step_slot() {
            Ok(slot) => slot,
            Err(e) => return Err(refuse_step(request, e)),
        };
        Ok(Response::new(batch::start(
            self.core.clone(),
            request.into_inner(),
            slot,
            self.fault_ramp_rate,
            self.shutdown.clone(),
            self.step_timeouts,
        )))
    }

    async fn step(
        &self,
        request: Request<Streaming<pb::StepRequest>>,
    ) -> Result<Response<Self::StepStream>, Status> {
        let key = match routing::key_of(request.metadata()) {
            Ok(k) => k,
            Err(e) => return Err(refuse_step(request, e)),
        };
        let slot = match self.step_slot() {
            Ok(slot) => slot,
            Err(e) => return Err(refuse_step(request, e)),
        };
        Ok(Response::new(StepStream::new(
            self.core.clone(),
            request.into_inner(),
            key,
            slot,
            self.fault_ramp_rate,
            self.shutdown.clone(),
            self.step_timeouts,
        )))
    }
}
