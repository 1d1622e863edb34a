//! The gain service without gRPC: the store, validation, single-flight synthesis on the blocking pool.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, RwLock};
use std::time::Instant;

use futures::future::{BoxFuture, FutureExt, Shared};

use dsas_control::retarget::{theorem_problem, with_law_parameters};
use dsas_control::validate::validate;
use dsas_control::{GainSet, PdcLaw, Problem};
use dsas_gain_store::{GainSetId, GainStore, RecordKey};
use dsas_proto::gain_set_id;
use dsas_proto::v1 as pb;
use prost::Message;
use tokio::sync::{watch, Semaphore};
use tracing::{debug, info, warn};

use crate::error::ServiceError;
use crate::metrics::Metrics;
use crate::peers::Peers;
use crate::routing;

/// Where the gain store is.
#[derive(Clone, Debug)]
pub enum StoreState {
    Opening,
    Open(GainStore),
    Failed(String),
}

/// What a synthesis flight hands to every waiter.
type FlightResult = Result<(Arc<pb::GainSet>, bool), ServiceError>;

/// One synthesis in flight; its waiters are the receivers subscribed to it.
type Flight = Arc<watch::Sender<Option<FlightResult>>>;

/// `ListGainSets` page size when the request gives none, and the largest one served.
pub const DEFAULT_PAGE_SIZE: usize = 100;
/// See [`DEFAULT_PAGE_SIZE`].
pub const MAX_PAGE_SIZE: usize = 1000;

/// One peer fill, awaited by every request that misses the same id meanwhile.
type Fill = Shared<BoxFuture<'static, Filled>>;

/// What a peer fill gave ([`Core::fill`]).
#[derive(Clone, Debug)]
pub enum Filled {
    /// From a peer, checked and stored.
    Found(Arc<pb::GainSet>),
    /// No peer has it (or there are no peers, or it could not be stored).
    Missing,
    /// Not asked: every `--peer-fills` slot stayed busy (`crate::peers::FILL_WAIT_FACTOR` peer timeouts).
    Shed,
}

/// The answer to a call whose peer fill was shed: retry later (the dsas client does).
fn fills_busy(id: GainSetId) -> ServiceError {
    ServiceError::Unavailable(format!(
        "gain set {id}: not in this replica's store, and its peers could not be asked now (every \
         --peer-fills slot is busy); retry"
    ))
}

/// A gain set resolved for a Step stream.
#[derive(Debug)]
pub struct ResolvedLaw {
    pub id: String,
    pub law: PdcLaw,
}

/// The shared state behind every RPC.
pub struct Core {
    store: watch::Receiver<StoreState>,
    flights: Mutex<HashMap<GainSetId, Flight>>,
    synth_slots: Arc<Semaphore>,
    max_pending: usize,
    /// Gain sets read from the store (checksummed and decoded), by id. A gain set never changes under
    /// its id (the id is the hash of what produced it), so a copy can be served for as long as it is
    /// held: a `GetGainSet` or a `Step` resolution that hits it touches neither the store nor the
    /// blocking pool. Bounded by [`HOT_CAPACITY`].
    hot: RwLock<HashMap<GainSetId, Arc<pb::GainSet>>>,
    /// Where a miss is looked for before a synthesis (none: no peer fill).
    peers: Option<Peers>,
    fills: Mutex<HashMap<GainSetId, Fill>>,
    pub metrics: Arc<Metrics>,
}

impl std::fmt::Debug for Core {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Core")
            .field("store", &*self.store.borrow())
            .field("max_pending", &self.max_pending)
            .field("synth_slots_free", &self.synth_slots.available_permits())
            .field("peers", &self.peers)
            .finish_non_exhaustive()
    }
}

/// Gain sets held in memory (about 4.4 kB each encoded); when full the map is emptied and refills from
/// the store.
pub const HOT_CAPACITY: usize = 1024;

/// Removes a flight from the map when its task ends, however it ends (if it is still the one there).
struct FlightGuard {
    core: Arc<Core>,
    id: GainSetId,
    flight: Flight,
}

impl Drop for FlightGuard {
    fn drop(&mut self) {
        if let Ok(mut m) = self.core.flights.lock() {
            if m.get(&self.id)
                .is_some_and(|f| Arc::ptr_eq(f, &self.flight))
            {
                m.remove(&self.id);
            }
        }
    }
}

