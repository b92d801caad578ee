//! The run configuration: one schema every process loads, with every default in one place.
//!
//! The defaults live in `deploy/configs/default.toml`, embedded here with `include_str!`. A user
//! file is laid over them table by table, so it only names what it changes; command-line
//! overrides (`--set key=value`) are laid over that. Before anything is deserialized, every key
//! of the user's file is checked against the defaults, so an unknown key or a value of the wrong
//! type is refused with the file, the dotted key and what was expected. [`Config::validate`]
//! then refuses values that parse but cannot work (a negative width, 200 people in 10 m²).

//!
//! Each section's struct lives with its checks in the file of its part of the system:
//! `scenario` (episode, scenario), `crowd` (pedestrians, crowd), `robot` (robot, laser,
//! reward, baseline), `learning` (network, dqn, exploration, ddpg, td3), `replay`, and `run`
//! (run, lockstep, actor, learner, curriculum, services); `layers` merges and checks the TOML
//! layers, `checker` collects the first failed check by its dotted key.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use crate::wire::TRANSITIONS_PER_BATCH;

mod checker;
mod crowd;
mod layers;
mod learning;
mod protocol;
mod replay;
mod retired;
mod robot;
mod run;
mod scenario;
#[cfg(test)]
mod tests;

pub use checker::Checker;
pub use crowd::{CrowdConfig, CrowdModel, OrcaConfig, PedestrianConfig};
pub use learning::{
    AblationConfig, ActorCriticConfig, Algorithm, DdpgConfig, DqnConfig, EpsilonSchedule,
    ExplorationConfig, NetworkConfig, Td3Config,
};
pub use protocol::{MixConfig, MixWorld, Protocol};
pub use replay::{CorruptSnapshot, ReplayConfig, TableKind};
pub use robot::{ActionGridConfig, BaselineConfig, LaserConfig, RewardConfig, RobotConfig};
pub use run::{
    ActorConfig, Backend, CurriculumConfig, CurriculumStage, LearnerConfig, LockstepConfig,
    RunConfig, ServicesConfig,
};
pub use scenario::{
    CircleCrossingConfig, CustomConfig, EpisodeConfig, HallwayConfig, ScenarioConfig, ScenarioKind,
    SquareCrossingConfig,
};

use layers::{check_keys, merge, parse_override, parse_table, sets_key};

/// The embedded default configuration, `deploy/configs/default.toml`.
pub const DEFAULT_TOML: &str = include_str!("../../../deploy/configs/default.toml");

/// Why a configuration was refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config file {}: {error}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error (in the message, not a `source`, so an error chain prints it once).
        error: std::io::Error,
    },
    /// The text is not TOML.
    #[error("{origin}: not valid TOML: {message}")]
    Syntax {
        /// The file (or `--set` override) the text came from.
        origin: String,
        /// The parser's message, with line and column.
        message: String,
    },
    /// A key that does not exist, or a value of the wrong type.
    #[error("{origin}: key `{key}`: {message}")]
    Key {
        /// The file (or override) that holds the key.
        origin: String,
        /// The dotted key, e.g. `laser.max_range`.
        key: String,
        /// What was wrong and what was expected.
        message: String,
    },
    /// A value that parses but cannot work.
    #[error("{origin}: `{key}` {message}")]
    Invalid {
        /// The file the configuration came from.
        origin: String,
        /// The dotted key.
        key: String,
        /// What is wrong with the value.
        message: String,
    },
}

/// Where a configuration comes from on every command line: `--config` and `--set`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ConfigFiles {
    /// Run configuration (TOML) laid over the embedded defaults (deploy/configs/default.toml):
    /// keys it omits keep their defaults.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override one key (repeatable): `--set scenario.pedestrians=5`; a bare word is a string
    /// (`--set ablation.epsilon_schedule=linear`); lists and tables are TOML
    /// (`--set 'network.hidden=[256, 256]'`).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
}

