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
//!
//! A run may span hosts ([`Host`]): the learner's host runs everything above plus the bridge
//! ([`crate::link`]) that accepts the hosts of remote actors; a host of actors only runs its
//! actors and a bridge to the learner's host, restarts its own actors, and ends when the
//! learner's host has been silent for `[services] link_silence`. Lockstep needs every actor on one
//! host and is refused otherwise.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use iceoryx2::node::NodeView as _;
use iceoryx2::prelude::*;
use throng_shared::Stop;
use throng_shared::config::Config;
use throng_shared::run::{
    ActorReport, LearnerReport, LinkReport, ReplayReport, Report, Role, RunDir,
};
use throng_shared::services::{self, Ipc, RunNamespace};

use crate::process::{Check, Process};
use crate::status::Status;
use throng_bridge::link::{Endpoint, Security};

/// One end of the link between hosts: its Zenoh endpoint and who may join it.
#[derive(Debug, Clone)]
pub struct LinkEnd {
    /// `tls/HOST:PORT`, or `tcp/HOST:PORT` when insecure.
    pub endpoint: String,
    /// The run's keys of this host, or plain TCP.
    pub security: Security,
}

/// Which part of a run this supervisor runs.
#[derive(Debug, Clone)]
pub enum Host {
    /// The learner's host: replay server, learner, evaluator and actors `0..actors`; with
    /// `remote_actors`, also the bridge accepting their hosts at `listen` (they are actors
    /// `actors..actors + remote_actors`).
    Main {
        /// Actors on other hosts.
        remote_actors: u32,
        /// Where the bridge listens.
        listen: Option<LinkEnd>,
    },
    /// A host of actors only: actors `first..first + actors` of the run's `all`, in the iceoryx2
    /// domain `domain`, joined to the learner's host at `connect`.
    Actors {
        /// The first actor's id.
        first: u32,
        /// Actors of the run on every host.
        all: u32,
        /// The learner host's end of the link.
        connect: LinkEnd,
        /// This host's domain name.
        domain: String,
    },
}

impl Host {
    /// The learner's host with no remote actors.
    pub const LOCAL: Host = Host::Main {
        remote_actors: 0,
        listen: None,
    };
}

/// How a run is launched.
#[derive(Debug, Clone)]
pub struct Launch {
    /// The resolved configuration.
    pub config: Config,
    /// The run id.
    pub run_id: String,
    /// Number of actors on this host.
    pub actors: u32,
    /// Which part of the run this host runs.
    pub host: Host,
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

/// Refuses to start a run whose id is in use by live processes: nodes of the run whose
/// iceoryx2 monitor says alive and whose process exists (a node's monitor can still read alive
/// for a moment after its process was killed).
fn check_not_running(ns: &RunNamespace) -> Result<()> {
    let mut alive = Vec::new();
    let _ = Node::<Ipc>::list(ns.iceoryx_config(), |state| {
        if let NodeState::Alive(view) = state {
            alive.push(view.id().pid::<Ipc>().map(|p| p.value()).ok());
        }
        CallbackProgression::Continue
    });
    let running: Vec<String> = alive
        .into_iter()
        .filter(|pid| pid.is_none_or(process_runs))
        .map(|pid| pid.map_or("?".into(), |p| p.to_string()))
        .collect();
    if !running.is_empty() {
        bail!(
            "run `{}` is already running (live processes in its namespace: {}): choose another --run-id",
            ns.run_id(),
            running.join(", ")
        );
    }
    Ok(())
}

/// Whether process `pid` exists and has not exited, by /proc (a killed process nobody has
/// reaped yet is a zombie: it exists, but runs no more).
fn process_runs(pid: i32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // The state follows the command's closing parenthesis.
        Ok(stat) => stat
            .rsplit_once(") ")
            .is_some_and(|(_, rest)| !rest.starts_with('Z') && !rest.starts_with('X')),
        Err(_) => false,
    }
}

