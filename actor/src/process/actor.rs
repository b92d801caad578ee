//! The actor process: K environments stepped together under one batched forward pass of the
//! current network, exploring (ε-greedy for DQN, Gaussian or Ornstein–Uhlenbeck noise for
//! DDPG and TD3), sending
//! n-step transitions to the replay server, pulling new weights without blocking, and
//! publishing every finished episode.
//!
//! One vector step:
//! 1. one forward pass over the K current observations;
//! 2. per environment: transitions that waited for Q(s') get their initial priority
//!    |R + γ^k max_a Q(s', a) − Q(s, a)| (Ape-X) and go out; an action is chosen; the env steps;
//!    the n-step buffer emits what is complete; a finished episode is published and reset.
//!
//! Every episode is a pure function of (run seed, actor, env, episode number, policy): both the
//! scenario and the exploration draws are seeded from those coordinates.
//!
//! Lockstep mode: each round the actor runs exactly `steps_per_round` env steps, marks its last
//! batch END_OF_ROUND, and waits for the weights that close the round.

use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use burn::prelude::*;
use iceoryx2::node::Node;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;

use crate::policy::{LearnedNetwork, SocialForceRobot, argmax};
use crate::process::exploration::{epsilon, perturb};
use crate::process::nstep::{Ending, NStepBuffer, Step};
use crate::process::sender::TransitionSender;
use crate::sim::env::{Env, StepResult};
use crate::sim::robot::Command;
use throng_networks::network::{ObservationBatch, device};
use throng_networks::weights;
use throng_shared::config::{Algorithm, Config, RobotConfig};
use throng_shared::periodic::Every;
use throng_shared::run::{ActorReport, CounterFile, Role, RunDir};
use throng_shared::seed::{Rng, Stream, derive};
use throng_shared::services::{self, Ipc, Janitor, RunNamespace};
use throng_shared::stop::Stop;
use throng_shared::wire::{
    END_OF_ROUND, EpisodeStats, MAX_PRIORITY, NO_ACTION_INDEX, NO_PRIORITY, Outcome, Transition,
    TransitionBatch, WeightsHeader,
};

/// Transitions an actor holds while no replay server listens; when they are full it waits for
/// one (RELIABILITY.md: a killed replay server loses at most its inbox).
const RETRY_BUFFER: usize = 4096;

/// The weights service's subscriber.
type WeightsSubscriber = Subscriber<Ipc, [f32], WeightsHeader>;

/// Whether the actor's loop goes on.
enum Flow {
    Continue,
    Stop,
}

/// What the actor chose for one environment's step.
#[derive(Debug, Clone, Copy)]
pub struct ActionTaken {
    /// The command the robot executes.
    pub command: Command,
    /// Its index in the discrete grid (`NO_ACTION_INDEX` for a continuous action).
    pub action_index: u32,
    /// Q(s, a) of the choice (0 without a Q-network).
    pub q_taken: f32,
}

/// One environment's step as an actor takes it: the env steps under the command, and the
/// n-step buffer emits to `emit` the transitions that step completes, with their Q(s, a) and
/// whether the episode ended at this step. The actor loop and the
/// simulator benchmark (and so the zero-allocation test) share it.
pub fn step_env(
    env: &mut Env,
    nstep: &mut NStepBuffer,
    taken: ActionTaken,
    limits: &RobotConfig,
    mut emit: impl FnMut(Transition, f32, bool),
) -> StepResult {
    let obs = *env.observation();
    let result = env.step(taken.command);
    let ending = result.outcome.map(|_| {
        if result.terminal() {
            Ending::Terminal
        } else {
            Ending::Truncated
        }
    });
    let step = Step {
        obs,
        action: taken.command.normalized(limits),
        action_index: taken.action_index,
        reward: result.reward,
        q_taken: taken.q_taken,
    };
    let ended = ending.is_some();
    nstep.push(step, env.observation(), ending, |t, q| emit(t, q, ended));
    result
}

