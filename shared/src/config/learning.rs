//! `[network]`, `[dqn]`, `[exploration]`, `[actor_critic]`, `[ddpg]`, `[td3]` and `[ablation]`:
//! the networks, the learning methods' settings, and the switches that reproduce experiments no
//! shipped recipe uses.

use serde::{Deserialize, Serialize};

use super::checker::Checker;
use super::replay::TableKind;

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

/// `[network]`: the encoder over the stacked scans and the dense layers after it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkConfig {
    /// Output channels of each 1D convolution over the beams.
    pub conv_channels: Vec<usize>,
    /// Kernel width (beams) of each convolution.
    pub conv_kernels: Vec<usize>,
    /// Stride (beams) of each convolution.
    pub conv_strides: Vec<usize>,
    /// Widths of the dense layers after the convolutions.
    pub hidden: Vec<usize>,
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

/// `[dqn]`: the deep Q-network's update.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DqnConfig {
    /// Discount per control step.
    pub gamma: f64,
    /// n of the n-step returns, assembled on the actors.
    pub n_step: usize,
    /// Adam's learning rate.
    pub learning_rate: f64,
    /// Transitions per update.
    pub batch_size: usize,
    /// The Huber loss is quadratic within ±huber_delta of the target, linear beyond.
    pub huber_delta: f64,
    /// Global gradient-norm clipping (0 = off).
    pub grad_clip_norm: f64,
    /// Hard target-network update every this many updates.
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

/// `[exploration]`: DQN's ε-greedy exploration on the actors (the Ape-X ladder, with Horgan et
/// al.'s constants in `actor/src/process/exploration.rs`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExplorationConfig {
    /// Env steps of each actor over which ε falls from 1 to its ladder value (0 = none).
    pub warmup_steps: u64,
}

/// `[actor_critic]`: what DDPG and TD3 share (learner/src/algo/actor_critic.rs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActorCriticConfig {
    /// n of the n-step returns, assembled on the actors.
    pub n_step: usize,
    /// Transitions per update.
    pub batch_size: usize,
    /// Global gradient-norm clipping of each network (0 = off).
    pub grad_clip_norm: f64,
    /// The output layers of μ and Q start uniform in ±output_init.
    pub output_init: f64,
    /// σ of the Gaussian exploration noise on the actors, in units of the velocity limits.
    pub noise_sigma: f64,
    /// Share of each actor's episodes driven by the Social Force robot (demonstrations).
    pub demonstrations: f64,
    /// Weight of |z|² in the actor's loss, z μ's outputs before their tanh (0 = none).
    pub pre_activation_weight: f64,
}

impl ActorCriticConfig {
    /// Checks `[actor_critic]`.
    pub fn check(&self, c: &mut Checker) {
        c.at_least_one("n_step", self.n_step as u64);
        c.at_least_one("batch_size", self.batch_size as u64);
        c.non_negative("grad_clip_norm", self.grad_clip_norm);
        c.non_negative("output_init", self.output_init);
        c.non_negative("noise_sigma", self.noise_sigma);
        c.unit("demonstrations", self.demonstrations);
        c.non_negative("pre_activation_weight", self.pre_activation_weight);
    }
}

/// `[ddpg]`: DDPG's discount, learning rates and soft target update.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DdpgConfig {
    /// Discount per control step.
    pub gamma: f64,
    /// Adam's learning rate of μ.
    pub actor_learning_rate: f64,
    /// Adam's learning rate of Q.
    pub critic_learning_rate: f64,
    /// Soft target update after every update: target ← τ online + (1 − τ) target.
    pub tau: f64,
}

impl DdpgConfig {
    /// Checks `[ddpg]`.
    pub fn check(&self, c: &mut Checker) {
        check_rates(
            c,
            self.gamma,
            self.actor_learning_rate,
            self.critic_learning_rate,
            self.tau,
        );
    }
}

/// The checks of a discount, two learning rates and a soft-update τ.
fn check_rates(c: &mut Checker, gamma: f64, actor_rate: f64, critic_rate: f64, tau: f64) {
    c.unit("gamma", gamma);
    c.positive("actor_learning_rate", actor_rate);
    c.positive("critic_learning_rate", critic_rate);
    c.require("tau", tau > 0.0 && tau <= 1.0, "must be in (0, 1]");
}

/// `[td3]`: TD3's discount, learning rates and soft target update, and what it adds to DDPG.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Td3Config {
    /// Discount per control step.
    pub gamma: f64,
    /// Adam's learning rate of μ.
    pub actor_learning_rate: f64,
    /// Adam's learning rate of the twin critics.
    pub critic_learning_rate: f64,
    /// Soft target update with each delayed actor update.
    pub tau: f64,
    /// σ of the target-policy smoothing noise on μ'(s'), in units of the velocity limits.
    pub policy_noise: f64,
    /// The smoothing noise is clipped to ±noise_clip.
    pub noise_clip: f64,
    /// The actor and the targets are updated once every policy_delay critic updates.
    pub policy_delay: u64,
}

impl Td3Config {
    /// Checks `[td3]`.
    pub fn check(&self, c: &mut Checker) {
        check_rates(
            c,
            self.gamma,
            self.actor_learning_rate,
            self.critic_learning_rate,
            self.tau,
        );
        c.non_negative("policy_noise", self.policy_noise);
        c.non_negative("noise_clip", self.noise_clip);
        c.at_least_one("policy_delay", self.policy_delay);
    }
}

/// `[ablation]`: switches that select branches no shipped recipe uses, each kept to reproduce an
/// experiment of the notebook (docs/notebook/) or a test; default.toml says which.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AblationConfig {
    /// Double DQN's target (false: the target network picks and values the next action).
    pub double_dqn: bool,
    /// Dueling heads (value + advantage) for the Q-network.
    pub dueling: bool,
    /// DDPG smooths its target action as TD3 does (`td3.policy_noise`, `td3.noise_clip`).
    pub ddpg_target_smoothing: bool,
    /// DDPG's and TD3's critic targets are capped at the most a return can pay.
    pub return_cap: bool,
    /// The replay table's sampling rule.
    pub replay_table: TableKind,
    /// DQN actors send the initial priority |δ| of their own network (Ape-X); false: the
    /// table's largest.
    pub initial_priorities: bool,
    /// How each DQN actor's ε is chosen.
    pub epsilon_schedule: EpsilonSchedule,
    /// The linear schedule's first ε.
    pub linear_epsilon_start: f64,
    /// The linear schedule's last ε.
    pub linear_epsilon_end: f64,
    /// Env steps of each actor over which the linear schedule falls.
    pub linear_epsilon_steps: u64,
    /// A stop command in the discrete grid.
    pub stop_action: bool,
    /// Two turns in place at this rate (rad/s) in the discrete grid, and a turn rate in the
    /// continuous command (0 = the robot does not turn).
    pub turn_rate: f64,
}

impl AblationConfig {
    /// Checks `[ablation]`.
    pub fn check(&self, c: &mut Checker) {
        c.unit("linear_epsilon_start", self.linear_epsilon_start);
        c.unit("linear_epsilon_end", self.linear_epsilon_end);
        c.non_negative("turn_rate", self.turn_rate);
    }
}
