//! The replay service loop: ingest from `transitions`, answer `sample` requests, apply
//! `priorities`, publish `replay-stats`, snapshot.
//!
//! Each turn of the loop applies every waiting priority update first (so that, in lockstep
//! mode, a sample never runs ahead of the updates the learner says it sent), then answers the
//! waiting sample requests, then ingests a bounded number of transition batches while the rate
//! limiter allows. When the limiter holds ingest back, batches stay in the subscriber's buffer
//! and, once it is full, the actors' sends block: that is the back-pressure, and nothing is
//! dropped. Invalid transitions are rejected by reason and counted, never stored.

use std::collections::{BTreeMap, HashMap};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use iceoryx2::node::Node;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::server::Server;
use iceoryx2::port::subscriber::Subscriber;

use crate::rate_limiter::RateLimiter;
use crate::snapshot::{self, SnapshotState, SnapshotWriter};
use crate::table::{Sampled, Table};
use crate::validate::Validator;
use throng_shared::backoff::Backoff;
use throng_shared::config::Config;
use throng_shared::periodic::Every;
use throng_shared::run::{Role, RunDir};
use throng_shared::seed::{Stream, derive};
use throng_shared::services::{self, Ipc, Janitor, MAX_SAMPLE_BATCH, RunNamespace};
use throng_shared::stop::Stop;
use throng_shared::wire::{
    END_OF_ROUND, PriorityUpdate, RejectReason, ReplayStats, SampleRequest, SampleResponseHeader,
    SampleStatus, SampledTransition, TRANSITIONS_PER_BATCH, Transition, TransitionBatch,
};

/// Batches ingested per turn of the loop at most, so that sample requests are answered often.
const BATCHES_PER_TURN: usize = 64;
/// How long the service loop sleeps when a turn found nothing to do: 100 µs after a turn with
/// work, doubling to 1 ms while there is none. A training run's server is idle most of the time
/// (a few hundred messages a second); a fixed 100 µs woke it ~3,000 times a second, each time
/// preempting a learner thread (see `throng_shared::backoff`). A request that arrives while it
/// sleeps waits at most 1 ms, hidden behind the learner's prefetched batches.
pub const IDLE: Backoff = Backoff::new(Duration::from_micros(100), Duration::from_millis(1));
/// Priority updates between two runs of the sum tree's drift guard.
const DRIFT_CHECK_EVERY: u64 = 1 << 20;
/// Sampled transitions over which β rises from `replay.beta_start` to `replay.beta_end`.
const BETA_ANNEALING_SAMPLES: u64 = 50_000_000;

/// What the server knows of one actor's stream of batches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ActorStream {
    /// The actor process's incarnation.
    pub incarnation: u64,
    /// The sequence number expected next.
    pub next_sequence: u64,
    /// Transitions accounted for: received, or counted lost.
    pub accounted: u64,
}

/// The replay server's state.
pub struct ReplayServer {
    config: Config,
    actors: u32,
    validator: Validator,
    table: Table,
    limiter: RateLimiter,
    stats: ReplayStats,
    streams: HashMap<u32, ActorStream>,
    /// Lockstep: batches of unfinished rounds, by (round, actor), in arrival order.
    pending: BTreeMap<(u64, u32), Vec<Box<TransitionBatch>>>,
    /// Lockstep: actors whose round r ended.
    round_done: BTreeMap<u64, u32>,
    priority_messages: u64,
    sampled_batch: Vec<Sampled>,
    run_dir: RunDir,
    last_reject_log: Option<Instant>,
    drift_repairs: u64,
    /// The actor whose subscriber is read first in the next ingest turn.
    next_actor: usize,
}

