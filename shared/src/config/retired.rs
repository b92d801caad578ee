//! Keys the configuration no longer has, and where each went: a user's file or `--set` that
//! names one is refused with its new name, and a configuration an earlier build wrote (the one
//! embedded in a policy file or an evaluation record) is carried over to today's keys.

use super::ConfigError;
use super::layers::sets_key;

/// What became of a retired key.
enum Fate {
    /// It is now this key, with the same meaning and value.
    Moved(&'static str),
    /// Its branch is gone: a saved value that selected today's behaviour is dropped.
    Removed(Holds),
    /// Its value is now a constant of the code, whose is named here: a saved value equal to it
    /// is dropped.
    Fixed(&'static str, &'static str),
    /// It tuned the machinery, not what a run learns or a policy does; now the constant named
    /// here. Any saved value is dropped.
    Internal(&'static str),
}

/// Which saved values of a removed key today's code still reproduces.
enum Holds {
    /// This TOML value.
    Value(&'static str),
    /// The value of this (today's) key in the same file.
    Same(&'static str),
    /// Any: the key did nothing on today's path.
    Any,
}

impl Fate {
    /// Whether dropping a saved `value` of this retired key (from `table`) keeps what it
    /// configured: today's code does what that value did.
    fn keeps(&self, table: &toml::Table, value: &toml::Value) -> bool {
        match self {
            Fate::Moved(_) | Fate::Internal(_) | Fate::Removed(Holds::Any) => true,
            Fate::Removed(Holds::Value(text)) | Fate::Fixed(text, _) => {
                text.parse::<toml::Value>().ok().as_ref() == Some(value)
            }
            Fate::Removed(Holds::Same(other)) => get(table, other) == Some(value),
        }
    }
}

/// Every retired key (dotted) and its fate, with the reason in the notebook
/// (docs/notebook/2026-12-23-config.md).
const RETIRED: &[(&str, Fate)] = &[
    ("dqn.double", Fate::Moved("ablation.double_dqn")),
    ("network.dueling", Fate::Moved("ablation.dueling")),
    (
        "ddpg.target_smoothing",
        Fate::Moved("ablation.ddpg_target_smoothing"),
    ),
    ("ddpg.return_cap", Fate::Moved("ablation.return_cap")),
    ("replay.table", Fate::Moved("ablation.replay_table")),
    (
        "actor.initial_priorities",
        Fate::Moved("ablation.initial_priorities"),
    ),
    (
        "exploration.schedule",
        Fate::Moved("ablation.epsilon_schedule"),
    ),
    (
        "exploration.linear_start",
        Fate::Moved("ablation.linear_epsilon_start"),
    ),
    (
        "exploration.linear_end",
        Fate::Moved("ablation.linear_epsilon_end"),
    ),
    (
        "exploration.linear_steps",
        Fate::Moved("ablation.linear_epsilon_steps"),
    ),
    ("robot.actions.stop", Fate::Moved("ablation.stop_action")),
    ("robot.actions.turn_rate", Fate::Moved("ablation.turn_rate")),
    ("ddpg.n_step", Fate::Moved("actor_critic.n_step")),
    ("ddpg.batch_size", Fate::Moved("actor_critic.batch_size")),
    (
        "ddpg.grad_clip_norm",
        Fate::Moved("actor_critic.grad_clip_norm"),
    ),
    ("ddpg.output_init", Fate::Moved("actor_critic.output_init")),
    ("ddpg.noise_sigma", Fate::Moved("actor_critic.noise_sigma")),
    (
        "ddpg.demonstrations",
        Fate::Moved("actor_critic.demonstrations"),
    ),
    (
        "ddpg.pre_activation_weight",
        Fate::Moved("actor_critic.pre_activation_weight"),
    ),
    ("ddpg.noise", Fate::Removed(Holds::Value("\"gaussian\""))),
    ("ddpg.ou_theta", Fate::Removed(Holds::Any)),
    // After ddpg.noise_sigma's move above.
    (
        "ddpg.noise_sigma_min",
        Fate::Removed(Holds::Same("actor_critic.noise_sigma")),
    ),
    ("ddpg.noise_decay_steps", Fate::Removed(Holds::Any)),
    // Published constants, and settings of the machinery no run tuned (issue 36: the
    // configuration holds what users need).
    ("pedestrians.tau", Fate::Fixed("0.5", HELBING_MOLNAR)),
    ("pedestrians.v0", Fate::Fixed("2.1", HELBING_MOLNAR)),
    ("pedestrians.sigma", Fate::Fixed("0.3", HELBING_MOLNAR)),
    (
        "pedestrians.step_time_ellipse",
        Fate::Fixed("0.4", HELBING_MOLNAR),
    ),
    ("pedestrians.u0", Fate::Fixed("10.0", HELBING_MOLNAR)),
    ("pedestrians.wall_range", Fate::Fixed("0.2", HELBING_MOLNAR)),
    ("pedestrians.fov_deg", Fate::Fixed("200.0", HELBING_MOLNAR)),
    (
        "pedestrians.out_of_view_factor",
        Fate::Fixed("0.5", HELBING_MOLNAR),
    ),
    (
        "pedestrians.speed_mean",
        Fate::Fixed("1.34", HELBING_MOLNAR),
    ),
    ("pedestrians.speed_std", Fate::Fixed("0.26", HELBING_MOLNAR)),
    ("pedestrians.speed_min", Fate::Fixed("0.5", HELBING_MOLNAR)),
    ("pedestrians.speed_max", Fate::Fixed("1.8", HELBING_MOLNAR)),
    (
        "pedestrians.max_speed_factor",
        Fate::Fixed("1.3", HELBING_MOLNAR),
    ),
    (
        "pedestrians.interaction_range",
        Fate::Fixed("3.0", HELBING_MOLNAR),
    ),
    ("scenario.arena.half_size", Fate::Fixed("6.0", ARENA)),
    ("scenario.arena.min_start_goal", Fate::Fixed("8.0", ARENA)),
    (
        "scenario.arena.circle_radius",
        Fate::Fixed("8.485281374238571", ARENA),
    ),
    ("scenario.arena.spawn_noise", Fate::Fixed("2.0", ARENA)),
    ("scenario.arena.spawn_clearance", Fate::Fixed("0.25", ARENA)),
    (
        "scenario.circle_crossing.jitter",
        Fate::Fixed(
            "0.5",
            "CrowdNav's (actor/src/sim/scenario.rs `CIRCLE_JITTER`)",
        ),
    ),
    ("baseline.tau", Fate::Fixed("0.5", SOCIAL_FORCE_ROBOT)),
    (
        "baseline.wall_strength",
        Fate::Fixed("5.0", SOCIAL_FORCE_ROBOT),
    ),
    (
        "baseline.wall_range",
        Fate::Fixed("0.3", SOCIAL_FORCE_ROBOT),
    ),
    ("exploration.base", Fate::Fixed("0.4", APE_X)),
    ("exploration.alpha", Fate::Fixed("7.0", APE_X)),
    (
        "replay.beta_samples",
        Fate::Fixed(
            "50000000",
            "replay-server/src/server.rs `BETA_ANNEALING_SAMPLES`",
        ),
    ),
    (
        "replay.priority_epsilon",
        Fate::Fixed("1e-6", "replay-server/src/table.rs `PRIORITY_EPSILON`"),
    ),
    (
        "learner.eval_seed",
        Fate::Fixed("9000", "actor/src/process/evaluator.rs `EVALUATION_SEED`"),
    ),
    (
        "actor.retry_buffer",
        Fate::Internal("actor/src/process/actor.rs `RETRY_BUFFER`"),
    ),
    (
        "learner.keep_checkpoints",
        Fate::Internal("learner/src/train/checkpoint.rs `KEEP_CHECKPOINTS`"),
    ),
    (
        "learner.prefetch",
        Fate::Internal("learner/src/train/sampling.rs `PREFETCH`"),
    ),
    (
        "learner.plot_interval",
        Fate::Internal("learner/src/train/learner.rs `PLOT_INTERVAL`"),
    ),
];

const HELBING_MOLNAR: &str = "Helbing and Molnár's (actor/src/sim/crowd.rs `helbing_molnar`)";
const ARENA: &str = "CrowdNav++'s (actor/src/sim/scenario.rs `arena`)";
const SOCIAL_FORCE_ROBOT: &str = "the Social Force robot's (actor/src/policy.rs)";
const APE_X: &str = "Horgan et al.'s (actor/src/process/exploration.rs)";

/// TD3's own discount, learning rates and τ, which it read from `[ddpg]` until they were split.
const TD3_OWN: [&str; 4] = [
    "gamma",
    "actor_learning_rate",
    "critic_learning_rate",
    "tau",
];

/// Refuses a user's `layer` (from `origin`) that sets a retired key, naming today's key; and,
/// when the run is TD3's (`td3`), one that sets DDPG's discount, learning rates or τ without
/// TD3's own (a TD3 file written when TD3 read them from `[ddpg]`).
pub(super) fn refuse_retired(
    layer: &toml::Table,
    origin: &str,
    td3: bool,
) -> Result<(), ConfigError> {
    let refuse = |key: &str, message: String| ConfigError::Key {
        origin: origin.to_string(),
        key: key.to_string(),
        message,
    };
    for (key, fate) in RETIRED {
        if sets_key(layer, key) {
            return Err(refuse(
                key,
                match fate {
                    Fate::Moved(new) => format!("no longer a key: it is now `{new}`"),
                    Fate::Removed(_) => {
                        "no longer a key: its branch was removed (exploration noise is \
                         Gaussian with a fixed actor_critic.noise_sigma)"
                            .to_string()
                    }
                    Fate::Fixed(value, whose) => {
                        format!("no longer a key: it is fixed at {value}, {whose}")
                    }
                    Fate::Internal(whose) => format!("no longer a key: it is {whose}"),
                },
            ));
        }
    }
    if td3 {
        for own in TD3_OWN {
            let key = format!("ddpg.{own}");
            if sets_key(layer, &key) && !sets_key(layer, &format!("td3.{own}")) {
                return Err(refuse(
                    &key,
                    format!("TD3 reads `td3.{own}`; `{key}` is DDPG's"),
                ));
            }
        }
    }
    Ok(())
}

/// Carries a configuration an earlier build wrote (`table`, from `origin`) over to today's
/// keys: moved keys to their place, removed ones dropped where they selected today's behaviour
/// (refused otherwise, since today's code cannot reproduce it), and a TD3 run's `[ddpg]`
/// discount, learning rates and τ into `[td3]`.
pub(super) fn carry_over(table: &mut toml::Table, origin: &str) -> Result<(), ConfigError> {
    let td3 = get(table, "run.algorithm").and_then(toml::Value::as_str) == Some("td3");
    if td3 && get(table, "td3.gamma").is_none() {
        for own in TD3_OWN {
            if let Some(value) = get(table, &format!("ddpg.{own}")).cloned() {
                put(table, &format!("td3.{own}"), value);
            }
        }
    }
    for (key, fate) in RETIRED {
        let Some(value) = take(table, key) else {
            continue;
        };
        if let Fate::Moved(new) = fate {
            put(table, new, value);
            continue;
        }
        if !fate.keeps(table, &value) {
            return Err(ConfigError::Key {
                origin: origin.to_string(),
                key: key.to_string(),
                message: format!(
                    "was {value}, which this build no longer has (it reproduces only today's \
                     behaviour)"
                ),
            });
        }
    }
    Ok(())
}

/// The value at dotted `key`.
pub(super) fn get<'a>(table: &'a toml::Table, key: &str) -> Option<&'a toml::Value> {
    let (parent, last) = key.rsplit_once('.').unwrap_or(("", key));
    let mut t = table;
    for part in parent.split('.').filter(|p| !p.is_empty()) {
        t = t.get(part)?.as_table()?;
    }
    t.get(last)
}

/// Removes and returns the value at dotted `key`, and the tables on its way that this leaves
/// empty (a table whose keys are all retired, such as `[scenario.arena]`, is retired with them).
fn take(table: &mut toml::Table, key: &str) -> Option<toml::Value> {
    let Some((head, rest)) = key.split_once('.') else {
        return table.remove(key);
    };
    let inner = table.get_mut(head)?.as_table_mut()?;
    let value = take(inner, rest);
    if value.is_some() && inner.is_empty() {
        table.remove(head);
    }
    value
}

/// Sets dotted `key` to `value`, making the tables on the way (nothing where one of them is not
/// a table: deserializing the file refuses it then).
fn put(table: &mut toml::Table, key: &str, value: toml::Value) {
    let (parent, last) = key.rsplit_once('.').unwrap_or(("", key));
    let mut t = table;
    for part in parent.split('.').filter(|p| !p.is_empty()) {
        let entry = t
            .entry(part)
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        let Some(inner) = entry.as_table_mut() else {
            return;
        };
        t = inner;
    }
    t.insert(last.to_string(), value);
}
