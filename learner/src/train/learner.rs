//! The learner process: takes batches from the sampler, updates the agent, sends the new
//! priorities back, publishes weights every K updates, checkpoints every T updates, and
//! writes `metrics.jsonl`.
//!
//! Asynchronous mode runs as fast as batches come. Lockstep mode runs rounds: exactly
//! `updates_per_round` updates on batches that the replay server samples only after the
//! round's transitions and all earlier priority updates are in, then weights tagged with the
//! round (the actors wait for them). A round whose table is still below `replay.min_size`
//! makes no updates.

use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use burn::prelude::*;
use iceoryx2::node::Node;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use serde::{Deserialize, Serialize};

use crate::algo::UpdateOutput;
use crate::algo::{self, Algorithm};
use crate::batch::DeviceBatch;
use crate::cpu::training_device;
use crate::train::checkpoint::{CheckpointReader, CheckpointWriter, KEEP_CHECKPOINTS, prune};
use crate::train::metrics::{EpisodeWindow, MetricsWriter, episode_record, eval_record};
use crate::train::plots::Plots;
use crate::train::sampling::{Delivery, Demand, Fetched, Sampler};
use throng_networks::weights::{self, PolicyFile, Publication};
use throng_shared::config::Config;
use throng_shared::periodic::Every;
use throng_shared::run::checkpoint::POLICY_FILE;
use throng_shared::run::{
    LearnerRecord, LearnerReport, Record, Role, RunDir, TimeShares, WallClock,
};
use throng_shared::seed::{Rng, Stream, derive};
use throng_shared::services::{self, Ipc, Janitor, MAX_PRIORITY_UPDATES, RunNamespace};
use throng_shared::stop::Stop;
use throng_shared::wire::{
    EpisodeStats, EvaluationResult, LearnerStatus, PriorityUpdate, ReplayStats, WeightsHeader,
};

/// Counters a checkpoint carries besides the networks.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LearnerState {
    /// Updates performed.
    pub updates: u64,
    /// Latest weights version published.
    pub weights_version: u64,
    /// Env steps of the episodes reported so far.
    pub env_steps: u64,
    /// Episodes reported so far.
    pub episodes: u64,
    /// Lockstep rounds completed.
    pub round: u64,
    /// Priority messages sent.
    pub priority_messages: u64,
    /// Curriculum stage.
    pub stage: u32,
    /// The current crowd size.
    pub pedestrians: u32,
    /// The learner's generator (network initialisation; kept for completeness of resumes).
    pub rng: Option<Rng>,
}

/// The learner.
pub struct Learner {
    config: Config,
    run_dir: RunDir,
    agent: Box<dyn Algorithm>,
    state: LearnerState,
    resumed_from: u64,
}

impl Learner {
    /// A fresh learner, or, with `resume`, one continuing from the newest complete checkpoint
    /// of the run (a fresh one when there is none).
    pub fn new(config: &Config, run_dir: RunDir, resume: bool) -> Result<Self> {
        let device = training_device(config.learner.backend);
        let mut rng = Rng::new(derive(config.run.seed, Stream::NetworkInit, &[]));
        let mut agent = algo::registry::new(config, &device, &mut rng);
        let first_stage = config.curriculum.stages.first().map(|s| s.pedestrians);
        let mut state = LearnerState {
            pedestrians: first_stage.unwrap_or(config.scenario.pedestrians) as u32,
            rng: Some(rng),
            ..LearnerState::default()
        };
        let mut resumed_from = 0;
        if resume {
            if let Some(reader) = CheckpointReader::newest(&run_dir.checkpoints_dir()) {
                state = reader.json("state.json")?;
                agent.load(&reader, state.updates)?;
                resumed_from = state.updates;
                tracing::info!(updates = state.updates, dir = %reader.dir().display(), "resumed");
            } else {
                tracing::info!("no complete checkpoint to resume from: starting fresh");
            }
        }
        Ok(Self {
            config: config.clone(),
            run_dir,
            agent,
            state,
            resumed_from,
        })
    }

    /// The agent.
    pub fn agent(&self) -> &dyn Algorithm {
        self.agent.as_ref()
    }

    /// The counters.
    pub fn state(&self) -> &LearnerState {
        &self.state
    }

