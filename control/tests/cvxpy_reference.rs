//! The Rust synthesis against the independent cvxpy implementation (`tools/theorem1_cvxpy.py`), on the
//! default design, a curve design (the budget split, the shrunk constraints, the jerk and speed-change
//! channels) and two others:
//! - the script's problem solved by Clarabel at its defaults (the solver Rust uses) gives a certificate
//!   the script's own verification accepts;
//! - the same problem solved by SDPA brackets the optimum: its verified primal value from above, its dual
//!   value from below. Rust's verified gamma is not below SDPA's dual value and at most
//!   `DEFAULT_TOLERANCE_GAP` above it;
//! - the wind capacity equals SDPA's (relative 1e-4) and does not exceed SDPA's dual bound.
//!
//! Needs the Python environment that `make deps` creates (`.venv` at the workspace root, or `DSAS_PYTHON`).

use std::path::PathBuf;
use std::process::Command;

use dsas_control::{synthesize, Problem};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn python() -> PathBuf {
    let p = std::env::var_os("DSAS_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join(".venv/bin/python"));
    assert!(
        p.exists(),
        "{} not found: run `make deps` (it creates the cvxpy reference environment)",
        p.display()
    );
    p
}

/// The cvxpy script, to be given its arguments.
fn script() -> Command {
    let mut c = Command::new(python());
    c.arg(root().join("tools/theorem1_cvxpy.py"));
    c
}

fn reference(args: &[&str], problem: &Problem) -> serde_json::Value {
    reference_of_file(args, &serde_json::to_string(problem).unwrap())
}

/// The script's JSON answer to `args` with a problem file holding `problem_json`.
fn reference_of_file(args: &[&str], problem_json: &str) -> serde_json::Value {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("problem.json");
    std::fs::write(&file, problem_json).unwrap();
    let out = script()
        .args(args)
        .arg("--problem")
        .arg(&file)
        .output()
        .expect("run the cvxpy reference");
    assert!(
        out.status.success(),
        "reference failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("reference prints one JSON object")
}

/// SDPA settings of the optimum reference: its two stopping tolerances (relative duality gap, feasibility)
/// at 1e-8 instead of 1e-7. Measured brackets (dual to primal value): default design 3.2e-6, curves
/// 4.1e-5, heavier 1.2e-4, lighter 1.0e-5.
const SDPA: [&str; 6] = [
    "--solver",
    "sdpa",
    "--solver-opt",
    "epsilonStar=1e-8",
    "--solver-opt",
    "epsilonDash=1e-8",
];
/// The widest SDPA bracket accepted (relative): a wider one does not locate the optimum.
const BRACKET: f64 = 5e-4;
/// How far above the optimum (SDPA's dual value) a gamma of Clarabel at its default tolerances may stop
/// (relative). Measured 2026-12-24 against SDPA: Rust +1.3e-4 (default design), +1.4e-4 (curves),
/// +1.24e-3 (heavier), +3.6e-4 (lighter). Clarabel stops above the optimum on these problems with a dual
/// value equal to its primal one, which SDPA's verified primal points undercut on every design; so a
/// Clarabel solve tightened (1e-10 tolerances) is no reference of the optimum: on the heavier design it
/// gave 8.0055e-3, SDPA 8.0031e-3 verified.
const DEFAULT_TOLERANCE_GAP: f64 = 2e-3;
/// Relative slack below SDPA's dual value (above it for a capacity). An empirical margin, not a rigorous
/// bound: weak duality bounds the optimum by the dual value only to about the dual residual (1e-8 to
/// 1.5e-7 absolute as SDPA measures it) times the size of the primal point, and the dual point's cone
/// membership is SDPA's own claim. What makes the comparison meaningful is that every verified point lies
/// above the dual value and SDPA's own primal point within `BRACKET` of it.
const DUAL_SLACK: f64 = 1e-6;
/// The margin every SDPA point must keep on every LMI, as a share of the problem's `eps`. The verification
/// accepts `eps / 2`, but the dual value bounds the problem with margin `eps`: a point at `eps / 2` could
/// lie below that problem's optimum. SDPA's points keep 0.9999 `eps` or more (measured).
const SDPA_MARGIN_SHARE: f64 = 0.99;
/// SDPA's phases whose dual value means something: a dual point it found feasible.
const SDPA_DUAL_FEASIBLE: [&str; 3] = ["pdOPT", "pdFEAS", "dFEAS"];

/// The SDPA result `r` of `what` is usable: verified, keeping its margins, with a feasible dual point.
fn check_sdpa(name: &str, what: &str, r: &serde_json::Value) {
    assert_eq!(r["verified"], true, "{name}: the SDPA {what}: {r}");
    let worst = r["verifyWorst"].as_f64().unwrap_or(f64::NAN);
    let eps = r["lmiMargin"].as_f64().unwrap_or(f64::NAN);
    assert!(
        worst >= SDPA_MARGIN_SHARE * eps,
        "{name}: the SDPA {what} keeps a margin of {worst:e} only: {r}"
    );
    let phase = r["solverStatus"].as_str().unwrap_or("");
    assert!(
        SDPA_DUAL_FEASIBLE.contains(&phase),
        "{name}: the SDPA {what} ended in phase {phase:?}: {r}"
    );
}

fn number(name: &str, r: &serde_json::Value, key: &str) -> f64 {
    r[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{name}: no number {key} in {r}"))
}

fn compare(name: &str, problem: Problem) {
    let g = synthesize(&problem).unwrap_or_else(|e| panic!("{name}: {e}"));
    let tau = format!("{}", g.tau1);
    let wind = format!("{}", g.wind_bound_n);
    let jerk = format!("{}", g.lateral_jerk_bound_mps3);
    let speed = format!("{}", g.speed_change_bound);
    let args = [
        "gamma",
        "--tau1",
        &tau,
        "--wind",
        &wind,
        "--jerk",
        &jerk,
        "--speed-change",
        &speed,
    ];
    let r = reference(&args, &problem);
    assert_eq!(
        r["verified"], true,
        "{name}: the reference's own check failed: {r}"
    );
    let gamma_clarabel = r["gamma"].as_f64().unwrap();
    let sdpa: Vec<&str> = args.iter().copied().chain(SDPA).collect();
    let t = reference(&sdpa, &problem);
    check_sdpa(name, "gamma", &t);
    let upper = number(name, &t, "gamma");
    let lower = number(name, &t, "gammaDualValue");
    let bracket = (upper - lower) / lower;
    println!(
        "{name}: tau_1 {tau}, wind {wind} N: gamma rust {:.7e}; cvxpy Clarabel {gamma_clarabel:.7e} \
         (rust {:+.2e}); cvxpy SDPA in [{lower:.7e}, {upper:.7e}] (bracket {bracket:.1e}, rust {:+.2e} \
         above its dual value)",
        g.gamma,
        (g.gamma - gamma_clarabel) / gamma_clarabel,
        (g.gamma - lower) / lower
    );
    assert!(
        (0.0..=BRACKET).contains(&bracket),
        "{name}: SDPA's bracket [{lower:.7e}, {upper:.7e}] does not locate the optimum"
    );
    // Both gammas are verified points (their margins about eps, as SDPA's), so neither should be below
    // the optimum, nor below SDPA's dual value (to `DUAL_SLACK`).
    for (who, gamma) in [("rust", g.gamma), ("cvxpy Clarabel", gamma_clarabel)] {
        assert!(
            gamma >= lower * (1.0 - DUAL_SLACK),
            "{name}: {who}'s verified gamma {gamma:.7e} is below SDPA's dual value {lower:.7e}"
        );
    }
    assert!(
        (g.gamma - lower) / lower <= DEFAULT_TOLERANCE_GAP,
        "{name}: gamma {:.7e} vs the optimum in [{lower:.7e}, {upper:.7e}]",
        g.gamma
    );

    // The wind capacity is taken with the explicitly set channels at their bounds, the unset ones at 0.
    let b = dsas_control::synthesis::explicit_bounds(&problem);
    let (jerk, speed) = (format!("{}", b.jerk_mps3), format!("{}", b.speed_change));
    let c = reference(
        &[
            "capacity",
            "--tau1",
            &tau,
            "--jerk",
            &jerk,
            "--speed-change",
            &speed,
            "--solver",
            "sdpa",
        ],
        &problem,
    );
    check_sdpa(name, "capacity", &c);
    let cap_py = number(name, &c, "windCapacityN");
    let cap_upper = number(name, &c, "capacityDualValue");
    let cap_rs = g
        .solver
        .trials
        .iter()
        .find(|t| t.tau_1 == g.tau1)
        .unwrap()
        .wind_capacity_n;
    let rel = (cap_rs - cap_py).abs() / cap_py;
    println!(
        "{name}: capacity rust {cap_rs:.6} N, cvxpy SDPA {cap_py:.6} N (rel {rel:.2e}), SDPA's dual \
         value {cap_upper:.6} N"
    );
    assert!(rel <= 1e-4, "{name}: wind capacity differs by {rel:.2e}");
    // Rust's capacity is verified (a feasible bound), so not above the maximum, nor SDPA's dual value.
    assert!(
        cap_rs <= cap_upper * (1.0 + DUAL_SLACK),
        "{name}: capacity {cap_rs} N is above SDPA's dual value {cap_upper} N"
    );
}

/// The script fills every key a problem file leaves out with the default of params.rs: read from `{}`, its
/// problem is `Problem::default()` (it was not: its `tau_1` candidates had stayed {0.25, 0.5, 1, 2}).
#[test]
fn the_script_reads_the_rust_defaults() {
    let read = reference_of_file(&["problem"], "{}");
    assert_eq!(read, serde_json::to_value(Problem::default()).unwrap());
}

#[test]
fn default_design_matches_cvxpy() {
    compare("default", Problem::default());
}

/// The curve design's certificate, synthesised here, passes the cvxpy script's own verification (its
/// own model built from the physical equations, the equilibrium solved numerically, its own channel
/// bases, every LMI of the full problem re-assembled at every vertex of the speed triangle), and a
/// certificate spoiled on purpose (`X` doubled) does not.
#[test]
fn the_curve_certificate_passes_the_independent_verification() {
    let mut p = Problem::default();
    p.design.lateral_accel_max_mps2 = 1.25;
    p.design.tau_1_candidates = vec![0.5];
    let g = synthesize(&p).unwrap_or_else(|e| panic!("curves: {e}"));
    assert!(g.lateral_jerk_bound_mps3 > 0.0 && g.speed_change_bound > 0.0);
    let dir = tempfile::tempdir().unwrap();
    let check = |g: &dsas_control::GainSet| {
        let file = dir.path().join("gain-set.json");
        std::fs::write(&file, serde_json::to_string(g).unwrap()).unwrap();
        let out = script()
            .args(["verify-gain-set", "--gain-set"])
            .arg(&file)
            .output()
            .expect("run the cvxpy reference");
        let v: serde_json::Value = serde_json::from_slice(&out.stdout)
            .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stderr)));
        assert_eq!(out.status.success(), v["verified"] == true, "{v}");
        v
    };
    let v = check(&g);
    println!("curves: the script's verification of the Rust certificate: {v}");
    assert_eq!(v["verified"], true, "{v}");
    let mut spoiled = g.clone();
    spoiled
        .certificate
        .x
        .data
        .iter_mut()
        .for_each(|x| *x *= 2.0);
    let v = check(&spoiled);
    assert_eq!(v["verified"], false, "a doubled X must fail: {v}");
}

