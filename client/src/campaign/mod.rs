//! `dsas campaign`: a validation campaign of many runs drawn deterministically from a seed over a declared
//! [`Space`], run in process (rayon, one run per task) or through a server (`StepBatch`, many runs per
//! message). Each run keeps no trace: its figures are gathered on the fly ([`Record`]). The report is
//! `summary.json`, `runs.csv` (one row per run) and three plots; the certificate is checked empirically:
//! no run inside the certified envelope ([`RunSpec::in_envelope`]) may leave E(P), and any that does is
//! printed with its replay command.

pub mod plots;
pub mod space;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use dsas_control::{GainSet, Problem};
use rayon::prelude::*;
use serde::Serialize;

use crate::error::{ClientError, Context};
use crate::remote::{BatchSession, Remote, RemoteConfig};
use crate::report::summary::MaxAbs;
use crate::run::{progress, run_scenario, Output};
use crate::scenario::{self, Phase, Scenario, ScenarioKind};
use crate::sim::driver::HumanDriverParams;
use crate::sim::speed::{RoadSpeed, SpeedProfile};
use crate::sim::{
    DriverKind, LocalController, Profile, Road, RoadOptions, Sample, SimConfig, Vehicle,
};
use crate::synth;

pub use space::{DriverSpec, RunSpec, Space};

/// Where the control of a campaign comes from.
#[derive(Debug, Clone)]
pub enum CampaignSource {
    /// In process: the gain set from the local cache directory or a synthesis into it.
    Local { cache: PathBuf },
    /// A server: `Synthesize`, then `batch_size` runs at a time on one `StepBatch` stream.
    Server {
        remote: RemoteConfig,
        batch_size: usize,
    },
}

#[derive(Debug, Clone)]
pub struct CampaignOptions {
    pub runs: u64,
    pub seed: u64,
    pub space: Space,
    /// Road files (`.xodr`, `.csv`) for a share of the runs.
    pub roads_dir: Option<PathBuf>,
    pub road_options: RoadOptions,
    /// The problem whose gain set every run uses; `None`: the paper's, or with `roads_dir` the lane-keeping
    /// scenario's (it covers curves with the feedforward).
    pub problem: Option<Problem>,
    pub source: CampaignSource,
    pub out: PathBuf,
    pub plots: bool,
    pub quiet: bool,
}

/// Most runs of one campaign (each run's draw is kept for its report row).
pub const MAX_RUNS: u64 = 10_000_000;
/// Most runs on one StepBatch stream: a message of that many samples stays well inside the server's
/// 4 MiB message limit, and its answer's vector inside the codec's pool.
pub const MAX_BATCH_SIZE: usize = dsas_proto::codec::POOL_MAX_LEN;

/// The speed-profile bound on road files, m/s^2: that of `dsas run lane-keeping`.
const ROAD_LATERAL_ACCEL_MPS2: f64 = scenario::LANE_KEEPING_LATERAL_ACCEL_MPS2;

/// What is fixed for every run of a campaign.
struct Setting {
    gain_set: GainSet,
    roads: Vec<Road>,
    straight: Road,
    premise: (f64, f64),
}

impl Setting {
    /// The simulator configuration of `spec` and the road it drives.
    fn config(&self, space: &Space, spec: &RunSpec) -> (SimConfig, ScenarioKind, &Road) {
        let g = &self.gain_set;
        let driver = match spec.driver {
            DriverSpec::Linear => DriverKind::Linear(g.problem.driver),
            DriverSpec::Human {
                gain_scale,
                delay_s,
                ..
            } => {
                let d = HumanDriverParams::default();
                DriverKind::Human(HumanDriverParams {
                    k_p: d.k_p * gain_scale,
                    k_c: d.k_c * gain_scale,
                    delay_s,
                    ..d
                })
            }
        };
        let mut cfg = scenario::base_config(space.duration_s, spec.speed_mps, driver);
        cfg.dt_s = space.dt_s;
        cfg.vehicle = g.problem.vehicle;
        cfg.engagement = Profile::constant(match spec.driver {
            DriverSpec::Linear => 1.0,
            DriverSpec::Human { engagement, .. } => engagement,
        });
        let on = spec.wind_onset_s;
        cfg.wind_n = Profile::steps(0.0, &[(on, spec.wind_n), (on + spec.wind_length_s, 0.0)]);
        cfg.driver_state = match spec.driver_state_change {
            Some((level, at)) => Profile::steps(spec.driver_state_start, &[(at, level)]),
            None => Profile::constant(spec.driver_state_start),
        };
        let (kind, road) = match spec.road {
            None => (ScenarioKind::WindGust, &self.straight),
            Some(k) => {
                let road = &self.roads[k];
                let v_floor = self.premise.0 + 1.0;
                let speed = RoadSpeed::new(
                    road,
                    v_floor,
                    spec.speed_mps.max(v_floor),
                    ROAD_LATERAL_ACCEL_MPS2,
                    1.5,
                    1.0,
                );
                cfg.start_s = road.start_s();
                cfg.start_speed_mps = speed.at(road.start_s());
                // Stop 30 m before the road's end (the look-ahead needs road ahead).
                let (mut t, mut s) = (0.0, road.start_s());
                while s < road.end_s() - 30.0 && t < space.duration_s {
                    t += 1.0 / speed.at(s);
                    s += 1.0;
                }
                cfg.duration_s = t.clamp(space.dt_s, space.duration_s);
                cfg.speed = SpeedProfile::Road(speed);
                (ScenarioKind::LaneKeeping, road)
            }
        };
        (cfg, kind, road)
    }
}