impl ReplayServer {
    /// A server for a run of `actors` actors, restoring the newest snapshot if there is one.
    pub fn new(config: &Config, actors: u32, run_dir: RunDir) -> Result<Self> {
        let beams = config.laser.beams();
        let table = Table::new(config, beams, derive(config.run.seed, Stream::Sampler, &[]));
        // Lockstep fixes the samples-per-insert ratio itself (U updates of B per S env steps of
        // each actor), and the actors wait for each round's weights: a limiter holding their
        // batches back as well would deadlock the round, so it is off there.
        let mut limits = config.replay.clone();
        if config.lockstep.enabled {
            limits.samples_per_insert = 0.0;
        }
        let limiter = RateLimiter::new(&limits, TRANSITIONS_PER_BATCH, config.batch_size())?;
        let mut server = Self {
            validator: Validator::new(config),
            table,
            limiter,
            stats: ReplayStats {
                capacity: config.replay.capacity as u64,
                ..ReplayStats::default()
            },
            streams: HashMap::new(),
            pending: BTreeMap::new(),
            round_done: BTreeMap::new(),
            priority_messages: 0,
            sampled_batch: Vec::with_capacity(MAX_SAMPLE_BATCH),
            run_dir,
            last_reject_log: None,
            drift_repairs: 0,
            next_actor: 0,
            config: config.clone(),
            actors,
        };
        if config.replay.snapshot {
            server.restore()?;
        }
        Ok(server)
    }

    fn restore(&mut self) -> Result<()> {
        let dir = self.run_dir.replay_dir();
        match snapshot::load(&dir, &self.config) {
            Ok(None) => Ok(()),
            Ok(Some(state)) => {
                self.table = state.table;
                self.stats = state.stats;
                self.streams = state.streams;
                self.priority_messages = state.priority_messages;
                self.limiter
                    .restore(self.stats.inserted, self.stats.sampled);
                tracing::info!(size = self.table.len(), "restored the replay snapshot");
                Ok(())
            }
            Err(e) => match self.config.replay.on_corrupt_snapshot {
                throng_shared::config::CorruptSnapshot::StartEmpty => {
                    tracing::error!(
                        "refusing the replay snapshot in {}: {e}; starting empty",
                        dir.display()
                    );
                    Ok(())
                }
                throng_shared::config::CorruptSnapshot::Exit => Err(e)
                    .with_context(|| format!("refusing the replay snapshot in {}", dir.display())),
            },
        }
    }

    /// The counters as published.
    pub fn stats(&self) -> ReplayStats {
        let c = self.table.counters();
        ReplayStats {
            size: self.table.len() as u64,
            inserted: c.inserted,
            evicted: c.evicted,
            sampled: c.sampled,
            priority_updates: c.priority_updates,
            stale_updates: c.stale_updates,
            bytes: self.table.bytes() as u64,
            ..self.stats
        }
    }

    /// The table.
    pub fn table(&self) -> &Table {
        &self.table
    }

    fn reject(&mut self, reason: RejectReason, count: u64) {
        self.stats.rejected[reason as usize] += count;
        // At most one line a second: a broken actor must not flood the log.
        if self
            .last_reject_log
            .is_none_or(|t| t.elapsed() >= Duration::from_secs(1))
        {
            self.last_reject_log = Some(Instant::now());
            let total: u64 = self.stats.rejected.iter().sum();
            tracing::warn!(
                reason = reason.name(),
                total_rejected = total,
                "rejected transitions"
            );
        }
    }

    /// Accounts for one received batch and stores (or, in lockstep mode, holds) it.
    pub fn receive_batch(&mut self, batch: &TransitionBatch) {
        let len = u64::from(batch.len);
        if let Err(reason) = self.validator.check_batch(batch) {
            self.stats.received += len.min(TRANSITIONS_PER_BATCH as u64);
            self.reject(reason, len.clamp(1, TRANSITIONS_PER_BATCH as u64));
            return;
        }
        self.stats.received += len;
        let stream = self.streams.entry(batch.actor_id).or_insert(ActorStream {
            incarnation: batch.incarnation,
            next_sequence: 0,
            accounted: 0,
        });
        if stream.incarnation != batch.incarnation {
            // A restarted actor numbers from 0 again.
            *stream = ActorStream {
                incarnation: batch.incarnation,
                next_sequence: 0,
                accounted: 0,
            };
        }
        if batch.sequence > stream.next_sequence {
            self.stats.sequence_gaps += batch.sequence - stream.next_sequence;
        }
        if batch.sent_before > stream.accounted {
            self.stats.lost += batch.sent_before - stream.accounted;
        }
        // Wire values: saturating, so a hostile or damaged batch cannot overflow the counters.
        stream.next_sequence = batch.sequence.saturating_add(1);
        stream.accounted = batch.sent_before.saturating_add(len);

        if self.config.lockstep.enabled {
            self.pending
                .entry((batch.round, batch.actor_id))
                .or_default()
                .push(Box::new(*batch));
            if batch.flags & END_OF_ROUND != 0 {
                *self.round_done.entry(batch.round).or_default() += 1;
                self.insert_finished_rounds();
            }
        } else {
            self.insert_batch(batch);
        }
    }

