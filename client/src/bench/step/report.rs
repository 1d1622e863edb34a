//! The report of `dsas bench step` (JSON with `--json`) and its human form.

use serde::Serialize;

use crate::stats::Percentiles;

/// The targets.
pub const P50_RATIO_MAX: f64 = 1.2;
pub const THROUGHPUT_RATIO_MIN: f64 = 0.8;
pub const THROUGHPUT_STREAMS: u32 = 64;
pub const GET_GAIN_SET_P99_MAX_MS: f64 = 1.0;
/// Unmeasured GetGainSet calls before the measured ones.
pub const GET_WARMUP: u32 = 20;

/// One target's figures over all rounds.
#[derive(Debug, Clone, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct TargetReport {
    /// Measured round trips (streams x steps x rounds).
    pub steps: u64,
    /// Sum of the rounds' wall times (first measured send to last measured reply).
    pub seconds: f64,
    pub steps_per_second: f64,
    pub latency: Percentiles,
    /// Replies with a non-empty `fault`.
    pub faults: u64,
    /// Mean encoded size of the replies, bytes.
    pub response_bytes_mean: f64,
    pub rounds: Vec<RoundReport>,
}

/// One round of one target.
#[derive(Debug, Clone, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct RoundReport {
    pub round: u32,
    pub seconds: f64,
    pub steps_per_second: f64,
    pub p50_us: f64,
    pub p99_us: f64,
}

/// Server over echo.
#[derive(Debug, Clone, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct Ratios {
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    /// Server steps/s over echo steps/s.
    pub steps_per_second: f64,
}

#[derive(Debug, Clone, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct GetGainSetReport {
    pub calls: u32,
    pub warmup: u32,
    pub response_bytes: u64,
    pub latency: Percentiles,
}

#[derive(Debug, Clone, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct Targets {
    pub p50_ratio_max: f64,
    pub p50_met: bool,
    pub steps_per_second_ratio_min: f64,
    /// The throughput target is defined at this many streams.
    pub steps_per_second_streams: u32,
    /// Judged on this run whatever its stream count; see `streams`.
    pub steps_per_second_met: bool,
    pub get_gain_set_p99_max_ms: f64,
    /// `None` when GetGainSet was not measured.
    pub get_gain_set_met: Option<bool>,
}

/// The whole report of `dsas bench step`.
#[derive(Debug, Clone, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct StepReport {
    /// The server's URL (for a spawned server, its address).
    pub server: String,
    pub spawned_server: bool,
    pub gain_set_id: String,
    /// Synthesize answered from the store (`None` with --gain-set-id).
    pub gain_set_cached: Option<bool>,
    pub streams: u32,
    pub steps_per_stream: u32,
    pub warmup: u32,
    pub rounds: u32,
    /// "per-stream" or "shared".
    pub connections: String,
    /// Encoded size of a measured request, bytes (the first of a stream also carries the id).
    pub request_bytes: u64,
    /// The reply the echo sends (a real reply of the server), bytes.
    pub echo_reply_bytes: u64,
    pub load_average_before: Option<[f64; 3]>,
    pub load_average_after: Option<[f64; 3]>,
    pub echo: TargetReport,
    pub step: TargetReport,
    pub ratios: Ratios,
    pub get_gain_set: Option<GetGainSetReport>,
    pub targets: Targets,
}

fn load(l: &Option<[f64; 3]>) -> String {
    match l {
        Some([a, b, c]) => format!("{a:.2} {b:.2} {c:.2}"),
        None => "unknown".to_string(),
    }
}

fn met(ok: bool) -> &'static str {
    if ok {
        "met"
    } else {
        "NOT met"
    }
}

