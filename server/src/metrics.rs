//! Prometheus metrics (OpenMetrics text at `/metrics`).
//!
//! Everything the Step hot path touches is a relaxed atomic: counters and gauges of
//! `prometheus-client`, and [`AtomicHistogram`] for the Step latency (the crate's own histogram takes
//! a mutex per observation).

use std::fmt;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use prometheus_client::encoding::{EncodeMetric, MetricEncoder, NoLabelSet};
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{exponential_buckets, Histogram};
use prometheus_client::metrics::{MetricType, TypedMetric};
use prometheus_client::registry::{Registry, Unit};

/// A fixed-bucket histogram of non-negative values updated with atomics only.
pub struct AtomicHistogram {
    bounds: Vec<f64>,
    /// One count per bound, plus the overflow bucket.
    counts: Vec<AtomicU64>,
    /// f64 bits of the sum.
    sum: AtomicU64,
}

impl AtomicHistogram {
    pub fn new(bounds: impl IntoIterator<Item = f64>) -> Self {
        let bounds: Vec<f64> = bounds.into_iter().filter(|b| b.is_finite()).collect();
        let counts = (0..=bounds.len()).map(|_| AtomicU64::new(0)).collect();
        Self {
            bounds,
            counts,
            sum: AtomicU64::new(0f64.to_bits()),
        }
    }

    pub fn observe(&self, v: f64) {
        let i = self.bounds.partition_point(|&b| b < v);
        self.counts[i].fetch_add(1, Ordering::Relaxed);
        let mut cur = self.sum.load(Ordering::Relaxed);
        loop {
            let new = (f64::from_bits(cur) + v).to_bits();
            match self
                .sum
                .compare_exchange_weak(cur, new, Ordering::Relaxed, Ordering::Relaxed)
            {
                Ok(_) => break,
                Err(actual) => cur = actual,
            }
        }
    }

    pub fn count(&self) -> u64 {
        self.counts.iter().map(|c| c.load(Ordering::Relaxed)).sum()
    }
}

impl fmt::Debug for AtomicHistogram {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("AtomicHistogram")
            .field("count", &self.count())
            .finish_non_exhaustive()
    }
}

impl TypedMetric for AtomicHistogram {
    const TYPE: MetricType = MetricType::Histogram;
}

impl EncodeMetric for AtomicHistogram {
    fn encode(&self, mut encoder: MetricEncoder) -> Result<(), fmt::Error> {
        let mut buckets: Vec<(f64, u64)> = self
            .bounds
            .iter()
            .copied()
            .chain(std::iter::once(f64::INFINITY))
            .zip(self.counts.iter().map(|c| c.load(Ordering::Relaxed)))
            .collect();
        // Non-cumulative per-bucket counts, as the encoder expects; count = their sum.
        let count = buckets.iter().map(|b| b.1).sum();
        if buckets.is_empty() {
            buckets.push((f64::INFINITY, 0));
        }
        let sum = f64::from_bits(self.sum.load(Ordering::Relaxed));
        encoder.encode_histogram::<NoLabelSet>(sum, count, &buckets, None)
    }

    fn metric_type(&self) -> MetricType {
        MetricType::Histogram
    }
}

/// The server's metrics.
pub struct Metrics {
    pub syntheses: Counter,
    pub synthesis_failures: Counter,
    pub synthesis_seconds: Histogram,
    pub gain_cache_hits: Counter,
    pub gain_cache_misses: Counter,
    pub synthesize_requests: Counter,
    pub step_requests: Counter,
    pub step_faults: Counter,
    pub step_streams: Counter,
    pub step_batch_streams: Counter,
    pub step_batches: Counter,
    pub active_streams: Gauge,
    pub step_latency: Arc<AtomicHistogram>,
    pub step_stream_timeouts: Counter,
    pub connections: Gauge,
    pub store_evictions: Counter,
    pub store_records_missing: Gauge,
    pub store_records_damaged: Gauge,
    pub syntheses_cancelled: Counter,
    /// Step streams and connections ended (not exported: what [`crate::memory`] trims after).
    pub ends: AtomicU64,
    pub memory_trims: Counter,
    pub peer_fills: Counter,
    pub peer_fill_rejected: Counter,
    pub peer_fill_misses: Counter,
    pub peer_fill_shed: Counter,
    pub peer_copies: Counter,
    pub peer_fill_seconds: Histogram,
    registry: Registry,
}

