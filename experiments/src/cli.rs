//! The experiments' command line.

use std::path::PathBuf;

use clap::{Parser, Subcommand};
use throng_shared::config::ConfigArgs;

/// `experiments`' arguments.
#[derive(Parser)]
#[command(
    name = "experiments",
    version,
    about = "Experiments made of whole throng runs: RESULTS.md's table, scaling, the link's bench"
)]
pub struct Cli {
    #[command(subcommand)]
    /// What to do.
    pub command: Command,
}

/// What `experiments` does.
#[derive(Subcommand)]
pub enum Command {
    /// Run the scaling experiment: one timed run per actor count, then a CSV and a PNG.
    Scaling(ScalingArgs),
    /// Reproduce RESULTS.md's table: train each recipe on each seed (runs
    /// results-<recipe>-s<seed>, skipped when already trained), evaluate them and the Social
    /// Force and ORCA robots in the hallway (people who see the robot, and who do not) and in
    /// the CrowdNav protocol, and rewrite the table and figures between RESULTS.md's markers.
    Results(ResultsArgs),
    /// Measure the bridge between hosts on this machine: transitions/s and weight delivery
    /// through two bridge processes over 127.0.0.1, against local shared memory, alternating.
    BenchLink(BenchLinkArgs),
    /// Plot a scaling experiment's CSV again.
    ScalingPlot(ScalingPlotArgs),
}

/// `experiments scaling`'s arguments (see [`Command::Scaling`]).
#[derive(clap::Args)]
pub struct ScalingArgs {
    /// Actor counts to try.
    #[arg(long, value_delimiter = ',', default_value = "1,2,4,8")]
    pub actors: Vec<u32>,
    /// Seconds per run.
    #[arg(long, default_value_t = 60.0)]
    pub duration: f64,
    /// The configuration: --config FILE and --set KEY=VALUE.
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Where scaling.csv and scaling.png go (default: <runs_dir>/scaling-<time>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Where the actor, learner and replay-server binaries are (default: beside this one).
    #[arg(long)]
    pub bin_dir: Option<PathBuf>,
    /// Actors on another host added to every run (numbered after this host's), joined
    /// through the bridge at --listen.
    #[arg(long, default_value_t = 0)]
    pub remote_actors: u32,
    /// The endpoint the bridge listens at (tls/, with keys made for each run in
    /// <out>/keys/; tcp/ with --insecure).
    #[arg(long, default_value = "tls/127.0.0.1:7447")]
    pub listen: String,
    /// Plain TCP between the hosts, with no authentication.
    #[arg(long)]
    pub insecure: bool,
    /// The endpoint the actor host connects to (default: --listen).
    #[arg(long)]
    pub connect: Option<String>,
    /// How to run `supervisor` on the actor host, e.g. "ssh host2
    /// /opt/throng/target/release/supervisor" (default: this machine's, in an iceoryx2
    /// domain of its own, as a second host would be).
    #[arg(long)]
    pub remote_command: Option<String>,
}

/// `experiments results`'s arguments (see [`Command::Results`]).
#[derive(clap::Args)]
pub struct ResultsArgs {
    /// Recipes to train: each the name of a configuration <name>.toml in --recipe-dir
    /// (td3, ddpg, dqn-crowdnav, td3-crowdnav), laid over the embedded defaults, or an
    /// algorithm trained on the defaults (dqn).
    #[arg(long, value_delimiter = ',', default_value = "dqn,td3")]
    pub recipes: Vec<String>,
    /// Training seeds.
    #[arg(long, value_delimiter = ',', default_value = "1,2,3")]
    pub seeds: Vec<u64>,
    /// Seconds of training per run.
    #[arg(long, default_value_t = 1800.0)]
    pub duration: f64,
    /// Actor processes per run.
    #[arg(long, default_value_t = 2)]
    pub actors: u32,
    /// Episodes per hallway evaluation (the CrowdNav protocol runs its 500).
    #[arg(long, default_value_t = 200)]
    pub episodes: usize,
    /// Evaluation seed: the test cases.
    #[arg(long, default_value_t = 1000)]
    pub eval_seed: u64,
    /// Where the recipes' <name>.toml are.
    #[arg(long, default_value = "deploy/configs")]
    pub recipe_dir: PathBuf,
    /// Override one key of every recipe (repeatable): `--set learner.batch_parts=2`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
    /// The file whose generated block is rewritten.
    #[arg(long, default_value = "RESULTS.md")]
    pub out: PathBuf,
    /// Where the learning-curve figures go.
    #[arg(long, default_value = "docs/results")]
    pub figures: PathBuf,
    /// Where the actor, learner and replay-server binaries are (default: beside this one).
    #[arg(long)]
    pub bin_dir: Option<PathBuf>,
}

/// `experiments bench-link`'s arguments (see [`Command::BenchLink`]).
#[derive(clap::Args)]
pub struct BenchLinkArgs {
    /// Seconds per path and figure.
    #[arg(long, default_value_t = 5.0)]
    pub seconds: f64,
    /// Rounds (each measures both paths).
    #[arg(long, default_value_t = 2)]
    pub rounds: u32,
    /// Parameters per weights publication (default: the default DQN's 365,490).
    #[arg(long, default_value_t = 365_490)]
    pub values: usize,
    /// Print the figures as JSON (one object per round).
    #[arg(long)]
    pub json: bool,
    /// Plain TCP between the bridges (default: mutual TLS and sealed weights, as a run's).
    #[arg(long)]
    pub insecure: bool,
}

/// `experiments scaling-plot`'s arguments (see [`Command::ScalingPlot`]).
#[derive(clap::Args)]
pub struct ScalingPlotArgs {
    /// The CSV.
    pub csv: PathBuf,
    /// The PNG to write.
    pub png: PathBuf,
}
