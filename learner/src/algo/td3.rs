//! Twin delayed deep deterministic policy gradient (TD3; Fujimoto, van Hoof and Meger 2018,
//! Algorithm 1).
//!
//! One update, in the paper's order:
//! 1. a minibatch of transitions (s, a, R, γ^k, s') from the replay;
//! 2. target-policy smoothing: ã = μ'(s') + clip(ε, −c, c), ε ~ N(0, σ̃), projected onto the
//!    executable actions (`project_actions`, as every action is);
//! 3. the clipped double-Q target y = R + γ^k · min(Q'₁(s', ã), Q'₂(s', ã));
//! 4. a step of each critic on the importance-weighted squared error of y − Q_i(s, a);
//! 5. every `policy_delay` updates: an actor step along ∇_θ Q₁(s, μ_θ(s)), then soft updates
//!    θ' ← τθ + (1 − τ)θ' of the actor and both critics' targets.
//!
//! As in `ddpg.rs` (whose critic and actor steps, in `actor_critic.rs`, this shares): n-step returns, prioritized
//! replay (the new priority is |y − Q₁(s, a)|), exploration noise on the actors, gradient-norm
//! clipping, the penalty on μ's pre-activations in the actor's loss, the cap on the target
//! critics' values (`ReturnCap`). The smoothing noise is drawn from the learner's own
//! generator, seeded from the run seed and kept in checkpoints, so lockstep runs stay
//! byte-identical.

use burn::prelude::*;

use super::actor_critic::{
    TargetSmoothing, actor_step, adam, critic_step, mean_q_of_policy, new_critic, new_policy,
    policy_diagnostics,
};
use super::task::{ReturnCap, capped};
use super::{ActingNetwork, Algorithm, PolicyDiagnostics, UpdateOutput};
use crate::batch::DeviceBatch;
use crate::cpu::{Adam, map_parts, soft_update};
use crate::train::checkpoint::{CheckpointError, CheckpointReader, CheckpointWriter};
use throng_networks::network::{CriticNetwork, PolicyNetwork};
use throng_shared::config::{Config, Td3Config};
use throng_shared::seed::Rng;

/// The clipped double-Q target y = R + γ^k · min(Q'₁, Q'₂), all `[B, 1]`.
pub fn twin_target(
    reward: Tensor<2>,
    discount: Tensor<2>,
    next_q1: Tensor<2>,
    next_q2: Tensor<2>,
) -> Tensor<2> {
    reward + discount * next_q1.min_pair(next_q2)
}

/// The TD3 agent.
pub struct Td3 {
    config: Td3Config,
    pre_activation_weight: f64,
    actor: PolicyNetwork,
    critics: [CriticNetwork; 2],
    actor_target: PolicyNetwork,
    critic_targets: [CriticNetwork; 2],
    actor_optimizer: Adam,
    critic_optimizers: [Adam; 2],
    smoothing: TargetSmoothing,
    return_cap: Option<ReturnCap>,
    updates: u64,
}

impl Td3 {
    /// A fresh agent on `device` (autodiff), targets equal to the networks.
    pub fn new(config: &Config, device: &Device, rng: &mut Rng) -> Self {
        let actor = new_policy(config, device, rng);
        let critics = [
            new_critic(config, device, rng),
            new_critic(config, device, rng),
        ];
        Self {
            config: config.td3.clone(),
            pre_activation_weight: config.actor_critic.pre_activation_weight,
            actor_target: actor.valid(),
            critic_targets: [critics[0].valid(), critics[1].valid()],
            actor,
            critics,
            actor_optimizer: adam(config.td3.actor_learning_rate, config),
            critic_optimizers: [
                adam(config.td3.critic_learning_rate, config),
                adam(config.td3.critic_learning_rate, config),
            ],
            smoothing: TargetSmoothing::new(config),
            return_cap: ReturnCap::new(config),
            updates: 0,
        }
    }
}

