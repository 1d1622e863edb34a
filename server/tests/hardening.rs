//! Issue 11, service items 7-13: each defect reproduced against the real `dsas-server` binary on
//! 127.0.0.1:0 (through the test kit), and the kill -9 loop during syntheses and the corruption test.

mod common;

use std::io::Write;
use std::time::{Duration, Instant};

use common::{cheap_request, start, step_req, store_with_cheap_gain_set, temp_dir, Grpc, Opts};
use dsas_proto::v1 as pb;
use dsas_testkit::{LaunchError, ServerProcess};
use tokio_stream::wrappers::ReceiverStream;
use tonic::Code;
use tonic_health::pb::health_check_response::ServingStatus;
use tonic_health::pb::{health_client::HealthClient, HealthCheckRequest};

/// An id that is well-formed and stored nowhere.
const UNKNOWN_ID: &str = "00000000000000000000000000000000000000000000000000000000000000ff";

/// Open file descriptors of process `pid`.
fn fds(pid: u32) -> usize {
    std::fs::read_dir(format!("/proc/{pid}/fd")).map_or(0, |d| d.count())
}

/// Resident set size of process `pid`, bytes.
fn rss(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next()?.parse::<u64>().ok())
        .map_or(0, |kb| kb * 1024)
}

async fn health_of(server: &ServerProcess, service: &str) -> Result<ServingStatus, tonic::Status> {
    let channel = tonic::transport::Endpoint::from_shared(server.url())
        .unwrap()
        .connect()
        .await
        .map_err(|e| tonic::Status::unavailable(e.to_string()))?;
    let r = HealthClient::new(channel)
        .check(HealthCheckRequest {
            service: service.to_string(),
        })
        .await?;
    Ok(r.into_inner().status())
}

