//! The Rust synthesis against the independent cvxpy + Clarabel implementation (`tools/theorem1_cvxpy.py`):
//! the same gamma (relative 1e-4) and the same wind capacity on the default design and two others.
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
    let r = reference(&["gamma", "--tau1", &tau, "--wind", &wind], &problem);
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

    let c = reference(&["capacity", "--tau1", &tau], &problem);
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

#[test]
fn heavier_vehicle_at_a_set_wind_bound_matches_cvxpy() {
    let mut p = Problem::default();
    p.vehicle.mass_kg = 1800.0;
    p.vehicle.yaw_inertia_kg_m2 = 2900.0;
    p.design.tau_1_candidates = vec![0.5];
    p.design.wind_bound_n = Some(150.0);
    compare("heavier", p);
}

#[test]
fn lighter_vehicle_longer_look_ahead_larger_torque_bound_match_cvxpy() {
    let mut p = Problem::default();
    p.vehicle.mass_kg = 1200.0;
    p.vehicle.look_ahead_m = 8.0;
    p.design.u_max_nm = 20.0;
    p.design.tau_1_candidates = vec![0.6];
    compare("lighter", p);
}
