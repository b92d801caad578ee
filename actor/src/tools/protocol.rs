//! Named evaluation protocols: the settings laid over a policy's own configuration so that its
//! figures compare with published ones.

use throng_shared::config::{Config, CrowdModel, ScenarioKind};

/// An evaluation protocol (`--protocol crowdnav`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Protocol {
    /// CrowdNav's test (Chen et al. 2019, "Crowd-Robot Interaction"): circle crossing of a
    /// 4 m radius with 5 ORCA humans who do not see the robot, 25 s per episode, 500 test
    /// cases.
    #[value(name = "crowdnav")]
    CrowdNav,
}

impl Protocol {
    /// Episodes the protocol evaluates unless told otherwise.
    pub fn episodes(self) -> usize {
        match self {
            Protocol::CrowdNav => 500,
        }
    }

    /// `config` with the protocol's scenario, crowd and time limit. The robot (its speed
    /// limit, laser and step) stays the policy's own.
    pub fn apply(self, config: &Config) -> Config {
        let mut config = config.clone();
        match self {
            Protocol::CrowdNav => {
                config.scenario.name = ScenarioKind::CircleCrossing;
                config.scenario.pedestrians = 5;
                config.scenario.robot_visible = false;
                config.scenario.circle_crossing.radius = 4.0;
                config.crowd.model = CrowdModel::Orca;
                config.episode.max_time = 25.0;
            }
        }
        config
    }
}
