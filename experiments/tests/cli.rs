//! The experiments binary refuses bad input with a message that says what is wrong, before it
//! writes anything. (Its integration tests also make `cargo test --workspace` build the binary
//! that tests/tests/remote.rs runs.)

use std::process::Command;

fn experiments(args: &[&str]) -> (bool, String) {
    let output = Command::new(env!("CARGO_BIN_EXE_experiments"))
        .args(args)
        .output()
        .unwrap();
    (
        output.status.success(),
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

#[test]
fn a_malformed_scaling_csv_is_refused_with_its_line() {
    let dir = std::env::temp_dir().join(format!("throng-csv-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("scaling.csv");
    std::fs::write(
        &csv,
        "actors,env_steps_per_s,ingested_per_s,updates_per_s,cores\n1,100,100,fast,2\n",
    )
    .unwrap();
    let png = dir.join("scaling.png");
    let (ok, stderr) = experiments(&["scaling-plot", csv.to_str().unwrap(), png.to_str().unwrap()]);
    assert!(!ok);
    assert!(stderr.contains("scaling.csv:2: column 4"), "{stderr}");
    assert!(!png.exists());
    std::fs::remove_dir_all(dir).unwrap();
}
