//! The policies that drive the robot: the Social Force baseline, a random policy, and a learned
//! network (greedy, as in evaluation).
//!
//! The Social Force robot is the thesis's baseline: it relaxes toward its waypoint at full
//! speed and is pushed away from people and walls by A·exp((r − d)/B), with the same velocity
//! limits as the learned robot. It sees every person exactly (it needs no laser), which favours
//! it. Its strength A and range B are tuned, not textbook: see README.md for the grid.

use crate::env::Env;
use crate::geometry::{Vec2, rotate};
use crate::robot::{ActionGrid, Command};
use burn::prelude::*;
use throng_shared::config::{BaselineConfig, Config, RobotConfig};
use throng_shared::network::{ObservationBatch, PolicyNetwork, QNetwork};
use throng_shared::seed::Rng;

/// The Social Force robot.
#[derive(Debug, Clone)]
pub struct SocialForceRobot {
    params: BaselineConfig,
    limits: RobotConfig,
    step_time: f64,
    near: Vec<u32>,
}

impl SocialForceRobot {
    /// The baseline of `config.baseline`.
    pub fn new(config: &Config) -> Self {
        Self {
            params: config.baseline.clone(),
            limits: config.robot.clone(),
            step_time: config.episode.step_time,
            near: Vec::new(),
        }
    }

    /// The command for the current state of `env`.
    pub fn act(&mut self, env: &Env) -> Command {
        let p = &self.params;
        let robot = env.robot();
        let position = robot.position;
        let velocity = robot.world_velocity();
        let to_goal = env.goal() - position;
        let distance = to_goal.norm();
        // Slow down into the waypoint instead of overshooting it.
        let speed = self.limits.max_speed.min(distance / self.step_time);
        let desired = if distance > 1e-9 { to_goal * (speed / distance) } else { Vec2::zeros() };
        let mut force = (desired - velocity) / p.tau;

        let crowd = env.crowd();
        let contact = robot.radius() + crowd.radius();
        for q in &crowd.position {
            let d = position - q;
            let dist = d.norm();
            if dist > 1e-9 {
                force += d * (p.person_strength * ((contact - dist) / p.person_range).exp() / dist);
            }
        }
        let map = env.scenario().map();
        let reach = robot.radius() + 6.0 * p.wall_range;
        map.near(position, reach, &mut self.near);
        for &i in &self.near {
            let q = map.segments()[i as usize].closest_point(position);
            let d = position - q;
            let dist = d.norm();
            if dist > 1e-9 && dist < reach {
                force += d * (p.wall_strength * ((robot.radius() - dist) / p.wall_range).exp() / dist);
            }
        }

        let mut v = velocity + force * self.step_time;
        let s = v.norm();
        if s > self.limits.max_speed {
            v *= self.limits.max_speed / s;
        }
        let body = rotate(v, -robot.heading);
        Command {
            vx: body.x,
            vy: body.y,
            omega: 0.0,
        }
    }
}

/// A trained network acting greedily: argmax Q for DQN, μ(s) for DDPG.
#[derive(Debug)]
pub enum LearnedNetwork {
    /// The DQN Q-network with its action grid.
    Q(QNetwork, ActionGrid),
    /// The DDPG policy network.
    Policy(PolicyNetwork),
}

/// A learned policy with its input buffer.
#[derive(Debug)]
pub struct LearnedPolicy {
    network: LearnedNetwork,
    batch: ObservationBatch,
    limits: RobotConfig,
    device: Device,
}

impl LearnedPolicy {
    /// A policy around `network`, for observations of `config`'s laser.
    pub fn new(network: LearnedNetwork, config: &Config, device: Device) -> Self {
        Self {
            network,
            batch: ObservationBatch::for_config(config),
            limits: config.robot.clone(),
            device,
        }
    }

    /// The greedy command for `env`'s current observation.
    pub fn act(&mut self, env: &Env) -> Command {
        self.batch.clear();
        self.batch.push(env.observation());
        let (scans, state) = self.batch.to_tensors(&self.device);
        match &self.network {
            LearnedNetwork::Q(q, grid) => {
                let values = q.forward(scans, state).into_data();
                let index = values
                    .iter::<f32>()
                    .enumerate()
                    .max_by(|a, b| a.1.total_cmp(&b.1))
                    .map_or(0, |(i, _)| i);
                grid.command(index)
            }
            LearnedNetwork::Policy(mu) => {
                let action: Vec<f32> = mu.forward(scans, state).into_data().iter::<f32>().collect();
                Command::from_normalized(&action, &self.limits)
            }
        }
    }
}

/// Any policy `actor eval` and `actor render` can run.
#[derive(Debug)]
pub enum Policy {
    /// The Social Force baseline.
    SocialForce(SocialForceRobot),
    /// Uniform over the discrete grid (DQN's action set), from its own generator.
    Random(ActionGrid, Rng),
    /// A trained network.
    Learned(Box<LearnedPolicy>),
}

impl Policy {
    /// The command for the current state of `env`.
    pub fn act(&mut self, env: &Env) -> Command {
        match self {
            Policy::SocialForce(sfm) => sfm.act(env),
            Policy::Random(grid, rng) => grid.command(rng.below(grid.len() as u64) as usize),
            Policy::Learned(learned) => learned.act(env),
        }
    }

    /// Re-seeds a random policy for the episode of `seed` (no effect on the others), so an
    /// evaluated episode does not depend on which thread ran it.
    pub fn seed_episode(&mut self, seed: u64) {
        if let Policy::Random(_, rng) = self {
            *rng = Rng::new(seed);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use throng_shared::wire::Outcome;

    #[test]
    fn the_social_force_robot_reaches_the_goal_in_an_empty_hallway() {
        let config = Config::from_toml("[scenario]\npedestrians = 0\n", "t").unwrap();
        let mut env = Env::new(&config);
        let mut sfm = SocialForceRobot::new(&config);
        for seed in 0..5 {
            env.reset(seed);
            let outcome = loop {
                let command = sfm.act(&env);
                if let Some(outcome) = env.step(command).outcome {
                    break outcome;
                }
            };
            assert_eq!(outcome, Outcome::Success, "seed {seed}");
        }
    }

    #[test]
    fn the_social_force_robot_stays_off_the_walls() {
        let config = Config::from_toml("[scenario]\npedestrians = 0\n", "t").unwrap();
        let mut env = Env::new(&config);
        env.reset(0);
        let mut sfm = SocialForceRobot::new(&config);
        let mut min_wall = f64::INFINITY;
        for _ in 0..200 {
            let c = sfm.act(&env);
            if env.step(c).outcome.is_some() {
                break;
            }
            let y = env.robot().position.y.abs();
            min_wall = min_wall.min(config.scenario.hallway.width / 2.0 - y);
        }
        assert!(min_wall > config.robot.radius, "{min_wall}");
    }
}