impl fmt::Debug for Metrics {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Metrics").finish_non_exhaustive()
    }
}

impl Default for Metrics {
    fn default() -> Self {
        Self::new()
    }
}

impl Metrics {
    pub fn new() -> Self {
        let mut registry = Registry::default();
        let syntheses = Counter::default();
        let synthesis_failures = Counter::default();
        let synthesis_seconds = Histogram::new(exponential_buckets(0.25, 2.0, 12));
        let gain_cache_hits = Counter::default();
        let gain_cache_misses = Counter::default();
        let synthesize_requests = Counter::default();
        let step_requests = Counter::default();
        let step_faults = Counter::default();
        let step_streams = Counter::default();
        let step_batch_streams = Counter::default();
        let step_batches = Counter::default();
        let active_streams = Gauge::default();
        // 100 ns .. ~3.3 ms.
        let step_latency = Arc::new(AtomicHistogram::new(exponential_buckets(1e-7, 2.0, 16)));
        let peer_fills = Counter::default();
        let peer_fill_rejected = Counter::default();
        let peer_fill_misses = Counter::default();
        let peer_fill_shed = Counter::default();
        let peer_copies = Counter::default();
        // 1 ms .. ~4 s.
        let peer_fill_seconds = Histogram::new(exponential_buckets(1e-3, 2.0, 13));
        registry.register(
            "dsas_syntheses",
            "Theorem 1 syntheses run (cache misses that reached the solver)",
            syntheses.clone(),
        );
        registry.register(
            "dsas_synthesis_failures",
            "Syntheses that ended in an error (infeasible, unverified, solver)",
            synthesis_failures.clone(),
        );
        registry.register_with_unit(
            "dsas_synthesis_duration",
            "Wall time of one synthesis",
            Unit::Seconds,
            synthesis_seconds.clone(),
        );
        registry.register(
            "dsas_gain_cache_hits",
            "Synthesize requests answered from the gain store",
            gain_cache_hits.clone(),
        );
        registry.register(
            "dsas_gain_cache_misses",
            "Synthesize requests not in the gain store (joined or started a synthesis)",
            gain_cache_misses.clone(),
        );
        registry.register(
            "dsas_synthesize_requests",
            "Synthesize RPCs received",
            synthesize_requests.clone(),
        );
        registry.register(
            "dsas_step_requests",
            "Step messages evaluated",
            step_requests.clone(),
        );
        registry.register(
            "dsas_step_faults",
            "Step messages answered with a fault (the law withheld; the torque on its ramp to 0)",
            step_faults.clone(),
        );
        registry.register(
            "dsas_step_streams",
            "Step streams opened",
            step_streams.clone(),
        );
        registry.register(
            "dsas_step_batch_streams",
            "StepBatch streams opened (also counted in dsas_step_streams)",
            step_batch_streams.clone(),
        );
        registry.register(
            "dsas_step_batches",
            "StepBatch messages answered (their samples are counted in dsas_step_requests)",
            step_batches.clone(),
        );
        registry.register(
            "dsas_active_streams",
            "Step streams currently open",
            active_streams.clone(),
        );
        let step_stream_timeouts = Counter::default();
        let connections = Gauge::default();
        let store_evictions = Counter::default();
        let store_records_missing = Gauge::default();
        let store_records_damaged = Gauge::default();
        let syntheses_cancelled = Counter::default();
        registry.register(
            "dsas_step_stream_timeouts",
            "Step streams ended for want of a message (first-message deadline or idle timeout)",
            step_stream_timeouts.clone(),
        );
        registry.register(
            "dsas_connections",
            "TCP connections open (bounded by --max-connections)",
            connections.clone(),
        );
        registry.register(
            "dsas_store_evictions",
            "Gain-set records evicted (least recently used) to keep the store within its bounds",
            store_evictions.clone(),
        );
        registry.register(
            "dsas_store_records_missing",
            "Records the store's manifest lists that the database lost (integrity check at open)",
            store_records_missing.clone(),
        );
        registry.register(
            "dsas_store_records_damaged",
            "Records that failed verification at open (integrity check)",
            store_records_damaged.clone(),
        );
        registry.register(
            "dsas_syntheses_cancelled",
            "Syntheses dropped before they started because every caller had left",
            syntheses_cancelled.clone(),
        );
        let memory_trims = Counter::default();
        registry.register(
            "dsas_memory_trims",
            "Times the freed heap was returned to the kernel after streams or connections ended",
            memory_trims.clone(),
        );
        registry.register_with_unit(
            "dsas_step_latency",
            "Server-side time to evaluate one Step message (safety stage and law)",
            Unit::Seconds,
            ArcHistogram(step_latency.clone()),
        );
        registry.register(
            "dsas_peer_fills",
            "Gain sets fetched from a peer replica, checked and stored (instead of a synthesis)",
            peer_fills.clone(),
        );
        registry.register(
            "dsas_peer_fill_rejected",
            "Peer answers ignored because they failed the check (wrong id, problem or certificate)",
            peer_fill_rejected.clone(),
        );
        registry.register(
            "dsas_peer_fill_misses",
            "Peer fills in which no peer had the gain set",
            peer_fill_misses.clone(),
        );
        registry.register(
            "dsas_peer_fill_shed",
            "Peer fills not made because every --peer-fills slot stayed busy (answered as a miss)",
            peer_fill_shed.clone(),
        );
        registry.register(
            "dsas_peer_copies",
            "Peers that confirmed holding a copy of a gain set synthesised here",
            peer_copies.clone(),
        );
        registry.register_with_unit(
            "dsas_peer_fill_duration",
            "Wall time of a successful peer fill (resolve, fetch, check, store)",
            Unit::Seconds,
            peer_fill_seconds.clone(),
        );
        Self {
            syntheses,
            synthesis_failures,
            synthesis_seconds,
            gain_cache_hits,
            gain_cache_misses,
            synthesize_requests,
            step_requests,
            step_faults,
            step_streams,
            step_batch_streams,
            step_batches,
            active_streams,
            step_latency,
            step_stream_timeouts,
            connections,
            store_evictions,
            store_records_missing,
            store_records_damaged,
            syntheses_cancelled,
            ends: AtomicU64::new(0),
            memory_trims,
            peer_fills,
            peer_fill_rejected,
            peer_fill_misses,
            peer_fill_shed,
            peer_copies,
            peer_fill_seconds,
            registry,
        }
    }

