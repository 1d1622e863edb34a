//! The Rust synthesis against the independent cvxpy + Clarabel implementation (`tools/theorem1_cvxpy.py`):
//! gamma within the default solver tolerance of the full problem's optimum (the reference solved tight),
//! and the same wind capacity (relative 1e-4), on the default design, a curve design (the budget split,
//! the shrunk constraints, the jerk and speed-change channels) and two others.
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

fn reference(args: &[&str], problem: &Problem) -> serde_json::Value {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("problem.json");
    std::fs::write(&file, serde_json::to_string(problem).unwrap()).unwrap();
    let out = Command::new(python())
        .arg(root().join("tools/theorem1_cvxpy.py"))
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

/// Clarabel settings of the tight reference solve: the optimum of the full problem to about 1e-8.
const TIGHT: [&str; 6] = [
    "--solver-opt",
    "tol_feas=1e-10",
    "--solver-opt",
    "tol_gap_rel=1e-10",
    "--solver-opt",
    "tol_gap_abs=1e-10",
];
/// How far above the optimum a gamma of Clarabel at its default tolerances may stop (relative). Measured
/// on the heavier design: Rust 8.0121e-3, cvxpy at the defaults 8.0111e-3, cvxpy tight 8.0055e-3 (Rust
/// +8.2e-4, cvxpy +7.1e-4): the two default-tolerance solves differ by 1.2e-4 on this machine although
/// both stop within 1e-3 of the optimum.
const DEFAULT_TOLERANCE_GAP: f64 = 2e-3;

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
    let gamma_py = r["gamma"].as_f64().unwrap();
    let tight: Vec<&str> = args.iter().copied().chain(TIGHT).collect();
    let t = reference(&tight, &problem);
    assert_eq!(t["verified"], true, "{name}: the tight reference: {t}");
    let gamma_opt = t["gamma"].as_f64().unwrap();
    let rel = (g.gamma - gamma_py).abs() / gamma_py;
    let above = (g.gamma - gamma_opt) / gamma_opt;
    println!(
        "{name}: tau_1 {tau}, wind {wind} N: gamma rust {:.7e}, cvxpy {gamma_py:.7e} (rel {rel:.2e}), \
         cvxpy tight {gamma_opt:.7e} (rust above it by {above:.2e})",
        g.gamma
    );
    // Rust's gamma is verified feasible, so not below the optimum (beyond the tight solve's own
    // tolerance), and it stops no further above it than Clarabel's default tolerances allow.
    assert!(
        (-1e-6..=DEFAULT_TOLERANCE_GAP).contains(&above),
        "{name}: gamma {:.7e} vs the optimum {gamma_opt:.7e}: {above:.2e}",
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
        ],
        &problem,
    );
    let cap_py = c["windCapacityN"].as_f64().unwrap();
    let cap_rs = g
        .solver
        .trials
        .iter()
        .find(|t| t.tau_1 == g.tau1)
        .unwrap()
        .wind_capacity_n;
    let rel = (cap_rs - cap_py).abs() / cap_py;
    println!("{name}: capacity rust {cap_rs:.4} N cvxpy {cap_py:.4} N rel {rel:.2e}");
    assert!(rel <= 1e-4, "{name}: wind capacity differs by {rel:.2e}");
}

#[test]
fn default_design_matches_cvxpy() {
    compare("default", Problem::default());
}

/// The curve design's certificate, synthesised here, passes the cvxpy script's own verification (its
/// own model built from the physical equations, the equilibrium solved numerically, its own channel
/// bases, every LMI of the full problem re-assembled at every vertex of the speed triangle), and a
/// certificate spoiled on purpose (`X` doubled) does not. This is the independent check of the curve
/// certificate while the two solvers' optima disagree (below).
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
        let out = Command::new(python())
            .arg(root().join("tools/theorem1_cvxpy.py"))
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
/// Ignored: the two formulations disagree (measured 2026-12-16 at tau_1 = 0.5: wind capacity Rust
/// 75.234 N, cvxpy 74.927 N (AlmostSolved); gamma at 35.74 N and 0.0467 m/s^3 Rust 1.9402e-2, cvxpy
/// 1.9884e-2, cvxpy tight 1.9870e-2). The Rust certificate passes the script's verification
/// (`the_curve_certificate_passes_the_independent_verification`), so the script's solver stops short of
/// the optimum of its full problem on this design (AlmostSolved); not resolved. Run it with `--ignored`.
/// Measured 2026-12-24: the Rust point satisfies every constraint of the script's gamma problem as cvxpy
/// itself evaluates them (`Constraint::violation()` 0 for all, the objective there 1.9402e-2), yet
/// Clarabel through cvxpy reports `Solved` at 1.9884e-2; with the objective scaled by 100 it stops at
/// 1.9420e-2, by 1e4 at 1.9386e-2 with a point that fails the script's verification (-1.4e-5), and
/// feasibility problems at gamma <= 0.99, 0.999, 0.9999 of Rust's come back `AlmostSolved` or `Solved`
/// alike: the full, unreduced problem is solved unreliably on this instance, so it cannot confirm the
/// optimum to 1e-4 either way. Tried later that day (gamma problem at the Rust bounds): Clarabel with
/// `equilibrate_enable=false` 1.9931e-2, `equilibrate_max_iter=100` 1.9881e-2, `presolve_enable=false`
/// 1.9884e-2, `static_regularization_constant=1e-10` NumericalError; SCS at eps 1e-9 (200 000
/// iterations, 301 s) `optimal_inaccurate` at 9.1e-5, failing the script's verification. The conic data
/// cvxpy hands Clarabel: 15 374 x 257, |A| in [0.29, 2 477], column norms up to 2.7e4.
#[test]
#[ignore = "the cvxpy solve stops 2.4 % above a certificate its own verification accepts: open, see the doc comment"]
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
