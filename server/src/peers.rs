//! Peer fill: a replica that does not hold a gain set asks the other replicas for it before it
//! synthesises (deploy/README.md, "Peer fill").
//!
//! The peers are `--peers` URLs (`http://HOST:PORT`); a host name stands for every address it resolves
//! to (a Kubernetes headless Service), resolved again on each fill, and `--peer-self` is skipped. All are
//! asked at once with `GetGainSet(id)`, the same bearer token as this server requires, and
//! `dsas-peer-fetch: 1` (a peer answers that from its own store only: no loops); each within
//! `--peer-timeout-ms`. The first answer that passes [`check_answer`] wins; any other answer is ignored,
//! logged and counted.
//!
//! Copies: a key lives on one replica, so when that replica dies no live peer would hold its gain sets
//! and the key's new owner would have to synthesise them again. So after a synthesis the replica asks
//! `--peer-copies` peers (default 1; chosen per id by rendezvous hashing over the peers' addresses) for
//! the new gain set with a plain `GetGainSet`: each misses, fills it from its peers as above (checked
//! from the certificate) and keeps it. Every gain set is then held by `1 + copies` replicas; the new
//! owner of a dead replica's key finds it in its store or fills it from the copy.
//!
//! Rated: every fill asks every peer, so a stream of misses of distinct ids (ids nobody has) would be
//! multiplied by the number of peers. At most `--peer-fills` fills run at once ([`Peers::fill_slot`]); a
//! further one waits for one of them up to [`FILL_WAIT_FACTOR`] peer timeouts and is otherwise shed
//! without asking anyone (`Core::fill`: UNAVAILABLE to its callers, counted). Concurrent misses of one id
//! share one fill.

use std::collections::HashMap;
use std::hash::{Hash, Hasher};
use std::net::SocketAddr;
use std::sync::Mutex;
use std::time::Duration;

use dsas_control::validate::validate;
use dsas_control::verify::verify_gain_set;
use dsas_control::{GainSet, ALGORITHM_VERSION};
use dsas_gain_store::GainSetId;
use dsas_proto::v1 as pb;
use dsas_proto::v1::shared_control_client::SharedControlClient;
use dsas_proto::{gain_set_id, PEER_FETCH_HEADER};
use futures::stream::{FuturesUnordered, StreamExt};
use tokio::sync::{Semaphore, SemaphorePermit};
use tonic::codegen::http::Uri;
use tonic::metadata::AsciiMetadataValue;
use tonic::transport::{Channel, Endpoint};
use tonic::Code;
use tracing::{debug, info, warn};

use crate::metrics::Metrics;

/// A `--peers` entry: a host (name or address) and port.
#[derive(Clone, Debug, PartialEq, Eq)]
struct Target {
    host: String,
    port: u16,
}

impl Target {
    /// `http://HOST:PORT` (or, for `--peer-self`, also `HOST:PORT`).
    fn parse(flag: &str, s: &str, scheme_optional: bool) -> Result<Self, String> {
        let s = s.trim();
        let with_scheme = if scheme_optional && !s.contains("://") {
            format!("http://{s}")
        } else {
            s.to_string()
        };
        let uri: Uri = with_scheme
            .parse()
            .map_err(|e| format!("{flag} {s:?}: {e}"))?;
        if uri.scheme_str() != Some("http") {
            return Err(format!(
                "{flag} {s:?}: expected http://HOST:PORT (peers are called in plaintext)"
            ));
        }
        let host = uri.host().ok_or_else(|| format!("{flag} {s:?}: no host"))?;
        let port = uri
            .port_u16()
            .ok_or_else(|| format!("{flag} {s:?}: no port"))?;
        Ok(Self {
            host: host.trim_start_matches('[').trim_end_matches(']').into(),
            port,
        })
    }

    /// The addresses the name stands for now, looked up within `within` (a slow resolver must not hold
    /// a Step resolution longer than a peer's answer may take).
    async fn resolve(&self, within: Duration) -> Vec<SocketAddr> {
        let lookup = tokio::net::lookup_host((self.host.as_str(), self.port));
        match tokio::time::timeout(within, lookup).await {
            Ok(Ok(a)) => a.collect(),
            Ok(Err(e)) => {
                debug!(peer = %self.host, error = %e, "peer does not resolve");
                Vec::new()
            }
            Err(_) => {
                debug!(peer = %self.host, ?within, "peer name lookup timed out");
                Vec::new()
            }
        }
    }
}

