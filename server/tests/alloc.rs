//! StepBatch's hot path allocates nothing per vehicle once warm (issue 13): the answer of a message is
//! written over a vector an earlier answer handed back after encoding (`dsas_proto::codec`), elements,
//! memberships and strings (a fault's message too) included. Counted with a global allocator that counts every allocation of
//! this test binary; the same count without the recycling shows what the test would catch.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

use dsas_control::safety::DEFAULT_RAMP_RATE;
use dsas_control::{GainSet, PdcLaw};
use dsas_proto::codec::{batch_results, Wire};
use dsas_proto::v1 as pb;
use dsas_server::batch::Batch;
use prost::Message;

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

// The workspace denies unsafe code; a counting allocator for this test is one of its exceptions.
// SAFETY: every call is forwarded to the system allocator with its arguments unchanged.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static COUNTING: Counting = Counting;

const VEHICLES: usize = 1000;
const MESSAGES: u64 = 50;

fn samples(seq: u64) -> Vec<pb::VehicleSample> {
    (0..VEHICLES)
        .map(|k| pb::VehicleSample {
            vehicle: k as u32,
            gain_set_index: 0,
            step: Some(pb::StepRequest {
                gain_set_id: String::new(),
                seq,
                t: seq as f64 * 1e-3,
                state: Some((&[0.01, 0.002, 0.003, 0.01 * (k % 17) as f64, 0.001, 0.0]).into()),
                v_x: Some(15.0 + (k % 7) as f64),
                driver_torque: Some(0.5),
                driver_state: Some(0.8),
                curvature: None,
            }),
        })
        .collect()
}

/// Allocations per message over `MESSAGES` messages after three to warm up; `fresh` gives each answer a
/// new vector, as tonic's own codec leaves the server to do.
fn allocations_per_message(batch: &mut Batch, fresh: bool, faulted: bool, seq: &mut u64) -> f64 {
    let mut buf = Vec::with_capacity(VEHICLES * 256);
    let mut input = samples(0);
    if faulted {
        // A missing measurement: every vehicle's answer is a fault with its message.
        for s in input.iter_mut() {
            s.step.as_mut().expect("set").driver_state = None;
        }
    }
    let mut count = 0;
    for m in 0..3 + MESSAGES {
        *seq += 1;
        for s in input.iter_mut() {
            let r = s.step.as_mut().expect("set");
            r.seq = *seq;
            r.t = *seq as f64 * 1e-3;
        }
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        let mut results = if fresh {
            Vec::with_capacity(VEHICLES)
        } else {
            batch_results()
        };
        let faults = batch.answer(&input, &mut results);
        let resp = pb::StepBatchResponse { results };
        buf.clear();
        // What the service's encoder does: encode, then hand the message back.
        resp.encode(&mut buf).expect("a Vec grows");
        resp.recycle();
        if m >= 3 {
            count += ALLOCATIONS.load(Ordering::Relaxed) - before;
        }
        assert_eq!(faults, if faulted { VEHICLES as u64 } else { 0 });
    }
    count as f64 / MESSAGES as f64
}

#[test]
fn a_warm_batch_answer_allocates_nothing_per_vehicle() {
    let g: GainSet = serde_json::from_str(include_str!(
        "../../client/tests/fixtures/default-gain-set.json"
    ))
    .expect("the fixture gain set");
    let mut batch = Batch::new(DEFAULT_RAMP_RATE);
    batch.declare(g.id.clone(), PdcLaw::from_gain_set(&g));
    let mut seq = 0;
    let recycled = allocations_per_message(&mut batch, false, false, &mut seq);
    let faulted = allocations_per_message(&mut batch, false, true, &mut seq);
    let fresh = allocations_per_message(&mut batch, true, false, &mut seq);
    eprintln!(
        "allocations a message of {VEHICLES}: {recycled} recycled, {faulted} recycled with a fault \
         each, {fresh} fresh"
    );
    assert!(
        recycled < 1.0,
        "{recycled} allocations a message of {VEHICLES} vehicles with the answers recycled"
    );
    assert!(
        faulted < 1.0,
        "{faulted} allocations a message of {VEHICLES} faulted vehicles with the answers recycled"
    );
    assert!(
        fresh >= VEHICLES as f64,
        "{fresh} allocations a message with a fresh answer: the count sees them"
    );
}
