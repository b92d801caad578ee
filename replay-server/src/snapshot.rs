//! Replay snapshots: the table and the server's counters on disk, so a restarted replay server
//! continues where it stopped.
//!
//! `replay/snapshot-<generation>.bin` is a 32-byte header (magic, format version, payload
//! length, checksum) and a bincode 2 payload. `replay/DONE` points at the complete one: it names
//! the file and its checksum. A new snapshot is written to a temporary file, fsynced and renamed
//! to the next generation's name; only then is DONE replaced (atomically, by rename) to point at
//! it, and the previous generation removed. A crash at any moment therefore leaves DONE pointing
//! at a complete snapshot (the previous one until the switch); a stale temporary is removed at
//! the next start. A snapshot DONE does not point at, a truncated one, and one whose checksum
//! fails are refused with a message and never decoded: the checksum is verified over the whole
//! file before a byte is decoded.
//!
//! The table is frozen in memory (a cheap copy-on-write clone, see `blocks`) and written by a
//! background thread, so ingest goes on while the file is written. bincode lives in this module
//! alone: its project stopped at 2.0 (3.0.0 is an empty crate), and a successor would replace
//! only this file.

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;

use crate::server::ActorStream;
use crate::table::{Frozen, FrozenVecs, Table};
use throng_shared::checksum::Checksum;
use throng_shared::config::{Config, TableKind};
use throng_shared::wire::ReplayStats;

const MAGIC: &[u8; 8] = b"THRNGRPL";
/// 2: seven reject reasons in the stats (1 had six).
const FORMAT: u32 = 2;
const HEADER: usize = 32;
const DONE: &str = "DONE";
const TEMPORARY: &str = ".snapshot.tmp";

/// The file name of snapshot generation `generation`.
fn data_name(generation: u64) -> String {
    format!("snapshot-{generation:06}.bin")
}

/// What DONE says: the complete snapshot's file name, its generation and checksum.
struct Pointer {
    file: String,
    generation: u64,
    checksum: u64,
}

/// Reads DONE; `None` when it is missing or does not name a snapshot of ours.
fn read_pointer(dir: &Path) -> Option<Pointer> {
    let text = std::fs::read_to_string(dir.join(DONE)).ok()?;
    let (file, checksum) = text.trim().split_once(' ')?;
    let generation = file
        .strip_prefix("snapshot-")?
        .strip_suffix(".bin")?
        .parse()
        .ok()?;
    let checksum = u64::from_str_radix(checksum.strip_prefix("0x")?, 16).ok()?;
    Some(Pointer {
        file: file.to_string(),
        generation,
        checksum,
    })
}

/// Snapshot files in `dir` (any generation, referenced or not).
fn snapshot_files(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut files: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("snapshot") && n.ends_with(".bin"))
        })
        .collect();
    files.sort();
    files
}

/// Why a snapshot could not be written or was refused.
#[derive(Debug, thiserror::Error)]
pub enum SnapshotError {
    /// Reading or writing failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The file is not a replay snapshot of this format.
    #[error("{}: not a throng replay snapshot (format {FORMAT})", path.display())]
    NotASnapshot {
        /// The file.
        path: PathBuf,
    },
    /// The file is shorter than its header says.
    #[error("{}: truncated: the header announces {expected} payload bytes, the file holds {got}", path.display())]
    Truncated {
        /// The file.
        path: PathBuf,
        /// Announced.
        expected: u64,
        /// Present.
        got: u64,
    },
    /// The payload does not match its checksum.
    #[error("{}: corrupt: checksum {got:#018x} does not match the header's {expected:#018x}", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// The header's.
        expected: u64,
        /// The payload's.
        got: u64,
    },
    /// DONE is missing or points at another snapshot.
    #[error("{}: incomplete: no DONE marker points at it (the writer stopped before finishing)", path.display())]
    Incomplete {
        /// The file.
        path: PathBuf,
    },
    /// The snapshot was made with a different table shape.
    #[error("{}: made for {what}; the configuration asks for {wanted}", path.display())]
    Incompatible {
        /// The file.
        path: PathBuf,
        /// What the snapshot has.
        what: String,
        /// What the configuration has.
        wanted: String,
    },
    /// It decodes, but what it holds contradicts itself (an index out of range, a count over
    /// the capacity).
    #[error("{}: inconsistent: {what}", path.display())]
    Inconsistent {
        /// The file.
        path: PathBuf,
        /// The contradiction.
        what: String,
    },
    /// bincode could not encode or decode it.
    #[error("{}: {message}", path.display())]
    Codec {
        /// The file.
        path: PathBuf,
        /// bincode's message.
        message: String,
    },
}

