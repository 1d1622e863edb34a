//! Latency percentiles (nearest rank), rates, and the machine's load average.

use serde::Serialize;

/// `count` per `seconds` (0 for an empty interval).
pub fn per_second(count: u64, seconds: f64) -> f64 {
    if seconds > 0.0 {
        count as f64 / seconds
    } else {
        0.0
    }
}

/// Percentiles of a latency sample, in microseconds.
#[derive(Debug, Clone, Serialize, PartialEq)]
#[serde(rename_all = "camelCase")]
pub struct Percentiles {
    pub count: u64,
    pub mean_us: f64,
    pub min_us: f64,
    pub p50_us: f64,
    pub p90_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
}

/// Nearest-rank percentiles of `ns` (nanoseconds; sorted in place). `None` for an empty sample.
pub fn percentiles(ns: &mut [u64]) -> Option<Percentiles> {
    if ns.is_empty() {
        return None;
    }
    ns.sort_unstable();
    let n = ns.len();
    let at = |q: f64| -> f64 {
        // Nearest rank: the smallest value with at least q of the sample at or below it.
        let rank = ((q * n as f64).ceil() as usize).clamp(1, n);
        ns[rank - 1] as f64 / 1e3
    };
    let sum: u128 = ns.iter().map(|&v| v as u128).sum();
    Some(Percentiles {
        count: n as u64,
        mean_us: sum as f64 / n as f64 / 1e3,
        min_us: ns[0] as f64 / 1e3,
        p50_us: at(0.50),
        p90_us: at(0.90),
        p99_us: at(0.99),
        p999_us: at(0.999),
        max_us: ns[n - 1] as f64 / 1e3,
    })
}

/// The 1, 5 and 15 minute load averages from `/proc/loadavg`, where there is one.
pub fn load_average() -> Option<[f64; 3]> {
    let text = std::fs::read_to_string("/proc/loadavg").ok()?;
    let mut it = text.split_whitespace().map(|s| s.parse::<f64>().ok());
    Some([it.next()??, it.next()??, it.next()??])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_percentiles() {
        let mut v: Vec<u64> = (1..=1000).rev().map(|i| i * 1000).collect();
        let p = percentiles(&mut v).unwrap();
        assert_eq!(p.count, 1000);
        assert_eq!((p.min_us, p.p50_us, p.p90_us), (1.0, 500.0, 900.0));
        assert_eq!((p.p99_us, p.p999_us, p.max_us), (990.0, 999.0, 1000.0));
        assert!((p.mean_us - 500.5).abs() < 1e-9);
        let one = percentiles(&mut [7000]).unwrap();
        assert_eq!((one.p50_us, one.p999_us), (7.0, 7.0));
        assert!(percentiles(&mut []).is_none());
    }
}