/// Who this actor is within the run.
#[derive(Debug, Clone)]
pub struct ActorIdentity {
    /// 0-based index.
    pub actor_id: u32,
    /// Actors in the run (for the Ape-X ε schedule).
    pub actors: u32,
    /// Distinguishes restarts of the same actor (restarts its batch sequence).
    pub incarnation: u64,
}

/// The actor: environments, network, exploration and services.
pub struct Actor {
    config: Config,
    identity: ActorIdentity,
    run_dir: RunDir,
    device: Device,
    network: LearnedNetwork,
    layout_id: u64,
    envs: Vec<Env>,
    episode: Vec<u64>,
    explore_rng: Vec<Rng>,
    /// Per environment: whether its episode is a demonstration (`actor_critic.demonstrations`).
    demonstrating: Vec<bool>,
    /// The Social Force robot that drives demonstrations.
    demonstrator: SocialForceRobot,
    nstep: Vec<NStepBuffer>,
    /// Transitions whose next observation is env i's current one, with Q(s, a): they get
    /// their priority from the next forward pass.
    awaiting: Vec<Vec<(Transition, f32)>>,
    batch: ObservationBatch,
    outputs: Vec<f32>,
    version: u64,
    pedestrians: usize,
    round: u64,
    report: ActorReport,
    lag_sum: f64,
    lag_count: u64,
}

impl Actor {
    /// An actor of the run; its environments are reset to their first episodes.
    pub fn new(config: &Config, identity: ActorIdentity, run_dir: RunDir) -> Self {
        let device = device(config.learner.backend);
        let network = LearnedNetwork::new(config, &device);
        let k = config.actor.envs;
        let mut actor = Self {
            layout_id: network.layout_id(),
            network,
            device,
            envs: (0..k).map(|_| Env::new(config)).collect(),
            episode: vec![0; k],
            explore_rng: vec![Rng::new(0); k],
            demonstrating: vec![false; k],
            demonstrator: SocialForceRobot::new(config),
            nstep: (0..k)
                .map(|_| NStepBuffer::new(config.n_step(), config.gamma()))
                .collect(),
            awaiting: (0..k)
                .map(|_| Vec::with_capacity(config.n_step() + 1))
                .collect(),
            batch: ObservationBatch::for_config(config),
            outputs: Vec::new(),
            version: 0,
            pedestrians: config.scenario.pedestrians,
            round: 0,
            report: ActorReport {
                actor_id: identity.actor_id,
                incarnation: identity.incarnation,
                ..ActorReport::default()
            },
            lag_sum: 0.0,
            lag_count: 0,
            config: config.clone(),
            identity,
            run_dir,
        };
        for i in 0..k {
            actor.start_episode(i);
        }
        actor
    }

    fn start_episode(&mut self, i: usize) {
        let seed = self.config.run.seed;
        let coords = [u64::from(self.identity.actor_id), i as u64, self.episode[i]];
        let crowd = self.episode_crowd(&coords);
        self.envs[i].set_pedestrians(crowd);
        self.envs[i].reset(derive(seed, Stream::Episode, &coords));
        self.explore_rng[i] = Rng::new(derive(seed, Stream::Exploration, &coords));
        let share = self.config.actor_critic.demonstrations;
        self.demonstrating[i] = matches!(self.network, LearnedNetwork::Policy(_))
            && share > 0.0
            && self.explore_rng[i].chance(share);
    }

    /// The crowd of the episode at `coords`: the current curriculum stage's, or, with
    /// probability `curriculum.review`, an earlier stage's (chosen uniformly).
    fn episode_crowd(&self, coords: &[u64]) -> usize {
        let curriculum = &self.config.curriculum;
        let stage = curriculum
            .stages
            .iter()
            .position(|s| s.pedestrians == self.pedestrians);
        let Some(stage) = stage.filter(|&s| s > 0 && curriculum.review > 0.0) else {
            return self.pedestrians;
        };
        let mut rng = Rng::new(derive(self.config.run.seed, Stream::Curriculum, coords));
        if !rng.chance(curriculum.review) {
            return self.pedestrians;
        }
        curriculum.stages[rng.below(stage as u64) as usize].pedestrians
    }

