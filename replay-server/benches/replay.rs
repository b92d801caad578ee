//! `cargo bench -p throng-replay`: the replay table's figures.
//!
//! 1. insert throughput (batched, validated as the server does) into a 1 M-capacity
//!    prioritized table, in steady state (the table full and evicting);
//! 2. sample(64) + update(64) latency at 1 M capacity (median and p99), and the same with the
//!    sampled transitions reassembled as the server's response carries them;
//! 3. bytes per transition and the process's resident memory with 1 M stored.
//!
//! The transitions come from synthetic actor streams: consecutive observations share scans as
//! real ones do (n = 3, 3 frames). The ingest figure over iceoryx2 is `ingest.rs`.
//!
//! `cargo bench --workspace --bench replay -- insert` (or `sample`, `memory`) runs one part
//! (after the fill), e.g. to profile it alone.

use std::time::Instant;

use throng_replay::Table;
use throng_replay::synthetic::SyntheticStream;
use throng_replay::table::Sampled;
use throng_replay::validate::Validator;
use throng_shared::config::Config;
use throng_shared::seed::Rng;
use throng_shared::wire::{FRAMES, PriorityUpdate, TRANSITIONS_PER_BATCH, Transition};

fn rss_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| {
            s.split_whitespace()
                .nth(1)
                .and_then(|v| v.parse::<u64>().ok())
        })
        .map_or(0, |pages| pages * 4096)
}

fn main() {
    let parts: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let run = |part: &str| parts.is_empty() || parts.iter().any(|p| p == part);
    let capacity = 1_000_000;
    let config = Config::from_toml(&format!("[replay]\ncapacity = {capacity}\n"), "bench")
        .expect("valid config");
    let validator = Validator::new(&config);
    let mut table = Table::new(&config, config.laser.beams(), 1);
    let rss_before = rss_bytes();
    // 8 actor-env streams interleaved batch by batch, as 8 envs of 2 actors would arrive.
    let mut streams: Vec<SyntheticStream> =
        (0..8).map(|i| SyntheticStream::new(i, &config)).collect();
    let mut batch = vec![Transition::ZERO; TRANSITIONS_PER_BATCH];
    // Fill to capacity.
    let mut k = 0;
    while table.len() < capacity {
        fill(&mut streams, k, &mut batch);
        insert_validated(&mut table, &validator, &batch);
        k += 1;
    }
    let rss_full = rss_bytes();

    if run("insert") {
        insert(&mut table, &validator, &mut streams, k);
    }
    if run("sample") {
        sample(&mut table);
    }
    if run("memory") {
        println!(
            "memory: {:.0} bytes per transition held by the table ({} scans for {} transitions); resident {:.2} GB with 1 M stored (+{:.2} GB over the empty process)",
            table.bytes() as f64 / table.len() as f64,
            table.live_scans(),
            table.len(),
            rss_bytes() as f64 / 1e9,
            (rss_full.saturating_sub(rss_before)) as f64 / 1e9
        );
        println!(
            "  (naive f32 observation + next observation: {} bytes per transition)",
            2 * (FRAMES * config.laser.beams() + 6) * 4
        );
    }
}

/// Batch `k` of the 8 interleaved streams.
fn fill(streams: &mut [SyntheticStream], k: usize, batch: &mut [Transition]) {
    let stream = &mut streams[k % 8];
    for t in batch.iter_mut() {
        *t = stream.next_transition();
    }
}

/// Steady-state inserts (evicting), validated as the server does, of fresh transitions that
/// each bring their one new scan. Twice: each batch written just before it goes in (not
/// timed), so it is read from cache as a batch that has just arrived is; and all batches
/// written first (280 MB), so each is read from memory.
fn insert(table: &mut Table, validator: &Validator, streams: &mut [SyntheticStream], k: usize) {
    let batches = 2_000;
    let rate = |seconds: f64| (batches * TRANSITIONS_PER_BATCH) as f64 / seconds / 1e6;
    let mut batch = vec![Transition::ZERO; TRANSITIONS_PER_BATCH];
    let mut in_cache = 0.0;
    for i in 0..batches {
        fill(streams, k + i, &mut batch);
        let start = Instant::now();
        insert_validated(table, validator, &batch);
        in_cache += start.elapsed().as_secs_f64();
    }
    let prepared: Vec<Vec<Transition>> = (0..batches)
        .map(|i| {
            let mut b = vec![Transition::ZERO; TRANSITIONS_PER_BATCH];
            fill(streams, k + batches + i, &mut b);
            b
        })
        .collect();
    let start = Instant::now();
    for batch in &prepared {
        insert_validated(table, validator, batch);
    }
    let from_memory = start.elapsed().as_secs_f64();
    println!(
        "insert: {:.2} M transitions/s with each batch just written, {:.2} M/s with the batches read from memory (batches of {TRANSITIONS_PER_BATCH}, validated, 1 M prioritized table, evicting)",
        rate(in_cache),
        rate(from_memory)
    );
}

/// Stores the valid transitions of `batch`.
fn insert_validated(table: &mut Table, validator: &Validator, batch: &[Transition]) {
    for t in batch {
        if let Err(reason) = validator.check(t) {
            panic!("the validator rejects a synthetic transition: {reason:?}");
        }
        table.insert(t);
    }
}

/// sample(64) + update(64), alone and with the sampled transitions reassembled.
fn sample(table: &mut Table) {
    let mut rng = Rng::new(5);
    let mut sampled = Vec::new();
    let mut times = Vec::new();
    let mut out = Transition::ZERO;
    let mut with_fill = Vec::new();
    let mut updates = Vec::new();
    for round in 0..20_000 {
        let t0 = Instant::now();
        table.sample(64, 0.5, &mut sampled);
        update(table, &sampled, &mut rng, &mut updates);
        let t1 = Instant::now();
        if round % 2 == 0 {
            table.sample(64, 0.5, &mut sampled);
            for s in &sampled {
                table.fill(s.slot, &mut out);
                std::hint::black_box(&out);
            }
            update(table, &sampled, &mut rng, &mut updates);
            with_fill.push(t1.elapsed().as_secs_f64() * 1e6);
        }
        times.push((t1 - t0).as_secs_f64() * 1e6);
    }
    times.sort_by(f64::total_cmp);
    with_fill.sort_by(f64::total_cmp);
    println!(
        "sample(64) + update(64): median {:.1} µs, p99 {:.1} µs (1 M prioritized table)",
        times[times.len() / 2],
        times[times.len() * 99 / 100]
    );
    println!(
        "sample(64) + reassembling 64 transitions + update(64): median {:.1} µs, p99 {:.1} µs",
        with_fill[with_fill.len() / 2],
        with_fill[with_fill.len() * 99 / 100]
    );
}

/// One priorities message for `sampled`, as the learner sends it, applied.
fn update(
    table: &mut Table,
    sampled: &[Sampled],
    rng: &mut Rng,
    updates: &mut Vec<PriorityUpdate>,
) {
    updates.clear();
    updates.extend(sampled.iter().map(|s| PriorityUpdate {
        key: s.key,
        priority: rng.uniform() as f32 * 2.0,
        reserved: 0,
    }));
    table.update_priorities(updates);
}
