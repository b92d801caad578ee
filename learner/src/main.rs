//! `learner`: trains the run's agent until SIGINT/SIGTERM (or its limits).

use std::path::PathBuf;

use anyhow::Result;
use clap::{Parser, Subcommand};
use throng_learner::Learner;
use throng_shared::run::RunDir;
use throng_shared::{Config, RunNamespace};

#[derive(Parser)]
#[command(name = "learner", version, about = "throng's learner: DQN or DDPG on burn")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Train as the learner of a run.
    Run {
        /// The run's id (its namespace for services and its directory under runs/).
        #[arg(long)]
        run_id: String,
        /// Run configuration (TOML); keys it omits keep their defaults.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Override one key, e.g. `--set dqn.batch_size=32` (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
        /// Override the run seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Continue from the newest complete checkpoint of the run, if there is one.
        #[arg(long)]
        resume: bool,
    },
}

fn main() {
    throng_shared::logging::init("learner");
    if let Err(e) = run(Cli::parse()) {
        tracing::error!("{e:#}");
        eprintln!("learner: error: {e:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Run {
            run_id,
            config,
            overrides,
            seed,
            resume,
        } => {
            let mut config = Config::load(config.as_deref(), &overrides)?;
            if let Some(seed) = seed {
                config.run.seed = seed;
            }
            let _span = tracing::info_span!("learner").entered();
            let ns = RunNamespace::new(&run_id)?;
            let run_dir = RunDir::new(&config.run.runs_dir, &run_id);
            let result = Learner::new(&config, run_dir, resume)?.run(&ns);
            throng_shared::services::remove_run_files_if_last(&ns);
            result?;
            Ok(())
        }
    }
}