    /// ε of environment `env` of this actor now (DQN): see [`epsilon`].
    pub fn epsilon(&self, env: usize) -> f64 {
        let envs = self.envs.len() as u64;
        let slot = u64::from(self.identity.actor_id) * envs + env as u64;
        let slots = u64::from(self.identity.actors.max(1)) * envs;
        let (x, ablation) = (&self.config.exploration, &self.config.ablation);
        epsilon(x, ablation, slot, slots, self.report.env_steps)
    }

    /// The exploration rate of environment `env`, reported with its episodes: ε, or the noise σ.
    fn exploration(&self, env: usize) -> f64 {
        match self.config.run.algorithm {
            Algorithm::Dqn => self.epsilon(env),
            Algorithm::Ddpg | Algorithm::Td3 => self.config.actor_critic.noise_sigma,
        }
    }

    /// Applies a weights message; refused ones are counted and the old weights kept.
    fn apply_weights(&mut self, header: &WeightsHeader, values: &[f32]) -> bool {
        let crowd = header.pedestrians as usize;
        let stages = &self.config.curriculum.stages;
        if crowd != self.config.scenario.pedestrians
            && !stages.iter().any(|s| s.pedestrians == crowd)
        {
            self.report.weights_rejected += 1;
            tracing::warn!(
                "refused weights version {}: a crowd of {crowd} is no stage of this run",
                header.version
            );
            return false;
        }
        if let Err(e) =
            weights::verify(header, values, self.layout_id).and_then(|()| self.network.load(values))
        {
            self.report.weights_rejected += 1;
            tracing::warn!("refused weights version {}: {e}", header.version);
            return false;
        }
        if self.version > 0 {
            self.lag_sum += header.version.saturating_sub(self.version) as f64;
            self.lag_count += 1;
        }
        self.version = header.version;
        self.pedestrians = header.pedestrians as usize;
        self.report.weights_loaded += 1;
        self.report.weights_version = header.version;
        true
    }

    /// Takes the newest weights waiting on `subscriber`, if any. Returns the round it closes.
    fn poll_weights(&mut self, subscriber: &WeightsSubscriber) -> Result<Option<u64>> {
        let mut newest = None;
        while let Some(sample) = subscriber.receive().context("receiving weights")? {
            newest = Some(sample);
        }
        if let Some(sample) = newest {
            let header = *sample.user_header();
            if header.version != self.version && self.apply_weights(&header, sample.payload()) {
                return Ok(Some(header.round));
            }
        }
        Ok(None)
    }

    /// One step of every environment (see the module docs).
    fn vector_step(
        &mut self,
        sender: &mut TransitionSender,
        episodes: &Publisher<Ipc, EpisodeStats, ()>,
    ) -> Result<()> {
        self.batch.clear();
        for env in &self.envs {
            self.batch.push(env.observation());
        }
        self.network
            .forward(&self.batch, &self.device, &mut self.outputs);
        // The network's rows are read while the environments step: taken out, not copied.
        let outputs = std::mem::take(&mut self.outputs);
        let result = self.step_each(&outputs, sender, episodes);
        self.outputs = outputs;
        result
    }

    /// Each environment's action chosen from its row of `outputs`, its step taken, and its
    /// episode, if it ended, reported and restarted.
    fn step_each(
        &mut self,
        outputs: &[f32],
        sender: &mut TransitionSender,
        episodes: &Publisher<Ipc, EpisodeStats, ()>,
    ) -> Result<()> {
        let width = outputs.len() / self.envs.len();
        for i in 0..self.envs.len() {
            let row = &outputs[i * width..(i + 1) * width];
            let taken = self.choose(i, row, sender)?;
            if let Some(outcome) = self.step_one(i, taken, sender)? {
                self.end_episode(i, outcome, episodes)?;
            }
        }
        Ok(())
    }

