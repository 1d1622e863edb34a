//! The StepBatch stream (issue 13): each message carries the samples of many vehicles, each answered as
//! its own Step stream would answer it. Per stream: the declared gain sets (resolved once each, from the
//! store or a peer fill) and, per vehicle, its own [`SafetyStage`] with the law of its gain set, so a
//! vehicle's `seq`/`t` checks, faults and torque ramp are exactly those of Step
//! ([`crate::step::evaluate`] does the work for both). A vehicle's fault never fails the batch.

use std::collections::HashMap;
use std::sync::Arc;

use dsas_control::law::LawOutput;
use dsas_control::safety::{Fault, FaultCode, SafetyStage};
use dsas_control::PdcLaw;
use dsas_proto::v1 as pb;
use tokio::sync::{mpsc, watch, OwnedSemaphorePermit};
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Status, Streaming};

use crate::core::{parse_id, Core};
use crate::error::{inbound_status, ServiceError};
use crate::metrics::Metrics;
use crate::step::{stage_output, Active, StepTimeouts};

/// Most gain sets one StepBatch stream may declare.
pub const MAX_BATCH_GAIN_SETS: usize = 1024;

/// The response stream of one StepBatch call.
pub type StepBatchStream = ReceiverStream<Result<pb::StepBatchResponse, Status>>;

/// One vehicle of a batch stream: the index of its gain set and its safety stage.
#[derive(Debug)]
struct Vehicle {
    index: u32,
    stage: SafetyStage,
}

/// Vehicles below this number are kept in a table indexed by it (the usual 0..N), others in a map.
const DENSE_VEHICLES: u32 = 1 << 16;

/// The state of one StepBatch stream: the declared gain sets and the vehicles seen so far.
#[derive(Debug)]
pub struct Batch {
    ids: Vec<String>,
    laws: Vec<PdcLaw>,
    dense: Vec<Option<Vehicle>>,
    sparse: HashMap<u32, Option<Vehicle>>,
    ramp_rate: f64,
}

impl Batch {
    /// No gain set declared yet; every vehicle's stage ramps at `ramp_rate` N m/s.
    pub fn new(ramp_rate: f64) -> Self {
        Batch {
            ids: Vec::new(),
            laws: Vec::new(),
            dense: Vec::new(),
            sparse: HashMap::new(),
            ramp_rate,
        }
    }

    /// Declare gain set `id` with its `law` (the next index).
    pub fn declare(&mut self, id: String, law: PdcLaw) {
        self.ids.push(id);
        self.laws.push(law);
    }

    /// How many gain sets are declared.
    pub fn declared(&self) -> usize {
        self.ids.len()
    }

    /// The answer to one message's samples, in their order, written over `out` (its elements and their
    /// memberships and strings are reused: no allocation per vehicle once `out` has held as many);
    /// returns how many of the samples were answered with a fault.
    pub fn answer(
        &mut self,
        samples: &[pb::VehicleSample],
        out: &mut Vec<pb::VehicleStepResponse>,
    ) -> u64 {
        out.truncate(samples.len());
        let absent = pb::StepRequest::default();
        let mut faults = 0;
        for (k, s) in samples.iter().enumerate() {
            let req = s.step.as_ref().unwrap_or(&absent);
            let slot = if s.vehicle < DENSE_VEHICLES {
                let i = s.vehicle as usize;
                if i >= self.dense.len() {
                    self.dense.resize_with(i + 1, || None);
                }
                &mut self.dense[i]
            } else {
                self.sparse.entry(s.vehicle).or_default()
            };
            let law_out = match slot {
                Some(v) if v.index == s.gain_set_index => {
                    stage_output(&self.ids[v.index as usize], &mut v.stage, req)
                }
                Some(v) => v.stage.reject(req.seq, req.t, index_fault()),
                None => match self.laws.get(s.gain_set_index as usize) {
                    Some(law) => {
                        let v = slot.insert(Vehicle {
                            index: s.gain_set_index,
                            stage: SafetyStage::new(law.clone(), self.ramp_rate),
                        });
                        stage_output(&self.ids[v.index as usize], &mut v.stage, req)
                    }
                    // No gain set, so no stage yet: the torque is 0 (nothing was ever applied).
                    None => LawOutput {
                        fault: Some(index_fault()),
                        ..Default::default()
                    },
                },
            };
            if law_out.fault.is_some() {
                faults += 1;
            }
            if k == out.len() {
                out.push(pb::VehicleStepResponse::default());
            }
            let r = &mut out[k];
            r.vehicle = s.vehicle;
            r.step
                .get_or_insert_with(Default::default)
                .set_from_law(req.seq, &law_out);
        }
        faults
    }
}

