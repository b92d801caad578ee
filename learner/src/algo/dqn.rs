//! Deep Q-learning with experience replay (Mnih et al. 2015; the thesis's Algorithm 2).
//!
//! One update, in the algorithm's order:
//! 1. a minibatch of transitions (s, a, R, γ^k, s') from the replay (sampled by the server);
//! 2. the target y = R + γ^k · Q̂(s', argmax_a Q(s', a)) (double DQN) or R + γ^k max_a Q̂(s', a),
//!    with γ^k = 0 when s' is terminal;
//! 3. a gradient step on the Huber loss of y − Q(s, a), weighted by the importance weights;
//! 4. every C updates, Q̂ ← Q.
//!
//! Where this differs from the paper:
//! 1. Double DQN targets (van Hasselt 2016) and n-step returns (Sutton 1988; the replay holds
//!    n-step transitions assembled by the actors), both switchable.
//! 2. Prioritized replay (Schaul 2016): the loss is weighted by importance weights and |y − Q|
//!    goes back to the replay as the new priority.
//! 3. Adam instead of RMSProp, and the gradient clipped by its global norm.
//! 4. Optional dueling heads (Wang 2016), inside the network.

use burn::prelude::*;

use super::{ActingNetwork, Algorithm, UpdateOutput};
use crate::batch::DeviceBatch;
use crate::cpu::{Adam, gradients_by_parts, huber};
use crate::train::checkpoint::{CheckpointError, CheckpointReader, CheckpointWriter};
use throng_networks::network::{NetworkSpec, QNetwork, initialize};
use throng_shared::config::{Config, DqnConfig};
use throng_shared::seed::Rng;

/// The TD target y = R + γ^k · Q̂(s', a*), a* = argmax_a Q(s', a) when the online network's
/// values `next_q_online` are given (double DQN), else the target's own argmax. All `[B, ·]`.
pub fn td_target(
    reward: Tensor<2>,
    discount: Tensor<2>,
    next_q_target: Tensor<2>,
    next_q_online: Option<Tensor<2>>,
) -> Tensor<2> {
    let next_value = match next_q_online {
        Some(online) => next_q_target.gather(1, online.argmax(1)),
        None => next_q_target.max_dim(1),
    };
    reward + discount * next_value
}

/// The DQN agent: online and target networks and the optimiser.
pub struct Dqn {
    config: DqnConfig,
    /// Double DQN's target (`ablation.double_dqn`).
    double: bool,
    online: QNetwork,
    target: QNetwork,
    optimizer: Adam,
    updates: u64,
}

impl Dqn {
    /// A fresh agent: the online network initialised from `rng` on `device` (autodiff), the
    /// target a copy of it.
    pub fn new(config: &Config, device: &Device, rng: &mut Rng) -> Self {
        let online = initialize(QNetwork::new(&NetworkSpec::q_network(config), device), rng);
        Self {
            config: config.dqn.clone(),
            double: config.ablation.double_dqn,
            target: online.valid(),
            online,
            optimizer: Adam::new(config.dqn.learning_rate, config.dqn.grad_clip_norm),
            updates: 0,
        }
    }
}

