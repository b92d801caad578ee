//! The configuration's tests: parsing, layering, and the refusals with their keys.

use super::*;
use std::path::Path;

#[test]
fn embedded_default_parses_and_validates() {
    let config = Config::default();
    assert_eq!(config.laser.beams(), 360);
    assert_eq!(config.discrete_actions(), 17);
    // The serialized form reads back to the same configuration.
    assert_eq!(
        Config::from_toml(&config.to_toml(), "roundtrip").unwrap(),
        config
    );
}

#[test]
fn every_shipped_config_loads_and_validates() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/configs");
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let config =
            Config::load(Some(&path), &[]).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        config
            .validate()
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        seen += 1;
    }
    assert!(seen >= 2, "default.toml and ddpg.toml at least");
}

#[test]
fn a_partial_file_changes_only_its_keys() {
    let config = Config::from_toml("[laser]\nmax_range = 5\n", "user.toml").unwrap();
    assert_eq!(config.laser.max_range, 5.0);
    assert_eq!(config.laser.fov_deg, Config::default().laser.fov_deg);
}

#[test]
fn an_unknown_key_is_refused_with_its_name_and_file() {
    let err = Config::from_toml("[laser]\nbeems = 360\n", "user.toml").unwrap_err();
    let text = err.to_string();
    assert!(text.contains("user.toml"), "{text}");
    assert!(text.contains("laser.beems"), "{text}");
    assert!(text.contains("max_range"), "lists the known keys: {text}");
}

#[test]
fn an_unknown_section_is_refused() {
    let err = Config::from_toml("[lazer]\nfov_deg = 360\n", "user.toml").unwrap_err();
    assert!(err.to_string().contains("`lazer`"), "{err}");
}

#[test]
fn a_wrong_type_is_refused_with_its_name_and_the_expected_type() {
    let err = Config::from_toml("[laser]\nmax_range = \"far\"\n", "user.toml").unwrap_err();
    let text = err.to_string();
    assert!(text.contains("laser.max_range"), "{text}");
    assert!(text.contains("expected float"), "{text}");
}

#[test]
fn a_bad_enum_value_names_the_key() {
    let err = Config::from_toml("[learner]\nbackend = \"cuda\"\n", "user.toml").unwrap_err();
    let text = err.to_string();
    assert!(text.contains("learner.backend"), "{text}");
    assert!(text.contains("flex"), "{text}");
}

#[test]
fn a_wrong_type_inside_an_array_of_tables_names_the_element() {
    let err = Config::from_toml(
        "[curriculum]\nstages = [{ pedestrians = \"five\", success = 0.9 }]\n",
        "user.toml",
    )
    .unwrap_err();
    assert!(
        err.to_string().contains("curriculum.stages[0].pedestrians"),
        "{err}"
    );
}

#[test]
fn impossible_scenarios_are_refused_naming_the_field() {
    let cases = [
        (
            "[scenario]\npedestrians = 200\n[scenario.hallway]\nlength = 5.0\nwidth = 2.0\ngoal_distance_min = 1.0\ngoal_distance_max = 2.0\nlateral_offset_max = 0.2\nstart_margin = 1.0\n",
            "scenario.pedestrians",
        ),
        (
            "[scenario.hallway]\nwidth = -4.0\n",
            "scenario.hallway.width",
        ),
        ("[laser]\nfov_deg = 400.0\n", "laser.fov_deg"),
        ("[pedestrians]\nradius = 0.0\n", "pedestrians.radius"),
        ("[laser]\nresolution_deg = 0.5\n", "laser.resolution_deg"),
        // Keys of nested sections and list elements carry their whole path.
        (
            "[robot.actions]\nspeeds = [0.5, 9.0]\n",
            "robot.actions.speeds[1]",
        ),
        ("[network]\nhidden = [64, 0]\n", "network.hidden[1]"),
        (
            "[crowd.orca]\ntime_horizon = 0.0\n",
            "crowd.orca.time_horizon",
        ),
        (
            "[[curriculum.stages]]\npedestrians = 0\nsuccess = 2.0\n",
            "curriculum.stages[0].success",
        ),
        // A reward for waiting would break the critics' return cap.
        ("[reward]\ntime_penalty = 0.1\n", "reward.time_penalty"),
    ];
    for (text, key) in cases {
        let err = Config::from_toml(text, "user.toml").unwrap_err();
        assert!(
            matches!(&err, ConfigError::Invalid { key: k, .. } if k == key),
            "{text:?} gave {err}"
        );
        assert!(err.to_string().contains(key), "{err}");
    }
}

