//! Evaluation: a policy on N seeded episodes of a scenario, summarised in one table.
//!
//! The metrics are CrowdNav's (success, collision and timeout rates, time to goal, discomfort
//! frequency, minimum gap, path length) and the thesis's (mean return), with person collisions
//! split into robot-at-fault and struck-from-behind. Episode i is seeded by (seed, i) alone and
//! results are gathered by index, so the table does not depend on how many threads ran it.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use serde::Serialize;

use crate::env::Env;
use crate::policy::Policy;
use throng_shared::config::Config;
use throng_shared::seed::{Stream, derive};
use throng_shared::wire::Outcome;

/// One evaluated episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeResult {
    /// How it ended.
    pub outcome: Outcome,
    /// Simulated seconds.
    pub duration: f64,
    /// Sum of rewards.
    pub total_reward: f64,
    /// Metres travelled.
    pub path_length: f64,
    /// Smallest edge gap to a person (infinite with nobody around).
    pub min_gap: f64,
    /// Steps with a person inside the discomfort distance.
    pub discomfort_steps: u32,
    /// Steps.
    pub steps: u32,
}

/// The table `actor eval` prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalSummary {
    /// What was evaluated.
    pub policy: String,
    /// The scenario.
    pub scenario: String,
    /// Pedestrians per episode.
    pub pedestrians: usize,
    /// Episodes.
    pub episodes: usize,
    /// The evaluation seed.
    pub seed: u64,
    /// Share that reached the waypoint.
    pub success_rate: f64,
    /// Share that ended in a collision with a person (both kinds).
    pub person_collision_rate: f64,
    /// … of which the robot ran into the person.
    pub robot_at_fault_rate: f64,
    /// … of which a person walked into a still or retreating robot.
    pub struck_from_behind_rate: f64,
    /// Share that hit a wall or obstacle.
    pub wall_collision_rate: f64,
    /// Share that ran out of time.
    pub timeout_rate: f64,
    /// Mean seconds to the waypoint, over successes.
    pub mean_time_to_goal: Option<f64>,
    /// Mean undiscounted return.
    pub mean_return: f64,
    /// Share of all steps with a person's edge within the discomfort distance.
    pub discomfort_frequency: f64,
    /// Mean over episodes (with people) of the smallest edge gap to a person.
    pub mean_min_gap: Option<f64>,
    /// Mean path length over successes.
    pub mean_path_length: Option<f64>,
}

/// Runs one episode of `seed` under `policy`.
pub fn run_episode(env: &mut Env, policy: &mut Policy, seed: u64) -> EpisodeResult {
    env.reset(seed);
    policy.seed_episode(seed);
    let outcome = loop {
        let command = policy.act(env);
        if let Some(outcome) = env.step(command).outcome {
            break outcome;
        }
    };
    let s = env.summary();
    EpisodeResult {
        outcome,
        duration: f64::from(s.steps) * env.step_time(),
        total_reward: s.total_reward,
        path_length: s.path_length,
        min_gap: s.min_gap,
        discomfort_steps: s.discomfort_steps,
        steps: s.steps,
    }
}

/// The seed of evaluation episode `i`.
pub fn episode_seed(seed: u64, i: usize) -> u64 {
    derive(seed, Stream::Evaluation, &[i as u64])
}

/// Runs `episodes` episodes on `threads` threads, each with its own environment and a policy
/// from `make_policy`; `progress` is called after each episode.
pub fn evaluate(
    config: &Config,
    make_policy: &(dyn Fn() -> Policy + Sync),
    episodes: usize,
    seed: u64,
    threads: usize,
    progress: &(dyn Fn() + Sync),
) -> Vec<EpisodeResult> {
    let next = AtomicUsize::new(0);
    let results = Mutex::new(vec![None; episodes]);
    std::thread::scope(|scope| {
        for _ in 0..threads.clamp(1, episodes.max(1)) {
            scope.spawn(|| {
                let mut env = Env::new(config);
                let mut policy = make_policy();
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= episodes {
                        break;
                    }
                    let result = run_episode(&mut env, &mut policy, episode_seed(seed, i));
                    // A poisoned lock means another evaluation thread panicked; its panic
                    // surfaces when the scope joins, so this one just stops.
                    let Ok(mut slots) = results.lock() else { break };
                    slots[i] = Some(result);
                    drop(slots);
                    progress();
                }
            });
        }
    });
    results
        .into_inner()
        .unwrap_or_default()
        .into_iter()
        .flatten()
        .collect()
}