fn decode_gain_set(id: &GainSetId, bytes: &[u8]) -> Result<pb::GainSet, ServiceError> {
    let g = pb::GainSet::decode(bytes).map_err(|e| ServiceError::Undecodable {
        id: id.to_hex(),
        reason: e.to_string(),
    })?;
    if g.id != id.to_hex() {
        return Err(ServiceError::Undecodable {
            id: id.to_hex(),
            reason: format!("payload claims id {:?}", g.id),
        });
    }
    Ok(g)
}

/// Parse a gain-set id given in request field `field`.
pub fn parse_id(field: &str, s: &str) -> Result<GainSetId, ServiceError> {
    GainSetId::parse_hex(s).map_err(|e| ServiceError::bad_request(field, e.to_string()))
}

impl Core {
    pub fn new(
        store: watch::Receiver<StoreState>,
        max_concurrent_syntheses: usize,
        max_pending: usize,
        metrics: Arc<Metrics>,
    ) -> Arc<Self> {
        Self::with_peers(store, max_concurrent_syntheses, max_pending, metrics, None)
    }

    /// [`Core::new`] that fills misses from `peers` first ([`crate::peers`]).
    pub fn with_peers(
        store: watch::Receiver<StoreState>,
        max_concurrent_syntheses: usize,
        max_pending: usize,
        metrics: Arc<Metrics>,
        peers: Option<Peers>,
    ) -> Arc<Self> {
        Arc::new(Self {
            store,
            flights: Mutex::new(HashMap::new()),
            synth_slots: Arc::new(Semaphore::new(max_concurrent_syntheses.max(1))),
            max_pending: max_pending.max(1),
            hot: RwLock::new(HashMap::new()),
            peers,
            fills: Mutex::new(HashMap::new()),
            metrics,
        })
    }

    /// The open store, waiting while it is being opened.
    pub async fn store(&self) -> Result<GainStore, ServiceError> {
        let mut rx = self.store.clone();
        let state = rx
            .wait_for(|s| !matches!(s, StoreState::Opening))
            .await
            .map_err(|_| ServiceError::Unavailable("gain store closed".into()))?;
        match &*state {
            StoreState::Open(s) => Ok(s.clone()),
            StoreState::Failed(e) => Err(ServiceError::Unavailable(format!(
                "gain store unavailable: {e}"
            ))),
            StoreState::Opening => unreachable!(),
        }
    }