impl Algorithm for Dqn {
    /// One update on `batch` (see the module docs). Steps 2 and 3 run on the batch's two
    /// pieces at once ([`gradients_by_parts`]).
    fn update(&mut self, batch: &DeviceBatch) -> UpdateOutput {
        let c = &self.config;
        let target = &self.target;
        let online_next = self.double.then(|| self.online.valid());
        let n = batch.len() as f64;
        let (grads, loss, parts) = gradients_by_parts(&self.online, batch, |online, piece, _| {
            // 2. y = R + γ^k Q̂(s', a*), computed without gradients.
            let next_q_target = target.forward(piece.next_scans.clone(), piece.next_state.clone());
            let next_q_online = online_next
                .as_ref()
                .map(|online| online.forward(piece.next_scans.clone(), piece.next_state.clone()));
            let y = td_target(
                piece.reward.clone(),
                piece.discount.clone(),
                next_q_target,
                next_q_online,
            );

            // 3. Q(s, a) and the importance-weighted Huber loss of y − Q(s, a) (this piece's
            //    share of the batch mean).
            let q = online
                .forward(piece.scans.clone(), piece.state.clone())
                .gather(1, piece.action_index.clone()); // [rows, 1]
            let td = y - q.clone();
            let loss = (huber(td.clone(), c.huber_delta) * piece.weight.clone())
                .sum()
                .div_scalar(n);
            (loss, (q.detach(), td.detach()))
        });
        // The gradient clipped by its global norm, one Adam step.
        let (online, grad_norm) = self.optimizer.step(self.online.clone(), grads);
        self.online = online;
        self.updates += 1;

        // 4. Every C updates, Q̂ ← Q.
        if self.updates.is_multiple_of(c.target_update_interval) {
            self.target = self.online.valid();
        }
        UpdateOutput::from_parts(loss, grad_norm, parts)
    }

    /// Updates performed.
    fn updates(&self) -> u64 {
        self.updates
    }

    /// A plain copy of the online network.
    fn acting_network(&self) -> ActingNetwork {
        ActingNetwork::Q(self.online.valid())
    }

    fn mean_q(&self, scans: Tensor<3>, state: Tensor<2>) -> f32 {
        self.online
            .valid()
            .forward(scans, state)
            .max_dim(1)
            .mean()
            .into_scalar::<f32>()
    }

    /// Writes the agent's parts into a checkpoint.
    fn save(&self, w: &mut CheckpointWriter) -> Result<(), CheckpointError> {
        w.module("online.bpk", &self.online)?;
        w.module("target.bpk", &self.target)?;
        w.optimizer("adam.state", &self.optimizer)
    }

    /// Restores the agent's parts from a checkpoint taken after `updates` updates.
    fn load(&mut self, r: &CheckpointReader, updates: u64) -> Result<(), CheckpointError> {
        self.online = r.module("online.bpk", self.online.clone())?;
        self.target = r.module("target.bpk", self.target.clone())?;
        r.optimizer("adam.state", &mut self.optimizer, &self.online)?;
        self.updates = updates;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::tests::t;

    #[test]
    fn double_dqn_targets_match_hand_computed_values() {
        // Two transitions, three actions.
        let reward = t(&[1.0, -0.5], 2);
        let discount = t(&[0.9, 0.0], 2); // the second is terminal
        let next_q_target = t(&[2.0, 5.0, 1.0, 3.0, 4.0, 9.0], 2);
        let next_q_online = t(&[0.1, 0.2, 0.9, 7.0, 0.0, 0.0], 2);
        // Double: a* = [2, 0] from the online net, valued by the target: 1.0 and 3.0.
        let y: Vec<f32> = td_target(
            reward.clone(),
            discount.clone(),
            next_q_target.clone(),
            Some(next_q_online),
        )
        .into_data()
        .iter::<f32>()
        .collect();
        assert_eq!(y, vec![1.0 + 0.9 * 1.0, -0.5]);
        // Plain DQN: max of the target: 5.0 (and nothing after the terminal one).
        let y: Vec<f32> = td_target(reward, discount, next_q_target, None)
            .into_data()
            .iter::<f32>()
            .collect();
        assert_eq!(y, vec![1.0 + 0.9 * 5.0, -0.5]);
    }

    #[test]
    fn an_n_step_transition_bootstraps_with_gamma_to_the_k() {
        // R = 1 + 0.9·2 + 0.81·3 = 5.23 over k = 3 steps, γ³ = 0.729, Q̂(s', a*) = 10.
        let y: Vec<f32> = td_target(t(&[5.23], 1), t(&[0.729], 1), t(&[10.0, 2.0], 1), None)
            .into_data()
            .iter::<f32>()
            .collect();
        assert!((y[0] - (5.23 + 7.29)).abs() < 1e-5);
    }
}
