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
use crate::run::{report_run, run_scenario, Output};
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
    /// All vehicles on one `StepBatch` stream, simulated in this process in parallel (rayon), in
    /// lockstep with the server: one message per step for all of them.
    pub batch: bool,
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
    /// `--batch`: the round trips of the StepBatch messages (each vehicle's step waits for its batch, so
    /// `step_latency` is the same figure).
    pub batch_round_trip: Option<Latency>,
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
    // Every client of a fleet of streams keeps its whole trace (its summary is made from it); a batch
    // fleet keeps them only for --out.
    if !o.batch || o.out.is_some() {
        let steps = (base.config.duration_s / base.config.dt_s).round() as u64;
        // Lane keeping with a driver also runs the driver alone at the end (`report_run`): a second trace.
        let traces = if base.kind == ScenarioKind::LaneKeeping {
            2
        } else {
            1
        };
        let need = trace_bytes(o.clients, steps).saturating_mul(traces);
        check_trace_memory(need, memory_available(), o.batch)?;
    }
    if o.batch {
        return run_batched(o, &base);
    }
    let t0 = Instant::now();
    let barrier = Arc::new(Barrier::new(o.clients));
    let results = Arc::new(Mutex::new(Vec::with_capacity(o.clients)));
    let mut threads = Vec::with_capacity(o.clients);
    for i in 0..o.clients {
        let scn = client_scenario(&base, i, o.vehicles);
        let cfg = o.remote.clone();
        let barrier = barrier.clone();
        let results = results.clone();
        let realtime = o.realtime;
        let out = client_output(o, i);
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
    let latency = Latency::of(
        done.iter_mut()
            .flat_map(|d| d.latencies.drain(..))
            .collect(),
    );
    let per_client: Vec<ClientReport> = done.into_iter().map(|d| d.report).collect();
    let reconnects = per_client.iter().map(|c| c.reconnects).sum();
    FleetReport::of(
        o,
        &base,
        per_client,
        [
            synth_end.map_or(0.0, |a| (a - t0).as_secs_f64()),
            step_phase,
        ],
        latency,
        None,
        reconnects,
    )
}

impl FleetReport {
    /// The report of `o`'s fleet from its clients' reports (in client order), the lengths of the
    /// synthesize and step phases (s), the step latency, the batch round trip (`--batch`) and the
    /// reconnections (each stream's once).
    fn of(
        o: &FleetOptions,
        base: &scenario::Scenario,
        per_client: Vec<ClientReport>,
        [synthesize_phase_seconds, step_phase_seconds]: [f64; 2],
        step_latency: Latency,
        batch_round_trip: Option<Latency>,
        reconnects: u64,
    ) -> Result<Self, ClientError> {
        let distinct = |synthesised_only: bool| {
            let mut ids: Vec<&str> = per_client
                .iter()
                .filter(|c| !c.gain_set_id.is_empty())
                .filter(|c| !(synthesised_only && c.cached))
                .map(|c| c.gain_set_id.as_str())
                .collect();
            ids.sort_unstable();
            ids.dedup();
            ids.len()
        };
        let steps_total: u64 = per_client.iter().map(|c| c.steps).sum();
        let errors: Vec<String> = per_client
            .iter()
            .filter_map(|c| {
                c.error
                    .as_ref()
                    .map(|e| format!("client {}: {e}", c.client))
            })
            .collect();
        Ok(Self {
            server: o.remote.url.clone(),
            scenario: base.name.clone(),
            clients: o.clients,
            realtime: o.realtime,
            distinct_gain_sets: distinct(false),
            gain_sets_synthesised: distinct(true),
            server_syntheses_total: server_syntheses(o)?,
            synthesize_phase_seconds,
            step_phase_seconds,
            steps_total,
            steps_per_second: crate::stats::per_second(steps_total, step_phase_seconds),
            step_latency,
            outage_steps: per_client.iter().map(|c| c.outage_steps).sum(),
            reconnects,
            failed_clients: errors.len(),
            errors,
            batch_round_trip,
            per_client,
        })
    }
}

/// The bytes of `clients` whole traces of `steps` samples (what a fleet of streams holds, and a batch
/// fleet with `--out`).
fn trace_bytes(clients: usize, steps: u64) -> u64 {
    let sample = std::mem::size_of::<crate::sim::Sample>() as u64;
    (clients as u64)
        .saturating_mul(steps)
        .saturating_mul(sample)
}

