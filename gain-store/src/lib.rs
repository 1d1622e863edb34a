//! dsas-gain-store: a content-addressed, versioned, checksummed cache of
//! synthesised gain sets on [sled](https://docs.rs/sled/0.34.7).
//!
//! The crate knows nothing of gRPC or of the control mathematics (it takes
//! only the id type from `dsas-control`): a payload is opaque bytes (the
//! server stores an encoded protobuf `GainSet`).
//!
//! ```
//! use dsas_gain_store::{GainSetId, GainStore};
//!
//! # fn main() -> Result<(), dsas_gain_store::StoreError> {
//! # let dir = tempfile::tempdir().unwrap();
//! let store = GainStore::open(dir.path().join("gains"))?;
//! let id = GainSetId::derive("lqr-sdp/1.0.0", b"canonical problem bytes");
//! store.put(&id, b"encoded GainSet")?; // durable once this returns Ok
//! assert_eq!(store.get(&id)?.as_deref(), Some(&b"encoded GainSet"[..]));
//! assert_eq!(id.to_hex().parse::<GainSetId>()?, id);
//! # Ok(())
//! # }
//! ```
//!
//! # Ids
//!
//! A [`GainSetId`] is the SHA-256 of a domain-separation tag
//! ([`ID_DOMAIN_TAG`]), the synthesis algorithm version string and the
//! caller's canonical problem bytes, each preceded by its length as a
//! little-endian `u64`, so the encoding is unambiguous. Its lowercase hex form
//! (64 characters) is the public gain-set id.
//!
//! # Record format (version 1)
//!
//! Each gain set is one value in the sled tree `dsas-gain-sets`, keyed by the
//! 32 raw id bytes. The value is a 56-byte header followed by the payload;
//! integers are little-endian:
//!
//! | offset | size | field                                              |
//! |-------:|-----:|----------------------------------------------------|
//! |      0 |    8 | magic `DSASGAIN` ([`RECORD_MAGIC`])                |
//! |      8 |    4 | record format version, `u32` = 1                   |
//! |     12 |   32 | the id the record claims to be                     |
//! |     44 |    8 | payload length, `u64`                              |
//! |     52 |    4 | CRC-32 (IEEE) of bytes 0..52 followed by the payload |
//! |     56 |    n | payload                                            |
//!
//! On every read ([`GainStore::get`], [`GainStore::contains`],
//! [`GainStore::list`], and the comparison inside [`GainStore::put`]) the
//! record is verified in this order: long enough for a header, magic, format
//! version, payload length, checksum, claimed id equal to the key.
//!
//! # Durability contract
//!
//! [`GainStore::put`] inserts the record and then calls sled's `flush`, which
//! writes out its buffers and fsyncs, before it returns. So an `Ok` from
//! `put` means the record survives a crash of the process (and, as far as
//! the disk honours fsync, of the machine). A `put` that has not returned
//! `Ok` when the process dies may or may not be there afterwards, but sled
//! applies an insert whole or not at all, and the record checksum catches
//! anything else: what the store serves is never half-written.
//! [`GainStore::remove`] flushes too. The integration test `tests/crash.rs`
//! checks this by SIGKILLing a writer process over and over.
//!
//! # Corrupt and foreign records
//!
//! A record that fails verification is never returned as a payload. `get`
//! and `contains` return [`StoreError::Corrupt`] with the id and a
//! [`CorruptReason`]; `list` returns it as an entry whose status is that
//! error (a key that is not 32 bytes long is reported as
//! [`StoreError::ForeignKey`]). Nothing is deleted silently: the record stays
//! until an operator, or the server after reporting it, calls
//! [`GainStore::remove`] (or [`GainStore::remove_key`]), or a `put` of the
//! same id replaces it. No input bytes make the crate panic.
//!
//! # Manifest and integrity check
//!
//! sled recovers a damaged log by dropping everything after the first bad entry, so records can
//! vanish without any record checksum failing. Beside the database the store keeps a `manifest`
//! file: one line per acknowledged put (id, record CRC-32, length) or removal, appended and fsynced
//! in an order that makes a crash leave at worst an *unlisted* record, never a *missing* one.
//! [`GainStore::open_with`] reads every record, verifies it, compares the database with the manifest
//! and returns an [`IntegrityReport`] (records missing, records damaged, unreadable manifest lines).
//! With [`StoreOptions::strict`] a report that is not clean is [`StoreError::Integrity`] and nothing
//! is touched; otherwise the old manifest is kept as `manifest.damaged-<unix seconds>` and a new one
//! lists what the database holds. A deleted manifest cannot be checked against
//! ([`IntegrityReport::manifest_found`] is then false).
//!
//! # Bounds
//!
//! [`StoreLimits`] bound the records and bytes held; past them a put evicts the least recently used
//! records (recency is that of this process's gets and puts; at open, key order). The
//! [`StoreOptions::on_evict`] hook and [`GainStore::evictions`] count them.

#![warn(missing_docs)]

mod error;
mod manifest;
mod record;
mod store;

/// The id type is `dsas-control`'s ([`dsas_control::id`]), re-exported: the store's keys.
pub use dsas_control::id::{GainSetId, ParseIdError, ID_DOMAIN_TAG, ID_HEX_LEN, ID_LEN};
pub use error::{CorruptReason, StoreError};
pub use record::{HEADER_LEN, RECORD_FORMAT_VERSION, RECORD_MAGIC};
pub use store::{
    EvictHook, GainStore, IntegrityReport, ListEntry, PutOutcome, RecordInfo, RecordKey,
    StoreLimits, StoreOptions, DEFAULT_LOCK_WAIT,
};
