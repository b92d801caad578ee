//! Every shipped model under models/ replays the first episodes of its committed evaluation
//! records exactly: the same outcome in each. A change that alters a shipped model's
//! behaviour (the simulator, the observation, the policy loading) fails here; the fix is to
//! re-evaluate (`actor eval --record`, the command at the top of each record) and to say so in
//! the model's card. models/README.md's table and RESULTS.md's first two must be what the
//! cards and records say.

use std::path::{Path, PathBuf};

use throng_actor::card::{self, ShippedModel};
use throng_actor::evaluation::{episode_seed, run_episode};
use throng_actor::policy::{Policy, load_learned};
use throng_actor::record::EpisodeLine;
use throng_actor::sim::env::Env;
use throng_networks::network::device;
use throng_shared::run::checkpoint::POLICY_FILE;

/// Episodes of each record replayed.
const REPLAYED: usize = 20;

fn models_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../models")
}

/// Every model under models/, with its card and records (each must have both).
fn shipped() -> Vec<ShippedModel> {
    let models = card::read_models(&models_dir()).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        !models.is_empty(),
        "no models under {}",
        models_dir().display()
    );
    models
}

/// `file`'s generated part between `markers` is `body`.
fn assert_generated(file: &Path, markers: card::Markers, body: &str) {
    let text = std::fs::read_to_string(file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
    assert!(
        text.contains(markers.begin) && card::with_section(&text, markers, body) == text,
        "{} is stale: run `target/release/actor models --write`",
        file.display()
    );
}

#[test]
fn models_readme_and_results_tables_are_what_the_cards_and_records_say() {
    let models = shipped();
    assert_generated(
        &models_dir().join("README.md"),
        card::MODELS_README,
        &card::readme_section(&models),
    );
    // Paths as `actor models --write` shows them, run from the repository's root.
    let root = models_dir().join("..");
    let mut rows = card::model_rows(&models, "models");
    rows.extend(
        card::baseline_rows(&root.join("docs/results/records"), "docs/results/records")
            .expect("the baselines' records"),
    );
    assert_generated(
        &root.join("RESULTS.md"),
        card::RESULTS_TABLE,
        &card::results_table(&rows),
    );
    assert_generated(
        &root.join("RESULTS.md"),
        card::RECIPES_TABLE,
        &card::recipe_table(&models, "models"),
    );
}

#[test]
fn every_shipped_model_replays_the_first_episodes_of_its_records() {
    for model in &shipped() {
        let folder = models_dir().join(&model.name);
        let file = folder.join(POLICY_FILE);
        let checksum = format!(
            "{:016x}",
            throng_shared::checksum::checksum(&std::fs::read(&file).expect("readable policy"))
        );
        for (name, record) in &model.records {
            let origin = format!("models/{}/records/{name}", model.name);
            assert_eq!(
                record.policy_xxh3,
                checksum,
                "{origin}: the record is of another policy file than {}",
                file.display()
            );
            let config = record.replay_config(&origin).expect("its configuration");
            let learned = load_learned(&folder, &config, device(config.learner.backend))
                .expect("the model loads in its record's configuration");
            let mut policy = Policy::Learned(Box::new(learned));
            let mut env = Env::new(&config);
            for line in record.episodes.iter().take(REPLAYED) {
                let result =
                    run_episode(&mut env, &mut policy, episode_seed(record.seed, line.index));
                let again = EpisodeLine::of(line.index, &result);
                // Outcomes, exactly; the step counts are printed but not compared, since the
                // matrix kernels burn picks differ between CPUs (AVX2, AVX-512) in their last bits.
                assert_eq!(
                    again.outcome, line.outcome,
                    "{origin}: episode {} no longer replays (now {again:?}, recorded {line:?})",
                    line.index
                );
            }
        }
    }
}
