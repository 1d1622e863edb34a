//! Corruption test (issue 11 item 11): the database file damaged while the store is closed (bytes
//! flipped, pages zeroed, the file truncated). sled recovers by dropping everything after the first
//! bad entry, so records vanish with no record checksum failing; the manifest must catch it. In every
//! trial, every record put is afterwards either served byte for byte, or reported (missing or
//! damaged) by the integrity check, or the open fails loudly; a strict open refuses a store whose
//! check is not clean and changes nothing.

use std::path::Path;

use dsas_gain_store::{GainSetId, GainStore, StoreError, StoreOptions};

const RECORDS: u32 = 12;

fn id(n: u32) -> GainSetId {
    GainSetId::derive("corruption-test/1", &n.to_le_bytes())
}

fn payload(n: u32) -> Vec<u8> {
    (0..4400u32)
        .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8 ^ n as u8)
        .collect()
}

#[derive(Debug, Clone, Copy)]
enum Damage {
    /// Keep this fraction (per mille) of the file.
    Truncate(u64),
    /// XOR 0xff into one byte every `stride` bytes from this fraction (per mille) on.
    Flip { from: u64, stride: usize },
    /// Zero the 4 KiB page at this fraction (per mille).
    ZeroPage(u64),
}

fn damage(db: &Path, d: Damage) {
    let mut bytes = std::fs::read(db).unwrap();
    let at = |per_mille: u64| (bytes.len() as u64 * per_mille / 1000) as usize;
    match d {
        Damage::Truncate(k) => bytes.truncate(at(k)),
        Damage::Flip { from, stride } => {
            let start = at(from);
            for i in (start..bytes.len()).step_by(stride) {
                bytes[i] ^= 0xff;
            }
        }
        Damage::ZeroPage(k) => {
            let start = at(k) / 4096 * 4096;
            let end = (start + 4096).min(bytes.len());
            bytes[start..end].fill(0);
        }
    }
    std::fs::write(db, bytes).unwrap();
}

#[test]
fn damaged_files_never_lose_records_silently() {
    let trials = [
        Damage::Truncate(0),
        Damage::Truncate(200),
        Damage::Truncate(500),
        Damage::Truncate(900),
        Damage::Truncate(990),
        Damage::Flip {
            from: 100,
            stride: 997,
        },
        Damage::Flip {
            from: 500,
            stride: 4093,
        },
        Damage::Flip {
            from: 900,
            stride: 50_000,
        },
        Damage::ZeroPage(50),
        Damage::ZeroPage(400),
        Damage::ZeroPage(800),
        Damage::ZeroPage(999),
    ];
    let (mut detected, mut refused_by_sled, mut intact) = (0, 0, 0);
    for (trial, d) in trials.iter().enumerate() {
        let dir = tempfile::tempdir().unwrap();
        {
            let store = GainStore::open(dir.path()).unwrap();
            for n in 0..RECORDS {
                store.put(&id(n), &payload(n)).unwrap();
            }
        }
        damage(&dir.path().join("db"), *d);

        let strict = GainStore::open_with(
            dir.path(),
            StoreOptions {
                strict: true,
                ..Default::default()
            },
        );
        let strict_refused = match strict {
            Ok((_, report)) => {
                assert!(report.is_clean(), "strict open with {report}");
                false
            }
            Err(StoreError::Integrity { report, .. }) => {
                assert!(!report.is_clean());
                true
            }
            Err(e) => {
                // sled itself refused the damaged log: loud, and nothing is served.
                eprintln!("trial {trial} {d:?}: sled refused: {e}");
                refused_by_sled += 1;
                continue;
            }
        };
        let (store, report) = GainStore::open_with(dir.path(), StoreOptions::default())
            .unwrap_or_else(|e| panic!("trial {trial} {d:?}: strict opened, lenient failed: {e}"));
        assert_eq!(strict_refused, !report.is_clean(), "trial {trial}");
        assert!(report.manifest_found);
        assert_eq!(report.expected, RECORDS as usize);
        for n in 0..RECORDS {
            match store.get(&id(n)) {
                Ok(Some(p)) => assert_eq!(p, payload(n), "trial {trial} {d:?}: wrong data"),
                Ok(None) => assert!(
                    report.missing.contains(&id(n)),
                    "trial {trial} {d:?}: record {n} lost silently ({report})"
                ),
                Err(StoreError::Corrupt { .. }) => assert!(
                    report.damaged.contains(&id(n)),
                    "trial {trial} {d:?}: record {n} damaged silently ({report})"
                ),
                Err(e) => panic!("trial {trial} {d:?}: {e}"),
            }
        }
        if report.is_clean() {
            intact += 1;
        } else {
            detected += 1;
        }
        eprintln!("trial {trial} {d:?}: {report}");
        drop(store);
        // A loss is reported once (the new manifest lists what is there); a damaged record stays
        // until it is replaced, and is reported again.
        let (_, again) = GainStore::open_with(dir.path(), StoreOptions::default()).unwrap();
        assert!(again.missing.is_empty(), "trial {trial}: {again}");
        assert_eq!(again.damaged, report.damaged, "trial {trial}");
        assert!(std::fs::read_dir(dir.path())
            .unwrap()
            .flatten()
            .any(|e| e.file_name().to_string_lossy().starts_with("manifest")));
    }
    eprintln!(
        "{} trials: {detected} losses detected and reported, {refused_by_sled} refused by sled, {intact} intact",
        trials.len()
    );
    assert!(
        detected > 0,
        "no trial lost anything: the test damages nothing"
    );
}

