//! Integration tests against the real `dsas-server` binary on 127.0.0.1:0 with temp stores.

mod common;

use std::time::{Duration, Instant};

use common::{
    bin, cheap_request, start, step_req, store_with_cheap_gain_set, temp_dir, template_store, Grpc,
    Opts,
};
use dsas_control::PdcLaw;
use dsas_proto::v1 as pb;
use tokio_stream::StreamExt;
use tonic::Code;
use tonic_health::pb::health_check_response::ServingStatus;

fn bad_mass_request() -> pb::SynthesizeRequest {
    pb::SynthesizeRequest {
        vehicle: Some(pb::VehicleParams {
            mass_kg: Some(-1.0),
            ..Default::default()
        }),
        ..Default::default()
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn thirty_two_concurrent_synthesize_calls_run_one_synthesis_and_survive_sigkill() {
    let tmp = temp_dir();
    let store = tmp.path().join("store");
    let server = start(&store, Opts::default());
    server.wait_serving().await;
    let client = server.client().await;

    let t0 = Instant::now();
    let calls: Vec<_> = (0..32)
        .map(|_| {
            let mut c = client.clone();
            tokio::spawn(async move { c.synthesize(cheap_request()).await })
        })
        .collect();
    let mut ids = Vec::new();
    for call in calls {
        let r = call.await.unwrap().expect("synthesize").into_inner();
        assert!(!r.cached, "nothing was in the store");
        let g = r.gain_set.unwrap();
        assert!(g.verification.as_ref().unwrap().passed);
        ids.push(g.id);
    }
    eprintln!(
        "32 concurrent Synthesize: {:.1} s",
        t0.elapsed().as_secs_f64()
    );
    assert!(ids.iter().all(|id| *id == ids[0]), "{ids:?}");
    assert_eq!(ids[0].len(), 64);
    assert_eq!(server.metric("dsas_syntheses_total"), 1.0);
    assert_eq!(server.metric("dsas_synthesize_requests_total"), 32.0);

    // SIGKILL right after the acknowledged synthesis, restart on the same store.
    let mut server = server;
    server.kill();
    server.restart().expect("restart on the same store");
    server.wait_serving().await;
    let mut client = server.client().await;
    let t1 = Instant::now();
    let r = client
        .synthesize(cheap_request())
        .await
        .unwrap()
        .into_inner();
    let hit = t1.elapsed();
    assert!(r.cached, "the gain set survived SIGKILL");
    assert_eq!(r.gain_set.as_ref().unwrap().id, ids[0]);
    assert!(hit < Duration::from_secs(2), "cache hit took {hit:?}");
    assert_eq!(server.metric("dsas_syntheses_total"), 0.0);
    assert_eq!(server.metric("dsas_gain_cache_hits_total"), 1.0);

    let got = client
        .get_gain_set(pb::GetGainSetRequest { id: ids[0].clone() })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(Some(got), r.gain_set);
    let list = client
        .list_gain_sets(pb::ListGainSetsRequest::default())
        .await
        .unwrap()
        .into_inner();
    assert_eq!(list.gain_sets.len(), 1);
    assert_eq!(list.gain_sets[0].id, ids[0]);
    assert!(list.faults.is_empty());
}

#[tokio::test]
async fn bad_request_is_invalid_argument_naming_the_field() {
    let tmp = temp_dir();
    let store = tmp.path().join("store");
    let server = start(&store, Opts::default());
    server.wait_serving().await;
    let mut c = server.client().await;

    let e = c.synthesize(bad_mass_request()).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
    assert!(
        e.message()
            .starts_with("vehicle.mass_kg must be finite and > 0"),
        "{}",
        e.message()
    );
    assert_eq!(e.metadata().get("dsas-field").unwrap(), "vehicle.mass_kg");

    let e = c
        .synthesize(pb::SynthesizeRequest {
            design: Some(pb::DesignSpec {
                speed_min_mps: Some(30.0),
                ..Default::default()
            }),
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(
        e.message().starts_with("design.speed_max_mps"),
        "{}",
        e.message()
    );

    let e = c
        .synthesize(pb::SynthesizeRequest {
            design: Some(pb::DesignSpec {
                state_scaling: vec![1.0; 3],
                ..Default::default()
            }),
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(
        e.message().starts_with("design.state_scaling"),
        "{}",
        e.message()
    );

    let e = c
        .get_gain_set(pb::GetGainSetRequest { id: "xyz".into() })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().starts_with("id: "), "{}", e.message());

    // Bytes that are not the message: INVALID_ARGUMENT naming the message and the field (tonic's own
    // codec said INTERNAL), on a unary call and on the Step stream.
    let channel = tonic::transport::Channel::from_shared(server.url())
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut raw = tonic::client::Grpc::new(channel);
    raw.ready().await.unwrap();
    // GetGainSetRequest.id (field 1, a string) sent as a varint.
    let e = raw
        .unary(
            tonic::Request::new(vec![0x08, 0x01]),
            tonic::codegen::http::uri::PathAndQuery::from_static(
                "/dsas.v1.SharedControl/GetGainSet",
            ),
            RawCodec,
        )
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
    assert!(
        e.message().contains("GetGainSetRequest.id"),
        "{}",
        e.message()
    );
    // StepRequest.t (field 3, a double) sent as a string.
    raw.ready().await.unwrap();
    let mut answers = raw
        .streaming(
            tonic::Request::new(tokio_stream::iter(vec![vec![0x1a, 0x01, 0x00]])),
            tonic::codegen::http::uri::PathAndQuery::from_static("/dsas.v1.SharedControl/Step"),
            RawCodec,
        )
        .await
        .unwrap()
        .into_inner();
    let e = answers.message().await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
    assert!(e.message().contains("StepRequest.t"), "{}", e.message());

    assert_eq!(server.metric("dsas_syntheses_total"), 0.0);
}

/// Messages as raw bytes: to send what no generated client would.
#[derive(Debug, Clone, Copy, Default)]
struct RawCodec;

impl tonic::codec::Codec for RawCodec {
    type Encode = Vec<u8>;
    type Decode = Vec<u8>;
    type Encoder = RawCodec;
    type Decoder = RawCodec;

    fn encoder(&mut self) -> Self {
        RawCodec
    }

    fn decoder(&mut self) -> Self {
        RawCodec
    }
}

impl tonic::codec::Encoder for RawCodec {
    type Item = Vec<u8>;
    type Error = tonic::Status;

    fn encode(
        &mut self,
        item: Vec<u8>,
        dst: &mut tonic::codec::EncodeBuf<'_>,
    ) -> Result<(), tonic::Status> {
        use prost::bytes::BufMut as _;
        dst.put_slice(&item);
        Ok(())
    }
}

impl tonic::codec::Decoder for RawCodec {
    type Item = Vec<u8>;
    type Error = tonic::Status;

    fn decode(
        &mut self,
        src: &mut tonic::codec::DecodeBuf<'_>,
    ) -> Result<Option<Vec<u8>>, tonic::Status> {
        use prost::bytes::Buf as _;
        Ok(Some(src.copy_to_bytes(src.remaining()).to_vec()))
    }
}

#[tokio::test]
async fn unknown_gain_set_id_is_not_found() {
    let tmp = temp_dir();
    let store = tmp.path().join("store");
    let server = start(&store, Opts::default());
    server.wait_serving().await;
    let mut c = server.client().await;
    let unknown = "0".repeat(64);

    let e = c
        .get_gain_set(pb::GetGainSetRequest {
            id: unknown.clone(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    assert!(e.message().contains(&unknown));

    let mut out = c
        .step(tokio_stream::iter(vec![step_req(&unknown, 1, 0.1)]))
        .await
        .expect("the stream opens; the error comes on it")
        .into_inner();
    let e = out.next().await.unwrap().unwrap_err();
    assert_eq!(e.code(), Code::NotFound, "{e:?}");
}

#[tokio::test]
async fn step_first_message_without_gain_set_id_is_invalid_argument() {
    let tmp = temp_dir();
    let store = tmp.path().join("store");
    let server = start(&store, Opts::default());
    server.wait_serving().await;
    let mut c = server.client().await;
    let mut out = c
        .step(tokio_stream::iter(vec![step_req("", 1, 0.1)]))
        .await
        .unwrap()
        .into_inner();
    let e = out.next().await.unwrap().unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().starts_with("gain_set_id"), "{}", e.message());
    // An empty stream, too.
    let mut out = c
        .step(tokio_stream::iter(Vec::<pb::StepRequest>::new()))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        out.next().await.unwrap().unwrap_err().code(),
        Code::InvalidArgument
    );
}

#[tokio::test]
async fn step_answers_two_messages_with_the_law_of_the_gain_set() {
    let (_tmp, store, id) = store_with_cheap_gain_set();
    let server = start(&store, Opts::default());
    server.wait_serving().await;
    let mut c = server.client().await;

    let g = c
        .get_gain_set(pb::GetGainSetRequest { id: id.clone() })
        .await
        .unwrap()
        .into_inner();
    let law = PdcLaw::from_gain_set(&dsas_control::GainSet::try_from(&g).unwrap());

    // The second message leaves gain_set_id empty: only the first must carry it.
    let reqs = vec![step_req(&id, 10, 0.2), step_req("", 11, -0.1)];
    let mut out = c
        .step(tokio_stream::iter(reqs.clone()))
        .await
        .unwrap()
        .into_inner();
    let mut got = Vec::new();
    while let Some(r) = out.next().await {
        got.push(r.expect("step response"));
    }
    assert_eq!(got.len(), 2);
    for (q, r) in reqs.iter().zip(&got) {
        assert_eq!(r.seq, q.seq);
        assert_eq!(r.fault, "");
        let want = law.evaluate(&q.sample().admit().expect("an admissible sample"));
        assert_eq!(r.assist_torque, want.assist_torque);
        assert_eq!(r.u, want.u);
        assert_eq!(r.mu, want.mu);
        assert_eq!(r.theta_d, want.theta_d);
        assert_eq!(r.memberships, want.memberships.to_vec());
        assert_eq!(r.lyapunov, want.lyapunov);
        assert_eq!(r.in_invariant_set, want.in_invariant_set);
        assert_eq!(r.saturated, want.saturated);
        assert!((r.memberships.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }
    assert_ne!(got[0].assist_torque, 0.0);
    assert_eq!(server.metric("dsas_step_requests_total"), 2.0);
    assert_eq!(server.metric("dsas_step_latency_seconds_count"), 2.0);
}

#[tokio::test]
async fn step_with_nan_gives_a_fault_and_the_stream_continues() {
    let (_tmp, store, id) = store_with_cheap_gain_set();
    let server = start(&store, Opts::default());
    server.wait_serving().await;
    let mut c = server.client().await;

    // Lockstep: send one, wait for its answer, send the next.
    let (tx, rx) = tokio::sync::mpsc::channel(1);
    tx.send(step_req(&id, 1, 0.1)).await.unwrap();
    let mut out = c
        .step(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await
        .unwrap()
        .into_inner();
    let r1 = out.next().await.unwrap().unwrap();
    assert_eq!((r1.seq, r1.fault.as_str()), (1, ""));

    // 50 N m/s (the default ramp) over the 0.01 s between samples.
    let step = 0.5 + 1e-12;
    tx.send(step_req("", 2, f64::NAN)).await.unwrap();
    let r2 = out.next().await.unwrap().unwrap();
    assert_eq!(r2.seq, 2);
    assert_eq!(
        (r2.fault_code(), r2.fault_field.as_str(), r2.fault.as_str()),
        (
            pb::FaultCode::NonFiniteInput,
            "state.y_l",
            "state.y_l: non-finite value"
        )
    );
    assert!((r1.assist_torque - r2.assist_torque).abs() <= step);
    assert!(r2.assist_torque.abs() < r1.assist_torque.abs() || r2.assist_torque == 0.0);
    assert_eq!(r2.ramping, r2.assist_torque != 0.0);

    let mut fast = step_req("", 3, 0.1);
    fast.v_x = Some(80.0);
    tx.send(fast).await.unwrap();
    let r3 = out.next().await.unwrap().unwrap();
    assert_eq!(r3.fault_code(), pb::FaultCode::SpeedOutsidePremise);
    assert!(r3.fault.starts_with("v_x: outside"), "{}", r3.fault);
    assert!((r2.assist_torque - r3.assist_torque).abs() <= step);

    // Good samples again: the torque returns to the law's at the ramp's rate, then is the law's.
    let mut prev = r3.assist_torque;
    let mut seq = 4;
    loop {
        tx.send(step_req("", seq, 0.1)).await.unwrap();
        let r = out.next().await.unwrap().unwrap();
        assert_eq!((r.seq, r.fault.as_str()), (seq, ""));
        assert!((r.assist_torque - prev).abs() <= step);
        prev = r.assist_torque;
        seq += 1;
        if !r.ramping {
            assert_eq!(r.assist_torque, r1.assist_torque, "same input, same output");
            break;
        }
        assert!(seq < 200, "the ramp ends");
    }

    drop(tx);
    assert!(
        out.next().await.is_none(),
        "the stream ends when the client's does"
    );
    assert_eq!(server.metric("dsas_step_faults_total"), 2.0);
    assert_eq!(server.metric("dsas_active_streams"), 0.0);
}

#[tokio::test]
async fn auth_token_is_required_when_set_and_health_is_exempt() {
    let tmp = temp_dir();
    let store = tmp.path().join("store");
    let server = start(
        &store,
        Opts {
            metrics: false,
            extra: &["--auth-token", "s3cret"],
        },
    );
    // Health needs no token.
    server.wait_serving().await;

    let mut c = server.client().await;
    let e = c.synthesize(bad_mass_request()).await.unwrap_err();
    assert_eq!(e.code(), Code::Unauthenticated, "{e:?}");
    let e = c
        .list_gain_sets(pb::ListGainSetsRequest::default())
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::Unauthenticated);

    let with = |token: &str, req| {
        let mut r = tonic::Request::new(req);
        r.metadata_mut()
            .insert("authorization", format!("Bearer {token}").parse().unwrap());
        r
    };
    let e = c
        .synthesize(with("wrong", bad_mass_request()))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::Unauthenticated);
    // The right token gets through to validation.
    let e = c
        .synthesize(with("s3cret", bad_mass_request()))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    let mut r = tonic::Request::new(pb::ListGainSetsRequest::default());
    r.metadata_mut()
        .insert("authorization", "Bearer s3cret".parse().unwrap());
    assert!(c
        .list_gain_sets(r)
        .await
        .unwrap()
        .into_inner()
        .gain_sets
        .is_empty());
}

#[tokio::test]
async fn health_is_not_serving_until_the_store_is_open_and_healthcheck_exits_0_or_1() {
    let tmp = temp_dir();
    let store = tmp.path().join("store");
    // Hold the store's lock so that the server cannot open it yet.
    let held = dsas_gain_store::GainStore::open(&store).unwrap();
    let server = start(&store, Opts::default());
    assert_eq!(server.health().await.unwrap(), ServingStatus::NotServing);
    let hc = |addr: String| {
        std::process::Command::new(bin())
            .args(["healthcheck", "--addr", &addr])
            .output()
            .unwrap()
    };
    let out = hc(server.addr().to_string());
    assert_eq!(out.status.code(), Some(1), "NOT_SERVING exits 1");

    drop(held);
    server.wait_serving().await;
    let out = hc(server.addr().to_string());
    assert!(out.status.success(), "{out:?}");
    assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), "Serving");
    let out = hc(server.url());
    assert!(out.status.success(), "a URL works too");

    // SIGTERM: graceful exit 0; then nothing answers and the healthcheck exits 1.
    let addr = server.addr().to_string();
    let st = server.terminate();
    assert!(st.success(), "{st}");
    assert_eq!(hc(addr).status.code(), Some(1));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_ends_open_step_streams_and_exits_zero() {
    let (_tmp, store, id) = store_with_cheap_gain_set();
    let server = start(&store, Opts::default());
    server.wait_serving().await;
    let mut c = server.client().await;
    let (tx, rx) = tokio::sync::mpsc::channel(1);
    tx.send(step_req(&id, 1, 0.1)).await.unwrap();
    let mut out = c
        .step(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(out.next().await.unwrap().unwrap().fault, "");
    assert_eq!(server.metric("dsas_active_streams"), 1.0);

    let t0 = Instant::now();
    let waiter = tokio::task::spawn_blocking(move || server.terminate());
    // The open stream is ended by the server (UNAVAILABLE), not left hanging.
    let end = tokio::time::timeout(Duration::from_secs(10), out.next())
        .await
        .expect("stream ended");
    match end {
        Some(Err(s)) => assert_eq!(s.code(), Code::Unavailable, "{s:?}"),
        None => {}
        Some(Ok(r)) => panic!("unexpected response {r:?}"),
    }
    let st = waiter.await.unwrap();
    assert!(st.success(), "{st}");
    assert!(
        t0.elapsed() < Duration::from_secs(8),
        "drained in {:?}",
        t0.elapsed()
    );
    drop(tx);
    drop(c);
}

#[tokio::test]
async fn infeasible_design_is_failed_precondition_and_never_cached() {
    let tmp = temp_dir();
    let store = tmp.path().join("store");
    let server = start(&store, Opts::default());
    server.wait_serving().await;
    let mut c = server.client().await;
    let mut req = cheap_request();
    req.design.as_mut().unwrap().wind_bound_n = Some(400.0);
    let t0 = Instant::now();
    let e = c.synthesize(req).await.unwrap_err();
    eprintln!("infeasible synthesis: {:.1} s", t0.elapsed().as_secs_f64());
    assert_eq!(e.code(), Code::FailedPrecondition, "{e:?}");
    assert!(e.message().contains("solver status"), "{}", e.message());
    assert!(
        e.message().contains("largest admissible wind bound"),
        "{}",
        e.message()
    );
    let max: f64 = e
        .metadata()
        .get("dsas-max-wind-bound-n")
        .unwrap()
        .to_str()
        .unwrap()
        .parse()
        .unwrap();
    assert!(max > 0.0 && max < 400.0, "{max}");
    assert!(e.metadata().get("dsas-solver-status").is_some());
    let list = c
        .list_gain_sets(pb::ListGainSetsRequest::default())
        .await
        .unwrap()
        .into_inner();
    assert!(list.gain_sets.is_empty(), "a failure is never stored");
    assert_eq!(server.metric("dsas_synthesis_failures_total"), 1.0);
}

#[tokio::test]
async fn tls_serves_grpc_and_the_healthcheck_verifies_the_ca() {
    if std::process::Command::new("openssl")
        .arg("version")
        .output()
        .is_err()
    {
        eprintln!("SKIPPED tls test: no openssl binary to make a test certificate");
        return;
    }
    let tmp = temp_dir();
    let dir = tmp.path().to_path_buf();
    let sh = |args: &str| {
        let st = std::process::Command::new("sh")
            .arg("-c")
            .arg(args)
            .current_dir(&dir)
            .output()
            .unwrap();
        assert!(st.status.success(), "{args}: {st:?}");
    };
    sh("openssl req -x509 -newkey rsa:2048 -nodes -keyout ca.key -out ca.pem -days 2 -subj /CN=dsas-test-ca");
    sh("openssl req -newkey rsa:2048 -nodes -keyout server.key -out server.csr -subj /CN=localhost");
    sh("printf 'subjectAltName=DNS:localhost,IP:127.0.0.1\\nbasicConstraints=CA:FALSE\\n' > ext.cnf && \
        openssl x509 -req -in server.csr -CA ca.pem -CAkey ca.key -CAcreateserial -out server.pem -days 2 -extfile ext.cnf");
    let cert = dir.join("server.pem");
    let key = dir.join("server.key");
    let server = start(
        &dir.join("store"),
        Opts {
            metrics: false,
            extra: &[
                "--tls-cert",
                cert.to_str().unwrap(),
                "--tls-key",
                key.to_str().unwrap(),
            ],
        },
    );
    let hc = |ca: Option<&str>| {
        let mut cmd = std::process::Command::new(bin());
        cmd.args([
            "healthcheck",
            "--addr",
            &format!("localhost:{}", server.addr().port()),
        ]);
        if let Some(ca) = ca {
            cmd.args(["--tls-ca", ca]);
        }
        cmd.output().unwrap()
    };
    let ca = dir.join("ca.pem");
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let out = hc(Some(ca.to_str().unwrap()));
        if out.status.success() {
            break;
        }
        assert!(Instant::now() < deadline, "{out:?}\n{}", server.log_text());
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert_eq!(hc(None).status.code(), Some(1), "plaintext is refused");

    let tls = tonic::transport::ClientTlsConfig::new()
        .ca_certificate(tonic::transport::Certificate::from_pem(
            std::fs::read(&ca).unwrap(),
        ))
        .domain_name("localhost");
    let channel = tonic::transport::Endpoint::from_shared(format!(
        "https://127.0.0.1:{}",
        server.addr().port()
    ))
    .unwrap()
    .tls_config(tls)
    .unwrap()
    .connect()
    .await
    .unwrap();
    let mut c = dsas_proto::v1::shared_control_client::SharedControlClient::new(channel);
    let e = c.synthesize(bad_mass_request()).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
}

#[tokio::test]
async fn limits_give_resource_exhausted() {
    let tmp = temp_dir();
    let store = tmp.path().join("store");
    let server = start(
        &store,
        Opts {
            metrics: true,
            extra: &["--max-step-streams", "1", "--max-pending-syntheses", "1"],
        },
    );
    server.wait_serving().await;
    let mut c = server.client().await;

    // One Step stream holds the only slot (still waiting for its first message).
    let (_tx, rx) = tokio::sync::mpsc::channel::<pb::StepRequest>(1);
    let _held = c
        .step(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await
        .unwrap();
    let e = c
        .step(tokio_stream::iter(vec![step_req("", 1, 0.0)]))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
    assert!(
        e.message().contains("--max-step-streams"),
        "{}",
        e.message()
    );

    // One synthesis in flight fills --max-pending-syntheses 1; a different problem is refused at once
    // (the server is SIGKILLed when the test ends, so the first synthesis costs little).
    let mut c1 = c.clone();
    let _first = tokio::spawn(async move { c1.synthesize(cheap_request()).await });
    let deadline = Instant::now() + Duration::from_secs(20);
    while server.metric("dsas_gain_cache_misses_total") < 1.0 {
        assert!(Instant::now() < deadline);
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let mut other = cheap_request();
    other.design.as_mut().unwrap().u_max_nm = Some(12.0);
    let e = c.synthesize(other).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
    assert!(
        e.message().contains("--max-pending-syntheses"),
        "{}",
        e.message()
    );
}

#[tokio::test]
async fn reflection_v1_lists_the_services() {
    use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
    use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
    use tonic_reflection::pb::v1::server_reflection_response::MessageResponse;
    use tonic_reflection::pb::v1::ServerReflectionRequest;

    let tmp = temp_dir();
    let store = tmp.path().join("store");
    let server = start(
        &store,
        Opts {
            metrics: false,
            extra: &[],
        },
    );
    server.wait_serving().await;
    let channel = tonic::transport::Endpoint::from_shared(server.url())
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut c = ServerReflectionClient::new(channel);
    let req = ServerReflectionRequest {
        host: String::new(),
        message_request: Some(MessageRequest::ListServices(String::new())),
    };
    let mut out = c
        .server_reflection_info(tokio_stream::iter(vec![req]))
        .await
        .unwrap()
        .into_inner();
    let resp = out.next().await.unwrap().unwrap();
    let Some(MessageResponse::ListServicesResponse(list)) = resp.message_response else {
        panic!("{resp:?}");
    };
    let names: Vec<_> = list.service.into_iter().map(|s| s.name).collect();
    for want in [
        "dsas.v1.SharedControl",
        "grpc.health.v1.Health",
        "grpc.reflection.v1.ServerReflection",
    ] {
        assert!(names.iter().any(|n| n == want), "{want} not in {names:?}");
    }
}

/// `tests/grpcurl/e2e.sh`: the real grpcurl (reflection v1alpha only) against the real server, on a
/// copy of the template store (so its Synthesize is a cache hit; the script run alone synthesises).
/// The script finds or installs grpcurl itself and skips loudly only when it cannot.
#[test]
fn grpcurl_end_to_end() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = std::process::Command::new("bash")
        .arg(root.join("tests/grpcurl/e2e.sh"))
        .env("DSAS_SERVER_BIN", bin())
        .env("DSAS_E2E_STORE", template_store())
        .output()
        .expect("run e2e.sh");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{stderr}");
    println!("{stdout}");
    assert!(out.status.success(), "e2e.sh failed: {}", out.status);
    if stderr.contains("SKIPPED") {
        eprintln!("grpcurl_end_to_end: SKIPPED (grpcurl not found), see above");
    } else {
        assert!(stdout.contains(" passed, 0 failed"), "{stdout}");
    }
}