    /// One update on `batch`, counted.
    pub fn update(&mut self, batch: &DeviceBatch) -> UpdateOutput {
        let out = algo::update_on_compute_threads(self.agent.as_mut(), batch);
        self.state.updates = self.agent.updates();
        out
    }

    /// Writes a checkpoint of the current state; returns its directory.
    pub fn checkpoint(&self) -> Result<std::path::PathBuf> {
        let root = self.run_dir.checkpoints_dir();
        let mut w = CheckpointWriter::create(&root, self.state.updates)?;
        self.agent.save(&mut w)?;
        w.json("state.json", &self.state)?;
        w.bytes("config.toml", self.config.to_toml().as_bytes())?;
        let acting = self.agent.acting_network();
        let (values, layout_id) = acting.weights();
        let policy = PolicyFile {
            config: self.config.clone(),
            header: weights::header(&values, layout_id, self.publication()),
            values,
        };
        policy.write(&w.dir().join(POLICY_FILE))?;
        w.adopt(POLICY_FILE)?;
        match acting.export_safetensors(&w.dir().join("policy.safetensors")) {
            Ok(()) => w.adopt("policy.safetensors")?,
            Err(e) => tracing::warn!("safetensors export failed: {e}"),
        }
        let dir = w.finish()?;
        prune(&root, KEEP_CHECKPOINTS);
        Ok(dir)
    }

    fn publication(&self) -> Publication {
        Publication {
            version: self.state.weights_version,
            learner_step: self.state.updates,
            round: self.state.round,
            pedestrians: self.state.pedestrians,
            stage: self.state.stage,
        }
    }

    fn publish_weights(&mut self, publisher: &Publisher<Ipc, [f32], WeightsHeader>) -> Result<()> {
        self.state.weights_version += 1;
        let (values, layout_id) = self.agent.acting_network().weights();
        let mut sample = publisher
            .loan_slice_uninit(values.len())
            .context("loaning a weights sample")?;
        *sample.user_header_mut() = weights::header(&values, layout_id, self.publication());
        sample
            .write_from_slice(&values)
            .send()
            .context("publishing weights")?;
        Ok(())
    }

    /// Publishes the status line's learner figures (best effort: the status is advisory).
    fn send_status(&self, publisher: &Publisher<Ipc, LearnerStatus, ()>, record: &LearnerRecord) {
        let _ = publisher.send_copy(LearnerStatus {
            updates: self.state.updates,
            weights_version: self.state.weights_version,
            loss: record.loss as f32,
            data_wait: record.wall.data_wait as f32,
        });
    }

    fn send_priorities(
        &mut self,
        publisher: &Publisher<Ipc, [PriorityUpdate], ()>,
        keys: &[u64],
        out: &UpdateOutput,
    ) -> Result<()> {
        loop {
            let sample = publisher
                .loan_slice_uninit(keys.len())
                .context("loaning a priorities sample")?;
            let sample = sample.write_from_fn(|i| PriorityUpdate {
                key: keys[i],
                priority: out.td_abs[i],
                reserved: 0,
            });
            match sample.send() {
                // A signal interrupted a send waiting for buffer space: nothing was delivered.
                Err(iceoryx2::port::SendError::InternalError) => continue,
                result => {
                    result.context("sending priorities")?;
                    break;
                }
            }
        }
        self.state.priority_messages += 1;
        Ok(())
    }

    /// Runs until `stop` (SIGINT/SIGTERM), `learner.max_updates`, or the last lockstep round;
    /// then checkpoints and writes its report.
    pub fn run(mut self, ns: &RunNamespace, stop: &Stop) -> Result<LearnerReport> {
        throng_shared::run::write_atomic(
            &self.run_dir.config_file(),
            self.config.to_toml().as_bytes(),
        )
        .context("writing the run's config.toml")?;
        let node = ns.node(&Role::Learner.to_string())?;
        let _janitor = Janitor::spawn(ns, "learner-janitor", Duration::from_millis(100));
        let mut session = self.start(&node, ns)?;
        let max_updates = self.config.learner.max_updates;
        let enough = |updates: u64| max_updates > 0 && updates >= max_updates;
        while !stop.requested() && !enough(self.state.updates) {
            self.receive(&mut session)?;
            let flow = if self.config.lockstep.enabled {
                self.lockstep_round(&mut session, stop)?
            } else {
                self.asynchronous_step(&mut session)?
            };
            if let Flow::Stop = flow {
                break;
            }
        }
        self.finish(session)
    }