    /// Environment `i`'s action from its network output `row`: ε-greedy over the Q-values
    /// (sending first the transitions that waited for max Q(s', ·), their priority now known),
    /// a demonstration, or μ(s) with Gaussian noise (`actor_critic.noise_sigma`).
    fn choose(
        &mut self,
        i: usize,
        row: &[f32],
        sender: &mut TransitionSender,
    ) -> Result<ActionTaken> {
        let (command, action_index, q_taken) = match &self.network {
            LearnedNetwork::Q(_, grid) => {
                let max_q = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                for (mut t, q) in self.awaiting[i].drain(..) {
                    t.priority = (t.reward + t.discount * max_q - q).abs().min(MAX_PRIORITY);
                    sender.push(t, self.version, self.round)?;
                }
                let epsilon = self.epsilon(i);
                let rng = &mut self.explore_rng[i];
                let index = if rng.chance(epsilon) {
                    rng.below(grid.len() as u64) as usize
                } else {
                    argmax(row)
                };
                (grid.command(index), index as u32, row[index])
            }
            LearnedNetwork::Policy(_) if self.demonstrating[i] => {
                // Through the action space and back, so that the command is exactly the
                // transition's (projected) action.
                let action = self
                    .demonstrator
                    .act(&self.envs[i])
                    .normalized(&self.config.robot);
                (
                    Command::from_normalized(&action, &self.config.robot),
                    NO_ACTION_INDEX,
                    0.0,
                )
            }
            LearnedNetwork::Policy(_) => {
                let sigma = self.config.actor_critic.noise_sigma;
                let action = perturb(row, sigma, &mut self.explore_rng[i]);
                // The transition stores `command.normalized`: exactly this action.
                (
                    Command::from_normalized(&action, &self.config.robot),
                    NO_ACTION_INDEX,
                    0.0,
                )
            }
        };
        Ok(ActionTaken {
            command,
            action_index,
            q_taken,
        })
    }

    /// Environment `i`'s step with `taken`, its finished n-step transitions sent (or, for DQN
    /// with initial priorities, held until the next step's Q-values give their priority).
    /// Returns the episode's outcome if it ended.
    fn step_one(
        &mut self,
        i: usize,
        taken: ActionTaken,
        sender: &mut TransitionSender,
    ) -> Result<Option<Outcome>> {
        let discrete = taken.action_index != NO_ACTION_INDEX;
        let initial_priorities = self.config.ablation.initial_priorities;
        let (awaiting, version, round) = (&mut self.awaiting[i], self.version, self.round);
        let mut send_error = None;
        let result = step_env(
            &mut self.envs[i],
            &mut self.nstep[i],
            taken,
            &self.config.robot,
            |mut t, q, ended| {
                if !(discrete && initial_priorities) {
                    t.priority = NO_PRIORITY;
                } else if t.discount == 0.0 {
                    t.priority = (t.reward - q).abs().min(MAX_PRIORITY);
                } else if !ended {
                    awaiting.push((t, q));
                    return;
                }
                // A timeout's last state is never fed to the network: the replay server
                // gives those transitions its current maximum priority.
                if let Err(e) = sender.push(t, version, round) {
                    send_error.get_or_insert(e);
                }
            },
        );
        self.report.env_steps += 1;
        match send_error {
            Some(e) => Err(e),
            None => Ok(result.outcome),
        }
    }

    /// Reports environment `i`'s finished episode (`outcome`) and starts its next.
    fn end_episode(
        &mut self,
        i: usize,
        outcome: Outcome,
        episodes: &Publisher<Ipc, EpisodeStats, ()>,
    ) -> Result<()> {
        let s = *self.envs[i].summary();
        self.report.episodes += 1;
        if outcome == Outcome::Success {
            self.report.successes += 1;
        }
        let stats = EpisodeStats {
            actor_id: self.identity.actor_id,
            env_id: i as u32,
            episode: self.episode[i],
            policy_version: self.version,
            outcome: outcome as u32,
            steps: s.steps,
            total_reward: s.total_reward as f32,
            duration: (f64::from(s.steps) * self.config.episode.step_time) as f32,
            path_length: s.path_length as f32,
            min_gap: s.min_gap.min(self.config.laser.max_range) as f32,
            discomfort_steps: s.discomfort_steps,
            pedestrians: s.pedestrians,
            exploration: self.exploration(i) as f32,
            round: self.round as u32,
        };
        services::send_retrying(episodes, &stats).context("publishing an episode")?;
        self.episode[i] += 1;
        self.start_episode(i);
        Ok(())
    }

