//! `metrics.jsonl`: one JSON record per line, of three kinds, each a type here, so that the
//! learner that writes them and the plots, results and tests that read them share one
//! vocabulary.
//!
//! | key | kind | meaning |
//! |---|---|---|
//! | `updates` | learner, eval | learner updates so far |
//! | `env_steps` | learner | env steps of all finished episodes so far |
//! | `episodes` | learner | episodes finished so far |
//! | `losses/loss` | learner | mean loss over the period (DQN: weighted Huber; DDPG/TD3: critic) |
//! | `losses/mean_q` | learner | mean Q(s, a) of the sampled transitions |
//! | `losses/grad_norm` | learner | mean global gradient norm before clipping |
//! | `losses/fixed_max_q` | learner | mean max_a Q(s, a) over a fixed set of states (thesis Fig. 4.3); DDPG/TD3: Q(s, μ(s)) |
//! | `losses/goal_advantage` | learner | DDPG/TD3, on the fixed states: mean Q(s, a_goal) − Q(s, μ(s)), a_goal full speed at the goal |
//! | `losses/action_gradient` | learner | DDPG/TD3, on the fixed states: mean ‖∂Q/∂a‖ at μ(s) |
//! | `losses/saturation` | learner | DDPG/TD3, on the fixed states: share of μ's output components whose tanh is saturated (\|tanh z\| > 0.99) |
//! | `losses/goal_advantage_near`, `losses/action_gradient_near`, `losses/policy_value_near` | learner | DDPG/TD3: the same two, and the mean Q(s, μ(s)), on a batch of sampled states within 3 m of the waypoint (once that many have been sampled) |
//! | `charts/*_rate` | learner | share of the period's episodes that ended in success / person collision / wall collision / timeout |
//! | `charts/mean_return` | learner | mean undiscounted return of the period's episodes |
//! | `charts/discomfort` | learner | share of the period's steps with a person within `DISCOMFORT_DISTANCE` |
//! | `charts/exploration` | learner | mean ε (DQN) or noise σ (DDPG/TD3) of the period's episodes |
//! | `charts/pedestrians` | learner | the curriculum's current crowd size |
//! | `actor/weight_lag` | learner | mean versions between the learner's newest weights and the ones that acted |
//! | `replay/size` | learner | transitions in the replay table |
//! | `wall` | learner | wall-clock figures: `time_s`, `updates_per_s`, `env_steps_per_s`, `data_wait` (share of time waiting for batches since the start), `update_ms` (the update alone, mean of the period), `spent` (the period's shares: `update`, `data_wait`, `priorities`, `weights`, `checkpoints`, `records`) |
//! | `eval/*` | eval | greedy evaluation: rates, `mean_return`, `q_return_gap` (mean |Q(s, a) − discounted return|, thesis Fig. 4.4) |
//! | (episode fields) | episode | one finished episode of an actor |
//!
//! Everything outside `wall` is a function of the run's seed in lockstep mode.

use std::path::Path;

use serde::{Deserialize, Deserializer, Serialize};

/// The discomfort frequency's distance (edge to edge): the steps with a person closer than this
/// are its discomfort steps. Fixed, not the reward's `discomfort_distance` (0.5 m by default), so
/// that a policy trained with a penalty that starts further out is measured on the same yardstick
/// as every other policy and the Social Force robot.
pub const DISCOMFORT_DISTANCE: f64 = 0.5;

/// One line of `metrics.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Record {
    /// The learner's report of one period (boxed: it is several times the size of the others).
    Learner(Box<LearnerRecord>),
    /// One greedy evaluation.
    Eval(EvalRecord),
    /// One finished episode of an actor.
    Episode(EpisodeRecord),
}

