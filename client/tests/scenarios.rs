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
use dsas_client::sim::{LaneChoice, LocalController, Road, RoadOptions, Sample};
use dsas_client::synth;
use dsas_control::{GainSet, Problem};

const ROADS: &str = "../../shared/data/roads";
const FIXTURE: &str = "tests/fixtures/default-gain-set.json";
const CURVE_FIXTURE: &str = "tests/fixtures/curve-gain-set.json";

/// The gain set of `problem`: the committed `fixture` when it is that problem's (same problem, same
/// algorithm version), else a synthesis cached in the temporary directory.
fn fixture_gain_set(problem: &Problem, fixture: &str) -> GainSet {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(fixture);
    match synth::load_gain_set(&path) {
        Ok(g)
            if g.problem == *problem && g.algorithm_version == dsas_control::ALGORITHM_VERSION =>
        {
            return g
        }
        Ok(_) => eprintln!("{fixture} is stale: synthesising"),
        Err(e) => eprintln!("{e}: synthesising"),
    }
    let dir = std::env::temp_dir().join("dsas-client-tests");
    let cached = synth::cache_path(&dir, problem);
    if let Ok(g) = synth::load_gain_set(&cached) {
        return g;
    }
    let g = synth::synthesize_with_id(problem).expect("the problem is feasible");
    synth::store(&dir, &g).expect("cache the gain set");
    g
}

fn default_gain_set() -> &'static GainSet {
    static G: OnceLock<GainSet> = OnceLock::new();
    G.get_or_init(|| fixture_gain_set(&Problem::default(), FIXTURE))
}

/// The lane-keeping scenario's gain set: the default problem with the curve design
/// (`scenario::LANE_KEEPING_DESIGN_LATERAL_ACCEL_MPS2`). Regenerate with
/// `dsas synth --local --lateral-accel-max 1.25 --json > client/tests/fixtures/curve-gain-set.json`.
fn curve_gain_set() -> &'static GainSet {
    static G: OnceLock<GainSet> = OnceLock::new();
    G.get_or_init(|| {
        fixture_gain_set(
            &scenario::scenario_problem(ScenarioKind::LaneKeeping),
            CURVE_FIXTURE,
        )
    })
}

/// The gain set the tests use passes the independent verification of the current `dsas-control`.
#[test]
fn the_gain_set_passes_the_independent_verification() {
    let g = default_gain_set();
    for g in [g, curve_gain_set()] {
        let v = dsas_control::verify::verify_gain_set(g).expect("a well-formed gain set");
        assert!(v.passed, "{:?}", v.failures);
        assert!((g.output_bound - g.gamma.sqrt()).abs() < 1e-12);
    }
}

