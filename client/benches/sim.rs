//! A 100 s scenario at 1 kHz in-process (the target: at most 50 ms): Test 1's configuration
//! (straight road, human driver, the local PDC law), 100 000 RK4 steps, every sample handed to an observer
//! that only folds it (no trace kept), and the same with the full trace collected.
//!
//! The gain set: `DSAS_GAIN_SET=FILE` (JSON of `dsas synth --json`), else the test fixture (the default
//! problem's gain set).

use criterion::{criterion_group, criterion_main, Criterion};
use dsas_client::scenario::{build, Options, ScenarioKind};
use dsas_client::sim::{run, LocalController, Sample};
use dsas_client::synth;

fn gain_set() -> dsas_control::GainSet {
    if let Ok(p) = std::env::var("DSAS_GAIN_SET") {
        return synth::load_gain_set(std::path::Path::new(&p)).expect("DSAS_GAIN_SET");
    }
    let fixture = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/default-gain-set.json");
    synth::load_gain_set(&fixture).expect("the gain-set fixture")
}

fn bench(c: &mut Criterion) {
    let g = gain_set();
    let opts = Options {
        duration_s: Some(100.0),
        ..Default::default()
    };
    let scn = build(ScenarioKind::WindGust, &opts).expect("scenario");
    let mut group = c.benchmark_group("scenario_100s_1khz");
    group.sample_size(20);
    group.bench_function("wind-gust, observer only", |b| {
        b.iter(|| {
            let mut ctl = LocalController::new(&g);
            let mut acc = 0.0;
            let stats = run(&scn.config, &scn.road, &mut ctl, |s: &Sample| acc += s.y_l);
            assert_eq!(stats.steps, 100_000);
            std::hint::black_box(acc)
        })
    });
    group.bench_function("wind-gust, full trace", |b| {
        b.iter(|| {
            let mut ctl = LocalController::new(&g);
            let mut trace = Vec::with_capacity(100_000);
            run(&scn.config, &scn.road, &mut ctl, |s: &Sample| {
                trace.push(*s)
            });
            std::hint::black_box(trace.len())
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
