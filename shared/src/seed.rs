//! Seeds and the random number generator every process uses.
//!
//! One run seed splits into independent streams by [`derive()`]: a stream is named by a
//! [`Stream`] tag and a few numbers (actor id, env id, episode number, …), so an episode is a
//! pure function of (seed, actor, env, episode, policy) and no process shares a stream with
//! another. [`Rng`] is xoshiro256++ seeded through SplitMix64; its whole state is four `u64`s,
//! so checkpoints and snapshots can store it and resume the exact sequence.

use serde::{Deserialize, Serialize};

/// What a derived seed is for. The discriminant is mixed into the seed, so two purposes never
/// share a stream even with the same numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub enum Stream {
    /// An environment's episode: scenario layout, pedestrians, laser noise.
    Episode = 1,
    /// An actor's exploration (ε-greedy draws, Ornstein–Uhlenbeck noise).
    Exploration = 2,
    /// The learner's network initialisation.
    NetworkInit = 3,
    /// The replay server's sampler.
    Sampler = 4,
    /// Evaluation episodes (apart from training episodes).
    Evaluation = 5,
    /// The identity of an episode's scans (see `wire::Observation::scan_ids`).
    ScanIds = 6,
    /// TD3's target-policy smoothing noise on the learner.
    TargetSmoothing = 7,
    /// Which episodes of an actor review an earlier curriculum stage.
    Curriculum = 8,
}

/// SplitMix64's finaliser: a bijective 64-bit mix.
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The seed of stream `stream` with coordinates `parts` (e.g. `[actor, env, episode]`) under
/// the run seed.
pub fn derive(run_seed: u64, stream: Stream, parts: &[u64]) -> u64 {
    let mut h = mix64(run_seed ^ 0x9e37_79b9_7f4a_7c15);
    h = mix64(h ^ (stream as u64).wrapping_mul(0xd6e8_feb8_6659_fd93));
    for (i, &p) in parts.iter().enumerate() {
        h = mix64(h ^ p.wrapping_add((i as u64 + 1).wrapping_mul(0x9e37_79b9_7f4a_7c15)));
    }
    h
}

/// xoshiro256++ (Blackman & Vigna): fast, 256 bits of state, good statistical quality.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Rng {
    s: [u64; 4],
}

impl Rng {
    /// A generator whose state is filled from `seed` by SplitMix64.
    pub fn new(seed: u64) -> Self {
        let mut x = seed;
        let mut next = || {
            x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
            mix64(x)
        };
        let s = [next(), next(), next(), next()];
        Self { s }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1) with 53 bits of precision.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [low, high).
    pub fn range(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.uniform()
    }

    /// Uniform integer in [0, n); `n` must be positive. Lemire's multiply-shift, whose bias
    /// (below n / 2^64) is irrelevant at our sizes.
    pub fn below(&mut self, n: u64) -> u64 {
        ((u128::from(self.next_u64()) * u128::from(n)) >> 64) as u64
    }

    /// A standard normal draw (Box–Muller; the second value is discarded to keep the state
    /// a plain four words).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(); // in (0, 1], so the log is finite
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        self.uniform() < p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derived_seeds_are_distinct_per_stream_and_coordinates() {
        let mut seen = std::collections::HashSet::new();
        for stream in [Stream::Episode, Stream::Exploration, Stream::Sampler] {
            for actor in 0..4 {
                for env in 0..4 {
                    for episode in 0..8 {
                        assert!(seen.insert(derive(7, stream, &[actor, env, episode])));
                    }
                }
            }
        }
        // Order of the coordinates matters: (1, 2) and (2, 1) are different streams.
        assert_ne!(
            derive(7, Stream::Episode, &[1, 2]),
            derive(7, Stream::Episode, &[2, 1])
        );
        // A different run seed gives a different seed for the same coordinates.
        assert_ne!(
            derive(7, Stream::Episode, &[0]),
            derive(8, Stream::Episode, &[0])
        );
    }

    #[test]
    fn derivation_is_stable_across_builds() {
        // Pinned values: changing the derivation would silently change every seeded run.
        assert_eq!(derive(1, Stream::Episode, &[0, 0, 0]), 0x6c_eaf1_a730_a80d);
        let mut rng = Rng::new(42);
        assert_eq!(rng.next_u64(), 0xd076_4d4f_4476_689f);
        assert_eq!(rng.next_u64(), 0x519e_4174_576f_3791);
    }

    #[test]
    fn uniform_and_normal_have_the_right_moments() {
        let mut rng = Rng::new(3);
        let n = 200_000;
        let (mut su, mut sn, mut sn2) = (0.0, 0.0, 0.0);
        for _ in 0..n {
            let u = rng.uniform();
            assert!((0.0..1.0).contains(&u));
            su += u;
            let z = rng.normal();
            sn += z;
            sn2 += z * z;
        }
        let n = n as f64;
        assert!((su / n - 0.5).abs() < 0.005);
        assert!((sn / n).abs() < 0.01);
        assert!((sn2 / n - 1.0).abs() < 0.02);
    }

    #[test]
    fn below_stays_in_range_and_covers_it() {
        let mut rng = Rng::new(5);
        let mut counts = [0u32; 7];
        for _ in 0..70_000 {
            counts[rng.below(7) as usize] += 1;
        }
        assert!(
            counts.iter().all(|&c| (9_000..11_000).contains(&c)),
            "{counts:?}"
        );
    }
}