impl Launch {
    /// This host's actor ids.
    fn actor_ids(&self) -> std::ops::Range<u32> {
        match &self.host {
            Host::Main { .. } => 0..self.actors,
            Host::Actors { first, .. } => *first..first + self.actors,
        }
    }

    /// Actors of the run on every host.
    pub fn all_actors(&self) -> u32 {
        match &self.host {
            Host::Main { remote_actors, .. } => self.actors + remote_actors,
            Host::Actors { all, .. } => *all,
        }
    }

    /// The bridge's endpoint and the remote actors it carries, if this host has a bridge.
    fn bridge(&self) -> Option<(Endpoint, &Security, std::ops::Range<u32>)> {
        match &self.host {
            Host::Main {
                remote_actors,
                listen: Some(listen),
            } if *remote_actors > 0 => Some((
                Endpoint::Listen(listen.endpoint.clone()),
                &listen.security,
                self.actors..self.actors + remote_actors,
            )),
            Host::Main { .. } => None,
            Host::Actors { connect, .. } => Some((
                Endpoint::Connect(connect.endpoint.clone()),
                &connect.security,
                self.actor_ids(),
            )),
        }
    }

    /// This host's iceoryx2 domain (None: the learner host's).
    pub fn domain(&self) -> Option<&str> {
        match &self.host {
            Host::Main { .. } => None,
            Host::Actors { domain, .. } => Some(domain),
        }
    }

    /// Refuses what cannot work: remote actors without an endpoint (or the reverse), more
    /// actors than the services allow, overlapping ids, and lockstep across hosts.
    pub fn check(&self) -> Result<()> {
        let max = self.config.services.max_actors;
        if self.actors == 0 && matches!(self.host, Host::Actors { .. }) {
            bail!("--actors must be at least 1 on a host of actors");
        }
        if self.all_actors() == 0 || self.all_actors() as usize > max {
            bail!("the run's actors on every host must number 1..={max} (services.max_actors)");
        }
        match &self.host {
            Host::Main {
                remote_actors,
                listen,
            } => {
                if (*remote_actors > 0) != listen.is_some() {
                    bail!(
                        "--remote-actors and --listen go together: remote actors reach this host through the bridge at --listen"
                    );
                }
                if let Some(LinkEnd {
                    security: Security::Tls(keys),
                    ..
                }) = listen
                {
                    keys.check(&self.run_id, true, self.actors..self.all_actors())?;
                }
            }
            Host::Actors {
                first,
                all,
                connect,
                ..
            } => {
                if let Security::Tls(keys) = &connect.security {
                    keys.check(&self.run_id, false, self.actor_ids())?;
                }
                if first + self.actors > *all {
                    bail!(
                        "actors {first}..{} are not among the run's {all} (--all-actors)",
                        first + self.actors
                    );
                }
            }
        }
        if let Some((endpoint, security, _)) = self.bridge() {
            endpoint.check_scheme(security)?;
        }
        if self.config.lockstep.enabled && self.bridge().is_some() {
            bail!(
                "lockstep needs every actor on the learner's host: a round cannot wait on another host's actors through the bridge (run without --lockstep, or without remote actors)"
            );
        }
        Ok(())
    }
}

