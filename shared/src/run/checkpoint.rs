//! The layout of a run's checkpoints: `checkpoints/<updates, 12 digits>/`, each with its files,
//! a MANIFEST of their lengths and checksums, and a DONE marker written last. The learner
//! writes and verifies them (learner/src/train/checkpoint.rs); the actor and the evaluator only need to
//! find the newest complete one.

use std::path::{Path, PathBuf};

/// The folder of a run directory that holds its checkpoints.
pub const CHECKPOINTS_DIR: &str = "checkpoints";
/// The marker a checkpoint's writer puts in last: without it, the checkpoint is incomplete.
pub const DONE: &str = "DONE";
/// The list of a checkpoint's files with their lengths and checksums.
pub const MANIFEST: &str = "MANIFEST";
/// The acting network's weights in a checkpoint (and in a shipped model's folder).
pub const POLICY_FILE: &str = "policy.weights";

/// The directory name of the checkpoint after `updates` updates (zero-padded so names sort).
pub fn dir_name(updates: u64) -> String {
    format!("{updates:012}")
}

/// Whether the checkpoint `dir` was finished (its DONE marker is there); its checksums are
/// the reader's to verify.
pub fn is_complete(dir: &Path) -> bool {
    dir.join(DONE).is_file()
}

/// Checkpoint directories under `root`, oldest first.
pub fn checkpoint_dirs(root: &Path) -> Vec<PathBuf> {
    let mut dirs: Vec<(u64, PathBuf)> = std::fs::read_dir(root)
        .map(|entries| {
            entries
                .filter_map(Result::ok)
                .filter_map(|e| {
                    let n = e.file_name().to_str()?.parse::<u64>().ok()?;
                    e.path().is_dir().then(|| (n, e.path()))
                })
                .collect()
        })
        .unwrap_or_default();
    dirs.sort();
    dirs.into_iter().map(|(_, p)| p).collect()
}

/// The newest complete checkpoint under `root` that holds `file`.
pub fn newest_complete_with(root: &Path, file: &str) -> Option<PathBuf> {
    checkpoint_dirs(root)
        .into_iter()
        .rev()
        .find(|dir| is_complete(dir) && dir.join(file).is_file())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_newest_complete_checkpoint_is_found_by_number_not_by_name() {
        let root = std::env::temp_dir().join(format!("throng-ckpt-{}", std::process::id()));
        for (updates, done) in [(900, true), (10_000, true), (20_000, false)] {
            let dir = root.join(dir_name(updates));
            std::fs::create_dir_all(&dir).unwrap();
            std::fs::write(dir.join(POLICY_FILE), b"w").unwrap();
            if done {
                std::fs::write(dir.join(DONE), b"2").unwrap();
            }
        }
        std::fs::create_dir_all(root.join("not-a-checkpoint")).unwrap();
        assert_eq!(checkpoint_dirs(&root).len(), 3);
        assert_eq!(
            newest_complete_with(&root, POLICY_FILE),
            Some(root.join("000000010000"))
        );
        assert_eq!(newest_complete_with(&root, "missing"), None);
        std::fs::remove_dir_all(root).unwrap();
    }
}
