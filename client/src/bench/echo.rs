//! The floor of `dsas bench step`: a bare tonic bidirectional stream (`dsas.bench.v1.StepEcho`) that
//! answers every `StepRequest` with one pre-built `StepResponse`, its `seq` set to the request's. It
//! runs in its own process (`dsas bench echo-server`, spawned by the benchmark) so that it does not
//! share the measuring client's runtime, just as `dsas-server` does not.

use std::future::Future;
use std::net::SocketAddr;
use std::pin::Pin;
use std::task::{Context, Poll};

use dsas_proto::bench::v1::step_echo_server::{StepEcho, StepEchoServer};
use dsas_proto::v1::{StepRequest, StepResponse};
use prost::Message;
use tokio::net::TcpListener;
use tokio_stream::Stream;
use tonic::transport::server::TcpIncoming;
use tonic::transport::Server;
use tonic::{Request, Response, Status, Streaming};

use crate::error::ClientError;

/// What the echo prints on stdout once bound, followed by the address.
pub const LISTENING: &str = "dsas bench echo listening on";

/// `dsas bench echo-server` (hidden: `dsas bench step` spawns it).
#[derive(clap::Args, Debug, Clone)]
pub struct EchoServerArgs {
    /// Address to listen on; port 0 takes a free port. Prints `dsas bench echo listening on ADDR`.
    #[arg(long, default_value = "127.0.0.1:0")]
    pub listen: SocketAddr,
    /// The reply: hex of an encoded dsas.v1.StepResponse (its seq is replaced by each request's).
    /// Default: a typical reply of the law (8 memberships, no fault).
    #[arg(long, value_name = "HEX")]
    pub reply: Option<String>,
    /// Exit when stdin reaches end of file (the spawning benchmark holds it open).
    #[arg(long, hide = true)]
    pub exit_on_stdin_eof: bool,
}

/// A reply shaped like the law's for a good sample: every scalar set, 8 memberships, no fault.
pub fn typical_reply() -> StepResponse {
    StepResponse {
        seq: 1,
        assist_torque: -1.234_567,
        u: -2.345_678,
        u_sat: -2.345_678,
        saturated: false,
        mu: 0.526_315,
        theta_d: 0.123_456,
        memberships: vec![0.2, 0.1, 0.15, 0.05, 0.2, 0.1, 0.15, 0.05],
        lyapunov: 0.031_25,
        in_invariant_set: true,
        ..Default::default()
    }
}

/// Decode the `--reply` argument.
pub fn parse_reply(hex: &str) -> Result<StepResponse, ClientError> {
    let bytes = hex::decode(hex.trim()).map_err(|e| ClientError::usage(format!("--reply: {e}")))?;
    StepResponse::decode(bytes.as_slice()).map_err(|e| {
        ClientError::usage(format!("--reply: not an encoded dsas.v1.StepResponse: {e}"))
    })
}

struct Echo {
    reply: StepResponse,
}

#[tonic::async_trait]
impl StepEcho for Echo {
    type StepStream = EchoStream;

    async fn step(
        &self,
        request: Request<Streaming<StepRequest>>,
    ) -> Result<Response<EchoStream>, Status> {
        Ok(Response::new(EchoStream {
            inbound: request.into_inner(),
            reply: self.reply.clone(),
        }))
    }
}

/// The response stream of one echo call: each request in, the reply with its seq out.
#[derive(Debug)]
pub struct EchoStream {
    inbound: Streaming<StepRequest>,
    reply: StepResponse,
}

impl Stream for EchoStream {
    type Item = Result<StepResponse, Status>;

    fn poll_next(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Self::Item>> {
        let this = self.get_mut();
        Pin::new(&mut this.inbound).poll_next(cx).map(|next| {
            next.map(|req| {
                req.map(|req| StepResponse {
                    seq: req.seq,
                    ..this.reply.clone()
                })
            })
        })
    }
}

/// Serve the echo on `listener` until `shutdown` resolves, with the transport settings of
/// `dsas-server` (TCP_NODELAY, 1024 concurrent streams per connection).
pub async fn serve_echo(
    listener: TcpListener,
    reply: StepResponse,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ClientError> {
    let incoming = TcpIncoming::from(listener).with_nodelay(Some(true));
    Server::builder()
        .max_concurrent_streams(1024)
        .add_service(StepEchoServer::new(Echo { reply }))
        .serve_with_incoming_shutdown(incoming, shutdown)
        .await
        .map_err(|e| ClientError::Internal(format!("echo server: {e}")))
}

/// `dsas bench echo-server`.
pub async fn run(args: EchoServerArgs) -> Result<(), ClientError> {
    use std::io::Write;
    let reply = match &args.reply {
        Some(hex) => parse_reply(hex)?,
        None => typical_reply(),
    };
    let listener = TcpListener::bind(args.listen)
        .await
        .map_err(|e| ClientError::usage(format!("--listen {}: cannot bind: {e}", args.listen)))?;
    let addr = listener
        .local_addr()
        .map_err(|e| ClientError::Internal(format!("--listen {}: {e}", args.listen)))?;
    {
        let mut out = std::io::stdout().lock();
        writeln!(out, "{LISTENING} {addr}")
            .and_then(|()| out.flush())
            .map_err(|e| ClientError::Internal(format!("stdout: {e}")))?;
    }
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    if args.exit_on_stdin_eof {
        // A plain thread: a blocking read must not keep the runtime from shutting down.
        std::thread::spawn(move || {
            let _ = std::io::copy(&mut std::io::stdin().lock(), &mut std::io::sink());
            let _ = stop_tx.send(());
        });
    } else {
        drop(stop_tx);
    }
    serve_echo(listener, reply, async move {
        let stdin_closed = async {
            if stop_rx.await.is_err() {
                std::future::pending::<()>().await;
            }
        };
        tokio::select! {
            _ = stdin_closed => {}
            _ = tokio::signal::ctrl_c() => {}
        }
    })
    .await
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reply_round_trip_and_errors() {
        let hex = hex::encode(typical_reply().encode_to_vec());
        assert_eq!(parse_reply(&hex).unwrap(), typical_reply());
        assert_eq!(parse_reply(&hex.to_uppercase()).unwrap(), typical_reply());
        let err = |h: &str| parse_reply(h).unwrap_err().to_string();
        assert!(err("abc").contains("Odd number"));
        assert!(err("zz").starts_with("--reply: "));
        // 0x0a announces a length-delimited field 1, but seq (field 1) is a varint.
        assert!(err("0a05").contains("StepResponse"));
    }
}
