//! `dsas`: synthesise gain sets and drive the paper's scenarios with the vehicle simulator.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand, ValueEnum};
use std::time::Duration;

use dsas_client::demo::{run_demo, DemoOptions};
use dsas_client::fleet::{self, FleetOptions};
use dsas_client::remote::{Paced, Remote, RemoteConfig, RemoteError};
use dsas_client::run::{describe, run_scenario, spinner, Output};
use dsas_client::scenario::{self, Options, ScenarioKind};
use dsas_client::sim::{Controller, LocalController};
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
    /// A dsas server, e.g. http://127.0.0.1:50051: every control sample through its Step stream.
    #[arg(long, value_name = "URL", env = "DSAS_SERVER")]
    server: Option<String>,
}

/// How to talk to a server.
#[derive(Args, Debug, Clone)]
struct RemoteArgs {
    /// Bearer token for a server started with --auth-token.
    #[arg(long, env = "DSAS_AUTH_TOKEN", hide_env_values = true)]
    auth_token: Option<String>,
    /// PEM CA certificate for an https:// server.
    #[arg(long, value_name = "FILE")]
    tls_ca: Option<PathBuf>,
    /// TLS server name, if not the URL's host.
    #[arg(long)]
    tls_domain: Option<String>,
    /// A Step reply later than this is an outage (T_c = 0) and the stream is re-opened, ms.
    #[arg(long, default_value_t = 1000, value_name = "MS")]
    step_timeout_ms: u64,
    /// Connecting and opening a stream, ms.
    #[arg(long, default_value_t = 2000, value_name = "MS")]
    connect_timeout_ms: u64,
    /// Longest reconnection backoff, ms (it starts at 100 ms and doubles).
    #[arg(long, default_value_t = 2000, value_name = "MS")]
    max_backoff_ms: u64,
}

impl RemoteArgs {
    fn config(&self, url: &str) -> Result<RemoteConfig, Failure> {
        if self.step_timeout_ms == 0 || self.connect_timeout_ms == 0 || self.max_backoff_ms < 100 {
            return Err(Failure::Other(
                "--step-timeout-ms and --connect-timeout-ms must be > 0, --max-backoff-ms >= 100"
                    .into(),
            ));
        }
        let mut c = RemoteConfig::new(url);
        c.auth_token = self.auth_token.clone();
        c.tls_ca = self.tls_ca.clone();
        c.tls_domain = self.tls_domain.clone();
        c.step_timeout = Duration::from_millis(self.step_timeout_ms);
        c.connect_timeout = Duration::from_millis(self.connect_timeout_ms);
        c.backoff_max = Duration::from_millis(self.max_backoff_ms);
        Ok(c)
    }
}

/// Scenario overrides shared by run, fleet and demo.
#[derive(Args, Debug, Clone)]
struct ScenarioArgs {
    /// Road file for lane-keeping (.csv with s,x,y,curvature,heading or s,curvature; or .xodr).
    #[arg(long, value_name = "FILE")]
    road: Option<PathBuf>,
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
    /// Pace the simulation at this multiple of wall-clock time (1 = real time); default: as fast as possible.
    #[arg(long, value_name = "FACTOR")]
    realtime: Option<f64>,
}

