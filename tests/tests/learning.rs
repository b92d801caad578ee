//! Learning, for real and in CI: on a trivial scenario (an empty hallway, a short segment) a
//! short lockstep run of DQN, of DDPG and of TD3, each on seeds 1, 2 and 3, gives a greedy
//! policy that reaches the waypoint far more often than the random policy does. Lockstep makes
//! the runs reproducible, so these tests cannot pass or fail by luck of scheduling, and three
//! seeds keep them from passing by the luck of one. One more trains briefly on burn's ndarray
//! backend, to show `learner.backend` is honoured by every process.

use std::time::Duration;

use throng_shared::run::EvalSummary;
use throng_tests::{SMALL, TestRun, bin_dir};

/// SMALL on an empty, short hallway, with a fast learning rate and a short exploration decay;
/// rounds of 200 env steps (4 environments) and 50 updates; the test sets the number of
/// rounds.
const TRIVIAL: &str = r#"
[scenario]
pedestrians = 0
[scenario.hallway]
length = 8.0
start_margin = 1.0
goal_distance_min = 3.0
goal_distance_max = 4.0
lateral_offset_max = 0.5
[episode]
max_time = 12.0
[ablation]
epsilon_schedule = "linear"
linear_epsilon_start = 1.0
linear_epsilon_end = 0.05
linear_epsilon_steps = 2500
[lockstep]
steps_per_round = 200
updates_per_round = 50
"#;

/// Greedy evaluation of `policy` on 50 seeded episodes of the run's scenario.
fn evaluate(run: &TestRun, policy: &str) -> EvalSummary {
    let output = std::process::Command::new(bin_dir().join("actor"))
        .args(["eval", "--policy", policy, "--episodes", "50", "--json"])
        .args(["--config", run.config.to_str().expect("utf-8 path")])
        .output()
        .expect("running actor eval");
    assert!(
        output.status.success(),
        "actor eval failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).expect("eval prints JSON")
}

/// Trains `algorithm` for `rounds` lockstep rounds of seed `seed` on the trivial scenario and
/// returns the (learned, random) success rates.
fn learned_and_random_success(algorithm: &str, rounds: u32, seed: u64) -> (f64, f64) {
    let small = SMALL
        .replace("[scenario]\npedestrians = 2\n", "")
        .replace("[dqn]\n", "[dqn]\nlearning_rate = 5e-4\n")
        .replace(
            "target_update_interval = 50",
            "target_update_interval = 200",
        )
        .replace("envs = 2", "envs = 4");
    let toml = format!("{small}\n{TRIVIAL}rounds = {rounds}\n[run]\nalgorithm = \"{algorithm}\"\n");
    let run = TestRun::new(&format!("learn-{algorithm}-s{seed}"), &toml);
    let mut sup = run.spawn(
        "supervisor",
        &[
            "run",
            "--actors",
            "1",
            "--lockstep",
            "--seed",
            &seed.to_string(),
        ],
        "supervisor",
    );
    let status = sup.wait(Duration::from_secs(600));
    assert!(status.success(), "training failed:\n{}", sup.log_text());

    let run_dir = run.run_dir();
    let learned = evaluate(&run, run_dir.to_str().expect("utf-8 path"));
    let random = evaluate(&run, "random");
    let rate = |v: &EvalSummary| v.success_rate;
    eprintln!(
        "{algorithm} seed {seed}: greedy success {:.2}, random {:.2}",
        rate(&learned),
        rate(&random)
    );
    (rate(&learned), rate(&random))
}

/// Trains `algorithm` on seeds 1–3 and checks each greedy policy against random.
fn learns_on_every_seed(algorithm: &str, rounds: u32) {
    for seed in 1..=3 {
        let (learned, random) = learned_and_random_success(algorithm, rounds, seed);
        assert!(
            learned >= random + 0.4,
            "{algorithm} seed {seed}: greedy success {learned:.2} vs random {random:.2}"
        );
    }
}

#[test]
fn dqn_learns_the_empty_hallway_on_seeds_1_to_3_and_beats_random() {
    learns_on_every_seed("dqn", 80);
}

#[test]
fn ddpg_learns_the_empty_hallway_on_seeds_1_to_3_and_beats_random() {
    learns_on_every_seed("ddpg", 360);
}

#[test]
fn td3_learns_the_empty_hallway_on_seeds_1_to_3_and_beats_random() {
    learns_on_every_seed("td3", 360);
}

#[test]
fn a_lockstep_run_trains_and_acts_on_the_ndarray_backend() {
    // `learner.backend` is honoured by the learner, the actors and the evaluation alike.
    let toml = format!(
        "{}\n[lockstep]\nsteps_per_round = 200\nupdates_per_round = 8\nrounds = 3\n",
        SMALL
            .replace("min_size = 200", "min_size = 150")
            .replace("[learner]\n", "[learner]\nbackend = \"ndarray\"\n")
    );
    let run = TestRun::new("learn-ndarray", &toml);
    let mut sup = run.spawn(
        "supervisor",
        &["run", "--actors", "1", "--lockstep", "--seed", "1"],
        "supervisor",
    );
    let status = sup.wait(Duration::from_secs(600));
    assert!(status.success(), "training failed:\n{}", sup.log_text());
    assert_eq!(run.learner_updates(), 24, "3 rounds of 8 updates");
    let actor_log = std::fs::read_to_string(run.run_dir().join("logs").join("actor-0.log"))
        .expect("the actor's log");
    assert!(actor_log.contains("backend=Ndarray"), "{actor_log}");
    let learned = evaluate(&run, run.run_dir().to_str().expect("utf-8 path"));
    assert_eq!(learned.episodes, 50, "{learned:?}");
}
