//! The agent the learner trains: DQN, DDPG or TD3, behind the few operations the learner loop
//! needs. The mathematics stays in `dqn.rs`, `ddpg.rs` and `td3.rs`.

use burn::prelude::*;
use burn::store::{ModuleSnapshot, SafetensorsStore};

use crate::batch::DeviceBatch;
use crate::checkpoint::{CheckpointError, CheckpointReader, CheckpointWriter};
use crate::ddpg::{Ddpg, PolicyDiagnostics};
use crate::dqn::{Dqn, UpdateOutput};
use crate::td3::Td3;
use throng_networks::weights;
use throng_shared::config::{Algorithm, Config};
use throng_shared::seed::Rng;

/// The agent being trained (boxed: the agents differ in size by their networks).
pub enum Agent {
    /// Discrete velocities.
    Dqn(Box<Dqn>),
    /// Continuous velocities.
    Ddpg(Box<Ddpg>),
    /// Continuous velocities, twin critics.
    Td3(Box<Td3>),
}

impl Agent {
    /// A fresh agent of `config.run.algorithm` on the (autodiff) `device`.
    pub fn new(config: &Config, device: &Device, rng: &mut Rng) -> Self {
        match config.run.algorithm {
            Algorithm::Dqn => Agent::Dqn(Box::new(Dqn::new(config, device, rng))),
            Algorithm::Ddpg => Agent::Ddpg(Box::new(Ddpg::new(config, device, rng))),
            Algorithm::Td3 => Agent::Td3(Box::new(Td3::new(config, device, rng))),
        }
    }

    /// One update, run on one of the compute threads (rayon's pool): there, each of the
    /// update's fork-joins runs one part in place and hands only the other to the second
    /// thread, where from the learner's own thread every join would wake both.
    pub fn update(&mut self, batch: &DeviceBatch) -> UpdateOutput {
        rayon::scope(|_| match self {
            Agent::Dqn(a) => a.update(batch),
            Agent::Ddpg(a) => a.update(batch),
            Agent::Td3(a) => a.update(batch),
        })
    }

    /// Whether the policy is continuous (DDPG, TD3).
    pub fn is_continuous(&self) -> bool {
        !matches!(self, Agent::Dqn(_))
    }

    /// Updates performed.
    pub fn updates(&self) -> u64 {
        match self {
            Agent::Dqn(a) => a.updates(),
            Agent::Ddpg(a) => a.updates(),
            Agent::Td3(a) => a.updates(),
        }
    }

    /// The acting network's parameters (flat) and layout id, as published to the actors.
    pub fn acting_weights(&self) -> (Vec<f32>, u64) {
        fn flat<M: burn::module::Module>(network: &M) -> (Vec<f32>, u64) {
            (weights::flatten(network), weights::layout_id(network))
        }
        match self {
            Agent::Dqn(a) => flat(&a.acting_network()),
            Agent::Ddpg(a) => flat(&a.acting_network()),
            Agent::Td3(a) => flat(&a.acting_network()),
        }
    }

    /// Writes the acting network as safetensors, loadable outside throng.
    pub fn export_safetensors(&self, path: &std::path::Path) -> Result<(), String> {
        // burn's default metadata is a hash map written in random order; one entry keeps the
        // file a function of the weights.
        let mut store = SafetensorsStore::from_file(path)
            .clear_metadata()
            .metadata("producer", "throng");
        let result = match self {
            Agent::Dqn(a) => a.acting_network().save_into(&mut store),
            Agent::Ddpg(a) => a.acting_network().save_into(&mut store),
            Agent::Td3(a) => a.acting_network().save_into(&mut store),
        };
        result.map_err(|e| format!("{e:?}"))
    }

    /// Mean max_a Q(s, a) over `scans`/`state` (the thesis's Fig. 4.3 diagnostic), for DQN;
    /// the critic's Q(s, μ(s)) for DDPG, the first critic's for TD3.
    pub fn mean_max_q(&self, scans: Tensor<3>, state: Tensor<2>) -> f32 {
        match self {
            Agent::Dqn(a) => a
                .acting_network()
                .forward(scans, state)
                .max_dim(1)
                .mean()
                .into_scalar::<f32>(),
            Agent::Ddpg(a) => a.mean_q_of_policy(scans, state),
            Agent::Td3(a) => a.mean_q_of_policy(scans, state),
        }
    }

    /// μ against its (first) critic on `scans`/`state` (DDPG, TD3; `None` for DQN).
    pub fn policy_diagnostics(
        &self,
        scans: Tensor<3>,
        state: Tensor<2>,
    ) -> Option<PolicyDiagnostics> {
        match self {
            Agent::Dqn(_) => None,
            Agent::Ddpg(a) => Some(a.policy_diagnostics(scans, state)),
            Agent::Td3(a) => Some(a.policy_diagnostics(scans, state)),
        }
    }

    /// Writes the agent's parts into a checkpoint.
    pub fn save(&self, w: &mut CheckpointWriter) -> Result<(), CheckpointError> {
        match self {
            Agent::Dqn(a) => a.save(w),
            Agent::Ddpg(a) => a.save(w),
            Agent::Td3(a) => a.save(w),
        }
    }

    /// Restores the agent's parts from a checkpoint.
    pub fn load(&mut self, r: &CheckpointReader, updates: u64) -> Result<(), CheckpointError> {
        match self {
            Agent::Dqn(a) => a.load(r, updates),
            Agent::Ddpg(a) => a.load(r, updates),
            Agent::Td3(a) => a.load(r, updates),
        }
    }
}