fn index_fault() -> Fault {
    Fault::new(FaultCode::GainSetMismatch, "gain_set_index")
}

/// Resolve the gain sets `ids` declares (numbered from `batch.declared()` on) and declare them.
async fn declare_all(core: &Arc<Core>, batch: &mut Batch, ids: &[String]) -> Result<(), Status> {
    if batch.declared() + ids.len() > MAX_BATCH_GAIN_SETS {
        return Err(ServiceError::bad_request(
            "gain_set_ids",
            format!(
                "{} gain sets declared on this stream, at most {MAX_BATCH_GAIN_SETS}",
                batch.declared() + ids.len()
            ),
        )
        .into());
    }
    for id in ids {
        let field = format!("gain_set_ids[{}]", batch.declared());
        let parsed = parse_id(&field, id)?;
        let law = core.resolve_law(parsed, None).await.map_err(|e| {
            let status: Status = e.into();
            Status::new(status.code(), format!("{field}: {}", status.message()))
        })?;
        batch.declare(law.id, law.law);
    }
    Ok(())
}

/// Start the StepBatch stream over `inbound`: a task reads each message, declares its gain sets,
/// answers its samples and sends the answer; it ends with the stream (or with `DEADLINE_EXCEEDED` after
/// the [`StepTimeouts`], `UNAVAILABLE` on shutdown, or the status of a declared gain set it cannot
/// resolve).
pub fn start(
    core: Arc<Core>,
    mut inbound: Streaming<pb::StepBatchRequest>,
    slot: OwnedSemaphorePermit,
    fault_ramp_rate: f64,
    mut shutdown: watch::Receiver<bool>,
    timeouts: StepTimeouts,
) -> StepBatchStream {
    let metrics = core.metrics.clone();
    metrics.step_streams.inc();
    metrics.step_batch_streams.inc();
    let active = Active::new(metrics.clone(), slot);
    let (tx, rx) = mpsc::channel(2);
    tokio::spawn(async move {
        let _active = active;
        let mut batch = Batch::new(fault_ramp_rate);
        let mut first = true;
        loop {
            let (limit, what) = if first {
                (timeouts.first_message, "--first-message-timeout-secs")
            } else {
                (timeouts.idle, "--step-idle-timeout-secs")
            };
            let next = tokio::select! {
                _ = async { drop(shutdown.wait_for(|s| *s).await) } => {
                    let _ = tx.send(Err(ServiceError::Unavailable("server is shutting down".into()).into())).await;
                    return;
                }
                _ = tx.closed() => return,
                m = next_message(&mut inbound, limit) => m,
            };
            let req = match next {
                Ok(Some(req)) => req,
                Ok(None) => return,
                Err(Next::Status(s)) => {
                    let _ = tx.send(Err(inbound_status(s))).await;
                    return;
                }
                Err(Next::Idle(limit)) => {
                    metrics.step_stream_timeouts.inc();
                    let e = ServiceError::Deadline(format!(
                        "no message for {} s ({what})",
                        limit.as_secs_f64()
                    ));
                    let _ = tx.send(Err(e.into())).await;
                    return;
                }
            };
            first = false;
            if let Err(s) = declare_all(&core, &mut batch, &req.gain_set_ids).await {
                let _ = tx.send(Err(s)).await;
                return;
            }
            // A vector an earlier answer left (dsas_proto::codec): no allocation per vehicle.
            let mut results = dsas_proto::codec::batch_results();
            let faults = batch.answer(&req.samples, &mut results);
            count(&metrics, req.samples.len() as u64, faults);
            let resp = pb::StepBatchResponse { results };
            if tx.send(Ok(resp)).await.is_err() {
                return;
            }
        }
    });
    ReceiverStream::new(rx)
}

enum Next {
    Status(Status),
    Idle(std::time::Duration),
}

async fn next_message(
    inbound: &mut Streaming<pb::StepBatchRequest>,
    limit: Option<std::time::Duration>,
) -> Result<Option<pb::StepBatchRequest>, Next> {
    let m = match limit {
        Some(l) => tokio::time::timeout(l, inbound.message())
            .await
            .map_err(|_| Next::Idle(l))?,
        None => inbound.message().await,
    };
    m.map_err(Next::Status)
}

