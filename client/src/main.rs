//! `dsas`: synthesise gain sets and drive the paper's scenarios with the vehicle simulator.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand, ValueEnum};
use dsas_client::run::{describe, run_scenario, Output};
use dsas_client::scenario::{self, Options, ScenarioKind};
use dsas_client::sim::LocalController;
use dsas_client::synth;
use dsas_control::params::VehicleParams;
use dsas_control::{ControlError, Problem};

#[derive(Parser, Debug)]
#[command(
    name = "dsas",
    version,
    about = "Shared lateral control (DSAS): gain synthesis and the paper's driving scenarios"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// Where the control comes from.
#[derive(Args, Debug, Clone)]
#[group(required = true, multiple = false)]
struct Source {
    /// Compute in-process (dsas-control).
    #[arg(long)]
    local: bool,
    /// A dsas server, e.g. http://127.0.0.1:50051 (not yet available in this client).
    #[arg(long, value_name = "URL", env = "DSAS_SERVER")]
    server: Option<String>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Synthesise a gain set (Theorem 1) and print its summary or, with --json, the whole gain set.
    Synth {
        #[command(flatten)]
        source: Source,
        /// JSON of VehicleParams (camelCase keys; missing keys take Table 1 values).
        #[arg(long, value_name = "FILE", conflicts_with = "problem")]
        vehicle: Option<PathBuf>,
        /// JSON of a whole Problem (vehicle, driver, design; missing keys take defaults).
        #[arg(long, value_name = "FILE")]
        problem: Option<PathBuf>,
        /// Print the gain set as JSON (proto3 JSON names).
        #[arg(long)]
        json: bool,
        /// Also write the gain set JSON to this file.
        #[arg(long, value_name = "FILE")]
        out: Option<PathBuf>,
    },
    /// Run scenarios: trace.csv, summary.json and plots under OUT/SCENARIO/.
    Run(RunArgs),
    /// N simulators at once against a server (not yet available).
    Fleet {
        #[arg(long, env = "DSAS_SERVER")]
        server: Option<String>,
        #[arg(long, default_value_t = 8)]
        clients: usize,
        #[arg(trailing_var_arg = true, allow_hyphen_values = true, hide = true)]
        rest: Vec<String>,
    },
    /// Start a server in-process and run the three tests through it (not yet available).
    Demo {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true, hide = true)]
        rest: Vec<String>,
    },
    /// Benchmarks against a server (not yet available).
    Bench {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true, hide = true)]
        rest: Vec<String>,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum ScenarioArg {
    WindGust,
    AssistanceLevels,
    LaneChange,
    LaneKeeping,
    /// The paper's three tests.
    Paper,
}

#[derive(Args, Debug)]
struct RunArgs {
    /// Scenario(s) to run.
    #[arg(required = true, value_enum)]
    scenarios: Vec<ScenarioArg>,
    #[command(flatten)]
    source: Source,
    /// Output directory.
    #[arg(long, default_value = "dsas-out")]
    out: PathBuf,
    /// Road file for lane-keeping (.csv with s,x,y,curvature,heading or s,curvature; or .xodr).
    #[arg(long, value_name = "FILE")]
    road: Option<PathBuf>,
    /// Use this gain set (JSON of `dsas synth --json`) instead of the scenario's own.
    #[arg(long, value_name = "FILE")]
    gain_set: Option<PathBuf>,
    /// Gain-set cache directory (default OUT/gain-sets).
    #[arg(long, value_name = "DIR", env = "DSAS_CACHE")]
    cache: Option<PathBuf>,
    /// Integration step, s (default 0.001).
    #[arg(long)]
    dt: Option<f64>,
    /// Override the scenario's duration, s.
    #[arg(long)]
    duration: Option<f64>,
    /// Wind force of the gust (wind-gust), N.
    #[arg(long)]
    wind: Option<f64>,
    /// Speed (constant-speed scenarios) or speed cap (lane-keeping), m/s.
    #[arg(long)]
    speed: Option<f64>,
    /// Drive with the linear driver model (6) of the synthesis instead of the human model.
    #[arg(long)]
    linear_driver: bool,
    /// Driver engagement for lane-keeping (0 hands off, 1 ordinary, > 1 highly involved).
    #[arg(long)]
    engagement: Option<f64>,
    /// Lateral-acceleration bound of the lane-keeping speed profile, m/s^2.
    #[arg(long)]
    lateral_accel: Option<f64>,
    /// Driver-torque normalisation T_d,max of (11), N m (the law's driver activity; not part of Theorem 1).
    #[arg(long, value_name = "NM")]
    driver_max_torque: Option<f64>,
    /// Write every N-th step to trace.csv (1 = every step).
    #[arg(long, default_value_t = 1)]
    trace_every: usize,
    /// Skip the plots.
    #[arg(long)]
    no_plots: bool,
    /// No progress bars or human report.
    #[arg(long, short)]
    quiet: bool,
    /// Print the summaries as JSON on stdout.
    #[arg(long)]
    json: bool,
}

enum Failure {
    Infeasible(String),
    Other(String),
}

impl From<String> for Failure {
    fn from(s: String) -> Self {
        Failure::Other(s)
    }
}

