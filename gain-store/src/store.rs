//! The sled-backed store.

use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::fs::File;
use std::ops::Bound;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use crate::error::StoreError;
use crate::manifest;
use crate::record;
use dsas_control::id::GainSetId;

/// Name of the sled tree holding the records (one key per gain set).
const TREE_NAME: &[u8] = b"dsas-gain-sets";

/// How long [`GainStore::open`] waits for the database lock.
pub const DEFAULT_LOCK_WAIT: Duration = Duration::from_secs(5);

/// Whether sled failed to open because another handle holds its file lock.
/// sled 0.34 reports that only as an `io::ErrorKind::Other` error with this
/// message (see `Config::try_lock` in sled's `config.rs`).
fn is_lock_contention(e: &sled::Error) -> bool {
    matches!(e, sled::Error::Io(io) if io.to_string().starts_with("could not acquire lock"))
}

/// Creates `dir` if needed and opens the database in it, waiting up to `lock_wait` for its lock.
fn open_db(dir: &Path, lock_wait: Duration) -> Result<(sled::Db, sled::Tree), StoreError> {
    std::fs::create_dir_all(dir).map_err(|source| StoreError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let deadline = Instant::now() + lock_wait;
    let mut pause = Duration::from_millis(2);
    let db = loop {
        match sled::Config::new().path(dir).open() {
            Ok(db) => break db,
            Err(e) if is_lock_contention(&e) => {
                let now = Instant::now();
                if now >= deadline {
                    return Err(StoreError::Locked {
                        path: dir.to_path_buf(),
                        source: e,
                    });
                }
                std::thread::sleep(pause.min(deadline - now));
                pause = (pause * 2).min(Duration::from_millis(100));
            }
            Err(e) => return Err(e.into()),
        }
    };
    let tree = db.open_tree(TREE_NAME)?;
    Ok((db, tree))
}

/// What [`GainStore::put`] found under the id before writing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PutOutcome {
    /// There was no record; one was written.
    Inserted,
    /// A valid record with the same payload was already there; nothing was
    /// rewritten (the store was still flushed).
    Unchanged,
    /// A record with a different payload, or a corrupt one, was replaced.
    Replaced,
}

/// What verification found out about a valid record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RecordInfo {
    /// Length of the payload in bytes.
    pub payload_len: u64,
}

/// The key of a [`ListEntry`].
#[derive(Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum RecordKey {
    /// A 32-byte key: the gain-set id the record is stored under.
    Id(GainSetId),
    /// A key of any other length, which this crate never writes.
    Foreign(Vec<u8>),
}

impl RecordKey {
    /// The id, if the key is one.
    pub fn id(&self) -> Option<&GainSetId> {
        match self {
            RecordKey::Id(id) => Some(id),
            RecordKey::Foreign(_) => None,
        }
    }

    fn from_raw(raw: &[u8]) -> Self {
        match GainSetId::try_from(raw) {
            Ok(id) => RecordKey::Id(id),
            Err(_) => RecordKey::Foreign(raw.to_vec()),
        }
    }

    /// The raw key bytes.
    pub fn as_raw(&self) -> &[u8] {
        match self {
            RecordKey::Id(id) => id.as_bytes(),
            RecordKey::Foreign(raw) => raw,
        }
    }
}

impl fmt::Display for RecordKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RecordKey::Id(id) => write!(f, "{id}"),
            RecordKey::Foreign(raw) => write!(f, "foreign key {}", hex::encode(raw)),
        }
    }
}

impl fmt::Debug for RecordKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RecordKey::Id(id) => write!(f, "Id({id})"),
            RecordKey::Foreign(raw) => write!(f, "Foreign({})", hex::encode(raw)),
        }
    }
}

/// One record as reported by [`GainStore::list`].
#[derive(Debug)]
pub struct ListEntry {
    /// Where the record is stored.
    pub key: RecordKey,
    /// `Ok` for a record that verifies; otherwise the error that
    /// [`GainStore::get`] would return for it: [`StoreError::Corrupt`], or
    /// [`StoreError::ForeignKey`] for a key that is not an id.
    pub status: Result<RecordInfo, StoreError>,
}