/// Why a peer's answer was not used.
fn reason(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// The gain set `g` that a peer answered for `id`, if it is that gain set: its id is `id`, `id` is the
/// content address of the problem it carries ([`gain_set_id`]), the problem is valid, it is of this
/// build's algorithm, and it passes [`verify_gain_set`] (its certificate and the gains it serves through
/// the verification the synthesis runs before storing). Returns what is to be stored and served.
pub fn check_answer(id: GainSetId, g: &pb::GainSet) -> Result<pb::GainSet, String> {
    if g.id != id.to_hex() {
        return Err(format!("answered gain set {:?}", g.id));
    }
    let cg = GainSet::try_from(g).map_err(reason)?;
    let derived = gain_set_id(&cg.problem);
    if derived != id {
        return Err(format!(
            "its problem's id is {}, not the id it claims",
            derived.to_hex()
        ));
    }
    validate(&cg.problem).map_err(reason)?;
    if cg.algorithm_version != ALGORITHM_VERSION {
        return Err(format!(
            "algorithm_version {:?} is not this build's {ALGORITHM_VERSION:?}",
            cg.algorithm_version
        ));
    }
    let v = verify_gain_set(&cg).map_err(reason)?;
    if !v.passed {
        return Err(format!(
            "certificate failed verification: {}",
            v.failures.join("; ")
        ));
    }
    let mut out = pb::GainSet::from(&cg);
    out.id = id.to_hex();
    Ok(out)
}

/// The peers of this replica and the connections to them.
pub struct Peers {
    targets: Vec<Target>,
    own: Option<Target>,
    timeout: Duration,
    copies: usize,
    auth: Option<AsciiMetadataValue>,
    channels: Mutex<HashMap<SocketAddr, Channel>>,
    /// One permit per fill that may run at once (`--peer-fills`).
    fill_slots: Semaphore,
}

/// How long a fill waits for one of the `--peer-fills` slots, in peer timeouts, before it is shed. A fill
/// that finds its gain set ends with the first verified answer (milliseconds); one that finds nothing
/// within the peer name's resolution and the asks, up to two peer timeouts. Two keep a shed Step
/// resolution within the client's time to open a stream (connect plus step timeout, 3 s by default).
pub const FILL_WAIT_FACTOR: u32 = 2;

impl std::fmt::Debug for Peers {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Peers")
            .field("targets", &self.targets)
            .field("own", &self.own)
            .field("timeout", &self.timeout)
            .field("copies", &self.copies)
            .field("fill_slots_free", &self.fill_slots.available_permits())
            .finish_non_exhaustive()
    }
}

/// What one peer said.
enum Reply {
    Found(Box<pb::GainSet>),
    Missing,
    Failed(String),
}

impl Peers {
    /// The peers `urls` (none: `Ok(None)`, no peer fill), skipping `own`; each asked within `timeout`
    /// with the bearer token `auth_token`; `copies` of each synthesis made on as many peers; at most
    /// `fills` fills at once (`--peer-fills`; at least 1).
    pub fn new(
        urls: &[String],
        own: Option<&str>,
        timeout: Duration,
        copies: usize,
        fills: usize,
        auth_token: Option<&str>,
    ) -> Result<Option<Self>, String> {
        let targets = urls
            .iter()
            .filter(|u| !u.trim().is_empty())
            .map(|u| Target::parse("--peers", u, false))
            .collect::<Result<Vec<_>, _>>()?;
        if targets.is_empty() {
            return Ok(None);
        }
        let own = own
            .filter(|s| !s.trim().is_empty())
            .map(|s| Target::parse("--peer-self", s, true))
            .transpose()?;
        let auth = auth_token
            .map(|t| {
                format!("Bearer {t}")
                    .parse()
                    .map_err(|_| "--auth-token: not a valid header value".to_string())
            })
            .transpose()?;
        Ok(Some(Self {
            targets,
            own,
            timeout,
            copies,
            auth,
            channels: Mutex::new(HashMap::new()),
            fill_slots: Semaphore::new(fills.max(1)),
        }))
    }

