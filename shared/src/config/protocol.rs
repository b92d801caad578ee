//! Named test worlds (protocols) and the mixture of worlds a generalist trains on.
//!
//! A protocol fixes the world of an evaluation: the scenario, the crowd, the pedestrians' model
//! and the time limit, from the defaults up (nothing of the policy's own world is kept), and for
//! the published tests the robot's speed limit (every published robot of CrowdNav and CrowdNav++
//! moves at 1.0 m/s). The robot's radius, acceleration limits, laser and control step stay the
//! policy's own. `actor eval --protocol` lays one over a policy's configuration; `[mix]` lists
//! the worlds an actor draws its episodes from.

use serde::{Deserialize, Serialize};

use super::checker::Checker;
use super::{Config, CrowdModel, ScenarioKind};

/// A named test world.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
pub enum Protocol {
    /// CrowdNav's test (Chen et al. 2019, "Crowd-Robot Interaction"): circle crossing of a
    /// 4 m radius with 5 ORCA humans who do not see the robot, 25 s per episode, a robot of
    /// 1.0 m/s, 500 test cases.
    #[value(name = "crowdnav")]
    #[serde(rename = "crowdnav")]
    CrowdNav,
    /// CrowdNav++'s test (Liu et al. 2023, repository CrowdNav_Prediction_AttnGraph, the
    /// settings of its published ORCA, social-force and GST baselines): an open 12 x 12 m
    /// arena, 20 ORCA humans (1.0 m/s, radius 0.3, safety space 0.15) who do not see the
    /// robot, cross a circle of 6 sqrt 2 m and are replaced when they arrive; a robot of
    /// 1.0 m/s between random points at least 8 m apart; 0.25 s steps, everything moved and
    /// checked once per step, timeout after 195 steps (their `global_time >= time_limit - 1`
    /// with a 50 s limit), 500 test cases.
    #[value(name = "crowdnav-plus")]
    #[serde(rename = "crowdnav-plus")]
    CrowdNavPlus,
    /// CrowdNav's square crossing with 10 ORCA humans who do not see the robot (each walks
    /// from a random point of one half of a 10 m square to one of the other), 25 s, a robot of
    /// 1.0 m/s, 500 test cases.
    #[value(name = "square-crossing")]
    #[serde(rename = "square-crossing")]
    SquareCrossing,
    /// The thesis's hallway: 20 x 4 m, 10 social-force people who see the robot, 60 s; the
    /// robot's speed limit stays the policy's own.
    #[value(name = "hallway")]
    #[serde(rename = "hallway")]
    Hallway,
}

impl Protocol {
    /// Episodes the protocol evaluates unless told otherwise.
    pub fn episodes(self) -> usize {
        match self {
            Protocol::Hallway => 200,
            _ => 500,
        }
    }

