//! The command line of `dsas` (clap): the commands, their flags, and the flags as the library's
//! options.

use std::path::PathBuf;
use std::time::Duration;

use clap::{Args, Parser, Subcommand, ValueEnum};

use dsas_client::remote::RemoteConfig;
use dsas_client::scenario::{Options, ScenarioKind};
use dsas_client::sim::{LaneChoice, RoadOptions};
use dsas_client::ClientError;

#[derive(Parser, Debug)]
#[command(
    name = "dsas",
    version,
    about = "Shared lateral control (DSAS): gain synthesis and the paper's driving scenarios"
)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub(crate) command: Command,
}

/// Where the control comes from.
#[derive(Args, Debug, Clone)]
#[group(required = true, multiple = false)]
pub(crate) struct Source {
    /// Compute in-process (dsas-control).
    #[arg(long)]
    pub(crate) local: bool,
    /// A dsas server, e.g. http://127.0.0.1:50051: every control sample through its Step stream.
    #[arg(long, value_name = "URL", env = "DSAS_SERVER")]
    pub(crate) server: Option<String>,
}

/// How to talk to a server.
#[derive(Args, Debug, Clone)]
pub(crate) struct RemoteArgs {
    /// Bearer token for a server started with --auth-token.
    #[arg(long, env = "DSAS_AUTH_TOKEN", hide_env_values = true)]
    pub(crate) auth_token: Option<String>,
    /// PEM CA certificate for an https:// server.
    #[arg(long, value_name = "FILE")]
    pub(crate) tls_ca: Option<PathBuf>,
    /// TLS server name, if not the URL's host.
    #[arg(long)]
    pub(crate) tls_domain: Option<String>,
    /// A Step reply later than this is an outage (T_c = 0) and the stream is re-opened, ms.
    #[arg(long, default_value_t = 1000, value_name = "MS")]
    pub(crate) step_timeout_ms: u64,
    /// Connecting and opening a stream, ms.
    #[arg(long, default_value_t = 2000, value_name = "MS")]
    pub(crate) connect_timeout_ms: u64,
    /// Longest reconnection backoff, ms (it starts at 100 ms and doubles).
    #[arg(long, default_value_t = 2000, value_name = "MS")]
    pub(crate) max_backoff_ms: u64,
    /// How long Synthesize keeps retrying a server it cannot reach (restarting, being replaced), ms; 0:
    /// one attempt.
    #[arg(long, default_value_t = 30000, value_name = "MS")]
    pub(crate) synthesize_retry_ms: u64,
}

impl RemoteArgs {
    pub(crate) fn config(&self, url: &str) -> Result<RemoteConfig, ClientError> {
        if self.step_timeout_ms == 0 || self.connect_timeout_ms == 0 || self.max_backoff_ms < 100 {
            return Err(ClientError::usage(
                "--step-timeout-ms and --connect-timeout-ms must be > 0, --max-backoff-ms >= 100",
            ));
        }
        let mut c = RemoteConfig::new(url);
        c.auth_token = self.auth_token.clone();
        c.tls_ca = self.tls_ca.clone();
        c.tls_domain = self.tls_domain.clone();
        c.step_timeout = Duration::from_millis(self.step_timeout_ms);
        c.connect_timeout = Duration::from_millis(self.connect_timeout_ms);
        c.backoff_max = Duration::from_millis(self.max_backoff_ms);
        c.synthesize_retry = Duration::from_millis(self.synthesize_retry_ms);
        Ok(c)
    }
}

/// How an OpenDRIVE road file is read (run, fleet, demo and campaign).
#[derive(Args, Debug, Clone)]
pub(crate) struct RoadArgs {
    /// OpenDRIVE roads: the line driven. `right` (default): the centre of the first lane on the right
    /// whose type is driving; a lane id (-1, -2, 1, ...): the centre of that lane; `reference`: the
    /// reference line (the plan view, no lanes).
    #[arg(
        long,
        value_name = "LANE",
        default_value = "right",
        allow_hyphen_values = true
    )]
    pub(crate) lane: LaneChoice,
    /// OpenDRIVE files with several roads: the id of the one to drive (links and junctions are not
    /// followed).
    #[arg(long, value_name = "ID")]
    pub(crate) road_id: Option<String>,
}