#[test]
fn a_deadlocking_rate_limiter_is_refused() {
    let err = Config::from_toml(
        "[replay]\nsamples_per_insert = 4.0\nerror_buffer = 90.0\n",
        "user.toml",
    )
    .unwrap_err();
    assert!(err.to_string().contains("replay.error_buffer"), "{err}");
    assert!(err.to_string().contains("deadlock"), "{err}");
}

#[test]
fn overrides_are_laid_over_the_file() {
    let config = Config::load(None, &["replay.capacity=5000".into(), "run.seed=9".into()]).unwrap();
    assert_eq!(config.replay.capacity, 5000);
    assert_eq!(config.run.seed, 9);
    let err = Config::load(None, &["replay.capacty=5".into()]).unwrap_err();
    assert!(err.to_string().contains("replay.capacty"), "{err}");
}

#[test]
fn a_bare_word_override_is_a_string_and_a_bad_value_names_its_layer() {
    let config = Config::load(None, &["ablation.epsilon_schedule=linear".into()]).unwrap();
    assert_eq!(config.ablation.epsilon_schedule, EpsilonSchedule::Linear);
    let config = Config::load(None, &["run.algorithm=td3".into()]).unwrap();
    assert_eq!(config.run.algorithm, Algorithm::Td3);
    // Lists and quoted strings are still TOML.
    let config = Config::load(None, &["network.hidden=[64, 32]".into()]).unwrap();
    assert_eq!(config.network.hidden, vec![64, 32]);
    // A bad value is reported against the --set that gave it, not against default.toml.
    let err = Config::load(None, &["dqn.gamma=1.5".into()]).unwrap_err();
    assert!(err.to_string().starts_with("--set dqn.gamma=1.5:"), "{err}");
    assert!(err.to_string().contains("dqn.gamma"), "{err}");
    // ... and against the file that gave it.
    let dir = std::env::temp_dir().join(format!("throng-config-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("bad.toml");
    std::fs::write(&file, "[dqn]\ngamma = 2.0\n").unwrap();
    let err = Config::load(Some(&file), &["run.seed=3".into()]).unwrap_err();
    assert!(
        err.to_string().starts_with(&file.display().to_string()),
        "{err}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_missing_file_is_named() {
    let err = Config::load(Some(Path::new("/nonexistent/throng.toml")), &[]).unwrap_err();
    assert!(
        err.to_string().contains("/nonexistent/throng.toml"),
        "{err}"
    );
}

#[test]
fn config_args_lay_the_seed_over_the_file_and_the_overrides() {
    let args = ConfigArgs {
        files: ConfigFiles {
            config: None,
            overrides: vec!["run.seed=5".into(), "scenario.pedestrians=3".into()],
        },
        seed: Some(9),
    };
    let config = args.load().unwrap();
    assert_eq!((config.run.seed, config.scenario.pedestrians), (9, 3));
    let bad = ConfigFiles {
        config: None,
        overrides: vec!["laser.fov_deg=0".into()],
    };
    let err = bad.load().unwrap_err().to_string();
    assert!(
        err.contains("--set laser.fov_deg=0") && err.contains("`laser.fov_deg`"),
        "{err}"
    );
}

#[test]
fn the_checker_names_keys_by_their_sections() {
    let mut c = Checker::default();
    c.section("a", |c| {
        c.section("b", |c| c.positive("x", 1.0));
        c.positive("y", -1.0);
    });
    c.positive("z", -1.0);
    assert_eq!(
        c.finish(),
        Err((
            "a.y".to_string(),
            "must be a positive number (got -1)".to_string()
        ))
    );
}

#[test]
fn a_stage_is_passed_by_exactly_its_share() {
    // 45 of 50 is 0.9 exactly; as an f32 share (0.89999998) it fell short of 0.9 and held two
    // runs in the first stage.
    let stage = CurriculumStage {
        pedestrians: 0,
        success: 0.9,
    };
    assert!(stage.passed_by(45, 50));
    assert!(!stage.passed_by(44, 50));
    assert!(
        CurriculumStage {
            success: 0.7,
            ..stage.clone()
        }
        .passed_by(35, 50)
    );
    assert!(!stage.passed_by(0, 0));
    assert!(
        !CurriculumStage {
            success: 1.1,
            ..stage
        }
        .passed_by(50, 50)
    );
}

#[test]
fn the_differences_from_the_defaults_name_each_changed_leaf_and_nothing_else() {
    assert!(Config::default().differences_from_defaults().is_empty());
    let config = Config::from_toml(
        "[scenario]\npedestrians = 7\n[robot.actions]\nspeeds = [0.5, 1.0]\n",
        "t",
    )
    .unwrap();
    assert_eq!(
        config.differences_from_defaults(),
        vec![
            "robot.actions.speeds = [0.5, 1.0]".to_string(),
            "scenario.pedestrians = 7".to_string()
        ]
    );
}

#[test]
fn a_retired_key_is_refused_with_its_new_name() {
    for (set, new) in [
        ("dqn.double=false", "ablation.double_dqn"),
        ("exploration.schedule=linear", "ablation.epsilon_schedule"),
        ("ddpg.batch_size=32", "actor_critic.batch_size"),
    ] {
        let err = Config::load(None, &[set.into()]).unwrap_err().to_string();
        let old = set.split('=').next().unwrap();
        assert!(err.contains(old) && err.contains(new), "{set}: {err}");
    }
    let err = Config::load(None, &["ddpg.noise=ou".into()])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("ddpg.noise") && err.contains("removed"),
        "{err}"
    );
    // A published constant, and a setting of the machinery, are named where they now live.
    for (set, whose) in [
        ("pedestrians.v0=3.0", "helbing_molnar"),
        ("learner.prefetch=4", "PREFETCH"),
    ] {
        let err = Config::load(None, &[set.into()]).unwrap_err().to_string();
        assert!(
            err.contains(whose) && err.contains("no longer a key"),
            "{set}: {err}"
        );
    }
    // A TD3 file that sets the discount in [ddpg], as TD3 read it before [td3] had its own.
    let err = Config::from_toml(
        "[run]\nalgorithm = \"td3\"\n[ddpg]\ngamma = 0.9\n",
        "old.toml",
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("old.toml") && err.contains("td3.gamma"),
        "{err}"
    );
    // DDPG's own, and a whole file as a run writes it, are fine.
    Config::from_toml("[run]\nalgorithm = \"ddpg\"\n[ddpg]\ngamma = 0.9\n", "t").unwrap();
    let mut td3 = Config::default();
    td3.run.algorithm = Algorithm::Td3;
    assert_eq!(Config::from_toml(&td3.to_toml(), "run").unwrap(), td3);
}

#[test]
fn a_configuration_an_earlier_build_wrote_is_carried_over_to_todays_keys() {
    // The layout of a policy file embedded before [ablation] and [actor_critic]: a TD3 run
    // with its discount in [ddpg], DQN's double switch, and noise keys whose branch is gone.
    let old = "[run]\nalgorithm = \"td3\"\n\
               [dqn]\ndouble = false\n\
               [ddpg]\ngamma = 0.95\ntau = 0.01\nbatch_size = 32\nnoise = \"gaussian\"\n\
               noise_sigma = 0.2\nnoise_sigma_min = 0.2\nou_theta = 0.15\nreturn_cap = false\n";
    let config = Config::from_saved_toml(old, "policy").unwrap();
    assert_eq!(config.td3.gamma, 0.95);
    assert_eq!(config.td3.tau, 0.01);
    assert_eq!(config.actor_critic.batch_size, 32);
    assert_eq!(config.actor_critic.noise_sigma, 0.2);
    assert!(!config.ablation.double_dqn && !config.ablation.return_cap);
    // Published constants at their value and the machinery's settings at any are dropped.
    let old = "[pedestrians]\nv0 = 2.1\n[scenario.arena]\ncircle_radius = 8.485281374238571\n\
               [learner]\nprefetch = 4\n";
    assert_eq!(
        Config::from_saved_toml(old, "policy").unwrap(),
        Config::default()
    );
    // A saved value that selected a removed branch, or another constant, cannot be reproduced:
    // refused.
    for text in [
        "[ddpg]\nnoise_sigma = 0.1\nnoise = \"ou\"\n",
        "[ddpg]\nnoise_sigma = 0.1\nnoise_sigma_min = 0.05\n",
        "[pedestrians]\nv0 = 3.0\n",
    ] {
        let err = Config::from_saved_toml(text, "policy")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("policy") && err.contains("no longer has"),
            "{err}"
        );
    }
}
