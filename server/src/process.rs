//! The `dsas-server` process as others start it: where its executable is ([`find_binary`]) and the
//! lines it prints on stdout once bound ([`Announcement`]). The test kit (`dsas-testkit`) and
//! `dsas bench step --spawn-server` start it through these; `tests/grpcurl/e2e.sh` reads the same line.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use crate::ServerError;

/// The line on stdout once the gRPC listener is bound: `dsas-server listening on ADDR`.
pub const LISTENING_PREFIX: &str = "dsas-server listening on";

/// The line after it when metrics are on: `dsas-server metrics on http://ADDR/metrics`.
pub const METRICS_PREFIX: &str = "dsas-server metrics on";

/// Environment variable naming the executable; it wins over the search of [`find_binary`].
pub const BINARY_ENV: &str = "DSAS_SERVER_BIN";

/// A line `dsas-server` prints on stdout once bound.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Announcement {
    /// `dsas-server listening on ADDR`: the gRPC address.
    Listening(SocketAddr),
    /// `dsas-server metrics on http://ADDR/metrics`: the Prometheus endpoint.
    Metrics(SocketAddr),
}

impl Announcement {
    /// The line, without its newline.
    pub fn line(&self) -> String {
        match self {
            Announcement::Listening(a) => format!("{LISTENING_PREFIX} {a}"),
            Announcement::Metrics(a) => format!("{METRICS_PREFIX} http://{a}/metrics"),
        }
    }

    /// The announcement `line` makes, if it is one.
    pub fn parse(line: &str) -> Option<Self> {
        if let Some(a) = line.strip_prefix(LISTENING_PREFIX) {
            return a.trim().parse().ok().map(Announcement::Listening);
        }
        let m = line.strip_prefix(METRICS_PREFIX)?.trim();
        let m = m.strip_prefix("http://")?.trim_end_matches("/metrics");
        m.parse().ok().map(Announcement::Metrics)
    }
}

/// The `dsas-server` executable: `$DSAS_SERVER_BIN` if set, else the one next to the running executable
/// or in its parent directory (cargo puts binaries in `target/PROFILE/` and test executables one level
/// lower, in `target/PROFILE/deps/`).
pub fn find_binary() -> Result<PathBuf, ServerError> {
    if let Some(p) = std::env::var_os(BINARY_ENV) {
        let p = PathBuf::from(p);
        return if p.is_file() {
            Ok(p)
        } else {
            Err(ServerError::Binary(format!(
                "{BINARY_ENV}={} is not a file",
                p.display()
            )))
        };
    }
    let exe = std::env::current_exe()
        .map_err(|e| ServerError::Binary(format!("cannot find the running executable: {e}")))?;
    let name = format!("dsas-server{}", std::env::consts::EXE_SUFFIX);
    let dir = exe.parent().unwrap_or(Path::new("."));
    [Some(dir.join(&name)), dir.parent().map(|d| d.join(&name))]
        .into_iter()
        .flatten()
        .find(|p| p.is_file())
        .ok_or_else(|| {
            ServerError::Binary(format!(
                "no {name} next to {} or in its parent directory (build it: cargo build -p \
                 dsas-server, with --release for a release build; or set {BINARY_ENV})",
                exe.display()
            ))
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn announcements_parse_back_and_other_lines_are_none() {
        let a: SocketAddr = "127.0.0.1:4242".parse().unwrap();
        for x in [Announcement::Listening(a), Announcement::Metrics(a)] {
            assert_eq!(Announcement::parse(&x.line()), Some(x));
        }
        assert_eq!(
            Announcement::Listening(a).line(),
            "dsas-server listening on 127.0.0.1:4242"
        );
        assert_eq!(
            Announcement::Metrics(a).line(),
            "dsas-server metrics on http://127.0.0.1:4242/metrics"
        );
        assert_eq!(
            Announcement::parse("dsas-server listening on nowhere"),
            None
        );
        assert_eq!(Announcement::parse("something else"), None);
    }
}