impl Algorithm for Td3 {
    /// One update on `batch` (see the module docs). The loss and Q reported are critic 1's.
    fn update(&mut self, batch: &DeviceBatch) -> UpdateOutput {
        // 2. ã = project(μ'(s') + clip(ε, −c, c)), the noise drawn for the whole batch.
        let noise = self.smoothing.draw(&batch.action);
        let (actor_target, critic_targets) = (&self.actor_target, &self.critic_targets);
        let return_cap = self.return_cap;
        let y = map_parts(batch, |piece, start| {
            let next_action =
                actor_target.forward(piece.next_scans.clone(), piece.next_state.clone());
            let next_action = noise.smooth(next_action, start);

            // 3. y = R + γ^k min(Q'₁(s', ã), Q'₂(s', ã)), each Q'ᵢ capped.
            let [next_q1, next_q2] = critic_targets.each_ref().map(|target| {
                let next_q = target.forward(
                    piece.next_scans.clone(),
                    piece.next_state.clone(),
                    next_action.clone(),
                );
                capped(return_cap, next_q, piece.next_state.clone())
            });
            twin_target(
                piece.reward.clone(),
                piece.discount.clone(),
                next_q1,
                next_q2,
            )
        });

        // 4. Both critics toward y, side by side (one per core).
        let c = &self.config;
        let [critic1, critic2] = self.critics.clone();
        let [optimizer1, optimizer2] = &mut self.critic_optimizers;
        let ((critic1, step), (critic2, _)) = rayon::join(
            || critic_step(critic1, optimizer1, batch, y.clone()),
            || critic_step(critic2, optimizer2, batch, y.clone()),
        );
        self.critics = [critic1, critic2];
        self.updates += 1;

        // 5. Delayed: the actor along Q₁, then the soft target updates.
        if self.updates.is_multiple_of(c.policy_delay) {
            self.actor = actor_step(
                self.actor.clone(),
                &mut self.actor_optimizer,
                &self.critics[0],
                batch,
                self.pre_activation_weight,
            );
            self.actor_target = soft_update(self.actor_target.clone(), &self.actor.valid(), c.tau);
            for (target, critic) in self.critic_targets.iter_mut().zip(&self.critics) {
                *target = soft_update(target.clone(), &critic.valid(), c.tau);
            }
        }
        step
    }

    /// Updates performed.
    fn updates(&self) -> u64 {
        self.updates
    }

    /// A plain copy of μ.
    fn acting_network(&self) -> ActingNetwork {
        ActingNetwork::Policy(self.actor.valid())
    }

    /// Mean Q₁(s, μ(s)) over the given states.
    fn mean_q(&self, scans: Tensor<3>, state: Tensor<2>) -> f32 {
        mean_q_of_policy(&self.actor, &self.critics[0], scans, state)
    }

    /// μ against the first critic on the given states.
    fn policy_diagnostics(&self, scans: Tensor<3>, state: Tensor<2>) -> Option<PolicyDiagnostics> {
        Some(policy_diagnostics(
            &self.actor,
            &self.critics[0],
            scans,
            state,
        ))
    }

    /// Writes the agent's parts into a checkpoint.
    fn save(&self, w: &mut CheckpointWriter) -> Result<(), CheckpointError> {
        w.module("actor.bpk", &self.actor)?;
        w.module("actor_target.bpk", &self.actor_target)?;
        w.optimizer("actor_adam.state", &self.actor_optimizer)?;
        for i in 0..2 {
            w.module(&format!("critic{}.bpk", i + 1), &self.critics[i])?;
            w.module(
                &format!("critic{}_target.bpk", i + 1),
                &self.critic_targets[i],
            )?;
            w.optimizer(
                &format!("critic{}_adam.state", i + 1),
                &self.critic_optimizers[i],
            )?;
        }
        self.smoothing.save(w)
    }