/// How large a store may grow. Past either bound [`GainStore::put`] evicts the least recently used
/// records (gain sets are recomputable), never the one it has just written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StoreLimits {
    /// Most records held.
    pub max_records: usize,
    /// Most record bytes (headers and payloads) held.
    pub max_bytes: u64,
}

impl Default for StoreLimits {
    /// No bound.
    fn default() -> Self {
        Self {
            max_records: usize::MAX,
            max_bytes: u64::MAX,
        }
    }
}

/// Called with the id of every record [`GainStore::put`] evicts.
pub type EvictHook = Arc<dyn Fn(&GainSetId) + Send + Sync>;

/// How [`GainStore::open_with`] opens a store.
#[derive(Clone)]
pub struct StoreOptions {
    /// How long to wait for another holder of the database lock.
    pub lock_wait: Duration,
    /// Size bounds (LRU eviction past them).
    pub limits: StoreLimits,
    /// Refuse to open ([`StoreError::Integrity`]) when the integrity check finds anything, and leave
    /// the directory as it is; otherwise open, report, and record the current content as the new
    /// manifest (the old one is kept as `manifest.damaged-<unix seconds>`).
    pub strict: bool,
    /// Called for every eviction.
    pub on_evict: Option<EvictHook>,
}

impl Default for StoreOptions {
    fn default() -> Self {
        Self {
            lock_wait: DEFAULT_LOCK_WAIT,
            limits: StoreLimits::default(),
            strict: false,
            on_evict: None,
        }
    }
}

impl fmt::Debug for StoreOptions {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("StoreOptions")
            .field("lock_wait", &self.lock_wait)
            .field("limits", &self.limits)
            .field("strict", &self.strict)
            .field("on_evict", &self.on_evict.as_ref().map(|_| "<hook>"))
            .finish()
    }
}

/// What the integrity check of [`GainStore::open_with`] found: the database compared with the
/// manifest of acknowledged records, and every record verified.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct IntegrityReport {
    /// Whether there was a manifest to compare with (a store written before manifests existed, or
    /// one whose manifest was deleted, has none: only the record checksums are checked).
    pub manifest_found: bool,
    /// Records the manifest lists.
    pub expected: usize,
    /// Records the database holds.
    pub found: usize,
    /// Listed records the database no longer holds: lost.
    pub missing: Vec<GainSetId>,
    /// Records that fail verification, or that differ from the checksum the manifest lists.
    pub damaged: Vec<GainSetId>,
    /// Manifest lines that could not be read (a torn last line, the trace of a crash, excepted).
    pub damaged_manifest_lines: usize,
}

impl IntegrityReport {
    /// Whether nothing was lost or damaged.
    pub fn is_clean(&self) -> bool {
        self.missing.is_empty() && self.damaged.is_empty() && self.damaged_manifest_lines == 0
    }
}

impl fmt::Display for IntegrityReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if !self.manifest_found {
            write!(f, "no manifest; ")?;
        }
        write!(
            f,
            "manifest lists {} records, the database holds {}: {} missing, {} damaged, {} unreadable \
             manifest lines",
            self.expected,
            self.found,
            self.missing.len(),
            self.damaged.len(),
            self.damaged_manifest_lines
        )
    }
}

/// Recency of the records, for eviction.
#[derive(Debug, Default)]
struct Lru {
    tick: u64,
    /// id -> (last use, record bytes).
    by_id: HashMap<GainSetId, (u64, u64)>,
    by_tick: BTreeMap<u64, GainSetId>,
    bytes: u64,
}

impl Lru {
    fn touch(&mut self, id: &GainSetId) {
        if let Some((t, _)) = self.by_id.get_mut(id) {
            self.by_tick.remove(t);
            self.tick += 1;
            *t = self.tick;
            self.by_tick.insert(self.tick, *id);
        }
    }

    fn insert(&mut self, id: GainSetId, len: u64) {
        self.remove(&id);
        self.tick += 1;
        self.by_id.insert(id, (self.tick, len));
        self.by_tick.insert(self.tick, id);
        self.bytes += len;
    }

    fn remove(&mut self, id: &GainSetId) {
        if let Some((t, len)) = self.by_id.remove(id) {
            self.by_tick.remove(&t);
            self.bytes -= len;
        }
    }

