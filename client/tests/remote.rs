//! The client against the real `dsas-server` binary on 127.0.0.1: remote runs through the Step stream
//! equal local runs; the server killed mid-run (driver-only fallback, reconnection, answers from its
//! store after the restart); a fleet; `dsas demo` on a store that already holds the gain set.
//!
//! One test drives the whole sequence so that the ~40 s synthesis of the default gain set runs once.
//! `dsas-server` must be built next to `dsas` (`cargo build --workspace --all-targets` does it).

use std::net::TcpListener;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use dsas_client::remote::{Remote, RemoteConfig};
use dsas_client::sim::Controller;
use dsas_control::LawInput;
use dsas_testkit::ServerProcess;

const DSAS: &str = env!("CARGO_BIN_EXE_dsas");

/// The real `dsas-server` on `store` (metrics on), from the test kit.
fn start_server(store: &Path) -> ServerProcess {
    ServerProcess::builder()
        .store(store)
        .start()
        .unwrap_or_else(|e| panic!("{e}"))
}

fn dsas(args: &[&str]) -> Output {
    let out = Command::new(DSAS)
        .args(args)
        .env_remove("DSAS_SERVER")
        .env_remove("DSAS_AUTH_TOKEN")
        .output()
        .expect("run dsas");
    assert!(
        out.status.success(),
        "dsas {args:?} failed ({}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("read json")).expect("json")
}

/// The numeric columns of a trace.csv, by header.
fn trace(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let mut r = csv::Reader::from_path(path).expect("trace.csv");
    let header: Vec<String> = r
        .headers()
        .expect("header")
        .iter()
        .map(String::from)
        .collect();
    let rows = r
        .records()
        .map(|rec| {
            rec.expect("row")
                .iter()
                .map(|v| match v {
                    "true" => 1.0,
                    "false" => 0.0,
                    "" => 0.0,
                    v => v.parse().unwrap_or(f64::NAN),
                })
                .collect()
        })
        .collect();
    (header, rows)
}

#[test]
fn remote_runs_match_local_survive_a_server_kill_and_scale_to_a_fleet() {
    let tmp = tempfile::tempdir().unwrap();
    let store = tmp.path().join("store");
    let mut server = start_server(&store);
    let url = server.url();

    // 1. The server's gain set, and a remote run equal to a local run with the same gain set.
    let g_path = tmp.path().join("gain-set.json");
    dsas(&[
        "synth",
        "--server",
        &url,
        "--json",
        "--out",
        g_path.to_str().unwrap(),
    ]);
    assert_eq!(server.metric("dsas_syntheses_total"), 1.0);
    let (remote_dir, local_dir) = (tmp.path().join("remote"), tmp.path().join("local"));
    let common = ["--duration", "3", "--no-plots", "--quiet"];
    let mut a = vec!["run", "wind-gust", "--server", &url, "--out"];
    a.push(remote_dir.to_str().unwrap());
    a.extend(common);
    dsas(&a);
    let mut b = vec!["run", "wind-gust", "--local", "--gain-set"];
    b.push(g_path.to_str().unwrap());
    b.push("--out");
    b.push(local_dir.to_str().unwrap());
    b.extend(common);
    dsas(&b);
    let (hr, rr) = trace(&remote_dir.join("wind-gust/trace.csv"));
    let (hl, rl) = trace(&local_dir.join("wind-gust/trace.csv"));
    assert_eq!(hr, hl);
    assert_eq!(rr.len(), 3000);
    assert_eq!(rr.len(), rl.len());
    let mut worst = 0.0f64;
    for (x, y) in rr.iter().zip(&rl) {
        for (c, (u, v)) in x.iter().zip(y).enumerate() {
            assert!(
                !u.is_nan() || hr[c] == "fault",
                "column {} not numeric",
                hr[c]
            );
            if !u.is_nan() {
                worst = worst.max((u - v).abs());
            }
        }
    }
    assert!(worst <= 1e-9, "remote and local traces differ by {worst}");
    let sr = json(&remote_dir.join("wind-gust/summary.json"));
    assert_eq!(sr["controller"], url.as_str());
    assert_eq!(sr["controller_outage_steps"], 0);
    assert_eq!(sr["controller_reconnects"], 0);
    // The lane change's problem differs only in T_d,max: derived from the stored solution, no synthesis.
    let lc_dir = tmp.path().join("lc");
    dsas(&[
        "run",
        "lane-change",
        "--server",
        &url,
        "--duration",
        "1",
        "--no-plots",
        "--quiet",
        "--out",
        lc_dir.to_str().unwrap(),
    ]);
    assert_eq!(server.metric("dsas_syntheses_total"), 1.0);
    let lc = json(&lc_dir.join("lane-change/summary.json"));
    assert_eq!(lc["steps"], 1000);

    // 2. A fleet of 4 against the same server: one gain set, no new synthesis, every step answered.
    let streams_dir = tmp.path().join("fleet-streams");
    let out = dsas(&[
        "fleet",
        "--server",
        &url,
        "--clients",
        "4",
        "--scenario",
        "wind-gust",
        "--duration",
        "2",
        "--metrics",
        &server.metrics_url().expect("metrics on"),
        "--out",
        streams_dir.to_str().unwrap(),
        "--json",
    ]);
    let f: serde_json::Value = serde_json::from_slice(&out.stdout).expect("fleet json");
    assert_eq!(f["clients"], 4);
    assert_eq!(f["failed_clients"], 0);
    assert_eq!(f["steps_total"], 8000);
    assert_eq!(f["distinct_gain_sets"], 1);
    assert_eq!(f["gain_sets_synthesised"], 0);
    assert_eq!(f["server_syntheses_total"], 1.0);
    assert_eq!(f["step_latency"]["samples"], 8000);
    assert_eq!(f["outage_steps"], 0);
    assert!(f["step_latency"]["p50_us"].as_f64().unwrap() > 0.0);

    // 2b. The same fleet on one StepBatch stream: every vehicle's step answered, one message a step;
    // each client's files those of the fleet of streams (the traces byte for byte, the summaries but for
    // the wall time).
    let batch_dir = tmp.path().join("fleet-batch");
    let out = dsas(&[
        "fleet",
        "--server",
        &url,
        "--clients",
        "4",
        "--scenario",
        "wind-gust",
        "--duration",
        "2",
        "--batch",
        "--out",
        batch_dir.to_str().unwrap(),
        "--json",
    ]);
    let b: serde_json::Value = serde_json::from_slice(&out.stdout).expect("batch fleet json");
    assert_eq!(b["clients"], 4);
    assert_eq!(b["failed_clients"], 0);
    assert_eq!(b["steps_total"], 8000);
    assert_eq!(b["outage_steps"], 0);
    assert_eq!(b["batch_round_trip"]["samples"], 2000, "{b}");
    for (x, y) in f["per_client"]
        .as_array()
        .unwrap()
        .iter()
        .zip(b["per_client"].as_array().unwrap())
    {
        assert_eq!(x["gain_set_id"], y["gain_set_id"]);
        assert_eq!(x["constraints_respected"], y["constraints_respected"]);
        assert_eq!(y["steps"], 2000);
    }
    for i in 0..4 {
        let client = format!("client-{i:03}/wind-gust");
        let (a, b) = (streams_dir.join(&client), batch_dir.join(&client));
        let trace = std::fs::read(a.join("trace.csv")).unwrap();
        assert!(trace.len() > 1000, "{client}: a trace");
        assert!(
            trace == std::fs::read(b.join("trace.csv")).unwrap(),
            "{client}: the batch fleet's trace differs from the stream's"
        );
        let (mut sa, mut sb) = (json(&a.join("summary.json")), json(&b.join("summary.json")));
        for s in [&mut sa, &mut sb] {
            s.as_object_mut().unwrap().remove("wall_seconds");
        }
        assert_eq!(sa, sb, "{client}: summaries");
    }
    assert_eq!(server.metric("dsas_step_batch_streams_total"), 1.0);
    assert_eq!(server.metric("dsas_syntheses_total"), 1.0);

    // 2c. A campaign through the server (StepBatch, 4 runs a stream) equals the same campaign in
    // process, row for row and bit for bit.
    let cache = tmp.path().join("cache");
    dsas_client::synth::store(
        &cache,
        &dsas_client::synth::load_gain_set(&g_path).expect("the server's gain set"),
    )
    .expect("seed the local cache");
    let campaign = |source: &[&str], out: &Path| {
        let mut a = vec!["campaign"];
        a.extend(source);
        a.extend([
            "--runs",
            "10",
            "--seed",
            "3",
            "--duration",
            "2",
            "--batch-size",
            "4",
            "--no-plots",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ]);
        dsas(&a);
        std::fs::read_to_string(out.join("runs.csv")).expect("runs.csv")
    };
    let remote_rows = campaign(&["--server", &url], &tmp.path().join("campaign-remote"));
    let local_rows = campaign(
        &["--local", "--cache", cache.to_str().unwrap()],
        &tmp.path().join("campaign-local"),
    );
    assert_eq!(remote_rows.lines().count(), 11, "{remote_rows}");
    assert_eq!(remote_rows, local_rows);
    let s = json(&tmp.path().join("campaign-remote/summary.json"));
    assert_eq!(s["source"], url.as_str());
    assert_eq!(s["steps_total"], 20_000);
    assert_eq!(s["envelope"]["certificate_holds"], true, "{s}");
    // Three streams (4 + 4 + 2 runs), no new synthesis.
    assert_eq!(server.metric("dsas_step_batch_streams_total"), 4.0);
    assert_eq!(server.metric("dsas_syntheses_total"), 1.0);

    // 3. Kill the server mid-run; restart it on the same port and store.
    let kill_dir = tmp.path().join("kill");
    let mut child = Command::new(DSAS)
        .args([
            "run",
            "wind-gust",
            "--server",
            &url,
            "--duration",
            "16",
            "--realtime",
            "4",
            "--step-timeout-ms",
            "300",
            "--no-plots",
            "--quiet",
            "--out",
        ])
        .arg(&kill_dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn dsas run");
    std::thread::sleep(Duration::from_millis(1200));
    server.kill();
    std::thread::sleep(Duration::from_millis(800));
    // A new process on the same port and store.
    server.restart().expect("restart");
    let server2 = server;
    let t0 = Instant::now();
    let st = child.wait().expect("wait dsas run");
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(st.success(), "dsas run failed: {err}");
    assert!(t0.elapsed() < Duration::from_secs(30));
    let s = json(&kill_dir.join("wind-gust/summary.json"));
    assert_eq!(s["steps"], 16000, "the run completes: {s}");
    let outage = s["controller_outage_steps"].as_u64().unwrap();
    assert!(
        outage > 0 && outage < 16000,
        "driver-only steps while the server was away: {outage}"
    );
    assert!(s["controller_reconnects"].as_u64().unwrap() >= 1, "{s}");
    assert!(s["first_controller_outage"]
        .as_str()
        .unwrap()
        .contains("t = "));
    // Driver only during the outage, assistance before and after.
    let (h, rows) = trace(&kill_dir.join("wind-gust/trace.csv"));
    let col = |n: &str| h.iter().position(|c| c == n).expect(n);
    let (ok, tc) = (col("controller_ok"), col("assist_torque"));
    assert!(rows.iter().filter(|r| r[ok] == 0.0).all(|r| r[tc] == 0.0));
    assert_eq!(rows.iter().filter(|r| r[ok] == 0.0).count() as u64, outage);
    assert_eq!(rows.last().unwrap()[ok], 1.0, "reconnected by the end");
    // The restarted server resolved the stream's gain set from its store and answers Synthesize from it.
    let out = dsas(&["synth", "--server", &server2.url()]);
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("from the server's store"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(server2.metric("dsas_syntheses_total"), 0.0);
    assert_eq!(server2.metric("dsas_gain_cache_hits_total"), 1.0);
    let st = server2.terminate();
    assert!(st.success(), "dsas-server exit status {st}");

    // 4. `dsas demo` on that store: the gain sets come from it, the three tests run through Step.
    let demo_dir = tmp.path().join("demo");
    let out = dsas(&[
        "demo",
        "--store",
        store.to_str().unwrap(),
        "--out",
        demo_dir.to_str().unwrap(),
        "--duration",
        "2",
        "--trace-every",
        "10",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("demo json");
    let names: Vec<&str> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["scenario"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["wind-gust", "assistance-levels", "lane-change"]);
    for n in names {
        let d = demo_dir.join(n);
        for f in ["trace.csv", "summary.json"] {
            assert!(d.join(f).exists(), "{n}/{f}");
        }
        assert!(
            std::fs::read_dir(&d)
                .unwrap()
                .flatten()
                .any(|e| e.path().extension().is_some_and(|x| x == "png")),
            "{n}: no plot"
        );
        let s = json(&d.join("summary.json"));
        assert!(s["controller"]
            .as_str()
            .unwrap()
            .starts_with("http://127.0.0.1:"));
        assert_eq!(s["controller_outage_steps"], 0);
    }
}

/// Lane keeping on a curve through the server equals the local run (1e-9): the measured curvature
/// crosses the wire and the server's law adds the same feedforward.
#[test]
fn lane_keeping_on_a_curve_remote_equals_local() {
    let tmp = tempfile::tempdir().unwrap();
    let server = start_server(&tmp.path().join("store"));
    let url = server.url();
    let road = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/roads/circle_r300.xodr");
    let road = road.to_str().unwrap();
    let (remote_dir, local_dir) = (tmp.path().join("remote"), tmp.path().join("local"));
    let common = ["--road", road, "--duration", "20", "--no-plots", "--quiet"];
    let mut a = vec!["run", "lane-keeping", "--server", &url, "--out"];
    a.push(remote_dir.to_str().unwrap());
    a.extend(common);
    dsas(&a);
    // The same gain set, from the server's store (no second synthesis).
    let problem = tmp.path().join("problem.json");
    std::fs::write(
        &problem,
        serde_json::to_string(&dsas_client::scenario::scenario_problem(
            dsas_client::scenario::ScenarioKind::LaneKeeping,
        ))
        .unwrap(),
    )
    .unwrap();
    let g_path = tmp.path().join("gain-set.json");
    dsas(&[
        "synth",
        "--server",
        &url,
        "--problem",
        problem.to_str().unwrap(),
        "--json",
        "--out",
        g_path.to_str().unwrap(),
    ]);
    assert_eq!(server.metric("dsas_syntheses_total"), 1.0);
    let mut b = vec!["run", "lane-keeping", "--local", "--gain-set"];
    b.push(g_path.to_str().unwrap());
    b.push("--out");
    b.push(local_dir.to_str().unwrap());
    b.extend(common);
    dsas(&b);
    let (hr, rr) = trace(&remote_dir.join("lane-keeping/trace.csv"));
    let (hl, rl) = trace(&local_dir.join("lane-keeping/trace.csv"));
    assert_eq!(hr, hl);
    assert_eq!(rr.len(), 20_000);
    assert_eq!(rr.len(), rl.len());
    let col = |n: &str| hr.iter().position(|c| c == n).expect(n);
    let (ff, k) = (col("feedforward"), col("curvature"));
    assert!(
        rr.iter().all(|r| r[k] > 0.003),
        "a left circle: curvature sent"
    );
    assert!(
        rr.iter().skip(1).all(|r| r[ff] > 5.0),
        "the feedforward acts"
    );
    let mut worst = 0.0f64;
    for (x, y) in rr.iter().zip(&rl) {
        for (u, v) in x.iter().zip(y) {
            if !u.is_nan() {
                worst = worst.max((u - v).abs());
            }
        }
    }
    assert!(worst <= 1e-9, "remote and local traces differ by {worst}");
}

#[test]
fn an_unreachable_server_is_an_outage_with_backoff_not_a_hang() {
    // A port with nothing behind it.
    let port = {
        let l = TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    };
    let mut cfg = RemoteConfig::new(format!("http://127.0.0.1:{port}"));
    cfg.connect_timeout = Duration::from_millis(300);
    cfg.backoff_min = Duration::from_millis(200);
    let remote = Remote::new(cfg).unwrap();
    let g = dsas_control::GainSet {
        id: "00".repeat(32),
        ..Default::default()
    };
    let mut c = remote.controller(&g);
    let input = LawInput {
        v_x: 15.0,
        driver_state: 1.0,
        ..Default::default()
    };
    let t = Instant::now();
    let e = c.step(0, 0.0, &input).unwrap_err();
    assert!(e.0.contains(&port.to_string()), "{}", e.0);
    // Within the backoff: refused at once, without a connection attempt.
    let e = c.step(1, 0.001, &input).unwrap_err();
    assert!(e.0.contains("next attempt"), "{}", e.0);
    assert!(t.elapsed() < Duration::from_secs(2));
    assert_eq!(c.reconnects(), 0);
}

/// `Synthesize` (idempotent) keeps trying a server that is not there yet, with the reconnection backoff,
/// for `synthesize_retry`; the server's first answer (here a refusal of a bad problem) is final. With no
/// retry time it fails at once.
#[test]
fn synthesize_waits_for_a_server_that_is_starting() {
    let port = {
        let l = TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    };
    let mut cfg = RemoteConfig::new(format!("http://127.0.0.1:{port}"));
    cfg.connect_timeout = Duration::from_millis(300);
    cfg.synthesize_retry = Duration::ZERO;
    let mut bad = dsas_control::Problem::default();
    bad.vehicle.mass_kg = -1.0;
    let t = Instant::now();
    let e = Remote::new(cfg.clone())
        .unwrap()
        .synthesize(&bad)
        .unwrap_err();
    assert!(e.is_unreachable(), "{e}");
    assert!(t.elapsed() < Duration::from_secs(2), "{:?}", t.elapsed());

    let store = tempfile::tempdir().unwrap();
    let dir = store.path().to_path_buf();
    let later = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(1500));
        ServerProcess::builder()
            .store(dir.join("store"))
            .listen(format!("127.0.0.1:{port}"))
            .start()
            .unwrap_or_else(|e| panic!("{e}"))
    });
    cfg.synthesize_retry = Duration::from_secs(30);
    cfg.backoff_max = Duration::from_millis(200);
    let t = Instant::now();
    let e = Remote::new(cfg).unwrap().synthesize(&bad).unwrap_err();
    let waited = t.elapsed();
    let _server = later.join().unwrap();
    match &e {
        dsas_client::ClientError::Remote { code, message } => {
            assert_eq!(*code, tonic::Code::InvalidArgument, "{message}");
            assert!(message.contains("mass"), "{message}");
        }
        other => panic!("expected the server's refusal, got {other}"),
    }
    assert!(waited >= Duration::from_millis(1500), "{waited:?}");
}

#[test]
fn bad_server_urls_are_refused_by_name() {
    for (url, want) in [
        ("127.0.0.1:50051", "expected http://"),
        ("https://127.0.0.1:50051", "--tls-ca"),
    ] {
        let err = match Remote::new(RemoteConfig::new(url)) {
            Ok(_) => panic!("{url} accepted"),
            Err(e) => e.to_string(),
        };
        assert!(err.contains(want), "{url}: {err}");
    }
    let out = Command::new(DSAS)
        .args(["run", "wind-gust", "--server", "localhost:1", "--out"])
        .arg(std::env::temp_dir().join("dsas-bad-url"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--server"));
}

/// A Step stream refused with NOT_FOUND (a replica that does not hold the gain set) is answered with a
/// `Synthesize` of the held problem and the stream opened again, within the same sample: here the
/// replica fills the gain set from its peer (the activity variant is derived from the peer's Theorem 1
/// gain set), so nothing is synthesised there.
#[test]
fn a_not_found_stream_is_answered_with_synthesize_and_reopened() {
    let tmp = tempfile::tempdir().unwrap();
    let peer = start_server(&tmp.path().join("peer"));
    let mut problem = dsas_control::Problem::default();
    problem.design.tau_1_candidates = vec![0.5];
    let (base, cached) = Remote::new(RemoteConfig::new(peer.url()))
        .unwrap()
        .synthesize(&problem)
        .expect("the cheap design on the peer");
    assert!(!cached);
    // A variant the peer never stored: a Step for it on the replica misses there and on the peer.
    let mut driver = problem.driver;
    driver.sigma_2 *= 2.0;
    let variant = dsas_client::synth::retarget_activity(&base, &driver).unwrap();
    assert_ne!(variant.id, base.id);

    let replica = ServerProcess::builder()
        .store(tmp.path().join("replica"))
        .args(["--peers", peer.url().as_str(), "--peer-copies", "0"])
        .start()
        .unwrap_or_else(|e| panic!("{e}"));
    let mut ctl = Remote::new(RemoteConfig::new(replica.url()))
        .unwrap()
        .controller(&variant);
    let input = LawInput {
        state: [0.01, 0.002, 0.003, 0.1, 0.001, 0.0],
        v_x: 20.0,
        driver_torque: 0.5,
        driver_state: 0.8,
        curvature: 0.0,
    };
    let local = dsas_control::PdcLaw::from_gain_set(&variant).evaluate(&input);
    let out = ctl.step(0, 0.0, &input).expect("served after Synthesize");
    assert_eq!(out.assist_torque, local.assist_torque);
    assert_eq!(ctl.resyntheses(), 1);
    assert_eq!(ctl.reconnects(), 0, "one stream opened");
    assert_eq!(replica.metric("dsas_syntheses_total"), 0.0);
    assert_eq!(replica.metric("dsas_peer_fills_total"), 1.0);
    assert_eq!(peer.metric("dsas_syntheses_total"), 1.0);
    ctl.step(1, 0.01, &input).expect("the stream goes on");
    assert_eq!(ctl.resyntheses(), 1);
}