    /// Runs until SIGINT/SIGTERM (or, in lockstep mode, the configured rounds), then flushes
    /// what it holds and writes its report.
    pub fn run(mut self, ns: &RunNamespace, stop: &Stop) -> Result<ActorReport> {
        let name = Role::Actor(self.identity.actor_id).to_string();
        let node = ns.node(&name)?;
        let _janitor = Janitor::spawn(ns, &format!("{name}-janitor"), Duration::from_millis(50));
        let (mut sender, weights, episodes) = self.open_ports(&node, ns, stop)?;
        if !self.wait_for_weights(&weights, stop)? {
            return self.finish(&mut sender);
        }
        let started = Instant::now();
        let mut progress = Every::new(Duration::from_secs(5));
        let mut vector_steps: u64 = 0;
        while !stop.requested() {
            let flow = if self.config.lockstep.enabled {
                self.lockstep_round(&mut sender, &weights, &episodes, stop)?
            } else {
                self.asynchronous_step(&mut sender, &weights, &episodes, &mut vector_steps)?
            };
            if let Flow::Stop = flow {
                break;
            }
            if progress.due() {
                let rate = self.report.env_steps as f64 / started.elapsed().as_secs_f64();
                tracing::info!(
                    env_steps = self.report.env_steps,
                    steps_per_s = rate.round(),
                    sent = sender.sealed(),
                    episodes = self.report.episodes,
                    weights = self.version,
                    "progress"
                );
            }
        }
        self.report.steps_per_second =
            self.report.env_steps as f64 / started.elapsed().as_secs_f64().max(1e-9);
        self.finish(&mut sender)
    }

    /// The actor's services: its transitions' sender (with the sent counter that survives a
    /// kill -9), the weights it takes and the episodes it reports.
    fn open_ports(
        &self,
        node: &Node<Ipc>,
        ns: &RunNamespace,
        stop: &Stop,
    ) -> Result<(
        TransitionSender,
        WeightsSubscriber,
        Publisher<Ipc, EpisodeStats, ()>,
    )> {
        let transitions =
            services::open_transitions(node, ns, &self.config, self.identity.actor_id)?;
        let timeout = Duration::from_secs_f64(self.config.services.send_timeout);
        let publisher = services::transitions_publisher(&transitions, stop.clone(), timeout)?;
        let weights = services::WEIGHTS
            .open(node, ns, &self.config)?
            .subscriber_builder()
            .create()
            .context("subscribing to weights")?;
        let episodes = services::EPISODES
            .open(node, ns, &self.config)?
            .publisher_builder()
            .create()
            .context("publishing episodes")?;
        let staging = TransitionBatch::empty(self.identity.actor_id, self.identity.incarnation);
        let counter_path = self
            .run_dir
            .sent_counter_file(self.identity.actor_id, std::process::id());
        let sent_counter = CounterFile::create(&counter_path)
            .with_context(|| format!("creating {}", counter_path.display()))?;
        let sender =
            TransitionSender::new(publisher, transitions, staging, RETRY_BUFFER, sent_counter);
        Ok((sender, weights, episodes))
    }

    /// Waits for the learner's first weights (history 1 delivers the current ones to a late or
    /// restarted actor): the actor acts only with them. Returns false if stopped first.
    fn wait_for_weights(&mut self, weights: &WeightsSubscriber, stop: &Stop) -> Result<bool> {
        tracing::info!("waiting for weights");
        while self.version == 0 {
            if stop.requested() {
                return Ok(false);
            }
            std::thread::sleep(Duration::from_millis(20));
            self.poll_weights(weights)?;
        }
        // The first episodes were laid out before the weights said which curriculum stage the
        // run is in: start them again with its crowd (same seeds, same episode numbers).
        for i in 0..self.envs.len() {
            self.start_episode(i);
        }
        tracing::info!(
            version = self.version,
            epsilon_first_env = self.epsilon(0),
            envs = self.envs.len(),
            backend = ?self.config.learner.backend,
            "acting"
        );
        Ok(true)
    }