    fn over(&self, limits: &StoreLimits) -> bool {
        self.by_id.len() > limits.max_records || self.bytes > limits.max_bytes
    }

    fn oldest_except(&self, keep: &GainSetId) -> Option<GainSetId> {
        self.by_tick.values().find(|id| *id != keep).copied()
    }
}

/// State shared by the clones of one open store.
struct Shared {
    dir: PathBuf,
    limits: StoreLimits,
    lru: Mutex<Lru>,
    manifest: Mutex<File>,
    on_evict: Option<EvictHook>,
    evictions: AtomicU64,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // The guarded data stay consistent across a panic (single assignments), so a poisoned lock is
    // still usable.
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// A content-addressed, versioned, checksummed gain-set cache on sled.
///
/// Cloning is cheap and shares the open database. The database directory is
/// locked while any clone is alive; dropping the last one closes it.
#[derive(Clone)]
pub struct GainStore {
    db: sled::Db,
    tree: sled::Tree,
    shared: Arc<Shared>,
}

impl fmt::Debug for GainStore {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("GainStore").finish_non_exhaustive()
    }
}

impl GainStore {
    /// Opens the store in `dir`, creating the directory and the database if
    /// needed.
    ///
    /// sled holds an exclusive lock on the database while it is open, and
    /// releases it a little after the last handle is dropped (its background
    /// threads wind down asynchronously). So `open` waits up to
    /// [`DEFAULT_LOCK_WAIT`] for the lock before failing with
    /// [`StoreError::Locked`]; use [`open_with_lock_wait`](Self::open_with_lock_wait)
    /// to choose the wait.
    pub fn open(dir: impl AsRef<Path>) -> Result<Self, StoreError> {
        Self::open_with_lock_wait(dir, DEFAULT_LOCK_WAIT)
    }

