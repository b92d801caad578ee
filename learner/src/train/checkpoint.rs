//! Checkpoints: `checkpoints/<updates>/` holds every part of the learner (networks, target
//! networks as burnpack bytes, optimiser states, counters and generator states as JSON, the
//! resolved configuration, the acting policy as a policy file and as safetensors), a MANIFEST
//! with each file's length and checksum, and a DONE marker holding the MANIFEST's checksum,
//! written last. A directory without DONE, or with any file that fails its checksum, is skipped
//! with a message naming it; the newest complete one is loaded.

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::tensor::Bytes;
use serde::{Deserialize, Serialize};
use throng_shared::checksum::checksum;
use throng_shared::run::checkpoint::{DONE, MANIFEST, checkpoint_dirs, dir_name, is_complete};
use throng_shared::run::write_atomic;

use crate::cpu::Adam;

/// Why a checkpoint could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// File system trouble.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The checkpoint is not complete or not intact.
    #[error("{}: {reason}", path.display())]
    Damaged {
        /// The checkpoint directory.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// burn could not encode or decode a part.
    #[error("{}: {message}", path.display())]
    Record {
        /// The file.
        path: PathBuf,
        /// burn's message.
        message: String,
    },
}

/// The checkpoint format DONE names. 3: Adam's state in throng's own layout ([`Adam::to_bytes`];
/// 2 held burn's optimiser records). 2: XXH3 checksums (1 had a hand-written checksum and a
/// DONE of the checksum alone).
const FORMAT: u32 = 3;

/// One file of the checkpoint, as the MANIFEST lists it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
struct Entry {
    name: String,
    len: u64,
    checksum: u64,
}

/// Writes one checkpoint directory.
pub struct CheckpointWriter {
    dir: PathBuf,
    entries: Vec<Entry>,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> CheckpointError + '_ {
    move |source| CheckpointError::Io {
        path: path.to_path_buf(),
        source,
    }
}

impl CheckpointWriter {
    /// Starts `root/<updates>/` (replacing an incomplete one of the same name).
    pub fn create(root: &Path, updates: u64) -> Result<Self, CheckpointError> {
        let dir = root.join(dir_name(updates));
        if dir.exists() {
            std::fs::remove_dir_all(&dir).map_err(io(&dir))?;
        }
        std::fs::create_dir_all(&dir).map_err(io(&dir))?;
        Ok(Self {
            dir,
            entries: Vec::new(),
        })
    }

    /// The directory being written.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Adds a file.
    pub fn bytes(&mut self, name: &str, bytes: &[u8]) -> Result<(), CheckpointError> {
        let path = self.dir.join(name);
        write_atomic(&path, bytes).map_err(io(&path))?;
        self.entries.push(Entry {
            name: name.to_string(),
            len: bytes.len() as u64,
            checksum: checksum(bytes),
        });
        Ok(())
    }

    /// Adds a module's parameters (burnpack).
    pub fn module<M: Module>(&mut self, name: &str, module: &M) -> Result<(), CheckpointError> {
        let bytes =
            module
                .clone()
                .into_record()
                .into_bytes()
                .map_err(|e| CheckpointError::Record {
                    path: self.dir.join(name),
                    message: format!("{e:?}"),
                })?;
        self.bytes(name, &bytes)
    }

    /// Adds an optimiser's state.
    pub fn optimizer(&mut self, name: &str, optimizer: &Adam) -> Result<(), CheckpointError> {
        self.bytes(name, &optimizer.to_bytes())
    }

    /// Adds a JSON document.
    pub fn json<T: Serialize>(&mut self, name: &str, value: &T) -> Result<(), CheckpointError> {
        let bytes = serde_json::to_vec_pretty(value).map_err(|e| CheckpointError::Record {
            path: self.dir.join(name),
            message: e.to_string(),
        })?;
        self.bytes(name, &bytes)
    }

    /// Registers a file written into [`CheckpointWriter::dir`] by someone else.
    pub fn adopt(&mut self, name: &str) -> Result<(), CheckpointError> {
        let path = self.dir.join(name);
        let bytes = std::fs::read(&path).map_err(io(&path))?;
        self.entries.push(Entry {
            name: name.to_string(),
            len: bytes.len() as u64,
            checksum: checksum(&bytes),
        });
        Ok(())
    }

