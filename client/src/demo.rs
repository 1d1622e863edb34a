//! `dsas demo`, the README's main command: the real `dsas-server` in-process on a free loopback port with
//! a sled store (a temporary one, or `--store DIR`), the default gain set synthesised over gRPC, and the
//! paper's three tests driven through the server's `Step` stream, with plots and summaries written out.

use std::path::PathBuf;

use crate::error::ClientError;
use crate::flow::{run_all, ControlSource, Plan, Provenance};
use crate::remote::RemoteConfig;
use crate::report::Summary;
use crate::run::Output;
use crate::scenario::{self, Options, ScenarioKind};

/// What `dsas demo` runs.
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// Output directory.
    pub out: PathBuf,
    /// Keep the gain store here (default: a temporary directory, removed at the end).
    pub store: Option<PathBuf>,
    /// The scenarios, in order.
    pub scenarios: Vec<ScenarioKind>,
    /// Their overrides.
    pub scenario_options: Options,
    /// Draw the plots.
    pub plots: bool,
    /// Write every N-th step to trace.csv.
    pub trace_every: usize,
    /// Pace at this multiple of real time.
    pub realtime: Option<f64>,
    /// No progress or report.
    pub quiet: bool,
}

/// What the demo did.
#[derive(Debug, Clone)]
pub struct DemoResult {
    /// The in-process server's URL.
    pub server: String,
    /// Its gain store.
    pub store: PathBuf,
    /// One summary per scenario, in order.
    pub summaries: Vec<Summary>,
    /// `(scenario, gain-set id, cached)` per scenario, in order.
    pub gain_sets: Vec<(String, String, bool)>,
}

/// Run the demo. The server stops (and flushes its store) before this returns.
pub fn run_demo(o: &DemoOptions) -> Result<DemoResult, ClientError> {
    let scns = o
        .scenarios
        .iter()
        .map(|&k| scenario::build(k, &o.scenario_options))
        .collect::<Result<Vec<_>, _>>()?;
    let tmp = match &o.store {
        Some(_) => None,
        None => Some(
            tempfile::Builder::new()
                .prefix("dsas-demo-store-")
                .tempdir()
                .map_err(|e| ClientError::io("create", &std::env::temp_dir(), e))?,
        ),
    };
    let store = match (&o.store, &tmp) {
        (Some(s), _) => s.clone(),
        (None, Some(t)) => t.path().to_path_buf(),
        (None, None) => unreachable!("a store path or a temporary directory"),
    };

    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .thread_name("dsas-server")
        .enable_all()
        .build()
        .map_err(|e| ClientError::Internal(format!("cannot start the server runtime: {e}")))?;
    let listener = rt
        .block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))
        .and_then(|l| Ok((l.local_addr()?, l)))
        .map_err(|e| ClientError::Internal(format!("cannot bind 127.0.0.1:0: {e}")))?;
    let (addr, listener) = listener;
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let server = rt.spawn(dsas_server::serve(
        dsas_server::Config::with_store(&store),
        listener,
        async move {
            let _ = stop_rx.await;
        },
    ));
    let url = format!("http://{addr}");
    if !o.quiet {
        eprintln!(
            "dsas demo: dsas-server on {url}, gain store {}{}",
            store.display(),
            if tmp.is_some() { " (temporary)" } else { "" }
        );
    }

    let plan = Plan {
        source: ControlSource::Remote(RemoteConfig::new(url.clone())),
        gain_set: None,
        output: Output {
            dir: o.out.clone(),
            trace_every: o.trace_every,
            plots: o.plots,
        },
        realtime: o.realtime,
        quiet: o.quiet,
    };
    let result = run_all(&plan, &scns);

    let _ = stop_tx.send(());
    let stopped = rt.block_on(server);
    rt.shutdown_timeout(std::time::Duration::from_secs(2));
    let outcomes = result?;
    match stopped {
        Ok(Ok(())) => {}
        Ok(Err(e)) => {
            return Err(ClientError::Internal(format!(
                "the in-process server failed: {e}"
            )))
        }
        Err(e) => {
            return Err(ClientError::Internal(format!(
                "the in-process server panicked: {e}"
            )))
        }
    }
    let gain_sets = scns
        .iter()
        .zip(&outcomes)
        .map(|(s, r)| {
            let cached = r.provenance == Provenance::Server { cached: true };
            (s.name.clone(), r.gain_set_id.clone(), cached)
        })
        .collect();
    Ok(DemoResult {
        server: url,
        store,
        summaries: outcomes.into_iter().map(|r| r.summary).collect(),
        gain_sets,
    })
}
