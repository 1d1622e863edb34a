//! The deterministic workload of the crash writer, shared with
//! `tests/crash.rs` (which includes this file by path) so that the test can
//! recompute the exact id and payload of every record the writer may write.

use dsas_gain_store::GainSetId;

/// Algorithm version string the crash workload derives its ids with.
pub(crate) const ALGORITHM: &str = "dsas-gain-store/crash-writer/1";

/// Smallest and largest payload sizes.
pub(crate) const MIN_PAYLOAD: usize = 1024;
pub(crate) const MAX_PAYLOAD: usize = 64 * 1024;

/// Id of record number `index`.
pub(crate) fn id(index: u64) -> GainSetId {
    GainSetId::derive(ALGORITHM, &index.to_le_bytes())
}

/// Payload of record number `index`: SplitMix64 output seeded by the index,
/// between [`MIN_PAYLOAD`] and [`MAX_PAYLOAD`] bytes long.
pub(crate) fn payload(index: u64) -> Vec<u8> {
    let mut state = index ^ 0x5eed_c0de_d5a5_0001_u64;
    let span = (MAX_PAYLOAD - MIN_PAYLOAD + 1) as u64;
    let len = MIN_PAYLOAD + (splitmix64(&mut state) % span) as usize;
    let mut out = Vec::with_capacity(len + 8);
    while out.len() < len {
        out.extend_from_slice(&splitmix64(&mut state).to_le_bytes());
    }
    out.truncate(len);
    out
}

fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}
