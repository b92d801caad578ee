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

/// What `experiments` does. The fields are documented by their help text; a flattened field
/// (the configuration) by its own type.
#[derive(Subcommand)]
#[allow(missing_docs)]
pub enum Command {
    /// Run the scaling experiment: one timed run per actor count, then a CSV and a PNG.
    Scaling {
        /// Actor counts to try.
        #[arg(long, value_delimiter = ',', default_value = "1,2,4,8")]
        actors: Vec<u32>,
        /// Seconds per run.
        #[arg(long, default_value_t = 60.0)]
        duration: f64,
        #[command(flatten)]
        config: ConfigArgs,
        /// Where scaling.csv and scaling.png go (default: <runs_dir>/scaling-<time>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Where the actor, learner and replay-server binaries are (default: beside this one).
        #[arg(long)]
        bin_dir: Option<PathBuf>,
        /// Actors on another host added to every run (numbered after this host's), joined
        /// through the bridge at --listen.
        #[arg(long, default_value_t = 0)]
        remote_actors: u32,
        /// The endpoint the bridge listens at (tls/, with keys made for each run in
        /// <out>/keys/; tcp/ with --insecure).
        #[arg(long, default_value = "tls/127.0.0.1:7447")]
        listen: String,
        /// Plain TCP between the hosts, with no authentication.
        #[arg(long)]
        insecure: bool,
        /// The endpoint the actor host connects to (default: --listen).
        #[arg(long)]
        connect: Option<String>,
        /// How to run `supervisor` on the actor host, e.g. "ssh host2
        /// /opt/throng/target/release/supervisor" (default: this machine's, in an iceoryx2
        /// domain of its own, as a second host would be).
        #[arg(long)]
        remote_command: Option<String>,
    },
    /// Reproduce RESULTS.md's table: train each recipe on each seed (runs
    /// results-<recipe>-s<seed>, skipped when already trained), evaluate them and the Social
    /// Force and ORCA robots in the hallway (people who see the robot, and who do not) and in
    /// the CrowdNav protocol, and rewrite the table and figures between RESULTS.md's markers.
    Results {
        /// Recipes to train: each the name of a configuration <name>.toml in --recipe-dir
        /// (td3, ddpg, dqn-crowdnav, td3-crowdnav), laid over the embedded defaults, or an
        /// algorithm trained on the defaults (dqn).
        #[arg(long, value_delimiter = ',', default_value = "dqn,td3")]
        recipes: Vec<String>,
        /// Training seeds.
        #[arg(long, value_delimiter = ',', default_value = "1,2,3")]
        seeds: Vec<u64>,
        /// Seconds of training per run.
        #[arg(long, default_value_t = 1800.0)]
        duration: f64,
        /// Actor processes per run.
        #[arg(long, default_value_t = 2)]
        actors: u32,
        /// Episodes per hallway evaluation (the CrowdNav protocol runs its 500).
        #[arg(long, default_value_t = 200)]
        episodes: usize,
        /// Evaluation seed: the test cases.
        #[arg(long, default_value_t = 1000)]
        eval_seed: u64,
        /// Where the recipes' <name>.toml are.
        #[arg(long, default_value = "deploy/configs")]
        recipe_dir: PathBuf,
        /// Override one key of every recipe (repeatable): `--set learner.batch_parts=2`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
        /// The file whose generated block is rewritten.
        #[arg(long, default_value = "RESULTS.md")]
        out: PathBuf,
        /// Where the learning-curve figures go.
        #[arg(long, default_value = "docs/results")]
        figures: PathBuf,
        /// Where the actor, learner and replay-server binaries are (default: beside this one).
        #[arg(long)]
        bin_dir: Option<PathBuf>,
    },
    /// Measure the bridge between hosts on this machine: transitions/s and weight delivery
    /// through two bridge processes over 127.0.0.1, against local shared memory, alternating.
    BenchLink {
        /// Seconds per path and figure.
        #[arg(long, default_value_t = 5.0)]
        seconds: f64,
        /// Rounds (each measures both paths).
        #[arg(long, default_value_t = 2)]
        rounds: u32,
        /// Parameters per weights publication (default: the default DQN's 365,490).
        #[arg(long, default_value_t = 365_490)]
        values: usize,
        /// Print the figures as JSON (one object per round).
        #[arg(long)]
        json: bool,
        /// Plain TCP between the bridges (default: mutual TLS and sealed weights, as a run's).
        #[arg(long)]
        insecure: bool,
    },
    /// Plot a scaling experiment's CSV again.
    ScalingPlot {
        /// The CSV.
        csv: PathBuf,
        /// The PNG to write.
        png: PathBuf,
    },
}
