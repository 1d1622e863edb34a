//! The paper's claims as assertions, on the simulator with the default problem's gain set.
//!
//! The gain set: `tests/fixtures/default-gain-set.json` (the output of `dsas synth --local --json` for the
//! default problem), used when it is the default problem's (same problem, same algorithm version; the id is
//! recomputed on load) and re-verified here with `dsas_control::verify`, independently of the solver. A
//! fresh synthesis is the fallback (once per test binary, cached in the temporary directory): it costs
//! ~40 s in release but many minutes in the dev profile the workspace tests run in, where the generic
//! solver code is compiled without optimisation. Regenerate the fixture after a change of the algorithm
//! with `dsas synth --local --json > client/tests/fixtures/default-gain-set.json`.
//!
//! The lane change runs with `T_d,max = 18 N m` (see `scenario::LANE_CHANGE_MAX_DRIVER_TORQUE_NM`), a
//! number Theorem 1 does not depend on: its gain set is the default one retargeted
//! (`synth::retarget_activity`), and a test checks that the synthesis data are indeed identical.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use dsas_client::report::Summary;
use dsas_client::run::run_scenario;
use dsas_client::scenario::{self, Options, ScenarioKind};
use dsas_client::sim::{LocalController, Sample};
use dsas_client::synth;
use dsas_control::{GainSet, Problem};

const ROADS: &str = "../../shared/data/roads";
const FIXTURE: &str = "tests/fixtures/default-gain-set.json";

fn default_gain_set() -> &'static GainSet {
    static G: OnceLock<GainSet> = OnceLock::new();
    G.get_or_init(|| {
        let problem = Problem::default();
        let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join(FIXTURE);
        match synth::load_gain_set(&fixture) {
            Ok(g)
                if g.problem == problem
                    && g.algorithm_version == dsas_control::ALGORITHM_VERSION =>
            {
                return g
            }
            Ok(_) => eprintln!("{FIXTURE} is stale: synthesising"),
            Err(e) => eprintln!("{e}: synthesising"),
        }
        let dir = std::env::temp_dir().join("dsas-client-tests");
        let path = synth::cache_path(&dir, &problem);
        if let Ok(g) = synth::load_gain_set(&path) {
            return g;
        }
        let g = synth::synthesize_with_id(&problem).expect("the default problem is feasible");
        synth::store(&dir, &g).expect("cache the gain set");
        g
    })
}

/// The gain set the tests use passes the independent verification of the current `dsas-control`.
#[test]
fn the_gain_set_passes_the_independent_verification() {
    use dsas_control::gainset::Matrix;
    use dsas_control::theorem1::{Certificate, Objective};
    use nalgebra::{Matrix6, RowVector6};
    let g = default_gain_set();
    let rows = |m: &Matrix| -> [RowVector6<f64>; 8] {
        std::array::from_fn(|i| RowVector6::from_fn(|_, j| m.get(i, j)))
    };
    let arr = |v: &[f64]| -> [f64; 8] { std::array::from_fn(|i| v[i]) };
    let c = &g.certificate;
    let cert = Certificate {
        x: Matrix6::from_fn(|i, j| c.x.get(i, j)),
        s: arr(&c.s),
        v: rows(&c.v),
        w: rows(&c.w),
        x21: rows(&c.x21),
        x22: arr(&c.x22),
        x23: arr(&c.x23),
        x31: rows(&c.x31),
        x32: arr(&c.x32),
        x33: arr(&c.x33),
        tau_2: c.tau2,
        gamma: Some(c.gamma),
    };
    let inst =
        dsas_control::synthesis::instance(&g.problem, g.tau1, g.wind_bound_n, Objective::Gamma);
    let v = dsas_control::verify::verify(
        &inst,
        &g.problem.vehicle,
        &g.problem.driver,
        &cert,
        &rows(&g.gains),
    );
    assert!(v.passed, "{:?}", v.failures);
    assert!((g.output_bound - g.gamma.sqrt()).abs() < 1e-12);
}

fn gain_set_for(kind: ScenarioKind) -> GainSet {
    let g = default_gain_set();
    let p = scenario::scenario_problem(kind);
    if p == g.problem {
        g.clone()
    } else {
        synth::retarget_activity(g, &p.driver).expect("only the activity normalisation differs")
    }
}

fn run(kind: ScenarioKind, opts: &Options) -> (Summary, Vec<Sample>, GainSet) {
    let scn = scenario::build(kind, opts).expect("scenario");
    let g = gain_set_for(kind);
    assert_eq!(g.problem, scn.problem);
    let mut ctl = LocalController::new(&g);
    let r = run_scenario(&scn, &g, &mut ctl, None, true).expect("run");
    (r.summary, r.trace, g)
}

fn phase<'a>(s: &'a Summary, name: &str) -> &'a dsas_client::report::summary::PhaseSummary {
    s.phases.iter().find(|p| p.name == name).expect("phase")
}

