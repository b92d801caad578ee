//! Deep deterministic policy gradient (Lillicrap et al. 2015; the thesis's Algorithm 3).
//!
//! One update, in the algorithm's order:
//! 1. a minibatch of transitions (s, a, R, γ^k, s') from the replay;
//! 2. the critic's target y = R + γ^k · Q'(s', μ'(s')), from the target networks;
//! 3. a critic step on the importance-weighted squared error of y − Q(s, a);
//! 4. an actor step along ∇_θ Q(s, μ_θ(s)), i.e. on the loss −mean Q(s, μ(s));
//! 5. soft target updates θ' ← τθ + (1 − τ)θ' for both networks.
//!
//! μ's output is already the action the robot executes (`project_actions`, the projection
//! the actors apply to μ(s) + noise before they store a transition), so the critic is trained
//! on, and the actor climbs, only actions the robot can perform.
//!
//! Where this differs from the paper:
//! 1. n-step returns and prioritized replay (Ape-X DPG; the actors send no initial priorities:
//!    they hold no critic, so new transitions take the replay's maximum).
//! 2. Exploration noise (Gaussian or Ornstein–Uhlenbeck, `ddpg.noise`) is added on the actors.
//! 3. No L2 weight decay on the critic; gradients clipped by their global norm instead.
//! 4. The actor's loss adds a small penalty on μ's values before its tanh
//!    (`actor_critic.pre_activation_weight`), so that the tanh cannot saturate (see [`actor_step`]).
//! 5. Q'(s', μ'(s')) is capped at the most a return from s' can pay ([`ReturnCap`]), so that the
//!    single critic's overestimation cannot feed on itself.
//! 6. Where `ablation.ddpg_target_smoothing` asks for it, μ'(s') is smoothed as TD3 smooths it
//!    ([`TargetSmoothing`]): TD3's other pieces (twin critics, delayed updates) left out.
//!
//! The critic and actor steps are shared with TD3 (`actor_critic.rs`).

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
use throng_shared::config::{Config, DdpgConfig};
use throng_shared::seed::Rng;

/// The DDPG agent.
pub struct Ddpg {
    config: DdpgConfig,
    pre_activation_weight: f64,
    actor: PolicyNetwork,
    critic: CriticNetwork,
    actor_target: PolicyNetwork,
    critic_target: CriticNetwork,
    actor_optimizer: Adam,
    critic_optimizer: Adam,
    return_cap: Option<ReturnCap>,
    smoothing: Option<TargetSmoothing>,
    updates: u64,
}

impl Ddpg {
    /// A fresh agent on `device` (autodiff), targets equal to the networks.
    pub fn new(config: &Config, device: &Device, rng: &mut Rng) -> Self {
        let actor = new_policy(config, device, rng);
        let critic = new_critic(config, device, rng);
        Self {
            config: config.ddpg.clone(),
            pre_activation_weight: config.actor_critic.pre_activation_weight,
            actor_target: actor.valid(),
            critic_target: critic.valid(),
            actor,
            critic,
            actor_optimizer: adam(config.ddpg.actor_learning_rate, config),
            critic_optimizer: adam(config.ddpg.critic_learning_rate, config),
            return_cap: ReturnCap::new(config),
            smoothing: config
                .ablation
                .ddpg_target_smoothing
                .then(|| TargetSmoothing::new(config)),
            updates: 0,
        }
    }
}

