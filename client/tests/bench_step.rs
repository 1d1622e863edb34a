//! `dsas bench step` end to end: the real `dsas` binary against an in-process `dsas-server` whose store
//! holds the fixture gain set (the paper's design, so `Synthesize {}` is a cache hit and no synthesis
//! runs), with the echo floor spawned by the binary itself. Checks that the JSON report is well-formed
//! and that its counts match what was asked; no timing assertions (the speed targets are benchmarks,
//! see BENCHMARKS.md). Then bad input: clear errors naming the flag.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use dsas_gain_store::{GainSetId, GainStore};
use prost::Message;
use serde_json::Value;

const DSAS: &str = env!("CARGO_BIN_EXE_dsas");

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/default-gain-set.json")
}

/// A fresh directory under the system temp dir, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> Self {
        let d = std::env::temp_dir().join(format!(
            "dsas-{tag}-{}-{}",
            std::process::id(),
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap()
                .as_nanos()
        ));
        std::fs::create_dir_all(&d).unwrap();
        TempDir(d)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Put the fixture gain set into a store at `dir` as the server stores its syntheses; its id.
fn seed_store(dir: &Path) -> String {
    let g = dsas_client::synth::load_gain_set(&fixture()).expect("fixture");
    let id = GainSetId::parse_hex(&g.id).expect("fixture id");
    let store = GainStore::open(dir).expect("store");
    store
        .put(&id, &dsas_proto::v1::GainSet::from(&g).encode_to_vec())
        .expect("put");
    store.flush().expect("flush");
    g.id
}

