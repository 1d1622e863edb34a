//! Bench binary: a 100 s scenario at 1 kHz in-process (Test 1's configuration), `N` runs (default 20),
//! printing the minimum and median wall time. The minimum is the figure least disturbed by other load.
//!
//! `cargo run --release -p dsas-client --example sim_timing -- [GAIN_SET.json] [N]`
//! (without a gain set: the test fixture, the default problem's gain set).
//!
//! `SIM_TIMING_TRACE=FILE` also writes the trace of one run to `FILE` (17 signals: state, lane state,
//! bearings, torques, a tyre force; `{:e}` text, one line per step), to compare two builds sample by sample.

use dsas_client::scenario::{build, Options, ScenarioKind};
use dsas_client::sim::{run, LocalController};
use dsas_client::synth;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let g = match args.get(1) {
        Some(p) => synth::load_gain_set(std::path::Path::new(p)).expect("gain set"),
        None => synth::load_gain_set(
            &std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("tests/fixtures/default-gain-set.json"),
        )
        .expect("the gain-set fixture"),
    };
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(20);
    let opts = Options {
        duration_s: Some(100.0),
        ..Default::default()
    };
    let scn = build(ScenarioKind::WindGust, &opts).expect("scenario");
    let mut times = Vec::new();
    let mut check = 0.0;
    for _ in 0..n {
        let mut ctl = LocalController::new(&g);
        let t0 = std::time::Instant::now();
        let mut acc = 0.0;
        let stats = run(&scn.config, &scn.road, &mut ctl, |s| acc += s.y_l);
        times.push(t0.elapsed().as_secs_f64());
        assert_eq!(stats.steps, 100_000);
        check = acc;
    }
    if let Ok(path) = std::env::var("SIM_TIMING_TRACE") {
        let mut ctl = LocalController::new(&g);
        let mut out = String::new();
        run(&scn.config, &scn.road, &mut ctl, |s| {
            use std::fmt::Write;
            let _ = writeln!(
                out,
                "{:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e}",
                s.t, s.s, s.x, s.y, s.offset, s.v_x, s.v_y, s.r, s.psi_l, s.y_l, s.delta,
                s.delta_dot, s.theta_near, s.theta_far, s.driver_torque, s.assist_torque,
                s.force_front
            );
        });
        std::fs::write(&path, out).expect("SIM_TIMING_TRACE");
    }
    times.sort_by(|a, b| a.total_cmp(b));
    println!(
        "100 s at 1 kHz (100000 RK4 steps, human driver, local PDC law): min {:.1} ms, median {:.1} ms over {n} runs (checksum {check:.6e})",
        1e3 * times[0],
        1e3 * times[n / 2]
    );
}