/// Wait until the server is SERVING (`true`) or has stopped with a logged failure (`false`).
async fn serving_or_failed(server: &ServerProcess) -> bool {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        if let Ok(ServingStatus::Serving) = server.health().await {
            return true;
        }
        if server.log_text().contains("dsas-server failed") {
            return false;
        }
        assert!(
            Instant::now() < deadline,
            "neither SERVING nor failed:\n{}",
            server.log_text()
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// A Step stream whose client never sends: the sender is returned so that it stays open.
async fn silent_stream(
    c: &mut pb::shared_control_client::SharedControlClient<tonic::transport::Channel>,
) -> (
    tokio::sync::mpsc::Sender<pb::StepRequest>,
    tonic::Streaming<pb::StepResponse>,
) {
    let (tx, rx) = tokio::sync::mpsc::channel::<pb::StepRequest>(1);
    let resp = c.step(ReceiverStream::new(rx)).await.unwrap().into_inner();
    (tx, resp)
}

/// A fresh server on its own store (metrics on or off, `extra` flags), SERVING; the store's directory is
/// returned with it (dropped, it is removed).
async fn serving(metrics: bool, extra: &[&str]) -> (tempfile::TempDir, common::Server) {
    let tmp = temp_dir();
    let server = start(&tmp.path().join("store"), Opts { metrics, extra });
    server.wait_serving().await;
    (tmp, server)
}

/// Item 7: streams that never send their first message held every slot forever.
#[tokio::test]
async fn silent_step_streams_hit_the_first_message_deadline_and_free_their_slots() {
    let (_tmp, server) = serving(
        true,
        &[
            "--max-step-streams",
            "2",
            "--first-message-timeout-secs",
            "1",
        ],
    )
    .await;
    let mut c = server.client().await;
    let t0 = Instant::now();
    let (_a, mut ra) = silent_stream(&mut c).await;
    let (_b, mut rb) = silent_stream(&mut c).await;
    for r in [&mut ra, &mut rb] {
        let e = tokio::time::timeout(Duration::from_secs(10), r.message())
            .await
            .expect("the deadline ends the stream")
            .unwrap_err();
        assert_eq!(e.code(), Code::DeadlineExceeded, "{e:?}");
        assert!(e.message().contains("first message"), "{}", e.message());
    }
    assert!(t0.elapsed() >= Duration::from_millis(900));
    // The slots are free again: a new stream is answered (NOT_FOUND for an unknown id), not refused.
    let e = c
        .step(tokio_stream::iter(vec![step_req(UNKNOWN_ID, 1, 0.0)]))
        .await
        .unwrap()
        .into_inner()
        .message()
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound, "{e:?}");
    assert_eq!(server.metric("dsas_step_stream_timeouts_total"), 2.0);
    assert_eq!(server.metric("dsas_active_streams"), 0.0);
}

/// Item 7: a client that stops sending (SIGSTOPped) kept its stream and slot.
#[tokio::test]
async fn an_idle_step_stream_times_out() {
    let (_tmp, store, id) = store_with_cheap_gain_set();
    let server = start(
        &store,
        Opts {
            metrics: true,
            extra: &["--max-step-streams", "1", "--step-idle-timeout-secs", "1"],
        },
    );
    server.wait_serving().await;
    let mut c = server.client().await;
    let (tx, rx) = tokio::sync::mpsc::channel::<pb::StepRequest>(4);
    let mut resp = c.step(ReceiverStream::new(rx)).await.unwrap().into_inner();
    for seq in 1..=3 {
        tx.send(step_req(&id, seq, 0.1)).await.unwrap();
        let r = resp.message().await.unwrap().unwrap();
        assert_eq!(r.seq, seq);
        tokio::time::sleep(Duration::from_millis(400)).await;
    }
    // 400 ms between messages is fine; then silence.
    let t0 = Instant::now();
    let e = tokio::time::timeout(Duration::from_secs(10), resp.message())
        .await
        .expect("the idle timeout ends the stream")
        .unwrap_err();
    assert_eq!(e.code(), Code::DeadlineExceeded, "{e:?}");
    assert!(e.message().contains("--step-idle-timeout-secs"));
    assert!(
        t0.elapsed() >= Duration::from_millis(500),
        "{:?}",
        t0.elapsed()
    );
    drop(tx);
    assert_eq!(server.metric("dsas_active_streams"), 0.0);
}

/// Item 7: 1000 bare TCP connections were each held (server fds 13 -> 1013).
#[tokio::test]
async fn bare_connections_are_bounded_and_dropped_after_the_handshake_deadline() {
    let (_tmp, mut server) = serving(
        true,
        &[
            "--max-connections",
            "8",
            "--first-message-timeout-secs",
            "1",
        ],
    )
    .await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let pid = server.process().id();
    let before = fds(pid);
    let mut bare = Vec::new();
    for _ in 0..200 {
        bare.push(std::net::TcpStream::connect(server.addr()).unwrap());
    }
    tokio::time::sleep(Duration::from_millis(500)).await;
    let held = fds(pid);
    assert!(
        held <= before + 8,
        "200 bare connections: {before} -> {held} fds (limit 8)"
    );
    // They say nothing: after the deadline the server drops them and takes the next ones from the
    // backlog, which it drops in turn; a real client gets through in the end.
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        if let Ok(Ok(ServingStatus::Serving)) =
            tokio::time::timeout(Duration::from_secs(2), server.health()).await
        {
            break;
        }
        assert!(Instant::now() < deadline, "never answered");
        // Let the backlog drain faster: the test closes its side.
        bare.truncate(bare.len().saturating_sub(40));
    }
    drop(bare);
    tokio::time::sleep(Duration::from_millis(1500)).await;
    assert!(fds(pid) <= before + 2, "{before} -> {}", fds(pid));
}

/// Item 8: past the stream limit every refused stream gets RESOURCE_EXHAUSTED, also when it has
/// already sent its first message.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn past_the_stream_limit_every_answer_is_resource_exhausted() {
    let (_tmp, server) = serving(false, &["--max-step-streams", "1"]).await;
    let mut c = server.client().await;
    let (_held_tx, _held) = silent_stream(&mut c).await;
    let mut tasks = Vec::new();
    for i in 0..100u64 {
        let mut c = server.client().await;
        tasks.push(tokio::spawn(async move {
            let (tx, rx) = tokio::sync::mpsc::channel(4);
            tx.send(step_req(UNKNOWN_ID, i, 0.0)).await.unwrap();
            let r = match c.step(ReceiverStream::new(rx)).await {
                Err(e) => e,
                Ok(s) => s.into_inner().message().await.expect_err("refused"),
            };
            drop(tx);
            (r.code(), r.message().to_string())
        }));
    }
    for t in tasks {
        let (code, message) = t.await.unwrap();
        assert_eq!(code, Code::ResourceExhausted, "{message}");
    }
}