fn count(metrics: &Metrics, samples: u64, faults: u64) {
    metrics.step_batches.inc();
    metrics.step_requests.inc_by(samples);
    metrics.step_faults.inc_by(faults);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::step::evaluate;
    use dsas_control::gainset::Matrix;
    use dsas_control::{GainSet, Problem};

    fn law(k: f64) -> PdcLaw {
        let g = GainSet {
            problem: Problem::default(),
            gains: Matrix::from_fn(8, 6, |_, j| if j == 3 { k } else { 0.0 }),
            lyapunov_p: Matrix::from_fn(6, 6, |i, j| if i == j { 1.0 } else { 0.0 }),
            ..Default::default()
        };
        PdcLaw::from_gain_set(&g)
    }

    fn sample(vehicle: u32, index: u32, seq: u64, y_l: f64) -> pb::VehicleSample {
        pb::VehicleSample {
            vehicle,
            gain_set_index: index,
            step: Some(pb::StepRequest {
                seq,
                t: seq as f64 * 1e-3,
                state: Some((&[0.0, 0.0, 0.0, y_l, 0.0, 0.0]).into()),
                v_x: Some(20.0),
                driver_torque: Some(0.0),
                driver_state: Some(1.0),
                ..Default::default()
            }),
        }
    }

    const A: &str = "aa";
    const B: &str = "bb";

    /// Per vehicle the answers are those of its own stage (what a Step stream runs), whatever the
    /// interleaving with other vehicles in the batches.
    #[test]
    fn each_vehicle_is_answered_as_on_its_own_stream() {
        let mut batch = Batch::new(50.0);
        batch.declare(A.into(), law(-10.0));
        batch.declare(B.into(), law(-20.0));
        let mut own = [
            SafetyStage::new(law(-10.0), 50.0),
            SafetyStage::new(law(-20.0), 50.0),
            SafetyStage::new(law(-10.0), 50.0),
        ];
        let ids = [A, B, A];
        let mut out = Vec::new();
        for seq in 1..=20u64 {
            // Vehicles 7, 3, 9 on gain sets 0, 1, 0; vehicle 3 skips every third message.
            let mut samples = vec![sample(7, 0, seq, 0.01 * seq as f64)];
            if seq % 3 != 0 {
                samples.push(sample(3, 1, seq, -0.02 * seq as f64));
            }
            samples.push(sample(9, 0, seq, 0.3));
            batch.answer(&samples, &mut out);
            assert_eq!(out.len(), samples.len());
            for (s, r) in samples.iter().zip(&out) {
                let k = match s.vehicle {
                    7 => 0,
                    3 => 1,
                    _ => 2,
                };
                let expected = evaluate(ids[k], &mut own[k], s.step.as_ref().unwrap());
                assert_eq!(r.vehicle, s.vehicle);
                assert_eq!(
                    r.step.as_ref().unwrap(),
                    &expected,
                    "seq {seq} vehicle {}",
                    s.vehicle
                );
            }
        }
    }

    /// A vehicle's bad sample, repeated seq or wrong index faults that vehicle only.
    #[test]
    fn a_vehicles_fault_stays_its_own() {
        let mut batch = Batch::new(50.0);
        batch.declare(A.into(), law(-10.0));
        let mut out = Vec::new();
        batch.answer(&[sample(1, 0, 1, 0.1), sample(2, 0, 1, 0.1)], &mut out);
        assert!(out
            .iter()
            .all(|r| r.step.as_ref().unwrap().fault.is_empty()));
        let mut nan = sample(1, 0, 2, 0.1);
        nan.step.as_mut().unwrap().v_x = Some(f64::NAN);
        let faults = batch.answer(
            &[
                nan,
                sample(2, 0, 2, 0.1),
                sample(3, 5, 1, 0.1),
                sample(2, 0, 2, 0.1),
                sample(1, 1, 3, 0.1),
            ],
            &mut out,
        );
        let code = |k: usize| out[k].step.as_ref().unwrap().fault_code;
        let field = |k: usize| out[k].step.as_ref().unwrap().fault_field.clone();
        assert_eq!(faults, 4);
        assert_eq!(code(0), pb::FaultCode::NonFiniteInput as i32);
        assert_eq!(code(1), pb::FaultCode::None as i32);
        assert_eq!(
            (code(2), field(2)),
            (
                pb::FaultCode::GainSetMismatch as i32,
                "gain_set_index".into()
            )
        );
        assert_eq!(out[2].step.as_ref().unwrap().assist_torque, 0.0);
        assert_eq!(code(3), pb::FaultCode::StaleSample as i32);
        assert_eq!(
            (code(4), field(4)),
            (
                pb::FaultCode::GainSetMismatch as i32,
                "gain_set_index".into()
            )
        );
        // The faulted vehicle 1 ramps from its last torque, it does not jump to 0.
        let first = out[0].step.as_ref().unwrap();
        assert!(first.ramping || first.assist_torque == 0.0);
    }
}
