//! The 64-bit checksum every file and message of throng carries (weights, checkpoints,
//! replay snapshots).
//!
//! Not cryptographic: it detects truncation, bit flips and mix-ups. Little-endian 64-bit words
//! are folded in by a bijective step (xor, odd multiply, rotate), so changing any single word
//! always changes the result; the length is folded in last, so a truncated input differs from
//! the whole. [`Checksum`] computes it over data arriving in pieces (a file being streamed).

use crate::seed::mix64;

const START: u64 = 0x243f_6a88_85a3_08d3;

fn fold(h: u64, word: u64) -> u64 {
    (h ^ word)
        .wrapping_mul(0x0000_0100_0000_01b3)
        .rotate_left(29)
}

/// A checksum being computed over data fed in pieces of any size.
#[derive(Debug, Clone)]
pub struct Checksum {
    h: u64,
    pending: [u8; 8],
    pending_len: usize,
    len: u64,
}

impl Default for Checksum {
    fn default() -> Self {
        Self {
            h: START,
            pending: [0; 8],
            pending_len: 0,
            len: 0,
        }
    }
}

impl Checksum {
    /// Feeds `bytes`.
    pub fn update(&mut self, mut bytes: &[u8]) {
        self.len += bytes.len() as u64;
        if self.pending_len > 0 {
            let take = (8 - self.pending_len).min(bytes.len());
            self.pending[self.pending_len..self.pending_len + take].copy_from_slice(&bytes[..take]);
            self.pending_len += take;
            bytes = &bytes[take..];
            if self.pending_len < 8 {
                return;
            }
            self.h = fold(self.h, u64::from_le_bytes(self.pending));
            self.pending_len = 0;
        }
        let mut chunks = bytes.chunks_exact(8);
        for chunk in &mut chunks {
            let mut word = [0u8; 8];
            word.copy_from_slice(chunk);
            self.h = fold(self.h, u64::from_le_bytes(word));
        }
        let rest = chunks.remainder();
        self.pending[..rest.len()].copy_from_slice(rest);
        self.pending_len = rest.len();
    }

    /// The checksum of everything fed.
    pub fn finish(&self) -> u64 {
        let mut h = self.h;
        if self.pending_len > 0 {
            let mut word = [0u8; 8];
            word[..self.pending_len].copy_from_slice(&self.pending[..self.pending_len]);
            h = fold(h, u64::from_le_bytes(word));
        }
        mix64(h ^ self.len)
    }
}

/// Checksum of `bytes`.
pub fn checksum(bytes: &[u8]) -> u64 {
    let mut c = Checksum::default();
    c.update(bytes);
    c.finish()
}

/// Checksum of the little-endian bytes of `values` (the same as `checksum` of those bytes),
/// without materialising the bytes.
pub fn checksum_f32(values: &[f32]) -> u64 {
    let mut h = START;
    let mut pairs = values.chunks_exact(2);
    for pair in &mut pairs {
        h = fold(
            h,
            u64::from(pair[0].to_bits()) | (u64::from(pair[1].to_bits()) << 32),
        );
    }
    if let [last] = pairs.remainder() {
        h = fold(h, u64::from(last.to_bits()));
    }
    mix64(h ^ (values.len() * 4) as u64)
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
