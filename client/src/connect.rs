//! Reaching a dsas server, for the simulator's controller ([`crate::remote`]) and the benchmark: the
//! endpoint of a URL (plaintext, or TLS with a CA), the bearer token, requests that carry it, and the
//! text of a transport error with its sources.

use std::path::Path;
use std::time::Duration;

use tonic::metadata::AsciiMetadataValue;
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint};
use tonic::Request;

use crate::error::ClientError;

/// The endpoint of `url` (`http://HOST:PORT`, or `https://HOST:PORT` with the CA certificate `tls_ca`
/// and optionally the server name `tls_domain`); `flag` names the URL's option in errors.
pub fn endpoint(
    flag: &str,
    url: &str,
    tls_ca: Option<&Path>,
    tls_domain: Option<&str>,
    connect_timeout: Duration,
) -> Result<Endpoint, ClientError> {
    if !(url.starts_with("http://") || url.starts_with("https://")) {
        return Err(ClientError::usage(format!(
            "{flag} {url:?}: expected http://HOST:PORT or https://HOST:PORT"
        )));
    }
    let mut endpoint = Endpoint::from_shared(url.to_string())
        .map_err(|e| ClientError::usage(format!("{flag} {url:?}: {e}")))?
        .connect_timeout(connect_timeout)
        .tcp_nodelay(true);
    if url.starts_with("https://") {
        let Some(ca) = tls_ca else {
            return Err(ClientError::usage(format!(
                "{flag} https://...: give the server's CA certificate with --tls-ca"
            )));
        };
        let pem =
            std::fs::read(ca).map_err(|e| ClientError::io("read", ca, e).context("--tls-ca"))?;
        let mut tls = ClientTlsConfig::new().ca_certificate(Certificate::from_pem(pem));
        if let Some(d) = tls_domain {
            tls = tls.domain_name(d.to_string());
        }
        endpoint = endpoint
            .tls_config(tls)
            .map_err(|e| ClientError::usage(format!("TLS: {}", error_chain(&e))))?;
    }
    Ok(endpoint)
}

/// The `authorization: Bearer TOKEN` value of `token`.
pub fn bearer(token: Option<&str>) -> Result<Option<AsciiMetadataValue>, ClientError> {
    token
        .map(|t| {
            format!("Bearer {t}")
                .parse()
                .map_err(|_| ClientError::usage("--auth-token: not a valid header value (ASCII)"))
        })
        .transpose()
}

/// `msg` as a request, with `auth` when there is one.
pub fn request<T>(msg: T, auth: Option<&AsciiMetadataValue>) -> Request<T> {
    let mut r = Request::new(msg);
    if let Some(a) = auth {
        r.metadata_mut().insert("authorization", a.clone());
    }
    r
}

/// `req` with the routing key `key` ([`dsas_proto::ROUTING_KEY_HEADER`]), so that a proxy in front of
/// several replicas sends every call of one gain set to one replica.
pub fn with_routing_key<T>(mut req: Request<T>, key: &dsas_control::GainSetId) -> Request<T> {
    let v = AsciiMetadataValue::try_from(key.to_hex()).expect("hex digits are ASCII");
    req.metadata_mut().insert(dsas_proto::ROUTING_KEY_HEADER, v);
    req
}

/// A connection to `endpoint` (`url`, for errors), within the endpoint's connect timeout.
pub async fn connect(endpoint: &Endpoint, url: &str) -> Result<Channel, ClientError> {
    endpoint
        .connect()
        .await
        .map_err(|e| ClientError::Unreachable {
            url: url.to_string(),
            reason: error_chain(&e),
        })
}

/// An error and its sources, `a: b: c` (a tonic transport error alone says only "transport error"); a
/// source whose text its parent already ends with is left out.
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cur = e.source();
    while let Some(c) = cur {
        let t = c.to_string();
        if !s.ends_with(&t) {
            s.push_str(": ");
            s.push_str(&t);
        }
        cur = c.source();
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_and_tokens_are_checked_by_name() {
        let t = Duration::from_secs(1);
        let e = endpoint("--server", "127.0.0.1:1", None, None, t).unwrap_err();
        assert!(e.to_string().contains("expected http://"), "{e}");
        let e = endpoint("--server", "https://127.0.0.1:1", None, None, t).unwrap_err();
        assert!(e.to_string().contains("--tls-ca"), "{e}");
        let e = endpoint(
            "--server",
            "https://127.0.0.1:1",
            Some(Path::new("/nonexistent/ca.pem")),
            None,
            t,
        )
        .unwrap_err();
        assert!(e.to_string().starts_with("--tls-ca: cannot read"), "{e}");
        assert!(endpoint("--server", "http://127.0.0.1:1", None, None, t).is_ok());
        assert!(bearer(Some("s3cret")).unwrap().is_some());
        assert!(bearer(None).unwrap().is_none());
        assert!(bearer(Some("caf\u{e9}")).is_err());
        let r = request((), bearer(Some("x")).unwrap().as_ref());
        assert_eq!(r.metadata().get("authorization").unwrap(), "Bearer x");
        let key = dsas_control::GainSetId::derive("t", b"k");
        let r = with_routing_key(r, &key);
        assert_eq!(
            r.metadata().get("dsas-routing-key").unwrap(),
            key.to_hex().as_str()
        );
    }
}
