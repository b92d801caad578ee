//! The replay-server binary meets a damaged snapshot: by default it says so and starts empty;
//! with `on_corrupt_snapshot = "exit"` it refuses to start, naming the file.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A run directory holding a garbage `replay/snapshot.bin`, and its config file.
fn damaged_run(name: &str, on_corrupt: &str) -> (PathBuf, PathBuf, String) {
    let run_id = format!("{name}-{}", std::process::id());
    let dir = std::env::temp_dir().join(format!("throng-replay-{run_id}"));
    let _ = std::fs::remove_dir_all(&dir);
    let replay = dir.join("runs").join(&run_id).join("replay");
    std::fs::create_dir_all(&replay).unwrap();
    std::fs::write(
        replay.join("snapshot.bin"),
        b"THRONG? not a snapshot at all",
    )
    .unwrap();
    let config = dir.join("config.toml");
    std::fs::write(
        &config,
        format!(
            "[run]\nruns_dir = \"{}\"\n[replay]\ncapacity = 1000\nmin_size = 100\n\
             on_corrupt_snapshot = \"{on_corrupt}\"\nsnapshot_interval = 0.0\n",
            dir.join("runs").display()
        ),
    )
    .unwrap();
    (dir, config, run_id)
}

fn replay_server(config: &Path, run_id: &str) -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_replay-server"));
    command.args(["--actors", "1", "--run-id", run_id, "--config"]);
    command.arg(config);
    command
}

#[test]
fn a_corrupt_snapshot_with_exit_configured_stops_the_server_with_a_message() {
    let (dir, config, run_id) = damaged_run("exit", "exit");
    let output = replay_server(&config, &run_id).output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success(), "it must not start: {stderr}");
    assert!(
        stderr.contains("refusing the replay snapshot") && stderr.contains("snapshot.bin"),
        "the message names the snapshot: {stderr}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_corrupt_snapshot_is_refused_and_the_server_starts_empty() {
    let (dir, config, run_id) = damaged_run("empty", "start_empty");
    let mut child = replay_server(&config, &run_id)
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    // The refusal is logged before the server starts serving; then it stops on SIGTERM.
    let mut stderr = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut text = String::new();
        let _ = stderr.read_to_string(&mut text);
        text
    });
    let report = dir
        .join("runs")
        .join(&run_id)
        .join("reports")
        .join("replay-server.json");
    std::thread::sleep(Duration::from_secs(2));
    // SAFETY: kill(2) on our own unreaped child.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
    let deadline = Instant::now() + Duration::from_secs(30);
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        assert!(Instant::now() < deadline, "the server did not stop");
        std::thread::sleep(Duration::from_millis(50));
    };
    let log = reader.join().unwrap();
    assert!(status.success(), "{log}");
    assert!(
        log.contains("refusing the replay snapshot") && log.contains("starting empty"),
        "{log}"
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(report).unwrap()).unwrap();
    assert_eq!(report["size"], 0);
    std::fs::remove_dir_all(dir).unwrap();
}
