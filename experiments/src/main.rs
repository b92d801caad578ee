//! `experiments`: RESULTS.md's table, the scaling experiment and the link's benchmark, each made
//! of whole runs that the supervisor's library starts and stops.

use std::time::Duration;

use anyhow::{Context, Result};
use clap::Parser;
use throng_bridge::link::Security;
use throng_experiments::cli::{BenchLinkArgs, Cli, Command, ResultsArgs, ScalingArgs};
use throng_experiments::{link_bench, results, scaling};
use throng_shared::Stop;
use throng_supervisor::supervisor::{self, Host, LinkEnd, bin_dir_or_own};

/// The process's stop: the first SIGINT/SIGTERM asks for an orderly stop, a second forces one.
fn process_stop() -> Result<Stop> {
    Stop::from_signals().context("installing the SIGINT/SIGTERM handler")
}

fn main() {
    throng_shared::logging::init("experiments");
    match run(Cli::parse()) {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("experiments: error: {e:#}");
            std::process::exit(1);
        }
    }
}

fn run(cli: Cli) -> Result<i32> {
    match cli.command {
        Command::Scaling(args) => scaling_experiment(args),
        Command::Results(args) => results_table(args),
        Command::BenchLink(args) => bench_link(args),
        Command::ScalingPlot(args) => {
            scaling::plot(&args.csv, &args.png)?;
            println!("wrote {}", args.png.display());
            Ok(0)
        }
    }
}

/// `experiments scaling`: one timed run per actor count, then a CSV and a PNG.
fn scaling_experiment(args: ScalingArgs) -> Result<i32> {
    let config = args.config.load()?;
    if args.actors.is_empty() || args.actors.contains(&0) {
        anyhow::bail!("--actors must list positive counts, e.g. 1,2,4,8");
    }
    if args.duration <= 0.0 {
        anyhow::bail!("--duration must be positive");
    }
    let prefix = format!("scaling-{}", supervisor::default_run_id(&config));
    let out = args
        .out
        .unwrap_or_else(|| config.run.runs_dir.join(&prefix));
    let remote_actors = args.remote_actors;
    let listen = args.listen;
    let remote = (remote_actors > 0).then(|| scaling::RemoteActors {
        connect: args.connect.unwrap_or_else(|| listen.clone()),
        command: args
            .remote_command
            .map(|c| c.split_whitespace().map(str::to_string).collect())
            .unwrap_or_default(),
        secure: !args.insecure,
    });
    let base = supervisor::Launch {
        run_id: prefix.clone(),
        config,
        actors: 1,
        host: Host::Main {
            remote_actors,
            // With keys, each run's are made when it starts (they are bound to its id).
            listen: (remote_actors > 0).then_some(LinkEnd {
                endpoint: listen,
                security: Security::Insecure,
            }),
        },
        duration: None,
        bin_dir: bin_dir_or_own(args.bin_dir)?,
    };
    scaling::experiment(
        &base,
        &args.actors,
        Duration::from_secs_f64(args.duration),
        &prefix,
        &out,
        remote.as_ref(),
        &process_stop()?,
    )?;
    println!("wrote {0}/scaling.csv and {0}/scaling.png", out.display());
    Ok(0)
}

/// `experiments results`: every recipe on every seed, evaluated, and RESULTS.md's table.
fn results_table(args: ResultsArgs) -> Result<i32> {
    if args.seeds.is_empty() || args.duration <= 0.0 || args.episodes == 0 {
        anyhow::bail!("--seeds must list seeds, --duration and --episodes be positive");
    }
    let recipes = args
        .recipes
        .iter()
        .map(|name| results::Recipe::load(name, &args.recipe_dir, &args.overrides))
        .collect::<Result<Vec<_>>>()?;
    let plan = results::Plan {
        actors: args.actors,
        bin_dir: bin_dir_or_own(args.bin_dir)?,
        recipes,
        seeds: args.seeds,
        duration: Duration::from_secs_f64(args.duration),
        episodes: args.episodes,
        eval_seed: args.eval_seed,
        results_file: args.out,
        figures_dir: args.figures,
    };
    results::run(&plan, &process_stop()?)?;
    Ok(0)
}

/// `experiments bench-link`: the link between hosts, measured on this one.
fn bench_link(args: BenchLinkArgs) -> Result<i32> {
    let config = throng_shared::config::Config::load(None, &[])?;
    let figures = link_bench::run(
        &config,
        args.seconds,
        args.rounds,
        args.values,
        !args.insecure,
    )?;
    if args.json {
        println!("{}", serde_json::to_string(&figures)?);
    }
    Ok(0)
}
