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

/// What `supervisor` does.
#[derive(Subcommand)]
pub enum Command {
    /// Start a run and watch it until Ctrl-C, the duration, or its end.
    Run(RunArgs),
    /// On a host that runs only actors: join a run on the learner's host (started with
    /// `supervisor run --listen ENDPOINT --keys DIR`) through the bridge, run this host's
    /// actors, restart them when they crash, and stop on Ctrl-C, at the duration, or when the
    /// learner's host has been silent for `[services] link_silence` seconds. Give it the same
    /// configuration and seed as the learner's host. With --keys, the run id and the actor ids
    /// come from the keys.
    Actors(ActorsArgs),
    /// The bridge process a supervisor starts for a run with remote actors (not run by hand).
    #[command(hide = true)]
    Link(BridgeArgs),
    /// Make the keys of a run whose actors run on other hosts: a certificate authority for the
    /// run, a certificate per host, and the key that signs the weights. Writes one directory per
    /// host under --out (learner/, actors-0/, …); give each host its own with --keys.
    Keys(KeysArgs),
}

/// `supervisor run`'s arguments (see [`Command::Run`]).
#[derive(clap::Args)]
pub struct RunArgs {
    /// Number of actor processes.
    #[arg(long, default_value_t = 2)]
    pub actors: u32,
    /// The configuration: --config FILE and --set KEY=VALUE.
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Stop after this many seconds (default: run until Ctrl-C).
    #[arg(long)]
    pub duration: Option<f64>,
    /// The run's id (default: algorithm_scenario_seed_time).
    #[arg(long)]
    pub run_id: Option<String>,
    /// Reproducible lockstep rounds (see [lockstep] in the configuration).
    #[arg(long)]
    pub lockstep: bool,
    /// Where the actor, learner and replay-server binaries are (default: beside this one).
    #[arg(long)]
    pub bin_dir: Option<PathBuf>,
    /// Actors on other hosts (each host runs `supervisor actors`); they are numbered after
    /// this host's, from --actors on. Needs --listen. With --keys, the keys' actor hosts.
    #[arg(long)]
    pub remote_actors: Option<u32>,
    /// The endpoint at which the hosts of remote actors connect: tls/0.0.0.0:7447 with
    /// --keys, or tcp/0.0.0.0:7447 with --insecure.
    #[arg(long)]
    pub listen: Option<String>,
    /// Who may join the link: --keys DIR or --insecure.
    #[command(flatten)]
    pub link: LinkArgs,
}

/// `supervisor actors`'s arguments (see [`Command::Actors`]).
#[derive(clap::Args)]
pub struct ActorsArgs {
    /// The run's id on the learner's host (default: the keys').
    #[arg(long)]
    pub run_id: Option<String>,
    /// The configuration: --config FILE and --set KEY=VALUE.
    #[command(flatten)]
    pub config: ConfigArgs,
    /// The learner host's endpoint (its --listen), e.g. tls/10.0.0.1:7447; the address
    /// must be one the learner host's certificate names (`supervisor keys
    /// --learner-names`).
    #[arg(long)]
    pub connect: String,
    /// Who may join the link: --keys DIR or --insecure.
    #[command(flatten)]
    pub link: LinkArgs,
    /// Actor processes on this host (default: the keys', or 1).
    #[arg(long)]
    pub actors: Option<u32>,
    /// The id of this host's first actor: the learner's host has 0..its --actors, and no two
    /// hosts may share an id (default: the keys').
    #[arg(long)]
    pub first_actor: Option<u32>,
    /// The run's actors on every host (the exploration ladder spans them all; default: the
    /// keys', or --first-actor + --actors).
    #[arg(long)]
    pub all_actors: Option<u32>,
    /// This host's iceoryx2 domain: its own shared-memory files and records, so that two
    /// hosts' worth of processes can share one machine (as the tests do).
    #[arg(long, default_value = "actors")]
    pub domain: String,
    /// Stop after this many seconds (default: run until Ctrl-C or the learner host ends).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Where the actor binary is (default: beside this one).
    #[arg(long)]
    pub bin_dir: Option<PathBuf>,
}

/// `supervisor link`'s arguments (see [`Command::Link`]).
#[derive(clap::Args)]
pub struct BridgeArgs {
    /// The run.
    #[arg(long)]
    pub run_id: String,
    /// The configuration: --config FILE and --set KEY=VALUE.
    #[command(flatten)]
    pub config: ConfigArgs,
    /// The learner's host: accept actor hosts here.
    #[arg(long, conflicts_with = "connect", required_unless_present = "connect")]
    pub listen: Option<String>,
    /// An actor host: connect to the learner's host here.
    #[arg(long)]
    pub connect: Option<String>,
    /// Who may join the link: --keys DIR or --insecure.
    #[command(flatten)]
    pub link: LinkArgs,
    /// The remote actors' ids: --first-actor..--first-actor + --actors.
    #[arg(long)]
    pub first_actor: u32,
    /// How many.
    #[arg(long)]
    pub actors: u32,
    /// This host's iceoryx2 domain.
    #[arg(long)]
    pub domain: Option<String>,
}

/// `supervisor keys`'s arguments (see [`Command::Keys`]).
#[derive(clap::Args)]
pub struct KeysArgs {
    /// The run the keys are for (the hosts' --run-id).
    #[arg(long)]
    pub run_id: String,
    /// Hosts of actors.
    #[arg(long, default_value_t = 1)]
    pub actor_hosts: u32,
    /// Actors on each host of actors.
    #[arg(long, default_value_t = 2)]
    pub actors_per_host: u32,
    /// Actors on the learner's host (its --actors): the actor hosts' ids start here.
    #[arg(long, default_value_t = 2)]
    pub learner_actors: u32,
    /// The DNS names and IP addresses at which actor hosts reach the learner's host (its
    /// certificate names them, and actor hosts check it).
    #[arg(long, value_delimiter = ',', default_value = "localhost,127.0.0.1")]
    pub learner_names: Vec<String>,
    /// Where the directories go (default: keys/<run-id>); never overwritten.
    #[arg(long)]
    pub out: Option<PathBuf>,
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
    pub fn security(&self) -> anyhow::Result<throng_bridge::link::Security> {
        throng_bridge::link::Security::from_args(self.keys.as_deref(), self.insecure)
    }
}