impl RoadArgs {
    pub(crate) fn options(&self) -> RoadOptions {
        RoadOptions {
            lane: self.lane,
            road_id: self.road_id.clone(),
        }
    }
}

/// Scenario overrides shared by run, fleet and demo.
#[derive(Args, Debug, Clone)]
pub(crate) struct ScenarioArgs {
    /// Road file for lane-keeping (.csv with s,x,y,curvature,heading or s,curvature; or .xodr).
    #[arg(long, value_name = "FILE")]
    pub(crate) road: Option<PathBuf>,
    #[command(flatten)]
    pub(crate) road_args: RoadArgs,
    /// Integration step, s (default 0.001).
    #[arg(long)]
    pub(crate) dt: Option<f64>,
    /// Override the scenario's duration, s.
    #[arg(long)]
    pub(crate) duration: Option<f64>,
    /// Wind force of the gust (wind-gust), N.
    #[arg(long)]
    pub(crate) wind: Option<f64>,
    /// Speed (constant-speed scenarios) or speed cap (lane-keeping), m/s.
    #[arg(long)]
    pub(crate) speed: Option<f64>,
    /// Drive with the linear driver model (6) of the synthesis instead of the human model.
    #[arg(long)]
    pub(crate) linear_driver: bool,
    /// Driver engagement for lane-keeping (0 hands off, 1 ordinary, > 1 highly involved).
    #[arg(long)]
    pub(crate) engagement: Option<f64>,
    /// Lateral-acceleration bound of the lane-keeping speed profile, m/s^2.
    #[arg(long)]
    pub(crate) lateral_accel: Option<f64>,
    /// Driver-torque normalisation T_d,max of (11), N m (the law's driver activity; not part of Theorem 1).
    #[arg(long, value_name = "NM")]
    pub(crate) driver_max_torque: Option<f64>,
    /// Pace the simulation at this multiple of wall-clock time (1 = real time); default: as fast as possible.
    #[arg(long, value_name = "FACTOR")]
    pub(crate) realtime: Option<f64>,
}

