//! The supervisor's command line, in the library so that tests check every command line the
//! project ships (deploy/k8s/) with this parser.

use std::path::PathBuf;

use clap::{Parser, Subcommand};
use throng_shared::config::ConfigArgs;

/// `supervisor`'s arguments.
#[derive(Parser)]
#[command(
    name = "supervisor",
    version,
    about = "Runs a throng training run: replay server, learner and actors"
)]
pub struct Cli {
    #[command(subcommand)]
    /// What to do.
    pub command: Command,
}

/// What `supervisor` does. The fields are documented by their help text; a flattened field
/// (the configuration, the link) by its own type.
#[derive(Subcommand)]
#[allow(missing_docs)]
pub enum Command {
    /// Start a run and watch it until Ctrl-C, the duration, or its end.
    Run {
        /// Number of actor processes.
        #[arg(long, default_value_t = 2)]
        actors: u32,
        #[command(flatten)]
        config: ConfigArgs,
        /// Stop after this many seconds (default: run until Ctrl-C).
        #[arg(long)]
        duration: Option<f64>,
        /// The run's id (default: algorithm_scenario_seed_time).
        #[arg(long)]
        run_id: Option<String>,
        /// Reproducible lockstep rounds (see [lockstep] in the configuration).
        #[arg(long)]
        lockstep: bool,
        /// Where the actor, learner and replay-server binaries are (default: beside this one).
        #[arg(long)]
        bin_dir: Option<PathBuf>,
        /// Actors on other hosts (each host runs `supervisor actors`); they are numbered after
        /// this host's, from --actors on. Needs --listen. With --keys, the keys' actor hosts.
        #[arg(long)]
        remote_actors: Option<u32>,
        /// The endpoint at which the hosts of remote actors connect: tls/0.0.0.0:7447 with
        /// --keys, or tcp/0.0.0.0:7447 with --insecure.
        #[arg(long)]
        listen: Option<String>,
        #[command(flatten)]
        link: LinkArgs,
    },
    /// On a host that runs only actors: join a run on the learner's host (started with
    /// `supervisor run --listen ENDPOINT --keys DIR`) through the bridge, run this host's
    /// actors, restart them when they crash, and stop on Ctrl-C, at the duration, or when the
    /// learner's host has been silent for `[services] link_silence` seconds. Give it the same
    /// configuration and seed as the learner's host. With --keys, the run id and the actor ids
    /// come from the keys.
    Actors {
        /// The run's id on the learner's host (default: the keys').
        #[arg(long)]
        run_id: Option<String>,
        #[command(flatten)]
        config: ConfigArgs,
        /// The learner host's endpoint (its --listen), e.g. tls/10.0.0.1:7447; the address
        /// must be one the learner host's certificate names (`supervisor keys
        /// --learner-names`).
        #[arg(long)]
        connect: String,
        #[command(flatten)]
        link: LinkArgs,
        /// Actor processes on this host (default: the keys', or 1).
        #[arg(long)]
        actors: Option<u32>,
        /// The id of this host's first actor: the learner's host has 0..its --actors, and no two
        /// hosts may share an id (default: the keys').
        #[arg(long)]
        first_actor: Option<u32>,
        /// The run's actors on every host (the exploration ladder spans them all; default: the
        /// keys', or --first-actor + --actors).
        #[arg(long)]
        all_actors: Option<u32>,
        /// This host's iceoryx2 domain: its own shared-memory files and records, so that two
        /// hosts' worth of processes can share one machine (as the tests do).
        #[arg(long, default_value = "actors")]
        domain: String,
        /// Stop after this many seconds (default: run until Ctrl-C or the learner host ends).
        #[arg(long)]
        duration: Option<f64>,
        /// Where the actor binary is (default: beside this one).
        #[arg(long)]
        bin_dir: Option<PathBuf>,
    },
    /// The bridge process a supervisor starts for a run with remote actors (not run by hand).
    #[command(hide = true)]
    Link {
        /// The run.
        #[arg(long)]
        run_id: String,
        #[command(flatten)]
        config: ConfigArgs,
        /// The learner's host: accept actor hosts here.
        #[arg(long, conflicts_with = "connect", required_unless_present = "connect")]
        listen: Option<String>,
        /// An actor host: connect to the learner's host here.
        #[arg(long)]
        connect: Option<String>,
        #[command(flatten)]
        link: LinkArgs,
        /// The remote actors' ids: --first-actor..--first-actor + --actors.
        #[arg(long)]
        first_actor: u32,
        /// How many.
        #[arg(long)]
        actors: u32,
        /// This host's iceoryx2 domain.
        #[arg(long)]
        domain: Option<String>,
    },
    /// Make the keys of a run whose actors run on other hosts: a certificate authority for the
    /// run, a certificate per host, and the key that signs the weights. Writes one directory per
    /// host under --out (learner/, actors-0/, …); give each host its own with --keys.
    Keys {
        /// The run the keys are for (the hosts' --run-id).
        #[arg(long)]
        run_id: String,
        /// Hosts of actors.
        #[arg(long, default_value_t = 1)]
        actor_hosts: u32,
        /// Actors on each host of actors.
        #[arg(long, default_value_t = 2)]
        actors_per_host: u32,
        /// Actors on the learner's host (its --actors): the actor hosts' ids start here.
        #[arg(long, default_value_t = 2)]
        learner_actors: u32,
        /// The DNS names and IP addresses at which actor hosts reach the learner's host (its
        /// certificate names them, and actor hosts check it).
        #[arg(long, value_delimiter = ',', default_value = "localhost,127.0.0.1")]
        learner_names: Vec<String>,
        /// Where the directories go (default: keys/<run-id>); never overwritten.
        #[arg(long)]
        out: Option<PathBuf>,
    },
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

/// Who may join the link between hosts.
#[derive(clap::Args, Debug, Clone)]
pub struct LinkArgs {
    /// This host's directory of the run's keys (made by `supervisor keys`): mutual TLS,
    /// access control and signed weights.
    #[arg(long, conflicts_with = "insecure")]
    pub keys: Option<PathBuf>,
    /// Plain TCP: anyone who reaches the port joins the run (only inside a private network or
    /// a tunnel).
    #[arg(long)]
    pub insecure: bool,
}

impl LinkArgs {
    /// The link's security.
    pub fn security(&self) -> anyhow::Result<crate::link::Security> {
        crate::link::Security::from_args(self.keys.as_deref(), self.insecure)
    }
}