    /// Opens the loop's services and files, publishes the initial (or resumed) weights (the
    /// actors act only once weights arrive) and starts the sampling thread.
    fn start(&mut self, node: &Node<Ipc>, ns: &RunNamespace) -> Result<Session> {
        let (values, _) = self.agent.acting_network().weights();
        let ports = Ports::open(node, ns, &self.config, values.len())?;
        let metrics = MetricsWriter::open(&self.run_dir.metrics_file())
            .with_context(|| format!("opening {}", self.run_dir.metrics_file().display()))?;
        self.publish_weights(&ports.weights)?;
        tracing::info!(
            version = self.state.weights_version,
            params = values.len(),
            algorithm = ?self.config.run.algorithm,
            "weights published; learning"
        );
        let learner = &self.config.learner;
        Ok(Session {
            ports,
            sampler: Sampler::spawn(&self.config, ns),
            records: Records {
                metrics,
                plots: Plots::new(self.run_dir.plots_dir()),
            },
            period: Period::new(),
            replay: ReplayStats::default(),
            fixed_states: FixedStates::default(),
            pending_episodes: Vec::new(),
            started: Instant::now(),
            data_wait: Duration::ZERO,
            connect: Every::new(CONNECT_PERIOD),
            plot: Every::new(PLOT_INTERVAL),
            checkpoint_clock: (learner.checkpoint_seconds > 0.0)
                .then(|| Every::new(Duration::from_secs_f64(learner.checkpoint_seconds))),
        })
    }

    /// Takes what arrived: finished episodes (recorded later, in order), the replay's
    /// counters, and evaluations (recorded now; they may advance the curriculum).
    fn receive(&mut self, s: &mut Session) -> Result<()> {
        if s.connect.due() {
            // Delivers the newest weights (history 1) to actors that subscribed since the last
            // publication, e.g. a restarted one.
            s.ports
                .weights
                .update_connections()
                .context("connecting weights subscribers")?;
        }
        while let Some(sample) = s.ports.episodes.receive().context("receiving episodes")? {
            s.pending_episodes.push(*sample.payload());
        }
        while let Some(sample) = s
            .ports
            .replay_stats
            .receive()
            .context("receiving replay stats")?
        {
            s.replay = *sample.payload();
        }
        while let Some(sample) = s
            .ports
            .evaluations
            .receive()
            .context("receiving evaluations")?
        {
            let result = *sample.payload();
            let record = eval_record(&result);
            s.records.plots.add_eval(&record);
            s.records.metrics.write(&Record::Eval(record))?;
            self.advance_curriculum(&result);
        }
        Ok(())
    }

    /// One lockstep round: `updates_per_round` updates on batches of this round's data (none
    /// while the table is below `replay.min_size`), the round's episodes in a fixed order, the
    /// round's weights, a report.
    fn lockstep_round(&mut self, s: &mut Session, stop: &Stop) -> Result<Flow> {
        let round = self.state.round + 1;
        for _ in 0..self.config.lockstep.updates_per_round {
            s.sampler.demand(Demand {
                min_round: round,
                priority_updates_sent: self.state.priority_messages,
            });
            let wait = Instant::now();
            let delivery = loop {
                if stop.requested() {
                    return Ok(Flow::Stop);
                }
                s.ports
                    .weights
                    .update_connections()
                    .context("connecting weights subscribers")?;
                if let Some(d) = s.sampler.next(Duration::from_millis(10))? {
                    break d;
                }
            };
            s.waited(wait.elapsed());
            let Delivery::Batch(fetched) = delivery else {
                break; // below min_size: this round makes no updates
            };
            self.learn(&fetched, s)?;
        }
        self.state.round = round;
        // Episodes are written per round, in a fixed order, so the file does not depend on
        // which actor's message arrived first.
        while let Some(sample) = s.ports.episodes.receive().context("receiving episodes")? {
            s.pending_episodes.push(*sample.payload());
        }
        s.pending_episodes
            .sort_by_key(|e| (e.round, e.actor_id, e.env_id, e.episode));
        self.record_episodes(s)?;
        timed(&mut s.period.spent.weights, || {
            self.publish_weights(&s.ports.weights)
        })?;
        self.report(s)?;
        let rounds = self.config.lockstep.rounds;
        Ok(if rounds > 0 && round >= rounds {
            Flow::Stop
        } else {
            Flow::Continue
        })
    }

