//! Every shipped model under models/ replays the first episodes of its committed evaluation
//! records exactly: same outcome, same number of steps. A change that alters a shipped model's
//! behaviour (the simulator, the observation, the policy loading) fails here; the fix is to
//! re-evaluate (`actor eval --record`, the command at the top of each record) and to say so in
//! the model's card.

use std::path::{Path, PathBuf};

use throng_actor::evaluation::{episode_seed, run_episode};
use throng_actor::policy::{Policy, find_policy_file, load_learned};
use throng_actor::record::{EpisodeLine, Record};
use throng_actor::sim::env::Env;
use throng_shared::network::device;

/// Episodes of each record replayed.
const REPLAYED: usize = 20;

fn models_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../models")
}

/// Each model folder (one holding a policy.weights) and its records.
fn shipped() -> Vec<(PathBuf, Vec<PathBuf>)> {
    let mut models: Vec<(PathBuf, Vec<PathBuf>)> = std::fs::read_dir(models_dir())
        .expect("models/ is readable")
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.join("policy.weights").is_file())
        .map(|model| {
            let mut records: Vec<PathBuf> = std::fs::read_dir(model.join("records"))
                .map(|dir| {
                    dir.filter_map(Result::ok)
                        .map(|e| e.path())
                        .filter(|p| p.extension().is_some_and(|x| x == "txt"))
                        .collect()
                })
                .unwrap_or_default();
            records.sort();
            (model, records)
        })
        .collect();
    models.sort();
    models
}

#[test]
fn every_shipped_model_replays_the_first_episodes_of_its_records() {
    let models = shipped();
    assert!(
        !models.is_empty(),
        "no models under {}",
        models_dir().display()
    );
    for (model, records) in &models {
        assert!(
            !records.is_empty(),
            "{} has no evaluation record under records/",
            model.display()
        );
        let file = find_policy_file(model).expect("policy file");
        let checksum = format!(
            "{:016x}",
            throng_shared::checksum::checksum(&std::fs::read(&file).expect("readable policy"))
        );
        for path in records {
            let origin = path.display().to_string();
            let text = std::fs::read_to_string(path).expect("readable record");
            let record = Record::parse(&text, &origin).expect("a valid record");
            assert_eq!(
                record.policy_xxh3,
                checksum,
                "{origin}: the record is of another policy file than {}",
                file.display()
            );
            let config = record.replay_config(&origin).expect("its configuration");
            let learned = load_learned(model, &config, device(config.learner.backend))
                .expect("the model loads in its record's configuration");
            let mut policy = Policy::Learned(Box::new(learned));
            let mut env = Env::new(&config);
            for line in record.episodes.iter().take(REPLAYED) {
                let result =
                    run_episode(&mut env, &mut policy, episode_seed(record.seed, line.index));
                let again = EpisodeLine::of(line.index, &result);
                assert_eq!(
                    (again.outcome, again.steps),
                    (line.outcome, line.steps),
                    "{origin}: episode {} no longer replays (now {again:?}, recorded {line:?})",
                    line.index
                );
            }
        }
    }
}
