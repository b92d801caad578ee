//! The policies that drive the robot: the Social Force and ORCA baselines, a random policy, and
//! a learned network (greedy, as in evaluation).
//!
//! The Social Force robot is the thesis's baseline: it relaxes toward its waypoint at full
//! speed and is pushed away from people and walls by A·exp((r − d)/B), with the same velocity
//! limits as the learned robot. It sees every person exactly (it needs no laser), which favours
//! it. Its strength A and range B are tuned, not textbook: see README.md for the grid.

use crate::sim::env::Env;
use crate::sim::geometry::Vec2;
use crate::sim::orca::{Neighbour, Orca};
use crate::sim::robot::{ActionGrid, Command};
use burn::prelude::*;
use throng_networks::network::{NetworkSpec, ObservationBatch, PolicyNetwork, QNetwork};
use throng_networks::weights;
use throng_shared::config::{Algorithm, BaselineConfig, Config, RobotConfig};
use throng_shared::run::checkpoint::{
    CHECKPOINTS_DIR, MANIFEST, POLICY_FILE, is_complete, newest_complete_with,
};
use throng_shared::seed::Rng;

/// What a baseline robot knows of the people: everyone exactly, or with
/// `baseline.sensor_range` > 0 (CrowdNav++'s robots) those whose edge is within the range and
/// the others where it last saw them, moving on at their last velocity (CrowdNav++'s "plan A";
/// someone never seen is not there).
#[derive(Debug, Clone)]
struct Perception {
    range: f64,
    seen: Vec<Option<Neighbour>>,
    people: Vec<Neighbour>,
}

impl Perception {
    fn new(config: &BaselineConfig) -> Self {
        Self {
            range: config.sensor_range,
            seen: Vec::new(),
            people: Vec::new(),
        }
    }

    /// The people as the robot knows them now.
    fn observe(&mut self, env: &Env) -> &[Neighbour] {
        let crowd = env.crowd();
        let robot = env.robot();
        let person = |i: usize| Neighbour {
            position: crowd.position[i],
            velocity: crowd.velocity[i],
            radius: crowd.radius(),
        };
        self.people.clear();
        if self.range <= 0.0 {
            self.people.extend((0..crowd.len()).map(person));
            return &self.people;
        }
        if env.summary().steps == 0 {
            self.seen.clear();
        }
        self.seen.resize(crowd.len(), None);
        let dt = env.step_time();
        for (i, seen) in self.seen.iter_mut().enumerate() {
            let gap = (crowd.position[i] - robot.position).norm() - robot.radius() - crowd.radius();
            *seen = if gap <= self.range {
                Some(person(i))
            } else {
                seen.map(|n| Neighbour {
                    position: n.position + n.velocity * dt,
                    ..n
                })
            };
            self.people.extend(*seen);
        }
        &self.people
    }
}

/// The Social Force robot's relaxation time toward the waypoint at full speed (s), Helbing and
/// Molnár's τ.
const RELAXATION_TIME: f64 = 0.5;
/// A of its repulsion A·exp((r − d)/B) from walls (m/s²).
const WALL_STRENGTH: f64 = 5.0;
/// B of its repulsion from walls (m).
const WALL_RANGE: f64 = 0.3;

/// The Social Force robot.
#[derive(Debug, Clone)]
pub struct SocialForceRobot {
    params: BaselineConfig,
    limits: RobotConfig,
    step_time: f64,
    near: Vec<u32>,
    perception: Perception,
}

impl SocialForceRobot {
    /// The baseline of `config.baseline`.
    pub fn new(config: &Config) -> Self {
        Self {
            params: config.baseline.clone(),
            limits: config.robot.clone(),
            step_time: config.episode.step_time,
            near: Vec::new(),
            perception: Perception::new(&config.baseline),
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
        let desired = if distance > 1e-9 {
            to_goal * (speed / distance)
        } else {
            Vec2::zeros()
        };
        let mut force = (desired - velocity) / RELAXATION_TIME;

        for person in self.perception.observe(env) {
            let contact = robot.radius() + person.radius;
            let d = position - person.position;
            let dist = d.norm();
            if dist > 1e-9 {
                force += d * (p.person_strength * ((contact - dist) / p.person_range).exp() / dist);
            }
        }
        let map = env.scenario().map();
        let reach = robot.radius() + 6.0 * WALL_RANGE;
        map.near(position, reach, &mut self.near);
        for &i in &self.near {
            let q = map.segments()[i as usize].closest_point(position);
            let d = position - q;
            let dist = d.norm();
            if dist > 1e-9 && dist < reach {
                force += d * (WALL_STRENGTH * ((robot.radius() - dist) / WALL_RANGE).exp() / dist);
            }
        }

        let mut v = velocity + force * self.step_time;
        let s = v.norm();
        if s > self.limits.max_speed {
            v *= self.limits.max_speed / s;
        }
        Command::from_world_velocity(v, robot.heading)
    }
}

/// The ORCA robot (CrowdNav's ORCA baseline): the velocity ORCA picks against every person it
/// knows of (everyone, seen exactly, unless `baseline.sensor_range` limits it), as if they
/// shared the avoidance (they do not when the robot is invisible).
#[derive(Debug, Clone)]
pub struct OrcaRobot {
    orca: Orca,
    max_speed: f64,
    bodies: Vec<Neighbour>,
    perception: Perception,
}

impl OrcaRobot {
    /// The robot with `config.crowd.orca`'s horizons, at the robot's own speed limit.
    pub fn new(config: &Config) -> Self {
        Self {
            orca: Orca::new(&config.crowd.orca),
            max_speed: config.robot.max_speed,
            bodies: Vec::new(),
            perception: Perception::new(&config.baseline),
        }
    }

