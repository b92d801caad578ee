//! `learner`: trains the run's agent until SIGINT/SIGTERM (or its limits).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use throng_learner::train::plots::{Plots, XAxis};
use throng_learner::{Learner, bench};
use throng_shared::config::{Algorithm, ConfigArgs, ConfigFiles};
use throng_shared::run::RunDir;
use throng_shared::{RunNamespace, Stop};

#[derive(Parser)]
#[command(
    name = "learner",
    version,
    about = "throng's learner: DQN or DDPG on burn"
)]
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
        #[command(flatten)]
        config: ConfigArgs,
        /// Continue from the newest complete checkpoint of the run, if there is one.
        #[arg(long)]
        resume: bool,
    },
    /// Draw a run's learning curves (plots/learning_curves.png) from its metrics.jsonl.
    Plot {
        /// The run directory (runs/<run-id>).
        run_dir: PathBuf,
        /// What runs along the x axis.
        #[arg(long, value_enum, default_value_t = XAxis::Updates)]
        x: XAxis,
    },
    /// Draw the greedy success of several runs (seeds) against env steps and wall-clock minutes:
    /// each run a thin line, their mean bold.
    Compare {
        /// The figure's title (e.g. the algorithm).
        #[arg(long, default_value = "runs")]
        title: String,
        /// FILE.png to write.
        #[arg(long)]
        out: PathBuf,
        /// Run directories (runs/<run-id>).
        #[arg(required = true)]
        runs: Vec<PathBuf>,
    },
    /// Time one update of the configured network (DQN, DDPG and TD3) on a fixed synthetic batch,
    /// then on fresh ones made by a second thread as in a run.
    Bench {
        #[command(flatten)]
        config: ConfigFiles,
        /// Updates to time per algorithm.
        #[arg(long, default_value_t = 50)]
        updates: usize,
        /// The algorithm to time (default: all three).
        #[arg(long, value_enum)]
        algorithm: Option<Algorithm>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

fn main() {
    keep_freed_buffers();
    throng_shared::logging::init("learner");
    if let Err(e) = throng_learner::cpu::start_compute_threads() {
        tracing::warn!("compute threads not configured: {e}");
    }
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
            resume,
        } => {
            let config = config.load()?;
            let _span = tracing::info_span!("learner").entered();
            let ns = RunNamespace::new(&run_id)?;
            let run_dir = RunDir::new(&config.run.runs_dir, &run_id);
            let stop = Stop::from_signals().context("installing the SIGINT/SIGTERM handler")?;
            let result = Learner::new(&config, run_dir, resume)?.run(&ns, &stop);
            throng_shared::services::remove_run_files_if_last(&ns);
            result?;
            Ok(())
        }
        Command::Compare { title, out, runs } => {
            throng_learner::train::plots::compare(&title, &runs, &out)
                .map_err(anyhow::Error::msg)?;
            println!("wrote {}", out.display());
            Ok(())
        }
        Command::Plot { run_dir, x } => {
            let metrics = run_dir.join("metrics.jsonl");
            let plots = Plots::from_metrics(run_dir.join("plots"), &metrics, x)
                .with_context(|| format!("reading {}", metrics.display()))?;
            anyhow::ensure!(
                !plots.is_empty(),
                "{} holds no learner records yet",
                metrics.display()
            );
            plots.write_png().map_err(anyhow::Error::msg)?;
            println!(
                "wrote {}",
                run_dir.join("plots/learning_curves.png").display()
            );
            Ok(())
        }
        Command::Bench {
            config,
            updates,
            algorithm,
            json,
        } => {
            let config = config.load()?;
            let algorithms = algorithm.map_or_else(
                || vec![Algorithm::Dqn, Algorithm::Ddpg, Algorithm::Td3],
                |a| vec![a],
            );
            for a in algorithms {
                let mut c = config.clone();
                c.run.algorithm = a;
                let result = bench::run(&c, updates);
                if json {
                    println!("{}", serde_json::to_string(&result)?);
                } else {
                    println!(
                        "{}: {:.2} ms median per update ({:.2} mean, {:.2} p90) over {} updates; fresh batches from a second thread {:.2} ms median ({:.2} mean); batch {}, {} parameters, {:?} backend; batch → tensors {:.3} ms",
                        result.algorithm,
                        result.median_ms,
                        result.mean_ms,
                        result.p90_ms,
                        result.updates,
                        result.fresh_median_ms,
                        result.fresh_mean_ms,
                        result.batch,
                        result.parameters,
                        c.learner.backend,
                        result.batch_to_tensors_ms
                    );
                }
            }
            Ok(())
        }
    }
}

/// burn allocates and frees its activation and gradient buffers on every update; glibc hands
/// large freed blocks back to the kernel and the next update faults them in again (page faults
/// and page clearing were a tenth of a profiled update). Fixed thresholds (instead of glibc's
/// adaptive ones) keep them in the heap for reuse.
fn keep_freed_buffers() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator tuning; called before any thread starts.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 256 << 20);
    }
}
