//! Gain sets on the client side: local synthesis (with the content-addressed id the server would give),
//! loading, a small on-disk cache keyed by that id, and the human summary of `dsas synth`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use dsas_control::params::DriverParams;
use dsas_control::retarget::same_theorem;
use dsas_control::{GainSet, Problem};

use crate::error::ClientError;

/// The id the server gives `problem`'s gain set ([`dsas_proto::gain_set_id`]), in hex.
pub fn gain_set_id(problem: &Problem) -> String {
    dsas_proto::gain_set_id(problem).to_hex()
}

/// `dsas_control::synthesize` with the id set.
pub fn synthesize_with_id(problem: &Problem) -> Result<GainSet, ClientError> {
    let mut g = dsas_control::synthesize(problem)?;
    g.id = gain_set_id(problem);
    Ok(g)
}

/// Read a JSON file of `T` (camelCase keys, missing fields take their defaults); `what` names it in
/// errors.
pub fn read_json<T: serde::de::DeserializeOwned>(
    path: &Path,
    what: &'static str,
) -> Result<T, ClientError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| ClientError::io("read", path, e).context(what))?;
    serde_json::from_str(&text).map_err(|e| ClientError::input(what, path, e))
}

/// Load a gain set (the JSON of `dsas synth --json`); its id is recomputed from its problem.
pub fn load_gain_set(path: &Path) -> Result<GainSet, ClientError> {
    let mut g: GainSet = read_json(path, "gain set")?;
    if g.gains.rows != 8 || g.gains.cols != 6 || g.lyapunov_p.rows != 6 {
        return Err(ClientError::input(
            "gain set",
            path,
            "expected 8 x 6 gains and a 6 x 6 P",
        ));
    }
    let id = gain_set_id(&g.problem);
    if !g.id.is_empty() && g.id != id {
        return Err(ClientError::Verification(format!(
            "gain set {}: id {} does not match its problem (expected {id})",
            path.display(),
            g.id
        )));
    }
    g.id = id;
    Ok(g)
}

/// The same gain set with another driver-activity normalisation (`T_d,max`, `sigma_1..3` of (11)), with
/// the new problem's id: exactly what a synthesis of that problem returns, without the solve (see
/// `dsas_control::retarget`). Any other difference is refused.
pub fn retarget_activity(g: &GainSet, driver: &DriverParams) -> Result<GainSet, ClientError> {
    let mut out = dsas_control::retarget::with_activity(g, driver)?;
    out.id = gain_set_id(&out.problem);
    Ok(out)
}

/// The gain set `g` for `problem`, which has the same Theorem 1 data ([`same_theorem`]: they differ
/// at most in law-only parameters, the activity normalisation, the weighting or the drag), with
/// `problem`'s id.
fn retarget(g: &GainSet, problem: &Problem) -> Result<GainSet, ClientError> {
    let mut out = dsas_control::retarget::with_law_parameters(g, problem)?;
    out.id = gain_set_id(&out.problem);
    Ok(out)
}

/// Where a gain set of `problem` is cached under `dir`.
pub fn cache_path(dir: &Path, problem: &Problem) -> PathBuf {
    dir.join(format!("{}.json", gain_set_id(problem)))
}

/// The gain set of `problem`: from the cache directory when present there, else synthesised (and stored
/// there). A problem with the same Theorem 1 data as a cached one ([`same_theorem`]: they differ at most
/// in law-only parameters) is retargeted rather than solved again.
pub fn obtain(
    problem: &Problem,
    cache: Option<&Path>,
) -> Result<(GainSet, &'static str), ClientError> {
    if let Some(dir) = cache {
        let path = cache_path(dir, problem);
        if path.exists() {
            return Ok((load_gain_set(&path)?, "cache"));
        }
        if let Ok(entries) = std::fs::read_dir(dir) {
            let mut paths: Vec<PathBuf> = entries.flatten().map(|e| e.path()).collect();
            paths.sort();
            for p in paths
                .iter()
                .filter(|p| p.extension().is_some_and(|e| e == "json"))
            {
                let Ok(g) = load_gain_set(p) else { continue };
                if same_theorem(&g.problem, problem) {
                    if let Ok(r) = retarget(&g, problem) {
                        store(dir, &r)?;
                        return Ok((r, "cache (activity retargeted)"));
                    }
                }
            }
        }
    }
    let g = synthesize_with_id(problem)?;
    if let Some(dir) = cache {
        store(dir, &g)?;
    }
    Ok((g, "synthesised"))
}