/// What a run measured, gathered sample by sample. E(P) and `mu` are the law's, so they count only on the
/// steps it evaluated: a step with an outage (no answer) or a fault (the law withheld, the torque on its
/// ramp) carries no `x'Px`, and is counted in `unevaluated` instead.
#[derive(Debug, Clone, Default)]
pub struct Record {
    pub max_abs: MaxAbs,
    pub steps: u64,
    pub outside: u64,
    pub first_exit_s: Option<f64>,
    pub max_lyapunov: f64,
    pub mu_sum: f64,
    pub saturated: u64,
    pub beyond_curvature: u64,
    pub faults: u64,
    pub outages: u64,
}

impl Record {
    pub fn add(&mut self, s: &Sample) {
        self.max_abs.add(s);
        self.steps += 1;
        if !s.controller_ok {
            self.outages += 1;
            return;
        }
        if !s.fault.is_empty() {
            self.faults += 1;
            return;
        }
        if !s.in_invariant_set {
            self.outside += 1;
            self.first_exit_s.get_or_insert(s.t);
        }
        self.max_lyapunov = self.max_lyapunov.max(s.lyapunov);
        self.mu_sum += s.mu;
        self.saturated += u64::from(s.saturated);
        self.beyond_curvature += u64::from(s.beyond_curvature_bound);
    }

    /// Steps the law evaluated.
    pub fn evaluated(&self) -> u64 {
        self.steps - self.faults - self.outages
    }
}

/// One row of `runs.csv`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunRow {
    pub run: u64,
    pub seed: u64,
    pub in_envelope: bool,
    pub road: String,
    pub speed_mps: f64,
    pub wind_n: f64,
    pub wind_fraction: f64,
    pub wind_onset_s: f64,
    pub wind_length_s: f64,
    pub driver: &'static str,
    pub engagement: f64,
    pub driver_gain_scale: Option<f64>,
    pub driver_delay_s: Option<f64>,
    pub driver_state_start: f64,
    pub driver_state_change_s: Option<f64>,
    pub driver_state_after: Option<f64>,
    pub duration_s: f64,
    pub steps: u64,
    pub constraints_respected: bool,
    pub left_invariant_set: bool,
    pub time_outside_invariant_set_s: f64,
    pub first_exit_s: Option<f64>,
    pub max_lyapunov: f64,
    pub max_abs_y_l: f64,
    pub max_abs_y_front: f64,
    pub max_abs_r: f64,
    pub max_abs_psi_l: f64,
    pub max_abs_delta_dot: f64,
    pub max_abs_assist_torque: f64,
    pub max_abs_driver_torque: f64,
    /// Over the steps the law evaluated (neither a fault nor an outage), as `saturated_fraction`.
    pub mu_mean: f64,
    pub saturated_fraction: f64,
    pub beyond_curvature_steps: u64,
    pub law_fault_steps: u64,
    pub outage_steps: u64,
}