    /// Writes the MANIFEST, then DONE: from here on the checkpoint counts as complete.
    pub fn finish(self) -> Result<PathBuf, CheckpointError> {
        let manifest =
            serde_json::to_vec_pretty(&self.entries).map_err(|e| CheckpointError::Record {
                path: self.dir.join(MANIFEST),
                message: e.to_string(),
            })?;
        let path = self.dir.join(MANIFEST);
        write_atomic(&path, &manifest).map_err(io(&path))?;
        let done = self.dir.join(DONE);
        write_atomic(
            &done,
            format!("format {FORMAT} {:#018x}\n", checksum(&manifest)).as_bytes(),
        )
        .map_err(io(&done))?;
        Ok(self.dir)
    }
}

/// Runs one of burn's record decoders on a file's bytes. They return errors for most damage
/// but `expect` on some (found by fuzzing, in burn's optimiser records, which throng no longer
/// writes; its module records may hide more), so a panic inside is caught and refused like any
/// other damage; nothing of the record survives it.
fn decode<T>(path: &Path, f: impl FnOnce() -> Result<T, String>) -> Result<T, CheckpointError> {
    let refused = |message: String| CheckpointError::Record {
        path: path.to_path_buf(),
        message,
    };
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(result) => result.map_err(refused),
        Err(panic) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| (*s).to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a panic".to_string());
            Err(refused(format!("burn's decoder failed: {what}")))
        }
    }
}

/// A complete, verified checkpoint.
#[derive(Debug, Clone)]
pub struct CheckpointReader {
    dir: PathBuf,
    updates: u64,
}

impl CheckpointReader {
    /// Opens `dir` if it is complete and every file matches its checksum.
    pub fn open(dir: &Path) -> Result<Self, CheckpointError> {
        let damaged = |reason: String| CheckpointError::Damaged {
            path: dir.to_path_buf(),
            reason,
        };
        let updates = dir
            .file_name()
            .and_then(|n| n.to_str())
            .and_then(|n| n.parse::<u64>().ok())
            .ok_or_else(|| damaged("not a checkpoint directory name".into()))?;
        let done = std::fs::read_to_string(dir.join(DONE)).map_err(|_| {
            damaged("incomplete: no DONE marker (the learner stopped while writing it)".into())
        })?;
        let manifest =
            std::fs::read(dir.join(MANIFEST)).map_err(|_| damaged("no MANIFEST".into()))?;
        let Some(marked) = done.trim().strip_prefix(&format!("format {FORMAT} ")) else {
            return Err(damaged(format!(
                "written in another checkpoint format (DONE says `{}`; this build reads format {FORMAT})",
                done.trim()
            )));
        };
        if marked != format!("{:#018x}", checksum(&manifest)) {
            return Err(damaged(
                "the MANIFEST does not match the DONE marker".into(),
            ));
        }
        let entries: Vec<Entry> = serde_json::from_slice(&manifest)
            .map_err(|e| damaged(format!("unreadable MANIFEST: {e}")))?;
        for entry in &entries {
            let bytes = std::fs::read(dir.join(&entry.name))
                .map_err(|_| damaged(format!("{} is missing", entry.name)))?;
            if bytes.len() as u64 != entry.len || checksum(&bytes) != entry.checksum {
                return Err(damaged(format!(
                    "{} is corrupt (length or checksum mismatch)",
                    entry.name
                )));
            }
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            updates,
        })
    }

    /// The newest complete checkpoint under `root`, skipping (and logging) incomplete or
    /// damaged ones. `None` when there is none.
    pub fn newest(root: &Path) -> Option<Self> {
        for dir in checkpoint_dirs(root).into_iter().rev() {
            match Self::open(&dir) {
                Ok(reader) => return Some(reader),
                Err(e) => tracing::warn!("skipping checkpoint {e}"),
            }
        }
        None
    }

    /// The update count the checkpoint was taken at.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// Its directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The bytes of file `name`.
    pub fn bytes(&self, name: &str) -> Result<Vec<u8>, CheckpointError> {
        let path = self.dir.join(name);
        std::fs::read(&path).map_err(io(&path))
    }

    /// `module` with the parameters of file `name`.
    pub fn module<M: Module>(&self, name: &str, module: M) -> Result<M, CheckpointError> {
        let path = self.dir.join(name);
        let bytes = Bytes::from_bytes_vec(self.bytes(name)?);
        decode(&path, move || {
            let record =
                burn::store::ModuleRecord::from_bytes(bytes).map_err(|e| format!("{e:?}"))?;
            module.try_load_record(record).map_err(|e| format!("{e:?}"))
        })
    }

    /// `optimizer` given the state of file `name`, which steps `module`.
    pub fn optimizer<M: Module>(
        &self,
        name: &str,
        optimizer: &mut Adam,
        module: &M,
    ) -> Result<(), CheckpointError> {
        let bytes = self.bytes(name)?;
        optimizer
            .restore(&bytes, module)
            .map_err(|message| CheckpointError::Record {
                path: self.dir.join(name),
                message,
            })
    }

    /// The JSON document `name`.
    pub fn json<T: for<'de> Deserialize<'de>>(&self, name: &str) -> Result<T, CheckpointError> {
        let path = self.dir.join(name);
        serde_json::from_slice(&self.bytes(name)?).map_err(|e| CheckpointError::Record {
            path,
            message: e.to_string(),
        })
    }
}