impl Algorithm for Ddpg {
    /// One update on `batch` (see the module docs). The loss reported is the critic's.
    fn update(&mut self, batch: &DeviceBatch) -> UpdateOutput {
        let c = &self.config;
        // 2. y = R + γ^k Q'(s', μ'(s')), μ'(s') smoothed if asked and Q' capped, on the
        // batch's pieces at once.
        let noise = self.smoothing.as_mut().map(|s| s.draw(&batch.action));
        let (actor_target, critic_target) = (&self.actor_target, &self.critic_target);
        let return_cap = self.return_cap;
        let y = map_parts(batch, |piece, start| {
            let next_action =
                actor_target.forward(piece.next_scans.clone(), piece.next_state.clone());
            let next_action = match &noise {
                Some(noise) => noise.smooth(next_action, start),
                None => next_action,
            };
            let next_q = critic_target.forward(
                piece.next_scans.clone(),
                piece.next_state.clone(),
                next_action,
            );
            let next_q = capped(return_cap, next_q, piece.next_state.clone());
            piece.reward.clone() + piece.discount.clone() * next_q
        });

        // 3. Critic step.
        let (critic, step) = critic_step(self.critic.clone(), &mut self.critic_optimizer, batch, y);
        self.critic = critic;

        // 4. Actor step.
        self.actor = actor_step(
            self.actor.clone(),
            &mut self.actor_optimizer,
            &self.critic,
            batch,
            self.pre_activation_weight,
        );

        // 5. Soft target updates.
        (self.actor_target, self.critic_target) = rayon::join(
            || soft_update(self.actor_target.clone(), &self.actor.valid(), c.tau),
            || soft_update(self.critic_target.clone(), &self.critic.valid(), c.tau),
        );
        self.updates += 1;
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

    /// Mean Q(s, μ(s)) over the given states.
    fn mean_q(&self, scans: Tensor<3>, state: Tensor<2>) -> f32 {
        mean_q_of_policy(&self.actor, &self.critic, scans, state)
    }

    /// μ against the critic on the given states.
    fn policy_diagnostics(&self, scans: Tensor<3>, state: Tensor<2>) -> Option<PolicyDiagnostics> {
        Some(policy_diagnostics(&self.actor, &self.critic, scans, state))
    }

    /// Writes the agent's parts into a checkpoint.
    fn save(&self, w: &mut CheckpointWriter) -> Result<(), CheckpointError> {
        w.module("actor.bpk", &self.actor)?;
        w.module("critic.bpk", &self.critic)?;
        w.module("actor_target.bpk", &self.actor_target)?;
        w.module("critic_target.bpk", &self.critic_target)?;
        w.optimizer("actor_adam.state", &self.actor_optimizer)?;
        w.optimizer("critic_adam.state", &self.critic_optimizer)?;
        match &self.smoothing {
            Some(smoothing) => smoothing.save(w),
            None => Ok(()),
        }
    }

    /// Restores the agent's parts from a checkpoint taken after `updates` updates.
    fn load(&mut self, r: &CheckpointReader, updates: u64) -> Result<(), CheckpointError> {
        self.actor = r.module("actor.bpk", self.actor.clone())?;
        self.critic = r.module("critic.bpk", self.critic.clone())?;
        self.actor_target = r.module("actor_target.bpk", self.actor_target.clone())?;
        self.critic_target = r.module("critic_target.bpk", self.critic_target.clone())?;
        r.optimizer("actor_adam.state", &mut self.actor_optimizer, &self.actor)?;
        r.optimizer(
            "critic_adam.state",
            &mut self.critic_optimizer,
            &self.critic,
        )?;
        if let Some(smoothing) = &mut self.smoothing {
            smoothing.load(r)?;
        }
        self.updates = updates;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::actor_critic::tests::{assert_close, expected_priorities};
    use crate::batch::tests::{tiny_batch, tiny_config};
    use crate::cpu::training_device;
    use throng_shared::config::Backend;

    /// A DDPG agent (initialised from `seed`) whose target critic varies strongly with its
    /// inputs (output layer drawn in ±500), a batch of 32 (seed + 1), the priorities its next
    /// update must report when the target action is `target_action(μ'(s'))`, and how many targets
    /// lie above the cap ([`expected_priorities`]).
    fn steep_target_case(
        config: &Config,
        seed: u64,
        target_action: impl FnOnce(Tensor<2>) -> Tensor<2>,
    ) -> (Ddpg, DeviceBatch, Vec<f32>, usize) {
        let device = training_device(Backend::Flex);
        let batch = tiny_batch(config, 32, 1.0, seed + 1);
        let mut agent = Ddpg::new(config, &device, &mut Rng::new(seed));
        agent.critic_target = agent
            .critic_target
            .clone()
            .with_small_output(&mut Rng::new(seed + 2), 500.0);
        let next_action = agent
            .actor_target
            .forward(batch.next_scans.clone(), batch.next_state.clone());
        let next_q = agent.critic_target.forward(
            batch.next_scans.clone(),
            batch.next_state.clone(),
            target_action(next_action),
        );
        let q = agent.critic.forward(
            batch.scans.clone(),
            batch.state.clone(),
            batch.action.clone(),
        );
        let (expected, above) = expected_priorities(config, &batch, &[next_q], q);
        (agent, batch, expected, above)
    }

    #[test]
    fn the_update_caps_the_target_critic_at_what_a_return_can_pay() {
        // A target critic far above any return (its output layer drawn in ±500): with the cap,
        // the priorities are those of the capped target; without it, of the raw one.
        for return_cap in [true, false] {
            let mut config = tiny_config("ddpg");
            config.ablation.return_cap = return_cap;
            let (mut agent, batch, expected, above) = steep_target_case(&config, 41, |a| a);
            assert_close(&agent.update(&batch).td_abs, &expected);
            assert!(above > 0, "no target above the cap");
        }
    }

    #[test]
    fn the_update_smooths_the_target_action_only_when_asked() {
        // A target critic that varies strongly with the action (output layer in ±500), no cap:
        // the priorities are those of y = R + γ^k Q'(s', ã), ã μ'(s') smoothed by the noise
        // the run seed's generator draws first, or μ'(s') itself with smoothing off.
        let mut priorities = Vec::new();
        for target_smoothing in [false, true] {
            let mut config = tiny_config("ddpg");
            config.ablation.return_cap = false;
            config.ablation.ddpg_target_smoothing = target_smoothing;
            let (mut agent, batch, expected, _) = steep_target_case(&config, 61, |a| {
                if target_smoothing {
                    TargetSmoothing::new(&config).draw(&a).smooth(a, 0)
                } else {
                    a
                }
            });
            assert_close(&agent.update(&batch).td_abs, &expected);
            priorities.push(expected);
        }
        let moved = priorities[0]
            .iter()
            .zip(&priorities[1])
            .filter(|(a, b)| (*a - *b).abs() > 1e-2)
            .count();
        assert!(moved > 16, "smoothing moved only {moved} of 32 targets");
    }

    #[test]
    fn a_smoothing_agent_resumed_from_a_checkpoint_updates_as_the_original() {
        // The smoothing generator is part of the checkpoint: after a save and a load into a
        // fresh agent (another initial seed), the next update reports the same priorities.
        let device = training_device(Backend::Flex);
        let mut config = tiny_config("ddpg");
        config.ablation.ddpg_target_smoothing = true;
        let batch = tiny_batch(&config, 16, 1.0, 72);
        let mut agent = Ddpg::new(&config, &device, &mut Rng::new(71));
        agent.update(&batch);
        let root = std::env::temp_dir().join(format!("throng-ddpg-smooth-{}", std::process::id()));
        let mut w = CheckpointWriter::create(&root, agent.updates()).unwrap();
        agent.save(&mut w).unwrap();
        let dir = w.finish().unwrap();
        let mut resumed = Ddpg::new(&config, &device, &mut Rng::new(99));
        resumed
            .load(&CheckpointReader::open(&dir).unwrap(), agent.updates())
            .unwrap();
        let _ = std::fs::remove_dir_all(&root);
        assert_eq!(
            resumed.update(&batch).td_abs,
            agent.update(&batch).td_abs,
            "the resumed agent drew other noise or holds other networks"
        );
    }

    #[test]
    fn an_update_fits_the_critic_and_raises_the_policys_q() {
        let config = tiny_config("ddpg");
        let device = training_device(Backend::Flex);
        let mut agent = Ddpg::new(&config, &device, &mut Rng::new(3));
        let batch = tiny_batch(&config, 32, 1.0, 4);
        let first = agent.update(&batch);
        let q_before = agent.mean_q(batch.scans.clone(), batch.state.clone());
        let mut last = first.clone();
        for _ in 0..60 {
            last = agent.update(&batch);
        }
        assert!(last.loss < first.loss, "{} → {}", first.loss, last.loss);
        let q_after = agent.mean_q(batch.scans.clone(), batch.state.clone());
        // The actor climbs the critic (the critic moves too, but toward the same rewards).
        assert!(q_after > q_before - 1e-3, "{q_before} → {q_after}");
        assert_eq!(agent.updates(), 61);
    }
}