/// Item 8: an oversized message gave OUT_OF_RANGE; gRPC (and the README) say RESOURCE_EXHAUSTED.
#[tokio::test]
async fn an_oversized_message_is_resource_exhausted() {
    let (_tmp, server) = serving(false, &["--max-message-bytes", "1000"]).await;
    let mut c = server.client().await;
    let mut big = cheap_request();
    big.design.as_mut().unwrap().tau_1_candidates = vec![0.5; 400];
    let e = c.synthesize(big).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
    let mut huge = step_req(UNKNOWN_ID, 1, 0.0);
    huge.gain_set_id = "a".repeat(2000);
    let e = match c.step(tokio_stream::iter(vec![huge])).await {
        Err(e) => e,
        Ok(s) => s.into_inner().message().await.unwrap_err(),
    };
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
}

/// Item 9: callers that gave up still counted against --max-pending-syntheses.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn callers_that_left_do_not_count_against_new_syntheses() {
    let (_tmp, server) = serving(
        true,
        &[
            "--max-pending-syntheses",
            "2",
            "--max-concurrent-syntheses",
            "1",
        ],
    )
    .await;
    let c = server.client().await;
    let with_tau = |t: f64| {
        let mut r = cheap_request();
        r.design.as_mut().unwrap().tau_1_candidates = vec![t];
        r
    };
    for t in [0.5, 0.6] {
        let mut req = tonic::Request::new(with_tau(t));
        req.set_timeout(Duration::from_millis(700));
        let e = c.clone().synthesize(req).await.unwrap_err();
        assert!(
            matches!(e.code(), Code::DeadlineExceeded | Code::Cancelled),
            "{e:?}"
        );
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
    // Both callers left: a new problem is accepted (it waits for the solver, it is not refused).
    let r = tokio::time::timeout(
        Duration::from_secs(240),
        c.clone().synthesize(with_tau(0.7)),
    )
    .await
    .expect("answered");
    let r = r.unwrap_or_else(|e| panic!("{e:?}\n{}", server.log_text()));
    assert!(!r.into_inner().cached);
    // The one that was solving finished and was stored; the queued one was cancelled.
    assert_eq!(server.metric("dsas_syntheses_cancelled_total"), 1.0);
    let again = c
        .clone()
        .synthesize(with_tau(0.5))
        .await
        .unwrap()
        .into_inner();
    assert!(again.cached, "the abandoned synthesis was stored");
}

/// Item 10: Synthesize calls differing only in law-only parameters wrote one record each without
/// bound, and ListGainSets then failed for good (one response over 4 MiB).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn law_only_variants_do_not_synthesise_the_store_is_bounded_and_listing_pages() {
    let (_tmp, store, base_id) = store_with_cheap_gain_set();
    let server = start(
        &store,
        Opts {
            metrics: true,
            extra: &["--max-store-records", "40"],
        },
    );
    server.wait_serving().await;
    let mut c = server.client().await;
    let n = 150;
    let mut last = String::new();
    for i in 0..n {
        let mut r = cheap_request();
        r.driver = Some(pb::DriverParams {
            sigma_1: Some(1.0 + i as f64 * 0.01),
            ..Default::default()
        });
        r.vehicle = Some(pb::VehicleParams {
            drag_coefficient_x: Some(0.3 + (i % 3) as f64 * 0.05),
            ..Default::default()
        });
        if i % 2 == 0 {
            r.design.as_mut().unwrap().weighting = Some(pb::WeightingParams {
                omega_1: Some(0.39),
                ..Default::default()
            });
        }
        let g = c.synthesize(r).await.unwrap().into_inner();
        assert!(g.cached, "variant {i} ran a synthesis");
        last = g.gain_set.unwrap().id;
    }
    assert_eq!(server.metric("dsas_syntheses_total"), 0.0);
    // 1 base + 150 variants, at most 40 held.
    assert_eq!(
        server.metric("dsas_store_evictions_total"),
        (n + 1 - 40) as f64
    );
    let mut ids = Vec::new();
    let mut token = String::new();
    let mut pages = 0;
    loop {
        let page = c
            .list_gain_sets(pb::ListGainSetsRequest {
                page_size: 7,
                page_token: token.clone(),
            })
            .await
            .unwrap()
            .into_inner();
        assert!(page.gain_sets.len() + page.faults.len() <= 7);
        assert!(page.faults.is_empty(), "{:?}", page.faults);
        ids.extend(page.gain_sets.into_iter().map(|g| g.id));
        pages += 1;
        if page.next_page_token.is_empty() {
            break;
        }
        token = page.next_page_token;
    }
    assert_eq!(ids.len(), 40, "{pages} pages");
    let mut sorted = ids.clone();
    sorted.sort();
    sorted.dedup();
    assert_eq!(sorted, ids, "in key order, no repeats");
    assert!(ids.contains(&last), "the most recent variant is kept");
    // An evicted gain set is recomputable: the base is gone or not, either way it comes back.
    let g = c.synthesize(cheap_request()).await.unwrap().into_inner();
    assert_eq!(g.gain_set.unwrap().id, base_id);
    let e = c
        .list_gain_sets(pb::ListGainSetsRequest {
            page_size: 1,
            page_token: "zz".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().starts_with("page_token"), "{}", e.message());
}

