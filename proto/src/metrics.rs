//! The reading side of the server's other interface, its Prometheus text at `/metrics`: one plain
//! HTTP GET and the value of an unlabelled sample. `dsas fleet --metrics` and the test kit read it here.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::Duration;

/// Why the metrics could not be read.
#[derive(Debug, thiserror::Error)]
pub enum MetricsError {
    /// The URL is not `http://HOST:PORT[/PATH]`.
    #[error("{0:?}: expected http://HOST:PORT/metrics")]
    Url(String),
    /// Connecting, sending or reading failed.
    #[error("{url}: {source}")]
    Io {
        /// The endpoint.
        url: String,
        /// What failed.
        source: std::io::Error,
    },
    /// The endpoint answered, but not `200`.
    #[error("{url}: {status}")]
    Status {
        /// The endpoint.
        url: String,
        /// Its status line.
        status: String,
    },
    /// The text has no unlabelled sample of that name.
    #[error("{url}: no metric {name}")]
    Missing {
        /// The endpoint.
        url: String,
        /// The metric asked for.
        name: String,
    },
}

/// The body of `GET url` (`http://HOST:PORT`, path `/metrics` unless the URL has one), each socket
/// operation bounded by `timeout`.
pub fn scrape(url: &str, timeout: Duration) -> Result<String, MetricsError> {
    let rest = url
        .strip_prefix("http://")
        .ok_or_else(|| MetricsError::Url(url.to_string()))?;
    let (host, path) = match rest.find('/') {
        Some(k) => (&rest[..k], &rest[k..]),
        None => (rest, "/metrics"),
    };
    let io = |source| MetricsError::Io {
        url: url.to_string(),
        source,
    };
    let mut s = TcpStream::connect(host).map_err(io)?;
    s.set_read_timeout(Some(timeout)).map_err(io)?;
    s.set_write_timeout(Some(timeout)).map_err(io)?;
    let request = format!("GET {path} HTTP/1.0\r\nHost: {host}\r\nConnection: close\r\n\r\n");
    s.write_all(request.as_bytes()).map_err(io)?;
    let mut response = String::new();
    s.read_to_string(&mut response).map_err(io)?;
    let (head, body) = response.split_once("\r\n\r\n").unwrap_or((&response, ""));
    let status = head.lines().next().unwrap_or("");
    if status.split_whitespace().nth(1) != Some("200") {
        return Err(MetricsError::Status {
            url: url.to_string(),
            status: status.to_string(),
        });
    }
    Ok(body.to_string())
}

/// The value of the unlabelled sample `name` (a counter's `..._total`, a gauge) in Prometheus text.
pub fn sample(text: &str, name: &str) -> Option<f64> {
    text.lines().filter(|l| !l.starts_with('#')).find_map(|l| {
        let mut it = l.split_whitespace();
        (it.next() == Some(name)).then(|| it.next()?.parse().ok())?
    })
}

/// [`scrape`] `url` (5 s per socket operation) and return [`sample`] `name` of it.
pub fn fetch(url: &str, name: &str) -> Result<f64, MetricsError> {
    let text = scrape(url, Duration::from_secs(5))?;
    sample(&text, name).ok_or_else(|| MetricsError::Missing {
        url: url.to_string(),
        name: name.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_are_found_by_exact_name_outside_comments() {
        let text = "# HELP dsas_syntheses Syntheses run.\n# TYPE dsas_syntheses counter\n\
                    dsas_syntheses_total 3\ndsas_syntheses_total_extra 9\n\
                    dsas_step_latency_seconds_count 2\ndsas_active_streams 0\n# EOF\n";
        assert_eq!(sample(text, "dsas_syntheses_total"), Some(3.0));
        assert_eq!(sample(text, "dsas_step_latency_seconds_count"), Some(2.0));
        assert_eq!(sample(text, "dsas_active_streams"), Some(0.0));
        assert_eq!(sample(text, "dsas_syntheses"), None);
        assert_eq!(sample("x notanumber\n", "x"), None);
    }

    #[test]
    fn a_served_page_is_read_and_a_bad_url_or_status_is_an_error() {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = l.local_addr().unwrap();
        let serve = |status: &'static str| {
            let (mut c, _) = l.accept().unwrap();
            // The whole request, so that closing does not reset the connection.
            let mut req = Vec::new();
            let mut buf = [0u8; 256];
            while !req.ends_with(b"\r\n\r\n") {
                let n = c.read(&mut buf).unwrap();
                assert!(n > 0, "request ended early");
                req.extend_from_slice(&buf[..n]);
            }
            assert!(req.starts_with(b"GET /metrics HTTP/1.0\r\n"));
            write!(
                c,
                "HTTP/1.0 {status}\r\nContent-Type: text/plain\r\n\r\nup 1\n"
            )
            .unwrap();
        };
        std::thread::scope(|s| {
            s.spawn(|| serve("200 OK"));
            assert_eq!(fetch(&format!("http://{addr}/metrics"), "up").unwrap(), 1.0);
        });
        std::thread::scope(|s| {
            s.spawn(|| serve("404 Not Found"));
            let e = fetch(&format!("http://{addr}"), "up").unwrap_err();
            assert!(matches!(e, MetricsError::Status { .. }), "{e}");
        });
        assert!(matches!(
            fetch(&format!("https://{addr}"), "up"),
            Err(MetricsError::Url(_))
        ));
    }
}
