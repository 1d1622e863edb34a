//! Peer fill and the routing-key header against real `dsas-server` binaries on 127.0.0.1:0: a replica
//! with `--peers` fills a missing gain set from its peer (checked, stored, no synthesis), ignores a peer
//! that answers a tampered gain set, copies a new synthesis to a peer, asks for at most `--peer-fills`
//! misses at a time; a `dsas-routing-key` that is not the call's is INVALID_ARGUMENT naming the header.

mod common;

use std::time::{Duration, Instant};

use common::{cheap_request, start, step_req, store_with_cheap_gain_set, temp_dir, Grpc, Opts};
use dsas_control::GainSetId;
use dsas_gain_store::GainStore;
use dsas_proto::v1 as pb;
use dsas_proto::ROUTING_KEY_HEADER;
use dsas_testkit::ServerProcess;
use prost::Message;
use tokio_stream::StreamExt;
use tonic::Code;

fn keyed<T>(msg: T, key: &str) -> tonic::Request<T> {
    let mut r = tonic::Request::new(msg);
    r.metadata_mut()
        .insert(ROUTING_KEY_HEADER, key.parse().unwrap());
    r
}

/// A replica on the empty store `dir` whose one peer is `peer_url` (no copies of its own), serving.
async fn replica_of(dir: &std::path::Path, peer_url: &str) -> common::Server {
    let s = start(
        dir,
        Opts {
            extra: &["--peers", peer_url, "--peer-copies", "0"],
            ..Opts::default()
        },
    );
    s.wait_serving().await;
    s
}