fn row(set: &Setting, spec: &RunSpec, r: &Record, dt: f64) -> RunRow {
    let c = set.gain_set.problem.design.constraints;
    let n = r.evaluated().max(1) as f64;
    let (engagement, scale, delay) = match spec.driver {
        DriverSpec::Linear => (1.0, None, None),
        DriverSpec::Human {
            engagement,
            gain_scale,
            delay_s,
        } => (engagement, Some(gain_scale), Some(delay_s)),
    };
    RunRow {
        run: spec.run,
        seed: spec.seed,
        in_envelope: spec.in_envelope(set.gain_set.wind_bound_n, set.premise),
        road: spec.road.map_or_else(
            || "straight".to_string(),
            |k| set.roads[k].name().to_string(),
        ),
        speed_mps: spec.speed_mps,
        wind_n: spec.wind_n,
        wind_fraction: spec.wind_fraction,
        wind_onset_s: spec.wind_onset_s,
        wind_length_s: spec.wind_length_s,
        driver: match spec.driver {
            DriverSpec::Linear => "linear",
            DriverSpec::Human { .. } => "human",
        },
        engagement,
        driver_gain_scale: scale,
        driver_delay_s: delay,
        driver_state_start: spec.driver_state_start,
        driver_state_change_s: spec.driver_state_change.map(|c| c.1),
        driver_state_after: spec.driver_state_change.map(|c| c.0),
        duration_s: r.steps as f64 * dt,
        steps: r.steps,
        constraints_respected: r.max_abs.respects(&c),
        left_invariant_set: r.outside > 0,
        time_outside_invariant_set_s: r.outside as f64 * dt,
        first_exit_s: r.first_exit_s,
        max_lyapunov: r.max_lyapunov,
        max_abs_y_l: r.max_abs.y_l,
        max_abs_y_front: r.max_abs.y_front,
        max_abs_r: r.max_abs.r,
        max_abs_psi_l: r.max_abs.psi_l,
        max_abs_delta_dot: r.max_abs.delta_dot,
        max_abs_assist_torque: r.max_abs.assist_torque,
        max_abs_driver_torque: r.max_abs.driver_torque,
        mu_mean: r.mu_sum / n,
        saturated_fraction: r.saturated as f64 / n,
        beyond_curvature_steps: r.beyond_curvature,
        law_fault_steps: r.faults,
        outage_steps: r.outages,
    }
}

/// A run inside the envelope that left E(P).
#[derive(Debug, Clone, Serialize)]
pub struct Violation {
    pub run: u64,
    pub seed: u64,
    pub first_exit_s: Option<f64>,
    pub max_lyapunov: f64,
    /// The command that runs it again with its whole trace.
    pub replay: String,
}

/// The runs of one wind-amplitude bin.
#[derive(Debug, Clone, Serialize)]
pub struct WindBin {
    /// `[lo, hi)` as fractions of the certified wind bound.
    pub fraction_lo: f64,
    pub fraction_hi: f64,
    pub runs: u64,
    pub constraints_respected_share: f64,
    pub left_invariant_set_share: f64,
    pub max_abs_y_l: f64,
}

/// The runs inside the certified envelope and what the certificate says of them.
#[derive(Debug, Clone, Serialize)]
pub struct Envelope {
    pub definition: String,
    pub runs: u64,
    pub left_invariant_set: u64,
    pub max_lyapunov: f64,
    /// Largest `|y_l|` of these runs, m, against `sqrt(gamma)`.
    pub max_abs_y_l: f64,
    pub output_bound_m: f64,
    pub constraints_respected_share: f64,
    /// No run inside the envelope left E(P) on a step the law evaluated (true, and says nothing, when
    /// `runs` is 0).
    pub certificate_holds: bool,
    pub violations: Vec<Violation>,
    /// Runs inside the envelope with steps the law did not evaluate (faults, outages): E(P) is unknown
    /// there, so they are checked only on their other steps.
    pub runs_with_unevaluated_steps: Vec<u64>,
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct CampaignSummary {
    pub seed: u64,
    pub runs: u64,
    pub source: String,
    pub gain_set_id: String,
    pub wind_bound_n: f64,
    pub wind_capacity_n: f64,
    pub output_bound_m: f64,
    pub speed_premise_mps: [f64; 2],
    pub space: Space,
    pub roads: Vec<String>,
    pub steps_total: u64,
    pub wall_seconds: f64,
    pub vehicle_steps_per_second: f64,
    pub constraints_respected_share: f64,
    pub left_invariant_set_runs: u64,
    pub envelope: Envelope,
    pub by_wind: Vec<WindBin>,
    pub files: Vec<PathBuf>,
}

/// The road files of `dir` (`.xodr`, `.csv`), in name order, each read once.
fn load_roads(dir: &Path, opts: &RoadOptions) -> Result<Vec<Road>, ClientError> {
    let entries = std::fs::read_dir(dir).map_err(|e| ClientError::io("read", dir, e))?;
    let mut paths: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "xodr" || e == "csv"))
        .collect();
    paths.sort();
    if paths.is_empty() {
        return Err(ClientError::usage(format!(
            "--roads {}: no .xodr or .csv road file in it",
            dir.display()
        )));
    }
    paths
        .iter()
        .map(|p| Road::from_file_with(p, opts))
        .collect()
}

