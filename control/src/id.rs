//! Content-addressed gain-set identifiers: the SHA-256 of an algorithm version and a problem's canonical
//! bytes ([`crate::canonical`]). The gain store keys its records by them and the wire carries their hex
//! form; `dsas_proto::gain_set_id` is the one derivation of a problem's id.

use std::fmt;
use std::str::FromStr;

use sha2::{Digest, Sha256};

/// Domain-separation tag hashed in front of every id derivation, so that a
/// gain-set id can never collide with a SHA-256 of the same bytes computed
/// for some other purpose. Changing it changes every id.
pub const ID_DOMAIN_TAG: &[u8] = b"dsas-gain-store/gain-set-id/v1";

/// Number of bytes in a [`GainSetId`].
pub const ID_LEN: usize = 32;

/// Number of characters in the hex form of a [`GainSetId`].
pub const ID_HEX_LEN: usize = 2 * ID_LEN;

/// The 32-byte content address of a gain set.
///
/// It is the SHA-256 of
///
/// ```text
/// u64le(len(tag))   || tag                 (tag = ID_DOMAIN_TAG)
/// u64le(len(algo))  || algorithm_version   (UTF-8 bytes)
/// u64le(len(canon)) || canonical           (caller's canonical problem bytes)
/// ```
///
/// Every field carries a length prefix, so no two distinct
/// `(algorithm_version, canonical)` pairs share a hash input. The lowercase
/// hex form ([`GainSetId::to_hex`], also `Display`) is the public gain-set id.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct GainSetId([u8; ID_LEN]);

impl GainSetId {
    /// Derives the id of the gain set that synthesis algorithm
    /// `algorithm_version` produces for the problem whose canonical encoding
    /// is `canonical`.
    pub fn derive(algorithm_version: &str, canonical: &[u8]) -> Self {
        let mut hasher = Sha256::new();
        for field in [ID_DOMAIN_TAG, algorithm_version.as_bytes(), canonical] {
            hasher.update((field.len() as u64).to_le_bytes());
            hasher.update(field);
        }
        GainSetId(hasher.finalize().into())
    }

    /// Wraps raw id bytes (for example a key read back from the store).
    pub const fn from_bytes(bytes: [u8; ID_LEN]) -> Self {
        GainSetId(bytes)
    }

    /// The raw 32 bytes.
    pub const fn as_bytes(&self) -> &[u8; ID_LEN] {
        &self.0
    }

    /// Lowercase hex, always 64 characters.
    pub fn to_hex(&self) -> String {
        hex::encode(self.0)
    }

    /// Parses the 64-character hex form. Upper- and lowercase digits are both
    /// accepted; [`to_hex`](Self::to_hex) always produces lowercase.
    pub fn parse_hex(s: &str) -> Result<Self, ParseIdError> {
        if s.len() != ID_HEX_LEN {
            return Err(ParseIdError::WrongLength { len: s.len() });
        }
        if let Some((index, ch)) = s.char_indices().find(|(_, c)| !c.is_ascii_hexdigit()) {
            return Err(ParseIdError::BadChar { index, ch });
        }
        let mut bytes = [0u8; ID_LEN];
        // Cannot fail: the length and every character were checked above.
        hex::decode_to_slice(s, &mut bytes)
            .map_err(|_| ParseIdError::WrongLength { len: s.len() })?;
        Ok(GainSetId(bytes))
    }
}

impl TryFrom<&[u8]> for GainSetId {
    type Error = ParseIdError;

    /// Accepts exactly 32 raw bytes.
    fn try_from(bytes: &[u8]) -> Result<Self, Self::Error> {
        <[u8; ID_LEN]>::try_from(bytes)
            .map(GainSetId)
            .map_err(|_| ParseIdError::WrongByteLength { len: bytes.len() })
    }
}

impl FromStr for GainSetId {
    type Err = ParseIdError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::parse_hex(s)
    }
}

impl fmt::Display for GainSetId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.to_hex())
    }
}

impl fmt::Debug for GainSetId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "GainSetId({})", self.to_hex())
    }
}

