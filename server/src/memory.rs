//! Giving the heap back after load. glibc's allocator returns freed memory to the kernel only from the
//! top of each heap; what the connections and Step streams of a burst freed in the middle stays
//! resident. Measured with the soak test (1000 streams over 8 connections for 10 s): the server's RSS
//! was 33.2 MB two seconds after the streams closed against 15 MB before them, and one `malloc_trim(0)`
//! (called by hand from gdb) brought it to 16.7 MB. So the server trims: every `--memory-trim-secs`
//! (default 5 s) if a stream or a connection ended since the last trim **and no Step stream is open**
//! (a trim holds the allocator's locks for up to a few ms, 2.3 ms after that burst: more than a 1 kHz
//! step, so never while one is served), on the blocking pool, counted in `dsas_memory_trims`. Other
//! allocators (musl, a non-Linux libc) have no such call: there it is off.

use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::sync::watch;

use crate::metrics::Metrics;

/// Trim every `every` while something ended since the last trim, until `stop` turns true.
pub async fn trim_after_load(
    metrics: Arc<Metrics>,
    every: Duration,
    mut stop: watch::Receiver<bool>,
) {
    if !TRIM_AVAILABLE {
        return;
    }
    let every = every.clamp(Duration::from_millis(1), Duration::from_secs(86_400));
    let mut tick = tokio::time::interval(every);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut seen = metrics.ends.load(Ordering::Relaxed);
    loop {
        tokio::select! {
            _ = tick.tick() => {}
            _ = stop.wait_for(|s| *s) => return,
        }
        let ends = metrics.ends.load(Ordering::Relaxed);
        if ends == seen || metrics.active_streams.get() > 0 {
            continue;
        }
        seen = ends;
        let started = Instant::now();
        if tokio::task::spawn_blocking(release_free_heap).await.is_ok() {
            metrics.memory_trims.inc();
            tracing::debug!(
                micros = started.elapsed().as_micros() as u64,
                "freed heap returned to the kernel (malloc_trim)"
            );
        }
    }
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
const TRIM_AVAILABLE: bool = true;
#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
const TRIM_AVAILABLE: bool = false;

/// glibc's `malloc_trim(0)`: every free page of every arena back to the kernel.
// The workspace denies unsafe code; this FFI call is one of its exceptions (see the SAFETY note).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
#[allow(unsafe_code)]
fn release_free_heap() {
    // SAFETY: malloc_trim takes the allocator's own locks and has no preconditions; the argument is
    // the padding to keep at the top of the heap.
    unsafe {
        libc::malloc_trim(0);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn release_free_heap() {}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn trims_only_after_something_ended() {
        let metrics = Arc::new(Metrics::new());
        let (stop_tx, stop) = watch::channel(false);
        let task = tokio::spawn(trim_after_load(
            metrics.clone(),
            Duration::from_millis(20),
            stop,
        ));
        // 15 periods each: room for a slow machine.
        let settle = || tokio::time::sleep(Duration::from_millis(300));
        settle().await;
        assert_eq!(metrics.memory_trims.get(), 0, "nothing ended: no trim");
        metrics.ends.fetch_add(3, Ordering::Relaxed);
        settle().await;
        let expected = u64::from(TRIM_AVAILABLE);
        assert_eq!(
            metrics.memory_trims.get(),
            expected,
            "one trim for the ends"
        );
        settle().await;
        assert_eq!(
            metrics.memory_trims.get(),
            expected,
            "no further ends: no trim"
        );
        // Never while a Step stream is open, however many ended.
        metrics.active_streams.inc();
        metrics.ends.fetch_add(1, Ordering::Relaxed);
        settle().await;
        assert_eq!(
            metrics.memory_trims.get(),
            expected,
            "a stream is open: no trim"
        );
        metrics.active_streams.dec();
        settle().await;
        assert_eq!(
            metrics.memory_trims.get(),
            2 * expected,
            "the last stream closed"
        );
        stop_tx.send(true).unwrap();
        task.await.unwrap();
    }
}