fn setting(o: &CampaignOptions) -> Result<Setting, ClientError> {
    let roads = match &o.roads_dir {
        Some(d) => load_roads(d, &o.road_options)?,
        None => Vec::new(),
    };
    let problem = o.problem.clone().unwrap_or_else(|| {
        scenario::scenario_problem(if roads.is_empty() {
            ScenarioKind::WindGust
        } else {
            ScenarioKind::LaneKeeping
        })
    });
    let gain_set = match &o.source {
        CampaignSource::Local { cache } => synth::obtain(&problem, Some(cache))?.0,
        CampaignSource::Server { remote, .. } => {
            Remote::new(remote.clone())?
                .synthesize(&problem)
                .context("Synthesize")?
                .0
        }
    };
    let premise = (
        gain_set.premises.speed_min_mps,
        gain_set.premises.speed_max_mps,
    );
    o.space.validate(premise.0, premise.1)?;
    let straight = scenario::straight(premise.1 * o.space.duration_s + 500.0)?;
    Ok(Setting {
        gain_set,
        roads,
        straight,
        premise,
    })
}

fn specs(o: &CampaignOptions, set: &Setting) -> Vec<RunSpec> {
    (0..o.runs)
        .map(|i| {
            RunSpec::draw(
                &o.space,
                o.seed,
                i,
                set.gain_set.wind_bound_n,
                set.premise,
                set.roads.len(),
            )
        })
        .collect()
}

/// In process: every run on its own (rayon), with the law behind the safety stage.
fn run_local(o: &CampaignOptions, set: &Setting, specs: &[RunSpec]) -> Vec<Record> {
    let pb = progress(specs.len() as u64, "campaign", o.quiet);
    let done = AtomicU64::new(0);
    let records = specs
        .par_iter()
        .map(|spec| {
            let (cfg, _, road) = set.config(&o.space, spec);
            let mut ctl = LocalController::new(&set.gain_set);
            let mut rec = Record::default();
            crate::sim::run(&cfg, road, &mut ctl, |s| rec.add(s));
            let n = done.fetch_add(1, Ordering::Relaxed) + 1;
            if n % 16 == 0 {
                pb.set_position(n);
            }
            rec
        })
        .collect();
    pb.finish_and_clear();
    records
}