    /// One step of the asynchronous loop: the episodes that arrived, an update if a batch is
    /// ready, and the periodic tasks that are due (weights, checkpoint, plots, report).
    fn asynchronous_step(&mut self, s: &mut Session) -> Result<Flow> {
        self.record_episodes(s)?;
        let wait = Instant::now();
        let delivery = s.sampler.next(Duration::from_millis(10))?;
        s.waited(wait.elapsed());
        if let Some(Delivery::Batch(fetched)) = delivery {
            self.learn(&fetched, s)?;
            let (updates, learner) = (self.state.updates, &self.config.learner);
            if updates.is_multiple_of(learner.publish_interval) {
                timed(&mut s.period.spent.weights, || {
                    self.publish_weights(&s.ports.weights)
                })?;
            }
            let by_time = s.checkpoint_clock.as_ref().is_some_and(Every::passed);
            if by_time || updates.is_multiple_of(self.config.learner.checkpoint_interval) {
                timed(&mut s.period.spent.checkpoints, || self.checkpoint())?;
                if let Some(clock) = &mut s.checkpoint_clock {
                    clock.restart();
                }
            }
        }
        if s.plot.due() {
            timed(&mut s.period.spent.records, || s.records.plots.draw());
        }
        let report_every = Duration::from_secs_f64(self.config.learner.report_interval);
        if s.period.started.elapsed() >= report_every {
            self.report(s)?;
        }
        Ok(Flow::Continue)
    }

    /// After the loop: the sampling thread stopped, the last plots, a checkpoint, the report.
    fn finish(&mut self, s: Session) -> Result<LearnerReport> {
        let Session {
            ports,
            sampler,
            mut records,
            started,
            data_wait,
            ..
        } = s;
        drop(sampler);
        records.plots.draw();
        let dir = self.checkpoint()?;
        records.metrics.flush()?;
        let elapsed = started.elapsed().as_secs_f64().max(1e-9);
        let report = LearnerReport {
            updates: self.state.updates,
            updates_this_run: self.state.updates - self.resumed_from,
            weights_version: self.state.weights_version,
            episodes: self.state.episodes,
            data_wait: data_wait.as_secs_f64() / elapsed,
            updates_per_second: (self.state.updates - self.resumed_from) as f64 / elapsed,
            resumed_from: self.resumed_from,
        };
        self.run_dir
            .write_report(Role::Learner, &report)
            .context("writing the learner report")?;
        tracing::info!(updates = report.updates, checkpoint = %dir.display(), "learner done");
        drop(ports);
        Ok(report)
    }

    /// Moves to the next curriculum stage when the greedy success rate on the current crowd
    /// size reaches the stage's threshold. The network simply goes on training (warm start).
    fn advance_curriculum(&mut self, result: &EvaluationResult) {
        let stages = &self.config.curriculum.stages;
        let stage = self.state.stage as usize;
        let Some(current) = stages.get(stage) else {
            return;
        };
        if result.pedestrians as usize != current.pedestrians
            || !current.passed_by(result.successes, result.episodes)
        {
            return;
        }
        if let Some(next) = stages.get(stage + 1) {
            self.state.stage += 1;
            self.state.pedestrians = next.pedestrians as u32;
            tracing::info!(
                stage = self.state.stage,
                pedestrians = next.pedestrians,
                updates = self.state.updates,
                "curriculum: greedy success {:.0}% reached {:.0}%, advancing",
                100.0 * result.success_rate,
                100.0 * current.success
            );
        }
    }

    /// Counts and writes the finished episodes that are pending, in their order.
    fn record_episodes(&mut self, s: &mut Session) -> Result<()> {
        let started = Instant::now();
        for e in s.pending_episodes.drain(..) {
            self.state.episodes += 1;
            self.state.env_steps += u64::from(e.steps);
            s.period.window.add(&e, self.state.weights_version);
            s.records
                .metrics
                .write(&Record::Episode(episode_record(&e)))?;
        }
        s.period.spent.records += started.elapsed();
        Ok(())
    }