    /// The command for the current state of `env`.
    pub fn act(&mut self, env: &Env) -> Command {
        let robot = env.robot();
        self.bodies.clear();
        self.bodies.push(Neighbour {
            position: robot.position,
            velocity: robot.world_velocity(),
            radius: robot.radius(),
        });
        self.bodies.extend_from_slice(self.perception.observe(env));
        let v = self.orca.velocity(
            0,
            &self.bodies,
            env.goal(),
            self.max_speed,
            env.step_time(),
            env.scenario().map(),
        );
        Command::from_world_velocity(v, robot.heading)
    }
}

/// A network that acts: the DQN Q-network (with its action grid) or the DDPG policy μ.
#[derive(Debug, Clone)]
pub enum LearnedNetwork {
    /// The DQN Q-network with its action grid.
    Q(QNetwork, ActionGrid),
    /// The DDPG policy network.
    Policy(PolicyNetwork),
}

impl LearnedNetwork {
    /// A freshly initialised acting network of `config`'s algorithm on `device`.
    pub fn new(config: &Config, device: &Device) -> Self {
        let spec = NetworkSpec::acting(config);
        match config.run.algorithm {
            Algorithm::Dqn => {
                LearnedNetwork::Q(QNetwork::new(&spec, device), ActionGrid::new(config))
            }
            Algorithm::Ddpg | Algorithm::Td3 => {
                LearnedNetwork::Policy(PolicyNetwork::new(&spec, device))
            }
        }
    }

    /// The layout id of its parameters.
    pub fn layout_id(&self) -> u64 {
        match self {
            LearnedNetwork::Q(q, _) => weights::layout_id(q),
            LearnedNetwork::Policy(mu) => weights::layout_id(mu),
        }
    }

    /// Replaces its parameters; on error the old ones stay.
    pub fn load(&mut self, values: &[f32]) -> Result<(), weights::WeightsError> {
        match self {
            LearnedNetwork::Q(q, _) => *q = weights::unflatten(q.clone(), values)?,
            LearnedNetwork::Policy(mu) => *mu = weights::unflatten(mu.clone(), values)?,
        }
        Ok(())
    }

    /// One forward pass over `batch`: `out` receives `[batch, outputs]` row-major (Q-values, or
    /// actions in units of the limits).
    pub fn forward(&self, batch: &ObservationBatch, device: &Device, out: &mut Vec<f32>) {
        let (scans, state) = batch.to_tensors(device);
        let result = match self {
            LearnedNetwork::Q(q, _) => q.forward(scans, state),
            LearnedNetwork::Policy(mu) => mu.forward(scans, state),
        };
        out.clear();
        out.extend(result.into_data().iter::<f32>());
    }
}

/// A learned policy acting greedily (argmax Q, or μ(s) without noise), with its buffers.
#[derive(Debug)]
pub struct LearnedPolicy {
    network: LearnedNetwork,
    batch: ObservationBatch,
    outputs: Vec<f32>,
    limits: RobotConfig,
    device: Device,
}

impl LearnedPolicy {
    /// A policy around `network`, for observations of `config`'s laser.
    pub fn new(network: LearnedNetwork, config: &Config, device: Device) -> Self {
        Self {
            network,
            batch: ObservationBatch::for_config(config),
            outputs: Vec::new(),
            limits: config.robot.clone(),
            device,
        }
    }

    /// The network.
    pub fn network_mut(&mut self) -> &mut LearnedNetwork {
        &mut self.network
    }

