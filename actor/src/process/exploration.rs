//! Exploration on the actors: ε of the DQN's ε-greedy choice (the Ape-X ladder over every
//! environment of the run, or `[ablation]`'s linear decay) and the Gaussian noise DDPG and TD3
//! add to μ(s).

use throng_networks::network::project_action;
use throng_shared::config::{AblationConfig, EpsilonSchedule, ExplorationConfig};
use throng_shared::seed::Rng;
use throng_shared::wire::ACTION_DIM;

/// The Ape-X ladder's base ε and exponent spread (Horgan et al. 2018).
const LADDER_BASE: f64 = 0.4;
const LADDER_SPREAD: f64 = 7.0;

/// ε of environment `slot` of the run's `slots` (actors × envs) after `env_steps` steps of
/// its actor. The Ape-X ladder ε_j = 0.4^(1 + 7·j/(N − 1)) runs over all N environments
/// (j = actor · envs + env): Ape-X spread it over hundreds of actors, and a ladder over two
/// actors would leave half the data nearly greedy. During the first
/// `exploration.warmup_steps` env steps of the actor, ε falls linearly from 1 to ε_j: the
/// greedy policy of a fresh network repeats one command everywhere.
pub fn epsilon(
    x: &ExplorationConfig,
    ablation: &AblationConfig,
    slot: u64,
    slots: u64,
    env_steps: u64,
) -> f64 {
    match ablation.epsilon_schedule {
        EpsilonSchedule::ApeX => {
            let spread = if slots > 1 {
                slot as f64 / (slots - 1) as f64
            } else {
                0.0
            };
            let ladder = LADDER_BASE.powf(1.0 + LADDER_SPREAD * spread);
            // Warm-up: from 1 (every command tried everywhere) down to the ladder.
            let warm = if x.warmup_steps > 0 {
                (1.0 - env_steps as f64 / x.warmup_steps as f64).max(0.0)
            } else {
                0.0
            };
            ladder + (1.0 - ladder) * warm
        }
        EpsilonSchedule::Linear => {
            let a = ablation;
            let frac = (env_steps as f64 / a.linear_epsilon_steps.max(1) as f64).min(1.0);
            a.linear_epsilon_start + (a.linear_epsilon_end - a.linear_epsilon_start) * frac
        }
    }
}

/// μ(s) plus Gaussian noise of scale `sigma` (units of the velocity limits), drawn afresh each
/// step, through the projection μ's own output went through (`project_action`): the action the
/// robot executes.
pub fn perturb(mu: &[f32], sigma: f64, rng: &mut Rng) -> [f32; ACTION_DIM] {
    let mut action = [0f32; ACTION_DIM];
    for (a, &m) in action.iter_mut().zip(mu) {
        *a = (f64::from(m) + sigma * rng.normal()) as f32;
    }
    project_action(&mut action);
    action
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::robot::Command;
    use throng_shared::config::Config;

    #[test]
    fn the_stored_action_is_the_projected_noisy_action_the_robot_executes() {
        let limits = Config::default().robot;
        let mut rng = Rng::new(1);
        for _ in 0..1000 {
            // μ(s) anywhere on the unit disc, noise large enough to leave it often.
            let mu = [rng.range(-0.8, 0.8) as f32, rng.range(-0.8, 0.8) as f32];
            let mut draws = rng.clone();
            let action = perturb(&mu, 0.5, &mut rng);
            assert!(action[0].hypot(action[1]) <= 1.0 + 1e-6, "{action:?}");
            // What the actor stores (`command.normalized`) is this action, bit for bit.
            let command = Command::from_normalized(&action, &limits);
            assert_eq!(command.normalized(&limits), action);
            assert!(command.vx.hypot(command.vy) <= limits.max_speed * (1.0 + 1e-6));
            // ... and it is project(μ + σ·N(0, 1)).
            let mut expected = [0f32; ACTION_DIM];
            for (e, m) in expected.iter_mut().zip(mu) {
                *e = (f64::from(m) + 0.5 * draws.normal()) as f32;
            }
            project_action(&mut expected);
            assert_eq!(action, expected);
        }
    }
}
