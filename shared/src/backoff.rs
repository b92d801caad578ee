//! Waiting by polling without waking thousands of times a second.
//!
//! throng's processes poll their shared-memory ports and sleep when there is nothing to take.
//! A fixed short sleep makes a waiting process wake thousands of times a second, and on a
//! machine with no spare core each wake-up preempts one of the learner's two compute threads
//! while the other waits for it at the end of its half-batch: `learner bench` beside three
//! processes that each sleep 100 µs and work 20 µs took 68 % longer per update, beside three
//! that sleep 1 ms and work 110 µs (the same CPU share) 13 % (BENCHMARKS.md, "Where a real
//! run's time goes: wake-ups"). A [`Backoff`] starts short, so that work arriving in a burst is
//! taken at once, and doubles its sleep up to a cap while nothing arrives.

use std::time::Duration;

/// The sleeps of a poll loop: `min`, doubled after each empty poll up to `max`, `min` again
/// after [`Backoff::reset`].
#[derive(Debug, Clone)]
pub struct Backoff {
    min: Duration,
    max: Duration,
    empty_polls: u32,
}

impl Backoff {
    /// A backoff from `min` to `max`.
    pub const fn new(min: Duration, max: Duration) -> Self {
        Self {
            min,
            max,
            empty_polls: 0,
        }
    }

    /// The sleep after `empty_polls` polls in a row found nothing.
    pub fn delay(&self, empty_polls: u32) -> Duration {
        self.min
            .saturating_mul(1 << empty_polls.min(16))
            .min(self.max)
    }

    /// Sleeps after an empty poll, longer than the last time (up to `max`).
    pub fn sleep(&mut self) {
        std::thread::sleep(self.delay(self.empty_polls));
        self.empty_polls = self.empty_polls.saturating_add(1);
    }

    /// A poll found something: the next sleep is `min` again.
    pub fn reset(&mut self) {
        self.empty_polls = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sleeps_double_up_to_the_cap_and_start_over_after_a_reset() {
        let us = Duration::from_micros;
        let mut backoff = Backoff::new(us(100), us(1000));
        let delays: Vec<_> = (0..6).map(|k| backoff.delay(k)).collect();
        assert_eq!(delays, [100, 200, 400, 800, 1000, 1000].map(us));
        assert_eq!(backoff.delay(u32::MAX), us(1000));
        backoff.sleep();
        backoff.sleep();
        assert_eq!(backoff.empty_polls, 2);
        backoff.reset();
        assert_eq!(backoff.empty_polls, 0);
    }
}