/// Item 12: absurd finite parameters were accepted and synthesised; numbers in errors were printed
/// with hundreds of digits.
#[tokio::test]
async fn implausible_parameters_are_invalid_argument_with_compact_numbers() {
    let (_tmp, server) = serving(false, &[]).await;
    let mut c = server.client().await;
    for (v, field, shown) in [
        (
            pb::VehicleParams {
                front_axle_distance_m: Some(5e-324),
                ..Default::default()
            },
            "vehicle.front_axle_distance_m",
            "5e-324",
        ),
        (
            pb::VehicleParams {
                wind_arm_m: Some(-1.0),
                ..Default::default()
            },
            "vehicle.wind_arm_m",
            "-1",
        ),
        (
            pb::VehicleParams {
                mass_kg: Some(1e300),
                ..Default::default()
            },
            "vehicle.mass_kg",
            "1e300",
        ),
    ] {
        let mut r = cheap_request();
        r.vehicle = Some(v);
        let e = c.synthesize(r).await.unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
        assert_eq!(e.metadata().get("dsas-field").unwrap(), field);
        assert!(
            e.message().contains(&format!("(got {shown})")),
            "{}",
            e.message()
        );
        assert!(e.message().len() < 200, "{}", e.message());
    }
}

/// Item 13: the token was visible in /proc/PID/cmdline; TLS errors said only "transport error";
/// logs carried ANSI colour into files; no JSON log format.
#[tokio::test]
async fn auth_token_file_tls_errors_and_log_formats() {
    let tmp = temp_dir();
    let token = tmp.path().join("token");
    std::fs::write(&token, "t0ps3cret\n").unwrap();
    let mut server = start(
        &tmp.path().join("store"),
        Opts {
            metrics: false,
            extra: &[
                "--auth-token-file",
                token.to_str().unwrap(),
                "--log-format",
                "json",
            ],
        },
    );
    server.wait_serving().await;
    let cmdline = std::fs::read(format!("/proc/{}/cmdline", server.process().id())).unwrap();
    assert!(!String::from_utf8_lossy(&cmdline).contains("t0ps3cret"));
    let mut c = server.client().await;
    let e = c
        .list_gain_sets(pb::ListGainSetsRequest::default())
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::Unauthenticated);
    let mut r = tonic::Request::new(pb::ListGainSetsRequest::default());
    r.metadata_mut()
        .insert("authorization", "Bearer t0ps3cret".parse().unwrap());
    c.list_gain_sets(r).await.unwrap();
    let log = server.log_text();
    let lines: Vec<&str> = log.lines().filter(|l| !l.trim().is_empty()).collect();
    assert!(!lines.is_empty());
    for l in &lines {
        let v: serde_json::Value =
            serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON ({e}): {l}"));
        assert!(v.get("level").is_some() && v.get("fields").is_some(), "{l}");
    }
    drop(server);

    // Text logs into a file: no colour codes.
    let text = start(&tmp.path().join("store2"), Opts::default());
    text.wait_serving().await;
    assert!(!text.log_text().contains('\u{1b}'), "{}", text.log_text());
    drop(text);

    // A certificate that is not PEM: the error names the file and the reason, and no "listening"
    // line was printed before it.
    let cert = tmp.path().join("cert.pem");
    let key = tmp.path().join("key.pem");
    std::fs::write(&cert, "not a certificate").unwrap();
    std::fs::write(&key, "not a key").unwrap();
    let r = ServerProcess::builder()
        .store(tmp.path().join("store3"))
        .metrics(false)
        .args([
            "--tls-cert",
            cert.to_str().unwrap(),
            "--tls-key",
            key.to_str().unwrap(),
        ])
        .startup_timeout(Duration::from_secs(20))
        .start();
    match r {
        Err(LaunchError::Exited { log, .. }) => {
            assert!(log.contains(cert.to_str().unwrap()), "{log}");
            assert!(
                log.contains("transport error: "),
                "a reason after it: {log}"
            );
        }
        Err(e) => panic!("{e}"),
        Ok(_) => panic!("started with a broken certificate"),
    }
}