/// The human report.
pub fn describe(r: &StepReport) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ =
        writeln!(
        s,
        "dsas bench step: {} streams x {} steps x {} rounds (warm-up {} per stream and round), \
         {} HTTP/2 connection{}",
        r.streams,
        r.steps_per_stream,
        r.rounds,
        r.warmup,
        if r.connections == "shared" { "one shared" } else { "one per stream:" },
        if r.connections == "shared" { "" } else { " each its own" },
    );
    let _ = writeln!(
        s,
        "server {}{}, gain set {}{}",
        r.server,
        if r.spawned_server { " (spawned)" } else { "" },
        r.gain_set_id,
        match r.gain_set_cached {
            Some(true) => " (Synthesize: cached)",
            Some(false) => " (Synthesize: synthesised now)",
            None => "",
        }
    );
    let _ = writeln!(
        s,
        "request {} B, reply {:.1} B (echo {:.1} B); load average before {}, after {}",
        r.request_bytes,
        r.step.response_bytes_mean,
        r.echo.response_bytes_mean,
        load(&r.load_average_before),
        load(&r.load_average_after)
    );
    let _ = writeln!(
        s,
        "\n{:<22}{:>9}{:>9}{:>9}{:>9}{:>9}{:>12}",
        "round trip (us)", "p50", "p90", "p99", "p99.9", "max", "steps/s"
    );
    for (name, t) in [("echo (floor)", &r.echo), ("Step (dsas-server)", &r.step)] {
        let l = &t.latency;
        let _ = writeln!(
            s,
            "{name:<22}{:>9.1}{:>9.1}{:>9.1}{:>9.1}{:>9.1}{:>12.0}",
            l.p50_us, l.p90_us, l.p99_us, l.p999_us, l.max_us, t.steps_per_second
        );
    }
    let _ = writeln!(
        s,
        "{:<22}{:>8.2}x{:>8.2}x{:>8.2}x{:>18}{:>11.2}x",
        "Step / echo", r.ratios.p50, r.ratios.p90, r.ratios.p99, "", r.ratios.steps_per_second
    );
    for (name, t) in [("echo", &r.echo), ("Step", &r.step)] {
        let per: Vec<String> = t
            .rounds
            .iter()
            .map(|x| format!("{:.0}/s p50 {:.1}", x.steps_per_second, x.p50_us))
            .collect();
        let _ = writeln!(s, "  {name} per round: {}", per.join("; "));
    }
    if r.step.faults > 0 {
        let _ = writeln!(s, "  Step replies with a fault: {}", r.step.faults);
    }
    if let Some(g) = &r.get_gain_set {
        let l = &g.latency;
        let _ = writeln!(
            s,
            "\nGetGainSet (cache hit, {} calls after {} warm-up, {} B): p50 {:.1} us, p90 {:.1} us, \
             p99 {:.1} us, max {:.1} us",
            g.calls, g.warmup, g.response_bytes, l.p50_us, l.p90_us, l.p99_us, l.max_us
        );
    }
    let t = &r.targets;
    let _ = writeln!(s, "\ntargets:");
    let _ = writeln!(
        s,
        "  Step p50 <= {:.1}x echo p50: {} ({:.2}x)",
        t.p50_ratio_max,
        met(t.p50_met),
        r.ratios.p50
    );
    let _ = writeln!(
        s,
        "  Step steps/s >= {:.0} % of echo at {} streams: {} ({:.0} %){}",
        t.steps_per_second_ratio_min * 100.0,
        t.steps_per_second_streams,
        met(t.steps_per_second_met),
        r.ratios.steps_per_second * 100.0,
        if r.streams == t.steps_per_second_streams {
            String::new()
        } else {
            format!(" -- this run has {} streams", r.streams)
        }
    );
    match (&r.get_gain_set, t.get_gain_set_met) {
        (Some(g), Some(ok)) => {
            let _ = writeln!(
                s,
                "  GetGainSet p99 <= {:.0} ms: {} ({:.3} ms)",
                t.get_gain_set_p99_max_ms,
                met(ok),
                g.latency.p99_us / 1e3
            );
        }
        _ => {
            let _ = writeln!(s, "  GetGainSet: not measured (--get-calls 0)");
        }
    }
    s
}
