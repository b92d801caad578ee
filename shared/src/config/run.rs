//! `[run]`, `[lockstep]`, `[actor]`, `[learner]`, `[curriculum]` and `[services]`: the run and
//! its processes.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::checker::Checker;
use super::learning::Algorithm;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct RunConfig {
    pub seed: u64,
    pub algorithm: Algorithm,
    pub runs_dir: PathBuf,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct LockstepConfig {
    pub enabled: bool,
    pub steps_per_round: u64,
    pub updates_per_round: u64,
    pub rounds: u64,
}

impl LockstepConfig {
    /// Checks `[lockstep]`.
    pub fn check(&self, c: &mut Checker) {
        if self.enabled {
            c.at_least_one("steps_per_round", self.steps_per_round);
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct ActorConfig {
    pub envs: usize,
    pub weights_poll_steps: u64,
    pub initial_priorities: bool,
    pub retry_buffer: usize,
    pub yield_to_learner: bool,
}

impl ActorConfig {
    /// Checks `[actor]`.
    pub fn check(&self, c: &mut Checker) {
        c.at_least_one("envs", self.envs as u64);
        c.at_least_one("weights_poll_steps", self.weights_poll_steps);
    }
}

/// The burn CPU backend the networks run on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// burn's pure-Rust CPU backend.
    Flex,
    /// burn's ndarray backend (deprecated in 0.22).
    Ndarray,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct LearnerConfig {
    pub backend: Backend,
    pub publish_interval: u64,
    pub report_interval: f64,
    pub checkpoint_interval: u64,
    pub checkpoint_seconds: f64,
    pub keep_checkpoints: usize,
    pub max_updates: u64,
    pub prefetch: usize,
    pub batch_parts: usize,
    pub eval_interval: u64,
    pub eval_episodes: usize,
    pub eval_seed: u64,
    pub plot_interval: f64,
}

impl LearnerConfig {
    /// Checks `[learner]`.
    pub fn check(&self, c: &mut Checker) {
        c.at_least_one("publish_interval", self.publish_interval);
        c.positive("report_interval", self.report_interval);
        c.at_least_one("checkpoint_interval", self.checkpoint_interval);
        c.require(
            "checkpoint_seconds",
            self.checkpoint_seconds >= 0.0 && self.checkpoint_seconds.is_finite(),
            "must be zero (off) or a number of seconds",
        );
        c.at_least_one("keep_checkpoints", self.keep_checkpoints as u64);
        c.at_least_one("prefetch", self.prefetch as u64);
        c.at_least_one("batch_parts", self.batch_parts as u64);
        c.positive("plot_interval", self.plot_interval);
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct CurriculumConfig {
    pub stages: Vec<CurriculumStage>,
    pub review: f64,
}

/// One stage of the curriculum: a crowd size, and the greedy success rate that ends it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct CurriculumStage {
    pub pedestrians: usize,
    pub success: f64,
}

impl CurriculumStage {
    /// Whether `successes` of `episodes` reach the stage's threshold, judged on the exact share
    /// (45 of 50 reaches 0.9).
    pub fn passed_by(&self, successes: u32, episodes: u32) -> bool {
        episodes > 0 && f64::from(successes) / f64::from(episodes) >= self.success
    }
}

impl CurriculumConfig {
    /// Checks `[curriculum]`.
    pub fn check(&self, c: &mut Checker) {
        c.unit("review", self.review);
        for (i, stage) in self.stages.iter().enumerate() {
            c.require(
                &format!("stages[{i}].success"),
                (0.0..=1.1).contains(&stage.success),
                "must be a rate in [0, 1] (or above 1: never advance)",
            );
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct ServicesConfig {
    pub transitions_buffer: usize,
    pub max_actors: usize,
    pub send_timeout: f64,
    pub link_silence: f64,
}

impl ServicesConfig {
    /// Checks `[services]`.
    pub fn check(&self, c: &mut Checker) {
        c.at_least_one("transitions_buffer", self.transitions_buffer as u64);
        c.at_least_one("max_actors", self.max_actors as u64);
        c.positive("send_timeout", self.send_timeout);
        c.positive("link_silence", self.link_silence);
    }
}
