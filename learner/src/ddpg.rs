//! Deep deterministic policy gradient (Lillicrap et al. 2015; the thesis's Algorithm 3).
//!
//! One update, in the algorithm's order:
//! 1. a minibatch of transitions (s, a, R, γ^k, s') from the replay;
//! 2. the critic's target y = R + γ^k · Q'(s', μ'(s')), from the target networks;
//! 3. a critic step on the importance-weighted squared error of y − Q(s, a);
//! 4. an actor step along ∇_θ Q(s, μ_θ(s)), i.e. on the loss −mean Q(s, μ(s));
//! 5. soft target updates θ' ← τθ + (1 − τ)θ' for both networks.
//!
//! Where this differs from the paper:
//! 1. n-step returns and prioritized replay, as for DQN (the actors send no initial priorities:
//!    they hold no critic, so new transitions take the replay's maximum).
//! 2. Exploration noise (Ornstein–Uhlenbeck, θ 0.15, σ 0.2 decaying) is added on the actors.
//! 3. No L2 weight decay on the critic; gradients clipped by their global norm instead.

use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::prelude::*;

use crate::batch::DeviceBatch;
use crate::checkpoint::{CheckpointError, CheckpointReader, CheckpointWriter};
use crate::dqn::UpdateOutput;
use crate::optim::{adam, clip_global_norm, soft_update};
use throng_shared::config::{Config, DdpgConfig};
use throng_shared::network::{CriticNetwork, NetworkSpec, PolicyNetwork, initialize};
use throng_shared::seed::Rng;

/// The DDPG agent.
pub struct Ddpg {
    config: DdpgConfig,
    actor: PolicyNetwork,
    critic: CriticNetwork,
    actor_target: PolicyNetwork,
    critic_target: CriticNetwork,
    actor_optimizer: ModuleOptimizer,
    critic_optimizer: ModuleOptimizer,
    updates: u64,
}

impl Ddpg {
    /// A fresh agent on `device` (autodiff), targets equal to the networks.
    pub fn new(config: &Config, device: &Device, rng: &mut Rng) -> Self {
        let actor = initialize(
            PolicyNetwork::new(&NetworkSpec::policy(config), device),
            rng,
        );
        let critic = initialize(
            CriticNetwork::new(&NetworkSpec::critic(config), device),
            rng,
        );
        Self {
            config: config.ddpg.clone(),
            actor_target: actor.valid(),
            critic_target: critic.valid(),
            actor,
            critic,
            actor_optimizer: adam(),
            critic_optimizer: adam(),
            updates: 0,
        }
    }

    /// Updates performed.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// One update on `batch` (see the module docs). The loss reported is the critic's.
    pub fn update(&mut self, batch: &DeviceBatch) -> UpdateOutput {
        let c = &self.config;
        // 2. y = R + γ^k Q'(s', μ'(s')).
        let next_action = self
            .actor_target
            .forward(batch.next_scans.clone(), batch.next_state.clone());
        let next_q = self.critic_target.forward(
            batch.next_scans.clone(),
            batch.next_state.clone(),
            next_action,
        );
        let y = batch.reward.clone() + batch.discount.clone() * next_q;

        // 3. Critic: importance-weighted squared error of y − Q(s, a).
        let q = self.critic.forward(
            batch.scans.clone(),
            batch.state.clone(),
            batch.action.clone(),
        );
        let td = y - q.clone();
        let critic_loss = (td.clone().square() * batch.weight.clone()).mean();
        let mut grads = GradientsParams::from_grads(critic_loss.backward(), &self.critic);
        let grad_norm = clip_global_norm(&self.critic, &mut grads, c.grad_clip_norm);
        self.critic =
            self.critic_optimizer
                .step(c.critic_learning_rate, self.critic.clone(), grads);

        // 4. Actor: ascend Q(s, μ(s)). The critic is a plain copy here: the gradient reaches
        //    the action through its weights without computing the critic's own gradients.
        let action = self.actor.forward(batch.scans.clone(), batch.state.clone());
        let actor_loss = -self
            .critic
            .valid()
            .forward(batch.scans.clone(), batch.state.clone(), action)
            .mean();
        let mut grads = GradientsParams::from_grads(actor_loss.backward(), &self.actor);
        clip_global_norm(&self.actor, &mut grads, c.grad_clip_norm);
        self.actor = self
            .actor_optimizer
            .step(c.actor_learning_rate, self.actor.clone(), grads);

        // 5. Soft target updates.
        self.actor_target = soft_update(self.actor_target.clone(), &self.actor.valid(), c.tau);
        self.critic_target = soft_update(self.critic_target.clone(), &self.critic.valid(), c.tau);
        self.updates += 1;
        UpdateOutput {
            loss: critic_loss.into_scalar::<f32>(),
            mean_q: q.mean().into_scalar::<f32>(),
            td_abs: td.abs().into_data().iter::<f32>().collect(),
            grad_norm: grad_norm as f32,
        }
    }

    /// The network the actors act with (a plain copy of μ).
    pub fn acting_network(&self) -> PolicyNetwork {
        self.actor.valid()
    }

    /// Mean Q(s, μ(s)) over the given states.
    pub fn mean_q_of_policy(&self, scans: Tensor<3>, state: Tensor<2>) -> f32 {
        let action = self.actor.valid().forward(scans.clone(), state.clone());
        self.critic
            .valid()
            .forward(scans, state, action)
            .mean()
            .into_scalar::<f32>()
    }

    /// Writes the agent's parts into a checkpoint.
    pub fn save(&self, w: &mut CheckpointWriter) -> Result<(), CheckpointError> {
        w.module("actor.bpk", &self.actor)?;
        w.module("critic.bpk", &self.critic)?;
        w.module("actor_target.bpk", &self.actor_target)?;
        w.module("critic_target.bpk", &self.critic_target)?;
        w.optimizer("actor_adam.bpk", &self.actor_optimizer)?;
        w.optimizer("critic_adam.bpk", &self.critic_optimizer)
    }

    /// Restores the agent's parts from a checkpoint taken after `updates` updates.
    pub fn load(&mut self, r: &CheckpointReader, updates: u64) -> Result<(), CheckpointError> {
        self.actor = r.module("actor.bpk", self.actor.clone())?;
        self.critic = r.module("critic.bpk", self.critic.clone())?;
        self.actor_target = r.module("actor_target.bpk", self.actor_target.clone())?;
        self.critic_target = r.module("critic_target.bpk", self.critic_target.clone())?;
        self.actor_optimizer = r.optimizer("actor_adam.bpk", adam())?;
        self.critic_optimizer = r.optimizer("critic_adam.bpk", adam())?;
        self.updates = updates;
        Ok(())
    }
}
