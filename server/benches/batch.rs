//! The server's cost per vehicle of StepBatch (issue 13's target: at most 150 ns for the law, the safety
//! stage and the encoding), beside its baseline, one Step message: `step::evaluate` and the encoding of
//! its `StepResponse`, per sample, in the same run. Decoding the request and the transport are not in
//! either figure; the batch is measured as the server's stream answers it (the answer written over a
//! vector the encoder handed back, `dsas_proto::codec`) and, as before that codec, with a fresh answer
//! per message. `cargo bench -p dsas-server --bench batch`
use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use dsas_control::safety::DEFAULT_RAMP_RATE;
use dsas_control::{synthesize, PdcLaw, Problem, SafetyStage};
use dsas_proto::codec::{batch_results, Wire};
use dsas_proto::v1 as pb;
use dsas_server::batch::Batch;
use dsas_server::step::evaluate;
use prost::Message;

const ID: &str = "abababababababababababababababababababababababababababababababab";

fn request(seq: u64, k: usize) -> pb::StepRequest {
    let y = 0.01 * (k % 17) as f64;
    pb::StepRequest {
        gain_set_id: String::new(),
        seq,
        t: seq as f64 * 1e-3,
        state: Some((&[0.01, 0.002, 0.003, y, 0.001, 0.0]).into()),
        v_x: Some(15.0 + (k % 7) as f64),
        driver_torque: Some(0.5),
        driver_state: Some(0.8),
        curvature: None,
    }
}

fn bench(c: &mut Criterion) {
    let mut p = Problem::default();
    p.design.tau_1_candidates = vec![0.5];
    let law = PdcLaw::from_gain_set(&synthesize(&p).expect("the default design is feasible"));

    let mut g = c.benchmark_group("step_server_cost");
    g.throughput(Throughput::Elements(1));
    let mut stage = SafetyStage::new(law.clone(), DEFAULT_RAMP_RATE);
    let mut req = request(1, 3);
    let mut buf = Vec::with_capacity(256);
    g.bench_function("step_message", |b| {
        b.iter(|| {
            req.seq += 1;
            req.t += 1e-3;
            let r = evaluate(ID, &mut stage, black_box(&req));
            buf.clear();
            r.encode(&mut buf).expect("a Vec grows");
            black_box(buf.len())
        })
    });
    g.finish();

    let n = 1000;
    let mut g = c.benchmark_group("step_batch_server_cost");
    g.throughput(Throughput::Elements(n as u64));
    let mut batch = Batch::new(DEFAULT_RAMP_RATE);
    batch.declare(ID.into(), law);
    let mut samples: Vec<pb::VehicleSample> = (0..n)
        .map(|k| pb::VehicleSample {
            vehicle: k as u32,
            gain_set_index: 0,
            step: Some(request(1, k)),
        })
        .collect();
    let mut buf = Vec::with_capacity(n * 200);
    // As the server's stream: a vector from the pool, answered over, encoded, handed back.
    g.bench_function("batch_of_1000", |b| {
        b.iter(|| {
            for s in samples.iter_mut() {
                let r = s.step.as_mut().expect("set");
                r.seq += 1;
                r.t += 1e-3;
            }
            let mut results = batch_results();
            batch.answer(black_box(&samples), &mut results);
            let resp = pb::StepBatchResponse { results };
            buf.clear();
            resp.encode(&mut buf).expect("a Vec grows");
            resp.recycle();
            black_box(buf.len())
        })
    });
    // Before the recycling codec: a new answer per message (tonic's codec drops each after encoding).
    g.bench_function("batch_of_1000_fresh_answer", |b| {
        b.iter(|| {
            for s in samples.iter_mut() {
                let r = s.step.as_mut().expect("set");
                r.seq += 1;
                r.t += 1e-3;
            }
            let mut results = Vec::with_capacity(n);
            batch.answer(black_box(&samples), &mut results);
            let resp = pb::StepBatchResponse { results };
            buf.clear();
            resp.encode(&mut buf).expect("a Vec grows");
            black_box(buf.len())
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
