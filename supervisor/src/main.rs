//! `supervisor`: runs one throng training run (what `deploy/launch.sh` hands over to).

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Parser;
use throng_bridge::keys::{self, HostFile};
use throng_bridge::link::{self, Endpoint, Security};
use throng_shared::Stop;
use throng_shared::run::RunDir;
use throng_shared::services::RunNamespace;
use throng_supervisor::cli::{ActorsArgs, BridgeArgs, Cli, Command, KeysArgs, RunArgs};
use throng_supervisor::supervisor::{self, Host, LinkEnd};

/// The process's stop, for the commands that run until SIGINT/SIGTERM: the first signal asks
/// for an orderly stop, a second forces one.
fn process_stop() -> Result<Stop> {
    Stop::from_signals().context("installing the SIGINT/SIGTERM handler")
}

fn main() {
    let refusals = link::refused_handshakes_layer();
    throng_shared::logging::init_with("supervisor", vec![refusals]);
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
        Command::Run(args) => start_run(args),
        Command::Actors(args) => join_run(args),
        Command::Link(args) => bridge(args),
        Command::Keys(args) => make_keys(args),
    }
}

/// `supervisor run`: this host's replay server, learner and actors, and a bridge for the
/// actors of other hosts.
fn start_run(args: RunArgs) -> Result<i32> {
    let mut config = args.config.load()?;
    if args.lockstep {
        config.lockstep.enabled = true;
    }
    config.validate()?;
    if args.actors == 0 {
        anyhow::bail!("--actors must be at least 1");
    }
    let link = &args.link;
    let listen = args
        .listen
        .map(|endpoint| {
            link.security()
                .map(|security| LinkEnd { endpoint, security })
        })
        .transpose()?;
    // With keys, the run and its actor hosts are the keys'.
    let (keys_run, keys_remote) = match listen.as_ref().map(|l| &l.security) {
        Some(Security::Tls(keys)) => match &keys.host {
            HostFile::Learner {
                run_id,
                actor_hosts,
            } => (
                Some(run_id.clone()),
                Some(actor_hosts.iter().map(|h| h.actors).sum::<u32>()),
            ),
            HostFile::Actors { .. } => {
                anyhow::bail!("--keys: an actor host's keys, not the learner host's")
            }
        },
        _ => (None, None),
    };
    let remote_actors = match (args.remote_actors, keys_remote) {
        (Some(n), Some(k)) if n != k => {
            anyhow::bail!("--remote-actors {n}, but the keys are for {k} remote actors")
        }
        (n, k) => n.or(k).unwrap_or(0),
    };
    let launch = supervisor::Launch {
        run_id: args
            .run_id
            .or(keys_run)
            .unwrap_or_else(|| supervisor::default_run_id(&config)),
        config,
        actors: args.actors,
        host: Host::Main {
            remote_actors,
            listen,
        },
        duration: args.duration.map(Duration::from_secs_f64),
        bin_dir: supervisor::bin_dir_or_own(args.bin_dir)?,
    };
    supervise(&launch)
}

/// `supervisor actors`: this host's actors, joined to a run on the learner's host.
fn join_run(args: ActorsArgs) -> Result<i32> {
    let config = args.config.load()?;
    let security = args.link.security()?;
    // With keys, what is not given is the keys' (and what is given is checked against them
    // when the run starts).
    let (run_id, first_actor, actors, all_actors) = match &security {
        Security::Tls(keys) => match &keys.host {
            HostFile::Actors {
                run_id,
                host,
                all_actors,
            } => (
                args.run_id.unwrap_or_else(|| run_id.clone()),
                args.first_actor.unwrap_or(host.first_actor),
                args.actors.unwrap_or(host.actors),
                args.all_actors.or(Some(*all_actors)),
            ),
            HostFile::Learner { .. } => {
                anyhow::bail!("--keys: the learner host's keys, not an actor host's")
            }
        },
        Security::Insecure => (
            args.run_id.context("--run-id is needed (without --keys)")?,
            args.first_actor
                .context("--first-actor is needed (without --keys)")?,
            args.actors.unwrap_or(1),
            args.all_actors,
        ),
    };
    let launch = supervisor::Launch {
        run_id,
        config,
        actors,
        host: Host::Actors {
            first: first_actor,
            all: all_actors.unwrap_or(first_actor + actors),
            connect: LinkEnd {
                endpoint: args.connect,
                security,
            },
            domain: args.domain,
        },
        duration: args.duration.map(Duration::from_secs_f64),
        bin_dir: supervisor::bin_dir_or_own(args.bin_dir)?,
    };
    supervise(&launch)
}

/// Runs `launch` until it ends or the process is asked to stop; exit code 1 when it did not end
/// cleanly.
fn supervise(launch: &supervisor::Launch) -> Result<i32> {
    let outcome = supervisor::run(launch, &process_stop()?)?;
    Ok(if outcome.clean { 0 } else { 1 })
}

/// `supervisor link`: the bridge between this host's services and another host's.
fn bridge(args: BridgeArgs) -> Result<i32> {
    let config = args.config.load()?;
    let endpoint = match (args.listen, args.connect) {
        (Some(e), _) => Endpoint::Listen(e),
        (None, Some(e)) => Endpoint::Connect(e),
        (None, None) => anyhow::bail!("--listen or --connect is needed"),
    };
    let security = args.link.security()?;
    let ns = RunNamespace::in_domain(&args.run_id, args.domain.as_deref())?;
    let run_dir = RunDir::new(&config.run.runs_dir, &args.run_id);
    let stop = process_stop()?;
    let result = link::run(
        &ns,
        &config,
        &endpoint,
        &security,
        args.first_actor..args.first_actor + args.actors,
        &run_dir,
        &stop,
    );
    throng_shared::services::remove_run_files_if_last(&ns);
    result?;
    Ok(0)
}

/// `supervisor keys`: a run's certificate authority, host certificates and signing key.
fn make_keys(args: KeysArgs) -> Result<i32> {
    let plan = keys::KeysPlan {
        run_id: args.run_id.clone(),
        learner_actors: args.learner_actors,
        actor_hosts: args.actor_hosts,
        actors_per_host: args.actors_per_host,
        learner_names: args.learner_names,
    };
    let out = args
        .out
        .unwrap_or_else(|| PathBuf::from("keys").join(&args.run_id));
    for dir in keys::make(&plan, &out)? {
        println!("wrote {}", dir.display());
    }
    println!(
        "give each host its own directory (--keys); the learner host's holds the weights \
         signing key and must not leave it"
    );
    Ok(0)
}