/// Why a string (or byte slice) is not a gain-set id.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ParseIdError {
    /// The hex string does not have exactly 64 bytes.
    #[error("a gain-set id is {ID_HEX_LEN} hex digits, got {len} bytes")]
    WrongLength {
        /// Length of the input in bytes.
        len: usize,
    },
    /// The hex string has the right length but a character that is not a hex digit.
    #[error("a gain-set id is {ID_HEX_LEN} hex digits, found {ch:?} at byte {index}")]
    BadChar {
        /// Byte offset of the offending character.
        index: usize,
        /// The offending character.
        ch: char,
    },
    /// A raw id is not exactly 32 bytes long.
    #[error("a raw gain-set id is {ID_LEN} bytes, got {len}")]
    WrongByteLength {
        /// Length of the input in bytes.
        len: usize,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    // Expected values computed once, independently of this code, with the
    // shell (u64 little-endian length prefixes written as octal escapes;
    // 036 = 30 = len(tag), 015 = 13, 007 = 7):
    //
    // printf '\036\000\000\000\000\000\000\000dsas-gain-store/gain-set-id/v1'\
    // '\015\000\000\000\000\000\000\000lqr-sdp/1.0.0'\
    // '\007\000\000\000\000\000\000\000problem' | sha256sum
    const KNOWN_HEX: &str = "66121338fa548fe47ba9b4f71096543b46066855b514caf3d9cd3b6692ad639a";
    // printf '\036\000\000\000\000\000\000\000dsas-gain-store/gain-set-id/v1'\
    // '\000\000\000\000\000\000\000\000\000\000\000\000\000\000\000\000' | sha256sum
    const EMPTY_HEX: &str = "a2e3f025818f3d714f478a01e66404c92f4c99aed9d43561c2efc68146055db5";

    #[test]
    fn id_is_stable_for_known_input() {
        let id = GainSetId::derive("lqr-sdp/1.0.0", b"problem");
        assert_eq!(id.to_hex(), KNOWN_HEX);
        assert_eq!(id.to_string(), KNOWN_HEX);
        assert_eq!(GainSetId::derive("", b"").to_hex(), EMPTY_HEX);
    }

    #[test]
    fn id_input_encoding_is_unambiguous() {
        let a = GainSetId::derive("ab", b"c");
        let b = GainSetId::derive("a", b"bc");
        let c = GainSetId::derive("abc", b"");
        assert_ne!(a, b);
        assert_ne!(a, c);
        assert_ne!(b, c);
        assert_ne!(GainSetId::derive("v1", b"x"), GainSetId::derive("v2", b"x"));
    }

    #[test]
    fn hex_round_trip() {
        let id = GainSetId::derive("lqr-sdp/1.0.0", b"problem");
        let hex = id.to_hex();
        assert_eq!(hex.len(), ID_HEX_LEN);
        assert!(hex
            .chars()
            .all(|c| c.is_ascii_digit() || ('a'..='f').contains(&c)));
        assert_eq!(GainSetId::parse_hex(&hex), Ok(id));
        assert_eq!(hex.parse::<GainSetId>(), Ok(id));
        assert_eq!(hex.to_uppercase().parse::<GainSetId>(), Ok(id));
        assert_eq!(GainSetId::try_from(&id.as_bytes()[..]), Ok(id));
        assert_eq!(GainSetId::from_bytes(*id.as_bytes()), id);
    }

    #[test]
    fn bad_hex_ids_are_rejected_with_clear_errors() {
        assert_eq!(
            "".parse::<GainSetId>(),
            Err(ParseIdError::WrongLength { len: 0 })
        );
        assert_eq!(
            KNOWN_HEX[..63].parse::<GainSetId>(),
            Err(ParseIdError::WrongLength { len: 63 })
        );
        assert_eq!(
            format!("{KNOWN_HEX}0").parse::<GainSetId>(),
            Err(ParseIdError::WrongLength { len: 65 })
        );
        let mut bad = KNOWN_HEX.to_string();
        bad.replace_range(10..11, "g");
        assert_eq!(
            bad.parse::<GainSetId>(),
            Err(ParseIdError::BadChar { index: 10, ch: 'g' })
        );
        // 32 two-byte characters are 64 bytes but not hex.
        let wide = "é".repeat(32);
        assert_eq!(
            wide.parse::<GainSetId>(),
            Err(ParseIdError::BadChar { index: 0, ch: 'é' })
        );
        let spaced = format!(" {}", &KNOWN_HEX[1..]);
        assert_eq!(
            spaced.parse::<GainSetId>(),
            Err(ParseIdError::BadChar { index: 0, ch: ' ' })
        );
        assert_eq!(
            GainSetId::try_from(&[0u8; 31][..]),
            Err(ParseIdError::WrongByteLength { len: 31 })
        );
        let msg = ParseIdError::WrongLength { len: 63 }.to_string();
        assert!(msg.contains("64 hex digits") && msg.contains("63"), "{msg}");
    }
}