    /// The name `--protocol` and `[mix]` spell.
    pub fn name(self) -> &'static str {
        match self {
            Protocol::CrowdNav => "crowdnav",
            Protocol::CrowdNavPlus => "crowdnav-plus",
            Protocol::SquareCrossing => "square-crossing",
            Protocol::Hallway => "hallway",
        }
    }

    /// `config` in the protocol's world (see the module docs), without its `[mix]`.
    pub fn apply(self, config: &Config) -> Config {
        let defaults = Config::default();
        let mut config = config.clone();
        config.mix.worlds.clear();
        config.scenario = defaults.scenario;
        config.pedestrians = defaults.pedestrians;
        config.crowd = defaults.crowd;
        config.episode.max_time = defaults.episode.max_time;
        config.episode.goal_tolerance = defaults.episode.goal_tolerance;
        config.baseline.sensor_range = defaults.baseline.sensor_range;
        if self != Protocol::Hallway {
            config.scenario.robot_visible = false;
            config.crowd.model = CrowdModel::Orca;
            pin_speed_limit(&mut config, 1.0);
        }
        match self {
            Protocol::CrowdNav => {
                config.scenario.name = ScenarioKind::CircleCrossing;
                config.scenario.pedestrians = 5;
                config.scenario.circle_crossing.radius = 4.0;
                config.episode.max_time = 25.0;
            }
            Protocol::SquareCrossing => {
                config.scenario.name = ScenarioKind::SquareCrossing;
                config.scenario.pedestrians = 10;
                config.scenario.circle_crossing.radius = 4.0;
                config.scenario.square_crossing.width = 10.0;
                config.episode.max_time = 25.0;
            }
            Protocol::CrowdNavPlus => {
                // The arena's geometry is CrowdNav++'s (actor/src/sim/scenario.rs `arena`).
                config.scenario.name = ScenarioKind::Arena;
                config.scenario.pedestrians = 20;
                let orca = &mut config.crowd.orca;
                orca.preferred_speed = 1.0;
                orca.neighbor_distance = 10.0;
                orca.max_neighbors = 20;
                orca.time_horizon = 5.0;
                orca.time_horizon_walls = 5.0;
                // RVO2's 0.01 on top of CrowdNav++'s safety space.
                orca.safety_space = 0.16;
                let p = &mut config.pedestrians;
                p.radius = 0.3;
                // A human within its radius of its goal is replaced.
                p.goal_tolerance = 0.3;
                // Humans and the robot move once per step, as theirs do.
                p.substeps = 1;
                config.episode.goal_tolerance = 0.3;
                config.episode.max_time = 48.75;
                // Their ORCA and social-force robots see 5 m.
                config.baseline.sensor_range = 5.0;
            }
            Protocol::Hallway => {
                config.scenario.name = ScenarioKind::Hallway;
                config.scenario.pedestrians = 10;
                config.scenario.robot_visible = true;
                config.crowd.model = CrowdModel::SocialForce;
            }
        }
        config
    }
}

/// Pins the robot's speed limit to `limit`; a DQN grid's faster commands drive at the limit
/// (as the robot would drive them anyway).
fn pin_speed_limit(config: &mut Config, limit: f64) {
    let robot = &mut config.robot;
    robot.max_speed = limit;
    for s in &mut robot.actions.speeds {
        *s = s.min(limit);
    }
    robot.actions.reverse_speed = robot.actions.reverse_speed.min(limit);
}

/// `[mix]`: the worlds a generalist's actors draw their episodes from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MixConfig {
    /// The worlds; empty: every episode in `[scenario]`'s world.
    pub worlds: Vec<MixWorld>,
}

/// One world of the mixture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MixWorld {
    /// The protocol whose world this is.
    pub protocol: Protocol,
    /// Each episode's crowd is uniform in [min, max] (capped by the curriculum's stage).
    pub pedestrians: [usize; 2],
    /// Relative share of the episodes.
    pub weight: f64,
    /// The pedestrians' model instead of the protocol's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crowd: Option<CrowdModel>,
    /// Whether they see the robot, instead of the protocol's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robot_visible: Option<bool>,
}

impl MixWorld {
    /// `config` in this world, with its largest crowd.
    pub fn apply(&self, config: &Config) -> Config {
        let mut world = self.protocol.apply(config);
        world.scenario.pedestrians = self.pedestrians[1];
        if let Some(model) = self.crowd {
            world.crowd.model = model;
        }
        if let Some(visible) = self.robot_visible {
            world.scenario.robot_visible = visible;
        }
        world
    }
}

impl MixConfig {
    /// Checks `[mix]`; each world must be a valid configuration laid over `config`.
    pub fn check(&self, c: &mut Checker, config: &Config) {
        for (i, w) in self.worlds.iter().enumerate() {
            let key = format!("worlds[{i}]");
            c.positive(&format!("{key}.weight"), w.weight);
            c.require(
                &format!("{key}.pedestrians"),
                w.pedestrians[0] <= w.pedestrians[1],
                "must be [min, max] with min <= max",
            );
            if let Err((inner, message)) = w.apply(config).check() {
                c.require(
                    &key,
                    false,
                    &format!("gives a world whose `{inner}` {message}"),
                );
            }
        }
    }
}
