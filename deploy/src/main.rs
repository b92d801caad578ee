//! `supervisor`: runs one throng training run (what `deploy/launch.sh` hands over to).

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use throng_deploy::{results, scaling, supervisor};
use throng_shared::config::{Algorithm, ConfigArgs, ConfigFiles};

#[derive(Parser)]
#[command(
    name = "supervisor",
    version,
    about = "Runs a throng training run: replay server, learner and actors"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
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
    },
    /// Reproduce RESULTS.md's table: train each algorithm on each seed (runs
    /// results-<algo>-s<seed>, skipped when already trained), evaluate them and the Social
    /// Force and ORCA robots in the hallway (people who see the robot, and who do not) and in
    /// the CrowdNav protocol, and rewrite the table and figures between RESULTS.md's markers.
    Results {
        /// Algorithms to train.
        #[arg(long, value_enum, value_delimiter = ',', default_value = "dqn,td3")]
        algorithms: Vec<Algorithm>,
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
        #[command(flatten)]
        config: ConfigFiles,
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
    /// Plot a scaling experiment's CSV again.
    ScalingPlot {
        /// The CSV.
        csv: PathBuf,
        /// The PNG to write.
        png: PathBuf,
    },
}

fn main() {
    throng_shared::logging::init("supervisor");
    match run(Cli::parse()) {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("supervisor: error: {e:#}");
            std::process::exit(1);
        }
    }
}

fn run(cli: Cli) -> Result<i32> {
    match cli.command {
        Command::Run {
            actors,
            config,
            duration,
            run_id,
            lockstep,
            bin_dir,
        } => {
            let mut config = config.load()?;
            if lockstep {
                config.lockstep.enabled = true;
            }
            config.validate()?;
            if actors == 0 || actors as usize > config.services.max_actors {
                anyhow::bail!(
                    "--actors must be in 1..={} (services.max_actors)",
                    config.services.max_actors
                );
            }
            let launch = supervisor::Launch {
                run_id: run_id.unwrap_or_else(|| supervisor::default_run_id(&config)),
                config,
                actors,
                duration: duration.map(Duration::from_secs_f64),
                bin_dir: resolve_bin_dir(bin_dir)?,
            };
            let outcome = supervisor::run(&launch)?;
            Ok(if outcome.clean { 0 } else { 1 })
        }
        Command::Scaling {
            actors,
            duration,
            config,
            out,
            bin_dir,
        } => {
            let config = config.load()?;
            if actors.is_empty() || actors.contains(&0) {
                anyhow::bail!("--actors must list positive counts, e.g. 1,2,4,8");
            }
            if duration <= 0.0 {
                anyhow::bail!("--duration must be positive");
            }
            let prefix = format!("scaling-{}", supervisor::default_run_id(&config));
            let out = out.unwrap_or_else(|| config.run.runs_dir.join(&prefix));
            let base = supervisor::Launch {
                run_id: prefix.clone(),
                config,
                actors: 1,
                duration: None,
                bin_dir: resolve_bin_dir(bin_dir)?,
            };
            scaling::experiment(
                &base,
                &actors,
                Duration::from_secs_f64(duration),
                &prefix,
                &out,
            )?;
            println!("wrote {0}/scaling.csv and {0}/scaling.png", out.display());
            Ok(0)
        }
        Command::Results {
            algorithms,
            seeds,
            duration,
            actors,
            episodes,
            eval_seed,
            config,
            out,
            figures,
            bin_dir,
        } => {
            let config = config.load()?;
            if seeds.is_empty() || duration <= 0.0 || episodes == 0 {
                anyhow::bail!("--seeds must list seeds, --duration and --episodes be positive");
            }
            let plan = results::Plan {
                base: supervisor::Launch {
                    run_id: String::new(),
                    config,
                    actors,
                    duration: None,
                    bin_dir: resolve_bin_dir(bin_dir)?,
                },
                algorithms,
                seeds,
                duration: Duration::from_secs_f64(duration),
                episodes,
                eval_seed,
                results_file: out,
                figures_dir: figures,
            };
            results::run(&plan)?;
            Ok(0)
        }
        Command::ScalingPlot { csv, png } => {
            scaling::plot(&csv, &png)?;
            println!("wrote {}", png.display());
            Ok(0)
        }
    }
}

/// `--bin-dir`, or the directory of this binary.
fn resolve_bin_dir(bin_dir: Option<PathBuf>) -> Result<PathBuf> {
    match bin_dir {
        Some(dir) => Ok(dir),
        None => std::env::current_exe()
            .context("locating the supervisor binary")?
            .parent()
            .map(PathBuf::from)
            .context("the supervisor binary has no directory"),
    }
}
