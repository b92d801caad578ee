//! The learning algorithms, each behind one [`Algorithm`]: `dqn.rs`, `ddpg.rs` and `td3.rs`
//! perform one update the way their paper's pseudocode reads, composing what DDPG and TD3 share
//! (`actor_critic.rs`); `task.rs` is the one place that knows the reward and the state's layout;
//! [`registry::new`] makes the run's algorithm. What drives them (sampling, checkpoints,
//! metrics) is `train/`; what they compute with (Adam, the batch's pieces on both cores) is
//! `cpu/`.

use burn::module::Module;
use burn::prelude::*;
use burn::store::{ModuleSnapshot, SafetensorsStore};

use crate::batch::DeviceBatch;
use crate::train::checkpoint::{CheckpointError, CheckpointReader, CheckpointWriter};
use throng_networks::network::{PolicyNetwork, QNetwork};
use throng_networks::weights;

pub mod actor_critic;
pub mod ddpg;
pub mod dqn;
pub mod registry;
pub mod task;
pub mod td3;

/// What the learner needs of an algorithm.
pub trait Algorithm: Send {
    /// One update on `batch` (the algorithm's steps, in its paper's order).
    fn update(&mut self, batch: &DeviceBatch) -> UpdateOutput;

    /// Updates performed.
    fn updates(&self) -> u64;

    /// The network the actors act with, a plain (non-autodiff) copy.
    fn acting_network(&self) -> ActingNetwork;

    /// The Q diagnostic (the thesis's Fig. 4.3) over `scans`/`state`: mean max_a Q(s, a) for
    /// DQN, the (first) critic's mean Q(s, μ(s)) for DDPG and TD3.
    fn mean_q(&self, scans: Tensor<3>, state: Tensor<2>) -> f32;

    /// μ against its (first) critic on `scans`/`state` (`None` without a policy network).
    fn policy_diagnostics(
        &self,
        _scans: Tensor<3>,
        _state: Tensor<2>,
    ) -> Option<PolicyDiagnostics> {
        None
    }

    /// Writes the algorithm's parts into a checkpoint.
    fn save(&self, w: &mut CheckpointWriter) -> Result<(), CheckpointError>;

    /// Restores the algorithm's parts from a checkpoint taken after `updates` updates.
    fn load(&mut self, r: &CheckpointReader, updates: u64) -> Result<(), CheckpointError>;
}

/// One update of `algorithm` run on one of the compute threads (rayon's pool): there, each of
/// the update's fork-joins runs one part in place and hands only the other to the second thread,
/// where from the learner's own thread every join would wake both.
pub fn update_on_compute_threads(
    algorithm: &mut dyn Algorithm,
    batch: &DeviceBatch,
) -> UpdateOutput {
    rayon::scope(|_| algorithm.update(batch))
}

/// What one update reports.
#[derive(Debug, Clone, PartialEq)]
pub struct UpdateOutput {
    /// The (weighted) loss.
    pub loss: f32,
    /// Mean Q(s, a) over the batch.
    pub mean_q: f32,
    /// |y − Q(s, a)| per transition: the new priorities.
    pub td_abs: Vec<f32>,
    /// The gradient's global norm before clipping.
    pub grad_norm: f32,
}

impl UpdateOutput {
    /// What an update reports, from its loss, its gradient norm and the Q(s, a) and y − Q of
    /// the batch's pieces (`[rows, 1]` each, in batch order).
    pub fn from_parts(loss: f32, grad_norm: f64, parts: Vec<(Tensor<2>, Tensor<2>)>) -> Self {
        let (q, td): (Vec<_>, Vec<_>) = parts.into_iter().unzip();
        Self {
            loss,
            mean_q: Tensor::cat(q, 0).mean().into_scalar::<f32>(),
            td_abs: Tensor::cat(td, 0).abs().into_data().iter::<f32>().collect(),
            grad_norm: grad_norm as f32,
        }
    }
}

/// How μ stands against its critic on a set of states: whether the critic would rather drive
/// straight at the goal, and how steep the critic is where μ acts. A policy that stalls while
/// the critic ranks the goal higher (a positive advantage) and the gradient has vanished is
/// stuck in the actor step, not misled by the critic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PolicyDiagnostics {
    /// Mean Q(s, a_goal) − Q(s, μ(s)), a_goal full speed straight at the goal (the state's
    /// goal bearing).
    pub goal_advantage: f32,
    /// Mean ‖∂Q(s, a)/∂a‖ at a = μ(s).
    pub action_gradient: f32,
    /// Mean Q(s, μ(s)).
    pub policy_value: f32,
    /// Share of μ's output components whose tanh is saturated (|tanh z| > 0.99, where its slope
    /// is under 0.02).
    pub saturation: f32,
}

/// The network the actors act with: DQN's Q-network or DDPG's and TD3's μ.
pub enum ActingNetwork {
    /// Q(s, ·) over the discrete grid.
    Q(QNetwork),
    /// μ(s), a continuous command.
    Policy(PolicyNetwork),
}

impl ActingNetwork {
    /// Its parameters (flat) and layout id, as published to the actors.
    pub fn weights(&self) -> (Vec<f32>, u64) {
        fn of<M: Module>(network: &M) -> (Vec<f32>, u64) {
            (weights::flatten(network), weights::layout_id(network))
        }
        match self {
            ActingNetwork::Q(q) => of(q),
            ActingNetwork::Policy(mu) => of(mu),
        }
    }

    /// Writes it as safetensors at `path`, loadable outside throng.
    pub fn export_safetensors(&self, path: &std::path::Path) -> Result<(), String> {
        fn save<M: Module>(network: &M, path: &std::path::Path) -> Result<(), String> {
            // burn's default metadata is a hash map written in random order; one entry keeps
            // the file a function of the weights.
            let mut store = SafetensorsStore::from_file(path)
                .clear_metadata()
                .metadata("producer", "throng");
            network.save_into(&mut store).map_err(|e| format!("{e:?}"))
        }
        match self {
            ActingNetwork::Q(q) => save(q, path),
            ActingNetwork::Policy(mu) => save(mu, path),
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use burn::prelude::*;

    /// A `[rows, len / rows]` tensor of `values` on flex.
    pub(crate) fn t(values: &[f32], rows: usize) -> Tensor<2> {
        let cols = values.len() / rows;
        Tensor::from_data(
            TensorData::new(values.to_vec(), [rows, cols]),
            &Device::flex(),
        )
    }
}