impl ConfigFiles {
    /// The defaults, the file and the overrides, in that order, validated.
    pub fn load(&self) -> Result<Config, ConfigError> {
        Config::load(self.config.as_deref(), &self.overrides)
    }
}

/// The configuration options of every process of a run: `--config`, `--set`, `--seed`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ConfigArgs {
    #[command(flatten)]
    /// `--config` and `--set`.
    pub files: ConfigFiles,
    /// The run seed (default: run.seed of the configuration).
    #[arg(long)]
    pub seed: Option<u64>,
}

impl ConfigArgs {
    /// The configuration with the seed laid over it, validated.
    pub fn load(&self) -> Result<Config, ConfigError> {
        let mut config = self.files.load()?;
        if let Some(seed) = self.seed {
            config.run.seed = seed;
            config.validate()?;
        }
        Ok(config)
    }
}

/// A whole run's configuration. See `deploy/configs/default.toml` for each key's meaning and
/// default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// `[run]`.
    pub run: RunConfig,
    /// `[lockstep]`.
    pub lockstep: LockstepConfig,
    /// `[episode]`.
    pub episode: EpisodeConfig,
    /// `[scenario]`.
    pub scenario: ScenarioConfig,
    /// `[mix]`.
    pub mix: MixConfig,
    /// `[pedestrians]`.
    pub pedestrians: PedestrianConfig,
    /// `[crowd]`.
    pub crowd: CrowdConfig,
    /// `[robot]`.
    pub robot: RobotConfig,
    /// `[laser]`.
    pub laser: LaserConfig,
    /// `[reward]`.
    pub reward: RewardConfig,
    /// `[baseline]`.
    pub baseline: BaselineConfig,
    /// `[network]`.
    pub network: NetworkConfig,
    /// `[dqn]`.
    pub dqn: DqnConfig,
    /// `[exploration]`.
    pub exploration: ExplorationConfig,
    /// `[actor_critic]`.
    pub actor_critic: ActorCriticConfig,
    /// `[ddpg]`.
    pub ddpg: DdpgConfig,
    /// `[td3]`.
    pub td3: Td3Config,
    /// `[actor]`.
    pub actor: ActorConfig,
    /// `[replay]`.
    pub replay: ReplayConfig,
    /// `[learner]`.
    pub learner: LearnerConfig,
    /// `[curriculum]`.
    pub curriculum: CurriculumConfig,
    /// `[services]`.
    pub services: ServicesConfig,
    /// `[ablation]`.
    pub ablation: AblationConfig,
}

/// Appends to `lines` each leaf of `ours` (under `prefix`) that `defaults` lacks or holds
/// otherwise.
fn diff_tables(ours: &toml::Table, defaults: &toml::Table, prefix: &str, lines: &mut Vec<String>) {
    for (key, value) in ours {
        let dotted = format!("{prefix}{key}");
        match (value, defaults.get(key)) {
            (toml::Value::Table(ours), Some(toml::Value::Table(defaults))) => {
                diff_tables(ours, defaults, &format!("{dotted}."), lines)
            }
            (value, default) if default != Some(value) => {
                lines.push(format!("{dotted} = {}", toml_inline(value)))
            }
            _ => {}
        }
    }
}

/// `value` on one line, as TOML writes it.
fn toml_inline(value: &toml::Value) -> String {
    match value {
        toml::Value::Table(table) => {
            let fields: Vec<String> = table
                .iter()
                .map(|(k, v)| format!("{k} = {}", toml_inline(v)))
                .collect();
            format!("{{ {} }}", fields.join(", "))
        }
        toml::Value::Array(items) => {
            let items: Vec<String> = items.iter().map(toml_inline).collect();
            format!("[{}]", items.join(", "))
        }
        other => other.to_string(),
    }
}

impl Default for Config {
    fn default() -> Self {
        // The embedded file is fixed at build time and a test parses and validates it, so a
        // failure here is a build defect, not an input error.
        Config::from_toml(DEFAULT_TOML, "default.toml").expect("embedded default.toml is valid")
    }
}