    /// One lockstep round: `steps_per_round` env steps over the environments, the round's last
    /// batch sealed, then the wait for the weights that close the round.
    fn lockstep_round(
        &mut self,
        sender: &mut TransitionSender,
        weights: &WeightsSubscriber,
        episodes: &Publisher<Ipc, EpisodeStats, ()>,
        stop: &Stop,
    ) -> Result<Flow> {
        let lockstep = &self.config.lockstep;
        let (steps, rounds) = (lockstep.steps_per_round, lockstep.rounds);
        self.round += 1;
        for _ in 0..steps.div_ceil(self.envs.len() as u64) {
            self.vector_step(sender, episodes)?;
        }
        sender.seal_and_send(END_OF_ROUND, self.version, self.round)?;
        self.report.rounds = self.round;
        if rounds > 0 && self.round >= rounds {
            return Ok(Flow::Stop);
        }
        loop {
            if stop.requested() {
                return Ok(Flow::Stop);
            }
            std::thread::sleep(Duration::from_millis(1));
            sender.drain()?;
            if let Some(round) = self.poll_weights(weights)?
                && round >= self.round
            {
                return Ok(Flow::Continue);
            }
        }
    }

    /// One step of the asynchronous loop: a vector step (the weights polled every
    /// `weights_poll_steps` of them), or, while no replay server takes batches and the retry
    /// buffer could not take another step's, a pause (back-pressure, as a full replay server's,
    /// so that a replay server's crash loses only its inbox).
    fn asynchronous_step(
        &mut self,
        sender: &mut TransitionSender,
        weights: &WeightsSubscriber,
        episodes: &Publisher<Ipc, EpisodeStats, ()>,
        vector_steps: &mut u64,
    ) -> Result<Flow> {
        if sender.must_hold(self.envs.len() as u64) {
            std::thread::sleep(Duration::from_millis(5));
            sender.drain()?;
            return Ok(Flow::Continue);
        }
        if vector_steps.is_multiple_of(self.config.actor.weights_poll_steps.max(1)) {
            self.poll_weights(weights)?;
        }
        self.vector_step(sender, episodes)?;
        sender.drain()?;
        *vector_steps += 1;
        Ok(Flow::Continue)
    }

    /// Sends what is held (in lockstep mode the round's batches went already) and writes the
    /// report.
    fn finish(mut self, sender: &mut TransitionSender) -> Result<ActorReport> {
        self.flush_pending(sender)?;
        if sender.staged() > 0 {
            sender.seal_and_send(0, self.version, self.round)?;
        }
        // A last (possibly empty) batch tells the replay server how many were sent in all, so
        // it can count any lost at the end too.
        sender.seal_and_send(0, self.version, self.round)?;
        let deadline = Instant::now() + Duration::from_secs(2);
        while sender.held() > 0 && Instant::now() < deadline {
            sender.drain()?;
            std::thread::sleep(Duration::from_millis(10));
        }
        let unsent = sender.held();
        if unsent > 0 {
            tracing::warn!("{unsent} transitions could not be delivered before exit");
        }
        self.report.transitions_sent = sender.sealed();
        self.report.batches_sent = sender.batches();
        self.report.transitions_dropped = sender.report_dropped + unsent;
        self.report.send_wait = sender.send_wait.as_secs_f64();
        self.report.mean_weights_lag = if self.lag_count > 0 {
            self.lag_sum / self.lag_count as f64
        } else {
            0.0
        };
        let role = Role::Actor(self.identity.actor_id);
        self.run_dir
            .write_report(role, &self.report)
            .with_context(|| format!("writing {}", self.run_dir.report_file(role).display()))?;
        tracing::info!(
            env_steps = self.report.env_steps,
            sent = self.report.transitions_sent,
            dropped = self.report.transitions_dropped,
            weights_loaded = self.report.weights_loaded,
            "actor done"
        );
        Ok(self.report)
    }
}