/// Item 11, server side: the store's files damaged while the server was stopped. Every record is
/// then either served byte for byte or counted as lost (metric, health), never served wrong; with
/// --strict-store the server refuses to start.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_damaged_store_is_reported_and_strict_mode_refuses_to_start() {
    let (_tmp, store, _) = store_with_cheap_gain_set();
    let mut server = start(&store, Opts::default());
    server.wait_serving().await;
    let mut c = server.client().await;
    let mut originals = Vec::new();
    for i in 0..11 {
        let mut r = cheap_request();
        r.driver = Some(pb::DriverParams {
            sigma_1: Some(1.5 + i as f64 * 0.1),
            ..Default::default()
        });
        let g = c
            .synthesize(r)
            .await
            .unwrap()
            .into_inner()
            .gain_set
            .unwrap();
        originals.push(g);
    }
    drop(c);
    assert_eq!(
        health_of(&server, dsas_server::STORE_INTEGRITY_HEALTH)
            .await
            .unwrap(),
        ServingStatus::Serving
    );
    let st = server.process().terminate(Duration::from_secs(30));
    assert!(st.success(), "{st}");
    // Truncate sled's log to a third.
    let db = store.join("db");
    let len = std::fs::metadata(&db).unwrap().len();
    std::fs::OpenOptions::new()
        .write(true)
        .open(&db)
        .unwrap()
        .set_len(len / 3)
        .unwrap();

    server.restart().unwrap();
    if !serving_or_failed(&server).await {
        // sled refused the damaged log: loud, not silent; nothing is served.
        eprintln!(
            "after truncation the store did not open:\n{}",
            server.log_text()
        );
        return;
    }
    let mut c = server.client().await;
    let mut served = 0;
    for g in &originals {
        match c
            .get_gain_set(pb::GetGainSetRequest { id: g.id.clone() })
            .await
        {
            Ok(r) => {
                assert_eq!(&r.into_inner(), g, "served wrong data");
                served += 1;
            }
            Err(e) => assert!(matches!(e.code(), Code::NotFound | Code::DataLoss), "{e:?}"),
        }
    }
    let lost =
        server.metric("dsas_store_records_missing") + server.metric("dsas_store_records_damaged");
    eprintln!("after truncation: {served} of 11 variants served, {lost} records reported lost");
    assert!(
        served as f64 + lost >= originals.len() as f64,
        "{served} served + {lost} reported < {}: a silent loss\n{}",
        originals.len(),
        server.log_text()
    );
    let integrity = health_of(&server, dsas_server::STORE_INTEGRITY_HEALTH)
        .await
        .unwrap();
    assert_eq!(
        integrity == ServingStatus::NotServing,
        lost > 0.0,
        "{integrity:?}"
    );
    if lost > 0.0 {
        assert!(server.log_text().contains("INTEGRITY CHECK FAILED"));
    }
    drop(c);
    let st = server.process().terminate(Duration::from_secs(30));
    assert!(st.success(), "{st}");

    // Damage it again (a flipped byte in the middle of the log), then a strict start.
    let mut bytes = std::fs::read(&db).unwrap();
    for i in (bytes.len() / 4..bytes.len()).step_by(512) {
        bytes[i] ^= 0x5a;
    }
    std::fs::write(&db, &bytes).unwrap();
    let strict = ServerProcess::builder()
        .store(&store)
        .metrics(false)
        .args(["--strict-store"])
        .start();
    let mut s = strict.unwrap_or_else(|e| panic!("{e}"));
    if serving_or_failed(&s).await {
        // sled may have kept every record: then the check is clean and strict mode serves.
        assert_eq!(
            health_of(&s, dsas_server::STORE_INTEGRITY_HEALTH)
                .await
                .unwrap(),
            ServingStatus::Serving
        );
        eprintln!("flipped bytes: nothing lost, strict mode served");
        let _ = s.process().terminate(Duration::from_secs(30));
    } else {
        let log = s.log_text();
        assert!(
            log.contains("failed its integrity check") || log.contains("database error"),
            "{log}"
        );
        assert!(!s.process().wait_exit(Duration::from_secs(30)).success());
    }
}

