//! Evaluation: a policy on N seeded episodes of a scenario, summarised in one table.
//!
//! The metrics are CrowdNav's (success, collision and timeout rates, time to goal, discomfort
//! frequency within 0.2 m and the mean gap then, minimum gap, path length), ours (discomfort
//! within 0.5 m, `DISCOMFORT_DISTANCE`) and the thesis's (mean return), with person
//! collisions split into robot-at-fault and struck-from-behind. Episode i is seeded by (seed, i) alone and
//! results are gathered by index, so the table does not depend on how many threads ran it.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use serde::Serialize;

use crate::policy::Policy;
use crate::sim::env::{Env, EpisodeSummary};
use throng_shared::config::Config;
use throng_shared::run::EvalSummary;
use throng_shared::seed::{Rng, Stream, derive};
use throng_shared::wire::Outcome;

/// One evaluated episode: how it ended, how long it took, and the env's summary of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeResult {
    /// How it ended.
    pub outcome: Outcome,
    /// Simulated seconds.
    pub duration: f64,
    /// Steps, return, path, gaps and discomfort, as the env counted them.
    pub summary: EpisodeSummary,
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
    EpisodeResult::of(env, outcome)
}

impl EpisodeResult {
    /// The result of the episode `env` just ended with `outcome`.
    pub fn of(env: &Env, outcome: Outcome) -> Self {
        let s = env.summary();
        EpisodeResult {
            outcome,
            duration: f64::from(s.steps) * env.step_time(),
            summary: *s,
        }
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

/// An evaluation episode that did not reach the goal: what `actor render --seed` needs to draw
/// it again.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Failure {
    /// Its index among the evaluation's episodes.
    pub episode: usize,
    /// Its episode seed ([`episode_seed`]).
    pub seed: u64,
    /// How it ended.
    pub outcome: Outcome,
}

/// The episodes of `results` (evaluated with `seed`, in episode order) that did not succeed.
pub fn failures(results: &[EpisodeResult], seed: u64) -> Vec<Failure> {
    results
        .iter()
        .enumerate()
        .filter(|(_, r)| r.outcome != Outcome::Success)
        .map(|(i, r)| Failure {
            episode: i,
            seed: episode_seed(seed, i),
            outcome: r.outcome,
        })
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
    let count = |f: &dyn Fn(Outcome) -> bool| results.iter().filter(|r| f(r.outcome)).count();
    let rate = |f: &dyn Fn(Outcome) -> bool| count(f) as f64 / n;
    let interval = |f: &dyn Fn(Outcome) -> bool| wilson_interval(count(f), results.len());
    let mean = |values: Vec<f64>| {
        (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
    };
    let successes: Vec<&EpisodeResult> = results
        .iter()
        .filter(|r| r.outcome == Outcome::Success)
        .collect();
    let steps: u64 = results.iter().map(|r| u64::from(r.summary.steps)).sum();
    let per_episode = |f: &dyn Fn(&EpisodeResult) -> f64| results.iter().map(f).sum::<f64>() / n;
    let danger_steps: u32 = results.iter().map(|r| r.summary.danger_steps).sum();
    EvalSummary {
        policy: policy.to_string(),
        scenario: name_of(config.scenario.name),
        pedestrians: config.scenario.pedestrians,
        crowd: name_of(config.crowd.model),
        robot_visible: config.scenario.robot_visible,
        episodes: results.len(),
        seed,
        success_rate: rate(&|o| o == Outcome::Success),
        success_rate_ci95: interval(&|o| o == Outcome::Success),
        person_collision_rate: rate(&|o| o.is_person_collision()),
        person_collision_rate_ci95: interval(&|o| o.is_person_collision()),
        robot_at_fault_rate: rate(&|o| o == Outcome::PersonCollision),
        struck_from_behind_rate: rate(&|o| o == Outcome::StruckFromBehind),
        wall_collision_rate: rate(&|o| o == Outcome::WallCollision),
        timeout_rate: rate(&|o| o == Outcome::Timeout),
        timeout_rate_ci95: interval(&|o| o == Outcome::Timeout),
        mean_time_to_goal: mean(successes.iter().map(|r| r.duration).collect()),
        mean_time_to_goal_ci95: bootstrap_mean_interval(
            &successes.iter().map(|r| r.duration).collect::<Vec<_>>(),
            seed,
        ),
        mean_return: results.iter().map(|r| r.summary.total_reward).sum::<f64>() / n,
        discomfort_frequency: results
            .iter()
            .map(|r| f64::from(r.summary.discomfort_steps))
            .sum::<f64>()
            / steps.max(1) as f64,
        danger_frequency: f64::from(danger_steps) / steps.max(1) as f64,
        mean_gap_in_danger: (danger_steps > 0).then(|| {
            results
                .iter()
                .map(|r| r.summary.danger_gap_sum)
                .sum::<f64>()
                / f64::from(danger_steps)
        }),
        intrusion_ratio: per_episode(&|r| {
            f64::from(r.summary.intrusion_steps) / f64::from(r.summary.steps.max(1))
        }),
        mean_min_gap: mean(
            results
                .iter()
                .map(|r| r.summary.min_gap)
                .filter(|g| g.is_finite())
                .collect(),
        ),
        mean_path_length: mean(successes.iter().map(|r| r.summary.path_length).collect()),
        spl: per_episode(&|r| {
            r.summary
                .conduct
                .spl(r.outcome == Outcome::Success, r.summary.path_length)
        }),
        path_irregularity: per_episode(&|r| r.summary.conduct.irregularity()),
        mean_acceleration: per_episode(&|r| r.summary.conduct.mean_accel()),
        max_acceleration: per_episode(&|r| r.summary.conduct.accel_max),
        mean_jerk: per_episode(&|r| r.summary.conduct.mean_jerk()),
        max_jerk: per_episode(&|r| r.summary.conduct.jerk_max),
        min_time_to_collision: mean(
            results
                .iter()
                .map(|r| r.summary.conduct.min_ttc)
                .filter(|t| t.is_finite())
                .collect(),
        ),
        intrusions_robot_approached: results
            .iter()
            .map(|r| f64::from(r.summary.conduct.intrusions_by_robot))
            .sum::<f64>()
            / steps.max(1) as f64,
        intrusions_person_approached: results
            .iter()
            .map(|r| f64::from(r.summary.conduct.intrusions_by_person))
            .sum::<f64>()
            / steps.max(1) as f64,
        time_stalled: per_episode(&|r| r.summary.conduct.stalled_time),
    }
}

/// z of a two-sided 95 % interval.
const Z95: f64 = 1.959_963_984_540_054;

/// Wilson's 95 % score interval of a rate of `hits` in `n` trials ([0, 1] when n is 0).
pub fn wilson_interval(hits: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let (n, p) = (n as f64, hits as f64 / n as f64);
    let z2 = Z95 * Z95;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = Z95 * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / (1.0 + z2 / n);
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

/// Resamples of the bootstrap.
const BOOTSTRAP_RESAMPLES: usize = 2000;

/// The 95 % percentile-bootstrap interval of the mean of `values` (none when empty), from
/// resamples drawn with a generator seeded by `seed`: the same values give the same interval.
pub fn bootstrap_mean_interval(values: &[f64], seed: u64) -> Option<[f64; 2]> {
    if values.is_empty() {
        return None;
    }
    let mut rng = Rng::new(derive(seed, Stream::Evaluation, &[u64::MAX]));
    let n = values.len() as u64;
    let mut means: Vec<f64> = (0..BOOTSTRAP_RESAMPLES)
        .map(|_| (0..n).map(|_| values[rng.below(n) as usize]).sum::<f64>() / n as f64)
        .collect();
    means.sort_by(f64::total_cmp);
    let at = |q: f64| means[((q * (BOOTSTRAP_RESAMPLES - 1) as f64).round()) as usize];
    Some([at(0.025), at(0.975)])
}

/// A configuration enum as the configuration spells it (`circle_crossing`, `orca`).
fn name_of(value: impl Serialize) -> String {
    serde_json::to_value(value)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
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

    #[test]
    fn each_failure_names_the_seed_that_replays_it() {
        // A time limit near the Social Force robot's time to goal: some episodes end in time,
        // some do not.
        let config = Config::from_toml(
            "[scenario]\npedestrians = 6\n[episode]\nmax_time = 16.0\n",
            "t",
        )
        .unwrap();
        let make = || Policy::SocialForce(SocialForceRobot::new(&config));
        let results = evaluate(&config, &make, 16, 9, 2, &|| {});
        let failed = failures(&results, 9);
        let unsuccessful = results.iter().filter(|r| r.outcome != Outcome::Success);
        assert_eq!(failed.len(), unsuccessful.count());
        assert!(
            !failed.is_empty() && failed.len() < results.len(),
            "{failed:?}"
        );
        let mut env = Env::new(&config);
        for f in &failed {
            let again = run_episode(&mut env, &mut make(), f.seed);
            assert_eq!(again, results[f.episode]);
            assert_eq!(again.outcome, f.outcome);
        }
    }

    #[test]
    fn wilson_intervals_match_hand_computed_values() {
        // 95 of 100: Wilson gives [0.8883, 0.9785] (centre 0.9333, half-width 0.0451).
        let [lo, hi] = wilson_interval(95, 100);
        assert!(
            (lo - 0.8883).abs() < 1e-4 && (hi - 0.9785).abs() < 1e-4,
            "{lo} {hi}"
        );
        // No hits still leaves room above zero; all hits below one.
        let [lo, hi] = wilson_interval(0, 50);
        assert!(lo.abs() < 1e-12, "{lo}");
        assert!((hi - 0.0713).abs() < 1e-4, "{hi}");
        let [lo, hi] = wilson_interval(50, 50);
        assert!(
            (lo - 0.9287).abs() < 1e-4 && (hi - 1.0).abs() < 1e-12,
            "{lo} {hi}"
        );
    }

    #[test]
    fn bootstrap_intervals_bracket_the_mean_and_repeat_for_the_same_seed() {
        let values: Vec<f64> = (0..200).map(|i| 10.0 + f64::from(i % 7)).collect();
        let mean = values.iter().sum::<f64>() / 200.0;
        let [lo, hi] = bootstrap_mean_interval(&values, 3).expect("values");
        assert!(lo < mean && mean < hi, "{lo} {mean} {hi}");
        // Standard error = sd / sqrt(n) = 2.0 / 14.1: the interval is about ±0.28 wide.
        assert!((hi - lo - 0.55).abs() < 0.1, "{lo} {hi}");
        assert_eq!(bootstrap_mean_interval(&values, 3), Some([lo, hi]));
        assert_eq!(bootstrap_mean_interval(&[], 3), None);
    }
}