impl Actor {
    /// Sends the transitions still waiting for a priority (with none: the replay gives them its
    /// maximum) and every environment's pending n-step steps, truncated. A lockstep run counts
    /// them instead: its last round is complete, and a batch after it would never be inserted.
    fn flush_pending(&mut self, sender: &mut TransitionSender) -> Result<()> {
        let (version, round) = (self.version, self.round);
        for i in 0..self.envs.len() {
            let mut owed: Vec<Transition> = self.awaiting[i].drain(..).map(|(t, _)| t).collect();
            self.nstep[i].truncate(self.envs[i].observation(), |t, _| owed.push(t));
            if self.config.lockstep.enabled {
                self.report.transitions_held_at_exit += owed.len() as u64;
                continue;
            }
            for mut t in owed {
                t.priority = NO_PRIORITY;
                sender.push(t, version, round)?;
            }
        }
        Ok(())
    }
}

/// Checks the actor's arguments against the configuration.
pub fn check_identity(config: &Config, identity: &ActorIdentity) -> Result<()> {
    if identity.actors == 0 || identity.actor_id >= identity.actors {
        bail!(
            "actor id {} is not below the actor count {}",
            identity.actor_id,
            identity.actors
        );
    }
    if identity.actors as usize > config.services.max_actors {
        bail!(
            "{} actors exceed services.max_actors = {}",
            identity.actors,
            config.services.max_actors
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_review_share_of_episodes_replays_earlier_stages() {
        let mut config = Config::default();
        config.actor.envs = 1;
        config.curriculum.review = 0.25;
        let identity = ActorIdentity {
            actor_id: 0,
            actors: 1,
            incarnation: 0,
        };
        let run_dir = RunDir::new(&std::env::temp_dir(), "review-test");
        let mut actor = Actor::new(&config, identity, run_dir);
        let crowds = |actor: &Actor| -> Vec<usize> {
            (0..4000).map(|e| actor.episode_crowd(&[0, 0, e])).collect()
        };
        // At the first stage there is nothing to review.
        actor.pedestrians = 0;
        assert!(crowds(&actor).iter().all(|&c| c == 0));
        // At the last (10 people), a quarter of the episodes go back to 0 or 5, as often each.
        actor.pedestrians = 10;
        let seen = crowds(&actor);
        let count = |n| seen.iter().filter(|&&c| c == n).count() as f64 / seen.len() as f64;
        assert!((count(10) - 0.75).abs() < 0.03, "{}", count(10));
        assert!((count(0) - 0.125).abs() < 0.02 && (count(5) - 0.125).abs() < 0.02);
        // The choice is the seed's: the same episodes get the same crowds.
        assert_eq!(seen, crowds(&actor));
    }

    #[test]
    fn a_demonstrations_share_of_continuous_episodes_is_driven_by_the_social_force_robot() {
        let demonstrating = |algorithm: &str, share: f64| -> Vec<bool> {
            let mut config = Config::from_toml(
                &format!("[run]\nalgorithm = \"{algorithm}\"\n[actor]\nenvs = 1\n"),
                "test",
            )
            .unwrap();
            config.actor_critic.demonstrations = share;
            let identity = ActorIdentity {
                actor_id: 0,
                actors: 1,
                incarnation: 0,
            };
            let run_dir = RunDir::new(&std::env::temp_dir(), "demonstrations-test");
            let mut actor = Actor::new(&config, identity, run_dir);
            (0..2000)
                .map(|e| {
                    actor.episode[0] = e;
                    actor.start_episode(0);
                    actor.demonstrating[0]
                })
                .collect()
        };
        let td3 = demonstrating("td3", 0.3);
        let share = td3.iter().filter(|&&d| d).count() as f64 / td3.len() as f64;
        assert!((share - 0.3).abs() < 0.03, "{share}");
        assert_eq!(td3, demonstrating("td3", 0.3), "the seed's choice");
        assert!(!demonstrating("td3", 0.0).contains(&true));
        // DQN's actions are the grid's: never a demonstration.
        assert!(!demonstrating("dqn", 0.3).contains(&true));
    }
}