    /// Restores the agent's parts from a checkpoint taken after `updates` updates.
    fn load(&mut self, r: &CheckpointReader, updates: u64) -> Result<(), CheckpointError> {
        self.actor = r.module("actor.bpk", self.actor.clone())?;
        self.actor_target = r.module("actor_target.bpk", self.actor_target.clone())?;
        r.optimizer("actor_adam.state", &mut self.actor_optimizer, &self.actor)?;
        for i in 0..2 {
            self.critics[i] = r.module(&format!("critic{}.bpk", i + 1), self.critics[i].clone())?;
            self.critic_targets[i] = r.module(
                &format!("critic{}_target.bpk", i + 1),
                self.critic_targets[i].clone(),
            )?;
            r.optimizer(
                &format!("critic{}_adam.state", i + 1),
                &mut self.critic_optimizers[i],
                &self.critics[i],
            )?;
        }
        self.smoothing.load(r)?;
        self.updates = updates;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::actor_critic::tests::{assert_close, expected_priorities};
    use crate::algo::tests::t;
    use crate::batch::tests::{tiny_batch, tiny_config};
    use crate::cpu::training_device;
    use throng_networks::weights::flatten;
    use throng_shared::config::Backend;

    fn values(x: Tensor<2>) -> Vec<f32> {
        x.into_data().iter::<f32>().collect()
    }

    #[test]
    fn the_target_takes_the_smaller_twin() {
        let y = twin_target(
            t(&[1.0, -0.5, 0.0], 3),
            t(&[0.9, 0.0, 0.5], 3),
            t(&[2.0, 7.0, -4.0], 3),
            t(&[3.0, 1.0, -2.0], 3),
        );
        // 1 + 0.9·min(2, 3); −0.5 + 0 (terminal); 0 + 0.5·min(−4, −2).
        assert_eq!(values(y), vec![1.0 + 0.9 * 2.0, -0.5, 0.5 * -4.0]);
    }

    #[test]
    fn each_twin_target_is_capped_at_what_a_return_can_pay() {
        // Both target critics far above any return (output layers in ±500), no smoothing noise:
        // the priorities are those of y = R + γ^k min(Q'₁, Q'₂, cap) with the cap, of
        // R + γ^k min(Q'₁, Q'₂) without it.
        let device = training_device(Backend::Flex);
        for return_cap in [true, false] {
            let mut config = tiny_config("td3");
            config.ablation.return_cap = return_cap;
            config.td3.policy_noise = 0.0;
            let batch = tiny_batch(&config, 32, 1.0, 52);
            let mut agent = Td3::new(&config, &device, &mut Rng::new(51));
            let mut rng = Rng::new(53);
            for target in &mut agent.critic_targets {
                *target = target.clone().with_small_output(&mut rng, 500.0);
            }
            let next_action = agent
                .actor_target
                .forward(batch.next_scans.clone(), batch.next_state.clone());
            let next_q = agent.critic_targets.each_ref().map(|target| {
                target.forward(
                    batch.next_scans.clone(),
                    batch.next_state.clone(),
                    next_action.clone(),
                )
            });
            let q = agent.critics[0].forward(
                batch.scans.clone(),
                batch.state.clone(),
                batch.action.clone(),
            );
            let (expected, above) = expected_priorities(&config, &batch, &next_q, q);
            assert_close(&agent.update(&batch).td_abs, &expected);
            assert!(above > 0, "no target above the cap");
        }
    }

    #[test]
    fn the_actor_and_targets_move_only_every_policy_delay_updates() {
        let config = tiny_config("td3");
        assert_eq!(config.td3.policy_delay, 2);
        let device = training_device(Backend::Flex);
        let mut agent = Td3::new(&config, &device, &mut Rng::new(1));
        let batch = tiny_batch(&config, 16, 1.0, 2);
        let actor0 = flatten(&agent.actor.valid());
        let target0 = flatten(&agent.critic_targets[0]);
        let critic0 = flatten(&agent.critics[0].valid());

        agent.update(&batch); // update 1: critics only
        assert_eq!(flatten(&agent.actor.valid()), actor0);
        assert_eq!(flatten(&agent.critic_targets[0]), target0);
        let critic1 = flatten(&agent.critics[0].valid());
        assert_ne!(critic1, critic0);

        agent.update(&batch); // update 2: actor and targets too
        let actor2 = flatten(&agent.actor.valid());
        assert_ne!(actor2, actor0);
        // The soft update moved each target parameter by τ of its gap to the critic.
        let tau = config.td3.tau as f32;
        let critic2 = flatten(&agent.critics[0].valid());
        let target2 = flatten(&agent.critic_targets[0]);
        for ((t2, t0), c2) in target2.iter().zip(&target0).zip(&critic2) {
            let expected = t0 + tau * (c2 - t0);
            assert!((t2 - expected).abs() <= 1e-6 * (1.0 + expected.abs()));
        }
        assert_eq!(agent.updates(), 2);
    }

    #[test]
    fn the_twins_start_different_and_learn_the_same_batch() {
        let config = tiny_config("td3");
        let device = training_device(Backend::Flex);
        let mut agent = Td3::new(&config, &device, &mut Rng::new(4));
        assert_ne!(
            flatten(&agent.critics[0].valid()),
            flatten(&agent.critics[1].valid())
        );
        let batch = tiny_batch(&config, 32, 1.0, 5);
        let first = agent.update(&batch);
        let mut last = first.clone();
        for _ in 0..60 {
            last = agent.update(&batch);
        }
        assert!(last.loss < first.loss, "{} → {}", first.loss, last.loss);
    }
}
