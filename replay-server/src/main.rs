//! `replay-server`: the run's replay table, served over iceoryx2 until SIGINT/SIGTERM.

use anyhow::{Context, Result};
use clap::Parser;
use throng_replay::ReplayServer;
use throng_shared::config::ConfigArgs;
use throng_shared::run::RunDir;
use throng_shared::{RunNamespace, Stop};

#[derive(Parser)]
#[command(
    name = "replay-server",
    version,
    about = "throng's prioritized replay server"
)]
struct Cli {
    /// The run's id (its namespace for services and its directory under runs/).
    #[arg(long)]
    run_id: String,
    /// Number of actors in the run (lockstep mode waits for each one's round).
    #[arg(long)]
    actors: u32,
    #[command(flatten)]
    config: ConfigArgs,
}

fn main() {
    throng_shared::logging::init("replay-server");
    if let Err(e) = run(Cli::parse()) {
        tracing::error!("{e:#}");
        eprintln!("replay-server: error: {e:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    anyhow::ensure!(cli.actors >= 1, "--actors must be at least 1");
    let config = cli.config.load()?;
    let _span = tracing::info_span!("replay").entered();
    let ns = RunNamespace::new(&cli.run_id)?;
    let run_dir = RunDir::new(&config.run.runs_dir, &cli.run_id);
    let stop = Stop::from_signals().context("installing the SIGINT/SIGTERM handler")?;
    let result = ReplayServer::new(&config, cli.actors, run_dir)?.run(&ns, &stop);
    throng_shared::services::remove_run_files_if_last(&ns);
    result?;
    Ok(())
}