/// What identifies the table shape a snapshot fits.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
struct Fingerprint {
    capacity: usize,
    beams: usize,
    prioritized: bool,
    alpha: f64,
}

impl Fingerprint {
    fn of(config: &Config) -> Self {
        Self {
            capacity: config.replay.capacity,
            beams: config.laser.beams(),
            prioritized: config.ablation.replay_table == TableKind::Prioritized,
            alpha: config.replay.alpha,
        }
    }
}

/// Everything a snapshot holds, captured at one instant.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SnapshotState {
    fingerprint: Fingerprint,
    table: Frozen,
    stats: ReplayStats,
    streams: Vec<(u32, ActorStream)>,
    priority_messages: u64,
}

/// The same, as read back.
#[derive(Debug, serde::Deserialize)]
struct SnapshotVecs {
    fingerprint: Fingerprint,
    table: FrozenVecs,
    stats: ReplayStats,
    streams: Vec<(u32, ActorStream)>,
    priority_messages: u64,
}

/// A restored server state.
pub struct Restored {
    /// The table.
    pub table: Table,
    /// The counters.
    pub stats: ReplayStats,
    /// What was known of each actor's batches.
    pub streams: HashMap<u32, ActorStream>,
    /// Priority messages applied.
    pub priority_messages: u64,
}

impl SnapshotState {
    /// Freezes the server's state (cost: one pointer copy per storage block).
    pub fn capture(
        table: &Table,
        config: &Config,
        stats: ReplayStats,
        streams: &HashMap<u32, ActorStream>,
        priority_messages: u64,
    ) -> Self {
        let mut streams: Vec<(u32, ActorStream)> = streams.iter().map(|(&a, &s)| (a, s)).collect();
        streams.sort_unstable_by_key(|(a, _)| *a);
        Self {
            fingerprint: Fingerprint::of(config),
            table: table.freeze(),
            stats,
            streams,
            priority_messages,
        }
    }
}