#[test]
fn gain_set_id_is_the_gain_store_derivation() {
    let g = default_gain_set();
    let want = dsas_gain_store::GainSetId::derive(
        dsas_control::ALGORITHM_VERSION,
        &dsas_control::canonical::canonical_bytes(&Problem::default()),
    )
    .to_hex();
    assert_eq!(g.id, want);
    assert!(g.verification.passed);
}

#[test]
fn retargeting_the_activity_leaves_theorem_1_unchanged() {
    use dsas_control::synthesis::instance;
    use dsas_control::theorem1::Objective;
    let g = default_gain_set();
    let p = scenario::scenario_problem(ScenarioKind::LaneChange);
    assert_ne!(p.driver.max_torque_nm, g.problem.driver.max_torque_nm);
    let a = instance(&g.problem, g.tau1, g.wind_bound_n, Objective::Gamma);
    let b = instance(&p, g.tau1, g.wind_bound_n, Objective::Gamma);
    assert_eq!(a.vertices.a, b.vertices.a);
    assert_eq!(a.vertices.b_u, b.vertices.b_u);
    assert_eq!((a.b_w, a.c, &a.h, a.d), (b.b_w, b.c, &b.h, b.d));
    assert_eq!(
        (a.u_max, a.tau_1, a.rho, a.margin, a.wind_n),
        (b.u_max, b.tau_1, b.rho, b.margin, b.wind_n)
    );
    let r = synth::retarget_activity(g, &p.driver).unwrap();
    assert_eq!(r.id, synth::gain_set_id(&p));
    assert_eq!(
        (&r.gains, &r.lyapunov_p, r.gamma),
        (&g.gains, &g.lyapunov_p, g.gamma)
    );
    // Anything that enters Theorem 1 is refused.
    let mut d = p.driver;
    d.k_d1_nm_per_rad += 1.0;
    assert!(synth::retarget_activity(g, &d).is_err());
}

/// Test 2: constraints (24) hold throughout, and each phase's mu sits where the weighting (9) puts the
/// phase's driver activity.
#[test]
fn test2_assistance_levels() {
    let (s, trace, g) = run(ScenarioKind::AssistanceLevels, &Options::default());
    assert!(s.constraints_respected, "constraints (24): {:?}", s.max_abs);
    assert_eq!(s.law_fault_steps, 0);
    let w = g.problem.design.weighting;
    let p1 = phase(&s, "phase 1");
    assert!(
        p1.mu_mean > 0.999 && p1.driver_torque_mean_abs == 0.0,
        "{p1:?}"
    );
    let p2 = phase(&s, "phase 2");
    assert!((p2.mu_median - 0.28).abs() < 0.02, "phase 2: {p2:?}");
    assert!((0.3..0.45).contains(&p2.theta_d_mean), "phase 2: {p2:?}");
    let p3 = phase(&s, "phase 3");
    assert!(p3.theta_d_mean > 0.9 && p3.mu_mean > 0.9, "phase 3: {p3:?}");
    let p4 = phase(&s, "phase 4");
    assert!(p4.mu_mean > 0.9, "phase 4: {p4:?}");
    assert!(
        p4.assist_torque_mean_abs > p4.driver_torque_mean_abs,
        "underload: {p4:?}"
    );
    // mu is the weighting of theta_d, sample by sample (the law, not the test, computes both).
    for x in trace.iter().step_by(997) {
        assert!((x.mu - dsas_control::weighting::mu(&w, x.theta_d)).abs() < 1e-12);
    }
    // The ERRATA values of (9).
    assert!((dsas_control::weighting::mu(&w, 0.97) - 0.951).abs() < 5e-4);
    assert!((dsas_control::weighting::mu(&w, 0.34) - 0.28).abs() < 5e-3);
}

/// Test 3: with DS = 0 the DSAS (mu = 1) prevents the lane change; with DS = 1 the driver crosses into
/// the left lane with mu mostly at its floor and u saturated. What does not reproduce: the car does not
/// settle on the new lane's centre (it hunts between about 1.9 m and 2.6 m, see README).
#[test]
fn test3_lane_change_prevented_then_achieved() {
    let (s, trace, _) = run(ScenarioKind::LaneChange, &Options::default());
    let before = phase(&s, "lane keeping");
    assert!(before.max_abs.offset < 0.1, "{before:?}");
    let d = phase(&s, "distracted");
    assert!(d.mu_min > 0.99, "DS = 0 gives full assistance: {d:?}");
    assert!(d.max_abs.offset < 0.3, "prevented: {d:?}");
    let a = phase(&s, "attentive");
    assert!(a.mu_median < 0.26 && a.saturated_fraction > 0.9, "{a:?}");
    let reached = trace
        .iter()
        .filter(|x| (65.0..75.0).contains(&x.t))
        .map(|x| x.offset)
        .fold(f64::MIN, f64::max);
    assert!(
        reached > 2.3,
        "the car crosses into the left lane: max offset {reached}"
    );
    let end = phase(&s, "new lane");
    assert!(
        end.offset_end_m > 1.75 && end.max_abs.offset < 3.5,
        "{end:?}"
    );
}

