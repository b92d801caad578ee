//! `supervisor`: runs one throng training run (what `deploy/launch.sh` hands over to).

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use throng_deploy::link::{self, Endpoint};
use throng_deploy::supervisor::Host;
use throng_deploy::{link_bench, results, scaling, supervisor};
use throng_shared::Stop;
use throng_shared::config::ConfigArgs;
use throng_shared::services::RunNamespace;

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
        /// Actors on other hosts (each host runs `supervisor actors`); they are numbered after
        /// this host's, from --actors on. Needs --listen.
        #[arg(long, default_value_t = 0)]
        remote_actors: u32,
        /// The Zenoh endpoint at which the hosts of remote actors connect, e.g. tcp/0.0.0.0:7447.
        #[arg(long)]
        listen: Option<String>,
    },
    /// On a host that runs only actors: join run --run-id on the learner's host (started with
    /// `supervisor run --remote-actors N --listen ENDPOINT`) through the Zenoh bridge, run
    /// actors --first-actor.. here, restart them when they crash, and stop on Ctrl-C, at the
    /// duration, or when the learner's host has been silent for 30 s. Give it the same
    /// configuration and seed as the learner's host.
    Actors {
        /// The run's id on the learner's host.
        #[arg(long)]
        run_id: String,
        #[command(flatten)]
        config: ConfigArgs,
        /// The learner host's Zenoh endpoint (its --listen), e.g. tcp/10.0.0.1:7447.
        #[arg(long)]
        connect: String,
        /// Actor processes on this host.
        #[arg(long, default_value_t = 1)]
        actors: u32,
        /// The id of this host's first actor: the learner's host has 0..its --actors, and no two
        /// hosts may share an id.
        #[arg(long)]
        first_actor: u32,
        /// The run's actors on every host (the exploration ladder spans them all; default:
        /// --first-actor + --actors).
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
        #[arg(long)]
        run_id: String,
        #[command(flatten)]
        config: ConfigArgs,
        #[arg(long, conflicts_with = "connect", required_unless_present = "connect")]
        listen: Option<String>,
        #[arg(long)]
        connect: Option<String>,
        /// The remote actors' ids: --first-actor..--first-actor + --actors.
        #[arg(long)]
        first_actor: u32,
        #[arg(long)]
        actors: u32,
        #[arg(long)]
        domain: Option<String>,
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
        /// The Zenoh endpoint the bridge listens at.
        #[arg(long, default_value = "tcp/127.0.0.1:7447")]
        listen: String,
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
    },
    /// Plot a scaling experiment's CSV again.
    ScalingPlot {
        /// The CSV.
        csv: PathBuf,
        /// The PNG to write.
        png: PathBuf,
    },
}

/// The process's stop, for the commands that run until SIGINT/SIGTERM: the first signal asks
/// for an orderly stop, a second forces one.
fn process_stop() -> Result<Stop> {
    Stop::from_signals().context("installing the SIGINT/SIGTERM handler")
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
            remote_actors,
            listen,
        } => {
            let mut config = config.load()?;
            if lockstep {
                config.lockstep.enabled = true;
            }
            config.validate()?;
            if actors == 0 {
                anyhow::bail!("--actors must be at least 1");
            }
            let launch = supervisor::Launch {
                run_id: run_id.unwrap_or_else(|| supervisor::default_run_id(&config)),
                config,
                actors,
                host: Host::Main {
                    remote_actors,
                    listen,
                },
                duration: duration.map(Duration::from_secs_f64),
                bin_dir: resolve_bin_dir(bin_dir)?,
            };
            let outcome = supervisor::run(&launch, &process_stop()?)?;
            Ok(if outcome.clean { 0 } else { 1 })
        }
        Command::Actors {
            run_id,
            config,
            connect,
            actors,
            first_actor,
            all_actors,
            domain,
            duration,
            bin_dir,
        } => {
            let config = config.load()?;
            let launch = supervisor::Launch {
                run_id,
                config,
                actors,
                host: Host::Actors {
                    first: first_actor,
                    all: all_actors.unwrap_or(first_actor + actors),
                    connect,
                    domain,
                },
                duration: duration.map(Duration::from_secs_f64),
                bin_dir: resolve_bin_dir(bin_dir)?,
            };
            let outcome = supervisor::run(&launch, &process_stop()?)?;
            Ok(if outcome.clean { 0 } else { 1 })
        }
        Command::Link {
            run_id,
            config,
            listen,
            connect,
            first_actor,
            actors,
            domain,
        } => {
            let config = config.load()?;
            let endpoint = match (listen, connect) {
                (Some(e), _) => Endpoint::Listen(e),
                (None, Some(e)) => Endpoint::Connect(e),
                (None, None) => anyhow::bail!("--listen or --connect is needed"),
            };
            let ns = RunNamespace::in_domain(&run_id, domain.as_deref())?;
            let stop = process_stop()?;
            let result = link::run(
                &ns,
                &config,
                &endpoint,
                first_actor..first_actor + actors,
                &stop,
            );
            throng_shared::services::remove_run_files_if_last(&ns);
            result?;
            Ok(0)
        }
        Command::Scaling {
            actors,
            duration,
            config,
            out,
            bin_dir,
            remote_actors,
            listen,
            connect,
            remote_command,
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
            let remote = (remote_actors > 0).then(|| scaling::RemoteActors {
                connect: connect.unwrap_or_else(|| listen.clone()),
                command: remote_command
                    .map(|c| c.split_whitespace().map(str::to_string).collect())
                    .unwrap_or_default(),
            });
            let base = supervisor::Launch {
                run_id: prefix.clone(),
                config,
                actors: 1,
                host: Host::Main {
                    remote_actors,
                    listen: (remote_actors > 0).then_some(listen),
                },
                duration: None,
                bin_dir: resolve_bin_dir(bin_dir)?,
            };
            scaling::experiment(
                &base,
                &actors,
                Duration::from_secs_f64(duration),
                &prefix,
                &out,
                remote.as_ref(),
                &process_stop()?,
            )?;
            println!("wrote {0}/scaling.csv and {0}/scaling.png", out.display());
            Ok(0)
        }
        Command::Results {
            recipes,
            seeds,
            duration,
            actors,
            episodes,
            eval_seed,
            recipe_dir,
            overrides,
            out,
            figures,
            bin_dir,
        } => {
            if seeds.is_empty() || duration <= 0.0 || episodes == 0 {
                anyhow::bail!("--seeds must list seeds, --duration and --episodes be positive");
            }
            let recipes = recipes
                .iter()
                .map(|name| results::Recipe::load(name, &recipe_dir, &overrides))
                .collect::<Result<Vec<_>>>()?;
            let plan = results::Plan {
                actors,
                bin_dir: resolve_bin_dir(bin_dir)?,
                recipes,
                seeds,
                duration: Duration::from_secs_f64(duration),
                episodes,
                eval_seed,
                results_file: out,
                figures_dir: figures,
            };
            results::run(&plan, &process_stop()?)?;
            Ok(0)
        }
        Command::BenchLink {
            seconds,
            rounds,
            values,
            json,
        } => {
            let config = throng_shared::config::Config::load(None, &[])?;
            let figures = link_bench::run(&config, seconds, rounds, values)?;
            if json {
                println!("{}", serde_json::to_string(&figures)?);
            }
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
