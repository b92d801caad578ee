//! Harness for throng's end-to-end tests: they start the real binaries as separate processes
//! (built by `cargo test --workspace` beside the test executables) in a run of their own, and
//! read what the processes report.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use throng_shared::run::{ActorReport, Record, Report, Role, RunDir, read_metrics};

/// The directory holding the workspace's binaries for this test build (`target/<profile>`).
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("the test executable has a path");
    // target/<profile>/deps/<test> → target/<profile>
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("the test executable lives in target/<profile>/deps")
        .to_path_buf();
    for name in [
        "actor",
        "learner",
        "replay-server",
        "supervisor",
        "experiments",
    ] {
        assert!(
            dir.join(name).is_file(),
            "{} is missing: run the tests with `cargo test --workspace`, which builds every binary",
            dir.join(name).display()
        );
    }
    dir
}

/// One end-to-end run: its id, directory and configuration file.
pub struct TestRun {
    /// The run id (unique per test and process).
    pub run_id: String,
    /// Temporary directory holding the config, the runs/ directory and the logs.
    pub dir: PathBuf,
    /// The configuration file every process reads.
    pub config: PathBuf,
}

impl TestRun {
    /// A run named after `name`, configured by `toml` (laid over the defaults; `runs_dir` is
    /// set to the run's temporary directory).
    pub fn new(name: &str, toml: &str) -> Self {
        Self::with_id(format!("{name}-{}", std::process::id()), toml)
    }

    /// A run with exactly the id `run_id` (see [`TestRun::new`]).
    pub fn with_id(run_id: String, toml: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("throng-e2e-{run_id}"));
        Self::in_dir(dir, run_id, toml)
    }

    /// The same run as seen from another host named `host`: the same id and configuration, its
    /// own directory (and so its own `runs/`).
    pub fn on_host(&self, host: &str, toml: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("throng-e2e-{}-{host}", self.run_id));
        Self::in_dir(dir, self.run_id.clone(), toml)
    }

    fn in_dir(dir: PathBuf, run_id: String, toml: &str) -> Self {
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("creating the test directory");
        let config = dir.join("config.toml");
        let runs_dir = format!("runs_dir = \"{}\"\n", dir.join("runs").display());
        // A [run] table may appear once: join it if the caller has one.
        let text = if toml.contains("[run]\n") {
            toml.replacen("[run]\n", &format!("[run]\n{runs_dir}"), 1)
        } else {
            format!("{toml}\n[run]\n{runs_dir}")
        };
        std::fs::write(&config, text).expect("writing the test config");
        Self {
            run_id,
            dir,
            config,
        }
    }

    /// `runs/<run-id>/`.
    pub fn run_dir(&self) -> PathBuf {
        self.dir.join("runs").join(&self.run_id)
    }

    /// Starts `binary args` with the run's id and config, logging to `<dir>/<log>.log`.
    pub fn spawn(&self, binary: &str, args: &[&str], log: &str) -> Proc {
        let log_path = self.dir.join(format!("{log}.log"));
        let file = std::fs::File::create(&log_path).expect("creating a log");
        let err = file.try_clone().expect("duplicating a log handle");
        let mut command = Command::new(bin_dir().join(binary));
        command.args(args);
        if binary != "supervisor" || args.first() == Some(&"run") {
            command.args([
                "--run-id",
                &self.run_id,
                "--config",
                self.config.to_str().expect("utf-8 path"),
            ]);
        }
        let child = command
            .stdin(Stdio::null())
            .stdout(file)
            .stderr(err)
            .spawn()
            .unwrap_or_else(|e| panic!("starting {binary}: {e}"));
        Proc {
            child,
            log: log_path,
        }
    }

    /// The report the process in `role` wrote at exit.
    pub fn report<T: Report>(&self, role: Role) -> T {
        RunDir::new(&self.dir.join("runs"), &self.run_id)
            .read_report(role)
            .unwrap_or_else(|e| panic!("{e}"))
    }

    /// Transitions the run's actors `0..actors` sent, by their reports.
    pub fn transitions_sent(&self, actors: u32) -> u64 {
        (0..actors)
            .map(|i| self.report::<ActorReport>(Role::Actor(i)).transitions_sent)
            .sum()
    }

    /// Whether actor `actor` of this run, since its last start, has waited for weights and
    /// then begun acting (its log holds both, in that order).
    pub fn actor_acts(&self, actor: u32) -> bool {
        self.actor_acts_after(actor, 0)
    }

    /// How many times actor `actor`'s processes have started (each logs that it waits for
    /// weights); a restarted actor's process appends to its predecessor's log.
    pub fn actor_starts(&self, actor: u32) -> usize {
        self.actor_log(actor).matches("waiting for weights").count()
    }

    /// Whether a process of actor `actor` started after the first `starts` and has acted, as
    /// [`TestRun::actor_acts`] for the newest process.
    pub fn actor_acts_after(&self, actor: u32, starts: usize) -> bool {
        let log = self.actor_log(actor);
        log.matches("waiting for weights").count() > starts
            && log
                .rfind("waiting for weights")
                .is_some_and(|start| log[start..].contains("acting"))
    }

    fn actor_log(&self, actor: u32) -> String {
        std::fs::read_to_string(self.run_dir().join(format!("logs/actor-{actor}.log")))
            .unwrap_or_default()
    }

    /// The records of `metrics.jsonl` (none before the learner writes it; a line cut short
    /// is skipped).
    pub fn metrics(&self) -> Vec<Record> {
        read_metrics(&self.run_dir().join("metrics.jsonl")).map_or_else(|_| Vec::new(), |(r, _)| r)
    }

    /// The learner's update count in its newest record (0 before the first).
    pub fn learner_updates(&self) -> u64 {
        self.metrics()
            .iter()
            .filter_map(|r| match r {
                Record::Learner(l) => Some(l.updates),
                _ => None,
            })
            .max()
            .unwrap_or(0)
    }

    /// Files in /dev/shm with the run's iceoryx2 prefix.
    pub fn shm_files(&self) -> Vec<PathBuf> {
        let ns = throng_shared::services::RunNamespace::new(&self.run_id)
            .expect("test run ids are usable");
        throng_shared::services::shm_files(&ns)
    }
}

