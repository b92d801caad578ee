//! Exploration on the actors: ε of the DQN's ε-greedy choice (the Ape-X ladder over every
//! environment of the run, or a linear decay) and the noise DDPG and TD3 add to μ(s).

use throng_networks::network::project_action;
use throng_shared::config::{ActionNoise, DdpgConfig, EpsilonSchedule, ExplorationConfig};
use throng_shared::seed::Rng;
use throng_shared::wire::ACTION_DIM;

/// ε of environment `slot` of the run's `slots` (actors × envs) after `env_steps` steps of
/// its actor. The Ape-X ladder ε_j = base^(1 + α·j/(N − 1)) runs over all N environments
/// (j = actor · envs + env): Ape-X spread it over hundreds of actors, and a ladder over two
/// actors would leave half the data nearly greedy. During the first
/// `exploration.warmup_steps` env steps of the actor, ε falls linearly from 1 to ε_j: the
/// greedy policy of a fresh network repeats one command everywhere.
pub fn epsilon(x: &ExplorationConfig, slot: u64, slots: u64, env_steps: u64) -> f64 {
    match x.schedule {
        EpsilonSchedule::ApeX => {
            let spread = if slots > 1 {
                slot as f64 / (slots - 1) as f64
            } else {
                0.0
            };
            let ladder = x.base.powf(1.0 + x.alpha * spread);
            // Warm-up: from 1 (every command tried everywhere) down to the ladder.
            let warm = if x.warmup_steps > 0 {
                (1.0 - env_steps as f64 / x.warmup_steps as f64).max(0.0)
            } else {
                0.0
            };
            ladder + (1.0 - ladder) * warm
        }
        EpsilonSchedule::Linear => {
            let frac = (env_steps as f64 / x.linear_steps.max(1) as f64).min(1.0);
            x.linear_start + (x.linear_end - x.linear_start) * frac
        }
    }
}

/// σ of the action noise after `env_steps` steps: from `noise_sigma` down to
/// `noise_sigma_min` over `noise_decay_steps`.
pub fn noise_sigma(d: &DdpgConfig, env_steps: u64) -> f64 {
    let frac = (env_steps as f64 / d.noise_decay_steps.max(1) as f64).min(1.0);
    d.noise_sigma + (d.noise_sigma_min - d.noise_sigma) * frac
}

/// The exploration noise of one environment (Gaussian, or Ornstein–Uhlenbeck's state), in
/// units of the velocity limits.
#[derive(Debug, Clone)]
pub struct ExplorationNoise {
    /// The Ornstein–Uhlenbeck state (unused by Gaussian noise).
    pub state: [f64; ACTION_DIM],
}

impl ExplorationNoise {
    /// μ(s) + this step's noise, through the projection μ's own output went through
    /// (`project_action`): the action the robot executes. Gaussian noise is drawn afresh;
    /// Ornstein–Uhlenbeck's state x moves by −θx + σ·N(0, 1).
    pub fn perturb(
        &mut self,
        mu: &[f32],
        kind: ActionNoise,
        sigma: f64,
        theta: f64,
        rng: &mut Rng,
    ) -> [f32; ACTION_DIM] {
        let mut action = [0f32; ACTION_DIM];
        for ((a, &m), x) in action.iter_mut().zip(mu).zip(&mut self.state) {
            *x = match kind {
                ActionNoise::Gaussian => sigma * rng.normal(),
                ActionNoise::OrnsteinUhlenbeck => *x - theta * *x + sigma * rng.normal(),
            };
            *a = (f64::from(m) + *x) as f32;
        }
        project_action(&mut action);
        action
    }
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
        for kind in [ActionNoise::Gaussian, ActionNoise::OrnsteinUhlenbeck] {
            let mut noise = ExplorationNoise {
                state: [0.0; ACTION_DIM],
            };
            for _ in 0..1000 {
                // μ(s) anywhere on the unit disc, noise large enough to leave it often.
                let mu = [rng.range(-0.8, 0.8) as f32, rng.range(-0.8, 0.8) as f32];
                let mut draws = rng.clone();
                let action = noise.perturb(&mu, kind, 0.5, 0.15, &mut rng);
                assert!(action[0].hypot(action[1]) <= 1.0 + 1e-6, "{action:?}");
                // What the actor stores (`command.normalized`) is this action, bit for bit.
                let command = Command::from_normalized(&action, &limits);
                assert_eq!(command.normalized(&limits), action);
                assert!(command.vx.hypot(command.vy) <= limits.max_speed * (1.0 + 1e-6));
                if kind == ActionNoise::Gaussian {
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
    }
}
