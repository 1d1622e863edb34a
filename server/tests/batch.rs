//! StepBatch against the real server binary on 127.0.0.1:0: many vehicles on one stream answered
//! bit for bit as on their own Step streams, and the stream's own errors.

mod common;

use common::{start, step_req, store_with_cheap_gain_set, Grpc, Opts};
use dsas_proto::v1 as pb;
use tokio_stream::StreamExt;

/// Vehicle `v`'s sample `seq` (its own trajectory; a NaN speed at seq 20 of vehicle 11: a fault and
/// its ramp, then the law again).
fn sample(v: u32, seq: u64) -> pb::StepRequest {
    let x = seq as f64 * 0.01;
    let mut r = step_req("", seq, 0.05 * f64::from(v - 9) * x.sin());
    r.driver_torque = Some(2.0 * (x * f64::from(v)).cos());
    if v == 11 && seq == 20 {
        r.v_x = Some(f64::NAN);
    }
    r
}

#[tokio::test]
async fn vehicles_in_one_batch_stream_are_answered_as_on_their_own_step_streams() {
    let (_tmp, store, id) = store_with_cheap_gain_set();
    let server = start(&store, Opts::default());
    server.wait_serving().await;
    let mut c = server.client().await;
    // A second gain set: the same Theorem 1 problem with another driver-activity normalisation (no
    // synthesis; another law).
    let mut variant = common::cheap_request();
    variant.driver = Some(pb::DriverParams {
        sigma_1: Some(2.5),
        ..Default::default()
    });
    let id2 = c
        .synthesize(variant)
        .await
        .unwrap()
        .into_inner()
        .gain_set
        .unwrap()
        .id;
    assert_ne!(id, id2);
    // Vehicles 10, 11, 12 on gain sets 0, 1, 0.
    let vehicles = [(10u32, 0u32), (11, 1), (12, 0)];
    let ids = [id.clone(), id2.clone()];
    let n = 60u64;

    let batches: Vec<pb::StepBatchRequest> = (1..=n)
        .map(|seq| pb::StepBatchRequest {
            gain_set_ids: if seq == 1 { ids.to_vec() } else { Vec::new() },
            samples: vehicles
                .iter()
                .map(|&(v, k)| pb::VehicleSample {
                    vehicle: v,
                    gain_set_index: k,
                    step: Some(sample(v, seq)),
                })
                .collect(),
        })
        .collect();
    let mut answers = c
        .step_batch(tokio_stream::iter(batches))
        .await
        .unwrap()
        .into_inner();
    let mut by_batch = Vec::new();
    while let Some(r) = answers.next().await {
        by_batch.push(r.unwrap());
    }
    assert_eq!(by_batch.len() as u64, n);

    for (slot, &(v, k)) in vehicles.iter().enumerate() {
        let reqs: Vec<pb::StepRequest> = (1..=n)
            .map(|seq| {
                let mut r = sample(v, seq);
                if seq == 1 {
                    r.gain_set_id = ids[k as usize].clone();
                }
                r
            })
            .collect();
        let mut own = c.step(tokio_stream::iter(reqs)).await.unwrap().into_inner();
        let mut seq = 0;
        while let Some(r) = own.next().await {
            let r = r.unwrap();
            let b = &by_batch[seq as usize].results[slot];
            seq += 1;
            assert_eq!(b.vehicle, v);
            assert_eq!(b.step.as_ref(), Some(&r), "vehicle {v}, seq {seq}");
        }
        assert_eq!(seq, n);
    }
    let faulted = &by_batch[19].results[1];
    assert_eq!(
        faulted.step.as_ref().unwrap().fault_code,
        pb::FaultCode::NonFiniteInput as i32
    );
    assert!(by_batch[19].results[0]
        .step
        .as_ref()
        .unwrap()
        .fault
        .is_empty());
}

#[tokio::test]
async fn a_declared_gain_set_that_is_not_there_ends_the_stream_naming_it() {
    let (_tmp, store, id) = store_with_cheap_gain_set();
    let server = start(
        &store,
        Opts {
            metrics: true,
            extra: &[],
        },
    );
    server.wait_serving().await;
    let mut c = server.client().await;
    let open = |ids: Vec<String>| pb::StepBatchRequest {
        gain_set_ids: ids,
        samples: vec![pb::VehicleSample {
            vehicle: 1,
            gain_set_index: 0,
            step: Some(step_req("", 1, 0.1)),
        }],
    };
    let mut s = c
        .step_batch(tokio_stream::iter(vec![open(vec![
            id.clone(),
            "cd".repeat(32),
        ])]))
        .await
        .unwrap()
        .into_inner();
    let e = s.next().await.unwrap().unwrap_err();
    assert_eq!(e.code(), tonic::Code::NotFound, "{e:?}");
    assert!(
        e.message().starts_with("gain_set_ids[1]: "),
        "{}",
        e.message()
    );

    let mut s = c
        .step_batch(tokio_stream::iter(vec![open(vec!["xyz".into()])]))
        .await
        .unwrap()
        .into_inner();
    let e = s.next().await.unwrap().unwrap_err();
    assert_eq!(e.code(), tonic::Code::InvalidArgument, "{e:?}");
    assert_eq!(e.metadata().get("dsas-field").unwrap(), "gain_set_ids[0]");

    // A sample before any declaration: that vehicle's fault, the stream goes on.
    let reqs = vec![open(Vec::new()), open(vec![id])];
    let mut s = c
        .step_batch(tokio_stream::iter(reqs))
        .await
        .unwrap()
        .into_inner();
    let first = s.next().await.unwrap().unwrap();
    let step = first.results[0].step.as_ref().unwrap();
    assert_eq!(
        (
            step.fault_code,
            step.fault_field.as_str(),
            step.assist_torque
        ),
        (pb::FaultCode::GainSetMismatch as i32, "gain_set_index", 0.0)
    );
    let second = s.next().await.unwrap().unwrap();
    assert!(second.results[0].step.as_ref().unwrap().fault.is_empty());
    assert!(s.next().await.is_none());
    assert_eq!(server.metric("dsas_step_batch_streams_total"), 3.0);
}