    /// The OpenMetrics text of every metric.
    pub fn encode(&self) -> String {
        let mut out = String::new();
        // Writing into a String cannot fail.
        let _ = prometheus_client::encoding::text::encode(&mut out, &self.registry);
        out
    }

    pub fn observe_step(&self, d: Duration) {
        self.step_latency.observe(d.as_secs_f64());
    }
}

#[derive(Debug)]
struct ArcHistogram(Arc<AtomicHistogram>);

impl EncodeMetric for ArcHistogram {
    fn encode(&self, encoder: MetricEncoder) -> Result<(), fmt::Error> {
        self.0.encode(encoder)
    }
    fn metric_type(&self) -> MetricType {
        MetricType::Histogram
    }
}

/// Serve `GET /metrics` on `listener` until `shutdown` resolves.
pub async fn serve_metrics(
    listener: tokio::net::TcpListener,
    metrics: Arc<Metrics>,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    use axum::http::header::CONTENT_TYPE;
    use axum::routing::get;
    let app = axum::Router::new().route(
        "/metrics",
        get(move || {
            let m = metrics.clone();
            async move {
                (
                    [(
                        CONTENT_TYPE,
                        "application/openmetrics-text; version=1.0.0; charset=utf-8",
                    )],
                    m.encode(),
                )
            }
        }),
    );
    axum::serve(listener, app)
        .with_graceful_shutdown(shutdown)
        .await
}

/// Where a metrics listener ended up (for logs).
pub fn describe(addr: Option<SocketAddr>) -> String {
    addr.map_or_else(|| "off".to_string(), |a| format!("http://{a}/metrics"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_has_the_required_metric_names() {
        let m = Metrics::new();
        m.syntheses.inc();
        m.observe_step(Duration::from_nanos(300));
        m.observe_step(Duration::from_secs(1));
        let t = m.encode();
        for name in [
            "dsas_syntheses_total 1",
            "dsas_gain_cache_hits_total 0",
            "dsas_step_requests_total 0",
            "dsas_active_streams 0",
            "dsas_store_evictions_total 0",
            "dsas_connections 0",
            "dsas_step_latency_seconds_count 2",
            "dsas_step_latency_seconds_bucket{le=\"+Inf\"} 2",
            "dsas_step_latency_seconds_bucket{le=\"4e-7\"} 1",
        ] {
            assert!(t.contains(name), "{name} missing from\n{t}");
        }
    }
}