    /// One update on `fetched`, its new priorities sent back. The batch's states may join the
    /// fixed states of the Q diagnostics.
    fn learn(&mut self, fetched: &Fetched, s: &mut Session) -> Result<()> {
        s.fixed_states.gather(
            &fetched.batch,
            self.config.laser.max_range,
            self.config.run.algorithm.is_continuous(),
        );
        let out = timed(&mut s.period.spent.update, || self.update(&fetched.batch));
        timed(&mut s.period.spent.priorities, || {
            self.send_priorities(&s.ports.priorities, &fetched.batch.keys, &out)
        })?;
        s.period.add(&out);
        Ok(())
    }

    /// Ends the report period and starts the next: the ended one's record goes to the
    /// metrics, the plots and the status service.
    fn report(&mut self, s: &mut Session) -> Result<()> {
        // The next period starts now and holds the report's own time.
        let started = Instant::now();
        let mut ended = std::mem::replace(&mut s.period, Period::new());
        let record = self.learner_record(
            &mut ended,
            &s.replay,
            &s.fixed_states,
            s.started,
            s.data_wait,
        );
        s.records.plots.add_learner(&record);
        self.send_status(&s.ports.status, &record);
        s.records
            .metrics
            .write(&Record::Learner(Box::new(record)))?;
        s.records.metrics.flush()?;
        s.period.spent.records += started.elapsed();
        Ok(())
    }

    fn learner_record(
        &self,
        period: &mut Period,
        replay: &ReplayStats,
        fixed: &FixedStates,
        started: Instant,
        data_wait: Duration,
    ) -> LearnerRecord {
        let n = period.updates.max(1) as f64;
        let elapsed = started.elapsed().as_secs_f64().max(1e-9);
        let period_s = period.started.elapsed().as_secs_f64().max(1e-9);
        let mut record = LearnerRecord {
            updates: self.state.updates,
            env_steps: self.state.env_steps,
            episodes: self.state.episodes,
            round: self.config.lockstep.enabled.then_some(self.state.round),
            loss: period.loss / n,
            mean_q: period.mean_q / n,
            grad_norm: period.grad_norm / n,
            fixed_max_q: fixed
                .first
                .as_ref()
                .map(|(scans, state)| f64::from(self.agent.mean_q(scans.clone(), state.clone()))),
            pedestrians: self.state.pedestrians,
            replay_size: (!self.config.lockstep.enabled).then_some(replay.size),
            wall: WallClock {
                time_s: elapsed,
                updates_per_s: period.updates as f64 / period_s,
                env_steps_per_s: period.window.steps as f64 / period_s,
                data_wait: data_wait.as_secs_f64() / elapsed,
                update_ms: period.spent.update.as_secs_f64() * 1e3 / n,
                spent: period.spent.shares(period_s),
            },
            ..LearnerRecord::default()
        };
        let diagnose = |states: Option<&States>| {
            states.and_then(|(scans, state)| {
                self.agent.policy_diagnostics(scans.clone(), state.clone())
            })
        };
        if let Some(d) = diagnose(fixed.first.as_ref()) {
            record.goal_advantage = Some(f64::from(d.goal_advantage));
            record.action_gradient = Some(f64::from(d.action_gradient));
            record.saturation = Some(f64::from(d.saturation));
        }
        if let Some(d) = diagnose(fixed.near_goal.as_ref()) {
            record.goal_advantage_near = Some(f64::from(d.goal_advantage));
            record.action_gradient_near = Some(f64::from(d.action_gradient));
            record.policy_value_near = Some(f64::from(d.policy_value));
        }
        period.window.fill(&mut record);
        tracing::info!(
            updates = self.state.updates,
            updates_per_s = (period.updates as f64 / period_s).round(),
            loss = period.loss / n,
            episodes = self.state.episodes,
            success = period.window.success_rate(),
            weights = self.state.weights_version,
            "report"
        );
        record
    }
}

/// Scans and states of some sampled transitions.
type States = (Tensor<3>, Tensor<2>);

/// Within this distance of the waypoint a state joins the near-goal fixed states (greedy
/// continuous policies stall there: RESULTS.md, TD3).
const NEAR_GOAL: f64 = 3.0;