impl Drop for TestRun {
    fn drop(&mut self) {
        if !std::thread::panicking() && std::env::var_os("THRONG_KEEP_TEST_DIRS").is_none() {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// A started process.
pub struct Proc {
    /// The child.
    pub child: Child,
    /// Its log file.
    pub log: PathBuf,
}

impl Proc {
    /// Sends `signal`.
    pub fn signal(&self, signal: i32) {
        // SAFETY: kill(2) on our own unreaped child's pid.
        unsafe {
            libc::kill(self.child.id() as libc::pid_t, signal);
        }
    }

    /// Waits up to `timeout` for the exit; kills it and panics (showing its log) on timeout.
    pub fn wait(&mut self, timeout: Duration) -> ExitStatus {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = self.child.try_wait().expect("waiting for a child") {
                return status;
            }
            if Instant::now() >= deadline {
                let _ = self.child.kill();
                let _ = self.child.wait();
                panic!(
                    "{} did not exit in time; its log:\n{}",
                    self.log.display(),
                    self.log_text()
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Ctrl-C: SIGINT, then up to 120 s for the exit, which must be a success.
    pub fn interrupt(&mut self) {
        self.signal(libc::SIGINT);
        let status = self.wait(Duration::from_secs(120));
        assert!(
            status.success(),
            "{} failed: {status}\n{}",
            self.log.display(),
            self.log_text()
        );
    }

    /// Its log so far.
    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Waits until `condition` holds, up to `timeout`; returns whether it did.
pub fn wait_until(timeout: Duration, mut condition: impl FnMut() -> bool) -> bool {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if condition() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    condition()
}

/// A small, fast configuration for end-to-end runs (laid over the defaults).
pub const SMALL: &str = r#"
[scenario]
pedestrians = 2
[laser]
fov_deg = 180.0
resolution_deg = 2.0
[network]
conv_channels = [4, 8]
conv_kernels = [5, 3]
conv_strides = [2, 2]
hidden = [32]
[dqn]
batch_size = 32
target_update_interval = 50
[actor_critic]
batch_size = 32
[actor]
envs = 2
weights_poll_steps = 5
[replay]
capacity = 20000
min_size = 200
samples_per_insert = 0.0
snapshot = false
[learner]
publish_interval = 5
report_interval = 1.0
checkpoint_interval = 1000000
eval_interval = 0
[curriculum]
stages = []
"#;
