//! `dsas bench step`: lockstep Step round trips (send one request, wait for its reply, send the
//! next) on N concurrent streams, against the server and against the echo floor in the same run, with
//! the same client code (`lockstep.rs`); then `GetGainSet` latency for a stored gain set. The flags are
//! in [`args`], the report in [`report`].

mod aggregate;
pub mod args;
mod lockstep;
pub mod report;

use std::time::{Duration, Instant};

use dsas_proto::bench::v1::step_echo_client::StepEchoClient;
use dsas_proto::v1::shared_control_client::SharedControlClient;
use dsas_proto::v1::{GetGainSetRequest, SynthesizeRequest};
use prost::Message;
use tonic::metadata::AsciiMetadataValue;
use tonic::transport::Channel;

use crate::connect;
use crate::error::{ClientError, Context};
use crate::stats::{load_average, percentiles};

use super::procs;
use aggregate::Accum;
use lockstep::{run_round, sample, Lockstep, StepClient, Which};

pub use args::StepArgs;
pub use report::{
    describe, GetGainSetReport, Ratios, RoundReport, StepReport, TargetReport, Targets,
    GET_GAIN_SET_P99_MAX_MS, GET_WARMUP, P50_RATIO_MAX, THROUGHPUT_RATIO_MIN, THROUGHPUT_STREAMS,
};

/// `dsas bench step`: measure and report (human text, or JSON with `--json`).
pub async fn run(args: StepArgs) -> Result<(), ClientError> {
    let report = measure(&args).await?;
    if args.json {
        let text = serde_json::to_string_pretty(&report)
            .map_err(|e| ClientError::Internal(format!("report as JSON: {e}")))?;
        println!("{text}");
    } else {
        print!("{}", describe(&report));
    }
    Ok(())
}

/// Everything `dsas bench step` measures.
pub async fn measure(args: &StepArgs) -> Result<StepReport, ClientError> {
    let auth = connect::bearer(args.auth_token.as_deref())?;
    if args.store.is_some() && !args.spawn_server {
        return Err(ClientError::usage(
            "--store is the store of --spawn-server's server; with --server it has no use",
        ));
    }
    let wanted_id = args.gain_set_id()?;
    let server_url = args.server_url()?;
    let request = match &args.problem {
        Some(p) => {
            let problem: dsas_control::Problem = crate::synth::read_json(p, "--problem")?;
            SynthesizeRequest::from(&problem)
        }
        None => SynthesizeRequest::default(),
    };
    let load_before = load_average();

    // The server: given, or spawned on a temporary (or the given) store; killed when dropped.
    let (url, spawned) = match server_url {
        Some(url) => (url, None),
        None => {
            let s = procs::spawn_server(args.store.clone()).await?;
            progress(
                args.quiet,
                format_args!(
                    "spawned dsas-server on {}, store {}",
                    s.url(),
                    s.store().display()
                ),
            );
            (s.url(), Some(s))
        }
    };
    let result = measure_against(args, &url, wanted_id, request, auth).await;
    drop(spawned);
    let mut report = result?;
    report.spawned_server = args.spawn_server;
    report.load_average_before = load_before;
    report.load_average_after = load_average();
    Ok(report)
}

