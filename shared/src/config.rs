//! The run configuration: one schema every process loads, with every default in one place.
//!
//! The defaults live in `deploy/configs/default.toml`, embedded here with `include_str!`. A user
//! file is laid over them table by table, so it only names what it changes; command-line
//! overrides (`--set key=value`) are laid over that. Before anything is deserialized, every key
//! of the user's file is checked against the defaults, so an unknown key or a value of the wrong
//! type is refused with the file, the dotted key and what was expected. [`Config::validate`]
//! then refuses values that parse but cannot work (a negative width, 200 people in 10 m²).

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use crate::wire::{MAX_BEAMS, TRANSITIONS_PER_BATCH};

/// The embedded default configuration, `deploy/configs/default.toml`.
pub const DEFAULT_TOML: &str = include_str!("../../deploy/configs/default.toml");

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

/// A whole run's configuration. See `deploy/configs/default.toml` for each key's meaning and
/// default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct Config {
    pub run: RunConfig,
    pub lockstep: LockstepConfig,
    pub episode: EpisodeConfig,
    pub scenario: ScenarioConfig,
    pub pedestrians: PedestrianConfig,
    pub crowd: CrowdConfig,
    pub robot: RobotConfig,
    pub laser: LaserConfig,
    pub reward: RewardConfig,
    pub baseline: BaselineConfig,
    pub network: NetworkConfig,
    pub dqn: DqnConfig,
    pub exploration: ExplorationConfig,
    pub ddpg: DdpgConfig,
    pub td3: Td3Config,
    pub actor: ActorConfig,
    pub replay: ReplayConfig,
    pub learner: LearnerConfig,
    pub curriculum: CurriculumConfig,
    pub services: ServicesConfig,
}

/// The learning method, which fixes the action space.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Algorithm {
    /// Deep Q-network over the discrete action grid.
    Dqn,
    /// Deep deterministic policy gradient over continuous velocities.
    Ddpg,
    /// Twin delayed DDPG (Fujimoto et al. 2018) over continuous velocities.
    Td3,
}