/// Write `g` to `dir/<id>.json` (through a temporary file, so a reader never sees half of it).
pub fn store(dir: &Path, g: &GainSet) -> Result<(), ClientError> {
    std::fs::create_dir_all(dir).map_err(|e| ClientError::io("create", dir, e))?;
    let path = dir.join(format!("{}.json", g.id));
    let tmp = path.with_extension("json.tmp");
    let json = serde_json::to_vec_pretty(g)
        .map_err(|e| ClientError::Internal(format!("gain set as JSON: {e}")))?;
    std::fs::write(&tmp, json)
        .and_then(|_| std::fs::rename(&tmp, &path))
        .map_err(|e| ClientError::io("write", &path, e))
}

/// The human summary of `dsas synth`.
pub fn describe(g: &GainSet) -> String {
    let mut o = String::new();
    let v = &g.verification;
    let s = &g.solver;
    let d = &g.problem.design;
    let _ = writeln!(o, "gain set {}", g.id);
    let _ = writeln!(o, "  algorithm        {}", g.algorithm_version);
    let _ = writeln!(
        o,
        "  premises         v_x in [{}, {}] m/s, mu in [{}, {}], |u| <= {} N m",
        d.speed_min_mps, d.speed_max_mps, d.mu_lo, d.mu_hi, d.u_max_nm
    );
    let _ = writeln!(o, "  gamma            {:.6e}", g.gamma);
    let _ = writeln!(
        o,
        "  |y_l| bound      {:.4} m  (sqrt(gamma), from rest, under the wind bound)",
        g.output_bound
    );
    let _ = writeln!(o, "  tau_1            {}", g.tau1);
    let _ = writeln!(o, "  tau_2            {:.6}", g.tau2);
    let _ = writeln!(
        o,
        "  wind bound used  {:.1} N ({})",
        g.wind_bound_n, g.wind_bound_source
    );
    let _ = writeln!(
        o,
        "  wind capacity    {:.1} N (largest admissible over the tau_1 candidates)",
        g.wind_capacity_n
    );
    let _ = writeln!(
        o,
        "  verification     {} (margin {:.1e}; each check must clear half of it)",
        if v.passed { "passed" } else { "FAILED" },
        v.lmi_margin
    );
    let rows = [
        ("lambda_min(X^)", v.x_min_eigenvalue),
        ("(17) input bound", v.input_bound_17),
        ("(18) polyhedron", v.polyhedron_18),
        ("(19) decay", v.decay_19),
        ("(20) output", v.output_20),
        ("(21) Psi", v.psi_21),
        ("max h'Xh", v.max_h_x_h),
        ("max Re eig(A+BK)", v.closed_loop_max_real_eigenvalue),
    ];
    for (name, val) in rows {
        let _ = writeln!(o, "    {name:<20} {val:+.4e}");
    }
    for f in &v.failures {
        let _ = writeln!(o, "    failure: {f}");
    }
    let _ = writeln!(
        o,
        "  solver           {}: {} in {} iterations; solve {:.2} s, setup {:.2} s, total {:.2} s, {} problems",
        s.solver, s.status, s.iterations, s.solve_seconds, s.setup_seconds, s.total_seconds, s.problems_solved
    );
    let _ = writeln!(
        o,
        "  tau_1 trials     tau_1   capacity [N]  gamma        status"
    );
    for t in &s.trials {
        let _ = writeln!(
            o,
            "                   {:<7} {:<13.1} {:<12} {}{}",
            t.tau_1,
            t.wind_capacity_n,
            if t.gamma > 0.0 {
                format!("{:.4e}", t.gamma)
            } else {
                "-".into()
            },
            t.gamma_status,
            if t.verified { ", verified" } else { "" }
        );
    }
    o
}
