//! Checkpoints: a resumed learner continues exactly where it stopped, and damaged checkpoints
//! are skipped.

use throng_learner::Learner;
use throng_learner::batch::HostBatch;
use throng_learner::bench::synthetic_batch;
use throng_networks::network::device;
use throng_shared::config::Config;
use throng_shared::run::RunDir;

fn config(algorithm: &str) -> Config {
    Config::from_toml(
        &format!(
            "[run]\nalgorithm = \"{algorithm}\"\n[laser]\nfov_deg = 90.0\nresolution_deg = 2.0\n[network]\nconv_channels = [4, 4]\nhidden = [16]\n[dqn]\nbatch_size = 16\ntarget_update_interval = 3\n[actor_critic]\nbatch_size = 16\n[replay]\nmin_size = 16\n"
        ),
        "test",
    )
    .unwrap()
}

fn acting(learner: &Learner) -> Vec<f32> {
    learner.agent().acting_network().weights().0
}

fn run_dir(tag: &str) -> RunDir {
    let root = std::env::temp_dir().join(format!("throng-resume-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    RunDir::new(&root, "run")
}

#[test]
fn save_then_resume_gives_the_same_counters_and_the_same_next_update() {
    for algorithm in ["dqn", "ddpg", "td3"] {
        let config = config(algorithm);
        let dir = run_dir(algorithm);
        let mut host = HostBatch::new(&config);
        host.fill(&synthetic_batch(&config, 16, 3));
        let batch = host.to_device(&device(config.learner.backend));

        let mut learner = Learner::new(&config, dir.clone(), false).unwrap();
        for _ in 0..5 {
            learner.update(&batch);
        }
        learner.checkpoint().unwrap();
        let next = learner.update(&batch);
        let after = acting(&learner);

        let mut resumed = Learner::new(&config, dir.clone(), true).unwrap();
        assert_eq!(resumed.state().updates, 5, "{algorithm}");
        let again = resumed.update(&batch);
        assert_eq!(
            next.loss.to_bits(),
            again.loss.to_bits(),
            "{algorithm}: same loss, bit for bit"
        );
        assert_eq!(next.td_abs, again.td_abs, "{algorithm}");
        assert_eq!(
            after,
            acting(&resumed),
            "{algorithm}: same parameters after the update"
        );
        let _ = std::fs::remove_dir_all(dir.root().parent().unwrap());
    }
}

#[test]
fn an_incomplete_or_corrupt_newest_checkpoint_is_skipped() {
    let config = config("dqn");
    let dir = run_dir("skip");
    let mut host = HostBatch::new(&config);
    host.fill(&synthetic_batch(&config, 16, 4));
    let batch = host.to_device(&device(config.learner.backend));
    let mut learner = Learner::new(&config, dir.clone(), false).unwrap();
    learner.update(&batch);
    learner.checkpoint().unwrap(); // 1: good
    learner.update(&batch);
    let second = learner.checkpoint().unwrap(); // 2: will lose its DONE marker
    learner.update(&batch);
    let third = learner.checkpoint().unwrap(); // 3: will get a flipped byte
    std::fs::remove_file(second.join("DONE")).unwrap();
    let path = third.join("online.bpk");
    let mut bytes = std::fs::read(&path).unwrap();
    let middle = bytes.len() / 2;
    bytes[middle] ^= 0x40;
    std::fs::write(&path, bytes).unwrap();
    let resumed = Learner::new(&config, dir.clone(), true).unwrap();
    assert_eq!(
        resumed.state().updates,
        1,
        "resumed from the newest intact checkpoint"
    );
    let _ = std::fs::remove_dir_all(dir.root().parent().unwrap());
}

#[test]
fn updates_are_bitwise_reproducible() {
    let config = config("dqn");
    let run = |seed| {
        let mut host = HostBatch::new(&config);
        let dir = run_dir(&format!("repro-{seed}"));
        let mut learner = Learner::new(&config, dir.clone(), false).unwrap();
        let mut losses = Vec::new();
        for i in 0..6 {
            host.fill(&synthetic_batch(&config, 16, 10 + i));
            let batch = host.to_device(&device(config.learner.backend));
            losses.push(learner.update(&batch).loss.to_bits());
        }
        // Every file of the checkpoint, by its checksum in the MANIFEST.
        let checkpoint = learner.checkpoint().unwrap();
        let manifest = std::fs::read(checkpoint.join("MANIFEST")).unwrap();
        let _ = std::fs::remove_dir_all(dir.root().parent().unwrap());
        (losses, acting(&learner), manifest)
    };
    let first = run(1);
    assert_eq!(first, run(1));
}