/// Complete checkpoints a run keeps.
pub const KEEP_CHECKPOINTS: usize = 3;

/// Removes all but the newest `keep` complete checkpoints, and incomplete ones older than the
/// newest complete one.
pub fn prune(root: &Path, keep: usize) {
    let dirs = checkpoint_dirs(root);
    let complete: Vec<&PathBuf> = dirs.iter().filter(|d| is_complete(d)).collect();
    let Some(newest) = complete.last().map(|p| (*p).clone()) else {
        return;
    };
    let kept: Vec<&PathBuf> = complete.iter().rev().take(keep).copied().collect();
    for dir in &dirs {
        if dir < &newest
            && !kept.contains(&dir)
            && let Err(e) = std::fs::remove_dir_all(dir)
        {
            tracing::warn!("cannot remove old checkpoint {}: {e}", dir.display());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn root(tag: &str) -> PathBuf {
        let root = std::env::temp_dir().join(format!("throng-ckpt-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        root
    }

    fn write(root: &Path, updates: u64, payload: &[u8]) -> PathBuf {
        let mut w = CheckpointWriter::create(root, updates).unwrap();
        w.bytes("state", payload).unwrap();
        w.finish().unwrap()
    }

    #[test]
    fn the_newest_complete_checkpoint_is_found_and_damaged_ones_skipped() {
        let root = root("newest");
        write(&root, 100, b"a");
        write(&root, 200, b"b");
        let third = write(&root, 300, b"c");
        let fourth = write(&root, 400, b"d");
        // 400 lost its DONE marker (a crash while writing), 300 has a flipped byte.
        std::fs::remove_file(fourth.join("DONE")).unwrap();
        std::fs::write(third.join("state"), b"x").unwrap();
        let reader = CheckpointReader::newest(&root).unwrap();
        assert_eq!(reader.updates(), 200);
        assert_eq!(reader.bytes("state").unwrap(), b"b");
        let err = CheckpointReader::open(&fourth).unwrap_err().to_string();
        assert!(
            err.contains("000000000400") && err.contains("DONE"),
            "{err}"
        );
        let err = CheckpointReader::open(&third).unwrap_err().to_string();
        assert!(err.contains("corrupt"), "{err}");
        std::fs::remove_dir_all(root).unwrap();
    }

    #[test]
    fn pruning_keeps_the_newest_complete_ones() {
        let root = root("prune");
        for u in [1, 2, 3, 4] {
            write(&root, u, b"s");
        }
        prune(&root, 2);
        let left: Vec<u64> = checkpoint_dirs(&root)
            .iter()
            .map(|d| d.file_name().unwrap().to_str().unwrap().parse().unwrap())
            .collect();
        assert_eq!(left, vec![3, 4]);
        std::fs::remove_dir_all(root).unwrap();
    }
}
