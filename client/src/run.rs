//! One scenario run: simulate, write `trace.csv`, `summary.json` and the plots.

use std::path::{Path, PathBuf};

use dsas_control::GainSet;
use indicatif::{ProgressBar, ProgressStyle};

use crate::error::ClientError;
use crate::report::{plot, summarize, summary, trace, Summary};
use crate::scenario::{Scenario, ScenarioKind};
use crate::sim::{self, Controller, Sample};

#[derive(Debug, Clone)]
pub struct Output {
    pub dir: PathBuf,
    pub trace_every: usize,
    pub plots: bool,
}

/// What a run produced.
#[derive(Debug)]
pub struct RunResult {
    pub summary: Summary,
    pub trace: Vec<Sample>,
    pub files: Vec<PathBuf>,
}

/// A progress bar for `len` units, hidden when `quiet` or when stderr is not a terminal.
pub fn progress(len: u64, msg: &str, quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template(
            "{msg:>18} [{bar:40}] {percent:>3}% {elapsed_precise} eta {eta}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    pb.set_message(msg.to_string());
    pb
}

/// A spinner with `msg`, hidden when `quiet`.
pub fn spinner(quiet: bool, msg: &str) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new_spinner();
    pb.set_message(msg.to_string());
    pb.enable_steady_tick(std::time::Duration::from_millis(120));
    pb
}

/// Simulate `scn` against `controller` (whose law is `g`'s) and, with `out`, write its files.
pub fn run_scenario(
    scn: &Scenario,
    g: &GainSet,
    controller: &mut dyn Controller,
    out: Option<&Output>,
    quiet: bool,
) -> Result<RunResult, ClientError> {
    let steps = (scn.config.duration_s / scn.config.dt_s).round() as u64;
    let pb = progress(steps, &scn.name, quiet);
    let mut trace = Vec::with_capacity(steps as usize);
    let stats = sim::run(&scn.config, &scn.road, controller, |s| {
        trace.push(*s);
        if trace.len() % 4096 == 0 {
            pb.set_position(trace.len() as u64);
        }
    });
    pb.finish_and_clear();
    report_run(scn, g, &stats, trace, out)
}

/// The summary of a finished run of `scn` (its `stats` and whole `trace`) and, with `out`, its files:
/// what [`run_scenario`] does after simulating, also for runs simulated elsewhere (`dsas fleet --batch`).
pub fn report_run(
    scn: &Scenario,
    g: &GainSet,
    stats: &sim::RunStats,
    trace: Vec<Sample>,
    out: Option<&Output>,
) -> Result<RunResult, ClientError> {
    let steps = trace.len();
    let mut summary = summarize(scn, g, stats, &trace);
    // On a curved road with a driver at the wheel, the same driver alone on the same road (in-process,
    // deterministic): what the assistance saves the driver on the constant-radius sections.
    if let Some(c) = summary.cornering.as_mut() {
        if scn.kind == ScenarioKind::LaneKeeping && trace.iter().any(|s| s.driver_torque != 0.0) {
            let mut alone = Vec::with_capacity(steps);
            sim::run(&scn.config, &scn.road, &mut sim::NoAssistance, |s| {
                alone.push(*s)
            });
            c.unassisted_driver_torque_mean_abs = summary::cornering_driver_torque(&alone);
        }
    }
    let mut files = Vec::new();
    if let Some(o) = out {
        let dir = o.dir.join(&scn.name);
        std::fs::create_dir_all(&dir).map_err(|e| ClientError::io("create", &dir, e))?;
        let p = dir.join("trace.csv");
        trace::write_csv(&p, &trace, o.trace_every).map_err(|e| ClientError::io("write", &p, e))?;
        files.push(p);
        let p = dir.join("summary.json");
        let json = serde_json::to_string_pretty(&summary)
            .map_err(|e| ClientError::Internal(format!("summary as JSON: {e}")))?;
        std::fs::write(&p, json + "\n").map_err(|e| ClientError::io("write", &p, e))?;
        files.push(p);
        if o.plots {
            files.extend(plot::plot_scenario(&dir, scn, g, &trace)?);
        }
    }
    Ok(RunResult {
        summary,
        trace,
        files,
    })
}

/// A short human report of a summary.
pub fn describe(s: &Summary, dir: Option<&Path>) -> String {
    use std::fmt::Write as _;
    let mut o = String::new();
    let _ = writeln!(o, "{}: {}", s.scenario, s.title);
    let _ = writeln!(
        o,
        "  {} steps of {} s (rk4), {:.2} s wall, controller {}",
        s.steps, s.dt_s, s.wall_seconds, s.controller
    );
    let m = &s.max_abs;
    let _ = writeln!(
        o,
        "  max |y_front| {:.3} m (<= {}), |r| {:.3} rad/s (<= {}), |psi_l| {:.4} rad (<= {}), |delta_dot| {:.4} rad/s (<= {}): constraints (24) {}",
        m.y_front, s.bounds.y_front, m.r, s.bounds.r, m.psi_l, s.bounds.psi_l, m.delta_dot, s.bounds.delta_dot,
        if s.constraints_respected { "respected" } else { "VIOLATED" }
    );
    let _ = writeln!(
        o,
        "  max |y_l| {:.3} m (guaranteed {:.3} m for winds <= {:.0} N); invariant set x'Px <= 1 {}; saturated {:.1} %",
        m.y_l,
        s.output_bound_m,
        s.wind_bound_n,
        match s.first_exit_from_invariant_set_s {
            Some(t) => format!("left at t = {t:.2} s (max x'Px = {:.2})", s.max_lyapunov),
            None => format!("never left (max x'Px = {:.3})", s.max_lyapunov),
        },
        100.0 * s.saturated_fraction
    );
    for p in &s.phases {
        let _ = writeln!(
            o,
            "  {:<13} {:>5.1}-{:<5.1} s  mu {:.3} (median {:.3}) [{:.3}, {:.3}]  theta_d {:.3}  DS {:.2}  sat {:>5.1} %  |T_d| {:.2}  |T_c| {:.2} N m  dy {:+.2} m",
            p.name, p.t_start, p.t_end, p.mu_mean, p.mu_median, p.mu_min, p.mu_max, p.theta_d_mean, p.driver_state_mean,
            100.0 * p.saturated_fraction, p.driver_torque_mean_abs, p.assist_torque_mean_abs, p.lateral_displacement_m
        );
    }
    if s.controller_outage_steps > 0 {
        let _ = writeln!(
            o,
            "  CONTROLLER UNAVAILABLE on {} steps ({:.3} s, T_c ramped to 0: driver only), {} reconnect(s); first: {}",
            s.controller_outage_steps,
            s.controller_outage_s,
            s.controller_reconnects,
            s.first_controller_outage.as_deref().unwrap_or("")
        );
    }
    if s.law_fault_steps > 0 {
        let _ = writeln!(
            o,
            "  safety stage faults on {} steps (the law withheld, T_c ramped to 0)",
            s.law_fault_steps
        );
    }
    if let Some(d) = dir {
        let _ = writeln!(o, "  written to {}", d.display());
    }
    o
}
