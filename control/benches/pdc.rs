//! PDC law (8), (15) with saturation, activity (11) and weighting (9): one evaluation, bare and through
//! the Step safety stage (input checks, sequence, output checks, ramp), side by side; and the curve law
//! (8c) of a curve design on a 300 m curve (equilibrium, feedforward, the budget-split saturation).
//! `cargo bench -p dsas-control --bench pdc`
use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use dsas_control::safety::{Sample, DEFAULT_RAMP_RATE};
use dsas_control::{synthesize, LawInput, PdcLaw, Problem, SafetyStage};

fn bench(c: &mut Criterion) {
    let mut p = Problem::default();
    p.design.tau_1_candidates = vec![0.5];
    let law = PdcLaw::from_gain_set(
        &synthesize(&p).expect("default design with tau_1 = 0.5 is feasible"),
    );
    let mut input = LawInput {
        state: [0.1, 0.01, 0.005, 0.2, 0.002, -0.01],
        v_x: 15.0,
        driver_torque: 1.2,
        driver_state: 0.8,
        curvature: 0.0,
    };
    c.bench_function("pdc_law_evaluate", |b| {
        b.iter(|| {
            input.state[3] += 1e-9; // defeat hoisting across iterations
            black_box(law.evaluate(black_box(&input)))
        })
    });
    p.design.lateral_accel_max_mps2 = 1.25;
    let curve_law = PdcLaw::from_gain_set(&synthesize(&p).expect("the curve design is feasible"));
    let mut in_curve = LawInput {
        curvature: 1.0 / 300.0,
        ..input
    };
    c.bench_function("pdc_law_evaluate_curve", |b| {
        b.iter(|| {
            in_curve.state[3] += 1e-9;
            black_box(curve_law.evaluate(black_box(&in_curve)))
        })
    });
    let mut stage = SafetyStage::new(law.clone(), DEFAULT_RAMP_RATE);
    let mut sample = Sample::from(&input);
    let mut seq = 0u64;
    c.bench_function("safety_stage_step", |b| {
        b.iter(|| {
            seq += 1;
            sample.state[3] = sample.state[3].map(|y| y + 1e-9);
            black_box(stage.step(seq, seq as f64 * 1e-3, black_box(&sample)))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