impl Algorithm {
    /// Whether the policy is a deterministic network μ(s) over continuous velocities (DDPG and
    /// TD3), rather than a Q-network over the discrete grid.
    pub fn is_continuous(self) -> bool {
        matches!(self, Algorithm::Ddpg | Algorithm::Td3)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct RunConfig {
    pub seed: u64,
    pub algorithm: Algorithm,
    pub runs_dir: PathBuf,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct LockstepConfig {
    pub enabled: bool,
    pub steps_per_round: u64,
    pub updates_per_round: u64,
    pub rounds: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct EpisodeConfig {
    pub step_time: f64,
    pub max_time: f64,
    pub goal_tolerance: f64,
}

/// Which scenario an environment builds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ScenarioKind {
    /// A straight hallway with people walking both ways.
    Hallway,
    /// CrowdNav's circle crossing.
    CircleCrossing,
    /// CrowdNav's square crossing.
    SquareCrossing,
    /// User-drawn geometry and routes.
    Custom,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct ScenarioConfig {
    pub name: ScenarioKind,
    pub pedestrians: usize,
    pub robot_visible: bool,
    pub segments: Vec<[f64; 4]>,
    pub polygons: Vec<Vec<[f64; 2]>>,
    pub hallway: HallwayConfig,
    pub circle_crossing: CircleCrossingConfig,
    pub square_crossing: SquareCrossingConfig,
    pub custom: CustomConfig,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct HallwayConfig {
    pub length: f64,
    pub width: f64,
    pub start_margin: f64,
    pub goal_distance_min: f64,
    pub goal_distance_max: f64,
    pub lateral_offset_max: f64,
    pub pillars: Vec<[f64; 3]>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct CircleCrossingConfig {
    pub radius: f64,
    pub jitter: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct SquareCrossingConfig {
    pub width: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct CustomConfig {
    pub robot_start: [f64; 2],
    pub robot_goal: [f64; 2],
    pub jitter: f64,
    pub waypoints: Vec<[f64; 2]>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct PedestrianConfig {
    pub radius: f64,
    pub tau: f64,
    pub v0: f64,
    pub sigma: f64,
    pub step_time_ellipse: f64,
    pub u0: f64,
    pub wall_range: f64,
    pub fov_deg: f64,
    pub out_of_view_factor: f64,
    pub speed_mean: f64,
    pub speed_std: f64,
    pub speed_min: f64,
    pub speed_max: f64,
    pub max_speed_factor: f64,
    pub interaction_range: f64,
    pub substeps: u32,
    pub goal_tolerance: f64,
}

/// How pedestrians move.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CrowdModel {
    /// Helbing–Molnár social forces ([pedestrians]).
    SocialForce,
    /// Optimal reciprocal collision avoidance ([crowd.orca]).
    Orca,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct CrowdConfig {
    pub model: CrowdModel,
    pub orca: OrcaConfig,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct OrcaConfig {
    pub preferred_speed: f64,
    pub neighbor_distance: f64,
    pub max_neighbors: u32,
    pub time_horizon: f64,
    pub time_horizon_walls: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct RobotConfig {
    pub radius: f64,
    pub max_speed: f64,
    pub max_turn_rate: f64,
    pub max_accel: f64,
    pub max_turn_accel: f64,
    pub actions: ActionGridConfig,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct ActionGridConfig {
    pub speeds: Vec<f64>,
    pub headings_deg: Vec<f64>,
    pub reverse_speed: f64,
    pub reverse_headings_deg: Vec<f64>,
    pub stop: bool,
    pub turn_rate: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct LaserConfig {
    pub fov_deg: f64,
    pub resolution_deg: f64,
    pub max_range: f64,
    pub noise_std: f64,
    pub dropout: f64,
}

impl LaserConfig {
    /// Number of beams per scan: the field of view divided by the resolution.
    pub fn beams(&self) -> usize {
        (self.fov_deg / self.resolution_deg).round() as usize
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct RewardConfig {
    pub progress: f64,
    pub arrival: f64,
    pub person_collision: f64,
    pub wall_collision: f64,
    pub discomfort_distance: f64,
    pub discomfort_weight: f64,
    pub time_penalty: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct BaselineConfig {
    pub tau: f64,
    pub person_strength: f64,
    pub person_range: f64,
    pub wall_strength: f64,
    pub wall_range: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct NetworkConfig {
    pub conv_channels: Vec<usize>,
    pub conv_kernels: Vec<usize>,
    pub conv_strides: Vec<usize>,
    pub hidden: Vec<usize>,
    pub dueling: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct DqnConfig {
    pub gamma: f64,
    pub n_step: usize,
    pub double: bool,
    pub learning_rate: f64,
    pub batch_size: usize,
    pub huber_delta: f64,
    pub grad_clip_norm: f64,
    pub target_update_interval: u64,
}

/// How each actor's ε is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EpsilonSchedule {
    /// Ape-X: a fixed ε per actor, spread geometrically over the actors.
    ApeX,
    /// One linear decay over each actor's env steps.
    Linear,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct ExplorationConfig {
    pub schedule: EpsilonSchedule,
    pub base: f64,
    pub alpha: f64,
    pub warmup_steps: u64,
    pub linear_start: f64,
    pub linear_end: f64,
    pub linear_steps: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct DdpgConfig {
    pub gamma: f64,
    pub n_step: usize,
    pub actor_learning_rate: f64,
    pub critic_learning_rate: f64,
    pub batch_size: usize,
    pub tau: f64,
    pub grad_clip_norm: f64,
    pub output_init: f64,
    pub noise: ActionNoise,
    pub noise_sigma: f64,
    pub noise_sigma_min: f64,
    pub noise_decay_steps: u64,
    pub ou_theta: f64,
}

/// The exploration noise added to μ(s) on the actors (DDPG and TD3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionNoise {
    /// Independent Gaussian noise every step (TD3's choice).
    Gaussian,
    /// Ornstein–Uhlenbeck noise, correlated in time (DDPG's original choice).
    #[serde(rename = "ou")]
    OrnsteinUhlenbeck,
}

/// What TD3 adds to the DDPG settings it shares.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct Td3Config {
    pub policy_noise: f64,
    pub noise_clip: f64,
    pub policy_delay: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct ActorConfig {
    pub envs: usize,
    pub weights_poll_steps: u64,
    pub initial_priorities: bool,
    pub retry_buffer: usize,
}

/// The replay table's sampling rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TableKind {
    /// P(i) ∝ p_i^α with importance weights.
    Prioritized,
    /// Every stored transition equally likely.
    Uniform,
}

/// What the replay server does with a snapshot it cannot read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CorruptSnapshot {
    /// Log the reason and start with an empty table.
    StartEmpty,
    /// Log the reason and exit with an error.
    Exit,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct ReplayConfig {
    pub table: TableKind,
    pub capacity: usize,
    pub alpha: f64,
    pub beta_start: f64,
    pub beta_end: f64,
    pub beta_samples: u64,
    pub priority_epsilon: f64,
    pub min_size: usize,
    pub samples_per_insert: f64,
    pub error_buffer: f64,
    pub snapshot: bool,
    pub snapshot_interval: f64,
    pub on_corrupt_snapshot: CorruptSnapshot,
}

impl ReplayConfig {
    /// Why the samples-per-insert limiter of this configuration could deadlock or never start,
    /// for inserts of `insert_batch` and samples of `sample_batch` items; `None` if it cannot.
    ///
    /// With ratio ρ and error buffer e, inserts are allowed while d + nρ ≤ ρm + e and samples
    /// while d − b ≥ ρm − e (d = inserted·ρ − sampled): both are blocked at once exactly when
    /// the window 2e is narrower than nρ + b.
    /// The answer names the key at fault.
    pub fn limiter_problem(
        &self,
        insert_batch: usize,
        sample_batch: usize,
    ) -> Option<(&'static str, String)> {
        if self.min_size < sample_batch {
            return Some((
                "replay.min_size",
                format!(
                    "min_size {} is below the batch size {sample_batch}: the first samples could never be drawn",
                    self.min_size
                ),
            ));
        }
        let needed = insert_batch as f64 * self.samples_per_insert + sample_batch as f64;
        if self.samples_per_insert > 0.0 && 2.0 * self.error_buffer < needed {
            return Some((
                "replay.error_buffer",
                format!(
                    "is {}: with samples_per_insert {}, inserts of {insert_batch} and samples of {sample_batch} it must be at least {} or inserts and samples deadlock",
                    self.error_buffer,
                    self.samples_per_insert,
                    needed / 2.0
                ),
            ));
        }
        None
    }
}

/// The burn CPU backend the networks run on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// burn's pure-Rust CPU backend.
    Flex,
    /// burn's ndarray backend (deprecated in 0.22).
    Ndarray,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct LearnerConfig {
    pub backend: Backend,
    pub publish_interval: u64,
    pub report_interval: f64,
    pub checkpoint_interval: u64,
    pub checkpoint_seconds: f64,
    pub keep_checkpoints: usize,
    pub max_updates: u64,
    pub prefetch: usize,
    pub eval_interval: u64,
    pub eval_episodes: usize,
    pub eval_seed: u64,
    pub plot_interval: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct CurriculumConfig {
    pub stages: Vec<CurriculumStage>,
}

/// One stage of the curriculum: a crowd size, and the greedy success rate that ends it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct CurriculumStage {
    pub pedestrians: usize,
    pub success: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct ServicesConfig {
    pub transitions_buffer: usize,
    pub max_actors: usize,
    pub send_timeout: f64,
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
        Self::from_layers(layers, &origin)
    }

    /// Parses one TOML document laid over the defaults.
    pub fn from_toml(text: &str, origin: &str) -> Result<Config, ConfigError> {
        Self::from_layers(
            vec![(parse_table(text, origin)?, origin.to_string())],
            origin,
        )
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
        config.validate().map_err(|(key, message)| {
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

    /// Number of discrete commands in the action grid.
    pub fn discrete_actions(&self) -> usize {
        let grid = &self.robot.actions;
        grid.speeds.len() * grid.headings_deg.len()
            + grid.reverse_headings_deg.len()
            + usize::from(grid.stop)
            + if grid.turn_rate > 0.0 { 2 } else { 0 }
    }

    /// Dimension of a continuous command: (v_x, v_y), plus ω when turning is allowed.
    pub fn continuous_action_dim(&self) -> usize {
        if self.robot.max_turn_rate > 0.0 && self.robot.actions.turn_rate > 0.0 {
            3
        } else {
            2
        }
    }

    /// n of the n-step returns of the configured algorithm.
    pub fn n_step(&self) -> usize {
        match self.run.algorithm {
            Algorithm::Dqn => self.dqn.n_step,
            Algorithm::Ddpg | Algorithm::Td3 => self.ddpg.n_step,
        }
    }

    /// Discount γ of the configured algorithm.
    pub fn gamma(&self) -> f64 {
        match self.run.algorithm {
            Algorithm::Dqn => self.dqn.gamma,
            Algorithm::Ddpg | Algorithm::Td3 => self.ddpg.gamma,
        }
    }

    /// Batch size of the configured algorithm.
    pub fn batch_size(&self) -> usize {
        match self.run.algorithm {
            Algorithm::Dqn => self.dqn.batch_size,
            Algorithm::Ddpg | Algorithm::Td3 => self.ddpg.batch_size,
        }
    }

    /// Refuses values that parse but cannot work; the error names the key.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let mut c = Checker::default();
        let e = &self.episode;
        c.positive("episode.step_time", e.step_time);
        c.positive("episode.max_time", e.max_time);
        c.positive("episode.goal_tolerance", e.goal_tolerance);

        let s = &self.scenario;
        let h = &s.hallway;
        c.positive("scenario.hallway.length", h.length);
        c.positive("scenario.hallway.width", h.width);
        c.non_negative("scenario.hallway.start_margin", h.start_margin);
        c.positive("scenario.hallway.goal_distance_min", h.goal_distance_min);
        c.require(
            "scenario.hallway.goal_distance_max",
            h.goal_distance_max >= h.goal_distance_min,
            "must be at least goal_distance_min",
        );
        c.non_negative("scenario.hallway.lateral_offset_max", h.lateral_offset_max);
        if s.name == ScenarioKind::Hallway && h.width > 0.0 && h.length > 0.0 {
            c.require(
                "scenario.hallway.width",
                h.width > 2.0 * self.robot.radius,
                "must leave room for the robot (more than twice robot.radius)",
            );
            c.require(
                "scenario.hallway.lateral_offset_max",
                h.lateral_offset_max + self.robot.radius < h.width / 2.0,
                "puts the robot into a wall: keep it below width / 2 - robot.radius",
            );
            c.require(
                "scenario.hallway.goal_distance_max",
                h.start_margin + h.goal_distance_max < h.length,
                "puts the waypoint beyond the hallway's end: keep start_margin + goal_distance_max below length",
            );
            // Random placement stops working long before discs touch; a quarter of the free
            // area is a generous bound (random sequential packing jams near 0.55).
            let disc = std::f64::consts::PI * (self.pedestrians.radius + 0.1).powi(2);
            let needed = s.pedestrians as f64 * disc;
            let area = h.length * h.width;
            c.require(
                "scenario.pedestrians",
                needed <= 0.25 * area,
                &format!(
                    "is too many for a {:.0} m² hallway ({} pedestrians need {:.1} m²; at most {} fit)",
                    area,
                    s.pedestrians,
                    needed / 0.25,
                    (0.25 * area / disc).floor()
                ),
            );
        }
        for (i, p) in h.pillars.iter().enumerate() {
            c.positive(&format!("scenario.hallway.pillars[{i}] half_side"), p[2]);
        }
        c.positive("scenario.circle_crossing.radius", s.circle_crossing.radius);
        c.non_negative("scenario.circle_crossing.jitter", s.circle_crossing.jitter);
        c.positive("scenario.square_crossing.width", s.square_crossing.width);
        if s.name == ScenarioKind::CircleCrossing {
            let r = s.circle_crossing.radius;
            let spacing = 2.0 * std::f64::consts::PI * r / s.pedestrians.max(1) as f64;
            c.require(
                "scenario.pedestrians",
                spacing > 2.0 * self.pedestrians.radius + 0.1,
                "is too many for the circle: neighbours would overlap at their starts",
            );
        }
        c.non_negative("scenario.custom.jitter", s.custom.jitter);
        if s.name == ScenarioKind::Custom {
            c.require(
                "scenario.custom.waypoints",
                s.custom.waypoints.len() >= 2 || s.pedestrians == 0,
                "needs at least two points for pedestrians to walk between",
            );
        }
        for (i, poly) in s.polygons.iter().enumerate() {
            c.require(
                &format!("scenario.polygons[{i}]"),
                poly.len() >= 3,
                "needs at least three corners",
            );
        }

        let p = &self.pedestrians;
        c.positive("pedestrians.radius", p.radius);
        c.positive("pedestrians.tau", p.tau);
        c.non_negative("pedestrians.v0", p.v0);
        c.positive("pedestrians.sigma", p.sigma);
        c.non_negative("pedestrians.step_time_ellipse", p.step_time_ellipse);
        c.non_negative("pedestrians.u0", p.u0);
        c.positive("pedestrians.wall_range", p.wall_range);
        c.require(
            "pedestrians.fov_deg",
            p.fov_deg > 0.0 && p.fov_deg <= 360.0,
            "must be in (0, 360]",
        );
        c.require(
            "pedestrians.out_of_view_factor",
            (0.0..=1.0).contains(&p.out_of_view_factor),
            "must be in [0, 1]",
        );
        c.positive("pedestrians.speed_mean", p.speed_mean);
        c.non_negative("pedestrians.speed_std", p.speed_std);
        c.positive("pedestrians.speed_min", p.speed_min);
        c.require(
            "pedestrians.speed_max",
            p.speed_max >= p.speed_min,
            "must be at least speed_min",
        );
        c.require(
            "pedestrians.max_speed_factor",
            p.max_speed_factor >= 1.0,
            "must be at least 1",
        );
        c.positive("pedestrians.interaction_range", p.interaction_range);
        c.require(
            "pedestrians.substeps",
            p.substeps >= 1,
            "must be at least 1",
        );
        c.positive("pedestrians.goal_tolerance", p.goal_tolerance);

        let o = &self.crowd.orca;
        c.positive("crowd.orca.preferred_speed", o.preferred_speed);
        c.non_negative("crowd.orca.neighbor_distance", o.neighbor_distance);
        c.positive("crowd.orca.time_horizon", o.time_horizon);
        c.positive("crowd.orca.time_horizon_walls", o.time_horizon_walls);

        let r = &self.robot;
        c.positive("robot.radius", r.radius);
        c.positive("robot.max_speed", r.max_speed);
        c.non_negative("robot.max_turn_rate", r.max_turn_rate);
        c.positive("robot.max_accel", r.max_accel);
        c.positive("robot.max_turn_accel", r.max_turn_accel);
        let a = &r.actions;
        for (i, v) in a.speeds.iter().enumerate() {
            c.require(
                &format!("robot.actions.speeds[{i}]"),
                *v > 0.0 && *v <= r.max_speed,
                "must be in (0, robot.max_speed]",
            );
        }
        c.require(
            "robot.actions.reverse_speed",
            a.reverse_speed > 0.0 && a.reverse_speed <= r.max_speed,
            "must be in (0, robot.max_speed]",
        );
        c.require(
            "robot.actions.turn_rate",
            a.turn_rate >= 0.0 && a.turn_rate <= r.max_turn_rate,
            "must be in [0, robot.max_turn_rate]",
        );
        c.require(
            "robot.actions",
            self.discrete_actions() >= 2,
            "must define at least two commands",
        );

        let l = &self.laser;
        c.require(
            "laser.fov_deg",
            l.fov_deg > 0.0 && l.fov_deg <= 360.0,
            "must be in (0, 360]",
        );
        c.positive("laser.resolution_deg", l.resolution_deg);
        if l.fov_deg > 0.0 && l.resolution_deg > 0.0 {
            c.require(
                "laser.resolution_deg",
                (1..=MAX_BEAMS).contains(&l.beams()),
                &format!(
                    "gives {} beams over laser.fov_deg; the wire format holds 1 to {MAX_BEAMS}",
                    l.beams()
                ),
            );
        }
        c.require(
            "laser.max_range",
            l.max_range > 0.0 && l.max_range * 1000.0 < f64::from(u16::MAX),
            "must be in (0, 65.5) m (ranges travel as u16 millimetres)",
        );
        c.non_negative("laser.noise_std", l.noise_std);
        c.require(
            "laser.dropout",
            (0.0..1.0).contains(&l.dropout),
            "must be in [0, 1)",
        );

        let w = &self.reward;
        c.require(
            "reward.person_collision",
            w.person_collision < 0.0,
            "must be negative (a collision is a penalty)",
        );
        c.require(
            "reward.wall_collision",
            w.wall_collision < 0.0,
            "must be negative (a collision is a penalty)",
        );
        c.non_negative("reward.discomfort_distance", w.discomfort_distance);
        c.non_negative("reward.discomfort_weight", w.discomfort_weight);

        let b = &self.baseline;
        c.positive("baseline.tau", b.tau);
        c.non_negative("baseline.person_strength", b.person_strength);
        c.positive("baseline.person_range", b.person_range);
        c.non_negative("baseline.wall_strength", b.wall_strength);
        c.positive("baseline.wall_range", b.wall_range);

        let n = &self.network;
        c.require(
            "network.conv_kernels",
            n.conv_kernels.len() == n.conv_channels.len(),
            "must have one entry per conv_channels entry",
        );
        c.require(
            "network.conv_strides",
            n.conv_strides.len() == n.conv_channels.len(),
            "must have one entry per conv_channels entry",
        );
        let mut length = l.beams();
        for (i, (&k, &s)) in n.conv_kernels.iter().zip(&n.conv_strides).enumerate() {
            c.require(
                &format!("network.conv_kernels[{i}]"),
                k >= 1,
                "must be at least 1",
            );
            c.require(
                &format!("network.conv_strides[{i}]"),
                s >= 1,
                "must be at least 1",
            );
            if k > length || s == 0 {
                c.require(
                    &format!("network.conv_kernels[{i}]"),
                    false,
                    &format!("is longer than its input ({length} positions)"),
                );
                break;
            }
            length = (length - k) / s + 1;
        }
        for (i, &h) in n.hidden.iter().enumerate() {
            c.require(
                &format!("network.hidden[{i}]"),
                h >= 1,
                "must be at least 1",
            );
        }
        for (i, &ch) in n.conv_channels.iter().enumerate() {
            c.require(
                &format!("network.conv_channels[{i}]"),
                ch >= 1,
                "must be at least 1",
            );
        }

        let d = &self.dqn;
        c.require(
            "dqn.gamma",
            (0.0..=1.0).contains(&d.gamma),
            "must be in [0, 1]",
        );
        c.require("dqn.n_step", d.n_step >= 1, "must be at least 1");
        c.positive("dqn.learning_rate", d.learning_rate);
        c.require("dqn.batch_size", d.batch_size >= 1, "must be at least 1");
        c.positive("dqn.huber_delta", d.huber_delta);
        c.non_negative("dqn.grad_clip_norm", d.grad_clip_norm);
        c.require(
            "dqn.target_update_interval",
            d.target_update_interval >= 1,
            "must be at least 1",
        );
        let x = &self.exploration;
        c.require(
            "exploration.base",
            (0.0..=1.0).contains(&x.base),
            "must be in [0, 1]",
        );
        c.non_negative("exploration.alpha", x.alpha);
        c.require(
            "exploration.linear_start",
            (0.0..=1.0).contains(&x.linear_start),
            "must be in [0, 1]",
        );
        c.require(
            "exploration.linear_end",
            (0.0..=1.0).contains(&x.linear_end),
            "must be in [0, 1]",
        );
        let g = &self.ddpg;
        c.require(
            "ddpg.gamma",
            (0.0..=1.0).contains(&g.gamma),
            "must be in [0, 1]",
        );
        c.require("ddpg.n_step", g.n_step >= 1, "must be at least 1");
        c.positive("ddpg.actor_learning_rate", g.actor_learning_rate);
        c.positive("ddpg.critic_learning_rate", g.critic_learning_rate);
        c.require("ddpg.batch_size", g.batch_size >= 1, "must be at least 1");
        c.require("ddpg.tau", g.tau > 0.0 && g.tau <= 1.0, "must be in (0, 1]");
        c.non_negative("ddpg.grad_clip_norm", g.grad_clip_norm);
        c.non_negative("ddpg.output_init", g.output_init);
        c.non_negative("ddpg.noise_sigma", g.noise_sigma);
        c.non_negative("ddpg.noise_sigma_min", g.noise_sigma_min);
        c.non_negative("ddpg.ou_theta", g.ou_theta);
        let t = &self.td3;
        c.non_negative("td3.policy_noise", t.policy_noise);
        c.non_negative("td3.noise_clip", t.noise_clip);
        c.require(
            "td3.policy_delay",
            t.policy_delay >= 1,
            "must be at least 1",
        );

        let act = &self.actor;
        c.require("actor.envs", act.envs >= 1, "must be at least 1");
        c.require(
            "actor.weights_poll_steps",
            act.weights_poll_steps >= 1,
            "must be at least 1",
        );

        let rp = &self.replay;
        c.require("replay.capacity", rp.capacity >= 1, "must be at least 1");
        c.require(
            "replay.capacity",
            rp.capacity < u32::MAX as usize,
            "must be below 2^32",
        );
        c.non_negative("replay.alpha", rp.alpha);
        c.non_negative("replay.beta_start", rp.beta_start);
        c.non_negative("replay.beta_end", rp.beta_end);
        c.positive("replay.priority_epsilon", rp.priority_epsilon);
        c.require(
            "replay.min_size",
            rp.min_size >= 1 && rp.min_size <= rp.capacity,
            "must be in [1, replay.capacity]",
        );
        c.non_negative("replay.samples_per_insert", rp.samples_per_insert);
        c.non_negative("replay.error_buffer", rp.error_buffer);
        c.non_negative("replay.snapshot_interval", rp.snapshot_interval);
        if let Some((key, problem)) = rp.limiter_problem(TRANSITIONS_PER_BATCH, self.batch_size()) {
            c.require(key, false, &problem);
        }

        let ln = &self.learner;
        c.require(
            "learner.publish_interval",
            ln.publish_interval >= 1,
            "must be at least 1",
        );
        c.positive("learner.report_interval", ln.report_interval);
        c.require(
            "learner.checkpoint_interval",
            ln.checkpoint_interval >= 1,
            "must be at least 1",
        );
        c.require(
            "learner.checkpoint_seconds",
            ln.checkpoint_seconds >= 0.0 && ln.checkpoint_seconds.is_finite(),
            "must be zero (off) or a number of seconds",
        );
        c.require(
            "learner.keep_checkpoints",
            ln.keep_checkpoints >= 1,
            "must be at least 1",
        );
        c.require("learner.prefetch", ln.prefetch >= 1, "must be at least 1");
        c.positive("learner.plot_interval", ln.plot_interval);

        for (i, stage) in self.curriculum.stages.iter().enumerate() {
            c.require(
                &format!("curriculum.stages[{i}].success"),
                (0.0..=1.1).contains(&stage.success),
                "must be a rate in [0, 1] (or above 1: never advance)",
            );
        }

        let sv = &self.services;
        c.require(
            "services.transitions_buffer",
            sv.transitions_buffer >= 1,
            "must be at least 1",
        );
        c.require(
            "services.max_actors",
            sv.max_actors >= 1,
            "must be at least 1",
        );
        c.positive("services.send_timeout", sv.send_timeout);

        let lk = &self.lockstep;
        if lk.enabled {
            c.require(
                "lockstep.steps_per_round",
                lk.steps_per_round >= 1,
                "must be at least 1",
            );
        }
        c.require(
            "episode.max_time",
            e.max_time >= e.step_time,
            "must be at least one step",
        );
        c.finish()
    }
}

/// Collects the first failed check of [`Config::validate`].
#[derive(Default)]
struct Checker {
    first: Option<(String, String)>,
}

impl Checker {
    fn require(&mut self, key: &str, ok: bool, message: &str) {
        if !ok && self.first.is_none() {
            self.first = Some((key.to_string(), message.to_string()));
        }
    }

    fn positive(&mut self, key: &str, value: f64) {
        self.require(
            key,
            value > 0.0 && value.is_finite(),
            &format!("must be a positive number (got {value})"),
        );
    }

    fn non_negative(&mut self, key: &str, value: f64) {
        self.require(
            key,
            value >= 0.0 && value.is_finite(),
            &format!("must be zero or positive (got {value})"),
        );
    }

    fn finish(self) -> Result<(), (String, String)> {
        self.first.map_or(Ok(()), Err)
    }
}

fn parse_table(text: &str, origin: &str) -> Result<toml::Table, ConfigError> {
    text.parse::<toml::Table>()
        .map_err(|e| ConfigError::Syntax {
            origin: origin.to_string(),
            message: e.to_string(),
        })
}

/// Whether `layer` sets the dotted `key` (`dqn.gamma`).
fn sets_key(layer: &toml::Table, key: &str) -> bool {
    let mut table = layer;
    let mut parts = key.split('.').peekable();
    while let Some(part) = parts.next() {
        match table.get(part) {
            None => return false,
            Some(toml::Value::Table(inner)) if parts.peek().is_some() => table = inner,
            Some(_) => return parts.peek().is_none(),
        }
    }
    false
}

/// Turns `a.b.c=value` into the table `{a = {b = {c = value}}}`. A value that is not TOML but a
/// bare word (`exploration.schedule=linear`) is taken as that string.
fn parse_override(item: &str) -> Result<toml::Table, ConfigError> {
    let origin = format!("--set {item}");
    let Some((key, value)) = item.split_once('=') else {
        return Err(ConfigError::Syntax {
            origin,
            message: "expected key=value".to_string(),
        });
    };
    let value = value.trim();
    let bare_word = !value.is_empty()
        && value
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | '/'));
    let value = match parse_table(&format!("v = {value}"), &origin) {
        Ok(mut table) => table.remove("v").ok_or_else(|| ConfigError::Syntax {
            origin: origin.clone(),
            message: "missing value".to_string(),
        })?,
        Err(_) if bare_word => toml::Value::String(value.to_string()),
        Err(e) => return Err(e),
    };
    let mut path: Vec<&str> = key.trim().split('.').collect();
    let Some(last) = path.pop() else {
        unreachable!("split always yields at least one piece")
    };
    let mut table = toml::Table::new();
    table.insert(last.to_string(), value);
    while let Some(part) = path.pop() {
        let mut outer = toml::Table::new();
        outer.insert(part.to_string(), toml::Value::Table(table));
        table = outer;
    }
    Ok(table)
}

/// Refuses keys of `layer` that the defaults do not have, and values whose TOML type differs
/// from the default's (an integer where a float is expected is fine).
fn check_keys(
    layer: &toml::Table,
    defaults: &toml::Table,
    prefix: &str,
    origin: &str,
) -> Result<(), ConfigError> {
    for (key, value) in layer {
        let dotted = if prefix.is_empty() {
            key.clone()
        } else {
            format!("{prefix}.{key}")
        };
        let Some(default) = defaults.get(key) else {
            let mut known: Vec<&str> = defaults.keys().map(String::as_str).collect();
            known.sort_unstable();
            return Err(ConfigError::Key {
                origin: origin.to_string(),
                key: dotted,
                message: format!("unknown key; expected one of: {}", known.join(", ")),
            });
        };
        match (default, value) {
            (toml::Value::Table(d), toml::Value::Table(v)) => check_keys(v, d, &dotted, origin)?,
            (toml::Value::Float(_), toml::Value::Integer(_)) => {}
            (d, v) if d.type_str() == v.type_str() => {}
            (d, v) => {
                return Err(ConfigError::Key {
                    origin: origin.to_string(),
                    key: dotted,
                    message: format!("expected {}, found {} `{v}`", d.type_str(), v.type_str()),
                });
            }
        }
    }
    Ok(())
}

/// Lays `layer` over `base`: tables merge key by key, everything else is replaced.
fn merge(base: &mut toml::Table, layer: toml::Table) {
    for (key, value) in layer {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(v)) => merge(b, v),
            (_, v) => {
                base.insert(key, v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_default_parses_and_validates() {
        let config = Config::default();
        assert_eq!(config.laser.beams(), 360);
        assert_eq!(config.discrete_actions(), 17);
        // The serialized form reads back to the same configuration.
        assert_eq!(
            Config::from_toml(&config.to_toml(), "roundtrip").unwrap(),
            config
        );
    }

    #[test]
    fn every_shipped_config_loads_and_validates() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/configs");
        let mut seen = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            let config = Config::load(Some(&path), &[])
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            config
                .validate()
                .unwrap_or_else(|(k, m)| panic!("{}: `{k}` {m}", path.display()));
            seen += 1;
        }
        assert!(seen >= 2, "default.toml and ddpg.toml at least");
    }

    #[test]
    fn a_partial_file_changes_only_its_keys() {
        let config = Config::from_toml("[laser]\nmax_range = 5\n", "user.toml").unwrap();
        assert_eq!(config.laser.max_range, 5.0);
        assert_eq!(config.laser.fov_deg, Config::default().laser.fov_deg);
    }

    #[test]
    fn an_unknown_key_is_refused_with_its_name_and_file() {
        let err = Config::from_toml("[laser]\nbeems = 360\n", "user.toml").unwrap_err();
        let text = err.to_string();
        assert!(text.contains("user.toml"), "{text}");
        assert!(text.contains("laser.beems"), "{text}");
        assert!(text.contains("max_range"), "lists the known keys: {text}");
    }

    #[test]
    fn an_unknown_section_is_refused() {
        let err = Config::from_toml("[lazer]\nfov_deg = 360\n", "user.toml").unwrap_err();
        assert!(err.to_string().contains("`lazer`"), "{err}");
    }

    #[test]
    fn a_wrong_type_is_refused_with_its_name_and_the_expected_type() {
        let err = Config::from_toml("[laser]\nmax_range = \"far\"\n", "user.toml").unwrap_err();
        let text = err.to_string();
        assert!(text.contains("laser.max_range"), "{text}");
        assert!(text.contains("expected float"), "{text}");
    }

    #[test]
    fn a_bad_enum_value_names_the_key() {
        let err = Config::from_toml("[learner]\nbackend = \"cuda\"\n", "user.toml").unwrap_err();
        let text = err.to_string();
        assert!(text.contains("learner.backend"), "{text}");
        assert!(text.contains("flex"), "{text}");
    }

    #[test]
    fn a_wrong_type_inside_an_array_of_tables_names_the_element() {
        let err = Config::from_toml(
            "[curriculum]\nstages = [{ pedestrians = \"five\", success = 0.9 }]\n",
            "user.toml",
        )
        .unwrap_err();
        assert!(
            err.to_string().contains("curriculum.stages[0].pedestrians"),
            "{err}"
        );
    }

    #[test]
    fn impossible_scenarios_are_refused_naming_the_field() {
        let cases = [
            (
                "[scenario]\npedestrians = 200\n[scenario.hallway]\nlength = 5.0\nwidth = 2.0\ngoal_distance_min = 1.0\ngoal_distance_max = 2.0\nlateral_offset_max = 0.2\nstart_margin = 1.0\n",
                "scenario.pedestrians",
            ),
            (
                "[scenario.hallway]\nwidth = -4.0\n",
                "scenario.hallway.width",
            ),
            ("[laser]\nfov_deg = 400.0\n", "laser.fov_deg"),
            ("[pedestrians]\nfov_deg = 361.0\n", "pedestrians.fov_deg"),
            ("[laser]\nresolution_deg = 0.5\n", "laser.resolution_deg"),
        ];
        for (text, key) in cases {
            let err = Config::from_toml(text, "user.toml").unwrap_err();
            assert!(
                matches!(&err, ConfigError::Invalid { key: k, .. } if k == key),
                "{text:?} gave {err}"
            );
            assert!(err.to_string().contains(key), "{err}");
        }
    }

    #[test]
    fn a_deadlocking_rate_limiter_is_refused() {
        let err = Config::from_toml(
            "[replay]\nsamples_per_insert = 4.0\nerror_buffer = 90.0\n",
            "user.toml",
        )
        .unwrap_err();
        assert!(err.to_string().contains("replay.error_buffer"), "{err}");
        assert!(err.to_string().contains("deadlock"), "{err}");
    }

    #[test]
    fn overrides_are_laid_over_the_file() {
        let config =
            Config::load(None, &["replay.capacity=5000".into(), "run.seed=9".into()]).unwrap();
        assert_eq!(config.replay.capacity, 5000);
        assert_eq!(config.run.seed, 9);
        let err = Config::load(None, &["replay.capacty=5".into()]).unwrap_err();
        assert!(err.to_string().contains("replay.capacty"), "{err}");
    }

    #[test]
    fn a_bare_word_override_is_a_string_and_a_bad_value_names_its_layer() {
        let config = Config::load(None, &["exploration.schedule=linear".into()]).unwrap();
        assert_eq!(config.exploration.schedule, EpsilonSchedule::Linear);
        let config = Config::load(None, &["run.algorithm=td3".into()]).unwrap();
        assert_eq!(config.run.algorithm, Algorithm::Td3);
        // Lists and quoted strings are still TOML.
        let config = Config::load(None, &["network.hidden=[64, 32]".into()]).unwrap();
        assert_eq!(config.network.hidden, vec![64, 32]);
        // A bad value is reported against the --set that gave it, not against default.toml.
        let err = Config::load(None, &["dqn.gamma=1.5".into()]).unwrap_err();
        assert!(err.to_string().starts_with("--set dqn.gamma=1.5:"), "{err}");
        assert!(err.to_string().contains("dqn.gamma"), "{err}");
        // ... and against the file that gave it.
        let dir = std::env::temp_dir().join(format!("throng-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("bad.toml");
        std::fs::write(&file, "[dqn]\ngamma = 2.0\n").unwrap();
        let err = Config::load(Some(&file), &["run.seed=3".into()]).unwrap_err();
        assert!(
            err.to_string().starts_with(&file.display().to_string()),
            "{err}"
        );
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_missing_file_is_named() {
        let err = Config::load(Some(Path::new("/nonexistent/throng.toml")), &[]).unwrap_err();
        assert!(
            err.to_string().contains("/nonexistent/throng.toml"),
            "{err}"
        );
    }
}