/// The states the Q diagnostics are followed on: the first sampled batch's (thesis Fig. 4.3)
/// and, for a continuous policy, a batch's worth of sampled states near the waypoint, gathered
/// from the batches as they come (the first is mostly the start area).
#[derive(Default)]
struct FixedStates {
    first: Option<States>,
    near_goal: Option<States>,
    /// Near-goal rows gathered so far, until there are a batch's worth.
    gathering: Vec<States>,
}

impl FixedStates {
    /// Takes what `batch` adds: its states if it is the first, its near-goal rows (`continuous`
    /// only) while there are fewer than a batch's worth. `max_range` scales the state's first
    /// entry (the goal distance) to metres.
    fn gather(&mut self, batch: &DeviceBatch, max_range: f64, continuous: bool) {
        self.first
            .get_or_insert_with(|| (batch.scans.clone(), batch.state.clone()));
        if !continuous || self.near_goal.is_some() {
            return;
        }
        let have: usize = self.gathering.iter().map(|(_, s)| s.dims()[0]).sum();
        let distance = batch.state.clone().narrow(1, 0, 1).into_data();
        let rows: Vec<i64> = distance
            .iter::<f32>()
            .enumerate()
            .filter(|(_, d)| f64::from(*d) * max_range < NEAR_GOAL)
            .map(|(i, _)| i as i64)
            .take(batch.len() - have)
            .collect();
        if rows.is_empty() {
            return;
        }
        let found = rows.len();
        let rows =
            Tensor::<1, Int>::from_data(TensorData::new(rows, [found]), &batch.state.device());
        self.gathering.push((
            batch.scans.clone().select(0, rows.clone()),
            batch.state.clone().select(0, rows),
        ));
        if have + found == batch.len() {
            let (scans, states) = std::mem::take(&mut self.gathering).into_iter().unzip();
            self.near_goal = Some((Tensor::cat(scans, 0), Tensor::cat(states, 0)));
        }
    }
}

/// How often the weights publisher connects to subscribers that came since.
const CONNECT_PERIOD: Duration = Duration::from_millis(50);
/// How often the PNG plots are redrawn.
const PLOT_INTERVAL: Duration = Duration::from_secs(60);

/// The services the learner's loop speaks on.
struct Ports {
    weights: Publisher<Ipc, [f32], WeightsHeader>,
    priorities: Publisher<Ipc, [PriorityUpdate], ()>,
    status: Publisher<Ipc, LearnerStatus, ()>,
    episodes: Subscriber<Ipc, EpisodeStats, ()>,
    replay_stats: Subscriber<Ipc, ReplayStats, ()>,
    evaluations: Subscriber<Ipc, EvaluationResult, ()>,
}

impl Ports {
    /// Opens them on `node`, the weights publisher for `weights_len` parameters.
    fn open(
        node: &Node<Ipc>,
        ns: &RunNamespace,
        config: &Config,
        weights_len: usize,
    ) -> Result<Self> {
        Ok(Self {
            weights: services::WEIGHTS
                .open(node, ns, config)?
                .publisher_builder()
                .initial_max_slice_len(weights_len)
                .create()
                .context("publishing weights")?,
            priorities: services::PRIORITIES
                .open(node, ns, config)?
                .publisher_builder()
                .initial_max_slice_len(MAX_PRIORITY_UPDATES)
                .create()
                .context("publishing priorities")?,
            status: services::LEARNER_STATUS
                .open(node, ns, config)?
                .publisher_builder()
                .create()
                .context("publishing learner status")?,
            episodes: services::EPISODES
                .open(node, ns, config)?
                .subscriber_builder()
                .create()
                .context("subscribing to episodes")?,
            replay_stats: services::REPLAY_STATS
                .open(node, ns, config)?
                .subscriber_builder()
                .create()
                .context("subscribing to replay stats")?,
            evaluations: services::EVALUATIONS
                .open(node, ns, config)?
                .subscriber_builder()
                .create()
                .context("subscribing to evaluations")?,
        })
    }
}

/// What the learner's loop keeps from one step to the next.
struct Session {
    ports: Ports,
    sampler: Sampler,
    records: Records,
    period: Period,
    /// The replay server's newest counters.
    replay: ReplayStats,
    fixed_states: FixedStates,
    /// Finished episodes not yet recorded.
    pending_episodes: Vec<EpisodeStats>,
    started: Instant,
    /// Time spent waiting for batches since the start.
    data_wait: Duration,
    connect: Every,
    plot: Every,
    /// `learner.checkpoint_seconds`, if set.
    checkpoint_clock: Option<Every>,
}