#[test]
fn a_store_is_bounded_by_records_and_bytes_and_evicts_the_least_recently_used() {
    use dsas_gain_store::StoreLimits;
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::Arc;
    let dir = tempfile::tempdir().unwrap();
    let evicted = Arc::new(AtomicUsize::new(0));
    let hook = evicted.clone();
    let (store, _) = GainStore::open_with(
        dir.path(),
        StoreOptions {
            limits: StoreLimits {
                max_records: 5,
                max_bytes: u64::MAX,
            },
            on_evict: Some(Arc::new(move |_| {
                hook.fetch_add(1, Ordering::Relaxed);
            })),
            ..Default::default()
        },
    )
    .unwrap();
    for n in 0..5 {
        store.put(&id(n), &payload(n)).unwrap();
    }
    // Record 0 used again: record 1 is now the least recently used.
    store.get(&id(0)).unwrap().unwrap();
    store.put(&id(5), &payload(5)).unwrap();
    assert_eq!(store.len(), 5);
    assert_eq!(store.get(&id(1)).unwrap(), None);
    assert!(store.get(&id(0)).unwrap().is_some());
    assert_eq!((store.evictions(), evicted.load(Ordering::Relaxed)), (1, 1));
    drop(store);
    // Evictions are in the manifest: the next open is clean.
    let (store, report) = GainStore::open_with(dir.path(), StoreOptions::default()).unwrap();
    assert!(report.is_clean(), "{report}");
    assert_eq!(report.found, 5);
    drop(store);

    // Bytes: each record is 56 + 4400 bytes; 3 fit in 14 000.
    let (store, _) = GainStore::open_with(
        dir.path(),
        StoreOptions {
            limits: StoreLimits {
                max_records: usize::MAX,
                max_bytes: 14_000,
            },
            ..Default::default()
        },
    )
    .unwrap();
    store.put(&id(9), &payload(9)).unwrap();
    assert_eq!(store.len(), 3);
    assert!(store.bytes() <= 14_000);
    assert!(
        store.get(&id(9)).unwrap().is_some(),
        "the new record is kept"
    );
    // Paging over what is left.
    let (first, next) = store.list_page(None, 2).unwrap();
    assert_eq!(first.len(), 2);
    let (rest, end) = store.list_page(next.as_ref(), 2).unwrap();
    assert_eq!((rest.len(), end), (1, None));
}
