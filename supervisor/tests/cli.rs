//! The supervisor binary refuses bad input with a message that says what is wrong, before it
//! starts anything.

use std::process::Command;

fn supervisor(args: &[&str]) -> (bool, String) {
    let output = Command::new(env!("CARGO_BIN_EXE_supervisor"))
        .args(args)
        .output()
        .unwrap();
    (
        output.status.success(),
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

#[test]
fn zero_or_too_many_actors_is_refused() {
    let (ok, stderr) = supervisor(&["run", "--actors", "0", "--run-id", "cli-zero"]);
    assert!(!ok);
    assert!(stderr.contains("--actors must be at least 1"), "{stderr}");
    let args = [
        "run",
        "--actors",
        "60",
        "--remote-actors",
        "10",
        "--listen",
        "tcp/127.0.0.1:1",
        "--insecure",
    ];
    let (ok, stderr) = supervisor(&[&args[..], &["--run-id", "cli-many"]].concat());
    assert!(!ok);
    assert!(stderr.contains("1..=64 (services.max_actors)"), "{stderr}");
}

#[test]
fn a_bad_config_key_is_named_with_its_file() {
    let dir = std::env::temp_dir().join(format!("throng-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("bad.toml");
    std::fs::write(&file, "[replay]\ncapacity = \"lots\"\n").unwrap();
    let (ok, stderr) = supervisor(&[
        "run",
        "--config",
        file.to_str().unwrap(),
        "--run-id",
        "cli-bad",
    ]);
    assert!(!ok);
    assert!(
        stderr.contains("replay.capacity") && stderr.contains("bad.toml"),
        "{stderr}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_link_is_refused_without_keys_or_an_explicit_insecure() {
    let run = ["run", "--remote-actors", "1", "--run-id", "cli-link"];
    let (ok, stderr) = supervisor(&[&run[..], &["--listen", "tcp/127.0.0.1:1"]].concat());
    assert!(!ok);
    assert!(
        stderr.contains("--keys DIR") && stderr.contains("--insecure"),
        "{stderr}"
    );
    let (ok, stderr) =
        supervisor(&[&run[..], &["--listen", "tls/127.0.0.1:1", "--insecure"]].concat());
    assert!(!ok);
    assert!(stderr.contains("a tls/ endpoint needs --keys"), "{stderr}");

    let dir = std::env::temp_dir().join(format!("throng-cli-keys-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.to_str().unwrap();
    let (ok, stderr) = supervisor(&["keys", "--run-id", "cli-keys", "--out", out]);
    assert!(ok, "{stderr}");
    let (ok, stderr) = supervisor(&["keys", "--run-id", "cli-keys", "--out", out]);
    assert!(!ok && stderr.contains("never overwritten"), "{stderr}");
    let learner = dir.join("learner");
    let learner = learner.to_str().unwrap();
    // Keys of another run, keys over plain TCP, another host's keys.
    let (ok, stderr) = supervisor(&[
        "run",
        "--run-id",
        "cli-link",
        "--listen",
        "tls/127.0.0.1:1",
        "--keys",
        learner,
    ]);
    assert!(
        !ok && stderr.contains("run cli-keys's, not run cli-link's"),
        "{stderr}"
    );
    let keyed = [
        "run",
        "--run-id",
        "cli-keys",
        "--listen",
        "tcp/127.0.0.1:1",
        "--keys",
        learner,
    ];
    let (ok, stderr) = supervisor(&keyed);
    assert!(
        !ok && stderr.contains("write tls/ instead of tcp/"),
        "{stderr}"
    );
    let actor_keys = dir.join("actors-0");
    let (ok, stderr) = supervisor(&[
        "run",
        "--listen",
        "tls/127.0.0.1:1",
        "--keys",
        actor_keys.to_str().unwrap(),
    ]);
    assert!(!ok && stderr.contains("an actor host's keys"), "{stderr}");
    std::fs::remove_dir_all(&dir).unwrap();
}