fn not_yet(what: &str) -> Failure {
    Failure::Other(format!(
        "{what} is not yet available: the dsas.v1 gRPC client lands with the server's proto; \
         use --local (in-process control) for now"
    ))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let res = match cli.command {
        Command::Synth {
            source,
            vehicle,
            problem,
            json,
            out,
        } => cmd_synth(source, vehicle, problem, json, out),
        Command::Run(a) => cmd_run(a),
        Command::Fleet { .. } => Err(not_yet("dsas fleet")),
        Command::Demo { .. } => Err(not_yet("dsas demo")),
        Command::Bench { .. } => Err(not_yet("dsas bench (remote step benchmarks)")),
    };
    match res {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Infeasible(m)) => {
            eprintln!("dsas: {m}");
            ExitCode::from(2)
        }
        Err(Failure::Other(m)) => {
            eprintln!("dsas: {m}");
            ExitCode::FAILURE
        }
    }
}

fn cmd_synth(
    source: Source,
    vehicle: Option<PathBuf>,
    problem: Option<PathBuf>,
    json: bool,
    out: Option<PathBuf>,
) -> Result<(), Failure> {
    if source.server.is_some() {
        return Err(not_yet("--server"));
    }
    let problem: Problem = match (problem, vehicle) {
        (Some(p), _) => synth::read_json(&p, "problem")?,
        (None, Some(v)) => Problem {
            vehicle: synth::read_json::<VehicleParams>(&v, "vehicle parameters")?,
            ..Default::default()
        },
        (None, None) => Problem::default(),
    };
    let pb = spinner(json, "synthesising (Theorem 1, Clarabel)");
    let res = synth::synthesize_with_id(&problem);
    pb.finish_and_clear();
    let g = match res {
        Ok(g) => g,
        Err(e @ ControlError::Infeasible { .. }) => return Err(Failure::Infeasible(e.to_string())),
        Err(e) => return Err(Failure::Other(e.to_string())),
    };
    let text = serde_json::to_string_pretty(&g).map_err(|e| e.to_string())?;
    if let Some(p) = out {
        std::fs::write(&p, &text).map_err(|e| format!("cannot write {}: {e}", p.display()))?;
    }
    if json {
        println!("{text}");
    } else {
        print!("{}", synth::describe(&g));
    }
    Ok(())
}

fn spinner(quiet: bool, msg: &str) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let pb = indicatif::ProgressBar::new_spinner();
    pb.set_message(msg.to_string());
    pb.enable_steady_tick(std::time::Duration::from_millis(120));
    pb
}

fn cmd_run(a: RunArgs) -> Result<(), Failure> {
    if a.source.server.is_some() {
        return Err(not_yet("--server"));
    }
    let mut kinds: Vec<ScenarioKind> = Vec::new();
    for s in &a.scenarios {
        let add: &[ScenarioKind] = match s {
            ScenarioArg::WindGust => &[ScenarioKind::WindGust],
            ScenarioArg::AssistanceLevels => &[ScenarioKind::AssistanceLevels],
            ScenarioArg::LaneChange => &[ScenarioKind::LaneChange],
            ScenarioArg::LaneKeeping => &[ScenarioKind::LaneKeeping],
            ScenarioArg::Paper => &ScenarioKind::PAPER,
        };
        for k in add {
            if !kinds.contains(k) {
                kinds.push(*k);
            }
        }
    }
    let opts = Options {
        road_file: a.road.clone(),
        dt_s: a.dt,
        duration_s: a.duration,
        wind_n: a.wind,
        speed_mps: a.speed,
        linear_driver: a.linear_driver,
        max_driver_torque_nm: a.driver_max_torque,
        engagement: a.engagement,
        lateral_accel_mps2: a.lateral_accel,
    };
    // Build every scenario first, so that a bad option fails before any long computation.
    let scns = kinds
        .iter()
        .map(|&k| scenario::build(k, &opts))
        .collect::<Result<Vec<_>, _>>()?;
    let cache = a.cache.clone().unwrap_or_else(|| a.out.join("gain-sets"));
    let explicit = a
        .gain_set
        .as_ref()
        .map(|p| synth::load_gain_set(p))
        .transpose()?;
    let out = Output {
        dir: a.out.clone(),
        trace_every: a.trace_every,
        plots: !a.no_plots,
    };
    let quiet = a.quiet || a.json;
    let mut summaries = Vec::new();
    for scn in &scns {
        let g = match &explicit {
            Some(g) if g.problem == scn.problem => g.clone(),
            Some(g) => {
                let r = synth::retarget_activity(g, &scn.problem.driver)
                    .map_err(|e| format!("--gain-set does not fit scenario {}: {e}", scn.name))?;
                let mut same = r.problem.clone();
                same.driver = scn.problem.driver;
                if !quiet && same != scn.problem {
                    eprintln!(
                        "dsas: note: --gain-set solves another problem than scenario {}'s default; using it as given",
                        scn.name
                    );
                }
                r
            }
            None => {
                let pb = spinner(quiet, "gain set: cache or synthesis (Theorem 1)");
                let res = synth::obtain(&scn.problem, Some(&cache));
                pb.finish_and_clear();
                match res {
                    Ok((g, from)) => {
                        if !quiet {
                            eprintln!("gain set {} ({from})", &g.id[..16]);
                        }
                        g
                    }
                    Err(e) if e.contains("infeasible") => return Err(Failure::Infeasible(e)),
                    Err(e) => return Err(Failure::Other(e)),
                }
            }
        };
        let mut ctl = LocalController::new(&g);
        let r = run_scenario(scn, &g, &mut ctl, Some(&out), quiet)?;
        if !quiet {
            print!("{}", describe(&r.summary, Some(&out.dir.join(&scn.name))));
        }
        summaries.push(r.summary);
    }
    if a.json {
        let v = if summaries.len() == 1 {
            serde_json::to_string_pretty(&summaries[0])
        } else {
            serde_json::to_string_pretty(&summaries)
        };
        println!("{}", v.map_err(|e| e.to_string())?);
    }
    Ok(())
}
