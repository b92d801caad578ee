//! `metrics.jsonl`: one JSON record per line, of three kinds, with a fixed vocabulary.
//!
//! | key | kind | meaning |
//! |---|---|---|
//! | `updates` | learner, eval | learner updates so far |
//! | `env_steps` | learner | env steps of all finished episodes so far |
//! | `episodes` | learner | episodes finished so far |
//! | `losses/loss` | learner | mean loss over the period (DQN: weighted Huber; DDPG: critic) |
//! | `losses/mean_q` | learner | mean Q(s, a) of the sampled transitions |
//! | `losses/grad_norm` | learner | mean global gradient norm before clipping |
//! | `losses/fixed_max_q` | learner | mean max_a Q(s, a) over a fixed set of states (thesis Fig. 4.3) |
//! | `charts/*_rate` | learner | share of the period's episodes that ended in success / person collision / wall collision / timeout |
//! | `charts/mean_return` | learner | mean undiscounted return of the period's episodes |
//! | `charts/discomfort` | learner | share of the period's steps with a person within the discomfort distance |
//! | `charts/exploration` | learner | mean ε (DQN) or noise σ (DDPG) of the period's episodes |
//! | `charts/pedestrians` | learner | the curriculum's current crowd size |
//! | `actor/weight_lag` | learner | mean versions between the learner's newest weights and the ones that acted |
//! | `replay/size` | learner | transitions in the replay table |
//! | `wall` | learner | wall-clock figures: `time_s`, `updates_per_s`, `env_steps_per_s`, `data_wait` (share of time waiting for batches) |
//! | `eval/*` | eval | greedy evaluation: rates, `mean_return`, `q_return_gap` (mean |Q(s, a) − discounted return|, thesis Fig. 4.4) |
//! | (episode fields) | episode | one finished episode of an actor |
//!
//! Everything outside `wall` is a function of the run's seed in lockstep mode.

use std::io::Write;
use std::path::Path;

use serde::Serialize;
use serde_json::{Map, Value, json};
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
    pub fn write(&mut self, record: &Value) -> std::io::Result<()> {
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
pub fn episode_record(e: &EpisodeStats) -> Value {
    let outcome = Outcome::from_u32(e.outcome).map_or("unknown", outcome_name);
    json!({
        "kind": "episode",
        "actor": e.actor_id,
        "env": e.env_id,
        "episode": e.episode,
        "round": e.round,
        "policy_version": e.policy_version,
        "outcome": outcome,
        "return": e.total_reward,
        "steps": e.steps,
        "path_length": e.path_length,
        "min_gap": e.min_gap,
        "discomfort_steps": e.discomfort_steps,
        "pedestrians": e.pedestrians,
        "exploration": e.exploration,
    })
}

/// The record of one greedy evaluation.
pub fn eval_record(r: &EvaluationResult) -> Value {
    json!({
        "kind": "eval",
        "updates": r.updates,
        "weights_version": r.weights_version,
        "eval/episodes": r.episodes,
        "eval/pedestrians": r.pedestrians,
        "eval/success_rate": r.success_rate,
        "eval/person_collision_rate": r.person_collision_rate,
        "eval/wall_collision_rate": r.wall_collision_rate,
        "eval/timeout_rate": r.timeout_rate,
        "eval/mean_return": r.mean_return,
        "eval/discomfort": r.discomfort,
        "eval/q_return_gap": if r.q_return_gap >= 0.0 { json!(r.q_return_gap) } else { Value::Null },
        "eval/mean_time_to_goal": r.mean_time_to_goal,
    })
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

    /// The `charts/` and `actor/` fields of a learner record.
    pub fn fields(&self, into: &mut Map<String, Value>) {
        let n = self.episodes.max(1) as f64;
        into.insert("charts/episodes_in_period".into(), json!(self.episodes));
        into.insert(
            "charts/success_rate".into(),
            json!(self.rate(Outcome::Success)),
        );
        into.insert(
            "charts/person_collision_rate".into(),
            json!(self.rate(Outcome::PersonCollision) + self.rate(Outcome::StruckFromBehind)),
        );
        into.insert(
            "charts/struck_from_behind_rate".into(),
            json!(self.rate(Outcome::StruckFromBehind)),
        );
        into.insert(
            "charts/wall_collision_rate".into(),
            json!(self.rate(Outcome::WallCollision)),
        );
        into.insert(
            "charts/timeout_rate".into(),
            json!(self.rate(Outcome::Timeout)),
        );
        into.insert("charts/mean_return".into(), json!(self.total_return / n));
        into.insert(
            "charts/discomfort".into(),
            json!(self.discomfort_steps as f64 / self.steps.max(1) as f64),
        );
        into.insert("charts/exploration".into(), json!(self.exploration / n));
        into.insert("actor/weight_lag".into(), json!(self.lag / n));
    }
}
