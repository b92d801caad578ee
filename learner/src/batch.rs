//! Training batches: sampled transitions from the replay server laid out as tensors.
//!
//! A [`HostBatch`] is filled straight from the response in shared memory (one pass converting
//! u16 millimetres to the networks' f32 inputs); [`HostBatch::to_device`] makes the tensors.
//! The sampling thread (`train/sampling.rs`) does both while the previous update runs.

use burn::prelude::*;
use throng_networks::network::ObservationBatch;
use throng_shared::config::Config;
use throng_shared::wire::{NO_ACTION_INDEX, SampledTransition};

/// A batch in host memory, reused from one sample to the next.
#[derive(Debug, Clone)]
pub struct HostBatch {
    /// s: `[B, beams, FRAMES]` and `[B, STATE_DIM]`.
    pub obs: ObservationBatch,
    /// s': the same shapes.
    pub next: ObservationBatch,
    /// Discrete action indices `[B]`.
    pub action_index: Vec<i32>,
    /// Continuous actions `[B, action_dim]`.
    pub action: Vec<f32>,
    /// n-step returns `[B]`.
    pub reward: Vec<f32>,
    /// γ^k, 0 at terminal states `[B]`.
    pub discount: Vec<f32>,
    /// Importance weights `[B]`.
    pub weight: Vec<f32>,
    /// Replay keys, for the priority updates.
    pub keys: Vec<u64>,
    action_dim: usize,
    parts: usize,
}

/// A batch as tensors on the training device.
#[derive(Debug, Clone)]
pub struct DeviceBatch {
    /// `[B, beams, FRAMES]`.
    pub scans: Tensor<3>,
    /// `[B, STATE_DIM]`.
    pub state: Tensor<2>,
    /// `[B, beams, FRAMES]`.
    pub next_scans: Tensor<3>,
    /// `[B, STATE_DIM]`.
    pub next_state: Tensor<2>,
    /// `[B, 1]`.
    pub action_index: Tensor<2, Int>,
    /// `[B, action_dim]`.
    pub action: Tensor<2>,
    /// `[B, 1]`.
    pub reward: Tensor<2>,
    /// `[B, 1]`.
    pub discount: Tensor<2>,
    /// `[B, 1]`.
    pub weight: Tensor<2>,
    /// The replay keys, in batch order.
    pub keys: Vec<u64>,
    /// Into how many pieces [`DeviceBatch::pieces`] cuts the batch (`learner.batch_parts`).
    pub parts: usize,
}

impl HostBatch {
    /// An empty batch for `config`'s observations and actions.
    pub fn new(config: &Config) -> Self {
        Self {
            obs: ObservationBatch::for_config(config),
            next: ObservationBatch::for_config(config),
            action_index: Vec::new(),
            action: Vec::new(),
            reward: Vec::new(),
            discount: Vec::new(),
            weight: Vec::new(),
            keys: Vec::new(),
            action_dim: config.continuous_action_dim(),
            parts: config.learner.batch_parts,
        }
    }

    /// Transitions in the batch.
    pub fn len(&self) -> usize {
        self.keys.len()
    }

    /// Whether the batch is empty.
    pub fn is_empty(&self) -> bool {
        self.keys.is_empty()
    }

    /// Refills the batch from sampled transitions.
    pub fn fill(&mut self, items: &[SampledTransition]) {
        self.obs.clear();
        self.next.clear();
        self.action_index.clear();
        self.action.clear();
        self.reward.clear();
        self.discount.clear();
        self.weight.clear();
        self.keys.clear();
        for item in items {
            let t = &item.transition;
            self.obs.push(&t.obs);
            self.next.push(&t.next_obs);
            // Continuous transitions carry no index; 0 is a placeholder DDPG never reads.
            self.action_index
                .push(if t.action_index == NO_ACTION_INDEX {
                    0
                } else {
                    t.action_index as i32
                });
            self.action.extend_from_slice(&t.action[..self.action_dim]);
            self.reward.push(t.reward);
            self.discount.push(t.discount);
            self.weight.push(item.weight);
            self.keys.push(item.key);
        }
    }

