//! `[run]`, `[lockstep]`, `[actor]`, `[learner]`, `[curriculum]` and `[services]`: the run and
//! its processes.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::checker::Checker;
use super::learning::Algorithm;

/// `[run]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// The run seed: every random choice derives from it.
    pub seed: u64,
    /// The learning method.
    pub algorithm: Algorithm,
    /// Where runs/<run-id>/ is created.
    pub runs_dir: PathBuf,
}

/// `[lockstep]`: the reproducible mode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LockstepConfig {
    /// Whether the run is in lockstep.
    pub enabled: bool,
    /// Env steps of each actor per round.
    pub steps_per_round: u64,
    /// Learner updates per round.
    pub updates_per_round: u64,
    /// Stop after this many rounds (0 = until stopped).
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

/// `[actor]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActorConfig {
    /// Environments stepped together, one batched forward pass.
    pub envs: usize,
    /// Pull new weights every this many env steps per environment.
    pub weights_poll_steps: u64,
    /// Run under SCHED_IDLE, never preempting the learner.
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

/// `[learner]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearnerConfig {
    /// The burn CPU backend.
    pub backend: Backend,
    /// Publish weights every this many updates.
    pub publish_interval: u64,
    /// Write a metrics record every this many seconds.
    pub report_interval: f64,
    /// Checkpoint every this many updates.
    pub checkpoint_interval: u64,
    /// ... and at least every this many seconds (0 = only by updates).
    pub checkpoint_seconds: f64,
    /// Stop after this many updates (0 = until stopped).
    pub max_updates: u64,
    /// Pieces each update's batch is split into, one per core.
    pub batch_parts: usize,
    /// Greedy evaluation every this many updates (0 = off).
    pub eval_interval: u64,
    /// Episodes of each evaluation.
    pub eval_episodes: usize,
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
        c.at_least_one("batch_parts", self.batch_parts as u64);
    }
}

/// `[curriculum]`: the stages of the crowd size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CurriculumConfig {
    /// The stages, in order.
    pub stages: Vec<CurriculumStage>,
    /// Share of episodes past the first stage that replay an earlier stage's crowd.
    pub review: f64,
}

/// One stage of the curriculum: a crowd size, and the greedy success rate that ends it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CurriculumStage {
    /// Its crowd size.
    pub pedestrians: usize,
    /// Greedy success rate that ends it (above 1: never).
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

/// `[services]`: the iceoryx2 services and the link between hosts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServicesConfig {
    /// Subscriber buffer of the transitions service, in batches.
    pub transitions_buffer: usize,
    /// Largest number of actor processes the services accept.
    pub max_actors: usize,
    /// A blocked send runs the dead-node cleanup after this long (s).
    pub send_timeout: f64,
    /// A remote peer silent this long is reported gone (s).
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