    fn insert_batch(&mut self, batch: &TransitionBatch) {
        for t in &batch.transitions[..batch.len as usize] {
            match self.validator.check(t) {
                Ok(()) => {
                    self.table.insert(t);
                    self.limiter.inserted(1);
                }
                Err(reason) => self.reject(reason, 1),
            }
        }
    }

    /// Lockstep: inserts every round all actors have finished, in (round, actor, sequence)
    /// order.
    fn insert_finished_rounds(&mut self) {
        while let Some((&round, &done)) = self.round_done.first_key_value() {
            if done < self.actors {
                return;
            }
            self.round_done.remove(&round);
            let keys: Vec<(u64, u32)> = self
                .pending
                .range((round, 0)..=(round, u32::MAX))
                .map(|(k, _)| *k)
                .collect();
            for key in keys {
                if let Some(batches) = self.pending.remove(&key) {
                    for batch in batches {
                        self.insert_batch(&batch);
                    }
                }
            }
            self.stats.round = round;
        }
    }

    /// Applies one `priorities` message.
    pub fn apply_priorities(&mut self, updates: &[PriorityUpdate]) {
        self.table.update_priorities(updates);
        self.priority_messages += 1;
        if self.table.counters().priority_updates / DRIFT_CHECK_EVERY
            != (self.table.counters().priority_updates - updates.len() as u64) / DRIFT_CHECK_EVERY
            && self.table.repair_drift()
        {
            self.drift_repairs += 1;
            tracing::warn!("the sum tree had drifted from its leaves and was rebuilt");
        }
    }

    /// β after `sampled` transitions: annealed linearly from beta_start to beta_end.
    fn beta(&self) -> f64 {
        let r = &self.config.replay;
        let frac = (self.table.counters().sampled as f64 / BETA_ANNEALING_SAMPLES as f64).min(1.0);
        r.beta_start + (r.beta_end - r.beta_start) * frac
    }

    /// Decides a request: on `Ok` the batch is in `self.sampled_batch`.
    pub fn decide(&mut self, request: &SampleRequest) -> SampleResponseHeader {
        let mut header = SampleResponseHeader {
            status: SampleStatus::Ok as u32,
            reserved: 0,
            size: self.table.len() as u64,
            inserted: self.table.counters().inserted,
            beta: 0.0,
        };
        let n = request.batch_size as usize;
        let status = if n == 0 || n > MAX_SAMPLE_BATCH {
            SampleStatus::Refused
        } else if self.config.lockstep.enabled
            && (request.min_round > self.stats.round
                || self.priority_messages < request.priority_updates_sent)
        {
            SampleStatus::NotReady
        } else if self.table.len() < self.config.replay.min_size.max(n) {
            SampleStatus::NotEnoughData
        } else if !self.limiter.can_sample(n) {
            SampleStatus::RateLimited
        } else {
            SampleStatus::Ok
        };
        header.status = status as u32;
        if status == SampleStatus::Ok {
            let beta = if request.beta >= 0.0 {
                request.beta
            } else {
                self.beta()
            };
            self.table.sample(n, beta, &mut self.sampled_batch);
            self.limiter.sampled(n);
            header.beta = beta;
        }
        header
    }

    /// Writes the decided batch's transition `i`.
    pub fn sampled(&self, i: usize) -> SampledTransition {
        let s = self.sampled_batch[i];
        let mut out = SampledTransition {
            key: s.key,
            weight: s.weight,
            reserved: 0,
            transition: Transition::ZERO,
        };
        self.table.fill(s.slot, &mut out.transition);
        out
    }

