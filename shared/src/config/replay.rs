//! `[replay]`: the replay table, its sampling, its rate limiter and its snapshots.

use serde::{Deserialize, Serialize};

use super::checker::Checker;

/// The replay table's sampling rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TableKind {
    /// P(i) ∝ p_i^α with importance weights.
    Prioritized,
    /// Every stored transition equally likely.
    Uniform,
}

/// What the replay server does with a snapshot it cannot read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CorruptSnapshot {
    /// Log the reason and start with an empty table.
    StartEmpty,
    /// Log the reason and exit with an error.
    Exit,
}

/// `[replay]`: the table, its sampling, rate limiter and snapshots.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplayConfig {
    /// Transitions stored.
    pub capacity: usize,
    /// Priority exponent α.
    pub alpha: f64,
    /// Importance-weight exponent β at the start (it rises over the replay server's
    /// `BETA_ANNEALING_SAMPLES`).
    pub beta_start: f64,
    /// ... and at the end.
    pub beta_end: f64,
    /// Sampling starts at this many stored transitions.
    pub min_size: usize,
    /// The rate limiter's target ratio.
    pub samples_per_insert: f64,
    /// Its tolerance, in samples.
    pub error_buffer: f64,
    /// Whether snapshots are written.
    pub snapshot: bool,
    /// Snapshot every this many seconds (0 = only at shutdown).
    pub snapshot_interval: f64,
    /// What a corrupt snapshot does at start.
    pub on_corrupt_snapshot: CorruptSnapshot,
}

impl ReplayConfig {
    /// Checks `[replay]` for inserts of `insert_batch` and samples of `sample_batch` items.
    pub fn check(&self, c: &mut Checker, insert_batch: usize, sample_batch: usize) {
        c.at_least_one("capacity", self.capacity as u64);
        c.require(
            "capacity",
            self.capacity < u32::MAX as usize,
            "must be below 2^32",
        );
        c.non_negative("alpha", self.alpha);
        c.non_negative("beta_start", self.beta_start);
        c.non_negative("beta_end", self.beta_end);
        c.require(
            "min_size",
            self.min_size >= 1 && self.min_size <= self.capacity,
            "must be in [1, replay.capacity]",
        );
        c.non_negative("samples_per_insert", self.samples_per_insert);
        c.non_negative("error_buffer", self.error_buffer);
        c.non_negative("snapshot_interval", self.snapshot_interval);
        if let Some((key, problem)) = self.limiter_problem(insert_batch, sample_batch) {
            c.require(key, false, &problem);
        }
    }

    /// Why the samples-per-insert limiter of this configuration could deadlock or never start,
    /// for inserts of `insert_batch` and samples of `sample_batch` items; `None` if it cannot.
    ///
    /// With ratio ρ and error buffer e, inserts are allowed while d + nρ ≤ ρm + e and samples
    /// while d − b ≥ ρm − e (d = inserted·ρ − sampled): both are blocked at once exactly when
    /// the window 2e is narrower than nρ + b.
    /// The answer names the key of `[replay]` at fault.
    pub fn limiter_problem(
        &self,
        insert_batch: usize,
        sample_batch: usize,
    ) -> Option<(&'static str, String)> {
        if self.min_size < sample_batch {
            return Some((
                "min_size",
                format!(
                    "min_size {} is below the batch size {sample_batch}: the first samples could never be drawn",
                    self.min_size
                ),
            ));
        }
        let needed = insert_batch as f64 * self.samples_per_insert + sample_batch as f64;
        if self.samples_per_insert > 0.0 && 2.0 * self.error_buffer < needed {
            return Some((
                "error_buffer",
                format!(
                    "is {}: with samples_per_insert {}, inserts of {insert_batch} and samples of {sample_batch} it must be at least {} or inserts and samples deadlock",
                    self.error_buffer,
                    self.samples_per_insert,
                    needed / 2.0
                ),
            ));
        }
        None
    }
}