    async fn blocking<T: Send + 'static>(
        f: impl FnOnce() -> Result<T, ServiceError> + Send + 'static,
    ) -> Result<T, ServiceError> {
        tokio::task::spawn_blocking(f)
            .await
            .map_err(|e| ServiceError::Internal(format!("blocking task failed: {e}")))?
    }

    fn hot_get(&self, id: &GainSetId) -> Option<Arc<pb::GainSet>> {
        self.hot.read().ok()?.get(id).cloned()
    }

    fn hot_put(&self, id: GainSetId, g: Arc<pb::GainSet>) {
        if let Ok(mut m) = self.hot.write() {
            if m.len() >= HOT_CAPACITY {
                m.clear();
            }
            m.insert(id, g);
        }
    }

    /// The stored gain set `id`; `Ok(None)` if there is none.
    pub async fn lookup(&self, id: GainSetId) -> Result<Option<Arc<pb::GainSet>>, ServiceError> {
        if let Some(g) = self.hot_get(&id) {
            return Ok(Some(g));
        }
        let store = self.store().await?;
        let g = Self::blocking(move || match store.get(&id)? {
            None => Ok(None),
            Some(bytes) => decode_gain_set(&id, &bytes).map(|g| Some(Arc::new(g))),
        })
        .await?;
        if let Some(g) = &g {
            self.hot_put(id, g.clone());
        }
        Ok(g)
    }

    /// The stored gain set `id`, or else one filled from a peer ([`Core::fill`]); `NotFound` if neither.
    async fn lookup_or_fill(
        self: &Arc<Self>,
        id: GainSetId,
    ) -> Result<Arc<pb::GainSet>, ServiceError> {
        if let Some(g) = self.lookup(id).await? {
            return Ok(g);
        }
        match self.fill(id).await {
            Filled::Found(g) => Ok(g),
            Filled::Missing => Err(ServiceError::NotFound(id.to_hex())),
            Filled::Shed => Err(fills_busy(id)),
        }
    }

    /// `GetGainSet`; a peer's fetch (`from_peer`) is answered from the store only, any other call also
    /// from a peer fill. A present routing `key` must be the gain set's ([`routing::check`]).
    pub async fn get(
        self: &Arc<Self>,
        id: GainSetId,
        key: Option<GainSetId>,
        from_peer: bool,
    ) -> Result<Arc<pb::GainSet>, ServiceError> {
        let g = if from_peer {
            self.lookup(id)
                .await?
                .ok_or_else(|| ServiceError::NotFound(id.to_hex()))?
        } else {
            self.lookup_or_fill(id).await?
        };
        if key.is_some() {
            let problem = match &g.problem {
                Some(p) => Problem::try_from(p)?,
                None => Problem::default(),
            };
            routing::check(key, &problem, id)?;
        }
        Ok(g)
    }

    /// The Step law of gain set `id` (from the store or a peer fill); a present routing `key` must be the
    /// gain set's.
    pub async fn resolve_law(
        self: &Arc<Self>,
        id: GainSetId,
        key: Option<GainSetId>,
    ) -> Result<ResolvedLaw, ServiceError> {
        let g = self.lookup_or_fill(id).await?;
        let cg = GainSet::try_from(&*g).map_err(|e| ServiceError::Undecodable {
            id: id.to_hex(),
            reason: e.to_string(),
        })?;
        routing::check(key, &cg.problem, id)?;
        Ok(ResolvedLaw {
            id: id.to_hex(),
            law: PdcLaw::from_gain_set(&cg),
        })
    }

    /// `ListGainSets`: one page, in key order; the token is the hex of the page's last key.
    pub async fn list(
        &self,
        req: &pb::ListGainSetsRequest,
    ) -> Result<pb::ListGainSetsResponse, ServiceError> {
        let limit = match req.page_size as usize {
            0 => DEFAULT_PAGE_SIZE,
            n => n.min(MAX_PAGE_SIZE),
        };
        let after = match req.page_token.as_str() {
            "" => None,
            t => Some(match hex::decode(t) {
                Ok(raw) => match GainSetId::try_from(&raw[..]) {
                    Ok(id) => RecordKey::Id(id),
                    Err(_) => RecordKey::Foreign(raw),
                },
                Err(e) => {
                    return Err(ServiceError::bad_request(
                        "page_token",
                        format!("not a token from next_page_token ({e})"),
                    ))
                }
            }),
        };
        let store = self.store().await?;
        Self::blocking(move || {
            let mut out = pb::ListGainSetsResponse::default();
            let (entries, next) = store.list_page(after.as_ref(), limit)?;
            out.next_page_token = next.map_or_else(String::new, |k| hex::encode(k.as_raw()));
            for entry in entries {
                let key = entry.key.to_string();
                let fault = |reason: String| pb::StoreFault {
                    key: hex::encode(entry.key.as_raw()),
                    reason,
                };
                let (id, info) = match (&entry.key, &entry.status) {
                    (RecordKey::Id(id), Ok(info)) => (*id, *info),
                    (_, Err(e)) => {
                        out.faults.push(fault(e.to_string()));
                        continue;
                    }
                    (RecordKey::Foreign(_), Ok(_)) => {
                        out.faults.push(fault(format!("{key}: not an id")));
                        continue;
                    }
                };
                // The record may have changed between list and get; report what get says.
                let g = match store.get(&id) {
                    Ok(Some(bytes)) => decode_gain_set(&id, &bytes),
                    Ok(None) => continue,
                    Err(e) => Err(e.into()),
                };
                match g {
                    Ok(g) => out.gain_sets.push(pb::GainSetSummary {
                        id: g.id,
                        algorithm_version: g.algorithm_version,
                        gamma: g.gamma,
                        output_bound: g.output_bound,
                        tau1: g.tau1,
                        wind_bound_n: g.wind_bound_n,
                        wind_bound_source: g.wind_bound_source,
                        wind_capacity_n: g.wind_capacity_n,
                        speed_min_mps: g.premises.as_ref().map_or(0.0, |p| p.speed_min_mps),
                        speed_max_mps: g.premises.as_ref().map_or(0.0, |p| p.speed_max_mps),
                        payload_bytes: info.payload_len,
                    }),
                    Err(e) => out.faults.push(fault(e.to_string())),
                }
            }
            Ok(out)
        })
        .await
    }

    /// The stored gain set `id`, treating a corrupt or undecodable record as absent (it is logged, and
    /// the next put replaces it).
    async fn lookup_usable(&self, id: GainSetId) -> Result<Option<Arc<pb::GainSet>>, ServiceError> {
        match self.lookup(id).await {
            Err(e) if e.is_unusable_record() => {
                warn!(gain_set_id = %id, error = %e, "stored gain set unusable; synthesising again");
                Ok(None)
            }
            r => r,
        }
    }

    /// The gain set of `problem` (id `id`) from `base`, the stored solution of its Theorem 1 problem
    /// (`dsas_control::retarget`: they differ only in law-only parameters); stored under `id`.
    async fn store_variant(
        &self,
        base: &pb::GainSet,
        problem: &Problem,
        id: GainSetId,
    ) -> Result<Arc<pb::GainSet>, ServiceError> {
        let g0 = GainSet::try_from(base).map_err(|e| ServiceError::Undecodable {
            id: base.id.clone(),
            reason: e.to_string(),
        })?;
        let mut g = with_law_parameters(&g0, problem)?;
        g.id = id.to_hex();
        let g = pb::GainSet::from(&g);
        let store = self.store().await?;
        let bytes = g.encode_to_vec();
        Self::blocking(move || Ok(store.put(&id, &bytes)?)).await?;
        info!(gain_set_id = %id, from = %base.id, "gain set derived from its Theorem 1 twin (law-only parameters)");
        let g = Arc::new(g);
        self.hot_put(id, g.clone());
        Ok(g)
    }

    /// `Synthesize`: validate, answer a hit from the store, otherwise join or start the one synthesis
    /// of this problem. Returns the gain set and whether it was cached (no synthesis ran for it).
    ///
    /// The flight is keyed by the Theorem 1 problem ([`theorem_problem`]): problems that differ only in
    /// law-only parameters (the activity normalisation `T_d,max`, `sigma_1..3` of (11), the weighting
    /// (9), the drag coefficients) share one synthesis, and each gets its own gain set (its own id, as
    /// the Step law uses its own activity and weighting) derived from that solution without a solve.
    ///
    /// A present routing `key` must be the problem's ([`routing::check`]). A miss is filled from a peer
    /// before it is synthesised (inside the flight); a filled gain set is `cached` (no synthesis ran).
    pub async fn synthesize(
        self: &Arc<Self>,
        req: &pb::SynthesizeRequest,
        key: Option<GainSetId>,
    ) -> Result<(Arc<pb::GainSet>, bool), ServiceError> {
        self.metrics.synthesize_requests.inc();
        let problem = Problem::try_from(req)?;
        validate(&problem)?;
        let id = gain_set_id(&problem);
        routing::check(key, &problem, id)?;
        if let Some(g) = self.lookup_usable(id).await? {
            self.metrics.gain_cache_hits.inc();
            return Ok((g, true));
        }
        let base_problem = theorem_problem(&problem);
        let base_id = gain_set_id(&base_problem);
        if base_id != id {
            if let Some(g0) = self.lookup_usable(base_id).await? {
                self.metrics.gain_cache_hits.inc();
                return Ok((self.store_variant(&g0, &problem, id).await?, true));
            }
        }
        self.metrics.gain_cache_misses.inc();
        let (g0, cached) = self.flight(base_id, base_problem).await?;
        if base_id == id {
            return Ok((g0, cached));
        }
        Ok((self.store_variant(&g0, &problem, id).await?, cached))
    }

    /// Join or start the one synthesis of `problem` (id `id`).
    ///
    /// Callers that leave (their RPC is cancelled) stop counting towards `--max-pending-syntheses` at
    /// once: only flights with a waiter count. A flight left without waiters is cancelled if it has
    /// not yet started to solve; one that is solving finishes and is stored (the solve cannot be
    /// interrupted, and the next request for it is then a hit).
    async fn flight(
        self: &Arc<Self>,
        id: GainSetId,
        problem: Problem,
    ) -> Result<(Arc<pb::GainSet>, bool), ServiceError> {
        let mut rx = {
            let mut flights = self
                .flights
                .lock()
                .map_err(|_| ServiceError::Internal("flight table poisoned".into()))?;
            if let Some(f) = flights.get(&id) {
                info!(gain_set_id = %id, "joining the synthesis in flight");
                f.subscribe()
            } else {
                let waited_for = flights.values().filter(|f| f.receiver_count() > 0).count();
                if waited_for >= self.max_pending {
                    return Err(ServiceError::Exhausted(format!(
                        "{waited_for} distinct syntheses are pending (limit --max-pending-syntheses = {}); retry later",
                        self.max_pending
                    )));
                }
                let (tx, rx) = watch::channel(None);
                let flight: Flight = Arc::new(tx);
                flights.insert(id, flight.clone());
                let guard = FlightGuard {
                    core: self.clone(),
                    id,
                    flight: flight.clone(),
                };
                let core = self.clone();
                tokio::spawn(async move {
                    let result = core.run_flight(id, problem, &flight).await;
                    // Leave the table first: a request that arrives now finds the store (or, after a
                    // failure, starts afresh: failures are never cached).
                    drop(guard);
                    if let Some(result) = result {
                        let _ = flight.send(Some(result));
                    }
                });
                rx
            }
        };
        let r = rx
            .wait_for(|r| r.is_some())
            .await
            .map_err(|_| ServiceError::Internal("synthesis task ended without a result".into()))?;
        r.clone().expect("waited for Some")
    }

    /// Gain set `id` from a peer ([`Peers::fetch`]: checked from its certificate), stored, once one of
    /// the `--peer-fills` slots is free. Concurrent misses of one id share one fill. The fill runs as its
    /// own task, which also removes its entry: callers that leave (a cancelled Step resolution, a
    /// deadline) neither leave it behind nor stop it half way.
    pub async fn fill(self: &Arc<Self>, id: GainSetId) -> Filled {
        if self.peers.is_none() {
            return Filled::Missing;
        }
        let fill = {
            let Ok(mut fills) = self.fills.lock() else {
                return Filled::Missing;
            };
            fills
                .entry(id)
                .or_insert_with(|| {
                    let core = self.clone();
                    let task = tokio::spawn(async move {
                        let r = core.clone().fill_once(id).await;
                        if let Ok(mut fills) = core.fills.lock() {
                            fills.remove(&id);
                        }
                        r
                    });
                    async move { task.await.unwrap_or(Filled::Missing) }
                        .boxed()
                        .shared()
                })
                .clone()
        };
        fill.await
    }

    async fn fill_once(self: Arc<Self>, id: GainSetId) -> Filled {
        let Some(peers) = self.peers.as_ref() else {
            return Filled::Missing;
        };
        let Some(_slot) = peers.fill_slot().await else {
            // Counted, logged at debug only: under a flood of unknown ids this is every request.
            self.metrics.peer_fill_shed.inc();
            debug!(gain_set_id = %id, "peer fill shed: every --peer-fills slot busy");
            return Filled::Shed;
        };
        let t0 = Instant::now();
        let Some((g, from)) = peers.fetch(id, &self.metrics).await else {
            self.metrics.peer_fill_misses.inc();
            info!(gain_set_id = %id, "no peer has the gain set");
            return Filled::Missing;
        };
        let store = match self.store().await {
            Ok(s) => s,
            Err(e) => {
                warn!(gain_set_id = %id, error = %e, "peer fill: no store to keep it in");
                return Filled::Missing;
            }
        };
        let bytes = g.encode_to_vec();
        if let Err(e) = Self::blocking(move || Ok(store.put(&id, &bytes)?)).await {
            warn!(gain_set_id = %id, error = %e, "peer fill: storing failed");
            return Filled::Missing;
        }
        let secs = t0.elapsed().as_secs_f64();
        self.metrics.peer_fills.inc();
        self.metrics.peer_fill_seconds.observe(secs);
        info!(gain_set_id = %id, peer = %from, ms = secs * 1e3, "gain set filled from a peer (checked, stored)");
        let g = Arc::new(g);
        self.hot_put(id, g.clone());
        Filled::Found(g)
    }

    /// A solver slot for the flight of `id`, or `None` once every waiter has left before one was free
    /// (the flight is then taken out of the table, so nobody can join it any more).
    async fn slot_while_waited_for(
        &self,
        id: GainSetId,
        flight: &Flight,
    ) -> Option<Result<tokio::sync::OwnedSemaphorePermit, ServiceError>> {
        let acquire = self.synth_slots.clone().acquire_owned();
        tokio::pin!(acquire);
        loop {
            tokio::select! {
                biased;
                p = &mut acquire => {
                    return Some(p.map_err(|_| ServiceError::Unavailable("server is shutting down".into())));
                }
                _ = flight.closed() => {
                    let Ok(mut flights) = self.flights.lock() else {
                        return Some(Err(ServiceError::Internal("flight table poisoned".into())));
                    };
                    // A caller may have joined since: go on waiting for it.
                    if flight.receiver_count() == 0 {
                        if flights.get(&id).is_some_and(|f| Arc::ptr_eq(f, flight)) {
                            flights.remove(&id);
                        }
                        self.metrics.syntheses_cancelled.inc();
                        info!(gain_set_id = %id, "synthesis cancelled before it started: every caller left");
                        return None;
                    }
                }
            }
        }
    }

    /// One synthesis: ask the peers, wait for a slot, re-check the store, solve on the blocking pool,
    /// store. `None`: cancelled before it started (nobody waits for it).
    async fn run_flight(
        self: &Arc<Self>,
        id: GainSetId,
        problem: Problem,
        flight: &Flight,
    ) -> Option<FlightResult> {
        match self.fill(id).await {
            Filled::Found(g) => return Some(Ok((g, true))),
            // Not a synthesis in its place: the peers may hold it, and the caller retries.
            Filled::Shed => return Some(Err(fills_busy(id))),
            Filled::Missing => {}
        }
        let _permit = match self.slot_while_waited_for(id, flight).await? {
            Ok(p) => p,
            Err(e) => return Some(Err(e)),
        };
        Some(self.solve_and_store(id, problem).await)
    }

    /// The solve of [`Core::run_flight`], once it holds a slot.
    async fn solve_and_store(self: &Arc<Self>, id: GainSetId, problem: Problem) -> FlightResult {
        let store = self.store().await?;
        let metrics = self.metrics.clone();
        let result = Self::blocking(move || {
            // A flight that ended just before this one was created may have stored it already.
            if let Ok(Some(bytes)) = store.get(&id) {
                if let Ok(g) = decode_gain_set(&id, &bytes) {
                    metrics.gain_cache_hits.inc();
                    return Ok((Arc::new(g), true));
                }
            }
            metrics.syntheses.inc();
            let t0 = Instant::now();
            info!(gain_set_id = %id, "synthesis started");
            let result = dsas_control::synthesize(&problem);
            let secs = t0.elapsed().as_secs_f64();
            metrics.synthesis_seconds.observe(secs);
            let mut gs = match result {
                Ok(gs) => gs,
                Err(e) => {
                    metrics.synthesis_failures.inc();
                    warn!(gain_set_id = %id, seconds = secs, error = %e, "synthesis failed");
                    return Err(e.into());
                }
            };
            gs.id = id.to_hex();
            let g = pb::GainSet::from(&gs);
            store.put(&id, &g.encode_to_vec())?;
            info!(
                gain_set_id = %id,
                seconds = secs,
                gamma = gs.gamma,
                tau1 = gs.tau1,
                wind_bound_n = gs.wind_bound_n,
                "synthesis stored"
            );
            Ok((Arc::new(g), false))
        })
        .await;
        if let Ok((g, cached)) = &result {
            self.hot_put(id, g.clone());
            if !cached && self.peers.is_some() {
                // A copy on peers, in the background: the callers are answered now.
                let core = self.clone();
                tokio::spawn(async move {
                    if let Some(peers) = &core.peers {
                        let held = peers.copy(id).await;
                        core.metrics.peer_copies.inc_by(held as u64);
                    }
                });
            }
        }
        result
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn core_on(store: GainStore) -> Arc<Core> {
        let (_tx, rx) = watch::channel(StoreState::Open(store));
        Core::new(rx, 1, 4, Arc::new(Metrics::new()))
    }

    /// A gain set read once is served from memory: the same decoded value, even after its record is gone
    /// from the store (it cannot change under its id); an id never stored is still `NotFound`.
    #[tokio::test]
    async fn a_gain_set_read_once_is_served_from_memory() {
        let dir = tempfile::tempdir().unwrap();
        let store = GainStore::open(dir.path()).unwrap();
        let id = GainSetId::derive("test", b"a");
        let g = pb::GainSet {
            id: id.to_hex(),
            gamma: 0.05,
            ..Default::default()
        };
        store.put(&id, &g.encode_to_vec()).unwrap();
        let core = core_on(store.clone());

        let first = core.get(id, None, false).await.unwrap();
        assert_eq!(*first, g);
        store.remove(&id).unwrap();
        let second = core.get(id, None, false).await.unwrap();
        assert!(Arc::ptr_eq(&first, &second));

        let other = GainSetId::derive("test", b"b");
        let e = core.get(other, None, false).await.unwrap_err();
        assert_eq!(e.code(), tonic::Code::NotFound);
    }
}
