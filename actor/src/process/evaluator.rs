//! The greedy evaluator that runs beside training (`actor evaluate`): whenever the learner's
//! published weights pass another `learner.eval_interval` updates, it runs the greedy policy
//! (ε = 0, no noise) on a fixed set of seeded episodes ([`EVALUATION_SEED`], apart from every
//! training and test seed) and publishes the rates on `evaluations`, where the learner logs them apart
//! from the exploring actors' rates and advances the curriculum on them.
//!
//! For a Q-network it also measures the thesis's Fig. 4.4 diagnostic: the mean gap between
//! Q(s, a) and the discounted return actually observed from s.

use std::time::Duration;

use anyhow::{Context, Result};

use crate::evaluation::{EpisodeResult, episode_seed, summarize};
use crate::policy::{LearnedNetwork, LearnedPolicy};
use crate::sim::env::Env;
use throng_networks::network::device;
use throng_networks::weights;
use throng_shared::config::Config;
use throng_shared::run::Role;
use throng_shared::services::{self, RunNamespace};
use throng_shared::stop::Stop;
use throng_shared::wire::{EvaluationResult, Outcome, WeightsHeader};

/// The seed of the evaluation episodes: apart from every training seed (a run's) and test seed
/// (`actor eval`'s 1000 and 2000).
pub const EVALUATION_SEED: u64 = 9000;

/// Runs one greedy episode, returning its result and, for a Q-network, the summed
/// |Q(s_t, a_t) − G_t| and the number of steps it was summed over.
pub fn greedy_episode(
    env: &mut Env,
    policy: &mut LearnedPolicy,
    seed: u64,
    gamma: f64,
) -> (EpisodeResult, Option<(f64, u32)>) {
    env.reset(seed);
    let mut values = Vec::new();
    let mut rewards = Vec::new();
    let outcome = loop {
        let (command, q) = policy.act_with_value(env);
        let result = env.step(command);
        values.extend(q);
        rewards.push(result.reward);
        if let Some(outcome) = result.outcome {
            break outcome;
        }
    };
    let result = EpisodeResult::of(env, outcome);
    if values.len() != rewards.len() {
        return (result, None);
    }
    // G_t = r_t + γ G_{t+1}, from the end (a timeout's tail is cut off: G is what was seen).
    let mut g = 0.0;
    let mut gap = 0.0;
    for (q, r) in values.iter().zip(&rewards).rev() {
        g = r + gamma * g;
        gap += (f64::from(*q) - g).abs();
    }
    (result, Some((gap, values.len() as u32)))
}

/// Evaluates the weights in `values` on `config.learner.eval_episodes` episodes of
/// `pedestrians` people.
pub fn evaluate_weights(
    config: &Config,
    policy: &mut LearnedPolicy,
    header: &WeightsHeader,
    pedestrians: usize,
) -> EvaluationResult {
    let mut env = Env::new(config);
    env.set_pedestrians(pedestrians);
    let mut results = Vec::new();
    let (mut gap, mut gap_steps) = (0.0, 0u64);
    for i in 0..config.learner.eval_episodes {
        let (result, q_gap) = greedy_episode(
            &mut env,
            policy,
            episode_seed(EVALUATION_SEED, i),
            config.gamma(),
        );
        results.push(result);
        if let Some((g, n)) = q_gap {
            gap += g;
            gap_steps += u64::from(n);
        }
    }
    let summary = summarize(&results, "greedy", config, EVALUATION_SEED);
    EvaluationResult {
        updates: header.learner_step,
        weights_version: header.version,
        episodes: results.len() as u32,
        pedestrians: pedestrians as u32,
        successes: results
            .iter()
            .filter(|r| r.outcome == Outcome::Success)
            .count() as u32,
        success_rate: summary.success_rate as f32,
        person_collision_rate: summary.person_collision_rate as f32,
        wall_collision_rate: summary.wall_collision_rate as f32,
        timeout_rate: summary.timeout_rate as f32,
        mean_return: summary.mean_return as f32,
        discomfort: summary.discomfort_frequency as f32,
        q_return_gap: if gap_steps > 0 {
            (gap / gap_steps as f64) as f32
        } else {
            -1.0
        },
        mean_time_to_goal: summary.mean_time_to_goal.unwrap_or(0.0) as f32,
    }
}

/// The evaluator process: runs until `stop` is requested.
pub fn run(config: &Config, ns: &RunNamespace, stop: &Stop) -> Result<()> {
    let node = ns.node(&Role::Evaluator.to_string())?;
    let weights_sub = services::WEIGHTS
        .open(&node, ns, config)?
        .subscriber_builder()
        .create()
        .context("subscribing to weights")?;
    let publisher = services::EVALUATIONS
        .open(&node, ns, config)?
        .publisher_builder()
        .create()
        .context("publishing evaluations")?;
    let device = device(config.learner.backend);
    let mut policy = LearnedPolicy::new(LearnedNetwork::new(config, &device), config, device);
    let layout = policy.network_mut().layout_id();
    let interval = config.learner.eval_interval.max(1);
    let mut next_eval = interval;
    while !stop.requested() {
        std::thread::sleep(Duration::from_millis(100));
        let mut newest = None;
        while let Some(sample) = weights_sub.receive().context("receiving weights")? {
            newest = Some(sample);
        }
        let Some(sample) = newest else { continue };
        let header = *sample.user_header();
        if header.learner_step < next_eval {
            continue;
        }
        if let Err(e) = weights::verify(&header, sample.payload(), layout)
            .and_then(|()| policy.network_mut().load(sample.payload()))
        {
            tracing::warn!("refused weights version {}: {e}", header.version);
            continue;
        }
        drop(sample);
        next_eval = (header.learner_step / interval + 1) * interval;
        let result = evaluate_weights(config, &mut policy, &header, header.pedestrians as usize);
        tracing::info!(
            updates = result.updates,
            pedestrians = result.pedestrians,
            success = result.success_rate,
            collisions = result.person_collision_rate,
            "greedy evaluation"
        );
        publisher
            .send_copy(result)
            .context("publishing an evaluation")?;
    }
    Ok(())
}
