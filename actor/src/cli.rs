//! `actor`'s command line, in the library beside the other binaries' (the binary runs each
//! command).

use std::path::{Path, PathBuf};

use anyhow::Result;
use clap::{Parser, Subcommand};
use throng_shared::Config;
use throng_shared::config::{ConfigArgs, ConfigFiles, Protocol, ScenarioKind};

/// `actor`'s arguments.
#[derive(Parser)]
#[command(
    name = "actor",
    version,
    about = "throng's actor: simulate the crowd, act, explore, evaluate"
)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The configuration of a tool (`--config`, `--set`) for a policy.
pub trait PolicyConfig {
    /// The configuration to run `policy` in.
    fn load_for(&self, policy: &str) -> Result<Config>;
}

impl PolicyConfig for ConfigFiles {
    /// The configuration to run `policy` in: without `--config`, a learned policy's own
    /// training configuration (its scenario, robot and laser: a shipped model needs nothing
    /// handed in), with the `--set` overrides on top; otherwise as [`ConfigFiles::load`].
    fn load_for(&self, policy: &str) -> Result<Config> {
        let file = match (&self.config, policy) {
            (Some(_), _) | (None, "sfm" | "orca" | "random") => None,
            (None, path) => crate::policy::find_policy_file(Path::new(path)),
        };
        let Some(file) = file else {
            return Ok(self.load()?);
        };
        let trained = throng_networks::weights::PolicyFile::read(&file)?.config;
        Ok(Config::from_toml_with(
            &trained.to_toml(),
            &file.display().to_string(),
            &self.overrides,
        )?)
    }
}

/// Scenario options of eval, render and bench-sim.
#[derive(clap::Args, Clone)]
pub struct ScenarioArgs {
    /// A named protocol laid over the configuration before --scenario and --pedestrians:
    /// `crowdnav` = CrowdNav's test (circle crossing, radius 4 m, 5 ORCA humans who do not see
    /// the robot, 25 s limit); `crowdnav-plus` = CrowdNav++'s (open 12 x 12 m arena, 20 ORCA
    /// humans who do not see the robot and are replaced when they arrive, 49 s limit);
    /// `square-crossing` = CrowdNav's square crossing with 10 such humans; `hallway` = the
    /// thesis's hallway (10 social-force people who see the robot, 60 s). All but the hallway
    /// pin the robot's speed limit to 1.0 m/s; eval runs 500 test cases (the hallway 200)
    /// unless --episodes says otherwise.
    #[arg(long, value_enum)]
    pub protocol: Option<Protocol>,
    /// The scenario (default: the configuration's).
    #[arg(long, value_enum)]
    pub scenario: Option<ScenarioKind>,
    /// Pedestrians per episode (default: the configuration's).
    #[arg(long)]
    pub pedestrians: Option<usize>,
}

impl ScenarioArgs {
    /// `config` with the protocol, then the scenario and crowd size, laid over it; validated.
    pub fn apply(&self, config: &Config) -> Result<Config> {
        let mut config = match self.protocol {
            Some(protocol) => protocol.apply(config),
            None => config.clone(),
        };
        if let Some(name) = self.scenario {
            config.scenario.name = name;
            // CrowdNav's crossings have 5 people unless asked otherwise.
            let crossing = matches!(
                config.scenario.name,
                ScenarioKind::CircleCrossing | ScenarioKind::SquareCrossing
            );
            if crossing && self.pedestrians.is_none() && self.protocol.is_none() {
                config.scenario.pedestrians = 5;
            }
        }
        if let Some(n) = self.pedestrians {
            config.scenario.pedestrians = n;
        }
        config.validate()?;
        Ok(config)
    }
}

/// What `actor` does.
#[derive(Subcommand)]
pub enum Command {
    /// Run as actor ACTOR_ID of a training run until SIGINT/SIGTERM.
    Run(RunArgs),
    /// Evaluate a policy on seeded episodes and print one table.
    Eval(EvalArgs),
    /// Draw one episode top-down: a PNG, or an animated GIF.
    Render(RenderArgs),
    /// Write the tables made from the shipped models' cards (model.toml), policy files and
    /// evaluation records: models/README.md's table and cards, and RESULTS.md's first two
    /// tables (every model and baseline record in every protocol; each model's recipe over the
    /// training seeds its card's `seeds` lists). Without --write, print them.
    Models(ModelsArgs),
    /// Measure env steps/s and laser scans/s on one core.
    BenchSim(BenchSimArgs),
    /// Grid-search the Social Force baseline's person strength A and range B.
    TuneSfm(TuneSfmArgs),
    /// Run the greedy evaluator of a training run until SIGINT/SIGTERM.
    Evaluate(EvaluateArgs),
}

