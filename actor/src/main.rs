//! `actor`: runs one actor of a training run, or evaluates, renders and benchmarks policies.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use throng_actor::actor_loop::check_identity;
use throng_actor::{Actor, ActorIdentity};
use throng_shared::run::RunDir;
use throng_shared::{Config, RunNamespace};

#[derive(Parser)]
#[command(name = "actor", version, about = "throng's actor: simulate the crowd, act, explore, evaluate")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// Options every subcommand shares.
#[derive(clap::Args)]
struct ConfigArgs {
    /// Run configuration (TOML); keys it omits keep their defaults (deploy/configs/default.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Override one key, e.g. `--set replay.capacity=5000` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
}

#[derive(Subcommand)]
enum Command {
    /// Run as actor ACTOR_ID of a training run until SIGINT/SIGTERM.
    Run {
        #[command(flatten)]
        config: ConfigArgs,
        /// The run's id (its namespace for services and its directory under runs/).
        #[arg(long)]
        run_id: String,
        /// This actor's index, 0-based.
        #[arg(long)]
        actor_id: u32,
        /// Number of actors in the run.
        #[arg(long)]
        actors: u32,
        /// Override the run seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Tells restarts apart (default: from the clock and pid).
        #[arg(long)]
        incarnation: Option<u64>,
    },
}

fn main() {
    throng_shared::logging::init("actor");
    if let Err(e) = run(Cli::parse()) {
        tracing::error!("{e:#}");
        eprintln!("actor: error: {e:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Run {
            config,
            run_id,
            actor_id,
            actors,
            seed,
            incarnation,
        } => {
            let mut config = Config::load(config.config.as_deref(), &config.overrides)?;
            if let Some(seed) = seed {
                config.run.seed = seed;
            }
            let identity = ActorIdentity {
                actor_id,
                actors,
                incarnation: incarnation.unwrap_or_else(default_incarnation),
            };
            check_identity(&config, &identity)?;
            let _span = tracing::info_span!("actor", id = actor_id).entered();
            let ns = RunNamespace::new(&run_id)?;
            let run_dir = RunDir::new(&config.run.runs_dir, &run_id);
            Actor::new(&config, identity, run_dir)
                .run(&ns)
                .context("actor failed")?;
            Ok(())
        }
    }
}

fn default_incarnation() -> u64 {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    throng_shared::seed::mix64(nanos ^ u64::from(std::process::id()))
}