    /// The batch as tensors on `device`.
    pub fn to_device(&self, device: &Device) -> DeviceBatch {
        let b = self.len();
        let (scans, state) = self.obs.to_tensors(device);
        let (next_scans, next_state) = self.next.to_tensors(device);
        let column =
            |v: &[f32]| Tensor::<2>::from_data(TensorData::new(v.to_vec(), [b, 1]), device);
        // A continuous action of a discrete (DQN) transition is unused: actions are always laid
        // out, the agents read what they need.
        DeviceBatch {
            scans,
            state,
            next_scans,
            next_state,
            action_index: Tensor::<2, Int>::from_data(
                TensorData::new(self.action_index.clone(), [b, 1]),
                device,
            ),
            action: Tensor::from_data(
                TensorData::new(self.action.clone(), [b, self.action_dim]),
                device,
            ),
            reward: column(&self.reward),
            discount: column(&self.discount),
            weight: column(&self.weight),
            keys: self.keys.clone(),
            parts: self.parts,
        }
    }
}

impl DeviceBatch {
    /// Transitions in the batch.
    pub fn len(&self) -> usize {
        self.keys.len()
    }

    /// Whether the batch is empty.
    pub fn is_empty(&self) -> bool {
        self.keys.is_empty()
    }

    /// The batch cut into `parts` consecutive pieces as equal as can be (never more pieces
    /// than rows), each with the row it starts at: views of its tensors, no copies.
    pub fn pieces(&self) -> Vec<(usize, DeviceBatch)> {
        let n = self.len();
        let parts = self.parts.clamp(1, n.max(1));
        (0..parts)
            .map(|i| {
                let (start, end) = (i * n / parts, (i + 1) * n / parts);
                (start, self.rows(start, end - start))
            })
            .collect()
    }

    /// Rows `start..start + len` (views, no copies), as one piece.
    fn rows(&self, start: usize, len: usize) -> DeviceBatch {
        DeviceBatch {
            scans: self.scans.clone().narrow(0, start, len),
            state: self.state.clone().narrow(0, start, len),
            next_scans: self.next_scans.clone().narrow(0, start, len),
            next_state: self.next_state.clone().narrow(0, start, len),
            action_index: self.action_index.clone().narrow(0, start, len),
            action: self.action.clone().narrow(0, start, len),
            reward: self.reward.clone().narrow(0, start, len),
            discount: self.discount.clone().narrow(0, start, len),
            weight: self.weight.clone().narrow(0, start, len),
            keys: self.keys[start..start + len].to_vec(),
            parts: 1,
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use throng_shared::config::{Backend, Config};
    use throng_shared::seed::Rng;
    use throng_shared::wire::{NO_ACTION_INDEX, SampledTransition, Transition};

    /// A tiny continuous-action configuration (90 beams, 4/6 channels, 16 hidden).
    pub(crate) fn tiny_config(algorithm: &str) -> Config {
        Config::from_toml(
            &format!(
                "[run]\nalgorithm = \"{algorithm}\"\n[laser]\nfov_deg = 90.0\n[network]\nconv_channels = [4, 6]\nconv_kernels = [5, 3]\nconv_strides = [2, 2]\nhidden = [16]\n"
            ),
            "test",
        )
        .unwrap()
    }

    /// A batch of `n` seeded transitions with importance weight `weight`.
    pub(crate) fn tiny_batch(config: &Config, n: usize, weight: f32, seed: u64) -> DeviceBatch {
        let mut rng = Rng::new(seed);
        let beams = config.laser.beams();
        let items: Vec<SampledTransition> = (0..n)
            .map(|i| {
                let mut t = Transition::ZERO;
                for obs in [&mut t.obs, &mut t.next_obs] {
                    for frame in &mut obs.scans {
                        for r in &mut frame[..beams] {
                            *r = rng.below(10_001) as u16;
                        }
                    }
                    for s in &mut obs.state {
                        *s = rng.range(-1.0, 1.0) as f32;
                    }
                }
                t.action_index = NO_ACTION_INDEX;
                t.action[0] = rng.range(-0.7, 0.7) as f32;
                t.action[1] = rng.range(-0.7, 0.7) as f32;
                t.reward = rng.range(-1.0, 1.0) as f32;
                t.discount = 0.97;
                SampledTransition {
                    key: i as u64,
                    weight,
                    reserved: 0,
                    transition: t,
                }
            })
            .collect();
        let mut host = HostBatch::new(config);
        host.fill(&items);
        host.to_device(&throng_networks::network::device(Backend::Flex).autodiff())
    }
}