    /// Every address of every peer, resolved now (all names at once, each within the peer timeout),
    /// without this replica's own.
    async fn addresses(&self) -> Vec<SocketAddr> {
        let within = self.timeout;
        let own = async {
            match &self.own {
                Some(t) => t.resolve(within).await,
                None => Vec::new(),
            }
        };
        let peers = futures::future::join_all(
            self.targets
                .iter()
                .filter(|t| self.own.as_ref() != Some(*t))
                .map(|t| t.resolve(within)),
        );
        let (own, peers) = futures::join!(own, peers);
        let mut out: Vec<SocketAddr> = Vec::new();
        for a in peers.into_iter().flatten() {
            if !own.contains(&a) && !out.contains(&a) {
                out.push(a);
            }
        }
        out
    }

    fn channel(&self, addr: SocketAddr) -> Result<Channel, String> {
        let mut m = self.channels.lock().map_err(|_| "peer table poisoned")?;
        if let Some(c) = m.get(&addr) {
            return Ok(c.clone());
        }
        let c = Endpoint::from_shared(format!("http://{addr}"))
            .map_err(reason)?
            .connect_timeout(self.timeout)
            .tcp_nodelay(true)
            .connect_lazy();
        m.insert(addr, c.clone());
        Ok(c)
    }

    /// `GetGainSet(id)` on `addr` within `timeout`: a peer's fetch (`dsas-peer-fetch: 1`, its store only)
    /// or, for a copy, a plain one (the peer fills it).
    async fn ask(&self, addr: SocketAddr, id: GainSetId, fetch: bool, timeout: Duration) -> Reply {
        let channel = match self.channel(addr) {
            Ok(c) => c,
            Err(e) => return Reply::Failed(e),
        };
        let mut req = tonic::Request::new(pb::GetGainSetRequest { id: id.to_hex() });
        req.set_timeout(timeout);
        if fetch {
            req.metadata_mut()
                .insert(PEER_FETCH_HEADER, AsciiMetadataValue::from_static("1"));
        }
        if let Some(a) = &self.auth {
            req.metadata_mut().insert("authorization", a.clone());
        }
        let mut client = SharedControlClient::new(channel);
        match tokio::time::timeout(timeout, client.get_gain_set(req)).await {
            Err(_) => Reply::Failed(format!("no answer within {timeout:?}")),
            Ok(Ok(r)) => Reply::Found(Box::new(r.into_inner())),
            Ok(Err(s)) if s.code() == Code::NotFound => Reply::Missing,
            Ok(Err(s)) => Reply::Failed(format!("{:?}: {}", s.code(), s.message())),
        }
    }

