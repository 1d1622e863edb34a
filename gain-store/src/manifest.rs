//! The manifest: a file beside the sled database that lists every record the store has acknowledged,
//! with its checksum, so that [`crate::GainStore::open_with`] can tell a record that sled lost (sled
//! drops everything after a damaged log entry, so the record checksums alone never see the loss) from
//! one that was never written.
//!
//! Format: a text file `manifest`, first line [`HEADER`], then one line per event, appended and
//! fsynced after the database itself was flushed (puts) or before it is changed (removals):
//!
//! ```text
//! + <64 hex id> <8 hex CRC-32 of the record> <record bytes>
//! - <64 hex id>
//! ```
//!
//! Ordering makes every crash err on the side of "unlisted" (a record the database holds that the
//! manifest does not name: harmless, it is added at the next open), never on "missing". A last line
//! without its newline is the torn append of a crash and is ignored; any other line that does not parse
//! is counted as damage. At each open the file is rewritten (temporary file, fsync, rename) to what the
//! database holds.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use dsas_control::id::GainSetId;

/// The first line of a manifest.
pub(crate) const HEADER: &str = "dsas-gain-store-manifest/1";

/// The manifest's file name inside the store directory.
pub(crate) const FILE_NAME: &str = "manifest";

/// What one record is expected to be.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Expected {
    pub(crate) crc: u32,
    pub(crate) len: u64,
}

/// A manifest read back.
#[derive(Debug, Default)]
pub(crate) struct Parsed {
    /// Whether the file existed.
    pub(crate) present: bool,
    pub(crate) records: BTreeMap<GainSetId, Expected>,
    /// Lines (the header included) that do not parse, a torn last line excepted.
    pub(crate) damaged_lines: usize,
}

pub(crate) fn path(dir: &Path) -> PathBuf {
    dir.join(FILE_NAME)
}

/// Reads the manifest of `dir` (absent: `present == false`).
pub(crate) fn read(dir: &Path) -> std::io::Result<Parsed> {
    let bytes = match std::fs::read(path(dir)) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Parsed::default()),
        Err(e) => return Err(e),
    };
    let mut out = Parsed {
        present: true,
        ..Default::default()
    };
    let text = String::from_utf8_lossy(&bytes);
    let lines: Vec<&str> = text.split('\n').collect();
    // `split` leaves an empty last element after a final newline; without one the last line is torn
    // (a crash during an append) and dropped.
    let body = lines.split_last().map_or(&lines[..0], |(_, rest)| rest);
    let mut body = body.iter();
    match body.next() {
        Some(&h) if h == HEADER => {}
        Some(_) => out.damaged_lines += 1,
        // An empty file (a crash right after creating it) or only a torn header.
        None => return Ok(out),
    }
    for line in body {
        if !apply(&mut out.records, line) {
            out.damaged_lines += 1;
        }
    }
    Ok(out)
}

fn apply(records: &mut BTreeMap<GainSetId, Expected>, line: &str) -> bool {
    let mut f = line.split(' ');
    match (f.next(), f.next(), f.next(), f.next(), f.next()) {
        (Some("+"), Some(id), Some(crc), Some(len), None) => {
            let (Ok(id), Ok(crc), Ok(len)) = (
                GainSetId::parse_hex(id),
                u32::from_str_radix(crc, 16),
                len.parse::<u64>(),
            ) else {
                return false;
            };
            records.insert(id, Expected { crc, len });
            true
        }
        (Some("-"), Some(id), None, None, None) => match GainSetId::parse_hex(id) {
            Ok(id) => {
                records.remove(&id);
                true
            }
            Err(_) => false,
        },
        _ => false,
    }
}

pub(crate) fn put_line(id: &GainSetId, e: Expected) -> String {
    format!("+ {} {:08x} {}\n", id.to_hex(), e.crc, e.len)
}

pub(crate) fn remove_line(id: &GainSetId) -> String {
    format!("- {}\n", id.to_hex())
}

/// Replaces the manifest of `dir` by one listing `records`, atomically, and returns it open for
/// appending.
pub(crate) fn rewrite<'a>(
    dir: &Path,
    records: impl IntoIterator<Item = (&'a GainSetId, Expected)>,
) -> std::io::Result<File> {
    let tmp = dir.join(format!("{FILE_NAME}.tmp"));
    {
        let mut f = File::create(&tmp)?;
        let mut text = format!("{HEADER}\n");
        for (id, e) in records {
            text.push_str(&put_line(id, e));
        }
        f.write_all(text.as_bytes())?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path(dir))?;
    // The rename itself durable.
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
    OpenOptions::new().append(true).open(path(dir))
}

/// Appends `line` and fsyncs.
pub(crate) fn append(f: &mut File, line: &str) -> std::io::Result<()> {
    f.write_all(line.as_bytes())?;
    f.sync_data()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn id(n: u8) -> GainSetId {
        GainSetId::derive("manifest-test", &[n])
    }

    #[test]
    fn round_trip_torn_last_line_and_damage() {
        let dir = tempfile::tempdir().unwrap();
        let e = Expected {
            crc: 0xdead_beef,
            len: 77,
        };
        let mut f = rewrite(dir.path(), [(&id(1), e), (&id(2), e)]).unwrap();
        append(&mut f, &put_line(&id(3), e)).unwrap();
        append(&mut f, &remove_line(&id(1))).unwrap();
        let p = read(dir.path()).unwrap();
        assert!(p.present);
        assert_eq!(p.damaged_lines, 0);
        assert_eq!(p.records.keys().copied().collect::<Vec<_>>(), {
            let mut v = vec![id(2), id(3)];
            v.sort();
            v
        });
        assert_eq!(p.records[&id(3)], e);
        // A torn append (no newline) is the crash case: ignored.
        f.write_all(b"+ 12ab").unwrap();
        let p = read(dir.path()).unwrap();
        assert_eq!((p.records.len(), p.damaged_lines), (2, 0));
        // A garbled complete line is damage.
        f.write_all(b"\nxyz\n").unwrap();
        let p = read(dir.path()).unwrap();
        assert_eq!((p.records.len(), p.damaged_lines), (2, 2));
        assert!(!read(&dir.path().join("nowhere")).unwrap().present);
    }
}