/// Poll `f` every 50 ms until it holds, at most `limit`.
async fn eventually(limit: Duration, what: &str, mut f: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !f() {
        assert!(t0.elapsed() < limit, "{what}: not within {limit:?}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replica_fills_a_missing_gain_set_from_its_peer_and_synthesises_nothing() {
    let (_tmp_a, store_a, id) = store_with_cheap_gain_set();
    let peer = start(&store_a, Opts::default());
    peer.wait_serving().await;
    let peer_url = peer.url();
    let want = peer
        .client()
        .await
        .get_gain_set(pb::GetGainSetRequest { id: id.clone() })
        .await
        .unwrap()
        .into_inner();

    // GetGainSet on an empty replica: filled from the peer.
    let tmp = temp_dir();
    let b = replica_of(&tmp.path().join("b"), &peer_url).await;
    let mut cb = b.client().await;
    let t0 = Instant::now();
    let got = cb
        .get_gain_set(pb::GetGainSetRequest { id: id.clone() })
        .await
        .expect("filled from the peer")
        .into_inner();
    eprintln!(
        "GetGainSet through a peer fill: {:.1} ms",
        t0.elapsed().as_secs_f64() * 1e3
    );
    assert_eq!(got, want, "the peer's gain set, field for field");
    assert_eq!(b.metric("dsas_peer_fills_total"), 1.0);
    assert_eq!(b.metric("dsas_syntheses_total"), 0.0);
    // Stored: the next call is a store hit, no second fill; Synthesize is cached.
    cb.get_gain_set(pb::GetGainSetRequest { id: id.clone() })
        .await
        .unwrap();
    let r = cb.synthesize(cheap_request()).await.unwrap().into_inner();
    assert!(r.cached);
    assert_eq!(b.metric("dsas_peer_fills_total"), 1.0);
    // The peer was asked as a peer (its store only): it never filled or synthesised anything.
    assert_eq!(peer.metric("dsas_peer_fills_total"), 0.0);
    assert_eq!(peer.metric("dsas_syntheses_total"), 0.0);

    // A Step stream on another empty replica: resolved through a fill.
    let c = replica_of(&tmp.path().join("c"), &peer_url).await;
    let mut out = c
        .client()
        .await
        .step(tokio_stream::iter(vec![
            step_req(&id, 1, 0.1),
            step_req("", 2, 0.1),
        ]))
        .await
        .unwrap()
        .into_inner();
    for seq in [1, 2] {
        let r = out.next().await.unwrap().expect("a torque");
        assert_eq!((r.seq, r.fault.as_str()), (seq, ""));
        assert!(r.assist_torque.is_finite() && r.assist_torque != 0.0);
    }
    assert_eq!(c.metric("dsas_peer_fills_total"), 1.0);

    // Synthesize on a third: filled (cached: true), no synthesis.
    let d = replica_of(&tmp.path().join("d"), &peer_url).await;
    let r = d
        .client()
        .await
        .synthesize(cheap_request())
        .await
        .unwrap()
        .into_inner();
    assert!(r.cached, "filled, not synthesised");
    assert_eq!(r.gain_set.unwrap().id, id);
    assert_eq!(d.metric("dsas_peer_fills_total"), 1.0);
    assert_eq!(d.metric("dsas_syntheses_total"), 0.0);

    // An id no peer holds: NOT_FOUND after asking (a miss counted).
    let e = cb
        .get_gain_set(pb::GetGainSetRequest { id: "0".repeat(64) })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    assert_eq!(b.metric("dsas_peer_fill_misses_total"), 1.0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_peer_answering_a_tampered_gain_set_is_ignored_and_logged() {
    let (_tmp_a, store_a, id) = store_with_cheap_gain_set();
    // The peer's record of `id`: a well-formed record whose gains were changed by 1 %.
    {
        let st = GainStore::open(&store_a).unwrap();
        let key = GainSetId::parse_hex(&id).unwrap();
        let mut g = pb::GainSet::decode(&st.get(&key).unwrap().unwrap()[..]).unwrap();
        g.gains.as_mut().unwrap().data[0] *= 1.01;
        st.put(&key, &g.encode_to_vec()).unwrap();
    }
    let peer = start(&store_a, Opts::default());
    peer.wait_serving().await;
    let tmp = temp_dir();
    let peer_url = peer.url();
    let b = replica_of(&tmp.path().join("b"), &peer_url).await;
    let e = b
        .client()
        .await
        .get_gain_set(pb::GetGainSetRequest { id: id.clone() })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound, "{e:?}");
    assert_eq!(b.metric("dsas_peer_fill_rejected_total"), 1.0);
    assert_eq!(b.metric("dsas_peer_fills_total"), 0.0);
    let log = b.log_text();
    assert!(
        log.contains("peer's answer rejected") && log.contains("(22): K_i = V_i X^-1"),
        "{log}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_synthesis_is_copied_to_a_peer_and_outlives_its_replica() {
    let tmp = temp_dir();
    // Two replicas that know each other: a's port is reserved first, so that b can name it.
    let a_addr = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap();
    let a_url = format!("http://{a_addr}");
    let b = ServerProcess::builder()
        .store(tmp.path().join("b"))
        .args(["--peers", a_url.as_str()])
        .start()
        .unwrap_or_else(|e| panic!("{e}"));
    b.wait_serving().await;
    let a = ServerProcess::builder()
        .store(tmp.path().join("a"))
        .listen(a_addr.to_string())
        .args(["--peers", b.url().as_str(), "--peer-copies", "1"])
        .start()
        .unwrap_or_else(|e| panic!("{e}"));
    a.wait_serving().await;

    let r = a
        .client()
        .await
        .synthesize(cheap_request())
        .await
        .unwrap()
        .into_inner();
    assert!(!r.cached);
    let id = r.gain_set.unwrap().id;
    eventually(Duration::from_secs(20), "the copy on b", || {
        b.metric("dsas_peer_fills_total") == 1.0
    })
    .await;
    eventually(Duration::from_secs(5), "a counts the copy", || {
        a.metric("dsas_peer_copies_total") == 1.0
    })
    .await;
    drop(a);
    let g = b
        .client()
        .await
        .get_gain_set(pb::GetGainSetRequest { id: id.clone() })
        .await
        .expect("b holds it after a is gone")
        .into_inner();
    assert_eq!(g.id, id);
    assert_eq!(b.metric("dsas_syntheses_total"), 0.0);
}

#[tokio::test]
async fn a_routing_key_that_is_not_the_calls_is_invalid_argument_naming_the_header() {
    let (_tmp, store, id) = store_with_cheap_gain_set();
    let server = start(&store, Opts::default());
    server.wait_serving().await;
    let mut c = server.client().await;
    let wrong = "ab".repeat(32);
    let bad = |e: tonic::Status| {
        assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
        assert!(
            e.message().starts_with("dsas-routing-key: ") && e.message().contains(&wrong),
            "{}",
            e.message()
        );
    };

    // Synthesize: the key of its problem passes, another one fails, none passes.
    let r = c
        .synthesize(keyed(cheap_request(), &id))
        .await
        .unwrap()
        .into_inner();
    assert!(r.cached);
    bad(c
        .synthesize(keyed(cheap_request(), &wrong))
        .await
        .unwrap_err());
    let e = c
        .synthesize(keyed(cheap_request(), "not-hex"))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(
        e.message().starts_with("dsas-routing-key: "),
        "{}",
        e.message()
    );

    // GetGainSet.
    c.get_gain_set(keyed(pb::GetGainSetRequest { id: id.clone() }, &id))
        .await
        .unwrap();
    bad(c
        .get_gain_set(keyed(pb::GetGainSetRequest { id: id.clone() }, &wrong))
        .await
        .unwrap_err());

    // Step: the stream ends with the status before any torque.
    let mut out = c
        .step(keyed(
            tokio_stream::iter(vec![step_req(&id, 1, 0.1)]),
            &wrong,
        ))
        .await
        .unwrap()
        .into_inner();
    bad(out.next().await.unwrap().unwrap_err());
    let mut out = c
        .step(keyed(tokio_stream::iter(vec![step_req(&id, 1, 0.1)]), &id))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(out.next().await.unwrap().unwrap().fault, "");
    assert_eq!(server.metric("dsas_syntheses_total"), 0.0);
}

/// A serving replica on the empty store `dir` with `--peer-fills 1`, the peer timeout `timeout_ms`, and
/// one peer that accepts connections and never answers (each fill lasts the whole peer timeout).
async fn replica_with_a_silent_peer(dir: &std::path::Path, timeout_ms: &str) -> common::Server {
    let silent = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let silent_url = format!("http://{}", silent.local_addr().unwrap());
    tokio::spawn(async move {
        let mut held = Vec::new();
        while let Ok((c, _)) = silent.accept().await {
            held.push(c);
        }
    });
    let s = start(
        dir,
        Opts {
            extra: &[
                "--peers",
                &silent_url,
                "--peer-copies",
                "0",
                "--peer-fills",
                "1",
                "--peer-timeout-ms",
                timeout_ms,
            ],
            ..Opts::default()
        },
    );
    s.wait_serving().await;
    s
}

/// Misses of distinct ids nobody has (a flood of made-up ids) ask the peers for at most `--peer-fills`
/// of them at a time: here one, against a peer that accepts connections and never answers, so each fill
/// lasts the whole 1 s peer timeout. The other misses wait for the slot up to two peer timeouts and are
/// then shed: UNAVAILABLE without asking (retry later), counted. Without the limit all ten would ask at
/// once (ten NOT_FOUND, nothing shed).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn misses_of_distinct_ids_ask_the_peers_at_most_peer_fills_at_a_time() {
    let tmp = temp_dir();
    let s = replica_with_a_silent_peer(&tmp.path().join("a"), "1000").await;
    let mut clients = Vec::new();
    for _ in 0..10 {
        clients.push(s.client().await);
    }
    let t0 = Instant::now();
    let answers = futures::future::join_all(clients.into_iter().enumerate().map(
        |(k, mut c)| async move {
            let id = format!("{:02x}", k + 1).repeat(32);
            c.get_gain_set(pb::GetGainSetRequest { id }).await
        },
    ))
    .await;
    let took = t0.elapsed();
    let code = |c: Code| {
        answers
            .iter()
            .filter(|a| a.as_ref().unwrap_err().code() == c)
            .count()
    };
    let (missing, busy) = (code(Code::NotFound), code(Code::Unavailable));
    let asked = s.metric("dsas_peer_fill_misses_total");
    let shed = s.metric("dsas_peer_fill_shed_total");
    eprintln!("10 misses in {took:?}: {asked} asked the peer (one at a time), {shed} shed");
    assert_eq!(missing + busy, 10, "{answers:?}");
    assert_eq!((missing as f64, busy as f64), (asked, shed));
    // One at a time, 1 s each, within the 2 s wait: two or three asked, the rest shed.
    assert!((1.0..=3.0).contains(&asked), "asked {asked}");
    assert!(shed >= 7.0, "shed {shed}");
    assert_eq!(s.metric("dsas_syntheses_total"), 0.0);
}

/// A Synthesize whose peer fill is shed is UNAVAILABLE, not a synthesis in the fill's place (the peers
/// may hold it; the client retries). `--peer-fills 1`, a peer that never answers, a 2 s peer timeout
/// (so a fill lasts 2 s and a miss waits up to 4 s for the slot): three misses queue ahead of the
/// Synthesize, 0.3 s apart, and hold the slot over [0, 2], [2, 4] and [4, 6] s; the Synthesize, queued
/// at 0.9 s, gives up at 4.9 s.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_synthesize_whose_fill_is_shed_is_unavailable_and_synthesises_nothing() {
    let tmp = temp_dir();
    let s = replica_with_a_silent_peer(&tmp.path().join("a"), "2000").await;
    // Connected first, so that the spacing is the requests' own.
    let mut clients = Vec::new();
    for _ in 0..4 {
        clients.push(s.client().await);
    }
    let mut synthesize = clients.pop().unwrap();
    let mut misses = Vec::new();
    for (k, mut c) in (0..3u8).zip(clients) {
        misses.push(tokio::spawn(async move {
            let id = format!("{:02x}", 0xa0 + k).repeat(32);
            c.get_gain_set(pb::GetGainSetRequest { id }).await
        }));
        tokio::time::sleep(Duration::from_millis(300)).await;
    }
    let t0 = Instant::now();
    let e = synthesize
        .synthesize(cheap_request())
        .await
        .expect_err("shed");
    eprintln!("Synthesize answered after {:?}: {e:?}", t0.elapsed());
    assert_eq!(e.code(), Code::Unavailable, "{e:?}");
    assert!(e.message().contains("--peer-fills"), "{e:?}");
    for m in misses {
        let r = m.await.unwrap();
        assert_eq!(r.unwrap_err().code(), Code::NotFound);
    }
    assert_eq!(s.metric("dsas_peer_fill_shed_total"), 1.0);
    assert_eq!(s.metric("dsas_peer_fill_misses_total"), 3.0);
    assert_eq!(s.metric("dsas_syntheses_total"), 0.0);
}
