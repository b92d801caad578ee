//! The 64-bit checksum every file and message of throng carries (weights, checkpoints,
//! replay snapshots, policy files): XXH3-64 (xxhash-rust), a maintained, fast, well-studied
//! non-cryptographic hash. It detects truncation, bit flips and mix-ups, not tampering.
//! [`Checksum`] computes it over data arriving in pieces (a file being streamed).

use xxhash_rust::xxh3::Xxh3;

/// A checksum being computed over data fed in pieces of any size.
#[derive(Clone, Default)]
pub struct Checksum {
    hasher: Xxh3,
}

impl std::fmt::Debug for Checksum {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Checksum").finish_non_exhaustive()
    }
}

impl Checksum {
    /// Feeds `bytes`.
    pub fn update(&mut self, bytes: &[u8]) {
        self.hasher.update(bytes);
    }

    /// The checksum of everything fed.
    pub fn finish(&self) -> u64 {
        self.hasher.digest()
    }
}

/// Checksum of `bytes`.
pub fn checksum(bytes: &[u8]) -> u64 {
    xxhash_rust::xxh3::xxh3_64(bytes)
}

/// Checksum of the little-endian bytes of `values` (the same as `checksum` of those bytes),
/// converted a block at a time on the stack rather than materialised.
pub fn checksum_f32(values: &[f32]) -> u64 {
    const BLOCK: usize = 1024;
    let mut c = Checksum::default();
    let mut buffer = [0u8; BLOCK * 4];
    for block in values.chunks(BLOCK) {
        for (bytes, v) in buffer.chunks_exact_mut(4).zip(block) {
            bytes.copy_from_slice(&v.to_le_bytes());
        }
        c.update(&buffer[..block.len() * 4]);
    }
    c.finish()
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
    fn streaming_in_any_pieces_gives_the_one_shot_checksum() {
        let bytes: Vec<u8> = (0..1000u32).map(|i| (i * 31 % 251) as u8).collect();
        let whole = checksum(&bytes);
        for piece in [1, 3, 7, 8, 9, 64, 999] {
            let mut c = Checksum::default();
            for chunk in bytes.chunks(piece) {
                c.update(chunk);
            }
            assert_eq!(c.finish(), whole, "pieces of {piece}");
        }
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
        let mut padded = bytes.clone();
        padded.push(0);
        assert_ne!(checksum(&padded), whole);
    }
}