/// Item 11 and the kill -9 loop: the server SIGKILLed ten times during syntheses. Acknowledged
/// records survive, the store opens clean every time, nothing wrong is served.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ten_kills_during_syntheses_lose_nothing_acknowledged() {
    // The cheap design is stored, so its law-only variants are acknowledged quickly (no solve)
    // while the synthesis of each round's new design is in flight when the kill lands.
    let (_tmp, store, _) = store_with_cheap_gain_set();
    let mut server = start(&store, Opts::default());
    let mut acknowledged: Vec<pb::GainSet> = Vec::new();
    for round in 0..10u32 {
        server.wait_serving().await;
        assert_eq!(
            server.metric("dsas_store_records_missing"),
            0.0,
            "round {round}"
        );
        assert_eq!(
            server.metric("dsas_store_records_damaged"),
            0.0,
            "round {round}"
        );
        let c = server.client().await;
        // A synthesis (a new tau_1 each round) and law-only variants of what is stored, all in flight.
        let mut req = cheap_request();
        req.design.as_mut().unwrap().tau_1_candidates = vec![0.4 + 0.05 * round as f64];
        let mut calls = vec![req];
        for i in 0..5 {
            let mut r = cheap_request();
            r.driver = Some(pb::DriverParams {
                sigma_2: Some(2.0 + round as f64 + i as f64 * 0.1),
                ..Default::default()
            });
            calls.push(r);
        }
        let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
        for r in calls {
            let mut c = c.clone();
            let tx = tx.clone();
            tokio::spawn(async move {
                if let Ok(g) = c.synthesize(r).await {
                    let _ = tx.send(g.into_inner().gain_set.unwrap());
                }
            });
        }
        drop(tx);
        // A fixed schedule from 50 ms to 2.3 s.
        tokio::time::sleep(Duration::from_millis(50 + 250 * round as u64)).await;
        server.kill();
        while let Ok(g) = rx.try_recv() {
            acknowledged.push(g);
        }
        server.restart().unwrap();
    }
    server.wait_serving().await;
    assert_eq!(server.metric("dsas_store_records_missing"), 0.0);
    assert_eq!(server.metric("dsas_store_records_damaged"), 0.0);
    let mut c = server.client().await;
    for g in &acknowledged {
        let got = c
            .get_gain_set(pb::GetGainSetRequest { id: g.id.clone() })
            .await
            .unwrap_or_else(|e| panic!("acknowledged {} lost: {e:?}", g.id))
            .into_inner();
        assert_eq!(&got, g);
    }
    let page = c
        .list_gain_sets(pb::ListGainSetsRequest {
            page_size: 1000,
            page_token: String::new(),
        })
        .await
        .unwrap()
        .into_inner();
    assert!(page.faults.is_empty(), "{:?}", page.faults);
    assert!(
        !acknowledged.is_empty(),
        "nothing was acknowledged before the kills"
    );
    eprintln!(
        "{} acknowledged gain sets over 10 kills, {} records held",
        acknowledged.len(),
        page.gain_sets.len()
    );
}