fn codec() -> impl bincode::config::Config {
    bincode::config::standard().with_fixed_int_encoding()
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> SnapshotError + '_ {
    move |source| SnapshotError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// A writer that checksums what passes through it.
struct Hashing<W> {
    inner: W,
    checksum: Checksum,
    len: u64,
}

impl<W: Write> Write for Hashing<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.checksum.update(&buf[..n]);
        self.len += n as u64;
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// Writes `state` into `dir` as the next generation and points DONE at it (see the module
/// docs). Returns the snapshot's size in bytes.
pub fn save(dir: &Path, state: &SnapshotState) -> Result<u64, SnapshotError> {
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let generation = read_pointer(dir).map_or(1, |p| p.generation + 1);
    let tmp = dir.join(TEMPORARY);
    let file = File::create(&tmp).map_err(io(&tmp))?;
    let mut out = Hashing {
        inner: BufWriter::with_capacity(1 << 20, file),
        checksum: Checksum::default(),
        len: 0,
    };
    out.inner.write_all(&[0u8; HEADER]).map_err(io(&tmp))?;
    bincode::serde::encode_into_std_write(state, &mut out, codec()).map_err(|e| {
        SnapshotError::Codec {
            path: tmp.clone(),
            message: e.to_string(),
        }
    })?;
    let (len, sum) = (out.len, out.checksum.finish());
    let mut file = out
        .inner
        .into_inner()
        .map_err(|e| io(&tmp)(e.into_error()))?;
    let mut header = [0u8; HEADER];
    header[..8].copy_from_slice(MAGIC);
    header[8..12].copy_from_slice(&FORMAT.to_le_bytes());
    header[16..24].copy_from_slice(&len.to_le_bytes());
    header[24..32].copy_from_slice(&sum.to_le_bytes());
    file.seek(SeekFrom::Start(0)).map_err(io(&tmp))?;
    file.write_all(&header).map_err(io(&tmp))?;
    file.sync_all().map_err(io(&tmp))?;
    drop(file);
    let name = data_name(generation);
    let data = dir.join(&name);
    std::fs::rename(&tmp, &data).map_err(io(&data))?;
    // The switch: from here on DONE points at the new generation.
    let done = dir.join(DONE);
    throng_shared::run::write_atomic(&done, format!("{name} {sum:#018x}\n").as_bytes())
        .map_err(io(&done))?;
    for old in snapshot_files(dir) {
        if old != data {
            std::fs::remove_file(&old).map_err(io(&old))?;
        }
    }
    Ok(len + HEADER as u64)
}

/// Reads the snapshot DONE points at in `dir`, if there is one, for a server of `config`. A
/// temporary file a killed writer left is removed first.
pub fn load(dir: &Path, config: &Config) -> Result<Option<Restored>, SnapshotError> {
    let tmp = dir.join(TEMPORARY);
    if tmp.exists() {
        tracing::info!(
            "removing {}, left by a snapshot writer that stopped",
            tmp.display()
        );
        std::fs::remove_file(&tmp).map_err(io(&tmp))?;
    }
    let Some(pointer) = read_pointer(dir) else {
        // No complete snapshot; a file without one was never finished.
        return match snapshot_files(dir).into_iter().next() {
            Some(path) => Err(SnapshotError::Incomplete { path }),
            None => Ok(None),
        };
    };
    let data = dir.join(&pointer.file);
    let (len, sum) = verify(&data)?;
    if sum != pointer.checksum {
        return Err(SnapshotError::Incomplete { path: data });
    }
    let file = File::open(&data).map_err(io(&data))?;
    let mut reader = BufReader::with_capacity(1 << 20, file);
    reader
        .seek(SeekFrom::Start(HEADER as u64))
        .map_err(io(&data))?;
    let mut payload = reader.take(len);
    let state: SnapshotVecs =
        bincode::serde::decode_from_std_read(&mut payload, codec()).map_err(|e| {
            SnapshotError::Codec {
                path: data.clone(),
                message: e.to_string(),
            }
        })?;
    let wanted = Fingerprint::of(config);
    if state.fingerprint != wanted {
        return Err(SnapshotError::Incompatible {
            path: data,
            what: format!("{:?}", state.fingerprint),
            wanted: format!("{wanted:?}"),
        });
    }
    let beams = config.laser.beams();
    let table = Table::thaw(config, beams, state.table.into_frozen(beams)).map_err(|what| {
        SnapshotError::Inconsistent {
            path: data.clone(),
            what,
        }
    })?;
    Ok(Some(Restored {
        table,
        stats: state.stats,
        streams: state.streams.into_iter().collect(),
        priority_messages: state.priority_messages,
    }))
}

/// Checks the header and the checksum of the whole payload without decoding anything.
fn verify(path: &Path) -> Result<(u64, u64), SnapshotError> {
    let mut file = File::open(path).map_err(io(path))?;
    let size = file.metadata().map_err(io(path))?.len();
    let mut header = [0u8; HEADER];
    if size < HEADER as u64 {
        return Err(SnapshotError::Truncated {
            path: path.to_path_buf(),
            expected: HEADER as u64,
            got: size,
        });
    }
    file.read_exact(&mut header).map_err(io(path))?;
    let word = |range: std::ops::Range<usize>| {
        let mut b = [0u8; 8];
        b[..range.len()].copy_from_slice(&header[range]);
        u64::from_le_bytes(b)
    };
    if &header[..8] != MAGIC || word(8..12) != u64::from(FORMAT) {
        return Err(SnapshotError::NotASnapshot {
            path: path.to_path_buf(),
        });
    }
    let (len, expected) = (word(16..24), word(24..32));
    if size - HEADER as u64 != len {
        return Err(SnapshotError::Truncated {
            path: path.to_path_buf(),
            expected: len,
            got: size - HEADER as u64,
        });
    }
    let mut checksum = Checksum::default();
    let mut reader = BufReader::with_capacity(1 << 20, file);
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = reader.read(&mut buf).map_err(io(path))?;
        if n == 0 {
            break;
        }
        checksum.update(&buf[..n]);
    }
    let got = checksum.finish();
    if got != expected {
        return Err(SnapshotError::Corrupt {
            path: path.to_path_buf(),
            expected,
            got,
        });
    }
    Ok((len, expected))
}

