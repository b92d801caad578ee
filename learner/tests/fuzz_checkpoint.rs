//! Fuzzing checkpoints: one file of a real checkpoint mutated and the MANIFEST and DONE
//! re-sealed around it, so the checksums pass and burn's record decoders, the optimiser state
//! and the JSON counters see the damage. A resuming learner must start (from the damaged
//! checkpoint if it decodes, fresh otherwise) or refuse with a typed error; a panic fails the
//! test. `THRONG_FUZZ_CASES` sets the number of cases (default 300: each builds a learner).

use throng_learner::Learner;
use throng_learner::batch::HostBatch;
use throng_learner::bench::synthetic_batch;
use throng_networks::network::device;
use throng_shared::checksum::checksum;
use throng_shared::config::Config;
use throng_shared::run::RunDir;
use throng_shared::seed::Rng;

fn cases() -> usize {
    std::env::var("THRONG_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
        .map_or(300, |n| n.min(20_000))
}

fn config(algorithm: &str) -> Config {
    Config::from_toml(
        &format!(
            "[run]\nalgorithm = \"{algorithm}\"\n[laser]\nfov_deg = 16.0\nresolution_deg = 2.0\n[network]\nconv_channels = [2]\nconv_kernels = [3]\nconv_strides = [2]\nhidden = [4]\n[dqn]\nbatch_size = 8\n[actor_critic]\nbatch_size = 8\n[replay]\nmin_size = 8\n"
        ),
        "fuzz",
    )
    .unwrap()
}

/// Rewrites the MANIFEST entry of `name` and DONE so that the checkpoint verifies again.
fn reseal(dir: &std::path::Path, name: &str, bytes: &[u8]) {
    let manifest = std::fs::read(dir.join("MANIFEST")).unwrap();
    let mut entries: Vec<serde_json::Value> = serde_json::from_slice(&manifest).unwrap();
    for e in &mut entries {
        if e["name"] == name {
            e["len"] = serde_json::json!(bytes.len());
            e["checksum"] = serde_json::json!(checksum(bytes));
        }
    }
    let manifest = serde_json::to_vec_pretty(&entries).unwrap();
    std::fs::write(dir.join("MANIFEST"), &manifest).unwrap();
    let done = std::fs::read_to_string(dir.join("DONE")).unwrap();
    let format = done.rsplit_once(' ').unwrap().0.to_string();
    std::fs::write(
        dir.join("DONE"),
        format!("{format} {:#018x}\n", checksum(&manifest)),
    )
    .unwrap();
}

#[test]
fn mutated_and_resealed_checkpoints_resume_or_refuse_never_a_panic() {
    for algorithm in ["dqn", "td3"] {
        let config = config(algorithm);
        let root = std::env::temp_dir().join(format!(
            "throng-fuzz-ckpt-{algorithm}-{}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&root);
        let run = RunDir::new(&root, "run");
        let mut host = HostBatch::new(&config);
        host.fill(&synthetic_batch(&config, 8, 3));
        let batch = host.to_device(&device(config.learner.backend));
        let mut learner = Learner::new(&config, run.clone(), false).unwrap();
        for _ in 0..3 {
            learner.update(&batch);
        }
        let dir = learner.checkpoint().unwrap();
        let names: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n != "MANIFEST" && n != "DONE")
            .collect();
        let originals: Vec<Vec<u8>> = names
            .iter()
            .map(|n| std::fs::read(dir.join(n)).unwrap())
            .collect();
        let mut rng = Rng::new(13);
        let (mut resumed, mut fresh, mut refused) = (0, 0, 0);
        for _ in 0..cases() {
            let which = rng.below(names.len() as u64) as usize;
            let mut bytes = originals[which].clone();
            match rng.below(3) {
                0 if !bytes.is_empty() => {
                    for _ in 0..1 + rng.below(8) {
                        let i = rng.below(bytes.len() as u64) as usize;
                        bytes[i] ^= 1 << rng.below(8);
                    }
                }
                1 => bytes.truncate(rng.below(bytes.len() as u64 + 1) as usize),
                _ => {
                    let at = rng.below(bytes.len() as u64 + 1) as usize;
                    let n = (1 + rng.below(16) as usize).min(bytes.len() - at);
                    for b in &mut bytes[at..at + n] {
                        *b = rng.below(256) as u8;
                    }
                }
            }
            std::fs::write(dir.join(&names[which]), &bytes).unwrap();
            reseal(&dir, &names[which], &bytes);
            match Learner::new(&config, run.clone(), true) {
                Ok(l) if l.state().updates == 3 => resumed += 1,
                Ok(_) => fresh += 1,
                Err(e) => {
                    assert!(!format!("{e:#}").is_empty());
                    refused += 1;
                }
            }
            std::fs::write(dir.join(&names[which]), &originals[which]).unwrap();
            reseal(&dir, &names[which], &originals[which]);
        }
        eprintln!("{algorithm}: {resumed} resumed, {fresh} fresh, {refused} refused");
        assert!(refused + fresh > 0);
        std::fs::remove_dir_all(root).unwrap();
    }
}
