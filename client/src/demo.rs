//! `dsas demo`, the README's main command: the real `dsas-server` in-process on a free loopback port with
//! a sled store (a temporary one, or `--store DIR`), the default gain set synthesised over gRPC, and the
//! paper's three tests driven through the server's `Step` stream, with plots and summaries written out.

use std::path::PathBuf;
use std::time::Instant;

use crate::remote::{Paced, Remote, RemoteConfig};
use crate::report::Summary;
use crate::run::{describe, run_scenario, Output};
use crate::scenario::{self, Options, ScenarioKind};
use crate::sim::Controller;

#[derive(Debug, Clone)]
pub struct DemoOptions {
    pub out: PathBuf,
    /// Keep the gain store here (default: a temporary directory, removed at the end).
    pub store: Option<PathBuf>,
    pub scenarios: Vec<ScenarioKind>,
    pub scenario_options: Options,
    pub plots: bool,
    pub trace_every: usize,
    pub realtime: Option<f64>,
    pub quiet: bool,
}

/// What the demo did.
pub struct DemoResult {
    pub server: String,
    pub store: PathBuf,
    pub summaries: Vec<Summary>,
    /// `(scenario, gain-set id, cached)` per scenario, in order.
    pub gain_sets: Vec<(String, String, bool)>,
}

/// Run the demo. The server stops (and flushes its store) before this returns.
pub fn run_demo(o: &DemoOptions) -> Result<DemoResult, String> {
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
                .map_err(|e| format!("cannot create a temporary store: {e}"))?,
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
        .map_err(|e| format!("cannot start the server runtime: {e}"))?;
    let listener = rt
        .block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))
        .map_err(|e| format!("cannot bind 127.0.0.1:0: {e}"))?;
    let addr = listener.local_addr().map_err(|e| e.to_string())?;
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

    let result = drive(o, &scns, &url);

    let _ = stop_tx.send(());
    let stopped = rt.block_on(server);
    rt.shutdown_timeout(std::time::Duration::from_secs(2));
    let (summaries, gain_sets) = result?;
    match stopped {
        Ok(Ok(())) => {}
        Ok(Err(e)) => return Err(format!("the in-process server failed: {e}")),
        Err(e) => return Err(format!("the in-process server panicked: {e}")),
    }
    Ok(DemoResult {
        server: url,
        store,
        summaries,
        gain_sets,
    })
}

type Driven = (Vec<Summary>, Vec<(String, String, bool)>);

fn drive(o: &DemoOptions, scns: &[scenario::Scenario], url: &str) -> Result<Driven, String> {
    let out = Output {
        dir: o.out.clone(),
        trace_every: o.trace_every,
        plots: o.plots,
    };
    let mut summaries = Vec::new();
    let mut gain_sets = Vec::new();
    for scn in scns {
        let mut remote = Remote::new(RemoteConfig::new(url)).map_err(|e| e.to_string())?;
        let pb = crate::run::spinner(
            o.quiet,
            &format!(
                "{}: Synthesize over gRPC (Theorem 1 on first use)",
                scn.name
            ),
        );
        let t = Instant::now();
        let res = remote.synthesize(&scn.problem);
        pb.finish_and_clear();
        let (g, cached) = res.map_err(|e| format!("Synthesize for {}: {e}", scn.name))?;
        if !o.quiet {
            eprintln!(
                "gain set {} for {}: {} in {:.1} s",
                &g.id[..16],
                scn.name,
                if cached {
                    "from the server's store"
                } else {
                    "synthesised by the server"
                },
                t.elapsed().as_secs_f64()
            );
        }
        gain_sets.push((scn.name.clone(), g.id.clone(), cached));
        let ctl = remote.controller(&g);
        let r = match o.realtime {
            Some(f) => {
                let mut p = Paced::new(ctl, f);
                run_scenario(scn, &g, &mut p as &mut dyn Controller, Some(&out), o.quiet)?
            }
            None => {
                let mut ctl = ctl;
                run_scenario(scn, &g, &mut ctl, Some(&out), o.quiet)?
            }
        };
        if !o.quiet {
            print!("{}", describe(&r.summary, Some(&out.dir.join(&scn.name))));
        }
        summaries.push(r.summary);
    }
    Ok((summaries, gain_sets))
}
