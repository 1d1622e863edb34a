//! The Rust synthesis against the independent cvxpy + Clarabel implementation (`tools/theorem1_cvxpy.py`):
//! the same gamma (relative 1e-4) and the same wind capacity on the default design, a curve design (the
//! budget split, the shrunk constraints, the jerk and speed-change channels) and two others.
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

fn compare(name: &str, problem: Problem) {
    let g = synthesize(&problem).unwrap_or_else(|e| panic!("{name}: {e}"));
    let tau = format!("{}", g.tau1);
    let wind = format!("{}", g.wind_bound_n);
    let jerk = format!("{}", g.lateral_jerk_bound_mps3);
    let speed = format!("{}", g.speed_change_bound);
    let r = reference(
        &[
            "gamma",
            "--tau1",
            &tau,
            "--wind",
            &wind,
            "--jerk",
            &jerk,
            "--speed-change",
            &speed,
        ],
        &problem,
    );
    assert_eq!(
        r["verified"], true,
        "{name}: the reference's own check failed: {r}"
    );
    let gamma_py = r["gamma"].as_f64().unwrap();
    let rel = (g.gamma - gamma_py).abs() / gamma_py;
    println!(
        "{name}: tau_1 {tau}, wind {wind} N: gamma rust {:.7e} cvxpy {gamma_py:.7e} rel {rel:.2e}",
        g.gamma
    );
    assert!(rel <= 1e-4, "{name}: gamma differs by {rel:.2e}");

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

/// The curve design: the budget split, the shrunk constraints, the jerk and speed-change channels.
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
