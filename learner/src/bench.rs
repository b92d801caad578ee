//! `learner bench`: the time of one update on the configured network, on a fixed synthetic
//! batch (random scans and states, uniform actions; like for like with a PyTorch loop that
//! reuses its batch), then on fresh batches made by a second thread as the learner's sampler
//! makes them in a run (the tensors new to the update's cache), and of the batch's conversion.

use std::time::Instant;

use crossbeam::channel;

use serde::Serialize;

use crate::algo;
use crate::batch::{DeviceBatch, HostBatch};
use crate::cpu::training_device;
use crate::train::sampling::PREFETCH;
use throng_networks::network::{NetworkSpec, device};
use throng_networks::weights::parameter_count;
use throng_shared::config::{Algorithm, Config};
use throng_shared::seed::Rng;
use throng_shared::wire::{ACTION_DIM, FRAMES, NO_ACTION_INDEX, SampledTransition, Transition};

/// Measured figures.
#[derive(Debug, Clone, Serialize)]
pub struct LearnerBench {
    /// "dqn" or "ddpg".
    pub algorithm: String,
    /// Parameters of the acting network.
    pub parameters: usize,
    /// Batch size.
    pub batch: usize,
    /// Updates timed.
    pub updates: usize,
    /// Median milliseconds per update on the fixed batch.
    pub median_ms: f64,
    /// Mean milliseconds per update on the fixed batch.
    pub mean_ms: f64,
    /// 90th percentile on the fixed batch.
    pub p90_ms: f64,
    /// Median milliseconds per update on fresh batches from a second thread (the update alone,
    /// not the wait for the batch: what a run's `wall.update_ms` times).
    pub fresh_median_ms: f64,
    /// Mean milliseconds per update on fresh batches.
    pub fresh_mean_ms: f64,
    /// Milliseconds to turn a sampled batch into tensors (the sampling thread's share).
    pub batch_to_tensors_ms: f64,
}

/// A batch of `n` random transitions of `config`'s shapes.
pub fn synthetic_batch(config: &Config, n: usize, seed: u64) -> Vec<SampledTransition> {
    let mut rng = Rng::new(seed);
    let beams = config.laser.beams();
    let max_mm = (config.laser.max_range * 1000.0) as u64;
    let actions = config.discrete_actions() as u64;
    let dim = config.continuous_action_dim();
    (0..n)
        .map(|_| {
            let mut t = Transition::ZERO;
            for obs in [&mut t.obs, &mut t.next_obs] {
                for f in 0..FRAMES {
                    for r in &mut obs.scans[f][..beams] {
                        *r = rng.below(max_mm + 1) as u16;
                    }
                }
                for s in &mut obs.state {
                    *s = rng.range(-1.0, 1.0) as f32;
                }
            }
            match config.run.algorithm {
                Algorithm::Dqn => t.action_index = rng.below(actions) as u32,
                Algorithm::Ddpg | Algorithm::Td3 => {
                    t.action_index = NO_ACTION_INDEX;
                    for a in &mut t.action[..dim.min(ACTION_DIM)] {
                        *a = rng.range(-1.0, 1.0) as f32;
                    }
                }
            }
            t.reward = rng.range(-1.0, 1.0) as f32;
            t.discount = if rng.chance(0.05) { 0.0 } else { 0.97 };
            t.steps = 1;
            SampledTransition {
                key: 0,
                weight: rng.range(0.2, 1.0) as f32,
                reserved: 0,
                transition: t,
            }
        })
        .collect()
}

/// Times `updates` updates (after `updates / 5 + 3` warm-up ones) on one fixed batch.
pub fn run(config: &Config, updates: usize) -> LearnerBench {
    let training = training_device(config.learner.backend);
    let mut agent = algo::registry::new(config, &training, &mut Rng::new(1));
    let items = synthetic_batch(config, config.batch_size(), 2);
    let mut host = HostBatch::new(config);
    let plain = device(config.learner.backend);
    let start = Instant::now();
    let conversions = 20;
    let mut batch: Option<DeviceBatch> = None;
    for _ in 0..conversions {
        host.fill(&items);
        batch = Some(host.to_device(&plain));
    }
    let batch_to_tensors_ms = start.elapsed().as_secs_f64() * 1e3 / conversions as f64;
    let batch = batch.expect("at least one conversion");
    for _ in 0..updates / 5 + 3 {
        algo::update_on_compute_threads(agent.as_mut(), &batch);
    }
    let times = sorted_update_times(agent.as_mut(), updates, || batch.clone());
    let fresh = fresh_update_times(config, agent.as_mut(), updates);
    let spec = NetworkSpec::acting(config);
    let parameters = match config.run.algorithm {
        Algorithm::Dqn => parameter_count(&throng_networks::network::QNetwork::new(&spec, &plain)),
        Algorithm::Ddpg | Algorithm::Td3 => {
            parameter_count(&throng_networks::network::PolicyNetwork::new(&spec, &plain))
        }
    };
    LearnerBench {
        algorithm: format!("{:?}", config.run.algorithm).to_lowercase(),
        parameters,
        batch: config.batch_size(),
        updates,
        median_ms: times[times.len() / 2],
        mean_ms: mean(&times),
        p90_ms: times[times.len() * 9 / 10],
        fresh_median_ms: fresh[fresh.len() / 2],
        fresh_mean_ms: mean(&fresh),
        batch_to_tensors_ms,
    }
}

/// Distinct synthetic batches the fresh-batch timing cycles through.
const FRESH_SOURCES: u64 = 8;

/// `updates` updates, each on the batch `next()` gives, timed without `next()`: milliseconds,
/// sorted.
fn sorted_update_times(
    agent: &mut dyn algo::Algorithm,
    updates: usize,
    mut next: impl FnMut() -> DeviceBatch,
) -> Vec<f64> {
    let mut times: Vec<f64> = (0..updates)
        .map(|_| {
            let batch = next();
            let t = Instant::now();
            std::hint::black_box(algo::update_on_compute_threads(agent, &batch));
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times
}

/// The update times on fresh batches: a second thread fills and converts them as the
/// sampler does ([`PREFETCH`] ahead), cycling through `FRESH_SOURCES` synthetic ones.
fn fresh_update_times(
    config: &Config,
    agent: &mut dyn algo::Algorithm,
    updates: usize,
) -> Vec<f64> {
    let sources: Vec<_> = (0..FRESH_SOURCES)
        .map(|i| synthetic_batch(config, config.batch_size(), 3 + i))
        .collect();
    let (tx, rx) = channel::bounded(PREFETCH);
    std::thread::scope(|scope| {
        scope.spawn(move || {
            let mut host = HostBatch::new(config);
            let plain = device(config.learner.backend);
            for items in sources.iter().cycle() {
                host.fill(items);
                if tx.send(host.to_device(&plain)).is_err() {
                    break;
                }
            }
        });
        let times = sorted_update_times(agent, updates, || {
            rx.recv()
                .expect("the batch thread runs until the receiver goes")
        });
        drop(rx);
        times
    })
}

fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len() as f64
}