fn dsas(args: &[&str]) -> Output {
    Command::new(DSAS)
        .args(args)
        .env_remove("DSAS_AUTH_TOKEN")
        .output()
        .expect("run dsas")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn num(v: &Value, path: &str) -> f64 {
    v.pointer(path)
        .and_then(Value::as_f64)
        .unwrap_or_else(|| panic!("{path} missing or not a number in {v:#}"))
}

fn check_percentiles(v: &Value, at: &str, count: u64) {
    assert_eq!(num(v, &format!("{at}/count")) as u64, count, "{at}");
    let keys = ["minUs", "p50Us", "p90Us", "p99Us", "p999Us", "maxUs"];
    let vals: Vec<f64> = keys.iter().map(|k| num(v, &format!("{at}/{k}"))).collect();
    assert!(vals[0] > 0.0, "{at}: {vals:?}");
    assert!(vals.windows(2).all(|w| w[0] <= w[1]), "{at}: {vals:?}");
    let mean = num(v, &format!("{at}/meanUs"));
    assert!(vals[0] <= mean && mean <= vals[5], "{at}: mean {mean}");
}

#[test]
fn bench_step_reports_echo_and_server_with_matching_counts() {
    let store = TempDir::new("bench-store");
    let id = seed_store(&store.0);

    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap();
    let listener = rt
        .block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))
        .unwrap();
    let addr = listener.local_addr().unwrap();
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let server = rt.spawn(dsas_server::serve(
        dsas_server::Config::with_store(&store.0),
        listener,
        async {
            let _ = stop_rx.await;
        },
    ));
    let url = format!("http://{addr}");

    // The default path: Synthesize {} (a cache hit on the seeded store), 3 streams x 100 steps x 2.
    let out = dsas(&[
        "bench",
        "step",
        "--server",
        &url,
        "--streams",
        "3",
        "--steps",
        "100",
        "--warmup",
        "5",
        "--rounds",
        "2",
        "--get-calls",
        "30",
        "--json",
    ]);
    assert!(out.status.success(), "stderr:\n{}", text(&out.stderr));
    let r: Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("not JSON ({e}):\n{}", text(&out.stdout)));
    assert_eq!(r["gainSetId"], Value::from(id.clone()));
    assert_eq!(r["gainSetCached"], Value::Bool(true), "no synthesis ran");
    assert_eq!(r["server"], Value::from(url.clone()));
    assert_eq!(r["spawnedServer"], Value::Bool(false));
    assert_eq!(r["connections"], "per-stream");
    for (k, want) in [
        ("streams", 3),
        ("stepsPerStream", 100),
        ("warmup", 5),
        ("rounds", 2),
    ] {
        assert_eq!(r[k], Value::from(want), "{k}");
    }
    let steps = 3 * 100 * 2;
    for t in ["echo", "step"] {
        assert_eq!(r[t]["steps"], Value::from(steps), "{t}");
        assert_eq!(
            r[t]["faults"],
            Value::from(0),
            "{t}: the sample is a good one"
        );
        check_percentiles(&r, &format!("/{t}/latency"), steps);
        let rounds = r[t]["rounds"].as_array().expect("rounds");
        assert_eq!(rounds.len(), 2, "{t}");
        let secs: f64 = rounds.iter().map(|x| x["seconds"].as_f64().unwrap()).sum();
        assert!((secs - num(&r, &format!("/{t}/seconds"))).abs() < 1e-9);
        let rate = num(&r, &format!("/{t}/stepsPerSecond"));
        assert!((rate - steps as f64 / secs).abs() < 1e-6 * rate, "{t}");
    }
    // Same messages both ways: the echo sends a real reply of the server, with the seq echoed.
    let (e, s) = (
        num(&r, "/echo/responseBytesMean"),
        num(&r, "/step/responseBytesMean"),
    );
    assert!(e > 50.0 && (e - s).abs() <= 2.0, "echo {e} B, server {s} B");
    let reply = num(&r, "/echoReplyBytes");
    assert!(
        (reply - s).abs() <= 2.0,
        "echo reply {reply} B, server {s} B"
    );
    assert!(num(&r, "/requestBytes") > 50.0);
    let ratio = num(&r, "/ratios/p50");
    let p50 = num(&r, "/step/latency/p50Us") / num(&r, "/echo/latency/p50Us");
    assert!((ratio - p50).abs() < 1e-9);
    assert_eq!(r["getGainSet"]["calls"], Value::from(30));
    check_percentiles(&r, "/getGainSet/latency", 30);
    assert!(num(&r, "/getGainSet/responseBytes") > 1000.0);
    for k in ["p50Met", "stepsPerSecondMet", "getGainSetMet"] {
        assert!(r["targets"][k].is_boolean(), "targets.{k}");
    }
    assert!(r["loadAverageBefore"].is_array() || r["loadAverageBefore"].is_null());

    // By id, one shared connection, GetGainSet skipped, human report.
    let out = dsas(&[
        "bench",
        "step",
        "--server",
        &url,
        "--gain-set-id",
        &id,
        "--streams",
        "2",
        "--steps",
        "50",
        "--rounds",
        "1",
        "--get-calls",
        "0",
        "--shared-connection",
        "--quiet",
    ]);
    assert!(out.status.success(), "stderr:\n{}", text(&out.stderr));
    let human = text(&out.stdout);
    for want in [
        "2 streams x 50 steps x 1 rounds",
        "one shared HTTP/2 connection",
        "echo (floor)",
        "Step (dsas-server)",
        "Step / echo",
        "GetGainSet: not measured",
    ] {
        assert!(human.contains(want), "{want:?} missing from:\n{human}");
    }
    assert!(out.stderr.is_empty(), "--quiet: {}", text(&out.stderr));

    // Errors name what is wrong.
    let unknown = "ab".repeat(32);
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--server", &url, "--streams", "0"], "--streams"),
        (vec!["--server", &url, "--steps", "x"], "--steps"),
        (vec!["--server", &url, "--spawn-server"], "--spawn-server"),
        (vec!["--streams", "2"], "--server"),
        (
            vec!["--server", &url, "--gain-set-id", "xyz"],
            "--gain-set-id",
        ),
        (
            vec!["--server", &url, "--gain-set-id", &unknown],
            "--gain-set-id",
        ),
        (vec!["--server", "https://127.0.0.1:1"], "--server"),
        (vec!["--server", "http://127.0.0.1:1"], "--server"),
        (vec!["--server", &url, "--store", "/tmp/x"], "--store"),
        (
            vec!["--server", &url, "--problem", "/nonexistent/p.json"],
            "--problem",
        ),
    ];
    for (extra, flag) in cases {
        let mut args = vec!["bench", "step"];
        args.extend(extra.iter().copied());
        let out = dsas(&args);
        let err = text(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(err.contains(flag), "{args:?}: {flag} not named in:\n{err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    let out = dsas(&["bench", "step", "--server", &url, "--gain-set-id", &unknown]);
    assert!(
        text(&out.stderr).contains("no such gain set"),
        "{}",
        text(&out.stderr)
    );

    let _ = stop_tx.send(());
    rt.block_on(server).unwrap().unwrap();
}
