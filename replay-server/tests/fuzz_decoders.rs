//! Fuzzing what the replay server reads from outside: snapshot files and transition batches.
//!
//! Snapshots are mutated *behind* their checksum (the mutated payload is re-sealed with a valid
//! checksum and DONE pointer), so the decoder and the consistency checks see arbitrary data,
//! not just the checksum refusing it. Every case must end in `Ok` or a typed error: a panic
//! fails the test. `THRONG_FUZZ_CASES` sets the number of cases (default 2,000 per target; the
//! documented long run in RELIABILITY.md uses 100,000).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use throng_replay::snapshot::{self, SnapshotState};
use throng_replay::synthetic::SyntheticStream;
use throng_replay::{Table, Validator};
use throng_shared::checksum::checksum;
use throng_shared::config::Config;
use throng_shared::seed::Rng;
use throng_shared::wire::{
    LAYOUT_VERSION, NO_PRIORITY, ReplayStats, TRANSITIONS_PER_BATCH, Transition, TransitionBatch,
};

const HEADER: usize = 32;

fn cases() -> usize {
    std::env::var("THRONG_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2_000)
}

fn config() -> Config {
    Config::from_toml(
        "[laser]\nfov_deg = 16.0\nresolution_deg = 2.0\n[network]\nconv_channels = [2]\nconv_kernels = [3]\nconv_strides = [2]\nhidden = [4]\n[replay]\ncapacity = 128\nmin_size = 64\n",
        "fuzz",
    )
    .unwrap()
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("throng-fuzz-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The one snapshot file in `dir` (DONE names it).
fn snapshot_file(dir: &Path) -> PathBuf {
    let done = std::fs::read_to_string(dir.join("DONE")).unwrap();
    dir.join(done.split_whitespace().next().unwrap())
}

/// One mutation of `payload`: flipped bits, overwritten runs, a cut or an extension.
fn mutate(payload: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut p = payload.to_vec();
    match rng.below(5) {
        0 => {
            for _ in 0..1 + rng.below(8) {
                let i = rng.below(p.len() as u64) as usize;
                p[i] ^= 1 << rng.below(8);
            }
        }
        1 => {
            let at = rng.below(p.len() as u64) as usize;
            let n = (1 + rng.below(16) as usize).min(p.len() - at);
            for b in &mut p[at..at + n] {
                *b = rng.below(256) as u8;
            }
        }
        2 => {
            // A length or index field made huge (8 bytes of 0xff somewhere).
            let at = rng.below(p.len().saturating_sub(8) as u64) as usize;
            p[at..at + 8].fill(0xff);
        }
        3 => p.truncate(rng.below(p.len() as u64) as usize),
        _ => p.extend((0..1 + rng.below(64)).map(|_| rng.below(256) as u8)),
    }
    p
}

#[test]
fn mutated_and_resealed_snapshots_are_refused_or_loaded_never_a_panic() {
    let config = config();
    let dir = scratch("snapshot");
    let mut table = Table::new(&config, config.laser.beams(), 1);
    let mut stream = SyntheticStream::new(2, &config);
    for _ in 0..100 {
        table.insert(&stream.next_transition());
    }
    let state = SnapshotState::capture(&table, &config, ReplayStats::default(), &HashMap::new(), 0);
    snapshot::save(&dir, &state).unwrap();
    let file = snapshot_file(&dir);
    let original = std::fs::read(&file).unwrap();
    let (header, payload) = original.split_at(HEADER);
    assert!(snapshot::load(&dir, &config).unwrap().is_some());

    let mut rng = Rng::new(7);
    let (mut loaded, mut refused) = (0, 0);
    for _ in 0..cases() {
        let mutated = mutate(payload, &mut rng);
        let sum = checksum(&mutated);
        let mut bytes = header.to_vec();
        bytes[16..24].copy_from_slice(&(mutated.len() as u64).to_le_bytes());
        bytes[24..32].copy_from_slice(&sum.to_le_bytes());
        bytes.extend_from_slice(&mutated);
        std::fs::write(&file, &bytes).unwrap();
        let name = file.file_name().unwrap().to_str().unwrap();
        std::fs::write(dir.join("DONE"), format!("{name} {sum:#018x}\n")).unwrap();
        match snapshot::load(&dir, &config) {
            Ok(Some(restored)) => {
                // Whatever loaded must work as a table.
                let mut t = restored.table;
                t.insert(&stream.next_transition());
                loaded += 1;
            }
            Ok(None) => panic!("a present snapshot reported as absent"),
            Err(e) => {
                assert!(!e.to_string().is_empty());
                refused += 1;
            }
        }
    }
    eprintln!("snapshots: {loaded} loaded, {refused} refused");
    assert!(refused > 0);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn random_transition_batches_are_validated_never_a_panic() {
    let config = config();
    let validator = Validator::new(&config);
    let mut rng = Rng::new(9);
    let mut accepted = 0u64;
    for case in 0..cases() {
        let mut batch = Box::new(TransitionBatch {
            layout_version: if rng.chance(0.9) {
                LAYOUT_VERSION
            } else {
                rng.next_u64() as u32
            },
            actor_id: rng.below(80) as u32,
            incarnation: rng.next_u64(),
            sequence: rng.next_u64(),
            sent_before: rng.next_u64(),
            policy_version: rng.next_u64(),
            round: rng.next_u64(),
            len: if rng.chance(0.8) {
                rng.below(TRANSITIONS_PER_BATCH as u64 + 1) as u32
            } else {
                rng.next_u64() as u32
            },
            flags: rng.next_u64() as u32,
            transitions: [Transition::ZERO; TRANSITIONS_PER_BATCH],
        });
        let mut stream = SyntheticStream::new(case as u64, &config);
        let max_mm = (config.laser.max_range * 1000.0) as u16;
        for t in batch.transitions.iter_mut() {
            // A valid transition of this run first, then damage to some of its fields.
            *t = stream.next_transition();
            for frame in t.obs.scans.iter_mut().chain(t.next_obs.scans.iter_mut()) {
                for r in frame.iter_mut().take(config.laser.beams()) {
                    *r = (*r).min(max_mm);
                }
            }
            t.steps = 1;
            t.discount = config.gamma() as f32;
            t.action_index = rng.below(config.discrete_actions() as u64) as u32;
            t.priority = NO_PRIORITY;
            // Random bit patterns in the scalar fields, NaN and infinities among them.
            let float = |rng: &mut Rng| f32::from_bits(rng.next_u64() as u32);
            if rng.chance(0.3) {
                t.reward = float(&mut rng);
            }
            if rng.chance(0.3) {
                t.discount = float(&mut rng);
            }
            if rng.chance(0.3) {
                t.priority = float(&mut rng);
            }
            if rng.chance(0.3) {
                t.steps = rng.next_u64() as u32;
            }
            if rng.chance(0.3) {
                t.action_index = rng.next_u64() as u32;
            }
            if rng.chance(0.3) {
                t.obs.scans[rng.below(3) as usize][rng.below(8) as usize] = rng.next_u64() as u16;
            }
        }
        if validator.check_batch(&batch).is_ok() {
            for t in &batch.transitions[..batch.len as usize] {
                if validator.check(t).is_ok() {
                    accepted += 1;
                    assert!(t.reward.is_finite() && t.discount.is_finite());
                    assert!((0.0..=1.0).contains(&t.discount));
                }
            }
        }
    }
    eprintln!("transitions accepted: {accepted}");
    assert!(accepted > 0, "the undamaged transitions must pass");
}