impl Session {
    /// Counts `wait` spent waiting for a batch.
    fn waited(&mut self, wait: Duration) {
        self.data_wait += wait;
        self.period.spent.data_wait += wait;
    }
}

/// Whether the learner's loop goes on.
enum Flow {
    Continue,
    Stop,
}

/// What the loop writes as it goes: `metrics.jsonl` and the learning curves.
struct Records {
    metrics: MetricsWriter,
    plots: Plots,
}

/// Sums over one report period.
struct Period {
    started: Instant,
    updates: u64,
    loss: f64,
    mean_q: f64,
    grad_norm: f64,
    window: EpisodeWindow,
    spent: Spent,
}

/// Where the main thread spent a period ([`TimeShares`] as durations).
#[derive(Default)]
struct Spent {
    update: Duration,
    data_wait: Duration,
    priorities: Duration,
    weights: Duration,
    checkpoints: Duration,
    records: Duration,
}

impl Spent {
    /// As shares of a period of `seconds`.
    fn shares(&self, seconds: f64) -> TimeShares {
        let share = |d: Duration| d.as_secs_f64() / seconds;
        TimeShares {
            update: share(self.update),
            data_wait: share(self.data_wait),
            priorities: share(self.priorities),
            weights: share(self.weights),
            checkpoints: share(self.checkpoints),
            records: share(self.records),
        }
    }
}

/// `f()`, its wall time added to `slot`.
fn timed<T>(slot: &mut Duration, f: impl FnOnce() -> T) -> T {
    let started = Instant::now();
    let result = f();
    *slot += started.elapsed();
    result
}

impl Period {
    fn new() -> Self {
        Self {
            started: Instant::now(),
            updates: 0,
            loss: 0.0,
            mean_q: 0.0,
            grad_norm: 0.0,
            window: EpisodeWindow::default(),
            spent: Spent::default(),
        }
    }

    fn add(&mut self, out: &UpdateOutput) {
        self.updates += 1;
        self.loss += f64::from(out.loss);
        self.mean_q += f64::from(out.mean_q);
        self.grad_norm += f64::from(out.grad_norm);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::batch::tests::{tiny_batch, tiny_config};

    /// The goal distances (metres, `max_range` 10) of `states`.
    fn distances(states: &Tensor<2>) -> Vec<f64> {
        states
            .clone()
            .narrow(1, 0, 1)
            .into_data()
            .iter::<f32>()
            .map(|d| f64::from(d) * 10.0)
            .collect()
    }

    #[test]
    fn the_near_goal_states_are_a_batch_of_sampled_states_near_the_goal() {
        let config = tiny_config("td3");
        let mut fixed = FixedStates::default();
        let mut expected = Vec::new();
        for seed in 0.. {
            let batch = tiny_batch(&config, 16, 1.0, seed);
            fixed.gather(&batch, 10.0, true);
            if fixed.near_goal.is_some() {
                break;
            }
            expected.extend(
                distances(&batch.state)
                    .into_iter()
                    .filter(|d| *d < NEAR_GOAL),
            );
            assert!(seed < 50, "never a batch's worth near the goal");
        }
        let (scans, state) = fixed.near_goal.as_ref().unwrap();
        assert_eq!(scans.dims()[0], 16);
        let near = distances(state);
        assert_eq!(near.len(), 16);
        assert!(near.iter().all(|d| *d < NEAR_GOAL), "{near:?}");
        // In the order sampled, the earlier batches' rows first.
        assert_eq!(near[..expected.len()], expected[..]);
        let first = tiny_batch(&config, 16, 1.0, 0);
        let (_, first_state) = fixed.first.as_ref().unwrap();
        assert_eq!(distances(first_state), distances(&first.state));

        let mut discrete = FixedStates::default();
        for seed in 0..20 {
            discrete.gather(&tiny_batch(&config, 16, 1.0, seed), 10.0, false);
        }
        assert!(discrete.near_goal.is_none() && discrete.gathering.is_empty());
    }
}
