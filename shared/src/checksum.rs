//! The 64-bit checksum every file and message of throng carries (weights, checkpoints,
//! replay snapshots).
//!
//! Not cryptographic: it detects truncation, bit flips and mix-ups. Words are folded in by a
//! bijective step (xor, odd multiply, rotate), so changing any single word always changes the
//! result; the length is folded in last, so a truncated input differs from the whole.

use crate::seed::mix64;

/// Checksum of `bytes`.
pub fn checksum(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0x243f_6a88_85a3_08d3;
    let mut chunks = bytes.chunks_exact(8);
    for chunk in &mut chunks {
        let mut word = [0u8; 8];
        word.copy_from_slice(chunk);
        h = fold(h, u64::from_le_bytes(word));
    }
    let rest = chunks.remainder();
    if !rest.is_empty() {
        let mut word = [0u8; 8];
        word[..rest.len()].copy_from_slice(rest);
        h = fold(h, u64::from_le_bytes(word));
    }
    mix64(h ^ bytes.len() as u64)
}

/// Checksum of the little-endian bytes of `values` (the same as `checksum` of those bytes).
pub fn checksum_f32(values: &[f32]) -> u64 {
    let mut h: u64 = 0x243f_6a88_85a3_08d3;
    let mut pairs = values.chunks_exact(2);
    for pair in &mut pairs {
        let word = u64::from(pair[0].to_bits()) | (u64::from(pair[1].to_bits()) << 32);
        h = fold(h, word);
    }
    if let [last] = pairs.remainder() {
        h = fold(h, u64::from(last.to_bits()));
    }
    mix64(h ^ (values.len() * 4) as u64)
}

fn fold(h: u64, word: u64) -> u64 {
    (h ^ word).wrapping_mul(0x0000_0100_0000_01b3).rotate_left(29)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn f32_and_byte_checksums_agree() {
        let values: Vec<f32> = (0..1001).map(|i| i as f32 * 0.37 - 5.0).collect();
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        assert_eq!(checksum_f32(&values), checksum(&bytes));
    }

    #[test]
    fn any_flipped_bit_or_truncation_changes_the_checksum() {
        let bytes: Vec<u8> = (0..64u32).map(|i| (i * 7) as u8).collect();
        let whole = checksum(&bytes);
        for i in 0..bytes.len() {
            for bit in 0..8 {
                let mut flipped = bytes.clone();
                flipped[i] ^= 1 << bit;
                assert_ne!(checksum(&flipped), whole, "byte {i} bit {bit}");
            }
        }
        for len in 0..bytes.len() {
            assert_ne!(checksum(&bytes[..len]), whole, "truncated to {len}");
        }
        // Trailing zeros are not invisible either.
        let mut padded = bytes.clone();
        padded.push(0);
        assert_ne!(checksum(&padded), whole);
    }
}
