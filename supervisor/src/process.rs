//! The run's child processes: how each is started, watched, restarted and stopped.
//!
//! Children run in their own process group, so a Ctrl-C in the terminal reaches only the
//! supervisor, which then stops them in order; and each asks the kernel to send it SIGTERM if
//! the supervisor dies, so nothing outlives a killed supervisor. Every child is reaped
//! (`waitpid` through `try_wait`): iceoryx2 can only clean up a dead process's resources once
//! it is no longer a zombie.

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use throng_shared::run::Role;

/// Consecutive quick crashes after which a child is not restarted again.
pub const RESTART_LIMIT: u32 = 5;
/// A child that ran this long before crashing resets its backoff.
const STABLE_AFTER: Duration = Duration::from_secs(30);

/// A child and its history.
pub struct Process {
    /// Its role.
    pub role: Role,
    program: PathBuf,
    args: Vec<String>,
    log: PathBuf,
    child: Option<Child>,
    started: Instant,
    /// Restarts so far.
    pub restarts: u32,
    quick_crashes: u32,
    restart_at: Option<Instant>,
    /// The exit status once it ended for good.
    pub finished: Option<ExitStatus>,
}

/// What a check of a child found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Check {
    /// Running (or waiting for its restart time).
    Running,
    /// Ended on its own with status 0.
    Finished,
    /// Crashed and will be restarted.
    Crashed(ExitStatus),
    /// Crashed too often; not restarted.
    GaveUp(ExitStatus),
}

impl Process {
    /// A child running `program args`, its output appended to `log`.
    pub fn new(role: Role, program: PathBuf, args: Vec<String>, log: PathBuf) -> Self {
        Self {
            role,
            program,
            args,
            log,
            child: None,
            started: Instant::now(),
            restarts: 0,
            quick_crashes: 0,
            restart_at: None,
            finished: None,
        }
    }

    /// Starts it (again), with `extra` arguments added for this start.
    pub fn start(&mut self, extra: &[String]) -> Result<()> {
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.log)
            .with_context(|| format!("opening {}", self.log.display()))?;
        let err = log.try_clone().context("duplicating the log handle")?;
        let mut command = Command::new(&self.program);
        command
            .args(&self.args)
            .args(extra)
            .stdin(Stdio::null())
            .stdout(log)
            .stderr(err)
            .process_group(0);
        // SAFETY: the closure runs in the child between fork and exec and only calls prctl,
        // which is async-signal-safe; it touches no memory of the parent.
        unsafe {
            command.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let child = command
            .spawn()
            .with_context(|| format!("starting {} ({})", self.role, self.program.display()))?;
        tracing::info!(pid = child.id(), "started {}", self.role);
        self.child = Some(child);
        self.started = Instant::now();
        self.restart_at = None;
        Ok(())
    }

    /// The pid while it runs.
    pub fn pid(&self) -> Option<u32> {
        self.child.as_ref().map(Child::id)
    }

    /// Whether it is running now.
    pub fn running(&self) -> bool {
        self.child.is_some()
    }

    /// Reaps it if it ended, deciding what that means.
    pub fn check(&mut self) -> Result<Check> {
        let Some(child) = self.child.as_mut() else {
            return Ok(if self.finished.is_some() {
                Check::Finished
            } else {
                Check::Running
            });
        };
        let Some(status) = child.try_wait().context("waiting for a child")? else {
            return Ok(Check::Running);
        };
        self.child = None;
        if status.success() {
            self.finished = Some(status);
            return Ok(Check::Finished);
        }
        if self.started.elapsed() >= STABLE_AFTER {
            self.quick_crashes = 0;
        }
        self.quick_crashes += 1;
        if self.quick_crashes > RESTART_LIMIT {
            self.finished = Some(status);
            return Ok(Check::GaveUp(status));
        }
        // 100 ms, 200 ms, 400 ms, ... capped at 5 s.
        let backoff = Duration::from_millis(100 << (self.quick_crashes - 1).min(6))
            .min(Duration::from_secs(5));
        self.restart_at = Some(Instant::now() + backoff);
        Ok(Check::Crashed(status))
    }

    /// Whether a crashed child's backoff has passed.
    pub fn due_for_restart(&self) -> bool {
        self.child.is_none()
            && self.finished.is_none()
            && self.restart_at.is_some_and(|t| Instant::now() >= t)
    }

    /// Sends `signal` to it, if it runs.
    pub fn signal(&self, signal: libc::c_int) {
        if let Some(pid) = self.pid() {
            // SAFETY: kill(2) on the pid of our own unreaped child cannot hit another process.
            unsafe {
                libc::kill(pid as libc::pid_t, signal);
            }
        }
    }

    /// Waits up to `timeout` for it to exit, then kills it; returns its status.
    pub fn wait_or_kill(
        &mut self,
        timeout: Duration,
        forced: impl Fn() -> bool,
    ) -> Result<Option<ExitStatus>> {
        let Some(child) = self.child.as_mut() else {
            return Ok(self.finished);
        };
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = child.try_wait().context("waiting for a child")? {
                self.child = None;
                self.finished = Some(status);
                return Ok(Some(status));
            }
            if Instant::now() >= deadline || forced() {
                tracing::warn!("{} did not stop in time: killing it", self.role);
                let _ = child.kill();
                let status = child.wait().context("reaping a killed child")?;
                self.child = None;
                self.finished = Some(status);
                return Ok(Some(status));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Its log file.
    pub fn log(&self) -> &Path {
        &self.log
    }
}
