//! The crate's error type.

use std::path::PathBuf;

use dsas_control::id::{GainSetId, ParseIdError};

/// Everything that can go wrong in this crate.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The store directory could not be created.
    #[error("cannot create gain store directory {}: {source}", path.display())]
    Io {
        /// The directory that was to be created.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The database stayed locked by another open handle (another process,
    /// or this one) for longer than the open was willing to wait.
    #[error("gain store {} is locked by another open handle: {source}", path.display())]
    Locked {
        /// The store directory.
        path: PathBuf,
        /// sled's error.
        #[source]
        source: sled::Error,
    },
    /// sled failed (I/O, its own corruption detection, ...).
    #[error("gain store database error: {0}")]
    Sled(#[from] sled::Error),
    /// The record stored under `id` is corrupt or was not written by this
    /// crate. It is never served; it stays until [`crate::GainStore::remove`]
    /// or an overwriting [`crate::GainStore::put`].
    #[error("gain set {id}: corrupt or foreign record: {reason}")]
    Corrupt {
        /// The key the record is stored under.
        id: GainSetId,
        /// What failed to verify.
        reason: CorruptReason,
    },
    /// The store's tree holds a key that is not a 32-byte id, so it cannot
    /// have been written by this crate. Only [`crate::GainStore::list`]
    /// reports it; [`crate::GainStore::remove_key`] drops it.
    #[error("gain store holds a foreign key {} ({} bytes, expected 32)", hex::encode(key), key.len())]
    ForeignKey {
        /// The raw key.
        key: Vec<u8>,
    },
    /// The manifest (the list of acknowledged records beside the database) could not be read or
    /// written.
    #[error("gain store manifest {}: {source}", path.display())]
    Manifest {
        /// The manifest file.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A strict open found records lost or damaged (see [`crate::StoreOptions::strict`]).
    #[error("gain store {} failed its integrity check: {report}", path.display())]
    Integrity {
        /// The store directory.
        path: PathBuf,
        /// What the check found.
        report: Box<crate::IntegrityReport>,
    },
    /// A gain-set id could not be parsed.
    #[error("invalid gain-set id: {0}")]
    BadId(#[from] ParseIdError),
}

/// Why a stored record failed verification.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CorruptReason {
    /// Shorter than the fixed-size header.
    #[error("record is {len} bytes, shorter than the {header}-byte header")]
    Truncated {
        /// Length of the stored value.
        len: usize,
        /// Length of the header.
        header: usize,
    },
    /// The first bytes are not this crate's magic.
    #[error("bad magic {}", hex::encode(found))]
    BadMagic {
        /// The bytes found where the magic should be.
        found: [u8; 8],
    },
    /// A record format version this build does not read.
    #[error("unsupported record format version {version}")]
    UnsupportedVersion {
        /// The version found.
        version: u32,
    },
    /// The header's payload length differs from the stored payload's.
    #[error("header declares a {declared}-byte payload, {actual} bytes are stored")]
    LengthMismatch {
        /// Payload length the header declares.
        declared: u64,
        /// Payload bytes actually present.
        actual: u64,
    },
    /// The CRC-32 over header and payload does not match.
    #[error("checksum mismatch: stored {stored:08x}, computed {computed:08x}")]
    ChecksumMismatch {
        /// CRC stored in the header.
        stored: u32,
        /// CRC computed over the stored bytes.
        computed: u32,
    },
    /// A well-formed record that claims to be a different gain set than the
    /// key it is stored under.
    #[error("record claims to be gain set {claimed}")]
    IdMismatch {
        /// The id the record's header claims.
        claimed: GainSetId,
    },
}
