//! `[network]`, `[dqn]`, `[exploration]`, `[ddpg]` and `[td3]`: the networks and the learning
//! methods' settings.

use serde::{Deserialize, Serialize};

use super::checker::Checker;

/// The learning method, which fixes the action space.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Algorithm {
    /// Deep Q-network over the discrete action grid.
    Dqn,
    /// Deep deterministic policy gradient over continuous velocities.
    Ddpg,
    /// Twin delayed DDPG (Fujimoto et al. 2018) over continuous velocities.
    Td3,
}

impl Algorithm {
    /// Whether the policy is a deterministic network μ(s) over continuous velocities (DDPG and
    /// TD3), rather than a Q-network over the discrete grid.
    pub fn is_continuous(self) -> bool {
        matches!(self, Algorithm::Ddpg | Algorithm::Td3)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct NetworkConfig {
    pub conv_channels: Vec<usize>,
    pub conv_kernels: Vec<usize>,
    pub conv_strides: Vec<usize>,
    pub hidden: Vec<usize>,
    pub dueling: bool,
}

impl NetworkConfig {
    /// Checks `[network]` for scans of `beams` beams.
    pub fn check(&self, c: &mut Checker, beams: usize) {
        let per_channel = "must have one entry per conv_channels entry";
        c.require(
            "conv_kernels",
            self.conv_kernels.len() == self.conv_channels.len(),
            per_channel,
        );
        c.require(
            "conv_strides",
            self.conv_strides.len() == self.conv_channels.len(),
            per_channel,
        );
        let mut length = beams;
        for (i, (&k, &s)) in self.conv_kernels.iter().zip(&self.conv_strides).enumerate() {
            c.at_least_one(&format!("conv_kernels[{i}]"), k as u64);
            c.at_least_one(&format!("conv_strides[{i}]"), s as u64);
            if k > length || s == 0 {
                c.require(
                    &format!("conv_kernels[{i}]"),
                    false,
                    &format!("is longer than its input ({length} positions)"),
                );
                break;
            }
            length = (length - k) / s + 1;
        }
        for (i, &h) in self.hidden.iter().enumerate() {
            c.at_least_one(&format!("hidden[{i}]"), h as u64);
        }
        for (i, &ch) in self.conv_channels.iter().enumerate() {
            c.at_least_one(&format!("conv_channels[{i}]"), ch as u64);
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct DqnConfig {
    pub gamma: f64,
    pub n_step: usize,
    pub double: bool,
    pub learning_rate: f64,
    pub batch_size: usize,
    pub huber_delta: f64,
    pub grad_clip_norm: f64,
    pub target_update_interval: u64,
}

impl DqnConfig {
    /// Checks `[dqn]`.
    pub fn check(&self, c: &mut Checker) {
        c.unit("gamma", self.gamma);
        c.at_least_one("n_step", self.n_step as u64);
        c.positive("learning_rate", self.learning_rate);
        c.at_least_one("batch_size", self.batch_size as u64);
        c.positive("huber_delta", self.huber_delta);
        c.non_negative("grad_clip_norm", self.grad_clip_norm);
        c.at_least_one("target_update_interval", self.target_update_interval);
    }
}

/// How each actor's ε is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EpsilonSchedule {
    /// Ape-X: a fixed ε per actor, spread geometrically over the actors.
    ApeX,
    /// One linear decay over each actor's env steps.
    Linear,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct ExplorationConfig {
    pub schedule: EpsilonSchedule,
    pub base: f64,
    pub alpha: f64,
    pub warmup_steps: u64,
    pub linear_start: f64,
    pub linear_end: f64,
    pub linear_steps: u64,
}

impl ExplorationConfig {
    /// Checks `[exploration]`.
    pub fn check(&self, c: &mut Checker) {
        c.unit("base", self.base);
        c.non_negative("alpha", self.alpha);
        c.unit("linear_start", self.linear_start);
        c.unit("linear_end", self.linear_end);
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct DdpgConfig {
    pub gamma: f64,
    pub n_step: usize,
    pub actor_learning_rate: f64,
    pub critic_learning_rate: f64,
    pub batch_size: usize,
    pub tau: f64,
    pub grad_clip_norm: f64,
    pub output_init: f64,
    pub noise: ActionNoise,
    pub noise_sigma: f64,
    pub noise_sigma_min: f64,
    pub noise_decay_steps: u64,
    pub ou_theta: f64,
    pub demonstrations: f64,
    pub pre_activation_weight: f64,
    pub return_cap: bool,
    pub target_smoothing: bool,
}

impl DdpgConfig {
    /// Checks `[ddpg]`.
    pub fn check(&self, c: &mut Checker) {
        c.unit("gamma", self.gamma);
        c.at_least_one("n_step", self.n_step as u64);
        c.positive("actor_learning_rate", self.actor_learning_rate);
        c.positive("critic_learning_rate", self.critic_learning_rate);
        c.at_least_one("batch_size", self.batch_size as u64);
        c.require(
            "tau",
            self.tau > 0.0 && self.tau <= 1.0,
            "must be in (0, 1]",
        );
        c.non_negative("grad_clip_norm", self.grad_clip_norm);
        c.non_negative("output_init", self.output_init);
        c.non_negative("noise_sigma", self.noise_sigma);
        c.non_negative("noise_sigma_min", self.noise_sigma_min);
        c.non_negative("ou_theta", self.ou_theta);
        c.unit("demonstrations", self.demonstrations);
        c.non_negative("pre_activation_weight", self.pre_activation_weight);
    }
}

/// The exploration noise added to μ(s) on the actors (DDPG and TD3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionNoise {
    /// Independent Gaussian noise every step (TD3's choice).
    Gaussian,
    /// Ornstein–Uhlenbeck noise, correlated in time (DDPG's original choice).
    #[serde(rename = "ou")]
    OrnsteinUhlenbeck,
}

/// What TD3 adds to the DDPG settings it shares.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct Td3Config {
    pub policy_noise: f64,
    pub noise_clip: f64,
    pub policy_delay: u64,
}

impl Td3Config {
    /// Checks `[td3]`.
    pub fn check(&self, c: &mut Checker) {
        c.non_negative("policy_noise", self.policy_noise);
        c.non_negative("noise_clip", self.noise_clip);
        c.at_least_one("policy_delay", self.policy_delay);
    }
}