async fn measure_against(
    args: &StepArgs,
    url: &str,
    wanted_id: Option<String>,
    request: SynthesizeRequest,
    auth: Option<AsciiMetadataValue>,
) -> Result<StepReport, ClientError> {
    let control_channel = channel(url, "--server").await?;
    let mut control = SharedControlClient::new(control_channel);

    // The gain set.
    let (gain_set_id, cached) = match wanted_id {
        Some(id) => (id, None),
        None => {
            progress(
                args.quiet,
                "Synthesize (a cache hit if the store has the gain set; else about 40 s of synthesis)",
            );
            let r = control
                .synthesize(connect::request(request, auth.as_ref()))
                .await
                .map_err(|s| ClientError::from_status(&s).context("Synthesize"))?
                .into_inner();
            let g = r.gain_set.ok_or_else(|| {
                ClientError::Protocol("Synthesize: the reply has no gain set".into())
            })?;
            (g.id, Some(r.cached))
        }
    };
    let g = control
        .get_gain_set(connect::request(
            GetGainSetRequest {
                id: gain_set_id.clone(),
            },
            auth.as_ref(),
        ))
        .await
        .map_err(|s| {
            let e = ClientError::from_status(&s);
            if s.code() == tonic::Code::NotFound {
                e.context(format!(
                    "--gain-set-id {gain_set_id}: the server has no such gain set"
                ))
            } else {
                e.context(format!("GetGainSet {gain_set_id}"))
            }
        })?
        .into_inner();
    let premises = g.premises.unwrap_or_default();
    let v_x = 0.5 * (premises.speed_min_mps + premises.speed_max_mps);

    // A real reply for the echo to send.
    let mut probe_client = StepClient::Server(control.clone(), auth.clone());
    let mut probe = Lockstep::open(&mut probe_client, &gain_set_id, v_x)
        .await
        .context("Step")?;
    let (_, first) = probe.round_trip().await.context("Step")?;
    let (_, reply) = probe.round_trip().await.context("Step")?;
    probe.finish().await.context("Step")?;
    for r in [&first, &reply] {
        if !r.fault.is_empty() {
            return Err(ClientError::Protocol(format!(
                "Step: the benchmark's sample faulted on gain set {gain_set_id}: {}",
                r.fault
            )));
        }
    }
    let reply_bytes = reply.encode_to_vec();
    let request_bytes = sample(2, v_x).encoded_len() as u64;

    // The echo floor, in its own process.
    let (echo, echo_addr) = procs::spawn_echo(&hex::encode(&reply_bytes)).await?;
    let echo_url = format!("http://{echo_addr}");
    let result = async {
        let echo_clients: Vec<StepClient> =
            channels(&echo_url, "echo", args.streams, args.shared_connection)
                .await?
                .into_iter()
                .map(|c| StepClient::Echo(StepEchoClient::new(c)))
                .collect();
        let server_clients: Vec<StepClient> =
            channels(url, "--server", args.streams, args.shared_connection)
                .await?
                .into_iter()
                .map(|c| StepClient::Server(SharedControlClient::new(c), auth.clone()))
                .collect();
        let (mut echo_acc, mut server_acc) = (Accum::default(), Accum::default());
        for round in 1..=args.rounds {
            let order = if round % 2 == 1 {
                [Which::Echo, Which::Server]
            } else {
                [Which::Server, Which::Echo]
            };
            for which in order {
                let clients = match which {
                    Which::Echo => &echo_clients,
                    Which::Server => &server_clients,
                };
                let r = run_round(clients, &gain_set_id, v_x, args.warmup, args.steps)
                    .await
                    .context(format!("{} round {round}", which.name()))?;
                progress(
                    args.quiet,
                    format_args!(
                        "round {round}/{}: {:<4} {} streams x {} steps in {:.3} s",
                        args.rounds,
                        which.name(),
                        args.streams,
                        args.steps,
                        r.seconds
                    ),
                );
                match which {
                    Which::Echo => echo_acc.add(round, r),
                    Which::Server => server_acc.add(round, r),
                }
            }
        }
        Ok::<_, ClientError>((echo_acc.report()?, server_acc.report()?))
    }
    .await;
    drop(echo);
    let (echo, step) = result?;

    // GetGainSet of the stored gain set, one call at a time.
    let get_gain_set = if args.get_calls > 0 {
        let mut ns = Vec::with_capacity(args.get_calls as usize);
        let mut bytes = 0;
        for k in 0..GET_WARMUP + args.get_calls {
            let req = connect::request(
                GetGainSetRequest {
                    id: gain_set_id.clone(),
                },
                auth.as_ref(),
            );
            let t0 = Instant::now();
            let g = control
                .get_gain_set(req)
                .await
                .map_err(|s| {
                    ClientError::from_status(&s).context(format!("GetGainSet {gain_set_id}"))
                })?
                .into_inner();
            let el = t0.elapsed().as_nanos() as u64;
            if k >= GET_WARMUP {
                ns.push(el);
            }
            bytes = g.encoded_len() as u64;
        }
        let latency = percentiles(&mut ns)
            .ok_or_else(|| ClientError::Internal("no GetGainSet call measured".into()))?;
        Some(GetGainSetReport {
            calls: args.get_calls,
            warmup: GET_WARMUP,
            response_bytes: bytes,
            latency,
        })
    } else {
        None
    };

    let ratio = |a: f64, b: f64| if b > 0.0 { a / b } else { f64::NAN };
    let ratios = Ratios {
        p50: ratio(step.latency.p50_us, echo.latency.p50_us),
        p90: ratio(step.latency.p90_us, echo.latency.p90_us),
        p99: ratio(step.latency.p99_us, echo.latency.p99_us),
        steps_per_second: ratio(step.steps_per_second, echo.steps_per_second),
    };
    let targets = Targets {
        p50_ratio_max: P50_RATIO_MAX,
        p50_met: ratios.p50 <= P50_RATIO_MAX,
        steps_per_second_ratio_min: THROUGHPUT_RATIO_MIN,
        steps_per_second_streams: THROUGHPUT_STREAMS,
        steps_per_second_met: ratios.steps_per_second >= THROUGHPUT_RATIO_MIN,
        get_gain_set_p99_max_ms: GET_GAIN_SET_P99_MAX_MS,
        get_gain_set_met: get_gain_set
            .as_ref()
            .map(|g| g.latency.p99_us <= GET_GAIN_SET_P99_MAX_MS * 1e3),
    };
    Ok(StepReport {
        server: url.to_string(),
        spawned_server: false,
        gain_set_id,
        gain_set_cached: cached,
        streams: args.streams,
        steps_per_stream: args.steps,
        warmup: args.warmup,
        rounds: args.rounds,
        connections: if args.shared_connection {
            "shared"
        } else {
            "per-stream"
        }
        .to_string(),
        request_bytes,
        echo_reply_bytes: reply_bytes.len() as u64,
        load_average_before: None,
        load_average_after: None,
        echo,
        step,
        ratios,
        get_gain_set,
        targets,
    })
}

/// A connection to `url` (`flag` names it in errors).
async fn channel(url: &str, flag: &str) -> Result<Channel, ClientError> {
    let endpoint = connect::endpoint(flag, url, None, None, Duration::from_secs(10))?;
    connect::connect(&endpoint, url).await.context(flag)
}

/// `streams` channels: each its own connection, or one shared.
async fn channels(
    url: &str,
    flag: &str,
    streams: u32,
    shared: bool,
) -> Result<Vec<Channel>, ClientError> {
    if shared {
        let c = channel(url, flag).await?;
        return Ok(vec![c; streams as usize]);
    }
    let mut v = Vec::with_capacity(streams as usize);
    for _ in 0..streams {
        v.push(channel(url, flag).await?);
    }
    Ok(v)
}

fn progress(quiet: bool, msg: impl std::fmt::Display) {
    if !quiet {
        eprintln!("dsas bench: {msg}");
    }
}
