//! `experiments`: RESULTS.md's table, the scaling experiment and the link's benchmark, each made
//! of whole runs that the supervisor's library starts and stops.

use std::time::Duration;

use anyhow::{Context, Result};
use clap::Parser;
use throng_bridge::link::Security;
use throng_experiments::cli::{Cli, Command};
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
        Command::Scaling {
            actors,
            duration,
            config,
            out,
            bin_dir,
            remote_actors,
            listen,
            insecure,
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
                secure: !insecure,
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
                bin_dir: bin_dir_or_own(bin_dir)?,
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
                bin_dir: bin_dir_or_own(bin_dir)?,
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
            insecure,
        } => {
            let config = throng_shared::config::Config::load(None, &[])?;
            let figures = link_bench::run(&config, seconds, rounds, values, !insecure)?;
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