/// `actor run`'s arguments (see [`Command::Run`]).
#[derive(clap::Args)]
pub struct RunArgs {
    /// The configuration: --config FILE and --set KEY=VALUE.
    #[command(flatten)]
    pub config: ConfigArgs,
    /// The run's id (its namespace for services and its directory under runs/).
    #[arg(long)]
    pub run_id: String,
    /// This actor's index, 0-based.
    #[arg(long)]
    pub actor_id: u32,
    /// Number of actors in the run.
    #[arg(long)]
    pub actors: u32,
    /// Tells restarts apart (default: from the clock and pid).
    #[arg(long)]
    pub incarnation: Option<u64>,
    /// The iceoryx2 domain of this host, for an actor on a host of actors only (`supervisor
    /// actors --domain`); default: the learner host's.
    #[arg(long)]
    pub domain: Option<String>,
}

/// `actor eval`'s arguments (see [`Command::Eval`]).
#[derive(clap::Args)]
pub struct EvalArgs {
    /// The configuration: --config FILE and --set KEY=VALUE.
    #[command(flatten)]
    pub config: ConfigFiles,
    /// The protocol, scenario and crowd.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// sfm (the Social Force baseline), orca (the ORCA baseline), random, or a path: a
    /// .weights file, a checkpoint directory, or a run directory (its newest complete
    /// checkpoint).
    #[arg(long)]
    pub policy: String,
    /// Episodes to run (default 200, or the protocol's).
    #[arg(long)]
    pub episodes: Option<usize>,
    /// Evaluation seed (keep it apart from training seeds).
    #[arg(long, default_value_t = 1000)]
    pub seed: u64,
    /// Threads (default: every core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Also write the evaluation record to FILE: the policy's checksum, the protocol, the
    /// seed, the summary, one line per episode and the resolved configuration (text).
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
}

/// `actor render`'s arguments (see [`Command::Render`]).
#[derive(clap::Args)]
pub struct RenderArgs {
    /// The configuration: --config FILE and --set KEY=VALUE.
    #[command(flatten)]
    pub config: ConfigFiles,
    /// The protocol, scenario and crowd.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// sfm, orca, random, or a policy path (as for eval).
    #[arg(long)]
    pub policy: String,
    /// The episode's seed.
    #[arg(long, default_value_t = 1000)]
    pub seed: u64,
    /// FILE.png or FILE.gif.
    #[arg(long)]
    pub out: PathBuf,
    /// GIF: steps per frame.
    #[arg(long, default_value_t = 3)]
    pub frame_steps: usize,
}

/// `actor models`'s arguments (see [`Command::Models`]).
#[derive(clap::Args)]
pub struct ModelsArgs {
    /// The folder of shipped models.
    #[arg(long, default_value = "models")]
    pub dir: PathBuf,
    /// The baselines' records.
    #[arg(long, default_value = "docs/results/records")]
    pub baselines: PathBuf,
    /// The results page whose first two tables are written.
    #[arg(long, default_value = "RESULTS.md")]
    pub results: PathBuf,
    /// Replace the generated parts of DIR/README.md and RESULTS instead of printing them.
    #[arg(long)]
    pub write: bool,
}

/// `actor bench-sim`'s arguments (see [`Command::BenchSim`]).
#[derive(clap::Args)]
pub struct BenchSimArgs {
    /// The configuration: --config FILE and --set KEY=VALUE.
    #[command(flatten)]
    pub config: ConfigFiles,
    /// The protocol, scenario and crowd.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Env steps to time.
    #[arg(long, default_value_t = 200_000)]
    pub steps: u64,
    /// Laser scans to time.
    #[arg(long, default_value_t = 200_000)]
    pub scans: u64,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// `actor tune-sfm`'s arguments (see [`Command::TuneSfm`]).
#[derive(clap::Args)]
pub struct TuneSfmArgs {
    /// The configuration: --config FILE and --set KEY=VALUE.
    #[command(flatten)]
    pub config: ConfigFiles,
    /// The protocol, scenario and crowd.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Strengths A to try.
    #[arg(long, value_delimiter = ',', default_value = "2.1,5,10,20")]
    pub strengths: Vec<f64>,
    /// Ranges B (m) to try.
    #[arg(long, value_delimiter = ',', default_value = "0.3,0.6,1.0,1.5")]
    pub ranges: Vec<f64>,
    /// Crowd sizes to tune over.
    #[arg(long, value_delimiter = ',', default_value = "5,10")]
    pub crowds: Vec<usize>,
    /// Episodes per grid point and crowd size.
    #[arg(long, default_value_t = 100)]
    pub episodes: usize,
    /// Tuning seed: keep it apart from the evaluation seeds (eval's default is 1000).
    #[arg(long, default_value_t = 500)]
    pub seed: u64,
}

/// `actor evaluate`'s arguments (see [`Command::Evaluate`]).
#[derive(clap::Args)]
pub struct EvaluateArgs {
    /// The configuration: --config FILE and --set KEY=VALUE.
    #[command(flatten)]
    pub config: ConfigFiles,
    /// The run's id.
    #[arg(long)]
    pub run_id: String,
}