/// JSON has no NaN: serde_json writes it as `null`, and it reads back as NaN (a diverged loss
/// must show as such, not fail the record).
fn nan_if_null<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// The learner's report of one period.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LearnerRecord {
    /// Updates so far.
    pub updates: u64,
    /// Env steps of all finished episodes so far.
    pub env_steps: u64,
    /// Episodes finished so far.
    pub episodes: u64,
    /// The lockstep round (lockstep runs only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub round: Option<u64>,
    /// Mean loss over the period.
    #[serde(rename = "losses/loss", deserialize_with = "nan_if_null")]
    pub loss: f64,
    /// Mean Q(s, a) of the sampled transitions.
    #[serde(rename = "losses/mean_q", deserialize_with = "nan_if_null")]
    pub mean_q: f64,
    /// Mean global gradient norm before clipping.
    #[serde(rename = "losses/grad_norm", deserialize_with = "nan_if_null")]
    pub grad_norm: f64,
    /// Mean max_a Q(s, a) over the fixed states (DQN).
    #[serde(
        rename = "losses/fixed_max_q",
        default,
        skip_serializing_if = "Option::is_none"
    )]
    pub fixed_max_q: Option<f64>,
    /// DDPG/TD3: mean Q(s, a_goal) − Q(s, μ(s)) over the fixed states.
    #[serde(
        rename = "losses/goal_advantage",
        default,
        skip_serializing_if = "Option::is_none"
    )]
    pub goal_advantage: Option<f64>,
    /// DDPG/TD3: mean ‖∂Q/∂a‖ at μ(s) over the fixed states.
    #[serde(
        rename = "losses/action_gradient",
        default,
        skip_serializing_if = "Option::is_none"
    )]
    pub action_gradient: Option<f64>,
    /// DDPG/TD3: share of μ's output components saturated (|tanh z| > 0.99) on the fixed
    /// states.
    #[serde(
        rename = "losses/saturation",
        default,
        skip_serializing_if = "Option::is_none"
    )]
    pub saturation: Option<f64>,
    /// DDPG/TD3: the goal advantage over the fixed states near the goal.
    #[serde(
        rename = "losses/goal_advantage_near",
        default,
        skip_serializing_if = "Option::is_none"
    )]
    pub goal_advantage_near: Option<f64>,
    /// DDPG/TD3: the action gradient over the fixed states near the goal.
    #[serde(
        rename = "losses/action_gradient_near",
        default,
        skip_serializing_if = "Option::is_none"
    )]
    pub action_gradient_near: Option<f64>,
    /// DDPG/TD3: mean Q(s, μ(s)) over the fixed states near the goal.
    #[serde(
        rename = "losses/policy_value_near",
        default,
        skip_serializing_if = "Option::is_none"
    )]
    pub policy_value_near: Option<f64>,
    /// Episodes finished in the period.
    #[serde(rename = "charts/episodes_in_period")]
    pub episodes_in_period: u64,
    /// Their share that succeeded.
    #[serde(rename = "charts/success_rate")]
    pub success_rate: f64,
    /// … that hit a person (both kinds).
    #[serde(rename = "charts/person_collision_rate")]
    pub person_collision_rate: f64,
    /// … that were struck from behind.
    #[serde(rename = "charts/struck_from_behind_rate")]
    pub struck_from_behind_rate: f64,
    /// … that hit a wall.
    #[serde(rename = "charts/wall_collision_rate")]
    pub wall_collision_rate: f64,
    /// … that ran out of time.
    #[serde(rename = "charts/timeout_rate")]
    pub timeout_rate: f64,
    /// Their mean undiscounted return.
    #[serde(rename = "charts/mean_return")]
    pub mean_return: f64,
    /// Share of their steps with a person within `DISCOMFORT_DISTANCE`.
    #[serde(rename = "charts/discomfort")]
    pub discomfort: f64,
    /// Their mean ε or noise σ.
    #[serde(rename = "charts/exploration")]
    pub exploration: f64,
    /// The curriculum's current crowd size.
    #[serde(rename = "charts/pedestrians")]
    pub pedestrians: u32,
    /// Mean versions the acting weights were behind.
    #[serde(rename = "actor/weight_lag")]
    pub weight_lag: f64,
    /// Transitions in the replay table (asynchronous runs only).
    #[serde(
        rename = "replay/size",
        default,
        skip_serializing_if = "Option::is_none"
    )]
    pub replay_size: Option<u64>,
    /// Wall-clock figures (not reproducible).
    pub wall: WallClock,
}

/// The wall-clock figures of a learner record.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct WallClock {
    /// Seconds since the learner started.
    pub time_s: f64,
    /// Updates per second in the period.
    pub updates_per_s: f64,
    /// Env steps per second in the period.
    pub env_steps_per_s: f64,
    /// Share of the learner's time spent waiting for batches.
    pub data_wait: f64,
    /// Mean milliseconds of the update alone in the period (what `learner bench` times).
    #[serde(default)]
    pub update_ms: f64,
    /// Where the learner's main thread spent the period, as shares of it.
    #[serde(default)]
    pub spent: TimeShares,
}

/// Shares of a report period on the learner's main thread; what they leave of 1 went to the
/// loop itself (receiving episodes and statistics, connecting subscribers).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TimeShares {
    /// Updates.
    pub update: f64,
    /// Waiting for the next batch.
    pub data_wait: f64,
    /// Sending the new priorities.
    pub priorities: f64,
    /// Publishing weights.
    pub weights: f64,
    /// Writing checkpoints.
    pub checkpoints: f64,
    /// Episodes, metrics, plots and the status line.
    pub records: f64,
}