fn gain_set_for(kind: ScenarioKind) -> GainSet {
    if kind == ScenarioKind::LaneKeeping {
        return curve_gain_set().clone();
    }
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
    use dsas_control::synthesis::{instance, Bounds};
    use dsas_control::theorem1::Objective;
    let g = default_gain_set();
    let p = scenario::scenario_problem(ScenarioKind::LaneChange);
    assert_ne!(p.driver.max_torque_nm, g.problem.driver.max_torque_nm);
    let a = instance(&g.problem, g.tau1, &Bounds::of(g), Objective::Gamma);
    let b = instance(&p, g.tau1, &Bounds::of(g), Objective::Gamma);
    assert_eq!(a.channels, b.channels);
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

/// Test 3, the targets of issue 10: with DS = 0 the DSAS (mu = 1) prevents the lane change (offset
/// < 0.5 m); with DS = 1 the driver reaches the new lane (offset >= 3.2 m by t = 75 s, within 0.25 m of
/// its centre from then on) with median mu <= 0.3 while steering, and settles without a fight: at most
/// two sign changes of `T_d` after t = 72 s. The lane camera associates the lane the car is in
/// (`sim::vehicle::EgoLane`), so past the marking the DSAS keeps the new lane.
#[test]
fn test3_lane_change_prevented_then_achieved() {
    let (s, trace, _) = run(ScenarioKind::LaneChange, &Options::default());
    let before = phase(&s, "lane keeping");
    assert!(before.max_abs.offset < 0.1, "{before:?}");
    let d = phase(&s, "distracted");
    assert!(d.mu_min > 0.99, "DS = 0 gives full assistance: {d:?}");
    assert!(d.max_abs.offset < 0.5, "prevented: {d:?}");
    let a = phase(&s, "attentive");
    assert!(a.mu_median <= 0.3, "{a:?}");
    let at_75 = trace.iter().find(|x| x.t >= 75.0).expect("t = 75 s").offset;
    let after: Vec<f64> = trace
        .iter()
        .filter(|x| x.t >= 75.0)
        .map(|x| x.offset)
        .collect();
    let worst = after
        .iter()
        .map(|o| (o - dsas_client::scenario::LANE_WIDTH_M).abs())
        .fold(0.0, f64::max);
    let torques: Vec<f64> = trace
        .iter()
        .filter(|x| x.t > 72.0 && x.driver_torque != 0.0)
        .map(|x| x.driver_torque)
        .collect();
    let sign_changes = torques.windows(2).filter(|w| w[0] * w[1] < 0.0).count();
    eprintln!(
        "test 3: offset {at_75:.3} m at 75 s, at most {worst:.3} m from the new centre after, \
         median mu {:.3} while steering, {sign_changes} sign changes of T_d after 72 s",
        a.mu_median
    );
    assert!(at_75 >= 3.2, "offset {at_75} m at t = 75 s");
    assert!(
        worst <= 0.25,
        "{worst} m from the new lane's centre after 75 s"
    );
    assert!(
        sign_changes <= 2,
        "{sign_changes} sign changes of T_d after 72 s"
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

/// Lane keeping on the esmini road, from the OpenDRIVE file's reference line and from its CSV sampling:
/// same geometry, same outcome, and (24) holds with an ordinary driver at the default 1 m/s^2 speed
/// profile. The default line of the xodr (the centre of lane -1, 1.535 m right of the reference line)
/// drives too.
#[test]
fn lane_keeping_on_the_esmini_road() {
    let (Some(xodr), Some(csv)) = (road("esmini_curves.xodr"), road("esmini_curves_centre.csv"))
    else {
        eprintln!("skipped: shared road data not found");
        return;
    };
    let reference = RoadOptions {
        lane: LaneChoice::Reference,
        road_id: None,
    };
    let rx = Road::from_file_with(&xodr, &reference).unwrap();
    let rc = Road::from_file(&csv).unwrap();
    assert!((rx.length() - rc.length()).abs() < 1.0);
    let (mut h1, mut h2) = (0, 0);
    for k in 0..=1100 {
        let s = k as f64;
        let (a, b) = (rx.point(s, &mut h1), rc.point(s, &mut h2));
        assert!((a.x - b.x).hypot(a.y - b.y) < 0.02, "s = {s}");
    }
    let mut results = Vec::new();
    for (file, road_options) in [(&xodr, reference), (&csv, RoadOptions::default())] {
        let opts = Options {
            road_file: Some(file.clone()),
            road_options,
            ..Default::default()
        };
        let (s, _, _) = run(ScenarioKind::LaneKeeping, &opts);
        assert!(s.constraints_respected, "{}: {:?}", s.road, s.max_abs);
        assert_eq!(s.law_fault_steps, 0);
        results.push(s.max_abs.y_front);
    }
    assert!((results[0] - results[1]).abs() < 0.05, "{results:?}");
    let opts = Options {
        road_file: Some(xodr),
        ..Default::default()
    };
    let (s, _, _) = run(ScenarioKind::LaneKeeping, &opts);
    assert!(s.road.contains("lane -1"), "{}", s.road);
    assert!(s.constraints_respected, "{}: {:?}", s.road, s.max_abs);
    assert_eq!(s.law_fault_steps, 0);
}

/// The OpenDRIVE test roads (client/tests/roads/, written by tools/make_test_roads.py: every geometry
/// kind, lanes and a lane offset) load and drive hands off on their default lane: the whole road, no
/// law fault, every signal finite. How far the car strays on curves is the law's business (the curvature
/// feedforward), not the loader's: not asserted here.
#[test]
fn lane_keeping_drives_the_opendrive_test_roads() {
    for file in [
        "circle_r300.xodr",
        "curve_r100_clothoids.xodr",
        "param_poly3.xodr",
        "poly3.xodr",
        "lanes_offset.xodr",
    ] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/roads")
            .join(file);
        let opts = Options {
            road_file: Some(path),
            engagement: Some(0.0),
            ..Default::default()
        };
        let (s, trace, _) = run(ScenarioKind::LaneKeeping, &opts);
        assert!(s.road.contains("lane -1"), "{}", s.road);
        assert_eq!(s.law_fault_steps, 0, "{file}");
        assert!(trace.iter().all(|x| x.y_l.is_finite()), "{file}");
        let last = trace.last().unwrap();
        assert!(
            last.s > s.road_length_m - 40.0,
            "{file}: stopped at {}",
            last.s
        );
    }
}

/// The curved roads of the issue-10 targets: the two OpenDRIVE test roads and the esmini road.
fn curved_roads() -> Vec<PathBuf> {
    let tests = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/roads");
    let mut v = vec![
        tests.join("circle_r300.xodr"),
        tests.join("curve_r100_clothoids.xodr"),
    ];
    v.extend(road("esmini_curves.xodr"));
    v
}

/// Hands off (`--engagement 0`) at the default 1 m/s^2 profile, the car keeps its lane on curved roads:
/// (24) everywhere and max `|y_l|` <= 0.3 m (the law's curvature feedforward and the feedback around the
/// cornering equilibrium, (8c)).
#[test]
fn hands_off_the_car_keeps_its_lane_in_curves() {
    for path in curved_roads() {
        let opts = Options {
            road_file: Some(path.clone()),
            engagement: Some(0.0),
            ..Default::default()
        };
        let (s, _, _) = run(ScenarioKind::LaneKeeping, &opts);
        let name = path.file_name().unwrap().to_string_lossy();
        eprintln!(
            "{name}: hands off, max |y_l| {:.3} m, max |y_front| {:.3} m, cornering {:?}",
            s.max_abs.y_l, s.max_abs.y_front, s.cornering
        );
        assert_eq!(s.law_fault_steps, 0, "{name}");
        assert!(s.constraints_respected, "{name}: {:?}", s.max_abs);
        assert!(s.max_abs.y_l <= 0.3, "{name}: {:?}", s.max_abs);
        assert!(s.cornering.is_some(), "{name} has constant-radius sections");
    }
}

/// An ordinary driver on the curved roads and the Satory track: (24) respected; on the constant-radius
/// sections the driver's mean `|T_d|` is at most half of what the same driver needs alone, and the
/// assistance does not oppose the driver (same sign, or `|T_c|` < 0.5 N m) in at least 95 % of samples.
#[test]
fn an_ordinary_driver_is_helped_not_opposed_in_curves() {
    let mut roads = curved_roads();
    roads.extend(road("satory_livic_right_lane_centre.csv"));
    for path in roads {
        let opts = Options {
            road_file: Some(path.clone()),
            ..Default::default()
        };
        let (s, _, _) = run(ScenarioKind::LaneKeeping, &opts);
        let name = path.file_name().unwrap().to_string_lossy();
        let c = s.cornering.clone().expect("constant-radius sections");
        eprintln!(
            "{name}: driver, max |y_l| {:.3} m, cornering {c:?}",
            s.max_abs.y_l
        );
        assert_eq!(s.law_fault_steps, 0, "{name}");
        assert!(s.constraints_respected, "{name}: {:?}", s.max_abs);
        let alone = c
            .unassisted_driver_torque_mean_abs
            .expect("the baseline ran");
        assert!(
            c.driver_torque_mean_abs <= 0.5 * alone,
            "{name}: |T_d| {} with assistance, {alone} alone",
            c.driver_torque_mean_abs
        );
        assert!(c.assist_agrees_fraction >= 0.95, "{name}: {c:?}");
    }
}

/// A controller that sends no curvature at all (the field absent: a straight road by definition), as a
/// client of the paper's law would.
struct WithoutCurvature(LocalController);

impl dsas_client::sim::Controller for WithoutCurvature {
    fn describe(&self) -> String {
        "local, no curvature".into()
    }

    fn step(
        &mut self,
        seq: u64,
        t: f64,
        input: &dsas_control::LawInput,
    ) -> Result<dsas_control::LawOutput, dsas_client::sim::controller::Unavailable> {
        let mut i = *input;
        assert_eq!(i.curvature, 0.0, "a straight road measures no curvature");
        i.curvature = f64::NAN; // never read: the sample below carries no curvature
        let mut sample = dsas_control::safety::Sample::from(&i);
        sample.curvature = None;
        self.0.step_sample(seq, t, &sample)
    }
}

/// On a straight road the curvature path changes nothing: with the curve gain set (a feedforward budget),
/// a run whose controller receives the measured curvature (0) and one whose controller receives none
/// give the same trace bit for bit.
#[test]
fn on_straight_roads_the_curvature_path_changes_nothing() {
    let g = curve_gain_set();
    assert!(g.feedforward_budget_nm > 0.0);
    // Test 1's road is straight (Test 2's has arcs).
    let scn = scenario::build(ScenarioKind::WindGust, &Options::default()).unwrap();
    let a = run_scenario(&scn, g, &mut LocalController::new(g), None, true).unwrap();
    let b = run_scenario(
        &scn,
        g,
        &mut WithoutCurvature(LocalController::new(g)),
        None,
        true,
    )
    .unwrap();
    assert!(a.trace.len() > 50_000);
    assert!(a
        .trace
        .iter()
        .all(|x| x.curvature == 0.0 && x.feedforward == 0.0));
    assert!(a.trace == b.trace, "same trace, bit for bit");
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

/// `dsas key` prints the routing key and the gain-set id, one a line; a reader that closes the pipe
/// after the key (`| head -1`) is not an error (it panicked on the second line when the reader won the
/// race: replicas.sh failed once).
#[test]
fn dsas_key_prints_key_and_id_and_tolerates_a_closed_pipe() {
    let o = dsas().arg("key").output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let default_id = dsas_proto::gain_set_id(&dsas_control::Problem::default()).to_hex();
    assert_eq!(lines, [default_id.as_str(), default_id.as_str()]);
    // Standard output a pipe whose reader is gone before the child starts: every write fails (EPIPE).
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = dsas()
        .arg("key")
        .stdout(writer)
        .stderr(std::process::Stdio::piped())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{:?}: {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Campaign options for the tests: `runs` runs of `duration` s in process, the gain set from a cache
/// seeded with `g`.
fn campaign_options(
    dir: &Path,
    g: &GainSet,
    runs: u64,
    space: dsas_client::campaign::Space,
) -> dsas_client::campaign::CampaignOptions {
    let cache = dir.join("cache");
    synth::store(&cache, g).expect("seed the cache");
    dsas_client::campaign::CampaignOptions {
        runs,
        seed: 11,
        space,
        roads_dir: None,
        road_options: RoadOptions::default(),
        problem: None,
        source: dsas_client::campaign::CampaignSource::Local { cache },
        out: dir.join("a"),
        plots: false,
        quiet: true,
    }
}

#[test]
fn a_campaign_is_deterministic_replayable_and_keeps_the_certificate_inside_its_envelope() {
    use dsas_client::campaign::{self, Space};
    let dir = tempfile::tempdir().unwrap();
    let space = Space {
        duration_s: 4.0,
        wind_onset_s: [0.5, 1.0],
        wind_length_s: [1.0, 3.0],
        ..Space::default()
    };
    let mut o = campaign_options(dir.path(), default_gain_set(), 24, space);
    o.plots = true;
    let s = campaign::run_campaign(&o).unwrap();
    assert_eq!(s.runs, 24);
    assert_eq!(s.steps_total, 24 * 4000);
    for f in [
        "runs.csv",
        "summary.json",
        "max-y_l-vs-bound.png",
        "time-outside-E(P).svg",
    ] {
        assert!(dir.path().join("a").join(f).is_file(), "{f}");
    }
    // The certificate inside the envelope: some runs are in it, none left E(P), and |y_l| stayed under
    // sqrt(gamma); some of the others (wind up to 16 times the bound) did leave it.
    let e = &s.envelope;
    assert!(e.runs >= 3, "{e:?}");
    assert!(e.certificate_holds && e.violations.is_empty(), "{e:?}");
    assert!(
        e.max_lyapunov <= 1.0 && e.max_abs_y_l <= e.output_bound_m,
        "{e:?}"
    );
    assert!(s.left_invariant_set_runs > 0, "{s:?}");
    assert!(campaign::violations(&s).is_ok());
    let rows = std::fs::read_to_string(dir.path().join("a/runs.csv")).unwrap();
    assert_eq!(rows.lines().count(), 25);

    // Run i does not depend on --runs: a longer campaign of the same seed starts with the same rows.
    o.runs = 30;
    o.plots = false;
    o.out = dir.path().join("b");
    campaign::run_campaign(&o).unwrap();
    let more = std::fs::read_to_string(dir.path().join("b/runs.csv")).unwrap();
    assert_eq!(more.lines().count(), 31);
    assert!(more.starts_with(&rows));

    // A replay of a run (one in the envelope, one that left E(P)) gives the campaign's figures, now
    // with the whole trace.
    let mut r = csv::Reader::from_reader(rows.as_bytes());
    let header = r.headers().unwrap().clone();
    let col = |n: &str| header.iter().position(|c| c == n).expect(n);
    let recs: Vec<csv::StringRecord> = r.records().map(Result::unwrap).collect();
    let pick = |f: &dyn Fn(&csv::StringRecord) -> bool| recs.iter().find(|x| f(x)).expect("a run");
    let inside = pick(&|x| &x[col("in_envelope")] == "true");
    let left = pick(&|x| &x[col("left_invariant_set")] == "true");
    for rec in [inside, left] {
        let run: u64 = rec[col("run")].parse().unwrap();
        o.out = dir.path().join(format!("replay-{run}"));
        let res = campaign::replay(&o, run).unwrap();
        assert_eq!(res.trace.len(), 4000);
        let y_l: f64 = rec[col("max_abs_y_l")].parse().unwrap();
        assert_eq!(res.summary.max_abs.y_l, y_l, "run {run}");
        assert_eq!(
            res.summary.left_invariant_set.to_string(),
            &rec[col("left_invariant_set")]
        );
        assert!(o.out.join(format!("run-{run:06}/trace.csv")).is_file());
    }
}

#[test]
fn a_campaign_drives_road_files_with_the_curve_design() {
    use dsas_client::campaign::{self, Space};
    let dir = tempfile::tempdir().unwrap();
    let roads = dir.path().join("roads");
    std::fs::create_dir_all(&roads).unwrap();
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/roads/circle_r300.xodr"),
        roads.join("circle_r300.xodr"),
    )
    .unwrap();
    let space = Space {
        duration_s: 3.0,
        road_share: 1.0,
        ..Space::default()
    };
    let mut o = campaign_options(dir.path(), curve_gain_set(), 4, space);
    o.roads_dir = Some(roads.clone());
    let s = campaign::run_campaign(&o).unwrap();
    assert_eq!(
        s.gain_set_id,
        curve_gain_set().id,
        "the lane-keeping problem"
    );
    assert_eq!(s.roads.len(), 1);
    assert_eq!(s.envelope.runs, 0, "a curved road is outside the envelope");
    let rows = std::fs::read_to_string(dir.path().join("a/runs.csv")).unwrap();
    assert_eq!(rows.lines().count(), 5);
    assert!(
        rows.lines().skip(1).all(|l| !l.contains("straight")),
        "{rows}"
    );
    // An empty road directory is refused by name.
    let empty = dir.path().join("none");
    std::fs::create_dir_all(&empty).unwrap();
    o.roads_dir = Some(empty);
    let e = campaign::run_campaign(&o).unwrap_err().to_string();
    assert!(e.contains("--roads") && e.contains("no .xodr"), "{e}");
}