/// Summarises `results`.
pub fn summarize(
    results: &[EpisodeResult],
    policy: &str,
    config: &Config,
    seed: u64,
) -> EvalSummary {
    let n = results.len().max(1) as f64;
    let rate =
        |f: &dyn Fn(Outcome) -> bool| results.iter().filter(|r| f(r.outcome)).count() as f64 / n;
    let mean = |values: Vec<f64>| {
        (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
    };
    let successes: Vec<&EpisodeResult> = results
        .iter()
        .filter(|r| r.outcome == Outcome::Success)
        .collect();
    let steps: u64 = results.iter().map(|r| u64::from(r.steps)).sum();
    EvalSummary {
        policy: policy.to_string(),
        scenario: format!("{:?}", config.scenario.name).to_lowercase(),
        pedestrians: config.scenario.pedestrians,
        episodes: results.len(),
        seed,
        success_rate: rate(&|o| o == Outcome::Success),
        person_collision_rate: rate(&|o| o.is_person_collision()),
        robot_at_fault_rate: rate(&|o| o == Outcome::PersonCollision),
        struck_from_behind_rate: rate(&|o| o == Outcome::StruckFromBehind),
        wall_collision_rate: rate(&|o| o == Outcome::WallCollision),
        timeout_rate: rate(&|o| o == Outcome::Timeout),
        mean_time_to_goal: mean(successes.iter().map(|r| r.duration).collect()),
        mean_return: results.iter().map(|r| r.total_reward).sum::<f64>() / n,
        discomfort_frequency: results
            .iter()
            .map(|r| f64::from(r.discomfort_steps))
            .sum::<f64>()
            / steps.max(1) as f64,
        mean_min_gap: mean(
            results
                .iter()
                .map(|r| r.min_gap)
                .filter(|g| g.is_finite())
                .collect(),
        ),
        mean_path_length: mean(successes.iter().map(|r| r.path_length).collect()),
    }
}

impl EvalSummary {
    /// The table as text.
    pub fn table(&self) -> String {
        let opt =
            |v: Option<f64>, unit: &str| v.map_or("-".to_string(), |v| format!("{v:.2} {unit}"));
        let pct = |v: f64| format!("{:.1}%", 100.0 * v);
        let rows = [
            ("success rate", pct(self.success_rate)),
            ("person collisions", pct(self.person_collision_rate)),
            ("  robot at fault", pct(self.robot_at_fault_rate)),
            ("  struck from behind", pct(self.struck_from_behind_rate)),
            ("wall collisions", pct(self.wall_collision_rate)),
            ("timeouts", pct(self.timeout_rate)),
            ("mean time to goal", opt(self.mean_time_to_goal, "s")),
            ("mean return", format!("{:.2}", self.mean_return)),
            ("discomfort frequency", pct(self.discomfort_frequency)),
            ("mean minimum gap", opt(self.mean_min_gap, "m")),
            ("mean path length", opt(self.mean_path_length, "m")),
        ];
        let mut out = format!(
            "policy {} | scenario {} | {} pedestrians | {} episodes | seed {}\n",
            self.policy, self.scenario, self.pedestrians, self.episodes, self.seed
        );
        for (name, value) in rows {
            out.push_str(&format!("  {name:<22} {value:>10}\n"));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::SocialForceRobot;

    #[test]
    fn the_same_seed_gives_the_same_table_whatever_the_threads() {
        let config = Config::from_toml("[scenario]\npedestrians = 4\n", "t").unwrap();
        let make = || Policy::SocialForce(SocialForceRobot::new(&config));
        let one = summarize(
            &evaluate(&config, &make, 12, 5, 1, &|| {}),
            "sfm",
            &config,
            5,
        );
        let two = summarize(
            &evaluate(&config, &make, 12, 5, 2, &|| {}),
            "sfm",
            &config,
            5,
        );
        assert_eq!(one, two);
        let other = summarize(
            &evaluate(&config, &make, 12, 6, 2, &|| {}),
            "sfm",
            &config,
            6,
        );
        assert_ne!(one.mean_return, other.mean_return);
        let text = one.table();
        assert!(
            text.contains("success rate") && text.contains("struck from behind"),
            "{text}"
        );
    }
}