/// Runs one training run (or, on a host of actors, its part of one) to its end.
pub fn run(launch: &Launch, stop: &Stop) -> Result<Outcome> {
    let (ns, run_dir, config_file, node) = prepare(launch)?;
    let mut children = spawn_children(launch, &run_dir, &config_file)?;
    write_pids(&run_dir, &children);
    let mut status = Status::new(&node, &ns, &launch.config)?;
    let mut line = StatusLine::new();
    let started = Instant::now();
    let mut restarts = 0;
    let failure = loop {
        if let Some(reason) = time_to_stop(launch, stop, started) {
            tracing::info!("{reason}");
            break None;
        }
        if let Some(failure) = tend(launch, &node, &run_dir, &mut children, &mut restarts)? {
            break Some(failure);
        }
        if work_done(launch, &children) {
            tracing::info!("the run's work is done");
            break None;
        }
        status.poll()?;
        if learner_gone(launch, &status) {
            break None;
        }
        line.show(launch, &status, started.elapsed(), restarts);
        std::thread::sleep(Duration::from_millis(50));
    };
    line.finish();

    let forced = || Stop::signals() > 1;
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

/// Before the children start: the launch checked, no other run of this id, the run directory
/// and the resolved configuration every child reads, and the supervisor's node (with the
/// remains of an earlier, killed run of this id cleaned up: they would block the services).
fn prepare(launch: &Launch) -> Result<(RunNamespace, RunDir, PathBuf, Node<Ipc>)> {
    launch.check()?;
    let ns = RunNamespace::in_domain(&launch.run_id, launch.domain())?;
    check_not_running(&ns)?;
    let run_dir = RunDir::new(&launch.config.run.runs_dir, &launch.run_id);
    std::fs::create_dir_all(run_dir.root().join("logs")).context("creating the run directory")?;
    let config_file = run_dir.config_file();
    throng_shared::run::write_atomic(&config_file, launch.config.to_toml().as_bytes())
        .with_context(|| format!("writing {}", config_file.display()))?;
    let node = ns.node("supervisor")?;
    let cleaned = node.try_cleanup_dead_nodes().cleanups;
    if cleaned > 0 {
        tracing::info!("cleaned up {cleaned} dead node(s) of an earlier run with this id");
    }
    Ok((ns, run_dir, config_file, node))
}

/// Why the run stops now, if it does: a stop request or its duration.
fn time_to_stop(launch: &Launch, stop: &Stop, started: Instant) -> Option<&'static str> {
    if stop.requested() {
        Some("stop requested")
    } else if launch.duration.is_some_and(|d| started.elapsed() >= d) {
        Some("duration reached")
    } else {
        None
    }
}