/// Test 1 honestly: the gain set is guaranteed for about 185 N, not 1200 N. At the guaranteed bound (and
/// with the driver model the synthesis assumed) the state stays in the invariant ellipsoid and
/// |y_l| <= sqrt(gamma); under the paper's 1200 N gust it leaves the ellipsoid, yet (24) still holds.
#[test]
fn test1_wind_gust_what_holds() {
    let g = default_gain_set();
    assert!(g.wind_bound_n < 200.0 && g.wind_capacity_n < 1200.0);
    let (s, _, _) = run(ScenarioKind::WindGust, &Options::default());
    assert!(s.left_invariant_set && s.first_exit_from_invariant_set_s.unwrap() >= 70.0);
    assert!(s.constraints_respected, "{:?}", s.max_abs);
    assert!(s.max_abs.y_l < 0.5, "{:?}", s.max_abs);
    assert!(
        s.max_abs.y_l > g.output_bound,
        "beyond the bound the guarantee does not hold"
    );
    let within = Options {
        wind_n: Some(g.wind_bound_n),
        linear_driver: true,
        ..Default::default()
    };
    let (s, _, _) = run(ScenarioKind::WindGust, &within);
    assert!(!s.left_invariant_set, "max x'Px = {}", s.max_lyapunov);
    assert!(
        s.max_abs.y_l <= g.output_bound,
        "{} > {}",
        s.max_abs.y_l,
        g.output_bound
    );
}

#[test]
fn runs_are_deterministic() {
    let opts = Options {
        duration_s: Some(8.0),
        ..Default::default()
    };
    let (_, a, _) = run(ScenarioKind::AssistanceLevels, &opts);
    let (_, b, _) = run(ScenarioKind::AssistanceLevels, &opts);
    assert_eq!(a.len(), 8000);
    assert!(a == b, "same inputs, same trace, bit for bit");
}

fn road(name: &str) -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join(ROADS).join(name);
    p.exists().then_some(p)
}

/// Lane keeping on the esmini road, from the OpenDRIVE file and from its CSV sampling: same geometry, same
/// outcome, and (24) holds with an ordinary driver at the default 1 m/s^2 speed profile.
#[test]
fn lane_keeping_on_the_esmini_road() {
    let (Some(xodr), Some(csv)) = (road("esmini_curves.xodr"), road("esmini_curves_centre.csv"))
    else {
        eprintln!("skipped: shared road data not found");
        return;
    };
    let rx = dsas_client::sim::Road::from_file(&xodr).unwrap();
    let rc = dsas_client::sim::Road::from_file(&csv).unwrap();
    assert!((rx.length() - rc.length()).abs() < 1.0);
    let (mut h1, mut h2) = (0, 0);
    for k in 0..=1100 {
        let s = k as f64;
        let (a, b) = (rx.point(s, &mut h1), rc.point(s, &mut h2));
        assert!((a.x - b.x).hypot(a.y - b.y) < 0.02, "s = {s}");
    }
    let mut results = Vec::new();
    for file in [xodr, csv] {
        let opts = Options {
            road_file: Some(file),
            ..Default::default()
        };
        let (s, _, _) = run(ScenarioKind::LaneKeeping, &opts);
        assert!(s.constraints_respected, "{}: {:?}", s.road, s.max_abs);
        assert_eq!(s.law_fault_steps, 0);
        results.push(s.max_abs.y_front);
    }
    assert!((results[0] - results[1]).abs() < 0.05, "{results:?}");
}

fn dsas() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_dsas"))
}

#[test]
fn cli_run_writes_trace_summary_and_plots() {
    let dir = tempfile::tempdir().unwrap();
    let gs = dir.path().join("gs.json");
    std::fs::write(&gs, serde_json::to_vec(default_gain_set()).unwrap()).unwrap();
    let out = dir.path().join("out");
    let o = dsas()
        .args([
            "run",
            "wind-gust",
            "--local",
            "--duration",
            "3",
            "--quiet",
            "--json",
        ])
        .arg("--gain-set")
        .arg(&gs)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    if stderr.contains("TrueType font") {
        eprintln!("skipped the plots: {stderr}");
        return;
    }
    assert!(o.status.success(), "{stderr}");
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(summary["scenario"], "wind-gust");
    assert_eq!(summary["dt_s"], 0.001);
    assert_eq!(summary["steps"], 3000);
    for f in [
        "trace.csv",
        "summary.json",
        "torques.png",
        "torques.svg",
        "activity.png",
        "constraints.svg",
        "context.png",
    ] {
        assert!(out.join("wind-gust").join(f).exists(), "{f}");
    }
    let csv = std::fs::read_to_string(out.join("wind-gust/trace.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3001);
    assert!(csv.starts_with("t,s,x,y,heading,offset,v_x,"));
}

#[test]
fn cli_refuses_what_it_cannot_do_with_a_clear_message() {
    let o = dsas()
        .args([
            "synth",
            "--server",
            "http://127.0.0.1:1",
            "--connect-timeout-ms",
            "500",
            "--synthesize-retry-ms",
            "0",
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot reach http://127.0.0.1:1"));
    let o = dsas()
        .args(["run", "lane-keeping", "--local", "--no-plots"])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&o.stderr).contains("--road"));
}
