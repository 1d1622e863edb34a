//! Round results summed into one target's report.

use crate::error::ClientError;
use crate::stats::percentiles;

use super::lockstep::RoundOut;
use super::report::{RoundReport, TargetReport};

/// One target's rounds so far.
#[derive(Debug, Default)]
pub(super) struct Accum {
    latencies_ns: Vec<u64>,
    seconds: f64,
    faults: u64,
    response_bytes: u64,
    rounds: Vec<RoundReport>,
}

impl Accum {
    pub(super) fn add(&mut self, round: u32, mut r: RoundOut) {
        let n = r.latencies_ns.len() as u64;
        let p = percentiles(&mut r.latencies_ns);
        self.rounds.push(RoundReport {
            round,
            seconds: r.seconds,
            steps_per_second: rate(n, r.seconds),
            p50_us: p.as_ref().map_or(0.0, |p| p.p50_us),
            p99_us: p.as_ref().map_or(0.0, |p| p.p99_us),
        });
        self.latencies_ns.append(&mut r.latencies_ns);
        self.seconds += r.seconds;
        self.faults += r.faults;
        self.response_bytes += r.response_bytes;
    }

    pub(super) fn report(mut self) -> Result<TargetReport, ClientError> {
        let steps = self.latencies_ns.len() as u64;
        let latency = percentiles(&mut self.latencies_ns)
            .ok_or_else(|| ClientError::Internal("no round trips measured".into()))?;
        Ok(TargetReport {
            steps,
            seconds: self.seconds,
            steps_per_second: rate(steps, self.seconds),
            latency,
            faults: self.faults,
            response_bytes_mean: self.response_bytes as f64 / steps as f64,
            rounds: self.rounds,
        })
    }
}

/// `n` per second.
pub(super) fn rate(n: u64, seconds: f64) -> f64 {
    if seconds > 0.0 {
        n as f64 / seconds
    } else {
        0.0
    }
}