/// One greedy evaluation.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct EvalRecord {
    /// The learner's update count of the evaluated weights.
    pub updates: u64,
    /// Their version.
    pub weights_version: u64,
    /// Episodes evaluated.
    #[serde(rename = "eval/episodes")]
    pub episodes: u32,
    /// Pedestrians per episode.
    #[serde(rename = "eval/pedestrians")]
    pub pedestrians: u32,
    /// Share that succeeded.
    #[serde(rename = "eval/success_rate")]
    pub success_rate: f64,
    /// … that hit a person.
    #[serde(rename = "eval/person_collision_rate")]
    pub person_collision_rate: f64,
    /// … that hit a wall.
    #[serde(rename = "eval/wall_collision_rate")]
    pub wall_collision_rate: f64,
    /// … that ran out of time.
    #[serde(rename = "eval/timeout_rate")]
    pub timeout_rate: f64,
    /// Mean undiscounted return.
    #[serde(rename = "eval/mean_return")]
    pub mean_return: f64,
    /// Share of steps with a person within `DISCOMFORT_DISTANCE`.
    #[serde(rename = "eval/discomfort")]
    pub discomfort: f64,
    /// Mean |Q(s, a) − discounted return| (none when the policy has no Q values).
    #[serde(rename = "eval/q_return_gap")]
    pub q_return_gap: Option<f64>,
    /// Mean seconds to the waypoint over successes (0 without any).
    #[serde(rename = "eval/mean_time_to_goal")]
    pub mean_time_to_goal: f64,
}

/// One finished episode of an actor.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// The actor.
    pub actor: u32,
    /// Its environment.
    pub env: u32,
    /// The environment's episode number.
    pub episode: u64,
    /// The lockstep round it ended in.
    pub round: u32,
    /// The weights version that acted.
    pub policy_version: u64,
    /// How it ended (`success`, `person_collision`, `struck_from_behind`, `wall_collision`,
    /// `timeout`).
    pub outcome: String,
    /// Its undiscounted return.
    #[serde(rename = "return")]
    pub total_return: f64,
    /// Its steps.
    pub steps: u32,
    /// Metres travelled.
    pub path_length: f64,
    /// Smallest edge gap to a person.
    pub min_gap: f64,
    /// Steps with a person within `DISCOMFORT_DISTANCE`.
    pub discomfort_steps: u32,
    /// Pedestrians in it.
    pub pedestrians: u32,
    /// Its ε or noise σ.
    pub exploration: f64,
}

/// The records of `path` in order. A line that does not parse (the last one cut short by a
/// crash) is skipped; the count of such lines is returned beside the records.
pub fn read_metrics(path: &Path) -> std::io::Result<(Vec<Record>, usize)> {
    let text = std::fs::read_to_string(path)?;
    let mut skipped = 0;
    let records = text
        .lines()
        .filter_map(|line| {
            let record = serde_json::from_str(line).ok();
            skipped += usize::from(record.is_none());
            record
        })
        .collect();
    Ok((records, skipped))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_keep_their_keys_and_a_nan_loss_reads_back_as_nan() {
        let record = Record::Learner(Box::new(LearnerRecord {
            updates: 5,
            loss: f64::NAN,
            replay_size: Some(9),
            ..LearnerRecord::default()
        }));
        let line = serde_json::to_string(&record).unwrap();
        assert!(line.contains(r#""kind":"learner""#), "{line}");
        assert!(line.contains(r#""losses/loss":null"#), "{line}");
        assert!(line.contains(r#""replay/size":9"#), "{line}");
        assert!(!line.contains("round"), "{line}");
        let Record::Learner(back) = serde_json::from_str(&line).unwrap() else {
            panic!("not a learner record");
        };
        assert!(back.loss.is_nan());
        assert_eq!((back.updates, back.replay_size), (5, Some(9)));
        let eval = r#"{"kind":"eval","updates":3,"weights_version":1,"eval/episodes":50,
            "eval/pedestrians":10,"eval/success_rate":0.9,"eval/person_collision_rate":0.1,
            "eval/wall_collision_rate":0,"eval/timeout_rate":0,"eval/mean_return":1.5,
            "eval/discomfort":0.2,"eval/q_return_gap":null,"eval/mean_time_to_goal":12}"#;
        let Record::Eval(eval) = serde_json::from_str(eval).unwrap() else {
            panic!("not an eval record");
        };
        assert_eq!((eval.pedestrians, eval.q_return_gap), (10, None));
    }
}
