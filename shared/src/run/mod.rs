//! The files a run leaves under `runs/<run-id>/`, and the one way throng writes a file that must
//! survive a crash (temporary file, fsync, rename).
//!
//! ```text
//! runs/<run-id>/config.toml        the resolved configuration
//! runs/<run-id>/metrics.jsonl      one record per learner report and per episode
//! runs/<run-id>/checkpoints/<n>/   learner checkpoints (DONE marks a complete one)
//! runs/<run-id>/replay/            the replay snapshot
//! runs/<run-id>/reports/<p>.json   each process's final counters
//! runs/<run-id>/reports/actor-<i>.<pid>.sent
//!                                  what each process of each actor sent, kept current
//! runs/<run-id>/plots/             learning curves
//! ```

use std::io::Write;
use std::path::{Path, PathBuf};

pub mod checkpoint;
mod metrics;
mod report;

pub use metrics::{
    DISCOMFORT_DISTANCE, EpisodeRecord, EvalRecord, LearnerRecord, Record, TimeShares, WallClock,
    read_metrics,
};
pub use report::{
    ActorReport, EvalSummary, LearnerReport, LinkReport, ReplayReport, Report, Role, RunFileError,
};

/// A run's directory.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunDir {
    root: PathBuf,
}

impl RunDir {
    /// `runs_dir/run_id`.
    pub fn new(runs_dir: &Path, run_id: &str) -> Self {
        Self {
            root: runs_dir.join(run_id),
        }
    }

    /// The run's directory.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The resolved configuration.
    pub fn config_file(&self) -> PathBuf {
        self.root.join("config.toml")
    }

    /// The metrics log.
    pub fn metrics_file(&self) -> PathBuf {
        self.root.join("metrics.jsonl")
    }

    /// Where checkpoints go.
    pub fn checkpoints_dir(&self) -> PathBuf {
        self.root.join(checkpoint::CHECKPOINTS_DIR)
    }

    /// Where the replay snapshot goes.
    pub fn replay_dir(&self) -> PathBuf {
        self.root.join("replay")
    }

    /// The final counters of the process in `role`.
    pub fn report_file(&self, role: Role) -> PathBuf {
        self.root.join("reports").join(format!("{role}.json"))
    }

    /// The counter of transitions that process `pid` of actor `actor_id` has sent (one file per
    /// process: restarts, and later sessions resuming the run, each add one).
    pub fn sent_counter_file(&self, actor_id: u32, pid: u32) -> PathBuf {
        self.root
            .join("reports")
            .join(format!("actor-{actor_id}.{pid}.sent"))
    }

    /// Transitions sent by every process of every actor the run ever had, and the number of
    /// those processes (read from their counters, which a killed actor leaves as they were at
    /// its last batch).
    pub fn transitions_sent(&self) -> (u64, usize) {
        let Ok(entries) = std::fs::read_dir(self.root.join("reports")) else {
            return (0, 0);
        };
        let counts: Vec<u64> = entries
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().ends_with(".sent"))
            .filter_map(|e| std::fs::read(e.path()).ok())
            .filter_map(|b| b.get(..8).and_then(|b| b.try_into().ok()))
            .map(u64::from_le_bytes)
            .collect();
        (counts.iter().sum(), counts.len())
    }

    /// Where plots go.
    pub fn plots_dir(&self) -> PathBuf {
        self.root.join("plots")
    }

    /// Writes `report` as the report of the process in `role`.
    pub fn write_report<T: Report>(&self, role: Role, report: &T) -> std::io::Result<()> {
        let text = serde_json::to_vec_pretty(report).map_err(std::io::Error::other)?;
        write_atomic(&self.report_file(role), &text)
    }

    /// Reads the report of the process in `role`; a missing field is an error, not a zero.
    pub fn read_report<T: Report>(&self, role: Role) -> Result<T, RunFileError> {
        let path = self.report_file(role);
        let text = std::fs::read_to_string(&path).map_err(|source| RunFileError::Read {
            path: path.clone(),
            source,
        })?;
        let mut json = serde_json::Deserializer::from_str(&text);
        serde_path_to_error::deserialize(&mut json).map_err(|e| RunFileError::Parse {
            path,
            message: format!("at `{}`: {}", e.path(), e.inner()),
        })
    }
}