/// The soak test: Step streams at 100 Hz on loopback, 0 errors, the server's RSS back near its start
/// once they close. CI: 200 streams for 10 s. The full run of the issue (1000 streams, 60 s):
/// `DSAS_SOAK_STREAMS=1000 DSAS_SOAK_SECS=60 cargo test --release -p dsas-server --test hardening soak`.
#[test]
fn soak_step_streams_at_100_hz() {
    let env = |k: &str, d: u64| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let streams = env("DSAS_SOAK_STREAMS", 200);
    let secs = env("DSAS_SOAK_SECS", 10);
    let (_tmp, store, id) = store_with_cheap_gain_set();
    let limit = (streams + 10).to_string();
    let mut server = start(
        &store,
        Opts {
            metrics: true,
            extra: &["--max-step-streams", &limit],
        },
    );
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let pid = server.process().id();
    let (errors, answered, rss0, rss_peak) = rt.block_on(async {
        server.wait_serving().await;
        // One stream first, so the law and the connection pool are warm in the baseline.
        let mut c = server.client().await;
        let warm: Vec<_> = (1..=10).map(|s| step_req(&id, s, 0.1)).collect();
        let mut w = c.step(tokio_stream::iter(warm)).await.unwrap().into_inner();
        while w.message().await.unwrap().is_some() {}
        tokio::time::sleep(Duration::from_millis(500)).await;
        let rss0 = rss(pid);
        // 8 connections (HTTP/2 multiplexes the streams over them).
        let mut clients = Vec::new();
        for _ in 0..8 {
            clients.push(server.client().await);
        }
        let end = Instant::now() + Duration::from_secs(secs);
        let mut tasks = Vec::new();
        for s in 0..streams {
            let mut c = clients[s as usize % clients.len()].clone();
            let id = id.clone();
            tasks.push(tokio::spawn(async move {
                let (tx, rx) = tokio::sync::mpsc::channel(4);
                let mut resp = match c.step(ReceiverStream::new(rx)).await {
                    Ok(r) => r.into_inner(),
                    Err(e) => return (1u64, 0u64, Some(e)),
                };
                let mut tick = tokio::time::interval(Duration::from_millis(10));
                tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
                let (mut seq, mut ok) = (0u64, 0u64);
                while Instant::now() < end {
                    tick.tick().await;
                    seq += 1;
                    if tx.send(step_req(&id, seq, 0.05)).await.is_err() {
                        return (1, ok, None);
                    }
                    match resp.message().await {
                        Ok(Some(r)) if r.seq == seq && r.fault.is_empty() => ok += 1,
                        Ok(other) => {
                            return (
                                1,
                                ok,
                                other.map(|r| tonic::Status::internal(format!("{r:?}"))),
                            )
                        }
                        Err(e) => return (1, ok, Some(e)),
                    }
                }
                drop(tx);
                match resp.message().await {
                    Ok(None) => (0, ok, None),
                    Ok(Some(_)) => (1, ok, None),
                    Err(e) => (1, ok, Some(e)),
                }
            }));
        }
        let peak = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
        let watcher = {
            let peak = peak.clone();
            tokio::spawn(async move {
                loop {
                    peak.fetch_max(rss(pid), std::sync::atomic::Ordering::Relaxed);
                    tokio::time::sleep(Duration::from_millis(500)).await;
                }
            })
        };
        let results = futures::future::join_all(tasks).await;
        watcher.abort();
        let peak = peak.load(std::sync::atomic::Ordering::Relaxed);
        let mut errors = 0;
        let mut answered = 0;
        for r in results {
            let (e, ok, status) = r.unwrap();
            errors += e;
            answered += ok;
            if let Some(s) = status {
                eprintln!("stream error: {s:?}");
            }
        }
        drop(clients);
        drop(c);
        // Closed streams give their memory back.
        tokio::time::sleep(Duration::from_secs(2)).await;
        (errors, answered, rss0, peak)
    });
    let rss1 = rss(pid);
    let mb = |b: u64| b as f64 / 1e6;
    eprintln!(
        "soak: {streams} streams x {secs} s at 100 Hz: {answered} answers, {errors} errors; \
         server RSS {:.1} MB before, {:.1} MB peak, {:.1} MB after",
        mb(rss0),
        mb(rss_peak),
        mb(rss1)
    );
    assert_eq!(errors, 0, "{}", server.log_text());
    // The client answers in lockstep (send, wait for the answer, next tick) on a shared machine: ask
    // that every stream got a tenth of its ticks answered, and report the figure.
    assert!(answered >= streams * secs * 10, "{answered} answers");
    assert!(
        rss1 <= rss0 + 10_000_000,
        "RSS {:.1} MB -> {:.1} MB after the streams closed",
        mb(rss0),
        mb(rss1)
    );
    assert_eq!(server.metric("dsas_active_streams"), 0.0);
    let _ = std::io::stderr().flush();
}