    /// Runs the service loop until `stop` (SIGINT/SIGTERM); writes a final snapshot and the
    /// report.
    pub fn run(mut self, ns: &RunNamespace, stop: &Stop) -> Result<ReplayStats> {
        let node = ns.node(&Role::ReplayServer.to_string())?;
        let _janitor = Janitor::spawn(ns, "replay-janitor", Duration::from_millis(100));
        let ports = Ports::open(&node, ns, &self.config, self.actors)?;
        tracing::info!(capacity = self.config.replay.capacity, table = ?self.config.ablation.replay_table, "serving");
        let mut writer = SnapshotWriter::new(self.run_dir.replay_dir());
        let mut clocks = Clocks {
            stats: Every::new(Duration::from_millis(100)),
            log: Every::new(Duration::from_secs(10)),
            snapshot: Every::new(Duration::from_secs_f64(
                self.config.replay.snapshot_interval,
            )),
            turn: Instant::now(),
        };
        let mut idle = IDLE;
        while !stop.requested() {
            let mut worked = self.turn(&ports, &mut clocks)?;
            self.periodic(&ports, &mut clocks, &mut writer);
            worked |= writer.poll();
            if worked {
                idle.reset();
            } else {
                idle.sleep();
            }
        }
        self.finish(&ports.transitions, writer)
    }

    /// One turn of the loop: the learner's priorities, its sample requests, then the actors'
    /// batches (the time the rate limiter held them back counted). Returns whether anything
    /// was done.
    fn turn(&mut self, ports: &Ports, clocks: &mut Clocks) -> Result<bool> {
        let mut worked = self.drain_priorities(&ports.priorities)?;
        worked |= self.serve(&ports.sample)?;
        let held_back = !self.limiter.can_insert(TRANSITIONS_PER_BATCH);
        worked |= self.ingest(&ports.transitions)?;
        let now = Instant::now();
        if held_back {
            self.stats.insert_wait += (now - clocks.turn).as_secs_f64();
        }
        clocks.turn = now;
        Ok(worked)
    }

    /// What is due: the stats published, a progress line, a snapshot started.
    fn periodic(&self, ports: &Ports, clocks: &mut Clocks, writer: &mut SnapshotWriter) {
        if clocks.stats.due() {
            let _ = ports.stats.send_copy(self.stats());
        }
        if clocks.log.due() {
            let s = self.stats();
            tracing::info!(
                size = s.size,
                inserted = s.inserted,
                sampled = s.sampled,
                lost = s.lost,
                "progress"
            );
        }
        let replay = &self.config.replay;
        if replay.snapshot
            && replay.snapshot_interval > 0.0
            && clocks.snapshot.passed()
            && !writer.busy()
        {
            clocks.snapshot.restart();
            writer.start(self.snapshot_state());
        }
    }

    /// After the loop: what is still buffered taken in (nothing the actors managed to send is
    /// lost at a clean shutdown), the final snapshot, the report.
    fn finish(
        mut self,
        transitions: &[Subscriber<Ipc, TransitionBatch, ()>],
        mut writer: SnapshotWriter,
    ) -> Result<ReplayStats> {
        while self.drain_transitions(transitions)? {}
        let stats = self.stats();
        if self.config.replay.snapshot {
            writer.wait();
            writer.start(self.snapshot_state());
            writer.wait();
        }
        self.run_dir
            .write_report(Role::ReplayServer, &stats)
            .context("writing the replay report")?;
        tracing::info!(
            size = stats.size,
            received = stats.received,
            inserted = stats.inserted,
            lost = stats.lost,
            "replay server done"
        );
        Ok(stats)
    }

    fn snapshot_state(&self) -> SnapshotState {
        SnapshotState::capture(
            &self.table,
            &self.config,
            self.stats(),
            &self.streams,
            self.priority_messages,
        )
    }

    fn drain_priorities(
        &mut self,
        subscriber: &Subscriber<Ipc, [PriorityUpdate], ()>,
    ) -> Result<bool> {
        let mut worked = false;
        while let Some(sample) = subscriber.receive().context("receiving priorities")? {
            self.apply_priorities(sample.payload());
            worked = true;
        }
        Ok(worked)
    }