impl Config {
    /// Loads the defaults, laid over by `path` (if any) and then by `overrides`
    /// (`key=value` pairs, the value in TOML syntax, e.g. `replay.capacity=5000`).
    pub fn load(path: Option<&Path>, overrides: &[String]) -> Result<Config, ConfigError> {
        let (text, origin) = match path {
            Some(path) => {
                let text = std::fs::read_to_string(path).map_err(|error| ConfigError::Read {
                    path: path.to_path_buf(),
                    error,
                })?;
                (text, path.display().to_string())
            }
            None => (String::new(), "default.toml".to_string()),
        };
        Self::from_toml_with(&text, &origin, overrides)
    }

    /// `text` (from `origin`) laid over the defaults, then `overrides` over that.
    pub fn from_toml_with(
        text: &str,
        origin: &str,
        overrides: &[String],
    ) -> Result<Config, ConfigError> {
        let origin = origin.to_string();
        let mut layers = vec![(parse_table(text, &origin)?, origin.clone())];
        for item in overrides {
            layers.push((parse_override(item)?, format!("--set {item}")));
        }
        Self::from_user_layers(layers, &origin)
    }

    /// Parses one TOML document laid over the defaults.
    pub fn from_toml(text: &str, origin: &str) -> Result<Config, ConfigError> {
        Self::from_user_layers(
            vec![(parse_table(text, origin)?, origin.to_string())],
            origin,
        )
    }

    /// Parses a configuration an earlier build may have written (the one embedded in a policy
    /// file or an evaluation record): retired keys are carried over to today's (`retired.rs`)
    /// instead of refused.
    pub fn from_saved_toml(text: &str, origin: &str) -> Result<Config, ConfigError> {
        let mut table = parse_table(text, origin)?;
        retired::carry_over(&mut table, origin)?;
        Self::from_layers(vec![(table, origin.to_string())], origin)
    }

    /// `layers` a user wrote, refused where one names a retired key, laid over the defaults.
    fn from_user_layers(
        layers: Vec<(toml::Table, String)>,
        origin: &str,
    ) -> Result<Config, ConfigError> {
        let td3 = layers
            .iter()
            .rev()
            .find_map(|(layer, _)| retired::get(layer, "run.algorithm"))
            .and_then(toml::Value::as_str)
            == Some("td3");
        for (layer, layer_origin) in &layers {
            retired::refuse_retired(layer, layer_origin, td3)?;
        }
        Self::from_layers(layers, origin)
    }

    fn from_layers(
        layers: Vec<(toml::Table, String)>,
        origin: &str,
    ) -> Result<Config, ConfigError> {
        let mut merged = parse_table(DEFAULT_TOML, "default.toml")?;
        for (layer, layer_origin) in &layers {
            check_keys(layer, &merged, "", layer_origin)?;
            merge(&mut merged, layer.clone());
        }
        let config: Config =
            serde_path_to_error::deserialize(merged).map_err(|e| ConfigError::Key {
                origin: origin.to_string(),
                key: e.path().to_string(),
                message: e.into_inner().to_string(),
            })?;
        config.check().map_err(|(key, message)| {
            // Name the layer the bad value came from: the last one that sets the key.
            let origin = layers
                .iter()
                .rev()
                .find(|(layer, _)| sets_key(layer, &key))
                .map_or("default.toml", |(_, origin)| origin.as_str());
            ConfigError::Invalid {
                origin: origin.to_string(),
                key,
                message,
            }
        })?;
        Ok(config)
    }

    /// The configuration as TOML, as written into a run's directory.
    pub fn to_toml(&self) -> String {
        // Every field is a plain number, string, bool, array or table: serialization cannot fail.
        toml::to_string(self).expect("config serializes to TOML")
    }

    /// Where this configuration differs from the defaults: one `dotted.key = value` line per
    /// differing leaf (arrays and inline tables whole), in key order.
    pub fn differences_from_defaults(&self) -> Vec<String> {
        let table = |config: &Config| toml::Table::try_from(config).unwrap_or_default();
        let mut lines = Vec::new();
        diff_tables(&table(self), &table(&Config::default()), "", &mut lines);
        lines.sort();
        lines
    }