/// Through a server: `batch_size` runs at a time on one `StepBatch` stream, in lockstep (a run that has
/// ended leaves the messages).
fn run_server(
    o: &CampaignOptions,
    set: &Setting,
    specs: &[RunSpec],
    remote: &RemoteConfig,
    batch_size: usize,
) -> Result<Vec<Record>, ClientError> {
    let pb = progress(specs.len() as u64, "campaign", o.quiet);
    let mut records = Vec::with_capacity(specs.len());
    for chunk in specs.chunks(batch_size.max(1)) {
        let configs: Vec<(SimConfig, ScenarioKind, &Road)> =
            chunk.iter().map(|s| set.config(&o.space, s)).collect();
        let mut vehicles: Vec<(Vehicle<'_>, Record)> = configs
            .iter()
            .map(|(cfg, _, road)| {
                (
                    Vehicle::new(cfg, road, remote.url.clone()),
                    Record::default(),
                )
            })
            .collect();
        let mut session =
            BatchSession::new(Remote::new(remote.clone())?, vec![set.gain_set.id.clone()]);
        loop {
            let samples: Vec<dsas_proto::v1::VehicleSample> = vehicles
                .par_iter_mut()
                .enumerate()
                .filter(|(_, (v, _))| !v.done())
                .map(|(i, (v, _))| {
                    let (seq, t, input) = v.measure();
                    dsas_proto::v1::VehicleSample {
                        vehicle: i as u32,
                        gain_set_index: 0,
                        step: Some(dsas_proto::v1::StepRequest::from_law_input(
                            String::new(),
                            seq,
                            t,
                            &input,
                        )),
                    }
                })
                .collect();
            if samples.is_empty() {
                break;
            }
            // The samples are the not-yet-done vehicles in order (measure() does not change that).
            let answers = session.exchange(samples);
            let work: Vec<_> = vehicles
                .iter_mut()
                .filter(|(v, _)| !v.done())
                .zip(answers)
                .collect();
            work.into_par_iter()
                .for_each(|((v, rec), a)| rec.add(&v.advance(a)));
        }
        records.extend(vehicles.into_iter().map(|(_, r)| r));
        pb.set_position(records.len() as u64);
    }
    pb.finish_and_clear();
    Ok(records)
}

/// Run the campaign, write its report under `o.out`, and return its summary. A run inside the
/// envelope that left E(P) is [`ClientError::CertificateViolated`], after the reports are written.
pub fn run_campaign(o: &CampaignOptions) -> Result<CampaignSummary, ClientError> {
    if !(1..=MAX_RUNS).contains(&o.runs) {
        return Err(ClientError::usage(format!(
            "--runs {}: must be in [1, {MAX_RUNS}]",
            o.runs
        )));
    }
    if let CampaignSource::Server { batch_size, .. } = &o.source {
        if !(1..=MAX_BATCH_SIZE).contains(batch_size) {
            return Err(ClientError::usage(format!(
                "--batch-size {batch_size}: must be in [1, {MAX_BATCH_SIZE}]"
            )));
        }
    }
    let set = setting(o)?;
    let specs = specs(o, &set);
    let t0 = Instant::now();
    let (records, source) = match &o.source {
        CampaignSource::Local { .. } => (run_local(o, &set, &specs), "local".to_string()),
        CampaignSource::Server { remote, batch_size } => (
            run_server(o, &set, &specs, remote, *batch_size)?,
            remote.url.clone(),
        ),
    };
    let wall = t0.elapsed().as_secs_f64();
    let rows: Vec<RunRow> = specs
        .iter()
        .zip(&records)
        .map(|(s, r)| row(&set, s, r, o.space.dt_s))
        .collect();
    let mut summary = summarize(o, &set, &rows, source, wall);
    std::fs::create_dir_all(&o.out).map_err(|e| ClientError::io("create", &o.out, e))?;
    for (name, json) in [
        (SPACE_FILE, serde_json::to_string_pretty(&o.space)),
        (
            PROBLEM_FILE,
            serde_json::to_string_pretty(&set.gain_set.problem),
        ),
    ] {
        let p = o.out.join(name);
        let json = json.map_err(|e| ClientError::Internal(format!("{name}: {e}")))?;
        std::fs::write(&p, json + "\n").map_err(|e| ClientError::io("write", &p, e))?;
        summary.files.push(p);
    }
    let csv_path = o.out.join("runs.csv");
    write_rows(&csv_path, &rows)?;
    summary.files.push(csv_path);
    if o.plots {
        summary
            .files
            .extend(plots::plot_campaign(&o.out, &summary, &rows)?);
    }
    let p = o.out.join("summary.json");
    summary.files.push(p.clone());
    let json = serde_json::to_string_pretty(&summary)
        .map_err(|e| ClientError::Internal(format!("summary as JSON: {e}")))?;
    std::fs::write(&p, json + "\n").map_err(|e| ClientError::io("write", &p, e))?;
    Ok(summary)
}

/// The error to return for a summary whose envelope runs left E(P), if any.
pub fn violations(s: &CampaignSummary) -> Result<(), ClientError> {
    if s.envelope.certificate_holds {
        return Ok(());
    }
    let list: Vec<String> = s
        .envelope
        .violations
        .iter()
        .map(|v| format!("run {} (seed {}): {}", v.run, v.seed, v.replay))
        .collect();
    Err(ClientError::CertificateViolated(format!(
        "{} of {} runs inside the certified envelope left E(P):\n  {}",
        s.envelope.violations.len(),
        s.envelope.runs,
        list.join("\n  ")
    )))
}

fn write_rows(path: &Path, rows: &[RunRow]) -> Result<(), ClientError> {
    let io = |e: csv::Error| ClientError::Internal(format!("{}: {e}", path.display()));
    let mut w = csv::Writer::from_path(path).map_err(io)?;
    for r in rows {
        w.serialize(r).map_err(io)?;
    }
    w.flush().map_err(|e| ClientError::io("write", path, e))
}

fn share(n: usize, of: usize) -> f64 {
    if of == 0 {
        0.0
    } else {
        n as f64 / of as f64
    }
}

/// Width of a wind bin, as a fraction of the certified bound: 0.1 up to twice the bound, else 0.5 (1 is
/// always a bin edge).
pub fn wind_bin(max_fraction: f64) -> f64 {
    if max_fraction <= 2.0 {
        0.1
    } else {
        0.5
    }
}

fn summarize(
    o: &CampaignOptions,
    set: &Setting,
    rows: &[RunRow],
    source: String,
    wall: f64,
) -> CampaignSummary {
    let g = &set.gain_set;
    let inside: Vec<&RunRow> = rows.iter().filter(|r| r.in_envelope).collect();
    let violations: Vec<Violation> = inside
        .iter()
        .filter(|r| r.left_invariant_set)
        .map(|r| Violation {
            run: r.run,
            seed: r.seed,
            first_exit_s: r.first_exit_s,
            max_lyapunov: r.max_lyapunov,
            replay: replay_command(o, r.run),
        })
        .collect();
    let w = wind_bin(o.space.wind_fraction[1]);
    let bins = (o.space.wind_fraction[1] / w - 1e-9).ceil().max(1.0) as usize;
    let by_wind = (0..bins)
        .map(|b| {
            let (lo, hi) = (b as f64 * w, (b + 1) as f64 * w);
            let last = b + 1 == bins;
            let in_bin: Vec<&RunRow> = rows
                .iter()
                .filter(|r| r.wind_fraction >= lo && (r.wind_fraction < hi || last))
                .collect();
            WindBin {
                fraction_lo: lo,
                fraction_hi: hi,
                runs: in_bin.len() as u64,
                constraints_respected_share: share(
                    in_bin.iter().filter(|r| r.constraints_respected).count(),
                    in_bin.len(),
                ),
                left_invariant_set_share: share(
                    in_bin.iter().filter(|r| r.left_invariant_set).count(),
                    in_bin.len(),
                ),
                max_abs_y_l: in_bin.iter().map(|r| r.max_abs_y_l).fold(0.0, f64::max),
            }
        })
        .collect();
    let steps_total: u64 = rows.iter().map(|r| r.steps).sum();
    CampaignSummary {
        seed: o.seed,
        runs: o.runs,
        source,
        gain_set_id: g.id.clone(),
        wind_bound_n: g.wind_bound_n,
        wind_capacity_n: g.wind_capacity_n,
        output_bound_m: g.output_bound,
        speed_premise_mps: [set.premise.0, set.premise.1],
        space: o.space.clone(),
        roads: set.roads.iter().map(|r| r.name().to_string()).collect(),
        steps_total,
        wall_seconds: wall,
        vehicle_steps_per_second: crate::stats::per_second(steps_total, wall),
        constraints_respected_share: share(
            rows.iter().filter(|r| r.constraints_respected).count(),
            rows.len(),
        ),
        left_invariant_set_runs: rows.iter().filter(|r| r.left_invariant_set).count() as u64,
        envelope: Envelope {
            definition:
                "the linear driver (6) at engagement 1, |wind| <= the certified bound, speed \
                         inside the premise range, a straight road, from rest on the lane centre"
                    .into(),
            runs: inside.len() as u64,
            left_invariant_set: violations.len() as u64,
            max_lyapunov: inside.iter().map(|r| r.max_lyapunov).fold(0.0, f64::max),
            max_abs_y_l: inside.iter().map(|r| r.max_abs_y_l).fold(0.0, f64::max),
            output_bound_m: g.output_bound,
            constraints_respected_share: share(
                inside.iter().filter(|r| r.constraints_respected).count(),
                inside.len(),
            ),
            certificate_holds: violations.is_empty(),
            violations,
            runs_with_unevaluated_steps: inside
                .iter()
                .filter(|r| r.law_fault_steps + r.outage_steps > 0)
                .map(|r| r.run)
                .collect(),
        },
        by_wind,
        files: Vec::new(),
    }
}

/// The command line that replays run `run` of this campaign with its whole trace: the space and the
/// problem as [`run_campaign`] wrote them into the output directory, the same roads and control source.
fn replay_command(o: &CampaignOptions, run: u64) -> String {
    let q = |v: &str| {
        if !v.is_empty()
            && v.chars()
                .all(|c| c.is_ascii_alphanumeric() || "_./:=-+,@%".contains(c))
        {
            v.to_string()
        } else {
            format!("'{}'", v.replace('\'', "'\\''"))
        }
    };
    let p = |p: &Path| q(&p.display().to_string());
    let mut c = format!(
        "dsas campaign --seed {} --replay {run} --space {} --problem {}",
        o.seed,
        p(&o.out.join(SPACE_FILE)),
        p(&o.out.join(PROBLEM_FILE))
    );
    match &o.source {
        CampaignSource::Local { cache } => c.push_str(&format!(" --local --cache {}", p(cache))),
        CampaignSource::Server { remote, .. } => {
            c.push_str(&format!(" --server {}", q(&remote.url)));
            if let Some(ca) = &remote.tls_ca {
                c.push_str(&format!(" --tls-ca {}", p(ca)));
            }
            if let Some(d) = &remote.tls_domain {
                c.push_str(&format!(" --tls-domain {}", q(d)));
            }
            if remote.auth_token.is_some() {
                c.push_str(" (with DSAS_AUTH_TOKEN set)");
            }
        }
    }
    if let Some(d) = &o.roads_dir {
        c.push_str(&format!(
            " --roads {} --lane {}",
            p(d),
            q(&o.road_options.lane.to_string())
        ));
        if let Some(id) = &o.road_options.road_id {
            c.push_str(&format!(" --road-id {}", q(id)));
        }
    }
    c.push_str(&format!(" --out {}", p(&o.out.join("replay"))));
    c
}

/// The space and the problem of a campaign, written beside its report for replays.
pub const SPACE_FILE: &str = "space.json";
pub const PROBLEM_FILE: &str = "problem.json";

/// Run `run` of the campaign alone, with its whole trace, summary and plots under `o.out/run-NNNNNN/`.
pub fn replay(o: &CampaignOptions, run: u64) -> Result<crate::run::RunResult, ClientError> {
    let set = setting(o)?;
    let spec = RunSpec::draw(
        &o.space,
        o.seed,
        run,
        set.gain_set.wind_bound_n,
        set.premise,
        set.roads.len(),
    );
    let (cfg, kind, road) = set.config(&o.space, &spec);
    let name = format!("run-{run:06}");
    let scn = Scenario {
        kind,
        title: format!("campaign seed {} {name} on {}", o.seed, road.name()),
        description: format!("{spec:?}"),
        phases: vec![Phase {
            name: "run".into(),
            description: "the whole run".into(),
            t_start: 0.0,
            t_end: cfg.duration_s,
        }],
        name,
        config: cfg,
        road: road.clone(),
        notes: vec![format!(
            "campaign run {run} of seed {}: inside the certified envelope: {}",
            o.seed,
            spec.in_envelope(set.gain_set.wind_bound_n, set.premise)
        )],
        problem: set.gain_set.problem.clone(),
    };
    let out = Output {
        dir: o.out.clone(),
        trace_every: 1,
        plots: o.plots,
    };
    match &o.source {
        CampaignSource::Local { .. } => {
            let mut ctl = LocalController::new(&set.gain_set);
            run_scenario(&scn, &set.gain_set, &mut ctl, Some(&out), o.quiet)
        }
        CampaignSource::Server { remote, .. } => {
            let mut ctl = Remote::new(remote.clone())?.controller(&set.gain_set);
            run_scenario(&scn, &set.gain_set, &mut ctl, Some(&out), o.quiet)
        }
    }
}

/// The human report.
pub fn describe(s: &CampaignSummary) -> String {
    use std::fmt::Write as _;
    let mut o = String::new();
    let e = &s.envelope;
    let _ = writeln!(
        o,
        "campaign: {} runs of seed {} ({}), gain set {}",
        s.runs,
        s.seed,
        s.source,
        &s.gain_set_id[..16.min(s.gain_set_id.len())]
    );
    let _ = writeln!(
        o,
        "  {} vehicle-steps in {:.1} s = {:.0} steps/s",
        s.steps_total, s.wall_seconds, s.vehicle_steps_per_second
    );
    let _ = writeln!(
        o,
        "  (24) respected in {:.1} % of the runs; {} runs left E(P)",
        100.0 * s.constraints_respected_share,
        s.left_invariant_set_runs
    );
    let _ = writeln!(
        o,
        "  inside the certified envelope ({} runs; wind <= {:.1} N): {} left E(P), max x'Px {:.3}, max |y_l| {:.3} m against sqrt(gamma) = {:.3} m",
        e.runs, s.wind_bound_n, e.left_invariant_set, e.max_lyapunov, e.max_abs_y_l, e.output_bound_m
    );
    for v in &e.violations {
        let _ = writeln!(
            o,
            "  VIOLATION run {} (seed {}): {}",
            v.run, v.seed, v.replay
        );
    }
    for f in &s.files {
        let _ = writeln!(o, "  {}", f.display());
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    fn summary(violations: Vec<Violation>) -> CampaignSummary {
        CampaignSummary {
            seed: 4,
            runs: 10,
            source: "local".into(),
            gain_set_id: "x".into(),
            wind_bound_n: 185.0,
            wind_capacity_n: 195.0,
            output_bound_m: 0.23,
            speed_premise_mps: [9.0, 25.0],
            space: Space::default(),
            roads: Vec::new(),
            steps_total: 0,
            wall_seconds: 0.0,
            vehicle_steps_per_second: 0.0,
            constraints_respected_share: 1.0,
            left_invariant_set_runs: violations.len() as u64,
            envelope: Envelope {
                definition: String::new(),
                runs: 3,
                left_invariant_set: violations.len() as u64,
                max_lyapunov: 0.0,
                max_abs_y_l: 0.0,
                output_bound_m: 0.23,
                constraints_respected_share: 1.0,
                certificate_holds: violations.is_empty(),
                violations,
                runs_with_unevaluated_steps: Vec::new(),
            },
            by_wind: Vec::new(),
            files: Vec::new(),
        }
    }

    #[test]
    fn a_run_inside_the_envelope_outside_e_p_is_an_error_with_its_replay() {
        assert!(violations(&summary(Vec::new())).is_ok());
        let e = violations(&summary(vec![Violation {
            run: 7,
            seed: 4,
            first_exit_s: Some(3.2),
            max_lyapunov: 1.01,
            replay: "dsas campaign --local --seed 4 --replay 7".into(),
        }]))
        .unwrap_err();
        assert_eq!(e.exit_code(), crate::error::EXIT_CERTIFICATE_VIOLATED);
        let m = e.to_string();
        assert!(
            m.contains("run 7 (seed 4)") && m.contains("--replay 7"),
            "{m}"
        );
        assert!(describe(&summary(Vec::new())).contains("0 left E(P)"));
    }

    #[test]
    fn steps_without_the_law_do_not_count_as_leaving_e_p() {
        let mut r = Record::default();
        // An outage (no answer) and a fault (the law withheld): no x'Px, whatever the sample says.
        r.add(&Sample::default());
        r.add(&Sample {
            controller_ok: true,
            fault: "missing_input",
            ..Sample::default()
        });
        assert_eq!(
            (r.outside, r.outages, r.faults, r.evaluated()),
            (0, 1, 1, 0)
        );
        assert_eq!(r.first_exit_s, None);
        r.add(&Sample {
            t: 0.5,
            controller_ok: true,
            lyapunov: 1.2,
            mu: 0.4,
            ..Sample::default()
        });
        assert_eq!(
            (r.outside, r.first_exit_s, r.evaluated()),
            (1, Some(0.5), 1)
        );
        assert_eq!((r.max_lyapunov, r.mu_sum), (1.2, 0.4));
    }

    #[test]
    fn the_replay_command_quotes_what_a_shell_would_split() {
        let o = CampaignOptions {
            runs: 1,
            seed: 9,
            space: Space::default(),
            roads_dir: Some(PathBuf::from("my roads;x")),
            road_options: RoadOptions {
                lane: crate::sim::LaneChoice::Id(-2),
                road_id: Some("7".into()),
            },
            problem: None,
            source: CampaignSource::Local {
                cache: PathBuf::from("c"),
            },
            out: PathBuf::from("o"),
            plots: false,
            quiet: true,
        };
        assert_eq!(
            replay_command(&o, 3),
            "dsas campaign --seed 9 --replay 3 --space o/space.json --problem o/problem.json --local \
             --cache c --roads 'my roads;x' --lane -2 --road-id 7 --out o/replay"
        );
    }

    #[test]
    fn wind_bins_have_an_edge_at_the_bound() {
        assert_eq!(wind_bin(1.5), 0.1);
        assert_eq!(wind_bin(16.0), 0.5);
        assert_eq!((1.0 / wind_bin(16.0)).fract(), 0.0);
    }
}
