//! The supervisor with real processes: crashes and restarts, Ctrl-C, lockstep reproducibility,
//! and two runs side by side.

use std::path::Path;
use std::time::{Duration, Instant};

use serde_json::Value;
use throng_shared::run::{ActorReport, LearnerReport, Record, ReplayReport, Role, WallClock};
use throng_shared::wire::TRANSITIONS_PER_BATCH;
use throng_tests::{Proc, SMALL, TestRun, wait_until};

/// SMALL, with frequent checkpoints and snapshots so crashes lose little.
fn config() -> String {
    SMALL
        .replace("checkpoint_interval = 1000000", "checkpoint_interval = 40")
        .replace(
            "snapshot = false",
            "snapshot = true\nsnapshot_interval = 1.0",
        )
}

fn supervisor(run: &TestRun, extra: &[&str]) -> Proc {
    let mut args = vec!["run", "--actors", "2"];
    args.extend_from_slice(extra);
    run.spawn("supervisor", &args, "supervisor")
}

fn pids(run: &TestRun) -> Value {
    std::fs::read_to_string(run.run_dir().join("processes.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(Value::Null)
}

fn updates(run: &TestRun) -> u64 {
    run.learner_updates()
}

fn kill9(pid: u64) {
    // SAFETY: kill(2) on a pid the supervisor reported as its child.
    unsafe {
        libc::kill(pid as libc::pid_t, libc::SIGKILL);
    }
}

fn stop(run: &TestRun, mut sup: Proc) {
    sup.interrupt();
    assert!(
        run.shm_files().is_empty(),
        "left in /dev/shm: {:?}",
        run.shm_files()
    );
}

/// Checkpoint directories with their DONE marker.
fn complete_checkpoints(run: &TestRun) -> usize {
    std::fs::read_dir(run.run_dir().join("checkpoints"))
        .map(|d| {
            d.flatten()
                .filter(|e| e.path().join("DONE").exists())
                .count()
        })
        .unwrap_or(0)
}

fn log_of(run: &TestRun, role: &str) -> String {
    std::fs::read_to_string(run.run_dir().join("logs").join(format!("{role}.log")))
        .unwrap_or_default()
}

#[test]
fn a_killed_actor_is_restarted_quickly_and_waits_for_weights() {
    let run = TestRun::new("sup-actor", &config());
    let sup = supervisor(&run, &[]);
    assert!(
        wait_until(Duration::from_secs(180), || updates(&run) >= 40),
        "no progress:\n{}",
        sup.log_text()
    );
    let old = pids(&run)["actor-0"].as_u64().expect("actor-0 pid");
    let starts = run.actor_starts(0);
    kill9(old);
    let killed = Instant::now();
    assert!(
        wait_until(Duration::from_secs(10), || pids(&run)["actor-0"]
            .as_u64()
            .is_some_and(|p| p != old)),
        "actor-0 was not restarted:\n{}",
        sup.log_text()
    );
    let restart_time = killed.elapsed();
    assert!(
        restart_time < Duration::from_secs(2),
        "restart took {restart_time:?}"
    );
    // The restarted actor waits for weights before acting: it logs both, in that order.
    assert!(
        wait_until(Duration::from_secs(120), || run.actor_acts_after(0, starts)),
        "{}",
        log_of(&run, "actor-0")
    );
    // Counted from when it acts: the learner can make updates on what the buffer holds
    // while the restarted actor still waits.
    let before = updates(&run);
    assert!(
        wait_until(Duration::from_secs(120), || updates(&run) >= before + 40),
        "the learner stopped updating after the kill"
    );
    stop(&run, sup);
    let report = run.report::<ActorReport>(Role::Actor(0));
    assert!(report.weights_loaded >= 1);
    assert!(report.transitions_sent > 0);
}

#[test]
fn a_killed_learner_resumes_from_its_checkpoint() {
    // Checkpoints by time alone (every 2 s; none by update count): a learner killed before
    // any update-count checkpoint still resumes from one.
    let toml = config()
        .replace("checkpoint_interval = 40", "checkpoint_interval = 1000000")
        .replace("[learner]\n", "[learner]\ncheckpoint_seconds = 2.0\n");
    let run = TestRun::new("sup-learner", &toml);
    let sup = supervisor(&run, &[]);
    assert!(
        wait_until(Duration::from_secs(180), || updates(&run) >= 100
            && complete_checkpoints(&run) > 0),
        "no progress:\n{}",
        sup.log_text()
    );
    let old = pids(&run)["learner"].as_u64().expect("learner pid");
    kill9(old);
    assert!(wait_until(Duration::from_secs(30), || {
        pids(&run)["learner"].as_u64().is_some_and(|p| p != old)
    }));
    // The killed learner writes no more metrics: what they show now is where it stopped.
    let at_kill = updates(&run);
    assert!(
        wait_until(Duration::from_secs(120), || log_of(&run, "learner")
            .contains("resumed")),
        "{}",
        log_of(&run, "learner")
    );
    assert!(
        wait_until(Duration::from_secs(120), || updates(&run) > at_kill),
        "the resumed learner did not get past {at_kill} updates:\n{}",
        log_of(&run, "learner")
    );
    stop(&run, sup);
    let report = run.report::<LearnerReport>(Role::Learner);
    let resumed_from = report.resumed_from;
    assert!(resumed_from >= 40, "resumed from {resumed_from}");
    assert!(report.updates > resumed_from, "its counter continued");
}

#[test]
fn a_killed_replay_server_restores_its_snapshot_and_every_transition_is_accounted_for() {
    let run = TestRun::new("sup-replay", &config());
    let sup = supervisor(&run, &[]);
    assert!(
        wait_until(Duration::from_secs(180), || updates(&run) >= 40),
        "no progress:\n{}",
        sup.log_text()
    );
    assert!(wait_until(Duration::from_secs(30), || run
        .run_dir()
        .join("replay")
        .join("DONE")
        .exists()));
    // Killed while it rewrites its periodic snapshot (the temporary file exists): the previous
    // complete snapshot must survive (it used to be invalidated before the write began).
    let old = pids(&run)["replay-server"].as_u64().expect("replay pid");
    let temporary = run.run_dir().join("replay").join(".snapshot.tmp");
    let deadline = Instant::now() + Duration::from_secs(60);
    while !temporary.exists() {
        assert!(Instant::now() < deadline, "no snapshot write seen");
        std::thread::sleep(Duration::from_micros(200));
    }
    kill9(old);
    assert!(wait_until(Duration::from_secs(30), || {
        pids(&run)["replay-server"]
            .as_u64()
            .is_some_and(|p| p != old)
    }));
    assert!(
        wait_until(Duration::from_secs(60), || log_of(&run, "replay-server")
            .contains("restored the replay snapshot")),
        "{}",
        log_of(&run, "replay-server")
    );
    assert!(!log_of(&run, "replay-server").contains("refusing"));
    let before = updates(&run);
    assert!(
        wait_until(Duration::from_secs(120), || updates(&run) >= before + 20),
        "no progress after the restart"
    );
    stop(&run, sup);
    let sent = run.transitions_sent(2);
    let replay = run.report::<ReplayReport>(Role::ReplayServer);
    let rejected: u64 = replay.rejected.iter().sum();
    let stored = replay.inserted + rejected;
    let dropped = replay.lost;
    assert_eq!(
        sent,
        stored + dropped,
        "sent {sent} = stored {stored} + dropped {dropped}"
    );
    // While no replay server listened the actors held their batches and then waited: only
    // what the dead server had in its inbox (each actor's subscriber buffer and the batches it
    // had borrowed) may be lost.
    let services = throng_shared::Config::default().services;
    let inbox = 2 * 2 * services.transitions_buffer as u64 * TRANSITIONS_PER_BATCH as u64;
    assert!(
        dropped <= inbox,
        "{dropped} of {sent} transitions lost, more than the dead server's inbox ({inbox})"
    );
}

#[test]
fn ctrl_c_stops_everything_cleanly_with_a_checkpoint_and_a_snapshot() {
    let run = TestRun::new("sup-ctrlc", &config());
    let sup = supervisor(&run, &[]);
    assert!(
        wait_until(Duration::from_secs(180), || updates(&run) >= 20),
        "no progress:\n{}",
        sup.log_text()
    );
    stop(&run, sup);
    for role in ["replay-server", "learner", "actor-0", "actor-1"] {
        assert!(
            run.run_dir()
                .join("reports")
                .join(format!("{role}.json"))
                .exists(),
            "{role} did not finish"
        );
    }
    assert!(run.run_dir().join("replay").join("DONE").exists());
    let checkpoints: Vec<_> = std::fs::read_dir(run.run_dir().join("checkpoints"))
        .unwrap()
        .collect();
    assert!(
        checkpoints
            .iter()
            .flatten()
            .any(|d| d.path().join("DONE").exists())
    );
}

/// metrics.jsonl without its wall-clock figures, a line per record.
fn deterministic_metrics(run: &TestRun) -> Vec<String> {
    run.metrics()
        .into_iter()
        .map(|mut r| {
            if let Record::Learner(l) = &mut r {
                l.wall = WallClock::default();
            }
            serde_json::to_string(&r).expect("a record serializes")
        })
        .collect()
}

fn final_manifest(run_dir: &Path) -> String {
    let mut dirs: Vec<_> = std::fs::read_dir(run_dir.join("checkpoints"))
        .unwrap()
        .flatten()
        .map(|d| d.path())
        .collect();
    dirs.sort();
    std::fs::read_to_string(dirs.last().expect("a checkpoint").join("MANIFEST")).unwrap()
}

fn lockstep_run(name: &str, seed: u64) -> (Vec<String>, String) {
    let toml = format!(
        "{}\n[lockstep]\nsteps_per_round = 200\nupdates_per_round = 8\nrounds = 3\n",
        SMALL.replace("min_size = 200", "min_size = 150")
    );
    let run = TestRun::new(name, &toml);
    let mut sup = supervisor(&run, &["--lockstep", "--seed", &seed.to_string()]);
    let status = sup.wait(Duration::from_secs(300));
    assert!(status.success(), "{}", sup.log_text());
    assert!(run.shm_files().is_empty());
    (deterministic_metrics(&run), final_manifest(&run.run_dir()))
}

#[test]
fn lockstep_runs_with_one_seed_are_byte_identical_and_another_seed_differs() {
    // One after another in the same place (run id and runs_dir are part of the resolved
    // config a checkpoint holds), so only the seed can tell them apart.
    let (metrics_a, manifest_a) = lockstep_run("lock", 7);
    let (metrics_b, manifest_b) = lockstep_run("lock", 7);
    let (metrics_c, manifest_c) = lockstep_run("lock", 8);
    assert!(
        metrics_a.iter().any(|r| r.contains(r#""kind":"learner""#)),
        "no learner record"
    );
    let text = |m: &Vec<String>| m.join("\n");
    assert_eq!(
        text(&metrics_a),
        text(&metrics_b),
        "same seed, same metrics"
    );
    assert_eq!(
        manifest_a, manifest_b,
        "same seed, same final checkpoint (every file's checksum)"
    );
    assert_ne!(
        text(&metrics_a),
        text(&metrics_c),
        "another seed, other metrics"
    );
    assert_ne!(manifest_a, manifest_c);
}

/// The digests of README's `--lockstep --seed 7` (2 actors, 8 rounds) with each algorithm's
/// recipe: its metrics without wall-clock figures, and its final checkpoint's networks and
/// optimizer state (the other files hold the run's directory). The learner's redesign (issue 36)
/// must give the same bytes; a change meant to alter training records the new digest here and
/// says why. burn picks its SIMD kernels by the CPU's features at run time, so another kind of
/// CPU may give other bytes: one digest per kind, and a kind without one is reported (with its
/// digests, to record), not checked. Recorded on an AMD EPYC (2026-12-22).
const LOCKSTEP_DIGESTS: [(&str, &str, u64); 3] = [
    (
        "default.toml",
        "x86-64 without AVX-512",
        0xdd0f_f1fa_2333_6dfa,
    ),
    ("ddpg.toml", "x86-64 without AVX-512", 0xdac8_cae8_7dd5_827f),
    ("td3.toml", "x86-64 without AVX-512", 0xfe5e_0009_1d02_c1a6),
];

/// This CPU's kind, as [`LOCKSTEP_DIGESTS`] names them.
fn cpu_kind() -> &'static str {
    if std::arch::is_x86_feature_detected!("avx512f") {
        "x86-64 with AVX-512"
    } else {
        "x86-64 without AVX-512"
    }
}

/// The digest of the lockstep run of `recipe` (a file of deploy/configs/, laid over the
/// defaults), seed 7.
fn lockstep_digest(recipe: &str) -> u64 {
    let toml = match recipe {
        "default.toml" => String::new(),
        _ => {
            let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/configs");
            std::fs::read_to_string(path.join(recipe)).expect("the recipe")
        }
    };
    let run = TestRun::new(
        &format!("lock-{}", recipe.trim_end_matches(".toml")),
        &format!("{toml}\n[lockstep]\nrounds = 8\n"),
    );
    let mut sup = supervisor(&run, &["--lockstep", "--seed", "7"]);
    let status = sup.wait(Duration::from_secs(600));
    assert!(status.success(), "{}", sup.log_text());
    let metrics = deterministic_metrics(&run);
    assert!(
        metrics.iter().any(|r| r.contains(r#""kind":"learner""#)),
        "no learner record"
    );
    let manifest: Vec<Value> =
        serde_json::from_str(&final_manifest(&run.run_dir())).expect("a MANIFEST");
    let mut text = metrics.join("\n");
    for file in manifest {
        let name = file["name"].as_str().unwrap_or("");
        if name.ends_with(".bpk") || name.ends_with(".state") {
            text.push_str(&format!("\n{name} {} {}", file["len"], file["checksum"]));
        }
    }
    throng_shared::checksum::checksum(text.as_bytes())
}

#[test]
fn the_readme_lockstep_run_of_seed_7_gives_its_recorded_bytes_for_every_algorithm() {
    let kind = cpu_kind();
    let mut changed = Vec::new();
    for (recipe, _, recorded) in LOCKSTEP_DIGESTS.iter().filter(|(_, k, _)| *k == kind) {
        let digest = lockstep_digest(recipe);
        if digest != *recorded {
            changed.push(format!("{recipe}: {digest:#x}, recorded {recorded:#x}"));
        }
    }
    if !LOCKSTEP_DIGESTS.iter().any(|(_, k, _)| *k == kind) {
        eprintln!("NOT CHECKED: no lockstep digest recorded for {kind}");
        for recipe in ["default.toml", "ddpg.toml", "td3.toml"] {
            eprintln!("  {recipe}: {:#x} on this machine", lockstep_digest(recipe));
        }
    }
    assert!(
        changed.is_empty(),
        "the lockstep runs of seed 7 changed on {kind}: {changed:?}"
    );
}

#[test]
fn the_readme_lockstep_command_keeps_completing_rounds() {
    // README's `--lockstep --seed 7` with the default configuration. The replay server's rate
    // limiter used to hold the actors' batches back while the learner waited for the round:
    // the run stalled after 9 rounds (160 updates) until its duration ended.
    let run = TestRun::new("lock-readme", "");
    let sup = supervisor(&run, &["--lockstep", "--seed", "7", "--duration", "600"]);
    let rounds = |run: &TestRun| {
        run.metrics()
            .iter()
            .filter(|r| matches!(r, Record::Learner(_)))
            .count()
    };
    assert!(
        wait_until(Duration::from_secs(400), || updates(&run) >= 32 * 20),
        "lockstep stalled at {} rounds, {} updates:\n{}",
        rounds(&run),
        updates(&run),
        sup.log_text()
    );
    assert!(rounds(&run) >= 20, "{} rounds", rounds(&run));
    // The status line shows the learner's real count, not 0.
    assert!(
        wait_until(Duration::from_secs(30), || {
            sup.log_text()
                .lines()
                .any(|l| l.contains("| updates ") && !l.contains("| updates 0 "))
        }),
        "{}",
        sup.log_text()
    );
    stop(&run, sup);
}

/// What "at once" means for a run that cannot go on: ended within this of the crash.
const AT_ONCE: Duration = Duration::from_secs(15);

#[test]
fn a_crash_inside_a_lockstep_run_ends_it_at_once_naming_the_process() {
    let toml = format!(
        "{}\n[lockstep]\nsteps_per_round = 200\nupdates_per_round = 8\nrounds = 100000\n",
        SMALL.replace("min_size = 200", "min_size = 150")
    );
    let run = TestRun::new("lock-crash", &toml);
    let mut sup = supervisor(&run, &["--lockstep", "--seed", "3", "--duration", "600"]);
    assert!(
        wait_until(Duration::from_secs(180), || updates(&run) >= 16),
        "no progress:\n{}",
        sup.log_text()
    );
    let killed = Instant::now();
    kill9(pids(&run)["actor-1"].as_u64().expect("actor-1 pid"));
    let status = sup.wait(Duration::from_secs(60));
    assert!(!status.success(), "the run must fail: {}", sup.log_text());
    // "At once" (RELIABILITY.md): the supervisor notices the exit on its next poll and stops the
    // others in order, within AT_ONCE; the wait above gives up only at 60 s.
    assert!(
        killed.elapsed() < AT_ONCE,
        "it waited {:?}",
        killed.elapsed()
    );
    let log = sup.log_text();
    assert!(
        log.contains("actor-1 exited") && log.contains("lockstep"),
        "{log}"
    );
    assert!(run.shm_files().is_empty(), "{:?}", run.shm_files());
}

#[test]
fn ending_a_run_leaves_a_run_whose_id_extends_its_id_alone() {
    // Run `iso-<pid>` and run `iso-<pid>_x`: cleanup by the prefix `throng_iso-<pid>_` used to
    // delete the second run's shared memory when the first ended.
    let first = TestRun::new("iso", &config());
    let second = TestRun::with_id(format!("{}_x", first.run_id), &config());
    let a = supervisor(&first, &["--duration", "15"]);
    let b = supervisor(&second, &[]);
    assert!(wait_until(Duration::from_secs(120), || updates(&first) > 0
        && updates(&second) > 0));
    let mut a = a;
    assert!(
        a.wait(Duration::from_secs(120)).success(),
        "{}",
        a.log_text()
    );
    assert!(first.shm_files().is_empty());
    assert!(
        !second.shm_files().is_empty(),
        "the second run's shared memory went with the first run"
    );
    // The second run still works: a killed actor comes back and delivers again.
    let old = pids(&second)["actor-0"].as_u64().expect("actor-0 pid");
    let starts = second.actor_starts(0);
    kill9(old);
    assert!(wait_until(Duration::from_secs(30), || {
        pids(&second)["actor-0"].as_u64().is_some_and(|p| p != old)
    }));
    assert!(wait_until(Duration::from_secs(120), || {
        second.actor_acts_after(0, starts)
    }));
    let before = updates(&second);
    assert!(wait_until(Duration::from_secs(120), || updates(&second) >= before + 40));
    stop(&second, b);
    let report = second.report::<ActorReport>(Role::Actor(0));
    assert!(
        report.transitions_sent > 0,
        "the restarted actor delivered nothing: {report:?}"
    );
}

#[test]
fn two_runs_side_by_side_do_not_see_each_other_and_a_duplicate_id_is_refused() {
    let first = TestRun::new("side-a", &config());
    let second = TestRun::new("side-b", &config());
    let a = supervisor(&first, &["--duration", "25"]);
    let b = supervisor(&second, &["--duration", "25"]);
    // The same id as a running run is refused.
    assert!(wait_until(Duration::from_secs(60), || updates(&first) > 0));
    let mut dup = first.spawn("supervisor", &["run", "--actors", "1"], "duplicate");
    let status = dup.wait(Duration::from_secs(60));
    assert!(!status.success());
    assert!(
        dup.log_text().contains("already running"),
        "{}",
        dup.log_text()
    );
    for (run, mut sup) in [(&first, a), (&second, b)] {
        let status = sup.wait(Duration::from_secs(180));
        assert!(status.success(), "{}", sup.log_text());
        let sent = run.transitions_sent(2);
        let replay = run.report::<ReplayReport>(Role::ReplayServer);
        assert_eq!(
            replay.received, sent,
            "{}: transition counts add up",
            run.run_id
        );
        assert_eq!(replay.lost, 0);
        assert!(run.shm_files().is_empty());
    }
}
