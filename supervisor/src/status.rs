//! The live status of a run, gathered from the services every process publishes
//! (`replay-stats`, `learner-status`, `episodes`), shown as one line.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use throng_shared::config::Config;
use throng_shared::services::{self, Ipc, RunNamespace};
use throng_shared::wire::{EpisodeStats, LearnerStatus, Outcome, ReplayStats};

/// Episodes the success rate is taken over.
const RECENT: usize = 100;

/// What the status line shows.
pub struct Status {
    replay_stats: Subscriber<Ipc, ReplayStats, ()>,
    learner_status: Subscriber<Ipc, LearnerStatus, ()>,
    episodes: Subscriber<Ipc, EpisodeStats, ()>,
    /// Newest replay counters.
    pub replay: ReplayStats,
    /// Newest learner status.
    pub learner: LearnerStatus,
    /// When the newest learner status arrived (None: never).
    pub learner_heard: Option<Instant>,
    /// Episodes seen.
    pub episode_count: u64,
    recent: VecDeque<(bool, u64)>,
    rate_base: Option<(Instant, u64, u64)>,
    rates: (f64, f64),
}

impl Status {
    /// Subscribes on `node`.
    pub fn new(node: &Node<Ipc>, ns: &RunNamespace, config: &Config) -> Result<Self> {
        Ok(Self {
            replay_stats: services::REPLAY_STATS
                .open(node, ns, config)?
                .subscriber_builder()
                .create()
                .context("subscribing to replay stats")?,
            learner_status: services::LEARNER_STATUS
                .open(node, ns, config)?
                .subscriber_builder()
                .create()
                .context("subscribing to learner status")?,
            episodes: services::EPISODES
                .open(node, ns, config)?
                .subscriber_builder()
                .create()
                .context("subscribing to episodes")?,
            replay: ReplayStats::default(),
            learner: LearnerStatus::default(),
            learner_heard: None,
            episode_count: 0,
            recent: VecDeque::with_capacity(RECENT),
            rate_base: None,
            rates: (0.0, 0.0),
        })
    }

    /// Takes in everything published since the last call.
    pub fn poll(&mut self) -> Result<()> {
        while let Some(s) = self
            .replay_stats
            .receive()
            .context("receiving replay stats")?
        {
            self.replay = *s.payload();
        }
        while let Some(s) = self
            .learner_status
            .receive()
            .context("receiving learner status")?
        {
            self.learner = *s.payload();
            self.learner_heard = Some(Instant::now());
        }
        while let Some(s) = self.episodes.receive().context("receiving episodes")? {
            let e = s.payload();
            self.episode_count += 1;
            if self.recent.len() == RECENT {
                self.recent.pop_front();
            }
            self.recent.push_back((
                e.outcome == Outcome::Success as u32,
                self.learner
                    .weights_version
                    .saturating_sub(e.policy_version),
            ));
        }
        let now = Instant::now();
        match self.rate_base {
            Some((t, steps, updates)) if now - t >= Duration::from_secs(5) => {
                let dt = (now - t).as_secs_f64();
                self.rates = (
                    // A restarted replay server restores an older count: never wrap below it.
                    self.replay.received.saturating_sub(steps) as f64 / dt,
                    (self.learner.updates.saturating_sub(updates)) as f64 / dt,
                );
                self.rate_base = Some((now, self.replay.received, self.learner.updates));
            }
            None => self.rate_base = Some((now, self.replay.received, self.learner.updates)),
            _ => {}
        }
        Ok(())
    }

    /// Success rate over the last 100 episodes.
    pub fn success_rate(&self) -> f64 {
        if self.recent.is_empty() {
            0.0
        } else {
            self.recent.iter().filter(|(s, _)| *s).count() as f64 / self.recent.len() as f64
        }
    }

    /// The status line.
    pub fn line(&self, elapsed: Duration, restarts: u32) -> String {
        let lag = if self.recent.is_empty() {
            0.0
        } else {
            self.recent.iter().map(|(_, l)| *l as f64).sum::<f64>() / self.recent.len() as f64
        };
        let secs = elapsed.as_secs();
        format!(
            "{:02}:{:02}:{:02} | transitions {} ({:.0}/s) | updates {} ({:.0}/s) | replay {} | episodes {} | success {:.0}% (last {}) | weights v{} lag {:.1} | restarts {}",
            secs / 3600,
            secs / 60 % 60,
            secs % 60,
            self.replay.received,
            self.rates.0,
            self.learner.updates,
            self.rates.1,
            self.replay.size,
            self.episode_count,
            100.0 * self.success_rate(),
            self.recent.len(),
            self.learner.weights_version,
            lag,
            restarts
        )
    }
}
