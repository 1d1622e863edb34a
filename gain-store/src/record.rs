//! The on-disk record format: encoding and verification.

use crate::error::CorruptReason;
use dsas_control::id::{GainSetId, ID_LEN};

/// Magic bytes at the start of every record.
pub const RECORD_MAGIC: [u8; 8] = *b"DSASGAIN";

/// The record format version this build writes and reads.
pub const RECORD_FORMAT_VERSION: u32 = 1;

const MAGIC_END: usize = 8;
const VERSION_END: usize = MAGIC_END + 4;
const ID_END: usize = VERSION_END + ID_LEN;
const LEN_END: usize = ID_END + 8;
const CRC_END: usize = LEN_END + 4;

/// Size of the fixed record header in bytes.
pub const HEADER_LEN: usize = CRC_END;

/// Encodes a record for `id` around `payload`.
pub(crate) fn encode(id: &GainSetId, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
    out.extend_from_slice(&RECORD_MAGIC);
    out.extend_from_slice(&RECORD_FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(id.as_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    let crc = checksum(&out, payload);
    out.extend_from_slice(&crc.to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// Verifies a record stored under `key` and returns its payload.
///
/// Checks, in this order: header length, magic, format version, payload
/// length, CRC-32, claimed id. Never panics, whatever `bytes` hold.
pub(crate) fn verify<'a>(key: &GainSetId, bytes: &'a [u8]) -> Result<&'a [u8], CorruptReason> {
    let Some((header, payload)) = bytes.split_at_checked(HEADER_LEN) else {
        return Err(CorruptReason::Truncated {
            len: bytes.len(),
            header: HEADER_LEN,
        });
    };
    let magic: [u8; 8] = array(&header[..MAGIC_END]);
    if magic != RECORD_MAGIC {
        return Err(CorruptReason::BadMagic { found: magic });
    }
    let version = u32::from_le_bytes(array(&header[MAGIC_END..VERSION_END]));
    if version != RECORD_FORMAT_VERSION {
        return Err(CorruptReason::UnsupportedVersion { version });
    }
    let declared = u64::from_le_bytes(array(&header[ID_END..LEN_END]));
    let actual = payload.len() as u64;
    if declared != actual {
        return Err(CorruptReason::LengthMismatch { declared, actual });
    }
    let stored = u32::from_le_bytes(array(&header[LEN_END..CRC_END]));
    let computed = checksum(&header[..LEN_END], payload);
    if stored != computed {
        return Err(CorruptReason::ChecksumMismatch { stored, computed });
    }
    let claimed = GainSetId::from_bytes(array(&header[VERSION_END..ID_END]));
    if claimed != *key {
        return Err(CorruptReason::IdMismatch { claimed });
    }
    Ok(payload)
}

/// The CRC-32 a record's header carries (0 for a record too short to have one).
pub(crate) fn stored_crc(bytes: &[u8]) -> u32 {
    bytes
        .get(LEN_END..CRC_END)
        .map_or(0, |b| u32::from_le_bytes(array(b)))
}

fn checksum(header_without_crc: &[u8], payload: &[u8]) -> u32 {
    let mut hasher = crc32fast::Hasher::new();
    hasher.update(header_without_crc);
    hasher.update(payload);
    hasher.finalize()
}

/// Copies a slice whose length the caller has fixed by construction.
fn array<const N: usize>(slice: &[u8]) -> [u8; N] {
    let mut out = [0u8; N];
    out.copy_from_slice(slice);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn id() -> GainSetId {
        GainSetId::derive("test", b"record")
    }

    /// Small deterministic generator (SplitMix64) for test inputs.
    fn splitmix(state: &mut u64) -> u64 {
        *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = *state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    #[test]
    fn header_layout_is_fixed() {
        assert_eq!(HEADER_LEN, 56);
        let rec = encode(&id(), b"abc");
        assert_eq!(rec.len(), HEADER_LEN + 3);
        assert_eq!(&rec[..8], b"DSASGAIN");
        assert_eq!(&rec[8..12], &1u32.to_le_bytes());
        assert_eq!(&rec[12..44], id().as_bytes());
        assert_eq!(&rec[44..52], &3u64.to_le_bytes());
        assert_eq!(&rec[HEADER_LEN..], b"abc");
    }

    #[test]
    fn encode_verify_round_trip() {
        for payload in [&b""[..], b"x", &[0xffu8; 1000][..]] {
            let rec = encode(&id(), payload);
            assert_eq!(verify(&id(), &rec), Ok(payload));
        }
    }

    #[test]
    fn every_single_byte_change_is_detected() {
        let rec = encode(&id(), b"some gain set payload bytes");
        for pos in 0..rec.len() {
            for mask in [0x01u8, 0x80, 0xff] {
                let mut bad = rec.clone();
                bad[pos] ^= mask;
                assert!(
                    verify(&id(), &bad).is_err(),
                    "flip {mask:#x} at byte {pos} not detected"
                );
            }
        }
    }

    #[test]
    fn every_truncation_and_extension_is_detected() {
        let rec = encode(&id(), b"payload");
        for len in 0..rec.len() {
            assert!(verify(&id(), &rec[..len]).is_err(), "truncation to {len}");
        }
        let mut longer = rec.clone();
        longer.push(0);
        assert!(matches!(
            verify(&id(), &longer),
            Err(CorruptReason::LengthMismatch {
                declared: 7,
                actual: 8
            })
        ));
    }

    #[test]
    fn specific_reasons() {
        let rec = encode(&id(), b"payload");
        assert!(matches!(
            verify(&id(), &rec[..10]),
            Err(CorruptReason::Truncated {
                len: 10,
                header: 56
            })
        ));
        let mut foreign = rec.clone();
        foreign[..8].copy_from_slice(b"NOTDSAS!");
        assert_eq!(
            verify(&id(), &foreign),
            Err(CorruptReason::BadMagic {
                found: *b"NOTDSAS!"
            })
        );
        let mut future = rec.clone();
        future[8..12].copy_from_slice(&2u32.to_le_bytes());
        assert_eq!(
            verify(&id(), &future),
            Err(CorruptReason::UnsupportedVersion { version: 2 })
        );
        let mut flipped = rec.clone();
        *flipped.last_mut().unwrap() ^= 1;
        assert!(matches!(
            verify(&id(), &flipped),
            Err(CorruptReason::ChecksumMismatch { .. })
        ));
        let other = GainSetId::derive("test", b"other");
        assert_eq!(
            verify(&other, &rec),
            Err(CorruptReason::IdMismatch { claimed: id() })
        );
    }

    #[test]
    fn arbitrary_bytes_never_panic_and_never_verify() {
        let mut state = 7u64;
        for _ in 0..2000 {
            let len = (splitmix(&mut state) % 200) as usize;
            let mut bytes: Vec<u8> = (0..len).map(|_| splitmix(&mut state) as u8).collect();
            // Half of the inputs get the right magic and version so that the
            // later checks are exercised too.
            if splitmix(&mut state) & 1 == 0 && bytes.len() >= 12 {
                bytes[..8].copy_from_slice(&RECORD_MAGIC);
                bytes[8..12].copy_from_slice(&RECORD_FORMAT_VERSION.to_le_bytes());
            }
            assert!(verify(&id(), &bytes).is_err());
        }
    }
}