    fn serve(
        &mut self,
        server: &Server<Ipc, SampleRequest, (), [SampledTransition], SampleResponseHeader>,
    ) -> Result<bool> {
        let mut worked = false;
        while let Some(active) = server.receive().context("receiving sample requests")? {
            worked = true;
            let request = *active.payload();
            let started = Instant::now();
            let header = self.decide(&request);
            let n = if header.status == SampleStatus::Ok as u32 {
                request.batch_size as usize
            } else {
                0
            };
            if header.status == SampleStatus::RateLimited as u32 {
                self.stats.sample_wait += started.elapsed().as_secs_f64();
            }
            let mut response = active
                .loan_slice_uninit(n)
                .context("loaning a sample response")?;
            *response.user_header_mut() = header;
            let response = response.write_from_fn(|i| self.sampled(i));
            response.send().context("sending a sample response")?;
        }
        Ok(worked)
    }

    /// Takes in up to [`BATCHES_PER_TURN`] batches while the limiter allows, one actor after
    /// the other, so that every actor gets its share when ingest is held back.
    pub fn ingest(&mut self, subscribers: &[Subscriber<Ipc, TransitionBatch, ()>]) -> Result<bool> {
        let n = subscribers.len();
        let mut taken = 0;
        let mut idle = 0;
        // Visit the actors in turn, from the one after the last served, until every one was
        // found empty in a row, the turn's budget is spent or the limiter says stop.
        while idle < n && taken < BATCHES_PER_TURN && self.limiter.can_insert(TRANSITIONS_PER_BATCH)
        {
            let actor = self.next_actor;
            self.next_actor = (actor + 1) % n;
            match subscribers[actor]
                .receive()
                .context("receiving transitions")?
            {
                Some(sample) => {
                    self.receive_batch(sample.payload());
                    taken += 1;
                    idle = 0;
                }
                None => idle += 1,
            }
        }
        Ok(taken > 0)
    }

    /// Takes in every buffered batch regardless of the limiter; returns whether there was any.
    fn drain_transitions(
        &mut self,
        subscribers: &[Subscriber<Ipc, TransitionBatch, ()>],
    ) -> Result<bool> {
        let mut any = false;
        for subscriber in subscribers {
            while let Some(sample) = subscriber.receive().context("receiving transitions")? {
                self.receive_batch(sample.payload());
                any = true;
            }
        }
        Ok(any)
    }
}

/// The services the replay server speaks on.
struct Ports {
    /// `transitions/<actor>` of every actor, in actor order.
    transitions: Vec<Subscriber<Ipc, TransitionBatch, ()>>,
    sample: Server<Ipc, SampleRequest, (), [SampledTransition], SampleResponseHeader>,
    priorities: Subscriber<Ipc, [PriorityUpdate], ()>,
    stats: Publisher<Ipc, ReplayStats, ()>,
}

impl Ports {
    /// Opens them on `node` for `actors` actors.
    fn open(node: &Node<Ipc>, ns: &RunNamespace, config: &Config, actors: u32) -> Result<Self> {
        let transitions = (0..actors)
            .map(|a| services::open_transitions(node, ns, config, a))
            .collect::<Result<Vec<_>, _>>()?
            .iter()
            .map(|t| {
                t.subscriber_builder()
                    .buffer_size(config.services.transitions_buffer)
                    .create()
            })
            .collect::<Result<Vec<_>, _>>()
            .context("subscribing to transitions")?;
        Ok(Self {
            transitions,
            sample: services::open_sample(node, ns, config)?
                .server_builder()
                .initial_max_slice_len(MAX_SAMPLE_BATCH)
                .create()
                .context("serving sample requests")?,
            priorities: services::PRIORITIES
                .open(node, ns, config)?
                .subscriber_builder()
                .create()
                .context("subscribing to priorities")?,
            stats: services::REPLAY_STATS
                .open(node, ns, config)?
                .publisher_builder()
                .create()
                .context("publishing replay stats")?,
        })
    }
}

/// The loop's clocks: its periodic tasks, and when its last turn ended.
struct Clocks {
    stats: Every,
    log: Every,
    snapshot: Every,
    turn: Instant,
}