/// The memory this process may still use, bytes: `MemAvailable` of `/proc/meminfo`, and no more than
/// what its cgroup's limit leaves (a container's limit, which `/proc/meminfo` does not show: cgroup v2
/// `memory.max - memory.current`, v1 `memory.limit_in_bytes - memory.usage_in_bytes`); `None` where
/// neither can be read (not Linux).
fn memory_available() -> Option<u64> {
    let read = |p: &str| std::fs::read_to_string(p).ok();
    let headroom = |limit: &str, usage: &str| match (read(limit), read(usage)) {
        (Some(l), Some(u)) => match (l.trim().parse::<u64>(), u.trim().parse::<u64>()) {
            (Ok(l), Ok(u)) => Some(l.saturating_sub(u)),
            _ => None, // v2's "max": no limit
        },
        _ => None,
    };
    let host = read("/proc/meminfo").and_then(|m| mem_available(&m));
    let cgroup =
        headroom("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current").or_else(|| {
            headroom(
                "/sys/fs/cgroup/memory/memory.limit_in_bytes",
                "/sys/fs/cgroup/memory/memory.usage_in_bytes",
            )
        });
    match (host, cgroup) {
        (Some(h), Some(c)) => Some(h.min(c)),
        (h, c) => h.or(c),
    }
}

/// `bytes` for a person: MB below 10 GB, else GB.
fn size(bytes: u64) -> String {
    if bytes < 10_000_000_000 {
        format!("{:.0} MB", bytes as f64 / 1e6)
    } else {
        format!("{:.1} GB", bytes as f64 / 1e9)
    }
}

/// `MemAvailable` of a `/proc/meminfo` text, bytes.
fn mem_available(meminfo: &str) -> Option<u64> {
    let kb = meminfo
        .lines()
        .find_map(|l| l.strip_prefix("MemAvailable:"))?
        .trim()
        .strip_suffix("kB")?
        .trim()
        .parse::<u64>()
        .ok()?;
    Some(kb.saturating_mul(1024))
}

/// A fleet whose traces would not fit in the memory available is a usage error before anything runs
/// (rather than the allocator's abort): a `batch` fleet's for `--out`, a fleet of streams' always.
fn check_trace_memory(need: u64, available: Option<u64>, batch: bool) -> Result<(), ClientError> {
    let (who, way_out) = if batch {
        ("--out: the batch fleet", "or no --out")
    } else {
        (
            "the fleet of streams (each client's summary is made from its whole trace)",
            "or --batch without --out",
        )
    };
    match available {
        Some(avail) if need > avail => Err(ClientError::usage(format!(
            "{who} would keep {} of traces ({} bytes a sample), more than the {} of memory \
             available; use fewer --clients, a shorter --duration, {way_out}",
            size(need),
            std::mem::size_of::<crate::sim::Sample>(),
            size(avail)
        ))),
        _ => Ok(()),
    }
}

/// Where client `i` writes its files (`--out`): `out/client-NNN/`, every 10th sample in the trace.
fn client_output(o: &FleetOptions, i: usize) -> Option<Output> {
    o.out.as_ref().map(|d| Output {
        dir: d.join(format!("client-{i:03}")),
        trace_every: 10,
        plots: false,
    })
}

/// The server's `dsas_syntheses_total`, when `--metrics` was given.
fn server_syntheses(o: &FleetOptions) -> Result<Option<f64>, ClientError> {
    o.metrics_url
        .as_ref()
        .map(|u| dsas_proto::metrics::fetch(u, "dsas_syntheses_total").context("--metrics"))
        .transpose()
}

/// The scenario of client `i`: the base one with vehicle `i % vehicles` (+100 kg each).
fn client_scenario(base: &scenario::Scenario, i: usize, vehicles: usize) -> scenario::Scenario {
    let mut scn = base.clone();
    scn.problem.vehicle.mass_kg += 100.0 * (i % vehicles) as f64;
    scn.config.vehicle = scn.problem.vehicle;
    scn
}