    /// The greedy command for `env`'s current observation, with Q(s, a) when the network
    /// has Q-values.
    pub fn act_with_value(&mut self, env: &Env) -> (Command, Option<f32>) {
        self.batch.clear();
        self.batch.push(env.observation());
        self.network
            .forward(&self.batch, &self.device, &mut self.outputs);
        match &self.network {
            LearnedNetwork::Q(_, grid) => {
                let index = argmax(&self.outputs);
                (grid.command(index), Some(self.outputs[index]))
            }
            LearnedNetwork::Policy(_) => {
                (Command::from_normalized(&self.outputs, &self.limits), None)
            }
        }
    }
}

/// Index of the largest value (the first of equal ones; 0 for an empty slice).
pub fn argmax(values: &[f32]) -> usize {
    let mut best = 0;
    for (i, &v) in values.iter().enumerate() {
        if v > values[best] {
            best = i;
        }
    }
    best
}

/// Any policy `actor eval` and `actor render` can run.
#[derive(Debug)]
pub enum Policy {
    /// The Social Force baseline.
    SocialForce(SocialForceRobot),
    /// The ORCA baseline.
    Orca(OrcaRobot),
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
            Policy::Orca(orca) => orca.act(env),
            Policy::Random(grid, rng) => grid.command(rng.below(grid.len() as u64) as usize),
            Policy::Learned(learned) => learned.act_with_value(env).0,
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

/// Why a policy could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// The policy file was refused.
    #[error(transparent)]
    File(#[from] weights::PolicyFileError),
    /// The weights do not fit the network the file's configuration describes.
    #[error("{path}: {source}")]
    Weights {
        /// The file.
        path: String,
        /// What did not fit.
        source: weights::WeightsError,
    },
    /// Nothing to load at the path.
    #[error(
        "{0}: no policy file there (expected a .weights file, a checkpoint directory, or a run directory with checkpoints)"
    )]
    NotFound(String),
    /// The policy was trained on other observations than the evaluation provides.
    #[error(
        "{path} was trained with laser {trained}, but the evaluation's is {wanted}: the observations would not match"
    )]
    Incompatible {
        /// The file.
        path: String,
        /// The policy's laser.
        trained: String,
        /// The evaluation's laser.
        wanted: String,
    },
}

/// Finds the policy file `path` names: the file itself, `path/policy.weights` (a complete
/// checkpoint, or a shipped model's folder, which has no MANIFEST), or the newest complete
/// checkpoint's under `path/checkpoints/` (a run).
pub fn find_policy_file(path: &std::path::Path) -> Option<std::path::PathBuf> {
    if path.is_file() {
        return Some(path.to_path_buf());
    }
    let direct = path.join(POLICY_FILE);
    if direct.is_file() && (is_complete(path) || !path.join(MANIFEST).exists()) {
        return Some(direct);
    }
    newest_complete_with(&path.join(CHECKPOINTS_DIR), POLICY_FILE).map(|dir| dir.join(POLICY_FILE))
}

/// Loads the learned policy at `path` for evaluation under `config` (whose laser must match
/// the one it was trained with).
pub fn load_learned(
    path: &std::path::Path,
    config: &Config,
    device: Device,
) -> Result<LearnedPolicy, PolicyError> {
    let shown = path.display().to_string();
    let file = find_policy_file(path).ok_or_else(|| PolicyError::NotFound(shown.clone()))?;
    let policy = weights::PolicyFile::read(&file)?;
    if policy.config.laser != config.laser {
        return Err(PolicyError::Incompatible {
            path: file.display().to_string(),
            trained: format!("{:?}", policy.config.laser),
            wanted: format!("{:?}", config.laser),
        });
    }
    let mut network = LearnedNetwork::new(&policy.config, &device);
    let fail = |source| PolicyError::Weights {
        path: file.display().to_string(),
        source,
    };
    weights::verify(&policy.header, &policy.values, network.layout_id()).map_err(fail)?;
    network.load(&policy.values).map_err(fail)?;
    // The training configuration fixes the network and its action grid; the evaluation's the
    // scenario and the robot's limits.
    Ok(LearnedPolicy::new(network, config, device))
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
        let mut outcome = None;
        for _ in 0..400 {
            let c = sfm.act(&env);
            outcome = env.step(c).outcome;
            // The terminal step counts too: that is where a wall collision would show.
            let y = env.robot().position.y.abs();
            min_wall = min_wall.min(config.scenario.hallway.width / 2.0 - y);
            if outcome.is_some() {
                break;
            }
        }
        assert_eq!(outcome, Some(Outcome::Success));
        assert!(min_wall > config.robot.radius, "{min_wall}");
    }
}