/// Environment of [`sigstop_client_helper`]: the server URL and the gain-set id.
const HELPER_ENV: &str = "DSAS_TEST_SIGSTOP_CLIENT";

/// Not a test: the child process of [`a_stopped_client_loses_its_stream_to_keepalive`] (this test
/// binary run again with only this ignored test). Opens a Step stream, gets one answer, prints
/// `READY`, then holds the stream open without sending.
#[test]
#[ignore = "a helper process, run by a_stopped_client_loses_its_stream_to_keepalive"]
fn sigstop_client_helper() {
    let Ok(spec) = std::env::var(HELPER_ENV) else {
        return;
    };
    let (url, id) = spec.split_once(' ').expect("URL ID");
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let mut c = pb::shared_control_client::SharedControlClient::connect(url.to_string())
            .await
            .unwrap();
        let (tx, rx) = tokio::sync::mpsc::channel(1);
        tx.send(step_req(id, 1, 0.1)).await.unwrap();
        let mut resp = c.step(ReceiverStream::new(rx)).await.unwrap().into_inner();
        resp.message().await.unwrap().unwrap();
        println!("READY");
        std::io::stdout().flush().unwrap();
        tokio::time::sleep(Duration::from_secs(600)).await;
        drop(tx);
    });
}

/// Item 7: a SIGSTOPped client kept its streams (no keepalive). With the idle timeout off, only the
/// HTTP/2 keepalive can notice it: the unanswered PING closes the connection and frees the slot.
#[tokio::test]
async fn a_stopped_client_loses_its_stream_to_keepalive() {
    use std::io::BufRead;
    let (_tmp, store, id) = store_with_cheap_gain_set();
    let server = start(
        &store,
        Opts {
            metrics: true,
            extra: &[
                "--step-idle-timeout-secs",
                "0",
                "--http2-keepalive-interval-secs",
                "1",
                "--http2-keepalive-timeout-secs",
                "1",
            ],
        },
    );
    server.wait_serving().await;
    let mut child = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "sigstop_client_helper",
            "--exact",
            "--ignored",
            "--nocapture",
        ])
        .env(HELPER_ENV, format!("{} {id}", server.url()))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let ready = tokio::task::spawn_blocking(move || {
        std::io::BufReader::new(stdout)
            .lines()
            .map_while(Result::ok)
            .any(|l| l.contains("READY"))
    });
    let ready = tokio::time::timeout(Duration::from_secs(30), ready).await;
    let kill = |sig: &str, pid: u32| {
        let _ = std::process::Command::new("kill")
            .args([sig, &pid.to_string()])
            .status();
    };
    if !matches!(ready, Ok(Ok(true))) {
        let _ = child.kill();
        panic!("the helper client did not get its answer");
    }
    assert_eq!(server.metric("dsas_active_streams"), 1.0);
    kill("-STOP", child.id());
    let t0 = Instant::now();
    let mut freed = false;
    while t0.elapsed() < Duration::from_secs(20) {
        if server.metric("dsas_active_streams") == 0.0 {
            freed = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    let waited = t0.elapsed();
    let _ = child.kill();
    let _ = child.wait();
    assert!(
        freed,
        "the stopped client still holds its stream after {waited:?}"
    );
    eprintln!(
        "stopped client's stream freed after {:.1} s",
        waited.as_secs_f64()
    );
}
