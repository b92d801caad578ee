//! The supervisor: one run's replay server, learner, actors (and greedy evaluator) as child
//! processes with one run id and seed.
//!
//! It starts them, shows one live status line, restarts a child that dies (after iceoryx2's
//! dead-node cleanup, with backoff and a limit; a restarted learner resumes from its newest
//! checkpoint, a restarted replay server from its snapshot, a restarted actor waits for the
//! current weights), and stops them in order on Ctrl-C / SIGTERM or when the duration ends:
//! actors first (they flush), then the evaluator and the learner (it checkpoints), then the
//! replay server (it snapshots). A second Ctrl-C kills everything at once. At the end no
//! iceoryx2 file of the run is left in `/dev/shm`.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use iceoryx2::prelude::*;
use throng_shared::config::Config;
use throng_shared::run::{ActorReport, LearnerReport, ReplayReport, Report, Role, RunDir};
use throng_shared::services::{self, Ipc, RunNamespace};

use crate::process::{Check, Process};
use crate::signals;
use crate::status::Status;

/// How a run is launched.
#[derive(Debug, Clone)]
pub struct Launch {
    /// The resolved configuration.
    pub config: Config,
    /// The run id.
    pub run_id: String,
    /// Number of actors.
    pub actors: u32,
    /// Stop after this long (None: until Ctrl-C, or until lockstep's rounds are done).
    pub duration: Option<Duration>,
    /// Where the actor, learner and replay-server binaries are.
    pub bin_dir: PathBuf,
}

/// How the run ended.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Whether every process exited 0 at the end.
    pub clean: bool,
    /// Restarts over the run.
    pub restarts: u32,
    /// Files of the run still in /dev/shm at the end (should be none).
    pub leftover_shm: Vec<PathBuf>,
}

/// The default run id: what it is and when, so runs sort and say what they are.
pub fn default_run_id(config: &Config) -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (y, mo, d) = civil_from_days((secs / 86_400) as i64);
    let t = secs % 86_400;
    format!(
        "{:?}_{:?}_s{}_{y:04}{mo:02}{d:02}-{:02}{:02}{:02}",
        config.run.algorithm,
        config.scenario.name,
        config.run.seed,
        t / 3600,
        t / 60 % 60,
        t % 60
    )
    .to_lowercase()
}

/// Days since 1970-01-01 to (year, month, day) (Howard Hinnant's algorithm).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (
        if m <= 2 {
            yoe + era * 400 + 1
        } else {
            yoe + era * 400
        },
        m,
        d,
    )
}

/// Refuses to start a run whose id is in use by live processes.
fn check_not_running(ns: &RunNamespace) -> Result<()> {
    let mut alive = 0;
    let _ = Node::<Ipc>::list(ns.iceoryx_config(), |state| {
        if let NodeState::Alive(_) = state {
            alive += 1;
        }
        CallbackProgression::Continue
    });
    if alive > 0 {
        bail!(
            "run `{}` is already running ({alive} live process(es) in its namespace): choose another --run-id",
            ns.run_id()
        );
    }
    Ok(())
}

