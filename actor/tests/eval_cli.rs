//! `actor eval` as a user runs it: the CrowdNav protocol and the ORCA baseline, through the
//! real binary.

use std::process::Command;

use serde_json::Value;

fn actor(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_actor"))
        .args(args)
        .output()
        .expect("running actor")
}

fn eval_json(args: &[&str]) -> Value {
    let output = actor(&[&["eval", "--json"], args].concat());
    assert!(
        output.status.success(),
        "actor eval {args:?} failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).expect("eval prints JSON")
}

#[test]
fn the_crowdnav_protocol_runs_500_test_cases_with_invisible_orca_humans() {
    let summary = eval_json(&["--protocol", "crowdnav", "--policy", "sfm"]);
    assert_eq!(summary["scenario"], "circle_crossing", "{summary}");
    assert_eq!(summary["pedestrians"], 5);
    assert_eq!(summary["crowd"], "orca");
    assert_eq!(summary["robot_visible"], false);
    assert_eq!(summary["episodes"], 500);
    let rates = [
        "success_rate",
        "person_collision_rate",
        "wall_collision_rate",
        "timeout_rate",
    ];
    let total: f64 = rates.iter().map(|k| summary[k].as_f64().expect(k)).sum();
    assert!(
        (total - 1.0).abs() < 1e-9,
        "outcomes do not add up: {summary}"
    );
    // The 25 s limit: no success takes longer.
    let time = summary["mean_time_to_goal"]
        .as_f64()
        .expect("some successes");
    assert!(time > 0.0 && time <= 25.0, "{summary}");
    // Humans who do not see the robot walk into the Social Force robot's path: CrowdNav's
    // danger metric (within 0.2 m) is not empty.
    assert!(summary["danger_frequency"].as_f64().expect("danger") > 0.0);
    assert!(
        summary["mean_gap_in_danger"]
            .as_f64()
            .expect("gap in danger")
            < 0.2
    );
}

#[test]
fn protocol_settings_give_way_to_explicit_options() {
    let summary = eval_json(&[
        "--protocol",
        "crowdnav",
        "--scenario",
        "square_crossing",
        "--pedestrians",
        "10",
        "--policy",
        "orca",
        "--episodes",
        "20",
    ]);
    assert_eq!(summary["scenario"], "square_crossing", "{summary}");
    assert_eq!(summary["pedestrians"], 10);
    assert_eq!(summary["crowd"], "orca");
    assert_eq!(summary["episodes"], 20);
    assert_eq!(summary["policy"], "orca");
}

#[test]
fn an_unknown_protocol_is_refused_by_name() {
    let output = actor(&["eval", "--protocol", "crowdnet", "--policy", "sfm"]);
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("invalid value 'crowdnet'") && stderr.contains("crowdnav"),
        "{stderr}"
    );
}
