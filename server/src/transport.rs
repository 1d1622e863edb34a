//! The server's edge: a bounded accept loop (`--max-connections`, a handshake deadline for
//! connections that never speak) and the one rewrite of a status tonic builds itself (an oversized
//! request, see [`crate::error::is_oversized_message`]).

use std::future::Future;
use std::io;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;

use futures::Stream;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{OwnedSemaphorePermit, Semaphore};
use tokio::time::Sleep;
use tonic::codegen::http;
use tonic::server::NamedService;
use tonic::transport::server::{Connected, TcpConnectInfo};

use crate::error::is_oversized_message;
use crate::metrics::Metrics;

/// A TCP connection holding one of the `--max-connections` slots until it is dropped. Until its
/// first byte arrives it has a deadline: a peer that connects and says nothing is dropped.
pub struct LimitedConn {
    io: TcpStream,
    first_byte_deadline: Option<Pin<Box<Sleep>>>,
    _slot: OwnedSemaphorePermit,
    _gauge: ConnGauge,
}

impl std::fmt::Debug for LimitedConn {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LimitedConn")
            .field("peer", &self.io.peer_addr().ok())
            .finish_non_exhaustive()
    }
}

/// Keeps the open-connections gauge.
struct ConnGauge(Arc<Metrics>);

impl Drop for ConnGauge {
    fn drop(&mut self) {
        self.0.connections.dec();
    }
}

impl AsyncRead for LimitedConn {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        let before = buf.filled().len();
        match Pin::new(&mut this.io).poll_read(cx, buf) {
            Poll::Ready(r) => {
                if buf.filled().len() > before {
                    this.first_byte_deadline = None;
                }
                Poll::Ready(r)
            }
            Poll::Pending => {
                let expired = this
                    .first_byte_deadline
                    .as_mut()
                    .is_some_and(|d| d.as_mut().poll(cx).is_ready());
                if expired {
                    Poll::Ready(Err(io::Error::new(
                        io::ErrorKind::TimedOut,
                        "no bytes from the peer within the handshake timeout",
                    )))
                } else {
                    Poll::Pending
                }
            }
        }
    }
}

impl AsyncWrite for LimitedConn {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.get_mut().io).poll_write(cx, buf)
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().io).poll_flush(cx)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().io).poll_shutdown(cx)
    }

    fn poll_write_vectored(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.get_mut().io).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.io.is_write_vectored()
    }
}

impl Connected for LimitedConn {
    type ConnectInfo = TcpConnectInfo;

    fn connect_info(&self) -> TcpConnectInfo {
        self.io.connect_info()
    }
}

/// Connections accepted from `listener`, at most `max` open at once: the next `accept` waits for a
/// slot, so further peers wait in the kernel's listen backlog and hold no file descriptor here.
pub fn limited_incoming(
    listener: TcpListener,
    max: usize,
    handshake_timeout: Option<Duration>,
    metrics: Arc<Metrics>,
) -> impl Stream<Item = io::Result<LimitedConn>> {
    let slots = Arc::new(Semaphore::new(max.clamp(1, Semaphore::MAX_PERMITS)));
    futures::stream::unfold(
        (listener, slots, metrics),
        move |(listener, slots, metrics)| async move {
            let slot = slots.clone().acquire_owned().await.ok()?;
            let conn = match listener.accept().await {
                Ok((io, _)) => {
                    let _ = io.set_nodelay(true);
                    metrics.connections.inc();
                    Ok(LimitedConn {
                        io,
                        first_byte_deadline: handshake_timeout
                            .map(|d| Box::pin(tokio::time::sleep(d))),
                        _slot: slot,
                        _gauge: ConnGauge(metrics.clone()),
                    })
                }
                Err(e) => {
                    // Out of file descriptors and the like: do not spin.
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    Err(e)
                }
            };
            Some((conn, (listener, slots, metrics)))
        },
    )
}

/// A gRPC service whose trailers-only answers tonic built for an oversized request message
/// (`OUT_OF_RANGE`) are rewritten to `RESOURCE_EXHAUSTED`, the code gRPC specifies for a message
/// over the receive limit. Step streams rewrite the same status where they read it
/// ([`crate::step`]); everything else passes unchanged.
#[derive(Debug, Clone)]
pub struct OversizeIsExhausted<S>(pub S);

impl<S: NamedService> NamedService for OversizeIsExhausted<S> {
    const NAME: &'static str = S::NAME;
}

type BoxFuture<T> = Pin<Box<dyn Future<Output = T> + Send>>;

impl<S, B, R> tonic::codegen::Service<http::Request<B>> for OversizeIsExhausted<S>
where
    S: tonic::codegen::Service<http::Request<B>, Response = http::Response<R>>,
    S::Future: Send + 'static,
{
    type Response = http::Response<R>;
    type Error = S::Error;
    type Future = BoxFuture<Result<http::Response<R>, S::Error>>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), S::Error>> {
        self.0.poll_ready(cx)
    }

    fn call(&mut self, req: http::Request<B>) -> Self::Future {
        let fut = self.0.call(req);
        Box::pin(async move {
            let mut resp = fut.await?;
            let h = resp.headers_mut();
            let oversized = h.get("grpc-status").is_some_and(|v| v == "11")
                && h.get("grpc-message")
                    .and_then(|m| m.to_str().ok())
                    .is_some_and(|m| is_oversized_message(&percent_decode(m)));
            if oversized {
                h.insert("grpc-status", http::HeaderValue::from_static("8"));
            }
            Ok(resp)
        })
    }
}

/// The `grpc-message` header's percent-encoding undone (what is not valid stays as it is).
fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = |c: u8| (c as char).to_digit(16);
        if b[i] == b'%' && i + 2 < b.len() {
            if let (Some(h), Some(l)) = (hex(b[i + 1]), hex(b[i + 2])) {
                out.push((h * 16 + l) as u8);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percent_decoding_of_grpc_message() {
        assert_eq!(
            percent_decode("Error,%20decoded%20message%20length%20too%20large"),
            "Error, decoded message length too large"
        );
        assert_eq!(percent_decode("100%"), "100%");
        assert_eq!(percent_decode("%2"), "%2");
        assert_eq!(percent_decode("%zz"), "%zz");
    }
}