/// Writes snapshots on a background thread, one at a time.
pub struct SnapshotWriter {
    dir: PathBuf,
    running: Option<JoinHandle<Result<u64, SnapshotError>>>,
}

impl SnapshotWriter {
    /// A writer into `dir`.
    pub fn new(dir: PathBuf) -> Self {
        Self { dir, running: None }
    }

    /// Whether a snapshot is being written.
    pub fn busy(&self) -> bool {
        self.running.is_some()
    }

    /// Starts writing `state` (the caller checks [`SnapshotWriter::busy`] first).
    pub fn start(&mut self, state: SnapshotState) {
        let dir = self.dir.clone();
        self.running = Some(std::thread::spawn(move || save(&dir, &state)));
    }

    /// Collects a finished write, logging its outcome; returns whether one finished.
    pub fn poll(&mut self) -> bool {
        if self.running.as_ref().is_some_and(JoinHandle::is_finished) {
            self.collect();
            return true;
        }
        false
    }

    /// Waits for the write in progress, if any.
    pub fn wait(&mut self) {
        if self.running.is_some() {
            self.collect();
        }
    }

    fn collect(&mut self) {
        if let Some(handle) = self.running.take() {
            match handle.join() {
                Ok(Ok(bytes)) => {
                    tracing::info!(bytes, dir = %self.dir.display(), "replay snapshot written")
                }
                Ok(Err(e)) => tracing::error!("replay snapshot failed: {e}"),
                Err(_) => tracing::error!("the replay snapshot thread panicked"),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::SyntheticStream as Stream;

    fn setup(capacity: usize) -> (Config, PathBuf) {
        let config = Config::from_toml(
            &format!("[replay]\ncapacity = {capacity}\nmin_size = 64\n"),
            "t",
        )
        .unwrap();
        let dir =
            std::env::temp_dir().join(format!("throng-snapshot-{}-{capacity}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        (config, dir)
    }

    fn filled(config: &Config, n: usize) -> Table {
        let mut table = Table::new(config, 360, 3);
        let mut stream = Stream::new(3, &Config::default());
        let mut keys = Vec::new();
        for i in 0..n {
            keys.push(table.insert(&stream.next_transition()));
            if i % 3 == 0 {
                table.update_priority(keys[i / 2], (i % 17) as f32 * 0.3);
            }
        }
        table
    }

    fn save_table(config: &Config, dir: &Path, table: &Table) -> ReplayStats {
        let stats = ReplayStats {
            received: 123,
            lost: 4,
            ..ReplayStats::default()
        };
        let streams = HashMap::from([(
            0,
            ActorStream {
                incarnation: 9,
                next_sequence: 5,
                accounted: 160,
            },
        )]);
        save(
            dir,
            &SnapshotState::capture(table, config, stats, &streams, 77),
        )
        .unwrap();
        stats
    }

    #[test]
    fn a_100k_table_restores_identically() {
        let (config, dir) = setup(100_000);
        let table = filled(&config, 120_000);
        let stats = save_table(&config, &dir, &table);
        let restored = load(&dir, &config).unwrap().expect("a snapshot");
        assert_eq!(restored.stats, stats);
        assert_eq!(restored.priority_messages, 77);
        assert_eq!(restored.streams[&0].accounted, 160);
        let t = restored.table;
        assert_eq!(t.len(), table.len());
        assert_eq!(t.counters(), table.counters());
        assert_eq!(t.live_scans(), table.live_scans());
        let (mut a, mut b) = (
            throng_shared::wire::Transition::ZERO,
            throng_shared::wire::Transition::ZERO,
        );
        for i in 0..t.len() {
            table.fill(i, &mut a);
            t.fill(i, &mut b);
            assert_eq!(a, b, "slot {i}");
            assert_eq!(table.priority(i), t.priority(i));
        }
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn truncated_flipped_and_unfinished_snapshots_are_refused() {
        let (config, dir) = setup(2_000);
        let table = filled(&config, 2_500);
        save_table(&config, &dir, &table);
        let data = dir.join(data_name(1));
        let original = std::fs::read(&data).unwrap();

        std::fs::write(&data, &original[..original.len() - 100]).unwrap();
        let err = load(&dir, &config).err().expect("refused");
        assert!(matches!(err, SnapshotError::Truncated { .. }), "{err}");
        assert!(err.to_string().contains("truncated"), "{err}");

        let mut flipped = original.clone();
        flipped[original.len() / 2] ^= 0x10;
        std::fs::write(&data, &flipped).unwrap();
        let err = load(&dir, &config).err().expect("refused");
        assert!(matches!(err, SnapshotError::Corrupt { .. }), "{err}");

        std::fs::write(&data, &original).unwrap();
        assert!(load(&dir, &config).unwrap().is_some());
        std::fs::remove_file(dir.join(DONE)).unwrap();
        let err = load(&dir, &config).err().expect("refused");
        assert!(matches!(err, SnapshotError::Incomplete { .. }), "{err}");

        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_writer_stopped_mid_write_leaves_the_previous_snapshot_loadable() {
        let (config, dir) = setup(1_000);
        let first = filled(&config, 600);
        save_table(&config, &dir, &first);
        let second = filled(&config, 900);
        save_table(&config, &dir, &second);
        // Generation 2 replaced generation 1, which is gone.
        assert_eq!(snapshot_files(&dir), vec![dir.join(data_name(2))]);
        // A third write killed halfway: a partial temporary, DONE still on generation 2.
        let complete = std::fs::read(dir.join(data_name(2))).unwrap();
        std::fs::write(dir.join(TEMPORARY), &complete[..complete.len() / 2]).unwrap();
        let restored = load(&dir, &config).unwrap().expect("the previous snapshot");
        assert_eq!(restored.table.len(), second.len());
        assert!(
            !dir.join(TEMPORARY).exists(),
            "the stale temporary is cleared"
        );
        // Killed after the rename, before DONE moved: generation 3 exists, DONE names 2.
        std::fs::write(dir.join(data_name(3)), b"THRNGRPL and then nothing").unwrap();
        let restored = load(&dir, &config).unwrap().expect("the previous snapshot");
        assert_eq!(restored.table.len(), second.len());
        // The next complete write cleans up every other generation.
        save_table(&config, &dir, &first);
        assert_eq!(snapshot_files(&dir), vec![dir.join(data_name(3))]);
        assert_eq!(
            load(&dir, &config).unwrap().unwrap().table.len(),
            first.len()
        );
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_snapshot_of_another_table_shape_is_refused() {
        let (config, dir) = setup(3_000);
        save_table(&config, &dir, &filled(&config, 100));
        let other = Config::from_toml("[replay]\ncapacity = 4000\nmin_size = 64\n", "t").unwrap();
        let err = load(&dir, &other).err().expect("refused");
        assert!(matches!(err, SnapshotError::Incompatible { .. }), "{err}");
        std::fs::remove_dir_all(dir).unwrap();
    }
}