    /// Opens the store with `options` and checks it against its manifest (see the crate docs): every
    /// record is read and verified once. Returns the store and what the check found; with
    /// `options.strict`, a check that finds anything is [`StoreError::Integrity`] instead.
    pub fn open_with(
        dir: impl AsRef<Path>,
        options: StoreOptions,
    ) -> Result<(Self, IntegrityReport), StoreError> {
        let dir = dir.as_ref();
        let (db, tree) = open_db(dir, options.lock_wait)?;
        let io = |source| StoreError::Manifest {
            path: manifest::path(dir),
            source,
        };
        let listed = manifest::read(dir).map_err(io)?;
        let mut report = IntegrityReport {
            manifest_found: listed.present,
            expected: listed.records.len(),
            damaged_manifest_lines: listed.damaged_lines,
            ..Default::default()
        };
        let mut lru = Lru::default();
        let mut held = BTreeMap::new();
        for item in tree.iter() {
            let (raw_key, bytes) = item?;
            let Ok(id) = GainSetId::try_from(&raw_key[..]) else {
                continue;
            };
            report.found += 1;
            let e = manifest::Expected {
                crc: record::stored_crc(&bytes),
                len: bytes.len() as u64,
            };
            let verified = record::verify(&id, &bytes).is_ok();
            let as_listed = listed.records.get(&id).is_none_or(|x| *x == e);
            if verified && as_listed {
                held.insert(id, e);
            } else {
                report.damaged.push(id);
            }
            lru.insert(id, e.len);
        }
        report.missing = listed
            .records
            .keys()
            .filter(|id| !held.contains_key(*id) && !report.damaged.contains(*id))
            .copied()
            .collect();
        if !report.is_clean() {
            if options.strict {
                return Err(StoreError::Integrity {
                    path: dir.to_path_buf(),
                    report: Box::new(report),
                });
            }
            let secs = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs());
            let kept = dir.join(format!("{}.damaged-{secs}", manifest::FILE_NAME));
            if listed.present {
                std::fs::copy(manifest::path(dir), kept).map_err(io)?;
            }
        }
        let file = manifest::rewrite(dir, held.iter().map(|(id, e)| (id, *e))).map_err(io)?;
        let store = GainStore {
            db,
            tree,
            shared: Arc::new(Shared {
                dir: dir.to_path_buf(),
                limits: options.limits,
                lru: Mutex::new(lru),
                manifest: Mutex::new(file),
                on_evict: options.on_evict,
                evictions: AtomicU64::new(0),
            }),
        };
        Ok((store, report))
    }

    /// Like [`open`](Self::open), waiting at most `lock_wait` for another
    /// holder of the database lock (this process or another) to let go.
    pub fn open_with_lock_wait(
        dir: impl AsRef<Path>,
        lock_wait: Duration,
    ) -> Result<Self, StoreError> {
        let options = StoreOptions {
            lock_wait,
            ..Default::default()
        };
        Self::open_with(dir, options).map(|(store, _)| store)
    }

    /// Stores `payload` as gain set `id` and flushes the database to stable
    /// storage before returning: once this returns `Ok`, the record survives a
    /// crash of the process or the machine, and the manifest lists it. Past the
    /// store's [`StoreLimits`] the least recently used other records are then
    /// evicted.
    ///
    /// Putting an id that is already stored with the same payload is a no-op
    /// ([`PutOutcome::Unchanged`]). A different payload, or a corrupt record,
    /// under the same id is replaced ([`PutOutcome::Replaced`]); since ids are
    /// content addresses that only happens if the synthesis was not
    /// deterministic or the old record was damaged.
    pub fn put(&self, id: &GainSetId, payload: &[u8]) -> Result<PutOutcome, StoreError> {
        let outcome = match self.tree.get(id.as_bytes())? {
            None => PutOutcome::Inserted,
            Some(old) => match record::verify(id, &old) {
                Ok(old_payload) if old_payload == payload => PutOutcome::Unchanged,
                _ => PutOutcome::Replaced,
            },
        };
        let rec = record::encode(id, payload);
        let expected = manifest::Expected {
            crc: record::stored_crc(&rec),
            len: rec.len() as u64,
        };
        if outcome != PutOutcome::Unchanged {
            self.tree.insert(id.as_bytes(), rec)?;
        }
        // Flush in every case: an identical record may have been inserted by
        // a concurrent `put` that has not flushed yet.
        self.flush()?;
        // Listed only once durable: a crash in between leaves an unlisted record, never a missing one.
        if outcome != PutOutcome::Unchanged {
            self.manifest_append(&manifest::put_line(id, expected))?;
        }
        lock(&self.shared.lru).insert(*id, expected.len);
        self.evict_past_limits(id)?;
        Ok(outcome)
    }

    fn manifest_append(&self, line: &str) -> Result<(), StoreError> {
        manifest::append(&mut lock(&self.shared.manifest), line).map_err(|source| {
            StoreError::Manifest {
                path: manifest::path(&self.shared.dir),
                source,
            }
        })
    }

    /// Evicts least recently used records other than `keep` while the store is past its limits.
    fn evict_past_limits(&self, keep: &GainSetId) -> Result<(), StoreError> {
        loop {
            let victim = {
                let lru = lock(&self.shared.lru);
                if !lru.over(&self.shared.limits) {
                    return Ok(());
                }
                lru.oldest_except(keep)
            };
            let Some(victim) = victim else {
                return Ok(());
            };
            self.remove(&victim)?;
            self.shared.evictions.fetch_add(1, Ordering::Relaxed);
            if let Some(hook) = &self.shared.on_evict {
                hook(&victim);
            }
        }
    }

    /// Records evicted by this open store so far.
    pub fn evictions(&self) -> u64 {
        self.shared.evictions.load(Ordering::Relaxed)
    }

    /// Record bytes (headers and payloads) held, as tracked since the open.
    pub fn bytes(&self) -> u64 {
        lock(&self.shared.lru).bytes
    }

    /// The payload stored as gain set `id`, `Ok(None)` if there is none, or
    /// [`StoreError::Corrupt`] if the stored record does not verify (it is
    /// then left in place for [`remove`](Self::remove)).
    pub fn get(&self, id: &GainSetId) -> Result<Option<Vec<u8>>, StoreError> {
        match self.tree.get(id.as_bytes())? {
            None => Ok(None),
            Some(bytes) => {
                let payload = record::verify(id, &bytes)
                    .map(|payload| Some(payload.to_vec()))
                    .map_err(|reason| StoreError::Corrupt { id: *id, reason })?;
                lock(&self.shared.lru).touch(id);
                Ok(payload)
            }
        }
    }

    /// Whether [`get`](Self::get) would return a payload: `Ok(true)` for a
    /// record that verifies, `Ok(false)` for none, [`StoreError::Corrupt`]
    /// for a record that does not verify.
    pub fn contains(&self, id: &GainSetId) -> Result<bool, StoreError> {
        match self.tree.get(id.as_bytes())? {
            None => Ok(false),
            Some(bytes) => record::verify(id, &bytes)
                .map(|_| true)
                .map_err(|reason| StoreError::Corrupt { id: *id, reason }),
        }
    }

    /// Number of stored records, corrupt ones included. Walks the whole tree.
    pub fn len(&self) -> usize {
        self.tree.len()
    }

    /// Whether the store holds no record at all.
    pub fn is_empty(&self) -> bool {
        self.tree.is_empty()
    }

    /// Every stored record in key order, each verified, with its status.
    /// Corrupt and foreign records are reported as entries with their error,
    /// never skipped. Only a failure of the database itself is an `Err`.
    pub fn list(&self) -> Result<Vec<ListEntry>, StoreError> {
        self.list_page(None, usize::MAX).map(|(entries, _)| entries)
    }

    /// Like [`list`](Self::list), at most `limit` records with keys after `after` (`None`: from the
    /// first), and the key to pass as `after` for the next page (`None` on the last page).
    pub fn list_page(
        &self,
        after: Option<&RecordKey>,
        limit: usize,
    ) -> Result<(Vec<ListEntry>, Option<RecordKey>), StoreError> {
        let mut entries = Vec::new();
        let start = match after {
            Some(k) => Bound::Excluded(k.as_raw().to_vec()),
            None => Bound::Unbounded,
        };
        let mut items = self.tree.range::<Vec<u8>, _>((start, Bound::Unbounded));
        while entries.len() < limit {
            let Some(item) = items.next() else {
                return Ok((entries, None));
            };
            let (raw_key, bytes) = item?;
            let key = RecordKey::from_raw(&raw_key);
            let status = match &key {
                RecordKey::Id(id) => record::verify(id, &bytes)
                    .map(|payload| RecordInfo {
                        payload_len: payload.len() as u64,
                    })
                    .map_err(|reason| StoreError::Corrupt { id: *id, reason }),
                RecordKey::Foreign(raw) => Err(StoreError::ForeignKey { key: raw.clone() }),
            };
            entries.push(ListEntry { key, status });
        }
        let next = match items.next() {
            Some(item) => item.map(|_| entries.last().map(|e| e.key.clone()))?,
            None => None,
        };
        Ok((entries, next))
    }

    /// Removes the record stored as gain set `id`, valid or corrupt, and
    /// flushes. Returns whether there was one.
    pub fn remove(&self, id: &GainSetId) -> Result<bool, StoreError> {
        self.remove_raw(id.as_bytes())
    }

    /// Removes the record under any key reported by [`list`](Self::list),
    /// foreign keys included, and flushes. Returns whether there was one.
    pub fn remove_key(&self, key: &RecordKey) -> Result<bool, StoreError> {
        self.remove_raw(key.as_raw())
    }

    fn remove_raw(&self, key: &[u8]) -> Result<bool, StoreError> {
        let id = GainSetId::try_from(key).ok();
        // Unlisted before the database changes: a crash in between leaves an unlisted record, never
        // a missing one.
        if let Some(id) = &id {
            self.manifest_append(&manifest::remove_line(id))?;
        }
        let existed = self.tree.remove(key)?.is_some();
        self.flush()?;
        if let Some(id) = &id {
            lock(&self.shared.lru).remove(id);
        }
        Ok(existed)
    }

    /// Flushes all pending writes to stable storage (sled's `flush`, which
    /// ends in fsync).
    pub fn flush(&self) -> Result<(), StoreError> {
        // Tree and Db share one page cache; flushing the Db covers the tree.
        self.db.flush()?;
        Ok(())
    }

    /// The directory the store lives in.
    pub fn dir(&self) -> &Path {
        &self.shared.dir
    }

    /// The raw sled tree, for tests that damage records on purpose.
    #[cfg(test)]
    pub(crate) fn raw_tree(&self) -> &sled::Tree {
        &self.tree
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::CorruptReason;
    use crate::record::HEADER_LEN;

    fn id(n: u32) -> GainSetId {
        GainSetId::derive("store-test/1", &n.to_le_bytes())
    }

    fn payload(n: u32, len: usize) -> Vec<u8> {
        (0..len)
            .map(|i| (i as u32).wrapping_mul(31).wrapping_add(n) as u8)
            .collect()
    }

    fn assert_corrupt(store: &GainStore, id: &GainSetId) -> CorruptReason {
        let reason = match store.get(id) {
            Err(StoreError::Corrupt { id: got, reason }) => {
                assert_eq!(got, *id);
                reason
            }
            other => panic!("expected Corrupt for {id}, got {other:?}"),
        };
        assert!(matches!(
            store.contains(id),
            Err(StoreError::Corrupt { .. })
        ));
        let entries = store.list().unwrap();
        let entry = entries
            .iter()
            .find(|e| e.key == RecordKey::Id(*id))
            .expect("corrupt record missing from list");
        match &entry.status {
            Err(StoreError::Corrupt { id: got, reason: r }) => {
                assert_eq!(got, id);
                assert_eq!(*r, reason);
            }
            other => panic!("list reports {other:?} for corrupt {id}"),
        }
        // Reported, not deleted.
        assert!(store.raw_tree().contains_key(id.as_bytes()).unwrap());
        reason
    }

    #[test]
    fn round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let store = GainStore::open(dir.path()).unwrap();
        assert!(store.is_empty());
        assert_eq!(store.get(&id(1)).unwrap(), None);
        assert!(!store.contains(&id(1)).unwrap());
        for (n, len) in [(1, 0), (2, 1), (3, 4096), (4, 70_000)] {
            assert_eq!(
                store.put(&id(n), &payload(n, len)).unwrap(),
                PutOutcome::Inserted
            );
        }
        for (n, len) in [(1, 0), (2, 1), (3, 4096), (4, 70_000)] {
            assert_eq!(store.get(&id(n)).unwrap(), Some(payload(n, len)));
            assert!(store.contains(&id(n)).unwrap());
        }
        assert_eq!(store.len(), 4);
        let entries = store.list().unwrap();
        assert_eq!(entries.len(), 4);
        for e in &entries {
            let n = (1..=4).find(|n| e.key == RecordKey::Id(id(*n))).unwrap();
            let len = [0, 1, 4096, 70_000][n as usize - 1];
            assert_eq!(e.status.as_ref().unwrap().payload_len, len);
        }
        // Stored as header + payload under the raw id.
        let raw = store.raw_tree().get(id(3).as_bytes()).unwrap().unwrap();
        assert_eq!(raw.len(), HEADER_LEN + 4096);
    }

    #[test]
    fn reopen_persists() {
        let dir = tempfile::tempdir().unwrap();
        {
            let store = GainStore::open(dir.path()).unwrap();
            store.put(&id(1), b"first").unwrap();
            store.put(&id(2), &payload(2, 10_000)).unwrap();
        }
        let store = GainStore::open(dir.path()).unwrap();
        assert_eq!(store.get(&id(1)).unwrap().as_deref(), Some(&b"first"[..]));
        assert_eq!(store.get(&id(2)).unwrap(), Some(payload(2, 10_000)));
        assert_eq!(store.len(), 2);
    }

    #[test]
    fn immediate_reopen_waits_for_the_lock() {
        let dir = tempfile::tempdir().unwrap();
        for n in 0..30 {
            let store = GainStore::open(dir.path()).unwrap();
            store.put(&id(n), &payload(n, 100)).unwrap();
            assert_eq!(store.len(), n as usize + 1);
        }
    }

    #[test]
    fn second_open_while_held_reports_locked() {
        let dir = tempfile::tempdir().unwrap();
        let _held = GainStore::open(dir.path()).unwrap();
        let err =
            GainStore::open_with_lock_wait(dir.path(), Duration::from_millis(30)).unwrap_err();
        assert!(
            matches!(&err, StoreError::Locked { path, .. } if path == dir.path()),
            "{err:?}"
        );
        assert!(err.to_string().contains("locked"), "{err}");
    }

    #[test]
    fn open_creates_nested_directory() {
        let dir = tempfile::tempdir().unwrap();
        let nested = dir.path().join("a/b/c");
        let store = GainStore::open(&nested).unwrap();
        store.put(&id(1), b"x").unwrap();
        assert!(nested.is_dir());
    }

    #[test]
    fn open_fails_cleanly_on_a_file() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("not-a-dir");
        std::fs::write(&file, b"x").unwrap();
        let err = GainStore::open(&file).unwrap_err();
        assert!(matches!(err, StoreError::Io { .. }), "{err:?}");
    }

    #[test]
    fn overwrite_semantics() {
        let dir = tempfile::tempdir().unwrap();
        let store = GainStore::open(dir.path()).unwrap();
        let p = payload(7, 2000);
        assert_eq!(store.put(&id(7), &p).unwrap(), PutOutcome::Inserted);
        assert_eq!(store.put(&id(7), &p).unwrap(), PutOutcome::Unchanged);
        assert_eq!(store.get(&id(7)).unwrap(), Some(p));
        assert_eq!(store.len(), 1);
        // A different payload under the same id replaces the record.
        assert_eq!(store.put(&id(7), b"other").unwrap(), PutOutcome::Replaced);
        assert_eq!(store.get(&id(7)).unwrap().as_deref(), Some(&b"other"[..]));
        assert_eq!(store.len(), 1);
    }

    #[test]
    fn flipped_byte_is_reported_not_served() {
        let dir = tempfile::tempdir().unwrap();
        let store = GainStore::open(dir.path()).unwrap();
        store.put(&id(1), &payload(1, 5000)).unwrap();
        store.put(&id(2), &payload(2, 5000)).unwrap();
        let tree = store.raw_tree();
        // One byte in the payload.
        let mut raw = tree.get(id(1).as_bytes()).unwrap().unwrap().to_vec();
        raw[HEADER_LEN + 1234] ^= 0x10;
        tree.insert(id(1).as_bytes(), raw).unwrap();
        assert!(matches!(
            assert_corrupt(&store, &id(1)),
            CorruptReason::ChecksumMismatch { .. }
        ));
        // One byte in the header's claimed id.
        let mut raw = tree.get(id(2).as_bytes()).unwrap().unwrap().to_vec();
        raw[20] ^= 0x01;
        tree.insert(id(2).as_bytes(), raw).unwrap();
        assert!(matches!(
            assert_corrupt(&store, &id(2)),
            CorruptReason::ChecksumMismatch { .. }
        ));
    }

    #[test]
    fn truncated_record_is_reported_not_served() {
        let dir = tempfile::tempdir().unwrap();
        let store = GainStore::open(dir.path()).unwrap();
        store.put(&id(1), &payload(1, 5000)).unwrap();
        store.put(&id(2), &payload(2, 5000)).unwrap();
        let tree = store.raw_tree();
        let raw = tree.get(id(1).as_bytes()).unwrap().unwrap();
        tree.insert(id(1).as_bytes(), &raw[..HEADER_LEN + 2500])
            .unwrap();
        assert_eq!(
            assert_corrupt(&store, &id(1)),
            CorruptReason::LengthMismatch {
                declared: 5000,
                actual: 2500
            }
        );
        let raw = tree.get(id(2).as_bytes()).unwrap().unwrap();
        tree.insert(id(2).as_bytes(), &raw[..20]).unwrap();
        assert_eq!(
            assert_corrupt(&store, &id(2)),
            CorruptReason::Truncated {
                len: 20,
                header: HEADER_LEN
            }
        );
        tree.insert(id(2).as_bytes(), &[][..]).unwrap();
        assert_eq!(
            assert_corrupt(&store, &id(2)),
            CorruptReason::Truncated {
                len: 0,
                header: HEADER_LEN
            }
        );
    }

    #[test]
    fn record_under_other_id_is_reported_not_served() {
        let dir = tempfile::tempdir().unwrap();
        let store = GainStore::open(dir.path()).unwrap();
        store.put(&id(1), &payload(1, 300)).unwrap();
        let tree = store.raw_tree();
        let raw = tree.get(id(1).as_bytes()).unwrap().unwrap();
        tree.insert(id(2).as_bytes(), raw).unwrap();
        assert_eq!(
            assert_corrupt(&store, &id(2)),
            CorruptReason::IdMismatch { claimed: id(1) }
        );
        // The original is untouched.
        assert_eq!(store.get(&id(1)).unwrap(), Some(payload(1, 300)));
    }

    #[test]
    fn foreign_magic_and_version_are_reported_not_served() {
        let dir = tempfile::tempdir().unwrap();
        let store = GainStore::open(dir.path()).unwrap();
        let tree = store.raw_tree();
        let mut garbage = b"NOTDSAS!".to_vec();
        garbage.extend((0..200u8).map(|b| b.wrapping_mul(17)));
        tree.insert(id(1).as_bytes(), garbage).unwrap();
        assert_eq!(
            assert_corrupt(&store, &id(1)),
            CorruptReason::BadMagic {
                found: *b"NOTDSAS!"
            }
        );
        store.put(&id(2), b"v1 payload").unwrap();
        let mut raw = tree.get(id(2).as_bytes()).unwrap().unwrap().to_vec();
        raw[8..12].copy_from_slice(&99u32.to_le_bytes());
        tree.insert(id(2).as_bytes(), raw).unwrap();
        assert_eq!(
            assert_corrupt(&store, &id(2)),
            CorruptReason::UnsupportedVersion { version: 99 }
        );
    }

    #[test]
    fn foreign_key_is_listed_and_removable() {
        let dir = tempfile::tempdir().unwrap();
        let store = GainStore::open(dir.path()).unwrap();
        store.put(&id(1), b"ok").unwrap();
        store.raw_tree().insert(b"short key", b"junk").unwrap();
        let entries = store.list().unwrap();
        assert_eq!(entries.len(), 2);
        let foreign = entries
            .iter()
            .find(|e| e.key == RecordKey::Foreign(b"short key".to_vec()))
            .unwrap();
        assert!(foreign.key.id().is_none());
        assert!(matches!(
            &foreign.status,
            Err(StoreError::ForeignKey { key }) if key == b"short key"
        ));
        assert!(store.remove_key(&foreign.key).unwrap());
        assert_eq!(store.len(), 1);
        assert_eq!(store.get(&id(1)).unwrap().as_deref(), Some(&b"ok"[..]));
    }

    #[test]
    fn corrupt_record_survives_reopen_until_removed_or_repaired() {
        let dir = tempfile::tempdir().unwrap();
        {
            let store = GainStore::open(dir.path()).unwrap();
            store.put(&id(1), b"one").unwrap();
            store.put(&id(2), b"two").unwrap();
            let raw = store.raw_tree().get(id(1).as_bytes()).unwrap().unwrap();
            store
                .raw_tree()
                .insert(id(1).as_bytes(), &raw[..raw.len() - 1])
                .unwrap();
            let raw = store.raw_tree().get(id(2).as_bytes()).unwrap().unwrap();
            store
                .raw_tree()
                .insert(id(2).as_bytes(), &raw[..raw.len() - 1])
                .unwrap();
            store.flush().unwrap();
        }
        let store = GainStore::open(dir.path()).unwrap();
        assert_corrupt(&store, &id(1));
        assert_corrupt(&store, &id(2));
        // The operator drops one ...
        assert!(store.remove(&id(1)).unwrap());
        assert!(!store.remove(&id(1)).unwrap());
        assert_eq!(store.get(&id(1)).unwrap(), None);
        // ... and a fresh put repairs the other.
        assert_eq!(store.put(&id(2), b"two").unwrap(), PutOutcome::Replaced);
        assert_eq!(store.get(&id(2)).unwrap().as_deref(), Some(&b"two"[..]));
        assert_eq!(store.len(), 1);
        assert!(store.list().unwrap().iter().all(|e| e.status.is_ok()));
    }

    #[test]
    fn error_messages_name_the_problem() {
        let e = StoreError::Corrupt {
            id: id(1),
            reason: CorruptReason::BadMagic {
                found: *b"NOTDSAS!",
            },
        };
        let msg = e.to_string();
        assert!(
            msg.contains(&id(1).to_hex()) && msg.contains("magic"),
            "{msg}"
        );
        let e = StoreError::from("xyz".parse::<GainSetId>().unwrap_err());
        assert!(e.to_string().contains("invalid gain-set id"), "{e}");
    }
}