/// The curve design: the budget split, the shrunk constraints, the jerk and speed-change channels.
/// Clarabel through cvxpy stops 2.5 % above the optimum on the script's full problem (1.9884e-2, status
/// `Solved`, its dual value equal to its primal one; tightened, 1.9870e-2), SDPA brackets it in
/// [1.93993e-2, 1.94001e-2] with a verified primal point, and Rust's 1.94021e-2 is 1.4e-4 above the
/// bracket's dual end (measured 2026-12-24). The capacity: Rust 75.234241 N, SDPA 75.234241 N (Clarabel
/// through cvxpy 74.927 N, `AlmostSolved`).
#[test]
fn curve_design_matches_cvxpy() {
    let mut p = Problem::default();
    p.design.lateral_accel_max_mps2 = 1.25;
    p.design.tau_1_candidates = vec![0.5];
    compare("curves", p);
}

#[test]
fn heavier_vehicle_at_a_set_wind_bound_matches_cvxpy() {
    let mut p = Problem::default();
    p.vehicle.mass_kg = 1800.0;
    p.vehicle.yaw_inertia_kg_m2 = 2900.0;
    p.design.tau_1_candidates = vec![0.5];
    p.design.wind_bound_n = Some(150.0);
    p.design.lateral_accel_max_mps2 = 0.0;
    compare("heavier", p);
}

#[test]
fn lighter_vehicle_longer_look_ahead_larger_torque_bound_match_cvxpy() {
    let mut p = Problem::default();
    p.vehicle.mass_kg = 1200.0;
    p.vehicle.look_ahead_m = 8.0;
    p.design.u_max_nm = 20.0;
    p.design.tau_1_candidates = vec![0.6];
    p.design.lateral_accel_max_mps2 = 0.0;
    compare("lighter", p);
}