/// `--batch`: every vehicle on one StepBatch stream. Per step: all vehicles measure (in parallel), one
/// message carries their samples, its answer is applied to each (in parallel). A lost stream is an
/// outage for every vehicle of that step; it is opened again after the reconnection backoff, declaring
/// the gain sets again (the server's stages start afresh; the client ramps each torque as after any
/// outage). Without `--out` no trace is kept (each vehicle's constraint check runs on the fly); with it,
/// every vehicle's whole trace is kept, as a fleet of streams does, and each client's files are those of
/// [`report_run`], as there.
fn run_batched(o: &FleetOptions, base: &scenario::Scenario) -> Result<FleetReport, ClientError> {
    use rayon::prelude::*;

    let t0 = Instant::now();
    let n = o.clients;
    let designs = o.vehicles.min(n);
    let scns: Vec<scenario::Scenario> = (0..n)
        .map(|i| client_scenario(base, i, o.vehicles))
        .collect();
    let mut remote = Remote::new(o.remote.clone())?;
    let mut gain_sets = Vec::with_capacity(designs);
    for scn in &scns[..designs] {
        let t = Instant::now();
        let (g, cached) = remote.synthesize(&scn.problem)?;
        gain_sets.push((g, cached, t.elapsed().as_secs_f64()));
    }
    let ids: Vec<String> = gain_sets.iter().map(|(g, _, _)| g.id.clone()).collect();
    let synth_end = Instant::now();

    let mut vehicles: Vec<crate::sim::Vehicle<'_>> = scns
        .iter()
        .map(|s| crate::sim::Vehicle::new(&s.config, &s.road, o.remote.url.clone()))
        .collect();
    let mut max_abs = vec![crate::report::summary::MaxAbs::default(); n];
    let keep = o.out.is_some();
    let mut traces: Vec<Vec<crate::sim::Sample>> = (0..n)
        .map(|_| {
            Vec::with_capacity(if keep {
                vehicles[0].steps() as usize
            } else {
                0
            })
        })
        .collect();
    let steps = vehicles[0].steps();
    let dt = base.config.dt_s;
    let mut session = crate::remote::BatchSession::new(remote, ids.clone());
    let start = Instant::now();
    for k in 0..steps {
        if let Some(f) = o.realtime {
            let due = start + std::time::Duration::from_secs_f64(k as f64 * dt / f);
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
        }
        let samples: Vec<dsas_proto::v1::VehicleSample> = vehicles
            .par_iter_mut()
            .enumerate()
            .map(|(i, v)| {
                let (seq, t, input) = v.measure();
                dsas_proto::v1::VehicleSample {
                    vehicle: i as u32,
                    gain_set_index: (i % designs) as u32,
                    step: Some(dsas_proto::v1::StepRequest::from_law_input(
                        String::new(),
                        seq,
                        t,
                        &input,
                    )),
                }
            })
            .collect();
        let answers = session.exchange(samples);
        vehicles
            .par_iter_mut()
            .zip(answers.into_par_iter())
            .zip(max_abs.par_iter_mut())
            .zip(traces.par_iter_mut())
            .for_each(|(((v, a), m), t)| {
                let s = v.advance(a);
                m.add(&s);
                if keep {
                    t.push(s);
                }
            });
    }
    let ended = Instant::now();
    let reconnects = session.reconnects();
    // Every vehicle's figures first (its wall time ends here), then the files, in parallel.
    let finished: Vec<_> = vehicles.into_iter().map(|v| v.finish(reconnects)).collect();
    let per_client: Vec<ClientReport> = finished
        .into_par_iter()
        .zip(max_abs)
        .zip(traces)
        .enumerate()
        .map(|(i, ((stats, m), trace))| {
            let (g, cached, secs) = &gain_sets[i % designs];
            let error = client_output(o, i).and_then(|out| {
                report_run(&scns[i], g, &stats, trace, Some(&out))
                    .err()
                    .map(|e| e.to_string())
            });
            ClientReport {
                client: i,
                gain_set_id: g.id.clone(),
                vehicle_mass_kg: scns[i].problem.vehicle.mass_kg,
                cached: *cached,
                synthesize_seconds: if i < designs { *secs } else { 0.0 },
                steps: stats.steps,
                outage_steps: stats.outage_steps,
                reconnects: stats.reconnects,
                constraints_respected: m.respects(&scns[i].problem.design.constraints),
                wall_seconds: stats.wall_seconds,
                error,
            }
        })
        .collect();
    let round_trip = Latency::of(session.take_round_trips());
    FleetReport::of(
        o,
        base,
        per_client,
        [
            (synth_end - t0).as_secs_f64(),
            (ended - synth_end).as_secs_f64(),
        ],
        round_trip,
        Some(round_trip),
        reconnects,
    )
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn traces_that_do_not_fit_are_a_usage_error_with_the_way_out() {
        // 1 000 clients, 5 s at 1 kHz: 5 million samples.
        let need = trace_bytes(1000, 5000);
        assert_eq!(
            need,
            5_000_000 * std::mem::size_of::<crate::sim::Sample>() as u64
        );
        for batch in [true, false] {
            assert!(check_trace_memory(need, Some(need), batch).is_ok());
            assert!(check_trace_memory(need, None, batch).is_ok());
            let e = check_trace_memory(need, Some(need - 1), batch).unwrap_err();
            assert!(matches!(e, ClientError::Usage(_)), "{e:?}");
            let way_out = if batch { "no --out" } else { "--batch" };
            assert!(e.to_string().contains(way_out), "{e}");
        }
        assert_eq!(trace_bytes(usize::MAX, u64::MAX), u64::MAX, "saturates");
    }

    #[test]
    fn mem_available_is_read_from_meminfo() {
        let m =
            "MemTotal:       24576000 kB\nMemFree:         1000 kB\nMemAvailable:   12345678 kB\n";
        assert_eq!(mem_available(m), Some(12_345_678 * 1024));
        assert_eq!(mem_available("MemTotal: 1 kB\n"), None);
        assert_eq!(mem_available("MemAvailable: many kB\n"), None);
        if std::path::Path::new("/proc/meminfo").exists() {
            assert!(memory_available().is_some_and(|b| b > 0));
        }
    }
}
