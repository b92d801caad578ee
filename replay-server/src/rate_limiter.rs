//! The samples-per-insert rate limiter, with Reverb's `SampleToInsertRatio` semantics.
//!
//! With ratio ρ, minimum size m and error buffer e, let d = inserted·ρ − sampled. Sampling b
//! items is allowed once m items were inserted and d − b ≥ ρ·m − e; inserting n items is
//! allowed while d + n·ρ ≤ ρ·m + e. The learner therefore waits when it runs ahead of the
//! actors, and the actors (through the replay server's full transitions buffer) wait when they
//! run ahead of the learner. Below the minimum size, inserts are always allowed. ρ = 0 turns
//! the ratio off (only the minimum size holds).
//!
//! Neither side can wait forever iff the window 2e holds one insert of n and one sample of b:
//! 2e ≥ n·ρ + b. [`RateLimiter::new`] refuses configurations that break this.

use throng_shared::config::ReplayConfig;

/// Why a limiter configuration was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid rate limiter: {0}")]
pub struct LimiterError(pub String);

/// The limiter's state: what was inserted and sampled.
#[derive(Debug, Clone, PartialEq)]
pub struct RateLimiter {
    ratio: f64,
    min_size: u64,
    error_buffer: f64,
    inserted: u64,
    sampled: u64,
}

impl RateLimiter {
    /// A limiter for inserts of up to `insert_batch` and samples of up to `sample_batch`.
    pub fn new(
        config: &ReplayConfig,
        insert_batch: usize,
        sample_batch: usize,
    ) -> Result<Self, LimiterError> {
        if let Some((key, problem)) = config.limiter_problem(insert_batch, sample_batch) {
            return Err(LimiterError(format!("`replay.{key}` {problem}")));
        }
        Ok(Self {
            ratio: config.samples_per_insert,
            min_size: config.min_size as u64,
            error_buffer: config.error_buffer,
            inserted: 0,
            sampled: 0,
        })
    }

    fn diff(&self) -> f64 {
        self.inserted as f64 * self.ratio - self.sampled as f64
    }

    /// Whether `n` more items may be inserted now.
    pub fn can_insert(&self, n: usize) -> bool {
        if self.ratio == 0.0 || self.inserted < self.min_size {
            return true;
        }
        self.diff() + n as f64 * self.ratio <= self.ratio * self.min_size as f64 + self.error_buffer
    }

    /// Whether `n` items may be sampled now.
    pub fn can_sample(&self, n: usize) -> bool {
        if self.inserted < self.min_size {
            return false;
        }
        if self.ratio == 0.0 {
            return true;
        }
        self.diff() - n as f64 >= self.ratio * self.min_size as f64 - self.error_buffer
    }

    /// Records `n` inserted items.
    pub fn inserted(&mut self, n: usize) {
        self.inserted += n as u64;
    }

    /// Records `n` sampled items.
    pub fn sampled(&mut self, n: usize) {
        self.sampled += n as u64;
    }

    /// Restores the counts (after a snapshot).
    pub fn restore(&mut self, inserted: u64, sampled: u64) {
        self.inserted = inserted;
        self.sampled = sampled;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use throng_shared::config::Config;

    fn limiter(
        ratio: f64,
        min_size: usize,
        error_buffer: f64,
    ) -> Result<RateLimiter, LimiterError> {
        let mut config = Config::default().replay;
        config.samples_per_insert = ratio;
        config.min_size = min_size;
        config.error_buffer = error_buffer;
        RateLimiter::new(&config, 32, 64)
    }

    #[test]
    fn sampling_waits_for_the_minimum_size() {
        let mut l = limiter(16.0, 1000, 2000.0).unwrap();
        l.inserted(999);
        assert!(!l.can_sample(64));
        l.inserted(1);
        assert!(l.can_sample(64));
    }

    #[test]
    fn the_learner_blocks_and_is_released_at_the_documented_bound() {
        // ρ 4, m 100, e 200: sampling b allowed while 4·inserted − sampled − b ≥ 400 − 200.
        let mut l = limiter(4.0, 100, 200.0).unwrap();
        l.inserted(100); // d = 400
        let mut drawn = 0;
        while l.can_sample(64) {
            l.sampled(64);
            drawn += 64;
        }
        // The k-th sample of 64 is allowed while 400 − 64(k − 1) − 64 ≥ 200, i.e. k ≤ 3.
        assert_eq!(drawn, 192);
        // d is now 208; one more insert of 16 raises it by 64: exactly one more sample fits.
        l.inserted(16);
        assert!(l.can_sample(64));
        l.sampled(64);
        assert!(!l.can_sample(64));
    }

    #[test]
    fn the_actors_block_and_are_released_at_the_documented_bound() {
        let mut l = limiter(4.0, 100, 200.0).unwrap();
        l.inserted(100); // d = 400; inserts of n allowed while 400 + 4n ≤ 600 ⇒ n ≤ 50
        assert!(l.can_insert(50));
        assert!(!l.can_insert(51));
        l.inserted(50);
        assert!(!l.can_insert(1));
        // Sampling 64 frees 64 / 4 = 16 inserts.
        l.sampled(64);
        assert!(l.can_insert(16));
        assert!(!l.can_insert(17));
    }

    #[test]
    fn a_zero_ratio_only_enforces_the_minimum_size() {
        let mut l = limiter(0.0, 100, 0.0).unwrap();
        assert!(l.can_insert(1_000_000));
        assert!(!l.can_sample(1));
        l.inserted(100);
        l.sampled(1_000_000);
        assert!(l.can_sample(64) && l.can_insert(32));
    }

    #[test]
    fn a_deadlocking_configuration_is_refused() {
        let err = limiter(16.0, 1000, 100.0).unwrap_err();
        assert!(err.0.contains("deadlock"), "{err}");
        assert!(
            limiter(16.0, 10, 1000.0)
                .unwrap_err()
                .0
                .contains("min_size")
        );
        assert!(limiter(16.0, 1000, 288.0).is_ok());
    }
}