/// A counter kept in a file, rewritten in place on every change: it survives a kill -9 of its
/// writer (the page cache keeps the last write), which a report written at exit does not.
#[derive(Debug)]
pub struct CounterFile {
    file: std::fs::File,
}

impl CounterFile {
    /// Creates (or truncates) the counter at `path`, starting at 0.
    pub fn create(path: &Path) -> std::io::Result<Self> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        let counter = Self {
            file: std::fs::File::create(path)?,
        };
        counter.set(0)?;
        Ok(counter)
    }

    /// Writes `value` (8 bytes, little-endian, at offset 0: one system call).
    pub fn set(&self, value: u64) -> std::io::Result<()> {
        use std::os::unix::fs::FileExt;
        self.file.write_all_at(&value.to_le_bytes(), 0)
    }
}

/// Writes `bytes` to `path` so that a crash leaves either the old file or the new one: into a
/// temporary file beside it, fsynced, then renamed over `path` (and the directory fsynced).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp.{}", std::process::id()));
    {
        let mut file = std::fs::File::create(&tmp)?;
        file.write_all(bytes)?;
        file.sync_all()?;
    }
    std::fs::rename(&tmp, path)?;
    if let Ok(d) = std::fs::File::open(dir) {
        // Makes the rename durable; some filesystems refuse fsync on directories.
        let _ = d.sync_all();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sent_counters_of_every_incarnation_add_up() {
        let dir = std::env::temp_dir().join(format!("throng-run-sent-{}", std::process::id()));
        let run = RunDir::new(&dir, "r");
        assert_eq!(run.transitions_sent(), (0, 0));
        let a = CounterFile::create(&run.sent_counter_file(0, 0)).unwrap();
        a.set(640).unwrap();
        drop(a); // as if killed: the file keeps its last value
        let b = CounterFile::create(&run.sent_counter_file(0, 1)).unwrap();
        b.set(128).unwrap();
        let c = CounterFile::create(&run.sent_counter_file(1, 7)).unwrap();
        c.set(64).unwrap();
        c.set(192).unwrap();
        assert_eq!(run.transitions_sent(), (640 + 128 + 192, 3));
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn reports_read_back_as_written_and_a_missing_field_is_an_error() {
        let dir = std::env::temp_dir().join(format!("throng-run-report-{}", std::process::id()));
        let run = RunDir::new(&dir, "r");
        let report = LearnerReport {
            updates: 7,
            data_wait: 0.25,
            ..LearnerReport::default()
        };
        run.write_report(Role::Learner, &report).unwrap();
        assert_eq!(
            run.read_report::<LearnerReport>(Role::Learner).unwrap(),
            report
        );
        assert!(
            run.report_file(Role::Actor(3))
                .ends_with("reports/actor-3.json")
        );
        std::fs::write(run.report_file(Role::Actor(3)), r#"{"actor_id": 3}"#).unwrap();
        let err = run.read_report::<ActorReport>(Role::Actor(3)).unwrap_err();
        assert!(
            err.to_string().contains("missing field `incarnation`"),
            "{err}"
        );
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn atomic_writes_replace_the_whole_file() {
        let dir = std::env::temp_dir().join(format!("throng-run-test-{}", std::process::id()));
        let path = dir.join("a").join("f.json");
        write_atomic(&path, b"first").unwrap();
        write_atomic(&path, b"second").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"second");
        // No temporary file is left beside it.
        assert_eq!(
            std::fs::read_dir(path.parent().unwrap()).unwrap().count(),
            1
        );
        std::fs::remove_dir_all(dir).unwrap();
    }
}
