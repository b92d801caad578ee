//! The agent the learner trains: DQN or DDPG, behind the few operations the learner loop
//! needs. The mathematics stays in `dqn.rs` and `ddpg.rs`.

use burn::prelude::*;
use burn::store::{ModuleSnapshot, SafetensorsStore};

use crate::batch::DeviceBatch;
use crate::checkpoint::{CheckpointError, CheckpointReader, CheckpointWriter};
use crate::ddpg::Ddpg;
use crate::dqn::{Dqn, UpdateOutput};
use throng_shared::config::{Algorithm, Config};
use throng_shared::seed::Rng;
use throng_shared::weights;

/// The agent being trained.
pub enum Agent {
    /// Discrete velocities.
    Dqn(Dqn),
    /// Continuous velocities.
    Ddpg(Ddpg),
}

impl Agent {
    /// A fresh agent of `config.run.algorithm` on the (autodiff) `device`.
    pub fn new(config: &Config, device: &Device, rng: &mut Rng) -> Self {
        match config.run.algorithm {
            Algorithm::Dqn => Agent::Dqn(Dqn::new(config, device, rng)),
            Algorithm::Ddpg => Agent::Ddpg(Ddpg::new(config, device, rng)),
        }
    }

    /// One update.
    pub fn update(&mut self, batch: &DeviceBatch) -> UpdateOutput {
        match self {
            Agent::Dqn(a) => a.update(batch),
            Agent::Ddpg(a) => a.update(batch),
        }
    }

    /// Updates performed.
    pub fn updates(&self) -> u64 {
        match self {
            Agent::Dqn(a) => a.updates(),
            Agent::Ddpg(a) => a.updates(),
        }
    }

    /// The acting network's parameters (flat) and layout id, as published to the actors.
    pub fn acting_weights(&self) -> (Vec<f32>, u64) {
        match self {
            Agent::Dqn(a) => {
                let q = a.acting_network();
                (weights::flatten(&q), weights::layout_id(&q))
            }
            Agent::Ddpg(a) => {
                let mu = a.acting_network();
                (weights::flatten(&mu), weights::layout_id(&mu))
            }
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
        };
        result.map_err(|e| format!("{e:?}"))
    }

    /// Mean max_a Q(s, a) over `scans`/`state` (the thesis's Fig. 4.3 diagnostic), for DQN;
    /// the critic's Q(s, μ(s)) for DDPG.
    pub fn mean_max_q(&self, scans: Tensor<3>, state: Tensor<2>) -> f32 {
        match self {
            Agent::Dqn(a) => a
                .acting_network()
                .forward(scans, state)
                .max_dim(1)
                .mean()
                .into_scalar::<f32>(),
            Agent::Ddpg(a) => a.mean_q_of_policy(scans, state),
        }
    }

    /// Writes the agent's parts into a checkpoint.
    pub fn save(&self, w: &mut CheckpointWriter) -> Result<(), CheckpointError> {
        match self {
            Agent::Dqn(a) => a.save(w),
            Agent::Ddpg(a) => a.save(w),
        }
    }

    /// Restores the agent's parts from a checkpoint.
    pub fn load(&mut self, r: &CheckpointReader, updates: u64) -> Result<(), CheckpointError> {
        match self {
            Agent::Dqn(a) => a.load(r, updates),
            Agent::Ddpg(a) => a.load(r, updates),
        }
    }
}