    /// Number of discrete commands in the action grid: every forward heading at every speed,
    /// the reverse headings, and the ablation's stop and two turns.
    pub fn discrete_actions(&self) -> usize {
        let a = &self.robot.actions;
        a.speeds.len() * a.headings_deg.len()
            + a.reverse_headings_deg.len()
            + usize::from(self.ablation.stop_action)
            + if self.turns() { 2 } else { 0 }
    }

    /// Whether the robot may turn (`ablation.turn_rate`).
    pub fn turns(&self) -> bool {
        self.robot.max_turn_rate > 0.0 && self.ablation.turn_rate > 0.0
    }

    /// Dimension of a continuous command: (v_x, v_y), plus ω when turning is allowed.
    pub fn continuous_action_dim(&self) -> usize {
        if self.turns() { 3 } else { 2 }
    }

    /// n of the n-step returns of the configured algorithm.
    pub fn n_step(&self) -> usize {
        match self.run.algorithm {
            Algorithm::Dqn => self.dqn.n_step,
            Algorithm::Ddpg | Algorithm::Td3 => self.actor_critic.n_step,
        }
    }

    /// Discount γ of the configured algorithm.
    pub fn gamma(&self) -> f64 {
        match self.run.algorithm {
            Algorithm::Dqn => self.dqn.gamma,
            Algorithm::Ddpg => self.ddpg.gamma,
            Algorithm::Td3 => self.td3.gamma,
        }
    }

    /// Batch size of the configured algorithm.
    pub fn batch_size(&self) -> usize {
        match self.run.algorithm {
            Algorithm::Dqn => self.dqn.batch_size,
            Algorithm::Ddpg | Algorithm::Td3 => self.actor_critic.batch_size,
        }
    }

    /// Refuses values that parse but cannot work (after a program changed the loaded
    /// configuration, e.g. from its command line); the error names the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.check().map_err(|(key, message)| ConfigError::Invalid {
            origin: "the configuration".to_string(),
            key,
            message,
        })
    }

    /// Every section's checks: the first failure's dotted key and message.
    fn check(&self) -> Result<(), (String, String)> {
        let mut c = Checker::default();
        c.section("episode", |c| self.episode.check(c));
        c.section("scenario", |c| {
            self.scenario
                .check(c, self.robot.radius, self.pedestrians.radius)
        });
        c.section("mix", |c| self.mix.check(c, self));
        c.section("pedestrians", |c| self.pedestrians.check(c));
        c.section("crowd", |c| self.crowd.check(c));
        c.section("robot", |c| self.robot.check(c));
        c.section("laser", |c| self.laser.check(c));
        c.section("reward", |c| self.reward.check(c));
        c.section("baseline", |c| self.baseline.check(c));
        c.section("network", |c| self.network.check(c, self.laser.beams()));
        c.section("dqn", |c| self.dqn.check(c));
        c.section("actor_critic", |c| self.actor_critic.check(c));
        c.section("ddpg", |c| self.ddpg.check(c));
        c.section("td3", |c| self.td3.check(c));
        c.section("actor", |c| self.actor.check(c));
        c.section("replay", |c| {
            self.replay
                .check(c, TRANSITIONS_PER_BATCH, self.batch_size())
        });
        c.section("learner", |c| self.learner.check(c));
        c.section("curriculum", |c| self.curriculum.check(c));
        c.section("services", |c| self.services.check(c));
        c.section("lockstep", |c| self.lockstep.check(c));
        c.section("ablation", |c| self.ablation.check(c));
        c.section("robot", |c| {
            c.require(
                "actions",
                self.discrete_actions() >= 2,
                "must define at least two commands",
            );
            c.require(
                "max_turn_rate",
                self.ablation.turn_rate <= self.robot.max_turn_rate,
                "must be at least ablation.turn_rate",
            );
        });
        c.finish()
    }
}