impl ScenarioArgs {
    fn options(&self) -> Result<Options, Failure> {
        if let Some(f) = self.realtime {
            if !(f.is_finite() && f > 0.0) {
                return Err(Failure::Other("--realtime must be finite and > 0".into()));
            }
        }
        Ok(Options {
            road_file: self.road.clone(),
            dt_s: self.dt,
            duration_s: self.duration,
            wind_n: self.wind,
            speed_mps: self.speed,
            linear_driver: self.linear_driver,
            max_driver_torque_nm: self.driver_max_torque,
            engagement: self.engagement,
            lateral_accel_mps2: self.lateral_accel,
        })
    }
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Synthesise a gain set (Theorem 1) and print its summary or, with --json, the whole gain set.
    Synth {
        #[command(flatten)]
        source: Source,
        #[command(flatten)]
        remote: RemoteArgs,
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
    /// N simulators at once against a server: aggregate steps/s, step latency, errors, syntheses.
    Fleet(FleetArgs),
    /// The main job: dsas-server in-process (embedded store), the paper's three tests through its Step
    /// stream, plots and summaries in --out.
    Demo(DemoArgs),
    /// Benchmarks against a server: `dsas bench step` (Step round trips against a bare tonic echo
    /// floor, GetGainSet latency).
    Bench {
        #[command(subcommand)]
        command: dsas_client::bench::BenchCommand,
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
struct FleetArgs {
    /// The server, e.g. http://127.0.0.1:50051.
    #[arg(long, value_name = "URL", env = "DSAS_SERVER")]
    server: String,
    #[command(flatten)]
    remote: RemoteArgs,
    /// Simulators run at once, each with its own Step stream and connection.
    #[arg(long, default_value_t = 8)]
    clients: usize,
    /// The scenario every simulator drives.
    #[arg(long, value_enum, default_value = "wind-gust")]
    scenario: ScenarioArg,
    /// Distinct vehicles (client i drives the Table 1 car + 100 kg * (i mod N)): N gain sets in play.
    #[arg(long, default_value_t = 1)]
    vehicles: usize,
    #[command(flatten)]
    scenario_args: ScenarioArgs,
    /// The server's Prometheus endpoint, to report its dsas_syntheses_total.
    #[arg(long, value_name = "URL")]
    metrics: Option<String>,
    /// Write each client's trace (every 10th step) and summary under DIR/client-NNN/.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// No human report.
    #[arg(long, short)]
    quiet: bool,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug)]
struct DemoArgs {
    /// Output directory.
    #[arg(long, default_value = "dsas-out")]
    out: PathBuf,
    /// Keep the gain store in DIR (default: a temporary store, removed afterwards).
    #[arg(long, value_name = "DIR")]
    store: Option<PathBuf>,
    /// Scenarios (default: the paper's three tests).
    #[arg(value_enum)]
    scenarios: Vec<ScenarioArg>,
    #[command(flatten)]
    scenario_args: ScenarioArgs,
    #[command(flatten)]
    output: OutputArgs,
}

#[derive(Args, Debug)]
struct RunArgs {
    /// Scenario(s) to run.
    #[arg(required = true, value_enum)]
    scenarios: Vec<ScenarioArg>,
    #[command(flatten)]
    source: Source,
    #[command(flatten)]
    remote: RemoteArgs,
    /// Output directory.
    #[arg(long, default_value = "dsas-out")]
    out: PathBuf,
    #[command(flatten)]
    scenario_args: ScenarioArgs,
    /// Use this gain set (JSON of `dsas synth --json`) instead of the scenario's own.
    #[arg(long, value_name = "FILE")]
    gain_set: Option<PathBuf>,
    /// Local gain-set cache directory (default OUT/gain-sets; not used with --server).
    #[arg(long, value_name = "DIR", env = "DSAS_CACHE")]
    cache: Option<PathBuf>,
    #[command(flatten)]
    output: OutputArgs,
}

/// What a scenario run writes and prints.
#[derive(Args, Debug, Clone)]
struct OutputArgs {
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

impl From<RemoteError> for Failure {
    fn from(e: RemoteError) -> Self {
        if e.is_infeasible() {
            Failure::Infeasible(e.to_string())
        } else {
            Failure::Other(e.to_string())
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let res = match cli.command {
        Command::Synth {
            source,
            remote,
            vehicle,
            problem,
            json,
            out,
        } => cmd_synth(source, remote, vehicle, problem, json, out),
        Command::Run(a) => cmd_run(a),
        Command::Fleet(a) => cmd_fleet(a),
        Command::Demo(a) => cmd_demo(a),
        Command::Bench { command } => dsas_client::bench::run(command).map_err(Failure::Other),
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
    remote: RemoteArgs,
    vehicle: Option<PathBuf>,
    problem: Option<PathBuf>,
    json: bool,
    out: Option<PathBuf>,
) -> Result<(), Failure> {
    let problem: Problem = match (problem, vehicle) {
        (Some(p), _) => synth::read_json(&p, "problem")?,
        (None, Some(v)) => Problem {
            vehicle: synth::read_json::<VehicleParams>(&v, "vehicle parameters")?,
            ..Default::default()
        },
        (None, None) => Problem::default(),
    };
    let g = match &source.server {
        Some(url) => {
            let mut r = Remote::new(remote.config(url)?)?;
            let pb = spinner(json, "Synthesize (the server's store or a synthesis there)");
            let res = r.synthesize(&problem);
            pb.finish_and_clear();
            let (g, cached) = res?;
            if !json {
                eprintln!(
                    "{}: {}",
                    r.url(),
                    if cached {
                        "from the server's store"
                    } else {
                        "synthesised by the server"
                    }
                );
            }
            g
        }
        None => {
            let pb = spinner(json, "synthesising (Theorem 1, Clarabel)");
            let res = synth::synthesize_with_id(&problem);
            pb.finish_and_clear();
            match res {
                Ok(g) => g,
                Err(e @ ControlError::Infeasible { .. }) => {
                    return Err(Failure::Infeasible(e.to_string()))
                }
                Err(e) => return Err(Failure::Other(e.to_string())),
            }
        }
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

fn kinds_of(args: &[ScenarioArg]) -> Vec<ScenarioKind> {
    let mut kinds: Vec<ScenarioKind> = Vec::new();
    for s in args {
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
    kinds
}

fn print_summaries_json(summaries: &[dsas_client::report::Summary]) -> Result<(), Failure> {
    let v = if summaries.len() == 1 {
        serde_json::to_string_pretty(&summaries[0])
    } else {
        serde_json::to_string_pretty(&summaries)
    };
    println!("{}", v.map_err(|e| e.to_string())?);
    Ok(())
}

fn cmd_run(a: RunArgs) -> Result<(), Failure> {
    let kinds = kinds_of(&a.scenarios);
    let opts = a.scenario_args.options()?;
    // Build every scenario first, so that a bad option fails before any long computation.
    let scns = kinds
        .iter()
        .map(|&k| scenario::build(k, &opts))
        .collect::<Result<Vec<_>, _>>()?;
    let remote_cfg = match &a.source.server {
        Some(url) => Some(a.remote.config(url)?),
        None => None,
    };
    let cache = a.cache.clone().unwrap_or_else(|| a.out.join("gain-sets"));
    let explicit = a
        .gain_set
        .as_ref()
        .map(|p| synth::load_gain_set(p))
        .transpose()?;
    let out = Output {
        dir: a.out.clone(),
        trace_every: a.output.trace_every,
        plots: !a.output.no_plots,
    };
    let quiet = a.output.quiet || a.output.json;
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
            None if remote_cfg.is_some() => dsas_control::GainSet::default(),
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
        let r = match &remote_cfg {
            None => {
                let mut ctl = LocalController::new(&g);
                run_paced(scn, &g, &mut ctl, a.scenario_args.realtime, &out, quiet)?
            }
            Some(cfg) => {
                // The server computes the control, so it must hold the gain set: ask it for the
                // problem's (its store, or a synthesis there); a --gain-set names the problem.
                let problem = if explicit.is_some() {
                    g.problem.clone()
                } else {
                    scn.problem.clone()
                };
                let mut remote = Remote::new(cfg.clone())?;
                let pb = spinner(
                    quiet,
                    "Synthesize (the server's store or a synthesis there)",
                );
                let res = remote.synthesize(&problem);
                pb.finish_and_clear();
                let (g, cached) = res?;
                if !quiet {
                    eprintln!(
                        "gain set {} ({})",
                        &g.id[..16],
                        if cached {
                            "the server's store"
                        } else {
                            "synthesised by the server"
                        }
                    );
                }
                let mut ctl = remote.controller(&g);
                run_paced(scn, &g, &mut ctl, a.scenario_args.realtime, &out, quiet)?
            }
        };
        if !quiet {
            print!("{}", describe(&r.summary, Some(&out.dir.join(&scn.name))));
        }
        summaries.push(r.summary);
    }
    if a.output.json {
        print_summaries_json(&summaries)?;
    }
    Ok(())
}

fn run_paced(
    scn: &scenario::Scenario,
    g: &dsas_control::GainSet,
    ctl: &mut dyn Controller,
    realtime: Option<f64>,
    out: &Output,
    quiet: bool,
) -> Result<dsas_client::run::RunResult, Failure> {
    Ok(match realtime {
        Some(f) => {
            let mut p = Paced::new(ctl, f);
            run_scenario(scn, g, &mut p, Some(out), quiet)?
        }
        None => run_scenario(scn, g, ctl, Some(out), quiet)?,
    })
}

fn cmd_fleet(a: FleetArgs) -> Result<(), Failure> {
    let opts = FleetOptions {
        remote: a.remote.config(&a.server)?,
        clients: a.clients,
        scenario: match kinds_of(&[a.scenario]).as_slice() {
            [k] => *k,
            _ => {
                return Err(Failure::Other(
                    "--scenario: one scenario (paper is three; run three fleets)".into(),
                ))
            }
        },
        scenario_options: a.scenario_args.options()?,
        vehicles: a.vehicles,
        realtime: a.scenario_args.realtime,
        out: a.out.clone(),
        metrics_url: a.metrics.clone(),
    };
    let pb = spinner(
        a.quiet || a.json,
        &format!("{} simulators against {}", a.clients, a.server),
    );
    let res = fleet::run_fleet(&opts);
    pb.finish_and_clear();
    let r = res?;
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&r).map_err(|e| e.to_string())?
        );
    } else if !a.quiet {
        print!("{}", fleet::describe(&r));
    }
    if r.failed_clients > 0 {
        return Err(Failure::Other(format!(
            "{} of {} clients failed",
            r.failed_clients, r.clients
        )));
    }
    Ok(())
}

fn cmd_demo(a: DemoArgs) -> Result<(), Failure> {
    let scenarios = if a.scenarios.is_empty() {
        ScenarioKind::PAPER.to_vec()
    } else {
        kinds_of(&a.scenarios)
    };
    let opts = DemoOptions {
        out: a.out.clone(),
        store: a.store.clone(),
        scenarios,
        scenario_options: a.scenario_args.options()?,
        plots: !a.output.no_plots,
        trace_every: a.output.trace_every.max(1),
        realtime: a.scenario_args.realtime,
        quiet: a.output.quiet || a.output.json,
    };
    let r = run_demo(&opts)?;
    if a.output.json {
        print_summaries_json(&r.summaries)?;
    } else if !a.output.quiet {
        println!(
            "dsas demo: {} scenarios through dsas-server's Step stream at {}; plots, traces and summaries in {}/",
            r.summaries.len(),
            r.server,
            a.out.display()
        );
    }
    Ok(())
}
