//! `cargo bench -p throng-replay --bench ingest`: ingest from 2 actor processes over iceoryx2.
//!
//! The bench re-runs itself as two publisher processes (`--publish`), each sending the same
//! fixed number of numbered batches of fresh synthetic transitions through the real
//! `transitions` service (lossless: no overflow, publishers retry until delivered). This
//! process runs the replay server's own ingest path (validation, accounting, compact insert
//! into a 1 M prioritized table, filled beforehand so that it evicts as a long run's does) and
//! reports transitions/s and what was lost (must be 0).

use std::process::Command;
use std::time::{Duration, Instant};

use throng_replay::ReplayServer;
use throng_replay::server::IDLE;
use throng_replay::synthetic::SyntheticStream;
use throng_shared::config::Config;
use throng_shared::run::RunDir;
use throng_shared::services::{self, RunNamespace};
use throng_shared::wire::{TRANSITIONS_PER_BATCH, TransitionBatch};

const BATCHES_PER_ACTOR: u64 = 40_000;

fn config() -> Config {
    Config::from_toml(
        "[replay]\ncapacity = 1000000\nsamples_per_insert = 0.0\nsnapshot = false\n[services]\ntransitions_buffer = 256\n",
        "bench",
    )
    .expect("valid config")
}

/// Batch `sequence` of `actor`'s 4 environments, as their actor sends it.
fn write_batch(batch: &mut TransitionBatch, streams: &mut [SyntheticStream], sequence: u64) {
    let stream = &mut streams[(sequence % 4) as usize];
    for t in batch.transitions.iter_mut() {
        stream.write_next(t);
    }
    batch.sequence = sequence;
    batch.sent_before = sequence * TRANSITIONS_PER_BATCH as u64;
}

/// An empty batch of `actor` in its life `incarnation`.
fn empty_batch(actor: u32, incarnation: u64) -> Box<TransitionBatch> {
    let mut batch = TransitionBatch::empty(actor, incarnation);
    batch.policy_version = 1;
    batch.len = TRANSITIONS_PER_BATCH as u32;
    batch
}

/// The 4 environment streams of `actor` in its life `incarnation`.
fn streams(config: &Config, actor: u32, incarnation: u64) -> Vec<SyntheticStream> {
    (0..4)
        .map(|e| SyntheticStream::new((incarnation * 2 + u64::from(actor)) * 16 + e, config))
        .collect()
}

fn publish(run_id: &str, actor: u32) {
    let config = config();
    let ns = RunNamespace::new(run_id).expect("run id");
    let node = ns.node(&format!("bench-actor-{actor}")).expect("node");
    let service = services::open_transitions(&node, &ns, &config, actor).expect("service");
    let publisher = services::transitions_publisher(
        &service,
        throng_shared::Stop::manual(),
        Duration::from_secs(2),
    )
    .expect("publisher");
    let mut streams = streams(&config, actor, 1);
    let mut batch = empty_batch(actor, 1);
    use iceoryx2::prelude::PortFactory as _;
    while service.dynamic_config().number_of_subscribers() == 0 {
        std::thread::sleep(Duration::from_millis(5));
    }
    for sequence in 0..BATCHES_PER_ACTOR {
        write_batch(&mut batch, &mut streams, sequence);
        services::send_retrying(&publisher, &*batch).expect("send");
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--publish") {
        publish(&args[i + 1], args[i + 2].parse().expect("actor id"));
        return;
    }
    throng_shared::logging::init("bench");
    let run_id = format!("bench-ingest-{}", std::process::id());
    let config = config();
    let ns = RunNamespace::new(&run_id).expect("run id");
    let dir = std::env::temp_dir().join(&run_id);
    let mut server = ReplayServer::new(&config, 2, RunDir::new(&dir, &run_id)).expect("server");
    // Fill the table with an earlier life of actor 0 (the publishers' new life starts their
    // accounting afresh).
    let mut fill = empty_batch(0, 0);
    let mut fill_streams = streams(&config, 0, 0);
    let mut sequence = 0;
    while server.table().len() < config.replay.capacity {
        write_batch(&mut fill, &mut fill_streams, sequence);
        server.receive_batch(&fill);
        sequence += 1;
        let rejected = server.stats().rejected;
        assert!(
            rejected.iter().all(|&n| n == 0),
            "the server rejects the synthetic transitions (counts by reason: {rejected:?})"
        );
    }
    let before = server.stats();
    let node = ns.node("bench-replay").expect("node");
    let services: Vec<_> = (0..2)
        .map(|a| services::open_transitions(&node, &ns, &config, a).expect("service"))
        .collect();
    let subscribers: Vec<_> = services
        .iter()
        .map(|s| {
            s.subscriber_builder()
                .buffer_size(config.services.transitions_buffer)
                .create()
                .expect("subscriber")
        })
        .collect();
    let exe = std::env::current_exe().expect("bench executable");
    let mut children: Vec<_> = (0..2)
        .map(|a| {
            Command::new(&exe)
                .args(["--publish", &run_id, &a.to_string()])
                .spawn()
                .expect("publisher process")
        })
        .collect();
    let expected = 2 * BATCHES_PER_ACTOR * TRANSITIONS_PER_BATCH as u64;
    let received = |server: &ReplayServer| server.stats().received - before.received;
    let mut start = None;
    let deadline = Instant::now() + Duration::from_secs(300);
    let mut idle = IDLE;
    while received(&server) < expected && Instant::now() < deadline {
        // The server's own turn: every actor in turn, then a sleep when all were empty.
        if server.ingest(&subscribers).expect("ingest") {
            start.get_or_insert_with(Instant::now);
            idle.reset();
        } else {
            idle.sleep();
        }
    }
    let elapsed = start.map_or(0.0, |s| s.elapsed().as_secs_f64());
    for c in &mut children {
        let _ = c.wait();
    }
    let stats = server.stats();
    let got = received(&server);
    println!(
        "ingest from 2 actor processes over iceoryx2: {:.2} M transitions/s into a full 1 M table ({got} received of {expected} sent, {} lost, {} sequence gaps, {} stored)",
        got as f64 / elapsed / 1e6,
        stats.lost + (expected - got),
        stats.sequence_gaps,
        stats.inserted - before.inserted
    );
    drop(subscribers);
    drop(services);
    drop(node);
    services::remove_run_files_if_last(&ns);
    let _ = std::fs::remove_dir_all(dir);
}