/// Runs one training run to its end.
pub fn run(launch: &Launch) -> Result<Outcome> {
    signals::install().context("installing signal handlers")?;
    let ns = RunNamespace::new(&launch.run_id)?;
    check_not_running(&ns)?;
    let run_dir = RunDir::new(&launch.config.run.runs_dir, &launch.run_id);
    std::fs::create_dir_all(run_dir.root().join("logs")).context("creating the run directory")?;
    // Every child reads the same resolved configuration.
    let config_file = run_dir.config_file();
    throng_shared::run::write_atomic(&config_file, launch.config.to_toml().as_bytes())
        .with_context(|| format!("writing {}", config_file.display()))?;
    let node = ns.quiet_node("supervisor")?;
    // Remains of an earlier, killed run with this id would block the services.
    let cleaned = node.try_cleanup_dead_nodes().cleanups;
    if cleaned > 0 {
        tracing::info!("cleaned up {cleaned} dead node(s) of an earlier run with this id");
    }

    let mut children = spawn_children(launch, &run_dir, &config_file)?;
    write_pids(&run_dir, &children);
    let mut status = Status::new(&node, &ns, &launch.config)?;
    let bar = indicatif::ProgressBar::new_spinner();
    let interactive = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let started = Instant::now();
    let mut last_line = Instant::now();
    let mut restarts = 0;
    let mut failure: Option<String> = None;
    let lockstep = launch.config.lockstep.enabled && launch.config.lockstep.rounds > 0;

    loop {
        if signals::received() > 0 {
            tracing::info!("stop requested");
            break;
        }
        if launch.duration.is_some_and(|d| started.elapsed() >= d) {
            tracing::info!("duration reached");
            break;
        }
        let mut any_crashed = false;
        for child in children.iter_mut() {
            match child.check()? {
                Check::Running | Check::Finished => {}
                Check::Crashed(status) if launch.config.lockstep.enabled => {
                    // A restarted process cannot rejoin the round its predecessor was in (the
                    // round's inputs died with it): end the run now rather than wait forever.
                    failure = Some(format!(
                        "{} exited with {status} during a lockstep run, which cannot resume a round; stopping (see {})",
                        child.role,
                        child.log().display()
                    ));
                }
                Check::Crashed(status) => {
                    any_crashed = true;
                    tracing::warn!(
                        "{} exited with {status}: restarting it (see {})",
                        child.role,
                        child.log().display()
                    );
                }
                Check::GaveUp(status) => {
                    failure = Some(format!(
                        "{} kept crashing (last: {status}); see {}",
                        child.role,
                        child.log().display()
                    ));
                }
            }
        }
        if failure.is_some() {
            break;
        }
        if any_crashed {
            // A dead child's iceoryx2 resources must go before its successor opens the services.
            let n = node.try_cleanup_dead_nodes().cleanups;
            tracing::info!("cleaned up {n} dead node(s)");
        }
        let mut restarted = false;
        for child in children.iter_mut().filter(|c| c.due_for_restart()) {
            child.restarts += 1;
            restarts += 1;
            let extra = restart_args(child.role, child.restarts);
            child.start(&extra)?;
            restarted = true;
        }
        if restarted {
            write_pids(&run_dir, &children);
        }
        // A finished learner (max_updates, last lockstep round) or a full set of finished
        // actors ends the run.
        let learner_done = children
            .iter()
            .any(|c| c.role == Role::Learner && c.finished.is_some());
        let actors_done = children
            .iter()
            .filter(|c| matches!(c.role, Role::Actor(_)))
            .all(|c| c.finished.is_some());
        if learner_done || (actors_done && !lockstep) {
            tracing::info!("the run's work is done");
            break;
        }
        status.poll()?;
        let line = status.line(started.elapsed(), restarts);
        if interactive {
            bar.set_message(line);
            bar.tick();
        } else if last_line.elapsed() >= Duration::from_secs(10) {
            last_line = Instant::now();
            eprintln!("{line}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    bar.finish_and_clear();

    let forced = || signals::received() > 1;
    let clean = stop_children(&mut children, &forced)?;
    status.poll()?;
    drop(status);
    let n = node.try_cleanup_dead_nodes().cleanups;
    if n > 0 {
        tracing::info!("cleaned up {n} dead node(s) at the end");
    }
    drop(node);
    let leftover_shm = remove_leftovers(&ns);
    print_summary(launch, &run_dir, started.elapsed(), restarts, &leftover_shm);
    if let Some(reason) = failure {
        bail!(reason);
    }
    Ok(Outcome {
        clean,
        restarts,
        leftover_shm,
    })
}

fn spawn_children(launch: &Launch, run_dir: &RunDir, config_file: &Path) -> Result<Vec<Process>> {
    let bin = |name: &str| launch.bin_dir.join(name);
    let log = |role: &Role| run_dir.root().join("logs").join(format!("{}.log", role));
    let common = vec![
        "--run-id".to_string(),
        launch.run_id.clone(),
        "--config".to_string(),
        config_file.display().to_string(),
    ];
    let mut children = Vec::new();
    let mut replay_args = common.clone();
    replay_args.extend(["--actors".into(), launch.actors.to_string()]);
    children.push(Process::new(
        Role::ReplayServer,
        bin("replay-server"),
        replay_args,
        log(&Role::ReplayServer),
    ));
    let mut learner_args = vec!["run".to_string()];
    learner_args.extend(common.clone());
    learner_args.push("--resume".into());
    children.push(Process::new(
        Role::Learner,
        bin("learner"),
        learner_args,
        log(&Role::Learner),
    ));
    for i in 0..launch.actors {
        let mut args = vec!["run".to_string()];
        args.extend(common.clone());
        args.extend([
            "--actor-id".into(),
            i.to_string(),
            "--actors".into(),
            launch.actors.to_string(),
        ]);
        children.push(Process::new(
            Role::Actor(i),
            bin("actor"),
            args,
            log(&Role::Actor(i)),
        ));
    }
    if launch.config.learner.eval_interval > 0 && !launch.config.lockstep.enabled {
        let mut args = vec!["evaluate".to_string()];
        args.extend(common);
        children.push(Process::new(
            Role::Evaluator,
            bin("actor"),
            args,
            log(&Role::Evaluator),
        ));
    }
    for child in &mut children {
        let extra = restart_args(child.role, 0);
        child.start(&extra)?;
    }
    Ok(children)
}

/// Writes `processes.json`: each running child's pid, for users and tests.
fn write_pids(run_dir: &RunDir, children: &[Process]) {
    let pids: std::collections::BTreeMap<String, u32> = children
        .iter()
        .filter_map(|c| c.pid().map(|p| (c.role.to_string(), p)))
        .collect();
    let path = run_dir.root().join("processes.json");
    let text = serde_json::to_vec_pretty(&pids).unwrap_or_default();
    if let Err(e) = throng_shared::run::write_atomic(&path, &text) {
        tracing::warn!("cannot write {}: {e}", path.display());
    }
}

/// Arguments that differ between starts of a child.
fn restart_args(role: Role, restarts: u32) -> Vec<String> {
    match role {
        // A restarted actor numbers its batches afresh under a new incarnation.
        Role::Actor(i) => vec![
            "--incarnation".into(),
            (u64::from(i) << 32 | u64::from(restarts)).to_string(),
        ],
        _ => Vec::new(),
    }
}

/// Stops every child in order; returns whether all exited 0.
fn stop_children(children: &mut [Process], forced: &dyn Fn() -> bool) -> Result<bool> {
    let stages: [&dyn Fn(&Role) -> bool; 3] = [
        &|r| matches!(r, Role::Actor(_)),
        &|r| matches!(r, Role::Learner | Role::Evaluator),
        &|r| matches!(r, Role::ReplayServer),
    ];
    let mut clean = true;
    for stage in stages {
        for child in children.iter().filter(|c| stage(&c.role)) {
            child.signal(libc::SIGTERM);
        }
        for child in children.iter_mut().filter(|c| stage(&c.role)) {
            if let Some(status) = child.wait_or_kill(Duration::from_secs(60), forced)?
                && !status.success()
            {
                clean = false;
                tracing::warn!(
                    "{} exited with {status} (see {})",
                    child.role,
                    child.log().display()
                );
            }
        }
    }
    Ok(clean)
}

/// Removes what the run left in `/dev/shm` and in iceoryx2's directories once every process
/// is gone (iceoryx2's management file, and whatever a killed process left); returns the files
/// that could not be removed (normally none).
fn remove_leftovers(ns: &RunNamespace) -> Vec<PathBuf> {
    let removed = services::remove_run_files_if_last(ns);
    tracing::debug!("removed {removed} iceoryx2 file(s) of the run");
    services::shm_files(ns)
}

fn print_summary(
    launch: &Launch,
    run_dir: &RunDir,
    elapsed: Duration,
    restarts: u32,
    leftovers: &[PathBuf],
) {
    // A report that is missing or unreadable is said so; its counts are not taken as zero.
    fn read<T: Report>(run_dir: &RunDir, role: Role) -> Option<T> {
        run_dir
            .read_report(role)
            .inspect_err(|e| println!("  no report of {role}: {e}"))
            .ok()
    }
    println!(
        "run {} finished after {:.0} s",
        launch.run_id,
        elapsed.as_secs_f64()
    );
    let actors: Vec<ActorReport> = (0..launch.actors)
        .filter_map(|i| read(run_dir, Role::Actor(i)))
        .collect();
    let versions: Vec<u64> = actors.iter().map(|r| r.weights_loaded).collect();
    let env_steps: u64 = actors.iter().map(|r| r.env_steps).sum();
    // Every actor process (restarted ones and earlier sessions too) kept a counter file.
    let (sent, processes) = run_dir.transitions_sent();
    if let Some(replay) = read::<ReplayReport>(run_dir, Role::ReplayServer) {
        let lost = sent.saturating_sub(replay.received);
        println!(
            "  transitions: {sent} sent by {processes} actor process(es) of {} actor(s), {} received, {} stored, {lost} lost",
            launch.actors, replay.received, replay.inserted,
        );
        if lost > 0 {
            println!(
                "    lost: {} seen by the replay server as gaps (across its restarts and actors' full retry buffers), {} at the end of killed actor processes",
                replay.lost,
                lost.saturating_sub(replay.lost)
            );
        }
    }
    println!("  env steps of the last actor processes: {env_steps}");
    if let Some(learner) = read::<LearnerReport>(run_dir, Role::Learner) {
        println!(
            "  learner: {} updates, weights version {}; weight versions loaded per actor: {versions:?}",
            learner.updates, learner.weights_version,
        );
    }
    println!(
        "  restarts: {restarts}; shared-memory files left: {}",
        leftovers.len()
    );
    println!("  files: {}", run_dir.root().display());
    println!("    config.toml, metrics.jsonl, checkpoints/, replay/, reports/, logs/, plots/");
}