impl ScenarioArgs {
    pub(crate) fn options(&self) -> Result<Options, ClientError> {
        if let Some(f) = self.realtime {
            if !(f.is_finite() && f > 0.0) {
                return Err(ClientError::usage("--realtime must be finite and > 0"));
            }
        }
        Ok(Options {
            road_file: self.road.clone(),
            road_options: self.road_args.options(),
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
pub(crate) enum Command {
    /// Synthesise a gain set (Theorem 1) and print its summary or, with --json, the whole gain set.
    Synth(SynthArgs),
    /// Print a problem's routing key (the `dsas-routing-key` header a call about it carries, e.g. with
    /// grpcurl through the proxy) and its gain-set id, without synthesising.
    Key(KeyArgs),
    /// Run scenarios: trace.csv, summary.json and plots under OUT/SCENARIO/.
    Run(RunArgs),
    /// N simulators at once against a server: aggregate steps/s, step latency, errors, syntheses.
    Fleet(FleetArgs),
    /// A validation campaign: M runs drawn from a seed over a declared space, in process or through a
    /// server (StepBatch); summary.json, runs.csv, plots, and the certificate checked empirically (exit
    /// code 3 if a run inside the certified envelope leaves E(P)).
    Campaign(CampaignArgs),
    /// The main job: dsas-server in-process (embedded store), the paper's three tests through its Step
    /// stream, plots and summaries in --out.
    #[cfg(feature = "demo")]
    Demo(DemoArgs),
    /// Benchmarks against a server: `dsas bench step` (Step round trips against a bare tonic echo
    /// floor, GetGainSet latency).
    #[cfg(feature = "demo")]
    Bench {
        #[command(subcommand)]
        command: dsas_client::bench::BenchCommand,
    },
}

#[derive(Args, Debug)]
pub(crate) struct SynthArgs {
    #[command(flatten)]
    pub(crate) source: Source,
    #[command(flatten)]
    pub(crate) remote: RemoteArgs,
    /// JSON of VehicleParams (camelCase keys; missing keys take Table 1 values).
    #[arg(long, value_name = "FILE", conflicts_with = "problem")]
    pub(crate) vehicle: Option<PathBuf>,
    /// JSON of a whole Problem (vehicle, driver, design; missing keys take defaults).
    #[arg(long, value_name = "FILE")]
    pub(crate) problem: Option<PathBuf>,
    /// Print the gain set as JSON (proto3 JSON names).
    #[arg(long)]
    pub(crate) json: bool,
    /// Also write the gain set JSON to this file.
    #[arg(long, value_name = "FILE")]
    pub(crate) out: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub(crate) struct KeyArgs {
    /// JSON of a whole Problem (missing keys take defaults; none: the paper's problem).
    #[arg(long, value_name = "FILE")]
    pub(crate) problem: Option<PathBuf>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum ScenarioArg {
    WindGust,
    AssistanceLevels,
    LaneChange,
    LaneKeeping,
    /// The paper's three tests.
    Paper,
}

#[derive(Args, Debug)]
pub(crate) struct FleetArgs {
    /// The server, e.g. http://127.0.0.1:50051.
    #[arg(long, value_name = "URL", env = "DSAS_SERVER")]
    pub(crate) server: String,
    #[command(flatten)]
    pub(crate) remote: RemoteArgs,
    /// Simulators run at once, each with its own Step stream and connection.
    #[arg(long, default_value_t = 8)]
    pub(crate) clients: usize,
    /// The scenario every simulator drives.
    #[arg(long, value_enum, default_value = "wind-gust")]
    pub(crate) scenario: ScenarioArg,
    /// Distinct vehicles (client i drives the Table 1 car + 100 kg * (i mod N)): N gain sets in play.
    #[arg(long, default_value_t = 1)]
    pub(crate) vehicles: usize,
    #[command(flatten)]
    pub(crate) scenario_args: ScenarioArgs,
    /// The server's Prometheus endpoint, to report its dsas_syntheses_total.
    #[arg(long, value_name = "URL")]
    pub(crate) metrics: Option<String>,
    /// Write each client's trace (every 10th step) and summary under DIR/client-NNN/.
    #[arg(long, value_name = "DIR")]
    pub(crate) out: Option<PathBuf>,
    /// No human report.
    #[arg(long, short)]
    pub(crate) quiet: bool,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    pub(crate) json: bool,
    /// All clients on one StepBatch stream: the vehicles simulated in this process in parallel, one
    /// message a step for all of them (with --out, every vehicle's trace is kept until the end).
    #[arg(long)]
    pub(crate) batch: bool,
}

#[derive(Args, Debug)]
pub(crate) struct CampaignArgs {
    #[command(flatten)]
    pub(crate) source: Source,
    #[command(flatten)]
    pub(crate) remote: RemoteArgs,
    /// Runs to draw.
    #[arg(long, default_value_t = 1000)]
    pub(crate) runs: u64,
    /// The campaign's seed: run i of seed S is the same run whatever --runs is.
    #[arg(long, default_value_t = 1)]
    pub(crate) seed: u64,
    /// The declared space as JSON (camelCase keys of `Space`; missing keys take their defaults).
    #[arg(long, value_name = "FILE")]
    pub(crate) space: Option<PathBuf>,
    /// Road files (.xodr, .csv) for a share of the runs (the space's roadShare).
    #[arg(long, value_name = "DIR")]
    pub(crate) roads: Option<PathBuf>,
    #[command(flatten)]
    pub(crate) road_args: RoadArgs,
    /// JSON of the Problem whose gain set every run uses (default: the paper's; with --roads, the
    /// lane-keeping scenario's, which covers curves).
    #[arg(long, value_name = "FILE")]
    pub(crate) problem: Option<PathBuf>,
    /// Override the space's run length, s.
    #[arg(long)]
    pub(crate) duration: Option<f64>,
    /// With --server: runs per StepBatch stream (in lockstep).
    #[arg(long, default_value_t = 1000)]
    pub(crate) batch_size: usize,
    /// Run only run N of the campaign, with its whole trace, summary and plots (a replay).
    #[arg(long, value_name = "N")]
    pub(crate) replay: Option<u64>,
    /// Output directory.
    #[arg(long, default_value = "dsas-campaign")]
    pub(crate) out: PathBuf,
    /// Local gain-set cache directory (default OUT/gain-sets; not used with --server).
    #[arg(long, value_name = "DIR", env = "DSAS_CACHE")]
    pub(crate) cache: Option<PathBuf>,
    /// Skip the plots.
    #[arg(long)]
    pub(crate) no_plots: bool,
    /// No progress bar or human report.
    #[arg(long, short)]
    pub(crate) quiet: bool,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    pub(crate) json: bool,
}

#[cfg(feature = "demo")]
#[derive(Args, Debug)]
pub(crate) struct DemoArgs {
    /// Output directory.
    #[arg(long, default_value = "dsas-out")]
    pub(crate) out: PathBuf,
    /// Keep the gain store in DIR (default: a temporary store, removed afterwards).
    #[arg(long, value_name = "DIR")]
    pub(crate) store: Option<PathBuf>,
    /// Scenarios (default: the paper's three tests).
    #[arg(value_enum)]
    pub(crate) scenarios: Vec<ScenarioArg>,
    #[command(flatten)]
    pub(crate) scenario_args: ScenarioArgs,
    #[command(flatten)]
    pub(crate) output: OutputArgs,
}

#[derive(Args, Debug)]
pub(crate) struct RunArgs {
    /// Scenario(s) to run.
    #[arg(required = true, value_enum)]
    pub(crate) scenarios: Vec<ScenarioArg>,
    #[command(flatten)]
    pub(crate) source: Source,
    #[command(flatten)]
    pub(crate) remote: RemoteArgs,
    /// Output directory.
    #[arg(long, default_value = "dsas-out")]
    pub(crate) out: PathBuf,
    #[command(flatten)]
    pub(crate) scenario_args: ScenarioArgs,
    /// Use this gain set (JSON of `dsas synth --json`) instead of the scenario's own.
    #[arg(long, value_name = "FILE")]
    pub(crate) gain_set: Option<PathBuf>,
    /// Local gain-set cache directory (default OUT/gain-sets; not used with --server).
    #[arg(long, value_name = "DIR", env = "DSAS_CACHE")]
    pub(crate) cache: Option<PathBuf>,
    #[command(flatten)]
    pub(crate) output: OutputArgs,
}

/// What a scenario run writes and prints.
#[derive(Args, Debug, Clone)]
pub(crate) struct OutputArgs {
    /// Write every N-th step to trace.csv (1 = every step).
    #[arg(long, default_value_t = 1)]
    pub(crate) trace_every: usize,
    /// Skip the plots.
    #[arg(long)]
    pub(crate) no_plots: bool,
    /// No progress bars or human report.
    #[arg(long, short)]
    pub(crate) quiet: bool,
    /// Print the summaries as JSON on stdout.
    #[arg(long)]
    pub(crate) json: bool,
}

/// The scenarios named, in order, each once (`paper` is the three tests).
pub(crate) fn kinds_of(args: &[ScenarioArg]) -> Vec<ScenarioKind> {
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