    /// One of the `--peer-fills` slots, held for one fill, waited for at most [`FILL_WAIT_FACTOR`] peer
    /// timeouts; `None`: every slot stayed busy (the fill is shed).
    pub async fn fill_slot(&self) -> Option<SemaphorePermit<'_>> {
        let wait = self.timeout.saturating_mul(FILL_WAIT_FACTOR);
        tokio::time::timeout(wait, self.fill_slots.acquire())
            .await
            .ok()?
            .ok()
    }

    /// Gain set `id` from the first peer whose answer passes [`check_answer`], with that peer's address;
    /// `None` when no peer has it (or none could be asked). The caller holds a [`Peers::fill_slot`].
    pub async fn fetch(
        &self,
        id: GainSetId,
        metrics: &Metrics,
    ) -> Option<(pb::GainSet, SocketAddr)> {
        let addrs = self.addresses().await;
        let mut replies: FuturesUnordered<_> = addrs
            .iter()
            .map(|&a| async move { (a, self.ask(a, id, true, self.timeout).await) })
            .collect();
        while let Some((addr, reply)) = replies.next().await {
            match reply {
                Reply::Missing => debug!(peer = %addr, gain_set_id = %id, "peer does not have it"),
                Reply::Failed(e) => {
                    info!(peer = %addr, gain_set_id = %id, error = %e, "peer could not be asked")
                }
                Reply::Found(g) => {
                    let checked = tokio::task::spawn_blocking(move || check_answer(id, &g))
                        .await
                        .unwrap_or_else(|e| Err(format!("check failed: {e}")));
                    match checked {
                        Ok(g) => return Some((g, addr)),
                        Err(why) => {
                            metrics.peer_fill_rejected.inc();
                            warn!(peer = %addr, gain_set_id = %id, reason = %why, "peer's answer rejected");
                        }
                    }
                }
            }
        }
        None
    }

    /// Ask `--peer-copies` peers (the highest-ranked for `id`) to fill the new gain set `id`; returns how
    /// many now hold it. Each has `COPY_TIMEOUT_FACTOR` peer timeouts (its own fill asks its peers).
    pub async fn copy(&self, id: GainSetId) -> usize {
        if self.copies == 0 {
            return 0;
        }
        let mut addrs = self.addresses().await;
        addrs.sort_by_key(|a| std::cmp::Reverse(rank(id, a)));
        addrs.truncate(self.copies);
        let timeout = self.timeout.saturating_mul(COPY_TIMEOUT_FACTOR);
        let replies = futures::future::join_all(
            addrs
                .iter()
                .map(|&a| async move { (a, self.ask(a, id, false, timeout).await) }),
        )
        .await;
        let mut held = 0;
        for (addr, reply) in replies {
            match reply {
                Reply::Found(g) if g.id == id.to_hex() => {
                    held += 1;
                    info!(peer = %addr, gain_set_id = %id, "copy held by peer");
                }
                Reply::Found(g) => {
                    warn!(peer = %addr, gain_set_id = %id, answered = %g.id, "copy: peer answered another gain set")
                }
                Reply::Missing => {
                    warn!(peer = %addr, gain_set_id = %id, "copy: peer could not fill it")
                }
                Reply::Failed(e) => {
                    warn!(peer = %addr, gain_set_id = %id, error = %e, "copy failed")
                }
            }
        }
        held
    }
}

/// A copy's time, in peer timeouts: the peer's wait for one of its fill slots, its own fill (its peers,
/// within one timeout each), its check and its store.
pub const COPY_TIMEOUT_FACTOR: u32 = FILL_WAIT_FACTOR + 6;

/// The rendezvous-hash rank of peer `addr` for `id` (the highest ranks hold the copies).
fn rank(id: GainSetId, addr: &SocketAddr) -> u64 {
    let mut h = std::collections::hash_map::DefaultHasher::new();
    id.as_bytes().hash(&mut h);
    addr.hash(&mut h);
    h.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn peer_urls_are_checked_by_flag() {
        let t = Duration::from_millis(100);
        assert!(Peers::new(&[], None, t, 1, 1, None).unwrap().is_none());
        assert!(Peers::new(&["".into()], None, t, 1, 1, None)
            .unwrap()
            .is_none());
        let p = Peers::new(
            &["http://replica1:50051".into(), "http://[::1]:7".into()],
            Some("replica1:50051"),
            t,
            1,
            16,
            Some("tok"),
        )
        .unwrap()
        .unwrap();
        assert_eq!(p.targets[1].host, "::1");
        assert_eq!(p.own, Some(p.targets[0].clone()));
        for (bad, what) in [
            ("replica1:50051", "expected http://"),
            ("https://replica1:50051", "expected http://"),
            ("http://replica1", "no port"),
        ] {
            let e = Peers::new(&[bad.into()], None, t, 1, 1, None).unwrap_err();
            assert!(e.starts_with("--peers ") && e.contains(what), "{bad}: {e}");
        }
        let e = Peers::new(&["http://a:1".into()], Some("http://b"), t, 1, 1, None).unwrap_err();
        assert!(e.starts_with("--peer-self"), "{e}");
    }

    #[test]
    fn an_answer_for_another_id_is_rejected() {
        let id = GainSetId::derive("x", b"y");
        let g = pb::GainSet {
            id: "ab".repeat(32),
            ..Default::default()
        };
        let e = check_answer(id, &g).unwrap_err();
        assert!(e.contains("answered gain set"), "{e}");
    }
}
