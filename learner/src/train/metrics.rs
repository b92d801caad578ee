//! Writing `metrics.jsonl` (its records are `throng_shared::run::Record`): the writer, the
//! records of episodes and evaluations, and the per-period aggregate of episodes.

use std::io::Write;
use std::path::Path;

use serde::Serialize;
use throng_shared::run::{EpisodeRecord, EvalRecord, LearnerRecord, Record};
use throng_shared::wire::{EpisodeStats, EvaluationResult, Outcome};

/// Appends records to `metrics.jsonl`.
pub struct MetricsWriter {
    file: std::io::BufWriter<std::fs::File>,
}

impl MetricsWriter {
    /// Opens (appending to) `path`.
    pub fn open(path: &Path) -> std::io::Result<Self> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)?;
        Ok(Self {
            file: std::io::BufWriter::new(file),
        })
    }

    /// Writes one record.
    pub fn write(&mut self, record: &Record) -> std::io::Result<()> {
        serde_json::to_writer(&mut self.file, record)?;
        self.file.write_all(b"\n")
    }

    /// Flushes to the file.
    pub fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

/// The name of an outcome in records.
pub fn outcome_name(outcome: Outcome) -> &'static str {
    match outcome {
        Outcome::Success => "success",
        Outcome::PersonCollision => "person_collision",
        Outcome::StruckFromBehind => "struck_from_behind",
        Outcome::WallCollision => "wall_collision",
        Outcome::Timeout => "timeout",
    }
}

/// The record of one episode.
pub fn episode_record(e: &EpisodeStats) -> EpisodeRecord {
    let outcome = Outcome::from_u32(e.outcome).map_or("unknown", outcome_name);
    EpisodeRecord {
        actor: e.actor_id,
        env: e.env_id,
        episode: e.episode,
        round: e.round,
        policy_version: e.policy_version,
        outcome: outcome.to_string(),
        total_return: f64::from(e.total_reward),
        steps: e.steps,
        path_length: f64::from(e.path_length),
        min_gap: f64::from(e.min_gap),
        discomfort_steps: e.discomfort_steps,
        pedestrians: e.pedestrians,
        exploration: f64::from(e.exploration),
    }
}

/// The record of one greedy evaluation. Its success rate is the exact count's share (45 of 50
/// sent as an f32 share reads 0.89999998, short of the 90 % a reader of the record looks for).
pub fn eval_record(r: &EvaluationResult) -> EvalRecord {
    EvalRecord {
        updates: r.updates,
        weights_version: r.weights_version,
        episodes: r.episodes,
        pedestrians: r.pedestrians,
        success_rate: f64::from(r.successes) / f64::from(r.episodes.max(1)),
        person_collision_rate: f64::from(r.person_collision_rate),
        wall_collision_rate: f64::from(r.wall_collision_rate),
        timeout_rate: f64::from(r.timeout_rate),
        mean_return: f64::from(r.mean_return),
        discomfort: f64::from(r.discomfort),
        // Negative when the evaluation had no Q values.
        q_return_gap: (r.q_return_gap >= 0.0).then_some(f64::from(r.q_return_gap)),
        mean_time_to_goal: f64::from(r.mean_time_to_goal),
    }
}

/// Aggregates over the episodes of one report period.
#[derive(Debug, Clone, Default, Serialize)]
pub struct EpisodeWindow {
    /// Episodes.
    pub episodes: u64,
    /// Env steps.
    pub steps: u64,
    counts: [u64; 5],
    total_return: f64,
    discomfort_steps: u64,
    exploration: f64,
    lag: f64,
}

impl EpisodeWindow {
    /// Adds an episode that acted with weights `latest − lag` versions old.
    pub fn add(&mut self, e: &EpisodeStats, latest_version: u64) {
        self.episodes += 1;
        self.steps += u64::from(e.steps);
        if let Some(o) = Outcome::from_u32(e.outcome) {
            self.counts[o as usize] += 1;
        }
        self.total_return += f64::from(e.total_reward);
        self.discomfort_steps += u64::from(e.discomfort_steps);
        self.exploration += f64::from(e.exploration);
        self.lag += latest_version.saturating_sub(e.policy_version) as f64;
    }

    /// Success rate of the window.
    pub fn success_rate(&self) -> f64 {
        self.rate(Outcome::Success)
    }

    fn rate(&self, o: Outcome) -> f64 {
        if self.episodes == 0 {
            0.0
        } else {
            self.counts[o as usize] as f64 / self.episodes as f64
        }
    }

    /// Fills the `charts/` and `actor/` fields of a learner record.
    pub fn fill(&self, record: &mut LearnerRecord) {
        let n = self.episodes.max(1) as f64;
        record.episodes_in_period = self.episodes;
        record.success_rate = self.rate(Outcome::Success);
        record.person_collision_rate =
            self.rate(Outcome::PersonCollision) + self.rate(Outcome::StruckFromBehind);
        record.struck_from_behind_rate = self.rate(Outcome::StruckFromBehind);
        record.wall_collision_rate = self.rate(Outcome::WallCollision);
        record.timeout_rate = self.rate(Outcome::Timeout);
        record.mean_return = self.total_return / n;
        record.discomfort = self.discomfort_steps as f64 / self.steps.max(1) as f64;
        record.exploration = self.exploration / n;
        record.weight_lag = self.lag / n;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_evaluation_record_holds_the_exact_success_share() {
        let result = EvaluationResult {
            episodes: 50,
            successes: 45,
            success_rate: 45.0 / 50.0,
            ..EvaluationResult::default()
        };
        assert!(f64::from(result.success_rate) < 0.9);
        assert_eq!(eval_record(&result).success_rate, 0.9);
    }
}
