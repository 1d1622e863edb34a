//! `dsas fleet`: N simulators at once against one server, each on its own thread with its own `Step`
//! stream (and connection), optionally with varied vehicles so that several gain sets are in play.
//!
//! Every client first obtains its gain set (`Synthesize`: the server's single flight or its store), then
//! all clients start stepping together (a barrier), so the stepping phase is measured on its own.

use std::path::PathBuf;
use std::sync::{Arc, Barrier, Mutex};
use std::time::Instant;

use serde::Serialize;

use crate::error::{ClientError, Context};
use crate::remote::{Paced, Remote, RemoteConfig};
use crate::run::{run_scenario, Output};
use crate::scenario::{self, Options, ScenarioKind};
use crate::sim::Controller;

#[derive(Debug, Clone)]
pub struct FleetOptions {
    pub remote: RemoteConfig,
    pub clients: usize,
    pub scenario: ScenarioKind,
    pub scenario_options: Options,
    /// Distinct vehicles: client `i` drives vehicle `i % vehicles`, the Table 1 car with `+100 kg * j`.
    pub vehicles: usize,
    /// Pace every simulator at this multiple of real time.
    pub realtime: Option<f64>,
    /// Write each client's files under `out/client-NNN/`.
    pub out: Option<PathBuf>,
    /// The server's Prometheus endpoint (`http://host:port/metrics`), to report its synthesis count.
    pub metrics_url: Option<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct ClientReport {
    pub client: usize,
    pub gain_set_id: String,
    pub vehicle_mass_kg: f64,
    /// The server had the gain set stored when this client asked.
    pub cached: bool,
    pub synthesize_seconds: f64,
    pub steps: u64,
    pub outage_steps: u64,
    pub reconnects: u64,
    pub constraints_respected: bool,
    pub wall_seconds: f64,
    pub error: Option<String>,
}

#[derive(Debug, Clone, Copy, Serialize, Default)]
pub struct Latency {
    pub samples: u64,
    pub p50_us: f64,
    pub p90_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
    pub mean_us: f64,
}

impl Latency {
    /// Percentiles of round-trip times in ns (nearest rank, [`crate::stats::percentiles`]).
    pub fn of(ns: Vec<u32>) -> Self {
        let mut ns: Vec<u64> = ns.into_iter().map(u64::from).collect();
        crate::stats::percentiles(&mut ns).map_or_else(Self::default, |p| Self {
            samples: p.count,
            p50_us: p.p50_us,
            p90_us: p.p90_us,
            p99_us: p.p99_us,
            max_us: p.max_us,
            mean_us: p.mean_us,
        })
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct FleetReport {
    pub server: String,
    pub scenario: String,
    pub clients: usize,
    pub realtime: Option<f64>,
    pub distinct_gain_sets: usize,
    /// Distinct gain sets that some client received with `cached: false` (a synthesis ran for them).
    pub gain_sets_synthesised: usize,
    /// `dsas_syntheses_total` from the server's metrics, when `--metrics` was given.
    pub server_syntheses_total: Option<f64>,
    pub synthesize_phase_seconds: f64,
    pub step_phase_seconds: f64,
    pub steps_total: u64,
    pub steps_per_second: f64,
    pub step_latency: Latency,
    pub outage_steps: u64,
    pub reconnects: u64,
    pub failed_clients: usize,
    pub errors: Vec<String>,
    pub per_client: Vec<ClientReport>,
}

struct Done {
    report: ClientReport,
    latencies: Vec<u32>,
    stepping_started: Option<Instant>,
    stepping_ended: Option<Instant>,
}

/// Run the fleet; returns its report (client failures are in it, not an `Err`).
pub fn run_fleet(o: &FleetOptions) -> Result<FleetReport, ClientError> {
    if o.clients == 0 {
        return Err(ClientError::usage("--clients must be at least 1"));
    }
    if o.vehicles == 0 {
        return Err(ClientError::usage("--vehicles must be at least 1"));
    }
    if let Some(f) = o.realtime {
        if !(f.is_finite() && f > 0.0) {
            return Err(ClientError::usage("--realtime must be finite and > 0"));
        }
    }
    let base = scenario::build(o.scenario, &o.scenario_options)?;
    let t0 = Instant::now();
    let barrier = Arc::new(Barrier::new(o.clients));
    let results = Arc::new(Mutex::new(Vec::with_capacity(o.clients)));
    let mut threads = Vec::with_capacity(o.clients);
    for i in 0..o.clients {
        let mut scn = base.clone();
        let j = i % o.vehicles;
        scn.problem.vehicle.mass_kg += 100.0 * j as f64;
        scn.config.vehicle = scn.problem.vehicle;
        let cfg = o.remote.clone();
        let barrier = barrier.clone();
        let results = results.clone();
        let realtime = o.realtime;
        let out = o.out.as_ref().map(|d| Output {
            dir: d.join(format!("client-{i:03}")),
            trace_every: 10,
            plots: false,
        });
        let th = std::thread::Builder::new()
            .name(format!("sim-{i}"))
            .spawn(move || {
                let done = client(i, scn, cfg, &barrier, realtime, out.as_ref());
                results.lock().expect("results lock").push(done);
            })
            .map_err(|e| ClientError::Internal(format!("cannot start a simulator thread: {e}")))?;
        threads.push(th);
    }
    for t in threads {
        let _ = t.join();
    }
    let mut done = std::mem::take(&mut *results.lock().expect("results lock"));
    done.sort_by_key(|d| d.report.client);
    let synth_end = done.iter().filter_map(|d| d.stepping_started).min();
    let step_end = done.iter().filter_map(|d| d.stepping_ended).max();
    let step_phase = match (synth_end, step_end) {
        (Some(a), Some(b)) if b > a => (b - a).as_secs_f64(),
        _ => 0.0,
    };
    let mut ids: Vec<&str> = done.iter().map(|d| d.report.gain_set_id.as_str()).collect();
    ids.retain(|s| !s.is_empty());
    ids.sort_unstable();
    ids.dedup();
    let mut synthesised: Vec<&str> = done
        .iter()
        .filter(|d| !d.report.cached && !d.report.gain_set_id.is_empty())
        .map(|d| d.report.gain_set_id.as_str())
        .collect();
    synthesised.sort_unstable();
    synthesised.dedup();
    let steps_total: u64 = done.iter().map(|d| d.report.steps).sum();
    let errors: Vec<String> = done
        .iter()
        .filter_map(|d| {
            d.report
                .error
                .as_ref()
                .map(|e| format!("client {}: {e}", d.report.client))
        })
        .collect();
    let server_syntheses_total = match &o.metrics_url {
        Some(u) => {
            Some(dsas_proto::metrics::fetch(u, "dsas_syntheses_total").context("--metrics")?)
        }
        None => None,
    };
    let report = FleetReport {
        server: o.remote.url.clone(),
        scenario: base.name.clone(),
        clients: o.clients,
        realtime: o.realtime,
        distinct_gain_sets: ids.len(),
        gain_sets_synthesised: synthesised.len(),
        server_syntheses_total,
        synthesize_phase_seconds: synth_end.map_or(0.0, |a| (a - t0).as_secs_f64()),
        step_phase_seconds: step_phase,
        steps_total,
        steps_per_second: if step_phase > 0.0 {
            steps_total as f64 / step_phase
        } else {
            0.0
        },
        step_latency: Latency::of(
            done.iter_mut()
                .flat_map(|d| d.latencies.drain(..))
                .collect(),
        ),
        outage_steps: done.iter().map(|d| d.report.outage_steps).sum(),
        reconnects: done.iter().map(|d| d.report.reconnects).sum(),
        failed_clients: errors.len(),
        errors,
        per_client: done.into_iter().map(|d| d.report).collect(),
    };
    Ok(report)
}

fn client(
    i: usize,
    scn: scenario::Scenario,
    cfg: RemoteConfig,
    barrier: &Barrier,
    realtime: Option<f64>,
    out: Option<&Output>,
) -> Done {
    let mut report = ClientReport {
        client: i,
        gain_set_id: String::new(),
        vehicle_mass_kg: scn.problem.vehicle.mass_kg,
        cached: false,
        synthesize_seconds: 0.0,
        steps: 0,
        outage_steps: 0,
        reconnects: 0,
        constraints_respected: false,
        wall_seconds: 0.0,
        error: None,
    };
    let t = Instant::now();
    let got = Remote::new(cfg)
        .and_then(|mut r| r.synthesize(&scn.problem).map(|(g, cached)| (r, g, cached)));
    report.synthesize_seconds = t.elapsed().as_secs_f64();
    // Everyone waits here, also a client that failed, so that the barrier always opens.
    barrier.wait();
    let (remote, g, cached) = match got {
        Ok(x) => x,
        Err(e) => {
            report.error = Some(e.to_string());
            return Done {
                report,
                latencies: Vec::new(),
                stepping_started: None,
                stepping_ended: None,
            };
        }
    };
    report.gain_set_id = g.id.clone();
    report.cached = cached;
    let steps = (scn.config.duration_s / scn.config.dt_s).round() as usize;
    let mut ctl = remote.controller(&g);
    ctl.record_latencies(steps);
    let started = Instant::now();
    let (res, latencies) = match realtime {
        Some(f) => {
            let mut p = Paced::new(ctl, f);
            let r = run_scenario(&scn, &g, &mut p as &mut dyn Controller, out, true);
            (r, p.into_inner().take_latencies())
        }
        None => {
            let r = run_scenario(&scn, &g, &mut ctl, out, true);
            (r, ctl.take_latencies())
        }
    };
    let ended = Instant::now();
    match res {
        Ok(r) => {
            report.steps = r.summary.steps;
            report.outage_steps = r.summary.controller_outage_steps;
            report.reconnects = r.summary.controller_reconnects;
            report.constraints_respected = r.summary.constraints_respected;
            report.wall_seconds = r.summary.wall_seconds;
        }
        Err(e) => report.error = Some(e.to_string()),
    }
    Done {
        report,
        latencies,
        stepping_started: Some(started),
        stepping_ended: Some(ended),
    }
}

/// The human report.
pub fn describe(r: &FleetReport) -> String {
    use std::fmt::Write as _;
    let mut o = String::new();
    let _ = writeln!(
        o,
        "fleet: {} clients, scenario {}, server {}{}",
        r.clients,
        r.scenario,
        r.server,
        r.realtime
            .map(|f| format!(", paced at {f}x real time"))
            .unwrap_or_default()
    );
    let _ = writeln!(
        o,
        "  gain sets: {} distinct, {} synthesised for this fleet{}; synthesize phase {:.2} s",
        r.distinct_gain_sets,
        r.gain_sets_synthesised,
        r.server_syntheses_total
            .map(|v| format!(" (server dsas_syntheses_total {v})"))
            .unwrap_or_default(),
        r.synthesize_phase_seconds
    );
    let l = &r.step_latency;
    let _ = writeln!(
        o,
        "  steps: {} in {:.2} s = {:.0} steps/s; round trip p50 {:.1} us, p90 {:.1} us, p99 {:.1} us, max {:.1} us",
        r.steps_total, r.step_phase_seconds, r.steps_per_second, l.p50_us, l.p90_us, l.p99_us, l.max_us
    );
    let _ = writeln!(
        o,
        "  outage steps {}, reconnects {}, failed clients {}",
        r.outage_steps, r.reconnects, r.failed_clients
    );
    for e in &r.errors {
        let _ = writeln!(o, "  error: {e}");
    }
    o
}