/// Looks after the children: a crashed one is restarted (after its dead node is cleaned up),
/// counted in `restarts`. Returns why the run must end instead: a crash during a lockstep run
/// (a restarted process cannot rejoin its predecessor's round), or a child that keeps crashing.
fn tend(
    launch: &Launch,
    node: &Node<Ipc>,
    run_dir: &RunDir,
    children: &mut [Process],
    restarts: &mut u32,
) -> Result<Option<String>> {
    let mut any_crashed = false;
    let mut failure = None;
    for child in children.iter_mut() {
        match child.check()? {
            Check::Running | Check::Finished => {}
            Check::Crashed(status) if launch.config.lockstep.enabled => {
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
        return Ok(failure);
    }
    if any_crashed {
        // A dead child's iceoryx2 resources must go before its successor opens the services.
        let n = node.try_cleanup_dead_nodes().cleanups;
        tracing::info!("cleaned up {n} dead node(s)");
    }
    let mut restarted = false;
    for child in children.iter_mut().filter(|c| c.due_for_restart()) {
        child.restarts += 1;
        *restarts += 1;
        let extra = restart_args(child.role, child.restarts);
        child.start(&extra)?;
        restarted = true;
    }
    if restarted {
        write_pids(run_dir, children);
    }
    Ok(None)
}

/// Whether the run's work is done: a finished learner (`max_updates`, the last lockstep round)
/// or, outside a lockstep run of fixed rounds, a full set of finished actors.
fn work_done(launch: &Launch, children: &[Process]) -> bool {
    let lockstep = launch.config.lockstep.enabled && launch.config.lockstep.rounds > 0;
    let learner_done = children
        .iter()
        .any(|c| c.role == Role::Learner && c.finished.is_some());
    let actors_done = children
        .iter()
        .filter(|c| matches!(c.role, Role::Actor(_)))
        .all(|c| c.finished.is_some());
    learner_done || (actors_done && !lockstep)
}

/// On a host of actors: whether the learner's host has been silent for `link_silence`.
fn learner_gone(launch: &Launch, status: &Status) -> bool {
    let silence = Duration::from_secs_f64(launch.config.services.link_silence);
    let gone = matches!(launch.host, Host::Actors { .. })
        && status.learner_heard.is_some_and(|t| t.elapsed() >= silence);
    if gone {
        tracing::warn!(
            "nothing heard from the learner's host for {:.0} s: it is gone, stopping this host's actors",
            silence.as_secs_f64()
        );
    }
    gone
}

/// The live status line: a spinner's message on a terminal, else a line every 10 s.
struct StatusLine {
    bar: indicatif::ProgressBar,
    interactive: bool,
    printed: Instant,
}

impl StatusLine {
    fn new() -> Self {
        Self {
            bar: indicatif::ProgressBar::new_spinner(),
            interactive: std::io::IsTerminal::is_terminal(&std::io::stderr()),
            printed: Instant::now(),
        }
    }

    fn show(&mut self, launch: &Launch, status: &Status, elapsed: Duration, restarts: u32) {
        let mut line = status.line(elapsed, restarts);
        if let Some((_, Security::Insecure, _)) = launch.bridge() {
            line.push_str(" | link INSECURE (plain TCP)");
        }
        if self.interactive {
            self.bar.set_message(line);
            self.bar.tick();
        } else if self.printed.elapsed() >= Duration::from_secs(10) {
            self.printed = Instant::now();
            eprintln!("{line}");
        }
    }

    fn finish(&self) {
        self.bar.finish_and_clear();
    }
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
    let main = matches!(launch.host, Host::Main { .. });
    if main {
        let mut replay_args = common.clone();
        replay_args.extend(["--actors".into(), launch.all_actors().to_string()]);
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
    }
    let domain: Vec<String> = launch
        .domain()
        .map(|d| vec!["--domain".to_string(), d.to_string()])
        .unwrap_or_default();
    for i in launch.actor_ids() {
        let mut args = vec!["run".to_string()];
        args.extend(common.clone());
        args.extend([
            "--actor-id".into(),
            i.to_string(),
            "--actors".into(),
            launch.all_actors().to_string(),
        ]);
        args.extend(domain.clone());
        children.push(Process::new(
            Role::Actor(i),
            bin("actor"),
            args,
            log(&Role::Actor(i)),
        ));
    }
    if main && launch.config.learner.eval_interval > 0 && !launch.config.lockstep.enabled {
        let mut args = vec!["evaluate".to_string()];
        args.extend(common.clone());
        children.push(Process::new(
            Role::Evaluator,
            bin("actor"),
            args,
            log(&Role::Evaluator),
        ));
    }
    if let Some((endpoint, security, actors)) = launch.bridge() {
        let mut args = vec!["link".to_string()];
        args.extend(common);
        let (side, at) = match endpoint {
            Endpoint::Listen(e) => ("--listen", e),
            Endpoint::Connect(e) => ("--connect", e),
        };
        match security {
            Security::Tls(keys) => args.extend(["--keys".into(), keys.dir.display().to_string()]),
            Security::Insecure => args.push("--insecure".into()),
        }
        args.extend([
            side.to_string(),
            at,
            "--first-actor".into(),
            actors.start.to_string(),
            "--actors".into(),
            actors.len().to_string(),
        ]);
        args.extend(domain);
        children.push(Process::new(
            Role::Link,
            bin("supervisor"),
            args,
            log(&Role::Link),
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
    // The bridge goes last: remote actors' last batches and the learner's last weights cross it.
    let stages: [&dyn Fn(&Role) -> bool; 4] = [
        &|r| matches!(r, Role::Actor(_)),
        &|r| matches!(r, Role::Learner | Role::Evaluator),
        &|r| matches!(r, Role::ReplayServer),
        &|r| matches!(r, Role::Link),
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
    if let Some((_, security, _)) = launch.bridge() {
        let refused = read::<LinkReport>(run_dir, Role::Link).map_or(String::new(), |r| {
            format!(
                "; {} messages carried, refused: {} handshakes, {} for others' actor ids, {} forged and {} replayed weights, {} malformed",
                r.delivered,
                r.refused_handshakes,
                r.foreign_actor_ids,
                r.forged_weights,
                r.stale_weights,
                r.malformed
            )
        });
        println!("  link: {}{refused}", security.describe());
    }
    let actors: Vec<ActorReport> = launch
        .actor_ids()
        .filter_map(|i| read(run_dir, Role::Actor(i)))
        .collect();
    let versions: Vec<u64> = actors.iter().map(|r| r.weights_loaded).collect();
    let env_steps: u64 = actors.iter().map(|r| r.env_steps).sum();
    // Every actor process (restarted ones and earlier sessions too) kept a counter file.
    let (sent, processes) = run_dir.transitions_sent();
    if let Host::Actors { .. } = launch.host {
        println!(
            "  transitions: {sent} sent by {processes} actor process(es) of this host (the learner host's replay server counts what arrived and what was lost)"
        );
        println!(
            "  env steps of the last actor processes: {env_steps}; weight versions loaded: {versions:?}"
        );
        println!(
            "  restarts: {restarts}; shared-memory files left: {}",
            leftovers.len()
        );
        println!("  files: {}", run_dir.root().display());
        return;
    }
    let remote = launch.all_actors() - launch.actors;
    if let Some(replay) = read::<ReplayReport>(run_dir, Role::ReplayServer)
        && remote > 0
    {
        println!(
            "  transitions: {sent} sent by this host's {} actor(s) ({remote} remote actors count theirs on their hosts), {} received from all, {} stored, {} lost (seen by the replay server as gaps)",
            launch.actors, replay.received, replay.inserted, replay.lost,
        );
    } else if let Some(replay) = read::<ReplayReport>(run_dir, Role::ReplayServer) {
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

/// `bin_dir`, or the directory of the running binary: where the actor, learner, replay-server
/// and supervisor binaries are.
pub fn bin_dir_or_own(bin_dir: Option<PathBuf>) -> Result<PathBuf> {
    match bin_dir {
        Some(dir) => Ok(dir),
        None => std::env::current_exe()
            .context("locating the running binary")?
            .parent()
            .map(PathBuf::from)
            .context("the running binary has no directory"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn launch(host: Host, lockstep: bool) -> Result<Launch> {
        let mut config = Config::load(None, &[])?;
        config.lockstep.enabled = lockstep;
        Ok(Launch {
            config,
            run_id: "check".into(),
            actors: 2,
            host,
            duration: None,
            bin_dir: PathBuf::new(),
        })
    }

    #[test]
    fn what_cannot_work_across_hosts_is_refused_with_a_reason() -> Result<()> {
        let end = |endpoint: &str| LinkEnd {
            endpoint: endpoint.into(),
            security: Security::Insecure,
        };
        let remote = |listen: Option<&str>| Host::Main {
            remote_actors: 2,
            listen: listen.map(end),
        };
        let message = |l: Launch| l.check().err().map(|e| e.to_string()).unwrap_or_default();
        assert!(message(launch(remote(None), false)?).contains("--listen"));
        assert!(message(launch(remote(Some("tcp/127.0.0.1:7447")), true)?).contains("lockstep"));
        launch(remote(Some("tcp/127.0.0.1:7447")), false)?.check()?;
        let actors = |first: u32, all: u32| Host::Actors {
            first,
            all,
            connect: end("tcp/127.0.0.1:7447"),
            domain: "actors".into(),
        };
        assert!(message(launch(actors(3, 4), false)?).contains("not among"));
        let ok = launch(actors(2, 4), false)?;
        ok.check()?;
        assert_eq!(ok.actor_ids(), 2..4);
        Ok(())
    }
}
